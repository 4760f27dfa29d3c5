//! The run summary (outcome, metrics, events) as JSON. Metric names are a contract: users'
//! scripts read them.

use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;

use quadsim_core::rotor::RotorParams;
use quadsim_core::{EventKind, RunSummary, Vec3};

/// Provenance written beside every result.
#[derive(Clone, Debug, PartialEq)]
pub struct ResultMeta {
    /// Scenario name.
    pub scenario_name: String,
    /// Controller kind.
    pub controller: String,
    /// `quadsim-core` version.
    pub engine_version: String,
    /// Seed.
    pub seed: u64,
    /// Canonical scenario JSON.
    pub scenario_json: String,
    /// Hash of the canonical scenario and the engine version.
    pub scenario_hash: String,
    /// Vehicle mass as used, kg.
    pub mass_kg: f64,
    /// Vehicle inertia as used, kg·m², row-major.
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// What the controller believed beside what the plant was, for a scenario with a
    /// `controller.model`; `None`: the controller knew the plant.
    pub model: Option<ModelDoc>,
}

/// The values the controller's model and the plant hold, side by side.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct ModelDoc {
    /// What the controller computed with.
    pub believed: BodyDoc,
    /// What the rigid body was.
    pub plant: BodyDoc,
}

/// A body's mass, inertia and gravity, and its rotors' coefficients and hubs.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct BodyDoc {
    /// kg.
    pub mass_kg: f64,
    /// kg·m², row-major.
    pub inertia_kg_m2: [[f64; 3]; 3],
    /// m/s².
    pub gravity_m_s2: f64,
    /// The rotors (absent for a vehicle without them).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotors: Option<RotorsDoc>,
}

/// What an allocation computes with: the rotors' coefficients and where their hubs are.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
pub struct RotorsDoc {
    /// k_f, N/(rad/s)².
    pub thrust_coefficient_n_s2: f64,
    /// k_m, N·m/(rad/s)².
    pub moment_coefficient_nm_s2: f64,
    /// Each hub's position, body FRD, m, in the rotors' order.
    pub hub_positions_m: Vec<[f64; 3]>,
}

impl BodyDoc {
    /// The values of a core vehicle and its rotors.
    pub fn of(v: &quadsim_core::Vehicle, rotors: Option<&RotorParams>) -> BodyDoc {
        BodyDoc {
            mass_kg: v.mass_kg,
            inertia_kg_m2: std::array::from_fn(|i| {
                std::array::from_fn(|j| v.inertia_kg_m2[(i, j)])
            }),
            gravity_m_s2: v.gravity_m_s2,
            rotors: rotors.map(|r| RotorsDoc {
                thrust_coefficient_n_s2: r.thrust_coefficient_n_s2,
                moment_coefficient_nm_s2: r.moment_coefficient_nm_s2,
                hub_positions_m: r.rotors.iter().map(|h| h.position_m.into()).collect(),
            }),
        }
    }
}

/// A finite number, or `None` (null): metrics are finite by construction; this is the
/// last guard that no NaN or infinity reaches a JSON document.
fn num(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

fn vec(v: &Vec3) -> [Option<f64>; 3] {
    [num(v.x), num(v.y), num(v.z)]
}

/// The summary object `quadsim run` prints, the API returns as a run's `summary` and
/// Parquet keeps in its metadata. Metric names are a contract: users' scripts read them.
#[derive(Debug, Serialize, JsonSchema)]
pub struct RunSummaryDoc {
    /// The scenario's name.
    pub scenario: String,
    /// The controller that flew it (`hierarchical`, `geometric`).
    pub controller: String,
    /// How the run ended.
    #[schemars(with = "OutcomeName")]
    pub outcome: &'static str,
    /// Simulated time at the end, s.
    pub end_time_s: Option<f64>,
    /// The run's metrics.
    pub metrics: MetricsDoc,
    /// What happened, in time order (at most the event log's capacity).
    pub events: Vec<EventDoc>,
    /// Events past the log's capacity, not listed.
    pub events_dropped: u64,
    /// `quadsim-core`'s version and build: results are bit-identical for one engine.
    pub engine_version: String,
    /// The scenario's seed.
    pub seed: u64,
    /// Hash of the canonical scenario and the engine version.
    pub scenario_hash: String,
    /// The controller's model beside the plant, for a scenario whose controller believes
    /// other values (`controller.model`); absent when it knew the plant.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<ModelDoc>,
}

/// The outcome names of the core's [`Outcome`](quadsim_core::Outcome).
struct OutcomeName;

impl JsonSchema for OutcomeName {
    fn schema_name() -> std::borrow::Cow<'static, str> {
        "Outcome".into()
    }
    fn json_schema(_: &mut schemars::SchemaGenerator) -> schemars::Schema {
        let names: Vec<&str> = quadsim_core::Outcome::ALL
            .iter()
            .map(|o| o.name())
            .collect();
        schemars::json_schema!({ "type": "string", "enum": names })
    }
}

/// A run's metrics (null where a metric does not apply or is not reached).
#[derive(Debug, Serialize, JsonSchema)]
pub struct MetricsDoc {
    /// max ‖e_p‖, m.
    pub position_error_max_m: Option<f64>,
    /// RMS of ‖e_p‖ over the steps, m.
    pub position_error_rms_m: Option<f64>,
    /// ‖e_p‖ at the end, m.
    pub position_error_final_m: Option<f64>,
    /// max ‖e_v‖, m/s.
    pub velocity_error_max_m_s: Option<f64>,
    /// max ‖attitude error‖, rad.
    pub attitude_error_max_rad: Option<f64>,
    /// From when on ‖e_p‖ < 1e-3 m, s; null if not below at the end.
    pub settling_time_1e3_s: Option<f64>,
    /// From when on ‖e_p‖ < 1e-5 m, s; null if not below at the end.
    pub settling_time_1e5_s: Option<f64>,
    /// Smallest applied thrust, N.
    pub thrust_min_n: Option<f64>,
    /// Largest applied thrust, N.
    pub thrust_max_n: Option<f64>,
    /// Largest |applied torque| per body axis (FRD), N·m.
    pub torque_max_nm: [Option<f64>; 3],
    /// ∫ ‖τ‖² dt, N²·m²·s.
    pub control_effort: Option<f64>,
    /// Time with any limit active, s.
    pub saturation_time_s: Option<f64>,
    /// Time per limit, s.
    pub saturation: SaturationDoc,
    /// Smallest clearance to any obstacle (minus the vehicle radius), m; null without obstacles.
    pub min_clearance_m: Option<f64>,
    /// Length of the flown path, m.
    pub path_length_m: Option<f64>,
    /// First time within the goal tolerance, s.
    pub goal_reached_time_s: Option<f64>,
    /// Integration steps taken.
    pub steps: u64,
    /// Steps on which the controller used a singularity fallback.
    pub singular_steps: u64,
    /// RMS over the steps of ‖f̂ − f_ext‖, N (with an estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimate_force_error_rms_n: Option<f64>,
    /// RMS over the steps of ‖τ̂ − τ_ext‖, N·m (with an estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimate_torque_error_rms_nm: Option<f64>,
    /// Time some rotor was at a speed limit, s (with rotors only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rotor_saturation_time_s: Option<f64>,
    /// RMS over the steps of ‖p̂ − p‖, m (with a state estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav_position_error_rms_m: Option<f64>,
    /// max ‖p̂ − p‖, m (with a state estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav_position_error_max_m: Option<f64>,
    /// RMS over the steps of ‖v̂ − v‖, m/s (with a state estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav_velocity_error_rms_m_s: Option<f64>,
    /// max ‖v̂ − v‖, m/s (with a state estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav_velocity_error_max_m_s: Option<f64>,
    /// RMS over the steps of ‖Log(Rᵀ R̂)‖, rad (with a state estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav_attitude_error_rms_rad: Option<f64>,
    /// max ‖Log(Rᵀ R̂)‖, rad (with a state estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav_attitude_error_max_rad: Option<f64>,
    /// The NEES of position, velocity and attitude averaged over the steps: 9 for a
    /// consistent filter, below for a cautious one (with a state estimator only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nav_nees_mean: Option<f64>,
}

/// Time at each limit, s.
#[derive(Debug, Serialize, JsonSchema)]
pub struct SaturationDoc {
    /// Thrust at its minimum, s.
    pub thrust_min_s: Option<f64>,
    /// Thrust at its maximum, s.
    pub thrust_max_s: Option<f64>,
    /// Torque at its limit, per body axis, s.
    pub torque_s: [Option<f64>; 3],
}

/// One event of a run.
#[derive(Debug, Serialize, JsonSchema)]
pub struct EventDoc {
    /// When, s.
    pub t_s: Option<f64>,
    /// `singularity`, `local_minimum`, `escape_started`, `escape_ended`, `goal_reached`,
    /// `collision`, `diverged` or `reference_exceeds_bounds`.
    pub kind: &'static str,
    /// Which singularity (singularity events).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub singularity: Option<&'static str>,
    /// Where, NED, m (planner, goal and collision events).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_m: Option<[Option<f64>; 3]>,
    /// The obstacle touched: its index in the world (the ground is last when enabled).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obstacle: Option<usize>,
    /// The reference's highest speed, m/s (`reference_exceeds_bounds`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_speed_m_s: Option<f64>,
    /// The reference's highest acceleration, m/s² (`reference_exceeds_bounds`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub peak_acceleration_m_s2: Option<f64>,
    /// Why the run diverged.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<&'static str>,
}

impl EventDoc {
    fn new(e: &quadsim_core::Event) -> EventDoc {
        let mut doc = EventDoc {
            t_s: num(e.t_s),
            kind: e.kind.name(),
            singularity: None,
            position_m: None,
            obstacle: None,
            peak_speed_m_s: None,
            peak_acceleration_m_s2: None,
            reason: None,
        };
        match e.kind {
            EventKind::Singularity(k) => doc.singularity = Some(k.name()),
            EventKind::LocalMinimum(p)
            | EventKind::EscapeStarted(p)
            | EventKind::EscapeEnded(p)
            | EventKind::GoalReached(p) => doc.position_m = Some(vec(&p)),
            EventKind::Collision {
                position_m,
                obstacle,
            } => {
                doc.position_m = Some(vec(&position_m));
                doc.obstacle = Some(obstacle);
            }
            EventKind::Diverged(reason) => doc.reason = Some(reason),
            EventKind::ReferenceExceedsBounds(p) => {
                doc.peak_speed_m_s = num(p.speed_m_s);
                doc.peak_acceleration_m_s2 = num(p.acceleration_m_s2);
            }
        }
        doc
    }
}

impl RunSummaryDoc {
    /// The summary of a run.
    pub fn new(meta: &ResultMeta, s: &RunSummary) -> RunSummaryDoc {
        let m = &s.metrics;
        let nav = m.navigation.as_ref();
        RunSummaryDoc {
            scenario: meta.scenario_name.clone(),
            controller: meta.controller.clone(),
            outcome: s.outcome.name(),
            end_time_s: num(s.end_time_s),
            metrics: MetricsDoc {
                position_error_max_m: num(m.position_error_max_m),
                position_error_rms_m: num(m.position_error_rms_m),
                position_error_final_m: num(m.position_error_final_m),
                velocity_error_max_m_s: num(m.velocity_error_max_m_s),
                attitude_error_max_rad: num(m.attitude_error_max_rad),
                settling_time_1e3_s: m.settling_time_1e3_s.and_then(num),
                settling_time_1e5_s: m.settling_time_1e5_s.and_then(num),
                thrust_min_n: num(m.thrust_min_n),
                thrust_max_n: num(m.thrust_max_n),
                torque_max_nm: vec(&m.torque_max_nm),
                control_effort: num(m.control_effort),
                saturation_time_s: num(m.saturation_time_s),
                saturation: SaturationDoc {
                    thrust_min_s: num(m.saturation.thrust_min_s),
                    thrust_max_s: num(m.saturation.thrust_max_s),
                    torque_s: vec(&m.saturation.torque_s),
                },
                min_clearance_m: m.min_clearance_m.and_then(num),
                path_length_m: num(m.path_length_m),
                goal_reached_time_s: m.goal_reached_time_s.and_then(num),
                steps: m.steps,
                singular_steps: m.singular_steps,
                estimate_force_error_rms_n: m.estimate_force_error_rms_n.and_then(num),
                estimate_torque_error_rms_nm: m.estimate_torque_error_rms_nm.and_then(num),
                rotor_saturation_time_s: m.rotor_saturation_time_s.and_then(num),
                nav_position_error_rms_m: nav.and_then(|n| num(n.position_error_rms_m)),
                nav_position_error_max_m: nav.and_then(|n| num(n.position_error_max_m)),
                nav_velocity_error_rms_m_s: nav.and_then(|n| num(n.velocity_error_rms_m_s)),
                nav_velocity_error_max_m_s: nav.and_then(|n| num(n.velocity_error_max_m_s)),
                nav_attitude_error_rms_rad: nav.and_then(|n| num(n.attitude_error_rms_rad)),
                nav_attitude_error_max_rad: nav.and_then(|n| num(n.attitude_error_max_rad)),
                nav_nees_mean: nav.and_then(|n| num(n.nees_mean)),
            },
            events: s.events.iter().map(EventDoc::new).collect(),
            events_dropped: s.events_dropped,
            engine_version: meta.engine_version.clone(),
            seed: meta.seed,
            scenario_hash: meta.scenario_hash.clone(),
            model: meta.model.clone(),
        }
    }
}

/// The summary object `quadsim run` prints and the API returns.
pub fn summary_json(meta: &ResultMeta, s: &RunSummary) -> Value {
    serde_json::to_value(RunSummaryDoc::new(meta, s)).unwrap_or(Value::Null)
}

/// How a comparison ranks a metric.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Better {
    /// Smaller is better.
    Lower,
    /// Larger is better.
    Higher,
    /// Informative only.
    Neither,
}

/// The metrics shown in a comparison, with how each is ranked.
pub const COMPARED_METRICS: &[(&str, Better)] = &[
    ("position_error_max_m", Better::Lower),
    ("position_error_rms_m", Better::Lower),
    ("position_error_final_m", Better::Lower),
    ("velocity_error_max_m_s", Better::Lower),
    ("attitude_error_max_rad", Better::Lower),
    ("settling_time_1e3_s", Better::Lower),
    ("settling_time_1e5_s", Better::Lower),
    ("thrust_min_n", Better::Neither),
    ("thrust_max_n", Better::Neither),
    ("control_effort", Better::Lower),
    ("saturation_time_s", Better::Lower),
    ("min_clearance_m", Better::Higher),
    ("path_length_m", Better::Neither),
    ("goal_reached_time_s", Better::Lower),
    ("steps", Better::Neither),
    ("nav_position_error_rms_m", Better::Lower),
    ("nav_position_error_max_m", Better::Lower),
    ("nav_velocity_error_rms_m_s", Better::Lower),
    ("nav_attitude_error_rms_rad", Better::Lower),
    ("nav_nees_mean", Better::Neither),
    ("nav_velocity_error_max_m_s", Better::Lower),
    ("nav_attitude_error_max_rad", Better::Lower),
    ("estimate_force_error_rms_n", Better::Lower),
    ("estimate_torque_error_rms_nm", Better::Lower),
    ("rotor_saturation_time_s", Better::Lower),
    ("singular_steps", Better::Lower),
];

/// The per-axis torque maxima (the summary's `torque_max_nm` vector), as table columns.
pub const TORQUE_COLUMNS: [&str; 3] = ["torque_max_x_nm", "torque_max_y_nm", "torque_max_z_nm"];

/// Every metric a table shows (the comparison's rows, the study's columns): the compared
/// metrics, then the torque maxima by axis (ranked by none: a smaller peak torque is not
/// a better controller by itself).
pub fn table_metrics() -> impl Iterator<Item = (&'static str, Better)> {
    COMPARED_METRICS
        .iter()
        .copied()
        .chain(TORQUE_COLUMNS.iter().map(|n| (*n, Better::Neither)))
}

/// The value of table metric `name` in a summary's `metrics` (null when absent).
pub fn metric_value(metrics: &Value, name: &str) -> Value {
    match TORQUE_COLUMNS.iter().position(|t| *t == name) {
        Some(axis) => metrics["torque_max_nm"][axis].clone(),
        None => metrics[name].clone(),
    }
}
