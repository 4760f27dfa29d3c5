//! The `quadsim` executable end to end: run prints the summary, `--output` writes JSON or
//! Parquet, compare prints a table, validate checks; a bad file names the JSON path and the
//! rule, exits 2 and writes nothing; stderr stays silent when it is not a terminal.

use std::process::{Command, Output};

use serde_json::Value;

fn quadsim(args: &[&str]) -> Output {
    crate::support::quadsim(args)
}

#[test]
fn run_prints_the_summary_as_one_json_object() {
    let out = quadsim(&["run", "scenarios/report-7-local-minimum.json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["scenario"], "report-7-local-minimum");
    assert_eq!(summary["outcome"], "stuck");
    for metric in [
        "position_error_max_m",
        "position_error_rms_m",
        "position_error_final_m",
        "velocity_error_max_m_s",
        "attitude_error_max_rad",
        "settling_time_1e3_s",
        "settling_time_1e5_s",
        "thrust_min_n",
        "thrust_max_n",
        "torque_max_nm",
        "control_effort",
        "saturation_time_s",
        "min_clearance_m",
        "path_length_m",
        "goal_reached_time_s",
        "steps",
    ] {
        assert!(
            summary["metrics"].get(metric).is_some(),
            "missing metric {metric}"
        );
    }
    assert_eq!(summary["events"][0]["kind"], "local_minimum");
    assert!(
        out.stderr.is_empty(),
        "no progress when stderr is not a terminal"
    );
}

#[test]
fn run_writes_json_or_parquet_by_extension() {
    let dir = crate::support::scratch("cli-output");
    let (json_path, parquet_path) = (dir.join("r.json"), dir.join("r.parquet"));
    for p in [&json_path, &parquet_path] {
        let out = quadsim(&[
            "run",
            "scenarios/report-2-hierarchical-high-gains.json",
            "--output",
            p.to_str().unwrap(),
        ]);
        assert!(out.status.success());
    }
    let doc: Value = serde_json::from_slice(&std::fs::read(&json_path).unwrap()).unwrap();
    assert_eq!(doc["columns"]["x_m"].as_array().unwrap().len(), 5001);
    let (cols, kv) =
        quadsim::output::read_parquet_columns(std::fs::read(&parquet_path).unwrap()).unwrap();
    assert_eq!(cols[0].1.len(), 5001);
    assert!(kv["quadsim.summary"].contains("report-2-hierarchical-high-gains"));
}

/// The three ways `run` can go (summary only: no sample kept; `--output`: streamed to
/// the file as the run goes; `--plots`: collected for the figures) print the same summary
/// and write the same bytes, and leave no temporary file behind.
#[test]
fn streamed_and_collected_runs_print_and_write_the_same() {
    let dir = crate::support::scratch("cli-streamed");
    let scenario = "scenarios/report-5-apf-hierarchical.json";
    let summary_only = quadsim(&["run", scenario]);
    assert!(summary_only.status.success());
    let mut written = Vec::new();
    for (tag, plots) in [("streamed", false), ("collected", true)] {
        for ext in ["json", "parquet"] {
            let path = dir.join(format!("{tag}.{ext}"));
            let mut args = vec!["run", scenario, "--output", path.to_str().unwrap()];
            let plot_dir = dir.join(format!("plots-{tag}-{ext}"));
            if plots {
                args.extend(["--plots", plot_dir.to_str().unwrap()]);
            }
            let out = quadsim(&args);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
            assert_eq!(out.stdout, summary_only.stdout, "{tag} {ext}: the summary");
            written.push(std::fs::read(&path).unwrap());
        }
    }
    assert!(
        written[0] == written[2],
        "JSON: streamed and collected differ"
    );
    assert!(
        written[1] == written[3],
        "Parquet: streamed and collected differ"
    );
    let leftovers: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn a_bad_file_names_the_path_and_rule_exits_2_and_writes_nothing() {
    let dir = crate::support::scratch("cli-bad");
    let bad = dir.join("bad.json");
    std::fs::write(&bad, r#"{"initial": {"position_m": [0, 0, -1]}, "planner": {"type": "poly7", "goal_m": [1, 1, -1]},
        "controller": {"type": "geometric", "kp": [1, 0, 1], "kv": 1, "kr": 1, "kw": 1}}"#).unwrap();
    let target = dir.join("never.parquet");
    let out = quadsim(&[
        "run",
        bad.to_str().unwrap(),
        "--output",
        target.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("controller.kp[1]: must be > 0"), "{err}");
    assert!(out.stdout.is_empty() && !target.exists());

    let out = quadsim(&["validate", bad.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let out = quadsim(&[
        "run",
        "scenarios/report-1-hierarchical-low-gains.json",
        "--output",
        dir.join("x.csv").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let out = quadsim(&["run", dir.join("missing.json").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn validate_accepts_every_shipped_scenario() {
    for f in crate::support::scenario_files() {
        let out = quadsim(&["validate", f.to_str().unwrap()]);
        assert!(
            out.status.success(),
            "{}: {}",
            f.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(String::from_utf8_lossy(&out.stdout).contains("valid"));
    }
}

#[test]
fn compare_prints_a_side_by_side_table_and_json() {
    let out = quadsim(&[
        "compare",
        "scenarios/report-5-apf-hierarchical.json",
        "--controllers",
        "hierarchical,geometric",
    ]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("hierarchical")
            && text.contains("geometric")
            && text.contains("position_error_rms_m")
    );
    assert!(text.contains('*'));
    let out = quadsim(&[
        "compare",
        "scenarios/report-5-apf-hierarchical.json",
        "--json",
    ]);
    let doc: Value = serde_json::from_slice(&out.stdout).unwrap();
    let rows = doc["table"]["rows"].as_array().unwrap();
    let rms = rows
        .iter()
        .find(|r| r["metric"] == "position_error_rms_m")
        .unwrap();
    assert_eq!(rms["best"], "geometric");
    assert_eq!(doc["summaries"][1]["controller"], "geometric");
    // The geometric run used the documented default gains (the file has hierarchical ones).
    assert_eq!(doc["summaries"][0]["outcome"], "goal_reached");
    let out = quadsim(&[
        "compare",
        "scenarios/report-5-apf-hierarchical.json",
        "--controllers",
        "hierarchical,pid",
    ]);
    assert_eq!(out.status.code(), Some(2));
    // An error of the argument, naming it and the kinds, not of the scenario file.
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("invalid value 'pid' for '--controllers"),
        "{err}"
    );
    assert!(err.contains("hierarchical, geometric, passivity"), "{err}");
    assert!(!err.contains("invalid scenario"), "{err}");
}

/// The README's first command: `quadsim demo` serves and shows a client session against
/// itself over the socket (submit, wait, summary, Parquet, report), then keeps serving.
#[test]
fn demo_serves_and_walks_through_a_client_session() {
    use std::io::{BufRead, BufReader};
    let dir = crate::support::scratch("cli-demo");
    let mut child = Command::new(env!("CARGO_BIN_EXE_quadsim"))
        .args(["demo", "--addr", "127.0.0.1:0", "--data-dir"])
        .arg(&dir)
        .current_dir(crate::support::root())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut text = String::new();
    for line in BufReader::new(child.stdout.take().unwrap()).lines() {
        let line = line.unwrap();
        text.push_str(&line);
        text.push('\n');
        if line.starts_with("The server keeps running") {
            break;
        }
    }
    // Still serving after the session.
    assert!(child.try_wait().unwrap().is_none(), "{text}");
    let _ = child.kill();
    let _ = child.wait();
    assert!(text.contains("succeeded, outcome completed"), "{text}");
    assert!(
        text.contains("\"scenario\": \"report-1-hierarchical-low-gains\""),
        "{text}"
    );
    assert!(text.contains("\"position_error_final_m\""), "{text}");
    assert!(
        text.contains("200 · ") && text.contains("bytes of Parquet"),
        "{text}"
    );
    assert!(text.contains("an HTML page of"), "{text}");
    let statuses: Vec<&str> = text
        .lines()
        .filter_map(|l| l.strip_prefix("  ")?.split_once(" · ").map(|(s, _)| s))
        .collect();
    assert_eq!(statuses, vec!["200"; 3], "{text}");
}

/// Completion scripts come from the command line's own definition: every subcommand and
/// a flag of `serve` are in them, for each shell (issue 13).
#[test]
fn completion_scripts_name_every_subcommand() {
    for shell in ["bash", "zsh", "fish"] {
        let o = quadsim(&["completions", shell]);
        assert!(
            o.status.success(),
            "{shell}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let script = String::from_utf8(o.stdout).unwrap();
        for word in [
            "run",
            "compare",
            "validate",
            "serve",
            "worker",
            "completions",
            "max-connections",
        ] {
            assert!(script.contains(word), "{shell} script lacks {word}");
        }
    }
    assert!(!quadsim(&["completions", "tcsh"]).status.success());
}
