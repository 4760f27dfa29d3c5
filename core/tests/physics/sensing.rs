//! Sensors and the state estimator: the noise is what was declared (Allan deviation of
//! the IMU, the position sensor's variance, dropouts, latency), streams are independent
//! and seeded, sensing alone changes no flight, and the error-state filter tracks a
//! noise-free flight and is consistent (NEES) under noise.

use quadsim_core::field::{SensorField, StateEstimatorField};
use quadsim_core::navigation::EskfParams;
use quadsim_core::sensor::{Imu, ImuParams, PositionSensorParams, SensorParams};
use quadsim_core::{
    EventKind, Field, Outcome, Parts, ResourceLimits, Rule, Sample, Scenario, StateEstimatorParams,
    Vec3, presets,
};

use crate::support::{hover_at_start, run_collect, scenario};

fn hierarchical() -> quadsim_core::Controller {
    presets::hierarchical(60.0, 8.0, 60.0, 10.0)
}

/// A hover at the start with `sensors`, the filter when `eskf`, seed `seed`, `seconds`
/// long, a sample every step.
fn sensed_hover(sensors: SensorParams, eskf: bool, seed: u64, seconds: f64) -> Parts {
    let mut p = hover_at_start(hierarchical());
    p.simulation.seed = seed;
    p.simulation.duration_s = seconds;
    p.simulation.output_rate_hz = 1.0 / p.simulation.dt_s;
    p.state_estimator = eskf.then(|| {
        StateEstimatorParams::Eskf(EskfParams::defaults(
            sensors.imu.as_ref().unwrap(),
            sensors.position.as_ref().unwrap(),
        ))
    });
    p.sensors = sensors;
    p
}

fn both(imu: ImuParams, position: PositionSensorParams) -> SensorParams {
    SensorParams {
        imu: Some(imu),
        position: Some(position),
    }
}

fn quiet_imu() -> ImuParams {
    let mut i = ImuParams::adis16448(1000.0);
    i.gyro_noise_density_rad_s_sqrt_hz = 0.0;
    i.gyro_bias_walk_rad_s2_sqrt_hz = 0.0;
    i.accel_noise_density_m_s2_sqrt_hz = 0.0;
    i.accel_bias_walk_m_s3_sqrt_hz = 0.0;
    i
}

fn quiet_position() -> PositionSensorParams {
    PositionSensorParams {
        noise_m: 0.0,
        ..PositionSensorParams::motion_capture()
    }
}

/// The overlapping Allan deviation of `rate` (one axis, sampled every `dt_s`) at
/// averaging time `m` samples (IEEE Std 952-1997, eq. C.2 with θ the integrated rate).
fn allan_deviation(rate: &[f64], dt_s: f64, m: usize) -> f64 {
    let mut theta = Vec::with_capacity(rate.len() + 1);
    theta.push(0.0);
    for r in rate {
        theta.push(theta.last().unwrap() + r * dt_s);
    }
    let tau = m as f64 * dt_s;
    let n = theta.len();
    let sum: f64 = (0..n - 2 * m)
        .map(|k| {
            let d = theta[k + 2 * m] - 2.0 * theta[k + m] + theta[k];
            d * d
        })
        .sum();
    (sum / (2.0 * tau * tau * (n - 2 * m) as f64)).sqrt()
}

/// Over 2 000 s at 1 kHz, for three seeds, the gyroscope and the accelerometer (their
/// three axes pooled) have the Allan deviation √(σ²/τ + σ_b² τ/3) within 10 % from τ = 10 ms
/// (white noise: σ/√τ) to 10 s (the bias walk: σ_b √(τ/3), there 2.3× the white term).
#[test]
fn the_imus_allan_deviation_is_its_white_noise_then_its_bias_walk() {
    let dt = 1e-3;
    let (sigma, walk) = (0.005, 0.002);
    let p = ImuParams {
        rate_hz: 1000.0,
        gyro_noise_density_rad_s_sqrt_hz: sigma,
        gyro_bias_walk_rad_s2_sqrt_hz: walk,
        gyro_bias_rad_s: Vec3::zeros(),
        accel_noise_density_m_s2_sqrt_hz: 2.0 * sigma,
        accel_bias_walk_m_s3_sqrt_hz: 2.0 * walk,
        accel_bias_m_s2: Vec3::new(0.1, -0.2, 0.3),
    };
    let n = 2_000_000;
    for seed in [0, 1, 2] {
        let mut imu = Imu::new(&p, dt, seed);
        let mut axes: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(n)).collect();
        for _ in 0..n {
            let m = imu.measure(&Vec3::zeros(), &Vec3::zeros());
            for a in 0..3 {
                axes[a].push(m.gyro_rad_s[a]);
                axes[3 + a].push(m.accel_m_s2[a]);
            }
        }
        // The Allan variance of each sensor pooled over its three axes (independent, of
        // the same noise): three times the data behind each estimate.
        for (k, sensor) in axes.chunks(3).enumerate() {
            let (s, b) = if k == 0 {
                (sigma, walk)
            } else {
                (2.0 * sigma, 2.0 * walk)
            };
            for m in [10, 100, 1_000, 10_000] {
                let tau = m as f64 * dt;
                let expected = (s * s / tau + b * b * tau / 3.0).sqrt();
                let got = (sensor
                    .iter()
                    .map(|axis| allan_deviation(axis, dt, m).powi(2))
                    .sum::<f64>()
                    / 3.0)
                    .sqrt();
                assert!(
                    (got / expected - 1.0).abs() < 0.10,
                    "seed {seed} sensor {k} tau {tau} s: {got:e} against {expected:e}"
                );
            }
        }
    }
}

/// At a hover on the truth the accelerometer reads the specific force −g e3 (NED: up)
/// and the gyroscope zero, each to its noise over the samples.
#[test]
fn at_a_hover_the_accelerometer_reads_gravity_up_and_the_gyroscope_zero() {
    let mut imu = ImuParams::adis16448(1000.0);
    // White noise only: a walking bias would move the mean by more than the noise does.
    imu.gyro_bias_walk_rad_s2_sqrt_hz = 0.0;
    imu.accel_bias_walk_m_s3_sqrt_hz = 0.0;
    let sensors = SensorParams {
        imu: Some(imu),
        position: None,
    };
    let (summary, samples) = run_collect(&scenario(sensed_hover(sensors, false, 0, 5.0)));
    assert_eq!(summary.outcome, Outcome::Completed);
    let readings: Vec<_> = samples
        .iter()
        .filter_map(|s| s.sensing.and_then(|x| x.imu))
        .collect();
    assert_eq!(
        readings.len(),
        5000,
        "one IMU sample a step from the first step on"
    );
    let k = readings.len() as f64;
    let mean_a = readings.iter().map(|r| r.accel_m_s2).sum::<Vec3>() / k;
    let mean_g = readings.iter().map(|r| r.gyro_rad_s).sum::<Vec3>() / k;
    // Per-sample σ_a/√Δt ≈ 0.063 m/s²: 4σ of the mean of 5 000 is 3.6 mm/s²; σ_g/√Δt ≈
    // 5.4e-3 rad/s, 4σ of the mean 3.0e-4 rad/s.
    let g = presets::report_tracking().vehicle.gravity_m_s2;
    assert!(
        (mean_a - Vec3::new(0.0, 0.0, -g)).amax() < 3.6e-3,
        "{mean_a:?}"
    );
    assert!(mean_g.amax() < 3.0e-4, "{mean_g:?}");
}

/// A motion-capture sensor of σ = 1 cm at 100 Hz over 60 s: the pooled sample variance of
/// the fixes about the hover point is σ² within 5 %; with dropouts of 30 % the share of
/// fixes not renewed is 0.3 within 0.03.
#[test]
fn the_position_sensor_has_the_declared_variance_and_dropout_rate() {
    let sigma = 0.01;
    for dropout in [0.0, 0.3] {
        let sensors = SensorParams {
            imu: None,
            position: Some(PositionSensorParams {
                noise_m: sigma,
                dropout_probability: dropout,
                ..PositionSensorParams::motion_capture()
            }),
        };
        let mut parts = sensed_hover(sensors, false, 7, 60.0);
        parts.simulation.output_rate_hz = 100.0;
        let start = parts.initial.position_m;
        let (_, samples) = run_collect(&scenario(parts));
        let fixes: Vec<Vec3> = samples
            .iter()
            .skip(1)
            .map(|s| s.sensing.unwrap().fix_position_m.unwrap())
            .collect();
        assert_eq!(fixes.len(), 6000);
        let repeats = fixes.windows(2).filter(|w| w[0] == w[1]).count() as f64;
        let share = repeats / (fixes.len() - 1) as f64;
        assert!((share - dropout).abs() < 0.03, "dropout {dropout}: {share}");
        if dropout == 0.0 {
            let n = (3 * fixes.len()) as f64;
            let var = fixes
                .iter()
                .map(|f| (f - start).norm_squared())
                .sum::<f64>()
                / n;
            assert!(
                (var / (sigma * sigma) - 1.0).abs() < 0.05,
                "variance {var:e} against {:e}",
                sigma * sigma
            );
        }
    }
}

/// With no noise and a latency of 20 ms, the fix delivered at t is the true position at
/// t − 20 ms, bit for bit, along a flight.
#[test]
fn a_fix_is_delivered_its_latency_after_it_was_taken() {
    let mut parts = presets::report_tracking();
    parts.simulation.duration_s = 3.0;
    parts.sensors = SensorParams {
        imu: None,
        position: Some(PositionSensorParams {
            latency_s: 0.02,
            ..quiet_position()
        }),
    };
    let (_, samples) = run_collect(&scenario(parts));
    // Samples at 100 Hz: the latency is two rows.
    for k in 3..samples.len() {
        assert_eq!(
            samples[k].sensing.unwrap().fix_position_m.unwrap(),
            samples[k - 2].position_m,
            "row {k}"
        );
    }
}

fn imu_readings(samples: &[Sample]) -> Vec<Vec3> {
    samples
        .iter()
        .filter_map(|s| s.sensing.and_then(|x| x.imu).map(|i| i.gyro_rad_s))
        .collect()
}

/// Sensors without an estimator leave the flight as it was (the controllers get the
/// truth), one seed reruns bit for bit, two seeds differ, and a second sensor changes
/// nothing of the first one's noise.
#[test]
fn sensing_alone_changes_no_flight_and_each_sensor_has_its_own_stream() {
    let mut plain = presets::report_tracking();
    plain.simulation.duration_s = 3.0;
    let (_, base) = run_collect(&scenario(plain.clone()));
    let with = |seed: u64, sensors: SensorParams| {
        let mut p = plain.clone();
        p.simulation.seed = seed;
        p.sensors = sensors;
        run_collect(&scenario(p)).1
    };
    let imu_only = SensorParams {
        imu: Some(ImuParams::adis16448(500.0)),
        position: None,
    };
    let all = both(
        ImuParams::adis16448(500.0),
        PositionSensorParams::motion_capture(),
    );
    let a = with(0, all.clone());
    assert_eq!(a.len(), base.len());
    for (x, y) in a.iter().zip(&base) {
        assert_eq!(x.position_m, y.position_m);
        assert_eq!(x.thrust_n.to_bits(), y.thrust_n.to_bits());
    }
    assert_eq!(imu_readings(&a), imu_readings(&with(0, all.clone())));
    assert_ne!(imu_readings(&a), imu_readings(&with(1, all)));
    assert_eq!(imu_readings(&a), imu_readings(&with(0, imu_only)));
}

/// With the sensors' noise zero, at a hover the filter's estimate is the truth to 1e-9
/// (its propagation is exact there), and the controllers on it hover as on the truth.
#[test]
fn with_no_noise_the_filter_tracks_a_hover_to_1e_9() {
    let (summary, samples) = run_collect(&scenario(sensed_hover(
        both(quiet_imu(), quiet_position()),
        true,
        0,
        5.0,
    )));
    assert_eq!(summary.outcome, Outcome::Completed);
    let nav = summary.metrics.navigation.expect("the filter's metrics");
    assert!(nav.position_error_max_m < 1e-9, "{nav:?}");
    assert!(nav.velocity_error_max_m_s < 1e-9, "{nav:?}");
    assert!(nav.attitude_error_max_rad < 1e-9, "{nav:?}");
    assert!(summary.metrics.position_error_max_m < 1e-9);
    assert!(
        samples
            .iter()
            .all(|s| s.sensing.unwrap().estimate.is_some())
    );
}

/// With no noise along the report's flight the filter's error is its propagation's
/// discretisation (the IMU sampled at the step's end, held over the next): small against
/// any sensor's noise, and the flight tracks its reference as on the truth.
#[test]
fn with_no_noise_the_filter_tracks_the_report_flight() {
    let mut parts = presets::report_tracking();
    parts.simulation.duration_s = 20.0;
    parts.sensors = both(quiet_imu(), quiet_position());
    parts.state_estimator = Some(StateEstimatorParams::Eskf(EskfParams::defaults(
        &quiet_imu(),
        &quiet_position(),
    )));
    let (summary, _) = run_collect(&scenario(parts));
    let nav = summary.metrics.navigation.unwrap();
    assert!(nav.position_error_max_m < 1e-4, "{nav:?}");
    assert!(nav.velocity_error_max_m_s < 1e-3, "{nav:?}");
    assert!(nav.attitude_error_max_rad < 1e-3, "{nav:?}");
    let truth = run_collect(&scenario({
        let mut p = presets::report_tracking();
        p.simulation.duration_s = 20.0;
        p
    }))
    .0;
    assert!(
        (summary.metrics.position_error_rms_m - truth.metrics.position_error_rms_m).abs() < 1e-3,
        "{} against {}",
        summary.metrics.position_error_rms_m,
        truth.metrics.position_error_rms_m
    );
}

/// The χ² quantile by Wilson and Hilferty's approximation (accurate to < 1 % at the
/// hundreds of degrees of freedom used here).
fn chi2_quantile(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

/// Over 24 seeded hovers on the filter (the ADIS16448 at 1 kHz, motion capture at 100 Hz,
/// with and without a 20 ms latency, the covariance propagated at 250 Hz and at every IMU
/// sample), the NEES of (δp, δv, δθ) averaged over the runs lies
/// in the two-sided 95 % interval χ²(24·9)/24 at ≥ 90 % of the instants after the first
/// second, and its mean over them is within 10 % of 9 (Bar-Shalom et al. 2001, §5.4).
/// Consistency asks the truth to be drawn from the filter's prior: each run's turn-on
/// biases are drawn from it, and the start (where the vehicle is placed) is known to 0.1 mm.
#[test]
fn the_filter_is_consistent_over_seeded_runs() {
    let runs = 24;
    let (accel_sigma, gyro_sigma) = (0.05, 0.005);
    let mut draws = quadsim_core::disturbance::Normal::new(99);
    for (latency_s, prediction_rate_hz) in [(0.0, 250.0), (0.02, 250.0), (0.0, 1000.0)] {
        let mut sums: Vec<f64> = Vec::new();
        for seed in 0..runs {
            let mut imu = ImuParams::adis16448(1000.0);
            imu.accel_bias_m_s2 = Vec3::from_fn(|_, _| accel_sigma * draws.draw());
            imu.gyro_bias_rad_s = Vec3::from_fn(|_, _| gyro_sigma * draws.draw());
            let sensors = both(
                imu,
                PositionSensorParams {
                    latency_s,
                    ..PositionSensorParams::motion_capture()
                },
            );
            let mut parts = sensed_hover(sensors, true, seed, 10.0);
            parts.simulation.output_rate_hz = 20.0;
            parts.state_estimator = Some(StateEstimatorParams::Eskf(EskfParams {
                initial_position_sigma_m: 1e-4,
                initial_velocity_sigma_m_s: 1e-4,
                initial_attitude_sigma_rad: 1e-4,
                initial_accel_bias_sigma_m_s2: accel_sigma,
                initial_gyro_bias_sigma_rad_s: gyro_sigma,
                noise_scale: 1.0,
                prediction_rate_hz,
            }));
            let (summary, samples) = run_collect(&scenario(parts));
            assert_eq!(summary.outcome, Outcome::Completed);
            let nees: Vec<f64> = samples
                .iter()
                .filter(|s| s.t_s >= 1.0)
                .map(|s| s.sensing.unwrap().estimate.unwrap().bounds.unwrap().nees)
                .collect();
            if sums.is_empty() {
                sums = vec![0.0; nees.len()];
            }
            for (s, x) in sums.iter_mut().zip(nees) {
                *s += x;
            }
        }
        let m = runs as f64;
        let dof = 9.0 * m;
        let (lo, hi) = (
            chi2_quantile(dof, -1.959_964) / m,
            chi2_quantile(dof, 1.959_964) / m,
        );
        let averages: Vec<f64> = sums.iter().map(|s| s / m).collect();
        let inside = averages.iter().filter(|a| (lo..=hi).contains(*a)).count() as f64
            / averages.len() as f64;
        let mean = averages.iter().sum::<f64>() / averages.len() as f64;
        assert!(
            inside >= 0.9 && (mean / 9.0 - 1.0).abs() < 0.1,
            "latency {latency_s} s, prediction at {prediction_rate_hz} Hz: {inside:.3} inside [{lo:.2}, {hi:.2}], mean {mean:.2}"
        );
    }
}

/// A filter driven to overflow (an accelerometer bias of 1e300 m/s²) ends the run
/// `diverged` with an event naming the filter; no sample carries a non-finite number.
#[test]
fn a_filter_that_diverges_ends_the_run_naming_it() {
    let mut imu = ImuParams::adis16448(1000.0);
    imu.accel_bias_m_s2 = Vec3::new(1e300, 0.0, 0.0);
    let (summary, samples) = run_collect(&scenario(sensed_hover(
        both(imu, PositionSensorParams::motion_capture()),
        true,
        0,
        2.0,
    )));
    assert_eq!(summary.outcome, Outcome::Diverged);
    assert!(
        summary.events.iter().any(|e| matches!(
            e.kind,
            EventKind::Diverged(r) if r.starts_with("state_estimator_eskf")
        )),
        "{:?}",
        summary.events
    );
    for s in &samples {
        let e = s.sensing.unwrap().estimate.unwrap();
        assert!(
            e.position_m
                .iter()
                .chain(e.velocity_m_s.iter())
                .all(|x| x.is_finite())
        );
        assert!(s.position_m.iter().all(|x| x.is_finite()));
    }
}

/// Each sensor and estimator field is checked: rates positive and at most one a step,
/// noise non-negative, a latency a whole number of steps below the run, a dropout
/// probability in [0, 1), a filter only with both sensors.
#[test]
fn sensor_and_estimator_fields_are_checked() {
    let problems = crate::support::problems;
    let mut imu = ImuParams::adis16448(2000.0);
    imu.gyro_noise_density_rad_s_sqrt_hz = -1.0;
    let position = PositionSensorParams {
        rate_hz: 0.0,
        latency_s: 0.0105,
        dropout_probability: 1.0,
        ..PositionSensorParams::motion_capture()
    };
    let mut parts = sensed_hover(both(imu, position), false, 0, 1.0);
    parts.simulation.output_rate_hz = 100.0;
    let found = problems(parts);
    for expected in [
        (Field::Sensor(SensorField::ImuRate), Rule::RateAboveStep),
        (Field::Sensor(SensorField::GyroNoise), Rule::Negative),
        (Field::Sensor(SensorField::PositionRate), Rule::NotPositive),
        (Field::Sensor(SensorField::Latency), Rule::NotMultipleOfStep),
        (Field::Sensor(SensorField::Dropout), Rule::NotProbability),
    ] {
        assert!(found.contains(&expected), "{expected:?} not in {found:?}");
    }
    let mut parts = sensed_hover(
        both(
            ImuParams::adis16448(500.0),
            PositionSensorParams {
                latency_s: 2.0,
                ..PositionSensorParams::motion_capture()
            },
        ),
        true,
        0,
        1.0,
    );
    parts.sensors.imu = None;
    let found = problems(parts);
    assert!(found.contains(&(
        Field::StateEstimator(StateEstimatorField::Kind),
        Rule::NeedsSensors
    )));
    assert!(
        found
            .iter()
            .any(|(f, _)| *f == Field::Sensor(SensorField::Latency)),
        "{found:?}"
    );
    let mut parts = sensed_hover(
        both(
            ImuParams::adis16448(500.0),
            PositionSensorParams::motion_capture(),
        ),
        true,
        0,
        1.0,
    );
    if let Some(StateEstimatorParams::Eskf(e)) = &mut parts.state_estimator {
        e.prediction_rate_hz = 1000.0;
    }
    assert_eq!(
        problems(parts),
        [(
            Field::StateEstimator(StateEstimatorField::PredictionRate),
            Rule::AboveImuRate
        )]
    );
}

/// Yaw is barely observable at a hover from position fixes alone (only through the
/// vehicle's small tilts): with a gyroscope bias on body z the filter says so, its 3σ on
/// yaw growing past 0.1 rad, while a sensor that measures the attitude too pins yaw and
/// that bias down. Dropouts of half the fixes leave the filter tracking.
#[test]
fn attitude_fixes_hold_the_heading_that_position_fixes_cannot() {
    let run = |attitude_noise_rad: Option<f64>, dropout_probability: f64| {
        let mut imu = ImuParams::adis16448(1000.0);
        imu.gyro_bias_rad_s = Vec3::new(0.0, 0.0, 0.02);
        let position = PositionSensorParams {
            attitude_noise_rad,
            dropout_probability,
            ..PositionSensorParams::motion_capture()
        };
        let mut parts = sensed_hover(both(imu, position), true, 3, 20.0);
        parts.simulation.output_rate_hz = 10.0;
        let (summary, samples) = run_collect(&scenario(parts));
        assert_eq!(summary.outcome, Outcome::Completed);
        let last = samples.last().unwrap().sensing.unwrap().estimate.unwrap();
        (summary.metrics.navigation.unwrap(), last)
    };
    let (_, blind_last) = run(None, 0.0);
    let (seeing, seeing_last) = run(Some(0.005), 0.0);
    assert!(
        blind_last.bounds.unwrap().attitude_3sigma_rad.z > 0.1,
        "{blind_last:?}"
    );
    assert!(
        blind_last.bounds.unwrap().attitude_3sigma_rad.z > blind_last.attitude_error_rad.z.abs()
    );
    assert!(seeing.attitude_error_max_rad < 0.02, "{seeing:?}");
    assert!(
        seeing_last.bounds.unwrap().attitude_3sigma_rad.z < 0.02,
        "{seeing_last:?}"
    );
    assert!(
        seeing_last.gyro_bias_error_rad_s.z.abs() < 2e-3,
        "{:?}",
        seeing_last.gyro_bias_error_rad_s
    );
    let (dropping, _) = run(Some(0.005), 0.5);
    assert!(
        dropping.position_error_rms_m < 2.0 * seeing.position_error_rms_m,
        "{dropping:?} against {seeing:?}"
    );
}

/// The complementary filter (Mahony et al. 2008 towards attitude fixes): with no noise
/// it holds a hover's truth to 1e-9; with the ADIS16448 and motion capture (5 mm, 5 mrad)
/// it tracks the hover to the sensors' noise and learns a gyroscope bias of 0.02 rad/s on
/// z within 20 s; it needs the attitude fixes; it keeps no covariance (no bounds).
#[test]
fn the_complementary_filter_tracks_a_hover_and_learns_the_gyroscope_bias() {
    use quadsim_core::ComplementaryParams;
    let run = |imu: ImuParams, position: PositionSensorParams, seconds: f64| {
        let mut parts = sensed_hover(both(imu, position), false, 1, seconds);
        parts.simulation.output_rate_hz = 10.0;
        parts.state_estimator = Some(StateEstimatorParams::Complementary(
            ComplementaryParams::defaults(),
        ));
        let (summary, samples) = run_collect(&scenario(parts));
        assert_eq!(summary.outcome, Outcome::Completed);
        let last = samples.last().unwrap().sensing.unwrap().estimate.unwrap();
        assert!(last.bounds.is_none());
        (summary, last)
    };
    let quiet_attitude = PositionSensorParams {
        attitude_noise_rad: Some(0.0),
        ..quiet_position()
    };
    let (summary, _) = run(quiet_imu(), quiet_attitude, 5.0);
    let nav = summary.metrics.navigation.unwrap();
    assert!(
        nav.position_error_max_m < 1e-9 && nav.attitude_error_max_rad < 1e-9,
        "{nav:?}"
    );
    assert!(nav.nees_mean.is_nan(), "no covariance, no NEES");

    let mut imu = ImuParams::adis16448(1000.0);
    imu.gyro_bias_rad_s = Vec3::new(0.0, 0.0, 0.02);
    let mocap = PositionSensorParams {
        attitude_noise_rad: Some(0.005),
        ..PositionSensorParams::motion_capture()
    };
    let (summary, last) = run(imu.clone(), mocap, 20.0);
    let nav = summary.metrics.navigation.unwrap();
    assert!(nav.position_error_rms_m < 0.01, "{nav:?}");
    assert!(nav.attitude_error_rms_rad < 0.02, "{nav:?}");
    assert!(last.gyro_bias_error_rad_s.z.abs() < 2e-3, "{last:?}");

    let mut parts = sensed_hover(
        both(imu, PositionSensorParams::motion_capture()),
        false,
        1,
        1.0,
    );
    parts.state_estimator = Some(StateEstimatorParams::Complementary(
        ComplementaryParams::defaults(),
    ));
    let e = Scenario::new(parts, &ResourceLimits::default()).unwrap_err();
    assert_eq!(
        e.problems
            .iter()
            .map(|p| (p.field, p.rule.clone()))
            .collect::<Vec<_>>(),
        [(
            Field::StateEstimator(StateEstimatorField::Kind),
            Rule::NeedsAttitudeFixes
        )]
    );
}
