"""RotorPy's `MinSnap` (PyPI `rotorpy`) through waypoints, for the cross-check of
quadsim's minimum-snap planner (`tests/it/rotorpy.rs`, `min_snap_is_rotorpys_min_snap`).

RotorPy solves the minimum-snap QP with cvxopt: degree 7 per axis, continuity of
velocity … snap at interior waypoints, velocity given and acceleration and jerk zero at
the ends, segment times from the distances over `v_avg`, and a speed bound at each
segment's midpoint (set far above any speed here, so it is inactive). The unconstrained
optimum is unique and continuous to the 6th derivative, so it is quadsim's solution for
the same waypoints and durations. cvxopt's tolerances are tightened a little (below).

Writes one JSON document to stdout: for each case, the waypoints, the segment durations
RotorPy allocated and its flat outputs (position, velocity, acceleration) at times
along the path, z up as RotorPy's world (the Rust side compares per axis; the frame does
not enter a minimum-snap problem, which is separable by axis).
"""

import json
import sys

import cvxopt
import numpy as np
import rotorpy
from rotorpy.trajectories.minsnap import MinSnap

# 1e-9: its positions then match the exact solution of RotorPy's own equality-constrained
# problem (a KKT solve) to 7e-10 m on the square; at 1e-11 cvxopt's gap reaches zero and
# it divides by it.
cvxopt.solvers.options["abstol"] = 1e-9
cvxopt.solvers.options["reltol"] = 1e-9
cvxopt.solvers.options["feastol"] = 1e-9
cvxopt.solvers.options["maxiters"] = 500

CASES = {
    # Three sides of a 5 m square with a climb, the README's example shape.
    "square": ([[0, 0, 5], [5, 0, 5], [5, 5, 5.5], [0, 5, 5]], 1.0),
    # RotorPy's own example path (minsnap.py's __main__), at its average speed.
    "rotorpy_example": (
        [[0.0, 0.0, 0.0], [1.0, 0.0, 0.25], [1.0, 1.0, 0.5], [0.0, 1.0, 1.0], [0.0, 2.0, 1.25], [2.0, 2.0, 1.5]],
        2.0,
    ),
    # A random walk of 12 points with legs of 0.5 to 3 m.
    "random": (None, 1.5),
}


def case(points, v_avg):
    points = np.asarray(points, dtype=float)
    traj = MinSnap(points, v_max=1e6, v_avg=v_avg, verbose=False)
    t_end = traj.t_keyframes[-1]
    samples = []
    for t in np.linspace(0.0, t_end, 401):
        flat = traj.update(t)
        samples.append(
            {
                "t_s": float(t),
                "x": flat["x"].tolist(),
                "x_dot": flat["x_dot"].tolist(),
                "x_ddot": flat["x_ddot"].tolist(),
            }
        )
    return {
        "waypoints": traj.points.tolist(),
        "durations_s": np.asarray(traj.delta_t).tolist(),
        "samples": samples,
    }


def main():
    rng = np.random.default_rng(7)
    out = {"rotorpy": rotorpy.__version__ if hasattr(rotorpy, "__version__") else "3.0.0", "cases": {}}
    for name, (points, v_avg) in CASES.items():
        if points is None:
            steps = rng.normal(size=(11, 3))
            steps *= (rng.uniform(0.5, 3.0, size=11) / np.linalg.norm(steps, axis=1))[:, None]
            points = np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]) + [0, 0, 10]
        out["cases"][name] = case(points, v_avg)
    json.dump(out, sys.stdout)


if __name__ == "__main__":
    main()
