#include "engarde/estimation/estimator.hpp"

#include <cstdio>

#include "engarde/estimation/ekf.hpp"
#include "engarde/estimation/rhe.hpp"

namespace engarde {

const char* to_string(EstimatorStatus s) {
  switch (s) {
    case EstimatorStatus::kSolved: return "solved";
    case EstimatorStatus::kPredicted: return "predicted";
    case EstimatorStatus::kFailed: return "failed";
  }
  return "unknown";
}

std::string EstimatorSummary::BriefReport() const {
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "%s: %d iterations, cost %.6g -> %.6g, rms %.3g px, %d frames used, %d rejected, "
                "%.3f ms",
                to_string(status), iterations, initial_cost, final_cost, residual_rms_px,
                frames_used, frames_rejected, wall_time * 1e3);
  std::string out(buf);
  if (!message.empty()) out += " (" + message + ")";
  return out;
}

std::unique_ptr<Estimator> make_estimator(const Scenario& s) {
  if (s.estimator.kind == EstimatorKind::kEkf)
    return std::make_unique<EkfEstimator>(s.scene, EkfOptions::FromScenario(s));
  return std::make_unique<RheEstimator>(s.scene, RheOptions::FromScenario(s));
}

}  // namespace engarde
