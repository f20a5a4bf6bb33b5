#pragma once
// The controller's inputs along a closed loop in which the defender knows the attacker's true
// state (defender.mode = "oracle"), as the simulator runs it: the states the benchmarks time the
// RHC on.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "engarde/control/rhc.hpp"
#include "engarde/io/scenario.hpp"
#include "engarde/simulation/simulator.hpp"

namespace engarde::bench {

inline std::vector<RhcInput> oracle_inputs(Scenario sc, const ControllerSettings& controller) {
  sc.defender.mode = DefenderMode::kOracle;
  sc.controller = controller;
  SimOptions o;
  o.replay_undefended = false;
  const RunResult r = simulate(sc, o);
  std::vector<RhcInput> inputs;
  size_t row = 0;
  for (const CycleRecord& c : r.cycles) {
    const double t = c.step.time;
    while (row + 1 < r.trajectory.size() && r.trajectory[row].t < t - 0.5 * sc.sim.dt) ++row;
    RhcInput in;
    in.time = t;
    in.q_defender = r.trajectory[row].qd;
    in.q_attacker = sc.attacker_q(t);
    in.qdot_attacker = sc.attack_qdot(t);
    inputs.push_back(in);
  }
  return inputs;
}

/// Example 1's oracle closed loop, built once per benchmark binary.
struct Example1 {
  Scenario sc = load_scenario(ENGARDE_SOURCE_DIR "/examples/example1.toml");
  std::vector<RhcInput> inputs;
  Example1() {
    ControllerSettings c = sc.controller;
    c.max_cpu_time = 100.0;
    inputs = oracle_inputs(sc, c);
  }
};

inline Example1& example1() {
  static Example1 f;
  return f;
}

/// Warm solves as in the loop: each timed solve of inputs[i] starts from the plan of inputs[i-1]
/// (solved untimed first, from a reset controller). `n` walks the inputs across calls.
inline void time_warm_solves(benchmark::State& st, Rhc& rhc, const std::vector<RhcInput>& inputs,
                             size_t& n, RhcSummary* s) {
  for (auto _ : st) {
    st.PauseTiming();
    const size_t i = n++ % (inputs.size() - 1) + 1;
    rhc.reset();
    rhc.solve(inputs[i - 1], s);
    st.ResumeTiming();
    rhc.solve(inputs[i], s);
  }
}

/// The 99th percentile of a sample (nearest rank).
inline double p99(const std::vector<double>& v) {
  std::vector<double> s = v;
  std::sort(s.begin(), s.end());
  return s[std::min(s.size() - 1, static_cast<size_t>(0.99 * (s.size() - 1) + 0.5))];
}

/// `b` with every solve one repetition, `repetitions` of them, so that the median and p99
/// aggregates (reported alone) are over single solves, in ms of real time.
inline benchmark::internal::Benchmark* single_solves(benchmark::internal::Benchmark* b, int repetitions) {
  return b->Iterations(1)
      ->Repetitions(repetitions)
      ->ReportAggregatesOnly(true)
      ->ComputeStatistics("p99", p99)
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime();
}

}  // namespace engarde::bench
