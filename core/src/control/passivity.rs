//! Passivity-based controller in RPY coordinates (Ruggiero, Cacace, Sadeghian & Lippiello
//! 2015, "Passivity-based control of VToL UAVs with a momentum-based estimator of external
//! wrench and unmodeled dynamics", Robotics and Autonomous Systems 72, §3; the course's
//! template, prior-art §1.4):
//!
//! outer loop  the hierarchical one (μ_d = −K_p e_p − K_v ė_p + p̈_d, u_T, φ_d, θ_d), the
//!             paper's, with its closed-loop η̇_d, η̈_d ([`super::hierarchical`]);
//! inner loop  η̇_r = η̇_d − ν e_η,  η̈_r = η̈_d − ν ė_η,  v_η = ė_η + ν e_η = η̇ − η̇_r,
//!             τ_b = Q⁻ᵀ (M(η) η̈_r + C(η, η̇) η̇_r − D_o v_η − K_o e_η)  (− τ̂ with the estimate).
//!
//! The closed loop is M v̇_η + (C + D_o) v_η + K_o e_η = 0, and with V = ½ v_ηᵀ M v_η +
//! ½ e_ηᵀ K_o e_η, V̇ = −v_ηᵀ D_o v_η − ν e_ηᵀ K_o e_η ≤ 0 (Ṁ − 2C is skew): the
//! attitude error is passive and decays without the exact cancellation of the
//! hierarchical inner loop (η̈ = τ̃), which this law does not need.
//!
//! One gain ν in η̇_r, η̈_r and v_η, as the paper: the course template uses σ in η̇_r and
//! v_η but ν in η̈_r, so its η̈_r is not the derivative of its η̇_r unless σ = ν; this
//! implements the paper's form only.
//!
//! Computed without Q⁻ᵀ where the model allows: Q⁻ᵀ M η̈_r = I Q η̈_r and
//! Q⁻ᵀ C η̇_r = ω × I Q η̇_r + I Q̇ η̇_r (expand C; S(Q η̇) = S(ω)); only the gain terms need
//! Q⁻ᵀ, and near θ = ±π/2 the controller stabilises on SO(3) instead, as the hierarchical
//! one does.

use crate::check::{Positive3, diagonal};
use crate::control::hierarchical::{OuterLoop, PITCH_SINGULAR_COS, cancelled_torque, measured_eta};
use crate::control::{AttitudeFeedforward, ControlOutput, Sensed, SingularityKind};
use crate::dynamics::{q_matrix, q_matrix_dot, q_matrix_inverse};
use crate::math::{Mat3, Vec3, rotation_from_euler_zyx, vee, wrap_angle};
use crate::reference::Reference;
use crate::state::State;
use crate::vehicle::Vehicle;

/// Gains of the passivity-based controller, diagonal, each entry > 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassivityGains {
    /// K_p, 1/s² (outer loop, as the hierarchical controller's).
    pub kp: Positive3,
    /// K_v, 1/s.
    pub kv: Positive3,
    /// ν, 1/s: the reference velocity's gain.
    pub nu: Positive3,
    /// D_o, N·m·s/rad: damping on v_η.
    pub d_o: Positive3,
    /// K_o, N·m/rad: stiffness on e_η.
    pub k_o: Positive3,
    /// Cancel the estimator's wrench.
    pub compensate_estimate: bool,
}

impl PassivityGains {
    /// The course template's inner gains with the paper's single ν (ν = 10, D_o = 10,
    /// K_o = σ D_o = 300 with the template's σ = 30; prior-art §2's table) and the report's
    /// high outer gains (60, 8), so that a comparison differs in the inner law only. On the
    /// report's vehicle (I = 1.24 kg·m²) the linearised attitude loop
    /// I s² + (I ν + D_o) s + D_o ν + K_o has ω_n ≈ 18 rad/s and ζ ≈ 0.5.
    pub fn course() -> PassivityGains {
        PassivityGains {
            kp: diagonal(60.0),
            kv: diagonal(8.0),
            nu: diagonal(10.0),
            d_o: diagonal(10.0),
            k_o: diagonal(300.0),
            compensate_estimate: false,
        }
    }
}

/// The passivity-based controller and its small memory (the continuous yaw of the state).
#[derive(Clone, Debug)]
pub struct PassivityController {
    /// Gains.
    pub gains: PassivityGains,
    /// How η̇_d and η̈_d are computed.
    pub feedforward: AttitudeFeedforward,
    yaw_unwrapped_rad: Option<f64>,
}

impl PassivityController {
    /// A controller with `gains` and closed-loop feed-forward.
    pub fn new(gains: PassivityGains) -> PassivityController {
        PassivityController {
            gains,
            feedforward: AttitudeFeedforward::ClosedLoop,
            yaw_unwrapped_rad: None,
        }
    }

    /// One control update (see the module doc for the law).
    pub fn compute(
        &mut self,
        vehicle: &Vehicle,
        state: &State,
        r: &Reference,
        sensed: &Sensed,
    ) -> ControlOutput {
        let k = &self.gains;
        let desired = OuterLoop {
            kp: &k.kp,
            kv: &k.kv,
            feedforward: self.feedforward,
            compensate: k.compensate_estimate,
        }
        .desired_attitude(vehicle, state, r, sensed);
        let cancel = cancelled_torque(k.compensate_estimate, sensed);
        let eta = measured_eta(&mut self.yaw_unwrapped_rad, state, r.yaw_rad);
        let w = &state.omega_body_rad_s;
        let inertia = &vehicle.inertia_kg_m2;
        let mut e_eta = eta - desired.eta_rad;
        e_eta.z = wrap_angle(e_eta.z);

        if eta.y.cos().abs() < PITCH_SINGULAR_COS {
            // Q(η) is singular: stabilise on SO(3) with K_o and D_o as its gains.
            let r_d = rotation_from_euler_zyx(&desired.eta_rad);
            let e_r = vee(&(r_d.transpose() * state.r_body_to_world
                - state.r_body_to_world.transpose() * r_d))
                * 0.5;
            let torque = -k.k_o.component_mul(&e_r) - k.d_o.component_mul(w)
                + w.cross(&(inertia * w))
                - cancel;
            return ControlOutput {
                thrust_n: desired.thrust_n,
                torque_body_nm: torque,
                attitude_error: e_eta,
                rate_error: *w,
                singularity: Some(SingularityKind::PitchSingular),
            };
        }

        let eta_dot = q_matrix_inverse(&eta) * w;
        let e_eta_dot = eta_dot - desired.eta_dot_rad_s;
        let eta_r_dot = desired.eta_dot_rad_s - k.nu.component_mul(&e_eta);
        let eta_r_ddot = desired.eta_ddot_rad_s2 - k.nu.component_mul(&e_eta_dot);
        let v_eta = e_eta_dot + k.nu.component_mul(&e_eta);
        let q = q_matrix(&eta);
        let q_dot = q_matrix_dot(&eta, &eta_dot);
        let i_q_eta_r_dot = inertia * (q * eta_r_dot);
        let gains_rpy = k.d_o.component_mul(&v_eta) + k.k_o.component_mul(&e_eta);
        let torque =
            inertia * (q * eta_r_ddot) + w.cross(&i_q_eta_r_dot) + inertia * (q_dot * eta_r_dot)
                - q_matrix_inverse(&eta).transpose() * gains_rpy
                - cancel;
        ControlOutput {
            thrust_n: desired.thrust_n,
            torque_body_nm: torque,
            attitude_error: e_eta,
            rate_error: e_eta_dot,
            singularity: desired.singularity,
        }
    }
}

/// Used by tests: the paper's literal torque Q⁻ᵀ (M η̈_r + C η̇_r − D_o v_η − K_o e_η),
/// with M and C formed as matrices.
pub fn passivity_literal_torque(
    inertia: &Mat3,
    eta: &Vec3,
    eta_dot: &Vec3,
    eta_r_dot: &Vec3,
    eta_r_ddot: &Vec3,
    damping_term: &Vec3,
) -> Vec3 {
    let m = crate::dynamics::m_matrix(inertia, eta);
    let c = crate::dynamics::c_matrix(inertia, eta, eta_dot);
    q_matrix_inverse(eta).transpose() * (m * eta_r_ddot + c * eta_r_dot - damping_term)
}
