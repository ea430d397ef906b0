#!/usr/bin/env bash
# The Crazyflie flight cases of docs/paper-reproduction.md "The flights on a simulated
# Crazyflie": graphs/paper-{static,adaptive}-flight-cf.toml flown in process under both
# feedback modes, as the files are and with rotor drag, motor lag and attitude lag
# switched off one after the other through [vehicle] overrides. Prints the table of that
# section (and writes it to docs/figures/paper-flights/table.md), and copies the figures
# of the four runs as the files are to docs/figures/paper-flights/<case>-<feedback>/.
# The runs are kept in runs/paper-flights/. About half a minute after the build.
#
#   scripts/paper-flights.sh [--out DIR]
#
# --out DIR keeps the runs in DIR/runs and writes the table and the figures to DIR/figures
# instead, leaving docs/ as it is (the suite checks that they equal docs/'s).
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
work=runs/paper-flights
docs=docs/figures/paper-flights
out_dir_option "usage: scripts/paper-flights.sh [--out DIR]" "$@"
[ -z "$out_dir" ] || { work="$out_dir/runs" docs="$out_dir/figures"; }
cd "$here"
build swarm
rm -rf "$work"
mkdir -p "$work" "$docs"

# The variants: a name, then the [vehicle] keys it sets (substeps replaces the file's).
#   rotor drag off exactly: k_d = k_z = 0
#   motor lag nearly off: tau_m = 0.1 ms, 720 times shorter than the Crazyflie's 72 ms;
#     10 RK4 steps a tick make the step tau_m itself (RK4 is stable to 2.78 tau_m; 20
#     steps move no number of the table by more than 1e-7 m)
#   attitude lag shortened: kp_att x 9, kd_att x 3, the attitude loop 3 times faster at
#     the same damping; only with the fast motors (see the section)
variants=(
  "as-built|"
  "no-drag|k_d = 0.0;k_z = 0.0"
  "fast-motors|tau_m = 1e-4;substeps = 10"
  "fast-motors+attitude|tau_m = 1e-4;kp_att = 2790.0;kd_att = 171.0;substeps = 10"
  "none|k_d = 0.0;k_z = 0.0;tau_m = 1e-4;kp_att = 2790.0;kd_att = 171.0;substeps = 10"
)
# Where raising the attitude gains stops flying (the section says why), under feedback =
# reference: x4/x2 and x9/x3 with the Crazyflie's motors, x16/x4 with the fast ones.
edge=(
  "attitude-x2-real-motors|kp_att = 1240.0;kd_att = 114.0"
  "attitude-x3-real-motors|kp_att = 2790.0;kd_att = 171.0"
  "fast-motors+attitude-x4|tau_m = 1e-4;kp_att = 4960.0;kd_att = 228.0;substeps = 10"
)

# variant FILE FEEDBACK KEYS OUT: FILE with feedback and the keys set in [vehicle], to OUT
variant() {
  local file=$1 feedback=$2 keys=$3 out=$4 kv
  local sub=1
  sed -e "s/^feedback = .*/feedback = \"$feedback\"/" "$file" > "$out"
  IFS=';' read -r -a kv <<< "$keys"
  for k in "${kv[@]}"; do
    [ -n "$k" ] || continue
    case "$k" in
      substeps*) sub=${k#substeps = } ;;
      *) sed -i "/^\[vehicle\]/a $k" "$out" ;;
    esac
  done
  sed -i "s/^substeps = .*/substeps = $sub/" "$out"
}

# fly CASE: every run of one case (the two cases fly side by side)
fly() {
  local case=$1 base="graphs/paper-$1-flight-cf.toml" line name keys feedback g
  # the ideal run: the same file as the double integrator, for the x-y deviations
  sed -e 's/^model = "quadrotor"/model = "double-integrator"/' \
    -e '/^\[vehicle\]/,/^$/d' "$base" > "$work/$case-ideal.toml"
  "$bin/plant-sim" in-process "$work/$case-ideal.toml" --out "$work/$case-ideal" > /dev/null
  for feedback in reference measured; do
    for line in "${variants[@]}"; do
      name=${line%%|*} keys=${line#*|}
      g="$work/$case-$feedback-$name.toml"
      variant "$base" "$feedback" "$keys" "$g"
      "$bin/plant-sim" in-process "$g" --out "${g%.toml}" > /dev/null
    done
  done
  for line in "${edge[@]}"; do
    name=${line%%|*} keys=${line#*|}
    g="$work/$case-reference-$name.toml"
    variant "$base" reference "$keys" "$g"
    "$bin/plant-sim" in-process "$g" --out "${g%.toml}" > /dev/null
  done
}

start=$SECONDS
fly static &
static_pid=$!
fly adaptive
wait "$static_pid"
for case in static adaptive; do
  for feedback in reference measured; do
    run="$work/$case-$feedback-as-built"
    "$bin/plant-sim" plot "$run" > /dev/null
    mkdir -p "$docs/$case-$feedback"
    rm -f "$docs/$case-$feedback"/*.png
    cp "$run"/figures/{flight_paths,tracking_error}.png "$run/summary.json" "$docs/$case-$feedback/"
    [ ! -f "$run/figures/deviation_from_ideal.png" ] ||
      cp "$run/figures/deviation_from_ideal.png" "$docs/$case-$feedback/"
  done
done

python3 - "$work" "$docs/table.md" "${variants[@]%%|*}" -- "${edge[@]%%|*}" <<'PY'
import csv, json, math, sys

work, table = sys.argv[1], sys.argv[2]
rest = sys.argv[3:]
cut = rest.index("--")
variants, edge = rest[:cut], rest[cut + 1:]

def ideal_positions(case):
    out = {}
    with open(f"{work}/{case}-ideal/trajectory.csv") as f:
        for r in csv.DictReader(f):
            out[(r["t"], int(r["agent"]))] = (float(r["px"]), float(r["py"]))
    return out

def row(case, feedback, name, ideal):
    d = f"{work}/{case}-{feedback}-{name}"
    s = json.load(open(f"{d}/summary.json"))
    per = s["vehicles"]["per_agent"]
    off = s["initial_offsets"]
    track_xy = dev_xy = 0.0
    sq, rows, last = {}, {}, {}
    with open(f"{d}/vehicles.csv") as f:
        for r in csv.DictReader(f):
            if r["phase"] != "formation":
                continue
            i, p = int(r["agent"]), (float(r["px"]), float(r["py"]))
            if r["ref_px"] and r["ref_py"]:
                e = math.hypot(p[0] - float(r["ref_px"]), p[1] - float(r["ref_py"]))
                track_xy = max(track_xy, e)
                sq[i] = sq.get(i, 0.0) + e * e
                rows[i] = rows.get(i, 0) + 1
            q = ideal[(r["t"], i)]
            dev_xy = max(dev_xy, math.hypot(p[0] - q[0], p[1] - q[1]))
            last[i] = p
    l = last[0]
    formation = max(
        math.hypot(last[i][0] - l[0] - off[i - 1][0], last[i][1] - l[1] - off[i - 1][1])
        for i in last if i > 0
    )
    has_xy = feedback == "reference"
    rms = max((math.sqrt(sq[i] / rows[i]) for i in sq), default=0.0)
    cm = lambda x: f"{100 * x:.2f}"
    return (
        f"| {case} | {feedback} | {name} "
        f"| {cm(max(a['tracking_error_max'] for a in per))} "
        f"| {cm(track_xy) if has_xy else '-'} | {cm(rms) if has_xy else '-'} "
        f"| {cm(max(a['deviation_from_ideal_max'] for a in per))} "
        f"| {cm(dev_xy)} | {cm(formation)} "
        f"| {max(a['max_tilt_deg'] for a in per):.1f} "
        f"| {sum(a['rotor_saturated_ticks'] for a in per)} |"
    )

head = (
    "| case | feedback | variant | max \\|p - p_ref\\| (cm) | x-y part (cm) | x-y rms (cm) "
    "| max deviation from ideal (cm) | x-y part (cm) | final flown formation error (cm) "
    "| max tilt (deg) | rotor-clipped ticks |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|"
)
lines = [head]
for case in ["static", "adaptive"]:
    ideal = ideal_positions(case)
    for feedback in ["reference", "measured"]:
        for name in variants:
            lines.append(row(case, feedback, name, ideal))
lines.append("")
lines.append(head)
for case in ["static", "adaptive"]:
    ideal = ideal_positions(case)
    for name in edge:
        lines.append(row(case, "reference", name, ideal))
text = "\n".join(lines) + "\n"
open(table, "w").write(text)
print(text, end="")
PY
echo "paper-flights.sh: $(( SECONDS - start )) s; runs in $work, figures and table.md in $docs" >&2
