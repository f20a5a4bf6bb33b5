// Two variants of a study compared attack by attack (report/paired.hpp): the exact McNemar test
// against the binomial tail summed in integers, the pairing of runs by attack, and what the
// study's summary.json and table say of it.
#include "engarde/report/paired.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "engarde/report/study_output.hpp"

namespace engarde {
namespace {

// 2 P(X <= k), X ~ Binomial(n, 1/2), from Pascal's triangle: every C(n, i) is an integer below
// 2^53 for n <= 50, so the sum is exact before the one division.
double binomial_two_sided(int a, int b) {
  const int n = a + b, k = std::min(a, b);
  std::vector<double> row{1.0};
  for (int m = 1; m <= n; ++m) {
    std::vector<double> next(m + 1, 1.0);
    for (int i = 1; i < m; ++i) next[i] = row[i - 1] + row[i];
    row = next;
  }
  double tail = 0.0;
  for (int i = 0; i <= k; ++i) tail += row[i];
  return std::min(1.0, 2.0 * tail / std::ldexp(1.0, n));
}

TEST(Paired, McNemarIsTheBinomialTailOfTheDiscordantAttacks) {
  EXPECT_EQ(mcnemar_exact_p(0, 0), 1.0);
  EXPECT_DOUBLE_EQ(mcnemar_exact_p(5, 0), 0.0625);  // 2 / 2^5
  EXPECT_EQ(mcnemar_exact_p(4, 3), 1.0);  // an even or off-by-one split is exactly no evidence
  EXPECT_EQ(mcnemar_exact_p(6, 6), 1.0);
  for (int n = 1; n <= 50; ++n)
    for (int a = 0; a <= n; ++a) {
      const double p = mcnemar_exact_p(a, n - a), exact = binomial_two_sided(a, n - a);
      ASSERT_NEAR(p, exact, 1e-12 * exact + 1e-300) << a << " vs " << n - a;
      ASSERT_EQ(p, mcnemar_exact_p(n - a, a));  // two-sided: the order of the pair does not matter
    }
  // A study's worth of discordant attacks stays finite and ordered: an even split is no
  // evidence, a 60:40 one of 2000 is overwhelming but not rounded to 0.
  EXPECT_EQ(mcnemar_exact_p(1000, 1000), 1.0);
  const double uneven = mcnemar_exact_p(1200, 800);
  EXPECT_GT(uneven, 0.0);
  EXPECT_LT(uneven, 1e-15);
  EXPECT_LT(mcnemar_exact_p(1010, 990), 1.0);
  EXPECT_GT(mcnemar_exact_p(1010, 990), 0.5);
}

// Records for `blocked[v][attack]` (1 blocked, 0 hit, -1 the run failed, -2 no record).
std::vector<RunRecord> records_of(const std::vector<std::vector<int>>& blocked) {
  std::vector<RunRecord> out;
  for (size_t v = 0; v < blocked.size(); ++v)
    for (size_t a = 0; a < blocked[v].size(); ++a) {
      if (blocked[v][a] == -2) continue;
      RunRecord r;
      r.index = static_cast<int>(out.size());
      r.variant = static_cast<int>(v);
      r.attack = static_cast<int>(a);
      r.metrics.outcome = blocked[v][a] == 1 ? Outcome::kBlocked : Outcome::kHit;
      if (blocked[v][a] == -1) r.error = "the run failed";
      out.push_back(r);
    }
  return out;
}

TEST(Paired, RunsArePairedByAttackAndAFailedRunLeavesItsAttackOut) {
  // attack:                      0  1  2  3  4  5  6
  const std::vector<std::vector<int>> blocked = {{1, 1, 0, 1, 0, -1, 1},
                                                 {1, 0, 1, 0, 0, 1, -2},
                                                 {0, 0, 0, 0, 0, 0, 0}};
  const std::vector<PairedComparison> c = paired_comparisons(3, records_of(blocked));
  ASSERT_EQ(c.size(), 3u);  // (0,1), (0,2), (1,2)
  EXPECT_EQ(c[0].a, 0);
  EXPECT_EQ(c[0].b, 1);
  EXPECT_EQ(c[0].attacks, 5);  // attack 5 failed in variant 0, attack 6 has no run of variant 1
  EXPECT_EQ(c[0].both, 1);
  EXPECT_EQ(c[0].a_only, 2);
  EXPECT_EQ(c[0].b_only, 1);
  EXPECT_EQ(c[0].neither, 1);
  EXPECT_DOUBLE_EQ(c[0].p_value, 1.0);
  EXPECT_EQ(c[1].attacks, 6);
  EXPECT_EQ(c[1].a_only, 4);
  EXPECT_EQ(c[1].b_only, 0);
  EXPECT_DOUBLE_EQ(c[1].p_value, 0.125);
  EXPECT_EQ(c[2].attacks, 6);
  EXPECT_EQ(c[2].a_only, 3);  // attacks 0, 2 and 5
  EXPECT_EQ(c[2].neither, 3);
}

TEST(Paired, TheStudySaysWhichStepsOfItsRankingTheAttacksResolve) {
  StudySpec spec;
  spec.name = "ranking";
  for (const char* name : {"blind", "rhe", "oracle"}) spec.variants.push_back({name, {}});
  // 40 attacks: the oracle blocks 30, the RHE 33 of which 27 with the oracle, blind 2 (0 shared
  // with the RHE). The table orders rhe, oracle, blind.
  std::vector<std::vector<int>> blocked(3, std::vector<int>(40, 0));
  for (int a = 0; a < 40; ++a) {
    blocked[2][a] = a < 30;
    blocked[1][a] = (a < 27) || (a >= 30 && a < 36);
    blocked[0][a] = a >= 38;
  }
  const std::vector<RunRecord> records = records_of(blocked);
  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 120, false));
  const nlohmann::json& p = j.at("paired");
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[2].at("a"), "rhe");
  EXPECT_EQ(p[2].at("b"), "oracle");
  EXPECT_EQ(p[2].at("both"), 27);
  EXPECT_EQ(p[2].at("a_only"), 6);
  EXPECT_EQ(p[2].at("b_only"), 3);
  EXPECT_NEAR(p[2].at("p_value").get<double>(), binomial_two_sided(6, 3), 1e-12);
  const std::string table = study_report(spec, records, 120);
  char rhe_oracle[160];
  std::snprintf(rhe_oracle, sizeof rhe_oracle,
                "    rhe 33 vs oracle 30: 6 blocked by rhe alone, 3 by oracle alone, p = %.2g\n",
                binomial_two_sided(6, 3));
  EXPECT_NE(table.find(rhe_oracle), std::string::npos) << table;
  EXPECT_NE(table.find("    oracle 30 vs blind 2: 30 blocked by oracle alone, 2 by blind alone, p = "),
            std::string::npos)
      << table;
  EXPECT_EQ(table.find("rhe 33 vs blind"), std::string::npos) << "only neighbours in the ranking";
}

TEST(Paired, CoverageIsWhatAnyOfTheVariantsBlocksOnTheAttacksAllOfThemRan) {
  // attack:                      0  1  2  3  4  5  6   7
  const std::vector<std::vector<int>> blocked = {{1, 0, 0, 0, 1, -1, 1, 0},
                                                 {0, 1, 0, 0, 1, 1, -2, 0},
                                                 {0, 0, 1, 0, 0, 0, 0, 1}};
  const std::vector<RunRecord> records = records_of(blocked);
  const Coverage two = coverage({0, 1}, records);
  EXPECT_EQ(two.variants, (std::vector<int>{0, 1}));
  EXPECT_EQ(two.attacks, 6);  // attack 5 failed in variant 0, attack 6 has no run of variant 1
  EXPECT_EQ(two.blocked_by_any, 3);  // attacks 0, 1 and 4
  EXPECT_EQ(two.blocked_by_none, (std::vector<int>{2, 3, 7}));
  const Coverage all = coverage({2, 0, 1, 2}, records);  // order and repeats do not matter
  EXPECT_EQ(all.variants, (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(all.attacks, 6);
  EXPECT_EQ(all.blocked_by_none, (std::vector<int>{3}));
  const Coverage one = coverage({2}, records);
  EXPECT_EQ(one.attacks, 8);
  EXPECT_EQ(one.blocked_by_any, 2);
}

TEST(Paired, TheStudySaysWhatItsDefendersBlockTogetherWithoutTheBaselines) {
  StudySpec spec;
  spec.name = "together";
  spec.variants.push_back({"blind", {{"defender.mode", "\"blind\""}}});
  spec.variants.push_back({"rhe", {}});
  spec.variants.push_back({"oracle", {}});
  // 30 attacks: the RHE blocks 0-19, the oracle 10-24, the blind defender 25-27 only.
  std::vector<std::vector<int>> blocked(3, std::vector<int>(30, 0));
  for (int a = 0; a < 30; ++a) {
    blocked[1][a] = a < 20;
    blocked[2][a] = a >= 10 && a < 25;
    blocked[0][a] = a >= 25 && a < 28;
  }
  const std::vector<RunRecord> records = records_of(blocked);
  const nlohmann::json j = nlohmann::json::parse(study_summary_json(spec, records, 90, false));
  const nlohmann::json& t = j.at("together");
  EXPECT_EQ(t.at("variants"), (nlohmann::json{"rhe", "oracle"}));
  EXPECT_EQ(t.at("attacks"), 30);
  EXPECT_EQ(t.at("blocked_by_any"), 25);
  EXPECT_EQ(t.at("blocked_by_none"), (nlohmann::json{25, 26, 27, 28, 29}));
  const std::string table = study_report(spec, records, 90);
  EXPECT_NE(table.find("  together, the 2 variants that are not a baseline that must lose: 25 of 30 attacks "
                       "blocked by at least one; by none: attacks 25, 26, 27, 28, 29\n"),
            std::string::npos)
      << table;

  // One defender and a baseline: nothing to put together.
  spec.variants.pop_back();
  std::vector<RunRecord> two;
  for (const RunRecord& r : records)
    if (r.variant < 2) two.push_back(r);
  EXPECT_TRUE(nlohmann::json::parse(study_summary_json(spec, two, 60, false)).at("together").is_null());
  EXPECT_EQ(study_report(spec, two, 60).find("together,"), std::string::npos);

  // Many attacks blocked by none: the table lists the first 20 and says where the rest are.
  spec.variants.push_back({"oracle", {}});
  std::vector<std::vector<int>> none(3, std::vector<int>(30, 0));
  const std::string many = study_report(spec, records_of(none), 90);
  EXPECT_NE(many.find("0 of 30 attacks blocked by at least one; by none: attacks 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, "
                      "10, 11, 12, 13, 14, 15, 16, 17, 18, 19, ... (30 in all, summary.json \"together\")\n"),
            std::string::npos)
      << many;
}

}  // namespace
}  // namespace engarde
