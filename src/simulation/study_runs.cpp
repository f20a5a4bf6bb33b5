// Expanding a study file into its runs: the attacks (generated or listed) times the variants.
#include <algorithm>

#include "engarde/simulation/attack_generator.hpp"
#include "engarde/simulation/study.hpp"
#include "study_hash.hpp"

namespace engarde {

std::vector<StudyRun> expand_study(const StudySpec& spec, const std::function<bool(int)>& keep, std::string* hash) {
  std::vector<GeneratedAttack> generated;
  int attacks = static_cast<int>(spec.attack_scenarios.size());
  if (spec.generated) {
    const Scenario base = load_scenario(spec.scenario, spec.set);
    generated = generate_attack_set(base, spec.generator);
    attacks = static_cast<int>(generated.size());
  }
  std::vector<StudyRun> runs;
  study_detail::StudyHasher hasher(spec, static_cast<size_t>(attacks) * spec.variants.size());
  // Generated attacks share one scenario file: read it once per variant, not once per run (a
  // shard of a 50 000-run study expands them all).
  std::vector<Scenario> variant_base;
  auto overrides_of = [&](int v) {
    std::vector<Override> o = spec.set;
    o.insert(o.end(), spec.variants[v].set.begin(), spec.variants[v].set.end());
    return o;
  };
  if (spec.generated)
    for (int v = 0; v < static_cast<int>(spec.variants.size()); ++v)
      variant_base.push_back(load_scenario(spec.scenario, overrides_of(v)));
  for (int a = 0; a < attacks; ++a) {
    for (int v = 0; v < static_cast<int>(spec.variants.size()); ++v) {
      StudyRun r;
      r.attack = a;
      r.variant = v;
      r.scenario = spec.generated ? variant_base[v] : load_scenario(spec.attack_scenarios[a], overrides_of(v));
      if (spec.generated) {
        r.scenario.attack = generated[a].segments;
        // Its own guard; the estimator's prior (read with the scenario) stays the scene's.
        if (spec.generator.guard_spread > 0.0) r.scenario.attacker_q0 = generated[a].q0;
        r.attack_kind = to_string(generated[a].kind);
        r.scenario.sim.end = std::max(r.scenario.sim.end, spec.generator.hit_max + 0.02);
      }
      // Each attack its own noise stream and its own replay offsets (independent across attacks,
      // so a study may average over runs); every variant the same ones (paired comparison).
      r.scenario.camera.seed += static_cast<unsigned>(a);
      r.scenario.sim.replay_seed += static_cast<unsigned>(a);
      r.scenario.name = spec.name + "/" + spec.variants[v].name + "/attack" + std::to_string(a);
      if (hash) hasher.add(r);
      if (keep && !keep(static_cast<int>(runs.size()))) r.scenario = Scenario{};
      runs.push_back(std::move(r));
    }
  }
  if (hash) *hash = hasher.str();
  return runs;
}

}  // namespace engarde
