// The figures of a study: estimation-error box plots per variant (paper Fig. 6), block rate with
// its 95 % interval, contact-time histogram, where and when the blades first met, solve times
// against the T_int budget.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <sstream>
#include <utility>

#include "engarde/report/study_output.hpp"
#include "engarde/viz/figures.hpp"
#include "engarde/viz/gnuplot.hpp"

namespace engarde {
namespace {

using plot::BoxStats;
using plot::Figure;
using plot::number;
using plot::quote;

// One colour per variant (then they repeat): ten, so that a study of up to ten variants (baselines.toml has nine) draws each in its own.
const char* kColours[] = {"#d62728", "#1f4fd6", "#2ca02c", "#ff7f0e", "#9467bd",
                          "#8c564b", "#17becf", "#e377c2", "#7f7f7f", "#bcbd22"};
constexpr int kColourCount = sizeof kColours / sizeof kColours[0];
const char* colour(int v) { return kColours[v % kColourCount]; }
// Medians are drawn in this colour alone, so tests can find them in the SVG.
constexpr const char* kMedianColour = "#111111";

struct VariantSamples {
  int runs = 0, valid = 0, blocked = 0;
  std::vector<double> joint[5], tip, base, rhe, rhc, cycle, contact_ms, undefended_ms, limit_ms, reached_ms;
  // Where the blades first met (ms before the undefended hit, mm up the attacker's blade), in
  // the runs blocked and in those hit after the meeting.
  std::vector<std::pair<double, double>> met_blocked, met_hit;
  // sim.replay_samples: the share of each run's perturbed replays that blocked, in %, for the
  // runs that blocked and for the others.
  std::vector<double> replays_kept, replays_turned;
};

std::vector<VariantSamples> collect(const StudySpec& spec, const std::vector<RunRecord>& records) {
  std::vector<VariantSamples> out(spec.variants.size());
  for (const RunRecord& r : records) {
    if (r.variant < 0 || r.variant >= static_cast<int>(out.size())) continue;
    VariantSamples& v = out[r.variant];
    ++v.runs;
    if (!r.error.empty()) continue;  // a failed run is not a defence either way
    ++v.valid;
    const RunMetrics& m = r.metrics;
    v.blocked += m.outcome == Outcome::kBlocked;
    for (int j = 0; j < 5; ++j)
      v.joint[j].insert(v.joint[j].end(), m.joint_error_samples_deg[j].begin(), m.joint_error_samples_deg[j].end());
    v.tip.insert(v.tip.end(), m.tip_error_samples_mm.begin(), m.tip_error_samples_mm.end());
    v.base.insert(v.base.end(), m.base_error_samples_mm.begin(), m.base_error_samples_mm.end());
    v.rhe.insert(v.rhe.end(), m.rhe_samples_ms.begin(), m.rhe_samples_ms.end());
    v.rhc.insert(v.rhc.end(), m.rhc_samples_ms.begin(), m.rhc_samples_ms.end());
    v.cycle.insert(v.cycle.end(), m.cycle_samples_ms.begin(), m.cycle_samples_ms.end());
    if (m.outcome == Outcome::kBlocked && m.contact_time_ms) v.contact_ms.push_back(*m.contact_time_ms);
    if (m.undefended_hit_time_ms) v.undefended_ms.push_back(*m.undefended_hit_time_ms);
    if (m.limit_earliest_block_ms) v.limit_ms.push_back(*m.limit_earliest_block_ms);
    if (m.reached_meet_ms) v.reached_ms.push_back(*m.reached_meet_ms);
    if (m.replays_computed && m.replays_samples > 0)
      (m.outcome == Outcome::kBlocked ? v.replays_kept : v.replays_turned)
          .push_back(100.0 * m.replays_blocked / m.replays_samples);
    if (m.first_touch && m.undefended_hit_time_ms && m.outcome != Outcome::kTimeout) {
      const std::pair<double, double> p{*m.undefended_hit_time_ms - m.first_touch->time_ms, m.first_touch->attacker_mm};
      (m.outcome == Outcome::kBlocked ? v.met_blocked : v.met_hit).push_back(p);
    }
  }
  return out;
}

// Box plots of groups (x = 1, 2, ...) with one box per variant side by side. `groups[g][v]` is
// the sample of group g and variant v. Returns the plot command; adds the datablocks to `fig`.
// With no sample in any group (a study of oracles, say, has no estimation errors), an empty
// panel that says so: `empty`, its note.
std::string box_panel(Figure* fig, const std::string& id, const StudySpec& spec,
                      const std::vector<std::vector<std::vector<double>>>& groups, bool* log_scale,
                      const std::string& empty) {
  size_t samples = 0;
  for (const auto& g : groups)
    for (const auto& v : g) samples += v.size();
  if (samples == 0) {
    *log_scale = false;
    // gnuplot refuses a plot of no points unless its y range is set.
    std::ostringstream cmd;
    cmd << "set label 10 " << quote(empty) << " at graph 0.5, graph 0.5 center font ',11'\n"
        << "set yrange [1:10]; unset ytics\nplot NaN notitle\nunset label 10; set autoscale y; set ytics\n";
    return cmd.str();
  }
  const int V = static_cast<int>(spec.variants.size());
  const double slot = 0.8 / V;
  double max_q3 = 0.0, max_all = 0.0, min_median = 1e300;
  std::vector<std::ostringstream> boxes(V), outliers(V);
  for (size_t g = 0; g < groups.size(); ++g)
    for (int v = 0; v < V; ++v) {
      const BoxStats b = plot::box_stats(groups[g][v]);
      if (b.n == 0) continue;
      const double x = g + 1 + (v - 0.5 * (V - 1)) * slot;
      boxes[v] << x << " " << number(b.q1) << " " << number(b.whisker_low) << " " << number(b.whisker_high) << " "
               << number(b.q3) << " " << number(b.median) << " " << b.n << "\n";
      for (double o : b.outliers) outliers[v] << x << " " << number(o) << "\n";
      max_q3 = std::max(max_q3, b.q3);
      max_all = std::max({max_all, b.whisker_high, b.outliers.empty() ? 0.0 : b.outliers.back()});
      if (b.median > 0) min_median = std::min(min_median, b.median);
    }
  // Lost-track outliers can be 100 times the typical error: a log axis keeps both readable.
  *log_scale = max_q3 > 0 && max_all > 20 * max_q3 && min_median < 1e300;
  std::ostringstream cmd;
  cmd << "set boxwidth " << 0.85 * slot << " absolute\n";
  if (*log_scale) cmd << "set logscale y\n";
  cmd << "plot ";
  for (int v = 0; v < V; ++v) {
    const std::string bx = "box" + id + "_" + std::to_string(v), ol = "out" + id + "_" + std::to_string(v);
    fig->data.push_back({bx, boxes[v].str()});
    fig->data.push_back({ol, outliers[v].str().empty() ? "NaN NaN\n" : outliers[v].str()});
    if (v) cmd << ", \\\n     ";
    cmd << "$" << bx << " using 1:2:3:4:5 with candlesticks whiskerbars 0.5 fs solid 0.25 lw 1.5 lc rgb '"
        << colour(v) << "' title " << quote(spec.variants[v].name) << ", \\\n     $" << bx
        << " using 1:6:6:6:6 with candlesticks lw 3 lc rgb '" << kMedianColour << "' notitle, \\\n     $" << ol
        << " using 1:2 with points pt 6 ps 0.6 lc rgb '" << colour(v) << "' notitle";
  }
  cmd << "\nunset logscale y\n";
  return cmd.str();
}

Figure error_boxes(const StudySpec& spec, const std::vector<VariantSamples>& vs) {
  Figure fig("error_boxes", 1400, 620);
  const int V = static_cast<int>(vs.size());
  std::vector<std::vector<std::vector<double>>> joints(5, std::vector<std::vector<double>>(V)),
      points(2, std::vector<std::vector<double>>(V));
  int samples = 0;
  for (int v = 0; v < V; ++v) {
    for (int j = 0; j < 5; ++j) joints[j][v] = vs[v].joint[j];
    points[0][v] = vs[v].tip;
    points[1][v] = vs[v].base;
    samples += static_cast<int>(vs[v].tip.size());
  }
  std::ostringstream b;
  b << "set multiplot layout 1,2 title "
    << quote("Estimation error per variant: " + spec.name + " (" + std::to_string(samples) +
             " estimator cycles; box = quartiles, bar = median, whiskers = 1.5 IQR, circles = outliers)")
    << " font ',13'\n"
    << "set grid ytics lc rgb '#eeeeee'; set key top left font ',10'; set style fill solid 0.25; set format y '%g'\n";
  bool log_scale = false;
  b << "set title \"attacker's joint angles\" font ',12'; set xrange [0.4:5.6]\n"
    << "set xtics ('theta_1' 1, 'theta_2' 2, 'theta_3' 3, 'theta_4' 4, 'theta_5' 5)\n"
    << "set ylabel 'estimation error (deg)'; set xlabel 'joint'\n";
  const std::string none = "no estimation errors:\nno variant ran an estimator\n(the oracle and the static defender have none)";
  b << box_panel(&fig, "j", spec, joints, &log_scale, none);
  b << "set title \"attacker's sword\" font ',12'; set xrange [0.4:2.6]; set xtics ('tip' 1, 'base' 2)\n"
    << "set ylabel 'estimation error (mm)'; set xlabel 'point'\n";
  b << box_panel(&fig, "p", spec, points, &log_scale, none);
  b << "unset multiplot\n";
  fig.body = b.str();
  return fig;
}

Figure block_rate(const StudySpec& spec, const std::vector<VariantSamples>& vs) {
  const int V = static_cast<int>(vs.size());
  Figure fig("block_rate", std::max(700, 220 * V), 560);
  std::ostringstream data, tics;
  for (int v = 0; v < V; ++v) {
    const auto ci = wilson95(vs[v].blocked, vs[v].valid);
    const double rate = vs[v].valid ? 100.0 * vs[v].blocked / vs[v].valid : 0.0;
    data << v + 1 << " " << number(rate) << " " << number(100 * ci.first) << " " << number(100 * ci.second) << " "
         << vs[v].blocked << " " << vs[v].valid << "\n";
    tics << (v ? ", " : "") << quote(spec.variants[v].name) << " " << v + 1;
  }
  fig.data.push_back({"rate", data.str()});
  std::ostringstream b;
  b << "set title " << quote("Block rate per variant: " + spec.name + " (bars: 95 % Wilson interval)") << " font ',13'\n"
    << "set yrange [0:110]; set xrange [0.4:" << V + 0.6 << "]; set xtics (" << tics.str() << ")\n"
    << "set ylabel 'attacks blocked (%)'; set xlabel 'variant'; set grid ytics lc rgb '#eeeeee'\n"
    << "set boxwidth 0.5; set style fill solid 0.35; set key top left font ',10'\n"
    << "plot $rate using 1:2 with boxes lc rgb '#1f4fd6' title 'block rate', \\\n"
    << "     $rate using 1:2:3:4 with yerrorbars pt 7 ps 0.8 lw 2 lc rgb 'black' title '95 % interval', \\\n"
    << "     $rate using 1:(($4)+4):(sprintf('%d of %d', $5, $6)) with labels font ',10' notitle\n";
  fig.body = b.str();
  return fig;
}

Figure contact_time(const StudySpec& spec, const std::vector<VariantSamples>& vs) {
  Figure fig("contact_time", 1000, 560);
  const int V = static_cast<int>(vs.size());
  const double bin = 10.0;
  double t_max = bin;
  for (const auto& v : vs) {
    for (double t : v.contact_ms) t_max = std::max(t_max, t);
    for (double t : v.undefended_ms) t_max = std::max(t_max, t);
  }
  const int bins = static_cast<int>(std::ceil(t_max / bin)) + 1;
  int tallest = 1;  // the largest count of a bin, for the y axis's ticks
  auto histogram = [&](const std::vector<double>& xs, double offset) {
    std::vector<int> c(bins, 0);
    for (double t : xs) ++c[std::clamp(static_cast<int>(t / bin), 0, bins - 1)];
    for (int n : c) tallest = std::max(tallest, n);
    std::ostringstream os;
    for (int i = 0; i < bins; ++i) os << (i + 0.5) * bin + offset << " " << c[i] << "\n";
    return os.str();
  };
  // Every variant faces the same attacks: the first variant's undefended hits and limits suffice.
  const std::string undefended = histogram(vs.empty() ? std::vector<double>{} : vs[0].undefended_ms, 0.0);
  const std::string limit = histogram(vs.empty() ? std::vector<double>{} : vs[0].limit_ms, 0.0);
  const std::string reached = histogram(vs.empty() ? std::vector<double>{} : vs[0].reached_ms, 0.0);
  std::vector<std::string> bars(V);
  for (int v = 0; v < V; ++v) {
    const double offset = (v - 0.5 * (V - 1)) * 0.8 * bin / V;
    bars[v] = histogram(vs[v].contact_ms, offset);
  }
  std::ostringstream b;
  b << "set title " << quote("Contact time of the blocked attacks: " + spec.name + " (bins of 10 ms)") << " font ',13'\n"
    << "set xlabel 'time from the start of the attack (ms)'; set ylabel 'attacks'; set grid ytics lc rgb '#eeeeee'\n"
    // Head room over the tallest bin for the key, which would otherwise sit on the bars.
    << "set xrange [0:" << bins * bin << "]; set yrange [0:" << std::ceil(1.8 * tallest) << "]; set ytics "
    << std::max(1, (tallest + 9) / 10) << "; set key top right font ',10'\n"
    << "set style fill solid 0.5; set boxwidth " << 0.8 * bin / V << " absolute\n"
    << "plot ";
  for (int v = 0; v < V; ++v) {
    // (Appended, not inserted: GCC 12 -O3 warns of a false overlap in "h" + to_string(v).)
    std::string name = "h";
    name += std::to_string(v);
    fig.data.push_back({name, bars[v]});
    b << "$h" << v << " using 1:2 with boxes lc rgb '" << colour(v) << "' title "
      << quote(spec.variants[v].name + ": " + std::to_string(vs[v].contact_ms.size()) + " blocked") << ", \\\n     ";
  }
  fig.data.push_back({"und", undefended});
  b << "$und using ($1-" << 0.5 * bin << "):2 with steps lw 2 dt 2 lc rgb '#555555' title 'when the attack would hit an undefended target'";
  if (!vs.empty() && !vs[0].limit_ms.empty()) {
    fig.data.push_back({"lim", limit});
    b << ", \\\n     $lim using ($1-" << 0.5 * bin << "):2 with steps lw 2 dt 3 lc rgb '#000000' title "
      << quote("the earliest any defender could meet the blade (physical limit)");
  }
  if (!vs.empty() && !vs[0].reached_ms.empty()) {  // sim.reach_samples: a meeting that happens
    fig.data.push_back({"rea", reached});
    b << ", \\\n     $rea using ($1-" << 0.5 * bin << "):2 with steps lw 2 lc rgb '#000000' title "
      << quote("the earliest one constant command met it (sim.reach_samples)");
  }
  b << "\n";
  fig.body = b.str();
  return fig;
}

// Where and when the blades first met, one point per run that met: how long before the same
// attack would have hit a still defender (x) and how far up the attacker's blade (y, its point at
// the sword's length); filled for the runs blocked, open for those hit after the meeting
// (docs/referee.md, "Where the blades met").
Figure meetings(const StudySpec& spec, const std::vector<VariantSamples>& vs) {
  Figure fig("meetings", 1000, 620);
  const int V = static_cast<int>(vs.size());
  std::ostringstream b;
  b << "set title " << quote("Where the blades first met: " + spec.name + "\nfilled: blocked; open: hit after the meeting")
    << " font ',12'\n"
    << "set xlabel 'first touch, ms before the attack would hit a still defender'\n"
    << "set ylabel 'first touch, mm up the attacker''s blade from its base'\n"
    << "set grid lc rgb '#eeeeee'; set key outside right top font ',10'\n";
  size_t points = 0;
  std::ostringstream plots;
  for (int v = 0; v < V; ++v)
    for (int k = 0; k < 2; ++k) {
      const auto& pts = k == 0 ? vs[v].met_blocked : vs[v].met_hit;
      if (pts.empty()) continue;
      points += pts.size();
      std::ostringstream d;
      for (const auto& [x, y] : pts) d << number(x) << " " << number(y) << "\n";
      std::string name = k == 0 ? "mb" : "mh";
      name += std::to_string(v);
      fig.data.push_back({name, d.str()});
      plots << (plots.tellp() > 0 ? ", \\\n     " : "") << "$" << name << " using 1:2 with points pt "
            << (k == 0 ? 7 : 6) << " ps 0.9 lc rgb '" << colour(v) << "' title "
            << quote(spec.variants[v].name + (k == 0 ? ": blocked, " : ": hit, ") + std::to_string(pts.size()));
    }
  if (points == 0) {
    b << "set label 10 'the blades met in no run' at graph 0.5, graph 0.5 center font ',11'\n"
      << "set xrange [0:1]; set yrange [0:1]; unset xtics; unset ytics\nplot NaN notitle\n";
  } else {
    b << "set yrange [0:*]\nplot " << plots.str() << "\n";
  }
  fig.body = b.str();
  return fig;
}

Figure solve_time(const StudySpec& spec, const std::vector<VariantSamples>& vs, double budget_ms) {
  Figure fig("solve_time", 1100, 600);
  const int V = static_cast<int>(vs.size());
  std::vector<std::vector<std::vector<double>>> groups(3, std::vector<std::vector<double>>(V));
  std::string over;
  for (int v = 0; v < V; ++v) {
    groups[0][v] = vs[v].rhe;
    groups[1][v] = vs[v].rhc;
    groups[2][v] = vs[v].cycle;
    int n_over = 0;
    for (double t : vs[v].cycle) n_over += t > budget_ms;
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s%s: %d of %zu cycles over budget", v ? "; " : "", spec.variants[v].name.c_str(),
                  n_over, vs[v].cycle.size());
    over += buf;
  }
  // Solve times span orders of magnitude: always a log axis.
  for (auto& g : groups)
    for (auto& s : g)
      for (double& t : s) t = std::max(t, 1e-3);
  std::ostringstream b;
  bool log_scale = false;
  b << "set title " << quote("Solve time per cycle against the T_int budget: " + spec.name + "\n" + over)
    << " font ',12'\n"
    << "set ylabel 'wall time per cycle (ms, log scale)'; set xlabel 'stage'; set grid ytics lc rgb '#eeeeee'\n"
    << "set xrange [0.4:3.6]; set xtics ('estimator (RHE)' 1, 'controller (RHC)' 2, 'whole cycle' 3)\n"
    << "set logscale y; set key top left font ',10'\n"
    << "set arrow 1 from graph 0, first " << budget_ms << " to graph 1, first " << budget_ms
    << " nohead lw 2 dt 2 lc rgb '#d62728'\n"
    << "set label 1 " << quote("budget T_int = " + number(budget_ms) + " ms") << " at graph 0.99, first "
    << budget_ms * 1.5 << " right textcolor rgb '#d62728'\n";
  std::string panel = box_panel(&fig, "t", spec, groups, &log_scale,
                                "no solve times:\nno variant ran the estimator or the controller");
  // box_panel sets and clears its own log scale; this figure keeps one throughout.
  const std::string unset = "unset logscale y\n";
  if (auto pos = panel.rfind(unset); pos != std::string::npos) panel.erase(pos, unset.size());
  b << "set logscale y\n" << panel;
  fig.body = b.str();
  return fig;
}

}  // namespace

// The perturbed replays (sim.replay_samples; docs/referee.md, "How near the other outcome"): per
// variant, the share of each run's replays that blocked, for the runs that blocked and for the
// others. Drawn only when some run was replayed.
Figure replays(const StudySpec& spec, const std::vector<VariantSamples>& vs) {
  Figure fig("replays", 1000, 560);
  const int V = static_cast<int>(vs.size());
  std::vector<std::vector<std::vector<double>>> groups(2, std::vector<std::vector<double>>(V));
  for (int v = 0; v < V; ++v) {
    groups[0][v] = vs[v].replays_kept;
    groups[1][v] = vs[v].replays_turned;
  }
  std::ostringstream b;
  b << "set title " << quote("Perturbed replays: " + spec.name + " (box = quartiles, bar = median, whiskers = 1.5 IQR)")
    << " font ',13'\n"
    << "set grid ytics lc rgb '#eeeeee'; set key top right font ',10'; set style fill solid 0.25\n"
    << "set xrange [0.4:2.6]; set yrange [-5:110]\n"
    << "set xtics ('runs that blocked' 1, 'runs that did not' 2)\n"
    << "set ylabel 'replays of the run that blocked (%)'; set xlabel ''\n";
  bool log_scale = false;
  b << box_panel(&fig, "r", spec, groups, &log_scale, "no run was replayed");
  fig.body = b.str();
  return fig;
}

// The perturbed replays' offset effect (OffsetEffect; docs/referee.md, "Which way the blocking
// replays moved"): one row per variant with a compared run, the runs that blocked on the left and
// the others on the right; per joint, the mean over the runs of how much faster the blocking
// replays drove it, with two standard errors, against the stretch after the reaction.
Figure replay_offsets(const StudySpec& spec, const std::vector<RunRecord>& records) {
  std::vector<std::pair<int, std::array<std::vector<OffsetEffectStat>, 2>>> rows;
  for (int v = 0; v < static_cast<int>(spec.variants.size()); ++v) {
    auto e = replay_offset_effect(records, v);
    if (!e[0].empty() || !e[1].empty()) rows.emplace_back(v, std::move(e));
  }
  const double title_px = 60, panel_px = 300;
  Figure fig("replay_offsets", 1200, static_cast<int>(title_px + panel_px * std::max<size_t>(rows.size(), 1)));
  const double H = fig.height_px;
  std::ostringstream b;
  b << "set multiplot title "
    << quote("Which way the blocking replays moved: " + spec.name +
             "\nmean over the runs of the blocking replays' offset minus the others', toward the run's command (bars: 2 standard errors)")
    << " font ',12'\n";
  for (size_t row = 0; row < rows.size(); ++row)
    for (int g = 0; g < 2; ++g) {
      const std::vector<OffsetEffectStat>& e = rows[row].second[g];
      const std::string who = spec.variants[rows[row].first].name + (g == 0 ? ": runs that blocked" : ": runs that did not");
      b << "set origin " << number(0.5 * g) << "," << number(1.0 - (title_px + panel_px * (row + 1)) / H) << "\n"
        << "set size 0.5," << number(panel_px / H) << "\n"
        << "set grid lc rgb '#eeeeee'; set key outside right top font ',9'; set xzeroaxis lt -1\n"
        << "set xlabel 'stretch, ms after the reaction' font ',10'; set ylabel 'faster (share of speed limit)' font ',10'\n";
      if (e.empty()) {
        b << "set title " << quote(who + " (fewer than " + std::to_string(kOffsetEffectMinRuns) + " runs compared)")
          << " font ',11'\n"
          << "set xrange [0:1]; set yrange [-1:1]\nplot NaN notitle\n";
        continue;
      }
      b << "set title " << quote(who + ", " + std::to_string(e.front().runs) + " compared") << " font ',11'\n"
        << "set xrange [" << number(e.front().from_ms) << ":" << number(e.back().to_ms) << "]; set yrange [*:*]\n";
      std::ostringstream plots;
      for (int j = 0; j < kJoints; ++j) {
        std::ostringstream d;
        for (const OffsetEffectStat& f : e) {
          const double se = f.t[j] != 0.0 ? std::abs(f.mean[j] / f.t[j]) : 0.0;
          const double x = 0.5 * (f.from_ms + f.to_ms) + (j - 2.5) * 0.06 * (f.to_ms - f.from_ms);
          d << number(x) << " " << number(f.mean[j]) << " " << number(2 * se) << "\n";
        }
        const std::string name = "ro" + std::to_string(row) + "_" + std::to_string(g) + "_" + std::to_string(j);
        fig.data.push_back({name, d.str()});
        plots << (j ? ", \\\n     " : "") << "$" << name << " using 1:2:3 with yerrorlines lw 1.5 pt 7 ps 0.6 lc rgb '"
              << colour(j) << "' title 'J" << j + 1 << "'";
      }
      b << "plot " << plots.str() << "\n";
    }
  if (rows.empty()) b << "set label 10 'no run compared' at screen 0.5, screen 0.5 center\nplot NaN notitle\n";
  b << "unset multiplot\n";
  fig.body = b.str();
  return fig;
}

// Every run's outcome, one cell per attack (column) and variant (row): blocked, hit after the
// blades met, not blocked without a meeting, failed, or no run. The attacks are ordered by how
// many variants block them, the fewest first, so the attacks no defender blocks stand at the left
// and each variant's row shows which of the hard ones it gets (docs/studies.md, "Comparing two
// defenders").
struct OutcomeCode {
  const char* colour;
  const char* name;
};
// The cells' codes, 0 to 4, with their colour and their name in the key.
constexpr OutcomeCode kOutcome[5] = {{"white", "no run"},
                                     {"#d62728", "run failed"},
                                     {"#d9d9d9", "not blocked, no meeting"},
                                     {"#ff9f40", "hit after the blades met"},
                                     {"#1f4fd6", "blocked"}};

Figure outcomes(const StudySpec& spec, const std::vector<RunRecord>& records) {
  const int V = static_cast<int>(spec.variants.size());
  std::map<int, std::vector<int>> cell;  // attack -> per variant: 0 no run, 1 failed, 2-4 below
  for (const RunRecord& r : records) {
    if (r.variant < 0 || r.variant >= V) continue;
    auto& row = cell.try_emplace(r.attack, V, 0).first->second;
    const RunMetrics& m = r.metrics;
    row[r.variant] = !r.error.empty()                 ? 1
                     : m.outcome == Outcome::kBlocked ? 4
                     : m.contact_time_ms              ? 3
                                                      : 2;
  }
  std::vector<std::pair<int, int>> order;  // (variants blocking, attack)
  for (const auto& [attack, row] : cell)
    order.emplace_back(static_cast<int>(std::count(row.begin(), row.end(), 4)), attack);
  std::sort(order.begin(), order.end());
  const int A = static_cast<int>(order.size());
  Figure fig("outcomes", 1400, 150 + 24 * std::max(V, 1));
  std::ostringstream data, tics;
  // gnuplot draws an image of at least 2 x 2 cells: a study of one attack repeats its column
  // just outside the x range, so the one column is still drawn.
  for (int i = 0; i < std::max(A, 2) && A > 0; ++i)
    for (int v = 0; v < V; ++v)
      data << i + 1 << " " << V - v << " " << cell[order[std::min(i, A - 1)].second][v] << "\n";
  for (int v = 0; v < V; ++v) tics << (v ? ", " : "") << quote(spec.variants[v].name) << " " << V - v;
  fig.data.push_back({"outcome", data.str()});
  // The title counts what the table's `together` line does: the attacks none of the variants that
  // are not a baseline blocks (all variants when fewer than two are not).
  const Coverage together = defenders_together(spec, records);
  const std::string none =
      together.variants.empty()
          ? std::to_string(std::count_if(order.begin(), order.end(), [](const auto& o) { return o.first == 0; })) +
                " blocked by no variant"
          : std::to_string(together.blocked_by_none.size()) + " blocked by none of the " +
                std::to_string(together.variants.size()) + " that are not a baseline";
  std::ostringstream b;
  const int step = A <= 10 ? 1 : A <= 40 ? 5 : A <= 100 ? 10 : A <= 400 ? 50 : 100 * ((A + 799) / 800);
  b << "set title " << quote("Outcome per attack and variant: " + spec.name + " (" + std::to_string(A) +
                             (A == 1 ? " attack, " : " attacks, ") + none + ")")
    << " font ',13'\n"
    << "set xrange [0.5:" << A + 0.5 << "]; set yrange [0.5:" << V + 0.5 << "]\n"
    << "set ytics (" << tics.str() << ") font ',9'; set xtics " << step << " out font ',9'\n"
    << "set xlabel 'attacks, ordered by how many variants block them (fewest first)'\n"
    << "set palette defined (";
  for (int c = 0; c < 5; ++c) b << (c ? ", " : "") << c << " '" << kOutcome[c].colour << "'";
  b << "); set cbrange [0:4]\n"
    << "unset colorbox; set bmargin 6; set key at screen 0.5, screen 0.015 center bottom horizontal font ',10'\n"
    << "plot $outcome using 1:2:3 with image notitle";
  for (int c = 4; c >= 1; --c)  // the key, blocked first
    b << ", \\\n     NaN with boxes fs solid lc rgb '" << kOutcome[c].colour << "' title '" << kOutcome[c].name << "'";
  b << "\n";
  fig.body = b.str();
  return fig;
}

std::vector<std::string> write_study_figures(const StudySpec& spec, const std::vector<RunRecord>& records,
                                             const std::string& dir) {
  std::filesystem::create_directories(dir);
  const std::vector<VariantSamples> vs = collect(spec, records);
  double budget_ms = 15.0;
  try {
    budget_ms = 1e3 * load_scenario(spec.scenario, spec.set).defender.t_int;
  } catch (const std::exception&) {
    // The study's scenario was readable when the study ran; fall back to Table I's T_int.
  }
  std::vector<std::string> written;
  for (const Figure& f : {error_boxes(spec, vs), block_rate(spec, vs), contact_time(spec, vs), meetings(spec, vs),
                          solve_time(spec, vs, budget_ms)}) {
    plot::render(f, dir);
    written.push_back(dir + "/" + f.name + ".svg");
    written.push_back(dir + "/" + f.name + ".png");
  }
  if (spec.variants.size() >= 2) {  // one variant's outcomes are its block rate
    const Figure f = outcomes(spec, records);
    plot::render(f, dir);
    written.push_back(dir + "/" + f.name + ".svg");
    written.push_back(dir + "/" + f.name + ".png");
  }
  const bool replayed = std::any_of(vs.begin(), vs.end(), [](const VariantSamples& v) {
    return !v.replays_kept.empty() || !v.replays_turned.empty();
  });
  if (replayed) {
    for (const Figure& f : {replays(spec, vs), replay_offsets(spec, records)}) {
      plot::render(f, dir);
      written.push_back(dir + "/" + f.name + ".svg");
      written.push_back(dir + "/" + f.name + ".png");
    }
  }
  return written;
}

}  // namespace engarde
