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

/// The attacker's forward kinematics as the estimators need it, many times per solve: the
/// same modified-DH chain as model/arm.cpp (g_i = Rx(alpha) Tx(a) Rz(theta + offset) Tz(d)),
/// with the twists' sines and cosines computed once and 3x3 products instead of 4x4 ones.
/// Checked against sword_points() in rhe_test (FastKinematicsMatchesTheArmModel).
class SwordKinematics {
 public:
  explicit SwordKinematics(const Arm& arm) : base_(arm.base), l_(arm.model.sword_length) {
    for (int i = 0; i < kJoints; ++i) {
      const DhRow& r = arm.model.dh[i];
      ca_[i] = std::cos(r.alpha);
      sa_[i] = std::sin(r.alpha);
      a_[i] = r.a;
      d_[i] = r.d;
      off_[i] = r.theta_offset;
    }
  }
  /// World tip and base at q; their 3x6 Jacobians when d_tip and d_base are not null.
  void operator()(const Vec6& q, Vec3* tip, Vec3* base, Mat36* d_tip, Mat36* d_base) const {
    Mat3 R = base_.linear();
    Vec3 p = base_.translation();
    Vec3 z[kJoints], o[kJoints];
    for (int i = 0; i < kJoints; ++i) {
      const double ct = std::cos(q[i] + off_[i]), st = std::sin(q[i] + off_[i]);
      Mat3 g;
      g << ct, -st, 0.0,                       //
          st * ca_[i], ct * ca_[i], -sa_[i],  //
          st * sa_[i], ct * sa_[i], ca_[i];
      const Vec3 t(a_[i], -sa_[i] * d_[i], ca_[i] * d_[i]);
      p += R * t;
      R = R * g;
      z[i] = R.col(2);
      o[i] = p;
    }
    *base = p;
    *tip = p + l_ * R.col(2);
    if (d_tip && d_base) {
      for (int i = 0; i < kJoints; ++i) {
        d_tip->col(i) = z[i].cross(*tip - o[i]);
        d_base->col(i) = z[i].cross(*base - o[i]);
      }
    }
  }

 private:
  Pose base_;
  double l_;
  double ca_[kJoints], sa_[kJoints], a_[kJoints], d_[kJoints], off_[kJoints];
};

/// Model of frame f at attacker angles qa. With jacobians = false only the camera-frame points
/// and pixels are computed (what a trust-region step test needs).
inline void model_frame(const Scene& scene, const SwordKinematics& kin, const StoredFrame& f,
                        const Vec6& qa, double z_floor, bool jacobians, FrameModel* m) {
  Vec3 tip, base;
  Mat36 dtip_w, dbase_w;
  kin(qa, &tip, &base, jacobians ? &dtip_w : nullptr, jacobians ? &dbase_w : nullptr);
  m->tip_cam = f.R_cw * (tip - f.c);
  m->base_cam = f.R_cw * (base - f.c);
  if (!jacobians) {
    auto proj = [&](Vec3 p) {
      p.z() = std::max(p.z(), z_floor);
      return scene.camera.project(p);
    };
    m->tip_px = proj(m->tip_cam);
    m->base_px = proj(m->base_cam);
    return;
  }
  const Mat36 dtip = f.R_cw * dtip_w;
  const Mat36 dbase = f.R_cw * dbase_w;
  m->tip_dz = dtip.row(2);
  m->base_dz = dbase.row(2);
  project_point(scene.camera, m->tip_cam, dtip, z_floor, &m->tip_px, &m->tip_J);
  project_point(scene.camera, m->base_cam, dbase, z_floor, &m->base_px, &m->base_J);
}

/// Clamp into the symmetric box [-lim, lim].
inline Vec6 clamp_box(const Vec6& x, const Vec6& lim) { return x.cwiseMax(-lim).cwiseMin(lim); }

}  // namespace engarde::estimation_detail
