//! A study is checked before anything is queued: a drawn path that names no number of
//! the base (422 with the nearest names), a swept cell invalid whatever is drawn, an
//! invalid draw refused with its exact index (the default), queued as failed or skipped
//! as `on_invalid` says, a base that is no scenario at all; and `?dry_run=true`, which
//! answers what would be queued and queues nothing. The CLI's `quadsim batch` refuses and
//! skips the same children.

use serde_json::{Value, json};

use crate::studies::monte_carlo;
use crate::support::{Backend, TestApp, short_scenario, test_app};

/// The indices of `monte_carlo(n)`'s impossible masses (≤ 0), from the study's own
/// expansion.
fn impossible(body: &Value, n: usize) -> Vec<usize> {
    let study = quadsim::study::Study::parse(body, 1000).unwrap();
    (0..n)
        .filter(|&k| {
            study.child(k).unwrap().label["vehicle.mass_kg"]
                .as_f64()
                .unwrap()
                < 1e-5
        })
        .collect()
}

async fn app(name: &str) -> TestApp {
    // No workers: what is queued stays queued, so the store shows what submission did.
    test_app(Backend::Sqlite, name, 0, |_| {}, None).await
}

async fn jobs_stored(app: &TestApp) -> usize {
    let list = app.get("/v1/jobs?page_size=100").await.json();
    list["jobs"].as_array().unwrap().len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_drawn_path_must_name_a_number_of_the_base() {
    let app = app("checked-paths").await;
    let mut body = monte_carlo(8);
    body["draws"]["parameters"] =
        json!({ "vehicle.mas_kg": { "type": "uniform", "low": 1.0, "high": 2.0 } });
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 422);
    let p = r.json();
    assert_eq!(
        p["errors"][0]["pointer"], "/draws/parameters/vehicle.mas_kg",
        "{p}"
    );
    let detail = p["errors"][0]["detail"].as_str().unwrap();
    assert!(
        detail.contains("not a field") && detail.contains("nearest: `vehicle.mass_kg`"),
        "{detail}"
    );
    // A default the file leaves out is a field (the canonical form writes it out) …
    body["draws"]["parameters"] =
        json!({ "vehicle.gravity_m_s2": { "type": "uniform", "low": 9.7, "high": 9.9 } });
    assert_eq!(app.post_json("/v1/batches", &body, &[]).await.status, 202);
    // … and a string is not a number to draw, though a choice may replace it.
    body["draws"]["parameters"] =
        json!({ "controller.type": { "type": "uniform", "low": 0.0, "high": 1.0 } });
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 422);
    assert!(
        r.json()["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .contains("holds no number")
    );
    body["draws"]["parameters"] =
        json!({ "controller.type": { "type": "choice", "values": ["geometric", "hierarchical"] } });
    assert_eq!(app.post_json("/v1/batches", &body, &[]).await.status, 202);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_swept_cell_that_is_invalid_refuses_a_study_with_draws() {
    let app = app("checked-cells").await;
    let mut body = monte_carlo(8);
    body["draws"]["parameters"] =
        json!({ "initial.position_m": { "type": "uniform", "low": -0.5, "high": 0.5 } });
    body["sweep"] = json!({ "controller.kp": [16.0, -1.0] });
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 422, "{}", String::from_utf8_lossy(&r.body));
    let p = r.json();
    assert!(
        p["detail"]
            .as_str()
            .unwrap()
            .starts_with(r#"with {"controller.kp":-1.0}"#),
        "{p}"
    );
    assert_eq!(p["errors"][0]["pointer"], "/base/controller/kp/0", "{p}");
    assert_eq!(jobs_stored(&app).await, 0, "nothing is queued");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_base_that_is_no_scenario_refuses_a_study_with_draws() {
    // Found by schemathesis: a base with a number for the rotors' motor section was
    // accepted, and every draw failed alone.
    let app = app("checked-base").await;
    let mut body = monte_carlo(8);
    body["base"]["vehicle"]["rotors"] = json!({ "motor": 6.9e16 });
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 422, "{}", String::from_utf8_lossy(&r.body));
    let pointers: Vec<Value> = r.json()["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["pointer"].clone())
        .collect();
    assert!(
        pointers.contains(&json!("/base/vehicle/rotors/motor")),
        "{pointers:?}"
    );
    assert_eq!(jobs_stored(&app).await, 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_invalid_draw_is_refused_failed_or_skipped_as_on_invalid_says() {
    let app = app("checked-draws").await;
    let n = 24;
    let mut body = monte_carlo(n);
    let bad = impossible(&body, n);
    assert!(!bad.is_empty() && bad.len() < n, "{bad:?}");

    // The default: refused, with the first impossible draw's index, nothing queued.
    body.as_object_mut().unwrap().remove("on_invalid");
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 422);
    let p = r.json();
    let detail = p["detail"].as_str().unwrap();
    assert!(
        detail.starts_with(&format!("child {} (", bad[0])),
        "{detail}"
    );
    assert_eq!(p["errors"][0]["pointer"], "/base/vehicle/mass_kg", "{p}");
    assert_eq!(jobs_stored(&app).await, 0);

    // A dry run answers the same refusal, and with a policy, what would be queued.
    let dry = app.post_json("/v1/batches?dry_run=true", &body, &[]).await;
    assert_eq!(dry.status, 422);
    assert_eq!(dry.json()["detail"], p["detail"]);
    body["on_invalid"] = json!("skip");
    let dry = app.post_json("/v1/batches?dry_run=true", &body, &[]).await;
    assert_eq!(dry.status, 200, "{}", String::from_utf8_lossy(&dry.body));
    let d = dry.json();
    assert_eq!(d["dry_run"], true);
    assert_eq!(d["jobs"], n - bad.len());
    assert_eq!(d["skipped"], bad.len());
    assert_eq!(d["cells"], 1);
    assert_eq!(d["first_invalid"]["index"], bad[0]);
    assert_eq!(
        d["first_invalid"]["error"]["errors"][0]["pointer"],
        "/base/vehicle/mass_kg"
    );
    let shown = d["children"].as_array().unwrap();
    assert_eq!(shown.len(), 10.min(n - bad.len()));
    assert!(
        shown
            .iter()
            .all(|l| l["vehicle.mass_kg"].as_f64().unwrap() > 0.0)
    );
    assert_eq!(jobs_stored(&app).await, 0, "a dry run queues nothing");

    // Skipped: no job for an impossible draw; the others keep their indices.
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let b = r.json();
    assert_eq!(b["counts"]["skipped"], bad.len(), "{}", b["counts"]);
    assert_eq!(b["counts"]["queued"], n - bad.len());
    let draws: Vec<u64> = b["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .map(|j| j["label"]["draw"].as_u64().unwrap())
        .collect();
    let kept: Vec<u64> = (0..n as u64)
        .filter(|k| !bad.contains(&(*k as usize)))
        .collect();
    assert_eq!(draws, kept);

    // Failed: every draw queued, the impossible ones failed at once with their problem.
    body["on_invalid"] = json!("fail");
    let b = app.post_json("/v1/batches", &body, &[]).await.json();
    assert_eq!(b["counts"]["failed"], bad.len());
    assert!(b["counts"].get("skipped").is_none(), "{}", b["counts"]);
    let dry = app
        .post_json("/v1/batches?dry_run=true", &body, &[])
        .await
        .json();
    assert_eq!(
        (dry["jobs"].clone(), dry["failed"].clone()),
        (json!(n), json!(bad.len()))
    );

    // `on_invalid` belongs to draws; it is refused elsewhere, as an unknown policy is.
    body["on_invalid"] = json!("retry");
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.json()["errors"][0]["pointer"], "/on_invalid");
    let list = json!({ "scenarios": [short_scenario("a")], "on_invalid": "skip" });
    let r = app.post_json("/v1/batches", &list, &[]).await;
    assert_eq!(r.status, 422);
    assert_eq!(r.json()["errors"][0]["pointer"], "/on_invalid");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_study_whose_every_draw_is_skipped_is_refused() {
    let app = app("checked-all-skipped").await;
    let mut body = monte_carlo(4);
    body["on_invalid"] = json!("skip");
    body["draws"]["parameters"]["vehicle.mass_kg"] =
        json!({ "type": "uniform", "low": -2.0, "high": -1.0 });
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 422);
    assert!(
        r.json()["detail"]
            .as_str()
            .unwrap()
            .starts_with("every draw is invalid")
    );
}

#[test]
fn quadsim_batch_refuses_and_skips_the_draws_the_service_does() {
    let dir = crate::support::scratch("checked-cli");
    let n = 24;
    let mut body = monte_carlo(n);
    let bad = impossible(&body, n);
    body.as_object_mut().unwrap().remove("on_invalid");
    let doc = dir.join("study.json");
    let run = |body: &Value| {
        std::fs::write(&doc, body.to_string()).unwrap();
        std::process::Command::new(env!("CARGO_BIN_EXE_quadsim"))
            .arg("batch")
            .arg(&doc)
            .args(["--workers", "2", "--metrics"])
            .arg(dir.join("metrics.json"))
            .output()
            .unwrap()
    };
    let refused = run(&body);
    assert_eq!(refused.status.code(), Some(2));
    let err = String::from_utf8_lossy(&refused.stderr);
    assert!(err.contains(&format!("child {} (", bad[0])), "{err}");
    assert!(err.contains("vehicle.mass_kg"), "{err}");

    body["on_invalid"] = json!("skip");
    // A dry run says what would run, and runs nothing.
    std::fs::write(&doc, body.to_string()).unwrap();
    let dry = crate::support::quadsim_ok(["batch".as_ref(), doc.as_os_str(), "--dry-run".as_ref()]);
    let d: Value = serde_json::from_slice(&dry.stdout).unwrap();
    assert_eq!(d["jobs"], n - bad.len());
    assert_eq!(d["skipped"], bad.len());
    assert_eq!(d["first_invalid"]["index"], bad[0]);
    assert_eq!(d["first_invalid"]["problems"][0]["path"], "vehicle.mass_kg");
    let skipped = run(&body);
    assert!(
        skipped.status.success(),
        "{}",
        String::from_utf8_lossy(&skipped.stderr)
    );
    let m: Value =
        serde_json::from_slice(&std::fs::read(dir.join("metrics.json")).unwrap()).unwrap();
    assert_eq!(m["rows"], n - bad.len());
    let draws: Vec<usize> = m["columns"]["draw"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| d.as_f64().unwrap() as usize)
        .collect();
    assert!(draws.iter().all(|d| !bad.contains(d)), "{draws:?}");
}
