//! The minimum-snap spline against analytic results: one leg is the rest-to-rest
//! polynomial, interior knots are continuous to the order the stationarity conditions
//! give, the cost is the integral of snap squared and below the stop-and-go path's, a
//! sampled copy of a spline is the spline, refinement keeps the total time and lowers
//! the cost, time scaling meets its bounds, and the bad inputs are refused by field.

use quadsim_core::plan::{
    Knot, MinSnap, MinSnapParams, RestToRest, SampledParams, SnapWaypoint, Waypoint, Waypoints,
    refine_durations, scale_to_bounds,
};
use quadsim_core::{
    Field, InitialState, PlannerField, PlannerParams, Reference, Rule, Vec3, presets,
};

use crate::support::{problems, run_collect, scenario};

fn knot(t_s: f64, p: [f64; 3], yaw_rad: f64) -> Knot {
    Knot {
        t_s,
        position_m: Vec3::new(p[0], p[1], p[2]),
        yaw_rad,
        velocity_m_s: None,
        acceleration_m_s2: None,
    }
}

/// A square at 5 m altitude with uneven legs and a turn of heading.
fn square() -> Vec<Knot> {
    vec![
        knot(0.0, [0.0, 0.0, -5.0], 0.0),
        knot(3.0, [4.0, 0.0, -5.0], 0.5),
        knot(5.0, [4.0, 4.0, -5.5], 1.0),
        knot(9.0, [0.0, 4.0, -5.0], 1.0),
        knot(12.0, [0.0, 0.0, -5.0], 0.0),
    ]
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1.0)
}

/// ∫ ‖p⁗‖² dt of a reference by composite Simpson on `n` intervals of [t0, t1].
fn snap_integral(f: impl Fn(f64) -> Reference, t0: f64, t1: f64, n: usize) -> f64 {
    let h = (t1 - t0) / n as f64;
    (0..=n)
        .map(|k| {
            // Inside a leg; a knot's snap is continuous for the spline and its one-sided
            // value does not matter for an integral of a piecewise smooth function.
            let w = if k == 0 || k == n {
                1.0
            } else if k % 2 == 1 {
                4.0
            } else {
                2.0
            };
            // The end itself is held (snap zero): its one-sided value from inside.
            let t = (t0 + k as f64 * h).min(t1 - 1e-9);
            w * f(t).snap_m_s4.norm_squared()
        })
        .sum::<f64>()
        * h
        / 3.0
}

#[test]
fn one_leg_is_the_rest_to_rest_polynomial() {
    let (a, b) = (Vec3::new(1.0, -1.0, -5.0), Vec3::new(6.0, -4.0, -7.0));
    let spline = MinSnap::new(&[
        knot(2.0, [a.x, a.y, a.z], 0.0),
        knot(22.0, [b.x, b.y, b.z], 0.7),
    ]);
    let poly = RestToRest {
        start_m: a,
        goal_m: b,
        start_yaw_rad: 0.0,
        goal_yaw_rad: 0.7,
        start_time_s: 2.0,
        arrival_time_s: 20.0,
    };
    for k in 0..=1000 {
        let t = 1.0 + 0.022 * k as f64;
        let (s, p) = (spline.reference(t), poly.reference(t));
        for (x, y, scale) in [
            (s.position_m, p.position_m, 10.0),
            (s.velocity_m_s, p.velocity_m_s, 1.0),
            (s.acceleration_m_s2, p.acceleration_m_s2, 0.1),
            (s.jerk_m_s3, p.jerk_m_s3, 0.1),
            (s.snap_m_s4, p.snap_m_s4, 0.1),
        ] {
            assert!((x - y).norm() <= 1e-12 * scale, "t = {t}: {x} vs {y}");
        }
        // The heading is the minimum-jerk quintic, not the septic: same ends, at rest.
        assert!((s.yaw_rad - p.yaw_rad).abs() < 0.06 * 0.7);
    }
    assert!((spline.reference(22.0).yaw_rad - 0.7).abs() < 1e-12);
}

#[test]
fn it_passes_through_every_knot_at_its_time() {
    let knots = square();
    let spline = MinSnap::new(&knots);
    for k in &knots {
        let r = spline.reference(k.t_s);
        assert!(
            (r.position_m - k.position_m).norm() < 1e-12,
            "{}",
            r.position_m
        );
        assert!((r.yaw_rad - k.yaw_rad).abs() < 1e-12);
    }
    // Through the interior points at speed: nobody flies a square stopping at corners.
    assert!(spline.reference(3.0).velocity_m_s.norm() > 0.5);
    assert!(spline.reference(12.0).velocity_m_s.norm() < 1e-12);
}

#[test]
fn interior_knots_are_continuous_to_the_sixth_derivative() {
    let knots = square();
    let spline = MinSnap::new(&knots);
    for leg in 0..knots.len() - 2 {
        let (left, right) = (
            spline.leg_derivatives(leg, 1.0),
            spline.leg_derivatives(leg + 1, 0.0),
        );
        for n in 0..7 {
            let scale = left[n].norm().max(1.0);
            assert!(
                (left[n] - right[n]).norm() <= 1e-9 * scale,
                "knot {}: derivative {n} jumps {} → {}",
                leg + 1,
                left[n],
                right[n]
            );
        }
    }
}

#[test]
fn a_pinned_velocity_keeps_snap_continuous_and_is_met() {
    let mut knots = square();
    knots[2].velocity_m_s = Some(Vec3::new(-1.0, 1.5, 0.0));
    let spline = MinSnap::new(&knots);
    assert!((spline.reference(5.0).velocity_m_s - Vec3::new(-1.0, 1.5, 0.0)).norm() < 1e-12);
    for leg in 0..knots.len() - 2 {
        let (left, right) = (
            spline.leg_derivatives(leg, 1.0),
            spline.leg_derivatives(leg + 1, 0.0),
        );
        // Velocity pinned: stationarity in acceleration and jerk still holds (5th, 4th).
        for n in 0..6 {
            let scale = left[n].norm().max(1.0);
            assert!(
                (left[n] - right[n]).norm() <= 1e-9 * scale,
                "knot {}, order {n}",
                leg + 1
            );
        }
    }
    // And the 6th derivative does jump at the pinned knot (the condition it costs).
    let (left, right) = (
        spline.leg_derivatives(1, 1.0),
        spline.leg_derivatives(2, 0.0),
    );
    assert!((left[6] - right[6]).norm() > 1e-6);
}

#[test]
fn its_cost_is_the_snap_integral_and_below_the_stop_and_go_path() {
    let knots = square();
    let spline = MinSnap::new(&knots);
    let numeric = snap_integral(|t| spline.reference(t), 0.0, 12.0, 120_000);
    assert!(
        rel(numeric, spline.snap_cost()) < 1e-6,
        "{numeric} vs {}",
        spline.snap_cost()
    );
    let stops = Waypoints::new(
        knots[0].position_m,
        0.0,
        0.0,
        &knots
            .windows(2)
            .map(|w| Waypoint {
                position_m: w[1].position_m,
                yaw_rad: w[1].yaw_rad,
                duration_s: w[1].t_s - w[0].t_s,
            })
            .collect::<Vec<_>>(),
    );
    let stop_and_go = snap_integral(|t| stops.reference(t), 0.0, 12.0, 120_000);
    assert!(
        spline.snap_cost() < 0.9 * stop_and_go,
        "{} vs {stop_and_go}",
        spline.snap_cost()
    );
}

#[test]
fn a_sampled_copy_of_a_spline_is_the_spline() {
    let knots = square();
    let spline = MinSnap::new(&knots);
    // Every 0.05 s: the knots (whole seconds) are among the samples.
    let t_s: Vec<f64> = (0..=240).map(|k| k as f64 * 0.05).collect();
    let samples = SampledParams {
        position_m: t_s
            .iter()
            .map(|&t| spline.reference(t).position_m)
            .collect(),
        yaw_rad: t_s.iter().map(|&t| spline.reference(t).yaw_rad).collect(),
        t_s: t_s.clone(),
        velocity_m_s: None,
        acceleration_m_s2: None,
    };
    let copy = samples.build();
    for k in 0..=1200 {
        let t = k as f64 * 0.01;
        let (a, b) = (spline.reference(t), copy.reference(t));
        assert!((a.position_m - b.position_m).norm() < 1e-9, "t = {t}");
        assert!((a.velocity_m_s - b.velocity_m_s).norm() < 1e-8, "t = {t}");
        assert!((a.snap_m_s4 - b.snap_m_s4).norm() < 1e-5, "t = {t}");
    }
    // Flown: the same errors, to 1e-6 m.
    let fly = |planner: PlannerParams| {
        let mut parts = presets::report_tracking();
        parts.initial = InitialState::at_rest(knots[0].position_m);
        parts.planner = planner;
        parts.simulation.duration_s = 14.0;
        run_collect(&scenario(parts))
    };
    let waypoints = knots[1..]
        .iter()
        .zip(&knots)
        .map(|(k, before)| SnapWaypoint {
            position_m: k.position_m,
            yaw_rad: k.yaw_rad,
            duration_s: k.t_s - before.t_s,
            velocity_m_s: None,
            acceleration_m_s2: None,
        })
        .collect();
    let (a, samples_a) = fly(PlannerParams::MinSnap(MinSnapParams {
        waypoints,
        start_time_s: 0.0,
        refine_times: false,
        max_speed_m_s: None,
        max_acceleration_m_s2: None,
        time_scaling: false,
    }));
    let (b, samples_b) = fly(PlannerParams::Sampled(samples));
    assert!((a.metrics.position_error_max_m - b.metrics.position_error_max_m).abs() < 1e-6);
    assert!((a.metrics.position_error_rms_m - b.metrics.position_error_rms_m).abs() < 1e-6);
    for (x, y) in samples_a.iter().zip(&samples_b) {
        assert!((x.position_m - y.position_m).norm() < 1e-6);
    }
}

#[test]
fn refinement_keeps_the_total_and_lowers_the_cost() {
    // Legs of very different lengths, flown in equal times: badly allocated.
    let knots = vec![
        knot(0.0, [0.0, 0.0, -5.0], 0.0),
        knot(2.0, [0.5, 0.0, -5.0], 0.0),
        knot(4.0, [8.0, 0.0, -5.0], 0.0),
        knot(6.0, [8.0, 1.0, -5.0], 0.0),
        knot(8.0, [8.0, 9.0, -5.0], 0.0),
    ];
    let before = MinSnap::new(&knots).snap_cost();
    let durations = refine_durations(&knots);
    let total: f64 = durations.iter().sum();
    assert!((total - 8.0).abs() < 1e-9, "{durations:?}");
    let mut t = 0.0;
    let refined: Vec<Knot> = knots
        .iter()
        .enumerate()
        .map(|(i, k)| {
            if i > 0 {
                t += durations[i - 1];
            }
            Knot { t_s: t, ..*k }
        })
        .collect();
    let after = MinSnap::new(&refined).snap_cost();
    assert!(after < 0.7 * before, "{before} → {after}");
    // The long legs got longer.
    assert!(durations[1] > 2.0 && durations[3] > 2.0, "{durations:?}");
}

#[test]
fn time_scaling_meets_its_bounds_and_reports_what_it_cannot() {
    let knots = square();
    let peaks = MinSnap::new(&knots).peaks();
    let scaled = scale_to_bounds(&knots, Some(0.5 * peaks.speed_m_s), None).unwrap();
    let after = MinSnap::new(&scaled).peaks();
    assert!(after.speed_m_s <= 0.5 * peaks.speed_m_s * (1.0 + 1e-9));
    // Nothing pinned: one uniform stretch by 2, so the end is at 24 s.
    assert!((scaled.last().unwrap().t_s - 24.0).abs() < 1e-6);
    let scaled = scale_to_bounds(&knots, None, Some(0.25 * peaks.acceleration_m_s2)).unwrap();
    assert!(
        MinSnap::new(&scaled).peaks().acceleration_m_s2
            <= 0.25 * peaks.acceleration_m_s2 * (1.0 + 1e-9)
    );
    let mut pinned = knots.clone();
    pinned[1].velocity_m_s = Some(Vec3::new(3.0, 0.0, 0.0));
    assert!(scale_to_bounds(&pinned, Some(2.0), None).is_err());
    // Pinned at 3 m/s, the path overshoots it near the knot however slow the rest is
    // (3.93 m/s in the limit): 3.5 is unmet, 4.5 met.
    assert!(scale_to_bounds(&pinned, Some(3.5), None).is_err());
    let met = scale_to_bounds(&pinned, Some(4.5), None).unwrap();
    assert!(MinSnap::new(&met).peaks().speed_m_s <= 4.5 * (1.0 + 1e-6));
}

#[test]
fn the_peaks_sampled_per_leg_are_the_finely_sampled_ones() {
    let spline = MinSnap::new(&square());
    let peaks = spline.peaks();
    let fine = (0..=12 * 4096)
        .map(|k| spline.reference(k as f64 / 4096.0).velocity_m_s.norm())
        .fold(0.0, f64::max);
    assert!(
        rel(peaks.speed_m_s, fine) < 1e-3,
        "{} vs {fine}",
        peaks.speed_m_s
    );
}

fn min_snap(points: &[[f64; 3]]) -> PlannerParams {
    PlannerParams::MinSnap(MinSnapParams::through(points, 0.0, 2.0))
}

#[test]
fn bad_paths_are_refused_at_their_fields() {
    use PlannerField as F;
    let with = |planner: PlannerParams, ground: bool| {
        let mut parts = presets::report_tracking();
        parts.planner = planner;
        parts.ground = ground;
        problems(parts)
    };
    // Two identical consecutive waypoints, and a first one at the start.
    let found = with(min_snap(&[[2.0, 0.0, -5.0], [2.0, 0.0, -5.0]]), false);
    assert_eq!(
        found,
        vec![(Field::Planner(F::WaypointPoint(1)), Rule::RepeatsPoint)]
    );
    let found = with(min_snap(&[[1.0, -1.0, -5.0]]), false);
    assert_eq!(
        found,
        vec![(Field::Planner(F::WaypointPoint(0)), Rule::RepeatsPoint)]
    );
    // Below the ground, for every planner with points.
    let found = with(min_snap(&[[2.0, 0.0, 1.0]]), true);
    assert!(
        matches!(
            found[..],
            [(Field::Planner(F::WaypointPoint(0)), Rule::Inside { .. })]
        ),
        "{found:?}"
    );
    let mut poly7 = presets::report_tracking();
    poly7.ground = true;
    if let PlannerParams::RestToRest(r) = &mut poly7.planner {
        r.goal_m.z = 0.5;
    }
    let found = problems(poly7);
    assert!(
        matches!(
            found[..],
            [(Field::Planner(F::GoalPoint), Rule::Inside { .. })]
        ),
        "{found:?}"
    );
    // Samples: too few, not increasing, closer than a step, lists of other lengths.
    let sampled = |t_s: Vec<f64>, n_yaw: usize| {
        PlannerParams::Sampled(SampledParams {
            position_m: t_s.iter().map(|&t| Vec3::new(t, 0.0, -5.0)).collect(),
            yaw_rad: vec![0.0; n_yaw],
            t_s,
            velocity_m_s: None,
            acceleration_m_s2: None,
        })
    };
    let found = with(sampled(vec![0.0, 1.0, 2.0], 3), false);
    assert_eq!(
        found,
        vec![(Field::Planner(F::SampleTimes), Rule::TooFewSamples(4))]
    );
    let found = with(sampled(vec![0.0, 1.0, 1.0, 2.0], 4), false);
    assert_eq!(
        found,
        vec![(Field::Planner(F::SampleTime(2)), Rule::NotIncreasing)]
    );
    let found = with(sampled(vec![0.0, 1.0, 1.0001, 2.0], 4), false);
    assert_eq!(
        found,
        vec![(
            Field::Planner(F::SampleTime(2)),
            Rule::CloserThanStep(0.001)
        )]
    );
    let found = with(sampled(vec![0.0, 1.0, 2.0, 3.0], 3), false);
    assert_eq!(
        found,
        vec![(Field::Planner(F::SampleYaws), Rule::NotOnePerSample(4))]
    );
    // A pinned speed above the bound cannot be stretched away.
    let mut pinned = min_snap(&[[4.0, 0.0, -5.0], [8.0, 0.0, -5.0]]);
    if let PlannerParams::MinSnap(p) = &mut pinned {
        p.waypoints[0].velocity_m_s = Some(Vec3::new(3.0, 0.0, 0.0));
        p.max_speed_m_s = Some(2.0);
        p.time_scaling = true;
    }
    let found = with(pinned, false);
    assert!(
        matches!(
            found[..],
            [(
                Field::Planner(F::WaypointPinnedVelocity(0)),
                Rule::PinnedAboveBound { .. }
            )]
        ),
        "{found:?}"
    );
}

#[test]
fn a_bound_only_checked_is_an_event_and_the_run_goes_on() {
    let mut parts = presets::report_tracking();
    parts.initial = InitialState::at_rest(Vec3::new(0.0, 0.0, -5.0));
    parts.planner = min_snap(&[[4.0, 0.0, -5.0], [4.0, 4.0, -5.0]]);
    if let PlannerParams::MinSnap(p) = &mut parts.planner {
        p.max_speed_m_s = Some(1.0);
    }
    parts.simulation.duration_s = 6.0;
    let (summary, _) = run_collect(&scenario(parts));
    let first = summary.events.first().expect("an event");
    assert_eq!(first.kind.name(), "reference_exceeds_bounds");
    match first.kind {
        quadsim_core::EventKind::ReferenceExceedsBounds(p) => assert!(p.speed_m_s > 1.0),
        other => panic!("{other:?}"),
    }
}
