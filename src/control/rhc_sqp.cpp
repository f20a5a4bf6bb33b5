#include "engarde/control/rhc_sqp.hpp"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "engarde/control/rhc_problem.hpp"

namespace engarde {

const char* to_string(SqpStatus s) {
  switch (s) {
    case SqpStatus::kConverged: return "sqp_converged";
    // Short names: they fit std::string's small buffer, so reporting them allocates nothing.
    case SqpStatus::kMaxIterations: return "sqp_max_iter";
    case SqpStatus::kTimeLimit: return "sqp_time_limit";
    case SqpStatus::kLineSearchFailed: return "sqp_linesearch";
    case SqpStatus::kInfeasibleStop: return "sqp_infeasible";
    case SqpStatus::kQpFailed: return "sqp_qp_failed";
    case SqpStatus::kEvaluationFailed: return "sqp_eval_fail";
  }
  return "unknown";
}

bool SqpOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* m) {
    if (error) *error = m;
    return false;
  };
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(trust_radius > 0)) return fail("trust_radius must be > 0");
  if (!(min_curvature > 0)) return fail("min_curvature must be > 0");
  if (!(armijo > 0 && armijo < 0.5)) return fail("armijo must be in (0, 0.5)");
  if (max_backtracks < 0) return fail("max_backtracks must be >= 0");
  if (nonmonotone_memory < 1 || nonmonotone_memory > kMaxNonmonotoneMemory)
    return fail("nonmonotone_memory must be in [1, kMaxNonmonotoneMemory]");
  if (infeasible_stop_after < 0) return fail("infeasible_stop_after must be >= 0");
  if (polish_steps < 0 || !(polish_cost_change >= 0) || !(polish_max_step >= 0))
    return fail("polish_steps, polish_cost_change and polish_max_step must be >= 0");
  if (!(infeasible_stop_violation > 0)) return fail("infeasible_stop_violation must be > 0");
  if (!(qp_acceptable_dual > 0 && qp_acceptable_complementarity > 0))
    return fail("qp_acceptable_dual and qp_acceptable_complementarity must be > 0");
  return qp.IsValid(error);
}

SqpOptions real_time_iteration(SqpOptions o) {
  o.max_iterations = 1;
  o.second_order_correction = false;
  o.qp.complementarity_tol = 1e-4;
  o.qp.primal_tol = 1e-5;
  o.qp.dual_tol = 1e-3;
  o.qp_acceptable_dual = std::max(o.qp_acceptable_dual, o.qp.dual_tol);
  o.qp_acceptable_complementarity =
      std::max(o.qp_acceptable_complementarity, o.qp.complementarity_tol);
  return o;
}

namespace {
constexpr double kInf = 1e19;
constexpr double kUnreachableMargin = 1e-6;  // relative to 1 + the row's range, in its unit
}

RhcSqp::RhcSqp(RhcProblem* problem, const SqpOptions& options)
    : p_(problem),
      opt_(options),
      N_(problem->steps()),
      n_(problem->num_variables()),
      m_(problem->num_constraints()),
      qp_(problem->steps(), problem->num_constraints()),
      weight_(problem->settings().slack_weight) {
  const int nnz = p_->nnz_jacobian();
  std::vector<int> rows(nnz), cols(nnz);
  p_->jacobian_structure(rows.data(), cols.data());
  // A row's first block is the lowest node it touches; rows touch at most two neighbours.
  std::vector<int> first(m_, N_);
  for (int e = 0; e < nnz; ++e)
    if (cols[e] < 6 * N_) first[rows[e]] = std::min(first[rows[e]], cols[e] / 6);
  jac_row_ = rows;
  jac_kind_.assign(nnz, 3);
  jac_j_.assign(nnz, 0);
  for (int r = 0; r < m_; ++r) {
    qp_.rows[r] = {};
    qp_.rows[r].block = first[r] < N_ ? first[r] : N_ - 1;
  }
  for (int e = 0; e < nnz; ++e) {
    const int c = cols[e], r = rows[e];
    if (c < 6 * N_) {
      jac_j_[e] = c % 6;
      jac_kind_[e] = c / 6 == qp_.rows[r].block ? 0 : 1;
      if (jac_kind_[e] == 1) qp_.rows[r].next = true;
    } else if (c == p_->s_index()) {
      jac_kind_[e] = 2;
    }
  }
  // The speed row of node k's joint j (k -> k + 1), as RhcProblem lays them out: 6 k + j.
  speed_row_.assign(6 * N_, 0);
  for (int r = 0; r < 6 * N_; ++r) speed_row_[r] = r;
  for (int r = 0; r < 6 * N_; ++r)
    if (p_->row_kind(r) != RhcRow::kSpeed)
      throw std::logic_error("RhcSqp: rows 0 .. 6N - 1 must be the speed rows");
  elastic_row_.assign(m_, false);
  merit_row_.assign(m_, false);
  for (int r = 0; r < m_; ++r) {
    const RhcRow k = p_->row_kind(r);
    elastic_row_[r] = k == RhcRow::kPlaneSword || k == RhcRow::kPlaneTarget || k == RhcRow::kBox;
    merit_row_[r] = elastic_row_[r] || k == RhcRow::kEpigraph;
  }
  price_.assign(m_, 1.0);
  for (int r = 0; r < m_; ++r)
    if (p_->row_kind(r) == RhcRow::kBox) price_[r] = problem->settings().box_slack_weight / weight_;
  jac_.assign(nnz, 0.0);
  hes_.assign(p_->nnz_hessian(), 0.0);
  grad_.assign(n_, 0.0);
  g_.assign(m_, 0.0);
  gl_.assign(m_, 0.0);
  gu_.assign(m_, 0.0);
  xl_.assign(n_, 0.0);
  xu_.assign(n_, 0.0);
  xt_.assign(n_, 0.0);
  lam_qp_.assign(m_, 0.0);
  d_.assign(n_, 0.0);
  g0_.assign(m_, 0.0);
  row_lo_.assign(m_, 0.0);
  row_hi_.assign(m_, 0.0);
  for (std::vector<Vec6>* v : {&step_lo_, &step_hi_, &range_lo_, &range_hi_})
    v->assign(N_, Vec6::Zero());
  shift_.assign(m_, 0.0);
  shift_total_.assign(m_, 0.0);
  jd_.assign(m_, 0.0);
}

// Exact L1 merit: f + nu * (violation of every row, times the row's price price_ (the box rows'
// box_slack_weight / slack_weight, 1 for the others), and of the joint bounds), nu <= w. The speed
// rows and the joint bounds are linear and hard in the QP, so a step keeps them to the QP's
// primal tolerance, but a QP result is only that accurate: they are in the merit, so that the
// line search refuses a step that breaks them like any other.
double RhcSqp::merit(const double* x, bool* ok, double* f, double* viol, double* priced) {
  *ok = p_->cost(x, f);
  if (!*ok) return kInf;
  p_->constraints(x, g_.data());
  double v = 0.0, pv = 0.0;
  for (int r = 0; r < m_; ++r) {
    const double vr = std::max(0.0, gl_[r] - g_[r]) + std::max(0.0, g_[r] - gu_[r]);
    v += vr;
    pv += price_[r] * vr;
  }
  for (int i = 0; i < 6 * N_; ++i) {
    const double vi = std::max(0.0, xl_[i] - x[i]) + std::max(0.0, x[i] - xu_[i]);
    v += vi;
    pv += vi;
  }
  *viol = v;
  *priced = pv;
  return *f + nu_ * pv;
}

// A QP's result is taken only when its residuals meet a tolerance. Solved: the QP's own
// (QpOptions' primal_tol, dual_tol, complementarity_tol). Stopped at its iteration limit or by a
// numerical failure: the acceptable level, primal residual to qp.primal_tol, relative dual
// residual and mean complementarity (relative to 1 + |g|_inf) below qp_acceptable_dual and
// qp_acceptable_complementarity. (A QP at its iteration limit was taken whatever its residuals
// until issue 21.) Why an acceptable level at all: near the end of an interior-point run the
// normal matrix's diagonal spans ~1e20 (lam / t of active and inactive sides) and its
// factorisation can break down while the dual residual is still above 1e-8. Measured on 30
// baselines attacks: every such failure had primal residual ~1e-13 and complementarity < 1e-6,
// dual residual 1e-8 .. 2e-5; counting them as failures sent 15 solves to the shifted fallback.
// The complementarity is compared relative to 1 + |g|, as the QP's own stopping test does:
// infeasible elastic QPs (|g| ~ 1e3 .. 1e4, elastic sums of 300-600 mm) broke down at mean
// complementarity 1e-6 .. 1.4e-5, within the QP's tolerance, and an absolute 1e-6 sent their
// solves to the shifted plan (1000-attack study: 119 fallbacks).
bool qp_usable(const QpSummary& s, const SqpOptions& o) {
  if (s.status == QpStatus::kSolved) return true;
  return s.primal_residual <= o.qp.primal_tol && s.dual_residual <= o.qp_acceptable_dual &&
         s.complementarity <= o.qp_acceptable_complementarity * (1.0 + s.gradient_norm);
}

// Clip the eigenvalues of a symmetric 6x6 block from below. Cheap test first: most blocks are
// already positive definite with margin.
void RhcSqp::regularise(Mat6* B, double floor) const {
  Mat6 shifted = *B - floor * Mat6::Identity();
  Eigen::LLT<Mat6> llt(shifted);
  if (llt.info() == Eigen::Success) return;
  Eigen::SelfAdjointEigenSolver<Mat6> es(*B);
  const Vec6 ev = es.eigenvalues().cwiseMax(floor);
  *B = es.eigenvectors() * ev.asDiagonal() * es.eigenvectors().transpose();
}

// The QP at x: min 1/2 d^T H d + grad^T d, rows lo - g(x) <= J d <= hi - g(x), bounds on d from
// the joint limits and the trust region.
void RhcSqp::build_qp(const double* x) {
  p_->cost_gradient(x, grad_.data());
  p_->constraints(x, g_.data());
  p_->jacobian_values(x, jac_.data());
  for (int r = 0; r < m_; ++r) {
    auto& R = qp_.rows[r];
    R.a.setZero();
    R.b.setZero();
    R.c = 0.0;
    R.lo = gl_[r] <= -kInf ? -kInf : gl_[r] - g_[r];
    R.hi = gu_[r] >= kInf ? kInf : gu_[r] - g_[r];
    R.weight = elastic_row_[r] ? weight_ * price_[r] : 0.0;
  }
  const int nnz = static_cast<int>(jac_.size());
  for (int e = 0; e < nnz; ++e) {
    auto& R = qp_.rows[jac_row_[e]];
    switch (jac_kind_[e]) {
      case 0: R.a[jac_j_[e]] = jac_[e]; break;
      case 1: R.b[jac_j_[e]] = jac_[e]; break;
      case 2: R.c = jac_[e]; break;
      default: break;
    }
  }
  // Hessian blocks (lower triangle per node, then the effort coupling of k+1 and k).
  int e = 0;
  double e2 = 0.0;
  for (int k = 0; k < N_; ++k) {
    Mat6& B = qp_.H_diag[k];
    for (int r = 0; r < 6; ++r)
      for (int c = 0; c <= r; ++c) B(r, c) = B(c, r) = hes_[e++];
    if (k + 1 < N_) {
      qp_.H_sub[k].setZero();
      for (int j = 0; j < 6; ++j) qp_.H_sub[k](j, j) = hes_[e++];
      e2 = -qp_.H_sub[k](0, 0);
    }
  }
  // Convexify each node block without the effort term's diagonal (2 e2, e2 at node N), which
  // with the coupling forms a positive definite block-tridiagonal matrix of its own.
  for (int k = 0; k < N_; ++k) {
    const double eff = (k + 1 < N_ ? 2.0 : 1.0) * e2;
    Mat6 B = qp_.H_diag[k] - eff * Mat6::Identity();
    regularise(&B, opt_.min_curvature);
    qp_.H_diag[k] = B + eff * Mat6::Identity();
    qp_.g[k] = Eigen::Map<const Vec6>(&grad_[6 * k]);
    for (int j = 0; j < 6; ++j) {
      const int i = 6 * k + j;
      qp_.x_lo[k][j] = std::max(xl_[i] - x[i], -radius_);
      qp_.x_hi[k][j] = std::min(xu_[i] - x[i], radius_);
    }
  }
  const int is = p_->s_index();
  // s enters the cost linearly (gamma1 s); with gamma1 = 0 it has neither cost nor curvature and
  // the normal matrix is singular along it: then the node blocks' floor keeps it regular. (Not
  // otherwise: on Example 2 the floor changed the iterates and one later QP failed.)
  qp_.H_ss = grad_[is] == 0.0 ? opt_.min_curvature : 0.0;
  qp_.g_s = grad_[is];
  qp_.s_lo = xl_[is] - x[is];
  qp_.s_hi = kInf;
  for (int r = 0; r < m_; ++r) {
    row_lo_[r] = qp_.rows[r].lo;
    row_hi_[r] = qp_.rows[r].hi;
  }
  for (int k = 0; k < N_; ++k) {
    step_lo_[k] = qp_.x_lo[k];
    step_hi_[k] = qp_.x_hi[k];
  }
  if (opt_.drop_implied_bounds) drop_implied_bounds();
  sides_left_out_ = opt_.drop_unreachable_sides ? drop_unreachable_sides() : 0;
}

// A bound side that the hard speed rows imply is left out of the QP (its bound set to +-kInf):
// node 0 is fixed, so the step of node k's joint j lies within the sum of the speed rows' step
// ranges up to k, and a bound outside that range by more than kImpliedMargin can never be
// active. The QP's feasible set is the same; it has fewer sides (each one a slack, a multiplier
// and a complementarity pair in every interior-point iteration). The trust region's +-0.5 rad
// and the joint limits are implied at most nodes past the first few. The margin covers the speed
// rows' primal tolerance (qp.primal_tol, in rad/s, over at most N steps of T_disc).
void RhcSqp::drop_implied_bounds() {
  constexpr double kImpliedMargin = 1e-6;  // rad
  for (int j = 0; j < 6; ++j) {
    double lo = 0.0, hi = 0.0;  // the step's range at the node, rad
    for (int k = 0; k < N_; ++k) {
      const auto& R = qp_.rows[speed_row_[6 * k + j]];
      const double c = R.next ? R.b[j] : R.a[j];  // the row's coefficient on node k + 1
      if (!(c > 0.0) || R.lo <= -kInf || R.hi >= kInf) {
        lo = -kInf;
        hi = kInf;
      }
      lo = lo <= -kInf ? lo : lo + R.lo / c;
      hi = hi >= kInf ? hi : hi + R.hi / c;
      if (lo > -kInf && lo >= qp_.x_lo[k][j] + kImpliedMargin) qp_.x_lo[k][j] = -kInf;
      if (hi < kInf && hi <= qp_.x_hi[k][j] - kImpliedMargin) qp_.x_hi[k][j] = kInf;
    }
  }
}

// The range of each node's step that the QP's hard sides allow, propagated from node 0 (fixed)
// along the speed rows and cut by the bounds at every node: d_k in ([range_{k-1}] + [speed
// row's step range]) intersected with [x_lo_k, x_hi_k], with the bounds the QP had before
// drop_implied_bounds (kept in step_lo_ / step_hi_). Every feasible step lies in it.
void RhcSqp::step_ranges() {
  for (int j = 0; j < 6; ++j) {
    double lo = 0.0, hi = 0.0;
    for (int k = 0; k < N_; ++k) {
      const auto& R = qp_.rows[speed_row_[6 * k + j]];
      const double c = R.next ? R.b[j] : R.a[j];
      if (!(c > 0.0) || R.lo <= -kInf || R.hi >= kInf || lo <= -kInf || hi >= kInf) {
        lo = -kInf;
        hi = kInf;
      } else {
        lo += R.lo / c;
        hi += R.hi / c;
      }
      lo = std::max(lo, step_lo_[k][j]);
      hi = std::min(hi, step_hi_[k][j]);
      range_lo_[k][j] = lo;
      range_hi_[k][j] = hi;
    }
  }
}

// An elastic row side that no feasible step can bring to its bound is left out of the QP (its
// bound set to +-kInf): over the box of step_ranges(), a row a^T d_k (+ b^T d_{k+1}) takes values
// in [vmin, vmax], and a lower side with vmin above its bound (an upper side with vmax below)
// holds strictly at every feasible step, so at the QP's solution it is slack, its multiplier and
// its elastic violation zero. The QP's solution is the same; it has fewer sides (each a slack, a
// multiplier, an elastic variable with its own multiplier, two complementarity pairs in every
// pass of every interior-point iteration), and a row left with no side costs nothing.
// The margin covers the rounding of the ranges and the hard rows' primal tolerance.
int RhcSqp::drop_unreachable_sides() {
  step_ranges();
  int dropped = 0;
  for (int r = 0; r < m_; ++r) {
    if (!elastic_row_[r]) continue;
    auto& R = qp_.rows[r];
    if (R.c != 0.0) continue;
    const int k = R.block;
    double vmin = 0.0, vmax = 0.0;
    bool bounded = true;
    auto add = [&](const Vec6& a, int kk) {
      for (int j = 0; j < 6; ++j) {
        if (a[j] == 0.0) continue;
        const double lo = range_lo_[kk][j], hi = range_hi_[kk][j];
        if (lo <= -kInf || hi >= kInf) bounded = false;
        vmin += a[j] > 0.0 ? a[j] * lo : a[j] * hi;
        vmax += a[j] > 0.0 ? a[j] * hi : a[j] * lo;
      }
    };
    add(R.a, k);
    if (R.next) add(R.b, k + 1);
    if (!bounded) continue;
    const double margin = kUnreachableMargin * (1.0 + std::max(std::abs(vmin), std::abs(vmax)));
    if (R.lo > -kInf && vmin > R.lo + margin) R.lo = -kInf, ++dropped;
    if (R.hi < kInf && vmax < R.hi - margin) R.hi = kInf, ++dropped;
  }
  return dropped;
}

bool RhcSqp::polish(double* x, double* f, double* viol, double* priced, SqpSummary* sum) {
  // The rows' second-order error at x_q + d, g(x_q + d) - g(x_q) - J d, is what the QP's
  // linearisation missed; shifting the QP's rows by it and taking the shifted solution's
  // first-order change (shift_rows) is a second-order correction without a second QP. Each
  // further step shifts by the error that remains (a chord iteration on the QP's factor).
  std::fill(shift_total_.begin(), shift_total_.end(), 0.0);
  const int is = p_->s_index();
  for (int step = 0; step < opt_.polish_steps; ++step) {
    for (int r = 0; r < m_; ++r) {
      const double err = merit_row_[r] ? g_[r] - g0_[r] - jd_[r] : 0.0;
      shift_[r] = err - shift_total_[r];
      shift_total_[r] = err;
    }
    if (!qp_.shift_rows(shift_.data())) return false;
    std::copy(x, x + n_, xt_.begin());
    for (int k = 0; k < N_; ++k)
      for (int j = 0; j < 6; ++j) xt_[6 * k + j] = x[6 * k + j] - d_[6 * k + j] + qp_.x[k][j];
    xt_[is] = x[is] - d_[is] + qp_.s;
    bool ok = false;
    double f_t = 0.0, viol_t = 0.0, priced_t = 0.0;
    merit(xt_.data(), &ok, &f_t, &viol_t, &priced_t);
    ++sum->evaluations;
    if (opt_.verbose) std::printf("    polish %d: f %.8g viol %.3g\n", step, f_t, viol_t);
    if (!ok || !(viol_t < *viol)) return false;
    // The hard rows (speeds) and the joint bounds held at x and must still hold: a correction
    // the factor's loose sides did not stop may not push a speed past its limit.
    for (int r = 0; r < m_; ++r)
      if (!merit_row_[r] &&
          (g_[r] < gl_[r] - opt_.feasibility_tol || g_[r] > gu_[r] + opt_.feasibility_tol))
        return false;
    for (int i = 0; i < 6 * N_; ++i)
      if (xt_[i] < xl_[i] || xt_[i] > xu_[i]) return false;
    std::copy(xt_.begin(), xt_.end(), x);
    for (int k = 0; k < N_; ++k)
      for (int j = 0; j < 6; ++j) d_[6 * k + j] = qp_.x[k][j];
    d_[is] = qp_.s;
    for (int r = 0; r < m_; ++r) jd_[r] = merit_row_[r] ? qp_.row_value(r) : 0.0;
    *f = f_t;
    *viol = viol_t;
    *priced = priced_t;
    if (viol_t <= opt_.feasibility_tol) return true;
  }
  return false;
}

SqpSummary RhcSqp::solve(double* x, double* lambda, ThreadCpuClock::time_point deadline) {
  SqpSummary sum;
  p_->set_slack(false);
  p_->bounds(xl_.data(), xu_.data(), gl_.data(), gu_.data());
  nu_ = opt_.adaptive_penalty ? opt_.initial_penalty : weight_;
  bool ok = false;
  double f = 0.0, viol = 0.0, priced = 0.0;
  double phi = merit(x, &ok, &f, &viol, &priced);
  if (!ok) {
    sum.status = SqpStatus::kEvaluationFailed;
    return sum;
  }
  if (opt_.verbose) {
    std::printf("  start violation by row:");
    for (int r = 0; r < m_; ++r) {
      const double v = std::max(0.0, gl_[r] - g_[r]) + std::max(0.0, g_[r] - gu_[r]);
      if (merit_row_[r] && v > 1e-3) std::printf(" %d:%.3g", r, v);
    }
    std::printf("\n");
  }
  sum.status = SqpStatus::kMaxIterations;
  radius_ = opt_.trust_radius;
  // Cost and violation of the last accepted iterates (a ring, the newest at past - 1), for the
  // nonmonotone line search.
  std::array<double, SqpOptions::kMaxNonmonotoneMemory> past_f{}, past_v{};
  int past = 0;
  auto remember = [&](double fi, double vi) {
    past_f[past % past_f.size()] = fi;
    past_v[past % past_v.size()] = vi;
    ++past;
  };
  remember(f, priced);
  for (int it = 0; it < opt_.max_iterations; ++it) {
    if (opt_.infeasible_stop_after > 0 && it >= opt_.infeasible_stop_after &&
        viol > opt_.infeasible_stop_violation) {
      sum.status = SqpStatus::kInfeasibleStop;
      break;
    }
    if (it > 0 && ThreadCpuClock::now() >= deadline) {
      sum.status = SqpStatus::kTimeLimit;
      break;
    }
    // Hessian of the Lagrangian at the current multipliers, then the QP.
    if (!p_->lagrangian_hessian(x, 1.0, lambda, hes_.data())) {
      sum.status = SqpStatus::kEvaluationFailed;
      break;
    }
    build_qp(x);
    sum.sides_left_out += sides_left_out_;
    const QpSummary qs = qp_.solve(opt_.qp);
    if (sum.iterations == 0) sum.qp_objective = qs.objective;
    ++sum.iterations;
    sum.qp_iterations += qs.iterations;
    ++sum.qp_solves;
    if (!qp_usable(qs, opt_)) {
      // Not taken. A smaller trust region gives the next QP a smaller, better-conditioned
      // problem; at the smallest one the solve ends here with the last accepted iterate.
      ++sum.qp_refused;
      if (opt_.verbose)
        std::printf("  sqp %d: QP refused (%s, %d it, primal %.2e dual %.2e comp %.2e)\n", it,
                    to_string(qs.status), qs.iterations, qs.primal_residual, qs.dual_residual,
                    qs.complementarity);
      if (radius_ <= opt_.min_trust_radius) {
        sum.status = SqpStatus::kQpFailed;
        break;
      }
      radius_ = std::max(opt_.min_trust_radius, opt_.trust_shrink * radius_);
      continue;
    }
    std::copy(g_.begin(), g_.end(), g0_.begin());
    for (int r = 0; r < m_; ++r) jd_[r] = merit_row_[r] ? qp_.row_value(r) : 0.0;
    // Predicted decrease of the merit by the QP model (>= 0: d = 0 is feasible for the QP).
    const double quad = qp_.quadratic_objective();
    // The QP model's priced violation after the step: its elastic cost at the elastic price.
    const double lin_priced = qs.elastic_cost / weight_;
    for (int r = 0; r < m_; ++r) lam_qp_[r] = -qp_.y[r];  // IPOPT's sign convention
    if (opt_.adaptive_penalty) {
      // The merit's price of violation: just above the largest multiplier of a merit row (then
      // the QP step is a descent direction of the exact L1 merit, Nocedal & Wright 18.3), and
      // large enough that the model predicts a decrease; never above the QP's elastic price.
      double need = 0.0;
      for (int r = 0; r < m_; ++r)
        if (merit_row_[r]) need = std::max(need, std::abs(lam_qp_[r]) / price_[r]);
      need *= opt_.penalty_margin;
      if (priced - lin_priced > 0.0 && quad > 0.0) need = std::max(need, 2.0 * quad / (priced - lin_priced));
      if (need > nu_) {
        nu_ = std::min(weight_, need);
        phi = f + nu_ * priced;
      }
    }
    const double pred = -quad + nu_ * (priced - lin_priced);
    double dmax = 0.0;
    for (int k = 0; k < N_; ++k) dmax = std::max(dmax, qp_.x[k].lpNorm<Eigen::Infinity>());
    // A negligible predicted decrease ends the solve, unless the plan still violates a row that
    // the QP's linearisation satisfies: then the (small) step is taken, and the polish below
    // removes what is left, instead of returning a plan 1e-5 mm off when 1e-6 is the tolerance.
    const bool settled = pred <= opt_.predicted_decrease_tol * (1.0 + std::abs(f));
    const bool fixable = opt_.polish_steps > 0 && viol > opt_.feasibility_tol &&
                         qs.elastic_sum <= opt_.feasibility_tol;
    if ((settled && !fixable) || (dmax <= opt_.step_tol && viol <= opt_.feasibility_tol)) {
      for (int r = 0; r < m_; ++r) lambda[r] = lam_qp_[r];
      sum.status = SqpStatus::kConverged;
      break;
    }
    // Nonmonotone (Grippo, Lampariello and Lucidi 1986): a trial point must improve on the
    // largest merit of the last nonmonotone_memory iterates, priced at the current penalty,
    // not on the current one alone. Near the curved plane and box rows a step that follows
    // the cost along them raises the violation by its second-order error first; the monotone
    // test cut such steps to 1/64 and the trust region then shrank to ~0.003 rad, so solves
    // crawled to the iteration limit (docs/performance.md, session 6).
    double phi_ref = phi;
    for (int h = 1; h < std::min(opt_.nonmonotone_memory, past); ++h) {
      const size_t i = static_cast<size_t>(past - 1 - h) % past_f.size();
      phi_ref = std::max(phi_ref, past_f[i] + nu_ * past_v[i]);
    }
    // Backtracking line search on the L1 merit, with one second-order correction when the
    // full step is refused (the Maratos effect of the curved plane and box rows).
    std::copy(x, x + n_, xt_.begin());
    for (int k = 0; k < N_; ++k)
      for (int j = 0; j < 6; ++j) d_[6 * k + j] = qp_.x[k][j];
    d_[p_->s_index()] = qp_.s;
    double alpha = 1.0;
    bool accepted = false, corrected = false;
    double f_t = 0.0, viol_t = 0.0, priced_t = 0.0, phi_t = 0.0;
    for (int bt = 0; bt <= opt_.max_backtracks; ++bt) {
      for (int i = 0; i < n_; ++i) xt_[i] = x[i] + alpha * d_[i];
      bool ok_t = false;
      phi_t = merit(xt_.data(), &ok_t, &f_t, &viol_t, &priced_t);
      ++sum.evaluations;
      if (ok_t && phi_ref - phi_t >= opt_.armijo * alpha * pred) {
        accepted = true;
        break;
      }
      if (opt_.verbose && bt == 0)
        std::printf("    full step: f %.6g viol %.4g (ok %d)\n", f_t, viol_t, ok_t);
      if (bt == 0 && ok_t && opt_.second_order_correction) {
        // Rows shifted by their second-order error at x + d: g(x + d) - g(x) - J d.
        // From the rows' whole bounds (row_lo_, row_hi_): a side left out of the first QP
        // may be reachable once shifted, so the shifted QP is screened again.
        for (int r = 0; r < m_; ++r) {
          if (!merit_row_[r]) continue;
          auto& R = qp_.rows[r];
          const double err = g_[r] - g0_[r] - jd_[r];
          R.lo = row_lo_[r] > -kInf ? row_lo_[r] - err : row_lo_[r];
          R.hi = row_hi_[r] < kInf ? row_hi_[r] - err : row_hi_[r];
        }
        if (opt_.drop_unreachable_sides) sum.sides_left_out += drop_unreachable_sides();
        const QpSummary qc = qp_.solve(opt_.qp);
        sum.qp_iterations += qc.iterations;
        ++sum.qp_solves;
        if (!qp_usable(qc, opt_)) ++sum.qp_refused;  // the correction is not tried
        if (qp_usable(qc, opt_)) {
          for (int k = 0; k < N_; ++k)
            for (int j = 0; j < 6; ++j) xt_[6 * k + j] = x[6 * k + j] + qp_.x[k][j];
          xt_[p_->s_index()] = x[p_->s_index()] + qp_.s;
          phi_t = merit(xt_.data(), &ok_t, &f_t, &viol_t, &priced_t);
          ++sum.evaluations;
          if (opt_.verbose) std::printf("    corrected: f %.6g viol %.4g\n", f_t, viol_t);
          if (ok_t && phi_ref - phi_t >= opt_.armijo * pred) {
            accepted = corrected = true;
            break;
          }
        }
      }
      alpha *= 0.5;
    }
    if (opt_.verbose)
      std::printf("  sqp %d: f %.6g viol %.3g pred %.3g |d| %.3g qp %d it (%s, elastic %.3g) "
                  "alpha %.3g -> f %.6g viol %.3g\n",
                  it, f, viol, pred, dmax, qs.iterations, to_string(qs.status), qs.elastic_sum,
                  accepted ? alpha : 0.0, f_t, viol_t);
    if (opt_.verbose && corrected) std::printf("    (second-order correction)\n");
    if (!accepted) {
      sum.status = SqpStatus::kLineSearchFailed;
      break;
    }
    std::copy(xt_.begin(), xt_.end(), x);
    if (corrected) alpha = 1.0;
    // Trust region: a step the linearisation predicted well may grow; a cut one shrinks the
    // region to what the line search found acceptable, so the next QP stays where its model
    // of the curved rows holds.
    const double ratio = (phi - phi_t) / pred;  // actual over predicted merit decrease
    if (alpha == 1.0 && ratio < opt_.trust_grow_ratio)
      ;  // a full step the model predicted poorly: keep the radius
    else if (alpha == 1.0)
      radius_ = std::min(opt_.trust_radius, std::max(radius_, opt_.trust_grow * dmax));
    else
      radius_ = std::max(opt_.min_trust_radius, std::max(alpha, opt_.trust_shrink) * dmax);
    for (int r = 0; r < m_; ++r) lambda[r] += alpha * (lam_qp_[r] - lambda[r]);
    const double f_before = f;
    f = f_t;
    viol = viol_t;
    priced = priced_t;
    // The polish, once the cost has settled. (Not also on the last iteration: a warm run made
    // feasible there skips the cold retry, which found the better plan more often; measured.)
    if (opt_.polish_steps > 0 && alpha == 1.0 && !corrected && viol > opt_.feasibility_tol &&
        dmax <= opt_.polish_max_step &&
        std::abs(f - f_before) <= opt_.polish_cost_change * (1.0 + std::abs(f_before)) &&
        polish(x, &f, &viol, &priced, &sum)) {
      sum.status = SqpStatus::kConverged;
      break;
    }
    phi = f + nu_ * priced;
    remember(f, priced);
    if (alpha * dmax <= opt_.step_tol && viol <= opt_.feasibility_tol) {
      sum.status = SqpStatus::kConverged;
      break;
    }
  }
  sum.cost = f;
  // Reported with the elastic price, so that two runs (warm and cold) compare on one scale.
  sum.merit = f + weight_ * priced;
  sum.violation = viol;
  sum.max_violation = p_->max_violation(x);
  return sum;
}

}  // namespace engarde
