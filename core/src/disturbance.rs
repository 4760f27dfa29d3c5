//! Disturbances: external wrench profiles, and wind acting through aerodynamic drag.
//!
//! **Wrench profiles.** Each [`WrenchProfile`] is a force and a torque, in the world or
//! the body frame, times a shape in time: constant; a step on at `on_s` and off at
//! `off_s`; a ramp from 0 at `start_s` to 1 at `end_s`; or a sinusoid per axis,
//! sin(2π f_i t + φ_i). A world-frame torque enters the body as Rᵀ τ, a body-frame force
//! the world as R f. The sum of every profile is the external wrench of
//! [`crate::dynamics`]'s m p̈ = m g e3 − u_T R e3 + f_ext, I ω̇ = −ω × I ω + τ + τ_ext.
//!
//! **Wind and drag.** The air moves at w(t) = w̄ + Σ gusts(t) + turbulence(t), world
//! frame; the vehicle feels the relative airspeed v_a = v − w, in body axes
//! v_b = Rᵀ (v − w). The drag force, world frame, is
//!
//! f_drag = −R (diag(d) v_b + ‖v_b‖ diag(c) v_b),
//!
//! the linear rotor drag −R diag(d) Rᵀ (v − w) of RotorPy (`rotorpy/vehicles/multirotor.py`,
//! its rotor-drag term with the rotor speed folded into d; Faessler et al. 2018, RA-L 3(2),
//! eq. 3) plus RotorPy's quadratic parasitic drag −‖v_b‖ diag(c) v_b. Drag makes no torque.
//! Without wind and with d = c = 0 the drag is exactly zero and the run is the ideal model's,
//! bit for bit (nothing is added then: [`Environment::is_idle`]).
//!
//! **1-cosine gust** (MIL-F-8785C §3.7.3, the discrete gust): inside [t₀, t₀ + L],
//! w_g(t) = (A/2)(1 − cos(2π (t − t₀)/L)), zero outside; its peak A is at t₀ + L/2.
//!
//! **Dryden turbulence**, MIL-F-8785C low altitude (h < 1000 ft, h in ft):
//! L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, σ_w = 0.1 W₂₀,
//! σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4, and the forming filters
//! H_u(s) = σ_u √(2 L_u/(π V)) / (1 + (L_u/V) s),
//! H_{v,w}(s) = σ √(L/(π V)) (1 + √3 (L/V) s) / (1 + (L/V) s)²,
//! whose one-sided spectra Φ(ω) = |H(jω)|² integrate to σ² over ω ∈ [0, ∞). MIL-HDBK-1797
//! writes H_v, H_w with 2L and halves L_v, L_w: the same spectra, so one implementation
//! serves both. u is along the mean wind's horizontal direction (north without one), v
//! across it, w vertical. V is the airspeed of Taylor's frozen turbulence: a hovering
//! vehicle has none, so V defaults to the mean wind speed, floored at [`DRYDEN_MIN_AIRSPEED_M_S`];
//! h is floored at 10 ft (where L_w = h would vanish at the ground) and capped at 1000 ft.
//!
//! Each filter is discretised exactly (the sampled process has the continuous one's
//! autocovariance at every lag k·dt, whatever dt): x ← Φ x + L n with Φ = e^{A dt},
//! L Lᵀ = ∫₀^dt e^{As} B Bᵀ e^{Aᵀs} ds (Van Loan 1978), n standard normal from the
//! scenario's seed; the filter starts from its stationary distribution, so the variance is
//! σ² from t = 0. The turbulence is updated once per step and held over it.

use crate::math::{Mat, Mat2, Mat3, Vec2, Vec3, expm};
use crate::rng::SplitMix64;
use crate::state::{State, Wrench};

/// The frame a wrench profile's vectors are given in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frame {
    /// World NED.
    World,
    /// Body FRD.
    Body,
}

/// The shape in time of a wrench profile (a factor on its vectors).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Profile {
    /// Always 1.
    Constant,
    /// 1 on [on_s, off_s), 0 elsewhere (`off_s` = ∞: never off).
    Step {
        /// s.
        on_s: f64,
        /// s.
        off_s: f64,
    },
    /// 0 before `start_s`, rising linearly to 1 at `end_s`, 1 after.
    Ramp {
        /// s.
        start_s: f64,
        /// s.
        end_s: f64,
    },
    /// sin(2π f_i t + φ_i) per axis i, on the force's and the torque's component i.
    Sinusoid {
        /// Hz, per axis (≥ 0).
        frequency_hz: Vec3,
        /// rad, per axis.
        phase_rad: Vec3,
    },
}

/// One external wrench in time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WrenchProfile {
    /// Force (amplitude for a sinusoid), N.
    pub force_n: Vec3,
    /// Torque (amplitude for a sinusoid), N·m.
    pub torque_nm: Vec3,
    /// The frame of both vectors.
    pub frame: Frame,
    /// The shape in time.
    pub profile: Profile,
}

impl WrenchProfile {
    /// A constant wrench: force in the world frame and torque in the body frame, as the
    /// old `external_force_n` / `external_torque_nm` of a vehicle were.
    pub fn constant(frame: Frame, force_n: Vec3, torque_nm: Vec3) -> WrenchProfile {
        WrenchProfile {
            force_n,
            torque_nm,
            frame,
            profile: Profile::Constant,
        }
    }

    /// (force, torque) at `t_s` in the profile's frame.
    #[inline]
    pub fn at(&self, t_s: f64) -> (Vec3, Vec3) {
        let k = match self.profile {
            Profile::Constant => return (self.force_n, self.torque_nm),
            Profile::Step { on_s, off_s } => {
                if t_s >= on_s && t_s < off_s {
                    1.0
                } else {
                    0.0
                }
            }
            Profile::Ramp { start_s, end_s } => {
                if t_s <= start_s {
                    0.0
                } else if t_s >= end_s {
                    1.0
                } else {
                    (t_s - start_s) / (end_s - start_s)
                }
            }
            Profile::Sinusoid {
                frequency_hz,
                phase_rad,
            } => {
                let s = Vec3::from_fn(|i, _| {
                    (std::f64::consts::TAU * frequency_hz[i] * t_s + phase_rad[i]).sin()
                });
                return (
                    self.force_n.component_mul(&s),
                    self.torque_nm.component_mul(&s),
                );
            }
        };
        (self.force_n * k, self.torque_nm * k)
    }
}

/// A discrete 1-cosine gust.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gust {
    /// t₀, s.
    pub start_s: f64,
    /// L, s (> 0): the gust's whole length.
    pub length_s: f64,
    /// Peak wind A, world frame, m/s.
    pub amplitude_m_s: Vec3,
}

impl Gust {
    /// The gust's wind at `t_s`, m/s.
    #[inline]
    pub fn at(&self, t_s: f64) -> Vec3 {
        let s = (t_s - self.start_s) / self.length_s;
        if (0.0..=1.0).contains(&s) {
            self.amplitude_m_s * (0.5 * (1.0 - (std::f64::consts::TAU * s).cos()))
        } else {
            Vec3::zeros()
        }
    }
}

/// Dryden turbulence parameters (MIL-F-8785C low altitude, see the module doc).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrydenParams {
    /// W₂₀: the wind speed at 20 ft, m/s (> 0); the handbook's light, moderate and severe
    /// turbulence are 15, 30 and 45 kt (7.7, 15.4, 23.2 m/s).
    pub w20_m_s: f64,
    /// Altitude h of the intensities and scale lengths, m (> 0; used within 10–1000 ft).
    pub altitude_m: f64,
    /// V of Taylor's hypothesis, m/s (> 0); `None`: the mean wind speed, floored.
    pub airspeed_m_s: Option<f64>,
}

/// The airspeed floor of Taylor's hypothesis, m/s: below it the filters' time constants
/// L/V (L_u ≈ 15 m at 2 m altitude) outgrow the runs, and at V = 0 they degenerate.
pub const DRYDEN_MIN_AIRSPEED_M_S: f64 = 1.0;

const FT_M: f64 = 0.3048;

/// The altitudes the low-altitude model is used within, m: 10 ft (where L_w = h would
/// vanish at the ground) to 1000 ft (the handbook's upper end of "low altitude").
pub const DRYDEN_ALTITUDE_M: (f64, f64) = (10.0 * FT_M, 1000.0 * FT_M);

impl DrydenParams {
    /// The altitude actually used, m ([`DRYDEN_ALTITUDE_M`]).
    pub fn effective_altitude_m(&self) -> f64 {
        self.altitude_m
            .clamp(DRYDEN_ALTITUDE_M.0, DRYDEN_ALTITUDE_M.1)
    }

    /// (σ_u, σ_v, σ_w), m/s.
    pub fn intensities_m_s(&self) -> Vec3 {
        let h_ft = self.effective_altitude_m() / FT_M;
        let sigma_w = 0.1 * self.w20_m_s;
        let sigma_uv = sigma_w / (0.177 + 0.000823 * h_ft).powf(0.4);
        Vec3::new(sigma_uv, sigma_uv, sigma_w)
    }

    /// (L_u, L_v, L_w), m.
    pub fn scale_lengths_m(&self) -> Vec3 {
        let h_ft = self.effective_altitude_m() / FT_M;
        let l_uv = h_ft / (0.177 + 0.000823 * h_ft).powf(1.2);
        Vec3::new(l_uv, l_uv, h_ft) * FT_M
    }

    /// V, m/s, given the mean wind.
    pub fn airspeed(&self, mean_wind_m_s: &Vec3) -> f64 {
        self.airspeed_m_s
            .unwrap_or_else(|| mean_wind_m_s.norm().max(DRYDEN_MIN_AIRSPEED_M_S))
    }

    /// The analytic one-sided power spectral density of axis `axis` (0 = u, 1 = v,
    /// 2 = w) at `f_hz`, in (m/s)²/Hz: 2π Φ(2π f), so that it integrates to σ² over
    /// f ∈ [0, ∞).
    pub fn psd(&self, axis: usize, f_hz: f64, airspeed_m_s: f64) -> f64 {
        let sigma = self.intensities_m_s()[axis];
        let l = self.scale_lengths_m()[axis];
        let x = l * std::f64::consts::TAU * f_hz / airspeed_m_s;
        let phi = if axis == 0 {
            sigma * sigma * 2.0 * l / (std::f64::consts::PI * airspeed_m_s) / (1.0 + x * x)
        } else {
            sigma * sigma * l / (std::f64::consts::PI * airspeed_m_s) * (1.0 + 3.0 * x * x)
                / (1.0 + x * x).powi(2)
        };
        std::f64::consts::TAU * phi
    }
}

/// One axis's forming filter, discretised: x ← Φ x + L n, y = c · x.
#[derive(Clone, Debug, PartialEq)]
struct Filter {
    phi: Mat2,
    noise: Mat2,
    c: Vec2,
    x: Vec2,
}

/// The lower Cholesky factor of a symmetric positive semi-definite 2×2 matrix (a zero
/// pivot, as the first-order filter's unused state has, gives a zero column).
fn cholesky2(p: &Mat2) -> Mat2 {
    let l11 = p[(0, 0)].max(0.0).sqrt();
    let l21 = if l11 > 0.0 { p[(1, 0)] / l11 } else { 0.0 };
    let l22 = (p[(1, 1)] - l21 * l21).max(0.0).sqrt();
    Mat2::new(l11, 0.0, l21, l22)
}

/// The stationary covariance P of ẋ = A x + B n (unit-intensity white n):
/// A P + P Aᵀ + B Bᵀ = 0, solved for the three unknowns of a symmetric 2×2 P.
fn stationary_covariance(a: &Mat2, bbt: &Mat2) -> Mat2 {
    let (a11, a12, a21, a22) = (a[(0, 0)], a[(0, 1)], a[(1, 0)], a[(1, 1)]);
    // Unknowns (p11, p12, p22).
    let m = Mat3::new(
        2.0 * a11,
        2.0 * a12,
        0.0,
        a21,
        a11 + a22,
        a12,
        0.0,
        2.0 * a21,
        2.0 * a22,
    );
    let rhs = -Vec3::new(bbt[(0, 0)], bbt[(0, 1)], bbt[(1, 1)]);
    let p = m.lu().solve(&rhs).unwrap_or_else(Vec3::zeros);
    Mat2::new(p.x, p.y, p.y, p.z)
}

impl Filter {
    /// The forming filter of σ, L, V (`first_order`: H_u's), at step `dt_s`, started
    /// from its stationary distribution drawn from `rng`.
    fn new(
        sigma: f64,
        l_m: f64,
        v_m_s: f64,
        first_order: bool,
        dt_s: f64,
        rng: &mut Normal,
    ) -> Filter {
        let t = l_m / v_m_s;
        // States and output, before scaling to σ: H_u ∝ 1/(1 + T s) with x1' = (n − x1)/T;
        // H_v,w ∝ (1 + √3 T s)/(1 + T s)² with x1' = x2, x2' = (n − x1 − 2 T x2)/T².
        let (a, b, c) = if first_order {
            (
                Mat2::new(-1.0 / t, 0.0, 0.0, -1.0 / t),
                Vec2::new(1.0 / t, 0.0),
                Vec2::new(1.0, 0.0),
            )
        } else {
            (
                Mat2::new(0.0, 1.0, -1.0 / (t * t), -2.0 / t),
                Vec2::new(0.0, 1.0 / (t * t)),
                Vec2::new(1.0, 3f64.sqrt() * t),
            )
        };
        let bbt = b * b.transpose();
        let p = stationary_covariance(&a, &bbt);
        let var = (c.transpose() * p * c)[(0, 0)];
        let c = c * (sigma / var.sqrt());
        // Van Loan: exp([[−A, B Bᵀ], [0, Aᵀ]] dt) = [[·, Φ⁻¹ Q], [0, Φᵀ]].
        let mut m = Mat::<4, 4>::zeros();
        m.fixed_view_mut::<2, 2>(0, 0).copy_from(&(-a * dt_s));
        m.fixed_view_mut::<2, 2>(0, 2).copy_from(&(bbt * dt_s));
        m.fixed_view_mut::<2, 2>(2, 2)
            .copy_from(&(a.transpose() * dt_s));
        let e = expm(&m);
        let phi: Mat2 = e.fixed_view::<2, 2>(2, 2).transpose();
        let q: Mat2 = phi * e.fixed_view::<2, 2>(0, 2);
        let q = (q + q.transpose()) * 0.5;
        let x = cholesky2(&p) * Vec2::new(rng.draw(), rng.draw());
        Filter {
            phi,
            noise: cholesky2(&q),
            c,
            x,
        }
    }

    #[inline]
    fn output(&self) -> f64 {
        self.c.dot(&self.x)
    }

    #[inline]
    fn advance(&mut self, rng: &mut Normal) {
        let n = Vec2::new(rng.draw(), rng.draw());
        self.x = self.phi * self.x + self.noise * n;
    }
}

/// Standard normal draws (Marsaglia's polar method) from a [`SplitMix64`]: deterministic
/// for a seed, a spare kept for the next call.
#[derive(Clone, Debug, PartialEq)]
pub struct Normal {
    rng: SplitMix64,
    spare: Option<f64>,
}

impl Normal {
    /// A stream seeded with `seed`.
    pub fn new(seed: u64) -> Normal {
        Normal {
            rng: SplitMix64::new(seed),
            spare: None,
        }
    }

    /// The next standard normal number.
    #[inline]
    pub fn draw(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (a, b) = self.polar();
        self.spare = Some(b);
        a
    }

    /// The next two standard normal numbers: the same two [`Normal::draw`] would give in
    /// turn, without the spare's bookkeeping (an IMU draws twelve a sample).
    #[inline]
    pub fn draw_pair(&mut self) -> (f64, f64) {
        match self.spare.take() {
            Some(s) => (s, self.draw()),
            None => self.polar(),
        }
    }

    /// One pair of Marsaglia's polar method.
    #[inline]
    fn polar(&mut self) -> (f64, f64) {
        loop {
            let u = 2.0 * self.rng.next_f64() - 1.0;
            let v = 2.0 * self.rng.next_f64() - 1.0;
            let s = u * u + v * v;
            if s > 0.0 && s < 1.0 {
                let k = (-2.0 * s.ln() / s).sqrt();
                return (u * k, v * k);
            }
        }
    }
}

/// Dryden turbulence as it runs: three filters and their noise.
#[derive(Clone, Debug, PartialEq)]
pub struct Turbulence {
    filters: [Filter; 3],
    /// Columns: the u, v, w directions in the world frame.
    axes: Mat3,
    rng: Normal,
}

/// The stream of the turbulence's draws is the seed's, mixed so that it is independent of
/// the random-walk escape's, which uses the seed itself.
const TURBULENCE_STREAM: u64 = 0xD1B5_4A32_D192_ED03;

impl Turbulence {
    /// The turbulence of `p` under the mean wind `mean_m_s`, stepped every `dt_s`,
    /// seeded with `seed`.
    pub fn new(p: &DrydenParams, mean_m_s: &Vec3, dt_s: f64, seed: u64) -> Turbulence {
        let mut rng = Normal::new(seed ^ TURBULENCE_STREAM);
        let v = p.airspeed(mean_m_s);
        let sigma = p.intensities_m_s();
        let l = p.scale_lengths_m();
        let filters =
            std::array::from_fn(|i| Filter::new(sigma[i], l[i], v, i == 0, dt_s, &mut rng));
        let h = Vec3::new(mean_m_s.x, mean_m_s.y, 0.0);
        let u = if h.norm() > 1e-9 {
            h.normalize()
        } else {
            Vec3::x()
        };
        let down = Vec3::z();
        let axes = Mat3::from_columns(&[u, down.cross(&u), down]);
        Turbulence { filters, axes, rng }
    }

    /// The turbulent wind now, world frame, m/s.
    #[inline]
    pub fn wind_m_s(&self) -> Vec3 {
        self.axes
            * Vec3::new(
                self.filters[0].output(),
                self.filters[1].output(),
                self.filters[2].output(),
            )
    }

    /// The turbulence in (u, v, w) axes, m/s.
    pub fn components_m_s(&self) -> Vec3 {
        Vec3::from_fn(|i, _| self.filters[i].output())
    }

    /// One step on.
    #[inline]
    pub fn advance(&mut self) {
        for f in &mut self.filters {
            f.advance(&mut self.rng);
        }
    }
}

/// The wind field.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Wind {
    /// w̄, world frame, m/s.
    pub mean_m_s: Vec3,
    /// 1-cosine gusts, added to the mean.
    pub gusts: Vec<Gust>,
    /// Dryden turbulence, added to both.
    pub turbulence: Option<DrydenParams>,
}

impl Wind {
    /// True when the air is still.
    pub fn is_calm(&self) -> bool {
        self.mean_m_s == Vec3::zeros() && self.gusts.is_empty() && self.turbulence.is_none()
    }
}

/// Drag coefficients, body axes.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Drag {
    /// d, N·s/m (≥ 0).
    pub linear_n_s_m: Vec3,
    /// c, N·s²/m² (≥ 0).
    pub quadratic_n_s2_m2: Vec3,
}

impl Drag {
    /// True when both are zero.
    pub fn is_zero(&self) -> bool {
        self.linear_n_s_m == Vec3::zeros() && self.quadratic_n_s2_m2 == Vec3::zeros()
    }

    /// The drag force, world frame, N, at relative airspeed `airspeed_world_m_s` (v − w).
    #[inline]
    pub fn force_world_n(&self, r_body_to_world: &Mat3, airspeed_world_m_s: &Vec3) -> Vec3 {
        let vb = r_body_to_world.transpose() * airspeed_world_m_s;
        let fb = self.linear_n_s_m.component_mul(&vb)
            + self.quadratic_n_s2_m2.component_mul(&vb) * vb.norm();
        -(r_body_to_world * fb)
    }
}

/// Every disturbance of a scenario (the drag that lets the wind act is the vehicle's,
/// [`crate::Vehicle::drag`]).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Disturbances {
    /// External wrench profiles, summed.
    pub wrenches: Vec<WrenchProfile>,
    /// The wind.
    pub wind: Wind,
}

/// What the environment does to the vehicle at one instant.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct External {
    /// The whole external force (profiles and drag), world frame, N.
    pub force_world_n: Vec3,
    /// The whole external torque, body frame, N·m.
    pub torque_body_nm: Vec3,
    /// The wind, world frame, m/s.
    pub wind_m_s: Vec3,
    /// The drag force, world frame, N.
    pub drag_world_n: Vec3,
}

impl External {
    /// The wrench part, as the dynamics take it.
    #[inline]
    pub fn wrench(&self) -> Wrench {
        Wrench {
            force_world_n: self.force_world_n,
            torque_body_nm: self.torque_body_nm,
        }
    }
}

/// The disturbances of one run: the scenario's [`Disturbances`] and the turbulence's state.
#[derive(Clone, Debug, PartialEq)]
pub struct Environment {
    wrenches: Vec<WrenchProfile>,
    mean_m_s: Vec3,
    gusts: Vec<Gust>,
    turbulence: Option<Turbulence>,
    drag: Drag,
    airflow: bool,
    idle: bool,
}

impl Environment {
    /// The environment of `d` acting on a vehicle with `drag`, for a run with step `dt_s`
    /// and seed `seed`.
    pub fn new(d: &Disturbances, drag: &Drag, dt_s: f64, seed: u64) -> Environment {
        let airflow = !drag.is_zero();
        Environment {
            wrenches: d.wrenches.clone(),
            mean_m_s: d.wind.mean_m_s,
            gusts: d.wind.gusts.clone(),
            turbulence: d
                .wind
                .turbulence
                .map(|p| Turbulence::new(&p, &d.wind.mean_m_s, dt_s, seed)),
            drag: *drag,
            airflow,
            idle: d.wrenches.is_empty() && d.wind.is_calm() && !airflow,
        }
    }

    /// True when nothing disturbs the vehicle: the external wrench is zero at all times.
    #[inline]
    pub fn is_idle(&self) -> bool {
        self.idle
    }

    /// The wind at `t_s`, m/s (the turbulence as of the current step).
    #[inline]
    pub fn wind_m_s(&self, t_s: f64) -> Vec3 {
        let mut w = self.mean_m_s;
        for g in &self.gusts {
            w += g.at(t_s);
        }
        if let Some(t) = &self.turbulence {
            w += t.wind_m_s();
        }
        w
    }

    /// Everything acting on `state` at `t_s`.
    #[inline(always)]
    pub fn at(&self, t_s: f64, state: &State) -> External {
        // Forced inline so that the undisturbed run (five calls a step: the loop's and
        // RK4's four stages) pays one predictable branch, not a call returning 96 bytes:
        // measured 7.6 % more instructions than before disturbances existed without it.
        if self.idle {
            return External::default();
        }
        self.disturbed_at(t_s, state)
    }

    fn disturbed_at(&self, t_s: f64, state: &State) -> External {
        let r = &state.r_body_to_world;
        let mut force = Vec3::zeros();
        let mut torque = Vec3::zeros();
        for w in &self.wrenches {
            let (f, tau) = w.at(t_s);
            match w.frame {
                Frame::World => {
                    force += f;
                    torque += r.transpose() * tau;
                }
                Frame::Body => {
                    force += r * f;
                    torque += tau;
                }
            }
        }
        let wind = self.wind_m_s(t_s);
        let drag = if self.airflow {
            self.drag.force_world_n(r, &(state.velocity_m_s - wind))
        } else {
            Vec3::zeros()
        };
        External {
            force_world_n: force + drag,
            torque_body_nm: torque,
            wind_m_s: wind,
            drag_world_n: drag,
        }
    }

    /// One step on (the turbulence's next value).
    #[inline]
    pub fn advance(&mut self) {
        if let Some(t) = &mut self.turbulence {
            t.advance();
        }
    }
}
