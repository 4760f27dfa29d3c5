//! Fixed-step integrators for the coordinate-free model, the command held over the step.
//!
//! - [`Integrator::Rk4`]: classical 4th-order Runge–Kutta on the embedding of SO(3) in R⁹,
//!   followed by one Newton–Schulz projection back onto SO(3) ([`crate::math::reorthonormalize`]).
//!   The projection moves R by O(local error²), so the method stays 4th order while
//!   ‖RᵀR − I‖ stays at rounding level over millions of steps (tested).
//! - [`Integrator::SemiImplicitEuler`]: v and ω first, then p and R with the new rates;
//!   R is advanced by the exponential map, R ← R exp(S(ω dt)), so it is on SO(3) by
//!   construction. First order, about 4× cheaper.
//!
//! The external wrench is evaluated at each stage's time and state (`external(h, state)`,
//! h the stage's offset into the step), so a drag or a profile in time is integrated to
//! the scheme's order.

use crate::dynamics::derivative;
use crate::math::{exp_so3, reorthonormalize};
use crate::state::{Command, State, StateDerivative, Wrench};
use crate::vehicle::Vehicle;

/// The integration scheme of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Integrator {
    /// Classical RK4 with projection onto SO(3) (default).
    Rk4,
    /// Semi-implicit (symplectic) Euler with an exponential-map attitude update.
    SemiImplicitEuler,
}

#[inline]
fn offset(state: &State, k: &StateDerivative, h: f64) -> State {
    State {
        position_m: state.position_m + k.position_dot * h,
        velocity_m_s: state.velocity_m_s + k.velocity_dot * h,
        r_body_to_world: state.r_body_to_world + k.rotation_dot * h,
        omega_body_rad_s: state.omega_body_rad_s + k.omega_dot * h,
    }
}

/// The external wrench of an undisturbed world: none, at any time and state.
#[inline]
pub fn calm(_h_s: f64, _state: &State) -> Wrench {
    Wrench::default()
}

/// Advances `state` by `dt_s` under `command` and the external wrench `external(h, s)`
/// at offset h into the step and state s.
#[inline]
pub fn step(
    integrator: Integrator,
    vehicle: &Vehicle,
    state: &State,
    command: &Command,
    dt_s: f64,
    external: impl Fn(f64, &State) -> Wrench,
) -> State {
    let d = |h: f64, s: &State| derivative(vehicle, s, command, &external(h, s));
    match integrator {
        Integrator::Rk4 => {
            let half = 0.5 * dt_s;
            let k1 = d(0.0, state);
            let k2 = d(half, &offset(state, &k1, half));
            let k3 = d(half, &offset(state, &k2, half));
            let k4 = d(dt_s, &offset(state, &k3, dt_s));
            let h6 = dt_s / 6.0;
            let r = state.r_body_to_world
                + (k1.rotation_dot + (k2.rotation_dot + k3.rotation_dot) * 2.0 + k4.rotation_dot)
                    * h6;
            State {
                position_m: state.position_m
                    + (k1.position_dot
                        + (k2.position_dot + k3.position_dot) * 2.0
                        + k4.position_dot)
                        * h6,
                velocity_m_s: state.velocity_m_s
                    + (k1.velocity_dot
                        + (k2.velocity_dot + k3.velocity_dot) * 2.0
                        + k4.velocity_dot)
                        * h6,
                r_body_to_world: reorthonormalize(&r),
                omega_body_rad_s: state.omega_body_rad_s
                    + (k1.omega_dot + (k2.omega_dot + k3.omega_dot) * 2.0 + k4.omega_dot) * h6,
            }
        }
        Integrator::SemiImplicitEuler => {
            let k = d(0.0, state);
            let velocity = state.velocity_m_s + k.velocity_dot * dt_s;
            let omega = state.omega_body_rad_s + k.omega_dot * dt_s;
            State {
                position_m: state.position_m + velocity * dt_s,
                velocity_m_s: velocity,
                r_body_to_world: state.r_body_to_world * exp_so3(&(omega * dt_s)),
                omega_body_rad_s: omega,
            }
        }
    }
}
