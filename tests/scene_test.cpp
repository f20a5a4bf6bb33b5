#include "engarde/model/scene.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

namespace engarde {
namespace {

using test::example1;

TEST(Scene, CameraPointJacobiansMatchFiniteDifferences) {
  const Scene& sc = example1().scene;
  std::mt19937 rng(test::test_seed());
  for (int trial = 0; trial < 300; ++trial) {
    const Vec6 qd = test::random_q(rng, sc.defender.model);
    const Vec6 qa = test::random_q(rng, sc.attacker.model);
    ArmFrames df, af;
    forward_kinematics(sc.defender, qd, &df);
    forward_kinematics(sc.attacker, qa, &af);
    const SwordInCamera s = attacker_sword_in_camera(sc, df, af);
    auto at = [&](const Vec6& d, const Vec6& a, bool tip) -> Vec3 {
      ArmFrames g, h;
      forward_kinematics(sc.defender, d, &g);
      forward_kinematics(sc.attacker, a, &h);
      const SwordInCamera x = attacker_sword_in_camera(sc, g, h);
      return tip ? x.tip : x.base;
    };
    for (bool tip : {false, true}) {
      const Mat36 nd = test::numeric_jacobian<3>([&](const Vec6& d) { return at(d, qa, tip); }, qd);
      const Mat36 na = test::numeric_jacobian<3>([&](const Vec6& a) { return at(qd, a, tip); }, qa);
      ASSERT_LT(test::rel_error(tip ? s.tip_d_qd : s.base_d_qd, nd), 1e-6) << "trial " << trial;
      ASSERT_LT(test::rel_error(tip ? s.tip_d_qa : s.base_d_qa, na), 1e-6) << "trial " << trial;
    }
    // Joints 4-6 do not move the camera on link 3.
    EXPECT_EQ(s.tip_d_qd.rightCols<3>().norm(), 0.0);
  }
}

// SPEC 3.4 (a): at Theta_0 the camera sees the attacker's tip and base.
TEST(Scene, AttackerSwordVisibleInGuard) {
  const Scenario& s = example1();
  const SwordPixels px = observe_attacker(s.scene, s.defender_q0, s.attacker_q0);
  EXPECT_TRUE(px.tip_seen);
  EXPECT_TRUE(px.base_seen);
}

// SPEC 3.4 (c): the blocking plane separates the attacker's sword from the targets at the
// start, and the attacker's sword ends are inside the box constraint.
TEST(Scene, BlockingPlaneSeparatesAtStart) {
  const Scenario& s = example1();
  const Pose Gd = sword_frame(s.scene.defender, s.defender_q0);
  const Vec3 xd = Gd.linear().col(0);
  const SwordPoints a = sword_points(s.scene.attacker, s.attacker_q0);
  EXPECT_GT(xd.dot(a.tip - Gd.translation()), 0.05);
  EXPECT_GT(xd.dot(a.base - Gd.translation()), 0.05);
  for (const Vec3& t : s.scene.targets) EXPECT_LT(xd.dot(t - Gd.translation()), -0.05);
  for (const Vec3& p : {a.tip, a.base}) {
    const Vec3 local = Gd.inverse() * p;
    EXPECT_GE(local.y(), s.controller.b_min.x());
    EXPECT_LE(local.y(), s.controller.b_max.x());
    EXPECT_GE(local.z(), s.controller.b_min.y());
    EXPECT_LE(local.z(), s.controller.b_max.y());
  }
}

double segment_distance(const Vec3& p1, const Vec3& q1, const Vec3& p2, const Vec3& q2) {
  // Dense sampling is plenty for a scene test (the simulator has the exact routine).
  double best = INFINITY;
  for (int i = 0; i <= 200; ++i)
    for (int j = 0; j <= 200; ++j)
      best = std::min(best, ((p1 + (q1 - p1) * i / 200.0) - (p2 + (q2 - p2) * j / 200.0)).norm());
  return best;
}

// SPEC 3.4 (b): with the defender standing still, the paper's attacks reach a target, and the
// blades do not meet on the way.
TEST(Scene, PaperAttacksReachTargetsWhenUndefended) {
  for (const char* file : {"examples/example1.toml", "examples/example2.toml"}) {
    const Scenario s = load_scenario(file);
    const SwordPoints d = sword_points(s.scene.defender, s.defender_q0);
    double hit_time = -1;
    for (double t = 0; t <= 0.3 && hit_time < 0; t += 0.002) {
      const SwordPoints a = sword_points(s.scene.attacker, s.attacker_q(t));
      ASSERT_GT(segment_distance(a.base, a.tip, d.base, d.tip), 2 * s.sim.blade_radius)
          << file << " t = " << t;
      for (const Vec3& target : s.scene.targets)
        if (segment_distance(a.base, a.tip, target, target) < s.sim.hit_radius) hit_time = t;
    }
    EXPECT_GT(hit_time, 0.15) << file;
    EXPECT_LT(hit_time, 0.25) << file;
  }
}

}  // namespace
}  // namespace engarde
