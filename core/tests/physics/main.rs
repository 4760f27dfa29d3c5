//! Physics tests of `quadsim-core`, one binary: invariants (fixed points, conservation,
//! SO(3)), properties (round trips, finite-difference checks), the closed-loop stability
//! of the report's gain sets, the report's experiments, robustness and determinism.
//! Several modules carry the bug from `prior-art.md` §2 they would catch.

mod source_files;
mod support;

mod actuators;
mod airframes;
mod controllers;
mod disturbances;
mod estimator;
mod ground_effect;
mod invariants;
mod min_snap;
mod model;
mod planners;
mod report;
mod robustness;
mod rotations;
mod rotors;
mod sensing;
mod tidy;
