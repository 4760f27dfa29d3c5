//! Bad situations end cleanly: singularities fall back and are recorded, divergence ends
//! the run at the last finite state, limits saturate and are timed, collisions stop the
//! run, observers can stop it, invalid specs list every problem. And determinism: the same
//! scenario gives bit-identical samples, sequentially and on several threads at once.

use std::ops::ControlFlow;

use quadsim_core::check::Blocker;
use quadsim_core::plan::EscapeStrategy;
use quadsim_core::world::{Obstacle, Shape};
use quadsim_core::*;

use crate::support::{run_collect, scenario};

fn all_finite(samples: &[Sample]) -> bool {
    samples.iter().all(|s| {
        let v = [
            s.position_m,
            s.velocity_m_s,
            s.euler_rad,
            s.omega_rad_s,
            s.ref_position_m,
            s.ref_velocity_m_s,
            s.ref_acceleration_m_s2,
            s.position_error_m,
            s.velocity_error_m_s,
            s.attitude_error_rad,
            s.rate_error_rad_s,
            s.torque_nm,
            s.apf_attractive,
            s.apf_repulsive,
        ];
        v.iter().all(|x| x.iter().all(|c| c.is_finite()))
            && s.quaternion_wxyz.iter().all(|c| c.is_finite())
            && s.thrust_n.is_finite()
            && s.ref_yaw_rad.is_finite()
            && s.min_clearance_m.is_none_or(f64::is_finite)
    })
}

fn singularities(summary: &RunSummary) -> Vec<SingularityKind> {
    summary
        .events
        .iter()
        .filter_map(|e| match e.kind {
            EventKind::Singularity(k) => Some(k),
            _ => None,
        })
        .collect()
}

/// Asking to accelerate down faster than gravity (μ_z − g ≥ 0) is a recorded fallback.
#[test]
fn downward_acceleration_beyond_gravity_falls_back_without_nan() {
    for controller in [
        presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        presets::geometric_report(),
    ] {
        let mut spec = presets::report_tracking();
        spec.initial.position_m = Vec3::new(0.0, 0.0, -60.0);
        spec.planner = PlannerParams::RestToRest(RestToRestParams {
            goal_m: Vec3::new(0.0, 0.0, -10.0),
            goal_yaw_rad: 0.0,
            arrival_time_s: 2.5,
            start_time_s: 0.0,
        });
        spec.controller = controller.clone();
        spec.simulation.duration_s = 15.0;
        let (summary, samples) = run_collect(&scenario(spec));
        assert!(all_finite(&samples));
        assert_ne!(summary.outcome, Outcome::Diverged);
        if let Controller::Hierarchical(_) = controller {
            assert!(
                singularities(&summary).contains(&SingularityKind::ThrustNotUp),
                "{:?}",
                summary.events
            );
            assert!(summary.metrics.singular_steps > 0);
        }
        // It recovers once the reference is reachable again.
        assert!(
            summary.metrics.position_error_final_m < 1e-2,
            "{}",
            summary.metrics.position_error_final_m
        );
    }
}

/// A start at θ ≈ π/2 (Q singular) is handled on SO(3) and recorded.
#[test]
fn pitch_near_ninety_degrees_is_recorded_and_recovered() {
    let mut spec = presets::report_tracking();
    spec.initial.euler_rad = Vec3::new(0.0, 1.56, 0.0);
    spec.controller = presets::hierarchical(60.0, 8.0, 60.0, 10.0);
    spec.simulation.duration_s = 30.0;
    let (summary, samples) = run_collect(&scenario(spec));
    assert!(all_finite(&samples));
    assert!(
        singularities(&summary).contains(&SingularityKind::PitchSingular),
        "{:?}",
        summary.events
    );
    assert!(summary.metrics.position_error_final_m < 1e-3);
}

/// Gains far too high for the step blow up; the run ends `diverged` with the time, and
/// every emitted number is finite.
#[test]
fn divergence_ends_the_run_at_the_last_finite_state() {
    let mut spec = presets::report_tracking();
    spec.controller = presets::hierarchical(1e5, 1e4, 1e5, 1e4);
    spec.simulation.dt_s = 0.01;
    let (summary, samples) = run_collect(&scenario(spec));
    assert_eq!(summary.outcome, Outcome::Diverged);
    assert!(summary.end_time_s < 50.0);
    assert!(
        summary
            .events
            .iter()
            .any(|e| matches!(e.kind, EventKind::Diverged(_)))
    );
    assert!(!samples.is_empty() && all_finite(&samples));
    let m = &summary.metrics;
    for x in [
        m.position_error_max_m,
        m.position_error_rms_m,
        m.control_effort,
        m.thrust_max_n,
        m.path_length_m,
    ] {
        assert!(x.is_finite());
    }
}

#[test]
fn thrust_limits_saturate_and_are_timed() {
    let mut spec = presets::report_tracking();
    spec.vehicle.limits.thrust_max_n = Some(11.0); // below the 11.77 N hover thrust
    spec.simulation.duration_s = 5.0;
    let (summary, samples) = run_collect(&scenario(spec));
    let m = &summary.metrics;
    assert!(
        m.saturation.thrust_max_s > 4.9
            && (m.saturation_time_s - m.saturation.thrust_max_s).abs() < 1e-9
    );
    assert!(samples.iter().all(|s| s.thrust_n <= 11.0));
    assert!(samples.last().unwrap().position_m.z > -5.0, "must sink");
}

#[test]
fn flying_into_a_cylinder_ends_collided() {
    let mut spec = presets::report_tracking();
    spec.obstacles.push(Obstacle {
        shape: Shape::Cylinder {
            center_xy_m: [3.5, -2.5],
            radius_m: 0.5,
            height_m: 20.0,
        },
        k_repulsive: None,
        influence_m: None,
    });
    let (summary, samples) = run_collect(&scenario(spec));
    assert_eq!(summary.outcome, Outcome::Collided);
    assert!(matches!(
        summary.events.last().unwrap().kind,
        EventKind::Collision { obstacle: 0, .. }
    ));
    assert!(samples.last().unwrap().min_clearance_m.unwrap() < 0.0);
    assert!(summary.end_time_s < 20.0);
}

#[test]
fn an_observer_can_stop_the_run() {
    let sc = scenario(presets::report_tracking());
    let mut seen = 0;
    let summary = run(&sc, &mut |_: &Sample| {
        seen += 1;
        if seen == 10 {
            ControlFlow::Break(())
        } else {
            ControlFlow::Continue(())
        }
    });
    assert_eq!(summary.outcome, Outcome::Stopped);
    assert_eq!(seen, 10);
    assert!((summary.end_time_s - 0.09).abs() < 1e-9);
}

#[test]
fn output_rate_decimates_and_includes_both_ends() {
    let mut spec = presets::report_tracking();
    spec.simulation.duration_s = 1.0;
    spec.simulation.output_rate_hz = 30.0; // not a divisor of 1 kHz: every 33 steps
    let sc = scenario(spec);
    let (_, samples) = run_collect(&sc);
    assert_eq!(samples.len() as u64, sc.settings().output_rows());
    assert!(samples[0].t_s == 0.0 && (samples.last().unwrap().t_s - 1.0).abs() < 1e-12);
}

#[test]
fn invalid_parts_report_every_problem_with_its_field() {
    let mut spec = presets::report_apf(0.0, EscapeStrategy::None);
    spec.vehicle.mass_kg = -1.0;
    spec.simulation.dt_s = 1.0;
    spec.obstacles[0].shape = Shape::Cylinder {
        center_xy_m: [8.0, 0.0],
        radius_m: -2.0,
        height_m: 10.0,
    };
    let err = Scenario::new(spec, &ResourceLimits::default()).unwrap_err();
    let fields: Vec<Field> = err.problems.iter().map(|p| p.field).collect();
    assert_eq!(
        fields,
        [
            Field::Vehicle(VehicleField::Mass),
            Field::Simulation(SimulationField::Dt),
            Field::Obstacle(0, ObstacleField::Solid(SolidField::Radius)),
        ]
    );
    assert_eq!(err.problems[2].rule, Rule::NotPositive);
    // A gain carries its check in its type: no controller with a zero or NaN gain exists.
    let rules = Positive3::new(Vec3::new(1.0, 0.0, f64::NAN)).unwrap_err();
    assert_eq!(
        rules,
        [None, Some(Rule::NotPositive), Some(Rule::NotFinite)]
    );
    assert_eq!(
        Positive3::new(Vec3::new(1.0, 1e-310, 2.0)).unwrap_err()[1],
        Some(Rule::Subnormal)
    );
}

#[test]
fn starts_inside_obstacles_and_oversized_runs_are_rejected() {
    let mut spec = presets::report_apf(0.0, EscapeStrategy::None);
    spec.initial.position_m = Vec3::new(8.0, 0.5, -5.0);
    let err = Scenario::new(spec, &ResourceLimits::default()).unwrap_err();
    assert_eq!(
        err.problems[0].field,
        Field::Initial(InitialField::StartPoint)
    );
    assert!(matches!(
        err.problems[0].rule,
        Rule::Inside { obstacle: Blocker::Obstacle(0), clearance_m, .. } if clearance_m < 0.0
    ));

    let mut spec = presets::report_tracking();
    spec.initial.position_m.z = 1.0;
    spec.ground = true;
    let err = Scenario::new(spec, &ResourceLimits::default()).unwrap_err();
    assert!(matches!(
        err.problems[0].rule,
        Rule::Inside {
            obstacle: Blocker::Ground,
            ..
        }
    ));
    assert!(err.problems[0].rule.to_string().contains("the ground"));

    let limits = ResourceLimits {
        max_steps: 1000,
        ..ResourceLimits::default()
    };
    let err = Scenario::new(presets::report_tracking(), &limits).unwrap_err();
    assert_eq!(
        err.problems[0].field,
        Field::Simulation(SimulationField::Duration)
    );

    // A sampling over the cloud budget is refused before a point is made.
    let cylinder = Shape::Cylinder {
        center_xy_m: [30.0, 0.0],
        radius_m: 2.5,
        height_m: 10.0,
    };
    let mut budget = CloudBudget::new(&ResourceLimits::default());
    let err = Shape::sampled(&cylinder, 0.001, &mut budget).unwrap_err();
    assert_eq!(err[0].field, ObstacleField::Spacing);
    assert!(matches!(err[0].rule, Rule::TooManySamples { .. }));
}

fn bits(samples: &[Sample]) -> Vec<u64> {
    samples
        .iter()
        .flat_map(|s| {
            let mut v = vec![s.t_s.to_bits(), s.thrust_n.to_bits()];
            v.extend(s.position_m.iter().map(|x| x.to_bits()));
            v.extend(s.quaternion_wxyz.iter().map(|x| x.to_bits()));
            v.extend(s.torque_nm.iter().map(|x| x.to_bits()));
            v.extend(s.apf_repulsive.iter().map(|x| x.to_bits()));
            v
        })
        .collect()
}

/// Same scenario, same bits: twice in a row and on four threads at once (the random walk
/// is seeded from the scenario, so it is included).
#[test]
fn runs_are_bit_identical_sequentially_and_across_threads() {
    let spec = presets::report_apf(
        -1.0,
        EscapeStrategy::RandomWalk {
            duration_s: 3.0,
            speed_m_s: 1.0,
            max_attempts: 5,
        },
    );
    let sc = scenario(spec);
    let (s1, a) = run_collect(&sc);
    let (s2, b) = run_collect(&sc);
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(s1, s2);
    let expected = bits(&a);
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..4)
            .map(|_| scope.spawn(|| bits(&run_collect(&sc).1)))
            .collect();
        for h in handles {
            assert_eq!(h.join().unwrap(), expected);
        }
    });
    // A different seed walks elsewhere.
    let mut other = presets::report_apf(
        -1.0,
        EscapeStrategy::RandomWalk {
            duration_s: 3.0,
            speed_m_s: 1.0,
            max_attempts: 5,
        },
    );
    other.simulation.seed = 7;
    assert_ne!(bits(&run_collect(&scenario(other)).1), expected);
}

/// A constant crosswind leaves the proportional offset f/(m K_p) (hierarchical) or f/k_x
/// (geometric) and nothing worse. Regression: the closed-loop derivatives once used the
/// model's acceleration without the external force, so the steady wind read as a 0.85 rad/s
/// rotation of the desired attitude and the geometric run diverged.
#[test]
fn a_steady_crosswind_leaves_only_the_proportional_offset() {
    for (controller, offset) in [
        (
            presets::hierarchical(60.0, 8.0, 60.0, 10.0),
            1.5 / (1.2 * 60.0),
        ),
        (presets::geometric_report(), 1.5 / 100.0),
    ] {
        let mut spec = presets::report_tracking();
        spec.disturbances.wrenches = vec![WrenchProfile::constant(
            Frame::World,
            Vec3::new(0.0, 1.5, 0.0),
            Vec3::zeros(),
        )];
        spec.controller = controller;
        let (summary, samples) = run_collect(&scenario(spec));
        assert_eq!(summary.outcome, Outcome::Completed);
        assert!(all_finite(&samples));
        let e = samples.last().unwrap().position_error_m;
        assert!(
            (e.y - offset).abs() < 1e-6 && e.x.abs() < 1e-6 && e.z.abs() < 1e-6,
            "offset {e}, expected {offset}"
        );
    }
}

/// Sampling counts saturate instead of overflowing for absurd shapes, so the point limit
/// rejects them. Regression: a box of 1e99 m overflowed `u64` in the count (found by
/// schemathesis through the API).
#[test]
fn absurd_sampled_shapes_are_rejected_not_overflowed() {
    for shape in [
        Shape::Box {
            min_m: Vec3::new(-4.5e16, 0.0, 1e-7),
            max_m: Vec3::new(3.9e99, 1e-4, 4.8e16),
        },
        Shape::Cylinder {
            center_xy_m: [0.0, 0.0],
            radius_m: 1e300,
            height_m: 1e300,
        },
        Shape::Sphere {
            center_m: Vec3::zeros(),
            radius_m: 1e200,
        },
    ] {
        let mut budget = CloudBudget::new(&ResourceLimits::default());
        let err = Shape::sampled(&shape, 1e-6, &mut budget).unwrap_err();
        assert_eq!(err[0].field, ObstacleField::Spacing, "{err:?}");
    }
}
