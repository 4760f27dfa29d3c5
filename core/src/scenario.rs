//! The runnable scenario. [`Parts`] are the core's own objects (a [`Vehicle`], the
//! [`InitialState`], [`PlannerParams`], [`Obstacle`]s, a [`Controller`],
//! [`SimulationParams`]); [`Scenario::new`] checks every part and the rules that span
//! parts (obstacle and cloud budgets, the start and the goal clear of every obstacle),
//! then builds the run-time objects (the world with its k-d trees, the planner). Every
//! problem is reported at once as an [`Invalid`] of a typed [`Field`] (`field`): the core knows no
//! file format, so mapping a field to a JSON path is the caller's business. Past this
//! point the code trusts its inputs: a `Scenario` that exists can be run.

use std::sync::Arc;

use crate::check::{Blocker, Checker, Invalid, Other, Rule};
use crate::control::Controller;
use crate::disturbance::{DRYDEN_MIN_AIRSPEED_M_S, Disturbances, Profile};
use crate::estimator::{ESTIMATOR_ORDERS, EstimatorParams};
use crate::field::{
    DisturbanceField, EstimatorField, Field, InitialField, ModelField, ObstacleField, Part,
    PlannerField, SimulationField, SolidField, StandIns, VehicleField, WindField,
};
use crate::integrate::Integrator;
use crate::math::{Mat3, Vec3};
use crate::navigation::StateEstimatorParams;
use crate::plan::{
    Built, MinSnapParams, Peaks, Planner, PotentialField, PotentialFieldParams, RestToRest,
    SampledParams, Waypoint, Waypoints,
};
use crate::rotor::{Mixer, RotorParams, RotorSet};
use crate::sensor::SensorParams;
use crate::state::State;
use crate::vehicle::{ModelParams, Vehicle};
use crate::world::{Obstacle, Shape, World, clearance, sample_count, sample_surface};

/// The initial state as a scenario gives it.
#[derive(Clone, Debug, PartialEq)]
pub struct InitialState {
    /// m, NED.
    pub position_m: Vec3,
    /// m/s, NED.
    pub velocity_m_s: Vec3,
    /// ZYX Euler angles (φ, θ, ψ), rad.
    pub euler_rad: Vec3,
    /// Body angular velocity, rad/s.
    pub omega_rad_s: Vec3,
}

impl InitialState {
    /// At rest at `position_m`, level, heading north.
    pub fn at_rest(position_m: Vec3) -> InitialState {
        InitialState {
            position_m,
            velocity_m_s: Vec3::zeros(),
            euler_rad: Vec3::zeros(),
            omega_rad_s: Vec3::zeros(),
        }
    }
}

/// Parameters of the rest-to-rest polynomial (its start is the initial state).
#[derive(Clone, Debug, PartialEq)]
pub struct RestToRestParams {
    /// m.
    pub goal_m: Vec3,
    /// rad.
    pub goal_yaw_rad: f64,
    /// Duration of the motion, s.
    pub arrival_time_s: f64,
    /// When the motion starts, s.
    pub start_time_s: f64,
}

/// Which planner, with its parameters.
#[derive(Clone, Debug, PartialEq)]
pub enum PlannerParams {
    /// The 7th-order rest-to-rest polynomial.
    RestToRest(RestToRestParams),
    /// The polynomial through waypoints, stopping at each.
    Waypoints(WaypointParams),
    /// Minimum snap through waypoints, at speed.
    MinSnap(MinSnapParams),
    /// A reference given as samples.
    Sampled(SampledParams),
    /// The artificial potential field.
    PotentialField(PotentialFieldParams),
}

/// The polynomial through waypoints.
#[derive(Clone, Debug, PartialEq)]
pub struct WaypointParams {
    /// 1 … [`MAX_WAYPOINTS`] points, the last the goal.
    pub waypoints: Vec<Waypoint>,
    /// When the first leg starts, s.
    pub start_time_s: f64,
}

/// Simulation settings as a scenario gives them; [`RunSettings`] are derived from them.
#[derive(Clone, Debug, PartialEq)]
pub struct SimulationParams {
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

impl SimulationParams {
    /// The report's settings: dt = 1 ms (its sampling time), 50 s (its T_end), RK4, samples
    /// at 100 Hz, seed 0, the goal reached within 5 cm.
    pub fn report() -> SimulationParams {
        SimulationParams {
            dt_s: 0.001,
            duration_s: 50.0,
            integrator: Integrator::Rk4,
            output_rate_hz: 100.0,
            seed: 0,
            goal_tolerance_m: 0.05,
        }
    }
}

/// Everything a scenario is made of.
#[derive(Clone, Debug)]
pub struct Parts {
    /// Name.
    pub name: String,
    /// The vehicle.
    pub vehicle: Vehicle,
    /// The initial state.
    pub initial: InitialState,
    /// The planner.
    pub planner: PlannerParams,
    /// The obstacles (clouds already built, see [`Shape::cloud`]).
    pub obstacles: Vec<Obstacle>,
    /// Whether the ground z = 0 is an obstacle (repulsion and collision).
    pub ground: bool,
    /// The controller prototype (each run starts from a copy).
    pub controller: Controller,
    /// Simulation settings.
    pub simulation: SimulationParams,
    /// External wrenches, wind and drag (default: none; the ideal model).
    pub disturbances: Disturbances,
    /// The wrench estimator, if any.
    pub estimator: Option<EstimatorParams>,
    /// Rotors and motors between the controller and the rigid body; `None` is the
    /// report's ideal wrench.
    pub rotors: Option<RotorSet>,
    /// What the controller believes of the vehicle (default: the plant itself).
    pub model: ModelParams,
    /// The sensors (default none: perfect sensing).
    pub sensors: SensorParams,
    /// The estimator the controllers run on; `None`: the truth.
    pub state_estimator: Option<StateEstimatorParams>,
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

impl ResourceLimits {
    /// Whether a scenario may have `n` obstacles.
    pub fn admits_obstacles(&self, n: usize) -> bool {
        n <= self.max_obstacles
    }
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

/// The points every cloud of one scenario may still take, charged as clouds are built
/// (before their points are made, so a huge sampling is refused, not computed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CloudBudget {
    /// Points over all clouds.
    pub max: u64,
    /// Points charged so far.
    pub used: u64,
}

impl CloudBudget {
    /// A fresh budget of `limits.max_cloud_points`.
    pub fn new(limits: &ResourceLimits) -> CloudBudget {
        CloudBudget {
            max: limits.max_cloud_points,
            used: 0,
        }
    }

    fn charge(&mut self, points: u64) -> bool {
        self.used = self.used.saturating_add(points);
        self.used <= self.max
    }
}

/// Every problem found in a scenario.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("invalid scenario: {} problem(s)", .problems.len())]
pub struct ScenarioError {
    /// At least one.
    pub problems: Vec<Invalid<Field>>,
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
    name: String,
    /// The plant: what the rigid body integrates.
    pub(crate) vehicle: Vehicle,
    /// The controller's model: what the controllers and the estimator compute with (the
    /// plant's own values where the scenario believes nothing else).
    pub(crate) model: Vehicle,
    /// The allocation's mixer when the model believes other rotor coefficients or another
    /// layout; `None`: the plant's mixer allocates.
    pub(crate) model_mixer: Option<Mixer>,
    /// The rotors as the model believes them (the plant's where it believes nothing else);
    /// `None` without rotors.
    model_rotors: Option<RotorParams>,
    pub(crate) initial: State,
    pub(crate) world: Arc<World>,
    pub(crate) planner: Planner,
    pub(crate) controller: Controller,
    pub(crate) settings: RunSettings,
    pub(crate) disturbances: Disturbances,
    pub(crate) estimator: Option<EstimatorParams>,
    pub(crate) rotors: Option<(Mixer, RotorSet)>,
    pub(crate) sensors: SensorParams,
    pub(crate) state_estimator: Option<StateEstimatorParams>,
    pub(crate) seed: u64,
    /// The reference's peaks when they are above the bounds it was only to be checked
    /// against (logged as an event at the start).
    pub(crate) reference_exceeds: Option<Peaks>,
}

impl Scenario {
    /// Checks every part against itself, the others and `limits`, and builds the scenario.
    pub fn new(parts: Parts, limits: &ResourceLimits) -> Result<Scenario, ScenarioError> {
        let Checked {
            problems,
            settings,
            built,
        } = parts.check(limits, StandIns::NONE);
        let (Some(settings), true) = (settings, problems.is_empty()) else {
            return Err(ScenarioError { problems });
        };

        let Parts {
            name,
            mut vehicle,
            initial,
            planner,
            obstacles,
            ground,
            controller,
            simulation,
            disturbances,
            estimator,
            rotors,
            model,
            sensors,
            state_estimator,
        } = parts;
        let mut world = World { obstacles };
        if ground {
            world.obstacles.push(Obstacle {
                shape: Shape::Ground,
                k_repulsive: None,
                influence_m: None,
            });
        }
        vehicle.inertia_inv_kg_m2 = vehicle
            .inertia_kg_m2
            .try_inverse()
            .unwrap_or_else(Mat3::identity);
        let mut state = State::at_rest(initial.position_m, initial.euler_rad);
        state.velocity_m_s = initial.velocity_m_s;
        state.omega_body_rad_s = initial.omega_rad_s;
        let world = Arc::new(world);
        let mut reference_exceeds = None;
        let planner = match planner {
            PlannerParams::RestToRest(p) => Planner::RestToRest(RestToRest {
                start_m: initial.position_m,
                goal_m: p.goal_m,
                start_yaw_rad: initial.euler_rad.z,
                goal_yaw_rad: p.goal_yaw_rad,
                start_time_s: p.start_time_s,
                arrival_time_s: p.arrival_time_s,
            }),
            PlannerParams::Waypoints(p) => Planner::Waypoints(Waypoints::new(
                initial.position_m,
                initial.euler_rad.z,
                p.start_time_s,
                &p.waypoints,
            )),
            PlannerParams::MinSnap(_) => match built {
                Some(b) => {
                    reference_exceeds = b.exceeded;
                    Planner::MinSnap(b.spline)
                }
                // Built by the check whenever the problems are empty.
                None => return Err(ScenarioError { problems }),
            },
            PlannerParams::Sampled(p) => Planner::MinSnap(p.build()),
            PlannerParams::PotentialField(p) => {
                Planner::PotentialField(Box::new(PotentialField::new(
                    p,
                    Arc::clone(&world),
                    initial.position_m,
                    initial.euler_rad.z,
                    simulation.dt_s,
                    simulation.seed,
                )))
            }
        };
        let model_rotors = rotors.as_ref().map(|r| believed_rotors(&r.params, &model));
        let model_mixer = model_rotors
            .as_ref()
            .filter(|_| model.has_rotor_terms())
            .and_then(Mixer::new);
        Ok(Scenario {
            name,
            model: vehicle.believed(&model),
            model_mixer,
            model_rotors,
            vehicle,
            initial: state,
            world,
            planner,
            controller,
            settings,
            disturbances,
            estimator,
            // Checked by `RotorSet::problems`: the mixer exists.
            rotors: rotors.and_then(|r| Mixer::new(&r.params).map(|m| (m, r))),
            sensors,
            state_estimator,
            seed: simulation.seed,
            reference_exceeds,
        })
    }

    /// The name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The vehicle, exactly as the scenario gave it: the plant.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The vehicle as the controller believes it (the plant's own values where the
    /// scenario's model states nothing else).
    pub fn model(&self) -> &Vehicle {
        &self.model
    }

    /// The plant's rotors, when it has them.
    pub fn rotors(&self) -> Option<&RotorParams> {
        self.rotors.as_ref().map(|(_, set)| &set.params)
    }

    /// The rotors as the controller's allocation believes them (the plant's own values
    /// where the scenario believes nothing else); `None` without rotors.
    pub fn model_rotors(&self) -> Option<&RotorParams> {
        self.model_rotors.as_ref()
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

    /// The disturbances.
    pub fn disturbances(&self) -> &Disturbances {
        &self.disturbances
    }

    /// True when anything disturbs the vehicle (wrench profiles, wind or drag): its
    /// samples then carry the external wrench, the wind and the drag.
    pub fn is_disturbed(&self) -> bool {
        let d = &self.disturbances;
        !d.wrenches.is_empty() || !d.wind.is_calm() || !self.vehicle.drag.is_zero()
    }

    /// The estimator, if any: its samples then carry the estimate.
    pub fn estimator(&self) -> Option<&EstimatorParams> {
        self.estimator.as_ref()
    }

    /// The sensors (empty: perfect sensing).
    pub fn sensors(&self) -> &SensorParams {
        &self.sensors
    }

    /// The estimator the controllers run on; `None`: they get the truth.
    pub fn state_estimator(&self) -> Option<&StateEstimatorParams> {
        self.state_estimator.as_ref()
    }

    /// The number of rotors (0 for the ideal wrench): samples then carry each one's
    /// speed and command.
    pub fn rotor_count(&self) -> usize {
        self.rotors.as_ref().map_or(0, |(m, ..)| m.rotor_count())
    }
}

/// What [`Parts::check`] found: every problem, the run settings when the simulation
/// section is valid, and a minimum-snap path when it could be built.
struct Checked {
    problems: Vec<Invalid<Field>>,
    settings: Option<RunSettings>,
    built: Option<Built>,
}

impl Parts {
    /// Every problem of every part and between parts, with the parts in `stand_ins`
    /// standing in for sections that could not be read: what a caller reports when it
    /// cannot build the scenario. Each rule that spans parts runs wherever the parts it
    /// reads are valid, so one answer holds every problem.
    pub fn problems(&self, limits: &ResourceLimits, stand_ins: StandIns) -> Vec<Invalid<Field>> {
        self.check(limits, stand_ins).problems
    }

    fn check(&self, limits: &ResourceLimits, stand_ins: StandIns) -> Checked {
        let mut c = Checker::<Field>::new();
        if self.name.chars().any(char::is_control) {
            // NUL and other control characters: PostgreSQL refuses NUL in text, and in a
            // log line, a header or a file name any of them is trouble.
            c.push(Field::Name, Rule::ControlCharacters);
        }
        if self.name.chars().count() > NAME_MAX_CHARS {
            c.push(Field::Name, Rule::TooLong);
        }
        let mut problems = c.problems;
        problems.extend(lift(self.vehicle.problems(), Field::Vehicle));
        problems.extend(lift(self.initial.problems(), Field::Initial));
        problems.extend(lift(self.planner.problems(), Field::Planner));
        let settings = match RunSettings::new(&self.simulation, limits) {
            Ok(s) => Some(s),
            Err(found) => {
                problems.extend(lift(found, Field::Simulation));
                None
            }
        };
        problems.extend(world_problems(&self.obstacles, limits));
        problems.extend(self.disturbances.problems());
        if let Some(s) = settings
            .as_ref()
            .filter(|_| !stand_ins.contains(Part::Simulation))
        {
            problems.extend(self.step_problems(s.dt_s));
        }
        if let Some(e) = &self.estimator {
            problems.extend(lift(e.problems(), Field::Estimator));
        }
        if self.estimator.is_none()
            && self.controller.compensates_estimate()
            && !stand_ins.contains(Part::Estimator)
        {
            problems.push(Invalid {
                field: Field::Compensation,
                rule: Rule::NeedsEstimator,
            });
        }
        if let Some(r) = &self.rotors {
            problems.extend(lift(r.problems(), Field::Vehicle));
        }
        if !stand_ins.contains(Part::Vehicle) {
            problems.extend(lift(self.model_problems(), Field::Model));
        }
        if !stand_ins.contains(Part::Simulation) {
            problems.extend(lift(
                self.sensors
                    .problems(self.simulation.dt_s, self.simulation.duration_s),
                Field::Sensor,
            ));
        }
        if let Some(e) = &self.state_estimator
            && !stand_ins.contains(Part::Sensors)
        {
            problems.extend(lift(e.problems(&self.sensors), Field::StateEstimator));
        }
        let (found, built) = self.world_rules(&problems, stand_ins);
        problems.extend(found);
        Checked {
            problems,
            settings,
            built,
        }
    }

    /// The rules between the obstacles and the points the vehicle must occupy (the start,
    /// every goal and waypoint clear of each obstacle by the collision radius) and a
    /// minimum-snap path's (a first leg of some length, bounds that stretching can meet,
    /// checked by building it). Each runs only where the parts it reads are valid
    /// (`found` so far names none of them) and none is a stand-in.
    fn world_rules(
        &self,
        found: &[Invalid<Field>],
        stand_ins: StandIns,
    ) -> (Vec<Invalid<Field>>, Option<Built>) {
        let valid = |part: Part, of: fn(&Field) -> bool| {
            !stand_ins.contains(part) && !found.iter().any(|p| of(&p.field))
        };
        // Of the vehicle, these rules read only its collision radius.
        let vehicle = valid(Part::Vehicle, |f| {
            matches!(f, Field::Vehicle(VehicleField::CollisionRadius))
        });
        let initial = valid(Part::Initial, |f| matches!(f, Field::Initial(_)));
        let planner = valid(Part::Planner, |f| matches!(f, Field::Planner(_)));
        let obstacles = valid(Part::Obstacles, |f| {
            matches!(f, Field::Obstacles | Field::Obstacle(..))
        });
        let mut problems = Vec::new();
        let radius = self.vehicle.collision_radius_m;
        // The ground last, as the built world has it.
        let ground = Shape::Ground;
        let shapes =
            || (self.obstacles.iter().map(|o| &o.shape)).chain(self.ground.then_some(&ground));
        let blocker = |i: usize| {
            if self.ground && i == self.obstacles.len() {
                Blocker::Ground
            } else {
                Blocker::Obstacle(i)
            }
        };
        let inside = |point: &Vec3, verb: &'static str| {
            let (d, i) = clearance(shapes(), point)?;
            (d < radius).then(|| Rule::Inside {
                verb,
                obstacle: blocker(i),
                clearance_m: d - radius,
            })
        };
        if vehicle
            && obstacles
            && initial
            && let Some(rule) = inside(&self.initial.position_m, "starts")
        {
            problems.push(Invalid {
                field: Field::Initial(InitialField::StartPoint),
                rule,
            });
        }
        if vehicle && obstacles && planner {
            for (field, point) in self.planner.points() {
                if let Some(rule) = inside(&point, "lies") {
                    problems.push(Invalid {
                        field: Field::Planner(field),
                        rule,
                    });
                }
            }
        }
        let mut built = None;
        if let (PlannerParams::MinSnap(p), true, true) = (&self.planner, initial, planner) {
            let start_m = self.initial.position_m;
            if p.waypoints
                .first()
                .is_some_and(|w| (w.position_m - start_m).norm() <= 0.0)
            {
                problems.push(Invalid {
                    field: Field::Planner(PlannerField::WaypointPoint(0)),
                    rule: Rule::RepeatsPoint,
                });
            } else {
                match p.build(start_m, self.initial.euler_rad.z) {
                    Ok(b) => built = Some(b),
                    Err(found) => problems.extend(lift(found, Field::Planner)),
                }
            }
        }
        (problems, built)
    }
}

impl Parts {
    /// The rules between the step and the parts' times and frequencies: what the numerics
    /// can represent over the run (a planner's duration of at least one step, a sinusoid
    /// below the step's Nyquist rate). Each value is first checked on its own.
    fn step_problems(&self, dt_s: f64) -> Vec<Invalid<Field>> {
        let mut c = Checker::new();
        let mut at_least_a_step = |field: Field, t: f64| {
            if t.is_finite() && t > 0.0 && t < dt_s {
                c.push(field, Rule::BelowStep(dt_s));
            }
        };
        match &self.planner {
            PlannerParams::RestToRest(r) => {
                at_least_a_step(Field::Planner(PlannerField::ArrivalTime), r.arrival_time_s);
            }
            PlannerParams::Waypoints(w) => {
                for (i, p) in w.waypoints.iter().enumerate() {
                    at_least_a_step(
                        Field::Planner(PlannerField::WaypointDuration(i)),
                        p.duration_s,
                    );
                }
            }
            PlannerParams::MinSnap(w) => {
                for (i, p) in w.waypoints.iter().enumerate() {
                    at_least_a_step(
                        Field::Planner(PlannerField::WaypointDuration(i)),
                        p.duration_s,
                    );
                }
            }
            PlannerParams::Sampled(samples) => {
                for (i, w) in samples.t_s.windows(2).enumerate() {
                    let gap = w[1] - w[0];
                    if gap.is_finite() && gap > 0.0 && gap < dt_s {
                        c.push(
                            Field::Planner(PlannerField::SampleTime(i + 1)),
                            Rule::CloserThanStep(dt_s),
                        );
                    }
                }
            }
            PlannerParams::PotentialField(_) => {}
        }
        let nyquist_hz = 0.5 / dt_s;
        for (i, w) in self.disturbances.wrenches.iter().enumerate() {
            if let Profile::Sinusoid { frequency_hz, .. } = &w.profile {
                for a in 0..3 {
                    if frequency_hz[a].is_finite() && frequency_hz[a] > nyquist_hz {
                        c.push(
                            Field::Disturbance(i, DisturbanceField::Frequency(a)),
                            Rule::AboveNyquist(nyquist_hz),
                        );
                    }
                }
            }
        }
        c.problems
    }

    /// Every rule the controller's model breaks: the vehicle's own rules for each value it
    /// believes, and rotor coefficients only of a vehicle with rotors.
    fn model_problems(&self) -> Vec<Invalid<ModelField>> {
        let m = &self.model;
        let believed = self.vehicle.believed(m);
        let mut found: Vec<Invalid<ModelField>> = believed
            .problems()
            .into_iter()
            .filter_map(|p| {
                let field = match p.field {
                    VehicleField::Mass if m.mass_kg.is_some() => ModelField::Mass,
                    VehicleField::Inertia if m.inertia_kg_m2.is_some() => ModelField::Inertia,
                    VehicleField::Gravity if m.gravity_m_s2.is_some() => ModelField::Gravity,
                    _ => return None,
                };
                Some(Invalid {
                    field,
                    rule: p.rule,
                })
            })
            .collect();
        let mut c = Checker::new();
        for (field, value) in [
            (ModelField::ThrustCoefficient, m.thrust_coefficient_n_s2),
            (ModelField::MomentCoefficient, m.moment_coefficient_nm_s2),
        ] {
            if let Some(v) = value {
                if self.rotors.is_none() {
                    c.push(field, Rule::NeedsRotors);
                } else {
                    c.positive(field, v);
                }
            }
        }
        if let Some(layout) = &m.rotors {
            match &self.rotors {
                None => c.push(ModelField::Layout, Rule::NeedsRotors),
                Some(r) if layout.len() != r.params.rotors.len() => c.push(
                    ModelField::Layout,
                    Rule::RotorCountOfPlant(r.params.rotors.len()),
                ),
                Some(r) => {
                    for (i, rotor) in layout.iter().enumerate() {
                        c.coordinates(|a| ModelField::RotorPosition(i, a), &rotor.position_m);
                    }
                    // The plant's own rotor rules are the vehicle's problems; a believed
                    // layout that cannot allocate is the model's.
                    if c.is_clean()
                        && r.problems().is_empty()
                        && Mixer::new(&believed_rotors(&r.params, m)).is_none()
                    {
                        c.push(ModelField::Layout, Rule::RotorLayout);
                    }
                }
            }
        }
        found.extend(c.problems);
        found
    }
}

/// The rotor parameters the allocation believes: the plant's, with the model's
/// coefficients laid over.
fn believed_rotors(plant: &RotorParams, model: &ModelParams) -> RotorParams {
    let mut p = plant.clone();
    if let Some(k) = model.thrust_coefficient_n_s2 {
        p.thrust_coefficient_n_s2 = k;
    }
    if let Some(k) = model.moment_coefficient_nm_s2 {
        p.moment_coefficient_nm_s2 = k;
    }
    if let Some(rotors) = &model.rotors {
        p.rotors.clone_from(rotors);
    }
    p
}

fn lift<F, G>(found: Vec<Invalid<F>>, wrap: impl Fn(F) -> G) -> Vec<Invalid<G>> {
    found.into_iter().map(|p| p.map(&wrap)).collect()
}

/// The longest scenario name, characters (it is a label in tables and figure legends).
pub const NAME_MAX_CHARS: usize = 200;
/// The most waypoints a planner takes: a path of a thousand stops is already a long
/// survey, and the list is held in memory for the run.
pub const MAX_WAYPOINTS: usize = 1000;
/// The repulsive potential's exponents γ the report defines (§4).
pub const APF_GAMMAS: [u8; 2] = [2, 3];
/// Escape attempts before a run ends `stuck`: at least one, and few enough that a
/// run cannot spend its whole budget circling.
pub const ESCAPE_ATTEMPTS: (u32, u32) = (1, 1000);
/// The integration step's bounds, s: below 1 µs a run of seconds is millions of steps of
/// rounding; above 0.1 s RK4 is unstable for the report's gains.
pub const DT_S: (f64, f64) = (1e-6, 0.1);

/// Wind speeds, m/s, per component and for W₂₀ and the airspeed: beyond 1 km/s the air
/// is no wind a quadrotor flies in (a typo), and the drag's square would overflow sooner.
pub const WIND_SPEED_M_S: f64 = 1e3;
/// The discrete EMA's weight α per step: 1 is no filter (v = F); below 10⁻⁹ the planned
/// point would not move in any run (τ_f = Δt/α ≥ 10³ s even at the smallest step).
pub const EMA_ALPHA: (f64, f64) = (1e-9, 1.0);
/// The estimator's c₀ bounds, 1/s: above 10⁴ s⁻¹ (10 × a 1 kHz step rate) the estimate is
/// the raw per-step momentum residual; below 10⁻³ s⁻¹ it never converges in a run.
pub const ESTIMATOR_C0_1_S: (f64, f64) = (1e-3, 1e4);

impl EstimatorParams {
    /// Every rule the estimator's parameters break.
    pub fn problems(&self) -> Vec<Invalid<EstimatorField>> {
        let mut c = Checker::new();
        if !(ESTIMATOR_ORDERS.0..=ESTIMATOR_ORDERS.1).contains(&self.order) {
            c.push(EstimatorField::Order, Rule::OrderOutOfRange);
        }
        c.within(EstimatorField::C0, self.c0_1_s, ESTIMATOR_C0_1_S, "1/s");
        c.problems
    }
}

impl Disturbances {
    /// Every rule the wrench profiles and the wind break (the drag is the vehicle's).
    pub fn problems(&self) -> Vec<Invalid<Field>> {
        let speed = (-WIND_SPEED_M_S, WIND_SPEED_M_S);
        let mut out = Vec::new();
        for (i, w) in self.wrenches.iter().enumerate() {
            use DisturbanceField as F;
            let mut c = Checker::new();
            c.vec_finite(F::Force, &w.force_n);
            c.vec_finite(F::Torque, &w.torque_nm);
            match w.profile {
                Profile::Constant => {}
                Profile::Step { on_s, off_s } => {
                    c.finite(F::On, on_s);
                    // Off may be +∞ (never); any other value must be finite and later.
                    if off_s != f64::INFINITY
                        && c.finite(F::Off, off_s)
                        && on_s.is_finite()
                        && off_s <= on_s
                    {
                        c.push(F::Off, Rule::NotAbove(Other::StepOn));
                    }
                }
                Profile::Ramp { start_s, end_s } => {
                    let ok = c.finite(F::Start, start_s);
                    if c.finite(F::End, end_s) && ok && end_s <= start_s {
                        c.push(F::End, Rule::NotAbove(Other::RampStart));
                    }
                }
                Profile::Sinusoid {
                    frequency_hz,
                    phase_rad,
                } => {
                    for a in 0..3 {
                        c.non_negative(F::Frequency(a), frequency_hz[a]);
                    }
                    c.vec_finite(F::Phase, &phase_rad);
                }
            }
            out.extend(lift(c.problems, |f| Field::Disturbance(i, f)));
        }
        use WindField as F;
        let mut c = Checker::new();
        let wind = &self.wind;
        for a in 0..3 {
            c.within(F::Mean(a), wind.mean_m_s[a], speed, "m/s");
        }
        for (g, gust) in wind.gusts.iter().enumerate() {
            c.finite(F::GustStart(g), gust.start_s);
            c.positive(F::GustLength(g), gust.length_s);
            for a in 0..3 {
                c.within(F::GustAmplitude(g, a), gust.amplitude_m_s[a], speed, "m/s");
            }
        }
        // A speed > 0 and at most WIND_SPEED_M_S.
        let positive_speed = |c: &mut Checker<WindField>, f: WindField, x: f64| {
            if x.is_finite() && x > WIND_SPEED_M_S {
                c.push(
                    f,
                    Rule::Between {
                        lo: f64::MIN_POSITIVE,
                        hi: WIND_SPEED_M_S,
                        unit: "m/s",
                    },
                );
            } else {
                c.positive(f, x);
            }
        };
        if let Some(t) = &wind.turbulence {
            positive_speed(&mut c, F::W20, t.w20_m_s);
            c.positive(F::Altitude, t.altitude_m);
            if let Some(v) = t.airspeed_m_s {
                // Taylor's floor bounds a given airspeed too: at 1e-300 m/s the filters'
                // time constants L/V overflow and the first draw is a NaN.
                c.within(
                    F::Airspeed,
                    v,
                    (DRYDEN_MIN_AIRSPEED_M_S, WIND_SPEED_M_S),
                    "m/s",
                );
            }
        }
        out.extend(lift(c.problems, Field::Wind));
        out
    }
}

/// Physical bounds of a vehicle: from a 10 mg flapping-wing robot to a 100 t airframe,
/// with gravity from a small asteroid's to ten times Jupiter's. Outside them a value is a
/// typo or an attack (`mass_kg: 1e-320` "completed" with subnormal arithmetic), never a
/// vehicle.
pub const MASS_KG: (f64, f64) = (1e-5, 1e5);
/// Gravity's bounds, m/s² (see [`MASS_KG`]).
pub const GRAVITY_M_S2: (f64, f64) = (1e-3, 300.0);
/// Principal moments of inertia, kg·m²: a 10 mg body of 1 mm (1e-11) to a large airframe.
const INERTIA_KG_M2: (f64, f64) = (1e-12, 1e7);

impl Vehicle {
    /// Every rule the vehicle breaks.
    pub fn problems(&self) -> Vec<Invalid<VehicleField>> {
        use VehicleField as F;
        let mut c = Checker::new();
        c.within(F::Mass, self.mass_kg, MASS_KG, "kg");
        c.within(F::Gravity, self.gravity_m_s2, GRAVITY_M_S2, "m/s^2");
        c.non_negative(F::CollisionRadius, self.collision_radius_m);
        let i = &self.inertia_kg_m2;
        if i.iter().all(|x| x.is_finite()) {
            let asym = (i - i.transpose()).norm();
            if asym > 1e-9 * i.norm() {
                c.push(F::Inertia, Rule::NotSymmetric);
            } else if i.cholesky().is_none() {
                c.push(F::Inertia, Rule::NotPositiveDefinite);
            } else {
                let moments = i.symmetric_eigenvalues();
                let (lo, hi) = INERTIA_KG_M2;
                if moments.iter().any(|m| !(lo..=hi).contains(m)) {
                    c.push(F::Inertia, Rule::PrincipalMoments { lo, hi });
                }
            }
        } else {
            c.push(F::Inertia, Rule::NotAllFinite);
        }
        for i in 0..3 {
            c.non_negative(F::DragLinear(i), self.drag.linear_n_s_m[i]);
            c.non_negative(F::DragQuadratic(i), self.drag.quadratic_n_s2_m2[i]);
        }
        let l = &self.limits;
        if let Some(lo) = l.thrust_min_n {
            c.non_negative(F::ThrustMin, lo);
        }
        if let Some(hi) = l.thrust_max_n {
            c.positive(F::ThrustMax, hi);
            if let Some(lo) = l.thrust_min_n
                && hi.is_finite()
                && lo.is_finite()
                && hi <= lo
            {
                c.push(F::ThrustMax, Rule::NotAbove(Other::MinimumThrust));
            }
        }
        if let Some(t) = &l.torque_max_nm {
            for i in 0..3 {
                c.positive(F::TorqueMax(i), t[i]);
            }
        }
        c.problems
    }
}

impl InitialState {
    /// Every rule the initial state breaks.
    pub fn problems(&self) -> Vec<Invalid<InitialField>> {
        use InitialField as F;
        let mut c = Checker::new();
        c.coordinates(F::Position, &self.position_m);
        c.vec_finite(F::Velocity, &self.velocity_m_s);
        c.vec_finite(F::Euler, &self.euler_rad);
        c.vec_finite(F::Omega, &self.omega_rad_s);
        c.problems
    }
}

impl RunSettings {
    /// The settings of `s`, within `limits`.
    pub fn new(
        s: &SimulationParams,
        limits: &ResourceLimits,
    ) -> Result<RunSettings, Vec<Invalid<SimulationField>>> {
        use SimulationField as F;
        let mut c = Checker::new();
        if c.finite(F::Dt, s.dt_s) && !(DT_S.0..=DT_S.1).contains(&s.dt_s) {
            c.push(F::Dt, Rule::StepOutOfRange);
        }
        c.positive(F::Duration, s.duration_s);
        c.positive(F::OutputRate, s.output_rate_hz);
        c.positive(F::GoalTolerance, s.goal_tolerance_m);
        if !c.is_clean() {
            return Err(c.problems);
        }
        // Tolerate rounding in durations such as 50 / 0.001.
        let steps_f = (s.duration_s / s.dt_s * (1.0 - 1e-12)).ceil();
        if steps_f > limits.max_steps as f64 {
            c.push(
                F::Duration,
                Rule::TooManySteps {
                    steps: steps_f,
                    max: limits.max_steps,
                },
            );
            return Err(c.problems);
        }
        let steps = steps_f as u64;
        if s.output_rate_hz * s.dt_s > 1.0 + 1e-9 {
            c.push(F::OutputRate, Rule::RateAboveStep);
            return Err(c.problems);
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
                F::OutputRate,
                Rule::TooManyRows {
                    rows: settings.output_rows(),
                    max: limits.max_output_rows,
                },
            );
        }
        c.finish(settings)
    }
}

/// The rules of one solid's fields; `None` for the ground and clouds.
fn solid_problems(shape: &Shape) -> Option<Vec<Invalid<SolidField>>> {
    use SolidField as F;
    let mut c = Checker::new();
    match shape {
        Shape::Cylinder {
            center_xy_m,
            radius_m,
            height_m,
        } => {
            c.finite(F::CenterXy(0), center_xy_m[0]);
            c.finite(F::CenterXy(1), center_xy_m[1]);
            c.positive(F::Radius, *radius_m);
            c.positive(F::Height, *height_m);
        }
        Shape::Sphere { center_m, radius_m } => {
            c.vec_finite(F::Center, center_m);
            c.positive(F::Radius, *radius_m);
        }
        Shape::Box { min_m, max_m } => {
            c.vec_finite(F::Min, min_m);
            c.vec_finite(F::Max, max_m);
            for i in 0..3 {
                if min_m[i].is_finite() && max_m[i].is_finite() && max_m[i] <= min_m[i] {
                    c.push(F::Max(i), Rule::NotAbove(Other::MinimumCorner));
                }
            }
        }
        Shape::Ground | Shape::PointCloud(_) => return None,
    }
    Some(c.problems)
}

impl Shape {
    /// A cloud of explicit points, charged to `budget`: every point finite, at least one.
    pub fn cloud(
        points: Vec<Vec3>,
        budget: &mut CloudBudget,
    ) -> Result<Shape, Vec<Invalid<ObstacleField>>> {
        use ObstacleField as F;
        let mut c = Checker::new();
        if points.is_empty() {
            c.push(F::Points, Rule::Empty);
        }
        if !budget.charge(points.len() as u64) {
            c.push(F::Points, Rule::TooManyPoints(budget.max));
            return Err(c.problems);
        }
        for (i, p) in points.iter().enumerate() {
            c.vec_finite(|axis| F::Point(i, axis), p);
        }
        c.finish(())?;
        Ok(Shape::PointCloud(crate::world::KdTree::build(points)))
    }

    /// The surface of `solid` sampled into points about `spacing_m` apart (the report's
    /// "points generation"), charged to `budget` before a point is made.
    pub fn sampled(
        solid: &Shape,
        spacing_m: f64,
        budget: &mut CloudBudget,
    ) -> Result<Shape, Vec<Invalid<ObstacleField>>> {
        use ObstacleField as F;
        let mut c = Checker::new();
        c.positive(F::Spacing, spacing_m);
        match solid_problems(solid) {
            Some(found) => c.problems.extend(lift(found, ObstacleField::SampledSolid)),
            None => c.push(F::SampledShape, Rule::NotSolid),
        }
        c.finish(())?;
        let n = sample_count(solid, spacing_m).unwrap_or(0);
        if !budget.charge(n) {
            return Err(vec![Invalid {
                field: F::Spacing,
                rule: Rule::TooManySamples {
                    count: n,
                    max: budget.max,
                },
            }]);
        }
        Ok(Shape::PointCloud(crate::world::KdTree::build(
            sample_surface(solid, spacing_m).unwrap_or_default(),
        )))
    }
}

impl Obstacle {
    /// Every rule the obstacle breaks (a cloud's points were checked when it was built).
    pub fn problems(&self) -> Vec<Invalid<ObstacleField>> {
        use ObstacleField as F;
        let mut c = Checker::new();
        if let Some(k) = self.k_repulsive {
            c.positive(F::KRepulsive, k);
        }
        if let Some(e) = self.influence_m {
            c.positive(F::Influence, e);
        }
        if let Some(found) = solid_problems(&self.shape) {
            c.problems.extend(lift(found, F::Solid));
        }
        if let Shape::PointCloud(t) = &self.shape
            && t.is_empty()
        {
            c.push(F::Points, Rule::Empty);
        }
        c.problems
    }
}

fn world_problems(obstacles: &[Obstacle], limits: &ResourceLimits) -> Vec<Invalid<Field>> {
    if !limits.admits_obstacles(obstacles.len()) {
        return vec![Invalid {
            field: Field::Obstacles,
            rule: Rule::TooManyObstacles(limits.max_obstacles),
        }];
    }
    let mut out = Vec::new();
    let mut points = 0u64;
    for (i, o) in obstacles.iter().enumerate() {
        out.extend(lift(o.problems(), |f| Field::Obstacle(i, f)));
        if let Shape::PointCloud(t) = &o.shape {
            points += t.len() as u64;
        }
    }
    if points > limits.max_cloud_points {
        out.push(Invalid {
            field: Field::Obstacles,
            rule: Rule::TooManyPoints(limits.max_cloud_points),
        });
    }
    out
}
