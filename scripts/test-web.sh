#!/usr/bin/env bash
# Browser test of the 3-D replay: write Example 1's replay with the built engarde (BUILD, default
# build/), open it in headless Chromium through playwright-core, and fail on console errors,
# network requests, or a slider that does not change the scene (web/test/replay.test.mjs).
# Needs scripts/setup-web.sh first.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${BUILD:-build}
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
"$build/engarde" run examples/example1.toml --out "$out" --html >/dev/null
test -s "$out/replay.html"
node web/test/replay.test.mjs "$out/replay.html"
