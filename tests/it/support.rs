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

/// Runs the `quadsim` executable with `args` from the repository root.
pub(crate) fn quadsim<S: AsRef<std::ffi::OsStr>>(
    args: impl IntoIterator<Item = S>,
) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_quadsim"))
        .args(args)
        .current_dir(root())
        .output()
        .unwrap()
}

/// [`quadsim`], asserting that it succeeded (its stderr is the failure's message).
pub(crate) fn quadsim_ok<S: AsRef<std::ffi::OsStr>>(
    args: impl IntoIterator<Item = S>,
) -> std::process::Output {
    let out = quadsim(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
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
use quadsim::queue::Shared;
use quadsim::store::{PgStore, SqliteStore, Store, StoreOptions};
use quadsim::worker::{WorkerConfig, spawn};
use serde_json::Value;
use tower::ServiceExt;

/// The store a test runs on: the service suite runs on both.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Backend {
    /// The embedded store in a scratch directory.
    Sqlite,
    /// A fresh schema in the database at `QUADSIM_TEST_PG_URL`.
    Postgres,
}

/// The test database's URL, or `None` with a notice that the test is skipped.
pub(crate) fn pg_base_url(test: &str) -> Option<String> {
    match std::env::var("QUADSIM_TEST_PG_URL") {
        Ok(url) if !url.is_empty() => Some(url),
        _ => {
            // Straight to the stream, past the test harness's capture: a skip must show.
            use std::io::Write;
            let _ = writeln!(
                std::io::stderr(),
                "SKIPPED {test} on PostgreSQL: QUADSIM_TEST_PG_URL is not set \
                 (.ci/run sets it to postgres://127.0.0.1:5432/test)"
            );
            None
        }
    }
}

/// A fresh, empty schema named after the test, and a URL whose connections use it (so
/// tests running at once never see each other's jobs).
pub(crate) async fn pg_schema_url(test: &str) -> Option<String> {
    let base = pg_base_url(test)?;
    let schema: String = format!("t_{test}")
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '_'
            }
        })
        .take(60)
        .collect();
    let admin = sqlx::PgPool::connect(&base)
        .await
        .expect("test database reachable");
    sqlx::raw_sql(sqlx::AssertSqlSafe(format!(
        "DROP SCHEMA IF EXISTS {schema} CASCADE; CREATE SCHEMA {schema}"
    )))
    .execute(&admin)
    .await
    .unwrap();
    admin.close().await;
    let sep = if base.contains('?') { '&' } else { '?' };
    Some(format!("{base}{sep}options=-c%20search_path%3D{schema}"))
}

/// A fresh store for `test` on `backend`; `None` when PostgreSQL is not configured.
pub(crate) async fn open_store(
    backend: Backend,
    test: &str,
    options: StoreOptions,
) -> Option<Store> {
    Some(match backend {
        Backend::Sqlite => Store::Sqlite(SqliteStore::open(&scratch(test), options).await.unwrap()),
        Backend::Postgres => {
            let url = pg_schema_url(test).await?;
            Store::Postgres(PgStore::connect(&url, 4, options).await.unwrap())
        }
    })
}

/// Runs each named `async fn(Backend)` as two tests, `sqlite::NAME` and `postgres::NAME`
/// (skipped with a notice when `QUADSIM_TEST_PG_URL` is unset).
macro_rules! on_both_stores {
    ($($name:ident),* $(,)?) => {
        mod sqlite {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    super::$name($crate::support::Backend::Sqlite).await;
                }
            )*
        }
        mod postgres {
            $(
                #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
                async fn $name() {
                    if $crate::support::pg_base_url(stringify!($name)).is_some() {
                        super::$name($crate::support::Backend::Postgres).await;
                    }
                }
            )*
        }
    };
}
pub(crate) use on_both_stores;

/// An in-process app on a fresh store, with `workers` worker tasks.
pub(crate) struct TestApp {
    pub(crate) router: Router,
    pub(crate) shared: Arc<Shared>,
    shutdown: tokio::sync::watch::Sender<bool>,
    workers: Vec<tokio::task::JoinHandle<()>>,
}

impl TestApp {
    /// Shuts the workers down as `serve` does at its end (no job starts, the running one
    /// gets the drain grace) and waits until every one has returned.
    pub(crate) async fn stop_workers(&mut self) {
        let _ = self.shutdown.send(true);
        for w in self.workers.drain(..) {
            w.await.expect("a worker task panicked");
        }
    }
}

/// Builds an app; `tweak` edits the API config before it is frozen.
pub(crate) async fn test_app(
    backend: Backend,
    name: &str,
    workers: usize,
    tweak: impl FnOnce(&mut ApiConfig),
    before_run: Option<fn(&str)>,
) -> TestApp {
    // No disk reserve: an app per test would leave 8 MiB behind each (the full-disk
    // tests, which are about it, open their stores with the default).
    let options = StoreOptions {
        disk_reserve_bytes: 0,
        ..StoreOptions::default()
    };
    let store = open_store(backend, name, options)
        .await
        .expect("the caller checked the backend is configured");
    test_app_on(store, workers, tweak, before_run)
}

/// An app on `store` (see [`test_app`]).
pub(crate) fn test_app_on(
    store: Store,
    workers: usize,
    tweak: impl FnOnce(&mut ApiConfig),
    before_run: Option<fn(&str)>,
) -> TestApp {
    let shared = Arc::new(Shared::new(store));
    // serve's own defaults, through the same conversion serve uses.
    let mut config = quadsim::server::ServeArgs::embedded(std::path::Path::new("."), workers)
        .api_config()
        .unwrap();
    tweak(&mut config);
    let (tx, rx) = tokio::sync::watch::channel(false);
    let handles = spawn(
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
    let router = build_app(AppState::new(Arc::clone(&shared), config));
    TestApp {
        router,
        shared,
        shutdown: tx,
        workers: handles,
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

/// POSTs JSON; the status and the JSON body.
pub(crate) async fn post(
    client: &reqwest::Client,
    url: String,
    body: &Value,
    prefer: Option<&str>,
) -> (u16, Value) {
    let mut req = client
        .post(url)
        .header("content-type", "application/json")
        .body(body.to_string());
    if let Some(p) = prefer {
        req = req.header("prefer", p);
    }
    let res = req.send().await.unwrap();
    let status = res.status().as_u16();
    (
        status,
        serde_json::from_slice(&res.bytes().await.unwrap()).unwrap(),
    )
}

/// GETs JSON.
pub(crate) async fn get(client: &reqwest::Client, url: String) -> Value {
    serde_json::from_slice(&client.get(url).send().await.unwrap().bytes().await.unwrap()).unwrap()
}

/// GETs `url` every 20 ms until `done` holds for the JSON, and returns it; panics with
/// the last answer after `limit`.
pub(crate) async fn poll_until(
    client: &reqwest::Client,
    url: &str,
    limit: Duration,
    done: impl Fn(&Value) -> bool,
) -> Value {
    let t0 = std::time::Instant::now();
    loop {
        let v = get(client, url.to_string()).await;
        if done(&v) {
            return v;
        }
        assert!(t0.elapsed() < limit, "{url} not there after {limit:?}: {v}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// A `quadsim` process (`serve` or `worker`) whose JSON log lines are kept; killed when
/// dropped.
pub(crate) struct Proc {
    child: std::process::Child,
    base: Option<String>,
    log: Arc<std::sync::Mutex<Vec<Value>>>,
}

impl Proc {
    /// Starts `quadsim ARGS --log-format json` and waits for the log line `ready` (for
    /// `serve`, "quadsim listening", whose address becomes [`Proc::base`]).
    pub(crate) fn spawn<S: AsRef<std::ffi::OsStr>>(args: &[S], ready: &str) -> Proc {
        use std::io::{BufRead, BufReader};
        let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_quadsim"))
            .args(args)
            .args(["--log-format", "json"])
            .env("RUST_LOG", "info")
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = child.stderr.take().unwrap();
        let mut lines = BufReader::new(stderr).lines();
        let log = Arc::new(std::sync::Mutex::new(Vec::new()));
        let base = loop {
            let line = lines
                .next()
                .unwrap_or_else(|| panic!("quadsim exited before logging {ready:?}"))
                .unwrap();
            let Ok(v) = serde_json::from_str::<Value>(&line) else {
                continue;
            };
            let found = v["fields"]["message"] == ready;
            let addr = v["fields"]["addr"].as_str().map(|a| format!("http://{a}"));
            log.lock().unwrap().push(v);
            if found {
                break addr;
            }
        };
        // Keep reading stderr so the child never blocks on a full pipe.
        let sink = Arc::clone(&log);
        std::thread::spawn(move || {
            for line in lines.map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str::<Value>(&line) {
                    sink.lock().unwrap().push(v);
                }
            }
        });
        Proc { child, base, log }
    }

    /// `quadsim serve` on the embedded store in `dir`.
    pub(crate) fn serve(dir: &Path, workers: usize) -> Proc {
        let args: Vec<std::ffi::OsString> = vec![
            "serve".into(),
            "--addr".into(),
            "127.0.0.1:0".into(),
            "--workers".into(),
            workers.to_string().into(),
            "--data-dir".into(),
            dir.into(),
        ];
        Proc::spawn(&args, "quadsim listening")
    }

    /// The HTTP base URL of a `serve` process.
    pub(crate) fn base(&self) -> &str {
        self.base.as_deref().expect("a serve process")
    }

    /// The process id.
    pub(crate) fn pid(&self) -> u32 {
        self.child.id()
    }

    /// SIGKILL, and reap it.
    pub(crate) fn kill9(&mut self) {
        self.child.kill().unwrap(); // SIGKILL on Unix
        self.child.wait().unwrap();
    }

    /// How many log lines so far carry `message`.
    pub(crate) fn logged(&self, message: &str) -> usize {
        self.log
            .lock()
            .unwrap()
            .iter()
            .filter(|v| v["fields"]["message"] == message)
            .count()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A Monte Carlo study of `count` short (0.2 s), summary-only children: small jobs, so
/// workers claim them in chunks of many.
pub(crate) fn chunked_study(count: usize) -> Value {
    let mut base = short_scenario("chunked");
    base["simulation"]["duration_s"] = serde_json::json!(0.2);
    serde_json::json!({
        "name": "chunked",
        "base": base,
        "keep": "summary",
        "draws": { "count": count, "seed": 5, "parameters": {
            "initial.position_m": { "type": "uniform", "low": -0.5, "high": 0.5 },
        } }
    })
}

/// A finished batch's metrics table (JSON) without its job ids: what the same study
/// gives on any run of it.
pub(crate) async fn metrics_without_ids(client: &reqwest::Client, base: &str, id: &str) -> Value {
    let mut m = get(client, format!("{base}/v1/batches/{id}/metrics")).await;
    let columns = m["columns"].as_object_mut().unwrap();
    assert!(columns.remove("job_id").is_some(), "{m}");
    m
}

/// A scenario document's problems as (path, message), none when it parses.
pub(crate) fn problems(doc: &Value) -> Vec<(String, String)> {
    match quadsim::scenario::parse(
        doc.to_string().as_bytes(),
        &quadsim_core::ResourceLimits::default(),
    ) {
        Ok(_) => Vec::new(),
        Err(p) => p
            .problems
            .into_iter()
            .map(|p| (p.path, p.message))
            .collect(),
    }
}

/// Every numeric leaf of a document: its path (keys and indices) and its value.
pub(crate) fn numeric_leaves(v: &Value, path: &mut Vec<Value>, out: &mut Vec<(Vec<Value>, f64)>) {
    match v {
        Value::Number(n) => out.push((path.clone(), n.as_f64().unwrap())),
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                path.push(serde_json::json!(i));
                numeric_leaves(x, path, out);
                path.pop();
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                path.push(serde_json::json!(k));
                numeric_leaves(x, path, out);
                path.pop();
            }
        }
        _ => {}
    }
}

/// Sets the leaf at `path` (as [`numeric_leaves`] gives it) to `x`.
pub(crate) fn set_at(doc: &mut Value, path: &[Value], x: Value) {
    let mut at = doc;
    for s in path {
        at = match s {
            Value::String(k) => &mut at[k.as_str()],
            Value::Number(i) => &mut at[i.as_u64().unwrap() as usize],
            _ => unreachable!(),
        };
    }
    *at = x;
}
