#include "engarde/model/camera.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

namespace engarde {
namespace {

TEST(Camera, FocalLengthInPixels) {
  PinholeCamera c;
  // f / sigma = 12.5 mm / 4.5 um (SPEC 3.2: the paper's "f * sigma" is a typo).
  EXPECT_NEAR(c.focal_px(), 2777.777777, 1e-5);
}

TEST(Camera, ProjectsKnownPoints) {
  PinholeCamera c;
  EXPECT_NEAR((c.project(Vec3(0, 0, 2)) - Vec2(0, 0)).norm(), 0, 1e-12);
  // 0.1 m right at 1 m depth: f/sigma * 0.1 = 277.8 px.
  EXPECT_NEAR(c.project(Vec3(0.1, 0, 1)).x(), 277.7777778, 1e-6);
  EXPECT_NEAR(c.project(Vec3(0, -0.2, 2)).y(), -277.7777778, 1e-6);
}

TEST(Camera, Visibility) {
  PinholeCamera c;
  EXPECT_TRUE(c.visible(Vec3(0, 0, 1)));
  EXPECT_FALSE(c.visible(Vec3(0, 0, -1)));                 // behind the camera
  EXPECT_FALSE(c.visible(Vec3(0, 0, 0.5 * c.eps_min)));    // nearer than eps_min
  const double z = 1.0, edge_x = 800.0 * z / c.focal_px(), edge_y = 600.0 * z / c.focal_px();
  EXPECT_TRUE(c.visible(Vec3(0.999 * edge_x, 0.999 * edge_y, z)));   // just on the sensor
  EXPECT_FALSE(c.visible(Vec3(1.001 * edge_x, 0, z)));               // just off its width
  EXPECT_FALSE(c.visible(Vec3(0, 1.001 * edge_y, z)));               // just off its height
  EXPECT_FALSE(c.visible(Vec3(NAN, 0, 1)));
}

TEST(Camera, ProjectionJacobianMatchesFiniteDifferences) {
  PinholeCamera c;
  std::mt19937 rng(test::test_seed());
  std::uniform_real_distribution<double> u(-0.5, 0.5), d(0.3, 3.0);
  for (int trial = 0; trial < 300; ++trial) {
    Vec3 p;
    p << u(rng), u(rng), d(rng);  // sequenced left to right, unlike a call's arguments
    Mat23 num;
    for (int i = 0; i < 3; ++i) {
      Vec3 a = p, b = p;
      a[i] += 1e-7;
      b[i] -= 1e-7;
      num.col(i) = (c.project(a) - c.project(b)) / 2e-7;
    }
    ASSERT_LT(test::rel_error(c.project_jacobian(p), num), 1e-6) << "p = " << p.transpose();
  }
}

}  // namespace
}  // namespace engarde
