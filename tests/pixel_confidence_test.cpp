// The camera's confidence in each point reaches the estimators (docs/estimator.md,
// "Confidence"): a point seen with confidence c has pixel noise sigma / c. The arrival RHE
// multiplies the point's pixel error by c before its robust loss, the EKF takes (sigma / c)^2
// as the point's measurement variance; estimator.pixel_weights = "equal" turns both off.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "../src/estimation/observation.hpp"
#include "engarde/estimation/ekf.hpp"
#include "engarde/estimation/rhe.hpp"
#include "engarde/io/scenario.hpp"
#include "engarde/vision/marker_segmenter.hpp"
#include "estimation_support.hpp"

namespace engarde {
namespace {

using testing_support::example;
using testing_support::record;
using testing_support::truth;
using testing_support::update_every_15_ms;
using Vector12 = RheEstimator::Vector12;

RheOptions rhe_options(const Scenario& s, bool weigh) {
  RheOptions o = RheOptions::FromSettings(s.estimator, s.camera);
  o.formulation = RheFormulation::kArrival;
  o.weigh_confidence = weigh;
  return o;
}

TEST(PixelConfidence, WindowGradientWithConfidenceWeightsMatchesCentralDifferences) {
  // The arrival RHE's whole window cost with a confidence per point (0.2 .. 1, and one point
  // below the floor), folded frames in the arrival and an outlier in the Huber tail, against
  // central differences.
  const Scenario s = example(1);
  std::vector<Frame> frames = record(s, 0.0, 0.075, 1.0, 5);
  std::mt19937 rng(4242);
  std::uniform_real_distribution<double> C(0.2, 1.0);
  for (Frame& f : frames) {
    f.pixels.tip_confidence = C(rng);
    f.pixels.base_confidence = C(rng);
    if (std::abs(f.time - 0.06) < 1e-9) {
      f.pixels.base += Vec2(25.0, -30.0);
      f.pixels.base_confidence = 0.4;
    }
    if (std::abs(f.time - 0.065) < 1e-9) f.pixels.base_confidence = 0.0;  // floored at 0.05
  }
  for (RheLoss loss : {RheLoss::kHuber, RheLoss::kCauchy}) {
    RheOptions o = rhe_options(s, true);
    o.loss = loss;
    RheEstimator est(s.scene, o);
    update_every_15_ms(&est, frames, 0.045);
    est.load_window(0.075);
    testing_support::expect_window_gradient_matches_differences(est, rng, 10);
  }
}

TEST(PixelConfidence, WeightedCostIsTheConfidenceSquaredTimesTheSquaredError) {
  // Without a robust loss, a point's cost is c^2 |e|^2: halving the confidence of every point
  // of a window quarters its pixel cost (the model, not only its derivative).
  const Scenario s = example(1);
  std::vector<Frame> frames = record(s, 0.0, 0.045, 1.0, 9);
  auto pixel_cost = [&](double c) {
    std::vector<Frame> f = frames;
    for (Frame& x : f) x.pixels.tip_confidence = x.pixels.base_confidence = c;
    RheOptions o = rhe_options(s, true);
    o.loss = RheLoss::kNone;
    o.alpha1 = 0.0;
    RheEstimator est(s.scene, o);
    for (const Frame& x : f) est.add_frame(x);
    est.load_window(0.045);  // the first window: its arrival is the prior's, at the prior
    Vector12 x;
    x << s.attacker_q0, Vec6::Zero();
    return est.window_cost(x);
  };
  const double full = pixel_cost(1.0), half = pixel_cost(0.5);
  ASSERT_GT(full, 1.0);
  EXPECT_NEAR(half, 0.25 * full, 1e-9 * full);
}

// Example 1's noiseless frames to 45 ms with one base pixel 20 px off at 35 ms, seen with
// confidence c: the tip's error at 45 ms (the truth is what the other frames say).
template <typename Make>
double outlier_effect(const Scenario& s, double c, Make make) {
  std::vector<Frame> frames = record(s, 0.0, 0.045);
  frames[7].pixels.base += Vec2(16.0, -12.0);
  frames[7].pixels.base_confidence = c;
  auto est = make();
  update_every_15_ms(est.get(), frames, 0.045);
  return (est->predict(0.045).tip - truth(s, 0.045).tip).norm();
}

TEST(PixelConfidence, ALowConfidenceOutlierMovesTheRheLessThanAConfidentOne) {
  const Scenario s = example(1);
  auto rhe = [&](bool weigh) {
    return [&s, weigh] { return std::make_unique<RheEstimator>(s.scene, rhe_options(s, weigh)); };
  };
  const double sure = outlier_effect(s, 1.0, rhe(true)), unsure = outlier_effect(s, 0.3, rhe(true));
  const double equal = outlier_effect(s, 0.3, rhe(false));
  std::printf("RHE tip error from a 20 px outlier: confidence 1 %.3f mm, 0.3 %.3f mm, 0.3 unweighted %.3f mm\n",
              1e3 * sure, 1e3 * unsure, 1e3 * equal);
  EXPECT_GT(sure, 1e-3);               // the outlier matters
  EXPECT_LT(unsure, 0.5 * sure);       // less when the camera doubts it
  EXPECT_NEAR(equal, sure, 1e-9);      // pixel_weights = "equal": the confidence is ignored
}

TEST(PixelConfidence, ALowConfidenceOutlierMovesTheEkfLessThanAConfidentOne) {
  const Scenario s = example(1);
  auto ekf = [&](bool weigh) {
    return [&s, weigh] {
      EkfOptions o = EkfOptions::FromSettings(s.estimator, s.camera);
      o.weigh_confidence = weigh;
      return std::make_unique<EkfEstimator>(s.scene, o);
    };
  };
  // The EKF's effect is measured against its own estimate without the outlier (it is not
  // exact on this window: ekf_test NoiselessFromThePriorConvergesButNotTo1e6).
  std::vector<Frame> clean = record(s, 0.0, 0.045);
  auto ref = ekf(true)();
  update_every_15_ms(ref.get(), clean, 0.045);
  const Vec3 tip0 = ref->predict(0.045).tip;
  auto effect = [&](double c, bool weigh) {
    std::vector<Frame> frames = clean;
    frames[7].pixels.base += Vec2(16.0, -12.0);
    frames[7].pixels.base_confidence = c;
    auto est = ekf(weigh)();
    update_every_15_ms(est.get(), frames, 0.045);
    return (est->predict(0.045).tip - tip0).norm();
  };
  const double sure = effect(1.0, true), unsure = effect(0.3, true), equal = effect(0.3, false);
  std::printf("EKF tip moved by a 20 px outlier: confidence 1 %.3f mm, 0.3 %.3f mm, 0.3 unweighted %.3f mm\n",
              1e3 * sure, 1e3 * unsure, 1e3 * equal);
  EXPECT_GT(sure, 1e-3);
  EXPECT_LT(unsure, 0.5 * sure);
  EXPECT_NEAR(equal, sure, 1e-9);
}

TEST(PixelConfidence, ANonFiniteConfidenceOfAPointSeenIsRefused) {
  const Scenario s = example(1);
  std::vector<Frame> frames = record(s, 0.0, 0.01);
  RheEstimator rhe(s.scene, rhe_options(s, true));
  EkfEstimator ekf(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
  for (Estimator* e : {static_cast<Estimator*>(&rhe), static_cast<Estimator*>(&ekf)}) {
    Frame f = frames[0];
    ASSERT_TRUE(f.pixels.base_seen);
    f.pixels.base_confidence = std::nan("");
    EXPECT_FALSE(e->add_frame(f));
    f.pixels.base_seen = false;  // a point not seen: its confidence is not read
    EXPECT_TRUE(e->add_frame(f));
    EstimatorSummary sum;
    e->update(0.01, &sum);
    EXPECT_EQ(sum.frames_non_finite, 1);
  }
  EXPECT_EQ(estimation_detail::point_weight(0.0), estimation_detail::kMinConfidence);
  EXPECT_EQ(estimation_detail::point_weight(3.0), 1.0);
  EXPECT_EQ(estimation_detail::point_weight(0.6), 0.6);
}

TEST(PixelConfidence, SegmenterConfidenceReachesThePixels) {
  MarkerDetections d;
  d.marker[0].seen = true;
  d.marker[0].confidence = 0.62;
  d.marker[1].seen = false;
  d.marker[1].confidence = 0.1;  // a miss's confidence is not passed on
  const SwordPixels p = d.pixels();
  EXPECT_EQ(p.tip_confidence, 0.62);
  EXPECT_EQ(p.base_confidence, 1.0);
  EXPECT_FALSE(p.base_seen);
}

TEST(PixelConfidence, ScenarioKeyRoundTripsAndBadValuesAreRefused) {
  const Scenario d = example(1);
  EXPECT_TRUE(d.estimator.weigh_confidence);
  EXPECT_TRUE(RheOptions::FromSettings(d.estimator, d.camera).weigh_confidence);
  const Scenario s = load_scenario("examples/example1.toml", {{"estimator.pixel_weights", "\"equal\""}});
  EXPECT_FALSE(s.estimator.weigh_confidence);
  EXPECT_FALSE(RheOptions::FromSettings(s.estimator, s.camera).weigh_confidence);
  EXPECT_FALSE(EkfOptions::FromSettings(s.estimator, s.camera).weigh_confidence);
  EXPECT_FALSE(load_scenario_text(to_toml(s), "roundtrip").estimator.weigh_confidence);
  EXPECT_NE(describe(s).find("pixel weights equal"), std::string::npos);
  try {
    load_scenario("examples/example1.toml", {{"estimator.pixel_weights", "\"some\""}});
    ADD_FAILURE() << "accepted a bad pixel_weights";
  } catch (const ScenarioError& e) {
    EXPECT_NE(std::string(e.what()).find("estimator.pixel_weights"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace engarde
