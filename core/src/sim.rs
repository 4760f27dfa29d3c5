//! The run loop: planner → controller → saturation → plant, one fixed step at a time.
//! Each output sample goes to an [`Observer`], which may stop the run; nothing is
//! buffered here. A run always ends with an [`Outcome`], never a panic, and never emits a
//! non-finite number: a state that stops being finite ends the run as `diverged`, and the
//! last sample is the last finite state.

use std::ops::ControlFlow;

use crate::complementary::Complementary;
use crate::control::{ControlOutput, Controller, Sensed, SingularityKind};
use crate::disturbance::{Disturbances, Environment, External};
use crate::estimator::Estimator;
use crate::integrate::{Integrator, calm, step};
use crate::math::{
    E3, Vec3, Vec4, euler_zyx_from_rotation, quaternion_from_rotation, unwrap_angle,
};
use crate::metrics::{Metrics, MetricsAccumulator, Observation};
use crate::navigation::{Assessment, Eskf, StateEstimator, StateEstimatorParams};
use crate::plan::{Peaks, Planner, PlannerEvent};
use crate::reference::Reference;
use crate::rotor::{MAX_ROTORS, Mixer, RotorSet, RotorState};
use crate::scenario::Scenario;
use crate::sensor::{Imu, ImuSample, PositionSensor, specific_force_body};
use crate::state::{Command, State, Wrench};
use crate::vehicle::{SaturationFlags, Vehicle};

/// One output row. Frames: world NED unless said; angles rad; SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sample {
    /// Simulated time, s.
    pub t_s: f64,
    /// p, m.
    pub position_m: Vec3,
    /// v, m/s.
    pub velocity_m_s: Vec3,
    /// ZYX Euler angles (φ, θ, ψ), rad; ψ continuous (unwrapped).
    pub euler_rad: Vec3,
    /// Attitude quaternion (w, x, y, z), w ≥ 0.
    pub quaternion_wxyz: Vec4,
    /// Body angular velocity, rad/s.
    pub omega_rad_s: Vec3,
    /// p_d, m.
    pub ref_position_m: Vec3,
    /// v_d, m/s.
    pub ref_velocity_m_s: Vec3,
    /// a_d, m/s².
    pub ref_acceleration_m_s2: Vec3,
    /// ψ_d, rad.
    pub ref_yaw_rad: f64,
    /// e_p = p − p_d, m.
    pub position_error_m: Vec3,
    /// e_v = v − v_d, m/s.
    pub velocity_error_m_s: Vec3,
    /// e_η (hierarchical) or e_R (geometric), rad.
    pub attitude_error_rad: Vec3,
    /// ė_η or e_Ω, rad/s.
    pub rate_error_rad_s: Vec3,
    /// Applied thrust, N.
    pub thrust_n: f64,
    /// Applied body torque, N·m.
    pub torque_nm: Vec3,
    /// APF attraction at the planned point (zero for the polynomial).
    pub apf_attractive: Vec3,
    /// APF repulsion at the planned point.
    pub apf_repulsive: Vec3,
    /// Smallest clearance of the vehicle to any obstacle, m; `None` without obstacles.
    pub min_clearance_m: Option<f64>,
    /// The external wrench, the wind and the drag; `None` when nothing disturbs the
    /// vehicle ([`Scenario::is_disturbed`]).
    pub external: Option<External>,
    /// The estimator's wrench; `None` without an estimator.
    pub estimate: Option<Wrench>,
    /// The rotors' speeds and commands; `None` for the ideal wrench.
    pub rotors: Option<RotorSample>,
    /// The sensors' newest readings and the state estimate; `None` without sensors.
    pub sensing: Option<SensingSample>,
}

/// What the sensors read and the estimator believes at one sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SensingSample {
    /// The IMU's newest sample (held between samples); `None` without an IMU.
    pub imu: Option<ImuSample>,
    /// The newest fix delivered, m (world NED; held until the next; the initial position
    /// before the first); `None` without a position sensor.
    pub fix_position_m: Option<Vec3>,
    /// The estimate against the truth; `None` when the controllers get the truth.
    pub estimate: Option<Assessment>,
}

/// The rotors at one sample (the first [`Scenario::rotor_count`] entries are used).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RotorSample {
    /// ω_i now, rad/s.
    pub speeds_rad_s: [f64; MAX_ROTORS],
    /// The allocation's commands, rad/s.
    pub commands_rad_s: [f64; MAX_ROTORS],
}

/// Receives a run's samples.
pub trait Observer {
    /// Called once per output sample, in time order; `Break` stops the run (`stopped`).
    fn on_sample(&mut self, sample: &Sample) -> ControlFlow<()>;

    /// Called every [`POLL_EVERY_STEPS`] steps between samples so a cancellation is seen
    /// promptly even at low output rates.
    fn poll(&mut self, _t_s: f64) -> ControlFlow<()> {
        ControlFlow::Continue(())
    }
}

/// How often [`Observer::poll`] is called, in steps (≈ 0.5 ms of CPU at 2 M steps/s).
pub const POLL_EVERY_STEPS: u64 = 1024;

impl<F: FnMut(&Sample) -> ControlFlow<()>> Observer for F {
    fn on_sample(&mut self, sample: &Sample) -> ControlFlow<()> {
        self(sample)
    }
}

/// How a run ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    /// Ran to the end.
    Completed,
    /// APF: reached the goal within the tolerance (and ran to the end).
    GoalReached,
    /// APF: stuck in a local minimum with no escape left; the run ended there.
    Stuck,
    /// The vehicle touched an obstacle; the run ended there.
    Collided,
    /// The state became non-finite or exploded; the run ended at the last finite state.
    Diverged,
    /// The observer stopped the run.
    Stopped,
}

impl Outcome {
    /// Every outcome, in declaration order.
    pub const ALL: [Outcome; 6] = [
        Outcome::Completed,
        Outcome::GoalReached,
        Outcome::Stuck,
        Outcome::Collided,
        Outcome::Diverged,
        Outcome::Stopped,
    ];

    /// snake_case name for outputs.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::GoalReached => "goal_reached",
            Outcome::Stuck => "stuck",
            Outcome::Collided => "collided",
            Outcome::Diverged => "diverged",
            Outcome::Stopped => "stopped",
        }
    }
}

/// What an event says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EventKind {
    /// The controller entered a singular configuration (recorded on entry).
    Singularity(SingularityKind),
    /// The APF planner detected a local minimum at this planned position.
    LocalMinimum(Vec3),
    /// An escape began at this planned position.
    EscapeStarted(Vec3),
    /// The escape ended at this planned position.
    EscapeEnded(Vec3),
    /// The vehicle came within the goal tolerance at this position.
    GoalReached(Vec3),
    /// The vehicle touched obstacle `index` at this position.
    Collision {
        /// Position, m.
        position_m: Vec3,
        /// Index in the world's obstacles (the ground is last when enabled).
        obstacle: usize,
    },
    /// The state stopped being finite or exceeded the bounds.
    Diverged(&'static str),
    /// The reference goes faster or accelerates harder than its planner's bounds (logged
    /// at the start, with its peaks, when the planner was not asked to stretch time).
    ReferenceExceedsBounds(Peaks),
}

impl EventKind {
    /// snake_case name for outputs.
    pub fn name(&self) -> &'static str {
        match self {
            EventKind::Singularity(_) => "singularity",
            EventKind::LocalMinimum(_) => "local_minimum",
            EventKind::EscapeStarted(_) => "escape_started",
            EventKind::EscapeEnded(_) => "escape_ended",
            EventKind::GoalReached(_) => "goal_reached",
            EventKind::Collision { .. } => "collision",
            EventKind::Diverged(_) => "diverged",
            EventKind::ReferenceExceedsBounds(_) => "reference_exceeds_bounds",
        }
    }
}

/// A timed event.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Event {
    /// Simulated time, s.
    pub t_s: f64,
    /// What happened.
    pub kind: EventKind,
}

/// Everything a run reports besides its samples.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSummary {
    /// How it ended.
    pub outcome: Outcome,
    /// Simulated time at the end, s.
    pub end_time_s: f64,
    /// Summary metrics.
    pub metrics: Metrics,
    /// Events in time order (at most [`MAX_EVENTS`]).
    pub events: Vec<Event>,
    /// Events beyond [`MAX_EVENTS`] that were counted but not kept.
    pub events_dropped: u64,
}

/// Events kept per run; a chattering singularity must not grow the output without bound.
pub const MAX_EVENTS: usize = 256;

/// Bounds past which a finite state counts as diverged: 1000 km, 100 km/s, 10⁵ rad/s.
const MAX_POSITION_M: f64 = 1e6;
const MAX_SPEED_M_S: f64 = 1e5;
const MAX_RATE_RAD_S: f64 = 1e5;

struct EventLog {
    events: Vec<Event>,
    dropped: u64,
}

impl EventLog {
    /// The log with what is known before the first step.
    fn opening(mut self, scenario: &Scenario) -> EventLog {
        if let Some(peaks) = scenario.reference_exceeds {
            self.push(0.0, EventKind::ReferenceExceedsBounds(peaks));
        }
        self
    }

    fn push(&mut self, t_s: f64, kind: EventKind) {
        if self.events.len() < MAX_EVENTS {
            self.events.push(Event { t_s, kind });
        } else {
            self.dropped += 1;
        }
    }
}

fn divergence(s: &State) -> Option<&'static str> {
    // Every step asks this, and nearly always of a state well inside its bounds: one pass
    // of comparisons without branches says so (|x| ≤ bound is false for NaN and ±∞, and
    // for R finite is the bound), and only a state outside takes the named tests below.
    // The four tests in turn took ~215 instructions a step, 5 % of a report run
    // (callgrind, BENCHMARKS.md).
    let within = |v: &[f64], bound: f64| v.iter().fold(true, |ok, x| ok & (x.abs() <= bound));
    if within(s.position_m.as_slice(), MAX_POSITION_M)
        & within(s.velocity_m_s.as_slice(), MAX_SPEED_M_S)
        & within(s.omega_body_rad_s.as_slice(), MAX_RATE_RAD_S)
        & within(s.r_body_to_world.as_slice(), f64::MAX)
    {
        return None;
    }
    if !s.is_finite() {
        Some("non_finite_state")
    } else if s.position_m.amax() > MAX_POSITION_M {
        Some("position_beyond_1e6_m")
    } else if s.velocity_m_s.amax() > MAX_SPEED_M_S {
        Some("speed_beyond_1e5_m_s")
    } else if s.omega_body_rad_s.amax() > MAX_RATE_RAD_S {
        Some("rate_beyond_1e5_rad_s")
    } else {
        None
    }
}

/// The reason a step's inputs are not finite: the planner's reference or the
/// environment's wrench and wind (validated inputs never make them so; this is the guard
/// that no NaN from either reaches a sample, whatever a future model does). The rest of
/// a sample is the state (tested by [`divergence`] every step), the controller's output
/// (replaced when not finite, `Controller::compute`), the rotors' (from those) and the
/// filter's (which ends the run itself when it stops being finite).
// Asked of each sample written, not each step: at every step it cost 63 instructions
// (1.7 %, callgrind, report-1). One sum each, not a test per number: a NaN or ±∞ anywhere
// makes the sum non-finite (and finite values overflow it only near 1e308, far outside
// every bound, which is no flight either).
#[inline(always)]
fn non_finite_input(r: &Reference, e: &External) -> Option<&'static str> {
    let sum = |v: &Vec3| v.x + v.y + v.z;
    let reference = sum(&r.position_m)
        + sum(&r.velocity_m_s)
        + sum(&r.acceleration_m_s2)
        + sum(&r.jerk_m_s3)
        + sum(&r.snap_m_s4)
        + r.yaw_rad
        + r.yaw_rate_rad_s
        + r.yaw_acceleration_rad_s2;
    if !reference.is_finite() {
        return Some("non_finite_reference");
    }
    let environment =
        sum(&e.force_world_n) + sum(&e.torque_body_nm) + sum(&e.wind_m_s) + sum(&e.drag_world_n);
    if !environment.is_finite() {
        return Some("non_finite_environment");
    }
    None
}

/// The rotors over one step: their state, commanded speeds and the step's command, with
/// their speeds and wrench at the two offsets RK4's stages ask for (half the step, twice,
/// and the whole step) worked out once.
// Once a step, not at each stage: with the stage closure a call (the Stepper), each stage
// worked out its speeds and mixer product again, three times a step where the inlined
// loop before it had shared the two half-step stages; that was most of the rotor path's
// +21 % instructions (callgrind, `rotor_scenario`, BENCHMARKS.md).
struct StagedRotors<'a> {
    r: &'a RotorState,
    commands: &'a [f64; MAX_ROTORS],
    command: &'a Command,
    /// (offset's bits, speeds, thrust, torque) at half the step and at its end; an offset
    /// of NaN's bits (never asked for) when the integrator takes no such stage.
    staged: [(u64, [f64; MAX_ROTORS], f64, Vec3); 2],
}

impl<'a> StagedRotors<'a> {
    #[inline(always)]
    fn new(
        r: &'a RotorState,
        commands: &'a [f64; MAX_ROTORS],
        command: &'a Command,
        integrator: Integrator,
        dt_s: f64,
    ) -> StagedRotors<'a> {
        let at = |h: f64| {
            let speeds = r.speeds_at(commands, h);
            let (t, tau) = r.mixer.wrench(&speeds);
            (h.to_bits(), speeds, t, tau)
        };
        let none = (f64::NAN.to_bits(), [0.0; MAX_ROTORS], 0.0, Vec3::zeros());
        let staged = match integrator {
            // The offsets `integrate::step` asks for, computed as it computes them.
            Integrator::Rk4 => [at(0.5 * dt_s), at(dt_s)],
            Integrator::SemiImplicitEuler => [none, none],
        };
        StagedRotors {
            r,
            commands,
            command,
            staged,
        }
    }

    /// The speeds, thrust and torque `h_s` into the step.
    #[inline(always)]
    fn at(&self, h_s: f64) -> ([f64; MAX_ROTORS], f64, Vec3) {
        match self.staged.iter().find(|x| x.0 == h_s.to_bits()) {
            Some(&(_, speeds, t, tau)) => (speeds, t, tau),
            None => {
                let speeds = self.r.speeds_at(self.commands, h_s);
                let (t, tau) = self.r.mixer.wrench(&speeds);
                (speeds, t, tau)
            }
        }
    }
}

/// Adds to `w` how the rotors' wrench `h` into a step differs from their command, the
/// wrench of their speeds at the step's start in still air out of ground effect: the
/// speeds climb or fall towards their commands over the step ([`RotorState::speeds_at`]),
/// and the ground and the air (`wind_m_s`, world) add to each rotor's force at the stage's
/// state ([`RotorState::aero_extra`]).
// Inlined into each stage closure, with the ground and the air called out of line: as a
// call, or with those inlined, the lagging step took 19 % more instructions (callgrind,
// `rotor_scenario`), the mixer product then being a call with its arrays copied.
#[inline(always)]
fn add_rotor_change(rotors: &StagedRotors, (h, s): (f64, &State), wind_m_s: &Vec3, w: &mut Wrench) {
    let r = rotors.r;
    // At the step's start the speeds are the ones the command came from.
    let at_start = h.to_bits() == 0;
    if at_start && !r.has_stage_terms() {
        return;
    }
    let speeds = if at_start {
        r.speeds_rad_s
    } else {
        let (speeds, t_h, tau_h) = rotors.at(h);
        w.force_world_n -= s.r_body_to_world * E3 * (t_h - rotors.command.thrust_n);
        w.torque_body_nm += tau_h - rotors.command.torque_body_nm;
        speeds
    };
    if r.has_stage_terms() {
        let (force_body, torque_body) = r.aero_extra(&speeds, s, wind_m_s);
        w.force_world_n += s.r_body_to_world * force_body;
        w.torque_body_nm += torque_body;
    }
}

/// Flies a vehicle open loop, with no planner or controller: the rotors get `commands`,
/// one set a step (held over it, clipped to the speed limits), as a test stand drives
/// motors and as the cross-check against RotorPy does (`tests/it/rotorpy.rs`).
/// The plant is the run loop's: the same integrator, the same motor solution read at
/// each stage, the same environment. `each` sees the state and the rotor speeds after
/// every step (a turbulence in `disturbances` draws from seed 0). Inputs are trusted as a
/// [`Scenario`]'s are (the caller checks them); `None` when the rotors make no mixer.
#[allow(
    clippy::too_many_arguments,
    reason = "a test stand's every input, each used once"
)]
pub fn fly_open_loop(
    vehicle: &Vehicle,
    rotors: &RotorSet,
    disturbances: &Disturbances,
    integrator: Integrator,
    initial: &State,
    speeds_rad_s: &[f64; MAX_ROTORS],
    dt_s: f64,
    commands: impl IntoIterator<Item = [f64; MAX_ROTORS]>,
    mut each: impl FnMut(&State, &[f64; MAX_ROTORS]),
) -> Option<()> {
    let mixer = Mixer::new(&rotors.params)?;
    let (lo, hi) = (rotors.params.speed_min_rad_s, rotors.params.speed_max_rad_s);
    let mut r = RotorState::new(mixer, rotors.motor, dt_s).with_aero(rotors);
    r.spin_up(speeds_rad_s);
    let mut environment = Environment::new(disturbances, &vehicle.drag, dt_s, 0);
    let mut state = *initial;
    for (n, wanted) in commands.into_iter().enumerate() {
        let t = n as f64 * dt_s;
        let commands = wanted.map(|w| w.clamp(lo, hi));
        if r.is_ideal() {
            // No lag: the speeds are their commands from the step's start.
            r.spin_up(&commands);
        }
        let (thrust_n, torque_body_nm) = r.mixer.wrench(&r.speeds_rad_s);
        let command = Command {
            thrust_n,
            torque_body_nm,
        };
        let env = &environment;
        let rotors = StagedRotors::new(&r, &commands, &command, integrator, dt_s);
        state = step(integrator, vehicle, &state, &command, dt_s, |h, s| {
            stage_wrench(env, t, (h, s), Some(&rotors))
        });
        environment.advance();
        r.speeds_rad_s = r.speeds_at(&commands, dt_s);
        each(&state, &r.speeds_rad_s);
    }
    Some(())
}

/// Runs `scenario` from its initial state, reporting each sample to `observer`.
pub fn run(scenario: &Scenario, observer: &mut impl Observer) -> RunSummary {
    // Two loops, monomorphised apart: without sensors none of their stage is compiled in
    // (tested at each step, they cost 0.4–1.0 % more instructions on the report's runs,
    // callgrind, BENCHMARKS.md).
    if scenario.sensors.is_empty() {
        drive(Stepper::<false>::new(scenario), observer)
    } else {
        drive(Stepper::<true>::new(scenario), observer)
    }
}

fn drive<const SENSED: bool>(
    mut run: Stepper<'_, SENSED>,
    observer: &mut impl Observer,
) -> RunSummary {
    let outcome = loop {
        if let ControlFlow::Break(outcome) = run.step(observer) {
            break outcome;
        }
    };
    run.finish(outcome)
}

/// What the vehicle decided in one step, written and read in place by the stages of
/// [`Stepper::step`] (a field of the stepper, not a value passed between them: moving it
/// cost three copies of ~0.5 kB a step, +4 % instructions, measured with callgrind).
#[derive(Default)]
struct Tick {
    /// The step's start, s.
    t_s: f64,
    external: External,
    estimate: Option<Wrench>,
    out: ControlOutput,
    /// What the plant gets over the step (saturated; with rotors, their wrench now).
    command: Command,
    sat: SaturationFlags,
    /// The wrench the controller believes it asked for (with rotors, the allocation's).
    known: Command,
    /// The rotors' commanded speeds, rad/s.
    rotor_commands: Option<[f64; MAX_ROTORS]>,
    /// (clearance − radius, obstacle), m; `None` without obstacles.
    clearance: Option<(f64, usize)>,
    /// p − p_d, m.
    e_p: Vec3,
    /// v − v_d, m/s.
    e_v: Vec3,
}

/// One run in progress: the loop's state, advanced by [`Stepper::step`] through named
/// stages (sense, actuate, observe, report, integrate, advance). A new part of the loop is
/// a new stage or a field here, not an edit inside a long loop.
/// `SENSED`: the scenario has sensors (`sensing` is then `Some`); without, every sensing
/// stage is compiled out.
struct Stepper<'s, const SENSED: bool> {
    scenario: &'s Scenario,
    planner: Planner,
    controller: Controller,
    state: State,
    environment: Environment,
    estimator: Option<Estimator>,
    sensing: Option<Sensing>,
    /// The estimate at the step's start (kept for the wrench estimator, with a filter).
    sensing_before: State,
    rotors: Option<RotorState>,
    rotor_saturated: bool,
    metrics: MetricsAccumulator,
    log: EventLog,
    last_singularity: Option<SingularityKind>,
    /// ψ unwrapped over the samples written so far, rad.
    yaw_unwrapped: f64,
    goal_m: Vec3,
    /// [`Scenario::is_disturbed`], asked once.
    disturbed: bool,
    reached: bool,
    /// An outcome the planner decided in the last step, taken at the next.
    pending: Option<Outcome>,
    /// Steps taken.
    n: u64,
    /// The step under way.
    tick: Tick,
}

impl<'s, const SENSED: bool> Stepper<'s, SENSED> {
    fn new(scenario: &'s Scenario) -> Stepper<'s, SENSED> {
        let dt = scenario.settings.dt_s;
        let rotors = scenario
            .rotors
            .as_ref()
            .map(|(m, set)| RotorState::new(m.clone(), set.motor, dt).with_aero(set));
        let mut metrics = MetricsAccumulator::new(dt);
        if rotors.is_some() {
            metrics.with_rotors();
        }
        let planner = scenario.planner.clone();
        Stepper {
            scenario,
            goal_m: planner.goal_m(),
            disturbed: scenario.is_disturbed(),
            planner,
            controller: scenario.controller.clone(),
            state: scenario.initial,
            environment: Environment::new(
                &scenario.disturbances,
                &scenario.vehicle.drag,
                dt,
                scenario.seed,
            ),
            estimator: scenario.estimator.as_ref().map(|p| Estimator::new(p, dt)),
            sensing: Sensing::new(scenario),
            sensing_before: scenario.initial,
            rotors,
            rotor_saturated: false,
            metrics,
            log: EventLog {
                events: Vec::with_capacity(MAX_EVENTS),
                dropped: 0,
            }
            .opening(scenario),
            last_singularity: None,
            yaw_unwrapped: scenario.initial.euler_zyx_rad().z,
            reached: false,
            pending: None,
            n: 0,
            tick: Tick::default(),
        }
    }

    /// One step: every stage in order; `Break` with the outcome when the run ends.
    #[inline]
    fn step(&mut self, observer: &mut impl Observer) -> ControlFlow<Outcome> {
        let t = self.n as f64 * self.scenario.settings.dt_s;
        // A local, not a field of the tick: written in place (a field took a copy).
        let reference = self.planner.reference(t);
        self.sense(t, &reference);
        self.actuate();
        let terminal = self.observe();
        let due = self.report(observer, &reference, terminal)?;
        let next = self.integrate();
        // The sensors read the step's end, and the estimator takes what they read.
        let fault = self.navigate(&next);
        if let Some(reason) = divergence(&next).or(fault) {
            self.log
                .push(t + self.scenario.settings.dt_s, EventKind::Diverged(reason));
            if !due && non_finite_input(&reference, &self.tick.external).is_none() {
                // The run ends anyway; a stop request changes nothing.
                let _ = self.write(observer, &reference);
            }
            return ControlFlow::Break(Outcome::Diverged);
        }
        self.advance(&next);
        ControlFlow::Continue(())
    }

    /// The reference, the environment, what the controller is told, and its output.
    #[inline(always)]
    fn sense(&mut self, t_s: f64, reference: &Reference) {
        let tick = &mut self.tick;
        tick.t_s = t_s;
        tick.external = self.environment.at(t_s, &self.state);
        tick.estimate = self.estimator.as_ref().map(Estimator::estimate);
        let sensed = Sensed {
            external_force_n: tick.external.force_world_n,
            estimate: tick.estimate,
        };
        // The controllers run on the estimate when there is one, else on the truth.
        let believed = match &self.sensing {
            Some(s) if SENSED => s.believed(&self.state),
            _ => &self.state,
        };
        tick.out = self
            .controller
            .compute(&self.scenario.model, believed, reference, &sensed);
        tick.rotor_commands = None;
        tick.e_p = self.state.position_m - reference.position_m;
        tick.e_v = self.state.velocity_m_s - reference.velocity_m_s;
    }

    /// The actuator limits, then the rotors: the speeds commanded, the wrench the
    /// controller believes it asked for (the allocation's) and the one the rotors give now
    /// (their actual speeds).
    #[inline(always)]
    fn actuate(&mut self) {
        let tick = &mut self.tick;
        let (thrust, torque, sat) = self
            .scenario
            .vehicle
            .limits
            .saturate(tick.out.thrust_n, tick.out.torque_body_nm);
        tick.sat = sat;
        tick.command = Command {
            thrust_n: thrust,
            torque_body_nm: torque,
        };
        tick.known = tick.command;
        if let Some(r) = &mut self.rotors {
            // The model's mixer allocates when it believes other coefficients; the
            // plant's rotors then give their own wrench at those speeds.
            let believed = self.scenario.model_mixer.as_ref();
            let a = believed.unwrap_or(&r.mixer).allocate(thrust, &torque);
            self.rotor_saturated = a.saturated;
            // Spun up to the command (the first step, or no lag): the allocation's own
            // wrench is the rotors' (when the allocation's mixer is theirs).
            let (t_now, tau_now) = if self.n == 0 || r.is_ideal() {
                r.spin_up(&a.speeds_rad_s);
                match believed {
                    None => (a.thrust_n, a.torque_body_nm),
                    Some(_) => r.mixer.wrench(&r.speeds_rad_s),
                }
            } else {
                r.mixer.wrench(&r.speeds_rad_s)
            };
            tick.command = Command {
                thrust_n: t_now,
                torque_body_nm: tau_now,
            };
            tick.known = Command {
                thrust_n: a.thrust_n,
                torque_body_nm: a.torque_body_nm,
            };
            tick.rotor_commands = Some(a.speeds_rad_s);
        }
    }

    /// Clearance, events and metrics of the step's start; the outcome if the run ends here.
    #[inline(always)]
    fn observe(&mut self) -> Option<Outcome> {
        let tick = &mut self.tick;
        let t = tick.t_s;
        let state = &self.state;
        let settings = &self.scenario.settings;
        let clearance = if self.scenario.world.obstacles.is_empty() {
            None
        } else {
            let radius = self.scenario.vehicle.collision_radius_m;
            self.scenario
                .world
                .clearance(&state.position_m)
                .map(|(d, i)| (d - radius, i))
        };
        let out = &tick.out;
        if out.singularity != self.last_singularity {
            if let Some(kind) = out.singularity {
                self.log.push(t, EventKind::Singularity(kind));
            }
            self.last_singularity = out.singularity;
        }
        let first_reach = self.metrics.observe(
            &Observation {
                t_s: t,
                position_error_m: tick.e_p.norm(),
                velocity_error_m_s: tick.e_v.norm(),
                attitude_error_rad: out.attitude_error.norm(),
                thrust_n: tick.command.thrust_n,
                torque_nm: tick.command.torque_body_nm,
                clearance_m: clearance.map(|(d, _)| d),
                goal_distance_m: (state.position_m - self.goal_m).norm(),
                singular: out.singularity.is_some(),
            },
            settings.goal_tolerance_m,
        );
        if SENSED && let Some(e) = self.sensing.as_ref().and_then(Sensing::filter) {
            self.metrics.navigation(e.error_norms(state));
        }
        if let Some(w) = &tick.estimate {
            self.metrics.estimate(
                &(w.force_world_n - tick.external.force_world_n),
                &(w.torque_body_nm - tick.external.torque_body_nm),
            );
        }
        if first_reach {
            self.reached = true;
            self.log.push(t, EventKind::GoalReached(state.position_m));
        }
        tick.clearance = clearance;

        let mut terminal = self.pending.take();
        if terminal.is_none()
            && let Some((d, i)) = clearance
            && d < 0.0
        {
            self.log.push(
                t,
                EventKind::Collision {
                    position_m: state.position_m,
                    obstacle: i,
                },
            );
            terminal = Some(Outcome::Collided);
        }
        if terminal.is_none() && self.n == settings.steps {
            terminal = Some(match (&self.planner, self.reached) {
                (Planner::PotentialField(_), true) => Outcome::GoalReached,
                _ => Outcome::Completed,
            });
        }
        terminal
    }

    /// Writes the step's sample when it is due or the run ends here; `Break` when the run
    /// ends (its outcome, or `stopped` by the observer), else whether a sample was written.
    #[inline(always)]
    fn report(
        &mut self,
        observer: &mut impl Observer,
        reference: &Reference,
        terminal: Option<Outcome>,
    ) -> ControlFlow<Outcome, bool> {
        let due = self.n.is_multiple_of(self.scenario.settings.output_every);
        if due || terminal.is_some() {
            if let Some(reason) = non_finite_input(reference, &self.tick.external) {
                // The sample is not written: no NaN reaches an output.
                self.log.push(self.tick.t_s, EventKind::Diverged(reason));
                return ControlFlow::Break(Outcome::Diverged);
            }
            if self.write(observer, reference).is_break() {
                return ControlFlow::Break(terminal.unwrap_or(Outcome::Stopped));
            }
        }
        if let Some(o) = terminal {
            return ControlFlow::Break(o);
        }
        if self.n.is_multiple_of(POLL_EVERY_STEPS)
            && self.n > 0
            && observer.poll(self.tick.t_s).is_break()
        {
            return ControlFlow::Break(Outcome::Stopped);
        }
        ControlFlow::Continue(due)
    }

    /// Hands the sample of the step's start to the observer.
    fn write(&mut self, observer: &mut impl Observer, reference: &Reference) -> ControlFlow<()> {
        let tick = &self.tick;
        let state = &self.state;
        self.yaw_unwrapped = unwrap_angle(self.yaw_unwrapped, state.euler_zyx_rad().z);
        let mut euler = euler_zyx_from_rotation(&state.r_body_to_world);
        euler.z = self.yaw_unwrapped;
        let forces = self.planner.forces();
        observer.on_sample(&Sample {
            t_s: tick.t_s,
            position_m: state.position_m,
            velocity_m_s: state.velocity_m_s,
            euler_rad: euler,
            quaternion_wxyz: quaternion_from_rotation(&state.r_body_to_world),
            omega_rad_s: state.omega_body_rad_s,
            ref_position_m: reference.position_m,
            ref_velocity_m_s: reference.velocity_m_s,
            ref_acceleration_m_s2: reference.acceleration_m_s2,
            ref_yaw_rad: reference.yaw_rad,
            position_error_m: tick.e_p,
            velocity_error_m_s: tick.e_v,
            attitude_error_rad: tick.out.attitude_error,
            rate_error_rad_s: tick.out.rate_error,
            thrust_n: tick.command.thrust_n,
            torque_nm: tick.command.torque_body_nm,
            apf_attractive: forces.attractive,
            apf_repulsive: forces.repulsive,
            min_clearance_m: tick.clearance.map(|(d, _)| d),
            external: self.disturbed.then_some(tick.external),
            estimate: tick.estimate,
            rotors: self
                .rotors
                .as_ref()
                .zip(tick.rotor_commands)
                .map(|(r, commands_rad_s)| RotorSample {
                    speeds_rad_s: r.speeds_rad_s,
                    commands_rad_s,
                }),
            sensing: self
                .sensing
                .as_ref()
                .filter(|_| SENSED)
                .map(|s| SensingSample {
                    imu: s.last_imu,
                    fix_position_m: s.last_fix_m,
                    estimate: s.assess(state),
                }),
        })
    }

    /// The plant over one step under the tick's command and the environment.
    #[inline(always)]
    fn integrate(&self) -> State {
        let tick = &self.tick;
        let settings = &self.scenario.settings;
        let lagging = self
            .rotors
            .as_ref()
            .filter(|r| !r.is_ideal() || r.has_stage_terms())
            .zip(tick.rotor_commands.as_ref())
            .map(|(r, commands)| {
                StagedRotors::new(
                    r,
                    commands,
                    &tick.command,
                    settings.integrator,
                    settings.dt_s,
                )
            });
        let (env, t) = (&self.environment, tick.t_s);
        // Each case monomorphised apart, the rotors' presence a constant inside its
        // closure: one closure testing it at each of RK4's four stages took 4 % more
        // instructions undisturbed and 3 % more disturbed (callgrind, BENCHMARKS.md).
        match lagging {
            Some(rotors) => self.integrate_with(|h, s| stage_wrench(env, t, (h, s), Some(&rotors))),
            // An idle environment's stages ask it nothing (bit for bit the zero wrench).
            None if env.is_idle() => self.integrate_with(calm),
            None => self.integrate_with(|h, s| stage_wrench(env, t, (h, s), None)),
        }
    }

    /// One step of the integrator under the tick's command and `wrench` at each stage.
    #[inline(always)]
    fn integrate_with(&self, wrench: impl Fn(f64, &State) -> Wrench) -> State {
        let settings = &self.scenario.settings;
        step(
            settings.integrator,
            &self.scenario.vehicle,
            &self.state,
            &self.tick.command,
            settings.dt_s,
            wrench,
        )
    }

    /// The sensors at the step's end (`next`), and the state estimator on what they
    /// read; the filter's fault, if it fails.
    #[inline(always)]
    fn navigate(&mut self, next: &State) -> Option<&'static str> {
        if !SENSED {
            return None;
        }
        let sensing = self.sensing.as_mut()?;
        let step = self.n + 1;
        if let Some(f) = sensing.filter() {
            self.sensing_before = *f.believed();
        }
        // The specific force only when the IMU samples (the end wrench costs a stage).
        let specific_force = match &sensing.imu {
            Some(imu) if step.is_multiple_of(imu.period_steps) => {
                let w = Self::end_wrench(
                    self.scenario,
                    &self.environment,
                    self.rotors.as_ref(),
                    &self.tick,
                    next,
                );
                // The plant's acceleration at the step's end: gravity, the thrust held
                // over the step, the external wrench (with the rotors' change).
                let v = &self.scenario.vehicle;
                let a = E3 * v.gravity_m_s2
                    + (w.force_world_n - next.r_body_to_world * E3 * self.tick.command.thrust_n)
                        / v.mass_kg;
                Some(specific_force_body(
                    &next.r_body_to_world,
                    &a,
                    v.gravity_m_s2,
                ))
            }
            _ => None,
        };
        let sensing = self.sensing.as_mut()?;
        let read = sensing.read(step, next, specific_force.as_ref());
        if read == Ok(true)
            && let Some(nees) = sensing.filter().and_then(|f| f.nees(next))
        {
            // The NEES after each fix (the posterior), not at every step: a 9×9
            // factorisation a step was a third of the filter's cost (callgrind).
            self.metrics.nees(nees);
        }
        read.err().map(|fault| fault.reason())
    }

    /// The external wrench (with the rotors' change over the step) at the step's end in
    /// `next`: what the last of the integrator's stages asked for.
    fn end_wrench(
        scenario: &Scenario,
        env: &Environment,
        rotors: Option<&RotorState>,
        tick: &Tick,
        next: &State,
    ) -> Wrench {
        let dt = scenario.settings.dt_s;
        let lagging = rotors
            .filter(|r| !r.is_ideal() || r.has_stage_terms())
            .zip(tick.rotor_commands.as_ref())
            .map(|(r, commands)| {
                // One stage asked for: nothing staged ahead.
                StagedRotors::new(
                    r,
                    commands,
                    &tick.command,
                    Integrator::SemiImplicitEuler,
                    dt,
                )
            });
        if lagging.is_none() && env.is_idle() {
            return Wrench::default();
        }
        stage_wrench(env, tick.t_s, (dt, next), lagging.as_ref())
    }

    /// Everything that moves on to the next step: the interval's metrics, the planner
    /// (and its events), the estimator, the environment, the rotors, the state.
    #[inline(always)]
    fn advance(&mut self, next: &State) {
        let tick = &self.tick;
        let t = tick.t_s;
        let dt = self.scenario.settings.dt_s;
        self.metrics.interval(
            &tick.command.torque_body_nm,
            &tick.sat,
            (next.position_m - self.state.position_m).norm(),
        );
        self.metrics.rotor_interval(self.rotor_saturated);
        for event in self.planner.advance(t, dt).into_iter().flatten() {
            match event {
                PlannerEvent::LocalMinimum { position_m } => {
                    self.log.push(t + dt, EventKind::LocalMinimum(position_m));
                }
                PlannerEvent::EscapeStarted { position_m } => {
                    self.log.push(t + dt, EventKind::EscapeStarted(position_m));
                }
                PlannerEvent::EscapeEnded { position_m } => {
                    self.log.push(t + dt, EventKind::EscapeEnded(position_m));
                }
                PlannerEvent::GaveUp { .. } => self.pending = Some(Outcome::Stuck),
            }
        }
        if let Some(e) = &mut self.estimator {
            // The estimator knows the commanded wrench, not the motors' lag, and the
            // state the controllers get (the estimate's, with a state estimator).
            let (from, to) = match self.sensing.as_ref().and_then(Sensing::filter) {
                Some(f) if SENSED => (&self.sensing_before, f.believed()),
                _ => (&self.state, next),
            };
            e.update(&self.scenario.model, from, to, &tick.known, dt);
        }
        self.environment.advance();
        if let (Some(r), Some(commands)) = (&mut self.rotors, &tick.rotor_commands) {
            r.speeds_rad_s = r.speeds_at(commands, dt);
        }
        self.state = *next;
        self.n += 1;
    }

    fn finish(self, outcome: Outcome) -> RunSummary {
        RunSummary {
            outcome,
            end_time_s: self.n as f64 * self.scenario.settings.dt_s,
            metrics: self.metrics.finish(),
            events: self.log.events,
            events_dropped: self.log.dropped,
        }
    }
}

/// The sensors and the state estimator as they run.
struct Sensing {
    imu: Option<Imu>,
    position: Option<PositionSensor>,
    filter: Option<StateEstimator>,
    /// The IMU's newest sample.
    last_imu: Option<ImuSample>,
    /// The newest fix delivered (the initial position before the first).
    last_fix_m: Option<Vec3>,
}

impl Sensing {
    /// The sensors of `scenario` and its estimator; `None` without sensors.
    fn new(scenario: &Scenario) -> Option<Sensing> {
        let s = &scenario.sensors;
        if s.is_empty() {
            return None;
        }
        let (dt, seed) = (scenario.settings.dt_s, scenario.seed);
        let imu = s.imu.as_ref().map(|p| Imu::new(p, dt, seed));
        let position = s
            .position
            .as_ref()
            .map(|p| PositionSensor::new(p, dt, seed));
        let imu_period = imu.as_ref().map_or(1, |i| i.period_steps);
        let (fix_period, latency) = position
            .as_ref()
            .map_or((1, 0), |p| (p.period_steps, p.latency_steps));
        let gravity = scenario.model.gravity_m_s2;
        let filter = match (&scenario.state_estimator, &s.imu, &s.position) {
            (Some(StateEstimatorParams::Eskf(tuning)), Some(i), Some(p)) => {
                Some(StateEstimator::Eskf(Eskf::new(
                    tuning,
                    i,
                    p,
                    &scenario.initial,
                    gravity,
                    dt,
                    (imu_period, fix_period, latency),
                )))
            }
            (Some(StateEstimatorParams::Complementary(gains)), Some(_), Some(_)) => {
                Some(StateEstimator::Complementary(Complementary::new(
                    gains,
                    &scenario.initial,
                    gravity,
                    (imu_period as f64 * dt, fix_period as f64 * dt),
                    (imu_period, latency),
                )))
            }
            _ => None,
        };
        Some(Sensing {
            last_fix_m: position.as_ref().map(|_| scenario.initial.position_m),
            imu,
            position,
            filter,
            last_imu: None,
        })
    }

    fn filter(&self) -> Option<&StateEstimator> {
        self.filter.as_ref()
    }

    /// The state the controllers get: the filter's, or the truth without one.
    #[inline]
    fn believed<'a>(&'a self, truth: &'a State) -> &'a State {
        self.filter.as_ref().map_or(truth, StateEstimator::believed)
    }

    /// The filter's estimate against `truth`.
    fn assess(&self, truth: &State) -> Option<Assessment> {
        let f = self.filter.as_ref()?;
        let biases = self
            .imu
            .as_ref()
            .map_or((Vec3::zeros(), Vec3::zeros()), |i| {
                (i.accel_bias_m_s2(), i.gyro_bias_rad_s())
            });
        Some(f.assess(truth, biases))
    }

    /// Reads the sensors at the end of step `step` in `state` (the IMU when due, with the
    /// true `specific_force`), then the filter propagates and fuses what came in; whether
    /// it fused a fix.
    fn read(
        &mut self,
        step: u64,
        state: &State,
        specific_force: Option<&Vec3>,
    ) -> Result<bool, crate::navigation::FilterFault> {
        let mut fused = false;
        if let (Some(imu), Some(f)) = (&mut self.imu, specific_force) {
            let m = imu.measure(&state.omega_body_rad_s, f);
            self.last_imu = Some(m);
            if let Some(filter) = &mut self.filter {
                filter.propagate(step, &m)?;
            }
        }
        if let Some(p) = &mut self.position {
            p.take(step, state);
            while let Some(fix) = p.deliver(step) {
                self.last_fix_m = Some(fix.position_m);
                if let Some(filter) = &mut self.filter {
                    filter.fuse(&fix)?;
                    fused = true;
                }
            }
        }
        Ok(fused)
    }
}

/// The external wrench at offset `h` into the step that starts at `t_s`, at the stage's
/// state `s`: the environment's, and with `rotors` (their state, commanded speeds, and the
/// step's command) the change of the rotors' own wrench over the step
/// ([`add_rotor_change`]). The one wrench every RK4 stage of the run loop and of
/// [`fly_open_loop`] asks for.
#[inline(always)]
fn stage_wrench(
    env: &Environment,
    t_s: f64,
    (h, s): (f64, &State),
    rotors: Option<&StagedRotors>,
) -> Wrench {
    let e = env.at(t_s + h, s);
    let mut w = e.wrench();
    if let Some(rotors) = rotors {
        add_rotor_change(rotors, (h, s), &e.wind_m_s, &mut w);
    }
    w
}
