#!/usr/bin/env bash
# Makes docs/figures/rerun-view.png, the screenshot of the Rerun viewer in the README: the
# paper's adaptive flight (a 2x2 grid beside the leader) recorded with --record, follower 2 killed (SIGKILL) at t = 10 s
# and restarted by the supervisor, then run.rrd opened in the viewer of rerun-sdk under
# Xvfb with software rendering (Mesa's lavapipe), which saves its own window.
#
#   scripts/screenshot-view.sh [OUT.png]
#
# Installs Xvfb and Mesa's Vulkan driver (Debian packages, as root) and the viewer
# (scripts/setup.sh --viewer) when they are missing.
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
png=${1:-$here/docs/figures/rerun-view.png}
"$here/scripts/setup.sh" --viewer
if ! command -v Xvfb > /dev/null 2>&1 || ! command -v xdotool > /dev/null 2>&1 || [ ! -e /usr/share/vulkan/icd.d/lvp_icd.x86_64.json ]; then
  [ "$(id -u)" = 0 ] || { echo "screenshot-view.sh: needs Xvfb, xdotool and mesa-vulkan-drivers (apt-get install xvfb xdotool mesa-vulkan-drivers)" >&2; exit 1; }
  apt-get update -qq && apt-get install -y -qq xvfb xdotool mesa-vulkan-drivers > /dev/null
fi
build swarm view
work=$(mktemp -d)
xvfb=""
swarm=""
cleanup() {
  [ -n "$swarm" ] && kill -TERM "$swarm" 2> /dev/null && wait "$swarm" 2> /dev/null
  [ -n "$xvfb" ] && kill "$xvfb" 2> /dev/null && wait "$xvfb" 2> /dev/null
  rm -rf "$work"
}
trap cleanup EXIT
sed "s/^name = .*/name = \"screenshot-$$\"/" "$here/graphs/paper-adaptive-flight.toml" > "$work/paper-adaptive-flight.toml"
SWARM_NO_BUILD=1 "$here/scripts/swarm.sh" --record --restart on-failure --pace 5 --no-plots \
  "$work/paper-adaptive-flight.toml" --out "$work/run" > "$work/swarm.out" 2>&1 &
swarm=$!
log="$work/run/plant-sim.log"
until grep -q "sim time 10 s" "$log" 2> /dev/null; do kill -0 "$swarm" || exit 1; sleep 0.1; done
pid=$(pgrep -f -- "--log $work/run/agent-2.log")   # the agent this script's swarm started
kill -KILL "$pid"
wait "$swarm"
swarm=""
# a free display number
d=90
while [ -e "/tmp/.X11-unix/X$d" ] || [ -e "/tmp/.X$d-lock" ]; do d=$((d + 1)); done
Xvfb ":$d" -screen 0 1600x1000x24 > "$work/xvfb.log" 2>&1 &
xvfb=$!
until [ -e "/tmp/.X11-unix/X$d" ]; do kill -0 "$xvfb" || exit 1; sleep 0.05; done
# the pointer out of the way: in the middle of the screen it would hover over a point
DISPLAY=":$d" xdotool mousemove 1599 999
mkdir -p "$(dirname "$png")"
DISPLAY=":$d" WGPU_BACKEND=vulkan XDG_RUNTIME_DIR="$work" timeout 120 \
  "$here/target/venv/bin/rerun" "$work/run/run.rrd" --port 0 --window-size 1600x1000 --screenshot-to "$png" \
  > "$work/viewer.log" 2>&1 || true
[ -s "$png" ] || { echo "screenshot-view.sh: the viewer saved no screenshot:" >&2; tail -5 "$work/viewer.log" >&2; exit 1; }
# the viewer saves at twice the window size: half of it is sharp enough for the README
"$here/target/venv/bin/python" -c 'import sys; from PIL import Image; im = Image.open(sys.argv[1]); im.resize((im.width // 2, im.height // 2), Image.LANCZOS).save(sys.argv[1], optimize=True)' "$png"
echo "screenshot-view.sh: $png ($(grep -o 'recorder: .*' "$work/swarm.out" | head -1))"
