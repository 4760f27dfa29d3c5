//! Ground effect: each factor is its formula inside the domain, faded out continuously
//! (with its slope) above it to 1, held below the lowest height, capped, and falling with
//! height; a hover where the fade begins is steady.

use proptest::prelude::*;
use quadsim_core::ground_effect::{
    CeilingEffect, FADE_END_RADII, GroundEffect, MAX_FACTOR, MAX_HEIGHT_RADII, MIN_HEIGHT_RADII,
};

const R: f64 = 0.1;
const D: f64 = 0.24;

fn single() -> GroundEffect {
    GroundEffect::SingleRotor { radius_m: R }
}

fn multi(spacing_m: f64) -> GroundEffect {
    GroundEffect::Multirotor {
        radius_m: R,
        spacing_m,
    }
}

/// The formulas written out again from the module doc's references.
fn cheeseman_bennett(z: f64) -> f64 {
    1.0 / (1.0 - (R / (4.0 * z)) * (R / (4.0 * z)))
}

fn image_model(z: f64, d: f64) -> f64 {
    let a = (R / (4.0 * z)).powi(2);
    let b = z * R * R / (d * d + 4.0 * z * z).powf(1.5);
    let c = z * R * R / (2.0 * (2.0 * d * d + 4.0 * z * z).powf(1.5));
    1.0 / (1.0 - a - b - c)
}

#[test]
fn each_factor_is_its_formula_inside_the_domain() {
    for z in [0.05, 0.07, 0.1, 0.15, 0.2] {
        assert!(
            (single().factor(z) - cheeseman_bennett(z)).abs() < 1e-12,
            "{z}"
        );
        assert!(
            (multi(D).factor(z) - image_model(z, D)).abs() < 1e-12,
            "{z}"
        );
    }
    // One rotor radius up: 1 / (1 − 1/16).
    assert!((single().factor(R) - 16.0 / 15.0).abs() < 1e-12);
    // The neighbours add to the own image.
    assert!(multi(D).factor(R) > single().factor(R));
}

#[test]
fn outside_the_domain_there_is_no_ground_effect() {
    for g in [single(), multi(D)] {
        assert_eq!(g.factor(FADE_END_RADII * R).to_bits(), 1.0f64.to_bits());
        assert_eq!(g.factor(5.0).to_bits(), 1.0f64.to_bits());
        assert_eq!(g.factor(0.0).to_bits(), 1.0f64.to_bits());
        assert_eq!(g.factor(-1.0).to_bits(), 1.0f64.to_bits());
        assert_eq!(g.factor(f64::NAN).to_bits(), 1.0f64.to_bits());
    }
}

#[test]
fn below_the_lowest_height_the_factor_holds_and_it_is_capped() {
    let lowest = MIN_HEIGHT_RADII * R;
    for g in [single(), multi(D)] {
        let at = g.factor(lowest);
        for z in [lowest * 0.9, lowest * 0.5, R / 4.0, 1e-6] {
            assert_eq!(g.factor(z).to_bits(), at.to_bits(), "{z}");
        }
    }
    assert!((single().factor(lowest) - 4.0 / 3.0).abs() < 1e-12);
    // Rotors almost touching: the image model's denominator falls below 1/2, the cap holds.
    assert!(image_model(lowest, 0.01) > MAX_FACTOR || image_model(lowest, 0.01) < 0.0);
    assert_eq!(multi(0.01).factor(lowest).to_bits(), MAX_FACTOR.to_bits());
}

proptest! {
    /// Higher is weaker: the factor falls (weakly) with height and stays in [1, cap].
    #[test]
    fn the_factor_falls_with_height(z in 0.0..0.3f64, dz in 0.0..0.1f64, d in 0.15..0.6f64) {
        for g in [single(), multi(d)] {
            let (a, b) = (g.factor(z), g.factor(z + dz));
            prop_assert!(b <= a + 1e-12, "{a} then {b}");
            prop_assert!((1.0..=MAX_FACTOR).contains(&a));
        }
    }
}

/// The Hummingbird preset hovering at NED z `at_z_m` with its rotors changed by `change`,
/// the report's high hierarchical gains, for 6 s: the rotors' thrust out of ground and
/// ceiling effect over the weight once settled, and the z it settled at (within 2 cm of
/// `at_z_m`: the PD loops hold the extra thrust with a small height error).
fn hover_hummingbird(
    at_z_m: f64,
    change: impl FnOnce(&mut quadsim_core::rotor::RotorSet),
) -> (f64, f64) {
    use quadsim_core::{
        Airframe, InitialState, Parts, PlannerParams, RestToRestParams, Vec3, presets,
    };
    let p = Airframe::Hummingbird.params();
    let mut rotors = p.rotors.unwrap();
    change(&mut rotors);
    let start = Vec3::new(0.0, 0.0, at_z_m);
    let weight = p.vehicle.hover_thrust_n();
    let mut parts = Parts {
        name: "hover".into(),
        vehicle: p.vehicle,
        initial: InitialState::at_rest(start),
        planner: PlannerParams::RestToRest(RestToRestParams {
            goal_m: start,
            goal_yaw_rad: 0.0,
            arrival_time_s: 1.0,
            start_time_s: 0.0,
        }),
        rotors: Some(rotors),
        controller: presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        ..presets::report_tracking()
    };
    parts.simulation.duration_s = 6.0;
    let (_, samples) = crate::support::run_collect(&crate::support::scenario(parts));
    let last = samples.last().unwrap();
    let previous = &samples[samples.len() - 2];
    assert!(
        (last.position_m - previous.position_m).norm() < 1e-9,
        "settled"
    );
    assert!(
        (last.position_m - start).norm() < 2e-2,
        "{}",
        last.position_m
    );
    (last.thrust_n / weight, last.position_m.z)
}

/// The Hummingbird preset hovering 12 cm over the ground (hubs at the centre's height):
/// the rotors' thrust out of ground effect settles at m g / factor, the factor at the
/// height the vehicle settles at; 2 m up the same hover takes m g.
#[test]
fn a_hover_near_the_ground_needs_less_thrust_by_the_factor() {
    let hover = |height_m: f64, g: GroundEffect| {
        let (thrust, z) = hover_hummingbird(-height_m, |r| r.ground_effect = Some(g));
        (thrust, -z)
    };
    for g in [
        GroundEffect::SingleRotor { radius_m: 0.1 },
        GroundEffect::Multirotor {
            radius_m: 0.1,
            spacing_m: 0.17 * std::f64::consts::SQRT_2,
        },
    ] {
        let (near, height) = hover(0.12, g);
        let factor = g.factor(height);
        assert!(factor > 1.01, "{g:?}: {factor}");
        assert!(
            (near * factor - 1.0).abs() < 1e-6,
            "{g:?}: {near} vs 1/{factor}"
        );
        let (high, height) = hover(2.0, g);
        assert!(
            (high - 1.0).abs() < 1e-9 && (height - 2.0).abs() < 1e-9,
            "{g:?}: {high}"
        );
    }
}

/// Each factor (ground, one rotor or several, and ceiling) is continuous in height and so
/// is its slope: no step where the formula's domain ends (at 2 R Cheeseman–Bennett is
/// still 1.016), a smooth fade to exactly 1 at 3 R. Checked by one-sided differences at
/// both ends of the fade, and no jump anywhere on a fine grid beyond what the slope allows.
#[test]
fn the_factor_and_its_slope_are_continuous_in_height() {
    let ceiling = CeilingEffect {
        radius_m: R,
        ceiling_z_m: 0.0,
    };
    // Every factor as a function of the distance to its plane, m.
    type Factor = Box<dyn Fn(f64) -> f64>;
    let factors: [(&str, Factor); 3] = [
        ("single", Box::new(|z| single().factor(z))),
        ("multi", Box::new(|z| multi(D).factor(z))),
        ("ceiling", Box::new(move |h| ceiling.factor(h))),
    ];
    let h = 1e-7;
    for (name, f) in &factors {
        // At 2 R the factor is the formula's, slope and all.
        let at = MAX_HEIGHT_RADII * R;
        assert!(f(at) > 1.005, "{name}: {}", f(at));
        for end in [MAX_HEIGHT_RADII * R, FADE_END_RADII * R] {
            let below = (f(end) - f(end - h)) / h;
            let above = (f(end + h) - f(end)) / h;
            assert!(
                (f(end + h) - f(end - h)).abs() < 1e-6,
                "{name}: a step at {end} m"
            );
            assert!(
                (below - above).abs() < 1e-3 * below.abs().max(1e-3),
                "{name}: slope {below} then {above} at {end} m"
            );
        }
        assert_eq!(f(FADE_END_RADII * R).to_bits(), 1.0f64.to_bits());
        // Nowhere between 0.6 R and 4 R a jump larger than the steepest slope allows
        // (Cheeseman–Bennett's at 0.6 R: F² 2 (R/4z)²/z ≈ 8.5 /m; the image model's with
        // its neighbours under 20 /m).
        let dz = 1e-5;
        let mut z = 0.6 * R;
        while z < 4.0 * R {
            assert!(
                (f(z + dz) - f(z)).abs() < 20.0 * dz,
                "{name}: a jump at {z} m"
            );
            z += dz;
        }
    }
}

/// The ceiling factor is its formula between 0.5 R and 2 R below the ceiling, held below
/// 0.5 R, fading to 1 by 3 R, 1 at or above the ceiling, and falls with the distance.
#[test]
fn the_ceiling_factor_is_its_formula_inside_its_domain() {
    let c = CeilingEffect {
        radius_m: R,
        ceiling_z_m: -3.0,
    };
    let formula = |h_radii: f64| 0.5 + 0.5 * (1.0 + 1.0 / (8.0 * h_radii * h_radii)).sqrt();
    for h in [0.5, 0.7, 1.0, 1.5, 1.99] {
        let f = c.factor(-3.0 + h * R);
        assert!((f - formula(h)).abs() < 1e-15, "{h}: {f}");
    }
    assert_eq!(c.factor(-3.0 + 0.2 * R).to_bits(), formula(0.5).to_bits());
    for none in [-3.0 + 3.0 * R, -3.0, -3.5, f64::NAN] {
        assert_eq!(c.factor(none).to_bits(), 1.0_f64.to_bits(), "{none}");
    }
    let mut last = f64::INFINITY;
    for k in 0..=30 {
        let f = c.factor(-3.0 + (0.5 + 0.05 * f64::from(k)) * R);
        assert!(f <= last, "{k}");
        last = f;
    }
}

/// A hover with the hubs where the formula's domain ends (2 R over the ground), where
/// the factor used to step from 1.016 to 1: it settles (the helper's 1e-9 m between the
/// last samples), at the thrust the factor there asks for.
#[test]
fn a_hover_where_the_fade_begins_is_steady() {
    let g = GroundEffect::SingleRotor { radius_m: 0.1 };
    let (thrust, z) = hover_hummingbird(-MAX_HEIGHT_RADII * 0.1, |r| r.ground_effect = Some(g));
    let factor = g.factor(-z);
    assert!(factor > 1.005, "{factor}");
    assert!(
        (thrust * factor - 1.0).abs() < 1e-6,
        "{thrust} vs 1/{factor}"
    );
}

/// The Hummingbird hovering 12 cm under a ceiling: the rotors' thrust out of the effect
/// settles at m g / factor at the distance it settles at.
#[test]
fn a_hover_under_a_ceiling_needs_less_thrust_by_the_factor() {
    let ceiling = CeilingEffect {
        radius_m: 0.1,
        ceiling_z_m: -2.12,
    };
    let (thrust, z) = hover_hummingbird(-2.0, |r| r.ceiling_effect = Some(ceiling));
    let factor = ceiling.factor(z);
    assert!(factor > 1.01, "{factor}");
    assert!((thrust * factor - 1.0).abs() < 1e-6);
}
