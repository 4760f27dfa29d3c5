//! Fixed-size linear algebra used throughout the core, behind one set of aliases,
//! plus the SO(3) helpers the dynamics and controllers share.
//!
//! Conventions: `hat(w) * v == w.cross(&v)` (the skew operator S(·) of the report) and
//! `vee(hat(w)) == w`. Rotations are body → world (`r_body_to_world`). Euler angles are
//! ZYX: R = Rz(ψ) · Ry(θ) · Rx(φ), with η = (φ, θ, ψ) = (roll, pitch, yaw).

/// A 3-vector of `f64` (positions in m, velocities in m/s, ... as the name of each use says).
pub type Vec3 = nalgebra::Vector3<f64>;
/// A 4-vector of `f64`.
pub type Vec4 = nalgebra::Vector4<f64>;
/// A 3×3 matrix of `f64`.
pub type Mat3 = nalgebra::Matrix3<f64>;

/// A 2-vector of `f64` (the states of a second-order forming filter).
pub type Vec2 = nalgebra::Vector2<f64>;
/// A 2×2 matrix of `f64`.
pub type Mat2 = nalgebra::Matrix2<f64>;
/// An N×M matrix of `f64`, for the small linear systems of filters and estimators.
pub type Mat<const N: usize, const M: usize> = nalgebra::SMatrix<f64, N, M>;

/// e3 = (0, 0, 1): in the NED world frame it points **down**.
pub const E3: Vec3 = Vec3::new(0.0, 0.0, 1.0);

/// The skew-symmetric ("hat") matrix of `w`: `hat(w) * v = w × v`.
#[inline]
pub fn hat(w: &Vec3) -> Mat3 {
    Mat3::new(0.0, -w.z, w.y, w.z, 0.0, -w.x, -w.y, w.x, 0.0)
}

/// The inverse of [`hat`] for a skew-symmetric matrix (uses the antisymmetric part).
#[inline]
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// Exponential map so(3) → SO(3) (Rodrigues' formula), with a Taylor series near zero so
/// that small rotation vectors keep full precision.
pub fn exp_so3(rotation_vector_rad: &Vec3) -> Mat3 {
    let theta_sq = rotation_vector_rad.norm_squared();
    let k = hat(rotation_vector_rad);
    let (a, b) = if theta_sq < 1e-8 {
        // sin(θ)/θ and (1 − cos θ)/θ² to O(θ⁴): the error is below 1e-17 here.
        (1.0 - theta_sq / 6.0, 0.5 - theta_sq / 24.0)
    } else {
        let theta = theta_sq.sqrt();
        (theta.sin() / theta, (1.0 - theta.cos()) / theta_sq)
    };
    Mat3::identity() + k * a + k * k * b
}

/// Logarithm SO(3) → so(3) as a rotation vector (angle ≤ π). Used by tests and the
/// linearisation; not on the step path.
pub fn log_so3(r: &Mat3) -> Vec3 {
    let cos_theta = ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = cos_theta.acos();
    let v = vee(r);
    if theta < 1e-6 {
        return v;
    }
    if std::f64::consts::PI - theta < 1e-6 {
        // Near π the antisymmetric part vanishes: take the axis from R + I.
        let b = (r + Mat3::identity()) * 0.5;
        let col = (0..3)
            .max_by(|&i, &j| b[(i, i)].total_cmp(&b[(j, j)]))
            .unwrap_or(0);
        let axis = b.column(col).normalize();
        return axis * theta;
    }
    v * (theta / theta.sin())
}

/// Projects a nearly orthogonal matrix back onto SO(3) with one Newton–Schulz step of the
/// polar decomposition, R ← R (3I − RᵀR) / 2. If ‖RᵀR − I‖ = ε the result is off by O(ε²),
/// so applied after each RK4 step (where ε ≈ the local truncation error) it keeps R on
/// The angle of the rotation between `a` and `b` (of aᵀ b), rad in [0, π]: ‖Log(aᵀ b)‖,
/// from atan2(sin, cos) of the trace and the antisymmetric part (accurate at small angles,
/// and a tenth of `log_so3`'s cost: the error metrics take it every step).
#[inline]
pub fn rotation_angle_between(a: &Mat3, b: &Mat3) -> f64 {
    let m = a.transpose() * b;
    let cos = 0.5 * (m.trace() - 1.0);
    let sin = vee(&m).norm();
    sin.atan2(cos)
}

/// SO(3) to rounding without disturbing the integrator's order.
#[inline]
pub fn reorthonormalize(r: &Mat3) -> Mat3 {
    r * (Mat3::identity() * 3.0 - r.transpose() * r) * 0.5
}

/// Deviation from orthonormality, ‖RᵀR − I‖ (Frobenius).
pub fn orthonormality_error(r: &Mat3) -> f64 {
    (r.transpose() * r - Mat3::identity()).norm()
}

/// Rotation about x by `phi_rad` (the roll factor Rx(φ)).
pub fn rot_x(phi_rad: f64) -> Mat3 {
    let (s, c) = phi_rad.sin_cos();
    Mat3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// Rotation about y by `theta_rad` (the pitch factor Ry(θ)).
pub fn rot_y(theta_rad: f64) -> Mat3 {
    let (s, c) = theta_rad.sin_cos();
    Mat3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// Rotation about z by `psi_rad` (the yaw factor Rz(ψ)).
pub fn rot_z(psi_rad: f64) -> Mat3 {
    let (s, c) = psi_rad.sin_cos();
    Mat3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// R(η) = Rz(ψ) Ry(θ) Rx(φ), body → world, for η = (φ, θ, ψ) in rad. Written out in closed
/// form (prior art has a wrong (2,2) entry here; the tests compare against the product).
pub fn rotation_from_euler_zyx(eta_rad: &Vec3) -> Mat3 {
    let (sf, cf) = eta_rad.x.sin_cos();
    let (st, ct) = eta_rad.y.sin_cos();
    let (sp, cp) = eta_rad.z.sin_cos();
    Mat3::new(
        cp * ct,
        cp * st * sf - sp * cf,
        cp * st * cf + sp * sf,
        sp * ct,
        sp * st * sf + cp * cf,
        sp * st * cf - cp * sf,
        -st,
        ct * sf,
        ct * cf,
    )
}

/// η = (φ, θ, ψ) of R = Rz(ψ) Ry(θ) Rx(φ), with θ ∈ [−π/2, π/2] and φ, ψ ∈ (−π, π].
/// At θ = ±π/2 (gimbal lock) φ and ψ are not unique; this returns a valid pair.
pub fn euler_zyx_from_rotation(r: &Mat3) -> Vec3 {
    let theta = (-r[(2, 0)]).clamp(-1.0, 1.0).asin();
    let phi = r[(2, 1)].atan2(r[(2, 2)]);
    let psi = r[(1, 0)].atan2(r[(0, 0)]);
    Vec3::new(phi, theta, psi)
}

/// The angle in (−π, π] equivalent to `angle_rad`.
#[inline]
pub fn wrap_angle(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI { a + TAU } else { a }
}

/// `raw_rad` shifted by a multiple of 2π to lie within π of `previous_rad`: continuous yaw.
#[inline]
pub fn unwrap_angle(previous_rad: f64, raw_rad: f64) -> f64 {
    previous_rad + wrap_angle(raw_rad - previous_rad)
}

/// The rotation matrix of a unit quaternion (w, x, y, z): the inverse of
/// [`quaternion_from_rotation`] (for reading attitudes other tools write).
pub fn rotation_from_quaternion(q: &Vec4) -> Mat3 {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    Mat3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// Unit quaternion (w, x, y, z) of a rotation matrix, with w ≥ 0 (Shepperd's method).
pub fn quaternion_from_rotation(r: &Mat3) -> Vec4 {
    let trace = r.trace();
    let q = if trace > 0.0 {
        let s = (trace + 1.0).sqrt() * 2.0;
        Vec4::new(
            0.25 * s,
            (r[(2, 1)] - r[(1, 2)]) / s,
            (r[(0, 2)] - r[(2, 0)]) / s,
            (r[(1, 0)] - r[(0, 1)]) / s,
        )
    } else if r[(0, 0)] > r[(1, 1)] && r[(0, 0)] > r[(2, 2)] {
        let s = (1.0 + r[(0, 0)] - r[(1, 1)] - r[(2, 2)]).sqrt() * 2.0;
        Vec4::new(
            (r[(2, 1)] - r[(1, 2)]) / s,
            0.25 * s,
            (r[(0, 1)] + r[(1, 0)]) / s,
            (r[(0, 2)] + r[(2, 0)]) / s,
        )
    } else if r[(1, 1)] > r[(2, 2)] {
        let s = (1.0 + r[(1, 1)] - r[(0, 0)] - r[(2, 2)]).sqrt() * 2.0;
        Vec4::new(
            (r[(0, 2)] - r[(2, 0)]) / s,
            (r[(0, 1)] + r[(1, 0)]) / s,
            0.25 * s,
            (r[(1, 2)] + r[(2, 1)]) / s,
        )
    } else {
        let s = (1.0 + r[(2, 2)] - r[(0, 0)] - r[(1, 1)]).sqrt() * 2.0;
        Vec4::new(
            (r[(1, 0)] - r[(0, 1)]) / s,
            (r[(0, 2)] + r[(2, 0)]) / s,
            (r[(1, 2)] + r[(2, 1)]) / s,
            0.25 * s,
        )
    };
    let q = q.normalize();
    if q.x < 0.0 { -q } else { q }
}

/// Derivatives up to second order of the unit vector n = f/‖f‖, given f, ḟ and f̈.
/// Returns (n, ṅ, n̈) or `None` when ‖f‖ is below `min_norm` (direction undefined).
///
/// With r = ‖f‖: ṙ = n·ḟ, ṅ = (ḟ − n ṙ)/r, r̈ = ṅ·ḟ + n·f̈ and n̈ = (f̈ − 2 ṅ ṙ − n r̈)/r.
#[inline]
pub fn unit_vector_derivatives(
    f: &Vec3,
    f_dot: &Vec3,
    f_ddot: &Vec3,
    min_norm: f64,
) -> Option<(Vec3, Vec3, Vec3)> {
    let r = f.norm();
    // Written so that a NaN norm also takes the early return.
    if r.is_nan() || r <= min_norm {
        return None;
    }
    let n = f / r;
    let r_dot = n.dot(f_dot);
    let n_dot = (f_dot - n * r_dot) / r;
    let r_ddot = n_dot.dot(f_dot) + n.dot(f_ddot);
    let n_ddot = (f_ddot - n_dot * (2.0 * r_dot) - n * r_ddot) / r;
    Some((n, n_dot, n_ddot))
}

/// The matrix exponential e^A of a small matrix, by scaling and squaring a Taylor series:
/// A is halved until ‖A‖∞ ≤ 1/2, where 20 terms leave a remainder below 2⁻²¹/21! (far
/// below rounding), then squared back. Used once per run to discretise linear filters, so
/// plain and exact to rounding rather than fast.
pub fn expm<const N: usize>(a: &Mat<N, N>) -> Mat<N, N> {
    let norm = a
        .row_iter()
        .map(|r| r.iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0, f64::max);
    let mut squarings = 0;
    let mut scale = 1.0;
    while norm * scale > 0.5 {
        scale *= 0.5;
        squarings += 1;
    }
    let x = a * scale;
    let mut term = Mat::<N, N>::identity();
    let mut sum = Mat::<N, N>::identity();
    for k in 1..=20 {
        term = term * x / k as f64;
        sum += term;
    }
    for _ in 0..squarings {
        sum = sum * sum;
    }
    sum
}
