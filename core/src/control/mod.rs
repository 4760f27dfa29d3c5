//! Tracking controllers. Each maps (state, reference) to a thrust and body torque, and
//! reports its tracking errors and any singularity it had to step around.
//!
//! Both controllers compute the desired attitude's rates and accelerations analytically
//! through the closed loop: the desired attitude depends on the state through the outer
//! loop, so its derivatives use the model's actual acceleration and jerk (from the
//! commanded thrust, R and ω) with the reference's jerk and snap (prior-art §1.3).
//! Feeding forward only the reference's derivatives leaves the attitude loop as an
//! unstable lag inside the position loop; [`AttitudeFeedforward::ReferenceOnly`] keeps that
//! variant for study and for the test that shows it.

mod geometric;
mod hierarchical;
mod passivity;

pub use geometric::{DesiredRotation, GeometricController, GeometricGains};
pub use hierarchical::{
    DesiredAttitude, HierarchicalController, HierarchicalGains, desired_roll_pitch_thrust,
    report_inner_loop_torque,
};
pub use passivity::{PassivityController, PassivityGains, passivity_literal_torque};

use crate::math::Vec3;
use crate::reference::Reference;
use crate::state::{State, Wrench};
use crate::vehicle::Vehicle;

/// What a controller senses besides the state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensed {
    /// The external force an accelerometer implies (m times the measured acceleration,
    /// minus gravity and thrust), world frame, N: the closed-loop feed-forward's
    /// acceleration includes it. Zero in a still, undisturbed world.
    pub external_force_n: Vec3,
    /// The estimator's wrench, when the scenario has an estimator.
    pub estimate: Option<Wrench>,
}

/// How the derivatives of the desired attitude are obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AttitudeFeedforward {
    /// Chain rule through the feedback (model acceleration and jerk): exact, stable.
    ClosedLoop,
    /// Only the reference's own jerk and snap (unstable for the report's gains; for study).
    ReferenceOnly,
}

/// A singular configuration the controller avoided with a bounded fallback.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SingularityKind {
    /// μ_z − g ≥ 0: the outer loop asked for thrust not pointing up.
    ThrustNotUp,
    /// The desired tilt exceeded the limit, near φ_d or θ_d = ±π/2.
    TiltLimit,
    /// The roll inversion's asin argument left [−1, 1].
    AsinDomain,
    /// The vehicle's pitch θ is near ±π/2, where Q(η) is singular.
    PitchSingular,
    /// The commanded thrust vector vanished; its direction is undefined.
    ZeroThrust,
    /// The desired heading is parallel to the thrust axis (geometric controller).
    HeadingUndefined,
    /// A non-finite command was replaced by hover.
    NonFiniteCommand,
}

impl SingularityKind {
    /// Stable snake_case name for outputs.
    pub fn name(self) -> &'static str {
        match self {
            SingularityKind::ThrustNotUp => "thrust_not_up",
            SingularityKind::TiltLimit => "tilt_limit",
            SingularityKind::AsinDomain => "asin_domain",
            SingularityKind::PitchSingular => "pitch_singular",
            SingularityKind::ZeroThrust => "zero_thrust",
            SingularityKind::HeadingUndefined => "heading_undefined",
            SingularityKind::NonFiniteCommand => "non_finite_command",
        }
    }
}

/// What a controller computes in one call.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ControlOutput {
    /// Collective thrust, N (before saturation).
    pub thrust_n: f64,
    /// Body torque, N·m (before saturation).
    pub torque_body_nm: Vec3,
    /// Attitude error: e_η = η − η_d (rad, yaw wrapped) for the hierarchical controller,
    /// e_R = ½ (R_cᵀR − RᵀR_c)^∨ for the geometric one.
    pub attitude_error: Vec3,
    /// Rate error: ė_η (rad/s) or e_Ω = Ω − RᵀR_c Ω_c (rad/s).
    pub rate_error: Vec3,
    /// The singularity met in this call, if any.
    pub singularity: Option<SingularityKind>,
}

/// The controller of one run.
#[derive(Clone, Debug)]
pub enum Controller {
    /// RPY hierarchical controller with feedback-linearised inner loop (report §2).
    Hierarchical(HierarchicalController),
    /// Geometric controller on SE(3) (Lee, Leok & McClamroch 2010).
    Geometric(GeometricController),
    /// Passivity-based RPY controller (Ruggiero et al. 2015).
    Passivity(PassivityController),
}

impl Controller {
    /// One control update.
    #[inline]
    pub fn compute(
        &mut self,
        vehicle: &Vehicle,
        state: &State,
        reference: &Reference,
        sensed: &Sensed,
    ) -> ControlOutput {
        let out = match self {
            Controller::Hierarchical(c) => c.compute(vehicle, state, reference, sensed),
            Controller::Geometric(c) => c.compute(vehicle, state, reference, sensed),
            Controller::Passivity(c) => c.compute(vehicle, state, reference, sensed),
        };
        if out.thrust_n.is_finite() && out.torque_body_nm.iter().all(|x| x.is_finite()) {
            out
        } else {
            // Cannot happen with finite inputs (every division is guarded); this keeps the
            // promise of no NaN even if it someday does.
            ControlOutput {
                thrust_n: vehicle.hover_thrust_n(),
                torque_body_nm: Vec3::zeros(),
                attitude_error: Vec3::zeros(),
                rate_error: Vec3::zeros(),
                singularity: Some(SingularityKind::NonFiniteCommand),
            }
        }
    }

    /// Short name: `hierarchical`, `geometric` or `passivity`.
    pub fn name(&self) -> &'static str {
        match self {
            Controller::Hierarchical(_) => "hierarchical",
            Controller::Geometric(_) => "geometric",
            Controller::Passivity(_) => "passivity",
        }
    }

    /// True when the controller cancels the estimator's wrench.
    pub fn compensates_estimate(&self) -> bool {
        match self {
            Controller::Hierarchical(c) => c.gains.compensate_estimate,
            Controller::Geometric(c) => c.gains.compensate_estimate,
            Controller::Passivity(c) => c.gains.compensate_estimate,
        }
    }
}
