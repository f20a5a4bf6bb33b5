#pragma once
/// @file scenario.hpp
/// @brief One scenario file holds a whole experiment (docs/scenario.md lists every key).
/// Files use the paper's units with the unit in the key name (`t_con_ms`, `qdot_max_deg_s`);
/// this struct holds SI values (m, s, rad). Defaults equal the paper's Table I. The settings each
/// part needs live beside that part (model/camera.hpp, estimation/settings.hpp,
/// control/settings.hpp); a Scenario gathers them with the attack script and the simulator's.
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "engarde/control/settings.hpp"
#include "engarde/estimation/settings.hpp"
#include "engarde/model/camera.hpp"
#include "engarde/model/scene.hpp"

namespace engarde {

/// @brief Bad scenario input. The message names the file, the line (where known), the key and
/// what was expected, e.g. `example1.toml:12:1: controller.gamma3: expected a number >= 0, got -1`.
class ScenarioError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// @brief One piece of the scripted attack: u_a = qdot from `from` until the next segment.
struct AttackSegment {
  double from = 0.0;  ///< s
  Vec6 qdot = Vec6::Zero();  ///< rad/s
};

/// @brief `sim.compute_delay` (SPEC 6.5, docs/scenario.md): when a cycle's plan takes effect.
/// kNone: at the cycle's time (free compute, a reference); kMeasured: after the solve's measured
/// wall time (the machine's load reaches the result); kBudget: exactly `compute_budget` after the
/// cycle's time, whatever the solve took (reproducible by seed), every cycle whose wall time
/// exceeded the budget counted as an overrun (RunResult::compute_overruns).
enum class ComputeDelay { kNone, kMeasured, kBudget };
/// @brief "none", "measured", "budget": the key's values.
inline const char* to_string(ComputeDelay d) {
  return d == ComputeDelay::kMeasured ? "measured" : d == ComputeDelay::kBudget ? "budget" : "none";
}

/// @brief `sim.replay_window` (docs/referee.md, "How near the other outcome"): where the
/// perturbed replays of a run offset its commands: over the whole run, only before the blades
/// first met, or only from then on.
enum class ReplayWindow { kWhole, kBeforeContact, kAfterContact };
/// @brief "whole", "before_contact", "after_contact": the key's values.
inline const char* to_string(ReplayWindow w) {
  return w == ReplayWindow::kBeforeContact ? "before_contact"
         : w == ReplayWindow::kAfterContact ? "after_contact"
                                            : "whole";
}

/// @brief `sim.referee` (docs/referee.md): "physics" simulates both arms and blades in MuJoCo
/// and the run goes on after the blades meet (blocked: the attacker's blade never reaches a
/// target); "touch" is the paper's rule, kinematic arms, the first touch of the blades ends
/// the run as blocked.
enum class Referee { kPhysics, kTouch };

struct SimSettings {
  double end = 0.4;            ///< s
  double dt = 1e-3;            ///< integration / contact-check step, s
  double blade_radius = 5e-3;  ///< m, both blades
  double hit_radius = 20e-3;   ///< m, attacker blade to a target point
  ComputeDelay compute_delay = ComputeDelay::kBudget;  ///< `sim.compute_delay`
  /// `sim.compute_budget_ms`: with compute_delay = kBudget every plan takes effect this long
  /// after its cycle's time, rounded up to the dt grid, s. 1 ms: the default cycle's CPU time is
  /// 0.37 / 0.62 / 0.78 ms median / p99 / max on a 2-core machine (`engarde bench`), so with the
  /// 1 ms simulation step the budget and the measured delay apply every plan at the same step.
  double compute_budget = 1e-3;
  Referee referee = Referee::kPhysics;  ///< `sim.referee`
  /// `sim.physics_dt_ms`: longest MuJoCo step; each sim.dt is split into
  /// ceil(dt / physics_dt) equal substeps (docs/referee.md), s
  double physics_dt = 1e-4;
  /// `sim.servo_hz`: bandwidth of both arms' joint servos (docs/referee.md), Hz
  double servo_hz = 20.0;
  /// `sim.blade_friction`: Coulomb friction between the blades (physics referee)
  double blade_friction = 0.3;
  /// `sim.contact_time_ms`: time constant of the blade contact (MuJoCo solref, critically
  /// damped); it stands for the blades' flex, which the rigid capsules lack (docs/referee.md), s
  double contact_time = 1e-3;
  /// `sim.reaction_ms`: no defender of any mode moves before this (its commands are zero: the
  /// physics servo holds Theta_0, the touch arm stands still), and the physical limit assumes
  /// the same (docs/limit.md), s. Unset: one camera frame period plus one T_int (the first frame
  /// must arrive, the first cycle must run on it); Scenario::reaction_time() resolves it.
  std::optional<double> reaction;
  /// `sim.reach_samples`: with the physical limit, also search this many constant commands
  /// (and as many refining steps) for the earliest meeting one command reaches in this world
  /// (ReachedMeet, docs/limit.md); 0 (the default): no search
  int reach_samples = 0;
  /// `sim.replay_samples`: after the run, replay the commands it sent this many times, each
  /// with seeded random offsets, and count the replays that block (PerturbedReplays; docs/referee.md,
  /// "How near the other outcome"); 0 (the default): no replays
  int replay_samples = 0;
  /// `sim.replay_sd`: the offsets' standard deviation, a fraction of each joint's speed limit
  double replay_sd = 0.5;
  /// `sim.replay_segment_ms`: each offset is held over this long from the reaction on, s
  double replay_segment = 0.035;
  ReplayWindow replay_window = ReplayWindow::kWhole;  ///< `sim.replay_window`
  unsigned replay_seed = 1;                           ///< `sim.replay_seed`: the offsets' draws
};

struct Scenario {
  std::string source;  ///< file it was read from (empty when built in code)
  std::string name;    ///< `name` key, or the file's stem
  Scene scene;
  Vec6 defender_q0 = Vec6::Zero();  ///< rad
  Vec6 attacker_q0 = Vec6::Zero();  ///< rad
  CameraSettings camera;
  EstimatorSettings estimator;
  ControllerSettings controller;
  DefenderSettings defender;
  std::vector<AttackSegment> attack;
  SimSettings sim;
  /// @brief Where each key was read from ("file:line"), so later checks can name it.
  std::map<std::string, std::string> key_locations;

  /// @brief "file:line: key" for messages about a key (the key alone when it came from a default).
  std::string where(const std::string& key) const;

  /// @brief Attacker joint velocity the script commands at time t (s).
  Vec6 attack_qdot(double t) const;
  /// @brief True attacker joint angles at time t (s): exact integral of the piecewise-constant
  /// script from attacker_q0.
  Vec6 attacker_q(double t) const;
  /// @brief `sim.reaction_ms` resolved (s): the key, or one frame period plus one T_int.
  double reaction_time() const;
};

/// @brief One `--set KEY=VALUE` override; VALUE is TOML (`0`, `"ekf"`, `[1,2,3]`).
struct Override {
  std::string key;
  std::string value;
};
/// @brief Parse "KEY=VALUE"; throws ScenarioError naming the argument when there is no '='.
Override parse_override(const std::string& arg);

/// @brief Read, override, and validate a scenario file. Throws ScenarioError on any bad input:
/// malformed TOML, unknown key, wrong type or length, out-of-range or non-finite value,
/// contradictory settings, missing robot file.
Scenario load_scenario(const std::string& path, const std::vector<Override>& overrides = {});
/// @brief Same, from TOML text; `name` stands for the file in messages and resolves relative paths.
Scenario load_scenario_text(const std::string& text, const std::string& name,
                            const std::vector<Override>& overrides = {});

/// @brief Checks that need the whole scenario (Theta_0 inside limits, targets on the safe side
/// of the blocking plane at the start, ...). Throws ScenarioError naming the key.
void validate(const Scenario& s);

/// @brief The fully resolved scenario as TOML (robot inline, every key explicit, file units).
/// Loading the text gives the same scenario: studies write it beside each result.
std::string to_toml(const Scenario& s);

/// @brief Human-readable listing of every resolved value, with the DH table and the scene.
std::string describe(const Scenario& s);

}  // namespace engarde
