"""cflib on the wire between the swarm and one Crazyflie: what the swarm sends it.

A UDP relay between the ground side that flies a Crazyflie (vehicle-plant) and one
simulated Crazyflie: the ground sends to --listen, the relay forwards each datagram
unchanged to --vehicle from a second socket, and what the vehicle answers goes back to the
ground's address (the source of the newest ground datagram). Each datagram is one CRTP
packet (header byte + data, no checksum: cflib 0.1.34's UDP driver). The ground's are
parsed with Bitcraze's cflib (CRTPPacket, and the struct formats of its commander, high-level
commander and supervisor) and checked against the contract of the vehicle link:

- only these ports and channels come from the ground: 15 link (0 echo, 1 source), 13
  platform (1 version), 5 log (0 TOC, 1 control), 2 param (0 TOC, 1 read, 2 write), 7
  generic commander (0 setpoints, 1 meta), 8 high-level commander (0), 9 supervisor (1);
- every generic setpoint is full state (type 6, `<BhhhhhhhhhIhhh`): its position (mm, the
  vehicle's frame, plus --origin: the world) inside --fence-min..--fence-max (inclusive),
  the compressed quaternion 0xC0000000 (yaw 0), the three rates 0;
- the full-state rate, from the first setpoint to notify_setpoint_stop (7/1 `<BI` type 0):
  on average at least --rate less 2 % (the clock), no gap above 3 periods;
- the sequence, in order: the protocol-version request (13/1 `00`) before any TOC request,
  the log TOC before the param TOC; the arming request (9/1 `01 01`) before the high-level
  take-off (8/0 cmd 7 `<BBff?f`), the take-off before the first go_to (cmd 12
  `<BBBBfffff`), a go_to before the first full-state setpoint, notify_setpoint_stop after
  the last setpoint and before the high-level land (cmd 8), the high-level stop (cmd 3)
  after the land; no setpoint after the notify, no take-off after the land;
- the take-off height (+ origin z) and every go_to target (+ origin, absolute) in the fence.

The report (JSON on stdout) gives the packets per port, each step's first time on
CLOCK_MONOTONIC (Python's time.monotonic()): protocol, log_toc, param_toc, arm, takeoff,
goto, first_setpoint, last_setpoint, notify_stop, land, stop; setpoint_rate_hz, max_gap_s,
setpoints (those in the rate's window), outside_fence (setpoints and high-level targets) and
problems. It runs until the ground has been silent for --quiet s after the high-level stop
(or --timeout), and exits 1 when a check failed or a step is missing, else 0.
"""

import argparse
import json
import select
import socket
import struct
import sys
import time

from cflib.crtp.crtpstack import CRTPPacket, CRTPPort

ALLOWED = {  # port: channels the ground may use
    CRTPPort.LINKCTRL: {0, 1},
    CRTPPort.PLATFORM: {1},
    CRTPPort.LOGGING: {0, 1},
    CRTPPort.PARAM: {0, 1, 2},
    CRTPPort.COMMANDER_GENERIC: {0, 1},
    CRTPPort.SETPOINT_HL: {0},
    CRTPPort.SUPERVISOR: {1},
}
FULL_STATE = "<BhhhhhhhhhIhhh"  # commander.py send_full_state_setpoint
NOTIFY = "<BI"  # commander.py send_notify_setpoint_stop
TAKEOFF_LAND = "<BBff?f"  # high_level_commander.py takeoff / land (TAKEOFF_2, LAND_2)
GO_TO_2 = "<BBBBfffff"  # high_level_commander.py go_to, protocol >= 8
TYPE_FULL_STATE, TYPE_NOTIFY = 6, 0
HL_STOP, HL_TAKEOFF, HL_LAND, HL_GO_TO = 3, 7, 8, 12
QUAT_YAW0 = 0xC0000000  # compress_quaternion((0, 0, 0, 1))
STEPS = ["protocol", "log_toc", "param_toc", "arm", "takeoff", "goto", "first_setpoint",
         "last_setpoint", "notify_stop", "land", "stop"]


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
    ap.add_argument("--listen", type=addr, required=True, help="IP:PORT the ground sends to (its udp:// URI)")
    ap.add_argument("--vehicle", type=addr, required=True, help="IP:PORT of the simulated Crazyflie")
    ap.add_argument("--rate", type=float, required=True, help="the configured setpoint rate, Hz")
    ap.add_argument("--fence-min", type=triple, required=True, help="x,y,z of the fence's corner, world m")
    ap.add_argument("--fence-max", type=triple, required=True)
    ap.add_argument("--origin", type=triple, default=[0.0, 0.0, 0.0],
                    help="the vehicle frame's origin in the world (world = vehicle + origin)")
    ap.add_argument("--quiet", type=float, default=1.0, help="s of ground silence after the stop that end the run")
    ap.add_argument("--timeout", type=float, default=300.0)
    ap.add_argument("--ready", help="a file written once both sockets are bound")
    a = ap.parse_args()
    from_ground = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    from_ground.bind(a.listen)
    to_vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to_vehicle.bind(("0.0.0.0", 0))
    if a.ready:
        with open(a.ready, "w") as f:
            f.write("listening\n")

    problems = []
    counts = {}
    first = {}  # step -> (time, packet index): the index orders packets of equal times
    setpoints = []  # times of the full-state setpoints before the notify
    outside = 0
    ground_addr = None
    last_ground = None
    start = time.monotonic()
    n = 0

    def problem(t, text):
        if len(problems) < 50:
            problems.append(f"{t:.3f}: {text}")

    def step(name, t):
        first.setdefault(name, (t, n))

    def in_fence(t, what, world, axes=(0, 1, 2)):
        nonlocal outside
        if all(a.fence_min[r] - 1e-6 <= world[r] <= a.fence_max[r] + 1e-6 for r in axes):
            return
        outside += 1
        problem(t, f"{what} at world {[w if w is None else round(w, 3) for w in world]} leaves the fence {a.fence_min}..{a.fence_max}")

    def check(pk, t):
        port, ch, d = pk.port, pk.channel, bytes(pk.data)
        if port not in ALLOWED or ch not in ALLOWED[port]:
            problem(t, f"port {port} channel {ch} ({d.hex(' ')}), which the ground never sends")
            return
        if port == CRTPPort.PLATFORM and d[:1] == b"\0":
            step("protocol", t)
        elif port == CRTPPort.LOGGING and ch == 0:
            step("log_toc", t)
        elif port == CRTPPort.PARAM and ch == 0:
            step("param_toc", t)
        elif port == CRTPPort.SUPERVISOR and d == b"\x01\x01":
            step("arm", t)
        elif port == CRTPPort.COMMANDER_GENERIC and ch == 0:
            if d[:1] != bytes([TYPE_FULL_STATE]) or len(d) != struct.calcsize(FULL_STATE):
                problem(t, f"a generic setpoint {d.hex(' ')}: not a full state (type 6, 29 bytes)")
                return
            v = struct.unpack(FULL_STATE, d)
            in_fence(t, "a full-state setpoint", [v[1 + r] / 1000.0 + a.origin[r] for r in range(3)])
            if v[10] != QUAT_YAW0:
                problem(t, f"a full-state quaternion {v[10]:#010x}, not yaw 0 ({QUAT_YAW0:#010x})")
            if v[11:14] != (0, 0, 0):
                problem(t, f"full-state rates {v[11:14]}, not 0")
            step("first_setpoint", t)
            first["last_setpoint"] = (t, n)
            if "notify_stop" in first:
                problem(t, "a full-state setpoint after notify_setpoint_stop")
            else:
                setpoints.append(t)
        elif port == CRTPPort.COMMANDER_GENERIC and ch == 1:
            if len(d) != struct.calcsize(NOTIFY) or d[0] != TYPE_NOTIFY:
                problem(t, f"a meta command {d.hex(' ')}: not notify_setpoint_stop `<BI` type 0")
            else:
                step("notify_stop", t)
        elif port == CRTPPort.SETPOINT_HL:
            cmd = d[0] if d else None
            try:
                if cmd == HL_TAKEOFF:
                    _, _, height, _, _, _ = struct.unpack(TAKEOFF_LAND, d)
                    if "land" in first:
                        problem(t, "a take-off after the land")
                    in_fence(t, "the take-off height", [None, None, height + a.origin[2]], axes=(2,))
                    step("takeoff", t)
                elif cmd == HL_GO_TO:
                    _, _, relative, _, x, y, z, _, _ = struct.unpack(GO_TO_2, d)
                    if relative:
                        problem(t, "a relative go_to: its target is not checkable")
                    in_fence(t, "a go_to target", [x + a.origin[0], y + a.origin[1], z + a.origin[2]])
                    step("goto", t)
                elif cmd == HL_LAND:
                    struct.unpack(TAKEOFF_LAND, d)
                    step("land", t)
                elif cmd == HL_STOP:
                    step("stop", t)
            except struct.error as e:
                problem(t, f"high-level command {d.hex(' ')}: {e}")

    while True:
        now = time.monotonic()
        if now - start > a.timeout:
            problem(now, f"timed out after {a.timeout} s" + ("" if "stop" not in first else
                    f": the ground was never silent for {a.quiet} s after the high-level stop"))
            break
        if "stop" in first and last_ground is not None and now - last_ground > a.quiet:
            break
        ready, _, _ = select.select([from_ground, to_vehicle], [], [], 0.1)
        for s in ready:
            try:
                data, src = s.recvfrom(65535)
            except OSError:  # an ICMP error from the other side's closed port
                continue
            t = time.monotonic()
            try:
                if s is to_vehicle:
                    if ground_addr is not None:
                        from_ground.sendto(data, ground_addr)
                    continue
                ground_addr, last_ground = src, t
                to_vehicle.sendto(data, a.vehicle)
            except OSError:
                pass
            n += 1
            if not data:
                problem(t, "an empty datagram from the ground")
                continue
            pk = CRTPPacket(data[0], data[1:])
            if not pk.is_data_size_valid():
                problem(t, f"a datagram of {len(data)} bytes: a CRTP packet holds {pk.MAX_DATA_SIZE} data bytes at most")
            counts[str(pk.port)] = counts.get(str(pk.port), 0) + 1
            check(pk, t)

    end = time.monotonic()
    # the full-state rate: first setpoint to the notify (its gap after the last one counts)
    rate = longest = None
    window = setpoints + ([first["notify_stop"][0]] if "notify_stop" in first else [])
    if len(setpoints) >= 2:
        span = setpoints[-1] - setpoints[0]
        rate = (len(setpoints) - 1) / span if span > 0 else 0.0
        longest = max(y - x for x, y in zip(window, window[1:]))
        if rate < a.rate * 0.98:
            problem(end, f"full-state setpoints at {rate:.2f} Hz on average, below the configured {a.rate} Hz")
        if longest > 3.0 / a.rate:
            problem(end, f"a {longest * 1e3:.0f} ms gap between full-state setpoints (more than 3 periods of {a.rate} Hz)")
    else:
        problem(end, f"{len(setpoints)} full-state setpoint(s) before notify_setpoint_stop")
    # the order of the steps (by packet index)
    order = [("protocol", "log_toc"), ("protocol", "param_toc"), ("log_toc", "param_toc"), ("arm", "takeoff"),
             ("takeoff", "goto"), ("goto", "first_setpoint"), ("last_setpoint", "notify_stop"),
             ("notify_stop", "land"), ("land", "stop")]
    for before, after in order:
        if before in first and after in first and first[before][1] >= first[after][1]:
            problem(end, f"{after} ({first[after][0]:.3f}) not after {before} ({first[before][0]:.3f})")
    missing = [s for s in STEPS if s not in first]
    for s in missing:
        problem(end, f"no {s}")
    report = {
        "ok": not problems,
        "problems": problems,
        "missing": missing,
        "counts": counts,
        **{s: first[s][0] if s in first else None for s in STEPS},
        "setpoint_rate_hz": rate,
        "max_gap_s": longest,
        "setpoints": len(setpoints),
        "outside_fence": outside,
    }
    print(json.dumps(report))
    return 0 if not problems and not missing else 1


if __name__ == "__main__":
    sys.exit(main())
