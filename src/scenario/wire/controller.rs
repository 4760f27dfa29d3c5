//! `controller`: the three controllers' gains as the file spells them, each gain defaulting
//! to its kind's, and their conversion to the core's with a path per gain.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::scenario::paths::{is_false, some_object};
use crate::scenario::problem::Problem;
use crate::scenario::schema::bound;
use crate::scenario::wire::values::{Gain3, Inertia};
use crate::scenario::wire::vehicle::LayoutFile;
use quadsim_core::control::{
    Controller, GeometricController, GeometricGains, HierarchicalController, HierarchicalGains,
    PassivityController, PassivityGains,
};
use quadsim_core::{Mat3, ModelParams, Positive3, Vec3, presets};

// ---- Conversion to the core ---------------------------------------------------------

/// Problems found while converting (gains, clouds); the core's own come after.
#[derive(Debug, Default)]
pub(crate) struct Cx {
    pub(crate) problems: Vec<Problem>,
}

impl Cx {
    /// The core value of a controller parameter named `name`, or `None` with its problems
    /// recorded (at `name`, or `name[i]` per bad axis).
    pub(crate) fn param<W: Param<C>, C>(&mut self, name: &str, wire: &W) -> Option<C> {
        match wire.to_core() {
            Ok(c) => Some(c),
            Err(found) => {
                for (axis, rule) in found {
                    let path = match axis {
                        Some(i) => format!("{name}[{i}]"),
                        None => name.to_string(),
                    };
                    self.problems.push(Problem::new(path, &rule));
                }
                None
            }
        }
    }
}

/// A controller parameter as the file spells it (`W`) and as the core holds it (`C`):
/// the check is the core type's; the axis of each problem, if any, comes back with it.
pub(crate) trait Param<C>: Sized {
    fn to_core(&self) -> Result<C, Vec<(Option<usize>, quadsim_core::Rule)>>;
    fn from_core(c: &C) -> Self;
}

/// A diagonal gain: three numbers > 0.
impl Param<Positive3> for Gain3 {
    fn to_core(&self) -> Result<Positive3, Vec<(Option<usize>, quadsim_core::Rule)>> {
        Positive3::new(Vec3::from(self.0)).map_err(|rules| {
            rules
                .into_iter()
                .enumerate()
                .filter_map(|(i, r)| r.map(|r| (Some(i), r)))
                .collect()
        })
    }
    fn from_core(c: &Positive3) -> Gain3 {
        Gain3([c.x, c.y, c.z])
    }
}

/// A scalar > 0.
impl Param<quadsim_core::Positive> for f64 {
    fn to_core(&self) -> Result<quadsim_core::Positive, Vec<(Option<usize>, quadsim_core::Rule)>> {
        quadsim_core::Positive::new(*self).map_err(|r| vec![(None, r)])
    }
    fn from_core(c: &quadsim_core::Positive) -> f64 {
        c.get()
    }
}

/// A switch.
impl Param<bool> for bool {
    fn to_core(&self) -> Result<bool, Vec<(Option<usize>, quadsim_core::Rule)>> {
        Ok(*self)
    }
    fn from_core(c: &bool) -> bool {
        *c
    }
}

/// The wire struct of a controller's parameters, its conversion to the core's with a path
/// per parameter, and back: one line per parameter (its doc, its serde attributes, its
/// name and its wire type; the core type and its check come from the core's struct). Adding
/// a parameter is its line here, its field in the core's struct, and its use in the law.
macro_rules! gains {
    ($(#[$doc:meta])* $file:ident => $core:ident = $defaults:expr; {
        $($(#[$fdoc:meta])* $field:ident: $wire:ty),* $(,)?
    }) => {
        $(#[$doc])*
        // `default` on the struct: a parameter the file leaves out is the kind's default
        // (`$defaults`), field by field, so `{"type": "geometric"}` is the report's gains.
        #[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
        #[serde(deny_unknown_fields, default)]
        pub struct $file {
            $($(#[$fdoc])* pub $field: $wire,)*
            /// What the controller believes of the vehicle; each value it leaves out is
            /// the plant's (`vehicle`). Default: the plant itself.
            #[serde(
                default,
                skip_serializing_if = "Option::is_none",
                deserialize_with = "some_object"
            )]
            pub model: Option<ModelFile>,
        }

        impl Default for $file {
            fn default() -> $file {
                $file::from_core(&$defaults)
            }
        }

        impl $file {
            /// The core's parameters (every problem in `cx`, at the parameter's name).
            fn to_core(&self, cx: &mut Cx) -> Option<$core> {
                $(let $field = cx.param(stringify!($field), &self.$field);)*
                Some($core { $($field: $field?,)* })
            }

            /// The file form of the core's parameters.
            pub fn from_core(g: &$core) -> $file {
                $file { $($field: Param::from_core(&g.$field),)* model: None }
            }
        }
    };
}

/// `controller`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum ControllerFile {
    /// Report §2 (RPY, feedback-linearised inner loop).
    Hierarchical(HierarchicalFile),
    /// Lee, Leok & McClamroch 2010.
    Geometric(GeometricFile),
    /// Ruggiero, Cacace, Sadeghian & Lippiello 2015 (passivity-based, RPY).
    Passivity(PassivityFile),
}

gains! {
    /// Hierarchical gains (a number means the same on every axis); each one left out is
    /// the report's high gains' (60, 8, 60, 10).
    HierarchicalFile => HierarchicalGains = presets::report_hierarchical_gains(); {
        /// K_p, 1/s².
        kp: Gain3,
        /// K_v, 1/s.
        kv: Gain3,
        /// K_ηp, 1/s².
        k_eta_p: Gain3,
        /// K_ηv, 1/s.
        k_eta_v: Gain3,
        /// Cancel the estimator's wrench (needs `estimator`). Default false.
        #[serde(default, skip_serializing_if = "is_false")]
        compensate_estimate: bool,
    }
}

gains! {
    /// Geometric gains; each one left out is the report's (100, 8, (20, 20, 3.5),
    /// (5, 6.5, 2.5)).
    GeometricFile => GeometricGains = presets::report_geometric_gains(); {
        /// k_x, N/m.
        kp: Gain3,
        /// k_v, N·s/m.
        kv: Gain3,
        /// k_R, N·m/rad.
        kr: Gain3,
        /// k_Ω, N·m·s/rad.
        kw: Gain3,
        /// Cancel the estimator's wrench (needs `estimator`). Default false.
        #[serde(default, skip_serializing_if = "is_false")]
        compensate_estimate: bool,
    }
}

gains! {
    /// Passivity-based gains; each one left out is the course template's (60, 8, ν 10,
    /// D_o 10, K_o 300).
    PassivityFile => PassivityGains = PassivityGains::course(); {
        /// K_p, 1/s² (outer loop).
        kp: Gain3,
        /// K_v, 1/s (outer loop).
        kv: Gain3,
        /// ν, 1/s: the reference velocity's gain.
        nu: Gain3,
        /// D_o, N·m·s/rad.
        d_o: Gain3,
        /// K_o, N·m/rad.
        k_o: Gain3,
        /// Cancel the estimator's wrench (needs `estimator`). Default false.
        #[serde(default, skip_serializing_if = "is_false")]
        compensate_estimate: bool,
    }
}

/// The documented default controller: hierarchical with the report's high gains.
pub fn default_controller() -> ControllerFile {
    ControllerFile::Hierarchical(HierarchicalFile::default())
}

impl ControllerFile {
    /// `hierarchical`, `geometric` or `passivity`.
    pub fn kind(&self) -> &'static str {
        match self {
            ControllerFile::Hierarchical(_) => "hierarchical",
            ControllerFile::Geometric(_) => "geometric",
            ControllerFile::Passivity(_) => "passivity",
        }
    }

    /// The documented default gains of a controller kind, by name (each kind's
    /// `Default`, which is also what a file's section takes for each gain it leaves out).
    pub fn default_for(kind: &str) -> Option<ControllerFile> {
        match kind {
            "hierarchical" => Some(ControllerFile::Hierarchical(HierarchicalFile::default())),
            "geometric" => Some(ControllerFile::Geometric(GeometricFile::default())),
            "passivity" => Some(ControllerFile::Passivity(PassivityFile::default())),
            _ => None,
        }
    }

    /// True when the controller cancels the estimator's wrench.
    pub fn compensates_estimate(&self) -> bool {
        *self.shared().0
    }

    /// The controller's model of the vehicle, when it believes anything but the plant.
    pub fn model(&self) -> Option<&ModelFile> {
        self.shared().1.as_ref()
    }

    /// This controller with another kind's settings that every kind has: the
    /// compensation switch and the model (a comparison's controllers share both).
    pub fn sharing(mut self, other: &ControllerFile) -> ControllerFile {
        let (compensate, model) = other.shared();
        let (c, m) = self.shared_mut();
        *c = *compensate;
        m.clone_from(model);
        self
    }

    /// The settings every kind has: the compensation switch and the model.
    fn shared(&self) -> (&bool, &Option<ModelFile>) {
        match self {
            ControllerFile::Hierarchical(g) => (&g.compensate_estimate, &g.model),
            ControllerFile::Geometric(g) => (&g.compensate_estimate, &g.model),
            ControllerFile::Passivity(g) => (&g.compensate_estimate, &g.model),
        }
    }

    fn shared_mut(&mut self) -> (&mut bool, &mut Option<ModelFile>) {
        match self {
            ControllerFile::Hierarchical(g) => (&mut g.compensate_estimate, &mut g.model),
            ControllerFile::Geometric(g) => (&mut g.compensate_estimate, &mut g.model),
            ControllerFile::Passivity(g) => (&mut g.compensate_estimate, &mut g.model),
        }
    }

    /// The core controller, or every problem with its path inside the section
    /// (`kp[1]`).
    pub fn to_core(&self) -> Result<Controller, Vec<Problem>> {
        let mut cx = Cx::default();
        let controller = match self {
            ControllerFile::Hierarchical(h) => h
                .to_core(&mut cx)
                .map(|g| Controller::Hierarchical(HierarchicalController::new(g))),
            ControllerFile::Geometric(g) => g
                .to_core(&mut cx)
                .map(|g| Controller::Geometric(GeometricController::new(g))),
            ControllerFile::Passivity(p) => p
                .to_core(&mut cx)
                .map(|g| Controller::Passivity(PassivityController::new(g))),
        };
        match controller {
            Some(c) if cx.problems.is_empty() => Ok(c),
            _ => Err(cx.problems),
        }
    }
}

tagged!(ControllerFile by "type" {
    Hierarchical(HierarchicalFile) = "hierarchical",
    Geometric(GeometricFile) = "geometric",
    Passivity(PassivityFile) = "passivity",
});

/// `controller.model`: what the controller believes of the vehicle (its mass, inertia and
/// gravity; with rotors, the coefficients its allocation uses). Each field left out is the
/// plant's value from `vehicle`, so a file without a model flies as before: the controller
/// knows the plant exactly.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// m̂, kg. Default: `vehicle.mass_kg`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::mass)]
    pub mass_kg: Option<f64>,
    /// Ĵ, kg·m²: [Ixx, Iyy, Izz] or a symmetric 3×3 matrix. Default: `vehicle.inertia_kg_m2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inertia_kg_m2: Option<Inertia>,
    /// ĝ, m/s². Default: `vehicle.gravity_m_s2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::gravity)]
    pub gravity_m_s2: Option<f64>,
    /// k̂_f, N/(rad/s)²: the allocation's thrust coefficient (needs `vehicle.rotors`).
    /// Default: the rotors' own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub thrust_coefficient_n_s2: Option<f64>,
    /// k̂_m, N·m/(rad/s)²: the allocation's drag-moment coefficient (needs
    /// `vehicle.rotors`). Default: the rotors' own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub moment_coefficient_nm_s2: Option<f64>,
    /// The rotor layout the allocation believes (as `vehicle.rotors.layout`: `x` or
    /// `plus` with an arm length, or `custom` rotors), one rotor per rotor of the vehicle
    /// in its order (needs `vehicle.rotors`). Default: the rotors' own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layout: Option<LayoutFile>,
}

impl ModelFile {
    /// The core's model (its checks are the core's).
    pub(crate) fn to_core(&self) -> ModelParams {
        ModelParams {
            mass_kg: self.mass_kg,
            inertia_kg_m2: self.inertia_kg_m2.map(|i| Mat3::from_fn(|r, c| i.0[r][c])),
            gravity_m_s2: self.gravity_m_s2,
            thrust_coefficient_n_s2: self.thrust_coefficient_n_s2,
            moment_coefficient_nm_s2: self.moment_coefficient_nm_s2,
            rotors: self.layout.as_ref().map(LayoutFile::rotors),
        }
    }
}
