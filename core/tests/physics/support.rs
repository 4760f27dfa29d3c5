//! Helpers shared by the physics tests.

use std::ops::ControlFlow;

use quadsim_core::{Parts, ResourceLimits, RunSummary, Sample, Scenario, run};

/// Builds a scenario from a spec that must be valid.
pub(crate) fn scenario(spec: Parts) -> Scenario {
    match Scenario::new(spec, &ResourceLimits::default()) {
        Ok(s) => s,
        Err(e) => panic!("test spec rejected: {e}"),
    }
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
