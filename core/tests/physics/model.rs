//! The controller's model apart from the plant (`Parts::model`): a controller that
//! believes the wrong mass hovers off its reference by exactly the offset its own law
//! predicts (derived below for each controller), a model equal to the plant changes
//! nothing to the bit, and a believed rotor coefficient or arm layout moves the
//! allocation only.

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
        rotors: None,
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
        rotors: None,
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

/// The steady attitude error (rad, roll) of a hover with rotors against a constant body
/// roll torque, the allocation believing the X layout's arm `model_arm_m` (the plant's is
/// 0.2 m), and the roll torque the rotors then give (N·m).
fn steady_roll_error(controller: Controller, model_arm_m: Option<f64>) -> (f64, f64) {
    let mut spec = hover_at_start(controller);
    spec.rotors = Some(presets::report_rotors(None));
    spec.model.rotors = model_arm_m.map(|l| rotor::Layout::X.rotors(l).to_vec());
    spec.disturbances.wrenches = vec![WrenchProfile::constant(
        Frame::Body,
        Vec3::zeros(),
        Vec3::new(DISTURBING_ROLL_NM, 0.0, 0.0),
    )];
    spec.simulation.duration_s = 30.0;
    let (summary, samples) = run_collect(&scenario(spec));
    assert_eq!(summary.outcome, Outcome::Completed);
    let last = samples.last().unwrap();
    let earlier = samples.iter().find(|s| s.t_s >= last.t_s - 2.0).unwrap();
    assert!(
        (last.attitude_error_rad.x - earlier.attitude_error_rad.x).abs() < 1e-12,
        "not settled"
    );
    (last.attitude_error_rad.x, last.torque_nm.x)
}

const DISTURBING_ROLL_NM: f64 = 0.05;

/// An arm believed longer than it is: for a demanded torque τ the allocation asks for the
/// differential thrust of τ/l̂, and an X layout's rotors at arm l give τ l/l̂ (the roll and
/// pitch rows of its mixer scale with the arm; thrust and yaw do not). At rest the rotors
/// must cancel the disturbing torque d, so the controller demands d l̂/l, and since each
/// controller's torque at rest is proportional to its attitude error (hierarchical:
/// J K_ηp e_η; geometric: k_R e_R; passivity likewise), the steady error grows by l̂/l
/// exactly. The torque the plant's rotors give stays −d either way.
#[test]
fn a_believed_arm_length_scales_the_steady_attitude_error_by_its_ratio() {
    let ratio = 1.25;
    for c in [
        presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        presets::geometric_report(),
        Controller::Passivity(PassivityController::new(PassivityGains::course())),
    ] {
        let name = c.name();
        let (e_true, tau_true) = steady_roll_error(c.clone(), None);
        let (e_same, _) = steady_roll_error(c.clone(), Some(0.2));
        let (e_long, tau_long) = steady_roll_error(c, Some(0.2 * ratio));
        assert!(
            e_true.abs() > 1e-4,
            "{name}: no steady error ({e_true} rad)"
        );
        // The plant's own layout believed: the same allocation (to rounding).
        assert!(
            (e_same - e_true).abs() < 1e-12,
            "{name}: {e_same} vs {e_true}"
        );
        assert!(
            (e_long / e_true - ratio).abs() < 1e-6,
            "{name}: error ratio {} (predicted {ratio})",
            e_long / e_true
        );
        for tau in [tau_true, tau_long] {
            assert!(
                (tau + DISTURBING_ROLL_NM).abs() < 1e-9,
                "{name}: rotors' roll torque {tau} N·m"
            );
        }
    }
}

/// A believed layout is the model's to check: it needs rotors, as many as the plant's,
/// finite hubs, and a mixer it can invert (every hub on one line cannot roll).
#[test]
fn a_believed_layout_is_checked_at_the_model() {
    let problems = |rotors: Option<rotor::RotorSet>, layout: Vec<rotor::Rotor>| {
        let mut spec = presets::report_tracking();
        spec.rotors = rotors;
        spec.model.rotors = Some(layout);
        crate::support::problems(spec)
    };
    let x = || rotor::Layout::X.rotors(0.2).to_vec();
    assert_eq!(
        problems(None, x()),
        vec![(Field::Model(ModelField::Layout), Rule::NeedsRotors)]
    );
    let rotors = Some(presets::report_rotors(None));
    assert_eq!(
        problems(rotors.clone(), x()[..3].to_vec()),
        vec![(Field::Model(ModelField::Layout), Rule::RotorCountOfPlant(4))]
    );
    let mut far = x();
    far[2].position_m.y = f64::INFINITY;
    assert_eq!(
        problems(rotors.clone(), far)[0].0,
        Field::Model(ModelField::RotorPosition(2, 1))
    );
    let mut in_line = x();
    for r in &mut in_line {
        r.position_m.y = 0.0;
    }
    assert_eq!(
        problems(rotors.clone(), in_line),
        vec![(Field::Model(ModelField::Layout), Rule::RotorLayout)]
    );
    assert!(problems(rotors, x()).is_empty());
}
