#include "engarde/model/arm.hpp"

#include <gtest/gtest.h>

#include "test_support.hpp"

namespace engarde {
namespace {

using test::example1;

TEST(Arm, SegmentLengthsArePapers) {
  const auto seg = example1().scene.defender.model.segment_lengths();
  const double paper[5] = {0.050, 0.250, 0.300, 0.075, 0.080};
  for (int i = 0; i < 5; ++i) EXPECT_DOUBLE_EQ(seg[i], paper[i]) << "segment " << i;
  EXPECT_DOUBLE_EQ(example1().scene.defender.model.sword_length, 0.88);
}

// Hand-checked pose: at q = 0 with this DH table the arm is a chain of right angles, so every
// frame origin can be written down from the lengths alone.
TEST(Arm, ZeroPoseByHand) {
  Arm arm = example1().scene.defender;
  ArmFrames f;
  forward_kinematics(arm, Vec6::Zero(), &f);
  // frame 2: a1 = 50 mm along x0.
  EXPECT_NEAR((f.origin(2) - Vec3(0.05, 0, 0)).norm(), 0, 1e-12);
  // frame 3: a2 = 250 mm further along x1 = x0 (theta2 = 0).
  EXPECT_NEAR((f.origin(3) - Vec3(0.30, 0, 0)).norm(), 0, 1e-12);
  // joint 2 axis: Rx(-90) turns z into +y.
  EXPECT_NEAR((f.axis(2) - Vec3(0, 1, 0)).norm(), 0, 1e-12);
  // Joint 3's frame is twisted by 180 deg about x, so its axis is -y: decreasing theta_3
  // straightens the elbow (docs/kinematics.md).
  EXPECT_NEAR((f.axis(3) - Vec3(0, -1, 0)).norm(), 0, 1e-12);
  // Wrist centre: a3 = 75 mm along x, then d4 = 300 mm along z4.
  const Vec3 wc = f.origin(4);
  EXPECT_NEAR((f.origin(4) - f.origin(3)).norm(), std::hypot(0.075, 0.300), 1e-12);
  EXPECT_NEAR((f.origin(5) - wc).norm(), 0, 1e-12);
  EXPECT_NEAR((f.origin(6) - f.origin(5)).norm(), 0.080, 1e-12);
}

// Every frame's rotation and origin at two poses, written out by hand from the DH table
// (examples/robots/lrmate200ic.toml; docs/kinematics.md) with the base at the world origin:
// q = 0, and q = (90 deg, 0, ...), where the whole arm turns by Rz(90) about the base axis.
// Also the sword frame G (tip and base) and the camera frame G_cam = frame 3 * g_cam.
TEST(Arm, FramesAtTwoPosesByHand) {
  Arm arm = example1().scene.defender;
  arm.base = Pose::Identity();
  const double c = std::cos(76 * kDegToRad), s = std::sin(76 * kDegToRad);
  Mat3 R[7];
  R[0].setIdentity();
  R[1].setIdentity();                                   // Rz(0)
  R[2] << 1, 0, 0, 0, 0, 1, 0, -1, 0;                   // Rx(-90)
  R[3] << 1, 0, 0, 0, 0, -1, 0, 1, 0;                   // Rx(-90) Rx(180) = Rx(90)
  R[4].setIdentity();                                   // Rx(90) Rx(-90)
  R[5] << 0, -1, 0, 0, 0, 1, -1, 0, 0;                  // Rx(-90) Rz(90)
  R[6] << 0, 0, -1, s, -c, 0, -c, -s, 0;                // R5 Rx(-90) Rz(-76)
  const Vec3 o[7] = {{0, 0, 0},         {0, 0, 0},       {0.05, 0, 0},   {0.30, 0, 0},
                     {0.375, 0, 0.30},  {0.375, 0, 0.30}, {0.295, 0, 0.30}};
  const Vec3 tip(0.295 - 0.88, 0, 0.30);  // the blade runs along z_6 = -x
  Mat3 Rz90;
  Rz90 << 0, -1, 0, 1, 0, 0, 0, 0, 1;
  for (const double q1 : {0.0, 90.0}) {
    Vec6 q = Vec6::Zero();
    q[0] = q1 * kDegToRad;
    const Mat3 turn = q1 == 0.0 ? Mat3::Identity() : Rz90;
    ArmFrames f;
    forward_kinematics(arm, q, &f);
    for (int i = 0; i <= 6; ++i) {
      const Mat3 Ti = i == 0 ? Mat3::Identity() : turn;  // the base does not turn with joint 1
      EXPECT_LT((f.frames[i].linear() - Ti * R[i]).norm(), 1e-12) << "q1 " << q1 << " frame " << i;
      EXPECT_LT((f.frames[i].translation() - Ti * o[i]).norm(), 1e-12) << "q1 " << q1 << " frame " << i;
    }
    const Pose G = sword_frame(arm, q);
    EXPECT_LT((G.linear() - turn * R[6]).norm(), 1e-12);
    const SwordPoints sw = sword_points(arm, q);
    EXPECT_LT((sw.base - turn * o[6]).norm(), 1e-12) << "q1 " << q1;
    EXPECT_LT((sw.tip - turn * tip).norm(), 1e-12) << "q1 " << q1;
    Scene scene = example1().scene;
    scene.defender = arm;
    const Pose cam = scene.camera_pose(f);
    const Pose& m = scene.camera_mount;
    EXPECT_LT((cam.linear() - turn * R[3] * m.linear()).norm(), 1e-12);
    EXPECT_LT((cam.translation() - turn * (o[3] + R[3] * m.translation())).norm(), 1e-12);
  }
}

// At Theta_0 the arm must stand in guard: hand in front of the shoulder, sword pointing forward
// (+x) and up, tip about a metre ahead (SPEC 3.3).
TEST(Arm, GuardAtTheta0) {
  const Scenario& s = example1();
  const SwordPoints sw = sword_points(s.scene.defender, s.defender_q0);
  const Vec3 dir = (sw.tip - sw.base).normalized();
  EXPECT_GT(sw.base.x(), 0.1);
  EXPECT_GT(dir.x(), 0.85);
  EXPECT_GT(dir.z(), 0.2);
  EXPECT_GT(sw.tip.x(), 0.9);
  EXPECT_NEAR((sw.tip - sw.base).norm(), 0.88, 1e-12);
}

// Both of the paper's attacks extend the arm: the wrist moves away from the shoulder.
TEST(Arm, PaperAttacksExtendTheArm) {
  const Scenario& s = example1();
  ArmFrames f0, f1;
  forward_kinematics(s.scene.attacker, s.attacker_q0, &f0);
  forward_kinematics(s.scene.attacker, s.attacker_q(0.2), &f1);
  const Vec3 shoulder = f0.origin(2);
  EXPECT_GT((f1.origin(5) - shoulder).norm(), (f0.origin(5) - shoulder).norm() + 0.1);
}

TEST(Arm, PointJacobiansMatchFiniteDifferences) {
  std::mt19937 rng(test::test_seed());
  const Arm& arm = example1().scene.attacker;
  double worst = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const Vec6 q = test::random_q(rng, arm.model);
    const SwordPoints sw = sword_points(arm, q);
    const auto tip = [&](const Vec6& x) -> Vec3 { return sword_points(arm, x).tip; };
    const auto base = [&](const Vec6& x) -> Vec3 { return sword_points(arm, x).base; };
    const double et = test::rel_error(sw.d_tip, test::numeric_jacobian<3>(tip, q));
    const double eb = test::rel_error(sw.d_base, test::numeric_jacobian<3>(base, q));
    worst = std::max({worst, et, eb});
    ASSERT_LT(et, 1e-6) << "trial " << trial << " q = " << q.transpose();
    ASSERT_LT(eb, 1e-6) << "trial " << trial << " q = " << q.transpose();
    // Every link frame's origin, attached to its own link.
    ArmFrames f;
    forward_kinematics(arm, q, &f);
    for (int link = 1; link <= kJoints; ++link) {
      const auto org = [&](const Vec6& x) -> Vec3 {
        ArmFrames g;
        forward_kinematics(arm, x, &g);
        return g.origin(link);
      };
      ASSERT_LT(test::rel_error(point_jacobian(f, link, f.origin(link)),
                                test::numeric_jacobian<3>(org, q)),
                1e-6)
          << "link " << link << " trial " << trial;
    }
  }
  RecordProperty("worst_relative_error", std::to_string(worst));
}

TEST(Arm, JointLimits) {
  const ArmModel& m = example1().scene.defender.model;
  EXPECT_TRUE(within_joint_limits(m, m.q0));
  Vec6 q = m.q0;
  q[1] = m.q_max[1] + 1e-3;
  EXPECT_FALSE(within_joint_limits(m, q));
}

}  // namespace
}  // namespace engarde
