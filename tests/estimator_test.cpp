// The Estimator interface as the defender uses it: make_estimator picks the kind the scenario
// asks for, summaries report, and the RHE against the EKF baseline on the same data (SPEC 5).
#include "engarde/estimation/estimator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "engarde/estimation/ekf.hpp"
#include "engarde/estimation/rhe.hpp"
#include "estimation_support.hpp"

namespace engarde {
namespace {

using testing_support::example;
using testing_support::record;
using testing_support::truth;

TEST(Estimator, MakeEstimatorFollowsTheScenarioKind) {
  Scenario s = example(1);
  EXPECT_NE(dynamic_cast<RheEstimator*>(make_estimator(s).get()), nullptr);
  s.estimator.kind = EstimatorKind::kEkf;
  EXPECT_NE(dynamic_cast<EkfEstimator*>(make_estimator(s).get()), nullptr);
  const Scenario from_file = load_scenario("examples/example1.toml", {{"estimator.kind", "\"ekf\""}});
  EXPECT_NE(dynamic_cast<EkfEstimator*>(make_estimator(from_file).get()), nullptr);
}

TEST(Estimator, StatusNamesAndBriefReport) {
  EXPECT_STREQ(to_string(EstimatorStatus::kSolved), "solved");
  EXPECT_STREQ(to_string(EstimatorStatus::kPredicted), "predicted");
  EXPECT_STREQ(to_string(EstimatorStatus::kFailed), "failed");
  const Scenario s = example(1);
  auto est = make_estimator(s);
  for (const Frame& f : record(s, 0.0, 0.045)) est->add_frame(f);
  EstimatorSummary sum;
  est->update(0.045, &sum);
  const std::string r = sum.BriefReport();
  EXPECT_NE(r.find("solved"), std::string::npos) << r;
  EXPECT_NE(r.find("10 frames used"), std::string::npos) << r;
  EXPECT_GT(sum.iterations, 0);
  EXPECT_GT(sum.wall_time, 0.0);
  EXPECT_LE(sum.final_cost, sum.initial_cost);
}

// Per seed: RMS over the defender's updates (every 15 ms, 30..90 ms) of the joint 1-5 error
// (rad) and the tip error (m), for one estimator kind on Example 1 with 1 px noise.
struct Errors {
  double q = 0.0, tip = 0.0;
};
Errors errors(EstimatorKind kind, unsigned seed) {
  Scenario s = example(1);
  s.estimator.kind = kind;
  s.camera.noise_px = 1.0;
  auto est = make_estimator(s);
  const std::vector<Frame> frames = record(s, 0.0, 0.09, 1.0, seed);
  size_t i = 0;
  Errors e;
  int n = 0;
  for (int k = 1; k <= 6; ++k) {
    const double t = 0.015 * k;
    while (i < frames.size() && frames[i].time <= t + 1e-9) est->add_frame(frames[i++]);
    EstimatorSummary sum;
    const AttackerEstimate& a = est->update(t, &sum);
    if (k == 1) continue;
    const AttackerEstimate tr = truth(s, t);
    e.q += (a.q - tr.q).head<5>().squaredNorm();
    e.tip += (a.tip - tr.tip).squaredNorm();
    ++n;
  }
  e.q = std::sqrt(e.q / n);
  e.tip = std::sqrt(e.tip / n);
  return e;
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return 0.5 * (v[(v.size() - 1) / 2] + v[v.size() / 2]);
}

TEST(Estimator, RheNoWorseThanEkfOnTheSameNoisyData) {
  std::vector<double> rq, eq, rt, et;
  for (unsigned seed = 1; seed <= 10; ++seed) {
    const Errors r = errors(EstimatorKind::kRhe, seed), e = errors(EstimatorKind::kEkf, seed);
    rq.push_back(r.q);
    rt.push_back(r.tip);
    eq.push_back(e.q);
    et.push_back(e.tip);
  }
  std::cout << "median joint error rad: rhe " << median(rq) << " ekf " << median(eq)
            << "; median tip error mm: rhe " << 1e3 * median(rt) << " ekf " << 1e3 * median(et)
            << "\n";
  EXPECT_LE(median(rq), median(eq));
  EXPECT_LE(median(rt), median(et));
}

}  // namespace
}  // namespace engarde
