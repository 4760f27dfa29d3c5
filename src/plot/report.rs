//! One self-contained HTML page per job or comparison: the scenario, the outcome, the
//! metrics (side by side for a comparison, the better value marked), the events and every
//! figure inline as SVG. No external assets and no JavaScript: it opens from a file, a
//! mail attachment or a CI artefact, and prints.

use std::fmt::Write;

use serde_json::Value;

use super::study::Names;
use super::svg::esc;
use super::{FIGURES, RunData, caption, figure};
use crate::output::COMPARED_METRICS;
use crate::output::Table;
use crate::runner::{BEST_ABSOLUTE, BEST_RELATIVE, comparison_table};

const STYLE: &str = "body{font-family:sans-serif;margin:24px auto;max-width:860px;color:#222}\
h1{font-size:22px}h2{font-size:17px;margin-top:28px;border-bottom:1px solid #ddd}\
table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}\
th:first-child,td:first-child{text-align:left}td.best{font-weight:bold;background:#e8f4e8}\
figure{margin:16px 0}figure svg{max-width:100%;height:auto}figcaption{font-size:12px;color:#555}pre{background:#f6f6f6;padding:8px;overflow:auto;font-size:12px}\
.outcome{font-size:16px;font-weight:bold}.scroll{overflow-x:auto;max-width:100%}";

/// A value as a table cell: a whole number (a count, even one stored as a float) without
/// decimals, others to four decimals or three significant digits in exponent form.
fn fmt(v: &Value) -> String {
    match v {
        Value::Null => "–".to_string(),
        Value::Number(n) => match n.as_f64() {
            Some(x) if n.is_u64() || n.is_i64() => format!("{x:.0}"),
            Some(x) if x.fract() == 0.0 && x.abs() < 1e15 => format!("{x:.0}"),
            Some(x) if x != 0.0 && (x.abs() < 1e-3 || x.abs() >= 1e6) => format!("{x:.3e}"),
            Some(x) => format!("{x:.4}"),
            None => n.to_string(),
        },
        Value::Array(a) => a.iter().map(fmt).collect::<Vec<_>>().join(", "),
        Value::String(s) => s.clone(),
        Value::Object(o) => o
            .iter()
            .map(|(k, v)| format!("{k}: {}", fmt(v)))
            .collect::<Vec<_>>()
            .join("; "),
        Value::Bool(b) => b.to_string(),
    }
}

fn head(out: &mut String, title: &str) {
    let _ = write!(
        out,
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{t}</title><style>{STYLE}</style></head><body><h1>{t}</h1>",
        t = esc(title)
    );
}

/// Every figure the runs have something for, each with the caption of what it draws.
fn figures(out: &mut String, runs: &[RunData]) {
    out.push_str("<h2>Figures</h2>");
    for f in FIGURES {
        if let (Some(svg), Some(what)) = (figure(f.name, runs), caption(f.name, runs.len())) {
            let _ = write!(
                out,
                "<figure id=\"{}\">{svg}<figcaption>{}</figcaption></figure>",
                f.name,
                esc(what)
            );
        }
    }
}

/// A table in a scroll container: a wide one scrolls, the page does not.
fn table_open(out: &mut String) {
    out.push_str("<div class=\"scroll\"><table>");
}

fn table_close(out: &mut String) {
    out.push_str("</table></div>");
}

/// What the run's outcome line says: the outcome at the time it happened (a goal reached
/// at 29.44 s of a run that went on to 50 s says 29.44 s, and that the run ended at 50 s).
fn outcome_line(s: &Value) -> String {
    let outcome = s["outcome"].as_str().unwrap_or("?");
    let end = &s["end_time_s"];
    let at = &s["metrics"]["goal_reached_time_s"];
    if outcome == "goal_reached" && at.is_number() && at != end {
        format!(
            "Outcome: {outcome} at t = {} s (the run ended at {} s)",
            fmt(at),
            fmt(end)
        )
    } else {
        format!("Outcome: {outcome} at t = {} s", fmt(end))
    }
}

/// The unit of a metric, for a table's unit column ("" for a ratio or a count).
fn unit(metric: &str) -> String {
    crate::output::unit_of_metric(metric).unwrap_or_default()
}

fn scenario_block(out: &mut String, run: &RunData) {
    if let Some(s) = &run.scenario {
        let text = serde_json::to_string_pretty(s).unwrap_or_default();
        let _ = write!(
            out,
            "<h2>Scenario</h2><details><summary>{} (JSON)</summary><pre>{}</pre></details>",
            esc(&s.name),
            esc(&text)
        );
    }
}

fn events(out: &mut String, runs: &[RunData]) {
    out.push_str("<h2>Events</h2>");
    let mut any = false;
    table_open(out);
    out.push_str("<tr><th>run</th><th>event</th><th>t (s)</th></tr>");
    for r in runs {
        for e in r.summary["events"].as_array().into_iter().flatten() {
            any = true;
            let _ = write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(&r.label),
                esc(e["kind"].as_str().unwrap_or("?")),
                fmt(&e["t_s"])
            );
        }
    }
    table_close(out);
    if !any {
        out.push_str("<p>None.</p>");
    }
}

/// The page of one run.
pub fn run_report(run: &RunData) -> String {
    let mut out = String::with_capacity(512 * 1024);
    head(&mut out, &format!("quadsim: {}", run.name()));
    let s = &run.summary;
    let _ = write!(
        out,
        "<p class=\"outcome\">{}</p><p>Controller: {}; engine {}; seed {}; scenario hash {}. Frame NED (z down), Euler ZYX, SI units.</p>",
        esc(&outcome_line(s)),
        esc(s["controller"].as_str().unwrap_or("?")),
        esc(s["engine_version"].as_str().unwrap_or("?")),
        fmt(&s["seed"]),
        esc(s["scenario_hash"].as_str().unwrap_or("?")),
    );
    out.push_str("<h2>Metrics</h2>");
    table_open(&mut out);
    out.push_str("<tr><th>metric</th><th>value</th><th>unit</th></tr>");
    if let Some(m) = s["metrics"].as_object() {
        for (k, v) in m {
            let _ = write!(
                out,
                "<tr><td>{}</td><td>{}</td><td>{}</td></tr>",
                esc(k),
                esc(&fmt(v)),
                esc(&unit(k))
            );
        }
    }
    table_close(&mut out);
    events(&mut out, std::slice::from_ref(run));
    figures(&mut out, std::slice::from_ref(run));
    scenario_block(&mut out, run);
    out.push_str("</body></html>\n");
    out
}

/// The page of a comparison: one column per controller, the better value marked.
pub fn comparison_report(runs: &[RunData]) -> String {
    let mut out = String::with_capacity(1024 * 1024);
    let name = runs.first().map(RunData::name).unwrap_or_default();
    let labels: Vec<String> = runs.iter().map(|r| r.label.clone()).collect();
    head(
        &mut out,
        &format!("quadsim: {name} — {}", labels.join(" vs ")),
    );
    let summaries: Vec<Value> = runs.iter().map(|r| r.summary.clone()).collect();
    let table = comparison_table(&labels, &summaries);
    out.push_str("<h2>Outcome</h2>");
    table_open(&mut out);
    out.push_str(
        "<tr><th>controller</th><th>outcome</th><th>goal reached (s)</th><th>end (s)</th></tr>",
    );
    for r in runs {
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&r.label),
            esc(r.summary["outcome"].as_str().unwrap_or("?")),
            fmt(&r.summary["metrics"]["goal_reached_time_s"]),
            fmt(&r.summary["end_time_s"])
        );
    }
    table_close(&mut out);
    out.push_str("<h2>Metrics</h2>");
    table_open(&mut out);
    out.push_str("<tr><th>metric</th><th>unit</th>");
    for l in &labels {
        let _ = write!(out, "<th>{}</th>", esc(l));
    }
    out.push_str("</tr>");
    for row in table["rows"].as_array().into_iter().flatten() {
        let metric = row["metric"].as_str().unwrap_or("?");
        let _ = write!(
            out,
            "<tr><td>{}</td><td>{}</td>",
            esc(metric),
            esc(row["unit"].as_str().unwrap_or(""))
        );
        let best = row["best"].as_str();
        for l in &labels {
            let cls = if best == Some(l.as_str()) {
                " class=\"best\""
            } else {
                ""
            };
            let _ = write!(
                out,
                "<td{cls}>{}</td>",
                esc(&fmt(&row["values"][l.as_str()]))
            );
        }
        out.push_str("</tr>");
    }
    table_close(&mut out);
    let ranked = COMPARED_METRICS
        .iter()
        .filter(|(_, b)| *b != crate::output::Better::Neither)
        .count();
    let _ = write!(
        out,
        "<p>Bold: the best value, where it beats every other by more than {} % of itself and by more than {:e} in the metric's unit; {ranked} metrics are ranked, each where smaller is better by definition (errors, times, effort, saturation, singular steps) except the clearance, where larger is; the thrust range, the path length, the step count, the NEES and the torque peaks are not ranked.</p>",
        BEST_RELATIVE * 100.0,
        BEST_ABSOLUTE
    );
    events(&mut out, runs);
    figures(&mut out, runs);
    if let Some(r) = runs.first() {
        scenario_block(&mut out, r);
    }
    out.push_str("</body></html>\n");
    out
}

/// The page of a batch: its aggregates per cell (jobs, successes, success rate with its
/// 95 % interval, and the median and p95 of the position error) and its figures.
pub fn batch_report(name: &str, aggregates: &Table, figures: &[(String, String)]) -> String {
    let mut out = String::new();
    head(&mut out, &format!("Batch {name}"));
    out.push_str("<h2>Aggregates</h2>");
    table_open(&mut out);
    // The cell's swept values (the columns before `jobs`), then these.
    const SHOWN: [&str; 10] = [
        "jobs",
        "unfinished",
        "failed",
        "outcome_diverged",
        "successes",
        "success_rate",
        "success_rate_ci95_low",
        "success_rate_ci95_high",
        "position_error_max_m_p50",
        "position_error_max_m_p95",
    ];
    let values = aggregates.columns.iter().take_while(|c| c.name != "jobs");
    let named = SHOWN
        .iter()
        .filter_map(|n| aggregates.columns.iter().find(|c| c.name == *n));
    let shown: Vec<&crate::output::TableColumn> = values.chain(named).collect();
    out.push_str("<tr>");
    for c in &shown {
        let head = match &c.unit {
            Some(u) => format!("{} ({u})", c.name),
            None => c.name.clone(),
        };
        let _ = write!(out, "<th>{}</th>", esc(&head));
    }
    out.push_str("</tr>");
    // A swept object (a controller section) by its label or type, as the figures name it.
    let mut names: Vec<Names> = shown.iter().map(|_| Names::default()).collect();
    for row in 0..aggregates.rows() {
        out.push_str("<tr>");
        for (c, n) in shown.iter().zip(&mut names) {
            let v = c.data.json_at(row);
            let text = match (&v, c.json_text) {
                (Value::String(json), true) => serde_json::from_str::<Value>(json)
                    .map_or_else(|_| json.clone(), |parsed| n.of(&parsed)),
                (Value::Object(_), _) => n.of(&v),
                _ => fmt(&v),
            };
            let _ = write!(out, "<td>{}</td>", esc(&text));
        }
        out.push_str("</tr>");
    }
    table_close(&mut out);
    out.push_str("<h2>Figures</h2>");
    for (caption, svg) in figures {
        let _ = write!(
            out,
            "<figure>{svg}<figcaption>{}</figcaption></figure>",
            esc(caption)
        );
    }
    out.push_str("</body></html>\n");
    out
}
