//! Studies through the API: Monte Carlo draws (deterministic whatever the workers, drawn
//! values as metrics columns, an invalid draw failing alone), summary-only jobs whose
//! samples are simulated again byte for byte (and 410 after an engine change).

use serde_json::{Value, json};

use crate::support::{
    Backend, TestApp, chunked_study, on_both_stores, quadsim_ok, short_scenario, test_app,
};

/// A Monte Carlo study: the report's gains under a mass drawn from N(1.2, 0.9²) (some
/// draws ≤ 0, which no vehicle has) and a start drawn per axis.
pub(crate) fn monte_carlo(count: usize) -> Value {
    json!({
        "name": "mc",
        "base": short_scenario("mc"),
        "keep": "summary",
        // The impossible masses run as failed jobs (the default refuses the batch).
        "on_invalid": "fail",
        "draws": { "count": count, "seed": 11, "parameters": {
            "vehicle.mass_kg": { "type": "normal", "mean": 1.2, "std": 0.9 },
            "initial.position_m": { "type": "uniform", "low": -0.5, "high": 0.5 },
        } }
    })
}

/// The metrics table of a finished batch, as JSON columns.
async fn metrics(app: &TestApp, body: &Value) -> Value {
    let r = app.post_json("/v1/batches", body, &[]).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let location = r.header("location").unwrap().to_string();
    let b = app.wait(&location).await;
    assert!(b["state"] == "succeeded" || b["state"] == "failed", "{b}");
    app.get(&format!("{location}/metrics")).await.json()
}

async fn draws_are_the_same_on_any_number_of_workers_and_an_invalid_one_fails_alone(
    backend: Backend,
) {
    let n = 24;
    let body = monte_carlo(n);
    // What the draws must be: the study's own expansion, with no server.
    let study = quadsim::study::Study::parse(&body, 1000).unwrap();
    let masses: Vec<f64> = (0..n)
        .map(|k| {
            study.child(k).unwrap().label["vehicle.mass_kg"]
                .as_f64()
                .unwrap()
        })
        .collect();
    let impossible = masses.iter().filter(|m| **m < 1e-5).count();
    assert!(
        impossible >= 1 && impossible < n,
        "the seed must draw some impossible masses: {masses:?}"
    );

    let one = test_app(backend, "study-draws-1", 1, |_| {}, None).await;
    let two = test_app(backend, "study-draws-2", 2, |_| {}, None).await;
    let a = metrics(&one, &body).await;
    let b = metrics(&two, &body).await;
    assert_eq!(a["rows"], n);
    let column = |t: &Value, name: &str| t["columns"][name].clone();
    assert_eq!(column(&a, "vehicle.mass_kg"), json!(masses));
    for name in ["initial.position_m.0", "initial.position_m.2", "draw"] {
        assert!(column(&a, name).is_array(), "no column {name}: {a}");
    }
    // Everything but the job ids is the same whichever workers ran it, in whatever order.
    for name in a["column_order"].as_array().unwrap() {
        let name = name.as_str().unwrap();
        if name != "job_id" {
            assert_eq!(column(&a, name), column(&b, name), "{name}");
        }
    }
    let states = column(&a, "state");
    let failed: Vec<usize> = (0..n).filter(|i| states[*i] == "failed").collect();
    let expected: Vec<usize> = (0..n).filter(|i| masses[*i] < 1e-5).collect();
    assert_eq!(failed, expected, "exactly the impossible draws fail");
    assert!(
        column(&a, "position_error_max_m")[expected[0]].is_null(),
        "a failed draw has no metrics"
    );
    // Its problem says where, as a submitted job's would.
    let id = column(&a, "job_id")[expected[0]]
        .as_str()
        .unwrap()
        .to_string();
    let job = one.get(&format!("/v1/jobs/{id}")).await.json();
    assert_eq!(job["state"], "failed");
    assert_eq!(
        job["error"]["type"],
        "tag:quadsim,2026:problem/invalid-scenario"
    );
    assert_eq!(job["error"]["errors"][0]["pointer"], "/vehicle/mass_kg");
}

async fn a_summary_only_job_gives_the_bytes_a_stored_result_has(backend: Backend) {
    let app = test_app(backend, "study-replay", 2, |_| {}, None).await;
    let mut scenario = short_scenario("replayed");
    scenario["simulation"]["seed"] = json!(7);
    let run = |keep: &str| json!({ "keep": keep, "scenarios": [scenario.clone()] });
    // The same scenario as the one cell of a grid: that child keeps no scenario of its own,
    // and is rebuilt from its batch's document when it runs and when it is replayed.
    let designed =
        json!({ "keep": "summary", "base": scenario.clone(), "sweep": { "simulation.seed": [7] } });
    let mut ids = Vec::new();
    for body in [run("samples"), run("summary"), designed] {
        let r = app.post_json("/v1/batches", &body, &[]).await;
        let location = r.header("location").unwrap().to_string();
        let b = app.wait(&location).await;
        assert_eq!(b["state"], "succeeded", "{b}");
        ids.push(b["jobs"][0]["id"].as_str().unwrap().to_string());
    }
    let rebuilt = app.shared.store.get(&ids[2]).await.unwrap().unwrap();
    let listed = app.shared.store.get(&ids[1]).await.unwrap().unwrap();
    assert_eq!(rebuilt.spec, "", "a grid's child stores no scenario");
    assert_eq!(rebuilt.spec_hash, listed.spec_hash, "the same scenario");
    let get = |path: String| {
        let app = &app;
        async move { app.get(&path).await }
    };
    for suffix in [
        "result?format=parquet",
        "result",
        "plots/position_error.svg",
        "report",
    ] {
        let stored = get(format!("/v1/jobs/{}/{suffix}", ids[0])).await;
        assert_eq!(stored.status, 200, "{suffix}");
        for other in &ids[1..] {
            let replayed = get(format!("/v1/jobs/{other}/{suffix}")).await;
            assert_eq!(replayed.status, 200, "{suffix}");
            if suffix.starts_with("result") {
                assert_eq!(stored.body, replayed.body, "{suffix}: the same bytes");
                assert_eq!(stored.header("etag"), replayed.header("etag"), "{suffix}");
            } else {
                // Figures and reports name their job; the drawing is the same.
                let text = |r: &crate::support::Reply| {
                    let mut t = String::from_utf8(r.body.clone()).unwrap();
                    for id in &ids {
                        t = t.replace(id.as_str(), "ID");
                    }
                    t
                };
                assert_eq!(text(&stored), text(&replayed), "{suffix}");
            }
        }
    }
    // The summary-only job stored no samples: its summary says the same as the other's.
    let summary = |i: usize| {
        let app = &app;
        let id = ids[i].clone();
        async move { app.get(&format!("/v1/jobs/{id}")).await.json()["summary"]["metrics"].clone() }
    };
    assert_eq!(summary(0).await, summary(1).await);
    assert_eq!(summary(0).await, summary(2).await);
    if backend == Backend::Sqlite {
        // An engine upgrade since the run: the samples are not reproduced, but refused.
        let db = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
            .join("study-replay")
            .join("quadsim.sqlite3");
        let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display()))
            .await
            .unwrap();
        sqlx::query("UPDATE jobs SET summary = json_set(summary, '$.engine_version', '0.0.0-old') WHERE id = $1")
            .bind(&ids[1])
            .execute(&pool)
            .await
            .unwrap();
        let gone = get(format!("/v1/jobs/{}/result", ids[1])).await;
        assert_eq!(gone.status, 410, "{}", String::from_utf8_lossy(&gone.body));
        assert_eq!(
            gone.json()["type"],
            "tag:quadsim,2026:problem/engine-changed"
        );
        assert!(
            gone.json()["detail"]
                .as_str()
                .unwrap()
                .contains("0.0.0-old")
        );
        let still = get(format!("/v1/jobs/{}/result", ids[0])).await;
        assert_eq!(
            still.status, 200,
            "a stored result is served whatever the engine"
        );
    }
}

async fn the_summary_aggregates_each_grid_cell_and_is_readable_while_the_batch_runs(
    backend: Backend,
) {
    let mut body = monte_carlo(24);
    body["sweep"] = json!({ "controller.kv": [2.0, 8.0] });
    // Nothing runs yet: every job is counted unfinished, and the answer says to come back.
    let idle = test_app(backend, "study-summary-idle", 0, |_| {}, None).await;
    let r = idle.post_json("/v1/batches", &body, &[]).await;
    let location = r.header("location").unwrap().to_string();
    let early = idle.get(&format!("{location}/summary")).await;
    assert_eq!(early.status, 200);
    assert_eq!(early.header("retry-after"), Some("1"));
    let t = early.json();
    assert_eq!(t["columns"]["controller.kv"], json!([2.0, 8.0]));
    let expected_failed: f64 = t["columns"]["failed"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .sum();
    assert!(
        expected_failed >= 1.0,
        "impossible masses fail at once: {t}"
    );

    // The metrics table too, with the columns of the finished one (its schema comes from
    // the study, not from the rows there are), and no metrics for unfinished jobs.
    let early_metrics = idle.get(&format!("{location}/metrics")).await;
    assert_eq!(early_metrics.header("retry-after"), Some("1"));
    let early_metrics = early_metrics.json();
    let states = early_metrics["columns"]["state"].as_array().unwrap();
    assert_eq!(states.len(), 48);
    for (i, state) in states.iter().enumerate() {
        assert!(state == "queued" || state == "failed", "{state}");
        assert!(early_metrics["columns"]["position_error_max_m"][i].is_null());
    }
    let early_pq = idle
        .get(&format!("{location}/metrics?format=parquet"))
        .await;
    let early_pq = quadsim::output::read_parquet_columns(early_pq.body)
        .unwrap()
        .0;

    let app = test_app(backend, "study-summary", 2, |_| {}, None).await;
    let m = metrics(&app, &body).await;
    assert_eq!(early_metrics["column_order"], m["column_order"]);
    let r = app.post_json("/v1/batches", &body, &[]).await;
    let location = r.header("location").unwrap().to_string();
    app.wait(&location).await;
    let finished_pq = app.get(&format!("{location}/metrics?format=parquet")).await;
    let finished_pq = quadsim::output::read_parquet_columns(finished_pq.body)
        .unwrap()
        .0;
    let names = |c: &[(String, Vec<f64>)]| c.iter().map(|(n, _)| n.clone()).collect::<Vec<_>>();
    assert_eq!(names(&early_pq), names(&finished_pq));
    let summary = app.get(&format!("{location}/summary")).await;
    assert_eq!(summary.header("retry-after"), None);
    let t = summary.json();
    assert_eq!(t["rows"], 2);
    let col = |t: &Value, name: &str| t["columns"][name].as_array().unwrap().clone();
    for (cell, kv) in [2.0, 8.0].into_iter().enumerate() {
        // The same statistics, computed here from the metrics table.
        let mut xs: Vec<f64> = (0..48)
            .filter(|i| col(&m, "controller.kv")[*i] == kv)
            .filter(|i| col(&m, "outcome")[*i] == "completed")
            .map(|i| col(&m, "position_error_max_m")[i].as_f64().unwrap())
            .collect();
        xs.sort_by(f64::total_cmp);
        let n = xs.len() as f64;
        let mean = xs.iter().sum::<f64>() / n;
        let std = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        let at = |name: &str| col(&t, name)[cell].as_f64().unwrap();
        assert_eq!(at("jobs").to_bits(), 24f64.to_bits());
        assert_eq!(at("successes").to_bits(), n.to_bits());
        assert_eq!((at("ran") + at("failed")).to_bits(), 24f64.to_bits());
        assert!((at("position_error_max_m_mean") - mean).abs() <= 1e-12 * mean);
        assert!((at("position_error_max_m_std") - std).abs() <= 1e-9 * std);
        assert_eq!(at("position_error_max_m_min").to_bits(), xs[0].to_bits());
        assert_eq!(
            at("position_error_max_m_max").to_bits(),
            xs[xs.len() - 1].to_bits()
        );
        let (lo, hi) = quadsim::output::wilson_95(n as u64, at("ran") as u64).unwrap();
        assert_eq!(
            (at("success_rate_ci95_low"), at("success_rate_ci95_high")),
            (lo, hi)
        );
    }
    let pq = app.get(&format!("{location}/summary?format=parquet")).await;
    let (cols, _) = quadsim::output::read_parquet_columns(pq.body).unwrap();
    assert!(
        cols.iter()
            .any(|(n, v)| n == "position_error_max_m_p95" && v.len() == 2)
    );
}

/// `quadsim batch` runs the same study without a server: the same table, but for job ids.
async fn quadsim_batch_writes_the_table_the_service_serves(backend: Backend) {
    let mut body = monte_carlo(12);
    body["sweep"] = json!({ "controller.kv": [2.0, 8.0] });
    let app = test_app(backend, "study-cli", 2, |_| {}, None).await;
    let served = metrics(&app, &body).await;
    // One directory per backend: the two versions of this test run at once.
    let dir = crate::support::scratch(&format!("study-cli-files-{backend:?}"));
    let doc = dir.join("study.json");
    std::fs::write(&doc, body.to_string()).unwrap();
    let (m, sum) = (dir.join("metrics.json"), dir.join("summary.parquet"));
    let quadsim_batch = |args: &[&std::ffi::OsStr]| {
        let mut all: Vec<&std::ffi::OsStr> = vec!["batch".as_ref(), doc.as_os_str()];
        all.extend_from_slice(args);
        quadsim_ok(all)
    };
    let out = quadsim_batch(&[
        "--workers".as_ref(),
        "2".as_ref(),
        "--metrics".as_ref(),
        m.as_os_str(),
        "--summary".as_ref(),
        sum.as_os_str(),
    ]);
    assert!(out.stderr.is_empty(), "no progress bar off a terminal");
    let local: Value = serde_json::from_slice(&std::fs::read(&m).unwrap()).unwrap();
    assert_eq!(local["column_order"], served["column_order"]);
    for name in served["column_order"].as_array().unwrap() {
        let name = name.as_str().unwrap();
        if name == "job_id" {
            assert!(
                local["columns"][name]
                    .as_array()
                    .unwrap()
                    .iter()
                    .all(Value::is_null)
            );
        } else {
            assert_eq!(local["columns"][name], served["columns"][name], "{name}");
        }
    }
    let (cols, _) = quadsim::output::read_parquet_columns(std::fs::read(&sum).unwrap()).unwrap();
    assert!(
        cols.iter()
            .any(|(n, v)| n == "controller.kv" && v == &vec![2.0, 8.0])
    );
    // Keeping samples writes each job's result, the bytes a worker stores.
    let samples = dir.join("samples");
    quadsim_batch(&[
        "--keep".as_ref(),
        "samples".as_ref(),
        "--samples-dir".as_ref(),
        samples.as_os_str(),
    ]);
    let first_ok = (0..24)
        .find(|i| served["columns"]["state"][*i] == "succeeded")
        .unwrap();
    let bytes = std::fs::read(samples.join(format!("{first_ok:06}.parquet"))).unwrap();
    let (cols, _) = quadsim::output::read_parquet_columns(bytes).unwrap();
    assert!(cols.iter().any(|(n, v)| n == "t_s" && v.len() > 10));
}

/// The study's figures: lines by a second path, a heatmap, a histogram and a scatter,
/// each with the failed draws as markers; and the batch's report page.
async fn a_study_has_its_figures_and_report(backend: Backend) {
    let mut body = monte_carlo(24);
    body["sweep"] = json!({ "controller.kv": [2.0, 8.0], "controller.kp": [20.0, 60.0] });
    let app = test_app(backend, "study-figures", 2, |_| {}, None).await;
    let r = app.post_json("/v1/batches", &body, &[]).await;
    let location = r.header("location").unwrap().to_string();
    app.wait(&location).await;
    let batch = location.trim_start_matches("/v1/batches/").to_string();
    let m = app.get(&format!("{location}/metrics")).await.json();
    let states = m["columns"]["state"].as_array().unwrap().clone();
    let failed = states.iter().filter(|s| **s == "failed").count();
    // Only runs that ended well set a scale: the controller keeps the base's mass as its
    // model, so a plant drawn far from it may end `diverged` (a marker, not a point).
    let succeeded = m["columns"]["outcome"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|o| **o == "completed" || **o == "goal_reached")
        .count();
    assert!(failed > 0 && succeeded > 0);
    let svg = |query: &'static str| {
        let (app, batch) = (&app, batch.clone());
        async move {
            let r = app
                .get(&format!(
                    "/v1/batches/{batch}/plots/position_error_max_m.svg?{query}"
                ))
                .await;
            assert_eq!(
                r.status,
                200,
                "{query}: {}",
                String::from_utf8_lossy(&r.body)
            );
            String::from_utf8(r.body).unwrap()
        }
    };
    let count = |text: &str, needle: &str| text.matches(needle).count();
    let lines = svg("kind=lines&x=controller.kp&by=controller.kv").await;
    roxmltree::Document::parse(&lines).unwrap();
    assert_eq!(count(&lines, r#"class="series""#), 2, "one line per kv");
    assert!(lines.contains("controller.kv = 2"));
    assert_eq!(count(&lines, r#"class="point""#), succeeded);
    assert_eq!(
        count(&lines, r#"data-outcome="failed""#),
        failed,
        "failed draws are markers"
    );
    let heat = svg("kind=heatmap&x=controller.kp&by=controller.kv").await;
    roxmltree::Document::parse(&heat).unwrap();
    assert_eq!(count(&heat, r#"class="cell""#), 4);
    assert!(heat.contains(r#"class="colour-bar""#));
    // By cell of the 2 × 2 grid: four outlines, their counts summing to the successes.
    let hist = svg("kind=histogram").await;
    let doc = roxmltree::Document::parse(&hist).unwrap();
    let cells: Vec<usize> = doc
        .descendants()
        .filter(|n| n.attribute("class") == Some("bin-counts"))
        .map(|n| {
            n.attribute("data-counts")
                .unwrap()
                .split(' ')
                .map(|c| c.parse::<usize>().unwrap())
                .sum()
        })
        .collect();
    assert_eq!(cells.len(), 4, "one outline a cell");
    assert_eq!(
        cells.iter().sum::<usize>(),
        succeeded,
        "every successful run is counted"
    );
    assert_eq!(count(&hist, r#"class="series""#), 4);
    let boxes = svg("kind=box").await;
    roxmltree::Document::parse(&boxes).unwrap();
    let with_runs = cells.iter().filter(|n| **n > 0).count();
    assert_eq!(
        count(&boxes, r#"class="box""#),
        with_runs,
        "a box a cell that has runs"
    );
    let scatter = svg("kind=scatter&x=vehicle.mass_kg").await;
    assert_eq!(count(&scatter, r#"class="point""#), succeeded);
    assert_eq!(count(&scatter, r#"data-outcome="failed""#), failed);
    let bad = app
        .get(&format!(
            "/v1/batches/{batch}/plots/position_error_max_m.svg?kind=pie"
        ))
        .await;
    assert_eq!(bad.status, 400);
    let page = app.get(&format!("/v1/batches/{batch}/report")).await;
    assert_eq!(page.status, 200);
    assert_eq!(
        page.header("content-type"),
        Some("text/html; charset=utf-8")
    );
    let html = String::from_utf8(page.body).unwrap();
    assert_eq!(
        count(&html, "<svg"),
        5,
        "lines, heatmap, histogram, scatter, and a box a cell (draws fill the cells)"
    );
    assert!(html.contains("success_rate_ci95_low"));
}

/// A batch's view holds its counts whole and a page of its jobs: the pages, followed by
/// `links.next` (and the `Link` header), give every job once, in order; the counts and
/// progress come from the store's tally, not from the page.
async fn a_batchs_view_pages_its_jobs_and_counts_them_all(backend: Backend) {
    // No workers: every child stays queued, so the counts are known.
    let app = test_app(backend, "study-pages", 0, |_| {}, None).await;
    let r = app.post_json("/v1/batches", &monte_carlo(250), &[]).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let first = r.json();
    assert_eq!(
        first["jobs"].as_array().unwrap().len(),
        100,
        "the answer holds the first page"
    );
    let failed = first["counts"]["failed"].as_u64().unwrap();
    assert!(
        failed > 0,
        "some drawn masses are impossible: {}",
        first["counts"]
    );
    assert_eq!(first["counts"]["queued"].as_u64().unwrap() + failed, 250);
    assert_eq!(first["state"], "running", "born-failed children have ended");
    let id = first["id"].as_str().unwrap().to_string();
    let mut url = format!("/v1/batches/{id}?limit=64");
    let mut seen = Vec::new();
    let mut pages = 0;
    loop {
        let page = app.get(&url).await;
        assert_eq!(page.status, 200);
        let v = page.json();
        assert_eq!(v["counts"], first["counts"]);
        pages += 1;
        for j in v["jobs"].as_array().unwrap() {
            seen.push(j["id"].as_str().unwrap().to_string());
        }
        match v["links"]["next"].as_str() {
            Some(next) => {
                assert_eq!(
                    page.header("link"),
                    Some(format!("<{next}>; rel=\"next\"").as_str())
                );
                url = next.to_string();
            }
            None => {
                assert_eq!(page.header("link"), None);
                break;
            }
        }
    }
    assert_eq!(pages, 4, "64 + 64 + 64 + 58");
    let mut unique = seen.clone();
    unique.sort();
    unique.dedup();
    assert_eq!((seen.len(), unique.len()), (250, 250));
    let metrics = app.get(&format!("/v1/batches/{id}/metrics")).await.json();
    let ids: Vec<String> = metrics["columns"]["job_id"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(ids, seen, "in the batch's order");
    for bad in ["limit=0", "limit=1001", "after=x", "page=2"] {
        let r = app.get(&format!("/v1/batches/{id}?{bad}")).await;
        assert_eq!(r.status, 400, "{bad}");
    }
}

/// Submits a [`chunked_study`] of `count` children and polls it until at least `n` of
/// them are in `state` (within 60 s); the batch's location.
async fn chunked_study_until(app: &TestApp, count: usize, state: &str, n: u64) -> String {
    let r = app
        .post_json("/v1/batches", &chunked_study(count), &[])
        .await;
    assert_eq!(r.status, 202);
    let location = r.header("location").unwrap().to_string();
    let t0 = std::time::Instant::now();
    loop {
        let b = app.get(&location).await.json();
        if b["counts"][state].as_u64() >= Some(n) {
            return location;
        }
        assert!(
            t0.elapsed().as_secs() < 60,
            "not {n} {state} in 60 s: {}",
            b["counts"]
        );
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
}

/// Cancelling a batch while a worker holds a chunk of it: the queued children are
/// cancelled at once, the chunk's unstarted ones without running, and the batch ends
/// within a heartbeat or two; the claims took several jobs each.
async fn a_batch_is_cancelled_in_the_middle_of_a_chunk(backend: Backend) {
    let app = test_app(backend, "study-cancel-chunk", 1, |_| {}, None).await;
    let count = 2000;
    let location = chunked_study_until(&app, count, "running", 2).await;
    let asked = std::time::Instant::now();
    let r = app
        .post_json(&format!("{location}/cancel"), &json!({}), &[])
        .await;
    assert!(r.status == 200 || r.status == 202, "{}", r.status);
    let done = app.wait(&location).await;
    assert!(asked.elapsed().as_secs_f64() < 2.0, "{:?}", asked.elapsed());
    let counts = &done["counts"];
    let (ok, cancelled) = (
        counts["succeeded"].as_u64().unwrap(),
        counts["cancelled"].as_u64().unwrap(),
    );
    assert_eq!(ok + cancelled, count as u64, "{counts}");
    assert!(ok >= 1 && cancelled > 1000, "{counts}");
    let exposition = String::from_utf8(app.get("/metrics").await.body).unwrap();
    let counter = |name: &str| -> f64 {
        exposition
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{name} ")))
            .and_then(|v| v.parse().ok())
            .unwrap()
    };
    let per_claim =
        counter("quadsim_worker_claimed_jobs_total") / counter("quadsim_worker_claims_total");
    assert!(per_claim > 2.0, "jobs per claim: {per_claim}");
}

/// A worker writes the ends of every job it ran before it stops: a batch chunk's ends are
/// written while the next chunk runs, and the last one's when the worker returns, so a
/// drained worker leaves no child `running` (each would wait for a restart or its lease's
/// expiry to run again).
async fn a_stopped_worker_leaves_no_child_running(backend: Backend) {
    let mut app = test_app(backend, "study-stop", 2, |_| {}, None).await;
    // Enough that the batch is still running when the workers stop.
    let count = 10_000;
    let location = chunked_study_until(&app, count, "succeeded", 200).await;
    app.stop_workers().await;
    let counts = app.get(&location).await.json()["counts"].clone();
    assert_eq!(counts["running"], 0, "{counts}");
    let (ok, queued) = (
        counts["succeeded"].as_u64().unwrap(),
        counts["queued"].as_u64().unwrap(),
    );
    assert_eq!(ok + queued, count as u64, "{counts}");
    assert!(ok >= 200 && queued > 0, "{counts}");
}

/// A metrics table of several row groups streams whole, as Parquet and as JSON: the
/// writer blocks on the connection from the blocking pool, between pages of the store
/// (run inside the runtime's `block_on`, its first full row group panicked the render).
async fn a_metrics_table_of_many_row_groups_streams_whole(backend: Backend) {
    let n = 20_000;
    let mut body = monte_carlo(n);
    // Every draw is invalid: each child fails at submission, and nothing needs to run.
    body["draws"]["parameters"]["vehicle.mass_kg"] =
        json!({ "type": "uniform", "low": -2.0, "high": -1.0 });
    let app = test_app(backend, "study-many-rows", 0, |_| {}, None).await;
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let location = r.header("location").unwrap().to_string();
    assert_eq!(app.wait(&location).await["state"], "failed");
    let m = app.get(&format!("{location}/metrics")).await.json();
    assert_eq!(m["rows"], n);
    let states = m["columns"]["state"].as_array().unwrap();
    assert!(states.iter().all(|s| s == "failed"));
    assert_eq!(
        m["columns"]["draw"][n - 1],
        json!(n - 1),
        "an index is an integer"
    );
    let pq = app.get(&format!("{location}/metrics?format=parquet")).await;
    let (cols, _) = quadsim::output::read_parquet_columns(pq.body).unwrap();
    let draw = &cols.iter().find(|(name, _)| name == "draw").unwrap().1;
    assert_eq!(draw.len(), n);
    assert!(
        draw.iter()
            .enumerate()
            .all(|(i, d)| d.to_bits() == (i as f64).to_bits())
    );
}

/// The shipped robustness study (`studies/robustness-1-mass-inertia-sensors.json`: three
/// controllers believing the nominal vehicle, a plant drawn within ±20 % in mass and ±10 %
/// in inertia, an IMU and motion capture through the error-state filter) through
/// `POST /v1/batches`: its aggregates are its golden ones (numbers within 1e-9 relative;
/// `QUADSIM_BLESS=1` rewrites `tests/golden/studies/`), they move from the omniscient
/// study's (the same controllers on the true state of the nominal plant hold the
/// reference), and each run's final error is the hover offset its controller's law
/// predicts for its drawn mass (derived in `core/tests/physics/model.rs`), to the
/// estimate's noise. `quadsim batch` writes the same metrics table.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_shipped_robustness_study_keeps_its_golden_aggregates_and_moves_as_the_offsets_predict()
{
    let name = "robustness-1-mass-inertia-sensors";
    let file = crate::support::root().join(format!("studies/{name}.json"));
    let doc: Value = serde_json::from_slice(&std::fs::read(&file).unwrap()).unwrap();
    let app = test_app(Backend::Sqlite, "robustness", 2, |_| {}, None).await;
    let run = |body: Value| {
        let app = &app;
        async move {
            let r = app.post_json("/v1/batches", &body, &[]).await;
            assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
            let location = r.header("location").unwrap().to_string();
            let b = app.wait(&location).await;
            assert_eq!(b["state"], "succeeded", "{b}");
            (
                app.get(&format!("{location}/metrics")).await.json(),
                app.get(&format!("{location}/summary")).await.json(),
            )
        }
    };
    let (m, summary) = run(doc.clone()).await;

    let golden = crate::support::root().join(format!("tests/golden/studies/{name}.json"));
    if std::env::var_os("QUADSIM_BLESS").is_some() {
        std::fs::create_dir_all(golden.parent().unwrap()).unwrap();
        let text = serde_json::to_string_pretty(&summary["columns"]).unwrap();
        std::fs::write(&golden, text + "\n").unwrap();
    }
    let expected: Value = serde_json::from_slice(&std::fs::read(&golden).unwrap()).unwrap();
    for (column, want) in expected.as_object().unwrap() {
        let got = &summary["columns"][column];
        for (i, (w, g)) in want
            .as_array()
            .unwrap()
            .iter()
            .zip(got.as_array().unwrap())
            .enumerate()
        {
            match (w.as_f64(), g.as_f64()) {
                (Some(w), Some(g)) => assert!(
                    (w - g).abs() <= 1e-9 * w.abs().max(1e-12),
                    "{column}[{i}]: {g} against the golden {w}"
                ),
                _ => assert_eq!(w, g, "{column}[{i}]"),
            }
        }
    }

    // The omniscient study: the same controllers on the true state of the nominal plant.
    let mut omniscient = doc.clone();
    let base = omniscient["base"].as_object_mut().unwrap();
    base.remove("sensors");
    base.remove("state_estimator");
    omniscient.as_object_mut().unwrap().remove("draws");
    let (_, knowing) = run(omniscient).await;
    let col = |t: &Value, c: &str| -> Vec<f64> {
        t["columns"][c]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap_or(f64::NAN))
            .collect()
    };
    for (cell, (uncertain, exact)) in col(&summary, "position_error_final_m_mean")
        .into_iter()
        .zip(col(&knowing, "position_error_final_m_mean"))
        .enumerate()
    {
        assert!(
            exact < 1e-6,
            "cell {cell}: the omniscient hover holds ({exact} m)"
        );
        assert!(uncertain > 5e-3, "cell {cell}: {uncertain} m");
    }

    // Each run's final error against its controller's offset for its drawn mass:
    // e = g (m/m̂ − 1)/K_p (hierarchical, passivity: K_p = 60), e = (m − m̂) g/k_x
    // (geometric).
    let (g, nominal) = (9.81, 1.2);
    let k_x = quadsim_core::presets::report_geometric_gains().kp.x;
    let rows = m["columns"]["state"].as_array().unwrap().len();
    assert_eq!(rows, 120);
    for kind in ["hierarchical", "geometric", "passivity"] {
        let (mut predicted, mut got) = (Vec::new(), Vec::new());
        for i in 0..rows {
            // A swept object is its JSON text in the table.
            let swept = m["columns"]["controller"][i].as_str().unwrap();
            if serde_json::from_str::<Value>(swept).unwrap()["type"] != kind {
                continue;
            }
            assert_eq!(m["columns"]["outcome"][i], "completed");
            let mass = m["columns"]["vehicle.mass_kg"][i].as_f64().unwrap();
            predicted.push(match kind {
                "geometric" => (mass - nominal).abs() * g / k_x,
                _ => (g * (mass / nominal - 1.0) / 60.0).abs(),
            });
            got.push(m["columns"]["position_error_final_m"][i].as_f64().unwrap());
        }
        assert_eq!(predicted.len(), 40, "{kind}");
        let slope = predicted.iter().zip(&got).map(|(p, e)| p * e).sum::<f64>()
            / predicted.iter().map(|p| p * p).sum::<f64>();
        let off = predicted
            .iter()
            .zip(&got)
            .map(|(p, e)| (e - p).abs())
            .sum::<f64>()
            / predicted.len() as f64;
        assert!(
            (0.9..1.15).contains(&slope) && off < 6e-3,
            "{kind}: slope {slope}, mean |e − predicted| {off} m"
        );
    }

    // `quadsim batch` writes the same metrics table (but for job ids).
    let dir = crate::support::scratch("robustness-cli");
    let out_m = dir.join("metrics.json");
    quadsim_ok([
        "batch".as_ref(),
        file.as_os_str(),
        "--workers".as_ref(),
        "2".as_ref(),
        "--metrics".as_ref(),
        out_m.as_os_str(),
    ]);
    let local: Value = serde_json::from_slice(&std::fs::read(&out_m).unwrap()).unwrap();
    for name in m["column_order"].as_array().unwrap() {
        let name = name.as_str().unwrap();
        if name != "job_id" {
            assert_eq!(local["columns"][name], m["columns"][name], "{name}");
        }
    }
}

on_both_stores!(
    a_stopped_worker_leaves_no_child_running,
    a_metrics_table_of_many_row_groups_streams_whole,
    a_batch_is_cancelled_in_the_middle_of_a_chunk,
    a_batchs_view_pages_its_jobs_and_counts_them_all,
    a_study_has_its_figures_and_report,
    quadsim_batch_writes_the_table_the_service_serves,
    the_summary_aggregates_each_grid_cell_and_is_readable_while_the_batch_runs,
    draws_are_the_same_on_any_number_of_workers_and_an_invalid_one_fails_alone,
    a_summary_only_job_gives_the_bytes_a_stored_result_has,
);
