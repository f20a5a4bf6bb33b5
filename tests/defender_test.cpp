// What the Defender sends the arm (Defender::send): the plan's command, with each joint's change
// per servo tick limited to defender.command_accel_max_deg_s2 (docs/controller.md, "The command
// sent to the arm"). The random mode draws a new command anywhere within the speed limits every
// T_int, so its plans jump far more than the default limit allows and no solve is needed.
#include <gtest/gtest.h>

#include <cmath>

#include "engarde/control/defender.hpp"
#include "engarde/io/defender_config.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

constexpr double kTick = 1e-3;  // s, the simulator's servo tick

Scenario random_guard(const std::vector<Override>& o = {}) {
  std::vector<Override> all = {{"defender.mode", "\"random\""}};
  all.insert(all.end(), o.begin(), o.end());
  return load_scenario("examples/guard.toml", all);
}

TEST(Defender, SendLimitsHowFastTheShoulderAndElbowCommandsChange) {
  const Scenario s = random_guard();
  const Vec6 a = s.defender.command_accel_max;
  ASSERT_GT(a.head<3>().minCoeff(), 0.0);  // the default limits joints 1-3...
  ASSERT_EQ(a.tail<3>().maxCoeff(), 0.0);  // ...and leaves the wrist as planned
  Defender d(defender_config(s));
  Vec6 prev = Vec6::Zero();
  int limited = 0, ticks = 0;
  for (int cycle = 0; cycle < 20; ++cycle) {
    const double t0 = cycle * s.defender.t_int;
    d.step(t0, s.defender_q0, {});
    for (double t = t0; t < t0 + s.defender.t_int - 1e-9; t += kTick, ++ticks) {
      const Vec6 want = d.command_at(t + 0.5 * kTick);
      const Vec6 u = d.send(t, kTick);
      EXPECT_EQ(d.sent(), u);
      for (int i = 0; i < 3; ++i) {
        const double change = u[i] - prev[i];
        EXPECT_LE(std::abs(change), a[i] * kTick * (1 + 1e-12)) << "joint " << i + 1 << " at " << t;
        // Towards the plan's command, and all the way when it is within reach.
        if (std::abs(want[i] - prev[i]) <= a[i] * kTick) {
          EXPECT_EQ(u[i], want[i]) << "joint " << i + 1 << " at " << t;
        } else {
          EXPECT_EQ(std::signbit(change), std::signbit(want[i] - prev[i])) << "joint " << i + 1;
          ++limited;
        }
      }
      for (int i = 3; i < kJoints; ++i) EXPECT_EQ(u[i], want[i]) << "joint " << i + 1 << " at " << t;
      prev = u;
    }
  }
  // Random draws across the whole speed range: most ticks are held back, not a few.
  EXPECT_GT(limited, ticks);
}

TEST(Defender, WithoutALimitTheArmIsSentThePlan) {
  const Scenario s = random_guard({{"defender.command_accel_max_deg_s2", "[0, 0, 0, 0, 0, 0]"}});
  Defender d(defender_config(s));
  double largest_jump = 0.0;
  Vec6 prev = Vec6::Zero();
  for (int cycle = 0; cycle < 10; ++cycle) {
    const double t0 = cycle * s.defender.t_int;
    d.step(t0, s.defender_q0, {});
    for (double t = t0; t < t0 + s.defender.t_int - 1e-9; t += kTick) {
      const Vec6 u = d.send(t, kTick);
      EXPECT_EQ(u, d.command_at(t + 0.5 * kTick)) << t;
      largest_jump = std::max(largest_jump, (u - prev).cwiseAbs().maxCoeff());
      prev = u;
    }
  }
  EXPECT_GT(largest_jump, 1.0);  // rad/s in one tick: the plan's own jumps go through
}

// A limit that is reached keeps the command the arm is executing apart from the plan's; the
// sent command then follows the plan's at exactly the limit, tick by tick.
TEST(Defender, ACommandFarFromTheSentOneIsReachedAtTheLimitsPace) {
  const Scenario s = random_guard({{"defender.command_accel_max_deg_s2", "[1000, 2000, 3000, 0, 0, 0]"}});
  const Vec6 a = s.defender.command_accel_max;
  Defender d(defender_config(s));
  d.step(0.0, s.defender_q0, {});
  const Vec6 want = d.command_at(0.5 * kTick);
  for (int k = 1; k <= 5; ++k) {
    const Vec6 u = d.send((k - 1) * kTick, kTick);
    for (int i = 0; i < 3; ++i) {
      const double expected = std::copysign(std::min(std::abs(want[i]), k * a[i] * kTick), want[i]);
      EXPECT_NEAR(u[i], expected, 1e-12) << "joint " << i + 1 << ", tick " << k;
    }
  }
}

}  // namespace
}  // namespace engarde
