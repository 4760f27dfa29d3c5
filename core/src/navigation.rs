//! The state estimator the controllers run on when the vehicle has sensors: an
//! error-state Kalman filter on SO(3) (Solà 2017, "Quaternion kinematics for the
//! error-state Kalman filter", §5–7, with a rotation matrix for the quaternion and the
//! local error R = R̂ Exp(δθ)).
//!
//! Nominal state x = (p, v, R, a_b, ω_b) (world NED, body FRD biases), propagated by each
//! IMU sample (a_m, ω_m) over its interval Δt (§5.4.1, with g = g e3 in NED):
//!
//!   p ← p + v Δt + ½ (R (a_m − a_b) + g) Δt²,  v ← v + (R (a_m − a_b) + g) Δt,
//!   R ← R Exp((ω_m − ω_b) Δt),  a_b, ω_b unchanged;
//!
//! error state δx = (δp, δv, δθ, δa_b, δω_b) ∈ ℝ¹⁵ with P ← F P Fᵀ + Q (§5.4.3, eq. 269–270):
//! F has the blocks ∂δp'/∂δv = I Δt, ∂δv'/∂δθ = −R \[a_m − a_b\]× Δt, ∂δv'/∂δa_b = −R Δt,
//! ∂δθ'/∂δθ = Exp((ω_m − ω_b) Δt)ᵀ, ∂δθ'/∂δω_b = −I Δt; Q = diag(0, σ_a² Δt, σ_g² Δt,
//! σ_ba² Δt, σ_bg² Δt) from the IMU's densities (σ² Δt = the per-sample variance σ²/Δt
//! times Δt², as Solà's V_i, Θ_i). F P Fᵀ is formed block by block: F is sparse, and the
//! dense 15×15 product would be most of a step's cost.
//!
//! A fix (position, and attitude when the sensor has one) updates by §6: residuals
//! z − p̂ and Log(R̂ᵀ R_m), H selecting δp (and δθ), K = P Hᵀ (H P Hᵀ + V)⁻¹, P ← P − K S Kᵀ
//! for P, injection of δx into the nominal state and the reset P ← G P Gᵀ with
//! G = diag(I, I, I − ½\[δθ\]×, I, I) (§6.3). A fix taken `latency` steps ago is applied to
//! the state kept at its time, and the IMU samples since are propagated again
//! (a fixed ring of one state per IMU sample of the latency, built once).
//!
//! With the sensors' noise zero the filter's measurement noise is floored
//! ([`MIN_POSITION_SIGMA_M`], [`MIN_ATTITUDE_SIGMA_RAD`]) so that the innovation's
//! covariance stays invertible; a filter whose state or covariance stops being finite,
//! or whose innovation covariance is not positive definite, has diverged (the run ends
//! `diverged`, the event naming the filter).

use crate::check::{Checker, Invalid, Rule, positive};
use crate::complementary::{Complementary, ComplementaryParams};
use crate::field::StateEstimatorField;
use crate::math::{
    Mat, Mat3, Vec3, exp_so3, hat, log_so3, reorthonormalize, rotation_angle_between,
};
use crate::sensor::{Fix, ImuParams, ImuSample, PositionSensorParams, SensorParams};
use crate::state::State;

/// A 15-vector (the error state).
type Vec15 = nalgebra::SVector<f64, 15>;
/// The error state's covariance as one matrix (for the updates).
type Mat15 = Mat<15, 15>;
/// The error state's covariance by 3×3 blocks ([row][column], in the error state's order):
/// how it is kept, so that the propagation reads and writes blocks without gathering
/// them (gathered from a 15×15 matrix, the propagation took ~3 200 instructions, measured
/// with callgrind).
type Blocks = [[Mat3; 5]; 5];

fn to_matrix(b: &Blocks) -> Mat15 {
    let mut m = Mat15::zeros();
    for (i, row) in b.iter().enumerate() {
        for (j, x) in row.iter().enumerate() {
            m.fixed_view_mut::<3, 3>(3 * i, 3 * j).copy_from(x);
        }
    }
    m
}

fn to_blocks(m: &Mat15) -> Blocks {
    std::array::from_fn(|i| {
        std::array::from_fn(|j| m.fixed_view::<3, 3>(3 * i, 3 * j).into_owned())
    })
}

/// The smallest position noise the filter assumes, m: below it (a perfect sensor) the
/// innovation covariance of a converged filter would be singular.
pub const MIN_POSITION_SIGMA_M: f64 = 1e-6;
/// The smallest attitude noise the filter assumes, rad (see [`MIN_POSITION_SIGMA_M`]).
pub const MIN_ATTITUDE_SIGMA_RAD: f64 = 1e-6;

/// The covariance's default propagation rate, Hz: PX4's EKF2 predicts its covariance at
/// 100–250 Hz from a faster IMU; at 250 Hz the covariance's discretisation error (second
/// order in its 4 ms interval) is far below the process noise of any IMU here, and the
/// filter costs a quarter of a propagation per IMU sample at 1 kHz (BENCHMARKS.md).
pub const DEFAULT_PREDICTION_RATE_HZ: f64 = 250.0;

/// The error-state filter's tuning: its prior at the start (the state itself starts at
/// the true initial state: the vehicle is placed where the scenario says) and a scale on
/// the sensors' declared noise.
#[derive(Clone, Debug, PartialEq)]
pub struct EskfParams {
    /// σ of each position axis at the start, m.
    pub initial_position_sigma_m: f64,
    /// σ of each velocity axis at the start, m/s.
    pub initial_velocity_sigma_m_s: f64,
    /// σ of each attitude axis at the start, rad.
    pub initial_attitude_sigma_rad: f64,
    /// σ of each accelerometer bias axis at the start, m/s².
    pub initial_accel_bias_sigma_m_s2: f64,
    /// σ of each gyroscope bias axis at the start, rad/s.
    pub initial_gyro_bias_sigma_rad_s: f64,
    /// The filter's noise is the sensors' declared noise times this (σ, not σ²): 1 is a
    /// filter tuned to the truth, above 1 a cautious one.
    pub noise_scale: f64,
    /// How often the covariance is propagated, Hz (at most the IMU's rate; the nearest
    /// whole number of IMU samples, and also at each fix's time). The nominal state takes
    /// every IMU sample whatever this is (their increments are summed, exactly, between
    /// two propagations).
    pub prediction_rate_hz: f64,
}

impl EskfParams {
    /// The defaults for `imu` and `position`: the position sensor's own noise for the
    /// position, 0.01 m/s and 0.01 rad for a vehicle placed at rest, and for each bias the
    /// declared constant bias's largest axis (what a datasheet's turn-on bias is), at
    /// least 0.1 m/s² and 0.01 rad/s; the covariance propagated at
    /// [`DEFAULT_PREDICTION_RATE_HZ`] (or the IMU's rate when it is slower).
    pub fn defaults(imu: &ImuParams, position: &PositionSensorParams) -> EskfParams {
        EskfParams {
            initial_position_sigma_m: position.noise_m.max(MIN_POSITION_SIGMA_M),
            initial_velocity_sigma_m_s: 0.01,
            initial_attitude_sigma_rad: 0.01,
            initial_accel_bias_sigma_m_s2: imu.accel_bias_m_s2.amax().max(0.1),
            initial_gyro_bias_sigma_rad_s: imu.gyro_bias_rad_s.amax().max(0.01),
            noise_scale: 1.0,
            prediction_rate_hz: DEFAULT_PREDICTION_RATE_HZ.min(imu.rate_hz),
        }
    }
}

/// Which estimator gives the controllers their state.
#[derive(Clone, Debug, PartialEq)]
pub enum StateEstimatorParams {
    /// The error-state Kalman filter (needs an IMU and a position sensor).
    Eskf(EskfParams),
    /// The complementary filter (needs an IMU and a position sensor with attitude).
    Complementary(ComplementaryParams),
}

impl StateEstimatorParams {
    /// Every rule the state estimator breaks: its prior's σ and the noise scale positive,
    /// its prediction rate positive and at most the IMU's, and the sensors it fuses
    /// present.
    pub fn problems(&self, sensors: &SensorParams) -> Vec<Invalid<StateEstimatorField>> {
        use StateEstimatorField as F;
        let mut c = Checker::new();
        let e = match self {
            StateEstimatorParams::Complementary(g) => {
                let attitude = sensors
                    .position
                    .as_ref()
                    .is_some_and(|p| p.attitude_noise_rad.is_some());
                if sensors.imu.is_none() || !attitude {
                    c.push(F::Kind, Rule::NeedsAttitudeFixes);
                }
                c.positive(F::AttitudeGain, g.attitude_gain_1_s);
                c.non_negative(F::BiasGain, g.bias_gain_1_s2);
                c.positive(F::PositionBandwidth, g.position_bandwidth_rad_s);
                return c.problems;
            }
            StateEstimatorParams::Eskf(e) => e,
        };
        if sensors.imu.is_none() || sensors.position.is_none() {
            c.push(F::Kind, Rule::NeedsSensors);
        }
        c.positive(F::InitialPosition, e.initial_position_sigma_m);
        c.positive(F::InitialVelocity, e.initial_velocity_sigma_m_s);
        c.positive(F::InitialAttitude, e.initial_attitude_sigma_rad);
        c.positive(F::InitialAccelBias, e.initial_accel_bias_sigma_m_s2);
        c.positive(F::InitialGyroBias, e.initial_gyro_bias_sigma_rad_s);
        c.positive(F::NoiseScale, e.noise_scale);
        match (positive(e.prediction_rate_hz), &sensors.imu) {
            (Err(rule), _) => c.push(F::PredictionRate, rule),
            (Ok(hz), Some(imu)) if hz > imu.rate_hz => {
                c.push(F::PredictionRate, Rule::AboveImuRate)
            }
            _ => {}
        }
        c.problems
    }
}

/// A state estimator as it runs.
#[derive(Clone, Debug, PartialEq)]
pub enum StateEstimator {
    /// The error-state Kalman filter.
    Eskf(Eskf),
    /// The complementary filter.
    Complementary(Complementary),
}

impl StateEstimator {
    /// The state the controllers get.
    #[inline]
    pub fn believed(&self) -> &State {
        match self {
            StateEstimator::Eskf(f) => f.believed(),
            StateEstimator::Complementary(f) => f.believed(),
        }
    }

    /// Takes an IMU sample that ends at `step`.
    #[inline]
    pub fn propagate(&mut self, step: u64, imu: &ImuSample) -> Result<(), FilterFault> {
        match self {
            StateEstimator::Eskf(f) => f.propagate(step, imu),
            StateEstimator::Complementary(f) => f
                .propagate(step, imu)
                .then_some(())
                .ok_or(FilterFault::ComplementaryNonFinite),
        }
    }

    /// Fuses a fix.
    pub fn fuse(&mut self, fix: &Fix) -> Result<(), FilterFault> {
        match self {
            StateEstimator::Eskf(f) => f.fuse(fix),
            StateEstimator::Complementary(f) => f
                .fuse(fix)
                .then_some(())
                .ok_or(FilterFault::ComplementaryNonFinite),
        }
    }

    /// The norms of the estimate's position, velocity and attitude errors against `truth`.
    #[inline]
    pub fn error_norms(&self, truth: &State) -> [f64; 3] {
        let x = self.believed();
        [
            (x.position_m - truth.position_m).norm(),
            (x.velocity_m_s - truth.velocity_m_s).norm(),
            rotation_angle_between(&truth.r_body_to_world, &x.r_body_to_world),
        ]
    }

    /// The NEES against `truth`, for a filter that keeps a covariance.
    pub fn nees(&self, truth: &State) -> Option<f64> {
        match self {
            StateEstimator::Eskf(f) => Some(f.nees(truth)),
            StateEstimator::Complementary(_) => None,
        }
    }

    /// The estimate against `truth` (the IMU's true `biases`: accelerometer, gyroscope).
    pub fn assess(&self, truth: &State, biases: (Vec3, Vec3)) -> Assessment {
        match self {
            StateEstimator::Eskf(f) => f.assess(truth, biases),
            StateEstimator::Complementary(f) => {
                let x = f.believed();
                let error = errors_of(x, truth);
                Assessment {
                    position_m: x.position_m,
                    velocity_m_s: x.velocity_m_s,
                    r_body_to_world: x.r_body_to_world,
                    accel_bias_m_s2: Vec3::zeros(),
                    gyro_bias_rad_s: f.gyro_bias_rad_s(),
                    position_error_m: error[0],
                    velocity_error_m_s: error[1],
                    attitude_error_rad: error[2],
                    accel_bias_error_m_s2: -biases.0,
                    gyro_bias_error_rad_s: f.gyro_bias_rad_s() - biases.1,
                    bounds: None,
                }
            }
        }
    }
}

/// p̂ − p, v̂ − v and Log(Rᵀ R̂) of the estimate `x` against `truth`.
fn errors_of(x: &State, truth: &State) -> [Vec3; 3] {
    [
        x.position_m - truth.position_m,
        x.velocity_m_s - truth.velocity_m_s,
        log_so3(&(truth.r_body_to_world.transpose() * x.r_body_to_world)),
    ]
}

/// Why a filter stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FilterFault {
    /// Its state or covariance is no longer finite.
    NonFinite,
    /// An innovation covariance that is not positive definite.
    CovarianceNotPositive,
    /// The complementary filter's state is no longer finite.
    ComplementaryNonFinite,
}

impl FilterFault {
    /// The reason named in the run's `diverged` event.
    pub fn reason(self) -> &'static str {
        match self {
            FilterFault::NonFinite => "state_estimator_eskf_non_finite",
            FilterFault::CovarianceNotPositive => "state_estimator_eskf_covariance_not_positive",
            FilterFault::ComplementaryNonFinite => "state_estimator_complementary_non_finite",
        }
    }
}

/// The nominal state.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Nominal {
    p: Vec3,
    v: Vec3,
    r: Mat3,
    accel_bias: Vec3,
    gyro_bias: Vec3,
}

/// A nominal state and its error covariance.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Belief {
    x: Nominal,
    p: Blocks,
}

/// The IMU samples since a propagation, summed in the body frame at its start (Forster et
/// al. 2017's preintegration, biases held at the estimate's): the rotation ΔR, the velocity
/// and position increments Δv, Δp, over `t_s`. Applied to a nominal state they give what
/// one Euler propagation per sample gives (`apply`), so the nominal state takes every
/// sample however seldom the covariance is propagated.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Interval {
    dr: Mat3,
    dv: Vec3,
    dp: Vec3,
    t_s: f64,
}

impl Interval {
    const EMPTY: Interval = Interval {
        dr: Mat3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        dv: Vec3::new(0.0, 0.0, 0.0),
        dp: Vec3::new(0.0, 0.0, 0.0),
        t_s: 0.0,
    };

    /// Adds one sample of specific force `a` and rate `w` (bias-corrected, body) over `dt`.
    #[inline]
    fn add(&mut self, a: &Vec3, w: &Vec3, dt: f64) {
        let a_start = self.dr * a;
        self.dp += self.dv * dt + a_start * (0.5 * dt * dt);
        self.dv += a_start * dt;
        self.dr *= exp_so3(&(w * dt));
        self.t_s += dt;
    }

    /// The nominal state `x` moved over the interval in gravity `g` (NED, +z).
    #[inline]
    fn apply(&self, x: &mut Nominal, g: f64) {
        let t = self.t_s;
        let gravity = Vec3::new(0.0, 0.0, g);
        x.p += x.v * t + gravity * (0.5 * t * t) + x.r * self.dp;
        x.v += gravity * t + x.r * self.dv;
        x.r *= self.dr;
    }
}

/// One propagation kept for re-propagation: the step it ends at, the interval that
/// propagated into it, and the belief after it.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Entry {
    step: u64,
    interval: Interval,
    belief: Belief,
}

/// The filter's process and measurement noise.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Noise {
    /// Process noise per second (σ² of each density): velocity, attitude, accelerometer
    /// bias, gyroscope bias; an interval of T adds q T.
    q: [f64; 4],
    position_var: f64,
    attitude_var: Option<f64>,
}

/// The error-state Kalman filter as it runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Eskf {
    /// A ring of the last [`Entry`]s, oldest at `head`; the newest is the belief now.
    ring: Vec<Entry>,
    head: usize,
    len: usize,
    /// The IMU's sample interval, s.
    imu_dt_s: f64,
    /// The samples since the newest entry.
    pending: Interval,
    /// The covariance is propagated at steps that are multiples of this …
    predict_steps: u64,
    /// … and of this (the position sensor's period: a fix finds a kept belief at its
    /// own step).
    fix_steps: u64,
    gravity_m_s2: f64,
    noise: Noise,
    /// The newest gyroscope sample, rad/s: the controllers' body rates are it less the
    /// estimated bias.
    gyro_rad_s: Vec3,
    /// The state the controllers get, rebuilt after every change of the belief.
    believed: State,
}

impl Eskf {
    /// A filter starting at `initial` with `tuning`, for an IMU sampled every
    /// `imu_period` steps of `dt_s` and fixes taken every `fix_period` steps and
    /// `latency_steps` old when delivered, in a world of gravity `gravity_m_s2` (the
    /// controller's model's).
    #[allow(
        clippy::too_many_arguments,
        reason = "the filter's every input, each used once at construction"
    )]
    pub fn new(
        tuning: &EskfParams,
        imu: &ImuParams,
        position: &PositionSensorParams,
        initial: &State,
        gravity_m_s2: f64,
        dt_s: f64,
        (imu_period, fix_period, latency_steps): (u64, u64, u64),
    ) -> Eskf {
        let imu_dt = imu_period as f64 * dt_s;
        let s2 = tuning.noise_scale * tuning.noise_scale;
        let noise = Noise {
            q: [
                s2 * imu.accel_noise_density_m_s2_sqrt_hz.powi(2),
                s2 * imu.gyro_noise_density_rad_s_sqrt_hz.powi(2),
                s2 * imu.accel_bias_walk_m_s3_sqrt_hz.powi(2),
                s2 * imu.gyro_bias_walk_rad_s2_sqrt_hz.powi(2),
            ],
            position_var: (tuning.noise_scale * position.noise_m)
                .max(MIN_POSITION_SIGMA_M)
                .powi(2),
            attitude_var: position
                .attitude_noise_rad
                .map(|s| (tuning.noise_scale * s).max(MIN_ATTITUDE_SIGMA_RAD).powi(2)),
        };
        let mut p: Blocks = [[Mat3::zeros(); 5]; 5];
        for (block, sigma) in [
            tuning.initial_position_sigma_m,
            tuning.initial_velocity_sigma_m_s,
            tuning.initial_attitude_sigma_rad,
            tuning.initial_accel_bias_sigma_m_s2,
            tuning.initial_gyro_bias_sigma_rad_s,
        ]
        .into_iter()
        .enumerate()
        {
            p[block][block] = Mat3::identity() * (sigma * sigma);
        }
        let belief = Belief {
            x: Nominal {
                p: initial.position_m,
                v: initial.velocity_m_s,
                r: initial.r_body_to_world,
                accel_bias: Vec3::zeros(),
                gyro_bias: Vec3::zeros(),
            },
            p,
        };
        let every = ((imu.rate_hz / tuning.prediction_rate_hz).round() as u64).max(1);
        let predict_steps = every * imu_period;
        // One entry for now and one per propagation a delayed fix may reach back over (one
        // entry without latency: the belief is then propagated in place, not copied).
        let capacity =
            (latency_steps / predict_steps + latency_steps / fix_period.max(1) + 1) as usize;
        let first = Entry {
            step: 0,
            interval: Interval::EMPTY,
            belief,
        };
        Eskf {
            ring: vec![first; capacity],
            head: 0,
            len: 1,
            imu_dt_s: imu_dt,
            pending: Interval::EMPTY,
            predict_steps,
            fix_steps: fix_period.max(1),
            gravity_m_s2,
            noise,
            gyro_rad_s: initial.omega_body_rad_s,
            believed: *initial,
        }
    }

    /// The state the controllers get: the estimate, with the newest gyroscope sample less
    /// the estimated bias for the body rates.
    #[inline]
    pub fn believed(&self) -> &State {
        &self.believed
    }

    /// Takes an IMU sample that ends at `step`: its increments join the interval since the
    /// last propagation, and the covariance is propagated when `step` is due.
    pub fn propagate(&mut self, step: u64, imu: &ImuSample) -> Result<(), FilterFault> {
        let x = &self.entry(self.len - 1).belief.x;
        let (a, w) = (imu.accel_m_s2 - x.accel_bias, imu.gyro_rad_s - x.gyro_bias);
        self.pending.add(&a, &w, self.imu_dt_s);
        self.gyro_rad_s = imu.gyro_rad_s;
        if step.is_multiple_of(self.predict_steps) || step.is_multiple_of(self.fix_steps) {
            self.flush(step);
        }
        self.settle()
    }

    /// Propagates the newest belief over the pending interval into a new entry at `step`.
    fn flush(&mut self, step: u64) {
        // The slot after the newest (the oldest's, when the ring is full; the newest's
        // own when it keeps only now): the newest belief is copied there once and
        // propagated in place.
        let c = self.ring.len();
        let from = (self.head + self.len - 1) % c;
        let to = (self.head + self.len) % c;
        if self.len < c {
            self.len += 1;
        } else {
            self.head = (self.head + 1) % c;
        }
        if from != to {
            self.ring[to].belief = self.ring[from].belief;
        }
        let (g, noise, interval) = (self.gravity_m_s2, self.noise, self.pending);
        let e = &mut self.ring[to];
        e.step = step;
        e.interval = interval;
        propagate(&mut e.belief, &interval, g, &noise);
        self.pending = Interval::EMPTY;
    }

    /// Fuses a fix: at the newest kept state taken at or before it (at its own step: the
    /// covariance is propagated at each fix's time), then the intervals since are
    /// propagated again (each with the biases it was summed with). A fix older than every kept state is ignored (the ring
    /// covers the sensor's latency, so none is).
    pub fn fuse(&mut self, fix: &Fix) -> Result<(), FilterFault> {
        let Some(at) = (0..self.len)
            .rev()
            .find(|&i| self.entry(i).step <= fix.taken_step)
        else {
            return Ok(());
        };
        let noise = self.noise;
        update(&mut self.entry_mut(at).belief, fix, &noise)?;
        let c = self.ring.len();
        for i in at + 1..self.len {
            let (from, to) = ((self.head + i - 1) % c, (self.head + i) % c);
            self.ring[to].belief = self.ring[from].belief;
            let e = &mut self.ring[to];
            propagate(&mut e.belief, &e.interval, self.gravity_m_s2, &noise);
        }
        self.settle()
    }

    /// The estimate's error now against `truth`: p̂ − p, v̂ − v and Log(Rᵀ R̂) (with
    /// R = R̂ Exp(δθ), this is −δθ to first order). Its covariance is the newest
    /// propagation's, at most one prediction interval old.
    #[inline]
    pub fn errors(&self, truth: &State) -> [Vec3; 3] {
        errors_of(&self.believed, truth)
    }

    /// The normalised estimation error squared of (δp, δv, δθ) against `truth`: χ² with 9
    /// degrees of freedom for a consistent filter.
    pub fn nees(&self, truth: &State) -> f64 {
        nees(&self.entry(self.len - 1).belief.p, &self.errors(truth))
    }

    /// The newest estimate against `truth`: its errors, 3σ bounds per axis and NEES; the
    /// biases are estimated against the IMU's own `biases` (accelerometer, gyroscope).
    pub fn assess(&self, truth: &State, biases: (Vec3, Vec3)) -> Assessment {
        let b = &self.entry(self.len - 1).belief;
        let (x, now) = (&b.x, &self.believed);
        let error = self.errors(truth);
        let sigma3 = |k: usize| Vec3::from_fn(|i, _| 3.0 * b.p[k][k][(i, i)].max(0.0).sqrt());
        Assessment {
            position_m: now.position_m,
            velocity_m_s: now.velocity_m_s,
            r_body_to_world: now.r_body_to_world,
            accel_bias_m_s2: x.accel_bias,
            gyro_bias_rad_s: x.gyro_bias,
            position_error_m: error[0],
            velocity_error_m_s: error[1],
            attitude_error_rad: error[2],
            accel_bias_error_m_s2: x.accel_bias - biases.0,
            gyro_bias_error_rad_s: x.gyro_bias - biases.1,
            bounds: Some(Bounds {
                position_3sigma_m: sigma3(0),
                velocity_3sigma_m_s: sigma3(1),
                attitude_3sigma_rad: sigma3(2),
                nees: nees(&b.p, &error),
            }),
        }
    }

    fn entry(&self, i: usize) -> &Entry {
        &self.ring[(self.head + i) % self.ring.len()]
    }

    fn entry_mut(&mut self, i: usize) -> &mut Entry {
        let n = self.ring.len();
        &mut self.ring[(self.head + i) % n]
    }

    /// Rebuilds the state the controllers get, and checks the newest belief: its state,
    /// and the covariance's diagonal (a non-finite entry anywhere reaches the diagonal at
    /// the next propagation; checking all 225 took a third of the filter's time).
    fn settle(&mut self) -> Result<(), FilterFault> {
        let b = &self.entry(self.len - 1).belief;
        let mut x = b.x;
        self.pending.apply(&mut x, self.gravity_m_s2);
        let finite = (0..5).all(|k| (0..3).all(|i| b.p[k][k][(i, i)].is_finite()))
            && [x.p, x.v, x.accel_bias, x.gyro_bias]
                .iter()
                .all(|v| v.iter().all(|x| x.is_finite()))
            && x.r.iter().all(|x| x.is_finite());
        if !finite {
            return Err(FilterFault::NonFinite);
        }
        self.believed = State {
            position_m: x.p,
            velocity_m_s: x.v,
            r_body_to_world: x.r,
            omega_body_rad_s: self.gyro_rad_s - x.gyro_bias,
        };
        Ok(())
    }
}

/// The estimate against the truth at one instant, for outputs and metrics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Assessment {
    /// p̂, m.
    pub position_m: Vec3,
    /// v̂, m/s.
    pub velocity_m_s: Vec3,
    /// R̂.
    pub r_body_to_world: Mat3,
    /// â_b, m/s².
    pub accel_bias_m_s2: Vec3,
    /// ω̂_b, rad/s.
    pub gyro_bias_rad_s: Vec3,
    /// p̂ − p, m.
    pub position_error_m: Vec3,
    /// v̂ − v, m/s.
    pub velocity_error_m_s: Vec3,
    /// Log(Rᵀ R̂): the estimate's attitude error in the body frame, rad.
    pub attitude_error_rad: Vec3,
    /// â_b − a_b, m/s².
    pub accel_bias_error_m_s2: Vec3,
    /// ω̂_b − ω_b, rad/s.
    pub gyro_bias_error_rad_s: Vec3,
    /// The filter's own bounds; `None` for a filter that keeps no covariance.
    pub bounds: Option<Bounds>,
}

/// A covariance's view of its estimate's errors.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    /// 3σ of each position axis, m.
    pub position_3sigma_m: Vec3,
    /// 3σ of each velocity axis, m/s.
    pub velocity_3sigma_m_s: Vec3,
    /// 3σ of each attitude axis, rad.
    pub attitude_3sigma_rad: Vec3,
    /// eᵀ P⁻¹ e over (δp, δv, δθ): χ² with 9 degrees of freedom for a consistent filter.
    pub nees: f64,
}

/// eᵀ P⁻¹ e over the first three blocks of `p` (δp, δv, δθ) for `error` in that order: the
/// squared norm of L⁻¹ e with L the Cholesky factor, written out for the fixed 9×9 (the
/// generic factorisation took 2 100 instructions a step; callgrind). NaN when that
/// covariance is not positive definite.
fn nees(p: &Blocks, error: &[Vec3; 3]) -> f64 {
    let mut l = [[0.0_f64; 9]; 9];
    for (bi, row) in p.iter().take(3).enumerate() {
        for (bj, m) in row.iter().take(3).enumerate() {
            for r in 0..3 {
                for c in 0..3 {
                    l[3 * bi + r][3 * bj + c] = m[(r, c)];
                }
            }
        }
    }
    // In place: the lower triangle becomes L (row by row, each from the rows above).
    for i in 0..9 {
        let (above, rest) = l.split_at_mut(i);
        let li = &mut rest[0];
        for (j, lj) in above.iter().enumerate() {
            let dot: f64 = li[..j].iter().zip(&lj[..j]).map(|(a, b)| a * b).sum();
            li[j] = (li[j] - dot) / lj[j];
        }
        let d = li[i] - li[..i].iter().map(|x| x * x).sum::<f64>();
        if d <= 0.0 || !d.is_finite() {
            return f64::NAN;
        }
        li[i] = d.sqrt();
    }
    let mut y = [0.0_f64; 9];
    for i in 0..9 {
        let dot: f64 = l[i][..i].iter().zip(&y[..i]).map(|(a, b)| a * b).sum();
        y[i] = (error[i / 3][i % 3] - dot) / l[i][i];
    }
    y.iter().map(|v| v * v).sum()
}

/// Propagates `b` over `interval` (Solà §5.4, with the interval's totals for one sample):
/// the nominal state by the summed increments, then P ← F P Fᵀ + Q by blocks, F built from
/// the interval's mean specific force Δv/T and its rotation ΔR.
#[inline]
fn propagate(b: &mut Belief, interval: &Interval, gravity_m_s2: f64, noise: &Noise) {
    let dt = interval.t_s;
    if dt <= 0.0 {
        return;
    }
    let r = b.x.r;
    let a_body = interval.dv / dt;
    let turn = interval.dr;
    interval.apply(&mut b.x, gravity_m_s2);

    // F's non-identity blocks.
    let fa = -(r * hat(&a_body)) * dt; // ∂δv/∂δθ
    let fb = -r * dt; // ∂δv/∂δa_b
    let fc = turn.transpose(); // ∂δθ/∂δθ
    // ∂δθ/∂δω_b = −I dt; ∂δp/∂δv = I dt; the rest of F is I.
    // G = F P, by block rows (rows 3 and 4 are P's own), only the blocks the upper
    // triangle of P' reads (G's (1, 0), (2, 0), (2, 1) feed only its lower triangle).
    let p = &mut b.p;
    let mut g = [[Mat3::zeros(); 5]; 3];
    for j in 0..5 {
        g[0][j] = p[0][j] + p[1][j] * dt;
    }
    for j in 1..5 {
        g[1][j] = p[1][j] + fa * p[2][j] + fb * p[3][j];
    }
    for j in 2..5 {
        g[2][j] = fc * p[2][j] - p[4][j] * dt;
    }
    // P' = G Fᵀ, in place: its upper triangle from G for block rows 0–2 (columns 0, 1, 2
    // by F's blocks, 3 and 4 are G's own); rows 3 and 4 of the upper triangle are P's own
    // (F is I there); the lower triangle mirrors it.
    let (fat, fbt, fct) = (fa.transpose(), fb.transpose(), fc.transpose());
    p[0][0] = g[0][0] + g[0][1] * dt;
    for i in 0..2 {
        p[i][1] = g[i][1] + g[i][2] * fat + g[i][3] * fbt;
    }
    for (i, gi) in g.iter().enumerate() {
        p[i][2] = gi[2] * fct - gi[4] * dt;
        p[i][3] = gi[3];
        p[i][4] = gi[4];
    }
    for i in 1..5 {
        let (upper, lower) = p.split_at_mut(i);
        for (j, row) in upper.iter().enumerate() {
            lower[0][j] = row[i].transpose();
        }
    }
    for (k, q) in noise.q.iter().enumerate() {
        for i in 0..3 {
            p[k + 1][k + 1][(i, i)] += q * dt;
        }
    }
}

/// Fuses `fix` into `b` (Solà §6): the position, and the attitude when the fix has one.
fn update(b: &mut Belief, fix: &Fix, noise: &Noise) -> Result<(), FilterFault> {
    let y_p = fix.position_m - b.x.p;
    let mut p = to_matrix(&b.p);
    let dx = match (fix.attitude, noise.attitude_var) {
        (Some(r_m), Some(var)) => {
            let y_t = log_so3(&(b.x.r.transpose() * r_m));
            let y = nalgebra::SVector::<f64, 6>::new(y_p.x, y_p.y, y_p.z, y_t.x, y_t.y, y_t.z);
            let mut h = Mat::<6, 15>::zeros();
            for i in 0..3 {
                h[(i, i)] = 1.0;
                h[(3 + i, 6 + i)] = 1.0;
            }
            let v = Mat::<6, 6>::from_diagonal(&nalgebra::SVector::<f64, 6>::new(
                noise.position_var,
                noise.position_var,
                noise.position_var,
                var,
                var,
                var,
            ));
            kalman(&mut p, &h, &v, &y)?
        }
        _ => {
            let mut h = Mat::<3, 15>::zeros();
            for i in 0..3 {
                h[(i, i)] = 1.0;
            }
            kalman(&mut p, &h, &(Mat3::identity() * noise.position_var), &y_p)?
        }
    };
    // Injection (§6.2) and reset (§6.3).
    let d = |k: usize| Vec3::new(dx[3 * k], dx[3 * k + 1], dx[3 * k + 2]);
    let dtheta = d(2);
    b.x.p += d(0);
    b.x.v += d(1);
    b.x.r = reorthonormalize(&(b.x.r * exp_so3(&dtheta)));
    b.x.accel_bias += d(3);
    b.x.gyro_bias += d(4);
    // G P Gᵀ with G = I but for block (2, 2) = A: block row 2 by A, block column 2 by Aᵀ.
    let a = Mat3::identity() - hat(&dtheta) * 0.5;
    let mut blocks = to_blocks(&p);
    for b in &mut blocks[2] {
        *b = a * *b;
    }
    for row in blocks.iter_mut() {
        row[2] *= a.transpose();
    }
    b.p = blocks;
    Ok(())
}

/// One Kalman update of the covariance `p` by a measurement of matrix `h`, noise `v` and
/// residual `y`; returns the error-state correction K y. P ← P − K S Kᵀ (= P − K H P for
/// the optimal gain; the measurement noise is floored, so S is well conditioned), then
/// symmetrised.
fn kalman<const N: usize>(
    p: &mut Mat15,
    h: &Mat<N, 15>,
    v: &Mat<N, N>,
    y: &nalgebra::SVector<f64, N>,
) -> Result<Vec15, FilterFault> {
    let pht = *p * h.transpose();
    let s = h * pht + v;
    let Some(chol) = s.cholesky() else {
        return Err(FilterFault::CovarianceNotPositive);
    };
    // K = P Hᵀ S⁻¹, as (S⁻¹ H P)ᵀ (S symmetric).
    let k: Mat<15, N> = chol.solve(&pht.transpose()).transpose();
    let updated = *p - k * pht.transpose();
    *p = (updated + updated.transpose()) * 0.5;
    Ok(k * y)
}
