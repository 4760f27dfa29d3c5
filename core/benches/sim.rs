//! Benchmarks of `quadsim-core` (divan): each report scenario end to end (50 s at 1 kHz,
//! samples at 100 Hz to a no-op observer), the bare step of each controller (control +
//! RK4), the APF planner step, a nearest-point query in a 10⁵-point cloud, and the
//! report's move under disturbances and through rotors with motor lag.
//! Run with `cargo bench -p quadsim-core`; results are recorded in BENCHMARKS.md.

use std::ops::ControlFlow;
use std::sync::Arc;

use divan::{Bencher, black_box};
use quadsim_core::control::Controller;
use quadsim_core::integrate::{Integrator, calm, step};
use quadsim_core::plan::{EscapeStrategy, PotentialField};
use quadsim_core::world::{KdTree, Shape, sample_surface};
use quadsim_core::{
    Parts, PlannerParams, Reference, ResourceLimits, Sample, Scenario, State, Vec3, Vehicle,
    presets, run,
};

fn main() {
    divan::main();
}

fn report(name: &str) -> Parts {
    let mut s = match name {
        "1-hierarchical-low" => presets::report_tracking(),
        "2-hierarchical-high" | "4-geometric" | "3-hierarchical-damped" => {
            presets::report_tracking()
        }
        "5-apf-hierarchical" | "6-apf-geometric" => presets::report_apf(0.0, EscapeStrategy::None),
        "7-local-minimum" => presets::report_apf(-1.0, EscapeStrategy::None),
        _ => presets::report_apf(
            -1.0,
            EscapeStrategy::Tangential {
                gain: 1.0,
                max_attempts: 5,
            },
        ),
    };
    match name {
        "2-hierarchical-high" => s.controller = presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        "3-hierarchical-damped" => s.controller = presets::hierarchical(60.0, 8.0, 60.0, 15.5),
        "4-geometric" | "6-apf-geometric" => s.controller = presets::geometric_report(),
        _ => {}
    }
    s
}

const REPORT: &[&str] = &[
    "1-hierarchical-low",
    "2-hierarchical-high",
    "3-hierarchical-damped",
    "4-geometric",
    "5-apf-hierarchical",
    "6-apf-geometric",
    "7-local-minimum",
    "8-escape-tangential",
];

/// Benches whole runs of `scenario`, counting its steps (divan then reports steps/s).
fn whole_run(bencher: Bencher, scenario: &Scenario) {
    let steps = run(scenario, &mut |_: &Sample| ControlFlow::Continue(()))
        .metrics
        .steps;
    bencher
        .counter(divan::counter::ItemsCount::new(steps))
        .bench(|| {
            run(black_box(scenario), &mut |s: &Sample| {
                black_box(s);
                ControlFlow::Continue(())
            })
        });
}

/// One whole report run; divan's throughput counter reports steps per second.
#[divan::bench(args = REPORT)]
fn report_scenario(bencher: Bencher, name: &str) {
    let scenario = Scenario::new(report(name), &ResourceLimits::default()).unwrap();
    whole_run(bencher, &scenario);
}

/// The report's high-gain move (report-2) with every disturbance model on: Dryden
/// turbulence over a mean wind and a gust, linear and quadratic drag, and a second-order
/// estimator compensated by the controller (the issue's ≥ 1.5 M steps/s case).
#[divan::bench(args = ["hierarchical", "geometric", "passivity"])]
fn disturbed_scenario(bencher: Bencher, kind: &str) {
    use quadsim_core::control::{PassivityController, PassivityGains};
    use quadsim_core::disturbance::{DrydenParams, Gust};
    use quadsim_core::{Drag, EstimatorParams};
    let mut s = report("2-hierarchical-high");
    s.controller = match kind {
        "hierarchical" => presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        "geometric" => presets::geometric_report(),
        _ => Controller::Passivity(PassivityController::new(PassivityGains::course())),
    };
    s.vehicle.drag = Drag {
        linear_n_s_m: Vec3::repeat(0.3),
        quadratic_n_s2_m2: Vec3::repeat(0.02),
    };
    s.disturbances.wind.mean_m_s = Vec3::new(3.0, 0.0, 0.0);
    s.disturbances.wind.gusts = vec![Gust {
        start_s: 9.0,
        length_s: 4.0,
        amplitude_m_s: Vec3::new(0.0, 6.0, 0.0),
    }];
    s.disturbances.wind.turbulence = Some(DrydenParams {
        w20_m_s: 15.4,
        altitude_m: 5.0,
        airspeed_m_s: None,
    });
    s.estimator = Some(EstimatorParams::course());
    match &mut s.controller {
        Controller::Hierarchical(c) => c.gains.compensate_estimate = true,
        Controller::Geometric(c) => c.gains.compensate_estimate = true,
        Controller::Passivity(c) => c.gains.compensate_estimate = true,
    }
    let scenario = Scenario::new(s, &ResourceLimits::default()).unwrap();
    whole_run(bencher, &scenario);
}

/// The report's polynomial move (report-4's geometric and report-2's hierarchical) driven
/// through four rotors (X, 0.2 m arms, hover at 542 rad/s) with first-order motor lag
/// (rise 12.5 ms, fall 25 ms, RotorS's Firefly constants): the issue's ≥ 2 M steps/s case.
#[divan::bench(args = ["2-hierarchical-high", "4-geometric"])]
fn rotor_scenario(bencher: Bencher, name: &str) {
    use quadsim_core::rotor::MotorLag;
    let mut s = report(name);
    s.rotors = Some(presets::report_rotors(Some(MotorLag {
        rise_s: 0.0125,
        fall_s: 0.025,
    })));
    let scenario = Scenario::new(s, &ResourceLimits::default()).unwrap();
    whole_run(bencher, &scenario);
}

/// The report's high-gain move (report-2) as the controllers see it through sensors: an
/// IMU at 1 kHz (the ADIS16448's noise), motion capture at 100 Hz with a 20 ms latency, and
/// the error-state filter the controllers run on (the issue's ≥ 1 M steps/s case; its
/// covariance at the default 250 Hz, and at every IMU sample), and the complementary filter
/// on motion capture with attitude, beside the same move on the truth (`perfect`) in one
/// run of the bench.
#[divan::bench(args = ["perfect", "eskf", "eskf-latency", "eskf-1khz-prediction", "complementary"])]
fn sensed_scenario(bencher: Bencher, case: &str) {
    use quadsim_core::StateEstimatorParams;
    use quadsim_core::navigation::EskfParams;
    use quadsim_core::sensor::{ImuParams, PositionSensorParams, SensorParams};
    let mut s = report("2-hierarchical-high");
    if case != "perfect" {
        let imu = ImuParams::adis16448(1000.0);
        let position = PositionSensorParams {
            latency_s: if case == "eskf-latency" { 0.02 } else { 0.0 },
            // The complementary filter corrects towards attitude fixes.
            attitude_noise_rad: (case == "complementary").then_some(0.005),
            ..PositionSensorParams::motion_capture()
        };
        let mut tuning = EskfParams::defaults(&imu, &position);
        if case == "eskf-1khz-prediction" {
            // The covariance at every IMU sample, as before the prediction rate existed.
            tuning.prediction_rate_hz = 1000.0;
        }
        s.state_estimator = Some(if case == "complementary" {
            StateEstimatorParams::Complementary(quadsim_core::ComplementaryParams::defaults())
        } else {
            StateEstimatorParams::Eskf(tuning)
        });
        s.sensors = SensorParams {
            imu: Some(imu),
            position: Some(position),
        };
    }
    let scenario = Scenario::new(s, &ResourceLimits::default()).unwrap();
    whole_run(bencher, &scenario);
}

fn moving_reference() -> (Vehicle, State, Reference) {
    let v = Vehicle::report_course_model();
    let mut s = State::at_rest(Vec3::new(1.0, -1.0, -5.0), Vec3::new(0.02, -0.01, 0.3));
    s.velocity_m_s = Vec3::new(0.3, -0.2, 0.1);
    s.omega_body_rad_s = Vec3::new(0.01, 0.02, -0.01);
    let spec = presets::report_tracking();
    let PlannerParams::RestToRest(p) = spec.planner else {
        unreachable!()
    };
    let plan = quadsim_core::plan::RestToRest {
        start_m: Vec3::new(1.0, -1.0, -5.0),
        goal_m: p.goal_m,
        start_yaw_rad: 0.0,
        goal_yaw_rad: p.goal_yaw_rad,
        start_time_s: 0.0,
        arrival_time_s: p.arrival_time_s,
    };
    (v, s, plan.reference(7.0))
}

fn controller(kind: &str) -> Controller {
    match kind {
        "hierarchical" => presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        _ => presets::geometric_report(),
    }
}

/// One control update plus one RK4 step: the inner loop of a run without planner or I/O.
#[divan::bench(args = ["hierarchical", "geometric"])]
fn control_and_rk4_step(bencher: Bencher, kind: &str) {
    let (v, s, r) = moving_reference();
    let mut c = controller(kind);
    bencher.bench_local(|| {
        let out = c.compute(
            &v,
            black_box(&s),
            black_box(&r),
            &quadsim_core::Sensed::default(),
        );
        let cmd = quadsim_core::Command {
            thrust_n: out.thrust_n,
            torque_body_nm: out.torque_body_nm,
        };
        step(Integrator::Rk4, &v, black_box(&s), &cmd, 1e-3, calm)
    });
}

/// One APF planner step (RK4 on the filter, jets for jerk and snap) near the report's cylinder.
#[divan::bench]
fn apf_planner_step(bencher: Bencher) {
    let spec = presets::report_apf(0.0, EscapeStrategy::None);
    let PlannerParams::PotentialField(params) = spec.planner else {
        unreachable!()
    };
    // The world exactly as a scenario builds it from the preset (cylinder and ground).
    let world = quadsim_core::Scenario::new(
        presets::report_apf(0.0, EscapeStrategy::None),
        &quadsim_core::ResourceLimits::default(),
    )
    .unwrap()
    .world()
    .clone();
    let mut p = PotentialField::new(
        params,
        Arc::new(world),
        Vec3::new(1.0, -1.0, -5.0),
        0.0,
        1e-3,
        0,
    );
    for k in 0..5000 {
        let _ = p.advance(f64::from(k) * 1e-3, 1e-3);
    }
    bencher.bench_local(|| {
        let mut q = p.clone();
        q.advance(5.0, 1e-3)
    });
}

/// Nearest point among 10⁵ (a finely sampled cylinder), from points circling it 1 m
/// outside, as the APF queries it. (Queries inside a hollow cloud are the worst case: every
/// point of a ring is nearly equidistant.)
#[divan::bench]
fn cloud_nearest_1e5(bencher: Bencher) {
    let cyl = Shape::Cylinder {
        center_xy_m: [8.0, 0.0],
        radius_m: 2.5,
        height_m: 10.0,
    };
    let points = sample_surface(&cyl, 0.028).unwrap();
    assert!(points.len() > 100_000, "{}", points.len());
    let tree = KdTree::build(points);
    let mut k = 0u32;
    bencher.bench_local(|| {
        k = k.wrapping_add(1);
        let a = f64::from(k % 1000) * std::f64::consts::TAU / 1000.0;
        tree.nearest(black_box(&Vec3::new(
            8.0 + 3.5 * a.cos(),
            3.5 * a.sin(),
            -5.0 - a,
        )))
    });
}

/// The report's high-gain move (report-2, 50 s) with its reference from each kind of
/// planner: the rest-to-rest polynomial, minimum snap through four waypoints in the same
/// 20 s, and the samples of that minimum-snap path every 0.1 s (201) as a sampled
/// reference (the "at most 5 % against poly7").
#[divan::bench(args = ["poly7", "min_snap", "sampled"])]
fn reference_scenario(bencher: Bencher, kind: &str) {
    use quadsim_core::plan::{MinSnapParams, SampledParams};
    let mut parts = report("2-hierarchical-high");
    let points = [
        [2.0, -2.0, -5.5],
        [4.0, -2.0, -6.0],
        [5.0, -3.5, -6.5],
        [6.0, -4.0, -7.0],
    ];
    let min_snap = MinSnapParams::through(&points, std::f64::consts::FRAC_PI_4, 5.0);
    match kind {
        "min_snap" => parts.planner = PlannerParams::MinSnap(min_snap),
        "sampled" => {
            let start = parts.initial.position_m;
            let spline = min_snap.build(start, 0.0).unwrap().spline;
            let t_s: Vec<f64> = (0..=200).map(|k| f64::from(k) * 0.1).collect();
            parts.planner = PlannerParams::Sampled(SampledParams {
                position_m: t_s
                    .iter()
                    .map(|&t| spline.reference(t).position_m)
                    .collect(),
                yaw_rad: t_s.iter().map(|&t| spline.reference(t).yaw_rad).collect(),
                t_s,
                velocity_m_s: None,
                acceleration_m_s2: None,
            });
        }
        _ => {}
    }
    let scenario = Scenario::new(parts, &ResourceLimits::default()).unwrap();
    whole_run(bencher, &scenario);
}

/// Building a minimum-snap spline through 1 000 waypoints (a seeded random walk, legs of
/// 0.5–3 m at 1 m/s): the "< 50 ms".
#[divan::bench]
fn min_snap_build_1000(bencher: Bencher) {
    use quadsim_core::plan::{Knot, MinSnap};
    let mut rng = quadsim_core::rng::SplitMix64::new(7);
    let mut p = Vec3::zeros();
    let mut t = 0.0;
    let knots: Vec<Knot> = (0..=1000)
        .map(|i| {
            if i > 0 {
                let step = Vec3::new(
                    rng.next_f64() - 0.5,
                    rng.next_f64() - 0.5,
                    rng.next_f64() - 0.5,
                );
                let length = 0.5 + 2.5 * rng.next_f64();
                p += step.normalize() * length;
                t += length;
            }
            Knot {
                t_s: t,
                position_m: p,
                yaw_rad: 0.0,
                velocity_m_s: None,
                acceleration_m_s2: None,
            }
        })
        .collect();
    bencher.bench(|| MinSnap::new(black_box(&knots)));
}
