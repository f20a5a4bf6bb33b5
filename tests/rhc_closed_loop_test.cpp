// Closed-loop sanity check of the controller with an oracle estimate (the attacker's TRUE joint
// angles and velocities): solve every T_int = 15 ms, apply the plan for 15 ms, integrate the
// defender exactly. The paper reports blade contact at 145 ms (Example 1) and 160 ms (Example 2).
#include <gtest/gtest.h>

#include <cstdio>

#include "rhc_support.hpp"

namespace engarde::test {
namespace {

// The real-time budget is a later issue; here the CPU limit is lifted so the outcome depends on
// the iteration limit only and is reproducible on a loaded machine.
ControllerSettings deterministic(ControllerSettings c) {
  c.max_cpu_time = 10.0;
  return c;
}

ClosedLoopResult check_blocks(const char* path) {
  const Scenario sc = load_scenario(path);
  const ClosedLoopResult r = run_oracle(sc, deterministic(sc.controller), sc.defender.t_int);
  std::printf("%s: contact %.1f ms, hit %.1f ms, min blade distance %.1f mm, %d solves "
              "(%d optimal, %d suboptimal, %d slack, %d shifted, %d stopped), max solve %.2f ms\n",
              sc.name.c_str(), r.contact_time * 1e3, r.hit_time * 1e3, r.min_blade_distance * 1e3,
              r.solves, r.optimal, r.suboptimal, r.slack, r.shifted, r.stopped,
              r.max_solve_time * 1e3);
  // Blocked: contact happens, and before any hit.
  EXPECT_TRUE(std::isfinite(r.contact_time)) << "no contact";
  EXPECT_FALSE(std::isfinite(r.hit_time)) << "hit at " << r.hit_time * 1e3 << " ms";
  EXPECT_EQ(r.stopped, 0);
  return r;
}

TEST(RhcClosedLoop, OracleBlocksExample1) { check_blocks("examples/example1.toml"); }
TEST(RhcClosedLoop, OracleBlocksExample2) { check_blocks("examples/example2.toml"); }

// The unit system (mm, s, rad, px; docs/controller.md) is chosen so that every term of eq. (rhc)
// matters: in Example 2 the defender blocks with the paper's gammas, and dropping any single one
// of them lets the attack through.
TEST(RhcClosedLoop, EveryTermIsNeededInExample2) {
  const Scenario sc = load_scenario("examples/example2.toml");
  const ClosedLoopResult full = run_oracle(sc, deterministic(sc.controller), sc.defender.t_int);
  ASSERT_TRUE(std::isfinite(full.contact_time));
  for (int i = 0; i < 4; ++i) {
    ControllerSettings c = deterministic(sc.controller);
    double* g[4] = {&c.gamma1, &c.gamma2, &c.gamma3, &c.gamma4};
    *g[i] = 0.0;
    const ClosedLoopResult r = run_oracle(sc, c, sc.defender.t_int);
    std::printf("gamma%d = 0: contact %.1f ms, hit %.1f ms\n", i + 1, r.contact_time * 1e3,
                r.hit_time * 1e3);
    EXPECT_TRUE(std::isfinite(r.hit_time)) << "gamma" << i + 1 << " = 0 still blocks";
  }
}

}  // namespace
}  // namespace engarde::test
