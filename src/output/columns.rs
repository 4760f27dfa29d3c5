//! The output columns: one flat snake_case name, unit and meaning per scalar of a
//! [`Sample`], in one table so JSON and Parquet cannot disagree. Frames: world NED for
//! positions, velocities, references and errors; body FRD for rates and torques.
//!
//! A run has the columns of [`COLUMNS`], then those of the groups its scenario uses
//! ([`ColumnSet`]: the disturbances' when anything disturbs the vehicle, the estimate's
//! with an estimator), then the nullable clearance: a scenario without them has exactly
//! the columns it always had.

use std::ops::ControlFlow;

use quadsim_core::math::{euler_zyx_from_rotation, wrap_angle};
use quadsim_core::{
    Assessment, Bounds, External, ImuSample, Observer, RotorSample, Sample, Scenario,
    StateEstimatorParams, Wrench,
};

/// One output column.
pub struct Column {
    /// snake_case name with the unit as suffix where it has one.
    pub name: &'static str,
    /// Unit (SI), `1` when dimensionless.
    pub unit: &'static str,
    /// What it is.
    pub description: &'static str,
    /// Extracts the value from a sample.
    pub get: fn(&Sample) -> f64,
}

macro_rules! col {
    ($name:literal, $unit:literal, $desc:literal, |$s:ident| $e:expr) => {
        Column {
            name: $name,
            unit: $unit,
            description: $desc,
            get: |$s: &Sample| $e,
        }
    };
}

/// Every non-nullable column, in output order; `min_clearance_m` (nullable) comes last.
pub static COLUMNS: &[Column] = &[
    col!("t_s", "s", "simulated time", |s| s.t_s),
    col!("x_m", "m", "position north (NED)", |s| s.position_m.x),
    col!("y_m", "m", "position east", |s| s.position_m.y),
    col!("z_m", "m", "position down (altitude is -z)", |s| s
        .position_m
        .z),
    col!("vx_m_s", "m/s", "velocity north", |s| s.velocity_m_s.x),
    col!("vy_m_s", "m/s", "velocity east", |s| s.velocity_m_s.y),
    col!("vz_m_s", "m/s", "velocity down", |s| s.velocity_m_s.z),
    col!("roll_rad", "rad", "roll phi (ZYX Euler)", |s| s.euler_rad.x),
    col!("pitch_rad", "rad", "pitch theta (ZYX Euler)", |s| s
        .euler_rad
        .y),
    col!("yaw_rad", "rad", "yaw psi (ZYX Euler, continuous)", |s| s
        .euler_rad
        .z),
    col!(
        "qw",
        "1",
        "attitude quaternion w (body to world, w >= 0)",
        |s| s.quaternion_wxyz[0]
    ),
    col!("qx", "1", "attitude quaternion x", |s| s.quaternion_wxyz[1]),
    col!("qy", "1", "attitude quaternion y", |s| s.quaternion_wxyz[2]),
    col!("qz", "1", "attitude quaternion z", |s| s.quaternion_wxyz[3]),
    col!("wx_rad_s", "rad/s", "body angular velocity x (FRD)", |s| s
        .omega_rad_s
        .x),
    col!("wy_rad_s", "rad/s", "body angular velocity y", |s| s
        .omega_rad_s
        .y),
    col!("wz_rad_s", "rad/s", "body angular velocity z", |s| s
        .omega_rad_s
        .z),
    col!("ref_x_m", "m", "reference position north", |s| s
        .ref_position_m
        .x),
    col!("ref_y_m", "m", "reference position east", |s| s
        .ref_position_m
        .y),
    col!("ref_z_m", "m", "reference position down", |s| s
        .ref_position_m
        .z),
    col!("ref_vx_m_s", "m/s", "reference velocity north", |s| s
        .ref_velocity_m_s
        .x),
    col!("ref_vy_m_s", "m/s", "reference velocity east", |s| s
        .ref_velocity_m_s
        .y),
    col!("ref_vz_m_s", "m/s", "reference velocity down", |s| s
        .ref_velocity_m_s
        .z),
    col!(
        "ref_ax_m_s2",
        "m/s^2",
        "reference acceleration north",
        |s| s.ref_acceleration_m_s2.x
    ),
    col!("ref_ay_m_s2", "m/s^2", "reference acceleration east", |s| s
        .ref_acceleration_m_s2
        .y),
    col!("ref_az_m_s2", "m/s^2", "reference acceleration down", |s| s
        .ref_acceleration_m_s2
        .z),
    col!("ref_yaw_rad", "rad", "reference yaw", |s| s.ref_yaw_rad),
    col!("ex_m", "m", "position error p - p_d, north", |s| s
        .position_error_m
        .x),
    col!("ey_m", "m", "position error, east", |s| s
        .position_error_m
        .y),
    col!("ez_m", "m", "position error, down", |s| s
        .position_error_m
        .z),
    col!("evx_m_s", "m/s", "velocity error, north", |s| s
        .velocity_error_m_s
        .x),
    col!("evy_m_s", "m/s", "velocity error, east", |s| s
        .velocity_error_m_s
        .y),
    col!("evz_m_s", "m/s", "velocity error, down", |s| s
        .velocity_error_m_s
        .z),
    col!(
        "eatt_x_rad",
        "rad",
        "attitude error x: e_eta roll (hierarchical) or e_R x (geometric)",
        |s| s.attitude_error_rad.x
    ),
    col!(
        "eatt_y_rad",
        "rad",
        "attitude error y: e_eta pitch or e_R y",
        |s| s.attitude_error_rad.y
    ),
    col!(
        "eatt_z_rad",
        "rad",
        "attitude error z: e_eta yaw or e_R z",
        |s| s.attitude_error_rad.z
    ),
    col!(
        "erate_x_rad_s",
        "rad/s",
        "rate error x: de_eta/dt roll or e_Omega x",
        |s| s.rate_error_rad_s.x
    ),
    col!("erate_y_rad_s", "rad/s", "rate error y", |s| s
        .rate_error_rad_s
        .y),
    col!("erate_z_rad_s", "rad/s", "rate error z", |s| s
        .rate_error_rad_s
        .z),
    col!("thrust_n", "N", "applied collective thrust", |s| s.thrust_n),
    col!("tau_x_nm", "N m", "applied body torque x", |s| s
        .torque_nm
        .x),
    col!("tau_y_nm", "N m", "applied body torque y", |s| s
        .torque_nm
        .y),
    col!("tau_z_nm", "N m", "applied body torque z", |s| s
        .torque_nm
        .z),
    col!(
        "apf_att_x",
        "m/s",
        "APF attractive force north (used as a velocity, or m/s^2 in acceleration use)",
        |s| s.apf_attractive.x
    ),
    col!("apf_att_y", "m/s", "APF attractive force east", |s| s
        .apf_attractive
        .y),
    col!("apf_att_z", "m/s", "APF attractive force down", |s| s
        .apf_attractive
        .z),
    col!("apf_rep_x", "m/s", "APF repulsive force north", |s| s
        .apf_repulsive
        .x),
    col!("apf_rep_y", "m/s", "APF repulsive force east", |s| s
        .apf_repulsive
        .y),
    col!("apf_rep_z", "m/s", "APF repulsive force down", |s| s
        .apf_repulsive
        .z),
];

fn ext(s: &Sample, f: impl Fn(&External) -> f64) -> f64 {
    s.external.as_ref().map_or(f64::NAN, f)
}

fn est(s: &Sample, f: impl Fn(&Wrench) -> f64) -> f64 {
    s.estimate.as_ref().map_or(f64::NAN, f)
}

/// The columns of a disturbed run (wrench profiles, wind or drag).
pub static DISTURBANCE_COLUMNS: &[Column] = &[
    col!("wind_x_m_s", "m/s", "wind north", |s| ext(s, |e| e
        .wind_m_s
        .x)),
    col!("wind_y_m_s", "m/s", "wind east", |s| ext(s, |e| e
        .wind_m_s
        .y)),
    col!("wind_z_m_s", "m/s", "wind down", |s| ext(s, |e| e
        .wind_m_s
        .z)),
    col!("drag_x_n", "N", "drag force north", |s| ext(s, |e| e
        .drag_world_n
        .x)),
    col!("drag_y_n", "N", "drag force east", |s| ext(s, |e| e
        .drag_world_n
        .y)),
    col!("drag_z_n", "N", "drag force down", |s| ext(s, |e| e
        .drag_world_n
        .z)),
    col!(
        "f_ext_x_n",
        "N",
        "whole external force north (disturbances and drag)",
        |s| ext(s, |e| e.force_world_n.x)
    ),
    col!("f_ext_y_n", "N", "whole external force east", |s| ext(
        s,
        |e| e.force_world_n.y
    )),
    col!("f_ext_z_n", "N", "whole external force down", |s| ext(
        s,
        |e| e.force_world_n.z
    )),
    col!("tau_ext_x_nm", "N m", "external torque, body x", |s| ext(
        s,
        |e| e.torque_body_nm.x
    )),
    col!("tau_ext_y_nm", "N m", "external torque, body y", |s| ext(
        s,
        |e| e.torque_body_nm.y
    )),
    col!("tau_ext_z_nm", "N m", "external torque, body z", |s| ext(
        s,
        |e| e.torque_body_nm.z
    )),
];

/// The columns of a run with an estimator.
pub static ESTIMATE_COLUMNS: &[Column] = &[
    col!("f_hat_x_n", "N", "estimated external force north", |s| est(
        s,
        |w| w.force_world_n.x
    )),
    col!("f_hat_y_n", "N", "estimated external force east", |s| est(
        s,
        |w| w.force_world_n.y
    )),
    col!("f_hat_z_n", "N", "estimated external force down", |s| est(
        s,
        |w| w.force_world_n.z
    )),
    col!(
        "tau_hat_x_nm",
        "N m",
        "estimated external torque, body x",
        |s| est(s, |w| w.torque_body_nm.x)
    ),
    col!(
        "tau_hat_y_nm",
        "N m",
        "estimated external torque, body y",
        |s| est(s, |w| w.torque_body_nm.y)
    ),
    col!(
        "tau_hat_z_nm",
        "N m",
        "estimated external torque, body z",
        |s| est(s, |w| w.torque_body_nm.z)
    ),
];

fn imu(s: &Sample, f: impl Fn(&ImuSample) -> f64) -> f64 {
    s.sensing.and_then(|x| x.imu).as_ref().map_or(f64::NAN, f)
}

fn fix(s: &Sample, axis: usize) -> f64 {
    s.sensing
        .and_then(|x| x.fix_position_m)
        .map_or(f64::NAN, |p| p[axis])
}

fn nav(s: &Sample, f: impl Fn(&Assessment) -> f64) -> f64 {
    s.sensing
        .and_then(|x| x.estimate)
        .as_ref()
        .map_or(f64::NAN, f)
}

fn bound(s: &Sample, f: impl Fn(&Bounds) -> f64) -> f64 {
    s.sensing
        .and_then(|x| x.estimate)
        .and_then(|e| e.bounds)
        .as_ref()
        .map_or(f64::NAN, f)
}

/// The columns of a run with an IMU: its newest sample (held between samples; NaN before
/// the first, at t = 0).
pub static IMU_COLUMNS: &[Column] = &[
    col!(
        "gyro_x_rad_s",
        "rad/s",
        "measured body rate x (gyroscope, FRD)",
        |s| imu(s, |m| m.gyro_rad_s[0])
    ),
    col!(
        "gyro_y_rad_s",
        "rad/s",
        "measured body rate y (gyroscope, FRD)",
        |s| imu(s, |m| m.gyro_rad_s[1])
    ),
    col!(
        "gyro_z_rad_s",
        "rad/s",
        "measured body rate z (gyroscope, FRD)",
        |s| imu(s, |m| m.gyro_rad_s[2])
    ),
    col!(
        "accel_x_m_s2",
        "m/s^2",
        "measured specific force x (accelerometer, FRD; -g on z at rest)",
        |s| imu(s, |m| m.accel_m_s2[0])
    ),
    col!(
        "accel_y_m_s2",
        "m/s^2",
        "measured specific force y (accelerometer, FRD; -g on z at rest)",
        |s| imu(s, |m| m.accel_m_s2[1])
    ),
    col!(
        "accel_z_m_s2",
        "m/s^2",
        "measured specific force z (accelerometer, FRD; -g on z at rest)",
        |s| imu(s, |m| m.accel_m_s2[2])
    ),
];

/// The columns of a run with a position sensor: the newest fix delivered (the initial
/// position before the first).
pub static FIX_COLUMNS: &[Column] = &[
    col!(
        "fix_x_m",
        "m",
        "newest position fix delivered, north",
        |s| fix(s, 0)
    ),
    col!("fix_y_m", "m", "newest position fix delivered, east", |s| {
        fix(s, 1)
    }),
    col!("fix_z_m", "m", "newest position fix delivered, down", |s| {
        fix(s, 2)
    }),
];

/// The columns of a run with a state estimator: the estimate, its error against the
/// truth, the estimated biases.
pub static NAVIGATION_COLUMNS: &[Column] = &[
    col!("est_x_m", "m", "estimated position, north", |s| nav(
        s,
        |e| e.position_m[0]
    )),
    col!("est_y_m", "m", "estimated position, east", |s| nav(
        s,
        |e| e.position_m[1]
    )),
    col!("est_z_m", "m", "estimated position, down", |s| nav(
        s,
        |e| e.position_m[2]
    )),
    col!("est_vx_m_s", "m/s", "estimated velocity, north", |s| nav(
        s,
        |e| e.velocity_m_s[0]
    )),
    col!("est_vy_m_s", "m/s", "estimated velocity, east", |s| nav(
        s,
        |e| e.velocity_m_s[1]
    )),
    col!("est_vz_m_s", "m/s", "estimated velocity, down", |s| nav(
        s,
        |e| e.velocity_m_s[2]
    )),
    col!(
        "est_roll_rad",
        "rad",
        "estimated roll phi (ZYX Euler)",
        |s| nav(s, |e| euler_zyx_from_rotation(&e.r_body_to_world)[0])
    ),
    col!(
        "est_pitch_rad",
        "rad",
        "estimated pitch theta (ZYX Euler)",
        |s| nav(s, |e| euler_zyx_from_rotation(&e.r_body_to_world)[1])
    ),
    col!(
        "est_yaw_rad",
        "rad",
        "estimated yaw psi (ZYX Euler, continuous with yaw_rad)",
        |s| nav(s, |e| s.euler_rad.z
            + wrap_angle(
                euler_zyx_from_rotation(&e.r_body_to_world).z - s.euler_rad.z
            ))
    ),
    col!(
        "est_err_x_m",
        "m",
        "position estimate error p_hat - p, north",
        |s| nav(s, |e| e.position_error_m[0])
    ),
    col!(
        "est_err_y_m",
        "m",
        "position estimate error p_hat - p, east",
        |s| nav(s, |e| e.position_error_m[1])
    ),
    col!(
        "est_err_z_m",
        "m",
        "position estimate error p_hat - p, down",
        |s| nav(s, |e| e.position_error_m[2])
    ),
    col!(
        "est_err_vx_m_s",
        "m/s",
        "velocity estimate error, north",
        |s| nav(s, |e| e.velocity_error_m_s[0])
    ),
    col!(
        "est_err_vy_m_s",
        "m/s",
        "velocity estimate error, east",
        |s| nav(s, |e| e.velocity_error_m_s[1])
    ),
    col!(
        "est_err_vz_m_s",
        "m/s",
        "velocity estimate error, down",
        |s| nav(s, |e| e.velocity_error_m_s[2])
    ),
    col!(
        "est_err_att_x_rad",
        "rad",
        "attitude estimate error Log(R^T R_hat), body x",
        |s| nav(s, |e| e.attitude_error_rad[0])
    ),
    col!(
        "est_err_att_y_rad",
        "rad",
        "attitude estimate error Log(R^T R_hat), body y",
        |s| nav(s, |e| e.attitude_error_rad[1])
    ),
    col!(
        "est_err_att_z_rad",
        "rad",
        "attitude estimate error Log(R^T R_hat), body z",
        |s| nav(s, |e| e.attitude_error_rad[2])
    ),
    col!(
        "est_accel_bias_x_m_s2",
        "m/s^2",
        "estimated accelerometer bias, body x",
        |s| nav(s, |e| e.accel_bias_m_s2[0])
    ),
    col!(
        "est_accel_bias_y_m_s2",
        "m/s^2",
        "estimated accelerometer bias, body y",
        |s| nav(s, |e| e.accel_bias_m_s2[1])
    ),
    col!(
        "est_accel_bias_z_m_s2",
        "m/s^2",
        "estimated accelerometer bias, body z",
        |s| nav(s, |e| e.accel_bias_m_s2[2])
    ),
    col!(
        "est_gyro_bias_x_rad_s",
        "rad/s",
        "estimated gyroscope bias, body x",
        |s| nav(s, |e| e.gyro_bias_rad_s[0])
    ),
    col!(
        "est_gyro_bias_y_rad_s",
        "rad/s",
        "estimated gyroscope bias, body y",
        |s| nav(s, |e| e.gyro_bias_rad_s[1])
    ),
    col!(
        "est_gyro_bias_z_rad_s",
        "rad/s",
        "estimated gyroscope bias, body z",
        |s| nav(s, |e| e.gyro_bias_rad_s[2])
    ),
];

/// The columns of a run whose state estimator keeps a covariance (the error-state
/// filter): its 3σ bounds and the NEES.
pub static BOUND_COLUMNS: &[Column] = &[
    col!(
        "est_3sigma_x_m",
        "m",
        "filter's 3-sigma bound of the position, north",
        |s| bound(s, |b| b.position_3sigma_m[0])
    ),
    col!(
        "est_3sigma_y_m",
        "m",
        "filter's 3-sigma bound of the position, east",
        |s| bound(s, |b| b.position_3sigma_m[1])
    ),
    col!(
        "est_3sigma_z_m",
        "m",
        "filter's 3-sigma bound of the position, down",
        |s| bound(s, |b| b.position_3sigma_m[2])
    ),
    col!(
        "est_3sigma_vx_m_s",
        "m/s",
        "filter's 3-sigma bound of the velocity, north",
        |s| bound(s, |b| b.velocity_3sigma_m_s[0])
    ),
    col!(
        "est_3sigma_vy_m_s",
        "m/s",
        "filter's 3-sigma bound of the velocity, east",
        |s| bound(s, |b| b.velocity_3sigma_m_s[1])
    ),
    col!(
        "est_3sigma_vz_m_s",
        "m/s",
        "filter's 3-sigma bound of the velocity, down",
        |s| bound(s, |b| b.velocity_3sigma_m_s[2])
    ),
    col!(
        "est_3sigma_att_x_rad",
        "rad",
        "filter's 3-sigma bound of the attitude, body x",
        |s| bound(s, |b| b.attitude_3sigma_rad[0])
    ),
    col!(
        "est_3sigma_att_y_rad",
        "rad",
        "filter's 3-sigma bound of the attitude, body y",
        |s| bound(s, |b| b.attitude_3sigma_rad[1])
    ),
    col!(
        "est_3sigma_att_z_rad",
        "rad",
        "filter's 3-sigma bound of the attitude, body z",
        |s| bound(s, |b| b.attitude_3sigma_rad[2])
    ),
    col!(
        "est_nees",
        "1",
        "normalised estimation error squared of position, velocity and attitude (chi-square, 9 degrees of freedom)",
        |s| bound(s, |b| b.nees)
    ),
];

fn rotor(s: &Sample, f: impl Fn(&RotorSample) -> f64) -> f64 {
    s.rotors.as_ref().map_or(f64::NAN, f)
}

/// The speed columns of a run with rotors: the first [`ColumnSet::rotors`] of them.
pub static ROTOR_SPEED_COLUMNS: &[Column] = &[
    col!("rotor_0_rad_s", "rad/s", "rotor 0 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[0]
    )),
    col!("rotor_1_rad_s", "rad/s", "rotor 1 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[1]
    )),
    col!("rotor_2_rad_s", "rad/s", "rotor 2 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[2]
    )),
    col!("rotor_3_rad_s", "rad/s", "rotor 3 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[3]
    )),
    col!("rotor_4_rad_s", "rad/s", "rotor 4 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[4]
    )),
    col!("rotor_5_rad_s", "rad/s", "rotor 5 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[5]
    )),
    col!("rotor_6_rad_s", "rad/s", "rotor 6 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[6]
    )),
    col!("rotor_7_rad_s", "rad/s", "rotor 7 speed", |s| rotor(
        s,
        |r| r.speeds_rad_s[7]
    )),
];

/// The command columns of a run with rotors, likewise.
pub static ROTOR_COMMAND_COLUMNS: &[Column] = &[
    col!(
        "rotor_0_cmd_rad_s",
        "rad/s",
        "rotor 0 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[0])
    ),
    col!(
        "rotor_1_cmd_rad_s",
        "rad/s",
        "rotor 1 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[1])
    ),
    col!(
        "rotor_2_cmd_rad_s",
        "rad/s",
        "rotor 2 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[2])
    ),
    col!(
        "rotor_3_cmd_rad_s",
        "rad/s",
        "rotor 3 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[3])
    ),
    col!(
        "rotor_4_cmd_rad_s",
        "rad/s",
        "rotor 4 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[4])
    ),
    col!(
        "rotor_5_cmd_rad_s",
        "rad/s",
        "rotor 5 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[5])
    ),
    col!(
        "rotor_6_cmd_rad_s",
        "rad/s",
        "rotor 6 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[6])
    ),
    col!(
        "rotor_7_cmd_rad_s",
        "rad/s",
        "rotor 7 commanded speed",
        |s| rotor(s, |r| r.commands_rad_s[7])
    ),
];

/// Which column groups a run has, beyond [`COLUMNS`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ColumnSet {
    /// [`DISTURBANCE_COLUMNS`].
    pub disturbed: bool,
    /// [`ESTIMATE_COLUMNS`].
    pub estimate: bool,
    /// [`IMU_COLUMNS`].
    pub imu: bool,
    /// [`FIX_COLUMNS`].
    pub fix: bool,
    /// [`NAVIGATION_COLUMNS`].
    pub navigation: bool,
    /// [`BOUND_COLUMNS`].
    pub bounds: bool,
    /// The rotors, 0 for the ideal wrench: so many of [`ROTOR_SPEED_COLUMNS`], then of
    /// [`ROTOR_COMMAND_COLUMNS`].
    pub rotors: usize,
}

impl ColumnSet {
    /// The groups `scenario`'s samples carry.
    pub fn of(scenario: &Scenario) -> ColumnSet {
        ColumnSet {
            disturbed: scenario.is_disturbed(),
            estimate: scenario.estimator().is_some(),
            imu: scenario.sensors().imu.is_some(),
            fix: scenario.sensors().position.is_some(),
            navigation: scenario.state_estimator().is_some(),
            bounds: matches!(
                scenario.state_estimator(),
                Some(StateEstimatorParams::Eskf(_))
            ),
            rotors: scenario.rotor_count(),
        }
    }

    /// The non-nullable columns, in output order.
    pub fn columns(self) -> impl Iterator<Item = &'static Column> {
        let none: &'static [Column] = &[];
        COLUMNS
            .iter()
            .chain(if self.disturbed {
                DISTURBANCE_COLUMNS
            } else {
                none
            })
            .chain(if self.estimate {
                ESTIMATE_COLUMNS
            } else {
                none
            })
            .chain(&ROTOR_SPEED_COLUMNS[..self.rotors])
            .chain(&ROTOR_COMMAND_COLUMNS[..self.rotors])
            .chain(if self.imu { IMU_COLUMNS } else { none })
            .chain(if self.fix { FIX_COLUMNS } else { none })
            .chain(if self.navigation {
                NAVIGATION_COLUMNS
            } else {
                none
            })
            .chain(if self.bounds { BOUND_COLUMNS } else { none })
    }
}

/// Every column any run may have (for a column's unit by name).
pub fn every_column() -> impl Iterator<Item = &'static Column> {
    COLUMNS
        .iter()
        .chain(DISTURBANCE_COLUMNS)
        .chain(ESTIMATE_COLUMNS)
        .chain(ROTOR_SPEED_COLUMNS)
        .chain(ROTOR_COMMAND_COLUMNS)
        .chain(IMU_COLUMNS)
        .chain(FIX_COLUMNS)
        .chain(NAVIGATION_COLUMNS)
        .chain(BOUND_COLUMNS)
}

/// The nullable last column.
pub const CLEARANCE_COLUMN: (&str, &str, &str) = (
    "min_clearance_m",
    "m",
    "smallest clearance to any obstacle (null without obstacles)",
);

/// A collected trajectory, column-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// The column groups it has.
    pub set: ColumnSet,
    /// One vector per column of `set.columns()`.
    pub columns: Vec<Vec<f64>>,
    /// `min_clearance_m`.
    pub clearance: Vec<Option<f64>>,
}

impl Trajectory {
    /// An empty trajectory of the columns of `set`, with room for `rows`.
    pub fn with_capacity(set: ColumnSet, rows: usize) -> Trajectory {
        Trajectory {
            set,
            columns: set.columns().map(|_| Vec::with_capacity(rows)).collect(),
            clearance: Vec::with_capacity(rows),
        }
    }

    /// Appends one sample's row.
    pub fn push(&mut self, sample: &Sample) {
        for (col, def) in self.columns.iter_mut().zip(self.set.columns()) {
            col.push((def.get)(sample));
        }
        self.clearance.push(sample.min_clearance_m);
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.clearance.len()
    }

    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.clearance.is_empty()
    }

    /// The column called `name`.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.set
            .columns()
            .position(|c| c.name == name)
            .map(|i| self.columns[i].as_slice())
    }
}

/// An observer that collects every sample into a [`Trajectory`], and can report progress
/// and honour a stop request through its callback.
pub struct TrajectoryCollector<F: FnMut(f64) -> ControlFlow<()>> {
    /// The collected rows.
    pub trajectory: Trajectory,
    on_progress: F,
}

impl TrajectoryCollector<fn(f64) -> ControlFlow<()>> {
    /// A collector of the columns of `set` with no progress callback, sized for `rows`.
    pub fn new(set: ColumnSet, rows: usize) -> TrajectoryCollector<fn(f64) -> ControlFlow<()>> {
        TrajectoryCollector::with_progress(set, rows, |_| ControlFlow::Continue(()))
    }
}

impl<F: FnMut(f64) -> ControlFlow<()>> TrajectoryCollector<F> {
    /// A collector calling `on_progress(t_s)` at each sample and poll.
    pub fn with_progress(set: ColumnSet, rows: usize, on_progress: F) -> TrajectoryCollector<F> {
        TrajectoryCollector {
            trajectory: Trajectory::with_capacity(set, rows),
            on_progress,
        }
    }
}

impl<F: FnMut(f64) -> ControlFlow<()>> Observer for TrajectoryCollector<F> {
    fn on_sample(&mut self, sample: &Sample) -> ControlFlow<()> {
        self.trajectory.push(sample);
        (self.on_progress)(sample.t_s)
    }

    fn poll(&mut self, t_s: f64) -> ControlFlow<()> {
        (self.on_progress)(t_s)
    }
}
