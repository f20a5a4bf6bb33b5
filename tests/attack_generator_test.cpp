#include "engarde/simulation/attack_generator.hpp"

#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "engarde/simulation/study.hpp"
#include "engarde/simulation/simulator.hpp"
#include "test_support.hpp"

namespace engarde {
namespace {

AttackGeneratorOptions only(AttackKind k, int count, unsigned seed) {
  AttackGeneratorOptions o;
  o.count = count;
  o.seed = seed;
  o.mix = {0, 0, 0, 0};
  o.mix[static_cast<int>(k)] = 1.0;
  return o;
}

Scenario with_attack(const std::vector<AttackSegment>& a, const Vec6* q0 = nullptr) {
  Scenario s = test::example1();
  if (q0) s.attacker_q0 = *q0;
  s.attack = a;
  s.sim.end = 0.35;
  return s;
}

// What every generated attack must be: a hit on the still defender within the window, every
// speed within speed_fraction of its limit, every joint within its limits up to the hit.
void expect_valid(const std::vector<AttackSegment>& a, const AttackGeneratorOptions& o, double* hit_out,
                  const Vec6* q0 = nullptr) {
  const Scenario s = with_attack(a, q0);
  const ArmModel& m = s.scene.attacker.model;
  const auto hit = undefended_hit_time(s);
  ASSERT_TRUE(hit.has_value());
  EXPECT_GE(*hit, o.hit_min);
  EXPECT_LE(*hit, o.hit_max);
  for (const AttackSegment& seg : a)
    for (int i = 0; i < kJoints; ++i) EXPECT_LE(std::abs(seg.qdot[i]), o.speed_fraction * m.qdot_max[i] + 1e-12);
  for (double t = 0; t <= *hit; t += 1e-3) EXPECT_TRUE(within_joint_limits(m, s.attacker_q(t))) << t;
  *hit_out = *hit;
}

// An attack of a generated set with its undefended hit time, s.
struct ValidAttack {
  GeneratedAttack attack;
  double hit = 0;
};

// generate_attack_set(example1, o) with every attack of the set checked by expect_valid.
std::vector<ValidAttack> valid_attacks(const AttackGeneratorOptions& o) {
  std::vector<ValidAttack> out;
  for (const GeneratedAttack& a : generate_attack_set(test::example1(), o)) {
    out.push_back({a});
    expect_valid(a.segments, o, &out.back().hit, &a.q0);
  }
  return out;
}

TEST(AttackGenerator, KindCountsFollowTheMix) {
  EXPECT_EQ(kind_counts(10, {0.4, 0.2, 0.2, 0.2}), (std::array<int, 4>{4, 2, 2, 2}));
  EXPECT_EQ(kind_counts(7, {0.25, 0.25, 0.25, 0.25}), (std::array<int, 4>{2, 2, 2, 1}));
  EXPECT_EQ(kind_counts(5, {1, 0, 0, 0}), (std::array<int, 4>{5, 0, 0, 0}));
  const auto set = generate_attack_set(test::example1(), [] {
    AttackGeneratorOptions o;
    o.count = 8;
    o.seed = 5;
    o.mix = {0.25, 0.25, 0.25, 0.25};
    return o;
  }());
  std::array<int, 4> seen{};
  for (const GeneratedAttack& a : set) ++seen[static_cast<int>(a.kind)];
  EXPECT_EQ(seen, (std::array<int, 4>{2, 2, 2, 2}));
}

TEST(AttackGenerator, FeintsTurnPartWayToTheTarget) {
  const auto o = only(AttackKind::kFeint, 4, 21);
  for (const auto& [a, hit] : valid_attacks(o)) {
    EXPECT_EQ(a.kind, AttackKind::kFeint);
    ASSERT_EQ(a.segments.size(), 2u);
    const double turn = a.segments[1].from;
    EXPECT_GT(turn, 0.0);
    EXPECT_LT(turn, hit);  // the turn comes inside the attack
    // The tip really changes direction there, by at least 20 degrees.
    const Scenario s = with_attack(a.segments);
    const SwordPoints p = sword_points(s.scene.attacker, s.attacker_q(turn));
    const Vec3 v1 = p.d_tip * a.segments[0].qdot, v2 = p.d_tip * a.segments[1].qdot;
    EXPECT_GE(std::acos(std::clamp(v1.normalized().dot(v2.normalized()), -1.0, 1.0)) * kRadToDeg, 20.0);
  }
}

TEST(AttackGenerator, AcceleratingThrustsSpeedUpSegmentBySegment) {
  const auto o = only(AttackKind::kAccelerating, 4, 22);
  for (const auto& [a, hit] : valid_attacks(o)) {
    ASSERT_GE(a.segments.size(), 3u);
    for (size_t k = 1; k < a.segments.size(); ++k) {
      EXPECT_GT(a.segments[k].from, a.segments[k - 1].from);
      EXPECT_GE(a.segments[k].qdot.norm(), 1.5 * a.segments[k - 1].qdot.norm() - 1e-12);
      // One direction in joint space: only the speed changes.
      EXPECT_NEAR(a.segments[k].qdot.normalized().dot(a.segments[0].qdot.normalized()), 1.0, 1e-12);
    }
    EXPECT_GT(hit, a.segments.back().from);  // still speeding up when it hits
    // Outside the constant-velocity model: the fastest segment is several times the slowest.
    EXPECT_GT(a.segments.back().qdot.norm(), 2.0 * a.segments.front().qdot.norm());
  }
}

TEST(AttackGenerator, DisengagesKeepClearOfTheStillGuard) {
  auto o = only(AttackKind::kDisengage, 4, 23);
  o.guard_clearance = 0.08;
  const Scenario& base = test::example1();
  const SwordPoints g = sword_points(base.scene.defender, base.defender_q0);
  for (const auto& [a, hit] : valid_attacks(o)) {
    const Scenario s = with_attack(a.segments);
    double closest = INFINITY;
    for (double t = 0; t <= hit; t += 0.25e-3) {
      const SwordPoints p = sword_points(s.scene.attacker, s.attacker_q(t));
      closest = std::min(closest, segment_distance({p.base, p.tip}, {g.base, g.tip}));
    }
    EXPECT_GE(closest, o.guard_clearance);
  }
  // A direct thrust comes much nearer the guard (Example 1's passes it at about 53 mm).
  Scenario direct = test::example1();
  EXPECT_FALSE(clears_guard(direct, *undefended_hit_time(direct), o.guard_clearance));
}

TEST(AttackGenerator, DirectAttacksAreOneConstantVelocity) {
  const auto o = only(AttackKind::kDirect, 3, 24);
  for (const ValidAttack& v : valid_attacks(o)) ASSERT_EQ(v.attack.segments.size(), 1u);
}

TEST(AttackGenerator, SameSeedSameAttacksOfEveryKind) {
  AttackGeneratorOptions o;
  o.count = 8;
  o.seed = 31;
  o.mix = {0.25, 0.25, 0.25, 0.25};
  const auto a = generate_attack_set(test::example1(), o), b = generate_attack_set(test::example1(), o);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].kind, b[i].kind);
    ASSERT_EQ(a[i].segments.size(), b[i].segments.size());
    for (size_t k = 0; k < a[i].segments.size(); ++k) {
      EXPECT_EQ(a[i].segments[k].from, b[i].segments[k].from);
      EXPECT_EQ(a[i].segments[k].qdot, b[i].segments[k].qdot);
    }
  }
  o.seed = 32;
  const auto c = generate_attack_set(test::example1(), o);
  EXPECT_NE(c[0].segments[0].qdot, a[0].segments[0].qdot);
  // The mix does not change the direct-only stream: default options give generate_attacks'.
  AttackGeneratorOptions d;
  d.count = 3;
  d.seed = 31;
  const auto direct = generate_attack_set(test::example1(), d);
  const auto plain = generate_attacks(test::example1(), d);
  for (size_t i = 0; i < direct.size(); ++i) {
    EXPECT_EQ(direct[i].kind, AttackKind::kDirect);
    EXPECT_EQ(direct[i].segments[0].qdot, plain[i][0].qdot);
  }
}

TEST(AttackGenerator, EveryAttackStartsFromItsOwnGuardWithinTheSpread) {
  AttackGeneratorOptions o;
  o.count = 8;
  o.seed = 41;
  o.mix = {0.25, 0.25, 0.25, 0.25};
  o.guard_spread = 10 * kDegToRad;
  const Scenario& base = test::example1();
  const Pose Gd = sword_frame(base.scene.defender, base.defender_q0);
  const auto attacks = valid_attacks(o);  // each hits from its own guard
  ASSERT_EQ(attacks.size(), 8u);
  for (size_t k = 0; k < attacks.size(); ++k) {
    const Vec6& q0 = attacks[k].attack.q0;
    const Vec6 d = q0 - base.attacker_q0;
    EXPECT_GT(d.head<5>().cwiseAbs().maxCoeff(), 0.1 * o.guard_spread) << k;
    EXPECT_LE(d.head<5>().cwiseAbs().maxCoeff(), o.guard_spread + 1e-12) << k;
    EXPECT_EQ(d[5], 0.0);  // joint 6 only spins the blade
    if (k > 0) {
      EXPECT_NE(q0, attacks[k - 1].attack.q0);
    }
    // Fair to judge from: seen at the start, on its side of the blocking plane, not engaged.
    const SwordPixels px = observe_attacker(base.scene, base.defender_q0, q0);
    EXPECT_TRUE(px.base_seen && px.tip_seen) << k;
    const SwordPoints a = sword_points(base.scene.attacker, q0);
    EXPECT_GE(Gd.linear().col(0).dot(a.tip - Gd.translation()), 0.0);
    EXPECT_GE(Gd.linear().col(0).dot(a.base - Gd.translation()), 0.0);
  }
  // The same seed, the same guards; no spread, the scene's guard.
  const auto again = generate_attack_set(base, o);
  for (size_t k = 0; k < attacks.size(); ++k) EXPECT_EQ(again[k].q0, attacks[k].attack.q0);
  o.guard_spread = 0;
  for (const GeneratedAttack& a : generate_attack_set(base, o)) EXPECT_EQ(a.q0, base.attacker_q0);
}

TEST(AttackGenerator, NoAttackComesNearerTheStillGuardThanTheLineClearance) {
  AttackGeneratorOptions o;
  o.count = 8;
  o.seed = 43;
  o.mix = {0.25, 0.25, 0.25, 0.25};
  o.guard_spread = 10 * kDegToRad;  // from the scene's guard alone few accelerating thrusts keep clear
  auto nearest_clear = [&](const AttackGeneratorOptions& opt, double clearance) {
    int clear = 0;
    for (const auto& [a, hit] : valid_attacks(opt)) clear += clears_guard(with_attack(a.segments, &a.q0), hit, clearance);
    return clear;
  };
  // Without the clearance some attacks of this seed pass within 70 mm of the still guard (they
  // go into the closed line); with it none does.
  EXPECT_LT(nearest_clear(o, 0.07), o.count);
  o.line_clearance = 0.07;
  EXPECT_EQ(nearest_clear(o, 0.07), o.count);
}

std::string study_file(const std::string& attacks) {
  const std::string example = std::filesystem::absolute("examples/example1.toml").string();
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("engarde_mix_test_" + std::to_string(::getpid()) + ".toml")).string();
  std::ofstream(path) << "scenario = \"" << example << "\"\n[attacks]\nkind = \"generated\"\ncount = 4\n" << attacks;
  return path;
}

TEST(AttackGenerator, StudyFilesReadTheMixAndRecordTheKindPerRun) {
  const std::string p = study_file("mix = { direct = 0.5, disengage = 0.5 }\nguard_clearance_mm = 70\n");
  const StudySpec spec = load_study(p);
  EXPECT_EQ(spec.generator.mix, (std::array<double, 4>{0.5, 0.0, 0.0, 0.5}));
  EXPECT_DOUBLE_EQ(spec.generator.guard_clearance, 0.070);
  const auto runs = expand_study(spec);
  int disengage = 0;
  for (const StudyRun& r : runs) {
    EXPECT_TRUE(r.attack_kind == "direct" || r.attack_kind == "disengage") << r.attack_kind;
    disengage += r.attack_kind == "disengage";
    EXPECT_EQ(r.attack_kind == "disengage", r.scenario.attack.size() == 2);
  }
  EXPECT_EQ(disengage, 2);
  std::filesystem::remove(p);
  // Each run starts from its attack's guard; the defender's prior stays the scene's guard.
  const std::string q = study_file("guard_spread_deg = 8\nline_clearance_mm = 60\n");
  const StudySpec spread = load_study(q);
  EXPECT_DOUBLE_EQ(spread.generator.guard_spread, 8 * kDegToRad);
  EXPECT_DOUBLE_EQ(spread.generator.line_clearance, 0.060);
  const Scenario base = load_scenario(spread.scenario);
  const auto generated = generate_attack_set(base, spread.generator);
  const auto spread_runs = expand_study(spread);
  ASSERT_EQ(spread_runs.size(), generated.size());
  for (size_t k = 0; k < spread_runs.size(); ++k) {
    EXPECT_EQ(spread_runs[k].scenario.attacker_q0, generated[k].q0);
    EXPECT_NE(spread_runs[k].scenario.attacker_q0, base.attacker_q0);
    EXPECT_EQ(spread_runs[k].scenario.estimator.prior_q, base.estimator.prior_q);
  }
  std::filesystem::remove(q);
}

TEST(AttackGenerator, BadMixesNameTheKey) {
  auto message = [](const std::string& attacks) {
    const std::string p = study_file(attacks);
    std::string what;
    try {
      load_study(p);
    } catch (const ScenarioError& e) {
      what = e.what();
    }
    std::filesystem::remove(p);
    return what;
  };
  EXPECT_NE(message("mix = { direct = 0.5, feint = 0.2 }\n").find("attacks.mix: expected shares"), std::string::npos);
  EXPECT_NE(message("mix = { direct = 0.5, lunge = 0.5 }\n").find("attacks.mix.lunge: unknown key"), std::string::npos);
  EXPECT_NE(message("mix = { direct = -0.5, feint = 1.5 }\n").find("attacks.mix.direct"), std::string::npos);
  EXPECT_NE(message("guard_clearance_mm = -1\n").find("attacks.guard_clearance_mm"), std::string::npos);
  EXPECT_NE(message("line_clearance_mm = -5\n").find("attacks.line_clearance_mm"), std::string::npos);
  EXPECT_NE(message("guard_spread_deg = 90\n").find("attacks.guard_spread_deg"), std::string::npos);
}

}  // namespace
}  // namespace engarde
