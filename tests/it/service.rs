//! The service over a real socket and as a real process: the report's scenarios via the
//! API give the same summary as `quadsim run`; a server killed with SIGKILL mid-batch loses
//! nothing on restart, also when it dies in the middle of a chunk of a batch's children; a
//! graceful stop puts a running job back in the queue.

use std::time::{Duration, Instant};

use quadsim::server::{ServeArgs, start};
use serde_json::{Value, json};

use crate::support::{
    Backend, Proc, chunked_study, get, long_scenario, metrics_without_ids, on_both_stores,
    pg_schema_url, poll_until, post, scratch, short_scenario,
};

/// Server options on a fresh store for `name`: the embedded one, or a fresh schema.
async fn serve_args(backend: Backend, name: &str, workers: usize) -> ServeArgs {
    let mut a = ServeArgs::embedded(&scratch(name), workers);
    a.backend.drain_timeout_s = 1;
    if backend == Backend::Postgres {
        a.backend.database_url = pg_schema_url(name).await;
    }
    a
}

async fn report_scenarios_over_http_match_quadsim_run(backend: Backend) {
    let running = start(&serve_args(backend, "socket-report", 2).await)
        .await
        .unwrap();
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::new();
    for file in crate::support::scenario_files()
        .iter()
        .filter(|f| f.to_string_lossy().contains("report-"))
    {
        let body: Value = serde_json::from_slice(&std::fs::read(file).unwrap()).unwrap();
        let (status, job) = post(&client, format!("{base}/v1/jobs"), &body, Some("wait=30")).await;
        assert_eq!(status, 200, "{}: {job}", file.display());
        let (f, s) = quadsim::scenario::parse(
            &std::fs::read(file).unwrap(),
            &quadsim_core::ResourceLimits::default(),
        )
        .unwrap();
        let local = quadsim::runner::run_collect(&f, &s, |_| std::ops::ControlFlow::Continue(()));
        let expected = quadsim::output::summary_json(&local.meta, &local.summary);
        assert_eq!(job["summary"], expected, "{}", file.display());
        let bytes = client
            .get(format!(
                "{base}/v1/jobs/{}/result?format=parquet",
                job["id"].as_str().unwrap()
            ))
            .send()
            .await
            .unwrap()
            .bytes()
            .await
            .unwrap();
        let (cols, _) = quadsim::output::read_parquet_columns(bytes.to_vec()).unwrap();
        assert_eq!(
            cols[1].1,
            local.trajectory.columns[1],
            "{}: x_m differs",
            file.display()
        );
    }
    running.stop().await;
}

async fn a_graceful_stop_releases_the_running_job_to_the_queue(backend: Backend) {
    let mut args = serve_args(backend, "socket-drain", 1).await;
    let running = start(&args).await.unwrap();
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::new();
    let (_, job) = post(
        &client,
        format!("{base}/v1/jobs"),
        &long_scenario("long"),
        None,
    )
    .await;
    let id = job["id"].as_str().unwrap().to_string();
    poll_until(
        &client,
        &format!("{base}/v1/jobs/{id}"),
        Duration::from_secs(20),
        |j| j["state"] == "running",
    )
    .await;
    running.stop().await;
    // Reopen the store: the job is queued again, no attempt spent.
    args.backend.workers = Some(0);
    let running = start(&args).await.unwrap();
    let job = get(&client, format!("http://{}/v1/jobs/{id}", running.addr)).await;
    assert_eq!(job["state"], "queued");
    assert_eq!(job["attempts"], 0);
    running.stop().await;
}

/// SIGKILL during a batch, then a restart on the same data directory: every accepted job
/// is still there, the interrupted one runs again, and every job ends with its result.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_nine_mid_batch_loses_nothing() {
    let dir = scratch("process-kill9");
    let client = reqwest::Client::new();
    let mut server = Proc::serve(&dir, 1);
    let mut jobs = Vec::new();
    for i in 0..6 {
        let mut s = short_scenario(&format!("k{i}"));
        s["simulation"]["duration_s"] = json!(400.0);
        jobs.push(s);
    }
    let (status, batch) = post(
        &client,
        format!("{}/v1/batches", server.base()),
        &json!({ "scenarios": jobs }),
        None,
    )
    .await;
    assert_eq!(status, 202);
    let id = batch["id"].as_str().unwrap().to_string();
    poll_until(
        &client,
        &format!("{}/v1/batches/{id}", server.base()),
        Duration::from_secs(60),
        |b| b["counts"]["succeeded"].as_u64() >= Some(1) && b["counts"]["running"] == 1,
    )
    .await;
    server.kill9();
    drop(server);

    let server = Proc::serve(&dir, 2);
    let t0 = Instant::now();
    let done = loop {
        let b = get(&client, format!("{}/v1/batches/{id}?wait=5", server.base())).await;
        if b["state"] == "succeeded" {
            break b;
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "{b}");
    };
    assert_eq!(done["counts"]["succeeded"], 6);
    let mut reruns = 0;
    for j in done["jobs"].as_array().unwrap() {
        let job = get(
            &client,
            format!("{}/v1/jobs/{}", server.base(), j["id"].as_str().unwrap()),
        )
        .await;
        assert_eq!(job["state"], "succeeded");
        reruns += usize::from(job["attempts"].as_u64().unwrap() > 1);
        let r = client
            .get(format!(
                "{}/v1/jobs/{}/result?format=parquet",
                server.base(),
                j["id"].as_str().unwrap()
            ))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
    }
    assert_eq!(reruns, 1, "exactly the interrupted job ran twice");
}

/// A batch's children are claimed in chunks (one worker holds several at once), and a
/// server killed with SIGKILL while a chunk is in flight loses none of it: after a
/// restart every child has ended once, succeeded, and the metrics table is the one the
/// same study gives on a server never killed. Kills are repeated until one has landed
/// mid-chunk (seen in the data file: several children left `running`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_nine_mid_chunk_ends_every_child_once_with_the_same_result() {
    let dir = scratch("chunk-kill9");
    let client = reqwest::Client::new();
    let count = 1500;
    let study = chunked_study(count);
    let mut server = Proc::serve(&dir, 1);
    let (status, batch) = post(
        &client,
        format!("{}/v1/batches", server.base()),
        &study,
        None,
    )
    .await;
    assert_eq!(status, 202, "{batch}");
    let id = batch["id"].as_str().unwrap().to_string();
    let db = format!("sqlite://{}", dir.join("quadsim.sqlite3").display());
    let mut mid_chunk = 0;
    for _ in 0..5 {
        let b = poll_until(
            &client,
            &format!("{}/v1/batches/{id}", server.base()),
            Duration::from_secs(120),
            |b| b["counts"]["running"].as_u64() >= Some(2),
        )
        .await;
        assert!(
            b["counts"]["queued"].as_u64() > Some(0),
            "finished before a kill: {b}"
        );
        server.kill9();
        drop(server);
        let pool = sqlx::SqlitePool::connect(&db).await.unwrap();
        let held: i64 = sqlx::query_scalar(
            "SELECT count(*) FROM jobs WHERE parent_id = ? AND state = 'running'",
        )
        .bind(&id)
        .fetch_one(&pool)
        .await
        .unwrap();
        pool.close().await;
        server = Proc::serve(&dir, 1);
        if held >= 2 {
            mid_chunk += 1;
            break;
        }
    }
    assert_eq!(mid_chunk, 1, "no kill landed while a chunk was in flight");

    let t0 = Instant::now();
    let done = loop {
        let b = get(&client, format!("{}/v1/batches/{id}?wait=5", server.base())).await;
        if b["state"] != "running" && b["state"] != "queued" {
            break b;
        }
        assert!(t0.elapsed() < Duration::from_secs(300), "{b}");
    };
    assert_eq!(
        done["counts"]["succeeded"].as_u64(),
        Some(count as u64),
        "{}",
        done["counts"]
    );
    let killed = metrics_without_ids(&client, server.base(), &id).await;
    // The same study on the same server, never interrupted.
    let (_, again) = post(
        &client,
        format!("{}/v1/batches", server.base()),
        &study,
        None,
    )
    .await;
    let again = again["id"].as_str().unwrap().to_string();
    loop {
        let b = get(
            &client,
            format!("{}/v1/batches/{again}?wait=5", server.base()),
        )
        .await;
        if b["state"] == "succeeded" {
            break;
        }
        assert!(t0.elapsed() < Duration::from_secs(600), "{b}");
    }
    assert_eq!(
        killed,
        metrics_without_ids(&client, server.base(), &again).await
    );
    // Each child ended once: one summary, and at most the interrupted attempt before it.
    let pool = sqlx::SqlitePool::connect(&db).await.unwrap();
    let (rerun, most): (i64, i64) = sqlx::query_as(
        "SELECT count(*) FILTER (WHERE attempts > 1), max(attempts) FROM jobs WHERE parent_id = ?",
    )
    .bind(&id)
    .fetch_one(&pool)
    .await
    .unwrap();
    assert!(rerun >= 2, "the killed chunk's children ran again: {rerun}");
    assert!(most <= 6, "{most}");
}

on_both_stores!(
    report_scenarios_over_http_match_quadsim_run,
    a_graceful_stop_releases_the_running_job_to_the_queue,
);

/// The resident set of process `pid`, and its peak, in KiB (Linux `/proc`).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn resident_kib(pid: u32) -> (u64, u64) {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let field = |name: &str| -> u64 {
        let line = status.lines().find(|l| l.starts_with(name)).unwrap();
        line.split_whitespace().nth(1).unwrap().parse().unwrap()
    };
    (field("VmRSS:"), field("VmHWM:"))
}

/// A report of a long run reads the whole result and frees it at the end; the last render
/// slot given back returns that memory to the system, so the server's resident set after
/// the report is back near where it was before, not near its peak (glibc kept it: at
/// `7f60f31`, 453–512 MiB resident after reports of a 10⁶-row run, from 58 MiB, and
/// three quarters of what reports of this test's run took).
#[cfg(all(target_os = "linux", target_env = "gnu"))]
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_report_gives_its_memory_back_once_it_is_done() {
    let dir = scratch("process-report-memory");
    let client = reqwest::Client::new();
    let server = Proc::serve(&dir, 1);
    let mut s = short_scenario("report-memory");
    // 3·10⁵ rows: a report that reads ≈ 150 MiB.
    s["simulation"]["duration_s"] = json!(300.0);
    s["simulation"]["output_rate_hz"] = json!(1000.0);
    let (status, job) = post(
        &client,
        format!("{}/v1/jobs", server.base()),
        &s,
        Some("wait=60"),
    )
    .await;
    assert_eq!((status, &job["state"]), (200, &json!("succeeded")), "{job}");
    let id = job["id"].as_str().unwrap();
    let (before, _) = resident_kib(server.pid());
    for _ in 0..2 {
        let r = client
            .get(format!("{}/v1/jobs/{id}/report", server.base()))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
        assert!(r.bytes().await.unwrap().len() > 10_000);
    }
    // The trim runs on the blocking pool once the slot is back.
    let t0 = Instant::now();
    let (after, peak) = loop {
        let (after, peak) = resident_kib(server.pid());
        let retained = after.saturating_sub(before);
        if retained * 2 < peak - before || t0.elapsed() > Duration::from_secs(5) {
            break (after, peak);
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    };
    assert!(
        peak - before > 64 * 1024,
        "the report read its run: {before} → peak {peak} KiB"
    );
    // What stays is live: SQLite's page caches, 16 MiB per connection, filled by reading
    // the 28 MB result (measured 27–82 of ≈ 270 MiB; before the trim, 180–210).
    assert!(
        (after.saturating_sub(before)) * 2 < peak - before,
        "kept {after} KiB after the reports, from {before} KiB before and {peak} KiB at the peak"
    );
}
