#pragma once
// Internal to src/estimation: what the RHE and the EKF share about one camera frame. The
// measurement model is the one of eq. (rhe): q_j = G_cam^{-1}(Theta_d) G_a(Theta_a) p_j and
// [q_j]_z q^_j = K Pi_0 q_j.
#include <cmath>

#include "engarde/estimation/estimator.hpp"

namespace engarde::estimation_detail {

/// A frame as stored: the camera pose (world <- camera) is computed once, when it is added.
struct StoredFrame {
  double time = 0.0;     // s
  Mat3 R_cw = Mat3::Identity();  // camera <- world rotation, G_cam^{-1} linear part
  Vec3 c = Vec3::Zero();         // camera origin in the world, m
  SwordPixels pixels;
};

/// Frames with non-finite time, defender angles, or pixels of a point marked seen are refused.
/// Pixels of a point not seen are ignored (a source may leave NaN there).
inline bool frame_is_finite(const Frame& f) {
  if (!std::isfinite(f.time) || !f.q_defender.allFinite()) return false;
  if (f.pixels.tip_seen && !f.pixels.tip.allFinite()) return false;
  if (f.pixels.base_seen && !f.pixels.base.allFinite()) return false;
  return true;
}

inline StoredFrame store_frame(const Scene& scene, const Frame& f) {
  ArmFrames df;
  forward_kinematics(scene.defender, f.q_defender, &df);
  const Pose Gc = scene.camera_pose(df);
  StoredFrame s;
  s.time = f.time;
  s.R_cw = Gc.linear().transpose();
  s.c = Gc.translation();
  s.pixels = f.pixels;
  return s;
}

/// Model of one frame at attacker angles Theta_a: camera-frame tip and base, their pixels and
/// d pixel / d Theta_a (2x6), and d depth / d Theta_a (1x6). Allocation free.
struct FrameModel {
  Vec3 tip_cam = Vec3::Zero(), base_cam = Vec3::Zero();
  Vec2 tip_px = Vec2::Zero(), base_px = Vec2::Zero();
  Mat26 tip_J = Mat26::Zero(), base_J = Mat26::Zero();
  Eigen::Matrix<double, 1, 6> tip_dz = Eigen::Matrix<double, 1, 6>::Zero();
  Eigen::Matrix<double, 1, 6> base_dz = Eigen::Matrix<double, 1, 6>::Zero();
};

/// Projection with the depth floored at z_floor > 0: only reached far inside the infeasible
/// side of the depth constraint, where it keeps the cost finite instead of dividing by ~0.
inline void project_point(const PinholeCamera& cam, const Vec3& p, const Mat36& dp, double z_floor,
                          Vec2* px, Mat26* J) {
  Vec3 q = p;
  Mat36 dq = dp;
  if (q.z() < z_floor) {
    q.z() = z_floor;
    dq.row(2).setZero();
  }
  *px = cam.project(q);
  *J = cam.project_jacobian(q) * dq;
}

inline void model_frame(const Scene& scene, const StoredFrame& f, const Vec6& qa, double z_floor,
                        FrameModel* m) {
  ArmFrames af;
  forward_kinematics(scene.attacker, qa, &af);
  const SwordPoints sw = sword_points(scene.attacker, af);
  m->tip_cam = f.R_cw * (sw.tip - f.c);
  m->base_cam = f.R_cw * (sw.base - f.c);
  const Mat36 dtip = f.R_cw * sw.d_tip;
  const Mat36 dbase = f.R_cw * sw.d_base;
  m->tip_dz = dtip.row(2);
  m->base_dz = dbase.row(2);
  project_point(scene.camera, m->tip_cam, dtip, z_floor, &m->tip_px, &m->tip_J);
  project_point(scene.camera, m->base_cam, dbase, z_floor, &m->base_px, &m->base_J);
}

/// Clamp into the symmetric box [-lim, lim].
inline Vec6 clamp_box(const Vec6& x, const Vec6& lim) { return x.cwiseMax(-lim).cwiseMin(lim); }

}  // namespace engarde::estimation_detail
