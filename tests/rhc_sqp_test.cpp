// The real-time SQP (rhc_sqp.hpp) against IPOPT's converged optimum, the independent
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
#include <string>

#include "engarde/control/rhc.hpp"
#include "engarde/control/rhc_problem.hpp"
#include "engarde/control/rhc_sqp.hpp"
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
// of each example, recorded by DISABLED_PrintOracleStates (run it with
// --gtest_also_run_disabled_tests to record them again), with the attacker's true state of the
// script at the same time. Fixed, so that the comparisons do not depend on the loop's outcome.
const std::vector<Vec6>& oracle_states(const std::string& path) {
  static const std::vector<Vec6> example1 = {
      Vec6{0, 2.3561944901923448, 1.6580627893946132,
           0, 2.0071286397934789, -0.26179938779914941},
      Vec6{0.090824349396987331, 2.3173578289117902, 1.5533437034398856,
           -0.11727087121530309, 2.0666444569139979, -0.073305056378948089},
      Vec6{0.11932058674016571, 2.3588741788821821, 1.4486243564942205,
           -0.23507525643827989, 2.0273645788915302, 0.11518962518438125},
      Vec6{0.18000552614158399, 2.3201095630793711, 1.3439058347287327,
           -0.35288185867402649, 2.1451616439881822, 0.30368486304600606},
      Vec6{0.22134430616922085, 2.2284837914822608, 1.239188132226158,
           -0.4529240767296619, 2.2627995398532748, 0.49217790946297202},
      Vec6{0.23182086457069795, 2.1368542633370113, 1.1344693179395517,
           -0.39463264285001159, 2.3761206909244814, 0.65293166172782935},
      Vec6{0.2352563316976492, 2.0452246864897683, 1.0297508370578736,
           -0.33320161868776871, 2.4902074430854615, 0.78161313577159741},
      Vec6{0.23973511920816848, 1.9535950970947091, 0.92503194805643885,
           -0.27532785329325876, 2.5949874204837853, 0.90100399729005543},
      Vec6{0.24521051163128005, 1.8619657174954796, 0.82031280203853352,
           -0.22934992402138116, 2.6904952798100146, 1.0159244274894987},
      Vec6{0.23037176299777423, 1.9535897856200046, 0.84592895085502651,
           -0.3471596338126523, 2.7645370687854864, 0.94439507454899507},
      Vec6{0.1387419772680718, 2.0452195709207999, 0.90376089355477074,
           -0.46496935832226888, 2.6584870817647532, 0.91113214811655596},
      Vec6{0.047112206934875431, 2.1368493251256693, 0.907573947244668,
           -0.58277906720634354, 2.5852770850059503, 0.73885266218312839},
      Vec6{-0.040833948974933358, 2.228478767269455, 0.95002528559655564,
           -0.70058879090301929, 2.4674673671973091, 0.55042377583715685},
  };
  static const std::vector<Vec6> example2 = {
      Vec6{0, 2.3561944901923448, 1.6580627893946132,
           0, 2.0071286397934789, -0.26179938779914941},
      Vec6{0.037519883588836213, 2.4198566144688582, 1.5533431505967252,
           -0.11780934124692341, 2.1249381202094946, -0.10750382581544804},
      Vec6{0.10095506120249206, 2.4778634101751873, 1.4486233954770653,
           -0.23561881315874117, 2.2427478447191178, -0.06069272781118118},
      Vec6{0.1224950310595799, 2.5694931773323981, 1.3439036430708482,
           -0.15328638991576526, 2.3605575651941195, -0.001329410593444603},
      Vec6{0.21412480182303575, 2.4778687884830619, 1.2391838932462771,
           -0.1465557514825564, 2.4783672816691613, 0.049235468649191441},
      Vec6{0.30575457717260418, 2.3862390220631857, 1.1344641459096292,
           -0.15003393597665621, 2.5712828113569683, 0.065540839830270411},
      Vec6{0.39738436290230578, 2.2946092363334891, 1.0297443907899693,
           -0.13200131389991215, 2.5882012647694905, 0.098020322687966871},
      Vec6{0.30575490318940052, 2.3703051286103749, 1.0806829178166142,
           -0.249810070804874, 2.4703916447905581, 0.24451485820098995},
      Vec6{0.21412512298985797, 2.461934880805523, 1.0073487157955783,
           -0.35818075871129568, 2.3525823950719724, 0.38312631662729418},
      Vec6{0.12249533726015555, 2.5453717947103494, 0.92715534916482523,
           -0.47599048222897733, 2.2678243662726336, 0.50568143412802813},
  };
  return path.find("example1") != std::string::npos ? example1 : example2;
}

TEST(RhcSqp, DISABLED_PrintOracleStates) {
  for (const char* path : {"examples/example1.toml", "examples/example2.toml"}) {
    const Scenario sc = load_scenario(path);
    const ClosedLoopResult loop =
        run_oracle(sc, with_solver(sc.controller, RhcSolver::kIpopt), sc.defender.t_int);
    std::printf("%s:\n", path);
    for (const Vec6& q : loop.q_defender)
      std::printf("      Vec6{%.17g, %.17g, %.17g,\n           %.17g, %.17g, %.17g},\n", q[0],
                  q[1], q[2], q[3], q[4], q[5]);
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
  EXPECT_EQ(base.controller.solver, RhcSolver::kIpopt);  // Example 1 pins the paper's controller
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
    for (const Vec6& u : plan.u)
      EXPECT_TRUE(((u.cwiseAbs() - rti.scene.defender.model.qdot_max).array() <= 1e-9).all());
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

// A QP whose factorisation broke down, or that stopped at its iteration limit, at a nearly optimal
// iterate is used; one that stopped far from it, or on a non-finite value, is not.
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
  // A QP stopped at its iteration limit is held to the same level (it was taken whatever its
  // residuals until issue 21).
  QpSummary limited;
  limited.status = QpStatus::kMaxIterations;
  limited.primal_residual = 1e-12;
  limited.dual_residual = 1e-6;
  limited.complementarity = 1e-9;
  EXPECT_TRUE(qp_usable(limited, o));
  limited.dual_residual = 1e-2;
  EXPECT_FALSE(qp_usable(limited, o));
  limited.dual_residual = 1e-6;
  limited.primal_residual = 1e-4;
  EXPECT_FALSE(qp_usable(limited, o));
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
