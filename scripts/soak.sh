#!/usr/bin/env bash
# The soak: the paper's adaptive case in real time under `swarm.sh --restart on-failure`
# for M minutes; every cycle (40 s) a kill -9 of a random member or a random valid live
# edit, then quiet. Checks and prints that the plant's and the supervisor's RSS and file
# descriptors stay flat, that /dev/shm does not grow, that every kill is in the summary's
# faults, and that the formation is back under 0.1 after each quiet period.
#
#   scripts/soak.sh [--minutes M] [--cycle S] [--seed N] [--out DIR]
#
# A command, not a test (the test suite runs a two-minute one). Exits 1 if a check fails.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
"$here/scripts/setup.sh" >&2
build swarm soak
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
target/release/soak "$@"
