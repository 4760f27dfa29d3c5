//! Cross-check against an independent implementation: RotorPy's `Multirotor` (PyPI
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
