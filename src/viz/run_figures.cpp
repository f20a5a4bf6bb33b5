// The figures of one run (and of runs side by side): snapshots, camera view, estimate against
// truth, time series. Line drawings of the arms are SVG written directly (scene_svg.cpp); every
// plot is a gnuplot script (gnuplot.hpp), one family a file (run_figures_detail.hpp).
// docs/figures.md describes each figure.
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <toml++/toml.h>

#include "engarde/viz/figures.hpp"
#include "engarde/viz/gnuplot.hpp"
#include "engarde/viz/scene_svg.hpp"
#include "run_figures_detail.hpp"

namespace engarde {

namespace run_figures_detail {

double attack_end(const RunResult& r) {
  // Under physics the run goes on after the blades meet: what follows the meeting (the slide,
  // the push off the line) is what decided the run, so the pictures run to the hit or the end.
  if (r.hit_time) return *r.hit_time;
  if (r.contact_time && r.referee == Referee::kTouch) return *r.contact_time;
  return r.trajectory.empty() ? r.end_time : r.trajectory.back().t;
}

std::string outcome_text(const RunResult& r) {
  switch (r.outcome) {
    case Outcome::kBlocked:
      if (r.referee == Referee::kPhysics)
        return "blocked (the blades met at " + ms_text(r.contact_time.value_or(r.end_time)) + ")";
      return "blocked at " + ms_text(r.contact_time.value_or(r.end_time));
    case Outcome::kHit:
      return "hit at " + ms_text(r.hit_time.value_or(r.end_time));
    case Outcome::kTimeout:
      break;
  }
  return "no contact by " + ms_text(r.end_time);
}

std::string margins(double l, double r, double b, double t) {
  return "set lmargin at screen " + number(l) + "; set rmargin at screen " + number(r) +
         "; set bmargin at screen " + number(b) + "; set tmargin at screen " + number(t) + "\n";
}

}  // namespace run_figures_detail

namespace {

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw plot::FigureError("cannot write " + path);
}

}  // namespace

using namespace run_figures_detail;

namespace {

// Whether the snapshots are the ones around the blades' meetings (snapshot_times).
bool touch_snapshots(const RunResult& r, int count) {
  return r.referee == Referee::kPhysics && r.first_touch && r.last_touch && count == 5;
}

}  // namespace

std::vector<double> snapshot_times(const RunResult& r, int count) {
  std::vector<double> out;
  if (r.trajectory.empty() || count < 1) return out;
  const double end = attack_end(r);
  // Under physics, when the blades met and there are five panels: the start, half-way to the
  // meeting, where the blades first met, where they last met, and the hit or the end (what
  // decides the run is how the attacker's blade left the defender's). A single touch gets the
  // moment half-way between it and the end instead of its repeat.
  if (touch_snapshots(r, count)) {
    const double first = r.first_touch->time, last = r.last_touch->time;
    const double fourth = last > first + 1e-9 ? last : 0.5 * (first + end);
    for (double t : {0.0, 0.5 * first, first, fourth, end}) out.push_back(row_at(r, t).t);
    return out;
  }
  for (int i = 0; i < count; ++i) {
    const double t = count == 1 ? 0.0 : end * i / (count - 1);
    out.push_back(row_at(r, t).t);
  }
  return out;
}

const TrajectoryRow& row_at(const RunResult& r, double t) {
  if (r.trajectory.empty()) throw std::invalid_argument("row_at: the run has no trajectory");
  const auto it = std::lower_bound(r.trajectory.begin(), r.trajectory.end(), t,
                                   [](const TrajectoryRow& row, double x) { return row.t < x; });
  if (it == r.trajectory.end()) return r.trajectory.back();
  if (it == r.trajectory.begin()) return *it;
  return std::abs(it->t - t) <= std::abs(std::prev(it)->t - t) ? *it : *std::prev(it);
}

ConstraintMargins constraint_margins(const Scenario& s, const Vec6& qd, const Vec6& qa) {
  ConstraintMargins m;
  const Pose Gd = sword_frame(s.scene.defender, qd);
  const SwordPoints a = sword_points(s.scene.attacker, qa);
  const Vec3 tip = in_sword_frame(Gd, a.tip), base = in_sword_frame(Gd, a.base);
  m.plane_tip = tip.x();  // h_bp = x_d^T (p - G_d p_b), mm
  m.plane_base = base.x();
  for (const auto& p : s.scene.targets) m.plane_target.push_back(-in_sword_frame(Gd, p).x());
  const Vec2 lo = 1e3 * s.controller.b_min, hi = 1e3 * s.controller.b_max;
  auto inside = [](double v, double l, double h) { return std::min(v - l, h - v); };
  m.box_y_tip = inside(tip.y(), lo.x(), hi.x());
  m.box_z_tip = inside(tip.z(), lo.y(), hi.y());
  m.box_y_base = inside(base.y(), lo.x(), hi.x());
  m.box_z_base = inside(base.z(), lo.y(), hi.y());
  return m;
}

void svg_to_png(const std::string& svg_path, const std::string& png_path) {
  auto q = [](const std::string& p) {
    std::string out = "'";
    for (char c : p) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
    return out + "'";
  };
  const std::string cmd = "rsvg-convert -b white -o " + q(png_path) + " " + q(svg_path) + " 2>/dev/null";
  if (std::system(cmd.c_str()) != 0 || !std::filesystem::exists(png_path))
    throw plot::FigureError("cannot convert " + svg_path +
                            " to PNG: rsvg-convert failed or is missing (apt-get install librsvg2-bin)");
}

std::string scenario_value(const Scenario& s, const std::string& key) {
  try {
    const toml::table t = toml::parse(to_toml(s));
    const toml::node_view<const toml::node> n = t.at_path(key);
    if (!n) return "?";
    if (auto d = n.value<double>(); d && !n.is_string()) return number(*d);
    std::ostringstream os;
    os << n;
    return os.str();
  } catch (const std::exception&) {
    return "?";
  }
}

std::vector<std::string> write_run_figures(const Scenario& s, const RunResult& r, const std::string& dir) {
  if (r.trajectory.empty()) throw plot::FigureError("no trajectory recorded: nothing to draw");
  std::filesystem::create_directories(dir);
  std::vector<std::string> written;
  auto both = [&](const std::string& name) {
    written.push_back(dir + "/" + name + ".svg");
    written.push_back(dir + "/" + name + ".png");
  };
  // Snapshots (paper Figs. 3-4).
  std::vector<SceneSnapshot> snaps;
  const std::vector<double> times = snapshot_times(r);
  for (size_t i = 0; i < times.size(); ++i) {
    const TrajectoryRow& row = row_at(r, times[i]);
    std::string label = "t = " + ms_text(row.t);
    if (touch_snapshots(r, static_cast<int>(times.size())) && i == 2) label += ", first touch";
    if (touch_snapshots(r, static_cast<int>(times.size())) && i == 3 && r.last_touch->time > r.first_touch->time)
      label += ", last touch";
    snaps.push_back({row.qd, row.qa, label, row.has_estimate, row.base_est, row.tip_est});
  }
  write_text(dir + "/snapshots.svg", scene_svg(s, snaps, "Snapshots: " + s.name + ", " + outcome_text(r)));
  svg_to_png(dir + "/snapshots.svg", dir + "/snapshots.png");
  both("snapshots");

  const std::vector<LabelledRun> one = {{s.name, &s, &r}};
  plot::render(camera_figure(one, "camera_view"), dir);
  both("camera_view");
  plot::render(estimate_figure(one, "estimate"), dir);
  both("estimate");
  double y_range[2][6][2];
  const std::string table = series_table(s, r, y_range);
  plot::render(joints_figure(s, r, table, y_range, false), dir);
  both("joints");
  plot::render(joints_figure(s, r, table, y_range, true), dir);
  both("commands");
  plot::render(margins_figure(s, r, table), dir);
  both("margins");
  if (!r.servo_scales.empty()) {
    plot::render(servo_figure(s, r), dir);
    both("servo");
  }
  return written;
}

std::vector<std::string> write_comparison_figures(const std::vector<LabelledRun>& runs, const std::string& dir) {
  std::filesystem::create_directories(dir);
  for (const auto& run : runs)
    if (!run.result || run.result->trajectory.empty()) throw plot::FigureError("no trajectory recorded: nothing to draw");
  plot::render(camera_figure(runs, "camera_compare"), dir);
  plot::render(estimate_figure(runs, "estimate_compare"), dir);
  return {dir + "/camera_compare.svg", dir + "/camera_compare.png", dir + "/estimate_compare.svg",
          dir + "/estimate_compare.png"};
}

}  // namespace engarde
