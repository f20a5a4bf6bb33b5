// One RHC solve (paper eq. (rhc), IPOPT) from states taken along Example 1's oracle closed loop,
// warm-started from the previous cycle's plan and cold (from standing still), and the cost of
// one full set of NLP evaluations (what IPOPT asks of us per iteration) for comparison.
//
//   build-ctl/rhc_bench --benchmark_counters_tabular=true
//
// Every solve is one repetition, so the median and p99 aggregates are over single solves.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <vector>

#include "engarde/control/rhc.hpp"
#include "engarde/control/rhc_problem.hpp"
#include "../tests/rhc_support.hpp"

namespace {

using namespace engarde;

struct Fixture {
  Scenario sc = load_scenario(ENGARDE_SOURCE_DIR "/examples/example1.toml");
  std::vector<RhcInput> inputs;
  Fixture() {
    ControllerSettings c = sc.controller;
    c.max_cpu_time = 10.0;
    const auto r = test::run_oracle(sc, c, sc.defender.t_int);
    for (size_t i = 0; i < r.q_defender.size(); ++i) {
      inputs.push_back(test::oracle_input(sc, i * sc.defender.t_int, r.q_defender[i]));
    }
  }
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

double p99(const std::vector<double>& v) {
  std::vector<double> s = v;
  std::sort(s.begin(), s.end());
  return s[std::min(s.size() - 1, static_cast<size_t>(0.99 * (s.size() - 1) + 0.5))];
}

// Warm: solve the previous state (untimed) so the timed solve starts from its plan shifted by
// T_int, as in the loop.
void BM_RhcSolveWarm(benchmark::State& st) {
  Fixture& f = fixture();
  static Rhc rhc(f.sc.scene, f.sc.controller, f.sc.defender.t_int);
  static size_t n = 1;
  RhcSummary s;
  for (auto _ : st) {
    st.PauseTiming();
    const size_t i = n++ % (f.inputs.size() - 1) + 1;
    rhc.reset();
    rhc.solve(f.inputs[i - 1], &s);
    st.ResumeTiming();
    rhc.solve(f.inputs[i], &s);
  }
  st.counters["iterations"] = s.iterations;
  st.counters["optimal"] = s.status == RhcStatus::kOptimal;
}

void BM_RhcSolveCold(benchmark::State& st) {
  Fixture& f = fixture();
  static Rhc rhc(f.sc.scene, f.sc.controller, f.sc.defender.t_int);
  static size_t n = 0;
  RhcSummary s;
  for (auto _ : st) {
    rhc.solve_cold(f.inputs[n++ % f.inputs.size()], &s);
  }
  st.counters["iterations"] = s.iterations;
  st.counters["optimal"] = s.status == RhcStatus::kOptimal;
}

// One IPOPT iteration's worth of our own work: cost, gradient, rows, Jacobian, Hessian.
void BM_NlpEvaluations(benchmark::State& st) {
  Fixture& f = fixture();
  RhcProblem p(f.sc.scene, f.sc.controller);
  p.set_state(f.inputs[3]);
  std::vector<double> x(p.num_variables()), g(p.num_variables()), c(p.num_constraints()),
      jac(p.nnz_jacobian()), hes(p.nnz_hessian()), lambda(p.num_constraints(), 0.1);
  p.x_from_commands(std::vector<Vec6>(p.steps(), Vec6::Constant(0.1)), x.data());
  double fx = 0.0;
  for (auto _ : st) {
    x[0] += 1e-12;  // a new point each time, so the kinematics cache is refreshed
    p.cost(x.data(), &fx);
    p.cost_gradient(x.data(), g.data());
    p.constraints(x.data(), c.data());
    p.jacobian_values(x.data(), jac.data());
    p.lagrangian_hessian(x.data(), 1.0, lambda.data(), hes.data());
    benchmark::DoNotOptimize(hes.data());
  }
}

BENCHMARK(BM_RhcSolveWarm)
    ->Iterations(1)
    ->Repetitions(120)
    ->ReportAggregatesOnly(true)
    ->ComputeStatistics("p99", p99)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_RhcSolveCold)
    ->Iterations(1)
    ->Repetitions(120)
    ->ReportAggregatesOnly(true)
    ->ComputeStatistics("p99", p99)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();
BENCHMARK(BM_NlpEvaluations)->Unit(benchmark::kMicrosecond);

}  // namespace
