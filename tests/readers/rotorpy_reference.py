"""The reference implementation's answers for libraries/vehicle/tests/rotorpy.rs: rotorpy 3.0.0's
Multirotor (aero on, ground on) and SE3Control, fed the cases the Rust test generates.

    python rotorpy_reference.py derivative|control|flight < cases.json > answers.json

Quaternions cross the boundary scalar first (qw, qx, qy, qz), as the project writes them;
rotorpy keeps them scalar last. Installed by scripts/setup.sh --readers (rotorpy pinned in
scripts/requirements-reference.txt, numpy and scipy in scripts/requirements-readers.txt).
"""
import json
import sys

import numpy as np
from rotorpy.controllers.quadrotor_control import SE3Control
from rotorpy.vehicles.crazyflie_params import quad_params
from rotorpy.vehicles.multirotor import Multirotor


def to_rotorpy(s):
    qw, qx, qy, qz = s["q"]
    return {
        "x": np.array(s["p"], dtype=float),
        "v": np.array(s["v"], dtype=float),
        "q": np.array([qx, qy, qz, qw], dtype=float),
        "w": np.array(s["w"], dtype=float),
        "wind": np.zeros(3),
        "rotor_speeds": np.array(s["eta"], dtype=float),
    }


def from_rotorpy(s):
    qx, qy, qz, qw = s["q"]
    return {
        "p": list(s["x"]),
        "v": list(s["v"]),
        "q": [qw, qx, qy, qz],
        "w": list(s["w"]),
        "eta": list(s["rotor_speeds"]),
    }


def vehicle(integrator=None):
    return Multirotor(
        quad_params,
        control_abstraction="cmd_motor_speeds",
        aero=True,
        enable_ground=True,
        integrator_kwargs=integrator,
    )


def flat(state, sp):
    """rotorpy's flat outputs for a setpoint; an absent position or velocity term of an axis
    is the vehicle's own value there, which zeroes that error term as dropping it does."""
    x = np.array([state["x"][i] if sp["p"][i] is None else sp["p"][i] for i in range(3)])
    x_dot = np.array([state["v"][i] if sp["v"][i] is None else sp["v"][i] for i in range(3)])
    return {
        "x": x,
        "x_dot": x_dot,
        "x_ddot": np.array(sp["a"], dtype=float),
        "x_dddot": np.zeros(3),
        "x_ddddot": np.zeros(3),
        "yaw": sp["yaw"],
        "yaw_dot": sp["yaw_rate"],
    }


def derivative(cases):
    m = vehicle()
    out = []
    for c in cases:
        s = Multirotor._pack_state(to_rotorpy(c["state"]))
        d = m._s_dot_fn(0.0, s, np.array(c["eta_c"], dtype=float))
        out.append(from_rotorpy(Multirotor._unpack_state(d)))
    return out


def control(cases):
    ctrl = SE3Control(quad_params)
    out = []
    for c in cases:
        state = to_rotorpy(c["state"])
        u = ctrl.update(0.0, state, flat(state, c["setpoint"]))
        out.append({"eta_c": list(u["cmd_motor_speeds"]), "thrust": float(u["cmd_thrust"])})
    return out


def flight(case):
    """The closed loop of one vehicle: each tick the controller on the true state, its rotor
    command held over the tick, integrated by DOP853 with tight tolerances."""
    m = vehicle({"method": "DOP853", "rtol": case["rtol"], "atol": case["atol"]})
    ctrl = SE3Control(quad_params)
    state = to_rotorpy(case["start"])
    path = []
    for sp in case["setpoints"]:
        u = ctrl.update(0.0, state, flat(state, sp))
        state = m.step(state, {"cmd_motor_speeds": u["cmd_motor_speeds"]}, case["dt"])
        path.append(from_rotorpy(state))
    return path


def main():
    mode = sys.argv[1]
    cases = json.load(sys.stdin)
    answer = {"derivative": derivative, "control": control, "flight": flight}[mode](cases)
    json.dump(answer, sys.stdout)


if __name__ == "__main__":
    main()
