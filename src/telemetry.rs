//! Prometheus metrics (text exposition format 0.0.4) and the tracing subscriber. A small
//! registry of our own: a handful of counters, gauges and one histogram need no exporter
//! crate, and the registry lives in the application state (no global recorder, so tests
//! can build many apps in one process).

use std::collections::BTreeMap;
use std::fmt::Write;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// Upper bounds of the job-duration histogram, s.
const DURATION_BUCKETS_S: [f64; 12] = [
    0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];

/// The service's metrics.
#[derive(Debug, Default)]
pub struct Metrics {
    http: Mutex<BTreeMap<(String, String, u16), u64>>,
    finished: Mutex<BTreeMap<String, u64>>,
    duration_buckets: Mutex<[u64; DURATION_BUCKETS_S.len()]>,
    duration_count: AtomicU64,
    duration_sum_us: AtomicU64,
    steps_total: AtomicU64,
    busy_s_us: AtomicU64,
    submitted_total: AtomicU64,
    /// Leases that expired (a worker lost), reaped by this process.
    pub lease_expired: Counter,
}

/// A monotonic counter.
#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    /// Adds `n`.
    pub fn inc_by(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }
    /// The count.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

impl Metrics {
    /// Counts one HTTP response.
    pub fn http(&self, method: &str, route: &str, status: u16) {
        if let Ok(mut m) = self.http.lock() {
            *m.entry((method.to_string(), route.to_string(), status))
                .or_default() += 1;
        }
    }

    /// Counts a submitted run job.
    pub fn submitted(&self, n: u64) {
        self.submitted_total.fetch_add(n, Ordering::Relaxed);
    }

    /// Records a finished job: its final state or outcome, wall time and steps simulated.
    pub fn job_finished(&self, label: &str, wall_s: f64, steps: u64) {
        if let Ok(mut m) = self.finished.lock() {
            *m.entry(label.to_string()).or_default() += 1;
        }
        if let Ok(mut b) = self.duration_buckets.lock() {
            for (i, ub) in DURATION_BUCKETS_S.iter().enumerate() {
                if wall_s <= *ub {
                    b[i] += 1;
                }
            }
        }
        self.duration_count.fetch_add(1, Ordering::Relaxed);
        self.duration_sum_us
            .fetch_add((wall_s * 1e6) as u64, Ordering::Relaxed);
        self.steps_total.fetch_add(steps, Ordering::Relaxed);
        self.busy_s_us
            .fetch_add((wall_s * 1e6) as u64, Ordering::Relaxed);
    }

    /// The exposition text; `jobs` are the current counts by state, `queue` the depth.
    pub fn render(&self, jobs: &[(&str, i64)], queue: i64, workers_busy: usize) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "# HELP quadsim_jobs Run jobs by state.\n# TYPE quadsim_jobs gauge"
        );
        for (state, n) in jobs {
            let _ = writeln!(s, "quadsim_jobs{{state=\"{state}\"}} {n}");
        }
        let _ = writeln!(
            s,
            "# HELP quadsim_queue_depth Run jobs waiting for a worker.\n# TYPE quadsim_queue_depth gauge\nquadsim_queue_depth {queue}"
        );
        let _ = writeln!(
            s,
            "# HELP quadsim_workers_busy Workers running a job.\n# TYPE quadsim_workers_busy gauge\nquadsim_workers_busy {workers_busy}"
        );
        let _ = writeln!(
            s,
            "# HELP quadsim_jobs_submitted_total Run jobs accepted.\n# TYPE quadsim_jobs_submitted_total counter\nquadsim_jobs_submitted_total {}",
            self.submitted_total.load(Ordering::Relaxed)
        );
        let _ = writeln!(
            s,
            "# HELP quadsim_lease_expired_total Leases of lost workers reaped by this process.\n# TYPE quadsim_lease_expired_total counter\nquadsim_lease_expired_total {}",
            self.lease_expired.get()
        );
        let _ = writeln!(
            s,
            "# HELP quadsim_jobs_finished_total Run jobs finished, by outcome or final state.\n# TYPE quadsim_jobs_finished_total counter"
        );
        if let Ok(m) = self.finished.lock() {
            for (k, v) in m.iter() {
                let _ = writeln!(s, "quadsim_jobs_finished_total{{result=\"{k}\"}} {v}");
            }
        }
        let _ = writeln!(
            s,
            "# HELP quadsim_job_run_duration_seconds Wall time of a job on a worker.\n# TYPE quadsim_job_run_duration_seconds histogram"
        );
        if let Ok(b) = self.duration_buckets.lock() {
            for (i, ub) in DURATION_BUCKETS_S.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "quadsim_job_run_duration_seconds_bucket{{le=\"{ub}\"}} {}",
                    b[i]
                );
            }
        }
        let count = self.duration_count.load(Ordering::Relaxed);
        let _ = writeln!(
            s,
            "quadsim_job_run_duration_seconds_bucket{{le=\"+Inf\"}} {count}"
        );
        let _ = writeln!(
            s,
            "quadsim_job_run_duration_seconds_sum {}",
            self.duration_sum_us.load(Ordering::Relaxed) as f64 / 1e6
        );
        let _ = writeln!(s, "quadsim_job_run_duration_seconds_count {count}");
        let steps = self.steps_total.load(Ordering::Relaxed);
        let busy = self.busy_s_us.load(Ordering::Relaxed) as f64 / 1e6;
        let _ = writeln!(
            s,
            "# HELP quadsim_sim_steps_total Integration steps simulated.\n# TYPE quadsim_sim_steps_total counter\nquadsim_sim_steps_total {steps}"
        );
        let rate = if busy > 0.0 { steps as f64 / busy } else { 0.0 };
        let _ = writeln!(
            s,
            "# HELP quadsim_sim_steps_per_second Simulated steps per second of worker time, since start.\n# TYPE quadsim_sim_steps_per_second gauge\nquadsim_sim_steps_per_second {rate:.0}"
        );
        let _ = writeln!(
            s,
            "# HELP http_server_requests_total HTTP responses by route and status.\n# TYPE http_server_requests_total counter"
        );
        if let Ok(m) = self.http.lock() {
            for ((method, route, status), v) in m.iter() {
                let _ = writeln!(
                    s,
                    "http_server_requests_total{{method=\"{method}\",route=\"{route}\",status=\"{status}\"}} {v}"
                );
            }
        }
        s
    }
}

/// Installs the tracing subscriber: `RUST_LOG`-style filter (default `info`), JSON lines
/// when `json`, else human-readable text.
pub fn init_tracing(json: bool) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        // Colours only for a person at a terminal: a file or a log collector gets text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr);
    let _ = if json {
        builder.json().try_init()
    } else {
        builder.try_init()
    };
}
