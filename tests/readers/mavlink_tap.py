"""pymavlink on the wire between the swarm and one vehicle: what the swarm sends it.

A UDP relay between a MAVLink vehicle and the ground side that flies it (vehicle-plant):
the vehicle sends to --listen, the relay forwards to --ground, and what the ground answers
goes back to the vehicle's address. Every datagram is forwarded unchanged; the ones from
the ground are parsed with ArduPilot's pymavlink (MAVLink 2, the common dialect) and
checked against the contract of the vehicle link:

- only HEARTBEAT, SET_POSITION_TARGET_LOCAL_NED and COMMAND_LONG come from the ground;
- the ground's heartbeat: MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, from --system-id, about
  1 Hz (no gap above 1.5 s once it started);
- every setpoint: MAV_FRAME_LOCAL_NED, addressed to the vehicle, yaw 0, a type mask that
  is the feedback mode's (--mask, repeatable) or the position-only hold;
- the setpoint rate, from the first setpoint to MAV_CMD_NAV_LAND: on average at least
  --rate (less 2 % for the clock), and no gap longer than 3 periods (after an ArduPilot
  MAV_CMD_NAV_TAKEOFF the window starts again: a GUIDED target during that climb would end
  it, so the climb is the autopilot's own);
- no setpoint's position outside --fence (world frame ENU; the vehicle's local NED origin
  at --origin);
- the commands, in order: setpoints streaming for more than 1 s before the arming, ARM
  before the first mode change or take-off, NAV_LAND after every mode change and take-off
  (only a disarm may follow it).

The report also gives each command's and the last setpoint's time on CLOCK_MONOTONIC
(Python's time.monotonic()), for a test that acts on the vehicle at a known time.

It runs until the ground has been silent for --quiet seconds after a landing command (or
--timeout), then prints a JSON report and exits 1 when any check failed.
"""

import argparse
import json
import select
import socket
import sys
import time

from pymavlink.dialects.v20 import common as mavlink2

ALLOWED = {
    mavlink2.MAVLINK_MSG_ID_HEARTBEAT,
    mavlink2.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    mavlink2.MAVLINK_MSG_ID_COMMAND_LONG,
}

# POSITION_TARGET_TYPEMASK: velocity, acceleration, force, yaw and yaw rate ignored
HOLD_MASK = (
    mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
POS_IGNORE = (
    mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE,
    mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE,
    mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE,
)


def addr(text):
    host, port = text.rsplit(":", 1)
    return host, int(port)


def triple(text):
    v = [float(x) for x in text.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError(f"{text!r}: three numbers x,y,z")
    return v


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--listen", type=addr, required=True, help="host:port the vehicle sends to")
    ap.add_argument("--ground", type=addr, required=True, help="host:port of the ground side (its udpin)")
    ap.add_argument("--system-id", type=int, default=255, help="the ground's system id")
    ap.add_argument("--target", type=int, required=True, help="the vehicle's system id")
    ap.add_argument("--rate", type=float, required=True, help="the configured setpoint rate, Hz")
    ap.add_argument("--feedback", choices=["reference", "measured"], required=True,
                    help="the [vehicle] feedback mode: which type masks are the swarm's")
    ap.add_argument("--dim", type=int, choices=[2, 3], required=True)
    ap.add_argument("--fence-min", type=triple, required=True)
    ap.add_argument("--fence-max", type=triple, required=True)
    ap.add_argument("--origin", type=triple, default=[0.0, 0.0, 0.0])
    ap.add_argument("--quiet", type=float, default=3.0)
    ap.add_argument("--no-landing", action="store_true",
                    help="the swarm gives this vehicle up without landing it (a pilot took it over): "
                         "no NAV_LAND is due, and the relay ends after --quiet s of silence from the ground")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--ready", help="a file written once the relay listens")
    a = ap.parse_args()
    # the reference: position, velocity and acceleration on every axis, yaw (0) but no yaw
    # rate; the take-off and landing fly such setpoints too. Measured: the acceleration
    # alone on the formation's axes (dim = 2 keeps the held height's z position, velocity).
    reference = mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    measured = reference | POS_IGNORE[0] | POS_IGNORE[1] \
        | mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
    if a.dim == 3:
        measured |= POS_IGNORE[2] | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    a.mask = [reference] if a.feedback == "reference" else [reference, measured]
    from_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    from_vehicle.bind(a.listen)
    to_ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to_ground.bind(("0.0.0.0", 0))
    if a.ready:
        with open(a.ready, "w") as f:
            f.write("listening\n")

    mav = mavlink2.MAVLink(None)
    mav.robust_parsing = True
    problems = []
    counts = {}
    heartbeats = []
    setpoints = []  # (time, mask)
    commands = []  # (time, command id)
    outside = 0
    vehicle_addr = None
    first_setpoint = None
    last_setpoint = None
    start = time.monotonic()
    last_ground = None
    land_at = None

    def problem(text):
        if len(problems) < 50:
            problems.append(text)

    def check(msg, now):
        nonlocal outside, land_at, first_setpoint, last_setpoint
        mid = msg.get_msgId()
        name = msg.get_type()
        counts[name] = counts.get(name, 0) + 1
        if mid not in ALLOWED:
            problem(f"the ground sent {name} (id {mid}), which the vehicle link never sends")
            return
        if msg.get_srcSystem() != a.system_id:
            problem(f"{name} from system {msg.get_srcSystem()}, not the ground's {a.system_id}")
        if mid == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            if msg.type != mavlink2.MAV_TYPE_GCS or msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID:
                problem(f"ground heartbeat type {msg.type} autopilot {msg.autopilot}: not a GCS's")
            heartbeats.append(now)
        elif mid == mavlink2.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED:
            if msg.coordinate_frame != mavlink2.MAV_FRAME_LOCAL_NED:
                problem(f"setpoint in frame {msg.coordinate_frame}, not MAV_FRAME_LOCAL_NED")
            if msg.target_system != a.target:
                problem(f"setpoint to system {msg.target_system}, not the vehicle's {a.target}")
            if msg.type_mask not in a.mask and msg.type_mask != HOLD_MASK:
                problem(f"setpoint type mask {msg.type_mask:#06x}: neither the mode's {[hex(m) for m in a.mask]} nor the hold's {HOLD_MASK:#06x}")
            if msg.yaw != 0.0 and not msg.type_mask & mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE:
                problem(f"setpoint yaw {msg.yaw}, not 0")
            # local NED -> world ENU: x = E + ox, y = N + oy, z = -D + oz
            world = [msg.y + a.origin[0], msg.x + a.origin[1], -msg.z + a.origin[2]]
            ned_ignore = [POS_IGNORE[1], POS_IGNORE[0], POS_IGNORE[2]]  # world x is E (NED y)
            for r in range(3):
                if msg.type_mask & ned_ignore[r]:
                    continue
                if not (a.fence_min[r] - 1e-6 <= world[r] <= a.fence_max[r] + 1e-6):
                    outside += 1
                    problem(f"setpoint at world {world} leaves the fence {a.fence_min}..{a.fence_max}")
                    break
            if first_setpoint is None:
                first_setpoint = now
            last_setpoint = now
            if land_at is None:
                setpoints.append((now, msg.type_mask))
        elif mid == mavlink2.MAVLINK_MSG_ID_COMMAND_LONG:
            commands.append((now, msg.command))
            if msg.command == mavlink2.MAV_CMD_NAV_LAND and land_at is None:
                land_at = now
            if msg.command == mavlink2.MAV_CMD_NAV_TAKEOFF and land_at is None:
                setpoints.clear()

    while True:
        now = time.monotonic()
        if now - start > a.timeout:
            problem(f"no landing followed by {a.quiet} s of quiet within {a.timeout} s")
            break
        if (land_at is not None or (a.no_landing and last_setpoint is not None)) \
                and last_ground is not None and now - last_ground > a.quiet:
            break
        ready, _, _ = select.select([from_vehicle, to_ground], [], [], 0.2)
        for s in ready:
            data, src = s.recvfrom(65535)
            t = time.monotonic()
            if s is from_vehicle:
                vehicle_addr = src
                to_ground.sendto(data, a.ground)
            else:
                last_ground = t
                if vehicle_addr is not None:
                    from_vehicle.sendto(data, vehicle_addr)
                try:
                    msgs = mav.parse_buffer(data) or []
                except mavlink2.MAVError as e:
                    problem(f"a datagram from the ground is no MAVLink 2: {e}")
                    msgs = []
                for m in msgs:
                    if m.get_type() == "BAD_DATA":
                        problem("a datagram from the ground held bad data")
                        continue
                    check(m, t)

    # the heartbeat: about 1 Hz
    gaps = [b - a_ for a_, b in zip(heartbeats, heartbeats[1:])]
    if len(heartbeats) < 2:
        problem(f"{len(heartbeats)} ground heartbeat(s): one a second is due")
    elif max(gaps) > 1.5 or min(gaps) < 0.5:
        problem(f"ground heartbeat gaps {min(gaps):.2f} to {max(gaps):.2f} s: about 1 s is due")
    # the setpoint rate, first setpoint to the landing command
    rate = None
    longest = None
    if len(setpoints) >= 2:
        span = setpoints[-1][0] - setpoints[0][0]
        rate = (len(setpoints) - 1) / span if span > 0 else 0.0
        longest = max(b[0] - a_[0] for a_, b in zip(setpoints, setpoints[1:]))
        if rate < a.rate:
            problem(f"setpoints at {rate:.2f} Hz on average, below the configured {a.rate} Hz")
        if longest > 3.0 / a.rate:
            problem(f"a {longest * 1e3:.0f} ms gap between setpoints (more than 3 periods of {a.rate} Hz)")
    else:
        problem(f"{len(setpoints)} setpoint(s) before the landing")
    # the commands' order
    ids = [c for _, c in commands]
    arm = mavlink2.MAV_CMD_COMPONENT_ARM_DISARM
    if arm not in ids:
        problem("no MAV_CMD_COMPONENT_ARM_DISARM")
    else:
        for c in (mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_CMD_NAV_TAKEOFF):
            if c in ids and ids.index(c) < ids.index(arm):
                problem(f"command {c} before the arming")
    arm_at = next((t for t, c in commands if c == arm), None)
    if arm_at is not None and (first_setpoint is None or arm_at - first_setpoint <= 1.0):
        problem("the arming came before 1 s of setpoints had streamed")
    if mavlink2.MAV_CMD_NAV_LAND not in ids:
        if not a.no_landing:
            problem("no MAV_CMD_NAV_LAND")
    else:
        first_land = ids.index(mavlink2.MAV_CMD_NAV_LAND)
        if any(c in (mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_CMD_NAV_TAKEOFF) for c in ids[first_land:]):
            problem(f"a mode change or take-off after the landing command: {ids}")
    masks = sorted({m for _, m in setpoints})
    report = {
        "ok": not problems,
        "problems": problems,
        "counts": counts,
        "heartbeats": len(heartbeats),
        "setpoints": len(setpoints),
        "setpoint_rate_hz": rate,
        "longest_gap_s": longest,
        "masks": masks,
        "commands": ids,
        "commands_at": [[t, c] for t, c in commands],
        "last_setpoint_at": last_setpoint,
        "outside_fence": outside,
    }
    print(json.dumps(report))
    return 0 if not problems else 1


if __name__ == "__main__":
    sys.exit(main())
