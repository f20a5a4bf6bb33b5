// Tests of the RHE's arrival formulation (estimator.formulation = "arrival", docs/estimator.md):
// every frame with a point seen enters, an arrival cost carries the previous estimate, and a
// robust loss bounds what one wrong pixel can do. The paper's eq. (rhe) stays selectable.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>

#include <cmath>
#include <random>

#include "../src/estimation/rhe_costs.hpp"
#include "engarde/estimation/rhe.hpp"
#include "estimation_support.hpp"
#include "test_support.hpp"

namespace engarde::testing_support {
namespace {

using Vector12 = RheEstimator::Vector12;

RheOptions options(const Scenario& s, RheFormulation f, RheLoss loss = RheLoss::kHuber) {
  RheOptions o = RheOptions::FromSettings(s.estimator, s.camera);
  o.formulation = f;
  o.loss = loss;
  return o;
}

TEST(RheArrival, DefaultsAreTheArrivalFormulationWithAHuberLoss) {
  // Example 1 without its `formulation = "paper"` (the paper's examples keep eq. rhe).
  std::ifstream in("examples/example1.toml");
  std::stringstream text;
  text << in.rdbuf();
  std::string body = text.str();
  const std::string line = "formulation = \"paper\"\n";
  ASSERT_NE(body.find(line), std::string::npos);
  body.erase(body.find(line), line.size());
  const Scenario s = load_scenario_text(body, "examples/example1.toml");
  EXPECT_EQ(s.estimator.formulation, RheFormulation::kArrival);
  EXPECT_EQ(RheOptions::FromSettings(s.estimator, s.camera).formulation, RheFormulation::kArrival);
  EXPECT_EQ(RheOptions::FromSettings(s.estimator, s.camera).loss, RheLoss::kHuber);
  EXPECT_EQ(RheOptions::FromSettings(s.estimator, s.camera).loss_scale_px, 3.0);
}

TEST(RheArrival, RobustErrorDerivativeMatchesFiniteDifferences) {
  // g(s) e with |g e|^2 = rho(|e|^2), and its Jacobian, against central differences, from
  // inside the quadratic zone (and near 0) to far in the tail, for Huber and Cauchy.
  const ceres::HuberLoss huber(3.0);
  const ceres::CauchyLoss cauchy(3.0);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  for (const ceres::LossFunction* loss : {static_cast<const ceres::LossFunction*>(&huber),
                                          static_cast<const ceres::LossFunction*>(&cauchy)}) {
    for (double scale : {1e-4, 0.5, 2.0, 5.0, 40.0}) {
      const Vec2 e(scale * U(rng), scale * U(rng));
      Vec2 r;
      Eigen::Matrix2d J, Jfd;
      rhe_detail::robust_error(loss, e, &r, &J);
      EXPECT_NEAR(r.squaredNorm(), rhe_detail::robust_cost(loss, e), 1e-12 * (1 + r.squaredNorm()));
      for (int c = 0; c < 2; ++c) {
        const double h = 1e-6 * std::max(1.0, scale);
        Vec2 ep = e, em = e, rp, rm;
        ep[c] += h;
        em[c] -= h;
        Eigen::Matrix2d unused;
        rhe_detail::robust_error(loss, ep, &rp, &unused);
        rhe_detail::robust_error(loss, em, &rm, &unused);
        Jfd.col(c) = (rp - rm) / (2 * h);
      }
      EXPECT_LT((J - Jfd).norm(), 1e-6 * (1 + J.norm())) << "scale " << scale << "\n" << J << "\n" << Jfd;
    }
  }
}

// The whole window cost (frames with the robust loss, bounds, alpha1, arrival cost) against
// central differences, on a window whose arrival carries folded frames and whose pixels hold
// an outlier (the loss's tail is exercised).
void check_window_gradient(RheLoss loss) {
  const Scenario s = example(1);
  std::vector<Frame> frames = record(s, 0.0, 0.075, 1.0, 3);
  for (Frame& f : frames)
    if (std::abs(f.time - 0.06) < 1e-9) f.pixels.base += Vec2(25.0, -30.0);  // a wrong detection
  RheEstimator est(s.scene, options(s, RheFormulation::kArrival, loss));
  update_every_15_ms(&est, frames, 0.045);  // solves at 15, 30, 45 ms: the next arrival folds frames
  est.load_window(0.075);
  std::mt19937 rng(20240611);
  expect_window_gradient_matches_differences(est, rng, 15);
}

TEST(RheArrival, WindowGradientWithHuberMatchesCentralDifferences) { check_window_gradient(RheLoss::kHuber); }
TEST(RheArrival, WindowGradientWithCauchyMatchesCentralDifferences) { check_window_gradient(RheLoss::kCauchy); }

TEST(RheArrival, ArrivalCostCarriesTheLastSolveAndGrowsWithTime) {
  // After a solve, the next window's arrival cost is centred on the last solution propagated:
  // at the propagated solution the arrival term is zero, and moving off it costs more than
  // the same move costs without the arrival (the window's pixels alone).
  const Scenario s = example(1);
  const std::vector<Frame> frames = record(s, 0.0, 0.105);
  RheEstimator arrival(s.scene, options(s, RheFormulation::kArrival, RheLoss::kNone));
  RheEstimator paper(s.scene, options(s, RheFormulation::kPaper));
  update_every_15_ms(&arrival, frames, 0.045);
  update_every_15_ms(&paper, frames, 0.045);
  const Vector12 xs = arrival.solution();  // window [-5, 45] ms
  Vector12 x = xs;
  x.head<6>() += 0.015 * xs.tail<6>();     // propagated to the window starting at 10 ms
  arrival.load_window(0.06);
  paper.load_window(0.06);
  Vector12 dx = Vector12::Zero();
  dx[1] = 0.01;
  dx[7] = 0.5;
  const double with = arrival.window_cost(x + dx) - arrival.window_cost(x);
  const double without = paper.window_cost(x + dx) - paper.window_cost(x);
  EXPECT_GT(with, without * 1.001) << with << " " << without;
}

TEST(RheArrival, AFrameWithOneEndSeenChangesTheEstimate) {
  // Example 1, 1 px noise: both ends seen until ~48 ms, the base alone until ~95 ms. At 105 ms
  // the window [55, 105] ms holds 8 frames, each with the base only. The paper's eq. (rhe) (min_frames
  // frames with both ends) predicts there from its last solve; the arrival formulation solves
  // with the base's pixels and its arrival cost, and over 20 seeds its base stays within 2 cm.
  const Scenario s = example(1);
  std::vector<double> err[2];
  for (unsigned seed = 1; seed <= 20; ++seed) {
    const std::vector<Frame> frames = record(s, 0.0, 0.105, 1.0, seed);
    const AttackerEstimate tr = truth(s, 0.105);
    int i = 0;
    for (RheFormulation f : {RheFormulation::kArrival, RheFormulation::kPaper}) {
      RheEstimator est(s.scene, options(s, f));
      update_every_15_ms(&est, frames, 0.09);
      const AttackerEstimate before = est.predict(0.105);
      EstimatorSummary sum;
      const AttackerEstimate after = est.update(0.105, &sum);
      if (f == RheFormulation::kPaper) {
        EXPECT_EQ(sum.status, EstimatorStatus::kPredicted) << sum.BriefReport();
        EXPECT_LT((after.q - before.q).norm(), 1e-12);
      } else {
        EXPECT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
        EXPECT_EQ(sum.frames_used, 8);
        EXPECT_NE(sum.message.find("(0 with both points)"), std::string::npos) << sum.message;
        EXPECT_GT((after.q - before.q).norm(), 1e-6);
      }
      err[i++].push_back((after.base - tr.base).norm());
    }
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
  };
  // Measured: 16.4 mm against the paper's prediction's 13.8 mm. Example 1's attack is one
  // constant velocity and the defender stands still, so propagating the 75 ms solve is the
  // ideal predictor here; the arrival cost's acceleration noise (200 rad/s^2) lets the base-only
  // frames move it. Bounded, not claimed better (the closed loop is: docs/estimator.md).
  EXPECT_LT(median(err[0]), 0.02) << median(err[0]) << " vs " << median(err[1]);
}

TEST(RheArrival, NoiselessSequenceRecoversTheAttack) {
  // Example 1 as the defender drives the estimator (every 15 ms) up to 105 ms: both ends seen
  // to ~48 ms, the base alone after. The prior at Theta_0 is not the truth at the first
  // window's start (5 ms of motion before 0), so the first solves carry a small bias from it;
  // the arrival cost then lets the pixels wash it out.
  const Scenario s = example(1);
  const std::vector<Frame> frames = record(s, 0.0, 0.105);
  RheEstimator est(s.scene, options(s, RheFormulation::kArrival));
  const EstimatorSummary sum = update_every_15_ms(&est, frames, 0.105);
  ASSERT_EQ(sum.status, EstimatorStatus::kSolved) << sum.BriefReport();
  const AttackerEstimate e = est.predict(0.105), tr = truth(s, 0.105);
  EXPECT_LT(max_err5(e.q, tr.q), 1e-4) << sum.BriefReport();
  EXPECT_LT(max_err5(e.qdot, tr.qdot), 1e-3) << sum.BriefReport();
  EXPECT_LT((e.tip - tr.tip).norm(), 1e-4);
  EXPECT_LT((e.base - tr.base).norm(), 1e-5);
  EXPECT_LT(sum.residual_rms_px, 1e-2);
}

// estimator.solver = "lm" (the default) against Ceres, the independent reference, on the same
// cost functions: Example 1's arrival RHE with 1 px noise, every 15 ms to 105 ms (both ends,
// then the base alone), each solve given 200 iterations so that both converge. They must find
// the same minimum at every update: the same cost J to 1e-6 and the same estimate.
TEST(RheArrival, OwnLevenbergMarquardtFindsCeresMinimum) {
  const Scenario s = example(1);
  const std::vector<Frame> frames = record(s, 0.0, 0.105, 1.0, 3);
  RheOptions lm = options(s, RheFormulation::kArrival), ceres = lm;
  lm.solver = RheSolver::kLm;
  ceres.solver = RheSolver::kCeres;
  lm.max_iterations = ceres.max_iterations = 200;
  RheEstimator a(s.scene, lm), b(s.scene, ceres);
  size_t i = 0;
  int solved = 0;
  for (int k = 1; 0.015 * k <= 0.105 + 1e-9; ++k) {
    const double t = 0.015 * k;
    for (; i < frames.size() && frames[i].time <= t + 1e-9; ++i) a.add_frame(frames[i]), b.add_frame(frames[i]);
    EstimatorSummary sa, sb;
    const AttackerEstimate ea = a.update(t, &sa), eb = b.update(t, &sb);
    ASSERT_EQ(sa.status, sb.status) << "t = " << t << ": " << sa.BriefReport() << " / " << sb.BriefReport();
    if (sa.status != EstimatorStatus::kSolved) continue;
    ++solved;
    EXPECT_NEAR(sa.final_cost, sb.final_cost, 1e-6 * sb.final_cost) << "t = " << t;
    EXPECT_LT(max_err5(ea.q, eb.q), 1e-4) << "t = " << t;
    EXPECT_LT((ea.tip - eb.tip).norm(), 1e-4) << "t = " << t;
    EXPECT_NE(sa.message.find("lm: "), std::string::npos) << sa.message;
  }
  EXPECT_GE(solved, 5);
}

TEST(RheArrival, RobustLossLimitsTheEffectOfAnOutlierPixel) {
  // A noiseless window with one base pixel 60 px off (a wrong detection): with the Huber loss
  // the estimate moves a small fraction of what it moves with the squared loss.
  const Scenario s = example(1);
  std::vector<Frame> frames = record(s, 0.0, 0.045);
  frames[7].pixels.base += Vec2(60.0, -40.0);
  const AttackerEstimate tr = truth(s, 0.045);
  double err[2];
  int i = 0;
  for (RheLoss loss : {RheLoss::kHuber, RheLoss::kNone}) {
    RheEstimator est(s.scene, options(s, RheFormulation::kArrival, loss));
    update_every_15_ms(&est, frames, 0.045);
    err[i++] = (est.predict(0.045).tip - tr.tip).norm();
  }
  EXPECT_GT(err[1], 1e-3);                // the outlier matters to the squared loss
  EXPECT_LT(err[0], 0.3 * err[1]) << err[0] << " vs " << err[1];
}

TEST(RheArrival, ScenarioKeysRoundTripAndBadValuesAreRefused) {
  const Scenario s = load_scenario("examples/example1.toml",
                                   {{"estimator.formulation", "\"paper\""}, {"estimator.loss", "\"cauchy\""},
                                    {"estimator.loss_scale_px", "2.5"},
                                    {"estimator.arrival_accel_noise_rad_s2", "20"}});
  EXPECT_EQ(s.estimator.formulation, RheFormulation::kPaper);
  EXPECT_EQ(s.estimator.loss, RheLoss::kCauchy);
  EXPECT_EQ(s.estimator.loss_scale_px, 2.5);
  EXPECT_EQ(s.estimator.arrival_accel_noise, 20.0);
  EXPECT_EQ(s.estimator.solver, RheSolver::kCeres);  // Example 1 pins the paper's solver
  EXPECT_EQ(load_scenario_text(to_toml(load_scenario("examples/example1.toml", {{"estimator.solver", "\"lm\""}})),
                               "roundtrip")
                .estimator.solver,
            RheSolver::kLm);
  const Scenario back = load_scenario_text(to_toml(s), "roundtrip");
  EXPECT_EQ(back.estimator.formulation, RheFormulation::kPaper);
  EXPECT_EQ(back.estimator.loss, RheLoss::kCauchy);
  EXPECT_EQ(back.estimator.loss_scale_px, 2.5);
  EXPECT_EQ(back.estimator.arrival_accel_noise, 20.0);
  EXPECT_TRUE(test::error_names({{"estimator.formulation", "\"mine\""}}, "estimator.formulation"));
  EXPECT_THROW(load_scenario("examples/example1.toml", {{"estimator.loss_scale_px", "0"}}), ScenarioError);
}

}  // namespace
}  // namespace engarde::testing_support
