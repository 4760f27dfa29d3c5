//! The controller's model apart from the plant (`Parts::model`): a controller that
//! believes the wrong mass hovers off its reference by exactly the offset its own law
//! predicts (derived below for each controller), a model equal to the plant changes
//! nothing to the bit, and a believed rotor coefficient moves the allocation only.

use quadsim_core::control::*;
use quadsim_core::math::*;
use quadsim_core::presets;
use quadsim_core::*;

use crate::support::{hover_at_start, run_collect, scenario};

/// A hover at the report's start, for 30 s (the slowest closed-loop pole of the report's
/// gains, about −1 s⁻¹ for K_v = 8 and K_p = 60 … −8, has decayed by 1e-13 by then), the
/// plant 10 % heavier than the controller believes.
fn hover(controller: Controller, plant_mass_kg: f64, model_mass_kg: Option<f64>) -> Parts {
    let mut spec = hover_at_start(controller);
    spec.vehicle.mass_kg = plant_mass_kg;
    spec.model.mass_kg = model_mass_kg;
    spec.simulation.duration_s = 30.0;
    spec
}

/// The steady vertical error e_z = p_z − p_z,d (NED: positive is below the reference) at
/// the end of the hover.
fn steady_error_z_m(spec: Parts) -> f64 {
    let (summary, samples) = run_collect(&scenario(spec));
    assert_eq!(summary.outcome, Outcome::Completed);
    let last = samples.last().unwrap();
    // Settled: the last two seconds hold the same error to 1e-9 m.
    let earlier = samples.iter().find(|s| s.t_s >= last.t_s - 2.0).unwrap();
    assert!(
        (last.position_error_m.z - earlier.position_error_m.z).abs() < 1e-9,
        "not settled: {} then {}",
        earlier.position_error_m.z,
        last.position_error_m.z
    );
    assert!(last.position_error_m.xy().norm() < 1e-9);
    last.position_error_m.z
}

const MODEL_KG: f64 = 1.2;
const PLANT_KG: f64 = 1.32;
const G: f64 = 9.81;

/// Hierarchical (report §2) and passivity (its outer loop is the same): μ = −K_p e_p −
/// K_v e_v + a_d and u_T = m̂ ‖g e₃ − μ‖. Level and at rest, u_T = m̂ (g + K_p e_z); the
/// plant hovers when u_T = m g, so e_z = g (m/m̂ − 1)/K_p: 0.01635 m for K_p = 60. With
/// the model the plant itself, no offset.
#[test]
fn a_heavier_plant_sags_by_what_the_feedback_linearised_outer_loop_predicts() {
    let kp = 60.0;
    let predicted = G * (PLANT_KG / MODEL_KG - 1.0) / kp;
    let controllers = [
        presets::hierarchical(kp, 8.0, 60.0, 10.0),
        Controller::Passivity(PassivityController::new(PassivityGains::course())),
    ];
    for c in controllers {
        let name = c.name();
        let e_z = steady_error_z_m(hover(c.clone(), PLANT_KG, Some(MODEL_KG)));
        assert!(
            (e_z - predicted).abs() < 1e-9,
            "{name}: e_z {e_z} m, predicted {predicted} m"
        );
        assert!(e_z > 0.01, "{name}: the offset is not zero ({e_z} m)");
        // The controller that knows the truth holds the reference.
        let e_z = steady_error_z_m(hover(c, PLANT_KG, None));
        assert!(e_z.abs() < 1e-9, "{name}: omniscient e_z {e_z} m");
    }
}

/// Geometric (Lee et al. 2010): f = −(−k_x e_x − k_v e_v − m̂ g e₃ + m̂ a_d)·R e₃. Level and
/// at rest, f = k_x e_z + m̂ g; the plant hovers when f = m g, so e_z = (m − m̂) g / k_x:
/// 0.011772 m for k_x = 100 N/m (a gain in newtons: the offset does not scale with m̂).
#[test]
fn a_heavier_plant_sags_by_what_the_geometric_law_predicts() {
    let kx = presets::report_geometric_gains().kp.x;
    let predicted = (PLANT_KG - MODEL_KG) * G / kx;
    let e_z = steady_error_z_m(hover(presets::geometric_report(), PLANT_KG, Some(MODEL_KG)));
    assert!(
        (e_z - predicted).abs() < 1e-9,
        "e_z {e_z} m, predicted {predicted} m"
    );
    let e_z = steady_error_z_m(hover(presets::geometric_report(), PLANT_KG, None));
    assert!(e_z.abs() < 1e-9, "omniscient e_z {e_z} m");
}

/// A model that states the plant's own values is the plant: the same samples to the bit
/// as no model at all (the run loop hands the controller the believed vehicle either way).
#[test]
fn a_model_equal_to_the_plant_changes_nothing() {
    let mut with = presets::report_tracking();
    with.simulation.duration_s = 5.0;
    let without = with.clone();
    with.model = ModelParams {
        mass_kg: Some(with.vehicle.mass_kg),
        inertia_kg_m2: Some(with.vehicle.inertia_kg_m2),
        gravity_m_s2: Some(with.vehicle.gravity_m_s2),
        thrust_coefficient_n_s2: None,
        moment_coefficient_nm_s2: None,
    };
    let (a, sa) = run_collect(&scenario(with));
    let (b, sb) = run_collect(&scenario(without));
    assert_eq!(a, b);
    assert_eq!(sa, sb);
}

/// With rotors, an allocation that believes a 10 % weaker thrust coefficient commands
/// speeds √1.1 too high: the rotors then give 1.1 × the thrust the controller asked for,
/// and the hover settles where the controller asks for 1/1.1 of the weight, the
/// hierarchical offset with m/m̂ = 1/1.1 (above the reference: e_z < 0).
#[test]
fn a_believed_thrust_coefficient_moves_the_allocation_only() {
    let rotors = presets::report_rotors(None);
    let k_f = rotors.params.thrust_coefficient_n_s2;
    let kp = 60.0;
    let mut spec = hover(presets::hierarchical(kp, 8.0, 60.0, 10.0), MODEL_KG, None);
    spec.rotors = Some(rotors);
    spec.model.thrust_coefficient_n_s2 = Some(k_f / 1.1);
    let predicted = G * (1.0 / 1.1 - 1.0) / kp;
    let e_z = steady_error_z_m(spec);
    assert!(
        (e_z - predicted).abs() < 1e-7,
        "e_z {e_z} m, predicted {predicted} m"
    );
    assert!(e_z < -0.005);
}

/// A model's values are checked as the vehicle's are, at the model's own fields, and a
/// rotor coefficient needs rotors.
#[test]
fn a_model_is_checked_as_the_vehicle_is() {
    let mut spec = presets::report_tracking();
    spec.model = ModelParams {
        mass_kg: Some(0.0),
        inertia_kg_m2: Some(Mat3::from_diagonal(&Vec3::new(1.0, -1.0, 1.0))),
        gravity_m_s2: Some(f64::NAN),
        thrust_coefficient_n_s2: Some(1e-5),
        moment_coefficient_nm_s2: None,
    };
    let Err(e) = Scenario::new(spec, &ResourceLimits::default()) else {
        panic!("an impossible model was accepted")
    };
    let fields: Vec<Field> = e.problems.iter().map(|p| p.field).collect();
    assert_eq!(
        fields,
        [
            Field::Model(ModelField::Mass),
            Field::Model(ModelField::Gravity),
            Field::Model(ModelField::Inertia),
            Field::Model(ModelField::ThrustCoefficient),
        ]
    );
    assert!(e.problems.iter().any(|p| p.rule == Rule::NeedsRotors));
}
