// The RHE's problem, eq. (rhe) (docs/estimator.md): the Ceres problem built once, and each
// window loaded into it: the frames seen with their weights, the arrival cost of the arrival
// formulation; the window's cost and Jacobian for inspection.
#include <algorithm>
#include <cmath>

#include "rhe_impl.hpp"

#include <type_traits>

namespace engarde {
namespace {

using estimation_detail::FrameModel;
using estimation_detail::StoredFrame;
using rhe_detail::ArrivalCost;
using rhe_detail::BoundsCost;
using rhe_detail::FrameCost;
using rhe_detail::Mat66R;
using rhe_detail::Matrix12;
using rhe_detail::Slot;
using rhe_detail::VelocityCost;
using Vec6Map = Eigen::Map<Vec6>;
using Mat6 = Eigen::Matrix<double, 6, 6>;

}  // namespace

RheEstimator::Impl::Impl(const Scene& sc, const RheOptions& o)
    : scene(sc), opt(o), kin(sc.attacker) {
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
    shared.weigh_confidence = opt.weigh_confidence;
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

// The prior's information in cost units: one frame's weight h times the pixel variance
// sigma^2 converts a statistical information (1/rad^2) into the cost's px^2 ms per rad^2,
// since eq. (rhe)'s pixel term is h sigma^2 times the pixels' chi-square.
Matrix12 RheEstimator::Impl::prior_info() const {
  const double c = h_units() * opt.pixel_noise * opt.pixel_noise;
  Matrix12 I = Matrix12::Zero();
  I.diagonal() << Vec6::Constant(c / (opt.prior_q_std * opt.prior_q_std)),
      Vec6::Constant(c / (opt.prior_qdot_std * opt.prior_qdot_std));
  return I;
}

void RheEstimator::Impl::set_arrival(const Vector12& mean, const Matrix12& info) {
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
void RheEstimator::Impl::build_arrival(double t0) {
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

void RheEstimator::Impl::grow_slots(int n) {
  while (static_cast<int>(slots.size()) < n) {
    slots.emplace_back();
    auto* c = new FrameCost(&shared, &slots.back());
    frame_costs.push_back(c);
    problem.AddResidualBlock(c, nullptr, xi, u);
  }
}

int RheEstimator::Impl::load_window(double t) {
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

// Unweighted RMS reprojection error (px per point seen) of the loaded window at (xi, u);
// *robust: the sum of the robust loss rho(|c e|^2) over those points (|e|^2 without a loss;
// c the point's confidence weight, 1 without them), what the solver minimises.
double RheEstimator::Impl::rms_px(const Vec6& x, const Vec6& v, int* points, double* robust) const {
  double sum = 0.0, rsum = 0.0;
  int n = 0;
  for (const Slot& s : slots) {
    if (!s.active) continue;
    FrameModel m;
    estimation_detail::model_frame(scene, kin, *s.frame, x + s.dt * v, shared.z_floor, false, &m);
    const estimation_detail::PointWeights c =
        estimation_detail::point_weights(s.frame->pixels, shared.weigh_confidence);
    auto add = [&](const Vec2& e, double w) {
      sum += e.squaredNorm();
      rsum += rhe_detail::robust_cost(shared.loss, w * e);
      ++n;
    };
    if (s.frame->pixels.tip_seen) add(m.tip_px - s.frame->pixels.tip, c.tip);
    if (s.frame->pixels.base_seen) add(m.base_px - s.frame->pixels.base, c.base);
  }
  if (points) *points = n;
  if (robust) *robust = rsum;
  return n > 0 ? std::sqrt(sum / n) : 0.0;
}

// Every residual block with its full Jacobians (row-major, n x 6 per parameter block; xi_6
// included), for window_cost and window_jacobian. f(kind, frame, n, r, J_xi, J_u) with kind
// 0 = frame (frame null when the slot is inactive), 1 = bounds, 2 = velocity, 3 = arrival.
// The normal equations block by block in fixed sizes, so nothing is allocated; inactive slots
// contribute nothing.
double RheEstimator::Impl::normal_equations(const RheEstimator::Vector12& x, Matrix12* H,
                                            RheEstimator::Vector12* g) const {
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
    // Coefficient-wise products: with 12 or 18 rows Eigen's operator* would take its blocked
    // general product (GEMM / GEMV) for a 6 x 6 result, whose set-up cost a third of the update.
    H->template bottomRightCorner<6, 6>().noalias() += Ju.transpose().lazyProduct(Ju);
    g->template tail<6>().noalias() += Ju.transpose().lazyProduct(rv);
    if (!with_xi) return;
    const Eigen::Map<const JN> Jx(j0);
    H->template topLeftCorner<6, 6>().noalias() += Jx.transpose().lazyProduct(Jx);
    H->template topRightCorner<6, 6>().noalias() += Jx.transpose().lazyProduct(Ju);
    g->template head<6>().noalias() += Jx.transpose().lazyProduct(rv);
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
  return std::isfinite(cost) && g->allFinite() && H->allFinite() ? cost : std::numeric_limits<double>::infinity();
}

template <typename F>
void RheEstimator::Impl::for_each_block(const RheEstimator::Vector12& x, bool want_jacobians, F&& f) const {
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
