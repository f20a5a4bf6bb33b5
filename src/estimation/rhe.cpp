#include "engarde/estimation/rhe.hpp"

#include <ceres/ceres.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <limits>
#include <stdexcept>
#include <type_traits>
#include <vector>

#include "observation.hpp"
#include "rhe_costs.hpp"
#include "rhe_lm.hpp"

namespace engarde {
namespace {

using estimation_detail::clamp_box;
using estimation_detail::FrameModel;
using estimation_detail::StoredFrame;
using rhe_detail::ArrivalCost;
using rhe_detail::ArrivalPrior;
using rhe_detail::BoundsCost;
using rhe_detail::FrameCost;
using rhe_detail::Mat66R;
using rhe_detail::Matrix12;
using rhe_detail::Shared;
using rhe_detail::Slot;
using rhe_detail::Vec6CMap;
using rhe_detail::VelocityCost;
using Vec6Map = Eigen::Map<Vec6>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

}  // namespace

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
  ArrivalCost* arrival_cost = nullptr;  // arrival formulation only
  ArrivalPrior arrival;                 // the loaded window's arrival cost
  std::unique_ptr<ceres::LossFunction> loss;
  double xi[6] = {0}, u[6] = {0};       // parameter blocks
  ceres::Problem problem;
  ceres::Solver::Options solver_options;
  ceres::Solver::Summary solver_summary;
  rhe_detail::LmOptions lm_options;
  // The last solve, whichever solver ran it: usable, eq. (rhe)'s J before and after (px^2 ms),
  // and how it ended.
  struct SolveReport {
    bool usable = false;
    double initial_cost = 0.0, final_cost = 0.0;
    std::string termination, message;
  } last_solve;

  // Last solution (or warm start) and estimate.
  bool have_solution = false;
  bool recovering = false;  // the last solve diverged: the next one also tries the prior
  double t0_sol = 0.0;
  Vec6 xi_sol = Vec6::Zero(), u_sol = Vec6::Zero();
  AttackerEstimate est;
  Matrix12 arrival_info = Matrix12::Zero();  // arrival.sqrt_info^T arrival.sqrt_info
  // Arrival formulation: the arrival information (cost units) the last solve used, at t0_sol,
  // and the end of its window; arrival_reset: the next arrival is the prior's information
  // around the current estimate (after a diverged update, as the EKF resets its covariance).
  Matrix12 info_sol = Matrix12::Zero();
  double t_sol = 0.0;
  bool arrival_reset = false;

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
    if (arrival_formulation()) {
      if (opt.loss == RheLoss::kHuber) loss = std::make_unique<ceres::HuberLoss>(opt.loss_scale_px);
      if (opt.loss == RheLoss::kCauchy) loss = std::make_unique<ceres::CauchyLoss>(opt.loss_scale_px);
      shared.loss = loss.get();
      arrival_cost = new ArrivalCost(&arrival);
      problem.AddResidualBlock(arrival_cost, nullptr, xi, u);
    }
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
    lm_options.max_iterations = opt.max_iterations;
    lm_options.function_tolerance = opt.function_tolerance;
    lm_options.gradient_tolerance = opt.gradient_tolerance;
    lm_options.parameter_tolerance = opt.parameter_tolerance;
    lm_options.held = 5;  // xi_6, as the SubsetManifold holds it for Ceres

    reset_estimate();
  }

  bool arrival_formulation() const { return opt.formulation == RheFormulation::kArrival; }
  // Quadrature weight of a frame, h in the cost's time unit (ms).
  double h_units() const { return opt.frame_period / opt.time_unit; }

  // The prior's information in cost units: one frame's weight h times the pixel variance
  // sigma^2 converts a statistical information (1/rad^2) into the cost's px^2 ms per rad^2,
  // since eq. (rhe)'s pixel term is h sigma^2 times the pixels' chi-square.
  Matrix12 prior_info() const {
    const double c = h_units() * opt.pixel_noise * opt.pixel_noise;
    Matrix12 I = Matrix12::Zero();
    I.diagonal() << Vec6::Constant(c / (opt.prior_q_std * opt.prior_q_std)),
        Vec6::Constant(c / (opt.prior_qdot_std * opt.prior_qdot_std));
    return I;
  }

  void set_arrival(const Vector12& mean, const Matrix12& info) {
    arrival.mean = mean;
    Eigen::SelfAdjointEigenSolver<Matrix12> es(0.5 * (info + info.transpose()));
    const Vector12 d = es.eigenvalues().cwiseMax(0.0).cwiseSqrt();
    arrival.sqrt_info = d.asDiagonal() * es.eigenvectors().transpose();
    arrival_info = info;
  }

  // Arrival cost of the window starting at t0 (docs/estimator.md): the last solution x_s
  // propagated to t0, with the information of the last solve's arrival cost plus the frames it
  // used that this window no longer holds (Gauss-Newton, at x_s, with the weights that solve
  // gave them), decayed by eq. (rhe)'s forgetting factor over the time since, mapped to t0 and
  // grown by the white acceleration over t0 - t0_s. Before any solve and after a reset: the
  // prior's information around the prior (or the current estimate).
  void build_arrival(double t0) {
    Vector12 mean;
    if (!have_solution || arrival_reset) {
      if (have_solution) {
        mean << est.q + (t0 - est.time) * est.qdot, est.qdot;
      } else {
        mean << opt.prior_q, opt.prior_qdot;
      }
      mean[5] = opt.prior_q[5];
      set_arrival(mean, prior_info());
      return;
    }
    Matrix12 I = info_sol;
    const double tol = 1e-9;
    double xv[6], uv[6];
    Vec6Map{xv} = xi_sol;
    Vec6Map{uv} = u_sol;
    const double* params[2] = {xv, uv};
    double r[6];
    Mat66R j0, j1;
    double* jac[2] = {j0.data(), j1.data()};
    for (int i = 0; i < count; ++i) {
      const StoredFrame& f = frame(i);
      if (f.time < t0_sol - tol || f.time > t_sol + tol || f.time >= t0 - tol) continue;
      if (!f.pixels.tip_seen && !f.pixels.base_seen) continue;
      Slot slot;
      slot.active = true;
      slot.frame = &f;
      slot.dt = f.time - t0_sol;
      slot.sqrt_w = std::sqrt(h_units() * std::exp(opt.alpha2 * (f.time - t_sol) / opt.time_unit));
      FrameCost(&shared, &slot).Evaluate(params, r, jac);
      Eigen::Matrix<double, 6, 12> J;
      J << j0, j1;
      I.noalias() += J.transpose() * J;
    }
    const double t = t0 + opt.t_obs;
    I *= std::exp(-opt.alpha2 * std::max(0.0, t - t_sol) / opt.time_unit);
    // x(t0) = F x(t0_s), F = [I d I; 0 I]: information F^-T I F^-1.
    const double d = t0 - t0_sol;
    Matrix12 Finv = Matrix12::Identity();
    Finv.topRightCorner<6, 6>().diagonal().setConstant(-d);
    I = Finv.transpose() * I * Finv;
    // Piecewise-constant white acceleration a ~ N(0, q^2) over d: covariance G q^2 G^T with
    // G = [d^2/2 I; d I], in cost units q^2 / (h sigma^2). Information of covariance
    // I^-1 + G S G^T, by Woodbury (I may be singular): I - I G (S^-1 + G^T I G)^-1 G^T I.
    const double q2 = opt.arrival_accel_noise * opt.arrival_accel_noise /
                      (h_units() * opt.pixel_noise * opt.pixel_noise);
    if (q2 > 0.0 && d > 0.0) {
      Eigen::Matrix<double, 12, 6> G;
      G << 0.5 * d * d * Mat6::Identity(), d * Mat6::Identity();
      const Eigen::Matrix<double, 12, 6> IG = I * G;
      const Mat6 M = Mat6::Identity() / q2 + G.transpose() * IG;
      I -= IG * M.ldlt().solve(IG.transpose());
    }
    mean << xi_sol + d * u_sol, u_sol;
    mean[5] = opt.prior_q[5];
    set_arrival(mean, I);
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
    arrival_reset = false;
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
    if (arrival_formulation()) build_arrival(t0);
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

  // Unweighted RMS reprojection error (px per point seen) of the loaded window at (xi, u);
  // *robust: the sum of the robust loss rho(|e|^2) over those points (|e|^2 without a loss).
  double rms_px(const Vec6& x, const Vec6& v, int* points, double* robust = nullptr) const {
    double sum = 0.0, rsum = 0.0;
    int n = 0;
    for (const Slot& s : slots) {
      if (!s.active) continue;
      FrameModel m;
      estimation_detail::model_frame(scene, kin, *s.frame, x + s.dt * v, shared.z_floor, false, &m);
      auto add = [&](const Vec2& e) {
        sum += e.squaredNorm();
        rsum += rhe_detail::robust_cost(shared.loss, e);
        ++n;
      };
      if (s.frame->pixels.tip_seen) add(m.tip_px - s.frame->pixels.tip);
      if (s.frame->pixels.base_seen) add(m.base_px - s.frame->pixels.base);
    }
    if (points) *points = n;
    if (robust) *robust = rsum;
    return n > 0 ? std::sqrt(sum / n) : 0.0;
  }

  // The loaded window's J = sum r^2 at x = (xi, u_a) and its Gauss-Newton normal equations
  // H = J^T J, g = J^T r (estimator.solver = "lm"), block by block in fixed sizes: nothing is
  // allocated. +inf when a residual is not finite.
  double normal_equations(const RheEstimator::Vector12& x, Matrix12* H, RheEstimator::Vector12* g) const {
    double xv[6], uv[6];
    Vec6Map{xv} = x.head<6>();
    Vec6Map{uv} = x.tail<6>();
    const double* params[2] = {xv, uv};
    double r[18], j0[108], j1[108];
    double* jac[2] = {j0, j1};
    H->setZero();
    g->setZero();
    double cost = 0.0;
    auto add = [&]<int N>(std::integral_constant<int, N>, bool with_xi) {
      using JN = Eigen::Matrix<double, N, 6, Eigen::RowMajor>;
      const Eigen::Map<const Eigen::Matrix<double, N, 1>> rv(r);
      const Eigen::Map<const JN> Ju(j1);
      cost += rv.squaredNorm();
      H->template bottomRightCorner<6, 6>().noalias() += Ju.transpose() * Ju;
      g->template tail<6>().noalias() += Ju.transpose() * rv;
      if (!with_xi) return;
      const Eigen::Map<const JN> Jx(j0);
      H->template topLeftCorner<6, 6>().noalias() += Jx.transpose() * Jx;
      H->template topRightCorner<6, 6>().noalias() += Jx.transpose() * Ju;
      g->template head<6>().noalias() += Jx.transpose() * rv;
    };
    for (size_t i = 0; i < frame_costs.size(); ++i) {
      if (!slots[i].active) continue;
      frame_costs[i]->Evaluate(params, r, jac);
      add(std::integral_constant<int, 6>{}, true);
    }
    bounds_cost->Evaluate(params, r, jac);
    add(std::integral_constant<int, 18>{}, true);
    const double* pu[1] = {uv};
    double* ju[1] = {j1};
    velocity_cost->Evaluate(pu, r, ju);
    add(std::integral_constant<int, 6>{}, false);
    if (arrival_cost) {
      arrival_cost->Evaluate(params, r, jac);
      add(std::integral_constant<int, 12>{}, true);
    }
    H->template bottomLeftCorner<6, 6>() = H->template topRightCorner<6, 6>().transpose();
    return std::isfinite(cost) && g->allFinite() && H->allFinite() ? cost
                                                                   : std::numeric_limits<double>::infinity();
  }

  // Every residual block with its full Jacobians (row-major, n x 6 per parameter block; xi_6
  // included), for window_cost and window_jacobian. f(kind, frame, n, r, J_xi, J_u) with kind
  // 0 = frame (frame null when the slot is inactive), 1 = bounds, 2 = velocity, 3 = arrival.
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
    if (arrival_cost) {
      arrival_cost->Evaluate(params, r, jac2);
      f(3, nullptr, 12, r, j0, j1);
    }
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
  m.t_sol = t0 + m.opt.t_obs;
  m.xi_sol = xi;
  m.u_sol = u;
  m.info_sol = m.prior_info();  // a warm start carries the prior's confidence
  m.arrival_reset = false;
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

  // One solve (Ceres, or the own Levenberg-Marquardt) from (x0, v0); false when its result is
  // unusable.
  const bool warm = m.have_solution;
  const std::string solver_name = m.opt.solver == RheSolver::kLm ? "lm: " : "ceres: ";
  auto solve = [&](const Vec6& x0, const Vec6& v0, Vec6* x, Vec6* v) {
    Impl::SolveReport& last = m.last_solve;
    if (m.opt.solver == RheSolver::kLm) {
      Vector12 z;
      z << x0, v0;
      const rhe_detail::LmReport lm = rhe_detail::levenberg_marquardt(
          [&](const Vector12& p, Matrix12* H, Vector12* g) { return m.normal_equations(p, H, g); }, &z,
          m.lm_options);
      *x = z.head<6>();
      *v = z.tail<6>();
      s.iterations += lm.iterations;
      last.usable = lm.termination != rhe_detail::LmTermination::kFailure;
      last.initial_cost = lm.initial_cost;
      last.final_cost = lm.final_cost;
      last.termination = rhe_detail::to_string(lm.termination);
      last.message = last.termination;
      return last.usable && x->allFinite() && v->allFinite() && std::isfinite(lm.final_cost);
    }
    Vec6Map{m.xi} = x0;
    Vec6Map{m.u} = v0;
    ceres::Solve(m.solver_options, &m.problem, &m.solver_summary);
    const ceres::Solver::Summary& cs = m.solver_summary;
    *x = Vec6Map(m.xi);
    *v = Vec6Map(m.u);
    s.iterations += cs.num_successful_steps + cs.num_unsuccessful_steps;
    // Ceres minimises 1/2 sum r^2; the summary reports eq. (rhe)'s J = sum r^2 (px^2 ms).
    last.usable = cs.IsSolutionUsable();
    last.initial_cost = 2.0 * cs.initial_cost;
    last.final_cost = 2.0 * cs.final_cost;
    last.termination = ceres::TerminationTypeToString(cs.termination_type);
    last.message = cs.message;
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
    return m.last_solve.termination;
  };

  Vec6 xi, u;
  const bool usable = solve(xi0, u0, &xi, &u);
  s.initial_cost = m.last_solve.initial_cost;
  s.final_cost = m.last_solve.final_cost;
  if (!usable) {
    m.est = m.predict(t);
    s.status = EstimatorStatus::kFailed;
    s.message = solver_name + m.last_solve.message + "; predicted from the last estimate";
    return finish();
  }
  double rms = 0.0;
  s.consistency = consistency(xi, u, &rms);
  std::string how = solver_name + termination();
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
      better = paper ? m.last_solve.final_cost < warm_final
                     : consistency_c < s.consistency;
    }
    if (better) {
      xi = xi_c, u = u_c;
      s.consistency = consistency_c;
      rms = rms_c;
      s.initial_cost = m.last_solve.initial_cost;
      s.final_cost = m.last_solve.final_cost;
      info_used = m.arrival_info;
      how = solver_name + termination() +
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
  m.est.time = t;
  m.est.q = clamp_box(xi + m.opt.t_obs * u, m.scene.attacker.model.q_max);
  m.est.qdot = u;
  m.fill_points(&m.est);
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
