//! `quadsim`: the service and CLI around `quadsim-core`. Scenario files in
//! ([`scenario`]), runs ([`runner`]), outputs out ([`output`]).
//!
//! Dependencies point one way: this package uses the core, never the reverse; the core
//! knows no file format.

pub mod api;
pub mod batch;
pub mod cli;
pub mod demo;
pub mod hash;
pub mod listener;
pub mod memory;
pub mod output;
pub mod plot;
pub mod problem;
pub mod queue;
pub mod runner;
pub mod scenario;
pub mod server;
pub mod store;
pub mod study;
pub mod telemetry;
pub mod timefmt;
pub mod worker;
