//! Many processes on one PostgreSQL (skipped, with a notice, unless `QUADSIM_TEST_PG_URL`
//! is set): worker processes share a queue with exactly one result per job; a worker
//! killed with SIGKILL loses its job to another; a cancel reaches another process within
//! a second; a worker killed holding a chunk of a batch's children loses none and none ends
//! twice; an API replica restarted mid-batch loses nothing; replicas started together
//! run each migration once.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use serde_json::{Value, json};

use crate::support::{
    Proc, chunked_study, get, metrics_without_ids, pg_schema_url, poll_until, post, short_scenario,
};

fn worker(url: &str, lease_s: &str) -> Proc {
    Proc::spawn(
        &[
            "worker",
            "--database-url",
            url,
            "--workers",
            "1",
            "--lease-s",
            lease_s,
            "--drain-timeout-s",
            "1",
        ],
        "quadsim worker running",
    )
}

fn api(url: &str) -> Proc {
    Proc::spawn(
        &[
            "serve",
            "--addr",
            "127.0.0.1:0",
            "--database-url",
            url,
            "--workers",
            "0",
        ],
        "quadsim listening",
    )
}

/// A scenario of about `seconds` of wall time in a test build (1 Hz output).
fn busy_scenario(name: &str, sim_s: f64) -> Value {
    let mut v = short_scenario(name);
    v["simulation"]["duration_s"] = json!(sim_s);
    v["simulation"]["output_rate_hz"] = json!(1.0);
    v
}

async fn db(url: &str) -> sqlx::PgPool {
    sqlx::PgPool::connect(url).await.unwrap()
}

async fn wait_batch(client: &reqwest::Client, base: &str, id: &str, limit: Duration) -> Value {
    let t0 = Instant::now();
    loop {
        let b = get(client, format!("{base}/v1/batches/{id}?wait=5")).await;
        if matches!(
            b["state"].as_str(),
            Some("succeeded" | "failed" | "cancelled")
        ) {
            return b;
        }
        assert!(t0.elapsed() < limit, "batch not finished: {b}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn three_worker_processes_share_200_jobs_with_one_result_each() {
    let Some(url) = pg_schema_url("replicas_share").await else {
        return;
    };
    let api = api(&url);
    let workers: Vec<Proc> = (0..3).map(|_| worker(&url, "10")).collect();
    let client = reqwest::Client::new();
    let scenarios: Vec<Value> = (0..200)
        .map(|i| busy_scenario(&format!("share-{i}"), 20.0))
        .collect();
    let (status, batch) = post(
        &client,
        format!("{}/v1/batches", api.base()),
        &json!({ "scenarios": scenarios }),
        None,
    )
    .await;
    assert_eq!(status, 202, "{batch}");
    let id = batch["id"].as_str().unwrap();
    let done = wait_batch(&client, api.base(), id, Duration::from_secs(300)).await;
    assert_eq!(done["counts"]["succeeded"], 200, "{done}");

    let pool = db(&url).await;
    let results: i64 = sqlx::query_scalar(
        "SELECT count(*) FROM results r JOIN jobs j ON j.id = r.job_id WHERE j.parent_id = $1",
    )
    .bind(id)
    .fetch_one(&pool)
    .await
    .unwrap();
    assert_eq!(results, 200, "exactly one result per job");
    let max_attempts: i64 =
        sqlx::query_scalar("SELECT max(attempts) FROM jobs WHERE parent_id = $1")
            .bind(id)
            .fetch_one(&pool)
            .await
            .unwrap();
    assert_eq!(max_attempts, 1, "no job ran twice");
    // Every process took a share (worker names are `PID-INDEX`).
    let owners: Vec<String> =
        sqlx::query_scalar("SELECT lease_owner FROM jobs WHERE parent_id = $1")
            .bind(id)
            .fetch_all(&pool)
            .await
            .unwrap();
    let mut per_pid: HashMap<String, usize> = HashMap::new();
    for o in owners {
        *per_pid
            .entry(o.split('-').next().unwrap().to_string())
            .or_default() += 1;
    }
    for w in &workers {
        let n = per_pid.get(&w.pid().to_string()).copied().unwrap_or(0);
        assert!(n > 0, "worker {} ran nothing: {per_pid:?}", w.pid());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_killed_worker_loses_its_job_to_another_and_cancel_crosses_processes() {
    let Some(url) = pg_schema_url("replicas_kill").await else {
        return;
    };
    let api = api(&url);
    let client = reqwest::Client::new();
    let pool = db(&url).await;
    let mut first = worker(&url, "1");
    let (status, job) = post(
        &client,
        format!("{}/v1/jobs", api.base()),
        &busy_scenario("killed-mid-job", 2000.0),
        None,
    )
    .await;
    assert_eq!(status, 202);
    let id = job["id"].as_str().unwrap().to_string();
    let url_of = |id: &str| format!("{}/v1/jobs/{id}", api.base());
    poll_until(&client, &url_of(&id), Duration::from_secs(20), |j| {
        j["state"] == "running"
    })
    .await;
    let holder: String = sqlx::query_scalar("SELECT lease_owner FROM jobs WHERE id = $1")
        .bind(&id)
        .fetch_one(&pool)
        .await
        .unwrap();
    assert!(holder.starts_with(&format!("{}-", first.pid())));
    first.kill9();
    let second = worker(&url, "1");
    let t0 = Instant::now();
    let done = loop {
        let j = get(&client, format!("{}/v1/jobs/{id}?wait=5", api.base())).await;
        if j["state"] == "succeeded" {
            break j;
        }
        assert!(
            matches!(j["state"].as_str(), Some("queued" | "running")),
            "{j}"
        );
        assert!(t0.elapsed() < Duration::from_secs(120), "{j}");
    };
    assert_eq!(done["attempts"], 2, "ran again once, on the other worker");
    let holder: String = sqlx::query_scalar("SELECT lease_owner FROM jobs WHERE id = $1")
        .bind(&id)
        .fetch_one(&pool)
        .await
        .unwrap();
    assert!(holder.starts_with(&format!("{}-", second.pid())));
    let r = client
        .get(format!("{}/v1/jobs/{id}/result?format=parquet", api.base()))
        .send()
        .await
        .unwrap();
    assert_eq!(r.status().as_u16(), 200);

    // A cancel sent to the API process reaches the job running in the worker process.
    let (_, long) = post(
        &client,
        format!("{}/v1/jobs", api.base()),
        &busy_scenario("cancelled-elsewhere", 9_999.0),
        None,
    )
    .await;
    let long_id = long["id"].as_str().unwrap().to_string();
    poll_until(&client, &url_of(&long_id), Duration::from_secs(20), |j| {
        j["state"] == "running"
    })
    .await;
    let t0 = Instant::now();
    let (status, _) = post(
        &client,
        format!("{}/v1/jobs/{long_id}/cancel", api.base()),
        &json!({}),
        None,
    )
    .await;
    assert!(status < 300, "cancel: {status}");
    loop {
        let j = get(&client, format!("{}/v1/jobs/{long_id}", api.base())).await;
        if j["state"] == "cancelled" {
            break;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(1),
            "not cancelled in 1 s: {j}"
        );
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
}

/// Two worker processes claim a batch's children in chunks; one is SIGKILLed while it
/// holds a chunk (seen in the database: several children `running` under its lease). The
/// other goes on, the dead chunk's lease expires and its children run again: every child
/// ends once, succeeded, and the metrics are those of the same study never interrupted.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worker_killed_mid_chunk_loses_no_child_and_none_ends_twice() {
    let Some(url) = pg_schema_url("replicas_chunk").await else {
        return;
    };
    let api = api(&url);
    let pool = db(&url).await;
    let client = reqwest::Client::new();
    let count = 1500;
    let study = chunked_study(count);
    let mut workers = vec![worker(&url, "2"), worker(&url, "2")];
    let (status, batch) = post(&client, format!("{}/v1/batches", api.base()), &study, None).await;
    assert_eq!(status, 202, "{batch}");
    let id = batch["id"].as_str().unwrap().to_string();
    let mut killed = None;
    let t0 = Instant::now();
    while killed.is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "no chunk of two or more seen"
        );
        // The holder of the largest chunk in flight, by its process id.
        let held: Option<(String, i64)> = sqlx::query_as(
            "SELECT lease_owner, count(*) FROM jobs WHERE parent_id = $1 AND state = 'running' \
             GROUP BY lease_owner, lease ORDER BY count(*) DESC LIMIT 1",
        )
        .bind(&id)
        .fetch_optional(&pool)
        .await
        .unwrap();
        if let Some((owner, n)) = held
            && n >= 2
            && let Some(w) = workers
                .iter_mut()
                .find(|w| owner.starts_with(&format!("{}-", w.pid())))
        {
            w.kill9();
            // Mid-chunk if the dead process's rows are still there, unsettled.
            let left: i64 = sqlx::query_scalar(
                "SELECT count(*) FROM jobs WHERE parent_id = $1 AND state = 'running' \
                 AND lease_owner = $2",
            )
            .bind(&id)
            .bind(&owner)
            .fetch_one(&pool)
            .await
            .unwrap();
            let pid = w.pid();
            workers.retain(|w| w.pid() != pid);
            workers.push(worker(&url, "2"));
            if left >= 2 {
                killed = Some(left);
            }
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let done = wait_batch(&client, api.base(), &id, Duration::from_secs(300)).await;
    assert_eq!(
        done["counts"]["succeeded"].as_u64(),
        Some(count as u64),
        "{}",
        done["counts"]
    );
    let (rerun, results): (i64, i64) = sqlx::query_as(
        "SELECT count(*) FILTER (WHERE attempts > 1), count(summary) FROM jobs WHERE parent_id = $1",
    )
    .bind(&id)
    .fetch_one(&pool)
    .await
    .unwrap();
    assert!(
        rerun >= killed.unwrap(),
        "the dead chunk ran again: {rerun} < {killed:?}"
    );
    assert_eq!(results, count as i64, "one summary per child");
    let interrupted = metrics_without_ids(&client, api.base(), &id).await;
    let (_, again) = post(&client, format!("{}/v1/batches", api.base()), &study, None).await;
    let again = again["id"].as_str().unwrap().to_string();
    wait_batch(&client, api.base(), &again, Duration::from_secs(300)).await;
    assert_eq!(
        interrupted,
        metrics_without_ids(&client, api.base(), &again).await
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_api_replica_restarted_mid_batch_loses_nothing() {
    let Some(url) = pg_schema_url("replicas_restart").await else {
        return;
    };
    let mut first = api(&url);
    let _worker = worker(&url, "10");
    let client = reqwest::Client::new();
    let scenarios: Vec<Value> = (0..12)
        .map(|i| busy_scenario(&format!("restart-{i}"), 300.0))
        .collect();
    let (status, batch) = post(
        &client,
        format!("{}/v1/batches", first.base()),
        &json!({ "scenarios": scenarios }),
        None,
    )
    .await;
    assert_eq!(status, 202);
    let id = batch["id"].as_str().unwrap().to_string();
    let b = poll_until(
        &client,
        &format!("{}/v1/batches/{id}", first.base()),
        Duration::from_secs(60),
        |b| b["counts"]["succeeded"].as_u64() >= Some(1),
    )
    .await;
    assert!(
        b["counts"]["queued"].as_u64() >= Some(1),
        "restart mid-batch: {b}"
    );
    first.kill9();
    let second = api(&url);
    let done = wait_batch(&client, second.base(), &id, Duration::from_secs(180)).await;
    assert_eq!(done["counts"]["succeeded"], 12, "{done}");
    assert_eq!(done["jobs"].as_array().unwrap().len(), 12);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn replicas_started_together_migrate_once() {
    let Some(url) = pg_schema_url("replicas_migrate").await else {
        return;
    };
    // Started together on an empty schema: both race for the migration lock.
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| api(&url));
        let b = s.spawn(|| api(&url));
        (a.join().unwrap(), b.join().unwrap())
    });
    let applied = (
        a.logged("database migration applied"),
        b.logged("database migration applied"),
    );
    assert!(
        applied == (4, 0) || applied == (0, 4),
        "one replica applied every migration, the other none: {applied:?}"
    );
    let pool = db(&url).await;
    let versions: Vec<i64> =
        sqlx::query_scalar("SELECT version FROM quadsim_migrations ORDER BY version")
            .fetch_all(&pool)
            .await
            .unwrap();
    assert_eq!(versions, vec![1, 2, 3, 4]);
    let client = reqwest::Client::new();
    for p in [&a, &b] {
        let r = client
            .get(format!("{}/readyz", p.base()))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 200, "both replicas ready");
    }
}
