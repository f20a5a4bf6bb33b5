// The RHE's solves (docs/estimator.md): the frame buffer, the solve of each window warm from the
// last solution (and cold from the prior when that diverges), the divergence test, and the
// solution and estimate kept between updates. The problem itself: rhe_problem.cpp.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "rhe_impl.hpp"

namespace engarde {
namespace {

using estimation_detail::clamp_box;
using rhe_detail::Matrix12;
using Vec6Map = Eigen::Map<Vec6>;

}  // namespace

void RheEstimator::Impl::reset_estimate() {
  have_solution = false;
  recovering = false;
  arrival_reset = false;
  est = attacker_estimate(scene.attacker, 0.0, clamp_box(opt.prior_q, scene.attacker.model.q_max),
                          clamp_box(opt.prior_qdot, scene.attacker.model.qdot_max));
}

AttackerEstimate RheEstimator::Impl::predict(double t) const {
  if (!std::isfinite(t)) return est;
  return attacker_estimate(scene.attacker, t,
                           clamp_box(est.q + (t - est.time) * est.qdot, scene.attacker.model.q_max),
                           est.qdot);
}

// The start of a solve: the last solution propagated (warm), or the prior (cold, or before
// any solution).
void RheEstimator::Impl::initial_guess(double t0, Vec6* xi0, Vec6* u0, bool cold) const {
  if (have_solution && !cold) {
    *xi0 = xi_sol + (t0 - t0_sol) * u_sol;  // previous estimate propagated to the new window
    *u0 = u_sol;
  } else {
    *xi0 = opt.prior_q;
    *u0 = opt.prior_qdot;
  }
  (*xi0)[5] = opt.prior_q[5];  // theta_6 is unobservable: held at the prior
  *xi0 = clamp_box(*xi0, scene.attacker.model.q_max);
  *u0 = clamp_box(*u0, scene.attacker.model.qdot_max);
}

RheEstimator::RheEstimator(const Scene& scene, const RheOptions& options) {
  std::string err;
  if (!options.IsValid(&err)) throw std::invalid_argument("RheOptions: " + err);
  impl_ = std::make_unique<Impl>(scene, options);
}

RheEstimator::~RheEstimator() = default;

const RheOptions& RheEstimator::options() const { return impl_->opt; }

bool RheEstimator::add_frame(const Frame& frame) {
  Impl& m = *impl_;
  if (!m.rejected.take(estimation_detail::classify_frame(frame, m.newest, m.scene.camera,
                                                         m.opt.image_margin_px)))
    return false;
  m.newest = frame.time;
  if (m.count == m.opt.capacity) {  // full: drop the oldest
    m.head = (m.head + 1) % m.opt.capacity;
    --m.count;
  }
  m.ring[(m.head + m.count) % m.opt.capacity] = estimation_detail::store_frame(m.scene, frame);
  ++m.count;
  return true;
}

void RheEstimator::reset() { impl_->reset_estimate(); }

void RheEstimator::set_warm_start(double t0, const Vec6& xi, const Vec6& u) {
  Impl& m = *impl_;
  m.have_solution = true;
  m.t0_sol = t0;
  m.t_sol = t0 + m.opt.t_obs;
  m.xi_sol = xi;
  m.u_sol = u;
  m.info_sol = m.prior_info();  // a warm start carries the prior's confidence
  m.arrival_reset = false;
  m.est = attacker_estimate(m.scene.attacker, t0 + m.opt.t_obs,
                            clamp_box(xi + m.opt.t_obs * u, m.scene.attacker.model.q_max), u);
}

RheEstimator::Vector12 RheEstimator::solution() const {
  Vector12 x;
  if (impl_->have_solution) {
    x << impl_->xi_sol, impl_->u_sol;
  } else {
    x << impl_->opt.prior_q, impl_->opt.prior_qdot;
  }
  return x;
}

int RheEstimator::load_window(double t) { return impl_->load_window(t); }

AttackerEstimate RheEstimator::predict(double t) const { return impl_->predict(t); }

const AttackerEstimate& RheEstimator::update(double t, EstimatorSummary* summary) {
  Impl& m = *impl_;
  const auto start = std::chrono::steady_clock::now();
  EstimatorSummary s;
  m.rejected.move_to(&s);
  auto finish = [&]() -> const AttackerEstimate& {
    s.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (summary) *summary = std::move(s);
    return m.est;
  };
  if (!std::isfinite(t)) {
    s.status = EstimatorStatus::kFailed;
    s.message = "non-finite time: estimate unchanged";
    return finish();
  }

  const bool paper = !m.arrival_formulation();
  const int both = m.load_window(t);
  s.frames_used = m.window_frames_used;
  const double t0 = t - m.opt.t_obs;
  Vec6 xi0, u0;
  m.initial_guess(t0, &xi0, &u0);

  if (paper && both < m.opt.min_frames) {
    // Eq. (rhe) with too few observations to determine xi and u_a: propagate the last estimate.
    m.est = m.predict(t);
    s.status = EstimatorStatus::kPredicted;
    s.message = std::to_string(both) + " frames with both points seen in the window (min_frames " +
                std::to_string(m.opt.min_frames) + "): predicted from the last estimate";
    return finish();
  }
  if (!paper && m.window_frames_used == 0) {
    m.est = m.predict(t);
    s.status = EstimatorStatus::kPredicted;
    s.message = "no point seen in the window: predicted from the last estimate";
    return finish();
  }

  // One Ceres solve from (x0, v0); false when its result is unusable.
  const bool warm = m.have_solution;
  auto solve = [&](const Vec6& x0, const Vec6& v0, Vec6* x, Vec6* v) {
    Vec6Map{m.xi} = x0;
    Vec6Map{m.u} = v0;
    ceres::Solve(m.solver_options, &m.problem, &m.solver_summary);
    const ceres::Solver::Summary& cs = m.solver_summary;
    *x = Vec6Map(m.xi);
    *v = Vec6Map(m.u);
    s.iterations += cs.num_successful_steps + cs.num_unsuccessful_steps;
    return cs.IsSolutionUsable() && x->allFinite() && v->allFinite() && std::isfinite(cs.final_cost);
  };
  // Divergence test: the squared reprojection errors (px^2 / pixel_noise^2; in the arrival
  // formulation the robust loss of them, which is what it minimises) of the points seen in the
  // window at (x, v), over divergence_factor times their chi-square bound; 10 degrees of
  // freedom go to the fit (xi_1..5, u_1..5). Also gives the RMS reprojection error, px.
  auto consistency = [&](const Vec6& x, const Vec6& v, double* rms) {
    int points = 0;
    double robust = 0.0;
    *rms = m.rms_px(x, v, &points, &robust);
    const double chi2 = robust / (m.opt.pixel_noise * m.opt.pixel_noise);
    return chi2 / (m.opt.divergence_factor *
                   estimation_detail::chi2_bound(std::max(1, 2 * points - 10), m.opt.divergence_z));
  };
  auto termination = [&] {
    return std::string(ceres::TerminationTypeToString(m.solver_summary.termination_type));
  };

  Vec6 xi, u;
  const bool usable = solve(xi0, u0, &xi, &u);
  // Ceres minimises 1/2 sum r^2; the summary reports eq. (rhe)'s J = sum r^2 (px^2 ms).
  s.initial_cost = 2.0 * m.solver_summary.initial_cost;
  s.final_cost = 2.0 * m.solver_summary.final_cost;
  if (!usable) {
    m.est = m.predict(t);
    s.status = EstimatorStatus::kFailed;
    s.message = "ceres: " + m.solver_summary.message + "; predicted from the last estimate";
    return finish();
  }
  double rms = 0.0;
  s.consistency = consistency(xi, u, &rms);
  std::string how = "ceres: " + termination();
  Matrix12 info_used = m.arrival_info;
  if (warm && (!(s.consistency <= 1.0) || m.recovering)) {
    // The warm start may have led into a wrong basin (or starts from a diverged estimate): one
    // cold solve from the prior too. Eq. (rhe): the lower cost J wins. Arrival formulation:
    // the cold solve also takes the prior's arrival cost (the warm one carries the wrong
    // basin), so the two costs differ and the one closer to its pixels wins.
    Vec6 xi_c, u_c, xp, up;
    m.initial_guess(t0, &xp, &up, /*cold=*/true);
    const double warm_initial = s.initial_cost, warm_final = s.final_cost;
    const Vector12 warm_mean = m.arrival.mean;
    if (!paper) {
      Vector12 mean;
      mean << xp, up;
      m.set_arrival(mean, m.prior_info());
    }
    double rms_c = 0.0, consistency_c = 0.0;
    bool better = solve(xp, up, &xi_c, &u_c);
    if (better) {
      consistency_c = consistency(xi_c, u_c, &rms_c);
      better = paper ? 2.0 * m.solver_summary.final_cost < warm_final
                     : consistency_c < s.consistency;
    }
    if (better) {
      xi = xi_c, u = u_c;
      s.consistency = consistency_c;
      rms = rms_c;
      s.initial_cost = 2.0 * m.solver_summary.initial_cost;
      s.final_cost = 2.0 * m.solver_summary.final_cost;
      info_used = m.arrival_info;
      how = "ceres: " + termination() +
            (paper ? " (cold from the prior, below the warm start's cost)"
                   : " (cold from the prior, closer to the pixels than the warm start)");
    } else {
      s.initial_cost = warm_initial;
      s.final_cost = warm_final;
      if (!paper) m.set_arrival(warm_mean, info_used);
    }
  }
  if (!(s.consistency <= 1.0)) {
    // No solve explains the window: a wrong basin, or a window the constant-u_a model does not
    // fit (a switch). Keep whichever is closer to its pixels: the solution or the last estimate
    // propagated (Theta_a linear in tau, as in the window).
    const Vec6 u_last = m.est.qdot, xi_last = m.est.q + (t0 - m.est.time) * u_last;
    double rms_last = 0.0;
    consistency(xi_last, u_last, &rms_last);
    s.status = EstimatorStatus::kDiverged;
    m.recovering = true;
    m.arrival_reset = true;
    char b[240];
    if (rms_last < rms) {
      m.est = m.predict(t);
      s.residual_rms_px = rms_last;
      std::snprintf(b, sizeof b,
                    "%s, but diverged: reprojection RMS %.3g px, %.3g times its limit; the last "
                    "estimate (%.3g px) is kept",
                    how.c_str(), rms, s.consistency, rms_last);
      s.message = b;
      return finish();
    }
    std::snprintf(b, sizeof b,
                  "%s, but diverged: reprojection RMS %.3g px, %.3g times its limit (the last "
                  "estimate: %.3g px)",
                  how.c_str(), rms, s.consistency, rms_last);
    how = b;
  } else {
    s.status = EstimatorStatus::kSolved;
    m.recovering = false;
    m.arrival_reset = false;
  }
  m.have_solution = true;
  m.t0_sol = t0;
  m.t_sol = t;
  m.xi_sol = xi;
  m.u_sol = u;
  m.info_sol = info_used;
  // Output, issue item 5: Theta_a(t) = xi + T_obs u_a and the sword it implies.
  m.est = attacker_estimate(m.scene.attacker, t,
                            clamp_box(xi + m.opt.t_obs * u, m.scene.attacker.model.q_max), u);
  s.residual_rms_px = rms;
  if (!paper) {
    char b[96];
    std::snprintf(b, sizeof b, "; %d frames (%d with both points)", m.window_frames_used,
                  m.window_both);
    how += b;
  }
  s.message = how;
  return finish();
}

}  // namespace engarde
