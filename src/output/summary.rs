//! The run summary (outcome, metrics, events) as JSON. Metric names are a contract: users'
//! scripts read them.

use serde_json::{Map, Value, json};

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
}

fn vec(v: &Vec3) -> Value {
    json!([v.x, v.y, v.z])
}

/// A finite number, or null (metrics are finite by construction; this is the last guard
/// that no NaN or infinity reaches a JSON document).
fn num(x: f64) -> Value {
    if x.is_finite() { json!(x) } else { Value::Null }
}

/// The summary object `quadsim run` prints and the API returns.
pub fn summary_json(meta: &ResultMeta, s: &RunSummary) -> Value {
    let m = &s.metrics;
    let events: Vec<Value> = s
        .events
        .iter()
        .map(|e| {
            let mut o = Map::new();
            o.insert("t_s".into(), num(e.t_s));
            o.insert("kind".into(), json!(e.kind.name()));
            match e.kind {
                EventKind::Singularity(k) => {
                    o.insert("singularity".into(), json!(k.name()));
                }
                EventKind::LocalMinimum(p)
                | EventKind::EscapeStarted(p)
                | EventKind::EscapeEnded(p)
                | EventKind::GoalReached(p) => {
                    o.insert("position_m".into(), vec(&p));
                }
                EventKind::Collision {
                    position_m,
                    obstacle,
                } => {
                    o.insert("position_m".into(), vec(&position_m));
                    o.insert("obstacle".into(), json!(obstacle));
                }
                EventKind::Diverged(reason) => {
                    o.insert("reason".into(), json!(reason));
                }
            }
            Value::Object(o)
        })
        .collect();
    json!({
        "scenario": meta.scenario_name,
        "controller": meta.controller,
        "outcome": s.outcome.name(),
        "end_time_s": num(s.end_time_s),
        "metrics": {
            "position_error_max_m": num(m.position_error_max_m),
            "position_error_rms_m": num(m.position_error_rms_m),
            "position_error_final_m": num(m.position_error_final_m),
            "velocity_error_max_m_s": num(m.velocity_error_max_m_s),
            "attitude_error_max_rad": num(m.attitude_error_max_rad),
            "settling_time_1e3_s": m.settling_time_1e3_s.map_or(Value::Null, num),
            "settling_time_1e5_s": m.settling_time_1e5_s.map_or(Value::Null, num),
            "thrust_min_n": num(m.thrust_min_n),
            "thrust_max_n": num(m.thrust_max_n),
            "torque_max_nm": vec(&m.torque_max_nm),
            "control_effort": num(m.control_effort),
            "saturation_time_s": num(m.saturation_time_s),
            "saturation": {
                "thrust_min_s": num(m.saturation.thrust_min_s),
                "thrust_max_s": num(m.saturation.thrust_max_s),
                "torque_s": vec(&m.saturation.torque_s),
            },
            "min_clearance_m": m.min_clearance_m.map_or(Value::Null, num),
            "path_length_m": num(m.path_length_m),
            "goal_reached_time_s": m.goal_reached_time_s.map_or(Value::Null, num),
            "steps": m.steps,
            "singular_steps": m.singular_steps,
        },
        "events": events,
        "events_dropped": s.events_dropped,
        "engine_version": meta.engine_version,
        "seed": meta.seed,
        "scenario_hash": meta.scenario_hash,
    })
}
