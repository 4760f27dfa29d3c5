//! The vocabulary of validation: the [`Rule`] a value breaks, and [`Invalid`], a problem
//! that names its field by a typed core enum (never by a file's field name: the wire layer
//! owns the names and maps each field to its JSON pointer). [`Positive`] and [`Positive3`]
//! carry their check in their type: a gain that exists is finite, normal and > 0.

use std::fmt;

use crate::math::Vec3;

/// A rule a value breaks. Messages speak of the value, never of a file's field names.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Rule {
    /// NaN or ±∞.
    #[error("must be a finite number")]
    NotFinite,
    /// A matrix with a NaN or ±∞.
    #[error("must contain finite numbers")]
    NotAllFinite,
    /// ≤ 0.
    #[error("must be > 0")]
    NotPositive,
    /// Subnormal: no physical quantity in SI is this small, and the arithmetic on it is
    /// slow and inexact.
    #[error("must be > 0 and at least 2.2e-308")]
    Subnormal,
    /// < 0.
    #[error("must be >= 0")]
    Negative,
    /// Outside a closed range (a lowest of the smallest normal double reads "> 0").
    #[error("{}", between(*lo, *hi, unit))]
    Between {
        /// Lowest accepted.
        lo: f64,
        /// Highest accepted.
        hi: f64,
        /// The unit, as text.
        unit: &'static str,
    },
    /// A coordinate beyond ±1e6 m.
    #[error("must be within ±1e6 m")]
    TooFar,
    /// The step is outside 1 µs … 0.1 s.
    #[error("must be between 1e-6 and 0.1 s")]
    StepOutOfRange,
    /// Not a symmetric matrix.
    #[error("must be symmetric")]
    NotSymmetric,
    /// Not positive definite.
    #[error("must be positive definite")]
    NotPositiveDefinite,
    /// Principal moments of inertia outside their bounds.
    #[error("principal moments must be between {lo:e} and {hi:e} kg m^2")]
    PrincipalMoments {
        /// Lowest, kg·m².
        lo: f64,
        /// Highest, kg·m².
        hi: f64,
    },
    /// A maximum at or below its minimum.
    #[error("must be > {0}")]
    NotAbove(Other),
    /// A rotor count outside 4 … the maximum.
    #[error("must list 4 to {0} rotors")]
    RotorCount(usize),
    /// Rotors that cannot make thrust, roll, pitch and yaw independently.
    #[error(
        "must give thrust, roll, pitch and yaw independently: not every rotor on one line, not every rotor spinning the same way, each carrying part of the thrust"
    )]
    RotorLayout,
    /// An estimator order outside 1 … 4.
    #[error("must be between 1 and 4")]
    OrderOutOfRange,
    /// A duration shorter than one step of the run: the planner's polynomial over it has
    /// derivatives that scale as its inverse powers (snap as T⁻⁴), which overflow long
    /// before T reaches the smallest double, and no step could sample it.
    #[error("must be at least one step of the run ({0} s)")]
    BelowStep(f64),
    /// A frequency above the step's Nyquist rate: the step cannot represent it (and at
    /// 1e308 Hz, 2π f t overflows to a NaN).
    #[error("must be at most half the step rate ({0} Hz)")]
    AboveNyquist(f64),
    /// A believed layout whose rotor count is not the plant's.
    #[error("must list as many rotors as vehicle.rotors ({0})")]
    RotorCountOfPlant(usize),
    /// A rotor coefficient believed of a vehicle without rotors.
    #[error("needs vehicle.rotors (the allocation it is a coefficient of)")]
    NeedsRotors,
    /// Compensation asked of a scenario without an estimator.
    #[error("needs an estimator to compensate")]
    NeedsEstimator,
    /// A state estimator without the sensors it fuses.
    #[error("needs sensors.imu and sensors.position (the sensors it fuses)")]
    NeedsSensors,
    /// A complementary filter without attitude fixes.
    #[error(
        "needs sensors.imu and sensors.position with attitude_noise_rad (the attitude it corrects towards)"
    )]
    NeedsAttitudeFixes,
    /// A filter's rate above its IMU's.
    #[error("must be at most sensors.imu.rate_hz")]
    AboveImuRate,
    /// A duration that is not a whole number of steps.
    #[error("must be a whole number of steps of simulation.dt_s")]
    NotMultipleOfStep,
    /// A probability outside [0, 1).
    #[error("must be >= 0 and < 1")]
    NotProbability,
    /// A latency at or beyond the run's end.
    #[error("must be below simulation.duration_s")]
    LatencyBeyondRun,
    /// γ other than 2 or 3.
    #[error("must be 2 or 3")]
    NotTwoOrThree,
    /// An attempt count outside 1 … 1000.
    #[error("must be between 1 and 1000")]
    AttemptsOutOfRange,
    /// NUL or another control character in a name.
    #[error("must not contain control characters")]
    ControlCharacters,
    /// A name over 200 characters.
    #[error("must be at most 200 characters")]
    TooLong,
    /// An empty list.
    #[error("must not be empty")]
    Empty,
    /// A cloud sampled from something that is not a solid.
    #[error("must be a cylinder, sphere or box")]
    NotSolid,
    /// More waypoints than the limit.
    #[error("at most {0} waypoints are allowed")]
    TooManyWaypoints(usize),
    /// More obstacles than the limit.
    #[error("at most {0} obstacles are allowed")]
    TooManyObstacles(usize),
    /// More cloud points in all than the limit.
    #[error("too many cloud points: at most {0} in all")]
    TooManyPoints(u64),
    /// A sampled shape over the cloud budget.
    #[error("samples {count} points; at most {max} cloud points are allowed in all")]
    TooManySamples {
        /// Points the sampling gives.
        count: u64,
        /// The budget over all clouds.
        max: u64,
    },
    /// A duration needing more steps than the limit.
    #[error("needs {steps:.0} steps of dt; at most {max} are allowed")]
    TooManySteps {
        /// Steps needed.
        steps: f64,
        /// The limit.
        max: u64,
    },
    /// An output rate above one sample per step.
    #[error("must be at most 1/dt")]
    RateAboveStep,
    /// More output rows than the limit.
    #[error("gives {rows} output rows; at most {max} are allowed")]
    TooManyRows {
        /// Rows the run would give.
        rows: u64,
        /// The limit.
        max: u64,
    },
    /// A waypoint at the point before it: a leg of zero length.
    #[error("must differ from the point before it")]
    RepeatsPoint,
    /// A sample closer to the one before it than one step: the spline's snap over it
    /// scales as the gap's inverse fourth power, and no step could sample it.
    #[error("must be at least one step of the run ({0} s) after the sample before it")]
    CloserThanStep(f64),
    /// Sample times that do not increase.
    #[error("must be later than the sample before it")]
    NotIncreasing,
    /// Too few samples for the spline.
    #[error("must have at least {0} samples")]
    TooFewSamples(usize),
    /// Too many samples.
    #[error("at most {0} samples are allowed")]
    TooManySamplePoints(usize),
    /// A list whose length is not the sample count.
    #[error("must have one entry per sample time ({0})")]
    NotOnePerSample(usize),
    /// A pinned value above the bound it must meet.
    #[error("has a norm of {value:.6}, above the reference's bound ({limit})")]
    PinnedAboveBound {
        /// The pinned value's norm.
        value: f64,
        /// The bound.
        limit: f64,
    },
    /// A bound that stretching time did not meet.
    #[error("cannot be met by stretching time: the reference still peaks at {peak:.6}")]
    Unmet {
        /// The peak after the last stretch.
        peak: f64,
    },
    /// A point inside an obstacle.
    #[error("{verb} inside {obstacle} (clearance {clearance_m:.3} m)")]
    Inside {
        /// `starts` or `lies`.
        verb: &'static str,
        /// Which obstacle.
        obstacle: Blocker,
        /// Signed clearance, m (negative: inside).
        clearance_m: f64,
    },
}

/// The other side of a comparison between two values, named as a reader knows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Other {
    /// The minimum thrust.
    MinimumThrust,
    /// The box's smallest corner.
    MinimumCorner,
    /// The time a step comes on.
    StepOn,
    /// The time a ramp starts.
    RampStart,
    /// The lowest rotor speed.
    MinimumSpeed,
}

impl fmt::Display for Other {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Other::MinimumThrust => "the minimum thrust",
            Other::MinimumCorner => "the smallest corner",
            Other::StepOn => "the time it comes on",
            Other::RampStart => "the ramp's start",
            Other::MinimumSpeed => "the lowest rotor speed",
        })
    }
}

/// [`Rule::Between`]'s words: the smallest normal double as a lowest is "> 0".
fn between(lo: f64, hi: f64, unit: &str) -> String {
    let unit = if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    };
    if lo.to_bits() == f64::MIN_POSITIVE.to_bits() {
        format!("must be > 0 and at most {hi:e}{unit}")
    } else {
        format!("must be between {lo:e} and {hi:e}{unit}")
    }
}

/// The obstacle a point is inside.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Blocker {
    /// An obstacle, by its index in the scenario's list.
    Obstacle(usize),
    /// The ground.
    Ground,
}

impl fmt::Display for Blocker {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Blocker::Obstacle(i) => write!(f, "obstacle {i} (from 0)"),
            Blocker::Ground => f.write_str("the ground"),
        }
    }
}

/// One problem: the field (a core enum of the part that found it) and the rule.
#[derive(Clone, Debug, PartialEq)]
pub struct Invalid<F> {
    /// Which field.
    pub field: F,
    /// What is wrong with it.
    pub rule: Rule,
}

impl<F> Invalid<F> {
    /// The same problem with its field seen from an enclosing part.
    pub fn map<G>(self, f: impl FnOnce(F) -> G) -> Invalid<G> {
        Invalid {
            field: f(self.field),
            rule: self.rule,
        }
    }
}

/// Collects problems of one part, field by field.
#[derive(Debug)]
pub(crate) struct Checker<F> {
    pub(crate) problems: Vec<Invalid<F>>,
}

impl<F: Copy> Checker<F> {
    pub(crate) fn new() -> Checker<F> {
        Checker {
            problems: Vec::new(),
        }
    }
    pub(crate) fn push(&mut self, field: F, rule: Rule) {
        self.problems.push(Invalid { field, rule });
    }
    pub(crate) fn finite(&mut self, field: F, x: f64) -> bool {
        match finite(x) {
            Ok(_) => true,
            Err(rule) => {
                self.push(field, rule);
                false
            }
        }
    }
    pub(crate) fn positive(&mut self, field: F, x: f64) {
        if let Err(rule) = positive(x) {
            self.push(field, rule);
        }
    }
    pub(crate) fn non_negative(&mut self, field: F, x: f64) {
        if self.finite(field, x) && x < 0.0 {
            self.push(field, Rule::Negative);
        }
    }
    /// Whether `x` is within [lo, hi] (pushing the problem when not).
    pub(crate) fn within(
        &mut self,
        field: F,
        x: f64,
        (lo, hi): (f64, f64),
        unit: &'static str,
    ) -> bool {
        if !self.finite(field, x) {
            return false;
        }
        if !(lo..=hi).contains(&x) {
            self.push(field, Rule::Between { lo, hi, unit });
            return false;
        }
        true
    }
    /// Every component finite; `at(i)` names component i.
    pub(crate) fn vec_finite(&mut self, at: impl Fn(usize) -> F, v: &Vec3) {
        for i in 0..3 {
            self.finite(at(i), v[i]);
        }
    }
    /// Every component a coordinate: finite and within ±1e6 m.
    pub(crate) fn coordinates(&mut self, at: impl Fn(usize) -> F, v: &Vec3) {
        for i in 0..3 {
            if self.finite(at(i), v[i]) && v[i].abs() > MAX_COORDINATE_M {
                self.push(at(i), Rule::TooFar);
            }
        }
    }
    pub(crate) fn is_clean(&self) -> bool {
        self.problems.is_empty()
    }
    pub(crate) fn finish<T>(self, value: T) -> Result<T, Vec<Invalid<F>>> {
        if self.problems.is_empty() {
            Ok(value)
        } else {
            Err(self.problems)
        }
    }
}

/// Largest |coordinate| accepted anywhere, m: beyond it f64 spacing (≈ 1e-9 m at 1e7 m)
/// would swamp the controllers' 1e-5 m settling thresholds.
pub const MAX_COORDINATE_M: f64 = 1e6;

/// `x` if finite.
pub fn finite(x: f64) -> Result<f64, Rule> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Rule::NotFinite)
    }
}

/// `x` if finite, > 0 and not subnormal.
pub fn positive(x: f64) -> Result<f64, Rule> {
    let x = finite(x)?;
    if x <= 0.0 {
        Err(Rule::NotPositive)
    } else if x < f64::MIN_POSITIVE {
        Err(Rule::Subnormal)
    } else {
        Ok(x)
    }
}

/// A finite, normal number > 0: a gain, a time constant, a length.
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd)]
pub struct Positive(f64);

impl Positive {
    /// Checks `x`.
    pub fn new(x: f64) -> Result<Positive, Rule> {
        positive(x).map(Positive)
    }

    /// The number.
    #[inline]
    pub fn get(self) -> f64 {
        self.0
    }
}

/// Three finite, normal numbers > 0: a diagonal gain, one entry per axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Positive3(Vec3);

impl Positive3 {
    /// Checks every component; on failure, the rule each bad component breaks.
    pub fn new(v: Vec3) -> Result<Positive3, [Option<Rule>; 3]> {
        let rules = [0, 1, 2].map(|i| positive(v[i]).err());
        if rules.iter().all(Option::is_none) {
            Ok(Positive3(v))
        } else {
            Err(rules)
        }
    }

    /// The same positive number on every axis.
    pub fn splat(x: Positive) -> Positive3 {
        Positive3(Vec3::repeat(x.get()))
    }

    /// The vector.
    #[inline]
    pub fn get(&self) -> &Vec3 {
        &self.0
    }
}

impl std::ops::Deref for Positive3 {
    type Target = Vec3;
    #[inline]
    fn deref(&self) -> &Vec3 {
        &self.0
    }
}

/// Gains with the same entry on every axis.
///
/// # Panics
/// If a gain is not a finite number > 0: for literals in examples and tests.
pub fn diagonal(x: f64) -> Positive3 {
    Positive3::new(Vec3::repeat(x)).expect("a preset gain is a finite number > 0")
}

/// Gains per axis; panics as [`diagonal`] does.
pub fn per_axis(x: f64, y: f64, z: f64) -> Positive3 {
    Positive3::new(Vec3::new(x, y, z)).expect("a preset gain is a finite number > 0")
}
