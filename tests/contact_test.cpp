#include "engarde/simulation/contact.hpp"

#include <gtest/gtest.h>

#include <random>

#include "test_support.hpp"

namespace engarde {
namespace {

double brute_distance(const BladeSegment& a, const BladeSegment& b) {
  double best = INFINITY;
  for (int i = 0; i <= 400; ++i)
    for (int j = 0; j <= 400; ++j)
      best = std::min(best, ((a.base + (a.tip - a.base) * (i / 400.0)) -
                             (b.base + (b.tip - b.base) * (j / 400.0)))
                                .norm());
  return best;
}

TEST(Contact, SegmentDistanceKnownCases) {
  // Crossing at right angles, 0.1 apart.
  EXPECT_NEAR(segment_distance({{-1, 0, 0}, {1, 0, 0}}, {{0, -1, 0.1}, {0, 1, 0.1}}), 0.1, 1e-15);
  // Parallel, overlapping.
  EXPECT_NEAR(segment_distance({{0, 0, 0}, {1, 0, 0}}, {{0.5, 0.2, 0}, {2, 0.2, 0}}), 0.2, 1e-15);
  // End to end.
  EXPECT_NEAR(segment_distance({{0, 0, 0}, {1, 0, 0}}, {{2, 0, 0}, {3, 0, 0}}), 1.0, 1e-15);
  // Degenerate segment (a point).
  EXPECT_NEAR(segment_distance({{0, 0, 0}, {0, 0, 0}}, {{-1, 1, 0}, {1, 1, 0}}), 1.0, 1e-15);
  EXPECT_NEAR(point_segment_distance({0.5, 1, 0}, {{0, 0, 0}, {1, 0, 0}}), 1.0, 1e-15);
  EXPECT_NEAR(point_segment_distance({-1, 0, 0}, {{0, 0, 0}, {1, 0, 0}}), 1.0, 1e-15);
}

// blade_touch: where two crossing blades are closest, from each one's base.
TEST(Contact, BladeTouchIsTheClosestPointsDistanceFromEachBase) {
  const BladeSegment defender{Vec3(0, 0, 0), Vec3(0, 0, 0.8)};      // along z
  const BladeSegment attacker{Vec3(-0.6, 0.01, 0.3), Vec3(0.3, 0.01, 0.3)};  // along x, 1 cm off
  const BladeTouch b = blade_touch(0.125, defender, attacker);
  EXPECT_EQ(b.time, 0.125);
  EXPECT_NEAR(b.defender, 0.3, 1e-12);
  EXPECT_NEAR(b.attacker, 0.6, 1e-12);
  // Past the attacker's tip the closest point is its tip: its whole length.
  const BladeTouch t = blade_touch(0.0, defender, {Vec3(-0.6, 0.0, 0.5), Vec3(-0.1, 0.0, 0.5)});
  EXPECT_NEAR(t.attacker, 0.5, 1e-12);
  EXPECT_NEAR(t.defender, 0.5, 1e-12);
}

TEST(Contact, SegmentDistanceMatchesBruteForce) {
  std::mt19937 rng(test::test_seed());
  std::uniform_real_distribution<double> u(-1, 1);
  auto p = [&] {
    Vec3 v;
    v << u(rng), u(rng), u(rng);  // sequenced left to right, unlike a call's arguments
    return v;
  };
  for (int i = 0; i < 200; ++i) {
    const BladeSegment a{p(), p()}, b{p(), p()};
    // Sampling at 1/400 of each segment over-estimates by at most ~ |segment| / 400.
    const double brute = brute_distance(a, b);
    ASSERT_LE(segment_distance(a, b), brute + 1e-12);
    ASSERT_GE(segment_distance(a, b), brute - 0.01);
  }
}

// A blade that passes through the other within one step is caught: the distance dips below the
// threshold for only 0.1 ms inside a 1 ms step, and both step ends are far.
TEST(Contact, FastBladeCannotPassThroughBetweenSteps) {
  const double tc = 0.4e-3, speed = 50.0;  // 50 m/s closing speed
  auto d = [&](double t) { return std::abs(speed * (t - tc)); };
  ASSERT_GT(d(0.0), 0.01);
  ASSERT_GT(d(1e-3), 0.01);
  const auto hit = first_crossing(d, 0.0, 1e-3, speed, 0.01);
  ASSERT_TRUE(hit.has_value());
  EXPECT_NEAR(*hit, tc - 0.01 / speed, 2e-5);
  // Clear when the closest approach stays above the threshold.
  auto far = [&](double t) { return 0.02 + std::abs(speed * (t - tc)); };
  EXPECT_FALSE(first_crossing(far, 0.0, 1e-3, speed, 0.01).has_value());
}

}  // namespace
}  // namespace engarde
