//! Ready-made specs of the report's experiments, for doc examples, tests and benchmarks
//! (the service reads the same experiments from `scenarios/*.json`).

use crate::control::{GeometricGains, HierarchicalGains};
use crate::integrate::Integrator;
use crate::math::{Mat3, Vec3};
use crate::plan::{EscapeStrategy, ForceUse, PotentialFieldParams, StuckDetection, YawMode};
use crate::scenario::{
    ControllerSpec, InitialSpec, ObstacleSpec, PlannerSpec, RestToRestSpec, ScenarioSpec,
    ShapeSpec, SimulationSpec, VehicleSpec,
};
use crate::vehicle::ActuatorLimits;

/// The course model (report §3): 1.2 kg, diag(1.2416, 1.2416, 2.4832) kg·m², 9.81 m/s².
pub fn course_vehicle() -> VehicleSpec {
    VehicleSpec {
        mass_kg: 1.2,
        inertia_kg_m2: Mat3::from_diagonal(&Vec3::new(1.2416, 1.2416, 2.4832)),
        gravity_m_s2: 9.81,
        limits: ActuatorLimits::default(),
        external_force_n: Vec3::zeros(),
        external_torque_nm: Vec3::zeros(),
        collision_radius_m: 0.0,
    }
}

/// Hierarchical gains (K_p, K_v, K_ηp, K_ηv), each diagonal with equal entries.
pub fn hierarchical(kp: f64, kv: f64, k_eta_p: f64, k_eta_v: f64) -> ControllerSpec {
    ControllerSpec::Hierarchical(HierarchicalGains {
        kp: Vec3::repeat(kp),
        kv: Vec3::repeat(kv),
        k_eta_p: Vec3::repeat(k_eta_p),
        k_eta_v: Vec3::repeat(k_eta_v),
    })
}

/// The report's geometric gains.
pub fn geometric_report() -> ControllerSpec {
    ControllerSpec::Geometric(GeometricGains {
        kp: Vec3::repeat(100.0),
        kv: Vec3::repeat(8.0),
        kr: Vec3::new(20.0, 20.0, 3.5),
        kw: Vec3::new(5.0, 6.5, 2.5),
    })
}

/// Report §3, first simulation: (1, −1, −5) → (6, −4, −7), ψ → π/4 in 20 s, run 50 s at
/// dt = 1 ms, hierarchical low gains (1, 0.5, 1, 0.7).
pub fn report_tracking_spec() -> ScenarioSpec {
    ScenarioSpec {
        name: "report-1-hierarchical-low-gains".into(),
        vehicle: course_vehicle(),
        initial: InitialSpec {
            position_m: Vec3::new(1.0, -1.0, -5.0),
            velocity_m_s: Vec3::zeros(),
            euler_rad: Vec3::zeros(),
            omega_rad_s: Vec3::zeros(),
        },
        planner: PlannerSpec::RestToRest(RestToRestSpec {
            goal_m: Vec3::new(6.0, -4.0, -7.0),
            goal_yaw_rad: std::f64::consts::FRAC_PI_4,
            arrival_time_s: 20.0,
            start_time_s: 0.0,
        }),
        obstacles: Vec::new(),
        ground: false,
        controller: hierarchical(1.0, 0.5, 1.0, 0.7),
        simulation: SimulationSpec {
            dt_s: 0.001,
            duration_s: 50.0,
            integrator: Integrator::Rk4,
            output_rate_hz: 100.0,
            seed: 0,
            goal_tolerance_m: 0.05,
        },
    }
}

/// Default local-minimum detector: 2 s dwell, ‖F‖ < 0.02, < 5 cm of progress, > 0.5 m
/// from the goal. With k_a = 0.8 the field is ≥ 0.8 in free flight and ‖F‖ < 0.02 near the
/// goal only within 2.5 cm of it, so the thresholds separate a minimum from arrival.
pub fn default_stuck_detection() -> StuckDetection {
    StuckDetection {
        dwell_s: 2.0,
        force_threshold: 0.02,
        progress_threshold_m: 0.05,
        min_goal_distance_m: 0.5,
    }
}

/// Report §4: cylinder at (8, 0), r = 2.5, h = 10; (1, −1, −5) → (19, −1, −5);
/// k_a 0.8, k_r 0.6, η0 3.5, γ 2; the ground as an obstacle; hierarchical 30, 5, 30, 7.
pub fn report_apf_spec(cylinder_y_m: f64, escape: EscapeStrategy) -> ScenarioSpec {
    let mut spec = report_tracking_spec();
    spec.name = "report-5-apf-hierarchical".into();
    spec.planner = PlannerSpec::PotentialField(PotentialFieldParams {
        goal_m: Vec3::new(19.0, -1.0, -5.0),
        k_attractive: 0.8,
        k_repulsive: 0.6,
        influence_m: 3.5,
        gamma: 2,
        force_use: ForceUse::Velocity,
        filter_time_constant_s: 0.5,
        yaw: YawMode::Constant(0.0),
        stuck: default_stuck_detection(),
        escape,
    });
    spec.obstacles = vec![ObstacleSpec {
        shape: ShapeSpec::Cylinder {
            center_xy_m: [8.0, cylinder_y_m],
            radius_m: 2.5,
            height_m: 10.0,
        },
        k_repulsive: None,
        influence_m: None,
    }];
    spec.ground = true;
    spec.controller = hierarchical(30.0, 5.0, 30.0, 7.0);
    spec
}
