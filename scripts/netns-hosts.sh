#!/usr/bin/env bash
# Flies a swarm that spans hosts on this one machine: every [[host]] of GRAPH becomes a
# network namespace with its endpoints' addresses on a veth pair, all joined by a Linux
# bridge in a namespace of its own (no address, route or device of this machine's own
# network is touched), and with a /dev/shm and a /tmp/iceoryx2 of its own (private
# tmpfs mounts: iceoryx2 keeps its shared memory in the one and the services' static
# records in the other), so that nothing of iceoryx2 crosses hosts: the Zenoh bridges are
# the only path. Each host runs
# scripts/swarm.sh GRAPH --host NAME, as a real machine would. Needs root.
#
#   scripts/netns-hosts.sh GRAPH [--out DIR] [--cut HOST:AT:FOR] [--graph-of HOST=FILE] [-- SWARM.SH OPTIONS]
#
# --out DIR: each host's directory is DIR/<host> (the plant's host holds the run);
#   default runs/<name>-<date>-netns.
# --cut HOST:AT:FOR: AT seconds after the start, takes HOST's link down (ip link set
#   down on the bridge's side of its veth) for FOR seconds, then brings it back: a cut
#   link, for a real-time run. AT as @S: once the plant has flown S simulated seconds
#   (S a multiple of 5: the plant logs its time every 5 s).
# SWARM_NETNS_TAG=TAG (up to 8 letters and digits): the prefix of the namespaces' names,
#   TAG-<host> (default fs<pid>), so that a caller can remove them if this script is
#   killed before its own cleanup.
# --graph-of HOST=FILE: host HOST runs FILE instead of GRAPH (a host whose copy of the
#   file differs, as a mistake in a deployment would make it; the other bridges refuse it).
# Everything it made (namespaces, links, processes) is removed at exit, also on failure.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
usage() { echo "usage: scripts/netns-hosts.sh GRAPH [--out DIR] [--cut HOST:AT:FOR] [--graph-of HOST=FILE] [-- SWARM.SH OPTIONS]" >&2; exit 2; }
graph="" out="" cut="" opts=()
declare -A graph_of=()
while [ $# -gt 0 ]; do
  case "$1" in
    --out) [ $# -ge 2 ] || usage; out=$2; shift ;;
    --cut) [ $# -ge 2 ] || usage; cut=$2; shift ;;
    --graph-of)
      [ $# -ge 2 ] && [[ $2 == *=* ]] || usage
      f=${2#*=}; [ -f "$f" ] || { echo "netns-hosts.sh: --graph-of $2: no such file $f" >&2; exit 2; }
      graph_of[${2%%=*}]=$(cd "$(dirname "$f")" && pwd)/$(basename "$f"); shift ;;
    --) shift; opts=("$@"); break ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    -*) echo "netns-hosts.sh: unknown option $1" >&2; usage ;;
    *) [ -z "$graph" ] || usage; graph=$1 ;;
  esac
  shift
done
[ -n "$graph" ] || usage
[ "$(id -u)" = 0 ] || { echo "netns-hosts.sh: network namespaces need root (run it with sudo)" >&2; exit 2; }
command -v ip > /dev/null 2>&1 || "$here/scripts/setup.sh" --netns >&2
command -v unshare > /dev/null 2>&1 || { echo "netns-hosts.sh: unshare (util-linux) is missing" >&2; exit 2; }
graph=$(cd "$(dirname "$graph")" && pwd)/$(basename "$graph")
if [ "${SWARM_NO_BUILD:-0}" != 1 ]; then
  "$here/scripts/setup.sh" >&2
  build swarm bridge
  # the observer only when a host records or is watched
  if [ -n "$("$bin/topology" record "$graph")" ] || [[ " ${opts[*]-} " == *" --record "* || " ${opts[*]-} " == *" --view "* ]]; then
    build view
  fi
fi
"$bin/topology" check "$graph" > /dev/null
name=$("$bin/topology" name "$graph")
mapfile -t hosts < <("$bin/topology" hosts "$graph")
[ "${#hosts[@]}" -gt 0 ] || { echo "netns-hosts.sh: $graph declares no [[host]]: use scripts/swarm.sh" >&2; exit 2; }
for h in "${!graph_of[@]}"; do
  grep -q "^$h " < <(printf '%s\n' "${hosts[@]}") || { echo "netns-hosts.sh: --graph-of $h=...: $graph has no host $h (it has ${hosts[*]%% *})" >&2; exit 2; }
done
plant_host=""
for line in "${hosts[@]}"; do
  h=${line%% *}
  [ -n "$(grep -x plant <<< "$("$bin/topology" members "$graph" --host "$h")")" ] && plant_host=$h
done
[ -n "$out" ] || out="$here/runs/$name-$(date +%Y%m%d-%H%M%S)-netns"
mkdir -p "$out"
out=$(cd "$out" && pwd)

# names of our own: this script's pid, so that two runs never share a namespace or link
tag=${SWARM_NETNS_TAG:-fs$$}
[[ $tag =~ ^[A-Za-z0-9]{1,8}$ ]] || { echo "netns-hosts.sh: SWARM_NETNS_TAG=$tag: give up to 8 letters and digits" >&2; exit 2; }
sw="$tag-sw"
pids=()
made=()
cleanup() {
  trap - EXIT INT TERM
  for p in ${pids[@]+"${pids[@]}"}; do kill -TERM "$p" 2>/dev/null || true; done
  for p in ${pids[@]+"${pids[@]}"}; do wait "$p" 2>/dev/null || true; done
  # deleting a namespace deletes its end of every veth, and so the pair
  for ns in ${made[@]+"${made[@]}"}; do ip netns del "$ns" 2>/dev/null || true; done
}
trap cleanup EXIT
trap 'echo "netns-hosts.sh: interrupted" >&2; exit 130' INT TERM

ip netns add "$sw"; made+=("$sw")
ip -n "$sw" link add br0 type bridge
ip -n "$sw" link set br0 up
i=0
for line in "${hosts[@]}"; do
  read -r h endpoints <<< "$line"
  ns="$tag-$h"
  ip netns add "$ns"; made+=("$ns")
  ip link add "v$$h$i" type veth peer name "v$$s$i"
  ip link set "v$$h$i" netns "$ns"
  ip link set "v$$s$i" netns "$sw"
  ip -n "$sw" link set "v$$s$i" master br0 up
  ip -n "$ns" link set lo up
  for e in $endpoints; do
    addr=${e#*/}; addr=${addr%:*}; addr=${addr#[}; addr=${addr%]}
    ip -n "$ns" addr add "$addr/32" dev "v$$h$i"
  done
  ip -n "$ns" link set "v$$h$i" up
  # every other host is on this one segment
  ip -n "$ns" route add default dev "v$$h$i"
  i=$((i + 1))
done

# the mount point of each host's private iceoryx2 records
mkdir -p /tmp/iceoryx2
for line in "${hosts[@]}"; do
  read -r h _ <<< "$line"
  mkdir -p "$out/$h"
  SWARM_NO_BUILD=1 ip netns exec "$tag-$h" unshare --mount --propagation private \
    sh -c 'mount -t tmpfs -o mode=1777 tmpfs /dev/shm && mount -t tmpfs -o mode=1777 tmpfs /tmp/iceoryx2 && exec "$@"' sh \
    "$here/scripts/swarm.sh" "${graph_of[$h]:-$graph}" --host "$h" --out "$out/$h" --no-plots ${opts[@]+"${opts[@]}"} \
    > "$out/$h/swarm.out" 2> "$out/$h/swarm.err" &
  pids+=("$!")
  i=$((i + 1))
done
echo "netns-hosts.sh: swarm $name over ${#hosts[@]} namespace hosts (${hosts[*]%% *}); directories in $out" >&2

if [ -n "$cut" ]; then
  IFS=: read -r ch at for <<< "$cut"
  [[ $at =~ ^([0-9]+(\.[0-9]+)?|@[0-9]*[05])$ && $for =~ ^[0-9]+(\.[0-9]+)?$ ]] || { echo "netns-hosts.sh: --cut $cut: give HOST:AT:FOR, AT and FOR in seconds (AT as @S for the plant's simulated time S, a multiple of 5)" >&2; exit 2; }
  ci=-1; i=0
  for line in "${hosts[@]}"; do [ "${line%% *}" = "$ch" ] && ci=$i; i=$((i + 1)); done
  [ "$ci" -ge 0 ] || { echo "netns-hosts.sh: --cut $cut: no host $ch" >&2; exit 2; }
  plant_log="$out/$plant_host/plant-sim.log"
  (
    if [[ $at == @* ]]; then
      # the plant's own word on its simulated time; polled, as the log has no other signal
      until grep -qF "sim time ${at#@} s" "$plant_log" 2> /dev/null; do sleep 0.02; done
    else
      sleep "$at"
    fi
    ip -n "$sw" link set "v$$s$ci" down
    echo "netns-hosts.sh: cut host $ch's link at ${at/#@/sim time } s" >&2
    sleep "$for"
    ip -n "$sw" link set "v$$s$ci" up
    # the wall clock too (UTC, as the processes' logs have it): how long the repair took
    back=$(date -u +%H:%M:%S.%6N)
    echo "netns-hosts.sh: host $ch's link is back at $for s after the cut ($back UTC)" >&2
  ) &
  pids+=("$!")
fi

status=0
i=0
for line in "${hosts[@]}"; do
  h=${line%% *}
  rc=0; wait "${pids[$i]}" || rc=$?
  if [ "$rc" -ne 0 ]; then
    echo "netns-hosts.sh: host $h failed (exit $rc): $(tail -5 "$out/$h/swarm.err")" >&2
    status=$rc
  fi
  i=$((i + 1))
done
cat "$out/$plant_host/swarm.out"
echo "netns-hosts.sh: the run is in $out/$plant_host" >&2
exit "$status"
