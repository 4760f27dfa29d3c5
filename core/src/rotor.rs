//! Rotors: the mixer from rotor speeds to the body wrench, and the allocation from the
//! controller's wrench back to rotor speeds, with saturation handled in a stated order
//! (issue 15, the actuator layer).
//!
//! Body frame FRD (x forward, y right, z down). Rotor i sits at r_i = (x_i, y_i, z_i) and
//! spins clockwise or counter-clockwise seen from above. At speed ω_i it gives the thrust
//! f_i = k_f ω_i² along −z_b and the drag moment k_m ω_i² against its spin, so that
//!
//! u_T = Σ f_i,  τ_x = −Σ y_i f_i,  τ_y = Σ x_i f_i,  τ_z = Σ s_i (k_m/k_f) f_i,
//!
//! with s_i = +1 for a counter-clockwise rotor (its reaction turns the body clockwise seen
//! from above: positive yaw in NED) and −1 for a clockwise one (Mahony, Kumar & Corke 2012,
//! "Multirotor aerial vehicles", IEEE RAM 19(3), eq. 4, in FRD). This is u = M f, M a
//! 4 × n matrix; [`Mixer::wrench`] is it. Thrust moments r_i × (−f_i e₃) with z_i ≠ 0
//! have no x or y part from a vertical thrust, so z_i does not enter.
//!
//! Allocation: f = M⁺ u with M⁺ = Mᵀ (M Mᵀ)⁻¹ (M⁻¹ for four rotors; the least-squares
//! split for more), then ω_i = √(f_i / k_f). Rotor speed limits ω_min ≤ ω_i ≤ ω_max bound
//! each f_i. When f leaves those bounds, the demand is given up in this order, as Faessler,
//! Falanga & Scaramuzza 2017 ("Thrust mixing, saturation, and body-rate control for
//! accurate aggressive quadrotor flight", IEEE RA-L 2(2), §IV) prioritise it — roll and
//! pitch are kept longest because the position loop acts through them:
//! 1. yaw: the largest fraction λ ∈ [0, 1] of τ_z that fits with the rest kept exactly;
//! 2. if no λ fits, the collective thrust: the u_T closest to the demand with which τ_x,
//!    τ_y fit with some share of the yaw, then the largest share that thrust leaves room
//!    for (a small linear programme in (u_T, λ), solved at the vertices of its polygon);
//! 3. if no thrust lets them fit, roll and pitch are scaled together by the largest
//!    μ ∈ [0, 1] that fits (their direction kept), with the thrust then closest to the
//!    demand, and no yaw.
//!
//! Motors ([`MotorLag`]): first order, ω̇ = (ω_c − ω)/τ with τ the rise time constant
//! while the speed climbs to its command and the fall one while it drops, as RotorS
//! (`time_constant_up`, `time_constant_down`) and L2F model them. Over a step the command
//! is held, so the speed approaches it monotonically and never switches constant within
//! the step: ω(t₀ + h) = ω_c + (ω(t₀) − ω_c) e^{−h/τ} is the exact solution, and any stage
//! of an integrator can read the speed at its own time off it instead of integrating it.

use crate::check::{Checker, Invalid, Other, Rule};
use crate::field::VehicleField;
use crate::ground_effect::{CeilingEffect, GroundEffect};
use crate::math::{Mat, Vec3};

/// The most rotors a vehicle may have (an octocopter).
pub const MAX_ROTORS: usize = 8;

/// A rotor's spin, seen from above (from −z_b).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Spin {
    /// Clockwise: its drag turns the body counter-clockwise (negative yaw torque).
    Clockwise,
    /// Counter-clockwise: positive yaw torque.
    CounterClockwise,
}

impl Spin {
    /// s_i: the sign of the rotor's yaw torque.
    pub fn yaw_sign(self) -> f64 {
        match self {
            Spin::Clockwise => -1.0,
            Spin::CounterClockwise => 1.0,
        }
    }
}

/// One rotor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rotor {
    /// Hub position in the body frame (FRD), m.
    pub position_m: Vec3,
    /// Spin seen from above.
    pub spin: Spin,
}

/// The standard quadrotor layouts, rotors numbered as PX4 numbers them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layout {
    /// Arms at ±45° and ±135° from forward: front-right (CCW), back-left (CCW),
    /// front-left (CW), back-right (CW).
    X,
    /// Arms along the body axes: right (CCW), left (CCW), front (CW), back (CW).
    Plus,
}

impl Layout {
    /// The four rotors at `arm_length_m` from the centre.
    pub fn rotors(self, arm_length_m: f64) -> [Rotor; 4] {
        let (ccw, cw) = (Spin::CounterClockwise, Spin::Clockwise);
        let at = |x: f64, y: f64, spin| Rotor {
            position_m: Vec3::new(x, y, 0.0),
            spin,
        };
        match self {
            Layout::X => {
                let a = arm_length_m * std::f64::consts::FRAC_1_SQRT_2;
                [at(a, a, ccw), at(-a, -a, ccw), at(a, -a, cw), at(-a, a, cw)]
            }
            Layout::Plus => {
                let l = arm_length_m;
                [
                    at(0.0, l, ccw),
                    at(0.0, -l, ccw),
                    at(l, 0.0, cw),
                    at(-l, 0.0, cw),
                ]
            }
        }
    }
}

/// The rotor set's parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct RotorParams {
    /// 4 … [`MAX_ROTORS`] rotors.
    pub rotors: Vec<Rotor>,
    /// k_f: thrust per squared speed, N/(rad/s)² (> 0).
    pub thrust_coefficient_n_s2: f64,
    /// k_m: drag moment per squared speed, N·m/(rad/s)² (> 0: without it no yaw).
    pub moment_coefficient_nm_s2: f64,
    /// ω_min, rad/s (≥ 0).
    pub speed_min_rad_s: f64,
    /// ω_max, rad/s (> ω_min).
    pub speed_max_rad_s: f64,
}

/// The mixer of a rotor set and its prioritised inverse.
#[derive(Clone, Debug, PartialEq)]
pub struct Mixer {
    n: usize,
    /// M, thrust units: u = M f (unused columns zero).
    m: Mat<4, MAX_ROTORS>,
    /// M⁺ (unused rows zero).
    pinv: Mat<MAX_ROTORS, 4>,
    k_f: f64,
    f_min: f64,
    f_max: f64,
}

/// What an allocation commands and what that delivers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Allocation {
    /// ω_i, rad/s (the first n are the rotors').
    pub speeds_rad_s: [f64; MAX_ROTORS],
    /// The thrust the speeds give, N.
    pub thrust_n: f64,
    /// The body torque the speeds give, N·m (FRD).
    pub torque_body_nm: Vec3,
    /// True when the demand did not fit and was given up in part.
    pub saturated: bool,
}

/// Room left for rounding when a thrust split is tested against the bounds, relative to
/// f_max: the pseudo-inverse's products carry ~1e-16 relative error, and a demand that
/// fits exactly must not count as saturated.
const FIT_TOLERANCE: f64 = 1e-12;

impl Mixer {
    /// The mixer of `p`; `None` when the rotors cannot produce thrust, roll, pitch and yaw
    /// independently (M Mᵀ singular: every rotor on one line, or every rotor spinning the
    /// same way), when some rotor would carry no share of a pure thrust (M⁺'s first
    /// column not positive), or when a parameter is outside its stated range.
    pub fn new(p: &RotorParams) -> Option<Mixer> {
        let n = p.rotors.len();
        let k_f = p.thrust_coefficient_n_s2;
        let ok = (4..=MAX_ROTORS).contains(&n)
            && k_f.is_finite()
            && k_f > 0.0
            && p.moment_coefficient_nm_s2.is_finite()
            && p.moment_coefficient_nm_s2 > 0.0
            && p.speed_min_rad_s.is_finite()
            && p.speed_min_rad_s >= 0.0
            && p.speed_max_rad_s.is_finite()
            && p.speed_max_rad_s > p.speed_min_rad_s
            && p.rotors
                .iter()
                .all(|r| r.position_m.iter().all(|c| c.is_finite()));
        if !ok {
            return None;
        }
        let ratio = p.moment_coefficient_nm_s2 / k_f;
        let mut m = Mat::<4, MAX_ROTORS>::zeros();
        for (i, r) in p.rotors.iter().enumerate() {
            m[(0, i)] = 1.0;
            m[(1, i)] = -r.position_m.y;
            m[(2, i)] = r.position_m.x;
            m[(3, i)] = r.spin.yaw_sign() * ratio;
        }
        let gram = (m * m.transpose()).try_inverse()?;
        let pinv = m.transpose() * gram;
        // A singular Gram matrix can still invert to huge numbers through rounding; and
        // the saturation logic needs every rotor to carry a share of the thrust.
        if !pinv.iter().all(|x| x.is_finite())
            || (m * pinv - Mat::<4, 4>::identity()).amax() > 1e-9
            || (0..n).any(|i| pinv[(i, 0)] <= 0.0)
        {
            return None;
        }
        Some(Mixer {
            n,
            m,
            pinv,
            k_f,
            f_min: k_f * p.speed_min_rad_s * p.speed_min_rad_s,
            f_max: k_f * p.speed_max_rad_s * p.speed_max_rad_s,
        })
    }

    /// The number of rotors.
    pub fn rotor_count(&self) -> usize {
        self.n
    }

    /// The thrust (N) and body torque (N·m, FRD) of rotor speeds ω (rad/s).
    pub fn wrench(&self, speeds_rad_s: &[f64; MAX_ROTORS]) -> (f64, Vec3) {
        let f = Mat::<MAX_ROTORS, 1>::from_fn(|i, _| {
            if i < self.n {
                self.k_f * speeds_rad_s[i] * speeds_rad_s[i]
            } else {
                0.0
            }
        });
        let u = self.m * f;
        (u[0], Vec3::new(u[1], u[2], u[3]))
    }

    /// The rotor speeds for thrust `thrust_n` and body torque `torque_body_nm`, giving up
    /// yaw, then thrust, then roll and pitch where the speed limits demand it (module doc).
    pub fn allocate(&self, thrust_n: f64, torque_body_nm: &Vec3) -> Allocation {
        let column = |j: usize| Mat::<MAX_ROTORS, 1>::from_fn(|i, _| self.pinv[(i, j)]);
        let c = column(0);
        let roll_pitch = column(1) * torque_body_nm.x + column(2) * torque_body_nm.y;
        let yaw = column(3) * torque_body_nm.z;
        let full = c * thrust_n + roll_pitch + yaw;
        let (f, saturated) = if self.fits(&full) {
            (full, false)
        } else {
            let (lo, hi) = self.thrust_range(&roll_pitch, &c, &yaw);
            if lo <= hi {
                // Roll and pitch kept; the thrust as near the demand as some share of the
                // yaw allows, then as much of the yaw as that thrust leaves room for.
                let kept = c * thrust_n.clamp(lo, hi) + roll_pitch;
                let (_, lambda) = self.share(&kept, &yaw);
                (kept + yaw * lambda.max(0.0), true)
            } else {
                let mu = self.roll_pitch_scale(&roll_pitch, &c);
                let scaled = roll_pitch * mu;
                let (lo, hi) = self.thrust_interval(&scaled, &c);
                // lo ≤ hi by construction of μ, up to rounding.
                let t = if lo <= hi {
                    thrust_n.clamp(lo, hi)
                } else {
                    0.5 * (lo + hi)
                };
                (c * t + scaled, true)
            }
        };
        let mut speeds_rad_s = [0.0; MAX_ROTORS];
        for (s, fi) in speeds_rad_s.iter_mut().zip(f.iter()).take(self.n) {
            *s = (fi.clamp(self.f_min, self.f_max) / self.k_f).sqrt();
        }
        let (thrust_n, torque_body_nm) = self.wrench(&speeds_rad_s);
        Allocation {
            speeds_rad_s,
            thrust_n,
            torque_body_nm,
            saturated,
        }
    }

    fn slack(&self) -> f64 {
        FIT_TOLERANCE * self.f_max
    }

    fn fits(&self, f: &Mat<MAX_ROTORS, 1>) -> bool {
        let e = self.slack();
        f.iter()
            .take(self.n)
            .all(|x| *x >= self.f_min - e && *x <= self.f_max + e)
    }

    /// The shares λ ∈ [0, 1] with `base` + λ `dir` within the bounds, as [lo, hi]
    /// (empty if lo > hi).
    fn share(&self, base: &Mat<MAX_ROTORS, 1>, dir: &Mat<MAX_ROTORS, 1>) -> (f64, f64) {
        let e = self.slack();
        let (mut lo, mut hi): (f64, f64) = (0.0, 1.0);
        for (b, d) in base.iter().zip(dir.iter()).take(self.n) {
            if *d > 0.0 {
                lo = lo.max((self.f_min - e - b) / d);
                hi = hi.min((self.f_max + e - b) / d);
            } else if *d < 0.0 {
                lo = lo.max((self.f_max + e - b) / d);
                hi = hi.min((self.f_min - e - b) / d);
            } else if *b < self.f_min - e || *b > self.f_max + e {
                return (1.0, 0.0);
            }
        }
        (lo, hi)
    }

    /// The thrusts t for which `rp` + t `c` + λ `yaw` fits for some λ ∈ [0, 1], as
    /// [lo, hi]. For each λ the thrusts that fit are [low(λ), high(λ)], low the largest
    /// and high the smallest of 2n lines in λ; the extremes over the λ where
    /// low ≤ high lie at λ = 0, 1 or where two lines cross, so those are tried.
    fn thrust_range(
        &self,
        rp: &Mat<MAX_ROTORS, 1>,
        c: &Mat<MAX_ROTORS, 1>,
        yaw: &Mat<MAX_ROTORS, 1>,
    ) -> (f64, f64) {
        // Line k: t = a_k + b_k λ; the first n bound t from above, the last n from below.
        let mut a = [0.0; 2 * MAX_ROTORS];
        let mut b = [0.0; 2 * MAX_ROTORS];
        for i in 0..self.n {
            a[i] = (self.f_max - rp[i]) / c[i];
            a[self.n + i] = (self.f_min - rp[i]) / c[i];
            b[i] = -yaw[i] / c[i];
            b[self.n + i] = b[i];
        }
        let lines = 2 * self.n;
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut try_at = |lambda: f64| {
            if !(0.0..=1.0).contains(&lambda) {
                return;
            }
            let upper = (0..self.n)
                .map(|k| a[k] + b[k] * lambda)
                .fold(f64::INFINITY, f64::min);
            let lower = (self.n..lines)
                .map(|k| a[k] + b[k] * lambda)
                .fold(f64::NEG_INFINITY, f64::max);
            if lower <= upper + self.slack() {
                lo = lo.min(lower);
                hi = hi.max(upper);
            }
        };
        try_at(0.0);
        try_at(1.0);
        for k in 0..lines {
            for l in k + 1..lines {
                let db = b[k] - b[l];
                if db != 0.0 {
                    try_at((a[l] - a[k]) / db);
                }
            }
        }
        (lo, hi)
    }

    /// The thrusts t with `rest` + t `c` within the bounds, as [lo, hi] (empty if lo > hi).
    fn thrust_interval(&self, rest: &Mat<MAX_ROTORS, 1>, c: &Mat<MAX_ROTORS, 1>) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for i in 0..self.n {
            if c[i] > 0.0 {
                lo = lo.max((self.f_min - rest[i]) / c[i]);
                hi = hi.min((self.f_max - rest[i]) / c[i]);
            } else if c[i] < 0.0 {
                lo = lo.max((self.f_max - rest[i]) / c[i]);
                hi = hi.min((self.f_min - rest[i]) / c[i]);
            } else if rest[i] < self.f_min || rest[i] > self.f_max {
                return (f64::INFINITY, f64::NEG_INFINITY);
            }
        }
        (lo, hi)
    }

    /// The largest μ ∈ [0, 1] for which some thrust fits μ `rp`: for every pair of rotors
    /// (i, j), the lower end from i must not pass the upper end from j,
    /// (f_min − μ rp_i)/c_i ≤ (f_max − μ rp_j)/c_j (c > 0 for every layout this accepts:
    /// each rotor carries a share of the thrust).
    fn roll_pitch_scale(&self, rp: &Mat<MAX_ROTORS, 1>, c: &Mat<MAX_ROTORS, 1>) -> f64 {
        let mut mu: f64 = 1.0;
        for i in 0..self.n {
            for j in 0..self.n {
                if c[i] <= 0.0 || c[j] <= 0.0 {
                    continue;
                }
                let coefficient = rp[j] / c[j] - rp[i] / c[i];
                let bound = self.f_max / c[j] - self.f_min / c[i];
                if coefficient > 0.0 {
                    mu = mu.min(bound / coefficient);
                }
            }
        }
        mu.max(0.0)
    }
}

/// First-order motor lag with separate rise and fall time constants (module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MotorLag {
    /// τ while the speed rises to its command, s (≥ 0; 0 is no lag).
    pub rise_s: f64,
    /// τ while it falls, s (≥ 0).
    pub fall_s: f64,
}

impl MotorLag {
    /// The speed `h_s` after a speed of `speed_rad_s` under the held command
    /// `command_rad_s`, exactly.
    #[inline]
    pub fn speed_after(&self, speed_rad_s: f64, command_rad_s: f64, h_s: f64) -> f64 {
        let tau = if command_rad_s > speed_rad_s {
            self.rise_s
        } else {
            self.fall_s
        };
        if tau <= 0.0 {
            return command_rad_s;
        }
        command_rad_s + (speed_rad_s - command_rad_s) * (-h_s / tau).exp()
    }
}

/// A vehicle's rotors as a scenario gives them: the set and, optionally, motor lag.
#[derive(Clone, Debug, PartialEq)]
pub struct RotorSet {
    /// Layout and coefficients.
    pub params: RotorParams,
    /// First-order motor lag; `None` is speeds that follow their commands at once.
    pub motor: Option<MotorLag>,
    /// Ground effect on each rotor's thrust, over the plane z = 0 (whether or not the
    /// scenario makes that plane an obstacle); `None`: none.
    pub ground_effect: Option<GroundEffect>,
    /// Ceiling effect on each rotor's thrust (multiplying the ground's); `None`: none.
    pub ceiling_effect: Option<CeilingEffect>,
    /// Rotor drag K = diag(k_d, k_d, k_z) per body axis, N/((rad/s)·(m/s)) (≥ 0; zero:
    /// none): each rotor feels H_i = −ω_i K v_i at its hub, v_i = Rᵀ(v − w) + Ω × r_i the
    /// air's velocity there (RotorPy's rotor drag and induced inflow, `compute_body_wrench`
    /// in `rotorpy/vehicles/multirotor.py`; RotorS's `rotor_drag_coefficient` is k_d with
    /// k_z = 0). Linear in the rotor speed, as Kai et al. 2017 and Faessler et al. 2018
    /// ("Differential flatness of quadrotor dynamics subject to rotor drag") model it.
    pub drag_n_s2_rad_m: Vec3,
}

/// The rotors as a run drives them: the mixer, the lag and the speeds now.
#[derive(Clone, Debug)]
pub(crate) struct RotorState {
    pub(crate) mixer: Mixer,
    motor: Option<MotorLag>,
    /// e^{−h/τ} for (rise, fall) at the offsets an integrator asks for, h = dt/2 and dt:
    /// the same numbers `exp` gives there, computed once (sixteen `exp` a step otherwise,
    /// measured at half the run's time).
    cached: [(u64, f64, f64); 2],
    /// ω now, rad/s.
    pub(crate) speeds_rad_s: [f64; MAX_ROTORS],
    /// The ground effect, if any.
    ground: Option<GroundEffect>,
    /// The ceiling effect, if any.
    ceiling: Option<CeilingEffect>,
    /// The rotor drag K, if any.
    drag: Option<Vec3>,
    /// The hubs, body frame, m (what the ground and the drag are felt at).
    hubs: [Vec3; MAX_ROTORS],
}

impl RotorState {
    /// The rotors of a run stepped every `dt_s`; their speeds are set by
    /// [`Self::spin_up`] at its first step.
    pub(crate) fn new(mixer: Mixer, motor: Option<MotorLag>, dt_s: f64) -> RotorState {
        let cached = [0.5 * dt_s, dt_s].map(|h| match &motor {
            Some(m) => (h.to_bits(), decay(h, m.rise_s), decay(h, m.fall_s)),
            None => (h.to_bits(), 0.0, 0.0),
        });
        RotorState {
            mixer,
            motor,
            cached,
            speeds_rad_s: [0.0; MAX_ROTORS],
            ground: None,
            ceiling: None,
            drag: None,
            hubs: [Vec3::zeros(); MAX_ROTORS],
        }
    }

    /// The same rotors feeling the ground and the air as `set` says, at its hubs.
    pub(crate) fn with_aero(mut self, set: &RotorSet) -> RotorState {
        for (h, r) in self.hubs.iter_mut().zip(&set.params.rotors) {
            *h = r.position_m;
        }
        self.ground = set.ground_effect;
        self.ceiling = set.ceiling_effect;
        self.drag = (set.drag_n_s2_rad_m != Vec3::zeros()).then_some(set.drag_n_s2_rad_m);
        self
    }

    /// True when the rotors' wrench depends on the stage's state (the ground, the air),
    /// not only on their speeds.
    #[inline]
    pub(crate) fn has_stage_terms(&self) -> bool {
        self.ground.is_some() || self.ceiling.is_some() || self.drag.is_some()
    }

    /// What the ground and the air add to the rotors' wrench at `speeds_rad_s` in state
    /// `s` under the wind `wind_m_s` (world): per rotor, the thrust k_f ω² times
    /// (factor − 1) at its hub's height −(p + R r_i)_z along −b3, and the rotor drag
    /// −ω_i K v_i; as a body force (N) and the body torque of both about the centre
    /// (Σ r_i × f_i, N·m). The drag moments k_m ω² are left as they are: the ground-effect
    /// models give thrust at constant power, not torque. Zero with neither.
    #[inline(never)]
    pub(crate) fn aero_extra(
        &self,
        speeds_rad_s: &[f64; MAX_ROTORS],
        s: &crate::state::State,
        wind_m_s: &Vec3,
    ) -> (Vec3, Vec3) {
        let r = &s.r_body_to_world;
        let air_body = r.transpose() * (s.velocity_m_s - wind_m_s);
        let mut force = Vec3::zeros();
        let mut torque = Vec3::zeros();
        for (hub, w) in self
            .hubs
            .iter()
            .zip(speeds_rad_s)
            .take(self.mixer.rotor_count())
        {
            let mut f = Vec3::zeros();
            if self.ground.is_some() || self.ceiling.is_some() {
                let hub_z = (s.position_m + r * hub).z;
                let ground = self.ground.as_ref().map_or(1.0, |g| g.factor(-hub_z));
                let ceiling = self.ceiling.as_ref().map_or(1.0, |c| c.factor(hub_z));
                f.z -= (ground * ceiling - 1.0) * self.mixer.k_f * w * w;
            }
            if let Some(k) = &self.drag {
                let local = air_body + s.omega_body_rad_s.cross(hub);
                f -= k.component_mul(&local) * *w;
            }
            force += f;
            torque += hub.cross(&f);
        }
        (force, torque)
    }

    /// Sets the speeds to `commands` (a run's first step: the motors start spun up, as
    /// the rigid body starts in the state the scenario gives).
    pub(crate) fn spin_up(&mut self, commands_rad_s: &[f64; MAX_ROTORS]) {
        self.speeds_rad_s = *commands_rad_s;
    }

    /// The speeds `h_s` into a step under `commands_rad_s` ([`MotorLag::speed_after`]).
    #[inline]
    pub(crate) fn speeds_at(
        &self,
        commands_rad_s: &[f64; MAX_ROTORS],
        h_s: f64,
    ) -> [f64; MAX_ROTORS] {
        let Some(lag) = &self.motor else {
            return *commands_rad_s;
        };
        if h_s.to_bits() == 0 {
            return self.speeds_rad_s;
        }
        match self.cached.iter().find(|(h, _, _)| *h == h_s.to_bits()) {
            Some(&(_, rise, fall)) => std::array::from_fn(|i| {
                let (w, c) = (self.speeds_rad_s[i], commands_rad_s[i]);
                c + (w - c) * if c > w { rise } else { fall }
            }),
            None => std::array::from_fn(|i| {
                lag.speed_after(self.speeds_rad_s[i], commands_rad_s[i], h_s)
            }),
        }
    }

    /// True when the speeds follow their commands at once.
    #[inline]
    pub(crate) fn is_ideal(&self) -> bool {
        self.motor.is_none()
    }
}

/// e^{−h/τ}, 0 for no lag (τ = 0), as [`MotorLag::speed_after`] computes it.
fn decay(h_s: f64, tau_s: f64) -> f64 {
    if tau_s <= 0.0 {
        0.0
    } else {
        (-h_s / tau_s).exp()
    }
}

impl RotorSet {
    /// Every rule the rotor set breaks: each parameter on its own, then (only when those
    /// hold) whether the layout can make thrust, roll, pitch and yaw at all.
    pub fn problems(&self) -> Vec<Invalid<VehicleField>> {
        let r = self;
        use VehicleField as F;
        let p = &r.params;
        let mut c = Checker::new();
        if !(4..=MAX_ROTORS).contains(&p.rotors.len()) {
            c.push(F::Rotors, Rule::RotorCount(MAX_ROTORS));
        }
        for (i, rotor) in p.rotors.iter().enumerate() {
            c.coordinates(|axis| F::RotorPosition(i, axis), &rotor.position_m);
        }
        c.positive(F::RotorThrustCoefficient, p.thrust_coefficient_n_s2);
        c.positive(F::RotorMomentCoefficient, p.moment_coefficient_nm_s2);
        c.non_negative(F::RotorSpeedMin, p.speed_min_rad_s);
        match crate::check::positive(p.speed_max_rad_s) {
            Err(rule) => c.push(F::RotorSpeedMax, rule),
            Ok(top) if top <= p.speed_min_rad_s => {
                c.push(F::RotorSpeedMax, Rule::NotAbove(Other::MinimumSpeed));
            }
            Ok(_) => {}
        }
        if let Some(m) = &r.motor {
            c.non_negative(F::MotorRise, m.rise_s);
            c.non_negative(F::MotorFall, m.fall_s);
        }
        for axis in 0..3 {
            c.non_negative(F::RotorDrag(axis), r.drag_n_s2_rad_m[axis]);
        }
        if let Some(ce) = &r.ceiling_effect {
            c.positive(F::CeilingRadius, ce.radius_m);
            c.coordinates(|_| F::CeilingZ, &Vec3::new(0.0, 0.0, ce.ceiling_z_m));
        }
        match r.ground_effect {
            None => {}
            Some(GroundEffect::SingleRotor { radius_m }) => {
                c.positive(F::GroundEffectRadius, radius_m);
            }
            Some(GroundEffect::Multirotor {
                radius_m,
                spacing_m,
            }) => {
                c.positive(F::GroundEffectRadius, radius_m);
                c.positive(F::GroundEffectSpacing, spacing_m);
            }
        }
        if c.is_clean() && Mixer::new(p).is_none() {
            c.push(F::Rotors, Rule::RotorLayout);
        }
        c.problems
    }
}
