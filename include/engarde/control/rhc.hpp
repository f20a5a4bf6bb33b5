#pragma once
/// @file rhc.hpp
/// @brief The receding-horizon controller of paper eq. (rhc), solved by the real-time SQP
/// (rhc_sqp.hpp) or by IPOPT, as `ControllerSettings::solver` says.
/// Options come from ControllerSettings; each solve fills an RhcSummary; a failed solve is a
/// status in the summary (slack recovery, then the shifted previous plan, then stopping), never
/// an exception. The transcription, the unit system of the gammas and the recovery ladder are
/// described in docs/controller.md; the NLP itself is in rhc_problem.hpp.
#include <memory>
#include <string>
#include <vector>

#include "engarde/control/plan.hpp"
#include "engarde/control/rhc_sqp.hpp"
#include "engarde/control/settings.hpp"
#include "engarde/model/scene.hpp"

namespace engarde {

/// @brief The unit system in which the costs and constraint rows are written and the gammas are
/// read: how many units make one metre, one second, one radian (pixels are pixels).
/// The default is mm / s / rad / px: docs/controller.md explains why every term of eq. (rhc)
/// matters in it, and tests/rhc_closed_loop_test.cpp (EveryTermIsNeededInExample2) shows that
/// dropping any one gamma turns Example 2's block into a hit.
struct RhcUnits {
  double per_m = 1e3;  ///< length unit: mm (phi1, phi2, h_bp, h_box, slacks)
  double per_s = 1.0;  ///< time unit of the running integrals and of u_d: s
  double per_rad = 1.0;  ///< angle unit of u_d in the effort term and speed rows: rad
};

/// @brief Solver options that are not scenario settings (defaults are what the Defender uses).
struct RhcOptions {
  RhcUnits units;
  double tol = 1e-6;              ///< IPOPT tol (scaled KKT error)
  double constr_viol_tol = 1e-6;  ///< IPOPT constr_viol_tol, in the rows' units (mm, deg/s)
  double acceptable_tol = 1e-3;   ///< IPOPT acceptable_tol
  int acceptable_iter = 5;        ///< IPOPT acceptable_iter
  /// @brief IPOPT bound_relax_factor (IPOPT's default). IPOPT relaxes every bound b by
  /// factor * max(1, |b|), so the 600 mm box bound by 6e-6 mm: a converged plan keeps every row
  /// within 1e-6 of its bound (mm, rad/s, rad) only with 1e-10 or less (the KKT test uses 1e-10).
  /// The default stays 1e-8: docs/controller.md measures why (Example 2's block depends on it).
  double bound_relax_factor = 1e-8;
  /// @brief Reuse IPOPT's algorithm objects between solves: after the first solve of a problem
  /// structure (plain or slack problem, one IpoptApplication each) every run is a
  /// ReOptimizeTNLP. False: OptimizeTNLP every run, rebuilding them (for comparison only;
  /// docs/controller.md measures both).
  bool reoptimize = true;
  /// @brief When a solve fails, try the slack problem, then the shifted plan, then stopping.
  /// Off (reference tests): the IPOPT result is reported as it is.
  bool fallback = true;
  int print_level = 0;  ///< IPOPT print_level (0: silent)
  /// @brief Exact Lagrangian Hessian from the kinematics' second derivatives (default), or
  /// IPOPT's limited-memory quasi-Newton approximation (docs/controller.md compares them).
  bool exact_hessian = true;
  std::string mu_strategy = "adaptive";  ///< IPOPT mu_strategy ("adaptive" or "monotone")
  bool timing_statistics = false;        ///< IPOPT print_timing_statistics (with print_level > 0)
  /// @brief The real-time SQP's options (used when the settings' solver is RhcSolver::kSqp).
  SqpOptions sqp;
  /// @brief With the SQP's cold retry on (controller.sqp_retry = "cold"), the warm run gives up
  /// after this many iterations if its plan still violates the plane and box rows by more than
  /// sqp.infeasible_stop_violation, and the retry starts sooner (0: the warm run takes all its
  /// iterations). Measured on the baselines' 200 attacks: cycle p99 20.5 -> 16.1 ms, the same
  /// share within 1 % of IPOPT (docs/performance.md).
  int warm_infeasible_stop = 6;
};

/// @brief What the controller is given each cycle.
struct RhcInput {
  double time = 0.0;
  Vec6 q_defender = Vec6::Zero();     ///< Theta_d(t), rad
  /// Measured joint velocity of the defender, rad/s: where the formulation "parry" starts the
  /// plan's speed funnel (ArmModel::qddot_max); unused by the paper's formulation.
  Vec6 qdot_defender = Vec6::Zero();
  /// The command the arm is executing now, rad/s (the last one sent; Defender::command_at(t)):
  /// what controller.gamma_rate keeps the plan's first command near. Zero for an arm at rest.
  Vec6 u_applied = Vec6::Zero();
  Vec6 q_attacker = Vec6::Zero();     ///< estimated Theta_a(t), rad
  Vec6 qdot_attacker = Vec6::Zero();  ///< estimated u_a, held constant over T_con, rad/s
  ArmInertia inertia;                 ///< the defender's dynamics now (controller.torque_rows)
};

enum class RhcStatus {
  /// The problem as posed was solved to the solver's own tolerance: IPOPT returned
  /// Solve_Succeeded (tol, constr_viol_tol) and the plan violates no row or bound by more than
  /// constr_viol_tol + bound_relax_factor max(1, |bound|), the bounds IPOPT relaxes; or the SQP
  /// converged with every row and bound within SqpOptions::feasibility_tol.
  kOptimal,
  /// A usable plan that is not known to be optimal: every row and bound within 1e-3 (mm, rad/s,
  /// rad), from a run that stopped at a limit (RhcSummary::limit says which), IPOPT's
  /// Solved_To_Acceptable_Level, a converged run outside its tolerance, or an SQP whose line
  /// search failed.
  kSuboptimal,
  /// Infeasible or failed; the L1-penalised slack problem was solved instead (IPOPT's slack
  /// run, or the SQP's elastic run converged or stopped at a limit on it; not a failed line
  /// search).
  kSlack,
  kShifted,     ///< both failed; the previous plan shifted to the new time was used
  kStopped,     ///< nothing usable; zero velocity
};
const char* to_string(RhcStatus s);

/// @brief Whether a solve was cut short by a limit, and which.
enum class RhcLimit {
  kNone,        ///< no solver run stopped at a limit
  kIterations,  ///< a run stopped at controller.max_iterations (IPOPT) or sqp_iterations (SQP)
  kTime,        ///< the solve's CPU-time deadline (controller.max_cpu_time_ms) passed: a run
                ///< was stopped, or a later rung of the ladder was skipped
};
const char* to_string(RhcLimit l);

struct RhcSummary {
  RhcStatus status = RhcStatus::kStopped;
  std::string solver_message;  ///< IPOPT's return status, or the SQP's (short: no allocation)
  int iterations = 0;          ///< IPOPT or SQP iterations (both runs of the ladder)
  int qp_iterations = 0;       ///< SQP only: interior-point iterations of its QPs, summed
  /// SQP only: QP results whose residuals missed their tolerance, refused (SqpSummary)
  int qp_refused = 0;
  double cost = 0.0;
  double phi1 = 0.0, phi2 = 0.0, phi3 = 0.0, effort = 0.0;  ///< unweighted terms
  double meet = 0.0;  ///< the parry formulation's meeting term, unweighted, mm^2
  /// @brief Total L1 slack of the slack rung, mm: IPOPT's slack variables summed at its
  /// solution, or the SQP's summed elastic violation; 0 unless status is kSlack.
  double slack = 0.0;
  double max_violation = 0.0;  ///< largest constraint violation of the plan, in its units
  /// @brief kTime when the deadline cut the solve short (time takes precedence when a run
  /// also hit its iteration limit), kIterations when only an iteration limit did.
  RhcLimit limit = RhcLimit::kNone;
  double wall_time = 0.0;      ///< s
  std::string BriefReport() const;
};

class RhcProblem;

/// @brief IPOPT's last iterate and multipliers (for KKT checks); sizes of the RhcProblem.
struct RhcSolution {
  std::vector<double> x, z_l, z_u, lambda, g;
  double objective = 0.0;
};

class Rhc {
 public:
  /// The solves need no nominal cycle time T_int: the warm start shifts the previous plan by
  /// the time that actually passed, `in.time - plan().t0`, so a late or skipped cycle still
  /// starts from the right part of the plan.
  Rhc(const Scene& scene, const ControllerSettings& settings, const RhcOptions& options = {});
  ~Rhc();
  Rhc(const Rhc&) = delete;
  Rhc& operator=(const Rhc&) = delete;
  /// @brief Plan from this state. IPOPT starts from the previous plan shifted to `in.time`
  /// (its command at in.time + tau becomes the start's command at tau; zero past its end),
  /// integrated from in.q_defender and clamped to the bounds; the SQP also shifts its
  /// multipliers by the same number of T_disc steps. Never throws; every command in the plan is
  /// within the joint-speed bounds and keeps the joint angles within their bounds.
  const Plan& solve(const RhcInput& in, RhcSummary* summary);
  /// @brief Same, starting IPOPT from standing still (u = 0) instead of the previous plan.
  const Plan& solve_cold(const RhcInput& in, RhcSummary* summary);
  /// @brief Solve the L1-slack problem directly (what a failed solve falls back to).
  const Plan& solve_slack(const RhcInput& in, RhcSummary* summary);
  const Plan& plan() const;
  /// @brief Forget the previous plan (the next solve starts cold and has nothing to shift).
  void reset();
  /// @brief The NLP of the last solve, loaded with its state (for tests and reports).
  RhcProblem& problem();
  /// @brief IPOPT's final iterate and multipliers of the last IPOPT run.
  const RhcSolution& last_solution() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace engarde
