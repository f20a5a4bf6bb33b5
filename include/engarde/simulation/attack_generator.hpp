#pragma once
/// @file attack_generator.hpp
/// @brief Seeded attacks for studies (the paper's Fig. 6 set-up, and SPEC 6.3's fencer's
/// attacks): piecewise-constant attacker joint velocities whose sword reaches a point of
/// S_target when the defender stands still. docs/studies.md describes the kinds.
#include <array>
#include <string>
#include <vector>

#include "engarde/io/study.hpp"

namespace engarde {


struct GeneratedAttack {
  AttackKind kind = AttackKind::kDirect;
  std::vector<AttackSegment> segments;
  Vec6 q0 = Vec6::Zero();  ///< rad: the attacker's start (its guard; the scene's when guard_spread = 0)
};

/// @brief How many attacks of each kind `count` and `mix` give (largest remainders; the counts
/// sum to `count`).
std::array<int, kAttackKinds> kind_counts(int count, const std::array<double, kAttackKinds>& mix);

/// @brief `count` attacks for the scene of `base`, kind_counts() of each kind in a seeded order.
/// Each draws a target and a time T in the hit window and solves (damped Gauss-Newton over
/// joints 1-5; joint 6 only spins the blade) for the segments' joint velocities that put the tip
/// on the target at T. Kept only if the undefended replay hits within [hit_min, hit_max] without
/// touching the still blade, every joint stays within its limits and every speed within
/// speed_fraction of its limit, and the kind's own property holds (docs/studies.md).
/// Deterministic in `seed`; with the default mix the attacks are those of the direct-only
/// generator. With `guard_spread` > 0 each attack first draws its own start guard (kept only when
/// the attacker's sword is seen by the camera at Theta_0, on its side of the blocking plane and
/// clear of the still guard blade by guard_clearance); with 0 the draws are those of before.
/// Throws ScenarioError when it cannot find enough attacks of a kind.
std::vector<GeneratedAttack> generate_attack_set(const Scenario& base, const AttackGeneratorOptions& o);
/// @brief The same attacks, their segments only.
std::vector<std::vector<AttackSegment>> generate_attacks(const Scenario& base,
                                                         const AttackGeneratorOptions& o);

/// @brief Whether the attack of `s` keeps its blade at least `clearance` from the defender's
/// still blade at Theta_0 over [0, t_end] (a conservative sweep, as the contact check).
bool clears_guard(const Scenario& s, double t_end, double clearance);

}  // namespace engarde
