//! Conservation laws and fixed points of the plant and its integrators.

use proptest::prelude::*;
use quadsim_core::dynamics::{
    angular_momentum_world, c_matrix, derivative, kinetic_energy_j, m_matrix, q_matrix,
    q_matrix_inverse,
};
use quadsim_core::integrate::{Integrator, calm, step};
use quadsim_core::math::*;
use quadsim_core::{Command, State, Vehicle, Wrench};

use crate::support::central_difference;

fn tumbling_vehicle() -> Vehicle {
    // Unequal principal moments and a product of inertia: a spin that is not about a
    // principal axis precesses, which is what a solver assuming a diagonal I gets wrong.
    let mut v = Vehicle::report_course_model();
    v.inertia_kg_m2 = Mat3::new(1.0, 0.1, 0.0, 0.1, 2.0, 0.05, 0.0, 0.05, 3.0);
    v.inertia_inv_kg_m2 = v.inertia_kg_m2.try_inverse().unwrap();
    v
}

/// Hover at u_T = m g with R = I is a fixed point in NED (prior-art bug 10).
#[test]
fn hover_at_weight_is_a_fixed_point() {
    let v = Vehicle::report_course_model();
    let start = State::at_rest(Vec3::new(1.0, -1.0, -5.0), Vec3::zeros());
    let cmd = Command {
        thrust_n: v.hover_thrust_n(),
        torque_body_nm: Vec3::zeros(),
    };
    for integrator in [Integrator::Rk4, Integrator::SemiImplicitEuler] {
        let mut s = start;
        for _ in 0..10_000 {
            s = step(integrator, &v, &s, &cmd, 1e-3, calm);
        }
        assert!(
            (s.position_m - start.position_m).norm() < 1e-9,
            "{integrator:?} drifted"
        );
        assert!(s.velocity_m_s.norm() < 1e-10);
        assert!((s.r_body_to_world - Mat3::identity()).norm() < 1e-15);
    }
    let d = derivative(&v, &start, &cmd, &Wrench::default());
    assert!(
        d.velocity_dot.norm() < 1e-14,
        "hover must not accelerate: {}",
        d.velocity_dot
    );
}

/// Torque-free rotation conserves the world angular momentum R I ω and the kinetic energy,
/// and RK4 with projection keeps R on SO(3) over 10⁶ steps (prior-art bug 11).
#[test]
fn torque_free_rotation_conserves_momentum_energy_and_so3() {
    let v = tumbling_vehicle();
    let mut s = State::at_rest(Vec3::zeros(), Vec3::new(0.2, -0.1, 0.3));
    s.omega_body_rad_s = Vec3::new(0.3, 1.0, 0.2);
    // Thrust cancels nothing here: zero gravity isolates the rotation.
    let mut v0 = v.clone();
    v0.gravity_m_s2 = 0.0;
    let cmd = Command {
        thrust_n: 0.0,
        torque_body_nm: Vec3::zeros(),
    };
    let l0 = angular_momentum_world(&v0, &s);
    let e0 = kinetic_energy_j(&v0, &s);
    let mut worst_so3: f64 = 0.0;
    for k in 0..1_000_000 {
        s = step(Integrator::Rk4, &v0, &s, &cmd, 1e-3, calm);
        if k % 1000 == 0 {
            worst_so3 = worst_so3.max(orthonormality_error(&s.r_body_to_world));
        }
    }
    worst_so3 = worst_so3.max(orthonormality_error(&s.r_body_to_world));
    let l1 = angular_momentum_world(&v0, &s);
    let e1 = kinetic_energy_j(&v0, &s);
    assert!(worst_so3 < 1e-12, "left SO(3): {worst_so3:e}");
    assert!(
        (l1 - l0).norm() / l0.norm() < 1e-8,
        "momentum drift {:e}",
        (l1 - l0).norm() / l0.norm()
    );
    assert!(
        (e1 - e0).abs() / e0 < 1e-8,
        "energy drift {:e}",
        (e1 - e0).abs() / e0
    );
    // The spin is not about a principal axis, so ω itself must have moved (precession).
    assert!((s.omega_body_rad_s - Vec3::new(0.3, 1.0, 0.2)).norm() > 0.1);
}

#[test]
fn semi_implicit_euler_stays_on_so3() {
    let v = tumbling_vehicle();
    let mut s = State::at_rest(Vec3::zeros(), Vec3::zeros());
    s.omega_body_rad_s = Vec3::new(2.0, -1.0, 0.5);
    let cmd = Command {
        thrust_n: v.hover_thrust_n(),
        torque_body_nm: Vec3::new(0.01, 0.0, -0.02),
    };
    for _ in 0..100_000 {
        s = step(Integrator::SemiImplicitEuler, &v, &s, &cmd, 1e-3, calm);
    }
    assert!(orthonormality_error(&s.r_body_to_world) < 1e-12);
}

fn final_state(dt: f64, integrator: Integrator) -> State {
    let v = tumbling_vehicle();
    let mut s = State::at_rest(Vec3::zeros(), Vec3::new(0.1, 0.2, 0.3));
    s.omega_body_rad_s = Vec3::new(1.0, -2.0, 0.5);
    s.velocity_m_s = Vec3::new(1.0, 0.0, -1.0);
    let cmd = Command {
        thrust_n: 14.0,
        torque_body_nm: Vec3::new(0.3, -0.2, 0.1),
    };
    let n = (1.0 / dt).round() as usize;
    for _ in 0..n {
        s = step(integrator, &v, &s, &cmd, dt, calm);
    }
    s
}

fn state_distance(a: &State, b: &State) -> f64 {
    (a.position_m - b.position_m).norm()
        + (a.velocity_m_s - b.velocity_m_s).norm()
        + (a.r_body_to_world - b.r_body_to_world).norm()
        + (a.omega_body_rad_s - b.omega_body_rad_s).norm()
}

/// Halving dt divides the RK4 error by about 16 (and the Euler error by about 2).
#[test]
fn rk4_converges_at_fourth_order_and_euler_at_first() {
    let reference = final_state(1e-4, Integrator::Rk4);
    let errors: Vec<f64> = [0.02, 0.01, 0.005]
        .iter()
        .map(|&dt| state_distance(&final_state(dt, Integrator::Rk4), &reference))
        .collect();
    for w in errors.windows(2) {
        let ratio = w[0] / w[1];
        assert!(
            (13.0..19.0).contains(&ratio),
            "RK4 ratio {ratio} from {errors:?}"
        );
    }
    let reference = final_state(1e-5, Integrator::SemiImplicitEuler);
    let e1 = state_distance(
        &final_state(0.002, Integrator::SemiImplicitEuler),
        &reference,
    );
    let e2 = state_distance(
        &final_state(0.001, Integrator::SemiImplicitEuler),
        &reference,
    );
    assert!((1.7..2.3).contains(&(e1 / e2)), "Euler ratio {}", e1 / e2);
}

/// Integrating M η̈ = −C η̇ + Qᵀ τ in RPY coordinates gives the same attitude as the
/// coordinate-free model under the same torque (prior-art bug 4: wrong M or C).
#[test]
fn rpy_model_matches_the_coordinate_free_model() {
    let v = tumbling_vehicle();
    let tau = Vec3::new(0.2, -0.1, 0.05);
    let eta0 = Vec3::new(0.1, -0.2, 0.3);
    let omega0 = Vec3::new(0.3, 0.2, -0.4);
    let mut s = State::at_rest(Vec3::zeros(), eta0);
    s.omega_body_rad_s = omega0;
    let mut v0 = v.clone();
    v0.gravity_m_s2 = 0.0;
    let cmd = Command {
        thrust_n: 0.0,
        torque_body_nm: tau,
    };
    let dt = 1e-3;
    // RPY state (η, η̇).
    let accel = |eta: &Vec3, eta_dot: &Vec3| -> Vec3 {
        let m = m_matrix(&v.inertia_kg_m2, eta);
        let c = c_matrix(&v.inertia_kg_m2, eta, eta_dot);
        m.try_inverse().unwrap() * (-c * eta_dot + q_matrix(eta).transpose() * tau)
    };
    let mut eta = eta0;
    let mut eta_dot = q_matrix_inverse(&eta0) * omega0;
    for _ in 0..2000 {
        s = step(Integrator::Rk4, &v0, &s, &cmd, dt, calm);
        let k1 = (eta_dot, accel(&eta, &eta_dot));
        let k2 = (
            eta_dot + k1.1 * dt / 2.0,
            accel(&(eta + k1.0 * dt / 2.0), &(eta_dot + k1.1 * dt / 2.0)),
        );
        let k3 = (
            eta_dot + k2.1 * dt / 2.0,
            accel(&(eta + k2.0 * dt / 2.0), &(eta_dot + k2.1 * dt / 2.0)),
        );
        let k4 = (
            eta_dot + k3.1 * dt,
            accel(&(eta + k3.0 * dt), &(eta_dot + k3.1 * dt)),
        );
        eta += (k1.0 + (k2.0 + k3.0) * 2.0 + k4.0) * dt / 6.0;
        eta_dot += (k1.1 + (k2.1 + k3.1) * 2.0 + k4.1) * dt / 6.0;
    }
    let diff = (rotation_from_euler_zyx(&eta) - s.r_body_to_world).norm();
    assert!(diff < 1e-9, "RPY and SO(3) models disagree by {diff:e}");
    assert!((q_matrix(&eta) * eta_dot - s.omega_body_rad_s).norm() < 1e-9);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    /// η̇ᵀ (Ṁ − 2C) η̇ = 0: the skew-symmetry that makes the RPY model passive.
    #[test]
    fn m_dot_minus_two_c_is_skew_along_the_motion(
        phi in -1.5..1.5f64, theta in -1.3..1.3f64, psi in -3.0..3.0f64,
        a in -2.0..2.0f64, b in -2.0..2.0f64, c in -2.0..2.0f64,
    ) {
        let inertia = tumbling_vehicle().inertia_kg_m2;
        let eta = Vec3::new(phi, theta, psi);
        let eta_dot = Vec3::new(a, b, c);
        let md: [f64; 9] = central_difference(|t| {
            let m = m_matrix(&inertia, &(eta + eta_dot * t));
            std::array::from_fn(|i| m[i])
        }, 0.0, 1e-6);
        let m_dot = Mat3::from_column_slice(&md);
        let s = eta_dot.dot(&((m_dot - c_matrix(&inertia, &eta, &eta_dot) * 2.0) * eta_dot));
        prop_assert!(s.abs() < 1e-6 * (1.0 + eta_dot.norm_squared()), "{}", s);
    }
}
