#!/usr/bin/env bash
# A large swarm in real time at 1 kHz, commanding every tick against a longer
# `[laws] control_period` (default 10 ms): missed commands, CPU seconds of all processes,
# the machine's context switches per second, and each run's final error next to its own
# in-process reference, both measured in this one run.
#
#   scripts/bench-control-period.sh [--n 64] [--seconds 20] [--period 0.01]
#
# A benchmark, not a test: it prints figures.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
"$here/scripts/setup.sh" >&2
build swarm bench
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
target/release/bench control-period "$@"
