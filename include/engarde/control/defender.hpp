#pragma once
/// @file defender.hpp
/// @brief The defender you can lift out of the simulator: one object, one `step` per cycle.
///
///   engarde::Defender d(scenario);
///   every T_int:  const auto& r = d.step(t, q_own, new_frames);
///   every servo tick: send d.command_at(t_now) to the arm.
///
/// It holds the estimator and the controller and knows nothing of the simulator.
#include <memory>
#include <span>

#include "engarde/control/rhc.hpp"
#include "engarde/estimation/estimator.hpp"

namespace engarde {

/// @brief Everything one cycle produced, for inspection and logging.
struct DefenderStep {
  double time = 0.0;
  Vec6 command = Vec6::Zero();  ///< joint velocity command at `time`, rad/s
  AttackerEstimate estimate;    ///< what the controller planned against
  EstimatorSummary estimator;
  RhcSummary controller;
  bool planned = false;         ///< false in static mode
};

class Defender {
 public:
  explicit Defender(const Scenario& s);
  ~Defender();
  /// @brief One estimate-and-plan cycle at time t (s), given the arm's own joint angles (rad)
  /// and the camera frames that arrived since the last call. `truth`, when given, replaces the
  /// estimate (oracle mode). Never throws; the command is finite and within bounds.
  const DefenderStep& step(double t, const Vec6& q_own, std::span<const Frame> frames,
                           const AttackerEstimate* truth = nullptr);
  /// @brief The command of the current plan at time t (zero in static mode or before a plan).
  Vec6 command_at(double t) const;
  const Plan& plan() const;
  const Estimator& estimator() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace engarde
