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

std::vector<PairedComparison> paired_comparisons(int variants, const std::vector<RunRecord>& records) {
  // attack -> (variant -> blocked) over the runs that did not fail
  std::map<int, std::map<int, bool>> outcome;
  for (const RunRecord& r : records)
    if (r.error.empty() && r.variant >= 0 && r.variant < variants)
      outcome[r.attack][r.variant] = r.metrics.outcome == Outcome::kBlocked;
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
  // attack -> (runs of the chosen variants without error, any of them blocked)
  std::map<int, std::pair<std::set<int>, bool>> by_attack;
  for (const RunRecord& r : records)
    if (r.error.empty() && chosen.count(r.variant)) {
      auto& [ran, blocked] = by_attack[r.attack];
      ran.insert(r.variant);
      blocked = blocked || r.metrics.outcome == Outcome::kBlocked;
    }
  Coverage out;
  out.variants.assign(chosen.begin(), chosen.end());
  for (const auto& [attack, ran_blocked] : by_attack) {
    if (ran_blocked.first.size() != chosen.size()) continue;
    ++out.attacks;
    if (ran_blocked.second)
      ++out.blocked_by_any;
    else
      out.blocked_by_none.push_back(attack);
  }
  return out;
}

}  // namespace engarde
