#!/usr/bin/env bash
# The plant's tick rate with a telemetry observer attached against without, in the same
# run: the paper's adaptive case in lockstep (as fast as it goes), alternating
#   none      no observer (the plant builds no frame),
#   recorder  swarm-view writing run.rrd and run.mcap (the live view's content),
# ROUNDS times each (default 3). Prints ticks/s of each run, the medians and their ratio.
#
#   scripts/bench-telemetry.sh [ROUNDS]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
rounds=${1:-3}
build swarm view
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
graph="$work/bench-telemetry.toml"
sed "s/^name = .*/name = \"bench-telemetry-$$\"/" "$here/graphs/paper-adaptive.toml" > "$graph"
rate() { python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["ticks_per_second"])' "$1/summary.json"; }
declare -A all
for r in $(seq "$rounds"); do
  for kind in none recorder; do
    out="$work/$kind-$r"
    if [ "$kind" = recorder ]; then
      SWARM_NO_BUILD=1 "$here/scripts/swarm.sh" --record --no-plots "$graph" --out "$out" > "$work/log" 2>&1
    else
      SWARM_NO_BUILD=1 "$here/scripts/swarm.sh" --no-plots "$graph" --out "$out" > "$work/log" 2>&1
    fi
    t=$(rate "$out")
    all[$kind]="${all[$kind]:-} $t"
    printf '%-9s round %d: %8.0f ticks/s\n' "$kind" "$r" "$t"
    [ "$kind" = recorder ] && grep -o 'recorder: .*frames[^;]*; missed [0-9]* frames' "$work/log" | sed 's/^/          /'
  done
done
median() { tr ' ' '\n' | grep . | sort -g | awk '{a[NR]=$1} END {print (NR%2 ? a[(NR+1)/2] : (a[NR/2]+a[NR/2+1])/2)}'; }
a=$(echo "${all[none]}" | median)
b=$(echo "${all[recorder]}" | median)
echo "median ticks/s: none $a, recorder $b; recorder/none = $(awk -v a="$a" -v b="$b" 'BEGIN { printf "%.3f", b / a }')"
