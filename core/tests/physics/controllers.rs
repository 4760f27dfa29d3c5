//! Controller tests: exact hover, the outer-loop inversion, the inner-loop identity, the
//! analytic desired-attitude derivatives against finite differences along a continuous
//! closed loop, the gyroscopic feed-forward, and closed-loop stability of the report's
//! gain sets by linearisation about hover.

use nalgebra::SMatrix;
use proptest::prelude::*;
use quadsim_core::control::*;
use quadsim_core::dynamics::{derivative, q_matrix, q_matrix_dot};
use quadsim_core::math::*;
use quadsim_core::plan::RestToRest;
use quadsim_core::presets;
use quadsim_core::{Command, Reference, State, Vehicle, Wrench};

fn gains_h(kp: f64, kv: f64, kep: f64, kev: f64) -> HierarchicalGains {
    match presets::hierarchical(kp, kv, kep, kev) {
        Controller::Hierarchical(c) => c.gains,
        _ => unreachable!(),
    }
}

fn gains_g() -> GeometricGains {
    presets::report_geometric_gains()
}

#[test]
fn both_controllers_command_exact_hover_at_the_reference() {
    let v = Vehicle::report_course_model();
    for yaw in [0.0, 0.7, -2.5] {
        let s = State::at_rest(Vec3::new(1.0, 2.0, -3.0), Vec3::new(0.0, 0.0, yaw));
        let r = Reference::hold(s.position_m, yaw);
        let mut controllers = [
            Controller::Hierarchical(HierarchicalController::new(gains_h(60.0, 8.0, 60.0, 10.0))),
            Controller::Geometric(GeometricController::new(gains_g())),
        ];
        for c in &mut controllers {
            let out = c.compute(&v, &s, &r, &Sensed::default());
            assert!(
                (out.thrust_n - v.hover_thrust_n()).abs() < 1e-12,
                "{}",
                c.name()
            );
            assert!(
                out.torque_body_nm.norm() < 1e-12,
                "{}: {}",
                c.name(),
                out.torque_body_nm
            );
            assert!(out.singularity.is_none());
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// (φ, θ, ψ, u_T) → μ → (φ, θ, u_T) with the report's formulas (prior-art bug 5).
    #[test]
    fn outer_loop_inversion_round_trips(phi in -1.2..1.2f64, theta in -1.2..1.2f64, psi in -3.0..3.0f64, u in 1.0..40.0f64) {
        let (m, g) = (1.2, 9.81);
        let r = rotation_from_euler_zyx(&Vec3::new(phi, theta, psi));
        let mu = E3 * g - r * E3 * (u / m);
        let (u2, phi2, theta2) = desired_roll_pitch_thrust(m, g, &mu, psi);
        prop_assert!((u2 - u).abs() < 1e-11 * u);
        prop_assert!((phi2 - phi).abs() < 1e-11);
        prop_assert!((theta2 - theta).abs() < 1e-11);
        // The controller's own (atan2) form gives the same η_d.
        let v = Vehicle::report_course_model();
        let s = State::at_rest(Vec3::zeros(), Vec3::zeros());
        let mut reference = Reference::hold(Vec3::zeros(), psi);
        reference.acceleration_m_s2 = mu;
        let d = HierarchicalController::new(gains_h(1.0, 1.0, 1.0, 1.0)).desired_attitude(&v, &s, &reference, &Sensed::default());
        if phi.abs() < 1.0 && theta.abs() < 1.0 {
            prop_assert!((d.eta_rad.x - phi).abs() < 1e-11 && (d.eta_rad.y - theta).abs() < 1e-11);
            prop_assert!((d.thrust_n - u).abs() < 1e-11 * u);
        }
    }

    /// τ_b = I (Q τ̃ + Q̇ η̇) + ω × I ω equals the report's I Q τ̃ + Q⁻ᵀ C η̇.
    #[test]
    fn inner_loop_torque_equals_the_report_expression(
        phi in -1.3..1.3f64, theta in -1.3..1.3f64, psi in -3.0..3.0f64,
        a in -2.0..2.0f64, b in -2.0..2.0f64, c in -2.0..2.0f64, t in -5.0..5.0f64,
    ) {
        let inertia = Mat3::new(1.2, 0.1, 0.0, 0.1, 1.3, 0.02, 0.0, 0.02, 2.4);
        let eta = Vec3::new(phi, theta, psi);
        let eta_dot = Vec3::new(a, b, c);
        let tau_tilde = Vec3::new(t, -t * 0.5, 0.3);
        let w = q_matrix(&eta) * eta_dot;
        let ours = inertia * (q_matrix(&eta) * tau_tilde + q_matrix_dot(&eta, &eta_dot) * eta_dot) + w.cross(&(inertia * w));
        let report = report_inner_loop_torque(&inertia, &eta, &eta_dot, &tau_tilde);
        prop_assert!((ours - report).norm() < 1e-9 * (1.0 + report.norm()));
    }
}

/// The closed-loop derivative of the state: the controller evaluated at every RK stage,
/// so desired signals are smooth functions of time along the trajectory.
fn closed_loop_step(
    v: &Vehicle,
    c: &mut Controller,
    plan: &RestToRest,
    s: &State,
    t: f64,
    h: f64,
) -> State {
    let f = |c: &mut Controller, s: &State, t: f64| {
        let out = c.compute(v, s, &plan.reference(t), &Sensed::default());
        derivative(
            v,
            s,
            &Command {
                thrust_n: out.thrust_n,
                torque_body_nm: out.torque_body_nm,
            },
            &Wrench::default(),
        )
    };
    let add = |s: &State, k: &quadsim_core::state::StateDerivative, h: f64| State {
        position_m: s.position_m + k.position_dot * h,
        velocity_m_s: s.velocity_m_s + k.velocity_dot * h,
        r_body_to_world: s.r_body_to_world + k.rotation_dot * h,
        omega_body_rad_s: s.omega_body_rad_s + k.omega_dot * h,
    };
    let k1 = f(c, s, t);
    let k2 = f(c, &add(s, &k1, h / 2.0), t + h / 2.0);
    let k3 = f(c, &add(s, &k2, h / 2.0), t + h / 2.0);
    let k4 = f(c, &add(s, &k3, h), t + h);
    let mut n = add(s, &k1, h / 6.0);
    n = add(&n, &k2, h / 3.0);
    n = add(&n, &k3, h / 3.0);
    n = add(&n, &k4, h / 6.0);
    n.r_body_to_world = reorthonormalize(&n.r_body_to_world);
    n
}

/// A perturbed start on the report's trajectory, so the feedback terms are large.
fn perturbed_flight(c: &mut Controller) -> (Vehicle, RestToRest, Vec<(f64, State)>) {
    let v = Vehicle::report_course_model();
    let plan = RestToRest {
        start_m: Vec3::new(1.0, -1.0, -5.0),
        goal_m: Vec3::new(6.0, -4.0, -7.0),
        start_yaw_rad: 0.0,
        goal_yaw_rad: std::f64::consts::FRAC_PI_4,
        start_time_s: 0.0,
        arrival_time_s: 20.0,
    };
    let mut s = State::at_rest(Vec3::new(1.4, -0.7, -5.2), Vec3::new(0.05, -0.04, 0.1));
    s.velocity_m_s = Vec3::new(0.2, -0.1, 0.05);
    s.omega_body_rad_s = Vec3::new(0.02, -0.03, 0.01);
    let h = 1e-3;
    let mut states = Vec::new();
    let mut t = 0.0;
    // Fly to t = 3 s, then keep three states h apart for the differences.
    while t < 3.0 - 1e-12 {
        s = closed_loop_step(&v, c, &plan, &s, t, h);
        t += h;
    }
    for _ in 0..5 {
        states.push((t, s));
        s = closed_loop_step(&v, c, &plan, &s, t, h);
        t += h;
    }
    (v, plan, states)
}

/// η̇_d and η̈_d, computed analytically through the feedback, against central differences
/// of η_d along a continuous closed-loop flight; the reference-only variant must miss.
#[test]
fn analytic_desired_euler_rates_match_finite_differences() {
    let gains = gains_h(1.0, 0.5, 1.0, 0.7);
    let mut c = Controller::Hierarchical(HierarchicalController::new(gains));
    let (v, plan, states) = perturbed_flight(&mut c);
    let h = states[1].0 - states[0].0;
    let hc = HierarchicalController::new(gains);
    let eta_d: Vec<_> = states
        .iter()
        .map(|(t, s)| hc.desired_attitude(&v, s, &plan.reference(*t), &Sensed::default()))
        .collect();
    let mid = 2;
    let fd1 = (eta_d[mid + 1].eta_rad - eta_d[mid - 1].eta_rad) / (2.0 * h);
    let fd2 =
        (eta_d[mid + 1].eta_rad - eta_d[mid].eta_rad * 2.0 + eta_d[mid - 1].eta_rad) / (h * h);
    let d = &eta_d[mid];
    assert!(
        d.eta_dot_rad_s.xy().norm() > 1e-3,
        "test needs moving attitude: {}",
        d.eta_dot_rad_s
    );
    assert!(
        (d.eta_dot_rad_s - fd1).norm() < 1e-6 * (1.0 + fd1.norm()),
        "{} vs {}",
        d.eta_dot_rad_s,
        fd1
    );
    assert!(
        (d.eta_ddot_rad_s2 - fd2).norm() < 1e-4 * (1.0 + fd2.norm()),
        "{} vs {}",
        d.eta_ddot_rad_s2,
        fd2
    );

    let mut reference_only = HierarchicalController::new(gains);
    reference_only.feedforward = AttitudeFeedforward::ReferenceOnly;
    let (t, s) = states[mid];
    let wrong = reference_only.desired_attitude(&v, &s, &plan.reference(t), &Sensed::default());
    assert!((wrong.eta_dot_rad_s - fd1).norm() > 100.0 * (d.eta_dot_rad_s - fd1).norm());
}

/// Ω_c = (R_cᵀ Ṙ_c)^∨ and Ω̇_c against finite differences of R_c along a closed-loop flight.
#[test]
fn analytic_commanded_rates_match_finite_differences() {
    let gains = gains_g();
    let mut c = Controller::Geometric(GeometricController::new(gains));
    let (v, plan, states) = perturbed_flight(&mut c);
    let h = states[1].0 - states[0].0;
    let gc = GeometricController::new(gains);
    let d: Vec<_> = states
        .iter()
        .map(|(t, s)| gc.desired_rotation(&v, s, &plan.reference(*t), &Sensed::default()))
        .collect();
    let mid = 2;
    let rc_dot = (d[mid + 1].r_c - d[mid - 1].r_c) / (2.0 * h);
    let omega_fd = vee(&(d[mid].r_c.transpose() * rc_dot));
    let omega_dot_fd = (d[mid + 1].omega_c_rad_s - d[mid - 1].omega_c_rad_s) / (2.0 * h);
    assert!(d[mid].omega_c_rad_s.norm() > 1e-3);
    assert!(
        (d[mid].omega_c_rad_s - omega_fd).norm() < 1e-6 * (1.0 + omega_fd.norm()),
        "{} vs {}",
        d[mid].omega_c_rad_s,
        omega_fd
    );
    assert!(
        (d[mid].omega_c_dot_rad_s2 - omega_dot_fd).norm() < 1e-4 * (1.0 + omega_dot_fd.norm()),
        "{} vs {}",
        d[mid].omega_c_dot_rad_s2,
        omega_dot_fd
    );
}

/// With zero tracking error and a steady spin about a non-principal axis the geometric
/// torque is exactly Ω × JΩ (prior-art bug 8: RotorS' ω × ω feed-forward is zero).
#[test]
fn geometric_torque_keeps_the_gyroscopic_term() {
    let mut v = Vehicle::report_course_model();
    v.inertia_kg_m2 = Mat3::new(1.2, 0.2, 0.1, 0.2, 1.3, 0.0, 0.1, 0.0, 2.4);
    let yaw_rate = 0.8;
    let s = State {
        position_m: Vec3::zeros(),
        velocity_m_s: Vec3::zeros(),
        r_body_to_world: Mat3::identity(),
        omega_body_rad_s: Vec3::new(0.0, 0.0, yaw_rate),
    };
    let mut r = Reference::hold(Vec3::zeros(), 0.0);
    r.yaw_rate_rad_s = yaw_rate;
    let out = GeometricController::new(gains_g()).compute(&v, &s, &r, &Sensed::default());
    let w = s.omega_body_rad_s;
    let gyro = w.cross(&(v.inertia_kg_m2 * w));
    assert!(gyro.norm() > 0.05);
    assert!(
        (out.torque_body_nm - gyro).norm() < 1e-12,
        "{} vs {}",
        out.torque_body_nm,
        gyro
    );
    assert!(out.attitude_error.norm() < 1e-15 && out.rate_error.norm() < 1e-15);
}

type Mat12 = SMatrix<f64, 12, 12>;

/// Jacobian of the closed loop about hover at the origin with yaw `yaw`, in the
/// coordinates (δp, δv, δθ, δω) with R = R0 exp(S(δθ)).
fn closed_loop_jacobian(make: &dyn Fn() -> Controller, yaw: f64) -> Mat12 {
    let v = Vehicle::report_course_model();
    let r0 = rot_z(yaw);
    let reference = Reference::hold(Vec3::zeros(), yaw);
    let f = |x: &[f64; 12]| -> [f64; 12] {
        let s = State {
            position_m: Vec3::new(x[0], x[1], x[2]),
            velocity_m_s: Vec3::new(x[3], x[4], x[5]),
            r_body_to_world: r0 * exp_so3(&Vec3::new(x[6], x[7], x[8])),
            omega_body_rad_s: Vec3::new(x[9], x[10], x[11]),
        };
        let out = make().compute(&v, &s, &reference, &Sensed::default());
        let d = derivative(
            &v,
            &s,
            &Command {
                thrust_n: out.thrust_n,
                torque_body_nm: out.torque_body_nm,
            },
            &Wrench::default(),
        );
        [
            s.velocity_m_s.x,
            s.velocity_m_s.y,
            s.velocity_m_s.z,
            d.velocity_dot.x,
            d.velocity_dot.y,
            d.velocity_dot.z,
            // δθ̇ = J_r(δθ)⁻¹ ω, whose linearisation at the equilibrium (ω = 0) is ω.
            x[9],
            x[10],
            x[11],
            d.omega_dot.x,
            d.omega_dot.y,
            d.omega_dot.z,
        ]
    };
    let h = 1e-6;
    let mut jac = Mat12::zeros();
    for j in 0..12 {
        let mut xp = [0.0; 12];
        let mut xm = [0.0; 12];
        xp[j] = h;
        xm[j] = -h;
        let (fp, fm) = (f(&xp), f(&xm));
        for i in 0..12 {
            jac[(i, j)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    jac
}

fn max_real_part(jac: &Mat12) -> f64 {
    jac.complex_eigenvalues()
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Every gain set of the report is asymptotically stable about hover with the closed-loop
/// derivatives; feeding forward only the reference's derivatives is unstable for the
/// tracking gains, with the growth rates prior-art §1.3 derives (+0.36 and +2.13).
#[test]
fn report_gain_sets_are_stable_only_with_closed_loop_derivatives() {
    let hierarchical_sets = [
        (1.0, 0.5, 1.0, 0.7),
        (60.0, 8.0, 60.0, 10.0),
        (60.0, 8.0, 60.0, 15.5),
        (30.0, 5.0, 30.0, 7.0),
    ];
    for yaw in [0.0, std::f64::consts::FRAC_PI_4] {
        for (kp, kv, kep, kev) in hierarchical_sets {
            let make = move || {
                Controller::Hierarchical(HierarchicalController::new(gains_h(kp, kv, kep, kev)))
            };
            let re = max_real_part(&closed_loop_jacobian(&make, yaw));
            assert!(
                re < -1e-3,
                "hierarchical {kp}/{kv}/{kep}/{kev} yaw {yaw}: max Re = {re}"
            );
        }
        let make = || Controller::Geometric(GeometricController::new(gains_g()));
        let re = max_real_part(&closed_loop_jacobian(&make, yaw));
        assert!(re < -1e-3, "geometric yaw {yaw}: max Re = {re}");
    }
    for ((kp, kv, kep, kev), expected) in [
        ((1.0, 0.5, 1.0, 0.7), 0.36),
        ((60.0, 8.0, 60.0, 10.0), 2.13),
    ] {
        let make = move || {
            let mut c = HierarchicalController::new(gains_h(kp, kv, kep, kev));
            c.feedforward = AttitudeFeedforward::ReferenceOnly;
            Controller::Hierarchical(c)
        };
        let re = max_real_part(&closed_loop_jacobian(&make, 0.0));
        assert!(
            (re - expected).abs() < 0.01,
            "reference-only {kp}/{kv}/{kep}/{kev}: max Re = {re}, expected {expected}"
        );
    }
}

/// The passivity-based controller is asymptotically stable about hover, and its yaw
/// decouples there with the designed poles of I_z s² + (I_z ν + D_o) s + D_o ν + K_o
/// (a wrong sign or a missing ν term in η̈_r moves them).
#[test]
fn the_passivity_controller_is_stable_about_hover_with_its_designed_yaw_poles() {
    let g = PassivityGains::course();
    let iz = Vehicle::report_course_model().inertia_kg_m2[(2, 2)];
    let (nu, d, k) = (g.nu.z, g.d_o.z, g.k_o.z);
    let (a, b, c) = (iz, iz * nu + d, d * nu + k);
    let re = -b / (2.0 * a);
    let im = (4.0 * a * c - b * b).sqrt() / (2.0 * a);
    for yaw in [0.0, std::f64::consts::FRAC_PI_4] {
        let make = || Controller::Passivity(PassivityController::new(PassivityGains::course()));
        let jac = closed_loop_jacobian(&make, yaw);
        assert!(max_real_part(&jac) < -1e-3, "yaw {yaw}: unstable");
        let found = jac
            .complex_eigenvalues()
            .iter()
            .any(|z| (z.re - re).abs() < 1e-5 && (z.im.abs() - im).abs() < 1e-5);
        assert!(found, "yaw {yaw}: no pole at {re} ± {im}i");
    }
}
