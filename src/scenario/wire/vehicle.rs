//! `vehicle`: mass, inertia, limits, drag, rotors and motors, and the presets a file's
//! fields are laid over.

use schemars::JsonSchema;
use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serialize};
use serde_json::Value;

use crate::scenario::paths::{body, object};
use crate::scenario::schema::bound;
use crate::scenario::wire::v3;
use crate::scenario::wire::values::{Gain3, Inertia};
use quadsim_core::ground_effect::{CeilingEffect, GroundEffect};
use quadsim_core::rotor::{Layout, MotorLag, Rotor, RotorParams, RotorSet, Spin};
use quadsim_core::{Airframe, AirframeParams, Vec3, Vehicle};

/// `vehicle.drag`: f = −R (diag(d) v_b + ‖v_b‖ diag(c) v_b), v_b = Rᵀ (v − w).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct DragFile {
    /// Linear (rotor) drag d per body axis, N·s/m. Default zero.
    #[serde(default)]
    #[schemars(transform = bound::non_negative_items)]
    pub linear_n_s_m: [f64; 3],
    /// Quadratic (parasitic) drag c per body axis, N·s²/m². Default zero.
    #[serde(default)]
    #[schemars(transform = bound::non_negative_items)]
    pub quadratic_n_s2_m2: [f64; 3],
}

impl DragFile {
    pub(crate) fn is_zero(&self) -> bool {
        *self == DragFile::default()
    }
}

/// `vehicle`: a field given replaces the preset's (a whole section, such as `rotors` or
/// `limits`, replaces the preset's section; `"rotors": null` removes the preset's rotors).
/// Without a preset the defaults are the report's course model's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct VehicleFile {
    /// A published vehicle to start from (`GET /v1/vehicles` lists each with its values).
    /// Default none: the report's course model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preset: Option<PresetFile>,
    /// kg. Default 1.2.
    #[serde(default = "default_mass")]
    #[schemars(transform = bound::mass)]
    pub mass_kg: f64,
    /// kg·m². Default [1.2416, 1.2416, 2.4832].
    #[serde(default = "default_inertia")]
    pub inertia_kg_m2: Inertia,
    /// m/s². Default 9.81.
    #[serde(default = "default_gravity")]
    #[schemars(transform = bound::gravity)]
    pub gravity_m_s2: f64,
    /// Actuator limits. Default none.
    #[serde(default, deserialize_with = "object")]
    pub limits: LimitsFile,
    /// Constant external force, world frame, N. Default zero. The same as a `constant`
    /// entry of `disturbances` (kept so that older files read and hash as before).
    #[serde(default)]
    pub external_force_n: [f64; 3],
    /// Constant external torque, body frame, N·m. Default zero. The same as a `constant`
    /// entry of `disturbances` with `"frame": "body"`.
    #[serde(default)]
    pub external_torque_nm: [f64; 3],
    /// Radius kept clear of obstacles, m. Default 0 (a point, as in the report).
    #[serde(default)]
    #[schemars(transform = bound::non_negative)]
    pub collision_radius_m: f64,
    /// Aerodynamic drag, through which the wind acts. Default none.
    #[serde(
        default,
        skip_serializing_if = "DragFile::is_zero",
        deserialize_with = "object"
    )]
    pub drag: DragFile,
    /// Rotors and motors between the controller and the rigid body. Default none: the
    /// report's ideal thrust and torque.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotors: Option<RotorsFile>,
}

/// `vehicle.rotors`: f_i = k_f ω_i² along −z_b and k_m ω_i² against the spin; the
/// controller's thrust and torque become rotor speeds through the mixer's inverse, giving
/// up yaw, then thrust, then roll and pitch at the speed limits.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RotorsFile {
    /// Where the rotors are and how they spin (required).
    pub layout: LayoutFile,
    /// k_f, N/(rad/s)² (required).
    #[schemars(transform = bound::positive)]
    pub thrust_coefficient_n_s2: f64,
    /// k_m, N·m/(rad/s)² (required).
    #[schemars(transform = bound::positive)]
    pub moment_coefficient_nm_s2: f64,
    /// ω_min, rad/s. Default 0.
    #[serde(default)]
    #[schemars(transform = bound::non_negative)]
    pub speed_min_rad_s: f64,
    /// ω_max, rad/s (required).
    #[schemars(transform = bound::positive)]
    pub speed_max_rad_s: f64,
    /// First-order motor lag. Default none: speeds follow their commands at once.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub motor: Option<MotorFile>,
    /// More thrust near the ground (the plane z = 0), rotor by rotor. Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground_effect: Option<GroundEffectFile>,
    /// More thrust under a ceiling, rotor by rotor (course project F4's model; see
    /// `quadsim_core::ground_effect`). Default none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ceiling_effect: Option<CeilingEffectFile>,
    /// Rotor drag (k_d, k_d, k_z) per body axis, N/((rad/s)·(m/s)): each rotor feels
    /// −ω_i diag(k) v_i, v_i the air's velocity at its hub (RotorPy's rotor drag and
    /// induced inflow). Default zero.
    #[serde(default, skip_serializing_if = "is_zero3")]
    #[schemars(transform = bound::non_negative_items)]
    pub drag_n_s2_rad_m: [f64; 3],
}

pub(crate) fn is_zero3(v: &[f64; 3]) -> bool {
    v.iter().all(|x| x.to_bits() == 0)
}

/// `vehicle.rotors.ceiling_effect`: T_ICE/T_OCE = ½ + ½ √(1 + 1/(8 (h/R)²)) at each hub's
/// distance h below the ceiling, used between 0.5 R (held there) and 2 R (1 beyond).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CeilingEffectFile {
    /// R, the rotor radius, m (required).
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
    /// The ceiling plane's z, NED, m (required; above the vehicle, so smaller than its z).
    #[schemars(transform = bound::coordinate)]
    pub ceiling_z_m: f64,
}

/// `vehicle.rotors.ground_effect`: T_IGE/T_OGE at each hub's height z, used between
/// 0.5 R (held there below) and 2 R (1 above), at most 2.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum GroundEffectFile {
    /// Cheeseman & Bennett 1955: 1 / (1 − (R/4z)²).
    SingleRotor(SingleRotorFile),
    /// Sanchez-Cuevas et al. 2017: the images of the neighbours and of the opposite rotor
    /// add to the own one's.
    Multirotor(MultirotorFile),
}

/// `{"type": "single_rotor"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SingleRotorFile {
    /// R, the rotor radius, m (required).
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
}

/// `{"type": "multirotor"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MultirotorFile {
    /// R, the rotor radius, m (required).
    #[schemars(transform = bound::positive)]
    pub radius_m: f64,
    /// d, the distance between neighbouring rotors, m. Default the smallest distance
    /// between two hubs of the layout.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub spacing_m: Option<f64>,
}

/// `vehicle.rotors.layout`.
#[derive(Clone, Debug, PartialEq, Serialize, JsonSchema)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum LayoutFile {
    /// Four arms at ±45° and ±135° (PX4 order: front-right CCW, back-left CCW,
    /// front-left CW, back-right CW).
    X(ArmFile),
    /// Four arms along the body axes (right CCW, left CCW, front CW, back CW).
    Plus(ArmFile),
    /// 4 to 8 rotors where you put them.
    Custom(CustomLayoutFile),
}

/// `{"type": "x"}` or `{"type": "plus"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ArmFile {
    /// Centre to hub, m (required).
    #[schemars(transform = bound::positive)]
    pub arm_length_m: f64,
}

/// `{"type": "custom"}`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CustomLayoutFile {
    /// The rotors (required).
    pub rotors: Vec<RotorFile>,
}

/// One rotor of a custom layout.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RotorFile {
    /// Hub position, body frame FRD, m (required).
    #[schemars(transform = bound::coordinates)]
    pub position_m: [f64; 3],
    /// Spin seen from above (required).
    pub spin: SpinFile,
}

/// A rotor's spin seen from above.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SpinFile {
    /// Clockwise: negative yaw torque.
    Cw,
    /// Counter-clockwise: positive yaw torque.
    Ccw,
}

/// `vehicle.rotors.motor`: ω̇ = (ω_c − ω)/τ, τ the rise constant while the speed climbs,
/// the fall one while it drops.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MotorFile {
    /// s (required; 0 is no lag).
    #[schemars(transform = bound::non_negative)]
    pub rise_s: f64,
    /// s (required).
    #[schemars(transform = bound::non_negative)]
    pub fall_s: f64,
}

impl LayoutFile {
    /// The core's rotors, in the layout's order (its checks are the core's).
    pub(crate) fn rotors(&self) -> Vec<Rotor> {
        match self {
            LayoutFile::X(a) => Layout::X.rotors(a.arm_length_m).to_vec(),
            LayoutFile::Plus(a) => Layout::Plus.rotors(a.arm_length_m).to_vec(),
            LayoutFile::Custom(c) => c
                .rotors
                .iter()
                .map(|r| Rotor {
                    position_m: v3(&r.position_m),
                    spin: match r.spin {
                        SpinFile::Cw => Spin::Clockwise,
                        SpinFile::Ccw => Spin::CounterClockwise,
                    },
                })
                .collect(),
        }
    }
}

impl RotorsFile {
    pub(crate) fn to_core(&self) -> RotorSet {
        let rotors = self.layout.rotors();
        RotorSet {
            params: RotorParams {
                rotors: rotors.clone(),
                thrust_coefficient_n_s2: self.thrust_coefficient_n_s2,
                moment_coefficient_nm_s2: self.moment_coefficient_nm_s2,
                speed_min_rad_s: self.speed_min_rad_s,
                speed_max_rad_s: self.speed_max_rad_s,
            },
            motor: self.motor.as_ref().map(|m| MotorLag {
                rise_s: m.rise_s,
                fall_s: m.fall_s,
            }),
            drag_n_s2_rad_m: v3(&self.drag_n_s2_rad_m),
            ceiling_effect: self.ceiling_effect.as_ref().map(|c| CeilingEffect {
                radius_m: c.radius_m,
                ceiling_z_m: c.ceiling_z_m,
            }),
            ground_effect: self.ground_effect.as_ref().map(|g| match g {
                GroundEffectFile::SingleRotor(s) => GroundEffect::SingleRotor {
                    radius_m: s.radius_m,
                },
                GroundEffectFile::Multirotor(m) => GroundEffect::Multirotor {
                    radius_m: m.radius_m,
                    spacing_m: m.spacing_m.unwrap_or_else(|| nearest_hubs_m(&rotors)),
                },
            }),
        }
    }
}

/// `vehicle.preset`: the core's [`Airframe`]s by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum PresetFile {
    /// The report's 1.2 kg course model, ideal thrust and torque.
    Report,
    /// Bitcraze Crazyflie 2.x (RotorPy's parameters).
    Crazyflie2,
    /// AscTec Hummingbird (RotorPy's parameters).
    Hummingbird,
    /// AscTec Firefly hexarotor (RotorS's parameters).
    Firefly,
}

impl PresetFile {
    /// Every preset, in the core's order.
    pub const ALL: [PresetFile; 4] = [
        PresetFile::Report,
        PresetFile::Crazyflie2,
        PresetFile::Hummingbird,
        PresetFile::Firefly,
    ];

    /// The core's airframe.
    pub fn airframe(self) -> Airframe {
        match self {
            PresetFile::Report => Airframe::Report,
            PresetFile::Crazyflie2 => Airframe::Crazyflie2,
            PresetFile::Hummingbird => Airframe::Hummingbird,
            PresetFile::Firefly => Airframe::Firefly,
        }
    }

    /// Its name in a file (`crazyflie2`).
    pub fn name(self) -> &'static str {
        match self {
            PresetFile::Report => "report",
            PresetFile::Crazyflie2 => "crazyflie2",
            PresetFile::Hummingbird => "hummingbird",
            PresetFile::Firefly => "firefly",
        }
    }
}

impl VehicleFile {
    /// A preset's every value as file fields (the `preset` field itself left out): what
    /// `GET /v1/vehicles` shows and what a file's own fields are laid over.
    pub fn of_preset(preset: PresetFile) -> VehicleFile {
        let AirframeParams { vehicle: v, rotors } = preset.airframe().params();
        let i = v.inertia_kg_m2;
        let arr = |x: Vec3| [x.x, x.y, x.z];
        VehicleFile {
            preset: None,
            mass_kg: v.mass_kg,
            inertia_kg_m2: Inertia(std::array::from_fn(|r| std::array::from_fn(|c| i[(r, c)]))),
            gravity_m_s2: v.gravity_m_s2,
            limits: LimitsFile {
                thrust_min_n: v.limits.thrust_min_n,
                thrust_max_n: v.limits.thrust_max_n,
                torque_max_nm: v.limits.torque_max_nm.map(|t| Gain3(arr(t))),
            },
            external_force_n: [0.0; 3],
            external_torque_nm: [0.0; 3],
            collision_radius_m: v.collision_radius_m,
            drag: DragFile {
                linear_n_s_m: arr(v.drag.linear_n_s_m),
                quadratic_n_s2_m2: arr(v.drag.quadratic_n_s2_m2),
            },
            rotors: rotors.map(|r| RotorsFile {
                layout: LayoutFile::Custom(CustomLayoutFile {
                    rotors: r
                        .params
                        .rotors
                        .iter()
                        .map(|rotor| RotorFile {
                            position_m: arr(rotor.position_m),
                            spin: match rotor.spin {
                                Spin::Clockwise => SpinFile::Cw,
                                Spin::CounterClockwise => SpinFile::Ccw,
                            },
                        })
                        .collect(),
                }),
                thrust_coefficient_n_s2: r.params.thrust_coefficient_n_s2,
                moment_coefficient_nm_s2: r.params.moment_coefficient_nm_s2,
                speed_min_rad_s: r.params.speed_min_rad_s,
                speed_max_rad_s: r.params.speed_max_rad_s,
                motor: r.motor.map(|m| MotorFile {
                    rise_s: m.rise_s,
                    fall_s: m.fall_s,
                }),
                ceiling_effect: r.ceiling_effect.map(|c| CeilingEffectFile {
                    radius_m: c.radius_m,
                    ceiling_z_m: c.ceiling_z_m,
                }),
                drag_n_s2_rad_m: [
                    r.drag_n_s2_rad_m.x,
                    r.drag_n_s2_rad_m.y,
                    r.drag_n_s2_rad_m.z,
                ],
                ground_effect: r.ground_effect.map(|g| match g {
                    GroundEffect::SingleRotor { radius_m } => {
                        GroundEffectFile::SingleRotor(SingleRotorFile { radius_m })
                    }
                    GroundEffect::Multirotor {
                        radius_m,
                        spacing_m,
                    } => GroundEffectFile::Multirotor(MultirotorFile {
                        radius_m,
                        spacing_m: Some(spacing_m),
                    }),
                }),
            }),
        }
    }
}

/// `vehicle` read over its preset: the preset's fields, each replaced by the file's own
/// where it gives one, then read as any `vehicle` (so a problem has its usual path). A
/// file without a preset is read as it is, as before presets existed.
pub(crate) fn vehicle_with_preset<'de, D: Deserializer<'de>>(
    d: D,
) -> Result<VehicleFile, D::Error> {
    #[derive(Deserialize)]
    struct Probe {
        preset: Option<PresetFile>,
    }
    let given: serde_json::Map<String, Value> = object(d)?;
    let preset = match given.get("preset") {
        None => None,
        Some(p) => {
            let probe = serde_json::Map::from_iter([("preset".to_string(), p.clone())]);
            body::<Probe, D::Error>(Value::Object(probe))?.preset
        }
    };
    let merged = match preset {
        None => given,
        Some(p) => {
            let Ok(Value::Object(mut base)) = serde_json::to_value(VehicleFile::of_preset(p))
            else {
                return Err(D::Error::custom("a preset could not be laid out"));
            };
            base.extend(given);
            base
        }
    };
    body(Value::Object(merged))
}

/// The smallest distance between two hubs, m (a layout has at least two rotors by the time
/// it is used; infinity otherwise, which the core refuses as a spacing).
pub(crate) fn nearest_hubs_m(rotors: &[Rotor]) -> f64 {
    let mut nearest = f64::INFINITY;
    for (i, a) in rotors.iter().enumerate() {
        for b in &rotors[i + 1..] {
            nearest = nearest.min((a.position_m - b.position_m).norm());
        }
    }
    nearest
}

// The vehicle's defaults are the report's course model, defined once in the core.
pub(crate) fn default_mass() -> f64 {
    Vehicle::report_course_model().mass_kg
}
pub(crate) fn default_inertia() -> Inertia {
    let i = Vehicle::report_course_model().inertia_kg_m2;
    Inertia(std::array::from_fn(|r| std::array::from_fn(|c| i[(r, c)])))
}
pub(crate) fn default_gravity() -> f64 {
    Vehicle::report_course_model().gravity_m_s2
}

impl Default for VehicleFile {
    /// The report's course model (the `report` preset, unnamed).
    fn default() -> VehicleFile {
        VehicleFile::of_preset(PresetFile::Report)
    }
}

/// `vehicle.limits`; an absent field is unlimited.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct LimitsFile {
    /// N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::non_negative)]
    pub thrust_min_n: Option<f64>,
    /// N.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(transform = bound::positive)]
    pub thrust_max_n: Option<f64>,
    /// Per body axis, N·m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub torque_max_nm: Option<Gain3>,
}

tagged!(LayoutFile by "type" {
    X(ArmFile) = "x",
    Plus(ArmFile) = "plus",
    Custom(CustomLayoutFile) = "custom",
});
tagged!(GroundEffectFile by "type" {
    SingleRotor(SingleRotorFile) = "single_rotor",
    Multirotor(MultirotorFile) = "multirotor",
});
