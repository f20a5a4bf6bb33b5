// The perturbed replays (sim.replay_samples, docs/referee.md "How near the other outcome"): the
// replay without offsets is the run, under either referee; offsets act only inside their window
// and change what the arm meets; the count is the seed's; the simulator and the metrics report it.
#include "engarde/simulation/perturbed_replay.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "engarde/report/run_output.hpp"
#include "engarde/simulation/metrics.hpp"
#include "engarde/simulation/physical_limit.hpp"
#include "engarde/simulation/simulator.hpp"
#include "engarde/simulation/study.hpp"
#include "study_support.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

// Three generated attacks as the baselines make them (the product's defaults), the oracle defending.
std::vector<Scenario> attacks(const char* referee = "physics") {
  const StudySpec spec = test::study_from_text(std::string("name = \"replay\"\nscenario = \"") +
                                               ENGARDE_SOURCE_DIR + "/examples/guard.toml\"\nset = [\"sim.referee=\\\"" +
                                               referee + R"(\""]
)" + test::generated_attacks_table(3) + test::variant_tables({{"oracle", {"defender.mode=\"oracle\""}}}));
  std::vector<Scenario> out;
  for (const StudyRun& r : expand_study(spec)) out.push_back(r.scenario);
  return out;
}

// What the run sent the arm, per step: the trajectory's commands.
std::vector<Vec6> commands_of(const RunResult& r) {
  std::vector<Vec6> u;
  for (const TrajectoryRow& row : r.trajectory) u.push_back(row.ud);
  return u;
}

ReplayOutcome outcome_of(const RunResult& r) {
  return {r.outcome == Outcome::kBlocked, r.contact_time, r.hit_time, r.first_touch};
}

bool same(const ReplayOutcome& a, const ReplayOutcome& b) {
  return a.blocked == b.blocked && a.contact == b.contact && a.hit == b.hit;
}

TEST(PerturbedReplay, AReplayWithoutOffsetsIsTheRunUnderEitherReferee) {
  for (const char* referee : {"physics", "touch"}) {
    int contacts = 0;
    for (Scenario s : attacks(referee)) {
      s.sim.replay_samples = 2;
      const RunResult r = simulate(s);
      ASSERT_TRUE(r.replays.has_value());
      EXPECT_TRUE(r.replays->reproduced) << referee;
      EXPECT_EQ(r.replays->samples, 2);
      EXPECT_LE(r.replays->blocked, 2);
      // The same from the trajectory's commands, field by field.
      const ReplayOutcome again = replay_commands(s, commands_of(r), r.reaction);
      EXPECT_EQ(again.blocked, r.outcome == Outcome::kBlocked) << referee;
      EXPECT_EQ(again.contact, r.contact_time) << referee;
      EXPECT_EQ(again.hit, r.hit_time) << referee;
      contacts += r.contact_time.has_value();
    }
    EXPECT_GE(contacts, 1) << referee;  // the runs test a meeting, not only misses
  }
}

TEST(PerturbedReplay, OffsetsActOnlyInTheirWindowAndChangeWhatTheArmMeets) {
  int changed = 0;
  for (const Scenario& s : attacks()) {
    const RunResult r = simulate(s);
    const std::vector<Vec6> u = commands_of(r);
    const std::vector<Vec6> offsets(20, Vec6::Constant(0.8));
    // A window that starts after the end, or one that ends at the reaction: the run itself.
    EXPECT_TRUE(same(replay_commands(s, u, r.reaction, offsets, 1e9), outcome_of(r)));
    EXPECT_TRUE(same(replay_commands(s, u, r.reaction, offsets, 0.0, r.reaction), outcome_of(r)));
    // Offsets over the whole run move the arm elsewhere: a different meeting or none.
    changed += !same(replay_commands(s, u, r.reaction, offsets), outcome_of(r));
  }
  EXPECT_GE(changed, 2);
}

TEST(PerturbedReplay, TheCountIsTheSeedsAndTheSimulatorReportsIt) {
  Scenario s = attacks().at(0);
  EXPECT_EQ(s.sim.replay_samples, 0);  // off by default
  const RunResult off = simulate(s);
  EXPECT_FALSE(off.replays.has_value());
  EXPECT_FALSE(compute_metrics(off).replays_computed);
  s.sim.replay_samples = 12;
  const RunResult a = simulate(s), b = simulate(s);
  ASSERT_TRUE(a.replays && b.replays);
  EXPECT_EQ(a.replays->blocked, b.replays->blocked);
  EXPECT_EQ(a.replays->samples, 12);
  const RunMetrics m = compute_metrics(a);
  // The offset effect: compared over stretches inside the run (at most kOffsetStretches), or
  // not at all when too few replays fell on one side; the metrics carry it as it is.
  const int blocked = a.replays->blocked;
  if (blocked >= kOffsetGroupMin && 12 - blocked >= kOffsetGroupMin) {
    EXPECT_GE(a.replays->offsets.faster.size(), 1u);
    EXPECT_LE(a.replays->offsets.faster.size(), static_cast<size_t>(kOffsetStretches));
  } else {
    EXPECT_TRUE(a.replays->offsets.faster.empty());
  }
  EXPECT_EQ(m.replays_faster.size(), a.replays->offsets.faster.size());
  const nlohmann::json summary = nlohmann::json::parse(summary_json(s, m)).at("replays");
  ASSERT_EQ(summary.at("faster").size(), m.replays_faster.size());
  for (size_t k = 0; k < m.replays_faster.size(); ++k) EXPECT_EQ(summary.at("faster").at(k).at(2), m.replays_faster[k][2]);
  EXPECT_DOUBLE_EQ(m.replays_segment_ms, 1e3 * s.sim.replay_segment);
  EXPECT_TRUE(m.replays_computed);
  EXPECT_TRUE(m.replays_reproduced);
  EXPECT_EQ(m.replays_samples, 12);
  EXPECT_EQ(m.replays_blocked, a.replays->blocked);
  // Under physics a replay blocks only after the blades met, so every blocking replay has a
  // first touch; those that met and did not are the rest of the meetings.
  EXPECT_EQ(a.replays->blocked_met.replays, a.replays->blocked);
  EXPECT_LE(a.replays->blocked_met.replays + a.replays->other_met.replays, 12);
  for (const ReplayMeetings* g : {&a.replays->blocked_met, &a.replays->other_met}) {
    if (g->replays == 0) continue;
    EXPECT_GE(g->time, a.reaction);
    EXPECT_LE(g->time, s.sim.end);
    EXPECT_GE(g->defender, 0.0);
    EXPECT_LE(g->defender, s.scene.defender.model.sword_length + 1e-9);
    EXPECT_GE(g->attacker, 0.0);
    EXPECT_LE(g->attacker, s.scene.attacker.model.sword_length + 1e-9);
  }
  EXPECT_EQ(m.replays_blocked_met, a.replays->blocked_met.replays);
  EXPECT_EQ(m.replays_blocked_touch.has_value(), a.replays->blocked_met.replays > 0);
  // The window after the first touch: a run that never met the blade replays as itself.
  s.sim.replay_window = ReplayWindow::kAfterContact;
  const RunResult w = simulate(s);
  ASSERT_TRUE(w.replays.has_value());
  if (!w.contact_time) {
    EXPECT_EQ(w.replays->blocked, 0);
  }
  EXPECT_TRUE(w.replays->offsets.faster.empty());  // the window begins after the reaction
  // Offsets so large that every joint is sent one of its speed limits in each stretch still
  // give finite, counted replays.
  s.sim.replay_window = ReplayWindow::kWhole;
  s.sim.replay_sd = 2.0;
  const RunResult big = simulate(s);
  ASSERT_TRUE(big.replays.has_value());
  EXPECT_EQ(big.replays->samples, 12);
  EXPECT_GE(big.replays->blocked, 0);
}

// A run's offset effect comes from its own replays: compared over the stretches that begin before
// the first touch (offsets before it only), and at least one of the three attacks has one.
TEST(PerturbedReplay, ARunsOffsetEffectCoversTheStretchesItsWindowOffsets) {
  int compared = 0;
  for (Scenario s : attacks()) {
    s.sim.replay_samples = 16;
    s.sim.replay_window = ReplayWindow::kBeforeContact;
    const RunResult r = simulate(s);
    ASSERT_TRUE(r.replays.has_value());
    const std::vector<Vec6>& f = r.replays->offsets.faster;
    if (f.empty()) continue;
    ++compared;
    const double until = r.contact_time ? *r.contact_time : s.sim.end;
    EXPECT_LE(f.size(), static_cast<size_t>(kOffsetStretches));
    EXPECT_LT(r.reaction + (f.size() - 1) * s.sim.replay_segment, until);
    for (const Vec6& d : f) EXPECT_TRUE(d.allFinite());
  }
  EXPECT_GE(compared, 1);
}

// The offset effect itself, on offsets made by hand: the blocking replays' mean minus the
// others', per stretch and joint, signed by the run's command; nothing with too few on a side.
TEST(PerturbedReplay, TheOffsetEffectIsTheBlockingReplaysMeanMinusTheOthersTowardTheCommand) {
  auto replay = [](double j1, double j3) {
    Vec6 a = Vec6::Zero(), b = Vec6::Zero();
    a[0] = j1;
    b[2] = j3;
    return std::vector<Vec6>{a, b};
  };
  // Blocking replays: joint 1 at +0.4 / +0.2 / +0.3 in stretch 0; the others at -0.1 / 0 / -0.2.
  const std::vector<std::vector<Vec6>> offsets = {replay(0.4, -0.5), replay(0.2, -0.5), replay(0.3, -0.5),
                                                  replay(-0.1, 0.1), replay(0.0, 0.1), replay(-0.2, 0.1)};
  const std::vector<bool> blocked = {true, true, true, false, false, false};
  Vec6 up = Vec6::Ones(), down = Vec6::Ones();
  down[2] = -2.0;  // the run drove joint 3 the negative way in stretch 1
  const OffsetEffect e = offset_effect(offsets, blocked, {up, down}, 2);
  ASSERT_EQ(e.faster.size(), 2u);
  EXPECT_NEAR(e.faster[0][0], 0.3 - (-0.1), 1e-12);
  EXPECT_NEAR(e.faster[0][2], 0.0, 1e-12);
  // -0.5 against +0.1 is 0.6 faster the negative way the run drove joint 3.
  EXPECT_NEAR(e.faster[1][2], 0.6, 1e-12);
  EXPECT_NEAR(e.faster[1][0], 0.0, 1e-12);
  // Only the stretches asked for; none with fewer than kOffsetGroupMin on a side.
  EXPECT_EQ(offset_effect(offsets, blocked, {up, down}, 1).faster.size(), 1u);
  std::vector<bool> two = blocked;
  two[2] = false;
  EXPECT_TRUE(offset_effect(offsets, two, {up, down}, 2).faster.empty());
}

}  // namespace
}  // namespace engarde
