#!/usr/bin/env bash
# Runs every libFuzzer target of a fuzz build on its checked-in seed corpus for SECONDS each (default 5).
# New inputs go to a scratch directory, never into the repository; a crash leaves its input in
# BUILD/fuzz-artifacts/ and makes the script fail. Usage: tests/fuzz/run.sh [BUILD] [SECONDS]
set -euo pipefail
cd "$(dirname "$0")/../.."
build=${1:-build-fuzz}
seconds=${2:-5}
artifacts="$build/fuzz-artifacts"
mkdir -p "$artifacts"
# The scratch folder (new inputs, each target's log) goes at the end, unless a target failed or
# METABENCH_KEEP_TEST_DIRS=1 (tests/system/README.md, "Test folders").
scratch=$(mktemp -d "${TMPDIR:-/tmp}/metabench-fuzz-XXXXXX")
keep=${METABENCH_KEEP_TEST_DIRS:-0}
cleanup() {
  if [ "$keep" = 1 ]; then
    echo "fuzz: kept scratch folder $scratch" >&2
  else
    rm -rf "$scratch"
  fi
}
trap cleanup EXIT

failed=()
for corpus in tests/drivers/fuzz/corpus/* tests/fuzz/corpus/*; do
  name=$(basename "$corpus")
  fuzzer="$build/tests/fuzz_$name"
  if [ ! -x "$fuzzer" ]; then
    echo "fuzz: $fuzzer is missing (build the 'fuzzers' target with -DMETABENCH_FUZZ=ON)" >&2
    exit 1
  fi
  mkdir -p "$scratch/$name"
  log="$scratch/$name.log"
  if "$fuzzer" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
      -artifact_prefix="$artifacts/$name-" "$scratch/$name" "$corpus" >"$log" 2>&1; then
    runs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
    echo "fuzz_$name: ${runs:-?} inputs in ${seconds} s, no crash"
  else
    echo "fuzz_$name: FAILED (input saved under $artifacts/$name-*):" >&2
    grep -E "ERROR|SUMMARY|runtime error|deadly signal|Test unit written" "$log" | head -20 >&2 || tail -20 "$log" >&2
    failed+=("$name")
  fi
done
if [ ${#failed[@]} -gt 0 ]; then
  keep=1
  echo "fuzz: ${#failed[@]} target(s) failed: ${failed[*]}" >&2
  exit 1
fi
