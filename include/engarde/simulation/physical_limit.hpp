#pragma once
/// @file physical_limit.hpp
/// @brief The physical limit of a defence (SPEC 6.4, docs/limit.md): the earliest time at which
/// ANY defender with the arm's joint-position, speed and acceleration limits (the referee's arm),
/// starting from Theta_0 after a reaction time and knowing the whole attack in advance, could put
/// its blade on the attacker's blade before the attacker's blade reaches a target. The attack is
/// where the referee moves it before any contact (AttackerPath).
///
/// Model. The defender stands still at Theta_0 until the reaction time t_r, then moves each joint
/// independently at up to qdot_max_i, changing its speed at up to an acceleration A_i
/// (limit_acceleration: under the physics referee a bound from the torque limits and the arm's
/// masses; under touch the robot file's qddot_max_deg_s2, none if unset). From rest, joint i can
/// have moved by at most D_i(tau) = A tau^2 / 2 for tau = t - t_r <= V / A, V tau - V^2 / (2 A)
/// after, so at time t the defender can be at any pose of the box
///   B(t) = [q0 - D(t - t_r), q0 + D(t - t_r)]  intersected with  [-q_max, q_max]
/// (and only there; D = qdot_max tau without an acceleration limit). A block is possible at t when
///   f(t) = min_{q in B(t)} dist(blade_d(q), blade_a(t)) <= 2 * blade radius.
/// Under the physics referee the poses must also lie in the coupled bound (CoupledBound: the
/// joints cannot all have their largest accelerations at once), and f(t) is the larger of the
/// two minima, each over a set that holds every pose the arm can have.
/// The earliest such t is found by conservative advancement: |f'| is bounded by the attacker's
/// blade speed plus the fastest any defender blade point can move, so after evaluating f(t) the
/// interval [t, t + (f(t) - 2r) / L] is proven clear. Each f(t) is a small bound-constrained
/// least-squares problem (5 joint angles and the two closest-point parameters on the blades),
/// solved by Ceres from several starts (warm start, the guard, seeded random poses of the box).
#include <optional>
#include <vector>

#include "engarde/io/scenario.hpp"
#include "engarde/simulation/contact.hpp"
#include "engarde/simulation/reached_meet.hpp"

namespace engarde {

/// @brief How far each joint of the defender can have moved from Theta_0 a moving time tau
/// after its reaction (docs/limit.md, "What it assumes"): the joint's speed bound psi(tau) starts
/// at rest and grows at psi' = min(qddot(tau), w (V - psi)) up to V = qdot_max: qddot is the
/// torque bound (piecewise constant in tau, stretches ending at until[k]), w the servo's velocity
/// loop rate (0: none). Tabulated on a grid of `step` by explicit Euler, which overestimates
/// both psi and the displacement (psi' decreases in psi; each step moves at its end speed).
/// No stretch and no servo: V tau (the velocity limits alone).
struct AccelerationBound {
  std::vector<double> until;   ///< s of moving time: the end of each stretch of the torque bound
  std::vector<Vec6> qddot;     ///< rad/s^2 per joint over each stretch (nondecreasing)
  double servo_rate = 0.0;     ///< 1/s: w of the servo's velocity loop (0: not assumed)
  double servo_until = 0.0;    ///< s of moving time: the servo term holds before this
  double bias_share = 0.0;     ///< physics: the largest |bias_j| / torque_max_j at the samples
  double lead = 0.0;           ///< s: the table starts this much before the reaction
  double step = 1e-4;          ///< s: the table's grid
  std::vector<Vec6> reach;     ///< rad: reach[k] bounds the displacement after k * step - lead
  /// @brief How far joint i can have moved after moving time `tau` (s), rad.
  double displacement(int i, double tau, const ArmModel& m) const { return displacement(i, tau, m.qdot_max); }
  /// @brief The same for coordinates whose speeds are bounded by `speed` (CoupledBound).
  double displacement(int i, double tau, const Vec6& speed) const;
  /// @brief Fill `reach` up to moving time `horizon` (s) for the arm's speed limits.
  void tabulate(const ArmModel& m, double horizon) { tabulate(m.qdot_max, horizon); }
  void tabulate(const Vec6& speed, double horizon);
};

/// @brief The limit's second, coupled bound (physics referee; docs/limit.md, "The coupled
/// bound"): on p = M0 (q - q0), M0 the defender's mass matrix at Theta_0, instead of on each
/// joint alone. The box above bounds each joint by the most the torques of all joints together
/// can accelerate it, as if every joint could take that most at once; they cannot (J3's 339
/// rad/s^2 needs the other joints' torques to whip it, which moves them too). Along a trajectory
/// with no contact, p'' = M0 M(q)^-1 (tau - bias) and p' = M0 qdot, so
///   |p''_j| <= sum_k |(M0 M^-1)_jk| tau_max_k + |(M0 M^-1 bias)_j|  and  |p'_j| <= (|M0| qdot_max)_j,
/// sampled per stretch as the box's bound is (the same poses and speeds, the same margin). Near
/// the guard M0 M^-1 is about the identity, so p_j moves at most as torque j alone could push it:
/// the reachable poses lie in a parallelotope of q, much smaller than the box that bounds it.
struct CoupledBound {
  Mat6 m0 = Mat6::Identity();      ///< the defender's mass matrix at Theta_0, kg m^2
  Mat6 m0_inv = Mat6::Identity();  ///< its inverse
  Vec6 speed = Vec6::Zero();       ///< (|M0| qdot_max)_j, the most |p'_j| can be
  AccelerationBound p;             ///< p's reach: qddot is the bound on |p''| (no servo term)
  bool active() const { return !p.reach.empty(); }
  /// @brief Whether q lies within the bound `tau` s after the reaction (tol relative).
  bool contains(const Vec6& q0, const Vec6& q, double tau, double tol = 1e-9) const;
};

struct PhysicalLimitOptions {
  double reaction = 0.0;   ///< s: the defender cannot move before this
  int random_starts = 6;   ///< seeded random poses of the box per evaluation, besides warm and guard
  double tolerance = 1e-5; ///< s: earliest_block is proven clear up to this close to a witness
  unsigned seed = 1;       ///< of the random starts (the result is deterministic)
  /// Assume the arm's acceleration limits under the scenario's referee (limit_acceleration).
  /// Off: velocity limits only (an arm that changes speed at once).
  bool acceleration = true;
  int acceleration_samples = 200;  ///< poses per stretch at which the physics bound samples the dynamics
  double acceleration_margin = 1.25;  ///< the sampled bound times this (poses between samples)
  /// With `acceleration`, under the physics referee: also bound p = M0 (q - q0) (CoupledBound),
  /// and take f(t) as the larger of the two bounds' closest approaches. Off: the box alone.
  bool coupled = true;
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
  AccelerationBound acceleration;  ///< what the box assumed (limit_acceleration)
  CoupledBound coupled;            ///< what the coupled bound assumed (limit_coupling; inactive: none)
  /// The earliest meeting one constant command reaches (sim.reach_samples > 0; simulate()
  /// fills it beside the limit): earliest_block <= the earliest meeting <= reached->meet
  std::optional<ReachedMeet> reached;
  int evaluations = 0;   ///< times at which f(t) was solved
  int local_solves = 0;  ///< Ceres solves over all starts
  double wall_time = 0.0;  ///< s
};

/// @brief The physical limit of scenario `s`'s attack. `hit_time` is the undefended hit (pass
/// undefended_hit_time(s)); nothing means the attack misses and the search runs to sim.end.
PhysicalLimit physical_limit(const Scenario& s, std::optional<double> hit_time,
                             const PhysicalLimitOptions& o);

/// @brief The joint box a defender starting still at q0 can reach at time `t` after moving from
/// `reaction` on (joint limits applied), at up to qdot_max and, when given, changing its speed
/// within `acc` (limit_acceleration). Joint 6 is held: it only spins the blade on its axis.
void reachable_box(const ArmModel& m, const Vec6& q0, double t, double reaction, Vec6* lo, Vec6* hi,
                   const AccelerationBound* acc = nullptr);

/// @brief limit_acceleration(s, horizon, o): how the limit assumes the defender of `s` can change
/// its speed from its reaction up to `horizon` (s), docs/limit.md, tabulated.
///  - Physics referee: before the blades meet no contact force acts, so M(q) qddot + bias(q, qdot)
///    = tau with every |tau_j| <= torque_max_j, hence |qddot_i| <= sum_j |M^-1_ij| tau_max_j +
///    |(M^-1 bias)_i|. Piecewise in time: for the k-th stretch of `kAccelerationStretches`
///    (moving time up to until[k]) the largest of that bound over `o.acceleration_samples` seeded
///    poses of the box the velocity limits allow by then, and speeds within them (the guard at
///    rest among them), times `o.acceleration_margin` (for the poses between samples). A later
///    stretch never assumes less than an earlier one.
///    The servo's velocity loop (docs/referee.md) asks qddot = s w (v - qdot) with |v| <= V and
///    s in [0, 1] whenever the bias forces alone stay within the torque limits (checked at the
///    samples; otherwise the servo term is not assumed), so psi' <= w (V - psi) too; w is
///    raised to -ln(1 - w h) / h and the table led by h for MuJoCo's steps h (semi-implicit
///    Euler moves each step at its end speed).
///  - Touch referee: the robot file's qddot_max (one stretch, led by sim.dt / 2: the kinematic
///    arm's speed changes in steps held over sim.dt); none when unset.
/// None (velocity limits only) when o.acceleration is off.
AccelerationBound limit_acceleration(const Scenario& s, double horizon, const PhysicalLimitOptions& o);

/// @brief limit_coupling(s, horizon, o): the coupled bound (CoupledBound) of the defender of
/// `s`, from the same samples of the dynamics as limit_acceleration's (computed once for both),
/// tabulated up to `horizon` (s). Inactive under the touch referee or with o.acceleration or
/// o.coupled off.
CoupledBound limit_coupling(const Scenario& s, double horizon, const PhysicalLimitOptions& o);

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

/// @brief The attacker's joint angles over time as the limit assumes them: under the touch
/// referee its script; under physics the undefended replay's (its servo lags the script as its
/// torques allow, and nothing the defender does reaches it before the blades meet).
struct AttackerPath {
  double dt = 0.0;         ///< s between samples (sim.dt; physics only)
  std::vector<Vec6> q;     ///< rad, at 0, dt, 2 dt, ... past the horizon (physics only)
  Vec6 speed = Vec6::Zero();  ///< rad/s: the fastest each joint moves (script or replay)
  /// @brief Joint angles at t: the script's, or the samples' linear interpolation.
  Vec6 at(const Scenario& s, double t) const;
};
AttackerPath attacker_path(const Scenario& s, double horizon);

/// @brief A bound on how fast any point of an arm's blade can move, m/s, when joint i turns at
/// |u_i|: sum over joints 1-5 of |u_i| times the farthest a blade point can be from o_i.
double blade_speed_bound(const ArmModel& m, const Vec6& u_abs);

}  // namespace engarde
