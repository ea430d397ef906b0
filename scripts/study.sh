#!/usr/bin/env bash
# The study of docs/beyond-the-paper.md: the paper's two simulation cases in process under
# [laws] boundary_layer and control_period and [disturbance] link_delay and position_noise,
# one sweep per question. Rewrites the generated part of the document (between its
# markers), docs/beyond-the-paper.json (every number) and the figures in
# docs/beyond-the-paper/. Takes about ten seconds after the build.
#
#   scripts/study.sh
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
"$here/scripts/setup.sh" >&2
build swarm
target/release/plant-sim study --graphs graphs --doc docs/beyond-the-paper.md
