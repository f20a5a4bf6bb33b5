#pragma once
/// @file ekf.hpp
/// @brief Extended Kalman filter baseline for the attacker's arm (SPEC 5, "what most people
/// would build"): state x = (Theta_a rad, u_a rad/s), constant-velocity model with white
/// acceleration noise, and the same pixel measurements and camera model as the RHE.
///
///   predict over dt:  Theta += dt u,  P = F P F^T + Q,
///     Q per joint = q^2 [dt^4/4  dt^3/2; dt^3/2  dt^2]  (acceleration q constant over dt);
///   update per frame with the points seen stacked: z = pixels (2 or 4),
///     h(x) = K Pi_0 q_j / [q_j]_z (as in eq. (rhe)), H = [d pixel / d Theta, 0], R = sigma^2 I,
///     Joseph-form covariance update (optionally iterated, EkfOptions::iterations).
///
/// Divergence (docs/estimator.md): each frame's normalised innovation squared
/// NIS = nu^T S^-1 nu is chi-square with as many degrees of freedom as pixel rows when the
/// filter is consistent. When the NIS summed over the frames fused in the last T_obs exceeds
/// 9 times its chi-square bound at p = 1 - 1e-6 (EstimatorSummary::consistency > 1), the
/// update is kDiverged: the filter has become overconfident. It keeps its state, its covariance
/// goes back to the prior's and the NIS history is cleared, so the next frames are weighed as
/// if it had just started (the classic covariance reset).
///
/// Joint 6 does not move tip or base, so its column of H is zero: theta_6 and u_6 stay at the
/// prior while their variance grows, exactly as the data dictate.
#include <memory>
#include <string>

#include "engarde/estimation/estimator.hpp"

namespace engarde {

/// @brief Settings of the EKF baseline (Ceres-style Options).
struct EkfOptions {
  double accel_noise = 50.0;     ///< q, std. dev. of the white joint acceleration, rad/s^2
  double pixel_noise = 1.0;      ///< measurement std. dev. assumed by the filter, px
  /// A point's measurement std. dev. is pixel_noise over its confidence (SwordPixels,
  /// docs/estimator.md); false: pixel_noise for every point.
  bool weigh_confidence = true;
  double prior_q_std = 0.2;      ///< initial std. dev. of Theta_a, rad
  double prior_qdot_std = 5.0;   ///< initial std. dev. of u_a, rad/s
  double t_obs = 50e-3;          ///< no frame seen in [t - T_obs, t]: status kPredicted, s
  int capacity = 64;             ///< frames waiting to be fused (oldest dropped)
  /// @brief Gauss-Newton relinearisations per frame update: 1 is the textbook EKF, more is the
  /// iterated EKF; 3, the scenario's default too (EstimatorSettings::ekf_iterations).
  int iterations = 3;
  Vec6 prior_q = Vec6::Zero();     ///< initial Theta_a, rad
  Vec6 prior_qdot = Vec6::Zero();  ///< initial u_a, rad/s
  /// @brief A point marked seen farther than this off the sensor's edge makes add_frame refuse
  /// the frame, px (FromSettings: 1 px + 5 camera.noise_px).
  double image_margin_px = 1.0;
  /// @brief Divergence test (docs/estimator.md): the NIS summed over the frames fused in the
  /// last T_obs may exceed its chi-square bound at this standard normal quantile (4.753: a
  /// false alarm probability of 1e-6 for a consistent filter) by at most `divergence_factor`
  /// (9: innovations three times what the filter's covariance allows).
  double divergence_z = 4.753;
  double divergence_factor = 9.0;

  /// @brief False, with the reason in *error, when a setting is out of range.
  bool IsValid(std::string* error) const;
  /// @brief The options the estimator settings ask for. The filter's pixel noise is
  /// estimator.ekf_pixel_noise_px, or when that is 0 (the default) camera.noise_px floored
  /// at 0.5 px, so a noiseless scenario does not make R singular.
  static EkfOptions FromSettings(const EstimatorSettings& e, const CameraSettings& camera);
  /// @brief FromSettings(s.estimator, s.camera).
};

/// @brief The EKF behind the Estimator interface. Allocation free after construction.
class EkfEstimator final : public Estimator {
 public:
  using Vector12 = Eigen::Matrix<double, 12, 1>;
  using Matrix12 = Eigen::Matrix<double, 12, 12>;

  /// @brief Throws std::invalid_argument when options.IsValid() fails (bad user input).
  EkfEstimator(const Scene& scene, const EkfOptions& options);
  ~EkfEstimator() override;

  bool add_frame(const Frame& frame) override;
  /// @brief Fuse every frame added with time <= t, in order, then predict to t.
  const AttackerEstimate& update(double t, EstimatorSummary* summary) override;
  AttackerEstimate predict(double t) const override;

  const EkfOptions& options() const;
  /// @brief Filter state (Theta_a rad, u_a rad/s) at the last fused frame, and its covariance.
  const Vector12& state() const;
  const Matrix12& covariance() const;
  /// @brief Time of the filter state, s.
  double state_time() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace engarde
