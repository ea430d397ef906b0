#!/usr/bin/env bash
# The scenarios of docs/beyond-the-paper.md "Keeping the vehicles apart": each of
# graphs/{swap,crossing,shrink}-cbf.toml and graphs/paper-{static,adaptive}-flight-safety.toml
# flown in process without the safety filter (filter = "none") and with it, as double
# integrators and as Crazyflies (model = "quadrotor", the [vehicle] of
# graphs/paper-adaptive-flight-cf.toml, starting at rest after take-off). Prints the table
# of that section: the closest approach and the conflicts, when the formation came within
# 0.1 and 0.01, its final error, and the ticks the filter changed or fell back. The runs
# are kept in runs/safety-study/ (or DIR/runs with --out DIR, the table in DIR/table.md).
#
#   scripts/safety-study.sh [--out DIR]
source "$(dirname "${BASH_SOURCE[0]}")/lib.sh"
work=runs/safety-study
out_dir_option "usage: scripts/safety-study.sh [--out DIR]" "$@"
table=""
[ -z "$out_dir" ] || { work="$out_dir/runs" table="$out_dir/table.md"; }
cd "$here"
build swarm
rm -rf "$work"
mkdir -p "$work"

quad='[vehicle]\nparams = "crazyflie"\nfeedback = "reference"\naltitude = 1.0\nsubsteps = 1\ntakeoff_speed = 0.3\n'
for g in swap-cbf crossing-cbf shrink-cbf paper-static-flight-safety paper-adaptive-flight-safety; do
  for model in double-integrator quadrotor; do
    for filter in none cbf; do
      f="$work/$g-$model-$filter.toml"
      sed -e "s/^filter = \"cbf\"/filter = \"$filter\"/" "graphs/$g.toml" > "$f"
      if [ "$model" = quadrotor ]; then
        sed -i -e 's/^model = "double-integrator"/model = "quadrotor"/' \
          -e 's/^v = \[.*\]/v = [0.0, 0.0]/' \
          -e "s/^\[followers\]/${quad//\//\\/}\n[followers]/" "$f"
      fi
      target/release/plant-sim in-process "$f" --out "$work/$g-$model-$filter" > /dev/null
    done
  done
done

python3 - "$work" "$table" <<'PY'
import json, sys
from pathlib import Path
work, table = Path(sys.argv[1]), sys.argv[2]
rows = ["| scenario | model | filter | closest, m | conflicts | < 0.1 from, s | < 0.01 from, s | final error | changed / fallback ticks |",
        "|---|---|---|---|---|---|---|---|---|"]
t = lambda x: "never" if x is None else f"{x:.2f}"
for g in ["swap-cbf", "crossing-cbf", "shrink-cbf", "paper-static-flight-safety", "paper-adaptive-flight-safety"]:
    for model in ["double-integrator", "quadrotor"]:
        for flt in ["none", "cbf"]:
            s = json.loads((work / f"{g}-{model}-{flt}" / "summary.json").read_text())
            sep = s["separation"]
            sf = s.get("safety_filter")
            ticks = "-" if sf is None else f'{sum(sf["filtered_ticks"])} / {sum(sf["fallback_ticks"])}'
            rows.append(f'| {g} | {model} | {flt} | {sep["min_m"]:.3f} | {len(sep["conflicts"])} | '
                        f'{t(s["settled_0_1_at"])} | {t(s["settled_0_01_at"])} | {s["final_max_error"]:.3g} | {ticks} |')
text = "\n".join(rows) + "\n"
print(text, end="")
if table:
    Path(table).write_text(text)
PY
