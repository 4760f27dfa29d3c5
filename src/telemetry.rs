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

/// Upper bounds of the HTTP request-duration histogram, s (long polls end near 30 s).
const HTTP_BUCKETS_S: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];

/// Requests of one (method, route, status): count, duration sum and buckets.
#[derive(Debug, Default)]
struct HttpSeries {
    count: u64,
    sum_s: f64,
    buckets: [u64; HTTP_BUCKETS_S.len()],
}

/// The service's metrics.
#[derive(Debug, Default)]
pub struct Metrics {
    http: Mutex<BTreeMap<(String, String, u16), HttpSeries>>,
    /// Open HTTP connections.
    pub connections_open: std::sync::atomic::AtomicI64,
    /// Times the connection cap was reached.
    pub connection_cap_reached: Counter,
    finished: Mutex<BTreeMap<String, u64>>,
    duration_buckets: Mutex<[u64; DURATION_BUCKETS_S.len()]>,
    duration_count: AtomicU64,
    duration_sum_us: AtomicU64,
    steps_total: AtomicU64,
    busy_s_us: AtomicU64,
    submitted_total: AtomicU64,
    /// Leases that expired (a worker lost), reaped by this process.
    pub lease_expired: Counter,
    /// Claims by this process's workers.
    pub claims: Counter,
    /// Jobs those claims took (a claim takes several children of one batch at once).
    pub claimed_jobs: Counter,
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
    /// Counts one HTTP response and its duration.
    pub fn http(&self, method: &str, route: &str, status: u16, seconds: f64) {
        if let Ok(mut m) = self.http.lock() {
            let series = m
                .entry((method.to_string(), route.to_string(), status))
                .or_default();
            series.count += 1;
            series.sum_s += seconds;
            for (b, ub) in series.buckets.iter_mut().zip(HTTP_BUCKETS_S) {
                if seconds <= ub {
                    *b += 1;
                }
            }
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

    /// The exposition text; `jobs` are the current counts by state, `queue` the depth
    /// (`None`: the store did not answer).
    pub fn render(&self, jobs: &[(&str, i64)], queue: Option<i64>, workers_busy: usize) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "# HELP quadsim_jobs Run jobs by state.\n# TYPE quadsim_jobs gauge"
        );
        for (state, n) in jobs {
            let _ = writeln!(s, "quadsim_jobs{{state=\"{state}\"}} {n}");
        }
        if let Some(queue) = queue {
            scalar(
                &mut s,
                "quadsim_queue_depth",
                "gauge",
                "Run jobs waiting for a worker.",
                queue,
            );
        }
        scalar(
            &mut s,
            "quadsim_workers_busy",
            "gauge",
            "Workers running a job.",
            workers_busy,
        );
        scalar(
            &mut s,
            "quadsim_jobs_submitted_total",
            "counter",
            "Run jobs accepted.",
            self.submitted_total.load(Ordering::Relaxed),
        );
        scalar(
            &mut s,
            "quadsim_lease_expired_total",
            "counter",
            "Leases of lost workers reaped by this process.",
            self.lease_expired.get(),
        );
        scalar(
            &mut s,
            "quadsim_worker_claims_total",
            "counter",
            "Claims by this process's workers (each a chunk of one or more jobs).",
            self.claims.get(),
        );
        scalar(
            &mut s,
            "quadsim_worker_claimed_jobs_total",
            "counter",
            "Jobs taken by those claims.",
            self.claimed_jobs.get(),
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
        scalar(
            &mut s,
            "quadsim_sim_steps_total",
            "counter",
            "Integration steps simulated.",
            steps,
        );
        let rate = if busy > 0.0 { steps as f64 / busy } else { 0.0 };
        scalar(
            &mut s,
            "quadsim_sim_steps_per_second",
            "gauge",
            "Simulated steps per second of worker time, since start.",
            format!("{rate:.0}"),
        );
        let _ = writeln!(
            s,
            "# HELP http_server_requests_total HTTP responses by route and status.\n# TYPE http_server_requests_total counter"
        );
        if let Ok(m) = self.http.lock() {
            for ((method, route, status), v) in m.iter() {
                let _ = writeln!(
                    s,
                    "http_server_requests_total{{method=\"{method}\",route=\"{route}\",status=\"{status}\"}} {}",
                    v.count
                );
            }
            let _ = writeln!(
                s,
                "# HELP http_server_request_duration_seconds HTTP request duration by route and status (to the response head; a streamed body may go on).\n# TYPE http_server_request_duration_seconds histogram"
            );
            for ((method, route, status), v) in m.iter() {
                let labels = format!("method=\"{method}\",route=\"{route}\",status=\"{status}\"");
                for (ub, n) in HTTP_BUCKETS_S.iter().zip(v.buckets) {
                    let _ = writeln!(
                        s,
                        "http_server_request_duration_seconds_bucket{{{labels},le=\"{ub}\"}} {n}"
                    );
                }
                let _ = writeln!(
                    s,
                    "http_server_request_duration_seconds_bucket{{{labels},le=\"+Inf\"}} {}\nhttp_server_request_duration_seconds_sum{{{labels}}} {}\nhttp_server_request_duration_seconds_count{{{labels}}} {}",
                    v.count, v.sum_s, v.count
                );
            }
        }
        scalar(
            &mut s,
            "quadsim_http_connections_open",
            "gauge",
            "Open HTTP connections.",
            self.connections_open.load(Ordering::Relaxed),
        );
        scalar(
            &mut s,
            "quadsim_http_connection_cap_reached_total",
            "counter",
            "Times the connection cap was reached.",
            self.connection_cap_reached.get(),
        );
        let _ = writeln!(
            s,
            "# HELP quadsim_build_info The running build.\n# TYPE quadsim_build_info gauge\nquadsim_build_info{{version=\"{}\",engine_version=\"{}\"}} 1",
            env!("CARGO_PKG_VERSION"),
            quadsim_core::ENGINE_VERSION
        );
        process_metrics(&mut s);
        s
    }

    /// Store health for the exposition: 1 when reachable / writable.
    pub fn render_store(s: &mut String, reachable: bool, writable: bool) {
        scalar(
            s,
            "quadsim_store_up",
            "gauge",
            "The job store answers (1) or not (0).",
            u8::from(reachable),
        );
        scalar(
            s,
            "quadsim_store_writable",
            "gauge",
            "The job store accepts writes (1) or is full (0).",
            u8::from(writable),
        );
    }
}

/// One metric without labels: its HELP and TYPE lines, then its value.
fn scalar(s: &mut String, name: &str, kind: &str, help: &str, value: impl std::fmt::Display) {
    let _ = writeln!(
        s,
        "# HELP {name} {help}\n# TYPE {name} {kind}\n{name} {value}"
    );
}

/// Clock ticks per second of `/proc/self/stat`'s CPU times: 100 on every Linux since 2.6
/// (USER_HZ is fixed for user space; reading it would need libc's sysconf, unsafe).
const USER_HZ: f64 = 100.0;

/// The Prometheus client libraries' standard `process_*` metrics, from `/proc/self`
/// (Linux; elsewhere none are written).
fn process_metrics(s: &mut String) {
    let Ok(stat) = std::fs::read_to_string("/proc/self/stat") else {
        return;
    };
    // Fields after the command name, which may hold spaces: utime is field 14, stime 15,
    // starttime 22, counted from 1.
    let Some(rest) = stat.rfind(')').map(|i| &stat[i + 2..]) else {
        return;
    };
    let f: Vec<&str> = rest.split(' ').collect();
    let num = |i: usize| {
        f.get(i - 3)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    let cpu = (num(14) + num(15)) / USER_HZ;
    // Memory from /proc/self/status, in kB there: no page size to assume.
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    let kb = |key: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse::<f64>().ok())
            .map_or(0.0, |v| v * 1024.0)
    };
    let open_fds = std::fs::read_dir("/proc/self/fd").map_or(0, |d| d.count());
    let max_fds = std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|l| {
            l.lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3).map(str::to_string))
        })
        .and_then(|v| v.parse::<f64>().ok())
        .unwrap_or(0.0);
    let boot = std::fs::read_to_string("/proc/stat").ok().and_then(|t| {
        t.lines()
            .find_map(|l| l.strip_prefix("btime "))
            .and_then(|v| v.trim().parse::<f64>().ok())
    });
    scalar(
        s,
        "process_cpu_seconds_total",
        "counter",
        "Total user and system CPU time spent in seconds.",
        cpu,
    );
    scalar(
        s,
        "process_resident_memory_bytes",
        "gauge",
        "Resident memory size in bytes.",
        kb("VmRSS:"),
    );
    scalar(
        s,
        "process_virtual_memory_bytes",
        "gauge",
        "Virtual memory size in bytes.",
        kb("VmSize:"),
    );
    scalar(
        s,
        "process_open_fds",
        "gauge",
        "Number of open file descriptors.",
        open_fds,
    );
    scalar(
        s,
        "process_max_fds",
        "gauge",
        "Maximum number of open file descriptors.",
        max_fds,
    );
    if let Some(boot) = boot {
        scalar(
            s,
            "process_start_time_seconds",
            "gauge",
            "Start time of the process since unix epoch in seconds.",
            boot + num(22) / USER_HZ,
        );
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
