#!/usr/bin/env bash
# The safety filter's cost (docs/spec.md "The safety filter"): its time per agent per tick
# with 0, 1 and 8 sensed vehicles, by what it did (the law's input untouched, the program
# solved, the fallback), then lockstep ticks/s of a 32-follower random swarm without and
# with the filter, alternating, in this one run. Prints the figures as JSON and keeps them
# in target/bench-safety/safety.json.
#
#   scripts/bench-safety.sh [--calls 200000] [--rounds 3] [--seconds 10]
#
# A benchmark, not a test: it prints figures.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
"$here/scripts/setup.sh" >&2
build swarm bench
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
target/release/bench safety "$@"
