#pragma once
/// @file physical_limit.hpp
/// @brief The physical limit of a defence (SPEC 6.4, docs/limit.md): the earliest time at which
/// ANY defender with the arm's joint-position and speed limits, starting from Theta_0 after a
/// reaction time and knowing the whole attack in advance, could put its blade on the attacker's
/// blade before the attacker's blade reaches a target.
///
/// Model. The defender stands still at Theta_0 until the reaction time t_r, then moves each joint
/// at up to qdot_max_i, independently (no acceleration limit, no torque limit). At time t it can
/// therefore be at any pose of the box
///   B(t) = [q0 - qdot_max (t - t_r), q0 + qdot_max (t - t_r)]  intersected with  [-q_max, q_max]
/// (and only there). A block is possible at t when
///   f(t) = min_{q in B(t)} dist(blade_d(q), blade_a(t)) <= 2 * blade radius.
/// The earliest such t is found by conservative advancement: |f'| is bounded by the attacker's
/// blade speed plus the fastest any defender blade point can move, so after evaluating f(t) the
/// interval [t, t + (f(t) - 2r) / L] is proven clear. Each f(t) is a small bound-constrained
/// least-squares problem (5 joint angles and the two closest-point parameters on the blades),
/// solved by Ceres from several starts (warm start, the guard, seeded random poses of the box).
#include <optional>

#include "engarde/io/scenario.hpp"
#include "engarde/simulation/contact.hpp"

namespace engarde {

struct PhysicalLimitOptions {
  double reaction = 0.0;   ///< s: the defender cannot move before this
  int random_starts = 6;   ///< seeded random poses of the box per evaluation, besides warm and guard
  double tolerance = 1e-5; ///< s: earliest_block is proven clear up to this close to a witness
  unsigned seed = 1;       ///< of the random starts (the result is deterministic)
};

/// @brief The reaction time of a scenario: `sim.reaction_ms`, unset one camera frame period
/// (the first frame must arrive) plus one T_int (the first cycle must run). The simulator holds
/// every defender still until then and the limit lets its defender move from then: both read it
/// here, so they cannot disagree.
double default_reaction_time(const Scenario& s);

struct PhysicalLimit {
  /// Some defender within the limits can meet the attacker's blade no later than the hit
  /// (or than sim.end when the attack does not hit).
  bool blockable = false;
  /// s: no defender can meet the blade before this (a lower bound, exact up to `tolerance`);
  /// nothing when not blockable.
  std::optional<double> earliest_block;
  double horizon = 0.0;  ///< s: the end of the search: the undefended hit, else sim.end
  // The witness: a reachable pose whose blade meets the attacker's (when blockable).
  double witness_time = 0.0;   ///< s, within `tolerance` after earliest_block
  Vec6 witness_q = Vec6::Zero();
  double witness_distance = 0.0;  ///< between the blade axes at the witness, m (<= 2 r)
  int evaluations = 0;   ///< times at which f(t) was solved
  int local_solves = 0;  ///< Ceres solves over all starts
  double wall_time = 0.0;  ///< s
};

/// @brief The physical limit of scenario `s`'s attack. `hit_time` is the undefended hit (pass
/// undefended_hit_time(s)); nothing means the attack misses and the search runs to sim.end.
PhysicalLimit physical_limit(const Scenario& s, std::optional<double> hit_time,
                             const PhysicalLimitOptions& o);

/// @brief The joint box a defender starting still at q0 can reach at time `t` after moving from
/// `reaction` on (joint limits applied). Joint 6 is held: it only spins the blade on its axis.
void reachable_box(const ArmModel& m, const Vec6& q0, double t, double reaction, Vec6* lo, Vec6* hi);

/// @brief The closest the defender's blade can come to `attacker` with q in [lo, hi]: a
/// multi-start bound-constrained solve (what f(t) evaluates). `warm` (optional) is tried first.
/// Stops early once the distance is below `stop_below` (m; 0 never stops early).
struct ClosestReach {
  double distance = 0.0;  ///< between the blade axes, m
  Vec6 q = Vec6::Zero();  ///< where, inside the box
  int solves = 0;
};
ClosestReach closest_reach(const Arm& defender, const Vec6& lo, const Vec6& hi,
                           const BladeSegment& attacker, const Vec6* warm, int random_starts,
                           unsigned seed, double stop_below = 0.0);

/// @brief A bound on how fast any point of an arm's blade can move, m/s, when joint i turns at
/// |u_i|: sum over joints 1-5 of |u_i| times the farthest a blade point can be from o_i.
double blade_speed_bound(const ArmModel& m, const Vec6& u_abs);

}  // namespace engarde
