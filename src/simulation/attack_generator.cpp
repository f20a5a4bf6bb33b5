#include "engarde/simulation/attack_generator.hpp"

#include <algorithm>
#include <cmath>
#include <optional>
#include <random>

#include "engarde/simulation/physical_limit.hpp"
#include "engarde/simulation/simulator.hpp"

namespace engarde {

std::array<int, kAttackKinds> kind_counts(int count, const std::array<double, kAttackKinds>& mix) {
  double total = 0;
  for (double m : mix) total += std::max(0.0, m);
  std::array<int, kAttackKinds> n{};
  if (total <= 0) return n[0] = count, n;
  std::array<double, kAttackKinds> rest{};
  int given = 0;
  for (int k = 0; k < kAttackKinds; ++k) {
    const double exact = count * std::max(0.0, mix[k]) / total;
    n[k] = static_cast<int>(std::floor(exact));
    rest[k] = exact - n[k];
    given += n[k];
  }
  while (given < count) {  // largest remainder first, the earlier kind on a tie
    const int k = static_cast<int>(std::max_element(rest.begin(), rest.end()) - rest.begin());
    ++n[k];
    rest[k] = -1;
    ++given;
  }
  return n;
}

bool clears_guard(const Scenario& s, double t_end, double clearance) {
  const SwordPoints g = sword_points(s.scene.defender, s.defender_q0);
  const BladeSegment guard{g.base, g.tip};
  Vec6 u = Vec6::Zero();
  for (const AttackSegment& seg : s.attack) u = u.cwiseMax(seg.qdot.cwiseAbs());
  const double bound = blade_speed_bound(s.scene.attacker.model, u) + 1e-6;
  auto gap = [&](double t) {
    const SwordPoints p = sword_points(s.scene.attacker, s.attacker_q(t));
    return segment_distance({p.base, p.tip}, guard);
  };
  return !first_crossing(gap, 0.0, t_end, bound, clearance, 1e-5).has_value();
}

namespace {

using Segments = std::vector<AttackSegment>;

// Damped Gauss-Newton on tip(q_start + u T) = target over joints 1-5: 3 equations, 5 unknowns,
// so the start `u` picks one member of a 2-parameter family. `u` is kept within +-umax.
bool reach(const Arm& arm, const Vec6& q_start, const Vec3& target, double T, const Vec6& umax, Vec6* u) {
  for (int it = 0; it < 30; ++it) {
    const SwordPoints p = sword_points(arm, q_start + *u * T);
    const Vec3 r = p.tip - target;
    if (r.norm() < 2e-3) return true;
    const Eigen::Matrix<double, 3, 5> J = p.d_tip.leftCols<5>() * T;
    const Eigen::Matrix3d A = J * J.transpose() + 1e-6 * Eigen::Matrix3d::Identity();
    u->head<5>() -= J.transpose() * A.ldlt().solve(r);
    *u = u->cwiseMax(-umax).cwiseMin(umax);
  }
  return false;
}

// Joint angles are piecewise linear in time, so the limits hold on [0, t_end] when they hold
// at the segment boundaries and at t_end.
bool within_limits(const Scenario& s, double t_end) {
  const ArmModel& m = s.scene.attacker.model;
  if (!within_joint_limits(m, s.attacker_q(t_end))) return false;
  for (const AttackSegment& seg : s.attack)
    if (seg.from <= t_end && !within_joint_limits(m, s.attacker_q(seg.from))) return false;
  return true;
}

class Generator {
 public:
  Generator(const Scenario& base, const AttackGeneratorOptions& o)
      : base_(base), o_(o), rng_(o.seed), uni_(-1.0, 1.0), time_(o.hit_min, o.hit_max),
        pick_(0, base.scene.targets.size() - 1),
        umax_(o.speed_fraction * base.scene.attacker.model.qdot_max), q0_(base.attacker_q0),
        guard_rng_(o.seed ^ 0x5851f42d4c957f2dULL) {}

  /// The start of the next attempt: the scene's guard, or with guard_spread > 0 a guard drawn
  /// around it (its own stream, so the attacks' draws do not depend on how many guards were
  /// refused).
  const Vec6& q0() const { return q0_; }

  std::optional<Segments> attempt(AttackKind k) {
    if (o_.guard_spread > 0.0 && !draw_guard()) return std::nullopt;
    switch (k) {
      case AttackKind::kDirect: return direct();
      case AttackKind::kFeint: return feint();
      case AttackKind::kAccelerating: return accelerating();
      case AttackKind::kDisengage: return disengage();
    }
    return std::nullopt;
  }

 private:
  const Arm& arm() const { return base_.scene.attacker; }
  Vec6 random_u() {
    Vec6 u = Vec6::Zero();
    for (int i = 0; i < 5; ++i) u[i] = 0.6 * umax_[i] * uni_(rng_);
    return u;
  }
  Vec3 random_unit() {
    Vec3 v(uni_(rng_), uni_(rng_), uni_(rng_));
    return v.norm() > 1e-6 ? Vec3(v.normalized()) : Vec3::UnitZ();
  }
  // The undefended hit of `seg`, when it comes within the window (the still blade not touched).
  std::optional<double> hit_of(const Segments& seg, Scenario* s) const {
    *s = base_;
    s->attacker_q0 = q0_;
    s->attack = seg;
    s->sim.end = std::max(s->sim.end, o_.hit_max + 0.01);
    const auto hit = undefended_hit_time(*s);
    if (!hit || *hit < o_.hit_min || *hit > o_.hit_max) return std::nullopt;
    if (o_.line_clearance > 0.0 && !clears_guard(*s, *hit, o_.line_clearance)) return std::nullopt;
    return hit;
  }

  // The paper's attack: one constant velocity (exactly the draws of the direct-only generator).
  std::optional<Segments> direct() {
    const Vec3 target = base_.scene.targets[pick_(rng_)];
    const double T = time_(rng_);
    Vec6 u = random_u();
    if (!reach(arm(), q0_, target, T, umax_, &u)) return std::nullopt;
    bool in_limits = true;
    for (double t = 0; t <= T; t += 0.01)
      in_limits = in_limits && within_joint_limits(base_.scene.attacker.model, q0_ + u * t);
    if (!in_limits) return std::nullopt;
    Scenario s;
    if (!hit_of({AttackSegment{0.0, u}}, &s)) return std::nullopt;
    return s.attack;
  }

  // Aimed at a point 15-30 cm from the target (as if the attack were going there), then at
  // 35-65 % of T a turn of at least kMinTurn (tip direction) towards the target.
  std::optional<Segments> feint() {
    const Vec3 target = base_.scene.targets[pick_(rng_)];
    const double T = time_(rng_);
    const Vec3 decoy = target + (0.225 + 0.075 * uni_(rng_)) * random_unit();
    const double t_turn = T * (0.5 + 0.15 * uni_(rng_));
    Vec6 u1 = random_u();
    if (!reach(arm(), q0_, decoy, T, umax_, &u1)) return std::nullopt;
    const Vec6 q1 = q0_ + u1 * t_turn;
    Vec6 u2 = u1;
    if (!reach(arm(), q1, target, T - t_turn, umax_, &u2)) return std::nullopt;
    const SwordPoints p = sword_points(arm(), q1);
    const Vec3 v1 = p.d_tip * u1, v2 = p.d_tip * u2;
    if (v1.norm() < 1e-6 || v2.norm() < 1e-6) return std::nullopt;
    if (v1.normalized().dot(v2.normalized()) > std::cos(kFeintMinTurnDeg * kDegToRad)) return std::nullopt;
    Scenario s;
    const auto hit = hit_of({AttackSegment{0.0, u1}, AttackSegment{t_turn, u2}}, &s);
    if (!hit || *hit <= t_turn || !within_limits(s, *hit)) return std::nullopt;
    return s.attack;
  }

  // 3 or 4 equal segments along one joint-space direction, each 1.5-2 times as fast as the
  // one before; the hit comes in the last.
  std::optional<Segments> accelerating() {
    const Vec3 target = base_.scene.targets[pick_(rng_)];
    const double T = time_(rng_);
    const int n = uni_(rng_) > 0 ? 4 : 3;
    const double ratio = 1.75 + 0.25 * uni_(rng_);
    std::vector<double> scale(n);
    double sum = 0;
    for (int k = 0; k < n; ++k) sum += scale[k] = std::pow(ratio, k - (n - 1));
    // q(T) = q0 + d (T / n) sum_k scale_k: one constant velocity over an effective time.
    Vec6 d = random_u();
    if (!reach(arm(), q0_, target, T / n * sum, umax_, &d)) return std::nullopt;
    Segments seg;
    for (int k = 0; k < n; ++k) seg.push_back({k * T / n, scale[k] * d});
    Scenario s;
    const auto hit = hit_of(seg, &s);
    if (!hit || *hit <= seg.back().from || !within_limits(s, *hit)) return std::nullopt;
    return s.attack;
  }

  // Around the guard: two segments, first towards a via point pushed away from the still guard
  // blade, then to the target. Of up to kDisengageTries via points (distance, direction and
  // time drawn), the path that keeps farthest from the guard (sampled every 2 ms) is taken;
  // it is kept only if the exact sweep finds it never within guard_clearance of the guard.
  std::optional<Segments> disengage() {
    const Vec3 target = base_.scene.targets[pick_(rng_)];
    const double T = time_(rng_);
    const Vec3 tip0 = sword_points(arm(), q0_).tip;
    const SwordPoints g = sword_points(base_.scene.defender, base_.defender_q0);
    const BladeSegment guard{g.base, g.tip};
    auto gap_along = [&](const Vec6& q, const Vec6& u, double duration) {
      double gap = INFINITY;
      for (double t = 0; t <= duration; t += 2e-3) {
        const SwordPoints p = sword_points(arm(), q + u * t);
        gap = std::min(gap, segment_distance({p.base, p.tip}, guard));
      }
      return gap;
    };
    Segments best;
    double best_gap = -1.0;
    for (int k = 0; k < kDisengageTries && best_gap < o_.guard_clearance + 5e-3; ++k) {
      const double t_via = T * (0.425 + 0.125 * uni_(rng_));
      const Vec3 mid = tip0 + (t_via / T) * (target - tip0);
      const Vec3 axis = guard.tip - guard.base;
      const double along = std::clamp((mid - guard.base).dot(axis) / axis.squaredNorm(), 0.0, 1.0);
      const Vec3 away = (mid - (guard.base + along * axis)).normalized();
      const Vec3 via = mid + (0.175 + 0.125 * uni_(rng_)) * (away + 0.8 * random_unit()).normalized();
      Vec6 u1 = random_u();
      if (!reach(arm(), q0_, via, t_via, umax_, &u1)) continue;
      const Vec6 q1 = q0_ + u1 * t_via;
      Vec6 u2 = random_u();
      if (!reach(arm(), q1, target, T - t_via, umax_, &u2)) continue;
      const double gap = std::min(gap_along(q0_, u1, t_via), gap_along(q1, u2, T - t_via));
      if (gap > best_gap) best_gap = gap, best = {AttackSegment{0.0, u1}, AttackSegment{t_via, u2}};
    }
    if (best_gap < o_.guard_clearance) return std::nullopt;
    Scenario s;
    const auto hit = hit_of(best, &s);
    if (!hit || !within_limits(s, *hit) || !clears_guard(s, *hit, o_.guard_clearance)) return std::nullopt;
    return s.attack;
  }

  // A start guard: joints 1-5 moved by uniform draws in +-guard_spread. Kept when the attack can
  // be judged fairly from it: every joint within its limits, the attacker's sword seen by the
  // camera with the defender at Theta_0 (a seeing defender has something to see), on its side of
  // the blocking plane (the controller's start is feasible, as scenario validation asks of the
  // scene's guard) and clear of the still guard blade by guard_clearance (the attack does not
  // start engaged).
  bool draw_guard() {
    const Pose Gd = sword_frame(base_.scene.defender, base_.defender_q0);
    const Vec3 xd = Gd.linear().col(0);
    const SwordPoints g = sword_points(base_.scene.defender, base_.defender_q0);
    for (int k = 0; k < kGuardTries; ++k) {
      Vec6 q = base_.attacker_q0;
      for (int i = 0; i < 5; ++i) q[i] += o_.guard_spread * guard_uni_(guard_rng_);
      if (!within_joint_limits(arm().model, q)) continue;
      const SwordPoints a = sword_points(arm(), q);
      if (xd.dot(a.tip - Gd.translation()) < 0.0 || xd.dot(a.base - Gd.translation()) < 0.0) continue;
      const SwordPixels px = observe_attacker(base_.scene, base_.defender_q0, q);
      if (!px.base_seen || !px.tip_seen) continue;
      if (segment_distance({a.base, a.tip}, {g.base, g.tip}) < o_.guard_clearance) continue;
      q0_ = q;
      return true;
    }
    return false;
  }

  static constexpr int kGuardTries = 100;
  static constexpr int kDisengageTries = 24;
  static constexpr double kFeintMinTurnDeg = 20.0;
  const Scenario& base_;
  const AttackGeneratorOptions& o_;
  std::mt19937_64 rng_;
  std::uniform_real_distribution<double> uni_, time_;
  std::uniform_int_distribution<size_t> pick_;
  Vec6 umax_;
  Vec6 q0_;
  std::mt19937_64 guard_rng_;
  std::uniform_real_distribution<double> guard_uni_{-1.0, 1.0};
};

}  // namespace

std::vector<GeneratedAttack> generate_attack_set(const Scenario& base, const AttackGeneratorOptions& o) {
  // The order of kinds: kind_counts() of each, shuffled by their own stream so the attacks'
  // stream (and a direct-only study's attacks) does not depend on the mix.
  const auto counts = kind_counts(o.count, o.mix);
  std::vector<AttackKind> order;
  for (int k = 0; k < kAttackKinds; ++k) order.insert(order.end(), counts[k], static_cast<AttackKind>(k));
  std::mt19937_64 order_rng(o.seed ^ 0x9e3779b97f4a7c15ULL);
  for (size_t i = order.size(); i > 1; --i) std::swap(order[i - 1], order[order_rng() % i]);

  Generator gen(base, o);
  std::vector<GeneratedAttack> out;
  const int max_tries = 200 * o.count + 1000;
  for (int attempt = 0; attempt < max_tries && out.size() < order.size(); ++attempt) {
    const AttackKind k = order[out.size()];
    if (auto seg = gen.attempt(k)) out.push_back({k, std::move(*seg), gen.q0()});
  }
  if (out.size() < order.size())
    throw ScenarioError("attacks: found only " + std::to_string(out.size()) + " of " +
                        std::to_string(o.count) + " attacks that reach a target undefended (stuck on a " +
                        to_string(order[out.size()]) +
                        " attack); check scene.targets_m, attacks.mix, attacks.guard_clearance_mm, "
                        "attacks.line_clearance_mm and attacks.guard_spread_deg");
  return out;
}

std::vector<std::vector<AttackSegment>> generate_attacks(const Scenario& base,
                                                         const AttackGeneratorOptions& o) {
  std::vector<std::vector<AttackSegment>> out;
  for (GeneratedAttack& a : generate_attack_set(base, o)) out.push_back(std::move(a.segments));
  return out;
}

}  // namespace engarde
