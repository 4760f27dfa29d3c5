//! Rotors: the mixer's signs in FRD, mixer ∘ allocation = identity inside the speed
//! limits (property), the X layout's hover speed √(mg / (4 k_f)), the documented order in
//! which a saturated demand is given up (yaw, then thrust, then roll and pitch together),
//! speeds always within their limits, layouts that cannot make every axis rejected, and
//! the motors' first-order lag (63 % of a step at its rise or fall time constant, and the
//! exact solution composing over sub-steps).

use proptest::prelude::*;
use quadsim_core::math::{Mat, Vec3};
use quadsim_core::rotor::{
    Allocation, Layout, MAX_ROTORS, Mixer, MotorLag, Rotor, RotorParams, Spin,
};

/// A Hummingbird-sized vehicle (0.17 m arms; k_f, k_m of the order RotorPy publishes):
/// 12.5 N per rotor at 1 500 rad/s.
fn params(layout: Layout) -> RotorParams {
    RotorParams {
        rotors: layout.rotors(0.17).to_vec(),
        thrust_coefficient_n_s2: 5.57e-6,
        moment_coefficient_nm_s2: 1.36e-7,
        speed_min_rad_s: 0.0,
        speed_max_rad_s: 1500.0,
    }
}

fn mixer(layout: Layout) -> Mixer {
    Mixer::new(&params(layout)).unwrap()
}

/// f = M⁻¹ u for the four rotors of `p`, from the module doc's mixer written out
/// here (rows: thrust, τ_x = −Σ y f, τ_y = Σ x f, τ_z = Σ s (k_m/k_f) f).
fn forces_of(p: &RotorParams) -> Mat<4, 4> {
    let ratio = p.moment_coefficient_nm_s2 / p.thrust_coefficient_n_s2;
    let m = Mat::<4, 4>::from_fn(|row, i| {
        let r = &p.rotors[i];
        match row {
            0 => 1.0,
            1 => -r.position_m.y,
            2 => r.position_m.x,
            _ => r.spin.yaw_sign() * ratio,
        }
    });
    m.try_inverse().unwrap()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + b.abs())
}

/// Some rotor at a speed limit, compared in thrust (ω²): near ω = 0 a rounding-level
/// thrust is a visible speed (√(1e-15 N / k_f) ≈ 1e-5 rad/s).
fn at_a_limit(a: &Allocation, p: &RotorParams) -> bool {
    let scale = 1e-9 * p.speed_max_rad_s * p.speed_max_rad_s;
    a.speeds_rad_s[..p.rotors.len()].iter().any(|w| {
        (w * w - p.speed_max_rad_s * p.speed_max_rad_s).abs() < scale
            || (w * w - p.speed_min_rad_s * p.speed_min_rad_s).abs() < scale
    })
}

/// Speeding up one rotor turns the body as FRD says: the X layout's front-right
/// (counter-clockwise) rotor rolls left (τ_x < 0), pitches up (τ_y > 0) and yaws right
/// (τ_z > 0).
#[test]
fn the_mixer_turns_the_body_as_frd_says() {
    let m = mixer(Layout::X);
    let mut w = [0.0; MAX_ROTORS];
    w[0] = 1000.0;
    let (thrust, tau) = m.wrench(&w);
    assert!(close(thrust, 5.57));
    let arm = 0.17 * std::f64::consts::FRAC_1_SQRT_2;
    assert!(close(tau.x, -arm * 5.57) && close(tau.y, arm * 5.57));
    assert!(close(tau.z, 0.136), "{tau}");
}

#[test]
fn the_x_layout_hovers_at_the_square_root_of_mg_over_4_kf() {
    let m = mixer(Layout::X);
    let weight_n = 0.5 * 9.81;
    let a = m.allocate(weight_n, &Vec3::zeros());
    let hover = (weight_n / (4.0 * 5.57e-6)).sqrt();
    for w in &a.speeds_rad_s[..4] {
        assert!((w - hover).abs() < 1e-9 * hover, "{w} vs {hover}");
    }
    assert!(a.speeds_rad_s[4..].iter().all(|w| *w == 0.0));
    assert!(!a.saturated);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// Inside the limits the allocation is exact: its speeds give back the demand.
    #[test]
    fn mixer_after_allocation_is_the_identity_inside_the_limits(
        plus in any::<bool>(),
        thrust in 12.0..36.0f64,
        tx in -0.5..0.5f64, ty in -0.5..0.5f64, tz in -0.05..0.05f64,
    ) {
        let m = mixer(if plus { Layout::Plus } else { Layout::X });
        let tau = Vec3::new(tx, ty, tz);
        let a = m.allocate(thrust, &tau);
        prop_assert!(!a.saturated);
        prop_assert!(close(a.thrust_n, thrust), "{} vs {thrust}", a.thrust_n);
        for i in 0..3 {
            prop_assert!((a.torque_body_nm[i] - tau[i]).abs() < 1e-9, "{} vs {tau}", a.torque_body_nm);
        }
    }

    /// The order is kept against a brute-force search of the X layout's (thrust, yaw
    /// share) plane: when roll and pitch are delivered, no thrust nearer the demand could
    /// have delivered them with any share of the yaw, and the yaw delivered is the most
    /// that thrust allows.
    #[test]
    fn a_saturated_demand_gives_up_thrust_and_yaw_no_more_than_it_must(
        thrust in 0.0..60.0f64,
        tx in -2.0..2.0f64, ty in -2.0..2.0f64, tz in -0.6..0.6f64,
    ) {
        let p = params(Layout::X);
        let m = Mixer::new(&p).unwrap();
        let a = m.allocate(thrust, &Vec3::new(tx, ty, tz));
        let kept = (a.torque_body_nm.x - tx).abs() < 1e-9 && (a.torque_body_nm.y - ty).abs() < 1e-9;
        prop_assume!(a.saturated && kept);
        let forces = forces_of(&p);
        let f_max = 5.57e-6 * 1500.0 * 1500.0;
        let fits = |t: f64, yaw: f64| {
            let f = forces * nalgebra::Vector4::new(t, tx, ty, yaw);
            f.iter().all(|x| *x >= -1e-9 && *x <= f_max + 1e-9)
        };
        let gap = (a.thrust_n - thrust).abs();
        for k in 0..=200 {
            let yaw = tz * f64::from(k) / 200.0;
            for j in 1..=50 {
                // Thrusts strictly nearer the demand than the one delivered.
                let t = a.thrust_n + (thrust - a.thrust_n) * f64::from(j) / 50.0;
                prop_assert!(
                    (t - thrust).abs() > gap - 1e-6 || !fits(t, yaw),
                    "thrust {t} with yaw {yaw} fits, but {} was delivered", a.thrust_n
                );
            }
        }
        let more = a.torque_body_nm.z + 1e-6 * tz.signum();
        prop_assert!(
            a.torque_body_nm.z.abs() >= tz.abs() - 1e-9 || !fits(a.thrust_n, more),
            "more yaw fits at the delivered thrust"
        );
    }

    /// Whatever is asked, every speed stays within its limits, and a demand that is
    /// met in full is not called saturated.
    #[test]
    fn speeds_stay_within_their_limits(
        plus in any::<bool>(),
        thrust in -20.0..80.0f64,
        tx in -6.0..6.0f64, ty in -6.0..6.0f64, tz in -2.0..2.0f64,
    ) {
        let p = params(if plus { Layout::Plus } else { Layout::X });
        let m = Mixer::new(&p).unwrap();
        let tau = Vec3::new(tx, ty, tz);
        let a = m.allocate(thrust, &tau);
        for w in &a.speeds_rad_s[..4] {
            prop_assert!(*w >= p.speed_min_rad_s && *w <= p.speed_max_rad_s, "{w}");
        }
        if !a.saturated {
            prop_assert!(close(a.thrust_n, thrust));
            prop_assert!((a.torque_body_nm - tau).norm() < 1e-9);
        } else {
            prop_assert!(at_a_limit(&a, &p), "a saturated allocation uses a limit");
        }
    }
}

/// Too much yaw: thrust, roll and pitch are delivered exactly, yaw as far as the limits
/// allow (same sign, less, with a rotor at its limit).
#[test]
fn yaw_is_given_up_first() {
    let p = params(Layout::X);
    let m = Mixer::new(&p).unwrap();
    let demand = Vec3::new(0.2, -0.1, 1.0);
    let a = m.allocate(20.0, &demand);
    assert!(a.saturated);
    assert!(close(a.thrust_n, 20.0));
    assert!(close(a.torque_body_nm.x, 0.2) && close(a.torque_body_nm.y, -0.1));
    assert!(
        a.torque_body_nm.z > 0.0 && a.torque_body_nm.z < 1.0,
        "{}",
        a.torque_body_nm
    );
    assert!(at_a_limit(&a, &p));
}

/// Thrust near the maximum with a roll demand: roll and pitch are kept, the thrust is
/// lowered just enough, and yaw is restored as far as the room left allows.
#[test]
fn thrust_is_given_up_before_roll_and_pitch() {
    let p = params(Layout::X);
    let m = Mixer::new(&p).unwrap();
    let f_max = 5.57e-6 * 1500.0 * 1500.0;
    let demand = Vec3::new(0.6, 0.0, 0.01);
    let a = m.allocate(4.0 * f_max * 0.99, &demand);
    assert!(a.saturated);
    assert!(close(a.torque_body_nm.x, 0.6) && a.torque_body_nm.y.abs() < 1e-9);
    let arm = 0.17 * std::f64::consts::FRAC_1_SQRT_2;
    // Two rotors at f_max, two at f_max − τ_x/(2·arm): the largest thrust that rolls so.
    let most = 4.0 * f_max - 0.6 / arm;
    assert!(a.thrust_n < 4.0 * f_max * 0.99 && a.thrust_n <= most + 1e-9);
    assert!(a.thrust_n > most - 0.05, "{} vs {most}", a.thrust_n);
    assert!(at_a_limit(&a, &p));
}

/// A roll and pitch no thrust can deliver: they are scaled together (their ratio kept),
/// yaw is dropped, and every speed is within its limits.
#[test]
fn roll_and_pitch_are_scaled_last_keeping_their_direction() {
    let p = params(Layout::X);
    let m = Mixer::new(&p).unwrap();
    let a = m.allocate(25.0, &Vec3::new(5.0, 3.0, 0.5));
    assert!(a.saturated);
    let t = a.torque_body_nm;
    assert!(t.x > 0.0 && t.x < 5.0);
    assert!((t.y / t.x - 0.6).abs() < 1e-9, "{t}");
    assert!(t.z.abs() < 1e-9, "{t}");
    assert!(at_a_limit(&a, &p));
    // The largest such roll-pitch: the two rotors that roll right at f_max and the two
    // that roll left at zero gives τ = (2·arm·f_max, ...) on the demand's line.
    let arm = 0.17 * std::f64::consts::FRAC_1_SQRT_2;
    let f_max = 5.57e-6 * 1500.0 * 1500.0;
    assert!(t.x + t.y <= 2.0 * arm * f_max + 1e-9);
}

#[test]
fn a_layout_that_cannot_make_every_axis_has_no_mixer() {
    let line = RotorParams {
        rotors: (0..4)
            .map(|i| Rotor {
                position_m: Vec3::new(f64::from(i) - 1.5, 0.0, 0.0),
                spin: if i % 2 == 0 {
                    Spin::Clockwise
                } else {
                    Spin::CounterClockwise
                },
            })
            .collect(),
        ..params(Layout::X)
    };
    assert!(
        Mixer::new(&line).is_none(),
        "no roll from rotors on the x axis"
    );
    let mut same = params(Layout::X);
    for r in &mut same.rotors {
        r.spin = Spin::Clockwise;
    }
    assert!(
        Mixer::new(&same).is_none(),
        "no yaw when every rotor spins one way"
    );
    let mut three = params(Layout::X);
    three.rotors.pop();
    assert!(Mixer::new(&three).is_none());
    let mut no_moment = params(Layout::X);
    no_moment.moment_coefficient_nm_s2 = 0.0;
    assert!(Mixer::new(&no_moment).is_none());
    let mut inverted = params(Layout::X);
    inverted.speed_max_rad_s = 0.0;
    assert!(Mixer::new(&inverted).is_none());
    // Six rotors at 60° with alternating spins: the least-squares split is exact.
    let hexa = RotorParams {
        rotors: (0..6)
            .map(|i| {
                let a = std::f64::consts::FRAC_PI_3 * f64::from(i);
                Rotor {
                    position_m: Vec3::new(0.2 * a.cos(), 0.2 * a.sin(), 0.0),
                    spin: if i % 2 == 0 {
                        Spin::Clockwise
                    } else {
                        Spin::CounterClockwise
                    },
                }
            })
            .collect(),
        ..params(Layout::X)
    };
    let m = Mixer::new(&hexa).unwrap();
    assert_eq!(m.rotor_count(), 6);
    let a = m.allocate(30.0, &Vec3::new(0.3, -0.2, 0.05));
    assert!(!a.saturated && close(a.thrust_n, 30.0));
    assert!((a.torque_body_nm - Vec3::new(0.3, -0.2, 0.05)).norm() < 1e-9);
}

/// A step in command reaches 63.2 % (1 − 1/e) at the rise time constant going up and at
/// the fall one going down; split into sub-steps the exact solution gives the same speed;
/// zero time constants are no lag.
#[test]
fn a_motor_step_reaches_63_percent_at_its_time_constant() {
    let lag = MotorLag {
        rise_s: 0.0125,
        fall_s: 0.025,
    };
    let up = lag.speed_after(100.0, 600.0, 0.0125);
    assert!(
        (up - (100.0 + 500.0 * (1.0 - (-1.0f64).exp()))).abs() < 1e-9,
        "{up}"
    );
    assert!(((up - 100.0) / 500.0 - 0.632).abs() < 1e-3);
    let down = lag.speed_after(600.0, 100.0, 0.025);
    assert!(((600.0 - down) / 500.0 - 0.632).abs() < 1e-3, "{down}");
    // Ten sub-steps of 2.5 ms compose to one of 25 ms.
    let mut w = 100.0;
    for _ in 0..10 {
        w = lag.speed_after(w, 600.0, 0.0025);
    }
    assert!((w - lag.speed_after(100.0, 600.0, 0.025)).abs() < 1e-9);
    // Never past the command.
    assert!(lag.speed_after(100.0, 600.0, 10.0) <= 600.0);
    let ideal = MotorLag {
        rise_s: 0.0,
        fall_s: 0.0,
    };
    assert_eq!(
        ideal.speed_after(100.0, 600.0, 1e-3).to_bits(),
        600.0f64.to_bits()
    );
}
