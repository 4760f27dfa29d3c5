//! The HTTP API through the router in-process (no socket): every endpoint's success and
//! error paths, problem+json everywhere, idempotency, backpressure, cancellation, owners.

use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::support::{
    Backend, long_scenario, on_both_stores, scenario_json, short_scenario, test_app,
};

#[track_caller]
fn assert_problem(r: &crate::support::Reply, status: u16, kind: &str) {
    assert_eq!(r.status, status, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.header("content-type"), Some("application/problem+json"));
    let p = r.json();
    assert_eq!(p["status"], status);
    assert_eq!(p["type"], format!("tag:quadsim,2026:problem/{kind}"));
    assert!(p["title"].is_string() && p["detail"].is_string());
    // Every problem names its occurrence: the path of the request it answers.
    assert!(
        p["instance"].as_str().is_some_and(|i| i.starts_with('/')),
        "{p}"
    );
}

async fn a_job_runs_and_its_result_comes_as_json_or_parquet(backend: Backend) {
    let app = test_app(backend, "api-run", 1, |_| {}, None).await;
    let r = app
        .post_json("/v1/jobs", &short_scenario("short"), &[])
        .await;
    assert_eq!(r.status, 202);
    let location = r.header("location").unwrap().to_string();
    assert!(location.starts_with("/v1/jobs/"));
    // A 1 s job may end before the answer is built (found in CI): then it says so, and
    // has no Retry-After.
    match r.json()["state"].as_str() {
        Some("queued" | "running") => assert_eq!(r.header("retry-after"), Some("1")),
        Some("succeeded") => assert_eq!(r.header("retry-after"), None),
        other => panic!("a new job in state {other:?}"),
    }
    let job = app.wait(&location).await;
    assert_eq!(job["state"], "succeeded");
    assert_eq!(job["outcome"], "completed");
    assert_eq!(job["progress"], 1.0);
    assert_eq!(job["attempts"], 1);
    assert!(
        job["summary"]["metrics"]["position_error_max_m"]
            .as_f64()
            .unwrap()
            < 1e-6
    );
    for key in ["created_at", "started_at", "finished_at"] {
        assert!(job[key].as_str().unwrap().ends_with('Z'), "{key}");
    }

    let json = app.get(&format!("{location}/result")).await;
    assert_eq!(json.status, 200);
    assert_eq!(json.header("content-type"), Some("application/json"));
    let doc = json.json();
    assert_eq!(doc["rows"], 101);
    assert_eq!(doc["units"]["thrust_n"], "N");
    assert_eq!(doc["meta"]["frame"], "NED");
    assert_eq!(doc["summary"], job["summary"]);
    let etag = json.header("etag").unwrap().to_string();
    let again = app
        .request(
            "GET",
            &format!("{location}/result"),
            &[("if-none-match", &etag)],
            None,
        )
        .await;
    assert_eq!(again.status, 304);

    let pq = app
        .request(
            "GET",
            &format!("{location}/result"),
            &[("accept", "application/vnd.apache.parquet")],
            None,
        )
        .await;
    assert_eq!(pq.status, 200);
    assert_eq!(
        pq.header("content-type"),
        Some("application/vnd.apache.parquet")
    );
    assert_eq!(&pq.body[..4], b"PAR1");
    assert_ne!(pq.header("etag"), Some(etag.as_str()));
    let (cols, kv) = quadsim::output::read_parquet_columns(pq.body.clone()).unwrap();
    assert_eq!(cols[0].1.len(), 101);
    assert_eq!(kv["quadsim.controller"], "hierarchical");
    let by_query = app.get(&format!("{location}/result?format=parquet")).await;
    assert_eq!(by_query.body, pq.body);
    // The document's Parquet operation: the same bytes, its own media type and ETag.
    let by_path = app.get(&format!("{location}/result.parquet")).await;
    assert_eq!(by_path.status, 200);
    assert_eq!(by_path.body, pq.body);
    assert_eq!(
        by_path.header("content-type"),
        Some("application/vnd.apache.parquet")
    );
    assert_eq!(by_path.header("etag"), pq.header("etag"));
    assert_problem(
        &app.request(
            "GET",
            &format!("{location}/result"),
            &[("accept", "text/csv")],
            None,
        )
        .await,
        406,
        "not-acceptable",
    );
    assert_problem(
        &app.get(&format!("{location}/result?format=csv")).await,
        400,
        "bad-request",
    );
}

async fn prefer_wait_answers_with_the_finished_job(backend: Backend) {
    let app = test_app(backend, "api-prefer", 1, |_| {}, None).await;
    let r = app
        .post_json(
            "/v1/jobs",
            &short_scenario("short"),
            &[("prefer", "wait=20")],
        )
        .await;
    assert_eq!(r.status, 200);
    assert_eq!(r.header("preference-applied"), Some("wait=20"));
    assert_eq!(r.json()["state"], "succeeded");
}

async fn bad_requests_are_problems_never_500s(backend: Backend) {
    let app = test_app(backend, "api-errors", 0, |c| c.max_body_bytes = 4096, None).await;
    let ok = serde_json::to_vec(&short_scenario("s")).unwrap();
    assert_problem(
        &app.request(
            "POST",
            "/v1/jobs",
            &[("content-type", "text/plain")],
            Some(ok.clone()),
        )
        .await,
        415,
        "unsupported-media-type",
    );
    assert_problem(
        &app.request("POST", "/v1/jobs", &[], Some(ok.clone())).await,
        415,
        "unsupported-media-type",
    );
    assert_problem(
        &app.request(
            "POST",
            "/v1/jobs",
            &[("content-type", "application/json")],
            Some(b"{nope".to_vec()),
        )
        .await,
        400,
        "invalid-json",
    );
    let big = json!({ "name": "x".repeat(10_000) });
    assert_problem(
        &app.post_json("/v1/jobs", &big, &[]).await,
        413,
        "payload-too-large",
    );
    let mut bad = short_scenario("bad");
    bad["controller"]["kp"] = json!([1, 0, 1]);
    bad["simulation"]["dt_s"] = json!(5);
    let r = app.post_json("/v1/jobs", &bad, &[]).await;
    assert_problem(&r, 422, "invalid-scenario");
    let pointers: Vec<String> = r.json()["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["pointer"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(pointers, ["/controller/kp/1", "/simulation/dt_s"]);
    let mut unknown = short_scenario("u");
    unknown["planner"]["speed"] = json!(1);
    assert_eq!(
        app.post_json("/v1/jobs", &unknown, &[]).await.json()["errors"][0]["pointer"],
        "/planner/speed"
    );
    assert_problem(&app.get("/v1/jobs/nope").await, 404, "not-found");
    assert_problem(&app.get("/v1/jobs/nope/result").await, 404, "not-found");
    assert_problem(&app.get("/v2/anything").await, 404, "not-found");
    assert_problem(
        &app.request("PUT", "/v1/jobs", &[], None).await,
        405,
        "method-not-allowed",
    );
    assert_problem(&app.get("/v1/jobs?state=done").await, 400, "bad-request");
    assert_problem(&app.get("/v1/jobs?page_size=-1").await, 400, "bad-request");
    assert_problem(&app.get("/v1/jobs?page_token=zz").await, 400, "bad-request");
    assert_problem(
        &app.request(
            "POST",
            "/v1/jobs",
            &[
                ("content-type", "application/json"),
                ("idempotency-key", ""),
            ],
            Some(ok),
        )
        .await,
        400,
        "bad-request",
    );
}

async fn idempotency_keys_replay_or_refuse(backend: Backend) {
    let app = test_app(backend, "api-idem", 0, |_| {}, None).await;
    let body = short_scenario("idem");
    let a = app
        .post_json("/v1/jobs", &body, &[("idempotency-key", "k1")])
        .await;
    let b = app
        .post_json("/v1/jobs", &body, &[("idempotency-key", "\"k1\"")])
        .await;
    assert_eq!(a.status, 202);
    assert_eq!(b.status, 202);
    assert_eq!(a.json()["id"], b.json()["id"]);
    assert_eq!(b.header("idempotent-replayed"), Some("true"));
    // The documented maxLength is the header's (schemathesis sent 254 characters in quotes).
    let long = format!("\"{}\"", "k".repeat(254));
    let r = app
        .post_json("/v1/jobs", &body, &[("idempotency-key", long.as_str())])
        .await;
    assert_eq!(r.status, 400, "{}", long.len());
    let mut other = body.clone();
    other["name"] = json!("different");
    assert_problem(
        &app.post_json("/v1/jobs", &other, &[("idempotency-key", "k1")])
            .await,
        422,
        "idempotency-key-reused",
    );
    // A batch replay is answered from the key, before its study is expanded; the same key
    // with another study is refused.
    let study = json!({ "base": short_scenario("idem"), "sweep": { "controller.kv": [2, 8] } });
    let app_ref = &app;
    let keyed = |b: Value| async move {
        app_ref
            .post_json("/v1/batches", &b, &[("idempotency-key", "batch-k")])
            .await
    };
    let first = keyed(study.clone()).await;
    assert_eq!(first.status, 202);
    let again = keyed(study.clone()).await;
    assert_eq!(again.status, 202);
    assert_eq!(first.json()["id"], again.json()["id"]);
    assert_eq!(again.header("idempotent-replayed"), Some("true"));
    let mut other = study.clone();
    other["sweep"]["controller.kv"] = json!([3]);
    assert_problem(&keyed(other).await, 422, "idempotency-key-reused");
    // Without a key the same body is a new job.
    assert_ne!(
        app.post_json("/v1/jobs", &body, &[]).await.json()["id"],
        a.json()["id"]
    );
}

async fn a_full_queue_answers_503_with_retry_after(backend: Backend) {
    let app = test_app(backend, "api-full", 0, |c| c.max_queued_jobs = 2, None).await;
    for _ in 0..2 {
        assert_eq!(
            app.post_json("/v1/jobs", &short_scenario("q"), &[])
                .await
                .status,
            202
        );
    }
    let r = app.post_json("/v1/jobs", &short_scenario("q"), &[]).await;
    assert_problem(&r, 503, "queue-full");
    assert!(r.header("retry-after").is_some());
    // A batch that would overflow is refused whole.
    let b = app
        .post_json(
            "/v1/batches",
            &json!({ "scenarios": [short_scenario("a"), short_scenario("b")] }),
            &[],
        )
        .await;
    assert_problem(&b, 503, "queue-full");
}

async fn cancel_stops_a_running_job_promptly_and_is_idempotent(backend: Backend) {
    let app = test_app(backend, "api-cancel", 1, |_| {}, None).await;
    let id = app
        .post_json("/v1/jobs", &long_scenario("long"), &[])
        .await
        .json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let path = format!("/v1/jobs/{id}");
    let started = Instant::now();
    loop {
        let v = app.get(&path).await.json();
        if v["state"] == "running" && v["progress"].as_f64().unwrap() > 0.0 {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(20), "never started");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let asked = Instant::now();
    let r = app
        .post_json(&format!("{path}/cancel"), &json!({}), &[])
        .await;
    assert!(r.status == 202 || r.status == 200);
    let done = app.wait(&path).await;
    let latency = asked.elapsed();
    assert_eq!(done["state"], "cancelled");
    assert!(latency < Duration::from_secs(2), "cancel took {latency:?}");
    assert_eq!(
        app.post_json(&format!("{path}/cancel"), &json!({}), &[])
            .await
            .status,
        200
    );
    assert_eq!(app.get(&format!("{path}/result")).await.status, 409);
    // A queued job is cancelled at once.
    let app0 = test_app(backend, "api-cancel-queued", 0, |_| {}, None).await;
    let id = app0
        .post_json("/v1/jobs", &short_scenario("q"), &[])
        .await
        .json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let r = app0
        .post_json(&format!("/v1/jobs/{id}/cancel"), &json!({}), &[])
        .await;
    assert_eq!(
        (r.status, r.json()["state"].clone()),
        (200, json!("cancelled"))
    );
}

async fn results_before_the_end_are_409_and_deletion_needs_a_finished_job(backend: Backend) {
    let app = test_app(backend, "api-delete", 0, |_| {}, None).await;
    let id = app
        .post_json("/v1/jobs", &short_scenario("d"), &[])
        .await
        .json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let r = app.get(&format!("/v1/jobs/{id}/result")).await;
    assert_problem(&r, 409, "result-not-ready");
    assert_eq!(r.header("retry-after"), Some("1"));
    assert_problem(
        &app.request("DELETE", &format!("/v1/jobs/{id}"), &[], None)
            .await,
        409,
        "conflict-state",
    );
    app.post_json(&format!("/v1/jobs/{id}/cancel"), &json!({}), &[])
        .await;
    assert_eq!(
        app.request("DELETE", &format!("/v1/jobs/{id}"), &[], None)
            .await
            .status,
        204
    );
    assert_eq!(app.get(&format!("/v1/jobs/{id}")).await.status, 404);
}

async fn listing_is_newest_first_with_cursor_pages(backend: Backend) {
    let app = test_app(backend, "api-list", 0, |_| {}, None).await;
    let mut ids = Vec::new();
    for i in 0..5 {
        ids.push(
            app.post_json("/v1/jobs", &short_scenario(&format!("j{i}")), &[])
                .await
                .json()["id"]
                .as_str()
                .unwrap()
                .to_string(),
        );
    }
    ids.reverse();
    let mut seen = Vec::new();
    let mut token = String::new();
    loop {
        let r = app
            .get(&format!("/v1/jobs?page_size=2&page_token={token}"))
            .await;
        let v = r.json();
        seen.extend(
            v["jobs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|j| j["id"].as_str().unwrap().to_string()),
        );
        token = v["next_page_token"].as_str().unwrap().to_string();
        if token.is_empty() {
            assert!(r.header("link").is_none());
            break;
        }
        assert!(r.header("link").unwrap().contains("rel=\"next\""));
    }
    assert_eq!(seen, ids);
    assert_eq!(
        app.get("/v1/jobs?state=queued").await.json()["jobs"]
            .as_array()
            .unwrap()
            .len(),
        5
    );
    assert_eq!(
        app.get("/v1/jobs?state=succeeded").await.json()["jobs"]
            .as_array()
            .unwrap()
            .len(),
        0
    );
    // Following `Link: rel="next"` as a generic paginator does (requests' `r.links`) keeps
    // the filters. Regression: the link dropped `state=` and page 2 was a 400 (issue 13).
    let mut next = Some("/v1/jobs?state=queued&kind=run&page_size=2".to_string());
    let mut followed = Vec::new();
    while let Some(uri) = next.take() {
        let r = app.get(&uri).await;
        assert_eq!(r.status, 200, "{uri}: {}", String::from_utf8_lossy(&r.body));
        followed.extend(
            r.json()["jobs"]
                .as_array()
                .unwrap()
                .iter()
                .map(|j| j["id"].as_str().unwrap().to_string()),
        );
        next = r.header("link").map(|l| {
            let target = l.trim_start_matches('<').split('>').next().unwrap();
            assert!(
                target.contains("state=queued") && target.contains("kind=run"),
                "{l}"
            );
            target.to_string()
        });
    }
    assert_eq!(followed, ids);
    let first = app.get("/v1/jobs?page_size=2").await.json()["next_page_token"]
        .as_str()
        .unwrap()
        .to_string();
    assert_eq!(
        app.get(&format!(
            "/v1/jobs?page_size=2&state=queued&page_token={first}"
        ))
        .await
        .status,
        400
    );
}

async fn comparisons_run_each_controller_and_tabulate_them(backend: Backend) {
    let app = test_app(backend, "api-compare", 2, |_| {}, None).await;
    let mut sc = scenario_json("report-5-apf-hierarchical");
    sc["simulation"]["duration_s"] = json!(35.0);
    let r = app
        .post_json("/v1/comparisons", &json!({ "scenario": sc }), &[])
        .await;
    assert_eq!(r.status, 202);
    let location = r.header("location").unwrap().to_string();
    assert!(location.starts_with("/v1/comparisons/"));
    let c = app.wait(&location).await;
    assert_eq!(c["state"], "succeeded");
    assert_eq!(c["controllers"], json!(["hierarchical", "geometric"]));
    let rows = c["table"]["rows"].as_array().unwrap();
    let rms = rows
        .iter()
        .find(|r| r["metric"] == "position_error_rms_m")
        .unwrap();
    assert_eq!(rms["best"], "geometric");
    assert!(
        rms["values"]["hierarchical"].as_f64().unwrap()
            > rms["values"]["geometric"].as_f64().unwrap()
    );
    let result = app.get(&format!("{location}/result")).await.json();
    assert_eq!(result["rows"], 7002);
    assert_eq!(result["column_order"][0], "controller");
    let pq = app.get(&format!("{location}/result.parquet")).await;
    let labels = quadsim::output::read_text_column(pq.body, "controller").unwrap();
    assert_eq!(
        labels
            .iter()
            .filter(|l| l.as_deref() == Some("geometric"))
            .count(),
        3501
    );
    // Explicit gains, and validation of the controller list.
    let custom = json!({ "scenario": short_scenario("c"), "controllers": [
        { "type": "hierarchical" }, { "type": "hierarchical", "kp": 10, "kv": 4, "k_eta_p": 30, "k_eta_v": 11 } ] });
    let r = app
        .post_json("/v1/comparisons", &custom, &[("prefer", "wait=20")])
        .await;
    assert_eq!(
        r.json()["controllers"],
        json!(["hierarchical", "hierarchical#2"])
    );
    // The three controllers side by side under the report's move with a gust, each
    // cancelling the estimated wrench as the scenario's own controller does (a kind
    // alone takes its defaults and the scenario's compensation): every one holds the
    // path within 2 cm (1.1, 1.3 and 0.7 cm over the whole run), and the report draws
    // the estimate for each.
    let mut gust = scenario_json("gust-2-poly7-compensated");
    gust["simulation"]["duration_s"] = json!(14.0);
    let three = json!({ "scenario": gust, "controllers": [
        { "type": "hierarchical" }, { "type": "geometric" }, { "type": "passivity" } ] });
    let r = app.post_json("/v1/comparisons", &three, &[]).await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let location = r.header("location").unwrap().to_string();
    let c = app.wait(&location).await;
    assert_eq!(c["state"], "succeeded");
    assert_eq!(
        c["controllers"],
        json!(["hierarchical", "geometric", "passivity"])
    );
    let rows = c["table"]["rows"].as_array().unwrap();
    let max = rows
        .iter()
        .find(|r| r["metric"] == "position_error_max_m")
        .unwrap();
    for k in ["hierarchical", "geometric", "passivity"] {
        let v = max["values"][k].as_f64().unwrap();
        assert!(v > 1e-3 && v < 0.02, "{k}: {v}");
    }
    let page = String::from_utf8(app.get(&format!("{location}/report")).await.body).unwrap();
    assert!(page.contains("<th>hierarchical</th><th>geometric</th><th>passivity</th>"));
    assert!(page.contains("<figure id=\"external_force\">"));
    let one = app
        .post_json(
            "/v1/comparisons",
            &json!({ "scenario": short_scenario("c"), "controllers": [{ "type": "geometric" }] }),
            &[],
        )
        .await;
    assert_problem(&one, 422, "invalid-request");
    let bad_gain = json!({ "scenario": short_scenario("c"), "controllers": [{ "type": "geometric" }, { "type": "geometric", "kp": -1, "kv": 1, "kr": 1, "kw": 1 }] });
    let r = app.post_json("/v1/comparisons", &bad_gain, &[]).await;
    assert_eq!(r.json()["errors"][0]["pointer"], "/controllers/1/kp/0");
    let r = app.post_json("/v1/comparisons", &json!({ "scenario": short_scenario("c"), "controllers": [{ "type": "pid" }, { "type": "geometric" }] }), &[]).await;
    assert_eq!(r.json()["errors"][0]["pointer"], "/controllers/0/type");
    // An entry changes only what it names: the kind's gains (here the defaults) stay.
    let partial = json!({ "scenario": short_scenario("c"), "controllers": [{ "type": "hierarchical" }, { "type": "geometric", "kp": 50 }] });
    let r = app.post_json("/v1/comparisons", &partial, &[]).await;
    assert_eq!(r.status, 202, "{:?}", r.json());
    let unknown = json!({ "scenario": short_scenario("c"), "controllers": [{ "type": "hierarchical" }, { "type": "geometric", "gain": 50 }] });
    let r = app.post_json("/v1/comparisons", &unknown, &[]).await;
    assert_eq!(r.json()["errors"][0]["pointer"], "/controllers/1/gain");
}

async fn batches_expand_sweeps_and_tabulate_metrics(backend: Backend) {
    let app = test_app(backend, "api-batch", 2, |c| c.max_batch_jobs = 10, None).await;
    let body = json!({ "base": short_scenario("sweep"), "sweep": { "controller.kv": [2, 8], "controller.kp": [[10, 10, 10], [60, 60, 60]], "simulation.seed": [0] } });
    let r = app.post_json("/v1/batches", &body, &[]).await;
    assert_eq!(r.status, 202);
    let location = r.header("location").unwrap().to_string();
    let b = app.wait(&location).await;
    assert_eq!(b["counts"]["succeeded"], 4);
    assert_eq!(b["jobs"].as_array().unwrap().len(), 4);
    assert_eq!(
        b["jobs"][0]["label"],
        json!({ "controller.kp": [10, 10, 10], "controller.kv": 2, "simulation.seed": 0 })
    );
    let m = app.get(&format!("{location}/metrics")).await.json();
    assert_eq!(m["rows"], 4);
    assert_eq!(m["columns"]["controller.kv"], json!([2.0, 8.0, 2.0, 8.0]));
    assert!(
        m["columns"]["position_error_max_m"]
            .as_array()
            .unwrap()
            .iter()
            .all(|v| v.as_f64().unwrap() > 0.0)
    );
    let pq = app.get(&format!("{location}/metrics.parquet")).await;
    // A download, named for the batch and the table.
    let id = location.rsplit('/').next().unwrap();
    assert_eq!(
        pq.header("content-disposition"),
        Some(format!("attachment; filename=\"{id}-metrics.parquet\"; filename*=UTF-8''{id}-metrics.parquet").as_str())
    );
    for (path, name) in [
        ("summary.parquet", "summary"),
        ("summary.parquet?form=long", "summary-long"),
    ] {
        let r = app.get(&format!("{location}/{path}")).await;
        assert!(
            r.header("content-disposition")
                .is_some_and(|h| h.contains(&format!("filename=\"{id}-{name}.parquet\""))),
            "{path}: {:?}",
            r.header("content-disposition")
        );
    }
    // JSON stays inline.
    assert!(
        app.get(&format!("{location}/metrics"))
            .await
            .header("content-disposition")
            .is_none()
    );
    let (cols, _) = quadsim::output::read_parquet_columns(pq.body).unwrap();
    assert!(
        cols.iter()
            .any(|(n, v)| n == "controller.kv" && v == &vec![2.0, 8.0, 2.0, 8.0])
    );
    // List form, the cap, bad paths, invalid members.
    let list = app
        .post_json(
            "/v1/batches",
            &json!({ "scenarios": [short_scenario("a"), short_scenario("b")] }),
            &[("prefer", "wait=20")],
        )
        .await;
    assert_eq!(list.json()["counts"]["succeeded"], 2);
    let too_many = json!({ "base": short_scenario("x"), "sweep": { "simulation.seed": (0..11).collect::<Vec<_>>() } });
    assert_problem(
        &app.post_json("/v1/batches", &too_many, &[]).await,
        422,
        "invalid-request",
    );
    let mut with_list = short_scenario("x");
    with_list["obstacles"] = json!([]);
    let bad_path = json!({ "base": with_list, "sweep": { "obstacles[3].radius_m": [1] } });
    assert_problem(
        &app.post_json("/v1/batches", &bad_path, &[]).await,
        422,
        "invalid-request",
    );
    // A name that is not a string is refused, not ignored (found by schemathesis).
    let bad_name = json!({ "name": {}, "scenarios": [short_scenario("n")] });
    let r = app.post_json("/v1/batches", &bad_name, &[]).await;
    assert_problem(&r, 422, "invalid-request");
    assert_eq!(r.json()["errors"][0]["pointer"], "/name");
    let invalid = json!({ "base": short_scenario("x"), "sweep": { "controller.kv": [1, -1] } });
    let r = app.post_json("/v1/batches", &invalid, &[]).await;
    assert_problem(&r, 422, "invalid-scenario");
    assert_eq!(r.json()["errors"][0]["pointer"], "/base/controller/kv/0");
    let member = json!({ "scenarios": [short_scenario("a"), { "initial": {} }] });
    let r = app.post_json("/v1/batches", &member, &[]).await.json();
    // Every structural problem of the member at once, each at the missing field's pointer.
    assert_eq!(r["errors"][0]["pointer"], "/scenarios/1/initial/position_m");
    assert!(
        r["errors"][0]["detail"]
            .as_str()
            .unwrap()
            .starts_with("missing field `position_m`: an array of 3 numbers")
    );
    assert_eq!(r["errors"][1]["pointer"], "/scenarios/1/planner");
}

async fn batches_and_comparisons_can_be_cancelled_whole(backend: Backend) {
    let app = test_app(backend, "api-cancel-batch", 0, |_| {}, None).await;
    let r = app
        .post_json(
            "/v1/batches",
            &json!({ "scenarios": [short_scenario("a"), short_scenario("b")] }),
            &[],
        )
        .await;
    let id = r.json()["id"].as_str().unwrap().to_string();
    let c = app
        .post_json(&format!("/v1/batches/{id}/cancel"), &json!({}), &[])
        .await;
    assert_eq!(c.status, 200);
    assert_eq!(c.json()["state"], "cancelled");
    assert_eq!(
        app.get(&format!("/v1/comparisons/{id}")).await.status,
        404,
        "a batch is not a comparison"
    );
}

/// The worker's test seam sees each job's scenario, as its canonical text, before it runs.
fn panic_on_purpose(spec: &str) {
    assert!(
        !spec.contains(r#""name":"panic-please""#),
        "injected failure"
    );
}

async fn a_panicking_job_fails_alone_and_the_worker_lives_on(backend: Backend) {
    let app = test_app(backend, "api-panic", 1, |_| {}, Some(panic_on_purpose)).await;
    let bad = app
        .post_json("/v1/jobs", &short_scenario("panic-please"), &[])
        .await
        .json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let good = app
        .post_json("/v1/jobs", &short_scenario("fine"), &[])
        .await
        .json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let b = app.wait(&format!("/v1/jobs/{bad}")).await;
    assert_eq!(b["state"], "failed");
    assert_eq!(b["error"]["type"], "tag:quadsim,2026:problem/internal");
    assert_eq!(
        app.wait(&format!("/v1/jobs/{good}")).await["state"],
        "succeeded"
    );
    assert_eq!(app.get("/readyz").await.status, 200);
}

async fn api_keys_isolate_owners_and_leave_operations_open(backend: Backend) {
    let keys = quadsim::server::parse_keys("alice:secret-a\nsecret-b\n# comment");
    let app = test_app(
        backend,
        "api-keys",
        0,
        move |c| c.api_keys = Some(keys),
        None,
    )
    .await;
    let r = app.post_json("/v1/jobs", &short_scenario("k"), &[]).await;
    assert_problem(&r, 401, "unauthorized");
    assert_eq!(r.header("www-authenticate"), Some("Bearer"));
    assert_problem(
        &app.post_json(
            "/v1/jobs",
            &short_scenario("k"),
            &[("authorization", "Bearer wrong")],
        )
        .await,
        401,
        "unauthorized",
    );
    let id = app
        .post_json(
            "/v1/jobs",
            &short_scenario("k"),
            &[("authorization", "Bearer secret-a")],
        )
        .await
        .json()["id"]
        .as_str()
        .unwrap()
        .to_string();
    let mine = app
        .request(
            "GET",
            &format!("/v1/jobs/{id}"),
            &[("authorization", "Bearer secret-a")],
            None,
        )
        .await;
    assert_eq!(mine.status, 200);
    let theirs = app
        .request(
            "GET",
            &format!("/v1/jobs/{id}"),
            &[("authorization", "Bearer secret-b")],
            None,
        )
        .await;
    assert_problem(&theirs, 404, "not-found");
    let cancel = app
        .request(
            "POST",
            &format!("/v1/jobs/{id}/cancel"),
            &[("authorization", "Bearer secret-b")],
            None,
        )
        .await;
    assert_eq!(cancel.status, 404);
    let list = app
        .request(
            "GET",
            "/v1/jobs",
            &[("authorization", "Bearer secret-b")],
            None,
        )
        .await;
    assert_eq!(list.json()["jobs"].as_array().unwrap().len(), 0);
    for open in ["/healthz", "/readyz", "/metrics", "/openapi.json"] {
        assert_eq!(app.get(open).await.status, 200, "{open}");
    }
}

async fn scenarios_are_embedded_and_validation_runs_nothing(backend: Backend) {
    let app = test_app(backend, "api-scenarios", 0, |_| {}, None).await;
    let list = app.get("/v1/scenarios").await.json();
    let names: Vec<&str> = list["scenarios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    let files: Vec<String> = crate::support::scenario_files()
        .iter()
        .map(|p| p.file_stem().unwrap().to_string_lossy().to_string())
        .collect();
    assert_eq!(
        names, files,
        "every file in scenarios/ must be embedded in src/api/meta.rs"
    );
    // The vehicle presets, each with every value it sets: one pasted as a scenario's
    // vehicle validates, and flies as its name does.
    let vehicles = app.get("/v1/vehicles").await.json();
    let entries = vehicles["vehicles"].as_array().unwrap();
    let names: Vec<&str> = entries
        .iter()
        .map(|v| v["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["report", "crazyflie2", "hummingbird", "firefly"]);
    let crazyflie = &entries[1];
    assert_eq!(crazyflie["vehicle"]["mass_kg"], json!(0.03));
    assert!(crazyflie["source"].as_str().unwrap().contains("RotorPy"));
    assert_eq!(
        crazyflie["vehicle"]["rotors"]["layout"]["rotors"]
            .as_array()
            .unwrap()
            .len(),
        4
    );
    assert_eq!(
        entries[3]["vehicle"]["rotors"]["layout"]["rotors"]
            .as_array()
            .unwrap()
            .len(),
        6
    );
    let mut pasted = short_scenario("pasted");
    pasted["vehicle"] = crazyflie["vehicle"].clone();
    let verdict = app.post_json("/v1/scenarios/validate", &pasted, &[]).await;
    assert_eq!(verdict.status, 200, "{:?}", verdict.json());
    let one = app.get("/v1/scenarios/report-7-local-minimum").await;
    assert_eq!(one.json(), scenario_json("report-7-local-minimum"));
    assert_eq!(app.get("/v1/scenarios/none").await.status, 404);
    let ok = app
        .post_json(
            "/v1/scenarios/validate",
            &scenario_json("report-1-hierarchical-low-gains"),
            &[],
        )
        .await
        .json();
    assert_eq!(
        (ok["valid"].clone(), ok["steps"].clone()),
        (json!(true), json!(50_000))
    );
    let mut bad = short_scenario("v");
    bad["vehicle"]["mass_kg"] = json!(-1);
    bad["obstacles"] = json!([{ "type": "sphere", "center_m": [0, 0, 0], "radius_m": -1 }]);
    let r = app.post_json("/v1/scenarios/validate", &bad, &[]).await;
    assert_problem(&r, 422, "invalid-scenario");
    let v = r.json();
    let pointers: Vec<&str> = v["errors"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["pointer"].as_str().unwrap())
        .collect();
    assert_eq!(pointers, ["/vehicle/mass_kg", "/obstacles/0/radius_m"]);
    let array = app
        .post_json("/v1/scenarios/validate", &json!([null, null]), &[])
        .await;
    assert_problem(&array, 422, "invalid-scenario");
    let mut arrays = short_scenario("a");
    arrays["vehicle"]["limits"] = json!([]);
    let r = app
        .post_json("/v1/scenarios/validate", &arrays, &[])
        .await
        .json();
    assert_eq!(r["errors"][0]["pointer"], "/vehicle/limits");
    assert_problem(&app.get("/v1/jobs/x?wait=soon").await, 400, "bad-request");
    assert_eq!(
        app.get("/v1/jobs").await.json()["jobs"]
            .as_array()
            .unwrap()
            .len(),
        0
    );
}

async fn health_readiness_and_metrics(backend: Backend) {
    let app = test_app(backend, "api-health", 1, |_| {}, None).await;
    assert_eq!(app.get("/healthz").await.json()["status"], "pass");
    tokio::time::sleep(Duration::from_millis(50)).await;
    let ready = app.get("/readyz").await;
    assert_eq!(
        ready.status,
        200,
        "{}",
        String::from_utf8_lossy(&ready.body)
    );
    app.post_json("/v1/jobs", &short_scenario("m"), &[("prefer", "wait=20")])
        .await;
    let m = String::from_utf8(app.get("/metrics").await.body).unwrap();
    for line in [
        "quadsim_jobs{state=\"succeeded\"} 1",
        "quadsim_queue_depth 0",
        "quadsim_jobs_finished_total{result=\"completed\"} 1",
        "quadsim_sim_steps_total 1000",
        "quadsim_job_run_duration_seconds_count 1",
    ] {
        assert!(m.contains(line), "missing `{line}` in\n{m}");
    }
    assert!(
        m.contains(
            "http_server_requests_total{method=\"POST\",route=\"/v1/jobs\",status=\"200\"} 1"
        ),
        "{m}"
    );
    app.shared.begin_drain();
    assert_eq!(app.get("/readyz").await.status, 503);
    let r = app
        .post_json("/v1/jobs", &short_scenario("late"), &[])
        .await;
    assert_problem(&r, 503, "draining");
}

/// The committed `openapi/openapi.json` is the generated document of `quadsim serve`
/// without flags, the router serves every documented operation, and a server's own
/// document carries its limits and security.
async fn openapi_document_matches_the_code_and_the_routes(backend: Backend) {
    let defaults = quadsim::server::ServeArgs::defaults().api_config().unwrap();
    let generated = quadsim::api::openapi_document(&defaults);
    let path = crate::support::root().join("openapi/openapi.json");
    if std::env::var_os("QUADSIM_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(
            &path,
            serde_json::to_string_pretty(&generated).unwrap() + "\n",
        )
        .unwrap();
    }
    let committed: Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap_or_default())
            .unwrap_or(Value::Null);
    assert!(
        committed == generated,
        "openapi/openapi.json is stale: run `cargo run -q -- openapi > openapi/openapi.json`"
    );
    let mut documented: Vec<(String, String)> = Vec::new();
    for (p, item) in generated["paths"].as_object().unwrap() {
        for m in item.as_object().unwrap().keys() {
            documented.push((m.clone(), p.clone()));
        }
    }
    documented.sort();
    assert_eq!(documented.len(), 34, "{documented:?}");
    // Each route exists in the router for its method (neither the 404 fallback nor 405).
    let app = test_app(
        backend,
        "api-routes",
        0,
        |c| {
            c.max_batch_jobs = 77;
            c.api_keys = Some([("k".to_string(), "owner".to_string())].into());
        },
        None,
    )
    .await;
    // The scenario schema, for editors: without a key, as committed.
    let schema = app.get("/v1/schemas/scenario.json").await;
    assert_eq!(schema.status, 200);
    assert_eq!(
        schema.header("content-type"),
        Some("application/schema+json")
    );
    assert_eq!(schema.json(), quadsim::api::scenario_schema());
    let served = app.get("/openapi.json").await.json();
    // This server's limit and its keys, not the defaults.
    let batch = &served["components"]["schemas"]["BatchList"]["properties"]["scenarios"];
    assert_eq!(batch["maxItems"], 77, "{batch}");
    assert_eq!(
        served["paths"]["/v1/jobs"]["post"]["security"],
        json!([{ "bearer": [] }])
    );
    assert_eq!(served["paths"]["/healthz"]["get"]["security"], json!([]));
    assert_eq!(
        generated["paths"]["/v1/jobs"]["post"]["security"],
        json!([{ "bearer": [] }, {}])
    );
    for (method, p) in &documented {
        let uri = p
            .replace("{id}", "00000000-0000-0000-0000-000000000000")
            .replace("{name}", "report-4-geometric");
        let r = app
            .request(
                &method.to_uppercase(),
                &uri,
                &[
                    ("content-type", "application/json"),
                    ("authorization", "Bearer k"),
                ],
                Some(b"{}".to_vec()),
            )
            .await;
        assert_ne!(r.status, 405, "{method} {p}");
        if r.status == 404 {
            assert_ne!(
                r.json()["detail"],
                "no such route",
                "{method} {p} is not routed"
            );
        }
    }
}

on_both_stores!(
    a_job_runs_and_its_result_comes_as_json_or_parquet,
    prefer_wait_answers_with_the_finished_job,
    bad_requests_are_problems_never_500s,
    idempotency_keys_replay_or_refuse,
    a_full_queue_answers_503_with_retry_after,
    cancel_stops_a_running_job_promptly_and_is_idempotent,
    results_before_the_end_are_409_and_deletion_needs_a_finished_job,
    listing_is_newest_first_with_cursor_pages,
    comparisons_run_each_controller_and_tabulate_them,
    batches_expand_sweeps_and_tabulate_metrics,
    batches_and_comparisons_can_be_cancelled_whole,
    a_panicking_job_fails_alone_and_the_worker_lives_on,
    api_keys_isolate_owners_and_leave_operations_open,
    scenarios_are_embedded_and_validation_runs_nothing,
    health_readiness_and_metrics,
    openapi_document_matches_the_code_and_the_routes,
);
