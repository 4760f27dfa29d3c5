//! A problem with a scenario file: the dotted path of the field and the rule it breaks;
//! every problem of one file together.

use std::fmt;

use crate::scenario::paths::join_path;

/// One problem: the path of the field (`controller.kp[1]`) and the rule it breaks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    /// Dotted path with indices, in the scenario file's field names.
    pub path: String,
    /// The rule, e.g. `must be > 0`.
    pub message: String,
}

impl Problem {
    pub(crate) fn new(path: impl Into<String>, message: &impl fmt::Display) -> Problem {
        Problem {
            path: path.into(),
            message: message.to_string(),
        }
    }
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// Why a scenario file was rejected: every problem, each at a path like `controller.kp[1]`.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{}", .problems.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("\n"))]
pub struct ScenarioProblems {
    /// At least one.
    pub problems: Vec<Problem>,
    /// The document is not JSON at all (a syntax error, or it ended early).
    pub syntax: bool,
}

impl ScenarioProblems {
    /// One problem at `path`.
    pub fn one(path: impl Into<String>, message: impl Into<String>) -> ScenarioProblems {
        ScenarioProblems {
            problems: vec![Problem {
                path: path.into(),
                message: message.into(),
            }],
            syntax: false,
        }
    }

    /// These problems as seen from an enclosing document, under `prefix` (`controller`).
    pub fn under(mut self, prefix: &str) -> ScenarioProblems {
        for p in &mut self.problems {
            p.path = join_path(prefix, &p.path);
        }
        self
    }
}
