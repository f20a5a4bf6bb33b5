// Figures (src/viz): box-plot statistics, snapshot layout, constraint margins against the
// paper's definitions, every run and study figure written and well formed, box-plot medians
// drawn where the data's medians are, and the 3-D replay's data and its error without three.js.
#include <gtest/gtest.h>

#include <limits>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <regex>
#include <sstream>
#include <unistd.h>

#include "engarde/io/scenario.hpp"
#include "engarde/viz/figures.hpp"
#include "engarde/viz/gnuplot.hpp"
#include "engarde/viz/replay_html.hpp"
#include "engarde/viz/scene_svg.hpp"

namespace engarde {
namespace {

namespace fs = std::filesystem;

std::string example(const std::string& name) { return std::string(ENGARDE_SOURCE_DIR) + "/examples/" + name; }

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int count(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + what.size())) ++n;
  return n;
}

// Tags balance (a small XML check: no attributes parsing, CDATA and comments skipped).
::testing::AssertionResult well_formed(const std::string& xml) {
  std::vector<std::string> stack;
  size_t i = 0;
  int elements = 0;
  while ((i = xml.find('<', i)) != std::string::npos) {
    if (xml.compare(i, 9, "<![CDATA[") == 0) {
      i = xml.find("]]>", i);
      if (i == std::string::npos) return ::testing::AssertionFailure() << "unclosed CDATA";
      continue;
    }
    if (xml.compare(i, 4, "<!--") == 0) {
      i = xml.find("-->", i);
      if (i == std::string::npos) return ::testing::AssertionFailure() << "unclosed comment";
      continue;
    }
    const size_t end = xml.find('>', i);
    if (end == std::string::npos) return ::testing::AssertionFailure() << "unclosed tag at " << i;
    const std::string tag = xml.substr(i + 1, end - i - 1);
    i = end + 1;
    if (tag.empty() || tag[0] == '?' || tag[0] == '!') continue;
    if (tag[0] == '/') {
      const std::string name = tag.substr(1, tag.find_first_of(" \t\n") - 1);
      if (stack.empty() || stack.back() != name)
        return ::testing::AssertionFailure() << "</" << name << "> closes <" << (stack.empty() ? "" : stack.back()) << ">";
      stack.pop_back();
      continue;
    }
    ++elements;
    if (tag.back() == '/') continue;
    stack.push_back(tag.substr(0, tag.find_first_of(" \t\n/")));
  }
  if (!stack.empty()) return ::testing::AssertionFailure() << "<" << stack.back() << "> never closed";
  if (elements < 3) return ::testing::AssertionFailure() << "only " << elements << " elements";
  return ::testing::AssertionSuccess();
}

bool is_png(const std::string& path) {
  const std::string s = slurp(path);
  return s.size() > 1000 && s.compare(0, 8, "\x89PNG\r\n\x1a\n") == 0;
}

// A run without the closed loop: the defender holds Theta_0 while the scripted attack plays,
// the camera sees what it would see, and the "estimate" is the truth offset by 10 mm.
RunResult synthetic_run(const Scenario& s, double contact_s) {
  RunResult r;
  r.referee = s.sim.referee;
  r.outcome = Outcome::kBlocked;
  r.contact_time = contact_s;
  for (int k = 0; k * 1e-3 <= contact_s + 1e-9; ++k) {
    TrajectoryRow row;
    row.t = k * 1e-3;
    row.qd = s.defender_q0;
    row.qa = s.attacker_q(row.t);
    row.ua = s.attack_qdot(row.t);
    const SwordPoints a = sword_points(s.scene.attacker, row.qa);
    row.tip = a.tip;
    row.base = a.base;
    row.has_estimate = k >= 15;
    row.qa_est = row.qa;
    row.tip_est = a.tip + Vec3(0.01, 0, 0);
    row.base_est = a.base;
    row.frame = k % 5 == 0;
    if (row.frame) {
      row.pixels = observe_attacker(s.scene, row.qd, row.qa);
      ++r.frames;
      r.frames_both_seen += row.pixels.tip_seen && row.pixels.base_seen;
    }
    row.blade_distance = 0.1;
    r.trajectory.push_back(row);
  }
  r.end_time = r.trajectory.back().t;
  return r;
}

// The folders made by fresh_dir, removed when the test program ends (set
// ENGARDE_KEEP_TEST_FILES=1 to keep them and look at the figures).
struct MadeDirs {
  std::vector<fs::path> dirs;
  ~MadeDirs() {
    if (std::getenv("ENGARDE_KEEP_TEST_FILES")) return;
    std::error_code ec;
    for (const fs::path& d : dirs) fs::remove_all(d, ec);
  }
};
MadeDirs made_dirs;

fs::path fresh_dir(const std::string& name) {
  // Per process: ctest runs tests in parallel, and other builds may run them at the same time.
  const fs::path d = fs::temp_directory_path() / ("engarde_figures_test_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  made_dirs.dirs.push_back(d);
  return d;
}

TEST(BoxStats, QuartilesWhiskersAndOutliers) {
  const plot::BoxStats b = plot::box_stats({9, 1, 2, 3, 4, 5, 6, 7, 8, 100});
  EXPECT_EQ(b.n, 10);
  EXPECT_DOUBLE_EQ(b.median, 5.5);
  EXPECT_DOUBLE_EQ(b.q1, 3.25);
  EXPECT_DOUBLE_EQ(b.q3, 7.75);
  ASSERT_EQ(b.outliers.size(), 1u);
  EXPECT_DOUBLE_EQ(b.outliers[0], 100);
  EXPECT_DOUBLE_EQ(b.whisker_low, 1);
  EXPECT_DOUBLE_EQ(b.whisker_high, 9);
  EXPECT_EQ(plot::box_stats({}).n, 0);
}

TEST(Quote, EscapesQuotesAndBackslashes) {
  EXPECT_EQ(plot::quote("a \"b\" \\ c"), "\"a \\\"b\\\" \\\\ c\"");
}

// One formatter for every figure's numbers: significant digits, and gnuplot's missing value
// for what is not finite.
TEST(Number, SignificantDigitsAndNaNForTheMissing) {
  EXPECT_EQ(plot::number(15.0), "15");
  EXPECT_EQ(plot::number(0.123456789), "0.123457");
  EXPECT_EQ(plot::number(1234.5678, 4), "1235");
  EXPECT_EQ(plot::number(std::numeric_limits<double>::quiet_NaN()), "NaN");
  EXPECT_EQ(plot::number(std::numeric_limits<double>::infinity()), "NaN");
}

TEST(SnapshotTimes, FiveInstantsFromStartToContact) {
  const Scenario s = load_scenario(example("example1.toml"));
  const RunResult r = synthetic_run(s, 0.145);
  const std::vector<double> t = snapshot_times(r);
  ASSERT_EQ(t.size(), 5u);
  EXPECT_DOUBLE_EQ(t.front(), 0.0);
  EXPECT_NEAR(t.back(), 0.145, 1e-9);
  for (int i = 1; i < 5; ++i) EXPECT_NEAR(t[i] - t[i - 1], 0.145 / 4, 0.0011);
}

// Under physics the run goes on after the blades meet, and what decides it comes after the
// meeting: the snapshots run to the hit, or to the run's end when it was blocked.
TEST(SnapshotTimes, UnderPhysicsTheyRunPastTheMeetingToTheHitOrTheEnd) {
  Scenario s = load_scenario(example("example1.toml"));
  s.sim.referee = Referee::kPhysics;
  RunResult r = synthetic_run(s, 0.300);  // a trajectory to 300 ms
  r.contact_time = 0.145;
  EXPECT_NEAR(snapshot_times(r).back(), 0.300, 1e-9);  // blocked: to the end
  r.outcome = Outcome::kHit;
  r.hit_time = 0.250;
  EXPECT_NEAR(snapshot_times(r).back(), 0.250, 1e-9);  // hit after the meeting: to the hit
  // Where the blades met first and last are the third and fourth panels.
  r.first_touch = BladeTouch{0.145, 0.2, 0.7};
  r.last_touch = BladeTouch{0.190, 0.1, 0.6};
  std::vector<double> t = snapshot_times(r);
  ASSERT_EQ(t.size(), 5u);
  EXPECT_NEAR(t[0], 0.0, 1e-9);
  EXPECT_NEAR(t[2], 0.145, 1e-9);
  EXPECT_NEAR(t[3], 0.190, 1e-9);
  EXPECT_NEAR(t[4], 0.250, 1e-9);
  EXPECT_LT(t[1], t[2]);
  r.last_touch = r.first_touch;  // one touch: the fourth panel half-way to the hit
  EXPECT_NEAR(snapshot_times(r)[3], 0.5 * (0.145 + 0.250), 1.1e-3);
  r.referee = Referee::kTouch;
  r.hit_time.reset();
  r.outcome = Outcome::kBlocked;
  EXPECT_NEAR(snapshot_times(r).back(), 0.145, 1e-9);  // touch: the meeting ended the attack
  t = snapshot_times(r);
  for (int i = 1; i < 5; ++i) EXPECT_NEAR(t[i] - t[i - 1], 0.145 / 4, 0.0011);  // evenly
}

TEST(SceneSvg, OnePanelPerSnapshotAndView) {
  const Scenario s = load_scenario(example("example1.toml"));
  std::vector<SceneSnapshot> snaps(5, {s.defender_q0, s.attacker_q0, "t = 0 ms"});
  snaps[2].has_estimate = true;
  const std::string svg = scene_svg(s, snaps, "title <a&b>");
  EXPECT_TRUE(well_formed(svg));
  EXPECT_EQ(count(svg, "class='panel'"), 10);
  EXPECT_EQ(count(svg, "data-row='0'"), 5);
  EXPECT_EQ(count(svg, "data-row='1'"), 5);
  // The estimate is drawn dashed in both views of its column only.
  EXPECT_EQ(count(svg, "stroke-dasharray"), 2);
  EXPECT_EQ(count(svg, "200 mm"), 2);
}

// Every line of the camera's view cone lies inside its panel (nothing of it clipped), and the
// canvas is as wide as its columns.
TEST(SceneSvg, ViewConeIsInsideItsPanelAndTheCanvasFitsTheColumns) {
  const Scenario s = load_scenario(example("example1.toml"));
  for (int cols : {1, 5}) {
    std::vector<SceneSnapshot> snaps(cols, {s.defender_q0, s.attacker_q0, "t = 0 ms"});
    const std::string svg = scene_svg(s, snaps, "cone");
    const std::regex view_box("viewBox='0 0 ([0-9.]+) ([0-9.]+)'");
    std::smatch m;
    ASSERT_TRUE(std::regex_search(svg, m, view_box));
    const double W = std::stod(m[1]), panel = W / cols;
    EXPECT_TRUE(panel == 360 || panel == 480) << "canvas " << W << " px for " << cols << " columns";
    // Panels: the frame rectangles, in order row 0 col 0.., row 1 col 0..
    const std::regex frame("<rect x='([0-9.]+)' y='([0-9.]+)' width='([0-9.]+)' height='([0-9.]+)' fill='none'");
    std::vector<Eigen::AlignedBox2d> panels;
    for (auto it = std::sregex_iterator(svg.begin(), svg.end(), frame); it != std::sregex_iterator(); ++it)
      panels.emplace_back(Vec2(std::stod((*it)[1]), std::stod((*it)[2])),
                          Vec2(std::stod((*it)[1]) + std::stod((*it)[3]), std::stod((*it)[2]) + std::stod((*it)[4])));
    ASSERT_EQ(panels.size(), 2u * cols);
    const std::regex line("<line x1='([-0-9.e]+)' y1='([-0-9.e]+)' x2='([-0-9.e]+)' y2='([-0-9.e]+)'[^>]*class='cone'");
    int cone = 0;
    for (auto it = std::sregex_iterator(svg.begin(), svg.end(), line); it != std::sregex_iterator(); ++it, ++cone) {
      const Vec2 a(std::stod((*it)[1]), std::stod((*it)[2])), b(std::stod((*it)[3]), std::stod((*it)[4]));
      const Eigen::AlignedBox2d& p = panels[cone / 8];  // 8 cone lines per panel
      EXPECT_TRUE(p.contains(a) && p.contains(b)) << "cone line " << cone << " leaves its panel: (" << a.transpose()
                                                   << ") - (" << b.transpose() << ")";
    }
    EXPECT_EQ(cone, 16 * cols);
  }
}

// The cone reaches beyond the attacker's sword, which the camera sees at Theta_0 (tip and
// base), so both are drawn inside it; `draw` writes the PNG beside the SVG.
TEST(SceneSvg, ViewConeReachesBeyondTheAttackerSword) {
  const Scenario s = load_scenario(example("example1.toml"));
  ArmFrames df;
  forward_kinematics(s.scene.defender, s.defender_q0, &df);
  const SwordInCamera sc = attacker_sword_in_camera(s.scene, df, [&] {
    ArmFrames af;
    forward_kinematics(s.scene.attacker, s.attacker_q0, &af);
    return af;
  }());
  const SwordPixels px = observe_attacker(s.scene, s.defender_q0, s.attacker_q0);
  EXPECT_TRUE(px.tip_seen && px.base_seen) << "example1's Theta_0 has the whole sword in view";
  const double depth = view_cone_depth(s, {s.defender_q0, s.attacker_q0, ""});
  EXPECT_GT(sc.base.z(), 1.5) << "the old fixed 1.5 m cone stopped short of the base";
  EXPECT_NEAR(depth, std::max(sc.tip.z(), sc.base.z()) + kViewConeMargin_m, 1e-9);
  // Skipped only when rsvg-convert is genuinely missing; any other FigureError (a failed write,
  // a failed conversion) escapes and fails the test. (Seen failing with svg_to_png's command
  // given a bad option: it used to be a skip.)
  if (std::system("command -v rsvg-convert > /dev/null 2>&1") != 0)
    GTEST_SKIP() << "rsvg-convert not installed (apt-get install librsvg2-bin)";
  const fs::path dir = fresh_dir("draw");
  const std::vector<std::string> files = write_scene_svg(s, (dir / "scene.svg").string());
  ASSERT_EQ(files.size(), 2u);
  EXPECT_TRUE(well_formed(slurp(files[0])));
  EXPECT_EQ(files[1], (dir / "scene.png").string());
  EXPECT_TRUE(is_png(files[1]));
}

// A scene that cannot be written (its directory does not exist) is an error, not a skip.
TEST(SceneSvg, AFailedWriteIsAnError) {
  const Scenario s = load_scenario(example("example1.toml"));
  const fs::path missing = fresh_dir("draw_missing") / "no" / "such" / "dir" / "scene.svg";
  EXPECT_ANY_THROW(write_scene_svg(s, missing.string()));
}

TEST(ConstraintMargins, MatchThePaperDefinitions) {
  const Scenario s = load_scenario(example("example1.toml"));
  const Vec6 qa = s.attacker_q(0.05);
  const ConstraintMargins m = constraint_margins(s, s.defender_q0, qa);
  // h_bp(p) = x_d^T (p - G_d p_b), in mm, computed here from the sword frame's columns.
  const Pose Gd = sword_frame(s.scene.defender, s.defender_q0);
  const Vec3 xd = Gd.linear().col(0), yd = Gd.linear().col(1), zd = Gd.linear().col(2), od = Gd.translation();
  const SwordPoints a = sword_points(s.scene.attacker, qa);
  EXPECT_NEAR(m.plane_tip, 1e3 * xd.dot(a.tip - od), 1e-9);
  EXPECT_NEAR(m.plane_base, 1e3 * xd.dot(a.base - od), 1e-9);
  ASSERT_EQ(m.plane_target.size(), s.scene.targets.size());
  for (size_t i = 0; i < s.scene.targets.size(); ++i)
    EXPECT_NEAR(m.plane_target[i], -1e3 * xd.dot(s.scene.targets[i] - od), 1e-9);
  const double y = 1e3 * yd.dot(a.tip - od), z = 1e3 * zd.dot(a.tip - od);
  EXPECT_NEAR(m.box_y_tip, std::min(y - 1e3 * s.controller.b_min.x(), 1e3 * s.controller.b_max.x() - y), 1e-9);
  EXPECT_NEAR(m.box_z_tip, std::min(z - 1e3 * s.controller.b_min.y(), 1e3 * s.controller.b_max.y() - z), 1e-9);
  // The scenario is valid, so the blocking plane separates sword and targets at the start.
  const ConstraintMargins m0 = constraint_margins(s, s.defender_q0, s.attacker_q0);
  EXPECT_GE(m0.plane_tip, 0);
  EXPECT_GE(m0.plane_base, 0);
  for (double v : m0.plane_target) EXPECT_GE(v, 0);
}

TEST(ScenarioValue, ReadsResolvedKeys) {
  const Scenario s = load_scenario(example("example2.toml"), {{"controller.gamma3", "0.0001"}});
  EXPECT_EQ(scenario_value(s, "controller.gamma3"), "0.0001");
  EXPECT_EQ(scenario_value(s, "no.such.key"), "?");
}

TEST(RunFigures, EveryFigureIsWrittenAndWellFormed) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed (apt-get install gnuplot-nox)";
  const Scenario s = load_scenario(example("example1.toml"));
  const RunResult r = synthetic_run(s, 0.145);
  const fs::path dir = fresh_dir("run");
  const std::vector<std::string> files = write_run_figures(s, r, dir.string());
  EXPECT_EQ(files.size(), 12u);
  for (const char* name : {"snapshots", "camera_view", "estimate", "joints", "commands", "margins"}) {
    const std::string svg = (dir / (std::string(name) + ".svg")).string();
    ASSERT_TRUE(fs::exists(svg)) << svg;
    EXPECT_TRUE(well_formed(slurp(svg))) << svg;
    EXPECT_TRUE(is_png((dir / (std::string(name) + ".png")).string())) << name;
  }
  // Snapshots: five columns captioned with the snapshot instants.
  const std::string snaps = slurp((dir / "snapshots.svg").string());
  EXPECT_EQ(count(snaps, "class='panel'"), 10);
  for (double t : snapshot_times(r)) {
    std::ostringstream caption;
    caption << ">t = " << std::round(t * 1e4) / 10.0 << " ms<";
    EXPECT_EQ(count(snaps, caption.str()), 1) << caption.str();
  }
  // Camera view: one tip point per frame in which the tip was seen, and the title names the scenario.
  int tip_seen = 0;
  for (const auto& row : r.trajectory) tip_seen += row.frame && row.pixels.tip_seen;
  ASSERT_GT(tip_seen, 5);
  const std::string gp = slurp((dir / "src" / "camera_view.gp").string());
  const std::string head = "$tip0 << EOD\n";
  const size_t a = gp.find(head);
  ASSERT_NE(a, std::string::npos);
  const size_t first = a + head.size(), b = gp.find("EOD\n", first);
  EXPECT_EQ(count(gp.substr(first, b - first), "\n"), tip_seen);
  EXPECT_NE(slurp((dir / "camera_view.svg").string()).find("Camera view over time: example1"), std::string::npos);
  // The image frame is drawn with square pixels, and its key is below the plot, not inside it.
  EXPECT_EQ(count(gp, "set size ratio -1\n"), 1);
  EXPECT_EQ(count(gp, "set key inside top left"), 0);
  // The estimate figure reports the 10 mm tip offset of the synthetic estimate.
  EXPECT_NE(slurp((dir / "estimate.svg").string()).find("tip error 10 mm"), std::string::npos);
  // Its key names the projections on the blocking plane, and its ranges hold the defender's
  // sword (0..L along z_d).
  const std::string est = slurp((dir / "src" / "estimate.gp").string());
  EXPECT_EQ(count(est, "title 'true, projected on x_d = 0'"), 2) << "two panels";
  EXPECT_EQ(count(est, "title 'estimate, projected on x_d = 0'"), 2);
  const std::regex zrange(R"(set zrange \[([-0-9.e]+):([-0-9.e]+)\])");
  int ranges = 0;
  for (auto it = std::sregex_iterator(est.begin(), est.end(), zrange); it != std::sregex_iterator(); ++it, ++ranges) {
    EXPECT_LT(std::stod((*it)[1]), 0.0);
    EXPECT_GT(std::stod((*it)[2]), 1e3 * s.scene.defender.model.sword_length);
  }
  EXPECT_EQ(ranges, 2);
  // No key is opaque over the time series; each is placed at a screen position outside the plots.
  for (const char* name : {"joints", "commands", "margins"}) {
    const std::string ts = slurp((dir / "src" / (std::string(name) + ".gp")).string());
    EXPECT_EQ(count(ts, " opaque"), 0) << name;
    EXPECT_GT(count(ts, "set key at screen"), 0) << name;
    EXPECT_EQ(count(ts, "set key top"), 0) << name;
  }
}

// A physics run gets the servo figure too: one point per recorded step, in a datablock per joint
// that set the scale (and one for the steps not scaled down), each named with its count in the
// key; a run without servo records (touch) gets none.
TEST(RunFigures, APhysicsRunAlsoDrawsTheServosScale) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const Scenario s = load_scenario(example("example1.toml"), {{"sim.referee", "\"physics\""}});
  RunResult r = synthetic_run(s, 0.145);
  for (int k = 0; k < 30; ++k) {
    r.servo_scales.push_back(k < 20 ? ServoScale{0.05 + 0.001 * k, 4} : ServoScale{1.0, -1});
    r.servo_times.push_back(0.02 + 1e-3 * k);
  }
  const fs::path dir = fresh_dir("run_servo");
  const std::vector<std::string> files = write_run_figures(s, r, dir.string());
  EXPECT_EQ(files.size(), 14u);
  const std::string svg = (dir / "servo.svg").string();
  ASSERT_TRUE(fs::exists(svg));
  EXPECT_TRUE(well_formed(slurp(svg)));
  EXPECT_TRUE(is_png((dir / "servo.png").string()));
  EXPECT_NE(slurp(svg).find("joint 5's torque set it (20 steps)"), std::string::npos);
  EXPECT_NE(slurp(svg).find("not scaled down (10 steps)"), std::string::npos);
  const std::string gp = slurp((dir / "src" / "servo.gp").string());
  const std::string head = "$s5 << EOD\n";  // joint 5's steps (ServoScale::joint 4)
  const size_t a = gp.find(head);
  ASSERT_NE(a, std::string::npos);
  const size_t first = a + head.size(), b = gp.find("EOD\n", first);
  EXPECT_EQ(count(gp.substr(first, b - first), "\n"), 20);
  r.servo_scales.clear();
  r.servo_times.clear();
  const fs::path none = fresh_dir("run_no_servo");
  EXPECT_EQ(write_run_figures(s, r, none.string()).size(), 12u);
  EXPECT_FALSE(fs::exists(none / "servo.svg"));
}

// An oracle or static defender estimates nothing: every figure is still drawn, and the
// estimation panel says why it is empty (gnuplot refuses a plot of undefined points).
TEST(RunFigures, RunWithoutEstimateStillDrawsEveryFigure) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const Scenario s = load_scenario(example("example1.toml"), {{"defender.mode", "\"oracle\""}});
  RunResult r = synthetic_run(s, 0.145);
  for (auto& row : r.trajectory) row.has_estimate = false;
  const fs::path dir = fresh_dir("noestimate");
  EXPECT_EQ(write_run_figures(s, r, dir.string()).size(), 12u);
  const std::string margins = slurp((dir / "margins.svg").string());
  EXPECT_TRUE(well_formed(margins));
  EXPECT_NE(margins.find("no estimate"), std::string::npos);
}

TEST(RunFigures, ComparisonDrawsBothRunsSideBySide) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const Scenario s = load_scenario(example("example2.toml"));
  const RunResult r1 = synthetic_run(s, 0.16), r2 = synthetic_run(s, 0.1);
  const fs::path dir = fresh_dir("compare");
  write_comparison_figures({{"gamma3 = 1e-4", &s, &r1}, {"gamma3 = 0", &s, &r2}}, dir.string());
  const std::string svg = slurp((dir / "camera_compare.svg").string());
  EXPECT_TRUE(well_formed(svg));
  EXPECT_NE(svg.find("gamma3 = 1e-4: both ends seen"), std::string::npos);
  EXPECT_NE(svg.find("gamma3 = 0: both ends seen"), std::string::npos);
  EXPECT_TRUE(is_png((dir / "estimate_compare.png").string()));
}

// Screen y of value v on the first panel's y axis, from two of gnuplot's tick marks.
struct Axis {
  double v0 = 0, y0 = 0, v1 = 0, y1 = 0;
  double y(double v) const { return y0 + (v - v0) * (y1 - y0) / (v1 - v0); }
};

// A study of Example 1's scene with the given variants, for drawing made-up records.
StudySpec figure_study(const std::string& name, const std::vector<std::string>& variants) {
  StudySpec spec;
  spec.name = name;
  spec.scenario = example("example1.toml");
  for (const std::string& v : variants) spec.variants.push_back({v, {}});
  return spec;
}

// The perturbed replays' figure (sim.replay_samples): drawn, well formed and titled, when some
// run was replayed; not drawn (the study's ten files) when none was.
TEST(StudyFigures, ThePerturbedReplaysAreDrawnOnlyWhenRunsWereReplayed) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const StudySpec spec = figure_study("replayed", {"rhe", "blind"});
  std::vector<RunRecord> records(6);
  for (int i = 0; i < 6; ++i) {
    records[i].index = i;
    records[i].variant = i % 2;
    RunMetrics& m = records[i].metrics;
    m.outcome = i < 4 ? Outcome::kBlocked : Outcome::kHit;
    m.replays_computed = m.replays_reproduced = true;
    m.replays_samples = 40;
    m.replays_blocked = 8 * i;
  }
  // The offset effect of ten more of rhe's blocked runs, over two stretches.
  for (int i = 0; i < 10; ++i) {
    RunRecord r = records[0];
    r.index = 6 + i;
    r.metrics.replays_segment_ms = 35.0;
    r.metrics.replays_faster = {Vec6::Constant(0.1 * (i % 3)), Vec6::Constant(-0.05)};
    records.push_back(r);
  }
  const fs::path dir = fresh_dir("replayed");
  const std::vector<std::string> files = write_study_figures(spec, records, dir.string());
  EXPECT_EQ(files.size(), 16u);  // with the outcomes grid of its two variants
  // Both figures drawn, as PNG and well-formed SVG; the SVG's text.
  auto drawn = [&](const char* name) {
    EXPECT_TRUE(is_png((dir / (std::string(name) + ".png")).string())) << name;
    const std::string svg = slurp((dir / (std::string(name) + ".svg")).string());
    EXPECT_TRUE(well_formed(svg)) << name;
    return svg;
  };
  // Which way the blocking replays moved: a row for rhe alone, its misses' panel empty.
  const std::string offsets = drawn("replay_offsets");
  EXPECT_NE(offsets.find("rhe: runs that blocked, 10 compared"), std::string::npos);
  EXPECT_NE(offsets.find("rhe: runs that did not (fewer than 10 runs compared)"), std::string::npos);
  EXPECT_EQ(offsets.find("blind: runs"), std::string::npos);
  const std::string svg = drawn("replays");
  EXPECT_NE(svg.find("Perturbed replays: replayed"), std::string::npos);
  EXPECT_NE(svg.find("runs that did not"), std::string::npos);
  for (RunRecord& r : records) r.metrics.replays_computed = false;
  const fs::path plain = fresh_dir("not_replayed");
  EXPECT_EQ(write_study_figures(spec, records, plain.string()).size(), 12u);
  EXPECT_FALSE(fs::exists(plain / "replays.svg"));
  EXPECT_FALSE(fs::exists(plain / "replay_offsets.svg"));
}

// figures/outcomes: a cell per attack and variant, the attacks ordered by how many variants block
// them (fewest first), each cell's code the run's outcome; not drawn for one variant.
TEST(StudyFigures, TheOutcomesGridHasACellPerAttackAndVariantHardestAttacksFirst) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const StudySpec spec = figure_study("grid", {"rhe", "oracle"});
  // attack 0: both block; attack 1: neither, rhe met the blade; attack 2: oracle only, rhe failed.
  std::vector<RunRecord> records;
  const int outcome[3][2] = {{4, 4}, {3, 2}, {1, 4}};
  for (int a = 0; a < 3; ++a)
    for (int v = 0; v < 2; ++v) {
      RunRecord r;
      r.index = static_cast<int>(records.size());
      r.attack = a;
      r.variant = v;
      r.metrics.outcome = outcome[a][v] == 4 ? Outcome::kBlocked : Outcome::kHit;
      if (outcome[a][v] == 3) r.metrics.contact_time_ms = 120.0;
      if (outcome[a][v] == 1) r.error = "the run failed";
      records.push_back(r);
    }
  const fs::path dir = fresh_dir("study_outcomes");
  EXPECT_EQ(write_study_figures(spec, records, dir.string()).size(), 12u);
  EXPECT_TRUE(is_png((dir / "outcomes.png").string()));
  const std::string svg = slurp((dir / "outcomes.svg").string());
  EXPECT_TRUE(well_formed(svg));
  EXPECT_NE(svg.find("Outcome per attack and variant: grid (3 attacks, 1 blocked by none of the 2 that are not a "
                     "baseline)"),
            std::string::npos);
  EXPECT_NE(svg.find("hit after the blades met"), std::string::npos);
  // The data: column 1 attack 1 (blocked by none), column 2 attack 2 (by one), column 3 attack 0;
  // rhe's row at y 2, the oracle's at y 1.
  const std::string gp = slurp((dir / "src" / "outcomes.gp").string());
  for (const char* cell : {"\n1 2 3\n", "\n1 1 2\n", "\n2 2 1\n", "\n2 1 4\n", "\n3 2 4\n", "\n3 1 4\n"})
    EXPECT_NE(gp.find(cell), std::string::npos) << cell << gp.substr(0, 400);
  // One attack: its column drawn (gnuplot's image needs two; the second lies outside the range).
  const std::vector<RunRecord> first(records.begin(), records.begin() + 2);
  const fs::path one_attack = fresh_dir("study_outcomes_one_attack");
  write_study_figures(spec, first, one_attack.string());
  const std::string gp1 = slurp((one_attack / "src" / "outcomes.gp").string());
  EXPECT_NE(gp1.find("1 2 4\n1 1 4\n2 2 4\n2 1 4\n"), std::string::npos) << gp1.substr(0, 300);
  EXPECT_NE(gp1.find("set xrange [0.5:1.5]"), std::string::npos);
  EXPECT_TRUE(is_png((one_attack / "outcomes.png").string()));
  const StudySpec one = figure_study("one", {"rhe"});
  std::vector<RunRecord> rhe_only;
  for (const RunRecord& r : records)
    if (r.variant == 0) rhe_only.push_back(r);
  const fs::path single = fresh_dir("study_outcomes_one");
  EXPECT_EQ(write_study_figures(one, rhe_only, single.string()).size(), 10u);
  EXPECT_FALSE(fs::exists(single / "outcomes.svg"));
}

TEST(StudyFigures, BoxPlotMediansSitAtTheDataMedians) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const StudySpec spec = figure_study("synthetic", {"only"});
  std::vector<RunRecord> records(4);
  for (int i = 0; i < 4; ++i) {
    records[i].index = i;
    RunMetrics& m = records[i].metrics;
    m.outcome = i < 3 ? Outcome::kBlocked : Outcome::kHit;
    if (i < 3) m.contact_time_ms = 140 + 10 * i;
    // Joint j's samples over all runs: j+1 .. j+12 (median j + 6.5).
    for (int j = 0; j < 5; ++j)
      for (int k = 0; k < 3; ++k) m.joint_error_samples_deg[j].push_back(j + 1 + 3 * i + k);
    for (int k = 0; k < 3; ++k) {
      m.tip_error_samples_mm.push_back(10 + k);
      m.base_error_samples_mm.push_back(20 + k);
      m.cycle_samples_ms.push_back(1 + k);
      m.rhe_samples_ms.push_back(0.5);
      m.rhc_samples_ms.push_back(0.5 + k);
    }
  }
  const fs::path dir = fresh_dir("study");
  const std::vector<std::string> files = write_study_figures(spec, records, dir.string());
  EXPECT_EQ(files.size(), 10u);
  for (const auto& f : files) {
    ASSERT_TRUE(fs::exists(f)) << f;
    if (f.ends_with(".svg")) {
      EXPECT_TRUE(well_formed(slurp(f))) << f;
    } else {
      EXPECT_TRUE(is_png(f)) << f;
    }
  }
  const std::string svg = slurp((dir / "error_boxes.svg").string());
  // Left-hand y tick marks (x < half the 1400 px width) with their labels.
  const std::regex tick(R"re(d='M([0-9.]+),([0-9.]+) L[0-9.]+,[0-9.]+ M[0-9.]+,[0-9.]+ L[0-9.]+,[0-9.]+\s*'/>\s*<g transform="translate\(([0-9.]+),[0-9.]+\)"[^>]*>\s*<text>\s*([-0-9.]+)</text>)re");
  std::vector<std::pair<double, double>> ticks;  // (value, screen y)
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), tick); it != std::sregex_iterator(); ++it)
    if (std::stod((*it)[3]) < 700 && std::stod((*it)[1]) < 700) ticks.push_back({std::stod((*it)[4]), std::stod((*it)[2])});
  // Keep the y axis: the ticks whose screen y differ (x-axis ticks share one y).
  std::vector<std::pair<double, double>> yticks;
  for (const auto& t : ticks) {
    int same = 0;
    for (const auto& u : ticks) same += std::abs(u.second - t.second) < 0.01;
    if (same == 1) yticks.push_back(t);
  }
  ASSERT_GE(yticks.size(), 2u) << "no y-axis ticks found in error_boxes.svg";
  const Axis axis{yticks.front().first, yticks.front().second, yticks.back().first, yticks.back().second};
  // Median bars: the only paths in the median colour; the five left-most are joints 1-5.
  const std::regex median(R"re(stroke='rgb\(\s*17,\s*17,\s*17\)'\s+d='M([0-9.]+),([0-9.]+) L)re");
  std::vector<std::pair<double, double>> medians;  // (x, y)
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), median); it != std::sregex_iterator(); ++it)
    medians.push_back({std::stod((*it)[1]), std::stod((*it)[2])});
  ASSERT_EQ(medians.size(), 7u) << "5 joints + tip + base";
  std::sort(medians.begin(), medians.end());
  for (int j = 0; j < 5; ++j)
    EXPECT_NEAR(medians[j].second, axis.y(j + 6.5), 1.0) << "joint " << j + 1 << " median bar";
  // And the block rate names its counts.
  EXPECT_NE(slurp((dir / "block_rate.svg").string()).find("3 of 4"), std::string::npos);
}

// A study whose variants ran no estimator (the oracle) and no controller (the static defender)
// has no estimation errors and no solve times: every figure is still drawn, those two panels
// saying why they are empty (gnuplot refused a plot of no points, and no figure was written).
TEST(StudyFigures, AStudyWithoutEstimatesDrawsEveryFigureAndSaysWhy) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const StudySpec spec = figure_study("no estimates", {"oracle", "static"});
  std::vector<RunRecord> records(4);
  for (int i = 0; i < 4; ++i) {
    records[i].index = i;
    records[i].variant = i % 2;
    records[i].metrics.outcome = i == 0 ? Outcome::kBlocked : Outcome::kHit;
    if (i == 0) records[i].metrics.contact_time_ms = 150;
  }
  const fs::path dir = fresh_dir("study_empty");
  std::vector<std::string> files;
  ASSERT_NO_THROW(files = write_study_figures(spec, records, dir.string()));
  EXPECT_EQ(files.size(), 12u);  // the five figures and the outcomes grid of its two variants
  for (const auto& f : files) {
    ASSERT_TRUE(fs::exists(f)) << f;
    if (f.ends_with(".svg")) {
      EXPECT_TRUE(well_formed(slurp(f))) << f;
    }
  }
  EXPECT_NE(slurp((dir / "error_boxes.svg").string()).find("no variant ran an estimator"), std::string::npos);
  EXPECT_NE(slurp((dir / "solve_time.svg").string()).find("no variant ran the estimator or the controller"),
            std::string::npos);
  EXPECT_NE(slurp((dir / "meetings.svg").string()).find("the blades met in no run"), std::string::npos);
}

// figures/meetings: one point per run whose blades met (blocked or hit after the meeting), none
// for a run that never met; the legend counts them per variant and outcome.
TEST(StudyFigures, MeetingsPlotEveryRunWhoseBladesMet) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const StudySpec spec = figure_study("meetings", {"seer"});
  std::vector<RunRecord> records(4);
  const Outcome outcomes[4] = {Outcome::kBlocked, Outcome::kBlocked, Outcome::kHit, Outcome::kHit};
  for (int i = 0; i < 4; ++i) {
    records[i].index = i;
    RunMetrics& m = records[i].metrics;
    m.outcome = outcomes[i];
    m.undefended_hit_time_ms = 250.0;
    if (i < 3) m.first_touch = TouchPoint{150.0 + 10 * i, 200.0, 700.0 + 50 * i};
  }
  const fs::path dir = fresh_dir("study_meetings");
  write_study_figures(spec, records, dir.string());
  const std::string svg = slurp((dir / "meetings.svg").string());
  EXPECT_TRUE(well_formed(svg));
  EXPECT_NE(svg.find("seer: blocked, 2"), std::string::npos) << svg.substr(0, 2000);
  EXPECT_NE(svg.find("seer: hit, 1"), std::string::npos);
  EXPECT_EQ(svg.find("the blades met in no run"), std::string::npos);
}

// figures/contact_time: the contacts of the blocked runs, the undefended hits, and the physical
// limit's earliest block when the runs have one (not when none has).
TEST(StudyFigures, ContactTimeDrawsThePhysicalLimitAndTheOneCommandMeetingWhenTheRunsHaveThem) {
  if (!plot::gnuplot_available()) GTEST_SKIP() << "gnuplot not installed";
  const StudySpec spec = figure_study("contacts", {"seer"});
  for (bool with_limit : {true, false}) {
    std::vector<RunRecord> records(3);
    for (int i = 0; i < 3; ++i) {
      records[i].index = i;
      RunMetrics& m = records[i].metrics;
      m.outcome = Outcome::kBlocked;
      m.contact_time_ms = 150.0 + 10 * i;
      m.undefended_hit_time_ms = 250.0;
      if (with_limit) m.limit_earliest_block_ms = 70.0 + i;
      if (with_limit) m.reached_meet_ms = 110.0 + i;  // the one-command search's meeting
    }
    const fs::path dir = fresh_dir(with_limit ? "study_limit" : "study_no_limit");
    write_study_figures(spec, records, dir.string());
    const std::string svg = slurp((dir / "contact_time.svg").string());
    EXPECT_TRUE(well_formed(svg));
    EXPECT_NE(svg.find("seer: 3 blocked"), std::string::npos);
    EXPECT_NE(svg.find("would hit an undefended target"), std::string::npos);
    EXPECT_EQ(svg.find("(physical limit)") != std::string::npos, with_limit) << (with_limit ? "with" : "without");
    EXPECT_EQ(svg.find("one constant command met it") != std::string::npos, with_limit);
  }
}

TEST(Replay, JsonHasEveryFrameAndTheOutcome) {
  const Scenario s = load_scenario(example("example1.toml"));
  const RunResult r = synthetic_run(s, 0.145);
  const std::string json = replay_json(s, r, 50);
  EXPECT_EQ(count(json, "\"t\":"), 50) << "146 steps subsampled to at most 50 (stride 3) plus the last";
  EXPECT_NE(json.find("\"outcome\":\"blocked\""), std::string::npos);
  EXPECT_EQ(json.find("</"), std::string::npos);
}

TEST(Replay, SaysHowToGetThreeJsWhenItIsMissing) {
  const Scenario s = load_scenario(example("example1.toml"));
  const RunResult r = synthetic_run(s, 0.145);
  const fs::path empty = fresh_dir("noweb");
  setenv("ENGARDE_WEB_DIR", empty.c_str(), 1);
  try {
    replay_html(s, r);
    ADD_FAILURE() << "replay_html did not throw without a template and three.js";
  } catch (const plot::FigureError& e) {
    EXPECT_NE(std::string(e.what()).find("scripts/setup.sh"), std::string::npos) << e.what();
  }
  unsetenv("ENGARDE_WEB_DIR");
}

TEST(Replay, InlinesThreeJsWhenInstalled) {
  if (!fs::exists(web_dir() + "/node_modules/three/build/three.module.js"))
    GTEST_SKIP() << "three.js not installed (scripts/setup-web.sh)";
  const Scenario s = load_scenario(example("example1.toml"));
  const std::string html = replay_html(s, synthetic_run(s, 0.145));
  EXPECT_GT(html.size(), 1000000u);
  EXPECT_EQ(html.find("@THREE_"), std::string::npos);
  EXPECT_EQ(html.find("@ENGARDE_"), std::string::npos);
  EXPECT_EQ(html.find("<script src="), std::string::npos) << "nothing may load from elsewhere";
  EXPECT_EQ(count(html, "<script"), count(html, "</script>"));
}

}  // namespace
}  // namespace engarde
