"""Flies one MAVLink vehicle with MAVSDK, as a ground station flies a real one.

    target/venv/bin/python tests/readers/mavsdk_flight.py --port PORT --autopilot px4|ardupilot
        [--start-ned N E] [--north M] [--east M] [--height M] [--takeoff]
        [--tolerance M] [--timeout S]

MAVSDK-Python 4.1.0 (its C++ core through ctypes, no mavsdk_server; none of it written
here) listens on udpin://0.0.0.0:PORT, where the vehicle sends (PX4 SITL instance i: 14540
+ i), and, with its asyncio API:

1. waits for the first autopilot and checks that MAVSDK sees it as the expected autopilot
   (`System.autopilot_type()`, from the heartbeat's `autopilot` field) and a quadrotor;
2. waits for its health (local and global position, home, armable) and reads its
   position (`position_velocity_ned`, `position`, `home`): on the ground, home below it,
   and, with --start-ned, at that north and east of its local frame;
3. arms it (`Action.arm`);
4. PX4: sets a position setpoint (`Offboard.set_position_ned`, MAVSDK then streams it at
   20 Hz) and starts offboard (`Offboard.start`: OFFBOARD), which takes it off, or with
   --takeoff first takes off (`Action.set_takeoff_altitude`, `Action.takeoff`:
   AUTO.TAKEOFF); ArduPilot: takes off (the same calls: GUIDED and MAV_CMD_NAV_TAKEOFF),
   then the same setpoint and offboard (GUIDED);
5. waits until it holds the setpoint (within --tolerance for half a second, speed too);
6. stops offboard and lands it (`Offboard.stop`, `Action.land`) and waits until it is on
   the ground and disarmed (`landed_state`, `armed`), where it was.

The setpoint is --north/--east metres from where it stood, --height above it. Each step
has a deadline (the whole flight --timeout). Prints one line per step on stderr and, at
the end, one JSON object on stdout; exits 1 with the step that failed.
"""

import argparse
import asyncio
import json
import math
import sys
import time

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk, Vehicle
from mavsdk.asyncio.plugins.action import ActionAsync
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync


class Failed(Exception):
    """A step that did not happen in time, or not as it should."""


T0 = time.monotonic()


def say(what):
    print(f"{time.monotonic() - T0:7.2f} s  {what}", file=sys.stderr, flush=True)


async def until(what, deadline_s, check, every=0.05):
    """Polls `check` (a coroutine function returning a value, None or False while not yet)
    until it returns something, at most `deadline_s`."""
    end = time.monotonic() + deadline_s
    while True:
        got = await check()
        if got:
            return got
        if time.monotonic() > end:
            raise Failed(f"{what}: not within {deadline_s} s")
        await asyncio.sleep(every)


def ned(p):
    return [p.north_m, p.east_m, p.down_m]


async def fly(args):
    expected = {"px4": Autopilot.PX4, "ardupilot": Autopilot.ARDUPILOT}[args.autopilot]
    config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    report = {"autopilot": args.autopilot, "port": args.port}
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://0.0.0.0:{args.port}")
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        if system is None:
            raise Failed("connect: no autopilot heartbeat within 10 s")
        seen = await system.autopilot_type()
        kind = await system.vehicle_type()
        report["system_id"] = await system.get_system_id()
        report["autopilot_seen"] = seen.name
        report["vehicle_seen"] = kind.name
        say(f"connected: system {report['system_id']}, {seen.name}, {kind.name}")
        if seen != expected:
            raise Failed(f"connect: MAVSDK sees {seen.name}, not {expected.name}")
        if kind != Vehicle.MULTICOPTER:
            raise Failed(f"connect: MAVSDK sees a {kind.name}, not a multicopter")

        telemetry = TelemetryAsync(system)
        action = ActionAsync(system)
        offboard = OffboardAsync(system)

        async def healthy():
            h = await telemetry.health()
            ok = h.is_local_position_ok and h.is_global_position_ok and h.is_home_position_ok
            return h if ok and h.is_armable else None

        await until("health (position, home, armable)", 10.0, healthy)
        start = (await telemetry.position_velocity_ned()).position
        glob = await telemetry.position()
        home = await telemetry.home()
        report["start_ned"] = ned(start)
        report["start_global"] = [glob.latitude_deg, glob.longitude_deg, glob.relative_altitude_m]
        say(f"healthy, on the ground at NED {ned(start)}, {glob.latitude_deg:.7f} {glob.longitude_deg:.7f}")
        if abs(start.down_m) > 0.05 or abs(glob.relative_altitude_m) > 0.05:
            raise Failed(f"position: not on the ground: {ned(start)}, {glob.relative_altitude_m} m")
        if abs(home.latitude_deg - glob.latitude_deg) > 1e-6 or abs(home.longitude_deg - glob.longitude_deg) > 1e-6:
            raise Failed(f"home: not below the vehicle: {home} vs {glob}")
        if args.start_ned and math.dist(args.start_ned, ned(start)[:2]) > 0.01:
            raise Failed(f"position: at NED {ned(start)}, not at {args.start_ned}")
        if await telemetry.landed_state() != LandedState.ON_GROUND or await telemetry.armed():
            raise Failed("position: not landed and disarmed at the start")

        await action.arm()
        await until("armed", 3.0, telemetry.armed)
        say("armed")

        target = PositionNedYaw(
            start.north_m + args.north, start.east_m + args.east, start.down_m - args.height, 0.0
        )
        report["target_ned"] = [target.north_m, target.east_m, target.down_m]
        if args.autopilot == "ardupilot" or args.takeoff:
            await action.set_takeoff_altitude(args.height)
            await action.takeoff()
            say(f"taking off to {args.height} m")

            async def up():
                p = (await telemetry.position_velocity_ned()).position
                return -p.down_m >= args.height - 0.1

            await until("take-off", 15.0, up)
            say("up")
        await offboard.set_position_ned(target)
        await offboard.start()

        async def offboard_mode():
            # the flight mode comes with the 1 Hz heartbeat
            return await telemetry.flight_mode() == FlightMode.OFFBOARD

        await until("flight mode OFFBOARD", 3.0, offboard_mode)
        report["offboard_mode"] = FlightMode.OFFBOARD.name
        say(f"offboard started, flying to NED {report['target_ned']}")

        held_since = [None]

        async def holding():
            pv = await telemetry.position_velocity_ned()
            p, v = pv.position, pv.velocity
            err = math.dist(ned(p), report["target_ned"])
            speed = math.hypot(v.north_m_s, v.east_m_s, v.down_m_s)
            if err < args.tolerance and speed < args.tolerance:
                held_since[0] = held_since[0] or time.monotonic()
                if time.monotonic() - held_since[0] >= 0.5:
                    return (ned(p), err)
            else:
                held_since[0] = None
            return None

        reached, err = await until("flying to the setpoint", 15.0, holding)
        report["reached_ned"] = reached
        report["error_m"] = err
        say(f"holding the setpoint at NED {reached}, {err * 100:.1f} cm off")

        await offboard.stop()
        await action.land()
        say("landing")

        async def down_and_disarmed():
            landed = await telemetry.landed_state() == LandedState.ON_GROUND
            return landed and not await telemetry.armed() and not await telemetry.in_air()

        await until("landed and disarmed", 15.0, down_and_disarmed)
        end = (await telemetry.position_velocity_ned()).position
        report["landed_ned"] = ned(end)
        report["landed"] = True
        report["disarmed"] = True
        say(f"landed and disarmed at NED {ned(end)}")
        if abs(end.down_m - start.down_m) > 0.05:
            raise Failed(f"land: not on the ground: {ned(end)}")
        if math.hypot(end.north_m - target.north_m, end.east_m - target.east_m) > 0.1:
            raise Failed(f"land: not below the setpoint: {ned(end)}")
    return report


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--autopilot", choices=["px4", "ardupilot"], required=True)
    ap.add_argument("--start-ned", type=float, nargs=2, metavar=("N", "E"))
    ap.add_argument("--north", type=float, default=0.3)
    ap.add_argument("--east", type=float, default=-0.2)
    ap.add_argument("--height", type=float, default=1.0)
    ap.add_argument("--takeoff", action="store_true", help="PX4: Action.takeoff before offboard")
    ap.add_argument("--tolerance", type=float, default=0.05)
    ap.add_argument("--timeout", type=float, default=60.0)
    args = ap.parse_args()
    try:
        report = asyncio.run(asyncio.wait_for(fly(args), args.timeout))
    except Failed as e:
        print(f"mavsdk_flight: {e}", file=sys.stderr)
        sys.exit(1)
    except asyncio.TimeoutError:
        print(f"mavsdk_flight: the flight took more than {args.timeout} s", file=sys.stderr)
        sys.exit(1)
    report["seconds"] = time.monotonic() - T0
    print(json.dumps(report))


if __name__ == "__main__":
    main()
