#include "engarde/estimation/ekf.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>
#include <vector>

#include "observation.hpp"

namespace engarde {

using estimation_detail::clamp_box;
using estimation_detail::FrameModel;
using estimation_detail::StoredFrame;

namespace {
// One fused frame's share of the divergence test: its NIS and degrees of freedom.
struct NisRecord {
  double time = 0.0;  // s
  double nis = 0.0;   // nu^T S^-1 nu
  int dof = 0;        // pixel rows fused (2 or 4)
};
}  // namespace

bool EkfOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(accel_noise > 0.0) || !std::isfinite(accel_noise)) return fail("accel_noise must be > 0");
  if (!(pixel_noise > 0.0) || !std::isfinite(pixel_noise)) return fail("pixel_noise must be > 0");
  if (!(prior_q_std > 0.0) || !(prior_qdot_std > 0.0)) return fail("prior std. devs must be > 0");
  if (!(t_obs > 0.0) || !std::isfinite(t_obs)) return fail("t_obs must be > 0");
  if (capacity < 1) return fail("capacity must be >= 1");
  if (iterations < 1) return fail("iterations must be >= 1");
  if (!prior_q.allFinite() || !prior_qdot.allFinite()) return fail("prior must be finite");
  if (!(image_margin_px >= 0.0)) return fail("image_margin_px must be >= 0");
  if (!std::isfinite(divergence_z) || !(divergence_factor > 0.0))
    return fail("divergence_z must be finite and divergence_factor > 0");
  return true;
}

EkfOptions EkfOptions::FromSettings(const EstimatorSettings& e, const CameraSettings& camera) {
  EkfOptions o = estimation_detail::window_options<EkfOptions>(e, camera);
  o.accel_noise = e.ekf_q_noise;
  o.pixel_noise = e.ekf_pixel_noise > 0.0 ? e.ekf_pixel_noise
                                           : estimation_detail::default_pixel_noise(camera.noise_px);
  o.iterations = e.ekf_iterations;
  return o;
}

struct EkfEstimator::Impl {
  using Mat2x12 = Eigen::Matrix<double, 2, 12>;
  using Mat12x2 = Eigen::Matrix<double, 12, 2>;

  Scene scene;
  EkfOptions opt;
  estimation_detail::SwordKinematics kin;
  Vec6 q_max, u_max;

  // Frames added but not yet fused, oldest at `head`.
  std::vector<StoredFrame> ring;
  int head = 0, count = 0;
  double newest = -std::numeric_limits<double>::infinity();
  estimation_detail::RejectCounts rejected;

  Vector12 x = Vector12::Zero();
  Matrix12 P = Matrix12::Zero();
  Matrix12 P0 = Matrix12::Zero();  // the prior's covariance, restored on divergence
  double tx = 0.0;  // time of x, s
  AttackerEstimate est;
  // NIS of the frames fused, newest last, for the divergence test over the last T_obs.
  std::vector<NisRecord> nis_ring;
  int nis_head = 0, nis_count = 0;

  Impl(const Scene& sc, const EkfOptions& o) : scene(sc), opt(o), kin(sc.attacker) {
    q_max = scene.attacker.model.q_max;
    u_max = scene.attacker.model.qdot_max;
    ring.resize(opt.capacity);
    nis_ring.resize(opt.capacity);
    x << clamp_box(opt.prior_q, q_max), clamp_box(opt.prior_qdot, u_max);
    P0.diagonal() << Vec6::Constant(opt.prior_q_std * opt.prior_q_std),
        Vec6::Constant(opt.prior_qdot_std * opt.prior_qdot_std);
    P = P0;
    est = predict(0.0);
  }

  void push_nis(double time, double nis, int dof) {
    if (nis_count == opt.capacity) {  // full: forget the oldest (far outside any window)
      nis_head = (nis_head + 1) % opt.capacity;
      --nis_count;
    }
    nis_ring[(nis_head + nis_count) % opt.capacity] = {time, nis, dof};
    ++nis_count;
  }

  // Sum of NIS over its chi-square bound, for the frames fused in [t - T_obs, t].
  double consistency(double t) const {
    double nis = 0.0;
    int dof = 0;
    for (int i = 0; i < nis_count; ++i) {
      const NisRecord& r = nis_ring[(nis_head + i) % opt.capacity];
      if (r.time < t - opt.t_obs - 1e-9 || r.time > t + 1e-9) continue;
      nis += r.nis;
      dof += r.dof;
    }
    if (dof == 0) return 0.0;
    return nis / (opt.divergence_factor * estimation_detail::chi2_bound(dof, opt.divergence_z));
  }

  AttackerEstimate predict(double t) const {
    return attacker_estimate(scene.attacker, t, clamp_box(x.head<6>() + (t - tx) * x.tail<6>(), q_max),
                             x.tail<6>());
  }

  // Constant-velocity prediction with piecewise-constant white acceleration of std. dev. q.
  void propagate(double dt) {
    if (!(dt > 0.0)) return;
    x.head<6>() += dt * x.tail<6>();
    x.head<6>() = clamp_box(x.head<6>(), q_max);
    Matrix12 F = Matrix12::Identity();
    F.topRightCorner<6, 6>().diagonal().setConstant(dt);
    P = F * P * F.transpose();
    const double q2 = opt.accel_noise * opt.accel_noise;
    for (int i = 0; i < kJoints; ++i) {
      P(i, i) += q2 * dt * dt * dt * dt / 4.0;
      P(i, 6 + i) += q2 * dt * dt * dt / 2.0;
      P(6 + i, i) += q2 * dt * dt * dt / 2.0;
      P(6 + i, 6 + i) += q2 * dt * dt;
    }
  }

  // Measurement update with every point seen in frame f, stacked (2 or 4 rows). With
  // opt.iterations > 1 this is the iterated EKF: Gauss-Newton on the frame's MAP problem,
  //   x_{i+1} = x^- + K_i (z - h(x_i) - H_i (x^- - x_i)),
  // relinearising at each iterate; iterations = 1 is the textbook EKF. Returns the number of
  // points fused and adds their squared innovations and post-update residuals (px^2); records
  // the frame's NIS (of the first linearisation, the filter's prediction) for the divergence test.
  int fuse_frame(const StoredFrame& f, double* innov2, double* resid2) {
    using MatZ = Eigen::Matrix<double, Eigen::Dynamic, 12, 0, 4, 12>;
    using VecZ = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, 4, 1>;
    using MatS = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, 4, 4>;
    using MatK = Eigen::Matrix<double, 12, Eigen::Dynamic, 0, 12, 4>;
    const Vector12 x_prior = x;
    // Measurement noise per row: (pixel_noise / confidence)^2 (observation.hpp, point_weights).
    const estimation_detail::PointWeights c = estimation_detail::point_weights(f.pixels, opt.weigh_confidence);
    const double r2 = opt.pixel_noise * opt.pixel_noise;
    VecZ R;  // diagonal of the measurement covariance, px^2
    MatZ H;
    VecZ z, hx;
    MatK K;
    int n = 0;
    bool use_tip = false, use_base = false;
    for (int it = 0; it < opt.iterations; ++it) {
      FrameModel m;
      estimation_detail::model_frame(scene, kin, f, x.head<6>(), 0.5 * scene.camera.eps_min, true,
                                     &m);
      if (it == 0) {
        // A point predicted too close to (or behind) the camera cannot be linearised: skip it.
        use_tip = f.pixels.tip_seen && m.tip_cam.z() >= scene.camera.eps_min;
        use_base = f.pixels.base_seen && m.base_cam.z() >= scene.camera.eps_min;
        n = 2 * (int(use_tip) + int(use_base));
        if (n == 0) return 0;
        H.setZero(n, 12);
        z.resize(n);
        hx.resize(n);
        R.resize(n);
        if (use_tip) R.head<2>().setConstant(r2 / (c.tip * c.tip));
        if (use_base) R.tail<2>().setConstant(r2 / (c.base * c.base));
      }
      int row = 0;
      if (use_tip) {
        z.segment<2>(row) = f.pixels.tip;
        hx.segment<2>(row) = m.tip_px;
        H.block<2, 6>(row, 0) = m.tip_J;
        row += 2;
      }
      if (use_base) {
        z.segment<2>(row) = f.pixels.base;
        hx.segment<2>(row) = m.base_px;
        H.block<2, 6>(row, 0) = m.base_J;
      }
      const MatK PHt = P * H.transpose();
      MatS S = H * PHt;
      S.diagonal() += R;
      const MatS S_inv = S.inverse();
      if (it == 0) {
        const VecZ nu = z - hx;
        *innov2 += nu.squaredNorm();
        push_nis(f.time, nu.dot(S_inv * nu), n);
      }
      K = PHt * S_inv;
      x = x_prior + K * (z - hx - H * (x_prior - x));
      x.head<6>() = clamp_box(x.head<6>(), q_max);
      x.tail<6>() = clamp_box(x.tail<6>(), u_max);
    }
    // Joseph form keeps P symmetric positive semi-definite in finite precision.
    const Matrix12 IKH = Matrix12::Identity() - K * H;
    P = IKH * P * IKH.transpose() + K * R.asDiagonal() * K.transpose();
    FrameModel m;
    estimation_detail::model_frame(scene, kin, f, x.head<6>(), 0.5 * scene.camera.eps_min, false,
                                   &m);
    if (use_tip) *resid2 += (f.pixels.tip - m.tip_px).squaredNorm();
    if (use_base) *resid2 += (f.pixels.base - m.base_px).squaredNorm();
    return n / 2;
  }
};

EkfEstimator::EkfEstimator(const Scene& scene, const EkfOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument("EkfOptions: " + err);
  impl_ = std::make_unique<Impl>(scene, options);
}

EkfEstimator::~EkfEstimator() = default;

const EkfOptions& EkfEstimator::options() const { return impl_->opt; }
const EkfEstimator::Vector12& EkfEstimator::state() const { return impl_->x; }
const EkfEstimator::Matrix12& EkfEstimator::covariance() const { return impl_->P; }
double EkfEstimator::state_time() const { return impl_->tx; }

bool EkfEstimator::add_frame(const Frame& frame) {
  Impl& m = *impl_;
  if (!m.rejected.take(estimation_detail::classify_frame(frame, m.newest, m.scene.camera,
                                                         m.opt.image_margin_px)))
    return false;
  m.newest = frame.time;
  if (m.count == m.opt.capacity) {  // full: drop the oldest unfused frame
    m.head = (m.head + 1) % m.opt.capacity;
    --m.count;
  }
  m.ring[(m.head + m.count) % m.opt.capacity] = estimation_detail::store_frame(m.scene, frame);
  ++m.count;
  return true;
}

AttackerEstimate EkfEstimator::predict(double t) const {
  if (!std::isfinite(t)) return impl_->est;
  return impl_->predict(t);
}

const AttackerEstimate& EkfEstimator::update(double t, EstimatorSummary* summary) {
  Impl& m = *impl_;
  const auto start = std::chrono::steady_clock::now();
  EstimatorSummary s;
  m.rejected.move_to(&s);
  if (!std::isfinite(t)) {
    s.status = EstimatorStatus::kFailed;
    s.message = "non-finite time: estimate unchanged";
  } else {
    const Vector12 x_backup = m.x;
    const Matrix12 P_backup = m.P;
    const double tx_backup = m.tx;
    double innov2 = 0.0, resid2 = 0.0;
    int points = 0, frames_fused = 0;
    // Frames older than the filter state (possible only before the first fused frame, when the
    // prior's time is 0 and a frame is stamped earlier) are fused without propagating back.
    while (m.count > 0 && m.ring[m.head].time <= t + 1e-9) {
      const StoredFrame& f = m.ring[m.head];
      m.propagate(f.time - m.tx);
      m.tx = std::max(m.tx, f.time);
      const int fused = m.fuse_frame(f, &innov2, &resid2);
      points += fused;
      if (fused > 0) ++frames_fused;
      if (fused > 0 && f.time >= t - m.opt.t_obs - 1e-9) ++s.frames_used;
      m.head = (m.head + 1) % m.opt.capacity;
      --m.count;
    }
    if (!m.x.allFinite() || !m.P.allFinite()) {
      // Never hand out NaN: restore the filter and predict.
      m.x = x_backup;
      m.P = P_backup;
      m.tx = tx_backup;
      m.nis_count = 0;  // the NIS history held the discarded frames' too
      s.status = EstimatorStatus::kFailed;
      s.message = "non-finite filter state: frames discarded, predicted";
    } else if (points > 0 && (s.consistency = m.consistency(t)) > 1.0) {
      // The innovations are far larger than the filter's own covariance says they can be: it
      // has become overconfident and stopped listening to the pixels. The classic cure: keep
      // the state (it holds everything fused so far) and give it back the prior's covariance,
      // so the next frames pull it again, as at the start.
      m.P = m.P0;
      m.nis_count = 0;
      s.status = EstimatorStatus::kDiverged;
      char b[160];
      std::snprintf(b, sizeof b,
                    "ekf diverged: NIS over the window %.3g times its limit; covariance reset to "
                    "the prior's",
                    s.consistency);
      s.message = b;
    } else if (points > 0) {
      s.status = EstimatorStatus::kSolved;
      s.message = "ekf: " + std::to_string(points) + " points in " + std::to_string(frames_fused) +
                  " frames fused";
    } else {
      s.status = EstimatorStatus::kPredicted;
      s.message = "no point seen since the last update: predicted";
    }
    s.iterations = frames_fused * m.opt.iterations;  // linearised measurement updates
    s.initial_cost = innov2;  // sum of squared innovations, px^2
    s.final_cost = resid2;    // sum of squared post-update residuals, px^2
    s.residual_rms_px = points > 0 ? std::sqrt(resid2 / points) : 0.0;
    m.est = m.predict(t);
  }
  s.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary) *summary = std::move(s);
  return m.est;
}

}  // namespace engarde
