#!/usr/bin/env bash
# Graph-file fuzzing for longer than the test suite's 10,000 cases: proptest mutates the
# shipped graph files and every mutant must be a swarm or an error at file:line:col,
# within a second, never a panic (topology/tests/fuzz.rs).
#
#   scripts/fuzz.sh [CASES]        # default 1,000,000 (about 6 minutes on 2 cores)
#
# A failing case is printed minimised, with the mutations that make it.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
"$here/scripts/setup.sh" >&2
FUZZ_CASES=${1:-1000000} cargo test --release --locked -p topology --test fuzz -- --nocapture every_mutated_graph_file
