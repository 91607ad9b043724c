//! A session log read for a report: its header, the state its events fold into (the same
//! [`SessionState`] `walkcal replay --summary` prints), and what the report shows of its kind
//! of session. A log that cannot be read whole is read as far as it goes, and what could not be
//! read is said in [`LogReport::problems`].

use std::path::Path;
use walkcal_core::event::{CandidateStats, Event, StageKind};
use walkcal_core::localize::{Field, RecomputedRun, Table3, recompute};
use walkcal_core::odometry::OdometryTable;
use walkcal_core::session::log::{LogHeader, parse_log};
use walkcal_core::session::state::{SessionState, SessionSummary, Validation};

/// One log, read for the report.
#[derive(Debug, Clone)]
pub struct LogReport {
    /// The log's path as given.
    pub path: String,
    /// Its header, if the first line could be read.
    pub header: Option<LogHeader>,
    /// What could not be read, one sentence each (a bad header, bad lines, a cut last line).
    pub problems: Vec<String>,
    /// The events folded, as `walkcal replay` folds them.
    pub state: SessionState,
    /// What `walkcal replay --summary --json` prints of it (with `--skip-bad`).
    pub summary: Option<SessionSummary>,
    /// Each stage's falls, in stage order (as the summary's stages).
    pub falls_per_stage: Vec<usize>,
    /// Measurements the fall guard stopped before the robot fell.
    pub stumbles: usize,
    /// Robot time at which each stage started, s (as the summary's stages).
    pub stage_starts_s: Vec<f64>,
    /// What the report shows of the session's kind.
    pub content: Content,
}

/// What a report shows of a session, by its command.
#[derive(Debug, Clone)]
pub enum Content {
    /// Nothing could be read.
    Unreadable,
    /// A calibration.
    Calibration(Calibration),
    /// Odometry sampling.
    Odometry(OdometrySession),
    /// A localization experiment.
    Localization(Localization),
    /// A command this report does not know (its summary is still shown).
    Other,
}

/// A calibration's races, validation and promises.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// Every confirmation race, in order.
    pub races: Vec<Race>,
    /// What the validation measured.
    pub validation: Validation,
    /// The top request of the response (the highest interval's upper end), if stage 2 ran.
    pub top_request: Option<f64>,
    /// What the calibration promised and whether it was met.
    pub promises: Vec<Promise>,
}

/// One confirmation race.
#[derive(Debug, Clone)]
pub struct Race {
    /// Its stage (stage 1's maximization, or a set of stage 2).
    pub stage: StageKind,
    /// Stage 2's interval (index, v_l, v_u).
    pub interval: Option<(usize, f64, f64)>,
    /// Every candidate.
    pub candidates: Vec<CandidateStats>,
    /// The one handed over.
    pub chosen: usize,
    /// Every candidate fell.
    pub all_fell: bool,
}

/// Something the calibration promised.
#[derive(Debug, Clone, PartialEq)]
pub struct Promise {
    /// What was promised.
    pub what: String,
    /// Met, not met, or not known (the run did not get that far).
    pub met: Option<bool>,
    /// The figures.
    pub detail: String,
}

/// An odometry sampling session.
#[derive(Debug, Clone)]
pub struct OdometrySession {
    /// `calibrated` or `default`.
    pub walk: String,
    /// The table the sampling wrote, as logged (logs made before it was logged: the table
    /// folded from the measurements, without the walk's own turn).
    pub table: Option<OdometryTable>,
    /// The table came from the log's own record of it.
    pub table_logged: bool,
    /// Every measurement: requested, measured (0 if the robot fell), fell.
    pub measurements: Vec<(f64, f64, bool)>,
}

/// A localization experiment.
#[derive(Debug, Clone)]
pub struct Localization {
    /// Every complete run, recomputed from the logged inputs.
    pub runs: Vec<RecomputedRun>,
    /// Table 3 of them.
    pub table: Table3,
    /// The field (from the header; the default field when the header has none).
    pub field: Field,
}

impl LogReport {
    /// Reads the log at `path`; never fails: what cannot be read is in `problems`.
    pub fn read(path: &Path) -> Self {
        let shown = path.display().to_string();
        let unreadable = |why: String| LogReport {
            path: shown.clone(),
            header: None,
            problems: vec![why],
            state: SessionState::new(),
            summary: None,
            falls_per_stage: Vec::new(),
            stumbles: 0,
            stage_starts_s: Vec::new(),
            content: Content::Unreadable,
        };
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => return unreadable(format!("cannot read log {shown}: {e}")),
        };
        let log = match parse_log(path, &bytes, true) {
            Ok(l) => l,
            Err(e) => return unreadable(e.to_string()),
        };
        let mut problems: Vec<String> = log
            .bad_lines
            .iter()
            .map(|(line, why)| format!("log {shown} line {line} could not be read: {why}"))
            .collect();
        problems.extend(
            log.warnings
                .iter()
                .filter(|w| !w.contains("skipped"))
                .cloned(),
        );
        let mut state = SessionState::new();
        let mut falls_per_stage = Vec::new();
        let mut stumbles = 0;
        let mut stage_starts_s = Vec::new();
        let mut races = Vec::new();
        let mut odometry_table = None;
        let mut odometry_measured = Vec::new();
        for r in &log.records {
            state.apply(r.robot_s, &r.event);
            match &r.event {
                Event::StageStarted { .. } => {
                    falls_per_stage.push(0);
                    stage_starts_s.push(r.robot_s);
                }
                Event::Measured {
                    requested,
                    value,
                    fell,
                    stumbled,
                    ..
                } => {
                    stumbles += usize::from(*stumbled);
                    if *fell && let Some(f) = falls_per_stage.last_mut() {
                        *f += 1;
                    }
                    if state
                        .stage()
                        .is_some_and(|s| s.stage == StageKind::Odometry)
                    {
                        odometry_measured.push((*requested, *value, *fell));
                    }
                }
                Event::Confirmed {
                    candidates,
                    chosen,
                    all_fell,
                } => {
                    let stage = state.stage().map_or(StageKind::Maximize, |s| s.stage);
                    races.push(Race {
                        stage,
                        interval: (stage == StageKind::Response)
                            .then(|| state.speed_intervals.last().copied())
                            .flatten(),
                        candidates: candidates.clone(),
                        chosen: *chosen,
                        all_fell: *all_fell,
                    });
                }
                Event::OdometrySampled { table } => odometry_table = Some(table.clone()),
                _ => {}
            }
        }
        let h = &log.header;
        let content = match h.command.as_str() {
            "calibrate" => Content::Calibration(calibration(&state, h, races)),
            "odometry" => Content::Odometry(OdometrySession {
                walk: h
                    .command_options
                    .get("walk")
                    .and_then(|w| w.as_str())
                    .unwrap_or("calibrated")
                    .to_string(),
                table_logged: odometry_table.is_some(),
                table: odometry_table.or_else(|| folded_table(&odometry_measured)),
                measurements: odometry_measured,
            }),
            "localize" => {
                let lines = log.lines.iter().copied();
                match recompute(lines.zip(log.records.iter().map(|r| &r.event))) {
                    Ok(runs) => {
                        let field = h
                            .command_options
                            .get("field")
                            .and_then(|f| serde_json::from_value::<Field>(f.clone()).ok())
                            .unwrap_or_default();
                        Content::Localization(Localization {
                            table: Table3::of(&runs),
                            runs,
                            field,
                        })
                    }
                    Err(e) => {
                        problems.push(format!(
                            "log {shown}, {e}: its localization runs are not shown"
                        ));
                        Content::Other
                    }
                }
            }
            _ => Content::Other,
        };
        LogReport {
            path: shown,
            summary: Some(state.summary()),
            header: Some(log.header),
            problems,
            state,
            falls_per_stage,
            stumbles,
            stage_starts_s,
            content,
        }
    }

    /// The mode's unit (m/s or rad/s).
    pub fn unit(&self) -> &'static str {
        self.header.as_ref().map_or("m/s", |h| h.mode.unit())
    }
}

/// The odometry table of an older log, folded from its measurements: per requested speed the
/// mean and sample standard deviation of the speeds measured (falls left out).
fn folded_table(measured: &[(f64, f64, bool)]) -> Option<OdometryTable> {
    let mut by: Vec<(f64, Vec<f64>)> = Vec::new();
    for &(req, v, fell) in measured {
        if fell || v <= 0.0 {
            continue;
        }
        match by.iter_mut().find(|(r, _)| (*r - req).abs() < 1e-12) {
            Some((_, vs)) => vs.push(v),
            None => by.push((req, vec![v])),
        }
    }
    if by.is_empty() {
        return None;
    }
    by.sort_by(|a, b| a.0.total_cmp(&b.0));
    let rows: Vec<walkcal_core::odometry::OdometryRow> = by
        .into_iter()
        .map(|(requested, vs)| {
            let (mean, stdev) = walkcal_core::odometry::mean_stdev(&vs);
            walkcal_core::odometry::OdometryRow {
                requested,
                mean,
                stdev,
                n: vs.len(),
                yaw_drift_radps: 0.0,
                yaw_drift_stdev_radps: 0.0,
                own_turn_probes: 0,
                own_turn_pooled: 0,
                heading_hold_radps: 0.0,
            }
        })
        .collect();
    Some(OdometryTable {
        model_error: walkcal_core::odometry::model_error(&rows),
        robot_seconds: 0.0,
        rows,
    })
}

/// A calibration's validation and promises.
fn calibration(state: &SessionState, h: &LogHeader, races: Vec<Race>) -> Calibration {
    let opts = h.options.as_ref();
    let validation = state.validation(opts.map_or(usize::MAX, |o| o.response_points));
    let top_request = state.speed_intervals.iter().map(|i| i.2).reduce(f64::max);
    let unit = h.mode.unit();
    let mut promises = Vec::new();
    if let Some(budget_s) = opts.and_then(|o| o.budget_s) {
        let longest = state
            .measurements
            .iter()
            .map(|m| m.robot_seconds)
            .fold(0.0, f64::max);
        promises.push(Promise {
            what: format!(
                "stop within one measurement of the {:.1} robot min budget",
                budget_s / 60.0
            ),
            met: Some(state.robot_seconds - longest <= budget_s + 1e-9),
            detail: format!(
                "{:.1} robot min used, the longest measurement {:.1} s",
                state.robot_seconds / 60.0,
                longest
            ),
        });
    }
    if let Some(race) = races.iter().find(|r| r.stage == StageKind::Maximize) {
        let chosen = &race.candidates[race.chosen.min(race.candidates.len() - 1)];
        promises.push(Promise {
            what: "hand over a top-speed set that walked its confirmation without a fall".into(),
            met: Some(chosen.falls == 0),
            detail: format!(
                "the {} set: {} measurements, {} falls",
                chosen.label, chosen.n, chosen.falls
            ),
        });
    }
    match (top_request, validation.max_jump()) {
        (Some(top), Some(jump)) => {
            let limit = walkcal_core::calibrate::JUMP_LIMIT_FRAC * top;
            promises.push(Promise {
                what: format!("sets meet with a jump of at most {limit:.3} {unit}"),
                met: Some(jump <= limit),
                detail: format!("largest jump {jump:.3} {unit}"),
            });
        }
        (Some(top), None) if h.options.as_ref().is_some_and(|o| o.sets > 1) => {
            let limit = walkcal_core::calibrate::JUMP_LIMIT_FRAC * top;
            promises.push(Promise {
                what: format!("sets meet with a jump of at most {limit:.3} {unit}"),
                met: None,
                detail: "the boundaries were not measured (the run ended before)".into(),
            });
        }
        _ => {}
    }
    Calibration {
        races,
        validation,
        top_request,
        promises,
    }
}

#[cfg(test)]
mod tests {
    //! Older odometry logs (no table logged) still give a table: the mean and the sample
    //! standard deviation of each request's speeds, falls left out.
    use super::*;

    #[test]
    fn an_older_odometry_log_folds_its_measurements_into_a_table() {
        let t = folded_table(&[
            (0.2, 0.19, false),
            (0.1, 0.11, false),
            (0.2, 0.21, false),
            (0.2, 0.0, true),
            (0.1, 0.09, false),
        ])
        .unwrap();
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.rows[0].requested, 0.1);
        assert!((t.rows[0].mean - 0.10).abs() < 1e-12);
        assert_eq!(t.rows[1].n, 2);
        assert!((t.rows[1].stdev - (0.0002f64).sqrt()).abs() < 1e-12);
        assert!(folded_table(&[(0.1, 0.0, true)]).is_none());
    }
}
