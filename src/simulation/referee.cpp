#include "engarde/simulation/referee.hpp"

#include <algorithm>
#include <cmath>

#include "engarde/simulation/contact.hpp"
#include "engarde/simulation/physics_world.hpp"

namespace engarde {
namespace {

BladeSegment blade(const Arm& arm, const Vec6& q) {
  const SwordPoints p = sword_points(arm, q);
  return {p.base, p.tip};
}

// Largest speed of any point of a blade moving with joint velocity u: points of a segment move
// with velocities interpolated between its ends, so the ends bound it.
double blade_speed(const Arm& arm, const Vec6& q, const Vec6& u) {
  const SwordPoints p = sword_points(arm, q);
  return std::max((p.d_tip * u).norm(), (p.d_base * u).norm());
}

// The paper's rule with exact kinematics: the defender moves with constant u_d over the step,
// the attacker follows its script, and both blades are swept through [t, t + dt], conservative
// in time (SPEC 3.5): a blade cannot pass through.
class TouchReferee final : public RefereeWorld {
 public:
  explicit TouchReferee(const Scenario& s) : s_(s), qd_(s.defender_q0) {}
  bool touch_ends_run() const override { return true; }
  Vec6 defender_q() const override { return qd_; }
  Vec6 defender_qdot() const override { return ud_; }
  Vec6 attacker_q(double t) const override { return s_.attacker_q(t); }
  Vec6 attacker_qdot(double t) const override { return s_.attack_qdot(t); }
  int contacts() const override { return contacts_; }
  double max_contact_force() const override { return 0.0; }
  std::optional<BladeTouch> first_touch() const override { return touch_; }
  std::optional<BladeTouch> last_touch() const override { return touch_; }

  RefereeStep advance(const Vec6& commanded, double t, double dt) override {
    const Scene& sc = s_.scene;
    // A robot file with qddot_max_deg_s2: the arm's speed changes by at most qddot_max dt a
    // step (the physical limit assumes it, docs/limit.md); without, it follows at once.
    Vec6 ud = commanded;
    const Vec6& amax = sc.defender.model.qddot_max;
    for (int i = 0; i < kJoints; ++i)
      if (std::isfinite(amax[i])) ud[i] = ud_[i] + std::clamp(ud[i] - ud_[i], -amax[i] * dt, amax[i] * dt);
    const Vec6 qd = qd_;
    auto def = [&](double tau) { return blade(sc.defender, qd + ud * (tau - t)); };
    auto att = [&](double tau) { return blade(sc.attacker, s_.attacker_q(tau)); };
    // Speeds at both ends with a 50 % margin for the change of the Jacobians within a step.
    double va = 0, vd = 0;
    for (double tau : {t, t + dt}) {
      va = std::max(va, blade_speed(sc.attacker, s_.attacker_q(tau), s_.attack_qdot(tau)));
      vd = std::max(vd, blade_speed(sc.defender, qd + ud * (tau - t), ud));
    }
    va = 1.5 * va + 1e-3;
    vd = 1.5 * vd + 1e-3;
    RefereeStep e;
    e.contact = first_crossing([&](double tau) { return segment_distance(att(tau), def(tau)); },
                               t, t + dt, va + vd, 2.0 * s_.sim.blade_radius);
    e.hit = first_crossing(
        [&](double tau) {
          const BladeSegment a = att(tau);
          double d = INFINITY;
          for (const Vec3& target : sc.targets) d = std::min(d, point_segment_distance(target, a));
          return d;
        },
        t, t + dt, va, s_.sim.hit_radius);
    if (e.contact && (!e.hit || *e.contact <= *e.hit)) {
      e.hit.reset();  // the touch came first: the attack is over
      ++contacts_;
      touch_ = blade_touch(*e.contact, def(*e.contact), att(*e.contact));
    } else {
      e.contact.reset();
    }
    qd_ += ud * dt;
    ud_ = ud;
    return e;
  }

 private:
  const Scenario& s_;
  Vec6 qd_;
  Vec6 ud_ = Vec6::Zero();
  int contacts_ = 0;
  std::optional<BladeTouch> touch_;
};

class PhysicsReferee final : public RefereeWorld {
 public:
  explicit PhysicsReferee(const Scenario& s) : world_(s) {}
  bool touch_ends_run() const override { return false; }
  Vec6 defender_q() const override { return world_.q(Side::kDefender); }
  Vec6 defender_qdot() const override { return world_.qdot(Side::kDefender); }
  Vec6 attacker_q(double) const override { return world_.q(Side::kAttacker); }
  Vec6 attacker_qdot(double) const override { return world_.qdot(Side::kAttacker); }
  int contacts() const override { return world_.contacts(); }
  double max_contact_force() const override { return world_.max_contact_force(); }
  std::optional<BladeTouch> first_touch() const override { return world_.first_touch(); }
  std::optional<BladeTouch> last_touch() const override { return world_.last_touch(); }
  long physics_steps() const override { return world_.coarse_steps() + world_.fine_steps(); }
  std::optional<ServoScale> defender_servo_scale() const override {
    return world_.servo_scale(Side::kDefender);
  }
  ArmInertia defender_inertia() override { return world_.inertia(Side::kDefender); }

  RefereeStep advance(const Vec6& ud, double /*t*/, double dt) override {
    const PhysicsStep p = world_.advance(ud, dt);
    return {p.contact, p.hit, p.max_contact_force};
  }

 private:
  PhysicsWorld world_;
};

}  // namespace

std::unique_ptr<RefereeWorld> make_referee(const Scenario& s) {
  if (s.sim.referee == Referee::kTouch) return std::make_unique<TouchReferee>(s);
  return std::make_unique<PhysicsReferee>(s);
}

}  // namespace engarde
