#pragma once
/// @file attack_generator.hpp
/// @brief Seeded attacks for studies (the paper's Fig. 6 set-up): constant attacker joint
/// velocities whose sword reaches a point of S_target when the defender stands still.
#include <vector>

#include "engarde/io/scenario.hpp"

namespace engarde {

struct AttackGeneratorOptions {
  int count = 20;
  unsigned seed = 1;
  double hit_min = 0.15;  ///< s: the undefended hit must come no earlier than this...
  double hit_max = 0.30;  ///< s: ...and no later than this
  double speed_fraction = 0.9;  ///< |u_a,i| <= this * qdot_max_i
};

/// @brief `count` attacks (one constant segment each) for the scene of `base`. Each draws a
/// target and a time T, solves for joint velocities (joints 1-5; joint 6 only spins the blade)
/// that put the tip on that target at T from random starts (damped Gauss-Newton), and keeps it
/// only if the undefended replay hits within [hit_min, hit_max] without touching the still
/// blade and within the joint limits. Deterministic in `seed`. Throws ScenarioError when it
/// cannot find enough attacks (the scene makes targets unreachable).
std::vector<std::vector<AttackSegment>> generate_attacks(const Scenario& base,
                                                         const AttackGeneratorOptions& o);

}  // namespace engarde
