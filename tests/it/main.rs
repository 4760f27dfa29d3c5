//! Integration tests of the `quadsim` package, one binary: the scenario format, the
//! outputs read back, the CLI through the real executable, and golden summaries of every
//! file in `scenarios/`.

mod support;

mod api;
mod checked_studies;
mod cli;
mod comparisons;
mod container;
mod finite;
mod full_disk;
mod golden;
mod hardening;
mod outputs;
mod plots;
mod replicas;
mod rotorpy;
mod scenario_format;
mod service;
mod shards;
mod store;
mod studies;
mod study_tables;
mod tidy;
mod trajectories;
