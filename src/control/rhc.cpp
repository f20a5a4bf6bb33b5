#include "engarde/control/rhc.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "engarde/control/rhc_problem.hpp"
#include "engarde/control/rhc_sqp.hpp"
#include "rhc_ipopt.hpp"

namespace engarde {

const char* to_string(RhcLimit l) {
  switch (l) {
    case RhcLimit::kNone: return "none";
    case RhcLimit::kIterations: return "iteration limit";
    case RhcLimit::kTime: return "time limit";
  }
  return "unknown";
}

const char* to_string(RhcStatus s) {
  switch (s) {
    case RhcStatus::kOptimal: return "optimal";
    case RhcStatus::kSuboptimal: return "suboptimal";
    case RhcStatus::kSlack: return "slack";
    case RhcStatus::kShifted: return "shifted";
    case RhcStatus::kStopped: return "stopped";
  }
  return "unknown";
}

std::string RhcSummary::BriefReport() const {
  char refused[40] = "";
  if (qp_refused > 0)
    std::snprintf(refused, sizeof(refused), " (%d QP results refused)", qp_refused);
  char buf[440];
  std::snprintf(buf, sizeof(buf),
                "RHC %s (%s)%s%s: %d iterations%s, cost %.6g [phi1 %.4g mm, phi2 %.4g mm, "
                "int phi3 %.4g px^2 s, effort %.4g (rad/s)^2 s], slack %.4g mm, "
                "max violation %.3g, %.3f ms",
                to_string(status), solver_message.c_str(), limit == RhcLimit::kNone ? "" : ", ",
                limit == RhcLimit::kNone ? "" : to_string(limit), iterations,
                refused, cost, phi1, phi2, phi3, effort,
                slack, max_violation, wall_time * 1e3);
  return buf;
}

namespace {

// The time limit runs on the thread's CPU time (cpu_clock.hpp says why); wall_time is wall.
using Clock = ThreadCpuClock;

// A plan that violates nothing by more than this (mm, rad/s, rad) is usable: a solve stopped at
// a limit there is suboptimal, not a failure. Optimal needs the solver's own tolerance.
constexpr double kAcceptViolation = 1e-3;

// The scenario's controller.sqp_iterations decides the SQP's iteration limit; one iteration is
// the real-time iteration, with its own QP tolerances (real_time_iteration). The implied
// bound sides (SqpOptions::drop_implied_bounds) and the unreachable row sides
// (drop_unreachable_sides) are left out of the real-time iteration's one QP
// only: the converged SQP, a reference, keeps every side as it was measured against IPOPT (with
// them left out its iterates differ, and one of Example 1's oracle solves ended on the slack
// rung, RhcSqp.OracleLoopBlocksExample1).
SqpOptions with_iterations(SqpOptions o, int iterations) {
  if (iterations == 1) return real_time_iteration(o);
  o.max_iterations = iterations;
  if (iterations > 1) o.drop_implied_bounds = o.drop_unreachable_sides = false;
  return o;
}

}  // namespace

struct Rhc::Impl {
  Impl(const Scene& scene, const ControllerSettings& s, const RhcOptions& o)
      : settings(s), opt(o), problem(scene, s, o.units),
        sqp(&problem, with_iterations(o.sqp, s.sqp_iterations)),
        ipopt(&problem, s, o, &sol) {
    const int n = problem.num_variables(), N = problem.steps();
    const int m = problem.num_constraints();
    lambda.assign(m, 0.0);
    lambda_prev.assign(m, 0.0);
    lambda_try.assign(m, 0.0);
    zero.assign(N, Vec6::Zero());
    message.reserve(256);
    x0.assign(n, 0.0);
    xf.assign(n, 0.0);
    warm.assign(N, Vec6::Zero());
    shifted.assign(N, Vec6::Zero());
    cmd.assign(N, Vec6::Zero());
    plan.dt = s.t_disc;
    plan.u.assign(N, Vec6::Zero());
    sol.x.reserve(n);
    sol.z_l.reserve(n);
    sol.z_u.reserve(n);
    sol.lambda.reserve(m);
    sol.g.reserve(m);
    // IPOPT's feasibility test: constr_viol_tol on bounds it relaxed by bound_relax_factor
    // * max(1, |bound|) (RhcOptions::bound_relax_factor), so the largest finite bound decides
    // how far outside the unrelaxed bounds a Solve_Succeeded plan may be.
    std::vector<double> xl(n), xu(n), gl(m), gu(m);
    problem.bounds(xl.data(), xu.data(), gl.data(), gu.data());
    double largest = 1.0;
    for (const std::vector<double>* v : {&xl, &xu, &gl, &gu})
      for (double b : *v)
        if (std::abs(b) < 1e19) largest = std::max(largest, std::abs(b));
    ipopt_feasible = o.constr_viol_tol + o.bound_relax_factor * largest;
  }

  // The solve's limit: the time limit takes precedence over an iteration limit.
  static void note_limit(RhcLimit l, RhcSummary* s) {
    if (l == RhcLimit::kTime || s->limit == RhcLimit::kNone) s->limit = l;
  }

  // One IPOPT run from the commands `u`, for the plain or the slack problem, stopped at
  // `deadline`; the result lands in `sol` (sol.x empty when there is none).
  IpoptOutcome run_ipopt(const std::vector<Vec6>& u, bool slack, Clock::time_point deadline,
                         RhcSummary* s) {
    problem.set_slack(slack);
    problem.x_from_commands(u, x0.data());
    const IpoptOutcome o = ipopt.run(x0, deadline, &s->iterations);
    problem.set_slack(false);
    if (o == IpoptOutcome::kTimeLimit) note_limit(RhcLimit::kTime, s);
    if (o == IpoptOutcome::kIterationLimit) note_limit(RhcLimit::kIterations, s);
    return o;
  }

  // The previous cycle's multipliers moved to the new time: node k of this solve is node
  // k + shift of the last one; nodes past its end take the last node's multipliers.
  void shift_multipliers(double t) {
    const int N = problem.steps();
    if (!have_lambda) {
      std::fill(lambda.begin(), lambda.end(), 0.0);
      return;
    }
    const int shift = std::max(0, static_cast<int>(std::lround((t - plan.t0) / settings.t_disc)));
    // Each step's rows take the multipliers of the step `shift` later (the last one's repeat):
    // the speed rows, the node rows and the torque rows (RhcProblem's row layout).
    const int per_node = problem.rows_per_node(), torque = problem.first_torque_row();
    for (int k = 0; k < N; ++k) {
      const int from = std::min(k + shift, N - 1);
      for (int j = 0; j < 6; ++j) lambda[6 * k + j] = lambda_prev[6 * from + j];
      for (int r = 0; r < per_node; ++r)
        lambda[6 * N + k * per_node + r] = lambda_prev[6 * N + from * per_node + r];
      if (problem.has_torque_rows())
        for (int j = 0; j < 6; ++j) lambda[torque + 6 * k + j] = lambda_prev[torque + 6 * from + j];
    }
    const int e = problem.epigraph_row();
    lambda[e] = lambda_prev[e];
    lambda[e + 1] = lambda_prev[e + 1];
  }

  // One SQP run from the commands `u` (and the multipliers in `lambda`); true when it produced
  // a point (converged, or stopped at a limit or a failed line search), summary in `ss`.
  bool run_sqp(const std::vector<Vec6>& u, SqpSummary* ss, Clock::time_point deadline) {
    problem.set_slack(false);
    problem.x_from_commands(u, x0.data());
    *ss = sqp.solve(x0.data(), lambda.data(), deadline);
    return ss->status == SqpStatus::kConverged || ss->status == SqpStatus::kMaxIterations ||
           ss->status == SqpStatus::kTimeLimit || ss->status == SqpStatus::kLineSearchFailed ||
           ss->status == SqpStatus::kInfeasibleStop;
  }

  // The previous plan shifted to start at `t`; zero past its end.
  void shift_previous(double t, std::vector<Vec6>* out) const {
    for (size_t k = 0; k < out->size(); ++k)
      (*out)[k] = have_plan ? plan.command_at(t + (k + 0.5) * plan.dt) : Vec6::Zero();
  }

  // Every command within the speed bounds, and reduced where it would drive a joint past its
  // limit within the step. Non-finite entries become zero.
  void sanitize(const Vec6& q_start, std::vector<Vec6>* u) const {
    const ArmModel& m = problem.scene().defender.model;
    const double dt = settings.t_disc;
    Vec6 q = q_start;
    for (Vec6& uk : *u) {
      for (int j = 0; j < 6; ++j) {
        double v = std::isfinite(uk[j]) ? std::clamp(uk[j], -m.qdot_max[j], m.qdot_max[j]) : 0.0;
        if (q[j] + dt * v > m.q_max[j]) v = std::max(0.0, m.q_max[j] - q[j]) / dt;
        if (q[j] + dt * v < -m.q_max[j]) v = std::min(0.0, -m.q_max[j] - q[j]) / dt;
        v = std::clamp(v, -m.qdot_max[j], m.qdot_max[j]);
        uk[j] = v;
        q[j] += dt * v;
      }
    }
  }

  // Whether every command of `cmd` is finite and within the speed bounds (the rows that the
  // slack problem keeps hard).
  bool speeds_ok() const {
    const ArmModel& m = problem.scene().defender.model;
    for (const Vec6& uk : cmd)
      if (!uk.allFinite() || !((uk.cwiseAbs() - m.qdot_max).array() <= kAcceptViolation).all())
        return false;
    return true;
  }

  enum class Mode { kWarm, kCold, kSlack };

  // Whether an SQP run solved the elastic (slack) problem: converged, or stopped at a limit on
  // the way (which RhcSummary::limit says), rather than abandoned it; a failed line search or an
  // infeasible stop is not a solution of the slack problem.
  static bool elastic_problem_solved(const SqpSummary& ss) {
    return ss.status == SqpStatus::kConverged || ss.status == SqpStatus::kMaxIterations ||
           ss.status == SqpStatus::kTimeLimit;
  }
  static bool solved_or_feasible(const SqpSummary& ss) {
    return elastic_problem_solved(ss) || ss.max_violation <= kAcceptViolation;
  }

  // The SQP rungs. One elastic run covers rungs 1 and 2 of the ladder: an infeasible NLP
  // converges to the minimiser of the L1 slack problem with the same price. Returns the status,
  // or kStopped when nothing usable came out (the caller falls to the shifted plan).
  RhcStatus solve_sqp(const RhcInput& in, Mode mode, Clock::time_point deadline, RhcSummary* s) {
    if (mode == Mode::kWarm)
      shift_multipliers(in.time);
    else
      std::fill(lambda.begin(), lambda.end(), 0.0);
    SqpSummary ss;
    // A warm run that a cold retry follows may give up early while infeasible.
    const bool retry_on = mode == Mode::kWarm && settings.sqp_cold_retry;
    sqp.options().infeasible_stop_after = retry_on ? opt.warm_infeasible_stop : 0;
    bool got = run_sqp(warm, &ss, deadline);
    sqp.options().infeasible_stop_after = 0;
    s->iterations = ss.iterations;
    s->qp_iterations = ss.qp_iterations;
    s->qp_refused = ss.qp_refused;
    // With sqp_retry = "none" there is no retry, so no retry is cut short by the deadline.
    const bool warm_failed = !got || ss.max_violation > kAcceptViolation;
    const bool retry = retry_on && warm_failed;
    if (retry && Clock::now() >= deadline) {
      note_limit(RhcLimit::kTime, s);  // the cold retry is skipped
    } else if (retry) {
      // The warm start led to an infeasible stationary point of the L1 merit (the constraints
      // are not convex) or failed: start again from standing still, as the reference does,
      // and keep the better of the two.
      std::copy(x0.begin(), x0.end(), xf.begin());
      lambda_try.swap(lambda);
      std::fill(lambda.begin(), lambda.end(), 0.0);
      std::fill(zero.begin(), zero.end(), Vec6::Zero());
      SqpSummary sc;
      const bool got_cold = run_sqp(zero, &sc, deadline);
      s->iterations += sc.iterations;
      s->qp_iterations += sc.qp_iterations;
      s->qp_refused += sc.qp_refused;
      // A run that solved something (a plan within 1e-3, or the elastic problem converged or
      // stopped at a limit) is preferred to one that gave up; between equals, the lower merit.
      const bool warm_ok = got && solved_or_feasible(ss), cold_ok = solved_or_feasible(sc);
      if (got_cold &&
          (!got || (cold_ok && !warm_ok) || (cold_ok == warm_ok && sc.merit < ss.merit))) {
        ss = sc;
        got = true;
      } else {
        std::copy(xf.begin(), xf.end(), x0.begin());
        lambda.swap(lambda_try);
      }
    }
    message = to_string(ss.status);
    if (ss.status == SqpStatus::kTimeLimit) note_limit(RhcLimit::kTime, s);
    if (ss.status == SqpStatus::kMaxIterations) note_limit(RhcLimit::kIterations, s);
    if (!got) return RhcStatus::kStopped;
    problem.commands_from_x(x0.data(), &cmd);
    const bool elastic_solved = elastic_problem_solved(ss);
    RhcStatus status = RhcStatus::kStopped;
    if (mode == Mode::kSlack && speeds_ok() &&
        (elastic_solved || ss.max_violation <= kAcceptViolation)) {
      status = RhcStatus::kSlack;
    } else if (ss.status == SqpStatus::kConverged && ss.max_violation <= opt.sqp.feasibility_tol) {
      status = RhcStatus::kOptimal;
    } else if (ss.max_violation <= kAcceptViolation) {
      status = RhcStatus::kSuboptimal;
    } else if (opt.fallback && elastic_solved && speeds_ok()) {
      status = RhcStatus::kSlack;
    }
    if (status == RhcStatus::kStopped) return status;
    if (status == RhcStatus::kSlack) s->slack = ss.violation;
    lambda_prev = lambda;
    have_lambda = true;
    sol.x.assign(x0.begin(), x0.end());
    sol.lambda.assign(lambda.begin(), lambda.end());
    sol.objective = ss.cost;
    return status;
  }

  // The IPOPT rungs: the problem as posed (unless mode is kSlack), then the slack problem.
  RhcStatus solve_ipopt(Mode mode, Clock::time_point deadline, RhcSummary* s) {
    if (!ipopt.initialised()) {
      message = ipopt.message();
      return RhcStatus::kStopped;
    }
    if (mode != Mode::kSlack) {
      // The problem as posed, eq. (rhc).
      const IpoptOutcome o = run_ipopt(warm, false, deadline, s);
      message = ipopt.message();
      if (!sol.x.empty() && o != IpoptOutcome::kFailed) {
        const double viol = problem.max_violation(sol.x.data());
        if (o == IpoptOutcome::kSolved && viol <= ipopt_feasible) {
          problem.commands_from_x(sol.x.data(), &cmd);
          return RhcStatus::kOptimal;
        }
        // Acceptable, or at a limit, or converged but outside IPOPT's own tolerance: usable.
        if (viol <= kAcceptViolation) {
          problem.commands_from_x(sol.x.data(), &cmd);
          return RhcStatus::kSuboptimal;
        }
      }
    }
    if (!opt.fallback && mode != Mode::kSlack) return RhcStatus::kStopped;
    if (Clock::now() >= deadline) {
      // No time left for the second run: straight to the shifted plan.
      message += message.empty() ? "" : "; ";
      message += "slack: skipped, time limit";
      note_limit(RhcLimit::kTime, s);
      return RhcStatus::kStopped;
    }
    // Recovery: the blocking-plane and box rows softened with L1 slacks (SPEC 3.7), within
    // what is left of the deadline.
    const IpoptOutcome o = run_ipopt(warm, true, deadline, s);
    message += message.empty() ? "" : "; ";
    message += "slack: ";
    message += ipopt.message();
    if (sol.x.empty() || o == IpoptOutcome::kFailed) return RhcStatus::kStopped;
    // The slack problem keeps the speed rows hard; accept it if they hold.
    problem.commands_from_x(sol.x.data(), &cmd);
    if (!speeds_ok()) return RhcStatus::kStopped;
    s->slack = problem.terms(sol.x.data()).slack;
    return RhcStatus::kSlack;
  }

  const Plan& solve(const RhcInput& in, RhcSummary* summary, Mode mode) {
    const auto t_start = Clock::now();
    const auto t_wall = std::chrono::steady_clock::now();
    // One CPU-time deadline for the whole ladder (controller.max_cpu_time_ms), both solvers.
    const auto deadline =
        t_start + std::chrono::duration_cast<Clock::duration>(
                      std::chrono::duration<double>(settings.max_cpu_time));
    RhcSummary s;
    RhcStatus status = RhcStatus::kStopped;
    try {
      problem.set_state(in);
      shift_previous(in.time, &shifted);
      if (mode == Mode::kWarm) {
        warm = shifted;
      } else {
        std::fill(warm.begin(), warm.end(), Vec6::Zero());
      }
      message.clear();
      status = settings.solver == RhcSolver::kSqp ? solve_sqp(in, mode, deadline, &s)
                                                  : solve_ipopt(mode, deadline, &s);
      if (status == RhcStatus::kStopped && opt.fallback && have_plan) {
        cmd = shifted;
        status = RhcStatus::kShifted;
      }
      if (status == RhcStatus::kStopped) std::fill(cmd.begin(), cmd.end(), Vec6::Zero());
      sanitize(in.q_defender, &cmd);
      // Report the plan actually returned, as the hard problem sees it.
      problem.x_from_commands(cmd, xf.data());
      const RhcCostTerms t = problem.terms(xf.data());
      s.phi1 = t.phi1;
      s.phi2 = t.phi2;
      s.phi3 = t.phi3;
      s.effort = t.effort;
      s.cost = settings.gamma1 * t.phi1 + settings.gamma2 * t.phi2 + settings.gamma3 * t.phi3 +
               settings.gamma4 * t.effort + settings.gamma_meet * t.meet +
               settings.gamma_orient * t.orient + settings.gamma_rate * t.rate;
      s.meet = t.meet;
      s.max_violation = problem.max_violation(xf.data());
      s.solver_message = message;
    } catch (...) {
      // Nothing escapes solve(): stop where we are.
      std::fill(cmd.begin(), cmd.end(), Vec6::Zero());
      status = RhcStatus::kStopped;
      s.solver_message += " exception";
    }
    plan.t0 = in.time;
    plan.dt = settings.t_disc;
    plan.u = cmd;
    have_plan = status != RhcStatus::kStopped;
    if (status == RhcStatus::kShifted || status == RhcStatus::kStopped) have_lambda = false;
    s.status = status;
    s.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_wall).count();
    if (summary) *summary = s;
    return plan;
  }

  ControllerSettings settings;
  RhcOptions opt;
  RhcProblem problem;
  RhcSqp sqp;
  RhcSolution sol;
  RhcIpopt ipopt;  // after sol, which it writes
  double ipopt_feasible = 0.0;  // IPOPT's constraint tolerance as it applies to our bounds
  std::vector<double> lambda, lambda_prev, lambda_try;  // SQP multipliers (IPOPT's signs)
  std::vector<Vec6> zero;
  bool have_lambda = false;
  std::string message;
  std::vector<double> x0, xf;
  std::vector<Vec6> warm, shifted, cmd;
  Plan plan;
  bool have_plan = false;
};

Rhc::Rhc(const Scene& scene, const ControllerSettings& settings, const RhcOptions& options)
    : impl_(std::make_unique<Impl>(scene, settings, options)) {}
Rhc::~Rhc() = default;

const Plan& Rhc::solve(const RhcInput& in, RhcSummary* summary) {
  return impl_->solve(in, summary, Impl::Mode::kWarm);
}
const Plan& Rhc::solve_cold(const RhcInput& in, RhcSummary* summary) {
  return impl_->solve(in, summary, Impl::Mode::kCold);
}
const Plan& Rhc::solve_slack(const RhcInput& in, RhcSummary* summary) {
  return impl_->solve(in, summary, Impl::Mode::kSlack);
}
const Plan& Rhc::plan() const { return impl_->plan; }
void Rhc::reset() {
  impl_->have_plan = false;
  impl_->have_lambda = false;
}
RhcProblem& Rhc::problem() { return impl_->problem; }
const RhcSolution& Rhc::last_solution() const { return impl_->sol; }

}  // namespace engarde
