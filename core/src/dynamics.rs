//! Rigid-body quadrotor dynamics in NED (report §2, eq. of the model; Lee et al. 2010 eq. 2–5):
//!
//! m p̈ = m g e3 − u_T R e3 + f_ext,   R' = R S(ω),   I ω̇ = −ω × I ω + τ + τ_ext,
//!
//! and the roll-pitch-yaw quantities the hierarchical controller inverts: Q(η) with
//! ω = Q(η) η̇, its time derivative, M(η) = Qᵀ I Q and C(η, η̇) = Qᵀ S(Qη̇) I Q + Qᵀ I Q̇
//! (so that M η̈ = −C η̇ + Qᵀ τ). η = (φ, θ, ψ), ZYX.

use crate::math::{E3, Mat3, Vec3, hat};
use crate::state::{Command, State, StateDerivative, Wrench};
use crate::vehicle::Vehicle;

/// The state derivative of the coordinate-free model under a command and an external
/// wrench (force world frame, torque body frame; [`crate::disturbance`]).
#[inline]
pub fn derivative(
    vehicle: &Vehicle,
    state: &State,
    command: &Command,
    external: &Wrench,
) -> StateDerivative {
    let r = &state.r_body_to_world;
    let w = &state.omega_body_rad_s;
    let thrust_dir_world = r * E3;
    let velocity_dot = E3 * vehicle.gravity_m_s2
        - thrust_dir_world * (command.thrust_n / vehicle.mass_kg)
        + external.force_world_n / vehicle.mass_kg;
    let iw = vehicle.inertia_kg_m2 * w;
    let omega_dot = vehicle.inertia_inv_kg_m2
        * (-w.cross(&iw) + command.torque_body_nm + external.torque_body_nm);
    StateDerivative {
        position_dot: state.velocity_m_s,
        velocity_dot,
        rotation_dot: r * hat(w),
        omega_dot,
    }
}

/// Translational plus rotational kinetic energy, J (the potential is separate because
/// gravity does work under thrust).
pub fn kinetic_energy_j(vehicle: &Vehicle, state: &State) -> f64 {
    let w = &state.omega_body_rad_s;
    0.5 * vehicle.mass_kg * state.velocity_m_s.norm_squared()
        + 0.5 * w.dot(&(vehicle.inertia_kg_m2 * w))
}

/// Angular momentum about the centre of mass in the world frame, R I ω, kg·m²/s.
pub fn angular_momentum_world(vehicle: &Vehicle, state: &State) -> Vec3 {
    state.r_body_to_world * (vehicle.inertia_kg_m2 * state.omega_body_rad_s)
}

/// Q(η) = [[1, 0, −sθ], [0, cφ, cθ sφ], [0, −sφ, cθ cφ]]: ω_body = Q(η) η̇.
#[inline]
pub fn q_matrix(eta_rad: &Vec3) -> Mat3 {
    let (sf, cf) = eta_rad.x.sin_cos();
    let (st, ct) = eta_rad.y.sin_cos();
    Mat3::new(1.0, 0.0, -st, 0.0, cf, ct * sf, 0.0, -sf, ct * cf)
}

/// Q(η)⁻¹ = [[1, sφ tθ, cφ tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]; singular at θ = ±π/2,
/// so callers check cos θ first.
#[inline]
pub fn q_matrix_inverse(eta_rad: &Vec3) -> Mat3 {
    let (sf, cf) = eta_rad.x.sin_cos();
    let (st, ct) = eta_rad.y.sin_cos();
    let tt = st / ct;
    Mat3::new(1.0, sf * tt, cf * tt, 0.0, cf, -sf, 0.0, sf / ct, cf / ct)
}

/// Q̇(η, η̇) = [[0, 0, −cθ θ̇], [0, −sφ φ̇, cθ cφ φ̇ − sθ sφ θ̇], [0, −cφ φ̇, −cθ sφ φ̇ − sθ cφ θ̇]].
#[inline]
pub fn q_matrix_dot(eta_rad: &Vec3, eta_dot_rad_s: &Vec3) -> Mat3 {
    let (sf, cf) = eta_rad.x.sin_cos();
    let (st, ct) = eta_rad.y.sin_cos();
    let (fd, td) = (eta_dot_rad_s.x, eta_dot_rad_s.y);
    Mat3::new(
        0.0,
        0.0,
        -ct * td,
        0.0,
        -sf * fd,
        ct * cf * fd - st * sf * td,
        0.0,
        -cf * fd,
        -ct * sf * fd - st * cf * td,
    )
}

/// M(η) = Qᵀ I Q, the inertia in RPY coordinates.
pub fn m_matrix(inertia_kg_m2: &Mat3, eta_rad: &Vec3) -> Mat3 {
    let q = q_matrix(eta_rad);
    q.transpose() * inertia_kg_m2 * q
}

/// C(η, η̇) = Qᵀ S(Q η̇) I Q + Qᵀ I Q̇, the Coriolis matrix in RPY coordinates.
pub fn c_matrix(inertia_kg_m2: &Mat3, eta_rad: &Vec3, eta_dot_rad_s: &Vec3) -> Mat3 {
    let q = q_matrix(eta_rad);
    let qd = q_matrix_dot(eta_rad, eta_dot_rad_s);
    q.transpose() * hat(&(q * eta_dot_rad_s)) * inertia_kg_m2 * q
        + q.transpose() * inertia_kg_m2 * qd
}
