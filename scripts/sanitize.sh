#!/usr/bin/env bash
# The sanitizer build: every test, the CLI and the libFuzzer targets in one clang tree,
# build-asan/, with AddressSanitizer and UndefinedBehaviorSanitizer, -Werror, and libFuzzer's
# coverage instrumentation (so scripts/fuzz.sh links its targets against the same library; the
# coverage leaves out Eigen's templates, fuzz/coverage_ignorelist.txt says why).
# Then runs the test suite in it, unless --no-tests. Installs clang and its sanitizer runtimes
# (Debian 12: clang, libclang-rt-14-dev) if missing.
#   scripts/sanitize.sh [--no-tests]     JOBS=N sets the build's parallel jobs (default: cores)
#
# Why clang, -O1 and -g1: the estimators' Ceres and Eigen code made GCC 12 with sanitizers, -O2
# and full debug info take 129 s of CPU for src/estimation/ekf.cpp alone (Release: 16 s);
# clang with -O1 -g1 takes 36 s, and -g1 still gives file and line in every sanitizer report.
set -euo pipefail
cd "$(dirname "$0")/.."
run_tests=1
[ "${1:-}" = "--no-tests" ] && run_tests=0
build=build-asan

packages=(clang libclang-rt-14-dev)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "sanitize: installing ${missing[*]}"
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
  -DCMAKE_CXX_FLAGS_RELWITHDEBINFO="-O1 -g1" \
  -DCMAKE_CXX_FLAGS="-fsanitize=fuzzer-no-link -fsanitize-coverage-ignorelist=$PWD/fuzz/coverage_ignorelist.txt" \
  -DENGARDE_SANITIZE=ON -DENGARDE_WERROR=ON -DENGARDE_BUILD_FUZZERS=ON \
  -DENGARDE_BUILD_BENCHMARKS=OFF >/dev/null
jobs=${JOBS:-$(nproc 2>/dev/null || echo 2)}
cmake --build "$build" -j"$jobs"

if ((run_tests)); then
  ASAN_OPTIONS=detect_leaks=1 UBSAN_OPTIONS=print_stacktrace=1 \
    ctest --test-dir "$build" --output-on-failure -j"$(nproc 2>/dev/null || echo 2)"
fi
