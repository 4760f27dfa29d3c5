//! `planner`: the rest-to-rest polynomial, its waypoints, and the artificial potential
//! field with its filter, yaw, local-minimum detector and escapes.

use schemars::JsonSchema;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;

use crate::scenario::paths::{PATH_MARK, body, is_false, object, tagged_body};
use crate::scenario::schema::bound;
use crate::scenario::wire::simulation::d_dt;
use quadsim_core::Vec3;
use quadsim_core::plan::{PotentialFieldParams, StuckDetection};

/// `planner`: `{"type": "poly7" | "poly7_waypoints" | "min_snap" | "sampled" | "apf", ...}`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum PlannerFile {
    /// Rest-to-rest 7th-order polynomial.
    Poly7(Poly7File),
    /// The polynomial through waypoints, at rest at each.
    Poly7Waypoints(Poly7WaypointsFile),
    /// Minimum snap through waypoints, at speed.
    MinSnap(MinSnapFile),
    /// A reference given as samples, through each on a minimum-snap spline.
    Sampled(SampledFile),
    /// Artificial potential field.
    Apf(Box<ApfFile>),
}

/// The rest-to-rest planner's fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Poly7File {
    /// m (required).
    #[schemars(transform = bound::coordinates)]
    pub goal_m: [f64; 3],
    /// rad. Default: the initial yaw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_yaw_rad: Option<f64>,
    /// Duration of the motion, s. Default 20.
    #[serde(default = "default_arrival")]
    #[schemars(transform = bound::positive)]
    pub arrival_time_s: f64,
    /// When the motion starts, s. Default 0.
    #[serde(default)]
    #[schemars(transform = bound::non_negative)]
    pub start_time_s: f64,
}

pub(crate) fn default_arrival() -> f64 {
    20.0
}

/// `{"type": "poly7_waypoints"}`: one rest-to-rest leg per waypoint, from the previous
/// point (the start for the first), each starting when the previous ends; the last
/// waypoint is the goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Poly7WaypointsFile {
    /// 1 to 1000 points (required).
    #[schemars(transform = bound::waypoint_list)]
    pub waypoints: Vec<WaypointFile>,
    /// The speed a leg without its own `duration_s` is flown at on average (its length
    /// over this), m/s. Default none: every waypoint gives its `duration_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub mean_speed_m_s: Option<f64>,
    /// When the first leg starts, s. Default 0.
    #[serde(default)]
    #[schemars(transform = bound::non_negative)]
    pub start_time_s: f64,
}

/// One waypoint of `poly7_waypoints`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WaypointFile {
    /// NED, m (required).
    #[schemars(transform = bound::coordinates)]
    pub position_m: [f64; 3],
    /// The heading there, rad. Default: the previous point's (the initial yaw for the
    /// first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<f64>,
    /// How long the leg that ends here takes, s. Default: its length over
    /// `mean_speed_m_s` (required without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub duration_s: Option<f64>,
}

/// `{"type": "min_snap"}`: piecewise degree-7 polynomials through the waypoints that
/// minimise the integral of snap squared (Mellinger & Kumar 2011), continuous to the 6th
/// derivative at a waypoint with nothing pinned (to the 5th with its velocity pinned, to
/// snap with its acceleration), at rest at the start and the last waypoint unless a
/// velocity or an acceleration is given there; the heading a minimum-jerk quintic through
/// each waypoint's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MinSnapFile {
    /// 1 to 1000 points after the start (required), each different from the one before.
    #[schemars(transform = bound::waypoint_list)]
    pub waypoints: Vec<SnapWaypointFile>,
    /// The speed a leg without its own `duration_s` is flown at on average (its length
    /// over this), m/s. Default none: every waypoint gives its `duration_s`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub mean_speed_m_s: Option<f64>,
    /// When the path leaves the start, s. Default 0.
    #[serde(default)]
    #[schemars(transform = bound::non_negative)]
    pub start_time_s: f64,
    /// Redistribute the legs' durations to lower the cost with their total kept
    /// (Richter et al. 2016). Default false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub refine_times: bool,
    /// The fastest the reference may go, m/s. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub max_speed_m_s: Option<f64>,
    /// The largest acceleration the reference may ask, m/s². Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub max_acceleration_m_s2: Option<f64>,
    /// Stretch time uniformly until the bounds are met (a bound it cannot meet is
    /// refused); false: a reference above them runs, with a `reference_exceeds_bounds`
    /// event carrying its peaks. Default false.
    #[serde(default, skip_serializing_if = "is_false")]
    pub time_scaling: bool,
}

/// One waypoint of `min_snap`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SnapWaypointFile {
    /// NED, m (required).
    #[schemars(transform = bound::coordinates)]
    pub position_m: [f64; 3],
    /// The heading there, rad. Default: the previous point's (the initial yaw for the
    /// first).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<f64>,
    /// How long the leg that ends here takes, s. Default: its length over
    /// `mean_speed_m_s` (required without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub duration_s: Option<f64>,
    /// The velocity to pass with, NED, m/s, each component within ±1 000. Default free
    /// (zero at the last).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::pinned_velocity)]
    pub velocity_m_s: Option<[f64; 3]>,
    /// The acceleration to pass with, NED, m/s², each component within ±10 000. Default
    /// free (zero at the last).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::pinned_acceleration)]
    pub acceleration_m_s2: Option<[f64; 3]>,
}

/// `{"type": "sampled"}`: a reference given as data (from a planner, a motion-capture
/// log, a formula), flown through every sample at its time on the minimum-snap spline
/// through them, which has jerk and snap for the controllers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SampledFile {
    /// The samples (required).
    #[serde(deserialize_with = "object")]
    pub samples: SamplesFile,
}

/// `planner.samples`: one entry per time in each list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SamplesFile {
    /// s, strictly increasing, each at least one step after the one before; 4 to 100 000
    /// (required). The reference holds the first sample before the first time and the last
    /// after the last.
    #[schemars(transform = bound::sample_times)]
    pub t_s: Vec<f64>,
    /// NED, m (required).
    #[schemars(transform = bound::sample_points)]
    pub position_m: Vec<[f64; 3]>,
    /// rad. Default: the initial yaw throughout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<Vec<f64>>,
    /// NED, m/s, pinned at every sample, each component within ±1 000. Default: free
    /// inside, zero at the first and last.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::pinned_velocities)]
    pub velocity_m_s: Option<Vec<[f64; 3]>>,
    /// NED, m/s², pinned at every sample, each component within ±10 000. Default: free
    /// inside, zero at the first and last.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::pinned_accelerations)]
    pub acceleration_m_s2: Option<Vec<[f64; 3]>>,
}

/// The APF planner's fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ApfFile {
    /// m (required).
    #[schemars(transform = bound::coordinates)]
    pub goal_m: [f64; 3],
    /// Points the attraction pulls towards in turn before the goal, NED, m. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    #[schemars(transform = bound::waypoints)]
    pub waypoints: Vec<[f64; 3]>,
    /// How near the planned point comes to a waypoint before the attraction moves on to
    /// the next, m. Default 0.05 (as the course projects).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub switch_radius_m: Option<f64>,
    /// k_a. Default 0.8 (report §4).
    #[serde(default = "d_k_a")]
    #[schemars(transform = bound::positive)]
    pub k_attractive: f64,
    /// k_r. Default 0.6.
    #[serde(default = "d_k_r")]
    #[schemars(transform = bound::positive)]
    pub k_repulsive: f64,
    /// η0, m. Default 3.5.
    #[serde(default = "d_eta0")]
    #[schemars(transform = bound::positive)]
    pub influence_m: f64,
    /// 2 or 3. Default 2.
    #[serde(default = "d_gamma")]
    #[schemars(transform = bound::gamma)]
    pub gamma: u8,
    /// `velocity` (default, as the report) or `acceleration`.
    #[serde(default)]
    pub force_use: ForceUseFile,
    /// Velocity damping k_d in acceleration use, 1/s. Default 1.
    #[serde(default = "d_damping")]
    #[schemars(transform = bound::positive)]
    pub damping_1_s: f64,
    /// EMA time constant τ_f of the continuous filter, s. Default 0.5: the start then
    /// accelerates at k_a/τ_f = 1.6 m/s² (about 9° of tilt) instead of a step, and the
    /// 0.5 s lag is short against the ~2 s it takes to reach the first range of
    /// influence. Not used when `filter` is given.
    #[serde(default = "d_tau")]
    #[schemars(transform = bound::positive)]
    pub filter_time_constant_s: f64,
    /// The report's discrete EMA instead of the continuous filter:
    /// `{"type": "ema", "alpha": α}`, v ← (1 − α) v + α F once per step (τ_f = dt_s/α).
    /// Default: absent (the continuous filter with `filter_time_constant_s`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub filter: Option<FilterFile>,
    /// Heading. Default constant at the initial yaw.
    #[serde(default)]
    pub yaw: YawFile,
    /// Local-minimum detection.
    #[serde(default, deserialize_with = "object")]
    pub stuck: StuckFile,
    /// Escape from a local minimum. Default `none` (the run ends `stuck`).
    #[serde(default)]
    pub escape: EscapeFile,
}

// The field's defaults are the report's (§4), defined once in the core.
pub(crate) fn d_k_a() -> f64 {
    PotentialFieldParams::report(Vec3::zeros()).k_attractive
}
pub(crate) fn d_k_r() -> f64 {
    PotentialFieldParams::report(Vec3::zeros()).k_repulsive
}
pub(crate) fn d_eta0() -> f64 {
    PotentialFieldParams::report(Vec3::zeros()).influence_m
}
pub(crate) fn d_gamma() -> u8 {
    PotentialFieldParams::report(Vec3::zeros()).gamma
}
pub(crate) fn d_damping() -> f64 {
    1.0
}
pub(crate) fn d_tau() -> f64 {
    PotentialFieldParams::report(Vec3::zeros())
        .filter
        .time_constant_s(d_dt())
}

/// `planner.filter`: the discrete filter laws.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum FilterFile {
    /// The report's exponential moving average with a constant weight per step.
    Ema(EmaFile),
}

/// `{"type": "ema"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct EmaFile {
    /// The new value's weight per step, in (0, 1] (required; 1 is no filter). α = dt_s/τ
    /// matches a continuous filter of time constant τ.
    #[schemars(transform = bound::ema_alpha)]
    pub alpha: f64,
}

/// How the APF force is used.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum ForceUseFile {
    /// As the desired velocity.
    #[default]
    Velocity,
    /// As the desired acceleration (with damping).
    Acceleration,
}

/// `planner.yaw`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "mode", rename_all = "snake_case")]
pub enum YawFile {
    /// A constant heading.
    Constant(ConstantYawFile),
    /// Along the planned velocity.
    AlongVelocity(AlongVelocityYawFile),
}

/// `{"mode": "constant"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ConstantYawFile {
    /// rad. Default: the initial yaw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<f64>,
}

/// `{"mode": "along_velocity"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct AlongVelocityYawFile {
    /// Below this speed the heading is held, m/s. Default 0.1.
    #[serde(default = "d_min_speed")]
    #[schemars(transform = bound::positive)]
    pub min_speed_m_s: f64,
}

pub(crate) fn d_min_speed() -> f64 {
    0.1
}

impl Default for YawFile {
    fn default() -> YawFile {
        YawFile::Constant(ConstantYawFile { yaw_rad: None })
    }
}

/// `planner.stuck`. Defaults: 2 s dwell, ‖F‖ < 0.02, < 0.05 m progress, > 0.5 m from goal.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StuckFile {
    /// `false` turns the detector off: a vehicle caught in a local minimum hovers there
    /// until the end (`completed`). Default true.
    #[serde(default = "d_enabled", skip_serializing_if = "is_true")]
    pub enabled: bool,
    /// s.
    #[serde(default = "d_dwell")]
    #[schemars(transform = bound::positive)]
    pub dwell_s: f64,
    /// Units of the force.
    #[serde(default = "d_force_thr")]
    #[schemars(transform = bound::positive)]
    pub force_threshold: f64,
    /// m.
    #[serde(default = "d_progress")]
    #[schemars(transform = bound::positive)]
    pub progress_threshold_m: f64,
    /// m.
    #[serde(default = "d_goal_dist")]
    #[schemars(transform = bound::positive)]
    pub min_goal_distance_m: f64,
}

// The detector's defaults are the core's (`StuckDetection::report`). On by
// default, and then not written: the canonical text (and hash) of a file that does not
// turn it off is what it was before the switch existed.
pub(crate) fn d_enabled() -> bool {
    StuckDetection::report().enabled
}
pub(crate) fn is_true(b: &bool) -> bool {
    *b
}
pub(crate) fn d_dwell() -> f64 {
    StuckDetection::report().dwell_s
}
pub(crate) fn d_force_thr() -> f64 {
    StuckDetection::report().force_threshold
}
pub(crate) fn d_progress() -> f64 {
    StuckDetection::report().progress_threshold_m
}
pub(crate) fn d_goal_dist() -> f64 {
    StuckDetection::report().min_goal_distance_m
}

impl Default for StuckFile {
    fn default() -> StuckFile {
        StuckFile {
            enabled: d_enabled(),
            dwell_s: d_dwell(),
            force_threshold: d_force_thr(),
            progress_threshold_m: d_progress(),
            min_goal_distance_m: d_goal_dist(),
        }
    }
}

/// `planner.escape`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "strategy", rename_all = "snake_case")]
pub enum EscapeFile {
    /// End the run `stuck`.
    #[default]
    #[schemars(extend("additionalProperties" = false))]
    None,
    /// Field off, walk in a seeded random collision-free horizontal direction.
    RandomWalk(RandomWalkFile),
    /// Circulate round the obstacle (repulsion turned 90° about the vertical).
    Tangential(TangentialFile),
}

/// `{"strategy": "random_walk"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RandomWalkFile {
    /// s. Default 3.
    #[serde(default = "d_walk_duration")]
    #[schemars(transform = bound::positive)]
    pub duration_s: f64,
    /// m/s. Default 1.
    #[serde(default = "d_walk_speed")]
    #[schemars(transform = bound::positive)]
    pub speed_m_s: f64,
    /// Default 5.
    #[serde(default = "d_attempts")]
    #[schemars(transform = bound::attempts)]
    pub max_attempts: u32,
}

/// `{"strategy": "tangential"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TangentialFile {
    /// Tangential/repulsive ratio. Default 1.
    #[serde(default = "d_gain")]
    #[schemars(transform = bound::positive)]
    pub gain: f64,
    /// Default 5.
    #[serde(default = "d_attempts")]
    #[schemars(transform = bound::attempts)]
    pub max_attempts: u32,
}

pub(crate) fn d_walk_duration() -> f64 {
    3.0
}
pub(crate) fn d_walk_speed() -> f64 {
    1.0
}
pub(crate) fn d_attempts() -> u32 {
    5
}
pub(crate) fn d_gain() -> f64 {
    1.0
}

tagged!(PlannerFile by "type" {
    Poly7(Poly7File) = "poly7",
    Poly7Waypoints(Poly7WaypointsFile) = "poly7_waypoints",
    MinSnap(MinSnapFile) = "min_snap",
    Sampled(SampledFile) = "sampled",
    Apf(Box<ApfFile>) = "apf",
});
tagged!(FilterFile by "type" { Ema(EmaFile) = "ema" });
tagged!(YawFile by "mode" {
    Constant(ConstantYawFile) = "constant",
    AlongVelocity(AlongVelocityYawFile) = "along_velocity",
});
// `none` has no fields, which the macro's arms cannot say.
impl<'de> Deserialize<'de> for EscapeFile {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<EscapeFile, D::Error> {
        const KINDS: &[&str] = &["none", "random_walk", "tangential"];
        let (kind, rest) = tagged_body::<D::Error>(Value::deserialize(d)?, "strategy")?;
        match kind.as_str() {
            "none" => body::<NoFields, D::Error>(rest).map(|_| EscapeFile::None),
            "random_walk" => body::<RandomWalkFile, D::Error>(rest).map(EscapeFile::RandomWalk),
            "tangential" => body::<TangentialFile, D::Error>(rest).map(EscapeFile::Tangential),
            other => Err(D::Error::custom(format!(
                "{PATH_MARK}strategy{PATH_MARK}{}",
                D::Error::unknown_variant(other, KINDS)
            ))),
        }
    }
}
/// A variant without fields (`{"strategy": "none"}`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct NoFields {}
