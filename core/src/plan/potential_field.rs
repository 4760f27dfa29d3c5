//! Artificial potential field planner (report §4; Khatib 1986) with local-minimum handling
//! (report §5).
//!
//! - Attraction, e = q_goal − q: f_a = k_a e for ‖e‖ < 1, k_a e/‖e‖ beyond (so ‖f_a‖ ≤ k_a).
//!   Potential U_a = ½ k_a ‖e‖² inside, k_a (‖e‖ − ½) outside (C¹ at ‖e‖ = 1).
//! - Repulsion of obstacle i within η ≤ η0,i:
//!   f_r,i = k_r,i/η² (1/η − 1/η0)^(γ−1) ∇η, the negative gradient of
//!   U_r,i = (k_r,i/γ)(1/η − 1/η0)^γ; zero beyond η0.
//! - The total force F(q) = f_a + Σ f_r,i drives the planned point through an
//!   exponential-moving-average filter ([`Filter`]), by default in continuous form with
//!   time constant τ_f:
//!   velocity use (the report's choice): v̇ = (F(q) − v)/τ_f, q̇ = v;
//!   acceleration use: ȧ = (F(q) − k_d v − a)/τ_f, v̇ = a, q̇ = v (k_d damps the otherwise
//!   undamped motion in the field).
//!   The planner integrates this ODE with RK4 at the simulation step. Jerk and snap follow
//!   by differentiating the filter once and twice; the time derivatives of F along the
//!   path come exactly from jets ([`crate::jet`]).
//! - The report's own law (§4, "an exponential moving average filter … at the exit of the
//!   block *calculate force*") is the discrete EMA of constant weight α per step Δt:
//!   v_{k+1} = (1 − α) v_k + α F(q_k), q_{k+1} = q_k + Δt v_{k+1} (acceleration use:
//!   a_{k+1} = (1 − α) a_k + α (F(q_k) − k_d v_k), v_{k+1} = v_k + Δt a_{k+1},
//!   q_{k+1} = q_k + Δt v_{k+1}). It is the semi-implicit Euler step of the continuous
//!   filter with τ_f = Δt/α, so it converges to it at first order as Δt → 0 with Δt/α
//!   fixed; its reference derivatives are the continuous filter's at that τ_f (the
//!   discrete path's differences tend to them at the same order).
//! - Local minimum: ‖F‖ below a threshold and the planned point moving less than a
//!   threshold for a dwell time, while far from the goal. Escapes: `None` (the run ends
//!   stuck), `RandomWalk` (the report's suggestion: field off, a seeded random
//!   collision-free heading for a while, field back on) and `Tangential` (deterministic:
//!   each repulsion gets a component turned 90° about the vertical, so the point circulates
//!   around the obstacle until it leaves every range of influence).

use crate::jet::{Jet, Real, V3};
use crate::math::{E3, Vec3, unwrap_angle};
use crate::reference::Reference;
use crate::rng::SplitMix64;
use std::sync::Arc;

use crate::world::World;

use super::PlannerEvent;

/// How the total force drives the planned point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ForceUse {
    /// The filtered force is the desired velocity (report §4).
    Velocity,
    /// The filtered force minus `damping_1_s`·v is the desired acceleration.
    Acceleration {
        /// Velocity damping k_d, 1/s (> 0).
        damping_1_s: f64,
    },
}

/// The exponential moving average between the force and the planned motion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Filter {
    /// First order in continuous time, integrated with RK4 at the simulation step.
    Continuous {
        /// τ_f, s (> 0).
        time_constant_s: f64,
    },
    /// The report's discrete EMA, one update per simulation step.
    Ema {
        /// The new value's weight α per step, in (0, 1]; τ_f = Δt/α.
        alpha: f64,
    },
}

impl Filter {
    /// The time constant τ_f, s, at simulation step `dt_s`.
    pub fn time_constant_s(&self, dt_s: f64) -> f64 {
        match *self {
            Filter::Continuous { time_constant_s } => time_constant_s,
            Filter::Ema { alpha } => dt_s / alpha,
        }
    }
}

/// Desired heading.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum YawMode {
    /// A constant yaw, rad.
    Constant(f64),
    /// Along the planned horizontal velocity once it exceeds `min_speed_m_s`; held below.
    AlongVelocity {
        /// Speed below which the last heading is held, m/s.
        min_speed_m_s: f64,
    },
}

/// Thresholds of the local-minimum detector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StuckDetection {
    /// Off: no local minimum is ever declared, so a vehicle caught in one hovers there
    /// until the run ends (`completed`), as a plain APF does; the report's experiments
    /// run with it on.
    pub enabled: bool,
    /// How long the condition must hold, s.
    pub dwell_s: f64,
    /// ‖F‖ below this counts as no force (units of the force).
    pub force_threshold: f64,
    /// Displacement over the dwell time below this counts as no progress, m.
    pub progress_threshold_m: f64,
    /// Closer than this to the goal is arrival, not a minimum, m.
    pub min_goal_distance_m: f64,
}

impl StuckDetection {
    /// The default detector: 2 s dwell, ‖F‖ < 0.02, < 5 cm of progress, > 0.5 m from the
    /// goal. With k_a = 0.8 the field is ≥ 0.8 in free flight and ‖F‖ < 0.02 near the goal
    /// only within 2.5 cm of it, so the thresholds separate a minimum from arrival.
    pub fn report() -> StuckDetection {
        StuckDetection {
            enabled: true,
            dwell_s: 2.0,
            force_threshold: 0.02,
            progress_threshold_m: 0.05,
            min_goal_distance_m: 0.5,
        }
    }
}

/// What to do in a local minimum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EscapeStrategy {
    /// Stop: the run ends `stuck`, as in the report.
    None,
    /// Field off, straight walk in a seeded random collision-free horizontal direction.
    RandomWalk {
        /// How long each walk lasts, s.
        duration_s: f64,
        /// Walk speed (the force during the walk), m/s.
        speed_m_s: f64,
        /// Walks allowed before giving up.
        max_attempts: u32,
    },
    /// Add `gain` × the repulsion turned 90° about the vertical until out of range.
    Tangential {
        /// Ratio of the tangential to the repulsive magnitude.
        gain: f64,
        /// Escapes allowed before giving up.
        max_attempts: u32,
    },
}

/// The distance to a waypoint at which the field moves on to the next, m: the course
/// projects' value (prior-art), small against the report's 3.5 m range of influence and
/// the 0.05 m goal tolerance alike.
pub const SWITCH_RADIUS_M: f64 = 0.05;

/// Parameters of the field; validated with the scenario.
#[derive(Clone, Debug, PartialEq)]
pub struct PotentialFieldParams {
    /// Goal, m.
    pub goal_m: Vec3,
    /// Points the attraction pulls towards in turn before the goal, m (none: the goal
    /// from the start).
    pub waypoints: Vec<Vec3>,
    /// The planned point's distance to its waypoint at which the attraction moves on to
    /// the next, m (> 0 with waypoints; the course projects use 0.05 m).
    pub switch_radius_m: f64,
    /// Attractive gain k_a (> 0).
    pub k_attractive: f64,
    /// Default repulsive gain k_r (> 0).
    pub k_repulsive: f64,
    /// Default range of influence η0, m (> 0).
    pub influence_m: f64,
    /// γ ∈ {2, 3}.
    pub gamma: u8,
    /// Velocity or acceleration use of the force.
    pub force_use: ForceUse,
    /// The EMA: continuous with a time constant, or the report's discrete law.
    pub filter: Filter,
    /// Heading.
    pub yaw: YawMode,
    /// Local-minimum detector.
    pub stuck: StuckDetection,
    /// Escape strategy.
    pub escape: EscapeStrategy,
}

impl PotentialFieldParams {
    /// The report's field (§4) towards `goal_m`: k_a 0.8, k_r 0.6, η0 3.5 m, γ 2, the force
    /// as the desired velocity through τ_f = 0.5 s (a start at k_a/τ_f = 1.6 m/s², about 9°
    /// of tilt, not a step), a constant heading 0, the default detector
    /// ([`StuckDetection::report`]) and no escape.
    pub fn report(goal_m: Vec3) -> PotentialFieldParams {
        PotentialFieldParams {
            goal_m,
            waypoints: Vec::new(),
            switch_radius_m: SWITCH_RADIUS_M,
            k_attractive: 0.8,
            k_repulsive: 0.6,
            influence_m: 3.5,
            gamma: 2,
            force_use: ForceUse::Velocity,
            filter: Filter::Continuous {
                time_constant_s: 0.5,
            },
            yaw: YawMode::Constant(0.0),
            stuck: StuckDetection::report(),
            escape: EscapeStrategy::None,
        }
    }
}

/// The forces at the planned point.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ApfForces {
    /// f_a.
    pub attractive: Vec3,
    /// Σ f_r,i.
    pub repulsive: Vec3,
    /// The force driving the filter (including escape terms).
    pub total: Vec3,
}

/// f_a(q) = k_a e (‖e‖ < 1) or k_a e/‖e‖, e = goal − q.
#[inline]
pub fn attractive_force<T: Real>(k_a: f64, goal_m: &Vec3, q: V3<T>) -> V3<T> {
    let e = V3::cst(goal_m).minus(q);
    let n = e.norm();
    if n.value() < 1.0 {
        e.times(T::cst(k_a))
    } else {
        e.times(T::cst(k_a) / n)
    }
}

/// U_a(q) = ½ k_a ‖e‖² (‖e‖ < 1) or k_a (‖e‖ − ½).
pub fn attractive_potential(k_a: f64, goal_m: &Vec3, q: &Vec3) -> f64 {
    let n = (goal_m - q).norm();
    if n < 1.0 {
        0.5 * k_a * n * n
    } else {
        k_a * (n - 0.5)
    }
}

/// Distances below this are treated as this (inside an obstacle the field is undefined;
/// the cap keeps the force finite, about 10⁶ k_r).
const ETA_FLOOR_M: f64 = 1e-3;

/// f_r = k_r/η² (1/η − 1/η0)^(γ−1) ∇η for η ≤ η0, else 0.
#[inline]
pub fn repulsive_force<T: Real>(k_r: f64, eta0_m: f64, gamma: u8, eta: T, grad: V3<T>) -> V3<T> {
    if eta.value() > eta0_m {
        return V3::zero();
    }
    let eta = if eta.value() < ETA_FLOOR_M {
        T::cst(ETA_FLOOR_M)
    } else {
        eta
    };
    let base = T::cst(1.0) / eta - T::cst(1.0 / eta0_m);
    let pow = if gamma >= 3 { base * base } else { base };
    grad.times(pow.scale(k_r) / (eta * eta))
}

/// U_r = (k_r/γ)(1/η − 1/η0)^γ for 0 < η ≤ η0, else 0.
pub fn repulsive_potential(k_r: f64, eta0_m: f64, gamma: u8, eta: f64) -> f64 {
    if eta > eta0_m {
        return 0.0;
    }
    let eta = eta.max(ETA_FLOOR_M);
    let base = 1.0 / eta - 1.0 / eta0_m;
    k_r / f64::from(gamma) * base.powi(i32::from(gamma))
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Mode {
    Field,
    Walking { direction: Vec3, until_s: f64 },
    Circulating { sign: f64 },
}

/// A running APF planner: parameters plus the filter state (q, v, a).
#[derive(Clone, Debug)]
pub struct PotentialField {
    params: PotentialFieldParams,
    world: Arc<World>,
    /// τ_f at the simulation step (fixed for a run).
    tau_s: f64,
    q_m: Vec3,
    v_m_s: Vec3,
    a_m_s2: Vec3,
    mode: Mode,
    escapes_used: u32,
    stuck_since: Option<(f64, Vec3)>,
    gave_up: bool,
    yaw_rad: f64,
    rng: SplitMix64,
    reference: Reference,
    forces: ApfForces,
    /// The waypoint the attraction pulls towards (the goal once past the last).
    target: usize,
    /// Where that is, m (kept with the index: the field reads it at every evaluation).
    target_m: Vec3,
}

/// The order-0 coefficients of jetted forces: the forces themselves.
fn f_values(f: &Forces<Jet>) -> ApfForces {
    ApfForces {
        attractive: f.attractive.value(),
        repulsive: f.repulsive.value(),
        total: f.total.value(),
    }
}

struct Forces<T> {
    attractive: V3<T>,
    repulsive: V3<T>,
    total: V3<T>,
}

impl PotentialField {
    /// A planner at rest at `start_m` with heading `start_yaw_rad`, stepped every `dt_s`
    /// (the discrete EMA's time constant depends on it); the random-walk escape draws
    /// its headings from `seed` (the scenario's).
    pub fn new(
        params: PotentialFieldParams,
        world: Arc<World>,
        start_m: Vec3,
        start_yaw_rad: f64,
        dt_s: f64,
        seed: u64,
    ) -> PotentialField {
        let yaw_rad = match params.yaw {
            YawMode::Constant(y) => y,
            YawMode::AlongVelocity { .. } => start_yaw_rad,
        };
        let mut p = PotentialField {
            tau_s: params.filter.time_constant_s(dt_s),
            params,
            world,
            q_m: start_m,
            v_m_s: Vec3::zeros(),
            a_m_s2: Vec3::zeros(),
            mode: Mode::Field,
            escapes_used: 0,
            stuck_since: None,
            gave_up: false,
            yaw_rad,
            rng: SplitMix64::new(seed),
            reference: Reference::hold(start_m, yaw_rad),
            forces: ApfForces::default(),
            target: 0,
            target_m: Vec3::zeros(),
        };
        p.pass_waypoints();
        p.refresh();
        p
    }

    /// The parameters.
    pub fn params(&self) -> &PotentialFieldParams {
        &self.params
    }

    /// The goal, m.
    pub fn goal_m(&self) -> Vec3 {
        self.params.goal_m
    }

    /// Where the attraction pulls now: the waypoint under way, then the goal, m.
    pub fn target_m(&self) -> Vec3 {
        self.target_m
    }

    /// Moves on past every waypoint the planned point is within the switch radius of.
    fn pass_waypoints(&mut self) {
        while self.target < self.params.waypoints.len()
            && (self.params.waypoints[self.target] - self.q_m).norm() < self.params.switch_radius_m
        {
            self.target += 1;
        }
        self.target_m = self
            .params
            .waypoints
            .get(self.target)
            .copied()
            .unwrap_or(self.params.goal_m);
    }

    /// The reference at the current state.
    #[inline]
    pub fn reference(&self) -> Reference {
        self.reference
    }

    /// The forces at the current planned point.
    #[inline]
    pub fn forces(&self) -> ApfForces {
        self.forces
    }

    /// True once the planner is stuck with no escape left.
    pub fn gave_up(&self) -> bool {
        self.gave_up
    }

    fn field<T: Real>(&self, q: V3<T>) -> Forces<T> {
        let p = &self.params;
        let attractive = attractive_force(p.k_attractive, &self.target_m, q);
        if let Mode::Walking { direction, .. } = self.mode {
            let walk = match p.escape {
                EscapeStrategy::RandomWalk { speed_m_s, .. } => speed_m_s,
                _ => 0.0,
            };
            return Forces {
                attractive,
                repulsive: V3::zero(),
                total: V3::cst(&(direction * walk)),
            };
        }
        let mut repulsive = V3::zero();
        let mut tangential = V3::zero();
        for o in &self.world.obstacles {
            let eta0 = o.influence_m.unwrap_or(p.influence_m);
            // Out of range, an obstacle adds nothing, nor do its derivatives: decide that
            // with the plain distance before computing a gradient (in jets, 3–4× dearer).
            if o.shape.signed_distance(&q.value()) > eta0 {
                continue;
            }
            let (eta, grad) = o.shape.distance(q);
            let f = repulsive_force(
                o.k_repulsive.unwrap_or(p.k_repulsive),
                eta0,
                p.gamma,
                eta,
                grad,
            );
            repulsive = repulsive.plus(f);
            if let Mode::Circulating { sign } = self.mode
                && !o.shape.is_ground()
            {
                // e3 × f, turned about the vertical: (−f_y, f_x, 0).
                let k = match p.escape {
                    EscapeStrategy::Tangential { gain, .. } => gain * sign,
                    _ => 0.0,
                };
                tangential = tangential.plus(V3(f.1.scale(-k), f.0.scale(k), T::cst(0.0)));
            }
        }
        Forces {
            attractive,
            repulsive,
            total: attractive.plus(repulsive).plus(tangential),
        }
    }

    fn filter_derivative(&self, q: &Vec3, v: &Vec3, a: &Vec3) -> (Vec3, Vec3, Vec3) {
        let f = self.field(V3::<f64>::cst(q)).total.value();
        self.filter_derivative_with(&f, v, a)
    }

    fn filter_derivative_with(&self, f: &Vec3, v: &Vec3, a: &Vec3) -> (Vec3, Vec3, Vec3) {
        let tau = self.tau_s;
        match self.params.force_use {
            ForceUse::Velocity => (*v, (f - v) / tau, Vec3::zeros()),
            ForceUse::Acceleration { damping_1_s } => (*v, *a, (f - v * damping_1_s - a) / tau),
        }
    }

    /// Recomputes the cached reference and forces from (q, v, a). One jet evaluation
    /// gives the force (its order-0 coefficient) and its two time derivatives.
    fn refresh(&mut self) {
        let tau = self.tau_s;
        let (q, v) = (self.q_m, self.v_m_s);
        // In velocity use the path's acceleration is the filter's, (F(q) − v)/τ, so F
        // is needed before the jet's path can be built: one plain evaluation, then the
        // jet. In acceleration use the path is known and the jet alone suffices.
        let (forces, acc, jerk, snap) = match self.params.force_use {
            ForceUse::Velocity => {
                let f = self.field(V3::<f64>::cst(&q));
                let acc = (f.total.value() - v) / tau;
                let fj = self.field(V3::<Jet>::path(&q, &v, &acc));
                let jerk = (fj.total.d1() - acc) / tau;
                let snap = (fj.total.d2() - jerk) / tau;
                (f_values(&fj), acc, jerk, snap)
            }
            ForceUse::Acceleration { damping_1_s } => {
                let acc = self.a_m_s2;
                let fj = self.field(V3::<Jet>::path(&q, &v, &acc));
                let jerk = (fj.total.value() - v * damping_1_s - acc) / tau;
                let snap = (fj.total.d1() - acc * damping_1_s - jerk) / tau;
                (f_values(&fj), acc, jerk, snap)
            }
        };
        let (yaw, yaw_rate, yaw_acc) = match self.params.yaw {
            YawMode::Constant(y) => (y, 0.0, 0.0),
            YawMode::AlongVelocity { min_speed_m_s } => {
                let d = v.x * v.x + v.y * v.y;
                if d.sqrt() > min_speed_m_s {
                    let yaw = unwrap_angle(self.yaw_rad, v.y.atan2(v.x));
                    let n = v.x * acc.y - v.y * acc.x;
                    let n_dot = v.x * jerk.y - v.y * jerk.x;
                    let d_dot = 2.0 * (v.x * acc.x + v.y * acc.y);
                    (yaw, n / d, (n_dot * d - n * d_dot) / (d * d))
                } else {
                    (self.yaw_rad, 0.0, 0.0)
                }
            }
        };
        self.yaw_rad = yaw;
        self.reference = Reference {
            position_m: q,
            velocity_m_s: v,
            acceleration_m_s2: acc,
            jerk_m_s3: jerk,
            snap_m_s4: snap,
            yaw_rad: yaw,
            yaw_rate_rad_s: yaw_rate,
            yaw_acceleration_rad_s2: yaw_acc,
        };
        self.forces = forces;
    }

    /// One step of the filter (RK4 of the continuous one, or one discrete EMA update),
    /// then the stuck detector and the escape logic. Returns at most two events (a
    /// minimum and the escape it starts, say).
    pub fn advance(&mut self, t_s: f64, dt_s: f64) -> [Option<PlannerEvent>; 2] {
        let (q, v, a) = (self.q_m, self.v_m_s, self.a_m_s2);
        if let Filter::Ema { alpha } = self.params.filter {
            // F(q_k) is cached by the last refresh.
            let f = self.forces.total;
            match self.params.force_use {
                ForceUse::Velocity => {
                    self.v_m_s = v * (1.0 - alpha) + f * alpha;
                }
                ForceUse::Acceleration { damping_1_s } => {
                    self.a_m_s2 = a * (1.0 - alpha) + (f - v * damping_1_s) * alpha;
                    self.v_m_s = v + self.a_m_s2 * dt_s;
                }
            }
            self.q_m = q + self.v_m_s * dt_s;
            self.pass_waypoints();
            self.refresh();
            return self.update_mode(t_s + dt_s);
        }
        // F(q) at the current state is cached by the last refresh: RK4's first stage.
        let k1 = self.filter_derivative_with(&self.forces.total, &v, &a);
        let h = 0.5 * dt_s;
        let k2 = self.filter_derivative(&(q + k1.0 * h), &(v + k1.1 * h), &(a + k1.2 * h));
        let k3 = self.filter_derivative(&(q + k2.0 * h), &(v + k2.1 * h), &(a + k2.2 * h));
        let k4 = self.filter_derivative(&(q + k3.0 * dt_s), &(v + k3.1 * dt_s), &(a + k3.2 * dt_s));
        let w = dt_s / 6.0;
        self.q_m = q + (k1.0 + (k2.0 + k3.0) * 2.0 + k4.0) * w;
        self.v_m_s = v + (k1.1 + (k2.1 + k3.1) * 2.0 + k4.1) * w;
        self.a_m_s2 = a + (k1.2 + (k2.2 + k3.2) * 2.0 + k4.2) * w;
        self.pass_waypoints();
        self.refresh();
        self.update_mode(t_s + dt_s)
    }

    fn update_mode(&mut self, t_s: f64) -> [Option<PlannerEvent>; 2] {
        let position_m = self.q_m;
        match self.mode {
            Mode::Walking { until_s, .. } => {
                if t_s >= until_s {
                    self.mode = Mode::Field;
                    self.stuck_since = None;
                    self.refresh();
                    return [Some(PlannerEvent::EscapeEnded { position_m }), None];
                }
                return [None, None];
            }
            Mode::Circulating { .. } => {
                if self.forces.repulsive.norm_squared() == 0.0 {
                    self.mode = Mode::Field;
                    self.stuck_since = None;
                    self.refresh();
                    return [Some(PlannerEvent::EscapeEnded { position_m }), None];
                }
            }
            Mode::Field => {}
        }
        if self.gave_up {
            return [None, None];
        }
        let s = self.params.stuck;
        if !s.enabled {
            return [None, None];
        }
        // A waypoint is its leg's goal: a field resting at one is not stuck.
        let far = (self.target_m() - position_m).norm() > s.min_goal_distance_m;
        if !(far && self.forces.total.norm() < s.force_threshold) {
            self.stuck_since = None;
            return [None, None];
        }
        let (since_t, since_q) = *self.stuck_since.get_or_insert((t_s, position_m));
        if t_s - since_t < s.dwell_s {
            return [None, None];
        }
        if (position_m - since_q).norm() >= s.progress_threshold_m {
            // Slow but moving: restart the window from here.
            self.stuck_since = Some((t_s, position_m));
            return [None, None];
        }
        let minimum = Some(PlannerEvent::LocalMinimum { position_m });
        self.stuck_since = None;
        let allowed = match self.params.escape {
            EscapeStrategy::None => 0,
            EscapeStrategy::RandomWalk { max_attempts, .. }
            | EscapeStrategy::Tangential { max_attempts, .. } => max_attempts,
        };
        if self.escapes_used >= allowed {
            self.gave_up = true;
            return [minimum, Some(PlannerEvent::GaveUp { position_m })];
        }
        self.escapes_used += 1;
        self.mode = match self.params.escape {
            EscapeStrategy::RandomWalk {
                duration_s,
                speed_m_s,
                ..
            } => Mode::Walking {
                direction: self.pick_walk_direction(speed_m_s * duration_s),
                until_s: t_s + duration_s,
            },
            EscapeStrategy::Tangential { .. } => {
                // Turn towards the goal's side when there is one; at an exactly symmetric
                // minimum (the report's trap) the tie goes to +1, deterministically.
                let f = self.forces.repulsive;
                let turned = Vec3::new(-f.y, f.x, 0.0);
                let side = turned.dot(&(self.target_m() - position_m));
                let scale = f.norm() * (self.target_m() - position_m).norm();
                Mode::Circulating {
                    sign: if side < -1e-9 * scale { -1.0 } else { 1.0 },
                }
            }
            EscapeStrategy::None => Mode::Field,
        };
        self.refresh();
        [minimum, Some(PlannerEvent::EscapeStarted { position_m })]
    }

    /// A horizontal unit direction whose straight walk of `length_m` keeps at least half
    /// the current clearance; the best of 32 seeded draws if none does.
    fn pick_walk_direction(&mut self, length_m: f64) -> Vec3 {
        let here = self
            .world
            .clearance(&self.q_m)
            .map_or(f64::INFINITY, |(c, _)| c);
        let required = 0.5 * here;
        let mut best = (f64::NEG_INFINITY, E3);
        for _ in 0..32 {
            let angle = std::f64::consts::TAU * self.rng.next_f64();
            let dir = Vec3::new(angle.cos(), angle.sin(), 0.0);
            let worst = (1..=10)
                .map(|k| {
                    let p = self.q_m + dir * (length_m * f64::from(k) / 10.0);
                    self.world.clearance(&p).map_or(f64::INFINITY, |(c, _)| c)
                })
                .fold(f64::INFINITY, f64::min);
            if worst >= required {
                return dir;
            }
            if worst > best.0 {
                best = (worst, dir);
            }
        }
        best.1
    }
}
