// The defender servo's scale over one physics run (docs/referee.md, "The servo's scale"): after
// each step from the reaction to the first contact, the share of the acceleration the command
// asked for that the torque limits let through (log scale), coloured by the joint whose limit
// set it.
#include <sstream>

#include "run_figures_detail.hpp"

namespace engarde::run_figures_detail {

Figure servo_figure(const Scenario& s, const RunResult& r) {
  Figure fig("servo", 1200, 520);
  // One datablock per limiting joint (0: none scaled down), so that each gets its colour and key.
  std::ostringstream rows[kJoints + 1];
  int count[kJoints + 1] = {0};
  for (size_t k = 0; k < r.servo_scales.size(); ++k) {
    const ServoScale& sc = r.servo_scales[k];
    const int g = sc.joint + 1;
    rows[g] << number(1e3 * r.servo_times[k]) << " " << number(std::max(sc.scale, 1e-4)) << "\n";
    ++count[g];
  }
  static const char* kColours[kJoints + 1] = {"#999999", "#1f77b4", "#2ca02c", "#9467bd",
                                              "#ff7f0e", "#d62728", "#8c564b"};
  std::ostringstream b;
  b << "set title " << quote("Defender servo: the share of the acceleration asked that the torques allow, " +
                             s.name + ", " + outcome_text(r)) << " font ',13'\n"
    << "set xlabel 'time (ms)'; set ylabel 'scale s (log)'; set logscale y; set yrange [1e-3:1.5]\n"
    << "set grid lc rgb '#eeeeee'; set key bottom right font ',10'\n";
  if (r.contact_time)
    b << "set arrow from " << number(1e3 * *r.contact_time) << ", graph 0 to " << number(1e3 * *r.contact_time)
      << ", graph 1 nohead dt 2 lc rgb '#555555'\n"
      << "set label 'blades met' at " << number(1e3 * *r.contact_time) << ", graph 0.6 offset 0.5,0 font ',10'\n";
  b << "plot ";
  bool first = true;
  for (int g = 0; g <= kJoints; ++g) {
    if (count[g] == 0) continue;
    // (Appended, not concatenated: GCC 12 -O3 warns of a false overlap in "s" + to_string(g).)
    std::string name = "s";
    name += std::to_string(g);
    fig.data.push_back({name, rows[g].str()});
    if (!first) b << ", \\\n     ";
    first = false;
    std::string title = "not scaled down";
    if (g > 0) {
      title = "joint ";
      title += std::to_string(g);
      title += "'s torque set it";
    }
    title += " (";
    title += std::to_string(count[g]);
    title += " steps)";
    b << "$" << name << " using 1:2 with points pt 7 ps 0.5 lc rgb '" << kColours[g] << "' title " << quote(title);
  }
  b << "\n";
  fig.body = b.str();
  return fig;
}

}  // namespace engarde::run_figures_detail
