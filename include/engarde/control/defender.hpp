#pragma once
/// @file defender.hpp
/// @brief The defender you can lift out of the simulator: one object, one `step` per cycle.
///
/// On a real arm, fill a DefenderConfig from what the arm and camera are (no attack script, no
/// simulator settings):
///
///   engarde::DefenderConfig c;
///   c.scene = my_scene;                 // both arms, targets, camera intrinsics and mount
///   c.camera.frame_period = 5e-3;       // s between frames
///   c.defender.t_int = 15e-3;           // s between cycles; c.estimator, c.controller: tuning
///   engarde::Defender d(c);
///   every T_int:  const auto& r = d.step(t, q_own, new_frames);
///   every servo tick of dt:  send d.send(t_now, dt) to the arm.
///
/// From a scenario file, `engarde::defender_config(scenario)` (io/defender_config.hpp) fills it.
/// It holds the estimator and the controller and knows nothing of the simulator.
#include <memory>
#include <span>

#include "engarde/control/rhc.hpp"
#include "engarde/estimation/estimator.hpp"

namespace engarde {

/// @brief What a Defender needs: the parts of a Scenario that describe the robot, its camera and
/// the defender's tuning, without the attack script and the simulator's settings.
struct DefenderConfig {
  Scene scene;  ///< both arms, the targets, the camera's intrinsics and mount
  /// @brief Camera timing: frame_period sizes the estimator's frame buffer, noise_px is the
  /// EKF's default measurement noise (the simulator's dropout, latency and seed are unused).
  CameraSettings camera;
  EstimatorSettings estimator;
  ControllerSettings controller;
  DefenderSettings defender;  ///< mode and T_int, s
};

/// @brief Everything one cycle produced, for inspection and logging.
struct DefenderStep {
  double time = 0.0;
  Vec6 command = Vec6::Zero();  ///< joint velocity command at `time`, rad/s
  /// The command the arm was executing when the cycle began (the last send()), rad/s: what
  /// the plan's command rate priced (RhcInput::u_applied)
  Vec6 applied = Vec6::Zero();
  AttackerEstimate estimate;    ///< what the controller planned against
  EstimatorSummary estimator;
  RhcSummary controller;
  bool planned = false;         ///< false in static mode
};

class Defender {
 public:
  explicit Defender(const DefenderConfig& config);
  ~Defender();
  /// @brief One estimate-and-plan cycle at time t (s), given the arm's own joint angles (rad)
  /// and the camera frames that arrived since the last call. `truth`, when given, replaces the
  /// estimate (oracle mode). Never throws; the command is finite and within bounds.
  const DefenderStep& step(double t, const Vec6& q_own, std::span<const Frame> frames,
                           const AttackerEstimate* truth = nullptr);
  /// @brief The same with the arm's measured joint velocities (rad/s), which the controller's
  /// "parry" formulation plans from. Without them the last command sent (sent()) stands in for
  /// them (exact for an arm that follows its commands at once). `inertia`, when given, is the
  /// arm's joint-space inertia and bias torques at (q_own, qdot_own), which
  /// controller.torque_rows bounds the plan's accelerations with.
  const DefenderStep& step(double t, const Vec6& q_own, const Vec6& qdot_own,
                           std::span<const Frame> frames, const AttackerEstimate* truth = nullptr,
                           const ArmInertia* inertia = nullptr);
  /// @brief The plan of the last step takes effect only at t_effective (s): the time its solve
  /// finished, on an arm the clock's time when step() returned. Until then command_at follows
  /// the plan before it (zero before the first). Without this call a plan takes effect at its
  /// step's time. The simulator calls it with the step's time plus the measured solve time or the
  /// compute budget (sim.compute_delay).
  void take_effect_at(double t_effective);
  /// @brief The joint velocity command at time t (s), rad/s: the plan in effect at t, finite and
  /// clamped to the arm's speed limits (zero in static mode or before a plan).
  Vec6 command_at(double t) const;
  /// @brief The command to send to the arm for the servo tick [t, t + dt) (s), rad/s:
  /// command_at(t + dt / 2) with each joint's change from the last command sent limited to
  /// `defender.command_accel_max` times dt (a joint with 0 is not limited). Call it once per
  /// tick, in time order, and send the arm exactly what it returns: the next cycle plans from
  /// it (RhcInput::u_applied). Finite and within the speed limits.
  Vec6 send(double t, double dt);
  /// @brief The last command send() returned, rad/s (zero before the first).
  const Vec6& sent() const;
  /// @brief The plan of the last step (in effect from its step time or take_effect_at's time).
  const Plan& plan() const;
  const Estimator& estimator() const;
  const DefenderConfig& config() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace engarde
