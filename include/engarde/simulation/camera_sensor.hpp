#pragma once
/// @file camera_sensor.hpp
/// @brief The simulated camera (SPEC 3.2, docs/camera.md): with camera.model = "ideal" the
/// ideal projection (model/scene.hpp) plus Gaussian pixel noise; with "rendered" a drawn image
/// (frame_renderer.hpp) segmented by the vision layer. Either way dropped frames and latency,
/// all seeded from the scenario.
#include <memory>
#include <random>

#include "engarde/estimation/estimator.hpp"
#include "engarde/io/scenario.hpp"

namespace engarde {

class RenderedCamera;
enum class MarkerMiss;  // vision/marker_segmenter.hpp (kept out of this header: OpenCV)

/// @brief One exposure as the run records it: what the ideal camera sees and what this camera
/// reported, for the segmentation error in summary.json and for `engarde run --frames`.
struct CameraRecord {
  double time = 0.0;                       ///< s
  long frame = 0;                          ///< frame number (seeds the rendered frame's noise)
  Vec6 q_defender = Vec6::Zero(), qdot_defender = Vec6::Zero();  ///< rad, rad/s
  SwordPixels ideal;                       ///< the noise-free projection (model/scene.hpp)
  SwordPixels seen;                        ///< what the camera reported (before a dropout)
  double tip_confidence = 0.0, base_confidence = 0.0;  ///< segmenter's (rendered); 1 ideal
  bool dropped = false;
  /// Rendered camera: sub-exposures averaged for the motion blur (FrameRenderer::exposure_samples:
  /// more than 1 when a marker moved over 1.5 px during the exposure); 0 for the ideal camera.
  int exposure_samples = 0;
  /// Rendered camera: why the segmenter did not report each marker ({} = kNone when it did).
  MarkerMiss tip_miss{}, base_miss{};
};

class CameraSensor {
 public:
  explicit CameraSensor(const Scenario& s);
  ~CameraSensor();
  /// @brief Expose a frame at time t. Returns false when the frame is dropped. The frame is
  /// delivered at t + latency. `qd_dot` is the defender's joint velocity during the exposure
  /// (the rendered camera's motion blur); `record`, when given, receives the exposure.
  bool capture(double t, const Vec6& q_defender, const Vec6& q_attacker, Frame* out,
               const Vec6& qd_dot = Vec6::Zero(), CameraRecord* record = nullptr);

 private:
  const Scenario& s_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> noise_{0.0, 1.0};
  std::uniform_real_distribution<double> uniform_{0.0, 1.0};
  std::unique_ptr<RenderedCamera> rendered_;
  long frames_ = 0;
};

}  // namespace engarde
