#!/usr/bin/env bash
# Installs the Release build (build/, from scripts/setup.sh) into a scratch prefix, builds
# examples/drive_an_arm against it with find_package(engarde), as a user's own program would be,
# and runs it on Example 1. Fails if any step does or the program reports a bad command.
#   scripts/test-install.sh [PREFIX]        default: build-install/prefix
set -euo pipefail
cd "$(dirname "$0")/.."
prefix=$(realpath -m "${1:-build-install/prefix}")
consumer=build-install/drive_an_arm
rm -rf "$prefix" "$consumer"
cmake --install build --prefix "$prefix" >/dev/null
cmake -S examples/drive_an_arm -B "$consumer" -DCMAKE_BUILD_TYPE=Release \
  -DCMAKE_PREFIX_PATH="$prefix" >/dev/null
cmake --build "$consumer" -j"$(nproc 2>/dev/null || echo 2)" >/dev/null
out=$("$consumer/drive_an_arm" examples/example1.toml controller.solver='"sqp"')
echo "$out" | tail -1 | sed 's/^/test-install: /'
echo "$out" | tail -1 | grep -Eq "^[1-9][0-9]* cycles, .*; 0 commands out of bounds$"
echo "test-install: find_package(engarde) from $prefix works"
