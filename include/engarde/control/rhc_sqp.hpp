#pragma once
/// @file rhc_sqp.hpp
/// @brief Real-time SQP for the controller's NLP (rhc_problem.hpp): from a warm start (the
/// previous plan shifted by T_int, and its multipliers), a few SQP iterations on the
/// RhcProblem's exact first and second derivatives, each QP solved by the structured
/// interior-point method of qp_block_tridiagonal.hpp.
///
///  - Hessian: the exact Lagrangian Hessian; each node's 6x6 block without the effort term is
///    made positive definite by clipping its eigenvalues (the effort term itself is a positive
///    definite block-tridiagonal form, since node 0 is fixed), so every QP is convex.
///  - Constraints: speed rows and joint bounds (linear) are hard and stay satisfied at every
///    iterate; the blocking-plane and box rows are elastic in the QP with the controller's L1
///    price `slack_weight` (Fletcher's Sl1QP), so the QP is always feasible. If the NLP is
///    infeasible the iteration converges to the minimiser of the same L1-penalised problem that
///    the IPOPT path solves as its "slack" recovery.
///  - Globalisation: a backtracking (Armijo) line search on the exact L1 merit
///    f + nu * (violation of every row and joint bound), nu adaptive up to slack_weight
///    (SqpOptions::adaptive_penalty), nonmonotone over the last few iterates
///    (SqpOptions::nonmonotone_memory), plus a trust region as bounds on the joint-angle step
///    of each node. A QP's result is taken only when its residuals meet a tolerance
///    (qp_usable); a refused one is counted (SqpSummary::qp_refused), its step is not taken and
///    the trust region shrinks.
/// The solver allocates all storage in its constructor; solve() allocates nothing.
#include <chrono>
#include <string>
#include <vector>

#include "engarde/control/cpu_clock.hpp"
#include "engarde/control/qp_block_tridiagonal.hpp"

namespace engarde {

class RhcProblem;

/// @brief The controller's QP options: QpOptions' defaults but for the starting multipliers,
/// init_dual = 100 instead of 1 (each side starts at slack max(value, 1) and multiplier
/// 100 / slack). The controller's rows are in mm with gradients of ~10 .. 500 mm/rad and an
/// elastic price of 1e3 per mm, and its QP gradient has |g|_inf ~ 70 .. 90: multipliers of 1
/// start far below the scale of the solution's, and the elastic sides violated at the
/// linearisation point (sigma mu ~ 1e3 x their violation) far above the hard sides' t lam = 1.
/// Measured on the default controller (one QP per cycle) over 30 baselines attacks
/// (docs/performance.md, issue 19): interior-point iterations per QP median / p90 / p99
/// 23 / 29 / 34 -> 19 / 25 / 30, the same attacks blocked. (10 / 30 / 300 / 1000: 20 / 19 /
/// 19 / 19 median; init_slack 0.1 .. 100 did not help.)
inline QpOptions controller_qp_options() {
  QpOptions o;
  o.init_dual = 100.0;
  return o;
}

struct SqpOptions {
  /// SQP iterations per solve (measured: 10 lose Example 1, docs/performance.md). `Rhc` sets
  /// it from the scenario's controller.sqp_iterations.
  int max_iterations = 20;
  /// Converged when the accepted step is below this in every joint angle (rad) and the plan
  /// violates no hard row by more than `feasibility_tol`.
  double step_tol = 1e-4;
  double feasibility_tol = 1e-6;  ///< mm, rad/s
  /// Also converged when the QP predicts a merit decrease below this (relative to 1 + |f|).
  double predicted_decrease_tol = 1e-7;
  double trust_radius = 0.5;    ///< largest bound on each joint angle's step, rad
  double min_trust_radius = 1e-3;  ///< the trust region never shrinks below this, rad
  double trust_grow = 4.0;    ///< after a full step: radius >= trust_grow * |step|
  /// ... but only when the step achieved at least this fraction of the predicted merit decrease
  double trust_grow_ratio = 0.75;
  double trust_shrink = 0.25; ///< after a cut step: radius = max(alpha, trust_shrink) * |step|
  double min_curvature = 1e-4;  ///< eigenvalue floor of each node's Hessian block
  double armijo = 1e-4;         ///< sufficient-decrease fraction of the predicted decrease
  int max_backtracks = 8;
  /// A trial point must decrease the largest merit of the last this-many accepted iterates
  /// (the current one included; 1: a monotone line search), at most kMaxNonmonotoneMemory.
  int nonmonotone_memory = 3;
  static constexpr int kMaxNonmonotoneMemory = 8;
  /// Give up (SqpStatus::kInfeasibleStop) when this many iterations have run and the plane,
  /// box and epigraph rows are still violated by more than `infeasible_stop_violation` (mm,
  /// summed); 0: never. `Rhc` sets it for a warm run that a cold retry follows
  /// (RhcOptions::warm_infeasible_stop).
  int infeasible_stop_after = 0;
  double infeasible_stop_violation = 1.0;
  /// Price the merit's violation term adaptively (from `initial_penalty`, raised to
  /// `penalty_margin` x the largest merit-row multiplier, at most the elastic price
  /// slack_weight) instead of at slack_weight throughout.
  bool adaptive_penalty = true;
  double initial_penalty = 1.0;
  double penalty_margin = 1.5;
  /// When the full step is refused, re-solve the QP once with the rows shifted by their
  /// second-order error at the trial point, and try that step.
  bool second_order_correction = true;
  /// Polish: after an accepted full step that changed the cost by at most polish_cost_change
  /// (relative to 1 + |f|) and moved no joint by more than polish_max_step (rad), remove the
  /// curved rows' remaining violation by up to polish_steps corrections of that QP's solution
  /// (BlockTridiagonalQp::shift_rows: a second-order correction at the QP's own
  /// factorisation, instead of further QPs). A plan that is then feasible to feasibility_tol
  /// has converged. polish_steps = 0: off. Measured (docs/performance.md, session 7): median
  /// SQP iterations 9 -> 7 on the baselines; one correction usually takes a violation of
  /// 1e-3 .. 1e-2 mm to below 1e-6.
  int polish_steps = 3;
  double polish_cost_change = 1e-4;
  double polish_max_step = 1e-2;
  /// Leave out of each QP the joint-bound and trust-region sides that the hard speed rows
  /// imply (RhcSqp::drop_implied_bounds): the same feasible set with fewer sides. `Rhc` turns it
  /// off for more than one SQP iteration (rhc.cpp says why). Measured on the default controller
  /// (one QP per cycle), 40 baselines attacks in one minute: RHC thread CPU median 0.735 -> 0.595
  /// ms, the same interior-point iterations (20), 17 against 16 blocked.
  bool drop_implied_bounds = true;
  /// Leave out of each QP the elastic row sides (blocking plane, box) that no step within the
  /// QP's hard sides can reach (RhcSqp::drop_unreachable_sides): the same solution with fewer
  /// sides. `Rhc` turns it off for more than one SQP iteration, as drop_implied_bounds.
  bool drop_unreachable_sides = true;
  QpOptions qp = controller_qp_options();
  /// A QP that stopped at its iteration limit or failed numerically (its normal matrix no longer
  /// factorises) is used only when its last iterate is primal feasible to qp.primal_tol, with a
  /// relative dual residual and a mean complementarity (relative to 1 + |g|_inf) below these
  /// (IPOPT's "acceptable level", for the QP); otherwise its step is refused.
  double qp_acceptable_dual = 1e-4;
  double qp_acceptable_complementarity = 1e-6;
  bool verbose = false;  ///< print one line per iteration (debugging)
  bool IsValid(std::string* error) const;
};

/// @brief The real-time iteration's options (one QP per cycle, `controller.sqp_iterations = 1`):
/// `o` with the QP solved to looser tolerances and no second-order correction. `Rhc` applies it
/// when the scenario asks for one SQP iteration.
///  - QP tolerances: mean complementarity 1e-4 (relative to 1 + |g|_inf, as before), primal
///    residual 1e-5 (mm, rad/s), dual residual 1e-3 (relative), instead of 1e-9 / 1e-8 / 1e-8,
///    and the acceptable level of a QP stopped short (qp_usable) no tighter than that. One QP
///    per cycle is a step of a sequence that the next cycle, 15 ms later and from a new estimate,
///    continues: its last digits are never used. The interior point's last iterations only
///    shrink the complementarity from ~1e-4 to ~1e-9; at 1e-4 an active side is held to ~1e-6 mm
///    and a loose one's multiplier is ~1e-4 of the elastic price. (acados/HPIPM run their
///    real-time iterations' QPs at similar tolerances.)
///  - No second-order correction: when the merit refuses the full step the line search backtracks
///    instead of solving a second QP (5 % of the cycles had two QPs, and they were the p99).
/// Measured (docs/performance.md, issue 19): interior-point iterations per cycle median / p99
/// 20 / 42 -> 15 / 28 on 20 baselines attacks; blocks on 60 (oracle, rhe) 48, 35 -> 48, 39.
SqpOptions real_time_iteration(SqpOptions o);

enum class SqpStatus {
  kConverged,         ///< step and predicted decrease below their tolerances
  kMaxIterations,     ///< iteration limit; the last accepted iterate is returned
  kTimeLimit,         ///< the deadline passed; the last accepted iterate is returned
  kLineSearchFailed,  ///< no step decreased the merit; the last accepted iterate is returned
  kInfeasibleStop,    ///< still infeasible after infeasible_stop_after iterations (returned)
  kQpFailed,          ///< QPs were refused (qp_usable) down to the smallest trust region
  kEvaluationFailed,  ///< the NLP is undefined at the starting point
};
const char* to_string(SqpStatus s);

/// @brief Whether the SQP takes a QP's result: solved to the QP's own tolerances, or stopped
/// (iteration limit, numerical failure) at an iterate within SqpOptions' acceptable level
/// (qp.primal_tol, qp_acceptable_dual, qp_acceptable_complementarity).
bool qp_usable(const QpSummary& s, const SqpOptions& o);

struct SqpSummary {
  SqpStatus status = SqpStatus::kEvaluationFailed;
  int iterations = 0;     ///< SQP iterations (QPs solved)
  int qp_iterations = 0;  ///< interior-point iterations, summed
  int evaluations = 0;    ///< merit evaluations in line searches
  /// QP results refused by qp_usable (their steps, or second-order corrections, not taken)
  int qp_refused = 0;
  /// elastic row sides left out of the QPs as unreachable (drop_unreachable_sides), summed
  int sides_left_out = 0;
  int qp_solves = 0;  ///< QPs solved, second-order corrections included
  /// the first QP's objective (1/2 d^T B d + grad^T d + the elastic price of its violation)
  double qp_objective = 0.0;
  double cost = 0.0;      ///< f at the returned point
  double merit = 0.0;     ///< f + slack_weight * violation
  /// summed violation of every row and joint bound (mm, rad/s, rad; in practice the plane,
  /// box and epigraph rows', mm: the linear ones hold to the QP's tolerance)
  double violation = 0.0;
  double max_violation = 0.0;  ///< largest violation of any hard-problem row or bound
};

/// @brief The SQP solver for one RhcProblem (whose state is set by the caller).
class RhcSqp {
 public:
  RhcSqp(RhcProblem* problem, const SqpOptions& options = {});
  /// @param x the NLP's variables (RhcProblem layout, slacks zero): start in, solution out.
  /// Must satisfy the speed rows and joint bounds (x_from_commands ensures it).
  /// @param lambda row multipliers in IPOPT's sign convention (L = f + lambda^T g), size
  /// num_constraints(): warm start in, estimate at the solution out.
  /// @param deadline the thread's CPU time after which no new iteration starts (the iterate
  /// is returned with kTimeLimit); the default is none.
  SqpSummary solve(double* x, double* lambda,
                   ThreadCpuClock::time_point deadline = ThreadCpuClock::time_point::max());
  const SqpOptions& options() const { return opt_; }
  SqpOptions& options() { return opt_; }

 private:
  // f + nu * (priced violation); *viol the plain violation (mm, rad: feasibility tests), *priced
  // each row's violation times its price relative to the slack weight (price_).
  double merit(const double* x, bool* ok, double* f, double* viol, double* priced);
  void build_qp(const double* x);
  void regularise(Mat6* B, double floor) const;
  void drop_implied_bounds();
  void step_ranges();
  int drop_unreachable_sides();  // returns the number of sides left out
  // The polish of an accepted full step x = x_q + d (options above); g_ holds g(x). Updates x,
  // *f, *viol and *priced when a correction lowers the violation; true when x is then feasible.
  bool polish(double* x, double* f, double* viol, double* priced, SqpSummary* sum);

  RhcProblem* p_;
  SqpOptions opt_;
  int N_, n_, m_;
  BlockTridiagonalQp qp_;
  // Where each Jacobian nonzero goes in the QP rows: kind 0 = a, 1 = b, 2 = c, 3 = ignored.
  std::vector<int> jac_row_, jac_kind_, jac_j_;
  std::vector<int> speed_row_;  // the speed row of node k's joint j, k -> k + 1, at 6 k + j
  std::vector<double> jac_, hes_, grad_, g_, gl_, gu_, xl_, xu_, xt_, lam_qp_, d_, g0_, jd_;
  std::vector<double> shift_, shift_total_;  // polish: row shifts, this step's and summed
  std::vector<bool> elastic_row_, merit_row_;
  // A merit row's price of violation relative to weight_: box rows box_slack_weight /
  // slack_weight, every other row 1 (the QP's elastic weight is weight_ times it).
  std::vector<double> price_;
  // The rows' bounds before drop_unreachable_sides, the QP's step bounds before
  // drop_implied_bounds, and the step's range at each node (step_ranges).
  std::vector<double> row_lo_, row_hi_;
  std::vector<Vec6> step_lo_, step_hi_, range_lo_, range_hi_;
  double weight_;
  double nu_ = 0.0;  // the merit's current price of violation (<= weight_)
  double radius_ = 0.5;  // current trust radius, rad
  int sides_left_out_ = 0;  // by the last build_qp
};

}  // namespace engarde
