#!/usr/bin/env bash
# Spawn a local formation swarm: one plant-sim, one leader and one agent process per
# follower, talking over iceoryx2 as the graph file says.
#
#   scripts/swarm.sh [--in-process | --realtime | --pace X] [--restart on-failure] [--cpus SPEC] [--view] [--record] GRAPH [--host NAME] [--out DIR] [--no-plots]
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
# --view streams the run live to a Rerun viewer (scripts/setup.sh --viewer installs one),
# flies lockstep at real speed (--pace 1) unless --pace or --realtime says otherwise, so
# that there is time to watch (and to kill a follower), and keeps what was watched as
# run.rrd and run.mcap; --record keeps run.rrd and run.mcap (a ROS 2 bag) without a view,
# as `record = ["rrd", "mcap"]` in the graph file does. Both come from the plant's
# telemetry through one swarm-view process, which the plant waits for before its first tick.
# --host NAME runs host NAME's part of a graph file with [[host]] tables (run it on every
# host, in any order, with the same file): that host's members, the plant if it is the
# plant's host, and its bridge (swarm-bridge), which relays the edges that cross hosts
# over Zenoh. The plant's host writes the run directory; the others their logs.
# A graph file whose agents have MAVLink vehicles (`vehicle = { mavlink = ... }`, a
# `[mavlink]` table) flies them in real time: vehicle-plant stands in for the plant toward
# the agents, takes the vehicles off, streams their setpoints and lands them
# (docs/real-vehicles.md; scripts/sitl.sh GRAPH serves simulated ones).
# --startup-timeout S: how long the plant waits for every member to join (default 30 s);
#   the members wait twice as long for the plant's first state (default 60 s), so that
#   they may start first, on their host or on another.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
usage() { echo "usage: scripts/swarm.sh [--in-process | --realtime | --pace X] [--restart on-failure] [--cpus SPEC] [--view] [--record] GRAPH [--host NAME] [--startup-timeout S] [--out DIR] [--no-plots]" >&2; exit 2; }

# in_range VALUE MIN MAX: whether VALUE is a plain decimal number from MIN to MAX, so that a
# bad flag is refused here, with exit 2, before any process starts (inf, nan, 1e20, -1, x)
in_range() {
  awk -v s="$1" -v lo="$2" -v hi="$3" 'BEGIN { exit !(s ~ /^([0-9]+[.]?[0-9]*|[.][0-9]+)([eE][-+]?[0-9]+)?$/ && s + 0 >= lo && s + 0 <= hi) }'
}

in_process=0 graph="" out="" plots=1 rt=() restart=no cpus=auto pace=() view=0 record=0 host="" startup=() member_startup=()
while [ $# -gt 0 ]; do
  case "$1" in
    --in-process) in_process=1 ;;
    --realtime) rt=(--realtime) ;;
    --out) [ $# -ge 2 ] || usage; out=$2; shift ;;
    --host) [ $# -ge 2 ] || usage; host=$2; shift ;;
    --startup-timeout) [ $# -ge 2 ] || usage
      # the members wait twice as long, and no process waits more than a week
      in_range "$2" 0 302400 || { echo "swarm.sh: --startup-timeout $2: give seconds from 0 to 302400 (half a week: the members wait twice as long), such as 30" >&2; exit 2; }
      startup=(--startup-timeout "$2")
      member_startup=(--startup-timeout "$(awk -v s="$2" 'BEGIN { print 2 * s }')"); shift ;;
    --no-plots) plots=0 ;;
    --view) view=1 ;;
    --record) record=1 ;;
    --cpus) [ $# -ge 2 ] || usage; cpus=$2; shift ;;
    --pace) [ $# -ge 2 ] || usage
      in_range "$2" 0.001 1000000 || { echo "swarm.sh: --pace $2: give how many simulated seconds per wall second, from 0.001 to 1000000, such as 1 or 10" >&2; exit 2; }
      pace=(--pace "$2"); shift ;;
    --restart)
      [ $# -ge 2 ] || usage
      case "$2" in
        on-failure|no) restart=$2 ;;
        *) echo "swarm.sh: --restart $2: use --restart on-failure (or no, the default)" >&2; exit 2 ;;
      esac
      shift ;;
    -h|--help) sed -n '2,30p' "$0"; exit 0 ;;
    -*) echo "swarm.sh: unknown option $1" >&2; usage ;;
    *) [ -z "$graph" ] || usage; graph=$1 ;;
  esac
  shift
done
[ -n "$graph" ] || usage
[ -f "$graph" ] || { echo "swarm.sh: $graph: no such graph file" >&2; exit 2; }

# Build only what this run needs (lib.sh): the swarm's four binaries always, the observer
# (Rerun's SDK) only for --view and recordings, the bridge (Zenoh) only for --host.
if [ "${SWARM_NO_BUILD:-0}" != 1 ]; then
  "$here/scripts/setup.sh" >&2
  built swarm || echo "swarm.sh: building the swarm's programs in release mode, once (BENCHMARKS.md \"First run\" has how long it takes; later runs start at once)" >&2
  build swarm
fi

# Validate first: a bad file is reported with file:line:col before anything starts.
"$bin/topology" check "$graph" > /dev/null
name=$("$bin/topology" name "$graph")
# MAVLink vehicles: vehicle-plant in the plant's place, in real time
vehicles=$("$bin/topology" vehicles "$graph")
plant_bin=plant-sim
[ -z "$vehicles" ] || plant_bin=vehicle-plant
# Which part of the swarm runs here: all of it, or host $host's part.
hosts=$("$bin/topology" hosts "$graph" | cut -d' ' -f1)
plant_here=1 members=""
if [ -n "$host" ]; then
  [ "$in_process" = 0 ] || { echo "swarm.sh: --in-process runs the whole swarm in one process: drop --host" >&2; exit 2; }
  members=$("$bin/topology" members "$graph" --host "$host")
  grep -qx plant <<< "$members" || plant_here=0
  members=$(grep -vx plant <<< "$members" || true)
elif [ -n "$hosts" ] && [ "$in_process" = 0 ]; then
  echo "swarm.sh: $graph spans hosts ($(tr '\n' ' ' <<< "$hosts")): run scripts/swarm.sh $graph --host NAME on each of them" >&2
  exit 2
else
  members="0
$("$bin/topology" followers "$graph")"
fi
[ -n "$out" ] || out="$here/runs/$name-$(date +%Y%m%d-%H%M%S)${host:+-$host}"
mkdir -p "$out"

# What the observer does: the live view, and the recordings the flag or the file asks for.
viewer=()
if [ "$view" = 1 ]; then
  if command -v rerun > /dev/null 2>&1; then viewer=(--live)
  elif [ -x "$here/target/venv/bin/rerun" ]; then viewer=(--live --viewer "$here/target/venv/bin/rerun")
  else
    echo "swarm.sh: --view needs a Rerun viewer and none is installed: run scripts/setup.sh --viewer (it installs the viewer of rerun-sdk 0.36.3 into target/venv)" >&2
    exit 2
  fi
fi
recordings=()
for r in $("$bin/topology" record "$graph"); do
  recordings+=("$r")
done
if [ "$record" = 1 ] || [ "$view" = 1 ]; then recordings=(rrd mcap); fi
# a lockstep run of the paper's case is over in two seconds: watched, it flies at real speed
if [ "$view" = 1 ] && [ ${#pace[@]} -eq 0 ] && [ ${#rt[@]} -eq 0 ] && [ "$in_process" = 0 ]; then
  pace=(--pace 1)
  echo "swarm.sh: --view flies lockstep at real speed (--pace 1); give --pace X for another" >&2
fi
observe=()
for r in ${recordings[@]+"${recordings[@]}"}; do
  case "$r" in
    rrd) observe+=(--rrd "$out/run.rrd") ;;
    mcap) observe+=(--mcap "$out/run.mcap") ;;
  esac
done
observe+=(${viewer[@]+"${viewer[@]}"})
if [ "$in_process" = 1 ] && [ ${#observe[@]} -gt 0 ]; then
  echo "swarm.sh: --view and recordings come from the plant's telemetry of a process swarm; drop --in-process (or the graph file's record = [...]) for them" >&2
  exit 2
fi
# the observer and the bridge, built the first time a run needs them
parts=()
if [ ${#observe[@]} -gt 0 ] && [ "$plant_here" = 1 ]; then parts+=(view); fi
if [ -n "$host" ]; then parts+=(bridge); fi
if [ -n "$vehicles" ] && [ "$in_process" = 0 ]; then parts+=(vehicles); fi
if [ ${#parts[@]} -gt 0 ]; then build "${parts[@]}"; fi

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
observers=()
viewer_pid=""
bridge=""
if [ -n "$host" ]; then
  # the bridge first: on the plant's host it waits for the plant's latch, elsewhere it
  # stands in for the plant
  "$bin/swarm-bridge" "$graph" --host "$host" --log "$out/bridge.log" --report "$out/bridge-$host.json" ${rt[@]+"${rt[@]}"} 2> "$out/bridge.err" &
  bridge=$!
  pids+=("$bridge")
fi
if [ "$plant_here" = 0 ]; then
  observe=()
fi
if [ ${#observe[@]} -gt 0 ]; then
  "$bin/swarm-view" "$graph" "${observe[@]}" --cpus "$cpus" --log "$out/swarm-view.log" > "$out/swarm-view.out" 2> "$out/swarm-view.err" &
  viewer_pid=$!
  pids+=("$viewer_pid")
  observers=(--observers 1)
fi
if [ "$plant_here" = 1 ] && [ -n "$vehicles" ]; then
  echo "swarm.sh: flying $(wc -l <<< "$vehicles") vehicle(s) in real time; Ctrl-C makes every vehicle hold, then land (a second Ctrl-C stops a Crazyflie's motors)" >&2
  "$bin/vehicle-plant" "$graph" --out "$out" --log "$out/vehicle-plant.log" --cpus "$cpus" "${progress[@]}" ${observers[@]+"${observers[@]}"} ${startup[@]+"${startup[@]}"} > "$out/vehicle-plant.out" &
  plant=$!
  pids+=("$plant")
elif [ "$plant_here" = 1 ]; then
  "$bin/plant-sim" run "$graph" --out "$out" --log "$out/plant-sim.log" --cpus "$cpus" "${progress[@]}" ${rt[@]+"${rt[@]}"} ${pace[@]+"${pace[@]}"} ${observers[@]+"${observers[@]}"} ${startup[@]+"${startup[@]}"} > "$out/plant-sim.out" &
  plant=$!
  pids+=("$plant")
else
  # no plant here: the run lasts as long as the bridge (it ends when the plant's stop has
  # reached every member of this host)
  plant=$bridge
fi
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

member_pids=()
for id in $members; do
  if [ "$id" = 0 ]; then
    member leader "$bin/leader" --graph "$graph" --log "$out/leader.log" --cpus "$cpus" ${rt[@]+"${rt[@]}"} ${member_startup[@]+"${member_startup[@]}"} &
  else
    member "agent-$id" "$bin/agent" --graph "$graph" --id "$id" --log "$out/agent-$id.log" --cpus "$cpus" ${rt[@]+"${rt[@]}"} ${member_startup[@]+"${member_startup[@]}"} &
  fi
  pids+=("$!")
  member_pids+=("$!")
done
if [ -n "$host" ]; then
  echo "swarm $name, host $host: $([ "$plant_here" = 1 ] && echo "$plant_bin (pid $plant), ")members $(tr '\n' ' ' <<< "$members")and swarm-bridge (pid $bridge)${viewer_pid:+, swarm-view (pid $viewer_pid)}; run directory $out" >&2
else
  echo "swarm $name: $plant_bin (pid $plant), leader and $(( ${#member_pids[@]} - 1 )) agents${viewer_pid:+, swarm-view (pid $viewer_pid)}; run directory $out" >&2
fi

status=0
if [ "$plant_here" = 0 ]; then
  # this host's members end with the plant's stop; then the bridge, once it has relayed
  # their last messages
  for p in ${member_pids[@]+"${member_pids[@]}"}; do wait "$p" || status=$?; done
  bstatus=0; wait "$bridge" || bstatus=$?
  if [ "$bstatus" -ne 0 ]; then
    echo "swarm.sh: swarm-bridge failed (exit $bstatus): $(tail -3 "$out/bridge.err")" >&2
    exit "$bstatus"
  fi
  [ "$status" -eq 0 ] || { echo "swarm.sh: a member failed (exit $status); see $out/*.err" >&2; exit "$status"; }
  echo "swarm $name, host $host: done; logs in $out" >&2
  exit 0
fi
wait "$plant" || status=$?
if [ "$status" -ne 0 ]; then
  echo "swarm.sh: $plant_bin failed (exit $status); its log: $out/$plant_bin.log" >&2
  cat "$out/$plant_bin.out" >&2 || true
  grep -h . "$out"/*.err 2>/dev/null | head -20 >&2 || true
  exit "$status"
fi
# The plant sent every agent the stop message: they exit by themselves.
for p in ${member_pids[@]+"${member_pids[@]}"}; do wait "$p" || status=$?; done
if [ -n "$bridge" ]; then
  bstatus=0; wait "$bridge" || bstatus=$?
  if [ "$bstatus" -ne 0 ]; then
    echo "swarm.sh: swarm-bridge failed (exit $bstatus): $(tail -3 "$out/bridge.err")" >&2
    status=$bstatus
  fi
fi
cat "$out/$plant_bin.out"
if [ -n "$viewer_pid" ]; then
  # the observer ends with the plant's final frame, once its files are complete
  vstatus=0; wait "$viewer_pid" || vstatus=$?
  sed 's/^swarm-view: /  recorder: /' "$out/swarm-view.out"
  if [ "$vstatus" -ne 0 ]; then
    echo "swarm.sh: swarm-view failed (exit $vstatus): $(tail -3 "$out/swarm-view.err")" >&2
    status=$vstatus
  fi
fi
if [ "$status" -ne 0 ]; then
  echo "swarm.sh: an agent failed (exit $status); see $out/*.err" >&2
  exit "$status"
fi
plot
