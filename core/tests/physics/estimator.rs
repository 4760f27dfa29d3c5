//! Estimator and compensation tests: the momentum-based estimate under a constant wrench
//! follows the designed transfer function c₀^r/(s + c₀)^r (r = 1: 63 % at 1/c₀), is exact
//! in steady state, and cancels the steady position error of every controller when
//! compensated; the passivity-based controller's law and closed loop.

use quadsim_core::control::*;
use quadsim_core::math::*;
use quadsim_core::presets;
use quadsim_core::*;

use crate::support::{hover_at_start, run_collect, scenario};

/// A hover at the report's start with a constant wrench from t = 0, force in the world and
/// torque in the body, estimated with order `order` and c₀ = 10.
fn hover_with_wrench(order: u8, controller: Controller) -> Parts {
    let mut spec = hover_at_start(controller);
    spec.disturbances.wrenches = vec![
        WrenchProfile::constant(Frame::World, Vec3::new(1.0, 1.0, -1.0), Vec3::zeros()),
        WrenchProfile::constant(Frame::Body, Vec3::zeros(), Vec3::new(0.0, 0.0, -0.8)),
    ];
    spec.estimator = Some(EstimatorParams {
        order,
        c0_1_s: 10.0,
    });
    spec.simulation.duration_s = 10.0;
    spec
}

/// The step response of c₀^r/(s + c₀)^r: 1 − e^{−c₀t} Σ_{k<r} (c₀t)^k/k!.
fn designed_step(order: u8, c0: f64, t: f64) -> f64 {
    let x = c0 * t;
    let mut term = 1.0;
    let mut sum = 0.0;
    for k in 0..order {
        if k > 0 {
            term *= x / f64::from(k);
        }
        sum += term;
    }
    1.0 - (-x).exp() * sum
}

/// F1's test case (prior-art §2, 14): f_e = (1, 1, −1) N, τ_e = (0, 0, −0.8) N·m. Each
/// order's estimate follows its designed step response at every sample, to 1e-4 of the
/// wrench (the trapezoid of the model's forces over a step is all that is not exact); the
/// first order is at 63.2 % at t = 1/c₀; and all are exact in steady state.
#[test]
fn the_estimate_follows_the_designed_transfer_function_and_is_exact_in_steady_state() {
    let f = Vec3::new(1.0, 1.0, -1.0);
    let tau = Vec3::new(0.0, 0.0, -0.8);
    for order in 1..=4 {
        let (summary, samples) = run_collect(&scenario(hover_with_wrench(
            order,
            presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        )));
        assert_eq!(summary.outcome, Outcome::Completed);
        for s in &samples {
            let w = s.estimate.unwrap();
            let y = designed_step(order, 10.0, s.t_s);
            assert!(
                (w.force_world_n - f * y).norm() < 1e-4,
                "r {order}, t {}: f̂ {} vs {}",
                s.t_s,
                w.force_world_n,
                f * y
            );
            assert!(
                (w.torque_body_nm - tau * y).norm() < 1e-4,
                "r {order}, t {}: τ̂ {} vs {}",
                s.t_s,
                w.torque_body_nm,
                tau * y
            );
        }
        if order == 1 {
            let at = samples.iter().find(|s| (s.t_s - 0.1).abs() < 1e-9).unwrap();
            let ratio = at.estimate.unwrap().force_world_n.x / f.x;
            assert!(
                (ratio - (1.0 - (-1.0f64).exp())).abs() < 1e-4,
                "63 %: {ratio}"
            );
        }
        let last = samples.last().unwrap().estimate.unwrap();
        assert!(
            (last.force_world_n - f).norm() < 1e-9,
            "r {order}: {}",
            last.force_world_n
        );
        assert!((last.torque_body_nm - tau).norm() < 1e-9);
        assert!(summary.metrics.estimate_force_error_rms_n.unwrap() > 0.0);
    }
}

fn compensating(controller: Controller) -> Controller {
    match controller {
        Controller::Hierarchical(mut c) => {
            c.gains.compensate_estimate = true;
            Controller::Hierarchical(c)
        }
        Controller::Geometric(mut c) => {
            c.gains.compensate_estimate = true;
            Controller::Geometric(c)
        }
        Controller::Passivity(mut c) => {
            c.gains.compensate_estimate = true;
            Controller::Passivity(c)
        }
    }
}

/// Under a constant force, a PD controller keeps a steady offset f/(m K_p) (hierarchical)
/// or f/k_x (geometric); cancelling the estimate removes it, for every controller.
#[test]
fn compensating_the_estimate_removes_the_steady_error_of_every_controller() {
    let controllers = [
        presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        presets::geometric_report(),
        Controller::Passivity(PassivityController::new(PassivityGains::course())),
    ];
    for controller in controllers {
        let name = controller.name();
        let (_, plain) = run_collect(&scenario(hover_with_wrench(2, controller.clone())));
        let offset = plain.last().unwrap().position_error_m.norm();
        assert!(offset > 1e-2, "{name}: no offset to remove ({offset})");
        let mut spec = hover_with_wrench(2, compensating(controller));
        spec.simulation.duration_s = 20.0;
        let (summary, samples) = run_collect(&scenario(spec));
        assert_eq!(summary.outcome, Outcome::Completed);
        let e = samples.last().unwrap().position_error_m.norm();
        assert!(
            e < 1e-6,
            "{name}: steady error {e} with compensation (was {offset})"
        );
        // The yaw torque alone leaves an offset: τ_z/k_R,z = 0.23 rad (geometric),
        // τ_z/(I_z K_ηp) = 5.4e-3 rad (hierarchical).
        let yaw_error = samples.last().unwrap().attitude_error_rad.z.abs();
        let plain_yaw = plain.last().unwrap().attitude_error_rad.z.abs();
        assert!(
            plain_yaw > 1e-3,
            "{name}: no yaw offset to remove ({plain_yaw})"
        );
        assert!(
            yaw_error < 1e-5,
            "{name}: the torque is cancelled too ({yaw_error})"
        );
    }
}

/// Compensation needs an estimator: the scenario says so instead of running without one.
#[test]
fn compensation_without_an_estimator_is_refused() {
    let mut spec = hover_with_wrench(2, compensating(presets::geometric_report()));
    spec.estimator = None;
    let e = Scenario::new(spec, &ResourceLimits::default()).unwrap_err();
    assert!(e.problems.iter().any(|p| p.field == Field::Compensation));
}

/// The implemented passivity torque is the paper's Q⁻ᵀ (M η̈_r + C η̇_r − D_o v_η − K_o e_η),
/// written without M and C: checked on random states against the literal form.
#[test]
fn the_passivity_torque_is_the_papers_law() {
    let v = Vehicle::report_course_model();
    let gains = PassivityGains::course();
    let mut rng = quadsim_core::rng::SplitMix64::new(5);
    let mut u = |lo: f64, hi: f64| lo + (hi - lo) * rng.next_f64();
    for _ in 0..200 {
        let eta = Vec3::new(u(-0.8, 0.8), u(-0.8, 0.8), u(-3.0, 3.0));
        let s = State {
            position_m: Vec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-6.0, -4.0)),
            velocity_m_s: Vec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)),
            r_body_to_world: rotation_from_euler_zyx(&eta),
            omega_body_rad_s: Vec3::new(u(-1.0, 1.0), u(-1.0, 1.0), u(-1.0, 1.0)),
        };
        let r = Reference::hold(Vec3::new(0.0, 0.0, -5.0), u(-1.0, 1.0));
        let mut c = PassivityController::new(gains);
        let out = c.compute(&v, &s, &r, &Sensed::default());
        let d = HierarchicalController::new(HierarchicalGains {
            kp: gains.kp,
            kv: gains.kv,
            ..HierarchicalGains::report()
        })
        .desired_attitude(&v, &s, &r, &Sensed::default());
        let eta_m = euler_zyx_from_rotation(&s.r_body_to_world);
        let eta_dot = dynamics::q_matrix_inverse(&eta_m) * s.omega_body_rad_s;
        let mut e = eta_m - d.eta_rad;
        e.z = wrap_angle(e.z);
        let e_dot = eta_dot - d.eta_dot_rad_s;
        let nu = *gains.nu.get();
        let eta_r_dot = d.eta_dot_rad_s - nu.component_mul(&e);
        let eta_r_ddot = d.eta_ddot_rad_s2 - nu.component_mul(&e_dot);
        let v_eta = e_dot + nu.component_mul(&e);
        let damping = gains.d_o.component_mul(&v_eta) + gains.k_o.component_mul(&e);
        let literal = passivity_literal_torque(
            &v.inertia_kg_m2,
            &eta_m,
            &eta_dot,
            &eta_r_dot,
            &eta_r_ddot,
            &damping,
        );
        assert!(
            (out.torque_body_nm - literal).norm() < 1e-9 * (1.0 + literal.norm()),
            "{} vs {}",
            out.torque_body_nm,
            literal
        );
        assert!((out.thrust_n - d.thrust_n).abs() < 1e-12);
    }
}

/// The passivity-based controller tracks the report's polynomial move with errors of the
/// same order as the other two, and settles.
#[test]
fn the_passivity_controller_tracks_the_reports_move() {
    let mut worst: Vec<(&str, f64)> = Vec::new();
    for controller in [
        presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        presets::geometric_report(),
        Controller::Passivity(PassivityController::new(PassivityGains::course())),
    ] {
        let mut spec = presets::report_tracking();
        spec.controller = controller.clone();
        let (summary, _) = run_collect(&scenario(spec));
        assert_eq!(summary.outcome, Outcome::Completed);
        assert!(summary.metrics.position_error_final_m < 1e-6);
        worst.push((controller.name(), summary.metrics.position_error_max_m));
    }
    let passivity = worst[2].1;
    for (name, e) in &worst[..2] {
        assert!(
            passivity < 10.0 * e && passivity > e / 10.0,
            "passivity {passivity} vs {name} {e}: not of the same order"
        );
    }
}
