//! A whole scenario file: the document's type, reading it (one pass, and every structural
//! problem at once when that fails), its JSON Schema, and its conversion into the core's
//! parts and then a validated [`Scenario`], every problem of the core's mapped back to its
//! path.

use schemars::JsonSchema;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Value, json};

use quadsim_core::disturbance::{DrydenParams, Gust};
use quadsim_core::plan::{
    EscapeStrategy, Filter, ForceUse, PotentialFieldParams, StuckDetection, YawMode,
};
use quadsim_core::plan::{MinSnapParams, SampledParams, SnapWaypoint, Waypoint};
use quadsim_core::vehicle::ActuatorLimits;
use quadsim_core::{
    CloudBudget, DisturbanceField, Disturbances, Drag, EstimatorParams, Field, Frame, InitialState,
    Integrator, Mat3, Part, Parts, PlannerField, PlannerParams, ResourceLimits, RestToRestParams,
    Scenario, SimulationParams, StandIns, Vec3, Vehicle, VehicleField, WaypointParams, Wind,
    WrenchProfile, presets,
};

use crate::scenario::paths::{
    CONTROLLER_RANK, Rank, axis, join_path, object, path_of, rank, some_object, strip_position,
    unmark,
};
use crate::scenario::problem::{Problem, ScenarioProblems};
use crate::scenario::schema::{bound, title_variants};
use crate::scenario::wire::controller::{ControllerFile, ModelFile, default_controller};
use crate::scenario::wire::obstacles::{ObstacleFile, placeholder};
use crate::scenario::wire::planner::{EscapeFile, FilterFile, ForceUseFile, PlannerFile, YawFile};
use crate::scenario::wire::sensors::{SensorsFile, StateEstimatorFile};
use crate::scenario::wire::simulation::{InitialFile, IntegratorFile, SimulationFile};
use crate::scenario::wire::v3;
use crate::scenario::wire::vehicle::{LayoutFile, RotorsFile, VehicleFile, vehicle_with_preset};
use crate::scenario::wire::wind::{DisturbanceFile, EstimatorFile, WindFile};

/// A whole scenario file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// The JSON Schema the file follows, for editors: accepted and dropped, so it is no
    /// part of the scenario, its canonical text or its hash.
    #[serde(rename = "$schema", default, skip_serializing)]
    pub schema: Option<String>,
    /// Name shown in outputs. Default `"unnamed"`.
    #[serde(default = "default_name")]
    #[schemars(transform = bound::name)]
    pub name: String,
    /// Free text for readers. Default empty.
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The vehicle. Default: the report's course model.
    #[serde(default, deserialize_with = "vehicle_with_preset")]
    pub vehicle: VehicleFile,
    /// The initial state (its `position_m` is required).
    #[serde(deserialize_with = "object")]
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
    #[serde(default, deserialize_with = "object")]
    pub simulation: SimulationFile,
    /// External wrenches in time, summed. Default none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub disturbances: Vec<DisturbanceFile>,
    /// The wind; it acts through `vehicle.drag`. Default still air.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "some_object"
    )]
    pub wind: Option<WindFile>,
    /// The momentum-based wrench estimator. Default none.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "some_object"
    )]
    pub estimator: Option<EstimatorFile>,
    /// What the vehicle measures. Default none: the controllers get the true state.
    #[serde(
        default,
        skip_serializing_if = "Option::is_none",
        deserialize_with = "some_object"
    )]
    pub sensors: Option<SensorsFile>,
    /// The estimator the controllers run on. Default `{"type": "truth"}`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_estimator: Option<StateEstimatorFile>,
}

fn default_name() -> String {
    "unnamed".into()
}

/// The first structural problem of a deserialisation (of bytes or of a parsed value), at
/// its exact path.
pub fn structural(e: serde_path_to_error::Error<serde_json::Error>) -> ScenarioProblems {
    let outer = e.path().to_string();
    let inner = e.into_inner();
    if inner.is_syntax() || inner.is_eof() || inner.is_io() {
        let mut p = ScenarioProblems::one("", inner.to_string());
        p.syntax = true;
        return p;
    }
    let message = inner.to_string();
    let (deeper, message) = unmark(&message);
    ScenarioProblems::one(join_path(&outer, deeper), strip_position(message))
}

/// Parses JSON bytes into a [`ScenarioFile`] in one pass; when that fails, reports every
/// structural problem of the document at once (see [`mod@crate::scenario::structural`]).
pub fn parse_file(bytes: &[u8]) -> Result<ScenarioFile, ScenarioProblems> {
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let Root(file) = serde_path_to_error::deserialize(&mut *de).map_err(|e| {
        let first = structural(e);
        match serde_json::from_slice::<Value>(bytes) {
            Ok(doc) if !first.syntax => every_structural(&doc, first),
            _ => first,
        }
    })?;
    de.end().map_err(|e| {
        let mut p = ScenarioProblems::one("", e.to_string());
        p.syntax = true;
        p
    })?;
    Ok(file)
}

/// Reads a [`ScenarioFile`] from a JSON value already parsed (a section of a comparison
/// or a batch), reporting every structural problem when it is not one.
pub fn file_from_value(value: Value) -> Result<ScenarioFile, ScenarioProblems> {
    match serde_path_to_error::deserialize(&value) {
        Ok(Root(file)) => Ok(file),
        Err(e) => Err(every_structural(&value, structural(e))),
    }
}

/// Every structural problem of `doc`, serde's `first` among them (kept should the
/// schema's walk miss it: serde is the one that refuses).
fn every_structural(doc: &Value, first: ScenarioProblems) -> ScenarioProblems {
    let mut problems = crate::scenario::structural::problems(&SCHEMA, doc);
    for p in first.problems {
        if !problems.iter().any(|q| q.path == p.path) {
            problems.push(p);
        }
    }
    ScenarioProblems {
        problems,
        syntax: false,
    }
}

/// Parses and validates: JSON bytes to a runnable [`Scenario`]; when they are not one,
/// every problem at once: the structural ones, and the value rules of every section that
/// did read.
pub fn parse(
    bytes: &[u8],
    limits: &ResourceLimits,
) -> Result<(ScenarioFile, Scenario), ScenarioProblems> {
    match parse_file(bytes) {
        Ok(file) => {
            let scenario = file.to_scenario(limits)?;
            Ok((file, scenario))
        }
        Err(p) if p.syntax => Err(p),
        Err(p) => Err(match serde_json::from_slice::<Value>(bytes) {
            Ok(doc) => with_value_problems(&doc, p, limits),
            Err(_) => p,
        }),
    }
}

/// Parses and validates a JSON value already parsed (a section of a comparison, a
/// batch's child): [`parse`] without the bytes.
pub fn validate(
    value: &Value,
    limits: &ResourceLimits,
) -> Result<(ScenarioFile, Scenario), ScenarioProblems> {
    match serde_path_to_error::deserialize(value) {
        Ok(Root(file)) => {
            let scenario = file.to_scenario(limits)?;
            Ok((file, scenario))
        }
        Err(e) => Err(with_value_problems(
            value,
            every_structural(value, structural(e)),
            limits,
        )),
    }
}

/// Valid stand-ins for the required sections, put in when one is missing or broken so
/// that the rest can be checked.
fn required_stand_ins() -> [(&'static str, Value); 2] {
    [
        ("initial", json!({"position_m": [0.0, 0.0, -1.0]})),
        (
            "planner",
            json!({"type": "poly7", "goal_m": [0.0, 0.0, -2.0]}),
        ),
    ]
}

/// The top-level section of a problem's path: `vehicle` of `vehicle.rotors.layout`,
/// `obstacles` of `obstacles[2].radius_m`, empty for the document itself.
fn section(path: &str) -> &str {
    path.split(['.', '[']).next().unwrap_or_default()
}

/// The core's part that a top-level section fills.
fn part_of(section: &str) -> Option<Part> {
    Some(match section {
        "$schema" | "name" | "description" => Part::Name,
        "vehicle" => Part::Vehicle,
        "initial" => Part::Initial,
        "planner" => Part::Planner,
        "obstacles" | "ground" => Part::Obstacles,
        "controller" => Part::Controller,
        "simulation" => Part::Simulation,
        "disturbances" | "wind" => Part::Disturbances,
        "estimator" => Part::Estimator,
        "sensors" => Part::Sensors,
        "state_estimator" => Part::StateEstimator,
        _ => return None,
    })
}

/// Validation in one answer: `structural` (every structural problem of `doc`), then the
/// value rules of every section that did parse and the rules between sections wherever
/// the sections they read parsed. Each broken section is left out for its default (a
/// required one for a valid stand-in), the core is told which parts stand in, and no
/// problem is reported inside a broken section but its structural ones.
fn with_value_problems(
    doc: &Value,
    mut structural: ScenarioProblems,
    limits: &ResourceLimits,
) -> ScenarioProblems {
    let Some(map) = doc.as_object() else {
        return structural;
    };
    let mut broken: Vec<&str> = structural
        .problems
        .iter()
        .map(|p| section(&p.path))
        .collect();
    broken.sort_unstable();
    broken.dedup();
    let mut repaired = map.clone();
    repaired.retain(|key, _| !broken.contains(&key.as_str()));
    let mut stand_ins = broken
        .iter()
        .filter_map(|s| part_of(s))
        .fold(StandIns::NONE, StandIns::with);
    for (key, stand_in) in required_stand_ins() {
        if !repaired.contains_key(key) {
            repaired.insert(key.to_owned(), stand_in);
            stand_ins = part_of(key).map_or(stand_ins, |p| stand_ins.with(p));
        }
    }
    // A document that still does not read (a problem the sections cannot isolate) keeps
    // its structural answer.
    let Ok(Root(file)) = serde_json::from_value(Value::Object(repaired)) else {
        return structural;
    };
    if let Err(values) = file.checked(limits, stand_ins) {
        let broken: Vec<String> = broken.into_iter().map(str::to_owned).collect();
        structural.problems.extend(
            (values.problems.into_iter()).filter(|p| !broken.iter().any(|b| b == section(&p.path))),
        );
    }
    structural
}

/// The whole document: an object.
pub(crate) struct Root(pub(crate) ScenarioFile);

impl<'de> Deserialize<'de> for Root {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Root, D::Error> {
        object(d).map(Root)
    }
}

/// The JSON Schema (2020-12) of a scenario file, standalone (`$defs`): what editors
/// validate against (a file names it in `$schema`), with the bounds the validator checks
/// one value against. Served at `/v1/schemas/scenario.json`, committed as
/// `openapi/scenario.schema.json`.
pub fn scenario_schema() -> Value {
    PUBLISHED.clone()
}

/// [`SCHEMA`] as published: its tagged unions discriminated (`if`/`then` on the tag), so
/// that a validator reports a section against the variant it names. The structural check
/// walks the `oneOf` form, which says the same.
static PUBLISHED: std::sync::LazyLock<Value> = std::sync::LazyLock::new(|| {
    let mut schema = SCHEMA.clone();
    super::schema::discriminate(&mut schema);
    schema
});

/// Generated once: the structural check reads it on every refused file.
pub(crate) static SCHEMA: std::sync::LazyLock<Value> = std::sync::LazyLock::new(|| {
    let mut generator = schemars::generate::SchemaSettings::draft2020_12().into_generator();
    let mut root = generator.root_schema_for::<ScenarioFile>().to_value();
    if let Some(Value::Object(defs)) = root.get_mut("$defs") {
        for (name, schema) in defs.iter_mut() {
            title_variants(name, schema);
        }
    }
    root["$id"] = json!("https://quadsim.dev/schemas/scenario.json");
    root
});

/// Each waypoint's heading: its own, or the one before it (the start's for the first).
fn headings(
    given: impl Iterator<Item = Option<f64>>,
    initial_yaw_rad: f64,
) -> impl Iterator<Item = f64> {
    given.scan(initial_yaw_rad, |yaw, g| {
        *yaw = g.unwrap_or(*yaw);
        Some(*yaw)
    })
}

impl ScenarioFile {
    /// Each leg's duration: its own, or its length over `mean_speed_m_s` from the point
    /// before (the start for the first). The mean speed is the format's (the core sees
    /// durations), so it and the durations it gives are checked here.
    fn leg_durations(
        &self,
        legs: impl Iterator<Item = ([f64; 3], Option<f64>)>,
        mean_speed_m_s: Option<f64>,
        found: &mut Vec<(Rank, Problem)>,
    ) -> Vec<f64> {
        let speed = match mean_speed_m_s.map(quadsim_core::Positive::new) {
            Some(Err(rule)) => {
                found.push((
                    rank(&Field::Planner(PlannerField::Waypoints)),
                    Problem::new("planner.mean_speed_m_s", &rule),
                ));
                Some(1.0)
            }
            Some(Ok(v)) => Some(v.get()),
            None => None,
        };
        let mut from = v3(&self.initial.position_m);
        let mut durations = Vec::new();
        for (i, (to, duration_s)) in legs.enumerate() {
            let to = v3(&to);
            let at = || rank(&Field::Planner(PlannerField::WaypointDuration(i)));
            let path = || format!("planner.waypoints[{i}].duration_s");
            durations.push(match (duration_s, speed) {
                (Some(d), _) => d,
                (None, Some(speed)) => {
                    let length_m = (to - from).norm();
                    let d = length_m / speed;
                    let dt = self.simulation.dt_s;
                    if length_m > 0.0 && dt.is_finite() && d < dt {
                        // Said at the default's own field, with what made it.
                        found.push((at(), Problem {
                            path: path(),
                            message: format!(
                                "defaults to the leg's length over mean_speed_m_s ({length_m} m / {speed} m/s = {d:e} s), shorter than one step of the run ({dt} s): give a duration_s or a lower mean_speed_m_s"
                            ),
                        }));
                        dt
                    } else {
                        d
                    }
                }
                (None, None) => {
                    found.push((at(), Problem {
                        path: path(),
                        message: "is required without mean_speed_m_s".into(),
                    }));
                    1.0
                }
            });
            from = to;
        }
        durations
    }

    /// The core's parts: a field-by-field mapping, with the defaults that depend on
    /// other fields (the initial yaw) filled in, gains checked and clouds built. The
    /// problems found on the way are returned with the parts (whose failed pieces are
    /// stand-ins, so the core can still check the rest).
    fn to_parts(&self, limits: &ResourceLimits) -> (Parts, Vec<(Rank, Problem)>) {
        let v = &self.vehicle;
        let initial_yaw = self.initial.euler_rad[2];
        let mut found = Vec::new();
        let planner = match &self.planner {
            PlannerFile::Poly7(p) => PlannerParams::RestToRest(RestToRestParams {
                goal_m: v3(&p.goal_m),
                goal_yaw_rad: p.goal_yaw_rad.unwrap_or(initial_yaw),
                arrival_time_s: p.arrival_time_s,
                start_time_s: p.start_time_s,
            }),
            PlannerFile::Poly7Waypoints(w) => {
                let legs = w.waypoints.iter().map(|p| (p.position_m, p.duration_s));
                let durations = self.leg_durations(legs, w.mean_speed_m_s, &mut found);
                let yaws = headings(w.waypoints.iter().map(|p| p.yaw_rad), initial_yaw);
                let waypoints = (w.waypoints.iter().zip(durations).zip(yaws))
                    .map(|((p, duration_s), yaw_rad)| Waypoint {
                        position_m: v3(&p.position_m),
                        yaw_rad,
                        duration_s,
                    })
                    .collect();
                PlannerParams::Waypoints(WaypointParams {
                    waypoints,
                    start_time_s: w.start_time_s,
                })
            }
            PlannerFile::MinSnap(w) => {
                let legs = w.waypoints.iter().map(|p| (p.position_m, p.duration_s));
                let durations = self.leg_durations(legs, w.mean_speed_m_s, &mut found);
                let yaws = headings(w.waypoints.iter().map(|p| p.yaw_rad), initial_yaw);
                let waypoints = (w.waypoints.iter().zip(durations).zip(yaws))
                    .map(|((p, duration_s), yaw_rad)| SnapWaypoint {
                        position_m: v3(&p.position_m),
                        yaw_rad,
                        duration_s,
                        velocity_m_s: p.velocity_m_s.as_ref().map(v3),
                        acceleration_m_s2: p.acceleration_m_s2.as_ref().map(v3),
                    })
                    .collect();
                PlannerParams::MinSnap(MinSnapParams {
                    waypoints,
                    start_time_s: w.start_time_s,
                    refine_times: w.refine_times,
                    max_speed_m_s: w.max_speed_m_s,
                    max_acceleration_m_s2: w.max_acceleration_m_s2,
                    time_scaling: w.time_scaling,
                })
            }
            PlannerFile::Sampled(f) => {
                let s = &f.samples;
                let vectors =
                    |v: &Option<Vec<[f64; 3]>>| v.as_ref().map(|v| v.iter().map(v3).collect());
                PlannerParams::Sampled(SampledParams {
                    t_s: s.t_s.clone(),
                    position_m: s.position_m.iter().map(v3).collect(),
                    yaw_rad: s
                        .yaw_rad
                        .clone()
                        .unwrap_or_else(|| vec![initial_yaw; s.t_s.len()]),
                    velocity_m_s: vectors(&s.velocity_m_s),
                    acceleration_m_s2: vectors(&s.acceleration_m_s2),
                })
            }
            PlannerFile::Apf(a) => PlannerParams::PotentialField(PotentialFieldParams {
                goal_m: v3(&a.goal_m),
                waypoints: a.waypoints.iter().map(v3).collect(),
                switch_radius_m: a
                    .switch_radius_m
                    .unwrap_or(quadsim_core::plan::SWITCH_RADIUS_M),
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
                filter: match &a.filter {
                    None => Filter::Continuous {
                        time_constant_s: a.filter_time_constant_s,
                    },
                    Some(FilterFile::Ema(e)) => Filter::Ema { alpha: e.alpha },
                },
                yaw: match &a.yaw {
                    YawFile::Constant(y) => YawMode::Constant(y.yaw_rad.unwrap_or(initial_yaw)),
                    YawFile::AlongVelocity(y) => YawMode::AlongVelocity {
                        min_speed_m_s: y.min_speed_m_s,
                    },
                },
                stuck: StuckDetection {
                    enabled: a.stuck.enabled,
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
                    },
                    EscapeFile::Tangential(t) => EscapeStrategy::Tangential {
                        gain: t.gain,
                        max_attempts: t.max_attempts,
                    },
                },
            }),
        };
        // The damping is the core's only in acceleration use; a file's value is still
        // checked (the schema bounds it whatever the use), so no bad number passes unseen.
        if let PlannerFile::Apf(a) = &self.planner
            && a.force_use == ForceUseFile::Velocity
            && let Err(rule) = quadsim_core::Positive::new(a.damping_1_s)
        {
            let field = Field::Planner(PlannerField::Damping);
            found.push((rank(&field), Problem::new(path_of(field), &rule)));
        }
        // An arm length places the rotors; the core sees only their positions, so the
        // length itself is checked here, at its own path (the plant's and the model's).
        let layouts = [
            (
                self.vehicle.rotors.as_ref().map(|r| &r.layout),
                "vehicle.rotors.layout",
                rank(&Field::Vehicle(VehicleField::Rotors)),
            ),
            (
                self.controller.model().and_then(|m| m.layout.as_ref()),
                "controller.model.layout",
                CONTROLLER_RANK,
            ),
        ];
        for (layout, at, rank) in layouts {
            if let Some(LayoutFile::X(a) | LayoutFile::Plus(a)) = layout
                && let Err(rule) = quadsim_core::Positive::new(a.arm_length_m)
            {
                found.push((rank, Problem::new(format!("{at}.arm_length_m"), &rule)));
            }
        }
        // Likewise the continuous filter's time constant under the discrete law.
        if let PlannerFile::Apf(a) = &self.planner
            && a.filter.is_some()
            && let Err(rule) = quadsim_core::Positive::new(a.filter_time_constant_s)
        {
            let field = Field::Planner(PlannerField::FilterTimeConstant);
            found.push((rank(&field), Problem::new(path_of(field), &rule)));
        }
        let controller = match self.controller.to_core() {
            Ok(c) => c,
            Err(problems) => {
                found.extend(problems.into_iter().map(|p| {
                    (
                        CONTROLLER_RANK,
                        Problem {
                            path: join_path("controller", &p.path),
                            message: p.message,
                        },
                    )
                }));
                // A stand-in, so the core checks the rest; the problems above stand.
                presets::hierarchical(1.0, 1.0, 1.0, 1.0)
            }
        };
        let mut budget = CloudBudget::new(limits);
        let obstacles = if limits.admits_obstacles(self.obstacles.len()) {
            self.obstacles
                .iter()
                .enumerate()
                .map(|(i, o)| match o.to_core(&mut budget) {
                    Ok(o) => o,
                    Err(problems) => {
                        found.extend(problems.into_iter().map(|p| {
                            let field = Field::Obstacle(i, p.field);
                            (rank(&field), Problem::new(path_of(field), &p.rule))
                        }));
                        placeholder()
                    }
                })
                .collect()
        } else {
            // Over the limit: the core says so once; nothing is built.
            vec![placeholder(); self.obstacles.len()]
        };
        let mut wrenches: Vec<WrenchProfile> = self
            .disturbances
            .iter()
            .map(DisturbanceFile::to_core)
            .collect();
        // The vehicle's constant wrench of older files: the same as `constant` entries, after
        // the list (a force adds nothing to the torque, so the sums are the old ones, bit for bit).
        if v.external_force_n.iter().any(|&x| x != 0.0) {
            wrenches.push(WrenchProfile::constant(
                Frame::World,
                v3(&v.external_force_n),
                Vec3::zeros(),
            ));
        }
        if v.external_torque_nm.iter().any(|&x| x != 0.0) {
            wrenches.push(WrenchProfile::constant(
                Frame::Body,
                Vec3::zeros(),
                v3(&v.external_torque_nm),
            ));
        }
        let wind = self
            .wind
            .as_ref()
            .map(|w| Wind {
                mean_m_s: v3(&w.mean_m_s),
                gusts: w
                    .gusts
                    .iter()
                    .map(|g| Gust {
                        start_s: g.start_s,
                        length_s: g.length_s,
                        amplitude_m_s: v3(&g.amplitude_m_s),
                    })
                    .collect(),
                turbulence: w.turbulence.as_ref().map(|t| DrydenParams {
                    w20_m_s: t.w20_m_s,
                    // Default: where the vehicle starts (NED: altitude −z), within the model's domain.
                    altitude_m: t.altitude_m.unwrap_or(
                        (-self.initial.position_m[2])
                            .max(quadsim_core::disturbance::DRYDEN_ALTITUDE_M.0),
                    ),
                    airspeed_m_s: t.airspeed_m_s,
                }),
            })
            .unwrap_or_default();
        let sensors = self
            .sensors
            .as_ref()
            .map(|s| s.to_core(self.simulation.dt_s))
            .unwrap_or_default();
        let state_estimator = self
            .state_estimator
            .as_ref()
            .and_then(|e| e.to_core(&sensors));
        let parts = Parts {
            name: self.name.clone(),
            vehicle: Vehicle {
                mass_kg: v.mass_kg,
                inertia_kg_m2: Mat3::from_fn(|i, j| v.inertia_kg_m2.0[i][j]),
                inertia_inv_kg_m2: Mat3::identity(),
                gravity_m_s2: v.gravity_m_s2,
                limits: ActuatorLimits {
                    thrust_min_n: v.limits.thrust_min_n,
                    thrust_max_n: v.limits.thrust_max_n,
                    torque_max_nm: v.limits.torque_max_nm.map(|g| v3(&g.0)),
                },
                drag: Drag {
                    linear_n_s_m: v3(&v.drag.linear_n_s_m),
                    quadratic_n_s2_m2: v3(&v.drag.quadratic_n_s2_m2),
                },
                collision_radius_m: v.collision_radius_m,
            },
            initial: InitialState {
                position_m: v3(&self.initial.position_m),
                velocity_m_s: v3(&self.initial.velocity_m_s),
                euler_rad: v3(&self.initial.euler_rad),
                omega_rad_s: v3(&self.initial.omega_rad_s),
            },
            planner,
            obstacles,
            ground: self.ground,
            controller,
            simulation: SimulationParams {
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
            disturbances: Disturbances { wrenches, wind },
            estimator: self.estimator.as_ref().map(|e| EstimatorParams {
                order: e.order,
                c0_1_s: e.c0_1_s,
            }),
            rotors: v.rotors.as_ref().map(RotorsFile::to_core),
            model: self
                .controller
                .model()
                .map(ModelFile::to_core)
                .unwrap_or_default(),
            sensors,
            state_estimator,
        };
        (parts, found)
    }

    /// Validates into a runnable scenario, reporting every problem at its path.
    pub fn to_scenario(&self, limits: &ResourceLimits) -> Result<Scenario, ScenarioProblems> {
        self.checked(limits, StandIns::NONE)
    }

    /// [`Self::to_scenario`] with `stand_ins` for sections a caller could not read.
    fn checked(
        &self,
        limits: &ResourceLimits,
        stand_ins: StandIns,
    ) -> Result<Scenario, ScenarioProblems> {
        let (parts, found) = self.to_parts(limits);
        let core = if found.is_empty() && stand_ins == StandIns::NONE {
            match Scenario::new(parts, limits) {
                Ok(s) => return Ok(s),
                Err(e) => e.problems,
            }
        } else {
            // Some parts are stand-ins: the rules that read them are left out.
            let stand_ins = (found.iter())
                .filter_map(|(_, p)| part_of(section(&p.path)))
                .fold(stand_ins, StandIns::with);
            parts.problems(limits, stand_ins)
        };
        let listed = self.disturbances.len();
        let at = |f: Field| match f {
            // The vehicle's own constant wrench, converted after the list.
            Field::Disturbance(i, DisturbanceField::Force(a)) if i >= listed => {
                axis("vehicle.external_force_n", a)
            }
            Field::Disturbance(i, DisturbanceField::Torque(a)) if i >= listed => {
                axis("vehicle.external_torque_nm", a)
            }
            f => path_of(f),
        };
        let mut all: Vec<(Rank, Problem)> = found;
        all.extend(
            core.into_iter()
                .map(|p| (rank(&p.field), Problem::new(at(p.field), &p.rule))),
        );
        all.sort_by_key(|(rank, _)| *rank);
        Err(ScenarioProblems {
            problems: all.into_iter().map(|(_, p)| p).collect(),
            syntax: false,
        })
    }

    /// The same scenario with another controller.
    pub fn with_controller(&self, controller: ControllerFile) -> ScenarioFile {
        let mut f = self.clone();
        f.controller = controller;
        f
    }

    /// The controller of `kind` a comparison runs: this file's own when it is of that
    /// kind, else the kind's documented defaults, compensating the estimate when this
    /// file's controller does (the comparison is then of controllers that all use it);
    /// `None` for an unknown kind.
    pub fn controller_of_kind(&self, kind: &str) -> Option<ControllerFile> {
        if self.controller.kind() == kind {
            return Some(self.controller.clone());
        }
        Some(ControllerFile::default_for(kind)?.sharing(&self.controller))
    }

    /// A comparison's controller entry (`{"type": …, …}`) laid over the gains of its kind
    /// ([`Self::controller_of_kind`]): a kind alone takes them all, an entry naming one
    /// gain or `compensate_estimate` changes only that. `None` for an unknown kind; the
    /// error of the merged entry otherwise, at its path inside it.
    pub fn controller_overlaid(
        &self,
        kind: &str,
        entry: &Value,
    ) -> Option<Result<ControllerFile, serde_path_to_error::Error<serde_json::Error>>> {
        let base = self.controller_of_kind(kind)?;
        let mut merged = match serde_json::to_value(&base) {
            Ok(Value::Object(m)) => m,
            _ => serde_json::Map::new(),
        };
        if let Some(given) = entry.as_object() {
            merged.extend(given.clone());
        }
        Some(serde_path_to_error::deserialize(Value::Object(merged)))
    }

    /// Canonical JSON (every default written out, keys sorted): the form that is hashed
    /// and stored with results.
    pub fn canonical_json(&self) -> String {
        let value = serde_json::to_value(self).unwrap_or(Value::Null);
        value.to_string()
    }
}
