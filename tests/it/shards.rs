//! A study run in shards: four `quadsim batch --shard K/4` processes at once give the rows
//! the whole study gives, `quadsim batch merge` makes its summary from the parts bit for
//! bit, and bad shards or incomplete parts are refused.

use serde_json::{Value, json};

use crate::support::short_scenario;

fn quadsim(args: &[&std::ffi::OsStr]) -> std::process::Command {
    let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_quadsim"));
    c.args(args);
    c
}

#[test]
fn four_shards_give_the_rows_and_the_summary_of_the_whole_study() {
    let dir = crate::support::scratch("shards");
    let body = json!({
        "name": "sharded",
        "base": short_scenario("sharded"),
        "keep": "summary",
        "on_invalid": "fail",
        "sweep": { "controller.kp": [4.0, 16.0], "name": ["a", "b"] },
        "draws": { "count": 8, "seed": 9, "parameters": {
            "vehicle.mass_kg": { "type": "uniform", "low": -1.0, "high": 2.0 },
            "initial.position_m": { "type": "uniform", "low": -0.3, "high": 0.3 },
        } },
    });
    let doc = dir.join("study.json");
    std::fs::write(&doc, body.to_string()).unwrap();
    let path = |name: &str| dir.join(name).into_os_string();
    let ok = |out: std::process::Output| {
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    ok(quadsim(&[
        "batch".as_ref(),
        doc.as_os_str(),
        "--metrics".as_ref(),
        &path("whole.json"),
        "--summary".as_ref(),
        &path("whole-summary.json"),
    ])
    .output()
    .unwrap());
    // Four processes at once, as four pods of an Indexed Job would run.
    let running: Vec<std::process::Child> = (0..4)
        .map(|k| {
            quadsim(&[
                "batch".as_ref(),
                doc.as_os_str(),
                "--workers".as_ref(),
                "1".as_ref(),
                "--shard".as_ref(),
                format!("{k}/4").as_ref(),
                "--metrics".as_ref(),
                &path(&format!("part-{k}.parquet")),
            ])
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
        })
        .collect();
    for c in running {
        ok(c.wait_with_output().unwrap());
    }
    // The parts in a scrambled order: merge reads them by their shard.
    let parts: Vec<std::ffi::OsString> = [2, 0, 3, 1]
        .iter()
        .map(|k| path(&format!("part-{k}.parquet")))
        .collect();
    let mut args: Vec<&std::ffi::OsStr> = vec!["batch".as_ref(), "merge".as_ref()];
    args.extend(parts.iter().map(|p| p.as_os_str()));
    let (merged, merged_summary) = (path("merged.json"), path("merged-summary.json"));
    args.extend([
        "--metrics".as_ref(),
        merged.as_os_str(),
        "--summary".as_ref(),
        merged_summary.as_os_str(),
    ]);
    ok(quadsim(&args).output().unwrap());

    let read = |name: &str| -> Value {
        serde_json::from_slice(&std::fs::read(dir.join(name)).unwrap()).unwrap()
    };
    let (whole, merged) = (read("whole.json"), read("merged.json"));
    assert_eq!(whole["rows"], 32);
    let failed = whole["columns"]["state"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| *s == "failed")
        .count();
    assert!(failed > 0, "some drawn masses are impossible");
    assert_eq!(whole["column_order"], merged["column_order"]);
    assert_eq!(
        whole["columns"], merged["columns"],
        "the same rows, in the study's order"
    );
    let (a, b) = (read("whole-summary.json"), read("merged-summary.json"));
    assert_eq!(a["columns"], b["columns"], "the same summary, bit for bit");

    // Incomplete or mixed parts are refused, as are shards out of range.
    let two = quadsim(&[
        "batch".as_ref(),
        "merge".as_ref(),
        parts[0].as_os_str(),
        parts[1].as_os_str(),
    ])
    .output()
    .unwrap();
    assert_eq!(two.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&two.stderr).contains("every shard"),
        "{}",
        String::from_utf8_lossy(&two.stderr)
    );
    for bad in ["0/0", "5/4", "x"] {
        let out = quadsim(&[
            "batch".as_ref(),
            doc.as_os_str(),
            "--shard".as_ref(),
            bad.as_ref(),
        ])
        .output()
        .unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad}");
    }
}
