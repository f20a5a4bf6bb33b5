#pragma once
/// @file arm.hpp
/// @brief Kinematic model of the 6-joint arm (paper section II-A): the fixed description
/// (`ArmModel`: DH table, limits, sword), an arm placed in the world (`Arm`: model + base pose),
/// and forward kinematics with the Jacobians the estimator and controller need.
///
/// Convention: modified (Craig) Denavit-Hartenberg. The transform from frame i-1 to frame i is
///   g_i(theta_i) = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i + offset_i) Tz(d_i),
/// so joint i turns about z_i, exactly as the paper's g_{d,i}(theta_{d,i}); G = base * g_1 ... g_6
/// maps joint-6 (sword) coordinates to the world. The sword lies along z_6 from p_b = (0,0,0) to
/// p_t = (0,0,l). See docs/kinematics.md for the table and how it uses the paper's lengths.
#include <array>
#include <limits>
#include <string>

#include "engarde/model/types.hpp"

namespace engarde {

/// @brief One row of the modified DH table (lengths m, angles rad).
struct DhRow {
  double alpha = 0.0;         ///< twist alpha_{i-1} about x_{i-1}, rad
  double a = 0.0;             ///< length a_{i-1} along x_{i-1}, m
  double d = 0.0;             ///< offset d_i along z_i, m
  double theta_offset = 0.0;  ///< joint zero: the DH angle is theta_i + theta_offset, rad
};

/// @brief Rigid-body data of one arm for the physics referee (robot file keys `link_mass_kg`,
/// `link_radius_mm`, `torque_max_nm`, `sword_mass_kg`; docs/referee.md gives the sources).
/// Each moving link i (1..6) is a solid capsule from joint i's frame to joint i+1's, carrying
/// `link_mass[i-1]`; the sword is a capsule of `sword_mass` along z_6. Inertias follow from
/// these masses and shapes (uniform density).
struct ArmDynamics {
  /// kg, links 1..6 (the moving parts; the fixed base carries the rest of the 27 kg arm)
  Vec6 link_mass = (Vec6() << 6.0, 5.0, 4.0, 2.5, 1.2, 0.3).finished();
  double link_radius = 0.04;  ///< m, capsule radius of every link
  /// N m, peak torque of each joint's servo (J4-J6: the LR Mate 200iC's allowable wrist moments)
  Vec6 torque_max = (Vec6() << 80.0, 120.0, 60.0, 11.9, 11.9, 6.7).finished();
  double sword_mass = 0.5;  ///< kg, a fencing blade with its guard
};

/// @brief The arm's rigid-body dynamics at its measured state, as the arm's own model gives it
/// (MuJoCo's qM and qfrc_bias under the physics referee; on a real arm, e.g. libfranka's mass()
/// and coriolis() + gravity()): tau = mass qddot + bias. What controller.torque_rows bounds the
/// plan with (docs/controller.md, "The torque rows").
struct ArmInertia {
  Mat6 mass = Mat6::Zero();  ///< joint-space inertia M(q), kg m^2
  Vec6 bias = Vec6::Zero();  ///< gravity, Coriolis and centrifugal torques at (q, qdot), N m
  bool known = false;        ///< false: no model given; the torque rows are left open
};

/// @brief Fixed description of one arm type (robot description file). Joint limits are
/// symmetric as in the paper: theta in [-q_max, q_max], u in [-qdot_max, qdot_max].
struct ArmModel {
  std::string name;
  std::array<DhRow, kJoints> dh{};
  Vec6 q_max = Vec6::Constant(kPi);     ///< joint angle limits Theta_max, rad
  Vec6 qdot_max = Vec6::Constant(1.0);  ///< joint speed limits u_max, rad/s
  /// @brief Joint acceleration limits, rad/s^2 (robot file `qddot_max_deg_s2`): what each servo
  /// can give one joint at the guard pose. Infinite (the default, and the paper's kinematic
  /// model): a joint changes speed at once. The controller's formulation "parry" keeps its
  /// plans within them (docs/controller.md), so that a torque-limited arm can follow.
  Vec6 qddot_max = Vec6::Constant(std::numeric_limits<double>::infinity());
  Vec6 q0 = Vec6::Zero();               ///< guard pose Theta_0, rad
  double sword_length = 0.88;           ///< l, m
  ArmDynamics dynamics;                 ///< masses and torque limits (physics referee only)

  /// @brief The paper's segment lengths as this table uses them, m (docs/kinematics.md).
  std::array<double, 5> segment_lengths() const;
};

/// @brief An arm placed in the world: its description and its (static) base pose.
struct Arm {
  ArmModel model;
  Pose base = Pose::Identity();  ///< world <- frame 0
};

/// @brief Every frame of one arm at one configuration: frames[0] is the base, frames[i] is
/// joint i's frame (world <- frame i); frames[6] is the sword frame G(Theta).
struct ArmFrames {
  std::array<Pose, kJoints + 1> frames;
  /// @brief World-frame axis z_i and origin o_i of joint i (1-based), the twist of that joint.
  Vec3 axis(int joint) const { return frames[joint].linear().col(2); }
  Vec3 origin(int joint) const { return frames[joint].translation(); }
};

/// @brief Forward kinematics for every link frame. Allocation free.
void forward_kinematics(const Arm& arm, const Vec6& q, ArmFrames* out);

/// @brief The sword frame G(Theta) = base * prod g_i (world <- joint 6).
Pose sword_frame(const Arm& arm, const Vec6& q);

/// @brief Jacobian of a world point rigidly attached to frame `link` (1..6): column i is
/// z_i x (p - o_i) for i <= link and zero beyond. The point is given in world coordinates.
Mat36 point_jacobian(const ArmFrames& f, int link, const Vec3& p_world);

/// @brief World positions of the sword base p_b and tip p_t, and their 3x6 Jacobians.
struct SwordPoints {
  Vec3 base = Vec3::Zero();
  Vec3 tip = Vec3::Zero();
  Mat36 d_base = Mat36::Zero();  ///< d base / d Theta
  Mat36 d_tip = Mat36::Zero();   ///< d tip / d Theta
};

/// @brief Sword base and tip in the world, with Jacobians, from precomputed frames.
SwordPoints sword_points(const Arm& arm, const ArmFrames& f);
/// @brief Convenience: forward kinematics then sword_points.
SwordPoints sword_points(const Arm& arm, const Vec6& q);

/// @brief True where every |theta_i| <= q_max_i (+tol).
bool within_joint_limits(const ArmModel& m, const Vec6& q, double tol = 0.0);

}  // namespace engarde
