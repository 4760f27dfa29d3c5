//! The two planners built on [`MinSnap`]: waypoints flown through at speed, and a
//! reference a user brings as samples. Their parameters as a scenario gives them, the
//! rules each value must meet (named by [`PlannerField`]), and the spline each builds:
//! knots from the start, durations refined when asked, time stretched to meet the bounds
//! when asked.

use crate::check::{Checker, Invalid, Rule};
use crate::field::PlannerField;
use crate::math::Vec3;
use crate::plan::min_snap::{Knot, MinSnap, Peaks, Unmet, refine_durations, scale_to_bounds};

/// Fewest samples of a sampled reference: the septic spline needs four points to be more
/// than the rest-to-rest polynomial, and fewer is not a recording of anything.
pub const MIN_SAMPLES: usize = 4;

/// Most samples of a sampled reference: 10⁵ (100 s at 1 kHz, or 1 000 s at 100 Hz) keeps
/// the spline's build under 0.1 s and an inline body of them under the request limit.
pub const MAX_SAMPLES: usize = 100_000;

/// The largest component of a pinned velocity, m/s: far beyond any vehicle, and small
/// enough that a spline's coefficients built from it stay finite over any leg.
pub const PINNED_SPEED_M_S: f64 = 1e3;

/// The largest component of a pinned acceleration, m/s² (about 1 000 g), as above.
pub const PINNED_ACCELERATION_M_S2: f64 = 1e4;

/// One waypoint of a minimum-snap reference, its defaults resolved.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SnapWaypoint {
    /// Where, m (NED).
    pub position_m: Vec3,
    /// The heading there, rad.
    pub yaw_rad: f64,
    /// How long the leg that ends here takes, s (> 0).
    pub duration_s: f64,
    /// The velocity pinned there, m/s.
    pub velocity_m_s: Option<Vec3>,
    /// The acceleration pinned there, m/s².
    pub acceleration_m_s2: Option<Vec3>,
}

/// Minimum snap through waypoints.
#[derive(Clone, Debug, PartialEq)]
pub struct MinSnapParams {
    /// 1 … `MAX_WAYPOINTS` points after the start, the last the goal.
    pub waypoints: Vec<SnapWaypoint>,
    /// When the path leaves the start, s.
    pub start_time_s: f64,
    /// Redistribute the legs' durations to lower the cost, their total kept.
    pub refine_times: bool,
    /// The fastest the reference may go, m/s.
    pub max_speed_m_s: Option<f64>,
    /// The largest acceleration the reference may ask, m/s².
    pub max_acceleration_m_s2: Option<f64>,
    /// Stretch time uniformly until the bounds are met (else they are only reported).
    pub time_scaling: bool,
}

/// A reference given as samples: a minimum-snap spline through every one, at its time.
#[derive(Clone, Debug, PartialEq)]
pub struct SampledParams {
    /// Sample times, s, strictly increasing.
    pub t_s: Vec<f64>,
    /// Positions, m (NED), one per time.
    pub position_m: Vec<Vec3>,
    /// Headings, rad, one per time.
    pub yaw_rad: Vec<f64>,
    /// Velocities pinned at each sample, m/s.
    pub velocity_m_s: Option<Vec<Vec3>>,
    /// Accelerations pinned at each sample, m/s².
    pub acceleration_m_s2: Option<Vec<Vec3>>,
}

/// A built spline with the peaks it exceeds its bounds by, if it does (bounds only
/// reported, not met by stretching).
#[derive(Clone, Debug, PartialEq)]
pub struct Built {
    /// The spline.
    pub spline: MinSnap,
    /// Its peaks, when they are above a bound.
    pub exceeded: Option<Peaks>,
}

impl MinSnapParams {
    /// Through `points_m` (NED) at heading `yaw_rad`, each leg `duration_s` long: nothing
    /// pinned, times as given, no bounds; the plain case benches and tests fly.
    pub fn through(points_m: &[[f64; 3]], yaw_rad: f64, duration_s: f64) -> MinSnapParams {
        MinSnapParams {
            waypoints: points_m
                .iter()
                .map(|p| SnapWaypoint {
                    position_m: Vec3::new(p[0], p[1], p[2]),
                    yaw_rad,
                    duration_s,
                    velocity_m_s: None,
                    acceleration_m_s2: None,
                })
                .collect(),
            start_time_s: 0.0,
            refine_times: false,
            max_speed_m_s: None,
            max_acceleration_m_s2: None,
            time_scaling: false,
        }
    }

    /// Every rule its values break on their own (`max_waypoints`: the list's limit; the
    /// first waypoint against the start is the scenario's rule).
    pub fn problems(&self, max_waypoints: usize) -> Vec<Invalid<PlannerField>> {
        use PlannerField as F;
        let mut c = Checker::new();
        if self.waypoints.is_empty() {
            c.push(F::Waypoints, Rule::Empty);
        } else if self.waypoints.len() > max_waypoints {
            c.push(F::Waypoints, Rule::TooManyWaypoints(max_waypoints));
        }
        for (i, p) in self.waypoints.iter().enumerate() {
            c.coordinates(|axis| F::WaypointPosition(i, axis), &p.position_m);
            if i > 0 && (p.position_m - self.waypoints[i - 1].position_m).norm() <= 0.0 {
                c.push(F::WaypointPoint(i), Rule::RepeatsPoint);
            }
            c.finite(F::WaypointYaw(i), p.yaw_rad);
            c.positive(F::WaypointDuration(i), p.duration_s);
            if let Some(v) = &p.velocity_m_s {
                pinned(
                    &mut c,
                    |a| F::WaypointVelocity(i, a),
                    v,
                    PINNED_SPEED_M_S,
                    "m/s",
                );
            }
            if let Some(a) = &p.acceleration_m_s2 {
                let at = |axis| F::WaypointAcceleration(i, axis);
                pinned(&mut c, at, a, PINNED_ACCELERATION_M_S2, "m/s^2");
            }
        }
        c.non_negative(F::StartTime, self.start_time_s);
        if let Some(v) = self.max_speed_m_s {
            c.positive(F::MaxSpeed, v);
        }
        if let Some(a) = self.max_acceleration_m_s2 {
            c.positive(F::MaxAcceleration, a);
        }
        c.problems
    }

    /// The knots: the start at rest at `start_time_s`, then each waypoint when its leg ends.
    pub fn knots(&self, start_m: Vec3, start_yaw_rad: f64) -> Vec<Knot> {
        let mut t = self.start_time_s;
        let mut knots = Vec::with_capacity(self.waypoints.len() + 1);
        knots.push(Knot {
            t_s: t,
            position_m: start_m,
            yaw_rad: start_yaw_rad,
            velocity_m_s: None,
            acceleration_m_s2: None,
        });
        for p in &self.waypoints {
            t += p.duration_s;
            knots.push(Knot {
                t_s: t,
                position_m: p.position_m,
                yaw_rad: p.yaw_rad,
                velocity_m_s: p.velocity_m_s,
                acceleration_m_s2: p.acceleration_m_s2,
            });
        }
        knots
    }

    /// The spline from `start_m`, refined and stretched as asked; a bound stretching
    /// cannot meet is a problem at its field (a pinned value above it, at the value's).
    pub fn build(
        &self,
        start_m: Vec3,
        start_yaw_rad: f64,
    ) -> Result<Built, Vec<Invalid<PlannerField>>> {
        let mut knots = self.knots(start_m, start_yaw_rad);
        if self.refine_times {
            let durations = refine_durations(&knots);
            let mut t = self.start_time_s;
            for (k, d) in knots.iter_mut().skip(1).zip(durations) {
                t += d;
                k.t_s = t;
            }
        }
        let bounded = self.max_speed_m_s.is_some() || self.max_acceleration_m_s2.is_some();
        if self.time_scaling && bounded {
            knots = scale_to_bounds(&knots, self.max_speed_m_s, self.max_acceleration_m_s2)
                .map_err(|unmet| self.unmet(unmet))?;
        }
        let spline = MinSnap::new(&knots);
        let peaks = spline.peaks();
        let over = self.max_speed_m_s.is_some_and(|m| peaks.speed_m_s > m)
            || self
                .max_acceleration_m_s2
                .is_some_and(|m| peaks.acceleration_m_s2 > m);
        Ok(Built {
            spline,
            exceeded: over.then_some(peaks),
        })
    }

    fn unmet(&self, unmet: Unmet) -> Vec<Invalid<PlannerField>> {
        // Knot 0 is the start: waypoint i is knot i + 1.
        let problem = match unmet {
            Unmet::PinnedSpeed(knot, value) => Invalid {
                field: PlannerField::WaypointPinnedVelocity(knot - 1),
                rule: Rule::PinnedAboveBound {
                    value,
                    limit: self.max_speed_m_s.unwrap_or(0.0),
                },
            },
            Unmet::PinnedAcceleration(knot, value) => Invalid {
                field: PlannerField::WaypointPinnedAcceleration(knot - 1),
                rule: Rule::PinnedAboveBound {
                    value,
                    limit: self.max_acceleration_m_s2.unwrap_or(0.0),
                },
            },
            Unmet::NotConverged(peaks) => {
                let speed_over = self.max_speed_m_s.is_some_and(|m| peaks.speed_m_s > m);
                if speed_over {
                    Invalid {
                        field: PlannerField::MaxSpeed,
                        rule: Rule::Unmet {
                            peak: peaks.speed_m_s,
                        },
                    }
                } else {
                    Invalid {
                        field: PlannerField::MaxAcceleration,
                        rule: Rule::Unmet {
                            peak: peaks.acceleration_m_s2,
                        },
                    }
                }
            }
        };
        vec![problem]
    }
}

impl SampledParams {
    /// Every rule its values break on their own.
    pub fn problems(&self) -> Vec<Invalid<PlannerField>> {
        use PlannerField as F;
        let mut c = Checker::new();
        let n = self.t_s.len();
        if n < MIN_SAMPLES {
            c.push(F::SampleTimes, Rule::TooFewSamples(MIN_SAMPLES));
        } else if n > MAX_SAMPLES {
            c.push(F::SampleTimes, Rule::TooManySamplePoints(MAX_SAMPLES));
        }
        let mut before = f64::NEG_INFINITY;
        for (i, &t) in self.t_s.iter().enumerate() {
            if c.finite(F::SampleTime(i), t) {
                if t <= before {
                    c.push(F::SampleTime(i), Rule::NotIncreasing);
                }
                before = t;
            }
        }
        if self.position_m.len() != n {
            c.push(F::SamplePositions, Rule::NotOnePerSample(n));
        }
        for (i, p) in self.position_m.iter().enumerate() {
            c.coordinates(|a| F::SamplePosition(i, a), p);
        }
        if self.yaw_rad.len() != n {
            c.push(F::SampleYaws, Rule::NotOnePerSample(n));
        }
        for (i, &y) in self.yaw_rad.iter().enumerate() {
            c.finite(F::SampleYaw(i), y);
        }
        if let Some(v) = &self.velocity_m_s {
            if v.len() != n {
                c.push(F::SampleVelocities, Rule::NotOnePerSample(n));
            }
            for (i, v) in v.iter().enumerate() {
                pinned(
                    &mut c,
                    |a| F::SampleVelocity(i, a),
                    v,
                    PINNED_SPEED_M_S,
                    "m/s",
                );
            }
        }
        if let Some(acc) = &self.acceleration_m_s2 {
            if acc.len() != n {
                c.push(F::SampleAccelerations, Rule::NotOnePerSample(n));
            }
            for (i, a) in acc.iter().enumerate() {
                let at = |axis| F::SampleAcceleration(i, axis);
                pinned(&mut c, at, a, PINNED_ACCELERATION_M_S2, "m/s^2");
            }
        }
        c.problems
    }

    /// The knots: one per sample (checked: lists of one length).
    pub fn knots(&self) -> Vec<Knot> {
        (0..self.t_s.len())
            .map(|i| Knot {
                t_s: self.t_s[i],
                position_m: self.position_m[i],
                yaw_rad: self.yaw_rad[i],
                velocity_m_s: self.velocity_m_s.as_ref().map(|v| v[i]),
                acceleration_m_s2: self.acceleration_m_s2.as_ref().map(|a| a[i]),
            })
            .collect()
    }

    /// The spline through every sample.
    pub fn build(&self) -> MinSnap {
        MinSnap::new(&self.knots())
    }
}

/// Each component of a pinned vector within ±`max`.
fn pinned(
    c: &mut Checker<PlannerField>,
    at: impl Fn(usize) -> PlannerField,
    v: &Vec3,
    max: f64,
    unit: &'static str,
) {
    for a in 0..3 {
        c.within(at(a), v[a], (-max, max), unit);
    }
}
