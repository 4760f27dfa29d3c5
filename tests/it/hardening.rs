//! What an adversarial review of the service found, one test per finding (issue 10), each
//! failing on the code it was found in: slow clients over a real socket (slow headers, a
//! stalled body, idle keep-alive, the connection cap, a declared length over the limit),
//! shutdown with long polls open, honest store errors (a NUL the database refuses, an
//! exact queue limit under concurrency), RFC 6266 file names, the `Bearer` scheme in any
//! case, security headers, physical bounds, `/metrics` behind the keys, streamed results
//! with bounded renders, and the metrics that would have shown all of it.

use std::time::{Duration, Instant};

use quadsim::server::{Running, ServeArgs, start};
use serde_json::{Value, json};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::support::{
    Backend, TestApp, long_scenario, on_both_stores, post, scenario_json, scratch, short_scenario,
    test_app,
};

/// A server on the embedded store with its connection limits tightened for a test.
async fn server(name: &str, workers: usize, tweak: impl FnOnce(&mut ServeArgs)) -> Running {
    let mut a = ServeArgs::embedded(&scratch(name), workers);
    a.backend.drain_timeout_s = 1;
    tweak(&mut a);
    start(&a).await.unwrap()
}

/// Reads until the peer closes (Ok(bytes)) or `limit` passes (Err: still open).
async fn read_to_close(s: &mut TcpStream, limit: Duration) -> Result<Vec<u8>, Vec<u8>> {
    let deadline = tokio::time::Instant::now() + limit;
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match tokio::time::timeout_at(deadline, s.read(&mut buf)).await {
            Ok(Ok(0)) | Ok(Err(_)) => return Ok(got),
            Ok(Ok(n)) => got.extend_from_slice(&buf[..n]),
            Err(_) => return Err(got),
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn slow_headers_are_cut_at_the_header_timeout() {
    let running = server("hard-slow-headers", 0, |a| {
        a.http.header_timeout_s = 1.0;
        a.http.idle_timeout_s = 0.5;
    })
    .await;
    let mut s = TcpStream::connect(running.addr).await.unwrap();
    let t0 = Instant::now();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n")
        .await
        .unwrap();
    // One more header byte every 200 ms, never the blank line: a slowloris client. Each
    // byte is traffic, so only the header timer can end it.
    let trickle = async {
        for _ in 0..50 {
            tokio::time::sleep(Duration::from_millis(200)).await;
            if s.write_all(b"X").await.is_err() {
                break;
            }
        }
    };
    let _ = tokio::time::timeout(Duration::from_secs(4), trickle).await;
    let closed = read_to_close(&mut s, Duration::from_secs(1)).await;
    assert!(
        closed.is_ok(),
        "a slow-header connection was still open after 5 s"
    );
    assert!(t0.elapsed() < Duration::from_secs(6));
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_stalled_body_is_408_and_a_declared_length_over_the_limit_is_413_at_once() {
    let running = server("hard-body", 0, |a| a.http.body_timeout_s = 1.0).await;
    let mut s = TcpStream::connect(running.addr).await.unwrap();
    let t0 = Instant::now();
    s.write_all(
        b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 1000\r\n\r\n{\"name\":",
    )
    .await
    .unwrap();
    let answer = read_to_close(&mut s, Duration::from_secs(5))
        .await
        .expect("the connection is closed after the 408");
    let text = String::from_utf8_lossy(&answer);
    assert!(text.starts_with("HTTP/1.1 408"), "{text}");
    assert!(text.contains("problem/request-timeout"), "{text}");
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(900) && took < Duration::from_secs(4),
        "{took:?}"
    );

    let mut s = TcpStream::connect(running.addr).await.unwrap();
    let t0 = Instant::now();
    s.write_all(
        b"POST /v1/jobs HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: 99999999999\r\n\r\n",
    )
    .await
    .unwrap();
    let answer = read_to_close(&mut s, Duration::from_secs(5))
        .await
        .unwrap_or_else(|g| g);
    let text = String::from_utf8_lossy(&answer);
    assert!(text.starts_with("HTTP/1.1 413"), "{text}");
    assert!(text.contains("problem/payload-too-large"), "{text}");
    assert!(
        t0.elapsed() < Duration::from_millis(800),
        "refused up front, not after a read"
    );
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_keep_alive_connection_is_closed_at_the_idle_timeout() {
    let running = server("hard-idle", 0, |a| {
        a.http.header_timeout_s = 5.0;
        a.http.idle_timeout_s = 0.5;
    })
    .await;
    let mut s = TcpStream::connect(running.addr).await.unwrap();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n")
        .await
        .unwrap();
    let mut buf = [0u8; 1024];
    let n = s.read(&mut buf).await.unwrap();
    assert!(String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 200"));
    let t0 = Instant::now();
    let closed = read_to_close(&mut s, Duration::from_secs(3)).await;
    assert!(
        closed.is_ok(),
        "an idle keep-alive connection outlived the idle timeout"
    );
    // Closed by the idle watchdog (0.5 s), well before the 5 s header timer.
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_normal_request_is_answered_while_1000_slow_connections_are_open() {
    let running = server("hard-thousand", 0, |_| {}).await;
    let mut slow = Vec::new();
    for _ in 0..1000 {
        let mut s = TcpStream::connect(running.addr).await.unwrap();
        s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nX-Slow: a")
            .await
            .unwrap();
        slow.push(s);
    }
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(5))
        .build()
        .unwrap();
    let t0 = Instant::now();
    let r = client
        .get(format!("http://{}/healthz", running.addr))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status(), 200);
    assert!(t0.elapsed() < Duration::from_secs(2), "{:?}", t0.elapsed());
    let m = client
        .get(format!("http://{}/metrics", running.addr))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    let open: i64 = m
        .lines()
        .find_map(|l| l.strip_prefix("quadsim_http_connections_open "))
        .unwrap()
        .parse()
        .unwrap();
    assert!(open >= 1000, "{open} open connections counted");
    drop(slow);
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn past_the_connection_cap_clients_wait_until_a_connection_closes() {
    let running = server("hard-cap", 0, |a| a.http.max_connections = 20).await;
    let mut held = Vec::new();
    for _ in 0..20 {
        let mut s = TcpStream::connect(running.addr).await.unwrap();
        // A request head in progress: not idle, so only the cap holds these.
        s.write_all(b"GET /healthz HTTP/1.1\r\n").await.unwrap();
        held.push(s);
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    // The 21st connects (the kernel's backlog) but is not served while the cap is full.
    let mut late = TcpStream::connect(running.addr).await.unwrap();
    late.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
        .await
        .unwrap();
    let mut buf = [0u8; 512];
    let early = tokio::time::timeout(Duration::from_millis(700), late.read(&mut buf)).await;
    assert!(early.is_err(), "a connection past the cap was served");
    held.truncate(15);
    let answer = read_to_close(&mut late, Duration::from_secs(3))
        .await
        .expect("served once connections closed");
    assert!(String::from_utf8_lossy(&answer).starts_with("HTTP/1.1 200"));
    drop(held);
    let m = reqwest::get(format!("http://{}/metrics", running.addr))
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        m.contains("quadsim_http_connection_cap_reached_total 1"),
        "{m}"
    );
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn on_shutdown_long_polls_are_answered_readiness_fails_then_the_listener_closes() {
    let running = server("hard-shutdown", 1, |a| a.http.shutdown_grace_s = 1.5).await;
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::new();
    let (status, job) = post(
        &client,
        format!("{base}/v1/jobs"),
        &long_scenario("long"),
        None,
    )
    .await;
    assert_eq!(status, 202);
    let url = format!("{base}/v1/jobs/{}?wait=30", job["id"].as_str().unwrap());
    let poll = tokio::spawn({
        let client = client.clone();
        async move {
            let t0 = Instant::now();
            let r = client.get(url).send().await.unwrap();
            let status = r.status().as_u16();
            let body: Value = serde_json::from_slice(&r.bytes().await.unwrap()).unwrap();
            (status, body, t0.elapsed())
        }
    });
    tokio::time::sleep(Duration::from_millis(300)).await;
    let stop = tokio::spawn(running.stop());
    let (status, polled, took) = poll.await.unwrap();
    assert_eq!(status, 200);
    assert!(
        matches!(polled["state"].as_str(), Some("queued" | "running")),
        "{polled}"
    );
    assert!(
        took < Duration::from_secs(2),
        "the long poll waited {took:?}"
    );
    // During the grace the listener still answers: not ready, and no new jobs.
    let ready = client.get(format!("{base}/readyz")).send().await.unwrap();
    assert_eq!(ready.status(), 503);
    let ready: Value = serde_json::from_slice(&ready.bytes().await.unwrap()).unwrap();
    assert_eq!(ready["checks"]["draining"], true);
    let (status, p) = post(
        &client,
        format!("{base}/v1/jobs"),
        &short_scenario("late"),
        None,
    )
    .await;
    assert_eq!(
        (status, p["type"].as_str()),
        (503, Some("tag:quadsim,2026:problem/draining"))
    );
    stop.await.unwrap();
    assert!(
        TcpStream::connect(running_addr(&base)).await.is_err(),
        "the listener is closed after the grace"
    );
}

fn running_addr(base: &str) -> String {
    base.trim_start_matches("http://").to_string()
}

async fn a_nul_in_a_name_is_422_at_name_on_every_store(backend: Backend) {
    let app = test_app(backend, "hard-nul", 0, |_| {}, None).await;
    let r = app
        .post_json("/v1/jobs", &short_scenario("nul \u{0} inside"), &[])
        .await;
    assert_eq!(r.status, 422, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.json()["errors"][0]["pointer"], "/name");
    let r = app
        .post_json(
            "/v1/batches",
            &json!({ "name": "tab\there", "scenarios": [short_scenario("a")] }),
            &[],
        )
        .await;
    assert_eq!(r.status, 422);
    assert_eq!(r.json()["errors"][0]["pointer"], "/name");
}

async fn the_queue_limit_is_exact_under_concurrent_submissions(backend: Backend) {
    let app = std::sync::Arc::new(
        test_app(backend, "hard-queue", 0, |c| c.max_queued_jobs = 10, None).await,
    );
    let mut tasks = Vec::new();
    for i in 0..32 {
        let app = std::sync::Arc::clone(&app);
        tasks.push(tokio::spawn(async move {
            app.post_json("/v1/jobs", &short_scenario(&format!("q{i}")), &[])
                .await
                .status
        }));
    }
    let mut statuses = Vec::new();
    for t in tasks {
        statuses.push(t.await.unwrap());
    }
    assert_eq!(
        statuses.iter().filter(|s| **s == 202).count(),
        10,
        "{statuses:?}"
    );
    assert_eq!(
        statuses.iter().filter(|s| **s == 503).count(),
        22,
        "{statuses:?}"
    );
    // A batch that does not fit is refused whole.
    let r = app
        .post_json(
            "/v1/batches",
            &json!({ "scenarios": [short_scenario("b")] }),
            &[],
        )
        .await;
    assert_eq!(r.status, 503);
    assert_eq!(r.json()["type"], "tag:quadsim,2026:problem/queue-full");
}

on_both_stores!(
    a_nul_in_a_name_is_422_at_name_on_every_store,
    the_queue_limit_is_exact_under_concurrent_submissions,
);

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_download_name_cannot_break_out_of_content_disposition() {
    let app = test_app(Backend::Sqlite, "hard-disposition", 1, |_| {}, None).await;
    let evil = "a\" b; filename*=UTF-8''evil.exe";
    let r = app
        .post_json("/v1/jobs", &short_scenario(evil), &[("prefer", "wait=30")])
        .await;
    assert_eq!(r.status, 200);
    let id = r.json()["id"].as_str().unwrap().to_string();
    let res = app
        .get(&format!("/v1/jobs/{id}/result?format=parquet"))
        .await;
    assert_eq!(
        res.header("content-disposition"),
        Some(
            "attachment; filename=\"a__b__filename__UTF-8__evil.exe.parquet\"; \
             filename*=UTF-8''a%22%20b%3B%20filename%2A%3DUTF-8%27%27evil.exe.parquet"
        )
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn headers_keys_and_bounds() {
    let app = test_app(
        Backend::Sqlite,
        "hard-headers",
        1,
        |c| {
            c.api_keys = Some([("k3y".to_string(), "alice".to_string())].into());
            c.metrics_auth = true;
        },
        None,
    )
    .await;
    // The scheme is case-insensitive (RFC 9110 §11.1); the token is not.
    for (auth, status) in [
        ("Bearer k3y", 200),
        ("bearer k3y", 200),
        ("BEARER  k3y", 200),
        ("Bearer K3Y", 401),
        ("Bearerk3y", 401),
        ("Basic k3y", 401),
    ] {
        let r = app
            .request("GET", "/v1/jobs", &[("authorization", auth)], None)
            .await;
        assert_eq!(r.status, status, "{auth}");
        assert_eq!(
            r.header("x-content-type-options"),
            Some("nosniff"),
            "{auth}"
        );
    }
    // `--metrics-auth`: the scrape needs a key too; probes never do.
    assert_eq!(app.get("/metrics").await.status, 401);
    assert_eq!(app.get("/healthz").await.status, 200);
    let m = app
        .request("GET", "/metrics", &[("authorization", "Bearer k3y")], None)
        .await;
    assert_eq!(m.status, 200);
    let text = String::from_utf8(m.body).unwrap();
    for needle in [
        "http_server_request_duration_seconds_bucket{method=\"GET\",route=\"/v1/jobs\",status=\"200\",le=\"0.1\"}",
        "http_server_request_duration_seconds_count{method=\"GET\",route=\"/v1/jobs\",status=\"401\"} 3",
        "process_resident_memory_bytes ",
        "process_open_fds ",
        "process_cpu_seconds_total ",
        "quadsim_build_info{version=\"",
        "quadsim_store_up 1",
        "quadsim_store_writable 1",
    ] {
        assert!(text.contains(needle), "missing `{needle}` in\n{text}");
    }
    let rss: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("process_resident_memory_bytes "))
        .unwrap()
        .parse()
        .unwrap();
    assert!(rss > 1e6, "resident memory {rss} B");

    // A mass of 1e-320 kg is no vehicle (it "completed" in subnormal arithmetic).
    let mut s = short_scenario("feather");
    s["vehicle"]["mass_kg"] = json!(1e-320);
    let r = app
        .post_json("/v1/jobs", &s, &[("authorization", "Bearer k3y")])
        .await;
    assert_eq!(r.status, 422);
    assert_eq!(r.json()["errors"][0]["pointer"], "/vehicle/mass_kg");

    // The report page may run and load nothing.
    let r = app
        .post_json(
            "/v1/jobs",
            &short_scenario("page"),
            &[("authorization", "Bearer k3y"), ("prefer", "wait=30")],
        )
        .await;
    let id = r.json()["id"].as_str().unwrap().to_string();
    let page = app
        .request(
            "GET",
            &format!("/v1/jobs/{id}/report"),
            &[("authorization", "Bearer k3y")],
            None,
        )
        .await;
    assert_eq!(page.status, 200);
    assert_eq!(
        page.header("content-security-policy"),
        Some("default-src 'none'; style-src 'unsafe-inline'; img-src data:")
    );
    assert_eq!(page.header("x-content-type-options"), Some("nosniff"));
}

/// An app with one render slot (waited for 200 ms) and a finished 50 s run at 100 Hz:
/// about 5 MB of JSON result, far more than the chunks in flight, so a client that does
/// not read it holds the slot.
async fn one_render_slot(test: &str) -> (TestApp, String) {
    let app = test_app(
        Backend::Sqlite,
        test,
        1,
        |c| {
            c.max_renders = 1;
            c.render_wait = Duration::from_millis(200);
        },
        None,
    )
    .await;
    let r = app
        .post_json(
            "/v1/jobs",
            &scenario_json("report-4-geometric"),
            &[("prefer", "wait=30")],
        )
        .await;
    assert_eq!(r.status, 200);
    let id = r.json()["id"].as_str().unwrap().to_string();
    (app, id)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn json_results_stream_and_renders_beyond_the_slots_get_503() {
    let (app, id) = one_render_slot("hard-renders").await;
    let uri = format!("/v1/jobs/{id}/result");
    let req = || {
        axum::http::Request::builder()
            .uri(uri.as_str())
            .body(axum::body::Body::empty())
            .unwrap()
    };
    use tower::ServiceExt;
    // A client that does not read its body holds the one slot.
    let first = app.router.clone().oneshot(req()).await.unwrap();
    assert_eq!(first.status(), 200);
    assert!(
        first.headers().get("content-length").is_none(),
        "streamed, not built whole"
    );
    let second = app.get(&uri).await;
    assert_eq!(second.status, 503);
    assert_eq!(second.json()["type"], "tag:quadsim,2026:problem/busy");
    assert_eq!(second.header("retry-after"), Some("1"));
    drop(first);
    // The renderer sees the client gone and frees the slot.
    let mut third = app.get(&uri).await;
    for _ in 0..20 {
        if third.status == 200 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
        third = app.get(&uri).await;
    }
    assert_eq!(third.status, 200);
    let doc = third.json();
    assert_eq!(doc["rows"], 5001);
    assert_eq!(doc["columns"]["t_s"].as_array().unwrap().len(), 5001);
    // A cached copy is revalidated without a render: 304 even with every slot taken.
    let etag = third.header("etag").unwrap().to_string();
    let hold = app.router.clone().oneshot(req()).await.unwrap();
    let again = app
        .request("GET", &uri, &[("if-none-match", etag.as_str())], None)
        .await;
    assert_eq!(again.status, 304);
    drop(hold);
}

/// Every heavy read waits for a render slot before it reads: a batch's summary (its
/// aggregates hold every successful child's metrics), its report and figures, and a run's
/// report all answer 503 `busy` while the one slot is held, then 200 once it is free.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn summaries_reports_and_figures_wait_for_a_render_slot() {
    let (app, job) = one_render_slot("hard-render-slots").await;
    let batch = app
        .post_json(
            "/v1/batches",
            &json!({ "scenarios": [short_scenario("a"), short_scenario("b")] }),
            &[],
        )
        .await;
    assert_eq!(
        batch.status,
        202,
        "{}",
        String::from_utf8_lossy(&batch.body)
    );
    let batch = batch.json()["id"].as_str().unwrap().to_string();
    let done = app.wait(&format!("/v1/batches/{batch}")).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    let heavy = [
        format!("/v1/batches/{batch}/summary"),
        format!("/v1/batches/{batch}/report"),
        format!("/v1/batches/{batch}/plots/position_error_max_m.svg"),
        format!("/v1/jobs/{job}/report"),
    ];
    for uri in &heavy {
        assert_eq!(app.get(uri).await.status, 200, "{uri}");
    }
    // A client that does not read its streamed result holds the one slot.
    use tower::ServiceExt;
    let hold = app
        .router
        .clone()
        .oneshot(
            axum::http::Request::builder()
                .uri(format!("/v1/jobs/{job}/result"))
                .body(axum::body::Body::empty())
                .unwrap(),
        )
        .await
        .unwrap();
    assert_eq!(hold.status(), 200);
    for uri in &heavy {
        let r = app.get(uri).await;
        assert_eq!(r.status, 503, "{uri} did not wait for a slot");
        assert_eq!(r.json()["type"], "tag:quadsim,2026:problem/busy", "{uri}");
    }
    drop(hold);
    for uri in &heavy {
        let mut r = app.get(uri).await;
        for _ in 0..20 {
            if r.status == 200 {
                break;
            }
            tokio::time::sleep(Duration::from_millis(100)).await;
            r = app.get(uri).await;
        }
        assert_eq!(r.status, 200, "{uri}");
    }
}

/// A TCP proxy to PostgreSQL that can cut the database off: while `outage` is true, open
/// connections are dropped and new ones are accepted but never answered (a database host
/// that went away: only a timeout ends a connection attempt).
async fn pg_proxy(upstream: String) -> (std::net::SocketAddr, tokio::sync::watch::Sender<bool>) {
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (outage, watch) = tokio::sync::watch::channel(false);
    tokio::spawn(async move {
        let mut unanswered = Vec::new();
        loop {
            let Ok((mut client, _)) = listener.accept().await else {
                return;
            };
            if *watch.borrow() {
                unanswered.push(client);
                continue;
            }
            unanswered.clear();
            let mut cut = watch.clone();
            let upstream = upstream.clone();
            tokio::spawn(async move {
                let Ok(mut server) = TcpStream::connect(upstream).await else {
                    return;
                };
                tokio::select! {
                    _ = tokio::io::copy_bidirectional(&mut client, &mut server) => {}
                    _ = cut.wait_for(|o| *o) => {}
                }
            });
        }
    });
    (addr, outage)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn during_a_database_outage_requests_fail_within_seconds_and_recover() {
    let Some(url) = crate::support::pg_schema_url("hard_outage").await else {
        return;
    };
    let (proxy, outage) = pg_proxy("127.0.0.1:5432".to_string()).await;
    let url = url.replacen("127.0.0.1:5432", &proxy.to_string(), 1);
    assert!(
        url.contains(&proxy.to_string()),
        "the test database is at 127.0.0.1:5432"
    );
    let store = quadsim::store::PgStore::connect(&url, 1, Default::default())
        .await
        .unwrap();
    let app = crate::support::test_app_on(quadsim::store::Store::Postgres(store), 0, |_| {}, None);
    let r = app.post_json("/v1/jobs", &short_scenario("db"), &[]).await;
    assert_eq!(r.status, 202);
    let job = format!("/v1/jobs/{}", r.json()["id"].as_str().unwrap());

    outage.send_replace(true);
    for path in [job.as_str(), "/readyz"] {
        let t0 = Instant::now();
        let r = app.get(path).await;
        let took = t0.elapsed();
        assert_eq!(
            r.status,
            503,
            "{path}: {}",
            String::from_utf8_lossy(&r.body)
        );
        assert!(r.header("retry-after").is_some(), "{path}");
        assert!(took < Duration::from_secs(4), "{path} took {took:?}");
    }
    let r = app.get(&job).await;
    assert_eq!(
        r.json()["type"],
        "tag:quadsim,2026:problem/store-unavailable"
    );
    assert_eq!(
        app.get("/readyz").await.json()["checks"]["store"],
        "unreachable"
    );

    outage.send_replace(false);
    let t0 = Instant::now();
    while app.get(&job).await.status != 200 {
        assert!(t0.elapsed() < Duration::from_secs(10), "no recovery");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert_eq!(app.get("/readyz").await.status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_corrupt_stored_row_is_500_with_a_fixed_message_not_503() {
    let dir = scratch("hard-corrupt");
    let store = quadsim::store::SqliteStore::open(&dir, Default::default())
        .await
        .unwrap();
    let app = crate::support::test_app_on(quadsim::store::Store::Sqlite(store), 0, |_| {}, None);
    let r = app
        .post_json("/v1/jobs", &short_scenario("bent"), &[])
        .await;
    let id = r.json()["id"].as_str().unwrap().to_string();
    // Another connection bends the row behind the store's back.
    let url = format!("sqlite://{}", dir.join("quadsim.sqlite3").display());
    let other = sqlx::SqlitePool::connect(&url).await.unwrap();
    sqlx::query("UPDATE jobs SET summary = '{not json' WHERE id = ?")
        .bind(&id)
        .execute(&other)
        .await
        .unwrap();
    other.close().await;
    let r = app.get(&format!("/v1/jobs/{id}")).await;
    assert_eq!(r.status, 500);
    assert_eq!(
        r.header("retry-after"),
        None,
        "retrying cannot mend a corrupt row"
    );
    let p = r.json();
    assert_eq!(p["type"], "tag:quadsim,2026:problem/internal");
    let detail = p["detail"].as_str().unwrap();
    assert!(
        !detail.contains("json") && !detail.contains("column"),
        "{detail}"
    );
    // The fixed message names the request id the log has the cause under, and `instance`
    // is the request's path.
    let request_id = r.header("x-request-id").unwrap();
    assert!(detail.ends_with(request_id), "{detail} / {request_id}");
    assert_eq!(p["instance"], format!("/v1/jobs/{id}"));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_long_poll_outlives_the_idle_and_header_timeouts() {
    let running = server("hard-long-poll", 1, |a| {
        a.http.header_timeout_s = 1.0;
        a.http.idle_timeout_s = 0.5;
    })
    .await;
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::new();
    let (status, job) = post(
        &client,
        format!("{base}/v1/jobs"),
        &long_scenario("poll"),
        None,
    )
    .await;
    assert_eq!(status, 202);
    let t0 = Instant::now();
    let r = client
        .get(format!(
            "{base}/v1/jobs/{}?wait=3",
            job["id"].as_str().unwrap()
        ))
        .send()
        .await
        .expect("a request in flight is never idle");
    assert_eq!(r.status(), 200);
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(2900) && took < Duration::from_secs(5),
        "{took:?}"
    );
    running.stop().await;
}

#[test]
fn the_connection_cap_is_lowered_to_fit_the_open_file_limit() {
    use std::io::{BufRead, BufReader};
    let dir = scratch("hard-fd-limit");
    // A hard limit of 200 descriptors: the cap must stay under it.
    let mut child = std::process::Command::new("prlimit")
        .arg("--nofile=200:200")
        .arg(env!("CARGO_BIN_EXE_quadsim"))
        .args([
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--workers",
            "1",
            "--log-format",
            "json",
        ])
        .arg("--data-dir")
        .arg(&dir)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("prlimit (util-linux)");
    let mut lowered = None;
    for line in BufReader::new(child.stderr.take().unwrap()).lines() {
        let v: Value = match serde_json::from_str(&line.unwrap()) {
            Ok(v) => v,
            Err(_) => continue,
        };
        if v["fields"]["message"] == "--max-connections lowered to fit the open-file limit" {
            lowered = v["fields"]["max_connections"].as_u64();
        }
        if v["fields"]["message"] == "quadsim listening" {
            assert_eq!(v["fields"]["max_connections"].as_u64(), lowered);
            break;
        }
    }
    let _ = child.kill();
    let _ = child.wait();
    assert_eq!(
        lowered,
        Some(200 - 64 - 2),
        "the cap leaves 64 + 2 per worker for the rest"
    );
}
