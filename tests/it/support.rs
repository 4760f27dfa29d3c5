//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};

/// The repository root.
pub(crate) fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every scenario file shipped in `scenarios/`, sorted.
pub(crate) fn scenario_files() -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(root().join("scenarios"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    v.sort();
    v
}

/// A fresh scratch directory under the target directory.
pub(crate) fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

use std::sync::Arc;
use std::time::Duration;

use axum::Router;
use axum::body::Body;
use axum::http::{Request, Response};
use http_body_util::BodyExt;
use quadsim::api::{ApiConfig, AppState, build_app};
use quadsim::store::{SqliteStore, Store};
use quadsim::worker::{Shared, WorkerConfig, spawn};
use serde_json::Value;
use tower::ServiceExt;

/// An in-process app on a fresh store, with `workers` worker tasks.
pub(crate) struct TestApp {
    pub(crate) router: Router,
    pub(crate) shared: Arc<Shared>,
    _shutdown: tokio::sync::watch::Sender<bool>,
}

/// Builds an app; `tweak` edits the API config before it is frozen.
pub(crate) async fn test_app(
    name: &str,
    workers: usize,
    tweak: impl FnOnce(&mut ApiConfig),
    before_run: Option<fn(&str)>,
) -> TestApp {
    let dir = scratch(name);
    let store = Store::Sqlite(SqliteStore::open(&dir).await.unwrap());
    let shared = Arc::new(Shared::new(store));
    let mut config = ApiConfig::defaults(workers);
    tweak(&mut config);
    let (tx, rx) = tokio::sync::watch::channel(false);
    spawn(
        Arc::clone(&shared),
        WorkerConfig {
            workers,
            job_timeout: Duration::from_secs(60),
            drain_timeout: Duration::from_secs(1),
            limits: config.limits,
            before_run,
        },
        rx,
    );
    let router = build_app(AppState {
        shared: Arc::clone(&shared),
        config: Arc::new(config),
    });
    TestApp {
        router,
        shared,
        _shutdown: tx,
    }
}

/// A response with its body read.
pub(crate) struct Reply {
    pub(crate) status: u16,
    pub(crate) headers: axum::http::HeaderMap,
    pub(crate) body: Vec<u8>,
}

impl Reply {
    pub(crate) fn json(&self) -> Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", String::from_utf8_lossy(&self.body)))
    }
    pub(crate) fn header(&self, name: &str) -> Option<&str> {
        self.headers.get(name).and_then(|v| v.to_str().ok())
    }
}

async fn read(res: Response<Body>) -> Reply {
    let status = res.status().as_u16();
    let headers = res.headers().clone();
    let body = res.into_body().collect().await.unwrap().to_bytes().to_vec();
    Reply {
        status,
        headers,
        body,
    }
}

impl TestApp {
    pub(crate) async fn request(
        &self,
        method: &str,
        uri: &str,
        headers: &[(&str, &str)],
        body: Option<Vec<u8>>,
    ) -> Reply {
        let mut b = Request::builder().method(method).uri(uri);
        for (k, v) in headers {
            b = b.header(*k, *v);
        }
        let req = b.body(body.map_or_else(Body::empty, Body::from)).unwrap();
        read(self.router.clone().oneshot(req).await.unwrap()).await
    }
    pub(crate) async fn get(&self, uri: &str) -> Reply {
        self.request("GET", uri, &[], None).await
    }
    pub(crate) async fn post_json(
        &self,
        uri: &str,
        body: &Value,
        headers: &[(&str, &str)],
    ) -> Reply {
        let mut h = vec![("content-type", "application/json")];
        h.extend_from_slice(headers);
        self.request("POST", uri, &h, Some(serde_json::to_vec(body).unwrap()))
            .await
    }
    /// Polls a job until it is finished (long polls of 10 s).
    pub(crate) async fn wait(&self, path: &str) -> Value {
        for _ in 0..12 {
            let r = self.get(&format!("{path}?wait=10")).await;
            let v = r.json();
            if matches!(
                v["state"].as_str(),
                Some("succeeded" | "failed" | "cancelled")
            ) {
                return v;
            }
        }
        let last = self.get(path).await;
        panic!(
            "{path} did not finish: {} {}",
            last.status,
            String::from_utf8_lossy(&last.body)
        );
    }
}

/// A shipped scenario as JSON.
pub(crate) fn scenario_json(name: &str) -> Value {
    serde_json::from_slice(
        &std::fs::read(root().join("scenarios").join(format!("{name}.json"))).unwrap(),
    )
    .unwrap()
}

/// A short scenario (1 s) for service tests.
pub(crate) fn short_scenario(name: &str) -> Value {
    let mut v = scenario_json("report-2-hierarchical-high-gains");
    v["name"] = Value::String(name.to_string());
    v["simulation"]["duration_s"] = serde_json::json!(1.0);
    v
}

/// A scenario that runs for seconds of wall time (10⁷ steps, output at 1 Hz).
pub(crate) fn long_scenario(name: &str) -> Value {
    let mut v = short_scenario(name);
    v["simulation"]["duration_s"] = serde_json::json!(9_999.0);
    v["simulation"]["output_rate_hz"] = serde_json::json!(1.0);
    v
}
