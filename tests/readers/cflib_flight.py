"""Flies one simulated Crazyflie with Bitcraze's cflib, as a ground station flies a real one.

    target/venv/bin/python tests/readers/cflib_flight.py --uri udp://127.0.0.1:PORT
        [--start X Y] [--height M] [--dx M] [--tolerance M] [--timeout S]

cflib 0.1.34 (none of it written here), over its own UDP driver (one CRTP packet a
datagram, as for CrazySim):

1. opens the link and waits for `fully_connected` (link source, protocol version, log
   TOC, memories, param TOC and every param value), and checks the protocol version (12);
2. logs the state estimate (`stateEstimate.x/y/z/vx/vy/vz`, one block) and the battery
   and supervisor (`pm.vbat`, `supervisor.info`, a second block: one block holds at most
   26 value bytes); checks that it stands on the ground, with --start at that x, y of its
   own frame;
3. sets a parameter (`hlCommander.vtoff`) and reads it back from the vehicle;
4. takes off with the high-level commander to --height in 2 s and waits until it hovers
   there;
5. streams full-state setpoints (`send_full_state_setpoint`, 50 Hz) along a smooth path
   --dx metres along x, then holds the end for a second: it must be within --tolerance of
   it;
6. hands back to the high-level commander (`send_notify_setpoint_stop`), lands it (`land`
   to 0 m in 2 s) and waits until it is on the ground, motors off.

Every wait has a deadline (the whole flight --timeout). Prints one line per step on stderr
and, at the end, one JSON object on stdout; exits 1 with the step that failed.
"""

import argparse
import importlib.metadata
import json
import math
import sys
import threading
import time

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.log import LogConfig

# supervisor.info bits (crazyflie-firmware supervisor.c: updateLogData)
CAN_FLY = 0x008
IS_FLYING = 0x010


class Failed(Exception):
    pass


def say(msg):
    print(f"{time.monotonic() - T0:7.3f} s  {msg}", file=sys.stderr, flush=True)


T0 = time.monotonic()


class Telemetry:
    """The log blocks' latest values, and a condition to wait on them."""

    def __init__(self):
        self.cond = threading.Condition()
        self.state = None        # (x, y, z, vx, vy, vz)
        self.state_count = 0
        self.max_z = 0.0
        self.vbat = []
        self.info = None
        self.errors = []

    def on_state(self, ts, data, conf):
        s = tuple(data['stateEstimate.' + k] for k in ('x', 'y', 'z', 'vx', 'vy', 'vz'))
        with self.cond:
            self.state = s
            self.state_count += 1
            self.max_z = max(self.max_z, s[2])
            self.cond.notify_all()

    def on_bat(self, ts, data, conf):
        with self.cond:
            self.vbat.append(data['pm.vbat'])
            self.info = data['supervisor.info']
            self.cond.notify_all()

    def wait_for(self, what, pred, timeout):
        with self.cond:
            if not self.cond.wait_for(lambda: pred(self), timeout):
                raise Failed(f"{what}: not within {timeout:.1f} s (last state {self.state}, "
                             f"supervisor.info {self.info})")


def deadline_left(deadline, cap):
    return max(0.1, min(cap, deadline - time.monotonic()))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument('--uri', required=True)
    ap.add_argument('--start', nargs=2, type=float, metavar=('X', 'Y'))
    ap.add_argument('--height', type=float, default=0.5)
    ap.add_argument('--dx', type=float, default=0.3)
    ap.add_argument('--tolerance', type=float, default=0.04)
    ap.add_argument('--timeout', type=float, default=40.0)
    a = ap.parse_args()
    deadline = time.monotonic() + a.timeout
    report = {'uri': a.uri, 'cflib': importlib.metadata.version('cflib')}

    cflib.crtp.init_drivers()
    cf = Crazyflie()
    connected = threading.Event()
    failed = []
    cf.fully_connected.add_callback(lambda uri: connected.set())
    cf.connection_failed.add_callback(lambda uri, msg: (failed.append(msg), connected.set()))
    cf.connection_lost.add_callback(lambda uri, msg: failed.append('lost: ' + msg))
    tel = Telemetry()
    try:
        # 1. connection
        say(f"opening {a.uri}")
        cf.open_link(a.uri)
        if not connected.wait(deadline_left(deadline, 10.0)) or failed:
            raise Failed(f"fully_connected: {failed or 'not within 10 s'}")
        report['protocol_version'] = cf.platform.get_protocol_version()
        report['log_toc'] = sorted(cf.log.toc.toc.keys())
        report['param_toc'] = sorted(cf.param.toc.toc.keys())
        say(f"fully connected: protocol {report['protocol_version']}, log groups "
            f"{report['log_toc']}, param groups {report['param_toc']}")
        if report['protocol_version'] != 12:
            raise Failed(f"protocol version {report['protocol_version']}, 12 expected")

        # 2. logging, in two blocks
        state = LogConfig(name='state', period_in_ms=20)
        for k in ('x', 'y', 'z', 'vx', 'vy', 'vz'):
            state.add_variable('stateEstimate.' + k, 'float')
        bat = LogConfig(name='bat', period_in_ms=200)
        bat.add_variable('pm.vbat')
        bat.add_variable('supervisor.info')
        for conf, cb in ((state, tel.on_state), (bat, tel.on_bat)):
            conf.data_received_cb.add_callback(cb)
            conf.error_cb.add_callback(lambda c, msg: tel.errors.append(msg))
            cf.log.add_config(conf)
            conf.start()
        tel.wait_for('the first log data', lambda t: t.state is not None and t.vbat,
                     deadline_left(deadline, 3.0))
        start = tel.state
        report['start'] = list(start[:3])
        report['vbat_start'] = tel.vbat[0]
        say(f"on the ground at {start[:3]}, battery {tel.vbat[0]:.2f} V, "
            f"supervisor.info {tel.info:#x}")
        if abs(start[2]) > 0.01:
            raise Failed(f"not on the ground: z = {start[2]}")
        if a.start and math.hypot(start[0] - a.start[0], start[1] - a.start[1]) > 0.01:
            raise Failed(f"at {start[:2]}, expected {a.start} in its own frame")
        if not tel.info & CAN_FLY:
            raise Failed(f"the supervisor does not let it fly: {tel.info:#x}")

        # 3. a parameter written and read back
        values = []
        got = threading.Event()

        def on_param(name, value):
            values.append(value)
            got.set()
        cf.param.add_update_callback(group='hlCommander', name='vtoff', cb=on_param)
        cf.param.set_value('hlCommander.vtoff', '0.3')
        if not got.wait(deadline_left(deadline, 3.0)):
            raise Failed("hlCommander.vtoff: the write was not answered")
        got.clear()
        cf.param.request_param_update('hlCommander.vtoff')
        if not got.wait(deadline_left(deadline, 3.0)):
            raise Failed("hlCommander.vtoff: the read was not answered")
        report['param_readback'] = float(values[-1])
        say(f"hlCommander.vtoff set to 0.3, read back {values[-1]}")
        if abs(float(values[-1]) - 0.3) > 1e-6:
            raise Failed(f"hlCommander.vtoff read back as {values[-1]}")

        # 4. high-level take-off
        hl = cf.high_level_commander
        hl.takeoff(a.height, 2.0)
        t_off = time.monotonic()
        tel.wait_for(f"hover at {a.height} m",
                     lambda t: time.monotonic() - t_off > 2.0 and abs(t.state[2] - a.height) < 0.03
                     and abs(t.state[5]) < 0.05,
                     deadline_left(deadline, 6.0))
        hover = tel.state
        report['hover'] = list(hover[:3])
        say(f"hovering at {hover[:3]} ({time.monotonic() - t_off:.1f} s after take-off)")

        # 5. streamed full-state setpoints: a smooth path dx along x, then its end held
        x0, y0, z0 = hover[0], hover[1], a.height
        target = (x0 + a.dx, y0, z0)
        ramp, hold, rate = 1.5, 1.0, 50.0
        t_s = time.monotonic()
        k = 0
        while True:
            t = k / rate
            if t > ramp + hold:
                break
            s = min(t / ramp, 1.0)
            # cosine blend: position, velocity and acceleration consistent
            frac = (1 - math.cos(math.pi * s)) / 2
            vel = a.dx * math.pi / (2 * ramp) * math.sin(math.pi * s) if s < 1 else 0.0
            acc = a.dx * (math.pi / ramp) ** 2 / 2 * math.cos(math.pi * s) if s < 1 else 0.0
            cf.commander.send_full_state_setpoint(
                (x0 + a.dx * frac, y0, z0), (vel, 0.0, 0.0), (acc, 0.0, 0.0),
                (0.0, 0.0, 0.0, 1.0), 0.0, 0.0, 0.0)
            k += 1
            # pacing the stream at its rate (not a synchronisation)
            time.sleep(max(0.0, t_s + k / rate - time.monotonic()))
            if time.monotonic() > deadline:
                raise Failed("the stream ran past the deadline")
        with tel.cond:
            here = tel.state
        err = math.dist(here[:3], target)
        report['target'] = list(target)
        report['reached'] = list(here[:3])
        report['error_m'] = err
        say(f"streamed to {target}: at {here[:3]}, {err * 100:.1f} cm off")
        if err > a.tolerance:
            raise Failed(f"the streamed setpoint was missed by {err:.3f} m")

        # 6. back to the high-level commander, landing
        cf.commander.send_notify_setpoint_stop()
        hl.land(0.0, 2.0)
        t_land = time.monotonic()
        tel.wait_for("on the ground",
                     lambda t: time.monotonic() - t_land > 2.0 and t.state[2] < 0.02
                     and abs(t.state[5]) < 0.05,
                     deadline_left(deadline, 6.0))
        landed = tel.state
        report['landed'] = list(landed[:3])
        report['landed_xy_from_target'] = math.hypot(landed[0] - target[0], landed[1] - target[1])
        say(f"landed at {landed[:3]}")
        n = len(tel.vbat)
        tel.wait_for('a battery sample after landing', lambda t: len(t.vbat) > n,
                     deadline_left(deadline, 2.0))
        report['vbat_end'] = tel.vbat[-1]
        report['vbat_min'] = min(tel.vbat)
        report['supervisor_info_end'] = tel.info
        report['max_z'] = tel.max_z
        report['state_samples'] = tel.state_count
        report['log_errors'] = tel.errors
        state.stop()
        bat.stop()
        report['ok'] = True
    except Failed as e:
        say(f"FAILED: {e}")
        report['ok'] = False
        report['failed'] = str(e)
    finally:
        cf.close_link()
    print(json.dumps(report))
    return 0 if report['ok'] else 1


if __name__ == '__main__':
    sys.exit(main())
