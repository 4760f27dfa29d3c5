//! The flight replayed: the path from above and from the side (the maps of [`super::map`]),
//! each with the vehicle moving along it as its body axes (x forward, y right, z down:
//! FRD), and the simulated time shown. SMIL animation (`<animateTransform>`, `<animate>`),
//! so it plays in a browser with no JavaScript and the reports' CSP stays as it is; a
//! viewer without SMIL shows the first frame. A comparison moves every controller's
//! vehicle together, each marked by a dot in its run's colour.
//!
//! Attitude from the quaternion columns (body to world, Hamilton, w ≥ 0); a body axis is
//! drawn as the projection of R·e_i onto the view, so an axis seen end-on is short.

use std::fmt::Write;

use super::data::RunData;
use super::map::{View, map, project};
use super::svg::{Frame, Mark, Swatch, esc, style};

/// Keyframes over the run: 240 (the replay's 4–30 s at 8–60 frames a second) keep the
/// motion smooth between linear interpolations and the figure under ~100 kB a run.
const FRAMES: usize = 240;
/// The replay lasts the run's own time, within these wall-clock bounds (s): a 0.5 s run
/// is not a blink, a 600 s one not ten minutes.
const REPLAY_S: (f64, f64) = (4.0, 30.0);
/// Time labels shown in turn (each holds for 1/60 of the replay).
const TIME_LABELS: usize = 60;
/// A body axis drawn at full length, px.
const ARM_PX: f64 = 22.0;
/// The body axes' colours: dark shades that are none of the series' palette.
const ARMS: [(&str, &str); 3] = [
    ("body x (forward)", "#a63603"),
    ("body y (right)", "#006d2c"),
    ("body z (down)", "#08519c"),
];

/// The animation of `runs` (one, or a comparison's): the top view above the side view.
pub(super) fn animation(runs: &[RunData]) -> String {
    let ends = |pick: fn(&[f64]) -> Option<&f64>| {
        runs.iter()
            .filter_map(|r| pick(r.col("t_s")).copied())
            .collect::<Vec<f64>>()
    };
    let t0 = ends(<[f64]>::first)
        .into_iter()
        .fold(f64::INFINITY, f64::min);
    let t1 = ends(<[f64]>::last)
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    let (t0, t1) = if t0.is_finite() && t1 > t0 {
        (t0, t1)
    } else {
        (0.0, 1.0)
    };
    let times: Vec<f64> = (0..=FRAMES)
        .map(|k| t0 + (t1 - t0) * k as f64 / FRAMES as f64)
        .collect();
    let replay_s = (t1 - t0).clamp(REPLAY_S.0, REPLAY_S.1);
    let panel = |id: &str, view: View, title: &str| {
        let draw = |f: &Frame| overlay(f, runs, view, &times, replay_s);
        map(id, runs, view, title, Some(&draw))
    };
    let top = panel("animation-top", View::Top, "replay from above");
    let side = panel("animation-side", View::Side, "replay from the side");
    let (h_top, h_side) = (height_of(&top), height_of(&side));
    let mut out = String::with_capacity(top.len() + side.len() + 512);
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12" data-title="flight replay" data-replay-s="{replay_s}" data-t-range="{t0} {t1}"><title>flight replay</title><rect width="{w}" height="{h}" fill="white"/><g class="panel">{top}</g><g class="panel" transform="translate(0 {h_top})">{side}</g></svg>"#,
        w = super::svg::WIDTH,
        h = h_top + h_side,
        top = top.trim_end(),
        side = side.trim_end(),
    );
    out.push('\n');
    out
}

/// The `height` of an SVG document's root element, px.
fn height_of(svg: &str) -> f64 {
    svg.split_once(" height=\"")
        .and_then(|(_, rest)| rest.split_once('"'))
        .and_then(|(h, _)| h.parse().ok())
        .unwrap_or(super::svg::HEIGHT)
}

/// A body-to-world rotation's columns (R·e_x, R·e_y, R·e_z) from a unit quaternion.
fn body_axes([w, x, y, z]: [f64; 4]) -> [[f64; 3]; 3] {
    [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y + w * z),
            2.0 * (x * z - w * y),
        ],
        [
            2.0 * (x * y - w * z),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z + w * x),
        ],
        [
            2.0 * (x * z + w * y),
            2.0 * (y * z - w * x),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ]
}

/// The sample index at or before `t_s` (the last one past the end).
fn index_at(t: &[f64], t_s: f64) -> usize {
    t.partition_point(|v| *v <= t_s).saturating_sub(1)
}

/// Values of one animated attribute, `;`-separated, two decimals.
fn values(v: impl Iterator<Item = String>) -> String {
    v.collect::<Vec<_>>().join(";")
}

fn px2(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    if r == 0.0 { "0".into() } else { r.to_string() }
}

/// Each run's vehicle moving in `f` (its position and body axes at each of `times`), and
/// the time shown in turn; with the legend entries of the axes (and of each run's dot).
fn overlay(
    f: &Frame,
    runs: &[RunData],
    view: View,
    times: &[f64],
    replay_s: f64,
) -> (String, Vec<(String, Swatch)>) {
    let mut s = String::new();
    let anim = |attr: &str, v: &str| {
        format!(
            r#"<animate attributeName="{attr}" values="{v}" dur="{replay_s}s" repeatCount="indefinite"/>"#
        )
    };
    for (k, r) in runs.iter().enumerate() {
        let t = r.col("t_s");
        if t.is_empty() || r.col("qw").len() != t.len() {
            continue;
        }
        let at: Vec<usize> = times.iter().map(|x| index_at(t, *x)).collect();
        let point = |i: usize| [r.col("x_m")[i], r.col("y_m")[i], r.col("z_m")[i]];
        let screen: Vec<(f64, f64)> = at
            .iter()
            .map(|&i| {
                let (h, v) = project(view, point(i));
                (f.sx(h), f.sy(v))
            })
            .collect();
        let axes: Vec<[[f64; 3]; 3]> = at
            .iter()
            .map(|&i| {
                body_axes([
                    r.col("qw")[i],
                    r.col("qx")[i],
                    r.col("qy")[i],
                    r.col("qz")[i],
                ])
            })
            .collect();
        let (x0, y0) = screen[0];
        let _ = write!(
            s,
            r#"<g class="vehicle" data-label="{label}" transform="translate({} {})"><animateTransform attributeName="transform" type="translate" values="{}" dur="{replay_s}s" repeatCount="indefinite"/>"#,
            px2(x0),
            px2(y0),
            values(
                screen
                    .iter()
                    .map(|(x, y)| format!("{} {}", px2(*x), px2(*y)))
            ),
            label = esc(&r.label),
        );
        for (axis, (_, color)) in ARMS.iter().enumerate() {
            // Screen y grows downwards: a vertical map coordinate is negated.
            let end = |a: &[[f64; 3]; 3]| {
                let (h, v) = project(view, a[axis]);
                (ARM_PX * h, -ARM_PX * v)
            };
            let (ex, ey) = end(&axes[0]);
            let _ = write!(
                s,
                r#"<line class="arm" x1="0" y1="0" x2="{}" y2="{}" stroke="{color}" stroke-width="2.5" stroke-linecap="round">{}{}</line>"#,
                px2(ex),
                px2(ey),
                anim("x2", &values(axes.iter().map(|a| px2(end(a).0)))),
                anim("y2", &values(axes.iter().map(|a| px2(end(a).1)))),
            );
        }
        let (color, _) = style(k);
        s.push_str(&Mark::Dot.draw(0.0, 0.0, 4.0, color));
        s.push_str("</g>");
    }
    // The time, one label at a time: each visible for its 1/TIME_LABELS of the replay.
    let (t0, t1) = (times[0], times[times.len() - 1]);
    for i in 0..TIME_LABELS {
        let (a, b) = (
            i as f64 / TIME_LABELS as f64,
            (i + 1) as f64 / TIME_LABELS as f64,
        );
        let t = t0 + (t1 - t0) * a;
        let (vals, keys) = if i == 0 {
            ("visible;hidden".to_string(), format!("0;{b}"))
        } else if i + 1 == TIME_LABELS {
            ("hidden;visible".to_string(), format!("0;{a}"))
        } else {
            ("hidden;visible;hidden".to_string(), format!("0;{a};{b}"))
        };
        let _ = write!(
            s,
            r##"<text class="time" x="{x}" y="{y}" font-size="13" font-weight="bold" fill="#222" visibility="{v0}">t = {t:.1} s<animate attributeName="visibility" values="{vals}" keyTimes="{keys}" calcMode="discrete" dur="{replay_s}s" repeatCount="indefinite"/></text>"##,
            x = px2(f.sx(f.x.0) + 8.0),
            y = px2(f.sy(f.y.1) + 18.0),
            v0 = if i == 0 { "visible" } else { "hidden" },
        );
    }
    let mut legend: Vec<(String, Swatch)> = ARMS
        .iter()
        .map(|(label, color)| (label.to_string(), Swatch::Line(color.to_string(), "")))
        .collect();
    if runs.len() > 1 {
        for (k, r) in runs.iter().enumerate() {
            let (color, _) = style(k);
            legend.push((
                format!("{} (vehicle)", r.label),
                Swatch::Mark(color.to_string(), Mark::Dot),
            ));
        }
    }
    (s, legend)
}

#[cfg(test)]
mod tests {
    use super::body_axes;

    /// The axes of a yaw of 90° about z (down): forward points east, right points south.
    #[test]
    fn a_quarter_turn_about_down_points_forward_east() {
        let h = std::f64::consts::FRAC_PI_4;
        let [x, y, z] = body_axes([h.cos(), 0.0, 0.0, h.sin()]);
        let near = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(p, q)| (p - q).abs() < 1e-12);
        assert!(near(x, [0.0, 1.0, 0.0]), "{x:?}");
        assert!(near(y, [-1.0, 0.0, 0.0]), "{y:?}");
        assert!(near(z, [0.0, 0.0, 1.0]), "{z:?}");
    }
}
