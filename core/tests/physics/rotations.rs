//! SO(3) and Euler-angle properties (nalgebra `tests/geometry/rotation.rs` in spirit).
//! Catches prior-art bug 3 (a wrong R(2,2) entry) and bug 1 (a wrong Q(2,3) entry).

use proptest::prelude::*;
use quadsim_core::dynamics::{q_matrix, q_matrix_dot, q_matrix_inverse};
use quadsim_core::math::*;

use crate::support::central_difference;

fn angles() -> impl Strategy<Value = Vec3> {
    (-3.0..3.0f64, -1.4..1.4f64, -3.0..3.0f64).prop_map(|(a, b, c)| Vec3::new(a, b, c))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn closed_form_rotation_equals_the_zyx_product(eta in angles()) {
        let product = rot_z(eta.z) * rot_y(eta.y) * rot_x(eta.x);
        prop_assert!((rotation_from_euler_zyx(&eta) - product).norm() < 1e-14);
    }

    #[test]
    fn the_angle_between_two_rotations_is_the_norm_of_the_log(a in angles(), b in angles()) {
        let (ra, rb) = (rotation_from_euler_zyx(&a), rotation_from_euler_zyx(&b));
        let log = log_so3(&(ra.transpose() * rb)).norm();
        // Within 0.1 rad of π the log's own axis extraction loses digits (its branch
        // there), not the angle: the comparison holds to 1e-6 there, 1e-9 elsewhere.
        let tolerance = if log < 3.0 { 1e-9 } else { 1e-6 };
        prop_assert!((rotation_angle_between(&ra, &rb) - log).abs() < tolerance);
        // And at small angles, where an arccos of the trace alone would lose half the digits.
        let tiny = Vec3::new(3e-9, -2e-9, 1e-9);
        let rc = ra * exp_so3(&tiny);
        prop_assert!((rotation_angle_between(&ra, &rc) - tiny.norm()).abs() < 1e-15);
    }

    #[test]
    fn rotations_are_orthonormal_with_det_one(eta in angles()) {
        let r = rotation_from_euler_zyx(&eta);
        prop_assert!(orthonormality_error(&r) < 1e-14);
        prop_assert!((r.determinant() - 1.0).abs() < 1e-14);
    }

    #[test]
    fn euler_extraction_round_trips_away_from_gimbal_lock(eta in angles()) {
        let back = euler_zyx_from_rotation(&rotation_from_euler_zyx(&eta));
        prop_assert!((back.x - eta.x).abs() < 1e-12);
        prop_assert!((back.y - eta.y).abs() < 1e-12);
        prop_assert!((back.z - eta.z).abs() < 1e-12);
    }

    #[test]
    fn hat_vee_and_exp_log_round_trip(x in -3.0..3.0f64, y in -3.0..3.0f64, z in -3.0..3.0f64) {
        let w = Vec3::new(x, y, z);
        prop_assert!((vee(&hat(&w)) - w).norm() < 1e-15);
        let v = Vec3::new(1.0, -2.0, 0.5);
        prop_assert!((hat(&w) * v - w.cross(&v)).norm() < 1e-14);
        if w.norm() < 3.1 {
            let r = exp_so3(&w);
            prop_assert!(orthonormality_error(&r) < 1e-14);
            prop_assert!((log_so3(&r) - w).norm() < 1e-9);
        }
    }

    #[test]
    fn quaternion_matches_the_rotation(eta in angles()) {
        let r = rotation_from_euler_zyx(&eta);
        let q = quaternion_from_rotation(&r);
        let uq = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        prop_assert!((uq.to_rotation_matrix().into_inner() - r).norm() < 1e-12);
        prop_assert!(q[0] >= 0.0);
    }

    /// ω_body = Q(η) η̇ against (Rᵀ Ṙ)^∨ with Ṙ from finite differences of R(η(t)).
    #[test]
    fn q_maps_euler_rates_to_body_rates(eta in angles(), rate in angles()) {
        let path = |t: f64| eta + rate * t;
        let rd: [f64; 9] = central_difference(|t| {
            let r = rotation_from_euler_zyx(&path(t));
            std::array::from_fn(|i| r[i])
        }, 0.0, 1e-6);
        let r_dot = Mat3::from_column_slice(&rd);
        let omega_fd = vee(&(rotation_from_euler_zyx(&eta).transpose() * r_dot));
        prop_assert!((q_matrix(&eta) * rate - omega_fd).norm() < 1e-8 * (1.0 + rate.norm()));
        prop_assert!((q_matrix(&eta) * q_matrix_inverse(&eta) - Mat3::identity()).norm() < 1e-10);
    }

    /// Q̇ against finite differences of Q along η(t) (catches the sign of entry (1,3)).
    #[test]
    fn q_dot_matches_finite_differences(eta in angles(), rate in angles()) {
        let qd: [f64; 9] = central_difference(|t| {
            let q = q_matrix(&(eta + rate * t));
            std::array::from_fn(|i| q[i])
        }, 0.0, 1e-6);
        prop_assert!((q_matrix_dot(&eta, &rate) - Mat3::from_column_slice(&qd)).norm() < 1e-8 * (1.0 + rate.norm()));
    }
}

#[test]
fn yaw_unwrapping_is_continuous_across_pi() {
    let mut prev = 3.1;
    for k in 0..100 {
        let raw = wrap_angle(3.1 + 0.01 * f64::from(k));
        let next = unwrap_angle(prev, raw);
        assert!((next - prev - 0.01).abs() < 1e-12 || k == 0);
        prev = next;
    }
    assert!(prev > std::f64::consts::PI);
}
