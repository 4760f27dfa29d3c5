//! Vehicle parameters: rigid-body mass properties, gravity, actuator limits and drag.
//! Frames: world NED (z down), body FRD; thrust acts along −b3 (up for a level vehicle),
//! torques are about the body axes. External wrenches and the wind are the scenario's
//! [`crate::disturbance::Disturbances`].

use crate::disturbance::Drag;
use crate::math::{Mat3, Vec3};
use crate::rotor::Rotor;

/// Mass properties and limits of one quadrotor. [`crate::Scenario::new`] checks every
/// field ([`Vehicle::problems`]) and computes `inertia_inv_kg_m2`, so inside a scenario
/// every field is finite and physically meaningful.
#[derive(Clone, Debug, PartialEq)]
pub struct Vehicle {
    /// Mass, kg (> 0).
    pub mass_kg: f64,
    /// Inertia about the centre of mass in body axes, kg·m² (symmetric positive definite).
    pub inertia_kg_m2: Mat3,
    /// Inverse of `inertia_kg_m2`, precomputed so the step never inverts a matrix (set by
    /// [`crate::Scenario::new`] from `inertia_kg_m2`, whatever it was given).
    pub inertia_inv_kg_m2: Mat3,
    /// Gravitational acceleration, m/s², acting along +z (down) in NED.
    pub gravity_m_s2: f64,
    /// Actuator limits; `None` fields are unlimited.
    pub limits: ActuatorLimits,
    /// Aerodynamic drag (zero: none, as in the report).
    pub drag: Drag,
    /// Radius of the sphere that must stay clear of obstacles, m (0 = a point).
    pub collision_radius_m: f64,
}

/// Saturation bounds applied to every command before it reaches the plant.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ActuatorLimits {
    /// Lowest thrust the rotors can produce, N.
    pub thrust_min_n: Option<f64>,
    /// Highest thrust, N.
    pub thrust_max_n: Option<f64>,
    /// Largest |torque| per body axis, N·m.
    pub torque_max_nm: Option<Vec3>,
}

impl Vehicle {
    /// The course model of the report (Prof. Ruggiero's Simulink template): m = 1.2 kg,
    /// I = diag(1.2416, 1.2416, 2.4832) kg·m², g = 9.81 m/s², no limits, no drag.
    pub fn report_course_model() -> Vehicle {
        let inertia = Mat3::from_diagonal(&Vec3::new(1.2416, 1.2416, 2.4832));
        Vehicle {
            mass_kg: 1.2,
            inertia_kg_m2: inertia,
            inertia_inv_kg_m2: inertia.try_inverse().unwrap_or_else(Mat3::identity),
            gravity_m_s2: 9.81,
            limits: ActuatorLimits::default(),
            drag: Drag::default(),
            collision_radius_m: 0.0,
        }
    }

    /// Hover thrust m·g, N.
    pub fn hover_thrust_n(&self) -> f64 {
        self.mass_kg * self.gravity_m_s2
    }
}

/// Which limits were active during one step, for the saturation metrics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SaturationFlags {
    /// Thrust clipped at its minimum.
    pub thrust_min: bool,
    /// Thrust clipped at its maximum.
    pub thrust_max: bool,
    /// Torque clipped, per body axis.
    pub torque: [bool; 3],
}

impl SaturationFlags {
    /// True if any limit was active.
    pub fn any(&self) -> bool {
        self.thrust_min || self.thrust_max || self.torque.iter().any(|&b| b)
    }
}

impl ActuatorLimits {
    /// Clips a command to the limits and says which were active.
    pub fn saturate(&self, thrust_n: f64, torque_nm: Vec3) -> (f64, Vec3, SaturationFlags) {
        let mut flags = SaturationFlags::default();
        let mut thrust = thrust_n;
        if let Some(lo) = self.thrust_min_n
            && thrust < lo
        {
            thrust = lo;
            flags.thrust_min = true;
        }
        if let Some(hi) = self.thrust_max_n
            && thrust > hi
        {
            thrust = hi;
            flags.thrust_max = true;
        }
        let mut torque = torque_nm;
        if let Some(max) = self.torque_max_nm {
            for i in 0..3 {
                if torque[i].abs() > max[i] {
                    torque[i] = torque[i].clamp(-max[i], max[i]);
                    flags.torque[i] = true;
                }
            }
        }
        (thrust, torque, flags)
    }
}

/// What the controller believes of the vehicle where it differs from the plant: each
/// `None` is the plant's value. The plant (`Parts::vehicle`) is the truth the rigid body
/// integrates; the model is what every controller, the rotors' allocation and the wrench
/// estimator compute with (as RotorPy hands its controller its own `quad_params`, and
/// PX4's parameters stand beside the simulated airframe). The default is the plant itself.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ModelParams {
    /// m̂, kg.
    pub mass_kg: Option<f64>,
    /// Ĵ, kg·m² (symmetric positive definite).
    pub inertia_kg_m2: Option<Mat3>,
    /// ĝ, m/s².
    pub gravity_m_s2: Option<f64>,
    /// k̂_f, N/(rad/s)²: the allocation's thrust coefficient (needs rotors).
    pub thrust_coefficient_n_s2: Option<f64>,
    /// k̂_m, N·m/(rad/s)²: the allocation's drag-moment coefficient (needs rotors).
    pub moment_coefficient_nm_s2: Option<f64>,
    /// The allocation's rotor layout: hub positions (body FRD, m) and spins, one per
    /// rotor of the plant and in its order (needs rotors). An arm believed longer than
    /// it is makes the allocation ask too little differential thrust for a torque.
    pub rotors: Option<Vec<Rotor>>,
}

impl ModelParams {
    /// True when the model is the plant's own (nothing believed otherwise).
    pub fn is_plant(&self) -> bool {
        *self == ModelParams::default()
    }

    /// True when the allocation believes other rotor coefficients or another layout
    /// than the plant's.
    pub fn has_rotor_terms(&self) -> bool {
        self.thrust_coefficient_n_s2.is_some()
            || self.moment_coefficient_nm_s2.is_some()
            || self.rotors.is_some()
    }
}

impl Vehicle {
    /// The vehicle as `model` believes it: this one, with the model's values laid over
    /// (the inverse inertia follows the believed inertia).
    pub fn believed(&self, model: &ModelParams) -> Vehicle {
        let mut v = self.clone();
        if let Some(m) = model.mass_kg {
            v.mass_kg = m;
        }
        if let Some(g) = model.gravity_m_s2 {
            v.gravity_m_s2 = g;
        }
        if let Some(j) = model.inertia_kg_m2 {
            v.inertia_kg_m2 = j;
            v.inertia_inv_kg_m2 = j.try_inverse().unwrap_or_else(Mat3::identity);
        }
        v
    }
}
