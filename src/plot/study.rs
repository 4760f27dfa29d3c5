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

use super::svg::{Frame, PALETTE, Series, Svg, WIDTH, esc, ramp, range};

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
    fn at(&self, path: &str) -> Option<f64> {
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

/// Markers of the outcomes that are not a success: (outcome, colour, SVG path of the
/// marker centred on 0,0).
const MARKS: &[(&str, &str, &str)] = &[
    ("diverged", "#d62728", "M-4,-4L4,4M-4,4L4,-4"),
    ("collided", "#8c564b", "M-4,-4H4V4H-4Z"),
    ("stuck", "#ff7f0e", "M0,-5L4.5,4H-4.5Z"),
    ("failed", "#7f7f7f", "M-5,0H5M0,-5V5"),
    ("cancelled", "#bcbd22", "M-4,0H4"),
];

fn mark_of(outcome: &str) -> (&'static str, &'static str) {
    MARKS
        .iter()
        .find(|(o, _, _)| *o == outcome)
        .map_or(("#7f7f7f", "M-3,-3H3V3H-3Z"), |(_, c, d)| (*c, *d))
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
fn others(points: &[&StudyPoint]) -> Vec<(String, String, bool)> {
    let mut n: BTreeMap<&str, usize> = BTreeMap::new();
    for p in points.iter().filter(|p| p.ok().is_none()) {
        *n.entry(p.outcome.as_str()).or_default() += 1;
    }
    n.into_iter()
        .map(|(o, k)| {
            (
                format!("{o}: {k} (not drawn to scale)"),
                mark_of(o).0.to_string(),
                false,
            )
        })
        .collect()
}

/// The outcome markers of `points` at their x, along the top edge.
fn top_marks(f: &Frame, points: &[(f64, &StudyPoint)]) -> String {
    let mut s = String::new();
    for (x, p) in points.iter().filter(|(_, p)| p.ok().is_none()) {
        let (color, d) = mark_of(&p.outcome);
        let _ = write!(
            s,
            r#"<path class="outcome" data-outcome="{o}" data-x="{x}" transform="translate({px} {py})" d="{d}" stroke="{color}" stroke-width="2" fill="none"/>"#,
            o = esc(&p.outcome),
            px = (f.sx(*x) * 100.0).round() / 100.0,
            py = f.sy(if f.log_y { 10f64.powf(f.y.1) } else { f.y.1 }) + 8.0,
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
        y_label: metric.to_string(),
        x: range(pts.iter().map(|p| p.0), 0.05),
        y: (ylo, yhi),
        log_y,
    };
    let mut svg = Svg::new("batch", &title);
    svg.axes(&f);
    (pts, f, svg)
}

/// The metric against `x`, one line per value of `by` (if any), through the median of
/// the successful runs at each x; every successful run is a dot.
pub fn lines(name: &str, metric: &str, x: &str, by: Option<&str>, points: &[StudyPoint]) -> String {
    let title = match by {
        Some(b) => format!("{name} — {metric} against {x}, by {b}"),
        None => format!("{name} — {metric} against {x}"),
    };
    let (pts, f, mut svg) = against(points, x, metric, title, format!("{x} (swept)"));
    let mut groups: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    for (xv, p) in &pts {
        let key = by
            .and_then(|b| p.label.get(b))
            .map_or_else(String::new, Value::to_string);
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
                dashed: false,
                xs: through.iter().map(|p| p.0).collect(),
                ys: through.iter().map(|p| p.1).collect(),
            },
        );
        for (xv, y) in line.iter() {
            dot(&mut dots, &f, *xv, *y, color, "success");
        }
        legend.push((
            format!("{label} ({} runs)", line.len()),
            color.to_string(),
            false,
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

/// Ends a one-colour figure: its marks, a note when nothing succeeded, and the legend
/// (the successes, then every other outcome of `all`).
fn finish(mut svg: Svg, marks: &str, successes: usize, empty: &str, all: &[&StudyPoint]) -> String {
    svg.raw(marks);
    svg.end_plot();
    if successes == 0 {
        svg.note(empty);
    }
    let mut legend = vec![(
        format!("success: {successes} runs"),
        PALETTE[0].to_string(),
        false,
    )];
    legend.extend(others(all));
    svg.legend(&legend);
    svg.finish()
}

/// The metric against a (drawn) value `x`, each job a dot coloured by outcome.
pub fn scatter(name: &str, metric: &str, x: &str, points: &[StudyPoint]) -> String {
    let title = format!("{name} — {metric} against {x}");
    let (pts, f, svg) = against(points, x, metric, title, x.to_string());
    let mut dots = String::new();
    let ok: Vec<&(f64, &StudyPoint)> = pts.iter().filter(|(_, p)| p.ok().is_some()).collect();
    for (xv, p) in &ok {
        dot(
            &mut dots,
            &f,
            *xv,
            p.ok().unwrap_or(0.0),
            PALETTE[0],
            &p.outcome,
        );
    }
    dots.push_str(&top_marks(&f, &pts));
    let all: Vec<&StudyPoint> = pts.iter().map(|p| p.1).collect();
    let empty = "no successful run has both values";
    finish(svg, &dots, ok.len(), empty, &all)
}

/// A histogram of the metric over the successful runs (√n bins, 5 to 50).
pub fn histogram(name: &str, metric: &str, points: &[StudyPoint]) -> String {
    let ys: Vec<f64> = points.iter().filter_map(StudyPoint::ok).collect();
    let (lo, hi) = range(ys.iter().copied(), 0.0);
    let bins = ((ys.len() as f64).sqrt().ceil() as usize).clamp(5, 50);
    let width = (hi - lo) / bins as f64;
    let mut counts = vec![0usize; bins];
    for y in &ys {
        let i = (((y - lo) / width) as usize).min(bins - 1);
        counts[i] += 1;
    }
    let top = counts.iter().copied().max().unwrap_or(0).max(1) as f64;
    let title = format!("{name} — {metric} over the successful runs");
    let f = Frame {
        title: title.clone(),
        x_label: metric.to_string(),
        y_label: "runs".to_string(),
        x: (lo, hi),
        y: (0.0, top * 1.1),
        log_y: false,
    };
    let mut svg = Svg::new("batch", &title);
    svg.axes(&f);
    let mut bars = String::new();
    for (i, n) in counts.iter().enumerate() {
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
    let all: Vec<&StudyPoint> = points.iter().collect();
    finish(svg, &bars, ys.len(), "no successful run", &all)
}

/// A heatmap cell: its successful runs' values, and the other jobs by outcome.
type Cell = (Vec<f64>, BTreeMap<String, usize>);

/// The metric's median over each cell's successful runs, on the grid of `x` × `y`, with a
/// colour bar; a cell with no successful run is grey and names its outcomes.
pub fn heatmap(name: &str, metric: &str, x: &str, y: &str, points: &[StudyPoint]) -> String {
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
    let title = format!("{name} — median {metric}");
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
    for (i, xv) in xs.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text class="x-tick" x="{:.2}" y="{:.2}" text-anchor="middle">{}</text>"#,
            left + (i as f64 + 0.5) * cw,
            top + ph + 16.0,
            esc(&xv.to_string())
        );
    }
    for (j, yv) in ys.iter().enumerate() {
        let _ = write!(
            s,
            r#"<text class="y-tick" x="{:.2}" y="{:.2}" text-anchor="end" dy="4">{}</text>"#,
            left - 6.0,
            top + ph - (j as f64 + 0.5) * ch,
            esc(&yv.to_string())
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
        let svg = lines("b", "m", "kv", None, &pts);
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
        assert!(scatter("b", "m", "kv", &pts).contains(r#"data-y-scale="log10""#));
        let h = heatmap("b", "m", "kv", "kp", &pts);
        assert!(h.contains(r#"data-log-colour="true""#));
    }
}
