//! `quadsim-core`: the numerical core of quadsim. Coordinate-free rigid-body quadrotor
//! dynamics in NED, a geometric controller on SE(3) and the report's hierarchical RPY
//! controller, a 7th-order rest-to-rest planner and an artificial potential field planner
//! with obstacles, local-minimum detection and escapes.
//!
//! Data flow: [`Parts`] (the vehicle, the initial state, the planner's parameters, the
//! obstacles, the controller, the simulation settings) become a [`Scenario`] only through
//! [`Scenario::new`], which checks everything and reports each problem as an [`Invalid`]
//! of a typed [`Field`]; [`run`] then steps planner → controller → saturation → plant and
//! hands each output [`Sample`] to an [`Observer`].
//!
//! Conventions: world frame NED (z down, gravity +z), body frame FRD, SI units,
//! `r_body_to_world` maps body vectors to the world, Euler angles ZYX
//! (R = Rz(ψ) Ry(θ) Rx(φ)).
//!
//! This crate does no I/O, reads no clock, spawns no thread, keeps no global state and
//! draws no unseeded random number: the same scenario gives the same bits.
//!
//! ```
//! use std::ops::ControlFlow;
//! use quadsim_core::{Outcome, ResourceLimits, Scenario, run, presets};
//!
//! let scenario = Scenario::new(presets::report_tracking(), &ResourceLimits::default()).unwrap();
//! let mut rows = 0;
//! let summary = run(&scenario, &mut |_: &quadsim_core::Sample| { rows += 1; ControlFlow::Continue(()) });
//! assert_eq!(summary.outcome, Outcome::Completed);
//! assert!(summary.metrics.position_error_final_m < 1e-3);
//! assert_eq!(rows, 5001);
//! ```
#![forbid(unsafe_code)]

pub mod airframe;
pub mod check;
pub mod complementary;
pub mod control;
pub mod disturbance;
pub mod dynamics;
pub mod estimator;
pub mod field;
pub mod ground_effect;
pub mod integrate;
pub mod jet;
pub mod math;
pub mod metrics;
pub mod navigation;
pub mod plan;
mod planner_checks;
pub mod presets;
pub mod reference;
pub mod rng;
pub mod rotor;
pub mod scenario;
pub mod sensor;
pub mod sim;
pub mod state;
pub mod vehicle;
pub mod world;

pub use airframe::{Airframe, AirframeParams};
pub use check::{Invalid, Positive, Positive3, Rule};
pub use complementary::ComplementaryParams;
pub use control::{AttitudeFeedforward, ControlOutput, Controller, Sensed, SingularityKind};
pub use disturbance::{
    Disturbances, Drag, Environment, External, Frame, Gust, Profile, Wind, WrenchProfile,
};
pub use estimator::{Estimator, EstimatorParams};
pub use field::{
    DisturbanceField, EstimatorField, Field, InitialField, ModelField, ObstacleField, Part,
    PlannerField, SensorField, SimulationField, SolidField, StandIns, StateEstimatorField,
    VehicleField, WindField,
};
pub use integrate::Integrator;
pub use math::{Mat3, Vec3, Vec4};
pub use metrics::{Metrics, NavigationMetrics};
pub use navigation::{Assessment, Bounds, EskfParams, StateEstimatorParams};
pub use reference::Reference;
pub use scenario::{
    CloudBudget, InitialState, Parts, PlannerParams, ResourceLimits, RestToRestParams, RunSettings,
    Scenario, ScenarioError, SimulationParams, WaypointParams,
};
pub use sensor::{ImuParams, ImuSample, PositionSensorParams, SensorParams};
/// The bounds a single value is checked against, for the file format's schema to state.
pub mod bounds {
    pub use crate::check::MAX_COORDINATE_M;
    pub use crate::disturbance::DRYDEN_MIN_AIRSPEED_M_S;
    pub use crate::estimator::ESTIMATOR_ORDERS;
    pub use crate::plan::{MAX_SAMPLES, MIN_SAMPLES, PINNED_ACCELERATION_M_S2, PINNED_SPEED_M_S};
    pub use crate::scenario::{
        APF_GAMMAS, DT_S, EMA_ALPHA, ESCAPE_ATTEMPTS, ESTIMATOR_C0_1_S, GRAVITY_M_S2, MASS_KG,
        MAX_WAYPOINTS, NAME_MAX_CHARS, WIND_SPEED_M_S,
    };
    pub use crate::sensor::MAX_LATENCY_S;
    /// The smallest positive value a "positive" quantity takes: the smallest normal f64
    /// (a subnormal one is a typo, and slow).
    pub const MIN_POSITIVE: f64 = f64::MIN_POSITIVE;
}
pub use sim::{
    Event, EventKind, MAX_EVENTS, Observer, Outcome, RotorSample, RunSummary, Sample,
    SensingSample, run,
};
pub use state::{Command, State, Wrench};
pub use vehicle::{ModelParams, Vehicle};

/// The engine's version, for provenance in outputs.
pub const ENGINE_VERSION: &str = env!("CARGO_PKG_VERSION");
