//! Published vehicles as ready-made parameter sets (issue 15): the report's course model
//! and three research airframes with the rotors, coefficients and motor constants their
//! simulators publish. The file format offers them as `vehicle.preset`, each field
//! overridable; every value's source is cited where it is set.
//!
//! Frames: quadsim's body frame is FRD (x forward, y right, z down). RotorPy and RotorS
//! publish rotor positions in FLU (z up), so each position below is (x, −y, −z) of the
//! published one; a rotor's spin "seen from above" is the same in both. RotorPy's
//! `rotor_directions` give the sign of the rotor's yaw torque about z-up: +1 is a
//! clockwise-spinning rotor ([`Spin::Clockwise`]); RotorS's `direction` names the spin
//! itself.

use crate::disturbance::Drag;
use crate::math::{Mat3, Vec3};
use crate::rotor::{Layout, MotorLag, Rotor, RotorParams, RotorSet, Spin};
use crate::vehicle::{ActuatorLimits, Vehicle};

/// A vehicle one can start from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Airframe {
    /// The report's course model: ideal thrust and torque, no rotors (the default).
    Report,
    /// Bitcraze Crazyflie 2.x as RotorPy 3.0 models it.
    Crazyflie2,
    /// AscTec Hummingbird as RotorPy 3.0 models it.
    Hummingbird,
    /// AscTec Firefly (a hexarotor) as RotorS models it.
    Firefly,
}

/// What an airframe sets: the rigid body and, for a real vehicle, its rotors.
#[derive(Clone, Debug, PartialEq)]
pub struct AirframeParams {
    /// Mass properties, gravity, limits and drag.
    pub vehicle: Vehicle,
    /// Rotors and motors; `None` is the report's ideal wrench.
    pub rotors: Option<RotorSet>,
}

impl Airframe {
    /// Every airframe, the default first.
    pub const ALL: [Airframe; 4] = [
        Airframe::Report,
        Airframe::Crazyflie2,
        Airframe::Hummingbird,
        Airframe::Firefly,
    ];

    /// One line on what it is.
    pub fn description(self) -> &'static str {
        match self {
            Airframe::Report => {
                "The report's 1.2 kg course model with the ideal thrust and torque (no rotors)"
            }
            Airframe::Crazyflie2 => {
                "Bitcraze Crazyflie 2.x, 30 g, X layout, 43 mm arms, slow motors (72 ms)"
            }
            Airframe::Hummingbird => {
                "AscTec Hummingbird, 0.5 kg, X layout, 0.17 m arms, 5 ms motors, parasitic drag"
            }
            Airframe::Firefly => {
                "AscTec Firefly, 1.53 kg hexarotor, 0.215 m arms, 12.5/25 ms motors"
            }
        }
    }

    /// Where its values come from.
    pub fn source(self) -> &'static str {
        match self {
            Airframe::Report => {
                "The report (reference/report.md), Prof. Ruggiero's Simulink template"
            }
            Airframe::Crazyflie2 => {
                "RotorPy 3.0, rotorpy/vehicles/crazyflie_params.py (Folk et al. 2023, RotorPy)"
            }
            Airframe::Hummingbird => {
                "RotorPy 3.0, rotorpy/vehicles/hummingbird_params.py (Folk et al. 2023, RotorPy)"
            }
            Airframe::Firefly => {
                "RotorS, rotors_description/urdf/firefly.xacro (Furrer et al. 2016, RotorS)"
            }
        }
    }

    /// Its parameters.
    pub fn params(self) -> AirframeParams {
        match self {
            Airframe::Report => AirframeParams {
                vehicle: Vehicle::report_course_model(),
                rotors: None,
            },
            // crazyflie_params.py: mass 0.03 kg; Ixx = Iyy = 1.43e-5, Izz = 2.89e-5 kg·m²;
            // d = 0.043 m at ±45° (an X: r1 front-left, r2 front-right, r3 back-right,
            // r4 back-left, directions [1, −1, 1, −1], the PX4 X after renumbering);
            // k_eta 2.3e-8 N/(rad/s)², k_m 7.8e-10 N·m/(rad/s)²; tau_m 0.072 s (one
            // constant, rise and fall); 0 … 2500 rad/s; no parasitic drag (c_D = 0); rotor
            // drag k_d 10.2506e-7 and induced inflow k_z 7.553e-7 N/((rad/s)·(m/s)).
            Airframe::Crazyflie2 => AirframeParams {
                vehicle: body(0.03, Vec3::new(1.43e-5, 1.43e-5, 2.89e-5), Drag::default()),
                rotors: Some(RotorSet {
                    params: RotorParams {
                        rotors: Layout::X.rotors(0.043).to_vec(),
                        thrust_coefficient_n_s2: 2.3e-8,
                        moment_coefficient_nm_s2: 7.8e-10,
                        speed_min_rad_s: 0.0,
                        speed_max_rad_s: 2500.0,
                    },
                    motor: Some(MotorLag {
                        rise_s: 0.072,
                        fall_s: 0.072,
                    }),
                    ground_effect: None,
                    ceiling_effect: None,
                    drag_n_s2_rad_m: Vec3::new(10.2506e-7, 10.2506e-7, 7.553e-7),
                }),
            },
            // hummingbird_params.py: mass 0.5 kg; Ixx 3.65e-3, Iyy 3.68e-3, Izz 7.03e-3
            // kg·m²; d = 0.17 m, the same X as the Crazyflie's; k_eta 5.57e-6, k_m 1.36e-7;
            // tau_m 0.005 s; 0 … 1500 rad/s; parasitic drag c_D = (0.5e-2, 0.5e-2, 1e-2)
            // N/(m/s)², RotorPy's D = −‖v_b‖ diag(c_D) v_b, which is quadsim's quadratic
            // drag; rotor drag k_d 1.19e-4 and inflow k_z 2.32e-4. Its translational lift
            // (k_h 3.39e-3) is not modelled.
            Airframe::Hummingbird => AirframeParams {
                vehicle: body(
                    0.5,
                    Vec3::new(3.65e-3, 3.68e-3, 7.03e-3),
                    Drag {
                        linear_n_s_m: Vec3::zeros(),
                        quadratic_n_s2_m2: Vec3::new(0.5e-2, 0.5e-2, 1e-2),
                    },
                ),
                rotors: Some(RotorSet {
                    params: RotorParams {
                        rotors: Layout::X.rotors(0.17).to_vec(),
                        thrust_coefficient_n_s2: 5.57e-6,
                        moment_coefficient_nm_s2: 1.36e-7,
                        speed_min_rad_s: 0.0,
                        speed_max_rad_s: 1500.0,
                    },
                    motor: Some(MotorLag {
                        rise_s: 0.005,
                        fall_s: 0.005,
                    }),
                    ground_effect: None,
                    ceiling_effect: None,
                    drag_n_s2_rad_m: Vec3::new(1.19e-4, 1.19e-4, 2.32e-4),
                }),
            },
            // firefly.xacro: base link 1.5 kg plus six 0.005 kg rotors; body inertia
            // (0.0347563, 0.0458929, 0.0977) kg·m²; arm 0.215 m; rotors 0…5 at 30°, 90°,
            // 150°, −150°, −90°, −30° from forward (FLU, counter-clockwise from above),
            // 0.037 m above the centre, spinning ccw, cw, ccw, cw, ccw, cw; motor_constant
            // 8.54858e-6 N/(rad/s)², moment_constant 0.016 m (k_m = 0.016 k_f);
            // time_constant_up 0.0125 s, time_constant_down 0.025 s; max_rot_velocity
            // 838 rad/s; rotor_drag_coefficient 8.06428e-5 (RotorS's air drag acts across
            // the rotor axis only: k_z = 0; its rolling moment is not modelled).
            Airframe::Firefly => AirframeParams {
                vehicle: body(
                    1.5 + 6.0 * 0.005,
                    Vec3::new(0.0347563, 0.0458929, 0.0977),
                    Drag::default(),
                ),
                rotors: Some(RotorSet {
                    params: RotorParams {
                        rotors: firefly_rotors(),
                        thrust_coefficient_n_s2: 8.54858e-6,
                        moment_coefficient_nm_s2: 0.016 * 8.54858e-6,
                        speed_min_rad_s: 0.0,
                        speed_max_rad_s: 838.0,
                    },
                    motor: Some(MotorLag {
                        rise_s: 0.0125,
                        fall_s: 0.025,
                    }),
                    ground_effect: None,
                    ceiling_effect: None,
                    drag_n_s2_rad_m: Vec3::new(8.06428e-5, 8.06428e-5, 0.0),
                }),
            },
        }
    }
}

/// A vehicle with the given mass, principal inertia and drag, standard gravity and no
/// limits (the rotors' speed limits are the limits).
fn body(mass_kg: f64, inertia_diag_kg_m2: Vec3, drag: Drag) -> Vehicle {
    let inertia = Mat3::from_diagonal(&inertia_diag_kg_m2);
    Vehicle {
        mass_kg,
        inertia_kg_m2: inertia,
        inertia_inv_kg_m2: Mat3::from_diagonal(&inertia_diag_kg_m2.map(|x| 1.0 / x)),
        // RotorPy's g (multirotor.py); RotorS runs Gazebo's 9.8, a 0.1 % difference
        // that the report's 9.81 is kept over, so one gravity holds for all.
        gravity_m_s2: 9.81,
        limits: ActuatorLimits::default(),
        drag,
        collision_radius_m: 0.0,
    }
}

/// The Firefly's six rotors in FRD (RotorS's FLU positions with y and z negated).
fn firefly_rotors() -> Vec<Rotor> {
    const ARM_M: f64 = 0.215;
    const ABOVE_M: f64 = 0.037;
    let spins = [
        Spin::CounterClockwise,
        Spin::Clockwise,
        Spin::CounterClockwise,
        Spin::Clockwise,
        Spin::CounterClockwise,
        Spin::Clockwise,
    ];
    let degrees_flu = [30.0_f64, 90.0, 150.0, -150.0, -90.0, -30.0];
    degrees_flu
        .iter()
        .zip(spins)
        .map(|(deg, spin)| {
            let a = deg.to_radians();
            Rotor {
                position_m: Vec3::new(ARM_M * a.cos(), -ARM_M * a.sin(), -ABOVE_M),
                spin,
            }
        })
        .collect()
}
