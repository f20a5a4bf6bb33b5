#pragma once
/// @file rhc.hpp
/// @brief The receding-horizon controller of paper eq. (rhc), solved with IPOPT.
/// Options come from ControllerSettings; each solve fills an RhcSummary; a failed solve is a
/// status in the summary (slack recovery, then the shifted previous plan, then stopping), never
/// an exception.
#include <memory>
#include <string>
#include <vector>

#include "engarde/io/scenario.hpp"

namespace engarde {

/// @brief Piecewise-constant joint velocities: u[k] holds on [t0 + k dt, t0 + (k+1) dt).
struct Plan {
  double t0 = 0.0;
  double dt = 5e-3;
  std::vector<Vec6> u;
  /// @brief The command at time t; zero outside the plan.
  Vec6 command_at(double t) const;
};

/// @brief What the controller is given each cycle.
struct RhcInput {
  double time = 0.0;
  Vec6 q_defender = Vec6::Zero();     ///< Theta_d(t), rad
  Vec6 q_attacker = Vec6::Zero();     ///< estimated Theta_a(t), rad
  Vec6 qdot_attacker = Vec6::Zero();  ///< estimated u_a, held constant over T_con, rad/s
};

enum class RhcStatus {
  kOptimal,   ///< IPOPT solved the problem as posed
  kSlack,     ///< infeasible or failed; the L1-penalised slack problem was solved instead
  kShifted,   ///< both failed; the previous plan shifted by T_int was used
  kStopped,   ///< nothing usable; zero velocity
};
const char* to_string(RhcStatus s);

struct RhcSummary {
  RhcStatus status = RhcStatus::kStopped;
  std::string solver_message;  ///< IPOPT's return status
  int iterations = 0;
  double cost = 0.0;
  double phi1 = 0.0, phi2 = 0.0, phi3 = 0.0, effort = 0.0;  ///< unweighted terms
  double max_violation = 0.0;  ///< largest constraint violation of the plan, in its units
  double wall_time = 0.0;      ///< s
  std::string BriefReport() const;
};

class Rhc {
 public:
  Rhc(const Scene& scene, const ControllerSettings& settings, double t_int);
  ~Rhc();
  Rhc(const Rhc&) = delete;
  Rhc& operator=(const Rhc&) = delete;
  /// @brief Plan from this state, warm-started from the previous plan shifted to `in.time`.
  /// Never throws; every command in the plan is within the joint-speed bounds and keeps the
  /// joint angles within their bounds.
  const Plan& solve(const RhcInput& in, RhcSummary* summary);
  const Plan& plan() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace engarde
