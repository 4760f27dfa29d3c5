//! The maps: each run's path from above (north–east) or from the side (north–altitude),
//! equal scales, the obstacles to scale, the ground, start, goal and the events that
//! happened somewhere, as markers of their own shape in greys no series uses; one run's
//! path coloured by time (with its colour bar), several in their runs' styles. What an
//! animation moves is an overlay on the same frame.

use std::fmt::Write;

use serde_json::Value;

use super::data::RunData;
use super::svg::{self, Frame, Mark, Series, Svg, Swatch, esc, ramp, range, style};
use crate::scenario::{BasicShapeFile, ObstacleFile, PlannerFile, ScenarioFile};

#[derive(Clone, Copy, PartialEq, Eq)]
pub(super) enum View {
    /// Horizontal east (y), vertical north (x): a map, north up.
    Top,
    /// Horizontal north (x), vertical altitude (−z).
    Side,
}

/// (horizontal, vertical) map coordinates of an NED point.
pub(super) fn project(view: View, p: [f64; 3]) -> (f64, f64) {
    match view {
        View::Top => (p[1], p[0]),
        View::Side => (p[0], -p[2]),
    }
}

/// A drawn obstacle in map coordinates.
enum Outline {
    Circle { c: (f64, f64), r: f64 },
    Rect { min: (f64, f64), max: (f64, f64) },
    Dots(Vec<(f64, f64)>),
}

fn outlines(view: View, o: &ObstacleFile) -> Vec<(&'static str, Outline)> {
    let basic = |s: &BasicShapeFile| match s {
        BasicShapeFile::Cylinder(c) => cylinder(view, c.center_xy_m, c.radius_m, c.height_m),
        BasicShapeFile::Sphere(s) => ("sphere", sphere(view, s.center_m, s.radius_m)),
        BasicShapeFile::Box(b) => ("box", boxed(view, b.min_m, b.max_m)),
    };
    match o {
        ObstacleFile::Cylinder(c) => vec![cylinder(view, c.center_xy_m, c.radius_m, c.height_m)],
        ObstacleFile::Sphere(s) => vec![("sphere", sphere(view, s.center_m, s.radius_m))],
        ObstacleFile::Box(b) => vec![("box", boxed(view, b.min_m, b.max_m))],
        ObstacleFile::Points(p) => {
            // Up to 4 000 dots: enough to show the cloud's shape at 800 px.
            let step = (p.points_m.len() / 4000).max(1);
            vec![(
                "points",
                Outline::Dots(
                    p.points_m
                        .iter()
                        .step_by(step)
                        .map(|q| project(view, *q))
                        .collect(),
                ),
            )]
        }
        ObstacleFile::Sampled(s) => vec![basic(&s.shape)],
    }
}

fn cylinder(view: View, c: [f64; 2], r: f64, h: f64) -> (&'static str, Outline) {
    (
        "cylinder",
        match view {
            View::Top => Outline::Circle { c: (c[1], c[0]), r },
            View::Side => Outline::Rect {
                min: (c[0] - r, 0.0),
                max: (c[0] + r, h),
            },
        },
    )
}

fn sphere(view: View, c: [f64; 3], r: f64) -> Outline {
    Outline::Circle {
        c: project(view, c),
        r,
    }
}

fn boxed(view: View, lo: [f64; 3], hi: [f64; 3]) -> Outline {
    let (a, b) = (project(view, lo), project(view, hi));
    Outline::Rect {
        min: (a.0.min(b.0), a.1.min(b.1)),
        max: (a.0.max(b.0), a.1.max(b.1)),
    }
}

fn goal_of(s: &ScenarioFile) -> [f64; 3] {
    match &s.planner {
        PlannerFile::Poly7(p) => p.goal_m,
        PlannerFile::Poly7Waypoints(w) => w.waypoints.last().map_or([0.0; 3], |p| p.position_m),
        PlannerFile::MinSnap(w) => w.waypoints.last().map_or([0.0; 3], |p| p.position_m),
        PlannerFile::Sampled(s) => s.samples.position_m.last().copied().unwrap_or([0.0; 3]),
        PlannerFile::Apf(a) => a.goal_m,
    }
}

/// Where the vehicle was at `t_s` (linear interpolation along the samples).
fn position_at(r: &RunData, t_s: f64) -> Option<[f64; 3]> {
    let t = r.col("t_s");
    let i = t.partition_point(|v| *v < t_s);
    let pick = |k: usize| [r.col("x_m")[k], r.col("y_m")[k], r.col("z_m")[k]];
    if t.is_empty() {
        return None;
    }
    if i == 0 {
        return Some(pick(0));
    }
    if i >= t.len() {
        return Some(pick(t.len() - 1));
    }
    let u = (t_s - t[i - 1]) / (t[i] - t[i - 1]).max(f64::MIN_POSITIVE);
    let (a, b) = (pick(i - 1), pick(i));
    Some([0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * u))
}

/// What a map draws over its paths and markers, in the plot's frame (the animation's
/// moving vehicles), with the legend entries it adds.
pub(super) type Overlay<'a> = &'a dyn Fn(&Frame) -> (String, Vec<(String, Swatch)>);

/// The path of each run in `view`, obstacles to scale, start, goal and events marked;
/// `overlay` drawn on top.
pub(super) fn map(
    id: &str,
    runs: &[RunData],
    view: View,
    title: &str,
    overlay: Option<Overlay<'_>>,
) -> String {
    let first = &runs[0];
    let scenario = first.scenario.as_ref();
    let obstacles: Vec<(&'static str, Outline)> = scenario
        .map(|s| s.obstacles.iter().flat_map(|o| outlines(view, o)).collect())
        .unwrap_or_default();
    let start = scenario.map(|s| project(view, s.initial.position_m));
    let goal = scenario.map(|s| project(view, goal_of(s)));
    let paths: Vec<(Vec<f64>, Vec<f64>)> = runs
        .iter()
        .map(|r| {
            let pts: Vec<(f64, f64)> = (0..r.col("t_s").len())
                .map(|k| project(view, [r.col("x_m")[k], r.col("y_m")[k], r.col("z_m")[k]]))
                .collect();
            (
                pts.iter().map(|p| p.0).collect(),
                pts.iter().map(|p| p.1).collect(),
            )
        })
        .collect();
    // Bounds: every path, marker and obstacle (the ground's line is not a bound).
    let mut hs: Vec<f64> = paths.iter().flat_map(|p| p.0.iter().copied()).collect();
    let mut vs: Vec<f64> = paths.iter().flat_map(|p| p.1.iter().copied()).collect();
    for p in start.iter().chain(goal.iter()) {
        hs.push(p.0);
        vs.push(p.1);
    }
    for (_, o) in &obstacles {
        match o {
            Outline::Circle { c, r } => {
                hs.extend([c.0 - r, c.0 + r]);
                vs.extend([c.1 - r, c.1 + r]);
            }
            Outline::Rect { min, max } => {
                hs.extend([min.0, max.0]);
                vs.extend([min.1, max.1]);
            }
            Outline::Dots(d) => {
                hs.extend(d.iter().map(|p| p.0));
                vs.extend(d.iter().map(|p| p.1));
            }
        }
    }
    let (mut h, mut v) = (range(hs.into_iter(), 0.06), range(vs.into_iter(), 0.06));
    // Equal scales: widen the range that is short for its side of the plot box.
    let (pw, ph) = (svg::WIDTH - 78.0 - 24.0, svg::HEIGHT - 44.0 - 56.0);
    let (sh, sv) = (pw / (h.1 - h.0), ph / (v.1 - v.0));
    if sh < sv {
        let want = ph / sh;
        let mid = (v.0 + v.1) / 2.0;
        v = (mid - want / 2.0, mid + want / 2.0);
    } else {
        let want = pw / sv;
        let mid = (h.0 + h.1) / 2.0;
        h = (mid - want / 2.0, mid + want / 2.0);
    }
    let (x_label, y_label) = match view {
        View::Top => ("east y (m, NED)", "north x (m, NED)"),
        View::Side => ("north x (m, NED)", "altitude −z (m, NED z is down)"),
    };
    let f = Frame {
        title: title.to_string(),
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        x: h,
        y: v,
        log_y: false,
        x_categories: Vec::new(),
    };
    let mut svg = Svg::new(id, title);
    svg.axes(&f);
    let scale = f.scale_x();
    let mut s = String::new();
    if view == View::Side && scenario.is_some_and(|sc| sc.ground) {
        let _ = write!(
            s,
            r##"<line class="ground" x1="0" y1="{y}" x2="{w}" y2="{y}" stroke="#8b5a2b" stroke-width="2"/>"##,
            y = round2(f.sy(0.0)),
            w = svg::WIDTH
        );
    }
    for (kind, o) in &obstacles {
        match o {
            Outline::Circle { c, r } => {
                let _ = write!(
                    s,
                    r##"<circle class="obstacle" data-kind="{kind}" data-center-m="{} {}" data-radius-m="{r}" cx="{}" cy="{}" r="{}" fill="#bbbbbb" fill-opacity="0.6" stroke="#555"/>"##,
                    c.0,
                    c.1,
                    round2(f.sx(c.0)),
                    round2(f.sy(c.1)),
                    round2(r * scale)
                );
            }
            Outline::Rect { min, max } => {
                let _ = write!(
                    s,
                    r##"<rect class="obstacle" data-kind="{kind}" data-min-m="{} {}" data-max-m="{} {}" x="{}" y="{}" width="{}" height="{}" fill="#bbbbbb" fill-opacity="0.6" stroke="#555"/>"##,
                    min.0,
                    min.1,
                    max.0,
                    max.1,
                    round2(f.sx(min.0)),
                    round2(f.sy(max.1)),
                    round2((max.0 - min.0) * scale),
                    round2((max.1 - min.1) * scale)
                );
            }
            Outline::Dots(d) => {
                let _ = write!(
                    s,
                    r##"<g class="obstacle" data-kind="{kind}" fill="#777">"##
                );
                for p in d {
                    let _ = write!(
                        s,
                        r#"<circle cx="{}" cy="{}" r="1.2"/>"#,
                        round2(f.sx(p.0)),
                        round2(f.sy(p.1))
                    );
                }
                s.push_str("</g>");
            }
        }
    }
    svg.raw(&s);
    let mut legend: Vec<(String, Swatch)> = Vec::new();
    if runs.len() == 1 {
        // One run: the path coloured by time, in 64 pieces (enough for a smooth ramp).
        let (hx, vy) = &paths[0];
        let t = first.col("t_s");
        let (t0, t1) = (
            t.first().copied().unwrap_or(0.0),
            t.last().copied().unwrap_or(1.0),
        );
        // The last index (none for a run with no sample: one diverged before its first).
        let last = hx.len().saturating_sub(1);
        let pieces = 64.min(last).max(1);
        for k in 0..pieces {
            let (a, b) = (
                k * last.max(1) / pieces,
                ((k + 1) * last.max(1) / pieces).min(last),
            );
            if b <= a {
                continue;
            }
            let tm = t.get((a + b) / 2).copied().unwrap_or(t0);
            let u = if t1 > t0 { (tm - t0) / (t1 - t0) } else { 0.0 };
            svg.series(
                &f,
                &Series {
                    label: format!("path {:.1}–{:.1} s", t[a], t[b]),
                    color: ramp(u),
                    dash: "",
                    xs: hx[a..=b].to_vec(),
                    ys: vy[a..=b].to_vec(),
                },
            );
        }
        legend.push(("path, by time t".to_string(), Swatch::Ramp(t0, t1)));
    } else {
        for (i, (r, (hx, vy))) in runs.iter().zip(&paths).enumerate() {
            let (color, dash) = style(i);
            svg.series(
                &f,
                &Series {
                    label: r.label.clone(),
                    color: color.to_string(),
                    dash,
                    xs: hx.clone(),
                    ys: vy.clone(),
                },
            );
            legend.push((r.label.clone(), Swatch::Line(color.to_string(), dash)));
        }
    }
    // Markers: start, goal, and the events that happened somewhere; each its own shape,
    // in greys no series uses.
    let mut m = String::new();
    let mut placed = Vec::new();
    let mut shown: Vec<&'static str> = Vec::new();
    let mut put = |m: &mut String, kind: &str, p: (f64, f64)| {
        if let Some(&(key, _, mark, color)) =
            MARKERS.iter().find(|(_, kinds, ..)| kinds.contains(&kind))
        {
            marker(m, &mut placed, &f, kind, p, mark, color);
            if !shown.contains(&key) {
                shown.push(key);
            }
        }
    };
    if let Some(p) = start {
        put(&mut m, "start", p);
    }
    if let Some(p) = goal {
        put(&mut m, "goal", p);
    }
    for r in runs {
        for e in r.summary["events"].as_array().into_iter().flatten() {
            let kind = e["kind"].as_str().unwrap_or("");
            let at = e["position_m"]
                .as_array()
                .and_then(|a| {
                    let v: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
                    (v.len() == 3).then(|| [v[0], v[1], v[2]])
                })
                .or_else(|| e["t_s"].as_f64().and_then(|t| position_at(r, t)));
            if let Some(p) = at {
                put(&mut m, kind, project(view, p));
            }
        }
    }
    svg.raw(&m);
    if let Some(draw) = overlay {
        let (over, keys) = draw(&f);
        svg.raw(&over);
        legend.extend(keys);
    }
    svg.end_plot();
    for (key, _, mark, color) in MARKERS {
        if shown.contains(key) {
            legend.push((key.to_string(), Swatch::Mark(color.to_string(), *mark)));
        }
    }
    svg.legend(&legend);
    svg.finish()
}

/// The map's markers: legend text, the kinds each marks (`start`, `goal`, event kinds),
/// shape and colour (greys and black: no [`PALETTE`] colour, and told apart by shape).
const MARKERS: &[(&str, &[&str], Mark, &str)] = &[
    ("start", &["start"], Mark::Triangle, "#000000"),
    ("goal", &["goal"], Mark::Square, "#000000"),
    (
        "local minimum",
        &["local_minimum"],
        Mark::Diamond,
        "#555555",
    ),
    (
        "escape start / end",
        &["escape_started", "escape_ended"],
        Mark::Dot,
        "#555555",
    ),
    ("collision", &["collision"], Mark::Cross, "#000000"),
];

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// Draws a marker; its label moves down past labels already placed near it (a local
/// minimum and the escape that starts there share a point).
fn marker(
    out: &mut String,
    placed: &mut Vec<(f64, f64)>,
    f: &Frame,
    kind: &str,
    p: (f64, f64),
    mark: Mark,
    color: &str,
) {
    let (x, y) = (f.sx(p.0), f.sy(p.1));
    let mut ty = y - 7.0;
    while placed
        .iter()
        .any(|(px, py)| (px - (x + 7.0)).abs() < 60.0 && (py - ty).abs() < 12.0)
    {
        ty += 13.0;
    }
    placed.push((x + 7.0, ty));
    let _ = write!(
        out,
        r#"<g class="marker" data-kind="{k}" data-at-m="{} {}">{shape}<text x="{tx}" y="{ty}" font-size="11" fill="{color}">{label}</text></g>"#,
        p.0,
        p.1,
        k = esc(kind),
        shape = mark.draw(x, y, 5.5, color),
        tx = round2(x + 8.0),
        ty = round2(ty),
        label = esc(&kind.replace('_', " ")),
    );
}
