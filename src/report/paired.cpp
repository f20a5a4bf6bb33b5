#include "engarde/report/paired.hpp"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

namespace engarde {

// The binomial tail written out: a study has at most a few thousand discordant attacks, the
// terms are summed in log space (lgamma) so n in the thousands neither overflows nor
// underflows to a wrong 0, and no dependency the project does not already have (Boost.Math's
// binomial_distribution would be the library for it) is pulled in for ten lines.
double mcnemar_exact_p(int a_only, int b_only) {
  const int n = a_only + b_only, k = std::min(a_only, b_only);
  // P(X <= k) >= 1/2 exactly when k >= (n - 1) / 2 (the binomial(n, 1/2) is symmetric): then p
  // is 1, which the summed tail would give only to rounding.
  if (n <= 0 || 2 * k + 1 >= n) return 1.0;
  const double log_half_n = n * std::log(0.5), lg_n1 = std::lgamma(n + 1.0);
  double tail = 0.0;
  for (int i = 0; i <= k; ++i)
    tail += std::exp(lg_n1 - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) + log_half_n);
  return std::min(1.0, 2.0 * tail);
}

namespace {

// attack -> (variant -> blocked), over the runs of variants [0, variants) that did not fail.
std::map<int, std::map<int, bool>> blocked_by_attack(int variants, const std::vector<RunRecord>& records) {
  std::map<int, std::map<int, bool>> outcome;
  for (const RunRecord& r : records)
    if (r.error.empty() && r.variant >= 0 && r.variant < variants)
      outcome[r.attack][r.variant] = r.metrics.outcome == Outcome::kBlocked;
  return outcome;
}

}  // namespace

std::vector<PairedComparison> paired_comparisons(int variants, const std::vector<RunRecord>& records) {
  const auto outcome = blocked_by_attack(variants, records);
  std::vector<PairedComparison> out;
  for (int a = 0; a < variants; ++a)
    for (int b = a + 1; b < variants; ++b) {
      PairedComparison c;
      c.a = a;
      c.b = b;
      for (const auto& [attack, by_variant] : outcome) {
        const auto ia = by_variant.find(a), ib = by_variant.find(b);
        if (ia == by_variant.end() || ib == by_variant.end()) continue;
        ++c.attacks;
        c.both += ia->second && ib->second;
        c.a_only += ia->second && !ib->second;
        c.b_only += !ia->second && ib->second;
        c.neither += !ia->second && !ib->second;
      }
      c.p_value = mcnemar_exact_p(c.a_only, c.b_only);
      out.push_back(c);
    }
  return out;
}

Coverage coverage(const std::vector<int>& variants, const std::vector<RunRecord>& records) {
  const std::set<int> chosen(variants.begin(), variants.end());
  Coverage out;
  out.variants.assign(chosen.begin(), chosen.end());
  if (chosen.empty()) return out;
  for (const auto& [attack, by_variant] : blocked_by_attack(*chosen.rbegin() + 1, records)) {
    bool ran_all = true, blocked = false;
    for (const int v : chosen) {
      const auto it = by_variant.find(v);
      ran_all = ran_all && it != by_variant.end();
      blocked = blocked || (it != by_variant.end() && it->second);
    }
    if (!ran_all) continue;
    ++out.attacks;
    if (blocked)
      ++out.blocked_by_any;
    else
      out.blocked_by_none.push_back(attack);
  }
  return out;
}

}  // namespace engarde
