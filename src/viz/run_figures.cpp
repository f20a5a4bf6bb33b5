// The figures of one run (and of runs side by side): snapshots, camera view, estimate against
// truth, time series. Line drawings of the arms are SVG written directly (scene_svg.cpp); every
// plot is a gnuplot script (gnuplot.hpp). docs/figures.md describes each figure.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <toml++/toml.h>

#include "engarde/simulation/contact.hpp"
#include "engarde/viz/figures.hpp"
#include "engarde/viz/gnuplot.hpp"
#include "engarde/viz/scene_svg.hpp"

namespace engarde {
namespace {

using plot::Datablock;
using plot::Figure;
using plot::number;
using plot::quote;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

std::string ms_text(double t_s) { return number(std::round(t_s * 1e4) / 10.0, 6) + " ms"; }

double attack_end(const RunResult& r) {
  if (r.contact_time) return *r.contact_time;
  if (r.hit_time) return *r.hit_time;
  return r.trajectory.empty() ? r.end_time : r.trajectory.back().t;
}

std::string outcome_text(const RunResult& r) {
  switch (r.outcome) {
    case Outcome::kBlocked:
      return "blocked at " + ms_text(r.contact_time.value_or(r.end_time));
    case Outcome::kHit:
      return "hit at " + ms_text(r.hit_time.value_or(r.end_time));
    case Outcome::kTimeout:
      break;
  }
  return "no contact by " + ms_text(r.end_time);
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw plot::FigureError("cannot write " + path);
}

// The attacker's sword in the defender's sword frame G_d^{-1} p, mm.
Vec3 in_sword_frame(const Pose& Gd, const Vec3& p) { return 1e3 * (Gd.inverse() * p); }

// A grid of panels, each with room below it for its x label and, when `key_px` > 0, a key:
// the plot boxes are placed by screen margins so every key sits outside the data.
struct PanelGrid {
  int rows, cols;
  double width_px, height_px;
  double title_px = 50;   ///< the multiplot title above the grid
  double bottom_px = 0;   ///< below the grid (a shared key)
  double left_px = 75, right_px = 20, top_px = 30, xlabel_px = 48, key_px = 0;
  double cell_w() const { return width_px / cols; }
  double cell_h() const { return (height_px - title_px - bottom_px) / rows; }
  double box_l(int c) const { return c * cell_w() + left_px; }
  double box_r(int c) const { return (c + 1) * cell_w() - right_px; }
  double box_t(int r) const { return title_px + r * cell_h() + top_px; }
  double box_b(int r) const { return title_px + (r + 1) * cell_h() - xlabel_px - key_px; }
  std::string margins_of(int r, int c) const;
  /// `set key at` the centre top of the key band below panel (r, c).
  std::string key_below(int r, int c) const {
    return "set key at screen " + std::to_string(0.5 * (box_l(c) + box_r(c)) / width_px) + ", screen " +
           std::to_string(1.0 - (box_b(r) + xlabel_px) / height_px) + " center top";
  }
};

std::string margins(double l, double r, double b, double t) {
  return "set lmargin at screen " + number(l) + "; set rmargin at screen " + number(r) +
         "; set bmargin at screen " + number(b) + "; set tmargin at screen " + number(t) + "\n";
}

std::string PanelGrid::margins_of(int r, int c) const {
  return margins(box_l(c) / width_px, box_r(c) / width_px, 1.0 - box_b(r) / height_px, 1.0 - box_t(r) / height_px);
}

// ---------------------------------------------------------------- camera view
constexpr double kCameraColumnPx = 760, kCameraHeightPx = 860;

void add_camera_column(const LabelledRun& run, int c, int ncols, Figure* fig, std::ostringstream& b) {
  const Scenario& s = *run.scenario;
  const RunResult& r = *run.result;
  const std::string id = std::to_string(c);
  std::ostringstream tip, base, sword, lost, seen_tl, lost_tl, drop_tl;
  int frames = 0, both = 0;
  for (const auto& row : r.trajectory) {
    if (!row.frame) continue;
    ++frames;
    const double t = row.t * 1e3;
    const SwordPixels& px = row.pixels;
    if (px.tip_seen) tip << t << " " << px.tip.x() << " " << px.tip.y() << "\n";
    if (px.base_seen) base << t << " " << px.base.x() << " " << px.base.y() << "\n";
    if (px.tip_seen && px.base_seen) {
      ++both;
      sword << px.base.x() << " " << px.base.y() << " " << (px.tip - px.base).x() << " "
            << (px.tip - px.base).y() << " " << t << "\n";
    }
    // Where an unseen point really was (ideal projection), to show which way it left the image;
    // unseen although inside the image means the frame was dropped.
    ArmFrames df, af;
    forward_kinematics(s.scene.defender, row.qd, &df);
    forward_kinematics(s.scene.attacker, row.qa, &af);
    const SwordInCamera sc = attacker_sword_in_camera(s.scene, df, af);
    const SwordPixels ideal = observe_attacker(s.scene, row.qd, row.qa);
    const bool seen[2] = {px.tip_seen, px.base_seen};
    const bool could[2] = {ideal.tip_seen, ideal.base_seen};
    const Vec3* pc[2] = {&sc.tip, &sc.base};
    for (int j = 0; j < 2; ++j) {
      const double y = j == 0 ? 1 : 0;
      if (seen[j]) {
        seen_tl << t << " " << y << "\n";
      } else if (could[j]) {
        drop_tl << t << " " << y << "\n";
      } else {
        lost_tl << t << " " << y << "\n";
        if (pc[j]->z() > 1e-3) {
          const Vec2 uv = s.scene.camera.project(*pc[j]);
          const double w = 0.5 * s.scene.camera.width_px, h = 0.5 * s.scene.camera.height_px;
          lost << t << " " << std::clamp(uv.x(), -1.13 * w, 1.13 * w) << " "
               << std::clamp(uv.y(), -1.13 * h, 1.13 * h) << "\n";
        }
      }
    }
  }
  fig->data.push_back({"tip" + id, tip.str()});
  fig->data.push_back({"base" + id, base.str()});
  fig->data.push_back({"sword" + id, sword.str()});
  fig->data.push_back({"lost" + id, lost.str()});
  fig->data.push_back({"seentl" + id, seen_tl.str()});
  fig->data.push_back({"losttl" + id, lost_tl.str()});
  fig->data.push_back({"droptl" + id, drop_tl.str()});

  const double w = 0.5 * s.scene.camera.width_px, h = 0.5 * s.scene.camera.height_px;
  const double t_end = std::max(1.0, r.end_time * 1e3);
  // Layout in pixels of one column (kCameraColumnPx wide, kCameraHeightPx high): the image plot
  // as wide as fits beside its colour bar and as high as its range needs for square pixels
  // (`set size ratio -1` holds it to that), its key below it, then the strip of frames.
  const double px_w = kCameraColumnPx * ncols, px_h = kCameraHeightPx;
  const double x0 = c * kCameraColumnPx;
  const double plot_l = 85, plot_w = 565, plot_t = 90, plot_h = plot_w * h / w;
  const double key_t = plot_t + plot_h + 58, strip_t = key_t + 92, strip_h = 110;
  auto sx = [&](double px) { return (x0 + px) / px_w; };
  auto sy = [&](double px) { return 1.0 - px / px_h; };
  const int pct = frames ? static_cast<int>(std::round(100.0 * both / frames)) : 0;
  std::string title = run.label + ": both ends seen in " + std::to_string(pct) + " % of " +
                      std::to_string(frames) + " frames, " + outcome_text(r);
  b << "unset object; unset label; unset arrow\n"
    << margins(sx(plot_l), sx(plot_l + plot_w), sy(plot_t + plot_h), sy(plot_t))
    << "set size ratio -1\n"
    << "set title " << quote(title) << "\n"
    << "set xrange [" << -1.15 * w << ":" << 1.15 * w << "]; set yrange [" << 1.15 * h << ":" << -1.15 * h
    << "]\n"
    << "set xlabel 'u (px, right)'; set ylabel 'v (px, down)'\n"
    << "set xtics 400; set ytics 300; set grid back lc rgb '#eeeeee'\n"
    << "set object 1 rect from " << -w << "," << -h << " to " << w << "," << h
    << " fs empty border lc rgb 'black' lw 1.5 back\n"
    << "set label 1 'image frame " << 2 * w << " x " << 2 * h << " px' at " << -w + 20 << "," << -h - 25
    << " font ',10'\n"
    << "set cbrange [0:" << t_end << "]; set cblabel 'time (ms), light = early, dark = late'\n"
    << "set palette defined (0 '#c6dbef', 0.5 '#4292c6', 1 '#08306b')\n"
    << "set colorbox user origin screen " << sx(plot_l + plot_w + 12) << ", screen " << sy(plot_t + plot_h)
    << " size screen " << 15 / px_w << ", screen " << plot_h / px_h << "\n"
    // Below the image plot and its axis label, outside the data.
    << "set key at screen " << sx(plot_l + 0.5 * plot_w) << ", screen " << sy(key_t)
    << " center top vertical Left reverse noopaque box lc rgb '#bbbbbb' font ',10'\n"
    // The time-coloured curves go without titles: the key shows their symbols in one mid-time
    // colour (a palette sample in the key takes the colour of one end of the scale).
    << "plot $sword" << id << " using 1:2:3:4:5 with vectors nohead lw 0.6 lc palette notitle, \\\n"
    << "     $tip" << id << " using 2:3:1 with points pt 7 ps 0.7 lc palette notitle, \\\n"
    << "     $base" << id << " using 2:3:1 with points pt 5 ps 0.6 lc palette notitle, \\\n"
    << "     $lost" << id << " using 2:3 with points pt 2 ps 0.8 lc rgb '#d62728' notitle, \\\n"
    << "     NaN with lines lw 0.8 lc rgb '#4292c6' title 'sword image (both ends seen)', \\\n"
    << "     NaN with points pt 7 ps 0.7 lc rgb '#4292c6' title 'tip seen', \\\n"
    << "     NaN with points pt 5 ps 0.6 lc rgb '#4292c6' title 'base seen', \\\n"
    << "     NaN with points pt 2 ps 0.8 lc rgb '#d62728' title 'out of view: where it was (at the edge: further out)'\n"
    << "unset object; unset label; unset colorbox; unset grid; set size noratio\n"
    << margins(sx(plot_l), sx(plot_l + plot_w), sy(strip_t + strip_h), sy(strip_t)) << "set title\n"
    << "set xrange [0:" << t_end << "]; set yrange [-0.6:2.3]; set xtics auto; set ytics ('base' 0, 'tip' 1)\n"
    << "set xlabel 'time (ms)'; set ylabel 'camera frames'\n"
    // Above the two rows of marks (y = 0, 1): the range leaves that band free of data.
    << "set key inside top center horizontal font ',9' noopaque nobox\n"
    << "plot $seentl" << id << " using 1:2 with points pt 7 ps 0.4 lc rgb '#2ca02c' title 'seen', \\\n"
    << "     $losttl" << id << " using 1:2 with points pt 2 ps 0.7 lc rgb '#d62728' title 'out of view', \\\n"
    << "     $droptl" << id << " using 1:2 with points pt 6 ps 0.6 lc rgb '#ff7f0e' title 'dropped'\n";
}

Figure camera_figure(const std::vector<LabelledRun>& runs, const std::string& name) {
  Figure fig;
  fig.name = name;
  const int n = static_cast<int>(runs.size());
  fig.width_px = static_cast<int>(kCameraColumnPx) * n;
  fig.height_px = static_cast<int>(kCameraHeightPx);
  std::ostringstream b;
  std::string title = "Camera view over time: " + runs.front().scenario->name;
  b << "set multiplot title " << quote(title) << " font ',14'\n";
  for (int c = 0; c < n; ++c) add_camera_column(runs[c], c, n, &fig, b);
  b << "unset multiplot\n";
  fig.body = b.str();
  return fig;
}

// ---------------------------------------------------------------- estimate against truth
// The step nearest to t at which an estimate exists (or the nearest step at all).
const TrajectoryRow& estimated_row_at(const RunResult& r, double t) {
  const TrajectoryRow* best = nullptr;
  for (const auto& row : r.trajectory)
    if (row.has_estimate && (!best || std::abs(row.t - t) < std::abs(best->t - t))) best = &row;
  return best ? *best : row_at(r, t);
}

Figure estimate_figure(const std::vector<LabelledRun>& runs, const std::string& name) {
  Figure fig;
  fig.name = name;
  const int nrows = static_cast<int>(runs.size());
  // One panel (520 px high) per run and instant below the title, and one key for all of them
  // in a band at the bottom, outside the plots.
  const double title_px = 70, panel_px = 520, key_px = 80;
  fig.width_px = 1200;
  fig.height_px = static_cast<int>(title_px + panel_px * nrows + key_px);
  const double H = fig.height_px;
  std::ostringstream b;
  b << "set multiplot title "
    << quote("Estimate against truth in the defender's sword frame: " + runs.front().scenario->name +
             "\ntrue attacker sword red (wide), estimate blue, their projections on the blocking plane x_d = 0 dashed")
    << " font ',13'\n";
  for (int i = 0; i < nrows; ++i) {
    const Scenario& s = *runs[i].scenario;
    const RunResult& r = *runs[i].result;
    const double t_end = attack_end(r);
    const double instants[2] = {0.5 * t_end, t_end};
    for (int k = 0; k < 2; ++k) {
      const TrajectoryRow& row = estimated_row_at(r, instants[k]);
      const Pose Gd = sword_frame(s.scene.defender, row.qd);
      const Vec3 tb = in_sword_frame(Gd, row.base), tt = in_sword_frame(Gd, row.tip);
      const std::string id = std::to_string(i) + "_" + std::to_string(k);
      auto seg = [](const Vec3& a, const Vec3& c, bool project) {
        std::ostringstream os;
        os << (project ? 0.0 : a.x()) << " " << a.y() << " " << a.z() << "\n"
           << (project ? 0.0 : c.x()) << " " << c.y() << " " << c.z() << "\n";
        return os.str();
      };
      fig.data.push_back({"tr" + id, seg(tb, tt, false)});
      fig.data.push_back({"trp" + id, seg(tb, tt, true)});
      std::string err;
      if (row.has_estimate) {
        const Vec3 eb = in_sword_frame(Gd, row.base_est), et = in_sword_frame(Gd, row.tip_est);
        fig.data.push_back({"es" + id, seg(eb, et, false)});
        fig.data.push_back({"esp" + id, seg(eb, et, true)});
        err = ", tip error " + number(std::round((et - tt).norm()), 4) + " mm, base error " +
              number(std::round((eb - tb).norm()), 4) + " mm";
      } else {
        fig.data.push_back({"es" + id, "NaN NaN NaN\n"});
        fig.data.push_back({"esp" + id, "NaN NaN NaN\n"});
        err = ", no estimate yet";
      }
      const double L = 1e3 * s.scene.defender.model.sword_length;
      const Vec2 bmin = 1e3 * s.controller.b_min, bmax = 1e3 * s.controller.b_max;
      std::ostringstream box;
      box << "0 " << bmin.x() << " " << bmin.y() << "\n0 " << bmax.x() << " " << bmin.y() << "\n0 "
          << bmax.x() << " " << bmax.y() << "\n0 " << bmin.x() << " " << bmax.y() << "\n0 " << bmin.x()
          << " " << bmin.y() << "\n";
      fig.data.push_back({"box" + id, box.str()});
      fig.data.push_back({"def" + id, "0 0 0\n0 0 " + number(L) + "\n"});
      // Ranges around everything drawn (gnuplot's autoscale ignores part of it under
      // `view equal xyz`, and the defender's sword ran out of the box).
      Eigen::AlignedBox3d extent;
      for (const Vec3& p : {Vec3(0, 0, 0), Vec3(0, 0, L), tb, tt, Vec3(0, tb.y(), tb.z()), Vec3(0, tt.y(), tt.z()),
                            Vec3(0, bmin.x(), bmin.y()), Vec3(0, bmax.x(), bmax.y())})
        extent.extend(p);
      if (row.has_estimate) {
        const Vec3 eb = in_sword_frame(Gd, row.base_est), et = in_sword_frame(Gd, row.tip_est);
        for (const Vec3& p : {eb, et, Vec3(0, eb.y(), eb.z()), Vec3(0, et.y(), et.z())}) extent.extend(p);
      }
      const Vec3 pad = Vec3::Constant(0.06 * extent.sizes().maxCoeff() + 10.0);
      const Vec3 lo = extent.min() - pad, hi = extent.max() + pad;
      b << "set title " << quote(runs[i].label + ", t = " + ms_text(row.t) + err) << " font ',11'\n"
        << "set xlabel 'x_d (mm)'; set ylabel 'y_d (mm)'; set zlabel 'z_d (mm)' rotate parallel\n"
        << "set view 62, 28, 1.45; set view equal xyz; set xyplane 0; set grid\n"
        << "set xrange [" << lo.x() << ":" << hi.x() << "]; set yrange [" << lo.y() << ":" << hi.y()
        << "]; set zrange [" << lo.z() << ":" << hi.z() << "]\n"
        << "set origin " << 0.5 * k << ", " << (key_px + (nrows - 1 - i) * panel_px) / H << "; set size 0.5, "
        << panel_px / H << "\n"
        << (i == 0 && k == 0 ? "set key at screen 0.5, screen " + number((key_px - 16) / H) +
                                   " center top vertical maxrows 2 width 2 noopaque nobox font ',10' samplen 3\n"
                             : std::string("unset key\n"))
        << "unset label; set label 10 'attacker tip' at " << tt.x() << "," << tt.y() << "," << tt.z()
        << " offset 1,1 font ',9' textcolor rgb '#b22222' front\n"
        << "splot $def" << id << " with lines lw 4 lc rgb 'black' title 'defender sword', \\\n"
        << "      $box" << id << " with lines lw 1.5 lc rgb '#c9a0e8' title 'box b_min..b_max', \\\n"
        << "      $tr" << id << " with linespoints lw 7 pt 7 ps 1.0 lc rgb '#f08080' title 'attacker (true)', \\\n"
        << "      $es" << id << " with linespoints lw 2.5 pt 7 ps 0.5 lc rgb '#1f4fd6' title 'estimate', \\\n"
        << "      $trp" << id << " with lines lw 2 dt 2 lc rgb '#d62728' title 'true, projected on x_d = 0', \\\n"
        << "      $esp" << id << " with lines lw 2 dt 2 lc rgb '#1f4fd6' title 'estimate, projected on x_d = 0'\n";
    }
  }
  b << "unset multiplot\n";
  fig.body = b.str();
  return fig;
}

// ---------------------------------------------------------------- time series
// Columns of the time-series table, 1-based as gnuplot counts them.
struct SeriesColumns {
  static int t() { return 1; }
  static int qd(int j) { return 2 + j; }
  static int qa(int j) { return 8 + j; }
  static int qae(int j) { return 14 + j; }
  static int ud(int j) { return 20 + j; }
  static int ua(int j) { return 26 + j; }
  static int uae(int j) { return 32 + j; }
  static int blade() { return 38; }
  static int target_dist() { return 39; }
  static int plane_tip() { return 40; }
  static int plane_base() { return 41; }
  static int plane_target() { return 42; }
  static int box(int k) { return 43 + k; }  // y tip, z tip, y base, z base
  static int tip_err() { return 47; }
  static int base_err() { return 48; }
};

std::string series_table(const Scenario& s, const RunResult& r, double y_range[2][6][2]) {
  std::ostringstream os;
  os << "# t_ms qd1..6_deg qa1..6_deg qa_est1..6_deg ud1..6_deg_s ua1..6_deg_s ua_est1..6_deg_s "
        "blade_mm target_mm plane_tip plane_base plane_target box_y_tip box_z_tip box_y_base box_z_base "
        "tip_err_mm base_err_mm\n";
  for (int a = 0; a < 2; ++a)
    for (int j = 0; j < 6; ++j) y_range[a][j][0] = 1e300, y_range[a][j][1] = -1e300;
  for (const auto& row : r.trajectory) {
    const ConstraintMargins m = constraint_margins(s, row.qd, row.qa);
    os << row.t * 1e3;
    auto deg = [&](const Vec6& v, bool ok, int a) {
      for (int j = 0; j < 6; ++j) {
        const double x = ok ? v[j] * kRadToDeg : kNaN;
        os << " " << number(x);
        if (ok && a >= 0) {
          y_range[a][j][0] = std::min(y_range[a][j][0], x);
          y_range[a][j][1] = std::max(y_range[a][j][1], x);
        }
      }
    };
    deg(row.qd, true, 0);
    deg(row.qa, true, 0);
    deg(row.qa_est, row.has_estimate, 0);
    deg(row.ud, true, 1);
    deg(row.ua, true, 1);
    deg(row.ua_est, row.has_estimate, 1);
    double target = 1e300;
    for (const auto& p : s.scene.targets) target = std::min(target, point_segment_distance(p, {row.base, row.tip}));
    double plane_target = 1e300;
    for (double v : m.plane_target) plane_target = std::min(plane_target, v);
    os << " " << number(row.blade_distance * 1e3) << " " << number(target * 1e3) << " " << number(m.plane_tip) << " "
       << number(m.plane_base) << " " << number(plane_target) << " " << number(m.box_y_tip) << " " << number(m.box_z_tip)
       << " " << number(m.box_y_base) << " " << number(m.box_z_base) << " "
       << number(row.has_estimate ? 1e3 * (row.tip_est - row.tip).norm() : kNaN) << " "
       << number(row.has_estimate ? 1e3 * (row.base_est - row.base).norm() : kNaN) << "\n";
  }
  return os.str();
}

Figure joints_figure(const Scenario& s, const RunResult& r, const std::string& table,
                     const double y_range[2][6][2], bool commands) {
  using C = SeriesColumns;
  Figure fig;
  fig.name = commands ? "commands" : "joints";
  fig.width_px = 1500;
  fig.height_px = 920;
  fig.data.push_back({"ts", table});
  // One key for the six panels, in a band below them (the curves fill every panel).
  PanelGrid grid{2, 3, 1500, 920};
  grid.bottom_px = 40;
  grid.top_px = 46;  // the panel title clear of the x label of the panel above
  const int a = commands ? 1 : 0;
  const Vec6 bound = commands ? s.scene.defender.model.qdot_max : s.scene.defender.model.q_max;
  std::ostringstream b;
  b << "set multiplot title "
    << quote(std::string(commands ? "Joint velocities" : "Joint angles") + ": " + s.name + ", " +
             outcome_text(r) + "  (defender red, attacker true blue, attacker estimated dashed, limits grey)")
    << " font ',13'\n"
    << "set grid lc rgb '#eeeeee'; set xlabel 'time (ms)'\n"
    << "set key at screen 0.5, screen " << 0.5 * grid.bottom_px / grid.height_px
    << " center center vertical maxrows 1 noopaque nobox font ',10' samplen 3 width 2\n";
  for (int j = 0; j < 6; ++j) {
    if (j == 1) b << "unset key\n";
    b << grid.margins_of(j / 3, j % 3);
    const double bd = bound[j] * kRadToDeg;
    double lo = y_range[a][j][0], hi = y_range[a][j][1];
    if (!(lo <= hi)) lo = -1, hi = 1;
    if (hi - lo < 1.0) lo -= 0.5, hi += 0.5;  // a joint that never moves still gets an axis
    const double span = hi - lo;
    // A limit far off the data would squash the curves: draw it only when it is within one span
    // (velocity limits always), and say where it is otherwise.
    const bool show_upper = commands || bd <= hi + span, show_lower = commands || -bd >= lo - span;
    if (show_upper) hi = std::max(hi, bd);
    if (show_lower) lo = std::min(lo, -bd);
    const double pad = 0.06 * (hi - lo);
    const std::string unit = commands ? "deg/s" : "deg";
    std::string limit_note = "";
    if (!show_upper && !show_lower)
      limit_note = " (limits +-" + number(bd, 4) + " deg off scale)";
    else if (!show_upper || !show_lower)
      limit_note = " (limit " + number(show_upper ? -bd : bd, 4) + " deg off scale)";
    b << "set title " << quote("joint " + std::to_string(j + 1) + limit_note) << " font ',11'\n"
      << "set yrange [" << lo - pad << ":" << hi + pad << "]; set ylabel '" << (commands ? "u" : "theta")
      << "_" << j + 1 << " (" << unit << ")'\n"
      << "plot $ts using 1:" << (commands ? C::ud(j) : C::qd(j))
      << " with " << (commands ? "steps" : "lines") << " lw 2 lc rgb '#d62728' title '"
      << (commands ? "defender command u_d" : "defender theta_d") << "', \\\n"
      << "     $ts using 1:" << (commands ? C::ua(j) : C::qa(j)) << " with lines lw 2 lc rgb '#1f4fd6' title '"
      << (commands ? "attacker u_a (true)" : "attacker theta_a (true)") << "', \\\n"
      << "     $ts using 1:" << (commands ? C::uae(j) : C::qae(j))
      << " with lines lw 2 dt 2 lc rgb '#7fa8ff' title 'attacker (estimated)'";
    if (show_upper) b << ", \\\n     " << bd << " with lines dt 3 lw 1.5 lc rgb '#777777' notitle";
    if (show_lower) b << ", \\\n     " << -bd << " with lines dt 3 lw 1.5 lc rgb '#777777' notitle";
    // The shared key names the limit line whether or not joint 1 draws one.
    if (j == 0) b << ", \\\n     NaN with lines dt 3 lw 1.5 lc rgb '#777777' title 'joint limit'";
    b << "\n";
  }
  b << "unset multiplot\n";
  fig.body = b.str();
  return fig;
}

Figure margins_figure(const Scenario& s, const RunResult& r, const std::string& table) {
  using C = SeriesColumns;
  Figure fig;
  fig.name = "margins";
  fig.width_px = 1400;
  fig.height_px = 1000;
  fig.data.push_back({"ts", table});
  // Each panel's key in a band below its x label, clear of the curves.
  PanelGrid grid{2, 2, 1400, 1000};
  grid.key_px = 50;
  grid.xlabel_px = 50;
  grid.top_px = 34;
  const std::string key = " vertical maxrows 2 noopaque nobox font ',10' samplen 3 width 1\n";
  std::ostringstream b;
  b << "set multiplot title " << quote("Distances and constraint margins: " + s.name + ", " + outcome_text(r))
    << " font ',13'\n"
    << "set grid lc rgb '#eeeeee'; set xlabel 'time (ms)'\n";
  b << grid.margins_of(0, 0) << grid.key_below(0, 0) << key
    << "set title 'blades and targets' font ',11'; set ylabel 'distance (mm)'\n"
    << "plot $ts using 1:" << C::blade() << " with lines lw 2 lc rgb '#9467bd' title 'between the blades', \\\n"
    << "     $ts using 1:" << C::target_dist() << " with lines lw 2 lc rgb '#1f4fd6' title 'attacker blade to nearest target', \\\n"
    << "     " << 2e3 * s.sim.blade_radius << " with lines dt 2 lc rgb '#d62728' title 'contact (2 blade radii)', \\\n"
    << "     " << 1e3 * s.sim.hit_radius << " with lines dt 3 lc rgb '#1f4fd6' title 'hit radius'\n";
  b << grid.margins_of(0, 1) << grid.key_below(0, 1) << key
    << "set title 'blocking plane h_bp, eq. (hbp_cons): margin >= 0 holds' font ',11'; set ylabel 'margin (mm)'\n"
    << "plot $ts using 1:" << C::plane_tip() << " with lines lw 2 lc rgb '#1f4fd6' title 'h_bp(attacker tip)', \\\n"
    << "     $ts using 1:" << C::plane_base() << " with lines lw 2 dt 2 lc rgb '#1f4fd6' title 'h_bp(attacker base)', \\\n"
    << "     $ts using 1:" << C::plane_target() << " with lines lw 2 lc rgb '#9b30d9' title '-h_bp(target), smallest', \\\n";
  if (s.controller.target_margin > 0)
    b << "     " << 1e3 * s.controller.target_margin
      << " with lines dt 2 lc rgb '#9b30d9' title 'controller.target\\_margin', \\\n";
  b << "     0 with lines lc rgb 'black' notitle\n";
  b << grid.margins_of(1, 0) << grid.key_below(1, 0) << key
    << "set title 'box h_box, eq. (hbox_cons): distance to the nearer bound, >= 0 holds' font ',11'\n"
    << "plot $ts using 1:" << C::box(0) << " with lines lw 2 lc rgb '#2ca02c' title 'tip, y_d', \\\n"
    << "     $ts using 1:" << C::box(1) << " with lines lw 2 lc rgb '#ff7f0e' title 'tip, z_d', \\\n"
    << "     $ts using 1:" << C::box(2) << " with lines lw 2 dt 2 lc rgb '#2ca02c' title 'base, y_d', \\\n"
    << "     $ts using 1:" << C::box(3) << " with lines lw 2 dt 2 lc rgb '#ff7f0e' title 'base, z_d', \\\n"
    << "     0 with lines lc rgb 'black' notitle\n";
  b << grid.margins_of(1, 1) << grid.key_below(1, 1) << key
    << "set title 'estimation error of the attacker sword' font ',11'; set ylabel 'error (mm)'\n";
  const bool estimated = std::any_of(r.trajectory.begin(), r.trajectory.end(),
                                     [](const auto& row) { return row.has_estimate; });
  if (estimated) {
    b << "plot $ts using 1:" << C::tip_err() << " with lines lw 2 lc rgb '#1f4fd6' title 'tip', \\\n"
      << "     $ts using 1:" << C::base_err() << " with lines lw 2 dt 2 lc rgb '#1f4fd6' title 'base'\n";
  } else {
    // An oracle or static defender has no estimate: an empty panel that says so (gnuplot
    // refuses a plot whose every point is undefined).
    b << "set label 1 'no estimate: the defender does not estimate in this mode' at graph 0.5, graph 0.5 center\n"
      << "set xrange [0:" << 1e3 * (r.trajectory.empty() ? 1.0 : r.trajectory.back().t)
      << "]; set yrange [0:1]; plot 1/0 notitle\nunset label 1\n";
  }
  b << "unset multiplot\n";
  fig.body = b.str();
  return fig;
}

}  // namespace

std::vector<double> snapshot_times(const RunResult& r, int count) {
  std::vector<double> out;
  if (r.trajectory.empty() || count < 1) return out;
  const double end = attack_end(r);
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
  for (double t : snapshot_times(r)) {
    const TrajectoryRow& row = row_at(r, t);
    snaps.push_back({row.qd, row.qa, "t = " + ms_text(row.t), row.has_estimate, row.base_est, row.tip_est});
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
