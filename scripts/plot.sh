#!/usr/bin/env bash
# Draw the figures of a run directory into RUN_DIR/figures/ (SVG and PNG):
#   scripts/plot.sh RUN_DIR
# swarm.sh does this at the end of every run unless --no-plots.
set -euo pipefail
here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
[ $# -eq 1 ] || { echo "usage: scripts/plot.sh RUN_DIR" >&2; exit 2; }
if [ "${SWARM_NO_BUILD:-0}" != 1 ]; then
  (cd "$here" && cargo build --release --quiet --bin plant-sim)
fi
exec "$here/target/release/plant-sim" plot "$1"
