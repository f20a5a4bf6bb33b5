#include "engarde/simulation/perturbed_replay.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include "end_stops.hpp"
#include "engarde/simulation/metrics.hpp"
#include "engarde/simulation/referee.hpp"

namespace engarde {
namespace {

// The medians of a set of first touches (none: zeros, with 0 replays).
ReplayMeetings meetings_of(const std::vector<BladeTouch>& touches) {
  ReplayMeetings m;
  m.replays = static_cast<int>(touches.size());
  if (touches.empty()) return m;
  std::vector<double> t, d, a;
  for (const BladeTouch& b : touches) t.push_back(b.time), d.push_back(b.defender), a.push_back(b.attacker);
  m.time = percentile(t, 50);
  m.defender = percentile(d, 50);
  m.attacker = percentile(a, 50);
  return m;
}

}  // namespace

OffsetEffect offset_effect(const std::vector<std::vector<Vec6>>& offsets, const std::vector<bool>& blocked,
                           const std::vector<Vec6>& direction, int stretches) {
  OffsetEffect out;
  const long n_blocked = std::count(blocked.begin(), blocked.end(), true);
  const long n_other = static_cast<long>(blocked.size()) - n_blocked;
  if (n_blocked < kOffsetGroupMin || n_other < kOffsetGroupMin || stretches <= 0) return out;
  for (int m = 0; m < stretches; ++m) {
    Vec6 sum_blocked = Vec6::Zero(), sum_other = Vec6::Zero();
    for (size_t i = 0; i < offsets.size(); ++i) (blocked[i] ? sum_blocked : sum_other) += offsets[i][m];
    Vec6 d = sum_blocked / double(n_blocked) - sum_other / double(n_other);
    for (int j = 0; j < kJoints; ++j)
      if (direction[m][j] < 0.0) d[j] = -d[j];
    out.faster.push_back(d);
  }
  return out;
}

ReplayOutcome replay_commands(const Scenario& s, const std::vector<Vec6>& commands, double reaction,
                              const std::vector<Vec6>& offsets, double from, double until) {
  const std::unique_ptr<RefereeWorld> world = make_referee(s);
  const ArmModel& model = s.scene.defender.model;
  const double dt = s.sim.dt;
  const long steps = std::lround(s.sim.end / dt);
  int violations = 0;  // the run counted its own; a replay's are not the defender's
  ReplayOutcome out;
  for (long k = 0; k < steps; ++k) {
    const double t = k * dt;
    Vec6 u = commands.empty() ? Vec6::Zero()
                              : commands[static_cast<size_t>(std::min<long>(k, static_cast<long>(commands.size()) - 1))];
    if (!offsets.empty() && t + 1e-9 >= reaction && t + 1e-9 >= from && t + 1e-9 < until) {
      const long j = std::min<long>(static_cast<long>(offsets.size()) - 1,
                                    static_cast<long>(std::floor((t - reaction) / s.sim.replay_segment + 1e-9)));
      u += offsets[static_cast<size_t>(j)].cwiseProduct(model.qdot_max);
      u = u.cwiseMax(-model.qdot_max).cwiseMin(model.qdot_max);
    }
    u = at_end_stops(model, world->defender_q(), u, dt, &violations);
    const RefereeStep e = world->advance(u, t, dt);
    if (e.contact && !out.contact) {
      out.contact = e.contact;
      out.first_touch = world->first_touch();
    }
    if (e.contact && world->touch_ends_run()) {
      out.blocked = true;
      return out;
    }
    if (e.hit) {
      out.hit = e.hit;
      return out;
    }
  }
  out.blocked = !world->touch_ends_run() && world->contacts() > 0;  // as simulate() judges
  return out;
}

PerturbedReplays perturbed_replays(const Scenario& s, const std::vector<Vec6>& commands,
                                   double reaction, const ReplayOutcome& run) {
  PerturbedReplays out;
  const ReplayOutcome plain = replay_commands(s, commands, reaction);
  auto same = [](const std::optional<double>& a, const std::optional<double>& b) {
    return a.has_value() == b.has_value() && (!a || std::abs(*a - *b) < 1e-9);
  };
  out.reproduced = plain.blocked == run.blocked && same(plain.contact, run.contact) && same(plain.hit, run.hit);
  double from = 0.0, until = 1e9;
  if (s.sim.replay_window == ReplayWindow::kBeforeContact && run.contact) until = *run.contact;
  if (s.sim.replay_window == ReplayWindow::kAfterContact) from = run.contact ? *run.contact : 1e9;
  const long stretches =
      std::max(1L, static_cast<long>(std::ceil((s.sim.end - reaction) / s.sim.replay_segment - 1e-9)));
  std::mt19937_64 rng(s.sim.replay_seed);
  std::normal_distribution<double> normal(0.0, s.sim.replay_sd);
  std::vector<Vec6> offsets(static_cast<size_t>(stretches));
  std::vector<BladeTouch> blocked_touches, other_touches;
  // The offset effect's stretches: those from the reaction that begin inside the window.
  int compared = 0;
  if (from <= reaction)
    while (compared < kOffsetStretches && compared < stretches &&
           reaction + compared * s.sim.replay_segment < until - 1e-9)
      ++compared;
  std::vector<std::vector<Vec6>> drawn;
  std::vector<bool> blocked;
  for (int i = 0; i < s.sim.replay_samples; ++i) {
    for (Vec6& o : offsets)
      for (int j = 0; j < kJoints; ++j) o[j] = normal(rng);
    const ReplayOutcome r = replay_commands(s, commands, reaction, offsets, from, until);
    drawn.emplace_back(offsets.begin(), offsets.begin() + compared);
    blocked.push_back(r.blocked);
    out.blocked += r.blocked;
    ++out.samples;
    if (r.first_touch) (r.blocked ? blocked_touches : other_touches).push_back(*r.first_touch);
  }
  out.blocked_met = meetings_of(blocked_touches);
  out.other_met = meetings_of(other_touches);
  // The way the run drove each joint over each compared stretch: its mean command there.
  const double dt = s.sim.dt;
  std::vector<Vec6> direction(static_cast<size_t>(compared), Vec6::Zero());
  for (int m = 0; m < compared; ++m) {
    const double a = reaction + m * s.sim.replay_segment, b = a + s.sim.replay_segment;
    for (size_t k = 0; k < commands.size(); ++k)
      if (k * dt + 1e-9 >= a && k * dt + 1e-9 < b) direction[static_cast<size_t>(m)] += commands[k];
  }
  out.offsets = offset_effect(drawn, blocked, direction, compared);
  out.segment = s.sim.replay_segment;
  return out;
}

}  // namespace engarde
