#include "engarde/estimation/rhe.hpp"

#include <ceres/ceres.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <limits>
#include <stdexcept>
#include <vector>

#include "observation.hpp"

namespace engarde {
namespace {

using estimation_detail::clamp_box;
using estimation_detail::FrameModel;
using estimation_detail::StoredFrame;
using Mat66R = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
using Vec6Map = Eigen::Map<Vec6>;
using Vec6CMap = Eigen::Map<const Vec6>;

// One frame of the window as the cost sees it; refilled by load_window, read by FrameCost.
struct Slot {
  bool active = false;
  double dt = 0.0;      // tau_k - (t - T_obs), s
  double sqrt_w = 0.0;  // sqrt(h lambda_k), sqrt(ms)
  const StoredFrame* frame = nullptr;
};

// What every cost function needs, fixed at construction.
struct Shared {
  const Scene* scene = nullptr;
  const estimation_detail::SwordKinematics* kin = nullptr;
  double sqrt_penalty = 0.0;  // sqrt(penalty_weight)
  double eps_min = 0.05;      // m
  double z_floor = 0.025;     // m, projection floor (observation.hpp)
};

// Residuals of one frame (eq. (rhe) integrand at tau_k), Theta_a(tau_k) = xi + dt u_a:
//   r[0:2] = sqrt(h lambda_k) (q^_t - p^_t),  r[2:4] = same for the base (zero if not seen),
//   r[4], r[5] = sqrt(mu) max(0, eps_min - [q_j]_z) for tip and base seen (depth constraint).
class FrameCost final : public ceres::SizedCostFunction<6, 6, 6> {
 public:
  FrameCost(const Shared* shared, const Slot* slot) : sh_(shared), slot_(slot) {}

  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Eigen::Map<Vec6> r(residuals);
    r.setZero();
    Mat66R J = Mat66R::Zero();  // d r / d Theta_a
    if (slot_->active) {
      const Vec6 qa = Vec6CMap(p[0]) + slot_->dt * Vec6CMap(p[1]);
      FrameModel m;
      const bool want_j = jacobians && (jacobians[0] || jacobians[1]);
      estimation_detail::model_frame(*sh_->scene, *sh_->kin, *slot_->frame, qa, sh_->z_floor,
                                     want_j, &m);
      const SwordPixels& obs = slot_->frame->pixels;
      const double w = slot_->sqrt_w, mu = sh_->sqrt_penalty;
      if (obs.tip_seen) {
        r.segment<2>(0) = w * (m.tip_px - obs.tip);
        J.block<2, 6>(0, 0) = w * m.tip_J;
        if (m.tip_cam.z() < sh_->eps_min) {
          r[4] = mu * (sh_->eps_min - m.tip_cam.z());
          J.row(4) = -mu * m.tip_dz;
        }
      }
      if (obs.base_seen) {
        r.segment<2>(2) = w * (m.base_px - obs.base);
        J.block<2, 6>(2, 0) = w * m.base_J;
        if (m.base_cam.z() < sh_->eps_min) {
          r[5] = mu * (sh_->eps_min - m.base_cam.z());
          J.row(5) = -mu * m.base_dz;
        }
      }
    }
    if (jacobians) {
      if (jacobians[0]) Eigen::Map<Mat66R>{jacobians[0]} = J;
      if (jacobians[1]) Eigen::Map<Mat66R>{jacobians[1]} = slot_->dt * J;
    }
    return true;
  }

 private:
  const Shared* sh_;
  const Slot* slot_;
};

// alpha1 integral of eq. (rhe) with constant u_a: alpha1 T_obs ||u_a||^2 in (px^2 ms) with u_a
// in rad/ms, i.e. r = sqrt(alpha1 T_obs[ms]) * time_unit * u_a[rad/s].
class VelocityCost final : public ceres::SizedCostFunction<6, 6> {
 public:
  explicit VelocityCost(double scale) : c_(scale) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    Eigen::Map<Vec6>{residuals} = c_ * Vec6CMap(p[0]);
    if (jacobians && jacobians[0]) Eigen::Map<Mat66R>{jacobians[0]} = c_ * Mat66R::Identity();
    return true;
  }

 private:
  double c_;
};

// Bounds of eq. (rhe): Theta_a(tau) in [-Theta_max, Theta_max] on the window and u_a in
// [-u_max, u_max]. Theta_a is linear in tau, so the angle bound holds on the whole window iff it
// holds at both ends, xi and xi + T_obs u_a. Each bound is a one-sided quadratic penalty
// r = sqrt(mu) * (distance outside the bound), zero inside: smooth (C1), and unable to move a
// minimiser that satisfies the bounds, even one on a bound (Example 1's u_3 = -u_max,3).
//   r[0:6] start angles, r[6:12] end angles (rad), r[12:18] T_obs * u_a (rad).
// Ceres' own parameter bounds were tried first: its projected trust-region steps stall for
// tens of iterations when the optimum lies on a bound, so they are not used.
class BoundsCost final : public ceres::SizedCostFunction<18, 6, 6> {
 public:
  BoundsCost(const Shared* shared, const Vec6& q_max, const Vec6& u_max, double t_obs)
      : sh_(shared), q_max_(q_max), u_max_(u_max), t_obs_(t_obs) {}
  bool Evaluate(double const* const* p, double* residuals, double** jacobians) const override {
    const Vec6CMap xi(p[0]), u(p[1]);
    const Vec6 q_end = xi + t_obs_ * u;
    Eigen::Map<Eigen::Matrix<double, 18, 1>> r(residuals);
    Eigen::Matrix<double, 18, 6, Eigen::RowMajor> Jx, Ju;
    Jx.setZero();
    Ju.setZero();
    const double mu = sh_->sqrt_penalty;
    // Writes the hinge of value v against [-lim, lim], scaled by s, into row `row`.
    auto hinge = [&](int row, double v, double lim, double s, double* dv) {
      const double over = v - lim, under = v + lim;
      r[row] = over > 0.0 ? mu * s * over : under < 0.0 ? mu * s * under : 0.0;
      *dv = (over > 0.0 || under < 0.0) ? mu * s : 0.0;
    };
    for (int i = 0; i < kJoints; ++i) {
      double d;
      hinge(i, xi[i], q_max_[i], 1.0, &d);
      Jx(i, i) = d;
      hinge(6 + i, q_end[i], q_max_[i], 1.0, &d);
      Jx(6 + i, i) = d;
      Ju(6 + i, i) = t_obs_ * d;
      hinge(12 + i, u[i], u_max_[i], t_obs_, &d);
      Ju(12 + i, i) = d;
    }
    if (jacobians) {
      if (jacobians[0]) Eigen::Map<Eigen::Matrix<double, 18, 6, Eigen::RowMajor>>{jacobians[0]} = Jx;
      if (jacobians[1]) Eigen::Map<Eigen::Matrix<double, 18, 6, Eigen::RowMajor>>{jacobians[1]} = Ju;
    }
    return true;
  }

 private:
  const Shared* sh_;
  Vec6 q_max_, u_max_;
  double t_obs_;
};

}  // namespace

bool RheOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(t_obs > 0.0) || !std::isfinite(t_obs)) return fail("t_obs must be > 0");
  if (!(alpha1 >= 0.0) || !std::isfinite(alpha1)) return fail("alpha1 must be >= 0");
  if (!(alpha2 >= 0.0) || !std::isfinite(alpha2)) return fail("alpha2 must be >= 0");
  if (!(time_unit > 0.0) || !std::isfinite(time_unit)) return fail("time_unit must be > 0");
  if (!(frame_period > 0.0) || !std::isfinite(frame_period)) return fail("frame_period must be > 0");
  if (min_frames < 1) return fail("min_frames must be >= 1");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(penalty_weight > 0.0)) return fail("penalty_weight must be > 0");
  if (capacity < 2) return fail("capacity must be >= 2");
  if (!prior_q.allFinite() || !prior_qdot.allFinite()) return fail("prior must be finite");
  if (!(image_margin_px >= 0.0)) return fail("image_margin_px must be >= 0");
  if (!(pixel_noise > 0.0) || !std::isfinite(pixel_noise)) return fail("pixel_noise must be > 0");
  if (!std::isfinite(divergence_z) || !(divergence_factor > 0.0))
    return fail("divergence_z must be finite and divergence_factor > 0");
  return true;
}

RheOptions RheOptions::FromSettings(const EstimatorSettings& e, const CameraSettings& camera) {
  RheOptions o;
  o.t_obs = e.t_obs;
  o.alpha1 = e.alpha1;
  o.alpha2 = e.alpha2;
  o.min_frames = e.min_frames;
  o.max_iterations = e.max_iterations;
  o.frame_period = camera.frame_period;
  o.prior_q = e.prior_q;
  o.prior_qdot = e.prior_qdot;
  o.capacity = estimation_detail::frame_capacity(e.t_obs, camera.frame_period);
  o.image_margin_px = estimation_detail::image_margin_px(camera.noise_px);
  o.pixel_noise = estimation_detail::default_pixel_noise(camera.noise_px);
  return o;
}

struct RheEstimator::Impl {
  Scene scene;
  RheOptions opt;
  estimation_detail::SwordKinematics kin;
  Shared shared;

  // Frame ring buffer, oldest at `head`.
  std::vector<StoredFrame> ring;
  int head = 0, count = 0;
  double newest = -std::numeric_limits<double>::infinity();
  estimation_detail::RejectCounts rejected;

  // Ceres problem, built once. Slots live in a deque so their addresses stay put when grown.
  std::deque<Slot> slots;
  std::vector<FrameCost*> frame_costs;  // owned by the problem
  VelocityCost* velocity_cost = nullptr;
  BoundsCost* bounds_cost = nullptr;
  double xi[6] = {0}, u[6] = {0};       // parameter blocks
  ceres::Problem problem;
  ceres::Solver::Options solver_options;
  ceres::Solver::Summary solver_summary;

  // Last solution (or warm start) and estimate.
  bool have_solution = false;
  bool recovering = false;  // the last solve diverged: the next one also tries the prior
  double t0_sol = 0.0;
  Vec6 xi_sol = Vec6::Zero(), u_sol = Vec6::Zero();
  AttackerEstimate est;

  // Statistics of the loaded window.
  int window_frames_used = 0, window_both = 0;
  double window_t0 = 0.0;

  Impl(const Scene& sc, const RheOptions& o) : scene(sc), opt(o), kin(sc.attacker) {
    shared.scene = &scene;
    shared.kin = &kin;
    shared.sqrt_penalty = std::sqrt(opt.penalty_weight);
    shared.eps_min = scene.camera.eps_min;
    shared.z_floor = 0.5 * scene.camera.eps_min;
    ring.resize(opt.capacity);

    const Vec6& q_max = scene.attacker.model.q_max;
    const Vec6& u_max = scene.attacker.model.qdot_max;
    problem.AddParameterBlock(xi, 6, new ceres::SubsetManifold(6, {5}));  // xi_6 held
    problem.AddParameterBlock(u, 6);
    const double t_obs_units = opt.t_obs / opt.time_unit;
    velocity_cost = new VelocityCost(std::sqrt(opt.alpha1 * t_obs_units) * opt.time_unit);
    problem.AddResidualBlock(velocity_cost, nullptr, u);
    bounds_cost = new BoundsCost(&shared, q_max, u_max, opt.t_obs);
    problem.AddResidualBlock(bounds_cost, nullptr, xi, u);
    grow_slots(static_cast<int>(std::floor(opt.t_obs / opt.frame_period + 1e-9)) + 2);

    solver_options.linear_solver_type = ceres::DENSE_NORMAL_CHOLESKY;
    solver_options.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
    solver_options.max_num_iterations = opt.max_iterations;
    solver_options.function_tolerance = opt.function_tolerance;
    solver_options.gradient_tolerance = opt.gradient_tolerance;
    solver_options.parameter_tolerance = opt.parameter_tolerance;
    solver_options.num_threads = 1;
    solver_options.logging_type = ceres::SILENT;
    solver_options.minimizer_progress_to_stdout = false;

    reset_estimate();
  }

  void grow_slots(int n) {
    while (static_cast<int>(slots.size()) < n) {
      slots.emplace_back();
      auto* c = new FrameCost(&shared, &slots.back());
      frame_costs.push_back(c);
      problem.AddResidualBlock(c, nullptr, xi, u);
    }
  }

  void reset_estimate() {
    have_solution = false;
    recovering = false;
    est.time = 0.0;
    est.q = clamp_box(opt.prior_q, scene.attacker.model.q_max);
    est.qdot = clamp_box(opt.prior_qdot, scene.attacker.model.qdot_max);
    fill_points(&est);
  }

  void fill_points(AttackerEstimate* e) const {
    const SwordPoints sp = sword_points(scene.attacker, e->q);
    e->tip = sp.tip;
    e->base = sp.base;
  }

  AttackerEstimate predict(double t) const {
    AttackerEstimate e = est;
    if (!std::isfinite(t)) return e;
    e.time = t;
    e.q = clamp_box(est.q + (t - est.time) * est.qdot, scene.attacker.model.q_max);
    fill_points(&e);
    return e;
  }

  const StoredFrame& frame(int i) const { return ring[(head + i) % opt.capacity]; }

  int load_window(double t) {
    const double t0 = t - opt.t_obs, tol = 1e-9;
    window_t0 = t0;
    int n = 0;
    for (int i = 0; i < count; ++i) {
      const StoredFrame& f = frame(i);
      if (f.time < t0 - tol || f.time > t + tol) continue;
      if (!f.pixels.tip_seen && !f.pixels.base_seen) continue;
      ++n;
    }
    grow_slots(n);  // allocates only when a window holds more frames than ever before
    int k = 0;
    window_both = 0;
    for (int i = 0; i < count; ++i) {
      const StoredFrame& f = frame(i);
      if (f.time < t0 - tol || f.time > t + tol) continue;
      if (!f.pixels.tip_seen && !f.pixels.base_seen) continue;
      Slot& s = slots[k++];
      s.active = true;
      s.frame = &f;
      s.dt = f.time - t0;
      // Quadrature weight h times the forgetting factor lambda = exp(alpha2 (tau - t)), both in
      // the cost's time unit (ms), eq. (rhe).
      const double h = opt.frame_period / opt.time_unit;
      const double lambda = std::exp(opt.alpha2 * (f.time - t) / opt.time_unit);
      s.sqrt_w = std::sqrt(h * lambda);
      if (f.pixels.tip_seen && f.pixels.base_seen) ++window_both;
    }
    for (size_t i = k; i < slots.size(); ++i) slots[i].active = false;
    window_frames_used = n;
    return window_both;
  }

  // The start of a solve: the last solution propagated (warm), or the prior (cold, or before
  // any solution).
  void initial_guess(double t0, Vec6* xi0, Vec6* u0, bool cold = false) const {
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

  // Unweighted RMS reprojection error (px per point seen) of the loaded window at (xi, u).
  double rms_px(const Vec6& x, const Vec6& v, int* points) const {
    double sum = 0.0;
    int n = 0;
    for (const Slot& s : slots) {
      if (!s.active) continue;
      FrameModel m;
      estimation_detail::model_frame(scene, kin, *s.frame, x + s.dt * v, shared.z_floor, false, &m);
      if (s.frame->pixels.tip_seen) sum += (m.tip_px - s.frame->pixels.tip).squaredNorm(), ++n;
      if (s.frame->pixels.base_seen) sum += (m.base_px - s.frame->pixels.base).squaredNorm(), ++n;
    }
    if (points) *points = n;
    return n > 0 ? std::sqrt(sum / n) : 0.0;
  }

  // Every residual block with its full Jacobians (row-major, n x 6 per parameter block; xi_6
  // included), for window_cost and window_jacobian. f(kind, frame, n, r, J_xi, J_u) with kind
  // 0 = frame (frame null when the slot is inactive), 1 = bounds, 2 = velocity.
  template <typename F>
  void for_each_block(const RheEstimator::Vector12& x, bool want_jacobians, F&& f) const {
    double xv[6], uv[6];
    Vec6Map{xv} = x.head<6>();
    Vec6Map{uv} = x.tail<6>();
    const double* params[2] = {xv, uv};
    double r[18], j0[108], j1[108];
    double* jac2_buf[2] = {j0, j1};
    double** jac2 = want_jacobians ? jac2_buf : nullptr;
    std::fill(j0, j0 + 108, 0.0);
    std::fill(j1, j1 + 108, 0.0);
    for (size_t i = 0; i < frame_costs.size(); ++i) {
      frame_costs[i]->Evaluate(params, r, jac2);
      f(0, slots[i].active ? slots[i].frame : nullptr, 6, r, j0, j1);
    }
    bounds_cost->Evaluate(params, r, jac2);
    f(1, nullptr, 18, r, j0, j1);
    const double* pu[1] = {uv};
    double* ju_buf[1] = {j1};
    velocity_cost->Evaluate(pu, r, want_jacobians ? ju_buf : nullptr);
    std::fill(j0, j0 + 36, 0.0);
    f(2, nullptr, 6, r, j0, j1);
  }
};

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
  m.xi_sol = xi;
  m.u_sol = u;
  m.est.time = t0 + m.opt.t_obs;
  m.est.q = clamp_box(xi + m.opt.t_obs * u, m.scene.attacker.model.q_max);
  m.est.qdot = u;
  m.fill_points(&m.est);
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

  const int both = m.load_window(t);
  s.frames_used = m.window_frames_used;
  const double t0 = t - m.opt.t_obs;
  Vec6 xi0, u0;
  m.initial_guess(t0, &xi0, &u0);

  if (both < m.opt.min_frames) {
    // Too few observations to determine xi and u_a: propagate the last estimate.
    m.est = m.predict(t);
    s.status = EstimatorStatus::kPredicted;
    s.message = std::to_string(both) + " frames with both points seen in the window (min_frames " +
                std::to_string(m.opt.min_frames) + "): predicted from the last estimate";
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
  // Divergence test: the squared reprojection errors (px^2 / pixel_noise^2) of the points seen
  // in the window at (x, v), over divergence_factor times their chi-square bound; 10 degrees of
  // freedom go to the fit (xi_1..5, u_1..5). Also gives the RMS reprojection error, px.
  auto consistency = [&](const Vec6& x, const Vec6& v, double* rms) {
    int points = 0;
    *rms = m.rms_px(x, v, &points);
    const double chi2 = *rms * *rms * points / (m.opt.pixel_noise * m.opt.pixel_noise);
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
  if (warm && (!(s.consistency <= 1.0) || m.recovering)) {
    // The warm start may have led into a wrong basin (or starts from a diverged estimate): one
    // cold solve from the prior too, and the lower eq. (rhe) cost wins.
    Vec6 xi_c, u_c, xp, up;
    m.initial_guess(t0, &xp, &up, /*cold=*/true);
    const double warm_initial = s.initial_cost, warm_final = s.final_cost;
    if (solve(xp, up, &xi_c, &u_c) && 2.0 * m.solver_summary.final_cost < warm_final) {
      xi = xi_c, u = u_c;
      s.consistency = consistency(xi, u, &rms);
      s.initial_cost = 2.0 * m.solver_summary.initial_cost;
      s.final_cost = 2.0 * m.solver_summary.final_cost;
      how = "ceres: " + termination() + " (cold from the prior, below the warm start's cost)";
    } else {
      s.initial_cost = warm_initial;
      s.final_cost = warm_final;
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
  }
  m.have_solution = true;
  m.t0_sol = t0;
  m.xi_sol = xi;
  m.u_sol = u;
  // Output, issue item 5: Theta_a(t) = xi + T_obs u_a and the sword it implies.
  m.est.time = t;
  m.est.q = clamp_box(xi + m.opt.t_obs * u, m.scene.attacker.model.q_max);
  m.est.qdot = u;
  m.fill_points(&m.est);
  s.residual_rms_px = rms;
  s.message = how;
  return finish();
}

double RheEstimator::window_cost(const Vector12& x, Vector12* gradient) const {
  using MatX6R = Eigen::Matrix<double, Eigen::Dynamic, 6, Eigen::RowMajor>;
  double cost = 0.0;
  if (gradient) gradient->setZero();
  // Without a gradient the residual-only path is taken, as in Ceres' step evaluations.
  impl_->for_each_block(x, gradient != nullptr, [&](int, const StoredFrame*, int n, const double* r, const double* j0,
                               const double* j1) {
    const Eigen::Map<const Eigen::VectorXd> rv(r, n);
    cost += rv.squaredNorm();
    if (gradient) {
      gradient->head<6>() += 2.0 * Eigen::Map<const MatX6R>(j0, n, 6).transpose() * rv;
      gradient->tail<6>() += 2.0 * Eigen::Map<const MatX6R>(j1, n, 6).transpose() * rv;
    }
  });
  return cost;
}

Eigen::MatrixXd RheEstimator::window_jacobian(const Vector12& x) const {
  std::vector<Eigen::Matrix<double, 1, 12>> rows;
  impl_->for_each_block(x, true, [&](int kind, const StoredFrame* f, int, const double*,
                               const double* j0, const double* j1) {
    if (kind != 0 || f == nullptr) return;
    const Eigen::Map<const Mat66R> J0(j0), J1(j1);
    for (int i = 0; i < 4; ++i) {
      const bool seen = i < 2 ? f->pixels.tip_seen : f->pixels.base_seen;
      if (!seen) continue;
      Eigen::Matrix<double, 1, 12> row;
      row << J0.row(i), J1.row(i);
      rows.push_back(row);
    }
  });
  Eigen::MatrixXd J(rows.size(), 12);
  for (size_t i = 0; i < rows.size(); ++i) J.row(i) = rows[i];
  return J;
}

}  // namespace engarde
