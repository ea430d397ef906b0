#!/usr/bin/env bash
# Simulated vehicles: every agent's quadrotor of GRAPH (model = "quadrotor") served as its
# vehicle says: a PX4 or ArduPilot Copter vehicle over MAVLink (`vehicle = { autopilot = ... }`,
# PX4 when the file has no vehicles) or a Crazyflie 2.1 over CRTP on UDP
# (`vehicle = { crazyflie = "udp://IP:PORT" }`), in real time, until Ctrl-C.
#
#   scripts/sitl.sh GRAPH [--base-port P] [--only IDS] [--gcs HOST]
#   scripts/sitl.sh --crazyflie GRAPH [--base-port P] [--only IDS]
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
#
# A Crazyflie listens where its `crazyflie = "udp://IP:PORT"` says (one CRTP packet a
# datagram, as cflib's UDP driver and CrazySim speak it) and answers whoever talks to it;
# --crazyflie serves every agent of a file without vehicles as a Crazyflie on
# udp://127.0.0.1:(P + i), P 19850 (cflib's scan ports) unless --base-port moves it.
# Fly one with cflib: Crazyflie().open_link("udp://127.0.0.1:19850").
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
usage() { echo "usage: scripts/sitl.sh [--crazyflie] GRAPH [--base-port P] [--only IDS] [--gcs HOST]" >&2; exit 2; }

graph="" args=()
while [ $# -gt 0 ]; do
  case "$1" in
    --base-port|--only|--gcs) [ $# -ge 2 ] || usage; args+=("$1" "$2"); shift ;;
    --crazyflie) args+=("$1") ;;
    -h|--help) sed -n '2,26p' "$0"; exit 0 ;;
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
