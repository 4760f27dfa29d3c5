//! The cheaper state estimator: a complementary filter. The attitude is Mahony, Hamel &
//! Pflimlin's explicit complementary filter on SO(3) (2008, "Nonlinear complementary
//! filters on the special orthogonal group", eq. 32 with a direct attitude measurement),
//! corrected towards the position sensor's attitude fixes:
//!
//!   Ṙ̂ = R̂ \[ω_m − b̂ + k_P ω_mes\]×,   ḃ = −k_I ω_mes,   ω_mes = vex(P_a(R̂ᵀ R_m)),
//!
//! each fix's correction applied over the fix interval T (R̂ ← R̂ Exp(k_P T ω_mes),
//! b̂ ← b̂ − k_I T ω_mes). Position and velocity: the IMU's specific force rotated by R̂
//! and gravity integrated, each fix pulling them by the residual e = z − p̂ with the
//! gains of a critically damped second-order observer of bandwidth ω (α = 2 ω T on the
//! position, β = ω² T on the velocity, the α–β filter's discrete form). A delayed fix is
//! compared with the estimate kept at its time (a ring of one position and attitude per
//! IMU sample of the latency) and corrects the estimate now. No covariance: no 3σ, no
//! NEES; the accelerometer's bias is not estimated (it is believed zero).
//!
//! A quadrotor's accelerometer reads mostly thrust, not gravity, so it is no tilt
//! reference here (Mahony's usual vector measurement): the filter needs the attitude fixes.

use std::collections::VecDeque;

use crate::math::{Mat3, Vec3, exp_so3, reorthonormalize, vee};
use crate::sensor::{Fix, ImuSample};
use crate::state::State;

/// The complementary filter's gains.
#[derive(Clone, Debug, PartialEq)]
pub struct ComplementaryParams {
    /// k_P, 1/s: how fast attitude fixes pull the attitude (a time constant of 1/k_P).
    pub attitude_gain_1_s: f64,
    /// k_I, 1/s²: how fast they pull the gyroscope's bias estimate.
    pub bias_gain_1_s2: f64,
    /// ω, rad/s: the position and velocity observer's bandwidth.
    pub position_bandwidth_rad_s: f64,
}

impl ComplementaryParams {
    /// k_P = 2 /s, k_I = 0.5 /s² (the attitude loop critically damped at about 1 rad/s,
    /// as in Mahony et al.'s experiments), ω = 5 rad/s (well below a 100 Hz fix rate, α =
    /// 0.1 a fix).
    pub fn defaults() -> ComplementaryParams {
        ComplementaryParams {
            attitude_gain_1_s: 2.0,
            bias_gain_1_s2: 0.5,
            position_bandwidth_rad_s: 5.0,
        }
    }
}

/// The complementary filter as it runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Complementary {
    gains: ComplementaryParams,
    p: Vec3,
    v: Vec3,
    r: Mat3,
    gyro_bias: Vec3,
    gyro: Vec3,
    imu_dt_s: f64,
    fix_dt_s: f64,
    gravity_m_s2: f64,
    /// (step, position, attitude) after each IMU sample of the latency, oldest first;
    /// never more than its capacity (set at construction).
    history: VecDeque<(u64, Vec3, Mat3)>,
    believed: State,
}

impl Complementary {
    /// A filter starting at `initial`, for IMU samples `imu_dt_s` apart, fixes `fix_dt_s`
    /// apart and `latency_steps` old over IMU samples `imu_period` steps apart, in gravity
    /// `gravity_m_s2`.
    pub fn new(
        gains: &ComplementaryParams,
        initial: &State,
        gravity_m_s2: f64,
        (imu_dt_s, fix_dt_s): (f64, f64),
        (imu_period, latency_steps): (u64, u64),
    ) -> Complementary {
        let capacity = (latency_steps / imu_period.max(1) + 2) as usize;
        let mut history = VecDeque::with_capacity(capacity);
        history.push_back((0, initial.position_m, initial.r_body_to_world));
        Complementary {
            gains: gains.clone(),
            p: initial.position_m,
            v: initial.velocity_m_s,
            r: initial.r_body_to_world,
            gyro_bias: Vec3::zeros(),
            gyro: initial.omega_body_rad_s,
            imu_dt_s,
            fix_dt_s,
            gravity_m_s2,
            history,
            believed: *initial,
        }
    }

    /// The state the controllers get.
    #[inline]
    pub fn believed(&self) -> &State {
        &self.believed
    }

    /// The estimated gyroscope bias, rad/s.
    pub fn gyro_bias_rad_s(&self) -> Vec3 {
        self.gyro_bias
    }

    /// Integrates an IMU sample that ends at `step`; whether the estimate is still finite.
    pub fn propagate(&mut self, step: u64, imu: &ImuSample) -> bool {
        let dt = self.imu_dt_s;
        let a = self.r * imu.accel_m_s2 + Vec3::new(0.0, 0.0, self.gravity_m_s2);
        self.p += self.v * dt + a * (0.5 * dt * dt);
        self.v += a * dt;
        self.r *= exp_so3(&((imu.gyro_rad_s - self.gyro_bias) * dt));
        self.gyro = imu.gyro_rad_s;
        if self.history.len() == self.history.capacity() {
            self.history.pop_front();
        }
        self.history.push_back((step, self.p, self.r));
        self.settle()
    }

    /// Corrects by a fix, its residual taken against the estimate kept at its time;
    /// whether the estimate is still finite.
    pub fn fuse(&mut self, fix: &Fix) -> bool {
        let (p_then, r_then) = self
            .history
            .iter()
            .rev()
            .find(|(step, ..)| *step <= fix.taken_step)
            .map_or((self.p, self.r), |&(_, p, r)| (p, r));
        let t = self.fix_dt_s;
        let w = self.gains.position_bandwidth_rad_s;
        let e = fix.position_m - p_then;
        self.p += e * (2.0 * w * t).min(1.0);
        self.v += e * (w * w * t);
        if let Some(r_m) = fix.attitude {
            // vex of the antisymmetric part of R̃ = R̂ᵀ R_m (`vee` takes that part).
            let w_mes = vee(&(r_then.transpose() * r_m));
            self.r = reorthonormalize(
                &(self.r * exp_so3(&(w_mes * (self.gains.attitude_gain_1_s * t)))),
            );
            self.gyro_bias -= w_mes * (self.gains.bias_gain_1_s2 * t);
        }
        self.settle()
    }

    fn settle(&mut self) -> bool {
        let finite = [self.p, self.v, self.gyro_bias]
            .iter()
            .all(|v| v.iter().all(|x| x.is_finite()))
            && self.r.iter().all(|x| x.is_finite());
        self.believed = State {
            position_m: self.p,
            velocity_m_s: self.v,
            r_body_to_world: self.r,
            omega_body_rad_s: self.gyro - self.gyro_bias,
        };
        finite
    }
}
