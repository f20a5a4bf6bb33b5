// The RHE's options: their checks, and how they follow from the estimator and camera settings.
#include <cmath>
#include <string>

#include "engarde/estimation/rhe.hpp"
#include "observation.hpp"

namespace engarde {

bool RheOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(t_obs > 0.0) || !std::isfinite(t_obs)) return fail("t_obs must be > 0");
  if (!(alpha1 >= 0.0) || !std::isfinite(alpha1)) return fail("alpha1 must be >= 0");
  if (!(alpha2 >= 0.0) || !std::isfinite(alpha2)) return fail("alpha2 must be >= 0");
  if (!(time_unit > 0.0) || !std::isfinite(time_unit)) return fail("time_unit must be > 0");
  if (!(frame_period > 0.0) || !std::isfinite(frame_period)) return fail("frame_period must be > 0");
  if (min_frames < 1) return fail("min_frames must be >= 1");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(penalty_weight > 0.0)) return fail("penalty_weight must be > 0");
  if (capacity < 2) return fail("capacity must be >= 2");
  if (!prior_q.allFinite() || !prior_qdot.allFinite()) return fail("prior must be finite");
  if (!(image_margin_px >= 0.0)) return fail("image_margin_px must be >= 0");
  if (!(pixel_noise > 0.0) || !std::isfinite(pixel_noise)) return fail("pixel_noise must be > 0");
  if (!std::isfinite(divergence_z) || !(divergence_factor > 0.0))
    return fail("divergence_z must be finite and divergence_factor > 0");
  if (!(loss_scale_px > 0.0) || !std::isfinite(loss_scale_px)) return fail("loss_scale_px must be > 0");
  if (!(prior_q_std > 0.0) || !(prior_qdot_std > 0.0) || !std::isfinite(prior_q_std) ||
      !std::isfinite(prior_qdot_std))
    return fail("prior std. devs must be > 0");
  if (!(arrival_accel_noise >= 0.0) || !std::isfinite(arrival_accel_noise))
    return fail("arrival_accel_noise must be >= 0");
  return true;
}

RheOptions RheOptions::FromSettings(const EstimatorSettings& e, const CameraSettings& camera) {
  RheOptions o = estimation_detail::window_options<RheOptions>(e, camera);
  o.alpha1 = e.alpha1;
  o.alpha2 = e.alpha2;
  o.min_frames = e.min_frames;
  o.max_iterations = e.max_iterations;
  o.frame_period = camera.frame_period;
  o.pixel_noise = estimation_detail::default_pixel_noise(camera.noise_px);
  o.formulation = e.formulation;
  o.loss = e.loss;
  o.loss_scale_px = e.loss_scale_px;
  o.arrival_accel_noise = e.arrival_accel_noise;
  return o;
}

}  // namespace engarde
