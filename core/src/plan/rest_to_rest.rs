//! Rest-to-rest 7th-order polynomial (the course template's `poly7`, report §3): per axis
//! and for yaw, p(t) = p0 + (pf − p0) σ(s), s = (t − t0)/T ∈ [0, 1], with
//! σ(s) = 35 s⁴ − 84 s⁵ + 70 s⁶ − 20 s⁷, the unique degree-7 polynomial with σ(0) = 0,
//! σ(1) = 1 and zero 1st, 2nd and 3rd derivatives at both ends (σ' = 140 s³ (1 − s)³).
//! Before t0 the start is held, from t0 + T the goal. Each piece holds from its start
//! (right-continuous, as the value at t governs the step from t): at t0 the polynomial,
//! whose snap σ''''(0) = 840 gives 840·Δp/T⁴ there (the snap jumps from zero), and at
//! t0 + T the hold, whose snap is zero (σ''''(1) = −840 jumps to it).

use crate::math::Vec3;
use crate::reference::Reference;

/// σ(s) and its first four derivatives with respect to s: the polynomial on [0, 1), the
/// holds before and from 1.
#[inline]
pub fn poly7_basis(s: f64) -> [f64; 5] {
    if s < 0.0 {
        return [0.0; 5];
    }
    if s >= 1.0 {
        return [1.0, 0.0, 0.0, 0.0, 0.0];
    }
    let s2 = s * s;
    let s3 = s2 * s;
    let s4 = s3 * s;
    [
        s4 * (35.0 + s * (-84.0 + s * (70.0 - 20.0 * s))),
        140.0 * s3 * (1.0 - s).powi(3),
        s2 * (420.0 + s * (-1680.0 + s * (2100.0 - 840.0 * s))),
        s * (840.0 + s * (-5040.0 + s * (8400.0 - 4200.0 * s))),
        840.0 + s * (-10080.0 + s * (25200.0 - 16800.0 * s)),
    ]
}

/// A validated rest-to-rest trajectory.
#[derive(Clone, Debug, PartialEq)]
pub struct RestToRest {
    /// Start position, m.
    pub start_m: Vec3,
    /// Goal position, m.
    pub goal_m: Vec3,
    /// Start yaw, rad.
    pub start_yaw_rad: f64,
    /// Goal yaw, rad.
    pub goal_yaw_rad: f64,
    /// When the motion starts, s.
    pub start_time_s: f64,
    /// Duration of the motion T (> 0), s.
    pub arrival_time_s: f64,
}

impl RestToRest {
    /// The reference at time `t_s`.
    #[inline]
    pub fn reference(&self, t_s: f64) -> Reference {
        let big_t = self.arrival_time_s;
        let s = (t_s - self.start_time_s) / big_t;
        let b = poly7_basis(s);
        let dp = self.goal_m - self.start_m;
        let dy = self.goal_yaw_rad - self.start_yaw_rad;
        let inv = 1.0 / big_t;
        let (i1, i2) = (inv, inv * inv);
        let (i3, i4) = (i2 * inv, i2 * i2);
        Reference {
            position_m: self.start_m + dp * b[0],
            velocity_m_s: dp * (b[1] * i1),
            acceleration_m_s2: dp * (b[2] * i2),
            jerk_m_s3: dp * (b[3] * i3),
            snap_m_s4: dp * (b[4] * i4),
            yaw_rad: self.start_yaw_rad + dy * b[0],
            yaw_rate_rad_s: dy * b[1] * i1,
            yaw_acceleration_rad_s2: dy * b[2] * i2,
        }
    }

    /// The goal position, m.
    pub fn goal_m(&self) -> Vec3 {
        self.goal_m
    }
}

/// One point a [`Waypoints`] trajectory stops at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// Where, m (NED).
    pub position_m: Vec3,
    /// The heading there, rad.
    pub yaw_rad: f64,
    /// How long the leg that ends here takes, s (> 0).
    pub duration_s: f64,
}

/// The rest-to-rest polynomial through waypoints: one [`RestToRest`] leg per waypoint,
/// from the previous point (the start, for the first) at rest to the next at rest, each
/// starting when the previous ends. Position and yaw and their first three derivatives
/// are continuous (zero at every waypoint); the snap jumps there, as it does at the start
/// and the end of one leg.
#[derive(Clone, Debug, PartialEq)]
pub struct Waypoints {
    /// The legs in time order (at least one).
    legs: Vec<RestToRest>,
}

impl Waypoints {
    /// From `start_m` with heading `start_yaw_rad`, moving at `start_time_s`, through
    /// `points` (at least one, each with a positive duration: a scenario checks them).
    pub fn new(
        start_m: Vec3,
        start_yaw_rad: f64,
        start_time_s: f64,
        points: &[Waypoint],
    ) -> Waypoints {
        let mut legs = Vec::with_capacity(points.len());
        let (mut from, mut yaw, mut t) = (start_m, start_yaw_rad, start_time_s);
        for p in points {
            legs.push(RestToRest {
                start_m: from,
                goal_m: p.position_m,
                start_yaw_rad: yaw,
                goal_yaw_rad: p.yaw_rad,
                start_time_s: t,
                arrival_time_s: p.duration_s,
            });
            (from, yaw, t) = (p.position_m, p.yaw_rad, t + p.duration_s);
        }
        Waypoints { legs }
    }

    /// The reference at time `t_s`: the leg under way (the first before the start, the
    /// last after the end; a leg's end is the next leg's start).
    #[inline]
    pub fn reference(&self, t_s: f64) -> Reference {
        let i = self
            .legs
            .partition_point(|l| l.start_time_s + l.arrival_time_s <= t_s)
            .min(self.legs.len() - 1);
        self.legs[i].reference(t_s)
    }

    /// The last waypoint, m.
    pub fn goal_m(&self) -> Vec3 {
        self.legs.last().map_or(Vec3::zeros(), RestToRest::goal_m)
    }
}
