//! The rigid-body state of the vehicle, the command that drives it and the external
//! wrench that acts on it besides.
//! Frames: world NED (z down); `r_body_to_world` maps body FRD vectors to the world.

use crate::math::{self, Mat3, Vec3, Vec4};

/// Coordinate-free state (p, v, R, ω) of the quadrotor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// Position of the centre of mass in the world frame, m (NED: z = −altitude).
    pub position_m: Vec3,
    /// Velocity in the world frame, m/s.
    pub velocity_m_s: Vec3,
    /// Attitude, body → world, on SO(3).
    pub r_body_to_world: Mat3,
    /// Angular velocity in the body frame, rad/s.
    pub omega_body_rad_s: Vec3,
}

impl State {
    /// At rest at `position_m` with ZYX Euler angles `euler_rad` = (φ, θ, ψ).
    pub fn at_rest(position_m: Vec3, euler_rad: Vec3) -> State {
        State {
            position_m,
            velocity_m_s: Vec3::zeros(),
            r_body_to_world: math::rotation_from_euler_zyx(&euler_rad),
            omega_body_rad_s: Vec3::zeros(),
        }
    }

    /// ZYX Euler angles (φ, θ, ψ), rad, ψ wrapped to (−π, π].
    pub fn euler_zyx_rad(&self) -> Vec3 {
        math::euler_zyx_from_rotation(&self.r_body_to_world)
    }

    /// Unit quaternion (w, x, y, z) of the attitude, w ≥ 0.
    pub fn quaternion_wxyz(&self) -> Vec4 {
        math::quaternion_from_rotation(&self.r_body_to_world)
    }

    /// True if every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position_m.iter().all(|x| x.is_finite())
            && self.velocity_m_s.iter().all(|x| x.is_finite())
            && self.r_body_to_world.iter().all(|x| x.is_finite())
            && self.omega_body_rad_s.iter().all(|x| x.is_finite())
    }
}

/// Time derivative of a [`State`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StateDerivative {
    /// ṗ = v, m/s.
    pub position_dot: Vec3,
    /// v̇, m/s².
    pub velocity_dot: Vec3,
    /// Ṙ = R S(ω).
    pub rotation_dot: Mat3,
    /// ω̇, rad/s².
    pub omega_dot: Vec3,
}

/// An external wrench (the environment's, or an estimate of it): force in the world frame, torque in the body frame.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Wrench {
    /// N, world NED.
    pub force_world_n: Vec3,
    /// N·m, body FRD.
    pub torque_body_nm: Vec3,
}

/// A command held constant over one integration step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Command {
    /// Collective thrust u_T along −b3, N.
    pub thrust_n: f64,
    /// Body torque τ_b, N·m.
    pub torque_body_nm: Vec3,
}
