//! Planners: each turns the scenario's goal into a [`Reference`] per step.
//! None depends on the controllers, nor on the vehicle's state: like the report's
//! Simulink planners, they generate the trajectory open loop ("offline").

mod min_snap;
mod potential_field;
mod rest_to_rest;
mod splines;

pub use min_snap::{Knot, MinSnap, Peaks, Unmet, refine_durations, scale_to_bounds, stretched};
pub use potential_field::{
    ApfForces, EscapeStrategy, Filter, ForceUse, PotentialField, PotentialFieldParams,
    SWITCH_RADIUS_M, StuckDetection, YawMode, attractive_force, attractive_potential,
    repulsive_force, repulsive_potential,
};
pub use rest_to_rest::{RestToRest, Waypoint, Waypoints, poly7_basis};
pub use splines::{
    Built, MAX_SAMPLES, MIN_SAMPLES, MinSnapParams, PINNED_ACCELERATION_M_S2, PINNED_SPEED_M_S,
    SampledParams, SnapWaypoint,
};

use crate::math::Vec3;
use crate::reference::Reference;

/// Something that happened inside a planner during one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlannerEvent {
    /// Force and progress stayed below their thresholds for the dwell time, far from the goal.
    LocalMinimum {
        /// Planned position at detection, m.
        position_m: Vec3,
    },
    /// An escape manoeuvre began.
    EscapeStarted {
        /// Planned position, m.
        position_m: Vec3,
    },
    /// The escape ended and the plain field took over again.
    EscapeEnded {
        /// Planned position, m.
        position_m: Vec3,
    },
    /// Stuck and no escape left: the run must end `stuck`.
    GaveUp {
        /// Planned position, m.
        position_m: Vec3,
    },
}

/// The planner of one run.
#[derive(Clone, Debug)]
pub enum Planner {
    /// 7th-order rest-to-rest polynomial.
    RestToRest(RestToRest),
    /// The polynomial through waypoints, stopping at each.
    Waypoints(Waypoints),
    /// A minimum-snap spline through knots (waypoints at speed, or a sampled reference).
    MinSnap(MinSnap),
    /// Artificial potential field.
    PotentialField(Box<PotentialField>),
}

impl Planner {
    /// The reference at the current planner time.
    #[inline]
    pub fn reference(&self, t_s: f64) -> Reference {
        match self {
            Planner::RestToRest(p) => p.reference(t_s),
            Planner::Waypoints(p) => p.reference(t_s),
            Planner::MinSnap(p) => p.reference(t_s),
            Planner::PotentialField(p) => p.reference(),
        }
    }

    /// Advances the planner's own state from `t_s` to `t_s + dt_s`.
    #[inline]
    pub fn advance(&mut self, t_s: f64, dt_s: f64) -> [Option<PlannerEvent>; 2] {
        match self {
            Planner::RestToRest(_) | Planner::Waypoints(_) | Planner::MinSnap(_) => [None, None],
            Planner::PotentialField(p) => p.advance(t_s, dt_s),
        }
    }

    /// The APF forces at the current planned position (zero for the polynomial).
    #[inline]
    pub fn forces(&self) -> ApfForces {
        match self {
            Planner::RestToRest(_) | Planner::Waypoints(_) | Planner::MinSnap(_) => {
                ApfForces::default()
            }
            Planner::PotentialField(p) => p.forces(),
        }
    }

    /// The goal position, m.
    pub fn goal_m(&self) -> Vec3 {
        match self {
            Planner::RestToRest(p) => p.goal_m(),
            Planner::Waypoints(p) => p.goal_m(),
            Planner::MinSnap(p) => p.goal_m(),
            Planner::PotentialField(p) => p.goal_m(),
        }
    }
}
