#include "engarde/simulation/simulator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "engarde/control/defender.hpp"
#include "engarde/io/defender_config.hpp"
#include "engarde/report/run_output.hpp"
#include "engarde/simulation/metrics.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

void expect_within_bounds(const Scenario& s, const RunResult& r) {
  const ArmModel& m = s.scene.defender.model;
  EXPECT_EQ(r.limit_violations, 0);
  for (const TrajectoryRow& row : r.trajectory) {
    for (int i = 0; i < kJoints; ++i) {
      ASSERT_TRUE(std::isfinite(row.ud[i])) << "t = " << row.t;
      ASSERT_LE(std::abs(row.ud[i]), m.qdot_max[i] * (1 + 1e-9)) << "joint " << i << " t = " << row.t;
      ASSERT_LE(std::abs(row.qd[i]), m.q_max[i] + 1e-9) << "joint " << i << " t = " << row.t;
    }
  }
}

// The first time the attacker's blade comes within sim.hit_radius of a target, found here by
// brute force, independently of the simulator's swept check (check_step): the distance from each
// target to the blade segment at every 2 us, then bisected to 0.1 us. Nothing the simulator
// computes is used, only the attack script and the kinematics.
double brute_force_first_hit(const Scenario& s) {
  auto distance = [&](double t) {
    const SwordPoints a = sword_points(s.scene.attacker, s.attacker_q(t));
    const Vec3 d = a.tip - a.base;
    double best = INFINITY;
    for (const Vec3& p : s.scene.targets) {
      const double u = std::clamp((p - a.base).dot(d) / d.squaredNorm(), 0.0, 1.0);
      best = std::min(best, (p - (a.base + u * d)).norm());
    }
    return best;
  };
  const double step = 2e-6;
  for (double t = step; t <= s.sim.end; t += step) {
    if (distance(t) >= s.sim.hit_radius) continue;
    double lo = t - step, hi = t;
    while (hi - lo > 1e-7) {
      const double mid = 0.5 * (lo + hi);
      (distance(mid) < s.sim.hit_radius ? hi : lo) = mid;
    }
    return hi;
  }
  return INFINITY;
}

// A defender that never moves is hit when the attacker's blade first reaches a target, and that
// is the undefended hit time. Against the brute-force sweep above, to within the simulator's
// crossing tolerance (1e-5 s, contact.hpp). Seen failing with check_step's hit radius cut by
// 10 % (the old test compared check_step's result with itself and passed).
TEST(Simulator, StaticDefenderIsHitAtTheUndefendedTime) {
  const Scenario s = load_scenario("examples/example1.toml", {{"defender.mode", "static"}});
  const RunResult r = simulate(s);
  EXPECT_EQ(r.outcome, Outcome::kHit);
  ASSERT_TRUE(r.hit_time && r.undefended_hit_time);
  const double truth = brute_force_first_hit(s);
  ASSERT_TRUE(std::isfinite(truth)) << "example 1's attack reaches a target";
  EXPECT_NEAR(*r.hit_time, truth, 1.1e-5);
  EXPECT_NEAR(*r.undefended_hit_time, truth, 1.1e-5);
  for (const TrajectoryRow& row : r.trajectory) EXPECT_EQ(row.ud.norm(), 0.0);
}

TEST(Simulator, ClosedLoopBlocksExample2WithinBounds) {
  const Scenario s = load_scenario("examples/example2.toml");
  const RunResult r = simulate(s);
  EXPECT_EQ(r.outcome, Outcome::kBlocked) << run_report(s, compute_metrics(r));
  ASSERT_TRUE(r.contact_time && r.undefended_hit_time);
  EXPECT_LT(*r.contact_time, *r.undefended_hit_time);
  expect_within_bounds(s, r);
  // The defender actually moved.
  EXPECT_GT((r.trajectory.back().qd - s.defender_q0).norm(), 0.05);
}

// Under physics every step from the reaction to the first contact records the defender servo's
// scale, and the run's metrics and summary report it: the median among the recorded scales, the
// share scaled down, and the joint (1-6) that set it most; under touch there is no servo.
// controller.torque_rows: under physics the simulator hands the Defender the arm's inertia each
// cycle, so the rows change the plans; under touch there is none, the rows stay open and the run
// is the same as without them.
TEST(Simulator, TorqueRowsGetTheArmsInertiaUnderPhysicsOnly) {
  for (Referee referee : {Referee::kPhysics, Referee::kTouch}) {
    Scenario s = test::example1();
    s.sim.referee = referee;
    s.sim.reaction = 0.020;
    s.sim.end = 0.12;
    s.defender.mode = DefenderMode::kOracle;
    s.controller.solver = RhcSolver::kSqp;
    s.controller.sqp_iterations = 1;
    SimOptions so;
    so.physical_limit = false;
    so.record_trajectory = true;
    const RunResult off = simulate(s, so);
    s.controller.torque_rows = true;
    const RunResult on = simulate(s, so);
    ASSERT_EQ(on.trajectory.size(), off.trajectory.size());
    double apart = 0.0;
    for (size_t k = 0; k < on.trajectory.size(); ++k)
      apart = std::max(apart, (on.trajectory[k].ud - off.trajectory[k].ud).cwiseAbs().maxCoeff());
    if (referee == Referee::kPhysics) {
      EXPECT_GT(apart, 0.1) << "the rows changed no command";
    } else {
      EXPECT_EQ(apart, 0.0) << "the touch arm has no inertia: the rows must stay open; apart " << apart;
    }
  }
}

TEST(Simulator, PhysicsRunsReportTheDefenderServosScale) {
  Scenario s = test::example1();
  s.sim.referee = Referee::kPhysics;
  s.sim.reaction = 0.020;
  s.controller.solver = RhcSolver::kSqp;
  s.controller.sqp_iterations = 1;
  s.controller.sqp_cold_retry = false;
  SimOptions so;
  so.physical_limit = false;
  const RunResult r = simulate(s, so);
  ASSERT_FALSE(r.servo_scales.empty());
  const double end = r.contact_time ? *r.contact_time : r.end_time;
  EXPECT_NEAR(static_cast<double>(r.servo_scales.size()), (end - 0.020) / s.sim.dt, 2.0);
  const RunMetrics m = compute_metrics(r);
  ASSERT_TRUE(m.servo_scale_median.has_value());
  std::vector<double> scales;
  int scaled = 0;
  for (const ServoScale& sc : r.servo_scales) scales.push_back(sc.scale), scaled += sc.joint >= 0;
  std::nth_element(scales.begin(), scales.begin() + scales.size() / 2, scales.end());
  EXPECT_GE(*m.servo_scale_median, *std::min_element(scales.begin(), scales.end()));
  EXPECT_LE(*m.servo_scale_median, 1.0);
  EXPECT_NEAR(m.servo_scaled_share, static_cast<double>(scaled) / r.servo_scales.size(), 1e-12);
  EXPECT_GT(m.servo_scaled_share, 0.5);  // the closed loop asks more than the torques give
  EXPECT_GE(m.servo_limiting_joint, 1);
  EXPECT_LE(m.servo_limiting_joint, 6);
  EXPECT_GT(m.servo_limiting_share, 0.0);
  EXPECT_NE(run_report(s, m).find("defender servo"), std::string::npos);
  EXPECT_NE(summary_json(s, m).find("\"scale_median\""), std::string::npos);
  Scenario touch = test::example1();
  const RunResult rt = simulate(touch, so);
  EXPECT_TRUE(rt.servo_scales.empty());
  const RunMetrics mt = compute_metrics(rt);
  EXPECT_FALSE(mt.servo_scale_median.has_value());
  EXPECT_NE(summary_json(touch, mt).find("\"servo\": null"), std::string::npos);
  EXPECT_EQ(run_report(touch, mt).find("defender servo"), std::string::npos);
}

TEST(Simulator, SameSeedSameSummary) {
  const std::vector<Override> o = {{"camera.noise_px", "1"}, {"camera.dropout", "0.2"}, {"sim.end_ms", "120"}};
  const Scenario s = load_scenario("examples/example1.toml", o);
  const RunMetrics a = compute_metrics(simulate(s)), b = compute_metrics(simulate(s));
  EXPECT_EQ(a.outcome, b.outcome);
  EXPECT_EQ(a.frames_dropped, b.frames_dropped);
  EXPECT_EQ(a.frames_both_seen, b.frames_both_seen);
  EXPECT_EQ(a.tip_error_samples_mm, b.tip_error_samples_mm);
  EXPECT_EQ(a.joint_error_samples_deg[1], b.joint_error_samples_deg[1]);
  EXPECT_EQ(a.rhc_ok, b.rhc_ok);
  EXPECT_GT(a.frames_dropped, 0);
  // Another seed draws other noise and dropouts.
  const Scenario s2 = load_scenario("examples/example1.toml",
                                    {o[0], o[1], o[2], {"camera.seed", "7"}});
  const RunMetrics c = compute_metrics(simulate(s2));
  EXPECT_NE(a.tip_error_samples_mm, c.tip_error_samples_mm);
}

TEST(Simulator, LatencyDelaysFrames) {
  auto cycles = [](const char* latency) {
    const Scenario s = load_scenario("examples/example1.toml",
                                     {{"camera.latency_ms", latency}, {"sim.end_ms", "20"}});
    return simulate(s, {true, false}).cycles;
  };
  // Without latency the cycle at 0 ms already has the frame exposed at 0 ms.
  const auto now = cycles("0");
  ASSERT_GE(now.size(), 2u);
  EXPECT_EQ(now[0].step.estimator.frames_used, 1);
  // With 10 ms latency the cycle at 0 ms has nothing; the one at 15 ms has the frames exposed at
  // 0 and 5 ms (delivered at 10 and 15 ms), not those of 10 and 15 ms.
  const auto late = cycles("10");
  ASSERT_GE(late.size(), 2u);
  EXPECT_EQ(late[0].step.estimator.frames_used, 0);
  EXPECT_EQ(late[1].step.estimator.frames_used, 2);
  EXPECT_EQ(now[1].step.estimator.frames_used, 4);
}

TEST(Simulator, TrajectoryCsvHasOneRowPerStep) {
  const Scenario s = load_scenario("examples/example1.toml", {{"sim.end_ms", "30"}, {"defender.mode", "static"}});
  const RunResult r = simulate(s);
  const std::string csv = trajectory_csv(r);
  EXPECT_EQ(std::count(csv.begin(), csv.end(), '\n'), static_cast<long>(r.trajectory.size()) + 1);
  EXPECT_EQ(csv.rfind("t_ms,qd1,", 0), 0u);
}


// sim.compute_delay = "budget" (SPEC 6.5): each cycle's plan drives the arm from exactly the
// cycle's time plus the budget, rounded up to sim.dt, and the plan before it until then. The
// oracle on Example 1 under the touch referee (kinematic arms, the attack exactly the script) is
// replayed here by a Defender of its own, fed the run's recorded joint angles: every step's
// command must be the one send() gives with the plan taking effect at that time, and
// taking effect one step earlier must not give the run's commands.
long replay_mismatches(const Scenario& s, const RunResult& r, long effect_steps) {
  Defender d(defender_config(s));
  const double dt = s.sim.dt;
  const long cycle_every = std::lround(s.defender.t_int / dt);
  const long steps = std::lround(s.sim.end / dt);
  long mismatches = 0;
  for (size_t k = 0; k + 1 < r.trajectory.size(); ++k) {
    const double t = k * dt;
    if (static_cast<long>(k) % cycle_every == 0 && static_cast<long>(k) < steps) {
      AttackerEstimate truth;
      truth.time = t;
      truth.q = s.attacker_q(t);
      truth.qdot = s.attack_qdot(t);
      const SwordPoints p = sword_points(s.scene.attacker, truth.q);
      truth.tip = p.tip;
      truth.base = p.base;
      d.step(t, r.trajectory[k].qd, {}, &truth);
      d.take_effect_at((k + effect_steps) * dt);
    }
    mismatches += r.trajectory[k].ud != d.send(t, dt);
  }
  return mismatches;
}

TEST(Simulator, BudgetedPlanTakesEffectExactlyTheBudgetLater) {
  // budget (ms) and the steps of 1 ms it takes: rounded up, a whole number of steps kept.
  for (const auto& [budget, effect] : {std::pair{"1.5", 2L}, {"2", 2L}, {"3.2", 4L}}) {
    const Scenario s = load_scenario("examples/example1.toml",
                                     {{"defender.mode", "\"oracle\""}, {"controller.solver", "\"sqp\""},
                                      {"sim.compute_delay", "\"budget\""},
                                      {"sim.compute_budget_ms", budget}, {"sim.end_ms", "120"}});
    const RunResult r = simulate(s, {true, false});
    ASSERT_EQ(r.limit_violations, 0);  // no end stop changed a command
    ASSERT_GT(r.trajectory.size(), 60u);
    EXPECT_EQ(replay_mismatches(s, r, effect), 0) << "budget " << budget << " ms";
    EXPECT_GT(replay_mismatches(s, r, effect - 1), 0) << "budget " << budget << " ms";
    // The first plan waits for its budget behind the empty plan: the arm stands still.
    for (long k = 0; k < effect; ++k) EXPECT_EQ(r.trajectory[k].ud.norm(), 0.0) << "step " << k;
    EXPECT_GT(r.trajectory[effect].ud.norm(), 0.0);
  }
}

// Every cycle whose wall time exceeded the budget is an overrun: the count is exactly the
// cycles over it (a budget between the cycles' times so that some are over and some not), 0
// with the other delays, all of them with a budget of 1 ns, which no cycle meets.
TEST(Simulator, BudgetOverrunsAreTheCyclesOverTheBudget) {
  // The product's defender (examples/guard.toml: the physics referee runs every attack to its end).
  auto with = [&](std::vector<Override> more) { return load_scenario("examples/guard.toml", more); };
  const RunResult tiny = simulate(with({{"sim.compute_budget_ms", "0.000001"}}), {false, false});
  ASSERT_GT(tiny.cycles.size(), 10u);
  EXPECT_EQ(tiny.compute_overruns, static_cast<int>(tiny.cycles.size()));
  std::vector<double> wall;
  for (const CycleRecord& c : tiny.cycles) wall.push_back(c.cycle_time);
  // (a loaded machine may stretch the cycles past T_int: the budget must stay below it)
  const double median_ms = std::min(10.0, 1e3 * percentile(wall, 50));
  char budget[32];
  std::snprintf(budget, sizeof budget, "%.6f", median_ms);
  const Scenario sm = with({{"sim.compute_budget_ms", budget}});
  const RunResult mid = simulate(sm, {false, false});
  int over = 0;
  for (const CycleRecord& c : mid.cycles) over += c.cycle_time > sm.sim.compute_budget;
  EXPECT_EQ(mid.compute_overruns, over);
  EXPECT_GT(over, 0);
  // Some cycles under the median budget, unless the cap bound it (a sanitizer build's cycles
  // take longer than 10 ms, and then every cycle may be over).
  if (median_ms < 10.0) {
    EXPECT_LT(over, static_cast<int>(mid.cycles.size()));
  }
  EXPECT_EQ(compute_metrics(mid).compute_overruns, over);
  for (const char* other : {"\"none\"", "\"measured\""})
    EXPECT_EQ(simulate(with({{"sim.compute_budget_ms", "0.000001"}, {"sim.compute_delay", other}}), {false, false})
                  .compute_overruns,
              0)
        << other;
  // Reported: the run's summary and report say how many.
  const RunMetrics m = compute_metrics(tiny);
  const Scenario st = with({{"sim.compute_budget_ms", "0.000001"}});
  EXPECT_NE(summary_json(st, m).find("\"overruns\": " + std::to_string(tiny.compute_overruns)), std::string::npos);
  EXPECT_NE(run_report(st, m).find(std::to_string(tiny.compute_overruns) + " of " + std::to_string(m.cycles) +
                                   " cycles overran"),
            std::string::npos)
      << run_report(st, m);
}

// The default delay depends on no clock: the same scenario twice gives the same trajectories,
// step for step (the RHE with 1 px noise and the default controller, under the physics referee).
// On a 0.1 ms grid, where a delay taken from the wall time would differ from run to run.
TEST(Simulator, BudgetedRunsRepeatExactly) {
  const Scenario s = load_scenario("examples/guard.toml", {{"sim.dt_ms", "0.1"}, {"sim.end_ms", "200"}});
  ASSERT_EQ(s.sim.compute_delay, ComputeDelay::kBudget);
  const RunResult a = simulate(s, {true, false}), b = simulate(s, {true, false});
  ASSERT_EQ(a.trajectory.size(), b.trajectory.size());
  for (size_t k = 0; k < a.trajectory.size(); ++k) {
    ASSERT_EQ(a.trajectory[k].qd, b.trajectory[k].qd) << "step " << k;
    ASSERT_EQ(a.trajectory[k].ud, b.trajectory[k].ud) << "step " << k;
    ASSERT_EQ(a.trajectory[k].qa, b.trajectory[k].qa) << "step " << k;
  }
  EXPECT_EQ(a.outcome, b.outcome);
  EXPECT_GT((a.trajectory.back().qd - s.defender_q0).norm(), 0.05);  // the defender moved
}

}  // namespace
}  // namespace engarde
