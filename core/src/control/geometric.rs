//! Geometric tracking controller on SE(3) (Lee, Leok & McClamroch, "Geometric tracking
//! control of a quadrotor UAV on SE(3)", CDC 2010, arXiv:1003.2005), in NED as the paper:
//!
//! A = −k_x e_x − k_v e_v − m g e3 + m ẍ_d,  f = −A · R e3,
//! b3c = −A/‖A‖, b2c = b3c × b1d/‖b3c × b1d‖, R_c = [b2c × b3c, b2c, b3c],
//! e_R = ½ (R_cᵀ R − Rᵀ R_c)^∨, e_Ω = Ω − Rᵀ R_c Ω_c,
//! M = −k_R e_R − k_Ω e_Ω + Ω × JΩ − J (S(Ω) Rᵀ R_c Ω_c − Rᵀ R_c Ω̇_c).
//!
//! Ω_c = (R_cᵀ Ṙ_c)^∨ and Ω̇_c = (R_cᵀ R̈_c − S(Ω_c)²)^∨, with Ṙ_c and R̈_c from Ȧ and Ä by
//! the chain rule through the feedback (the model's acceleration and jerk, the reference's
//! jerk and snap): the paper's assumption that they are known, met exactly.
//!
//! With `compensate_estimate`, the estimated wrench (f̂, τ̂) is cancelled: A − f̂ in the
//! position loop (then m ẍ = m ẍ_d − k_x e_x − k_v e_v + f_e − f̂) and M − τ̂.

use crate::check::{Positive3, diagonal, per_axis};
use crate::control::hierarchical::cancelled_torque;
use crate::control::{AttitudeFeedforward, ControlOutput, Sensed, SingularityKind};
use crate::math::{E3, Mat3, Vec3, hat, unit_vector_derivatives, vee};
use crate::reference::Reference;
use crate::state::State;
use crate::vehicle::Vehicle;

/// Gains of the geometric controller, diagonal, each entry > 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeometricGains {
    /// k_x, N/m.
    pub kp: Positive3,
    /// k_v, N·s/m.
    pub kv: Positive3,
    /// k_R, N·m/rad.
    pub kr: Positive3,
    /// k_Ω, N·m·s/rad.
    pub kw: Positive3,
    /// Cancel the estimator's wrench (see the module doc).
    pub compensate_estimate: bool,
}

impl GeometricGains {
    /// The report's geometric gains (k_x 100, k_v 8, k_R (20, 20, 3.5), k_Ω (5, 6.5, 2.5)).
    pub fn report() -> GeometricGains {
        GeometricGains {
            kp: diagonal(100.0),
            kv: diagonal(8.0),
            kr: per_axis(20.0, 20.0, 3.5),
            kw: per_axis(5.0, 6.5, 2.5),
            compensate_estimate: false,
        }
    }
}

/// Output of the position loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DesiredRotation {
    /// f, N.
    pub thrust_n: f64,
    /// R_c.
    pub r_c: Mat3,
    /// Ω_c, rad/s, body of R_c.
    pub omega_c_rad_s: Vec3,
    /// Ω̇_c, rad/s².
    pub omega_c_dot_rad_s2: Vec3,
    /// A singularity met.
    pub singularity: Option<SingularityKind>,
}

/// The geometric controller; it remembers the last desired b1c to fall back on when the
/// heading is undefined.
#[derive(Clone, Debug)]
pub struct GeometricController {
    /// Gains.
    pub gains: GeometricGains,
    /// How Ω_c and Ω̇_c are computed.
    pub feedforward: AttitudeFeedforward,
    last_b1c: Option<Vec3>,
}

impl GeometricController {
    /// A controller with `gains` and closed-loop feed-forward.
    pub fn new(gains: GeometricGains) -> GeometricController {
        GeometricController {
            gains,
            feedforward: AttitudeFeedforward::ClosedLoop,
            last_b1c: None,
        }
    }

    /// Thrust f, the commanded attitude R_c and its angular velocity Ω_c and acceleration
    /// Ω̇_c (closed loop, see the module doc).
    pub fn desired_rotation(
        &self,
        vehicle: &Vehicle,
        state: &State,
        r: &Reference,
        sensed: &Sensed,
    ) -> DesiredRotation {
        let m = vehicle.mass_kg;
        let g = vehicle.gravity_m_s2;
        let k = &self.gains;
        let rot = &state.r_body_to_world;
        let omega = &state.omega_body_rad_s;
        let mut singularity = None;

        let e_x = state.position_m - r.position_m;
        let e_v = state.velocity_m_s - r.velocity_m_s;
        let mut a_vec = -k.kp.component_mul(&e_x) - k.kv.component_mul(&e_v) - E3 * (m * g)
            + r.acceleration_m_s2 * m;
        if k.compensate_estimate
            && let Some(w) = &sensed.estimate
        {
            a_vec -= w.force_world_n;
        }
        let r_e3 = rot * E3;
        let thrust_n = -a_vec.dot(&r_e3);

        let (a_dot, a_ddot) = match self.feedforward {
            AttitudeFeedforward::ClosedLoop => {
                let r_e3_dot = rot * omega.cross(&E3);
                // Measured acceleration, external force included (see the hierarchical loop).
                let accel = E3 * g - r_e3 * (thrust_n / m) + sensed.external_force_n / m;
                let a_dot = -k.kp.component_mul(&e_v)
                    - k.kv.component_mul(&(accel - r.acceleration_m_s2))
                    + r.jerk_m_s3 * m;
                let thrust_dot = -a_dot.dot(&r_e3) - a_vec.dot(&r_e3_dot);
                let jerk = -r_e3 * (thrust_dot / m) - r_e3_dot * (thrust_n / m);
                let a_ddot = -k.kp.component_mul(&(accel - r.acceleration_m_s2))
                    - k.kv.component_mul(&(jerk - r.jerk_m_s3))
                    + r.snap_m_s4 * m;
                (a_dot, a_ddot)
            }
            AttitudeFeedforward::ReferenceOnly => (r.jerk_m_s3 * m, r.snap_m_s4 * m),
        };

        // b3c and its derivatives; with ‖A‖ → 0 the axis is undefined: keep the current one.
        let (b3, b3_dot, b3_ddot) =
            match unit_vector_derivatives(&-a_vec, &-a_dot, &-a_ddot, 1e-6 * m * g) {
                Some(d) => d,
                None => {
                    singularity = Some(SingularityKind::ZeroThrust);
                    (r_e3, Vec3::zeros(), Vec3::zeros())
                }
            };

        let (sp, cp) = r.yaw_rad.sin_cos();
        let (yd, ydd) = (r.yaw_rate_rad_s, r.yaw_acceleration_rad_s2);
        let b1d = Vec3::new(cp, sp, 0.0);
        let b1d_perp = Vec3::new(-sp, cp, 0.0);
        let b1d_dot = b1d_perp * yd;
        let b1d_ddot = b1d_perp * ydd - b1d * (yd * yd);

        let c = b3.cross(&b1d);
        let c_dot = b3_dot.cross(&b1d) + b3.cross(&b1d_dot);
        let c_ddot = b3_ddot.cross(&b1d) + b3_dot.cross(&b1d_dot) * 2.0 + b3.cross(&b1d_ddot);
        let (b2, b2_dot, b2_ddot) = match unit_vector_derivatives(&c, &c_dot, &c_ddot, 1e-6) {
            Some(d) => d,
            None => {
                // b1d is along the thrust axis: keep the previous heading, projected.
                singularity.get_or_insert(SingularityKind::HeadingUndefined);
                let b1_prev = self.last_b1c.unwrap_or(rot.column(0).into());
                let b2 = b3.cross(&b1_prev);
                let b2 = if b2.norm() > 1e-9 {
                    b2.normalize()
                } else {
                    rot.column(1).into()
                };
                (b2, Vec3::zeros(), Vec3::zeros())
            }
        };
        let b1 = b2.cross(&b3);
        let b1_dot = b2_dot.cross(&b3) + b2.cross(&b3_dot);
        let b1_ddot = b2_ddot.cross(&b3) + b2_dot.cross(&b3_dot) * 2.0 + b2.cross(&b3_ddot);

        let rc = Mat3::from_columns(&[b1, b2, b3]);
        let rc_dot = Mat3::from_columns(&[b1_dot, b2_dot, b3_dot]);
        let rc_ddot = Mat3::from_columns(&[b1_ddot, b2_ddot, b3_ddot]);
        let omega_c = vee(&(rc.transpose() * rc_dot));
        let hat_wc = hat(&omega_c);
        let omega_c_dot = vee(&(rc.transpose() * rc_ddot - hat_wc * hat_wc));
        DesiredRotation {
            thrust_n,
            r_c: rc,
            omega_c_rad_s: omega_c,
            omega_c_dot_rad_s2: omega_c_dot,
            singularity,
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
        let rot = &state.r_body_to_world;
        let omega = &state.omega_body_rad_s;
        let d = self.desired_rotation(vehicle, state, r, sensed);
        self.last_b1c = Some(d.r_c.column(0).into());
        let (rc, omega_c, omega_c_dot) = (d.r_c, d.omega_c_rad_s, d.omega_c_dot_rad_s2);
        let thrust_n = d.thrust_n;
        let singularity = d.singularity;
        let e_r = vee(&(rc.transpose() * rot - rot.transpose() * rc)) * 0.5;
        let rt_rc = rot.transpose() * rc;
        let e_w = omega - rt_rc * omega_c;
        let j = &vehicle.inertia_kg_m2;
        let torque = -k.kr.component_mul(&e_r) - k.kw.component_mul(&e_w)
            + omega.cross(&(j * omega))
            - j * (hat(omega) * rt_rc * omega_c - rt_rc * omega_c_dot)
            - cancelled_torque(k.compensate_estimate, sensed);
        ControlOutput {
            thrust_n,
            torque_body_nm: torque,
            attitude_error: e_r,
            rate_error: e_w,
            singularity,
        }
    }
}
