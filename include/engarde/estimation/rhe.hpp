#pragma once
/// @file rhe.hpp
/// @brief Receding-horizon estimator of the attacker's arm, paper eq. (rhe), solved with Ceres.
///
/// Decision variables: xi = Theta_a(t - T_obs) (rad, size 6) and a constant u_a (rad/s, size 6).
/// Cost (eq. (rhe), discretised at the frames seen in the window; docs/estimator.md):
///
///   J = sum_k h lambda_k sum_{j in {t,b}, seen} || p^_j(tau_k) - q^_j(tau_k) ||^2
///       + alpha1 T_obs || u_a ||^2,          lambda_k = exp(alpha2 (tau_k - t)),
///
/// with time in ms, velocities in rad/ms and pixels in px: the unit system in which the paper's
/// alpha1 = alpha2 = 1e-2 make both terms matter without biasing the estimate (docs/estimator.md).
/// h is the camera frame period (quadrature weight of one frame).
///
/// Constraints: Theta_a at the window start and u_a are Ceres parameter bounds (Ceres'
/// bounded, projected trust region); Theta_a at the window end (xi + T_obs u_a; Theta_a is linear
/// in tau so both ends bound the whole window) and the depth >= epsilon_min of every point seen
/// are smooth quadratic penalties (one-sided, zero where satisfied, so they cannot bias a
/// feasible estimate).
///
/// Joint 6 turns the sword about its own axis, so theta_6 and u_6 move neither tip nor base:
/// xi_6 is held at the prior (a Ceres SubsetManifold), and u_6 is left to alpha1, which pulls
/// it to zero.
///
/// Divergence (docs/estimator.md): a solution whose reprojection errors over the window are
/// far above what the pixel noise allows (9 times their chi-square bound at p = 1 - 1e-6, with
/// 2 n - 10 degrees of freedom for n points seen; EstimatorSummary::consistency > 1) is a
/// wrong basin, an unconverged solve or a window the constant-u_a model does not fit. A
/// warm-started solve is then repeated cold, from the prior, and the lower cost J wins (as it
/// does for the first solve after a diverged one); if the winner fails the test too, the update
/// is kDiverged and keeps whichever of that solution and the last estimate (propagated)
/// reprojects closer to the window's pixels.
#include <memory>
#include <string>

#include "engarde/estimation/estimator.hpp"

namespace engarde {

/// @brief Settings of the RHE (Ceres-style Options). Defaults are the paper's Table I, and the
/// arrival formulation (formulation = kPaper is eq. (rhe) exactly).
struct RheOptions {
  double t_obs = 50e-3;          ///< T_obs, window length, s
  double alpha1 = 1e-2;          ///< velocity weight, px^2 / (rad/ms)^2 (see time_unit)
  double alpha2 = 1e-2;          ///< forgetting rate, 1/ms (see time_unit)
  /// @brief The time unit, in s, in which the paper's alpha1 and alpha2 are read: 1e-3 (ms).
  /// Only tests that demonstrate the unit decision change it (docs/estimator.md).
  double time_unit = 1e-3;
  double frame_period = 5e-3;    ///< h, quadrature weight of one frame, s
  int min_frames = 3;            ///< fewer frames with both points seen in the window: predict
  int max_iterations = 10;       ///< trust-region iterations per solve (either solver; 50: converged)
  /// @brief The own Levenberg-Marquardt (kLm) or Ceres' (kCeres), on the same cost functions.
  RheSolver solver = RheSolver::kLm;
  double function_tolerance = 1e-10;   ///< Ceres: relative cost decrease to stop
  double gradient_tolerance = 1e-14;   ///< Ceres: projected gradient max-norm to stop
  double parameter_tolerance = 1e-10;  ///< Ceres: relative step size to stop
  /// @brief Weight of the one-sided quadratic penalties (window-end joint bounds, rad^-2; depth
  /// below epsilon_min, m^-2), in units of the cost (px^2 ms).
  double penalty_weight = 1e8;
  int capacity = 64;             ///< frames kept (oldest dropped); must cover one window
  Vec6 prior_q = Vec6::Zero();     ///< first solve's starting Theta_a, rad (xi_6 is held here)
  Vec6 prior_qdot = Vec6::Zero();  ///< first solve's starting u_a, rad/s
  /// @brief A point marked seen farther than this off the sensor's edge makes add_frame refuse
  /// the frame, px (FromSettings: 1 px + 5 camera.noise_px).
  double image_margin_px = 1.0;
  /// @brief Pixel noise the divergence test assumes, px (FromSettings: camera.noise_px floored
  /// at 0.5 px, as the EKF's default).
  double pixel_noise = 0.5;
  /// @brief Divergence test (docs/estimator.md): the solution's squared reprojection errors
  /// over the window, in units of pixel_noise^2, may exceed their chi-square bound at this
  /// standard normal quantile (4.753: false alarm probability 1e-6) by `divergence_factor`
  /// (9: errors three times what the noise allows, so a noise misjudged by up to 3x is not
  /// taken for divergence).
  double divergence_z = 4.753;
  double divergence_factor = 9.0;

  /// @brief kArrival (default): every frame with a point seen enters, with an arrival cost and
  /// a robust loss; kPaper: eq. (rhe) exactly (docs/estimator.md).
  RheFormulation formulation = RheFormulation::kArrival;
  /// @brief Robust loss on each point's pixel error, and its scale, px (kArrival only).
  RheLoss loss = RheLoss::kHuber;
  double loss_scale_px = 3.0;
  /// @brief Arrival cost: the prior's std. devs (as the EKF's, ekf.hpp), rad and rad/s, and the
  /// white joint acceleration by which its covariance grows from one window to the next, rad/s^2.
  double prior_q_std = 0.2;
  double prior_qdot_std = 5.0;
  double arrival_accel_noise = 200.0;
  /// @brief Arrival formulation: each point's pixel error is multiplied by its confidence
  /// (SwordPixels; its noise taken as pixel_noise / confidence) before the robust loss. The
  /// paper's formulation weighs every point alike, as eq. (rhe) does.
  bool weigh_confidence = true;

  /// @brief False, with the reason in *error, when a setting is out of range.
  bool IsValid(std::string* error) const;
  /// @brief The options the estimator settings ask for, with the camera's frame period and
  /// pixel noise (all an RHE reads of a scenario).
  static RheOptions FromSettings(const EstimatorSettings& e, const CameraSettings& camera);
  /// @brief FromSettings(s.estimator, s.camera).
};

/// @brief Eq. (rhe) behind the Estimator interface. The Ceres problem, its cost functions and
/// the frame buffer are built once in the constructor and reused by every solve.
class RheEstimator final : public Estimator {
 public:
  using Vector12 = Eigen::Matrix<double, 12, 1>;  ///< (xi rad, u_a rad/s)

  /// @brief Throws std::invalid_argument when options.IsValid() fails (bad user input).
  RheEstimator(const Scene& scene, const RheOptions& options);
  ~RheEstimator() override;

  bool add_frame(const Frame& frame) override;
  const AttackerEstimate& update(double t, EstimatorSummary* summary) override;
  AttackerEstimate predict(double t) const override;

  const RheOptions& options() const;
  /// @brief Forget every estimate: the next solve starts cold, from the prior (frames are kept).
  void reset();
  /// @brief Set the warm start: the window starting at t0 (s) had Theta_a(t0) = xi (rad) and
  /// u_a = u (rad/s). The next solve starts from this, propagated to its own window.
  void set_warm_start(double t0, const Vec6& xi, const Vec6& u);
  /// @brief Decision variables of the last solve (or warm start): xi (rad), u_a (rad/s).
  Vector12 solution() const;

  /// @brief Load the frames in [t - T_obs, t] into the problem without solving (for
  /// inspection). Returns the number of frames in the window with both points seen.
  int load_window(double t);
  /// @brief Eq. (rhe) cost J (px^2 ms, penalties included) of the loaded window at
  /// (xi, u_a) = x (rad, rad/s); its gradient dJ/dx when `gradient` is given. Uses the same
  /// analytic Jacobians as the solver.
  double window_cost(const Vector12& x, Vector12* gradient = nullptr) const;
  /// @brief Jacobian (rows: the weighted pixel residuals of the points seen; 12 columns) at x,
  /// to check what the loaded window makes observable.
  Eigen::MatrixXd window_jacobian(const Vector12& x) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace engarde
