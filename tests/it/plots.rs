//! Figures and reports: every figure parses as SVG and holds its series, axis labels and
//! legend; the trajectory draws the scenario's cylinder at its centre and radius, to
//! scale; the CLI and the API give the same bytes; comparisons overlay one line per
//! controller; batch figures plot a metric against the swept value; reports are one
//! self-contained page.

use std::collections::HashSet;

use serde_json::json;

use crate::support::{Backend, on_both_stores, scenario_json, scratch, short_scenario, test_app};

/// Runs `quadsim run FILE --plots DIR` and returns DIR (`FILE-SUFFIX` names a separate
/// DIR for the same file).
fn cli_plots(scenario_and_suffix: &str) -> std::path::PathBuf {
    let dir = scratch(&format!("plots-{scenario_and_suffix}"));
    let scenario = scenario_and_suffix
        .trim_end_matches("-Sqlite")
        .trim_end_matches("-Postgres");
    quadsim_cli(
        &["run", &format!("scenarios/{scenario}.json"), "--plots"],
        &dir,
    );
    dir
}

/// Runs `quadsim ARGS LAST` from the repository root and asserts that it succeeded.
fn quadsim_cli(args: &[&str], last: &std::path::Path) {
    let mut all: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_ref()).collect();
    all.push(last.as_os_str());
    crate::support::quadsim_ok(all);
}

fn read(dir: &std::path::Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn by_class<'a>(doc: &'a roxmltree::Document<'a>, class: &str) -> Vec<roxmltree::Node<'a, 'a>> {
    doc.descendants()
        .filter(|n| n.attribute("class") == Some(class))
        .collect()
}

/// The labels of a figure's series, in drawing order.
fn series_labels<'a>(doc: &'a roxmltree::Document<'a>) -> Vec<&'a str> {
    by_class(doc, "series")
        .iter()
        .map(|n| n.attribute("data-label").unwrap())
        .collect()
}

fn text_of(doc: &roxmltree::Document<'_>, class: &str) -> Vec<String> {
    by_class(doc, class)
        .iter()
        .map(|n| n.text().unwrap_or("").to_string())
        .collect()
}

fn nums(s: &str) -> Vec<f64> {
    s.split_whitespace().map(|x| x.parse().unwrap()).collect()
}

/// The plot box and ranges, to map data to px as the figure did.
struct Plot {
    x: (f64, f64),
    y: (f64, f64),
    px: [f64; 4],
}

impl Plot {
    fn of(doc: &roxmltree::Document<'_>) -> Plot {
        let g = by_class(doc, "plot")[0];
        let (x, y, px) = (
            nums(g.attribute("data-x-range").unwrap()),
            nums(g.attribute("data-y-range").unwrap()),
            nums(g.attribute("data-px").unwrap()),
        );
        Plot {
            x: (x[0], x[1]),
            y: (y[0], y[1]),
            px: [px[0], px[1], px[2], px[3]],
        }
    }
    fn sx(&self, v: f64) -> f64 {
        self.px[0] + (v - self.x.0) / (self.x.1 - self.x.0) * self.px[2]
    }
    fn sy(&self, v: f64) -> f64 {
        self.px[1] + self.px[3] - (v - self.y.0) / (self.y.1 - self.y.0) * self.px[3]
    }
}

#[test]
fn every_figure_parses_and_holds_its_series_labels_and_legend() {
    let dir = cli_plots("report-5-apf-hierarchical");
    let expected: &[(&str, &[&str], &str, &str)] = &[
        (
            "position_error",
            &["e_x (north)", "e_y (east)", "e_z (down)", "‖e_p‖"],
            "time t (s)",
            "position error (m, NED)",
        ),
        (
            "velocity_error",
            &["e_vx (north)", "e_vy (east)", "e_vz (down)", "‖e_v‖"],
            "time t (s)",
            "velocity error (m/s, NED)",
        ),
        (
            "attitude_error",
            &["x (roll)", "y (pitch)", "z (yaw)"],
            "time t (s)",
            "attitude error (rad)",
        ),
        (
            "attitude_rate_error",
            &["x (roll)", "y (pitch)", "z (yaw)"],
            "time t (s)",
            "attitude-rate error (rad/s, body FRD)",
        ),
        ("thrust", &["thrust"], "time t (s)", "thrust (N)"),
        (
            "torques",
            &["τ_x", "τ_y", "τ_z"],
            "time t (s)",
            "torque (N m, body FRD)",
        ),
        (
            "apf_forces",
            &[
                "attractive x (north)",
                "repulsive x (north)",
                "attractive y (east)",
                "repulsive y (east)",
                "attractive z (down)",
                "repulsive z (down)",
            ],
            "time t (s)",
            "APF force (m/s as a velocity command, NED)",
        ),
        (
            "error_norm_log",
            &["‖e_p‖ (m)", "‖e_v‖ (m/s)"],
            "time t (s)",
            "error norm (m, m/s; log scale)",
        ),
    ];
    for (name, series, x_label, y_label) in expected {
        let text = read(&dir, &format!("{name}.svg"));
        let doc = roxmltree::Document::parse(&text)
            .unwrap_or_else(|e| panic!("{name}.svg is not XML: {e}"));
        assert_eq!(doc.root_element().tag_name().name(), "svg");
        // The title says what is drawn; the scenario's name is the page's, not each figure's.
        let title = text_of(&doc, "title");
        assert!(!title[0].contains("report-5"), "{title:?}");
        let labels = series_labels(&doc);
        assert_eq!(&labels, series, "{name}");
        for s in by_class(&doc, "series") {
            let path = s.first_element_child().unwrap();
            assert!(
                path.attribute("d").unwrap().matches('L').count() > 10,
                "{name}: series {:?} is drawn",
                s.attribute("data-label")
            );
        }
        assert_eq!(text_of(&doc, "x-label"), vec![x_label.to_string()]);
        assert_eq!(text_of(&doc, "y-label"), vec![y_label.to_string()]);
        assert_eq!(text_of(&doc, "legend-entry"), *series, "{name}: legend");
    }
    // The APF forces are non-zero somewhere: the repulsion is drawn off the zero line.
    let apf = read(&dir, "apf_forces.svg");
    let doc = roxmltree::Document::parse(&apf).unwrap();
    let plot = Plot::of(&doc);
    assert!(plot.y.1 - plot.y.0 > 0.1, "{:?}", plot.y);
    // The report page holds every figure inline, and nothing external.
    let html = read(&dir, "report.html");
    // Ten figures and the replay.
    assert_eq!(html.matches("<figure ").count(), 11);
    assert!(!html.contains("<script") && !html.contains("src=") && !html.contains("href=\"http"));
    assert!(html.contains("goal_reached"));
}

#[test]
fn the_trajectory_draws_the_cylinder_to_scale_with_start_goal_and_events() {
    let dir = cli_plots("report-8-local-minimum-escape");
    let scenario = scenario_json("report-8-local-minimum-escape");
    let cyl = &scenario["obstacles"][0];
    let (north, east, radius, height) = (
        cyl["center_xy_m"][0].as_f64().unwrap(),
        cyl["center_xy_m"][1].as_f64().unwrap(),
        cyl["radius_m"].as_f64().unwrap(),
        cyl["height_m"].as_f64().unwrap(),
    );

    let top = read(&dir, "trajectory_top.svg");
    let doc = roxmltree::Document::parse(&top).unwrap();
    let plot = Plot::of(&doc);
    let (kx, ky) = (
        plot.px[2] / (plot.x.1 - plot.x.0),
        plot.px[3] / (plot.y.1 - plot.y.0),
    );
    assert!(
        (kx - ky).abs() < 1e-6 * kx,
        "equal scales: {kx} vs {ky} px/m"
    );
    let circle = by_class(&doc, "obstacle")[0];
    assert_eq!(circle.tag_name().name(), "circle");
    assert_eq!(circle.attribute("data-kind"), Some("cylinder"));
    let attr =
        |n: &roxmltree::Node<'_, '_>, a: &str| -> f64 { n.attribute(a).unwrap().parse().unwrap() };
    // Top view: horizontal east, vertical north.
    assert!((attr(&circle, "cx") - plot.sx(east)).abs() < 0.01);
    assert!((attr(&circle, "cy") - plot.sy(north)).abs() < 0.01);
    assert!((attr(&circle, "r") - radius * kx).abs() < 0.01);
    assert_eq!(
        text_of(&doc, "x-label"),
        vec!["east y (m, NED)".to_string()]
    );
    assert_eq!(
        text_of(&doc, "y-label"),
        vec!["north x (m, NED)".to_string()]
    );
    let markers: HashSet<&str> = by_class(&doc, "marker")
        .iter()
        .map(|m| m.attribute("data-kind").unwrap())
        .collect();
    for kind in [
        "start",
        "goal",
        "local_minimum",
        "escape_started",
        "escape_ended",
    ] {
        assert!(markers.contains(kind), "{kind} marked: {markers:?}");
    }
    let start = by_class(&doc, "marker")
        .into_iter()
        .find(|m| m.attribute("data-kind") == Some("start"))
        .unwrap();
    let p = &scenario["initial"]["position_m"];
    assert_eq!(
        nums(start.attribute("data-at-m").unwrap()),
        vec![p[1].as_f64().unwrap(), p[0].as_f64().unwrap()]
    );
    // The path is coloured by time: many pieces, colours from dark to light.
    let pieces = by_class(&doc, "series");
    assert!(pieces.len() > 30);
    let colour = |n: &roxmltree::Node<'_, '_>| {
        n.first_element_child()
            .unwrap()
            .attribute("stroke")
            .unwrap()
            .to_string()
    };
    assert_ne!(colour(&pieces[0]), colour(pieces.last().unwrap()));

    // Side view: north against altitude; the cylinder from the ground to its height.
    let side = read(&dir, "trajectory_side.svg");
    let doc = roxmltree::Document::parse(&side).unwrap();
    let plot = Plot::of(&doc);
    let rect = by_class(&doc, "obstacle")[0];
    assert_eq!(rect.tag_name().name(), "rect");
    assert!((attr(&rect, "x") - plot.sx(north - radius)).abs() < 0.01);
    assert!((attr(&rect, "y") - plot.sy(height)).abs() < 0.01);
    assert!((attr(&rect, "height") - height * plot.px[3] / (plot.y.1 - plot.y.0)).abs() < 0.01);
    assert_eq!(
        text_of(&doc, "y-label"),
        vec!["altitude −z (m, NED z is down)".to_string()]
    );
    assert_eq!(by_class(&doc, "ground").len(), 1);
}

#[test]
fn the_log_scale_shows_convergence_far_below_a_millimetre() {
    let dir = cli_plots("report-1-hierarchical-low-gains");
    let doc_text = read(&dir, "error_norm_log.svg");
    let doc = roxmltree::Document::parse(&doc_text).unwrap();
    let g = by_class(&doc, "plot")[0];
    assert_eq!(g.attribute("data-y-scale"), Some("log10"));
    let plot = Plot::of(&doc);
    // The report's 1e-5 convergence (and our 2e-9 at 50 s) is on the axis.
    assert!(plot.y.0 <= -8.0, "decades shown: {:?}", plot.y);
}

async fn the_api_draws_the_same_bytes_as_the_cli_and_reports_comparisons_and_batches(
    backend: Backend,
) {
    let dir = cli_plots(&format!("report-6-apf-geometric-{backend:?}"));
    let app = test_app(backend, "api-plots", 2, |_| {}, None).await;
    let scenario = scenario_json("report-6-apf-geometric");
    let r = app
        .post_json("/v1/jobs", &scenario, &[("prefer", "wait=30")])
        .await;
    let id = r.json()["id"].as_str().unwrap().to_string();
    let job = app.wait(&format!("/v1/jobs/{id}")).await;
    assert_eq!(job["state"], "succeeded");
    for name in quadsim::plot::FIGURES.iter().map(|f| f.name) {
        let r = app.get(&format!("/v1/jobs/{id}/plots/{name}.svg")).await;
        if !dir.join(format!("{name}.svg")).exists() {
            // The CLI writes no figure the run has nothing for; the API answers 404.
            assert_eq!(r.status, 404, "{name}");
            assert_eq!(
                r.json()["type"],
                "tag:quadsim,2026:problem/no-such-figure",
                "{name}"
            );
            continue;
        }
        assert_eq!(r.status, 200, "{name}");
        assert_eq!(r.header("content-type"), Some("image/svg+xml"));
        assert_eq!(
            String::from_utf8(r.body.clone()).unwrap(),
            read(&dir, &format!("{name}.svg")),
            "{name}: API and CLI give the same bytes"
        );
        let etag = r.header("etag").unwrap().to_string();
        let again = app
            .request(
                "GET",
                &format!("/v1/jobs/{id}/plots/{name}.svg"),
                &[("if-none-match", &etag)],
                None,
            )
            .await;
        assert_eq!(again.status, 304);
    }
    let page = app.get(&format!("/v1/jobs/{id}/report")).await;
    assert_eq!(page.status, 200);
    assert_eq!(
        page.header("content-type"),
        Some("text/html; charset=utf-8")
    );
    assert_eq!(
        String::from_utf8(page.body).unwrap(),
        read(&dir, "report.html")
    );

    let missing = app.get(&format!("/v1/jobs/{id}/plots/nonsense.svg")).await;
    assert_eq!(missing.status, 404);
    assert!(String::from_utf8_lossy(&missing.body).contains("position_error.svg"));

    // Comparison: one line per controller, overlaid, in every figure.
    let r = app
        .post_json(
            "/v1/comparisons",
            &json!({ "scenario": short_scenario("cmp-plots") }),
            &[],
        )
        .await;
    assert_eq!(r.status, 202);
    let cid = r.json()["id"].as_str().unwrap().to_string();
    let not_yet = app.get(&format!("/v1/comparisons/{cid}/report")).await;
    assert!(matches!(not_yet.status, 200 | 409));
    app.wait(&format!("/v1/comparisons/{cid}")).await;
    let r = app
        .get(&format!("/v1/comparisons/{cid}/plots/position_error.svg"))
        .await;
    assert_eq!(r.status, 200);
    let text = String::from_utf8(r.body).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    assert_eq!(
        text_of(&doc, "legend-entry"),
        vec!["hierarchical".to_string(), "geometric".to_string()]
    );
    let page = app.get(&format!("/v1/comparisons/{cid}/report")).await;
    let html = String::from_utf8(page.body).unwrap();
    assert!(html.contains("<th>hierarchical</th><th>geometric</th>"));
    assert!(html.contains("class=\"best\""));
    // The nine figures of a flight without the APF: its forces' figure is left out.
    assert_eq!(html.matches("<figure ").count(), 10);
    assert!(!html.contains("<figure id=\"apf_forces\">"));
    // A comparison whose runs were all deleted has nothing to draw: 409, not a 500
    // (found by schemathesis).
    let jobs = app.get(&format!("/v1/comparisons/{cid}")).await.json()["jobs"].clone();
    for j in jobs.as_array().unwrap() {
        let r = app
            .request(
                "DELETE",
                &format!("/v1/jobs/{}", j["id"].as_str().unwrap()),
                &[],
                None,
            )
            .await;
        assert_eq!(r.status, 204);
    }
    for path in ["plots/thrust.svg", "report"] {
        let r = app.get(&format!("/v1/comparisons/{cid}/{path}")).await;
        assert_eq!(
            r.status,
            409,
            "{path}: {}",
            String::from_utf8_lossy(&r.body)
        );
    }

    // Batch: a metric against the swept gain.
    let r = app
        .post_json(
            "/v1/batches",
            &json!({ "base": short_scenario("sweep-plot"), "sweep": { "controller.kp": [20, 40, 60] } }),
            &[],
        )
        .await;
    assert_eq!(r.status, 202, "{}", String::from_utf8_lossy(&r.body));
    let bid = r.json()["id"].as_str().unwrap().to_string();
    app.wait(&format!("/v1/batches/{bid}")).await;
    let r = app
        .get(&format!("/v1/batches/{bid}/plots/position_error_max_m.svg"))
        .await;
    assert_eq!(r.status, 200, "{}", String::from_utf8_lossy(&r.body));
    let text = String::from_utf8(r.body).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    let xs: Vec<f64> = by_class(&doc, "point")
        .iter()
        .map(|p| p.attribute("data-x").unwrap().parse().unwrap())
        .collect();
    assert_eq!(xs, vec![20.0, 40.0, 60.0]);
    assert_eq!(
        text_of(&doc, "x-label"),
        vec!["controller.kp (swept)".to_string()]
    );
    let bad = app
        .get(&format!(
            "/v1/batches/{bid}/plots/position_error_max_m.svg?x=vehicle.mass_kg"
        ))
        .await;
    assert_eq!(bad.status, 400);
    let bad = app
        .get(&format!("/v1/batches/{bid}/plots/nonsense.svg"))
        .await;
    assert_eq!(bad.status, 404);
}

#[test]
fn figures_are_deterministic() {
    let a = cli_plots("report-7-local-minimum");
    let names: Vec<&str> = quadsim::plot::FIGURES
        .iter()
        .map(|f| f.name)
        .filter(|n| a.join(format!("{n}.svg")).exists())
        .collect();
    assert!(names.contains(&"trajectory_top"), "{names:?}");
    let first: Vec<String> = names
        .iter()
        .map(|n| read(&a, &format!("{n}.svg")))
        .collect();
    let b = cli_plots("report-7-local-minimum");
    for (n, f) in names.iter().zip(&first) {
        assert_eq!(&read(&b, &format!("{n}.svg")), f, "{n}");
    }
    let top = read(&a, "trajectory_top.svg");
    let doc = roxmltree::Document::parse(&top).unwrap();
    assert!(
        by_class(&doc, "marker")
            .iter()
            .any(|m| m.attribute("data-kind") == Some("local_minimum")),
        "the local minimum is marked where the run stalled"
    );
}

#[test]
fn compare_writes_the_side_by_side_report() {
    let dir = scratch("cli-compare-report");
    let page = dir.join("cmp.html");
    quadsim_cli(
        &[
            "compare",
            "scenarios/report-5-apf-hierarchical.json",
            "--report",
        ],
        &page,
    );
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("<th>hierarchical</th><th>geometric</th>"));
    assert_eq!(
        html.matches("<figure ").count(),
        11,
        "the APF's forces with the APF, and the replay"
    );
    // Every time-series figure has one line per controller.
    let start = html.find("<svg ").unwrap();
    let end = html[start..].find("</svg>").unwrap() + start + 6;
    let doc = roxmltree::Document::parse(&html[start..end]).unwrap();
    assert_eq!(by_class(&doc, "series").len(), 2);
}

on_both_stores!(the_api_draws_the_same_bytes_as_the_cli_and_reports_comparisons_and_batches);

/// A disturbed, estimated run draws the wind (the 1-cosine gust on the mean wind shows in
/// the east component's peak), the drag, and the external wrench against its estimate;
/// its report holds those four figures besides the nine of a flight without the APF
/// (and the estimator's), and the side-by-side report of
/// the three controllers overlays one acting and one estimated norm per controller.
#[test]
fn disturbance_figures_show_the_wind_the_drag_and_the_estimated_wrench() {
    let dir = cli_plots("gust-2-poly7-compensated");
    let expected: &[(&str, &[&str], &str)] = &[
        (
            "wind",
            &["w_x (north)", "w_y (east)", "w_z (down)", "‖w‖"],
            "wind (m/s, NED)",
        ),
        (
            "drag_force",
            &["x (north)", "y (east)", "z (down)", "‖f_drag‖"],
            "drag force (N, NED)",
        ),
        (
            "external_force",
            &[
                "x (north) acting",
                "x (north) estimated",
                "y (east) acting",
                "y (east) estimated",
                "z (down) acting",
                "z (down) estimated",
            ],
            "external force (N, NED)",
        ),
        (
            "external_torque",
            &[
                "x (roll) acting",
                "x (roll) estimated",
                "y (pitch) acting",
                "y (pitch) estimated",
                "z (yaw) acting",
                "z (yaw) estimated",
            ],
            "external torque (N m, body FRD)",
        ),
    ];
    for (name, series, y_label) in expected {
        let text = read(&dir, &format!("{name}.svg"));
        let doc = roxmltree::Document::parse(&text).unwrap();
        let labels = series_labels(&doc);
        assert_eq!(&labels, series, "{name}");
        for s in by_class(&doc, "series") {
            let path = s.first_element_child().unwrap();
            assert!(
                path.attribute("d").unwrap().matches('L').count() > 10,
                "{name}"
            );
        }
        assert_eq!(text_of(&doc, "y-label"), vec![y_label.to_string()]);
        assert!(text_of(&doc, "note").is_empty(), "{name}: has data");
    }
    // Mean 2 m/s north, the gust 6 m/s east at its peak (t = 11 s): the axis reaches 6.
    let wind = read(&dir, "wind.svg");
    let plot = Plot::of(&roxmltree::Document::parse(&wind).unwrap());
    assert!(plot.y.1 >= 6.0 && plot.y.1 < 8.0, "{:?}", plot.y);
    // The nine of a flight without the APF, these four and the replay.
    let html = read(&dir, "report.html");
    assert_eq!(html.matches("<figure ").count(), 14);
    assert!(!dir.join("apf_forces.svg").exists());

    let page = dir.join("cmp.html");
    quadsim_cli(
        &[
            "compare",
            "scenarios/gust-2-poly7-compensated.json",
            "--controllers",
            "hierarchical,geometric,passivity",
            "--report",
        ],
        &page,
    );
    let html = std::fs::read_to_string(&page).unwrap();
    assert!(html.contains("<th>hierarchical</th><th>geometric</th><th>passivity</th>"));
    assert_eq!(html.matches("<figure ").count(), 14);
    let start = html.find("<figure id=\"external_force\">").unwrap();
    let end = html[start..].find("</svg>").unwrap() + start + 6;
    let svg_start = html[start..].find("<svg ").unwrap() + start;
    let doc = roxmltree::Document::parse(&html[svg_start..end]).unwrap();
    let labels = series_labels(&doc);
    assert_eq!(
        labels,
        [
            "hierarchical: ‖acting‖",
            "hierarchical: ‖estimated‖",
            "geometric: ‖acting‖",
            "geometric: ‖estimated‖",
            "passivity: ‖acting‖",
            "passivity: ‖estimated‖",
        ]
    );
}

/// A run with rotors draws each rotor's speed and command; in the saturating Crazyflie
/// move the speeds reach the 2 500 rad/s limit; its report holds the nine figures of a
/// flight without the APF, and this.
#[test]
fn rotor_speed_figure_shows_each_rotor_and_its_command_up_to_the_limit() {
    let dir = cli_plots("crazyflie-2-saturation");
    let text = read(&dir, "rotor_speeds.svg");
    let doc = roxmltree::Document::parse(&text).unwrap();
    let labels = series_labels(&doc);
    let expected: Vec<String> = (0..4)
        .flat_map(|i| [format!("rotor {i}"), format!("rotor {i} command")])
        .collect();
    assert_eq!(labels, expected);
    assert_eq!(
        text_of(&doc, "y-label"),
        vec!["rotor speed (rad/s)".to_string()]
    );
    let plot = Plot::of(&doc);
    assert!(plot.y.1 >= 2500.0 && plot.y.1 < 3000.0, "{:?}", plot.y);
    let html = read(&dir, "report.html");
    assert_eq!(
        html.matches("<figure ").count(),
        11,
        "nine (no APF), the rotors' and the replay"
    );
}

/// The replay moves the vehicle along its path: the top view's vehicle starts where the
/// path starts and ends where it ends (its keyframes the path's points), its body x axis
/// points north as the report-5 flight does at the start, the time labels run from 0 to
/// the end, and it plays without a script; a comparison's replay moves one vehicle a
/// controller.
#[test]
fn the_replay_moves_each_vehicle_along_its_path_with_its_body_axes() {
    let dir = cli_plots("report-5-apf-hierarchical");
    let text = read(&dir, "animation.svg");
    assert!(!text.contains("<script"));
    let doc = roxmltree::Document::parse(&text).unwrap();
    let panels: Vec<_> = by_class(&doc, "panel");
    assert_eq!(panels.len(), 2, "from above and from the side");
    let top = panels[0];
    let vehicle = top
        .descendants()
        .find(|n| n.attribute("class") == Some("vehicle"))
        .unwrap();
    let motion = vehicle
        .children()
        .find(|n| n.has_tag_name("animateTransform"))
        .unwrap();
    let frames: Vec<(f64, f64)> = motion
        .attribute("values")
        .unwrap()
        .split(';')
        .map(|p| {
            let v = nums(p);
            (v[0], v[1])
        })
        .collect();
    assert_eq!(frames.len(), 241);
    // The keyframes lie on the drawn path: its pixel box holds them, and the first and
    // last are the start (north 1 m, east −1 m) and the goal of report-5 in the frame.
    let inner = top.descendants().find(|n| n.has_tag_name("svg")).unwrap();
    let plot = inner
        .descendants()
        .find(|n| n.attribute("class") == Some("plot"))
        .unwrap();
    let px = nums(plot.attribute("data-px").unwrap());
    let xr = nums(plot.attribute("data-x-range").unwrap());
    let yr = nums(plot.attribute("data-y-range").unwrap());
    let to_map = |(x, y): (f64, f64)| {
        (
            xr[0] + (x - px[0]) / px[2] * (xr[1] - xr[0]),
            yr[0] + (px[1] + px[3] - y) / px[3] * (yr[1] - yr[0]),
        )
    };
    let (east0, north0) = to_map(frames[0]);
    assert!(
        (east0 + 1.0).abs() < 0.05 && (north0 - 1.0).abs() < 0.05,
        "{east0} {north0}"
    );
    let (east1, north1) = to_map(*frames.last().unwrap());
    assert!(
        (east1 + 1.0).abs() < 0.1 && (north1 - 19.0).abs() < 0.1,
        "{east1} {north1}"
    );
    // Body x (forward) at the start: north, up on the map; body z (down) seen end-on.
    let arms: Vec<_> = vehicle
        .children()
        .filter(|n| n.attribute("class") == Some("arm"))
        .collect();
    assert_eq!(arms.len(), 3);
    let end = |a: &roxmltree::Node<'_, '_>| {
        (
            a.attribute("x2").unwrap().parse::<f64>().unwrap(),
            a.attribute("y2").unwrap().parse::<f64>().unwrap(),
        )
    };
    let (fx, fy) = end(&arms[0]);
    assert!(fx.abs() < 1.0 && fy < -20.0, "forward is north: {fx} {fy}");
    let (zx, zy) = end(&arms[2]);
    assert!(
        zx.abs() < 1.0 && zy.abs() < 1.0,
        "down is end-on from above: {zx} {zy}"
    );
    let times: Vec<String> = top
        .descendants()
        .filter(|n| n.attribute("class") == Some("time"))
        .map(|n| n.text().unwrap_or_default().to_string())
        .collect();
    assert_eq!(times.len(), 60);
    assert_eq!(times[0], "t = 0.0 s");

    let page = dir.join("cmp.html");
    quadsim_cli(
        &[
            "compare",
            "scenarios/report-5-apf-hierarchical.json",
            "--controllers",
            "hierarchical,geometric,passivity",
            "--report",
        ],
        &page,
    );
    let html = std::fs::read_to_string(&page).unwrap();
    let start = html.find("<figure id=\"animation\">").unwrap();
    let svg_start = html[start..].find("<svg ").unwrap() + start;
    let end = html[start..].find("</figure>").unwrap() + start;
    let svg_end = html[svg_start..end].rfind("</svg>").unwrap() + svg_start + 6;
    let doc = roxmltree::Document::parse(&html[svg_start..svg_end]).unwrap();
    let labels: Vec<&str> = by_class(&doc, "vehicle")
        .iter()
        .filter_map(|n| n.attribute("data-label"))
        .collect();
    assert_eq!(
        labels,
        [
            "hierarchical",
            "geometric",
            "passivity",
            "hierarchical",
            "geometric",
            "passivity"
        ],
        "each controller's vehicle in both views"
    );
}
