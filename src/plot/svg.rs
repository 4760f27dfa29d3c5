//! A small SVG writer for the figures: line charts (linear or log y), equal-aspect maps,
//! axes with "nice" ticks, legends. No fonts are read (text is left to the viewer's
//! `sans-serif`), no clock, no randomness: the same data give the same bytes.
//!
//! Elements carry classes and `data-` attributes (`series`, `legend-entry`, `x-label`,
//! `plot` with its data ranges and pixel box) so tests and scripts can check what was drawn
//! without a renderer.

use std::fmt::Write;

/// Width and height of every figure, px.
pub const WIDTH: f64 = 800.0;
/// See [`WIDTH`].
pub const HEIGHT: f64 = 450.0;
const LEFT: f64 = 78.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 44.0;
const BOTTOM: f64 = 56.0;

/// Tableau 10: distinguishable, and readable by most colour-blind viewers.
pub const PALETTE: [&str; 8] = [
    "#4e79a7", "#f28e2b", "#59a14f", "#e15759", "#76b7b2", "#edc948", "#b07aa1", "#9c755f",
];

/// Escapes text for XML content and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            '\'' => o.push_str("&#39;"),
            c if (c as u32) < 0x20 && c != '\n' && c != '\t' => {}
            c => o.push(c),
        }
    }
    o
}

/// A coordinate in px, two decimals (sub-pixel is enough; fixed width keeps bytes stable).
fn px(v: f64) -> String {
    let r = (v * 100.0).round() / 100.0;
    if r == 0.0 { "0".into() } else { format!("{r}") }
}

/// "Nice" ticks covering [lo, hi]: steps of 1, 2 or 5 × 10^k, about `target` of them.
pub fn nice_ticks(lo: f64, hi: f64, target: usize) -> (Vec<f64>, f64) {
    let span = (hi - lo).abs().max(f64::MIN_POSITIVE);
    let rough = span / target.max(1) as f64;
    let mag = 10f64.powf(rough.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * mag)
        .find(|s| *s >= rough)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step).floor() as i64;
    let ticks = (first..=last.max(first))
        .take(50)
        .map(|k| k as f64 * step)
        .filter(|t| *t >= lo - step * 1e-9 && *t <= hi + step * 1e-9)
        .collect();
    (ticks, step)
}

fn tick_label(v: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).clamp(0.0, 8.0) as usize;
    let s = format!("{v:.decimals$}");
    // "-0.0" is 0.
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        s.trim_start_matches('-').to_string()
    } else {
        s
    }
}

/// One drawn line.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text.
    pub label: String,
    /// Stroke colour.
    pub color: String,
    /// Dashed?
    pub dashed: bool,
    /// x values (increasing for time series; NaN breaks the line).
    pub xs: Vec<f64>,
    /// y values (NaN breaks the line).
    pub ys: Vec<f64>,
}

/// A chart's frame: title, axis labels and the data ranges, mapped to the plot box.
#[derive(Clone, Debug)]
pub struct Frame {
    /// Title.
    pub title: String,
    /// x axis label, with unit.
    pub x_label: String,
    /// y axis label, with unit.
    pub y_label: String,
    /// Data range shown, x.
    pub x: (f64, f64),
    /// Data range shown, y (log10 of the values on a log axis).
    pub y: (f64, f64),
    /// Log y axis?
    pub log_y: bool,
}

impl Frame {
    fn pw() -> f64 {
        WIDTH - LEFT - RIGHT
    }
    fn ph() -> f64 {
        HEIGHT - TOP - BOTTOM
    }
    /// Data x to px.
    pub fn sx(&self, x: f64) -> f64 {
        LEFT + (x - self.x.0) / (self.x.1 - self.x.0) * Frame::pw()
    }
    /// Data y to px (the value itself; its log is taken on a log axis).
    pub fn sy(&self, y: f64) -> f64 {
        let v = if self.log_y { y.log10() } else { y };
        TOP + Frame::ph() - (v - self.y.0) / (self.y.1 - self.y.0) * Frame::ph()
    }
    /// px per data unit along x (maps: equal on both axes).
    pub fn scale_x(&self) -> f64 {
        Frame::pw() / (self.x.1 - self.x.0)
    }
}

/// Range of finite values, padded by `pad` of the span; a flat range gets ±1 (or ±10 %).
pub fn range(values: impl Iterator<Item = f64>, pad: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    if span <= 1e-12 * lo.abs().max(1.0) {
        let d = if lo.abs() > 0.0 { lo.abs() * 0.1 } else { 1.0 };
        return (lo - d, hi + d);
    }
    (lo - span * pad, hi + span * pad)
}

/// The SVG document being written.
pub struct Svg {
    out: String,
    /// Unique per figure, so several figures inlined in one page keep their own clip.
    id: String,
}

impl Svg {
    /// Starts figure `id` (an XML name) with its title.
    pub fn new(id: &str, title: &str) -> Svg {
        let mut out = String::with_capacity(64 * 1024);
        let _ = write!(
            out,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12"><title>{t}</title><rect width="{w}" height="{h}" fill="white"/><text class="title" x="{cx}" y="24" text-anchor="middle" font-size="15" font-weight="bold">{t}</text>"#,
            w = WIDTH,
            h = HEIGHT,
            cx = WIDTH / 2.0,
            t = esc(title)
        );
        Svg {
            out,
            id: id.to_string(),
        }
    }

    /// Raw markup (already escaped).
    pub fn raw(&mut self, s: &str) {
        self.out.push_str(s);
    }

    /// Axes, grid, ticks and labels of `f`; opens the clipped plot group.
    pub fn axes(&mut self, f: &Frame) {
        let (l, t, pw, ph) = (LEFT, TOP, Frame::pw(), Frame::ph());
        let id = esc(&self.id);
        let _ = write!(
            self.out,
            r##"<defs><clipPath id="clip-{id}"><rect x="{l}" y="{t}" width="{pw}" height="{ph}"/></clipPath></defs><rect x="{l}" y="{t}" width="{pw}" height="{ph}" fill="none" stroke="#444"/>"##
        );
        let (xt, xs) = nice_ticks(f.x.0, f.x.1, 8);
        for v in xt {
            let x = px(f.sx(v));
            let _ = write!(
                self.out,
                r##"<line x1="{x}" y1="{t}" x2="{x}" y2="{b}" stroke="#e6e6e6"/><text x="{x}" y="{ty}" text-anchor="middle">{lab}</text>"##,
                b = px(t + ph),
                ty = px(t + ph + 16.0),
                lab = esc(&tick_label(v, xs))
            );
        }
        let ticks: Vec<(f64, String)> = if f.log_y {
            let (a, b) = (f.y.0.ceil() as i64, f.y.1.floor() as i64);
            let every = ((b - a) / 8 + 1).max(1);
            (a..=b)
                .filter(|k| (k - a) % every == 0)
                .map(|k| (10f64.powi(k as i32), format!("1e{k}")))
                .collect()
        } else {
            let (yt, ys) = nice_ticks(f.y.0, f.y.1, 6);
            yt.into_iter().map(|v| (v, tick_label(v, ys))).collect()
        };
        for (v, lab) in ticks {
            let y = px(f.sy(v));
            let _ = write!(
                self.out,
                r##"<line x1="{l}" y1="{y}" x2="{r}" y2="{y}" stroke="#e6e6e6"/><text x="{tx}" y="{y}" dy="4" text-anchor="end">{lab}</text>"##,
                r = px(l + pw),
                tx = px(l - 6.0),
                lab = esc(&lab)
            );
        }
        let _ = write!(
            self.out,
            r#"<text class="x-label" x="{cx}" y="{xy}" text-anchor="middle">{xl}</text><text class="y-label" transform="translate(18 {cy}) rotate(-90)" text-anchor="middle">{yl}</text><g class="plot" clip-path="url(#clip-{id})" data-x-range="{x0} {x1}" data-y-range="{y0} {y1}" data-y-scale="{sc}" data-px="{l} {t} {pw} {ph}">"#,
            cx = px(l + pw / 2.0),
            xy = px(HEIGHT - 14.0),
            cy = px(t + ph / 2.0),
            xl = esc(&f.x_label),
            yl = esc(&f.y_label),
            x0 = f.x.0,
            x1 = f.x.1,
            y0 = f.y.0,
            y1 = f.y.1,
            sc = if f.log_y { "log10" } else { "linear" },
            id = esc(&self.id),
        );
    }

    /// Closes the plot group opened by [`Svg::axes`].
    pub fn end_plot(&mut self) {
        self.out.push_str("</g>");
    }

    /// A series as one path, decimated to at most two points per pixel column (min and max
    /// of each column, in order): the drawn envelope is the data's, the data are untouched.
    pub fn series(&mut self, f: &Frame, s: &Series) {
        let d = path_data(f, &s.xs, &s.ys);
        let _ = write!(
            self.out,
            r#"<g class="series" data-label="{lab}"><path d="{d}" fill="none" stroke="{c}" stroke-width="1.6"{dash} stroke-linejoin="round"/></g>"#,
            lab = esc(&s.label),
            c = s.color,
            dash = if s.dashed {
                r#" stroke-dasharray="6 4""#
            } else {
                ""
            },
        );
    }

    /// The legend box, top right inside the plot.
    pub fn legend(&mut self, entries: &[(String, String, bool)]) {
        if entries.is_empty() {
            return;
        }
        let width = entries
            .iter()
            .map(|(l, _, _)| l.chars().count())
            .max()
            .unwrap_or(0) as f64
            * 6.8
            + 40.0;
        let (x, y) = (WIDTH - RIGHT - width - 8.0, TOP + 8.0);
        let h = entries.len() as f64 * 17.0 + 8.0;
        let _ = write!(
            self.out,
            r##"<g class="legend"><rect x="{x}" y="{y}" width="{w}" height="{h}" fill="white" fill-opacity="0.85" stroke="#bbb"/>"##,
            x = px(x),
            y = px(y),
            w = px(width),
            h = px(h)
        );
        for (i, (label, color, dashed)) in entries.iter().enumerate() {
            let ly = y + 14.0 + i as f64 * 17.0;
            let _ = write!(
                self.out,
                r#"<line x1="{x1}" y1="{yy}" x2="{x2}" y2="{yy}" stroke="{color}" stroke-width="2.5"{dash}/><text class="legend-entry" x="{tx}" y="{ty}">{lab}</text>"#,
                x1 = px(x + 8.0),
                x2 = px(x + 30.0),
                yy = px(ly - 4.0),
                tx = px(x + 36.0),
                ty = px(ly),
                dash = if *dashed {
                    r#" stroke-dasharray="5 3""#
                } else {
                    ""
                },
                lab = esc(label)
            );
        }
        self.out.push_str("</g>");
    }

    /// A note under the title (e.g. why a figure is empty).
    pub fn note(&mut self, text: &str) {
        let _ = write!(
            self.out,
            r##"<text class="note" x="{x}" y="{y}" text-anchor="middle" fill="#666">{t}</text>"##,
            x = WIDTH / 2.0,
            y = TOP + Frame::ph() / 2.0,
            t = esc(text)
        );
    }

    /// Finishes the document.
    pub fn finish(mut self) -> String {
        self.out.push_str("</svg>\n");
        self.out
    }
}

/// Path data for (xs, ys): NaN starts a new subpath; points falling in one pixel column
/// are reduced to that column's first, min, max and last.
pub fn path_data(f: &Frame, xs: &[f64], ys: &[f64]) -> String {
    let mut d = String::new();
    let mut pen_down = false;
    let mut column: Option<i64> = None;
    let mut bucket: Vec<(f64, f64)> = Vec::new();
    let flush = |d: &mut String, bucket: &mut Vec<(f64, f64)>, pen_down: &mut bool| {
        if bucket.is_empty() {
            return;
        }
        let keep: Vec<(f64, f64)> = if bucket.len() <= 4 {
            bucket.clone()
        } else {
            let (mut lo, mut hi) = (0, 0);
            for (i, p) in bucket.iter().enumerate() {
                if p.1 < bucket[lo].1 {
                    lo = i;
                }
                if p.1 > bucket[hi].1 {
                    hi = i;
                }
            }
            let mut idx = vec![0, lo.min(hi), lo.max(hi), bucket.len() - 1];
            idx.dedup();
            idx.into_iter().map(|i| bucket[i]).collect()
        };
        for (x, y) in keep {
            let _ = write!(
                d,
                "{}{},{}",
                if *pen_down { "L" } else { "M" },
                px(x),
                px(y)
            );
            *pen_down = true;
        }
        bucket.clear();
    };
    for (&x, &y) in xs.iter().zip(ys) {
        let yv = if f.log_y && y <= 0.0 { f64::NAN } else { y };
        if !x.is_finite() || !yv.is_finite() {
            flush(&mut d, &mut bucket, &mut pen_down);
            pen_down = false;
            column = None;
            continue;
        }
        // Clamp far-off values so the path stays finite and the clip does the rest.
        let (sx, sy) = (f.sx(x).clamp(-1e5, 1e5), f.sy(yv).clamp(-1e5, 1e5));
        let c = sx.floor() as i64;
        if column != Some(c) {
            flush(&mut d, &mut bucket, &mut pen_down);
            column = Some(c);
        }
        bucket.push((sx, sy));
    }
    flush(&mut d, &mut bucket, &mut pen_down);
    d
}

/// A colour on a perceptually ordered ramp (viridis, five stops), `t` in 0..1.
pub fn ramp(t: f64) -> String {
    const STOPS: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let s = t * 4.0;
    let i = (s.floor() as usize).min(3);
    let u = s - i as f64;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    let c = |x: f64, y: f64| (x + (y - x) * u).round() as u8;
    format!("#{:02x}{:02x}{:02x}", c(a.0, b.0), c(a.1, b.1), c(a.2, b.2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        let (t, step) = nice_ticks(0.0, 50.0, 8);
        assert!((step - 5.0).abs() < 1e-12 || (step - 10.0).abs() < 1e-12);
        assert!(t.first().is_some_and(|v| *v >= 0.0) && t.last().is_some_and(|v| *v <= 50.0));
        let (t, _) = nice_ticks(-0.013, 0.021, 6);
        assert!(t.contains(&0.0), "{t:?}");
        assert_eq!(tick_label(-0.0, 0.01), "0.00");
    }

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc("a<b & \"c\""), "a&lt;b &amp; &quot;c&quot;");
    }

    #[test]
    fn dense_series_are_reduced_per_pixel_column_but_keep_their_extremes() {
        let f = Frame {
            title: String::new(),
            x_label: String::new(),
            y_label: String::new(),
            x: (0.0, 1.0),
            y: (-2.0, 2.0),
            log_y: false,
        };
        let n = 100_000;
        let xs: Vec<f64> = (0..n).map(|i| i as f64 / n as f64).collect();
        let ys: Vec<f64> = xs.iter().map(|x| (x * 400.0).sin()).collect();
        let d = path_data(&f, &xs, &ys);
        let points = d.matches(['M', 'L']).count();
        assert!(points <= 4 * 700, "{points} points drawn");
        // The envelope reaches both extremes of the data.
        let top = f.sy(1.0);
        let ys_px: Vec<f64> = d
            .split(['M', 'L'])
            .filter_map(|p| p.split(',').nth(1)?.parse().ok())
            .collect();
        assert!(ys_px.iter().any(|y| (y - top).abs() < 0.5));
        assert!(ys_px.iter().any(|y| (y - f.sy(-1.0)).abs() < 0.5));
    }
}
