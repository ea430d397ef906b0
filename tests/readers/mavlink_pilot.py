"""A pilot taking a MAVLink vehicle over: a second ground station (system 254, as an RC
transmitter's link or a safety pilot's laptop would be) switches the vehicle out of the
swarm's mode (to Hold or LOITER, as a pilot's mode switch does) with
MAV_CMD_DO_SET_MODE, sent a few times (UDP may drop one). ArduPilot's pymavlink writes
the command; the vehicle's acknowledgement goes to its own ground station, so this
script does not wait for it.

    mavlink_pilot.py --to 127.0.0.1:14582 --target 3 --autopilot px4
"""

import argparse
import time

from pymavlink import mavutil

# the mode a pilot's switch takes the vehicle to: PX4 Hold (AUTO.LOITER: custom main mode
# 4, sub mode 3), ArduCopter LOITER (5)
PILOT_MODE = {"px4": (4, 3), "ardupilot": (5, 0)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--to", required=True, help="host:port the vehicle listens on")
    ap.add_argument("--target", type=int, required=True, help="the vehicle's system id")
    ap.add_argument("--autopilot", choices=sorted(PILOT_MODE), required=True)
    a = ap.parse_args()
    conn = mavutil.mavlink_connection(f"udpout:{a.to}", source_system=254, source_component=190)
    custom, sub = PILOT_MODE[a.autopilot]
    if a.autopilot == "px4":
        param2, param3 = float(custom), float(sub)
    else:
        param2, param3 = float(custom), 0.0
    for _ in range(3):
        conn.mav.command_long_send(
            a.target, 1, mavutil.mavlink.MAV_CMD_DO_SET_MODE, 0,
            float(mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), param2, param3, 0, 0, 0, 0)
        time.sleep(0.1)


if __name__ == "__main__":
    main()
