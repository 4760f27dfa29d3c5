//! Studies: the batch document (a list of scenarios, or a base scenario with a grid
//! `sweep` and Monte Carlo `draws`), read once and expanded child by child, the same way
//! for the service (`POST /v1/batches`) and for `quadsim batch`.
//!
//! A grid is the product of its swept paths in sorted order, the last varying fastest.
//! Draws compose with it: every grid cell gets the same `count` draws (common random
//! numbers, so cells differ only by their swept values), and child `k` is cell
//! `k / count`, draw `k % count`.
//!
//! Draw `i` of path `p` depends only on (`seed`, `i`, `p`): its uniform number is a hash
//! of the three (SplitMix64's finaliser over FNV-1a), never a stream position, so the
//! same batch gives the same draws on any machine, in any order, on any number of
//! workers. `latin_hypercube` (McKay, Beckman & Conover 1979) also uses the count: each
//! path's `count` equal strata of [0, 1) are hit once each, in an order given by a
//! permutation seeded by (`seed`, `p`), at a point within the stratum from (`seed`, `i`,
//! `p`). Every distribution is sampled by its inverse CDF, so both methods serve all of
//! them: `normal` by Acklam's rational approximation polished by one Halley step on
//! `erfc` (full double precision), truncated by mapping the uniform into
//! [Φ(low), Φ(high)].

use std::collections::BTreeMap;

use serde_json::{Map, Value, json};

use crate::hash::fnv1a64;
use crate::output::{LabelColumn, LabelKind};
use crate::scenario::{ScenarioFile, ScenarioProblems, file_from_value, json_pointer, validate};
use quadsim_core::ResourceLimits;

/// Largest batch by default: a 10⁵-draw study is one request. Submission holds every
/// child's row (its canonical scenario, about 1 KB) in memory until the insert commits.
pub const DEFAULT_MAX_BATCH_JOBS: usize = 100_000;

pub use crate::store::Keep;

mod check;
pub use check::{Expansion, Invalid, OnInvalid, Refusal, Verdict};

/// How draws are placed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Independent uniforms.
    Random,
    /// One draw per stratum of each path.
    LatinHypercube,
}

/// A distribution of one scalar.
#[derive(Clone, Debug, PartialEq)]
pub enum Distribution {
    /// Uniform on [low, high).
    Uniform {
        /// Lower end.
        low: f64,
        /// Upper end.
        high: f64,
    },
    /// Normal, optionally truncated to [low, high].
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        std: f64,
        /// Lower truncation.
        low: Option<f64>,
        /// Upper truncation.
        high: Option<f64>,
    },
    /// exp(N(mu, sigma²)): `mu` and `sigma` of the logarithm.
    Lognormal {
        /// Mean of ln x.
        mu: f64,
        /// Standard deviation of ln x (> 0).
        sigma: f64,
    },
    /// One of the values, equally likely.
    Choice(Vec<Value>),
}

impl Distribution {
    /// The value at uniform `u` ∈ (0, 1) (the inverse CDF).
    pub fn at(&self, u: f64) -> Value {
        match self {
            Distribution::Uniform { low, high } => json!(low + (high - low) * u),
            Distribution::Normal {
                mean,
                std,
                low,
                high,
            } => {
                let a = low.map_or(0.0, |l| normal_cdf((l - mean) / std));
                let b = high.map_or(1.0, |h| normal_cdf((h - mean) / std));
                let x = mean + std * normal_quantile(a + (b - a) * u);
                // Rounding at the truncation points must not leave the interval.
                json!(x.clamp(low.unwrap_or(f64::MIN), high.unwrap_or(f64::MAX)))
            }
            Distribution::Lognormal { mu, sigma } => json!((mu + sigma * normal_quantile(u)).exp()),
            Distribution::Choice(values) => {
                let i = ((u * values.len() as f64) as usize).min(values.len() - 1);
                values[i].clone()
            }
        }
    }
}

/// Φ(x), the standard normal CDF.
pub fn normal_cdf(x: f64) -> f64 {
    0.5 * libm::erfc(-x / std::f64::consts::SQRT_2)
}

/// Φ⁻¹(p) for p ∈ (0, 1): Acklam's approximation (relative error 1.15·10⁻⁹), then one
/// Halley step on erfc, which brings it to rounding level.
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const LOW: f64 = 0.024_25;
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    let x = if p < LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p <= 1.0 - LOW {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    } else {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    };
    let e = normal_cdf(x) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (x * x / 2.0).exp();
    x - u / (1.0 + x * u / 2.0)
}

/// SplitMix64's finaliser: a bijection of u64 that mixes every bit.
fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The uniform number of draw `i` of `path` under `seed`, in (0, 1): a function of the
/// three alone.
pub fn unit(seed: u64, i: u64, path: &str) -> f64 {
    let h = mix(mix(seed ^ fnv1a64(path.as_bytes())) ^ i);
    ((h >> 11) as f64 + 0.5) / (1u64 << 53) as f64
}

/// How a drawn value x stands to the base's own value b at its path (`"relative"`).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Relative {
    /// b × (1 + x): "±10 % of the mass" is a normal of std 0.1.
    Scale(f64),
    /// b + x: "within 0.5 m of the file's start" is a uniform on [−0.5, 0.5].
    Offset(f64),
}

/// One drawn scalar: a path (a vector's component has its index appended) and its law.
#[derive(Clone, Debug)]
struct Parameter {
    path: String,
    law: Distribution,
    /// Drawn about the base's value rather than in place of it.
    relative: Option<Relative>,
    /// Latin hypercube: the stratum of each draw.
    strata: Vec<u32>,
}

/// The `draws` section.
#[derive(Clone, Debug)]
pub struct Draws {
    /// Draws per grid cell.
    pub count: usize,
    /// The study's seed.
    pub seed: u64,
    /// How draws are placed.
    pub method: Method,
    parameters: Vec<Parameter>,
}

impl Draws {
    /// Draw `i`'s value of each parameter, by path.
    fn values(&self, i: usize) -> Vec<(&str, Value)> {
        self.parameters
            .iter()
            .map(|p| {
                let v = unit(self.seed, i as u64, &p.path);
                let u = match self.method {
                    Method::Random => v,
                    Method::LatinHypercube => (f64::from(p.strata[i]) + v) / self.count as f64,
                };
                let x = p.law.at(u);
                let value = match (p.relative, x.as_f64()) {
                    (Some(Relative::Scale(b)), Some(x)) => json!(b * (1.0 + x)),
                    (Some(Relative::Offset(b)), Some(x)) => json!(b + x),
                    _ => x,
                };
                (p.path.as_str(), value)
            })
            .collect()
    }
}

/// A problem with the batch document itself (not with a scenario in it).
#[derive(Clone, Debug, PartialEq)]
pub struct StudyProblem {
    /// JSON pointer into the document.
    pub pointer: String,
    /// What is wrong.
    pub detail: String,
}

fn problem(pointer: impl Into<String>, detail: impl Into<String>) -> StudyProblem {
    StudyProblem {
        pointer: pointer.into(),
        detail: detail.into(),
    }
}

/// A JSON pointer's escaping of one key.
fn escape(key: &str) -> String {
    key.replace('~', "~0").replace('/', "~1")
}

#[derive(Clone, Debug)]
enum Source {
    List(Vec<Value>),
    Design {
        base: Value,
        axes: Vec<(String, Vec<Value>)>,
        draws: Option<Draws>,
    },
}

/// A batch document, read and checked (but for its scenarios, which each child checks).
#[derive(Clone, Debug)]
pub struct Study {
    /// The given name.
    pub name: Option<String>,
    /// What each child keeps.
    pub keep: Keep,
    /// What becomes of an invalid draw.
    pub on_invalid: OnInvalid,
    source: Source,
    len: usize,
}

/// One child of a study: its scenario document, and the values that made it (swept and
/// drawn, by path, and `draw`, the draw's index), which label it and become columns of
/// the metrics table.
#[derive(Clone, Debug)]
pub struct Child {
    /// The scenario document.
    pub doc: Value,
    /// Values by path.
    pub label: Map<String, Value>,
}

/// The label of a listed child: its index in the list.
const INDEX_LABEL: &str = "index";
/// The label of a drawn child: its draw's index in its cell.
const DRAW_LABEL: &str = "draw";

/// The keys of a batch document.
pub const BATCH_KEYS: &[&str] = &[
    "name",
    "scenarios",
    "base",
    "sweep",
    "draws",
    "keep",
    "on_invalid",
];

impl Study {
    /// Reads a batch document; at most `cap` children. Scenario problems are not found
    /// here but by [`Study::scenario`], child by child.
    pub fn parse(body: &Value, cap: usize) -> Result<Study, StudyProblem> {
        let map = body
            .as_object()
            .ok_or_else(|| problem("", "the body must be a JSON object"))?;
        if let Some(k) = map.keys().find(|k| !BATCH_KEYS.contains(&k.as_str())) {
            return Err(problem(
                format!("/{}", escape(k)),
                format!("unknown field `{k}`, expected one of {BATCH_KEYS:?}"),
            ));
        }
        let name = match map.get("name") {
            None => None,
            Some(Value::String(n)) if n.chars().any(char::is_control) => {
                return Err(problem("/name", "must not contain control characters"));
            }
            Some(Value::String(n)) => Some(n.clone()),
            // Found by schemathesis: `"name": {}` was accepted and ignored.
            Some(_) => return Err(problem("/name", "must be a string")),
        };
        let keep = match map.get("keep") {
            None => Keep::Samples,
            Some(v) => v
                .as_str()
                .and_then(Keep::parse)
                .ok_or_else(|| problem("/keep", "must be \"samples\" or \"summary\""))?,
        };
        let (source, len) = match (
            map.get("scenarios"),
            map.get("base"),
            map.get("sweep"),
            map.get("draws"),
        ) {
            (Some(list), None, None, None) => {
                let list = list
                    .as_array()
                    .ok_or_else(|| problem("/scenarios", "must be an array"))?;
                if list.is_empty() || list.len() > cap {
                    return Err(problem(
                        "/scenarios",
                        format!("give 1 to {cap} scenarios, not {}", list.len()),
                    ));
                }
                (Source::List(list.clone()), list.len())
            }
            (None, Some(base), sweep, draws) if sweep.is_some() || draws.is_some() => {
                let axes = match sweep {
                    Some(s) => axes(s)?,
                    None => Vec::new(),
                };
                let cells = axes
                    .iter()
                    .fold(1usize, |n, (_, v)| n.saturating_mul(v.len()));
                let draws = draws.map(|d| read_draws(d, base, cap)).transpose()?;
                let total = cells.saturating_mul(draws.as_ref().map_or(1, |d| d.count));
                if total > cap {
                    return Err(problem(
                        if draws.is_some() {
                            "/draws/count"
                        } else {
                            "/sweep"
                        },
                        format!("the study has {total} jobs; at most {cap} are allowed"),
                    ));
                }
                let varied: Vec<&str> = axes
                    .iter()
                    .map(|(p, _)| p.as_str())
                    .chain(
                        draws
                            .iter()
                            .flat_map(|d| d.parameters.iter().map(|p| p.path.as_str())),
                    )
                    .collect();
                let source = Source::Design {
                    base: pin_model(&with_default_controller(base, &varied), varied.into_iter()),
                    axes,
                    draws,
                };
                (source, total)
            }
            _ => {
                return Err(problem(
                    "",
                    "give either `scenarios`, or `base` with `sweep`, `draws` or both",
                ));
            }
        };
        let on_invalid = match map.get("on_invalid") {
            None => OnInvalid::default(),
            Some(v) => v.as_str().and_then(OnInvalid::parse).ok_or_else(|| {
                problem(
                    "/on_invalid",
                    format!("must be one of {:?}", OnInvalid::NAMES),
                )
            })?,
        };
        let drawn = matches!(source, Source::Design { draws: Some(_), .. });
        // `refuse` is what happens to any invalid child without draws: saying so is fine.
        if (on_invalid != OnInvalid::Refuse && !drawn)
            || matches!(source, Source::List(_)) && map.contains_key("on_invalid")
        {
            return Err(problem(
                "/on_invalid",
                "applies to draws only: a listed or swept scenario that is invalid refuses the batch",
            ));
        }
        let study = Study {
            name,
            keep,
            on_invalid,
            source,
            len,
        };
        // Every child sets the same paths: the first finds a path that cannot be set.
        study.child(0)?;
        Ok(study)
    }

    /// Children.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if there are no children (never, once parsed).
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True when children are random draws: an invalid child then fails alone, where a
    /// listed or swept scenario that is invalid refuses the whole batch.
    pub fn has_draws(&self) -> bool {
        matches!(&self.source, Source::Design { draws: Some(_), .. })
    }

    /// The swept paths, in grid order (a cell of the aggregates is one value of each).
    pub fn grid_paths(&self) -> Vec<String> {
        match &self.source {
            Source::Design { axes, .. } => axes.iter().map(|(p, _)| p.clone()).collect(),
            Source::List(_) => Vec::new(),
        }
    }

    /// The drawn paths (vector components with their index).
    pub fn drawn_paths(&self) -> Vec<String> {
        match &self.source {
            Source::Design { draws: Some(d), .. } => {
                d.parameters.iter().map(|p| p.path.clone()).collect()
            }
            _ => Vec::new(),
        }
    }

    /// The label columns of the study's metrics table, known before any child runs:
    /// `index` for a list; the swept paths, the drawn paths and `draw` for a design. A
    /// column is numeric when every value it can take is a number.
    pub fn label_columns(&self) -> Vec<LabelColumn> {
        let column = |path: &str, kind: LabelKind| LabelColumn {
            path: path.to_string(),
            kind,
        };
        match &self.source {
            Source::List(_) => Study::list_label_columns(),
            Source::Design { axes, draws, .. } => {
                let mut out: Vec<LabelColumn> = axes
                    .iter()
                    .map(|(path, values)| column(path, LabelKind::of(values)))
                    .collect();
                if let Some(d) = draws {
                    out.extend(d.parameters.iter().map(|p| {
                        let kind = match &p.law {
                            Distribution::Choice(values) => LabelKind::of(values),
                            _ => LabelKind::Number,
                        };
                        column(&p.path, kind)
                    }));
                    out.push(column(DRAW_LABEL, LabelKind::Integer));
                }
                out
            }
        }
    }

    /// The label columns of a list of scenarios (whose parent keeps no document to
    /// rebuild the study from): the child's index.
    pub fn list_label_columns() -> Vec<LabelColumn> {
        vec![LabelColumn {
            path: INDEX_LABEL.to_string(),
            kind: LabelKind::Integer,
        }]
    }

    /// The document's pointer to the scenario of child `k`.
    pub fn pointer(&self, k: usize) -> String {
        match &self.source {
            Source::List(_) => format!("/scenarios/{k}"),
            Source::Design { .. } => "/base".to_string(),
        }
    }

    /// Grid cell `c` (< [`Study::cells`]): the base with the cell's swept values, no draw
    /// applied; a listed scenario for a list.
    pub fn cell(&self, c: usize) -> Result<Child, StudyProblem> {
        match &self.source {
            Source::List(list) => Ok(Child {
                doc: list[c].clone(),
                label: Map::from_iter([(INDEX_LABEL.to_string(), json!(c))]),
            }),
            Source::Design { base, axes, .. } => {
                let mut rest = c;
                let mut doc = base.clone();
                let mut label = Map::new();
                for (path, values) in axes.iter().rev() {
                    let v = values[rest % values.len()].clone();
                    rest /= values.len();
                    set_path(&mut doc, path, carry_model(base, path, &v)).map_err(|e| {
                        problem(format!("/sweep/{}", escape(path)), format!("{path}: {e}"))
                    })?;
                    label.insert(path.clone(), v);
                }
                Ok(Child { doc, label })
            }
        }
    }

    /// Child `k` (< `len`): cell `k / count` with draw `k % count`.
    pub fn child(&self, k: usize) -> Result<Child, StudyProblem> {
        let Source::Design { draws: Some(d), .. } = &self.source else {
            return self.cell(k);
        };
        let mut child = self.cell(k / d.count)?;
        let draw = k % d.count;
        for (path, v) in d.values(draw) {
            set_path(&mut child.doc, path, v.clone()).map_err(|e| {
                problem(
                    format!("/draws/parameters/{}", escape(path)),
                    format!("{path}: {e}"),
                )
            })?;
            child.label.insert(path.to_string(), v);
        }
        child.label.insert(DRAW_LABEL.to_string(), json!(draw));
        Ok(child)
    }

    /// The scenario of a child, checked as a submitted job's is.
    pub fn scenario(
        child: &Child,
        limits: &ResourceLimits,
    ) -> Result<ScenarioFile, ScenarioProblems> {
        let (file, _) = validate(&child.doc, limits)?;
        Ok(file)
    }

    /// Whether the children's scenarios are rebuilt from the parent (a base with a grid or
    /// draws, kept once in the parent's `document`) rather than stored per child (a list).
    pub fn rebuilds_children(&self) -> bool {
        matches!(self.source, Source::Design { .. })
    }

    /// The study a batch's parent stores, read back from its spec (see [`Study::spec`]).
    pub fn from_parent_spec(parent_spec: &str) -> Result<Study, String> {
        let spec: Value = serde_json::from_str(parent_spec).map_err(|e| e.to_string())?;
        let document = spec
            .get("document")
            .ok_or("the batch keeps no document of its study")?;
        // The cap was enforced when the batch was accepted.
        Study::parse(document, usize::MAX).map_err(|p| format!("{}: {}", p.pointer, p.detail))
    }

    /// Child `k`'s canonical scenario JSON: the text its row would hold, byte for byte
    /// (the same expansion and canonical form as at submission).
    pub fn child_spec(&self, k: usize, limits: &ResourceLimits) -> Result<String, String> {
        let child = self
            .child(k)
            .map_err(|p| format!("{}: {}", p.pointer, p.detail))?;
        let file = Study::scenario(&child, limits).map_err(|p| p.to_string())?;
        Ok(file.canonical_json())
    }

    /// A stored run's scenario JSON: its own, or, for a child of a designed study (which
    /// keeps none), rebuilt at `position` from its parent's study (`study`: the parent's
    /// spec read back; `None` when the run has no such parent).
    pub fn stored_spec<'a>(
        own: &'a str,
        position: i64,
        study: Option<&Result<Study, String>>,
        limits: &ResourceLimits,
    ) -> Result<std::borrow::Cow<'a, str>, String> {
        if !own.is_empty() {
            return Ok(std::borrow::Cow::Borrowed(own));
        }
        match study {
            Some(Ok(study)) => {
                let k = usize::try_from(position).map_err(|e| e.to_string())?;
                study.child_spec(k, limits).map(std::borrow::Cow::Owned)
            }
            Some(Err(e)) => Err(e.clone()),
            None => Err("the run keeps no scenario and its batch is gone".to_string()),
        }
    }

    /// What the parent job stores of the study: enough to group, label and re-read it,
    /// and for a designed study its `document` (the request), from which each child's
    /// scenario is rebuilt: the base is stored once, not once per child (a 10⁵-draw
    /// study's children would otherwise hold 10⁵ copies of it, half their size).
    pub fn spec(&self, name: &str, request_hash: String, document: &Value) -> Value {
        let (sweep, draws) = match &self.source {
            Source::Design { axes, draws, .. } => (
                Some(Value::Object(
                    axes.iter()
                        .map(|(p, v)| (p.clone(), Value::Array(v.clone())))
                        .collect(),
                )),
                draws.as_ref().map(|d| {
                    json!({
                        "count": d.count,
                        "seed": d.seed,
                        "method": match d.method { Method::Random => "random", Method::LatinHypercube => "latin_hypercube" },
                        "paths": d.parameters.iter().map(|p| p.path.clone()).collect::<Vec<_>>(),
                    })
                }),
            ),
            Source::List(_) => (None, None),
        };
        let mut spec = json!({ "name": name, "jobs": self.len, "sweep": sweep, "draws": draws, "keep": self.keep.as_str(), "request_hash": request_hash });
        if self.rebuilds_children() {
            spec["document"] = document.clone();
        }
        spec
    }
}

fn axes(sweep: &Value) -> Result<Vec<(String, Vec<Value>)>, StudyProblem> {
    let sweep = sweep
        .as_object()
        .ok_or_else(|| problem("/sweep", "must be an object of path → list of values"))?;
    if sweep.is_empty() {
        return Err(problem("/sweep", "give at least one path"));
    }
    // serde_json's map is sorted by key: the grid order is the paths' sorted order.
    sweep
        .iter()
        .map(|(path, values)| {
            let values = values.as_array().filter(|v| !v.is_empty()).ok_or_else(|| {
                problem(
                    format!("/sweep/{}", escape(path)),
                    "must be a non-empty array of values",
                )
            })?;
            Ok((path.clone(), values.clone()))
        })
        .collect()
}

fn number(obj: &Map<String, Value>, key: &str, at: &str) -> Result<Option<f64>, StudyProblem> {
    match obj.get(key) {
        None => Ok(None),
        Some(v) => v
            .as_f64()
            .filter(|x| x.is_finite())
            .map(Some)
            .ok_or_else(|| problem(format!("{at}/{key}"), "must be a finite number")),
    }
}

fn required(obj: &Map<String, Value>, key: &str, at: &str) -> Result<f64, StudyProblem> {
    number(obj, key, at)?
        .ok_or_else(|| problem(format!("{at}/{key}"), format!("missing field `{key}`")))
}

fn only(obj: &Map<String, Value>, keys: &[&str], at: &str) -> Result<(), StudyProblem> {
    match obj.keys().find(|k| !keys.contains(&k.as_str())) {
        Some(k) => Err(problem(
            format!("{at}/{}", escape(k)),
            format!("unknown field `{k}`, expected one of {keys:?}"),
        )),
        None => Ok(()),
    }
}

/// The distribution at pointer `at`.
fn distribution(v: &Value, at: &str) -> Result<Distribution, StudyProblem> {
    let obj = v.as_object().ok_or_else(|| {
        problem(
            at,
            "must be a distribution: {\"type\": \"uniform\" | \"normal\" | \"lognormal\" | \"choice\", ...}",
        )
    })?;
    let kind = obj.get("type").and_then(Value::as_str).ok_or_else(|| {
        problem(
            format!("{at}/type"),
            "missing `type`: uniform, normal, lognormal or choice",
        )
    })?;
    let positive = |key: &str| -> Result<f64, StudyProblem> {
        let x = required(obj, key, at)?;
        if x > 0.0 {
            Ok(x)
        } else {
            Err(problem(format!("{at}/{key}"), "must be > 0"))
        }
    };
    match kind {
        "uniform" => {
            only(obj, &["type", "low", "high"], at)?;
            let (low, high) = (required(obj, "low", at)?, required(obj, "high", at)?);
            if low >= high || !(high - low).is_finite() {
                return Err(problem(format!("{at}/high"), "must be > low"));
            }
            Ok(Distribution::Uniform { low, high })
        }
        "normal" => {
            only(obj, &["type", "mean", "std", "low", "high"], at)?;
            let mean = required(obj, "mean", at)?;
            let std = positive("std")?;
            let (low, high) = (number(obj, "low", at)?, number(obj, "high", at)?);
            if let (Some(l), Some(h)) = (low, high)
                && l >= h
            {
                return Err(problem(format!("{at}/high"), "must be > low"));
            }
            // A window of less than 10⁻¹² probability: the inverse CDF has nothing left
            // to resolve there.
            let a = low.map_or(0.0, |l| normal_cdf((l - mean) / std));
            let b = high.map_or(1.0, |h| normal_cdf((h - mean) / std));
            if b - a < 1e-12 {
                return Err(problem(
                    at,
                    "the truncation window holds (almost) none of the distribution",
                ));
            }
            Ok(Distribution::Normal {
                mean,
                std,
                low,
                high,
            })
        }
        "lognormal" => {
            only(obj, &["type", "mu", "sigma"], at)?;
            Ok(Distribution::Lognormal {
                mu: required(obj, "mu", at)?,
                sigma: positive("sigma")?,
            })
        }
        "choice" => {
            only(obj, &["type", "values"], at)?;
            let values = obj
                .get("values")
                .and_then(Value::as_array)
                .filter(|v| !v.is_empty())
                .ok_or_else(|| problem(format!("{at}/values"), "must be a non-empty array"))?;
            Ok(Distribution::Choice(values.clone()))
        }
        other => Err(problem(
            format!("{at}/type"),
            format!(
                "unknown distribution `{other}`; expected uniform, normal, lognormal or choice"
            ),
        )),
    }
}

/// The base scenario as a draw reads it: its own values, else its canonical form's
/// (where every default is written out), so a draw may name a default the file leaves out.
struct BaseView<'a> {
    base: &'a Value,
    /// `None` when the base is not a valid scenario file (its cells then refuse the study
    /// with its own problems).
    canonical: Option<Value>,
}

impl<'a> BaseView<'a> {
    fn new(base: &'a Value) -> BaseView<'a> {
        BaseView {
            base,
            canonical: canonical_of(base),
        }
    }

    /// The value at the dotted `path` (`vehicle.mass_kg`, `initial.position_m.0`).
    fn get(&self, path: &str) -> Option<&Value> {
        let pointer = pointer_of_components(&json_pointer(path));
        self.base
            .pointer(&pointer)
            .or_else(|| self.canonical.as_ref()?.pointer(&pointer))
    }

    /// The length of the numeric vector at `path`, if it is one.
    fn vector_len(&self, path: &str) -> Option<usize> {
        self.get(path)?
            .as_array()
            .filter(|a| a.iter().all(Value::is_number))
            .map(Vec::len)
    }

    /// That a draw of `law` may set `path`: a number there (any value for a choice),
    /// else the problem, with the nearest paths that would do.
    fn check_drawn(&self, path: &str, law: &Distribution, at: &str) -> Result<(), StudyProblem> {
        let Some(canonical) = &self.canonical else {
            return Ok(());
        };
        let choice = matches!(law, Distribution::Choice(_));
        match self.get(path) {
            Some(v) if choice || v.is_number() => Ok(()),
            found => {
                let what = if found.is_some() {
                    "holds no number"
                } else {
                    "is not a field of the base scenario"
                };
                let hint = check::nearest(path, &check::leaf_paths(canonical, !choice));
                Err(problem(at, format!("`{path}` {what}{hint}")))
            }
        }
    }
}

/// A distribution without its `relative` key, and that key (`"scale"` or `"offset"`).
fn relative_law(v: &Value, at: &str) -> Result<(Value, Option<&'static str>), StudyProblem> {
    let Some(obj) = v.as_object() else {
        return Ok((v.clone(), None));
    };
    let mut law = obj.clone();
    let relative = match law.remove("relative") {
        None => None,
        Some(Value::String(r)) if r == "scale" => Some("scale"),
        Some(Value::String(r)) if r == "offset" => Some("offset"),
        Some(_) => {
            return Err(problem(
                format!("{at}/relative"),
                "must be \"scale\" (value × (1 + x)) or \"offset\" (value + x)",
            ));
        }
    };
    Ok((Value::Object(law), relative))
}

/// A pointer with a vector's component (`/initial/position_m.0`, as a drawn path names
/// it) as an index (`/initial/position_m/0`).
fn pointer_of_components(pointer: &str) -> String {
    match pointer.rsplit_once('.') {
        Some((head, i)) if !i.is_empty() && i.bytes().all(|b| b.is_ascii_digit()) => {
            format!("{head}/{i}")
        }
        _ => pointer.to_string(),
    }
}

/// The model values that follow each plant path a study may vary: drawing or sweeping
/// the plant's mass moves the truth, and the controller keeps the base's mass as its
/// model (`controller.model.mass_kg`), so the study measures robustness, not a
/// controller that is told every drawn value.
const MODEL_OF_PLANT: &[(&str, &[&str])] = &[
    ("vehicle.mass_kg", &["mass_kg"]),
    ("vehicle.inertia_kg_m2", &["inertia_kg_m2"]),
    ("vehicle.gravity_m_s2", &["gravity_m_s2"]),
    (
        "vehicle.rotors.thrust_coefficient_n_s2",
        &["thrust_coefficient_n_s2"],
    ),
    (
        "vehicle.rotors.moment_coefficient_nm_s2",
        &["moment_coefficient_nm_s2"],
    ),
    ("vehicle.rotors.layout", &["layout"]),
];

/// The canonical form of a base scenario (every default written out), or `None` when it
/// is not a valid scenario file.
fn canonical_of(base: &Value) -> Option<Value> {
    let file = file_from_value(base.clone()).ok()?;
    serde_json::from_str(&file.canonical_json()).ok()
}

/// The base with its default controller written out (the hierarchical controller with the
/// report's gains, as its canonical form has it) when it states none and a varied path
/// goes inside the controller: `controller.kp` then sweeps the default controller's gain,
/// where laid over a base without the section it made a controller without its `type`.
/// The base unchanged otherwise, and when it is not a valid scenario.
fn with_default_controller(base: &Value, varied: &[&str]) -> Value {
    let inside = |p: &&str| {
        p.strip_prefix("controller")
            .is_some_and(|r| r.starts_with(['.', '[']))
    };
    if base.get("controller").is_some() || !varied.iter().any(inside) {
        return base.clone();
    }
    let canonical = canonical_of(base);
    let mut with = base.clone();
    if let (Some(c), Some(map)) = (
        canonical.and_then(|c| c.get("controller").cloned()),
        with.as_object_mut(),
    ) {
        map.insert("controller".into(), c);
    }
    with
}

/// The base with `controller.model` pinned to the base's own plant for every model value
/// whose plant path the study varies (a path at or under one of [`MODEL_OF_PLANT`], a
/// whole `vehicle` or `vehicle.rotors` that holds it, or `vehicle.preset`); values the base's
/// model already states stay. The base unchanged when the study varies no such path, or
/// when it is not a valid scenario (its children then fail with its problems).
fn pin_model<'a>(base: &Value, varied: impl Iterator<Item = &'a str>) -> Value {
    let under = |path: &str, prefix: &str| {
        path == prefix
            || path
                .strip_prefix(prefix)
                .is_some_and(|rest| rest.starts_with(['.', '[']))
    };
    let mut fields: Vec<(&str, &str)> = Vec::new();
    for path in varied {
        for (plant, model) in MODEL_OF_PLANT {
            if under(path, plant) || under(plant, path) || path == "vehicle.preset" {
                for m in *model {
                    if !fields.iter().any(|(f, _)| f == m) {
                        fields.push((m, plant));
                    }
                }
            }
        }
    }
    if fields.is_empty() {
        return base.clone();
    }
    let Some(canonical) = canonical_of(base) else {
        return base.clone();
    };
    let mut pinned = base.clone();
    if pinned.get("controller").is_none() {
        pinned["controller"] = canonical["controller"].clone();
    }
    for (model, plant) in fields {
        let given = pinned
            .pointer(&format!("/controller/model/{model}"))
            .is_some();
        if let Some(v) = canonical.pointer(&json_pointer(plant))
            && !given
        {
            // The controller's section exists (a base without one took the canonical's).
            let _ = set_path(&mut pinned, &format!("controller.model.{model}"), v.clone());
        }
    }
    pinned
}

/// A swept value for `path`: a whole controller that states no model of its own keeps the
/// base's (`controller.model`, pinned by [`pin_model`] when the study varies the plant),
/// so a study over controllers compares controllers that all believe the nominal vehicle
/// rather than ones told each drawn value.
fn carry_model(base: &Value, path: &str, value: &Value) -> Value {
    let mut v = value.clone();
    if path == "controller"
        && let (Some(obj), Some(model)) = (v.as_object_mut(), base.pointer("/controller/model"))
        && !obj.contains_key("model")
    {
        obj.insert("model".into(), model.clone());
    }
    v
}

/// Largest draw count per study is the batch cap; a stratum index is a u32.
fn read_draws(v: &Value, base: &Value, cap: usize) -> Result<Draws, StudyProblem> {
    let at = "/draws";
    let obj = v
        .as_object()
        .ok_or_else(|| problem(at, "must be an object: {count, seed, method, parameters}"))?;
    only(obj, &["count", "seed", "method", "parameters"], at)?;
    let count = obj
        .get("count")
        .and_then(Value::as_u64)
        .filter(|n| (1..=cap as u64).contains(n))
        .ok_or_else(|| {
            problem(
                "/draws/count",
                format!("must be an integer from 1 to {cap}"),
            )
        })? as usize;
    let seed = match obj.get("seed") {
        None => 0,
        Some(s) => s
            .as_u64()
            .ok_or_else(|| problem("/draws/seed", "must be an integer ≥ 0"))?,
    };
    let method = match obj.get("method").map(|m| m.as_str()) {
        None | Some(Some("random")) => Method::Random,
        Some(Some("latin_hypercube")) => Method::LatinHypercube,
        _ => {
            return Err(problem(
                "/draws/method",
                "must be \"random\" or \"latin_hypercube\"",
            ));
        }
    };
    let given = obj
        .get("parameters")
        .and_then(Value::as_object)
        .filter(|p| !p.is_empty())
        .ok_or_else(|| {
            problem(
                "/draws/parameters",
                "must be a non-empty object of path → distribution",
            )
        })?;
    let view = BaseView::new(base);
    let mut parameters = Vec::new();
    for (path, law) in given {
        let at = format!("/draws/parameters/{}", escape(path));
        let (law, relative) = relative_law(law, &at)?;
        let law = distribution(&law, &at)?;
        if relative.is_some() && matches!(law, Distribution::Choice(_)) {
            return Err(problem(
                format!("{at}/relative"),
                "a choice is drawn in place of the value, not about it: leave `relative` out",
            ));
        }
        // A vector (a position, a force, a per-axis gain) is drawn component by
        // component, each under its own path.
        let paths: Vec<String> = match view.vector_len(path) {
            Some(n) => (0..n).map(|i| format!("{path}.{i}")).collect(),
            None => vec![path.clone()],
        };
        for p in paths {
            view.check_drawn(&p, &law, &at)?;
            let relative = match relative {
                None => None,
                Some(kind) => {
                    let b = view.get(&p).and_then(Value::as_f64).ok_or_else(|| {
                        problem(
                            format!("{at}/relative"),
                            format!("the base scenario has no number at `{p}` to draw about"),
                        )
                    })?;
                    Some(if kind == "scale" {
                        Relative::Scale(b)
                    } else {
                        Relative::Offset(b)
                    })
                }
            };
            parameters.push((p, law.clone(), relative));
        }
    }
    let mut seen = BTreeMap::new();
    for (p, _, _) in &parameters {
        if seen.insert(p.clone(), ()).is_some() {
            return Err(problem(
                "/draws/parameters",
                format!("`{p}` is drawn twice (a vector and one of its components)"),
            ));
        }
    }
    let parameters = parameters
        .into_iter()
        .map(|(path, law, relative)| {
            let strata = match method {
                Method::Random => Vec::new(),
                Method::LatinHypercube => permutation(count, seed, &path),
            };
            Parameter {
                path,
                law,
                relative,
                strata,
            }
        })
        .collect();
    Ok(Draws {
        count,
        seed,
        method,
        parameters,
    })
}

/// A permutation of 0..n seeded by (seed, path): Fisher–Yates over SplitMix64.
fn permutation(n: usize, seed: u64, path: &str) -> Vec<u32> {
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut rng =
        quadsim_core::rng::SplitMix64::new(mix(seed ^ fnv1a64(path.as_bytes())) ^ 0x4c48_5300);
    for i in (1..n).rev() {
        // Multiply-shift: uniform enough for a permutation of at most 10⁵ items.
        let j = ((rng.next_u64() >> 32) * (i as u64 + 1)) >> 32;
        order.swap(i, j as usize);
    }
    order
}

/// Sets `value` at the dotted `path` (`controller.kv`, `obstacles[0].radius_m`,
/// `initial.position_m.0`) of `doc`, creating objects for missing keys.
pub fn set_path(doc: &mut Value, path: &str, value: Value) -> Result<(), String> {
    let pointer = json_pointer(path);
    if pointer.is_empty() {
        return Err("the path is empty".into());
    }
    let mut cur = doc;
    let parts: Vec<&str> = pointer[1..].split('/').collect();
    for (i, raw) in parts.iter().enumerate() {
        let key = raw.replace("~1", "/").replace("~0", "~");
        let last = i + 1 == parts.len();
        cur = match cur {
            Value::Object(m) => {
                if last {
                    m.insert(key, value);
                    return Ok(());
                }
                // An index into a list the base does not have: say so, rather than make
                // an object of it (which the scenario would refuse as the wrong type).
                if !m.contains_key(&key) && parts[i + 1].parse::<usize>().is_ok() {
                    return Err(format!(
                        "the base scenario has no `{}` list: give it the items the path sweeps into",
                        dotted(&parts[..=i])
                    ));
                }
                m.entry(key).or_insert_with(|| json!({}))
            }
            Value::Array(a) => {
                let idx: usize = key
                    .parse()
                    .map_err(|_| format!("`{key}` is not an array index"))?;
                let len = a.len();
                let slot = a.get_mut(idx).ok_or_else(|| {
                    format!(
                        "the base scenario's `{}` has {len} item{}: there is no item {idx}",
                        dotted(&parts[..i]),
                        if len == 1 { "" } else { "s" }
                    )
                })?;
                if last {
                    *slot = value;
                    return Ok(());
                }
                slot
            }
            _ => {
                return Err(format!(
                    "`{key}` is inside a value that is neither an object nor an array"
                ));
            }
        };
    }
    Ok(())
}

/// Pointer segments as the dotted path a study names (`obstacles[0].radius_m`).
fn dotted(parts: &[&str]) -> String {
    let mut out = String::new();
    for p in parts {
        if p.parse::<usize>().is_ok() {
            out.push_str(&format!("[{p}]"));
        } else {
            if !out.is_empty() {
                out.push('.');
            }
            out.push_str(p);
        }
    }
    out
}

#[cfg(test)]
mod tests;
