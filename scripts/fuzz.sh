#!/usr/bin/env bash
# Runs the libFuzzer targets (fuzz/) for SECONDS each (default 30), side by side, each on a copy
# of its seed corpus (fuzz/corpus/<target>/; the copy, with what the run adds, stays in
# build-asan/corpus/). The targets are built with clang, ASan and UBSan in the sanitizer tree
# build-asan/ by scripts/sanitize.sh, called here without its tests (nothing is rebuilt when it
# is current).
# A crash leaves its input in build-asan/ and makes the script fail.
#   scripts/fuzz.sh [SECONDS]            FUZZ_JOBS=N sets the build's parallel jobs (default: cores)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=${1:-30}
build=build-asan

JOBS=${FUZZ_JOBS:-$(nproc 2>/dev/null || echo 2)} scripts/sanitize.sh --no-tests

export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1
export UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
# The two targets run side by side, one per core (SECONDS each, SECONDS of wall time in all).
targets=(scenario frames)
pids=()
for target in "${targets[@]}"; do
  corpus="$build/corpus/$target"
  mkdir -p "$corpus"
  cp -n fuzz/corpus/"$target"/* "$corpus"/ 2>/dev/null || true
  echo "fuzz: ${target}_fuzzer for ${seconds} s"
  (cd "$build" && "./${target}_fuzzer" -max_total_time="$seconds" -print_final_stats=1 \
     -artifact_prefix="./${target}_" "corpus/$target" >"${target}_fuzzer.log" 2>&1) &
  pids+=($!)
done
status=0
for i in "${!targets[@]}"; do
  target=${targets[$i]}
  log="$build/${target}_fuzzer.log"
  if ! wait "${pids[$i]}"; then
    status=1
    echo "fuzz: ${target}_fuzzer FAILED; see $log and $build/${target}_crash-*"
    tail -40 "$log"
  fi
  # libFuzzer's final statistics: executions, rate, corpus size.
  grep -E "stat::number_of_executed_units|stat::average_exec_per_sec|stat::new_units_added|stat::peak_rss_mb" "$log" |
    sed "s/^/fuzz: ${target}: /" || true
  grep -E "^#[0-9]+ +DONE" "$log" | tail -1 | sed "s/^/fuzz: ${target}: /" || true
done
exit $status
