//! The wire types of the scenario format, one file per section: serde and JSON Schema
//! derives with a documented default for every field a file need not say, and each
//! section's conversion to the core's parts.

use quadsim_core::Vec3;

pub(crate) mod controller;
pub(crate) mod obstacles;
pub(crate) mod planner;
pub(crate) mod sensors;
pub(crate) mod simulation;
pub(crate) mod values;
pub(crate) mod vehicle;
pub(crate) mod wind;

/// A file's three numbers as the core's vector.
pub(crate) fn v3(a: &[f64; 3]) -> Vec3 {
    Vec3::new(a[0], a[1], a[2])
}
