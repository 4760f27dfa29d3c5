//! Unit tests of the study document: expansion, draws (absolute and relative), the
//! pinned model, paths the base lacks.

use super::*;

/// The values child `k` of a study document holds at `pointers`.
fn child_values(doc: &Value, k: usize, pointers: &[&str]) -> Vec<Value> {
    let study = Study::parse(doc, 1000).unwrap();
    let child = study.child(k).unwrap().doc;
    pointers
        .iter()
        .map(|p| child.pointer(p).cloned().unwrap_or(Value::Null))
        .collect()
}

/// `"relative": "scale"` draws b × (1 + x) and `"offset"` b + x, x being the very draw
/// the same law gives without `relative`; the base's value is its canonical one where
/// the file leaves it out (the report's 1.2 kg).
#[test]
fn a_relative_draw_is_about_the_bases_value() {
    let base = json!({ "initial": { "position_m": [1.0, 2.0, -3.0] },
                       "planner": { "type": "poly7", "goal_m": [1.0, 2.0, -4.0] } });
    let study = |relative: bool| {
        let mut mass = json!({ "type": "normal", "mean": 0.0, "std": 0.1 });
        let mut start = json!({ "type": "uniform", "low": -0.5, "high": 0.5 });
        if relative {
            mass["relative"] = json!("scale");
            start["relative"] = json!("offset");
        }
        json!({ "base": base, "draws": { "count": 4, "seed": 3, "parameters": {
            "vehicle.mass_kg": mass, "initial.position_m": start } } })
    };
    let at = [
        "/vehicle/mass_kg",
        "/initial/position_m/0",
        "/initial/position_m/2",
    ];
    for k in 0..4 {
        let x: Vec<f64> = child_values(&study(false), k, &at)
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let y: Vec<f64> = child_values(&study(true), k, &at)
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        // The same arithmetic on the same draw: equal to the bit.
        assert_eq!(y[0].to_bits(), (1.2 * (1.0 + x[0])).to_bits(), "draw {k}");
        assert_eq!(y[1].to_bits(), (1.0 + x[1]).to_bits(), "draw {k}");
        assert_eq!(y[2].to_bits(), (-3.0 + x[2]).to_bits(), "draw {k}");
        assert!(x[0].abs() < 1.0 && x[0] != 0.0);
    }
    let choice = json!({ "base": base, "draws": { "count": 2, "parameters": {
        "vehicle.mass_kg": { "type": "choice", "values": [1, 2], "relative": "scale" } } } });
    let e = Study::parse(&choice, 10).unwrap_err();
    assert_eq!(e.pointer, "/draws/parameters/vehicle.mass_kg/relative");
    let bad = json!({ "base": base, "draws": { "count": 2, "parameters": {
        "vehicle.mass_kg": { "type": "uniform", "low": 0, "high": 1, "relative": "times" } } } });
    assert_eq!(
        Study::parse(&bad, 10).unwrap_err().pointer,
        "/draws/parameters/vehicle.mass_kg/relative"
    );
}

/// Drawing the plant's mass pins the base's mass as the controller's model: the
/// truth moves, the belief stays nominal; a model value the base states stays; a study
/// that varies no plant value leaves the controller alone.
#[test]
fn a_drawn_plant_keeps_the_bases_vehicle_as_the_controllers_model() {
    let base = json!({ "initial": { "position_m": [0.0, 0.0, -1.0] },
                       "planner": { "type": "poly7", "goal_m": [1.0, 0.0, -1.0] } });
    let drawn = json!({ "base": base, "draws": { "count": 2, "parameters": {
        "vehicle.mass_kg": { "type": "uniform", "low": 1.0, "high": 2.0 } } } });
    let v = child_values(
        &drawn,
        1,
        &[
            "/vehicle/mass_kg",
            "/controller/model/mass_kg",
            "/controller/type",
            "/controller/kp",
        ],
    );
    assert_ne!(v[0], json!(1.2));
    assert_eq!(v[1], json!(1.2));
    assert_eq!(v[2], json!("hierarchical"));
    assert_eq!(v[3], json!([60.0, 60.0, 60.0]));
    // The child is a valid scenario whose controller believes 1.2 kg.
    let study = Study::parse(&drawn, 10).unwrap();
    let file = Study::scenario(&study.child(1).unwrap(), &ResourceLimits::default()).unwrap();
    assert_eq!(file.controller.model().unwrap().mass_kg, Some(1.2));

    let mut stated = drawn.clone();
    stated["base"]["controller"] = json!({ "type": "geometric", "model": { "mass_kg": 1.5 } });
    let v = child_values(
        &stated,
        0,
        &["/controller/model/mass_kg", "/controller/type"],
    );
    assert_eq!(v, [json!(1.5), json!("geometric")]);

    let gains = json!({ "base": base, "sweep": { "controller.kv": [2, 8] } });
    let v = child_values(&gains, 0, &["/controller/model"]);
    assert_eq!(v, [Value::Null]);

    // A sweep over whole controllers keeps the pinned model in each (a controller that
    // states its own model keeps that), and the label is the value as swept.
    let over = json!({ "base": base,
        "sweep": { "controller": [{ "type": "geometric" },
                                  { "type": "passivity", "model": { "mass_kg": 1.4 } }] },
        "draws": { "count": 2, "parameters": {
            "vehicle.mass_kg": { "type": "uniform", "low": 1.0, "high": 2.0 } } } });
    let at = ["/controller/type", "/controller/model/mass_kg"];
    assert_eq!(
        child_values(&over, 1, &at),
        [json!("geometric"), json!(1.2)]
    );
    assert_eq!(
        child_values(&over, 3, &at),
        [json!("passivity"), json!(1.4)]
    );
    let study = Study::parse(&over, 10).unwrap();
    assert_eq!(
        study.child(0).unwrap().label["controller"],
        json!({ "type": "geometric" })
    );
}

/// Sweeping the plant's arm pins the base's layout as the allocation's: each child flies
/// its own arm and allocates with the nominal one.
#[test]
fn a_swept_arm_keeps_the_bases_layout_as_the_allocations() {
    let layout = json!({ "type": "x", "arm_length_m": 0.2 });
    let base = json!({ "initial": { "position_m": [0.0, 0.0, -1.0] },
                       "planner": { "type": "poly7", "goal_m": [1.0, 0.0, -1.0] },
                       "vehicle": { "rotors": { "layout": layout,
                           "thrust_coefficient_n_s2": 1e-5, "moment_coefficient_nm_s2": 1.6e-7,
                           "speed_max_rad_s": 1500 } } });
    let swept = json!({ "base": base,
        "sweep": { "vehicle.rotors.layout.arm_length_m": [0.18, 0.22] } });
    let at = [
        "/vehicle/rotors/layout/arm_length_m",
        "/controller/model/layout",
    ];
    assert_eq!(child_values(&swept, 1, &at), [json!(0.22), layout.clone()]);
    let study = Study::parse(&swept, 10).unwrap();
    let file = Study::scenario(&study.child(0).unwrap(), &ResourceLimits::default()).unwrap();
    assert!(file.controller.model().unwrap().layout.is_some());
}

#[test]
fn a_path_into_a_list_the_base_lacks_is_refused_in_the_studys_terms() {
    let mut base = json!({ "planner": { "type": "apf" } });
    let e = set_path(&mut base, "obstacles[0].radius_m", json!(1.0)).unwrap_err();
    assert!(e.contains("no `obstacles` list"), "{e}");
    let mut base = json!({ "obstacles": [] });
    let e = set_path(&mut base, "obstacles[0].radius_m", json!(1.0)).unwrap_err();
    assert!(
        e.contains("`obstacles` has 0 items: there is no item 0"),
        "{e}"
    );
    let mut base = json!({ "initial": {} });
    set_path(&mut base, "initial.position_m", json!([0, 0, -1])).unwrap();
    assert_eq!(base["initial"]["position_m"][2], -1);
}

#[test]
fn the_normal_quantile_inverts_the_cdf_to_rounding_level() {
    for &p in &[1e-300, 1e-12, 0.001, 0.02425, 0.1, 0.5, 0.7, 0.97575, 0.999] {
        let x = normal_quantile(p);
        assert!(((normal_cdf(x) - p) / p).abs() < 1e-13, "p = {p}: {x}");
    }
    assert!(normal_quantile(0.5).abs() < 1e-300);
    assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-14);
}

#[test]
fn a_draw_is_a_function_of_seed_index_and_path() {
    assert_eq!(
        unit(7, 3, "vehicle.mass_kg").to_bits(),
        unit(7, 3, "vehicle.mass_kg").to_bits()
    );
    assert_ne!(
        unit(7, 3, "vehicle.mass_kg").to_bits(),
        unit(7, 4, "vehicle.mass_kg").to_bits()
    );
    assert_ne!(
        unit(7, 3, "vehicle.mass_kg").to_bits(),
        unit(8, 3, "vehicle.mass_kg").to_bits()
    );
    assert_ne!(
        unit(7, 3, "vehicle.mass_kg").to_bits(),
        unit(7, 3, "controller.kv").to_bits()
    );
    let u = unit(0, 0, "");
    assert!(u > 0.0 && u < 1.0);
}

fn study(draws: Value) -> Study {
    let base = json!({ "name": "mc", "initial": { "position_m": [0, 0, 0] } });
    Study::parse(&json!({ "base": base, "draws": draws }), 100_000).unwrap()
}

fn column(s: &Study, path: &str) -> Vec<f64> {
    (0..s.len())
        .map(|k| s.child(k).unwrap().label[path].as_f64().unwrap())
        .collect()
}

/// Mean and variance of `xs`.
fn moments(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    (
        mean,
        xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0),
    )
}

#[test]
fn ten_thousand_draws_have_their_distributions_moments_within_sampling_error() {
    let n = 10_000;
    let s = study(json!({ "count": n, "seed": 42, "parameters": {
        "a": { "type": "uniform", "low": 1.0, "high": 3.0 },
        "b": { "type": "normal", "mean": 5.0, "std": 2.0 },
        "c": { "type": "lognormal", "mu": 0.0, "sigma": 0.5 },
        "d": { "type": "normal", "mean": 0.0, "std": 1.0, "low": 0.0 },
    }}));
    // Each check is at 4.5 standard errors: a correct sampler fails one in 10⁵ times,
    // and the seed is fixed, so it either always passes or always fails.
    let check = |name: &str, xs: &[f64], mean: f64, var: f64, kurt_excess: f64| {
        let (m, v) = moments(xs);
        assert!(
            (m - mean).abs() < 4.5 * (var / n as f64).sqrt(),
            "{name}: mean {m} vs {mean}"
        );
        // The variance of the sample variance is σ⁴ (2/(n-1) + κ/n).
        let sd_v = var * (2.0 / (n as f64 - 1.0) + kurt_excess / n as f64).sqrt();
        assert!(
            (v - var).abs() < 4.5 * sd_v,
            "{name}: variance {v} vs {var}"
        );
    };
    let a = column(&s, "a");
    assert!(a.iter().all(|x| (1.0..3.0).contains(x)));
    check("uniform", &a, 2.0, 4.0 / 12.0, -1.2);
    check("normal", &column(&s, "b"), 5.0, 4.0, 0.0);
    let (mu, s2) = (0.0f64, 0.25f64);
    let lmean = (mu + s2 / 2.0).exp();
    let lvar = (s2.exp() - 1.0) * (2.0 * mu + s2).exp();
    let lkurt = (4.0 * s2).exp() + 2.0 * (3.0 * s2).exp() + 3.0 * (2.0 * s2).exp() - 6.0;
    check("lognormal", &column(&s, "c"), lmean, lvar, lkurt);
    // The half-normal: mean √(2/π), variance 1 − 2/π.
    let d = column(&s, "d");
    assert!(d.iter().all(|x| *x >= 0.0));
    let pi = std::f64::consts::PI;
    check(
        "truncated normal",
        &d,
        (2.0 / pi).sqrt(),
        1.0 - 2.0 / pi,
        0.87,
    );
}

#[test]
fn latin_hypercube_hits_each_stratum_exactly_once_per_path() {
    let n = 1_000;
    let s = study(
        json!({ "count": n, "seed": 3, "method": "latin_hypercube", "parameters": {
            "x": { "type": "uniform", "low": 0.0, "high": 1.0 },
            "initial.position_m": { "type": "uniform", "low": -10.0, "high": 10.0 },
        }}),
    );
    for (path, low, width) in [
        ("x", 0.0, 1.0),
        ("initial.position_m.0", -10.0, 20.0),
        ("initial.position_m.2", -10.0, 20.0),
    ] {
        let mut hits = vec![0u32; n];
        for x in column(&s, path) {
            hits[((x - low) / width * n as f64) as usize] += 1;
        }
        assert!(hits.iter().all(|h| *h == 1), "{path}");
    }
    // The components are drawn independently: not the same permutation.
    assert_ne!(
        column(&s, "initial.position_m.0"),
        column(&s, "initial.position_m.1")
    );
}

#[test]
fn draw_i_is_the_same_whatever_else_the_study_holds() {
    let one = study(
        json!({ "count": 10, "seed": 9, "parameters": { "x": { "type": "normal", "mean": 0, "std": 1 } } }),
    );
    let more = study(json!({ "count": 500, "seed": 9, "parameters": {
        "x": { "type": "normal", "mean": 0, "std": 1 },
        "y": { "type": "choice", "values": [1, 2, 3] },
    } }));
    assert_eq!(column(&one, "x")[..], column(&more, "x")[..10]);
    let ys = column(&more, "y");
    for v in [1.0f64, 2.0, 3.0] {
        let n = ys.iter().filter(|y| y.to_bits() == v.to_bits()).count();
        assert!((120..=215).contains(&n), "{v}: {n} of 500");
    }
}

#[test]
fn a_grid_and_draws_compose_cell_major_with_the_same_draws_in_every_cell() {
    let base = json!({ "name": "g" });
    let s = Study::parse(
        &json!({ "base": base, "sweep": { "controller.kv": [1, 2] },
                 "draws": { "count": 3, "parameters": { "vehicle.mass_kg": { "type": "uniform", "low": 1, "high": 2 } } } }),
        100,
    )
    .unwrap();
    assert_eq!(s.len(), 6);
    let c = |k| s.child(k).unwrap();
    assert_eq!(c(0).label["controller.kv"], 1);
    assert_eq!(c(3).label["controller.kv"], 2);
    assert_eq!(c(4).label["draw"], 1);
    assert_eq!(c(1).label["vehicle.mass_kg"], c(4).label["vehicle.mass_kg"]);
    assert_eq!(
        c(4).doc["vehicle"]["mass_kg"],
        c(4).label["vehicle.mass_kg"]
    );
    let too_big = json!({ "base": {}, "sweep": { "a": [1, 2] }, "draws": { "count": 51, "parameters": { "a.b": { "type": "uniform", "low": 0, "high": 1 } } } });
    assert_eq!(
        Study::parse(&too_big, 100).unwrap_err().pointer,
        "/draws/count"
    );
}

#[test]
fn bad_distributions_are_refused_at_their_pointer() {
    let bad = |law: Value| {
        Study::parse(&json!({ "base": {}, "draws": { "count": 2, "parameters": { "vehicle.mass_kg": law } } }), 10)
            .unwrap_err()
            .pointer
    };
    assert_eq!(
        bad(json!({ "type": "uniform", "low": 2, "high": 1 })),
        "/draws/parameters/vehicle.mass_kg/high"
    );
    assert_eq!(
        bad(json!({ "type": "normal", "mean": 0, "std": 0 })),
        "/draws/parameters/vehicle.mass_kg/std"
    );
    assert_eq!(
        bad(json!({ "type": "beta" })),
        "/draws/parameters/vehicle.mass_kg/type"
    );
    assert_eq!(
        bad(json!({ "type": "choice", "values": [] })),
        "/draws/parameters/vehicle.mass_kg/values"
    );
    assert_eq!(
        bad(json!({ "type": "uniform", "low": 0, "high": 1, "hi": 2 })),
        "/draws/parameters/vehicle.mass_kg/hi"
    );
    assert_eq!(
        bad(json!({ "type": "normal", "mean": 0, "std": 1, "low": 50 })),
        "/draws/parameters/vehicle.mass_kg"
    );
}

/// A study that varies a gain of a base without a controller section varies the default
/// controller's (hierarchical, the report's gains): its children validate, each with the
/// swept or drawn gain and every other gain the default's. (Laid over the bare base, the
/// path made a controller without its `type`, and every child was refused.)
#[test]
fn a_gain_varied_on_a_base_without_a_controller_varies_the_default_one() {
    let base = json!({ "initial": { "position_m": [0.0, 0.0, -2.0] },
                       "planner": { "type": "poly7", "goal_m": [1.0, 0.0, -2.0] } });
    let default: Value =
        serde_json::from_str(&file_from_value(base.clone()).unwrap().canonical_json()).unwrap();
    let doc = json!({ "base": base, "sweep": { "controller.kp": [10, 60] },
                      "draws": { "count": 2, "parameters": {
                          "controller.kv": { "type": "uniform", "low": 1, "high": 2 } } } });
    let study = Study::parse(&doc, 100).unwrap();
    assert_eq!(study.len(), 4);
    let limits = ResourceLimits::default();
    for k in 0..4 {
        let child = study.child(k).unwrap();
        let file = Study::scenario(&child, &limits).unwrap();
        let c: Value = serde_json::from_str(&file.canonical_json()).unwrap();
        let c = &c["controller"];
        assert_eq!(c["type"], "hierarchical");
        let kp = if k < 2 { 10.0 } else { 60.0 };
        assert_eq!(c["kp"], json!([kp, kp, kp]), "child {k}");
        let kv = c["kv"][0].as_f64().unwrap();
        assert!((1.0..2.0).contains(&kv), "child {k}: kv {kv}");
        assert_eq!(c["k_eta_p"], default["controller"]["k_eta_p"]);
        assert_eq!(c["k_eta_v"], default["controller"]["k_eta_v"]);
    }
    // A path to the whole controller leaves the base as it is.
    let whole = json!({ "base": base, "sweep": { "controller": [{ "type": "geometric" }] } });
    let study = Study::parse(&whole, 100).unwrap();
    assert_eq!(
        study.child(0).unwrap().doc["controller"],
        json!({ "type": "geometric" })
    );
}
