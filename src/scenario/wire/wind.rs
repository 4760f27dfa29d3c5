//! `disturbances`, `wind` and `estimator`: external wrenches in time, the air's velocity
//! (mean, gusts, Dryden turbulence) and the momentum-based wrench estimator.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::scenario::paths::some_object;
use crate::scenario::schema::bound;
use crate::scenario::wire::v3;
use quadsim_core::{EstimatorParams, Frame, Profile, WrenchProfile};

// ---- Disturbances, wind, drag and the estimator ---------------------------------------

/// The frame of a disturbance's vectors.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum FrameFile {
    /// World NED (default).
    #[default]
    World,
    /// Body FRD.
    Body,
}

pub(crate) fn is_world(f: &FrameFile) -> bool {
    *f == FrameFile::World
}

/// `disturbances[i]`: `{"type": "constant" | "step" | "ramp" | "sinusoid", ...}`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum DisturbanceFile {
    /// Always on.
    Constant(ConstantDisturbance),
    /// On at `on_s`, off at `off_s` (never, without it).
    Step(StepDisturbance),
    /// From zero at `start_s` linearly to full at `end_s`, full after.
    Ramp(RampDisturbance),
    /// Per axis i: `force_n[i]` (and `torque_nm[i]`) × sin(2π `frequency_hz[i]` t + `phase_rad[i]`).
    Sinusoid(SinusoidDisturbance),
}

macro_rules! disturbance_struct {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            /// N (an amplitude for a sinusoid). Default zero.
            #[serde(default)]
            pub force_n: [f64; 3],
            /// N·m (an amplitude for a sinusoid). Default zero.
            #[serde(default)]
            pub torque_nm: [f64; 3],
            /// `world` (default) or `body`: the frame of both vectors.
            #[serde(default, skip_serializing_if = "is_world")]
            pub frame: FrameFile,
            $($(#[$fdoc])* pub $field: $ty,)*
        }
    };
}

disturbance_struct!(
    /// `{"type": "constant"}`.
    ConstantDisturbance {}
);
disturbance_struct!(
    /// `{"type": "step"}`.
    StepDisturbance {
        /// s.
        on_s: f64,
        /// s, after `on_s`. Default: never off.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        off_s: Option<f64>,
    }
);
disturbance_struct!(
    /// `{"type": "ramp"}`.
    RampDisturbance {
        /// s.
        start_s: f64,
        /// s, after `start_s`.
        end_s: f64,
    }
);
disturbance_struct!(
    /// `{"type": "sinusoid"}`.
    SinusoidDisturbance {
        /// Hz per axis, ≥ 0.
        #[schemars(transform = bound::non_negative_items)]
        frequency_hz: [f64; 3],
        /// rad per axis. Default zero.
        #[serde(default)]
        phase_rad: [f64; 3],
    }
);

/// `wind`: the air's velocity, world frame; the vehicle feels v − w through its drag.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WindFile {
    /// Steady wind, m/s, world NED. Default zero.
    #[serde(default)]
    #[schemars(transform = bound::wind_vector)]
    pub mean_m_s: [f64; 3],
    /// Discrete 1-cosine gusts, added to the mean. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gusts: Vec<GustFile>,
    /// Dryden turbulence (MIL-F-8785C low altitude), added to both. Default none.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "some_object"
    )]
    pub turbulence: Option<TurbulenceFile>,
}

/// `wind.gusts[i]`: (A/2)(1 − cos(2π (t − start_s)/length_s)) during the gust.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GustFile {
    /// s.
    pub start_s: f64,
    /// The whole gust, s; its peak is at start_s + length_s/2.
    #[schemars(transform = bound::positive)]
    pub length_s: f64,
    /// Peak wind A, m/s, world NED.
    #[schemars(transform = bound::wind_vector)]
    pub amplitude_m_s: [f64; 3],
}

/// `wind.turbulence`: Dryden turbulence, generated from `simulation.seed`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TurbulenceFile {
    /// Wind speed at 20 ft, m/s: light 7.7, moderate 15.4, severe 23.2 (15, 30, 45 kt).
    #[schemars(transform = bound::wind_speed)]
    pub w20_m_s: f64,
    /// Altitude of the intensities and scale lengths, m (used within 10–1000 ft).
    /// Default: the initial altitude.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub altitude_m: Option<f64>,
    /// Airspeed of Taylor's frozen turbulence, m/s, at least 1. Default: the mean wind
    /// speed, at least 1 m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::airspeed)]
    pub airspeed_m_s: Option<f64>,
}

/// `estimator`: the r-th order momentum-based wrench estimator (Ruggiero et al. 2015).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EstimatorFile {
    /// r, 1–4. Default 2.
    #[serde(default = "d_order")]
    #[schemars(transform = bound::estimator_order)]
    pub order: u8,
    /// c₀, 1/s: every pole's bandwidth (r = 1: the time constant is 1/c₀). Default 10.
    #[serde(default = "d_c0")]
    #[schemars(transform = bound::estimator_c0)]
    pub c0_1_s: f64,
}

// The estimator's defaults are the course projects', defined once in the core.
pub(crate) fn d_order() -> u8 {
    EstimatorParams::course().order
}
pub(crate) fn d_c0() -> f64 {
    EstimatorParams::course().c0_1_s
}

tagged!(DisturbanceFile by "type" {
    Constant(ConstantDisturbance) = "constant",
    Step(StepDisturbance) = "step",
    Ramp(RampDisturbance) = "ramp",
    Sinusoid(SinusoidDisturbance) = "sinusoid",
});

impl DisturbanceFile {
    /// The core's wrench profile (its checks are the core's).
    pub(crate) fn to_core(&self) -> WrenchProfile {
        let frame = |f: FrameFile| match f {
            FrameFile::World => Frame::World,
            FrameFile::Body => Frame::Body,
        };
        let (force, torque, f, profile) = match self {
            DisturbanceFile::Constant(d) => (d.force_n, d.torque_nm, d.frame, Profile::Constant),
            DisturbanceFile::Step(d) => (
                d.force_n,
                d.torque_nm,
                d.frame,
                Profile::Step {
                    on_s: d.on_s,
                    off_s: d.off_s.unwrap_or(f64::INFINITY),
                },
            ),
            DisturbanceFile::Ramp(d) => (
                d.force_n,
                d.torque_nm,
                d.frame,
                Profile::Ramp {
                    start_s: d.start_s,
                    end_s: d.end_s,
                },
            ),
            DisturbanceFile::Sinusoid(d) => (
                d.force_n,
                d.torque_nm,
                d.frame,
                Profile::Sinusoid {
                    frequency_hz: v3(&d.frequency_hz),
                    phase_rad: v3(&d.phase_rad),
                },
            ),
        };
        WrenchProfile {
            force_n: v3(&force),
            torque_nm: v3(&torque),
            frame: frame(f),
            profile,
        }
    }
}
