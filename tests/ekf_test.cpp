// Tests of the EKF baseline (src/estimation/ekf.cpp).
#include "engarde/estimation/ekf.hpp"

#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>

#include <cmath>

#include "estimation_support.hpp"

namespace engarde::testing_support {
namespace {

// Feed frames and update every `every` s up to t_end; returns the last estimate.
AttackerEstimate run(Estimator* est, const std::vector<Frame>& frames, double every, double t_end,
                     EstimatorSummary* sum) {
  size_t i = 0;
  AttackerEstimate e;
  for (int k = 1; every * k <= t_end + 1e-9; ++k) {
    const double t = every * k;
    while (i < frames.size() && frames[i].time <= t + 1e-9) est->add_frame(frames[i++]);
    e = est->update(t, sum);
  }
  return e;
}

TEST(Ekf, MeasurementAndMotionModelsAreExact) {
  // Started on the truth with a tight prior, noiseless pixels must keep the filter on the
  // truth: its projection, Jacobian and constant-velocity prediction are those of the scene.
  const Scenario s = example(1);
  EkfOptions o = EkfOptions::FromSettings(s.estimator, s.camera);
  o.prior_q = s.attacker_q0;
  o.prior_qdot = s.attack_qdot(0.0);
  o.prior_q_std = 1e-6;
  o.prior_qdot_std = 1e-6;
  EkfEstimator ekf(s.scene, o);
  EstimatorSummary sum;
  const AttackerEstimate e = run(&ekf, record(s, 0.0, 0.045), 0.005, 0.045, &sum);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved);
  EXPECT_LT(max_err5(e.q, truth(s, 0.045).q), 1e-9);
  EXPECT_LT(max_err5(e.qdot, truth(s, 0.045).qdot), 1e-9);
  EXPECT_LT(sum.residual_rms_px, 1e-6);
}

TEST(Ekf, NoiselessFromThePriorConvergesButNotTo1e6) {
  // From the prior (Theta_0, 0) the EKF closes most of the gap in the 10 frames where both
  // points are seen, but not to the RHE's 1e-6: the window has weakly observable velocity
  // directions (singular values 2e-4 of the largest, rhe_test), where the filter's Gaussian
  // summary of the first, badly linearised frames dominates the little the pixels add. This
  // test pins that behaviour (docs/estimator.md); the RHE side is rhe_test's
  // NoiselessColdSolveRecoversTheAttack.
  const Scenario s = example(1);
  EkfEstimator ekf(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
  EstimatorSummary sum;
  const AttackerEstimate e = run(&ekf, record(s, 0.0, 0.045), 0.015, 0.045, &sum);
  const AttackerEstimate tr = truth(s, 0.045);
  const AttackerEstimate prior = ekf.predict(0.045);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  const double q_err0 = max_err5(s.estimator.prior_q, tr.q);
  EXPECT_LT(max_err5(e.q, tr.q), 0.25 * q_err0);
  EXPECT_LT((e.tip - tr.tip).norm(), 0.02);
  EXPECT_LT((e.base - tr.base).norm(), 0.01);
  EXPECT_GT(max_err5(e.qdot, tr.qdot), 1e-6);  // the documented limitation
  EXPECT_EQ(prior.q, e.q);                     // predict(t) at the update time is the estimate
  // theta_6 has a zero column in H: it stays at the prior (to round-off in P).
  EXPECT_NEAR(e.q[5], s.estimator.prior_q[5], 1e-12);
}

// Where the data make the state observable, the EKF recovers it to 1e-6 too: it needs many
// frames, not Example 1's ten. The attack is Example 1's u_a at 5 % of its speed, so the camera
// (defender still at Theta_0) sees tip and base in every frame of the first second (checked:
// observability here is "both points in >= 190 of the 201 frames, and the sword moves 0.05 rad
// per joint"). The filter is tuned to the truth it is given: a constant velocity (acceleration
// noise 1e-4 rad/s^2), noiseless pixels (1e-2 px assumed) and 5 Gauss-Newton relinearisations
// per frame (the iterated EKF). From the default prior (Theta_0, zero velocity) it reaches
// 1.7e-8 rad and 3.5e-7 rad/s at 0.99 s (measured); with the defaults tuned for noisy, fast
// attacks (50 rad/s^2, 0.5 px, one iteration) it stays at ~5e-2 (docs/estimator.md).
TEST(Ekf, NoiselessLongObservableAttackRecoversTheStateTo1e6) {
  Scenario s = example(1);
  s.attack[0].qdot *= 0.05;
  const std::vector<Frame> frames = record(s, 0.0, 1.0);
  int both = 0;
  for (const Frame& f : frames) both += f.pixels.tip_seen && f.pixels.base_seen;
  ASSERT_GE(both, 190) << "the camera must see the whole attack";
  EkfEstimator textbook(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
  s.estimator.ekf_q_noise = 1e-4;  // estimator.ekf_accel_noise_rad_s2
  s.estimator.ekf_pixel_noise = 1e-2;  // estimator.ekf_pixel_noise_px
  s.estimator.ekf_iterations = 5;  // estimator.ekf_iterations
  const EkfOptions o = EkfOptions::FromSettings(s.estimator, s.camera);
  ASSERT_EQ(o.iterations, 5);
  EkfEstimator ekf(s.scene, o);
  EstimatorSummary sum;
  const AttackerEstimate e = run(&ekf, frames, 0.015, 1.0, &sum);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  const AttackerEstimate tr = truth(s, e.time);
  EXPECT_GT(max_err5(o.prior_qdot, tr.qdot), 0.1);  // the prior is far off
  EXPECT_LT(max_err5(e.q, tr.q), 1e-6);
  EXPECT_LT(max_err5(e.qdot, tr.qdot), 1e-6);
  // The textbook defaults do not get there on the same data: what the tuning buys.
  const AttackerEstimate d = run(&textbook, frames, 0.015, 1.0, &sum);
  EXPECT_GT(max_err5(d.q, truth(s, d.time).q), 1e-3);
}

TEST(Ekf, CovarianceStaysSymmetricPositiveDefinite) {
  const Scenario s = example(1);
  EkfEstimator ekf(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
  EstimatorSummary sum;
  run(&ekf, record(s, 0.0, 0.09, 1.0, 5), 0.015, 0.09, &sum);
  const EkfEstimator::Matrix12& P = ekf.covariance();
  EXPECT_LT((P - P.transpose()).cwiseAbs().maxCoeff(), 1e-12 * P.cwiseAbs().maxCoeff());
  Eigen::SelfAdjointEigenSolver<EkfEstimator::Matrix12> eig(0.5 * (P + P.transpose()));
  EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
  // Joint 6 is never measured: its angle variance only grows.
  EXPECT_GT(P(5, 5), ekf.options().prior_q_std * ekf.options().prior_q_std);
}

TEST(Ekf, NoisyPixelsGiveBoundedErrors) {
  const Scenario s = example(1);
  for (unsigned seed = 1; seed <= 5; ++seed) {
    EkfEstimator ekf(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
    EstimatorSummary sum;
    const AttackerEstimate e = run(&ekf, record(s, 0.0, 0.045, 1.0, seed), 0.015, 0.045, &sum);
    const AttackerEstimate tr = truth(s, 0.045);
    ASSERT_TRUE(e.q.allFinite() && e.qdot.allFinite());
    EXPECT_LT(max_err5(e.q, tr.q), 0.3) << "seed " << seed;
    EXPECT_LT((e.tip - tr.tip).norm(), 0.05) << "seed " << seed;
    EXPECT_LT(sum.residual_rms_px, 5.0) << sum.BriefReport();
  }
}

TEST(Ekf, NoFramesPredictsAndOnlySeenPointsAreFused) {
  const Scenario s = example(1);
  EkfEstimator ekf(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
  std::vector<Frame> frames = record(s, 0.0, 0.02);
  frames[2].pixels.tip_seen = false;
  frames[2].pixels.tip = Vec2::Constant(std::nan(""));  // not seen: ignored, not rejected
  frames[3].pixels.tip_seen = frames[3].pixels.base_seen = false;
  EstimatorSummary sum;
  for (const Frame& f : frames) ASSERT_TRUE(ekf.add_frame(f));
  const AttackerEstimate first = ekf.update(0.02, &sum);
  EXPECT_EQ(sum.status, EstimatorStatus::kSolved);
  EXPECT_EQ(sum.frames_used, 4);  // frame 3 had nothing in view
  EXPECT_NE(sum.message.find("7 points"), std::string::npos) << sum.message;
  const AttackerEstimate& later = ekf.update(0.1, &sum);
  EXPECT_EQ(sum.status, EstimatorStatus::kPredicted);
  EXPECT_EQ(sum.frames_used, 0);
  EXPECT_LT((later.q - (first.q + 0.08 * first.qdot)).norm(), 1e-12);
}

TEST(Ekf, BadFramesAreRejectedAtTheBoundary) {
  const Scenario s = example(1);
  EkfEstimator ekf(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
  std::vector<Frame> frames = record(s, 0.0, 0.02);
  for (const Frame& f : frames) ASSERT_TRUE(ekf.add_frame(f));
  Frame bad = frames.back();
  bad.pixels.base.y() = INFINITY;
  EXPECT_FALSE(ekf.add_frame(bad));
  EXPECT_FALSE(ekf.add_frame(frames[0]));  // older than the newest frame
  bad = frames.back();
  bad.time = std::nan("");
  EXPECT_FALSE(ekf.add_frame(bad));
  EstimatorSummary sum;
  const AttackerEstimate& e = ekf.update(0.02, &sum);
  EXPECT_EQ(sum.frames_rejected, 3);
  EXPECT_EQ(sum.frames_non_finite, 2);
  EXPECT_EQ(sum.frames_out_of_order, 1);
  EXPECT_EQ(sum.frames_outside_image, 0);
  EXPECT_TRUE(e.q.allFinite() && e.tip.allFinite());
  EXPECT_TRUE(ekf.update(std::nan(""), &sum).q.allFinite());
  EXPECT_EQ(sum.status, EstimatorStatus::kFailed);
}

// The reviewer's divergence: a filter told the pixels are good to 1e-4 px, fed 1 px noise.
// Its covariance collapses and it stops listening (joint errors of tens of degrees while every
// update "solved"). The NIS test catches it: kDiverged, the state is kept and the covariance
// goes back to the prior's (a covariance reset).
TEST(Ekf, DivergenceIsDetectedAndResetsTheCovarianceToThePrior) {
  const Scenario s = example(1);
  EkfOptions o = EkfOptions::FromSettings(s.estimator, s.camera);
  o.pixel_noise = 1e-4;
  EkfEstimator ekf(s.scene, o);
  const std::vector<Frame> frames = record(s, 0.0, 0.09, 1.0, 3);
  EkfEstimator::Matrix12 P0 = EkfEstimator::Matrix12::Zero();
  P0.diagonal() << Vec6::Constant(o.prior_q_std * o.prior_q_std),
      Vec6::Constant(o.prior_qdot_std * o.prior_qdot_std);
  size_t i = 0;
  int diverged = 0;
  for (int k = 0; k <= 6; ++k) {
    const double t = 0.015 * k;
    while (i < frames.size() && frames[i].time <= t + 1e-9) ekf.add_frame(frames[i++]);
    EstimatorSummary sum;
    const AttackerEstimate& e = ekf.update(t, &sum);
    ASSERT_TRUE(e.q.allFinite() && e.qdot.allFinite()) << sum.BriefReport();
    if (sum.status == EstimatorStatus::kSolved) {
      EXPECT_LE(sum.consistency, 1.0);
    }
    if (sum.status == EstimatorStatus::kDiverged) {
      ++diverged;
      EXPECT_GT(sum.consistency, 1.0) << sum.BriefReport();
      EXPECT_EQ(ekf.covariance(), P0);
      EXPECT_EQ(e.q, ekf.predict(t).q);
    }
  }
  EXPECT_GT(diverged, 0);
  // The same data with the filter told the truth (1 px) never trip the test.
  const Scenario told = load_scenario("examples/example1.toml", {{"camera.noise_px", "1"}});
  EkfEstimator honest(s.scene, EkfOptions::FromSettings(told.estimator, told.camera));
  i = 0;
  for (int k = 0; k <= 6; ++k) {
    const double t = 0.015 * k;
    while (i < frames.size() && frames[i].time <= t + 1e-9) honest.add_frame(frames[i++]);
    EstimatorSummary sum;
    honest.update(t, &sum);
    EXPECT_NE(sum.status, EstimatorStatus::kDiverged) << sum.BriefReport();
    EXPECT_LT(sum.consistency, 1.0);
  }
}

TEST(Ekf, InvalidOptionsThrow) {
  const Scenario s = example(1);
  EkfOptions o = EkfOptions::FromSettings(s.estimator, s.camera);
  o.pixel_noise = 0.0;
  std::string err;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("pixel_noise"), std::string::npos);
  EXPECT_THROW(EkfEstimator(s.scene, o), std::invalid_argument);
}

}  // namespace
}  // namespace engarde::testing_support
