// The one-command search (sim.reach_samples, docs/limit.md): the meeting it reports happens when
// its command is replayed, it is deterministic, it never comes before the physical limit (the
// limit is a lower bound on every meeting; this is a meeting), and the simulator reports it
// beside the limit when asked.
#include "engarde/simulation/reached_meet.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "engarde/simulation/attack_generator.hpp"
#include "engarde/simulation/metrics.hpp"
#include "engarde/simulation/physical_limit.hpp"
#include "engarde/simulation/physics_world.hpp"
#include "engarde/simulation/referee.hpp"
#include "engarde/simulation/simulator.hpp"
#include "engarde/simulation/study.hpp"
#include "study_support.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

// Four generated attacks under the physics referee, as the baselines make them.
std::vector<Scenario> attacks() {
  // The scenario by its full path (write_study would prefix examples/).
  const StudySpec spec = test::study_from_text(std::string("name = \"reach\"\nscenario = \"") +
                                               ENGARDE_SOURCE_DIR + R"(/examples/example1.toml"
set = ["sim.referee=\"physics\"", "sim.hit_radius_mm=50", "sim.reaction_ms=20"]
)" + test::generated_attacks_table(4) + test::variant_tables({{"oracle", {"defender.mode=\"oracle\""}}}));
  std::vector<Scenario> out;
  for (const StudyRun& r : expand_study(spec)) out.push_back(r.scenario);
  return out;
}

// The first touch of the judge's world with `u` sent from the reaction on, before the hit.
std::optional<double> replay(const Scenario& s, const Vec6& u, double reaction, double horizon) {
  const std::unique_ptr<RefereeWorld> world = make_referee(s);
  for (long k = 0; k * s.sim.dt < horizon + 0.5 * s.sim.dt; ++k) {
    const double t = k * s.sim.dt;
    const RefereeStep e = world->advance(t + 1e-12 >= reaction ? u : Vec6::Zero(), t, s.sim.dt);
    if (e.contact && (!e.hit || *e.contact <= *e.hit)) return e.contact;
    if (e.hit) return std::nullopt;
  }
  return std::nullopt;
}

TEST(ReachedMeet, ItsMeetingHappensAndNeverBeforeTheLimit) {
  int met = 0;
  double closest_gap = INFINITY;
  for (const Scenario& s : attacks()) {
    const std::optional<double> hit = undefended_hit_time(s);
    PhysicalLimitOptions lo;
    lo.reaction = default_reaction_time(s);
    const PhysicalLimit limit = physical_limit(s, hit, lo);
    const ReachedMeet r = reached_meet(s, lo.reaction, limit.horizon, 40);
    EXPECT_GT(r.rollouts, 40);  // the samples and some refinement
    EXPECT_TRUE(((r.command.cwiseAbs() - s.scene.defender.model.qdot_max).array() <= 1e-12).all());
    if (!r.meet) {
      EXPECT_GT(r.closest, 0.0);
      continue;
    }
    ++met;
    EXPECT_EQ(r.closest, 0.0);
    // A real meeting: its command replayed meets the blade at the same step.
    const std::optional<double> again = replay(s, r.command, lo.reaction, limit.horizon);
    ASSERT_TRUE(again.has_value());
    EXPECT_EQ(*again, *r.meet);
    // The limit is a lower bound on every meeting, this one included.
    ASSERT_TRUE(limit.blockable);
    EXPECT_GE(*r.meet, *limit.earliest_block);
    closest_gap = std::min(closest_gap, *r.meet - *limit.earliest_block);
    EXPECT_LE(*r.meet, limit.horizon + 1e-12);
  }
  std::printf("%d of 4 attacks met by one command, the closest %.1f ms after its limit\n", met,
              closest_gap * 1e3);
  EXPECT_GE(met, 3);
}

TEST(ReachedMeet, IsDeterministicAndTheSimulatorReportsIt) {
  Scenario s = attacks().at(0);
  const double reaction = default_reaction_time(s);
  const double horizon = undefended_hit_time(s).value_or(s.sim.end);
  const ReachedMeet a = reached_meet(s, reaction, horizon, 24), b = reached_meet(s, reaction, horizon, 24);
  EXPECT_EQ(a.meet, b.meet);
  EXPECT_EQ(a.command, b.command);
  EXPECT_EQ(a.rollouts, b.rollouts);
  // Off by default; with sim.reach_samples the run's limit carries it and its metrics say so.
  s.defender.mode = DefenderMode::kStatic;
  EXPECT_EQ(s.sim.reach_samples, 0);
  const RunResult off = simulate(s);
  ASSERT_TRUE(off.limit.has_value());
  EXPECT_FALSE(off.limit->reached.has_value());
  EXPECT_FALSE(compute_metrics(off).reached_computed);
  s.sim.reach_samples = 24;
  const RunResult on = simulate(s);
  ASSERT_TRUE(on.limit && on.limit->reached);
  EXPECT_EQ(on.limit->reached->meet, a.meet);
  const RunMetrics m = compute_metrics(on);
  EXPECT_TRUE(m.reached_computed);
  EXPECT_EQ(m.reached_rollouts, a.rollouts);
  if (a.meet) {
    EXPECT_DOUBLE_EQ(*m.reached_meet_ms, *a.meet * 1e3);
  }
}

}  // namespace
}  // namespace engarde
