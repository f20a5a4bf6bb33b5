#include "engarde/io/scenario.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <sstream>

#include "test_support.hpp"

namespace engarde {
namespace {

std::string example_text() {
  std::ifstream in("examples/example1.toml");
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Loads text named as if it sat in examples/ (so the robot path resolves) and returns the
// error message, or "" when it loaded.
std::string error_of(const std::string& text, const std::vector<Override>& o = {}) {
  try {
    load_scenario_text(text, "examples/bad.toml", o);
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "";
}

std::string replace(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  return s.replace(at, from.size(), to);
}

TEST(Scenario, DefaultsAreTableI) {
  const Scenario& s = test::example1();
  EXPECT_DOUBLE_EQ(s.controller.t_con, 0.100);
  EXPECT_DOUBLE_EQ(s.estimator.t_obs, 0.050);
  EXPECT_DOUBLE_EQ(s.defender.t_int, 0.015);
  EXPECT_DOUBLE_EQ(s.controller.t_disc, 0.005);
  EXPECT_EQ(s.controller.steps(), 20);
  EXPECT_DOUBLE_EQ(s.estimator.alpha1, 1e-2);
  EXPECT_DOUBLE_EQ(s.estimator.alpha2, 1e-2);
  EXPECT_DOUBLE_EQ(s.controller.gamma1, 1e-2);
  EXPECT_DOUBLE_EQ(s.controller.gamma2, 1.0);
  EXPECT_DOUBLE_EQ(s.controller.gamma3, 1e-4);
  EXPECT_DOUBLE_EQ(s.controller.gamma4, 1e-4);
  EXPECT_NEAR(s.controller.b_min.y(), 0.010, 1e-15);
  EXPECT_NEAR(s.controller.b_max.y(), 0.600, 1e-15);
  EXPECT_NEAR(s.scene.defender.model.q0[1], 135 * kDegToRad, 1e-15);
  EXPECT_NEAR(s.scene.defender.model.qdot_max[5], 720 * kDegToRad, 1e-12);
  EXPECT_EQ(s.defender.mode, DefenderMode::kRhc);
  EXPECT_EQ(s.estimator.kind, EstimatorKind::kRhe);
  ASSERT_EQ(s.attack.size(), 1u);
  EXPECT_NEAR(s.attack[0].qdot[2], -400 * kDegToRad, 1e-12);
}

// Issue 19: a scenario that says nothing gets the product's real-time defender (the SQP's
// real-time iteration: one QP per cycle, no cold retry, phi2 running; the RHE that uses every
// frame) on a horizon of 13 steps of 8 ms with the box reaching 800 mm along the blade and its
// slacks priced at 100 per mm, and a deterministic compute budget (each plan 1 ms
// after its cycle); Examples 1 and 2 pin the paper's controller, Table I's horizon, the paper's
// box and free compute instead.
TEST(Scenario, SayingNothingGetsTheRealTimeDefender) {
  // The robot, Example 1's scene and one attack segment; nothing else.
  const std::string minimal =
      "robot = \"robots/lrmate200ic.toml\"\n[scene]\n"
      "attacker_base = { xyz_m = [0.985, 0.965, -0.180], rpy_deg = [0.0, 0.0, 240.0] }\n"
      "camera_mount = { xyz_m = [-0.3391, -0.0528, 0.1791], rpy_deg = [127.33, -41.42, 108.12] }\n"
      "targets_m = [[0.4067, -0.2057, -0.3499], [0.2959, -0.1644, -0.0971], [0.3513, -0.1851, -0.2235]]\n"
      "[[attack]]\nqdot_deg_s = [-21, -210, -400, 345, -63, 0]\n";
  for (const Scenario& s : {load_scenario_text(minimal, "examples/minimal.toml"), load_scenario("examples/guard.toml")}) {
    SCOPED_TRACE(s.name);
    EXPECT_EQ(s.controller.solver, RhcSolver::kSqp);
    EXPECT_EQ(s.controller.sqp_iterations, 1);
    EXPECT_FALSE(s.controller.sqp_cold_retry);
    EXPECT_TRUE(s.controller.phi2_running);
    EXPECT_EQ(s.sim.compute_delay, ComputeDelay::kBudget);
    EXPECT_DOUBLE_EQ(s.sim.compute_budget, 1e-3);
    EXPECT_DOUBLE_EQ(s.controller.t_disc, 8e-3);
    EXPECT_DOUBLE_EQ(s.controller.t_con, 104e-3);
    EXPECT_EQ(s.controller.steps(), 13);
    EXPECT_DOUBLE_EQ(s.controller.b_max.y(), 0.8);
    EXPECT_DOUBLE_EQ(s.controller.b_max.x(), 0.5);
    EXPECT_DOUBLE_EQ(s.controller.box_slack_weight, 100.0);
    EXPECT_DOUBLE_EQ(s.controller.slack_weight, 1000.0);
    for (int i = 0; i < 3; ++i) EXPECT_DOUBLE_EQ(s.defender.command_accel_max[i], 4500.0 * kDegToRad) << i;
    for (int i = 3; i < 6; ++i) EXPECT_EQ(s.defender.command_accel_max[i], 0.0) << i;
    EXPECT_EQ(s.sim.referee, Referee::kPhysics);
    EXPECT_EQ(s.estimator.kind, EstimatorKind::kRhe);
    EXPECT_EQ(s.estimator.formulation, RheFormulation::kArrival);
    EXPECT_EQ(s.estimator.solver, RheSolver::kLm);
    EXPECT_EQ(s.estimator.max_iterations, 10);
    EXPECT_DOUBLE_EQ(s.estimator.arrival_accel_noise, 10.0);
  }
  for (const char* paper : {"examples/example1.toml", "examples/example2.toml"}) {
    const Scenario s = load_scenario(paper);
    EXPECT_EQ(s.controller.solver, RhcSolver::kIpopt) << paper;
    EXPECT_FALSE(s.controller.phi2_running) << paper;
    EXPECT_EQ(s.sim.compute_delay, ComputeDelay::kNone) << paper;
    EXPECT_EQ(s.sim.referee, Referee::kTouch) << paper;
    EXPECT_DOUBLE_EQ(s.controller.t_disc, 5e-3) << paper;
    EXPECT_DOUBLE_EQ(s.controller.t_con, 100e-3) << paper;
    EXPECT_DOUBLE_EQ(s.controller.b_max.y(), 0.6) << paper;
    EXPECT_DOUBLE_EQ(s.controller.box_slack_weight, s.controller.slack_weight) << paper;
    EXPECT_EQ(s.defender.command_accel_max, Vec6::Zero()) << paper;
    EXPECT_EQ(s.estimator.solver, RheSolver::kCeres) << paper;
    EXPECT_EQ(s.estimator.max_iterations, 50) << paper;
  }
}

// sim.compute_delay and sim.compute_budget_ms: read, written back, described, and refused when
// wrong, naming the key.
TEST(Scenario, ComputeDelayKeys) {
  const Scenario a = load_scenario("examples/example1.toml",
                                   {{"sim.compute_delay", "\"budget\""}, {"sim.compute_budget_ms", "2.5"}});
  EXPECT_EQ(a.sim.compute_delay, ComputeDelay::kBudget);
  EXPECT_NEAR(a.sim.compute_budget, 2.5e-3, 1e-18);
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_EQ(b.sim.compute_delay, ComputeDelay::kBudget);
  EXPECT_NEAR(b.sim.compute_budget, 2.5e-3, 1e-18);
  EXPECT_EQ(load_scenario_text(to_toml(load_scenario("examples/example1.toml",
                                                     {{"sim.compute_delay", "\"measured\""}})),
                               "resolved.toml")
                .sim.compute_delay,
            ComputeDelay::kMeasured);
  EXPECT_NE(describe(a).find("compute delay budget (every plan takes effect 2.5000 ms after its cycle)"),
            std::string::npos)
      << describe(a);
  const std::string text = example_text();
  EXPECT_NE(error_of(text, {{"sim.compute_delay", "\"later\""}}).find("sim.compute_delay"), std::string::npos);
  EXPECT_NE(error_of(text, {{"sim.compute_budget_ms", "0"}}).find("sim.compute_budget_ms"), std::string::npos);
  // The budget, rounded up to sim.dt, must end before the next cycle's plan replaces it.
  const std::string late =
      error_of(text, {{"sim.compute_delay", "\"budget\""}, {"sim.compute_budget_ms", "14.5"}});
  EXPECT_NE(late.find("sim.compute_budget_ms"), std::string::npos) << late;
  EXPECT_NE(late.find("shorter than T_int"), std::string::npos) << late;
  EXPECT_EQ(error_of(text, {{"sim.compute_delay", "\"budget\""}, {"sim.compute_budget_ms", "14"}}), "");
}

TEST(Scenario, AttackIsPiecewiseConstantAndIntegratedExactly) {
  const Scenario s = load_scenario("examples/example2.toml");
  ASSERT_EQ(s.attack.size(), 2u);
  EXPECT_NEAR(s.attack_qdot(0.084)[0], -68 * kDegToRad, 1e-12);
  EXPECT_NEAR(s.attack_qdot(0.085)[0], 34 * kDegToRad, 1e-12);
  const double t = 0.120;
  const Vec6 expect = s.attacker_q0 + 0.085 * s.attack[0].qdot + (t - 0.085) * s.attack[1].qdot;
  EXPECT_LT((s.attacker_q(t) - expect).norm(), 1e-14);
}

TEST(Scenario, OverridesApply) {
  const Scenario s = load_scenario(
      "examples/example1.toml",
      {{"controller.gamma3", "0"}, {"estimator.kind", "ekf"}, {"defender.mode", "\"oracle\""},
       {"camera.noise_px", "1.5"}, {"sim.end_ms", "250"}, {"attack.0.qdot_deg_s", "[1,2,3,4,5,6]"},
       {"robot.sword_length_mm", "900"}});
  EXPECT_EQ(s.controller.gamma3, 0.0);
  EXPECT_EQ(s.estimator.kind, EstimatorKind::kEkf);
  EXPECT_EQ(s.defender.mode, DefenderMode::kOracle);
  EXPECT_EQ(s.camera.noise_px, 1.5);
  EXPECT_NEAR(s.sim.end, 0.25, 1e-15);
  EXPECT_NEAR(s.attack[0].qdot[5], 6 * kDegToRad, 1e-15);
  EXPECT_NEAR(s.scene.defender.model.sword_length, 0.9, 1e-15);
}

TEST(Scenario, RoundTripThroughToToml) {
  const Scenario a = load_scenario("examples/example2.toml", {{"camera.noise_px", "1"}});
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_LT((a.scene.attacker.base.matrix() - b.scene.attacker.base.matrix()).norm(), 1e-12);
  EXPECT_LT((a.scene.camera_mount.matrix() - b.scene.camera_mount.matrix()).norm(), 1e-12);
  EXPECT_LT((a.attacker_q(0.2) - b.attacker_q(0.2)).norm(), 1e-12);
  for (int i = 0; i < kJoints; ++i) EXPECT_EQ(a.scene.defender.model.dh[i].a, b.scene.defender.model.dh[i].a);
}

// The physics referee's keys (docs/referee.md): defaults, overrides, the round trip, and a bad
// value named with its key.
TEST(Scenario, RefereeKeysRoundTrip) {
  const Scenario d = load_scenario("examples/example1.toml", {{"sim.referee", "\"physics\""}});
  EXPECT_EQ(d.sim.referee, Referee::kPhysics);
  EXPECT_EQ(load_scenario("examples/example1.toml").sim.referee, Referee::kTouch);  // says so
  EXPECT_NEAR(d.sim.physics_dt, 1e-4, 1e-18);
  EXPECT_EQ(d.sim.servo_hz, 20.0);
  EXPECT_EQ(d.scene.defender.model.dynamics.torque_max[4], 11.9);
  EXPECT_EQ(d.scene.defender.model.dynamics.sword_mass, 0.5);
  const Scenario a = load_scenario(
      "examples/example1.toml",
      {{"sim.referee", "\"physics\""}, {"sim.servo_hz", "15"}, {"sim.physics_dt_ms", "0.2"},
       {"sim.blade_friction", "0.2"}, {"sim.contact_time_ms", "3"}, {"defender.mode", "\"random\""},
       {"defender.seed", "9"},
       {"robot.torque_max_nm", "[90, 130, 70, 20, 20, 10]"}, {"robot.sword_mass_kg", "0.7"},
       {"robot.link_mass_kg", "[1, 2, 3, 4, 5, 6]"}, {"robot.link_radius_mm", "30"}});
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_EQ(b.sim.referee, Referee::kPhysics);
  EXPECT_EQ(b.sim.servo_hz, 15.0);
  EXPECT_NEAR(b.sim.physics_dt, 2e-4, 1e-18);
  EXPECT_EQ(b.sim.blade_friction, 0.2);
  EXPECT_NEAR(b.sim.contact_time, 3e-3, 1e-18);
  EXPECT_EQ(b.defender.mode, DefenderMode::kRandom);
  EXPECT_EQ(b.defender.seed, 9u);
  EXPECT_EQ(b.scene.attacker.model.dynamics.torque_max[3], 20.0);
  EXPECT_EQ(b.scene.attacker.model.dynamics.sword_mass, 0.7);
  EXPECT_EQ(b.scene.attacker.model.dynamics.link_mass[5], 6.0);
  EXPECT_NEAR(b.scene.attacker.model.dynamics.link_radius, 0.03, 1e-15);
  EXPECT_EQ(load_scenario_text(to_toml(load_scenario("examples/example1.toml",
                                                     {{"defender.mode", "\"blind\""}})),
                               "resolved.toml")
                .defender.mode,
            DefenderMode::kBlind);
  const std::string e = describe(a);
  EXPECT_NE(e.find("referee    physics"), std::string::npos) << e;
  EXPECT_NE(e.find("mode random"), std::string::npos) << e;
  const auto error = test::override_error;
  EXPECT_NE(error({{"sim.referee", "\"judge\""}}).find("sim.referee"), std::string::npos);
  EXPECT_NE(error({{"defender.mode", "\"lucky\""}}).find("defender.mode"), std::string::npos);
  EXPECT_NE(error({{"robot.torque_max_nm", "[1, 2, 3]"}}).find("robot.torque_max_nm"), std::string::npos);
  // A servo too fast for the MuJoCo step is refused, naming the key that was set.
  EXPECT_NE(error({{"sim.referee", "\"physics\""}, {"sim.servo_hz", "400"}}).find("sim.servo_hz"),
            std::string::npos);
}

// sim.reaction_ms (docs/scenario.md): Example 1 sets 0 (the paper's timing); unset it is one
// frame period plus one T_int and stays unset through to_toml (written as a comment), so the
// default follows the frame period; set it round-trips; a bad value names file:line:key.
TEST(Scenario, ReactionKeyRoundTrips) {
  const Scenario ex = load_scenario("examples/example1.toml");
  ASSERT_TRUE(ex.sim.reaction.has_value());
  EXPECT_EQ(*ex.sim.reaction, 0.0);
  EXPECT_EQ(ex.reaction_time(), 0.0);
  Scenario unset = ex;
  unset.sim.reaction.reset();
  EXPECT_DOUBLE_EQ(unset.reaction_time(), unset.camera.frame_period + unset.defender.t_int);
  const std::string text = to_toml(unset);
  EXPECT_NE(text.find("# reaction_ms = 20.0 (unset"), std::string::npos) << text;
  const Scenario back = load_scenario_text(text, "resolved.toml");
  EXPECT_FALSE(back.sim.reaction.has_value());
  EXPECT_EQ(to_toml(back), text);
  EXPECT_DOUBLE_EQ(load_scenario_text(text, "resolved.toml", {{"camera.frame_period_ms", "10"}}).reaction_time(),
                   0.025);
  const Scenario set = load_scenario("examples/example1.toml", {{"sim.reaction_ms", "35"}});
  EXPECT_NEAR(*set.sim.reaction, 0.035, 1e-15);
  const Scenario set_back = load_scenario_text(to_toml(set), "resolved.toml");
  EXPECT_EQ(set_back.sim.reaction, set.sim.reaction);
  EXPECT_EQ(to_toml(set_back), to_toml(set));
  EXPECT_NE(describe(set).find("reaction 35.0000 ms"), std::string::npos) << describe(set);
  EXPECT_NE(describe(unset).find("reaction 20.0000 ms (one frame period + T_int)"), std::string::npos);
  std::string bad = to_toml(set);
  const size_t at = bad.find("reaction_ms = 35");
  ASSERT_NE(at, std::string::npos);
  bad.replace(at, 16, "reaction_ms = -5");
  const int line = 1 + static_cast<int>(std::count(bad.begin(), bad.begin() + static_cast<long>(at), '\n'));
  try {
    load_scenario_text(bad, "bad.toml");
    ADD_FAILURE() << "a negative reaction time loaded";
  } catch (const ScenarioError& x) {
    EXPECT_NE(std::string(x.what()).find("bad.toml:" + std::to_string(line) + ": sim.reaction_ms: expected a number >= 0"),
              std::string::npos)
        << x.what();
  }
}

// controller.torque_rows (a boolean) and servo_lead_ms: read, written back, and named when wrong.
TEST(Scenario, TorqueRowKeysRoundTripAndAreChecked) {
  EXPECT_FALSE(test::example1().controller.torque_rows);
  const Scenario a = load_scenario("examples/example1.toml", {{"controller.torque_rows", "true"},
                                                              {"controller.servo_lead_ms", "12.5"}});
  EXPECT_TRUE(a.controller.torque_rows);
  EXPECT_NEAR(a.controller.servo_lead, 12.5e-3, 1e-15);
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_TRUE(b.controller.torque_rows);
  EXPECT_NEAR(b.controller.servo_lead, 12.5e-3, 1e-15);
  const std::string e = error_of(example_text(), {{"controller.torque_rows", "1"}});
  EXPECT_NE(e.find("controller.torque_rows: expected true or false, got 1"), std::string::npos) << e;
  const std::string f = error_of(example_text(), {{"controller.servo_lead_ms", "-1"}});
  EXPECT_NE(f.find("controller.servo_lead_ms: expected a number >= 0"), std::string::npos) << f;
}

// controller.attacker_decay_ms (docs/controller.md, "The attacker's prediction"): 60 ms by
// default, 0 (the paper's constant velocity) in Examples 1 and 2, read, written back, described,
// and named when negative.
TEST(Scenario, AttackerDecayRoundTripsAndIsChecked) {
  EXPECT_DOUBLE_EQ(load_scenario("examples/guard.toml").controller.attacker_decay, 0.06);
  EXPECT_EQ(test::example1().controller.attacker_decay, 0.0);
  EXPECT_EQ(load_scenario("examples/example2.toml").controller.attacker_decay, 0.0);
  const Scenario a = load_scenario("examples/example1.toml", {{"controller.attacker_decay_ms", "35"}});
  EXPECT_NEAR(a.controller.attacker_decay, 35e-3, 1e-15);
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_NEAR(b.controller.attacker_decay, 35e-3, 1e-15);
  EXPECT_NE(describe(a).find("attacker's speed decaying over 35 ms"), std::string::npos) << describe(a);
  EXPECT_NE(describe(test::example1()).find("attacker's speed held"), std::string::npos);
  const std::string e = error_of(example_text(), {{"controller.attacker_decay_ms", "-5"}});
  EXPECT_NE(e.find("controller.attacker_decay_ms: expected a number >= 0"), std::string::npos) << e;
}

// sim.reach_samples (the one-command search, docs/limit.md): off by default, read, written back,
// and named when it is not a count.
TEST(Scenario, ReachSamplesRoundTripAndAreChecked) {
  EXPECT_EQ(test::example1().sim.reach_samples, 0);
  const Scenario a = load_scenario("examples/example1.toml", {{"sim.reach_samples", "64"}});
  EXPECT_EQ(a.sim.reach_samples, 64);
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_EQ(b.sim.reach_samples, 64);
  for (const char* bad : {"-1", "2.5", "\"many\""}) {
    const std::string e = error_of(example_text(), {{"sim.reach_samples", bad}});
    EXPECT_NE(e.find("sim.reach_samples: expected an integer"), std::string::npos) << e;
  }
}

// sim.replay_* (the perturbed replays, docs/referee.md): off by default, read, written back,
// described, and named when out of range.
TEST(Scenario, ReplayKeysRoundTripAndAreChecked) {
  const Scenario d = test::example1();
  EXPECT_EQ(d.sim.replay_samples, 0);
  EXPECT_EQ(d.sim.replay_sd, 0.5);
  EXPECT_NEAR(d.sim.replay_segment, 0.035, 1e-15);
  EXPECT_EQ(d.sim.replay_window, ReplayWindow::kWhole);
  const Scenario a = load_scenario("examples/example1.toml",
                                   {{"sim.replay_samples", "30"}, {"sim.replay_sd", "0.25"},
                                    {"sim.replay_segment_ms", "20"}, {"sim.replay_window", "\"before_contact\""},
                                    {"sim.replay_seed", "9"}});
  EXPECT_EQ(a.sim.replay_samples, 30);
  EXPECT_EQ(a.sim.replay_sd, 0.25);
  EXPECT_NEAR(a.sim.replay_segment, 0.020, 1e-15);
  EXPECT_EQ(a.sim.replay_window, ReplayWindow::kBeforeContact);
  EXPECT_EQ(a.sim.replay_seed, 9u);
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_EQ(b.sim.replay_window, ReplayWindow::kBeforeContact);
  EXPECT_NE(describe(a).find("replayed 30 times"), std::string::npos) << describe(a);
  EXPECT_NE(error_of(example_text(), {{"sim.replay_sd", "0"}}).find("sim.replay_sd: expected a number in (0, 2], got 0"),
            std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"sim.replay_sd", "3"}}).find("in (0, 2], got 3"), std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"sim.replay_window", "\"during\""}}).find("sim.replay_window"),
            std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"sim.replay_samples", "-2"}}).find("sim.replay_samples: expected an integer"),
            std::string::npos);
}

// Each class of bad input: the message names the file, the line, the key, and what was expected.
TEST(ScenarioErrors, MalformedToml) {
  const std::string e = error_of("name = \"x\"\n[scene\n");
  EXPECT_NE(e.find("examples/bad.toml:2"), std::string::npos) << e;
  EXPECT_NE(e.find("malformed TOML"), std::string::npos) << e;
}

TEST(ScenarioErrors, UnknownKey) {
  const std::string e = error_of(replace(example_text(), "noise_px = 0.0", "noise_pix = 0.0"));
  EXPECT_NE(e.find("camera.noise_pix: unknown key"), std::string::npos) << e;
  EXPECT_NE(e.find("bad.toml:"), std::string::npos) << e;
  EXPECT_NE(error_of(example_text(), {{"controller.gamma5", "1"}}).find("command line (--set): controller.gamma5: unknown key"),
            std::string::npos);
}

// A robot key overridden on the command line is named as the user wrote it, robot.KEY.
TEST(ScenarioErrors, RobotOverrideNamedAsWritten) {
  const std::string e = error_of(example_text(), {{"robot.sword_length_mm", "-3"}});
  EXPECT_NE(e.find("command line (--set): robot.sword_length_mm: expected a number > 0"),
            std::string::npos) << e;
}

TEST(ScenarioErrors, WrongType) {
  const std::string e = error_of(replace(example_text(), "noise_px = 0.0", "noise_px = \"low\""));
  EXPECT_NE(e.find("camera.noise_px: expected a number, got 'low'"), std::string::npos) << e;
  EXPECT_NE(e.find("bad.toml:"), std::string::npos) << e;
  const std::string k = error_of(example_text(), {{"estimator.kind", "kalman"}});
  EXPECT_NE(k.find("estimator.kind: expected one of \"rhe\", \"ekf\""), std::string::npos) << k;
}

TEST(ScenarioErrors, WrongArrayLength) {
  const std::string e = error_of(example_text(), {{"attack.0.qdot_deg_s", "[1, 2, 3]"}});
  EXPECT_NE(e.find("attack.0.qdot_deg_s: expected an array of 6 numbers, got 3"), std::string::npos) << e;
}

TEST(ScenarioErrors, OutOfRangeAndNonFinite) {
  EXPECT_NE(error_of(example_text(), {{"camera.frame_period_ms", "0"}}).find("camera.frame_period_ms: expected a number > 0"),
            std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"controller.gamma3", "-1"}}).find("controller.gamma3: expected a number >= 0, got -1"),
            std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"robot.sword_length_mm", "-5"}}).find("sword_length_mm: expected a number > 0"),
            std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"camera.noise_px", "nan"}}).find("camera.noise_px: expected a number >= 0, got nan"),
            std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"robot.qdot_max_deg_s", "[350,350,400,450,450,0]"}})
                .find("qdot_max_deg_s[5]: expected a number > 0"),
            std::string::npos);
  EXPECT_NE(error_of(example_text(), {{"estimator.t_obs_ms", "4"}}).find("estimator.t_obs_ms: T_obs must span at least two camera frames"),
            std::string::npos);
}

TEST(ScenarioErrors, ContradictorySettings) {
  const std::string q = error_of(example_text(), {{"scene.defender_q0_deg", "[0, 160, 95, 0, 115, -15]"}});
  EXPECT_NE(q.find("scene.defender_q0_deg: Theta_0 joint 2"), std::string::npos) << q;
  EXPECT_NE(q.find("outside the joint limit"), std::string::npos) << q;
  const std::string t = error_of(example_text(), {{"scene.targets_m", "[[0.5, 0.9, 0.3]]"}});
  EXPECT_NE(t.find("scene.targets_m: target 0 is on the attacker's side of the blocking plane"),
            std::string::npos) << t;
  EXPECT_NE(error_of(example_text(), {{"controller.t_disc_ms", "7"}}).find("whole multiple of T_disc"),
            std::string::npos);
}

TEST(ScenarioErrors, MissingRobotFileAndScenarioFile) {
  const std::string e = error_of(replace(example_text(), "robots/lrmate200ic.toml", "robots/nope.toml"));
  EXPECT_NE(e.find("robot: robot file does not exist: examples/robots/nope.toml"), std::string::npos) << e;
  EXPECT_NE(e.find("bad.toml:4"), std::string::npos) << e;
  try {
    load_scenario("examples/does_not_exist.toml");
    FAIL() << "expected ScenarioError";
  } catch (const ScenarioError& x) {
    EXPECT_NE(std::string(x.what()).find("no such file: examples/does_not_exist.toml"), std::string::npos);
  }
}

TEST(ScenarioErrors, BadOverrideSyntax) {
  EXPECT_THROW(parse_override("controller.gamma3"), ScenarioError);
  EXPECT_EQ(parse_override("a.b=1=2").value, "1=2");
}

}  // namespace
}  // namespace engarde

namespace engarde {
namespace {

// The rendered camera's keys (docs/camera.md): parsed, checked, and written back by to_toml.
TEST(Scenario, RenderedCameraKeys) {
  const Scenario a = load_scenario(
      "examples/example1.toml",
      {{"camera.model", "\"rendered\""}, {"camera.exposure_ms", "2.5"}, {"camera.marker_radius_mm", "8"},
       {"camera.tip_marker_rgb", "[255, 80, 0]"}, {"camera.sensor_noise_dn", "3"},
       {"camera.render_region", "\"full\""}});
  EXPECT_EQ(a.camera.model, CameraModel::kRendered);
  EXPECT_NEAR(a.camera.exposure, 2.5e-3, 1e-15);
  EXPECT_NEAR(a.camera.marker_radius, 8e-3, 1e-15);
  EXPECT_EQ(a.camera.tip_marker_rgb, Vec3(255, 80, 0));
  EXPECT_EQ(a.camera.sensor_noise, 3.0);
  EXPECT_TRUE(a.camera.render_full);
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(to_toml(a), to_toml(b));
  EXPECT_EQ(b.camera.model, CameraModel::kRendered);
  EXPECT_NE(describe(a).find("rendered: exposure 2.5"), std::string::npos);
  EXPECT_EQ(load_scenario("examples/example1.toml").camera.model, CameraModel::kIdeal);  // the default
}

TEST(ScenarioErrors, RenderedCameraKeys) {
  const auto error = test::override_error;
  EXPECT_NE(error({{"camera.model", "\"fisheye\""}}).find("camera.model: expected one of \"ideal\", \"rendered\""),
            std::string::npos);
  EXPECT_NE(error({{"camera.exposure_ms", "-1"}}).find("camera.exposure_ms: expected a number >= 0"), std::string::npos);
  EXPECT_NE(error({{"camera.tip_marker_rgb", "[300, 0, 0]"}}).find("camera.tip_marker_rgb[0]: expected a number in"),
            std::string::npos)
      << error({{"camera.tip_marker_rgb", "[300, 0, 0]"}});
  EXPECT_NE(error({{"camera.base_marker_rgb", "[120, 120, 120]"}}).find("camera.base_marker_rgb: a marker must be bright and saturated"),
            std::string::npos);
  const std::string e = error({{"camera.base_marker_rgb", "[255, 0, 200]"}});  // hue 313 deg, the tip's 300
  EXPECT_NE(e.find("command line (--set): camera.base_marker_rgb: the tip and base markers' hues must be at least 60 deg apart"),
            std::string::npos) << e;
}

}  // namespace
}  // namespace engarde
