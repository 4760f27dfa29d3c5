//! The validated, runnable scenario. A [`ScenarioSpec`] is plain data in the layout of the
//! scenario file; [`Scenario::new`] checks all of it, reports every problem with the path
//! of the offending field (`controller.kp[1]: must be > 0`), and builds the run-time
//! objects (vehicle, world with its k-d trees, planner, controller). Past that point the
//! code trusts its inputs: a `Scenario` that exists can be run.

use std::fmt;
use std::sync::Arc;

use crate::control::{
    Controller, GeometricController, GeometricGains, HierarchicalController, HierarchicalGains,
};
use crate::integrate::Integrator;
use crate::math::{Mat3, Vec3};
use crate::plan::{
    EscapeStrategy, ForceUse, Planner, PotentialField, PotentialFieldParams, RestToRest, YawMode,
};
use crate::state::State;
use crate::vehicle::{ActuatorLimits, Vehicle};
use crate::world::{KdTree, Obstacle, Shape, World, sample_count, sample_surface};

/// Vehicle section.
#[derive(Clone, Debug, PartialEq)]
pub struct VehicleSpec {
    /// kg.
    pub mass_kg: f64,
    /// kg·m², body axes.
    pub inertia_kg_m2: Mat3,
    /// m/s².
    pub gravity_m_s2: f64,
    /// Actuator limits.
    pub limits: ActuatorLimits,
    /// World frame, N.
    pub external_force_n: Vec3,
    /// Body frame, N·m.
    pub external_torque_nm: Vec3,
    /// m.
    pub collision_radius_m: f64,
}

/// Initial state section.
#[derive(Clone, Debug, PartialEq)]
pub struct InitialSpec {
    /// m, NED.
    pub position_m: Vec3,
    /// m/s, NED.
    pub velocity_m_s: Vec3,
    /// ZYX Euler angles (φ, θ, ψ), rad.
    pub euler_rad: Vec3,
    /// Body angular velocity, rad/s.
    pub omega_rad_s: Vec3,
}

/// Rest-to-rest polynomial section.
#[derive(Clone, Debug, PartialEq)]
pub struct RestToRestSpec {
    /// m.
    pub goal_m: Vec3,
    /// rad.
    pub goal_yaw_rad: f64,
    /// Duration of the motion, s.
    pub arrival_time_s: f64,
    /// When the motion starts, s.
    pub start_time_s: f64,
}

/// Planner section.
#[derive(Clone, Debug, PartialEq)]
pub enum PlannerSpec {
    /// `poly7`.
    RestToRest(RestToRestSpec),
    /// `apf`.
    PotentialField(PotentialFieldParams),
}

/// Obstacle geometry as written in a file.
#[derive(Clone, Debug, PartialEq)]
pub enum ShapeSpec {
    /// See [`Shape::Cylinder`].
    Cylinder {
        /// m.
        center_xy_m: [f64; 2],
        /// m.
        radius_m: f64,
        /// m.
        height_m: f64,
    },
    /// See [`Shape::Sphere`].
    Sphere {
        /// m.
        center_m: Vec3,
        /// m.
        radius_m: f64,
    },
    /// See [`Shape::Box`].
    Box {
        /// m.
        min_m: Vec3,
        /// m.
        max_m: Vec3,
    },
    /// Explicit points, m.
    Points(Vec<Vec3>),
    /// A shape's surface sampled into points (the report's "points generation").
    Sampled {
        /// The shape sampled (not itself a cloud).
        shape: Box<ShapeSpec>,
        /// Spacing of the points, m.
        spacing_m: f64,
    },
}

/// One obstacle.
#[derive(Clone, Debug, PartialEq)]
pub struct ObstacleSpec {
    /// Geometry.
    pub shape: ShapeSpec,
    /// Per-obstacle k_r.
    pub k_repulsive: Option<f64>,
    /// Per-obstacle η0, m.
    pub influence_m: Option<f64>,
}

/// Controller section.
#[derive(Clone, Debug, PartialEq)]
pub enum ControllerSpec {
    /// `hierarchical`.
    Hierarchical(HierarchicalGains),
    /// `geometric`.
    Geometric(GeometricGains),
}

impl ControllerSpec {
    /// Wire name.
    pub fn name(&self) -> &'static str {
        match self {
            ControllerSpec::Hierarchical(_) => "hierarchical",
            ControllerSpec::Geometric(_) => "geometric",
        }
    }

    /// The report's high gains for the hierarchical controller (§3: 60, 8, 60, 10), the
    /// documented default when a comparison asks for it without gains.
    pub fn default_hierarchical() -> ControllerSpec {
        ControllerSpec::Hierarchical(HierarchicalGains {
            kp: Vec3::repeat(60.0),
            kv: Vec3::repeat(8.0),
            k_eta_p: Vec3::repeat(60.0),
            k_eta_v: Vec3::repeat(10.0),
        })
    }

    /// The report's geometric gains (k_x 100, k_v 8, k_R (20, 20, 3.5), k_Ω (5, 6.5, 2.5)).
    pub fn default_geometric() -> ControllerSpec {
        ControllerSpec::Geometric(GeometricGains {
            kp: Vec3::repeat(100.0),
            kv: Vec3::repeat(8.0),
            kr: Vec3::new(20.0, 20.0, 3.5),
            kw: Vec3::new(5.0, 6.5, 2.5),
        })
    }
}

/// Simulation section.
#[derive(Clone, Debug, PartialEq)]
pub struct SimulationSpec {
    /// Step, s.
    pub dt_s: f64,
    /// Simulated time, s.
    pub duration_s: f64,
    /// Scheme.
    pub integrator: Integrator,
    /// Output samples per second (≤ 1/dt).
    pub output_rate_hz: f64,
    /// Seed of every random draw.
    pub seed: u64,
    /// Distance to the goal that counts as reached, m.
    pub goal_tolerance_m: f64,
}

/// A whole scenario as data.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioSpec {
    /// Name.
    pub name: String,
    /// Vehicle.
    pub vehicle: VehicleSpec,
    /// Initial state.
    pub initial: InitialSpec,
    /// Planner.
    pub planner: PlannerSpec,
    /// Obstacles.
    pub obstacles: Vec<ObstacleSpec>,
    /// Whether the ground z = 0 is an obstacle (repulsion and collision).
    pub ground: bool,
    /// Controller.
    pub controller: ControllerSpec,
    /// Simulation settings.
    pub simulation: SimulationSpec,
}

/// Resource limits: set by whoever runs scenarios (CLI, service), never by the scenario.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ResourceLimits {
    /// Integration steps.
    pub max_steps: u64,
    /// Output samples.
    pub max_output_rows: u64,
    /// Obstacles.
    pub max_obstacles: usize,
    /// Points over all clouds.
    pub max_cloud_points: u64,
}

impl Default for ResourceLimits {
    /// 10⁷ steps (5 s of CPU at 2 M steps/s), 10⁶ rows (≈ 400 MB as JSON), 10⁴ obstacles,
    /// 10⁶ cloud points (24 MB of k-d tree).
    fn default() -> ResourceLimits {
        ResourceLimits {
            max_steps: 10_000_000,
            max_output_rows: 1_000_000,
            max_obstacles: 10_000,
            max_cloud_points: 1_000_000,
        }
    }
}

/// One problem: the path of the field (`controller.kp[1]`) and the rule it breaks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Problem {
    /// Dotted path with indices, in the scenario file's field names.
    pub path: String,
    /// The rule, e.g. `must be > 0`.
    pub message: String,
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.path, self.message)
    }
}

/// Every problem found in a scenario.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("invalid scenario: {}", .problems.iter().map(|p| p.to_string()).collect::<Vec<_>>().join("; "))]
pub struct ScenarioError {
    /// At least one.
    pub problems: Vec<Problem>,
}

/// Settings of a run derived from the simulation section.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RunSettings {
    /// Step, s.
    pub dt_s: f64,
    /// Steps to take.
    pub steps: u64,
    /// A sample every this many steps.
    pub output_every: u64,
    /// Scheme.
    pub integrator: Integrator,
    /// m.
    pub goal_tolerance_m: f64,
}

impl RunSettings {
    /// Simulated end time, s.
    pub fn end_time_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    /// Number of samples a full run emits.
    pub fn output_rows(&self) -> u64 {
        let n = self.steps / self.output_every + 1;
        if self.steps.is_multiple_of(self.output_every) {
            n
        } else {
            n + 1
        }
    }
}

/// A validated scenario, ready to run any number of times.
#[derive(Clone, Debug)]
pub struct Scenario {
    spec: ScenarioSpec,
    pub(crate) vehicle: Vehicle,
    pub(crate) initial: State,
    pub(crate) world: Arc<World>,
    pub(crate) planner: Planner,
    pub(crate) controller: Controller,
    pub(crate) settings: RunSettings,
}

struct Checker {
    problems: Vec<Problem>,
}

impl Checker {
    fn push(&mut self, path: impl Into<String>, message: impl Into<String>) {
        self.problems.push(Problem {
            path: path.into(),
            message: message.into(),
        });
    }
    fn finite(&mut self, path: &str, x: f64) -> bool {
        if x.is_finite() {
            true
        } else {
            self.push(path, "must be a finite number");
            false
        }
    }
    fn positive(&mut self, path: &str, x: f64) {
        if self.finite(path, x) && x <= 0.0 {
            self.push(path, "must be > 0");
        } else if x.is_finite() && x < f64::MIN_POSITIVE {
            // Subnormal: no physical quantity in SI is this small, and the arithmetic on
            // it is slow and inexact.
            self.push(path, "must be > 0 and at least 2.2e-308");
        }
    }
    fn within(&mut self, path: &str, x: f64, (lo, hi): (f64, f64), unit: &str) {
        if self.finite(path, x) && !(lo..=hi).contains(&x) {
            self.push(path, format!("must be between {lo:e} and {hi:e} {unit}"));
        }
    }
    fn non_negative(&mut self, path: &str, x: f64) {
        if self.finite(path, x) && x < 0.0 {
            self.push(path, "must be >= 0");
        }
    }
    fn vec_finite(&mut self, path: &str, v: &Vec3) {
        for i in 0..3 {
            self.finite(&format!("{path}[{i}]"), v[i]);
        }
    }
    fn vec_positive(&mut self, path: &str, v: &Vec3) {
        for i in 0..3 {
            self.positive(&format!("{path}[{i}]"), v[i]);
        }
    }
}

/// Largest |coordinate| accepted anywhere, m: beyond it f64 spacing (≈ 1e-9 m at 1e7 m)
/// would swamp the controllers' 1e-5 m settling thresholds.
const MAX_COORDINATE_M: f64 = 1e6;

impl Scenario {
    /// Validates `spec` against itself and `limits` and builds the scenario.
    pub fn new(spec: ScenarioSpec, limits: &ResourceLimits) -> Result<Scenario, ScenarioError> {
        let mut c = Checker {
            problems: Vec::new(),
        };
        if spec.name.chars().any(char::is_control) {
            // NUL and other control characters: PostgreSQL refuses NUL in text, and in a
            // log line, a header or a file name any of them is trouble.
            c.push("name", "must not contain control characters");
        }
        if spec.name.chars().count() > 200 {
            c.push("name", "must be at most 200 characters");
        }
        check_vehicle(&mut c, &spec.vehicle);
        check_initial(&mut c, &spec.initial);
        check_planner(&mut c, &spec.planner);
        check_controller(&mut c, &spec.controller);
        let settings = check_simulation(&mut c, &spec.simulation, limits);
        let world = build_world(&mut c, &spec.obstacles, spec.ground, limits);

        // Start and goal must be clear of every obstacle (only once the world is valid).
        if let Some(world) = &world
            && c.problems.is_empty()
        {
            let radius = spec.vehicle.collision_radius_m;
            let name = |i: usize| {
                if spec.ground && i == world.obstacles.len() - 1 {
                    "the ground".to_string()
                } else {
                    format!("obstacles[{i}]")
                }
            };
            if let Some((d, i)) = world.clearance(&spec.initial.position_m)
                && d < radius
            {
                c.push(
                    "initial.position_m",
                    format!("starts inside {} (clearance {:.3} m)", name(i), d - radius),
                );
            }
            if let PlannerSpec::PotentialField(p) = &spec.planner
                && let Some((d, i)) = world.clearance(&p.goal_m)
                && d < radius
            {
                c.push(
                    "planner.goal_m",
                    format!("lies inside {} (clearance {:.3} m)", name(i), d - radius),
                );
            }
        }

        let (Some(world), Some(settings), true) = (world, settings, c.problems.is_empty()) else {
            return Err(ScenarioError {
                problems: c.problems,
            });
        };

        let v = &spec.vehicle;
        let inertia_inv = v.inertia_kg_m2.try_inverse().unwrap_or_else(Mat3::identity);
        let vehicle = Vehicle {
            mass_kg: v.mass_kg,
            inertia_kg_m2: v.inertia_kg_m2,
            inertia_inv_kg_m2: inertia_inv,
            gravity_m_s2: v.gravity_m_s2,
            limits: v.limits.clone(),
            external_force_n: v.external_force_n,
            external_torque_nm: v.external_torque_nm,
            collision_radius_m: v.collision_radius_m,
        };
        let mut initial = State::at_rest(spec.initial.position_m, spec.initial.euler_rad);
        initial.velocity_m_s = spec.initial.velocity_m_s;
        initial.omega_body_rad_s = spec.initial.omega_rad_s;
        let world = Arc::new(world);
        let planner = match &spec.planner {
            PlannerSpec::RestToRest(p) => Planner::RestToRest(RestToRest {
                start_m: spec.initial.position_m,
                goal_m: p.goal_m,
                start_yaw_rad: spec.initial.euler_rad.z,
                goal_yaw_rad: p.goal_yaw_rad,
                start_time_s: p.start_time_s,
                arrival_time_s: p.arrival_time_s,
            }),
            PlannerSpec::PotentialField(p) => {
                let mut params = p.clone();
                if let EscapeStrategy::RandomWalk { seed, .. } = &mut params.escape {
                    *seed = spec.simulation.seed;
                }
                Planner::PotentialField(Box::new(PotentialField::new(
                    params,
                    Arc::clone(&world),
                    spec.initial.position_m,
                    spec.initial.euler_rad.z,
                )))
            }
        };
        let controller = match &spec.controller {
            ControllerSpec::Hierarchical(g) => {
                Controller::Hierarchical(HierarchicalController::new(*g))
            }
            ControllerSpec::Geometric(g) => Controller::Geometric(GeometricController::new(*g)),
        };
        Ok(Scenario {
            spec,
            vehicle,
            initial,
            world,
            planner,
            controller,
            settings,
        })
    }

    /// The spec it was built from.
    pub fn spec(&self) -> &ScenarioSpec {
        &self.spec
    }

    /// The vehicle, exactly as the scenario gave it.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The world (obstacles, ground last when enabled).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Derived run settings.
    pub fn settings(&self) -> &RunSettings {
        &self.settings
    }

    /// The controller prototype (each run starts from a copy).
    pub fn controller(&self) -> &Controller {
        &self.controller
    }

    /// Replaces the controller prototype (for a comparison; same everything else).
    pub fn with_controller(&self, controller: Controller) -> Scenario {
        let mut s = self.clone();
        s.spec.controller = match &controller {
            Controller::Hierarchical(h) => ControllerSpec::Hierarchical(h.gains),
            Controller::Geometric(g) => ControllerSpec::Geometric(g.gains),
        };
        s.controller = controller;
        s
    }
}

/// Physical bounds of a vehicle: from a 10 mg flapping-wing robot to a 100 t airframe,
/// with gravity from a small asteroid's to ten times Jupiter's. Outside them a value is a
/// typo or an attack (`mass_kg: 1e-320` "completed" with subnormal arithmetic), never a
/// vehicle.
const MASS_KG: (f64, f64) = (1e-5, 1e5);
const GRAVITY_M_S2: (f64, f64) = (1e-3, 300.0);
/// Principal moments of inertia, kg·m²: a 10 mg body of 1 mm (1e-11) to a large airframe.
const INERTIA_KG_M2: (f64, f64) = (1e-12, 1e7);

fn check_vehicle(c: &mut Checker, v: &VehicleSpec) {
    c.within("vehicle.mass_kg", v.mass_kg, MASS_KG, "kg");
    c.within(
        "vehicle.gravity_m_s2",
        v.gravity_m_s2,
        GRAVITY_M_S2,
        "m/s^2",
    );
    c.non_negative("vehicle.collision_radius_m", v.collision_radius_m);
    let i = &v.inertia_kg_m2;
    if i.iter().all(|x| x.is_finite()) {
        let asym = (i - i.transpose()).norm();
        if asym > 1e-9 * i.norm() {
            c.push("vehicle.inertia_kg_m2", "must be symmetric");
        } else if i.cholesky().is_none() {
            c.push("vehicle.inertia_kg_m2", "must be positive definite");
        } else {
            let moments = i.symmetric_eigenvalues();
            let (lo, hi) = INERTIA_KG_M2;
            if moments.iter().any(|m| !(lo..=hi).contains(m)) {
                c.push(
                    "vehicle.inertia_kg_m2",
                    format!("principal moments must be between {lo:e} and {hi:e} kg m^2"),
                );
            }
        }
    } else {
        c.push("vehicle.inertia_kg_m2", "must contain finite numbers");
    }
    c.vec_finite("vehicle.external_force_n", &v.external_force_n);
    c.vec_finite("vehicle.external_torque_nm", &v.external_torque_nm);
    let l = &v.limits;
    if let Some(lo) = l.thrust_min_n {
        c.non_negative("vehicle.limits.thrust_min_n", lo);
    }
    if let Some(hi) = l.thrust_max_n {
        c.positive("vehicle.limits.thrust_max_n", hi);
        if let Some(lo) = l.thrust_min_n
            && hi.is_finite()
            && lo.is_finite()
            && hi <= lo
        {
            c.push("vehicle.limits.thrust_max_n", "must be > thrust_min_n");
        }
    }
    if let Some(t) = &l.torque_max_nm {
        c.vec_positive("vehicle.limits.torque_max_nm", t);
    }
}

fn check_initial(c: &mut Checker, s: &InitialSpec) {
    for (path, v) in [
        ("initial.position_m", &s.position_m),
        ("initial.velocity_m_s", &s.velocity_m_s),
        ("initial.euler_rad", &s.euler_rad),
        ("initial.omega_rad_s", &s.omega_rad_s),
    ] {
        c.vec_finite(path, v);
    }
    for i in 0..3 {
        if s.position_m[i].abs() > MAX_COORDINATE_M {
            c.push(format!("initial.position_m[{i}]"), "must be within ±1e6 m");
        }
    }
}

fn check_planner(c: &mut Checker, p: &PlannerSpec) {
    match p {
        PlannerSpec::RestToRest(r) => {
            c.vec_finite("planner.goal_m", &r.goal_m);
            for i in 0..3 {
                if r.goal_m[i].abs() > MAX_COORDINATE_M {
                    c.push(format!("planner.goal_m[{i}]"), "must be within ±1e6 m");
                }
            }
            c.finite("planner.goal_yaw_rad", r.goal_yaw_rad);
            c.positive("planner.arrival_time_s", r.arrival_time_s);
            c.non_negative("planner.start_time_s", r.start_time_s);
        }
        PlannerSpec::PotentialField(a) => {
            c.vec_finite("planner.goal_m", &a.goal_m);
            for i in 0..3 {
                if a.goal_m[i].abs() > MAX_COORDINATE_M {
                    c.push(format!("planner.goal_m[{i}]"), "must be within ±1e6 m");
                }
            }
            c.positive("planner.k_attractive", a.k_attractive);
            c.positive("planner.k_repulsive", a.k_repulsive);
            c.positive("planner.influence_m", a.influence_m);
            if a.gamma != 2 && a.gamma != 3 {
                c.push("planner.gamma", "must be 2 or 3");
            }
            c.positive("planner.filter_time_constant_s", a.filter_time_constant_s);
            if let ForceUse::Acceleration { damping_1_s } = a.force_use {
                c.positive("planner.damping_1_s", damping_1_s);
            }
            match a.yaw {
                YawMode::Constant(y) => {
                    c.finite("planner.yaw.yaw_rad", y);
                }
                YawMode::AlongVelocity { min_speed_m_s } => {
                    c.positive("planner.yaw.min_speed_m_s", min_speed_m_s);
                }
            }
            c.positive("planner.stuck.dwell_s", a.stuck.dwell_s);
            c.positive("planner.stuck.force_threshold", a.stuck.force_threshold);
            c.positive(
                "planner.stuck.progress_threshold_m",
                a.stuck.progress_threshold_m,
            );
            c.positive(
                "planner.stuck.min_goal_distance_m",
                a.stuck.min_goal_distance_m,
            );
            match a.escape {
                EscapeStrategy::None => {}
                EscapeStrategy::RandomWalk {
                    duration_s,
                    speed_m_s,
                    max_attempts,
                    ..
                } => {
                    c.positive("planner.escape.duration_s", duration_s);
                    c.positive("planner.escape.speed_m_s", speed_m_s);
                    if max_attempts == 0 || max_attempts > 1000 {
                        c.push("planner.escape.max_attempts", "must be between 1 and 1000");
                    }
                }
                EscapeStrategy::Tangential { gain, max_attempts } => {
                    c.positive("planner.escape.gain", gain);
                    if max_attempts == 0 || max_attempts > 1000 {
                        c.push("planner.escape.max_attempts", "must be between 1 and 1000");
                    }
                }
            }
        }
    }
}

fn check_controller(c: &mut Checker, s: &ControllerSpec) {
    match s {
        ControllerSpec::Hierarchical(g) => {
            c.vec_positive("controller.kp", &g.kp);
            c.vec_positive("controller.kv", &g.kv);
            c.vec_positive("controller.k_eta_p", &g.k_eta_p);
            c.vec_positive("controller.k_eta_v", &g.k_eta_v);
        }
        ControllerSpec::Geometric(g) => {
            c.vec_positive("controller.kp", &g.kp);
            c.vec_positive("controller.kv", &g.kv);
            c.vec_positive("controller.kr", &g.kr);
            c.vec_positive("controller.kw", &g.kw);
        }
    }
}

fn check_simulation(
    c: &mut Checker,
    s: &SimulationSpec,
    limits: &ResourceLimits,
) -> Option<RunSettings> {
    let before = c.problems.len();
    if c.finite("simulation.dt_s", s.dt_s) && !(1e-6..=0.1).contains(&s.dt_s) {
        c.push("simulation.dt_s", "must be between 1e-6 and 0.1 s");
    }
    c.positive("simulation.duration_s", s.duration_s);
    c.positive("simulation.output_rate_hz", s.output_rate_hz);
    c.positive("simulation.goal_tolerance_m", s.goal_tolerance_m);
    if c.problems.len() > before {
        return None;
    }
    // Tolerate rounding in durations such as 50 / 0.001.
    let steps_f = (s.duration_s / s.dt_s * (1.0 - 1e-12)).ceil();
    if steps_f > limits.max_steps as f64 {
        c.push(
            "simulation.duration_s",
            format!(
                "needs {steps_f:.0} steps of dt_s; at most {} are allowed",
                limits.max_steps
            ),
        );
        return None;
    }
    let steps = steps_f as u64;
    if s.output_rate_hz * s.dt_s > 1.0 + 1e-9 {
        c.push("simulation.output_rate_hz", "must be at most 1/dt_s");
        return None;
    }
    let output_every = ((1.0 / (s.output_rate_hz * s.dt_s)).round() as u64).max(1);
    let settings = RunSettings {
        dt_s: s.dt_s,
        steps,
        output_every,
        integrator: s.integrator,
        goal_tolerance_m: s.goal_tolerance_m,
    };
    if settings.output_rows() > limits.max_output_rows {
        c.push(
            "simulation.output_rate_hz",
            format!(
                "gives {} output rows; at most {} are allowed",
                settings.output_rows(),
                limits.max_output_rows
            ),
        );
        return None;
    }
    Some(settings)
}

fn check_shape(
    c: &mut Checker,
    path: &str,
    s: &ShapeSpec,
    points: &mut u64,
    limits: &ResourceLimits,
) -> Option<Shape> {
    let before = c.problems.len();
    let shape = match s {
        ShapeSpec::Cylinder {
            center_xy_m,
            radius_m,
            height_m,
        } => {
            c.finite(&format!("{path}.center_xy_m[0]"), center_xy_m[0]);
            c.finite(&format!("{path}.center_xy_m[1]"), center_xy_m[1]);
            c.positive(&format!("{path}.radius_m"), *radius_m);
            c.positive(&format!("{path}.height_m"), *height_m);
            Shape::Cylinder {
                center_xy_m: *center_xy_m,
                radius_m: *radius_m,
                height_m: *height_m,
            }
        }
        ShapeSpec::Sphere { center_m, radius_m } => {
            c.vec_finite(&format!("{path}.center_m"), center_m);
            c.positive(&format!("{path}.radius_m"), *radius_m);
            Shape::Sphere {
                center_m: *center_m,
                radius_m: *radius_m,
            }
        }
        ShapeSpec::Box { min_m, max_m } => {
            c.vec_finite(&format!("{path}.min_m"), min_m);
            c.vec_finite(&format!("{path}.max_m"), max_m);
            for i in 0..3 {
                if min_m[i].is_finite() && max_m[i].is_finite() && max_m[i] <= min_m[i] {
                    c.push(format!("{path}.max_m[{i}]"), "must be > min_m");
                }
            }
            Shape::Box {
                min_m: *min_m,
                max_m: *max_m,
            }
        }
        ShapeSpec::Points(pts) => {
            if pts.is_empty() {
                c.push(format!("{path}.points_m"), "must not be empty");
            }
            *points = points.saturating_add(pts.len() as u64);
            if *points > limits.max_cloud_points {
                c.push(
                    format!("{path}.points_m"),
                    format!(
                        "too many cloud points: at most {} in all",
                        limits.max_cloud_points
                    ),
                );
                return None;
            }
            for (i, p) in pts.iter().enumerate() {
                c.vec_finite(&format!("{path}.points_m[{i}]"), p);
            }
            if c.problems.len() > before {
                return None;
            }
            Shape::PointCloud(KdTree::build(pts.clone()))
        }
        ShapeSpec::Sampled { shape, spacing_m } => {
            c.positive(&format!("{path}.spacing_m"), *spacing_m);
            if matches!(**shape, ShapeSpec::Points(_) | ShapeSpec::Sampled { .. }) {
                c.push(format!("{path}.shape"), "must be a cylinder, sphere or box");
                return None;
            }
            let mut none = 0;
            let inner = check_shape(c, &format!("{path}.shape"), shape, &mut none, limits)?;
            if c.problems.len() > before {
                return None;
            }
            let n = sample_count(&inner, *spacing_m).unwrap_or(0);
            *points = points.saturating_add(n);
            if *points > limits.max_cloud_points {
                c.push(
                    format!("{path}.spacing_m"),
                    format!(
                        "samples {n} points; at most {} cloud points are allowed in all",
                        limits.max_cloud_points
                    ),
                );
                return None;
            }
            Shape::PointCloud(KdTree::build(
                sample_surface(&inner, *spacing_m).unwrap_or_default(),
            ))
        }
    };
    if c.problems.len() > before {
        None
    } else {
        Some(shape)
    }
}

fn build_world(
    c: &mut Checker,
    obstacles: &[ObstacleSpec],
    ground: bool,
    limits: &ResourceLimits,
) -> Option<World> {
    if obstacles.len() > limits.max_obstacles {
        c.push(
            "obstacles",
            format!("at most {} obstacles are allowed", limits.max_obstacles),
        );
        return None;
    }
    let mut points = 0u64;
    let mut world = World::default();
    let mut ok = true;
    for (i, o) in obstacles.iter().enumerate() {
        let path = format!("obstacles[{i}]");
        if let Some(k) = o.k_repulsive {
            c.positive(&format!("{path}.k_repulsive"), k);
        }
        if let Some(e) = o.influence_m {
            c.positive(&format!("{path}.influence_m"), e);
        }
        match check_shape(c, &path, &o.shape, &mut points, limits) {
            Some(shape) => world.obstacles.push(Obstacle {
                shape,
                k_repulsive: o.k_repulsive,
                influence_m: o.influence_m,
            }),
            None => ok = false,
        }
    }
    if ground {
        world.obstacles.push(Obstacle {
            shape: Shape::Ground,
            k_repulsive: None,
            influence_m: None,
        });
    }
    ok.then_some(world)
}
