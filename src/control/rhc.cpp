#include "engarde/control/rhc.hpp"

#include <coin/IpIpoptApplication.hpp>
#include <coin/IpSolveStatistics.hpp>
#include <coin/IpTNLP.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "engarde/control/rhc_problem.hpp"
#include "engarde/control/sqp_rhc.hpp"

namespace engarde {

Vec6 Plan::command_at(double t) const {
  if (u.empty() || !(dt > 0.0)) return Vec6::Zero();
  const double k = std::floor((t - t0) / dt);
  if (!(k >= 0.0) || k >= static_cast<double>(u.size())) return Vec6::Zero();
  return u[static_cast<size_t>(k)];
}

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
  char buf[400];
  std::snprintf(buf, sizeof(buf),
                "RHC %s (%s)%s%s: %d iterations, cost %.6g [phi1 %.4g mm, phi2 %.4g mm, "
                "int phi3 %.4g px^2 s, effort %.4g (rad/s)^2 s], slack %.4g mm, "
                "max violation %.3g, %.3f ms",
                to_string(status), solver_message.c_str(), limit == RhcLimit::kNone ? "" : ", ",
                limit == RhcLimit::kNone ? "" : to_string(limit), iterations, cost, phi1, phi2,
                phi3, effort, slack, max_violation, wall_time * 1e3);
  return buf;
}

namespace {

// The time limit runs on the thread's CPU time (cpu_clock.hpp says why); wall_time is wall.
using Clock = ThreadCpuClock;

// IPOPT's view of RhcProblem. One object for the controller's lifetime; the problem's size never
// changes (the slacks are always variables, fixed at zero outside slack mode).
class RhcTnlp : public Ipopt::TNLP {
 public:
  RhcTnlp(RhcProblem* p, std::vector<double>* x0, RhcSolution* sol, bool exact_hessian)
      : p_(p), x0_(x0), sol_(sol), exact_hessian_(exact_hessian) {}

  bool get_nlp_info(Ipopt::Index& n, Ipopt::Index& m, Ipopt::Index& nnz_jac_g,
                    Ipopt::Index& nnz_h_lag, IndexStyleEnum& index_style) override {
    n = p_->num_variables();
    m = p_->num_constraints();
    nnz_jac_g = p_->nnz_jacobian();
    nnz_h_lag = exact_hessian_ ? p_->nnz_hessian() : 0;
    index_style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Ipopt::Index, Ipopt::Number* x_l, Ipopt::Number* x_u, Ipopt::Index,
                       Ipopt::Number* g_l, Ipopt::Number* g_u) override {
    p_->bounds(x_l, x_u, g_l, g_u);
    return true;
  }
  bool get_starting_point(Ipopt::Index n, bool init_x, Ipopt::Number* x, bool init_z,
                          Ipopt::Number*, Ipopt::Number*, Ipopt::Index, bool init_lambda,
                          Ipopt::Number*) override {
    if (init_z || init_lambda) return false;  // primal warm start only
    if (init_x) std::copy(x0_->begin(), x0_->begin() + n, x);
    return true;
  }
  bool eval_f(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number& f) override {
    return p_->cost(x, &f);
  }
  bool eval_grad_f(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number* g) override {
    return p_->cost_gradient(x, g);
  }
  bool eval_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Number* g) override {
    return p_->constraints(x, g);
  }
  bool eval_jac_g(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Index, Ipopt::Index,
                  Ipopt::Index* iRow, Ipopt::Index* jCol, Ipopt::Number* values) override {
    if (values == nullptr) {
      p_->jacobian_structure(iRow, jCol);
      return true;
    }
    return p_->jacobian_values(x, values);
  }
  bool eval_h(Ipopt::Index, const Ipopt::Number* x, bool, Ipopt::Number obj_factor, Ipopt::Index,
              const Ipopt::Number* lambda, bool, Ipopt::Index, Ipopt::Index* iRow,
              Ipopt::Index* jCol, Ipopt::Number* values) override {
    if (!exact_hessian_) return false;
    if (values == nullptr) {
      p_->hessian_structure(iRow, jCol);
      return true;
    }
    return p_->lagrangian_hessian(x, obj_factor, lambda, values);
  }
  void finalize_solution(Ipopt::SolverReturn, Ipopt::Index n, const Ipopt::Number* x,
                         const Ipopt::Number* z_L, const Ipopt::Number* z_U, Ipopt::Index m,
                         const Ipopt::Number* g, const Ipopt::Number* lambda,
                         Ipopt::Number obj_value, const Ipopt::IpoptData*,
                         Ipopt::IpoptCalculatedQuantities*) override {
    sol_->x.assign(x, x + n);
    sol_->z_l.assign(z_L, z_L + n);
    sol_->z_u.assign(z_U, z_U + n);
    sol_->lambda.assign(lambda, lambda + m);
    sol_->g.assign(g, g + m);
    sol_->objective = obj_value;
    finalized_ = true;
  }
  // Called once per IPOPT iteration (also in the restoration phase): false stops the run with
  // User_Requested_Stop, which is how the ladder's runs share one CPU-time deadline.
  bool intermediate_callback(Ipopt::AlgorithmMode, Ipopt::Index, Ipopt::Number, Ipopt::Number,
                             Ipopt::Number, Ipopt::Number, Ipopt::Number, Ipopt::Number,
                             Ipopt::Number, Ipopt::Number, Ipopt::Index, const Ipopt::IpoptData*,
                             Ipopt::IpoptCalculatedQuantities*) override {
    if (Clock::now() < deadline_) return true;
    deadline_hit_ = true;
    return false;
  }
  bool finalized_ = false;
  Clock::time_point deadline_ = Clock::time_point::max();
  bool deadline_hit_ = false;  // the last run was stopped by intermediate_callback

 private:
  RhcProblem* p_;
  std::vector<double>* x0_;
  RhcSolution* sol_;
  bool exact_hessian_;
};

// A plan's violation below this (mm, rad/s, rad) counts as feasible when IPOPT stopped at a limit.
constexpr double kAcceptViolation = 1e-3;

const char* ipopt_message(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Solve_Succeeded: return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level: return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected: return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small: return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates: return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop: return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found: return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded: return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed: return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation: return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded: return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom: return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition: return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option: return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected: return "Invalid_Number_Detected";
    default: return "IPOPT_Error";
  }
}

// IPOPT statuses after which its application holds no usable algorithm objects (an exception
// while building them, or before), so the next run must be a full OptimizeTNLP.
bool ipopt_setup_failed(Ipopt::ApplicationReturnStatus s) {
  return s == Ipopt::Invalid_Option || s == Ipopt::Unrecoverable_Exception ||
         s == Ipopt::NonIpopt_Exception_Thrown || s == Ipopt::Insufficient_Memory ||
         s == Ipopt::Internal_Error;
}

// The scenario's controller.sqp_iterations decides the SQP's iteration limit.
SqpOptions with_iterations(SqpOptions o, int iterations) {
  o.max_iterations = iterations;
  return o;
}

}  // namespace

struct Rhc::Impl {
  Impl(const Scene& scene, const ControllerSettings& s, const RhcOptions& o)
      : settings(s), opt(o), problem(scene, s, o.units),
        sqp(&problem, with_iterations(o.sqp, s.sqp_iterations)) {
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
    sol.lambda.reserve(problem.num_constraints());
    sol.g.reserve(problem.num_constraints());
    tnlp_raw = new RhcTnlp(&problem, &x0, &sol, o.exact_hessian);
    tnlp = tnlp_raw;
    init_status = Ipopt::Solve_Succeeded;
    for (IpoptRun& r : ipopt) {
      r.app = IpoptApplicationFactory();
      const Ipopt::ApplicationReturnStatus st = configure(*r.app);
      if (st != Ipopt::Solve_Succeeded) init_status = st;
    }
  }

  // The same options for both applications.
  Ipopt::ApplicationReturnStatus configure(Ipopt::IpoptApplication& app) const {
    const ControllerSettings& s = settings;
    const RhcOptions& o = opt;
    Ipopt::SmartPtr<Ipopt::OptionsList> ol = app.Options();
    ol->SetIntegerValue("print_level", o.print_level);
    ol->SetStringValue("sb", "yes");  // no banner
    // Exact Hessian by default: with L-BFGS IPOPT needed ~150 iterations on Example 1
    // (docs/controller.md); the kinematics' second derivatives are cheap and block-diagonal.
    ol->SetStringValue("hessian_approximation", o.exact_hessian ? "exact" : "limited-memory");
    ol->SetIntegerValue("max_iter", s.max_iterations);
    // No max_cpu_time (IPOPT's default 1e6 s): IPOPT 3.11 counts it from the first solve of an
    // application (IpoptData sets its CPU start time once), so every ReOptimizeTNLP after
    // max_cpu_time of accumulated CPU would stop at iteration 0. The solve's CPU-time
    // deadline (RhcTnlp::intermediate_callback) is the time limit instead.
    ol->SetNumericValue("max_cpu_time", 1e6);
    ol->SetNumericValue("tol", o.tol);
    ol->SetNumericValue("constr_viol_tol", o.constr_viol_tol);
    ol->SetNumericValue("acceptable_tol", o.acceptable_tol);
    ol->SetIntegerValue("acceptable_iter", o.acceptable_iter);
    ol->SetStringValue("mu_strategy", o.mu_strategy);
    if (o.timing_statistics) ol->SetStringValue("print_timing_statistics", "yes");
    ol->SetNumericValue("bound_relax_factor", o.bound_relax_factor);
    // MUMPS allocates its factorisation workspace at every factorisation, sized from its own
    // estimate plus this percentage (IPOPT's default 1000: eleven times the estimate). For
    // these ~400-variable KKT systems 20 % is enough, and IPOPT doubles it and refactorises if
    // MUMPS ever reports too little (error -9). Measured: Rhc.ReoptimizeGivesTheSamePlansAs-
    // Rebuilding 4.45 -> 4.2 s in Release, 33 -> 24 s under ASan, whose allocator maps and
    // poisons every large block afresh.
    ol->SetIntegerValue("mumps_mem_percent", 20);
    // No options file: Initialize() would read ipopt.opt from the working directory, and its
    // values override the ones set here, so a stray file could change the controller silently
    // (test Rhc.IgnoresAnIpoptOptFileInTheWorkingDirectory). The scenario is the only source.
    return app.Initialize(std::string());
  }

  // One IPOPT run from the commands `u`, stopped at `deadline`; the result lands in `sol`.
  // Iterations add to s->iterations, a limit hit is recorded in s->limit, and *limited says
  // whether the run stopped at its iteration limit or at the deadline.
  Ipopt::ApplicationReturnStatus run(const std::vector<Vec6>& u, bool slack,
                                     Clock::time_point deadline, RhcSummary* s, bool* limited) {
    problem.set_slack(slack);
    problem.x_from_commands(u, x0.data());
    tnlp_raw->finalized_ = false;
    tnlp_raw->deadline_ = deadline;
    tnlp_raw->deadline_hit_ = false;
    // The plain and the slack problem differ inside IPOPT (it removes the slacks that the plain
    // problem fixes at zero), so each has its own application; after its first solve a run only
    // re-initialises the iterates (ReOptimizeTNLP) instead of rebuilding the algorithm, the
    // linear solver and their options.
    IpoptRun& r = ipopt[slack ? 1 : 0];
    const Ipopt::ApplicationReturnStatus st =
        opt.reoptimize && r.built ? r.app->ReOptimizeTNLP(tnlp) : r.app->OptimizeTNLP(tnlp);
    r.built = !ipopt_setup_failed(st);
    Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = r.app->Statistics();
    if (Ipopt::IsValid(stats)) s->iterations += stats->IterationCount();
    problem.set_slack(false);
    if (!tnlp_raw->finalized_) sol.x.clear();
    const bool timed_out = (st == Ipopt::User_Requested_Stop && tnlp_raw->deadline_hit_) ||
                           st == Ipopt::Maximum_CpuTime_Exceeded;
    if (timed_out) {
      s->limit = RhcLimit::kTime;
    } else if (st == Ipopt::Maximum_Iterations_Exceeded && s->limit == RhcLimit::kNone) {
      s->limit = RhcLimit::kIterations;
    }
    *limited = timed_out || st == Ipopt::Maximum_Iterations_Exceeded;
    return st;
  }

  // IPOPT's return status, or what stopped it at our deadline.
  const char* run_message(Ipopt::ApplicationReturnStatus st) const {
    if (st == Ipopt::User_Requested_Stop && tnlp_raw->deadline_hit_)
      return "Maximum_Time_Exceeded";
    return ipopt_message(st);
  }

  // The previous cycle's multipliers moved to the new time: node k of this solve is node
  // k + shift of the last one; nodes past its end take the last node's multipliers.
  void shift_multipliers(double t) {
    const int N = problem.steps(), m = problem.num_constraints();
    if (!have_lambda) {
      std::fill(lambda.begin(), lambda.end(), 0.0);
      return;
    }
    const int shift = std::max(0, static_cast<int>(std::lround((t - plan.t0) / settings.t_disc)));
    const int per_node = (m - 6 * N - 2) / N;
    for (int k = 0; k < N; ++k) {
      const int from = std::min(k + shift, N - 1);
      for (int j = 0; j < 6; ++j) lambda[6 * k + j] = lambda_prev[6 * from + j];
      for (int r = 0; r < per_node; ++r)
        lambda[6 * N + k * per_node + r] = lambda_prev[6 * N + from * per_node + r];
    }
    lambda[m - 2] = lambda_prev[m - 2];
    lambda[m - 1] = lambda_prev[m - 1];
  }

  // One SQP run from the commands `u` (and the multipliers in `lambda`); true when it produced
  // a point (converged, or stopped at a limit), with its summary in `ss`.
  bool run_sqp(const std::vector<Vec6>& u, SqpSummary* ss,
               Clock::time_point deadline) {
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

  static bool converged(Ipopt::ApplicationReturnStatus s) {
    return s == Ipopt::Solve_Succeeded || s == Ipopt::Solved_To_Acceptable_Level;
  }

  enum class Mode { kWarm, kCold, kSlack };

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
      bool done = false;
      if (settings.solver == RhcSolver::kSqp) {
        // Real-time SQP: one elastic run covers rungs 1 and 2 of the ladder (an infeasible
        // NLP converges to the L1 slack problem's minimiser with the same price).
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
        s.iterations = ss.iterations;
        s.qp_iterations = ss.qp_iterations;
        // With sqp_retry = "none" there is no retry, so no retry is cut short by the deadline.
        const bool warm_failed = !got || ss.max_violation > kAcceptViolation;
        const bool retry = retry_on && warm_failed;
        if (retry && Clock::now() >= deadline) {
          s.limit = RhcLimit::kTime;  // the cold retry is skipped
        } else if (retry) {
          // The warm start led to an infeasible stationary point of the L1 merit (the
          // constraints are not convex) or failed: start again from standing still, as the
          // reference does, and keep the better of the two.
          std::copy(x0.begin(), x0.end(), xf.begin());
          lambda_try.swap(lambda);
          std::fill(lambda.begin(), lambda.end(), 0.0);
          std::fill(zero.begin(), zero.end(), Vec6::Zero());
          SqpSummary sc;
          const bool got_cold = run_sqp(zero, &sc, deadline);
          s.iterations += sc.iterations;
          s.qp_iterations += sc.qp_iterations;
          if (got_cold && (!got || sc.merit < ss.merit)) {
            ss = sc;
            got = true;
          } else {
            std::copy(xf.begin(), xf.end(), x0.begin());
            lambda.swap(lambda_try);
          }
        }
        message = to_string(ss.status);
        if (ss.status == SqpStatus::kTimeLimit) {
          s.limit = RhcLimit::kTime;
        } else if (ss.status == SqpStatus::kMaxIterations && s.limit == RhcLimit::kNone) {
          s.limit = RhcLimit::kIterations;
        }
        if (got) {
          problem.commands_from_x(x0.data(), &cmd);
          const ArmModel& m = problem.scene().defender.model;
          bool speeds_ok = true;
          for (const Vec6& uk : cmd)
            speeds_ok = speeds_ok && uk.allFinite() &&
                        ((uk.cwiseAbs() - m.qdot_max).array() <= kAcceptViolation).all();
          if (mode == Mode::kSlack && speeds_ok) {
            status = RhcStatus::kSlack;
            done = true;
          } else if (ss.max_violation <= kAcceptViolation) {
            status = ss.status == SqpStatus::kConverged ? RhcStatus::kOptimal
                                                        : RhcStatus::kSuboptimal;
            done = true;
          } else if ((opt.fallback || mode == Mode::kSlack) && speeds_ok) {
            status = RhcStatus::kSlack;
            done = true;
          }
          if (done && status == RhcStatus::kSlack) s.slack = ss.violation;
          if (done) {
            lambda_prev = lambda;
            have_lambda = true;
            sol.x.assign(x0.begin(), x0.end());
            sol.lambda.assign(lambda.begin(), lambda.end());
            sol.objective = ss.cost;
          }
        }
      } else if (init_status != Ipopt::Solve_Succeeded) {
        message = "IPOPT_Initialize_Failed";
      } else if (mode != Mode::kSlack) {
        // The problem as posed, eq. (rhc).
        bool limited = false;
        const auto st = run(warm, false, deadline, &s, &limited);
        message = run_message(st);
        if (!sol.x.empty()) {
          const double viol = problem.max_violation(sol.x.data());
          if ((converged(st) || limited) && viol <= kAcceptViolation) {
            problem.commands_from_x(sol.x.data(), &cmd);
            status = converged(st) ? RhcStatus::kOptimal : RhcStatus::kSuboptimal;
            done = true;
          }
        }
      }
      const bool try_slack = !done && (opt.fallback || mode == Mode::kSlack) &&
                             init_status == Ipopt::Solve_Succeeded &&
                             settings.solver == RhcSolver::kIpopt;
      if (try_slack && Clock::now() >= deadline) {
        // No time left for the second run: straight to the shifted plan.
        message += message.empty() ? "" : "; ";
        message += "slack: skipped, time limit";
        s.limit = RhcLimit::kTime;
      } else if (try_slack) {
        // Recovery: the blocking-plane and box rows softened with L1 slacks (SPEC 3.7), within
        // what is left of the deadline.
        bool limited = false;
        const auto st = run(warm, true, deadline, &s, &limited);
        message += message.empty() ? "" : "; ";
        message += "slack: ";
        message += run_message(st);
        if (!sol.x.empty() && (converged(st) || limited)) {
          // The slack problem keeps the speed rows hard; accept it if they hold.
          problem.commands_from_x(sol.x.data(), &cmd);
          const ArmModel& m = problem.scene().defender.model;
          bool ok = true;
          for (const Vec6& uk : cmd)
            ok = ok && uk.allFinite() &&
                 ((uk.cwiseAbs() - m.qdot_max).array() <= kAcceptViolation).all();
          if (ok) {
            status = RhcStatus::kSlack;
            done = true;
            s.slack = problem.terms(sol.x.data()).slack;
          }
        }
      }
      if (!done && opt.fallback && have_plan) {
        cmd = shifted;
        status = RhcStatus::kShifted;
        done = true;
      }
      if (!done) {
        std::fill(cmd.begin(), cmd.end(), Vec6::Zero());
        status = RhcStatus::kStopped;
      }
      sanitize(in.q_defender, &cmd);
      // Report the plan actually returned, as the hard problem sees it.
      problem.x_from_commands(cmd, xf.data());
      const RhcCostTerms t = problem.terms(xf.data());
      s.phi1 = t.phi1;
      s.phi2 = t.phi2;
      s.phi3 = t.phi3;
      s.effort = t.effort;
      s.cost = settings.gamma1 * t.phi1 + settings.gamma2 * t.phi2 + settings.gamma3 * t.phi3 +
               settings.gamma4 * t.effort;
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
  std::vector<double> lambda, lambda_prev, lambda_try;  // SQP multipliers (IPOPT's signs)
  std::vector<Vec6> zero;
  bool have_lambda = false;
  std::string message;
  // One IPOPT application per problem structure: [0] the problem as posed, [1] the slack problem.
  struct IpoptRun {
    Ipopt::SmartPtr<Ipopt::IpoptApplication> app;
    bool built = false;  // OptimizeTNLP has built its algorithm: ReOptimizeTNLP from now on
  };
  IpoptRun ipopt[2];
  Ipopt::SmartPtr<Ipopt::TNLP> tnlp;
  RhcTnlp* tnlp_raw = nullptr;  // owned by tnlp
  Ipopt::ApplicationReturnStatus init_status = Ipopt::Internal_Error;
  std::vector<double> x0, xf;
  std::vector<Vec6> warm, shifted, cmd;
  RhcSolution sol;
  Plan plan;
  bool have_plan = false;
};

Rhc::Rhc(const Scene& scene, const ControllerSettings& settings, double /*t_int*/,
         const RhcOptions& options)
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
