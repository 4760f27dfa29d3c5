//! A study checked before anything is queued: every grid cell as a scenario of its own,
//! every child under the study's `on_invalid`, and the answer of a dry run. The service
//! (`POST /v1/batches`, with or without `?dry_run=true`) and `quadsim batch` expand a study
//! through [`Study::expand`] alone, so both refuse, fail or skip the same children.
//!
//! Every child is checked at submission, not a sample of them: while each child becomes
//! a row when it is queued, the expansion visits every child anyway, and checking it there
//! costs about 10 µs a child (the rows cost more), so the first invalid draw's index is
//! exact rather than likely.

use serde_json::{Map, Value};

use super::{Source, Study, StudyProblem, problem};
use crate::scenario::{ScenarioFile, ScenarioProblems};
use quadsim_core::ResourceLimits;

/// What becomes of a drawn child whose scenario is invalid (a draw of a normal mass that
/// came out negative). A listed or swept scenario that is invalid always refuses the batch:
/// it is the document's mistake, not chance's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum OnInvalid {
    /// The batch is refused (422) with the first invalid draw's index and problems.
    #[default]
    Refuse,
    /// The draw becomes a failed job with its problems (counted against the success rate).
    Fail,
    /// The draw is left out: no job, counted as `skipped` (rejection sampling: the study
    /// then draws from the law truncated to valid scenarios).
    Skip,
}

impl OnInvalid {
    /// The wire names, in the order of the variants.
    pub const NAMES: [&'static str; 3] = ["refuse", "fail", "skip"];

    /// The policy of a wire name.
    pub fn parse(s: &str) -> Option<OnInvalid> {
        match s {
            "refuse" => Some(OnInvalid::Refuse),
            "fail" => Some(OnInvalid::Fail),
            "skip" => Some(OnInvalid::Skip),
            _ => None,
        }
    }
}

/// A checked child that is queued: to run, or failed at once with its problems.
#[derive(Debug)]
pub enum Verdict {
    /// A valid scenario (boxed: a file is a kilobyte and a half, a problem list a few words).
    Run(Box<ScenarioFile>),
    /// An invalid draw under `on_invalid: "fail"`.
    Fail(ScenarioProblems),
}

/// The first invalid draw of a study that ran or skipped its invalid draws.
#[derive(Clone, Debug)]
pub struct Invalid {
    /// The child's index in the study.
    pub index: usize,
    /// Its swept and drawn values.
    pub label: Map<String, Value>,
    /// Why it is invalid.
    pub problems: ScenarioProblems,
}

/// What an expansion queued.
#[derive(Clone, Debug, Default)]
pub struct Expansion {
    /// Children queued (valid ones and failed draws).
    pub jobs: usize,
    /// Of those, invalid draws queued as failed.
    pub failed: usize,
    /// Invalid draws left out.
    pub skipped: usize,
    /// The first invalid draw, if any.
    pub first_invalid: Option<Invalid>,
}

/// Why a study is refused as a whole.
#[derive(Clone, Debug)]
pub enum Refusal {
    /// The document itself (a path that cannot be set).
    Document(StudyProblem),
    /// A scenario of it: problems under `pointer` (`/base`, `/scenarios/3`), with what
    /// made it (`with {"controller.kp": -1}`, `draw 17 …`) in `context` (empty for the
    /// base alone).
    Scenario {
        /// Where the scenario is in the document.
        pointer: String,
        /// Which cell or draw.
        context: String,
        /// Its problems.
        problems: ScenarioProblems,
    },
}

impl From<StudyProblem> for Refusal {
    fn from(p: StudyProblem) -> Refusal {
        Refusal::Document(p)
    }
}

impl Study {
    /// Expands the study child by child in index order, checking each: `each` gets every
    /// queued child (with its index) as it is made, so a caller keeps only what it needs
    /// of it. With draws every grid cell is first checked without them (a cell that is
    /// invalid whatever is drawn is the document's mistake and refuses the batch); then
    /// an invalid draw refuses, fails or is skipped as `on_invalid` says. A study whose
    /// every draw is skipped is refused: it would have no job.
    pub fn expand(
        &self,
        limits: &ResourceLimits,
        mut each: impl FnMut(usize, super::Child, Verdict),
    ) -> Result<Expansion, Refusal> {
        let drawn = self.has_draws();
        if drawn {
            for c in 0..self.cells() {
                let cell = self.cell(c)?;
                if let Err(problems) = Study::scenario(&cell, limits) {
                    return Err(Refusal::Scenario {
                        pointer: "/base".into(),
                        context: self.cell_context(&cell.label),
                        problems,
                    });
                }
            }
        }
        let mut out = Expansion::default();
        for k in 0..self.len() {
            let child = self.child(k)?;
            match Study::scenario(&child, limits) {
                Ok(file) => {
                    out.jobs += 1;
                    each(k, child, Verdict::Run(Box::new(file)));
                }
                Err(problems) if !drawn => {
                    return Err(Refusal::Scenario {
                        pointer: self.pointer(k),
                        context: self.cell_context(&child.label),
                        problems,
                    });
                }
                Err(problems) => {
                    let label = Value::Object(child.label.clone());
                    match self.on_invalid {
                        OnInvalid::Refuse => {
                            return Err(Refusal::Scenario {
                                pointer: "/base".into(),
                                context: format!(
                                    "child {k} ({label}) is invalid; `\"on_invalid\": \"fail\"` queues such draws as failed jobs, `\"skip\"` leaves them out"
                                ),
                                problems,
                            });
                        }
                        OnInvalid::Fail => {
                            out.jobs += 1;
                            out.failed += 1;
                            out.first_invalid.get_or_insert_with(|| Invalid {
                                index: k,
                                label: child.label.clone(),
                                problems: problems.clone(),
                            });
                            each(k, child, Verdict::Fail(problems));
                        }
                        OnInvalid::Skip => {
                            out.skipped += 1;
                            out.first_invalid.get_or_insert(Invalid {
                                index: k,
                                label: child.label,
                                problems,
                            });
                        }
                    }
                }
            }
        }
        if out.jobs == 0 {
            let first = out.first_invalid.take();
            return Err(match first {
                Some(f) => Refusal::Scenario {
                    pointer: "/base".into(),
                    context: format!(
                        "every draw is invalid and skipped, so the study has no job; the first, child {} ({}), is",
                        f.index,
                        Value::Object(f.label)
                    ),
                    problems: f.problems,
                },
                None => Refusal::Document(problem("", "the study has no job")),
            });
        }
        Ok(out)
    }

    /// Grid cells (1 without a sweep).
    pub fn cells(&self) -> usize {
        match &self.source {
            Source::Design { axes, .. } => axes.iter().map(|(_, v)| v.len()).product(),
            Source::List(list) => list.len(),
        }
    }

    /// What names a cell in a refusal: its swept values, or nothing for the base alone.
    fn cell_context(&self, label: &Map<String, Value>) -> String {
        let swept: Map<String, Value> = self
            .grid_paths()
            .into_iter()
            .filter_map(|p| label.get(&p).map(|v| (p, v.clone())))
            .collect();
        if swept.is_empty() {
            String::new()
        } else {
            format!("with {}", Value::Object(swept))
        }
    }
}

/// The dotted paths of `doc`'s leaves that a draw may name, for a "nearest" hint: every
/// leaf (numbers only when `numbers`), and a numeric vector both whole and by component.
pub(super) fn leaf_paths(doc: &Value, numbers: bool) -> Vec<String> {
    fn walk(v: &Value, at: &str, numbers: bool, out: &mut Vec<String>) {
        match v {
            Value::Object(m) => {
                for (k, v) in m {
                    let next = if at.is_empty() {
                        k.clone()
                    } else {
                        format!("{at}.{k}")
                    };
                    walk(v, &next, numbers, out);
                }
            }
            Value::Array(a) if !a.is_empty() && a.iter().all(Value::is_number) => {
                out.push(at.to_string());
                out.extend((0..a.len()).map(|i| format!("{at}.{i}")));
            }
            Value::Array(a) => {
                for (i, v) in a.iter().enumerate() {
                    walk(v, &format!("{at}[{i}]"), numbers, out);
                }
            }
            Value::Number(_) => out.push(at.to_string()),
            _ if !numbers => out.push(at.to_string()),
            _ => {}
        }
    }
    let mut out = Vec::new();
    walk(doc, "", numbers, &mut out);
    out
}

/// Up to three of `candidates` nearest to `path` by edit distance, as "; nearest: `a`,
/// `b`" (empty when there are none).
pub(super) fn nearest(path: &str, candidates: &[String]) -> String {
    let mut scored: Vec<(usize, &String)> = candidates
        .iter()
        .map(|c| (edit_distance(path, c), c))
        .collect();
    scored.sort();
    let names: Vec<String> = scored
        .iter()
        .take(3)
        .map(|(_, c)| format!("`{c}`"))
        .collect();
    if names.is_empty() {
        String::new()
    } else {
        format!("; nearest: {}", names.join(", "))
    }
}

/// Levenshtein's distance between two strings, by characters (one row of the table).
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, cb) in b.iter().enumerate() {
            let above = row[j + 1];
            row[j + 1] = (above + 1)
                .min(row[j] + 1)
                .min(diagonal + usize::from(ca != *cb));
            diagonal = above;
        }
    }
    row[b.len()]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edit_distance_counts_insertions_deletions_and_substitutions() {
        assert_eq!(edit_distance("vehicle.mas_kg", "vehicle.mass_kg"), 1);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("abc", "abc"), 0);
    }

    #[test]
    fn leaf_paths_name_vectors_whole_and_by_component() {
        let doc = serde_json::json!({"a": {"b": 1.0, "v": [1, 2]}, "s": "x", "l": [{"r": 2}]});
        assert_eq!(
            leaf_paths(&doc, true),
            ["a.b", "a.v", "a.v.0", "a.v.1", "l[0].r"]
        );
        assert!(leaf_paths(&doc, false).contains(&"s".to_string()));
    }
}
