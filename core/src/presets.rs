//! The report's experiments and gains as ready-made parts, for doc examples, tests and
//! benchmarks (the service reads the same experiments from `scenarios/*.json`), and the
//! report's values that the scenario file format takes as its defaults (the course
//! vehicle is [`Vehicle::report_course_model`]).

use crate::check::diagonal;
use crate::control::{
    Controller, GeometricController, GeometricGains, HierarchicalController, HierarchicalGains,
};
use crate::disturbance::Disturbances;
use crate::math::Vec3;
use crate::plan::{EscapeStrategy, PotentialFieldParams};
use crate::rotor::{Layout, MotorLag, RotorParams, RotorSet};
use crate::scenario::{InitialState, Parts, PlannerParams, RestToRestParams, SimulationParams};
use crate::vehicle::{ModelParams, Vehicle};
use crate::world::{Obstacle, Shape};

/// The hierarchical controller with (K_p, K_v, K_ηp, K_ηv), each diagonal with equal
/// entries; panics as [`diagonal`] does.
#[allow(
    clippy::needless_update,
    reason = "a parameter added to the gains takes the report's value here, with no edit"
)]
pub fn hierarchical(kp: f64, kv: f64, k_eta_p: f64, k_eta_v: f64) -> Controller {
    Controller::Hierarchical(HierarchicalController::new(HierarchicalGains {
        kp: diagonal(kp),
        kv: diagonal(kv),
        k_eta_p: diagonal(k_eta_p),
        k_eta_v: diagonal(k_eta_v),
        // Any parameter a gain set of the report does not name keeps the report's value.
        ..HierarchicalGains::report()
    }))
}

/// The report's high gains for the hierarchical controller (§3: 60, 8, 60, 10): the
/// scenario file's default controller.
pub fn report_hierarchical_gains() -> HierarchicalGains {
    HierarchicalGains::report()
}

/// The report's geometric gains (k_x 100, k_v 8, k_R (20, 20, 3.5), k_Ω (5, 6.5, 2.5)).
pub fn report_geometric_gains() -> GeometricGains {
    GeometricGains::report()
}

/// The geometric controller with the report's gains.
pub fn geometric_report() -> Controller {
    Controller::Geometric(GeometricController::new(report_geometric_gains()))
}

/// Report §3, first simulation: (1, −1, −5) → (6, −4, −7), ψ → π/4 in 20 s, run 50 s at
/// dt = 1 ms, hierarchical low gains (1, 0.5, 1, 0.7).
pub fn report_tracking() -> Parts {
    Parts {
        name: "report-1-hierarchical-low-gains".into(),
        vehicle: Vehicle::report_course_model(),
        initial: InitialState::at_rest(Vec3::new(1.0, -1.0, -5.0)),
        planner: PlannerParams::RestToRest(RestToRestParams {
            goal_m: Vec3::new(6.0, -4.0, -7.0),
            goal_yaw_rad: std::f64::consts::FRAC_PI_4,
            arrival_time_s: 20.0,
            start_time_s: 0.0,
        }),
        obstacles: Vec::new(),
        ground: false,
        controller: hierarchical(1.0, 0.5, 1.0, 0.7),
        simulation: SimulationParams::report(),
        disturbances: Disturbances::default(),
        estimator: None,
        rotors: None,
        model: ModelParams::default(),
        sensors: crate::sensor::SensorParams::default(),
        state_estimator: None,
    }
}

/// Report §4: cylinder at (8, 0), r = 2.5, h = 10; (1, −1, −5) → (19, −1, −5);
/// k_a 0.8, k_r 0.6, η0 3.5, γ 2; the ground as an obstacle; hierarchical 30, 5, 30, 7.
pub fn report_apf(cylinder_y_m: f64, escape: EscapeStrategy) -> Parts {
    let mut parts = report_tracking();
    parts.name = "report-5-apf-hierarchical".into();
    parts.planner = PlannerParams::PotentialField(PotentialFieldParams {
        escape,
        ..PotentialFieldParams::report(Vec3::new(19.0, -1.0, -5.0))
    });
    parts.obstacles = vec![Obstacle {
        shape: Shape::Cylinder {
            center_xy_m: [8.0, cylinder_y_m],
            radius_m: 2.5,
            height_m: 10.0,
        },
        k_repulsive: None,
        influence_m: None,
    }];
    parts.ground = true;
    parts.controller = hierarchical(30.0, 5.0, 30.0, 7.0);
    parts
}

/// Rotors for the report's 1.2 kg model, for tests and benchmarks (the report has none):
/// an X of 0.2 m arms, k_f = 10⁻⁵ N/(rad/s)² (hover at 542 rad/s), k_m = 1.6·10⁻⁷ N·m/(rad/s)²,
/// 0 … 1 500 rad/s (22.5 N a rotor; the report's moves ask at most about a third of that),
/// with `motor`'s lag and no ground, ceiling or rotor drag.
pub fn report_rotors(motor: Option<MotorLag>) -> RotorSet {
    RotorSet {
        params: RotorParams {
            rotors: Layout::X.rotors(0.2).to_vec(),
            thrust_coefficient_n_s2: 1e-5,
            moment_coefficient_nm_s2: 1.6e-7,
            speed_min_rad_s: 0.0,
            speed_max_rad_s: 1500.0,
        },
        motor,
        ground_effect: None,
        ceiling_effect: None,
        drag_n_s2_rad_m: Vec3::zeros(),
    }
}
