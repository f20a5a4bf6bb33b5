// The real-time SQP (rhc_sqp.hpp) and its QP (qp_block_tridiagonal.hpp) in isolation, on the
// states along Example 1's oracle closed loop, beside IPOPT warm on the same states
// (bench/rhc_bench.cpp). The whole cycle on a study is measured by `engarde bench`
// (docs/performance.md).
//
//   build-rt/rhc_sqp_bench --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <algorithm>
#include <vector>

#include "engarde/control/rhc.hpp"
#include "oracle_inputs.hpp"

namespace {

using namespace engarde;

using Fixture = bench::Example1;
Fixture& fixture() { return bench::example1(); }

// Warm: the previous state solved first (untimed), so the timed solve starts from its plan.
void BM_SqpSolveWarm(benchmark::State& st) {
  Fixture& f = fixture();
  ControllerSettings c = f.sc.controller;
  c.solver = RhcSolver::kSqp;
  static Rhc rhc(f.sc.scene, c);
  static size_t n = 1;
  RhcSummary s;
  bench::time_warm_solves(st, rhc, f.inputs, n, &s);
  st.counters["iterations"] = s.iterations;
  st.counters["qp_iterations"] = s.qp_iterations;
}

// One QP of the controller's shape: 20 nodes, 9 rows per node, speed-like coupling rows.
void BM_QpSolve(benchmark::State& st) {
  const int N = 20;
  BlockTridiagonalQp qp(N, 15 * N);
  for (int k = 0; k < N; ++k) {
    qp.H_diag[k] = 2.0 * Mat6::Identity();
    qp.g[k] = Vec6::LinSpaced(-1.0, 1.0);
    qp.x_lo[k] = Vec6::Constant(-0.5);
    qp.x_hi[k] = Vec6::Constant(0.5);
  }
  for (int r = 0; r < 15 * N; ++r) {
    auto& R = qp.rows[r];
    R.block = r / 15;
    if (r % 15 < 6) {  // speed rows: one joint, two nodes
      R.a = Vec6::Zero();
      R.a[r % 15] = -200.0;
      R.next = R.block + 1 < N;
      R.b = Vec6::Zero();
      R.b[r % 15] = 200.0;
      R.lo = -30.0;
      R.hi = 30.0;
    } else {  // plane and box rows: dense, elastic
      R.a = Vec6::LinSpaced(100.0 * (r % 7 - 3), 50.0);
      R.lo = -20.0;
      R.hi = r % 2 ? 1e19 : 300.0;
      R.weight = 1e3;
    }
  }
  QpSummary s;
  for (auto _ : st) s = qp.solve({});
  st.counters["iterations"] = s.iterations;
}

[[maybe_unused]] benchmark::internal::Benchmark* const kWarm =
    bench::single_solves(benchmark::RegisterBenchmark("BM_SqpSolveWarm", BM_SqpSolveWarm), 120);
BENCHMARK(BM_QpSolve)->Unit(benchmark::kMicrosecond);

}  // namespace
