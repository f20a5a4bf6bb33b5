// The physical limit's cost per run (docs/limit.md): physical_limit() on Example 1's attack and
// on one generated attack of each kind (study seed 2026), with the default reaction time (one
// frame period plus one T_int), and one closest_reach() (the multi-start solve of f(t)).
// A study computes one limit per run. Run with --benchmark_repetitions=10 for the spread.
#include <benchmark/benchmark.h>

#include "engarde/io/scenario.hpp"
#include "engarde/simulation/attack_generator.hpp"
#include "engarde/simulation/physical_limit.hpp"
#include "engarde/simulation/simulator.hpp"

namespace {

using namespace engarde;

const Scenario& example1() {
  static const Scenario s = load_scenario(ENGARDE_SOURCE_DIR "/examples/example1.toml");
  return s;
}

Scenario with_kind(int kind) {
  Scenario s = example1();
  s.sim.reaction.reset();  // the default reaction (20 ms); example1.toml sets the paper's 0
  if (kind < 0) return s;
  AttackGeneratorOptions o;
  o.count = 1;
  o.seed = 2026;
  o.mix = {0, 0, 0, 0};
  o.mix[kind] = 1.0;
  s.attack = generate_attack_set(s, o).at(0).segments;
  s.sim.end = std::max(s.sim.end, o.hit_max + 0.02);
  return s;
}

void BM_PhysicalLimit(benchmark::State& state) {
  const Scenario s = with_kind(static_cast<int>(state.range(0)));
  const auto hit = undefended_hit_time(s);
  PhysicalLimitOptions o;
  o.reaction = default_reaction_time(s);
  PhysicalLimit lim;
  for (auto _ : state) {
    lim = physical_limit(s, hit, o);
    benchmark::DoNotOptimize(lim.earliest_block);
  }
  state.counters["earliest_ms"] = lim.earliest_block ? 1e3 * *lim.earliest_block : -1;
  state.counters["evaluations"] = lim.evaluations;
  state.counters["solves"] = lim.local_solves;
  state.SetLabel(state.range(0) < 0 ? "example1" : to_string(static_cast<AttackKind>(state.range(0))));
}
BENCHMARK(BM_PhysicalLimit)->Arg(-1)->Arg(0)->Arg(1)->Arg(2)->Arg(3)->Unit(benchmark::kMillisecond);

void BM_ClosestReach(benchmark::State& state) {
  const Scenario& s = example1();
  Vec6 lo, hi;
  reachable_box(s.scene.defender.model, s.defender_q0, 0.030, 0.020, &lo, &hi);
  const SwordPoints p = sword_points(s.scene.attacker, s.attacker_q(0.030));
  for (auto _ : state) {
    const ClosestReach c = closest_reach(s.scene.defender, lo, hi, {p.base, p.tip}, nullptr, 6, 1);
    benchmark::DoNotOptimize(c.distance);
  }
}
BENCHMARK(BM_ClosestReach)->Unit(benchmark::kMicrosecond);

}  // namespace
