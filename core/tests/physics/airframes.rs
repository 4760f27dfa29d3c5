//! The vehicle presets: each one's rotors make a mixer, give a pure thrust at equal speeds
//! (their layouts are balanced), hover inside their speed limits at √(mg / (n k_f)), and
//! hold a hover in closed loop with the report's hierarchical gains, whose units are
//! accelerations and so carry over from the 1.2 kg model unchanged.

use quadsim_core::rotor::{MAX_ROTORS, Mixer};
use quadsim_core::{Airframe, InitialState, Parts, PlannerParams, RestToRestParams, Vec3, presets};

use crate::support::{run_collect, scenario};

#[test]
fn every_preset_with_rotors_is_balanced_and_can_hover() {
    for a in Airframe::ALL {
        let p = a.params();
        let Some(r) = &p.rotors else {
            assert_eq!(a, Airframe::Report, "only the report's model is ideal");
            continue;
        };
        let mixer = Mixer::new(&r.params).expect("a preset's rotors make a mixer");
        let n = r.params.rotors.len();
        let weight = p.vehicle.hover_thrust_n();
        let hover = (weight / (n as f64 * r.params.thrust_coefficient_n_s2)).sqrt();
        let mut speeds = [0.0; MAX_ROTORS];
        speeds[..n].fill(hover);
        let (thrust, torque) = mixer.wrench(&speeds);
        assert!(
            (thrust - weight).abs() < 1e-12 * weight,
            "{a:?}: {thrust} vs {weight}"
        );
        assert!(torque.norm() < 1e-12 * weight, "{a:?}: {torque}");
        // Room to climb and to steer: at least 1.5 times the weight at full speed.
        assert!(
            hover * hover * 1.5 < r.params.speed_max_rad_s.powi(2),
            "{a:?}: hover {hover}"
        );
        let allocated = mixer.allocate(weight, &Vec3::zeros());
        assert!(!allocated.saturated, "{a:?}");
        for w in &allocated.speeds_rad_s[..n] {
            assert!((w - hover).abs() < 1e-9 * hover, "{a:?}: {w} vs {hover}");
        }
    }
}

/// The report's hierarchical gains (60, 8, 60, 10) run k times slower: (K_p/k², K_v/k,
/// K_ηp/k², K_ηv/k) is the same closed loop with time stretched by k.
fn report_gains_slowed(k: f64) -> quadsim_core::Controller {
    presets::hierarchical(60.0 / (k * k), 8.0 / k, 60.0 / (k * k), 10.0 / k)
}

/// A hover 5 cm and 0.05 rad off its point, for 8 s: the final miss, the final attitude
/// and the rotor saturation time.
fn hover(a: Airframe, controller: quadsim_core::Controller) -> (f64, f64, Option<f64>) {
    let p = a.params();
    let start = Vec3::new(0.0, 0.0, -2.0);
    let mut initial = InitialState::at_rest(start);
    initial.position_m += Vec3::new(0.05, -0.05, 0.05);
    initial.euler_rad = Vec3::new(0.05, -0.05, 0.0);
    let mut parts = Parts {
        name: format!("hover-{a:?}"),
        vehicle: p.vehicle,
        initial,
        planner: PlannerParams::RestToRest(RestToRestParams {
            goal_m: start,
            goal_yaw_rad: 0.0,
            arrival_time_s: 1.0,
            start_time_s: 0.0,
        }),
        rotors: p.rotors,
        controller,
        ..presets::report_tracking()
    };
    parts.simulation.duration_s = 8.0;
    let (summary, samples) = run_collect(&scenario(parts));
    let last = samples.last().unwrap();
    (
        (last.position_m - start).norm(),
        last.euler_rad.norm(),
        summary.metrics.rotor_saturation_time_s,
    )
}

#[test]
fn every_preset_holds_a_hover_with_the_report_gains_slowed_for_slow_motors() {
    for a in Airframe::ALL {
        // The Crazyflie's motors (τ = 72 ms, 1/τ = 13.9 rad/s) are too slow for the
        // report's attitude loop (√K_ηp = 7.7 rad/s, half of 1/τ): slowed by k = 2 it sits
        // at a quarter. The others' motors (5, 12.5/25 ms) take the report's gains as
        // they are.
        let k = if a == Airframe::Crazyflie2 { 2.0 } else { 1.0 };
        let (miss, tilt, saturated) = hover(a, report_gains_slowed(k));
        assert!(miss < 1e-3, "{a:?}: {miss} m from the hover point");
        assert!(tilt < 1e-3, "{a:?}: {tilt} rad");
        if a != Airframe::Report {
            assert_eq!(saturated, Some(0.0), "{a:?}");
        }
    }
    // With the report's gains as they are, the Crazyflie's lagging loop saturates its
    // rotors and, 8 s on, is still centimetres off.
    let (miss, _, saturated) = hover(Airframe::Crazyflie2, report_gains_slowed(1.0));
    assert!(
        miss > 1e-2 && saturated.unwrap() > 0.0,
        "{miss} {saturated:?}"
    );
}
