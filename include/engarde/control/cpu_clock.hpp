#pragma once
/// @file cpu_clock.hpp
/// @brief A std::chrono clock of the calling thread's CPU time (CLOCK_THREAD_CPUTIME_ID), for
/// the controller's time limit (controller.max_cpu_time_ms). CPU time, not wall time: a solve
/// on a loaded machine (other processes, a parallel study) then reaches the same point before
/// its limit as on an idle one, so a scenario gives the same result wherever it runs. The
/// standard library has no thread CPU clock; this is the few lines one needs.
#include <chrono>
#include <ctime>

namespace engarde {

struct ThreadCpuClock {
  using duration = std::chrono::nanoseconds;
  using rep = duration::rep;
  using period = duration::period;
  using time_point = std::chrono::time_point<ThreadCpuClock>;
  static constexpr bool is_steady = true;
  static time_point now() noexcept {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return time_point(duration(static_cast<rep>(ts.tv_sec) * 1000000000 + ts.tv_nsec));
  }
};

}  // namespace engarde
