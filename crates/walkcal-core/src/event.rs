//! The session event: everything that happens in a session (calibration, odometry sampling,
//! localization), in one versioned, serializable type, and the sinks events go to. A run
//! produces events; the log, the progress printer, the TUI and replay consume them. It sits
//! below the engines that produce it (calibration imports it, it imports no engine) and below
//! [`crate::session`], which logs, folds and replays it.

use crate::gait::{WalkMode, WalkParams};
use crate::measure::Rejection;
use serde::{Deserialize, Serialize};

/// Version of the event format written into every log.
pub const EVENT_FORMAT_VERSION: u32 = 2;

/// The calibration stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StageKind {
    /// Stage 0: one parameter at a time.
    Sweep,
    /// Stage 1: speed maximization by simulated annealing (`maximise` in the log: its name
    /// from before the code took one spelling).
    #[serde(rename = "maximise")]
    Maximize,
    /// Stage 2: response optimization of one speed interval.
    Response,
    /// The requested-vs-obtained table measured after calibration.
    Validate,
    /// Odometry error sampling (stage 3).
    Odometry,
    /// A localization run (stage 4).
    Localize,
}

/// One thing that happened.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case")]
pub enum Event {
    /// A stage began.
    StageStarted {
        /// Which stage.
        stage: StageKind,
        /// Walk mode.
        mode: WalkMode,
        /// Free text, e.g. the interval being optimized.
        detail: String,
    },
    /// A parameter set was sent to the robot with a requested speed.
    ParamsSent {
        /// The set.
        params: WalkParams,
        /// Requested speed.
        requested: f64,
    },
    /// The robot timed a mark.
    MarkSeen {
        /// Robot time, s.
        t_s: f64,
    },
    /// An instant speed.
    Interval {
        /// First mark, s.
        t0_s: f64,
        /// Second mark, s.
        t1_s: f64,
        /// Instant speed.
        speed: f64,
        /// Why it was rejected, if it was.
        rejected: Option<Rejection>,
    },
    /// A speed measurement finished.
    Measured {
        /// Requested speed.
        requested: f64,
        /// The measured speed (mean of the group), 0 if the robot fell or could not measure.
        value: f64,
        /// Accepted intervals used.
        used: usize,
        /// Intervals rejected.
        rejected: usize,
        /// Robot time the measurement cost, s.
        robot_seconds: f64,
        /// The robot fell during the measurement.
        fell: bool,
        /// The robot tipped and its fall guard stopped the walk (it did not fall).
        #[serde(default)]
        stumbled: bool,
        /// The largest trunk tilt the robot reported, rad.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        peak_tilt_rad: Option<f64>,
    },
    /// One optimizer proposal and the decision taken (format 1 called it `anneal_step`, its
    /// scale `temperature`; both are still read).
    #[serde(alias = "anneal_step")]
    OptimizerStep {
        /// Proposals observed before this one.
        iteration: u32,
        /// The optimizer's search scale: the annealer's temperature, CMA-ES's step size, the
        /// share of the budget left for the others.
        #[serde(alias = "temperature")]
        scale: f64,
        /// Energy of the current set before the proposal.
        energy: f64,
        /// Energy of the proposal.
        candidate_energy: f64,
        /// Accepted or rejected.
        accepted: bool,
    },
    /// A new best set.
    NewBest {
        /// The set.
        params: WalkParams,
        /// Its energy.
        energy: f64,
        /// Its speed (stage 1) or the speeds at the interval ends (stage 2, lower end).
        speed: f64,
    },
    /// A stage ended.
    StageFinished {
        /// Which stage.
        stage: StageKind,
        /// Best set found.
        best: WalkParams,
        /// Its energy.
        energy: f64,
        /// Why it ended: "temperature", "budget", "done".
        reason: String,
    },
    /// A profile was written.
    ProfileSaved {
        /// Where.
        path: String,
    },
    /// Stage 2 starts on one speed interval.
    IntervalChosen {
        /// Interval index, 0 the lowest.
        index: usize,
        /// Lower requested speed.
        v_l: f64,
        /// Upper requested speed.
        v_u: f64,
    },
    /// The best stage-1 set was measured afresh: the speed reported as best.
    BestConfirmed {
        /// The set.
        params: WalkParams,
        /// Mean of the fresh measurements.
        speed: f64,
        /// How many were made.
        measurements: usize,
        /// Half-width of the 95 % confidence interval of `speed` (logs made before there was
        /// a confirmation race: 0).
        #[serde(default)]
        ci95: f64,
        /// The battery charge (0..1) the robot last reported when `speed` was measured (None:
        /// it reports none, or a log made before it was kept). A set's speed moves with it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        battery_frac: Option<f64>,
        /// The motor temperature the robot last reported then, C (None as for `battery_frac`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        motor_temperature_c: Option<f64>,
    },
    /// A stage's confirmation race ended (stage 1, or one set of stage 2): what each candidate
    /// measured and which one is handed over.
    Confirmed {
        /// Every candidate.
        candidates: Vec<CandidateStats>,
        /// Index of the one handed over.
        chosen: usize,
        /// Every candidate fell: the start set was handed back.
        all_fell: bool,
    },
    /// The run ended normally.
    RunFinished {
        /// Measurements made in the whole run.
        evaluations: u32,
        /// Robot time used by measurements, s.
        robot_seconds: f64,
    },
    /// The run was stopped by an error or by the operator.
    RunAborted {
        /// Why.
        reason: String,
    },
    /// An interrupted run was resumed here; the events before this one were re-derived and
    /// found identical to the logged ones.
    Resumed {
        /// Events of the interrupted run kept in the log.
        after_events: usize,
        /// The text of a last line cut short by the crash, removed from the log.
        dropped_partial_line: Option<String>,
    },
    /// An odometry input of a localization run: the command and what the model made of it.
    OdometryInput {
        /// The commanded velocity.
        requested: crate::gait::BodyVelocity,
        /// Predicted forward displacement over the step, m.
        dx_m: f64,
        /// Predicted leftward displacement, m.
        dy_m: f64,
        /// Predicted turn, rad.
        dtheta_rad: f64,
        /// Variances of the three, as the filter used them: m^2, m^2, rad^2 (of the
        /// displacement over this step, not per second).
        variances: [f64; 3],
        /// How the model's two biases (turn rate, rad/s; cross-axis drift, m/s) move the
        /// displacement over this step: rows forward m, left m, turn rad per unit of each
        /// (logs made before the biases: none).
        #[serde(default)]
        bias_gain: [[f64; 2]; 3],
        /// The biases' random walk over this step: (rad/s)^2, (m/s)^2.
        #[serde(default)]
        bias_variances: [f64; 2],
        /// At a new kind of command the biases start over from 0 with these standard
        /// deviations (rad/s, m/s).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        bias_reset_sd: Option<[f64; 2]>,
    },
    /// A landmark observation a localization run used.
    LandmarkSeen {
        /// Landmark name (field file).
        landmark: String,
        /// Where the filter has the landmark, m.
        x_m: f64,
        /// Where the filter has the landmark, m.
        y_m: f64,
        /// Range, m.
        range_m: f64,
        /// Bearing in the robot frame, rad.
        bearing_rad: f64,
        /// Variances of range and bearing, as the filter used them: m^2 and rad^2.
        variances: [f64; 2],
    },
    /// A localization run starts: what its filter starts from.
    LocalizeStarted {
        /// The condition (original, calibrated_odometry, calibrated).
        condition: String,
        /// The trajectory (linear, lateral, circular).
        trajectory: String,
        /// The run's seed.
        seed: u64,
        /// Start pose (x m, y m, heading rad), which the filter is given.
        start: [f64; 3],
        /// Variances of the filter's start pose: x m^2, y m^2, heading rad^2.
        start_variances: [f64; 3],
    },
    /// The simulator's true pose after a filter step (simulated robots only).
    PoseTruth {
        /// x, m.
        x_m: f64,
        /// y, m.
        y_m: f64,
        /// Heading, rad.
        heading_rad: f64,
    },
    /// A verification run of the laid layout ended.
    LayoutChecked {
        /// The layout is good.
        ok: bool,
        /// One sentence per problem.
        problems: Vec<String>,
        /// Per mark: passes on which it was seen.
        seen: Vec<usize>,
        /// Per mark: passes that went over it.
        passes: Vec<usize>,
    },
    /// The walk's own turn probed after a measurement of odometry sampling: the robot walked
    /// open loop, no turn commanded, while its camera reported the line's angle (see
    /// [`crate::odometry::own_turn`]).
    OwnTurnProbed {
        /// The requested speed of the row, m/s.
        requested: f64,
        /// The turn the walk made by itself, rad/s, for walking in the mode's positive
        /// direction; None when the camera saw too little of the line.
        turn_radps: Option<f64>,
        /// Line angles the estimate used.
        samples: usize,
        /// Robot time the probe took, s.
        robot_seconds: f64,
    },
    /// A charged battery was put in (by the robot's operator, before a stage that needs one:
    /// [`crate::calibrate::measurer::Measurer::charge_battery`]); a note after it says so in
    /// words.
    BatterySwapped {
        /// The charge the robot last reported before the swap, 0..1.
        battery_frac: f64,
        /// Robot time the swap took, s (part of the run's robot time).
        robot_seconds: f64,
    },
    /// Odometry sampling ended: the table it wrote into the profile (its mode and walk are the
    /// log header's).
    OdometrySampled {
        /// The table.
        table: crate::odometry::OdometryTable,
    },
    /// A localization run ended.
    LocalizeFinished {
        /// The robot fell (the run ended early).
        fell: bool,
    },
    /// Something the operator should know.
    Note {
        /// What.
        message: String,
    },
}

impl Event {
    /// Event type names of earlier formats that are still read (format 1's `anneal_step` is
    /// read as `optimizer_step`).
    pub(crate) const OLD_TYPES: &'static [&'static str] = &["anneal_step"];

    /// Every event type name, as written in the `type` field.
    pub const KNOWN_TYPES: &'static [&'static str] = &[
        "stage_started",
        "params_sent",
        "mark_seen",
        "interval",
        "measured",
        "optimizer_step",
        "new_best",
        "stage_finished",
        "profile_saved",
        "best_confirmed",
        "confirmed",
        "interval_chosen",
        "odometry_input",
        "odometry_sampled",
        "own_turn_probed",
        "battery_swapped",
        "localize_started",
        "pose_truth",
        "localize_finished",
        "layout_checked",
        "landmark_seen",
        "run_finished",
        "run_aborted",
        "resumed",
        "note",
    ];

    /// The event's type name, as written in the `type` field.
    pub(crate) fn type_name(&self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.get("type").and_then(|t| t.as_str()).map(String::from))
            .unwrap_or_default()
    }

    /// Whether a log writer should sync the file to disk after this event (stage ends,
    /// profile saves and run ends: the points a resume or a review must not lose).
    pub(crate) fn is_milestone(&self) -> bool {
        matches!(
            self,
            Event::StageFinished { .. }
                | Event::ProfileSaved { .. }
                | Event::BestConfirmed { .. }
                | Event::RunFinished { .. }
                | Event::RunAborted { .. }
                | Event::Resumed { .. }
        )
    }
}

/// Where events go.
pub trait EventSink {
    /// Takes one event at robot time `robot_s`.
    fn emit(&mut self, robot_s: f64, event: &Event);
}

/// Drops every event.
pub struct NullSink;

impl EventSink for NullSink {
    fn emit(&mut self, _robot_s: f64, _event: &Event) {}
}

/// Collects events in memory (tests, replay).
#[derive(Default)]
pub struct VecSink(pub Vec<(f64, Event)>);

impl EventSink for VecSink {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        self.0.push((robot_s, event.clone()));
    }
}

/// Sends each event to two sinks.
pub struct Tee<'a>(pub &'a mut dyn EventSink, pub &'a mut dyn EventSink);

impl EventSink for Tee<'_> {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        self.0.emit(robot_s, event);
        self.1.emit(robot_s, event);
    }
}

/// Reads a number that JSON wrote as null (it cannot carry infinities) as minus infinity.
fn null_as_minus_infinity<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NEG_INFINITY))
}

/// Reads a number that JSON wrote as null as infinity.
fn null_as_infinity<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::INFINITY))
}

/// What the race found out about one candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CandidateStats {
    /// Why it was a candidate.
    pub label: String,
    /// The set.
    pub params: WalkParams,
    /// Measurements made.
    pub n: usize,
    /// Falls among them.
    pub falls: usize,
    /// Measurements whose walk tilted past the margin (they count in the mean).
    #[serde(default)]
    pub tilted: usize,
    /// Measurements in which the walk left the line it was following and the robot searched
    /// for it (a turnaround that did not find the line again is not counted; they count in
    /// the mean; written only when there were any).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub lost_line: usize,
    /// Mean score (minus infinity when every measurement fell: JSON writes it as null, and
    /// null reads back as minus infinity).
    #[serde(deserialize_with = "null_as_minus_infinity")]
    pub mean: f64,
    /// Half-width of the 95 % confidence interval of the mean score.
    #[serde(deserialize_with = "null_as_infinity")]
    pub ci95: f64,
    /// Mean of the first and of the second speed of each measurement.
    pub mean_speeds: (f64, f64),
    /// Sample standard deviation of the first and of the second speed over the measurements
    /// that walked (0 with fewer than two): how repeatable the set's speed is at each end.
    #[serde(default)]
    pub speeds_sd: (f64, f64),
    /// Why it left the race early, if it did ("fell", "behind").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dropped: Option<String>,
    /// It walked two ways at the top request before it was handed over (see
    /// [`crate::calibrate::two_ways`]): out of the race like a set that fell (written only
    /// when true).
    #[serde(default, skip_serializing_if = "is_false")]
    pub two_ways: bool,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

fn is_false(b: &bool) -> bool {
    !*b
}

impl CandidateStats {
    /// Whether `label` is among the reasons it was a candidate (a set that was a candidate for
    /// several reasons carries them all, joined by ", ").
    pub fn is(&self, label: &str) -> bool {
        has_label(&self.label, label)
    }

    /// The lower 95 % confidence bound of its mean score.
    pub fn lower(&self) -> f64 {
        self.mean - self.ci95
    }
    /// The upper 95 % confidence bound of its mean score.
    pub(crate) fn upper(&self) -> f64 {
        self.mean + self.ci95
    }
}

/// Whether the joined `labels` ("optimizer, best measured") hold `label`.
pub fn has_label(labels: &str, label: &str) -> bool {
    labels.split(", ").any(|l| l == label)
}
