#pragma once
/// @file study_output.hpp
/// @brief What `engarde study` writes: runs.jsonl (one record per line, appended as runs
/// finish, read back by --resume), runs.csv (one row per run and variant) and summary.json (per
/// variant: block rate with a 95 % interval, contact times, estimation errors, solve times,
/// failed solves). docs/studies.md lists the fields.
#include <array>
#include <string>
#include <vector>

#include "engarde/report/paired.hpp"
#include "engarde/simulation/study.hpp"

namespace engarde {


std::string runs_csv(const StudySpec& spec, const std::vector<RunRecord>& records);
std::string study_summary_json(const StudySpec& spec, const std::vector<RunRecord>& records,
                               int total_runs, bool interrupted);
/// @brief The table `engarde study` prints: one line per variant.
std::string study_report(const StudySpec& spec, const std::vector<RunRecord>& records, int total_runs);

/// @brief The perturbed replays' offset effect over one stretch of a variant's runs
/// (OffsetEffect, summary.json replays.faster): the runs compared, and per joint the mean over
/// them and its t (the mean over its standard error; 0 with fewer than 2 runs or none apart).
struct OffsetEffectStat {
  double from_ms = 0.0, to_ms = 0.0;  ///< the stretch, ms after the reaction
  int runs = 0;
  std::array<double, 6> mean{}, t{};
};
/// A stretch's offset effect is reported when at least this many runs compared it (a t over
/// fewer runs says little).
inline constexpr int kOffsetEffectMinRuns = 10;
/// @brief Per stretch compared by at least kOffsetEffectMinRuns runs, the OffsetEffectStat of
/// `variant`'s runs that blocked ([0]) and of its others ([1]).
std::array<std::vector<OffsetEffectStat>, 2> replay_offset_effect(const std::vector<RunRecord>& records, int variant);

/// @brief The variants that are not a baseline that must lose (static, blind, random: SPEC 6.2)
/// taken together, attack by attack (paired.hpp): summary.json's `together` and the table's last
/// line. Empty (no variants) with fewer than two of them.
Coverage defenders_together(const StudySpec& spec, const std::vector<RunRecord>& records);

/// @brief Wilson score interval for k successes in n trials at 95 %.
std::pair<double, double> wilson95(int k, int n);

}  // namespace engarde
