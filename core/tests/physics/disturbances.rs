//! Disturbance tests: drag (zero at zero airspeed, the analytic hover tilt in a steady
//! wind, dissipation), the 1-cosine gust sample by sample, Dryden turbulence's variance,
//! lag-one correlation and Welch spectrum against MIL-F-8785C's, its determinism, and the
//! wrench profiles' shapes and frames.

use proptest::prelude::*;
use quadsim_core::disturbance::{DRYDEN_MIN_AIRSPEED_M_S, DrydenParams, Gust, Turbulence};
use quadsim_core::integrate::{Integrator, step};
use quadsim_core::math::*;
use quadsim_core::presets;
use quadsim_core::*;

use crate::support::{hover_at_start, run_collect, scenario};

fn random_rotation(a: [f64; 3]) -> Mat3 {
    exp_so3(&Vec3::from(a))
}

proptest! {
    /// Drag acts on the air's velocity relative to the vehicle: moving with the wind, any
    /// attitude, there is none.
    #[test]
    fn zero_relative_airspeed_gives_zero_drag(
        a in proptest::array::uniform3(-3.0f64..3.0),
        w in proptest::array::uniform3(-20.0f64..20.0),
        d in proptest::array::uniform3(0.0f64..2.0),
        c in proptest::array::uniform3(0.0f64..2.0),
    ) {
        let drag = Drag { linear_n_s_m: Vec3::from(d), quadratic_n_s2_m2: Vec3::from(c) };
        let r = random_rotation(a);
        prop_assert_eq!(drag.force_world_n(&r, &Vec3::zeros()), Vec3::zeros());
        // And it always opposes the relative airspeed.
        let f = drag.force_world_n(&r, &Vec3::from(w));
        prop_assert!(f.dot(&Vec3::from(w)) <= 1e-12);
    }
}

/// A hovering vehicle with isotropic linear drag d in a steady horizontal wind w must lean
/// into it: at rest the drag is d w, so the thrust is (m g e3 − d w)'s opposite, tilted by
/// atan(d‖w‖ / (m g)) and of size √((m g)² + (d‖w‖)²), whatever the controller.
#[test]
fn a_steady_wind_with_drag_settles_the_hover_at_the_analytic_tilt() {
    let d = 0.4;
    let wind = Vec3::new(6.0, -3.0, 0.0);
    for controller in [
        presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        presets::geometric_report(),
    ] {
        let mut spec = hover_at_start(controller);
        spec.vehicle.drag.linear_n_s_m = Vec3::repeat(d);
        spec.disturbances.wind.mean_m_s = wind;
        spec.simulation.duration_s = 20.0;
        let (summary, samples) = run_collect(&scenario(spec.clone()));
        assert_eq!(summary.outcome, Outcome::Completed);
        let last = samples.last().unwrap();
        let m_g = spec.vehicle.mass_kg * spec.vehicle.gravity_m_s2;
        let tilt_expected = (d * wind.norm() / m_g).atan();
        let r = rotation_from_quaternion(&last.quaternion_wxyz);
        let thrust_axis_up = -(r * E3);
        let tilt = thrust_axis_up.dot(&-E3).acos();
        assert!(
            last.velocity_m_s.norm() < 1e-9,
            "still moving: {}",
            last.velocity_m_s
        );
        assert!(
            (tilt - tilt_expected).abs() < 1e-9,
            "tilt {tilt} vs analytic {tilt_expected}"
        );
        let thrust_expected = (m_g * m_g + (d * wind.norm()).powi(2)).sqrt();
        assert!((last.thrust_n - thrust_expected).abs() < 1e-8);
        // The vehicle leans toward the wind: the thrust's horizontal part opposes the drag.
        let drag = last.external.unwrap().drag_world_n;
        assert!((drag - wind * d).norm() < 1e-8, "drag {drag}");
        assert!(thrust_axis_up.xy().dot(&wind.xy()) < 0.0);
    }
}

/// With no thrust and no torque, drag only removes energy: E = ½ m v² + ½ ωᵀ I ω − m g z
/// (NED: −z is the altitude) never grows, step by step, and falls in all.
#[test]
fn drag_dissipates_energy_without_input() {
    let mut vehicle = Vehicle::report_course_model();
    vehicle.drag = Drag {
        linear_n_s_m: Vec3::new(0.3, 0.2, 0.5),
        quadratic_n_s2_m2: Vec3::new(0.05, 0.08, 0.02),
    };
    let env = Environment::new(&Disturbances::default(), &vehicle.drag, 1e-3, 0);
    let energy = |s: &State| {
        dynamics::kinetic_energy_j(&vehicle, s)
            - vehicle.mass_kg * vehicle.gravity_m_s2 * s.position_m.z
    };
    let mut s = State {
        position_m: Vec3::new(0.0, 0.0, -50.0),
        velocity_m_s: Vec3::new(8.0, -3.0, -4.0),
        r_body_to_world: rotation_from_euler_zyx(&Vec3::new(0.4, -0.3, 1.0)),
        omega_body_rad_s: Vec3::new(0.5, -0.2, 0.3),
    };
    let idle = Command {
        thrust_n: 0.0,
        torque_body_nm: Vec3::zeros(),
    };
    let e0 = energy(&s);
    let mut previous = e0;
    for n in 0..5000 {
        let t = n as f64 * 1e-3;
        s = step(Integrator::Rk4, &vehicle, &s, &idle, 1e-3, |h, st| {
            env.at(t + h, st).wrench()
        });
        let e = energy(&s);
        assert!(
            e <= previous + 1e-9,
            "energy grew at step {n}: {previous} → {e}"
        );
        previous = e;
    }
    assert!(previous < e0 - 10.0, "energy {e0} → {previous}");
}

/// The gust's samples are (A/2)(1 − cos(2π (t − t₀)/L)) inside [t₀, t₀ + L] and zero
/// outside, at every output sample; its peak is A at t₀ + L/2.
#[test]
fn the_one_minus_cosine_gust_is_reproduced_sample_by_sample() {
    let gust = Gust {
        start_s: 2.0,
        length_s: 3.0,
        amplitude_m_s: Vec3::new(4.0, -2.0, 1.0),
    };
    let mut spec = presets::report_tracking();
    spec.disturbances.wind.gusts = vec![gust];
    spec.vehicle.drag.linear_n_s_m = Vec3::repeat(0.1);
    spec.simulation.duration_s = 8.0;
    let (_, samples) = run_collect(&scenario(spec));
    let mut inside = 0;
    for s in &samples {
        let w = s.external.unwrap().wind_m_s;
        let t = s.t_s;
        let expected = if (2.0..=5.0).contains(&t) {
            inside += 1;
            gust.amplitude_m_s * 0.5 * (1.0 - (2.0 * std::f64::consts::PI * (t - 2.0) / 3.0).cos())
        } else {
            Vec3::zeros()
        };
        assert!((w - expected).norm() < 1e-12, "t {t}: {w} vs {expected}");
    }
    assert_eq!(inside, 301, "samples every 10 ms over 3 s, both ends");
    assert!((gust.at(3.5) - gust.amplitude_m_s).norm() < 1e-15);
    assert_eq!(gust.at(1.999_999), Vec3::zeros());
    assert_eq!(gust.at(5.000_001), Vec3::zeros());
    assert!(gust.at(2.000_001).norm() < 1e-9 && gust.at(4.999_999).norm() < 1e-9);
}

fn dryden() -> (DrydenParams, Vec3) {
    (
        DrydenParams {
            w20_m_s: 15.4,
            altitude_m: 5.0,
            airspeed_m_s: None,
        },
        Vec3::new(8.0, 6.0, 0.0),
    )
}

/// Draws `n` samples of the turbulence in (u, v, w) axes.
fn turbulence_series(dt_s: f64, n: usize, seed: u64) -> [Vec<f64>; 3] {
    let (p, mean) = dryden();
    let mut t = Turbulence::new(&p, &mean, dt_s, seed);
    let mut out: [Vec<f64>; 3] = std::array::from_fn(|_| Vec::with_capacity(n));
    for _ in 0..n {
        let c = t.components_m_s();
        for i in 0..3 {
            out[i].push(c[i]);
        }
        t.advance();
    }
    out
}

/// Over 40 000 s the turbulence's variance is σ² within sampling error (four standard
/// errors of a sample variance whose correlation time is at most L_u/V), its lag-one
/// correlation is exactly the forming filter's (the discretisation is exact), and the
/// intensities and scale lengths are MIL-F-8785C's at 5 m.
#[test]
fn dryden_variance_and_correlation_match_the_specification() {
    let (p, mean) = dryden();
    let v = p.airspeed(&mean);
    assert!((v - 10.0).abs() < 1e-15);
    // MIL-F-8785C at h = 16.4 ft, W₂₀ = 30 kt: L_w = h, L_u = h/(0.177 + 0.000823 h)^1.2.
    let h_ft: f64 = 5.0 / 0.3048;
    let l_u_ft = h_ft / (0.177 + 0.000823 * h_ft).powf(1.2);
    let sigma = p.intensities_m_s();
    assert!((p.scale_lengths_m().x - l_u_ft * 0.3048).abs() < 1e-12);
    assert!((p.scale_lengths_m().z - 5.0).abs() < 1e-12);
    assert!((sigma.z - 1.54).abs() < 1e-12);
    assert!((sigma.x - 1.54 / (0.177 + 0.000823 * h_ft).powf(0.4)).abs() < 1e-12);

    let dt = 0.02;
    let n = 2_000_000;
    let series = turbulence_series(dt, n, 7);
    let t_total = n as f64 * dt;
    let t_corr = p.scale_lengths_m().x / v;
    let se = (2.0 * t_corr / t_total).sqrt();
    for axis in 0..3 {
        let x = &series[axis];
        let mean = x.iter().sum::<f64>() / n as f64;
        let var = x.iter().map(|a| (a - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        let rel = var / sigma[axis].powi(2) - 1.0;
        assert!(
            rel.abs() < 4.0 * se,
            "axis {axis}: variance off by {rel:.4} (se {se:.4})"
        );
        assert!(
            mean.abs() < 4.0 * sigma[axis] * se,
            "axis {axis}: mean {mean}"
        );
    }
    // u is first-order Gauss–Markov: its lag-one correlation is e^{−V dt / L_u}.
    let u = &series[0];
    let c0: f64 = u.iter().map(|a| a * a).sum();
    let c1: f64 = u.windows(2).map(|w| w[0] * w[1]).sum();
    let rho = c1 / c0;
    let expected = (-v * dt / p.scale_lengths_m().x).exp();
    assert!((rho - expected).abs() < 2e-3, "lag-one {rho} vs {expected}");
}

/// Welch's estimate (Hann window, 4096-sample segments, half overlap) follows the analytic
/// one-sided Dryden spectra, aliases included, within ±15 % in every tested bin (≈ 4.5
/// standard errors of an average of ≈ 975 segments) and ±3 % in the mean of the log ratio.
#[test]
fn dryden_power_spectrum_follows_the_analytic_psd() {
    let (p, mean) = dryden();
    let v = p.airspeed(&mean);
    let dt = 0.02;
    let n = 2_000_000;
    let series = turbulence_series(dt, n, 11);
    let seg = 4096;
    let window: Vec<f64> = (0..seg)
        .map(|i| 0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / seg as f64).cos())
        .collect();
    let w2: f64 = window.iter().map(|w| w * w).sum();
    let bins = [2usize, 3, 5, 8, 12, 20, 32, 50, 80, 128, 200, 320, 410];
    let fs = 1.0 / dt;
    for (axis, x) in series.iter().enumerate() {
        let mut psd = vec![0.0; bins.len()];
        let mut segments = 0;
        let mut start = 0;
        while start + seg <= n {
            for (b, &k) in bins.iter().enumerate() {
                let (mut re, mut im) = (0.0, 0.0);
                let omega = 2.0 * std::f64::consts::PI * k as f64 / seg as f64;
                for i in 0..seg {
                    let (s, c) = (omega * i as f64).sin_cos();
                    let xw = x[start + i] * window[i];
                    re += xw * c;
                    im -= xw * s;
                }
                psd[b] += 2.0 * dt / w2 * (re * re + im * im);
            }
            segments += 1;
            start += seg / 2;
        }
        let mut log_sum = 0.0;
        for (b, &k) in bins.iter().enumerate() {
            let f = k as f64 / (seg as f64 * dt);
            let estimated = psd[b] / segments as f64;
            // The sampled process's spectrum folds the continuous one about multiples of fs.
            let analytic: f64 = (-20..=20)
                .map(|m: i32| p.psd(axis, (f + f64::from(m) * fs).abs(), v))
                .sum();
            let ratio = estimated / analytic;
            assert!(
                (ratio - 1.0).abs() < 0.15,
                "axis {axis}, {f:.3} Hz: Welch {estimated:.4e} vs Dryden {analytic:.4e}"
            );
            log_sum += ratio.ln();
        }
        let mean_log = log_sum / bins.len() as f64;
        assert!(
            mean_log.abs() < 0.03,
            "axis {axis}: mean log ratio {mean_log}"
        );
    }
}

/// The same seed gives the same turbulence, bit for bit; another seed another one; the
/// airspeed floor holds without a mean wind.
#[test]
fn dryden_turbulence_is_seeded_and_deterministic() {
    let a = turbulence_series(0.01, 5000, 3);
    let b = turbulence_series(0.01, 5000, 3);
    let c = turbulence_series(0.01, 5000, 4);
    assert_eq!(a, b);
    assert_ne!(a[0], c[0]);
    let (p, _) = dryden();
    assert!((p.airspeed(&Vec3::zeros()) - DRYDEN_MIN_AIRSPEED_M_S).abs() < 1e-15);
    // Whole runs too, with the wind and drag columns.
    let mut spec = presets::report_tracking();
    spec.disturbances.wind.turbulence = Some(p);
    spec.vehicle.drag.linear_n_s_m = Vec3::repeat(0.3);
    spec.simulation.duration_s = 5.0;
    spec.simulation.seed = 42;
    let (s1, x1) = run_collect(&scenario(spec.clone()));
    let (s2, x2) = run_collect(&scenario(spec.clone()));
    assert_eq!(s1, s2);
    assert_eq!(x1, x2);
    spec.simulation.seed = 43;
    let (_, x3) = run_collect(&scenario(spec));
    assert_ne!(x1.last().unwrap().position_m, x3.last().unwrap().position_m);
}

/// Each profile's shape in time, and the frames: a body-frame force enters the world as
/// R f, a world-frame torque the body as Rᵀ τ.
#[test]
fn wrench_profiles_have_their_shapes_and_frames() {
    let f = Vec3::new(1.0, -2.0, 0.5);
    let tau = Vec3::new(0.1, 0.0, -0.3);
    let step_p = WrenchProfile {
        force_n: f,
        torque_nm: tau,
        frame: Frame::World,
        profile: Profile::Step {
            on_s: 1.0,
            off_s: 2.0,
        },
    };
    assert_eq!(step_p.at(0.999).0, Vec3::zeros());
    assert_eq!(step_p.at(1.0).0, f);
    assert_eq!(step_p.at(1.999).1, tau);
    assert_eq!(step_p.at(2.0).0, Vec3::zeros());
    let ramp = WrenchProfile {
        profile: Profile::Ramp {
            start_s: 1.0,
            end_s: 3.0,
        },
        ..step_p
    };
    assert_eq!(ramp.at(1.0).0, Vec3::zeros());
    assert!((ramp.at(1.5).0 - f * 0.25).norm() < 1e-15);
    assert_eq!(ramp.at(3.5).0, f);
    let sine = WrenchProfile {
        profile: Profile::Sinusoid {
            frequency_hz: Vec3::new(0.5, 1.0, 0.0),
            phase_rad: Vec3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
        },
        ..step_p
    };
    let (fs, _) = sine.at(0.5);
    assert!((fs - Vec3::new(f.x * (0.5f64 * std::f64::consts::PI).sin(), 0.0, f.z)).norm() < 1e-12);

    let d = Disturbances {
        wrenches: vec![
            WrenchProfile::constant(Frame::Body, f, Vec3::zeros()),
            WrenchProfile::constant(Frame::World, Vec3::zeros(), tau),
        ],
        ..Disturbances::default()
    };
    let env = Environment::new(&d, &Drag::default(), 1e-3, 0);
    let r = rotation_from_euler_zyx(&Vec3::new(0.3, -0.2, 1.1));
    let s = State {
        r_body_to_world: r,
        ..State::at_rest(Vec3::zeros(), Vec3::zeros())
    };
    let e = env.at(0.0, &s);
    assert!((e.force_world_n - r * f).norm() < 1e-15);
    assert!((e.torque_body_nm - r.transpose() * tau).norm() < 1e-15);
}

/// A scenario with no disturbance samples no disturbance columns; a wind without drag
/// changes nothing, bit for bit.
#[test]
fn an_undisturbed_run_is_the_ideal_model_bit_for_bit() {
    let spec = presets::report_tracking();
    let (s_ideal, x_ideal) = run_collect(&scenario(spec.clone()));
    assert!(
        x_ideal
            .iter()
            .all(|s| s.external.is_none() && s.estimate.is_none())
    );
    let mut zero_drag = spec.clone();
    zero_drag.vehicle.drag = Drag::default();
    zero_drag.disturbances.wind.mean_m_s = Vec3::new(5.0, 0.0, 0.0); // no drag: no effect
    let (s_wind, x_wind) = run_collect(&scenario(zero_drag));
    assert_eq!(s_ideal, s_wind);
    for (a, b) in x_ideal.iter().zip(&x_wind) {
        assert_eq!(a.position_m, b.position_m);
        assert_eq!(a.torque_nm, b.torque_nm);
    }
}
