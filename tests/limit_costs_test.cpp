// The physical limit's least-squares costs (src/simulation/limit_costs.hpp): their Jacobians
// against central finite differences, at seeded random points of Example 1's defender, with the
// coupled cost's box penalty both off (inside the box) and on (outside it, either side).
#include "../src/simulation/limit_costs.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "engarde/simulation/physics_world.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

// Largest |analytic - central difference| over the Jacobian of `cost` at x, relative to 1 + |J|.
double jacobian_error(const ceres::CostFunction& cost, std::vector<double> x) {
  const int m = cost.num_residuals(), n = static_cast<int>(x.size());
  std::vector<double> r(m), J(m * n), rp(m), rm(m);
  const double* px[] = {x.data()};
  double* pj[] = {J.data()};
  EXPECT_TRUE(cost.Evaluate(px, r.data(), pj));
  double worst = 0.0;
  const double h = 1e-6;
  for (int j = 0; j < n; ++j) {
    const double keep = x[j];
    x[j] = keep + h;
    cost.Evaluate(px, rp.data(), nullptr);
    x[j] = keep - h;
    cost.Evaluate(px, rm.data(), nullptr);
    x[j] = keep;
    for (int i = 0; i < m; ++i) {
      const double fd = (rp[i] - rm[i]) / (2 * h), an = J[i * n + j];
      worst = std::max(worst, std::abs(an - fd) / (1.0 + std::abs(an)));
    }
  }
  return worst;
}

TEST(LimitCosts, BladeGapJacobianMatchesFiniteDifferences) {
  const Scenario s = test::example1();
  const BladeSegment att{Vec3(0.9, 0.1, 0.3), Vec3(0.2, 0.0, 0.4)};
  const double q6 = s.defender_q0[5];
  const limit_costs::BladeGapCost cost(s.scene.defender, att, q6);
  std::mt19937 rng(test::test_seed());
  std::uniform_real_distribution<double> u(-0.3, 0.3), f(0.05, 0.95);
  for (int trial = 0; trial < 20; ++trial) {
    std::vector<double> x(limit_costs::kFree + 2);
    for (int i = 0; i < limit_costs::kFree; ++i) x[i] = s.defender_q0[i] + u(rng);
    x[limit_costs::kFree] = f(rng), x[limit_costs::kFree + 1] = f(rng);
    EXPECT_LT(jacobian_error(cost, x), 1e-6) << "trial " << trial;
  }
}

TEST(LimitCosts, CoupledGapJacobianMatchesFiniteDifferencesInAndOutOfTheBox) {
  Scenario s = test::example1();
  s.sim.referee = Referee::kPhysics;
  PhysicsWorld world(s);
  Mat6 M;
  Vec6 bias;
  world.dynamics(Side::kDefender, s.defender_q0, Vec6::Zero(), &M, &bias);
  const Mat6 m0_inv = M.inverse();
  const BladeSegment att{Vec3(0.9, 0.1, 0.3), Vec3(0.2, 0.0, 0.4)};
  const Vec6 q0 = s.defender_q0;
  const Vec6 lo = q0 - Vec6::Constant(0.05), hi = q0 + Vec6::Constant(0.05);
  const limit_costs::CoupledGapCost cost(s.scene.defender, att, q0, m0_inv, lo, hi);
  std::mt19937 rng(test::test_seed());
  std::uniform_real_distribution<double> u(-1.0, 1.0), f(0.05, 0.95);
  int outside = 0;
  for (int trial = 0; trial < 40; ++trial) {
    // p spread so that some poses leave the box and some stay in it.
    const double spread = trial % 2 == 0 ? 0.01 : 0.3;
    std::vector<double> x(kJoints + 2);
    Vec6 p;
    for (int j = 0; j < kJoints; ++j) x[j] = p[j] = spread * u(rng) * M(j, j);
    x[kJoints] = f(rng), x[kJoints + 1] = f(rng);
    const Vec6 q = q0 + m0_inv * p;
    bool out = false, at_kink = false;  // the penalty has a kink on the box's faces
    for (int i = 0; i < limit_costs::kFree; ++i) {
      out = out || q[i] > hi[i] || q[i] < lo[i];
      at_kink = at_kink || std::min(std::abs(q[i] - hi[i]), std::abs(q[i] - lo[i])) < 1e-4;
    }
    if (at_kink) continue;
    outside += out;
    EXPECT_LT(jacobian_error(cost, x), 1e-6) << "trial " << trial << (out ? " (outside the box)" : "");
  }
  EXPECT_GT(outside, 5);   // the penalty's rows were checked
  EXPECT_LT(outside, 40);  // ... and the poses inside the box too
}

}  // namespace
}  // namespace engarde
