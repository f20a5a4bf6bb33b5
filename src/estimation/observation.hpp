#pragma once
// Internal to src/estimation: what the RHE and the EKF share about one camera frame. The
// measurement model is the one of eq. (rhe): q_j = G_cam^{-1}(Theta_d) G_a(Theta_a) p_j and
// [q_j]_z q^_j = K Pi_0 q_j.
#include <algorithm>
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
/// So are those with a non-finite confidence of a point marked seen.
inline bool frame_is_finite(const Frame& f) {
  if (!std::isfinite(f.time) || !f.q_defender.allFinite()) return false;
  if (f.pixels.tip_seen && !(f.pixels.tip.allFinite() && std::isfinite(f.pixels.tip_confidence)))
    return false;
  if (f.pixels.base_seen && !(f.pixels.base.allFinite() && std::isfinite(f.pixels.base_confidence)))
    return false;
  return true;
}

/// The confidence model (docs/estimator.md, "Confidence"): a point seen with confidence c has
/// pixel noise sigma / c, i.e. its pixel error counts c times, its squared error c^2 times. c is
/// taken into [kMinConfidence, 1]: a point marked seen with confidence 0 (or below) still
/// counts, as one 20 times noisier than a sure one, and above 1 is as sure as the ideal camera.
constexpr double kMinConfidence = 0.05;
inline double point_weight(double confidence) { return std::clamp(confidence, kMinConfidence, 1.0); }

/// The weights an estimator gives the tip's and the base's pixel errors in a frame: their
/// confidences (point_weight) when it weighs by confidence, else 1.
struct PointWeights {
  double tip = 1.0, base = 1.0;
};
inline PointWeights point_weights(const SwordPixels& p, bool weigh_confidence) {
  if (!weigh_confidence) return {};
  return {point_weight(p.tip_confidence), point_weight(p.base_confidence)};
}

/// Why add_frame refuses a frame, in the order the checks are made (a frame is counted once).
enum class FrameFault { kNone, kNonFinite, kOutOfOrder, kOutsideImage };

/// The pixel margin beyond the sensor's edge within which a point marked seen is still taken:
/// the simulated camera adds its Gaussian noise after deciding a point is on the sensor, so a
/// point at the edge may land up to a few sigma outside. 5 sigma (a 1-D tail of 3e-7) plus 1 px.
inline double image_margin_px(double noise_px) { return 1.0 + 5.0 * noise_px; }

/// The pixel noise an estimator assumes when the scenario gives none of its own: the camera's,
/// floored at 0.5 px so that a noiseless scenario does not make the weights singular.
inline double default_pixel_noise(double noise_px) { return std::max(noise_px, 0.5); }

/// Frames an estimator keeps: a few windows' worth (4 T_obs) however fast the camera runs, and
/// at least 64.
inline int frame_capacity(double t_obs, double frame_period) {
  return std::max(64, 4 * static_cast<int>(std::ceil(t_obs / frame_period)) + 8);
}

/// What the RHE's and the EKF's options take alike from the settings: the window T_obs, the
/// prior and the confidence weights, and from the camera the frame buffer's size and the image
/// margin.
template <class Options>
Options window_options(const EstimatorSettings& e, const CameraSettings& camera) {
  Options o;
  o.t_obs = e.t_obs;
  o.prior_q = e.prior_q;
  o.prior_qdot = e.prior_qdot;
  o.capacity = frame_capacity(e.t_obs, camera.frame_period);
  o.image_margin_px = image_margin_px(camera.noise_px);
  o.weigh_confidence = e.weigh_confidence;
  return o;
}

/// True when a point marked seen at centred pixel px is on the sensor, grown by margin_px.
inline bool on_image(const PinholeCamera& cam, const Vec2& px, double margin_px) {
  return std::abs(px.x()) <= 0.5 * cam.width_px + margin_px &&
         std::abs(px.y()) <= 0.5 * cam.height_px + margin_px;
}

inline FrameFault classify_frame(const Frame& f, double newest, const PinholeCamera& cam,
                                 double margin_px) {
  if (!frame_is_finite(f)) return FrameFault::kNonFinite;
  if (f.time < newest) return FrameFault::kOutOfOrder;
  if ((f.pixels.tip_seen && !on_image(cam, f.pixels.tip, margin_px)) ||
      (f.pixels.base_seen && !on_image(cam, f.pixels.base, margin_px)))
    return FrameFault::kOutsideImage;
  return FrameFault::kNone;
}

/// Frames refused since the last update, by kind; moved into the next EstimatorSummary.
struct RejectCounts {
  int non_finite = 0, out_of_order = 0, outside_image = 0;
  /// Counts a refusal; false when the frame is refused.
  bool take(FrameFault fault) {
    switch (fault) {
      case FrameFault::kNone: return true;
      case FrameFault::kNonFinite: ++non_finite; break;
      case FrameFault::kOutOfOrder: ++out_of_order; break;
      case FrameFault::kOutsideImage: ++outside_image; break;
    }
    return false;
  }
  void move_to(EstimatorSummary* s) {
    s->frames_non_finite = non_finite;
    s->frames_out_of_order = out_of_order;
    s->frames_outside_image = outside_image;
    s->frames_rejected = non_finite + out_of_order + outside_image;
    *this = RejectCounts{};
  }
};

/// Upper chi-square quantile with `dof` degrees of freedom: the value a chi-square variable
/// exceeds with probability 1 - p, for the standard normal quantile z of p (Wilson-Hilferty).
/// At z = 4.753 (p = 1 - 1e-6) it is 10 % above the exact quantile for dof = 2, 2 % for 10 and
/// 0.5 % for 40: never below it, so the test it bounds errs towards fewer alarms.
inline double chi2_bound(double dof, double z) {
  if (!(dof > 0.0)) return 0.0;
  const double a = 2.0 / (9.0 * dof);
  const double c = 1.0 - a + z * std::sqrt(a);
  return dof * c * c * c;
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
