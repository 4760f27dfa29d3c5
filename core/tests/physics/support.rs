//! Helpers shared by the physics tests.

use std::ops::ControlFlow;

use quadsim_core::control::Controller;
use quadsim_core::presets;
use quadsim_core::{
    Field, Parts, PlannerParams, ResourceLimits, RestToRestParams, Rule, RunSummary, Sample,
    Scenario, run,
};

/// Builds a scenario from a spec that must be valid.
pub(crate) fn scenario(spec: Parts) -> Scenario {
    match Scenario::new(spec, &ResourceLimits::default()) {
        Ok(s) => s,
        Err(e) => panic!("test spec rejected: {e}"),
    }
}

/// Every problem of a spec, as (field, rule); none when it is valid.
pub(crate) fn problems(spec: Parts) -> Vec<(Field, Rule)> {
    match Scenario::new(spec, &ResourceLimits::default()) {
        Ok(_) => vec![],
        Err(e) => e.problems.into_iter().map(|p| (p.field, p.rule)).collect(),
    }
}

/// A hover at the report's start (the reference holds the start) under `controller`.
pub(crate) fn hover_at_start(controller: Controller) -> Parts {
    let mut spec = presets::report_tracking();
    spec.planner = PlannerParams::RestToRest(RestToRestParams {
        goal_m: spec.initial.position_m,
        goal_yaw_rad: 0.0,
        arrival_time_s: 1.0,
        start_time_s: 0.0,
    });
    spec.controller = controller;
    spec
}

/// Runs and collects every sample.
pub(crate) fn run_collect(scenario: &Scenario) -> (RunSummary, Vec<Sample>) {
    let mut samples = Vec::new();
    let summary = run(scenario, &mut |s: &Sample| {
        samples.push(*s);
        ControlFlow::Continue(())
    });
    (summary, samples)
}

/// Central difference of a vector-valued function of time.
pub(crate) fn central_difference<const N: usize>(
    f: impl Fn(f64) -> [f64; N],
    t: f64,
    h: f64,
) -> [f64; N] {
    let a = f(t + h);
    let b = f(t - h);
    std::array::from_fn(|i| (a[i] - b[i]) / (2.0 * h))
}
