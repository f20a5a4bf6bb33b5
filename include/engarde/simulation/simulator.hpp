#pragma once
/// @file simulator.hpp
/// @brief The closed loop (paper section VI): the true attacker follows its script, the camera on
/// the defender sees it at its frame period (noise, dropped frames, latency, sensor bounds),
/// the Defender runs every T_int, and its plan drives the defender until the next cycle. The
/// referee (sim.referee, simulation/referee.hpp) moves both arms and judges: "touch" integrates
/// them exactly (piecewise-constant velocities) and ends the run at blade contact (blocked);
/// "physics" simulates them in MuJoCo and the run goes on after contact. A run ends at a hit,
/// at sim.end (physics: blocked if the blades met, else timeout), or at a touch (touch).
#include <optional>
#include <vector>

#include "engarde/control/defender.hpp"
#include "engarde/io/scenario.hpp"
#include "engarde/simulation/camera_sensor.hpp"
#include "engarde/simulation/contact.hpp"
#include "engarde/simulation/perturbed_replay.hpp"
#include "engarde/simulation/physical_limit.hpp"
#include "engarde/simulation/referee.hpp"

namespace engarde {

enum class Outcome { kBlocked, kHit, kTimeout };
const char* to_string(Outcome o);

/// @brief One simulation step as recorded in trajectory.csv.
struct TrajectoryRow {
  double t = 0.0;
  Vec6 qd = Vec6::Zero(), ud = Vec6::Zero();  ///< defender angles and velocity, rad, rad/s
  Vec6 qa = Vec6::Zero(), ua = Vec6::Zero();  ///< true attacker angles and velocity
  bool has_estimate = false;
  Vec6 qa_est = Vec6::Zero(), ua_est = Vec6::Zero();  ///< estimate propagated to t
  Vec3 tip = Vec3::Zero(), base = Vec3::Zero();          ///< true attacker sword, world
  Vec3 tip_est = Vec3::Zero(), base_est = Vec3::Zero();  ///< estimated attacker sword, world
  bool frame = false;  ///< a camera frame was exposed at this step
  SwordPixels pixels;  ///< what it saw (after noise), when `frame`
  double blade_distance = 0.0;  ///< between the two blade segments, m
};

/// @brief One estimate-and-plan cycle: what the Defender reported, and the errors against truth.
struct CycleRecord {
  DefenderStep step;
  bool estimated = false;       ///< the estimator ran (rhc mode)
  Vec6 q_error = Vec6::Zero();  ///< |estimate - truth| per joint, rad
  double tip_error = 0.0, base_error = 0.0;  ///< m
  double cycle_time = 0.0;      ///< wall time of the whole step, s
  /// Time since the last frame with both tip and base seen reached the estimator (since the
  /// start when none has), s.
  double since_both = 0.0;
};

struct RunResult {
  Outcome outcome = Outcome::kTimeout;
  Referee referee = Referee::kPhysics;  ///< who judged (sim.referee)
  /// contact_time: when the blades first met (under "touch" that ends the run), s
  std::optional<double> contact_time, hit_time;  ///< s
  int contacts = 0;                 ///< separate touches of the blades (touch: 0 or 1)
  double max_contact_force = 0.0;   ///< largest normal force between the blades, N (physics)
  /// Where and when the blades touched first and last (touch: the one touch), docs/referee.md.
  std::optional<BladeTouch> first_touch, last_touch;
  std::optional<double> undefended_hit_time;     ///< the same attack against a still defender
  /// The physical limit of this attack (SimOptions::physical_limit; docs/limit.md).
  std::optional<PhysicalLimit> limit;
  double limit_reaction = 0.0;  ///< s: the reaction time the limit assumed
  /// The undefended hit and the limit came from an earlier run of the same attack in this
  /// process (SimOptions::reuse_attack_facts); limit->wall_time is then 0.
  bool limit_reused = false;
  double reaction = 0.0;  ///< s: sim.reaction_ms resolved; every command before it was zero
  /// sim.replay_samples > 0: the run's commands replayed with random offsets (PerturbedReplays)
  std::optional<PerturbedReplays> replays;
  int frames = 0, frames_both_seen = 0, frames_dropped = 0;
  int frames_tip_seen = 0, frames_base_seen = 0;  ///< frames in which that point was seen
  double end_time = 0.0;
  /// Wall time spent in the judged world, s: building it, every step of the run, and the
  /// undefended replay when this run made it (the referee's own cost; bench/referee_bench).
  double world_time = 0.0;
  long physics_steps = 0;  ///< MuJoCo steps of the run's judged world (0 under touch)
  /// Physics: how the defender's servo scaled the acceleration its command asked for, after
  /// each step from the reaction up to the first contact (docs/referee.md, "The servo's scale");
  /// empty under touch.
  std::vector<ServoScale> servo_scales;
  std::vector<double> servo_times;  ///< s: the time of each of servo_scales (after its step)
  int limit_violations = 0;  ///< steps where a command or joint left its bounds (must be 0)
  /// sim.compute_delay = "budget": cycles whose wall time exceeded sim.compute_budget_ms (the
  /// plan still took effect at the budget: the run assumed compute this machine did not give)
  int compute_overruns = 0;
  /// @brief Longest stretch, s, in which no frame with both tip and base seen reached the
  /// estimator (occlusion, dropped frames, latency at the start, a camera that sees nothing).
  double longest_blind = 0.0;
  std::vector<CycleRecord> cycles;
  std::vector<TrajectoryRow> trajectory;
  std::vector<CameraRecord> camera_frames;  ///< every exposure, dropped ones included
  double visible_fraction() const { return frames ? double(frames_both_seen) / frames : 0.0; }
};

struct SimOptions {
  bool record_trajectory = true;
  bool replay_undefended = true;  ///< also compute undefended_hit_time
  /// Also compute the physical limit (needs replay_undefended), with this reaction time
  /// (negative: default_reaction_time(s)).
  bool physical_limit = true;
  double limit_reaction = -1.0;
  /// Reuse the undefended hit and the limit an earlier run in this process computed for the
  /// same attack, arms, targets, judged world and reaction (they depend on nothing else, so a
  /// study computes them once per attack instead of once per variant). Off: always computed.
  bool reuse_attack_facts = true;
};

/// @brief Run one scenario to its end. Deterministic for a given scenario (seeded), except the
/// timing fields (wall times and compute_overruns; with sim.compute_delay = "measured", also
/// what depends on them).
RunResult simulate(const Scenario& s, const SimOptions& options = {});

/// @brief When the scripted attack hits a target if the defender never moves (nothing if it
/// misses before sim.end or, under the touch referee, touches the still blade; under the
/// physics referee the still blade must actually stop it).
std::optional<double> undefended_hit_time(const Scenario& s);

}  // namespace engarde
