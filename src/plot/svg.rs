//! A small SVG writer for the figures: line charts (linear or log y), equal-aspect maps,
//! axes with "nice" ticks, legends. No fonts are read (text is left to the viewer's
//! `sans-serif`), no clock, no randomness: the same data give the same bytes.
//!
//! The legend sits under the plot, outside it, in as many columns as fit: it covers no
//! data whatever the data are, and the figure grows by its rows. Each run of a comparison
//! has its own colour *and* dash pattern ([`style`]), so a line under another still
//! shows, and in grey print; a sparse series also gets a dot at each point.
//!
//! Elements carry classes and `data-` attributes (`series` with its `data-color` and
//! `data-dash`, `legend-entry`, `x-label`, `plot` with its data ranges and pixel box) so
//! tests and scripts can check what was drawn without a renderer.

use std::fmt::Write;

/// Width and height of every figure, px.
pub const WIDTH: f64 = 800.0;
/// See [`WIDTH`].
pub const HEIGHT: f64 = 450.0;
const LEFT: f64 = 78.0;
const RIGHT: f64 = 24.0;
const TOP: f64 = 44.0;
const BOTTOM: f64 = 56.0;

/// The series colours: Okabe and Ito's colour-blind-safe set (Okabe & Ito 2008, "Color
/// Universal Design") without its black, which the norm lines use, and with Tol's wine
/// (#882255) as the eighth; the markers of the maps are greys, which no series uses.
pub const PALETTE: [&str; 8] = [
    "#0072b2", "#e69f00", "#009e73", "#d55e00", "#cc79a7", "#56b4e9", "#b8a000", "#882255",
];

/// Dash patterns (SVG `stroke-dasharray`; "" is solid), one per run with [`PALETTE`]'s
/// colour of the same index: eight runs, eight distinct (colour, dash) pairs.
pub const DASHES: [&str; 8] = [
    "",
    "8 3",
    "4 2 1 2",
    "10 3 2 3",
    "5 5",
    "14 4",
    "12 3 3 3",
    "8 2 2 2 2 2",
];

/// The dash of a quantity drawn beside a run's own line (an estimate beside the acting
/// value, ‖e_v‖ beside ‖e_p‖): in none of [`DASHES`], so its (colour, dash) pair is
/// distinct from every run's.
pub const SECOND_DASH: &str = "1 3";

/// The colour of a norm drawn over its components (not a [`PALETTE`] colour).
pub const NORM_COLOR: &str = "#222222";

/// Run `i`'s (colour, dash) of a comparison.
pub fn style(i: usize) -> (&'static str, &'static str) {
    (PALETTE[i % PALETTE.len()], DASHES[i % DASHES.len()])
}

/// A series with at most this many finite points gets a dot at each (so a few samples are
/// not read as a straight line).
const SPARSE_POINTS: usize = 40;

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
    /// `stroke-dasharray` ("" solid).
    pub dash: &'static str,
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
    /// Names of the x positions 0, 1, … of a categorical axis (a box plot's cells); empty
    /// for a numeric one.
    pub x_categories: Vec<String>,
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

/// A legend entry's swatch.
#[derive(Clone, Debug)]
pub enum Swatch {
    /// A line of a colour and dash (a series).
    Line(String, &'static str),
    /// A marker of a colour and shape (a point, an event on a map).
    Mark(String, Mark),
    /// The time ramp of a path coloured by time, from `t0` to `t1` s: a colour bar.
    Ramp(f64, f64),
}

/// A marker's shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mark {
    /// A filled circle.
    Dot,
    /// A triangle, point up.
    Triangle,
    /// A square.
    Square,
    /// A diamond.
    Diamond,
    /// An ×.
    Cross,
}

impl Mark {
    /// The shape centred at (x, y) px, `r` px from its centre to its edge, in `color`.
    pub fn draw(self, x: f64, y: f64, r: f64, color: &str) -> String {
        let stroke = r#"stroke="white" stroke-width="1.2""#;
        match self {
            Mark::Dot => format!(
                r#"<circle cx="{}" cy="{}" r="{}" fill="{color}" {stroke}/>"#,
                px(x),
                px(y),
                px(r)
            ),
            Mark::Triangle => format!(
                r#"<path d="M{},{}L{},{}L{},{}Z" fill="{color}" {stroke}/>"#,
                px(x),
                px(y - r),
                px(x + r),
                px(y + 0.8 * r),
                px(x - r),
                px(y + 0.8 * r)
            ),
            Mark::Square => format!(
                r#"<rect x="{}" y="{}" width="{w}" height="{w}" fill="{color}" {stroke}/>"#,
                px(x - 0.85 * r),
                px(y - 0.85 * r),
                w = px(1.7 * r)
            ),
            Mark::Diamond => format!(
                r#"<path d="M{},{}L{},{}L{},{}L{},{}Z" fill="{color}" {stroke}/>"#,
                px(x),
                px(y - r),
                px(x + r),
                px(y),
                px(x),
                px(y + r),
                px(x - r),
                px(y)
            ),
            Mark::Cross => format!(
                r#"<path d="M{},{}L{},{}M{},{}L{},{}" stroke="{color}" stroke-width="2.4" fill="none"/>"#,
                px(x - 0.8 * r),
                px(y - 0.8 * r),
                px(x + 0.8 * r),
                px(y + 0.8 * r),
                px(x + 0.8 * r),
                px(y - 0.8 * r),
                px(x - 0.8 * r),
                px(y + 0.8 * r)
            ),
        }
    }
}

/// The SVG document being written.
pub struct Svg {
    /// Everything after the opening tag (written at [`Svg::finish`], once the legend's
    /// height is known).
    out: String,
    /// Unique per figure, so several figures inlined in one page keep their own clip.
    id: String,
    title: String,
    /// Px the legend adds under [`HEIGHT`].
    legend_height: f64,
}

impl Svg {
    /// Starts figure `id` (an XML name) with its title.
    pub fn new(id: &str, title: &str) -> Svg {
        let mut out = String::with_capacity(64 * 1024);
        let _ = write!(
            out,
            r#"<title>{t}</title><text class="title" x="{cx}" y="24" text-anchor="middle" font-size="15" font-weight="bold">{t}</text>"#,
            cx = WIDTH / 2.0,
            t = esc(title)
        );
        Svg {
            out,
            id: id.to_string(),
            title: title.to_string(),
            legend_height: 0.0,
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
        let x_ticks: Vec<(f64, String)> = if f.x_categories.is_empty() {
            let (xt, xs) = nice_ticks(f.x.0, f.x.1, 8);
            xt.into_iter().map(|v| (v, tick_label(v, xs))).collect()
        } else {
            f.x_categories
                .iter()
                .enumerate()
                .map(|(i, c)| (i as f64, c.clone()))
                .collect()
        };
        for (v, lab) in x_ticks {
            let x = px(f.sx(v));
            let _ = write!(
                self.out,
                r##"<line x1="{x}" y1="{t}" x2="{x}" y2="{b}" stroke="#e6e6e6"/><text class="x-tick" x="{x}" y="{ty}" text-anchor="middle">{lab}</text>"##,
                b = px(t + ph),
                ty = px(t + ph + 16.0),
                lab = esc(&lab)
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
    /// A sparse one gets a dot at each point.
    pub fn series(&mut self, f: &Frame, s: &Series) {
        let d = path_data(f, &s.xs, &s.ys);
        let _ = write!(
            self.out,
            r#"<g class="series" data-label="{lab}" data-color="{c}" data-dash="{dash}"><path d="{d}" fill="none" stroke="{c}" stroke-width="1.6"{dash_attr} stroke-linejoin="round"/>"#,
            lab = esc(&s.label),
            c = s.color,
            dash = s.dash,
            dash_attr = dash_attr(s.dash),
        );
        let finite = || {
            s.xs.iter()
                .zip(&s.ys)
                .filter(|(x, y)| x.is_finite() && y.is_finite() && (!f.log_y || **y > 0.0))
        };
        if finite().count() <= SPARSE_POINTS {
            for (x, y) in finite() {
                let _ = write!(
                    self.out,
                    r#"<circle class="vertex" cx="{}" cy="{}" r="2.6" fill="{}"/>"#,
                    px(f.sx(*x).clamp(-1e5, 1e5)),
                    px(f.sy(*y).clamp(-1e5, 1e5)),
                    s.color
                );
            }
        }
        self.out.push_str("</g>");
    }

    /// The legend entries of `series` (those with a label), each a line of its style.
    pub fn keys(series: &[Series]) -> Vec<(String, Swatch)> {
        series
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(|s| (s.label.clone(), Swatch::Line(s.color.clone(), s.dash)))
            .collect()
    }

    /// The legend, under the plot and its x label: entries in rows of as many columns as
    /// fit the width (each as wide as the widest), the figure made taller by its rows.
    pub fn legend(&mut self, entries: &[(String, Swatch)]) {
        if entries.is_empty() {
            return;
        }
        // 6.6 px a character of 11 px sans-serif (wider than most glyphs: nothing is
        // clipped), 34 px of swatch and gap; a colour bar's entry holds its 120 px ramp.
        let width_of = |(label, swatch): &(String, Swatch)| {
            let swatch_px = if matches!(swatch, Swatch::Ramp(..)) {
                RAMP_ENTRY
            } else {
                34.0
            };
            label.chars().count() as f64 * 6.6 + swatch_px + 16.0
        };
        let column = entries
            .iter()
            .map(width_of)
            .fold(0.0, f64::max)
            .min(WIDTH - 2.0 * LEGEND_SIDE);
        let columns =
            (((WIDTH - 2.0 * LEGEND_SIDE) / column).floor() as usize).clamp(1, entries.len());
        let rows = entries.len().div_ceil(columns);
        let top = HEIGHT;
        self.legend_height = rows as f64 * LEGEND_ROW + 8.0;
        let left = (WIDTH - column * columns as f64) / 2.0;
        let _ = write!(
            self.out,
            r##"<g class="legend" data-px="{} {} {} {}">"##,
            px(left),
            px(top),
            px(column * columns as f64),
            px(self.legend_height)
        );
        for (i, (label, swatch)) in entries.iter().enumerate() {
            let x = left + (i % columns) as f64 * column;
            let y = top + 12.0 + (i / columns) as f64 * LEGEND_ROW;
            let mid = y - 4.0;
            let text_x = match swatch {
                Swatch::Line(color, dash) => {
                    let _ = write!(
                        self.out,
                        r#"<line x1="{}" y1="{m}" x2="{}" y2="{m}" stroke="{color}" stroke-width="2.5"{}/>"#,
                        px(x),
                        px(x + 26.0),
                        dash_attr(dash),
                        m = px(mid),
                    );
                    x + 32.0
                }
                Swatch::Mark(color, mark) => {
                    self.out.push_str(&mark.draw(x + 13.0, mid, 5.0, color));
                    x + 32.0
                }
                Swatch::Ramp(t0, t1) => {
                    let id = esc(&self.id);
                    let _ = write!(self.out, r#"<defs><linearGradient id="ramp-{id}">"#);
                    for k in 0..=4 {
                        let _ = write!(
                            self.out,
                            r#"<stop offset="{}" stop-color="{}"/>"#,
                            f64::from(k) / 4.0,
                            ramp(f64::from(k) / 4.0)
                        );
                    }
                    let _ = write!(
                        self.out,
                        r##"</linearGradient></defs><g class="colorbar" data-range="{t0} {t1}"><text x="{lx}" y="{y}" text-anchor="end" font-size="11">{a}</text><rect x="{bx}" y="{by}" width="120" height="9" fill="url(#ramp-{id})" stroke="#888"/><text x="{rx}" y="{y}" font-size="11">{b}</text></g>"##,
                        lx = px(x + 44.0),
                        y = px(y),
                        bx = px(x + 48.0),
                        by = px(mid - 4.5),
                        rx = px(x + 172.0),
                        a = esc(&format!("{} s", short(*t0))),
                        b = esc(&format!("{} s", short(*t1))),
                    );
                    x + RAMP_ENTRY
                }
            };
            let _ = write!(
                self.out,
                r#"<text class="legend-entry" x="{}" y="{}" font-size="11">{}</text>"#,
                px(text_x),
                px(y),
                esc(label)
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

    /// Finishes the document: its size (the legend's rows under [`HEIGHT`]) and its white
    /// background, then what was drawn.
    pub fn finish(self) -> String {
        let h = px(HEIGHT + self.legend_height);
        let mut doc = String::with_capacity(self.out.len() + 300);
        let _ = write!(
            doc,
            r#"<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}" font-family="sans-serif" font-size="12" data-title="{t}"><rect width="{w}" height="{h}" fill="white"/>"#,
            w = WIDTH,
            t = esc(&self.title),
        );
        doc.push_str(&self.out);
        doc.push_str("</svg>\n");
        doc
    }
}

/// ` stroke-dasharray="…"` of a dash, nothing for solid.
fn dash_attr(dash: &str) -> String {
    if dash.is_empty() {
        String::new()
    } else {
        format!(r#" stroke-dasharray="{dash}""#)
    }
}

/// A colour bar's legend swatch, px: its ends' labels (up to 44 px each: "1234.5 s" at
/// 11 px) either side of its 120 px ramp, and a gap.
const RAMP_ENTRY: f64 = 232.0;

/// A number in few characters: up to three decimals, trailing zeros dropped (`50`, `29.44`).
fn short(v: f64) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// The side margin of the legend, px.
const LEGEND_SIDE: f64 = 16.0;
/// The height of a legend row, px.
const LEGEND_ROW: f64 = 17.0;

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
            x_categories: Vec::new(),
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
