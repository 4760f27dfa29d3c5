//! The report's experiments reproduced (report §3–§5), as qualitative checks with explicit
//! bounds. The root package's golden tests pin the same runs from `scenarios/*.json`.

use quadsim_core::plan::EscapeStrategy;
use quadsim_core::{EventKind, Outcome, presets};

use crate::support::{run_collect, scenario};

fn error_at(samples: &[quadsim_core::Sample], t: f64) -> f64 {
    samples
        .iter()
        .find(|s| (s.t_s - t).abs() < 1e-9)
        .map(|s| s.position_error_m.norm())
        .unwrap()
}

/// (1) Low gains converge: the error falls by orders of magnitude between 20 s and 50 s.
#[test]
fn low_gains_converge_by_orders_of_magnitude() {
    let (summary, samples) = run_collect(&scenario(presets::report_tracking()));
    assert_eq!(summary.outcome, Outcome::Completed);
    let (e20, e50) = (error_at(&samples, 20.0), error_at(&samples, 50.0));
    assert!(e20 < 1e-4, "e(20 s) = {e20:e}");
    assert!(e50 < e20 * 1e-2, "e(20 s) = {e20:e}, e(50 s) = {e50:e}");
    assert!(summary.metrics.settling_time_1e5_s.is_some());
}

/// (2) With the high gains the hierarchical and geometric controllers track alike.
#[test]
fn high_gain_hierarchical_tracks_like_geometric() {
    let mut h = presets::report_tracking();
    h.controller = presets::hierarchical(60.0, 8.0, 60.0, 10.0);
    let mut g = presets::report_tracking();
    g.controller = presets::geometric_report();
    let (sh, xh) = run_collect(&scenario(h));
    let (sg, xg) = run_collect(&scenario(g));
    assert!(sh.metrics.position_error_max_m < 1e-6 && sg.metrics.position_error_max_m < 1e-6);
    let thrust_gap = xh
        .iter()
        .zip(&xg)
        .map(|(a, b)| (a.thrust_n - b.thrust_n).abs())
        .fold(0.0, f64::max);
    let torque_gap = xh
        .iter()
        .zip(&xg)
        .map(|(a, b)| (a.torque_nm - b.torque_nm).norm())
        .fold(0.0, f64::max);
    assert!(thrust_gap < 1e-4, "thrust differs by {thrust_gap:e} N");
    assert!(torque_gap < 1e-3, "torque differs by {torque_gap:e} N·m");
}

/// (5, 6) APF goes round the cylinder to the goal with positive clearance; the repulsion
/// acts only in a window in the middle of the flight.
#[test]
fn apf_reaches_the_goal_round_the_cylinder() {
    for controller in [
        presets::hierarchical(30.0, 5.0, 30.0, 7.0),
        presets::geometric_report(),
    ] {
        let mut spec = presets::report_apf(0.0, EscapeStrategy::None);
        spec.controller = controller;
        let (summary, samples) = run_collect(&scenario(spec));
        assert_eq!(summary.outcome, Outcome::GoalReached);
        let clearance = summary.metrics.min_clearance_m.unwrap();
        assert!(clearance > 0.3, "clearance {clearance}");
        let active: Vec<f64> = samples
            .iter()
            .filter(|s| s.apf_repulsive.norm() > 0.0)
            .map(|s| s.t_s)
            .collect();
        let (first, last) = (active[0], *active.last().unwrap());
        assert!(
            first > 0.5 && last < 30.0 && last - first > 5.0,
            "repulsion from {first} to {last} s"
        );
        assert!(
            samples.iter().any(|s| s.position_m.y < -2.5),
            "must go round on the −y side"
        );
        let t_goal = summary.metrics.goal_reached_time_s.unwrap();
        assert!((20.0..40.0).contains(&t_goal), "goal at {t_goal} s");
    }
}

/// (7) The cylinder on the start–goal line traps the field in front of it, far from the
/// goal; the run ends `stuck` instead of hanging (prior-art bug 12).
#[test]
fn the_trap_stalls_in_front_of_the_cylinder() {
    let (summary, samples) =
        run_collect(&scenario(presets::report_apf(-1.0, EscapeStrategy::None)));
    assert_eq!(summary.outcome, Outcome::Stuck);
    let at = summary.events.iter().find_map(|e| match e.kind {
        EventKind::LocalMinimum(p) => Some((e.t_s, p)),
        _ => None,
    });
    let (t, p) = at.expect("a local_minimum event");
    assert!(
        p.x < 8.0 - 2.5 && p.x > 3.0 && (p.y + 1.0).abs() < 1e-9,
        "stalled at {p}"
    );
    assert!((19.0 - p.x) > 10.0);
    assert!(t < 20.0 && summary.end_time_s < 20.0);
    let last = samples.last().unwrap();
    assert!(last.min_clearance_m.unwrap() > 0.0);
}

/// (8) Both escapes bring the trapped run to the goal without touching the cylinder.
#[test]
fn escapes_reach_the_goal_without_touching_the_cylinder() {
    for escape in [
        EscapeStrategy::Tangential {
            gain: 1.0,
            max_attempts: 5,
        },
        EscapeStrategy::RandomWalk {
            duration_s: 3.0,
            speed_m_s: 1.0,
            max_attempts: 5,
        },
    ] {
        let mut spec = presets::report_apf(-1.0, escape);
        spec.simulation.duration_s = 60.0;
        let (summary, _) = run_collect(&scenario(spec));
        assert_eq!(summary.outcome, Outcome::GoalReached, "{escape:?}");
        assert!(summary.metrics.min_clearance_m.unwrap() > 0.3);
        assert!(
            summary
                .events
                .iter()
                .any(|e| matches!(e.kind, EventKind::EscapeStarted(_)))
        );
    }
}
