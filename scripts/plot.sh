#!/usr/bin/env bash
# Draw the figures of a run directory into RUN_DIR/figures/ (SVG and PNG):
#   scripts/plot.sh RUN_DIR
# swarm.sh does this at the end of every run unless --no-plots.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
[ $# -eq 1 ] || { echo "usage: scripts/plot.sh RUN_DIR" >&2; exit 2; }
build swarm
exec "$bin/plant-sim" plot "$1"
