// What the physics referee costs (docs/referee.md, "Cost"): closed-loop runs under
// sim.referee = "touch" and "physics", the same scenarios, the SQP controller.
//  - BM_Paired/<end_ms>/<limit>: the runs a study makes, timed whole, as run_one does them:
//    the undefended replay, the physical limit and the closed loop (SimOptions defaults, except
//    that nothing is reused from an earlier run: reuse_attack_facts = false, so every run pays
//    for its limit and replay, as the first variant of an attack in a study does). Ten attacks
//    of examples/referee.toml's generator (its seed and mix, 1 px noise, the RHE defender, the
//    default 20 ms reaction), each run once under touch and then under physics, in thread CPU
//    time; the counters are per run, `ratio` is physics over touch, and `ratio_per_sim_ms` the
//    same per simulated millisecond (cpu_per_sim_ms: ms of CPU per simulated ms). end_ms 150
//    cuts every run at 150 ms, before
//    most attacks land under either referee, so both simulate about the same stretch; 0 is the
//    whole run (touch ends at the first touch, physics goes on to the hit or sim.end); -1 cuts
//    each physics run where its touch run ended (the same stretch, the same cycles). limit 0
//    leaves the physical limit out (a study computes it once per attack, not once per run), 2
//    the undefended replay too: the closed loop only, what the other variants of a study's
//    attack pay.
//    physics_dt_us 200: the physics runs with MuJoCo steps of 0.2 ms near contact and the
//    targets instead of 0.1 (it changes the runs: what it would save).
//  - BM_Run/<referee>/<end_ms>: Example 1 alone, the closed loop only (no replay, no limit).
//  - BM_Step/<referee>: one 1 ms simulation step of the judged world alone, arms apart.
// Run: build/referee_bench --benchmark_repetitions=5 --benchmark_report_aggregates_only=true
#include <benchmark/benchmark.h>

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include "engarde/io/study.hpp"
#include "engarde/simulation/physical_limit.hpp"
#include "engarde/simulation/physics_world.hpp"
#include "engarde/simulation/reached_meet.hpp"
#include "engarde/simulation/referee.hpp"
#include "engarde/simulation/study.hpp"
#include "engarde/simulation/simulator.hpp"

namespace {

engarde::Scenario scenario(bool physics, double end_ms) {
  return engarde::load_scenario(
      std::string(ENGARDE_SOURCE_DIR) + "/examples/example1.toml",
      {{"controller.solver", "\"sqp\""},
       {"sim.referee", physics ? "\"physics\"" : "\"touch\""},
       {"sim.end_ms", std::to_string(end_ms)}});
}

// The first ten runs of referee.toml's "rhe" variant, under the given referee.
std::vector<engarde::Scenario> attacks(bool physics, double end_ms, int count = 10) {
  const engarde::StudySpec spec = engarde::load_study(std::string(ENGARDE_SOURCE_DIR) + "/examples/referee.toml");
  engarde::StudySpec small = spec;
  small.generator.count = count;
  small.variants.clear();
  for (const engarde::StudyVariant& v : spec.variants)
    if (v.name == "rhe") small.variants.push_back(v);
  std::vector<engarde::Scenario> out;
  for (engarde::StudyRun& r : engarde::expand_study(small)) {
    r.scenario.sim.referee = physics ? engarde::Referee::kPhysics : engarde::Referee::kTouch;
    if (end_ms > 0) r.scenario.sim.end = end_ms * 1e-3;
    out.push_back(r.scenario);
  }
  return out;
}

double thread_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Paired: each attack's touch run, then its physics run, timed in thread CPU seconds (the
// machine is shared; wall time would count the other users), so a change of load between the
// two halves does not bias the ratio.
void BM_Paired(benchmark::State& state) {
  const double end_ms = static_cast<double>(state.range(0));
  const std::vector<engarde::Scenario> touch = attacks(false, std::max(0.0, end_ms));
  std::vector<engarde::Scenario> physics = attacks(true, std::max(0.0, end_ms));
  // physics_dt_us: the physics runs' fine MuJoCo step (sim.physics_dt_ms, default 100 us); a
  // longer one changes the runs (docs/referee.md, "Cost": a decision, not a default).
  for (engarde::Scenario& s : physics) s.sim.physics_dt = static_cast<double>(state.range(2)) * 1e-6;
  engarde::SimOptions o;
  o.record_trajectory = false;
  o.reuse_attack_facts = false;
  o.physical_limit = state.range(1) == 1;
  o.replay_undefended = state.range(1) != 2;  // 2: the closed loop only
  double cpu[2] = {0, 0}, simulated[2] = {0, 0}, cycles[2] = {0, 0}, world[2] = {0, 0}, wall[2] = {0, 0};
  double limit[2] = {0, 0};
  // Where the time goes, per run: SQP and QP iterations, the estimator's and the controller's
  // wall time, MuJoCo steps.
  double sqp[2] = {0, 0}, qp[2] = {0, 0}, est[2] = {0, 0}, rhc[2] = {0, 0}, steps[2] = {0, 0};
  for (auto _ : state) {
    for (size_t a = 0; a < touch.size(); ++a) {
      for (int k = 0; k < 2; ++k) {
        const double t0 = thread_cpu_seconds();
        const auto w0 = std::chrono::steady_clock::now();
        const engarde::RunResult r = engarde::simulate(k == 0 ? touch[a] : physics[a], o);
        // end_ms -1: the physics run is cut where the touch run ended (its first touch or hit),
        // so both simulate the same stretch and run the same cycles.
        if (k == 0 && end_ms < 0) physics[a].sim.end = r.end_time;
        cpu[k] += thread_cpu_seconds() - t0;
        wall[k] += std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
        simulated[k] += r.end_time;
        cycles[k] += static_cast<double>(r.cycles.size());
        world[k] += r.world_time;
        steps[k] += static_cast<double>(r.physics_steps);
        for (const engarde::CycleRecord& c : r.cycles) {
          sqp[k] += c.step.controller.iterations;
          qp[k] += c.step.controller.qp_iterations;
          est[k] += c.step.estimator.wall_time;
          rhc[k] += c.step.controller.wall_time;
        }
        if (r.limit) limit[k] += r.limit->wall_time;
        benchmark::DoNotOptimize(r.outcome);
      }
    }
  }
  const double n = static_cast<double>(touch.size() * state.iterations());
  state.counters["touch_cpu_ms"] = cpu[0] / n * 1e3;
  state.counters["physics_cpu_ms"] = cpu[1] / n * 1e3;
  state.counters["ratio"] = cpu[1] / cpu[0];
  state.counters["touch_sim_ms"] = simulated[0] / n * 1e3;
  state.counters["physics_sim_ms"] = simulated[1] / n * 1e3;
  state.counters["touch_cycles"] = cycles[0] / n;
  state.counters["physics_cycles"] = cycles[1] / n;
  state.counters["limit_wall_ms"] = limit[0] / n * 1e3;  // the touch run's limit
  state.counters["physics_limit_wall_ms"] = limit[1] / n * 1e3;
  // CPU per simulated millisecond (physics runs go on after the blades meet: a longer run),
  // and its ratio: what a millisecond of the judged world costs under each referee.
  state.counters["touch_cpu_per_sim_ms"] = cpu[0] / (simulated[0] * 1e3) * 1e3;
  state.counters["physics_cpu_per_sim_ms"] = cpu[1] / (simulated[1] * 1e3) * 1e3;
  state.counters["ratio_per_sim_ms"] = (cpu[1] / simulated[1]) / (cpu[0] / simulated[0]);
  // The judged world's own time (RunResult::world_time: building it, its steps, the undefended
  // replay; wall time, so on a shared machine read it against the same run's other counters).
  state.counters["touch_wall_ms"] = wall[0] / n * 1e3;
  state.counters["physics_wall_ms"] = wall[1] / n * 1e3;
  state.counters["touch_world_ms"] = world[0] / n * 1e3;
  state.counters["physics_world_ms"] = world[1] / n * 1e3;
  for (int k = 0; k < 2; ++k) {
    const std::string who = k == 0 ? "touch_" : "physics_";
    state.counters[who + "sqp_iters"] = sqp[k] / n;
    state.counters[who + "qp_iters"] = qp[k] / n;
    state.counters[who + "est_ms"] = est[k] / n * 1e3;
    state.counters[who + "rhc_ms"] = rhc[k] / n * 1e3;
  }
  state.counters["physics_mj_steps"] = steps[1] / n;
}
BENCHMARK(BM_Paired)
    ->ArgsProduct({{150, 0, -1}, {1, 0, 2}, {100}})
    ->ArgsProduct({{0, -1}, {1, 2}, {200}})
    ->ArgNames({"end_ms", "limit", "physics_dt_us"})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->UseRealTime();

// The physical limit alone (docs/limit.md) of the first N attacks of referee.toml under its
// referee (physics), without running any defender: how many are blockable, the median earliest
// block, and the acceleration bound it assumed (the first attack's). range(1) = 0
// assumes the velocity limits only, as before the acceleration bound; 1 the joint-by-joint
// acceleration box alone, as before the coupled bound; 2 both (the default).
void BM_LimitOfStudy(benchmark::State& state) {
  const std::vector<engarde::Scenario> runs = attacks(true, 0, static_cast<int>(state.range(0)));
  engarde::PhysicalLimitOptions o;
  o.acceleration = state.range(1) >= 1;
  o.coupled = state.range(1) == 2;
  int blockable = 0;
  double evaluations = 0, solves = 0, accel_cpu = 0;
  std::vector<double> earliest;
  engarde::AccelerationBound accel;
  for (auto _ : state) {
    blockable = 0;
    earliest.clear();
    for (const engarde::Scenario& s : runs) {
      o.reaction = engarde::default_reaction_time(s);
      const engarde::PhysicalLimit lim = engarde::physical_limit(s, engarde::undefended_hit_time(s), o);
      blockable += lim.blockable;
      evaluations += lim.evaluations;
      solves += lim.local_solves;
      const double t0 = thread_cpu_seconds();
      benchmark::DoNotOptimize(engarde::limit_acceleration(s, lim.horizon, o));
      accel_cpu += thread_cpu_seconds() - t0;
      if (lim.earliest_block) earliest.push_back(*lim.earliest_block);
      if (&s == &runs.front()) accel = lim.acceleration;
    }
  }
  std::sort(earliest.begin(), earliest.end());
  state.counters["attacks"] = static_cast<double>(runs.size());
  state.counters["evaluations"] = evaluations / static_cast<double>(runs.size());
  state.counters["solves"] = solves / static_cast<double>(runs.size());
  // CPU of limit_acceleration alone (once more after the limit: the per-scene part is cached)
  state.counters["acceleration_cpu_ms"] = accel_cpu / static_cast<double>(runs.size()) * 1e3;
  state.counters["blockable"] = blockable;
  state.counters["median_earliest_ms"] = earliest.empty() ? -1 : earliest[earliest.size() / 2] * 1e3;
  state.counters["servo_rate"] = accel.servo_rate;
  state.counters["lead_ms"] = accel.lead * 1e3;
  state.counters["bias_share"] = accel.bias_share;
  state.counters["servo_until_ms"] = accel.servo_until * 1e3;
  // The first attack's bound, rad/s^2: over the first stretch (5 ms of moving) and the last.
  for (size_t k : {size_t{0}, accel.qddot.size() - 1})
    for (int i = 0; i < 6 && k < accel.qddot.size(); ++i)
      state.counters[(k == 0 ? "first_qddot_" : "last_qddot_") + std::to_string(i + 1)] = accel.qddot[k][i];
}
BENCHMARK(BM_LimitOfStudy)
    ->ArgsProduct({{10, 200}, {0, 1, 2}})
    ->ArgNames({"attacks", "acceleration"})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

// The one-command search (sim.reach_samples, docs/limit.md) of the first ten attacks under
// physics, with range(0) samples: thread CPU per attack and per rollout, the median meeting and
// how many attacks it met. Medians and p99 come from the ten attacks of one run.
void BM_ReachedMeet(benchmark::State& state) {
  const std::vector<engarde::Scenario> runs = attacks(true, 0);
  const int samples = static_cast<int>(state.range(0));
  std::vector<double> cpu, meet;
  double rollouts = 0;
  for (auto _ : state) {
    cpu.clear();
    meet.clear();
    rollouts = 0;
    for (const engarde::Scenario& s : runs) {
      const double horizon = engarde::undefended_hit_time(s).value_or(s.sim.end);
      const double t0 = thread_cpu_seconds();
      const engarde::ReachedMeet r =
          engarde::reached_meet(s, engarde::default_reaction_time(s), horizon, samples);
      cpu.push_back(thread_cpu_seconds() - t0);
      rollouts += r.rollouts;
      if (r.meet) meet.push_back(*r.meet);
    }
  }
  auto at = [](std::vector<double> v, double q) {
    if (v.empty()) return -1.0;
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, static_cast<size_t>(q * static_cast<double>(v.size())))];
  };
  const double n = static_cast<double>(runs.size());
  state.counters["cpu_ms_per_attack_median"] = at(cpu, 0.5) * 1e3;
  state.counters["cpu_ms_per_attack_max"] = at(cpu, 1.0) * 1e3;
  double total = 0;
  for (double c : cpu) total += c;
  state.counters["cpu_ms_per_rollout"] = total / rollouts * 1e3;
  state.counters["rollouts_per_attack"] = rollouts / n;
  state.counters["met"] = static_cast<double>(meet.size());
  state.counters["median_meet_ms"] = at(meet, 0.5) * 1e3;
}
BENCHMARK(BM_ReachedMeet)->Arg(64)->Arg(256)->ArgName("samples")->Unit(benchmark::kMillisecond)->Iterations(1);

// The judged world alone: each of the ten attacks against a still defender up to its hit or
// sim.end (the undefended replay), in thread CPU time, building the world included, with every
// shortcut (off 0, the default; docs/referee.md, "Cost") or with one of them off: 1 collision
// detection at every step, 2 the motion bound (the DH check only), 3 the first stage at the
// start of a step, 4 the passive stage, 5 the lean model. None changes a state.
void BM_World(benchmark::State& state) {
  const std::vector<engarde::Scenario> runs = attacks(true, 0);
  engarde::PhysicsShortcuts c;
  switch (state.range(0)) {
    case 1: c.contact_skip = false; break;
    case 2: c.motion_bound = false; break;
    case 3: c.early_stage1 = false; break;
    case 4: c.passive_off = false; break;
    case 5: c.lean_model = false; break;
    default: break;
  }
  double cpu = 0, steps = 0;
  for (auto _ : state) {
    for (const engarde::Scenario& s : runs) {
      const double t0 = thread_cpu_seconds();
      engarde::PhysicsWorld w(s, engarde::PhysicsWorld::Stepping::kAdaptive, c);
      for (long k = 0; k * s.sim.dt < s.sim.end; ++k)
        if (w.advance(engarde::Vec6::Zero(), s.sim.dt).hit) break;
      cpu += thread_cpu_seconds() - t0;
      steps += static_cast<double>(w.fine_steps() + w.coarse_steps());
    }
  }
  const double n = static_cast<double>(runs.size() * state.iterations());
  state.counters["cpu_ms_per_run"] = cpu / n * 1e3;
  state.counters["steps_per_run"] = steps / n;
}
BENCHMARK(BM_World)->DenseRange(0, 5)->ArgName("off")->Unit(benchmark::kMillisecond)->Iterations(3);

void BM_Run(benchmark::State& state) {
  const engarde::Scenario s = scenario(state.range(0) == 1, static_cast<double>(state.range(1)));
  engarde::SimOptions o;
  o.replay_undefended = false;
  o.record_trajectory = false;
  double simulated = 0;
  for (auto _ : state) {
    const engarde::RunResult r = engarde::simulate(s, o);
    simulated = r.end_time;
    benchmark::DoNotOptimize(r.outcome);
  }
  state.counters["simulated_ms"] = simulated * 1e3;
  state.SetLabel(state.range(0) == 1 ? "physics" : "touch");
}
BENCHMARK(BM_Run)
    ->ArgsProduct({{0, 1}, {150, 400}})
    ->ArgNames({"physics", "end_ms"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void BM_Step(benchmark::State& state) {
  const engarde::Scenario s = scenario(state.range(0) == 1, 400);
  auto world = engarde::make_referee(s);
  const double dt = s.sim.dt;
  long k = 0;
  for (auto _ : state) {
    if (k * dt >= 0.1) {  // keep the arms in the first 100 ms of the attack
      state.PauseTiming();
      world = engarde::make_referee(s);
      k = 0;
      state.ResumeTiming();
    }
    benchmark::DoNotOptimize(world->advance(engarde::Vec6::Zero(), k * dt, dt));
    ++k;
  }
  state.SetLabel(state.range(0) == 1 ? "physics" : "touch");
}
BENCHMARK(BM_Step)->Arg(0)->Arg(1)->ArgName("physics")->Unit(benchmark::kMicrosecond);

}  // namespace
