#pragma once
/// @file perturbed_replay.hpp
/// @brief How near a run came to the other outcome (`sim.replay_samples`; docs/referee.md,
/// "How near the other outcome"). The run's sent commands are replayed open loop in the judged
/// world, each replay with seeded random offsets added to them, and the replays that block are
/// counted. A block that most replays keep is robust; a miss that some replays turn into a block
/// was near one, and the window (before or after the blades first met) says which part of the
/// run decided it. The replays are not the defender: they do not see or plan, they only ask what
/// the same arm moving a little differently would have met.
#include <optional>
#include <vector>

#include "engarde/io/scenario.hpp"
#include "engarde/simulation/contact.hpp"

namespace engarde {

/// @brief What one replay of a run's commands did in the judged world.
struct ReplayOutcome {
  bool blocked = false;         ///< the referee's rule: touch: the blades met; physics: met, never hit
  std::optional<double> contact;  ///< s: the blades' first touch
  std::optional<double> hit;      ///< s: the attacker's blade reached a target
  std::optional<BladeTouch> first_touch;  ///< where along both blades they first met
};

/// @brief Where a set of replays first met the blade: how many met it, and the medians of
/// their first touch's time (s) and place along the defender's and the attacker's blade (m).
struct ReplayMeetings {
  int replays = 0;
  double time = 0.0, defender = 0.0, attacker = 0.0;
};

/// The replays' offsets are compared over the first this many stretches from the reaction...
inline constexpr int kOffsetStretches = 6;
/// ...when at least this many replays blocked and this many did not.
inline constexpr int kOffsetGroupMin = 3;

/// @brief Which way the replays that blocked moved differently from those that did not. For
/// each stretch of `sim.replay_segment` from the reaction (at most kOffsetStretches, and only
/// stretches that begin inside the replays' window) and each joint: the mean offset of the
/// blocking replays minus that of the others, in fractions of the joint's speed limit, signed by
/// the way the run's own command drove that joint over that stretch. Positive: the replays that
/// blocked drove the joint faster the way the run drove it (or less hard against it). Empty
/// when fewer than kOffsetGroupMin replays fell on either side, or when the window begins after
/// the reaction ("after_contact").
struct OffsetEffect {
  std::vector<Vec6> faster;  ///< per stretch
};

/// @brief The OffsetEffect of replays with `offsets[i]` (per stretch) and outcome `blocked[i]`,
/// over the first `stretches` stretches (each replay has at least that many), where
/// `direction[m]` is the run's mean command over stretch m (only its signs are used; a joint
/// the run left still counts as driven the positive way).
OffsetEffect offset_effect(const std::vector<std::vector<Vec6>>& offsets, const std::vector<bool>& blocked,
                           const std::vector<Vec6>& direction, int stretches);

/// @brief The replays of one run.
struct PerturbedReplays {
  int samples = 0;  ///< replays with offsets
  int blocked = 0;  ///< of them, replays that blocked
  /// The replay without offsets gave the run's outcome, first touch and hit time (to 1e-9 s):
  /// the world is deterministic and the replays are of this run. False is a bug, reported.
  bool reproduced = false;
  /// The first touches of the replays that blocked and of those that met the blade and did not
  /// block: with the run's own, the place to look for what made the difference.
  ReplayMeetings blocked_met, other_met;
  OffsetEffect offsets;  ///< which way the blocking replays moved differently
  double segment = 0.0;  ///< s: each offset's stretch (sim.replay_segment)
};

/// @brief Replay `commands` (rad/s, one per simulation step from t = 0, as the run sent them to
/// the arm; the last one is held after they end) in a fresh world of `s`, with `offsets[j]` (a
/// fraction of each joint's speed limit) added over the j-th stretch of `s.sim.replay_segment`
/// from `reaction` on (the last one held to the end) wherever the time lies in [from, until).
/// Each command is then clipped to the speed limits and the end stops, as the run's were.
ReplayOutcome replay_commands(const Scenario& s, const std::vector<Vec6>& commands, double reaction,
                              const std::vector<Vec6>& offsets = {}, double from = 0.0,
                              double until = 1e9);

/// @brief `s.sim.replay_samples` replays of a run with the offsets drawn from N(0,
/// `s.sim.replay_sd`) per joint and stretch (seeded by `s.sim.replay_seed`: the same scenario and
/// run give the same count), applied within `s.sim.replay_window` of the run's first touch
/// `contact` (no touch: "before_contact" is the whole run and "after_contact" is empty). `run`
/// is the run's own outcome, which the replay without offsets is checked against.
PerturbedReplays perturbed_replays(const Scenario& s, const std::vector<Vec6>& commands,
                                   double reaction, const ReplayOutcome& run);

}  // namespace engarde
