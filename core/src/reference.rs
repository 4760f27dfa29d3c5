//! The reference a planner emits and a controller tracks: a flat output (position and
//! yaw) with the derivatives differential flatness needs (Mellinger & Kumar 2011): the
//! controllers build desired attitude, rates and angular accelerations from jerk and snap
//! analytically, never by numeric differencing. World frame NED.

use crate::math::Vec3;

/// Desired flat output and its derivatives at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reference {
    /// p_d, m.
    pub position_m: Vec3,
    /// ṗ_d, m/s.
    pub velocity_m_s: Vec3,
    /// p̈_d, m/s².
    pub acceleration_m_s2: Vec3,
    /// p⃛_d, m/s³.
    pub jerk_m_s3: Vec3,
    /// p⁗_d, m/s⁴.
    pub snap_m_s4: Vec3,
    /// ψ_d, rad (continuous, not wrapped).
    pub yaw_rad: f64,
    /// ψ̇_d, rad/s.
    pub yaw_rate_rad_s: f64,
    /// ψ̈_d, rad/s².
    pub yaw_acceleration_rad_s2: f64,
}

impl Reference {
    /// Hold `position_m` at yaw `yaw_rad`: every derivative zero.
    pub fn hold(position_m: Vec3, yaw_rad: f64) -> Reference {
        Reference {
            position_m,
            velocity_m_s: Vec3::zeros(),
            acceleration_m_s2: Vec3::zeros(),
            jerk_m_s3: Vec3::zeros(),
            snap_m_s4: Vec3::zeros(),
            yaw_rad,
            yaw_rate_rad_s: 0.0,
            yaw_acceleration_rad_s2: 0.0,
        }
    }
}
