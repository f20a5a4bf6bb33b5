// Bad scenario input, class by class (docs/errors.md has the same table): each case breaks a
// copy of examples/example1.toml or its robot file in one way and checks that
//  - load_scenario throws ScenarioError naming the file, the line and the key, and saying what
//    was expected;
//  - the built `engarde` binary (check, run --out, draw --out) exits 2 with that message and
//    creates no output folder.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <sstream>
#include <string>

#include "cli_support.hpp"
#include "engarde/io/scenario.hpp"
#include "engarde/io/study.hpp"

namespace engarde {
namespace {

namespace fs = std::filesystem;
using test::read_text;
using test::run_cli;
using test::ScratchDir;
using test::write_text;

const fs::path kExamples = fs::path(ENGARDE_SOURCE_DIR) / "examples";

struct BadInput {
  const char* cls;      // class, as in docs/errors.md
  const char* name;     // test name
  bool robot;           // the edit is in the robot file (else in the scenario file)
  const char* find;     // text replaced ...
  const char* replace;  // ... by this
  const char* line_of;  // the message must name the line holding this text
  const char* message;  // and contain this ("key: what was expected")
};

std::ostream& operator<<(std::ostream& os, const BadInput& b) { return os << b.name; }

const BadInput kCases[] = {
    {"malformed TOML", "MalformedToml", false, "[camera]", "[camera", "[camera",
     "malformed TOML"},
    {"malformed TOML", "MalformedRobotFile", true, "name = \"lrmate200ic\"", "name = \"lrmate200ic",
     "name = \"lrmate200ic", "malformed TOML"},
    {"unknown key", "UnknownKey", false, "noise_px = 0.0", "noise_pix = 0.0", "noise_pix",
     "camera.noise_pix: unknown key"},
    {"unknown key", "UnknownTable", false, "[sim]", "[simulation]", "[simulation]",
     "simulation: unknown key"},
    {"unknown key", "UnknownKeyInRobotFile", true, "q0_deg =", "q_zero_deg =", "q_zero_deg",
     "q_zero_deg: unknown key"},
    {"wrong type", "WrongTypeString", false, "noise_px = 0.0", "noise_px = \"low\"", "noise_px",
     "camera.noise_px: expected a number, got"},
    {"wrong type", "WrongTypeInteger", false, "seed = 1", "seed = 1.5", "seed = 1.5",
     "camera.seed: expected an integer, got 1.5"},
    {"wrong type", "WrongTypeRobot", false, "robot = \"robots/lrmate200ic.toml\"", "robot = 5",
     "robot = 5", "robot: expected a file path or a table, got 5"},
    {"wrong array length", "WrongArrayLength", false,
     "qdot_deg_s = [-21.0, -210.0, -400.0, 345.0, -63.0, 0.0]", "qdot_deg_s = [-21.0, -210.0, -400.0]",
     "qdot_deg_s", "attack.0.qdot_deg_s: expected an array of 6 numbers, got 3"},
    {"wrong array length", "WrongArrayLengthTarget", false, "[[0.4067, -0.2057, -0.3499],",
     "[[0.4067, -0.2057],", "targets_m", "scene.targets_m[0]: expected an array of 3 numbers, got 2"},
    {"wrong array length", "WrongDhRowCount", true, "[[dh]] # joint 6", "[[dhx]] # joint 6",
     "[[dh]] # joint 1", "dh: expected 6 [[dh]] rows, got 5"},
    {"out of range", "NegativeSwordLength", true, "sword_length_mm = 880.0",
     "sword_length_mm = -880.0", "sword_length_mm", "sword_length_mm: expected a number > 0, got -880"},
    {"out of range", "NegativeSegmentLength", true, "a_mm = 250.0", "a_mm = -250.0", "a_mm = -250.0",
     "dh.2.a_mm: expected a number >= 0, got -250"},
    {"out of range", "JointLimitBelowZero", true, "q_max_deg = [180.0,", "q_max_deg = [-180.0,",
     "q_max_deg", "q_max_deg[0]: expected a number > 0, got -180"},
    {"out of range", "SpeedLimitZero", true, "450.0, 720.0]", "450.0, 0.0]", "qdot_max_deg_s",
     "qdot_max_deg_s[5]: expected a number > 0, got 0"},
    {"out of range", "BoxSlackWeightZero", false, "box_slack_weight = 1000", "box_slack_weight = 0",
     "box_slack_weight", "controller.box_slack_weight: expected a number > 0, got 0"},
    {"out of range", "CommandAccelNegative", false, "command_accel_max_deg_s2 = [0, 0, 0, 0, 0, 0]",
     "command_accel_max_deg_s2 = [0, 0, -1, 0, 0, 0]", "command_accel_max_deg_s2",
     "defender.command_accel_max_deg_s2[2]: expected a number >= 0, got -1"},
    {"out of range", "FramePeriodZero", false, "frame_period_ms = 5.0", "frame_period_ms = 0.0",
     "frame_period_ms", "camera.frame_period_ms: expected a number > 0, got 0"},
    {"out of range", "DropoutNotAProbability", false, "seed = 1", "seed = 1\ndropout = 1.5",
     "dropout", "camera.dropout: expected a number in [0, 1), got 1.5"},
    {"out of range", "TobsShorterThanTwoFrames", false, "formulation = \"paper\"", "formulation = \"paper\"\nt_obs_ms = 8.0",
     "t_obs_ms", "estimator.t_obs_ms: T_obs must span at least two camera frames"},
    // Sizes that drive allocations or run time: each is bounded, and the key given is named.
    {"too large", "TobsSpansTooManyFrames", false, "formulation = \"paper\"", "formulation = \"paper\"\nt_obs_ms = 1e9",
     "t_obs_ms", "estimator.t_obs_ms: T_obs / frame period = 1e+09 ms / 5 ms = 2e+08 camera frames "
                 "in a window, expected at most 1000"},
    {"too large", "FramePeriodTooShortForTheWindow", false, "frame_period_ms = 5.0",
     "frame_period_ms = 0.001", "frame_period_ms",
     "camera.frame_period_ms: T_obs / frame period = 50 ms / 0.001 ms = 50000 camera frames in a "
     "window, expected at most 1000"},
    {"too large", "TooManyControllerSteps", false, "t_disc_ms = 5", "t_disc_ms = 0.05",
     "t_disc_ms", "controller.t_disc_ms: T_con / T_disc = 2000 steps, expected at most 1000"},
    {"too large", "TooManySimulationSteps", false, "end_ms = 400.0", "end_ms = 400.0\ndt_ms = 1e-5",
     "dt_ms", "sim.dt_ms: sim.end / sim.dt = 400 ms / 1e-05 ms = 4e+07 simulation steps, expected at "
              "most 1e+06"},
    {"too large", "TooManyDefenderCycles", false, "end_ms = 400.0", "end_ms = 200000.0", "end_ms",
     "sim.end_ms: sim.end / T_int = 200000 ms / 15 ms = 13333.3 defender cycles, expected at most "
     "10000"},
    {"non-finite", "NaN", false, "noise_px = 0.0", "noise_px = nan", "noise_px",
     "camera.noise_px: expected a number >= 0, got nan"},
    {"non-finite", "Infinity", false, "end_ms = 400.0", "end_ms = inf", "end_ms",
     "sim.end_ms: expected a number > 0, got inf"},
    {"non-finite", "NaNInArray", false, "qdot_deg_s = [-21.0,", "qdot_deg_s = [nan,", "qdot_deg_s",
     "attack.0.qdot_deg_s[0]: expected a finite number, got nan"},
    {"contradictory", "Theta0OutsideJointLimits", false, "[scene]\n",
     "[scene]\ndefender_q0_deg = [0.0, 160.0, 95.0, 0.0, 115.0, -15.0]\n", "defender_q0_deg",
     "scene.defender_q0_deg: Theta_0 joint 2 = 160.000000 deg is outside the joint limit"},
    {"contradictory", "TargetOnAttackersSide", false,
     "targets_m = [[0.4067, -0.2057, -0.3499], [0.2959, -0.1644, -0.0971], [0.3513, -0.1851, -0.2235]]",
     "targets_m = [[0.5, 0.9, 0.3]]", "targets_m",
     "scene.targets_m: target 0 is on the attacker's side of the blocking plane at the start"},
    {"contradictory", "BoxBoundsCrossed", false, "phi2 = \"terminal\"", "phi2 = \"terminal\"\nb_min_mm = [-500.0, 700.0]",
     "b_min_mm", "controller.b_min_mm: b_min must be below b_max"},
    {"contradictory", "TconNotMultipleOfTdisc", false, "t_disc_ms = 5", "t_disc_ms = 7.0",
     // Example 1 gives both (the paper's Table I); the error names T_con, the key that must move.
     "t_con_ms", "controller.t_con_ms: T_con must be a whole multiple of T_disc"},
    {"contradictory", "SimStepDoesNotDivide", false, "end_ms = 400.0", "end_ms = 400.0\ndt_ms = 3.0",
     "dt_ms", "sim.dt_ms: the simulation step must divide camera.frame_period_ms (5 ms) and "
              "controller.t_disc_ms (5 ms) (got dt = 3 ms)"},
    // With sim.dt_ms left at its default, the period the file gave is the one named.
    {"contradictory", "FramePeriodOffTheSimulationGrid", false, "frame_period_ms = 5.0",
     "frame_period_ms = 2.5", "frame_period_ms",
     "camera.frame_period_ms: must be a whole multiple of the simulation step sim.dt_ms = 1 ms "
     "(got 2.5 ms)"},
    {"contradictory", "LatencyOffTheSimulationGrid", false, "seed = 1", "seed = 1\nlatency_ms = 2.5",
     "latency_ms", "camera.latency_ms: must be a whole multiple of the simulation step sim.dt_ms = 1 ms "
                   "(got 2.5 ms)"},
    {"contradictory", "TintLongerThanTcon", false, "[defender]", "[defender]\nt_int_ms = 150.0",
     "t_int_ms", "defender.t_int_ms: T_int (150 ms) must not exceed T_con (100 ms)"},
    {"contradictory", "AttackSegmentsOutOfOrder", false, "qdot_deg_s = [-21.0, -210.0, -400.0, 345.0, -63.0, 0.0]",
     "qdot_deg_s = [-21.0, -210.0, -400.0, 345.0, -63.0, 0.0]\n\n[[attack]]\nfrom_ms = 0.0\n"
     "qdot_deg_s = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]",
     "from_ms = 0.0\nqdot_deg_s = [0.0", "attack.1.from_ms: expected segments in increasing from_ms order"},
    {"missing", "MissingTargets", false,
     "targets_m = [[0.4067, -0.2057, -0.3499], [0.2959, -0.1644, -0.0971], [0.3513, -0.1851, -0.2235]]",
     "", "[scene]", "scene.targets_m: missing: the scene needs at least one target point"},
    {"missing", "RobotFileDoesNotExist", false, "robots/lrmate200ic.toml", "robots/nope.toml",
     "robots/nope.toml", "robot: robot file does not exist: "},
    {"missing", "RobotFileIsADirectory", false, "robot = \"robots/lrmate200ic.toml\"", "robot = \"robots\"",
     "robot = \"robots\"", "robot: robot file is a directory, expected a TOML file: "},
};

std::string replace_once(std::string s, const std::string& from, const std::string& to) {
  const auto at = s.find(from);
  if (at == std::string::npos) throw std::runtime_error("test text not found: " + from);
  return s.replace(at, from.size(), to);
}

// 1-based line of the first occurrence of `what` in `text`.
int line_of(const std::string& text, const std::string& what) {
  const auto at = text.find(what);
  if (at == std::string::npos) throw std::runtime_error("line text not found: " + what);
  return 1 + static_cast<int>(std::count(text.begin(), text.begin() + at, '\n'));
}

class BadScenario : public ::testing::TestWithParam<BadInput> {
 protected:
  BadScenario() : dir_("errors") {}
  // Writes the broken copy; returns the file the message must name and its expected line.
  std::pair<fs::path, int> write_case(const BadInput& b) {
    fs::create_directories(dir_ / "robots");
    std::string scen = read_text(kExamples / "example1.toml");
    std::string robot = read_text(kExamples / "robots/lrmate200ic.toml");
    std::string& edited = b.robot ? robot : scen;
    edited = replace_once(edited, b.find, b.replace);
    scenario_ = dir_ / "case.toml";
    write_text(scenario_, scen);
    write_text(dir_ / "robots/lrmate200ic.toml", robot);
    return {b.robot ? dir_ / "robots/lrmate200ic.toml" : scenario_, line_of(edited, b.line_of)};
  }
  ScratchDir dir_;
  fs::path scenario_;
};

TEST_P(BadScenario, LoaderNamesFileLineKeyAndCliExits2WithoutOutput) {
  const BadInput& b = GetParam();
  const auto [file, line] = write_case(b);
  std::string message;
  try {
    load_scenario(scenario_.string());
    FAIL() << "expected ScenarioError";
  } catch (const ScenarioError& e) {
    message = e.what();
  }
  const std::string where = file.string() + ":" + std::to_string(line) + ":";
  EXPECT_EQ(message.rfind(where, 0), 0u) << "expected it to start with " << where << "\n" << message;
  EXPECT_NE(message.find(b.message), std::string::npos) << message;
  // ENGARDE_ERRORS_TABLE=1 prints the docs/errors.md row of this case.
  if (std::getenv("ENGARDE_ERRORS_TABLE")) {
    std::string shown = message;
    for (const fs::path& p : {file, scenario_})
      for (size_t at; (at = shown.find(p.string())) != std::string::npos;)
        shown.replace(at, p.string().size(), p == scenario_ ? "case.toml" : "robots/lrmate200ic.toml");
    std::string dir = dir_.path().string() + "/";
    for (size_t at; (at = shown.find(dir)) != std::string::npos;) shown.replace(at, dir.size(), "");
    std::istringstream lines(read_text(file));
    std::string text;
    for (int i = 0; i < line; ++i) std::getline(lines, text);
    std::printf("TABLE| %s | %s: `%s` | `%s` | `%s` |\n", b.cls, b.robot ? "robot file" : "scenario",
                b.replace[0] ? text.c_str() : "(removed)", shown.c_str(), b.name);
  }

  // The CLI: exit 2, the same message, and no output folder (not even an empty one).
  const fs::path out = dir_ / "out";
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"check", scenario_.string()},
        std::vector<std::string>{"run", scenario_.string(), "--out", out.string()},
        std::vector<std::string>{"draw", scenario_.string(), "--out", out.string()}}) {
    const test::CliResult r = run_cli(args, dir_.path());
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find("error: " + message), std::string::npos) << args[0] << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << args[0] << " created " << out;
  }
}

INSTANTIATE_TEST_SUITE_P(Classes, BadScenario, ::testing::ValuesIn(kCases),
                         [](const ::testing::TestParamInfo<BadInput>& i) { return i.param.name; });

// The example itself loads, so every failure above comes from its one edit.
TEST(BadScenarioBaseline, UneditedCopyLoadsAndChecks) {
  ScratchDir dir("errors");
  fs::create_directories(dir / "robots");
  write_text(dir / "case.toml", read_text(kExamples / "example1.toml"));
  write_text(dir / "robots/lrmate200ic.toml", read_text(kExamples / "robots/lrmate200ic.toml"));
  EXPECT_NO_THROW(load_scenario((dir / "case.toml").string()));
  const test::CliResult r = run_cli({"check", (dir / "case.toml").string()}, dir.path());
  EXPECT_EQ(r.exit_code, 0) << r.err;
}

TEST(CliErrors, MissingScenarioFile) {
  ScratchDir dir("errors");
  const fs::path out = dir / "out";
  const std::string missing = (dir / "nope.toml").string();
  for (const char* cmd : {"run", "draw"}) {
    const test::CliResult r = run_cli({cmd, missing, "--out", out.string()}, dir.path());
    EXPECT_EQ(r.exit_code, 2) << r.err;
    EXPECT_NE(r.err.find("error: scenario: no such file: " + missing), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out));
  }
}

TEST(CliErrors, ScenarioIsADirectory) {
  ScratchDir dir("errors");
  const fs::path out = dir / "out";
  const fs::path folder = dir / "scenario.toml";  // a folder, whatever its name says
  fs::create_directories(folder);
  try {
    load_scenario(folder.string());
    FAIL() << "expected ScenarioError";
  } catch (const ScenarioError& e) {
    EXPECT_EQ(std::string(e.what()), "scenario: is a directory, expected a TOML file: " + folder.string());
  }
  for (const std::vector<std::string>& args :
       {std::vector<std::string>{"check", folder.string()},
        std::vector<std::string>{"run", folder.string(), "--out", out.string()},
        std::vector<std::string>{"draw", folder.string(), "--out", out.string()}}) {
    const test::CliResult r = run_cli(args, dir.path());
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.err;
    EXPECT_NE(r.err.find("error: scenario: is a directory, expected a TOML file: " + folder.string()),
              std::string::npos)
        << args[0] << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << args[0];
  }
}

TEST(CliErrors, BadOverrides) {
  ScratchDir dir("errors");
  const fs::path out = dir / "out";
  const std::string ex = (kExamples / "example1.toml").string();
  struct {
    const char* set;
    const char* message;
  } cases[] = {
      {"controller.gamma3", "error: --set controller.gamma3: expected KEY=VALUE"},
      {"controller.gamma5=1", "error: command line (--set): controller.gamma5: unknown key"},
      {"controller.gamma3=-1", "error: command line (--set): controller.gamma3: expected a number >= 0, got -1"},
      {"attack.3.from_ms=1", "error: --set attack.3.from_ms: attack.3: no such array element"},
      {"camera.noise_px.x=1", "error: --set camera.noise_px.x: camera.noise_px is not a table"},
  };
  for (const auto& c : cases) {
    const test::CliResult r = run_cli({"run", ex, "--set", c.set, "--out", out.string()}, dir.path());
    EXPECT_EQ(r.exit_code, 2) << c.set << ": " << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.set << ": " << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.set;
  }
}

// A command line the parser refuses (missing argument, unknown option) is bad input too.
TEST(CliErrors, UsageErrorsExit2) {
  ScratchDir dir("errors");
  EXPECT_EQ(run_cli({"run"}, dir.path()).exit_code, 2);
  EXPECT_EQ(run_cli({"check", (kExamples / "example1.toml").string(), "--bogus"}, dir.path()).exit_code, 2);
  EXPECT_EQ(run_cli({"frobnicate"}, dir.path()).exit_code, 2);
  EXPECT_EQ(run_cli({"--help"}, dir.path()).exit_code, 0);
}

TEST(CliErrors, BadStudyFileCreatesNoOutput) {
  ScratchDir dir("errors");
  const fs::path out = dir / "study_out";
  const std::string ex = (kExamples / "example1.toml").string();
  struct {
    const char* text;
    const char* message;
  } cases[] = {
      {"scenario = \"EX\"\n[attacks]\nkind = \"generated\"\ncount = 0\n",
       "study.toml:4: attacks.count: expected an integer in [1, 100000], got 0"},
      {"scenario = \"EX\"\n[attacks]\nkind = \"generated\"\ncuont = 3\n", "study.toml:4: attacks.cuont: unknown key"},
      {"scenario = \"nope.toml\"\n[attacks]\nkind = \"generated\"\n", "study.toml:1: scenario: scenario file does not exist"},
      {"scenario = \"EX\"\n[attacks]\nkind = \"generated\"\n[[variant]]\nname = \"v\"\nset = [\"camera.noise_px=-1\"]\n",
       "variant \"v\": command line (--set): camera.noise_px: expected a number >= 0, got -1"},
      {"scenario = \"EX\"\n[attacks\n", "study.toml:2:"},
  };
  for (const auto& c : cases) {
    std::string text = c.text;
    if (const auto at = text.find("EX"); at != std::string::npos) text.replace(at, 2, ex);
    write_text(dir / "study.toml", text);
    const test::CliResult r = run_cli({"study", (dir / "study.toml").string(), "--out", out.string()}, dir.path());
    EXPECT_EQ(r.exit_code, 2) << c.text << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
    EXPECT_FALSE(fs::exists(out)) << c.text;
  }
}

}  // namespace
}  // namespace engarde

namespace engarde {
namespace {

// Found by fuzz/scenario_fuzzer: to_toml wrote names unescaped, so a name with a quote (a
// study names its runs after its variants) gave a resolved scenario.toml that did not load.
TEST(ScenarioRoundTrip, NamesWithQuotesBackslashesAndControlCharacters) {
  std::string text = read_text(kExamples / "example1.toml");
  text = replace_once(text, "name = \"example1\"", "name = \"gamma3 = \\\"0\\\" \\\\ tab\\there\"");
  const Scenario a = load_scenario_text(text, (kExamples / "quoted.toml").string());
  EXPECT_EQ(a.name, "gamma3 = \"0\" \\ tab\there");
  const Scenario b = load_scenario_text(to_toml(a), "resolved.toml");
  EXPECT_EQ(b.name, a.name);
  EXPECT_EQ(to_toml(b), to_toml(a));
}

// Found by fuzz/scenario_fuzzer: a camera mount pitch of -82.42 deg came back from the rotation
// matrix as -82.4200000000001 and then -82.4200000000003, so to_toml was not a fixed point.
TEST(ScenarioRoundTrip, MountAnglesAreAFixedPoint) {
  std::string text = read_text(kExamples / "example1.toml");
  text = replace_once(text, "rpy_deg = [127.33, -41.42, 108.12]", "rpy_deg = [127.33, -82.42, 100.12]");
  const Scenario a = load_scenario_text(text, (kExamples / "mount.toml").string());
  const std::string once = to_toml(a);
  EXPECT_NE(once.find("rpy_deg = [127.33, -82.42, 100.12]"), std::string::npos) << once;
  EXPECT_EQ(to_toml(load_scenario_text(once, "resolved.toml")), once);
}

// Found by fuzz/scenario_fuzzer (corpus seed roll_zero_round_trip.toml): an attacker base with
// roll 0, pitch 0.8 and yaw 242 deg was written as yaw -118, and read back its roll came out as
// 4.97e-17 deg, which 12 significant digits print: to_toml was not a fixed point.
TEST(ScenarioRoundTrip, AZeroRollStaysZero) {
  std::string text = read_text(kExamples / "example1.toml");
  text = replace_once(text, "rpy_deg = [0.0, 0.0, 240.0]", "rpy_deg = [0.0, 0.8, 242.0]");
  const Scenario a = load_scenario_text(text, (kExamples / "roll.toml").string());
  const std::string once = to_toml(a);
  EXPECT_NE(once.find("rpy_deg = [0.0, 0.8, -118.0]"), std::string::npos) << once;
  const std::string twice = to_toml(load_scenario_text(once, "resolved.toml"));
  EXPECT_EQ(twice, once);
  EXPECT_EQ(twice.find("e-1"), std::string::npos) << twice;
}

}  // namespace
}  // namespace engarde
