"""Checks a run directory's recordings with the field's own readers, none written here.

    target/venv/bin/python tests/readers/check_run.py RUN_DIR [--expect-event TEXT ...]

- run.rrd, with the Python rerun-sdk of the Rust SDK's release: every entity path of the
  contract (view/src/scene.rs) is there, the number of frames of `world/agents` equals the
  recorded ticks of trajectory.csv, and the positions equal the trajectory's at each t
  (to float32, what Rerun stores).
- run.mcap, with rosbags (as a ROS 2 bag, decoded from the schemas in the file alone) and
  with Foxglove's mcap reader (summary, statistics, the ros2 profile): every message of
  every topic deserialises, and the positions of /formation/agents and of each
  /formation/agent_<i>/odom equal trajectory.csv at the same t, exactly.
- Each --expect-event TEXT is found among the recordings' events (Rerun `events` and
  /rosout), and the fault events equal summary.json's.

Prints one JSON object of what it found; exits 1 with the reasons when a check fails.
"""

import csv
import json
import sys
from collections import defaultdict
from pathlib import Path


def fail(problems):
    for p in problems:
        print(f"check_run: {p}", file=sys.stderr)
    sys.exit(1)


def trajectory(run):
    """{t (string as written): {agent: [positions]}} and the dimension."""
    rows = defaultdict(dict)
    with open(run / "trajectory.csv") as f:
        r = csv.DictReader(f)
        axes = [a for a in ("px", "py", "pz") if a in r.fieldnames]
        for row in r:
            rows[row["t"]][int(row["agent"])] = [float(row[a]) for a in axes]
    return rows, len(axes)


def key(t_seconds, decimals):
    return f"{t_seconds:.{decimals}f}"


def check_rrd(run, summary, traj, dim, decimals, problems):
    import rerun as rr
    import rerun.experimental as rrx

    found = {"rerun_sdk": rr.__version__}
    store = rrx.RrdReader(run / "run.rrd").store()
    paths = set(store.schema().entity_paths())
    n = summary["n"]
    want = {f"/{s}/{e}" for s in ("world", "relative") for e in ("agents", "desired", "errors", "edges", "trails")}
    want |= {"/events",
            "/gamma_hat/gamma", "/input/gamma", "/input/Delta"}
    for i in range(1, n + 1):
        want |= {f"/error_log10/agent-{i}", f"/gamma_hat/agent-{i}", f"/input/agent-{i}"}
        if summary["protocol"] == "adaptive":
            want.add(f"/alpha/agent-{i}")
    missing = sorted(want - paths)
    if missing:
        problems.append(f"run.rrd lacks entity paths {missing}")
    found["entity_paths"] = len(paths)

    frames = {}
    events = []
    for chunk in store.stream():
        path = chunk.entity_path
        if path not in ("/world/agents", "/events") or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        cols = batch.schema.names
        t_col = batch.column(cols.index("t")).to_pylist()
        if path == "/world/agents":
            pos = batch.column(cols.index("Points3D:positions")).to_pylist()
            for t, p in zip(t_col, pos):
                frames[t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9] = p
        else:
            text = batch.column(cols.index("TextLog:text")).to_pylist()
            for msgs in text:
                events.extend(msgs)
    found["rrd_frames"] = len(frames)
    if len(frames) != len(traj):
        problems.append(f"run.rrd has {len(frames)} frames of /world/agents, trajectory.csv {len(traj)} recorded ticks")
    worst = 0.0
    for t, pts in frames.items():
        row = traj.get(key(t, decimals))
        if row is None:
            problems.append(f"run.rrd has a frame at t = {t} that trajectory.csv has not")
            break
        for i, p in enumerate(pts):
            for a in range(dim):
                worst = max(worst, abs(p[a] - row[i][a]) / max(1.0, abs(row[i][a])))
    found["rrd_worst_relative_position_error"] = worst
    if worst > 1e-6:
        problems.append(f"run.rrd positions differ from trajectory.csv by up to {worst:.3g} (relative; float32 allows 1e-7)")
    found["rrd_events"] = len(events)
    return found, events


def check_mcap(run, traj, dim, decimals, problems):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    found = {}
    with open(run / "run.mcap", "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summ = reader.get_summary()
        if header.profile != "ros2":
            problems.append(f"run.mcap profile is {header.profile!r}, not 'ros2'")
        if summ is None or summ.statistics is None:
            problems.append("run.mcap has no summary section (the writer did not finish)")
            return found, []
        found["mcap_messages"] = summ.statistics.message_count
        found["mcap_schemas"] = sorted(s.name for s in summ.schemas.values())

    # an empty typestore: every type must come from the bag's own schemas
    store = get_typestore(Stores.EMPTY)
    per_type = defaultdict(int)
    events = []
    worst = 0.0
    compared = 0
    with AnyReader([run / "run.mcap"], default_typestore=store) as bag:
        for conn, stamp, raw in bag.messages():
            msg = bag.deserialize(raw, conn.msgtype)
            per_type[conn.msgtype] += 1
            if conn.topic == "/rosout":
                events.append(msg.msg)
                continue
            if conn.topic == "/formation/agents":
                t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                row = traj.get(key(t, decimals))
                if row is None:
                    problems.append(f"/formation/agents at t = {t} is no recorded tick of trajectory.csv")
                    continue
                for i, pose in enumerate(msg.poses):
                    p = [pose.position.x, pose.position.y, pose.position.z][:dim]
                    worst = max(worst, max(abs(a - b) for a, b in zip(p, row[i])))
                compared += 1
            elif conn.topic.endswith("/odom"):
                i = int(conn.topic.split("/")[2].removeprefix("agent_"))
                t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                row = traj.get(key(t, decimals))
                if row is not None:
                    p = msg.pose.pose.position
                    worst = max(worst, max(abs(a - b) for a, b in zip([p.x, p.y, p.z][:dim], row[i])))
    found["mcap_types"] = dict(sorted(per_type.items()))
    found["mcap_frames_compared"] = compared
    found["mcap_worst_position_difference"] = worst
    for ty in ("geometry_msgs/msg/PoseArray", "visualization_msgs/msg/MarkerArray", "nav_msgs/msg/Odometry",
               "geometry_msgs/msg/Vector3Stamped", "std_msgs/msg/Float64MultiArray", "rosgraph_msgs/msg/Clock"):
        if per_type.get(ty, 0) == 0:
            problems.append(f"run.mcap has no {ty} message")
    if compared != len(traj):
        problems.append(f"run.mcap has {compared} PoseArray frames, trajectory.csv {len(traj)} recorded ticks")
    if worst != 0.0:
        problems.append(f"run.mcap positions differ from trajectory.csv by {worst} (they are the same float64s)")
    found["mcap_events"] = len(events)
    return found, events


def main():
    args = sys.argv[1:]
    if not args:
        print(__doc__, file=sys.stderr)
        sys.exit(2)
    run = Path(args[0])
    expect = [args[i + 1] for i, a in enumerate(args) if a == "--expect-event"]
    summary = json.loads((run / "summary.json").read_text())
    traj, dim = trajectory(run)
    decimals = len(repr(summary["dt"]).split(".")[1]) if "." in repr(summary["dt"]) else 0
    problems = []
    found = {"run": str(run)}
    rrd_events, mcap_events = [], []
    if (run / "run.rrd").exists():
        f, rrd_events = check_rrd(run, summary, traj, dim, decimals, problems)
        found.update(f)
    else:
        problems.append("no run.rrd")
    if (run / "run.mcap").exists():
        f, mcap_events = check_mcap(run, traj, dim, decimals, problems)
        found.update(f)
    else:
        problems.append("no run.mcap")
    faults = [f"{'leader' if e['agent'] == 0 else 'agent-' + str(e['agent'])} {e['event']}" for e in summary["faults"]]
    for name, events in (("run.rrd events", rrd_events), ("run.mcap /rosout", mcap_events)):
        said = [e for e in events if any(e.endswith(f) for f in faults) or e in faults]
        if len(said) != len(faults):
            problems.append(f"{name} has {len(said)} fault events, summary.json {len(faults)}: {events}")
        for text in expect:
            if not any(text in e for e in events):
                problems.append(f"{name} has no event containing {text!r}: {events}")
    found["faults"] = faults
    print(json.dumps(found, indent=1))
    if problems:
        fail(problems)


if __name__ == "__main__":
    main()
