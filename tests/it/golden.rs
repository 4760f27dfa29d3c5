//! Golden summaries: every file in `scenarios/` is run (once per test binary: the tests
//! below share the runs) and its outcome, events and metrics compared with
//! `tests/golden/<name>.json` under explicit tolerances; and a determinism digest of every
//! sample's bits compared with `tests/golden/digests.json` (rapier's snapshot test: any
//! change of any bit of any sample shows). Regenerate both after an intended change of the
//! numerics with
//!
//! ```sh
//! QUADSIM_BLESS=1 cargo test --test it golden
//! ```
//!
//! and review the diff: each changed number is a changed result. Tolerances: the runs are
//! deterministic, so on one machine they agree to the bit; the slack absorbs floating-point
//! differences between CPUs and compilers (FMA contraction, libm), and is far below any
//! physically meaningful change: relative 1e-6 with an absolute floor of 1e-9 in the metric's
//! unit, and 0.01 s for times that are read off discrete steps. The digest has no slack: it
//! holds on this platform (CI's), and a mismatch elsewhere with the summaries still
//! matching points at the platform's libm, not at the physics.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::OnceLock;

use quadsim::hash::content_hash;
use quadsim::output::summary_json;
use quadsim::runner::run_collect;
use quadsim::scenario::parse;
use quadsim_core::ResourceLimits;
use serde_json::{Value, json};

fn golden_of(summary: &Value) -> Value {
    let events: Vec<Value> = summary["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            let mut g = json!({ "kind": e["kind"], "t_s": e["t_s"] });
            if let Some(s) = e.get("singularity") {
                g["singularity"] = s.clone();
            }
            g
        })
        .collect();
    json!({
        "outcome": summary["outcome"],
        "end_time_s": summary["end_time_s"],
        "metrics": summary["metrics"],
        "events": events,
    })
}

fn tolerance(key: &str) -> (f64, f64) {
    if key.ends_with("time_s")
        || key.starts_with("settling_time")
        || key == "t_s"
        || key.ends_with("_s") && key.contains("saturation")
    {
        (0.0, 0.01)
    } else if key == "steps" || key == "singular_steps" {
        (0.0, 0.0)
    } else {
        (1e-6, 1e-9)
    }
}

fn compare(path: &str, key: &str, actual: &Value, expected: &Value, diffs: &mut Vec<String>) {
    match (actual, expected) {
        (Value::Number(a), Value::Number(e)) => {
            let (a, e) = (a.as_f64().unwrap(), e.as_f64().unwrap());
            let (rel, abs) = tolerance(key);
            if (a - e).abs() > abs + rel * e.abs() {
                diffs.push(format!(
                    "{path}: {a:e} (golden {e:e}, tolerance {abs:e} + {rel:e}·|golden|)"
                ));
            }
        }
        (Value::Object(a), Value::Object(e)) => {
            for k in a
                .keys()
                .chain(e.keys())
                .collect::<std::collections::BTreeSet<_>>()
            {
                compare(
                    &format!("{path}.{k}"),
                    k,
                    a.get(k).unwrap_or(&Value::Null),
                    e.get(k).unwrap_or(&Value::Null),
                    diffs,
                );
            }
        }
        (Value::Array(a), Value::Array(e)) if a.len() == e.len() => {
            for (i, (x, y)) in a.iter().zip(e).enumerate() {
                compare(&format!("{path}[{i}]"), key, x, y, diffs);
            }
        }
        (a, e) if a == e => {}
        (a, e) => diffs.push(format!("{path}: {a} (golden {e})")),
    }
}

/// A shipped scenario's run: its golden form and the digest of its samples.
struct Run {
    golden: Value,
    digest: String,
}

/// Runs a scenario file the way `quadsim run` does.
fn run_file(file: &Path) -> Run {
    let bytes = std::fs::read(file).unwrap();
    let (f, s) = parse(&bytes, &ResourceLimits::default())
        .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
    let r = run_collect(&f, &s, |_| std::ops::ControlFlow::Continue(()));
    // FNV-1a over every sample's bits, column after column, clearances included: the
    // columns every run has, then (a second hash) those of the groups a scenario uses, so
    // that a scenario's physics digest does not change when a group is added to it.
    let bits = |columns: &[Vec<f64>]| {
        let mut bytes = Vec::new();
        for column in columns {
            for x in column {
                bytes.extend_from_slice(&x.to_bits().to_le_bytes());
            }
        }
        bytes
    };
    let base = quadsim::output::COLUMNS.len();
    let mut bytes = bits(&r.trajectory.columns[..base]);
    for c in &r.trajectory.clearance {
        bytes.extend_from_slice(&c.map_or(u64::MAX, f64::to_bits).to_le_bytes());
    }
    let mut digest = format!("{}-{}", r.trajectory.clearance.len(), content_hash(&bytes));
    if r.trajectory.columns.len() > base {
        digest += &format!("+{}", content_hash(&bits(&r.trajectory.columns[base..])));
    }
    Run {
        golden: golden_of(&summary_json(&r.meta, &r.summary)),
        digest,
    }
}

/// Every shipped scenario, run once for all the tests of this file (they share a binary).
fn runs() -> &'static BTreeMap<String, Run> {
    static RUNS: OnceLock<BTreeMap<String, Run>> = OnceLock::new();
    RUNS.get_or_init(|| {
        let files = crate::support::scenario_files();
        assert!(files.len() >= 8, "the report's eight scenarios at least");
        // Independent and deterministic: one thread each (2 cores; the longest bounds it).
        std::thread::scope(|scope| {
            let handles: Vec<_> = files
                .iter()
                .map(|f| {
                    let name = f.file_stem().unwrap().to_string_lossy().to_string();
                    (name, scope.spawn(move || run_file(f)))
                })
                .collect();
            handles
                .into_iter()
                .map(|(name, h)| (name, h.join().unwrap()))
                .collect()
        })
    })
}

fn bless() -> bool {
    std::env::var_os("QUADSIM_BLESS").is_some()
}

#[test]
fn every_scenario_gives_its_committed_bits() {
    let path = crate::support::root().join("tests/golden/digests.json");
    let actual: BTreeMap<&str, &str> = runs()
        .iter()
        .map(|(n, r)| (n.as_str(), r.digest.as_str()))
        .collect();
    if bless() {
        std::fs::write(&path, serde_json::to_string_pretty(&actual).unwrap() + "\n").unwrap();
        return;
    }
    let text = std::fs::read_to_string(&path)
        .expect("tests/golden/digests.json; run QUADSIM_BLESS=1 cargo test --test it golden");
    let expected: BTreeMap<String, String> = serde_json::from_str(&text).unwrap();
    let expected: BTreeMap<&str, &str> = expected
        .iter()
        .map(|(n, d)| (n.as_str(), d.as_str()))
        .collect();
    assert_eq!(
        actual, expected,
        "a sample changed (rows-digest per scenario); if intended, bless and review the golden summaries"
    );
}

#[test]
fn every_scenario_matches_its_golden_summary() {
    let dir = crate::support::root().join("tests/golden");
    let mut failures = Vec::new();
    for (name, run) in runs() {
        let actual = &run.golden;
        let golden_path = dir.join(format!("{name}.json"));
        if bless() {
            std::fs::write(
                &golden_path,
                serde_json::to_string_pretty(actual).unwrap() + "\n",
            )
            .unwrap();
            continue;
        }
        let Ok(text) = std::fs::read_to_string(&golden_path) else {
            failures.push(format!(
                "{name}: no golden file; run QUADSIM_BLESS=1 cargo test --test it golden"
            ));
            continue;
        };
        let expected: Value = serde_json::from_str(&text).unwrap();
        let mut diffs = Vec::new();
        compare(name, "", actual, &expected, &mut diffs);
        failures.extend(diffs);
    }
    assert!(
        failures.is_empty(),
        "golden mismatches:\n{}",
        failures.join("\n")
    );
}

/// The report's results, read off the shipped files' runs (the core tests check the same
/// runs built in Rust; these guard the files themselves).
#[test]
fn the_shipped_report_scenarios_show_the_report_results() {
    let g = |n: &str| runs()[n].golden.clone();
    let r1 = g("report-1-hierarchical-low-gains");
    assert_eq!(r1["outcome"], "completed");
    assert!(r1["metrics"]["position_error_final_m"].as_f64().unwrap() < 1e-7);
    let (r2, r4) = (
        g("report-2-hierarchical-high-gains"),
        g("report-4-geometric"),
    );
    for r in [&r2, &r4] {
        assert!(r["metrics"]["position_error_max_m"].as_f64().unwrap() < 1e-6);
    }
    let r3 = g("report-3-hierarchical-attitude-damping");
    assert!(
        r3["metrics"]["attitude_error_max_rad"].as_f64().unwrap()
            <= r2["metrics"]["attitude_error_max_rad"].as_f64().unwrap() * 1.5
    );
    for n in [
        "report-5-apf-hierarchical",
        "report-6-apf-geometric",
        "report-8-local-minimum-escape",
    ] {
        let r = g(n);
        assert_eq!(r["outcome"], "goal_reached", "{n}");
        assert!(
            r["metrics"]["min_clearance_m"].as_f64().unwrap() > 0.3,
            "{n}"
        );
    }
    let r7 = g("report-7-local-minimum");
    assert_eq!(r7["outcome"], "stuck");
    assert_eq!(r7["events"][0]["kind"], "local_minimum");
}
