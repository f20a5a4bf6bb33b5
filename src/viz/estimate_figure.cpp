// The estimate against truth (docs/figures.md): the true and the estimated attacker sword in
// the defender's sword frame, half-way through the attack and at its end.
#include <cmath>
#include <sstream>

#include "run_figures_detail.hpp"

namespace engarde::run_figures_detail {

namespace {

// The step nearest to t at which an estimate exists (or the nearest step at all).
const TrajectoryRow& estimated_row_at(const RunResult& r, double t) {
  const TrajectoryRow* best = nullptr;
  for (const auto& row : r.trajectory)
    if (row.has_estimate && (!best || std::abs(row.t - t) < std::abs(best->t - t))) best = &row;
  return best ? *best : row_at(r, t);
}

}  // namespace

Figure estimate_figure(const std::vector<LabelledRun>& runs, const std::string& name) {
  const int nrows = static_cast<int>(runs.size());
  // One panel (520 px high) per run and instant below the title, and one key for all of them
  // in a band at the bottom, outside the plots.
  const double title_px = 70, panel_px = 520, key_px = 80;
  Figure fig(name, 1200, static_cast<int>(title_px + panel_px * nrows + key_px));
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

}  // namespace engarde::run_figures_detail
