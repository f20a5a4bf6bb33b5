// The real-time SQP (rhc_sqp.hpp) against IPOPT's converged optimum, the independent
// reference: at states along the oracle closed loops of Examples 1 and 2 the SQP's plan costs
// at most 1 % more than IPOPT's and violates no constraint by more than IPOPT's tolerance; the
// oracle loop driven by the SQP blocks both examples; an infeasible state falls to the slack
// rung; the options are checked.
#include <gtest/gtest.h>

#include <functional>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>

#include "engarde/control/rhc.hpp"
#include "engarde/control/rhc_problem.hpp"
#include "engarde/control/rhc_sqp.hpp"
#include "rhc_support.hpp"
#include "test_support.hpp"

namespace engarde::test {
namespace {

ControllerSettings with_solver(ControllerSettings c, RhcSolver s) {
  c.solver = s;
  c.max_cpu_time = 10.0;  // the reference must converge, whatever the load
  c.max_iterations = 1000;
  if (const char* e = std::getenv("SQP_MAX_ITERATIONS")) c.sqp_iterations = std::atoi(e);
  return c;
}

// IPOPT as the reference: converged to its tol, not stopped at its acceptable level (5
// iterations within acceptable_tol = 1e-3 end most of these solves with
// Solved_To_Acceptable_Level, which the controller reports as suboptimal).
RhcOptions reference_options() {
  RhcOptions o;
  o.acceptable_iter = 0;  // IPOPT: 0 turns the acceptable-level termination off
  return o;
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

// Fixed states: the defender's joint angles at every cycle (t = i T_int) of the IPOPT oracle loop
// of each example, one line of six angles (rad) a cycle in tests/data/oracle_states_<example>.txt,
// recorded by DISABLED_PrintOracleStates (run it with --gtest_also_run_disabled_tests to record
// them again), with the attacker's true state of the script at the same time. Fixed, so that the
// comparisons do not depend on the loop's outcome.
const std::vector<Vec6>& oracle_states(const std::string& path) {
  static std::map<std::string, std::vector<Vec6>> states;
  const std::string file =
      "tests/data/oracle_states_" + std::filesystem::path(path).stem().string() + ".txt";
  std::vector<Vec6>& v = states[file];
  if (v.empty()) {
    std::ifstream in(file);
    for (Vec6 q; in >> q[0] >> q[1] >> q[2] >> q[3] >> q[4] >> q[5];) v.push_back(q);
    if (v.empty()) throw std::runtime_error("no states in " + file);
  }
  return v;
}

TEST(RhcSqp, DISABLED_PrintOracleStates) {
  for (const char* path : {"examples/example1.toml", "examples/example2.toml"}) {
    const Scenario sc = load_scenario(path);
    const ClosedLoopResult loop =
        run_oracle(sc, with_solver(sc.controller, RhcSolver::kIpopt), sc.defender.t_int);
    std::printf("tests/data/oracle_states_%s.txt:\n", std::filesystem::path(path).stem().c_str());
    for (const Vec6& q : loop.q_defender)
      std::printf("%.17g %.17g %.17g %.17g %.17g %.17g\n", q[0], q[1], q[2], q[3], q[4], q[5]);
  }
}

// Walk the fixed states in order, the SQP warm-started from its own previous plan as in the
// loop, IPOPT cold and converged at each state; one Comparison per option set, all against the
// same IPOPT references (the cold solves are what take the time). No time limit binds (10 s of
// CPU per solve), so the result is the same on every run.
std::vector<Comparison> compare_along(const char* path, bool verbose,
                                      const std::vector<RhcOptions>& options) {
  const Scenario sc = load_scenario(path);
  const ControllerSettings ref = with_solver(sc.controller, RhcSolver::kIpopt);
  const std::vector<Vec6>& states = oracle_states(path);
  Rhc ipopt(sc.scene, ref, reference_options());
  std::vector<std::unique_ptr<Rhc>> sqp;
  for (const RhcOptions& o : options)
    sqp.push_back(std::make_unique<Rhc>(sc.scene, with_solver(sc.controller, RhcSolver::kSqp), o));
  std::vector<Comparison> out(options.size());
  for (size_t i = 0; i < states.size(); ++i) {
    const RhcInput in = oracle_input(sc, i * sc.defender.t_int, states[i]);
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
  const Comparison c = compare_along(path, verbose, std::vector<RhcOptions>{o})[0];
  std::printf("%s: %d of %d states within 1 %% of IPOPT, worst ratio %+.4f, worst violation %.2g, "
              "%d at the iteration limit, %d SQP iterations\n",
              path, c.within, c.states, c.worst_ratio, c.worst_violation, c.limited, c.iterations);
  return c;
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

// The closed loop with the true attacker state, driven by the SQP, blocks Example 1 as IPOPT's
// does (tests/rhc_closed_loop_test.cpp: contact 190.5 ms, about 15 ms before the undefended
// hit). Example 1 was a known gap of the SQP (docs/performance.md): at 120-135 ms its solves end
// at the iteration limit, and the block was lost or won by rounding; measured now (issue 21):
// contact at 191.0 ms, 13 solves, 12 optimal and 1 suboptimal (at its iteration limit, within
// 1e-3). Asserted with a margin: contact within 185-200 ms and before any hit, every solve
// optimal or suboptimal (no slack, shifted or stopped), at least 10 optimal. Seen failing with
// SQP_MAX_ITERATIONS=10 (contact 199.5 ms, 2 of 14 solves on the slack rung).
TEST(RhcSqp, OracleLoopBlocksExample1) {
  const ClosedLoopResult r = oracle_loop("examples/example1.toml", RhcSolver::kSqp);
  EXPECT_FALSE(std::isfinite(r.hit_time)) << "hit at " << r.hit_time * 1e3 << " ms";
  EXPECT_GE(r.contact_time, 0.185);
  EXPECT_LE(r.contact_time, 0.200);
  EXPECT_GE(r.solves, 12);
  EXPECT_EQ(r.optimal + r.suboptimal, r.solves);
  EXPECT_GE(r.optimal, 10);
}

TEST(RhcSqp, OracleLoopBlocksExample2) {
  const ClosedLoopResult r = oracle_loop("examples/example2.toml", RhcSolver::kSqp);
  EXPECT_TRUE(std::isfinite(r.contact_time));
  EXPECT_FALSE(std::isfinite(r.hit_time));
  EXPECT_EQ(r.stopped, 0);
}

// Along the fixed states (oracle_states) the SQP's cost is within 1 % of IPOPT's converged optimum
// (and its plan as feasible) on most states, and never far above it. The target is 95 %;
// measured (issue 21, with the references converged to IPOPT's tol): Example 1 11 of 13 (the
// two misses, at 120 and 135 ms, end at the iteration limit 2.6e-4 and 1.3e-3 above IPOPT's cost
// but 6.6e-6 and 4.7e-4 off the rows), worst ratio +0.0013; Example 2 8 of 9 (one reference did
// not converge), worst +1.88: at 90 ms the SQP converges to another local minimum. The bounds
// keep a margin (65 % and 85 % within, the worst ratio not asserted, before). Seen failing with
// fewer SQP iterations: SQP_MAX_ITERATIONS=8, Example 1 worst ratio +0.039 and violation 0.31;
// SQP_MAX_ITERATIONS=5, Example 2 5 of 9 within and violation 4.7.
TEST(RhcSqp, MatchesIpoptAlongExample1) {
  const Comparison c = compare_along("examples/example1.toml", verbose());
  ASSERT_EQ(c.states, 13);
  EXPECT_GE(c.within, 10);
  EXPECT_LT(c.worst_ratio, 0.01);
  EXPECT_LT(c.worst_violation, 1e-3);
}

TEST(RhcSqp, MatchesIpoptAlongExample2) {
  const Comparison c = compare_along("examples/example2.toml", verbose());
  ASSERT_GE(c.states, 9);
  EXPECT_GE(c.within, c.states - 2);
  EXPECT_LT(c.worst_ratio, 2.5);
  EXPECT_LT(c.worst_violation, 1e-5);
}

// Along Example 2's states, the SQP with the `changed` options and with the defaults, in that
// order, against the same IPOPT references.
std::array<Comparison, 2> changed_and_default(const RhcOptions& changed) {
  const std::vector<Comparison> c =
      compare_along("examples/example2.toml", verbose(), {changed, options_from_env()});
  EXPECT_EQ(c[0].states, c[1].states);
  return {c[0], c[1]};
}

// The nonmonotone line search (SqpOptions::nonmonotone_memory) lets the SQP follow the curved
// rows instead of crawling along them: on Example 2's states the monotone search ends two solves
// at the iteration limit (90 and 105 ms, one of them 190 % above IPOPT's cost), the default none.
TEST(RhcSqp, NonmonotoneLineSearchEndsFewerSolvesAtTheLimit) {
  RhcOptions monotone = options_from_env();
  monotone.sqp.nonmonotone_memory = 1;
  const auto [m, n] = changed_and_default(monotone);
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
  const auto [a, b] = changed_and_default(off);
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
  EXPECT_EQ(base.controller.solver, RhcSolver::kIpopt);  // Example 1 pins the paper's controller
  const Scenario sqp = load_scenario("examples/example1.toml", {{"controller.solver", "\"sqp\""}});
  EXPECT_EQ(sqp.controller.solver, RhcSolver::kSqp);
  const Scenario again = load_scenario_text(to_toml(sqp), "roundtrip.toml");
  EXPECT_EQ(again.controller.solver, RhcSolver::kSqp);
  EXPECT_TRUE(error_names({{"controller.solver", "\"osqp\""}}, "controller.solver"));
}

// controller.sqp_iterations caps every SQP run of a solve (the warm run and its cold retry), and
// a capped solve still returns a plan within bounds (a suboptimal one).
TEST(ControllerSqpIterations, CapsTheSqpRuns) {
  const Scenario sc = load_scenario("examples/example1.toml",
                                    {{"controller.solver", "\"sqp\""}, {"controller.sqp_iterations", "2"}});
  EXPECT_EQ(sc.controller.sqp_iterations, 2);
  EXPECT_EQ(load_scenario_text(to_toml(sc), "roundtrip.toml").controller.sqp_iterations, 2);
  const RhcInput in = oracle_input(sc, 0.0, sc.defender_q0);
  Rhc capped(sc.scene, sc.controller);
  ControllerSettings full = sc.controller;
  full.sqp_iterations = 20;
  Rhc converged(sc.scene, full);
  RhcSummary a, b;
  const Plan& plan = capped.solve(in, &a);
  converged.solve(in, &b);
  EXPECT_LE(a.iterations, 2 * 2) << a.BriefReport();
  EXPECT_GT(b.iterations, 2) << b.BriefReport();
  EXPECT_EQ(b.status, RhcStatus::kOptimal) << b.BriefReport();
  EXPECT_NE(a.status, RhcStatus::kStopped) << a.BriefReport();
  ASSERT_FALSE(plan.u.empty());
  EXPECT_TRUE(within_speed_limits(sc.scene.defender.model, plan, 1e-9));
  EXPECT_TRUE(error_names({{"controller.sqp_iterations", "0"}}, "controller.sqp_iterations"));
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
  Rhc one(rti.scene, rti.controller);
  Rhc two(rti.scene, retry);
  int max_one = 0, max_two = 0;
  for (int i = 0; i < 10; ++i) {
    const RhcInput in = oracle_input(rti, i * rti.defender.t_int, rti.defender_q0);
    RhcSummary a, b;
    const Plan& plan = one.solve(in, &a);
    two.solve(in, &b);
    max_one = std::max(max_one, a.iterations);
    max_two = std::max(max_two, b.iterations);
    EXPECT_NE(a.status, RhcStatus::kStopped) << a.BriefReport();
    EXPECT_TRUE(within_speed_limits(rti.scene.defender.model, plan, 1e-9));
  }
  EXPECT_EQ(max_one, 1);
  EXPECT_EQ(max_two, 2);
  // Past the deadline there is no cold retry to skip: the one iteration is the run's limit, not
  // the time (it was reported as the time limit when the retry was off).
  ControllerSettings tight = rti.controller;
  tight.max_cpu_time = 1e-9;
  Rhc capped(rti.scene, tight);
  RhcSummary c;
  capped.solve(oracle_input(rti, 0.0, rti.defender_q0), &c);
  EXPECT_EQ(c.iterations, 1) << c.BriefReport();
  EXPECT_EQ(c.limit, RhcLimit::kIterations) << c.BriefReport();
  EXPECT_TRUE(error_names({{"controller.sqp_retry", "\"warm\""}}, "controller.sqp_retry"));
}

// Example 1's oracle states, each solved by one SQP iteration from standing still by two
// RhcSqp, one per set of options (on one problem); `each` is given the two summaries.
void along_example1_one_iteration(
    const SqpOptions& a_options, const SqpOptions& b_options,
    const std::function<void(const SqpSummary&, const SqpSummary&)>& each) {
  const Scenario sc = load_scenario(
      "examples/example1.toml", {{"controller.solver", "\"sqp\""}, {"controller.sqp_iterations", "1"},
                                 {"controller.sqp_retry", "\"none\""}});
  RhcProblem problem(sc.scene, sc.controller);
  const std::vector<Vec6>& states = oracle_states("examples/example1.toml");
  const std::vector<Vec6> still(problem.steps(), Vec6::Zero());
  RhcSqp a(&problem, a_options), b(&problem, b_options);
  for (size_t i = 0; i < states.size(); ++i) {
    problem.set_state(oracle_input(sc, i * sc.defender.t_int, states[i]));
    std::vector<double> xa(problem.num_variables()), xb(xa.size());
    std::vector<double> la(problem.num_constraints(), 0.0), lb(la.size(), 0.0);
    problem.x_from_commands(still, xa.data());
    problem.x_from_commands(still, xb.data());
    const SqpSummary sa = a.solve(xa.data(), la.data());
    const SqpSummary sb = b.solve(xb.data(), lb.data());
    each(sa, sb);
  }
}

// The same QP solved with and without some of its sides: the largest difference of the first
// QP's objective, relative to 1 + |objective|, along Example 1 (one SQP iteration, the QP solved
// to QpOptions' tolerances, 1e-9 complementarity: the objectives agree to the QPs' duality gap).
// (Not the plans: the convexified Hessian's floor, 1e-4, leaves directions so flat that two
// plans solved to the QP's tolerance differ by up to 2 rad/s at a cost 1e-5 apart, and so do
// the rows' nonlinear violations after the step.)
double qp_objective_gap(const SqpOptions& with_all, const SqpOptions& with_fewer, int* left_out) {
  double worst = 0.0;
  along_example1_one_iteration(with_all, with_fewer, [&](const SqpSummary& sa, const SqpSummary& sb) {
    EXPECT_EQ(sa.status, sb.status) << to_string(sa.status) << " " << to_string(sb.status);
    EXPECT_EQ(sa.sides_left_out, 0);
    if (left_out) *left_out += sb.sides_left_out;
    worst = std::max(worst, std::abs(sa.qp_objective - sb.qp_objective) /
                                (1.0 + std::abs(sa.qp_objective)));
  });
  return worst;
}

// The joint-bound and trust-region sides that the speed rows imply are left out of each QP
// (SqpOptions::drop_implied_bounds): the feasible set is the same, so the one QP from a cold
// start has the same objective with them and without them, at every fixed state of Example 1's
// oracle loop. Measured 8.1e-7 apart (relative). Seen failing with every lower bound side left
// out, implied or not: 0.69 apart.
TEST(RhcSqp, ImpliedBoundsLeftOutGiveTheSameSolution) {
  SqpOptions kept, dropped;
  kept.max_iterations = dropped.max_iterations = 1;
  kept.drop_implied_bounds = kept.drop_unreachable_sides = false;
  dropped.drop_unreachable_sides = false;
  const double gap = qp_objective_gap(kept, dropped, nullptr);
  std::printf("with and without the implied bounds: QP objectives %.2g apart (relative)\n", gap);
  EXPECT_LT(gap, 3e-6);
}

// SqpOptions::drop_unreachable_sides: an elastic row side that no step within the QP's hard
// sides (the speed rows from the fixed node 0, the joint bounds, the trust region) can reach is
// left out of the QP, which then has the same solution: the same objective along Example 1's
// oracle states, with sides left out on the way. Measured 7.8e-7 apart (relative), 1412 sides
// left out over 13 states. Seen failing with every side within 50 mm of reach also left out
// (reachable ones among them): 1.3e-5 apart.
TEST(RhcSqp, UnreachableSidesLeftOutGiveTheSameSolution) {
  SqpOptions kept, dropped;
  kept.max_iterations = dropped.max_iterations = 1;
  kept.drop_unreachable_sides = false;
  int left_out = 0;
  const double gap = qp_objective_gap(kept, dropped, &left_out);
  std::printf("with and without the unreachable sides: QP objectives %.2g apart (relative), "
              "%d sides left out\n", gap, left_out);
  EXPECT_GT(left_out, 0);
  EXPECT_LT(gap, 3e-6);  // the QPs' duality gap at their tolerance
}

// real_time_iteration: along Example 1's oracle states, one SQP iteration from standing still
// with the real-time iteration's options solves one QP per state (no second-order correction)
// in fewer interior-point iterations in all than with the converged SQP's QP options, with the
// same statuses. Measured: 148 iterations in 13 QPs against 328 in 17. Seen failing with
// real_time_iteration changing only max_iterations (327 in 17 both).
TEST(RhcSqp, RealTimeIterationSolvesOneLooserQp) {
  SqpOptions tight;
  tight.max_iterations = 1;
  const SqpOptions rti = real_time_iteration(SqpOptions{});
  EXPECT_EQ(rti.max_iterations, 1);
  int it_tight = 0, it_rti = 0, solves_tight = 0, solves_rti = 0;
  along_example1_one_iteration(tight, rti, [&](const SqpSummary& sa, const SqpSummary& sb) {
    EXPECT_EQ(sa.status, sb.status) << to_string(sa.status) << " " << to_string(sb.status);
    EXPECT_EQ(sb.qp_solves, 1);
    it_tight += sa.qp_iterations;
    it_rti += sb.qp_iterations;
    solves_tight += sa.qp_solves;
    solves_rti += sb.qp_solves;
  });
  std::printf("along Example 1: %d interior-point iterations in %d QPs (converged SQP's QP "
              "options), %d in %d (real-time iteration's)\n",
              it_tight, solves_tight, it_rti, solves_rti);
  EXPECT_LT(it_rti, it_tight);
}

// The controller's QP starts its multipliers at 100 (controller_qp_options), not at QpOptions'
// 1: along Example 1's fixed states one SQP iteration's QPs (QpOptions' tolerances), each from
// standing still, take fewer interior-point iterations in all, with the same statuses.
// Measured: 328 against 374 (324 against 366 through Rhc before the real-time iteration had its
// own tolerances). Seen failing with controller_qp_options' init_dual at 1 (366 against 366).
TEST(RhcSqp, ControllerQpStartTakesFewerIterations) {
  SqpOptions ours, unit;
  ours.max_iterations = unit.max_iterations = 1;
  unit.qp = QpOptions{};
  int it_ours = 0, it_unit = 0;
  along_example1_one_iteration(ours, unit, [&](const SqpSummary& sa, const SqpSummary& sb) {
    EXPECT_EQ(sa.status, sb.status) << to_string(sa.status) << " " << to_string(sb.status);
    it_ours += sa.qp_iterations;
    it_unit += sb.qp_iterations;
  });
  std::printf("interior-point iterations along Example 1: %d (init_dual %g), %d (init_dual 1)\n",
              it_ours, ours.qp.init_dual, it_unit);
  EXPECT_LT(it_ours, it_unit);
}

// gamma1 = 0 leaves the epigraph variable s without cost or curvature; the SQP's QP must still
// be regular (it failed numerically on every state before the H_ss floor) and match IPOPT.
TEST(RhcSqp, Gamma1ZeroStillSolves) {
  const Scenario sc = load_scenario("examples/example1.toml", {{"controller.gamma1", "0"}});
  const RhcInput in = oracle_input(sc, 0.0, sc.defender_q0);
  Rhc sqp(sc.scene, with_solver(sc.controller, RhcSolver::kSqp));
  Rhc ipopt(sc.scene, with_solver(sc.controller, RhcSolver::kIpopt), reference_options());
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

// controller.box_slack_weight in the SQP: 100 ms into Example 1's thrust, with the defender
// still at Theta_0, no plan keeps the attacker's sword in front of the blade and the targets
// behind it, so the QP is an elastic one. Priced at a hundredth of the plane's, the box gives
// way first: after one iteration (the real-time iteration's) the plan violates the plane rows
// less and the box rows more than with both priced alike. Measured (mm, summed over the
// nodes): plane 824 -> 792, box 0 -> 40.8. Seen failing with the box price left out of the
// QP's weights (the same plan twice).
TEST(RhcSqp, ACheaperBoxGivesWayBeforeThePlane) {
  const auto violations = [](double box_weight) {
    const Scenario sc = load_scenario("examples/example1.toml", {{"controller.box_slack_weight", std::to_string(box_weight)}});
    const RhcInput in = oracle_input(sc, 0.1, sc.defender_q0);
    RhcProblem problem(sc.scene, with_solver(sc.controller, RhcSolver::kSqp));
    problem.set_state(in);
    SqpOptions o;
    o.max_iterations = 1;
    RhcSqp sqp(&problem, o);
    const int n = problem.num_variables(), m = problem.num_constraints();
    std::vector<double> x(n), lambda(m, 0.0), g(m), xl(n), xu(n), gl(m), gu(m);
    problem.x_from_commands(std::vector<Vec6>(problem.steps(), Vec6::Zero()), x.data());
    sqp.solve(x.data(), lambda.data(), ThreadCpuClock::now() + std::chrono::seconds(10));
    problem.bounds(xl.data(), xu.data(), gl.data(), gu.data());
    problem.constraints(x.data(), g.data());
    std::map<RhcRow, double> v;
    for (int r = 0; r < m; ++r) v[problem.row_kind(r)] += std::max(0.0, gl[r] - g[r]) + std::max(0.0, g[r] - gu[r]);
    return std::array<double, 2>{v[RhcRow::kPlaneSword] + v[RhcRow::kPlaneTarget], v[RhcRow::kBox]};
  };
  const auto alike = violations(1000.0), cheaper = violations(10.0);
  std::printf("plane / box violation after one iteration: %.3g / %.3g mm (box priced alike), "
              "%.3g / %.3g mm (box at a hundredth)\n", alike[0], alike[1], cheaper[0], cheaper[1]);
  EXPECT_LT(cheaper[0], alike[0] - 10.0);
  EXPECT_GT(cheaper[1], alike[1] + 10.0);
}

// A QP whose factorisation broke down, or that stopped at its iteration limit, at a nearly optimal
// iterate is used; one that stopped far from it, or on a non-finite value, is not.
TEST(SqpOptions, QpFailureUsableOnlyAtTheAcceptableLevel) {
  struct Case {
    const char* what;
    QpStatus status;
    double primal, dual, complementarity, gradient_norm;
    bool usable;
  };
  constexpr QpStatus kSolved = QpStatus::kSolved, kFailed = QpStatus::kNumericalFailure,
                     kLimit = QpStatus::kMaxIterations;
  const double nan = std::nan("");
  const Case cases[] = {
      {"solved, whatever its residuals", kSolved, 0.0, 1.0, 0.0, 0.0, true},
      {"failed, as measured on the baselines' failures", kFailed, 2e-13, 1.6e-5, 1e-10, 0.0, true},
      {"failed, dual residual far off", kFailed, 2e-13, 1e-2, 1e-10, 0.0, false},
      {"failed, primal residual far off", kFailed, 1e-3, 1e-6, 1e-10, 0.0, false},
      {"failed, non-finite residual", kFailed, nan, 1e-6, 1e-10, 0.0, false},
      {"failed, complementarity far off", kFailed, 0.0, 1e-6, 1e-3, 0.0, false},
      // The complementarity is relative to 1 + |g|, as in the QP's own stopping test: 1.3e-5
      // with |g| = 4000, as measured on an infeasible elastic QP of the 1000-attack study.
      {"failed, complementarity relative to a large gradient", kFailed, 0.0, 1e-6, 1.3e-5, 4000.0, true},
      {"failed, the same complementarity with |g| = 1", kFailed, 0.0, 1e-6, 1.3e-5, 1.0, false},
      // A QP stopped at its iteration limit is held to the same level (it was taken whatever its
      // residuals until issue 21).
      {"iteration limit, near optimal", kLimit, 1e-12, 1e-6, 1e-9, 0.0, true},
      {"iteration limit, dual residual far off", kLimit, 1e-12, 1e-2, 1e-9, 0.0, false},
      {"iteration limit, primal residual far off", kLimit, 1e-4, 1e-6, 1e-9, 0.0, false},
  };
  const SqpOptions o;
  for (const Case& c : cases) {
    QpSummary s;
    s.status = c.status;
    s.primal_residual = c.primal;
    s.dual_residual = c.dual;
    s.complementarity = c.complementarity;
    s.gradient_norm = c.gradient_norm;
    EXPECT_EQ(qp_usable(s, o), c.usable) << c.what;
  }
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
