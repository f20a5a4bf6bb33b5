#pragma once
// The subcommands of the engarde tool, one function each (apps/engarde/*_command.cpp).
#include <string>
#include <vector>

#include "engarde/io/scenario.hpp"
#include "engarde/simulation/simulator.hpp"
#include "engarde/report/study_merge.hpp"
#include "engarde/simulation/study.hpp"

namespace engarde::cli {

/// @brief `engarde study`; `shard` "I/N" runs only the runs whose index is I mod N (empty: the
/// Slurm array task's shard when SLURM_ARRAY_TASK_ID and _COUNT are set, else every run).
int study_command(const std::string& path, const std::vector<Override>& sets, const std::string& out_dir,
                  int jobs, bool resume, const std::string& shard);
/// @brief `engarde study merge DIR... --out OUT` (study_merge_command.cpp).
int study_merge_command(const std::vector<std::string>& dirs, const std::string& out_dir);
/// @brief runs.csv, summary.json (with the study's hash), the report on stdout and the figures
/// of `records` (runs.jsonl and study.json are the caller's).
void write_study_outputs(const StudyMeta& meta, const std::vector<RunRecord>& records, int total_runs,
                         bool interrupted, const std::string& out_dir);
/// @brief `engarde study --export INDEX`: OUT/run-INDEX.toml, the resolved scenario of one run
/// (its index as in runs.jsonl and runs.csv), for `engarde run`.
int study_export(const std::string& path, const std::vector<Override>& sets, const std::string& out_dir,
                 int index);

/// @brief After `run --out DIR`: DIR/figures/*, with `compare` (KEY=VALUE overrides) a second run
/// drawn beside the first, with `html` DIR/replay.html. Returns the exit code (figures_command.cpp).
int run_figures(const Scenario& s, const RunResult& r, const std::string& out_dir, bool html,
                const std::string& scenario_path, const std::vector<std::string>& sets,
                const std::vector<std::string>& compare);
/// @brief After `study --out DIR`: DIR/figures/*.
void study_figures(const StudySpec& spec, const std::vector<RunRecord>& records, const std::string& out_dir);

/// @brief `engarde bench`: replay and time every cycle of a scenario or a study variant
/// (bench_command.cpp, docs/performance.md).
struct BenchOptions {
  std::string variant = "rhe";  ///< the study variant to replay
  int attacks = 0;              ///< the first N attacks only (0: all)
  std::string solver;           ///< "sqp" or "ipopt" overrides controller.solver; empty keeps it
  int ipopt_every = 1;          ///< IPOPT cold reference on every K-th cycle (0: none)
  /// Also run each attack with sim.compute_delay = "measured" and (unless the scenario says so) "none".
  bool measured_delay = true;
  /// Name every compared cycle that misses IPOPT's optimum (cost, violation, status) and every
  /// cycle that fell back to the shifted plan, one line each on stderr.
  bool list_misses = false;
  /// Also write DIR/bench.json, DIR/cycles.csv and DIR/figures (empty: print only).
  std::string out;
  bool progress = true;
};
int bench_command(const std::string& path, const std::vector<Override>& sets, const BenchOptions& o);

}  // namespace engarde::cli
