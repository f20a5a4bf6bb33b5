#include "engarde/simulation/reached_meet.hpp"

#include <algorithm>
#include <chrono>
#include <random>
#include <vector>

#include "engarde/model/arm.hpp"
#include "engarde/simulation/contact.hpp"
#include "engarde/simulation/referee.hpp"

namespace engarde {
namespace {

struct Rollout {
  std::optional<double> meet;
  double closest = 1e9;  // m, up to the end of the rollout
  // Lower is better: a meeting by its time, then a miss by how close it came (always later).
  double score() const { return meet ? *meet : 1e3 + closest; }
};

// One run of the judge's world with the defender sent 0 before the reaction and u after, until
// the blades touch, the attacker hits, or the horizon.
Rollout roll(const Scenario& s, const Vec6& u, double reaction, double horizon) {
  const std::unique_ptr<RefereeWorld> world = make_referee(s);
  const double dt = s.sim.dt;
  Rollout r;
  for (long k = 0; k * dt < horizon + 0.5 * dt; ++k) {
    const double t = k * dt;
    const RefereeStep e = world->advance(t + 1e-12 >= reaction ? u : Vec6::Zero(), t, dt);
    if (e.contact && (!e.hit || *e.contact <= *e.hit) && *e.contact <= horizon + 1e-12) {
      r.meet = *e.contact;
      return r;
    }
    if (e.hit) return r;
    const SwordPoints d = sword_points(s.scene.defender, world->defender_q());
    const SwordPoints a = sword_points(s.scene.attacker, world->attacker_q(t + dt));
    r.closest = std::min(r.closest, segment_distance({a.base, a.tip}, {d.base, d.tip}));
  }
  return r;
}

}  // namespace

ReachedMeet reached_meet(const Scenario& s, double reaction, double horizon, int samples,
                         unsigned seed) {
  const auto start = std::chrono::steady_clock::now();
  const Vec6& umax = s.scene.defender.model.qdot_max;
  ReachedMeet out;
  struct Tried {
    Vec6 u;
    Rollout r;
  };
  std::vector<Tried> tried;
  tried.reserve(static_cast<size_t>(samples));
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (int i = 0; i < samples; ++i) {
    Vec6 u;
    for (int j = 0; j < kJoints; ++j)
      u[j] = umax[j] * (i < 64 ? (((i >> j) & 1) ? 1.0 : -1.0) : uni(rng));
    tried.push_back({u, roll(s, u, reaction, horizon)});
  }
  out.rollouts = samples;
  // A pattern search from each of the best kStarts samples (the meeting time is far from convex
  // in u: one start settles in a nearby valley), kStarts-th of the budget each: move one joint's
  // command by +-step of its limit, halve the step when no move helps.
  constexpr int kStarts = 4;
  std::stable_sort(tried.begin(), tried.end(),
                   [](const Tried& a, const Tried& b) { return a.r.score() < b.r.score(); });
  Tried best = tried.empty() ? Tried{Vec6::Zero(), Rollout{}} : tried.front();
  for (int k = 0; k < std::min<int>(kStarts, static_cast<int>(tried.size())); ++k) {
    Tried at = tried[static_cast<size_t>(k)];
    double step = 0.25;
    for (int budget = samples / kStarts; budget > 0 && step >= 1.0 / 64;) {
      bool moved = false;
      for (int j = 0; j < kJoints && budget > 0; ++j)
        for (double sign : {-1.0, 1.0}) {
          Vec6 u = at.u;
          u[j] = std::clamp(u[j] + sign * step * umax[j], -umax[j], umax[j]);
          if (u[j] == at.u[j] || budget <= 0) continue;
          --budget;
          ++out.rollouts;
          const Rollout r = roll(s, u, reaction, horizon);
          if (r.score() < at.r.score()) at = {u, r}, moved = true;
        }
      if (!moved) step *= 0.5;
    }
    if (at.r.score() < best.r.score()) best = at;
  }
  out.command = best.u;
  out.meet = best.r.meet;
  out.closest = best.r.meet ? 0.0 : best.r.closest;
  out.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return out;
}

}  // namespace engarde
