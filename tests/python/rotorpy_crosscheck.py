"""Flies RotorPy's Multirotor open loop, for the cross-check in tests/it/rotorpy.rs.

RotorPy (Folk et al. 2023; PyPI `rotorpy`, version pinned in .ci/run) is an independent
implementation of the same plant: rigid body, rotors, first-order motors. This script drives
its `Multirotor` with a fixed sequence of commanded rotor speeds from a fixed state, for the
Crazyflie and the Hummingbird parameter sets it ships, and writes what RotorPy computed,
converted to quadsim's frames, as JSON on stdout. The Rust test flies quadsim's plant
(`quadsim_core::sim::fly_open_loop` with the `crazyflie2` and `hummingbird` presets) through
the same commands and compares. Nothing here is tuned to agree: the commands are sums of
sinusoids around hover, the same on both sides.

RotorPy's options, stated as the test states them:
- `control_abstraction="cmd_motor_speeds"`: commands are rotor speeds, held over each step
  and clipped to the speed limits (RotorPy clips, quadsim's `fly_open_loop` too);
- `aero=False` for the case "aerodynamics off"; `aero=True` for "rotor drag on": RotorPy's
  rotor drag and induced inflow H_i = -omega_i diag(k_d, k_d, k_z) v_i at each hub (quadsim's
  `vehicle.rotors.drag_n_s2_rad_m`) and its parasitic drag D = -|v_b| diag(c_D) v_b
  (quadsim's quadratic drag; zero for the Crazyflie), with the translational lift k_h set
  to zero because quadsim does not model it (k_flap is zero in both parameter sets). For
  the Crazyflie, whose k_h is zero, that is RotorPy's whole aerodynamic model;
- `enable_ground=False`, `motor_noise_std=0`;
- `integrator_kwargs={"method": "RK45", "rtol": 1e-10, "atol": 1e-12}`, tighter than its
  default so that RotorPy's own integration error is far below the tolerances compared.

Frames: RotorPy's world is z-up and its body frame FLU; quadsim's are NED and FRD. The map
T = diag(1, -1, -1) (a half turn about x) takes one to the other: p_ned = T p, v_ned = T v,
R_ned = T R T, omega_frd = T omega. RotorPy numbers the rotors r1 front-left, r2
front-right, r3 back-right, r4 back-left; quadsim's X layout (PX4's order) is front-right,
back-left, front-left, back-right: quadsim's rotor i is RotorPy's ORDER[i].

Usage: python rotorpy_crosscheck.py > fixture.json
"""

import copy
import json
import math
import sys

import numpy as np
from importlib.metadata import version
from scipy.spatial.transform import Rotation

from rotorpy.vehicles.crazyflie_params import quad_params as crazyflie
from rotorpy.vehicles.hummingbird_params import quad_params as hummingbird
from rotorpy.vehicles.multirotor import Multirotor

ORDER = [1, 3, 0, 2]  # quadsim rotor i -> RotorPy rotor index (r1 = 0)
T = np.diag([1.0, -1.0, -1.0])
DT_S = 0.01
STEPS = 300  # 3 s
RECORD_EVERY = 5  # a row every 50 ms keeps the committed fixture small
INTEGRATOR = {"method": "RK45", "rtol": 1e-10, "atol": 1e-12}


def commands(hover, steps):
    """Speeds around hover, rotor by rotor (quadsim's order): 2 % sinusoids of different
    frequencies and phases, so that thrust, roll, pitch and yaw all move."""
    freq_hz = [0.7, 1.1, 1.3, 0.9]
    phase = [0.0, 1.0, 2.0, 3.0]
    return [
        [hover * (1.0 + 0.02 * math.sin(2 * math.pi * f * n * DT_S + p)) for f, p in zip(freq_hz, phase)]
        for n in range(steps)
    ]


def to_quadsim(state):
    r_zup = Rotation.from_quat(state["q"]).as_matrix()
    q = Rotation.from_matrix(T @ r_zup @ T).as_quat()  # x, y, z, w
    wxyz = [q[3], q[0], q[1], q[2]]
    if wxyz[0] < 0:
        wxyz = [-c for c in wxyz]
    return {
        "position_m": list(T @ state["x"]),
        "velocity_m_s": list(T @ state["v"]),
        "quaternion_wxyz": wxyz,
        "omega_rad_s": list(T @ state["w"]),
        "rotor_speeds_rad_s": [float(state["rotor_speeds"][j]) for j in ORDER],
    }


def fly(name, params, aero):
    params = copy.deepcopy(params)
    params["motor_noise_std"] = 0.0
    if aero:
        params["k_h"] = 0.0
    hover = math.sqrt(params["mass"] * 9.81 / (4 * params["k_eta"]))
    # A state with something in every component: moving, tilted, turning.
    q0 = Rotation.from_euler("ZYX", [0.3, -0.1, 0.05]).as_quat()
    state = {
        "x": np.array([0.5, -0.2, 1.5]),
        "v": np.array([0.3, -0.2, 0.1]),
        "q": q0,
        "w": np.array([0.2, -0.1, 0.3]),
        "wind": np.zeros(3),
        "rotor_speeds": np.full(4, hover),
    }
    vehicle = Multirotor(
        params,
        initial_state=state,
        control_abstraction="cmd_motor_speeds",
        aero=aero,
        enable_ground=False,
        integrator_kwargs=INTEGRATOR,
    )
    cmds = commands(hover, STEPS)
    initial = to_quadsim(state)
    trajectory = []
    for n, c in enumerate(cmds):
        rotorpy_order = [0.0] * 4
        for i, j in enumerate(ORDER):
            rotorpy_order[j] = c[i]
        state = vehicle.step(state, {"cmd_motor_speeds": np.array(rotorpy_order)}, DT_S)
        if (n + 1) % RECORD_EVERY == 0:
            row = to_quadsim(state)
            row["step"] = n + 1
            trajectory.append(row)
    return {
        "vehicle": name,
        "aero": aero,
        "dt_s": DT_S,
        "initial": initial,
        "commands_rad_s": cmds,
        "trajectory": trajectory,
    }


def main():
    cases = [
        fly("crazyflie2", crazyflie, False),
        fly("crazyflie2", crazyflie, True),
        fly("hummingbird", hummingbird, False),
        fly("hummingbird", hummingbird, True),
    ]
    json.dump(
        {
            "rotorpy_version": version("rotorpy"),
            "integrator": INTEGRATOR,
            "cases": cases,
        },
        sys.stdout,
        separators=(",", ":"),
    )
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
