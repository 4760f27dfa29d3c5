//! No accepted input puts a non-finite number into a sample: the bounds that come from
//! what the numerics can represent over a run (a planner's duration of at least one step,
//! a sinusoid below the step's Nyquist rate, Taylor's airspeed floor), each refused at its
//! path, and a sweep of extreme values through every numeric field of the shipped
//! scenarios in which every accepted file runs with finite samples only.

use std::ops::ControlFlow;

use quadsim::scenario::parse;
use quadsim_core::{ResourceLimits, Sample};
use serde_json::{Value, json};

use crate::support::{numeric_leaves, problems, set_at};

fn base() -> Value {
    json!({ "initial": { "position_m": [0, 0, -1] },
            "planner": { "type": "poly7", "goal_m": [1, 0, -1] },
            "simulation": { "duration_s": 0.5 } })
}

/// The review's five inputs that were accepted and put NaN into results (or ended
/// `diverged` at t = 0) are each refused at their own path, saying what bounds them.
#[test]
fn durations_frequencies_and_airspeeds_the_step_cannot_represent_are_refused() {
    let mut arrival = base();
    arrival["planner"]["arrival_time_s"] = json!(1e-300);
    let mut duration = base();
    duration["planner"] = json!({ "type": "poly7_waypoints",
        "waypoints": [{ "position_m": [1, 0, -1], "duration_s": 1e-300 }] });
    let mut speed = base();
    speed["planner"] = json!({ "type": "poly7_waypoints", "mean_speed_m_s": 1e300,
        "waypoints": [{ "position_m": [1, 0, -1] }] });
    let mut airspeed = base();
    airspeed["wind"] =
        json!({ "turbulence": { "w20_m_s": 7.7, "altitude_m": 10, "airspeed_m_s": 1e-300 } });
    let mut frequency = base();
    frequency["disturbances"] = json!([{ "type": "sinusoid", "force_n": [0.5, 0, 0],
                                         "frequency_hz": [1e308, 0, 0] }]);
    for (doc, path, says) in [
        (
            arrival,
            "planner.arrival_time_s",
            "at least one step of the run (0.001 s)",
        ),
        (
            duration,
            "planner.waypoints[0].duration_s",
            "at least one step",
        ),
        (speed, "planner.waypoints[0].duration_s", "mean_speed_m_s"),
        (
            airspeed,
            "wind.turbulence.airspeed_m_s",
            "between 1e0 and 1e3 m/s",
        ),
        (
            frequency,
            "disturbances[0].frequency_hz[0]",
            "half the step rate (500 Hz)",
        ),
    ] {
        let p = problems(&doc);
        assert_eq!(p.len(), 1, "{path}: {p:?}");
        assert_eq!(p[0].0, path);
        assert!(p[0].1.contains(says), "{path}: {}", p[0].1);
    }
    // At the bound itself each is a run.
    let mut at_step = base();
    at_step["planner"]["arrival_time_s"] = json!(0.001);
    let mut nyquist = base();
    nyquist["disturbances"] =
        json!([{ "type": "sinusoid", "force_n": [0.5, 0, 0], "frequency_hz": [500, 0, 0] }]);
    for doc in [at_step, nyquist] {
        assert_eq!(problems(&doc), [], "{doc}");
    }
}

/// A sample with a NaN or an infinity anywhere (its Debug form names them; every field
/// is in it, so a field added later is covered too).
fn finite(s: &Sample) -> bool {
    let text = format!("{s:?}");
    !text.contains("NaN") && !text.contains("inf")
}

/// Every numeric field of every shipped scenario (with its defaults written out) set in
/// turn to each of the extremes a typo or an attack gives (tiny, subnormal-adjacent, huge,
/// the largest double, negative): each file the format accepts runs (its first 300
/// samples) with every sample finite, and ends with an outcome, never a panic.
#[test]
fn no_accepted_extreme_puts_a_non_finite_number_into_a_sample() {
    const EXTREMES: [f64; 6] = [1e-300, 1e-9, 1e9, 1e300, f64::MAX, -1e300];
    let limits = ResourceLimits::default();
    let (mut accepted, mut tried) = (0, 0);
    for (name, text) in quadsim::api::EMBEDDED_SCENARIOS {
        let original: Value = serde_json::from_str(text).unwrap();
        let file = quadsim::scenario::file_from_value(original).unwrap();
        let canonical: Value = serde_json::from_str(&file.canonical_json()).unwrap();
        let mut leaves = Vec::new();
        numeric_leaves(&canonical, &mut Vec::new(), &mut leaves);
        for (path, _) in &leaves {
            for x in EXTREMES {
                let mut doc = canonical.clone();
                set_at(&mut doc, path, json!(x));
                tried += 1;
                let Ok((_, scenario)) = parse(doc.to_string().as_bytes(), &limits) else {
                    continue;
                };
                accepted += 1;
                let mut written = 0;
                let mut bad = None;
                quadsim_core::run(&scenario, &mut |s: &Sample| {
                    if !finite(s) {
                        bad = Some(format!("{s:?}"));
                        return ControlFlow::Break(());
                    }
                    written += 1;
                    if written >= 300 {
                        ControlFlow::Break(())
                    } else {
                        ControlFlow::Continue(())
                    }
                });
                assert!(
                    bad.is_none(),
                    "{name} with {path:?} = {x:e}: a non-finite sample {}",
                    bad.unwrap()
                );
            }
        }
    }
    // The sweep is not vacuous: thousands of files tried, many of them run.
    assert!(tried > 2_000 && accepted > 500, "{accepted} of {tried}");
}
