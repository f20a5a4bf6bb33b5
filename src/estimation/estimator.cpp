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
    case EstimatorStatus::kDiverged: return "diverged";
  }
  return "unknown";
}

AttackerEstimate attacker_estimate(const Arm& attacker, double t, const Vec6& q, const Vec6& qdot) {
  AttackerEstimate e;
  e.time = t;
  e.q = q;
  e.qdot = qdot;
  const SwordPoints sp = sword_points(attacker, q);
  e.tip = sp.tip;
  e.base = sp.base;
  return e;
}

std::string EstimatorSummary::BriefReport() const {
  char buf[384];
  std::snprintf(buf, sizeof(buf),
                "%s: %d iterations, cost %.6g -> %.6g, rms %.3g px, consistency %.3g, %d frames "
                "used, %d rejected (%d non-finite, %d out of order, %d outside the image), %.3f ms",
                to_string(status), iterations, initial_cost, final_cost, residual_rms_px,
                consistency, frames_used, frames_rejected, frames_non_finite, frames_out_of_order,
                frames_outside_image, wall_time * 1e3);
  std::string out(buf);
  if (!message.empty()) out += " (" + message + ")";
  return out;
}

std::unique_ptr<Estimator> make_estimator(const Scene& scene, const EstimatorSettings& e,
                                          const CameraSettings& camera) {
  if (e.kind == EstimatorKind::kEkf)
    return std::make_unique<EkfEstimator>(scene, EkfOptions::FromSettings(e, camera));
  return std::make_unique<RheEstimator>(scene, RheOptions::FromSettings(e, camera));
}

}  // namespace engarde
