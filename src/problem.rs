//! The closed set of problems quadsim reports: one table gives each kind its slug (the
//! `type` URI's last segment), its HTTP status and its title. The API's error envelope
//! (`api::problem`) and the `error` of a failed job (worker, store) both come from it, so
//! a new kind is one line here; the README's list is tested against [`ProblemKind::ALL`].

use schemars::JsonSchema;
use serde::Serialize;
use serde_json::Value;

/// The prefix of every problem `type` (RFC 9457 §3.1.1; a tag URI, RFC 4151).
pub const TYPE_PREFIX: &str = "tag:quadsim,2026:problem/";

macro_rules! problems {
    ($($(#[$doc:meta])* $variant:ident = ($slug:literal, $status:literal, $title:literal);)*) => {
        /// A kind of problem. Its title is the same for every occurrence (RFC 9457 §3.1.3);
        /// what differs goes in the detail.
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum ProblemKind {
            $($(#[$doc])* $variant,)*
        }

        impl ProblemKind {
            /// Every kind, in the README's order.
            pub const ALL: &[ProblemKind] = &[$(ProblemKind::$variant,)*];

            /// The slug: `invalid-scenario`, `not-found`, ...
            pub const fn slug(self) -> &'static str {
                match self { $(ProblemKind::$variant => $slug,)* }
            }

            /// The HTTP status it is answered with (500 for a job's own failures).
            pub const fn status(self) -> u16 {
                match self { $(ProblemKind::$variant => $status,)* }
            }

            /// The human title.
            pub const fn title(self) -> &'static str {
                match self { $(ProblemKind::$variant => $title,)* }
            }
        }
    };
}

problems! {
    /// The request is malformed (not the scenario: a query parameter, a header).
    BadRequest = ("bad-request", 400, "Bad request");
    /// The body is not JSON.
    InvalidJson = ("invalid-json", 400, "Malformed JSON");
    /// The body is not `application/json`.
    UnsupportedMediaType = ("unsupported-media-type", 415, "Unsupported media type");
    /// The body is over the route's limit.
    PayloadTooLarge = ("payload-too-large", 413, "Payload too large");
    /// A scenario breaks the file format's rules (`errors` lists each at its pointer).
    InvalidScenario = ("invalid-scenario", 422, "Invalid scenario");
    /// A comparison's or batch's own fields break a rule (`errors` as above).
    InvalidRequest = ("invalid-request", 422, "Invalid request");
    /// An `Idempotency-Key` came back with another body.
    IdempotencyKeyReused = ("idempotency-key-reused", 422, "Idempotency key reused");
    /// No such resource (or route, or figure) for this caller.
    NotFound = ("not-found", 404, "Not found");
    /// The figure exists, and this run or comparison has nothing to draw in it (the APF's
    /// forces of a flight without the APF planner, the wind of a calm one).
    NoSuchFigure = ("no-such-figure", 404, "No such figure");
    /// The route does not take the method.
    MethodNotAllowed = ("method-not-allowed", 405, "Method not allowed");
    /// No representation matches `Accept`.
    NotAcceptable = ("not-acceptable", 406, "Not acceptable");
    /// The job has not finished yet.
    ResultNotReady = ("result-not-ready", 409, "Result not ready");
    /// The job finished without a result.
    NoResult = ("no-result", 409, "No result");
    /// A summary-only job's samples were asked for, and the engine that ran it is not this
    /// one: simulating again could give other bytes.
    EngineChanged = ("engine-changed", 410, "Result no longer reproducible");
    /// The resource is in the wrong state for the request (deleting a running job).
    ConflictState = ("conflict-state", 409, "Conflicting state");
    /// API keys are on and the request has no valid one.
    Unauthorized = ("unauthorized", 401, "Unauthorized");
    /// The body did not arrive within the body timeout.
    RequestTimeout = ("request-timeout", 408, "Request timeout");
    /// The queue is at `--max-queued-jobs`.
    QueueFull = ("queue-full", 503, "Queue full");
    /// The server is shutting down.
    Draining = ("draining", 503, "Shutting down");
    /// Every render slot is taken.
    Busy = ("busy", 503, "Busy rendering");
    /// The store does not answer.
    StoreUnavailable = ("store-unavailable", 503, "Storage unavailable");
    /// The store's disk is full.
    InsufficientStorage = ("insufficient-storage", 507, "Insufficient storage");
    /// The server failed: a fixed message; the cause is in the log.
    Internal = ("internal", 500, "Internal error");
    /// A job ran past `--job-timeout-s` (in a failed job's `error`).
    JobTimeout = ("job-timeout", 500, "Job exceeded its time budget");
    /// A job's worker was lost `--max-attempts` times (in a failed job's `error`).
    AttemptsExhausted = ("attempts-exhausted", 500, "Every attempt was lost");
}

impl ProblemKind {
    /// The `type` URI.
    pub fn type_uri(self) -> String {
        format!("{TYPE_PREFIX}{}", self.slug())
    }

    /// The problem of this kind with `detail`.
    pub fn problem(self, detail: impl Into<String>) -> Problem {
        Problem {
            type_: self.type_uri(),
            title: self.title().to_string(),
            status: self.status(),
            detail: detail.into(),
            instance: None,
            errors: Vec::new(),
        }
    }

    /// The problem+json object of this kind with `detail` (the form stored as a failed
    /// job's `error`).
    pub fn body(self, detail: impl Into<String>) -> Value {
        serde_json::to_value(self.problem(detail)).unwrap_or(Value::Null)
    }
}

/// The problem+json document (RFC 9457) every error answers with, and that a failed job
/// keeps as its `error`.
#[derive(Debug, Serialize, JsonSchema)]
pub struct Problem {
    /// The kind, a tag URI (`tag:quadsim,2026:problem/SLUG`): what a client branches on.
    #[serde(rename = "type")]
    pub type_: String,
    /// The kind, for people.
    pub title: String,
    /// The HTTP status.
    pub status: u16,
    /// What happened, for this request.
    pub detail: String,
    /// The request's path (absent in a job's stored `error`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub instance: Option<String>,
    /// Every problem found in a scenario, each at its JSON pointer.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<FieldProblem>,
}

/// One problem in a request body, at its RFC 6901 pointer.
#[derive(Clone, Debug, Serialize, JsonSchema)]
pub struct FieldProblem {
    /// Where (`/vehicle/mass_kg`; a batch's: under its list or base).
    pub pointer: String,
    /// What is wrong, and what the field takes.
    pub detail: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slugs_are_unique_and_statuses_are_errors() {
        let mut slugs: Vec<&str> = ProblemKind::ALL.iter().map(|k| k.slug()).collect();
        slugs.sort_unstable();
        slugs.dedup();
        assert_eq!(slugs.len(), ProblemKind::ALL.len());
        assert!(
            ProblemKind::ALL
                .iter()
                .all(|k| (400..600).contains(&k.status()))
        );
    }

    /// The README's paragraph of kinds names exactly the kinds of the table, in its order.
    #[test]
    fn the_readme_lists_every_kind_and_no_other() {
        let readme = include_str!("../README.md");
        let start = readme.find("one of these kinds").expect("the paragraph");
        let paragraph = &readme[start..];
        let paragraph = &paragraph[..paragraph.find("\n\n").unwrap_or(paragraph.len())];
        let listed: Vec<&str> = paragraph
            .split('`')
            .skip(1)
            .step_by(2)
            .filter(|w| !w.is_empty() && w.bytes().all(|b| b.is_ascii_lowercase() || b == b'-'))
            .collect();
        let kinds: Vec<&str> = ProblemKind::ALL.iter().map(|k| k.slug()).collect();
        assert_eq!(listed, kinds);
    }
}
