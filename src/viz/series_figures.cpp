// The time series of one run (docs/figures.md): joint angles, joint velocities, and the
// distances and constraint margins, all plotted from one table.
#include <algorithm>
#include <limits>
#include <sstream>

#include "engarde/simulation/contact.hpp"

#include "run_figures_detail.hpp"

namespace engarde::run_figures_detail {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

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

std::string PanelGrid::margins_of(int r, int c) const {
  return margins(box_l(c) / width_px, box_r(c) / width_px, 1.0 - box_b(r) / height_px, 1.0 - box_t(r) / height_px);
}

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

}  // namespace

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
  Figure fig(commands ? "commands" : "joints", 1500, 920);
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
  Figure fig("margins", 1400, 1000);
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


}  // namespace engarde::run_figures_detail
