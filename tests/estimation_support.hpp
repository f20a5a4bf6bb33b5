#pragma once
// Shared by the estimator tests (rhe_test, ekf_test, estimator_test): camera frames of a
// scripted attack, generated with the scene's own ideal camera (observe_attacker) plus seeded
// Gaussian pixel noise.
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "engarde/estimation/estimator.hpp"
#include "engarde/estimation/rhe.hpp"
#include "engarde/io/scenario.hpp"

namespace engarde::testing_support {

inline Scenario example(int n) {
  return load_scenario("examples/example" + std::to_string(n) + ".toml");
}

/// Frames every camera.frame_period from t_begin to t_end (inclusive, s), defender held at
/// its Theta_0, true attacker from Scenario::attacker_q. noise_px > 0 adds N(0, noise_px^2) to
/// every pixel coordinate seen, from std::mt19937(seed).
inline std::vector<Frame> record(const Scenario& s, double t_begin, double t_end,
                                 double noise_px = 0.0, unsigned seed = 1) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> n01(0.0, 1.0);
  std::vector<Frame> out;
  const double h = s.camera.frame_period;
  for (int k = 0;; ++k) {
    const double t = t_begin + k * h;
    if (t > t_end + 1e-12) break;
    Frame f;
    f.time = t;
    f.q_defender = s.defender_q0;
    f.pixels = observe_attacker(s.scene, s.defender_q0, s.attacker_q(t));
    if (noise_px > 0.0) {
      // One draw per statement: the order of a call's arguments is unspecified (GCC and clang
      // differ), and the same seed must give the same frames with every compiler.
      double n[4];
      for (double& v : n) v = n01(rng);
      f.pixels.tip += noise_px * Vec2(n[0], n[1]);
      f.pixels.base += noise_px * Vec2(n[2], n[3]);
    }
    out.push_back(f);
  }
  return out;
}

/// True attacker state at t, as an AttackerEstimate.
inline AttackerEstimate truth(const Scenario& s, double t) {
  return attacker_estimate(s.scene.attacker, t, s.attacker_q(t), s.attack_qdot(t));
}

/// Largest error over joints 1-5 (joint 6 turns the sword about its axis: unobservable).
inline double max_err5(const Vec6& a, const Vec6& b) { return (a - b).head<5>().cwiseAbs().maxCoeff(); }

/// Runs an estimator as the defender does: the frames up to each update time added, an update
/// every 15 ms from 15 ms to t_end (s). Returns the last update's summary.
inline EstimatorSummary update_every_15_ms(Estimator* est, const std::vector<Frame>& frames, double t_end) {
  size_t i = 0;
  EstimatorSummary sum;
  for (int k = 1; 0.015 * k <= t_end + 1e-9; ++k) {
    const double t = 0.015 * k;
    while (i < frames.size() && frames[i].time <= t + 1e-9) est->add_frame(frames[i++]);
    est->update(t, &sum);
  }
  return sum;
}

// The RHE's window gradient (RheEstimator::window_cost) against central differences at `trials`
// random points around its solution (angles +-0.05 rad, speeds +-0.5 rad/s), to 1e-6 relative.
inline void expect_window_gradient_matches_differences(const RheEstimator& est, std::mt19937& rng,
                                                       int trials) {
  using Vector12 = RheEstimator::Vector12;
  std::uniform_real_distribution<double> U(-1.0, 1.0);
  const Vector12 x0 = est.solution();
  for (int trial = 0; trial < trials; ++trial) {
    Vector12 x = x0;
    for (int i = 0; i < 6; ++i) x[i] += 0.05 * U(rng);
    for (int i = 6; i < 12; ++i) x[i] += 0.5 * U(rng);
    Vector12 g, fd;
    est.window_cost(x, &g);
    for (int i = 0; i < 12; ++i) {
      const double h = 1e-6 * (i < 6 ? 1.0 : 10.0);
      Vector12 xp = x, xm = x;
      xp[i] += h;
      xm[i] -= h;
      fd[i] = (est.window_cost(xp) - est.window_cost(xm)) / (2.0 * h);
    }
    EXPECT_LT((g - fd).norm() / g.norm(), 1e-6) << "trial " << trial << "\ng  " << g.transpose()
                                                << "\nfd " << fd.transpose();
  }
}

}  // namespace engarde::testing_support
