#include "engarde/simulation/physical_limit.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "engarde/simulation/attack_generator.hpp"
#include "engarde/simulation/physics_world.hpp"
#include "engarde/simulation/referee.hpp"
#include "engarde/simulation/simulator.hpp"
#include "engarde/simulation/study.hpp"
#include "study_support.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

BladeSegment blade(const Arm& arm, const Vec6& q) {
  const SwordPoints p = sword_points(arm, q);
  return {p.base, p.tip};
}

// The largest share of the coupled bound's reach that pose q uses `tau` after the reaction, over
// the coordinates of p = M0 (q - q0) whose reach exceeds 1e-6.
double coupled_share(const CoupledBound& c, const Vec6& q0, const Vec6& q, double tau) {
  const Vec6 p = c.m0 * (q - q0);
  double most = 0.0;
  for (int j = 0; j < 6; ++j)
    if (const double R = c.p.displacement(j, tau, c.speed); R > 1e-6) most = std::max(most, std::abs(p[j]) / R);
  return most;
}

// Brute force: the closest the defender's blade comes to `att` over a grid of `n` points per
// joint of the box (joints whose box has no width are not gridded).
double grid_min(const Arm& def, const Vec6& lo, const Vec6& hi, const BladeSegment& att, int n) {
  std::vector<int> free;
  for (int i = 0; i < 5; ++i)
    if (hi[i] - lo[i] > 1e-12) free.push_back(i);
  double best = INFINITY;
  std::vector<int> idx(free.size(), 0);
  while (true) {
    Vec6 q = lo;
    for (size_t k = 0; k < free.size(); ++k) {
      const int i = free[k];
      q[i] = lo[i] + (hi[i] - lo[i]) * idx[k] / (n - 1);
    }
    best = std::min(best, segment_distance(blade(def, q), att));
    size_t k = 0;
    while (k < idx.size() && ++idx[k] == n) idx[k++] = 0;
    if (k == idx.size()) break;
  }
  return best;
}

TEST(PhysicalLimit, ReachableBoxGrowsAfterTheReactionWithinTheJointLimits) {
  const ArmModel& m = test::example1().scene.defender.model;
  const Vec6 q0 = test::example1().defender_q0;
  Vec6 lo, hi;
  reachable_box(m, q0, 0.010, 0.020, &lo, &hi);  // before the reaction: the guard only
  EXPECT_EQ(lo, q0);
  EXPECT_EQ(hi, q0);
  reachable_box(m, q0, 0.050, 0.020, &lo, &hi);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(hi[i], std::min(q0[i] + 0.030 * m.qdot_max[i], m.q_max[i]), 1e-12);
    EXPECT_NEAR(lo[i], std::max(q0[i] - 0.030 * m.qdot_max[i], -m.q_max[i]), 1e-12);
  }
  EXPECT_EQ(lo[5], q0[5]);  // joint 6 only spins the blade
  reachable_box(m, q0, 10.0, 0.0, &lo, &hi);  // long enough: the whole range
  for (int i = 0; i < 5; ++i) EXPECT_EQ(hi[i], m.q_max[i]);
}

TEST(PhysicalLimit, BladeSpeedBoundHoldsAtRandomPoses) {
  // No point of the blade moves faster than the bound, checked against finite differences.
  const Arm& arm = test::example1().scene.defender;
  const Vec6 u = arm.model.qdot_max;
  const double bound = blade_speed_bound(arm.model, u);
  std::mt19937 rng(test::test_seed());
  std::uniform_real_distribution<double> sign(-1.0, 1.0);
  for (int k = 0; k < 200; ++k) {
    const Vec6 q = test::random_q(rng, arm.model);
    Vec6 v;
    for (int i = 0; i < 6; ++i) v[i] = u[i] * (sign(rng) > 0 ? 1 : -1);
    const SwordPoints p = sword_points(arm, q);
    EXPECT_LE((p.d_tip * v).norm(), bound);
    EXPECT_LE((p.d_base * v).norm(), bound);
  }
}

TEST(PhysicalLimit, ClosestReachIsAtLeastAsCloseAsABruteForceGrid) {
  // All five joints free, boxes of a few tens of ms of motion at several instants of Example 1.
  const Scenario& s = test::example1();
  const Arm& def = s.scene.defender;
  for (double t : {0.030, 0.045, 0.060, 0.080}) {
    Vec6 lo, hi;
    reachable_box(def.model, s.defender_q0, t, 0.020, &lo, &hi);
    const BladeSegment att = blade(s.scene.attacker, s.attacker_q(t));
    const ClosestReach c = closest_reach(def, lo, hi, att, nullptr, 6, 1);
    const double brute = grid_min(def, lo, hi, att, 7);
    SCOPED_TRACE("t = " + std::to_string(t));
    EXPECT_LE(c.distance, brute + 1e-9);
    // The pose it names is inside the box and really gives that distance.
    for (int i = 0; i < 6; ++i) {
      EXPECT_GE(c.q[i], lo[i]);
      EXPECT_LE(c.q[i], hi[i]);
    }
    EXPECT_NEAR(segment_distance(blade(def, c.q), att), c.distance, 1e-12);
  }
}

// A small case for brute force over time too: joints 4 and 5 frozen, 1-3 free.
Scenario three_joint_case() {
  Scenario s = test::example1();
  s.scene.defender.model.qdot_max[3] = 0.0;
  s.scene.defender.model.qdot_max[4] = 0.0;
  return s;
}

// The limit of a brute-force case with its 20 ms reaction time, and its undefended hit.
struct SmallCaseLimit {
  std::optional<double> hit;
  PhysicalLimitOptions options;
  PhysicalLimit limit;
};
SmallCaseLimit small_case_limit(const Scenario& s) {
  SmallCaseLimit c;
  c.hit = undefended_hit_time(s);
  c.options.reaction = 0.020;
  if (c.hit) c.limit = physical_limit(s, c.hit, c.options);
  return c;
}

TEST(PhysicalLimit, EarliestBlockAgreesWithBruteForceOverTimeAndPoses) {
  const Scenario s = three_joint_case();
  const Arm& def = s.scene.defender;
  const auto [hit, o, lim] = small_case_limit(s);
  ASSERT_TRUE(hit.has_value());
  const double r = o.reaction, thr = 2 * s.sim.blade_radius;
  ASSERT_TRUE(lim.blockable);
  ASSERT_TRUE(lim.earliest_block.has_value());
  // The witness: reachable at its time, blades within 2 r, just after earliest_block.
  Vec6 lo, hi;
  reachable_box(def.model, s.defender_q0, lim.witness_time, r, &lo, &hi);
  for (int i = 0; i < 6; ++i) {
    EXPECT_GE(lim.witness_q[i], lo[i] - 1e-12);
    EXPECT_LE(lim.witness_q[i], hi[i] + 1e-12);
  }
  EXPECT_LE(segment_distance(blade(def, lim.witness_q), blade(s.scene.attacker, s.attacker_q(lim.witness_time))), thr);
  EXPECT_GE(lim.witness_time, *lim.earliest_block);
  EXPECT_LE(lim.witness_time - *lim.earliest_block, o.tolerance + 1e-12);
  EXPECT_LE(lim.witness_time, *hit);
  // Brute force: every 0.25 ms, a 25^3 grid of the box. The first time it finds a block must
  // not come before the solver's lower bound, and should come soon after it (grid spacing).
  double t_brute = NAN;
  for (double t = r; t <= *hit; t += 0.25e-3) {
    reachable_box(def.model, s.defender_q0, t, r, &lo, &hi);
    if (grid_min(def, lo, hi, blade(s.scene.attacker, s.attacker_q(t)), 25) <= thr) {
      t_brute = t;
      break;
    }
  }
  ASSERT_FALSE(std::isnan(t_brute)) << "brute force finds no block";
  std::printf("earliest block: solver %.3f ms (%d evaluations, %d solves, %.1f ms), brute force %.2f ms\n",
              1e3 * *lim.earliest_block, lim.evaluations, lim.local_solves, 1e3 * lim.wall_time, 1e3 * t_brute);
  EXPECT_GE(t_brute, *lim.earliest_block - 1e-9);
  EXPECT_LE(t_brute - *lim.earliest_block, 2e-3);
}

// The same small case with an acceleration limit (the touch referee's arm and the robot file's
// qddot_max_deg_s2): brute force over the box limit_acceleration gives, every 0.25 ms, must not
// block before the solver's bound; the bound comes later than with the velocity limits alone.
TEST(PhysicalLimit, EarliestBlockWithAnAccelerationLimitAgreesWithBruteForce) {
  Scenario s = three_joint_case();
  s.scene.defender.model.qddot_max = Vec6::Constant(150.0);  // rad/s^2: 40 ms to full speed
  const Arm& def = s.scene.defender;
  auto [hit, o, lim] = small_case_limit(s);
  ASSERT_TRUE(hit.has_value());
  const double r = o.reaction, thr = 2 * s.sim.blade_radius;
  ASSERT_EQ(lim.acceleration.qddot.size(), 1u);
  o.acceleration = false;
  const PhysicalLimit fast = physical_limit(s, hit, o);
  ASSERT_TRUE(lim.blockable && fast.blockable);
  EXPECT_GT(*lim.earliest_block, *fast.earliest_block + 1e-3);
  Vec6 lo, hi;
  reachable_box(def.model, s.defender_q0, lim.witness_time, r, &lo, &hi, &lim.acceleration);
  for (int i = 0; i < 6; ++i) {
    EXPECT_GE(lim.witness_q[i], lo[i] - 1e-12);
    EXPECT_LE(lim.witness_q[i], hi[i] + 1e-12);
  }
  double t_brute = NAN;
  for (double t = r; t <= *hit; t += 0.25e-3) {
    reachable_box(def.model, s.defender_q0, t, r, &lo, &hi, &lim.acceleration);
    if (grid_min(def, lo, hi, blade(s.scene.attacker, s.attacker_q(t)), 25) <= thr) {
      t_brute = t;
      break;
    }
  }
  ASSERT_FALSE(std::isnan(t_brute)) << "brute force finds no block";
  std::printf("with 150 rad/s^2: solver %.3f ms (velocity limits only %.3f ms), brute force %.2f ms\n",
              1e3 * *lim.earliest_block, 1e3 * *fast.earliest_block, 1e3 * t_brute);
  EXPECT_GE(t_brute, *lim.earliest_block - 1e-9);
  EXPECT_LE(t_brute - *lim.earliest_block, 2e-3);
}

// The tabulated reach against the closed form of an arm at constant acceleration A up to speed V
// (from rest, the table led by dt / 2): at least it (a bound), and within 0.1 % plus a grid step.
TEST(PhysicalLimit, ReachUnderAnAccelerationLimitIsTheClosedForm) {
  Scenario s = test::example1();
  const ArmModel& m = s.scene.defender.model;
  s.scene.defender.model.qddot_max = Vec6::Constant(40.0);
  PhysicalLimitOptions o;
  const AccelerationBound b = limit_acceleration(s, 0.5, o);
  ASSERT_FALSE(b.reach.empty());
  for (double tau : {0.001, 0.02, 0.1, 0.2, 0.4}) {
    for (int i = 0; i < 5; ++i) {
      const double V = m.qdot_max[i], A = 40.0, t = tau + b.lead;
      const double exact = t <= V / A ? 0.5 * A * t * t : V * t - V * V / (2 * A);
      EXPECT_GE(b.displacement(i, tau, m), exact - 1e-12) << tau;
      EXPECT_LE(b.displacement(i, tau, m), exact * 1.001 + V * 2 * b.step) << tau;
    }
  }
  o.acceleration = false;
  EXPECT_TRUE(limit_acceleration(s, 0.5, o).reach.empty());
}

// Under the physics referee: an arm driven by the hardest commands a defender can send (full
// speed from the reaction on, either way, and seeded random speeds switched every 10 ms) never
// leaves the box the limit assumes, joint by joint, over 300 ms; and the box is not the
// velocity limits' (it is smaller early on, as a real arm's).
TEST(PhysicalLimit, PhysicsArmsStayWithinTheAccelerationLimitedBox) {
  Scenario s = test::example1();
  s.sim.referee = Referee::kPhysics;
  const ArmModel& m = s.scene.defender.model;
  const double r = 0.020, end = 0.300, dt = s.sim.dt;
  PhysicalLimitOptions o;
  o.reaction = r;
  const AccelerationBound b = limit_acceleration(s, end, o);
  ASSERT_FALSE(b.reach.empty());
  EXPECT_GT(b.servo_rate, 0.0);
  EXPECT_LT(b.displacement(0, 0.010, m), 0.75 * m.qdot_max[0] * 0.010);
  const CoupledBound c = limit_coupling(s, end, o);
  ASSERT_TRUE(c.active());
  std::mt19937 rng(test::test_seed());
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  double tightest = 0.0;  // the largest share of the bound a joint used
  double coupled_tightest = 0.0;  // ... of the coupled bound a coordinate of p used
  for (int pattern = 0; pattern < 6; ++pattern) {
    PhysicsWorld w(s);
    Vec6 cmd = Vec6::Zero();
    for (long k = 0; k * dt < end; ++k) {
      const double t = k * dt;
      if (pattern < 2) cmd = (pattern == 0 ? 1.0 : -1.0) * m.qdot_max;
      else if (k % 10 == 0)
        for (int i = 0; i < 6; ++i) cmd[i] = (u(rng) > 0 ? 1.0 : -1.0) * m.qdot_max[i];
      w.advance(t + 1e-9 < r ? Vec6::Zero() : cmd, dt);
      if (w.first_contact()) break;
      const Vec6 q = w.q(Side::kDefender);
      for (int i = 0; i < 5; ++i) {
        const double moved = std::abs(q[i] - s.defender_q0[i]);
        const double bound = b.displacement(i, t + dt - r, m);
        ASSERT_LE(moved, bound + 1e-9) << "joint " << i + 1 << " at " << 1e3 * (t + dt) << " ms, pattern " << pattern;
        if (bound > 1e-3) tightest = std::max(tightest, moved / bound);
      }
      ASSERT_TRUE(c.contains(s.defender_q0, q, t + dt - r))
          << "coupled bound, at " << 1e3 * (t + dt) << " ms, pattern " << pattern;
      coupled_tightest = std::max(coupled_tightest, coupled_share(c, s.defender_q0, q, t + dt - r));
    }
  }
  std::printf("the arms used at most %.1f %% of the coupled bound's reach\n", 100 * coupled_tightest);
  EXPECT_GT(coupled_tightest, 0.3);  // a bound the arms come near, not one far outside them
  std::printf("the arms used at most %.1f %% of the reach the limit allows; J1's reach against the "
              "velocity limits' after 5 / 10 / 20 / 40 ms of moving: %.2f / %.2f / %.2f / %.2f\n",
              100 * tightest, b.displacement(0, 0.005, m) / (m.qdot_max[0] * 0.005),
              b.displacement(0, 0.010, m) / (m.qdot_max[0] * 0.010),
              b.displacement(0, 0.020, m) / (m.qdot_max[0] * 0.020),
              b.displacement(0, 0.040, m) / (m.qdot_max[0] * 0.040));
}

// The touch referee's kinematic arm with a robot file's qddot_max: its speed changes by at most
// qddot_max dt a step, so full-speed commands either way and switched every step keep it inside
// the box the limit assumes (led by dt / 2); the last step uses all of it.
TEST(PhysicalLimit, TouchArmWithAnAccelerationLimitStaysWithinTheBox) {
  Scenario s = test::example1();
  s.scene.defender.model.qddot_max = Vec6::Constant(150.0);
  const ArmModel& m = s.scene.defender.model;
  const double r = 0.020, dt = s.sim.dt;
  PhysicalLimitOptions o;
  o.reaction = r;
  const AccelerationBound b = limit_acceleration(s, 0.2, o);
  ASSERT_FALSE(b.reach.empty());
  for (int pattern = 0; pattern < 3; ++pattern) {
    const auto world = make_referee(s);
    Vec6 prev = Vec6::Zero();
    double used = 0.0;
    for (long k = 0; k * dt < 0.2; ++k) {
      const double t = k * dt;
      Vec6 cmd = m.qdot_max * (pattern == 1 ? -1.0 : 1.0);
      if (pattern == 2 && k % 2) cmd = -cmd;
      world->advance(t + 1e-9 < r ? Vec6::Zero() : cmd, t, dt);
      const Vec6 q = world->defender_q(), v = world->defender_qdot();
      for (int i = 0; i < 5; ++i) {
        ASSERT_LE(std::abs(v[i] - prev[i]), 150.0 * dt + 1e-9) << "joint " << i + 1 << " step " << k;
        const double bound = b.displacement(i, t + dt - r, m);
        ASSERT_LE(std::abs(q[i] - s.defender_q0[i]), bound + 1e-12) << "joint " << i + 1 << " step " << k;
        if (bound > 1e-3) used = std::max(used, std::abs(q[i] - s.defender_q0[i]) / bound);
      }
      prev = v;
    }
    if (pattern < 2) {
      EXPECT_GT(used, 0.99);  // full speed one way: the bound is tight
    }
  }
}

TEST(PhysicalLimit, NotBlockableWhenTheReactionComesAfterTheHit) {
  const Scenario& s = test::example1();
  const auto hit = undefended_hit_time(s);
  ASSERT_TRUE(hit.has_value());
  PhysicalLimitOptions o;
  o.reaction = *hit + 1e-3;
  const PhysicalLimit lim = physical_limit(s, hit, o);
  EXPECT_FALSE(lim.blockable);
  EXPECT_FALSE(lim.earliest_block.has_value());
}

TEST(PhysicalLimit, LaterReactionNeverBlocksEarlier) {
  const Scenario& s = test::example1();
  const auto hit = undefended_hit_time(s);
  double previous = 0.0;
  for (double r : {0.0, 0.010, 0.020, 0.040}) {
    PhysicalLimitOptions o;
    o.reaction = r;
    const PhysicalLimit lim = physical_limit(s, hit, o);
    if (!lim.blockable) break;
    EXPECT_GE(*lim.earliest_block, previous - o.tolerance) << "reaction " << r;
    EXPECT_GE(*lim.earliest_block, r);
    previous = *lim.earliest_block;
  }
}

TEST(PhysicalLimit, DeterministicForAScenario) {
  const Scenario& s = test::example1();
  const auto hit = undefended_hit_time(s);
  PhysicalLimitOptions o;
  o.reaction = default_reaction_time(s);
  const PhysicalLimit a = physical_limit(s, hit, o), b = physical_limit(s, hit, o);
  EXPECT_EQ(a.blockable, b.blockable);
  EXPECT_EQ(a.earliest_block, b.earliest_block);
  EXPECT_EQ(a.witness_q, b.witness_q);
}

// sim.reaction_ms: unset, one frame period plus one T_int; set, the key (Example 1 sets 0, the
// paper's timing); the simulator reports the one it held the defender to.
TEST(PhysicalLimit, ReactionTimeIsTheKeyOrOneFramePlusOneCycle) {
  Scenario s = test::example1();
  ASSERT_TRUE(s.sim.reaction.has_value());
  EXPECT_EQ(default_reaction_time(s), 0.0);
  s.sim.reaction.reset();
  EXPECT_DOUBLE_EQ(default_reaction_time(s), s.camera.frame_period + s.defender.t_int);
  s.sim.reaction = 0.035;
  EXPECT_EQ(default_reaction_time(s), 0.035);
}

// One generated attack of each kind, 1 px noise, the real-time SQP (one QP per cycle, the
// product's default controller; the converged SQP made these runs 10x dearer under the
// sanitizers), with the default reaction.
std::vector<Scenario> one_attack_of_each_kind(Referee referee) {
  AttackGeneratorOptions g;
  g.count = 4;
  g.seed = 41;
  g.mix = {0.25, 0.25, 0.25, 0.25};
  Scenario base = test::example1();
  base.sim.referee = referee;
  std::vector<Scenario> out;
  for (const GeneratedAttack& a : generate_attack_set(base, g)) {
    Scenario s = base;
    s.attack = a.segments;
    s.sim.end = 0.32;
    s.sim.reaction.reset();  // one frame period plus one T_int: 20 ms
    s.camera.noise_px = 1.0;
    s.controller.solver = RhcSolver::kSqp;
    s.controller.sqp_iterations = 1;
    s.controller.sqp_cold_retry = false;
    out.push_back(s);
  }
  return out;
}

constexpr DefenderMode kAllModes[] = {DefenderMode::kRhc, DefenderMode::kOracle, DefenderMode::kBlind,
                                      DefenderMode::kRandom, DefenderMode::kStatic};

// No defender of any mode moves before sim.reaction_ms: every command before it is zero, and
// the arm is still at Theta_0 (under physics the servo holds it there, under touch it does
// not move); the moving modes do move after it.
TEST(PhysicalLimit, NoDefenderMovesBeforeTheReactionTime) {
  for (Referee referee : {Referee::kTouch, Referee::kPhysics}) {
    Scenario s = one_attack_of_each_kind(referee)[0];
    s.sim.end = 0.06;
    const double tr = default_reaction_time(s);
    ASSERT_NEAR(tr, 0.020, 1e-12);
    for (DefenderMode mode : kAllModes) {
      s.defender.mode = mode;
      SimOptions so;
      so.replay_undefended = false;
      so.physical_limit = false;
      const RunResult r = simulate(s, so);
      EXPECT_DOUBLE_EQ(r.reaction, tr);
      double moved_after = 0.0;
      for (const TrajectoryRow& row : r.trajectory) {
        if (row.t + 1e-9 < tr) {
          EXPECT_EQ(row.ud, Vec6::Zero()) << to_string(mode) << " at " << row.t * 1e3 << " ms";
          EXPECT_LE((row.qd - s.defender_q0).cwiseAbs().maxCoeff(), 1e-9)
              << to_string(mode) << " at " << row.t * 1e3 << " ms";
        } else {
          moved_after = std::max(moved_after, row.ud.cwiseAbs().maxCoeff());
        }
      }
      if (mode == DefenderMode::kStatic)
        EXPECT_EQ(moved_after, 0.0);
      else
        EXPECT_GT(moved_after, 0.0) << to_string(mode) << ": never moved";
    }
  }
}

// The attack the limit assumes is where the referee moves it before any contact: under touch its
// script; under physics the undefended replay's, which every closed loop reproduces up to its
// first contact (the defender cannot reach the attacker before the blades meet), and which is not
// the script (the attacker's servo lags it).
TEST(PhysicalLimit, TheAttackerPathIsTheRefereesBeforeAnyContact) {
  const std::vector<Scenario> touch = one_attack_of_each_kind(Referee::kTouch);
  const AttackerPath scripted = attacker_path(touch[0], 0.2);
  EXPECT_TRUE(scripted.q.empty());
  EXPECT_EQ(scripted.at(touch[0], 0.1), touch[0].attacker_q(0.1));
  double lag = 0.0, worst = 0.0;
  int rows = 0;
  for (Scenario s : one_attack_of_each_kind(Referee::kPhysics)) {
    const AttackerPath path = attacker_path(s, s.sim.end);
    ASSERT_FALSE(path.q.empty());
    EXPECT_DOUBLE_EQ(path.dt, s.sim.dt);
    for (DefenderMode mode : {DefenderMode::kRhc, DefenderMode::kBlind, DefenderMode::kRandom}) {
      s.defender.mode = mode;
      SimOptions so;
      so.physical_limit = false;
      const RunResult r = simulate(s, so);
      for (const TrajectoryRow& row : r.trajectory) {
        if (r.contact_time && row.t >= *r.contact_time) break;
        ++rows;
        // Equal up to the adaptive steps' integration error (the step sizes follow both arms).
        const double off = (row.qa - path.at(s, row.t)).cwiseAbs().maxCoeff();
        ASSERT_LE(off, 1e-3) << to_string(mode) << " at " << row.t * 1e3 << " ms";
        worst = std::max(worst, off);
        lag = std::max(lag, (row.qa - s.attacker_q(row.t)).cwiseAbs().maxCoeff());
        for (int j = 0; j < 6; ++j) EXPECT_LE(std::abs(row.ua[j]), 1.001 * path.speed[j] + 1e-6);
      }
    }
  }
  std::printf("%d steps; the attacker lags its script by up to %.3f rad, and is within %.1e rad of "
              "the replay\n", rows, lag, worst);
  EXPECT_GT(rows, 500);
  EXPECT_GT(lag, 0.01);  // the script alone would put the attack elsewhere
}

// The coupled bound holds every pose the closed loop gives: for one attack of each kind and
// every defender mode under the physics referee, the defender's joint angles up to the first
// contact (a contact force is outside the bound's premise) stay within it at every step.
TEST(PhysicalLimit, SimulatedDefendersStayWithinTheCoupledBound) {
  int rows = 0;
  double tightest = 0.0;
  for (Scenario s : one_attack_of_each_kind(Referee::kPhysics)) {
    for (DefenderMode mode : kAllModes) {
      s.defender.mode = mode;
      SimOptions so;
      so.physical_limit = false;
      const RunResult r = simulate(s, so);
      PhysicalLimitOptions o;
      o.reaction = r.reaction;
      const CoupledBound c = limit_coupling(s, s.sim.end, o);
      ASSERT_TRUE(c.active());
      for (const TrajectoryRow& row : r.trajectory) {
        if (r.contact_time && row.t >= *r.contact_time) break;
        ++rows;
        ASSERT_TRUE(c.contains(s.defender_q0, row.qd, row.t - r.reaction))
            << to_string(mode) << " at " << row.t * 1e3 << " ms";
        tightest = std::max(tightest, coupled_share(c, s.defender_q0, row.qd, row.t - r.reaction));
      }
    }
  }
  std::printf("%d steps, the closed loops used at most %.1f %% of the coupled bound\n", rows,
              100 * tightest);
  EXPECT_GT(rows, 1000);
}

// The bound must hold: with the reaction time the simulator enforces, no defender of any mode
// meets the blade before its run's limit, under either referee.
TEST(PhysicalLimit, NoSimulatedDefenderMeetsTheBladeBeforeTheLimit) {
  int contacts = 0;
  double margin = INFINITY;
  for (Referee referee : {Referee::kTouch, Referee::kPhysics}) {
    for (Scenario s : one_attack_of_each_kind(referee)) {
      for (DefenderMode mode : kAllModes) {
        s.defender.mode = mode;
        SimOptions so;
        so.record_trajectory = false;
        const RunResult r = simulate(s, so);
        ASSERT_TRUE(r.limit.has_value());
        EXPECT_DOUBLE_EQ(r.limit_reaction, default_reaction_time(s));
        if (!r.contact_time) continue;
        ++contacts;
        ASSERT_TRUE(r.limit->blockable) << to_string(mode);
        EXPECT_GE(*r.contact_time, *r.limit->earliest_block)
            << to_string(mode) << (referee == Referee::kTouch ? " touch" : " physics");
        margin = std::min(margin, *r.contact_time - *r.limit->earliest_block);
      }
    }
  }
  std::printf("%d contacts, the earliest %.1f ms after its limit\n", contacts, margin * 1e3);
  EXPECT_GT(contacts, 5);  // the check ran on contacts
}

// The same over a whole study as `engarde study` runs it (two workers): a small generated study
// of every mode (the real-time SQP) under the physics referee with the default reaction time; for every run the
// first contact comes no earlier than that run's limit.earliest_block_ms.
// A small generated study of every mode (the real-time SQP) under the physics referee with the
// default reaction time.
StudySpec limit_study() {
  std::vector<std::pair<std::string, std::vector<std::string>>> variants;
  for (DefenderMode mode : kAllModes)
    variants.push_back({to_string(mode), {std::string("defender.mode=\"") + to_string(mode) + "\""}});
  return test::study_from_text(R"(name = "limit"
scenario = "example1.toml"
set = ["camera.noise_px=1", "sim.referee=\"physics\"", "controller.solver=\"sqp\"",
       "controller.sqp_iterations=1", "controller.sqp_retry=\"none\"", "sim.hit_radius_mm=50",
       "sim.reaction_ms=20"]
)" + test::generated_attacks_table(6) + test::variant_tables(variants));
}

TEST(PhysicalLimit, NoRunOfAStudyMeetsTheBladeBeforeItsLimit) {
  const StudySpec spec = limit_study();
  const std::vector<StudyRun> runs = expand_study(spec);
  ASSERT_EQ(runs.size(), 30u);
  StudyOptions opt;
  opt.jobs = 2;
  const StudyOutcome out = run_study(runs, opt);
  ASSERT_EQ(out.records.size(), runs.size());
  int contacts = 0;
  double margin = INFINITY;
  for (const RunRecord& rec : out.records) {
    const RunMetrics& m = rec.metrics;
    const std::string who = spec.variants[rec.variant].name + "/attack" + std::to_string(rec.attack);
    ASSERT_TRUE(rec.error.empty()) << who << ": " << rec.error;
    ASSERT_TRUE(m.limit_computed) << who;
    EXPECT_EQ(m.limit_reaction_ms, 20.0) << who;
    if (!m.contact_time_ms) continue;
    ++contacts;
    ASSERT_TRUE(m.limit_blockable) << who;
    EXPECT_GE(*m.contact_time_ms, *m.limit_earliest_block_ms) << who;
    margin = std::min(margin, *m.contact_time_ms - *m.limit_earliest_block_ms);
  }
  std::printf("%d contacts, the earliest %.1f ms after its limit\n", contacts, margin);
  EXPECT_GE(contacts, 5);
}

}  // namespace
}  // namespace engarde
