#pragma once
/// @file settings.hpp
/// @brief What the estimators need to be told (`[estimator]` in a scenario file, docs/scenario.md):
/// the settings live beside the solver, the scenario reader (io/) fills them.
#include "engarde/model/types.hpp"

namespace engarde {

enum class EstimatorKind { kRhe, kEkf };
/// @brief `estimator.formulation` (docs/estimator.md): the RHE that uses every frame, with an
/// arrival cost and a robust loss (default), or the paper's eq. (rhe) exactly.
enum class RheFormulation { kArrival, kPaper };
/// @brief `estimator.solver` (docs/estimator.md): the RHE's own Levenberg-Marquardt ("lm",
/// default: no allocation, microseconds per iteration) or Ceres ("ceres", the reference the
/// paper's examples keep).
enum class RheSolver { kLm, kCeres };
/// @brief `estimator.loss`: the robust loss on each point's pixel error (arrival formulation).
enum class RheLoss { kNone, kHuber, kCauchy };

struct EstimatorSettings {
  EstimatorKind kind = EstimatorKind::kRhe;
  double t_obs = 50e-3;   ///< T_obs, s
  double alpha1 = 1e-2;   ///< velocity weight (unit system: docs/estimator.md)
  double alpha2 = 1e-2;   ///< forgetting rate (unit system: docs/estimator.md)
  Vec6 prior_q = Vec6::Zero();     ///< first solve's starting Theta_a, rad (default: Theta_0)
  Vec6 prior_qdot = Vec6::Zero();  ///< first solve's starting u_a, rad/s
  /// Iterations per RHE solve (`estimator.max_iterations`): 10, the real-time cap (issue 19,
  /// docs/estimator.md: warm-started, the arrival RHE creeps along flat valleys for tens of
  /// iterations); 50 is the converged reference Examples 1 and 2 keep.
  int max_iterations = 10;
  int min_frames = 3;     ///< fewer frames with both points seen in the window: predict only
  double ekf_q_noise = 50.0;  ///< EKF process noise on u_a, rad/s^2 (white acceleration)
  /// EKF measurement noise assumed, px; 0 (default): camera.noise_px floored at 0.5 px.
  double ekf_pixel_noise = 0.0;
  /// Relinearisations per frame: 1 is the textbook EKF, more the iterated EKF. 3 by default: the
  /// textbook filter blocks 78 of the baselines' 200 attacks, the iterated one 173
  /// (docs/estimator.md, "The EKF baseline").
  int ekf_iterations = 3;
  RheFormulation formulation = RheFormulation::kArrival;  ///< `estimator.formulation`
  RheSolver solver = RheSolver::kLm;  ///< `estimator.solver`
  RheLoss loss = RheLoss::kHuber;  ///< `estimator.loss` (arrival formulation only)
  double loss_scale_px = 3.0;      ///< `estimator.loss_scale_px`: where the loss turns robust, px
  /// `estimator.arrival_accel_noise_rad_s2`: white joint acceleration by which the arrival
  /// cost's covariance grows between windows, rad/s^2. 10 since issue 19 (was 200): under the
  /// physics referee and the real-time controller it blocks more and errs less (docs/estimator.md).
  double arrival_accel_noise = 10.0;
  /// `estimator.pixel_weights`: "confidence" (default) takes each point's pixel noise as sigma
  /// over its confidence (SwordPixels, docs/estimator.md); "equal" gives every point sigma.
  bool weigh_confidence = true;
};

}  // namespace engarde
