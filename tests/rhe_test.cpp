// Tests of the receding-horizon estimator, eq. (rhe) (src/estimation/rhe.cpp, rhe_problem.cpp).
#include "engarde/estimation/rhe.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "../src/estimation/observation.hpp"
#include "estimation_support.hpp"

namespace engarde::testing_support {
namespace {

using Vector12 = RheEstimator::Vector12;

// Example 1 with the defender standing at Theta_0: both tip and base are in view from 0 to
// 45 ms (the tip leaves the image at ~48 ms, the base at ~95 ms), so the window ending at 45 ms
// holds 10 frames with both points seen.
constexpr double kT = 0.045;

// This file tests the paper's eq. (rhe) exactly (estimator.formulation = "paper"); the arrival
// formulation, the default, has its own tests in rhe_arrival_test.cpp.
RheOptions paper_options(const Scenario& s) {
  RheOptions o = RheOptions::FromSettings(s.estimator, s.camera);
  o.formulation = RheFormulation::kPaper;
  return o;
}

// The true decision variables of the window ending at t: xi = Theta_a(t - T_obs) (Example 1's
// attack is one constant u_a, so Theta_a extends linearly before 0) and u_a; xi_6 is the
// value the estimator holds it at (the prior).
Vector12 true_x(const Scenario& s, double t) {
  Vector12 x;
  x << s.attacker_q0 + (t - s.estimator.t_obs) * s.attack_qdot(0.0), s.attack_qdot(0.0);
  x[5] = s.estimator.prior_q[5];
  return x;
}

std::unique_ptr<RheEstimator> make_rhe(const Scenario& s, const std::vector<Frame>& frames,
                                       RheOptions o) {
  auto est = std::make_unique<RheEstimator>(s.scene, o);
  for (const Frame& f : frames) EXPECT_TRUE(est->add_frame(f));
  return est;
}

TEST(Rhe, FastKinematicsMatchesTheArmModel) {
  // The estimators' own FK (observation.hpp) against model/arm.cpp at seeded random angles.
  const Scenario s = example(1);
  const estimation_detail::SwordKinematics kin(s.scene.attacker);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> U(-3.0, 3.0);
  for (int trial = 0; trial < 50; ++trial) {
    Vec6 q;
    for (int i = 0; i < 6; ++i) q[i] = U(rng);
    const SwordPoints ref = sword_points(s.scene.attacker, q);
    Vec3 tip, base;
    Mat36 dt, db;
    kin(q, &tip, &base, &dt, &db);
    EXPECT_LT((tip - ref.tip).norm(), 1e-12);
    EXPECT_LT((base - ref.base).norm(), 1e-12);
    EXPECT_LT((dt - ref.d_tip).norm(), 1e-12);
    EXPECT_LT((db - ref.d_base).norm(), 1e-12);
  }
}

TEST(Rhe, WindowMakesJoints1To5Observable) {
  // Observability is checked on the Jacobian of the weighted pixel residuals with respect to
  // (xi, u_a) at the truth: rank 10, with the null space exactly theta_6 and u_6 (joint 6 spins
  // the sword about its own axis, so tip and base do not move).
  const Scenario s = example(1);
  auto est = make_rhe(s, record(s, 0.0, kT), paper_options(s));
  ASSERT_EQ(est->load_window(kT), 10);
  const Eigen::MatrixXd J = est->window_jacobian(true_x(s, kT));
  ASSERT_EQ(J.rows(), 40);  // 10 frames x 2 points x 2 px
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(J, Eigen::ComputeFullV);
  const Eigen::VectorXd sv = svd.singularValues();
  EXPECT_GT(sv[9] / sv[0], 1e-6) << sv.transpose();
  EXPECT_LT(sv[10] / sv[0], 1e-12) << sv.transpose();
  // The two null vectors span e_6 (theta_6) and e_12 (u_6).
  const Eigen::MatrixXd N = svd.matrixV().rightCols(2);
  EXPECT_NEAR(N.row(5).norm(), 1.0, 1e-9);
  EXPECT_NEAR(N.row(11).norm(), 1.0, 1e-9);
}

TEST(Rhe, NoiselessColdSolveRecoversTheAttack) {
  const Scenario s = example(1);
  auto est = make_rhe(s, record(s, 0.0, kT), paper_options(s));
  EstimatorSummary sum;
  const AttackerEstimate e = est->update(kT, &sum);  // first solve: from the prior Theta_0, 0
  const AttackerEstimate tr = truth(s, kT);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  EXPECT_EQ(sum.frames_used, 10);
  EXPECT_LT(max_err5(e.q, tr.q), 1e-6) << sum.BriefReport();
  EXPECT_LT(max_err5(e.qdot, tr.qdot), 1e-6) << sum.BriefReport();
  EXPECT_LT((e.tip - tr.tip).norm(), 1e-6);
  EXPECT_LT((e.base - tr.base).norm(), 1e-6);
  EXPECT_LT(sum.residual_rms_px, 1e-4);
  // theta_6 is not estimated: held at the prior, u_6 pulled to zero by alpha1.
  EXPECT_NEAR(e.q[5], s.estimator.prior_q[5], 1e-12);
  EXPECT_NEAR(e.qdot[5], 0.0, 1e-12);
  EXPECT_EQ(e.time, kT);
}

TEST(Rhe, NoiselessWarmStartedSequenceRecoversTheAttack) {
  // The estimator as the defender drives it: every T_int = 15 ms, warm-started each time.
  const Scenario s = example(1);
  const std::vector<Frame> frames = record(s, 0.0, kT);
  RheEstimator est(s.scene, paper_options(s));
  size_t i = 0;
  EstimatorSummary sum;
  for (int k = 1; k <= 3; ++k) {
    const double t = 0.015 * k;
    while (i < frames.size() && frames[i].time <= t + 1e-9) est.add_frame(frames[i++]);
    est.update(t, &sum);
    ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  }
  const AttackerEstimate& e = est.update(kT, &sum);
  EXPECT_LT(max_err5(e.q, truth(s, kT).q), 1e-6);
  EXPECT_LT(max_err5(e.qdot, truth(s, kT).qdot), 1e-6);
  // Warm-started from the solve at the same time, the solver has almost nothing left to do.
  EXPECT_LE(sum.iterations, 5) << sum.BriefReport();
}

TEST(Rhe, Alpha1InMillisecondsRegularisesWithoutBias) {
  // docs/estimator.md: the paper's alpha1 = 1e-2 is read with u_a in rad/ms.
  const Scenario s = example(1);
  const std::vector<Frame> frames = record(s, 0.0, kT);
  RheOptions o = paper_options(s);
  o.prior_qdot[5] = 0.3;  // start u_6, which no pixel depends on, away from zero
  RheOptions o0 = o;
  o0.alpha1 = 0.0;
  auto with = make_rhe(s, frames, o);
  auto without = make_rhe(s, frames, o0);
  EstimatorSummary a, b;
  const AttackerEstimate ea = with->update(kT, &a);
  const AttackerEstimate eb = without->update(kT, &b);
  ASSERT_EQ(a.status, EstimatorStatus::kSolved);
  ASSERT_EQ(b.status, EstimatorStatus::kSolved);
  // Regularises: alpha1 is the only term that determines u_6; without it u_6 is left near
  // wherever the solver started (the normal equations are singular there).
  EXPECT_NEAR(ea.qdot[5], 0.0, 1e-9);
  EXPECT_NEAR(eb.qdot[5], 0.3, 0.05);
  // Without bias: the observable joints agree with the alpha1 = 0 solution and the truth.
  EXPECT_LT(max_err5(ea.qdot, eb.qdot), 1e-6);
  EXPECT_LT(max_err5(ea.qdot, truth(s, kT).qdot), 1e-6);
}

TEST(Rhe, PaperAlphasReadInSecondsWouldBiasTheVelocity) {
  // The alternative unit system, rejected in docs/estimator.md: with tau in s and u_a in
  // rad/s, alpha1 ||u_a||^2 competes with the pixels and biases a noiseless estimate.
  const Scenario s = example(1);
  RheOptions o = paper_options(s);
  o.time_unit = 1.0;
  auto est = make_rhe(s, record(s, 0.0, kT), o);
  EstimatorSummary sum;
  const AttackerEstimate e = est->update(kT, &sum);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved);
  EXPECT_GT(max_err5(e.qdot, truth(s, kT).qdot), 1e-3) << sum.BriefReport();
}

TEST(Rhe, ForgettingFactorWeighsRecentFramesMore) {
  // lambda(tau) = exp(alpha2 (tau - t)) with tau in ms: a 1 px error on the oldest frame of
  // the window (45 ms old) costs exp(-0.45) of the same error on the newest one.
  const Scenario s = example(1);
  const std::vector<Frame> frames = record(s, 0.0, kT);
  const RheOptions o = paper_options(s);
  auto cost_with_offset = [&](size_t k) {
    std::vector<Frame> f = frames;
    if (k < f.size()) f[k].pixels.tip.x() += 1.0;
    auto est = make_rhe(s, f, o);
    est->load_window(kT);
    return est->window_cost(true_x(s, kT));
  };
  const double base = cost_with_offset(frames.size());
  const double oldest = cost_with_offset(0) - base;
  const double newest = cost_with_offset(frames.size() - 1) - base;
  const double h_ms = s.camera.frame_period * 1e3;
  EXPECT_NEAR(newest, h_ms, 1e-6);  // h lambda (1 px)^2 with lambda = 1
  EXPECT_NEAR(oldest / newest, std::exp(-o.alpha2 * 45.0), 1e-9);
}

TEST(Rhe, GradientMatchesCentralDifferences) {
  // The analytic Jacobians the solver uses, against central differences of the cost, at seeded
  // random points around the truth (some far enough out to activate the bound penalties).
  const Scenario s = example(1);
  auto est = make_rhe(s, record(s, 0.0, kT, 1.0, 3), paper_options(s));
  est->load_window(kT);
  std::mt19937 rng(20240611);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (int trial = 0; trial < 20; ++trial) {
    Vector12 x = true_x(s, kT);
    const double spread = trial < 15 ? 0.05 : 0.5;
    for (int i = 0; i < 6; ++i) x[i] += spread * U(rng);
    for (int i = 6; i < 12; ++i) x[i] += 10.0 * spread * U(rng);
    Vector12 g;
    est->window_cost(x, &g);
    Vector12 fd;
    for (int i = 0; i < 12; ++i) {
      const double h = 1e-6 * (i < 6 ? 1.0 : 10.0);
      Vector12 xp = x, xm = x;
      xp[i] += h;
      xm[i] -= h;
      fd[i] = (est->window_cost(xp) - est->window_cost(xm)) / (2.0 * h);
    }
    EXPECT_LT((g - fd).norm() / g.norm(), 1e-6)
        << "trial " << trial << "\nx  " << x.transpose() << "\ng  " << g.transpose()
        << "\nfd " << fd.transpose();
  }
}

TEST(Rhe, NoisyPixelsGiveBoundedErrors) {
  // 1 px Gaussian noise, 100 seeds, the defender's schedule (every 15 ms up to 90 ms): the RMS
  // errors over the solves after the first stay bounded. The median bounds are about twice the
  // medians measured when this test was written (0.082 rad, 16.5 mm, 9 mm). On 2 of the 100 seeds
  // the first solves (4-7 frames) land on another arm configuration that fits the pixels as
  // well (1.9 rad off in joints, 0.48 m at the tip; the paper's cost has no prior term that
  // could tell them apart, docs/estimator.md): the tail is bounded by a percentile and the
  // count of such seeds, not by the largest error.
  const Scenario s = example(1);
  std::vector<double> q_err, tip_err, base_err;
  for (unsigned seed = 1; seed <= 100; ++seed) {
    const std::vector<Frame> frames = record(s, 0.0, 0.09, 1.0, seed);
    RheEstimator est(s.scene, paper_options(s));
    size_t i = 0;
    double eq = 0, et = 0, eb = 0;
    int n = 0;
    for (int k = 1; k <= 6; ++k) {
      const double t = 0.015 * k;
      while (i < frames.size() && frames[i].time <= t + 1e-9) est.add_frame(frames[i++]);
      EstimatorSummary sum;
      const AttackerEstimate& e = est.update(t, &sum);
      ASSERT_TRUE(e.q.allFinite() && e.qdot.allFinite());
      if (k == 1) continue;
      const AttackerEstimate tr = truth(s, t);
      eq += (e.q - tr.q).head<5>().squaredNorm();
      et += (e.tip - tr.tip).squaredNorm();
      eb += (e.base - tr.base).squaredNorm();
      ++n;
    }
    q_err.push_back(std::sqrt(eq / n));
    tip_err.push_back(std::sqrt(et / n));
    base_err.push_back(std::sqrt(eb / n));
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  };
  auto quantile = [](std::vector<double> v, double p) {
    std::sort(v.begin(), v.end());
    return v[static_cast<size_t>(p * (v.size() - 1))];
  };
  EXPECT_LT(median(q_err), 0.15);
  EXPECT_LT(median(tip_err), 0.03);
  EXPECT_LT(median(base_err), 0.015);
  EXPECT_LT(quantile(q_err, 0.95), 0.3);  // 0.18 measured
  EXPECT_LT(quantile(tip_err, 0.95), 0.06);  // 0.033 m measured
  EXPECT_LE(std::count_if(q_err.begin(), q_err.end(), [](double e) { return e > 1.0; }), 4);
}

TEST(Rhe, PointsOutOfViewAndDroppedFramesAreLeftOut) {
  // Window ending at 60 ms: the tip is out of view from ~48 ms on, and every third frame is
  // dropped. Only what was seen enters the cost, and the noiseless estimate is still exact.
  const Scenario s = example(1);
  std::vector<Frame> frames;
  int in_window = 0, tip_out = 0;
  for (const Frame& f : record(s, 0.0, 0.06)) {
    if (std::lround(f.time / s.camera.frame_period) % 3 == 2) continue;
    frames.push_back(f);
    if (f.time >= 0.01 - 1e-9 && (f.pixels.tip_seen || f.pixels.base_seen)) ++in_window;
    if (f.time >= 0.01 - 1e-9 && !f.pixels.tip_seen) ++tip_out;
  }
  ASSERT_GE(tip_out, 2);  // the case this test is about
  auto est = make_rhe(s, frames, paper_options(s));
  EstimatorSummary sum;
  est->update(0.045, &sum);  // warm start from a window where both points are seen
  const AttackerEstimate e = est->update(0.06, &sum);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  EXPECT_EQ(sum.frames_used, in_window);
  EXPECT_LT(max_err5(e.q, truth(s, 0.06).q), 1e-6) << sum.BriefReport();
  EXPECT_LT(max_err5(e.qdot, truth(s, 0.06).qdot), 1e-6) << sum.BriefReport();
}

TEST(Rhe, TooFewObservationsPredictsFromTheLastEstimate) {
  const Scenario s = example(1);
  auto est = make_rhe(s, record(s, 0.0, kT), paper_options(s));
  EstimatorSummary sum;
  const AttackerEstimate solved = est->update(kT, &sum);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved);
  // 200 ms: no frame in [150, 200] ms at all.
  const AttackerEstimate& e = est->update(0.2, &sum);
  EXPECT_EQ(sum.status, EstimatorStatus::kPredicted);
  EXPECT_EQ(sum.frames_used, 0);
  EXPECT_EQ(sum.iterations, 0);
  EXPECT_NE(sum.message.find("min_frames"), std::string::npos) << sum.message;
  // Constant-u_a prediction: Theta_a(0.2) = Theta_a(kT) + (0.2 - kT) u_a.
  EXPECT_LT((e.q - (solved.q + (0.2 - kT) * solved.qdot)).norm(), 1e-12);
  EXPECT_EQ(e.qdot, solved.qdot);
  // Two frames with both points seen are fewer than min_frames = 3.
  RheEstimator two(s.scene, paper_options(s));
  for (const Frame& f : record(s, 0.0, 0.005)) two.add_frame(f);
  two.update(0.005, &sum);
  EXPECT_EQ(sum.status, EstimatorStatus::kPredicted);
  EXPECT_EQ(sum.frames_used, 2);
}

TEST(Rhe, BadFramesAreRejectedAtTheBoundary) {
  const Scenario s = example(1);
  std::vector<Frame> frames = record(s, 0.0, kT);
  RheEstimator est(s.scene, paper_options(s));
  for (size_t k = 0; k < frames.size(); ++k) {
    ASSERT_TRUE(est.add_frame(frames[k]));
    if (k == 4) {
      Frame bad = frames[k];
      bad.pixels.tip.x() = std::nan("");
      EXPECT_FALSE(est.add_frame(bad));
      bad = frames[k];
      bad.q_defender[1] = INFINITY;
      EXPECT_FALSE(est.add_frame(bad));
      EXPECT_FALSE(est.add_frame(frames[k - 1]));  // out of time order
      // A NaN where a point was not seen carries no measurement: accepted.
      Frame unseen = frames[k];
      unseen.pixels.base_seen = false;
      unseen.pixels.base = Vec2::Constant(std::nan(""));
      EXPECT_TRUE(est.add_frame(unseen));
    }
  }
  EstimatorSummary sum;
  const AttackerEstimate& e = est.update(kT, &sum);
  EXPECT_EQ(sum.frames_rejected, 3);
  EXPECT_EQ(sum.frames_non_finite, 2);
  EXPECT_EQ(sum.frames_out_of_order, 1);
  EXPECT_EQ(sum.frames_outside_image, 0);
  EXPECT_EQ(sum.status, EstimatorStatus::kSolved);
  EXPECT_TRUE(e.q.allFinite() && e.qdot.allFinite() && e.tip.allFinite());
  EXPECT_LT(max_err5(e.q, truth(s, kT).q), 1e-6);
  est.update(kT, &sum);
  EXPECT_EQ(sum.frames_rejected, 0);  // counted once, in the next summary
  // A non-finite time is refused too, without touching the estimate.
  const AttackerEstimate& same = est.update(std::nan(""), &sum);
  EXPECT_EQ(sum.status, EstimatorStatus::kFailed);
  EXPECT_TRUE(same.q.allFinite());
}

// Divergence (docs/estimator.md): three frames whose pixels jump by 100-300 px (on the sensor) after a
// good window cannot lie on one constant-velocity sword with the first seven. Neither the warm
// solve nor the cold one from the prior explains them within the 0.5 px noise: kDiverged, with
// the candidate closest to the pixels kept and finite. When good frames fill the window again,
// the estimator solves again (no lock-out). The attack is Example 1's at 5 % of its speed, so
// the still camera sees both points throughout.
TEST(Rhe, InconsistentWindowIsDivergedAndGoodFramesRecoverIt) {
  Scenario s = example(1);
  s.attack[0].qdot *= 0.05;
  std::vector<Frame> frames = record(s, 0.0, kT);
  RheEstimator est(s.scene, paper_options(s));
  EstimatorSummary sum;
  for (const Frame& f : frames) {
    if (f.time <= 0.03 + 1e-9) {
      ASSERT_TRUE(est.add_frame(f));
    }
  }
  const AttackerEstimate good = est.update(0.03, &sum);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  EXPECT_LT(sum.consistency, 1e-3) << sum.BriefReport();  // noiseless: far inside the limit
  const int warm_iterations = sum.iterations;
  for (Frame f : frames) {
    if (f.time <= 0.03 + 1e-9) continue;
    f.pixels.tip = 0.6 * f.pixels.tip + Vec2(100.0, -100.0);  // stays on the sensor
    f.pixels.base = 0.6 * f.pixels.base + Vec2(100.0, -100.0);
    ASSERT_TRUE(est.add_frame(f));
  }
  const AttackerEstimate e = est.update(kT, &sum);
  EXPECT_EQ(sum.status, EstimatorStatus::kDiverged) << sum.BriefReport();
  EXPECT_GT(sum.consistency, 1.0);
  EXPECT_GT(sum.residual_rms_px, 10.0);
  EXPECT_NE(sum.message.find("diverged"), std::string::npos) << sum.message;
  EXPECT_GT(sum.iterations, warm_iterations) << "the cold retry ran too";
  EXPECT_TRUE(e.q.allFinite() && e.qdot.allFinite() && e.tip.allFinite());
  // Once the jumped frames have left the window (T_obs = 50 ms later), the same attack seen
  // cleanly: solved again, back on the truth.
  for (const Frame& f : record(s, 0.05, 0.1)) ASSERT_TRUE(est.add_frame(f));
  const AttackerEstimate& back = est.update(0.1, &sum);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  EXPECT_LT(max_err5(back.q, truth(s, 0.1).q), 1e-6) << sum.BriefReport();
  // After a diverged update the next solve also tries the prior: here the warm start (from
  // the diverged estimate) stalls 0.14 rad off, and the cold solve wins.
  EXPECT_NE(sum.message.find("cold from the prior"), std::string::npos) << sum.message;
  EXPECT_LT(max_err5(good.q, truth(s, 0.03).q), 1e-4);
}

TEST(Rhe, InvalidOptionsThrow) {
  const Scenario s = example(1);
  RheOptions o = paper_options(s);
  std::string err;
  EXPECT_TRUE(o.IsValid(&err)) << err;
  o.t_obs = -1.0;
  EXPECT_FALSE(o.IsValid(&err));
  EXPECT_NE(err.find("t_obs"), std::string::npos);
  EXPECT_THROW(RheEstimator(s.scene, o), std::invalid_argument);
}

}  // namespace
}  // namespace engarde::testing_support
