//! No heap allocation inside the step loop: a run allocates the same number of blocks
//! whether it takes 1 000 or 100 000 steps (the setup clones the planner and controller
//! and reserves the event log once), rotors, motor lag and a minimum-snap reference included. Counted with a global counting allocator, alone in
//! this test binary (without libtest) so no other thread allocates meanwhile.

use std::alloc::System;
use std::ops::ControlFlow;

use quadsim_core::plan::EscapeStrategy;
use quadsim_core::rotor::MotorLag;
use quadsim_core::{Parts, ResourceLimits, Sample, Scenario, presets, run};
use stats_alloc::{INSTRUMENTED_SYSTEM, Region, StatsAlloc};

#[global_allocator]
static GLOBAL: &StatsAlloc<System> = &INSTRUMENTED_SYSTEM;

fn allocations_for(mut spec: Parts, duration_s: f64) -> usize {
    spec.simulation.duration_s = duration_s;
    let scenario = Scenario::new(spec, &ResourceLimits::default()).unwrap();
    let mut samples = 0u64;
    let region = Region::new(GLOBAL);
    let summary = run(&scenario, &mut |_: &Sample| {
        samples += 1;
        ControlFlow::Continue(())
    });
    let allocations = region.change().allocations;
    assert!(samples > 0 && summary.metrics.steps > 0);
    allocations
}

fn main() {
    let cases = [
        ("poly7 + hierarchical", presets::report_tracking()),
        ("poly7 + geometric", {
            let mut s = presets::report_tracking();
            s.controller = presets::geometric_report();
            s
        }),
        (
            "apf + hierarchical",
            presets::report_apf(0.0, EscapeStrategy::None),
        ),
        (
            "apf + tangential escape",
            presets::report_apf(
                -1.0,
                EscapeStrategy::Tangential {
                    gain: 1.0,
                    max_attempts: 5,
                },
            ),
        ),
        ("poly7 + rotors with motor lag", {
            let mut s = presets::report_tracking();
            s.rotors = Some(presets::report_rotors(Some(MotorLag {
                rise_s: 0.01,
                fall_s: 0.02,
            })));
            s
        }),
        ("minimum snap through waypoints", {
            use quadsim_core::plan::MinSnapParams;
            let mut s = presets::report_tracking();
            s.planner = quadsim_core::PlannerParams::MinSnap(MinSnapParams::through(
                &[[3.0, -2.0, -5.5], [6.0, -4.0, -7.0]],
                0.0,
                0.4,
            ));
            s
        }),
        (
            "poly7 + IMU, delayed motion capture with dropouts, error-state filter",
            {
                use quadsim_core::navigation::EskfParams;
                use quadsim_core::sensor::{ImuParams, PositionSensorParams, SensorParams};
                let mut s = presets::report_tracking();
                let imu = ImuParams::adis16448(1000.0);
                let position = PositionSensorParams {
                    latency_s: 0.02,
                    dropout_probability: 0.1,
                    attitude_noise_rad: Some(0.01),
                    ..PositionSensorParams::motion_capture()
                };
                s.state_estimator = Some(quadsim_core::StateEstimatorParams::Eskf(
                    EskfParams::defaults(&imu, &position),
                ));
                s.sensors = SensorParams {
                    imu: Some(imu),
                    position: Some(position),
                };
                s
            },
        ),
    ];
    for (name, spec) in cases {
        let short = allocations_for(spec.clone(), 1.0);
        let long = allocations_for(spec, 100.0);
        assert_eq!(
            short, long,
            "{name}: {short} allocations for 1 s, {long} for 100 s"
        );
        assert!(short < 10, "{name}: setup allocates {short} blocks");
    }
    // The plain closing line a harness-less test prints.
    let mut out = std::io::stdout().lock();
    let _ = std::io::Write::write_all(&mut out, b"allocations: 1 passed, 0 failed\n");
}
