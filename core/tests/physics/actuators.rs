//! Rotors and motors in the loop: without lag and inside the limits the report's runs are
//! the ideal model's to rounding; a hover spins every rotor at √(mg / (4 k_f)); motor lag
//! converges to the ideal model at first order as its time constants go to zero; speed
//! limits that bite are timed as rotor saturation.

use quadsim_core::rotor::{MotorLag, RotorSet};
use quadsim_core::{Parts, PlannerParams, RestToRestParams, presets};

use crate::support::{run_collect, scenario};

/// The report's model's test rotors ([`presets::report_rotors`]) with `motor` and a speed
/// limit.
fn rotors(motor: Option<MotorLag>, speed_max_rad_s: f64) -> RotorSet {
    let mut r = presets::report_rotors(motor);
    r.params.speed_max_rad_s = speed_max_rad_s;
    r
}

fn with_rotors(mut parts: Parts, r: RotorSet) -> Parts {
    parts.rotors = Some(r);
    parts
}

fn report_2() -> Parts {
    let mut p = presets::report_tracking();
    p.controller = presets::hierarchical(60.0, 8.0, 60.0, 10.0);
    p.simulation.duration_s = 25.0;
    p
}

fn largest_gap(a: &[quadsim_core::Sample], b: &[quadsim_core::Sample]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x.position_m - y.position_m).norm())
        .fold(0.0, f64::max)
}

#[test]
fn rotors_without_lag_fly_the_ideal_model() {
    for parts in [report_2(), {
        let mut p = presets::report_tracking();
        p.controller = presets::geometric_report();
        p.simulation.duration_s = 25.0;
        p
    }] {
        let (ideal_summary, ideal) = run_collect(&scenario(parts.clone()));
        let (summary, flown) = run_collect(&scenario(with_rotors(parts, rotors(None, 1500.0))));
        assert_eq!(summary.outcome, ideal_summary.outcome);
        let gap = largest_gap(&ideal, &flown);
        assert!(gap < 1e-9, "{gap}");
        assert_eq!(summary.metrics.rotor_saturation_time_s, Some(0.0));
        assert_eq!(ideal_summary.metrics.rotor_saturation_time_s, None);
        let r = flown[100].rotors.unwrap();
        let same = |a: &f64, b: &f64| a.to_bits() == b.to_bits();
        assert!(
            r.speeds_rad_s
                .iter()
                .zip(&r.commands_rad_s)
                .all(|(a, b)| same(a, b))
        );
        assert!(r.speeds_rad_s[..4].iter().all(|w| *w > 400.0 && *w < 700.0));
        assert!(r.speeds_rad_s[4..].iter().all(|w| *w == 0.0));
        assert!(ideal[100].rotors.is_none());
    }
}

#[test]
fn a_hover_spins_every_rotor_at_the_square_root_of_mg_over_4_kf() {
    let mut p = report_2();
    let start = p.initial.position_m;
    p.planner = PlannerParams::RestToRest(RestToRestParams {
        goal_m: start,
        goal_yaw_rad: 0.0,
        arrival_time_s: 5.0,
        start_time_s: 0.0,
    });
    p.simulation.duration_s = 5.0;
    let m = p.vehicle.mass_kg * p.vehicle.gravity_m_s2;
    let lag = MotorLag {
        rise_s: 0.02,
        fall_s: 0.04,
    };
    let (_, samples) = run_collect(&scenario(with_rotors(p, rotors(Some(lag), 1500.0))));
    let hover = (m / (4.0 * 1e-5)).sqrt();
    let last = samples.last().unwrap().rotors.unwrap();
    for i in 0..4 {
        assert!(
            (last.speeds_rad_s[i] - hover).abs() < 1e-9 * hover,
            "{last:?}"
        );
        assert!((last.commands_rad_s[i] - hover).abs() < 1e-9 * hover);
    }
}

/// Lag converges to no lag at first order: halving both time constants halves the
/// largest position gap to the ideal run (report-2's move, 25 s).
#[test]
fn motor_lag_converges_to_the_ideal_model_at_first_order() {
    let (_, ideal) = run_collect(&scenario(report_2()));
    let gaps: Vec<f64> = [8e-3, 4e-3, 2e-3, 1e-3]
        .iter()
        .map(|&tau| {
            let lag = MotorLag {
                rise_s: tau,
                fall_s: 2.0 * tau,
            };
            let (_, flown) = run_collect(&scenario(with_rotors(
                report_2(),
                rotors(Some(lag), 1500.0),
            )));
            largest_gap(&ideal, &flown)
        })
        .collect();
    for w in gaps.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((0.8..1.2).contains(&order), "order {order}: {gaps:?}");
    }
    assert!(gaps[0] > 1e-6, "the lag must show: {gaps:?}");
}

/// A top speed 5 % above the hover speed cannot climb the report's move without giving
/// something up: the allocation saturates for part of the run, and that time is the metric.
#[test]
fn speed_limits_that_bite_are_timed_as_rotor_saturation() {
    let p = report_2();
    let hover = (p.vehicle.mass_kg * p.vehicle.gravity_m_s2 / 4e-5).sqrt();
    let (summary, samples) = run_collect(&scenario(with_rotors(p, rotors(None, 1.05 * hover))));
    let t = summary.metrics.rotor_saturation_time_s.unwrap();
    assert!(t > 0.1 && t < 25.0, "{t}");
    let top = samples
        .iter()
        .flat_map(|s| s.rotors.unwrap().speeds_rad_s[..4].to_vec())
        .fold(0.0, f64::max);
    assert!(top <= 1.05 * hover * (1.0 + 1e-12), "{top}");
    assert!(
        (top - 1.05 * hover).abs() < 1e-6 * hover,
        "a rotor reaches its limit: {top}"
    );
}

#[test]
fn bad_rotors_are_reported_per_field() {
    let mut bad = rotors(
        Some(MotorLag {
            rise_s: -1.0,
            fall_s: 0.01,
        }),
        5.0,
    );
    bad.params.speed_min_rad_s = 10.0;
    bad.params.thrust_coefficient_n_s2 = 0.0;
    let e = quadsim_core::Scenario::new(
        with_rotors(report_2(), bad),
        &quadsim_core::ResourceLimits::default(),
    )
    .unwrap_err();
    use quadsim_core::check::Other;
    use quadsim_core::{Field, Rule, VehicleField as V};
    let found: Vec<(Field, Rule)> = e
        .problems
        .iter()
        .map(|p| (p.field, p.rule.clone()))
        .collect();
    assert_eq!(
        found,
        [
            (Field::Vehicle(V::RotorThrustCoefficient), Rule::NotPositive),
            (
                Field::Vehicle(V::RotorSpeedMax),
                Rule::NotAbove(Other::MinimumSpeed)
            ),
            (Field::Vehicle(V::MotorRise), Rule::Negative),
        ]
    );
    let mut line = rotors(None, 1500.0);
    for r in &mut line.params.rotors {
        r.position_m.y = 0.0;
    }
    let e = quadsim_core::Scenario::new(
        with_rotors(report_2(), line),
        &quadsim_core::ResourceLimits::default(),
    )
    .unwrap_err();
    assert_eq!(e.problems.len(), 1);
    assert_eq!(e.problems[0].field, Field::Vehicle(V::Rotors));
    assert_eq!(e.problems[0].rule, Rule::RotorLayout);
}
