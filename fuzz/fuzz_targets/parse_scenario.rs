//! Fuzzes scenario parsing and validation with arbitrary bytes: it must never panic, and a
//! scenario it accepts must run (briefly) to an outcome with finite numbers only.
//! Run: `cargo fuzz run --sanitizer none parse_scenario -- -max_total_time=600`
//! (seed corpus: `mkdir -p corpus/parse_scenario && cp ../scenarios/*.json corpus/parse_scenario/`).
#![no_main]

use std::ops::ControlFlow;

use libfuzzer_sys::fuzz_target;
use quadsim_core::ResourceLimits;

fuzz_target!(|data: &[u8]| {
    // Small limits keep each accepted input to a fraction of a millisecond of simulation.
    let limits = ResourceLimits { max_steps: 2_000, max_output_rows: 500, max_obstacles: 50, max_cloud_points: 5_000 };
    if let Ok((file, scenario)) = quadsim::scenario::parse(data, &limits) {
        let result = quadsim::runner::run_collect(&file, &scenario, |_| ControlFlow::Continue(()));
        assert!(result.trajectory.columns.iter().flatten().all(|x| x.is_finite()));
        let summary = quadsim::output::summary_json(&result.meta, &result.summary).to_string();
        assert!(!summary.contains("NaN"));
    }
});
