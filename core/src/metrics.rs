//! Summary metrics of a run, accumulated step by step (no trajectory is stored).
//! Names are part of the output contract: users' scripts read them.

use crate::math::Vec3;
use crate::vehicle::SaturationFlags;

/// How long each actuator limit was active, s.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SaturationTimes {
    /// Thrust at its minimum.
    pub thrust_min_s: f64,
    /// Thrust at its maximum.
    pub thrust_max_s: f64,
    /// Torque at its limit, per body axis.
    pub torque_s: Vec3,
}

/// The summary of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Metrics {
    /// max ‖e_p‖, m.
    pub position_error_max_m: f64,
    /// RMS of ‖e_p‖ over the steps, m.
    pub position_error_rms_m: f64,
    /// ‖e_p‖ at the end, m.
    pub position_error_final_m: f64,
    /// max ‖e_v‖, m/s.
    pub velocity_error_max_m_s: f64,
    /// max ‖attitude error‖ (e_η or e_R), rad.
    pub attitude_error_max_rad: f64,
    /// From when on ‖e_p‖ < 1e-3 m, s; `None` if it is not below at the end.
    pub settling_time_1e3_s: Option<f64>,
    /// From when on ‖e_p‖ < 1e-5 m, s; `None` if it is not below at the end.
    pub settling_time_1e5_s: Option<f64>,
    /// Smallest applied thrust, N.
    pub thrust_min_n: f64,
    /// Largest applied thrust, N.
    pub thrust_max_n: f64,
    /// Largest |applied torque| per body axis, N·m.
    pub torque_max_nm: Vec3,
    /// ∫ ‖τ‖² dt, N²·m²·s.
    pub control_effort: f64,
    /// Time with any limit active, s.
    pub saturation_time_s: f64,
    /// Time per limit, s.
    pub saturation: SaturationTimes,
    /// Smallest clearance to any obstacle (minus the vehicle radius), m; `None` without obstacles.
    pub min_clearance_m: Option<f64>,
    /// Length of the flown path, m.
    pub path_length_m: f64,
    /// First time within the goal tolerance, s.
    pub goal_reached_time_s: Option<f64>,
    /// Integration steps taken.
    pub steps: u64,
    /// Steps on which the controller used a singularity fallback.
    pub singular_steps: u64,
    /// RMS over the steps of ‖f̂ − f_ext‖, N; `None` without an estimator.
    pub estimate_force_error_rms_n: Option<f64>,
    /// RMS over the steps of ‖τ̂ − τ_ext‖, N·m; `None` without an estimator.
    pub estimate_torque_error_rms_nm: Option<f64>,
    /// Time some rotor was at a speed limit (the allocation gave part of the demand up),
    /// s; `None` without rotors.
    pub rotor_saturation_time_s: Option<f64>,
    /// The state estimator's accuracy; `None` when the controllers get the truth.
    pub navigation: Option<NavigationMetrics>,
}

/// How well the state estimator knew the state, over the steps (errors are estimate −
/// truth; the attitude's is the rotation vector Log(Rᵀ R̂)).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NavigationMetrics {
    /// RMS of ‖p̂ − p‖, m.
    pub position_error_rms_m: f64,
    /// max ‖p̂ − p‖, m.
    pub position_error_max_m: f64,
    /// RMS of ‖v̂ − v‖, m/s.
    pub velocity_error_rms_m_s: f64,
    /// max ‖v̂ − v‖, m/s.
    pub velocity_error_max_m_s: f64,
    /// RMS of ‖Log(Rᵀ R̂)‖, rad.
    pub attitude_error_rms_rad: f64,
    /// max ‖Log(Rᵀ R̂)‖, rad.
    pub attitude_error_max_rad: f64,
    /// The normalised estimation error squared of (δp, δv, δθ) just after each fix,
    /// averaged over the fixes: 9 for a consistent filter (a χ² of 9 degrees of freedom at
    /// each); NaN before the first fix.
    pub nees_mean: f64,
}

/// Running accumulator behind [`Metrics`].
#[derive(Clone, Debug)]
pub(crate) struct MetricsAccumulator {
    m: Metrics,
    sum_sq_pos_err: f64,
    samples: u64,
    last_above_1e3: Option<f64>,
    last_above_1e5: Option<f64>,
    last_pos_err: f64,
    dt_s: f64,
    sum_sq_force_est_err: f64,
    sum_sq_torque_est_err: f64,
    estimates: u64,
    /// Σ‖e‖² of position, velocity and attitude over `assessed` steps.
    nav_sums: [f64; 3],
    assessed: u64,
    /// Σ NEES over `fixes` fixes.
    nees_sum: f64,
    fixes: u64,
}

/// What one control instant contributes.
pub(crate) struct Observation {
    pub(crate) t_s: f64,
    pub(crate) position_error_m: f64,
    pub(crate) velocity_error_m_s: f64,
    pub(crate) attitude_error_rad: f64,
    pub(crate) thrust_n: f64,
    pub(crate) torque_nm: Vec3,
    pub(crate) clearance_m: Option<f64>,
    pub(crate) goal_distance_m: f64,
    pub(crate) singular: bool,
}

impl MetricsAccumulator {
    pub(crate) fn new(dt_s: f64) -> MetricsAccumulator {
        MetricsAccumulator {
            m: Metrics {
                position_error_max_m: 0.0,
                position_error_rms_m: 0.0,
                position_error_final_m: 0.0,
                velocity_error_max_m_s: 0.0,
                attitude_error_max_rad: 0.0,
                settling_time_1e3_s: None,
                settling_time_1e5_s: None,
                thrust_min_n: f64::INFINITY,
                thrust_max_n: f64::NEG_INFINITY,
                torque_max_nm: Vec3::zeros(),
                control_effort: 0.0,
                saturation_time_s: 0.0,
                saturation: SaturationTimes::default(),
                min_clearance_m: None,
                path_length_m: 0.0,
                goal_reached_time_s: None,
                steps: 0,
                singular_steps: 0,
                estimate_force_error_rms_n: None,
                estimate_torque_error_rms_nm: None,
                rotor_saturation_time_s: None,
                navigation: None,
            },
            sum_sq_pos_err: 0.0,
            samples: 0,
            last_above_1e3: None,
            last_above_1e5: None,
            last_pos_err: 0.0,
            dt_s,
            sum_sq_force_est_err: 0.0,
            sum_sq_torque_est_err: 0.0,
            estimates: 0,
            nav_sums: [0.0; 3],
            assessed: 0,
            nees_sum: 0.0,
            fixes: 0,
        }
    }

    /// Records one control instant; returns true the first time the goal is within
    /// `goal_tolerance_m`.
    #[inline]
    pub(crate) fn observe(&mut self, o: &Observation, goal_tolerance_m: f64) -> bool {
        let m = &mut self.m;
        m.position_error_max_m = m.position_error_max_m.max(o.position_error_m);
        m.velocity_error_max_m_s = m.velocity_error_max_m_s.max(o.velocity_error_m_s);
        m.attitude_error_max_rad = m.attitude_error_max_rad.max(o.attitude_error_rad);
        m.thrust_min_n = m.thrust_min_n.min(o.thrust_n);
        m.thrust_max_n = m.thrust_max_n.max(o.thrust_n);
        m.torque_max_nm = m.torque_max_nm.sup(&o.torque_nm.abs());
        if let Some(c) = o.clearance_m {
            m.min_clearance_m = Some(m.min_clearance_m.map_or(c, |x| x.min(c)));
        }
        if o.singular {
            m.singular_steps += 1;
        }
        self.sum_sq_pos_err += o.position_error_m * o.position_error_m;
        self.samples += 1;
        if o.position_error_m >= 1e-3 {
            self.last_above_1e3 = Some(o.t_s);
        }
        if o.position_error_m >= 1e-5 {
            self.last_above_1e5 = Some(o.t_s);
        }
        self.last_pos_err = o.position_error_m;
        if m.goal_reached_time_s.is_none() && o.goal_distance_m <= goal_tolerance_m {
            m.goal_reached_time_s = Some(o.t_s);
            return true;
        }
        false
    }

    /// Records the estimator's error at one control instant.
    #[inline]
    pub(crate) fn estimate(&mut self, force_error_n: &Vec3, torque_error_nm: &Vec3) {
        self.sum_sq_force_est_err += force_error_n.norm_squared();
        self.sum_sq_torque_est_err += torque_error_nm.norm_squared();
        self.estimates += 1;
    }

    /// Records the norms of the state estimate's errors (position, velocity, attitude) at
    /// one control instant.
    #[inline]
    pub(crate) fn navigation(&mut self, [p, v, t]: [f64; 3]) {
        let n = self
            .m
            .navigation
            .get_or_insert_with(NavigationMetrics::default);
        n.position_error_max_m = n.position_error_max_m.max(p);
        n.velocity_error_max_m_s = n.velocity_error_max_m_s.max(v);
        n.attitude_error_max_rad = n.attitude_error_max_rad.max(t);
        for (sum, x) in self.nav_sums.iter_mut().zip([p * p, v * v, t * t]) {
            *sum += x;
        }
        self.assessed += 1;
    }

    /// Records the filter's NEES after a fix.
    pub(crate) fn nees(&mut self, nees: f64) {
        self.nees_sum += nees;
        self.fixes += 1;
    }

    /// Records one integration interval of length dt under the applied command.
    #[inline]
    pub(crate) fn interval(
        &mut self,
        torque_nm: &Vec3,
        sat: &SaturationFlags,
        path_increment_m: f64,
    ) {
        let dt = self.dt_s;
        let m = &mut self.m;
        m.steps += 1;
        m.control_effort += torque_nm.norm_squared() * dt;
        m.path_length_m += path_increment_m;
        if sat.any() {
            m.saturation_time_s += dt;
            if sat.thrust_min {
                m.saturation.thrust_min_s += dt;
            }
            if sat.thrust_max {
                m.saturation.thrust_max_s += dt;
            }
            for i in 0..3 {
                if sat.torque[i] {
                    m.saturation.torque_s[i] += dt;
                }
            }
        }
    }

    /// Counts rotor saturation (from zero) for a run with rotors.
    pub(crate) fn with_rotors(&mut self) {
        self.m.rotor_saturation_time_s = Some(0.0);
    }

    /// Records whether the rotors were saturated over one integration interval.
    #[inline]
    pub(crate) fn rotor_interval(&mut self, saturated: bool) {
        if let (true, Some(t)) = (saturated, &mut self.m.rotor_saturation_time_s) {
            *t += self.dt_s;
        }
    }

    pub(crate) fn finish(mut self) -> Metrics {
        let settle = |last: Option<f64>, thr: f64, final_err: f64, dt: f64| {
            if final_err >= thr {
                None
            } else {
                Some(last.map_or(0.0, |t| t + dt))
            }
        };
        let m = &mut self.m;
        m.position_error_final_m = self.last_pos_err;
        m.position_error_rms_m = if self.samples > 0 {
            (self.sum_sq_pos_err / self.samples as f64).sqrt()
        } else {
            0.0
        };
        m.settling_time_1e3_s = settle(self.last_above_1e3, 1e-3, self.last_pos_err, self.dt_s);
        m.settling_time_1e5_s = settle(self.last_above_1e5, 1e-5, self.last_pos_err, self.dt_s);
        if self.estimates > 0 {
            let n = self.estimates as f64;
            m.estimate_force_error_rms_n = Some((self.sum_sq_force_est_err / n).sqrt());
            m.estimate_torque_error_rms_nm = Some((self.sum_sq_torque_est_err / n).sqrt());
        }
        if let (Some(n), true) = (&mut m.navigation, self.assessed > 0) {
            let k = self.assessed as f64;
            let [p, v, t] = self.nav_sums.map(|s| s / k);
            n.position_error_rms_m = p.sqrt();
            n.velocity_error_rms_m_s = v.sqrt();
            n.attitude_error_rms_rad = t.sqrt();
            n.nees_mean = if self.fixes > 0 {
                self.nees_sum / self.fixes as f64
            } else {
                f64::NAN
            };
        }
        if !m.thrust_min_n.is_finite() {
            m.thrust_min_n = 0.0;
        }
        if !m.thrust_max_n.is_finite() {
            m.thrust_max_n = 0.0;
        }
        self.m
    }
}
