#pragma once
/// @file reached_meet.hpp
/// @brief How early the defender can be made to meet the attacker's blade in the judge's own
/// world, found by search: the earliest first touch that one constant joint-velocity command,
/// sent from the reaction on, reaches (`sim.reach_samples`; docs/limit.md, "What one command
/// reaches"). The physical limit bounds the earliest meeting from below; this is a meeting that
/// happens, so the earliest meeting lies between the two. A defender whose contact comes much
/// later than this loses time in its plans; a wide gap between this and the limit is the bound's.
#include <optional>

#include "engarde/io/scenario.hpp"

namespace engarde {

struct ReachedMeet {
  /// s: the earliest first touch found before the hit (and before sim.end); nothing when no
  /// command tried met the blade in time
  std::optional<double> meet;
  Vec6 command = Vec6::Zero();  ///< rad/s: the command that met it, held from the reaction
  double closest = 0.0;         ///< m: when none met, the closest the blades came (best command)
  int rollouts = 0;             ///< commands simulated
  double wall_time = 0.0;       ///< s
};

/// @brief Search constant commands u (within the speed limits) held from `reaction` (s) up to
/// `horizon` (s: the undefended hit, else sim.end), each simulated in the scenario's referee
/// world from Theta_0 at rest with the attack as scripted: `samples` commands (the 64 with
/// every joint at one of its speed limits first, then seeded uniform ones), then a pattern
/// search from each of the best four (each joint's command moved by a quarter of its limit,
/// halved down to 1/64 when no move helps, a quarter of `samples` rollouts each).
/// Deterministic for a seed.
ReachedMeet reached_meet(const Scenario& s, double reaction, double horizon, int samples,
                         unsigned seed = 1);

}  // namespace engarde
