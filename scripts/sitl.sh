#!/usr/bin/env bash
# Simulated MAVLink vehicles: every agent's quadrotor of GRAPH (model = "quadrotor") served
# as a PX4 or ArduPilot Copter vehicle, as its `vehicle = { autopilot = ... }` says (PX4 when
# the file has no vehicles), in real time, until Ctrl-C.
#
#   scripts/sitl.sh GRAPH [--base-port P] [--only IDS] [--gcs HOST]
#
# Agent i (0 = the leader) is MAVLink system i + 1 and talks as PX4 SITL instance i does:
# it sends to 127.0.0.1:(P + i) from UDP port P + 40 + i, where it listens and answers
# whoever last wrote to it. P is 14540 unless --base-port moves it; --gcs HOST sends to
# HOST instead of 127.0.0.1; --only 2,3 serves only those agents (a vehicle alone in a
# network namespace, or simulated ones beside real ones). Each vehicle starts on the
# ground below its agent's start, disarmed; the console shows what each autopilot does.
#
# Fly them with the swarm from another terminal (the README's hardware-path example):
#   scripts/sitl.sh graphs/paper-adaptive-flight-mavlink.toml
#   scripts/swarm.sh graphs/paper-adaptive-flight-mavlink.toml
# or with any ground station or MAVSDK on udpin://0.0.0.0:14540 + i.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
usage() { echo "usage: scripts/sitl.sh GRAPH [--base-port P] [--only IDS] [--gcs HOST]" >&2; exit 2; }

graph="" args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --base-port|--only|--gcs) [ $# -ge 2 ] || usage; args+=("$1" "$2"); shift ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    -*) echo "sitl.sh: unknown option $1" >&2; usage ;;
    *) [ -z "$graph" ] || usage; graph=$1 ;;
  esac
  shift
done
[ -n "$graph" ] || usage
[ -f "$graph" ] || { echo "sitl.sh: $graph: no such graph file" >&2; exit 2; }

# vehicle-sim serves the vehicles; topology checks the file first (lib.sh builds both)
if [ "${SWARM_NO_BUILD:-0}" != 1 ]; then
  "$here/scripts/setup.sh" >&2
  built sitl || echo "sitl.sh: building the simulated vehicles in release mode, once (BENCHMARKS.md \"First run\" has how long it takes; later runs start at once)" >&2
  build sitl
fi

# Validate first: a bad file is reported with file:line:col before anything starts.
"$bin/topology" check "$graph" > /dev/null
# exec: Ctrl-C (and a kill) reaches vehicle-sim itself
exec "$bin/vehicle-sim" "$graph" ${args[@]+"${args[@]}"}
