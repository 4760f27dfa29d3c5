//! The embedded store on a full disk, for real: a small tmpfs (CI runs as root; elsewhere
//! these tests say SKIPPED and pass), filled to the last byte. Writes answer 507 and
//! readiness says so; reads keep working; the service starts on a full disk; a claim whose
//! commit fails hands no job to a worker, and nothing is counted that did not happen;
//! space freed is used again; readiness agrees with writability, and a disk freed by less
//! than the store needs stays refused (not half-working) until enough is freed, then
//! recovers without a restart (the disk reserve, `store::reserve`).

use std::path::{Path, PathBuf};
use std::time::Duration;

use quadsim::store::{SqliteStore, Store, StoreOptions};
use serde_json::Value;

use crate::support::{Reply, TestApp, scratch, short_scenario, test_app_on};

/// A tmpfs mounted on a scratch directory; unmounted when dropped.
struct Tmpfs {
    dir: PathBuf,
}

impl Tmpfs {
    fn mount(test: &str, mib: u32) -> Option<Tmpfs> {
        let dir = scratch(test);
        let ok = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={mib}m"), "tmpfs"])
            .arg(&dir)
            .stderr(std::process::Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED {test}: cannot mount a tmpfs here (needs root, as CI has)"
            );
            return None;
        }
        Some(Tmpfs { dir })
    }

    /// Fills the file system to its last byte.
    fn fill(&self) {
        use std::io::Write;
        let mut f = std::fs::File::create(self.dir.join("filler")).unwrap();
        for size in [1 << 20, 4096, 1] {
            let chunk = vec![0u8; size];
            while f.write_all(&chunk).is_ok() {}
        }
        let _ = f.sync_all();
    }

    fn free(&self) {
        std::fs::remove_file(self.dir.join("filler")).unwrap();
    }

    /// Frees `bytes` of the filler only.
    fn free_some(&self, bytes: u64) {
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open(self.dir.join("filler"))
            .unwrap();
        let len = f.metadata().unwrap().len();
        f.set_len(len.saturating_sub(bytes)).unwrap();
        f.sync_all().unwrap();
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg("-l")
            .arg(&self.dir)
            .status();
    }
}

async fn sqlite(dir: &Path) -> (SqliteStore, Store) {
    let s = SqliteStore::open(dir, StoreOptions::default())
        .await
        .unwrap();
    (s.clone(), Store::Sqlite(s))
}

fn problem_type(r: &Reply) -> String {
    r.json()["type"].as_str().unwrap_or_default().to_string()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn writes_get_507_readiness_fails_reads_work_and_freed_space_is_used() {
    let Some(fs) = Tmpfs::mount("disk-full-api", 24) else {
        return;
    };
    let (sqlite, store) = sqlite(&fs.dir.join("data")).await;
    let app = test_app_on(store, 1, |_| {}, None);
    let done = app
        .post_json(
            "/v1/jobs",
            &short_scenario("before"),
            &[("prefer", "wait=30")],
        )
        .await;
    assert_eq!(done.status, 200);
    let id = done.json()["id"].as_str().unwrap().to_string();
    // An empty WAL, then no byte left: the next write has nowhere to go.
    sqlite.truncate_wal().await.unwrap();
    fs.fill();

    let r = app
        .post_json("/v1/jobs", &short_scenario("full"), &[])
        .await;
    assert_eq!(r.status, 507, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(
        problem_type(&r),
        "tag:quadsim,2026:problem/insufficient-storage"
    );
    let ready = app.get("/readyz").await;
    assert_eq!(ready.status, 503);
    assert_eq!(ready.json()["checks"]["store"], "full");
    assert_eq!(app.get(&format!("/v1/jobs/{id}")).await.status, 200);
    let result = app
        .get(&format!("/v1/jobs/{id}/result?format=parquet"))
        .await;
    assert_eq!(result.status, 200);
    assert_eq!(&result.body[..4], b"PAR1");
    let metrics = String::from_utf8(app.get("/metrics").await.body).unwrap();
    assert!(metrics.contains("quadsim_store_writable 0"), "{metrics}");

    fs.free();
    assert_eq!(app.get("/readyz").await.status, 200);
    let r = app
        .post_json(
            "/v1/jobs",
            &short_scenario("after"),
            &[("prefer", "wait=30")],
        )
        .await;
    assert_eq!(r.status, 200);
    assert_eq!(r.json()["state"], "succeeded");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_starts_on_a_full_disk_and_serves_what_it_has() {
    let Some(fs) = Tmpfs::mount("disk-full-start", 24) else {
        return;
    };
    let data = fs.dir.join("data");
    let mut args = quadsim::server::ServeArgs::embedded(&data, 1);
    args.backend.drain_timeout_s = 1;
    let running = quadsim::server::start(&args).await.unwrap();
    let base = format!("http://{}", running.addr);
    let client = reqwest::Client::new();
    let (status, job) = crate::support::post(
        &client,
        format!("{base}/v1/jobs"),
        &short_scenario("kept"),
        Some("wait=30"),
    )
    .await;
    assert_eq!(status, 200);
    running.stop().await;
    fs.fill();

    let running = quadsim::server::start(&args)
        .await
        .expect("a full disk still serves what it stored");
    let base = format!("http://{}", running.addr);
    let id = job["id"].as_str().unwrap();
    let got = client
        .get(format!("{base}/v1/jobs/{id}/result?format=parquet"))
        .send()
        .await
        .unwrap();
    assert_eq!(got.status(), 200);
    let (status, p) = crate::support::post(
        &client,
        format!("{base}/v1/jobs"),
        &short_scenario("no"),
        None,
    )
    .await;
    assert_eq!(status, 507, "{p}");
    running.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_claim_that_cannot_commit_hands_out_nothing_and_counts_nothing() {
    let Some(fs) = Tmpfs::mount("disk-full-claim", 24) else {
        return;
    };
    let (sqlite, store) = sqlite(&fs.dir.join("data")).await;
    let api = test_app_on(store, 0, |_| {}, None);
    let r = api
        .post_json("/v1/jobs", &short_scenario("waiting"), &[])
        .await;
    assert_eq!(r.status, 202);
    let id = r.json()["id"].as_str().unwrap().to_string();
    sqlite.truncate_wal().await.unwrap();
    fs.fill();

    // The claim's commit fails: the claim is an error, not a job handed out while the
    // row stays queued (the phantom claim).
    let claim = api.shared.store.claim("probe").await;
    assert!(
        claim
            .as_ref()
            .is_err_and(|e| e.fault() == quadsim::store::Fault::Full),
        "a claim that was never stored: {:?}",
        claim.map(|c| c.map(|c| c.job.id))
    );
    // Workers on the same store, now that nothing can be written.
    let workers: TestApp = test_app_on(api.shared.store.clone(), 1, |_| {}, None);
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let job: Value = api.get(&format!("/v1/jobs/{id}")).await.json();
    assert_eq!(job["state"], "queued", "{job}");
    assert_eq!(job["attempts"], 0, "{job}");
    let metrics = String::from_utf8(workers.get("/metrics").await.body).unwrap();
    assert!(
        !metrics.contains("quadsim_jobs_finished_total{"),
        "a job's end was counted that never happened:\n{metrics}"
    );

    fs.free();
    let job = api.wait(&format!("/v1/jobs/{id}")).await;
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["attempts"], 1, "{job}");
}

/// With the WAL holding room for the readiness probe's one-row write (the review's case:
/// `/readyz` said pass while every POST was 507), the first 507 gives the reserve back and
/// readiness says `full` from then on; freeing less than the store needs keeps both
/// refusing, together; freeing enough brings both back within a second or two, with no
/// restart, and the reserve is held again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn readiness_agrees_with_writes_and_a_partly_freed_disk_recovers_without_a_restart() {
    let Some(fs) = Tmpfs::mount("disk-full-reserve", 24) else {
        return;
    };
    let data = fs.dir.join("data");
    let (_sqlite, store) = sqlite(&data).await;
    let reserve = data.join(quadsim::store::RESERVE_FILE);
    assert_eq!(std::fs::metadata(&reserve).unwrap().len(), 8 << 20);
    let app = test_app_on(store, 1, |_| {}, None);
    for i in 0..3 {
        let r = app
            .post_json(
                "/v1/jobs",
                &short_scenario(&format!("before-{i}")),
                &[("prefer", "wait=30")],
            )
            .await;
        assert_eq!(r.status, 200);
    }
    fs.fill();

    let agree = |ready: &Reply, post: &Reply| {
        assert_eq!(
            ready.status == 200,
            post.status != 507,
            "readiness {} vs POST {}: {}",
            ready.status,
            post.status,
            String::from_utf8_lossy(&ready.body)
        );
    };
    let post = app
        .post_json("/v1/jobs", &short_scenario("full"), &[])
        .await;
    assert_eq!(post.status, 507, "{}", String::from_utf8_lossy(&post.body));
    assert!(
        !reserve.exists(),
        "the reserve is given back on the first full write"
    );
    let ready = app.get("/readyz").await;
    assert_eq!(ready.json()["checks"]["store"], "full");
    agree(&ready, &post);
    let metrics = String::from_utf8(app.get("/metrics").await.body).unwrap();
    assert!(metrics.contains("quadsim_store_writable 0"), "{metrics}");

    // Less than the store needs (twice its reserve): both stay refused, together.
    fs.free_some(2 << 20);
    for _ in 0..4 {
        tokio::time::sleep(Duration::from_millis(600)).await;
        let ready = app.get("/readyz").await;
        let post = app
            .post_json("/v1/jobs", &short_scenario("still"), &[])
            .await;
        assert_eq!(ready.status, 503);
        agree(&ready, &post);
    }

    fs.free();
    let started = std::time::Instant::now();
    while app.get("/readyz").await.status != 200 {
        assert!(
            started.elapsed() < Duration::from_secs(5),
            "no recovery in 5 s"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let r = app
        .post_json(
            "/v1/jobs",
            &short_scenario("after"),
            &[("prefer", "wait=30")],
        )
        .await;
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    assert_eq!(r.json()["state"], "succeeded");
    assert_eq!(std::fs::metadata(&reserve).unwrap().len(), 8 << 20);
    let metrics = String::from_utf8(app.get("/metrics").await.body).unwrap();
    assert!(metrics.contains("quadsim_store_writable 1"), "{metrics}");
}
