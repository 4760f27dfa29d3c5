//! Hierarchical controller in RPY coordinates (report §2; Siciliano et al.-style cascade):
//!
//! outer loop  μ_d = −K_p e_p − K_v ė_p + p̈_d,
//!             u_T = m √(μx² + μy² + (μz − g)²), φ_d, θ_d from μ_d and ψ_d;
//! inner loop  τ̃ = −K_ηp e_η − K_ηv ė_η + η̈_d,  τ_b = I Q τ̃ + Q⁻ᵀ C(η, η̇) η̇.
//!
//! Since Q⁻ᵀ C η̇ = ω × I ω + I Q̇ η̇ (expand C), the torque is computed as
//! τ_b = I (Q τ̃ + Q̇ η̇) + ω × I ω, which needs no inverse of Q and equals the report's
//! expression (tested). It makes η̈ = τ̃ exactly.
//!
//! φ_d and θ_d: with the unit thrust axis n = (g e3 − μ)/‖g e3 − μ‖ = R_d e3 expressed in
//! the yaw-rotated frame m = Rz(ψ_d)ᵀ n, φ_d = asin(−m_y) and θ_d = atan2(m_x, m_z); this is
//! the report's φ_d = asin((m/u_T)(μy cψ − μx sψ)), θ_d = atan((μx cψ + μy sψ)/(μz − g)),
//! written so that μz − g = 0 is a limit, not a division by zero. η̇_d and η̈_d come from
//! ṅ and n̈ (closed loop: μ̇ uses the measured acceleration, i.e. thrust plus external force
//! over mass as an accelerometer reports it, and μ̈ its jerk).
//!
//! With `compensate_estimate`, the estimated wrench ŵ = (f̂, τ̂) is cancelled (prior-art
//! §1.2–1.3): μ̄ = μ_d − f̂/m in the outer loop and τ_b − τ̂ (τ̂ is a body torque, the
//! [`crate::estimator`]'s) in the inner one; f̂ is taken as constant in μ̄'s derivatives.

use crate::check::{Positive3, diagonal};
use crate::control::{AttitudeFeedforward, ControlOutput, Sensed, SingularityKind};
use crate::dynamics::{q_matrix, q_matrix_dot, q_matrix_inverse};
use crate::math::{
    E3, Mat3, Vec3, euler_zyx_from_rotation, rotation_from_euler_zyx, unit_vector_derivatives,
    unwrap_angle, vee, wrap_angle,
};
use crate::reference::Reference;
use crate::state::State;
use crate::vehicle::Vehicle;

/// Gains of the hierarchical controller, diagonal, each entry > 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HierarchicalGains {
    /// K_p, 1/s².
    pub kp: Positive3,
    /// K_v, 1/s.
    pub kv: Positive3,
    /// K_ηp, 1/s².
    pub k_eta_p: Positive3,
    /// K_ηv, 1/s. Raising it alone damps the attitude ringing at the end of the manoeuvre
    /// (report §3, third simulation).
    pub k_eta_v: Positive3,
    /// Cancel the estimator's wrench (see the module doc).
    pub compensate_estimate: bool,
}

impl HierarchicalGains {
    /// The report's high gains (§3: K_p 60, K_v 8, K_ηp 60, K_ηv 10): the scenario file's
    /// default controller, and the values of any gain a preset does not set.
    pub fn report() -> HierarchicalGains {
        HierarchicalGains {
            kp: diagonal(60.0),
            kv: diagonal(8.0),
            k_eta_p: diagonal(60.0),
            k_eta_v: diagonal(10.0),
            compensate_estimate: false,
        }
    }
}

/// Largest desired tilt of the thrust axis from the vertical, rad (80°). Keeps φ_d, θ_d
/// and the desired Q(η_d) away from ±π/2; far beyond any tilt the report's runs reach.
const MAX_TILT_RAD: f64 = 80.0 * std::f64::consts::PI / 180.0;

/// Below this |cos θ| the vehicle is considered at the pitch singularity (θ within 2.9°
/// of ±90°): Q⁻¹ would amplify rate noise by more than 20×.
pub(crate) const PITCH_SINGULAR_COS: f64 = 0.05;

/// The report's inversion of the outer loop: (u_T, φ_d, θ_d) from μ and ψ_d, for
/// μz − g < 0. Exposed for the round-trip test; the controller uses the same formulas.
pub fn desired_roll_pitch_thrust(
    mass_kg: f64,
    gravity_m_s2: f64,
    mu: &Vec3,
    yaw_rad: f64,
) -> (f64, f64, f64) {
    let u_t = mass_kg * (mu.x * mu.x + mu.y * mu.y + (mu.z - gravity_m_s2).powi(2)).sqrt();
    let (s, c) = yaw_rad.sin_cos();
    let phi = ((mass_kg / u_t) * (mu.y * c - mu.x * s))
        .clamp(-1.0, 1.0)
        .asin();
    let theta = ((mu.x * c + mu.y * s) / (mu.z - gravity_m_s2)).atan();
    (u_t, phi, theta)
}

/// Output of the outer loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesiredAttitude {
    /// u_T, N.
    pub thrust_n: f64,
    /// η_d, rad.
    pub eta_rad: Vec3,
    /// η̇_d, rad/s.
    pub eta_dot_rad_s: Vec3,
    /// η̈_d, rad/s².
    pub eta_ddot_rad_s2: Vec3,
    /// A singularity met by the outer loop.
    pub singularity: Option<SingularityKind>,
}

/// The hierarchical controller and its small memory (the continuous yaw of the state).
#[derive(Clone, Debug)]
pub struct HierarchicalController {
    /// Gains.
    pub gains: HierarchicalGains,
    /// How η̇_d and η̈_d are computed.
    pub feedforward: AttitudeFeedforward,
    yaw_unwrapped_rad: Option<f64>,
}

impl HierarchicalController {
    /// A controller with `gains` and closed-loop feed-forward.
    pub fn new(gains: HierarchicalGains) -> HierarchicalController {
        HierarchicalController {
            gains,
            feedforward: AttitudeFeedforward::ClosedLoop,
            yaw_unwrapped_rad: None,
        }
    }

    /// The outer loop: thrust and the desired attitude η_d = (φ_d, θ_d, ψ_d) with its
    /// first and second time derivatives (closed loop, see the module doc).
    pub fn desired_attitude(
        &self,
        vehicle: &Vehicle,
        state: &State,
        r: &Reference,
        sensed: &Sensed,
    ) -> DesiredAttitude {
        let k = &self.gains;
        let outer = OuterLoop {
            kp: &k.kp,
            kv: &k.kv,
            feedforward: self.feedforward,
            compensate: k.compensate_estimate,
        };
        outer.desired_attitude(vehicle, state, r, sensed)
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
        let desired = self.desired_attitude(vehicle, state, r, sensed);
        let cancel = cancelled_torque(k.compensate_estimate, sensed);
        let thrust_n = desired.thrust_n;
        let singularity = desired.singularity;
        let (eta_d, eta_d_dot, eta_d_ddot) = (
            desired.eta_rad,
            desired.eta_dot_rad_s,
            desired.eta_ddot_rad_s2,
        );
        let psi = r.yaw_rad;

        let eta = measured_eta(&mut self.yaw_unwrapped_rad, state, psi);

        let w = &state.omega_body_rad_s;
        let inertia = &vehicle.inertia_kg_m2;
        let mut e_eta = eta - eta_d;
        e_eta.z = wrap_angle(e_eta.z);

        if eta.y.cos().abs() < PITCH_SINGULAR_COS {
            // Q(η) is singular: stabilise the attitude on SO(3) instead, with the inner
            // gains as proportional and rate gains (no Q⁻¹ needed).
            let r_d = rotation_from_euler_zyx(&eta_d);
            let e_r = vee(&(r_d.transpose() * state.r_body_to_world
                - state.r_body_to_world.transpose() * r_d))
                * 0.5;
            let torque = inertia * (-k.k_eta_p.component_mul(&e_r) - k.k_eta_v.component_mul(w))
                + w.cross(&(inertia * w))
                - cancel;
            return ControlOutput {
                thrust_n,
                torque_body_nm: torque,
                attitude_error: e_eta,
                rate_error: *w,
                singularity: Some(SingularityKind::PitchSingular),
            };
        }

        let eta_dot = q_matrix_inverse(&eta) * w;
        let e_eta_dot = eta_dot - eta_d_dot;
        let tau_tilde =
            -k.k_eta_p.component_mul(&e_eta) - k.k_eta_v.component_mul(&e_eta_dot) + eta_d_ddot;
        let q = q_matrix(&eta);
        let q_dot = q_matrix_dot(&eta, &eta_dot);
        let torque: Vec3 =
            inertia * (q * tau_tilde + q_dot * eta_dot) + w.cross(&(inertia * w)) - cancel;
        ControlOutput {
            thrust_n,
            torque_body_nm: torque,
            attitude_error: e_eta,
            rate_error: e_eta_dot,
            singularity,
        }
    }
}

/// Used by tests: the report's literal inner-loop torque I Q τ̃ + Q⁻ᵀ C η̇.
pub fn report_inner_loop_torque(
    inertia: &Mat3,
    eta: &Vec3,
    eta_dot: &Vec3,
    tau_tilde: &Vec3,
) -> Vec3 {
    let q = q_matrix(eta);
    let c = crate::dynamics::c_matrix(inertia, eta, eta_dot);
    let q_inv_t = q_matrix_inverse(eta).transpose();
    inertia * q * tau_tilde + q_inv_t * c * eta_dot
}

/// The outer loop's gains and switches, shared by the hierarchical and the passivity-based
/// controllers (both invert the same thrust-vector law).
pub(crate) struct OuterLoop<'a> {
    pub(crate) kp: &'a Positive3,
    pub(crate) kv: &'a Positive3,
    pub(crate) feedforward: AttitudeFeedforward,
    pub(crate) compensate: bool,
}

impl OuterLoop<'_> {
    /// Thrust and η_d with its derivatives (see the module doc).
    pub(crate) fn desired_attitude(
        &self,
        vehicle: &Vehicle,
        state: &State,
        r: &Reference,
        sensed: &Sensed,
    ) -> DesiredAttitude {
        let g = vehicle.gravity_m_s2;
        let m = vehicle.mass_kg;
        let k = self;
        let mut singularity = None;

        let e_p = state.position_m - r.position_m;
        let e_v = state.velocity_m_s - r.velocity_m_s;
        let mu = -k.kp.component_mul(&e_p) - k.kv.component_mul(&e_v) + r.acceleration_m_s2;
        let mut f = E3 * g - mu; // along R_d e3, per unit mass
        if self.compensate
            && let Some(w) = &sensed.estimate
        {
            f += w.force_world_n / m;
        }
        let mut derivatives_valid = true;

        // Keep the thrust axis within MAX_TILT_RAD of the vertical (thrust up).
        let horizontal = f.xy().norm();
        let min_fz = horizontal * MAX_TILT_RAD.cos() / MAX_TILT_RAD.sin();
        if f.z <= 0.0 || f.z < min_fz {
            singularity = Some(if f.z <= 0.0 {
                SingularityKind::ThrustNotUp
            } else {
                SingularityKind::TiltLimit
            });
            if f.z <= 0.0 {
                // Asked to accelerate down faster than gravity: level the axis with a
                // tenth of g of thrust, keeping the horizontal demand within the tilt.
                f.z = 0.1 * g;
            }
            let max_h = f.z * MAX_TILT_RAD.tan();
            if horizontal > max_h {
                let scale = max_h / horizontal;
                f.x *= scale;
                f.y *= scale;
            }
            derivatives_valid = false;
        }
        let f_norm = f.norm();
        let thrust_n = m * f_norm;

        // Derivatives of f = g e3 − μ: closed loop uses the model's acceleration and jerk.
        let r_e3 = state.r_body_to_world * E3;
        let (f_dot, f_ddot) = if !derivatives_valid {
            (Vec3::zeros(), Vec3::zeros())
        } else {
            match self.feedforward {
                AttitudeFeedforward::ClosedLoop => {
                    // The acceleration an accelerometer reports: thrust and the external
                    // force. Leaving the disturbance out turns a steady wind into a
                    // phantom rotation of the desired attitude.
                    let accel = E3 * g - r_e3 * (thrust_n / m) + sensed.external_force_n / m;
                    let mu_dot = -k.kp.component_mul(&e_v)
                        - k.kv.component_mul(&(accel - r.acceleration_m_s2))
                        + r.jerk_m_s3;
                    let f_dot = -mu_dot;
                    let thrust_dot = m * f.dot(&f_dot) / f_norm;
                    let r_e3_dot = state.r_body_to_world * state.omega_body_rad_s.cross(&E3);
                    let jerk = -r_e3 * (thrust_dot / m) - r_e3_dot * (thrust_n / m);
                    let mu_ddot = -k.kp.component_mul(&(accel - r.acceleration_m_s2))
                        - k.kv.component_mul(&(jerk - r.jerk_m_s3))
                        + r.snap_m_s4;
                    (f_dot, -mu_ddot)
                }
                AttitudeFeedforward::ReferenceOnly => (-r.jerk_m_s3, -r.snap_m_s4),
            }
        };
        let (n, n_dot, n_ddot) = unit_vector_derivatives(&f, &f_dot, &f_ddot, 1e-9).unwrap_or((
            E3,
            Vec3::zeros(),
            Vec3::zeros(),
        ));

        // Into the yaw-rotated frame: m = Rz(ψ)ᵀ n, ṁ = −ψ̇ e3 × m + Rzᵀ ṅ, and so on.
        let psi = r.yaw_rad;
        let (psi_dot, psi_ddot) = (r.yaw_rate_rad_s, r.yaw_acceleration_rad_s2);
        let (sp, cp) = psi.sin_cos();
        let rz_t = |v: &Vec3| Vec3::new(cp * v.x + sp * v.y, -sp * v.x + cp * v.y, v.z);
        let mv = rz_t(&n);
        let rz_n_dot = rz_t(&n_dot);
        let mv_dot = -E3.cross(&mv) * psi_dot + rz_n_dot;
        let mv_ddot =
            -E3.cross(&mv) * psi_ddot - E3.cross(&mv_dot) * psi_dot - E3.cross(&rz_n_dot) * psi_dot
                + rz_t(&n_ddot);

        let asin_arg = -mv.y;
        if asin_arg.abs() > 1.0 {
            singularity.get_or_insert(SingularityKind::AsinDomain);
        }
        let phi_d = asin_arg.clamp(-1.0, 1.0).asin();
        let theta_d = mv.x.atan2(mv.z);
        let c_phi = (1.0 - mv.y * mv.y).max(0.0).sqrt();
        let d = mv.x * mv.x + mv.z * mv.z;
        let (phi_d_dot, phi_d_ddot, theta_d_dot, theta_d_ddot) = if c_phi > 1e-6 && d > 1e-12 {
            let phi_dot = -mv_dot.y / c_phi;
            let phi_ddot = -mv_ddot.y / c_phi - mv_dot.y * phi_d.sin() * phi_dot / (c_phi * c_phi);
            let num = mv.z * mv_dot.x - mv.x * mv_dot.z;
            let num_dot = mv.z * mv_ddot.x - mv.x * mv_ddot.z;
            let d_dot = 2.0 * (mv.x * mv_dot.x + mv.z * mv_dot.z);
            (
                phi_dot,
                phi_ddot,
                num / d,
                (num_dot * d - num * d_dot) / (d * d),
            )
        } else {
            (0.0, 0.0, 0.0, 0.0)
        };
        DesiredAttitude {
            thrust_n,
            eta_rad: Vec3::new(phi_d, theta_d, psi),
            eta_dot_rad_s: Vec3::new(phi_d_dot, theta_d_dot, psi_dot),
            eta_ddot_rad_s2: Vec3::new(phi_d_ddot, theta_d_ddot, psi_ddot),
            singularity,
        }
    }
}

/// The vehicle's RPY angles, yaw kept continuous across ±π in `yaw_unwrapped_rad` (first
/// unwrapped next to the reference's `psi_ref_rad`).
pub(crate) fn measured_eta(
    yaw_unwrapped_rad: &mut Option<f64>,
    state: &State,
    psi_ref_rad: f64,
) -> Vec3 {
    let mut eta = euler_zyx_from_rotation(&state.r_body_to_world);
    let yaw = match *yaw_unwrapped_rad {
        Some(prev) => unwrap_angle(prev, eta.z),
        None => unwrap_angle(psi_ref_rad, eta.z),
    };
    *yaw_unwrapped_rad = Some(yaw);
    eta.z = yaw;
    eta
}

/// The body torque a controller subtracts to cancel the estimate: τ̂ when compensating.
#[inline]
pub(crate) fn cancelled_torque(compensate: bool, sensed: &Sensed) -> Vec3 {
    match (compensate, &sensed.estimate) {
        (true, Some(w)) => w.torque_body_nm,
        _ => Vec3::zeros(),
    }
}
