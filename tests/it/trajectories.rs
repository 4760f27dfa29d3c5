//! Trajectories that don't stop, through the file format, the CLI and the API:
//! `min_snap` through waypoints at speed (durations, refinement, bounds and time
//! scaling), `sampled` references inline or from a CSV/Parquet file, and every bad path
//! refused at its pointer before anything runs.

use std::ops::ControlFlow;
use std::sync::Arc;

use serde_json::{Value, json};

use quadsim::scenario::parse;
use quadsim_core::{ResourceLimits, Sample};

use crate::support::{Backend, problems, quadsim, quadsim_ok, scenario_json, scratch, test_app};

fn square(planner_type: &str) -> Value {
    let mut doc = scenario_json("waypoints-1-poly7-square");
    doc["planner"]["type"] = json!(planner_type);
    doc
}

fn samples_of(doc: &Value) -> Vec<Sample> {
    let (_, scenario) = parse(doc.to_string().as_bytes(), &ResourceLimits::default()).unwrap();
    let mut samples = Vec::new();
    quadsim_core::run(&scenario, &mut |s: &Sample| {
        samples.push(*s);
        ControlFlow::Continue(())
    });
    samples
}

fn summary_of(doc: &Value) -> Value {
    let (file, scenario) = parse(doc.to_string().as_bytes(), &ResourceLimits::default()).unwrap();
    let meta = quadsim::runner::meta_for(&file, &scenario, file.canonical_json());
    let (meta, summary) =
        quadsim::runner::run_summary(meta, &scenario, |_| ControlFlow::Continue(()));
    quadsim::output::summary_json(&meta, &summary)
}

#[test]
fn min_snap_passes_the_corners_at_speed_where_poly7_stops() {
    let stops = samples_of(&square("poly7_waypoints"));
    let flows = samples_of(&square("min_snap"));
    let at =
        |samples: &[Sample], t: f64| *samples.iter().find(|s| (s.t_s - t).abs() < 1e-9).unwrap();
    for t in [5.0, 10.0] {
        assert!(at(&stops, t).ref_velocity_m_s.norm() < 1e-12);
        assert!(at(&flows, t).ref_velocity_m_s.norm() > 0.5, "{t}");
        // Both at the corner at its time.
        assert!((at(&stops, t).ref_position_m - at(&flows, t).ref_position_m).norm() < 1e-9);
    }
    // At rest at the last corner, the heading turned as asked.
    let end = at(&flows, 15.0);
    assert!(end.ref_velocity_m_s.norm() < 1e-12);
    assert!((end.ref_yaw_rad - std::f64::consts::PI).abs() < 1e-12);
    // The file's canonical text round-trips and lists no default.
    let (file, _) = parse(
        square("min_snap").to_string().as_bytes(),
        &ResourceLimits::default(),
    )
    .unwrap();
    let canonical = file.canonical_json();
    assert!(!canonical.contains("refine_times") && !canonical.contains("time_scaling"));
    assert_eq!(
        quadsim::scenario::parse_file(canonical.as_bytes()).unwrap(),
        file
    );
}

#[test]
fn time_scaling_meets_the_bounds_and_without_it_the_summary_reports_the_peak() {
    let mut doc = square("min_snap");
    doc["planner"]["max_speed_m_s"] = json!(0.8);
    doc["planner"]["max_acceleration_m_s2"] = json!(0.5);
    doc["simulation"]["duration_s"] = json!(40);
    let unscaled = summary_of(&doc);
    let event = &unscaled["events"][0];
    assert_eq!(event["kind"], "reference_exceeds_bounds", "{unscaled}");
    assert_eq!(event["t_s"], 0.0);
    assert!(event["peak_speed_m_s"].as_f64().unwrap() > 0.8, "{event}");
    doc["planner"]["time_scaling"] = json!(true);
    let scaled = samples_of(&doc);
    let fastest = scaled
        .iter()
        .map(|s| s.ref_velocity_m_s.norm())
        .fold(0.0, f64::max);
    let hardest = scaled
        .iter()
        .map(|s| s.ref_acceleration_m_s2.norm())
        .fold(0.0, f64::max);
    assert!(fastest <= 0.8 * (1.0 + 1e-6) && fastest > 0.7, "{fastest}");
    assert!(hardest <= 0.5 * (1.0 + 1e-3), "{hardest}");
    assert!(
        !summary_of(&doc)
            .to_string()
            .contains("reference_exceeds_bounds")
    );
}

#[test]
fn refined_times_lower_the_snap_and_keep_the_end() {
    let mut doc = square("min_snap");
    doc["planner"]["waypoints"][0]["duration_s"] = json!(2);
    doc["planner"]["waypoints"][1]["duration_s"] = json!(8);
    // ∫‖p⁗‖² from the samples: the acceleration's second differences at 100 Hz.
    let snap = |doc: &Value| {
        let a: Vec<_> = samples_of(doc)
            .iter()
            .map(|s| s.ref_acceleration_m_s2)
            .collect();
        a.windows(3)
            .map(|w| ((w[2] - 2.0 * w[1] + w[0]) / 1e-4).norm_squared() * 0.01)
            .sum::<f64>()
    };
    let before = snap(&doc);
    doc["planner"]["refine_times"] = json!(true);
    let after = snap(&doc);
    assert!(after < 0.8 * before, "{before} → {after}");
    let end = samples_of(&doc)
        .into_iter()
        .find(|s| (s.t_s - 15.0).abs() < 1e-9)
        .unwrap();
    assert!((end.ref_position_m - quadsim_core::Vec3::new(0.0, 5.0, -5.0)).norm() < 1e-9);
}

#[test]
fn bad_trajectories_are_refused_at_their_pointers() {
    let sampled = |samples: Value| {
        let mut doc = square("sampled");
        doc["planner"] = json!({ "type": "sampled", "samples": samples });
        doc
    };
    let mut cases: Vec<(Value, &str, &str)> = Vec::new();
    let mut twice = square("min_snap");
    twice["planner"]["waypoints"][1]["position_m"] = json!([5, 0, -5]);
    cases.push((
        twice,
        "planner.waypoints[1].position_m",
        "must differ from the point before it",
    ));
    let mut zero = square("min_snap");
    zero["planner"]["waypoints"][2]["duration_s"] = json!(0);
    cases.push((zero, "planner.waypoints[2].duration_s", "must be > 0"));
    let mut many = square("min_snap");
    many["planner"]["waypoints"] = Value::Array(
        (0..1001)
            .map(|i| json!({ "position_m": [f64::from(i) * 0.1, 0, -5] }))
            .collect(),
    );
    cases.push((many, "planner.waypoints", "1000"));
    let mut underground = square("min_snap");
    underground["obstacles"] = json!([]);
    underground["ground"] = json!(true);
    underground["planner"]["waypoints"][1]["position_m"] = json!([5, 5, 0.5]);
    cases.push((
        underground,
        "planner.waypoints[1].position_m",
        "inside the ground",
    ));
    let mut goal_below = scenario_json("report-1-hierarchical-low-gains");
    goal_below["ground"] = json!(true);
    goal_below["planner"]["goal_m"] = json!([6, -4, 0.5]);
    cases.push((goal_below, "planner.goal_m", "inside the ground"));
    let mut in_cylinder = square("min_snap");
    in_cylinder["obstacles"] =
        json!([{ "type": "cylinder", "center_xy_m": [5, 5], "radius_m": 0.5, "height_m": 20 }]);
    cases.push((
        in_cylinder,
        "planner.waypoints[1].position_m",
        "inside obstacle 0",
    ));
    let mut pinned = square("min_snap");
    pinned["planner"]["waypoints"][0]["velocity_m_s"] = json!([3, 0, 0]);
    pinned["planner"]["max_speed_m_s"] = json!(2);
    pinned["planner"]["time_scaling"] = json!(true);
    cases.push((
        pinned,
        "planner.waypoints[0].velocity_m_s",
        "above the reference's bound (2)",
    ));
    let t4 = json!([0, 1, 2, 3]);
    let p4 = json!([[0, 0, -5], [1, 0, -5], [2, 0, -5], [3, 0, -5]]);
    cases.push((
        sampled(json!({ "t_s": [0, 1, 2], "position_m": [[0, 0, -5], [1, 0, -5], [2, 0, -5]] })),
        "planner.samples.t_s",
        "at least 4 samples",
    ));
    cases.push((
        sampled(json!({ "t_s": [0, 1, 1, 3], "position_m": p4 })),
        "planner.samples.t_s[2]",
        "later than the sample before it",
    ));
    cases.push((
        sampled(json!({ "t_s": [0, 1, 1.0001, 3], "position_m": p4 })),
        "planner.samples.t_s[2]",
        "at least one step",
    ));
    cases.push((
        sampled(json!({ "t_s": t4, "position_m": [[0, 0, -5]] })),
        "planner.samples.position_m",
        "one entry per sample time (4)",
    ));
    cases.push((
        sampled(json!({ "t_s": t4, "position_m": p4, "yaw_rad": [0, 1] })),
        "planner.samples.yaw_rad",
        "one entry per sample time (4)",
    ));
    cases.push((
        sampled(
            json!({ "t_s": t4, "position_m": [[0, 0, -5], [1, 0, 1e9], [2, 0, -5], [3, 0, -5]] }),
        ),
        "planner.samples.position_m[1][2]",
        "1e6",
    ));
    cases.push((
        sampled(json!({ "position_m": p4 })),
        "planner.samples.t_s",
        "missing",
    ));
    for (doc, path, message) in cases {
        let found = problems(&doc);
        assert!(
            found.iter().any(|(p, m)| p == path && m.contains(message)),
            "{path}: {message}: {found:?}"
        );
        // Never two problems at one path.
        let mut paths: Vec<&String> = found.iter().map(|(p, _)| p).collect();
        paths.dedup();
        assert_eq!(paths.len(), found.len(), "{found:?}");
    }
}

/// The service takes samples inline: a bad one is a 422 with its JSON pointer, a good
/// one runs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_refuses_bad_samples_with_their_pointer_and_runs_good_ones() {
    let app = test_app(Backend::Sqlite, "trajectories-api", 1, |_| {}, None).await;
    let mut doc = scenario_json("sampled-1-lissajous");
    doc["simulation"]["duration_s"] = json!(2);
    let mut bad = doc.clone();
    bad["planner"]["samples"]["t_s"][3] = json!(0.1);
    let r = app.post_json("/v1/jobs", &bad, &[]).await;
    assert_eq!(r.status, 422, "{}", String::from_utf8_lossy(&r.body));
    let pointers: Vec<String> = (r.json()["errors"].as_array().unwrap().iter())
        .map(|e| e["pointer"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(pointers, ["/planner/samples/t_s/3"]);
    let r = app
        .post_json("/v1/jobs", &doc, &[("prefer", "wait=20")])
        .await;
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.json()["state"], "succeeded");
}

/// `quadsim run --samples FILE` (CSV or Parquet) is the run of the same samples inline.
#[test]
fn the_cli_reads_samples_from_csv_and_parquet() {
    let dir = scratch("trajectories-cli");
    let mut doc = scenario_json("sampled-1-lissajous");
    doc["simulation"]["duration_s"] = json!(3);
    let inline = dir.join("inline.json");
    std::fs::write(&inline, doc.to_string()).unwrap();
    let s = &doc["planner"]["samples"];
    let (t, p) = (
        s["t_s"].as_array().unwrap(),
        s["position_m"].as_array().unwrap(),
    );
    let mut csv = String::from("t_s, x_m,y_m,z_m\n");
    for (t, p) in t.iter().zip(p) {
        csv.push_str(&format!("{t},{},{},{}\n", p[0], p[1], p[2]));
    }
    std::fs::write(dir.join("ref.csv"), csv).unwrap();
    let column = |f: &dyn Fn(&Value) -> f64, of: &[Value]| {
        Arc::new(arrow_array::Float64Array::from(
            of.iter().map(f).collect::<Vec<f64>>(),
        )) as arrow_array::ArrayRef
    };
    let batch = arrow_array::RecordBatch::try_from_iter([
        ("t_s", column(&|v| v.as_f64().unwrap(), t)),
        ("x_m", column(&|v| v[0].as_f64().unwrap(), p)),
        ("y_m", column(&|v| v[1].as_f64().unwrap(), p)),
        ("z_m", column(&|v| v[2].as_f64().unwrap(), p)),
    ])
    .unwrap();
    let file = std::fs::File::create(dir.join("ref.parquet")).unwrap();
    let mut writer = parquet::arrow::ArrowWriter::try_new(file, batch.schema(), None).unwrap();
    writer.write(&batch).unwrap();
    writer.close().unwrap();
    // The scenario file's own samples are replaced: give it a placeholder set.
    let mut placeholder = doc.clone();
    placeholder["planner"]["samples"] = json!({ "t_s": [0, 1, 2, 3], "position_m": [[0, 0, -5], [1, 0, -5], [2, 0, -5], [3, 0, -5]] });
    let with_file = dir.join("placeholder.json");
    std::fs::write(&with_file, placeholder.to_string()).unwrap();
    let run = |args: &[&std::ffi::OsStr]| {
        let mut v: Value = serde_json::from_slice(&quadsim_ok(args).stdout).unwrap();
        v.as_object_mut().unwrap().remove("scenario_hash");
        v
    };
    let want = run(&["run".as_ref(), inline.as_os_str()]);
    for reference in ["ref.csv", "ref.parquet"] {
        let path = dir.join(reference);
        let got = run(&[
            "run".as_ref(),
            with_file.as_os_str(),
            "--samples".as_ref(),
            path.as_os_str(),
        ]);
        assert_eq!(got, want, "{reference}");
    }
    // A bad cell names its line and column; another planner refuses the flag.
    std::fs::write(dir.join("bad.csv"), "t_s,x_m,y_m,z_m\n0,0,0,-5\n1,x,0,-5\n").unwrap();
    let out = quadsim([
        "run".as_ref(),
        with_file.as_os_str(),
        "--samples".as_ref(),
        dir.join("bad.csv").as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("line 3: `x_m` is not a number"));
    let square_file = dir.join("square.json");
    std::fs::write(&square_file, square("min_snap").to_string()).unwrap();
    let out = quadsim([
        "run".as_ref(),
        square_file.as_os_str(),
        "--samples".as_ref(),
        dir.join("ref.csv").as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("must be {\"type\": \"sampled\"}"));
}
