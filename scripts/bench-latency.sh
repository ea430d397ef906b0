#!/usr/bin/env bash
# Communication latency and swarm scaling, with baselines measured in the same run:
#
#   scripts/bench-latency.sh [--quick] [--out FILE.json] [more bench options]
#
# Writes the JSON (default bench.json) and regenerates BENCHMARKS.md. --quick takes under
# two minutes. Not part of the test suite (a benchmark is not a test).
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$here"
"$here/scripts/setup.sh" >&2
cargo build --release --quiet --bins
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
out=bench.json
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out=$2; shift ;;
    *) args+=("$1") ;;
  esac
  shift
done
export BENCH_DATE
BENCH_DATE=$(date -u '+%Y-%m-%d %H:%M UTC')
export BENCH_COMMAND="scripts/bench-latency.sh${args[*]:+ ${args[*]}}"
target/release/bench --out "$out" --markdown "$here/BENCHMARKS.md" "${args[@]}"
