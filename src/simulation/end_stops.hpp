#pragma once
/// @file end_stops.hpp
/// @brief The arm's end stops, shared by the closed loop (simulator.cpp) and the perturbed
/// replays of its commands (perturbed_replay.cpp). Internal to the library.
#include <cmath>

#include "engarde/model/arm.hpp"

namespace engarde {

// The arm's end stops: a joint that the command would drive past its limit within the step stops
// at the limit. Defender::command_at already gives a finite command within the speed limits;
// either kind of correction is counted, since a plan that needs one broke the controller's
// bounds (docs/outputs.md, limit_violations must be 0).
inline Vec6 at_end_stops(const ArmModel& m, const Vec6& qd, Vec6 u, double dt, int* violations) {
  bool clipped = false;
  for (int i = 0; i < kJoints; ++i) {
    if (!std::isfinite(u[i]) || std::abs(u[i]) > m.qdot_max[i] * (1 + 1e-9)) clipped = true;
    const double next = qd[i] + u[i] * dt;
    if (std::abs(next) > m.q_max[i] + 1e-9) {
      u[i] = (std::copysign(m.q_max[i], next) - qd[i]) / dt;
      clipped = true;
    }
  }
  if (clipped) ++*violations;
  return u;
}

}  // namespace engarde
