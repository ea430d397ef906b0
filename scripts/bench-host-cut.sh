#!/usr/bin/env bash
# A host cut off in real time, measured: graphs/paper-adaptive-3hosts.toml flown over
# three network namespace hosts (scripts/netns-hosts.sh), air2 (followers 3 and 4) cut
# off for FOR seconds once the plant has flown AT simulated seconds (a multiple of 5; the
# formation is below 0.1 from about 12 s), RUNS runs per policy, the policies
# alternating run by run. Per run: when the plant lost and got back air2, the largest
# formation error from the cut on, how long after air2's return the formation was back
# below 0.1, and what the plant flew for followers 3 and 4 (`taken_over`). Needs root.
#
#   scripts/bench-host-cut.sh [--runs R] [--policy P[,P...]] [--at S] [--for S]
#                             [--duration S] [--out DIR]
#
# P is a `[faults] dead_follower` policy (default law,brake); --duration is each run's
# simulated length (default 45 s, room for "brake" to come back); DIR keeps every run and
# results.jsonl, a line per run (default: a temporary folder, removed at the end).
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
usage() { echo "usage: scripts/bench-host-cut.sh [--runs R] [--policy P[,P...]] [--at S] [--for S] [--duration S] [--out DIR]" >&2; exit 2; }
runs=16 policies=law,brake at=15 for=3 duration=45 out=""
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) [ $# -ge 2 ] && [[ $2 =~ ^[1-9][0-9]*$ ]] || usage; runs=$2; shift ;;
    --policy) [ $# -ge 2 ] && [[ $2 =~ ^(brake|hold_last|zero|law)(,(brake|hold_last|zero|law))*$ ]] || usage; policies=$2; shift ;;
    --at) [ $# -ge 2 ] && [[ $2 =~ ^[0-9]*[05]$ ]] || usage; at=$2; shift ;;
    --for) [ $# -ge 2 ] && [[ $2 =~ ^[0-9]+$ ]] || usage; for=$2; shift ;;
    --duration) [ $# -ge 2 ] && [[ $2 =~ ^[0-9]+$ ]] || usage; duration=$2; shift ;;
    --out) [ $# -ge 2 ] || usage; out=$2; shift ;;
    -h|--help) sed -n '2,15p' "$0"; exit 0 ;;
    *) echo "bench-host-cut.sh: unknown option $1" >&2; usage ;;
  esac
  shift
done
[ "$duration" -gt $((at + for)) ] || { echo "bench-host-cut.sh: --duration $duration s ends before the cut does (at $at s for $for s)" >&2; exit 2; }
[ "$(id -u)" = 0 ] || { echo "bench-host-cut.sh: network namespaces need root (run it with sudo)" >&2; exit 2; }
build swarm bridge
if [ -n "$out" ]; then
  mkdir -p "$out"; out=$(cd "$out" && pwd); keep=1
else
  out=$(mktemp -d); keep=0
fi
[ "$keep" = 1 ] || trap 'rm -rf "$out"' EXIT
: > "$out/results.jsonl"
IFS=, read -r -a policy_list <<< "$policies"
echo "bench-host-cut.sh: ${#policy_list[@]} policies x $runs runs, air2 cut at sim time $at s for $for s; runs in $out" >&2
for r in $(seq 1 "$runs"); do
  for p in "${policy_list[@]}"; do
    run="$out/$p-$r"
    name="hostcut-$$-$p-$r"
    mkdir -p "$run"
    # the shipped file, its name, length and policy changed
    sed -e "0,/^name = .*/s//name = \"$name\"/" -e "0,/^duration = .*/s//duration = $duration.0/" \
        -e "s/^dead_follower = .*/dead_follower = \"$p\"/" \
        "$here/graphs/paper-adaptive-3hosts.toml" > "$run/graph.toml"
    if ! SWARM_NO_BUILD=1 "$here/scripts/netns-hosts.sh" "$run/graph.toml" --out "$run/hosts" \
        --cut "air2:@$at:$for" -- --realtime > "$run/netns.out" 2> "$run/netns.err"; then
      echo "bench-host-cut.sh: run $r ($p) failed; see $run/netns.err" >&2
      tail -5 "$run/netns.err" >&2
      exit 1
    fi
    python3 - "$run/hosts/ground" "$p" "$r" >> "$out/results.jsonl" <<'PY'
import csv, json, math, sys
d, policy, run = sys.argv[1], sys.argv[2], int(sys.argv[3])
s = json.load(open(d + "/summary.json"))
def first(event, who):
    return next((f["t"] for f in s["faults"] if f["event"] == event and who(f)), None)
air2 = lambda f: f.get("host") == "air2" and f["agent"] is None
lost, back = first("host_lost", air2), first("host_back", air2)
# the cut as the plant saw it: the last command heard, command_timeout before the first
# agent went silent; the formation error as summary.json measures it from there on
silent = min((f["t"] for f in s["faults"] if f["event"] == "silent"), default=None)
cut = None if silent is None else silent - s["fault_policy"]["command_timeout"]
peak, leader = 0.0, None
for row in csv.DictReader(open(d + "/trajectory.csv")):
    t, a = float(row["t"]), int(row["agent"])
    x = [float(row[k]) for k in ("px", "py", "vx", "vy")]
    if a == 0:
        leader = x
    elif cut is not None and t >= cut and leader is not None:
        peak = max(peak, math.dist(x, leader))
settled = s["settled_0_1_at"]
print(json.dumps({
    "policy": policy, "run": run, "cut": cut, "lost": lost, "back": back,
    "peak_error": peak, "settled_0_1_at": settled,
    "recovery_s": None if settled is None or back is None else max(0.0, settled - back),
    "missed_percent": 100.0 * s["realtime"]["missed_ticks"] / max(1, s["realtime"]["agent_ticks"]),
    "taken_over": s.get("taken_over", []),
}))
PY
    tail -1 "$out/results.jsonl" | python3 -c '
import json, sys
r = json.loads(sys.stdin.read())
rec = "never below 0.1" if r["recovery_s"] is None else "%.2f s after the return" % r["recovery_s"]
print("  %-9s run %2d: cut at %s s, back at %s s; peak error %.3f; below 0.1 %s; %.1f %% missed" % (
    r["policy"], r["run"], "none" if r["cut"] is None else "%.3f" % r["cut"], r["back"], r["peak_error"], rec, r["missed_percent"]))' >&2
  done
done
python3 - "$out/results.jsonl" <<'PY'
import json, statistics, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
for p in dict.fromkeys(r["policy"] for r in rows):
    mine = [r for r in rows if r["policy"] == p]
    rec = [r["recovery_s"] for r in mine if r["recovery_s"] is not None]
    peaks = [r["peak_error"] for r in mine]
    never = len(mine) - len(rec)
    print("%s: %d runs; recovery after the return median %.2f s, max %.2f s%s; peak error median %.3f, max %.3f" % (
        p, len(mine), statistics.median(rec) if rec else float("nan"), max(rec) if rec else float("nan"),
        ", %d never below 0.1" % never if never else "", statistics.median(peaks), max(peaks)))
PY
