//! The figures of a study, from its jobs' values and one metric: lines (a metric against
//! a swept value, one line per value of a second swept path, with a legend), a heatmap of
//! a two-path grid (colour = the cell's median over its successful runs, with a colour
//! bar), a histogram of the metric over the successful runs, and a scatter of the metric
//! against a drawn (or swept) value coloured by outcome.
//!
//! Only successful runs (`completed`, `goal_reached`) set a scale: a diverged run's
//! 10⁵ m error would flatten every stable one. Every other job is drawn as a marker of its
//! outcome (class `outcome`, `data-outcome`) along the plot's top edge (lines, scatter) or
//! as a grey cell (heatmap), and counted in the legend. A scale is logarithmic when its
//! successful values are positive and span more than three decades.

use std::collections::BTreeMap;
use std::fmt::Write;

use serde_json::{Map, Value};

use super::svg::{DASHES, Frame, Mark, PALETTE, Series, Svg, Swatch, WIDTH, esc, ramp, range};
use crate::output::unit_of_path;

/// One job as a figure sees it.
#[derive(Clone, Debug)]
pub struct StudyPoint {
    /// The values that made it, by path.
    pub label: Map<String, Value>,
    /// Its outcome when it ran (`completed`, `diverged`, …), else its state (`failed`, …).
    pub outcome: String,
    /// The metric, when it ran.
    pub y: Option<f64>,
}

impl StudyPoint {
    /// A successful run with a finite metric.
    fn ok(&self) -> Option<f64> {
        (matches!(self.outcome.as_str(), "completed" | "goal_reached"))
            .then_some(self.y)
            .flatten()
            .filter(|y| y.is_finite())
    }
    /// The value at `path` as a number (a vector: its first component, as a swept gain's
    /// three are swept together).
    pub fn at(&self, path: &str) -> Option<f64> {
        match self.label.get(path)? {
            Value::Number(n) => n.as_f64(),
            Value::Array(a) => a.first().and_then(Value::as_f64),
            _ => None,
        }
    }
}

/// A colour-bar label: fixed point where it reads, else scientific.
fn number(v: f64) -> String {
    if v != 0.0 && (v.abs() < 1e-2 || v.abs() >= 1e5) {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

/// What a figure calls a swept or drawn value: a string itself, a number as written, an
/// object (a controller section) by its `label` or else its `type` — a second, different
/// object of that name is `geometric #2` —, anything else its JSON.
#[derive(Default)]
pub struct Names {
    seen: Vec<(Value, String)>,
}

impl Names {
    /// The name of `v` (the same value, the same name).
    pub fn of(&mut self, v: &Value) -> String {
        if let Some((_, n)) = self.seen.iter().find(|(w, _)| w == v) {
            return n.clone();
        }
        let base = match v {
            Value::String(s) => s.clone(),
            Value::Object(o) => o
                .get("label")
                .or_else(|| o.get("type"))
                .and_then(Value::as_str)
                .map_or_else(|| v.to_string(), str::to_string),
            other => other.to_string(),
        };
        let mut name = base.clone();
        let mut k = 1;
        while self.seen.iter().any(|(_, n)| *n == name) {
            k += 1;
            name = format!("{base} #{k}");
        }
        self.seen.push((v.clone(), name.clone()));
        name
    }
}

/// The study's cells (one per combination of the swept paths' values, in the order they
/// first appear), each named (`controller = geometric, controller.kp = 4`) with its jobs.
/// Without swept paths, one unnamed cell of every job.
fn cells<'a>(points: &'a [StudyPoint], grid: &[String]) -> Vec<(String, Vec<&'a StudyPoint>)> {
    let mut names: Vec<Names> = grid.iter().map(|_| Names::default()).collect();
    let mut out: Vec<(Vec<Value>, String, Vec<&StudyPoint>)> = Vec::new();
    for p in points {
        let key: Vec<Value> = grid
            .iter()
            .map(|g| p.label.get(g).cloned().unwrap_or(Value::Null))
            .collect();
        match out.iter_mut().find(|(k, ..)| *k == key) {
            Some(cell) => cell.2.push(p),
            None => {
                let name = grid
                    .iter()
                    .zip(&key)
                    .zip(&mut names)
                    .map(|((g, v), n)| format!("{g} = {}", n.of(v)))
                    .collect::<Vec<_>>()
                    .join(", ");
                out.push((key, name, vec![p]));
            }
        }
    }
    out.into_iter().map(|(_, n, ps)| (n, ps)).collect()
}

/// Cell `i`'s (colour, dash, marker shape).
fn cell_style(i: usize) -> (&'static str, &'static str, Mark) {
    const SHAPES: [Mark; 4] = [Mark::Dot, Mark::Triangle, Mark::Square, Mark::Diamond];
    let (c, d) = super::svg::style(i);
    (c, d, SHAPES[i % SHAPES.len()])
}

/// Markers of the outcomes that are not a success: (outcome, colour, shape). Greys and
/// black, told apart by shape: no series colour is reused.
const MARKS: &[(&str, &str, Mark)] = &[
    ("diverged", "#000000", Mark::Cross),
    ("collided", "#555555", Mark::Square),
    ("stuck", "#555555", Mark::Triangle),
    ("failed", "#888888", Mark::Diamond),
    ("cancelled", "#888888", Mark::Dot),
];

fn mark_of(outcome: &str) -> (&'static str, Mark) {
    MARKS
        .iter()
        .find(|(o, _, _)| *o == outcome)
        .map_or(("#888888", Mark::Diamond), |(_, c, m)| (*c, *m))
}

/// A y (or colour) scale over the successful values, padded by `pad` of its span (a colour
/// scale is not: its ends are the extreme values): (range, log?).
fn scale(values: impl Iterator<Item = f64> + Clone, pad: f64) -> ((f64, f64), bool) {
    let (lo, hi) = values
        .clone()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo > 0.0 && hi / lo > 1e3 {
        (range(values.map(f64::log10), pad * 0.75), true)
    } else {
        (range(values, pad), false)
    }
}

/// Counts of the jobs that are not successes, by outcome, as legend entries.
fn others(points: &[&StudyPoint]) -> Vec<(String, Swatch)> {
    let mut n: BTreeMap<&str, usize> = BTreeMap::new();
    for p in points.iter().filter(|p| p.ok().is_none()) {
        *n.entry(p.outcome.as_str()).or_default() += 1;
    }
    n.into_iter()
        .map(|(o, k)| {
            let (color, mark) = mark_of(o);
            (
                format!("{o}: {k} (not drawn to scale)"),
                Swatch::Mark(color.to_string(), mark),
            )
        })
        .collect()
}

/// The outcome markers of `points` at their x, along the top edge.
fn top_marks(f: &Frame, points: &[(f64, &StudyPoint)]) -> String {
    let mut s = String::new();
    for (x, p) in points.iter().filter(|(_, p)| p.ok().is_none()) {
        let (color, mark) = mark_of(&p.outcome);
        let y = f.sy(if f.log_y { 10f64.powf(f.y.1) } else { f.y.1 }) + 8.0;
        let _ = write!(
            s,
            r#"<g class="outcome" data-outcome="{o}" data-x="{x}">{shape}</g>"#,
            o = esc(&p.outcome),
            shape = mark.draw(f.sx(*x), y, 4.5, color),
        );
    }
    s
}

fn dot(s: &mut String, f: &Frame, x: f64, y: f64, color: &str, outcome: &str) {
    let _ = write!(
        s,
        r#"<circle class="point" data-outcome="{o}" data-x="{x}" data-y="{y}" cx="{cx}" cy="{cy}" r="3.5" fill="{color}"/>"#,
        o = esc(outcome),
        cx = (f.sx(x) * 100.0).round() / 100.0,
        cy = (f.sy(y) * 100.0).round() / 100.0,
    );
}

/// The jobs with a value at `x`, and a figure of the metric against it: the y scale set by
/// the successful runs, the axes drawn.
fn against<'a>(
    points: &'a [StudyPoint],
    x: &str,
    metric: &str,
    title: String,
    x_label: String,
) -> (Vec<(f64, &'a StudyPoint)>, Frame, Svg) {
    let pts: Vec<(f64, &StudyPoint)> = points.iter().filter_map(|p| Some((p.at(x)?, p))).collect();
    let ((ylo, yhi), log_y) = scale(pts.iter().filter_map(|(_, p)| p.ok()), 0.08);
    let f = Frame {
        title: title.clone(),
        x_label,
        y_label: metric_label(metric),
        x: range(pts.iter().map(|p| p.0), 0.05),
        y: (ylo, yhi),
        log_y,
        x_categories: Vec::new(),
    };
    let mut svg = Svg::new("batch", &title);
    svg.axes(&f);
    (pts, f, svg)
}

/// The metric against `x`, one line per value of `by` (if any), through the median of
/// the successful runs at each x; every successful run is a dot.
pub fn lines(metric: &str, x: &str, by: Option<&str>, points: &[StudyPoint]) -> String {
    let title = match by {
        Some(b) => format!("{metric} against {x}, by {b}"),
        None => format!("{metric} against {x}"),
    };
    let x_label = match unit_of_path(x) {
        Some(u) => format!("{x} ({u}, swept)"),
        None => format!("{x} (swept)"),
    };
    let (pts, f, mut svg) = against(points, x, metric, title, x_label);
    let mut names = Names::default();
    let mut groups: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (xv, p) in &pts {
        let key = by
            .and_then(|b| p.label.get(b))
            .map_or_else(String::new, |v| names.of(v));
        let slot = match groups.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                groups.push((key, Vec::new()));
                groups.len() - 1
            }
        };
        if let Some(y) = p.ok() {
            groups[slot].1.push((*xv, y));
        }
    }
    let mut legend = Vec::new();
    let mut dots = String::new();
    for (i, (key, line)) in groups.iter_mut().enumerate() {
        line.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let color = PALETTE[i % PALETTE.len()];
        // With draws, several runs share an x: the line joins their medians.
        let mut through: Vec<(f64, f64)> = Vec::new();
        for chunk in line.chunk_by(|a, b| a.0.to_bits() == b.0.to_bits()) {
            let ys: Vec<f64> = chunk.iter().map(|p| p.1).collect();
            if let Some(m) = crate::output::quantile(&ys, 0.5) {
                through.push((chunk[0].0, m));
            }
        }
        let label = match by {
            Some(b) => format!("{b} = {key}"),
            None => metric.to_string(),
        };
        svg.series(
            &f,
            &Series {
                label: label.clone(),
                color: color.to_string(),
                dash: DASHES[i % DASHES.len()],
                xs: through.iter().map(|p| p.0).collect(),
                ys: through.iter().map(|p| p.1).collect(),
            },
        );
        for (xv, y) in line.iter() {
            dot(&mut dots, &f, *xv, *y, color, "success");
        }
        legend.push((
            format!("{label} ({} runs)", line.len()),
            Swatch::Line(color.to_string(), DASHES[i % DASHES.len()]),
        ));
    }
    dots.push_str(&top_marks(&f, &pts));
    svg.raw(&dots);
    svg.end_plot();
    if pts.iter().all(|(_, p)| p.ok().is_none()) {
        svg.note("no successful run has both values");
    }
    legend.extend(others(&pts.iter().map(|p| p.1).collect::<Vec<_>>()));
    svg.legend(&legend);
    svg.finish()
}

/// The metric against a (drawn) value `x`, each successful job a point in its cell's
/// colour and shape (the cells of the swept `grid` paths), every other one an outcome
/// marker along the top.
pub fn scatter(metric: &str, x: &str, grid: &[String], points: &[StudyPoint]) -> String {
    let title = format!("{metric} against {x}");
    let x_label = match unit_of_path(x) {
        Some(u) => format!("{x} ({u})"),
        None => x.to_string(),
    };
    let (pts, f, mut svg) = against(points, x, metric, title, x_label);
    let mut marks = String::new();
    let mut legend = Vec::new();
    let cells = cells(points, grid);
    let many = cells.len() > 1;
    let mut successes = 0;
    for (i, (name, members)) in cells.iter().enumerate() {
        let (color, _, shape) = cell_style(i);
        let mut n = 0;
        for p in members {
            if let (Some(xv), Some(y)) = (p.at(x), p.ok()) {
                let _ = write!(
                    marks,
                    r#"<g class="point" data-outcome="{o}" data-x="{xv}" data-y="{y}" data-cell="{c}">{m}</g>"#,
                    o = esc(&p.outcome),
                    c = esc(name),
                    m = shape.draw(f.sx(xv), f.sy(y), 3.5, color),
                );
                n += 1;
            }
        }
        successes += n;
        let label = if many {
            format!("{name}: {n} successful runs")
        } else {
            format!("success: {n} runs")
        };
        legend.push((label, Swatch::Mark(color.to_string(), shape)));
    }
    marks.push_str(&top_marks(&f, &pts));
    svg.raw(&marks);
    svg.end_plot();
    if successes == 0 {
        svg.note("no successful run has both values");
    }
    legend.extend(others(&pts.iter().map(|p| p.1).collect::<Vec<_>>()));
    svg.legend(&legend);
    svg.finish()
}

/// A histogram of the metric over the successful runs (√n bins, 5 to 50, shared by every
/// cell): one cell, filled bars; several (the cells of the swept `grid` paths), each
/// cell's counts as an outline in its colour and dash, overlaid.
pub fn histogram(metric: &str, grid: &[String], points: &[StudyPoint]) -> String {
    let ys: Vec<f64> = points.iter().filter_map(StudyPoint::ok).collect();
    let (lo, hi) = range(ys.iter().copied(), 0.0);
    let bins = ((ys.len() as f64).sqrt().ceil() as usize).clamp(5, 50);
    let width = (hi - lo) / bins as f64;
    let bin = |y: f64| (((y - lo) / width) as usize).min(bins - 1);
    let cells = cells(points, grid);
    let counts: Vec<Vec<usize>> = cells
        .iter()
        .map(|(_, members)| {
            let mut c = vec![0usize; bins];
            for y in members.iter().filter_map(|p| p.ok()) {
                c[bin(y)] += 1;
            }
            c
        })
        .collect();
    let top = counts.iter().flatten().copied().max().unwrap_or(0).max(1) as f64;
    let title = format!("{metric} over the successful runs");
    let f = Frame {
        title: title.clone(),
        x_label: metric_label(metric),
        y_label: "runs".to_string(),
        x: (lo, hi),
        y: (0.0, top * 1.1),
        log_y: false,
        x_categories: Vec::new(),
    };
    let mut svg = Svg::new("batch", &title);
    svg.axes(&f);
    let mut bars = String::new();
    let mut legend = Vec::new();
    if let [only] = counts.as_slice() {
        for (i, n) in only.iter().enumerate() {
            let (x0, x1) = (lo + i as f64 * width, lo + (i + 1) as f64 * width);
            let (px0, px1, py) = (f.sx(x0), f.sx(x1), f.sy(*n as f64));
            let _ = write!(
                bars,
                r#"<rect class="bar" data-count="{n}" data-from="{x0}" data-to="{x1}" x="{a:.2}" y="{py:.2}" width="{w:.2}" height="{h:.2}" fill="{c}" stroke="white"/>"#,
                a = px0,
                w = (px1 - px0).max(0.0),
                h = (f.sy(0.0) - py).max(0.0),
                c = PALETTE[0]
            );
        }
        legend.push((
            format!("success: {} runs", ys.len()),
            Swatch::Mark(PALETTE[0].to_string(), Mark::Square),
        ));
    } else {
        for (k, ((name, _), c)) in cells.iter().zip(&counts).enumerate() {
            let (color, dash, _) = cell_style(k);
            // The outline of the cell's bars: up and across each bin, from 0 to 0.
            let mut xs = vec![lo];
            let mut yv = vec![0.0];
            for (i, n) in c.iter().enumerate() {
                let (x0, x1) = (lo + i as f64 * width, lo + (i + 1) as f64 * width);
                xs.extend([x0, x1]);
                yv.extend([*n as f64, *n as f64]);
            }
            xs.push(hi);
            yv.push(0.0);
            let total: usize = c.iter().sum();
            let label = format!("{name}: {total} runs");
            // The counts themselves, for a script (the outline is drawn, not read).
            let _ = write!(
                bars,
                r#"<g class="bin-counts" data-cell="{}" data-counts="{}"/>"#,
                esc(name),
                c.iter().map(usize::to_string).collect::<Vec<_>>().join(" ")
            );
            svg.series(
                &f,
                &Series {
                    label: label.clone(),
                    color: color.to_string(),
                    dash,
                    xs,
                    ys: yv,
                },
            );
            legend.push((label, Swatch::Line(color.to_string(), dash)));
        }
    }
    svg.raw(&bars);
    svg.end_plot();
    if ys.is_empty() {
        svg.note("no successful run");
    }
    legend.extend(others(&points.iter().collect::<Vec<_>>()));
    svg.legend(&legend);
    svg.finish()
}

/// Tukey's box plot of the metric per cell of the swept `grid` paths, over its
/// successful runs: the box from the first to the third quartile, the median across it,
/// whiskers to the farthest value within 1.5 interquartile ranges, each value beyond a dot.
pub fn boxes(metric: &str, grid: &[String], points: &[StudyPoint]) -> String {
    let cells = cells(points, grid);
    let values: Vec<Vec<f64>> = cells
        .iter()
        .map(|(_, m)| {
            let mut v: Vec<f64> = m.iter().filter_map(|p| p.ok()).collect();
            v.sort_by(f64::total_cmp);
            v
        })
        .collect();
    let ((ylo, yhi), log_y) = scale(values.iter().flatten().copied(), 0.08);
    let title = format!("{metric} per cell");
    let f = Frame {
        title: title.clone(),
        x_label: grid.join(", "),
        y_label: metric_label(metric),
        x: (-0.5, cells.len().max(1) as f64 - 0.5),
        y: (ylo, yhi),
        log_y,
        x_categories: cells.iter().map(|(n, _)| short_cell(n)).collect(),
    };
    let mut svg = Svg::new("batch", &title);
    svg.axes(&f);
    let mut s = String::new();
    let half = 0.3 * Frame::scale_x(&f);
    for (i, v) in values.iter().enumerate() {
        let (color, _, _) = cell_style(i);
        let q = |p: f64| crate::output::quantile(v, p);
        let (Some(q1), Some(q2), Some(q3)) = (q(0.25), q(0.5), q(0.75)) else {
            continue;
        };
        let iqr = q3 - q1;
        let lo = v
            .iter()
            .copied()
            .find(|x| *x >= q1 - 1.5 * iqr)
            .unwrap_or(q1);
        let hi = v
            .iter()
            .rev()
            .copied()
            .find(|x| *x <= q3 + 1.5 * iqr)
            .unwrap_or(q3);
        let cx = f.sx(i as f64);
        let _ = write!(
            s,
            r##"<g class="box" data-cell="{c}" data-q1="{q1}" data-median="{q2}" data-q3="{q3}" data-whiskers="{lo} {hi}" data-runs="{n}"><line x1="{cx:.2}" y1="{wl:.2}" x2="{cx:.2}" y2="{b1:.2}" stroke="#333"/><line x1="{cx:.2}" y1="{b3:.2}" x2="{cx:.2}" y2="{wh:.2}" stroke="#333"/><rect x="{bx:.2}" y="{by:.2}" width="{bw:.2}" height="{bh:.2}" fill="{color}" fill-opacity="0.55" stroke="#333"/><line x1="{bx:.2}" y1="{my:.2}" x2="{ex:.2}" y2="{my:.2}" stroke="#000" stroke-width="2"/>"##,
            c = esc(&cells[i].0),
            n = v.len(),
            wl = f.sy(lo),
            wh = f.sy(hi),
            b1 = f.sy(q1),
            b3 = f.sy(q3),
            bx = cx - half,
            ex = cx + half,
            by = f.sy(q3),
            bw = 2.0 * half,
            bh = (f.sy(q1) - f.sy(q3)).max(0.5),
            my = f.sy(q2),
        );
        for x in v.iter().filter(|x| **x < lo || **x > hi) {
            s.push_str(&Mark::Dot.draw(cx, f.sy(*x), 2.5, color));
        }
        s.push_str("</g>");
    }
    svg.raw(&s);
    svg.end_plot();
    if values.iter().all(Vec::is_empty) {
        svg.note("no successful run");
    }
    let mut legend: Vec<(String, Swatch)> = cells
        .iter()
        .zip(&values)
        .enumerate()
        .map(|(i, ((name, _), v))| {
            let (color, _, _) = cell_style(i);
            (
                format!("{name}: {} successful runs", v.len()),
                Swatch::Mark(color.to_string(), Mark::Square),
            )
        })
        .collect();
    legend.extend(others(&points.iter().collect::<Vec<_>>()));
    svg.legend(&legend);
    svg.finish()
}

/// A cell's name on a categorical axis: its values without their paths.
fn short_cell(name: &str) -> String {
    name.split(", ")
        .map(|part| part.rsplit(" = ").next().unwrap_or(part))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A metric as an axis label, with its unit.
fn metric_label(metric: &str) -> String {
    match crate::output::unit_of_metric(metric) {
        Some(u) => format!("{metric} ({u})"),
        None => metric.to_string(),
    }
}

/// A heatmap cell: its successful runs' values, and the other jobs by outcome.
type Cell = (Vec<f64>, BTreeMap<String, usize>);

/// The metric's median over each cell's successful runs, on the grid of `x` × `y`, with a
/// colour bar; a cell with no successful run is grey and names its outcomes.
pub fn heatmap(metric: &str, x: &str, y: &str, points: &[StudyPoint]) -> String {
    let distinct = |path: &str| {
        let mut v: Vec<Value> = Vec::new();
        for p in points {
            if let Some(val) = p.label.get(path)
                && !v.contains(val)
            {
                v.push(val.clone());
            }
        }
        v
    };
    let (xs, ys) = (distinct(x), distinct(y));
    let mut cells: BTreeMap<(usize, usize), Cell> = BTreeMap::new();
    for p in points {
        let (Some(i), Some(j)) = (
            p.label.get(x).and_then(|v| xs.iter().position(|w| w == v)),
            p.label.get(y).and_then(|v| ys.iter().position(|w| w == v)),
        ) else {
            continue;
        };
        let cell = cells.entry((i, j)).or_default();
        match p.ok() {
            Some(v) => cell.0.push(v),
            None => *cell.1.entry(p.outcome.clone()).or_default() += 1,
        }
    }
    let medians: BTreeMap<(usize, usize), f64> = cells
        .iter_mut()
        .filter_map(|(k, (v, _))| {
            v.sort_by(f64::total_cmp);
            crate::output::quantile(v, 0.5).map(|m| (*k, m))
        })
        .collect();
    let ((clo, chi), log_c) = scale(medians.values().copied(), 0.0);
    let colour_t = |v: f64| {
        let v = if log_c { v.log10() } else { v };
        (v - clo) / (chi - clo)
    };
    let title = format!("median {metric}");
    let mut svg = Svg::new("batch", &title);
    let (left, top, pw, ph) = (110.0, 50.0, WIDTH - 110.0 - 150.0, 330.0);
    let (cw, ch) = (pw / xs.len().max(1) as f64, ph / ys.len().max(1) as f64);
    let mut s = String::new();
    let _ = write!(s, r#"<g class="heatmap" data-log-colour="{log_c}">"#);
    for (i, xv) in xs.iter().enumerate() {
        for (j, yv) in ys.iter().enumerate() {
            let (px, py) = (left + i as f64 * cw, top + ph - (j + 1) as f64 * ch);
            let (fill, value, outcomes) = match medians.get(&(i, j)) {
                Some(m) => (ramp(colour_t(*m)), m.to_string(), String::new()),
                None => {
                    let o = cells.get(&(i, j)).map(|c| {
                        c.1.iter()
                            .map(|(k, n)| format!("{k} {n}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    });
                    ("#d9d9d9".to_string(), String::new(), o.unwrap_or_default())
                }
            };
            let _ = write!(
                s,
                r##"<rect class="cell" data-x="{xv}" data-y="{yv}" data-value="{value}" data-outcomes="{o}" x="{px:.2}" y="{py:.2}" width="{cw:.2}" height="{ch:.2}" fill="{fill}" stroke="white"/>"##,
                xv = esc(&xv.to_string()),
                yv = esc(&yv.to_string()),
                o = esc(&outcomes),
            );
            if !outcomes.is_empty() {
                let _ = write!(
                    s,
                    r##"<text class="outcome" x="{tx:.2}" y="{ty:.2}" text-anchor="middle" font-size="10" fill="#333">{o}</text>"##,
                    tx = px + cw / 2.0,
                    ty = py + ch / 2.0 + 4.0,
                    o = esc(&outcomes),
                );
            }
        }
    }
    let (mut x_names, mut y_names) = (Names::default(), Names::default());
    for (i, xv) in xs.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text class="x-tick" x="{:.2}" y="{:.2}" text-anchor="middle">{}</text>"#,
            left + (i as f64 + 0.5) * cw,
            top + ph + 16.0,
            esc(&x_names.of(xv))
        );
    }
    for (j, yv) in ys.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text class="y-tick" x="{:.2}" y="{:.2}" text-anchor="end" dy="4">{}</text>"#,
            left - 6.0,
            top + ph - (j as f64 + 0.5) * ch,
            esc(&y_names.of(yv))
        );
    }
    let _ = write!(
        s,
        r#"<text class="x-label" x="{:.2}" y="{:.2}" text-anchor="middle">{}</text><text class="y-label" transform="translate(18 {:.2}) rotate(-90)" text-anchor="middle">{}</text>"#,
        left + pw / 2.0,
        top + ph + 40.0,
        esc(x),
        top + ph / 2.0,
        esc(y)
    );
    // The colour bar: 32 steps from the lowest to the highest median, five labels.
    let (bx, bw) = (left + pw + 30.0, 18.0);
    let _ = write!(
        s,
        r#"<g class="colour-bar" data-from="{clo}" data-to="{chi}" data-scale="{}">"#,
        if log_c { "log10" } else { "linear" }
    );
    for k in 0..32 {
        let t = (k as f64 + 0.5) / 32.0;
        let _ = write!(
            s,
            r#"<rect x="{bx:.2}" y="{:.2}" width="{bw}" height="{:.2}" fill="{}"/>"#,
            top + ph - (k + 1) as f64 * ph / 32.0,
            ph / 32.0 + 0.5,
            ramp(t)
        );
    }
    for k in 0..5 {
        let t = k as f64 / 4.0;
        let v = clo + t * (chi - clo);
        let label = number(if log_c { 10f64.powf(v) } else { v });
        let _ = write!(
            s,
            r#"<text class="colour-tick" x="{:.2}" y="{:.2}" dy="4">{}</text>"#,
            bx + bw + 4.0,
            top + ph - t * ph,
            esc(&label)
        );
    }
    let _ = write!(
        s,
        r#"<text x="{:.2}" y="{:.2}" text-anchor="middle" font-size="11">{}</text></g></g>"#,
        bx + bw / 2.0,
        top - 8.0,
        esc(metric)
    );
    svg.raw(&s);
    if medians.is_empty() {
        svg.note("no cell has a successful run");
    }
    svg.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn point(kv: f64, kp: f64, outcome: &str, y: f64) -> StudyPoint {
        StudyPoint {
            label: json!({ "kv": kv, "kp": kp })
                .as_object()
                .cloned()
                .unwrap_or_default(),
            outcome: outcome.to_string(),
            y: Some(y),
        }
    }

    #[test]
    fn a_diverged_run_never_stretches_the_scale_and_is_marked() {
        let pts = vec![
            point(1.0, 1.0, "completed", 0.1),
            point(2.0, 1.0, "completed", 0.2),
            point(3.0, 1.0, "diverged", 7e5),
        ];
        let svg = lines("m", "kv", None, &pts);
        assert!(svg.contains(r#"data-outcome="diverged""#));
        assert!(
            svg.contains(r#"data-y-scale="linear""#),
            "two successes, one decade"
        );
        assert!(
            !svg.contains("700000\" cx"),
            "the diverged value is not plotted"
        );
    }

    #[test]
    fn a_wide_range_gets_a_log_scale() {
        let pts = vec![
            point(1.0, 1.0, "completed", 1e-4),
            point(2.0, 1.0, "completed", 1.0),
        ];
        assert!(scatter("m", "kv", &[], &pts).contains(r#"data-y-scale="log10""#));
        let h = heatmap("m", "kv", "kp", &pts);
        assert!(h.contains(r#"data-log-colour="true""#));
    }
}
