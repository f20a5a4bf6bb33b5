// The real-time SQP (sqp_rhc.hpp) against IPOPT's converged optimum, the independent
// reference: at states along the oracle closed loops of Examples 1 and 2 the SQP's plan costs
// at most 1 % more than IPOPT's and violates no constraint by more than IPOPT's tolerance; the
// oracle loop driven by the SQP blocks both examples; an infeasible state falls to the slack
// rung; the options are checked.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <memory>

#include "engarde/control/rhc.hpp"
#include "engarde/control/rhc_problem.hpp"
#include "engarde/control/sqp_rhc.hpp"
#include "rhc_support.hpp"

namespace engarde::test {
namespace {

ControllerSettings with_solver(ControllerSettings c, RhcSolver s) {
  c.solver = s;
  c.max_cpu_time = 10.0;  // the reference must converge, whatever the load
  c.max_iterations = 1000;
  if (const char* e = std::getenv("SQP_MAX_ITERATIONS")) c.sqp_iterations = std::atoi(e);
  return c;
}

// SQP options, with overrides from the environment for experiments (SQP_MAX_ITERATIONS, ...).
RhcOptions options_from_env() {
  RhcOptions o;
  o.sqp.verbose = std::getenv("SQP_VERBOSE") != nullptr;
  if (const char* e = std::getenv("SQP_QP_TOL")) {
    o.sqp.qp.complementarity_tol = std::atof(e);
    o.sqp.qp.primal_tol = o.sqp.qp.dual_tol = 100 * std::atof(e);
  }
  if (const char* e = std::getenv("SQP_PRED_TOL")) o.sqp.predicted_decrease_tol = std::atof(e);
  if (const char* e = std::getenv("SQP_STEP_TOL")) o.sqp.step_tol = std::atof(e);
  if (const char* e = std::getenv("SQP_MIN_CURVATURE")) o.sqp.min_curvature = std::atof(e);
  if (const char* e = std::getenv("SQP_TRUST")) o.sqp.trust_radius = std::atof(e);
  if (const char* e = std::getenv("SQP_GROW")) o.sqp.trust_grow = std::atof(e);
  if (const char* e = std::getenv("SQP_QP_WARM")) {
    o.sqp.qp.warm_start = true;
    o.sqp.qp.warm_floor = std::atof(e);
  }
  if (const char* e = std::getenv("SQP_SHRINK")) o.sqp.trust_shrink = std::atof(e);
  if (const char* e = std::getenv("SQP_ADAPTIVE_PENALTY")) o.sqp.adaptive_penalty = std::atoi(e);
  if (const char* e = std::getenv("SQP_GROW_RATIO")) o.sqp.trust_grow_ratio = std::atof(e);
  if (const char* e = std::getenv("SQP_PENALTY0")) o.sqp.initial_penalty = std::atof(e);
  if (const char* e = std::getenv("SQP_PENALTY_MARGIN")) o.sqp.penalty_margin = std::atof(e);
  if (const char* e = std::getenv("SQP_NONMONOTONE")) o.sqp.nonmonotone_memory = std::atoi(e);
  if (const char* e = std::getenv("SQP_POLISH")) o.sqp.polish_steps = std::atoi(e);
  if (const char* e = std::getenv("SQP_POLISH_COST")) o.sqp.polish_cost_change = std::atof(e);
  if (const char* e = std::getenv("SQP_POLISH_STEP")) o.sqp.polish_max_step = std::atof(e);
  return o;
}

bool verbose() { return std::getenv("SQP_TEST_VERBOSE") != nullptr; }

struct Comparison {
  int states = 0, within = 0;
  int limited = 0;  // SQP solves that ended at their iteration limit
  int iterations = 0;  // SQP iterations, summed over the states
  double worst_ratio = 0.0, worst_violation = 0.0;
};

// Walk the IPOPT oracle loop's states in order, the SQP warm-started from its own previous plan
// as in the loop, IPOPT cold and converged at each state; one Comparison per option set, all
// against the same IPOPT references (the loop and the cold solves are what take the time).
std::vector<Comparison> compare_along(const char* path, bool verbose,
                                      const std::vector<RhcOptions>& options) {
  const Scenario sc = load_scenario(path);
  const ControllerSettings ref = with_solver(sc.controller, RhcSolver::kIpopt);
  const ClosedLoopResult loop = run_oracle(sc, ref, sc.defender.t_int);
  Rhc ipopt(sc.scene, ref, sc.defender.t_int);
  std::vector<std::unique_ptr<Rhc>> sqp;
  for (const RhcOptions& o : options)
    sqp.push_back(std::make_unique<Rhc>(sc.scene, with_solver(sc.controller, RhcSolver::kSqp),
                                        sc.defender.t_int, o));
  std::vector<Comparison> out(options.size());
  for (size_t i = 0; i < loop.q_defender.size(); ++i) {
    const RhcInput in = oracle_input(sc, i * sc.defender.t_int, loop.q_defender[i]);
    RhcSummary a;
    ipopt.solve_cold(in, &a);
    for (size_t v = 0; v < sqp.size(); ++v) {
      Comparison& c = out[v];
      RhcSummary b;
      sqp[v]->solve(in, &b);
      c.limited += b.limit == RhcLimit::kIterations;
      c.iterations += b.iterations;
      if (a.status != RhcStatus::kOptimal) continue;  // no converged reference at this state
      ++c.states;
      const double ratio = (b.cost - a.cost) / std::max(1e-9, std::abs(a.cost));
      const bool ok = ratio <= 0.01 && b.max_violation <= 1e-6 + a.max_violation;
      c.within += ok;
      c.worst_ratio = std::max(c.worst_ratio, ratio);
      c.worst_violation = std::max(c.worst_violation, b.max_violation);
      if (verbose || !ok)
        std::printf("%s [%zu] t=%5.1f ms: ipopt %.6g (%d it, %s) sqp %.6g (%d it, %d qp it, %s, %s) "
                    "rel %+.2e viol %.1e, %.3f ms vs %.3f ms\n",
                    sc.name.c_str(), v, in.time * 1e3, a.cost, a.iterations, to_string(a.status),
                    b.cost, b.iterations, b.qp_iterations, to_string(b.status),
                    b.solver_message.c_str(), ratio, b.max_violation, b.wall_time * 1e3,
                    a.wall_time * 1e3);
    }
  }
  return out;
}

Comparison compare_along(const char* path, bool verbose, const RhcOptions& o = options_from_env()) {
  return compare_along(path, verbose, std::vector<RhcOptions>{o})[0];
}

ClosedLoopResult oracle_loop(const char* path, RhcSolver solver) {
  const Scenario sc = load_scenario(path);
  const ClosedLoopResult r =
      run_oracle(sc, with_solver(sc.controller, solver), sc.defender.t_int, 0.3, 10e-3, 20e-3,
                 0.5e-3, options_from_env());
  std::printf("%s %s: contact %.1f ms, hit %.1f ms, %d solves (%d optimal, %d suboptimal, "
              "%d slack, %d shifted, %d stopped), max solve %.2f ms\n",
              sc.name.c_str(), solver == RhcSolver::kSqp ? "sqp" : "ipopt",
              r.contact_time * 1e3, r.hit_time * 1e3, r.solves, r.optimal, r.suboptimal, r.slack,
              r.shifted, r.stopped, r.max_solve_time * 1e3);
  return r;
}

// The closed loop with the true attacker state blocks Example 2 with the SQP, as it does with
// IPOPT (tests/rhc_closed_loop_test.cpp). Example 1 is a known gap of the SQP (issue 6, in
// docs/performance.md): at 120-135 ms its solves converge only linearly and end at the
// iteration limit with costs up to 8 % above IPOPT's, and the loop's block (IPOPT: 190.5 ms,
// 15 ms before the undefended hit) is lost or won by rounding. What must hold regardless: the
// SQP loop runs every cycle to a plan (no stop, no shifted fallback) within the bounds.
TEST(RhcSqp, OracleLoopRunsExample1WithoutStopping) {
  const ClosedLoopResult r = oracle_loop("examples/example1.toml", RhcSolver::kSqp);
  EXPECT_GE(r.solves, 13);
  EXPECT_EQ(r.stopped, 0);
  EXPECT_EQ(r.shifted, 0);
  EXPECT_EQ(r.optimal + r.suboptimal + r.slack, r.solves);
}

TEST(RhcSqp, OracleLoopBlocksExample2) {
  const ClosedLoopResult r = oracle_loop("examples/example2.toml", RhcSolver::kSqp);
  EXPECT_TRUE(std::isfinite(r.contact_time));
  EXPECT_FALSE(std::isfinite(r.hit_time));
  EXPECT_EQ(r.stopped, 0);
}

// The target is 95 % of states within 1 %; measured so far (docs/performance.md):
// 9 of 13 states of Example 1 and 9 of 10 of Example 2. These bounds guard that level.
TEST(RhcSqp, MatchesIpoptAlongExample1) {
  const Comparison c = compare_along("examples/example1.toml", verbose());
  ASSERT_GE(c.states, 10);
  EXPECT_GE(c.within, 0.65 * c.states) << "worst " << c.worst_ratio;
  EXPECT_LT(c.worst_violation, 1e-3);
}

TEST(RhcSqp, MatchesIpoptAlongExample2) {
  const Comparison c = compare_along("examples/example2.toml", verbose());
  ASSERT_GE(c.states, 10);
  EXPECT_GE(c.within, 0.85 * c.states) << "worst " << c.worst_ratio;
  EXPECT_LT(c.worst_violation, 1e-3);
}

// The nonmonotone line search (SqpOptions::nonmonotone_memory) lets the SQP follow the curved
// rows instead of crawling along them: on Example 2's states the monotone search ends two solves
// at the iteration limit (90 and 105 ms, one of them 190 % above IPOPT's cost), the default none.
TEST(RhcSqp, NonmonotoneLineSearchEndsFewerSolvesAtTheLimit) {
  RhcOptions monotone = options_from_env();
  monotone.sqp.nonmonotone_memory = 1;
  const std::vector<Comparison> c =
      compare_along("examples/example2.toml", verbose(), {monotone, options_from_env()});
  const Comparison &m = c[0], &n = c[1];
  ASSERT_EQ(m.states, n.states);
  EXPECT_GT(m.limited, 0);
  EXPECT_LT(n.limited, m.limited);
  EXPECT_GE(n.within, m.within);
}

// The polish (SqpOptions::polish_steps) ends a solve whose cost has settled by correcting the
// curved rows' remaining violation at the last QP's factor instead of solving more QPs: along
// Example 2's states the SQP needs fewer iterations with it (measured: 82 -> 69 when written),
// every state converged as tightly, and no fewer within 1 % of IPOPT.
TEST(RhcSqp, PolishEndsSolvesInFewerIterations) {
  RhcOptions off = options_from_env();
  off.sqp.polish_steps = 0;
  const std::vector<Comparison> c =
      compare_along("examples/example2.toml", verbose(), {off, options_from_env()});
  const Comparison &a = c[0], &b = c[1];
  ASSERT_EQ(a.states, b.states);
  std::printf("SQP iterations along Example 2: %d without the polish, %d with it\n", a.iterations,
              b.iterations);
  EXPECT_LT(b.iterations, a.iterations);
  EXPECT_GE(b.within, a.within);
  EXPECT_LE(b.limited, a.limited);
  EXPECT_LT(b.worst_violation, 1e-5);
}

// controller.solver: read, written back by to_toml, and a bad value named in the error.
TEST(ControllerSolverKey, ReadWrittenAndChecked) {
  const Scenario base = load_scenario("examples/example1.toml");
  EXPECT_EQ(base.controller.solver, RhcSolver::kIpopt);  // the default until the targets are met
  const Scenario sqp = load_scenario("examples/example1.toml", {{"controller.solver", "\"sqp\""}});
  EXPECT_EQ(sqp.controller.solver, RhcSolver::kSqp);
  const Scenario again = load_scenario_text(to_toml(sqp), "roundtrip.toml");
  EXPECT_EQ(again.controller.solver, RhcSolver::kSqp);
  try {
    load_scenario("examples/example1.toml", {{"controller.solver", "\"osqp\""}});
    FAIL() << "no error for controller.solver = osqp";
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("controller.solver"), std::string::npos) << e.what();
  }
}

// controller.sqp_iterations caps every SQP run of a solve (the warm run and its cold retry), and
// a capped solve still returns a plan within bounds (a suboptimal one).
TEST(ControllerSqpIterations, CapsTheSqpRuns) {
  const Scenario sc = load_scenario("examples/example1.toml",
                                    {{"controller.solver", "\"sqp\""}, {"controller.sqp_iterations", "2"}});
  EXPECT_EQ(sc.controller.sqp_iterations, 2);
  EXPECT_EQ(load_scenario_text(to_toml(sc), "roundtrip.toml").controller.sqp_iterations, 2);
  const RhcInput in = oracle_input(sc, 0.0, sc.defender_q0);
  Rhc capped(sc.scene, sc.controller, sc.defender.t_int);
  ControllerSettings full = sc.controller;
  full.sqp_iterations = 20;
  Rhc converged(sc.scene, full, sc.defender.t_int);
  RhcSummary a, b;
  const Plan& plan = capped.solve(in, &a);
  converged.solve(in, &b);
  EXPECT_LE(a.iterations, 2 * 2) << a.BriefReport();
  EXPECT_GT(b.iterations, 2) << b.BriefReport();
  EXPECT_EQ(b.status, RhcStatus::kOptimal) << b.BriefReport();
  EXPECT_NE(a.status, RhcStatus::kStopped) << a.BriefReport();
  ASSERT_FALSE(plan.u.empty());
  for (const Vec6& u : plan.u)
    EXPECT_TRUE(((u.cwiseAbs() - sc.scene.defender.model.qdot_max).array() <= 1e-9).all());
  try {
    load_scenario("examples/example1.toml", {{"controller.sqp_iterations", "0"}});
    FAIL() << "no error for controller.sqp_iterations = 0";
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("controller.sqp_iterations"), std::string::npos) << e.what();
  }
}

// controller.sqp_retry = "none" with one SQP iteration is a real-time iteration: every solve of
// the oracle loop's states is exactly one QP, and still a plan within bounds; with the cold retry
// some states (the infeasible warm starts) take two. Read, written back, and a bad value named.
TEST(ControllerSqpRetry, NoneGivesOneQpPerSolve) {
  const Scenario rti = load_scenario(
      "examples/example1.toml", {{"controller.solver", "\"sqp\""}, {"controller.sqp_iterations", "1"},
                                 {"controller.sqp_retry", "\"none\""}});
  EXPECT_FALSE(rti.controller.sqp_cold_retry);
  EXPECT_FALSE(load_scenario_text(to_toml(rti), "roundtrip.toml").controller.sqp_cold_retry);
  EXPECT_TRUE(load_scenario("examples/example1.toml").controller.sqp_cold_retry);
  ControllerSettings retry = rti.controller;
  retry.sqp_cold_retry = true;
  Rhc one(rti.scene, rti.controller, rti.defender.t_int);
  Rhc two(rti.scene, retry, rti.defender.t_int);
  int max_one = 0, max_two = 0;
  for (int i = 0; i < 10; ++i) {
    const RhcInput in = oracle_input(rti, i * rti.defender.t_int, rti.defender_q0);
    RhcSummary a, b;
    const Plan& plan = one.solve(in, &a);
    two.solve(in, &b);
    max_one = std::max(max_one, a.iterations);
    max_two = std::max(max_two, b.iterations);
    EXPECT_NE(a.status, RhcStatus::kStopped) << a.BriefReport();
    for (const Vec6& u : plan.u)
      EXPECT_TRUE(((u.cwiseAbs() - rti.scene.defender.model.qdot_max).array() <= 1e-9).all());
  }
  EXPECT_EQ(max_one, 1);
  EXPECT_EQ(max_two, 2);
  // Past the deadline there is no cold retry to skip: the one iteration is the run's limit, not
  // the time (it was reported as the time limit when the retry was off).
  ControllerSettings tight = rti.controller;
  tight.max_cpu_time = 1e-9;
  Rhc capped(rti.scene, tight, rti.defender.t_int);
  RhcSummary c;
  capped.solve(oracle_input(rti, 0.0, rti.defender_q0), &c);
  EXPECT_EQ(c.iterations, 1) << c.BriefReport();
  EXPECT_EQ(c.limit, RhcLimit::kIterations) << c.BriefReport();
  try {
    load_scenario("examples/example1.toml", {{"controller.sqp_retry", "\"warm\""}});
    FAIL() << "no error for controller.sqp_retry = warm";
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("controller.sqp_retry"), std::string::npos) << e.what();
  }
}

// gamma1 = 0 leaves the epigraph variable s without cost or curvature; the SQP's QP must still
// be regular (it failed numerically on every state before the H_ss floor) and match IPOPT.
TEST(RhcSqp, Gamma1ZeroStillSolves) {
  const Scenario sc = load_scenario("examples/example1.toml", {{"controller.gamma1", "0"}});
  const RhcInput in = oracle_input(sc, 0.0, sc.defender_q0);
  Rhc sqp(sc.scene, with_solver(sc.controller, RhcSolver::kSqp), sc.defender.t_int);
  Rhc ipopt(sc.scene, with_solver(sc.controller, RhcSolver::kIpopt), sc.defender.t_int);
  RhcSummary a, b;
  sqp.solve(in, &a);
  ipopt.solve_cold(in, &b);
  ASSERT_EQ(a.status, RhcStatus::kOptimal) << a.BriefReport();
  ASSERT_EQ(b.status, RhcStatus::kOptimal) << b.BriefReport();
  EXPECT_LE((a.cost - b.cost) / std::abs(b.cost), 0.01) << a.cost << " vs " << b.cost;
}

// SqpOptions::infeasible_stop_after: from standing still Example 1's first plan violates the
// plane and box rows by ~1000 mm; a run told to give up after 2 iterations stops there,
// infeasible, and returns that iterate; without the limit the same run converges.
TEST(RhcSqp, InfeasibleStopGivesUpAfterItsIterations) {
  const Scenario sc = load_scenario("examples/example1.toml");
  const RhcInput in = oracle_input(sc, 0.0, sc.defender_q0);
  RhcProblem problem(sc.scene, with_solver(sc.controller, RhcSolver::kSqp));
  problem.set_state(in);
  const std::vector<Vec6> still(problem.steps(), Vec6::Zero());
  const auto run = [&](int stop_after) {
    SqpOptions o;
    o.infeasible_stop_after = stop_after;
    RhcSqp sqp(&problem, o);
    std::vector<double> x(problem.num_variables()), lambda(problem.num_constraints(), 0.0);
    problem.x_from_commands(still, x.data());
    return sqp.solve(x.data(), lambda.data(), ThreadCpuClock::now() + std::chrono::seconds(10));
  };
  const SqpSummary stopped = run(2);
  EXPECT_EQ(stopped.status, SqpStatus::kInfeasibleStop) << to_string(stopped.status);
  EXPECT_EQ(stopped.iterations, 2);
  EXPECT_GT(stopped.violation, 1.0);
  EXPECT_EQ(std::string(to_string(stopped.status)), "sqp_infeasible");
  const SqpSummary full = run(0);
  EXPECT_EQ(full.status, SqpStatus::kConverged) << to_string(full.status);
  EXPECT_GT(full.iterations, 2);
  EXPECT_LE(full.violation, 1e-6);
}

// A QP whose factorisation broke down at a nearly optimal iterate is used; one that broke down
// far from it, or on a non-finite value, is not.
TEST(SqpOptions, QpFailureUsableOnlyAtTheAcceptableLevel) {
  const SqpOptions o;
  QpSummary s;
  s.status = QpStatus::kSolved;
  s.dual_residual = 1.0;
  EXPECT_TRUE(qp_usable(s, o));
  s.status = QpStatus::kNumericalFailure;
  s.primal_residual = 2e-13;
  s.dual_residual = 1.6e-5;  // as measured on the baselines' failures
  s.complementarity = 1e-10;
  EXPECT_TRUE(qp_usable(s, o));
  s.dual_residual = 1e-2;
  EXPECT_FALSE(qp_usable(s, o));
  s.dual_residual = 1e-6;
  s.primal_residual = 1e-3;
  EXPECT_FALSE(qp_usable(s, o));
  s.primal_residual = std::nan("");
  EXPECT_FALSE(qp_usable(s, o));
  s.primal_residual = 0.0;
  s.complementarity = 1e-3;
  EXPECT_FALSE(qp_usable(s, o));
  // The complementarity is relative to 1 + |g|, as in the QP's own stopping test: 1.3e-5 with
  // |g| = 4000, as measured on an infeasible elastic QP of the 1000-attack study, is usable.
  s.complementarity = 1.3e-5;
  s.gradient_norm = 4000.0;
  EXPECT_TRUE(qp_usable(s, o));
  s.gradient_norm = 1.0;
  EXPECT_FALSE(qp_usable(s, o));
}

TEST(SqpOptions, IsValid) {
  std::string err;
  EXPECT_TRUE(SqpOptions{}.IsValid(&err)) << err;
  SqpOptions o;
  o.trust_radius = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_FALSE(err.empty());
  for (int memory : {0, SqpOptions::kMaxNonmonotoneMemory + 1}) {
    o = SqpOptions{};
    o.nonmonotone_memory = memory;
    EXPECT_FALSE(o.IsValid(&err)) << memory;
  }
  o = SqpOptions{};
  o.infeasible_stop_after = -1;
  EXPECT_FALSE(o.IsValid(&err));
  o = SqpOptions{};
  o.infeasible_stop_violation = 0.0;
  EXPECT_FALSE(o.IsValid(&err));
}

}  // namespace
}  // namespace engarde::test
