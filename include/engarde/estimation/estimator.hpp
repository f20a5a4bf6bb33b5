#pragma once
/// @file estimator.hpp
/// @brief What every estimator of the attacker's arm takes and gives (paper section IV). The
/// RHE (rhe.hpp) and the EKF baseline (ekf.hpp) implement this interface; `make_estimator`
/// picks one from the scenario's `estimator.kind`.
#include <memory>
#include <string>

#include "engarde/estimation/settings.hpp"
#include "engarde/model/camera.hpp"
#include "engarde/model/scene.hpp"

namespace engarde {

/// @brief One camera frame as the estimator receives it.
struct Frame {
  double time = 0.0;               ///< exposure time, s
  Vec6 q_defender = Vec6::Zero();  ///< defender joint angles at exposure (encoders), rad
  SwordPixels pixels;              ///< centred px; *_seen is false where a point was not seen
};

/// @brief The attacker's state at one time, as estimated (or, for the oracle, as true).
struct AttackerEstimate {
  double time = 0.0;          ///< s
  Vec6 q = Vec6::Zero();      ///< Theta_a(t) = xi + T_obs u_a, rad
  Vec6 qdot = Vec6::Zero();   ///< u_a, rad/s
  Vec3 tip = Vec3::Zero();    ///< world sword tip implied by q, m
  Vec3 base = Vec3::Zero();   ///< world sword base implied by q, m
};

/// @brief The estimate of an attacker at Theta_a = q, u_a = qdot (rad, rad/s) at time t (s),
/// with the sword tip and base q implies: an estimator's output, or the truth an estimate is
/// judged against.
AttackerEstimate attacker_estimate(const Arm& attacker, double t, const Vec6& q, const Vec6& qdot);

enum class EstimatorStatus {
  kSolved,     ///< a solve converged (or stopped at its iteration limit with a usable result)
  kPredicted,  ///< too few observations: the last estimate was propagated with constant u_a
  kFailed,     ///< the solver failed; the last estimate was propagated instead
  /// The estimate failed the divergence test (EstimatorSummary::consistency above 1): it
  /// explains the pixels far worse than their noise allows (docs/estimator.md). RHE: the
  /// candidate (this solve, a cold re-solve from the prior, the last estimate propagated)
  /// closest to the pixels is kept; EKF: the state is kept and the covariance reset to the prior's.
  kDiverged,
};
const char* to_string(EstimatorStatus s);

/// @brief Report of one estimator update (Ceres-style Summary).
struct EstimatorSummary {
  EstimatorStatus status = EstimatorStatus::kPredicted;
  std::string message;
  int iterations = 0;
  double initial_cost = 0.0;
  double final_cost = 0.0;
  double residual_rms_px = 0.0;  ///< RMS reprojection error over the points used, px
  int frames_used = 0;           ///< frames in the window with at least one point seen
  /// Frames refused by add_frame since the last update: the sum of the three counts below.
  int frames_rejected = 0;
  int frames_non_finite = 0;     ///< NaN or infinite time, encoder angle or pixel of a point seen
  int frames_out_of_order = 0;   ///< older than the newest frame already taken
  int frames_outside_image = 0;  ///< a point marked seen lies off the sensor (beyond a margin)
  /// Divergence test statistic: the window's normalised squared pixel error (RHE: residuals of
  /// the solution; EKF: innovations, NIS) over its chi-square bound (docs/estimator.md). Above 1
  /// the update is kDiverged; 0 when nothing was tested.
  double consistency = 0.0;
  double wall_time = 0.0;        ///< s
  std::string BriefReport() const;
};

class Estimator {
 public:
  Estimator() = default;
  virtual ~Estimator() = default;
  /// An estimator owns its solver's state (a Ceres problem, a filter): not copyable, and
  /// neither is any estimator derived from it.
  Estimator(const Estimator&) = delete;
  Estimator& operator=(const Estimator&) = delete;
  /// @brief Add a frame. Frames with non-finite pixels or defender angles, older than the
  /// newest frame already added, or with a point marked seen off the sensor, are rejected
  /// (false) and counted, each kind apart, in the next summary.
  virtual bool add_frame(const Frame& frame) = 0;
  /// @brief Estimate the attacker at time t from the frames in [t - T_obs, t]. Never throws.
  virtual const AttackerEstimate& update(double t, EstimatorSummary* summary) = 0;
  /// @brief The last estimate, propagated with its constant u_a to time t.
  virtual AttackerEstimate predict(double t) const = 0;
};

/// @brief The estimator the settings ask for (`estimator.kind`), starting from its prior, for
/// the scene's arms and camera; `camera` gives the frame period and pixel noise.
std::unique_ptr<Estimator> make_estimator(const Scene& scene, const EstimatorSettings& e,
                                          const CameraSettings& camera);

}  // namespace engarde
