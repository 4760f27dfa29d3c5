//! Planner tests: polynomial boundary conditions and derivatives, obstacle distance
//! gradients, the APF force as the gradient of its potential, the exact jerk and snap of
//! the filtered field, the report's discrete EMA (its law and its first-order convergence
//! to the continuous filter), and the k-d tree against brute force.
#![allow(
    clippy::float_cmp,
    reason = "boundary values of the polynomial and the k-d tree's distances are exact by construction"
)]

use std::sync::Arc;

use proptest::prelude::*;
use quadsim_core::jet::V3;
use quadsim_core::math::Vec3;
use quadsim_core::plan::*;
use quadsim_core::presets;
use quadsim_core::world::{KdTree, Shape, sample_count, sample_surface};

fn rest_to_rest() -> RestToRest {
    RestToRest {
        start_m: Vec3::new(1.0, -1.0, -5.0),
        goal_m: Vec3::new(6.0, -4.0, -7.0),
        start_yaw_rad: 0.0,
        goal_yaw_rad: std::f64::consts::FRAC_PI_4,
        start_time_s: 2.0,
        arrival_time_s: 20.0,
    }
}

#[test]
fn poly7_meets_its_boundary_conditions() {
    // Each piece from its start: at 0 the polynomial, snap included (σ'''' = 840); at 1 the
    // goal's hold, whose values the polynomial meets there but for the snap (−840).
    assert_eq!(poly7_basis(0.0), [0.0, 0.0, 0.0, 0.0, 840.0]);
    assert_eq!(poly7_basis(-1e-12), [0.0; 5]);
    assert_eq!(poly7_basis(1.0), [1.0, 0.0, 0.0, 0.0, 0.0]);
    let before_end = poly7_basis(1.0 - 1e-9);
    assert!((before_end[4] + 840.0).abs() < 1e-4, "{before_end:?}");
    // The polynomial itself (not the clamp) at the ends: σ(1) = 1, σ'(1) = σ''(1) = σ'''(1) = 0.
    let s = 1.0 - 1e-9;
    let b = poly7_basis(s);
    assert!(
        (b[0] - 1.0).abs() < 1e-12 && b[1].abs() < 1e-12 && b[2].abs() < 1e-6 && b[3].abs() < 1e-4
    );
    let p = rest_to_rest();
    // The reference's snap at the start of the motion is the polynomial's, 840·Δp/T⁴.
    let at_start = p.reference(p.start_time_s);
    let expected = (p.goal_m - p.start_m) * 840.0 / p.arrival_time_s.powi(4);
    assert!(
        (at_start.snap_m_s4 - expected).norm() <= 1e-15 * expected.norm(),
        "{:?}",
        at_start.snap_m_s4
    );
    assert_eq!(at_start.velocity_m_s, Vec3::zeros());
    let start = p.reference(0.0);
    let end = p.reference(30.0);
    assert_eq!(start.position_m, p.start_m);
    assert_eq!(end.position_m, p.goal_m);
    assert!((end.yaw_rad - p.goal_yaw_rad).abs() < 1e-15);
    assert_eq!(end.velocity_m_s, Vec3::zeros());
    // Symmetric profile: half way at mid-time.
    let mid = p.reference(12.0);
    assert!((mid.position_m - (p.start_m + p.goal_m) * 0.5).norm() < 1e-12);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Each derivative of the reference against a central difference of the one below.
    #[test]
    fn poly7_derivatives_match_finite_differences(t in 2.5..21.5f64) {
        let p = rest_to_rest();
        let h = 1e-4;
        let (a, b) = (p.reference(t + h), p.reference(t - h));
        let r = p.reference(t);
        let fd = |x: Vec3, y: Vec3| (x - y) / (2.0 * h);
        prop_assert!((fd(a.position_m, b.position_m) - r.velocity_m_s).norm() < 1e-8);
        prop_assert!((fd(a.velocity_m_s, b.velocity_m_s) - r.acceleration_m_s2).norm() < 1e-8);
        prop_assert!((fd(a.acceleration_m_s2, b.acceleration_m_s2) - r.jerk_m_s3).norm() < 1e-8);
        prop_assert!((fd(a.jerk_m_s3, b.jerk_m_s3) - r.snap_m_s4).norm() < 1e-8);
        prop_assert!(((a.yaw_rad - b.yaw_rad) / (2.0 * h) - r.yaw_rate_rad_s).abs() < 1e-9);
        prop_assert!(((a.yaw_rate_rad_s - b.yaw_rate_rad_s) / (2.0 * h) - r.yaw_acceleration_rad_s2).abs() < 1e-9);
    }
}

fn shapes() -> Vec<Shape> {
    vec![
        Shape::Cylinder {
            center_xy_m: [8.0, 0.0],
            radius_m: 2.5,
            height_m: 10.0,
        },
        Shape::Sphere {
            center_m: Vec3::new(1.0, 2.0, -3.0),
            radius_m: 1.5,
        },
        Shape::Box {
            min_m: Vec3::new(-1.0, -2.0, -4.0),
            max_m: Vec3::new(2.0, 1.0, -1.0),
        },
        Shape::Ground,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// ∇η against central differences of η, for every shape, outside and inside.
    #[test]
    fn obstacle_gradients_match_finite_differences(x in -5.0..15.0f64, y in -6.0..6.0f64, z in -14.0..-0.2f64) {
        let q = Vec3::new(x, y, z);
        for shape in shapes() {
            let (d, g) = shape.distance(V3::<f64>::cst(&q));
            let g = g.value();
            let h = 1e-6;
            let fd = Vec3::from_fn(|i, _| {
                let mut e = Vec3::zeros();
                e[i] = h;
                (shape.distance(V3::<f64>::cst(&(q + e))).0 - shape.distance(V3::<f64>::cst(&(q - e))).0) / (2.0 * h)
            });
            // Skip points within 1e-4 m of a crease, where η is not differentiable.
            if (fd.norm() - 1.0).abs() < 1e-3 {
                prop_assert!((g - fd).norm() < 1e-5, "{:?} at {}: {} vs {} (d = {})", shape, q, g, fd, d);
            }
            prop_assert!((g.norm() - 1.0).abs() < 1e-12);
        }
    }

    /// f_a = −∇U_a, f_r = −∇U_r (finite differences of the potentials), ‖f_a‖ ≤ k_a,
    /// and no repulsion beyond η0.
    #[test]
    fn apf_forces_are_negative_gradients_of_their_potentials(x in -3.0..20.0f64, y in -6.0..6.0f64, z in -9.0..-1.0f64, gamma in 2u8..=3) {
        let q = Vec3::new(x, y, z);
        let goal = Vec3::new(19.0, -1.0, -5.0);
        let (k_a, k_r, eta0) = (0.8, 0.6, 3.5);
        let fa = attractive_force(k_a, &goal, V3::<f64>::cst(&q)).value();
        prop_assert!(fa.norm() <= k_a * (1.0 + 1e-12));
        let shape = Shape::Cylinder { center_xy_m: [8.0, 0.0], radius_m: 2.5, height_m: 10.0 };
        let h = 1e-6;
        let grad = |u: &dyn Fn(&Vec3) -> f64| Vec3::from_fn(|i, _| {
            let mut e = Vec3::zeros();
            e[i] = h;
            (u(&(q + e)) - u(&(q - e))) / (2.0 * h)
        });
        let ga = grad(&|p| attractive_potential(k_a, &goal, p));
        prop_assert!((fa + ga).norm() < 1e-6);
        let (eta, g) = shape.distance(V3::<f64>::cst(&q));
        let fr = repulsive_force(k_r, eta0, gamma, eta, g).value();
        if eta > eta0 {
            prop_assert_eq!(fr, Vec3::zeros());
        }
        if eta > 0.2 {
            let gr = grad(&|p| repulsive_potential(k_r, eta0, gamma, shape.distance(V3::<f64>::cst(p)).0));
            prop_assert!((fr + gr).norm() < 1e-5 * (1.0 + fr.norm()), "{} vs {}", fr, -gr);
        }
    }
}

fn report_field(force_use: ForceUse) -> PotentialField {
    report_field_with(
        force_use,
        Filter::Continuous {
            time_constant_s: 0.5,
        },
        1e-3,
    )
}

fn report_field_with(force_use: ForceUse, filter: Filter, dt_s: f64) -> PotentialField {
    let spec = presets::report_apf(0.0, EscapeStrategy::None);
    let quadsim_core::PlannerParams::PotentialField(mut params) = spec.planner else {
        unreachable!()
    };
    params.force_use = force_use;
    params.filter = filter;
    // The world exactly as a scenario builds it from the preset (cylinder and ground).
    let world = quadsim_core::Scenario::new(
        presets::report_apf(0.0, EscapeStrategy::None),
        &quadsim_core::ResourceLimits::default(),
    )
    .unwrap()
    .world()
    .clone();
    PotentialField::new(
        params,
        Arc::new(world),
        Vec3::new(1.0, -1.0, -5.0),
        0.0,
        dt_s,
        0,
    )
}

/// The reference's velocity, acceleration, jerk and snap against finite differences of
/// the planner's own trajectory, inside the cylinder's range, for both uses of the force.
#[test]
fn apf_reference_derivatives_match_its_trajectory() {
    for force_use in [
        ForceUse::Velocity,
        ForceUse::Acceleration { damping_1_s: 1.0 },
    ] {
        let mut p = report_field(force_use);
        let dt = 1e-3;
        let mut t = 0.0;
        while t < 8.0 {
            let _ = p.advance(t, dt);
            t += dt;
        }
        assert!(
            p.forces().repulsive.norm() > 0.05,
            "must be inside the range of influence"
        );
        let h = 1e-4;
        let mut refs = Vec::new();
        for _ in 0..3 {
            refs.push(p.reference());
            let _ = p.advance(t, h);
            t += h;
        }
        let fd = |a: Vec3, b: Vec3| (a - b) / (2.0 * h);
        let r = refs[1];
        let checks = [
            (
                fd(refs[2].position_m, refs[0].position_m),
                r.velocity_m_s,
                "velocity",
            ),
            (
                fd(refs[2].velocity_m_s, refs[0].velocity_m_s),
                r.acceleration_m_s2,
                "acceleration",
            ),
            (
                fd(refs[2].acceleration_m_s2, refs[0].acceleration_m_s2),
                r.jerk_m_s3,
                "jerk",
            ),
            (
                fd(refs[2].jerk_m_s3, refs[0].jerk_m_s3),
                r.snap_m_s4,
                "snap",
            ),
        ];
        for (fd, analytic, what) in checks {
            assert!(
                (fd - analytic).norm() < 1e-5 * (1.0 + analytic.norm()),
                "{force_use:?} {what}: {analytic} vs {fd}"
            );
        }
        assert!(r.snap_m_s4.norm() > 1e-4, "snap must be exercised");
    }
}

/// One planner step advances the planned point by the integral of the filtered velocity,
/// once (prior-art bug 6 added it twice).
#[test]
fn a_planner_step_advances_by_the_filtered_velocity_once() {
    let mut p = report_field(ForceUse::Velocity);
    for _ in 0..3000 {
        let _ = p.advance(0.0, 1e-3);
    }
    let before = p.reference();
    let _ = p.advance(3.0, 1e-3);
    let after = p.reference();
    let expected = (before.velocity_m_s + after.velocity_m_s) * 0.5e-3;
    assert!(
        (after.position_m - before.position_m - expected).norm() < 1e-9 * expected.norm().max(1.0)
    );
    assert!(before.velocity_m_s.norm() > 0.5);
}

/// One step of the discrete filter is the report's law, exactly: v ← (1 − α) v + α F(q),
/// then q ← q + Δt v with the new v (acceleration use: a ← (1 − α) a + α (F − k_d v),
/// v ← v + Δt a, q ← q + Δt v).
#[test]
fn the_discrete_ema_step_is_the_reports_law() {
    let (dt, alpha, k_d) = (1e-3, 0.002, 1.0);
    for force_use in [
        ForceUse::Velocity,
        ForceUse::Acceleration { damping_1_s: k_d },
    ] {
        let mut p = report_field_with(force_use, Filter::Ema { alpha }, dt);
        for k in 0..2500 {
            let _ = p.advance(f64::from(k) * dt, dt);
        }
        let (before, f) = (p.reference(), p.forces().total);
        let _ = p.advance(2.5, dt);
        let after = p.reference();
        let (q, v, a) = (
            before.position_m,
            before.velocity_m_s,
            before.acceleration_m_s2,
        );
        let v_next = match force_use {
            ForceUse::Velocity => {
                let v_next = v * (1.0 - alpha) + f * alpha;
                // The reference's acceleration is the continuous law's at τ = Δt/α.
                let tau = dt / alpha;
                assert!(
                    (after.acceleration_m_s2 - (p.forces().total - v_next) / tau).norm() < 1e-12
                );
                v_next
            }
            ForceUse::Acceleration { .. } => {
                let a_next = a * (1.0 - alpha) + (f - v * k_d) * alpha;
                assert_eq!(after.acceleration_m_s2, a_next);
                v + a_next * dt
            }
        };
        assert_eq!(after.velocity_m_s, v_next, "{force_use:?}");
        assert_eq!(after.position_m, q + v_next * dt, "{force_use:?}");
        assert!(v.norm() > 0.3, "{force_use:?}: must be moving");
    }
}

/// With α = Δt/τ the discrete EMA's path approaches the continuous filter's (RK4 at the
/// same step, exact to O(Δt⁴)) as Δt → 0 at first order: halving Δt halves the largest
/// position gap over the first 6 s, which cross the cylinder's range of influence.
#[test]
fn the_discrete_ema_converges_to_the_continuous_filter_at_first_order() {
    let tau = 0.5;
    for force_use in [
        ForceUse::Velocity,
        ForceUse::Acceleration { damping_1_s: 1.0 },
    ] {
        let gap = |dt: f64| {
            let mut c = report_field_with(
                force_use,
                Filter::Continuous {
                    time_constant_s: tau,
                },
                dt,
            );
            let mut e = report_field_with(force_use, Filter::Ema { alpha: dt / tau }, dt);
            let steps = (6.0 / dt).round() as u32;
            let mut worst: f64 = 0.0;
            for k in 0..steps {
                let t = f64::from(k) * dt;
                let _ = c.advance(t, dt);
                let _ = e.advance(t, dt);
                worst = worst.max((c.reference().position_m - e.reference().position_m).norm());
            }
            assert!(
                c.forces().repulsive.norm() > 0.05,
                "must reach the cylinder's range"
            );
            worst
        };
        let dts = [4e-3, 2e-3, 1e-3, 5e-4];
        let gaps: Vec<f64> = dts.iter().map(|&dt| gap(dt)).collect();
        for w in gaps.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(
                (0.9..1.1).contains(&order),
                "{force_use:?}: order {order} from gaps {gaps:?}"
            );
        }
        // Measured: 0.39 mm (velocity use) and 0.49 mm (acceleration use) at Δt = 0.5 ms,
        // each halving with Δt to four digits.
        assert!(gaps[3] < 1e-3, "{force_use:?}: {gaps:?}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn kd_tree_finds_the_same_nearest_point_as_brute_force(
        pts in proptest::collection::vec((-10.0..10.0f64, -10.0..10.0f64, -10.0..10.0f64), 1..300),
        q in (-12.0..12.0f64, -12.0..12.0f64, -12.0..12.0f64),
    ) {
        let points: Vec<Vec3> = pts.iter().map(|&(x, y, z)| Vec3::new(x, y, z)).collect();
        let q = Vec3::new(q.0, q.1, q.2);
        let brute = points.iter().map(|p| (p - q).norm_squared()).fold(f64::INFINITY, f64::min);
        let tree = KdTree::build(points);
        let (_, d2) = tree.nearest(&q).unwrap();
        prop_assert_eq!(d2, brute);
    }
}

#[test]
fn sampled_surfaces_have_the_announced_count_and_lie_on_the_surface() {
    for shape in shapes().into_iter().take(3) {
        let n = sample_count(&shape, 0.25).unwrap();
        let pts = sample_surface(&shape, 0.25).unwrap();
        assert_eq!(pts.len() as u64, n, "{shape:?}");
        for p in &pts {
            let (d, _) = shape.distance(V3::<f64>::cst(p));
            assert!(d.abs() < 1e-9, "{shape:?}: {p} is {d} off the surface");
        }
    }
    // The report's cylinder as a cloud: the distance to the cloud approximates the shape's.
    let cyl = Shape::Cylinder {
        center_xy_m: [8.0, 0.0],
        radius_m: 2.5,
        height_m: 10.0,
    };
    let cloud = Shape::PointCloud(KdTree::build(sample_surface(&cyl, 0.1).unwrap()));
    let q = Vec3::new(4.0, -1.0, -5.0);
    let (a, b) = (
        cyl.distance(V3::<f64>::cst(&q)).0,
        cloud.distance(V3::<f64>::cst(&q)).0,
    );
    assert!((a - b).abs() < 0.01, "{a} vs {b}");
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    /// The gradient-free distance agrees with the full one for every shape.
    #[test]
    fn signed_distance_agrees_with_distance(x in -5.0..15.0f64, y in -6.0..6.0f64, z in -14.0..2.0f64) {
        let q = Vec3::new(x, y, z);
        for shape in shapes() {
            let full = shape.distance(V3::<f64>::cst(&q)).0;
            prop_assert!((shape.signed_distance(&q) - full).abs() < 1e-12, "{:?} at {}", shape, q);
        }
    }
}

fn square() -> Vec<Waypoint> {
    [
        (5.0, 0.0, 0.0, 4.0),
        (5.0, 5.0, 1.0, 5.0),
        (0.0, 5.0, 2.0, 6.0),
    ]
    .iter()
    .map(|&(x, y, yaw, d)| Waypoint {
        position_m: Vec3::new(x, y, -5.0),
        yaw_rad: yaw,
        duration_s: d,
    })
    .collect()
}

/// Through waypoints: one waypoint is the single polynomial to the bit; at each waypoint's
/// time the reference is there at rest (velocity, acceleration and jerk zero); either side
/// of a leg's end the reference is continuous to first order in the gap, and after the
/// last leg it holds the goal.
#[test]
fn poly7_waypoints_stop_at_each_point_and_join_smoothly() {
    let one = rest_to_rest();
    let single = Waypoints::new(
        one.start_m,
        one.start_yaw_rad,
        one.start_time_s,
        &[Waypoint {
            position_m: one.goal_m,
            yaw_rad: one.goal_yaw_rad,
            duration_s: one.arrival_time_s,
        }],
    );
    for t in [0.0, 2.0, 5.3, 12.0, 21.9, 22.0, 30.0] {
        assert_eq!(single.reference(t), one.reference(t), "t = {t}");
    }
    let start = Vec3::new(0.0, 0.0, -5.0);
    let points = square();
    let path = Waypoints::new(start, 0.0, 1.0, &points);
    let mut t_end = 1.0;
    for p in &points {
        t_end += p.duration_s;
        let at = path.reference(t_end);
        assert!((at.position_m - p.position_m).norm() < 1e-12, "{t_end}");
        assert_eq!(at.yaw_rad, p.yaw_rad);
        for d in [at.velocity_m_s, at.acceleration_m_s2, at.jerk_m_s3] {
            assert!(d.norm() < 1e-12, "{t_end}: {d}");
        }
        let h = 1e-6;
        let (before, after) = (path.reference(t_end - h), path.reference(t_end + h));
        assert!((before.position_m - after.position_m).norm() < 1e-9);
        assert!((before.velocity_m_s - after.velocity_m_s).norm() < 1e-9);
    }
    assert_eq!(path.goal_m(), points[2].position_m);
    assert_eq!(path.reference(t_end + 5.0).position_m, points[2].position_m);
    assert_eq!(path.reference(0.5).position_m, start);
}

/// The field through waypoints: the planned point comes within the switch radius of each
/// in turn, and then reaches the goal; with no waypoints the field is the report's.
#[test]
fn the_field_visits_its_waypoints_in_order_then_the_goal() {
    let goal = Vec3::new(10.0, 0.0, -5.0);
    let waypoints = vec![Vec3::new(3.0, 3.0, -5.0), Vec3::new(6.0, -3.0, -4.0)];
    let params = PotentialFieldParams {
        waypoints: waypoints.clone(),
        ..PotentialFieldParams::report(goal)
    };
    let dt = 1e-3;
    let mut field = PotentialField::new(
        params,
        Arc::new(quadsim_core::world::World::default()),
        Vec3::new(0.0, 0.0, -5.0),
        0.0,
        dt,
        0,
    );
    let mut nearest = [f64::INFINITY; 2];
    let mut first_near = [None; 2];
    for n in 0..60_000 {
        let q = field.reference().position_m;
        for (i, w) in waypoints.iter().enumerate() {
            let d = (q - w).norm();
            nearest[i] = nearest[i].min(d);
            if d < SWITCH_RADIUS_M && first_near[i].is_none() {
                first_near[i] = Some(n);
            }
        }
        field.advance(n as f64 * dt, dt);
    }
    assert!(nearest.iter().all(|d| *d < SWITCH_RADIUS_M), "{nearest:?}");
    assert!(first_near[0] < first_near[1], "{first_near:?}");
    assert_eq!(field.target_m(), goal);
    assert!((field.reference().position_m - goal).norm() < 0.05);
}

/// In closed loop (the report's high hierarchical gains and its geometric gains) the
/// vehicle passes within a centimetre of every waypoint and ends at the last.
#[test]
fn the_controllers_fly_through_the_waypoints() {
    use quadsim_core::{InitialState, PlannerParams, WaypointParams};
    for controller in [
        presets::hierarchical(60.0, 8.0, 60.0, 10.0),
        presets::geometric_report(),
    ] {
        let mut parts = presets::report_tracking();
        parts.initial = InitialState::at_rest(Vec3::new(0.0, 0.0, -5.0));
        parts.planner = PlannerParams::Waypoints(WaypointParams {
            waypoints: square(),
            start_time_s: 0.0,
        });
        parts.controller = controller;
        parts.simulation.duration_s = 20.0;
        let (_, samples) = crate::support::run_collect(&crate::support::scenario(parts));
        for w in square() {
            let nearest = samples
                .iter()
                .map(|s| (s.position_m - w.position_m).norm())
                .fold(f64::INFINITY, f64::min);
            assert!(nearest < 1e-2, "{nearest} m from {}", w.position_m);
        }
        let last = samples.last().unwrap();
        assert!((last.position_m - square()[2].position_m).norm() < 1e-3);
    }
}
