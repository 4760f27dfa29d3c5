//! The scenario file format (JSON): serde types with a documented default for every field
//! a scenario need not say, converted straight into the core's parts
//! ([`quadsim_core::Parts`]) and validated into a [`quadsim_core::Scenario`] by
//! [`parse`]. This module is the one place that knows the format: every field name, every
//! default (or the core value it takes), every JSON path. The core reports a problem with
//! a typed field; `ScenarioFile::to_parts` maps it to its path here. Unknown fields are
//! rejected. Structural errors (bad JSON, wrong types, unknown fields) are reported at
//! their JSON path, inside tagged sections too; then the core's checks report every
//! remaining problem at once.
//!
//! Frames and units: world NED (z down, so altitude is −z), SI units, angles in rad, Euler
//! angles ZYX (R = Rz(ψ) Ry(θ) Rx(φ)).
//!
//! Layout: `file` (the document, reading and conversion), `wire/` (one file per section),
//! `paths` (exact paths, and the core's typed fields back to them), `schema` (the bounds
//! the JSON Schema states), `structural` (every structural problem at once), `problem`.

#[macro_use]
mod paths;
mod file;
mod problem;
mod schema;
pub mod structural;
mod wire;

pub use self::file::{
    ScenarioFile, file_from_value, parse, parse_file, scenario_schema, structural, validate,
};
pub use self::paths::json_pointer;
pub use self::problem::{Problem, ScenarioProblems};
pub use self::schema::title_variants;
pub use self::wire::controller::*;
pub use self::wire::obstacles::*;
pub use self::wire::planner::*;
pub use self::wire::simulation::*;
pub use self::wire::values::*;
pub use self::wire::vehicle::*;
pub use self::wire::wind::*;
