#!/usr/bin/env bash
# Communication latency, neighbour reads, swarm scaling and the quadrotor's cost, with
# baselines measured in the same run:
#
#   scripts/bench-latency.sh [--quick] [--only PARTS] [--out FILE.json] [--markdown FILE.md] [more bench options]
#
# Writes the JSON (default bench.json). A full run (about 13 minutes on 2 cores) also
# regenerates the generated parts of BENCHMARKS.md (the published figures); --quick (a few
# minutes: fewer samples, N = 1, 4, 16 for 2 s) leaves BENCHMARKS.md alone unless
# --markdown names a file. --only runs a selection, comma separated, of hop, neighbour,
# fanout, swarm, vehicle (a quadrotor's step, a fleet of 128, 128 Crazyflies in process),
# flight (the paper's flight on Crazyflies in lockstep) and multihost; it regenerates only
# the blocks of BENCHMARKS.md whose rows all ran (`--only vehicle,flight`: the vehicles'
# block). More options go to target/release/bench (`bench --help`: --samples, --sizes,
# --graphs, --swarm-seconds, --vehicle-steps, --flight-rounds, ...). Then, as root,
# scripts/bench-multihost.sh: the hop between hosts (one_hop.zenoh_veth) and the paper's
# case split over 2 and 3 hosts. Not part of the test suite (a benchmark is not a test).
case "${1:-}" in -h|--help) sed -n '2,17p' "$0"; exit 0 ;; esac
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
cd "$here"
"$here/scripts/setup.sh" >&2
build swarm bench
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true
out=bench.json
md="$here/BENCHMARKS.md"
quick=0
multihost=1
args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out) out=$2; shift ;;
    --only)
      # multihost is this script's part, the rest the bench's
      case ",$2," in *,multihost,*) ;; *) multihost=0 ;; esac
      parts=$(printf '%s' "$2" | tr ',' '\n' | { grep -vx multihost || true; } | paste -sd, -)
      if [ -n "$parts" ]; then args+=(--only "$parts"); else bench_none=1; fi
      shift ;;
    --markdown) md=$2; quick_md=1; shift ;;
    --quick) quick=1; args+=("$1") ;;
    *) args+=("$1") ;;
  esac
  shift
done
# a quick run must not replace the published full run
if [ "$quick" = 1 ] && [ "${quick_md:-0}" = 0 ]; then md=""; fi
export BENCH_DATE
BENCH_DATE=$(date -u '+%Y-%m-%d %H:%M UTC')
export BENCH_COMMAND="scripts/bench-latency.sh${args[*]:+ ${args[*]}}"
if [ "${bench_none:-0}" = 0 ]; then
  target/release/bench --out "$out" ${md:+--markdown "$md"} ${args[@]+"${args[@]}"}
fi
[ "$multihost" = 1 ] || exit 0
# across hosts (network namespaces, root only): one_hop.zenoh_veth and the multihost list
mh=(--out "$out")
[ "$quick" = 1 ] && mh+=(--runs 1 --count 2000)
"$here/scripts/bench-multihost.sh" "${mh[@]}" ${md:+--markdown "$md"}
