//! The output columns: one flat snake_case name, unit and meaning per scalar of a
//! [`Sample`], in one table so JSON and Parquet cannot disagree. Frames: world NED for
//! positions, velocities, references and errors; body FRD for rates and torques.

use std::ops::ControlFlow;

use quadsim_core::{Observer, Sample};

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

/// The nullable last column.
pub const CLEARANCE_COLUMN: (&str, &str, &str) = (
    "min_clearance_m",
    "m",
    "smallest clearance to any obstacle (null without obstacles)",
);

/// A collected trajectory, column-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    /// One vector per entry of [`COLUMNS`].
    pub columns: Vec<Vec<f64>>,
    /// `min_clearance_m`.
    pub clearance: Vec<Option<f64>>,
}

impl Trajectory {
    /// An empty trajectory with room for `rows`.
    pub fn with_capacity(rows: usize) -> Trajectory {
        Trajectory {
            columns: COLUMNS.iter().map(|_| Vec::with_capacity(rows)).collect(),
            clearance: Vec::with_capacity(rows),
        }
    }

    /// Appends one sample's row.
    pub fn push(&mut self, sample: &Sample) {
        for (col, def) in self.columns.iter_mut().zip(COLUMNS) {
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
        COLUMNS
            .iter()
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
    /// A collector with no progress callback, sized for `rows`.
    pub fn new(rows: usize) -> TrajectoryCollector<fn(f64) -> ControlFlow<()>> {
        TrajectoryCollector::with_progress(rows, |_| ControlFlow::Continue(()))
    }
}

impl<F: FnMut(f64) -> ControlFlow<()>> TrajectoryCollector<F> {
    /// A collector calling `on_progress(t_s)` at each sample and poll.
    pub fn with_progress(rows: usize, on_progress: F) -> TrajectoryCollector<F> {
        TrajectoryCollector {
            trajectory: Trajectory::with_capacity(rows),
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
