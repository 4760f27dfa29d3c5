//! The scenario file format (JSON): serde types with a documented default for every field
//! a scenario need not say, converted straight into the core's parts
//! ([`quadsim_core::Parts`]) and validated into a [`quadsim_core::Scenario`] by
//! [`parse`]. This file is the one place that knows the format: every field name, every
//! default (or the core value it takes), every JSON path. The core reports a problem with
//! a typed field; `ScenarioFile::to_parts` maps it to its path here. Unknown fields are
//! rejected. Structural errors (bad JSON, wrong types, unknown fields) are reported at
//! their JSON path, inside tagged sections too; then the core's checks report every
//! remaining problem at once.
//!
//! Frames and units: world NED (z down, so altitude is −z), SI units, angles in rad, Euler
//! angles ZYX (R = Rz(ψ) Ry(θ) Rx(φ)).

use std::borrow::Cow;
use std::fmt;

use schemars::{JsonSchema, Schema, SchemaGenerator, json_schema};
use serde::de::{DeserializeOwned, Error as _};
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::{Value, json};

use quadsim_core::control::{
    Controller, GeometricController, GeometricGains, HierarchicalController, HierarchicalGains,
    PassivityController, PassivityGains,
};
use quadsim_core::disturbance::{DrydenParams, Gust};
use quadsim_core::ground_effect::{CeilingEffect, GroundEffect};
use quadsim_core::plan::Waypoint;
use quadsim_core::plan::{
    EscapeStrategy, Filter, ForceUse, PotentialFieldParams, StuckDetection, YawMode,
};
use quadsim_core::rotor::{Layout, MotorLag, Rotor, RotorParams, RotorSet, Spin};
use quadsim_core::vehicle::ActuatorLimits;
use quadsim_core::world::{Obstacle, Shape};
use quadsim_core::{
    Airframe, AirframeParams, CloudBudget, DisturbanceField, Disturbances, Drag, EstimatorField,
    EstimatorParams, Field, Frame, InitialField, InitialState, Integrator, Invalid, Mat3,
    ObstacleField, Parts, PlannerField, PlannerParams, Positive3, Profile, ResourceLimits,
    RestToRestParams, Scenario, SimulationField, SimulationParams, SolidField, Vec3, Vehicle,
    VehicleField, WaypointParams, Wind, WindField, WrenchProfile, bounds, presets,
};

// ---- Sections with exact paths ------------------------------------------------------
//
// serde buffers a section it cannot deserialise in one pass (an internally tagged enum),
// and an error inside a buffered section reports only the section's path. So every
// section that must be an object, and every tagged one, goes through the two helpers
// below: the section is read as a JSON value, its variant (if any) chosen by the tag,
// and the body deserialised with its own path tracker; the path inside travels in the
// error's message between two `PATH_MARK`s and [`parse_file`] joins it to the outer one.

/// Delimits a path carried inside an error message (a control character: no field name
/// of the format contains it, and the paths carried are of known fields only).
const PATH_MARK: char = '\u{1}';

/// `(path inside, message)` of a message that may carry a path.
fn unmark(message: &str) -> (&str, &str) {
    message
        .strip_prefix(PATH_MARK)
        .and_then(|rest| rest.split_once(PATH_MARK))
        .unwrap_or(("", message))
}

/// `outer` then `inner`, as serde_path_to_error spells paths (`a.b[2].c`).
fn join_path(outer: &str, inner: &str) -> String {
    let outer = if outer == "." { "" } else { outer };
    match (outer.is_empty(), inner.is_empty()) {
        (_, true) => outer.to_string(),
        (true, false) => inner.to_string(),
        (false, false) if inner.starts_with('[') => format!("{outer}{inner}"),
        (false, false) => format!("{outer}.{inner}"),
    }
}

/// serde_json appends " at line L column C"; the JSON path says more.
fn strip_position(message: &str) -> String {
    message
        .split(" at line ")
        .next()
        .unwrap_or(message)
        .to_string()
}

/// Deserialises a section's body with its own path; an error carries that path.
fn body<T: DeserializeOwned, E: serde::de::Error>(value: Value) -> Result<T, E> {
    serde_path_to_error::deserialize::<_, T>(value).map_err(|e| {
        let at = e.path().to_string();
        let message = e.into_inner().to_string();
        let (deeper, message) = unmark(&message);
        let path = join_path(&at, deeper);
        E::custom(format!(
            "{PATH_MARK}{path}{PATH_MARK}{}",
            strip_position(message)
        ))
    })
}

/// A section that must be a JSON object (serde's derived structs also take an array,
/// fields by position, which the format does not allow). Read in place, not buffered, so
/// the path tracker follows it as any other field.
fn object<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<T, D::Error> {
    d.deserialize_any(ObjectOnly(std::marker::PhantomData))
}

struct ObjectOnly<T>(std::marker::PhantomData<T>);

macro_rules! not_an_object {
    ($($visit:ident($ty:ty)),*) => {
        $(fn $visit<E: serde::de::Error>(self, _: $ty) -> Result<T, E> {
            Err(E::custom("expected an object"))
        })*
    };
}

impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for ObjectOnly<T> {
    type Value = T;
    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("an object")
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
        T::deserialize(serde::de::value::MapAccessDeserializer::new(map))
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, _: A) -> Result<T, A::Error> {
        Err(A::Error::custom("expected an object"))
    }
    fn visit_unit<E: serde::de::Error>(self) -> Result<T, E> {
        Err(E::custom("expected an object"))
    }
    not_an_object!(
        visit_bool(bool),
        visit_i64(i64),
        visit_u64(u64),
        visit_f64(f64),
        visit_str(&str)
    );
}

/// The whole document: an object.
struct Root(ScenarioFile);

impl<'de> Deserialize<'de> for Root {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Root, D::Error> {
        object(d).map(Root)
    }
}

/// The kind named by a tagged section's `tag` and the rest of its body.
fn tagged_body<E: serde::de::Error>(value: Value, tag: &'static str) -> Result<(String, Value), E> {
    let Value::Object(mut map) = value else {
        return Err(E::custom("expected an object"));
    };
    match map.remove(tag) {
        Some(Value::String(kind)) => Ok((kind, Value::Object(map))),
        // serde's tagged enums also take a variant's index as its tag (`"type": 0`).
        Some(_) => Err(E::custom(format!(
            "{PATH_MARK}{tag}{PATH_MARK}expected a string naming the kind"
        ))),
        None => Err(E::missing_field(tag)),
    }
}

/// `Deserialize` for an internally tagged enum of the format, through [`tagged_body`]:
/// one arm per variant, named as its `Serialize` (derived, `rename_all = "snake_case"`)
/// names it; `tests/it/scenario_format.rs` round-trips every variant.
macro_rules! tagged {
    ($enum:ident by $tag:literal { $($variant:ident($ty:ty) = $name:literal),* $(,)? }) => {
        impl $enum {
            /// The names its tag takes.
            pub const KINDS: &[&str] = &[$($name),*];
        }
        impl<'de> Deserialize<'de> for $enum {
            fn deserialize<D: Deserializer<'de>>(d: D) -> Result<$enum, D::Error> {
                const KINDS: &[&str] = $enum::KINDS;
                let (kind, rest) = tagged_body::<D::Error>(Value::deserialize(d)?, $tag)?;
                match kind.as_str() {
                    $($name => body::<$ty, D::Error>(rest).map($enum::$variant),)*
                    other => Err(D::Error::custom(format!(
                        "{PATH_MARK}{}{PATH_MARK}{}",
                        $tag,
                        D::Error::unknown_variant(other, KINDS)
                    ))),
                }
            }
        }
    };
}

// ---- The schema of scenario files ----------------------------------------------------

/// The JSON Schema (2020-12) of a scenario file, standalone (`$defs`): what editors
/// validate against (a file names it in `$schema`), with the bounds the validator checks
/// one value against. Served at `/v1/schemas/scenario.json`, committed as
/// `openapi/scenario.schema.json`.
pub fn scenario_schema() -> Value {
    SCHEMA.clone()
}

/// Generated once: the structural check reads it on every refused file.
static SCHEMA: std::sync::LazyLock<Value> = std::sync::LazyLock::new(|| {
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

/// Names each variant of a tagged union (`ControllerFile`'s `{"type": "geometric", …}` is
/// `GeometricController`), so that generated clients name their classes after what they
/// are rather than `Type0`, `Type1`.
pub fn title_variants(name: &str, schema: &mut Value) {
    let base = name.strip_suffix("File").unwrap_or(name);
    let Some(variants) = schema.get_mut("oneOf").and_then(Value::as_array_mut) else {
        return;
    };
    for v in variants {
        let tag = v["properties"].as_object().and_then(|props| {
            props
                .values()
                .find_map(|p| p.get("const").and_then(Value::as_str))
        });
        if let (Some(tag), None) = (tag, v.get("title")) {
            let pascal: String = tag
                .split('_')
                .map(|w| {
                    let mut c = w.chars();
                    c.next()
                        .map(|f| f.to_ascii_uppercase().to_string() + c.as_str())
                        .unwrap_or_default()
                })
                .collect();
            v["title"] = Value::String(format!("{pascal}{base}"));
        }
    }
}

// ---- The validator's single-value bounds, in the schema --------------------------------

/// Schema transforms stating the bounds the core checks one value against (its
/// [`bounds`]): `tests/it/scenario_format.rs` proves the schema and the validator agree at
/// each bound, and that no field the validator bounds lacks one here.
mod bound {
    use quadsim_core::bounds as b;
    use schemars::Schema;
    use serde_json::{Value, json};

    fn range(s: &mut Schema, min: Option<f64>, max: Option<f64>) {
        if let Some(m) = min {
            s.insert("minimum".into(), json!(m));
        }
        if let Some(m) = max {
            s.insert("maximum".into(), json!(m));
        }
    }
    /// A gain, a length, a time: finite, normal and > 0.
    pub(super) fn positive(s: &mut Schema) {
        range(s, Some(b::MIN_POSITIVE), None);
    }
    pub(super) fn non_negative(s: &mut Schema) {
        range(s, Some(0.0), None);
    }
    pub(super) fn mass(s: &mut Schema) {
        range(s, Some(b::MASS_KG.0), Some(b::MASS_KG.1));
    }
    pub(super) fn gravity(s: &mut Schema) {
        range(s, Some(b::GRAVITY_M_S2.0), Some(b::GRAVITY_M_S2.1));
    }
    pub(super) fn dt(s: &mut Schema) {
        range(s, Some(b::DT_S.0), Some(b::DT_S.1));
    }
    /// Within ±[`b::MAX_COORDINATE_M`].
    pub(super) fn coordinate(s: &mut Schema) {
        range(s, Some(-b::MAX_COORDINATE_M), Some(b::MAX_COORDINATE_M));
    }
    /// Each component within ±[`b::MAX_COORDINATE_M`].
    pub(super) fn coordinates(s: &mut Schema) {
        if let Some(Value::Object(items)) = s.get_mut("items") {
            items.insert("minimum".into(), json!(-b::MAX_COORDINATE_M));
            items.insert("maximum".into(), json!(b::MAX_COORDINATE_M));
        }
    }
    /// A list of points: at most [`b::MAX_WAYPOINTS`], each component within
    /// ±[`b::MAX_COORDINATE_M`].
    pub(super) fn waypoints(s: &mut Schema) {
        s.insert("maxItems".into(), json!(b::MAX_WAYPOINTS));
        if let Some(Value::Object(row)) = s.get_mut("items")
            && let Some(Value::Object(items)) = row.get_mut("items")
        {
            items.insert("minimum".into(), json!(-b::MAX_COORDINATE_M));
            items.insert("maximum".into(), json!(b::MAX_COORDINATE_M));
        }
    }
    /// A non-empty list of at most [`b::MAX_WAYPOINTS`].
    pub(super) fn waypoint_list(s: &mut Schema) {
        s.insert("minItems".into(), json!(1));
        s.insert("maxItems".into(), json!(b::MAX_WAYPOINTS));
    }
    /// Each component of a wind vector within ±[`b::WIND_SPEED_M_S`].
    pub(super) fn wind_vector(s: &mut Schema) {
        if let Some(Value::Object(items)) = s.get_mut("items") {
            items.insert("minimum".into(), json!(-b::WIND_SPEED_M_S));
            items.insert("maximum".into(), json!(b::WIND_SPEED_M_S));
        }
    }
    /// A wind speed > 0, at most [`b::WIND_SPEED_M_S`].
    pub(super) fn wind_speed(s: &mut Schema) {
        range(s, Some(b::MIN_POSITIVE), Some(b::WIND_SPEED_M_S));
    }
    /// Each component ≥ 0.
    pub(super) fn non_negative_items(s: &mut Schema) {
        if let Some(Value::Object(items)) = s.get_mut("items") {
            items.insert("minimum".into(), json!(0.0));
        }
    }
    pub(super) fn estimator_order(s: &mut Schema) {
        s.insert("minimum".into(), json!(b::ESTIMATOR_ORDERS.0));
        s.insert("maximum".into(), json!(b::ESTIMATOR_ORDERS.1));
    }
    pub(super) fn estimator_c0(s: &mut Schema) {
        range(s, Some(b::ESTIMATOR_C0_1_S.0), Some(b::ESTIMATOR_C0_1_S.1));
    }
    pub(super) fn ema_alpha(s: &mut Schema) {
        range(s, Some(b::EMA_ALPHA.0), Some(b::EMA_ALPHA.1));
    }
    pub(super) fn gamma(s: &mut Schema) {
        s.insert("enum".into(), json!(b::APF_GAMMAS));
    }
    pub(super) fn attempts(s: &mut Schema) {
        s.insert("minimum".into(), json!(b::ESCAPE_ATTEMPTS.0));
        s.insert("maximum".into(), json!(b::ESCAPE_ATTEMPTS.1));
    }
    /// At most so many characters, none a control character (JSON Schema counts code
    /// points, as the check does).
    pub(super) fn name(s: &mut Schema) {
        s.insert("maxLength".into(), json!(b::NAME_MAX_CHARS));
        s.insert(
            "pattern".into(),
            json!("^[^\\u0000-\\u001f\\u007f-\\u009f]*$"),
        );
    }
}

// ---- Conversion to the core ---------------------------------------------------------

/// Problems found while converting (gains, clouds); the core's own come after.
#[derive(Debug, Default)]
struct Cx {
    problems: Vec<Problem>,
}

impl Cx {
    /// The core value of a controller parameter named `name`, or `None` with its problems
    /// recorded (at `name`, or `name[i]` per bad axis).
    fn param<W: Param<C>, C>(&mut self, name: &str, wire: &W) -> Option<C> {
        match wire.to_core() {
            Ok(c) => Some(c),
            Err(found) => {
                for (axis, rule) in found {
                    let path = match axis {
                        Some(i) => format!("{name}[{i}]"),
                        None => name.to_string(),
                    };
                    self.problems.push(Problem::new(path, &rule));
                }
                None
            }
        }
    }
}

/// A controller parameter as the file spells it (`W`) and as the core holds it (`C`):
/// the check is the core type's; the axis of each problem, if any, comes back with it.
trait Param<C>: Sized {
    fn to_core(&self) -> Result<C, Vec<(Option<usize>, quadsim_core::Rule)>>;
    fn from_core(c: &C) -> Self;
}

/// A diagonal gain: three numbers > 0.
impl Param<Positive3> for Gain3 {
    fn to_core(&self) -> Result<Positive3, Vec<(Option<usize>, quadsim_core::Rule)>> {
        Positive3::new(Vec3::from(self.0)).map_err(|rules| {
            rules
                .into_iter()
                .enumerate()
                .filter_map(|(i, r)| r.map(|r| (Some(i), r)))
                .collect()
        })
    }
    fn from_core(c: &Positive3) -> Gain3 {
        Gain3([c.x, c.y, c.z])
    }
}

/// A scalar > 0.
impl Param<quadsim_core::Positive> for f64 {
    fn to_core(&self) -> Result<quadsim_core::Positive, Vec<(Option<usize>, quadsim_core::Rule)>> {
        quadsim_core::Positive::new(*self).map_err(|r| vec![(None, r)])
    }
    fn from_core(c: &quadsim_core::Positive) -> f64 {
        c.get()
    }
}

/// A switch.
impl Param<bool> for bool {
    fn to_core(&self) -> Result<bool, Vec<(Option<usize>, quadsim_core::Rule)>> {
        Ok(*self)
    }
    fn from_core(c: &bool) -> bool {
        *c
    }
}

/// The wire struct of a controller's parameters, its conversion to the core's with a path
/// per parameter, and back: one line per parameter (its doc, its serde attributes, its
/// name and its wire type; the core type and its check come from the core's struct). Adding
/// a parameter is its line here, its field in the core's struct, and its use in the law.
macro_rules! gains {
    ($(#[$doc:meta])* $file:ident => $core:ident {
        $($(#[$fdoc:meta])* $field:ident: $wire:ty),* $(,)?
    }) => {
        $(#[$doc])*
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields)]
        pub struct $file {
            $($(#[$fdoc])* pub $field: $wire,)*
        }

        impl $file {
            /// The core's parameters (every problem in `cx`, at the parameter's name).
            fn to_core(&self, cx: &mut Cx) -> Option<$core> {
                $(let $field = cx.param(stringify!($field), &self.$field);)*
                Some($core { $($field: $field?,)* })
            }

            /// The file form of the core's parameters.
            pub fn from_core(g: &$core) -> $file {
                $file { $($field: Param::from_core(&g.$field),)* }
            }
        }
    };
}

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
}

/// An optional section that, when present, must be an object.
fn some_object<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    object(d).map(Some)
}

fn is_false(b: &bool) -> bool {
    !*b
}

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

fn is_world(f: &FrameFile) -> bool {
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
    /// Airspeed of Taylor's frozen turbulence, m/s. Default: the mean wind speed, at
    /// least 1 m/s.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::wind_speed)]
    pub airspeed_m_s: Option<f64>,
}

/// `vehicle.drag`: f = −R (diag(d) v_b + ‖v_b‖ diag(c) v_b), v_b = Rᵀ (v − w).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DragFile {
    /// Linear (rotor) drag d per body axis, N·s/m. Default zero.
    #[serde(default)]
    #[schemars(transform = bound::non_negative_items)]
    pub linear_n_s_m: [f64; 3],
    /// Quadratic (parasitic) drag c per body axis, N·s²/m². Default zero.
    #[serde(default)]
    #[schemars(transform = bound::non_negative_items)]
    pub quadratic_n_s2_m2: [f64; 3],
}

impl DragFile {
    fn is_zero(&self) -> bool {
        *self == DragFile::default()
    }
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
fn d_order() -> u8 {
    EstimatorParams::course().order
}
fn d_c0() -> f64 {
    EstimatorParams::course().c0_1_s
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
                { "type": "number", "minimum": bounds::MIN_POSITIVE },
                { "type": "array", "items": { "type": "number", "minimum": bounds::MIN_POSITIVE }, "minItems": 3, "maxItems": 3 }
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

/// `vehicle`: a field given replaces the preset's (a whole section, such as `rotors` or
/// `limits`, replaces the preset's section; `"rotors": null` removes the preset's rotors).
/// Without a preset the defaults are the report's course model's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// A published vehicle to start from (`GET /v1/vehicles` lists each with its values).
    /// Default none: the report's course model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<PresetFile>,
    /// kg. Default 1.2.
    #[serde(default = "default_mass")]
    #[schemars(transform = bound::mass)]
    pub mass_kg: f64,
    /// kg·m². Default [1.2416, 1.2416, 2.4832].
    #[serde(default = "default_inertia")]
    pub inertia_kg_m2: Inertia,
    /// m/s². Default 9.81.
    #[serde(default = "default_gravity")]
    #[schemars(transform = bound::gravity)]
    pub gravity_m_s2: f64,
    /// Actuator limits. Default none.
    #[serde(default, deserialize_with = "object")]
    pub limits: LimitsFile,
    /// Constant external force, world frame, N. Default zero. The same as a `constant`
    /// entry of `disturbances` (kept so that older files read and hash as before).
    #[serde(default)]
    pub external_force_n: [f64; 3],
    /// Constant external torque, body frame, N·m. Default zero. The same as a `constant`
    /// entry of `disturbances` with `"frame": "body"`.
    #[serde(default)]
    pub external_torque_nm: [f64; 3],
    /// Radius kept clear of obstacles, m. Default 0 (a point, as in the report).
    #[serde(default)]
    #[schemars(transform = bound::non_negative)]
    pub collision_radius_m: f64,
    /// Aerodynamic drag, through which the wind acts. Default none.
    #[serde(
        default,
        skip_serializing_if = "DragFile::is_zero",
        deserialize_with = "object"
    )]
    pub drag: DragFile,
    /// Rotors and motors between the controller and the rigid body. Default none: the
    /// report's ideal thrust and torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotors: Option<RotorsFile>,
}

/// `vehicle.rotors`: f_i = k_f ω_i² along −z_b and k_m ω_i² against the spin; the
/// controller's thrust and torque become rotor speeds through the mixer's inverse, giving
/// up yaw, then thrust, then roll and pitch at the speed limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RotorsFile {
    /// Where the rotors are and how they spin (required).
    pub layout: LayoutFile,
    /// k_f, N/(rad/s)² (required).
    #[schemars(transform = bound::positive)]
    pub thrust_coefficient_n_s2: f64,
    /// k_m, N·m/(rad/s)² (required).
    #[schemars(transform = bound::positive)]
    pub moment_coefficient_nm_s2: f64,
    /// ω_min, rad/s. Default 0.
    #[serde(default)]
    #[schemars(transform = bound::non_negative)]
    pub speed_min_rad_s: f64,
    /// ω_max, rad/s (required).
    #[schemars(transform = bound::positive)]
    pub speed_max_rad_s: f64,
    /// First-order motor lag. Default none: speeds follow their commands at once.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motor: Option<MotorFile>,
    /// More thrust near the ground (the plane z = 0), rotor by rotor. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_effect: Option<GroundEffectFile>,
    /// More thrust under a ceiling, rotor by rotor (course project F4's model; see
    /// `quadsim_core::ground_effect`). Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ceiling_effect: Option<CeilingEffectFile>,
    /// Rotor drag (k_d, k_d, k_z) per body axis, N/((rad/s)·(m/s)): each rotor feels
    /// −ω_i diag(k) v_i, v_i the air's velocity at its hub (RotorPy's rotor drag and
    /// induced inflow). Default zero.
    #[serde(default, skip_serializing_if = "is_zero3")]
    #[schemars(transform = bound::non_negative_items)]
    pub drag_n_s2_rad_m: [f64; 3],
}

fn is_zero3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.to_bits() == 0)
}

/// `vehicle.rotors.ceiling_effect`: T_ICE/T_OCE = ½ + ½ √(1 + 1/(8 (h/R)²)) at each hub's
/// distance h below the ceiling, used between 0.5 R (held there) and 2 R (1 beyond).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CeilingEffectFile {
    /// R, the rotor radius, m (required).
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
    /// The ceiling plane's z, NED, m (required; above the vehicle, so smaller than its z).
    #[schemars(transform = bound::coordinate)]
    pub ceiling_z_m: f64,
}

/// `vehicle.rotors.ground_effect`: T_IGE/T_OGE at each hub's height z, used between
/// 0.5 R (held there below) and 2 R (1 above), at most 2.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum GroundEffectFile {
    /// Cheeseman & Bennett 1955: 1 / (1 − (R/4z)²).
    SingleRotor(SingleRotorFile),
    /// Sanchez-Cuevas et al. 2017: the images of the neighbours and of the opposite rotor
    /// add to the own one's.
    Multirotor(MultirotorFile),
}

/// `{"type": "single_rotor"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SingleRotorFile {
    /// R, the rotor radius, m (required).
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
}

/// `{"type": "multirotor"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MultirotorFile {
    /// R, the rotor radius, m (required).
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
    /// d, the distance between neighbouring rotors, m. Default the smallest distance
    /// between two hubs of the layout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub spacing_m: Option<f64>,
}

/// `vehicle.rotors.layout`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum LayoutFile {
    /// Four arms at ±45° and ±135° (PX4 order: front-right CCW, back-left CCW,
    /// front-left CW, back-right CW).
    X(ArmFile),
    /// Four arms along the body axes (right CCW, left CCW, front CW, back CW).
    Plus(ArmFile),
    /// 4 to 8 rotors where you put them.
    Custom(CustomLayoutFile),
}

/// `{"type": "x"}` or `{"type": "plus"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmFile {
    /// Centre to hub, m (required).
    #[schemars(transform = bound::positive)]
    pub arm_length_m: f64,
}

/// `{"type": "custom"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CustomLayoutFile {
    /// The rotors (required).
    pub rotors: Vec<RotorFile>,
}

/// One rotor of a custom layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RotorFile {
    /// Hub position, body frame FRD, m (required).
    #[schemars(transform = bound::coordinates)]
    pub position_m: [f64; 3],
    /// Spin seen from above (required).
    pub spin: SpinFile,
}

/// A rotor's spin seen from above.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SpinFile {
    /// Clockwise: negative yaw torque.
    Cw,
    /// Counter-clockwise: positive yaw torque.
    Ccw,
}

/// `vehicle.rotors.motor`: ω̇ = (ω_c − ω)/τ, τ the rise constant while the speed climbs,
/// the fall one while it drops.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorFile {
    /// s (required; 0 is no lag).
    #[schemars(transform = bound::non_negative)]
    pub rise_s: f64,
    /// s (required).
    #[schemars(transform = bound::non_negative)]
    pub fall_s: f64,
}

impl RotorsFile {
    fn to_core(&self) -> RotorSet {
        let rotors = match &self.layout {
            LayoutFile::X(a) => Layout::X.rotors(a.arm_length_m).to_vec(),
            LayoutFile::Plus(a) => Layout::Plus.rotors(a.arm_length_m).to_vec(),
            LayoutFile::Custom(c) => c
                .rotors
                .iter()
                .map(|r| Rotor {
                    position_m: v3(&r.position_m),
                    spin: match r.spin {
                        SpinFile::Cw => Spin::Clockwise,
                        SpinFile::Ccw => Spin::CounterClockwise,
                    },
                })
                .collect(),
        };
        RotorSet {
            params: RotorParams {
                rotors: rotors.clone(),
                thrust_coefficient_n_s2: self.thrust_coefficient_n_s2,
                moment_coefficient_nm_s2: self.moment_coefficient_nm_s2,
                speed_min_rad_s: self.speed_min_rad_s,
                speed_max_rad_s: self.speed_max_rad_s,
            },
            motor: self.motor.as_ref().map(|m| MotorLag {
                rise_s: m.rise_s,
                fall_s: m.fall_s,
            }),
            drag_n_s2_rad_m: v3(&self.drag_n_s2_rad_m),
            ceiling_effect: self.ceiling_effect.as_ref().map(|c| CeilingEffect {
                radius_m: c.radius_m,
                ceiling_z_m: c.ceiling_z_m,
            }),
            ground_effect: self.ground_effect.as_ref().map(|g| match g {
                GroundEffectFile::SingleRotor(s) => GroundEffect::SingleRotor {
                    radius_m: s.radius_m,
                },
                GroundEffectFile::Multirotor(m) => GroundEffect::Multirotor {
                    radius_m: m.radius_m,
                    spacing_m: m.spacing_m.unwrap_or_else(|| nearest_hubs_m(&rotors)),
                },
            }),
        }
    }
}

/// `vehicle.preset`: the core's [`Airframe`]s by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PresetFile {
    /// The report's 1.2 kg course model, ideal thrust and torque.
    Report,
    /// Bitcraze Crazyflie 2.x (RotorPy's parameters).
    Crazyflie2,
    /// AscTec Hummingbird (RotorPy's parameters).
    Hummingbird,
    /// AscTec Firefly hexarotor (RotorS's parameters).
    Firefly,
}

impl PresetFile {
    /// Every preset, in the core's order.
    pub const ALL: [PresetFile; 4] = [
        PresetFile::Report,
        PresetFile::Crazyflie2,
        PresetFile::Hummingbird,
        PresetFile::Firefly,
    ];

    /// The core's airframe.
    pub fn airframe(self) -> Airframe {
        match self {
            PresetFile::Report => Airframe::Report,
            PresetFile::Crazyflie2 => Airframe::Crazyflie2,
            PresetFile::Hummingbird => Airframe::Hummingbird,
            PresetFile::Firefly => Airframe::Firefly,
        }
    }

    /// Its name in a file (`crazyflie2`).
    pub fn name(self) -> &'static str {
        match self {
            PresetFile::Report => "report",
            PresetFile::Crazyflie2 => "crazyflie2",
            PresetFile::Hummingbird => "hummingbird",
            PresetFile::Firefly => "firefly",
        }
    }
}

impl VehicleFile {
    /// A preset's every value as file fields (the `preset` field itself left out): what
    /// `GET /v1/vehicles` shows and what a file's own fields are laid over.
    pub fn of_preset(preset: PresetFile) -> VehicleFile {
        let AirframeParams { vehicle: v, rotors } = preset.airframe().params();
        let i = v.inertia_kg_m2;
        let arr = |x: Vec3| [x.x, x.y, x.z];
        VehicleFile {
            preset: None,
            mass_kg: v.mass_kg,
            inertia_kg_m2: Inertia(std::array::from_fn(|r| std::array::from_fn(|c| i[(r, c)]))),
            gravity_m_s2: v.gravity_m_s2,
            limits: LimitsFile {
                thrust_min_n: v.limits.thrust_min_n,
                thrust_max_n: v.limits.thrust_max_n,
                torque_max_nm: v.limits.torque_max_nm.map(|t| Gain3(arr(t))),
            },
            external_force_n: [0.0; 3],
            external_torque_nm: [0.0; 3],
            collision_radius_m: v.collision_radius_m,
            drag: DragFile {
                linear_n_s_m: arr(v.drag.linear_n_s_m),
                quadratic_n_s2_m2: arr(v.drag.quadratic_n_s2_m2),
            },
            rotors: rotors.map(|r| RotorsFile {
                layout: LayoutFile::Custom(CustomLayoutFile {
                    rotors: r
                        .params
                        .rotors
                        .iter()
                        .map(|rotor| RotorFile {
                            position_m: arr(rotor.position_m),
                            spin: match rotor.spin {
                                Spin::Clockwise => SpinFile::Cw,
                                Spin::CounterClockwise => SpinFile::Ccw,
                            },
                        })
                        .collect(),
                }),
                thrust_coefficient_n_s2: r.params.thrust_coefficient_n_s2,
                moment_coefficient_nm_s2: r.params.moment_coefficient_nm_s2,
                speed_min_rad_s: r.params.speed_min_rad_s,
                speed_max_rad_s: r.params.speed_max_rad_s,
                motor: r.motor.map(|m| MotorFile {
                    rise_s: m.rise_s,
                    fall_s: m.fall_s,
                }),
                ceiling_effect: r.ceiling_effect.map(|c| CeilingEffectFile {
                    radius_m: c.radius_m,
                    ceiling_z_m: c.ceiling_z_m,
                }),
                drag_n_s2_rad_m: [
                    r.drag_n_s2_rad_m.x,
                    r.drag_n_s2_rad_m.y,
                    r.drag_n_s2_rad_m.z,
                ],
                ground_effect: r.ground_effect.map(|g| match g {
                    GroundEffect::SingleRotor { radius_m } => {
                        GroundEffectFile::SingleRotor(SingleRotorFile { radius_m })
                    }
                    GroundEffect::Multirotor {
                        radius_m,
                        spacing_m,
                    } => GroundEffectFile::Multirotor(MultirotorFile {
                        radius_m,
                        spacing_m: Some(spacing_m),
                    }),
                }),
            }),
        }
    }
}

/// `vehicle` read over its preset: the preset's fields, each replaced by the file's own
/// where it gives one, then read as any `vehicle` (so a problem has its usual path). A
/// file without a preset is read as it is, as before presets existed.
fn vehicle_with_preset<'de, D: Deserializer<'de>>(d: D) -> Result<VehicleFile, D::Error> {
    #[derive(Deserialize)]
    struct Probe {
        preset: Option<PresetFile>,
    }
    let given: serde_json::Map<String, Value> = object(d)?;
    let preset = match given.get("preset") {
        None => None,
        Some(p) => {
            let probe = serde_json::Map::from_iter([("preset".to_string(), p.clone())]);
            body::<Probe, D::Error>(Value::Object(probe))?.preset
        }
    };
    let merged = match preset {
        None => given,
        Some(p) => {
            let Ok(Value::Object(mut base)) = serde_json::to_value(VehicleFile::of_preset(p))
            else {
                return Err(D::Error::custom("a preset could not be laid out"));
            };
            base.extend(given);
            base
        }
    };
    body(Value::Object(merged))
}

/// The smallest distance between two hubs, m (a layout has at least two rotors by the time
/// it is used; infinity otherwise, which the core refuses as a spacing).
fn nearest_hubs_m(rotors: &[Rotor]) -> f64 {
    let mut nearest = f64::INFINITY;
    for (i, a) in rotors.iter().enumerate() {
        for b in &rotors[i + 1..] {
            nearest = nearest.min((a.position_m - b.position_m).norm());
        }
    }
    nearest
}

// The vehicle's defaults are the report's course model, defined once in the core.
fn default_mass() -> f64 {
    Vehicle::report_course_model().mass_kg
}
fn default_inertia() -> Inertia {
    let i = Vehicle::report_course_model().inertia_kg_m2;
    Inertia(std::array::from_fn(|r| std::array::from_fn(|c| i[(r, c)])))
}
fn default_gravity() -> f64 {
    Vehicle::report_course_model().gravity_m_s2
}

impl Default for VehicleFile {
    /// The report's course model (the `report` preset, unnamed).
    fn default() -> VehicleFile {
        VehicleFile::of_preset(PresetFile::Report)
    }
}

/// `vehicle.limits`; an absent field is unlimited.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LimitsFile {
    /// N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::non_negative)]
    pub thrust_min_n: Option<f64>,
    /// N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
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

/// `planner`: `{"type": "poly7", ...}` or `{"type": "apf", ...}`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum PlannerFile {
    /// Rest-to-rest 7th-order polynomial.
    Poly7(Poly7File),
    /// The polynomial through waypoints, at rest at each.
    Poly7Waypoints(Poly7WaypointsFile),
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

fn default_arrival() -> f64 {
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
fn d_k_a() -> f64 {
    PotentialFieldParams::report(Vec3::zeros()).k_attractive
}
fn d_k_r() -> f64 {
    PotentialFieldParams::report(Vec3::zeros()).k_repulsive
}
fn d_eta0() -> f64 {
    PotentialFieldParams::report(Vec3::zeros()).influence_m
}
fn d_gamma() -> u8 {
    PotentialFieldParams::report(Vec3::zeros()).gamma
}
fn d_damping() -> f64 {
    1.0
}
fn d_tau() -> f64 {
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

// The detector's defaults are the core's (`presets::default_stuck_detection`). On by
// default, and then not written: the canonical text (and hash) of a file that does not
// turn it off is what it was before the switch existed.
fn d_enabled() -> bool {
    presets::default_stuck_detection().enabled
}
fn is_true(b: &bool) -> bool {
    *b
}
fn d_dwell() -> f64 {
    presets::default_stuck_detection().dwell_s
}
fn d_force_thr() -> f64 {
    presets::default_stuck_detection().force_threshold
}
fn d_progress() -> f64 {
    presets::default_stuck_detection().progress_threshold_m
}
fn d_goal_dist() -> f64 {
    presets::default_stuck_detection().min_goal_distance_m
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
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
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
            #[schemars(transform = bound::positive)]
            pub k_repulsive: Option<f64>,
            /// Per-obstacle η0, m; default the planner's.
            #[serde(default, skip_serializing_if = "Option::is_none")]
            #[schemars(transform = bound::positive)]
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
        #[schemars(transform = bound::positive)]
        radius_m: f64,
        /// Height above the ground, m.
        #[schemars(transform = bound::positive)]
        height_m: f64,
    }
);
obstacle_struct!(
    /// `{"type": "sphere"}`.
    SphereObstacle {
        /// m.
        center_m: [f64; 3],
        /// m.
        #[schemars(transform = bound::positive)]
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
        #[schemars(transform = bound::positive)]
        spacing_m: f64,
    }
);

/// A shape that can be sampled into points.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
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
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
    /// m.
    #[schemars(transform = bound::positive)]
    pub height_m: f64,
}

/// A sphere's geometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SphereShape {
    /// m.
    pub center_m: [f64; 3],
    /// m.
    #[schemars(transform = bound::positive)]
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
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ControllerFile {
    /// Report §2 (RPY, feedback-linearised inner loop).
    Hierarchical(HierarchicalFile),
    /// Lee, Leok & McClamroch 2010.
    Geometric(GeometricFile),
    /// Ruggiero, Cacace, Sadeghian & Lippiello 2015 (passivity-based, RPY).
    Passivity(PassivityFile),
}

gains! {
    /// Hierarchical gains (all required; a number means the same on every axis).
    HierarchicalFile => HierarchicalGains {
        /// K_p, 1/s².
        kp: Gain3,
        /// K_v, 1/s.
        kv: Gain3,
        /// K_ηp, 1/s².
        k_eta_p: Gain3,
        /// K_ηv, 1/s.
        k_eta_v: Gain3,
        /// Cancel the estimator's wrench (needs `estimator`). Default false.
        #[serde(default, skip_serializing_if = "is_false")]
        compensate_estimate: bool,
    }
}

gains! {
    /// Geometric gains (all required).
    GeometricFile => GeometricGains {
        /// k_x, N/m.
        kp: Gain3,
        /// k_v, N·s/m.
        kv: Gain3,
        /// k_R, N·m/rad.
        kr: Gain3,
        /// k_Ω, N·m·s/rad.
        kw: Gain3,
        /// Cancel the estimator's wrench (needs `estimator`). Default false.
        #[serde(default, skip_serializing_if = "is_false")]
        compensate_estimate: bool,
    }
}

gains! {
    /// Passivity-based gains (all required but the switch).
    PassivityFile => PassivityGains {
        /// K_p, 1/s² (outer loop).
        kp: Gain3,
        /// K_v, 1/s (outer loop).
        kv: Gain3,
        /// ν, 1/s: the reference velocity's gain.
        nu: Gain3,
        /// D_o, N·m·s/rad.
        d_o: Gain3,
        /// K_o, N·m/rad.
        k_o: Gain3,
        /// Cancel the estimator's wrench (needs `estimator`). Default false.
        #[serde(default, skip_serializing_if = "is_false")]
        compensate_estimate: bool,
    }
}

/// The documented default controller: hierarchical with the report's high gains.
pub fn default_controller() -> ControllerFile {
    ControllerFile::Hierarchical(HierarchicalFile::from_core(
        &presets::report_hierarchical_gains(),
    ))
}

impl ControllerFile {
    /// `hierarchical`, `geometric` or `passivity`.
    pub fn kind(&self) -> &'static str {
        match self {
            ControllerFile::Hierarchical(_) => "hierarchical",
            ControllerFile::Geometric(_) => "geometric",
            ControllerFile::Passivity(_) => "passivity",
        }
    }

    /// The documented default gains of a controller kind, by name (the report's:
    /// hierarchical 60/8/60/10, geometric 100/8/(20,20,3.5)/(5,6.5,2.5); passivity the
    /// course template's 60/8, ν 10, D_o 10, K_o 300).
    pub fn default_for(kind: &str) -> Option<ControllerFile> {
        match kind {
            "hierarchical" => Some(default_controller()),
            "geometric" => Some(ControllerFile::Geometric(GeometricFile::from_core(
                &presets::report_geometric_gains(),
            ))),
            "passivity" => Some(ControllerFile::Passivity(PassivityFile::from_core(
                &PassivityGains::course(),
            ))),
            _ => None,
        }
    }

    /// True when the controller cancels the estimator's wrench.
    pub fn compensates_estimate(&self) -> bool {
        match self {
            ControllerFile::Hierarchical(g) => g.compensate_estimate,
            ControllerFile::Geometric(g) => g.compensate_estimate,
            ControllerFile::Passivity(g) => g.compensate_estimate,
        }
    }

    /// The core controller, or every problem with its path inside the section
    /// (`kp[1]`).
    pub fn to_core(&self) -> Result<Controller, Vec<Problem>> {
        let mut cx = Cx::default();
        let controller = match self {
            ControllerFile::Hierarchical(h) => h
                .to_core(&mut cx)
                .map(|g| Controller::Hierarchical(HierarchicalController::new(g))),
            ControllerFile::Geometric(g) => g
                .to_core(&mut cx)
                .map(|g| Controller::Geometric(GeometricController::new(g))),
            ControllerFile::Passivity(p) => p
                .to_core(&mut cx)
                .map(|g| Controller::Passivity(PassivityController::new(g))),
        };
        match controller {
            Some(c) if cx.problems.is_empty() => Ok(c),
            _ => Err(cx.problems),
        }
    }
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
fn d_dt() -> f64 {
    SimulationParams::report().dt_s
}
fn d_duration() -> f64 {
    SimulationParams::report().duration_s
}
fn d_rate() -> f64 {
    SimulationParams::report().output_rate_hz
}
fn d_tol() -> f64 {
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

tagged!(PlannerFile by "type" {
    Poly7(Poly7File) = "poly7",
    Poly7Waypoints(Poly7WaypointsFile) = "poly7_waypoints",
    Apf(Box<ApfFile>) = "apf",
});
tagged!(FilterFile by "type" { Ema(EmaFile) = "ema" });
tagged!(LayoutFile by "type" {
    X(ArmFile) = "x",
    Plus(ArmFile) = "plus",
    Custom(CustomLayoutFile) = "custom",
});
tagged!(GroundEffectFile by "type" {
    SingleRotor(SingleRotorFile) = "single_rotor",
    Multirotor(MultirotorFile) = "multirotor",
});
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
tagged!(ObstacleFile by "type" {
    Cylinder(CylinderObstacle) = "cylinder",
    Sphere(SphereObstacle) = "sphere",
    Box(BoxObstacle) = "box",
    Points(PointsObstacle) = "points",
    Sampled(SampledObstacle) = "sampled",
});
tagged!(BasicShapeFile by "type" {
    Cylinder(CylinderShape) = "cylinder",
    Sphere(SphereShape) = "sphere",
    Box(BoxShape) = "box",
});
tagged!(ControllerFile by "type" {
    Hierarchical(HierarchicalFile) = "hierarchical",
    Geometric(GeometricFile) = "geometric",
    Passivity(PassivityFile) = "passivity",
});
tagged!(DisturbanceFile by "type" {
    Constant(ConstantDisturbance) = "constant",
    Step(StepDisturbance) = "step",
    Ramp(RampDisturbance) = "ramp",
    Sinusoid(SinusoidDisturbance) = "sinusoid",
});

/// A variant without fields (`{"strategy": "none"}`).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct NoFields {}

/// One problem: the path of the field (`controller.kp[1]`) and the rule it breaks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    /// Dotted path with indices, in the scenario file's field names.
    pub path: String,
    /// The rule, e.g. `must be > 0`.
    pub message: String,
}

impl Problem {
    fn new(path: impl Into<String>, message: &impl fmt::Display) -> Problem {
        Problem {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// Why a scenario file was rejected: every problem, each at a path like `controller.kp[1]`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", .problems.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("\n"))]
pub struct ScenarioProblems {
    /// At least one.
    pub problems: Vec<Problem>,
    /// The document is not JSON at all (a syntax error, or it ended early).
    pub syntax: bool,
}

impl ScenarioProblems {
    /// One problem at `path`.
    pub fn one(path: impl Into<String>, message: impl Into<String>) -> ScenarioProblems {
        ScenarioProblems {
            problems: vec![Problem {
                path: path.into(),
                message: message.into(),
            }],
            syntax: false,
        }
    }

    /// These problems as seen from an enclosing document, under `prefix` (`controller`).
    pub fn under(mut self, prefix: &str) -> ScenarioProblems {
        for p in &mut self.problems {
            p.path = join_path(prefix, &p.path);
        }
        self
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
/// structural problem of the document at once (see [`crate::shape`]).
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
    let mut problems = crate::shape::problems(&SCHEMA, doc);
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

// ---- Paths of the core's typed fields ------------------------------------------------

fn axis(name: &str, i: usize) -> String {
    format!("{name}[{i}]")
}

fn vehicle_path(f: VehicleField) -> String {
    use VehicleField as F;
    let rest = match f {
        F::Mass => "mass_kg".into(),
        F::Inertia => "inertia_kg_m2".into(),
        F::Gravity => "gravity_m_s2".into(),
        F::CollisionRadius => "collision_radius_m".into(),
        F::DragLinear(i) => axis("drag.linear_n_s_m", i),
        F::DragQuadratic(i) => axis("drag.quadratic_n_s2_m2", i),
        F::ThrustMin => "limits.thrust_min_n".into(),
        F::ThrustMax => "limits.thrust_max_n".into(),
        F::TorqueMax(i) => axis("limits.torque_max_nm", i),
        F::Rotors => "rotors.layout".into(),
        F::RotorPosition(i, a) => axis(&format!("rotors.layout.rotors[{i}].position_m"), a),
        F::RotorThrustCoefficient => "rotors.thrust_coefficient_n_s2".into(),
        F::RotorMomentCoefficient => "rotors.moment_coefficient_nm_s2".into(),
        F::RotorSpeedMin => "rotors.speed_min_rad_s".into(),
        F::RotorSpeedMax => "rotors.speed_max_rad_s".into(),
        F::MotorRise => "rotors.motor.rise_s".into(),
        F::MotorFall => "rotors.motor.fall_s".into(),
        F::GroundEffectRadius => "rotors.ground_effect.radius_m".into(),
        F::RotorDrag(a) => axis("rotors.drag_n_s2_rad_m", a),
        F::CeilingRadius => "rotors.ceiling_effect.radius_m".into(),
        F::CeilingZ => "rotors.ceiling_effect.ceiling_z_m".into(),
        F::GroundEffectSpacing => "rotors.ground_effect.spacing_m".into(),
    };
    format!("vehicle.{rest}")
}

fn initial_path(f: InitialField) -> String {
    use InitialField as F;
    let rest = match f {
        F::Position(i) => axis("position_m", i),
        F::Velocity(i) => axis("velocity_m_s", i),
        F::Euler(i) => axis("euler_rad", i),
        F::Omega(i) => axis("omega_rad_s", i),
        F::StartPoint => "position_m".into(),
    };
    format!("initial.{rest}")
}

fn planner_path(f: PlannerField) -> String {
    use PlannerField as F;
    let rest: Cow<'static, str> = match f {
        F::Goal(i) => axis("goal_m", i).into(),
        F::GoalPoint => "goal_m".into(),
        F::GoalYaw => "goal_yaw_rad".into(),
        F::ArrivalTime => "arrival_time_s".into(),
        F::StartTime => "start_time_s".into(),
        F::KAttractive => "k_attractive".into(),
        F::KRepulsive => "k_repulsive".into(),
        F::Influence => "influence_m".into(),
        F::Gamma => "gamma".into(),
        F::FilterTimeConstant => "filter_time_constant_s".into(),
        F::FilterAlpha => "filter.alpha".into(),
        F::Damping => "damping_1_s".into(),
        F::YawConstant => "yaw.yaw_rad".into(),
        F::YawMinSpeed => "yaw.min_speed_m_s".into(),
        F::StuckDwell => "stuck.dwell_s".into(),
        F::StuckForce => "stuck.force_threshold".into(),
        F::StuckProgress => "stuck.progress_threshold_m".into(),
        F::StuckGoalDistance => "stuck.min_goal_distance_m".into(),
        F::EscapeDuration => "escape.duration_s".into(),
        F::EscapeSpeed => "escape.speed_m_s".into(),
        F::EscapeAttempts => "escape.max_attempts".into(),
        F::EscapeGain => "escape.gain".into(),
        F::Waypoints => "waypoints".into(),
        F::WaypointPosition(i, a) => axis(&format!("waypoints[{i}].position_m"), a).into(),
        F::WaypointYaw(i) => format!("waypoints[{i}].yaw_rad").into(),
        F::WaypointDuration(i) => format!("waypoints[{i}].duration_s").into(),
        F::ApfWaypoint(i, a) => axis(&format!("waypoints[{i}]"), a).into(),
        F::SwitchRadius => "switch_radius_m".into(),
    };
    format!("planner.{rest}")
}

fn solid_path(f: SolidField) -> String {
    use SolidField as F;
    match f {
        F::CenterXy(i) => axis("center_xy_m", i),
        F::Center(i) => axis("center_m", i),
        F::Radius => "radius_m".into(),
        F::Height => "height_m".into(),
        F::Min(i) => axis("min_m", i),
        F::Max(i) => axis("max_m", i),
    }
}

fn obstacle_path(index: usize, f: ObstacleField) -> String {
    use ObstacleField as F;
    let rest = match f {
        F::Solid(s) => solid_path(s),
        F::SampledSolid(s) => format!("shape.{}", solid_path(s)),
        F::SampledShape => "shape".into(),
        F::Spacing => "spacing_m".into(),
        F::Points => "points_m".into(),
        F::Point(i, a) => format!("points_m[{i}][{a}]"),
        F::KRepulsive => "k_repulsive".into(),
        F::Influence => "influence_m".into(),
    };
    format!("obstacles[{index}].{rest}")
}

fn simulation_path(f: SimulationField) -> String {
    use SimulationField as F;
    let rest = match f {
        F::Dt => "dt_s",
        F::Duration => "duration_s",
        F::OutputRate => "output_rate_hz",
        F::GoalTolerance => "goal_tolerance_m",
    };
    format!("simulation.{rest}")
}

fn disturbance_path(index: usize, f: DisturbanceField) -> String {
    use DisturbanceField as F;
    let rest = match f {
        F::Force(a) => axis("force_n", a),
        F::Torque(a) => axis("torque_nm", a),
        F::On => "on_s".into(),
        F::Off => "off_s".into(),
        F::Start => "start_s".into(),
        F::End => "end_s".into(),
        F::Frequency(a) => axis("frequency_hz", a),
        F::Phase(a) => axis("phase_rad", a),
    };
    format!("disturbances[{index}].{rest}")
}

fn wind_path(f: WindField) -> String {
    use WindField as F;
    let rest = match f {
        F::Mean(a) => axis("mean_m_s", a),
        F::GustStart(g) => format!("gusts[{g}].start_s"),
        F::GustLength(g) => format!("gusts[{g}].length_s"),
        F::GustAmplitude(g, a) => format!("gusts[{g}].amplitude_m_s[{a}]"),
        F::W20 => "turbulence.w20_m_s".into(),
        F::Altitude => "turbulence.altitude_m".into(),
        F::Airspeed => "turbulence.airspeed_m_s".into(),
    };
    format!("wind.{rest}")
}

/// The JSON path of a core field.
fn path_of(f: Field) -> String {
    match f {
        Field::Disturbance(i, d) => disturbance_path(i, d),
        Field::Wind(w) => wind_path(w),
        Field::Estimator(EstimatorField::Order) => "estimator.order".into(),
        Field::Estimator(EstimatorField::C0) => "estimator.c0_1_s".into(),
        Field::Compensation => "controller.compensate_estimate".into(),
        Field::Name => "name".into(),
        Field::Vehicle(v) => vehicle_path(v),
        Field::Initial(i) => initial_path(i),
        Field::Planner(p) => planner_path(p),
        Field::Obstacles => "obstacles".into(),
        Field::Obstacle(i, o) => obstacle_path(i, o),
        Field::Simulation(s) => simulation_path(s),
    }
}

/// Where a problem sorts: sections in the file's order, then obstacles by index with
/// their gains before their geometry (the order every problem was always reported in).
fn rank(f: &Field) -> Rank {
    match f {
        Field::Name => (0, 0, 0),
        Field::Vehicle(_) => (1, 0, 0),
        Field::Initial(InitialField::StartPoint) | Field::Planner(PlannerField::GoalPoint) => {
            (9, 0, 0)
        }
        Field::Initial(_) => (2, 0, 0),
        Field::Planner(_) => (3, 0, 0),
        Field::Simulation(_) => (5, 0, 0),
        Field::Obstacles => (6, 0, 0),
        Field::Obstacle(i, ObstacleField::KRepulsive | ObstacleField::Influence) => (7, *i, 0),
        Field::Obstacle(i, _) => (7, *i, 1),
        Field::Compensation => CONTROLLER_RANK,
        Field::Disturbance(i, _) => (10, *i, 0),
        Field::Wind(_) => (11, 0, 0),
        Field::Estimator(_) => (12, 0, 0),
    }
}

/// Where a problem sorts ([`rank`]).
type Rank = (u8, usize, u8);

/// The controller's rank in [`rank`]'s order.
const CONTROLLER_RANK: Rank = (4, 0, 0);

/// An obstacle that stands in for one that could not be built (its problems are
/// reported): the ground has no fields to check.
fn placeholder() -> Obstacle {
    Obstacle {
        shape: Shape::Ground,
        k_repulsive: None,
        influence_m: None,
    }
}

impl DisturbanceFile {
    /// The core's wrench profile (its checks are the core's).
    fn to_core(&self) -> WrenchProfile {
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

impl ObstacleFile {
    /// The core obstacle; clouds are built here, charged to `budget`.
    fn to_core(&self, budget: &mut CloudBudget) -> Result<Obstacle, Vec<Invalid<ObstacleField>>> {
        let solid = |s: &BasicShapeFile| match s {
            BasicShapeFile::Cylinder(c) => Shape::Cylinder {
                center_xy_m: c.center_xy_m,
                radius_m: c.radius_m,
                height_m: c.height_m,
            },
            BasicShapeFile::Sphere(c) => Shape::Sphere {
                center_m: v3(&c.center_m),
                radius_m: c.radius_m,
            },
            BasicShapeFile::Box(c) => Shape::Box {
                min_m: v3(&c.min_m),
                max_m: v3(&c.max_m),
            },
        };
        let (shape, k_repulsive, influence_m) = match self {
            ObstacleFile::Cylinder(o) => (
                Shape::Cylinder {
                    center_xy_m: o.center_xy_m,
                    radius_m: o.radius_m,
                    height_m: o.height_m,
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Sphere(o) => (
                Shape::Sphere {
                    center_m: v3(&o.center_m),
                    radius_m: o.radius_m,
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Box(o) => (
                Shape::Box {
                    min_m: v3(&o.min_m),
                    max_m: v3(&o.max_m),
                },
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Points(o) => (
                Shape::cloud(o.points_m.iter().map(v3).collect(), budget)?,
                o.k_repulsive,
                o.influence_m,
            ),
            ObstacleFile::Sampled(o) => (
                Shape::sampled(&solid(&o.shape), o.spacing_m, budget)?,
                o.k_repulsive,
                o.influence_m,
            ),
        };
        Ok(Obstacle {
            shape,
            k_repulsive,
            influence_m,
        })
    }
}

impl ScenarioFile {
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
                // The mean speed is the format's (the core sees durations): checked here.
                let speed = match w.mean_speed_m_s.map(quadsim_core::Positive::new) {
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
                let (mut from, mut yaw) = (v3(&self.initial.position_m), initial_yaw);
                let mut waypoints = Vec::with_capacity(w.waypoints.len());
                for (i, p) in w.waypoints.iter().enumerate() {
                    let to = v3(&p.position_m);
                    let duration_s = match (p.duration_s, speed) {
                        (Some(d), _) => d,
                        (None, Some(speed)) => (to - from).norm() / speed,
                        (None, None) => {
                            found.push((
                                rank(&Field::Planner(PlannerField::WaypointDuration(i))),
                                Problem {
                                    path: format!("planner.waypoints[{i}].duration_s"),
                                    message: "is required without mean_speed_m_s".into(),
                                },
                            ));
                            1.0
                        }
                    };
                    yaw = p.yaw_rad.unwrap_or(yaw);
                    waypoints.push(Waypoint {
                        position_m: to,
                        yaw_rad: yaw,
                        duration_s,
                    });
                    from = to;
                }
                PlannerParams::Waypoints(WaypointParams {
                    waypoints,
                    start_time_s: w.start_time_s,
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
        // length itself is checked here, at its own path.
        if let Some(RotorsFile {
            layout: LayoutFile::X(a) | LayoutFile::Plus(a),
            ..
        }) = &self.vehicle.rotors
            && let Err(rule) = quadsim_core::Positive::new(a.arm_length_m)
        {
            found.push((
                rank(&Field::Vehicle(VehicleField::Rotors)),
                Problem::new("vehicle.rotors.layout.arm_length_m", &rule),
            ));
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
        };
        (parts, found)
    }

    /// Validates into a runnable scenario, reporting every problem at its path.
    pub fn to_scenario(&self, limits: &ResourceLimits) -> Result<Scenario, ScenarioProblems> {
        let (parts, found) = self.to_parts(limits);
        let core = if found.is_empty() {
            match Scenario::new(parts, limits) {
                Ok(s) => return Ok(s),
                Err(e) => e.problems,
            }
        } else {
            // Some parts are stand-ins: the rules that need the whole world are left out.
            parts.problems(limits)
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
        let mut c = ControllerFile::default_for(kind)?;
        let compensate = self.controller.compensates_estimate();
        match &mut c {
            ControllerFile::Hierarchical(g) => g.compensate_estimate = compensate,
            ControllerFile::Geometric(g) => g.compensate_estimate = compensate,
            ControllerFile::Passivity(g) => g.compensate_estimate = compensate,
        }
        Some(c)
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
