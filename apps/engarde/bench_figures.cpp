#include "bench_figures.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include "engarde/viz/gnuplot.hpp"

namespace engarde::cli {
namespace {

using plot::number;
using plot::quote;

// The empirical distribution function of `v` as "x F" rows: F = i / n at the i-th smallest.
std::string cdf(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  std::ostringstream o;
  const double n = static_cast<double>(v.size());
  for (size_t i = 0; i < v.size(); ++i) o << v[i] << ' ' << (i + 1) / n << '\n';
  return o.str();
}

plot::Figure cycle_time(const std::string& label, const std::string& controller,
                        const std::vector<BenchCycle>& cycles, double t_int_ms) {
  plot::Figure f("cycle_time", 1100, 650);
  std::vector<double> cyc, ipopt;
  for (const BenchCycle& c : cycles) {
    cyc.push_back(std::max(1e-3, c.rhe_ms + c.rhc_ms));
    if (c.has_reference) ipopt.push_back(std::max(1e-3, c.ipopt_ms));
  }
  f.data.push_back({"cyc", cdf(cyc)});
  // Whole decades from the fastest cycle to the slowest IPOPT solve, with the targets (0.5 ms)
  // and twice T_int always in view.
  double x_lo = 0.3, x_hi = 2.0 * t_int_ms;
  for (double t : cyc) x_lo = std::min(x_lo, t), x_hi = std::max(x_hi, t);
  for (double t : ipopt) x_hi = std::max(x_hi, t);
  x_lo = std::pow(10.0, std::floor(std::log10(x_lo)));
  x_hi = std::pow(10.0, std::ceil(std::log10(x_hi)));
  std::ostringstream b;
  b << "set title " << quote("Cycle time (RHE + RHC) over " + std::to_string(cyc.size()) + " replayed cycles: " + label)
    << " font ',12'\n"
    << "set xlabel 'wall time (ms, log scale)'; set ylabel 'fraction of cycles at most this long'\n"
    << "set logscale x; set xrange [" << x_lo << ":" << x_hi << "]; set yrange [0:1.02]\n"
    << "set grid xtics ytics mxtics lc rgb '#eeeeee'; set key bottom right font ',10'\n"
    // Issue 6's targets as the two points the curve must pass left of.
    << "set object 1 circle at first 0.5, first 0.5 size screen 0.006 fc rgb '#d62728' fs solid front\n"
    << "set object 2 circle at first 1.5, first 0.99 size screen 0.006 fc rgb '#d62728' fs solid front\n"
    << "set label 1 'target: median <= 0.5 ms' at first 0.5, first 0.5 offset 1,-1 textcolor rgb '#d62728'\n"
    << "set label 2 'target: p99 <= 1.5 ms' at first 1.5, first 0.99 offset 1,-1 textcolor rgb '#d62728'\n"
    << "set arrow 1 from first " << t_int_ms << ", graph 0 to first " << t_int_ms
    << ", graph 1 nohead dt 2 lw 2 lc rgb '#555555'\n"
    << "set label 3 " << quote("T_int = " + number(t_int_ms) + " ms") << " at first " << t_int_ms
    << ", graph 0.3 offset 0.5,0 textcolor rgb '#555555'\n"
    << "plot $cyc using 1:2 with steps lw 2 lc rgb '#1f77b4' title " << quote("controller: " + controller);
  if (!ipopt.empty()) {
    f.data.push_back({"ipopt", cdf(ipopt)});
    b << ", \\\n     $ipopt using 1:2 with steps lw 2 lc rgb '#ff7f0e' title "
      << quote("IPOPT from a cold start, the same states (" + std::to_string(ipopt.size()) + " cycles)");
  }
  b << "\n";
  f.body = b.str();
  return f;
}

plot::Figure cost_gap(const std::string& label, const std::vector<BenchCycle>& cycles) {
  plot::Figure f("cost_gap", 1100, 650);
  constexpr double lo = -10.0, hi = 10.0;  // %, the axis; gaps beyond it sit at its ends
  std::vector<double> gap;
  int within = 0, below = 0, above = 0, looser = 0;
  for (const BenchCycle& c : cycles) {
    if (!c.compared) continue;
    const double g = 100.0 * (c.cost - c.ipopt_cost) / std::max(1e-9, std::abs(c.ipopt_cost));
    below += g < lo;
    above += g > hi;
    gap.push_back(std::clamp(g, lo, hi));
    within += c.within;
    looser += c.violation > 1e-6 + c.ipopt_violation;
  }
  f.data.push_back({"gap", cdf(gap)});
  const int n = static_cast<int>(gap.size());
  char head[400];
  std::snprintf(head, sizeof head,
                "Cost against IPOPT's converged optimum from the same state: %s\n"
                "within 1 %% with constraints as tight: %d of %d compared cycles (%.1f %%)\n"
                "drawn at the axis' ends: %d below -10 %%, %d above +10 %%; %d with a looser "
                "constraint than IPOPT's",
                label.c_str(), within, n, n ? 100.0 * within / n : 0.0, below, above, looser);
  std::ostringstream b;
  b << "set title " << quote(head) << " font ',12'\n"
    << "set xlabel '(cost - IPOPT cost) / |IPOPT cost| (%)'; set ylabel 'fraction of compared cycles'\n"
    << "set xrange [" << lo << ":" << hi << "]; set yrange [0:1.02]\n"
    << "set grid xtics ytics lc rgb '#eeeeee'; set key bottom right font ',10'\n"
    << "set arrow 1 from first 1, graph 0 to first 1, graph 1 nohead dt 2 lw 2 lc rgb '#d62728'\n"
    << "set arrow 2 from graph 0, first 0.95 to graph 1, first 0.95 nohead dt 3 lw 1 lc rgb '#d62728'\n"
    << "set label 1 'within 1 %' at first 1, graph 0.05 offset 0.5,0 textcolor rgb '#d62728'\n"
    << "set label 2 'target: 95 % of cycles' at graph 0.02, first 0.95 offset 0,-1 textcolor rgb '#d62728'\n"
    << "plot $gap using 1:2 with steps lw 2 lc rgb '#1f77b4' title 'controller'\n";
  f.body = b.str();
  return f;
}

}  // namespace

std::string bench_cycles_csv(const std::vector<BenchCycle>& cycles) {
  std::ostringstream o;
  o.precision(10);  // enough to tell a cost 1e-6 above IPOPT's from an equal one
  o << "run,cycle,time_ms,rhe_ms,rhc_ms,iterations,qp_iterations,status,ipopt_ms,cost,ipopt_cost,"
       "violation_mm,ipopt_violation_mm,within\n";
  for (const BenchCycle& c : cycles) {
    o << c.run << ',' << c.cycle << ',' << c.time_ms << ',' << c.rhe_ms << ',' << c.rhc_ms << ','
      << c.iterations << ',' << c.qp_iterations << ',' << to_string(c.status) << ',';
    // IPOPT's columns stay empty on the cycles it did not solve (or did not converge on).
    if (c.has_reference) o << c.ipopt_ms;
    o << ',' << c.cost << ',';
    if (c.compared) o << c.ipopt_cost;
    o << ',' << c.violation << ',';
    if (c.compared) o << c.ipopt_violation;
    o << ',';
    if (c.compared) o << (c.within ? 1 : 0);
    o << '\n';
  }
  return o.str();
}

std::vector<std::string> write_bench_figures(const std::string& label, const std::string& controller,
                                             const std::vector<BenchCycle>& cycles, double t_int_ms,
                                             const std::string& dir) {
  if (cycles.empty()) return {};  // nothing replayed (a defender without the RHC)
  std::filesystem::create_directories(dir);
  std::vector<plot::Figure> figs = {cycle_time(label, controller, cycles, t_int_ms)};
  bool any_compared = false;
  for (const BenchCycle& c : cycles) any_compared = any_compared || c.compared;
  if (any_compared) figs.push_back(cost_gap(label, cycles));
  std::vector<std::string> written;
  for (const plot::Figure& f : figs) {
    plot::render(f, dir);
    written.push_back(dir + "/" + f.name + ".svg");
    written.push_back(dir + "/" + f.name + ".png");
  }
  return written;
}

}  // namespace engarde::cli
