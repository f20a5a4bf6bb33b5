// The controller of paper eq. (rhc) solved by IPOPT: the optimum satisfies every constraint and
// the KKT conditions, failures walk down the recovery ladder (slack, shifted plan, stop) with the
// command inside the joint and speed bounds, and phi3 keeps the attacker's sword centred.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>

#include "engarde/control/rhc.hpp"
#include "engarde/control/rhc_problem.hpp"
#include "rhc_support.hpp"
#include "test_support.hpp"

namespace engarde::test {
namespace {

ControllerSettings generous(ControllerSettings c) {
  c.max_iterations = 1000;
  c.max_cpu_time = 20.0;
  return c;
}

// IPOPT converged to its tol: without its acceptable-level stop (5 iterations within
// acceptable_tol, Solved_To_Acceptable_Level), which the ladder reports as suboptimal.
RhcOptions converged(RhcOptions o = {}) {
  o.acceptable_iter = 0;
  return o;
}

// Defender states along the oracle closed loop of Example 1 (one per 15 ms solve), so the
// reference problems are the ones the controller actually meets.
const std::vector<Vec6>& example1_states() {
  static const std::vector<Vec6> q = [] {
    ControllerSettings c = example1().controller;
    c.max_cpu_time = 10.0;
    return run_oracle(example1(), c).q_defender;
  }();
  return q;
}

// Every command within the speed bounds and, integrated from q0, within the joint bounds.
void expect_within_bounds(const Scene& scene, const Plan& plan, const Vec6& q0) {
  const ArmModel& m = scene.defender.model;
  Vec6 q = q0;
  ASSERT_FALSE(plan.u.empty());
  for (const Vec6& u : plan.u) {
    ASSERT_TRUE(u.allFinite());
    EXPECT_TRUE(((u.cwiseAbs() - m.qdot_max).array() <= 1e-12).all()) << u.transpose();
    q += plan.dt * u;
    EXPECT_TRUE(within_joint_limits(m, q, 1e-12)) << q.transpose();
  }
}

TEST(Plan, CommandAtIsPiecewiseConstantAndZeroOutside) {
  Plan p;
  p.t0 = 1.0;
  p.dt = 5e-3;
  p.u = {Vec6::Constant(1.0), Vec6::Constant(2.0)};
  EXPECT_EQ(p.command_at(1.0)[0], 1.0);
  EXPECT_EQ(p.command_at(1.0049)[3], 1.0);
  EXPECT_EQ(p.command_at(1.0051)[5], 2.0);
  EXPECT_EQ(p.command_at(0.999).norm(), 0.0);
  EXPECT_EQ(p.command_at(1.0101).norm(), 0.0);
}

TEST(RhcSummary, NamesAndReport) {
  const RhcStatus all[] = {RhcStatus::kOptimal, RhcStatus::kSuboptimal, RhcStatus::kSlack,
                           RhcStatus::kShifted, RhcStatus::kStopped};
  for (RhcStatus a : all)
    for (RhcStatus b : all) {
      if (a != b) {
        EXPECT_STRNE(to_string(a), to_string(b));
      }
    }
  EXPECT_STRNE(to_string(RhcLimit::kTime), to_string(RhcLimit::kIterations));
  RhcSummary s;
  s.status = RhcStatus::kSlack;
  s.iterations = 17;
  s.solver_message = "Infeasible_Problem_Detected";
  s.slack = 12.5;
  EXPECT_EQ(s.BriefReport().find("limit"), std::string::npos) << s.BriefReport();
  s.limit = RhcLimit::kTime;
  const std::string r = s.BriefReport();
  EXPECT_NE(r.find("slack"), std::string::npos) << r;
  EXPECT_NE(r.find("17 iterations"), std::string::npos) << r;
  EXPECT_NE(r.find("Infeasible_Problem_Detected"), std::string::npos) << r;
  EXPECT_NE(r.find("slack 12.5 mm"), std::string::npos) << r;
  EXPECT_NE(r.find("time limit"), std::string::npos) << r;
}

// At a converged optimum of a feasible problem every constraint holds within 1e-6 (mm, rad/s,
// rad) and the KKT conditions hold in IPOPT's convention (L = f + lambda^T g - z_L^T (x - x_L)
// + z_U^T (x - x_U)): the residual grad f + J^T lambda - z_L + z_U vanishes on the free
// variables, z_L, z_U >= 0, a row's multiplier is <= 0 where its lower bound binds and >= 0
// where its upper bound binds (zero on a side without a bound), and every multiplier is
// complementary to its bound's slack. The 1e-6 needs bound_relax_factor <= 1e-10: IPOPT's
// default 1e-8 (the controller's) lets the 600 mm box bound be exceeded by 6e-6 mm.
TEST(Rhc, OptimumSatisfiesConstraintsAndKkt) {
  const Scenario& sc = example1();
  RhcOptions o;
  o.tol = 1e-9;
  o.constr_viol_tol = 1e-8;
  o.acceptable_tol = 1e-9;
  o.acceptable_iter = 1000;
  o.bound_relax_factor = 1e-10;  // IPOPT's 1e-8 would relax the 600 mm bound by 6e-6 mm
  o.fallback = false;
  Rhc rhc(sc.scene, generous(sc.controller), o);
  ASSERT_GE(example1_states().size(), 10u);
  for (int i : {0, 3, 6, 9}) {
    const double t = 0.015 * i;
    RhcSummary s;
    const RhcInput in = oracle_input(sc, t, example1_states()[i]);
    rhc.solve_cold(in, &s);
    ASSERT_EQ(s.status, RhcStatus::kOptimal) << s.BriefReport();
    EXPECT_EQ(s.solver_message, "Solve_Succeeded");
    const RhcSolution& sol = rhc.last_solution();
    RhcProblem& p = rhc.problem();
    ASSERT_EQ(static_cast<int>(sol.x.size()), p.num_variables());
    EXPECT_LE(p.max_violation(sol.x.data()), 1e-6) << "t = " << t;
    EXPECT_LE(s.max_violation, 1e-6) << s.BriefReport();
    const int n = p.num_variables(), nnz = p.nnz_jacobian();
    Eigen::VectorXd grad(n);
    ASSERT_TRUE(p.cost_gradient(sol.x.data(), grad.data()));
    std::vector<int> rows(nnz), cols(nnz);
    std::vector<double> vals(nnz);
    p.jacobian_structure(rows.data(), cols.data());
    p.jacobian_values(sol.x.data(), vals.data());
    Eigen::VectorXd r = grad;
    for (int e = 0; e < nnz; ++e) r[cols[e]] += sol.lambda[rows[e]] * vals[e];
    for (int i = 0; i < n; ++i) r[i] += sol.z_u[i] - sol.z_l[i];
    // The slacks are fixed at zero outside slack mode (removed by IPOPT): no condition there.
    const Eigen::VectorXd free = r.head(p.first_slack());
    const double scale = std::max(1.0, grad.head(p.first_slack()).lpNorm<Eigen::Infinity>());
    EXPECT_LT(free.lpNorm<Eigen::Infinity>() / scale, 1e-6) << "t = " << t;
    // Dual feasibility and complementarity of the variable bounds (the free variables; the
    // fixed slacks have no condition).
    const int m = p.num_constraints();
    std::vector<double> xl(n), xu(n), gl(m), gu(m);
    p.bounds(xl.data(), xu.data(), gl.data(), gu.data());
    constexpr double kNone = 1e19;  // IPOPT's "no bound"
    // Complementarity products in the rows' units (mm or rad/s or rad times the multiplier):
    // IPOPT's final barrier parameter with tol = 1e-9 leaves them near 1e-9.
    constexpr double kCompl = 1e-6;
    double worst_compl = 0.0;
    for (int i = 0; i < p.first_slack(); ++i) {
      EXPECT_GE(sol.z_l[i], -1e-12);
      EXPECT_GE(sol.z_u[i], -1e-12);
      if (xl[i] > -kNone) {
        worst_compl = std::max(worst_compl, sol.z_l[i] * (sol.x[i] - xl[i]));
      } else {
        EXPECT_EQ(sol.z_l[i], 0.0) << "x" << i;
      }
      if (xu[i] < kNone) {
        worst_compl = std::max(worst_compl, sol.z_u[i] * (xu[i] - sol.x[i]));
      } else {
        EXPECT_EQ(sol.z_u[i], 0.0) << "x" << i;
      }
    }
    // Rows: lambda = v_U - v_L with v_L, v_U >= 0 the multipliers of g >= g_l and g <= g_u.
    std::vector<double> g(m);
    ASSERT_TRUE(p.constraints(sol.x.data(), g.data()));
    int lower_active = 0, upper_active = 0;
    for (int r = 0; r < m; ++r) {
      const double v_lo = std::max(0.0, -sol.lambda[r]), v_hi = std::max(0.0, sol.lambda[r]);
      if (gl[r] == gu[r]) continue;  // an equality row: any sign
      // A multiplier pushes only against a bound the row has.
      if (gl[r] <= -kNone) {
        EXPECT_LE(v_lo, 1e-9) << "row " << r << " has no lower bound";
      }
      if (gu[r] >= kNone) {
        EXPECT_LE(v_hi, 1e-9) << "row " << r << " has no upper bound";
      }
      if (gl[r] > -kNone) worst_compl = std::max(worst_compl, v_lo * std::abs(g[r] - gl[r]));
      if (gu[r] < kNone) worst_compl = std::max(worst_compl, v_hi * std::abs(gu[r] - g[r]));
      lower_active += v_lo > 1e-6;
      upper_active += v_hi > 1e-6;
    }
    EXPECT_LT(worst_compl, kCompl) << "t = " << t;
    EXPECT_GT(lower_active + upper_active, 0) << "some row binds at t = " << t;
    std::printf("t = %3.0f ms: %d iterations, KKT residual %.2g, worst complementarity %.2g, "
                "%d rows at their lower bound, %d at their upper\n",
                t * 1e3, s.iterations, free.lpNorm<Eigen::Infinity>() / scale, worst_compl,
                lower_active, upper_active);
    // The plan respects the joint and speed bounds.
    expect_within_bounds(sc.scene, rhc.plan(), in.q_defender);
  }
}

// controller.target_margin moves the targets' rows from h_bp <= 0 to h_bp <= -margin: at the
// optimum every target is at least that far behind the blocking plane at every node, and the
// plane is further from the targets than without the margin.
TEST(Rhc, TargetMarginKeepsEveryTargetThatFarBehindThePlane) {
  const Scenario& sc = example1();
  const double margin = 0.03;  // m
  double closest[2] = {0, 0};
  for (int with : {0, 1}) {
    ControllerSettings c = generous(sc.controller);
    c.target_margin = with ? margin : 0.0;
    RhcOptions o;
    o.fallback = false;
    o.acceptable_iter = 0;  // converged (see converged())
    Rhc rhc(sc.scene, c, o);
    RhcSummary s;
    rhc.solve_cold(oracle_input(sc, 0.09, example1_states()[6]), &s);
    ASSERT_EQ(s.status, RhcStatus::kOptimal) << s.BriefReport();
    RhcProblem& p = rhc.problem();
    std::vector<double> g(p.num_constraints());
    ASSERT_TRUE(p.constraints(rhc.last_solution().x.data(), g.data()));
    double worst = -1e300;  // largest h_bp(target), mm
    for (int r = 0; r < p.num_constraints(); ++r)
      if (p.row_kind(r) == RhcRow::kPlaneTarget) worst = std::max(worst, g[r]);
    EXPECT_LE(worst, -c.target_margin * 1e3 + 1e-4);  // IPOPT's default tolerances, mm
    closest[with] = -worst;
  }
  EXPECT_LT(closest[0], margin * 1e3 - 1e-3) << "the margin is active at this state";
  EXPECT_GE(closest[1], margin * 1e3 - 1e-4);
}

// An attacker out of reach (3 m away) makes the box constraint infeasible at every node: the
// solve must report it, recover with the slack problem, and still command within bounds.
TEST(Rhc, InfeasibleProblemRecoversWithSlacks) {
  const Scenario& sc = example1();
  Scene far = sc.scene;
  far.attacker.base.translation() += Vec3(3.0, 3.0, 0.0);
  Rhc rhc(far, generous(sc.controller));
  RhcSummary s;
  const RhcInput in = oracle_input(sc, 0.0, sc.defender_q0);
  const Plan& plan = rhc.solve(in, &s);
  EXPECT_EQ(s.status, RhcStatus::kSlack) << s.BriefReport();
  EXPECT_NE(s.solver_message.find("slack"), std::string::npos);
  EXPECT_GT(s.max_violation, 1.0) << "the box cannot be met, the summary must say so";
  // The total slack is the slack solve's L1 sum: at least the largest violation it left.
  EXPECT_GE(s.slack, s.max_violation - 1e-3) << s.BriefReport();
  EXPECT_NE(s.BriefReport().find("slack "), std::string::npos);
  expect_within_bounds(far, plan, in.q_defender);
}

// When both IPOPT runs fail (here: a non-finite estimate, as from a diverged estimator), the
// shifted previous plan is used; with no previous plan the arm stops. Nothing throws. The
// summary shows both rungs: the problem as posed, then "slack: " and its failure.
TEST(Rhc, FailedSolveFallsBackToShiftedPlanThenStops) {
  const Scenario& sc = example1();
  Rhc rhc(sc.scene, generous(sc.controller), converged());
  RhcSummary s;
  const RhcInput good = oracle_input(sc, 0.0, sc.defender_q0);
  const Plan first = rhc.solve(good, &s);
  ASSERT_EQ(s.status, RhcStatus::kOptimal) << s.BriefReport();
  RhcInput bad = oracle_input(sc, 0.015, sc.defender_q0 + 0.015 * first.command_at(0.0));
  bad.q_attacker[1] = std::numeric_limits<double>::quiet_NaN();
  const Plan& shifted = rhc.solve(bad, &s);
  EXPECT_EQ(s.status, RhcStatus::kShifted) << s.BriefReport();
  auto expect_slack_rung_failed = [](const RhcSummary& s) {
    const size_t at = s.solver_message.find("; slack: ");
    ASSERT_NE(at, std::string::npos) << "the slack rung was not tried: " << s.BriefReport();
    const std::string slack = s.solver_message.substr(at + 9);
    EXPECT_EQ(slack.find("Solve_Succeeded"), std::string::npos) << s.BriefReport();
    EXPECT_EQ(slack.find("Solved_To_Acceptable_Level"), std::string::npos) << s.BriefReport();
    EXPECT_EQ(slack.find("skipped"), std::string::npos) << s.BriefReport();
    EXPECT_EQ(s.limit, RhcLimit::kNone) << s.BriefReport();
    EXPECT_EQ(s.slack, 0.0) << "no slack plan was used";
  };
  expect_slack_rung_failed(s);
  std::printf("%s\n", s.BriefReport().c_str());
  // The shifted plan is the previous plan from 15 ms on (where the bounds allow it).
  for (double t : {0.0175, 0.0375, 0.0675})
    EXPECT_LT((shifted.command_at(t) - first.command_at(t)).norm(), 1e-9) << "t = " << t;
  expect_within_bounds(sc.scene, shifted, bad.q_defender);

  Rhc fresh(sc.scene, generous(sc.controller));
  const Plan& stopped = fresh.solve(bad, &s);
  EXPECT_EQ(s.status, RhcStatus::kStopped) << s.BriefReport();
  expect_slack_rung_failed(s);
  for (const Vec6& u : stopped.u) EXPECT_EQ(u.norm(), 0.0);
}

// controller.max_cpu_time_ms is one wall-clock deadline for the whole solve, for both solvers:
// with a tiny one the solve stops after its first iteration (IPOPT: at iteration 0, and the
// slack rung is skipped; SQP: after one QP, and the cold retry is skipped), the plan is still
// within the joint and speed bounds, and the summary says the time limit cut it short.
TEST(Rhc, TinyTimeLimitGivesAPlanWithinBoundsAndSaysSo) {
  const Scenario& sc = example1();
  for (RhcSolver solver : {RhcSolver::kSqp, RhcSolver::kIpopt}) {
    ControllerSettings c = sc.controller;
    c.solver = solver;
    c.max_cpu_time = 1e-5;  // 0.01 ms
    Rhc rhc(sc.scene, c);
    for (int i : {0, 3, 6, 9}) {  // the first without a previous plan, the others with one
      const RhcInput in = oracle_input(sc, 0.015 * i, example1_states()[i]);
      RhcSummary s;
      const Plan& plan = rhc.solve(in, &s);
      const char* name = solver == RhcSolver::kSqp ? "sqp" : "ipopt";
      EXPECT_EQ(s.limit, RhcLimit::kTime) << name << ": " << s.BriefReport();
      EXPECT_NE(s.BriefReport().find("time limit"), std::string::npos) << s.BriefReport();
      EXPECT_LE(s.iterations, 1) << name << ": " << s.BriefReport();
      if (solver == RhcSolver::kIpopt && s.status != RhcStatus::kSuboptimal) {
        EXPECT_NE(s.solver_message.find("slack: skipped, time limit"), std::string::npos)
            << s.BriefReport();
      }
      expect_within_bounds(sc.scene, plan, in.q_defender);
    }
  }
}

// Optimal only at IPOPT's documented tolerance: with the controller's options (acceptable_iter =
// 5, acceptable_tol = 1e-3) this state ends at Solved_To_Acceptable_Level, which is suboptimal
// (it was reported optimal until issue 21); converged to tol (acceptable_iter = 0) it is
// Solve_Succeeded, optimal, with every row within constr_viol_tol of IPOPT's relaxed bounds.
TEST(Rhc, AcceptableLevelIsSuboptimalAndSolvedIsOptimal) {
  const Scenario& sc = example1();
  const RhcInput in = oracle_input(sc, 0.045, example1_states()[3]);
  RhcSummary a, b;
  Rhc(sc.scene, generous(sc.controller)).solve_cold(in, &a);
  EXPECT_EQ(a.solver_message, "Solved_To_Acceptable_Level") << a.BriefReport();
  EXPECT_EQ(a.status, RhcStatus::kSuboptimal) << a.BriefReport();
  EXPECT_LE(a.max_violation, 1e-3) << a.BriefReport();
  Rhc(sc.scene, generous(sc.controller), converged()).solve_cold(in, &b);
  EXPECT_EQ(b.solver_message, "Solve_Succeeded") << b.BriefReport();
  EXPECT_EQ(b.status, RhcStatus::kOptimal) << b.BriefReport();
  EXPECT_LE(b.max_violation, 1e-6 + 1e-8 * 600.0) << b.BriefReport();
  EXPECT_LE(b.cost, a.cost + 1e-6 * std::abs(a.cost)) << "the converged plan is no worse";
}

// With the deadline lifted a solve reports no limit; with max_iterations = 2 it reports the
// iteration limit, not the time limit.
TEST(Rhc, IterationLimitIsReportedApartFromTheTimeLimit) {
  const Scenario& sc = example1();
  const RhcInput in = oracle_input(sc, 0.045, example1_states()[3]);
  RhcSummary s;
  Rhc free_run(sc.scene, generous(sc.controller), converged());
  free_run.solve_cold(in, &s);
  ASSERT_EQ(s.status, RhcStatus::kOptimal) << s.BriefReport();
  EXPECT_EQ(s.limit, RhcLimit::kNone) << s.BriefReport();
  ControllerSettings c = generous(sc.controller);
  c.max_iterations = 2;
  Rhc capped(sc.scene, c);
  const Plan& plan = capped.solve_cold(in, &s);
  EXPECT_EQ(s.limit, RhcLimit::kIterations) << s.BriefReport();
  EXPECT_NE(s.BriefReport().find("iteration limit"), std::string::npos) << s.BriefReport();
  expect_within_bounds(sc.scene, plan, in.q_defender);
}

// The scenario is the controller's only source of settings: an ipopt.opt file in the working
// directory (which IPOPT reads by default) changes nothing. Here it would cap IPOPT at one
// iteration.
TEST(Rhc, IgnoresAnIpoptOptFileInTheWorkingDirectory) {
  namespace fs = std::filesystem;
  const Scenario& sc = example1();
  const RhcInput in = oracle_input(sc, 0.045, example1_states()[3]);
  RhcSummary plain;
  Rhc(sc.scene, generous(sc.controller), converged()).solve_cold(in, &plain);
  ASSERT_EQ(plain.status, RhcStatus::kOptimal) << plain.BriefReport();
  ASSERT_GT(plain.iterations, 1);

  const fs::path dir = fs::temp_directory_path() / ("engarde_ipopt_opt_" + std::to_string(getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "ipopt.opt") << "max_iter 1\n";
  const fs::path cwd = fs::current_path();
  fs::current_path(dir);
  RhcSummary s;
  Rhc(sc.scene, generous(sc.controller), converged()).solve_cold(in, &s);
  fs::current_path(cwd);
  fs::remove_all(dir);
  EXPECT_EQ(s.status, RhcStatus::kOptimal) << s.BriefReport();
  EXPECT_EQ(s.iterations, plain.iterations);
  EXPECT_EQ(s.cost, plain.cost);
}

// Reusing IPOPT's algorithm objects (ReOptimizeTNLP, the default) changes the time, not the
// result: solves alternating between the problem as posed and the slack problem (one IPOPT
// application each) give bit-for-bit the plans of a controller that rebuilds IPOPT for every
// run.
TEST(Rhc, ReoptimizeGivesTheSamePlansAsRebuilding) {
  const Scenario& sc = example1();
  RhcOptions rebuild;
  rebuild.reoptimize = false;
  Rhc a(sc.scene, generous(sc.controller));
  Rhc b(sc.scene, generous(sc.controller), rebuild);
  for (int i : {0, 3, 6, 9, 12}) {
    const RhcInput in = oracle_input(sc, 0.015 * i, example1_states()[i]);
    RhcSummary sa, sb;
    const bool slack = i % 2 == 1;
    const Plan pa = slack ? a.solve_slack(in, &sa) : a.solve(in, &sa);
    const Plan& pb = slack ? b.solve_slack(in, &sb) : b.solve(in, &sb);
    EXPECT_EQ(sa.status, sb.status) << sa.BriefReport() << " vs " << sb.BriefReport();
    EXPECT_EQ(sa.iterations, sb.iterations) << "i = " << i;
    ASSERT_EQ(pa.u.size(), pb.u.size());
    for (size_t k = 0; k < pa.u.size(); ++k)
      EXPECT_EQ(pa.u[k], pb.u[k]) << "i = " << i << ", step " << k;
  }
}

// The same along the warm-started oracle loops of Examples 1 and 2, where each solve starts
// from the last.
TEST(Rhc, ReoptimizeGivesTheSameClosedLoopsAsRebuilding) {
  RhcOptions rebuild;
  rebuild.reoptimize = false;
  for (const char* path : {"examples/example1.toml", "examples/example2.toml"}) {
    const Scenario s = load_scenario(path);
    ControllerSettings c = s.controller;
    c.max_cpu_time = 10.0;
    const ClosedLoopResult ra = run_oracle(s, c, s.defender.t_int);
    const ClosedLoopResult rb =
        run_oracle(s, c, s.defender.t_int, 0.3, 10e-3, 20e-3, 0.5e-3, rebuild);
    std::printf("%s: %d solves (%d optimal, %d suboptimal, %d slack), contact %.1f ms\n", path,
                ra.solves, ra.optimal, ra.suboptimal, ra.slack, ra.contact_time * 1e3);
    ASSERT_EQ(ra.solves, rb.solves) << path;
    EXPECT_EQ(ra.slack, rb.slack) << path;
    EXPECT_EQ(ra.contact_time, rb.contact_time) << path;
    for (int i = 0; i < ra.solves; ++i)
      EXPECT_EQ(ra.q_defender[i], rb.q_defender[i]) << path << ", solve " << i;
  }
}

// Each solve gets the whole controller.max_cpu_time_ms, however many solves came before. (IPOPT
// 3.11's own max_cpu_time counts from an application's first solve, so with ReOptimizeTNLP
// every run after the first second of CPU stopped at iteration 0; the controller does not use
// it.) 1 s per solve is ~10x a loaded solve; the loop below spends several seconds in total.
TEST(Rhc, EverySolveGetsTheWholeTimeBudget) {
  const Scenario& sc = example1();
  ControllerSettings c = sc.controller;
  c.max_cpu_time = 1.0;
  Rhc rhc(sc.scene, c, converged());
  const RhcInput in = oracle_input(sc, 0.045, example1_states()[3]);
  double total = 0.0;
  int first_iterations = -1;
  for (int i = 0; i < 2 || total < 2.5 * c.max_cpu_time; ++i) {
    RhcSummary s;
    rhc.solve_cold(in, &s);
    total += s.wall_time;
    ASSERT_EQ(s.status, RhcStatus::kOptimal) << "solve " << i << ": " << s.BriefReport();
    if (first_iterations < 0) first_iterations = s.iterations;
    EXPECT_EQ(s.iterations, first_iterations) << "solve " << i;
    if (i > 400) break;
  }
}

// A command that would drive a joint past its limit within the step is reduced: start at the
// joint limits, where the plan (or any fallback) must not push further out.
TEST(Rhc, CommandsStayWithinBoundsAtJointLimits) {
  const Scenario& sc = example1();
  Rhc rhc(sc.scene, generous(sc.controller));
  Vec6 q = sc.defender_q0;
  // The wrist joints (the camera rides on link 3, so the attacker stays in view).
  q[3] = -sc.scene.defender.model.q_max[3];  // joint 4 at -limit
  q[5] = sc.scene.defender.model.q_max[5];   // joint 6 at +limit
  RhcSummary s;
  const RhcInput in = oracle_input(sc, 0.0, q);
  const Plan& plan = rhc.solve(in, &s);
  EXPECT_NE(s.status, RhcStatus::kStopped) << s.BriefReport();
  expect_within_bounds(sc.scene, plan, q);
  // The same holds for the slack problem's answer.
  const Plan& slack = rhc.solve_slack(in, &s);
  EXPECT_EQ(s.status, RhcStatus::kSlack) << s.BriefReport();
  expect_within_bounds(sc.scene, slack, q);
}

// phi3, eq. (phi3): with gamma3 > 0 the planned motion keeps the attacker's sword base closer to
// the image centre than with gamma3 = 0, from the same state.
TEST(Rhc, Gamma3KeepsTheSwordCloserToTheImageCentre) {
  const Scenario& sc = example1();
  for (double t : {0.0, 0.045}) {
    const RhcInput in = oracle_input(sc, t, sc.defender_q0);
    double mean_px[2] = {0.0, 0.0};
    for (int w = 0; w < 2; ++w) {
      ControllerSettings c = generous(sc.controller);
      c.gamma3 = w == 0 ? 1e-4 : 0.0;
      Rhc rhc(sc.scene, c, converged());
      RhcSummary s;
      const Plan& plan = rhc.solve_cold(in, &s);
      ASSERT_EQ(s.status, RhcStatus::kOptimal) << s.BriefReport();
      RhcProblem& p = rhc.problem();
      std::vector<double> x(p.num_variables());
      p.x_from_commands(plan.u, x.data());
      for (int k = 1; k <= p.steps(); ++k) mean_px[w] += p.base_pixels(x.data(), k).norm() / p.steps();
    }
    std::printf("t = %.0f ms: mean distance of the attacker's base from the image centre %.1f px "
                "(gamma3 = 1e-4) vs %.1f px (gamma3 = 0)\n",
                t * 1e3, mean_px[0], mean_px[1]);
    EXPECT_LT(mean_px[0], 0.9 * mean_px[1]);
  }
}

// controller.gamma_rate keeps the plan's first command near the one being executed: with a
// large weight the first command stays within a small fraction of the distance the unweighted
// plan puts between them, and with none it is free. Seen failing with the term priced against
// a zero command instead.
TEST(Rhc, CommandRateKeepsTheFirstCommandNearTheExecutedOne) {
  const Scenario& sc = example1();
  // Example 1 at 15 ms, where the plane and box rows do not yet pull the first step anywhere.
  RhcInput in = oracle_input(sc, 0.015, example1_states()[1]);
  in.u_applied << 1.0, -1.0, 0.5, 0.0, 0.5, 0.0;
  auto first = [&](double gamma_rate) {
    ControllerSettings c = generous(sc.controller);
    c.gamma_rate = gamma_rate;
    Rhc rhc(sc.scene, c, converged());
    RhcSummary s;
    const Plan plan = rhc.solve_cold(in, &s);
    EXPECT_NE(s.status, RhcStatus::kStopped) << s.BriefReport();
    return Vec6(plan.u.front());
  };
  const double free_change = (first(0.0) - in.u_applied).norm();
  const double kept_change = (first(1e6) - in.u_applied).norm();
  std::printf("first command's change from the executed one: %.3f rad/s free, %.3f rad/s at gamma_rate 1e6\n",
              free_change, kept_change);
  EXPECT_GT(free_change, 0.5);
  EXPECT_LT(kept_change, 0.1 * free_change);
  // Near the executed command itself, not merely small: a plan pulled to standing still would
  // be |u_applied| = 1.58 rad/s from it.
  EXPECT_LT(kept_change, 0.05 * in.u_applied.norm());
}

// controller.torque_rows: with the arm's inertia given, both solvers' plans keep every step's
// change of momentum from the measured velocity within what the torques give in time (the
// rows of RhcProblem.TorqueRowsAreTheMomentumTheTorquesGiveInTime), where the plan without
// them does not.
TEST(Rhc, TorqueRowsBoundThePlansChangeOfMomentum) {
  const Scenario& sc = example1();
  RhcInput in = oracle_input(sc, 0.06, example1_states()[4]);
  in.qdot_defender.setZero();
  Vec6 d;
  d << 1.0, 1.0, 0.5, 0.1, 0.1, 0.05;
  in.inertia.mass = Mat6(d.asDiagonal()) + 0.02 * Mat6::Ones();
  in.inertia.bias << 5.0, 20.0, 5.0, 0.5, 0.5, 0.0;
  in.inertia.known = true;
  const Vec6& tmax = sc.scene.defender.model.dynamics.torque_max;
  for (RhcSolver solver : {RhcSolver::kIpopt, RhcSolver::kSqp}) {
    // The largest share of its bound any row uses (1 at the bound).
    auto worst_share = [&](bool rows) {
      ControllerSettings c = generous(sc.controller);
      c.solver = solver;
      c.sqp_iterations = 30;
      c.torque_rows = rows;
      c.servo_lead = 5e-3;
      Rhc rhc(sc.scene, c, converged());
      RhcSummary s;
      const Plan plan = rhc.solve_cold(in, &s);
      EXPECT_NE(s.status, RhcStatus::kStopped) << s.BriefReport();
      expect_within_bounds(sc.scene, plan, in.q_defender);
      double worst = 0.0;
      for (size_t k = 0; k < plan.u.size(); ++k) {
        const Vec6 tau = in.inertia.mass * (plan.u[k] - in.qdot_defender) /
                         ((k + 0.5) * c.t_disc + c.servo_lead);
        for (int j = 0; j < 6; ++j) {
          const double room = tau[j] > 0 ? tmax[j] - in.inertia.bias[j] : tmax[j] + in.inertia.bias[j];
          worst = std::max(worst, std::abs(tau[j]) / room);
        }
      }
      return worst;
    };
    const double with = worst_share(true), without = worst_share(false);
    std::printf("%s: the largest share of a torque row's bound is %.4f with the rows, %.2f without\n",
                solver == RhcSolver::kSqp ? "sqp" : "ipopt", with, without);
    EXPECT_LE(with, 1.0 + 1e-5);
    EXPECT_GT(with, 0.99);  // the rows bind
    EXPECT_GT(without, 1.5);
  }
}

// In the documented unit system (mm, s, rad, px) each weighted term moves the optimum: along
// Example 1 there are states where setting its gamma to zero makes that term clearly worse at
// the new optimum and changes the plan.
TEST(Rhc, EachTermChangesThePlan) {
  const Scenario& sc = example1();
  auto solve = [&](const RhcInput& in, int zero, RhcSummary* s) {
    ControllerSettings c = generous(sc.controller);
    double* g[4] = {&c.gamma1, &c.gamma2, &c.gamma3, &c.gamma4};
    if (zero >= 0) *g[zero] = 0.0;
    Rhc rhc(sc.scene, c, converged());
    const Plan plan = rhc.solve_cold(in, s);
    return plan;
  };
  bool matters[4] = {false, false, false, false};
  for (size_t n = 0; n < example1_states().size(); n += 2) {
    const RhcInput in = oracle_input(sc, 0.015 * n, example1_states()[n]);
    RhcSummary base;
    const Plan ref = solve(in, -1, &base);
    if (base.status != RhcStatus::kOptimal) continue;
    const double base_terms[4] = {base.phi1, base.phi2, base.phi3, base.effort};
    for (int i = 0; i < 4; ++i) {
      RhcSummary s;
      const Plan p = solve(in, i, &s);
      if (s.status != RhcStatus::kOptimal) continue;
      const double terms[4] = {s.phi1, s.phi2, s.phi3, s.effort};
      double du = 0.0;
      for (size_t k = 0; k < p.u.size(); ++k)
        du = std::max(du, (p.u[k] - ref.u[k]).cwiseAbs().maxCoeff());
      std::printf("t = %3.0f ms, gamma%d = 0: term %.4g -> %.4g, max plan change %.3f rad/s\n",
                  in.time * 1e3, i + 1, base_terms[i], terms[i], du);
      if (terms[i] > 1.05 * base_terms[i] + 1e-6 && du > 0.05) matters[i] = true;
    }
  }
  for (int i = 0; i < 4; ++i) EXPECT_TRUE(matters[i]) << "gamma" << i + 1 << " never matters";
}

}  // namespace
}  // namespace engarde::test
