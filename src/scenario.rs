//! The scenario file format (JSON): serde types that mirror the core's `ScenarioSpec`,
//! with a documented default for every field a scenario need not say, converted into a
//! validated [`quadsim_core::Scenario`] by [`parse`]. Unknown fields are rejected.
//! Structural errors (bad JSON, wrong types, unknown fields) are reported at their JSON
//! path; the core's checks then report every remaining problem at once.
//!
//! Frames and units: world NED (z down, so altitude is −z), SI units, angles in rad, Euler
//! angles ZYX (R = Rz(ψ) Ry(θ) Rx(φ)).

use std::borrow::Cow;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};

use quadsim_core::control::{GeometricGains, HierarchicalGains};
use quadsim_core::plan::{EscapeStrategy, ForceUse, PotentialFieldParams, StuckDetection, YawMode};
use quadsim_core::vehicle::ActuatorLimits;
use quadsim_core::{
    ControllerSpec, InitialSpec, Integrator, Mat3, ObstacleSpec, PlannerSpec, Problem,
    ResourceLimits, RestToRestSpec, Scenario, ScenarioSpec, ShapeSpec, SimulationSpec, Vec3,
    VehicleSpec,
};

/// A whole scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// Name shown in outputs. Default `"unnamed"`.
    #[serde(default = "default_name")]
    pub name: String,
    /// Free text for readers. Default empty.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The vehicle. Default: the report's course model.
    #[serde(default)]
    pub vehicle: VehicleFile,
    /// The initial state (its `position_m` is required).
    pub initial: InitialFile,
    /// The planner (required).
    pub planner: PlannerFile,
    /// Obstacles. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<ObstacleFile>,
    /// The ground z = 0 as an obstacle (APF repulsion and collision). Default false.
    #[serde(default)]
    pub ground: bool,
    /// The controller. Default: hierarchical with the report's high gains (60, 8, 60, 10).
    #[serde(default = "default_controller")]
    pub controller: ControllerFile,
    /// Simulation settings. Defaults: dt 0.001 s, 50 s, RK4, 100 Hz, seed 0, tolerance 0.05 m.
    #[serde(default)]
    pub simulation: SimulationFile,
}

fn default_name() -> String {
    "unnamed".into()
}

/// Three gains, one per axis; a single number means the same on every axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Value", into = "[f64; 3]")]
pub struct Gain3(pub [f64; 3]);

impl TryFrom<Value> for Gain3 {
    type Error = String;
    fn try_from(v: Value) -> Result<Gain3, String> {
        const RULE: &str = "expected a number or an array of 3 numbers";
        match &v {
            Value::Number(n) => n
                .as_f64()
                .map(|x| Gain3([x; 3]))
                .ok_or_else(|| RULE.to_string()),
            Value::Array(a) if a.len() == 3 => {
                let mut out = [0.0; 3];
                for (i, x) in a.iter().enumerate() {
                    out[i] = x.as_f64().ok_or_else(|| RULE.to_string())?;
                }
                Ok(Gain3(out))
            }
            _ => Err(RULE.to_string()),
        }
    }
}

impl JsonSchema for Gain3 {
    fn schema_name() -> Cow<'static, str> {
        "Gain3".into()
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        json_schema!({
            "description": "One gain per axis (x, y, z); a single number means the same on every axis.",
            "oneOf": [
                { "type": "number" },
                { "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 }
            ]
        })
    }
}

impl From<Gain3> for [f64; 3] {
    fn from(g: Gain3) -> [f64; 3] {
        g.0
    }
}

/// Inertia: `[Ixx, Iyy, Izz]` (principal axes) or a full symmetric 3×3 matrix, kg·m².
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "Value", into = "[[f64; 3]; 3]")]
pub struct Inertia(pub [[f64; 3]; 3]);

impl TryFrom<Value> for Inertia {
    type Error = String;
    fn try_from(v: Value) -> Result<Inertia, String> {
        const RULE: &str = "expected [Ixx, Iyy, Izz] or a 3x3 array of numbers";
        let Value::Array(rows) = &v else {
            return Err(RULE.into());
        };
        if rows.len() != 3 {
            return Err(RULE.into());
        }
        if rows.iter().all(Value::is_number) {
            let d: Vec<f64> = rows.iter().filter_map(Value::as_f64).collect();
            return Ok(Inertia([
                [d[0], 0.0, 0.0],
                [0.0, d[1], 0.0],
                [0.0, 0.0, d[2]],
            ]));
        }
        let mut m = [[0.0; 3]; 3];
        for (i, row) in rows.iter().enumerate() {
            let Value::Array(r) = row else {
                return Err(RULE.into());
            };
            if r.len() != 3 {
                return Err(RULE.into());
            }
            for (j, x) in r.iter().enumerate() {
                m[i][j] = x.as_f64().ok_or_else(|| RULE.to_string())?;
            }
        }
        Ok(Inertia(m))
    }
}

impl JsonSchema for Inertia {
    fn schema_name() -> Cow<'static, str> {
        "Inertia".into()
    }
    fn json_schema(_: &mut SchemaGenerator) -> Schema {
        let row =
            json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 });
        json_schema!({
            "description": "Inertia about the centre of mass in body axes, kg m^2: [Ixx, Iyy, Izz] or a symmetric 3x3 matrix.",
            "oneOf": [
                row.clone(),
                { "type": "array", "items": row, "minItems": 3, "maxItems": 3 }
            ]
        })
    }
}

impl From<Inertia> for [[f64; 3]; 3] {
    fn from(i: Inertia) -> [[f64; 3]; 3] {
        i.0
    }
}

/// `vehicle`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// kg. Default 1.2.
    #[serde(default = "default_mass")]
    pub mass_kg: f64,
    /// kg·m². Default [1.2416, 1.2416, 2.4832].
    #[serde(default = "default_inertia")]
    pub inertia_kg_m2: Inertia,
    /// m/s². Default 9.81.
    #[serde(default = "default_gravity")]
    pub gravity_m_s2: f64,
    /// Actuator limits. Default none.
    #[serde(default)]
    pub limits: LimitsFile,
    /// Constant external force, world frame, N. Default zero.
    #[serde(default)]
    pub external_force_n: [f64; 3],
    /// Constant external torque, body frame, N·m. Default zero.
    #[serde(default)]
    pub external_torque_nm: [f64; 3],
    /// Radius kept clear of obstacles, m. Default 0 (a point, as in the report).
    #[serde(default)]
    pub collision_radius_m: f64,
}

fn default_mass() -> f64 {
    1.2
}
fn default_inertia() -> Inertia {
    Inertia([[1.2416, 0.0, 0.0], [0.0, 1.2416, 0.0], [0.0, 0.0, 2.4832]])
}
fn default_gravity() -> f64 {
    9.81
}

impl Default for VehicleFile {
    fn default() -> VehicleFile {
        VehicleFile {
            mass_kg: default_mass(),
            inertia_kg_m2: default_inertia(),
            gravity_m_s2: default_gravity(),
            limits: LimitsFile::default(),
            external_force_n: [0.0; 3],
            external_torque_nm: [0.0; 3],
            collision_radius_m: 0.0,
        }
    }
}

/// `vehicle.limits`; an absent field is unlimited.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LimitsFile {
    /// N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thrust_min_n: Option<f64>,
    /// N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thrust_max_n: Option<f64>,
    /// Per body axis, N·m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_max_nm: Option<Gain3>,
}

/// `initial`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct InitialFile {
    /// NED, m (required; z < 0 is above the ground).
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

/// `planner`: `{"type": "poly7", ...}` or `{"type": "apf", ...}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum PlannerFile {
    /// Rest-to-rest 7th-order polynomial.
    Poly7(Poly7File),
    /// Artificial potential field.
    Apf(Box<ApfFile>),
}

/// The rest-to-rest planner's fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Poly7File {
    /// m (required).
    pub goal_m: [f64; 3],
    /// rad. Default: the initial yaw.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub goal_yaw_rad: Option<f64>,
    /// Duration of the motion, s. Default 20.
    #[serde(default = "default_arrival")]
    pub arrival_time_s: f64,
    /// When the motion starts, s. Default 0.
    #[serde(default)]
    pub start_time_s: f64,
}

fn default_arrival() -> f64 {
    20.0
}

/// The APF planner's fields.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ApfFile {
    /// m (required).
    pub goal_m: [f64; 3],
    /// k_a. Default 0.8 (report §4).
    #[serde(default = "d_k_a")]
    pub k_attractive: f64,
    /// k_r. Default 0.6.
    #[serde(default = "d_k_r")]
    pub k_repulsive: f64,
    /// η0, m. Default 3.5.
    #[serde(default = "d_eta0")]
    pub influence_m: f64,
    /// 2 or 3. Default 2.
    #[serde(default = "d_gamma")]
    pub gamma: u8,
    /// `velocity` (default, as the report) or `acceleration`.
    #[serde(default)]
    pub force_use: ForceUseFile,
    /// Velocity damping k_d in acceleration use, 1/s. Default 1.
    #[serde(default = "d_damping")]
    pub damping_1_s: f64,
    /// EMA time constant τ_f, s. Default 0.5: the start then accelerates at k_a/τ_f =
    /// 1.6 m/s² (about 9° of tilt) instead of a step, and the 0.5 s lag is short against
    /// the ~2 s it takes to reach the first range of influence.
    #[serde(default = "d_tau")]
    pub filter_time_constant_s: f64,
    /// Heading. Default constant at the initial yaw.
    #[serde(default)]
    pub yaw: YawFile,
    /// Local-minimum detection.
    #[serde(default)]
    pub stuck: StuckFile,
    /// Escape from a local minimum. Default `none` (the run ends `stuck`).
    #[serde(default)]
    pub escape: EscapeFile,
}

fn d_k_a() -> f64 {
    0.8
}
fn d_k_r() -> f64 {
    0.6
}
fn d_eta0() -> f64 {
    3.5
}
fn d_gamma() -> u8 {
    2
}
fn d_damping() -> f64 {
    1.0
}
fn d_tau() -> f64 {
    0.5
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
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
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
    pub min_speed_m_s: f64,
}

fn d_min_speed() -> f64 {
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
    /// s.
    #[serde(default = "d_dwell")]
    pub dwell_s: f64,
    /// Units of the force.
    #[serde(default = "d_force_thr")]
    pub force_threshold: f64,
    /// m.
    #[serde(default = "d_progress")]
    pub progress_threshold_m: f64,
    /// m.
    #[serde(default = "d_goal_dist")]
    pub min_goal_distance_m: f64,
}

fn d_dwell() -> f64 {
    2.0
}
fn d_force_thr() -> f64 {
    0.02
}
fn d_progress() -> f64 {
    0.05
}
fn d_goal_dist() -> f64 {
    0.5
}

impl Default for StuckFile {
    fn default() -> StuckFile {
        StuckFile {
            dwell_s: d_dwell(),
            force_threshold: d_force_thr(),
            progress_threshold_m: d_progress(),
            min_goal_distance_m: d_goal_dist(),
        }
    }
}

/// `planner.escape`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "strategy", rename_all = "snake_case")]
pub enum EscapeFile {
    /// End the run `stuck`.
    #[default]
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
    pub duration_s: f64,
    /// m/s. Default 1.
    #[serde(default = "d_walk_speed")]
    pub speed_m_s: f64,
    /// Default 5.
    #[serde(default = "d_attempts")]
    pub max_attempts: u32,
}

/// `{"strategy": "tangential"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TangentialFile {
    /// Tangential/repulsive ratio. Default 1.
    #[serde(default = "d_gain")]
    pub gain: f64,
    /// Default 5.
    #[serde(default = "d_attempts")]
    pub max_attempts: u32,
}

fn d_walk_duration() -> f64 {
    3.0
}
fn d_walk_speed() -> f64 {
    1.0
}
fn d_attempts() -> u32 {
    5
}
fn d_gain() -> f64 {
    1.0
}

/// One obstacle, tagged by `type`. Every kind may also carry `k_repulsive` and
/// `influence_m` (per-obstacle APF parameters, report §4's k_r,i and η0,i; default the
/// planner's).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ObstacleFile {
    /// Vertical cylinder standing on the ground (occupies −height ≤ z ≤ 0).
    Cylinder(CylinderObstacle),
    /// Sphere.
    Sphere(SphereObstacle),
    /// Axis-aligned box.
    Box(BoxObstacle),
    /// Explicit points (a cloud): η is the distance to the nearest one.
    Points(PointsObstacle),
    /// A cylinder, sphere or box sampled into points `spacing_m` apart (the report's
    /// "points generation").
    Sampled(SampledObstacle),
}

macro_rules! obstacle_struct {
    ($(#[$doc:meta])* $name:ident { $($(#[$fdoc:meta])* $field:ident : $ty:ty),* $(,)? }) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $name {
            $($(#[$fdoc])* pub $field: $ty,)*
            /// Per-obstacle k_r; default the planner's.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub k_repulsive: Option<f64>,
            /// Per-obstacle η0, m; default the planner's.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            pub influence_m: Option<f64>,
        }
    };
}

obstacle_struct!(
    /// `{"type": "cylinder"}`.
    CylinderObstacle {
        /// Axis (x, y), m.
        center_xy_m: [f64; 2],
        /// m.
        radius_m: f64,
        /// Height above the ground, m.
        height_m: f64,
    }
);
obstacle_struct!(
    /// `{"type": "sphere"}`.
    SphereObstacle {
        /// m.
        center_m: [f64; 3],
        /// m.
        radius_m: f64,
    }
);
obstacle_struct!(
    /// `{"type": "box"}`.
    BoxObstacle {
        /// Smallest corner, m.
        min_m: [f64; 3],
        /// Largest corner, m.
        max_m: [f64; 3],
    }
);
obstacle_struct!(
    /// `{"type": "points"}`.
    PointsObstacle {
        /// m.
        points_m: Vec<[f64; 3]>,
    }
);
obstacle_struct!(
    /// `{"type": "sampled"}`.
    SampledObstacle {
        /// The shape sampled.
        shape: BasicShapeFile,
        /// m.
        spacing_m: f64,
    }
);

/// A shape that can be sampled into points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum BasicShapeFile {
    /// Vertical cylinder on the ground.
    Cylinder(CylinderShape),
    /// Sphere.
    Sphere(SphereShape),
    /// Axis-aligned box.
    Box(BoxShape),
}

/// A cylinder's geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CylinderShape {
    /// Axis (x, y), m.
    pub center_xy_m: [f64; 2],
    /// m.
    pub radius_m: f64,
    /// m.
    pub height_m: f64,
}

/// A sphere's geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SphereShape {
    /// m.
    pub center_m: [f64; 3],
    /// m.
    pub radius_m: f64,
}

/// A box's geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// m.
    pub min_m: [f64; 3],
    /// m.
    pub max_m: [f64; 3],
}

/// `controller`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ControllerFile {
    /// Report §2 (RPY, feedback-linearised inner loop).
    Hierarchical(HierarchicalFile),
    /// Lee, Leok & McClamroch 2010.
    Geometric(GeometricFile),
}

/// Hierarchical gains (all required; a number means the same on every axis).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HierarchicalFile {
    /// K_p, 1/s².
    pub kp: Gain3,
    /// K_v, 1/s.
    pub kv: Gain3,
    /// K_ηp, 1/s².
    pub k_eta_p: Gain3,
    /// K_ηv, 1/s.
    pub k_eta_v: Gain3,
}

/// Geometric gains (all required).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GeometricFile {
    /// k_x, N/m.
    pub kp: Gain3,
    /// k_v, N·s/m.
    pub kv: Gain3,
    /// k_R, N·m/rad.
    pub kr: Gain3,
    /// k_Ω, N·m·s/rad.
    pub kw: Gain3,
}

/// The documented default controller.
pub fn default_controller() -> ControllerFile {
    ControllerFile::from_core(&ControllerSpec::default_hierarchical())
}

impl ControllerFile {
    /// The file form of a core controller spec.
    pub fn from_core(c: &ControllerSpec) -> ControllerFile {
        let g = |v: &Vec3| Gain3([v.x, v.y, v.z]);
        match c {
            ControllerSpec::Hierarchical(h) => ControllerFile::Hierarchical(HierarchicalFile {
                kp: g(&h.kp),
                kv: g(&h.kv),
                k_eta_p: g(&h.k_eta_p),
                k_eta_v: g(&h.k_eta_v),
            }),
            ControllerSpec::Geometric(h) => ControllerFile::Geometric(GeometricFile {
                kp: g(&h.kp),
                kv: g(&h.kv),
                kr: g(&h.kr),
                kw: g(&h.kw),
            }),
        }
    }

    /// `hierarchical` or `geometric`.
    pub fn kind(&self) -> &'static str {
        match self {
            ControllerFile::Hierarchical(_) => "hierarchical",
            ControllerFile::Geometric(_) => "geometric",
        }
    }

    /// The documented default gains of a controller kind, by name.
    pub fn default_for(kind: &str) -> Option<ControllerFile> {
        match kind {
            "hierarchical" => Some(ControllerFile::from_core(
                &ControllerSpec::default_hierarchical(),
            )),
            "geometric" => Some(ControllerFile::from_core(
                &ControllerSpec::default_geometric(),
            )),
            _ => None,
        }
    }
}

/// `simulation`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SimulationFile {
    /// s. Default 0.001 (the report's sampling time).
    #[serde(default = "d_dt")]
    pub dt_s: f64,
    /// s. Default 50 (the report's T_end).
    #[serde(default = "d_duration")]
    pub duration_s: f64,
    /// `rk4` (default) or `semi_implicit_euler`.
    #[serde(default)]
    pub integrator: IntegratorFile,
    /// Hz. Default 100; at most 1/dt_s.
    #[serde(default = "d_rate")]
    pub output_rate_hz: f64,
    /// Seed of every random draw. Default 0.
    #[serde(default)]
    pub seed: u64,
    /// m. Default 0.05.
    #[serde(default = "d_tol")]
    pub goal_tolerance_m: f64,
}

fn d_dt() -> f64 {
    0.001
}
fn d_duration() -> f64 {
    50.0
}
fn d_rate() -> f64 {
    100.0
}
fn d_tol() -> f64 {
    0.05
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

/// Why a scenario file was rejected: every problem, each at a path like `controller.kp[1]`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", .problems.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("\n"))]
pub struct ScenarioProblems {
    /// At least one.
    pub problems: Vec<Problem>,
}

impl ScenarioProblems {
    fn one(path: impl Into<String>, message: impl Into<String>) -> ScenarioProblems {
        ScenarioProblems {
            problems: vec![Problem {
                path: path.into(),
                message: message.into(),
            }],
        }
    }
}

/// A dotted path (`controller.kp[1]`) as an RFC 6901 JSON pointer (`/controller/kp/1`).
/// Total for any input: only a trailing `[digits]` is an index, anything else (a key a
/// client sent, brackets and all) is literal text. Regression: a key `[m]]x` once made the
/// bracket parsing slice backwards and panic (found by cargo-fuzz).
pub fn json_pointer(path: &str) -> String {
    if path.is_empty() || path == "." {
        return String::new();
    }
    let mut out = String::new();
    for part in path.split('.') {
        let mut rest = part;
        let mut indices = Vec::new();
        while rest.ends_with(']') {
            let Some(open) = rest.rfind('[') else { break };
            let index = &rest[open + 1..rest.len() - 1];
            if index.is_empty() || !index.bytes().all(|b| b.is_ascii_digit()) {
                break;
            }
            indices.push(index);
            rest = &rest[..open];
        }
        if !rest.is_empty() {
            out.push('/');
            out.push_str(&rest.replace('~', "~0").replace('/', "~1"));
        }
        for index in indices.iter().rev() {
            out.push('/');
            out.push_str(index);
        }
    }
    out
}

/// Parses JSON bytes into a [`ScenarioFile`], reporting the first structural problem at
/// its path.
pub fn parse_file(bytes: &[u8]) -> Result<ScenarioFile, ScenarioProblems> {
    if let Ok(root) = serde_json::from_slice::<Value>(bytes) {
        if let Some(path) = array_for_object(&root) {
            return Err(ScenarioProblems::one(path, "expected an object"));
        }
        if let Some(path) = non_string_tag(&root) {
            return Err(ScenarioProblems::one(
                path,
                "expected a string naming the kind",
            ));
        }
    }
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let result: Result<ScenarioFile, _> = serde_path_to_error::deserialize(de);
    let e = match result {
        Ok(file) => return Ok(file),
        Err(e) => e,
    };
    let path = e.path().to_string();
    let inner = e.into_inner();
    if inner.is_syntax() || inner.is_eof() || inner.is_io() {
        return Err(ScenarioProblems::one("", inner.to_string()));
    }
    let message = strip_position(&inner.to_string());
    let path = if path == "." { String::new() } else { path };
    // The document is valid JSON: find the exact field inside tagged sections.
    let (path, message) = match serde_json::from_slice::<Value>(bytes) {
        Ok(root) => refine(&root, path, message),
        Err(_) => (path, message),
    };
    Err(ScenarioProblems::one(path, message))
}

/// serde's derived structs also accept a JSON array (fields by position), which the file
/// format does not allow: the first section that should be an object and is not.
fn array_for_object(root: &Value) -> Option<String> {
    const SECTIONS: &[&str] = &[
        "vehicle",
        "vehicle.limits",
        "initial",
        "planner",
        "planner.yaw",
        "planner.stuck",
        "planner.escape",
        "controller",
        "simulation",
    ];
    if !root.is_object() {
        return Some(String::new());
    }
    for path in SECTIONS {
        if lookup(root, path).is_some_and(|v| !v.is_object()) {
            return Some((*path).to_string());
        }
    }
    if let Some(Value::Array(obstacles)) = root.get("obstacles") {
        for (i, o) in obstacles.iter().enumerate() {
            if !o.is_object() {
                return Some(format!("obstacles[{i}]"));
            }
            if o.get("shape").is_some_and(|v| !v.is_object()) {
                return Some(format!("obstacles[{i}].shape"));
            }
        }
    }
    None
}

/// serde's tagged enums also accept a variant's index as its tag (`"type": 0`): the first
/// tag that is present and not a string.
fn non_string_tag(root: &Value) -> Option<String> {
    let mut tags = vec![
        "planner.type".to_string(),
        "planner.yaw.mode".into(),
        "planner.escape.strategy".into(),
        "controller.type".into(),
    ];
    if let Some(Value::Array(obstacles)) = root.get("obstacles") {
        for i in 0..obstacles.len() {
            tags.push(format!("obstacles[{i}].type"));
            tags.push(format!("obstacles[{i}].shape.type"));
        }
    }
    tags.into_iter()
        .find(|path| lookup(root, path).is_some_and(|v| !v.is_string()))
}

/// serde_json appends " at line L column C"; the JSON path says more.
fn strip_position(message: &str) -> String {
    message
        .split(" at line ")
        .next()
        .unwrap_or(message)
        .to_string()
}

fn lookup<'a>(root: &'a Value, path: &str) -> Option<&'a Value> {
    let pointer = json_pointer(path);
    root.pointer(&pointer)
}

/// Deserializes `v` as `T`; on failure, the path inside `v` and the message.
fn inner_error<T: serde::de::DeserializeOwned>(v: Value) -> Option<(String, String)> {
    match serde_path_to_error::deserialize::<_, T>(v) {
        Ok(_) => None,
        Err(e) => {
            let p = e.path().to_string();
            Some((
                if p == "." { String::new() } else { p },
                strip_position(&e.into_inner().to_string()),
            ))
        }
    }
}

/// serde buffers internally tagged enums, so an error inside one reports only the enum's
/// path. Re-deserialize that node as the variant its tag names to find the field, and
/// repeat for tagged sections nested inside.
fn refine(root: &Value, path: String, message: String) -> (String, String) {
    let Some(Value::Object(node)) = lookup(root, &path) else {
        return (path, message);
    };
    let last = path.rsplit('.').next().unwrap_or("");
    let is_obstacle = last.starts_with("obstacles[") && last.ends_with(']');
    let tag_key = match last {
        "planner" | "controller" | "shape" => "type",
        "yaw" => "mode",
        "escape" => "strategy",
        _ if is_obstacle => "type",
        _ => return (path, message),
    };
    let Some(tag) = node.get(tag_key).and_then(Value::as_str) else {
        return (path, message);
    };
    let mut body = node.clone();
    body.remove(tag_key);
    let body = Value::Object(body);
    let found = match (last, tag) {
        ("planner", "poly7") => inner_error::<Poly7File>(body),
        ("planner", "apf") => inner_error::<ApfFile>(body),
        ("controller", "hierarchical") => inner_error::<HierarchicalFile>(body),
        ("controller", "geometric") => inner_error::<GeometricFile>(body),
        ("yaw", "constant") => inner_error::<ConstantYawFile>(body),
        ("yaw", "along_velocity") => inner_error::<AlongVelocityYawFile>(body),
        ("escape", "random_walk") => inner_error::<RandomWalkFile>(body),
        ("escape", "tangential") => inner_error::<TangentialFile>(body),
        ("shape", "cylinder") => inner_error::<CylinderShape>(body),
        ("shape", "sphere") => inner_error::<SphereShape>(body),
        ("shape", "box") => inner_error::<BoxShape>(body),
        (_, "cylinder") if is_obstacle => inner_error::<CylinderObstacle>(body),
        (_, "sphere") if is_obstacle => inner_error::<SphereObstacle>(body),
        (_, "box") if is_obstacle => inner_error::<BoxObstacle>(body),
        (_, "points") if is_obstacle => inner_error::<PointsObstacle>(body),
        (_, "sampled") if is_obstacle => inner_error::<SampledObstacle>(body),
        _ => None,
    };
    match found {
        Some((inner_path, inner_message)) if !inner_path.is_empty() => {
            refine(root, format!("{path}.{inner_path}"), inner_message)
        }
        Some((_, inner_message)) => (path, inner_message),
        None => (path, message),
    }
}

/// Parses and validates: JSON bytes to a runnable [`Scenario`].
pub fn parse(
    bytes: &[u8],
    limits: &ResourceLimits,
) -> Result<(ScenarioFile, Scenario), ScenarioProblems> {
    let file = parse_file(bytes)?;
    let scenario = file.to_scenario(limits)?;
    Ok((file, scenario))
}

fn v3(a: &[f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}

impl BasicShapeFile {
    fn to_core(&self) -> ShapeSpec {
        match self {
            BasicShapeFile::Cylinder(c) => ShapeSpec::Cylinder {
                center_xy_m: c.center_xy_m,
                radius_m: c.radius_m,
                height_m: c.height_m,
            },
            BasicShapeFile::Sphere(c) => ShapeSpec::Sphere {
                center_m: v3(&c.center_m),
                radius_m: c.radius_m,
            },
            BasicShapeFile::Box(c) => ShapeSpec::Box {
                min_m: v3(&c.min_m),
                max_m: v3(&c.max_m),
            },
        }
    }
}

impl ObstacleFile {
    fn to_core(&self) -> ObstacleSpec {
        let (shape, k_repulsive, influence_m) = match self {
            ObstacleFile::Cylinder(o) => (
                ShapeSpec::Cylinder {
                    center_xy_m: o.center_xy_m,
                    radius_m: o.radius_m,
                    height_m: o.height_m,
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Sphere(o) => (
                ShapeSpec::Sphere {
                    center_m: v3(&o.center_m),
                    radius_m: o.radius_m,
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Box(o) => (
                ShapeSpec::Box {
                    min_m: v3(&o.min_m),
                    max_m: v3(&o.max_m),
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Points(o) => (
                ShapeSpec::Points(o.points_m.iter().map(v3).collect()),
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Sampled(o) => (
                ShapeSpec::Sampled {
                    shape: Box::new(o.shape.to_core()),
                    spacing_m: o.spacing_m,
                },
                o.k_repulsive,
                o.influence_m,
            ),
        };
        ObstacleSpec {
            shape,
            k_repulsive,
            influence_m,
        }
    }
}

impl ControllerFile {
    /// The core form.
    pub fn to_core(&self) -> ControllerSpec {
        match self {
            ControllerFile::Hierarchical(h) => ControllerSpec::Hierarchical(HierarchicalGains {
                kp: v3(&h.kp.0),
                kv: v3(&h.kv.0),
                k_eta_p: v3(&h.k_eta_p.0),
                k_eta_v: v3(&h.k_eta_v.0),
            }),
            ControllerFile::Geometric(g) => ControllerSpec::Geometric(GeometricGains {
                kp: v3(&g.kp.0),
                kv: v3(&g.kv.0),
                kr: v3(&g.kr.0),
                kw: v3(&g.kw.0),
            }),
        }
    }
}

impl ScenarioFile {
    /// The core spec: a field-by-field mapping, with defaults that depend on other fields
    /// (the initial yaw) filled in.
    pub fn to_spec(&self) -> ScenarioSpec {
        let v = &self.vehicle;
        let initial_yaw = self.initial.euler_rad[2];
        let planner = match &self.planner {
            PlannerFile::Poly7(p) => PlannerSpec::RestToRest(RestToRestSpec {
                goal_m: v3(&p.goal_m),
                goal_yaw_rad: p.goal_yaw_rad.unwrap_or(initial_yaw),
                arrival_time_s: p.arrival_time_s,
                start_time_s: p.start_time_s,
            }),
            PlannerFile::Apf(a) => PlannerSpec::PotentialField(PotentialFieldParams {
                goal_m: v3(&a.goal_m),
                k_attractive: a.k_attractive,
                k_repulsive: a.k_repulsive,
                influence_m: a.influence_m,
                gamma: a.gamma,
                force_use: match a.force_use {
                    ForceUseFile::Velocity => ForceUse::Velocity,
                    ForceUseFile::Acceleration => ForceUse::Acceleration {
                        damping_1_s: a.damping_1_s,
                    },
                },
                filter_time_constant_s: a.filter_time_constant_s,
                yaw: match &a.yaw {
                    YawFile::Constant(y) => YawMode::Constant(y.yaw_rad.unwrap_or(initial_yaw)),
                    YawFile::AlongVelocity(y) => YawMode::AlongVelocity {
                        min_speed_m_s: y.min_speed_m_s,
                    },
                },
                stuck: StuckDetection {
                    dwell_s: a.stuck.dwell_s,
                    force_threshold: a.stuck.force_threshold,
                    progress_threshold_m: a.stuck.progress_threshold_m,
                    min_goal_distance_m: a.stuck.min_goal_distance_m,
                },
                escape: match &a.escape {
                    EscapeFile::None => EscapeStrategy::None,
                    EscapeFile::RandomWalk(w) => EscapeStrategy::RandomWalk {
                        duration_s: w.duration_s,
                        speed_m_s: w.speed_m_s,
                        max_attempts: w.max_attempts,
                        seed: self.simulation.seed,
                    },
                    EscapeFile::Tangential(t) => EscapeStrategy::Tangential {
                        gain: t.gain,
                        max_attempts: t.max_attempts,
                    },
                },
            }),
        };
        ScenarioSpec {
            name: self.name.clone(),
            vehicle: VehicleSpec {
                mass_kg: v.mass_kg,
                inertia_kg_m2: Mat3::from_fn(|i, j| v.inertia_kg_m2.0[i][j]),
                gravity_m_s2: v.gravity_m_s2,
                limits: ActuatorLimits {
                    thrust_min_n: v.limits.thrust_min_n,
                    thrust_max_n: v.limits.thrust_max_n,
                    torque_max_nm: v.limits.torque_max_nm.map(|g| v3(&g.0)),
                },
                external_force_n: v3(&v.external_force_n),
                external_torque_nm: v3(&v.external_torque_nm),
                collision_radius_m: v.collision_radius_m,
            },
            initial: InitialSpec {
                position_m: v3(&self.initial.position_m),
                velocity_m_s: v3(&self.initial.velocity_m_s),
                euler_rad: v3(&self.initial.euler_rad),
                omega_rad_s: v3(&self.initial.omega_rad_s),
            },
            planner,
            obstacles: self.obstacles.iter().map(ObstacleFile::to_core).collect(),
            ground: self.ground,
            controller: self.controller.to_core(),
            simulation: SimulationSpec {
                dt_s: self.simulation.dt_s,
                duration_s: self.simulation.duration_s,
                integrator: match self.simulation.integrator {
                    IntegratorFile::Rk4 => Integrator::Rk4,
                    IntegratorFile::SemiImplicitEuler => Integrator::SemiImplicitEuler,
                },
                output_rate_hz: self.simulation.output_rate_hz,
                seed: self.simulation.seed,
                goal_tolerance_m: self.simulation.goal_tolerance_m,
            },
        }
    }

    /// Validates into a runnable scenario.
    pub fn to_scenario(&self, limits: &ResourceLimits) -> Result<Scenario, ScenarioProblems> {
        Scenario::new(self.to_spec(), limits).map_err(|e| ScenarioProblems {
            problems: e.problems,
        })
    }

    /// The same scenario with another controller.
    pub fn with_controller(&self, controller: ControllerFile) -> ScenarioFile {
        let mut f = self.clone();
        f.controller = controller;
        f
    }

    /// Canonical JSON (every default written out, keys sorted): the form that is hashed
    /// and stored with results.
    pub fn canonical_json(&self) -> String {
        let value = serde_json::to_value(self).unwrap_or(Value::Null);
        value.to_string()
    }
}
