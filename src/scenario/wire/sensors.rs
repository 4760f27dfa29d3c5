//! `sensors` and `state_estimator`: what the vehicle measures (an IMU, a position sensor)
//! and the estimator the controllers then run on. Without `sensors` the controllers get
//! the true state, as they always did.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::scenario::paths::some_object;
use crate::scenario::schema::bound;
use crate::scenario::wire::v3;
use quadsim_core::navigation::EskfParams;
use quadsim_core::sensor::{ImuParams, PositionSensorParams, SensorParams};
use quadsim_core::{ComplementaryParams, StateEstimatorParams};

/// `sensors`: each sensor at its own rate, each drawing its noise from its own stream of
/// `simulation.seed` (adding one changes no other's noise).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorsFile {
    /// The IMU (gyroscope and accelerometer, body FRD). Default none.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "some_object"
    )]
    pub imu: Option<ImuFile>,
    /// Motion capture or a GNSS-like position fix (world NED), optionally with attitude.
    /// Default none.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "some_object"
    )]
    pub position: Option<PositionFile>,
}

/// `sensors.imu`: white noise and bias random walk per axis (Kalibr's IMU noise model):
/// per sample σ/√Δt of white noise, and the bias walks σ_b √Δt. Defaults: the ADIS16448
/// of Kalibr's example configuration (the EuRoC datasets' IMU).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ImuFile {
    /// Samples per second, at most 1/`simulation.dt_s` (the nearest whole number of
    /// steps). Default: 500, or one a step when the step is longer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub rate_hz: Option<f64>,
    /// Gyroscope white-noise density σ_g, rad/s/√Hz. Default 1.6968e-4.
    #[serde(default = "d_gyro_noise")]
    #[schemars(transform = bound::non_negative)]
    pub gyro_noise_density_rad_s_sqrt_hz: f64,
    /// Gyroscope bias random walk σ_bg, rad/s²/√Hz. Default 1.9393e-5.
    #[serde(default = "d_gyro_walk")]
    #[schemars(transform = bound::non_negative)]
    pub gyro_bias_walk_rad_s2_sqrt_hz: f64,
    /// Gyroscope bias at the start, rad/s (body FRD). Default zero.
    #[serde(default)]
    pub gyro_bias_rad_s: [f64; 3],
    /// Accelerometer white-noise density σ_a, m/s²/√Hz. Default 2.0e-3.
    #[serde(default = "d_accel_noise")]
    #[schemars(transform = bound::non_negative)]
    pub accel_noise_density_m_s2_sqrt_hz: f64,
    /// Accelerometer bias random walk σ_ba, m/s³/√Hz. Default 3.0e-3.
    #[serde(default = "d_accel_walk")]
    #[schemars(transform = bound::non_negative)]
    pub accel_bias_walk_m_s3_sqrt_hz: f64,
    /// Accelerometer bias at the start, m/s² (body FRD). Default zero.
    #[serde(default)]
    pub accel_bias_m_s2: [f64; 3],
}

// The IMU's and the position sensor's defaults are the core's, defined once there.
fn d_gyro_noise() -> f64 {
    ImuParams::adis16448(1.0).gyro_noise_density_rad_s_sqrt_hz
}
fn d_gyro_walk() -> f64 {
    ImuParams::adis16448(1.0).gyro_bias_walk_rad_s2_sqrt_hz
}
fn d_accel_noise() -> f64 {
    ImuParams::adis16448(1.0).accel_noise_density_m_s2_sqrt_hz
}
fn d_accel_walk() -> f64 {
    ImuParams::adis16448(1.0).accel_bias_walk_m_s3_sqrt_hz
}
fn d_position_rate() -> f64 {
    PositionSensorParams::motion_capture().rate_hz
}
fn d_position_noise() -> f64 {
    PositionSensorParams::motion_capture().noise_m
}

/// `sensors.position`: a fix of the position (and of the attitude when its noise is
/// given), taken at its rate, lost with a probability, delivered a latency later.
/// Defaults: motion capture at 100 Hz, 5 mm, no attitude, no latency, no dropouts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct PositionFile {
    /// Fixes per second, at most 1/`simulation.dt_s`. Default 100.
    #[serde(default = "d_position_rate")]
    #[schemars(transform = bound::positive)]
    pub rate_hz: f64,
    /// σ of each position axis, m. Default 0.005.
    #[serde(default = "d_position_noise")]
    #[schemars(transform = bound::non_negative)]
    pub noise_m: f64,
    /// σ of each axis of the attitude's rotation vector, rad; the sensor then measures the
    /// attitude too. Default: no attitude.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::non_negative)]
    pub attitude_noise_rad: Option<f64>,
    /// From taking a fix to delivering it, s: a whole number of steps, below the run.
    /// Default 0.
    #[serde(default)]
    #[schemars(transform = bound::latency)]
    pub latency_s: f64,
    /// Probability that a fix is lost, in [0, 1). Default 0.
    #[serde(default)]
    #[schemars(transform = bound::probability)]
    pub dropout_probability: f64,
}

/// `state_estimator`: `{"type": "truth"}` (the controllers get the true state; the
/// default), `{"type": "eskf", …}` or `{"type": "complementary", …}`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum StateEstimatorFile {
    /// The true state (the sensors, if any, are recorded only).
    Truth(TruthFile),
    /// An error-state Kalman filter on SO(3) (Solà 2017) fusing the IMU and the position
    /// sensor: needs both.
    Eskf(EskfFile),
    /// Mahony et al.'s complementary filter on SO(3) towards attitude fixes, and a
    /// second-order observer of position and velocity: needs the IMU and a position
    /// sensor with `attitude_noise_rad`. Cheaper, and no covariance.
    Complementary(ComplementaryFile),
}

/// `{"type": "complementary"}`: its gains.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ComplementaryFile {
    /// k_P, 1/s: how fast attitude fixes pull the attitude. Default 2.
    #[serde(default = "d_attitude_gain")]
    #[schemars(transform = bound::positive)]
    pub attitude_gain_1_s: f64,
    /// k_I, 1/s²: how fast they pull the gyroscope's bias (0: no bias estimate). Default 0.5.
    #[serde(default = "d_bias_gain")]
    #[schemars(transform = bound::non_negative)]
    pub bias_gain_1_s2: f64,
    /// ω, rad/s: the position and velocity observer's bandwidth. Default 5.
    #[serde(default = "d_position_bandwidth")]
    #[schemars(transform = bound::positive)]
    pub position_bandwidth_rad_s: f64,
}

// The complementary filter's defaults are the core's.
fn d_attitude_gain() -> f64 {
    ComplementaryParams::defaults().attitude_gain_1_s
}
fn d_bias_gain() -> f64 {
    ComplementaryParams::defaults().bias_gain_1_s2
}
fn d_position_bandwidth() -> f64 {
    ComplementaryParams::defaults().position_bandwidth_rad_s
}

/// `{"type": "truth"}`: nothing else.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TruthFile {}

/// `{"type": "eskf"}`: its prior at the start (the estimate itself starts at the initial
/// state) and the scale on the sensors' declared noise it assumes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EskfFile {
    /// σ of each position axis at the start, m. Default: `sensors.position.noise_m`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub initial_position_sigma_m: Option<f64>,
    /// σ of each velocity axis at the start, m/s. Default 0.01.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub initial_velocity_sigma_m_s: Option<f64>,
    /// σ of each attitude axis at the start, rad. Default 0.01.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub initial_attitude_sigma_rad: Option<f64>,
    /// σ of each accelerometer bias axis at the start, m/s². Default: the largest axis of
    /// `sensors.imu.accel_bias_m_s2`, at least 0.1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub initial_accel_bias_sigma_m_s2: Option<f64>,
    /// σ of each gyroscope bias axis at the start, rad/s. Default: the largest axis of
    /// `sensors.imu.gyro_bias_rad_s`, at least 0.01.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub initial_gyro_bias_sigma_rad_s: Option<f64>,
    /// The filter assumes the sensors' declared noise times this (σ): 1 is tuned to the
    /// truth, above 1 cautious. Default 1.
    #[serde(default = "d_noise_scale")]
    #[schemars(transform = bound::positive)]
    pub noise_scale: f64,
    /// How often the covariance is propagated, Hz, at most `sensors.imu.rate_hz` (the
    /// nominal state takes every IMU sample whatever this is). Default: 250, or the IMU's
    /// rate when it is slower.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub prediction_rate_hz: Option<f64>,
}

fn d_noise_scale() -> f64 {
    1.0
}

tagged!(StateEstimatorFile by "type" {
    Truth(TruthFile) = "truth",
    Eskf(EskfFile) = "eskf",
    Complementary(ComplementaryFile) = "complementary",
});

impl SensorsFile {
    /// The core's sensors for steps of `dt_s` (its checks are the core's).
    pub(crate) fn to_core(&self, dt_s: f64) -> SensorParams {
        SensorParams {
            imu: self.imu.as_ref().map(|i| ImuParams {
                rate_hz: i
                    .rate_hz
                    .unwrap_or_else(|| ImuParams::default_rate_hz(dt_s)),
                gyro_noise_density_rad_s_sqrt_hz: i.gyro_noise_density_rad_s_sqrt_hz,
                gyro_bias_walk_rad_s2_sqrt_hz: i.gyro_bias_walk_rad_s2_sqrt_hz,
                gyro_bias_rad_s: v3(&i.gyro_bias_rad_s),
                accel_noise_density_m_s2_sqrt_hz: i.accel_noise_density_m_s2_sqrt_hz,
                accel_bias_walk_m_s3_sqrt_hz: i.accel_bias_walk_m_s3_sqrt_hz,
                accel_bias_m_s2: v3(&i.accel_bias_m_s2),
            }),
            position: self.position.as_ref().map(|p| PositionSensorParams {
                rate_hz: p.rate_hz,
                noise_m: p.noise_m,
                attitude_noise_rad: p.attitude_noise_rad,
                latency_s: p.latency_s,
                dropout_probability: p.dropout_probability,
            }),
        }
    }
}

impl StateEstimatorFile {
    /// The core's estimator over `sensors`, its defaults taken from them (from the
    /// sensors' defaults where one is missing: the core then reports the missing sensor);
    /// `None` for the truth.
    pub(crate) fn to_core(&self, sensors: &SensorParams) -> Option<StateEstimatorParams> {
        let e = match self {
            StateEstimatorFile::Truth(_) => return None,
            StateEstimatorFile::Complementary(c) => {
                return Some(StateEstimatorParams::Complementary(ComplementaryParams {
                    attitude_gain_1_s: c.attitude_gain_1_s,
                    bias_gain_1_s2: c.bias_gain_1_s2,
                    position_bandwidth_rad_s: c.position_bandwidth_rad_s,
                }));
            }
            StateEstimatorFile::Eskf(e) => e,
        };
        let imu = sensors
            .imu
            .clone()
            .unwrap_or_else(|| ImuParams::adis16448(1.0));
        let position = sensors
            .position
            .clone()
            .unwrap_or_else(PositionSensorParams::motion_capture);
        let d = EskfParams::defaults(&imu, &position);
        Some(StateEstimatorParams::Eskf(EskfParams {
            initial_position_sigma_m: e
                .initial_position_sigma_m
                .unwrap_or(d.initial_position_sigma_m),
            initial_velocity_sigma_m_s: e
                .initial_velocity_sigma_m_s
                .unwrap_or(d.initial_velocity_sigma_m_s),
            initial_attitude_sigma_rad: e
                .initial_attitude_sigma_rad
                .unwrap_or(d.initial_attitude_sigma_rad),
            initial_accel_bias_sigma_m_s2: e
                .initial_accel_bias_sigma_m_s2
                .unwrap_or(d.initial_accel_bias_sigma_m_s2),
            initial_gyro_bias_sigma_rad_s: e
                .initial_gyro_bias_sigma_rad_s
                .unwrap_or(d.initial_gyro_bias_sigma_rad_s),
            noise_scale: e.noise_scale,
            prediction_rate_hz: e.prediction_rate_hz.unwrap_or(d.prediction_rate_hz),
        }))
    }
}
