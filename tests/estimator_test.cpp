// The Estimator interface as the defender uses it: make_estimator picks the kind the scenario
// asks for, summaries report, and the RHE against the EKF baseline on the same data (SPEC 5).
#include "engarde/estimation/estimator.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "engarde/estimation/ekf.hpp"
#include "engarde/estimation/rhe.hpp"
#include "engarde/io/defender_config.hpp"
#include "estimation_support.hpp"

namespace engarde::testing_support {
namespace {

TEST(Estimator, MakeEstimatorFollowsTheScenarioKind) {
  Scenario s = example(1);
  EXPECT_NE(dynamic_cast<RheEstimator*>(make_estimator(s).get()), nullptr);
  s.estimator.kind = EstimatorKind::kEkf;
  EXPECT_NE(dynamic_cast<EkfEstimator*>(make_estimator(s).get()), nullptr);
  const Scenario from_file = load_scenario("examples/example1.toml", {{"estimator.kind", "\"ekf\""}});
  EXPECT_NE(dynamic_cast<EkfEstimator*>(make_estimator(from_file).get()), nullptr);
}

// A real arm has no scenario: the estimator built from the scene, the estimator settings and
// the camera's timing alone (what DefenderConfig holds) estimates exactly as the scenario's,
// for both kinds, and a different camera frame period reaches it (the frame buffer's size).
TEST(Estimator, MakeEstimatorFromTheSettingsAloneEstimatesAsFromTheScenario) {
  for (EstimatorKind kind : {EstimatorKind::kRhe, EstimatorKind::kEkf}) {
    Scenario s = example(1);
    s.estimator.kind = kind;
    s.camera.noise_px = 1.0;
    CameraSettings camera;
    camera.frame_period = s.camera.frame_period;
    camera.noise_px = s.camera.noise_px;
    auto from_settings = make_estimator(s.scene, s.estimator, camera);
    auto from_scenario = make_estimator(s);
    const std::vector<Frame> frames = record(s, 0.0, 0.09, 1.0, 7);
    size_t i = 0;
    int updates = 0;
    for (int k = 1; 0.015 * k <= 0.09 + 1e-9; ++k) {
      const double t = 0.015 * k;
      for (; i < frames.size() && frames[i].time <= t + 1e-9; ++i) {
        EXPECT_EQ(from_settings->add_frame(frames[i]), from_scenario->add_frame(frames[i]));
      }
      EstimatorSummary a, b;
      const Vec6 q = from_settings->update(t, &a).q;
      EXPECT_EQ(q, from_scenario->update(t, &b).q) << "t = " << t;
      EXPECT_EQ(a.status, b.status);
      EXPECT_TRUE(q.allFinite());
      ++updates;
    }
    EXPECT_EQ(updates, 6);
  }
  CameraSettings fast;
  fast.frame_period = 1e-4;  // 10 kHz: 4 x 300 frames of a 30 ms window + 8
  const Scenario s = example(1);
  EXPECT_EQ(RheOptions::FromSettings(s.estimator, fast).capacity,
            4 * static_cast<int>(std::ceil(s.estimator.t_obs / 1e-4)) + 8);
  EXPECT_EQ(RheOptions::FromSettings(s.estimator, s.camera).capacity,
            RheOptions::FromSettings(s.estimator, s.camera).capacity);
}

TEST(Estimator, StatusNamesAndBriefReport) {
  EXPECT_STREQ(to_string(EstimatorStatus::kSolved), "solved");
  EXPECT_STREQ(to_string(EstimatorStatus::kPredicted), "predicted");
  EXPECT_STREQ(to_string(EstimatorStatus::kFailed), "failed");
  EXPECT_STREQ(to_string(EstimatorStatus::kDiverged), "diverged");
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

// A point marked seen must lie on the sensor (1600 x 1200 px, centred), grown by a margin of
// 1 px + 5 camera.noise_px for the noise the simulated camera adds after deciding it is seen.
// Off it, the frame is refused and counted as outside the image, apart from the non-finite and
// out-of-order frames.
TEST(Estimator, FramesWithAPointOffTheSensorAreRefusedAsOutsideTheImage) {
  for (const char* kind : {"rhe", "ekf"}) {
    SCOPED_TRACE(kind);
    for (const char* noise : {"0", "2"}) {
      const Scenario s = load_scenario("examples/example1.toml",
                                       {{"estimator.kind", kind}, {"camera.noise_px", noise}});
      const double margin = 1.0 + 5.0 * s.camera.noise_px;
      auto est = make_estimator(s);
      std::vector<Frame> frames = record(s, 0.0, 0.02);
      Frame f = frames[0];
      f.pixels.tip_seen = true;
      f.pixels.tip = Vec2(800.0 + margin - 0.01, 0.0);  // inside the margin: taken
      EXPECT_TRUE(est->add_frame(f));
      f.time = frames[1].time;
      f.pixels.tip = Vec2(0.0, -600.0 - margin - 0.01);  // just beyond it: refused
      EXPECT_FALSE(est->add_frame(f));
      f.pixels.tip = Vec2(1e200, 0.0);
      EXPECT_FALSE(est->add_frame(f));
      f.pixels.tip_seen = false;  // the same pixels, not seen: no measurement, taken
      EXPECT_TRUE(est->add_frame(f));
      f.pixels.base.y() = NAN;
      f.pixels.base_seen = true;
      EXPECT_FALSE(est->add_frame(f));  // non-finite first
      EXPECT_FALSE(est->add_frame(frames[0]));  // out of order
      EstimatorSummary sum;
      est->update(0.02, &sum);
      EXPECT_EQ(sum.frames_outside_image, 2) << sum.BriefReport();
      EXPECT_EQ(sum.frames_non_finite, 1);
      EXPECT_EQ(sum.frames_out_of_order, 1);
      EXPECT_EQ(sum.frames_rejected, 4);
      EXPECT_NE(sum.BriefReport().find("2 outside the image"), std::string::npos) << sum.BriefReport();
    }
  }
}

// Per seed: RMS over the defender's updates (every 15 ms from 30 ms to t_end) of the joint 1-5
// error (rad) and the tip error (m), for one estimator kind on Example 1 with 1 px noise.
struct Errors {
  double q = 0.0, tip = 0.0;
};
Errors errors(EstimatorKind kind, unsigned seed, double t_end,
              RheFormulation formulation = RheFormulation::kPaper, int ekf_iterations = EstimatorSettings{}.ekf_iterations) {
  Scenario s = example(1);
  s.estimator.kind = kind;
  s.estimator.formulation = formulation;
  s.estimator.ekf_iterations = ekf_iterations;
  s.camera.noise_px = 1.0;
  auto est = make_estimator(s);
  const std::vector<Frame> frames = record(s, 0.0, t_end, 1.0, seed);
  size_t i = 0;
  Errors e;
  int n = 0;
  for (int k = 1; 0.015 * k <= t_end + 1e-9; ++k) {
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

// Over the attack's course (0-240 ms) on 300 seeds, the RHE's median errors are below the
// textbook EKF's (one linearisation per frame): 0.148 against 0.169 rad and 44.0 against 51.4 mm
// when this was written. The iterated EKF (3 relinearisations per frame, the product's default
// since 2026-12-18) is below both: 0.111 rad and 40.1 mm; it is not asserted against the RHE,
// whose errors a better RHE would bring below it (docs/estimator.md, "The EKF baseline"). Over
// only the first 90 ms, while the arm is still near its guard (the EKF's prior), the textbook
// EKF is better than the RHE (0.064 against 0.082 rad over 100 seeds): the paper's RHE cost has
// no prior term, and with few frames a monocular fit of 5 joints can pick another arm
// configuration that fits the pixels as well (docs/estimator.md). On 10 seeds the comparison
// went either way with the order of the noise draws, so the test takes 300.
// This is the paper's formulation. The arrival formulation (the default) is WORSE here: 0.285
// against 0.169 rad and 136 against 51 mm. With the defender still, the tip leaves at 48 ms
// and the base at 95 ms; its base-only solves let the wrist velocity drift (the arrival cost's
// 200 rad/s^2) and 145 ms of prediction with nothing seen amplify it (docs/estimator.md).
TEST(Estimator, OnTheSameNoisyDataTheRheAndTheIteratedEkfBeatTheTextbookEkf) {
  std::vector<double> rq, eq, iq, rt, et, it;
  for (unsigned seed = 1; seed <= 300; ++seed) {
    const Errors r = errors(EstimatorKind::kRhe, seed, 0.24);
    const Errors e = errors(EstimatorKind::kEkf, seed, 0.24, RheFormulation::kPaper, 1);
    const Errors i = errors(EstimatorKind::kEkf, seed, 0.24, RheFormulation::kPaper, 3);
    rq.push_back(r.q);
    rt.push_back(r.tip);
    eq.push_back(e.q);
    et.push_back(e.tip);
    iq.push_back(i.q);
    it.push_back(i.tip);
  }
  std::cout << "median joint error rad: rhe " << median(rq) << " ekf " << median(eq) << " iterated ekf "
            << median(iq) << "; median tip error mm: rhe " << 1e3 * median(rt) << " ekf " << 1e3 * median(et)
            << " iterated ekf " << 1e3 * median(it) << "\n";
  EXPECT_LE(median(rq), median(eq));
  EXPECT_LE(median(rt), median(et));
  EXPECT_LT(median(iq), median(eq));
  EXPECT_LT(median(it), median(et));
}

}  // namespace
}  // namespace engarde::testing_support
