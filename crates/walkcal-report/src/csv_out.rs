//! The report's data as CSV files, a few per log, units in the column names (`_mps`, `_radps`,
//! `_s`, `_mm`, `_m`, `_m2`): what the HTML draws, for a spreadsheet or a paper's plots.

use crate::read::{Content, LogReport};
use walkcal_core::gait::PARAM_SPECS;

/// One CSV file: its name (in the CSV folder) and its text.
#[derive(Debug, Clone, PartialEq)]
pub struct CsvFile {
    /// File name.
    pub name: String,
    /// Its text.
    pub text: String,
}

/// The unit suffix of a mode's speeds in column names.
fn unit_suffix(l: &LogReport) -> &'static str {
    if l.unit() == "rad/s" { "radps" } else { "mps" }
}

/// Builds one file from a header and rows (the csv crate quotes what needs it).
fn file(name: String, header: &[String], rows: Vec<Vec<String>>) -> Option<CsvFile> {
    if rows.is_empty() {
        return None;
    }
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(header).ok()?;
    for r in rows {
        w.write_record(&r).ok()?;
    }
    let bytes = w.into_inner().ok()?;
    Some(CsvFile {
        name,
        text: String::from_utf8(bytes).ok()?,
    })
}

fn cols(names: &[&str], u: &str) -> Vec<String> {
    names.iter().map(|n| n.replace("{u}", u)).collect()
}

/// Every CSV file of one log; `stem` prefixes their names.
pub fn files(l: &LogReport, stem: &str) -> Vec<CsvFile> {
    let u = unit_suffix(l);
    let s = &l.state;
    let mut out = Vec::new();
    let mut header = cols(
        &[
            "robot_time_s",
            "stage",
            "requested_{u}",
            "measured_{u}",
            "fell",
            "robot_seconds_s",
        ],
        u,
    );
    header.extend(PARAM_SPECS.iter().map(|p| format!("{}_mm", p.name)));
    out.extend(file(
        format!("{stem}-measurements.csv"),
        &header,
        s.measurements
            .iter()
            .map(|m| {
                let mut r = vec![
                    m.robot_s.to_string(),
                    m.stage
                        .map_or(String::new(), |k| format!("{k:?}").to_lowercase()),
                    m.requested.to_string(),
                    m.value.to_string(),
                    m.fell.to_string(),
                    m.robot_seconds.to_string(),
                ];
                r.extend(
                    (0..PARAM_SPECS.len())
                        .map(|k| m.params.map_or(String::new(), |p| p.get(k).to_string())),
                );
                r
            })
            .collect(),
    ));
    out.extend(file(
        format!("{stem}-stages.csv"),
        &cols(
            &[
                "stage",
                "detail",
                "measurements",
                "robot_seconds_s",
                "best_speed_{u}",
                "falls",
                "ended",
            ],
            u,
        ),
        s.stages
            .iter()
            .enumerate()
            .map(|(i, st)| {
                vec![
                    format!("{:?}", st.stage).to_lowercase(),
                    st.detail.clone(),
                    st.evaluations.to_string(),
                    st.robot_seconds.to_string(),
                    st.best_speed.map_or(String::new(), |b| b.to_string()),
                    l.falls_per_stage.get(i).copied().unwrap_or(0).to_string(),
                    st.reason.clone().unwrap_or_default(),
                ]
            })
            .collect(),
    ));
    out.extend(file(
        format!("{stem}-trace.csv"),
        &cols(
            &[
                "stage_index",
                "stage",
                "proposal",
                "scale",
                "candidate_energy",
                "accepted",
            ],
            u,
        ),
        s.trace
            .iter()
            .map(|p| {
                vec![
                    p.stage_index.to_string(),
                    format!("{:?}", p.stage).to_lowercase(),
                    p.iteration.to_string(),
                    p.scale.to_string(),
                    p.candidate_energy.to_string(),
                    p.accepted.to_string(),
                ]
            })
            .collect(),
    ));
    match &l.content {
        Content::Calibration(c) => {
            out.extend(file(
                format!("{stem}-races.csv"),
                &cols(
                    &[
                        "race",
                        "interval",
                        "v_l_{u}",
                        "v_u_{u}",
                        "candidate",
                        "n",
                        "falls",
                        "mean_score",
                        "mean_score_ci95",
                        "speed_low_end_{u}",
                        "speed_high_end_{u}",
                        "handed_over",
                        "left_because",
                    ],
                    u,
                ),
                c.races
                    .iter()
                    .enumerate()
                    .flat_map(|(k, r)| {
                        r.candidates.iter().enumerate().map(move |(j, cand)| {
                            let (i, lo, hi) = r.interval.map_or(
                                (String::new(), String::new(), String::new()),
                                |(i, lo, hi)| (i.to_string(), lo.to_string(), hi.to_string()),
                            );
                            vec![
                                k.to_string(),
                                i,
                                lo,
                                hi,
                                cand.label.clone(),
                                cand.n.to_string(),
                                cand.falls.to_string(),
                                cand.mean.to_string(),
                                cand.ci95.to_string(),
                                cand.mean_speeds.0.to_string(),
                                cand.mean_speeds.1.to_string(),
                                (j == r.chosen).to_string(),
                                cand.dropped.clone().unwrap_or_default(),
                            ]
                        })
                    })
                    .collect(),
            ));
            out.extend(file(
                format!("{stem}-response.csv"),
                &cols(&["requested_{u}", "obtained_{u}", "set"], u),
                c.validation
                    .points
                    .iter()
                    .map(|p| {
                        vec![
                            p.requested.to_string(),
                            p.obtained.to_string(),
                            p.set.map_or(String::new(), |s| s.to_string()),
                        ]
                    })
                    .collect(),
            ));
            out.extend(file(
                format!("{stem}-boundaries.csv"),
                &cols(&["requested_{u}", "below_{u}", "above_{u}", "jump_{u}"], u),
                c.validation
                    .boundaries
                    .iter()
                    .map(|&(v, b, a)| {
                        vec![
                            v.to_string(),
                            b.to_string(),
                            a.to_string(),
                            (b - a).abs().to_string(),
                        ]
                    })
                    .collect(),
            ));
        }
        Content::Odometry(o) => {
            if let Some(t) = &o.table {
                out.extend(file(
                    format!("{stem}-odometry.csv"),
                    &cols(
                        &[
                            "requested_{u}",
                            "obtained_mean_{u}",
                            "obtained_sd_{u}",
                            "n",
                            "own_turn_radps",
                            "own_turn_sd_radps",
                        ],
                        u,
                    ),
                    t.rows
                        .iter()
                        .map(|r| {
                            let turn = |x: f64| {
                                if o.table_logged {
                                    x.to_string()
                                } else {
                                    String::new()
                                }
                            };
                            vec![
                                r.requested.to_string(),
                                r.mean.to_string(),
                                r.stdev.to_string(),
                                r.n.to_string(),
                                turn(r.yaw_drift_radps),
                                turn(r.yaw_drift_stdev_radps),
                            ]
                        })
                        .collect(),
                ));
            }
        }
        Content::Localization(loc) => {
            let stat_row = |c: &str, t: &str, s: &walkcal_core::localize::ErrorStats| {
                vec![
                    c.to_string(),
                    t.to_string(),
                    s.runs.to_string(),
                    s.mean_mm.to_string(),
                    s.mean_ci95_mm.to_string(),
                    s.stdev_mm.to_string(),
                    s.median_mm.to_string(),
                    s.max_mm.to_string(),
                    s.heading_mean_deg.to_string(),
                    s.nees_in_band.to_string(),
                    s.nees_above_band.to_string(),
                    s.falls.to_string(),
                ]
            };
            let mut rows: Vec<Vec<String>> = loc
                .table
                .conditions
                .iter()
                .map(|(c, s)| stat_row(c, "all", s))
                .collect();
            rows.extend(
                loc.table
                    .by_trajectory
                    .iter()
                    .map(|(c, t, s)| stat_row(c, t, s)),
            );
            out.extend(file(
                format!("{stem}-localization.csv"),
                &cols(
                    &[
                        "condition",
                        "trajectory",
                        "runs",
                        "mean_mm",
                        "mean_ci95_mm",
                        "stdev_mm",
                        "median_mm",
                        "max_mm",
                        "heading_mean_deg",
                        "nees_in_band_share",
                        "nees_above_band_share",
                        "falls",
                    ],
                    u,
                ),
                rows,
            ));
            out.extend(file(
                format!("{stem}-tracks.csv"),
                &cols(
                    &[
                        "condition",
                        "trajectory",
                        "seed",
                        "step",
                        "true_x_m",
                        "true_y_m",
                        "true_heading_rad",
                        "estimate_x_m",
                        "estimate_y_m",
                        "estimate_heading_rad",
                        "cov_xx_m2",
                        "cov_xy_m2",
                        "cov_yy_m2",
                    ],
                    u,
                ),
                loc.runs
                    .iter()
                    .flat_map(|r| {
                        r.track.iter().enumerate().map(move |(k, p)| {
                            let mut v = vec![
                                r.condition.clone(),
                                r.trajectory.clone(),
                                r.seed.to_string(),
                                k.to_string(),
                            ];
                            v.extend(p.truth.iter().map(|x| x.to_string()));
                            v.extend(p.estimate.iter().map(|x| x.to_string()));
                            v.extend(p.cov_xy.iter().map(|x| x.to_string()));
                            v
                        })
                    })
                    .collect(),
            ));
        }
        Content::Unreadable | Content::Other => {}
    }
    out
}
