"""Checks a run directory's recordings with the field's own readers, none written here.

    target/venv/bin/python tests/readers/check_run.py RUN_DIR [--expect-event TEXT ...]

- run.rrd, with the Python rerun-sdk of the Rust SDK's release: every entity path of the
  contract (observers/view/src/scene.rs) is there, the number of frames of `world/agents` equals the
  recorded ticks of trajectory.csv, and the positions equal the trajectory's at each t
  (to float32, what Rerun stores).
- run.mcap, with rosbags (as a ROS 2 bag, decoded from the schemas in the file alone) and
  with Foxglove's mcap reader (summary, statistics, the ros2 profile): every message of
  every topic deserialises, and the positions of /formation/agents and of each
  /formation/agent_<i>/odom equal trajectory.csv at the same t, exactly, with the
  identity orientation and no body rates.
- A quadrotor run (a vehicles.csv beside them): in run.rrd each vehicle's pose
  (`world/vehicles/agent-<i>`, a Transform3D) is at every recorded tick its position and
  attitude q in vehicles.csv (to float32, what Rerun stores); in run.mcap the poses of
  /formation/agents and of each odom are the vehicles' p and q, the odom's twist their
  body-frame velocity R^T v and body rates w, at the same t, to 1e-12.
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


def vehicles(run):
    """The formation rows of vehicles.csv as {t (string as written): {agent: {p, v, q, w,
    ref}}}, q scalar first as written; None without the file (no quadrotor)."""
    path = run / "vehicles.csv"
    if not path.exists():
        return None
    rows = defaultdict(dict)
    with open(path) as f:
        for row in csv.DictReader(f):
            if row["phase"] != "formation":
                continue
            num = lambda names: [float(row[n]) if row[n] != "" else float("nan") for n in names]
            rows[row["t"]][int(row["agent"])] = {
                "p": num(("px", "py", "pz")),
                "v": num(("vx", "vy", "vz")),
                "q": num(("qw", "qx", "qy", "qz")),
                "w": num(("wx", "wy", "wz")),
                "ref": num(("ref_px", "ref_py", "ref_pz")),
            }
    return rows


def rotation(q):
    """Body to world of q = (w, x, y, z), normalised first, as the vehicle model takes it."""
    n = sum(c * c for c in q) ** 0.5
    w, x, y, z = (c / n for c in q)
    return [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]


def body_velocity(q, v):
    r = rotation(q)
    return [sum(r[i][j] * v[i] for i in range(3)) for j in range(3)]


def xyzw(q):
    return [q[1], q[2], q[3], q[0]]


def far(a, b):
    return max(abs(x - y) for x, y in zip(a, b))


def key(t_seconds, decimals):
    return f"{t_seconds:.{decimals}f}"


def check_rrd(run, summary, traj, veh, dim, decimals, problems):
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
    if veh is not None:
        for s in ("world", "relative"):
            want.add(f"/{s}/references")
            for i in range(n + 1):
                name = "leader" if i == 0 else f"agent-{i}"
                want |= {f"/{s}/vehicles/{name}{e}" for e in ("", "/body", "/thrust")}
    elif any(p.startswith(("/world/vehicles", "/relative/vehicles")) for p in paths):
        problems.append("run.rrd draws vehicles of a run without quadrotors")
    missing = sorted(want - paths)
    if missing:
        problems.append(f"run.rrd lacks entity paths {missing}")
    found["entity_paths"] = len(paths)
    names = {("leader" if i == 0 else f"agent-{i}"): i for i in range(n + 1)}
    poses = defaultdict(dict)  # agent: {t: (translation, quaternion xyzw)}

    frames = {}
    events = []
    seconds = lambda t: t.total_seconds() if hasattr(t, "total_seconds") else t / 1e9
    for chunk in store.stream():
        path = chunk.entity_path
        vehicle = path.removeprefix("/world/vehicles/")
        if chunk.is_static or (path not in ("/world/agents", "/events") and vehicle not in names):
            continue
        batch = chunk.to_record_batch()
        cols = batch.schema.names
        t_col = batch.column(cols.index("t")).to_pylist()
        if vehicle in names:
            tr = batch.column(cols.index("Transform3D:translation")).to_pylist()
            qs = batch.column(cols.index("Transform3D:quaternion")).to_pylist()
            for t, a, b in zip(t_col, tr, qs):
                if a is not None and b is not None:
                    poses[names[vehicle]][seconds(t)] = (a[0], b[0])
        elif path == "/world/agents":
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
    if veh is not None:
        # Rerun keeps a Transform3D in float32: each value is the float64 of vehicles.csv
        # rounded once, within 2^-24 relative (6e-8)
        worst_p = worst_q = 0.0
        counts = []
        for i in range(n + 1):
            counts.append(len(poses[i]))
            for t, (tr, q) in poses[i].items():
                row = veh.get(key(t, decimals), {}).get(i)
                if row is None:
                    problems.append(f"run.rrd has a pose of vehicle {i} at t = {t} that vehicles.csv has not")
                    break
                worst_p = max(worst_p, max(abs(a - b) / max(1.0, abs(b)) for a, b in zip(tr, row["p"])))
                worst_q = max(worst_q, far(q, xyzw(row["q"])))
        found["rrd_vehicle_poses"] = counts
        found["rrd_worst_vehicle_position_error"] = worst_p
        found["rrd_worst_quaternion_difference"] = worst_q
        if any(c != len(traj) for c in counts):
            problems.append(f"run.rrd has {counts} poses per vehicle, trajectory.csv {len(traj)} recorded ticks")
        if worst_p > 1e-7 or worst_q > 1e-7:
            problems.append(f"run.rrd vehicle poses differ from vehicles.csv by {worst_p:.3g} (position, relative) and {worst_q:.3g} (quaternion); float32 allows 6e-8")
    found["rrd_events"] = len(events)
    return found, events


def check_mcap(run, traj, veh, dim, decimals, problems):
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
    worst = 0.0  # positions: the same float64s
    worst_att = 0.0  # orientation, body velocity, body rates
    compared = 0
    odoms = 0
    identity = [0.0, 0.0, 0.0, 1.0]

    tilt = [0.0]  # the largest |(qx, qy, qz)| seen: how far from the identity they turned

    def pose_of(i, row_t, pose):
        """The differences of a pose from what it should be: (position, orientation)."""
        p = [pose.position.x, pose.position.y, pose.position.z]
        o = pose.orientation
        q = [o.x, o.y, o.z, o.w]
        tilt[0] = max(tilt[0], sum(c * c for c in q[:3]) ** 0.5)
        if veh is None:
            return far(p[:dim], traj[row_t][i]), far(q, identity)
        v = veh[row_t][i]
        return far(p, v["p"]), far(q, xyzw(v["q"]))

    with AnyReader([run / "run.mcap"], default_typestore=store) as bag:
        for conn, stamp, raw in bag.messages():
            msg = bag.deserialize(raw, conn.msgtype)
            per_type[conn.msgtype] += 1
            if conn.topic == "/rosout":
                events.append(msg.msg)
                continue
            if conn.topic not in ("/formation/agents",) and not conn.topic.endswith("/odom"):
                continue
            t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            row_t = key(t, decimals)
            if row_t not in traj or (veh is not None and row_t not in veh):
                if conn.topic == "/formation/agents":
                    problems.append(f"/formation/agents at t = {t} is no recorded tick of trajectory.csv / vehicles.csv")
                continue
            if conn.topic == "/formation/agents":
                for i, pose in enumerate(msg.poses):
                    dp, dq = pose_of(i, row_t, pose)
                    worst, worst_att = max(worst, dp), max(worst_att, dq)
                compared += 1
            else:
                i = int(conn.topic.split("/")[2].removeprefix("agent_"))
                dp, dq = pose_of(i, row_t, msg.pose.pose)
                tw = msg.twist.twist
                lin = [tw.linear.x, tw.linear.y, tw.linear.z]
                ang = [tw.angular.x, tw.angular.y, tw.angular.z]
                if veh is None:
                    dw = far(ang, [0.0, 0.0, 0.0])
                else:
                    v = veh[row_t][i]
                    dw = max(far(lin, body_velocity(v["q"], v["v"])), far(ang, v["w"]))
                worst, worst_att = max(worst, dp), max(worst_att, dq, dw)
                odoms += 1
    found["mcap_types"] = dict(sorted(per_type.items()))
    found["mcap_frames_compared"] = compared
    found["mcap_odometry_compared"] = odoms
    found["mcap_worst_position_difference"] = worst
    found["mcap_worst_attitude_difference"] = worst_att
    found["mcap_largest_rotation"] = tilt[0]
    found["mcap_poses_of"] = "vehicles.csv" if veh is not None else "trajectory.csv"
    for ty in ("geometry_msgs/msg/PoseArray", "visualization_msgs/msg/MarkerArray", "nav_msgs/msg/Odometry",
               "geometry_msgs/msg/Vector3Stamped", "std_msgs/msg/Float64MultiArray", "rosgraph_msgs/msg/Clock"):
        if per_type.get(ty, 0) == 0:
            problems.append(f"run.mcap has no {ty} message")
    if compared != len(traj):
        problems.append(f"run.mcap has {compared} PoseArray frames, trajectory.csv {len(traj)} recorded ticks")
    if worst != 0.0:
        problems.append(f"run.mcap positions differ from {found['mcap_poses_of']} by {worst} (they are the same float64s)")
    if worst_att > 1e-12:
        what = "the vehicles' q, R^T v and w" if veh is not None else "the identity and zero body rates"
        problems.append(f"run.mcap orientations and twists differ from {what} by {worst_att:.3g} (more than 1e-12)")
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
    veh = vehicles(run)
    decimals = len(repr(summary["dt"]).split(".")[1]) if "." in repr(summary["dt"]) else 0
    problems = []
    found = {"run": str(run)}
    rrd_events, mcap_events = [], []
    if (run / "run.rrd").exists():
        f, rrd_events = check_rrd(run, summary, traj, veh, dim, decimals, problems)
        found.update(f)
    else:
        problems.append("no run.rrd")
    if (run / "run.mcap").exists():
        f, mcap_events = check_mcap(run, traj, veh, dim, decimals, problems)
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
