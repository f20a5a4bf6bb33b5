#include "engarde/simulation/simulator.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <unordered_map>

#include "engarde/io/defender_config.hpp"
#include "engarde/simulation/camera_sensor.hpp"
#include "end_stops.hpp"
#include "engarde/simulation/referee.hpp"

namespace engarde {

const char* to_string(Outcome o) {
  switch (o) {
    case Outcome::kBlocked: return "blocked";
    case Outcome::kHit: return "hit";
    case Outcome::kTimeout: return "timeout";
  }
  return "?";
}

namespace {

// Events are snapped to the simulation grid; validate() makes sure the periods are multiples of
// sim.dt, so snapping only absorbs rounding.
long to_steps(double t, double dt) { return std::lround(t / dt); }

BladeSegment blade(const Arm& arm, const Vec6& q) {
  const SwordPoints p = sword_points(arm, q);
  return {p.base, p.tip};
}

AttackerEstimate truth_at(const Scenario& s, const RefereeWorld& world, double t) {
  return attacker_estimate(s.scene.attacker, t, world.attacker_q(t), world.attacker_qdot(t));
}

// Everything the undefended hit and the physical limit depend on, exactly (every number with
// 17 digits): both arms (models, dynamics, bases), Theta_0 of both, the targets, the attack,
// the judged world's settings and the limit's options. Not the camera, the estimator, the
// controller or the defender's mode: the variants of a study's attack differ only in those,
// so they share one entry.
std::string attack_key(const Scenario& s, const PhysicalLimitOptions* lo) {
  std::string k;
  k.reserve(4096);
  char b[32];
  auto add = [&](double v) {
    std::snprintf(b, sizeof b, "%.17g,", v);
    k += b;
  };
  auto vec = [&](const auto& v) {
    for (int i = 0; i < v.size(); ++i) add(v[i]);
    k += ';';
  };
  for (const Arm* a : {&s.scene.defender, &s.scene.attacker}) {
    const ArmModel& m = a->model;
    for (const DhRow& r : m.dh) add(r.alpha), add(r.a), add(r.d), add(r.theta_offset);
    vec(m.q_max), vec(m.qdot_max), vec(m.q0), add(m.sword_length);
    vec(m.dynamics.link_mass), add(m.dynamics.link_radius), vec(m.dynamics.torque_max);
    add(m.dynamics.sword_mass);
    vec(a->base.matrix().reshaped());
  }
  vec(s.defender_q0), vec(s.attacker_q0);
  for (const Vec3& p : s.scene.targets) vec(p);
  k += "attack;";
  for (const AttackSegment& a : s.attack) add(a.from), vec(a.qdot);
  const SimSettings& m = s.sim;
  add(m.end), add(m.dt), add(m.blade_radius), add(m.hit_radius), add(static_cast<double>(m.referee));
  add(m.physics_dt), add(m.servo_hz), add(m.blade_friction), add(m.contact_time);
  add(m.reach_samples);
  if (lo) {
    k += "limit;", add(lo->reaction), add(lo->random_starts), add(lo->tolerance), add(lo->seed);
    add(lo->acceleration), add(lo->acceleration_samples), add(lo->acceleration_margin);
    vec(s.scene.defender.model.qddot_max);
  }
  return k;
}

// What a run of this attack computed before it in this process (the study's workers run the
// variants of one attack in turn): the undefended hit, and the limit when it was asked for.
struct AttackFacts {
  std::optional<double> undefended_hit;
  std::optional<PhysicalLimit> limit;
};

class AttackCache {
 public:
  std::optional<AttackFacts> find(const std::string& key) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = facts_.find(key);
    if (it == facts_.end()) return std::nullopt;
    return it->second;
  }
  void put(const std::string& key, AttackFacts f) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (facts_.size() >= kEntries) facts_.clear();  // a study's worker needs the last few
    facts_.emplace(key, std::move(f));
  }

 private:
  static constexpr size_t kEntries = 64;
  std::mutex mutex_;
  std::unordered_map<std::string, AttackFacts> facts_;
};

AttackCache& attack_cache() {
  static AttackCache cache;
  return cache;
}

}  // namespace

std::optional<double> undefended_hit_time(const Scenario& s) {
  const double dt = s.sim.dt;
  const long steps = to_steps(s.sim.end, dt);
  const std::unique_ptr<RefereeWorld> world = make_referee(s);
  for (long k = 0; k < steps; ++k) {
    const RefereeStep e = world->advance(Vec6::Zero(), k * dt, dt);
    // Touch: the still blade stops it. Physics: the blades may meet and the attack go on.
    if (e.contact && world->touch_ends_run()) return std::nullopt;
    if (e.hit) return e.hit;
  }
  return std::nullopt;
}

RunResult simulate(const Scenario& s, const SimOptions& o) {
  using Clock = std::chrono::steady_clock;
  RunResult r;
  if (o.replay_undefended) {
    PhysicalLimitOptions lo;
    lo.reaction = r.limit_reaction = o.limit_reaction >= 0 ? o.limit_reaction : default_reaction_time(s);
    const std::string key = o.reuse_attack_facts ? attack_key(s, o.physical_limit ? &lo : nullptr) : "";
    std::optional<AttackFacts> known;
    if (o.reuse_attack_facts) known = attack_cache().find(key);
    if (known) {
      r.undefended_hit_time = known->undefended_hit;
      r.limit = known->limit;
      if (r.limit) {
        r.limit->wall_time = 0.0;  // this run spent nothing on it
        r.limit_reused = true;
      }
    } else {
      const auto start = Clock::now();
      r.undefended_hit_time = undefended_hit_time(s);
      r.world_time += std::chrono::duration<double>(Clock::now() - start).count();
      if (o.physical_limit) {
        r.limit = physical_limit(s, r.undefended_hit_time, lo);
        if (s.sim.reach_samples > 0)
          r.limit->reached = reached_meet(s, lo.reaction, r.limit->horizon, s.sim.reach_samples);
      }
      if (o.reuse_attack_facts) attack_cache().put(key, {r.undefended_hit_time, r.limit});
    }
  }

  r.referee = s.sim.referee;
  auto world_start = Clock::now();
  const std::unique_ptr<RefereeWorld> world = make_referee(s);
  r.world_time += std::chrono::duration<double>(Clock::now() - world_start).count();
  Defender defender(defender_config(s));
  CameraSensor camera(s);
  const ArmModel& model = s.scene.defender.model;
  const double dt = s.sim.dt;
  const long steps = to_steps(s.sim.end, dt);
  const long frame_every = std::max(1L, to_steps(s.camera.frame_period, dt));
  const long cycle_every = std::max(1L, to_steps(s.defender.t_int, dt));
  const long latency = to_steps(s.camera.latency, dt);
  // The budget rounded up to the step grid (a budget of a whole number of steps stays one).
  const long budget_steps = static_cast<long>(std::ceil(s.sim.compute_budget / dt - 1e-9));
  const bool runs_estimator =
      s.defender.mode == DefenderMode::kRhc || s.defender.mode == DefenderMode::kBlind;
  const bool blind = s.defender.mode == DefenderMode::kBlind;
  const double reaction = default_reaction_time(s);  // sim.reaction_ms: no defender moves before
  r.reaction = reaction;

  Vec6 ud_prev = Vec6::Zero();  // the defender's velocity over the last step (the camera's blur)
  std::vector<Vec6> commands;   // what the arm was sent, per step (sim.replay_samples only)
  std::deque<std::pair<long, Frame>> in_flight;  // (delivery step, frame)
  std::vector<Frame> delivered;
  AttackerEstimate last_estimate;
  bool has_estimate = false;
  double last_seen = 0.0;  // delivery time of the last frame with both points seen, s

  for (long k = 0; k <= steps; ++k) {
    const double t = k * dt;
    const Vec6 qd = world->defender_q();   // what the encoders measure
    const Vec6 qa = world->attacker_q(t);  // the truth the camera sees
    TrajectoryRow row;
    row.t = t;

    if (k % frame_every == 0) {
      Frame f;
      CameraRecord& rec = r.camera_frames.emplace_back();
      // Blind: the camera exposes (the same noise draws) but delivers no frame.
      const bool kept = camera.capture(t, qd, qa, &f, ud_prev, &rec) && !blind;
      ++r.frames;
      row.frame = true;
      row.pixels = f.pixels;
      if (kept) {
        if (f.pixels.tip_seen && f.pixels.base_seen) ++r.frames_both_seen;
        r.frames_tip_seen += f.pixels.tip_seen;
        r.frames_base_seen += f.pixels.base_seen;
        in_flight.emplace_back(k + latency, f);
      } else {
        ++r.frames_dropped;
        row.pixels = SwordPixels{};
      }
    }
    // Blind time: from the start or the last usable frame up to now (a perfect camera gives
    // one frame period).
    r.longest_blind = std::max(r.longest_blind, t - last_seen);
    while (!in_flight.empty() && in_flight.front().first <= k) {
      const Frame& f = in_flight.front().second;
      if (f.pixels.tip_seen && f.pixels.base_seen) last_seen = t;
      delivered.push_back(f);
      in_flight.pop_front();
    }

    if (k % cycle_every == 0 && k < steps) {
      const AttackerEstimate truth = truth_at(s, *world, t);
      // The arm's dynamics, for the plans' torque rows only (the controller reads nothing else).
      const ArmInertia inertia = s.controller.torque_rows ? world->defender_inertia() : ArmInertia{};
      const auto start = Clock::now();
      const DefenderStep& step =
          defender.step(t, qd, world->defender_qdot(), delivered,
                        s.defender.mode == DefenderMode::kOracle ? &truth : nullptr, &inertia);
      const double wall = std::chrono::duration<double>(Clock::now() - start).count();
      delivered.clear();
      CycleRecord c;
      c.step = step;
      c.cycle_time = wall;
      c.estimated = runs_estimator;
      c.since_both = t - last_seen;
      if (runs_estimator) {
        c.q_error = (step.estimate.q - truth.q).cwiseAbs();
        c.tip_error = (step.estimate.tip - truth.tip).norm();
        c.base_error = (step.estimate.base - truth.base).norm();
      }
      if (step.planned || s.defender.mode != DefenderMode::kStatic) {
        last_estimate = step.estimate;
        has_estimate = true;
      }
      r.cycles.push_back(std::move(c));
      // "measured": the plan takes effect once its solve would have finished on this machine,
      // on the simulation's step grid; until then the plan before it drives the arm.
      if (s.sim.compute_delay == ComputeDelay::kMeasured)
        defender.take_effect_at((k + std::ceil(wall / dt)) * dt);
      // "budget": exactly the budget later, whatever the solve took, so the run depends on the
      // seed alone (SPEC 6.5); a cycle that took longer is an overrun, counted, never hidden.
      if (s.sim.compute_delay == ComputeDelay::kBudget) {
        defender.take_effect_at((k + budget_steps) * dt);
        r.compute_overruns += wall > s.sim.compute_budget;
      }
    }

    // The arm follows what a real arm would be sent (Defender::send), held over the step;
    // before the reaction time nothing is sent, whatever the mode (the step that starts at or
    // after it is the first that moves).
    const Vec6 sent = t + 1e-9 < reaction ? Vec6::Zero() : defender.send(t, dt);
    const Vec6 ud = at_end_stops(model, qd, sent, dt, &r.limit_violations);
    if (o.record_trajectory) {
      row.qd = qd;
      row.ud = ud;
      row.qa = qa;
      row.ua = world->attacker_qdot(t);
      const SwordPoints tp = sword_points(s.scene.attacker, qa);
      row.tip = tp.tip;
      row.base = tp.base;
      row.blade_distance = segment_distance({tp.base, tp.tip}, blade(s.scene.defender, qd));
      if (has_estimate && runs_estimator) {
        row.has_estimate = true;
        row.qa_est = last_estimate.q + last_estimate.qdot * (t - last_estimate.time);
        row.ua_est = last_estimate.qdot;
        const SwordPoints ep = sword_points(s.scene.attacker, row.qa_est);
        row.tip_est = ep.tip;
        row.base_est = ep.base;
      }
      r.trajectory.push_back(row);
    }
    r.end_time = t;
    if (k == steps) break;
    if (s.sim.replay_samples > 0) commands.push_back(ud);

    world_start = Clock::now();
    const RefereeStep e = world->advance(ud, t, dt);
    r.world_time += std::chrono::duration<double>(Clock::now() - world_start).count();
    if (t + 1e-9 >= reaction && !r.contact_time && !e.contact)
      if (const std::optional<ServoScale> sc = world->defender_servo_scale()) {
        r.servo_scales.push_back(*sc);
        r.servo_times.push_back(t + dt);
      }
    if (e.contact && !r.contact_time) r.contact_time = e.contact;
    if (e.contact && world->touch_ends_run()) {
      r.outcome = Outcome::kBlocked;
      r.end_time = *e.contact;
      break;
    }
    if (e.hit) {
      r.outcome = Outcome::kHit;
      r.hit_time = e.hit;
      r.end_time = *e.hit;
      break;
    }
    ud_prev = ud;
  }
  // Physics: the attack ran to sim.end without a hit; blocked if the blades met (an attack that
  // missed without ever meeting the defender's blade is a timeout, not the defender's credit).
  if (!world->touch_ends_run() && r.outcome == Outcome::kTimeout && world->contacts() > 0)
    r.outcome = Outcome::kBlocked;
  r.contacts = world->contacts();
  r.physics_steps = world->physics_steps();
  r.max_contact_force = world->max_contact_force();
  r.first_touch = world->first_touch();
  r.last_touch = world->last_touch();
  if (s.sim.replay_samples > 0)
    r.replays = perturbed_replays(s, commands, reaction,
                                  {r.outcome == Outcome::kBlocked, r.contact_time, r.hit_time, r.first_touch});
  return r;
}

}  // namespace engarde
