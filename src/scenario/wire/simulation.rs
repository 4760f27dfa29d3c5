//! `initial` and `simulation`: the start state, the step, the duration, the integrator,
//! the output rate and the seed.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::scenario::schema::bound;
use quadsim_core::SimulationParams;

/// `initial`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InitialFile {
    /// NED, m (required; z < 0 is above the ground).
    #[schemars(transform = bound::coordinates)]
    pub position_m: [f64; 3],
    /// m/s. Default zero.
    #[serde(default)]
    pub velocity_m_s: [f64; 3],
    /// ZYX Euler angles (roll, pitch, yaw), rad. Default zero.
    #[serde(default)]
    pub euler_rad: [f64; 3],
    /// Body angular velocity, rad/s. Default zero.
    #[serde(default)]
    pub omega_rad_s: [f64; 3],
}

/// `simulation`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimulationFile {
    /// s. Default 0.001 (the report's sampling time).
    #[serde(default = "d_dt")]
    #[schemars(transform = bound::dt)]
    pub dt_s: f64,
    /// s. Default 50 (the report's T_end).
    #[serde(default = "d_duration")]
    #[schemars(transform = bound::positive)]
    pub duration_s: f64,
    /// `rk4` (default) or `semi_implicit_euler`.
    #[serde(default)]
    pub integrator: IntegratorFile,
    /// Hz. Default 100; at most 1/dt_s.
    #[serde(default = "d_rate")]
    #[schemars(transform = bound::positive)]
    pub output_rate_hz: f64,
    /// Seed of every random draw. Default 0.
    #[serde(default)]
    #[schemars(extend("maximum" = u64::MAX))]
    pub seed: u64,
    /// m. Default 0.05.
    #[serde(default = "d_tol")]
    #[schemars(transform = bound::positive)]
    pub goal_tolerance_m: f64,
}

// The simulation's defaults are the report's settings, defined once in the core.
pub(crate) fn d_dt() -> f64 {
    SimulationParams::report().dt_s
}
pub(crate) fn d_duration() -> f64 {
    SimulationParams::report().duration_s
}
pub(crate) fn d_rate() -> f64 {
    SimulationParams::report().output_rate_hz
}
pub(crate) fn d_tol() -> f64 {
    SimulationParams::report().goal_tolerance_m
}

impl Default for SimulationFile {
    fn default() -> SimulationFile {
        SimulationFile {
            dt_s: d_dt(),
            duration_s: d_duration(),
            integrator: IntegratorFile::default(),
            output_rate_hz: d_rate(),
            seed: 0,
            goal_tolerance_m: d_tol(),
        }
    }
}

/// Integration scheme.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum IntegratorFile {
    /// Classical RK4 with projection onto SO(3).
    #[default]
    Rk4,
    /// Semi-implicit Euler with the exponential map.
    SemiImplicitEuler,
}
