#pragma once
// Shared helpers for the tests: the example scenario and its errors, seeded random poses, and
// central finite differences. The seed can be set with ENGARDE_TEST_SEED to reproduce a failure.
#include <gtest/gtest.h>

#include <cstdlib>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "engarde/io/scenario.hpp"

namespace engarde::test {

inline unsigned test_seed() {
  const char* s = std::getenv("ENGARDE_TEST_SEED");
  return s ? static_cast<unsigned>(std::strtoul(s, nullptr, 10)) : 20261213u;
}

inline const Scenario& example1() {
  static const Scenario s = load_scenario("examples/example1.toml");
  return s;
}

/// The message of the ScenarioError that loading Example 1 with `overrides` throws; "" when it loads.
inline std::string override_error(const std::vector<Override>& overrides) {
  try {
    load_scenario("examples/example1.toml", overrides);
  } catch (const ScenarioError& e) {
    return e.what();
  }
  return "";
}

/// Success when loading Example 1 with `overrides` fails with an error that names `key`.
inline ::testing::AssertionResult error_names(const std::vector<Override>& overrides,
                                              const std::string& key) {
  const std::string e = override_error(overrides);
  if (e.find(key) != std::string::npos) return ::testing::AssertionSuccess();
  if (e.empty())
    return ::testing::AssertionFailure() << "loaded without an error (expected one naming " << key << ")";
  return ::testing::AssertionFailure() << "the error \"" << e << "\" does not name " << key;
}

/// Uniform random joint angles within the limits.
inline Vec6 random_q(std::mt19937& rng, const ArmModel& m) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Vec6 q;
  for (int i = 0; i < kJoints; ++i) q[i] = u(rng) * m.q_max[i];
  return q;
}

/// Central finite-difference Jacobian of f: R^6 -> R^n.
template <int N>
Eigen::Matrix<double, N, 6> numeric_jacobian(
    const std::function<Eigen::Matrix<double, N, 1>(const Vec6&)>& f, const Vec6& q,
    double h = 1e-6) {
  Eigen::Matrix<double, N, 6> J;
  for (int i = 0; i < 6; ++i) {
    Vec6 a = q, b = q;
    a[i] += h;
    b[i] -= h;
    J.col(i) = (f(a) - f(b)) / (2 * h);
  }
  return J;
}

/// Relative error ||A - B|| / max(floor, ||B||). The floor (1e-3 by default) only keeps a
/// (near) zero B from turning finite-difference rounding into a huge ratio; it is far below
/// the Jacobians' scale (lengths of 0.05 .. 1.3 m, pixels per radian in the thousands).
template <class A, class B>
double rel_error(const A& a, const B& b, double floor = 1e-3) {
  return (a - b).norm() / std::max(floor, b.norm());
}

}  // namespace engarde::test
