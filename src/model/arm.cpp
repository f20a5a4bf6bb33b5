#include "engarde/model/arm.hpp"

namespace engarde {
namespace {

// g_i(theta) = Rx(alpha) Tx(a) Rz(theta + offset) Tz(d), written out so no temporaries are made.
Pose dh_transform(const DhRow& r, double theta) {
  const double ca = std::cos(r.alpha), sa = std::sin(r.alpha);
  const double ct = std::cos(theta + r.theta_offset), st = std::sin(theta + r.theta_offset);
  Pose g;
  g.matrix() << ct, -st, 0, r.a,            //
      st * ca, ct * ca, -sa, -sa * r.d,  //
      st * sa, ct * sa, ca, ca * r.d,    //
      0, 0, 0, 1;
  return g;
}

}  // namespace

std::array<double, 5> ArmModel::segment_lengths() const {
  // [a_1, a_2, d_4, a_3, d_6] in the paper's order [50 250 300 75 80] mm (docs/kinematics.md).
  return {dh[1].a, dh[2].a, dh[3].d, dh[3].a, dh[5].d};
}

void forward_kinematics(const Arm& arm, const Vec6& q, ArmFrames* out) {
  out->frames[0] = arm.base;
  for (int i = 0; i < kJoints; ++i) {
    out->frames[i + 1] = out->frames[i] * dh_transform(arm.model.dh[i], q[i]);
  }
}

Pose sword_frame(const Arm& arm, const Vec6& q) {
  ArmFrames f;
  forward_kinematics(arm, q, &f);
  return f.frames[kJoints];
}

Mat36 point_jacobian(const ArmFrames& f, int link, const Vec3& p_world) {
  Mat36 J = Mat36::Zero();
  for (int i = 1; i <= link; ++i) J.col(i - 1) = f.axis(i).cross(p_world - f.origin(i));
  return J;
}

SwordPoints sword_points(const Arm& arm, const ArmFrames& f) {
  SwordPoints s;
  const Pose& G = f.frames[kJoints];
  s.base = G.translation();
  s.tip = G.translation() + arm.model.sword_length * G.linear().col(2);
  s.d_base = point_jacobian(f, kJoints, s.base);
  s.d_tip = point_jacobian(f, kJoints, s.tip);
  return s;
}

SwordPoints sword_points(const Arm& arm, const Vec6& q) {
  ArmFrames f;
  forward_kinematics(arm, q, &f);
  return sword_points(arm, f);
}

bool within_joint_limits(const ArmModel& m, const Vec6& q, double tol) {
  return ((q.array().abs() - m.q_max.array()) <= tol).all();
}

}  // namespace engarde
