#!/usr/bin/env bash
# Watch a swarm that is already running in a Rerun viewer (started if none runs):
#
#   scripts/view.sh GRAPH [--rrd FILE] [--mcap FILE]
#
# GRAPH is the graph file the swarm runs (it names the swarm). The view shows the swarm
# from the frame it attaches at; it ends with the run (or Ctrl-C). --rrd / --mcap also
# keep what it saw. For a whole run from t = 0, use scripts/swarm.sh GRAPH --view.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
[ $# -ge 1 ] || { sed -n '2,8p' "$0" >&2; exit 2; }
case "$1" in -h|--help) sed -n '2,8p' "$0"; exit 0 ;; esac
graph=$1; shift
[ -f "$graph" ] || { echo "view.sh: $graph: no such graph file" >&2; exit 2; }
viewer=()
if command -v rerun > /dev/null 2>&1; then :
elif [ -x "$here/target/venv/bin/rerun" ]; then viewer=(--viewer "$here/target/venv/bin/rerun")
else
  echo "view.sh: no Rerun viewer is installed: run scripts/setup.sh --viewer (it installs the viewer of rerun-sdk 0.36.3 into target/venv)" >&2
  exit 2
fi
build swarm view
exec "$bin/swarm-view" "$graph" --live --wait 5 ${viewer[@]+"${viewer[@]}"} "$@"
