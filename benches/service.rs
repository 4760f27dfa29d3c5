//! Service benchmarks (issue 3), recorded in BENCHMARKS.md. Run with
//! `cargo bench --bench service` (release profile; `-- throughput`, `-- latency` or
//! `-- encode` runs one part).
//!
//! - **throughput**: jobs per second end to end (HTTP submit → worker → SQLite result)
//!   with 2 workers, for a 1 s and the report's 50 s scenario, against the core's own
//!   speed on the same 2 threads (the same runs to a no-op observer).
//! - **latency**: p50/p99 of `POST /v1/jobs` and `GET /v1/jobs/{id}` from 100 concurrent
//!   clients while both workers are busy with long jobs.
//! - **encode**: size and encode time of the 50 s result as Parquet (what the worker
//!   stores) and as columnar JSON (what `GET …/result` builds from it).
//! - **plots**: every figure and the HTML report of the 50 s APF run at 100 Hz.
//! - **queue**: jobs/s and submit-to-running latency, embedded store with 1/2/4 worker
//!   threads against PostgreSQL with 1/2/4 `quadsim worker` processes (PostgreSQL from
//!   `QUADSIM_BENCH_PG_URL` or `QUADSIM_TEST_PG_URL`; skipped without either).
//!
//! - **study**: one `POST /v1/batches` of 10 000 Monte Carlo draws (report-4 cut to 1 s,
//!   `keep: summary`) end to end with 2 workers on SQLite (in this process, and as a
//!   `quadsim serve` process of its own, with its simulation threads' CPU and run-queue
//!   wait from `/proc/…/schedstat`; again with a single job POSTed every 20 ms beside it,
//!   for its latency), on PostgreSQL with two `quadsim worker`
//!   processes, and through `quadsim batch` on 2 threads, each against the core on the
//!   same 2 threads; 1 000 draws of 10 s that keep their samples against collect +
//!   Parquet on 2 threads; stored bytes per job.
//!
//! The server runs in this process on its own runtime (2 threads, as `quadsim serve` on
//! this machine); clients run on another runtime. Everything shares the machine's 2 cores,
//! which is the point of the latency part: the simulation must not starve the API.
#![allow(
    clippy::disallowed_methods,
    reason = "the load generators and pollers are plain threads that pace themselves"
)]
#![allow(clippy::print_stdout, missing_docs)]

use std::ops::ControlFlow;
use std::sync::Arc;
use std::time::{Duration, Instant};

use quadsim::output::{write_parquet, write_run_json};
use quadsim::plot::report::run_report;
use quadsim::plot::{FIGURES, RunData, figure};
use quadsim::runner::run_collect;
use quadsim::scenario::parse;
use quadsim::server::{ServeArgs, start};
use quadsim_core::{ResourceLimits, Sample, run};
use serde_json::Value;

const REPORT_4: &str = include_str!("../scenarios/report-4-geometric.json");

fn with_duration(text: &str, duration_s: f64) -> Value {
    let mut v: Value = serde_json::from_str(text).expect("scenario JSON");
    v["simulation"]["duration_s"] = duration_s.into();
    v
}

fn serve_args(dir: &std::path::Path, workers: usize) -> ServeArgs {
    let mut a = ServeArgs::embedded(dir, workers);
    a.backend.drain_timeout_s = 1;
    a.max_queued_jobs = 100_000;
    a.retention_days = 0;
    a
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("quadsim-bench-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// The core's own speed: `jobs` runs of `scenario` split over 2 threads, no-op observer.
fn core_jobs_per_s(scenario: &Value, jobs: usize) -> (f64, f64) {
    let bytes = serde_json::to_vec(scenario).expect("json");
    let (_, sc) = parse(&bytes, &ResourceLimits::default()).expect("valid scenario");
    let sc = Arc::new(sc);
    let t0 = Instant::now();
    let threads: Vec<_> = (0..2)
        .map(|k| {
            let sc = Arc::clone(&sc);
            std::thread::spawn(move || {
                let mut steps = 0;
                for _ in (k..jobs).step_by(2) {
                    let mut noop = |_: &Sample| ControlFlow::Continue(());
                    steps += run(&sc, &mut noop).metrics.steps;
                }
                steps
            })
        })
        .collect();
    let steps: u64 = threads.into_iter().map(|t| t.join().expect("thread")).sum();
    let dt = t0.elapsed().as_secs_f64();
    (jobs as f64 / dt, steps as f64 / dt)
}

/// The same runs as the worker does them (collect every sample, encode Parquet), no HTTP
/// and no store: splits the overhead into "results" and "service".
fn collect_encode_jobs_per_s(scenario: &Value, jobs: usize) -> f64 {
    let bytes = serde_json::to_vec(scenario).expect("json");
    let parsed = Arc::new(parse(&bytes, &ResourceLimits::default()).expect("valid scenario"));
    let t0 = Instant::now();
    let threads: Vec<_> = (0..2)
        .map(|k| {
            let parsed = Arc::clone(&parsed);
            std::thread::spawn(move || {
                for _ in (k..jobs).step_by(2) {
                    // As the worker does it: Parquet written while the run goes.
                    let (_, _, p) = quadsim::runner::run_parquet(
                        quadsim::runner::meta_for(&parsed.0, &parsed.1, parsed.0.canonical_json()),
                        &parsed.1,
                        Vec::new(),
                        |_| ControlFlow::Continue(()),
                    )
                    .expect("parquet");
                    std::hint::black_box(p);
                }
            })
        })
        .collect();
    for t in threads {
        t.join().expect("thread");
    }
    jobs as f64 / t0.elapsed().as_secs_f64()
}

async fn service_jobs_per_s(
    client: &reqwest::Client,
    base: &str,
    scenario: &Value,
    jobs: usize,
) -> f64 {
    let body = serde_json::to_vec(scenario).expect("json");
    let t0 = Instant::now();
    // 32 submitters in flight, as a batch script with a connection pool would.
    let next = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut tasks = Vec::new();
    for _ in 0..32 {
        let (client, base, body, next) = (
            client.clone(),
            base.to_string(),
            body.clone(),
            Arc::clone(&next),
        );
        tasks.push(tokio::spawn(async move {
            let mut ids = Vec::new();
            while next.fetch_add(1, std::sync::atomic::Ordering::Relaxed) < jobs {
                let v = post_job(&client, &base, &body).await;
                ids.push(v["id"].as_str().expect("id").to_string());
            }
            for id in ids {
                wait_succeeded(&client, &format!("{base}/v1/jobs/{id}")).await;
            }
        }));
    }
    for t in tasks {
        t.await.expect("task");
    }
    jobs as f64 / t0.elapsed().as_secs_f64()
}

/// Jobs per second through `POST /v1/batches`: `jobs` runs of `scenario` as batches of
/// 1 000 (a gain sweep over `controller.kp`, every job distinct), one client per batch
/// long-polling `GET /v1/batches/{id}?wait=30` as a gain-study script does.
async fn batch_jobs_per_s(
    client: &reqwest::Client,
    base: &str,
    scenario: &Value,
    jobs: usize,
) -> f64 {
    const PER_BATCH: usize = 1000;
    let t0 = Instant::now();
    let mut tasks = Vec::new();
    for b in 0..jobs.div_ceil(PER_BATCH) {
        let n = PER_BATCH.min(jobs - b * PER_BATCH);
        let kp: Vec<Value> = (0..n)
            .map(|i| {
                let k = 100.0 + (b * PER_BATCH + i) as f64 * 1e-3;
                serde_json::json!([k, k, k])
            })
            .collect();
        let body = serde_json::json!({
            "name": format!("bench-sweep-{b}"),
            "base": scenario,
            "sweep": { "controller.kp": kp },
        });
        let (client, base) = (client.clone(), base.to_string());
        tasks.push(tokio::spawn(async move {
            run_batch(&client, &base, &body).await;
        }));
    }
    for t in tasks {
        t.await.expect("task");
    }
    jobs as f64 / t0.elapsed().as_secs_f64()
}

/// Submits a batch document and long-polls it until it has succeeded; its id.
async fn run_batch(client: &reqwest::Client, base: &str, body: &Value) -> String {
    let id = submit_batch(client, base, body).await;
    wait_succeeded(client, &format!("{base}/v1/batches/{id}")).await;
    id
}

/// Submits a batch document; its id once accepted.
async fn submit_batch(client: &reqwest::Client, base: &str, body: &Value) -> String {
    let r = client
        .post(format!("{base}/v1/batches"))
        .header("content-type", "application/json")
        .body(serde_json::to_vec(body).expect("json"))
        .send()
        .await
        .expect("submit");
    assert_eq!(r.status().as_u16(), 202, "batch submit status");
    body_json(r).await["id"].as_str().expect("id").to_string()
}

/// Long-polls `url?wait=30` until its state is `succeeded` (panics on any other end).
async fn wait_succeeded(client: &reqwest::Client, url: &str) {
    loop {
        let r = client
            .get(format!("{url}?wait=30"))
            .send()
            .await
            .expect("get");
        let v = body_json(r).await;
        match v["state"].as_str() {
            Some("succeeded") => return,
            Some("queued" | "running") => {}
            other => panic!("{url} ended {other:?}"),
        }
    }
}

/// `POST /v1/jobs` with a JSON body; the job's view (the status must be 202).
async fn post_job(client: &reqwest::Client, base: &str, body: &[u8]) -> Value {
    let r = client
        .post(format!("{base}/v1/jobs"))
        .header("content-type", "application/json")
        .body(body.to_vec())
        .send()
        .await
        .expect("submit");
    assert_eq!(r.status().as_u16(), 202, "submit status");
    body_json(r).await
}

async fn body_json(r: reqwest::Response) -> Value {
    serde_json::from_slice(&r.bytes().await.expect("body")).expect("JSON body")
}

fn percentile(sorted: &[Duration], p: f64) -> Duration {
    if sorted.is_empty() {
        return Duration::ZERO;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn throughput(server_rt: &tokio::runtime::Runtime, client_rt: &tokio::runtime::Runtime) {
    println!("## throughput: 2 workers, report-4 (poly7 + geometric), 100 Hz samples");
    println!(
        "| scenario | jobs | core jobs/s (2 threads) | collect + Parquet jobs/s | service jobs/s | service / core | worker ms per job | largest WAL |"
    );
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    // QUADSIM_BENCH_ONLY=1s, "1s,batches" or 50s runs one row (to profile it alone).
    let only = std::env::var("QUADSIM_BENCH_ONLY").ok();
    for (label, duration_s, jobs, batched) in [
        ("1 s", 1.0, 3000, false),
        ("1 s, batches", 1.0, 3000, true),
        ("50 s", 50.0, 200, false),
    ] {
        if only
            .as_deref()
            .is_some_and(|o| o.replace(' ', "") != label.replace(' ', ""))
        {
            continue;
        }
        let scenario = with_duration(REPORT_4, duration_s);
        let (core, _) = core_jobs_per_s(&scenario, jobs);
        let collect = collect_encode_jobs_per_s(&scenario, jobs);
        let dir = scratch("throughput");
        let running = server_rt
            .block_on(start(&serve_args(&dir, 2)))
            .expect("server");
        let base = format!("http://{}", running.addr);
        let client = reqwest::Client::new();
        // The WAL's largest size while the jobs run (it is truncated past 64 MiB).
        let sampling = Arc::new(std::sync::atomic::AtomicBool::new(true));
        let sampler = {
            let (wal, sampling) = (dir.join("quadsim.sqlite3-wal"), Arc::clone(&sampling));
            std::thread::spawn(move || {
                let mut largest = 0u64;
                while sampling.load(std::sync::atomic::Ordering::Relaxed) {
                    largest = largest.max(std::fs::metadata(&wal).map_or(0, |m| m.len()));
                    std::thread::sleep(Duration::from_millis(50));
                }
                largest
            })
        };
        let service = if batched {
            client_rt.block_on(batch_jobs_per_s(&client, &base, &scenario, jobs))
        } else {
            client_rt.block_on(service_jobs_per_s(&client, &base, &scenario, jobs))
        };
        sampling.store(false, std::sync::atomic::Ordering::Relaxed);
        let largest_wal = sampler.join().expect("sampler");
        let metrics = client_rt.block_on(async {
            let r = client
                .get(format!("{base}/metrics"))
                .send()
                .await
                .expect("metrics");
            String::from_utf8(r.bytes().await.expect("body").to_vec()).expect("utf8")
        });
        let value = |name: &str| -> f64 {
            metrics
                .lines()
                .find_map(|l| l.strip_prefix(name)?.trim().parse().ok())
                .unwrap_or(f64::NAN)
        };
        let per_job_ms = 1e3 * value("quadsim_job_run_duration_seconds_sum")
            / value("quadsim_job_run_duration_seconds_count");
        server_rt.block_on(running.stop());
        let _ = std::fs::remove_dir_all(&dir);
        println!(
            "| {label} | {jobs} | {core:.1} | {collect:.1} | {service:.1} | {:.3} | {per_job_ms:.2} | {:.1} MB |",
            service / core,
            largest_wal as f64 / 1e6
        );
    }
}

/// 100 clients, each a POST then a GET of what it posted. `every`: each client starts a
/// pair on that schedule (open loop; latency counted from the scheduled start, so a late
/// send is not hidden), or `None`: back to back (closed loop, the server saturated).
fn latency(
    server_rt: &tokio::runtime::Runtime,
    client_rt: &tokio::runtime::Runtime,
    every: Option<Duration>,
) {
    const CLIENTS: usize = 100;
    const MEASURE: Duration = Duration::from_secs(10);
    let dir = scratch("latency");
    let running = server_rt
        .block_on(start(&serve_args(&dir, 2)))
        .expect("server");
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::builder()
        .pool_max_idle_per_host(CLIENTS)
        .build()
        .expect("client");
    let (posts, gets, busy_during) = client_rt.block_on(async {
        // Keep both workers busy for longer than the measurement: 80 jobs of 2 000 s
        // simulated (≈ 0.6 s of CPU each), sampled at 1 Hz so that storing their results
        // is not what is measured.
        let mut busy = with_duration(REPORT_4, 2000.0);
        busy["simulation"]["output_rate_hz"] = 1.0.into();
        let busy = serde_json::to_vec(&busy).expect("json");
        for _ in 0..80 {
            post_job(&client, &base, &busy).await;
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        let small = serde_json::to_vec(&with_duration(REPORT_4, 1.0)).expect("json");
        let stop_at = Instant::now() + MEASURE;
        let mut tasks = Vec::new();
        for k in 0..CLIENTS {
            let (client, base, small) = (client.clone(), base.clone(), small.clone());
            tasks.push(tokio::spawn(async move {
                let (mut posts, mut gets) = (Vec::new(), Vec::new());
                // Each client starts at its own phase of the period, as independent scripts
                // would; in lockstep, 100 clients are one burst of 100 every period.
                let phase = every.map_or(Duration::ZERO, |p| p * (k as u32) / (CLIENTS as u32));
                let mut schedule = every.map(|p| {
                    let mut i = tokio::time::interval_at(tokio::time::Instant::now() + phase, p);
                    i.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
                    i
                });
                while Instant::now() < stop_at {
                    let t = match schedule.as_mut() {
                        Some(i) => i.tick().await.into_std(),
                        None => Instant::now(),
                    };
                    let v = post_job(&client, &base, &small).await;
                    posts.push(t.elapsed());
                    let id = v["id"].as_str().expect("id").to_string();
                    let t = Instant::now();
                    let r = client
                        .get(format!("{base}/v1/jobs/{id}"))
                        .send()
                        .await
                        .expect("get");
                    assert_eq!(r.status().as_u16(), 200);
                    let _ = r.bytes().await.expect("body");
                    gets.push(t.elapsed());
                }
                (posts, gets)
            }));
        }
        let (mut posts, mut gets) = (Vec::new(), Vec::new());
        for t in tasks {
            let (p, g) = t.await.expect("task");
            posts.extend(p);
            gets.extend(g);
        }
        let r = client
            .get(format!("{base}/v1/jobs?state=running&page_size=10"))
            .send()
            .await
            .expect("list");
        let v = body_json(r).await;
        let busy_during = v["jobs"].as_array().map_or(0, Vec::len);
        (posts, gets, busy_during)
    });
    server_rt.block_on(running.stop());
    let _ = std::fs::remove_dir_all(&dir);
    let mode = match every {
        Some(p) => format!(
            "open loop, one POST + GET per client every {} ms",
            p.as_millis()
        ),
        None => "closed loop, back to back".to_string(),
    };
    println!(
        "## latency: {CLIENTS} clients for {} s, {mode}; both workers busy (running at the end: {busy_during})",
        MEASURE.as_secs()
    );
    println!("| request | count | per s | p50 ms | p99 ms | max ms |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for (label, mut d) in [("POST /v1/jobs", posts), ("GET /v1/jobs/{id}", gets)] {
        d.sort();
        println!(
            "| {label} | {} | {:.0} | {:.2} | {:.2} | {:.2} |",
            d.len(),
            d.len() as f64 / MEASURE.as_secs_f64(),
            ms(percentile(&d, 0.5)),
            ms(percentile(&d, 0.99)),
            ms(*d.last().unwrap_or(&Duration::ZERO))
        );
    }
}

/// Milliseconds since midnight of an RFC 3339 UTC time (same-day differences only).
fn ms_of_day(t: &str) -> i64 {
    let time = t.split('T').nth(1).unwrap_or("").trim_end_matches('Z');
    let mut parts = time.split(':');
    let h: i64 = parts.next().and_then(|x| x.parse().ok()).unwrap_or(0);
    let m: i64 = parts.next().and_then(|x| x.parse().ok()).unwrap_or(0);
    let s: f64 = parts.next().and_then(|x| x.parse().ok()).unwrap_or(0.0);
    (h * 3600 + m * 60) * 1000 + (s * 1000.0).round() as i64
}

/// A fresh schema in the benchmark database; the URL whose connections use it.
async fn pg_schema(base: &str, schema: &str) -> String {
    let admin = sqlx::PgPool::connect(base)
        .await
        .expect("benchmark database");
    sqlx::raw_sql(sqlx::AssertSqlSafe(format!(
        "DROP SCHEMA IF EXISTS {schema} CASCADE; CREATE SCHEMA {schema}"
    )))
    .execute(&admin)
    .await
    .expect("schema");
    admin.close().await;
    let sep = if base.contains('?') { '&' } else { '?' };
    format!("{base}{sep}options=-c%20search_path%3D{schema}")
}

/// Jobs/s and submit-to-running latency: the embedded store with N worker threads in the
/// server, and PostgreSQL with N `quadsim worker` processes beside an API-only server.
fn queue(server_rt: &tokio::runtime::Runtime, client_rt: &tokio::runtime::Runtime) {
    const JOBS: usize = 400;
    let pg = std::env::var("QUADSIM_BENCH_PG_URL")
        .or_else(|_| std::env::var("QUADSIM_TEST_PG_URL"))
        .ok();
    // 10 s of flight at 10 Hz: ≈ 3 ms of simulation, so the queue's own cost shows.
    let mut scenario = with_duration(REPORT_4, 10.0);
    scenario["simulation"]["output_rate_hz"] = 10.0.into();
    let body = serde_json::to_vec(&scenario).expect("json");
    println!(
        "## queue: {JOBS} jobs of 10 s simulated (10 Hz samples); then 100 submissions 20 ms apart to idle workers"
    );
    println!("| store | workers | jobs/s | submit→running p50 ms | p99 ms |");
    println!("| --- | --- | --- | --- | --- |");
    for backend in ["embedded", "postgres"] {
        if backend == "postgres" && pg.is_none() {
            println!("| postgres | — | skipped: set QUADSIM_BENCH_PG_URL | | |");
            continue;
        }
        for n in [1usize, 2, 4] {
            let dir = scratch("queue");
            let mut args = serve_args(&dir, n);
            let mut procs = Vec::new();
            if let Some(base) = pg.as_deref().filter(|_| backend == "postgres") {
                let url = client_rt.block_on(pg_schema(base, "bench_queue"));
                args.backend.database_url = Some(url.clone());
                args.backend.workers = Some(0);
                for _ in 0..n {
                    procs.push(
                        std::process::Command::new(env!("CARGO_BIN_EXE_quadsim"))
                            .args(["worker", "--workers", "1", "--database-url", &url])
                            .stderr(std::process::Stdio::null())
                            .spawn()
                            .expect("worker process"),
                    );
                }
            }
            let running = server_rt.block_on(start(&args)).expect("server");
            // Let worker processes connect and LISTEN before the clock starts.
            std::thread::sleep(Duration::from_millis(1500));
            let base = format!("http://{}", running.addr);
            let client = reqwest::Client::new();
            let rate = client_rt.block_on(service_jobs_per_s(&client, &base, &scenario, JOBS));
            let mut waits: Vec<i64> = client_rt.block_on(async {
                let mut ids = Vec::new();
                for _ in 0..100 {
                    let v = post_job(&client, &base, &body).await;
                    ids.push(v["id"].as_str().expect("id").to_string());
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                let mut waits = Vec::new();
                for id in ids {
                    let r = client
                        .get(format!("{base}/v1/jobs/{id}?wait=30"))
                        .send()
                        .await
                        .expect("get");
                    let v = body_json(r).await;
                    let (c, s) = (v["created_at"].as_str(), v["started_at"].as_str());
                    if let (Some(c), Some(s)) = (c, s) {
                        waits.push(ms_of_day(s) - ms_of_day(c));
                    }
                }
                waits
            });
            waits.sort_unstable();
            let pick = |p: f64| waits[((waits.len() as f64 - 1.0) * p).round() as usize];
            server_rt.block_on(running.stop());
            for mut p in procs {
                let _ = p.kill();
                let _ = p.wait();
            }
            let _ = std::fs::remove_dir_all(&dir);
            let what = if backend == "postgres" {
                "processes"
            } else {
                "threads"
            };
            println!(
                "| {backend} | {n} {what} | {rate:.0} | {} | {} |",
                pick(0.5),
                pick(0.99)
            );
        }
    }
}

/// Every figure and the report of the 50 s APF run at 100 Hz, from its stored Parquet
/// (as the service draws them). Target: all the run's figures under 50 ms.
fn plots() {
    const REPS: usize = 10;
    let text = include_str!("../scenarios/report-5-apf-hierarchical.json");
    let (file, sc) = parse(text.as_bytes(), &ResourceLimits::default()).expect("valid");
    let r = run_collect(&file, &sc, |_| ControlFlow::Continue(()));
    let parquet = write_parquet(&r.meta, &r.summary, r.trajectory.clone()).expect("parquet");
    let mut decode = Vec::new();
    let mut all = Vec::new();
    let mut page = Vec::new();
    let (mut figures, mut bytes) = (0, 0);
    for _ in 0..REPS {
        let t = Instant::now();
        let run = RunData::from_parquet("hierarchical", parquet.clone()).expect("read");
        decode.push(t.elapsed());
        let t = Instant::now();
        let drawn: Vec<String> = FIGURES
            .iter()
            .filter_map(|f| figure(f.name, std::slice::from_ref(&run)))
            .collect();
        (figures, bytes) = (drawn.len(), drawn.iter().map(String::len).sum::<usize>());
        all.push(t.elapsed());
        let t = Instant::now();
        std::hint::black_box(run_report(&run));
        page.push(t.elapsed());
    }
    let median = |mut v: Vec<Duration>| {
        v.sort();
        v[v.len() / 2]
    };
    println!(
        "## plots: report-5, 50 s at 100 Hz = {} rows (median of {REPS})",
        r.trajectory.len()
    );
    println!("| step | ms |");
    println!("| --- | --- |");
    println!("| read the stored Parquet | {:.2} |", ms(median(decode)));
    println!(
        "| all {figures} figures the run has ({} KB of SVG) | {:.2} |",
        bytes / 1000,
        ms(median(all))
    );
    println!(
        "| the HTML report (all figures + tables) | {:.2} |",
        ms(median(page))
    );
}

fn encode() {
    const REPS: usize = 30;
    let bytes = REPORT_4.as_bytes();
    let (file, sc) = parse(bytes, &ResourceLimits::default()).expect("valid");
    let r = run_collect(&file, &sc, |_| ControlFlow::Continue(()));
    let median = |mut v: Vec<Duration>| {
        v.sort();
        v[v.len() / 2]
    };
    let mut run_times = Vec::new();
    let mut collect_times = Vec::new();
    for _ in 0..REPS {
        let t = Instant::now();
        let mut noop = |_: &Sample| ControlFlow::Continue(());
        std::hint::black_box(run(&sc, &mut noop));
        run_times.push(t.elapsed());
        let t = Instant::now();
        std::hint::black_box(run_collect(&file, &sc, |_| ControlFlow::Continue(())));
        collect_times.push(t.elapsed());
    }
    let mut pq_times = Vec::new();
    let mut parquet = Vec::new();
    for _ in 0..REPS {
        let trajectory = r.trajectory.clone();
        let t = Instant::now();
        parquet = write_parquet(&r.meta, &r.summary, trajectory).expect("parquet");
        pq_times.push(t.elapsed());
    }
    let (mut fnv_times, mut etag_times) = (Vec::new(), Vec::new());
    for _ in 0..REPS {
        let t = Instant::now();
        std::hint::black_box(quadsim::hash::fnv1a64(&parquet));
        fnv_times.push(t.elapsed());
        let t = Instant::now();
        std::hint::black_box(quadsim::hash::etag_hash(&parquet));
        etag_times.push(t.elapsed());
    }
    let mut json_times = Vec::new();
    let mut json = Vec::new();
    for _ in 0..REPS {
        let t = Instant::now();
        json.clear();
        write_run_json(bytes::Bytes::from(parquet.clone()), &mut json).expect("json");
        json_times.push(t.elapsed());
    }
    println!(
        "## encode: report-4, 50 s at 100 Hz = {} rows × {} columns (median of {REPS})",
        r.trajectory.len(),
        r.trajectory.columns.len() + 1
    );
    println!(
        "one thread: core run to a no-op observer {:.2} ms, run collecting every sample {:.2} ms",
        ms(median(run_times.clone())),
        ms(median(collect_times.clone()))
    );
    println!(
        "ETag of the Parquet: FNV-1a byte by byte {:.3} ms, etag_hash {:.3} ms",
        ms(median(fnv_times)),
        ms(median(etag_times))
    );
    println!("| format | bytes | encode ms |");
    println!("| --- | --- | --- |");
    println!(
        "| Parquet (snappy; stored by the worker) | {} | {:.2} |",
        parquet.len(),
        ms(median(pq_times))
    );
    println!(
        "| columnar JSON (built from the stored Parquet per request) | {} | {:.2} |",
        json.len(),
        ms(median(json_times))
    );
    // The same for the 1 s run (101 rows): what a short job pays per file.
    let short = serde_json::to_vec(&with_duration(REPORT_4, 1.0)).expect("json");
    let (file, sc) = parse(&short, &ResourceLimits::default()).expect("valid");
    let r = run_collect(&file, &sc, |_| ControlFlow::Continue(()));
    let (mut run_times, mut pq_times) = (Vec::new(), Vec::new());
    for _ in 0..300 {
        let t = Instant::now();
        let mut noop = |_: &Sample| ControlFlow::Continue(());
        std::hint::black_box(run(&sc, &mut noop));
        run_times.push(t.elapsed());
        let trajectory = r.trajectory.clone();
        let t = Instant::now();
        parquet = write_parquet(&r.meta, &r.summary, trajectory).expect("parquet");
        pq_times.push(t.elapsed());
    }
    println!(
        "1 s run ({} rows): core run {:.3} ms, Parquet {} bytes in {:.3} ms (median of 300)",
        r.trajectory.len(),
        ms(median(run_times)),
        parquet.len(),
        ms(median(pq_times))
    );
}

/// `VmHWM` (peak resident set) of a process, KiB.
fn peak_rss_kib(pid: &str) -> Option<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
}

/// Current resident set of this process, KiB.
fn rss_kib() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("VmRSS:"))
                .and_then(|v| v.split_whitespace().next())
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// Resets this process's peak RSS to the current one (Linux `clear_refs` 5).
fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// A report-4 scenario of `rows` output rows at 1 kHz (dt 1 ms).
fn rows_scenario(rows: u64) -> Value {
    let mut v = with_duration(REPORT_4, (rows - 1) as f64 / 1000.0);
    v["simulation"]["output_rate_hz"] = 1000.0.into();
    v
}

/// Peak memory of what streams: the JSON of a 999 901-row result through the service
/// (one request, then three at once), and `quadsim run` at 50, 500 and 5 000 s with the
/// summary only, `--output x.parquet` and `--output x.json`.
fn memory(server_rt: &tokio::runtime::Runtime, client_rt: &tokio::runtime::Runtime) {
    let dir = scratch("memory");
    let running = server_rt
        .block_on(start(&serve_args(&dir, 1)))
        .expect("server");
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::builder()
        .timeout(Duration::from_secs(600))
        .build()
        .expect("client");
    let id = client_rt.block_on(async {
        let r = client
            .post(format!("{base}/v1/jobs"))
            .header("content-type", "application/json")
            .header("prefer", "wait=30")
            .body(rows_scenario(999_901).to_string())
            .send()
            .await
            .expect("submit");
        let job = body_json(r).await;
        let id = job["id"].as_str().expect("id").to_string();
        wait_succeeded(&client, &format!("{base}/v1/jobs/{id}")).await;
        id
    });
    let url = format!("{base}/v1/jobs/{id}/result");
    let parquet_bytes = client_rt.block_on(async {
        client
            .get(format!("{url}?format=parquet"))
            .send()
            .await
            .expect("parquet")
            .bytes()
            .await
            .expect("bytes")
            .len()
    });
    println!(
        "## memory: streamed JSON of a 999 901-row result (Parquet {:.1} MB)",
        parquet_bytes as f64 / 1e6
    );
    for concurrent in [1usize, 3] {
        let before = rss_kib();
        let reset = reset_peak_rss();
        let t0 = Instant::now();
        let sizes: Vec<usize> = client_rt.block_on(async {
            let gets: Vec<_> = (0..concurrent)
                .map(|_| {
                    let (client, url) = (client.clone(), url.clone());
                    tokio::spawn(async move {
                        let mut r = client.get(&url).send().await.expect("json");
                        let mut n = 0;
                        while let Some(chunk) = r.chunk().await.expect("chunk") {
                            n += chunk.len();
                        }
                        n
                    })
                })
                .collect();
            let mut sizes = Vec::new();
            for g in gets {
                sizes.push(g.await.expect("task"));
            }
            sizes
        });
        let took = t0.elapsed();
        let peak = peak_rss_kib("self").unwrap_or(0);
        println!(
            "{concurrent} request(s) at once: {:.1} MB of JSON each in {:.2} s; peak RSS growth {} (RSS before {:.0} MiB)",
            sizes[0] as f64 / 1e6,
            took.as_secs_f64(),
            if reset {
                format!("{:.1} MiB", peak.saturating_sub(before) as f64 / 1024.0)
            } else {
                "unknown (clear_refs refused)".to_string()
            },
            before as f64 / 1024.0
        );
    }
    server_rt.block_on(running.stop());

    println!("## memory: quadsim run (release), peak RSS of the process, report-4 at 100 Hz");
    let exe = env!("CARGO_BIN_EXE_quadsim");
    for seconds in [50.0f64, 500.0, 5000.0] {
        let rows = (seconds * 100.0) as u64 + 1;
        let file = dir.join(format!("s{seconds}.json"));
        std::fs::write(&file, with_duration(REPORT_4, seconds).to_string()).expect("scenario");
        for output in [None, Some("out.parquet"), Some("out.json")] {
            let mut cmd = std::process::Command::new(exe);
            cmd.arg("run")
                .arg(&file)
                .stdout(std::process::Stdio::null());
            if let Some(o) = output {
                cmd.arg("--output").arg(dir.join(o));
            }
            let t0 = Instant::now();
            let mut child = cmd.spawn().expect("quadsim run");
            let pid = child.id().to_string();
            let mut peak = 0;
            loop {
                if let Some(p) = peak_rss_kib(&pid) {
                    peak = peak.max(p);
                }
                if child.try_wait().expect("wait").is_some() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            let size = output
                .and_then(|o| std::fs::metadata(dir.join(o)).ok())
                .map_or(String::new(), |m| {
                    format!(", file {:.1} MB", m.len() as f64 / 1e6)
                });
            println!(
                "{seconds:>6} s ({rows} rows), {:<22} peak RSS {:>6.1} MiB, {:.2} s{size}",
                output.map_or("summary only".to_string(), |o| format!("--output {o}")),
                peak as f64 / 1024.0,
                t0.elapsed().as_secs_f64()
            );
        }
    }
}

/// A Monte Carlo study of `count` draws of the mass around `scenario`, keeping `keep`.
fn draws_body(scenario: &Value, count: usize, keep: &str) -> Value {
    serde_json::json!({
        "name": "bench-study",
        "base": scenario,
        "keep": keep,
        "draws": { "count": count, "seed": 1, "parameters": {
            "vehicle.mass_kg": { "type": "uniform", "low": 1.1, "high": 1.3 },
        } },
    })
}

/// Jobs/s of one batch through a server started with `args` (and whatever worker
/// processes are already running on its database); with `probe`, a single job POSTed
/// every 20 ms while the batch runs, whose POST latencies (p50, p99) come back too.
fn batch_through(
    server_rt: &tokio::runtime::Runtime,
    client_rt: &tokio::runtime::Runtime,
    args: &ServeArgs,
    body: &Value,
    probe: Option<&Value>,
) -> (f64, Option<(Duration, Duration)>) {
    let running = server_rt.block_on(start(args)).expect("server");
    if args.backend.database_url.is_some() {
        // Let worker processes connect and LISTEN before the clock starts.
        std::thread::sleep(Duration::from_millis(1500));
    }
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::new();
    let jobs = body["draws"]["count"].as_u64().expect("count") as f64;
    let out = client_rt.block_on(async {
        let sims_before = schedstat_ns(std::process::id(), "quadsim-sim");
        let t0 = Instant::now();
        let id = submit_batch(&client, &base, body).await;
        let submitted_s = t0.elapsed().as_secs_f64();
        // The probe starts once the batch is accepted: its latency is that of a POST
        // while the batch runs, not while the batch's own insert holds the write lock.
        let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let prober = probe.map(|p| {
            let (client, base, done) = (client.clone(), base.clone(), Arc::clone(&done));
            let body = serde_json::to_vec(p).expect("json");
            tokio::spawn(async move {
                let mut lat = Vec::new();
                while !done.load(std::sync::atomic::Ordering::Relaxed) {
                    let t = Instant::now();
                    post_job(&client, &base, &body).await;
                    lat.push(t.elapsed());
                    tokio::time::sleep(Duration::from_millis(20)).await;
                }
                lat
            })
        });
        wait_succeeded(&client, &format!("{base}/v1/batches/{id}")).await;
        let total_s = t0.elapsed().as_secs_f64();
        let rate = jobs / total_s;
        let sims = schedstat_ns(std::process::id(), "quadsim-sim");
        println!(
            "<!-- submission (expansion, validation, one insert) {submitted_s:.2} s of {total_s:.2} s; after it {:.0} jobs/s; simulation threads {:.3} ms on a CPU and {:.3} ms waiting for one, per job -->",
            jobs / (total_s - submitted_s),
            (sims.0 - sims_before.0) as f64 / 1e6 / jobs,
            (sims.1 - sims_before.1) as f64 / 1e6 / jobs,
        );
        done.store(true, std::sync::atomic::Ordering::Relaxed);
        if probe.is_none() && args.backend.database_url.is_none() {
            // What reading the batch's tables costs the server in memory (server and
            // client share this process: the client's copy of each body is counted too).
            // The first read also fills SQLite's page caches (16 MiB a connection); the
            // second shows what a read costs once they are warm.
            for table in [
                "metrics?format=parquet",
                "metrics?format=parquet",
                "metrics",
                "metrics",
                "summary",
                "summary?format=parquet",
            ] {
                let before = rss_kib();
                let reset = reset_peak_rss();
                let r = client
                    .get(format!("{base}/v1/batches/{id}/{table}"))
                    .send()
                    .await
                    .expect("table");
                let bytes = r.bytes().await.expect("body").len();
                let peak = peak_rss_kib("self").unwrap_or(0);
                if reset {
                    println!(
                        "<!-- {table}: {bytes} bytes, peak RSS +{} KiB over {before} KiB -->",
                        peak.saturating_sub(before)
                    );
                }
            }
        }
        let lat = match prober {
            Some(t) => {
                let mut l = t.await.expect("prober");
                l.sort_unstable();
                // Every latency, for pooling the runs of an A/B (a p99 of ≈ 150 POSTs is
                // their second largest).
                let all: Vec<String> = l.iter().map(|d| format!("{:.2}", ms(*d))).collect();
                println!("<!-- POST latencies ms ({}): {} -->", l.len(), all.join(" "));
                Some((percentile(&l, 0.5), percentile(&l, 0.99)))
            }
            None => None,
        };
        (rate, lat)
    });
    server_rt.block_on(running.stop());
    out
}

/// Nanoseconds on a CPU and waiting for one, summed over process `pid`'s threads whose
/// name starts with `prefix` (`/proc/PID/task/TID/schedstat`).
fn schedstat_ns(pid: u32, prefix: &str) -> (u64, u64) {
    let mut total = (0, 0);
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return total;
    };
    for t in tasks.flatten() {
        let comm = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !comm.starts_with(prefix) {
            continue;
        }
        let stat = std::fs::read_to_string(t.path().join("schedstat")).unwrap_or_default();
        let mut f = stat
            .split_whitespace()
            .map(|v| v.parse::<u64>().unwrap_or(0));
        total.0 += f.next().unwrap_or(0);
        total.1 += f.next().unwrap_or(0);
    }
    total
}

/// One batch through `quadsim serve` in a process of its own (2 workers, a fresh data
/// directory), end to end from the POST: jobs/s, and its simulation threads' (ms on a
/// CPU, ms waiting for one) over the run.
fn own_process_batch(client_rt: &tokio::runtime::Runtime, body: &Value) -> (f64, (f64, f64)) {
    let dir = scratch("study-own");
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let mut server = std::process::Command::new(env!("CARGO_BIN_EXE_quadsim"))
        .args([
            "serve",
            "--workers",
            "2",
            "--max-queued-jobs",
            "100000",
            "--addr",
        ])
        .arg(format!("127.0.0.1:{port}"))
        .arg("--data-dir")
        .arg(&dir)
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("quadsim serve");
    let base = format!("http://127.0.0.1:{port}");
    let client = reqwest::Client::new();
    let jobs = body["draws"]["count"].as_u64().expect("count") as f64;
    let out = client_rt.block_on(async {
        while client.get(format!("{base}/readyz")).send().await.is_err() {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let before = schedstat_ns(server.id(), "quadsim-sim");
        let t0 = Instant::now();
        let id = submit_batch(&client, &base, body).await;
        wait_succeeded(&client, &format!("{base}/v1/batches/{id}")).await;
        let rate = jobs / t0.elapsed().as_secs_f64();
        let after = schedstat_ns(server.id(), "quadsim-sim");
        let ms = |a: u64, b: u64| (a - b) as f64 / 1e6;
        (rate, (ms(after.0, before.0), ms(after.1, before.1)))
    });
    let _ = server.kill();
    let _ = server.wait();
    let _ = std::fs::remove_dir_all(&dir);
    out
}

/// The study part (issue 12): see the module doc.
fn study(server_rt: &tokio::runtime::Runtime, client_rt: &tokio::runtime::Runtime) {
    const JOBS: usize = 10_000;
    const SAMPLED: usize = 1_000;
    println!(
        "## study: draws of report-4, 2 workers; each ratio against the core (or collect + Parquet) on 2 threads in the same run"
    );
    println!("| path | jobs | jobs/s | baseline jobs/s | ratio | stored bytes per job |");
    println!("| --- | --- | --- | --- | --- | --- |");
    let scenario = with_duration(REPORT_4, 1.0);
    let body = draws_body(&scenario, JOBS, "summary");
    // The database file once its WAL is checkpointed into it: the WAL holds copies of
    // pages the file has too (counting both counted many pages twice).
    let stored = |dir: &std::path::Path| -> u64 {
        let file = dir.join("quadsim.sqlite3");
        client_rt.block_on(async {
            let url = format!("sqlite://{}", file.display());
            let pool = sqlx::SqlitePool::connect(&url).await.expect("data file");
            sqlx::query("PRAGMA wal_checkpoint(TRUNCATE)")
                .execute(&pool)
                .await
                .expect("checkpoint");
            pool.close().await;
        });
        std::fs::metadata(file).map_or(0, |m| m.len())
    };
    let row = |path: &str, jobs: usize, rate: f64, baseline: f64, bytes: Option<f64>| {
        println!(
            "| {path} | {jobs} × 1 s | {rate:.0} | {baseline:.0} | {:.3} | {} |",
            rate / baseline,
            bytes.map_or("—".to_string(), |b| format!("{b:.0}"))
        );
    };
    // Each service run sits between two core runs, and its ratio uses their mean: the
    // machine's speed drifts over a minute.
    let (core_a, _) = core_jobs_per_s(&scenario, JOBS);
    let dir = scratch("study");
    let (service, _) = batch_through(server_rt, client_rt, &serve_args(&dir, 2), &body, None);
    let bytes = stored(&dir) as f64 / JOBS as f64;
    let _ = std::fs::remove_dir_all(&dir);
    let (core_b, _) = core_jobs_per_s(&scenario, JOBS);
    row(
        "service (POST, 2 workers, SQLite)",
        JOBS,
        service,
        (core_a + core_b) / 2.0,
        Some(bytes),
    );

    // The same server as a process of its own (`quadsim serve`, as a user runs it), with
    // what its simulation threads did per job (their schedstat: on a CPU, and waiting for
    // one).
    let (own, sims) = own_process_batch(client_rt, &body);
    let (core_own, _) = core_jobs_per_s(&scenario, JOBS);
    row(
        "service as its own process (`quadsim serve`, 2 workers, SQLite)",
        JOBS,
        own,
        (core_b + core_own) / 2.0,
        None,
    );
    println!(
        "<!-- its simulation threads: {:.3} ms on a CPU and {:.3} ms waiting for one, per job -->",
        sims.0 / JOBS as f64,
        sims.1 / JOBS as f64
    );

    // The same with single jobs POSTed beside it: their latency while the batch runs.
    let dir = scratch("study-probe");
    let probe = with_duration(REPORT_4, 0.1);
    let (probed, lat) = batch_through(
        server_rt,
        client_rt,
        &serve_args(&dir, 2),
        &body,
        Some(&probe),
    );
    let _ = std::fs::remove_dir_all(&dir);
    let (core_c, _) = core_jobs_per_s(&scenario, JOBS);
    row(
        "the same, a POST /v1/jobs every 20 ms beside it",
        JOBS,
        probed,
        (core_b + core_c) / 2.0,
        None,
    );

    // PostgreSQL: an API-only server and two `quadsim worker` processes of one worker.
    let pg = std::env::var("QUADSIM_BENCH_PG_URL")
        .or_else(|_| std::env::var("QUADSIM_TEST_PG_URL"))
        .ok();
    let mut core_last = core_c;
    if let Some(pg) = pg {
        let url = client_rt.block_on(pg_schema(&pg, "bench_study"));
        let mut procs: Vec<std::process::Child> = (0..2)
            .map(|_| {
                std::process::Command::new(env!("CARGO_BIN_EXE_quadsim"))
                    .args(["worker", "--workers", "1", "--database-url", &url])
                    .stderr(std::process::Stdio::null())
                    .spawn()
                    .expect("worker process")
            })
            .collect();
        let dir = scratch("study-pg");
        let mut args = serve_args(&dir, 0);
        args.backend.database_url = Some(url);
        args.backend.workers = Some(0);
        let (on_pg, _) = batch_through(server_rt, client_rt, &args, &body, None);
        for p in &mut procs {
            let _ = p.kill();
            let _ = p.wait();
        }
        let _ = std::fs::remove_dir_all(&dir);
        let (core_d, _) = core_jobs_per_s(&scenario, JOBS);
        row(
            "service (2 `quadsim worker` processes, PostgreSQL)",
            JOBS,
            on_pg,
            (core_c + core_d) / 2.0,
            None,
        );
        core_last = core_d;
    } else {
        println!("| PostgreSQL | skipped: set QUADSIM_BENCH_PG_URL | | | | |");
    }

    let local_dir = scratch("study-local");
    let doc = local_dir.join("study.json");
    std::fs::write(&doc, serde_json::to_vec(&body).expect("json")).expect("write");
    let t0 = Instant::now();
    quadsim::batch::cmd_batch(&quadsim::batch::BatchArgs {
        summary_long: None,
        command: None,
        shard: None,
        dry_run: false,
        file: Some(doc),
        workers: Some(2),
        metrics: Some(local_dir.join("metrics.parquet")),
        summary: None,
        keep: None,
        samples_dir: None,
    })
    .expect("quadsim batch");
    let local = JOBS as f64 / t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&local_dir);
    let (core_e, _) = core_jobs_per_s(&scenario, JOBS);
    row(
        "quadsim batch (2 threads)",
        JOBS,
        local,
        (core_last + core_e) / 2.0,
        None,
    );

    // Samples kept: 1 000 draws of 10 s, against what a worker must compute anyway.
    let ten = with_duration(REPORT_4, 10.0);
    let sampled = draws_body(&ten, SAMPLED, "samples");
    let collect_a = collect_encode_jobs_per_s(&ten, SAMPLED);
    let dir = scratch("study-samples");
    let (kept, _) = batch_through(server_rt, client_rt, &serve_args(&dir, 2), &sampled, None);
    let bytes = stored(&dir) as f64 / SAMPLED as f64;
    let _ = std::fs::remove_dir_all(&dir);
    let collect_b = collect_encode_jobs_per_s(&ten, SAMPLED);
    println!(
        "| service, keep: samples (baseline: collect + Parquet) | {SAMPLED} × 10 s | {kept:.0} | {:.0} | {:.3} | {bytes:.0} |",
        (collect_a + collect_b) / 2.0,
        kept / ((collect_a + collect_b) / 2.0)
    );
    if let Some((p50, p99)) = lat {
        println!(
            "\nPOST /v1/jobs while the {JOBS}-job batch runs: p50 {:.2} ms, p99 {:.2} ms",
            ms(p50),
            ms(p99)
        );
    }
}

fn main() {
    // `cargo bench` passes `--bench`; any other argument picks parts.
    let parts: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    let want = |p: &str| parts.is_empty() || parts.iter().any(|a| a == p);
    let server_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("server-rt")
        .enable_all()
        .build()
        .expect("runtime");
    let client_rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("client-rt")
        .enable_all()
        .build()
        .expect("runtime");
    if want("encode") {
        encode();
    }
    if want("throughput") {
        throughput(&server_rt, &client_rt);
    }
    if want("study") {
        study(&server_rt, &client_rt);
    }
    if want("plots") {
        plots();
    }
    if want("queue") {
        queue(&server_rt, &client_rt);
    }
    if want("memory") {
        memory(&server_rt, &client_rt);
    }
    if want("latency") {
        // 100 clients × 5 pairs/s = 1 000 requests/s, far above a lab's scripts.
        latency(&server_rt, &client_rt, Some(Duration::from_millis(200)));
        latency(&server_rt, &client_rt, None);
    }
}
