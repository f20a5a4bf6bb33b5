#pragma once
// What `engarde bench --out DIR` writes besides the printed table: every replayed cycle as
// DIR/cycles.csv, the table's figures as DIR/bench.json, and two figures in DIR/figures
// (docs/performance.md): the cycle time's distribution against issue 6's targets and IPOPT's
// cold solves of the same states, and the cost gap to IPOPT on the compared cycles.
#include <string>
#include <vector>

#include "engarde/control/rhc.hpp"
#include "engarde/estimation/estimator.hpp"

namespace engarde::cli {

/// @brief One replayed cycle.
struct BenchCycle {
  int run = 0, cycle = 0;
  double time_ms = 0.0;               ///< the cycle's simulation time
  double rhe_ms = 0.0, rhc_ms = 0.0;  ///< wall time of the estimator update and the RHC solve
  int iterations = 0, qp_iterations = 0;
  RhcStatus status = RhcStatus::kOptimal;
  bool compared = false;  ///< IPOPT solved this state cold and converged
  double ipopt_ms = 0.0, cost = 0.0, ipopt_cost = 0.0;
  double violation = 0.0, ipopt_violation = 0.0;
  bool within = false;  ///< cost within 1 % of IPOPT's, constraints as tight
  bool has_reference = false;  ///< IPOPT ran on this cycle (converged or not)
  double rhe_cpu_ms = 0.0, rhc_cpu_ms = 0.0;  ///< thread CPU time of the same two calls
  int rhe_iterations = 0;                     ///< the estimator's iterations (EstimatorSummary)
  EstimatorStatus rhe_status = EstimatorStatus::kPredicted;
};

/// @brief DIR/cycles.csv: one row per cycle, a header naming each column and its unit.
std::string bench_cycles_csv(const std::vector<BenchCycle>& cycles);

/// @brief The two figures into `dir`; returns the files written. Throws plot::FigureError when
/// gnuplot cannot draw them.
std::vector<std::string> write_bench_figures(const std::string& label, const std::string& controller,
                                             const std::vector<BenchCycle>& cycles, double t_int_ms,
                                             const std::string& dir);

}  // namespace engarde::cli
