//! Cross-checks against an independent implementation, RotorPy (PyPI), of the plant and
//! of the IMU (`an_imu_reads_what_rotorpys_reads`, below). The plant: RotorPy's `Multirotor` (PyPI
//! `rotorpy`; the version and options are in `tests/fixtures/rotorpy.json` and in
//! `tests/python/rotorpy_crosscheck.py`, which wrote it) and quadsim's plant
//! (`quadsim_core::sim::fly_open_loop`, the run loop's integrator and motor solution)
//! flown open loop through the same commanded rotor speeds from the same state, for the
//! Crazyflie and the Hummingbird presets, motors on, aerodynamics off and then on: RotorPy's
//! rotor drag and induced inflow (quadsim's `vehicle.rotors.drag_n_s2_rad_m`) and parasitic
//! drag (quadsim's quadratic drag), its translational lift left out (not modelled). CI regenerates the fixture with RotorPy
//! from PyPI and runs this test on it (`QUADSIM_ROTORPY_FIXTURE`); without the variable
//! the committed fixture is read.
//!
//! Tolerances, after 3 s in which the vehicles tumble and fall by metres (the commands
//! are open loop): position 1e-6 m, velocity 1e-6 m/s, attitude 1e-7 rad, body rates
//! 1e-6 rad/s, rotor speeds 1e-6 rad/s. Both sides integrate the same equations (RotorPy
//! with RK45 at rtol 1e-10, quadsim with RK4 at 1 ms, ten steps per command and the
//! motors' exact solution), so what is left is integration error; a wrong sign, frame,
//! rotor order, coefficient or lag shows as centimetres within the first second.
//! Measured against RotorPy 3.0.0, largest over the four cases: position 3.4e-10 m
//! (Crazyflie) and 5.7e-8 m (Hummingbird), velocity 3.9e-8 m/s, attitude 3.9e-9 rad, rates
//! 1.5e-8 rad/s, rotor speeds 2.8e-8 rad/s; with the rotor drag on, 1.8e-10 m and
//! 1.4e-8 m.

use quadsim_core::math::rotation_from_quaternion;
use quadsim_core::rotor::MAX_ROTORS;
use quadsim_core::sim::fly_open_loop;
use quadsim_core::{Airframe, Disturbances, Drag, Integrator, Mat3, State, Vec3, Vec4};
use serde_json::Value;

/// Quadsim steps per RotorPy step.
const SUBSTEPS: usize = 10;

fn v3(v: &Value) -> Vec3 {
    Vec3::new(
        v[0].as_f64().unwrap(),
        v[1].as_f64().unwrap(),
        v[2].as_f64().unwrap(),
    )
}

/// R (body to world) of a unit quaternion (w, x, y, z).
fn rotation(q: &Value) -> Mat3 {
    rotation_from_quaternion(&Vec4::from_fn(|i, _| q[i].as_f64().unwrap()))
}

fn speeds(v: &Value) -> [f64; MAX_ROTORS] {
    let mut out = [0.0; MAX_ROTORS];
    for (o, x) in out.iter_mut().zip(v.as_array().unwrap()) {
        *o = x.as_f64().unwrap();
    }
    out
}

/// The largest gaps over the run: position, velocity, attitude, rates, rotor speeds.
fn gaps(case: &Value, change: impl Fn(&mut quadsim_core::AirframeParams)) -> [f64; 5] {
    let airframe = match case["vehicle"].as_str().unwrap() {
        "crazyflie2" => Airframe::Crazyflie2,
        "hummingbird" => Airframe::Hummingbird,
        other => panic!("no preset for {other}"),
    };
    let mut p = airframe.params();
    let mut rotors = p.rotors.clone().expect("a preset with rotors");
    if !case["aero"].as_bool().unwrap() {
        p.vehicle.drag = Drag::default();
        rotors.drag_n_s2_rad_m = Vec3::zeros();
    }
    p.rotors = Some(rotors);
    change(&mut p);
    let rotors = p.rotors.clone().expect("a preset with rotors");
    let initial = &case["initial"];
    let state = State {
        position_m: v3(&initial["position_m"]),
        velocity_m_s: v3(&initial["velocity_m_s"]),
        r_body_to_world: rotation(&initial["quaternion_wxyz"]),
        omega_body_rad_s: v3(&initial["omega_rad_s"]),
    };
    let dt = case["dt_s"].as_f64().unwrap() / SUBSTEPS as f64;
    let commands: Vec<[f64; MAX_ROTORS]> = case["commands_rad_s"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|c| std::iter::repeat_n(speeds(c), SUBSTEPS))
        .collect();
    let mut flown = Vec::with_capacity(commands.len());
    fly_open_loop(
        &p.vehicle,
        &rotors,
        &Disturbances::default(),
        Integrator::Rk4,
        &state,
        &speeds(&initial["rotor_speeds_rad_s"]),
        dt,
        commands,
        |s, w| flown.push((*s, *w)),
    )
    .expect("the preset's rotors make a mixer");
    let mut worst = [0.0_f64; 5];
    for row in case["trajectory"].as_array().unwrap() {
        let step = row["step"].as_u64().unwrap() as usize * SUBSTEPS;
        let (s, w) = &flown[step - 1];
        let r = rotation(&row["quaternion_wxyz"]);
        // sin of the angle between the two attitudes (acos of the trace loses half the
        // digits near zero).
        let m = r.transpose() * s.r_body_to_world;
        let angle = 0.5
            * Vec3::new(
                m[(2, 1)] - m[(1, 2)],
                m[(0, 2)] - m[(2, 0)],
                m[(1, 0)] - m[(0, 1)],
            )
            .norm();
        let rotor_gap = speeds(&row["rotor_speeds_rad_s"])
            .iter()
            .zip(w)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        let now = [
            (s.position_m - v3(&row["position_m"])).norm(),
            (s.velocity_m_s - v3(&row["velocity_m_s"])).norm(),
            angle,
            (s.omega_body_rad_s - v3(&row["omega_rad_s"])).norm(),
            rotor_gap,
        ];
        for (w, n) in worst.iter_mut().zip(now) {
            *w = w.max(n);
        }
    }
    worst
}

#[test]
fn quadsim_flies_as_rotorpy_does_open_loop() {
    let path = std::env::var("QUADSIM_ROTORPY_FIXTURE").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/rotorpy.json").to_string()
    });
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let cases = doc["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 4, "{path}");
    let limits = [1e-6, 1e-6, 1e-7, 1e-6, 1e-6];
    for case in cases {
        let g = gaps(case, |_| {});
        for (gap, limit) in g.iter().zip(limits) {
            assert!(
                gap < &limit,
                "{} aero {}: gaps (position m, velocity m/s, attitude rad, rates rad/s, rotors rad/s) {g:?} over {limits:?} (RotorPy {})",
                case["vehicle"],
                case["aero"],
                doc["rotorpy_version"]
            );
        }
    }
}

/// The comparison sees a small modelling change: 10 % more motor lag, the rotor numbering
/// of RotorPy taken as quadsim's, or the rotor drag left out, moves the Crazyflie by far
/// more than the tolerances.
#[test]
fn the_cross_check_sees_a_wrong_lag_or_rotor_order() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/rotorpy.json");
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let crazyflie = &doc["cases"][0];
    let slower = gaps(crazyflie, |p| {
        if let Some(m) = &mut p.rotors.as_mut().unwrap().motor {
            m.rise_s *= 1.1;
            m.fall_s *= 1.1;
        }
    });
    assert!(slower[0] > 1e-4, "{slower:?}");
    let renumbered = gaps(crazyflie, |p| {
        // RotorPy's r1…r4 (front-left, front-right, back-right, back-left) in place of
        // the PX4 order.
        let r = &mut p.rotors.as_mut().unwrap().params.rotors;
        *r = vec![r[2], r[0], r[3], r[1]];
    });
    assert!(renumbered[0] > 1e-3, "{renumbered:?}");
    let dragless = gaps(&doc["cases"][1], |p| {
        p.rotors.as_mut().unwrap().drag_n_s2_rad_m = Vec3::zeros();
    });
    assert!(dragless[0] > 1e-2, "{dragless:?}");
}

/// quadsim's IMU against RotorPy's `Imu` (`tests/python/rotorpy_imu_crosscheck.py` wrote
/// `tests/fixtures/rotorpy_imu.json`; CI regenerates it from PyPI into
/// `QUADSIM_ROTORPY_IMU_FIXTURE`). The two discretise one model with different
/// bandwidths: RotorPy's white noise is σ √(f/2) a sample and its bias step σ_b / √(f/2),
/// Kalibr's (quadsim's) σ √f and σ_b / √f; with RotorPy's densities converted by that √2,
/// quadsim's per-sample spread and bias steps match RotorPy's within 2 % over 200 000
/// samples at 1 kHz each (the sampling error of a standard deviation is 0.16 %), the
/// accelerometer's mean at rest is gravity "up" in both (FLU +g z, FRD −g z), and at random
/// attitudes and accelerations the noise-free specific force agrees to 1e-12 once the
/// frames are converted (T = diag(1, −1, −1): R_ned = T R T, a_ned = T a, f_frd = T f_flu).
#[test]
fn an_imu_reads_what_rotorpys_reads() {
    use quadsim_core::sensor::{Imu, ImuParams, specific_force_body};
    let path = std::env::var("QUADSIM_ROTORPY_IMU_FIXTURE").unwrap_or_else(|_| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/rotorpy_imu.json"
        )
        .to_string()
    });
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let rate = doc["rate_hz"].as_f64().unwrap();
    let n = doc["samples"].as_u64().unwrap() as usize;
    let g = doc["gravity_m_s2"].as_f64().unwrap();
    let dt = 1.0 / rate;
    let half = std::f64::consts::SQRT_2;
    let std = |xs: &[f64]| {
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
    };
    let close = |what: &str, ours: f64, theirs: f64| {
        assert!(
            (ours / theirs - 1.0).abs() < 0.02,
            "{what}: quadsim {ours:e}, RotorPy {theirs:e}"
        );
    };
    let at_rest = |p: &ImuParams| {
        let mut imu = Imu::new(p, dt, 5);
        let f = specific_force_body(&Mat3::identity(), &Vec3::zeros(), g);
        (0..n)
            .map(|_| imu.measure(&Vec3::zeros(), &f))
            .collect::<Vec<_>>()
    };
    let quiet = ImuParams {
        rate_hz: rate,
        gyro_noise_density_rad_s_sqrt_hz: 0.0,
        gyro_bias_walk_rad_s2_sqrt_hz: 0.0,
        gyro_bias_rad_s: Vec3::zeros(),
        accel_noise_density_m_s2_sqrt_hz: 0.0,
        accel_bias_walk_m_s3_sqrt_hz: 0.0,
        accel_bias_m_s2: Vec3::zeros(),
    };

    let white = &doc["white"];
    let samples = at_rest(&ImuParams {
        gyro_noise_density_rad_s_sqrt_hz: white["gyro_noise"].as_f64().unwrap() / half,
        accel_noise_density_m_s2_sqrt_hz: white["accel_noise"].as_f64().unwrap() / half,
        ..quiet.clone()
    });
    for axis in 0..3 {
        let accel: Vec<f64> = samples.iter().map(|m| m.accel_m_s2[axis]).collect();
        let gyro: Vec<f64> = samples.iter().map(|m| m.gyro_rad_s[axis]).collect();
        close(
            "accel σ",
            std(&accel),
            white["accel_std"][axis].as_f64().unwrap(),
        );
        close(
            "gyro σ",
            std(&gyro),
            white["gyro_std"][axis].as_f64().unwrap(),
        );
        // The mean at rest: gravity up, FLU's +z being FRD's −z.
        let mean = accel.iter().sum::<f64>() / n as f64;
        let theirs = [1.0, -1.0, -1.0][axis] * white["accel_mean"][axis].as_f64().unwrap();
        let sigma_mean = white["accel_std"][axis].as_f64().unwrap() / (n as f64).sqrt();
        assert!(
            (mean - theirs).abs() < 8.0 * sigma_mean,
            "axis {axis}: {mean} against {theirs}"
        );
    }

    let walk = &doc["walk"];
    let samples = at_rest(&ImuParams {
        gyro_bias_walk_rad_s2_sqrt_hz: walk["gyro_walk"].as_f64().unwrap() * half,
        accel_bias_walk_m_s3_sqrt_hz: walk["accel_walk"].as_f64().unwrap() * half,
        ..quiet.clone()
    });
    for axis in 0..3 {
        let steps = |f: &dyn Fn(&quadsim_core::ImuSample) -> f64| {
            samples
                .windows(2)
                .map(|w| f(&w[1]) - f(&w[0]))
                .collect::<Vec<f64>>()
        };
        close(
            "accel bias step",
            std(&steps(&|m| m.accel_m_s2[axis])),
            walk["accel_step_std"][axis].as_f64().unwrap(),
        );
        close(
            "gyro bias step",
            std(&steps(&|m| m.gyro_rad_s[axis])),
            walk["gyro_step_std"][axis].as_f64().unwrap(),
        );
    }

    let t = Mat3::from_diagonal(&Vec3::new(1.0, -1.0, -1.0));
    for (i, case) in doc["cases"].as_array().unwrap().iter().enumerate() {
        let q = &case["q_xyzw"];
        let wxyz = Vec4::new(
            q[3].as_f64().unwrap(),
            q[0].as_f64().unwrap(),
            q[1].as_f64().unwrap(),
            q[2].as_f64().unwrap(),
        );
        let r_ned = t * rotation_from_quaternion(&wxyz) * t;
        let a_ned = t * v3(&case["vdot_m_s2"]);
        let ours = specific_force_body(&r_ned, &a_ned, g);
        let theirs = t * v3(&case["accel_m_s2"]);
        assert!(
            (ours - theirs).amax() < 1e-12,
            "case {i}: {ours:?} against {theirs:?}"
        );
    }
}

/// RotorPy's `MinSnap` (cvxopt's QP over the coefficients, continuity to snap, the speed
/// bound inactive) and quadsim's minimum-snap spline (the closed form over the knots'
/// derivatives) through the same waypoints with the same durations: the unconstrained
/// optimum is unique, so positions, velocities and accelerations agree to 1e-6 (fixture
/// `tests/fixtures/rotorpy_minsnap.json`, written by `tests/python/rotorpy_minsnap_crosscheck.py`;
/// CI regenerates it from PyPI into `QUADSIM_ROTORPY_MINSNAP_FIXTURE`).
#[test]
fn min_snap_is_rotorpys_min_snap() {
    use quadsim_core::plan::{Knot, MinSnap};
    let path = std::env::var("QUADSIM_ROTORPY_MINSNAP_FIXTURE").unwrap_or_else(|_| {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/fixtures/rotorpy_minsnap.json"
        )
        .to_string()
    });
    let fixture: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let cases = fixture["cases"].as_object().unwrap();
    assert_eq!(cases.len(), 3);
    for (name, case) in cases {
        let points = case["waypoints"].as_array().unwrap();
        let durations = case["durations_s"].as_array().unwrap();
        let mut t = 0.0;
        let knots: Vec<Knot> = points
            .iter()
            .enumerate()
            .map(|(i, p)| {
                if i > 0 {
                    t += durations[i - 1].as_f64().unwrap();
                }
                Knot {
                    t_s: t,
                    position_m: v3(p),
                    yaw_rad: 0.0,
                    velocity_m_s: None,
                    acceleration_m_s2: None,
                }
            })
            .collect();
        let spline = MinSnap::new(&knots);
        let mut worst = [0.0_f64; 3];
        for s in case["samples"].as_array().unwrap() {
            let r = spline.reference(s["t_s"].as_f64().unwrap());
            for (k, (ours, theirs)) in [
                (r.position_m, &s["x"]),
                (r.velocity_m_s, &s["x_dot"]),
                (r.acceleration_m_s2, &s["x_ddot"]),
            ]
            .into_iter()
            .enumerate()
            {
                worst[k] = worst[k].max((ours - v3(theirs)).norm());
            }
        }
        assert!(
            worst.iter().all(|w| *w < 1e-6),
            "{name}: position, velocity, acceleration gaps {worst:?}"
        );
    }
}
