// Closed-loop sanity check of the controller with an oracle estimate (the attacker's TRUE joint
// angles and velocities): solve every T_int = 15 ms, apply the plan for 15 ms, integrate the
// defender exactly. The paper reports blade contact at 145 ms (Example 1) and 160 ms (Example 2).
#include <gtest/gtest.h>

#include <cstdio>

#include "rhc_support.hpp"

namespace engarde::test {
namespace {

void check_blocks(const char* path) {
  const Scenario sc = load_scenario(path);
  const ClosedLoopResult r = run_oracle(sc, sc.controller, sc.defender.t_int);
  std::printf("%s: contact %.1f ms, hit %.1f ms, min blade distance %.1f mm, %d solves "
              "(%d optimal, %d suboptimal, %d slack, %d shifted, %d stopped), max solve %.2f ms\n",
              sc.name.c_str(), r.contact_time * 1e3, r.hit_time * 1e3, r.min_blade_distance * 1e3,
              r.solves, r.optimal, r.suboptimal, r.slack, r.shifted, r.stopped,
              r.max_solve_time * 1e3);
  // Blocked: contact happens, and before any hit.
  EXPECT_TRUE(std::isfinite(r.contact_time)) << "no contact";
  EXPECT_FALSE(std::isfinite(r.hit_time)) << "hit at " << r.hit_time * 1e3 << " ms";
  EXPECT_EQ(r.stopped, 0);
}

TEST(RhcClosedLoop, OracleBlocksExample1) { check_blocks("examples/example1.toml"); }
TEST(RhcClosedLoop, OracleBlocksExample2) { check_blocks("examples/example2.toml"); }

}  // namespace
}  // namespace engarde::test
