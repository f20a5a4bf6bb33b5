#include "engarde/simulation/camera_sensor.hpp"

namespace engarde {

bool CameraSensor::capture(double t, const Vec6& qd, const Vec6& qa, Frame* out) {
  // Draw every random number of a frame whether or not it is used, so one setting (say noise)
  // does not shift the random stream of another (dropouts) between runs.
  const double drop = uniform_(rng_);
  const double n[4] = {noise_(rng_), noise_(rng_), noise_(rng_), noise_(rng_)};
  out->time = t;
  out->q_defender = qd;
  out->pixels = observe_attacker(s_.scene, qd, qa);
  const double sd = s_.camera.noise_px;
  if (out->pixels.base_seen) out->pixels.base += sd * Vec2(n[0], n[1]);
  if (out->pixels.tip_seen) out->pixels.tip += sd * Vec2(n[2], n[3]);
  return drop >= s_.camera.dropout;
}

}  // namespace engarde
