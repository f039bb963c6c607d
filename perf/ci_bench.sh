#!/usr/bin/env bash
# Short CI benchmark (< 1 minute on the 2-core build machine): the kernels and
# one step of the rheology jet during impact, as Google Benchmark JSON on
# stdout. Usage: perf/ci_bench.sh [BUILD_DIR]   (default: build)
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$here/build}"
b="$build/bench"
for x in bm_contact bm_ab2 bm_step; do
  [ -x "$b/$x" ] || { echo "perf/ci_bench.sh: $b/$x not built (cmake --build $build --target $x)" >&2; exit 2; }
done
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
# Sizes and times kept small; bm_step builds its t ~ 40 state once (~5 s).
"$b/bm_contact" --benchmark_filter='/1024$' --benchmark_min_time=0.1 --benchmark_format=json >"$tmp/contact.json"
"$b/bm_ab2" --benchmark_filter='/5000$|Drift' --benchmark_min_time=0.1 --benchmark_format=json >"$tmp/ab2.json"
"$b/bm_step" --benchmark_filter='rigid_jet:1' --benchmark_min_time=0.3 --benchmark_format=json >"$tmp/step.json"
# A cache line's round trip between two threads (ns): on a shared VM the host
# moves the two vCPUs near each other (~90 ns) or apart (~400 ns), and the
# 2-thread step's figure follows it (perf/STEP.md, fifteenth session).
round_trip=null
[ -x "$b/micro_core_to_core" ] && round_trip="$("$b/micro_core_to_core")"
# One JSON document: {"contact": ..., "ab2": ..., "step": ..., "core_round_trip_ns": ...}
printf '{"contact": '; cat "$tmp/contact.json"; printf ', "ab2": '; cat "$tmp/ab2.json"
printf ', "step": '; cat "$tmp/step.json"; printf ', "core_round_trip_ns": %s}\n' "$round_trip"
