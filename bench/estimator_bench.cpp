// Estimator timings (SPEC 5, real time): one RHE solve on the 10-frame window of Example 1
// ending at 45 ms (both points seen in every frame), warm-started as the defender does it
// (from the solve T_int = 15 ms earlier) and cold (from the prior); one EKF update (one frame
// fused, then predicted). Run with --benchmark_repetitions=30 for median and spread.
#include <benchmark/benchmark.h>

#include <random>
#include <vector>

#include "cpu_samples.hpp"
#include "engarde/estimation/ekf.hpp"
#include "engarde/estimation/rhe.hpp"
#include "engarde/io/scenario.hpp"

namespace {

using namespace engarde;

constexpr double kT = 0.045;

std::vector<Frame> frames_of(const Scenario& s, double noise_px) {
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, noise_px);
  std::vector<Frame> out;
  for (int k = 0; k * s.camera.frame_period <= kT + 1e-9; ++k) {
    Frame f;
    f.time = k * s.camera.frame_period;
    f.q_defender = s.defender_q0;
    f.pixels = observe_attacker(s.scene, s.defender_q0, s.attacker_q(f.time));
    f.pixels.tip += Vec2(n(rng), n(rng));
    f.pixels.base += Vec2(n(rng), n(rng));
    out.push_back(f);
  }
  return out;
}

using bench::Samples;
using bench::thread_cpu_s;

Scenario example1() { return load_scenario(ENGARDE_SOURCE_DIR "/examples/example1.toml"); }

// Times est.update(kT) after `prepare` (untimed): per-update percentiles (us) of the thread CPU
// time and of the summary's wall time, and the Ceres iterations per update.
template <class Prepare>
void time_updates(benchmark::State& state, RheEstimator& est, Prepare prepare) {
  EstimatorSummary sum;
  int iterations = 0;
  Samples cpu, wall;
  for (auto _ : state) {
    prepare();
    const double c0 = thread_cpu_s();
    benchmark::DoNotOptimize(est.update(kT, &sum));
    cpu.add(thread_cpu_s() - c0);
    wall.add(sum.wall_time);
    iterations += sum.iterations;
  }
  cpu.report(state, "cpu");
  wall.report(state, "wall");
  state.counters["ceres_iterations"] =
      benchmark::Counter(iterations, benchmark::Counter::kAvgIterations);
  if (sum.status != EstimatorStatus::kSolved) state.SkipWithError("RHE did not solve");
}

void BM_RheWarm(benchmark::State& state) {
  const Scenario s = example1();
  RheEstimator est(s.scene, RheOptions::FromSettings(s.estimator, s.camera));
  const std::vector<Frame> frames = frames_of(s, 1.0);
  EstimatorSummary sum;
  for (const Frame& f : frames) {
    est.add_frame(f);
    if (f.time >= kT - 0.015 - 1e-9) break;
  }
  est.update(kT - 0.015, &sum);  // the previous cycle's solve
  const RheEstimator::Vector12 prev = est.solution();
  for (const Frame& f : frames)
    if (f.time > kT - 0.015 + 1e-9) est.add_frame(f);
  time_updates(state, est, [&] {
    est.set_warm_start(kT - 0.015 - s.estimator.t_obs, prev.head<6>(), prev.tail<6>());
  });
}
BENCHMARK(BM_RheWarm)->Unit(benchmark::kMicrosecond);

void BM_RheCold(benchmark::State& state) {
  const Scenario s = example1();
  RheEstimator est(s.scene, RheOptions::FromSettings(s.estimator, s.camera));
  for (const Frame& f : frames_of(s, 1.0)) est.add_frame(f);
  time_updates(state, est, [&] { est.reset(); });
}
BENCHMARK(BM_RheCold)->Unit(benchmark::kMicrosecond);

// Arg: relinearisations per frame, 1 the textbook EKF, 3 the iterated one (the default), timed
// in the same run so that their ratio is this machine's.
void BM_EkfUpdate(benchmark::State& state) {
  Scenario s = example1();
  s.estimator.ekf_iterations = static_cast<int>(state.range(0));
  EkfEstimator est(s.scene, EkfOptions::FromSettings(s.estimator, s.camera));
  const std::vector<Frame> frames = frames_of(s, 1.0);
  EstimatorSummary sum;
  // The pixels cycle through the 10 frames while the clock runs on: timing, not accuracy.
  double t = 0.0;
  size_t k = 0;
  Samples cpu, wall;
  for (auto _ : state) {
    Frame f = frames[k++ % frames.size()];
    t += s.camera.frame_period;
    f.time = t;
    const double c0 = thread_cpu_s();
    est.add_frame(f);
    benchmark::DoNotOptimize(est.update(t, &sum));
    cpu.add(thread_cpu_s() - c0);
    wall.add(sum.wall_time);
  }
  cpu.report(state, "cpu");
  wall.report(state, "wall");
}
BENCHMARK(BM_EkfUpdate)->Arg(1)->Arg(3)->Unit(benchmark::kMicrosecond);

}  // namespace
