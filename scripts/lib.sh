# Sourced by the scripts in this folder: strict mode, the repository root, the release
# binaries, and one way to build them. A script builds only what it runs: a local swarm
# needs four small binaries, while the observer (Rerun's SDK) and the bridge (Zenoh) are
# the two heaviest trees of the workspace and are built only by the runs that use them.
# shellcheck shell=bash
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
bin="$here/target/release"

# The binaries of each part, by the name a script asks for.
declare -A SWARM_BINS=(
  [swarm]="plant-sim agent leader topology"
  [vehicles]="vehicle-plant"
  [sitl]="vehicle-sim topology"
  [view]="swarm-view"
  [bridge]="swarm-bridge"
  [hop]="zenoh-hop"
  [bench]="bench"
  [soak]="soak"
)

# build PART...: build those parts' binaries in release mode (cargo does nothing when they
# are up to date). SWARM_NO_BUILD=1 skips it, for callers that built already (the tests,
# which run under cargo themselves). The packages are not narrowed with -p: every build
# resolves the features of the whole workspace, so that building one part never rebuilds a
# dependency that another part's build compiled with other features.
build() {
  [ "${SWARM_NO_BUILD:-0}" != 1 ] || return 0
  local args=() part b
  for part in "$@"; do
    [ -n "${SWARM_BINS[$part]:-}" ] || { echo "lib.sh: no part named $part" >&2; return 2; }
    for b in ${SWARM_BINS[$part]}; do args+=(--bin "$b"); done
  done
  (cd "$here" && cargo build --release --locked "${args[@]}" >&2)
}

# built PART: whether every binary of that part is there already (to say that a first
# build is coming, and how long it takes).
built() {
  local b
  for b in ${SWARM_BINS[$1]}; do [ -x "$bin/$b" ] || return 1; done
}

# out_dir_option USAGE ARGS...: the one optional `--out DIR` of a script that otherwise
# writes into docs/ (reproduce-paper.sh, paper-flights.sh): DIR made and absolute in
# $out_dir (empty without the option), or USAGE on stderr and exit 2. Call it before the
# script's `cd "$here"`, so that a relative DIR is the caller's.
out_dir_option() {
  local usage=$1
  shift
  out_dir=""
  case "${1:-}" in
    "") ;;
    --out) [ -n "${2:-}" ] && [ $# -eq 2 ] || { echo "$usage" >&2; exit 2; }
      mkdir -p "$2" && out_dir=$(cd "$2" && pwd) ;;
    *) echo "$usage" >&2; exit 2 ;;
  esac
}
