#!/usr/bin/env bash
# Runs every fuzz target over its seed corpus for SECONDS each (default 30), on a copy
# of the corpus, so tests/data/fuzz stays as committed. Exit code 1 when any target
# crashes, leaks, trips a sanitizer or times out; its reproducer is kept in WORK_DIR.
#   tests/fuzz/run.sh BUILD_DIR [SECONDS] [WORK_DIR]
# Build first: cmake --preset fuzz && cmake --build --preset fuzz
set -euo pipefail
build=${1:?usage: tests/fuzz/run.sh BUILD_DIR [SECONDS] [WORK_DIR]}
seconds=${2:-30}
work=${3:-$(mktemp -d "${TMPDIR:-/tmp}/gpmpc-fuzz-run-XXXXXX")}
source_dir=$(cd "$(dirname "$0")/../.." && pwd)
export ASAN_OPTIONS=${ASAN_OPTIONS:-detect_leaks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
failed=0
for corpus in "$source_dir"/tests/data/fuzz/*/; do
  name=$(basename "$corpus")
  binary="$build/fuzz/fuzz_$name"
  if [ ! -x "$binary" ]; then echo "fuzz: no target $binary" >&2; failed=1; continue; fi
  mkdir -p "$work/$name/corpus"
  cp "$corpus"* "$work/$name/corpus/"
  log="$work/$name/log.txt"
  if "$binary" -max_total_time="$seconds" -timeout=20 -rss_limit_mb=2048 -print_final_stats=1 \
       -artifact_prefix="$work/$name/" "$work/$name/corpus" > "$log" 2>&1; then
    runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | grep -o '[0-9]*$' || echo "?")
    echo "fuzz_$name: $runs executions in $seconds s, no crash"
  else
    echo "fuzz_$name: FAILED (log and reproducer in $work/$name/)" >&2
    tail -30 "$log" >&2
    failed=1
  fi
done
exit $failed
