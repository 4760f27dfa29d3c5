//! Momentum-based estimator of the external wrench, r-th order (Ruggiero, Cacace,
//! Sadeghian & Lippiello 2015, "Passivity-based control of VToL UAVs with a momentum-based
//! estimator of external wrench and unmodeled dynamics", Robotics and Autonomous Systems
//! 72, §4; prior-art §1.7; the course projects use r = 2, c₀ = 10).
//!
//! With the generalised momentum q and the model's own forces F (everything the
//! controller knows: gravity, thrust, gyroscopic torque and the commanded torque),
//! q̇ = F + w, where w is the unknown wrench. The estimator
//!
//! γ₁ = K₁ (q − ∫ (F + ŵ) dt),  γ_i = K_i ∫ (γ_{i−1} − ŵ) dt (i = 2…r),  ŵ = γ_r,
//!
//! makes ŵ = c₀^r / (s + c₀)^r · w when the gains K_i = c₀ · i / (r − i + 1) (so that
//! s^r + K_r s^{r−1} + K_r K_{r−1} s^{r−2} + … + K_r⋯K₁ = (s + c₀)^r): r = 1 is a
//! first-order low-pass of time constant 1/c₀; every order is exact in steady state.
//!
//! The paper's q is [m ṗ; M(η) η̇] in RPY coordinates, so it estimates Qᵀ τ_e. Here the
//! angular part is the body momentum I ω (I ω̇ = −ω × I ω + τ + τ_e), so ŵ's torque is the
//! body torque τ_e itself and the estimator has no pitch singularity; the two agree in
//! steady state (Qᵀ constant), and differ in transients only by Q's rotation.
//!
//! Discretisation: q is the integrated state, exact; ∫ F over a step uses the trapezoid of
//! F at its two ends (the command is held over the step); the linear cascade is advanced
//! exactly for the step's mean wrench w̄ = (Δq − ∫ F)/dt, x ← Φ x + Γ w̄ with
//! [Φ Γ; 0 1] = exp([A B; 0 0] dt), so the designed transfer function holds at any dt.

use crate::math::{E3, Mat, Vec3};
use crate::state::{Command, State, Wrench};
use crate::vehicle::Vehicle;

/// The estimator's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EstimatorParams {
    /// r, 1…4 ([`ESTIMATOR_ORDERS`]).
    pub order: u8,
    /// c₀, 1/s (> 0): the bandwidth of every pole.
    pub c0_1_s: f64,
}

/// The orders r an estimator may have: the course projects use 1 and 2; above 4 the
/// cascade adds lag without removing more noise at these rates.
pub const ESTIMATOR_ORDERS: (u8, u8) = (1, 4);

impl EstimatorParams {
    /// r = 2, c₀ = 10 s⁻¹: the course projects' choice (prior-art §1.7, F1).
    pub fn course() -> EstimatorParams {
        EstimatorParams {
            order: 2,
            c0_1_s: 10.0,
        }
    }

    /// K₁…K_r (the rest zero).
    pub fn gains(&self) -> [f64; 4] {
        let r = f64::from(self.order);
        std::array::from_fn(|i| {
            let i = i as f64 + 1.0;
            if i <= r {
                self.c0_1_s * i / (r - i + 1.0)
            } else {
                0.0
            }
        })
    }
}

/// The estimator as it runs: four states (z, γ₂, …, γ_r, padded) per wrench component.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimator {
    phi: Mat<4, 4>,
    gamma: Mat<4, 1>,
    /// The row that reads ŵ off the states.
    out: Mat<1, 4>,
    /// States × (fx, fy, fz, τx, τy, τz).
    x: Mat<4, 6>,
}

impl Estimator {
    /// A resting estimator (ŵ = 0) stepped every `dt_s`.
    pub fn new(p: &EstimatorParams, dt_s: f64) -> Estimator {
        let r = usize::from(p.order);
        let k = p.gains();
        // State (z, γ₂, …, γ_r): z' = w − ŵ, γ₂' = K₂ (K₁ z − ŵ), γ_i' = K_i (γ_{i−1} − ŵ).
        let mut out = Mat::<1, 4>::zeros();
        if r == 1 {
            out[0] = k[0];
        } else {
            out[r - 1] = 1.0;
        }
        let mut aug = Mat::<5, 5>::zeros();
        for j in 0..4 {
            aug[(0, j)] = -out[j];
        }
        for i in 1..r {
            let previous = if i == 1 { k[0] } else { 1.0 };
            aug[(i, i - 1)] += k[i] * previous;
            for j in 0..4 {
                aug[(i, j)] -= k[i] * out[j];
            }
        }
        aug[(0, 4)] = 1.0; // B = e₁: the wrench drives z.
        let e = crate::math::expm(&(aug * dt_s));
        Estimator {
            phi: e.fixed_view::<4, 4>(0, 0).into(),
            gamma: e.fixed_view::<4, 1>(0, 4).into(),
            out,
            x: Mat::<4, 6>::zeros(),
        }
    }

    /// ŵ now.
    #[inline]
    pub fn estimate(&self) -> Wrench {
        let w = self.out * self.x;
        Wrench {
            force_world_n: Vec3::new(w[0], w[1], w[2]),
            torque_body_nm: Vec3::new(w[3], w[4], w[5]),
        }
    }

    /// Takes in one step from `before` to `after` under `command`.
    #[inline]
    pub fn update(
        &mut self,
        vehicle: &Vehicle,
        before: &State,
        after: &State,
        command: &Command,
        dt_s: f64,
    ) {
        let model = |s: &State| {
            let force = E3 * (vehicle.mass_kg * vehicle.gravity_m_s2)
                - s.r_body_to_world * E3 * command.thrust_n;
            let iw = vehicle.inertia_kg_m2 * s.omega_body_rad_s;
            let torque = -s.omega_body_rad_s.cross(&iw) + command.torque_body_nm;
            (force, torque, iw)
        };
        let (f0, t0, h0) = model(before);
        let (f1, t1, h1) = model(after);
        let dp = (after.velocity_m_s - before.velocity_m_s) * vehicle.mass_kg;
        let mean_f = (dp - (f0 + f1) * (0.5 * dt_s)) / dt_s;
        let mean_t = (h1 - h0 - (t0 + t1) * (0.5 * dt_s)) / dt_s;
        let w = Mat::<1, 6>::from_row_slice(&[
            mean_f.x, mean_f.y, mean_f.z, mean_t.x, mean_t.y, mean_t.z,
        ]);
        self.x = self.phi * self.x + self.gamma * w;
    }
}
