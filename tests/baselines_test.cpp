// SPEC 6.2 on the product's own judged study: on the first attacks of examples/baselines.toml,
// as shipped (the physics referee, the default real-time defender, the 800 mm box, the 100 mm
// closed line), the defenders that do not see lose and the one that sees does not.
#include <gtest/gtest.h>

#include <algorithm>
#include <map>
#include <string>
#include <vector>

#include "engarde/io/study.hpp"
#include "engarde/simulation/study.hpp"

namespace engarde {
namespace {

// The first 20 attacks, the four variants that decide SPEC 6.2 (measured 2026-12-18 with gcc
// Release and session 16's defaults: static 0, blind 0, random 0, rhe 19 of 20; with the box's
// slacks at 1000 per mm 18, without the sent command's limit random 1); the bounds leave room for another
// compiler's rounding, which moves a few runs at the physical edge).
std::map<std::string, int> blocked_of_first_attacks(int attacks) {
  const std::string path = std::string(ENGARDE_SOURCE_DIR) + "/examples/baselines.toml";
  StudySpec spec = load_study(path);  // all 200 attacks drawn (the mix depends on the count)
  const auto keep = [](const StudyVariant& v) {
    return v.name == "static" || v.name == "blind" || v.name == "random" || v.name == "rhe";
  };
  std::erase_if(spec.variants, [&](const StudyVariant& v) { return !keep(v); });
  EXPECT_EQ(spec.variants.size(), 4u) << "examples/baselines.toml lost one of its variants";
  std::vector<StudyRun> runs = expand_study(spec);
  std::erase_if(runs, [&](const StudyRun& r) { return r.attack >= attacks; });
  StudyOptions options;
  options.jobs = 2;
  const StudyOutcome outcome = run_study(runs, options);
  std::map<std::string, int> blocked;
  for (const StudyVariant& v : spec.variants) blocked[v.name] = 0;
  for (const RunRecord& r : outcome.records) {
    EXPECT_EQ(r.error, "") << "run " << r.index;
    if (r.metrics.outcome == Outcome::kBlocked) ++blocked[spec.variants[static_cast<size_t>(r.variant)].name];
  }
  EXPECT_EQ(outcome.records.size(), runs.size());
  return blocked;
}

TEST(Baselines, OnTheShippedStudyTheDefendersThatDoNotSeeLose) {
  const int n = 20;
  const std::map<std::string, int> blocked = blocked_of_first_attacks(n);
  for (const char* baseline : {"static", "blind", "random"}) {
    SCOPED_TRACE(baseline);
    EXPECT_LE(blocked.at(baseline), n / 10);  // SPEC 6.2: at most 10 %
  }
  // The defender that sees blocks most of them (19 of 20 measured), many times each baseline.
  EXPECT_GE(blocked.at("rhe"), 12);
  const int best_baseline = std::max({blocked.at("static"), blocked.at("blind"), blocked.at("random")});
  EXPECT_GE(blocked.at("rhe"), 4 * std::max(best_baseline, 1));
}

}  // namespace
}  // namespace engarde
