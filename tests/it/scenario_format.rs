//! The scenario file format: defaults, unknown fields, paths in errors, JSON pointers,
//! canonical form, and a property test that arbitrary JSON never panics validation.
#![allow(clippy::float_cmp, reason = "defaults are exact literals")]

use proptest::prelude::*;
use quadsim::scenario::{json_pointer, parse, parse_file};

use crate::support::{numeric_leaves, problems, set_at};
use quadsim_core::ResourceLimits;
use serde_json::{Value, json};

fn minimal() -> Value {
    json!({ "initial": { "position_m": [0, 0, -2] }, "planner": { "type": "poly7", "goal_m": [1, 0, -2] } })
}

#[test]
fn a_minimal_file_takes_the_documented_defaults() {
    let (file, scenario) =
        parse(minimal().to_string().as_bytes(), &ResourceLimits::default()).unwrap();
    assert_eq!(file.name, "unnamed");
    assert_eq!(file.controller.kind(), "hierarchical");
    let s = scenario.settings();
    assert_eq!((s.dt_s, s.steps, s.output_every), (0.001, 50_000, 10));
    let v = scenario.vehicle();
    assert_eq!(v.mass_kg, 1.2);
    assert_eq!(v.inertia_kg_m2[(2, 2)], 2.4832);
    assert_eq!(v.gravity_m_s2, 9.81);
}

#[test]
fn unknown_fields_are_rejected_with_their_path() {
    let mut doc = minimal();
    doc["planner"]["goal"] = json!([1, 2, 3]);
    let p = problems(&doc);
    assert_eq!(p.len(), 1);
    assert_eq!(p[0].0, "planner.goal");
    assert!(p[0].1.contains("unknown field `goal`"), "{}", p[0].1);
    let mut doc = minimal();
    doc["simulation"] = json!({ "dt": 0.01 });
    assert_eq!(problems(&doc)[0].0, "simulation.dt");
    // Inside tagged sections too, however deep.
    let mut doc = minimal();
    doc["planner"] = json!({ "type": "apf", "goal_m": [5, 0, -2], "escape": { "strategy": "tangential", "gian": 2 } });
    let p = problems(&doc);
    assert_eq!(p[0].0, "planner.escape.gian");
    assert!(p[0].1.contains("unknown field `gian`"), "{}", p[0].1);
}

/// A file may name its JSON Schema (`$schema`, for editors); the key is dropped, so the
/// scenario, its canonical text and its hash are those of the file without it.
#[test]
fn a_schema_key_is_accepted_and_no_part_of_the_scenario() {
    let mut doc = minimal();
    doc["$schema"] = json!("https://example.org/quadsim/scenario.schema.json");
    let limits = ResourceLimits::default();
    let (with, _) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    let (without, _) = parse(minimal().to_string().as_bytes(), &limits).unwrap();
    assert_eq!(with.canonical_json(), without.canonical_json());
    assert!(!with.canonical_json().contains("schema"));
    // Only a string names a schema.
    doc["$schema"] = json!(3);
    assert_eq!(problems(&doc)[0].0, "$schema");
}

#[test]
fn type_errors_name_the_field() {
    let mut doc = minimal();
    doc["controller"] = json!({ "type": "geometric", "kp": [1, 2], "kv": 1, "kr": 1, "kw": 1 });
    let p = problems(&doc);
    assert_eq!(p[0].0, "controller.kp");
    assert!(p[0].1.contains("3 numbers"));
    let mut doc = minimal();
    doc["obstacles"] =
        json!([{ "type": "cylinder", "center_xy_m": [1, 2], "radius_m": "big", "height_m": 3 }]);
    assert_eq!(problems(&doc)[0].0, "obstacles[0].radius_m");
    let mut doc = minimal();
    doc["obstacles"] = json!([{ "type": "sampled", "spacing_m": 0.5, "shape": { "type": "sphere", "center_m": [1, 2], "radius_m": 1 } }]);
    assert_eq!(problems(&doc)[0].0, "obstacles[0].shape.center_m");
    let mut doc = minimal();
    doc["planner"]["type"] = json!("rrt");
    assert!(
        problems(&doc)[0]
            .1
            .starts_with("unknown type `rrt`, expected one of `poly7`, `poly7_waypoints`, `min_snap`, `sampled`, `apf`")
    );
}

#[test]
fn semantic_problems_are_all_reported_at_once() {
    let mut doc = minimal();
    doc["vehicle"] = json!({ "mass_kg": 0, "inertia_kg_m2": [[1, 2, 0], [0, 1, 0], [0, 0, 1]] });
    doc["controller"] =
        json!({ "type": "hierarchical", "kp": [1, -1, 1], "kv": 1, "k_eta_p": 1, "k_eta_v": 0 });
    doc["simulation"] = json!({ "output_rate_hz": 5000 });
    let p = problems(&doc);
    let paths: Vec<&str> = p.iter().map(|(a, _)| a.as_str()).collect();
    assert_eq!(
        paths,
        [
            "vehicle.mass_kg",
            "vehicle.inertia_kg_m2",
            "controller.kp[1]",
            "controller.k_eta_v[0]",
            "controller.k_eta_v[1]",
            "controller.k_eta_v[2]",
            "simulation.output_rate_hz"
        ]
    );
    assert!(p.iter().any(|(_, m)| m == "must be symmetric"));
    assert!(p.iter().any(|(_, m)| m == "must be at most 1/dt"));
}

#[test]
fn scalar_gains_and_diagonal_inertia_expand() {
    let mut doc = minimal();
    doc["controller"] = json!({ "type": "geometric", "kp": 100, "kv": 8, "kr": [20, 20, 3.5], "kw": [5, 6.5, 2.5] });
    let (file, _) = parse(doc.to_string().as_bytes(), &ResourceLimits::default()).unwrap();
    let canonical: Value = serde_json::from_str(&file.canonical_json()).unwrap();
    assert_eq!(canonical["controller"]["kp"], json!([100.0, 100.0, 100.0]));
    assert_eq!(
        canonical["vehicle"]["inertia_kg_m2"][1],
        json!([0.0, 1.2416, 0.0])
    );
    // The canonical form parses back to the same file.
    assert_eq!(parse_file(file.canonical_json().as_bytes()).unwrap(), file);
}

/// A controller section takes its kind's default for each gain it leaves out, field by
/// field: the kind alone is the documented defaults, one gain given changes only that one,
/// and a section without its kind is one problem, at the tag.
#[test]
fn a_controller_section_takes_its_kinds_defaults_field_by_field() {
    use quadsim::scenario::ControllerFile;
    let limits = ResourceLimits::default();
    let controller_of = |section: Value| {
        let mut doc = minimal();
        doc["controller"] = section;
        parse(doc.to_string().as_bytes(), &limits)
            .unwrap()
            .0
            .controller
    };
    for kind in ControllerFile::KINDS {
        assert_eq!(
            controller_of(json!({ "type": kind })),
            ControllerFile::default_for(kind).unwrap(),
            "{kind}"
        );
    }
    let ControllerFile::Geometric(g) = controller_of(json!({ "type": "geometric", "kv": 3 }))
    else {
        panic!("not geometric")
    };
    let ControllerFile::Geometric(d) = ControllerFile::default_for("geometric").unwrap() else {
        panic!("not geometric")
    };
    assert_eq!(g.kv.0, [3.0; 3]);
    assert_eq!((g.kp, g.kr, g.kw), (d.kp, d.kr, d.kw));
    // The report's geometric gains are not the hierarchical ones: the defaults are the kind's.
    assert_ne!(d.kp.0, [60.0; 3]);

    // Only the kind is required: one problem, at its path, never a second at the section.
    let mut doc = minimal();
    doc["controller"] = json!({ "kp": 5 });
    let p = problems(&doc);
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].0, "controller.type");
    assert!(p[0].1.starts_with("missing field `type`"), "{p:?}");
    // A bad gain beside defaults is one problem, at its axis.
    doc["controller"] = json!({ "type": "passivity", "k_o": [1, -1, 1] });
    let p = problems(&doc);
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].0, "controller.k_o[1]");
}

#[test]
fn dotted_paths_become_json_pointers() {
    assert_eq!(json_pointer("controller.kp[1]"), "/controller/kp/1");
    assert_eq!(
        json_pointer("obstacles[0].shape.radius_m"),
        "/obstacles/0/shape/radius_m"
    );
    assert_eq!(json_pointer(""), "");
    assert_eq!(json_pointer("a/b.c~d"), "/a~1b/c~0d");
}

fn arbitrary_json() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<f64>()
            .prop_filter("finite", |x| x.is_finite())
            .prop_map(|x| json!(x)),
        any::<i64>().prop_map(|x| json!(x)),
        "[a-z_]{0,12}".prop_map(Value::String),
    ];
    leaf.prop_recursive(4, 64, 8, |inner| {
        prop_oneof![
            proptest::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            proptest::collection::btree_map(
                prop_oneof![
                    Just("type".to_string()),
                    Just("initial".to_string()),
                    Just("planner".to_string()),
                    Just("position_m".to_string()),
                    Just("goal_m".to_string()),
                    Just("obstacles".to_string()),
                    "[a-z_]{1,10}",
                ],
                inner,
                0..6
            )
            .prop_map(|m| Value::Object(m.into_iter().collect())),
        ]
    })
}

/// Replaces the value at a pseudo-random place of `doc` with `replacement`.
fn mutate(doc: &mut Value, mut choice: usize, replacement: Value) {
    match doc {
        Value::Object(m) if !m.is_empty() => {
            let keys: Vec<String> = m.keys().cloned().collect();
            let k = &keys[choice % keys.len()];
            choice /= keys.len();
            if choice.is_multiple_of(3) {
                m.insert(k.clone(), replacement);
            } else {
                mutate(m.get_mut(k).unwrap(), choice, replacement);
            }
        }
        Value::Array(a) if !a.is_empty() => {
            let n = a.len();
            let i = choice % n;
            if (choice / n).is_multiple_of(3) {
                a[i] = replacement;
            } else {
                mutate(&mut a[i], choice / n, replacement);
            }
        }
        other => *other = replacement,
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Arbitrary JSON never panics the parser, and what it accepts runs with finite output.
    #[test]
    fn arbitrary_json_never_panics_validation(doc in arbitrary_json(), choice in any::<usize>(), which in 0usize..11) {
        let files = crate::support::scenario_files();
        let mut base: Value = serde_json::from_slice(&std::fs::read(&files[which % files.len()]).unwrap()).unwrap();
        mutate(&mut base, choice, doc.clone());
        for candidate in [doc, base] {
            let limits = ResourceLimits { max_steps: 20_000, max_output_rows: 5_000, ..ResourceLimits::default() };
            match parse(candidate.to_string().as_bytes(), &limits) {
                Ok((file, scenario)) => {
                    let r = quadsim::runner::run_collect(&file, &scenario, |_| std::ops::ControlFlow::Continue(()));
                    let text = quadsim::output::summary_json(&r.meta, &r.summary).to_string();
                    prop_assert!(!text.contains("NaN") && !text.contains("inf"));
                    prop_assert!(r.trajectory.columns.iter().flatten().all(|x| x.is_finite()));
                }
                Err(p) => prop_assert!(!p.problems.is_empty()),
            }
        }
    }
}

#[test]
fn sections_must_be_objects_and_tags_strings() {
    let mut doc = minimal();
    doc["simulation"] = json!([0.001, 10.0]);
    assert_eq!(
        problems(&doc)[0],
        (
            "simulation".to_string(),
            "expected an object, not an array of 2".to_string()
        )
    );
    let mut doc = minimal();
    doc["planner"]["type"] = json!(0);
    assert_eq!(problems(&doc)[0].0, "planner.type");
    let mut doc = minimal();
    doc["obstacles"] = json!([{ "type": "sampled", "spacing_m": 1, "shape": { "type": 2 } }]);
    assert_eq!(problems(&doc)[0].0, "obstacles[0].shape.type");
}

/// Regression (cargo-fuzz): an unknown key with brackets made the pointer conversion panic.
#[test]
fn keys_with_brackets_are_reported_not_panicked_on() {
    let p = parse_file(b"{\n\"[m]]hch]cle\": {\n   }\n}\n").unwrap_err();
    assert!(p.problems[0].message.contains("unknown field"), "{p}");
    assert_eq!(json_pointer("[m]]hch]cle"), "/[m]]hch]cle");
    assert_eq!(json_pointer("a[1][22].b"), "/a/1/22/b");
    assert_eq!(json_pointer("a[x]"), "/a[x]");
}

proptest! {
    #[test]
    fn json_pointer_is_total(path in ".{0,40}") {
        let p = json_pointer(&path);
        prop_assert!(p.is_empty() || p.starts_with('/'));
    }
}

/// Every variant of every tagged section, as serialised, parses back to itself: the
/// `Deserialize` arms (one helper, written by hand to keep exact paths) name each kind as
/// the derived `Serialize` does.
#[test]
fn every_tagged_variant_round_trips() {
    let shape = json!({ "type": "cylinder", "center_xy_m": [30, 0], "radius_m": 1, "height_m": 2 });
    let obstacles = json!([
        shape,
        { "type": "sphere", "center_m": [30, 5, -3], "radius_m": 1, "k_repulsive": 0.5 },
        { "type": "box", "min_m": [40, 0, -3], "max_m": [41, 1, -2], "influence_m": 2 },
        { "type": "points", "points_m": [[50, 0, -2], [50, 1, -2]] },
        { "type": "sampled", "spacing_m": 0.5,
          "shape": { "type": "sphere", "center_m": [60, 0, -3], "radius_m": 1 } },
        { "type": "sampled", "spacing_m": 0.5,
          "shape": { "type": "box", "min_m": [70, 0, -3], "max_m": [71, 1, -2] } },
        { "type": "sampled", "spacing_m": 0.5, "shape": shape.clone() },
    ]);
    let mut docs = Vec::new();
    for (yaw, escape) in [
        (
            json!({ "mode": "constant", "yaw_rad": 0.3 }),
            json!({ "strategy": "none" }),
        ),
        (
            json!({ "mode": "along_velocity" }),
            json!({ "strategy": "random_walk" }),
        ),
        (
            json!({ "mode": "constant" }),
            json!({ "strategy": "tangential", "gain": 2 }),
        ),
    ] {
        let mut doc = minimal();
        doc["planner"] =
            json!({ "type": "apf", "goal_m": [5, 0, -2], "yaw": yaw, "escape": escape });
        doc["obstacles"] = obstacles.clone();
        docs.push(doc);
    }
    for controller in ["hierarchical", "geometric"] {
        let mut doc = minimal();
        doc["controller"] = json!({ "type": controller });
        doc["controller"] = serde_json::to_value(
            quadsim::scenario::ControllerFile::default_for(controller).unwrap(),
        )
        .unwrap();
        docs.push(doc);
    }
    let mut doc = minimal();
    doc["planner"] =
        json!({ "type": "apf", "goal_m": [5, 0, -2], "filter": { "type": "ema", "alpha": 0.01 } });
    docs.push(doc);
    for doc in docs {
        let (file, _) = parse(doc.to_string().as_bytes(), &ResourceLimits::default())
            .unwrap_or_else(|p| panic!("{doc}: {p}"));
        assert_eq!(parse_file(file.canonical_json().as_bytes()).unwrap(), file);
    }
    // A kind without fields takes none (serde's unit variant ignored them).
    let mut doc = minimal();
    doc["planner"] =
        json!({ "type": "apf", "goal_m": [5, 0, -2], "escape": { "strategy": "none", "gain": 1 } });
    assert_eq!(problems(&doc)[0].0, "planner.escape.gain");
}

// ---- The JSON Schema of scenario files and the validator agree -------------------------

/// The schema node describing `instance` at `path` (object keys and array indices), through
/// `$ref`s, tagged unions (the variant whose tag the instance carries) and nullable types,
/// with the node's location in the schema for the coverage count.
fn schema_at<'a>(root: &'a Value, path: &[Value], instance: &Value) -> (String, &'a Value) {
    fn resolve<'a>(
        root: &'a Value,
        mut at: String,
        mut node: &'a Value,
        instance: &Value,
    ) -> (String, &'a Value) {
        loop {
            if let Some(r) = node.get("$ref").and_then(Value::as_str) {
                let name = r.trim_start_matches("#/$defs/");
                at = format!("$defs/{name}");
                node = &root["$defs"][name];
            } else if let Some(branches) = node.get("allOf").and_then(Value::as_array) {
                // A discriminated union: the `then` whose `if` names the instance's tag.
                let chosen = branches.iter().enumerate().find(|(_, b)| {
                    b["if"]["properties"].as_object().is_some_and(|props| {
                        props
                            .iter()
                            .all(|(k, p)| instance.get(k) == Some(&p["const"]))
                    })
                });
                let (i, b) = chosen.unwrap_or_else(|| panic!("no branch of {at} takes {instance}"));
                at = format!("{at}/allOf/{i}/then");
                node = &b["then"];
            } else if let Some(variants) = node
                .get("oneOf")
                .or_else(|| node.get("anyOf"))
                .and_then(Value::as_array)
            {
                let chosen = variants.iter().enumerate().find(|(_, v)| {
                    let v = match v.get("$ref").and_then(Value::as_str) {
                        Some(r) => &root["$defs"][r.trim_start_matches("#/$defs/")],
                        None => v,
                    };
                    let types: Vec<&str> = match &v["type"] {
                        Value::String(t) => vec![t.as_str()],
                        Value::Array(ts) => ts.iter().filter_map(Value::as_str).collect(),
                        _ => vec![],
                    };
                    let type_ok = types.is_empty() && !instance.is_null()
                        || match instance {
                            Value::Null => types.contains(&"null"),
                            Value::Number(_) => {
                                types.contains(&"number") || types.contains(&"integer")
                            }
                            Value::Array(_) => types.contains(&"array"),
                            Value::Object(_) => types.contains(&"object"),
                            _ => true,
                        };
                    let tags_ok = v["properties"].as_object().is_none_or(|props| {
                        props
                            .iter()
                            .all(|(k, p)| p.get("const").is_none_or(|c| instance.get(k) == Some(c)))
                    });
                    type_ok && tags_ok
                });
                let (i, v) =
                    chosen.unwrap_or_else(|| panic!("no variant of {at} takes {instance}"));
                at = format!("{at}/oneOf/{i}");
                node = v;
            } else {
                return (at, node);
            }
        }
    }
    let (mut at, mut node) = resolve(root, String::new(), root, instance);
    let mut here = instance;
    for step in path {
        let (next_at, next, next_here) = match step {
            Value::String(k) => (
                format!("{at}/properties/{k}"),
                &node["properties"][k],
                &here[k],
            ),
            Value::Number(i) => {
                let i = i.as_u64().unwrap() as usize;
                (format!("{at}/items"), &node["items"], &here[i])
            }
            _ => unreachable!(),
        };
        (at, node) = resolve(root, next_at, next, next_here);
        here = next_here;
    }
    (at, node)
}

/// Whether the schema node takes the number `x` (the keywords the format's schema uses;
/// integers compared as integers, so u64::MAX is not rounded to 2⁶⁴).
fn schema_takes(node: &Value, x: &Value) -> bool {
    use std::cmp::Ordering;
    fn int(v: &Value) -> Option<i128> {
        v.as_i64()
            .map(i128::from)
            .or_else(|| v.as_u64().map(i128::from))
    }
    fn cmp(a: &Value, b: &Value) -> Ordering {
        match (int(a), int(b)) {
            (Some(a), Some(b)) => a.cmp(&b),
            _ => a.as_f64().unwrap().total_cmp(&b.as_f64().unwrap()),
        }
    }
    if node["type"] == "integer" && int(x).is_none() {
        return false; // JSON Schema would take 2.0; the format writes integers as such
    }
    node.get("minimum")
        .is_none_or(|m| cmp(x, m) != Ordering::Less)
        && node
            .get("maximum")
            .is_none_or(|m| cmp(x, m) != Ordering::Greater)
        && node["enum"]
            .as_array()
            .is_none_or(|e| e.iter().any(|v| cmp(v, x) == Ordering::Equal))
}

/// `x` as a client writes it: an integral value of an integer field as an integer.
fn written(x: f64, integer: bool) -> Value {
    if integer && x.fract() == 0.0 && x.abs() < 9.2e18 {
        json!(x as i64)
    } else {
        json!(x)
    }
}

/// Problems of other checks than one value's bounds: they may name the same field.
const NOT_BOUNDS: &[&str] = &[
    "one step of the run",
    "half the step rate",
    "the minimum thrust",
    "the smallest corner",
    " steps of dt",
    "output rows",
    "at most 1/dt",
    "inside",
    "cloud points",
    "the time it comes on",
    "the ramp's start",
    "needs an estimator",
    "whole number of steps",
    "at most sensors.imu.rate_hz",
    "below simulation.duration_s",
    "the lowest rotor speed",
    "independently",
    "must differ from the point before it",
    "later than the sample before it",
];

fn pointer_of(path: &[Value]) -> String {
    path.iter()
        .map(|s| match s {
            Value::String(k) => format!("/{k}"),
            other => format!("/{other}"),
        })
        .collect()
}

/// The committed `openapi/scenario.schema.json` is the generated schema, and at every
/// numeric field of every shipped scenario (with its defaults written out) and of a file
/// using every other variant, the schema and the validator agree value by value: at each
/// bound, one step past it, and at values no bound allows (−1, 0, a subnormal, 1e7,
/// 1e300). Every bound the schema states is probed.
#[test]
fn the_scenario_schema_states_the_validators_bounds_and_they_agree_at_each() {
    let schema = quadsim::api::scenario_schema();
    let path = crate::support::root().join("openapi/scenario.schema.json");
    if std::env::var_os("QUADSIM_BLESS").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&schema).unwrap() + "\n").unwrap();
    }
    let committed: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert!(
        committed == schema,
        "openapi/scenario.schema.json is stale: run `cargo run -q -- schema > openapi/scenario.schema.json`"
    );

    let mut fixtures: Vec<Value> = quadsim::api::EMBEDDED_SCENARIOS
        .iter()
        .map(|(_, text)| serde_json::from_str(text).unwrap())
        .collect();
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "vehicle": { "limits": { "thrust_min_n": 1.0, "thrust_max_n": 30.0, "torque_max_nm": [1.0, 1.0, 0.5] },
                     "rotors": { "layout": { "type": "x", "arm_length_m": 0.2 },
                                 "thrust_coefficient_n_s2": 1e-5, "moment_coefficient_nm_s2": 1.6e-7,
                                 "speed_max_rad_s": 1500 } },
        "planner": { "type": "apf", "goal_m": [20, 0, -2], "force_use": "acceleration",
                     "yaw": { "mode": "along_velocity" }, "escape": { "strategy": "tangential" },
                     "filter": { "type": "ema", "alpha": 0.002 } },
        "obstacles": [
            { "type": "sphere", "center_m": [10, 5, -2], "radius_m": 1, "k_repulsive": 0.5, "influence_m": 2 },
            { "type": "box", "min_m": [10, -8, -3], "max_m": [11, -7, -1], "k_repulsive": 0.5, "influence_m": 2 },
            { "type": "sampled", "spacing_m": 0.5, "shape": { "type": "cylinder", "center_xy_m": [5, 9], "radius_m": 0.5, "height_m": 2 },
              "k_repulsive": 0.5, "influence_m": 2 },
            { "type": "cylinder", "center_xy_m": [-5, 9], "radius_m": 0.5, "height_m": 2, "k_repulsive": 0.5, "influence_m": 2 },
            { "type": "points", "points_m": [[-9, -9, -1]], "k_repulsive": 0.5, "influence_m": 2 }
        ],
        "controller": { "type": "geometric", "kp": 16, "kv": 5.6, "kr": 8.81, "kw": 2.54,
                        "model": { "mass_kg": 1.1, "gravity_m_s2": 9.8, "inertia_kg_m2": [1.2, 1.2, 2.4],
                                   "thrust_coefficient_n_s2": 1.1e-5, "moment_coefficient_nm_s2": 1.5e-7,
                                   "layout": { "type": "x", "arm_length_m": 0.25 } } },
        "simulation": { "duration_s": 2 }
    }));
    // The disturbances, the wind and the controller variants no shipped file uses.
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "vehicle": { "drag": { "linear_n_s_m": [0.1, 0.2, 0.3], "quadratic_n_s2_m2": [0.01, 0.02, 0.03] },
                     "rotors": { "layout": { "type": "custom", "rotors": [
                         { "position_m": [0.2, 0.1, 0], "spin": "cw" }, { "position_m": [-0.2, -0.1, 0], "spin": "cw" },
                         { "position_m": [0.1, -0.2, 0], "spin": "ccw" }, { "position_m": [-0.1, 0.2, 0], "spin": "ccw" } ] },
                                 "thrust_coefficient_n_s2": 1e-5, "moment_coefficient_nm_s2": 1.6e-7,
                                 "speed_min_rad_s": 10, "speed_max_rad_s": 1500,
                                 "motor": { "rise_s": 0.01, "fall_s": 0.02 } } },
        "planner": { "type": "poly7", "goal_m": [1, 0, -2] },
        "disturbances": [
            { "type": "step", "force_n": [1, 0, 0], "on_s": 0.5, "off_s": 1.5 },
            { "type": "ramp", "torque_nm": [0, 0, 0.1], "frame": "body", "start_s": 0.2, "end_s": 1.0 },
            { "type": "sinusoid", "force_n": [0.5, 0.5, 0], "frequency_hz": [1, 2, 0], "phase_rad": [0, 1, 0] }
        ],
        "wind": { "mean_m_s": [1, 2, 0], "gusts": [{ "start_s": 0.5, "length_s": 1, "amplitude_m_s": [0, 3, 0] }],
                  "turbulence": { "w20_m_s": 7.7, "altitude_m": 10, "airspeed_m_s": 4 } },
        "estimator": { "order": 3, "c0_1_s": 20 },
        "controller": { "type": "passivity", "kp": 60, "kv": 8, "nu": 10, "d_o": 10, "k_o": 300,
                        "compensate_estimate": true,
                        "model": { "layout": { "type": "custom", "rotors": [
                            { "position_m": [0.22, 0.1, 0], "spin": "cw" }, { "position_m": [-0.2, -0.1, 0], "spin": "cw" },
                            { "position_m": [0.1, -0.2, 0], "spin": "ccw" }, { "position_m": [-0.1, 0.2, 0], "spin": "ccw" } ] } } },
        "simulation": { "duration_s": 2 }
    }));
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "planner": { "type": "poly7", "goal_m": [1, 0, -2] },
        "vehicle": { "rotors": { "layout": { "type": "plus", "arm_length_m": 0.25 },
                                 "thrust_coefficient_n_s2": 1e-5, "moment_coefficient_nm_s2": 1.6e-7,
                                 "speed_max_rad_s": 1500 } },
        "simulation": { "duration_s": 1 }
    }));
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "planner": { "type": "poly7_waypoints", "mean_speed_m_s": 1.5, "start_time_s": 1,
                     "waypoints": [{ "position_m": [1, 0, -2], "yaw_rad": 0.5, "duration_s": 2 },
                                   { "position_m": [1, 1, -2] }] },
        "simulation": { "duration_s": 1 }
    }));
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "planner": { "type": "min_snap", "mean_speed_m_s": 1.5, "start_time_s": 1,
                     "refine_times": true, "max_speed_m_s": 3, "max_acceleration_m_s2": 4,
                     "waypoints": [{ "position_m": [1, 0, -2], "yaw_rad": 0.5, "duration_s": 2,
                                     "velocity_m_s": [0.5, 0.1, 0], "acceleration_m_s2": [0, 0.1, 0.2] },
                                   { "position_m": [1, 1, -2] }] },
        "simulation": { "duration_s": 1 }
    }));
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "planner": { "type": "sampled", "samples": {
            "t_s": [0, 0.5, 1, 1.5], "position_m": [[0, 0, -2], [0.1, 0, -2], [0.3, 0.1, -2], [0.4, 0.2, -2]],
            "yaw_rad": [0, 0.1, 0.2, 0.3], "velocity_m_s": [[0, 0, 0], [0.3, 0.1, 0], [0.3, 0.2, 0], [0, 0, 0]],
            "acceleration_m_s2": [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0, 0, 0]] } },
        "simulation": { "duration_s": 1 }
    }));
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "planner": { "type": "apf", "goal_m": [3, 0, -2], "waypoints": [[1, 1, -2]],
                     "switch_radius_m": 0.1 },
        "simulation": { "duration_s": 1 }
    }));
    // The sensors and the state estimator, every field written.
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "planner": { "type": "poly7", "goal_m": [1, 0, -2] },
        "sensors": {
            "imu": { "rate_hz": 500, "gyro_noise_density_rad_s_sqrt_hz": 1e-3,
                     "gyro_bias_walk_rad_s2_sqrt_hz": 1e-4, "gyro_bias_rad_s": [0.01, 0, 0],
                     "accel_noise_density_m_s2_sqrt_hz": 2e-3, "accel_bias_walk_m_s3_sqrt_hz": 3e-3,
                     "accel_bias_m_s2": [0, 0.05, 0] },
            "position": { "rate_hz": 100, "noise_m": 0.01, "attitude_noise_rad": 0.01,
                          "latency_s": 0.02, "dropout_probability": 0.1 }
        },
        "state_estimator": { "type": "eskf", "initial_position_sigma_m": 0.01,
                             "initial_velocity_sigma_m_s": 0.01, "initial_attitude_sigma_rad": 0.01,
                             "initial_accel_bias_sigma_m_s2": 0.1, "initial_gyro_bias_sigma_rad_s": 0.01,
                             "noise_scale": 1.5, "prediction_rate_hz": 250 },
        "simulation": { "duration_s": 2 }
    }));
    fixtures.push(json!({
        "initial": { "position_m": [0, 0, -2] },
        "planner": { "type": "poly7", "goal_m": [1, 0, -2] },
        "sensors": { "imu": {}, "position": { "attitude_noise_rad": 0.005 } },
        "state_estimator": { "type": "complementary", "attitude_gain_1_s": 2,
                             "bias_gain_1_s2": 0.5, "position_bandwidth_rad_s": 5 },
        "simulation": { "duration_s": 1 }
    }));
    for ground_effect in [
        json!({ "type": "single_rotor", "radius_m": 0.1 }),
        json!({ "type": "multirotor", "radius_m": 0.1, "spacing_m": 0.3 }),
    ] {
        fixtures.push(json!({
            "initial": { "position_m": [0, 0, -2] },
            "planner": { "type": "poly7", "goal_m": [1, 0, -2] },
            "vehicle": { "rotors": { "layout": { "type": "x", "arm_length_m": 0.2 },
                                     "thrust_coefficient_n_s2": 1e-5, "moment_coefficient_nm_s2": 1.6e-7,
                                     "speed_max_rad_s": 1500, "ground_effect": ground_effect,
                                     "drag_n_s2_rad_m": [1e-4, 1e-4, 2e-4],
                                     "ceiling_effect": { "radius_m": 0.1, "ceiling_z_m": -10 } } },
            "simulation": { "duration_s": 1 }
        }));
    }
    let limits = ResourceLimits::default();
    let mut bounded = std::collections::BTreeSet::new();
    let mut probed = std::collections::BTreeSet::new();
    let mut checked = 0;
    // Each fixture as written (a gain may be one number) and with its defaults written out.
    let docs: Vec<Value> = fixtures
        .into_iter()
        .flat_map(|fixture| {
            let file = quadsim::scenario::file_from_value(fixture.clone()).unwrap();
            [
                fixture,
                serde_json::from_str(&file.canonical_json()).unwrap(),
            ]
        })
        .collect();
    for doc in docs {
        let mut leaves = Vec::new();
        numeric_leaves(&doc, &mut Vec::new(), &mut leaves);
        for (leaf, value) in leaves {
            let (at, node) = schema_at(&schema, &leaf, &doc);
            let integer = node["type"] == "integer";
            let mut candidates: Vec<Value> = [value, -1.0, 0.0, 5e-324, 1e7, 1e300]
                .into_iter()
                .map(|x| written(x, integer))
                .collect();
            for (key, toward) in [("minimum", f64::NEG_INFINITY), ("maximum", f64::INFINITY)] {
                if let Some(b) = node.get(key).filter(|b| b.is_number()) {
                    bounded.insert(format!("{at}/{key}"));
                    candidates.push(b.clone());
                    if integer {
                        // The next integer past it (none past u64::MAX: JSON has it, serde not).
                        let step = if toward > 0.0 { 1 } else { -1 };
                        if let Some(past) = b.as_i64().and_then(|i| i.checked_add(step)) {
                            candidates.push(json!(past));
                        } else if let Some(past) =
                            b.as_u64().and_then(|u| u.checked_add_signed(step))
                        {
                            candidates.push(json!(past));
                        }
                    } else {
                        candidates.push(json!(next_toward(b.as_f64().unwrap(), toward)));
                    }
                }
            }
            if node["minimum"].is_number() || node["maximum"].is_number() || node["enum"].is_array()
            {
                probed.insert(at.clone());
            }
            let pointer = pointer_of(&leaf);
            for x in candidates {
                let mut changed = doc.clone();
                set_at(&mut changed, &leaf, x.clone());
                let refused: Vec<String> = match parse(changed.to_string().as_bytes(), &limits) {
                    Ok(_) => vec![],
                    Err(p) => p
                        .problems
                        .into_iter()
                        // At the field, or at an axis of it (a scalar gain is three).
                        .filter(|p| {
                            let at = json_pointer(&p.path);
                            at == pointer || at.starts_with(&format!("{pointer}/"))
                        })
                        .filter(|p| !NOT_BOUNDS.iter().any(|n| p.message.contains(n)))
                        .map(|p| p.message)
                        .collect(),
                };
                assert_eq!(
                    schema_takes(node, &x),
                    refused.is_empty(),
                    "{pointer} = {x}: the schema ({at}: {node}) and the validator ({refused:?}) disagree"
                );
                checked += 1;
            }
        }
    }
    // Every bound of the schema was probed by some fixture's field.
    let mut stated = std::collections::BTreeSet::new();
    collect_bounds(&schema, String::new(), &mut stated);
    let unprobed: Vec<_> = stated.difference(&bounded).collect();
    assert!(
        unprobed.is_empty(),
        "bounds no fixture probes: {unprobed:?}"
    );
    assert!(
        probed.len() >= 30 && checked > 1000,
        "{} fields, {checked} values",
        probed.len()
    );
}

fn next_toward(x: f64, toward: f64) -> f64 {
    // One ulp past the bound (toward ±∞), or a representable step for 0.
    let bits = x.to_bits();
    let up = toward > x;
    match (x == 0.0, x > 0.0, up) {
        (true, _, true) => f64::from_bits(1),
        (true, _, false) => -f64::from_bits(1),
        (false, true, true) | (false, false, false) => f64::from_bits(bits + 1),
        _ => f64::from_bits(bits - 1),
    }
}

fn collect_bounds(v: &Value, at: String, out: &mut std::collections::BTreeSet<String>) {
    if let Value::Object(m) = v {
        for (k, x) in m {
            let here = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}/{k}")
            };
            if (k == "minimum" || k == "maximum") && x.is_number() {
                out.insert(here.clone());
            }
            collect_bounds(x, here, out);
        }
    } else if let Value::Array(a) = v {
        for (i, x) in a.iter().enumerate() {
            collect_bounds(x, format!("{at}/{i}"), out);
        }
    }
}

/// A file with several structural faults gets every one in one answer, each at its path
/// and saying what the field takes in the file's terms (serde alone stops at the first).
#[test]
fn every_structural_problem_is_reported_at_once_in_the_files_terms() {
    let mut doc = minimal();
    doc["vehicle"] = json!({ "mass_kg": "heavy", "inertia_kg_m2": [[1, 0, 0], [0, 1, 0]] });
    doc["planner"]["gaol_m"] = json!([1, 0, -2]);
    doc["controller"] = json!({ "type": "geometric", "kp": [1, 2] });
    doc["obstacles"] = json!([{ "type": "cylinder", "center_xy_m": [1, 2], "radius_m": true }, { "type": "cone" }]);
    doc["simulation"] = json!({ "dt_s": null });
    let p = problems(&doc);
    let at = |path: &str| -> String {
        p.iter()
            .filter(|(q, _)| q == path)
            .map(|(_, m)| m.clone())
            .collect::<Vec<_>>()
            .join(" | ")
    };
    let expected = [
        (
            "controller.kp",
            "expected an array of 3 numbers, each > 0, not an array of 2",
        ),
        (
            "obstacles[0].height_m",
            "missing field `height_m`: a number, > 0",
        ),
        (
            "obstacles[0].radius_m",
            "expected a number in m, > 0, not true",
        ),
        (
            "obstacles[1].type",
            "unknown type `cone`, expected one of `cylinder`, `sphere`, `box`, `points`, `sampled`",
        ),
        (
            "planner.gaol_m",
            "unknown field `gaol_m`, expected one of `arrival_time_s`, `goal_m`, `goal_yaw_rad`, `start_time_s`, `type`",
        ),
        (
            "simulation.dt_s",
            "expected a number in s, between 1e-6 and 1e-1, not null",
        ),
        (
            "vehicle.inertia_kg_m2",
            "expected an array of 3 numbers or an array of 3 arrays of 3 numbers, not an array of 2",
        ),
        (
            "vehicle.mass_kg",
            "expected a number in kg, between 1e-5 and 1e5, not the string \"heavy\"",
        ),
    ];
    for (path, message) in expected {
        assert_eq!(at(path), message, "{p:#?}");
    }
    assert_eq!(p.len(), expected.len(), "{p:#?}");
    // A valid file pays nothing: serde reads it; and one fault alone is one problem.
    assert!(problems(&minimal()).is_empty());
    let mut one = minimal();
    one["ground"] = json!("yes");
    assert_eq!(
        problems(&one),
        vec![(
            "ground".to_string(),
            "expected true or false, not the string \"yes\"".to_string()
        )]
    );
}

/// `planner.stuck.enabled: false` turns the local-minimum detector off: the report's
/// trapped run (which ends `stuck` at its first local minimum) hovers there to the end.
/// A file that leaves it on keeps its canonical text, so its hash and result are as they
/// were before the switch existed.
#[test]
fn the_stuck_detector_can_be_switched_off() {
    let text = std::fs::read_to_string(
        crate::support::root().join("scenarios/report-7-local-minimum.json"),
    )
    .unwrap();
    let mut doc: Value = serde_json::from_str(&text).unwrap();
    let limits = ResourceLimits::default();
    let (on, scenario) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    assert!(!on.canonical_json().contains("enabled"));
    let run = |f: &quadsim::scenario::ScenarioFile, s| {
        quadsim::runner::run_collect(f, s, |_| std::ops::ControlFlow::Continue(())).summary
    };
    let stuck = run(&on, &scenario);
    assert_eq!(stuck.outcome.name(), "stuck");
    doc["planner"]["stuck"] = json!({ "enabled": false });
    let (off, scenario) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    assert!(off.canonical_json().contains("\"enabled\":false"));
    let hovered = run(&off, &scenario);
    assert_eq!(hovered.outcome.name(), "completed");
    assert!(
        hovered
            .events
            .iter()
            .all(|e| e.kind.name() != "local_minimum")
    );
    assert!(
        hovered.end_time_s > stuck.end_time_s + 10.0,
        "{} vs {}",
        hovered.end_time_s,
        stuck.end_time_s
    );
}

/// `planner.filter: {"type": "ema", "alpha": α}` runs the report's discrete filter. With
/// α = dt_s/τ_f the report's APF course is the continuous filter's to within a few
/// millimetres (first order in dt), yet not bit-equal (a different law); a file without
/// `filter` keeps its canonical text. A bad α or kind is reported at its path.
#[test]
fn the_reports_discrete_ema_is_a_planner_filter() {
    let text = std::fs::read_to_string(
        crate::support::root().join("scenarios/report-5-apf-hierarchical.json"),
    )
    .unwrap();
    let mut doc: Value = serde_json::from_str(&text).unwrap();
    let limits = ResourceLimits::default();
    let (continuous, scenario) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    assert!(!continuous.canonical_json().contains("\"filter\""));
    let positions = |s: &quadsim_core::Scenario| {
        let mut out = Vec::new();
        let summary = quadsim_core::run(s, &mut |sample: &quadsim_core::Sample| {
            out.push(sample.ref_position_m);
            std::ops::ControlFlow::Continue(())
        });
        (summary, out)
    };
    let (a, pa) = positions(&scenario);
    let tau = doc["planner"]["filter_time_constant_s"]
        .as_f64()
        .unwrap_or(0.5);
    let dt = doc["simulation"]["dt_s"].as_f64().unwrap_or(1e-3);
    doc["planner"]["filter"] = json!({ "type": "ema", "alpha": dt / tau });
    let (ema, scenario) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    assert!(
        ema.canonical_json()
            .contains("\"filter\":{\"alpha\":0.002,\"type\":\"ema\"}")
    );
    let (b, pb) = positions(&scenario);
    assert_eq!(a.outcome.name(), b.outcome.name());
    assert_eq!(pa.len(), pb.len());
    let gap = pa
        .iter()
        .zip(&pb)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max);
    assert!(gap > 0.0 && gap < 5e-3, "{gap}");

    for (filter, path) in [
        (json!({ "type": "ema", "alpha": 0 }), "planner.filter.alpha"),
        (
            json!({ "type": "ema", "alpha": 1.5 }),
            "planner.filter.alpha",
        ),
        (json!({ "type": "ema" }), "planner.filter"),
        (
            json!({ "type": "ema", "alpha": 0.1, "beta": 1 }),
            "planner.filter.beta",
        ),
        (json!({ "type": "butterworth" }), "planner.filter.type"),
    ] {
        doc["planner"]["filter"] = filter.clone();
        let found = problems(&doc);
        assert!(found.iter().any(|(p, _)| p == path), "{filter}: {found:?}");
    }
}

/// `vehicle.rotors`: the three layouts and the motor round-trip; a run with rotors has a
/// speed and a command column per rotor and the rotor-saturation metric; each bad value
/// is reported at its path, and a file without rotors keeps its canonical text.
#[test]
fn rotors_and_motors_are_a_vehicle_section() {
    let rotors = |layout: Value| {
        json!({ "layout": layout, "thrust_coefficient_n_s2": 1e-5,
                "moment_coefficient_nm_s2": 1.6e-7, "speed_max_rad_s": 1500,
                "motor": { "rise_s": 0.01, "fall_s": 0.02 } })
    };
    let custom = json!({ "type": "custom", "rotors": [
        { "position_m": [0.2, 0, 0], "spin": "cw" }, { "position_m": [0, 0.2, 0], "spin": "ccw" },
        { "position_m": [-0.2, 0, 0], "spin": "cw" }, { "position_m": [0, -0.2, 0], "spin": "ccw" },
        { "position_m": [0.1, 0.1, 0], "spin": "cw" }, { "position_m": [-0.1, -0.1, 0], "spin": "ccw" } ] });
    let limits = ResourceLimits::default();
    for (layout, n) in [
        (json!({ "type": "x", "arm_length_m": 0.2 }), 4),
        (json!({ "type": "plus", "arm_length_m": 0.2 }), 4),
        (custom, 6),
    ] {
        let mut doc = minimal();
        doc["simulation"] = json!({ "duration_s": 1 });
        doc["vehicle"] = json!({ "rotors": rotors(layout.clone()) });
        let (file, scenario) =
            parse(doc.to_string().as_bytes(), &limits).unwrap_or_else(|p| panic!("{layout}: {p}"));
        assert_eq!(parse_file(file.canonical_json().as_bytes()).unwrap(), file);
        assert_eq!(scenario.rotor_count(), n);
        let set = quadsim::output::ColumnSet::of(&scenario);
        let names: Vec<&str> = set.columns().map(|c| c.name).collect();
        assert!(names.contains(&format!("rotor_{}_rad_s", n - 1).as_str()));
        assert!(names.contains(&format!("rotor_{}_cmd_rad_s", n - 1).as_str()));
        assert!(!names.contains(&format!("rotor_{n}_rad_s").as_str()));
        let run =
            quadsim::runner::run_collect(&file, &scenario, |_| std::ops::ControlFlow::Continue(()));
        assert_eq!(run.summary.metrics.rotor_saturation_time_s, Some(0.0));
        let summary = quadsim::output::summary_json(&run.meta, &run.summary);
        assert_eq!(summary["metrics"]["rotor_saturation_time_s"], json!(0.0));
    }
    let (plain, _) = parse(minimal().to_string().as_bytes(), &limits).unwrap();
    assert!(!plain.canonical_json().contains("rotors"));
    // Ground effect: the multirotor model's spacing defaults to the nearest hubs' distance
    // (0.2 √2 for an X of 0.2 m arms); the file keeps it unsaid, and reads back the same.
    let mut doc = minimal();
    let mut r = rotors(json!({ "type": "x", "arm_length_m": 0.2 }));
    r["ground_effect"] = json!({ "type": "multirotor", "radius_m": 0.1 });
    doc["vehicle"] = json!({ "rotors": r });
    let (file, _) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    assert_eq!(parse_file(file.canonical_json().as_bytes()).unwrap(), file);

    let base = rotors(json!({ "type": "x", "arm_length_m": 0.2 }));
    for (change, path) in [
        (
            json!({ "thrust_coefficient_n_s2": 0 }),
            "vehicle.rotors.thrust_coefficient_n_s2",
        ),
        (
            json!({ "moment_coefficient_nm_s2": -1 }),
            "vehicle.rotors.moment_coefficient_nm_s2",
        ),
        (
            json!({ "speed_min_rad_s": 2000 }),
            "vehicle.rotors.speed_max_rad_s",
        ),
        (
            json!({ "speed_min_rad_s": -1 }),
            "vehicle.rotors.speed_min_rad_s",
        ),
        (
            json!({ "motor": { "rise_s": -0.1, "fall_s": 0 } }),
            "vehicle.rotors.motor.rise_s",
        ),
        (
            json!({ "motor": { "rise_s": 0.1 } }),
            "vehicle.rotors.motor",
        ),
        (
            json!({ "layout": { "type": "x", "arm_length_m": 0 } }),
            "vehicle.rotors.layout.arm_length_m",
        ),
        (
            json!({ "layout": { "type": "hexa" } }),
            "vehicle.rotors.layout.type",
        ),
        (
            json!({ "ground_effect": { "type": "single_rotor", "radius_m": 0 } }),
            "vehicle.rotors.ground_effect.radius_m",
        ),
        (
            json!({ "ground_effect": { "type": "multirotor", "radius_m": 0.1, "spacing_m": -1 } }),
            "vehicle.rotors.ground_effect.spacing_m",
        ),
        (
            json!({ "ground_effect": { "type": "image" } }),
            "vehicle.rotors.ground_effect.type",
        ),
        (
            json!({ "drag_n_s2_rad_m": [1e-4, -1, 0] }),
            "vehicle.rotors.drag_n_s2_rad_m[1]",
        ),
        (
            json!({ "ceiling_effect": { "radius_m": 0, "ceiling_z_m": -3 } }),
            "vehicle.rotors.ceiling_effect.radius_m",
        ),
        (
            json!({ "ceiling_effect": { "radius_m": 0.1, "ceiling_z_m": -1e9 } }),
            "vehicle.rotors.ceiling_effect.ceiling_z_m",
        ),
        (
            json!({ "layout": { "type": "custom", "rotors": [{ "position_m": [0.2, 0, 0], "spin": "cw" }] } }),
            "vehicle.rotors.layout",
        ),
        (
            json!({ "layout": { "type": "custom", "rotors": [
            { "position_m": [0.2, 0, 0], "spin": "cw" }, { "position_m": [0.4, 0, 0], "spin": "ccw" },
            { "position_m": [-0.2, 0, 0], "spin": "cw" }, { "position_m": [1e7, 0, 0], "spin": "ccw" } ] } }),
            "vehicle.rotors.layout.rotors[3].position_m[0]",
        ),
        (
            json!({ "layout": { "type": "custom", "rotors": [
            { "position_m": [0.2, 0, 0], "spin": "cw" }, { "position_m": [0.4, 0, 0], "spin": "ccw" },
            { "position_m": [-0.2, 0, 0], "spin": "cw" }, { "position_m": [-0.4, 0, 0], "spin": "ccw" } ] } }),
            "vehicle.rotors.layout",
        ),
        (
            json!({ "layout": { "type": "custom", "rotors": [{ "position_m": [0, 0, 0], "spin": "left" }] } }),
            "vehicle.rotors.layout.rotors[0].spin",
        ),
    ] {
        let mut r = base.clone();
        for (k, v) in change.as_object().unwrap() {
            r[k] = v.clone();
        }
        let mut doc = minimal();
        doc["vehicle"] = json!({ "rotors": r });
        let found = problems(&doc);
        assert!(found.iter().any(|(p, _)| p == path), "{change}: {found:?}");
    }
}

/// `vehicle.preset`: each preset gives the core's airframe exactly; a field given replaces
/// the preset's (a section whole, `"rotors": null` removing them); a bad value keeps its
/// path; a file without a preset reads and hashes as before; the canonical text of a
/// preset file reads back to the same file.
#[test]
fn vehicle_presets_are_overridable_field_by_field() {
    use quadsim::scenario::{PresetFile, VehicleFile};
    let limits = ResourceLimits::default();
    let with_vehicle = |vehicle: Value| {
        let mut doc = minimal();
        doc["simulation"] = json!({ "duration_s": 0.2 });
        doc["vehicle"] = vehicle;
        parse(doc.to_string().as_bytes(), &limits).unwrap_or_else(|p| panic!("{p}"))
    };
    for p in PresetFile::ALL {
        let (file, scenario) = with_vehicle(json!({ "preset": p.name() }));
        let core = p.airframe().params();
        assert_eq!(scenario.vehicle().mass_kg, core.vehicle.mass_kg, "{p:?}");
        assert_eq!(
            scenario.vehicle().inertia_kg_m2,
            core.vehicle.inertia_kg_m2,
            "{p:?}"
        );
        assert_eq!(scenario.vehicle().drag, core.vehicle.drag, "{p:?}");
        assert_eq!(
            scenario.rotor_count(),
            core.rotors.as_ref().map_or(0, |r| r.params.rotors.len()),
            "{p:?}"
        );
        assert_eq!(file.vehicle.preset, Some(p));
        assert_eq!(
            parse_file(file.canonical_json().as_bytes()).unwrap(),
            file,
            "{p:?}"
        );
        // The file's fields are the preset's, the name aside.
        let mut named = VehicleFile::of_preset(p);
        named.preset = Some(p);
        assert_eq!(file.vehicle, named);
    }
    // Without a preset, the report's model as before: the same canonical text.
    let (plain, _) = parse(minimal().to_string().as_bytes(), &limits).unwrap();
    assert!(!plain.canonical_json().contains("preset"));
    assert_eq!(plain.vehicle, VehicleFile::of_preset(PresetFile::Report));

    let (heavier, s) = with_vehicle(json!({ "preset": "crazyflie2", "mass_kg": 0.032 }));
    assert_eq!(s.vehicle().mass_kg, 0.032);
    assert_eq!(s.vehicle().inertia_kg_m2[(0, 0)], 1.43e-5);
    assert_eq!(s.rotor_count(), 4);
    assert!(heavier.vehicle.rotors.unwrap().motor.is_some());
    let (ideal, s) = with_vehicle(json!({ "preset": "hummingbird", "rotors": null }));
    assert_eq!((s.rotor_count(), ideal.vehicle.rotors), (0, None));
    assert_eq!(s.vehicle().mass_kg, 0.5);
    let (_, s) = with_vehicle(json!({ "preset": "firefly", "drag": {} }));
    assert_eq!(s.rotor_count(), 6);

    let mut doc = minimal();
    for (vehicle, path) in [
        (json!({ "preset": "mavic" }), "vehicle.preset"),
        (
            json!({ "preset": "crazyflie2", "mass_kg": -1 }),
            "vehicle.mass_kg",
        ),
        (json!({ "preset": "firefly", "mass": 1 }), "vehicle.mass"),
        (
            json!({ "preset": "hummingbird", "rotors": { "speed_max_rad_s": 2000 } }),
            "vehicle.rotors",
        ),
        (json!({ "preset": 3 }), "vehicle.preset"),
        (json!([]), "vehicle"),
    ] {
        doc["vehicle"] = vehicle.clone();
        let found = problems(&doc);
        assert!(found.iter().any(|(p, _)| p == path), "{vehicle}: {found:?}");
    }
}

/// Waypoints: `poly7_waypoints` takes each leg's duration or its length over the mean
/// speed and each heading or the previous one; the field takes a list of points and a
/// switch radius; each bad value is reported at its path, and a file without waypoints
/// keeps its canonical text.
#[test]
fn waypoints_for_both_planners() {
    let limits = ResourceLimits::default();
    let mut doc = minimal();
    doc["simulation"] = json!({ "duration_s": 12 });
    doc["planner"] = json!({ "type": "poly7_waypoints", "mean_speed_m_s": 0.5, "waypoints": [
        { "position_m": [1, 0, -2], "yaw_rad": 1.0 }, { "position_m": [1, 2, -2], "duration_s": 3 },
        { "position_m": [0, 2, -2] } ] });
    let (file, scenario) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    assert_eq!(parse_file(file.canonical_json().as_bytes()).unwrap(), file);
    let mut samples = Vec::new();
    quadsim_core::run(&scenario, &mut |s: &quadsim_core::Sample| {
        samples.push(*s);
        std::ops::ControlFlow::Continue(())
    });
    // Legs of 1/0.5 = 2 s, 3 s and 1/0.5 = 2 s: at rest at each point at 2, 5 and 7 s.
    for (t, p, yaw) in [
        (2.0, [1.0, 0.0], 1.0),
        (5.0, [1.0, 2.0], 1.0),
        (7.0, [0.0, 2.0], 1.0),
    ] {
        let s = samples.iter().find(|s| (s.t_s - t).abs() < 1e-9).unwrap();
        assert!(
            (s.ref_position_m.x - p[0]).abs() < 1e-12 && (s.ref_position_m.y - p[1]).abs() < 1e-12,
            "{t}"
        );
        assert!(
            s.ref_velocity_m_s.norm() < 1e-12 && (s.ref_yaw_rad - yaw).abs() < 1e-12,
            "{t}"
        );
    }

    let mut apf = minimal();
    apf["planner"] = json!({ "type": "apf", "goal_m": [3, 0, -2], "waypoints": [[1, 1, -2]] });
    let (file, _) = parse(apf.to_string().as_bytes(), &limits).unwrap();
    assert_eq!(parse_file(file.canonical_json().as_bytes()).unwrap(), file);
    let mut plain = minimal();
    plain["planner"] = json!({ "type": "apf", "goal_m": [3, 0, -2] });
    let (file, _) = parse(plain.to_string().as_bytes(), &limits).unwrap();
    assert!(!file.canonical_json().contains("waypoints"));
    assert!(!file.canonical_json().contains("switch_radius_m"));

    for (planner, path) in [
        (
            json!({ "type": "poly7_waypoints", "waypoints": [{ "position_m": [1, 0, -2] }] }),
            "planner.waypoints[0].duration_s",
        ),
        (
            json!({ "type": "poly7_waypoints", "waypoints": [{ "position_m": [1, 0, 1e9], "duration_s": 1 }] }),
            "planner.waypoints[0].position_m[2]",
        ),
        (
            json!({ "type": "poly7_waypoints", "waypoints": [{ "position_m": [1, 0, -2], "duration_s": 0 }] }),
            "planner.waypoints[0].duration_s",
        ),
        (
            json!({ "type": "poly7_waypoints", "waypoints": [] }),
            "planner.waypoints",
        ),
        (
            json!({ "type": "poly7_waypoints", "mean_speed_m_s": -1, "waypoints": [{ "position_m": [1, 0, -2] }] }),
            "planner.mean_speed_m_s",
        ),
        (
            json!({ "type": "apf", "goal_m": [3, 0, -2], "waypoints": [[1, 1e9, -2]] }),
            "planner.waypoints[0][1]",
        ),
        (
            json!({ "type": "apf", "goal_m": [3, 0, -2], "waypoints": [[1, 1, -2]], "switch_radius_m": 0 }),
            "planner.switch_radius_m",
        ),
    ] {
        let mut doc = minimal();
        doc["planner"] = planner.clone();
        let found = problems(&doc);
        assert!(found.iter().any(|(p, _)| p == path), "{planner}: {found:?}");
    }
}

/// A comparison's controller entry is laid over its kind's gains: the scenario's own when
/// of that kind, else the defaults with the scenario's compensation; an entry changes only
/// what it names.
#[test]
fn a_controller_entry_changes_only_what_it_names() {
    use quadsim::scenario::ControllerFile;
    let mut doc = minimal();
    doc["estimator"] = json!({ "order": 2, "c0_1_s": 10 });
    doc["controller"] =
        json!({ "type": "hierarchical", "kp": 30, "kv": 5, "k_eta_p": 30, "k_eta_v": 7 });
    let (file, _) = parse(doc.to_string().as_bytes(), &ResourceLimits::default()).unwrap();
    let geometric = file
        .controller_overlaid(
            "geometric",
            &json!({ "type": "geometric", "compensate_estimate": true }),
        )
        .unwrap()
        .unwrap();
    let mut expected = ControllerFile::default_for("geometric").unwrap();
    if let ControllerFile::Geometric(g) = &mut expected {
        g.compensate_estimate = true;
    }
    assert_eq!(geometric, expected);
    let softer = file
        .controller_overlaid("hierarchical", &json!({ "type": "hierarchical", "kv": 4 }))
        .unwrap()
        .unwrap();
    let ControllerFile::Hierarchical(h) = softer else {
        panic!("{softer:?}")
    };
    assert_eq!((h.kp.0, h.kv.0), ([30.0; 3], [4.0; 3]));
    assert!(
        file.controller_overlaid("pid", &json!({ "type": "pid" }))
            .is_none()
    );
    let bad = file
        .controller_overlaid("geometric", &json!({ "type": "geometric", "kp": "stiff" }))
        .unwrap()
        .unwrap_err();
    let at = quadsim::scenario::structural(bad).problems.remove(0).path;
    assert_eq!(at, "kp");
}

/// `controller.model`: checked as the vehicle is, each problem at its own path; a rotor
/// coefficient needs rotors; a file with a model states it beside the plant in its
/// summary, and one without keeps the summary it always had; a comparison's controllers
/// share the scenario's model.
#[test]
fn a_controller_model_is_checked_at_its_paths_and_stated_in_the_summary() {
    let mut doc = minimal();
    doc["controller"] = json!({ "type": "geometric",
        "model": { "mass_kg": 0, "gravity_m_s2": 9.81, "thrust_coefficient_n_s2": 1e-5 } });
    let p = problems(&doc);
    let paths: Vec<&str> = p.iter().map(|(a, _)| a.as_str()).collect();
    assert_eq!(
        paths,
        [
            "controller.model.mass_kg",
            "controller.model.thrust_coefficient_n_s2"
        ],
        "{p:?}"
    );
    assert!(p[1].1.contains("needs vehicle.rotors"), "{p:?}");
    doc["controller"]["model"] = json!({ "mass_kg": 1.1, "masss_kg": 1 });
    assert_eq!(problems(&doc)[0].0, "controller.model.masss_kg");

    let limits = ResourceLimits::default();
    let summary_of = |doc: &Value| {
        let (file, scenario) = parse(doc.to_string().as_bytes(), &limits).unwrap();
        let meta = quadsim::runner::meta_for(&file, &scenario, file.canonical_json());
        let summary = quadsim_core::run(&scenario, &mut |_: &quadsim_core::Sample| {
            std::ops::ControlFlow::Continue(())
        });
        quadsim::output::summary_json(&meta, &summary)
    };
    let mut doc = minimal();
    doc["simulation"] = json!({ "duration_s": 0.1 });
    let plain = summary_of(&doc);
    assert!(plain.get("model").is_none(), "{plain}");
    doc["controller"] = json!({ "type": "hierarchical", "model": { "mass_kg": 1.0 } });
    let with = summary_of(&doc);
    assert_eq!(with["model"]["believed"]["mass_kg"], json!(1.0));
    assert_eq!(with["model"]["plant"]["mass_kg"], json!(1.2));
    assert_eq!(with["model"]["believed"]["gravity_m_s2"], json!(9.81));

    let (file, _) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    let geometric = file.controller_of_kind("geometric").unwrap();
    assert_eq!(geometric.model().unwrap().mass_kg, Some(1.0));
}

/// `controller.model.layout`: the rotor layout the allocation believes, in the vehicle's
/// own format; checked at its paths (it needs rotors, as many as the vehicle's, a positive
/// arm, finite hubs); stated beside the plant's hubs in the summary.
#[test]
fn a_believed_rotor_layout_is_checked_at_its_paths_and_stated_in_the_summary() {
    let mut doc = minimal();
    doc["controller"] = json!({ "type": "hierarchical",
        "model": { "layout": { "type": "x", "arm_length_m": 0.25 } } });
    let p = problems(&doc);
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].0, "controller.model.layout");
    assert!(p[0].1.contains("needs vehicle.rotors"), "{p:?}");

    doc["vehicle"] = json!({ "rotors": { "layout": { "type": "x", "arm_length_m": 0.2 },
        "thrust_coefficient_n_s2": 1e-5, "moment_coefficient_nm_s2": 1.6e-7, "speed_max_rad_s": 1500 } });
    doc["controller"]["model"]["layout"]["arm_length_m"] = json!(-0.25);
    assert_eq!(
        problems(&doc),
        [(
            "controller.model.layout.arm_length_m".to_string(),
            "must be > 0".to_string()
        )]
    );
    let hub = |x: f64, y: f64, spin: &str| json!({ "position_m": [x, y, 0], "spin": spin });
    doc["controller"]["model"]["layout"] = json!({ "type": "custom",
        "rotors": [hub(0.2, 0.2, "ccw"), hub(-0.2, -0.2, "ccw"), hub(0.2, -0.2, "cw")] });
    let p = problems(&doc);
    assert_eq!(p[0].0, "controller.model.layout", "{p:?}");
    assert!(
        p[0].1.contains("as many rotors as vehicle.rotors (4)"),
        "{p:?}"
    );
    doc["controller"]["model"]["layout"]["rotors"] = json!([
        hub(0.2, 0.2, "ccw"),
        hub(-0.2, -0.2, "ccw"),
        hub(0.2, -0.2, "cw"),
        hub(-0.2, 1e300, "cw")
    ]);
    assert_eq!(
        problems(&doc)[0].0,
        "controller.model.layout.rotors[3].position_m[1]"
    );

    doc["controller"]["model"]["layout"] = json!({ "type": "x", "arm_length_m": 0.25 });
    doc["simulation"] = json!({ "duration_s": 0.1 });
    let limits = ResourceLimits::default();
    let (file, scenario) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    let meta = quadsim::runner::meta_for(&file, &scenario, file.canonical_json());
    let summary = quadsim_core::run(&scenario, &mut |_: &quadsim_core::Sample| {
        std::ops::ControlFlow::Continue(())
    });
    let summary = quadsim::output::summary_json(&meta, &summary);
    let hubs = |who: &str| summary["model"][who]["rotors"]["hub_positions_m"][0].clone();
    let s = 0.25 / 2f64.sqrt();
    let p = 0.2 / 2f64.sqrt();
    for (who, want) in [("believed", s), ("plant", p)] {
        let h = hubs(who);
        assert!((h[0].as_f64().unwrap() - want).abs() < 1e-15, "{who}: {h}");
    }
    assert_eq!(
        summary["model"]["believed"]["rotors"]["thrust_coefficient_n_s2"],
        json!(1e-5)
    );
}

/// `sensors` and `state_estimator`: each problem at its own path (a filter without the
/// sensors it fuses at `state_estimator.type`, the complementary one without attitude
/// fixes, a latency that is not a whole number of
/// steps, a dropout probability of 1, a prediction faster than the IMU, an unknown kind
/// with the kinds it may be); a file with them runs with their columns, and one without
/// keeps the columns it always had.
#[test]
fn sensors_and_the_state_estimator_are_checked_at_their_paths_and_add_their_columns() {
    let mut doc = minimal();
    doc["state_estimator"] = json!({ "type": "eskf" });
    assert_eq!(
        problems(&doc),
        [(
            "state_estimator.type".to_string(),
            "needs sensors.imu and sensors.position (the sensors it fuses)".to_string()
        )]
    );
    doc["sensors"] = json!({ "imu": { "rate_hz": 500 },
                             "position": { "latency_s": 0.0105, "dropout_probability": 1 } });
    doc["state_estimator"] = json!({ "type": "eskf", "prediction_rate_hz": 1000 });
    let paths: Vec<String> = problems(&doc).into_iter().map(|(p, _)| p).collect();
    assert_eq!(
        paths,
        [
            "sensors.position.latency_s",
            "sensors.position.dropout_probability",
            "state_estimator.prediction_rate_hz"
        ]
    );
    doc["state_estimator"] = json!({ "type": "kalman" });
    let p = problems(&doc);
    assert_eq!(p[0].0, "state_estimator.type", "{p:?}");
    assert!(
        p[0].1.contains("truth") && p[0].1.contains("complementary"),
        "{p:?}"
    );
    // The complementary filter needs attitude fixes.
    doc["sensors"] = json!({ "imu": {}, "position": {} });
    doc["state_estimator"] = json!({ "type": "complementary" });
    let p = problems(&doc);
    assert_eq!(p.len(), 1, "{p:?}");
    assert_eq!(p[0].0, "state_estimator.type");
    assert!(p[0].1.contains("attitude_noise_rad"), "{p:?}");

    let limits = ResourceLimits::default();
    let mut doc = minimal();
    doc["simulation"] = json!({ "duration_s": 0.2 });
    let (_, plain) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    let plain = quadsim::output::ColumnSet::of(&plain);
    assert!(
        !plain
            .columns()
            .any(|c| c.name.starts_with("est_") || c.name.starts_with("gyro_"))
    );
    doc["sensors"] = json!({ "imu": {}, "position": {} });
    doc["state_estimator"] = json!({ "type": "eskf" });
    let (_, sensed) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    let names: Vec<&str> = quadsim::output::ColumnSet::of(&sensed)
        .columns()
        .map(|c| c.name)
        .collect();
    for name in [
        "gyro_x_rad_s",
        "accel_z_m_s2",
        "fix_x_m",
        "est_x_m",
        "est_err_att_z_rad",
        "est_3sigma_vx_m_s",
        "est_nees",
    ] {
        assert!(names.contains(&name), "{name} not in {names:?}");
    }
    assert_eq!(
        names.len(),
        plain.columns().count() + 6 + 3 + 24 + 10,
        "{names:?}"
    );
    // The complementary filter keeps no covariance: no bound columns.
    doc["sensors"]["position"]["attitude_noise_rad"] = json!(0.005);
    doc["state_estimator"] = json!({ "type": "complementary" });
    let (_, complementary) = parse(doc.to_string().as_bytes(), &limits).unwrap();
    let set = quadsim::output::ColumnSet::of(&complementary);
    assert!(set.columns().any(|c| c.name == "est_err_x_m"));
    assert!(
        !set.columns()
            .any(|c| c.name.starts_with("est_3sigma") || c.name == "est_nees")
    );
}

/// Messages say what a field accepts: an unknown preset lists the presets, and a positive
/// bound reads "> 0", never the smallest double it is stated with.
#[test]
fn messages_name_what_a_field_accepts() {
    let mut doc = minimal();
    doc["vehicle"] = json!({ "preset": "crazyfly" });
    let p = problems(&doc);
    assert_eq!(p[0].0, "vehicle.preset");
    assert!(
        p[0].1
            .contains("one of `report`, `crazyflie2`, `hummingbird`, `firefly`"),
        "{p:?}"
    );
    let mut doc = minimal();
    doc["wind"] = json!({ "turbulence": { "w20_m_s": 1e4 } });
    assert_eq!(
        problems(&doc),
        [(
            "wind.turbulence.w20_m_s".to_string(),
            "must be > 0 and at most 1e3 m/s".to_string()
        )]
    );
    doc["wind"] = json!({ "turbulence": { "w20_m_s": "fast" } });
    let p = problems(&doc);
    assert!(p[0].1.contains("> 0 and <= "), "{p:?}");
    assert!(!p[0].1.contains("e-308"), "{p:?}");
}

/// Validation in one answer: a file with one fault of each kind (structural, a value rule,
/// a rule between parts) gets all of them at once, not in three rounds; a broken section,
/// even a required one, stands in so the rest is still checked; and a rule between parts
/// is left out when a part it reads is broken (its verdict would be on the stand-in).
#[test]
fn a_file_with_one_fault_of_each_kind_gets_every_problem_in_one_answer() {
    let doc = json!({
        "vehicle": { "mass_kg": -1 },
        "initial": { "position_m": [0, 0, 0.01] },
        "planner": { "type": "poly7", "goal_m": [1, 1, -1], "arrival_time_s": 0 },
        "ground": true,
        "controller": { "type": "geometric", "kx": [1, 2, 3] },
        "simulation": { "dt_s": 0.01, "output_rate_hz": 1000 }
    });
    let p = problems(&doc);
    let paths: Vec<&str> = p.iter().map(|(a, _)| a.as_str()).collect();
    assert_eq!(
        paths,
        [
            "controller.kx",
            "vehicle.mass_kg",
            "planner.arrival_time_s",
            "simulation.output_rate_hz",
            "initial.position_m",
        ],
        "{p:#?}"
    );
    assert!(p[1].1.starts_with("must be between"), "{p:#?}");
    assert_eq!(p[3].1, "must be at most 1/dt");
    assert!(p[4].1.starts_with("starts inside the ground"), "{p:#?}");

    // A required section that does not read: its structural problem, and the rest
    // checked around a stand-in (the start, which reads no planner, still inside).
    let mut broken = doc.clone();
    broken["planner"] = json!({ "type": "rest_to_rest", "goal_m": [1, 1, -1] });
    let p = problems(&broken);
    let paths: Vec<&str> = p.iter().map(|(a, _)| a.as_str()).collect();
    assert_eq!(
        paths,
        [
            "controller.kx",
            "planner.type",
            "vehicle.mass_kg",
            "simulation.output_rate_hz",
            "initial.position_m",
        ],
        "{p:#?}"
    );
    let mut missing = doc.clone();
    missing.as_object_mut().unwrap().remove("initial");
    let p = problems(&missing);
    assert!(
        p.iter()
            .any(|(a, m)| a == "initial" && m.starts_with("missing field `initial`")),
        "{p:#?}"
    );
    assert!(!p.iter().any(|(a, _)| a.starts_with("initial.")), "{p:#?}");
    assert!(p.iter().any(|(a, _)| a == "planner.arrival_time_s"));

    // A rule between parts that reads a broken section is left out: an arrival shorter
    // than the default step would be refused, but the file's step is unreadable.
    let mut doc = minimal();
    doc["planner"]["arrival_time_s"] = json!(0.0005);
    let p = problems(&doc);
    assert_eq!(p.len(), 1, "{p:#?}");
    assert_eq!(p[0].0, "planner.arrival_time_s");
    doc["simulation"] = json!({ "dt_s": "fast" });
    let p = problems(&doc);
    let paths: Vec<&str> = p.iter().map(|(a, _)| a.as_str()).collect();
    assert_eq!(paths, ["simulation.dt_s"], "{p:#?}");
}
