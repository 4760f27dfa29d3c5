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
use crate::output::{Aggregates, StudyRow, long_form, summary_json};
use crate::runner::{meta_for, run_parquet, run_summary};
use crate::scenario::ScenarioFile;
use crate::study::{Keep, Refusal, Study, Verdict};

mod merge;
mod tables;
pub use merge::{MergeArgs, Shard, cmd_merge};
use tables::{render_cells, write_metrics, write_table};

/// `quadsim batch`.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct BatchArgs {
    /// `merge`: the summary (and metrics) of a sharded study from its parts.
    #[command(subcommand)]
    pub command: Option<BatchCommand>,
    /// Batch document (JSON): the body of `POST /v1/batches`.
    #[arg(required = true)]
    pub file: Option<PathBuf>,
    /// Run one deterministic slice of the study, `K/N` (0 ≤ K < N): children
    /// ⌊K·n/N⌋ to ⌊(K+1)·n/N⌋ − 1, in a process (or machine) of its own; every shard still
    /// checks the whole study, so all of them refuse what one would. Its `--metrics` part
    /// carries the shard in its metadata, and `quadsim batch merge` makes the study's
    /// summary from the parts.
    #[arg(long, value_name = "K/N", value_parser = Shard::parse)]
    pub shard: Option<Shard>,
    /// Check and expand the study, run nothing, and print what would run (as
    /// `POST /v1/batches?dry_run=true` answers): jobs, cells, failed and skipped draws,
    /// the first invalid draw.
    #[arg(long)]
    pub dry_run: bool,
    /// Simulation threads (default: one per core).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Write the metrics table (one row per job) here: `.parquet` or `.json`.
    #[arg(long, value_name = "FILE")]
    pub metrics: Option<PathBuf>,
    /// Write the aggregates (one row per grid cell) here: `.parquet` or `.json`. Without
    /// an output file a compact table of the cells is printed.
    #[arg(long, value_name = "FILE")]
    pub summary: Option<PathBuf>,
    /// Write the aggregates in long form (one row per cell and statistic: `cell`, the
    /// swept values, `metric`, `stat`, `value`, `unit`) here: `.parquet` or `.json`.
    #[arg(long, value_name = "FILE")]
    pub summary_long: Option<PathBuf>,
    /// What each job keeps (default: the document's `keep`); `samples` needs
    /// `--samples-dir`.
    #[arg(long, value_parser = ["samples", "summary"])]
    pub keep: Option<String>,
    /// With `--keep samples`: each job's Parquet result as `DIR/NNNNNN.parquet` (its index).
    #[arg(long, value_name = "DIR")]
    pub samples_dir: Option<PathBuf>,
}

/// What `quadsim batch` does besides running a study.
#[derive(Debug, clap::Subcommand)]
pub enum BatchCommand {
    /// The summary (and the whole metrics table) of a sharded study from its parts.
    Merge(MergeArgs),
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

/// Runs the batch document at `args.file` (or the subcommand).
pub fn cmd_batch(args: &BatchArgs) -> Result<(), CliError> {
    let file = match (&args.command, &args.file) {
        (Some(BatchCommand::Merge(m)), _) => return cmd_merge(m),
        (None, Some(file)) => file,
        (None, None) => return Err(CliError::Usage("give the batch document".into())),
    };
    let usage = |m: String| CliError::Usage(format!("{}: {m}", file.display()));
    let text = std::fs::read(file).map_err(|e| usage(format!("cannot read: {e}")))?;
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
    let slice = args
        .shard
        .map_or(0..study.len(), |shard| shard.range(study.len()));
    let expansion = study
        .expand(&limits, |k, child, verdict| {
            if !slice.contains(&k) {
                return;
            }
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
    if args.dry_run {
        let first = expansion.first_invalid.as_ref().map(|f| {
            let problems: Vec<Value> = f
                .problems
                .problems
                .iter()
                .map(|p| serde_json::json!({ "path": p.path, "detail": p.message }))
                .collect();
            serde_json::json!({ "index": f.index, "label": f.label, "problems": problems })
        });
        let answer = serde_json::json!({
            "dry_run": true,
            "jobs": expansion.jobs,
            "cells": study.cells(),
            "failed": expansion.failed,
            "skipped": expansion.skipped,
            "first_invalid": first,
        });
        let _ = writeln!(std::io::stdout().lock(), "{answer}");
        return Ok(());
    }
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
    let mut meta = vec![
        (
            "quadsim.batch".to_string(),
            study.name.clone().unwrap_or_default(),
        ),
        // What `quadsim batch merge` needs of the study to aggregate its parts.
        (
            merge::GRID_KEY.to_string(),
            Value::from(study.grid_paths()).to_string(),
        ),
    ];
    if let Some(shard) = args.shard {
        meta.push((merge::SHARD_KEY.to_string(), shard.to_string()));
    }
    if let Some(path) = &args.metrics {
        write_metrics(path, study.label_columns(), &meta, rows())?;
    }
    let summary = aggregates.into_table(meta);
    if let Some(path) = &args.summary_long {
        write_table(long_form(&summary), path)?;
    }
    if args.metrics.is_none() && args.summary.is_none() && args.summary_long.is_none() {
        let mut stdout = std::io::stdout().lock();
        let _ = write!(stdout, "{}", render_cells(&summary));
    }
    if let Some(path) = &args.summary {
        write_table(summary, path)?;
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
    let (done, ticks) = mpsc::channel::<Tick>();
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
                    let tick = match end {
                        Ok(e) => {
                            let tick = Tick::of(&e);
                            if let Ok(mut s) = slots.lock() {
                                s[k] = Some(e);
                            }
                            tick
                        }
                        Err(e) => {
                            if let Ok(mut f) = failure.lock() {
                                f.get_or_insert(e);
                            }
                            // Stop handing out work: the batch has failed.
                            next.store(usize::MAX / 2, Ordering::Relaxed);
                            Tick::Failed
                        }
                    };
                    let _ = done.send(tick);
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

/// How a child ended, as the progress line counts it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Tick {
    /// Ran and ended `completed` or `goal_reached`.
    Success,
    /// Ran and ended otherwise (`diverged`, `collided`, …).
    Unsuccessful,
    /// Did not run (an invalid draw, a run error).
    Failed,
}

impl Tick {
    fn of(e: &Ended) -> Tick {
        match (e.state, e.outcome.as_deref()) {
            ("succeeded", Some("completed" | "goal_reached")) => Tick::Success,
            ("succeeded", _) => Tick::Unsuccessful,
            _ => Tick::Failed,
        }
    }
}

/// The progress of a study's run: children ended, by how.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
struct Progress {
    success: usize,
    unsuccessful: usize,
    failed: usize,
}

impl Progress {
    fn add(&mut self, t: Tick) {
        match t {
            Tick::Success => self.success += 1,
            Tick::Unsuccessful => self.unsuccessful += 1,
            Tick::Failed => self.failed += 1,
        }
    }

    fn done(&self) -> usize {
        self.success + self.unsuccessful + self.failed
    }

    /// The progress line: jobs done, how they ended, the rate and the time left.
    fn line(&self, total: usize, elapsed_s: f64) -> String {
        let done = self.done();
        let rate = done as f64 / elapsed_s.max(1e-9);
        let eta = (total - done.min(total)) as f64 / rate.max(1e-9);
        format!(
            "{done}/{total} jobs ({} unsuccessful, {} failed)  {rate:.0} jobs/s  {eta:.0} s left",
            self.unsuccessful, self.failed
        )
    }

    /// The last line: how many ran, how they ended, how long it took.
    fn summary(&self, elapsed_s: f64) -> String {
        let done = self.done();
        format!(
            "{done} jobs in {elapsed_s:.1} s ({:.0} jobs/s): {} successful, {} unsuccessful, {} failed",
            done as f64 / elapsed_s.max(1e-9),
            self.success,
            self.unsuccessful,
            self.failed
        )
    }
}

/// Jobs done (and how they ended), rate and time left on stderr, when it is a terminal,
/// until every thread has hung up; then a summary line.
fn report_progress(ticks: &mpsc::Receiver<Tick>, total: usize) {
    let tty = std::io::stderr().is_terminal();
    let started = Instant::now();
    let mut progress = Progress::default();
    let mut shown = Instant::now();
    loop {
        match ticks.recv_timeout(Duration::from_millis(200)) {
            Ok(t) => progress.add(t),
            Err(mpsc::RecvTimeoutError::Timeout) => {}
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
        if tty && (shown.elapsed() >= Duration::from_millis(200) || progress.done() == total) {
            shown = Instant::now();
            let line = progress.line(total, started.elapsed().as_secs_f64());
            let _ = write!(std::io::stderr().lock(), "\r{line}   ");
        }
    }
    if tty {
        let summary = progress.summary(started.elapsed().as_secs_f64());
        let _ = writeln!(std::io::stderr().lock(), "\n{summary}");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_progress_line_counts_how_children_ended_and_the_last_line_sums_them() {
        let mut p = Progress::default();
        for t in [
            Tick::Success,
            Tick::Success,
            Tick::Unsuccessful,
            Tick::Failed,
        ] {
            p.add(t);
        }
        assert_eq!(
            p.line(8, 2.0),
            "4/8 jobs (1 unsuccessful, 1 failed)  2 jobs/s  2 s left"
        );
        assert_eq!(
            p.summary(2.0),
            "4 jobs in 2.0 s (2 jobs/s): 2 successful, 1 unsuccessful, 1 failed"
        );
    }

    #[test]
    fn the_cells_table_has_a_line_per_cell_with_its_success_rate_and_headline_metrics() {
        let mut a = Aggregates::new(vec!["controller.kp".into()]);
        for (kp, outcome) in [(4.0, "completed"), (4.0, "diverged"), (16.0, "completed")] {
            let label = Map::from_iter([("controller.kp".to_string(), serde_json::json!(kp))]);
            let summary = serde_json::json!({"metrics": {"position_error_max_m": 0.25}});
            a.push(StudyRow {
                job_id: None,
                state: "succeeded",
                outcome: Some(outcome),
                label: &label,
                summary: Some(&summary),
            });
        }
        let text = render_cells(&a.into_table(Vec::new()));
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 3, "{text}");
        assert!(
            lines[0].starts_with("controller.kp  jobs  failed  success  95% CI"),
            "{text}"
        );
        assert!(lines[0].contains("position_error_max_m p50  p95"), "{text}");
        assert!(
            !lines[0].contains("settling"),
            "a metric no cell has is left out: {text}"
        );
        assert!(
            lines[1].starts_with("4.0000         2     0       0.5000"),
            "{text}"
        );
    }
}
