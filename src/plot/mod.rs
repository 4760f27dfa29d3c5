//! Figures and reports: the report's plots (position, velocity, attitude and rate errors,
//! thrust, torques, the APF forces, the error norm on a log scale, the trajectory from
//! above and from the side with the obstacles to scale) and the disturbances' (wind, drag,
//! the external wrench against its estimate) for one run or, overlaid, for the runs of a
//! comparison; a metric against a swept value for a batch; one self-contained
//! HTML page per job or comparison ([`report`]).
//!
//! Inputs are the stored results (Parquet) or a fresh run, turned into [`RunData`]; both
//! give the same bytes. World frame NED (z down): maps show north/east and altitude −z,
//! and every axis label says so.

pub mod report;
pub mod study;
pub mod svg;

use std::collections::HashMap;
use std::fmt::Write;

use serde_json::Value;

use crate::output::{ParquetError, Trajectory, read_parquet_columns};
use crate::runner::RunResult;
use crate::scenario::{BasicShapeFile, ObstacleFile, PlannerFile, ScenarioFile};
use svg::{Frame, PALETTE, Series, Svg, esc, ramp, range};

/// One run as the figures see it.
#[derive(Clone, Debug)]
pub struct RunData {
    /// Legend label (the controller, in a comparison).
    pub label: String,
    /// Columns by name (nulls as NaN).
    pub columns: HashMap<String, Vec<f64>>,
    /// The scenario as run (its canonical JSON).
    pub scenario: Option<ScenarioFile>,
    /// The summary JSON (outcome, metrics, events).
    pub summary: Value,
}

impl RunData {
    /// From a run just made (the CLI).
    pub fn from_result(label: &str, r: &RunResult) -> RunData {
        RunData::from_parts(
            label,
            &r.trajectory,
            &r.meta.scenario_json,
            crate::output::summary_json(&r.meta, &r.summary),
        )
    }

    fn from_parts(label: &str, t: &Trajectory, scenario_json: &str, summary: Value) -> RunData {
        let mut columns: HashMap<String, Vec<f64>> = t
            .set
            .columns()
            .zip(&t.columns)
            .map(|(c, v)| (c.name.to_string(), v.clone()))
            .collect();
        columns.insert(
            crate::output::CLEARANCE_COLUMN.0.to_string(),
            t.clearance.iter().map(|v| v.unwrap_or(f64::NAN)).collect(),
        );
        RunData {
            label: label.to_string(),
            columns,
            scenario: serde_json::from_str(scenario_json).ok(),
            summary,
        }
    }

    /// From a stored result (the service).
    pub fn from_parquet(label: &str, bytes: Vec<u8>) -> Result<RunData, ParquetError> {
        let (cols, meta) = read_parquet_columns(bytes)?;
        let kv: HashMap<String, String> = meta.into_iter().collect();
        Ok(RunData {
            label: label.to_string(),
            columns: cols.into_iter().collect(),
            scenario: kv
                .get("quadsim.scenario")
                .and_then(|s| serde_json::from_str(s).ok()),
            summary: kv
                .get("quadsim.summary")
                .and_then(|s| serde_json::from_str(s).ok())
                .unwrap_or(Value::Null),
        })
    }

    fn col(&self, name: &str) -> &[f64] {
        self.columns.get(name).map_or(&[], Vec::as_slice)
    }

    fn norm(&self, names: [&str; 3]) -> Vec<f64> {
        let [a, b, c] = names.map(|n| self.col(n));
        a.iter()
            .zip(b)
            .zip(c)
            .map(|((x, y), z)| (x * x + y * y + z * z).sqrt())
            .collect()
    }

    fn name(&self) -> String {
        self.summary["scenario"]
            .as_str()
            .map(str::to_string)
            .or_else(|| self.scenario.as_ref().map(|s| s.name.clone()))
            .unwrap_or_else(|| "unnamed".to_string())
    }
}

/// The figures, by the name in `…/plots/{name}.svg`, with what each shows.
pub const FIGURES: &[(&str, &str)] = &[
    (
        "position_error",
        "position error p − p_d per axis and its norm",
    ),
    (
        "velocity_error",
        "velocity error v − v_d per axis and its norm",
    ),
    ("attitude_error", "attitude error (e_η or e_R) per axis"),
    (
        "attitude_rate_error",
        "attitude-rate error (ė_η or e_Ω) per axis",
    ),
    ("thrust", "collective thrust"),
    ("torques", "body torques"),
    ("apf_forces", "APF attractive and repulsive forces per axis"),
    ("error_norm_log", "‖e_p‖ and ‖e_v‖ on a log scale"),
    (
        "trajectory_top",
        "the path from above (north–east), obstacles to scale",
    ),
    (
        "trajectory_side",
        "the path from the side (north–altitude), obstacles to scale",
    ),
    (
        "wind",
        "the wind per axis and its speed (runs with disturbances)",
    ),
    (
        "drag_force",
        "the aerodynamic drag force per axis and its norm (runs with disturbances)",
    ),
    (
        "external_force",
        "the external force acting (solid) and the estimator's (dashed), per axis",
    ),
    (
        "external_torque",
        "the external torque acting (solid) and the estimator's (dashed), per axis",
    ),
    (
        "rotor_speeds",
        "each rotor's speed (solid) and its command (dashed) (runs with rotors)",
    ),
    (
        "estimate_position_error",
        "the state estimate's position error per axis (solid) inside the filter's ±3σ (dashed) (runs with a state estimator)",
    ),
    (
        "estimate_velocity_error",
        "the state estimate's velocity error per axis (solid) inside the filter's ±3σ (dashed) (runs with a state estimator)",
    ),
    (
        "estimate_attitude_error",
        "the state estimate's attitude error per body axis (solid) inside the filter's ±3σ (dashed) (runs with a state estimator)",
    ),
];

/// The figures drawn only from the columns a disturbed or estimated run adds, with a
/// column each needs: a report leaves one out when no run has that column.
const OPTIONAL_FIGURES: &[(&str, &str)] = &[
    ("wind", "wind_x_m_s"),
    ("drag_force", "drag_x_n"),
    ("external_force", "f_hat_x_n"),
    ("external_torque", "tau_hat_x_nm"),
    ("rotor_speeds", "rotor_0_rad_s"),
    ("estimate_position_error", "est_err_x_m"),
    ("estimate_velocity_error", "est_err_vx_m_s"),
    ("estimate_attitude_error", "est_err_att_x_rad"),
];

/// True when figure `name` has something to draw for `runs` (every figure but the
/// disturbance ones always does; those need their columns in some run).
pub fn has_data(name: &str, runs: &[RunData]) -> bool {
    OPTIONAL_FIGURES
        .iter()
        .find(|(n, _)| *n == name)
        .is_none_or(|(_, column)| runs.iter().any(|r| r.columns.contains_key(*column)))
}

const AXES: [(&str, &str); 3] = [("x", "north"), ("y", "east"), ("z", "down")];

/// Figure `name` for `runs` (one run: per-axis lines; several: one line per run, overlaid).
/// `None` for an unknown name.
pub fn figure(name: &str, runs: &[RunData]) -> Option<String> {
    let first = runs.first()?;
    let title_of = |what: &str| {
        if runs.len() == 1 {
            format!("{} — {what}", first.name())
        } else {
            let labels: Vec<&str> = runs.iter().map(|r| r.label.as_str()).collect();
            format!("{} — {what} ({})", first.name(), labels.join(" vs "))
        }
    };
    let axis_figure =
        |what: &str, y_label: &str, cols: [&str; 3], axis_names: [&str; 3], norm: Option<&str>| {
            let mut series = Vec::new();
            if runs.len() == 1 {
                for (i, c) in cols.iter().enumerate() {
                    series.push(Series {
                        label: axis_names[i].to_string(),
                        color: PALETTE[i].to_string(),
                        dashed: false,
                        xs: first.col("t_s").to_vec(),
                        ys: first.col(c).to_vec(),
                    });
                }
                if let Some(n) = norm {
                    series.push(Series {
                        label: n.to_string(),
                        color: "#222222".to_string(),
                        dashed: true,
                        xs: first.col("t_s").to_vec(),
                        ys: first.norm(cols),
                    });
                }
                time_chart(name, &title_of(what), y_label, &series, false)
            } else {
                for (i, r) in runs.iter().enumerate() {
                    series.push(Series {
                        label: r.label.clone(),
                        color: PALETTE[i % PALETTE.len()].to_string(),
                        dashed: false,
                        xs: r.col("t_s").to_vec(),
                        ys: r.norm(cols),
                    });
                }
                let norm_label = format!("norm of {y_label}");
                time_chart(name, &title_of(what), &norm_label, &series, false)
            }
        };
    let svg = match name {
        "position_error" => axis_figure(
            "position error",
            "position error (m, NED)",
            ["ex_m", "ey_m", "ez_m"],
            ["e_x (north)", "e_y (east)", "e_z (down)"],
            Some("‖e_p‖"),
        ),
        "velocity_error" => axis_figure(
            "velocity error",
            "velocity error (m/s, NED)",
            ["evx_m_s", "evy_m_s", "evz_m_s"],
            ["e_vx (north)", "e_vy (east)", "e_vz (down)"],
            Some("‖e_v‖"),
        ),
        "attitude_error" => axis_figure(
            "attitude error",
            "attitude error (rad)",
            ["eatt_x_rad", "eatt_y_rad", "eatt_z_rad"],
            ["x (roll)", "y (pitch)", "z (yaw)"],
            None,
        ),
        "attitude_rate_error" => axis_figure(
            "attitude-rate error",
            "attitude-rate error (rad/s, body FRD)",
            ["erate_x_rad_s", "erate_y_rad_s", "erate_z_rad_s"],
            ["x (roll)", "y (pitch)", "z (yaw)"],
            None,
        ),
        "torques" => axis_figure(
            "body torques",
            "torque (N m, body FRD)",
            ["tau_x_nm", "tau_y_nm", "tau_z_nm"],
            ["τ_x", "τ_y", "τ_z"],
            None,
        ),
        "thrust" => {
            let series: Vec<Series> = runs
                .iter()
                .enumerate()
                .map(|(i, r)| Series {
                    label: if runs.len() == 1 {
                        "thrust".to_string()
                    } else {
                        r.label.clone()
                    },
                    color: PALETTE[i % PALETTE.len()].to_string(),
                    dashed: false,
                    xs: r.col("t_s").to_vec(),
                    ys: r.col("thrust_n").to_vec(),
                })
                .collect();
            time_chart(
                name,
                &title_of("collective thrust"),
                "thrust (N)",
                &series,
                false,
            )
        }
        "apf_forces" => {
            let mut series = Vec::new();
            for (i, r) in runs.iter().enumerate() {
                let prefix = if runs.len() == 1 {
                    String::new()
                } else {
                    format!("{}: ", r.label)
                };
                for (k, (a, dir)) in AXES.iter().enumerate() {
                    let color = if runs.len() == 1 {
                        PALETTE[k]
                    } else {
                        PALETTE[i % PALETTE.len()]
                    };
                    series.push(Series {
                        label: format!("{prefix}attractive {a} ({dir})"),
                        color: color.to_string(),
                        dashed: true,
                        xs: r.col("t_s").to_vec(),
                        ys: r.col(&format!("apf_att_{a}")).to_vec(),
                    });
                    series.push(Series {
                        label: format!("{prefix}repulsive {a} ({dir})"),
                        color: color.to_string(),
                        dashed: false,
                        xs: r.col("t_s").to_vec(),
                        ys: r.col(&format!("apf_rep_{a}")).to_vec(),
                    });
                }
            }
            time_chart(
                name,
                &title_of("APF forces (dashed attractive, solid repulsive)"),
                "APF force (m/s as a velocity command, NED)",
                &series,
                false,
            )
        }
        "error_norm_log" => {
            let mut series = Vec::new();
            for (i, r) in runs.iter().enumerate() {
                let prefix = if runs.len() == 1 {
                    String::new()
                } else {
                    format!("{}: ", r.label)
                };
                let (c1, c2) = if runs.len() == 1 {
                    (PALETTE[0], PALETTE[1])
                } else {
                    (PALETTE[i % PALETTE.len()], PALETTE[i % PALETTE.len()])
                };
                series.push(Series {
                    label: format!("{prefix}‖e_p‖ (m)"),
                    color: c1.to_string(),
                    dashed: false,
                    xs: r.col("t_s").to_vec(),
                    ys: r.norm(["ex_m", "ey_m", "ez_m"]),
                });
                series.push(Series {
                    label: format!("{prefix}‖e_v‖ (m/s)"),
                    color: c2.to_string(),
                    dashed: true,
                    xs: r.col("t_s").to_vec(),
                    ys: r.norm(["evx_m_s", "evy_m_s", "evz_m_s"]),
                });
            }
            time_chart(
                name,
                &title_of("tracking error, log scale"),
                "error norm (m, m/s; log scale)",
                &series,
                true,
            )
        }
        "wind" => axis_figure(
            "wind",
            "wind (m/s, NED)",
            ["wind_x_m_s", "wind_y_m_s", "wind_z_m_s"],
            ["w_x (north)", "w_y (east)", "w_z (down)"],
            Some("‖w‖"),
        ),
        "drag_force" => axis_figure(
            "aerodynamic drag",
            "drag force (N, NED)",
            ["drag_x_n", "drag_y_n", "drag_z_n"],
            ["x (north)", "y (east)", "z (down)"],
            Some("‖f_drag‖"),
        ),
        "external_force" => acting_and_estimated(
            name,
            &title_of("external force, acting (solid) and estimated (dashed)"),
            "external force (N, NED)",
            runs,
            [
                ["f_ext_x_n", "f_ext_y_n", "f_ext_z_n"],
                ["f_hat_x_n", "f_hat_y_n", "f_hat_z_n"],
            ],
            ["x (north)", "y (east)", "z (down)"],
        ),
        "external_torque" => acting_and_estimated(
            name,
            &title_of("external torque, acting (solid) and estimated (dashed)"),
            "external torque (N m, body FRD)",
            runs,
            [
                ["tau_ext_x_nm", "tau_ext_y_nm", "tau_ext_z_nm"],
                ["tau_hat_x_nm", "tau_hat_y_nm", "tau_hat_z_nm"],
            ],
            ["x (roll)", "y (pitch)", "z (yaw)"],
        ),
        "rotor_speeds" => rotor_speeds(name, &title_of("rotor speeds"), runs),
        "estimate_position_error" => error_within_bounds(
            name,
            &title_of("position estimate error and its ±3σ"),
            "p̂ − p (m, NED)",
            runs,
            ["est_err_x_m", "est_err_y_m", "est_err_z_m"],
            ["est_3sigma_x_m", "est_3sigma_y_m", "est_3sigma_z_m"],
            ["x (north)", "y (east)", "z (down)"],
        ),
        "estimate_velocity_error" => error_within_bounds(
            name,
            &title_of("velocity estimate error and its ±3σ"),
            "v̂ − v (m/s, NED)",
            runs,
            ["est_err_vx_m_s", "est_err_vy_m_s", "est_err_vz_m_s"],
            [
                "est_3sigma_vx_m_s",
                "est_3sigma_vy_m_s",
                "est_3sigma_vz_m_s",
            ],
            ["x (north)", "y (east)", "z (down)"],
        ),
        "estimate_attitude_error" => error_within_bounds(
            name,
            &title_of("attitude estimate error and its ±3σ"),
            "Log(Rᵀ R̂) (rad, body FRD)",
            runs,
            [
                "est_err_att_x_rad",
                "est_err_att_y_rad",
                "est_err_att_z_rad",
            ],
            [
                "est_3sigma_att_x_rad",
                "est_3sigma_att_y_rad",
                "est_3sigma_att_z_rad",
            ],
            ["x (roll)", "y (pitch)", "z (yaw)"],
        ),
        "trajectory_top" => map(name, runs, View::Top, &title_of("path from above")),
        "trajectory_side" => map(name, runs, View::Side, &title_of("path from the side")),
        _ => return None,
    };
    Some(svg)
}

/// Rotor speeds: one run, each rotor's speed (solid) and command (dashed) in its own
/// colour; several, each run's speeds in the run's colour (commands left out: four to
/// eight rotors a run already make many lines).
fn rotor_speeds(id: &str, title: &str, runs: &[RunData]) -> String {
    let mut series = Vec::new();
    let single = runs.len() == 1;
    for (k, r) in runs.iter().enumerate() {
        let rotors = (0..quadsim_core::rotor::MAX_ROTORS)
            .take_while(|i| r.columns.contains_key(&format!("rotor_{i}_rad_s")));
        for i in rotors {
            let color = PALETTE[if single { i } else { k } % PALETTE.len()];
            let prefix = if single {
                String::new()
            } else {
                format!("{}: ", r.label)
            };
            series.push(Series {
                label: format!("{prefix}rotor {i}"),
                color: color.to_string(),
                dashed: false,
                xs: r.col("t_s").to_vec(),
                ys: r.col(&format!("rotor_{i}_rad_s")).to_vec(),
            });
            if single {
                series.push(Series {
                    label: format!("rotor {i} command"),
                    color: color.to_string(),
                    dashed: true,
                    xs: r.col("t_s").to_vec(),
                    ys: r.col(&format!("rotor_{i}_cmd_rad_s")).to_vec(),
                });
            }
        }
    }
    time_chart(id, title, "rotor speed (rad/s)", &series, false)
}

/// Adds `ys` against `r`'s time as a series, unless the run has no such column (`ys`
/// empty).
fn push_in_time(
    series: &mut Vec<Series>,
    label: String,
    color: &str,
    dashed: bool,
    r: &RunData,
    ys: Vec<f64>,
) {
    if !ys.is_empty() {
        series.push(Series {
            label,
            color: color.to_string(),
            dashed,
            xs: r.col("t_s").to_vec(),
            ys,
        });
    }
}

/// An estimate's error against the filter's own bounds: one run, per axis (the error
/// solid, ±3σ dashed, one colour per axis); several, each run's error norm and its 3σ
/// norm (one colour per run).
fn error_within_bounds(
    id: &str,
    title: &str,
    y_label: &str,
    runs: &[RunData],
    error: [&str; 3],
    sigma3: [&str; 3],
    axis_names: [&str; 3],
) -> String {
    let mut series = Vec::new();
    let mut push = |label: String, color: &str, dashed: bool, r: &RunData, ys: Vec<f64>| {
        push_in_time(&mut series, label, color, dashed, r, ys);
    };
    if let [r] = runs {
        for (k, axis) in axis_names.iter().enumerate() {
            push(
                axis.to_string(),
                PALETTE[k],
                false,
                r,
                r.col(error[k]).to_vec(),
            );
            let bound = r.col(sigma3[k]).to_vec();
            let below = bound.iter().map(|b| -b).collect();
            push(format!("{axis} ±3σ"), PALETTE[k], true, r, bound);
            push(String::new(), PALETTE[k], true, r, below);
        }
    } else {
        for (i, r) in runs.iter().enumerate() {
            if r.col(error[0]).is_empty() {
                continue;
            }
            let color = PALETTE[i % PALETTE.len()];
            push(
                format!("{}: ‖error‖", r.label),
                color,
                false,
                r,
                r.norm(error),
            );
            push(format!("{}: ‖3σ‖", r.label), color, true, r, r.norm(sigma3));
        }
    }
    time_chart(id, title, y_label, &series, false)
}

/// A wrench against its estimate: one run, per axis (acting solid, estimated dashed, one
/// colour per axis); several, the two norms per run (one colour per run). A run without
/// disturbances has no acting-wrench columns (it is zero): only its estimate is drawn.
fn acting_and_estimated(
    id: &str,
    title: &str,
    y_label: &str,
    runs: &[RunData],
    [acting, estimated]: [[&str; 3]; 2],
    axis_names: [&str; 3],
) -> String {
    let mut series = Vec::new();
    let mut push = |label: String, color: &str, dashed: bool, r: &RunData, ys: Vec<f64>| {
        push_in_time(&mut series, label, color, dashed, r, ys);
    };
    if let [r] = runs {
        for (k, axis) in axis_names.iter().enumerate() {
            push(
                format!("{axis} acting"),
                PALETTE[k],
                false,
                r,
                r.col(acting[k]).to_vec(),
            );
            let ys = r.col(estimated[k]).to_vec();
            push(format!("{axis} estimated"), PALETTE[k], true, r, ys);
        }
    } else {
        for (i, r) in runs.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let norm = |cols: [&str; 3]| {
                if r.col(cols[0]).is_empty() {
                    Vec::new()
                } else {
                    r.norm(cols)
                }
            };
            push(
                format!("{}: ‖acting‖", r.label),
                color,
                false,
                r,
                norm(acting),
            );
            push(
                format!("{}: ‖estimated‖", r.label),
                color,
                true,
                r,
                norm(estimated),
            );
        }
    }
    time_chart(id, title, y_label, &series, false)
}

fn time_chart(id: &str, title: &str, y_label: &str, series: &[Series], log_y: bool) -> String {
    let x = range(series.iter().flat_map(|s| s.xs.iter().copied()), 0.0);
    let y = if log_y {
        let finite_pos = || {
            series
                .iter()
                .flat_map(|s| s.ys.iter().copied())
                .filter(|v| v.is_finite() && *v > 0.0)
        };
        let hi = finite_pos().fold(f64::NEG_INFINITY, f64::max);
        // Down to 12 decades below the largest value: the report's 1e-5 convergence shows,
        // round-off at 1e-300 does not flatten everything else.
        let lo = finite_pos().fold(f64::INFINITY, f64::min).max(hi * 1e-12);
        if hi.is_finite() && lo.is_finite() {
            let (a, b) = (lo.log10().floor(), hi.log10().ceil());
            (a, if b > a { b } else { a + 1.0 })
        } else {
            (-6.0, 0.0)
        }
    } else {
        range(series.iter().flat_map(|s| s.ys.iter().copied()), 0.05)
    };
    let f = Frame {
        title: title.to_string(),
        x_label: "time t (s)".to_string(),
        y_label: y_label.to_string(),
        x,
        y,
        log_y,
    };
    let mut svg = Svg::new(id, title);
    svg.axes(&f);
    for s in series {
        svg.series(&f, s);
    }
    svg.end_plot();
    if series.iter().all(|s| s.ys.iter().all(|v| !v.is_finite())) {
        svg.note("no data");
    }
    // A series without a label (the lower half of a ±3σ pair) has no legend entry.
    svg.legend(
        &series
            .iter()
            .filter(|s| !s.label.is_empty())
            .map(|s| (s.label.clone(), s.color.clone(), s.dashed))
            .collect::<Vec<_>>(),
    );
    svg.finish()
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum View {
    /// Horizontal east (y), vertical north (x): a map, north up.
    Top,
    /// Horizontal north (x), vertical altitude (−z).
    Side,
}

/// (horizontal, vertical) map coordinates of an NED point.
fn project(view: View, p: [f64; 3]) -> (f64, f64) {
    match view {
        View::Top => (p[1], p[0]),
        View::Side => (p[0], -p[2]),
    }
}

/// A drawn obstacle in map coordinates.
enum Outline {
    Circle { c: (f64, f64), r: f64 },
    Rect { min: (f64, f64), max: (f64, f64) },
    Dots(Vec<(f64, f64)>),
}

fn outlines(view: View, o: &ObstacleFile) -> Vec<(&'static str, Outline)> {
    let basic = |s: &BasicShapeFile| match s {
        BasicShapeFile::Cylinder(c) => cylinder(view, c.center_xy_m, c.radius_m, c.height_m),
        BasicShapeFile::Sphere(s) => ("sphere", sphere(view, s.center_m, s.radius_m)),
        BasicShapeFile::Box(b) => ("box", boxed(view, b.min_m, b.max_m)),
    };
    match o {
        ObstacleFile::Cylinder(c) => vec![cylinder(view, c.center_xy_m, c.radius_m, c.height_m)],
        ObstacleFile::Sphere(s) => vec![("sphere", sphere(view, s.center_m, s.radius_m))],
        ObstacleFile::Box(b) => vec![("box", boxed(view, b.min_m, b.max_m))],
        ObstacleFile::Points(p) => {
            // Up to 4 000 dots: enough to show the cloud's shape at 800 px.
            let step = (p.points_m.len() / 4000).max(1);
            vec![(
                "points",
                Outline::Dots(
                    p.points_m
                        .iter()
                        .step_by(step)
                        .map(|q| project(view, *q))
                        .collect(),
                ),
            )]
        }
        ObstacleFile::Sampled(s) => vec![basic(&s.shape)],
    }
}

fn cylinder(view: View, c: [f64; 2], r: f64, h: f64) -> (&'static str, Outline) {
    (
        "cylinder",
        match view {
            View::Top => Outline::Circle { c: (c[1], c[0]), r },
            View::Side => Outline::Rect {
                min: (c[0] - r, 0.0),
                max: (c[0] + r, h),
            },
        },
    )
}

fn sphere(view: View, c: [f64; 3], r: f64) -> Outline {
    Outline::Circle {
        c: project(view, c),
        r,
    }
}

fn boxed(view: View, lo: [f64; 3], hi: [f64; 3]) -> Outline {
    let (a, b) = (project(view, lo), project(view, hi));
    Outline::Rect {
        min: (a.0.min(b.0), a.1.min(b.1)),
        max: (a.0.max(b.0), a.1.max(b.1)),
    }
}

fn goal_of(s: &ScenarioFile) -> [f64; 3] {
    match &s.planner {
        PlannerFile::Poly7(p) => p.goal_m,
        PlannerFile::Poly7Waypoints(w) => w.waypoints.last().map_or([0.0; 3], |p| p.position_m),
        PlannerFile::MinSnap(w) => w.waypoints.last().map_or([0.0; 3], |p| p.position_m),
        PlannerFile::Sampled(s) => s.samples.position_m.last().copied().unwrap_or([0.0; 3]),
        PlannerFile::Apf(a) => a.goal_m,
    }
}

/// Where the vehicle was at `t_s` (linear interpolation along the samples).
fn position_at(r: &RunData, t_s: f64) -> Option<[f64; 3]> {
    let t = r.col("t_s");
    let i = t.partition_point(|v| *v < t_s);
    let pick = |k: usize| [r.col("x_m")[k], r.col("y_m")[k], r.col("z_m")[k]];
    if t.is_empty() {
        return None;
    }
    if i == 0 {
        return Some(pick(0));
    }
    if i >= t.len() {
        return Some(pick(t.len() - 1));
    }
    let u = (t_s - t[i - 1]) / (t[i] - t[i - 1]).max(f64::MIN_POSITIVE);
    let (a, b) = (pick(i - 1), pick(i));
    Some([0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * u))
}

fn map(id: &str, runs: &[RunData], view: View, title: &str) -> String {
    let first = &runs[0];
    let scenario = first.scenario.as_ref();
    let obstacles: Vec<(&'static str, Outline)> = scenario
        .map(|s| s.obstacles.iter().flat_map(|o| outlines(view, o)).collect())
        .unwrap_or_default();
    let start = scenario.map(|s| project(view, s.initial.position_m));
    let goal = scenario.map(|s| project(view, goal_of(s)));
    let paths: Vec<(Vec<f64>, Vec<f64>)> = runs
        .iter()
        .map(|r| {
            let pts: Vec<(f64, f64)> = (0..r.col("t_s").len())
                .map(|k| project(view, [r.col("x_m")[k], r.col("y_m")[k], r.col("z_m")[k]]))
                .collect();
            (
                pts.iter().map(|p| p.0).collect(),
                pts.iter().map(|p| p.1).collect(),
            )
        })
        .collect();
    // Bounds: every path, marker and obstacle (the ground's line is not a bound).
    let mut hs: Vec<f64> = paths.iter().flat_map(|p| p.0.iter().copied()).collect();
    let mut vs: Vec<f64> = paths.iter().flat_map(|p| p.1.iter().copied()).collect();
    for p in start.iter().chain(goal.iter()) {
        hs.push(p.0);
        vs.push(p.1);
    }
    for (_, o) in &obstacles {
        match o {
            Outline::Circle { c, r } => {
                hs.extend([c.0 - r, c.0 + r]);
                vs.extend([c.1 - r, c.1 + r]);
            }
            Outline::Rect { min, max } => {
                hs.extend([min.0, max.0]);
                vs.extend([min.1, max.1]);
            }
            Outline::Dots(d) => {
                hs.extend(d.iter().map(|p| p.0));
                vs.extend(d.iter().map(|p| p.1));
            }
        }
    }
    let (mut h, mut v) = (range(hs.into_iter(), 0.06), range(vs.into_iter(), 0.06));
    // Equal scales: widen the range that is short for its side of the plot box.
    let (pw, ph) = (svg::WIDTH - 78.0 - 24.0, svg::HEIGHT - 44.0 - 56.0);
    let (sh, sv) = (pw / (h.1 - h.0), ph / (v.1 - v.0));
    if sh < sv {
        let want = ph / sh;
        let mid = (v.0 + v.1) / 2.0;
        v = (mid - want / 2.0, mid + want / 2.0);
    } else {
        let want = pw / sv;
        let mid = (h.0 + h.1) / 2.0;
        h = (mid - want / 2.0, mid + want / 2.0);
    }
    let (x_label, y_label) = match view {
        View::Top => ("east y (m, NED)", "north x (m, NED)"),
        View::Side => ("north x (m, NED)", "altitude −z (m, NED z is down)"),
    };
    let f = Frame {
        title: title.to_string(),
        x_label: x_label.to_string(),
        y_label: y_label.to_string(),
        x: h,
        y: v,
        log_y: false,
    };
    let mut svg = Svg::new(id, title);
    svg.axes(&f);
    let scale = f.scale_x();
    let mut s = String::new();
    if view == View::Side && scenario.is_some_and(|sc| sc.ground) {
        let _ = write!(
            s,
            r##"<line class="ground" x1="0" y1="{y}" x2="{w}" y2="{y}" stroke="#8b5a2b" stroke-width="2"/>"##,
            y = round2(f.sy(0.0)),
            w = svg::WIDTH
        );
    }
    for (kind, o) in &obstacles {
        match o {
            Outline::Circle { c, r } => {
                let _ = write!(
                    s,
                    r##"<circle class="obstacle" data-kind="{kind}" data-center-m="{} {}" data-radius-m="{r}" cx="{}" cy="{}" r="{}" fill="#bbbbbb" fill-opacity="0.6" stroke="#555"/>"##,
                    c.0,
                    c.1,
                    round2(f.sx(c.0)),
                    round2(f.sy(c.1)),
                    round2(r * scale)
                );
            }
            Outline::Rect { min, max } => {
                let _ = write!(
                    s,
                    r##"<rect class="obstacle" data-kind="{kind}" data-min-m="{} {}" data-max-m="{} {}" x="{}" y="{}" width="{}" height="{}" fill="#bbbbbb" fill-opacity="0.6" stroke="#555"/>"##,
                    min.0,
                    min.1,
                    max.0,
                    max.1,
                    round2(f.sx(min.0)),
                    round2(f.sy(max.1)),
                    round2((max.0 - min.0) * scale),
                    round2((max.1 - min.1) * scale)
                );
            }
            Outline::Dots(d) => {
                let _ = write!(
                    s,
                    r##"<g class="obstacle" data-kind="{kind}" fill="#777">"##
                );
                for p in d {
                    let _ = write!(
                        s,
                        r#"<circle cx="{}" cy="{}" r="1.2"/>"#,
                        round2(f.sx(p.0)),
                        round2(f.sy(p.1))
                    );
                }
                s.push_str("</g>");
            }
        }
    }
    svg.raw(&s);
    let mut legend = Vec::new();
    if runs.len() == 1 {
        // One run: the path coloured by time, in 64 pieces (enough for a smooth ramp).
        let (hx, vy) = &paths[0];
        let t = first.col("t_s");
        let (t0, t1) = (
            t.first().copied().unwrap_or(0.0),
            t.last().copied().unwrap_or(1.0),
        );
        // The last index (none for a run with no sample: one diverged before its first).
        let last = hx.len().saturating_sub(1);
        let pieces = 64.min(last).max(1);
        for k in 0..pieces {
            let (a, b) = (
                k * last.max(1) / pieces,
                ((k + 1) * last.max(1) / pieces).min(last),
            );
            if b <= a {
                continue;
            }
            let tm = t.get((a + b) / 2).copied().unwrap_or(t0);
            let u = if t1 > t0 { (tm - t0) / (t1 - t0) } else { 0.0 };
            svg.series(
                &f,
                &Series {
                    label: format!("path {:.1}–{:.1} s", t[a], t[b]),
                    color: ramp(u),
                    dashed: false,
                    xs: hx[a..=b].to_vec(),
                    ys: vy[a..=b].to_vec(),
                },
            );
        }
        legend.push((
            format!("path, t = {t0:.0} s (dark) to {t1:.0} s (light)"),
            ramp(0.5),
            false,
        ));
    } else {
        for (i, (r, (hx, vy))) in runs.iter().zip(&paths).enumerate() {
            let color = PALETTE[i % PALETTE.len()].to_string();
            svg.series(
                &f,
                &Series {
                    label: r.label.clone(),
                    color: color.clone(),
                    dashed: false,
                    xs: hx.clone(),
                    ys: vy.clone(),
                },
            );
            legend.push((r.label.clone(), color, false));
        }
    }
    // Markers: start, goal, and the events that happened somewhere.
    let mut m = String::new();
    let mut placed = Vec::new();
    if let Some(p) = start {
        marker(&mut m, &mut placed, &f, "start", p, "#2ca02c");
    }
    if let Some(p) = goal {
        marker(&mut m, &mut placed, &f, "goal", p, "#d62728");
    }
    for r in runs {
        for e in r.summary["events"].as_array().into_iter().flatten() {
            let kind = e["kind"].as_str().unwrap_or("");
            let color = match kind {
                "local_minimum" => "#ff7f0e",
                "escape_started" | "escape_ended" => "#9467bd",
                "collision" => "#000000",
                _ => continue,
            };
            let at = e["position_m"]
                .as_array()
                .and_then(|a| {
                    let v: Vec<f64> = a.iter().filter_map(Value::as_f64).collect();
                    (v.len() == 3).then(|| [v[0], v[1], v[2]])
                })
                .or_else(|| e["t_s"].as_f64().and_then(|t| position_at(r, t)));
            if let Some(p) = at {
                marker(&mut m, &mut placed, &f, kind, project(view, p), color);
            }
        }
    }
    svg.raw(&m);
    svg.end_plot();
    for (label, color) in [("start", "#2ca02c"), ("goal", "#d62728")] {
        if start.is_some() {
            legend.push((label.to_string(), color.to_string(), false));
        }
    }
    if m.contains("local_minimum") {
        legend.push(("local minimum".to_string(), "#ff7f0e".to_string(), false));
    }
    if m.contains("escape_") {
        legend.push((
            "escape start / end".to_string(),
            "#9467bd".to_string(),
            false,
        ));
    }
    if m.contains("\"collision\"") {
        legend.push(("collision".to_string(), "#000000".to_string(), false));
    }
    svg.legend(&legend);
    svg.finish()
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

/// Draws a marker; its label moves down past labels already placed near it (a local
/// minimum and the escape that starts there share a point).
fn marker(
    out: &mut String,
    placed: &mut Vec<(f64, f64)>,
    f: &Frame,
    kind: &str,
    p: (f64, f64),
    color: &str,
) {
    let (x, y) = (f.sx(p.0), f.sy(p.1));
    let mut ty = y - 7.0;
    while placed
        .iter()
        .any(|(px, py)| (px - (x + 7.0)).abs() < 60.0 && (py - ty).abs() < 12.0)
    {
        ty += 13.0;
    }
    placed.push((x + 7.0, ty));
    let _ = write!(
        out,
        r#"<g class="marker" data-kind="{k}" data-at-m="{} {}"><circle cx="{x}" cy="{y}" r="5" fill="{color}" stroke="white" stroke-width="1.5"/><text x="{tx}" y="{ty}" font-size="11" fill="{color}">{label}</text></g>"#,
        p.0,
        p.1,
        k = esc(kind),
        x = round2(x),
        y = round2(y),
        tx = round2(x + 7.0),
        ty = round2(ty),
        label = esc(&kind.replace('_', " ")),
    );
}

#[cfg(test)]
mod tests {
    use std::collections::HashMap;

    use super::RunData;
    use super::report::run_report;

    /// A run with no sample (its inputs stopped being finite before the first was
    /// written) still has a report: every figure of it empty, none a panic.
    #[test]
    fn a_run_without_samples_has_a_report() {
        let doc = serde_json::json!({ "initial": { "position_m": [0, 0, -1] },
            "planner": { "type": "apf", "goal_m": [3, 0, -1] } });
        let run = RunData {
            label: "empty".into(),
            columns: HashMap::new(),
            scenario: crate::scenario::file_from_value(doc).ok(),
            summary: serde_json::json!({ "outcome": "diverged", "metrics": { "steps": 0 },
                "events": [{ "kind": "diverged", "reason": "non_finite_reference", "t_s": 0.0 }] }),
        };
        let page = run_report(&run);
        assert!(page.contains("<html"), "{}", &page[..page.len().min(200)]);
    }
}
