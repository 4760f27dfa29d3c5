//! `quadsim batch FILE.json`: the body of a `POST /v1/batches` run here, on every core,
//! with no server and no store. The study is expanded by the same code as the service's
//! ([`crate::study`]), each child is run by the same functions as a worker's, and the
//! tables are built by the same builders ([`crate::output::MetricsWriter`],
//! [`crate::output::Aggregates`]): the metrics table equals the service's but for its
//! `job_id` column (null here: there are no jobs) and its `quadsim.batch` metadata.
//!
//! Children are handed to N simulation threads by a shared counter (whichever is free
//! takes the next), and their rows are kept by index, so the tables are in the study's
//! order whatever the threads' speeds. On a terminal, stderr shows jobs done, the rate
//! and the time left.

use std::io::{IsTerminal, Write};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, mpsc};
use std::time::{Duration, Instant};

use clap::Args;
use quadsim_core::ResourceLimits;
use serde_json::{Map, Value};

use crate::cli::error::CliError;
use crate::output::{
    Aggregates, LabelColumn, MetricsWriter, StreamError, StudyRow, Table, spool_file, summary_json,
    write_table_json,
};
use crate::runner::{meta_for, run_parquet, run_summary};
use crate::scenario::ScenarioFile;
use crate::study::{Keep, Refusal, Study, Verdict};

/// `quadsim batch`.
#[derive(Debug, Args)]
pub struct BatchArgs {
    /// Batch document (JSON): the body of `POST /v1/batches`.
    pub file: PathBuf,
    /// Simulation threads (default: one per core).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Write the metrics table (one row per job) here: `.parquet` or `.json`.
    #[arg(long, value_name = "FILE")]
    pub metrics: Option<PathBuf>,
    /// Write the aggregates (one row per grid cell) here: `.parquet` or `.json`. Without
    /// `--metrics` or `--summary` the aggregates are printed as JSON.
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// What each job keeps (default: the document's `keep`); `samples` needs
    /// `--samples-dir`.
    #[arg(long, value_parser = ["samples", "summary"])]
    pub keep: Option<String>,
    /// With `--keep samples`: each job's Parquet result as `DIR/NNNNNN.parquet` (its index).
    #[arg(long, value_name = "DIR")]
    pub samples_dir: Option<PathBuf>,
}

/// A child's end: its state, outcome and summary (a failed one has neither).
#[derive(Clone, Debug)]
struct Ended {
    state: &'static str,
    outcome: Option<String>,
    summary: Option<Value>,
}

/// The largest batch the CLI takes: its rows are kept until the tables are written.
const MAX_JOBS: usize = 1_000_000;

/// Runs the batch document at `args.file`.
pub fn cmd_batch(args: &BatchArgs) -> Result<(), CliError> {
    let usage = |m: String| CliError::Usage(format!("{}: {m}", args.file.display()));
    let text = std::fs::read(&args.file).map_err(|e| usage(format!("cannot read: {e}")))?;
    let body: Value = serde_json::from_slice(&text).map_err(|e| usage(format!("not JSON: {e}")))?;
    let study =
        Study::parse(&body, MAX_JOBS).map_err(|p| usage(format!("{}: {}", p.pointer, p.detail)))?;
    let keep = match args.keep.as_deref() {
        Some(k) => Keep::parse(k).unwrap_or(Keep::Summary),
        None => study.keep,
    };
    if keep == Keep::Samples && args.samples_dir.is_none() {
        return Err(CliError::Usage(
            "keeping samples needs --samples-dir DIR (or --keep summary)".into(),
        ));
    }
    if let Some(dir) = &args.samples_dir {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError::Failed(format!("{}: {e}", dir.display())))?;
    }
    // Every child is checked before any runs, by the service's expansion: a listed or
    // swept one that is invalid refuses the batch (exit 2), as the service's 422 does; an
    // invalid draw refuses it too, fails alone or is skipped, as `on_invalid` says.
    let limits = ResourceLimits::default();
    let mut labels: Vec<Map<String, Value>> = Vec::with_capacity(study.len());
    let mut files: Vec<(usize, Option<ScenarioFile>)> = Vec::with_capacity(study.len());
    let expansion = study
        .expand(&limits, |k, child, verdict| {
            files.push((
                k,
                match verdict {
                    Verdict::Run(f) => Some(*f),
                    Verdict::Fail(_) => None,
                },
            ));
            labels.push(child.label);
        })
        .map_err(|r| usage(refusal_text(&r)))?;
    if expansion.skipped > 0 {
        let _ = writeln!(
            std::io::stderr().lock(),
            "{} invalid draw{} skipped (on_invalid: skip)",
            expansion.skipped,
            if expansion.skipped == 1 { "" } else { "s" }
        );
    }
    let threads = args
        .workers
        .unwrap_or_else(crate::server::cores)
        .clamp(1, study.len().max(1));
    let ended = run_all(&files, keep, args.samples_dir.as_deref(), threads)?;

    let mut aggregates = Aggregates::new(study.grid_paths());
    let rows = || {
        labels.iter().zip(&ended).map(|(label, end)| StudyRow {
            job_id: None,
            state: end.state,
            outcome: end.outcome.as_deref(),
            label,
            summary: end.summary.as_ref(),
        })
    };
    rows().for_each(|row| aggregates.push(row));
    let meta = vec![(
        "quadsim.batch".to_string(),
        study.name.clone().unwrap_or_default(),
    )];
    if let Some(path) = &args.metrics {
        write_metrics(path, study.label_columns(), &meta, rows())?;
    }
    let summary = aggregates.into_table(meta);
    match &args.summary {
        Some(path) => write_table(summary, path)?,
        None if args.metrics.is_none() => {
            let mut stdout = std::io::stdout().lock();
            let _ = writeln!(stdout, "{}", summary.to_json());
        }
        None => {}
    }
    Ok(())
}

/// A refused study as the CLI says it: the pointer, the cell or draw, each problem.
fn refusal_text(r: &Refusal) -> String {
    match r {
        Refusal::Document(p) => format!("{}: {}", p.pointer, p.detail),
        Refusal::Scenario {
            pointer,
            context,
            problems,
        } => {
            let mut m = format!("{pointer} is invalid");
            if !context.is_empty() {
                m = format!("{pointer}, {context}");
            }
            for problem in &problems.problems {
                m.push_str(&format!("\n  {}: {}", problem.path, problem.message));
            }
            m
        }
    }
}

/// Runs every valid child on `threads` threads; the ends in the study's order.
fn run_all(
    files: &[(usize, Option<ScenarioFile>)],
    keep: Keep,
    samples_dir: Option<&Path>,
    threads: usize,
) -> Result<Vec<Ended>, CliError> {
    let limits = ResourceLimits::default();
    let next = AtomicUsize::new(0);
    let slots: Mutex<Vec<Option<Ended>>> = Mutex::new(vec![None; files.len()]);
    let failure: Mutex<Option<CliError>> = Mutex::new(None);
    let (done, ticks) = mpsc::channel::<()>();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            let done = done.clone();
            let (next, slots, failure, limits) = (&next, &slots, &failure, &limits);
            scope.spawn(move || {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some((index, file)) = files.get(k) else {
                        return;
                    };
                    let end = match file {
                        None => Ok(Ended {
                            state: "failed",
                            outcome: None,
                            summary: None,
                        }),
                        Some(f) => run_one(f, limits, keep, samples_dir, *index),
                    };
                    match end {
                        Ok(e) => {
                            if let Ok(mut s) = slots.lock() {
                                s[k] = Some(e);
                            }
                        }
                        Err(e) => {
                            if let Ok(mut f) = failure.lock() {
                                f.get_or_insert(e);
                            }
                            // Stop handing out work: the batch has failed.
                            next.store(usize::MAX / 2, Ordering::Relaxed);
                        }
                    }
                    let _ = done.send(());
                }
            });
        }
        drop(done);
        report_progress(&ticks, files.len());
    });
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    let slots = slots.into_inner().unwrap_or_default();
    Ok(slots
        .into_iter()
        .map(|s| {
            s.unwrap_or(Ended {
                state: "failed",
                outcome: None,
                summary: None,
            })
        })
        .collect())
}

/// One child, as a worker runs it: provenance from its canonical text, then the summary
/// only or the Parquet result too.
fn run_one(
    file: &ScenarioFile,
    limits: &ResourceLimits,
    keep: Keep,
    samples_dir: Option<&Path>,
    k: usize,
) -> Result<Ended, CliError> {
    let scenario = file
        .to_scenario(limits)
        .map_err(|p| CliError::Failed(format!("child {k} no longer validates: {p}")))?;
    let meta = meta_for(file, &scenario, file.canonical_json());
    let go = |_| ControlFlow::Continue(());
    let (meta, summary) = match (keep, samples_dir) {
        (Keep::Samples, Some(dir)) => {
            let path = dir.join(format!("{k:06}.parquet"));
            let failed =
                |e: &dyn std::fmt::Display| CliError::Failed(format!("{}: {e}", path.display()));
            let out =
                std::io::BufWriter::new(std::fs::File::create(&path).map_err(|e| failed(&e))?);
            let (meta, summary, mut out) =
                run_parquet(meta, &scenario, out, go).map_err(|e| failed(&e))?;
            out.flush().map_err(|e| failed(&e))?;
            (meta, summary)
        }
        _ => run_summary(meta, &scenario, go),
    };
    Ok(Ended {
        state: "succeeded",
        outcome: Some(summary.outcome.name().to_string()),
        summary: Some(summary_json(&meta, &summary)),
    })
}

/// Jobs done, rate and time left on stderr, when it is a terminal, until every thread
/// has hung up.
fn report_progress(ticks: &mpsc::Receiver<()>, total: usize) {
    let tty = std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut done = 0usize;
    let mut shown = Instant::now();
    loop {
        match ticks.recv_timeout(Duration::from_millis(200)) {
            Ok(()) => done += 1,
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if tty && (shown.elapsed() >= Duration::from_millis(200) || done == total) {
            shown = Instant::now();
            let rate = done as f64 / started.elapsed().as_secs_f64().max(1e-9);
            let eta = (total - done.min(total)) as f64 / rate.max(1e-9);
            let mut err = std::io::stderr().lock();
            let _ = write!(
                err,
                "\r{done}/{total} jobs  {rate:.0} jobs/s  {eta:.0} s left   "
            );
        }
    }
    if tty {
        let _ = writeln!(std::io::stderr().lock());
    }
}

/// A table file's format, by its extension.
fn table_format(path: &Path) -> Result<TableFormat, CliError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("parquet") => Ok(TableFormat::Parquet),
        Some("json") => Ok(TableFormat::Json),
        _ => Err(CliError::Usage(format!(
            "{}: must end in .json or .parquet",
            path.display()
        ))),
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum TableFormat {
    Parquet,
    Json,
}

fn failed(path: &Path) -> impl Fn(&dyn std::fmt::Display) -> CliError + '_ {
    move |e| CliError::Failed(format!("{}: {e}", path.display()))
}

/// Writes a table as `.parquet` or `.json` (by the extension).
fn write_table(table: Table, path: &Path) -> Result<(), CliError> {
    let bytes = match table_format(path)? {
        TableFormat::Parquet => table.to_parquet().map_err(|e| failed(path)(&e))?,
        TableFormat::Json => serde_json::to_vec(&table.to_json()).map_err(|e| failed(path)(&e))?,
    };
    std::fs::write(path, bytes).map_err(|e| failed(path)(&e))
}

/// Writes the metrics table by the writer the service streams with: the same bytes.
fn write_metrics<'a>(
    path: &Path,
    labels: Vec<LabelColumn>,
    meta: &[(String, String)],
    rows: impl Iterator<Item = StudyRow<'a>>,
) -> Result<(), CliError> {
    let format = table_format(path)?;
    let fail = failed(path);
    let parquet = |out: std::fs::File| -> Result<std::fs::File, StreamError> {
        let mut table = MetricsWriter::new(out, labels, meta)?;
        for row in rows {
            table.push(row)?;
        }
        table.finish()
    };
    let file = std::fs::File::create(path).map_err(|e| fail(&e))?;
    match format {
        TableFormat::Parquet => parquet(file).map(drop).map_err(|e| fail(&e)),
        TableFormat::Json => {
            let spool = parquet(spool_file().map_err(|e| fail(&e))?).map_err(|e| fail(&e))?;
            let mut out = std::io::BufWriter::new(file);
            write_table_json(spool, &mut out).map_err(|e| fail(&e))?;
            out.flush().map_err(|e| fail(&e))
        }
    }
}
