#!/usr/bin/env bash
# Spawn a local formation swarm: one plant-sim, one leader and one agent process per
# follower, talking over iceoryx2 as the graph file says.
#
#   scripts/swarm.sh [--in-process | --realtime | --pace X] [--restart on-failure] [--cpus SPEC] GRAPH [--out DIR] [--no-plots]
#
# --in-process runs the single-process reference instead (same laws, same order, no IPC).
# --realtime steps against the wall clock (also `mode = "realtime"` in the graph file);
# the default is lockstep, deterministic and as fast as the processes go; --pace X keeps
# lockstep at most X times real time (--pace 1 to follow it by hand), same numbers.
# The run directory (default runs/<name>-<time>) gets trajectory.csv, summary.json and a
# log per process. Ctrl-C stops every process this script started and frees the swarm's
# shared memory. --restart on-failure supervises the leader and the agents: one that dies
# while the plant runs is started again (backoff 0.5 s doubling to 8 s, reset after 30 s
# up; it gives up after 10 quick failures in a row) and rejoins the running swarm.
# --cpus auto (the default) runs a small swarm (up to 24 followers) on one core, where its
# chain of wake-ups is several times faster, and a large one on every core; none leaves
# placement to the scheduler; a list (0,1 or 0-3) restricts the swarm to those CPUs.
# summary.json records where every process ran.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
usage() { echo "usage: scripts/swarm.sh [--in-process | --realtime | --pace X] [--restart on-failure] [--cpus SPEC] GRAPH [--out DIR] [--no-plots]" >&2; exit 2; }

in_process=0 graph="" out="" plots=1 rt=() restart=no cpus=auto pace=()
while [ $# -gt 0 ]; do
  case "$1" in
    --in-process) in_process=1 ;;
    --realtime) rt=(--realtime) ;;
    --out) [ $# -ge 2 ] || usage; out=$2; shift ;;
    --no-plots) plots=0 ;;
    --cpus) [ $# -ge 2 ] || usage; cpus=$2; shift ;;
    --pace) [ $# -ge 2 ] || usage; pace=(--pace "$2"); shift ;;
    --restart)
      [ $# -ge 2 ] || usage
      case "$2" in
        on-failure|no) restart=$2 ;;
        *) echo "swarm.sh: --restart $2: use --restart on-failure (or no, the default)" >&2; exit 2 ;;
      esac
      shift ;;
    -h|--help) sed -n '2,19p' "$0"; exit 0 ;;
    -*) echo "swarm.sh: unknown option $1" >&2; usage ;;
    *) [ -z "$graph" ] || usage; graph=$1 ;;
  esac
  shift
done
[ -n "$graph" ] || usage
[ -f "$graph" ] || { echo "swarm.sh: $graph: no such graph file" >&2; exit 2; }

# Build (cargo does nothing when the binaries are up to date). SWARM_NO_BUILD=1 skips it,
# for callers that built already (the tests, which run under cargo themselves).
if [ "${SWARM_NO_BUILD:-0}" != 1 ]; then
  "$here/scripts/setup.sh" >&2
  if [ ! -x "$here/target/release/plant-sim" ]; then
    echo "swarm.sh: building the swarm's programs in release mode (the first build takes about 3 minutes on 2 cores; later runs start at once)" >&2
  fi
  (cd "$here" && cargo build --release --bins)
fi
bin="$here/target/release"

# Validate first: a bad file is reported with file:line:col before anything starts.
"$bin/topology" check "$graph" > /dev/null
name=$("$bin/topology" name "$graph")
[ -n "$out" ] || out="$here/runs/$name-$(date +%Y%m%d-%H%M%S)"
mkdir -p "$out"

plot() {
  [ "$plots" = 1 ] || return 0
  "$bin/plant-sim" plot "$out" || echo "swarm.sh: drawing the figures failed; the run itself is fine" >&2
}

if [ "$in_process" = 1 ]; then
  "$bin/plant-sim" in-process "$graph" --out "$out"
  plot
  exit 0
fi

# Every port costs file descriptors; a 128-agent plant passes the usual 1024.
ulimit -n "$(ulimit -Hn)" 2>/dev/null || true

pids=()
cleanup() {
  trap - EXIT INT TERM
  # Stop only what this script started, by pid; SIGTERM lets iceoryx2 release its ports.
  for p in "${pids[@]}"; do kill -TERM "$p" 2>/dev/null || true; done
  for p in "${pids[@]}"; do wait "$p" 2>/dev/null || true; done
  "$bin/plant-sim" clean "$graph" > /dev/null 2>&1 || true
}
trap cleanup EXIT
trap 'echo "swarm.sh: interrupted, stopping the swarm" >&2; exit 130' INT TERM

# Remove what a crashed run of this swarm left behind (refuses nothing: live swarms stay).
"$bin/plant-sim" clean "$graph"

progress=()
[ -t 2 ] || progress=(--no-progress)
"$bin/plant-sim" run "$graph" --out "$out" --log "$out/plant-sim.log" --cpus "$cpus" "${progress[@]}" ${rt[@]+"${rt[@]}"} ${pace[@]+"${pace[@]}"} > "$out/plant-sim.out" &
plant=$!
pids+=("$plant")
# Runs one member of the swarm; with --restart on-failure starts it again when it dies
# while the plant runs. SIGTERM to the supervisor is passed on to the member.
member() {
  local label=$1; shift
  if [ "$restart" = no ]; then
    exec "$@" 2> "$out/$label.err"
  fi
  local child="" backoff=0.5 quick=0 restarts=0 rc started
  trap '[ -n "$child" ] && kill -TERM "$child" 2>/dev/null; [ -n "$child" ] && wait "$child"; exit 143' TERM INT
  while :; do
    started=$SECONDS
    "$@" 2>> "$out/$label.err" &
    child=$!
    rc=0; wait "$child" || rc=$?
    child=""
    [ "$rc" -eq 0 ] && return 0
    if ! kill -0 "$plant" 2>/dev/null; then
      # the run is over: a member restarted late finds no plant; the plant's record has it
      [ "$restarts" -gt 0 ] && return 0
      return "$rc"
    fi
    if (( SECONDS - started > 30 )); then backoff=0.5; quick=0; fi
    quick=$((quick + 1))
    if [ "$quick" -gt 10 ]; then
      echo "swarm.sh: $label failed 10 times in a row (exit $rc); giving up on it" >&2
      return "$rc"
    fi
    echo "swarm.sh: $label exited with $rc; restarting it in ${backoff} s" >&2
    sleep "$backoff" & child=$!   # waited on, so that SIGTERM cuts the backoff short
    wait "$child" || true
    child=""
    backoff=$(awk -v b="$backoff" 'BEGIN { b *= 2; print (b > 8 ? 8 : b) }')
    restarts=$((restarts + 1))
  done
}

member leader "$bin/leader" --graph "$graph" --log "$out/leader.log" --cpus "$cpus" ${rt[@]+"${rt[@]}"} &
pids+=("$!")
for id in $("$bin/topology" followers "$graph"); do
  member "agent-$id" "$bin/agent" --graph "$graph" --id "$id" --log "$out/agent-$id.log" --cpus "$cpus" ${rt[@]+"${rt[@]}"} &
  pids+=("$!")
done
echo "swarm $name: plant-sim (pid $plant), leader and $(( ${#pids[@]} - 2 )) agents; run directory $out" >&2

status=0
wait "$plant" || status=$?
if [ "$status" -ne 0 ]; then
  echo "swarm.sh: plant-sim failed (exit $status); its log: $out/plant-sim.log" >&2
  cat "$out/plant-sim.out" >&2 || true
  grep -h . "$out"/*.err 2>/dev/null | head -20 >&2 || true
  exit "$status"
fi
# The plant sent every agent the stop message: they exit by themselves.
for p in "${pids[@]:1}"; do wait "$p" || status=$?; done
cat "$out/plant-sim.out"
if [ "$status" -ne 0 ]; then
  echo "swarm.sh: an agent failed (exit $status); see $out/*.err" >&2
  exit "$status"
fi
plot
