//! What a session has done so far, built only from its events. The live run, the progress
//! line, the TUI and replay all fold the same events into this one state, so a replay shows
//! exactly what the live run showed.

use super::event::{Event, StageKind};
use crate::gait::WalkParams;
use serde::{Deserialize, Serialize};

/// How a session ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ended {
    /// Still running (live), or the log simply stops (read back: crashed).
    Running,
    /// The run finished normally.
    Finished,
    /// The run was stopped by an error or by the operator.
    Aborted,
    /// The log stops without an end: the process died.
    Crashed,
}

/// One stage of the session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StageSummary {
    /// Which stage.
    pub stage: StageKind,
    /// The stage's detail text (e.g. the interval).
    pub detail: String,
    /// Measurements made in it.
    pub evaluations: u32,
    /// Robot time its measurements cost, s.
    pub robot_seconds: f64,
    /// Best speed found in it (sweep and maximization; for the maximization the confirmed
    /// speed once it is known).
    pub best_speed: Option<f64>,
    /// Best energy found in it.
    pub best_energy: Option<f64>,
    /// Why it ended ("temperature", "budget", "done"); None while it runs.
    pub reason: Option<String>,
}

/// One annealing step, for the trace plot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// Stage it belongs to.
    pub stage: StageKind,
    /// Index of that stage in the session's stages.
    pub stage_index: usize,
    /// Iteration.
    pub iteration: u32,
    /// The optimizer's search scale.
    pub scale: f64,
    /// Energy of the proposal.
    pub candidate_energy: f64,
    /// Accepted.
    pub accepted: bool,
}

/// One finished measurement, for the speed plot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasurementPoint {
    /// Robot time at its end, s.
    pub robot_s: f64,
    /// Requested speed.
    pub requested: f64,
    /// Measured speed.
    pub value: f64,
    /// The robot fell or got lost.
    pub fell: bool,
    /// Stage it was made in.
    pub stage: Option<StageKind>,
    /// The set it measured (the last one sent before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub params: Option<WalkParams>,
    /// Robot time it cost, s (a fall's pick-up included).
    #[serde(default, skip_serializing)]
    pub robot_seconds: f64,
    /// Mark intervals it used (0: not known).
    #[serde(default, skip_serializing)]
    pub used: usize,
}

/// A row the validation measured: a request, what the robot made of it, and the set (its
/// interval's index) that served it, when the state knows it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResponseRow {
    /// Requested speed.
    pub requested: f64,
    /// Obtained speed.
    pub obtained: f64,
    /// The set that served it (index of its interval, 0 the lowest).
    pub set: Option<usize>,
}

/// What a calibration's validation measured (see [`SessionState::validation`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Validation {
    /// The response points: requested, obtained, the set that served it.
    pub points: Vec<ResponseRow>,
    /// Each boundary between two sets: requested, the set below's mean, the set above's mean.
    pub boundaries: Vec<(f64, f64, f64)>,
}

impl Validation {
    /// Root-mean-square of obtained minus requested over the points.
    pub fn rms(&self) -> Option<f64> {
        (!self.points.is_empty()).then(|| {
            crate::calibrate::rms_error(self.points.iter().map(|r| (r.requested, r.obtained)))
        })
    }

    /// The largest jump at a boundary, if any was measured.
    pub fn max_jump(&self) -> Option<f64> {
        self.boundaries
            .iter()
            .map(|&(_, below, above)| (below - above).abs())
            .reduce(f64::max)
    }
}

/// One instant speed between two marks, for the speed chart.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IntervalPoint {
    /// Robot time of its second mark, s.
    pub t1_s: f64,
    /// Instant speed.
    pub speed: f64,
    /// Rejected by the filter.
    pub rejected: bool,
}

/// The summary `walkcal replay LOG --summary --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionSummary {
    /// The stages run, in order.
    pub stages: Vec<StageSummary>,
    /// Measurements made.
    pub evaluations: u32,
    /// The confirmed best speed of the speed maximization (what `calibrate --json` calls
    /// `best_speed`), if the run got that far.
    pub best_speed: Option<f64>,
    /// Robot time used by measurements and battery swaps, s.
    pub robot_seconds: f64,
    /// The profile written, if any.
    pub profile: Option<String>,
    /// How the session ended.
    pub ended: Ended,
    /// Times the session was resumed.
    pub resumed: u32,
}

/// The state folded from a session's events.
#[derive(Debug, Clone, Default)]
pub struct SessionState {
    /// Stages so far.
    pub stages: Vec<StageSummary>,
    /// Measurements so far.
    pub evaluations: u32,
    /// Robot time used by measurements and battery swaps so far, s.
    pub robot_seconds: f64,
    /// Confirmed best speed.
    pub best_speed: Option<f64>,
    /// Best parameters seen (the latest new best, or the confirmed set).
    pub best_params: Option<WalkParams>,
    /// Profile written.
    pub profile: Option<String>,
    /// Annealing steps.
    pub trace: Vec<TracePoint>,
    /// Finished measurements.
    pub measurements: Vec<MeasurementPoint>,
    /// Instant speeds, used and rejected.
    pub intervals: Vec<IntervalPoint>,
    /// Stage-2 speed intervals (index, v_l, v_u).
    pub speed_intervals: Vec<(usize, f64, f64)>,
    /// Requested speed of the measurement under way.
    pub requested: Option<f64>,
    /// Latest robot time seen, s.
    pub robot_s: f64,
    /// The parameters on the robot now.
    pub current_params: Option<WalkParams>,
    /// The optimizer's latest search scale.
    pub scale: Option<f64>,
    /// Notes, in order, each saying where it came (`#N stage: `, N the measurements made by
    /// then).
    pub notes: Vec<String>,
    /// Times resumed.
    pub resumed: u32,
    /// Half-width of the 95 % interval of the confirmed best speed.
    pub best_ci95: Option<f64>,
    /// The motor temperature the robot reported when the best speed was confirmed, C.
    pub best_motor_temperature_c: Option<f64>,
    /// The set each stage-2 race handed over: its interval's index and the set.
    pub sets_handed: Vec<(usize, WalkParams)>,
    /// The first parameters the session sent (a fall note names its set by how it differs).
    start_params: Option<WalkParams>,
    finished: bool,
    aborted: bool,
}

/// Along a calibration's events, as the screens fold them: after each measurement, the robot
/// time used and the total the time-left estimate then predicts (used + left); and the run's
/// final total, s. (How good the estimate is: the test of it, and `cargo run -p walkcal-core
/// --example time_left -- LOG` on a session log.)
pub fn predicted_totals(
    opts: &crate::calibrate::CalibrationOptions,
    events: &[(f64, Event)],
) -> (Vec<(f64, f64)>, f64) {
    let mut state = SessionState::new();
    let mut out = Vec::new();
    for (t, e) in events {
        state.apply(*t, e);
        if matches!(e, Event::Measured { .. }) {
            let left = opts.robot_time_left_s(&state.standing()).unwrap_or(0.0);
            out.push((state.robot_seconds, state.robot_seconds + left));
        }
    }
    (out, state.robot_seconds)
}

/// A set named by how it differs from `start`: its changed parameters in mm, the three that
/// moved furthest (relative to their ranges) first, and how many more changed.
fn set_difference(set: &WalkParams, start: &WalkParams) -> String {
    let mut changed: Vec<(f64, String)> = crate::gait::PARAM_SPECS
        .iter()
        .enumerate()
        .filter(|(i, _)| (set.get(*i) - start.get(*i)).abs() > 0.05)
        .map(|(i, spec)| {
            (
                (set.get(i) - start.get(i)).abs() / spec.range_mm(),
                format!("{} {:.1}", spec.name, set.get(i)),
            )
        })
        .collect();
    changed.sort_by(|a, b| b.0.total_cmp(&a.0));
    let named: Vec<&str> = changed.iter().take(3).map(|(_, s)| s.as_str()).collect();
    match changed.len() {
        0 => "the start set".to_string(),
        1..=3 => format!("the start set with {} mm", named.join(", ")),
        n => format!("{} mm and {} more changed", named.join(", "), n - 3),
    }
}

impl SessionState {
    /// An empty state.
    pub fn new() -> Self {
        Self::default()
    }

    /// Where the calibration stands, for its estimate of the robot time left: every
    /// measurement's request and cost, the stage under way (none once it has ended), the
    /// stage-2 sets finished, the best speed of the sweep and stage 1.
    pub fn standing(&self) -> crate::calibrate::RunStanding {
        crate::calibrate::RunStanding {
            measured: self
                .measurements
                .iter()
                .map(|m| (m.requested, m.robot_seconds, m.used))
                .collect(),
            stage: self
                .stages
                .last()
                .filter(|s| s.reason.is_none())
                .map(|s| (s.stage, s.evaluations)),
            sets_done: self
                .stages
                .iter()
                .filter(|s| s.stage == StageKind::Response && s.reason.is_some())
                .count(),
            v_max: self
                .stages
                .iter()
                .filter(|s| matches!(s.stage, StageKind::Sweep | StageKind::Maximize))
                .filter_map(|s| s.best_speed)
                .reduce(f64::max),
        }
    }

    /// Folds one event in.
    pub fn apply(&mut self, robot_s: f64, event: &Event) {
        self.robot_s = robot_s;
        match event {
            Event::StageStarted { stage, detail, .. } => self.stages.push(StageSummary {
                stage: *stage,
                detail: detail.clone(),
                evaluations: 0,
                robot_seconds: 0.0,
                best_speed: None,
                best_energy: None,
                reason: None,
            }),
            Event::ParamsSent { params, requested } => {
                self.current_params = Some(*params);
                self.start_params.get_or_insert(*params);
                self.requested = Some(*requested);
            }
            Event::IntervalChosen { index, v_l, v_u } => {
                self.speed_intervals.push((*index, *v_l, *v_u))
            }
            Event::Interval {
                t1_s,
                speed,
                rejected,
                ..
            } => self.intervals.push(IntervalPoint {
                t1_s: *t1_s,
                speed: *speed,
                rejected: rejected.is_some(),
            }),
            Event::Measured {
                requested,
                value,
                robot_seconds,
                fell,
                used,
                ..
            } => {
                self.evaluations += 1;
                self.robot_seconds += robot_seconds;
                if let Some(s) = self.stages.last_mut() {
                    s.evaluations += 1;
                    s.robot_seconds += robot_seconds;
                }
                self.measurements.push(MeasurementPoint {
                    robot_s,
                    requested: *requested,
                    value: *value,
                    fell: *fell,
                    stage: self.stages.last().map(|s| s.stage),
                    params: self.current_params,
                    robot_seconds: *robot_seconds,
                    used: *used,
                });
            }
            Event::OptimizerStep {
                iteration,
                scale,
                candidate_energy,
                accepted,
                ..
            } => {
                self.scale = Some(*scale);
                if let Some(s) = self.stages.last() {
                    self.trace.push(TracePoint {
                        stage: s.stage,
                        stage_index: self.stages.len() - 1,
                        iteration: *iteration,
                        scale: *scale,
                        candidate_energy: *candidate_energy,
                        accepted: *accepted,
                    });
                }
            }
            Event::NewBest { params, energy, .. } => {
                self.best_params = Some(*params);
                if let Some(s) = self.stages.last_mut() {
                    s.best_energy = Some(*energy);
                }
            }
            Event::StageFinished {
                stage,
                best,
                energy,
                reason,
            } => {
                if let Some(s) = self.stages.last_mut() {
                    s.best_energy = Some(*energy);
                    if matches!(stage, StageKind::Sweep | StageKind::Maximize) {
                        s.best_speed = Some(-energy);
                    }
                    s.reason = Some(reason.clone());
                }
                if matches!(stage, StageKind::Sweep | StageKind::Maximize) {
                    self.best_params = Some(*best);
                }
            }
            Event::BestConfirmed {
                params,
                speed,
                ci95,
                motor_temperature_c,
                ..
            } => {
                self.best_ci95 = Some(*ci95);
                self.best_motor_temperature_c = *motor_temperature_c;
                self.best_speed = Some(*speed);
                self.best_params = Some(*params);
                if let Some(s) = self
                    .stages
                    .iter_mut()
                    .rev()
                    .find(|s| s.stage == StageKind::Maximize)
                {
                    s.best_speed = Some(*speed);
                }
            }
            Event::ProfileSaved { path } => self.profile = Some(path.clone()),
            Event::RunFinished { .. } => self.finished = true,
            Event::RunAborted { reason } => {
                self.aborted = true;
                self.notes.push(format!("aborted: {reason}"));
            }
            Event::Resumed { .. } => {
                self.resumed += 1;
                self.aborted = false;
            }
            Event::Note { message } => {
                // Where it happened: the measurements so far and the stage (a fall among many
                // says which).
                let stage = self.stage().map_or("start".to_string(), |s| {
                    format!("{:?}", s.stage).to_lowercase()
                });
                // A fall says which set fell: how it differs from the session's first set.
                let set = match (message.starts_with("robot fell"), self.current_params) {
                    (true, Some(p)) => format!(
                        " ({}{})",
                        self.requested
                            .map_or(String::new(), |v| format!("requested {v:.3}, ")),
                        self.start_params
                            .map_or("the set".to_string(), |s| set_difference(&p, &s))
                    ),
                    _ => String::new(),
                };
                self.notes
                    .push(format!("#{} {stage}: {message}{set}", self.evaluations));
            }
            Event::Confirmed {
                candidates, chosen, ..
            } => {
                let in_response = self.stage().is_some_and(|s| s.stage == StageKind::Response);
                if let (true, Some(&(index, _, _)), Some(c)) = (
                    in_response,
                    self.speed_intervals.last(),
                    candidates.get(*chosen),
                ) {
                    self.sets_handed.push((index, c.params));
                }
            }
            Event::BatterySwapped { robot_seconds, .. } => {
                self.robot_seconds += robot_seconds;
                if let Some(s) = self.stages.last_mut() {
                    s.robot_seconds += robot_seconds;
                }
            }
            Event::MarkSeen { .. }
            | Event::OdometryInput { .. }
            | Event::LandmarkSeen { .. }
            | Event::LocalizeStarted { .. }
            | Event::PoseTruth { .. }
            | Event::LocalizeFinished { .. }
            | Event::OdometrySampled { .. }
            | Event::OwnTurnProbed { .. }
            | Event::LayoutChecked { .. } => {}
        }
    }

    /// How the session stands; `at_end_of_log` says the events came from a log that has
    /// ended (then a session without an end crashed).
    pub fn ended(&self, at_end_of_log: bool) -> Ended {
        if self.finished {
            Ended::Finished
        } else if self.aborted {
            Ended::Aborted
        } else if at_end_of_log {
            Ended::Crashed
        } else {
            Ended::Running
        }
    }

    /// The summary of a session read back from its log.
    pub fn summary(&self) -> SessionSummary {
        SessionSummary {
            stages: self.stages.clone(),
            evaluations: self.evaluations,
            best_speed: self.best_speed,
            robot_seconds: self.robot_seconds,
            profile: self.profile.clone(),
            ended: self.ended(true),
            resumed: self.resumed,
        }
    }
}

impl SessionState {
    /// The stage under way (or the last one).
    pub fn stage(&self) -> Option<&StageSummary> {
        self.stages.last()
    }

    /// The requested-vs-obtained table measured after calibration (validation stage).
    /// The validation's rows, each with the set that served it.
    pub fn response_rows(&self) -> Vec<ResponseRow> {
        self.measurements
            .iter()
            .filter(|m| m.stage == Some(StageKind::Validate))
            .map(|m| ResponseRow {
                requested: m.requested,
                obtained: m.value,
                set: m.params.and_then(|p| self.set_serving(&p, m.requested)),
            })
            .collect()
    }

    /// What the validation measured: its first `response_points` rows (the response points,
    /// sorted by request), and at each boundary between two sets the mean of each set's
    /// repeats there (the rows after the points, in the protocol's order: each boundary from
    /// the lowest, the set below's repeats, then the set above's; two sets may share their
    /// parameters).
    pub fn validation(&self, response_points: usize) -> Validation {
        let rows = self.response_rows();
        let n_points = response_points.min(rows.len());
        let mut points = rows[..n_points].to_vec();
        points.sort_by(|a, b| a.requested.total_cmp(&b.requested));
        let reps = crate::calibrate::BOUNDARY_REPEATS;
        let mut edges: Vec<f64> = self
            .speed_intervals
            .iter()
            .filter(|i| i.0 > 0)
            .map(|i| i.1)
            .collect();
        edges.sort_by(f64::total_cmp);
        let mean =
            |c: &[ResponseRow]| c.iter().map(|r| r.obtained).sum::<f64>() / c.len().max(1) as f64;
        let mut boundaries = Vec::new();
        for (j, pair) in rows[n_points..].chunks(2 * reps).enumerate() {
            if let (Some(&v), true) = (edges.get(j), pair.len() == 2 * reps) {
                boundaries.push((v, mean(&pair[..reps]), mean(&pair[reps..])));
            }
        }
        boundaries.sort_by(|a, b| a.0.total_cmp(&b.0));
        Validation { points, boundaries }
    }

    /// The set (its interval's index) that served a request with `params`: the handed-over
    /// set with those parameters (two sets may have the same ones: then the lowest whose
    /// interval holds the request, as the profile picks it).
    fn set_serving(&self, params: &WalkParams, requested: f64) -> Option<usize> {
        let mut same: Vec<usize> = self
            .sets_handed
            .iter()
            .filter(|(_, q)| q == params)
            .map(|(k, _)| *k)
            .collect();
        same.sort_unstable();
        // The top interval serves every request above its start, as the profile picks sets
        // (its top speed is the top set's reach, which may lie above the interval's end).
        let top = self.speed_intervals.iter().map(|i| i.0).max();
        let holds = |k: usize| {
            self.speed_intervals.iter().any(|&(i, v_l, v_u)| {
                i == k
                    && (Some(k) == top || requested <= v_u + 1e-12)
                    && (k == 0 || requested >= v_l - 1e-12)
            })
        };
        same.iter()
            .copied()
            .find(|&k| holds(k))
            .or_else(|| same.first().copied())
    }
}

/// A note says where it came: the measurements made by then, the stage, and for a fall the
/// set that fell, named by how it differs from the session's first set.
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fall_note_names_the_set_that_fell() {
        let start = WalkParams::default();
        let mut fallen = start;
        fallen.set_by_name("ffo", -31.0).unwrap();
        let mut s = SessionState::new();
        for (t, e) in [
            (
                0.0,
                Event::ParamsSent {
                    params: start,
                    requested: 0.3,
                },
            ),
            (
                5.0,
                Event::ParamsSent {
                    params: fallen,
                    requested: 0.3,
                },
            ),
            (
                6.0,
                Event::Note {
                    message: "robot fell over".into(),
                },
            ),
            (
                7.0,
                Event::Note {
                    message: "the robot was put back at its start".into(),
                },
            ),
        ] {
            s.apply(t, &e);
        }
        assert_eq!(
            s.notes,
            [
                "#0 start: robot fell over (requested 0.300, the start set with ffo -31.0 mm)",
                "#0 start: the robot was put back at its start",
            ]
        );
        // Far from the start: the three that moved furthest for their range, and a count.
        let mut far = start;
        for (name, mm) in [("hf", 120.0), ("hb", 80.0), ("ffo", 40.0), ("bfo", 0.0)] {
            far.set_by_name(name, mm).unwrap();
        }
        assert_eq!(
            set_difference(&far, &start),
            "hf 120.0, ffo 40.0, hb 80.0 mm and 1 more changed"
        );
    }
}
