//! `quadsim serve`: configuration (flags and environment, read once here), the embedded
//! store, the worker pool, retention, and graceful shutdown. On SIGTERM or SIGINT the
//! server stops accepting work (`/readyz` turns 503), running jobs get the drain timeout
//! to finish, and those that do not go back to the queue for the next start.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::Duration;

use clap::{Args, ValueEnum};
use tokio::sync::watch;

use crate::api::{ApiConfig, AppState, build_app};
use crate::runner::fnv1a64;
use crate::store::{SqliteStore, Store, StoreError};
use crate::worker::{Shared, WorkerConfig, spawn};

/// Log line format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum LogFormat {
    /// Human-readable.
    Text,
    /// One JSON object per line.
    Json,
}

/// `quadsim serve` options; each flag has an environment variable.
#[derive(Clone, Debug, Args)]
pub struct ServeArgs {
    /// Address to listen on (port 0 picks a free one).
    #[arg(long, env = "QUADSIM_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: SocketAddr,
    /// Directory of the embedded store (created if missing).
    #[arg(long, env = "QUADSIM_DATA_DIR", default_value = "./quadsim-data")]
    pub data_dir: PathBuf,
    /// Worker threads running simulations (default: the number of cores; 0 serves the API only).
    #[arg(long, env = "QUADSIM_WORKERS")]
    pub workers: Option<usize>,
    /// File of API keys, one per line: `KEY` or `OWNER:KEY`. With keys, /v1 needs a bearer key
    /// and each key sees only its own jobs.
    #[arg(long, env = "QUADSIM_API_KEYS_FILE")]
    pub api_keys_file: Option<PathBuf>,
    /// API keys, comma separated, same syntax as the file.
    #[arg(long, env = "QUADSIM_API_KEYS", hide_env_values = true)]
    pub api_keys: Option<String>,
    /// Log format.
    #[arg(long, env = "QUADSIM_LOG_FORMAT", value_enum, default_value = "text")]
    pub log_format: LogFormat,
    /// Wall-clock budget of one job, s.
    #[arg(long, env = "QUADSIM_JOB_TIMEOUT_S", default_value_t = 600)]
    pub job_timeout_s: u64,
    /// Grace period for running jobs at shutdown, s.
    #[arg(long, env = "QUADSIM_DRAIN_TIMEOUT_S", default_value_t = 20)]
    pub drain_timeout_s: u64,
    /// Queue depth at which submissions get 503.
    #[arg(long, env = "QUADSIM_MAX_QUEUED_JOBS", default_value_t = 10_000)]
    pub max_queued_jobs: i64,
    /// Largest batch (or sweep grid), jobs.
    #[arg(long, env = "QUADSIM_MAX_BATCH_JOBS", default_value_t = 1_000)]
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
            None => (l.to_string(), format!("key-{:016x}", fnv1a64(l.as_bytes()))),
        })
        .collect()
}

/// A server started in this process.
pub struct Running {
    /// The bound address.
    pub addr: SocketAddr,
    /// The shared state (for tests: the store, the metrics).
    pub shared: Arc<Shared>,
    shutdown: watch::Sender<bool>,
    server: tokio::task::JoinHandle<std::io::Result<()>>,
    workers: Vec<tokio::task::JoinHandle<()>>,
    drain: Duration,
}

impl Running {
    /// Graceful stop: stop accepting, let running jobs finish within the drain timeout,
    /// release the rest to the queue, then return.
    pub async fn stop(self) {
        self.shared.draining.store(true, Ordering::SeqCst);
        let _ = self.shutdown.send(true);
        self.shared.work_available.notify_waiters();
        for w in self.workers {
            let _ = tokio::time::timeout(self.drain + Duration::from_secs(5), w).await;
        }
        // In-flight requests (long polls wait at most 30 s) get a bounded grace too.
        let _ = tokio::time::timeout(Duration::from_secs(5), self.server).await;
    }
}

/// Opens the store, starts the workers and the HTTP server.
pub async fn start(args: &ServeArgs) -> Result<Running, ServeError> {
    let store = Store::Sqlite(SqliteStore::open(&args.data_dir).await?);
    let orphans = store.requeue_orphans().await?;
    if orphans > 0 {
        tracing::info!(
            orphans,
            "jobs left running by the previous process are queued again"
        );
    }
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, usize::from));
    let mut keys = HashMap::new();
    if let Some(path) = &args.api_keys_file {
        let text = std::fs::read_to_string(path)
            .map_err(|e| ServeError::Config(format!("{}: {e}", path.display())))?;
        keys.extend(parse_keys(&text));
    }
    if let Some(text) = &args.api_keys {
        keys.extend(parse_keys(text));
    }
    let config = ApiConfig {
        max_body_bytes: args.max_body_bytes,
        max_batch_body_bytes: args.max_batch_body_bytes,
        max_queued_jobs: args.max_queued_jobs,
        max_batch_jobs: args.max_batch_jobs,
        api_keys: (!keys.is_empty()).then_some(keys),
        limits: quadsim_core::ResourceLimits::default(),
        workers,
    };
    let shared = Arc::new(Shared::new(store));
    let (shutdown, shutdown_rx) = watch::channel(false);
    let drain = Duration::from_secs(args.drain_timeout_s);
    let worker_handles = spawn(
        Arc::clone(&shared),
        WorkerConfig {
            workers,
            job_timeout: Duration::from_secs(args.job_timeout_s),
            drain_timeout: drain,
            limits: config.limits,
            before_run: None,
        },
        shutdown_rx.clone(),
    );
    if args.retention_days > 0 {
        let shared = Arc::clone(&shared);
        let keep_ms =
            i64::try_from(args.retention_days.saturating_mul(86_400_000)).unwrap_or(i64::MAX);
        let mut rx = shutdown_rx.clone();
        tokio::spawn(async move {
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
        });
    }
    let app = build_app(AppState {
        shared: Arc::clone(&shared),
        config: Arc::new(config),
    });
    let listener = tokio::net::TcpListener::bind(args.addr).await?;
    let addr = listener.local_addr()?;
    tracing::info!(%addr, workers, data_dir = %args.data_dir.display(), "quadsim listening");
    let mut rx = shutdown_rx;
    let server = tokio::spawn(async move {
        axum::serve(listener, app)
            .with_graceful_shutdown(async move {
                let _ = rx.wait_for(|v| *v).await;
            })
            .await
    });
    Ok(Running {
        addr,
        shared,
        shutdown,
        server,
        workers: worker_handles,
        drain,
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
    crate::telemetry::init_tracing(args.log_format == LogFormat::Json);
    let running = start(&args).await?;
    shutdown_signal().await;
    tracing::info!("shutting down: draining running jobs");
    running.stop().await;
    tracing::info!("stopped");
    Ok(())
}
