//! The `quadsim` command line: `run`, `compare` and `validate` a scenario file without
//! any server. Exit codes: 0 success (whatever the run's outcome), 2 a bad file or bad
//! arguments (nothing written), 1 anything else (an output that cannot be written).
//! Progress goes to stderr only when stderr is a terminal.

use std::io::{IsTerminal, Write};

use crate::plot::report::{comparison_report, run_report};
use crate::plot::{FIGURES, RunData, figure};
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};
use quadsim_core::ResourceLimits;
use serde_json::Value;

use crate::output::{ParquetSource, ResultMeta, summary_json, write_parquet, write_run_json};
use crate::runner::{
    RunResult, comparison_files, comparison_table, meta_for, run_collect, run_comparison,
    run_parquet, run_summary,
};
use crate::scenario::{ScenarioFile, ScenarioProblems, parse};

pub mod error;
mod health;
mod samples;

pub use self::error::CliError;
pub use self::health::{HealthcheckArgs, cmd_healthcheck};

/// quadsim: quadrotor simulation for control and planning research (NED, SI units).
#[derive(Debug, Parser)]
#[command(name = "quadsim", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run a scenario and print its summary (outcome, metrics, events) as JSON.
    Run(RunArgs),
    /// Run one scenario under several controllers and print the metrics side by side.
    Compare(CompareArgs),
    /// Check a scenario file and report every problem with its JSON path.
    Validate(ValidateArgs),
    /// Run a batch document (the body of `POST /v1/batches`: a list, a sweep, draws) on
    /// every core, writing the metrics and aggregate tables the service would serve.
    Batch(crate::batch::BatchArgs),
    /// Start the service and show a client session against it (the README's first command).
    Demo(crate::server::ServeArgs),
    /// Serve the HTTP API with a worker pool and the embedded store.
    Serve(crate::server::ServeArgs),
    /// Run workers only (no HTTP) on a PostgreSQL store shared with `serve` replicas.
    Worker(crate::server::WorkerArgs),
    /// Print the OpenAPI document of `quadsim serve` with these flags (its limits and its
    /// security); without flags, the committed `openapi/openapi.json`.
    Openapi(crate::server::ServeArgs),
    /// Exit 0 when this container's process is healthy: `serve` answers `GET /readyz` with
    /// 200, or a worker's health file is fresh (the image's HEALTHCHECK, a Kubernetes exec probe).
    Healthcheck(HealthcheckArgs),
    /// Print the JSON Schema of a scenario file (the committed `openapi/scenario.schema.json`).
    Schema,
    /// Print a shell completion script (`quadsim completions bash > /etc/bash_completion.d/quadsim`).
    Completions {
        /// bash, zsh, fish, elvish or powershell.
        shell: clap_complete::Shell,
    },
}

/// `quadsim run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Scenario file (JSON).
    pub file: PathBuf,
    /// Also write the full result (samples and summary): `.json` or `.parquet`.
    #[arg(long, short)]
    pub output: Option<PathBuf>,
    /// Also write every figure as `DIR/NAME.svg` (created if missing) and `DIR/report.html`.
    #[arg(long, value_name = "DIR")]
    pub plots: Option<PathBuf>,
    /// A sampled planner's samples from a CSV or Parquet file (columns `t_s`, `x_m`,
    /// `y_m`, `z_m`, optionally `yaw_rad`, `vx_m_s`…, `ax_m_s2`…), in place of the file's.
    #[arg(long, value_name = "FILE.csv|FILE.parquet")]
    pub samples: Option<PathBuf>,
}

/// `quadsim compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Scenario file (JSON).
    pub file: PathBuf,
    /// Controllers, comma separated; gains from the file or the documented defaults.
    // The kinds the format knows, so an unknown one is an error of this argument (with
    // the kinds listed), not of the scenario file.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "hierarchical,geometric",
        value_parser = clap::builder::PossibleValuesParser::new(
            crate::scenario::ControllerFile::KINDS.iter().copied()
        )
    )]
    pub controllers: Vec<String>,
    /// Print the table as JSON.
    #[arg(long)]
    pub json: bool,
    /// Also write the side-by-side HTML report (metrics and every figure) to this file.
    #[arg(long, value_name = "FILE.html")]
    pub report: Option<PathBuf>,
}

/// `quadsim validate`.
#[derive(Debug, Args)]
pub struct ValidateArgs {
    /// Scenario file (JSON).
    pub file: PathBuf,
    /// A sampled planner's samples from a CSV or Parquet file, as `run --samples`.
    #[arg(long, value_name = "FILE.csv|FILE.parquet")]
    pub samples: Option<PathBuf>,
}

fn describe(file: &Path, p: &ScenarioProblems) -> String {
    let mut s = format!("{}: invalid scenario", file.display());
    for problem in &p.problems {
        let path = if problem.path.is_empty() {
            "(document)"
        } else {
            problem.path.as_str()
        };
        s.push_str(&format!("\n  {path}: {}", problem.message));
    }
    s
}

fn load(file: &Path) -> Result<(ScenarioFile, quadsim_core::Scenario), CliError> {
    load_with(file, None)
}

/// The file, with a sampled planner's samples from `samples` when given.
fn load_with(
    file: &Path,
    samples: Option<&Path>,
) -> Result<(ScenarioFile, quadsim_core::Scenario), CliError> {
    let mut bytes = std::fs::read(file)
        .map_err(|e| CliError::Usage(format!("{}: cannot read: {e}", file.display())))?;
    // A file that is not JSON is reported by the parse, as without samples.
    if let (Some(samples), Ok(doc)) = (samples, serde_json::from_slice::<Value>(&bytes)) {
        let doc = samples::with_samples(doc, samples)?;
        bytes = serde_json::to_vec(&doc).map_err(|e| CliError::Failed(e.to_string()))?;
    }
    parse(&bytes, &ResourceLimits::default()).map_err(|p| CliError::Usage(describe(file, &p)))
}

/// Progress on stderr as a percentage, only on a terminal.
fn progress(label: String) -> impl FnMut(f64) -> ControlFlow<()> {
    let tty = std::io::stderr().is_terminal();
    let mut last = -1i64;
    move |fraction: f64| {
        let pct = (fraction * 100.0).floor() as i64;
        if tty && pct != last {
            last = pct;
            let mut err = std::io::stderr().lock();
            let _ = write!(err, "\r{label}: {pct:3}%");
            if pct >= 100 {
                let _ = writeln!(err);
            }
        }
        ControlFlow::Continue(())
    }
}

fn out(text: &str) -> Result<(), CliError> {
    let mut stdout = std::io::stdout().lock();
    match writeln!(stdout, "{text}") {
        Ok(()) => Ok(()),
        // A closed pipe (`quadsim run f | head`) is the reader's choice, not a failure.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(CliError::Failed(format!("stdout: {e}"))),
    }
}

enum Format {
    Json,
    Parquet,
}

fn output_format(path: &Path) -> Result<Format, CliError> {
    match path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
    {
        Some("json") => Ok(Format::Json),
        Some("parquet") => Ok(Format::Parquet),
        _ => Err(CliError::Usage(format!(
            "--output {}: must end in .json or .parquet",
            path.display()
        ))),
    }
}

/// A file written beside its final path and renamed into place when complete, so a run
/// that fails leaves no half-written result behind.
struct Staged {
    tmp: PathBuf,
    path: PathBuf,
}

impl Staged {
    fn new(path: &Path, suffix: &str) -> Staged {
        let mut name = path.file_name().unwrap_or_default().to_os_string();
        name.push(format!(".{}{suffix}.tmp", std::process::id()));
        Staged {
            tmp: path.with_file_name(name),
            path: path.to_path_buf(),
        }
    }

    fn create(&self) -> Result<std::fs::File, CliError> {
        std::fs::File::create(&self.tmp).map_err(|e| self.failed(e))
    }

    fn failed(&self, e: impl std::fmt::Display) -> CliError {
        CliError::Failed(format!("{}: {e}", self.path.display()))
    }

    fn commit(self) -> Result<(), CliError> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| self.failed(e))
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        // After a commit the temporary name is gone; otherwise it is removed.
        let _ = std::fs::remove_file(&self.tmp);
    }
}

/// Writes the columnar JSON of the Parquet result in `parquet` to `path`, streamed.
fn json_from_parquet(parquet: impl ParquetSource, path: &Path) -> Result<(), CliError> {
    let staged = Staged::new(path, "");
    let mut w = std::io::BufWriter::new(staged.create()?);
    write_run_json(parquet, &mut w).map_err(|e| staged.failed(e))?;
    w.flush().map_err(|e| staged.failed(e))?;
    drop(w);
    staged.commit()
}

/// Runs `file` writing the full result to `path` (`.parquet` or `.json`) as it goes:
/// Parquet row groups straight to the file; JSON through a temporary Parquet file beside
/// it, then streamed column by column. Memory stays flat in the run's length.
fn run_to_file(
    file: &ScenarioFile,
    scenario: &quadsim_core::Scenario,
    path: &Path,
) -> Result<(ResultMeta, quadsim_core::RunSummary), CliError> {
    let format = output_format(path)?;
    let json = matches!(format, Format::Json);
    let staged = Staged::new(path, if json { ".parquet" } else { "" });
    let out = std::io::BufWriter::new(staged.create()?);
    let meta = meta_for(file, scenario, file.canonical_json());
    let (meta, summary, out) = run_parquet(meta, scenario, out, progress(file.name.clone()))
        .map_err(|e| staged.failed(e))?;
    let written = out.into_inner().map_err(|e| staged.failed(e.error()))?;
    drop(written);
    if json {
        let parquet = std::fs::File::open(&staged.tmp).map_err(|e| staged.failed(e))?;
        json_from_parquet(parquet, path)?;
    } else {
        staged.commit()?;
    }
    Ok((meta, summary))
}

/// Writes a collected result to `path` in the format its extension names.
pub fn write_result(path: &Path, result: &RunResult) -> Result<(), CliError> {
    let format = output_format(path)?;
    let parquet = write_parquet(&result.meta, &result.summary, result.trajectory.clone())
        .map_err(|e| CliError::Failed(e.to_string()))?;
    match format {
        Format::Parquet => std::fs::write(path, parquet)
            .map_err(|e| CliError::Failed(format!("{}: {e}", path.display()))),
        Format::Json => json_from_parquet(bytes::Bytes::from(parquet), path),
    }
}

fn write_file(path: &Path, text: &str) -> Result<(), CliError> {
    std::fs::write(path, text).map_err(|e| CliError::Failed(format!("{}: {e}", path.display())))
}

/// Writes every figure of `result` as `dir/NAME.svg`, and `dir/report.html`: the same
/// bytes as `GET /v1/jobs/{id}/plots/NAME.svg` and `…/report`.
pub fn write_plots(dir: &Path, result: &RunResult) -> Result<(), CliError> {
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::Failed(format!("{}: {e}", dir.display())))?;
    let run = RunData::from_result(&result.meta.controller, result);
    // A figure the run has nothing for (the APF's of a flight without it) is not written.
    for f in FIGURES {
        if let Some(svg) = figure(f.name, std::slice::from_ref(&run)) {
            write_file(&dir.join(format!("{}.svg", f.name)), &svg)?;
        }
    }
    write_file(&dir.join("report.html"), &run_report(&run))
}

/// `quadsim run`: keeps samples only for what asked for them (`--plots` draws every
/// sample; `--output` streams them to the file; the summary alone keeps none).
pub fn cmd_run(args: &RunArgs) -> Result<(), CliError> {
    if let Some(path) = &args.output {
        output_format(path)?;
    }
    let (file, scenario) = load_with(&args.file, args.samples.as_deref())?;
    let (meta, summary) = match (&args.plots, &args.output) {
        (Some(dir), output) => {
            let result = run_collect(&file, &scenario, progress(file.name.clone()));
            if let Some(path) = output {
                write_result(path, &result)?;
            }
            write_plots(dir, &result)?;
            (result.meta, result.summary)
        }
        (None, Some(path)) => run_to_file(&file, &scenario, path)?,
        (None, None) => run_summary(
            meta_for(&file, &scenario, file.canonical_json()),
            &scenario,
            progress(file.name.clone()),
        ),
    };
    out(&serde_json::to_string_pretty(&summary_json(&meta, &summary)).unwrap_or_default())
}

/// Renders a comparison table as aligned text, the best value of each row starred.
pub fn render_table(table: &Value) -> String {
    let labels: Vec<String> = table["controllers"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|v| v.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    let mut lines: Vec<Vec<String>> = vec![
        std::iter::once("metric".to_string())
            .chain(labels.iter().cloned())
            .collect(),
    ];
    lines.push(
        std::iter::once("outcome".to_string())
            .chain(
                labels
                    .iter()
                    .map(|l| table["outcomes"][l].as_str().unwrap_or("?").to_string()),
            )
            .collect(),
    );
    for row in table["rows"].as_array().into_iter().flatten() {
        let best = row["best"].as_str();
        let mut line = vec![row["metric"].as_str().unwrap_or("?").to_string()];
        for l in &labels {
            let mut cell = crate::output::cell_text(&row["values"][l]);
            if best == Some(l.as_str()) {
                cell.push_str(" *");
            }
            line.push(cell);
        }
        lines.push(line);
    }
    let mut s = crate::output::aligned(&lines);
    s.push_str(&format!(
        "(* = best: beats every other by more than {} % of itself and {:e} in the metric's unit)",
        table["best_rule"]["relative"].as_f64().unwrap_or(0.0) * 100.0,
        table["best_rule"]["absolute"].as_f64().unwrap_or(0.0)
    ));
    s
}

/// `quadsim compare`.
pub fn cmd_compare(args: &CompareArgs) -> Result<(), CliError> {
    if !crate::runner::COMPARED_CONTROLLERS.contains(&args.controllers.len()) {
        return Err(CliError::Usage(format!(
            "--controllers: give {} to {} controllers",
            crate::runner::COMPARED_CONTROLLERS.start(),
            crate::runner::COMPARED_CONTROLLERS.end()
        )));
    }
    let (file, _) = load(&args.file)?;
    let files = comparison_files(&file, &args.controllers)
        .map_err(|p| CliError::Usage(describe(&args.file, &p)))?;
    let mut report = progress(format!("{} ({})", file.name, args.controllers.join(" vs ")));
    let _ = report(0.0);
    let results = run_comparison(&files, &ResourceLimits::default())
        .map_err(|p| CliError::Usage(describe(&args.file, &p)))?;
    let _ = report(1.0);
    // Labels are unique even when a kind is listed twice.
    let labels: Vec<String> = args
        .controllers
        .iter()
        .enumerate()
        .map(|(i, k)| {
            if args.controllers[..i].contains(k) {
                format!("{k}#{}", i + 1)
            } else {
                k.clone()
            }
        })
        .collect();
    let summaries: Vec<Value> = results
        .iter()
        .map(|r| summary_json(&r.meta, &r.summary))
        .collect();
    let table = comparison_table(&labels, &summaries);
    if let Some(path) = &args.report {
        let runs: Vec<RunData> = labels
            .iter()
            .zip(&results)
            .map(|(l, r)| RunData::from_result(l, r))
            .collect();
        write_file(path, &comparison_report(&runs))?;
    }
    if args.json {
        let doc =
            serde_json::json!({ "scenario": file.name, "table": table, "summaries": summaries });
        out(&serde_json::to_string_pretty(&doc).unwrap_or_default())
    } else {
        out(&format!("{}\n{}", file.name, render_table(&table)))
    }
}

/// `quadsim validate`.
pub fn cmd_validate(args: &ValidateArgs) -> Result<(), CliError> {
    let (file, scenario) = load_with(&args.file, args.samples.as_deref())?;
    let s = scenario.settings();
    out(&format!(
        "{}: valid ({}, {} steps of {} s, {} output rows)",
        args.file.display(),
        file.name,
        s.steps,
        s.dt_s,
        s.output_rows()
    ))
}

/// `quadsim completions SHELL`: generated from the command line's own definition, so
/// every subcommand and flag is in it.
pub fn cmd_completions(shell: clap_complete::Shell) -> Result<(), CliError> {
    use clap::CommandFactory;
    let mut script = Vec::new();
    clap_complete::generate(shell, &mut Cli::command(), "quadsim", &mut script);
    out(String::from_utf8_lossy(&script).trim_end())
}

/// `quadsim schema`.
pub fn cmd_schema() -> Result<(), CliError> {
    out(&serde_json::to_string_pretty(&crate::api::scenario_schema()).unwrap_or_default())
}

/// `quadsim openapi`.
pub fn cmd_openapi(args: &crate::server::ServeArgs) -> Result<(), CliError> {
    let config = args
        .api_config()
        .map_err(|e| CliError::Usage(e.to_string()))?;
    out(&serde_json::to_string_pretty(&crate::api::openapi_document(&config)).unwrap_or_default())
}
