#pragma once
// Per-call times for the benchmarks that report percentiles over single calls, as counters:
// Google Benchmark's own statistics are over repetition means, not over single calls.
#include <benchmark/benchmark.h>

#include <time.h>

#include <algorithm>
#include <string>
#include <vector>

namespace engarde::bench {

/// The calling thread's CPU time, s.
inline double thread_cpu_s() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/// Times of single calls, s (the first 2^20 kept), reported as the counters `name`_p50_us and
/// `name`_p99_us: the samples at ranks n / 2 and 0.99 n of the n sorted.
class Samples {
 public:
  Samples() { v_.reserve(kMax); }
  void add(double s) {
    if (v_.size() < kMax) v_.push_back(s);
  }
  void report(benchmark::State& state, const std::string& name) const {
    if (v_.empty()) return;
    std::vector<double> v = v_;
    std::sort(v.begin(), v.end());
    state.counters[name + "_p50_us"] = 1e6 * v[v.size() / 2];
    state.counters[name + "_p99_us"] = 1e6 * v[std::min(v.size() - 1, static_cast<size_t>(0.99 * v.size()))];
  }

 private:
  static constexpr size_t kMax = 1u << 20;
  std::vector<double> v_;
};

}  // namespace engarde::bench
