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

mod animation;
mod data;
mod map;
pub mod report;
pub mod study;
pub mod svg;

pub use data::RunData;
use map::{View, map};
use svg::{Frame, NORM_COLOR, PALETTE, SECOND_DASH, Series, Svg, range, style};

/// A figure: its name in `…/plots/{name}.svg`, and its caption, for one run (per-axis
/// lines) and for runs overlaid (a comparison: norms, one line per run).
#[derive(Clone, Copy, Debug)]
pub struct FigureDoc {
    /// The name.
    pub name: &'static str,
    /// What it draws for one run.
    pub one: &'static str,
    /// What it draws for several.
    pub overlaid: &'static str,
}

const fn doc(name: &'static str, one: &'static str, overlaid: &'static str) -> FigureDoc {
    FigureDoc {
        name,
        one,
        overlaid,
    }
}

/// The figures, in a report's order.
pub const FIGURES: &[FigureDoc] = &[
    doc(
        "position_error",
        "position error p − p_d per axis (NED) and its norm ‖e_p‖",
        "position error norm ‖p − p_d‖, one line per controller",
    ),
    doc(
        "velocity_error",
        "velocity error v − v_d per axis (NED) and its norm ‖e_v‖",
        "velocity error norm ‖v − v_d‖, one line per controller",
    ),
    doc(
        "attitude_error",
        "attitude error (e_η or e_R) per axis",
        "attitude error norm, one line per controller",
    ),
    doc(
        "attitude_rate_error",
        "attitude-rate error (ė_η or e_Ω) per body axis",
        "attitude-rate error norm, one line per controller",
    ),
    doc(
        "thrust",
        "collective thrust",
        "collective thrust, one line per controller",
    ),
    doc(
        "torques",
        "body torques per axis (FRD)",
        "body torque norm ‖τ‖, one line per controller",
    ),
    doc(
        "apf_forces",
        "APF attractive (dashed) and repulsive (solid) forces per axis (runs with the APF planner)",
        "APF attractive (dotted) and repulsive (the controller's line) force norms, per controller (runs with the APF planner)",
    ),
    doc(
        "error_norm_log",
        "‖e_p‖ (solid) and ‖e_v‖ (dashed) on a log scale",
        "‖e_p‖ (the controller's line) and ‖e_v‖ (dotted) on a log scale, per controller",
    ),
    doc(
        "trajectory_top",
        "the path from above (north–east), coloured by time, obstacles to scale",
        "each controller's path from above (north–east), obstacles to scale",
    ),
    doc(
        "trajectory_side",
        "the path from the side (north–altitude), coloured by time, obstacles to scale",
        "each controller's path from the side (north–altitude), obstacles to scale",
    ),
    doc(
        "animation",
        "the flight replayed (SMIL, in a browser): the vehicle's body axes (x forward, y right, z down) moving along the path from above and from the side, the time shown",
        "the flights replayed together (SMIL, in a browser): each controller's vehicle, its body axes, moving along its path from above and from the side, the time shown",
    ),
    doc(
        "wind",
        "the wind per axis (NED) and its speed (runs with wind)",
        "the wind speed ‖w‖ each controller flew in (one line for runs that met the same wind)",
    ),
    doc(
        "drag_force",
        "the aerodynamic drag force per axis (NED) and its norm (runs with drag)",
        "the drag force norm, one line per controller",
    ),
    doc(
        "external_force",
        "the external force acting (solid) and the estimator's (dashed), per axis (NED)",
        "the norms of the external force acting (the controller's line) and estimated (dotted)",
    ),
    doc(
        "external_torque",
        "the external torque acting (solid) and the estimator's (dashed), per body axis",
        "the norms of the external torque acting (the controller's line) and estimated (dotted)",
    ),
    doc(
        "rotor_speeds",
        "each rotor's speed (solid) and its command (dashed) (runs with rotors)",
        "each rotor's speed, in the controller's colour and dash (runs with rotors)",
    ),
    doc(
        "estimate_position_error",
        "the state estimate's position error per axis (solid) inside the filter's ±3σ (dashed) (runs with a state estimator)",
        "the norms of the position estimate's error (the controller's line) and of its 3σ (dotted)",
    ),
    doc(
        "estimate_velocity_error",
        "the state estimate's velocity error per axis (solid) inside the filter's ±3σ (dashed) (runs with a state estimator)",
        "the norms of the velocity estimate's error (the controller's line) and of its 3σ (dotted)",
    ),
    doc(
        "estimate_attitude_error",
        "the state estimate's attitude error per body axis (solid) inside the filter's ±3σ (dashed) (runs with a state estimator)",
        "the norms of the attitude estimate's error (the controller's line) and of its 3σ (dotted)",
    ),
];

/// The figures drawn only from the columns some runs have, with a column each needs.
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

/// The APF's force columns: every run has them, zero unless its planner is the APF.
const APF_COLUMNS: [&str; 6] = [
    "apf_att_x",
    "apf_att_y",
    "apf_att_z",
    "apf_rep_x",
    "apf_rep_y",
    "apf_rep_z",
];

/// True when figure `name` has something to draw for `runs`: the disturbance, rotor and
/// estimator figures need their columns in some run, the APF's a force that is not zero
/// throughout (a flight without the APF planner has none); the others always do.
pub fn has_data(name: &str, runs: &[RunData]) -> bool {
    if name == "apf_forces" {
        return runs.iter().any(|r| {
            APF_COLUMNS
                .iter()
                .any(|c| r.col(c).iter().any(|v| v.is_finite() && *v != 0.0))
        });
    }
    OPTIONAL_FIGURES
        .iter()
        .find(|(n, _)| *n == name)
        .is_none_or(|(_, column)| runs.iter().any(|r| r.columns.contains_key(*column)))
}

/// The caption of figure `name` for `runs` (one or overlaid).
pub fn caption(name: &str, runs: usize) -> Option<&'static str> {
    let f = FIGURES.iter().find(|f| f.name == name)?;
    Some(if runs == 1 { f.one } else { f.overlaid })
}

const AXES: [(&str, &str); 3] = [("x", "north"), ("y", "east"), ("z", "down")];

/// Series of `runs` overlaid, one per run in its [`style`] (a run whose values equal an
/// earlier one's, bit for bit, joins that line's label instead of hiding under it).
fn per_run(runs: &[RunData], ys: impl Fn(&RunData) -> Vec<f64>) -> Vec<Series> {
    let mut series: Vec<Series> = Vec::new();
    for (i, r) in runs.iter().enumerate() {
        let ys = ys(r);
        if ys.is_empty() {
            continue;
        }
        let xs = r.col("t_s").to_vec();
        let same = |s: &Series| {
            s.xs.len() == xs.len()
                && s.ys
                    .iter()
                    .zip(&ys)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
                && s.xs
                    .iter()
                    .zip(&xs)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
        };
        if let Some(s) = series.iter_mut().find(|s| same(s)) {
            s.label = format!("{} = {}", s.label, r.label);
            continue;
        }
        let (color, dash) = style(i);
        series.push(Series {
            label: r.label.clone(),
            color: color.to_string(),
            dash,
            xs,
            ys,
        });
    }
    series
}

/// Figure `name` for `runs` (one run: per-axis lines; several: one line per run, overlaid).
/// `None` for an unknown name, and for a figure the runs have nothing for
/// ([`has_data`]). Titles say what is drawn; the scenario and the runs are the page's.
pub fn figure(name: &str, runs: &[RunData]) -> Option<String> {
    let first = runs.first()?;
    if !has_data(name, runs) {
        return None;
    }
    let single = runs.len() == 1;
    let axis_figure =
        |what: &str, y_label: &str, cols: [&str; 3], axis_names: [&str; 3], norm: Option<&str>| {
            if single {
                let mut series = Vec::new();
                for (i, c) in cols.iter().enumerate() {
                    series.push(Series {
                        label: axis_names[i].to_string(),
                        color: PALETTE[i].to_string(),
                        dash: "",
                        xs: first.col("t_s").to_vec(),
                        ys: first.col(c).to_vec(),
                    });
                }
                if let Some(n) = norm {
                    series.push(Series {
                        label: n.to_string(),
                        color: NORM_COLOR.to_string(),
                        dash: "6 4",
                        xs: first.col("t_s").to_vec(),
                        ys: first.norm(cols),
                    });
                }
                time_chart(name, what, y_label, &series, false)
            } else {
                let series = per_run(runs, |r| {
                    if r.col(cols[0]).is_empty() {
                        Vec::new()
                    } else {
                        r.norm(cols)
                    }
                });
                time_chart(
                    name,
                    &format!("{what}, norm"),
                    &format!("norm of {y_label}"),
                    &series,
                    false,
                )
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
            let series = if single {
                vec![Series {
                    label: "thrust".to_string(),
                    color: PALETTE[0].to_string(),
                    dash: "",
                    xs: first.col("t_s").to_vec(),
                    ys: first.col("thrust_n").to_vec(),
                }]
            } else {
                per_run(runs, |r| r.col("thrust_n").to_vec())
            };
            time_chart(name, "collective thrust", "thrust (N)", &series, false)
        }
        "apf_forces" => {
            let mut series = Vec::new();
            if single {
                for (k, (a, dir)) in AXES.iter().enumerate() {
                    for (kind, dash) in [("attractive", "6 4"), ("repulsive", "")] {
                        let short = &kind[..3];
                        series.push(Series {
                            label: format!("{kind} {a} ({dir})"),
                            color: PALETTE[k].to_string(),
                            dash,
                            xs: first.col("t_s").to_vec(),
                            ys: first.col(&format!("apf_{short}_{a}")).to_vec(),
                        });
                    }
                }
            } else {
                series = pairs(
                    runs,
                    ("‖repulsive‖", ["apf_rep_x", "apf_rep_y", "apf_rep_z"]),
                    ("‖attractive‖", ["apf_att_x", "apf_att_y", "apf_att_z"]),
                );
            }
            time_chart(
                name,
                "APF forces",
                "APF force (m/s as a velocity command, NED)",
                &series,
                false,
            )
        }
        "error_norm_log" => {
            let series = if single {
                vec![
                    Series {
                        label: "‖e_p‖ (m)".to_string(),
                        color: PALETTE[0].to_string(),
                        dash: "",
                        xs: first.col("t_s").to_vec(),
                        ys: first.norm(["ex_m", "ey_m", "ez_m"]),
                    },
                    Series {
                        label: "‖e_v‖ (m/s)".to_string(),
                        color: PALETTE[1].to_string(),
                        dash: "6 4",
                        xs: first.col("t_s").to_vec(),
                        ys: first.norm(["evx_m_s", "evy_m_s", "evz_m_s"]),
                    },
                ]
            } else {
                pairs(
                    runs,
                    ("‖e_p‖ (m)", ["ex_m", "ey_m", "ez_m"]),
                    ("‖e_v‖ (m/s)", ["evx_m_s", "evy_m_s", "evz_m_s"]),
                )
            };
            time_chart(
                name,
                "tracking error, log scale",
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
            "external force, acting and estimated",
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
            "external torque, acting and estimated",
            "external torque (N m, body FRD)",
            runs,
            [
                ["tau_ext_x_nm", "tau_ext_y_nm", "tau_ext_z_nm"],
                ["tau_hat_x_nm", "tau_hat_y_nm", "tau_hat_z_nm"],
            ],
            ["x (roll)", "y (pitch)", "z (yaw)"],
        ),
        "rotor_speeds" => rotor_speeds(name, "rotor speeds", runs),
        "estimate_position_error" => error_within_bounds(
            name,
            "position estimate error and its ±3σ",
            "p̂ − p (m, NED)",
            runs,
            ["est_err_x_m", "est_err_y_m", "est_err_z_m"],
            ["est_3sigma_x_m", "est_3sigma_y_m", "est_3sigma_z_m"],
            ["x (north)", "y (east)", "z (down)"],
        ),
        "estimate_velocity_error" => error_within_bounds(
            name,
            "velocity estimate error and its ±3σ",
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
            "attitude estimate error and its ±3σ",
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
        "trajectory_top" => map(name, runs, View::Top, "path from above", None),
        "trajectory_side" => map(name, runs, View::Side, "path from the side", None),
        "animation" => animation::animation(runs),
        _ => return None,
    };
    Some(svg)
}

/// Two norms per run, overlaid: the first in the run's [`style`], the second in its colour
/// and [`SECOND_DASH`]. A run without the columns draws nothing.
fn pairs(
    runs: &[RunData],
    (first, a): (&str, [&str; 3]),
    (second, b): (&str, [&str; 3]),
) -> Vec<Series> {
    let mut series = Vec::new();
    let mut push =
        |label: String, color: &str, dash: &'static str, r: &RunData, cols: [&str; 3]| {
            if !r.col(cols[0]).is_empty() {
                push_in_time(&mut series, label, color, dash, r, r.norm(cols));
            }
        };
    for (i, r) in runs.iter().enumerate() {
        let (color, dash) = style(i);
        push(format!("{}: {first}", r.label), color, dash, r, a);
        push(format!("{}: {second}", r.label), color, SECOND_DASH, r, b);
    }
    series
}

/// Rotor speeds: one run, each rotor's speed (solid) and command (dashed) in its own
/// colour; several, each run's speeds in the run's style (commands left out: four to
/// eight rotors a run already make many lines).
fn rotor_speeds(id: &str, title: &str, runs: &[RunData]) -> String {
    let mut series = Vec::new();
    let single = runs.len() == 1;
    for (k, r) in runs.iter().enumerate() {
        let rotors = (0..quadsim_core::rotor::MAX_ROTORS)
            .take_while(|i| r.columns.contains_key(&format!("rotor_{i}_rad_s")));
        for i in rotors {
            let (color, dash) = if single {
                (PALETTE[i % PALETTE.len()], "")
            } else {
                style(k)
            };
            let label = if single {
                format!("rotor {i}")
            } else if i == 0 {
                // One legend entry a run: its rotors share its style.
                format!("{}: rotors", r.label)
            } else {
                String::new()
            };
            series.push(Series {
                label,
                color: color.to_string(),
                dash,
                xs: r.col("t_s").to_vec(),
                ys: r.col(&format!("rotor_{i}_rad_s")).to_vec(),
            });
            if single {
                series.push(Series {
                    label: format!("rotor {i} command"),
                    color: color.to_string(),
                    dash: "6 4",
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
    dash: &'static str,
    r: &RunData,
    ys: Vec<f64>,
) {
    if !ys.is_empty() {
        series.push(Series {
            label,
            color: color.to_string(),
            dash,
            xs: r.col("t_s").to_vec(),
            ys,
        });
    }
}

/// An estimate's error against the filter's own bounds: one run, per axis (the error
/// solid, ±3σ dashed as one line of two branches, one colour per axis); several, each
/// run's error norm and its 3σ norm ([`pairs`]).
fn error_within_bounds(
    id: &str,
    title: &str,
    y_label: &str,
    runs: &[RunData],
    error: [&str; 3],
    sigma3: [&str; 3],
    axis_names: [&str; 3],
) -> String {
    let series = if let [r] = runs {
        let mut series = Vec::new();
        for (k, axis) in axis_names.iter().enumerate() {
            let e = r.col(error[k]).to_vec();
            push_in_time(&mut series, axis.to_string(), PALETTE[k], "", r, e);
            let bound = r.col(sigma3[k]);
            if bound.is_empty() {
                continue;
            }
            // +3σ, a break (NaN), then −3σ: one series, one legend entry.
            let t = r.col("t_s");
            let xs: Vec<f64> = t.iter().chain([&f64::NAN]).chain(t).copied().collect();
            let ys: Vec<f64> = bound
                .iter()
                .copied()
                .chain([f64::NAN])
                .chain(bound.iter().map(|b| -b))
                .collect();
            series.push(Series {
                label: format!("{axis} ±3σ"),
                color: PALETTE[k].to_string(),
                dash: "6 4",
                xs,
                ys,
            });
        }
        series
    } else {
        pairs(runs, ("‖error‖", error), ("‖3σ‖", sigma3))
    };
    time_chart(id, title, y_label, &series, false)
}

/// A wrench against its estimate: one run, per axis (acting solid, estimated dashed, one
/// colour per axis); several, the two norms per run ([`pairs`]). A run without
/// disturbances has no acting-wrench columns (it is zero): only its estimate is drawn.
fn acting_and_estimated(
    id: &str,
    title: &str,
    y_label: &str,
    runs: &[RunData],
    [acting, estimated]: [[&str; 3]; 2],
    axis_names: [&str; 3],
) -> String {
    let series = if let [r] = runs {
        let mut series = Vec::new();
        for (k, axis) in axis_names.iter().enumerate() {
            let a = r.col(acting[k]).to_vec();
            push_in_time(&mut series, format!("{axis} acting"), PALETTE[k], "", r, a);
            let e = r.col(estimated[k]).to_vec();
            push_in_time(
                &mut series,
                format!("{axis} estimated"),
                PALETTE[k],
                "6 4",
                r,
                e,
            );
        }
        series
    } else {
        pairs(runs, ("‖acting‖", acting), ("‖estimated‖", estimated))
    };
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
        x_categories: Vec::new(),
    };
    let mut svg = Svg::new(id, title);
    svg.axes(&f);
    for s in series {
        svg.series(&f, s);
    }
    svg.end_plot();
    if series.iter().all(|s| s.ys.iter().all(|v| !v.is_finite())) {
        // A run that ended before its first sample (its inputs were not finite).
        svg.note("no finite sample");
    }
    svg.legend(&Svg::keys(series));
    svg.finish()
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
