#!/usr/bin/env bash
# The sanitizer build of the tests: build-asan/, GCC with AddressSanitizer and
# UndefinedBehaviorSanitizer, -Werror, then the test suite in it (unless --no-tests).
#   scripts/sanitize.sh [--no-tests]     JOBS=N sets the build's parallel jobs (default: cores)
#
# A clang tree at -O1 -g1 that also builds the fuzz targets would build about 3x faster (GCC 12
# with sanitizers, -O2 -g takes 129 s of CPU for src/estimation/ekf.cpp, clang -O1 -g1 36 s),
# but three estimator and simulator tests came out differently there (the RHE's median error
# above the EKF's on the noisy test data); until that is understood the tests run under GCC.
set -euo pipefail
cd "$(dirname "$0")/.."
run_tests=1
[ "${1:-}" = "--no-tests" ] && run_tests=0
build=build-asan
jobs=${JOBS:-$(nproc 2>/dev/null || echo 2)}

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DENGARDE_SANITIZE=ON \
  -DENGARDE_WERROR=ON -DENGARDE_BUILD_BENCHMARKS=OFF >/dev/null
cmake --build "$build" -j"$jobs"

if ((run_tests)); then
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
    ctest --test-dir "$build" --output-on-failure -j"$jobs"
fi
