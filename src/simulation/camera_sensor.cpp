#include "engarde/simulation/camera_sensor.hpp"

#include "engarde/simulation/frame_renderer.hpp"

namespace engarde {

CameraSensor::CameraSensor(const Scenario& s) : s_(s), rng_(s.camera.seed) {
  if (s.camera.model == CameraModel::kRendered)
    rendered_ = std::make_unique<RenderedCamera>(s.scene, s.camera, s.sim.blade_radius);
}

CameraSensor::~CameraSensor() = default;

bool CameraSensor::capture(double t, const Vec6& qd, const Vec6& qa, Frame* out, const Vec6& qd_dot,
                           CameraRecord* record) {
  // Draw every random number of a frame whether or not it is used, so one setting (say noise)
  // does not shift the random stream of another (dropouts) between runs.
  const double drop = uniform_(rng_);
  const double n[4] = {noise_(rng_), noise_(rng_), noise_(rng_), noise_(rng_)};
  const long frame = frames_++;
  out->time = t;
  out->q_defender = qd;
  const SwordPixels ideal = observe_attacker(s_.scene, qd, qa);
  double conf[2] = {ideal.tip_seen ? 1.0 : 0.0, ideal.base_seen ? 1.0 : 0.0};
  int samples = 0;
  MarkerMiss miss[2] = {MarkerMiss::kNone, MarkerMiss::kNone};
  if (rendered_) {
    // The image carries its own noise (camera.sensor_noise_dn); noise_px is not added.
    const CameraShot shot{qd, qd_dot, qa, s_.attack_qdot(t), frame};
    const MarkerDetections d = rendered_->capture(shot);
    out->pixels = d.pixels();
    conf[0] = d.tip().confidence;
    conf[1] = d.base().confidence;
    miss[0] = d.tip().seen ? MarkerMiss::kNone : d.tip().miss;
    miss[1] = d.base().seen ? MarkerMiss::kNone : d.base().miss;
    if (record) samples = rendered_->renderer().exposure_samples(shot);
  } else {
    out->pixels = ideal;
    const double sd = s_.camera.noise_px;
    if (out->pixels.base_seen) out->pixels.base += sd * Vec2(n[0], n[1]);
    if (out->pixels.tip_seen) out->pixels.tip += sd * Vec2(n[2], n[3]);
  }
  const bool kept = drop >= s_.camera.dropout;
  if (record) {
    *record = {t, frame, qd, qd_dot, ideal, out->pixels, conf[0], conf[1], !kept, samples, miss[0], miss[1]};
  }
  return kept;
}

}  // namespace engarde
