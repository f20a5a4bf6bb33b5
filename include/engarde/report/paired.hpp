#pragma once
/// @file paired.hpp
/// @brief Two variants of a study compared on the attacks they share: which attacks each one
/// blocks and the other does not, and the exact two-sided McNemar test of whether that
/// difference is more than chance. Every variant of a study meets the same attacks with the same
/// noise, so the comparison is paired, and far sharper than two separate block rates with their
/// intervals (docs/studies.md, "Comparing two defenders").
#include <vector>

#include "engarde/simulation/run_record.hpp"

namespace engarde {

/// @brief Two variants on the attacks both ran without error.
struct PairedComparison {
  int a = 0, b = 0;   ///< variant indices
  int attacks = 0;    ///< attacks both variants ran without error
  int both = 0, a_only = 0, b_only = 0, neither = 0;  ///< blocked by both, by one, by neither
  /// The exact two-sided McNemar p-value: the chance, were both defenders equally good, of a
  /// split of the attacks only one of them blocks at least this uneven.
  double p_value = 1.0;
};

/// @brief Exact two-sided McNemar test: under the null each of the n = a_only + b_only attacks
/// that only one defender blocks is that defender's with probability 1/2, so p = min(1,
/// 2 P(X <= min(a_only, b_only))), X ~ Binomial(n, 1/2). 1 when n = 0.
double mcnemar_exact_p(int a_only, int b_only);

/// @brief Every pair (a < b) of the study's `variants`, paired by attack. An attack counts for a
/// pair when both variants have a record of it without an error.
std::vector<PairedComparison> paired_comparisons(int variants, const std::vector<RunRecord>& records);

/// @brief Several variants together, attack by attack: how many attacks at least one of them
/// blocks, and which none does. This is the ceiling of a per-attack choice among the defenders
/// compared (no single defender of its own), and the attacks that none blocks are the ones to
/// look at next (docs/studies.md, "Comparing two defenders").
struct Coverage {
  std::vector<int> variants;  ///< the variant indices taken together
  int attacks = 0;            ///< attacks every one of them ran without error
  int blocked_by_any = 0;     ///< of those, blocked by at least one
  std::vector<int> blocked_by_none;  ///< attack indices, ascending
};

/// @brief `variants` together on the attacks each of them ran without error (an attack with a
/// failed or missing run of one of them is left out, as in `paired_comparisons`).
Coverage coverage(const std::vector<int>& variants, const std::vector<RunRecord>& records);

}  // namespace engarde
