"""RotorPy's `Imu` (PyPI `rotorpy`) sampled at rest and at chosen states, for the
cross-check of quadsim's IMU (`tests/it/rotorpy.rs`, `an_imu_reads_what_rotorpys_reads`).

Writes one JSON document to stdout:
- `white`: the per-axis standard deviation of the accelerometer and the gyroscope over N
  samples at rest with white noise only (RotorPy's `noise_density` parameters given);
- `walk`: the per-axis standard deviation of the bias's increments from one sample to the
  next over N samples with the bias random walk only (RotorPy's `random_walk` given);
- `cases`: noise-free accelerometer readings at random attitudes and accelerations (z up,
  quaternions x, y, z, w, as RotorPy takes them), the frame and sign convention check.

RotorPy discretises with the one-sided bandwidth f/2: white noise σ √(f/2) per sample and a
bias step σ_b / √(f/2); Kalibr's model (quadsim's) takes σ √f and σ_b / √f. The Rust side
converts (σ_quadsim = σ_rotorpy / √2, σ_b,quadsim = √2 σ_b,rotorpy) and then expects the
same statistics.
"""

import json
import sys

import numpy as np
import rotorpy
from rotorpy.sensors.imu import Imu

RATE_HZ = 1000.0
N = 200_000
GRAVITY = 9.81


def imu(accel_noise, gyro_noise, accel_walk, gyro_walk):
    return Imu(
        accelerometer_params={
            "initial_bias": np.zeros(3),
            "noise_density": np.full(3, accel_noise),
            "random_walk": np.full(3, accel_walk),
        },
        gyroscope_params={
            "initial_bias": np.zeros(3),
            "noise_density": np.full(3, gyro_noise),
            "random_walk": np.full(3, gyro_walk),
        },
        sampling_rate=RATE_HZ,
        gravity_vector=np.array([0.0, 0.0, -GRAVITY]),
    )


REST = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3)}
STILL = {"vdot": np.zeros(3), "wdot": np.zeros(3)}


def series(sensor, with_noise):
    accel = np.empty((N, 3))
    gyro = np.empty((N, 3))
    for k in range(N):
        m = sensor.measurement(REST, STILL, with_noise=with_noise)
        accel[k] = m["accel"]
        gyro[k] = m["gyro"]
    return accel, gyro


def main():
    np.random.seed(20261221)
    white = {"accel_noise": 0.02, "gyro_noise": 0.005}
    accel, gyro = series(imu(white["accel_noise"], white["gyro_noise"], 0.0, 0.0), True)
    white["accel_mean"] = accel.mean(axis=0).tolist()
    white["accel_std"] = accel.std(axis=0, ddof=1).tolist()
    white["gyro_std"] = gyro.std(axis=0, ddof=1).tolist()

    walk = {"accel_walk": 0.004, "gyro_walk": 0.001}
    accel, gyro = series(imu(0.0, 0.0, walk["accel_walk"], walk["gyro_walk"]), False)
    walk["accel_step_std"] = np.diff(accel, axis=0).std(axis=0, ddof=1).tolist()
    walk["gyro_step_std"] = np.diff(gyro, axis=0).std(axis=0, ddof=1).tolist()

    rng = np.random.default_rng(7)
    cases = []
    exact = imu(0.0, 0.0, 0.0, 0.0)
    for _ in range(8):
        q = rng.normal(size=4)
        q /= np.linalg.norm(q)
        state = dict(REST, q=q, w=rng.normal(size=3))
        accel = {"vdot": rng.normal(scale=5.0, size=3), "wdot": rng.normal(size=3)}
        m = exact.measurement(state, accel, with_noise=False)
        cases.append({
            "q_xyzw": q.tolist(),
            "vdot_m_s2": accel["vdot"].tolist(),
            "accel_m_s2": m["accel"].tolist(),
        })

    json.dump({
        "rotorpy_version": getattr(rotorpy, "__version__", "3.0.0"),
        "rate_hz": RATE_HZ,
        "samples": N,
        "gravity_m_s2": GRAVITY,
        "white": white,
        "walk": walk,
        "cases": cases,
    }, sys.stdout, indent=1)
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
