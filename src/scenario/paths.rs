//! JSON paths of the scenario format: reading a section with its exact path (serde
//! buffers tagged sections and would lose it), the serde helpers every section uses, dotted
//! paths as JSON pointers, and the table that maps each of the core's typed fields back to
//! its path in the file, with the order problems are reported in.

use std::borrow::Cow;
use std::fmt;

use serde::de::{DeserializeOwned, Error as _};
use serde::{Deserialize, Deserializer};
use serde_json::Value;

use quadsim_core::{
    DisturbanceField, EstimatorField, Field, InitialField, ModelField, ObstacleField, PlannerField,
    SensorField, SimulationField, SolidField, StateEstimatorField, VehicleField, WindField,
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
pub(crate) const PATH_MARK: char = '\u{1}';

/// `(path inside, message)` of a message that may carry a path.
pub(crate) fn unmark(message: &str) -> (&str, &str) {
    message
        .strip_prefix(PATH_MARK)
        .and_then(|rest| rest.split_once(PATH_MARK))
        .unwrap_or(("", message))
}

/// `outer` then `inner`, as serde_path_to_error spells paths (`a.b[2].c`).
pub(crate) fn join_path(outer: &str, inner: &str) -> String {
    let outer = if outer == "." { "" } else { outer };
    match (outer.is_empty(), inner.is_empty()) {
        (_, true) => outer.to_string(),
        (true, false) => inner.to_string(),
        (false, false) if inner.starts_with('[') => format!("{outer}{inner}"),
        (false, false) => format!("{outer}.{inner}"),
    }
}

/// serde_json appends " at line L column C"; the JSON path says more.
pub(crate) fn strip_position(message: &str) -> String {
    message
        .split(" at line ")
        .next()
        .unwrap_or(message)
        .to_string()
}

/// Deserialises a section's body with its own path; an error carries that path.
pub(crate) fn body<T: DeserializeOwned, E: serde::de::Error>(value: Value) -> Result<T, E> {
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
pub(crate) fn object<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<T, D::Error> {
    d.deserialize_any(ObjectOnly(std::marker::PhantomData))
}

pub(crate) struct ObjectOnly<T>(std::marker::PhantomData<T>);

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

/// The kind named by a tagged section's `tag` and the rest of its body.
pub(crate) fn tagged_body<E: serde::de::Error>(
    value: Value,
    tag: &'static str,
) -> Result<(String, Value), E> {
    let Value::Object(mut map) = value else {
        return Err(E::custom("expected an object"));
    };
    match map.remove(tag) {
        Some(Value::String(kind)) => Ok((kind, Value::Object(map))),
        // serde's tagged enums also take a variant's index as its tag (`"type": 0`).
        Some(_) => Err(E::custom(format!(
            "{PATH_MARK}{tag}{PATH_MARK}expected a string naming the kind"
        ))),
        // At the tag's own path, where the structural walk also reports it: one problem.
        None => Err(E::custom(format!(
            "{PATH_MARK}{tag}{PATH_MARK}missing field `{tag}`"
        ))),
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
        impl<'de> serde::Deserialize<'de> for $enum {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<$enum, D::Error> {
                use serde::de::Error as _;
                use $crate::scenario::paths::{PATH_MARK, body, tagged_body};
                const KINDS: &[&str] = $enum::KINDS;
                let value = <serde_json::Value as serde::Deserialize>::deserialize(d)?;
                let (kind, rest) = tagged_body::<D::Error>(value, $tag)?;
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

/// An optional section that, when present, must be an object.
pub(crate) fn some_object<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
    d: D,
) -> Result<Option<T>, D::Error> {
    object(d).map(Some)
}

pub(crate) fn is_false(b: &bool) -> bool {
    !*b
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

// ---- Paths of the core's typed fields ------------------------------------------------

pub(crate) fn axis(name: &str, i: usize) -> String {
    format!("{name}[{i}]")
}

pub(crate) fn vehicle_path(f: VehicleField) -> String {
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

pub(crate) fn initial_path(f: InitialField) -> String {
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

pub(crate) fn planner_path(f: PlannerField) -> String {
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
        F::WaypointPoint(i) => format!("waypoints[{i}].position_m").into(),
        F::ApfWaypointPoint(i) => format!("waypoints[{i}]").into(),
        F::WaypointVelocity(i, a) => axis(&format!("waypoints[{i}].velocity_m_s"), a).into(),
        F::WaypointAcceleration(i, a) => {
            axis(&format!("waypoints[{i}].acceleration_m_s2"), a).into()
        }
        F::WaypointPinnedVelocity(i) => format!("waypoints[{i}].velocity_m_s").into(),
        F::WaypointPinnedAcceleration(i) => format!("waypoints[{i}].acceleration_m_s2").into(),
        F::MaxSpeed => "max_speed_m_s".into(),
        F::MaxAcceleration => "max_acceleration_m_s2".into(),
        F::SampleTimes => "samples.t_s".into(),
        F::SampleTime(i) => axis("samples.t_s", i).into(),
        F::SamplePositions => "samples.position_m".into(),
        F::SamplePosition(i, a) => axis(&axis("samples.position_m", i), a).into(),
        F::SamplePoint(i) => axis("samples.position_m", i).into(),
        F::SampleYaws => "samples.yaw_rad".into(),
        F::SampleYaw(i) => axis("samples.yaw_rad", i).into(),
        F::SampleVelocities => "samples.velocity_m_s".into(),
        F::SampleVelocity(i, a) => axis(&axis("samples.velocity_m_s", i), a).into(),
        F::SampleAccelerations => "samples.acceleration_m_s2".into(),
        F::SampleAcceleration(i, a) => axis(&axis("samples.acceleration_m_s2", i), a).into(),
    };
    format!("planner.{rest}")
}

pub(crate) fn solid_path(f: SolidField) -> String {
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

pub(crate) fn obstacle_path(index: usize, f: ObstacleField) -> String {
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

pub(crate) fn simulation_path(f: SimulationField) -> String {
    use SimulationField as F;
    let rest = match f {
        F::Dt => "dt_s",
        F::Duration => "duration_s",
        F::OutputRate => "output_rate_hz",
        F::GoalTolerance => "goal_tolerance_m",
    };
    format!("simulation.{rest}")
}

pub(crate) fn disturbance_path(index: usize, f: DisturbanceField) -> String {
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

pub(crate) fn wind_path(f: WindField) -> String {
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
pub(crate) fn path_of(f: Field) -> String {
    match f {
        Field::Disturbance(i, d) => disturbance_path(i, d),
        Field::Wind(w) => wind_path(w),
        Field::Estimator(EstimatorField::Order) => "estimator.order".into(),
        Field::Estimator(EstimatorField::C0) => "estimator.c0_1_s".into(),
        Field::Compensation => "controller.compensate_estimate".into(),
        Field::Model(m) => format!(
            "controller.model.{}",
            match m {
                ModelField::Mass => "mass_kg".into(),
                ModelField::Inertia => "inertia_kg_m2".into(),
                ModelField::Gravity => "gravity_m_s2".into(),
                ModelField::ThrustCoefficient => "thrust_coefficient_n_s2".into(),
                ModelField::MomentCoefficient => "moment_coefficient_nm_s2".into(),
                ModelField::Layout => "layout".into(),
                ModelField::RotorPosition(i, a) =>
                    axis(&format!("layout.rotors[{i}].position_m"), a),
            }
        ),
        Field::Name => "name".into(),
        Field::Vehicle(v) => vehicle_path(v),
        Field::Initial(i) => initial_path(i),
        Field::Planner(p) => planner_path(p),
        Field::Obstacles => "obstacles".into(),
        Field::Obstacle(i, o) => obstacle_path(i, o),
        Field::Simulation(s) => simulation_path(s),
        Field::Sensor(s) => sensor_path(s),
        Field::StateEstimator(e) => state_estimator_path(e),
    }
}

pub(crate) fn sensor_path(f: SensorField) -> String {
    use SensorField as F;
    let rest = match f {
        F::ImuRate => "imu.rate_hz".into(),
        F::GyroNoise => "imu.gyro_noise_density_rad_s_sqrt_hz".into(),
        F::GyroWalk => "imu.gyro_bias_walk_rad_s2_sqrt_hz".into(),
        F::GyroBias(a) => axis("imu.gyro_bias_rad_s", a),
        F::AccelNoise => "imu.accel_noise_density_m_s2_sqrt_hz".into(),
        F::AccelWalk => "imu.accel_bias_walk_m_s3_sqrt_hz".into(),
        F::AccelBias(a) => axis("imu.accel_bias_m_s2", a),
        F::PositionRate => "position.rate_hz".into(),
        F::PositionNoise => "position.noise_m".into(),
        F::AttitudeNoise => "position.attitude_noise_rad".into(),
        F::Latency => "position.latency_s".into(),
        F::Dropout => "position.dropout_probability".into(),
    };
    format!("sensors.{rest}")
}

pub(crate) fn state_estimator_path(f: StateEstimatorField) -> String {
    use StateEstimatorField as F;
    let rest = match f {
        F::Kind => "type",
        F::InitialPosition => "initial_position_sigma_m",
        F::InitialVelocity => "initial_velocity_sigma_m_s",
        F::InitialAttitude => "initial_attitude_sigma_rad",
        F::InitialAccelBias => "initial_accel_bias_sigma_m_s2",
        F::InitialGyroBias => "initial_gyro_bias_sigma_rad_s",
        F::NoiseScale => "noise_scale",
        F::PredictionRate => "prediction_rate_hz",
        F::AttitudeGain => "attitude_gain_1_s",
        F::BiasGain => "bias_gain_1_s2",
        F::PositionBandwidth => "position_bandwidth_rad_s",
    };
    format!("state_estimator.{rest}")
}

/// Where a problem sorts: sections in the file's order, then obstacles by index with
/// their gains before their geometry (the order every problem was always reported in).
pub(crate) fn rank(f: &Field) -> Rank {
    match f {
        Field::Name => (0, 0, 0),
        Field::Vehicle(_) => (1, 0, 0),
        Field::Initial(InitialField::StartPoint)
        | Field::Planner(
            PlannerField::GoalPoint
            | PlannerField::WaypointPoint(_)
            | PlannerField::ApfWaypointPoint(_)
            | PlannerField::SamplePoint(_),
        ) => (9, 0, 0),
        Field::Initial(_) => (2, 0, 0),
        Field::Planner(_) => (3, 0, 0),
        Field::Simulation(_) => (5, 0, 0),
        Field::Obstacles => (6, 0, 0),
        Field::Obstacle(i, ObstacleField::KRepulsive | ObstacleField::Influence) => (7, *i, 0),
        Field::Obstacle(i, _) => (7, *i, 1),
        Field::Compensation | Field::Model(_) => CONTROLLER_RANK,
        Field::Disturbance(i, _) => (10, *i, 0),
        Field::Wind(_) => (11, 0, 0),
        Field::Estimator(_) => (12, 0, 0),
        Field::Sensor(_) => (13, 0, 0),
        Field::StateEstimator(_) => (14, 0, 0),
    }
}

/// Where a problem sorts ([`rank`]).
pub(crate) type Rank = (u8, usize, u8);

/// The controller's rank in [`rank`]'s order.
pub(crate) const CONTROLLER_RANK: Rank = (4, 0, 0);
