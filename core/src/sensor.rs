//! Sensors between the plant and the state estimator: an IMU (gyroscope and
//! accelerometer) and a position sensor (motion capture or GNSS-like, optionally with
//! attitude), each at its own rate, each drawing from its own seeded stream.
//!
//! IMU noise model (Kalibr's "IMU Noise Model"; Furgale, Rehder & Siegwart 2013; the same
//! discretisation as RotorPy's `Imu`): per axis, at the sensor's interval Δt,
//!
//!   ω_m = ω + b_g + σ_g/√Δt · n,   f_m = f + b_a + σ_a/√Δt · n,
//!   b ← b + σ_b √Δt · n (after each sample),   n ~ N(0, 1),
//!
//! with σ the white-noise density (rad/s/√Hz, m/s²/√Hz) and σ_b the bias random walk
//! (rad/s²/√Hz, m/s³/√Hz). The accelerometer measures the specific force in the body frame,
//! f = Rᵀ (a − g e3) (NED: at rest it reads −g e3, "up"), with every force but gravity in a
//! (thrust, drag, disturbances). The Allan deviation of the white noise is σ/√τ, of the
//! bias walk σ_b √(τ/3) (IEEE Std 952-1997, annex C).
//!
//! The position sensor measures p + σ_p n (world NED) and, when it has an attitude noise,
//! R Exp(σ_θ n) (a rotation vector in the body frame), each axis independent; a fix is
//! lost with a probability per sample and delivered a fixed latency after it is taken.
//!
//! A sensor's rate becomes a whole number of steps (the nearest, at least one): its
//! [`period_steps`]. Streams: each sensor's draws come from the scenario's seed mixed with
//! a constant of its own, so adding a sensor changes no other sensor's noise (nor the
//! turbulence's or the escape's).

use std::collections::VecDeque;

use crate::check::{Checker, Invalid, Rule, positive};
use crate::disturbance::Normal;
use crate::field::SensorField;
use crate::math::{Mat3, Vec3, exp_so3};
use crate::rng::SplitMix64;
use crate::state::State;

/// Stream constants: a sensor's draws are seeded with `seed ^ STREAM` (the turbulence's is
/// another constant, the escape's the seed itself).
const IMU_STREAM: u64 = 0x1A2B_3C4D_5E6F_7081;
const POSITION_STREAM: u64 = 0x5EC0_0DD5_0B5E_55ED;
/// The dropout draws: the position sensor's own second stream, so that the noise drawn at
/// each fix does not depend on the dropout probability.
const DROPOUT_STREAM: u64 = 0x0D40_9D40_9D40_9D41;

/// The longest latency a position sensor may have, s: motion capture is a few ms and GNSS
/// a few hundred; the estimator re-propagates the whole latency at each fix and keeps a
/// state per IMU sample of it (1 s at 1 kHz: 1 000 states, ~2 MB).
pub const MAX_LATENCY_S: f64 = 1.0;

/// The IMU as a scenario declares it.
#[derive(Clone, Debug, PartialEq)]
pub struct ImuParams {
    /// Samples per second (at most one per step; the nearest whole number of steps).
    pub rate_hz: f64,
    /// Gyroscope white-noise density σ_g, rad/s/√Hz.
    pub gyro_noise_density_rad_s_sqrt_hz: f64,
    /// Gyroscope bias random walk σ_bg, rad/s²/√Hz.
    pub gyro_bias_walk_rad_s2_sqrt_hz: f64,
    /// Gyroscope bias at the start, rad/s (body FRD).
    pub gyro_bias_rad_s: Vec3,
    /// Accelerometer white-noise density σ_a, m/s²/√Hz.
    pub accel_noise_density_m_s2_sqrt_hz: f64,
    /// Accelerometer bias random walk σ_ba, m/s³/√Hz.
    pub accel_bias_walk_m_s3_sqrt_hz: f64,
    /// Accelerometer bias at the start, m/s² (body FRD).
    pub accel_bias_m_s2: Vec3,
}

impl ImuParams {
    /// The ADIS16448 of Kalibr's example IMU configuration (the EuRoC datasets'
    /// sensor; Kalibr wiki, "IMU Noise Model"): σ_g 1.6968e-4 rad/s/√Hz, σ_bg 1.9393e-5
    /// rad/s²/√Hz, σ_a 2.0e-3 m/s²/√Hz, σ_ba 3.0e-3 m/s³/√Hz, no bias at the start,
    /// sampled at `rate_hz`.
    pub fn adis16448(rate_hz: f64) -> ImuParams {
        ImuParams {
            rate_hz,
            gyro_noise_density_rad_s_sqrt_hz: 1.6968e-4,
            gyro_bias_walk_rad_s2_sqrt_hz: 1.9393e-5,
            gyro_bias_rad_s: Vec3::zeros(),
            accel_noise_density_m_s2_sqrt_hz: 2.0e-3,
            accel_bias_walk_m_s3_sqrt_hz: 3.0e-3,
            accel_bias_m_s2: Vec3::zeros(),
        }
    }

    /// The default rate, Hz: 500, or one sample a step when the step is longer.
    pub fn default_rate_hz(dt_s: f64) -> f64 {
        500.0_f64.min(1.0 / dt_s)
    }
}

impl PositionSensorParams {
    /// A motion-capture system: 100 Hz, 5 mm per axis, no attitude, no latency, no
    /// dropouts (marker systems resolve well under a millimetre in a lab; 5 mm leaves room
    /// for the marker's offset and vibration).
    pub fn motion_capture() -> PositionSensorParams {
        PositionSensorParams {
            rate_hz: 100.0,
            noise_m: 0.005,
            attitude_noise_rad: None,
            latency_s: 0.0,
            dropout_probability: 0.0,
        }
    }
}

/// The position sensor as a scenario declares it.
#[derive(Clone, Debug, PartialEq)]
pub struct PositionSensorParams {
    /// Fixes per second (at most one per step; the nearest whole number of steps).
    pub rate_hz: f64,
    /// Standard deviation of each position axis, m.
    pub noise_m: f64,
    /// Standard deviation of each axis of the attitude's rotation vector, rad; `None`: the
    /// sensor measures no attitude.
    pub attitude_noise_rad: Option<f64>,
    /// From taking a fix to delivering it, s (a whole number of steps).
    pub latency_s: f64,
    /// Probability that a fix is lost, in [0, 1).
    pub dropout_probability: f64,
}

/// Every sensor of a scenario; none is perfect sensing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SensorParams {
    /// The IMU, if any.
    pub imu: Option<ImuParams>,
    /// The position sensor, if any.
    pub position: Option<PositionSensorParams>,
}

impl SensorParams {
    /// True without any sensor.
    pub fn is_empty(&self) -> bool {
        self.imu.is_none() && self.position.is_none()
    }

    /// Every rule the sensors break: rates positive and at most one sample a step, noise
    /// non-negative, a latency a whole number of steps below the run (and at most
    /// [`MAX_LATENCY_S`]), a dropout probability in [0, 1).
    pub fn problems(&self, dt_s: f64, duration_s: f64) -> Vec<Invalid<SensorField>> {
        use SensorField as F;
        let mut c = Checker::new();
        let dt = dt_s;
        let rate = |c: &mut Checker<F>, f: F, hz: f64| {
            if let Ok(hz) = positive(hz) {
                if dt.is_finite() && dt > 0.0 && hz * dt > 1.0 + 1e-9 {
                    c.push(f, Rule::RateAboveStep);
                }
            } else {
                c.positive(f, hz);
            }
        };
        if let Some(i) = &self.imu {
            rate(&mut c, F::ImuRate, i.rate_hz);
            c.non_negative(F::GyroNoise, i.gyro_noise_density_rad_s_sqrt_hz);
            c.non_negative(F::GyroWalk, i.gyro_bias_walk_rad_s2_sqrt_hz);
            c.vec_finite(F::GyroBias, &i.gyro_bias_rad_s);
            c.non_negative(F::AccelNoise, i.accel_noise_density_m_s2_sqrt_hz);
            c.non_negative(F::AccelWalk, i.accel_bias_walk_m_s3_sqrt_hz);
            c.vec_finite(F::AccelBias, &i.accel_bias_m_s2);
        }
        if let Some(p) = &self.position {
            rate(&mut c, F::PositionRate, p.rate_hz);
            c.non_negative(F::PositionNoise, p.noise_m);
            if let Some(s) = p.attitude_noise_rad {
                c.non_negative(F::AttitudeNoise, s);
            }
            let l = p.latency_s;
            if c.within(F::Latency, l, (0.0, MAX_LATENCY_S), "s") {
                let steps = l / dt;
                if l >= duration_s {
                    c.push(F::Latency, Rule::LatencyBeyondRun);
                } else if dt > 0.0 && (steps - steps.round()).abs() > 1e-6 * steps.max(1.0) {
                    c.push(F::Latency, Rule::NotMultipleOfStep);
                }
            }
            let d = p.dropout_probability;
            if !(d.is_finite() && (0.0..1.0).contains(&d)) {
                c.push(F::Dropout, Rule::NotProbability);
            }
        }
        c.problems
    }
}

/// A rate as a whole number of steps of `dt_s`: the nearest, at least one.
pub fn period_steps(rate_hz: f64, dt_s: f64) -> u64 {
    ((1.0 / (rate_hz * dt_s)).round() as u64).max(1)
}

/// A latency as a whole number of steps of `dt_s` (the nearest).
pub fn latency_steps(latency_s: f64, dt_s: f64) -> u64 {
    (latency_s / dt_s).round() as u64
}

/// The specific force an accelerometer at the centre of mass reads, body FRD, m/s²:
/// f = Rᵀ (a − g e3), with a the acceleration in the world frame (NED: gravity is +g e3, so
/// at rest it reads −g on body z, "up").
#[inline]
pub fn specific_force_body(
    r_body_to_world: &Mat3,
    acceleration_world_m_s2: &Vec3,
    gravity_m_s2: f64,
) -> Vec3 {
    r_body_to_world.transpose() * (acceleration_world_m_s2 - Vec3::new(0.0, 0.0, gravity_m_s2))
}

/// One IMU sample (body FRD).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuSample {
    /// Measured angular velocity ω_m, rad/s.
    pub gyro_rad_s: Vec3,
    /// Measured specific force f_m, m/s².
    pub accel_m_s2: Vec3,
}

/// The IMU as it runs: its biases now and its noise stream.
#[derive(Clone, Debug, PartialEq)]
pub struct Imu {
    /// Steps between samples.
    pub period_steps: u64,
    /// The sample interval, s.
    pub interval_s: f64,
    gyro_sigma: f64,
    accel_sigma: f64,
    gyro_walk: f64,
    accel_walk: f64,
    gyro_bias_rad_s: Vec3,
    accel_bias_m_s2: Vec3,
    noise: Normal,
}

impl Imu {
    /// The IMU of `p` for steps of `dt_s`, seeded from the scenario's `seed`.
    pub fn new(p: &ImuParams, dt_s: f64, seed: u64) -> Imu {
        let period = period_steps(p.rate_hz, dt_s);
        let interval = period as f64 * dt_s;
        Imu {
            period_steps: period,
            interval_s: interval,
            gyro_sigma: p.gyro_noise_density_rad_s_sqrt_hz / interval.sqrt(),
            accel_sigma: p.accel_noise_density_m_s2_sqrt_hz / interval.sqrt(),
            gyro_walk: p.gyro_bias_walk_rad_s2_sqrt_hz * interval.sqrt(),
            accel_walk: p.accel_bias_walk_m_s3_sqrt_hz * interval.sqrt(),
            gyro_bias_rad_s: p.gyro_bias_rad_s,
            accel_bias_m_s2: p.accel_bias_m_s2,
            noise: Normal::new(seed ^ IMU_STREAM),
        }
    }

    /// Measures the true body rates and specific force (body FRD); the biases then walk.
    pub fn measure(
        &mut self,
        omega_body_rad_s: &Vec3,
        specific_force_body_m_s2: &Vec3,
    ) -> ImuSample {
        // Twelve draws in pairs, in the order one at a time would give them.
        let mut n = [0.0; 12];
        for k in 0..6 {
            (n[2 * k], n[2 * k + 1]) = self.noise.draw_pair();
        }
        let v = |i: usize| Vec3::new(n[i], n[i + 1], n[i + 2]);
        let gyro = omega_body_rad_s + self.gyro_bias_rad_s + v(0) * self.gyro_sigma;
        let accel = specific_force_body_m_s2 + self.accel_bias_m_s2 + v(3) * self.accel_sigma;
        self.gyro_bias_rad_s += v(6) * self.gyro_walk;
        self.accel_bias_m_s2 += v(9) * self.accel_walk;
        ImuSample {
            gyro_rad_s: gyro,
            accel_m_s2: accel,
        }
    }

    /// The gyroscope's bias now, rad/s (the truth an estimate is compared with).
    pub fn gyro_bias_rad_s(&self) -> Vec3 {
        self.gyro_bias_rad_s
    }

    /// The accelerometer's bias now, m/s².
    pub fn accel_bias_m_s2(&self) -> Vec3 {
        self.accel_bias_m_s2
    }
}

/// One position fix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Fix {
    /// The step at which it was taken.
    pub taken_step: u64,
    /// Measured position, m (world NED).
    pub position_m: Vec3,
    /// Measured attitude (body → world), when the sensor measures one.
    pub attitude: Option<Mat3>,
}

/// The position sensor as it runs: its streams and the fixes taken but not yet delivered.
#[derive(Clone, Debug, PartialEq)]
pub struct PositionSensor {
    /// Steps between fixes.
    pub period_steps: u64,
    /// Steps from taking a fix to delivering it.
    pub latency_steps: u64,
    noise_m: f64,
    attitude_noise_rad: Option<f64>,
    dropout_probability: f64,
    noise: Normal,
    dropouts: SplitMix64,
    /// Taken, in time order; never more than its capacity (set at construction).
    pending: VecDeque<Fix>,
    /// Fixes lost so far.
    pub dropped: u64,
}

impl PositionSensor {
    /// The sensor of `p` for steps of `dt_s`, seeded from the scenario's `seed`.
    pub fn new(p: &PositionSensorParams, dt_s: f64, seed: u64) -> PositionSensor {
        let period = period_steps(p.rate_hz, dt_s);
        let latency = latency_steps(p.latency_s, dt_s);
        PositionSensor {
            period_steps: period,
            latency_steps: latency,
            noise_m: p.noise_m,
            attitude_noise_rad: p.attitude_noise_rad,
            dropout_probability: p.dropout_probability,
            noise: Normal::new(seed ^ POSITION_STREAM),
            dropouts: SplitMix64::new(seed ^ DROPOUT_STREAM),
            // At most one fix per period is in flight for each period of the latency.
            pending: VecDeque::with_capacity((latency / period + 1) as usize),
            dropped: 0,
        }
    }

    /// Takes a fix of `state` at `step` when one is due; the noise is drawn whether or
    /// not the fix is then lost.
    pub fn take(&mut self, step: u64, state: &State) {
        if !step.is_multiple_of(self.period_steps) {
            return;
        }
        let n = Vec3::new(self.noise.draw(), self.noise.draw(), self.noise.draw());
        let position_m = state.position_m + n * self.noise_m;
        let attitude = self.attitude_noise_rad.map(|s| {
            let n = Vec3::new(self.noise.draw(), self.noise.draw(), self.noise.draw());
            state.r_body_to_world * exp_so3(&(n * s))
        });
        if self.dropouts.next_f64() < self.dropout_probability {
            self.dropped += 1;
            return;
        }
        if self.pending.len() < self.pending.capacity() {
            self.pending.push_back(Fix {
                taken_step: step,
                position_m,
                attitude,
            });
        }
    }

    /// The fix due for delivery at `step`, if any.
    pub fn deliver(&mut self, step: u64) -> Option<Fix> {
        match self.pending.front() {
            Some(f) if f.taken_step + self.latency_steps <= step => self.pending.pop_front(),
            _ => None,
        }
    }
}
