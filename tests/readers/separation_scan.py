"""Scans a run directory's recorded states for the closest pair, with SciPy's pdist, and
compares it with summary.json's `separation`, which the plant keeps over every tick.

    target/venv/bin/python tests/readers/separation_scan.py RUN_DIR [--exact]

The positions are trajectory.csv's (px, py[, pz]; z = 0 in the plane), or for a
quadrotor run vehicles.csv's (px, py, pz) in every phase: take-off, formation, landing.
Always: the summary's `min_m` is never larger than the scan's (the plant sees every
tick, the files every `record_every`-th), to 1e-12; every recorded tick closer than
`conflict_m` lies inside one of the summary's conflicts of that pair. With --exact (a run
with record_every = 1): `min_m`, `pair` and `t` equal the scan's, and so do the
conflicts, begin, end and closest distance.

Prints one JSON object of what it found; exits 1 with the reasons when a check fails.
"""

import csv
import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial.distance import pdist

TOL = 1e-12


def recorded(run):
    """[(t, t as written, positions n x 3)] in the order written."""
    path = run / "vehicles.csv"
    if not path.exists():
        path = run / "trajectory.csv"
    ticks = defaultdict(dict)
    order = []
    with open(path) as f:
        r = csv.DictReader(f)
        axes = [a for a in ("px", "py", "pz") if a in r.fieldnames]
        for row in r:
            if row["t"] not in ticks:
                order.append(row["t"])
            p = [float(row[a]) for a in axes] + [0.0] * (3 - len(axes))
            ticks[row["t"]][int(row["agent"])] = p
    out = []
    for t in order:
        agents = ticks[t]
        out.append((float(t), t, np.array([agents[i] for i in sorted(agents)])))
    return out, path.name


def main():
    args = sys.argv[1:]
    if not args:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    run, exact = Path(args[0]), "--exact" in args
    sep = json.loads((run / "summary.json").read_text())["separation"]
    ticks, source = recorded(run)
    n = ticks[0][2].shape[0]
    rows, cols = np.triu_indices(n, k=1)
    best = (np.inf, None, None)
    close = []  # (pair, t, d) of every recorded tick in conflict
    limit = sep["conflict_m"]
    for t, _, p in ticks:
        d = pdist(p)
        k = int(np.argmin(d))
        if d[k] < best[0]:
            best = (float(d[k]), [int(rows[k]), int(cols[k])], t)
        if limit is not None:
            for k in np.flatnonzero(d < limit):
                close.append(([int(rows[k]), int(cols[k])], t, float(d[k])))
    problems = []
    found = {"source": source, "ticks": len(ticks), "scan_min_m": best[0], "scan_pair": best[1],
             "scan_t": best[2], "summary": sep}
    if sep["min_m"] is None:
        problems.append(f"summary.json has no separation, the recorded ticks' closest is {best[0]}")
    elif not sep["min_m"] <= best[0] + TOL:
        problems.append(f"summary min_m {sep['min_m']} is larger than the recorded ticks' {best[0]}")
    if exact and sep["min_m"] is not None:
        if abs(sep["min_m"] - best[0]) > TOL or sep["pair"] != best[1] or abs(sep["t"] - best[2]) > TOL:
            problems.append(f"summary {sep['min_m']} {sep['pair']} at {sep['t']}, scan {best}")
    conflicts = sep["conflicts"]
    end = ticks[-1][0]
    for pair, t, d in close:
        inside = [c for c in conflicts if c["pair"] == pair and c["t"] - TOL <= t <= (c["until"] if c["until"] is not None else end) + TOL]
        if not inside:
            problems.append(f"pair {pair} is {d} m apart at t = {t}, in no conflict of the summary")
        elif inside[0]["min_m"] > d + TOL:
            problems.append(f"conflict {inside[0]} says closest {inside[0]['min_m']}, a recorded tick has {d}")
    if exact and limit is not None:
        # the same intervals, rebuilt from consecutive recorded ticks
        mine, open_ = [], {}
        prev = {}
        for t, _, p in ticks:
            d = pdist(p)
            now = set()
            for k in np.flatnonzero(d < limit):
                pair = (int(rows[k]), int(cols[k]))
                now.add(pair)
                if pair not in open_:
                    open_[pair] = len(mine)
                    mine.append({"pair": list(pair), "t": t, "until": t, "min_m": float(d[k])})
                c = mine[open_[pair]]
                c["until"], c["min_m"] = t, min(c["min_m"], float(d[k]))
            for pair in list(open_):
                if pair not in now:
                    del open_[pair]
        for pair, i in open_.items():
            mine[i]["until"] = None
        mine.sort(key=lambda c: (c["t"], c["pair"]))
        theirs = sorted(conflicts, key=lambda c: (c["t"], c["pair"]))
        same = len(mine) == len(theirs) and all(
            a["pair"] == b["pair"] and abs(a["t"] - b["t"]) <= TOL and abs(a["min_m"] - b["min_m"]) <= TOL
            and (a["until"] is None) == (b["until"] is None)
            and (a["until"] is None or abs(a["until"] - b["until"]) <= TOL)
            for a, b in zip(mine, theirs))
        if not same:
            problems.append(f"the summary's conflicts {theirs} are not the scan's {mine}")
        found["scan_conflicts"] = len(mine)
    print(json.dumps(found, indent=1))
    if problems:
        for p in problems:
            print(f"separation_scan: {p}", file=sys.stderr)
        sys.exit(1)


if __name__ == "__main__":
    main()
