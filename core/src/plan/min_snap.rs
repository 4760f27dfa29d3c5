//! Minimum-snap piecewise polynomials through knots (Mellinger & Kumar 2011, "Minimum snap
//! trajectory generation and control for quadrotors"), solved in closed form as Richter,
//! Bry & Roy 2016 ("Polynomial trajectory planning for aggressive quadrotor flight in
//! dense indoor environments", §3) reorder the problem: each leg is the degree-7 Hermite
//! polynomial of its two knots' position, velocity, acceleration and jerk, so the cost
//! J = Σ ∫ ‖p⁗‖² dt is a quadratic form in the knots' derivatives alone, and the free ones
//! (every derivative not pinned) solve one linear system. That system is block tridiagonal
//! (a leg couples its two knots only), solved by block elimination in O(n).
//!
//! Position: degree 7 per axis, cost on snap. Every knot's position is pinned, the first
//! and last knot are at rest (velocity, acceleration and jerk zero) unless a velocity or
//! an acceleration is given there, and an interior knot's velocity or acceleration is
//! pinned where given. Stationarity in a free derivative of order k at an interior knot
//! makes the derivative of order 7 − k continuous there, so with velocity, acceleration
//! and jerk free the path is continuous to the 6th derivative; jerk is never pinned
//! inside, so snap (and jerk, by construction) is always continuous, a given velocity
//! costs the 6th derivative's continuity and a given acceleration the 5th's.
//! Yaw: its own piecewise quintic (degree 5, cost on jerk ∫ ψ⃛², each knot's heading
//! pinned, rate and acceleration free inside and zero at the ends), continuous to the 4th
//! derivative; the controllers need it to its 2nd.
//!
//! Time: a leg's duration is given, or the total may be redistributed (Richter et al.
//! §3.3) by projected gradient descent on J with the total fixed; the gradient is exact
//! by the envelope theorem (at the optimum ∂J/∂(free) = 0, so dJ/dTᵢ is the partial of
//! leg i's cost with its knots held). A uniform stretch of time meets a speed or an
//! acceleration bound (velocity scales as 1/s, acceleration as 1/s²; pinned values do
//! not: then the least stretch that meets them is bracketed and bisected).
//!
//! Numerics: a leg is evaluated in its normalised time τ = (t − tᵢ)/Tᵢ ∈ [0, 1] (so its
//! coefficients are of one scale), and the unknowns are the derivatives times T̄ᵏ for the
//! mean leg duration T̄, which keeps the system's entries near 1 for legs of similar
//! length (a 1 ms sampled reference and a 20 s leg alike). Everything is allocated once
//! when the spline is built; [`MinSnap::reference`] allocates nothing.

#![allow(
    clippy::needless_range_loop,
    reason = "the block algebra is written as its index formulas (row a, column b, axis c)"
)]

use crate::math::Vec3;
use crate::reference::Reference;

/// Derivatives per knot for position (0 … 3: degree 7, cost on the 4th, snap).
const KP: usize = 4;
/// Derivatives per knot for yaw (0 … 2: degree 5, cost on the 3rd, jerk).
const KY: usize = 3;

/// Points per leg at which [`MinSnap::peaks`] samples speed and acceleration before it
/// refines the largest: a leg's speed (degree 6) and acceleration (degree 5) have at most
/// three interior maxima each, and 64 points bracket each apart (the physics tests check
/// the result against 4 096 points a second).
const PEAK_SAMPLES_PER_LEG: usize = 64;

/// Gradient iterations of the time refinement: the cost falls by < 1e-9 of itself well
/// before this on every path tried (square, zig-zag, 1 000 random points).
const REFINE_ITERATIONS: usize = 100;

/// The shortest a refined leg may become, as a fraction of its first duration: keeps the
/// descent away from a zero-length leg, where the cost has a pole.
const REFINE_MIN_FRACTION: f64 = 0.05;

/// Doublings of time tried before a bound counts as unmet (2⁴⁰: no pinned value that can
/// be met needs more), and the bisection's rounds after (to 2⁻⁴⁰ of the stretch).
const SCALING_ROUNDS: usize = 40;

/// One knot of a spline: where and when, with what is pinned there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Knot {
    /// When, s (strictly increasing along the knots).
    pub t_s: f64,
    /// Where, m (NED).
    pub position_m: Vec3,
    /// The heading, rad.
    pub yaw_rad: f64,
    /// The velocity pinned here, m/s; `None`: free inside, zero at the ends.
    pub velocity_m_s: Option<Vec3>,
    /// The acceleration pinned here, m/s²; `None`: free inside, zero at the ends.
    pub acceleration_m_s2: Option<Vec3>,
}

/// The highest speed and acceleration along a spline.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Peaks {
    /// m/s.
    pub speed_m_s: f64,
    /// m/s².
    pub acceleration_m_s2: f64,
}

/// A minimum-snap spline (position) with its minimum-jerk heading, ready to evaluate.
/// Its legs are shared: a run's copy of the planner allocates nothing.
#[derive(Clone, Debug, PartialEq)]
pub struct MinSnap {
    legs: std::sync::Arc<Legs>,
    /// ∫ ‖p⁗‖² dt over the path, m²/s⁷.
    snap_cost: f64,
}

/// The legs of a [`MinSnap`].
#[derive(Debug, PartialEq)]
struct Legs {
    /// Knot times, s (one more than legs).
    times_s: Vec<f64>,
    /// Per leg: 1/T, 1/s.
    inv_duration: Vec<f64>,
    /// Per leg: the coefficients of q(τ) = p(tᵢ + τ Tᵢ), τ⁰ … τ⁷.
    position: Vec<[Vec3; 2 * KP]>,
    /// Per leg: the coefficients of the heading in τ, τ⁰ … τ⁵.
    yaw: Vec<[f64; 2 * KY]>,
    /// The first and the last knot's position and heading, held before and after.
    ends: [(Vec3, f64); 2],
}

impl MinSnap {
    /// The spline through `knots` (at least two, times strictly increasing, values
    /// finite: a scenario checks them).
    pub fn new(knots: &[Knot]) -> MinSnap {
        let durations: Vec<f64> = knots.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
        let solved = solve_position(knots, &durations);
        let yaw = solve_yaw(knots, &durations);
        let hermite_p = Hermite::<KP>::new();
        let hermite_y = Hermite::<KY>::new();
        let t_ref = solved.t_ref;
        let position = (0..durations.len())
            .map(|i| {
                let rho = durations[i] / t_ref;
                let mut ends = [[0.0; 3]; 2 * KP];
                for m in 0..KP {
                    let s = rho.powi(m as i32);
                    for axis in 0..3 {
                        ends[m][axis] = s * solved.y[i][m][axis];
                        ends[KP + m][axis] = s * solved.y[i + 1][m][axis];
                    }
                }
                let c = hermite_p.coefficients(&ends);
                std::array::from_fn(|k| Vec3::new(c[k][0], c[k][1], c[k][2]))
            })
            .collect();
        let yaw_coefficients = (0..durations.len())
            .map(|i| {
                let rho = durations[i] / yaw.t_ref;
                let mut ends = [[0.0; 1]; 2 * KY];
                for m in 0..KY {
                    let s = rho.powi(m as i32);
                    ends[m][0] = s * yaw.y[i][m][0];
                    ends[KY + m][0] = s * yaw.y[i + 1][m][0];
                }
                let c = hermite_y.coefficients(&ends);
                std::array::from_fn(|k| c[k][0])
            })
            .collect();
        MinSnap {
            legs: std::sync::Arc::new(Legs {
                times_s: knots.iter().map(|k| k.t_s).collect(),
                inv_duration: durations.iter().map(|d| 1.0 / d).collect(),
                ends: [knots[0], knots[knots.len() - 1]].map(|k| (k.position_m, k.yaw_rad)),
                position,
                yaw: yaw_coefficients,
            }),
            snap_cost: solved.cost,
        }
    }

    /// The reference at `t_s`: the first knot held before it, the last from the end.
    #[inline]
    pub fn reference(&self, t_s: f64) -> Reference {
        let legs = self.legs.position.len();
        // The holds first: a run spends much of its time before or after the path.
        if t_s < self.legs.times_s[0] || t_s >= self.legs.times_s[legs] {
            let (p, yaw) = self.legs.ends[usize::from(t_s >= self.legs.times_s[legs])];
            return Reference::hold(p, yaw);
        }
        let i = (self.legs.times_s)
            .partition_point(|&t| t <= t_s)
            .saturating_sub(1)
            .min(legs - 1);
        let inv = self.legs.inv_duration[i];
        let tau = ((t_s - self.legs.times_s[i]) * inv).clamp(0.0, 1.0);
        let p = derivatives::<{ 2 * KP }, 5, Vec3>(&self.legs.position[i], tau, Vec3::zeros());
        let y = derivatives::<{ 2 * KY }, 3, f64>(&self.legs.yaw[i], tau, 0.0);
        let (i2, i3) = (inv * inv, inv * inv * inv);
        Reference {
            position_m: p[0],
            velocity_m_s: p[1] * inv,
            acceleration_m_s2: p[2] * i2,
            jerk_m_s3: p[3] * i3,
            snap_m_s4: p[4] * (i2 * i2),
            yaw_rad: y[0],
            yaw_rate_rad_s: y[1] * inv,
            yaw_acceleration_rad_s2: y[2] * i2,
        }
    }

    /// Leg `leg`'s position and its first six derivatives in time at its normalised time
    /// `tau` ∈ [0, 1] (m, m/s, … m/s⁶): continuity at a knot is leg i at 1 against leg
    /// i + 1 at 0.
    pub fn leg_derivatives(&self, leg: usize, tau: f64) -> [Vec3; 7] {
        let d = derivatives::<{ 2 * KP }, 7, Vec3>(&self.legs.position[leg], tau, Vec3::zeros());
        let inv = self.legs.inv_duration[leg];
        std::array::from_fn(|n| d[n] * inv.powi(n as i32))
    }

    /// The knot times, s.
    pub fn knot_times_s(&self) -> &[f64] {
        &self.legs.times_s
    }

    /// ∫ ‖p⁗‖² dt over the path (the quantity minimised), m²/s⁷.
    pub fn snap_cost(&self) -> f64 {
        self.snap_cost
    }

    /// The last knot, m.
    pub fn goal_m(&self) -> Vec3 {
        let last = self.legs.position.len() - 1;
        self.legs.position[last].iter().sum()
    }

    /// The highest speed and acceleration: each leg sampled at `PEAK_SAMPLES_PER_LEG` (64)
    /// points, and the largest sample refined by golden-section search between its
    /// neighbours (to 1e-12 of the leg), so a bound met here is met along the path.
    pub fn peaks(&self) -> Peaks {
        let mut peaks = Peaks::default();
        for (c, &inv) in self.legs.position.iter().zip(&self.legs.inv_duration) {
            let speed = |tau: f64| {
                derivatives::<{ 2 * KP }, 2, Vec3>(c, tau, Vec3::zeros())[1].norm() * inv
            };
            let acceleration = |tau: f64| {
                derivatives::<{ 2 * KP }, 3, Vec3>(c, tau, Vec3::zeros())[2].norm() * inv * inv
            };
            peaks.speed_m_s = peaks.speed_m_s.max(leg_peak(speed));
            peaks.acceleration_m_s2 = peaks.acceleration_m_s2.max(leg_peak(acceleration));
        }
        peaks
    }
}

/// The largest value of `f` on [0, 1]: sampled, then refined around the largest sample.
fn leg_peak(f: impl Fn(f64) -> f64) -> f64 {
    let n = PEAK_SAMPLES_PER_LEG;
    let (best, mut peak) = (0..=n)
        .map(|k| (k, f(k as f64 / n as f64)))
        .fold((0, f64::NEG_INFINITY), |a, b| if b.1 > a.1 { b } else { a });
    let (mut lo, mut hi) = (
        best.saturating_sub(1) as f64 / n as f64,
        (best + 1).min(n) as f64 / n as f64,
    );
    // Golden section: 60 rounds shrink the bracket by 0.618⁶⁰ ≈ 3e-13.
    let r = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..60 {
        let (a, b) = (hi - r * (hi - lo), lo + r * (hi - lo));
        let (fa, fb) = (f(a), f(b));
        peak = peak.max(fa).max(fb);
        if fa > fb {
            hi = b;
        } else {
            lo = a;
        }
    }
    peak
}

/// The durations that minimise the snap cost through `knots` with their total kept
/// (Richter et al. 2016 §3.3), starting from the knots' own; each leg at least
/// `REFINE_MIN_FRACTION` (5 %) of its first duration.
pub fn refine_durations(knots: &[Knot]) -> Vec<f64> {
    let first: Vec<f64> = knots.windows(2).map(|w| w[1].t_s - w[0].t_s).collect();
    let n = first.len();
    if n < 2 {
        return first;
    }
    let mut durations = first.clone();
    let mut solved = solve_position(knots, &durations);
    for _ in 0..REFINE_ITERATIONS {
        let gradient = &solved.gradient;
        let mean = gradient.iter().sum::<f64>() / n as f64;
        let g: Vec<f64> = gradient.iter().map(|g| g - mean).collect();
        let norm2: f64 = g.iter().map(|g| g * g).sum();
        let largest = g.iter().fold(0.0_f64, |m, g| m.max(g.abs()));
        if largest.is_nan() || largest <= 0.0 {
            break;
        }
        // The first step moves the most-changed leg by a fifth of the shortest leg.
        let shortest = durations.iter().fold(f64::INFINITY, |m, &d| m.min(d));
        let mut alpha = 0.2 * shortest / largest;
        let mut accepted = None;
        for _ in 0..30 {
            let trial: Vec<f64> = durations
                .iter()
                .zip(&g)
                .map(|(d, g)| d - alpha * g)
                .collect();
            if trial
                .iter()
                .zip(&first)
                .all(|(t, f)| *t >= REFINE_MIN_FRACTION * f)
            {
                let s = solve_position(knots, &trial);
                // Armijo: a sufficient decrease along the projected gradient.
                if s.cost <= solved.cost - 1e-4 * alpha * norm2 {
                    accepted = Some((trial, s));
                    break;
                }
            }
            alpha *= 0.5;
        }
        let Some((trial, s)) = accepted else { break };
        let drop = (solved.cost - s.cost) / solved.cost;
        durations = trial;
        solved = s;
        if drop < 1e-9 {
            break;
        }
    }
    durations
}

/// `knots` with each leg's duration multiplied by `s` (the first knot's time kept).
pub fn stretched(knots: &[Knot], s: f64) -> Vec<Knot> {
    let t0 = knots.first().map_or(0.0, |k| k.t_s);
    knots
        .iter()
        .map(|k| Knot {
            t_s: t0 + (k.t_s - t0) * s,
            ..*k
        })
        .collect()
}

/// Why time scaling could not meet a bound.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unmet {
    /// A pinned velocity is faster than the bound (index of the knot, its speed).
    PinnedSpeed(usize, f64),
    /// A pinned acceleration is above the bound (index of the knot, its norm).
    PinnedAcceleration(usize, f64),
    /// Stretching did not converge: the peaks after the last round.
    NotConverged(Peaks),
}

/// The knots stretched uniformly in time until the spline's peaks are within
/// `max_speed_m_s` and `max_acceleration_m_s2` (either may be absent); unchanged when they
/// already are.
pub fn scale_to_bounds(
    knots: &[Knot],
    max_speed_m_s: Option<f64>,
    max_acceleration_m_s2: Option<f64>,
) -> Result<Vec<Knot>, Unmet> {
    for (i, k) in knots.iter().enumerate() {
        if let (Some(v), Some(max)) = (k.velocity_m_s, max_speed_m_s)
            && v.norm() > max
        {
            return Err(Unmet::PinnedSpeed(i, v.norm()));
        }
        if let (Some(a), Some(max)) = (k.acceleration_m_s2, max_acceleration_m_s2)
            && a.norm() > max
        {
            return Err(Unmet::PinnedAcceleration(i, a.norm()));
        }
    }
    // The stretch a scale-invariant path needs: speed ∝ 1/s, acceleration ∝ 1/s².
    let ratio = |p: &Peaks| {
        let by_speed = max_speed_m_s.map_or(1.0, |m| p.speed_m_s / m);
        let by_acceleration =
            max_acceleration_m_s2.map_or(1.0, |m| (p.acceleration_m_s2 / m).sqrt());
        by_speed.max(by_acceleration)
    };
    let at = |s: f64| {
        let k = stretched(knots, s);
        let p = MinSnap::new(&k).peaks();
        (k, p)
    };
    let first = MinSnap::new(knots).peaks();
    if ratio(&first) <= 1.0 {
        return Ok(knots.to_vec());
    }
    // A hair beyond the ratio, so a scale-invariant path lands inside at once; pinned
    // values make the peak fall slower than 1/s: then double until met and bisect.
    let (mut lo, mut hi) = (1.0, ratio(&first) * (1.0 + 1e-9));
    let (mut best, mut peaks) = at(hi);
    let mut rounds = 0;
    while ratio(&peaks) > 1.0 {
        rounds += 1;
        if rounds > SCALING_ROUNDS {
            return Err(Unmet::NotConverged(peaks));
        }
        lo = hi;
        hi *= 2.0;
        (best, peaks) = at(hi);
    }
    if rounds > 0 {
        for _ in 0..SCALING_ROUNDS {
            let mid = 0.5 * (lo + hi);
            let (k, p) = at(mid);
            if ratio(&p) <= 1.0 {
                (hi, best) = (mid, k);
            } else {
                lo = mid;
            }
        }
    }
    Ok(best)
}

// ---- The Hermite form of one leg ------------------------------------------------------

/// i!/(i − n)! (0 for n > i).
fn falling(i: usize, n: usize) -> f64 {
    if n > i {
        return 0.0;
    }
    ((i - n + 1)..=i).map(|k| k as f64).product()
}

/// The normalised leg of degree 2K − 1 on τ ∈ [0, 1]: `a_inv` maps the ends' derivatives
/// 0 … K−1 (at τ = 0, then τ = 1) to the coefficients, `q` is the cost ∫₀¹ (q⁽ᴷ⁾)² dτ as a
/// quadratic form in the ends' derivatives.
struct Hermite<const K: usize> {
    a_inv: Vec<Vec<f64>>,
    q: Vec<Vec<f64>>,
}

impl<const K: usize> Hermite<K> {
    fn new() -> Hermite<K> {
        let n = 2 * K;
        let mut a = nalgebra::DMatrix::<f64>::zeros(n, n);
        for m in 0..K {
            a[(m, m)] = falling(m, m);
            for i in m..n {
                a[(K + m, i)] = falling(i, m);
            }
        }
        let a_inv = a
            .try_inverse()
            .unwrap_or_else(|| nalgebra::DMatrix::identity(n, n));
        let mut h = nalgebra::DMatrix::<f64>::zeros(n, n);
        for i in K..n {
            for j in K..n {
                h[(i, j)] = falling(i, K) * falling(j, K) / (i + j + 1 - 2 * K) as f64;
            }
        }
        let q = a_inv.transpose() * h * &a_inv;
        let rows = |m: &nalgebra::DMatrix<f64>| {
            (0..n)
                .map(|r| (0..n).map(|c| m[(r, c)]).collect())
                .collect()
        };
        Hermite {
            a_inv: rows(&a_inv),
            q: rows(&q),
        }
    }

    /// The coefficients (τ⁰ … τ^(2K−1)) of the leg with these ends, C columns at once.
    fn coefficients<const C: usize>(&self, ends: &[[f64; C]]) -> Vec<[f64; C]> {
        self.a_inv
            .iter()
            .map(|row| {
                std::array::from_fn(|col| row.iter().zip(ends).map(|(a, e)| a * e[col]).sum())
            })
            .collect()
    }
}

/// The value and first N − 1 derivatives in τ of Σ cₖ τᵏ.
#[inline(always)]
fn derivatives<const D: usize, const N: usize, T>(c: &[T; D], tau: f64, zero: T) -> [T; N]
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
{
    std::array::from_fn(|n| {
        let mut acc = zero;
        for k in (n..D).rev() {
            acc = acc * tau + c[k] * FALLING[k][n];
        }
        acc
    })
}

/// FALLING[k][n] = k!/(k − n)! for k, n < 8 (0 where n > k).
const FALLING: [[f64; 8]; 8] = {
    let mut t = [[0.0; 8]; 8];
    let mut k = 0;
    while k < 8 {
        let mut n = 0;
        while n <= k {
            let mut p = 1.0;
            let mut j = 0;
            while j < n {
                p *= (k - j) as f64;
                j += 1;
            }
            t[k][n] = p;
            n += 1;
        }
        k += 1;
    }
    t
};

// ---- The block-tridiagonal system -----------------------------------------------------

/// The knots' derivatives a solve found, scaled by the reference duration (`y[j][m]` is
/// the m-th derivative at knot j times t_refᵐ, one column per axis), with the cost and
/// its gradient in each leg's duration.
struct Solved<const K: usize, const C: usize> {
    y: Vec<[[f64; C]; K]>,
    t_ref: f64,
    cost: f64,
    gradient: Vec<f64>,
}

/// The position spline's knot derivatives.
fn solve_position(knots: &[Knot], durations: &[f64]) -> Solved<KP, 3> {
    let last = knots.len() - 1;
    let pins = knots
        .iter()
        .enumerate()
        .map(|(j, k)| {
            let end = j == 0 || j == last;
            let rest = if end { Some([0.0; 3]) } else { None };
            let arr = |v: Vec3| [v.x, v.y, v.z];
            [
                Some(arr(k.position_m)),
                k.velocity_m_s.map(arr).or(rest),
                k.acceleration_m_s2.map(arr).or(rest),
                rest,
            ]
        })
        .collect::<Vec<_>>();
    solve::<KP, 3>(&pins, durations)
}

/// The heading spline's knot derivatives.
fn solve_yaw(knots: &[Knot], durations: &[f64]) -> Solved<KY, 1> {
    let last = knots.len() - 1;
    let pins = knots
        .iter()
        .enumerate()
        .map(|(j, k)| {
            let rest = if j == 0 || j == last {
                Some([0.0])
            } else {
                None
            };
            [Some([k.yaw_rad]), rest, rest]
        })
        .collect::<Vec<_>>();
    solve::<KY, 1>(&pins, durations)
}

type Block<const K: usize> = [[f64; K]; K];

/// Minimises Σ legs' costs over the unpinned derivatives: `pins[j][m]` is knot j's m-th
/// derivative where pinned (physical units), `durations[i]` leg i's length.
fn solve<const K: usize, const C: usize>(
    pins: &[[Option<[f64; C]>; K]],
    durations: &[f64],
) -> Solved<K, C> {
    let hermite = Hermite::<K>::new();
    let n = pins.len();
    let t_ref = durations.iter().sum::<f64>() / durations.len() as f64;
    let order = |a: usize| a % K;
    // The leg's cost matrix in the scaled unknowns: ρ^(oa + ob + 1 − 2K) Q̂ab.
    let leg = |i: usize| -> Vec<Vec<f64>> {
        let rho = durations[i] / t_ref;
        (0..2 * K)
            .map(|a| {
                (0..2 * K)
                    .map(|b| {
                        let e = (order(a) + order(b) + 1) as i32 - 2 * K as i32;
                        rho.powi(e) * hermite.q[a][b]
                    })
                    .collect()
            })
            .collect()
    };
    let zero: Block<K> = [[0.0; K]; K];
    let (mut lower, mut diag, mut upper) = (vec![zero; n], vec![zero; n], vec![zero; n]);
    for i in 0..n - 1 {
        let q = leg(i);
        for a in 0..K {
            for b in 0..K {
                diag[i][a][b] += q[a][b];
                diag[i + 1][a][b] += q[K + a][K + b];
                upper[i][a][b] = q[a][K + b];
                lower[i + 1][a][b] = q[K + a][b];
            }
        }
    }
    let mut rhs = vec![[[0.0; C]; K]; n];
    for (j, knot) in pins.iter().enumerate() {
        for (m, pin) in knot.iter().enumerate() {
            if let Some(value) = pin {
                lower[j][m] = [0.0; K];
                upper[j][m] = [0.0; K];
                diag[j][m] = [0.0; K];
                diag[j][m][m] = 1.0;
                let scale = t_ref.powi(m as i32);
                rhs[j][m] = std::array::from_fn(|c| value[c] * scale);
            }
        }
    }
    // Block elimination forwards, then back substitution.
    let mut c_prime: Vec<Block<K>> = vec![zero; n];
    let mut d_prime = vec![[[0.0; C]; K]; n];
    for j in 0..n {
        let (mut m, mut r) = (diag[j], rhs[j]);
        if j > 0 {
            let lc = mul(&lower[j], &c_prime[j - 1]);
            let ld = mul(&lower[j], &d_prime[j - 1]);
            for a in 0..K {
                for b in 0..K {
                    m[a][b] -= lc[a][b];
                }
                for c in 0..C {
                    r[a][c] -= ld[a][c];
                }
            }
        }
        c_prime[j] = solve_block(m, upper[j]);
        d_prime[j] = solve_block(m, r);
    }
    let mut y = d_prime.clone();
    for j in (0..n - 1).rev() {
        let cx = mul(&c_prime[j], &y[j + 1]);
        for a in 0..K {
            for c in 0..C {
                y[j][a][c] = d_prime[j][a][c] - cx[a][c];
            }
        }
    }
    // Cost and gradient in physical units: leg i's cost is T^(1−2K) Σ ρ^(oa+ob) Q̂ab ya yb
    // and its derivative in T (knots held) T^(−2K) Σ (oa+ob+1−2K) ρ^(oa+ob) Q̂ab ya yb.
    let mut cost = 0.0;
    let mut gradient = Vec::with_capacity(n - 1);
    for (i, &duration) in durations.iter().enumerate() {
        let rho = duration / t_ref;
        let at = |a: usize, c: usize| {
            if a < K {
                y[i][a][c]
            } else {
                y[i + 1][a - K][c]
            }
        };
        let (mut leg_cost, mut leg_gradient) = (0.0, 0.0);
        for a in 0..2 * K {
            for b in 0..2 * K {
                let o = order(a) + order(b);
                let w = rho.powi(o as i32) * hermite.q[a][b];
                let form: f64 = (0..C).map(|c| at(a, c) * at(b, c)).sum();
                leg_cost += w * form;
                leg_gradient += (o as f64 + 1.0 - 2.0 * K as f64) * w * form;
            }
        }
        cost += duration.powi(1 - 2 * K as i32) * leg_cost;
        gradient.push(duration.powi(-2 * K as i32) * leg_gradient);
    }
    Solved {
        y,
        t_ref,
        cost,
        gradient,
    }
}

/// a · b for a K×K block and a K×C block.
fn mul<const K: usize, const C: usize>(a: &Block<K>, b: &[[f64; C]; K]) -> [[f64; C]; K] {
    std::array::from_fn(|r| std::array::from_fn(|c| (0..K).map(|k| a[r][k] * b[k][c]).sum()))
}

/// m⁻¹ b by Gaussian elimination with partial pivoting (m is a K×K block, b K×C).
fn solve_block<const K: usize, const C: usize>(
    mut m: Block<K>,
    mut b: [[f64; C]; K],
) -> [[f64; C]; K] {
    for col in 0..K {
        let pivot = (col..K)
            .max_by(|&x, &y| m[x][col].abs().total_cmp(&m[y][col].abs()))
            .unwrap_or(col);
        m.swap(col, pivot);
        b.swap(col, pivot);
        let p = m[col][col];
        for row in col + 1..K {
            let f = m[row][col] / p;
            for k in col..K {
                m[row][k] -= f * m[col][k];
            }
            for c in 0..C {
                b[row][c] -= f * b[col][c];
            }
        }
    }
    for col in (0..K).rev() {
        for c in 0..C {
            let mut v = b[col][c];
            for k in col + 1..K {
                v -= m[col][k] * b[k][c];
            }
            b[col][c] = v / m[col][col];
        }
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;

    fn knot(t_s: f64, p: [f64; 3]) -> Knot {
        Knot {
            t_s,
            position_m: Vec3::new(p[0], p[1], p[2]),
            yaw_rad: 0.0,
            velocity_m_s: None,
            acceleration_m_s2: None,
        }
    }

    #[test]
    fn the_normalised_leg_has_the_rest_to_rest_polynomial() {
        // From 0 at rest to 1 at rest: 35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷.
        let h = Hermite::<KP>::new();
        let mut ends = [[0.0; 1]; 8];
        ends[KP][0] = 1.0;
        let c = h.coefficients(&ends);
        let want = [0.0, 0.0, 0.0, 0.0, 35.0, -84.0, 70.0, -20.0];
        for (got, want) in c.iter().zip(want) {
            assert!((got[0] - want).abs() < 1e-9, "{c:?}");
        }
    }

    #[test]
    fn a_straight_uniform_path_is_evaluated_between_its_knots() {
        let s = MinSnap::new(&[
            knot(0.0, [0.0; 3]),
            knot(1.0, [1.0, 0.0, 0.0]),
            knot(2.0, [2.0, 0.0, 0.0]),
        ]);
        let r = s.reference(1.0);
        assert!((r.position_m.x - 1.0).abs() < 1e-12);
        assert!(s.reference(-1.0).velocity_m_s.norm() < 1e-15);
        assert!((s.reference(5.0).position_m.x - 2.0).abs() < 1e-12);
    }
}
