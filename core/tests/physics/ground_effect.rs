//! Ground effect: each factor is its formula inside the domain, 1 outside it, held below
//! the lowest height, capped, and falling with height.

use proptest::prelude::*;
use quadsim_core::ground_effect::{GroundEffect, MAX_FACTOR, MAX_HEIGHT_RADII, MIN_HEIGHT_RADII};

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
        assert_eq!(
            g.factor(MAX_HEIGHT_RADII * R * 1.0001).to_bits(),
            1.0f64.to_bits()
        );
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
