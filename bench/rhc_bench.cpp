// One RHC solve (paper eq. (rhc), IPOPT) from states taken along Example 1's oracle closed loop,
// warm-started from the previous cycle's plan and cold (from standing still), and the cost of
// one full set of NLP evaluations (what IPOPT asks of us per iteration) for comparison.
// The argument is RhcOptions::reoptimize: /1 reuses IPOPT's algorithm objects between solves
// (ReOptimizeTNLP, the default), /0 rebuilds them every run (OptimizeTNLP).
//
//   build/rhc_bench --benchmark_counters_tabular=true --benchmark_enable_random_interleaving=true
//
// (any build with ENGARDE_BUILD_BENCHMARKS=ON, the default, has it; random interleaving runs
// the repetitions of /0 and /1 in random order, so both see the same load.)
// Every solve is one repetition, so the median and p99 aggregates are over single solves:
// 1000 of them, so p99 is the 10th-largest sample (it was the 2nd with 120).
// ENGARDE_BENCH_REPETITIONS=N sets another count, e.g. for an instruction count that the
// machine's load cannot disturb:
//
//   export ENGARDE_BENCH_REPETITIONS=10
//   valgrind --tool=callgrind build/rhc_bench --benchmark_filter=Cold/1
//
// (then Cold/0, and both with 20 repetitions: the differences give the instructions per solve).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cstdlib>
#include <memory>
#include <utility>
#include <vector>

#include "engarde/control/rhc.hpp"
#include "engarde/control/rhc_problem.hpp"
#include "oracle_inputs.hpp"

namespace {

using namespace engarde;

using Fixture = bench::Example1;
Fixture& fixture() { return bench::example1(); }

int repetitions() {
  const char* e = std::getenv("ENGARDE_BENCH_REPETITIONS");
  return e && std::atoi(e) > 0 ? std::atoi(e) : 1000;
}

// One controller per value of RhcOptions::reoptimize, for warm and for cold solves, kept across
// repetitions (as in the loop).
Rhc& controller(bool reoptimize, bool cold) {
  Fixture& f = fixture();
  static std::unique_ptr<Rhc> rhc[2][2];
  std::unique_ptr<Rhc>& r = rhc[cold][reoptimize];
  if (!r) {
    RhcOptions o;
    o.reoptimize = reoptimize;
    // The deadline lifted, so that neither the load nor valgrind cuts a solve short.
    ControllerSettings c = f.sc.controller;
    c.max_cpu_time = 100.0;
    r = std::make_unique<Rhc>(f.sc.scene, c, o);
  }
  return *r;
}

// One solve per repetition with the controller of RhcOptions::reoptimize = st.range(0), the
// inputs walked across repetitions. Warm: solve the previous state (untimed) so the timed solve
// starts from its plan shifted by T_int, as in the loop. Cold: from standing still.
void time_solves(benchmark::State& st, bool cold) {
  Fixture& f = fixture();
  const bool reoptimize = st.range(0) != 0;
  Rhc& rhc = controller(reoptimize, cold);
  static size_t counter[2][2] = {{1, 1}, {0, 0}};  // [cold][reoptimize]
  size_t& n = counter[cold][reoptimize];
  RhcSummary s;
  if (cold) {
    for (auto _ : st) rhc.solve_cold(f.inputs[n++ % f.inputs.size()], &s);
  } else {
    bench::time_warm_solves(st, rhc, f.inputs, n, &s);
  }
  st.counters["iterations"] = s.iterations;
  st.counters["optimal"] = s.status == RhcStatus::kOptimal;
}

void BM_RhcSolveWarm(benchmark::State& st) { time_solves(st, false); }
void BM_RhcSolveCold(benchmark::State& st) { time_solves(st, true); }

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

[[maybe_unused]] const bool kRegistered = [] {
  for (const auto& [name, fn] : {std::pair{"BM_RhcSolveWarm", &BM_RhcSolveWarm}, {"BM_RhcSolveCold", &BM_RhcSolveCold}})
    bench::single_solves(benchmark::RegisterBenchmark(name, fn)->Arg(0)->Arg(1), repetitions());
  return true;
}();
BENCHMARK(BM_NlpEvaluations)->Unit(benchmark::kMicrosecond);

}  // namespace
