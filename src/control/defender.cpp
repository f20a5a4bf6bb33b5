#include "engarde/control/defender.hpp"

#include <algorithm>
#include <cmath>
#include <random>

namespace engarde {

struct Defender::Impl {
  DefenderConfig s;
  std::unique_ptr<Estimator> estimator;
  Rhc rhc;
  DefenderStep last;
  Plan idle;  // the empty plan of static mode: command_at gives zero
  // The plan before the last step's, followed until the last one takes effect (take_effect_at).
  // Copy-assigned into the same capacity every cycle: no allocation once warm.
  Plan previous;
  double effective_from = 0.0;  // s, when the last step's plan takes effect
  Vec6 sent = Vec6::Zero();     // the last command send() gave the arm, rad/s
  // Random mode: one draw per cycle, held for T_int. Seeded from defender.seed and camera.seed
  // (a study advances the latter per attack), so each attack has its own sequence.
  Plan random_plan;
  std::mt19937_64 rng;

  explicit Impl(const DefenderConfig& c)
      : s(c), estimator(make_estimator(c.scene, c.estimator, c.camera)), rhc(c.scene, c.controller),
        rng([&] {
          std::seed_seq seq{c.defender.seed, c.camera.seed};
          return std::mt19937_64(seq);
        }()) {}
};

Defender::Defender(const DefenderConfig& config) : impl_(std::make_unique<Impl>(config)) {}
Defender::~Defender() = default;

const DefenderStep& Defender::step(double t, const Vec6& q_own, std::span<const Frame> frames,
                                   const AttackerEstimate* truth) {
  return step(t, q_own, impl_->sent, frames, truth);
}

const DefenderStep& Defender::step(double t, const Vec6& q_own, const Vec6& qdot_own,
                                   std::span<const Frame> frames, const AttackerEstimate* truth,
                                   const ArmInertia* inertia) {
  Impl& m = *impl_;
  const Vec6 u_now = m.sent;  // the command the arm is executing (the last send())
  DefenderStep& r = m.last;
  // The plan in effect until this step's takes effect (an empty plan before the first).
  if (r.planned) m.previous = m.rhc.plan();
  m.effective_from = t;
  r = DefenderStep{};
  r.time = t;
  r.applied = u_now;
  if (m.s.defender.mode == DefenderMode::kStatic) return r;  // holds guard, never plans
  if (m.s.defender.mode == DefenderMode::kRandom) {
    // Uniform in [-qdot_max, qdot_max] per joint, held until the next cycle.
    const Vec6& umax = m.s.scene.defender.model.qdot_max;
    std::uniform_real_distribution<double> uni(-1.0, 1.0);
    Vec6 u;
    for (int i = 0; i < kJoints; ++i) u[i] = umax[i] * uni(m.rng);
    m.random_plan.t0 = t;
    m.random_plan.dt = m.s.defender.t_int;
    m.random_plan.u.assign(2, u);  // held until the next draw replaces it, even if that comes late
    r.command = u;
    r.planned = false;  // no estimate, no solve
    return r;
  }

  // Frames always go to the estimator, so its window is full when it is needed.
  for (const Frame& f : frames) m.estimator->add_frame(f);
  if (truth) {
    r.estimate = *truth;
    r.estimator.status = EstimatorStatus::kSolved;
    r.estimator.message = "oracle: the true attacker state";
  } else {
    r.estimate = m.estimator->update(t, &r.estimator);
  }

  RhcInput in;
  in.time = t;
  in.q_defender = q_own;
  in.qdot_defender = qdot_own.allFinite() ? qdot_own : Vec6::Zero();
  in.u_applied = u_now;
  in.q_attacker = r.estimate.q;
  in.qdot_attacker = r.estimate.qdot;
  if (inertia) in.inertia = *inertia;
  m.rhc.solve(in, &r.controller);
  r.planned = true;
  r.command = command_at(t);
  return r;
}

void Defender::take_effect_at(double t_effective) { impl_->effective_from = t_effective; }

Vec6 Defender::command_at(double t) const {
  const Impl& m = *impl_;
  if (m.s.defender.mode == DefenderMode::kRandom) return m.random_plan.command_at(t);
  if (m.s.defender.mode == DefenderMode::kStatic || !m.last.planned) return Vec6::Zero();
  Vec6 u = t < m.effective_from ? m.previous.command_at(t) : m.rhc.plan().command_at(t);
  // Last line of defence: never send a non-finite or out-of-bounds command to an arm.
  const Vec6& umax = m.s.scene.defender.model.qdot_max;
  for (int i = 0; i < kJoints; ++i) {
    if (!std::isfinite(u[i])) return Vec6::Zero();
    u[i] = std::clamp(u[i], -umax[i], umax[i]);
  }
  return u;
}

Vec6 Defender::send(double t, double dt) {
  Impl& m = *impl_;
  Vec6 u = command_at(t + 0.5 * dt);  // finite and within the speed limits
  const Vec6& a = m.s.defender.command_accel_max;
  for (int i = 0; i < kJoints; ++i)
    if (a[i] > 0.0) u[i] = std::clamp(u[i], m.sent[i] - a[i] * dt, m.sent[i] + a[i] * dt);
  m.sent = u;
  return u;
}

const Vec6& Defender::sent() const { return impl_->sent; }

const Plan& Defender::plan() const {
  if (impl_->s.defender.mode == DefenderMode::kStatic) return impl_->idle;
  if (impl_->s.defender.mode == DefenderMode::kRandom) return impl_->random_plan;
  return impl_->rhc.plan();
}

const Estimator& Defender::estimator() const { return *impl_->estimator; }
const DefenderConfig& Defender::config() const { return impl_->s; }

}  // namespace engarde
