//! `quadsim serve` and `quadsim worker`: configuration (flags and environment, read once
//! here), the store (embedded SQLite, or PostgreSQL shared by replicas), the worker pool,
//! the lease reaper, wake-ups, retention, and graceful shutdown. On SIGTERM or SIGINT a
//! process stops taking work (`/readyz` turns 503), running jobs get the drain timeout to
//! finish, and those that do not go back to the queue for the next start (or, on
//! PostgreSQL, for another worker at once).

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use clap::{Args, ValueEnum};
use tokio::sync::watch;

use crate::api::{ApiConfig, AppState, build_app};
use crate::hash::content_hash;
use crate::queue::Shared;
use crate::store::{PgStore, SqliteStore, Store, StoreError, StoreOptions};
use crate::worker::{WorkerConfig, spawn};

/// Log line format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable.
    Text,
    /// One JSON object per line.
    Json,
}

/// Options shared by `serve` and `worker`: where jobs live and how they are run.
#[derive(Clone, Debug, Args)]
pub struct BackendArgs {
    /// Directory of the embedded store (created if missing); ignored with --database-url.
    #[arg(long, env = "QUADSIM_DATA_DIR", default_value = "./quadsim-data")]
    pub data_dir: PathBuf,
    /// PostgreSQL URL (`postgres://user@host:5432/db`): a queue and result store shared by
    /// every replica and worker process, instead of the embedded store.
    #[arg(long, env = "QUADSIM_DATABASE_URL", hide_env_values = true)]
    pub database_url: Option<String>,
    /// Worker threads running simulations (default: the number of cores; 0: none, the API only).
    #[arg(long, env = "QUADSIM_WORKERS")]
    pub workers: Option<usize>,
    /// Wall-clock budget of one job, s.
    #[arg(long, env = "QUADSIM_JOB_TIMEOUT_S", default_value_t = 600)]
    pub job_timeout_s: u64,
    /// Grace period for running jobs at shutdown, s.
    #[arg(long, env = "QUADSIM_DRAIN_TIMEOUT_S", default_value_t = 20)]
    pub drain_timeout_s: u64,
    /// A claimed job's lease, s: a worker silent this long (killed, cut off) loses the job
    /// to another. Heartbeats renew it every 200 ms.
    #[arg(long, env = "QUADSIM_LEASE_S", default_value_t = 30.0)]
    pub lease_s: f64,
    /// Runs started before a job whose worker keeps being lost fails for good.
    #[arg(long, env = "QUADSIM_MAX_ATTEMPTS", default_value_t = 3)]
    pub max_attempts: i64,
    /// Log format.
    #[arg(long, env = "QUADSIM_LOG_FORMAT", value_enum, default_value = "text")]
    pub log_format: LogFormat,
    /// Disk the embedded store holds in reserve, MiB (0: none): given back when the disk
    /// fills so the database can checkpoint and recover; writes are refused until the disk
    /// has twice this free again.
    #[arg(long, env = "QUADSIM_DISK_RESERVE_MIB", default_value_t = crate::store::DEFAULT_DISK_RESERVE_BYTES >> 20)]
    pub disk_reserve_mib: u64,
}

impl BackendArgs {
    fn workers(&self) -> usize {
        self.workers.unwrap_or_else(cores)
    }

    fn store_options(&self) -> Result<StoreOptions, ServeError> {
        if !(self.lease_s.is_finite() && (0.5..=86_400.0).contains(&self.lease_s)) {
            return Err(ServeError::Config(format!(
                "--lease-s must be between 0.5 and 86400 (heartbeats come every 0.2 s), got {}",
                self.lease_s
            )));
        }
        if self.max_attempts < 1 {
            return Err(ServeError::Config(format!(
                "--max-attempts must be at least 1, got {}",
                self.max_attempts
            )));
        }
        if self.disk_reserve_mib > 4096 {
            return Err(ServeError::Config(format!(
                "--disk-reserve-mib must be at most 4096, got {}",
                self.disk_reserve_mib
            )));
        }
        Ok(StoreOptions {
            lease: Duration::from_secs_f64(self.lease_s),
            max_attempts: self.max_attempts,
            disk_reserve_bytes: self.disk_reserve_mib << 20,
        })
    }

    /// Opens the configured store.
    pub async fn open_store(&self) -> Result<Store, ServeError> {
        let options = self.store_options()?;
        Ok(match &self.database_url {
            Some(url) => Store::Postgres(PgStore::connect(url, self.workers(), options).await?),
            None => Store::Sqlite(SqliteStore::open(&self.data_dir, options).await?),
        })
    }
}

/// `quadsim worker` options: workers only, no HTTP, on a shared PostgreSQL store.
#[derive(Clone, Debug, Args)]
pub struct WorkerArgs {
    /// Store and workers.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// A file refreshed every 5 s while every worker thread lives and the store takes a
    /// write; `quadsim healthcheck` reads it (a worker serves no HTTP to probe).
    #[arg(long, env = "QUADSIM_HEALTH_FILE")]
    pub health_file: Option<PathBuf>,
}

/// `quadsim serve` options; each flag has an environment variable.
#[derive(Clone, Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free one).
    #[arg(long, env = "QUADSIM_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Store and workers.
    #[command(flatten)]
    pub backend: BackendArgs,
    /// File of API keys, one per line: `KEY` or `OWNER:KEY`. With keys, /v1 needs a bearer key
    /// and each key sees only its own jobs.
    #[arg(long, env = "QUADSIM_API_KEYS_FILE")]
    pub api_keys_file: Option<PathBuf>,
    /// API keys, comma separated, same syntax as the file.
    #[arg(long, env = "QUADSIM_API_KEYS", hide_env_values = true)]
    pub api_keys: Option<String>,
    /// Queue depth at which submissions get 503: two of the largest batches.
    #[arg(long, env = "QUADSIM_MAX_QUEUED_JOBS", default_value_t = 2 * crate::study::DEFAULT_MAX_BATCH_JOBS as i64)]
    pub max_queued_jobs: i64,
    /// Largest batch (list, grid × draws), jobs. Submission holds each child's row (its
    /// canonical scenario, about 1 KB) in memory until the insert commits.
    #[arg(long, env = "QUADSIM_MAX_BATCH_JOBS", default_value_t = crate::study::DEFAULT_MAX_BATCH_JOBS)]
    pub max_batch_jobs: usize,
    /// Largest job, comparison or validation body, bytes.
    #[arg(long, env = "QUADSIM_MAX_BODY_BYTES", default_value_t = 1 << 20)]
    pub max_body_bytes: usize,
    /// Largest batch body, bytes.
    #[arg(long, env = "QUADSIM_MAX_BATCH_BODY_BYTES", default_value_t = 16 << 20)]
    pub max_batch_body_bytes: usize,
    /// Finished jobs and results are deleted after this many days (0 keeps them).
    #[arg(long, env = "QUADSIM_RETENTION_DAYS", default_value_t = 30)]
    pub retention_days: u64,
    /// Connections and shutdown.
    #[command(flatten)]
    pub http: HttpArgs,
}

/// Connection limits, heavy renders, and the shutdown sequence of `serve`.
#[derive(Clone, Debug, Args)]
pub struct HttpArgs {
    /// A request's head must arrive within this, s, of its connection waiting for one
    /// (cuts slow-header clients; also bounds an idle keep-alive connection).
    #[arg(long, env = "QUADSIM_HEADER_TIMEOUT_S", default_value_t = 10.0)]
    pub header_timeout_s: f64,
    /// A request's body must arrive within this, s, once its handler reads it (408 after).
    #[arg(long, env = "QUADSIM_BODY_TIMEOUT_S", default_value_t = 30.0)]
    pub body_timeout_s: f64,
    /// A connection with no request in flight and no traffic for this long, s, is closed
    /// (at most --header-timeout-s).
    #[arg(long, env = "QUADSIM_IDLE_TIMEOUT_S", default_value_t = 5.0)]
    pub idle_timeout_s: f64,
    /// Open connections at most; further clients wait in the listen backlog.
    #[arg(long, env = "QUADSIM_MAX_CONNECTIONS", default_value_t = 4096)]
    pub max_connections: usize,
    /// JSON results, figures and reports rendered at once (default: the number of
    /// cores); more wait up to --render-wait-s, then get 503 with Retry-After.
    #[arg(long, env = "QUADSIM_MAX_RENDERS")]
    pub max_renders: Option<usize>,
    /// How long a render waits for a free slot, s.
    #[arg(long, env = "QUADSIM_RENDER_WAIT_S", default_value_t = 10.0)]
    pub render_wait_s: f64,
    /// On SIGTERM, how long, s, the listener keeps answering (readiness 503 `draining`,
    /// submissions 503) before it closes, so a load balancer sees the drain.
    #[arg(long, env = "QUADSIM_SHUTDOWN_GRACE_S", default_value_t = 5.0)]
    pub shutdown_grace_s: f64,
    /// With API keys, `/metrics` needs a key too.
    #[arg(long, env = "QUADSIM_METRICS_AUTH")]
    pub metrics_auth: bool,
}

impl HttpArgs {
    fn secs(name: &str, v: f64, min: f64) -> Result<Duration, ServeError> {
        if v.is_finite() && (min..=86_400.0).contains(&v) {
            Ok(Duration::from_secs_f64(v))
        } else {
            Err(ServeError::Config(format!(
                "--{name} must be between {min} and 86400, got {v}"
            )))
        }
    }

    /// The listener's limits, checked.
    pub fn connection_limits(&self) -> Result<crate::listener::ConnectionLimits, ServeError> {
        let header_timeout = HttpArgs::secs("header-timeout-s", self.header_timeout_s, 0.1)?;
        let idle_timeout = HttpArgs::secs("idle-timeout-s", self.idle_timeout_s, 0.1)?;
        if idle_timeout > header_timeout {
            return Err(ServeError::Config(format!(
                "--idle-timeout-s ({}) must not exceed --header-timeout-s ({}): a kept-alive connection waits for its next request under the header timer",
                self.idle_timeout_s, self.header_timeout_s
            )));
        }
        if self.max_connections == 0 {
            return Err(ServeError::Config(
                "--max-connections must be at least 1".to_string(),
            ));
        }
        Ok(crate::listener::ConnectionLimits {
            header_timeout,
            idle_timeout,
            max_connections: self.max_connections,
        })
    }
}

/// `serve`'s flags alone, for their defaults.
#[derive(clap::Parser)]
struct ServeDefaults {
    #[command(flatten)]
    args: ServeArgs,
}

impl ServeArgs {
    /// The flags' defaults (one definition: the clap attributes), on `127.0.0.1:0` with the
    /// embedded store in `data_dir` and `workers` workers, no shutdown grace (tests,
    /// benches). `QUADSIM_*` variables in the environment apply, as they do to `serve`.
    pub fn embedded(data_dir: &std::path::Path, workers: usize) -> ServeArgs {
        use clap::Parser;
        let mut a = match ServeDefaults::try_parse_from(["quadsim"]) {
            Ok(d) => d.args,
            Err(e) => panic!("serve's defaults do not parse: {e}"),
        };
        a.addr = SocketAddr::from(([127, 0, 0, 1], 0));
        a.backend.data_dir = data_dir.to_path_buf();
        a.backend.database_url = None;
        a.backend.workers = Some(workers);
        a.http.shutdown_grace_s = 0.0;
        a
    }
}

/// Startup failures.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The store.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Binding or serving.
    #[error("{0}")]
    Io(#[from] std::io::Error),
    /// A bad option.
    #[error("{0}")]
    Config(String),
}

/// Parses `KEY` or `OWNER:KEY` entries; the owner id defaults to a hash of the key (never
/// the key itself, which must not appear in the database).
pub fn parse_keys(text: &str) -> HashMap<String, String> {
    text.split([',', '\n'])
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| match l.split_once(':') {
            Some((owner, key)) => (key.trim().to_string(), owner.trim().to_string()),
            None => (l.to_string(), format!("key-{}", content_hash(l.as_bytes()))),
        })
        .collect()
}

/// Workers, reaper and wake-ups running in this process.
pub struct WorkerPool {
    /// The shared state (for tests: the store, the metrics).
    pub shared: Arc<Shared>,
    shutdown: watch::Sender<bool>,
    workers: Vec<tokio::task::JoinHandle<()>>,
    /// Reaper, listener, retention: they end on the shutdown signal.
    background: Vec<tokio::task::JoinHandle<()>>,
    drain: Duration,
}

impl WorkerPool {
    /// Starts `backend`'s workers on `shared`, the lease reaper, and (on PostgreSQL) the
    /// listener that turns notifications into wake-ups.
    pub fn start(
        shared: Arc<Shared>,
        backend: &BackendArgs,
        limits: quadsim_core::ResourceLimits,
    ) -> Result<WorkerPool, ServeError> {
        let options = backend.store_options()?;
        let (shutdown, shutdown_rx) = watch::channel(false);
        let drain = Duration::from_secs(backend.drain_timeout_s);
        let workers = spawn(
            Arc::clone(&shared),
            WorkerConfig {
                workers: backend.workers(),
                job_timeout: Duration::from_secs(backend.job_timeout_s),
                drain_timeout: drain,
                limits,
                before_run: None,
            },
            shutdown_rx.clone(),
        );
        let mut background = vec![spawn_reaper(
            Arc::clone(&shared),
            options.lease,
            shutdown_rx.clone(),
        )];
        if let Store::Postgres(pg) = &shared.store {
            background.push(spawn_listener(Arc::clone(&shared), pg.clone(), shutdown_rx));
        }
        Ok(WorkerPool {
            shared,
            shutdown,
            workers,
            background,
            drain,
        })
    }

    /// A receiver that turns true when the pool stops.
    pub fn stopping(&self) -> watch::Receiver<bool> {
        self.shutdown.subscribe()
    }

    /// Graceful stop: running jobs get the drain timeout, the rest go back to the queue.
    pub async fn stop(self) {
        self.shared.begin_drain();
        let _ = self.shutdown.send(true);
        self.shared.work_available.notify_waiters();
        for w in self.workers {
            let _ = tokio::time::timeout(self.drain + Duration::from_secs(5), w).await;
        }
        // Joined, not detached: after `stop` nothing of this pool holds the store (the
        // embedded store's directory lock is free for the next start in this process).
        for b in self.background {
            let _ = tokio::time::timeout(Duration::from_secs(5), b).await;
        }
    }
}

/// Every lease/2 (at least every 5 s, at most every 0.25 s), expired leases are reaped.
/// Every process does this: no leader to elect, and row locks split the work.
fn spawn_reaper(
    shared: Arc<Shared>,
    lease: Duration,
    mut stop: watch::Receiver<bool>,
) -> tokio::task::JoinHandle<()> {
    let every = (lease / 2).clamp(Duration::from_millis(250), Duration::from_secs(5));
    tokio::spawn(async move {
        let mut failing = Episode::default();
        loop {
            tokio::select! {
                _ = tokio::time::sleep(every) => {}
                _ = stop.changed() => return,
            }
            let pass = shared.store.reap_expired().await;
            if pass.is_ok() && failing.succeeded() {
                tracing::info!("lease reaper passes again");
            }
            match pass {
                Ok(r) if r.requeued + r.failed > 0 => {
                    shared.metrics.lease_expired.inc_by(r.requeued + r.failed);
                    tracing::warn!(
                        requeued = r.requeued,
                        failed = r.failed,
                        "expired leases reaped: a worker was lost"
                    );
                    if r.requeued > 0 {
                        shared.work_available.notify_waiters();
                    }
                }
                Ok(_) => {}
                // Said when passes start failing, not at every pass: a full disk or an
                // outage fails each one (every 0.25-5 s), and the store's health already
                // says so once.
                Err(e) if failing.failed() => tracing::warn!(
                    error = %e,
                    "lease reaper pass failed (said once until a pass succeeds again)"
                ),
                Err(_) => {}
            }
        }
    })
}

/// How often a worker's health file is refreshed; `quadsim healthcheck --max-age-s`
/// defaults to six of these.
pub const HEALTH_EVERY: Duration = Duration::from_secs(5);

/// Refreshes `file` every [`HEALTH_EVERY`] while `workers` threads are alive and the store
/// takes a write (the readiness probe's write), so a hung pool or a lost store lets it go
/// stale. Written to a temporary name and renamed: a reader never sees half a file.
fn spawn_health_file(
    shared: Arc<Shared>,
    file: PathBuf,
    workers: usize,
    mut stop: watch::Receiver<bool>,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        let mut failing = Episode::default();
        let temp = file.with_extension("tmp");
        loop {
            let alive = shared.alive.load(std::sync::atomic::Ordering::SeqCst);
            let healthy = alive >= workers && shared.store.probe().await.is_ok();
            if healthy {
                let stamp = format!("{}\n", crate::timefmt::now_ms());
                let wrote = async {
                    tokio::fs::write(&temp, stamp).await?;
                    tokio::fs::rename(&temp, &file).await
                }
                .await;
                match wrote {
                    Ok(()) if failing.succeeded() => {
                        tracing::info!(file = %file.display(), "health file written again");
                    }
                    Ok(()) => {}
                    Err(e) if failing.failed() => tracing::warn!(
                        error = %e,
                        file = %file.display(),
                        "cannot write the health file (said once until it is written again)"
                    ),
                    Err(_) => {}
                }
            }
            tokio::select! {
                _ = tokio::time::sleep(HEALTH_EVERY) => {}
                _ = stop.changed() => return,
            }
        }
    })
}

/// A run of failures of something retried: its first failure and its first success after
/// are each said once.
#[derive(Debug, Default)]
struct Episode {
    failing: bool,
}

impl Episode {
    /// A failure: true when it starts an episode.
    fn failed(&mut self) -> bool {
        !std::mem::replace(&mut self.failing, true)
    }
    /// A success: true when it ends one.
    fn succeeded(&mut self) -> bool {
        std::mem::replace(&mut self.failing, false)
    }
}

/// LISTEN for new jobs (wake the workers) and finished ones (wake long polls), so neither
/// waits for a poll. Reconnects after a lost connection; the 1 s polls cover the gap.
fn spawn_listener(
    shared: Arc<Shared>,
    pg: PgStore,
    mut stop: watch::Receiver<bool>,
) -> tokio::task::JoinHandle<()> {
    tokio::spawn(async move {
        loop {
            let mut listener = match pg.listener().await {
                Ok(l) => l,
                Err(e) => {
                    tracing::warn!(error = %e, "LISTEN failed; retrying in 1 s");
                    tokio::select! {
                        _ = tokio::time::sleep(Duration::from_secs(1)) => continue,
                        _ = stop.changed() => return,
                    }
                }
            };
            loop {
                tokio::select! {
                    n = listener.recv() => match n {
                        Ok(n) if n.channel() == crate::store::DONE_CHANNEL => {
                            // Payload: "PARENT_ID|ID ID …" (the parent may be empty).
                            let (parent, ids) = n.payload().split_once('|').unwrap_or(("", n.payload()));
                            for id in ids.split(' ').filter(|i| !i.is_empty()) {
                                shared.announce_finished(id, (!parent.is_empty()).then_some(parent));
                            }
                        }
                        Ok(_) => shared.work_available.notify_waiters(),
                        Err(e) => {
                            tracing::warn!(error = %e, "notification connection lost; reconnecting");
                            break;
                        }
                    },
                    _ = stop.changed() => return,
                }
            }
        }
    })
}

/// A server started in this process.
pub struct Running {
    /// The bound address.
    pub addr: SocketAddr,
    /// The shared state (for tests: the store, the metrics).
    pub shared: Arc<Shared>,
    pool: WorkerPool,
    grace: Duration,
    close: watch::Sender<bool>,
    server: tokio::task::JoinHandle<()>,
}

impl Running {
    /// Graceful stop, in order: readiness turns 503 `draining`, submissions get 503, open
    /// long polls answer with the job's current state, and workers claim nothing more; the
    /// listener keeps answering for the shutdown grace (a load balancer sees the drain);
    /// then it closes (idle connections at once, busy ones after their response); running
    /// jobs get the drain timeout to finish and the rest go back to the queue.
    pub async fn stop(self) {
        self.shared.begin_drain();
        tracing::info!(
            grace_s = self.grace.as_secs_f64(),
            "draining: not ready, refusing new jobs; the listener closes after the grace"
        );
        tokio::time::sleep(self.grace).await;
        self.close.send_replace(true);
        let _ = self.server.await;
        self.pool.stop().await;
        drop(self.shared);
    }
}

fn api_keys(args: &ServeArgs) -> Result<HashMap<String, String>, ServeError> {
    let mut keys = HashMap::new();
    if let Some(path) = &args.api_keys_file {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ServeError::Config(format!("{}: {e}", path.display())))?;
        keys.extend(parse_keys(&text));
    }
    if let Some(text) = &args.api_keys {
        keys.extend(parse_keys(text));
    }
    Ok(keys)
}

impl ServeArgs {
    /// The flags' defaults (and their environment variables): `quadsim serve` without
    /// flags, whose document is the committed one.
    pub fn defaults() -> ServeArgs {
        use clap::{Args, FromArgMatches};
        let command = ServeArgs::augment_args(clap::Command::new("serve"));
        let matches = command.get_matches_from(["serve"]);
        ServeArgs::from_arg_matches(&matches).unwrap_or_else(|e| e.exit())
    }

    /// The API's settings from these flags (the one place flags become settings): keys
    /// read, durations checked, "the number of cores" resolved.
    pub fn api_config(&self) -> Result<ApiConfig, ServeError> {
        let keys = api_keys(self)?;
        Ok(ApiConfig {
            max_body_bytes: self.max_body_bytes,
            max_batch_body_bytes: self.max_batch_body_bytes,
            max_queued_jobs: self.max_queued_jobs,
            max_batch_jobs: self.max_batch_jobs,
            api_keys: (!keys.is_empty()).then_some(keys),
            limits: quadsim_core::ResourceLimits::default(),
            workers: self.backend.workers(),
            body_timeout: HttpArgs::secs("body-timeout-s", self.http.body_timeout_s, 0.1)?,
            max_renders: self.http.max_renders.unwrap_or_else(cores),
            render_wait: HttpArgs::secs("render-wait-s", self.http.render_wait_s, 0.0)?,
            metrics_auth: self.http.metrics_auth,
        })
    }
}

/// The number of cores, the default of `--workers` and `--max-renders`.
pub fn cores() -> usize {
    std::thread::available_parallelism().map_or(1, usize::from)
}

/// Opens the store, starts the workers and the HTTP server.
pub async fn start(args: &ServeArgs) -> Result<Running, ServeError> {
    let mut connection_limits = args.http.connection_limits()?;
    let grace = HttpArgs::secs("shutdown-grace-s", args.http.shutdown_grace_s, 0.0)?;
    let fds = crate::listener::raise_fd_limit();
    // The cap must bind before the descriptors run out (then accept fails and nobody gets
    // in): leave room for the store's connections, the data files and the workers.
    if let Some(limit) = fds {
        let reserve = 64 + 2 * args.backend.workers() as u64;
        let room = usize::try_from(limit.saturating_sub(reserve).max(1)).unwrap_or(usize::MAX);
        if connection_limits.max_connections > room {
            tracing::warn!(
                configured = connection_limits.max_connections,
                open_file_limit = limit,
                max_connections = room,
                "--max-connections lowered to fit the open-file limit"
            );
            connection_limits.max_connections = room;
        }
    }
    let store = args.backend.open_store().await?;
    match store.requeue_orphans().await {
        Ok(0) => {}
        Ok(orphans) => tracing::info!(
            orphans,
            "jobs left running by the previous process are queued again"
        ),
        // On a full disk the store still serves reads: the orphans are queued again by
        // the lease reaper once writes work.
        Err(e) if e.fault() == crate::store::Fault::Full => {}
        Err(e) => return Err(e.into()),
    }
    let config = args.api_config()?;
    let workers = config.workers;
    let shared = Arc::new(Shared::new(store));
    let mut pool = WorkerPool::start(Arc::clone(&shared), &args.backend, config.limits)?;
    if args.retention_days > 0 {
        let shared = Arc::clone(&shared);
        let keep_ms =
            i64::try_from(args.retention_days.saturating_mul(86_400_000)).unwrap_or(i64::MAX);
        let mut rx = pool.stopping();
        pool.background.push(tokio::spawn(async move {
            loop {
                match shared
                    .store
                    .purge_finished_before(crate::timefmt::now_ms().saturating_sub(keep_ms))
                    .await
                {
                    Ok(n) if n > 0 => tracing::info!(deleted = n, "retention: old jobs deleted"),
                    Ok(_) => {}
                    Err(e) => tracing::warn!(error = %e, "retention sweep failed"),
                }
                tokio::select! {
                    _ = tokio::time::sleep(Duration::from_secs(3600)) => {}
                    _ = rx.changed() => return,
                }
            }
        }));
    }
    let app = build_app(AppState::new(Arc::clone(&shared), config));
    let listener = tokio::net::TcpListener::bind(args.addr).await?;
    let addr = listener.local_addr()?;
    tracing::info!(%addr, workers, store = shared.store.backend(), data_dir = %args.backend.data_dir.display(), open_files = fds, max_connections = connection_limits.max_connections, "quadsim listening");
    let (close, closed) = watch::channel(false);
    let server = tokio::spawn(crate::listener::serve(
        listener,
        app,
        connection_limits,
        Arc::clone(&shared),
        closed,
    ));
    Ok(Running {
        addr,
        shared,
        pool,
        grace,
        close,
        server,
    })
}

/// Resolves on SIGTERM or SIGINT.
pub async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {}
        _ = term => {}
    }
}

/// Runs `quadsim serve` until a signal, then shuts down gracefully.
pub async fn serve(args: ServeArgs) -> Result<(), ServeError> {
    crate::telemetry::init_tracing(args.backend.log_format == LogFormat::Json);
    let running = start(&args).await?;
    shutdown_signal().await;
    tracing::info!("shutting down: draining running jobs");
    running.stop().await;
    tracing::info!("stopped");
    Ok(())
}

/// Runs `quadsim worker` (workers on the shared PostgreSQL store, no HTTP) until a signal,
/// then drains like `serve`.
pub async fn worker(args: WorkerArgs) -> Result<(), ServeError> {
    crate::telemetry::init_tracing(args.backend.log_format == LogFormat::Json);
    if args.backend.database_url.is_none() {
        return Err(ServeError::Config(
            "quadsim worker needs --database-url (or QUADSIM_DATABASE_URL): the embedded store belongs to one `serve` process"
                .to_string(),
        ));
    }
    if args.backend.workers() == 0 {
        return Err(ServeError::Config(
            "quadsim worker needs --workers of at least 1".to_string(),
        ));
    }
    let store = args.backend.open_store().await?;
    let shared = Arc::new(Shared::new(store));
    let pool = WorkerPool::start(
        Arc::clone(&shared),
        &args.backend,
        quadsim_core::ResourceLimits::default(),
    )?;
    tracing::info!(
        workers = args.backend.workers(),
        pid = std::process::id(),
        "quadsim worker running"
    );
    let health = args.health_file.clone().map(|file| {
        spawn_health_file(
            Arc::clone(&shared),
            file,
            args.backend.workers(),
            pool.stopping(),
        )
    });
    shutdown_signal().await;
    if let Some(h) = health {
        h.abort();
    }
    tracing::info!("shutting down: draining running jobs");
    pool.stop().await;
    tracing::info!("stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::Episode;

    /// Five failing passes say one warning, the success after them one recovery, and a
    /// success without a failure nothing.
    #[test]
    fn a_run_of_failures_is_said_once() {
        let mut e = Episode::default();
        assert!(!e.succeeded());
        let said: Vec<bool> = (0..5).map(|_| e.failed()).collect();
        assert_eq!(said, [true, false, false, false, false]);
        assert!(e.succeeded());
        assert!(!e.succeeded());
        assert!(e.failed());
    }
}
