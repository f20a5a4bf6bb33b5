// The physics referee (docs/referee.md): MuJoCo's world agrees with the DH model, its servos
// track within their torque limits, a blade held across a thrust stops it, a graze does not,
// and the baselines that must lose (blind, random) get what their names promise.
#include "engarde/simulation/physics_world.hpp"

#include <gtest/gtest.h>

#include <mujoco/mujoco.h>

#include <Eigen/Eigenvalues>

#include <cstring>
#include <fstream>
#include <random>

#include "engarde/io/defender_config.hpp"
#include "engarde/simulation/attack_generator.hpp"
#include "engarde/simulation/metrics.hpp"
#include "engarde/simulation/simulator.hpp"

namespace engarde {
namespace {

Scenario example1(std::vector<Override> o = {}) {
  o.insert(o.begin(), {"sim.referee", "\"physics\""});
  return load_scenario("examples/example1.toml", o);
}

TEST(PhysicsWorld, BladesAgreeWithTheDhModelAtRandomPoses) {
  const Scenario s = example1();
  PhysicsWorld w(s);
  std::mt19937_64 rng(18);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const Vec6& qmax = s.scene.defender.model.q_max;
  for (int k = 0; k < 200; ++k) {
    Vec6 qd, qa;
    for (int i = 0; i < kJoints; ++i) qd[i] = qmax[i] * uni(rng), qa[i] = qmax[i] * uni(rng);
    w.set_pose(qd, qa);
    const SwordPoints d = sword_points(s.scene.defender, qd), a = sword_points(s.scene.attacker, qa);
    const BladeSegment md = w.blade(Side::kDefender), ma = w.blade(Side::kAttacker);
    ASSERT_LT((md.base - d.base).norm(), 1e-9) << "pose " << k;
    ASSERT_LT((md.tip - d.tip).norm(), 1e-9) << "pose " << k;
    ASSERT_LT((ma.base - a.base).norm(), 1e-9) << "pose " << k;
    ASSERT_LT((ma.tip - a.tip).norm(), 1e-9) << "pose " << k;
    ASSERT_EQ(w.q(Side::kDefender), qd);
  }
}

TEST(PhysicsWorld, GeneratedModelCarriesTheRobotFilesMassesAndLimits) {
  const Scenario s = example1();
  const std::string xml = PhysicsWorld::mjcf(s);
  EXPECT_NE(xml.find("ctrlrange=\"-11.9 11.9\""), std::string::npos) << xml;
  EXPECT_NE(xml.find("name=\"d_blade\""), std::string::npos);
  EXPECT_NE(xml.find("mass=\"0.5\""), std::string::npos);  // the sword
}

// MuJoCo's model read from a text, or nullptr.
mjModel* compile(const std::string& xml) {
  const std::string path = ::testing::TempDir() + "engarde_model_test.xml";
  {
    std::ofstream f(path);
    f << xml;
  }
  char error[1000] = "";
  mjModel* m = mj_loadXML(path.c_str(), nullptr, error, sizeof error);
  EXPECT_NE(m, nullptr) << error;
  return m;
}

// The model's numbers are written as the shortest text that reads back as the same double:
// the compiled model is the same to the last byte as from the text with every number given
// with 17 significant digits (as the MJCF was written before), and a scenario's name does not
// enter it (the runs of a study share one compiled model and one acceleration bound).
TEST(PhysicsWorld, TheGeneratedModelIsExactAndSharedByTheRunsOfAScene) {
  const Scenario s = example1();
  const std::string xml = PhysicsWorld::mjcf(s);
  const std::string digits17 = PhysicsWorld::mjcf(s, 17);
  ASSERT_NE(digits17, xml) << "some number must be written differently with 17 digits";
  mjModel* a = compile(xml);
  mjModel* b = compile(digits17);
  ASSERT_TRUE(a && b);
  ASSERT_EQ(a->nbuffer, b->nbuffer);
  EXPECT_EQ(std::memcmp(a->buffer, b->buffer, static_cast<size_t>(a->nbuffer)), 0);
  EXPECT_EQ(std::memcmp(&a->opt, &b->opt, sizeof a->opt), 0);
  mj_deleteModel(a);
  mj_deleteModel(b);
  Scenario renamed = s;
  renamed.name = "another run of the same scene";
  EXPECT_EQ(PhysicsWorld::mjcf(renamed), xml);
}

// The defender's servo follows a constant command: not instantly (the arm has inertia and
// finite torques: with the sword, joint 5's 11.9 N m sets the pace, about 100 ms to speed), it
// then makes up the lag (the servo tracks the angles its commands integrate to), and settles
// within 1e-3 rad/s, never above its torque limits.
TEST(PhysicsWorld, ServoTracksAConstantVelocityWithinItsTorqueLimits) {
  Scenario s = example1();
  s.attack.clear();  // the attacker holds its guard
  PhysicsWorld w(s);
  const Vec6 u = (Vec6() << 1.0, -0.8, 1.2, 2.0, -1.5, 3.0).finished();
  const Vec6& tmax = s.scene.defender.model.dynamics.torque_max;
  const Vec6 q0 = w.q(Side::kDefender);
  bool saturated = false;
  for (int k = 0; k < 400; ++k) {
    w.advance(u, 1e-3);
    const Vec6 tau = w.torque(Side::kDefender);
    for (int i = 0; i < kJoints; ++i) {
      ASSERT_LE(std::abs(tau[i]), tmax[i] * (1 + 1e-12)) << "joint " << i + 1 << " step " << k;
      saturated = saturated || std::abs(tau[i]) > tmax[i] * (1 - 1e-9);
    }
    if (k == 0) {
      // After 1 ms no joint is near its commanded speed: torques are finite.
      EXPECT_LT(w.qdot(Side::kDefender).cwiseQuotient(u).maxCoeff(), 0.5);
    }
    if (k >= 330) {
      ASSERT_LT((w.qdot(Side::kDefender) - u).cwiseAbs().maxCoeff(), 1e-3) << "step " << k;
    }
  }
  EXPECT_TRUE(saturated) << "a step in speed this large must use the whole torque of some joint";
  // The joints moved as commanded: the start-up lag has been made up.
  const Vec6 moved = w.q(Side::kDefender) - q0;
  for (int i = 0; i < kJoints; ++i) EXPECT_NEAR(moved[i], u[i] * 0.4, 1e-3) << "joint " << i + 1;
  // The attacker, scripted to stand still, stayed in guard.
  EXPECT_LT((w.q(Side::kAttacker) - s.attacker_q0).cwiseAbs().maxCoeff(), 1e-6);
}

// servo_scale reports the scale the servo then applies: after a fine step from the state it was
// asked in, the joint it names is exactly at its torque limit (the scale is what put it there)
// and none is beyond; at rest with no command nothing is scaled down; once the arm runs at the
// commanded speed it is not scaled down either.
TEST(PhysicsWorld, ServoScaleIsTheOneTheServoApplies) {
  Scenario s = example1();
  s.attack.clear();
  PhysicsWorld w(s, PhysicsWorld::Stepping::kFine);
  const Vec6& tmax = s.scene.defender.model.dynamics.torque_max;
  const ServoScale still = w.servo_scale(Side::kDefender);
  EXPECT_EQ(still.scale, 1.0);
  EXPECT_EQ(still.joint, -1);
  const Vec6 u = (Vec6() << 1.0, -0.8, 1.2, 2.0, -1.5, 3.0).finished();
  const double h = s.sim.physics_dt;
  int scaled = 0;
  for (int k = 0; 2 * k * h < 0.5; ++k) {
    w.advance(u, h);  // one MuJoCo step, with the command of the scale asked below
    const ServoScale sc = w.servo_scale(Side::kDefender);
    ASSERT_GE(sc.scale, 0.0);
    ASSERT_LE(sc.scale, 1.0);
    w.advance(u, h);
    const Vec6 tau = w.torque(Side::kDefender);
    if (sc.joint >= 0) {
      ++scaled;
      ASSERT_LT(sc.scale, 1.0);
      EXPECT_NEAR(std::abs(tau[sc.joint]), tmax[sc.joint], 1e-9 * tmax[sc.joint]) << "step " << k;
    }
  }
  EXPECT_GT(scaled, 10);  // the start-up asks more than the torques give
  const ServoScale settled = w.servo_scale(Side::kDefender);
  EXPECT_EQ(settled.joint, -1);
  EXPECT_EQ(settled.scale, 1.0);
}

// The arm's inertia and bias torques (what controller.torque_rows plans with) are MuJoCo's
// dynamics at the current state: over one fine (Euler) step without contact, the torque the
// servo applied is M(q) (qdot' - qdot) / h + bias(q, qdot), with M and bias from the state
// before the step. Also symmetric and positive definite.
TEST(PhysicsWorld, InertiaGivesTheTorqueOfEachStep) {
  Scenario s = example1();
  s.attack.clear();
  PhysicsWorld w(s, PhysicsWorld::Stepping::kFine);
  const Vec6 u = (Vec6() << 1.0, -0.8, 1.2, 2.0, -1.5, 3.0).finished();
  const double h = s.sim.physics_dt;
  double worst = 0.0;
  for (int k = 0; k < 60; ++k) {
    const ArmInertia in = w.inertia(Side::kDefender);
    ASSERT_TRUE(in.known);
    EXPECT_LT((in.mass - in.mass.transpose()).cwiseAbs().maxCoeff(), 1e-12);
    EXPECT_GT(Eigen::SelfAdjointEigenSolver<Mat6>(in.mass).eigenvalues().minCoeff(), 0.0);
    const Vec6 v0 = w.qdot(Side::kDefender);
    w.advance(u, h);
    const Vec6 tau = w.torque(Side::kDefender);
    const Vec6 predicted = in.mass * (w.qdot(Side::kDefender) - v0) / h + in.bias;
    worst = std::max(worst, (predicted - tau).cwiseAbs().maxCoeff());
    if (k == 0) {
      EXPECT_GT(tau.cwiseAbs().maxCoeff(), 1.0);  // the servo works from the start
    }
  }
  std::printf("largest torque error of M dqdot/h + bias over 60 steps: %.3g N m\n", worst);
  EXPECT_LT(worst, 1e-6);
}

// The attacker's servo lags its script at the start (inertia, torque limits) and then pulls
// back onto it: Example 1's attack at half speed (at full speed joint 3 runs at its speed limit
// and cannot make up the lag).
TEST(PhysicsWorld, AttackerPullsBackOntoItsScript) {
  Scenario s = example1();
  for (AttackSegment& a : s.attack) a.qdot *= 0.5;
  PhysicsWorld w(s);
  double worst = 0;
  for (int k = 0; k < 200; ++k) {
    w.advance(Vec6::Zero(), 1e-3);
    const double e = (w.q(Side::kAttacker) - s.attacker_q(w.time())).cwiseAbs().maxCoeff();
    if (k < 60) worst = std::max(worst, e);
  }
  EXPECT_GT(worst, 1.0 * kDegToRad);  // it could not follow a step in speed
  EXPECT_LT((w.q(Side::kAttacker) - s.attacker_q(w.time())).cwiseAbs().maxCoeff(), 0.1 * kDegToRad);
}

// Where the blades meet in the two tests below: the attacker's foible (85 % of its blade from
// the guard) on the defender's forte (25 %), the parry a fencer makes for leverage.
constexpr double kAttackerPoint = 0.85, kDefenderPoint = 0.25;

// A defender pose whose blade crosses the attacker's undisturbed path: the point at fraction f
// of the defender's blade sits where the attacker's blade (at kAttackerPoint of its length) is at time
// tc of the physical attack against a still defender, and the blade points along the normal of
// the surface the attacker's blade sweeps there. Damped Gauss-Newton from Theta_0 (steps at most
// 0.2 rad); false if it does not converge within the joint limits.
bool blade_across_the_path(const Scenario& s, double tc, double f, Vec6* q_out) {
  PhysicsWorld w(s);
  const double dt = 1e-3;
  for (int k = 0; k < std::lround(tc / dt); ++k) w.advance(Vec6::Zero(), dt);
  const BladeSegment a = w.blade(Side::kAttacker);
  w.advance(Vec6::Zero(), dt);
  const BladeSegment a2 = w.blade(Side::kAttacker);
  const Vec3 X = a.base + kAttackerPoint * (a.tip - a.base);
  const Vec3 v = (a2.base + kAttackerPoint * (a2.tip - a2.base) - X) / dt;
  const Vec3 b = (a.tip - a.base).normalized();
  const double L = s.scene.defender.model.sword_length;
  for (double sign : {1.0, -1.0}) {
    const Vec3 n = sign * b.cross(v).normalized();
    Vec6 q = s.defender_q0;
    for (int it = 0; it < 500; ++it) {
      const SwordPoints d = sword_points(s.scene.defender, q);
      Eigen::Matrix<double, 6, 1> r;
      r.head<3>() = d.base + f * (d.tip - d.base) - X;
      r.tail<3>() = (d.tip - d.base) - L * n;
      if (r.norm() < 1e-10) {
        if (!within_joint_limits(s.scene.defender.model, q)) break;
        *q_out = q;
        return true;
      }
      Eigen::Matrix<double, 6, 6> J;
      J.topRows<3>() = d.d_base + f * (d.d_tip - d.d_base);
      J.bottomRows<3>() = d.d_tip - d.d_base;
      const Eigen::Matrix<double, 6, 6> A =
          J.transpose() * J + 1e-3 * Eigen::Matrix<double, 6, 6>::Identity();
      Vec6 dq = A.ldlt().solve(J.transpose() * r);
      if (dq.norm() > 0.2) dq *= 0.2 / dq.norm();
      q -= dq;
    }
  }
  return false;
}

// The attack of Example 1 against a still defender whose blade is placed in its way, its
// fraction f at the attacker's path; overlap > 0: instead only its tip, reaching `overlap` (m)
// into the attacker's blade's capsule.
Scenario held_in_the_path(double f, double overlap = 0.0) {
  Scenario s = example1({{"defender.mode", "\"static\""}});
  if (overlap > 0) f = 1.0 + (2.0 * s.sim.blade_radius - overlap) / s.scene.defender.model.sword_length;
  const auto hit = undefended_hit_time(s);
  EXPECT_TRUE(hit) << "Example 1 must hit a still defender under the physics referee";
  Vec6 q = s.defender_q0;
  EXPECT_TRUE(blade_across_the_path(s, 0.6 * hit.value_or(0.2), f, &q));
  s.defender_q0 = q;
  // The blades are apart at the start.
  EXPECT_GT(segment_distance(PhysicsWorld(s).blade(Side::kDefender), PhysicsWorld(s).blade(Side::kAttacker)),
            3.0 * s.sim.blade_radius);
  return s;
}

TEST(PhysicsReferee, ABladeHeldInThePathStopsTheThrust) {
  const Scenario s = held_in_the_path(kDefenderPoint);
  const RunResult r = simulate(s);
  const RunMetrics m = compute_metrics(r);

  EXPECT_EQ(r.outcome, Outcome::kBlocked);
  EXPECT_FALSE(r.hit_time);
  ASSERT_TRUE(r.contact_time);
  EXPECT_GE(r.contacts, 1);
  EXPECT_GT(r.max_contact_force, 1.0);  // N: a real push, not a touch
  EXPECT_NEAR(r.end_time, s.sim.end, s.sim.dt);  // the run went on after the blades met
  // ... and the attacker's blade never came near a target.
  for (const TrajectoryRow& row : r.trajectory)
    for (const Vec3& target : s.scene.targets)
      ASSERT_GT(point_segment_distance(target, {row.base, row.tip}), s.sim.hit_radius) << row.t;
}

// Where the blades met (RunResult::first_touch, last_touch): the blade held with its point
// kDefenderPoint in the attacker's path at kAttackerPoint of the attacker's blade is touched
// there, under both referees, and only at times the blades touched.
TEST(PhysicsReferee, SaysWhereAlongEachBladeTheBladesMet) {
  Scenario s = held_in_the_path(kDefenderPoint);
  const double L = s.scene.defender.model.sword_length;
  for (Referee referee : {Referee::kPhysics, Referee::kTouch}) {
    s.sim.referee = referee;
    const char* name = referee == Referee::kTouch ? "touch" : "physics";
    const RunResult r = simulate(s);
    ASSERT_TRUE(r.first_touch && r.last_touch && r.contact_time) << name;
    EXPECT_DOUBLE_EQ(r.first_touch->time, *r.contact_time);
    // The attacker's blade reaches the held blade a little before its point kAttackerPoint
    // gets there (the capsules' radii, the blade's motion): within 40 mm along either blade
    // under physics, where the pose was found (blade_across_the_path); the touch referee's
    // attacker is exactly on its script, ahead of the servo-driven one: 60 mm (measured 51).
    const double tol = referee == Referee::kTouch ? 0.06 : 0.04;
    EXPECT_NEAR(r.first_touch->defender, kDefenderPoint * L, tol) << name;
    EXPECT_NEAR(r.first_touch->attacker, kAttackerPoint * L, tol) << name;
    EXPECT_GE(r.last_touch->time, r.first_touch->time);
    EXPECT_LE(r.last_touch->time, r.end_time);
    if (referee == Referee::kTouch) {
      EXPECT_DOUBLE_EQ(r.last_touch->time, r.first_touch->time);
    }
  }
  // A still defender far from the attack: no touch, nothing to say.
  Scenario apart = example1({{"defender.mode", "\"static\""}});
  const RunResult r = simulate(apart);
  EXPECT_FALSE(r.contact_time);
  EXPECT_FALSE(r.first_touch);
  EXPECT_FALSE(r.last_touch);
}

// The same blade pulled back so that only its tip reaches 2 mm into the attacker's path: the
// touch referee calls that blocked, the physics referee sees the attack go on and hit.
TEST(PhysicsReferee, ABladeThatOnlyGrazesDoesNotStopIt) {
  Scenario s = held_in_the_path(1.0, 2e-3);
  const RunResult r = simulate(s);
  EXPECT_EQ(r.outcome, Outcome::kHit);
  EXPECT_TRUE(r.contact_time) << "the blades must have touched (a graze)";
  // ... with the defender's point, the last millimetres of its blade.
  ASSERT_TRUE(r.first_touch);
  EXPECT_GT(r.first_touch->defender, s.scene.defender.model.sword_length - 5e-3);
  s.sim.referee = Referee::kTouch;
  EXPECT_EQ(simulate(s).outcome, Outcome::kBlocked) << "the paper's rule counts the graze";
}

// Adaptive stepping (docs/referee.md, "Stepping"): far from contact and targets a step is one
// MuJoCo step of sim.dt, near them the fine steps. Against a blade held in the path and a
// still guard, under a defender that moves, the adaptive world sees the same touches and hits
// as the fine one, within 0.5 ms (measured 0.3 ms: the coarse steps' integration error moves
// the arms), with the blades' ends within 1.5 mm of the fine world's before contact (measured
// 0.92 mm in 140 ms); and it does take coarse steps.
TEST(PhysicsWorld, AdaptiveSteppingSeesWhatTheFineStepsSee) {
  struct Case {
    Scenario s;
    Vec6 ud;
  };
  const Scenario guard = example1();
  Vec6 moving;
  moving << 0.5, -0.8, 0.6, 0.0, 1.0, 0.0;  // rad/s: the defender sweeps its blade
  const Case cases[] = {{held_in_the_path(kDefenderPoint), Vec6::Zero()},
                        {held_in_the_path(1.0, 2e-3), Vec6::Zero()},
                        {guard, Vec6::Zero()},
                        {guard, moving}};
  for (const Case& c : cases) {
    PhysicsWorld fine(c.s, PhysicsWorld::Stepping::kFine), adaptive(c.s);
    std::optional<double> contact[2], hit[2];
    double worst = 0.0;
    const double dt = c.s.sim.dt;
    for (long k = 0; k < std::lround(c.s.sim.end / dt); ++k) {
      const PhysicsStep f = fine.advance(c.ud, dt), a = adaptive.advance(c.ud, dt);
      if (f.contact && !contact[0]) contact[0] = f.contact;
      if (a.contact && !contact[1]) contact[1] = a.contact;
      if (f.hit && !hit[0]) hit[0] = f.hit;
      if (a.hit && !hit[1]) hit[1] = a.hit;
      if (!contact[0] && !contact[1])  // before contact the two worlds integrate the same motion
        for (Side side : {Side::kDefender, Side::kAttacker})
          worst = std::max({worst, (fine.blade(side).tip - adaptive.blade(side).tip).norm(),
                            (fine.blade(side).base - adaptive.blade(side).base).norm()});
      if (f.hit || a.hit) break;
    }
    ASSERT_EQ(contact[0].has_value(), contact[1].has_value());
    if (contact[0]) {
      EXPECT_NEAR(*contact[0], *contact[1], 0.5e-3);
    }
    ASSERT_EQ(hit[0].has_value(), hit[1].has_value());
    if (hit[0] && !contact[0]) {
      EXPECT_NEAR(*hit[0], *hit[1], 0.5e-3);
    }
    EXPECT_LT(worst, 1.5e-3) << "m: the blades' ends, adaptive against fine, before contact";
    EXPECT_GT(adaptive.coarse_steps(), 20);
    EXPECT_LT(adaptive.fine_steps(), fine.fine_steps() / 2);
    EXPECT_EQ(fine.coarse_steps(), 0);
  }
}

// The cases the shortcut tests below run: a parry that stops the thrust, a graze, a moving
// defender and one generated attack of each kind against the defender sweeping its blade.
std::vector<std::pair<Scenario, Vec6>> shortcut_cases() {
  Vec6 moving;
  moving << 0.5, -0.8, 0.6, 0.0, 1.0, 0.0;  // rad/s
  std::vector<std::pair<Scenario, Vec6>> cases = {{held_in_the_path(kDefenderPoint), Vec6::Zero()},
                                                  {held_in_the_path(1.0, 2e-3), Vec6::Zero()},
                                                  {example1(), moving}};
  AttackGeneratorOptions g;
  g.count = 4;
  g.seed = 7;
  g.mix = {0.25, 0.25, 0.25, 0.25};
  for (const GeneratedAttack& a : generate_attack_set(example1(), g)) {
    Scenario s = example1();
    s.attack = a.segments;
    cases.emplace_back(s, moving);
  }
  return cases;
}

// Runs every case in a world with all shortcuts (the default) and one with `off`, and asserts
// the same state to the last bit after every step: the joints' angles, speeds and torques, the
// blades, the events. Returns the contacts and the first world's motion skips.
std::pair<int, long> expect_same_states(const PhysicsWorld::Shortcuts& off) {
  int contacts = 0;
  long motion_skips = 0;
  static const std::vector<std::pair<Scenario, Vec6>> cases = shortcut_cases();  // made once
  for (const auto& [s, ud] : cases) {
    PhysicsWorld on(s), other(s, PhysicsWorld::Stepping::kAdaptive, off);
    const double dt = s.sim.dt;
    for (long k = 0; k < std::lround(s.sim.end / dt); ++k) {
      const PhysicsStep a = on.advance(ud, dt), b = other.advance(ud, dt);
      EXPECT_EQ(a.contact, b.contact) << k;
      EXPECT_EQ(a.hit, b.hit) << k;
      EXPECT_EQ(a.max_contact_force, b.max_contact_force) << k;
      for (Side side : {Side::kDefender, Side::kAttacker}) {
        EXPECT_EQ(on.q(side), other.q(side)) << k;
        EXPECT_EQ(on.qdot(side), other.qdot(side)) << k;
        EXPECT_EQ(on.torque(side), other.torque(side)) << k;
        EXPECT_EQ(on.blade(side).tip, other.blade(side).tip) << k;
        EXPECT_EQ(on.blade(side).base, other.blade(side).base) << k;
      }
      if (::testing::Test::HasFailure()) return {contacts, motion_skips};
      if (a.hit) break;
    }
    contacts += on.contacts();
    motion_skips += on.motion_skips();
    EXPECT_EQ(on.coarse_steps(), other.coarse_steps());
    EXPECT_EQ(on.contacts(), other.contacts());
  }
  return {contacts, motion_skips};
}

// Collision detection is skipped while the blades are apart (PhysicsWorld::stage1): MuJoCo
// finds no contact there anyway, so the state must be the same to the last bit as with it on.
TEST(PhysicsWorld, SkippingCollisionsWhileTheBladesAreApartChangesNothing) {
  PhysicsWorld::Shortcuts off;
  off.contact_skip = false;
  const auto [contacts, motion_skips] = expect_same_states(off);
  EXPECT_GE(contacts, 2) << "the cases must include contacts";
}

// "Apart" decided from the joints' motion since the last kinematics (a bound, no forward
// kinematics) before the DH model's blades: the same states as the DH check alone, and the
// bound decides most MuJoCo steps.
TEST(PhysicsWorld, TheMotionBoundSkipsOnlyWhatTheDhCheckWould) {
  PhysicsWorld::Shortcuts off;
  off.motion_bound = false;
  const auto [contacts, motion_skips] = expect_same_states(off);
  EXPECT_GE(contacts, 2);
  EXPECT_GT(motion_skips, 1000) << "the bound must decide steps, or this test checks nothing";
}

// MuJoCo's passive forces, all zero in this model, not computed: the same states.
TEST(PhysicsWorld, NoPassiveStageChangesNothing) {
  PhysicsWorld::Shortcuts off;
  off.passive_off = false;
  expect_same_states(off);
}

// The lean model (the links' inertials without the link capsules, which never collide): the
// same states as the model with the capsules.
TEST(PhysicsWorld, TheLeanModelChangesNothing) {
  PhysicsWorld::Shortcuts off;
  off.lean_model = false;
  expect_same_states(off);
}

// The next step's first stage computed at the end of a step (instead of mj_kinematics there and
// mj_step1 at the start of the next): the same states.
TEST(PhysicsWorld, TheFirstStageAtTheEndOfAStepChangesNothing) {
  PhysicsWorld::Shortcuts off;
  off.early_stage1 = false;
  expect_same_states(off);
}

TEST(Baselines, BlindDefenderGetsNoFrames) {
  const Scenario s = example1({{"defender.mode", "\"blind\""}, {"controller.solver", "\"sqp\""},
                               {"sim.end_ms", "100"}});
  const RunResult r = simulate(s);
  EXPECT_GT(r.frames, 0);
  EXPECT_EQ(r.frames_dropped, r.frames);
  EXPECT_EQ(r.frames_both_seen, 0);
  ASSERT_FALSE(r.cycles.empty());
  for (const CycleRecord& c : r.cycles) {
    EXPECT_TRUE(c.step.planned);  // the whole defender runs...
    EXPECT_EQ(c.step.estimator.frames_used, 0);  // ...on no frame
    EXPECT_EQ(c.step.estimator.status, EstimatorStatus::kPredicted);
  }
}

std::vector<Vec6> random_commands(const Scenario& s, int cycles) {
  Defender d(defender_config(s));
  std::vector<Vec6> out;
  for (int k = 0; k < cycles; ++k) {
    const double t = k * s.defender.t_int;
    d.step(t, s.defender_q0, {});
    out.push_back(d.command_at(t + 1e-3));
    EXPECT_EQ(d.plan().command_at(t + 1e-3), out.back());
  }
  return out;
}

TEST(Baselines, RandomDefenderIsSeededAndWithinLimits) {
  const Scenario a = example1({{"defender.mode", "\"random\""}});
  const Scenario b = example1({{"defender.mode", "\"random\""}, {"defender.seed", "2"}});
  const Scenario c = example1({{"defender.mode", "\"random\""}, {"camera.seed", "2"}});
  const auto ua = random_commands(a, 30);
  EXPECT_EQ(ua, random_commands(a, 30));  // same seed, same draws
  EXPECT_NE(ua, random_commands(b, 30));  // another defender.seed, other draws
  EXPECT_NE(ua, random_commands(c, 30));  // another attack of a study (camera.seed), other draws
  const Vec6& umax = a.scene.defender.model.qdot_max;
  Vec6 largest = Vec6::Zero();
  for (const Vec6& u : ua) {
    for (int i = 0; i < kJoints; ++i) ASSERT_LE(std::abs(u[i]), umax[i]);
    largest = largest.cwiseMax(u.cwiseAbs().cwiseQuotient(umax));
  }
  // A new draw every cycle, and the draws use the range (the largest is near the limit).
  for (size_t k = 1; k < ua.size(); ++k) EXPECT_NE(ua[k], ua[k - 1]);
  EXPECT_GT(largest.minCoeff(), 0.8);
  // In closed loop: the same scenario gives the same run.
  Scenario shortrun = a;
  shortrun.sim.end = 0.06;
  const RunResult r1 = simulate(shortrun), r2 = simulate(shortrun);
  ASSERT_EQ(r1.trajectory.size(), r2.trajectory.size());
  EXPECT_EQ(r1.trajectory.back().qd, r2.trajectory.back().qd);
  EXPECT_GT((r1.trajectory.back().qd - a.defender_q0).norm(), 1e-3);  // it moved
}

}  // namespace
}  // namespace engarde
