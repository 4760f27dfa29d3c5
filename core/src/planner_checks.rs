//! The planner's checks: every rule a planner's parameters break on their own, and the
//! points its reference must reach (the scenario holds them clear of every obstacle).
//! Beside [`PlannerParams`] rather than in `scenario.rs`, which builds on them.

use crate::check::{Checker, Invalid, Rule};
use crate::field::PlannerField;
use crate::math::Vec3;
use crate::plan::{EscapeStrategy, Filter, ForceUse, YawMode};
use crate::scenario::{APF_GAMMAS, EMA_ALPHA, ESCAPE_ATTEMPTS, MAX_WAYPOINTS, PlannerParams};

impl PlannerParams {
    /// The points the reference must reach, each as a whole field: they must be clear of
    /// every obstacle (the ground included).
    pub(crate) fn points(&self) -> Vec<(PlannerField, Vec3)> {
        use PlannerField as F;
        match self {
            PlannerParams::RestToRest(r) => vec![(F::GoalPoint, r.goal_m)],
            PlannerParams::Waypoints(w) => (w.waypoints.iter().enumerate())
                .map(|(i, p)| (F::WaypointPoint(i), p.position_m))
                .collect(),
            PlannerParams::MinSnap(w) => (w.waypoints.iter().enumerate())
                .map(|(i, p)| (F::WaypointPoint(i), p.position_m))
                .collect(),
            PlannerParams::Sampled(s) => (s.position_m.iter().enumerate())
                .map(|(i, p)| (F::SamplePoint(i), *p))
                .collect(),
            PlannerParams::PotentialField(a) => (a.waypoints.iter().enumerate())
                .map(|(i, p)| (F::ApfWaypointPoint(i), *p))
                .chain([(F::GoalPoint, a.goal_m)])
                .collect(),
        }
    }
}

impl PlannerParams {
    /// Every rule the planner's parameters break.
    pub fn problems(&self) -> Vec<Invalid<PlannerField>> {
        use PlannerField as F;
        let mut c = Checker::new();
        match self {
            PlannerParams::RestToRest(r) => {
                c.coordinates(F::Goal, &r.goal_m);
                c.finite(F::GoalYaw, r.goal_yaw_rad);
                c.positive(F::ArrivalTime, r.arrival_time_s);
                c.non_negative(F::StartTime, r.start_time_s);
            }
            PlannerParams::Waypoints(w) => {
                waypoint_count(&mut c, w.waypoints.len(), true);
                for (i, p) in w.waypoints.iter().enumerate() {
                    c.coordinates(|axis| F::WaypointPosition(i, axis), &p.position_m);
                    c.finite(F::WaypointYaw(i), p.yaw_rad);
                    c.positive(F::WaypointDuration(i), p.duration_s);
                }
                c.non_negative(F::StartTime, w.start_time_s);
            }
            PlannerParams::MinSnap(w) => return w.problems(MAX_WAYPOINTS),
            PlannerParams::Sampled(samples) => return samples.problems(),
            PlannerParams::PotentialField(a) => {
                c.coordinates(F::Goal, &a.goal_m);
                waypoint_count(&mut c, a.waypoints.len(), false);
                for (i, p) in a.waypoints.iter().enumerate() {
                    c.coordinates(|axis| F::ApfWaypoint(i, axis), p);
                }
                if !a.waypoints.is_empty() {
                    c.positive(F::SwitchRadius, a.switch_radius_m);
                }
                c.positive(F::KAttractive, a.k_attractive);
                c.positive(F::KRepulsive, a.k_repulsive);
                c.positive(F::Influence, a.influence_m);
                if !APF_GAMMAS.contains(&a.gamma) {
                    c.push(F::Gamma, Rule::NotTwoOrThree);
                }
                match a.filter {
                    Filter::Continuous { time_constant_s } => {
                        c.positive(F::FilterTimeConstant, time_constant_s);
                    }
                    Filter::Ema { alpha } => {
                        c.within(F::FilterAlpha, alpha, EMA_ALPHA, "");
                    }
                }
                if let ForceUse::Acceleration { damping_1_s } = a.force_use {
                    c.positive(F::Damping, damping_1_s);
                }
                match a.yaw {
                    YawMode::Constant(y) => {
                        c.finite(F::YawConstant, y);
                    }
                    YawMode::AlongVelocity { min_speed_m_s } => {
                        c.positive(F::YawMinSpeed, min_speed_m_s);
                    }
                }
                c.positive(F::StuckDwell, a.stuck.dwell_s);
                c.positive(F::StuckForce, a.stuck.force_threshold);
                c.positive(F::StuckProgress, a.stuck.progress_threshold_m);
                c.positive(F::StuckGoalDistance, a.stuck.min_goal_distance_m);
                let attempts = match a.escape {
                    EscapeStrategy::None => None,
                    EscapeStrategy::RandomWalk {
                        duration_s,
                        speed_m_s,
                        max_attempts,
                    } => {
                        c.positive(F::EscapeDuration, duration_s);
                        c.positive(F::EscapeSpeed, speed_m_s);
                        Some(max_attempts)
                    }
                    EscapeStrategy::Tangential { gain, max_attempts } => {
                        c.positive(F::EscapeGain, gain);
                        Some(max_attempts)
                    }
                };
                if attempts.is_some_and(|n| !(ESCAPE_ATTEMPTS.0..=ESCAPE_ATTEMPTS.1).contains(&n)) {
                    c.push(F::EscapeAttempts, Rule::AttemptsOutOfRange);
                }
            }
        }
        c.problems
    }
}

/// A waypoint list's size: at most [`MAX_WAYPOINTS`], and not empty where the list is the
/// whole path.
fn waypoint_count(c: &mut Checker<PlannerField>, n: usize, required: bool) {
    if required && n == 0 {
        c.push(PlannerField::Waypoints, Rule::Empty);
    } else if n > MAX_WAYPOINTS {
        c.push(
            PlannerField::Waypoints,
            Rule::TooManyWaypoints(MAX_WAYPOINTS),
        );
    }
}
