//! The optimizers side by side (`walkcal bench optimizers`): each optimizer runs stage 1
//! (speed maximization, forward walk) and its confirmation race on the simulated robot, from
//! the same information, for several seeds, and the set it hands over is judged.
//!
//! How a run is judged, and why so:
//! - Stage 0 (the sweep) runs once per surface, on a robot of its own ([`SWEEP_SEED`]); every
//!   run searches its box and learns from the same data: by default ([`StartFrom::Sweep`], as
//!   a calibration does) every run starts from the sweep's best set and every optimizer that
//!   can use data (the Bayesian one) gets every sweep measurement; with [`StartFrom::Default`]
//!   every run starts from the engine's default set and no optimizer gets the sweep's
//!   measurements (only the box).
//! - A run's robot time is everything its robot was asked to do: the sweep's robot time (the
//!   same for every run), stage 1, its confirmation race, the falls at their real cost.
//! - What counts is the set a run *hands over* (the winner of its confirmation race): it is
//!   measured [`FINAL_JUDGE_MEASUREMENTS`] times on each of [`FINAL_JUDGE_ROBOTS`] judge
//!   robots, off the clock; a judge measurement in which the robot falls scores 0 m/s, and the
//!   judge falls are reported. `reached_98_final` counts the seeds whose handed-over set is
//!   judged at or above 98 % of the best-known speed.
//! - `reached_98` and `median_robot_seconds_to_98` keep their older meaning: the robot time of
//!   stage 1 until the first best-so-far set judged at 98 % ([`JUDGE_MEASUREMENTS`]
//!   measurements on a judge robot) became the optimizer's best; sets whose own measurement is
//!   below 90 % of the best-known speed are not judged (such a set is hardly ever truly above
//!   98 %). A transient best is not what the user gets: the final figures are.
//! - The best-known speed of a surface is recorded by a long run (`walkcal bench best-known`,
//!   [`record_best_known`]) or by measuring again the best sets of earlier reports
//!   (`--candidates`, [`rejudge_best_known`]): the mean of [`BEST_KNOWN_MEASUREMENTS`]
//!   measurements on each of [`BEST_KNOWN_ROBOTS`] judge robots, falls scored, kept in a TOML
//!   file with the command that made it.

use crate::simwalk::truth_at;
use crate::{SimConfig, SimRobot};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use walkcal_core::calibrate::optimizer::OptimizerKind;
use walkcal_core::calibrate::{
    CalibError, CalibrationOptions, NoProgress, SweepResult, measurer_for, stage1, sweep,
};
use walkcal_core::gait::{EngineConstants, WalkMode, WalkParams};
use walkcal_core::session::{Event, EventSink, NullSink};
use walkcal_core::venue::surface::Surface;

/// Seed of the robot that runs the shared stage 0.
pub const SWEEP_SEED: u64 = 1000;
/// Measurements of each judged best-so-far set on the judge robot.
pub const JUDGE_MEASUREMENTS: usize = 3;
/// Measurements of a handed-over set on each final judge robot.
pub const FINAL_JUDGE_MEASUREMENTS: usize = 10;
/// Judge robots of a handed-over set.
pub const FINAL_JUDGE_ROBOTS: usize = 2;
/// Measurements of a best-known candidate on each judge robot.
pub const BEST_KNOWN_MEASUREMENTS: usize = 10;
/// Judge robots of a best-known set.
pub const BEST_KNOWN_ROBOTS: usize = 3;
/// The share of the best-known speed a run must reach.
pub(crate) const TARGET_FRAC: f64 = 0.98;
/// Best-so-far sets measured below this share of the best-known speed are not judged (the
/// final best set always is).
pub(crate) const JUDGE_FROM_FRAC: f64 = 0.90;

/// Errors of the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// A run failed.
    #[error(transparent)]
    Calibration(#[from] CalibError),
    /// The best-known file cannot be read or written, or lacks the surface.
    #[error("{0}")]
    BestKnown(String),
}

/// One surface's best-known speed, as recorded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BestKnown {
    /// Forward speed, m/s (the mean of [`BEST_KNOWN_MEASUREMENTS`] measurements on each of
    /// [`BEST_KNOWN_ROBOTS`] judge robots, a fall scored 0).
    pub speed_mps: f64,
    /// Measurements behind it.
    #[serde(default)]
    pub measurements: usize,
    /// Falls among them.
    #[serde(default)]
    pub falls: usize,
    /// Stumbles among them (the fall guard stopped the walk; scored 0 like a fall).
    #[serde(default)]
    pub stumbles: usize,
    /// The set that walks it.
    pub params: WalkParams,
    /// The command that recorded it.
    pub how: String,
    /// When, UTC RFC 3339.
    pub recorded: String,
}

/// The best-known file: one table per surface name.
pub(crate) type BestKnownFile = BTreeMap<String, BestKnown>;

/// Reads the best-known file (a missing file is an empty one).
pub fn read_best_known(path: &Path) -> Result<BestKnownFile, BenchError> {
    match std::fs::read_to_string(path) {
        Ok(text) => toml::from_str(&text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].lines().count().max(1));
            BenchError::BestKnown(format!(
                "{}{}: {}",
                path.display(),
                line.map_or(String::new(), |l| format!(" line {l}")),
                e.message()
            ))
        }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(BTreeMap::new()),
        Err(e) => Err(BenchError::BestKnown(format!(
            "cannot read {}: {e}",
            path.display()
        ))),
    }
}

/// One optimizer's run on one seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// The seed (of the optimizer and of the robot).
    pub seed: u64,
    /// The handed-over set's judged speed, m/s: the mean of every final judge measurement, a
    /// fall scored 0.
    pub final_speed: f64,
    /// Its judged speed on each final judge robot, m/s.
    pub final_speed_per_judge: Vec<f64>,
    /// Falls in its final judge measurements.
    pub final_judge_falls: usize,
    /// Stumbles in its final judge measurements (the fall guard stopped the walk).
    #[serde(default)]
    pub final_judge_stumbles: usize,
    /// Its speed as the run confirmed it, m/s.
    pub confirmed_speed: f64,
    /// Half-width of the 95 % interval the run gave it, m/s.
    pub confirmed_ci95: f64,
    /// Which candidate of the race it was.
    pub handed_over: String,
    /// The optimizer's own best when it stopped, judged like a best-so-far set, m/s.
    pub best_speed: f64,
    /// The optimizer's own figure for that set, m/s (the Bayesian optimizer's: its model's).
    pub measured_best_speed: f64,
    /// Robot seconds until the first best-so-far set judged at 98 % of the best-known speed
    /// (None: not reached).
    pub robot_seconds_to_98: Option<f64>,
    /// Measurements made.
    pub evaluations: u32,
    /// Robot seconds the run used: the shared sweep's, stage 1's and its confirmation's.
    pub robot_seconds: f64,
    /// Times the robot fell (or gave up finding its line) and was put back at its start, the
    /// sweep's falls included.
    #[serde(default)]
    pub falls: u32,
    /// Robot seconds those pick-ups took (part of `robot_seconds`).
    #[serde(default)]
    pub fall_robot_seconds: f64,
    /// Times the fall guard stopped a walk, the sweep's included.
    #[serde(default)]
    pub stumbles: u32,
    /// Why it stopped ("budget", "temperature", "done").
    pub stopped: String,
    /// The optimizer's own best set when it stopped.
    pub best_params: WalkParams,
    /// The set handed over.
    pub final_params: WalkParams,
    /// Why the run failed, if it did (it then counts as not reaching 98 %, with speed 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl RunReport {
    /// The record of a run that failed.
    fn failed(seed: u64, error: String) -> Self {
        Self {
            seed,
            final_speed: 0.0,
            final_speed_per_judge: Vec::new(),
            final_judge_falls: 0,
            final_judge_stumbles: 0,
            confirmed_speed: 0.0,
            confirmed_ci95: 0.0,
            handed_over: String::new(),
            best_speed: 0.0,
            measured_best_speed: 0.0,
            robot_seconds_to_98: None,
            evaluations: 0,
            robot_seconds: 0.0,
            falls: 0,
            fall_robot_seconds: 0.0,
            stumbles: 0,
            stopped: "error".into(),
            best_params: WalkParams::default(),
            final_params: WalkParams::default(),
            error: Some(error),
        }
    }
}

/// One optimizer over every seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimizerSummary {
    /// Its name (`--optimizer`).
    pub name: String,
    /// Whether `walkcal calibrate` uses it unless told otherwise.
    pub default: bool,
    /// Seeds run.
    pub seeds: usize,
    /// Median judged speed of the sets handed over, m/s.
    pub median_final_speed: f64,
    /// Lowest and highest judged speed of the sets handed over, m/s.
    pub final_speed_range: (f64, f64),
    /// Seeds whose handed-over set is judged at or above 98 % of the best-known speed.
    pub reached_98_final: usize,
    /// Median falls per run (sweep, stage 1 and confirmation).
    pub median_falls: f64,
    /// Falls in the final judge measurements over all runs.
    pub final_judge_falls: usize,
    /// Median stumbles per run (the fall guard stopping a walk; sweep included).
    #[serde(default)]
    pub median_stumbles: f64,
    /// Stumbles in the final judge measurements over all runs.
    #[serde(default)]
    pub final_judge_stumbles: usize,
    /// Seeds whose optimizer had a best-so-far set judged at 98 % (see the module).
    pub reached_98: usize,
    /// Seeds whose run failed (see their `error`).
    pub failed: usize,
    /// Median over the seeds of the robot seconds to 98 %, a seed that did not reach it
    /// counting as slower than any that did (None when the median seed did not reach it).
    pub median_robot_seconds_to_98: Option<f64>,
    /// Median judged speed of the optimizer's own final best, m/s.
    pub median_best_speed: f64,
    /// Lowest and highest of those, m/s.
    pub best_speed_range: (f64, f64),
    /// Median measurements per run.
    pub median_evaluations: f64,
    /// Median robot seconds per run (sweep, stage 1 and confirmation).
    pub median_robot_seconds: f64,
    /// Falls over all its runs (each charged the robot time of a pick-up).
    #[serde(default)]
    pub falls: u32,
    /// Every run.
    pub runs: Vec<RunReport>,
}

/// What `walkcal bench optimizers --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchReport {
    /// The surface.
    pub surface: String,
    /// Its best-known speed, m/s.
    pub best_known_speed: f64,
    /// How the best-known speed was recorded.
    pub best_known_how: String,
    /// Robot-time budget of each run, s.
    pub budget_seconds: f64,
    /// Where every run started.
    pub start: StartFrom,
    /// The default set's speed (measured by the sweep), m/s.
    pub initial_speed: f64,
    /// The sweep's best speed, m/s.
    pub sweep_best_speed: f64,
    /// Robot seconds the shared sweep used (charged to every run).
    #[serde(default)]
    pub sweep_robot_seconds: f64,
    /// Falls in the shared sweep (charged to every run).
    #[serde(default)]
    pub sweep_falls: u32,
    /// The speed every run started from, m/s.
    pub start_speed: f64,
    /// Per optimizer, in the order asked for.
    pub optimizers: Vec<OptimizerSummary>,
    /// Runs whose judged best beat the best-known speed (it should then be recorded again).
    pub beat_best_known: Vec<String>,
}

/// Where every run of a benchmark starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StartFrom {
    /// The engine's default set (its speed measured at the start of the sweep).
    Default,
    /// The sweep's best set, as in a calibration.
    Sweep,
}

impl std::str::FromStr for StartFrom {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "default" => Ok(Self::Default),
            "sweep" => Ok(Self::Sweep),
            _ => Err(format!("--start {s} is not one of default, sweep")),
        }
    }
}

/// What a benchmark runs.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Where every run starts.
    pub start: StartFrom,
    /// The surface.
    pub surface: Surface,
    /// Seeds, one run per optimizer each.
    pub seeds: Vec<u64>,
    /// Robot-time budget of each run, s.
    pub budget_s: f64,
    /// Optimizers, in the order reported.
    pub optimizers: Vec<OptimizerKind>,
    /// Runs at a time (threads).
    pub jobs: usize,
    /// The surface's best-known speed, m/s.
    pub best_known: BestKnown,
}

fn robot(surface: &Surface, seed: u64) -> (SimRobot, f64) {
    let cfg = SimConfig::for_mode(surface.clone(), WalkMode::Forward, seed);
    let spacing = cfg.layout.mark_spacing();
    (SimRobot::new(cfg), spacing)
}

fn top_speed() -> f64 {
    WalkMode::Forward.max_speed(&EngineConstants::default())
}

/// The shared stage 0 and what it cost.
#[derive(Debug, Clone)]
pub(crate) struct SharedSweep {
    /// What it found.
    pub swept: SweepResult,
    /// Robot seconds it used.
    pub robot_seconds: f64,
    /// Its falls, their pick-ups' robot time and its stumbles.
    pub falls: Incidents,
}

/// What went wrong on a robot over a stretch of measurements.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Incidents {
    /// Falls (or a line given up): pick-ups.
    pub falls: u32,
    /// Robot seconds the pick-ups took.
    pub fall_robot_seconds: f64,
    /// Times the fall guard stopped a walk.
    pub stumbles: u32,
}

impl Incidents {
    /// A measurer's account so far.
    fn of(m: &walkcal_core::calibrate::measurer::Measurer) -> Self {
        Self {
            falls: m.falls,
            fall_robot_seconds: m.fall_robot_seconds,
            stumbles: m.stumbles,
        }
    }

    /// Both accounts together.
    fn plus(self, o: Self) -> Self {
        Self {
            falls: self.falls + o.falls,
            fall_robot_seconds: self.fall_robot_seconds + o.fall_robot_seconds,
            stumbles: self.stumbles + o.stumbles,
        }
    }
}

/// Stage 0 on the sweep robot: the start of every run.
pub(crate) fn shared_sweep(surface: &Surface) -> Result<SharedSweep, BenchError> {
    let (mut r, spacing) = robot(surface, SWEEP_SEED);
    let opts = CalibrationOptions::paper(WalkMode::Forward, 1, SWEEP_SEED);
    let mut m = measurer_for(&mut r, spacing, &opts);
    let swept = sweep(&mut m, &opts, &mut NullSink, &mut NoProgress)?;
    Ok(SharedSweep {
        swept,
        robot_seconds: m.robot_seconds_used,
        falls: Incidents::of(&m),
    })
}

/// What judge measurements of one set gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Judged {
    /// Mean speed over every measurement, a fall scored 0, m/s.
    pub speed_mps: f64,
    /// The same per judge robot, m/s.
    pub per_robot: Vec<f64>,
    /// Measurements made.
    pub measurements: usize,
    /// Falls among them.
    pub falls: usize,
    /// Stumbles among them (the fall guard stopped the walk; scored 0 like a fall).
    pub stumbles: usize,
}

/// Measures sets off the clock, on robots of their own.
struct Judge {
    robots: Vec<(SimRobot, f64)>,
    opts: CalibrationOptions,
}

impl Judge {
    /// `robots` judge robots seeded from `seed` on.
    fn new(surface: &Surface, seed: u64, robots: usize) -> Self {
        Self {
            robots: (0..robots as u64)
                .map(|k| robot(surface, seed.wrapping_add(k)))
                .collect(),
            opts: CalibrationOptions::paper(WalkMode::Forward, 1, seed),
        }
    }

    /// `n` measurements of `p` on each judge robot.
    fn judge(&mut self, p: &WalkParams, n: usize) -> Result<Judged, BenchError> {
        Ok(judge_on(&mut self.robots, &self.opts, p, n)?.0)
    }

    /// The mean of `n` measurements of `p` on the first judge robot, m/s.
    fn speed(&mut self, p: &WalkParams, n: usize) -> Result<f64, BenchError> {
        Ok(judge_on(&mut self.robots[..1], &self.opts, p, n)?
            .0
            .speed_mps)
    }
}

/// `n` measurements of `p` on each of `robots`, a fall scored 0; with robots that record
/// the truth, the measurements that walked set beside it (an empty tally otherwise).
fn judge_on(
    robots: &mut [(SimRobot, f64)],
    opts: &CalibrationOptions,
    p: &WalkParams,
    n: usize,
) -> Result<(Judged, AgainstTruth), BenchError> {
    let mut per_robot = Vec::new();
    let (mut total, mut falls, mut stumbles) = (0.0, 0, 0);
    let (mut walked, mut measured, mut truth) = (0, 0.0, 0.0);
    for (robot, spacing) in robots.iter_mut() {
        let mut sum = 0.0;
        let mut walks = Vec::new();
        let group = {
            let mut m = measurer_for(robot, *spacing, opts);
            for _ in 0..n {
                let r = m
                    .measure(p, top_speed(), &mut NullSink)
                    .map_err(CalibError::from)?;
                if r.fell {
                    falls += 1;
                } else if r.stumbled {
                    stumbles += 1;
                } else {
                    sum += r.value;
                    walks.push(r);
                }
            }
            m.group()
        };
        for r in &walks {
            if let Some(v) = true_speed(robot.truth(), r, group) {
                walked += 1;
                measured += r.value;
                truth += v;
            }
        }
        per_robot.push(sum / n.max(1) as f64);
        total += sum;
    }
    let measurements = n * robots.len();
    let w = walked.max(1) as f64;
    Ok((
        Judged {
            speed_mps: total / measurements.max(1) as f64,
            per_robot,
            measurements,
            falls,
            stumbles,
        },
        AgainstTruth {
            walked,
            measured_mps: measured / w,
            truth_mps: truth / w,
        },
    ))
}

/// The true speed over the intervals measurement `r` used (its first `group` accepted ones):
/// the trunk's travel over their time, as `walkcal sim walk` takes it. None without a truth
/// trace or intervals.
fn true_speed(
    trace: &[crate::TruthSample],
    r: &walkcal_core::calibrate::measurer::Measurement,
    group: usize,
) -> Option<f64> {
    let used: Vec<_> = r
        .intervals
        .iter()
        .filter(|i| i.rejected.is_none())
        .take(group)
        .collect();
    let dt: f64 = used.iter().map(|i| i.dt_s()).sum();
    if dt <= 0.0 || trace.is_empty() {
        return None;
    }
    let d: f64 = used
        .iter()
        .map(|i| {
            let (a, b) = (truth_at(trace, i.t0_s), truth_at(trace, i.t1_s));
            (b.x_m - a.x_m).hypot(b.y_m - a.y_m)
        })
        .sum();
    Some(d / dt)
}

/// What the calibration's measurer read against the ground truth, over the measurements that
/// walked ([`judge_against_truth`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AgainstTruth {
    /// Measurements that walked (did not fall or stumble) and had intervals to compare.
    pub walked: usize,
    /// Mean of their measured speeds, m/s.
    pub measured_mps: f64,
    /// Mean of the true speeds over the intervals each of them used (the trunk's travel over
    /// their time), m/s.
    pub truth_mps: f64,
}

/// [`judge_set`]'s measurements on judge robots that start with their battery at
/// `battery_frac` and their motors at `motor_temperature_c`, each measurement that walked set
/// beside the ground truth over the intervals it used: whether the measurer reads a set as it
/// walks (`walkcal bench judge`). A judge robot that records the truth walks the same
/// physical path.
pub fn judge_against_truth(
    surface: &Surface,
    p: &WalkParams,
    (robots, n, seed): (usize, usize, u64),
    (battery_frac, motor_temperature_c): (f64, f64),
) -> Result<(Judged, AgainstTruth), BenchError> {
    let mut judges: Vec<(SimRobot, f64)> = (0..robots as u64)
        .map(|k| {
            let mut cfg =
                SimConfig::for_mode(surface.clone(), WalkMode::Forward, seed.wrapping_add(k));
            cfg.record_truth = true;
            cfg.battery_frac = battery_frac;
            cfg.motor_temperature_c = motor_temperature_c;
            let spacing = cfg.layout.mark_spacing();
            (SimRobot::new(cfg), spacing)
        })
        .collect();
    let opts = CalibrationOptions::paper(WalkMode::Forward, 1, seed);
    judge_on(&mut judges, &opts, p, n)
}

/// `n` measurements of `p` on each of `robots` fresh judge robots seeded from `seed` on
/// (`walkcal bench judge`).
pub fn judge_set(
    surface: &Surface,
    p: &WalkParams,
    robots: usize,
    n: usize,
    seed: u64,
) -> Result<Judged, BenchError> {
    Judge::new(surface, seed, robots).judge(p, n)
}

/// Keeps each new best set and when it became best.
#[derive(Default)]
struct BestTrace(Vec<(f64, WalkParams, f64)>);

impl EventSink for BestTrace {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        if let Event::NewBest { params, speed, .. } = event {
            self.0.push((robot_s, *params, *speed));
        }
    }
}

/// What one stage-1 run (with its confirmation) on its own robot gave.
struct Stage1Run {
    out: walkcal_core::calibrate::Stage1,
    /// The optimizer's own best when it stopped, and its own energy for it.
    optimizer_best: (WalkParams, f64),
    evaluations: u32,
    /// Robot time when stage 1 began, s.
    t0: f64,
    robot_seconds: f64,
    /// Falls in stage 1 and its confirmation, the robot time their pick-ups took, and the
    /// stumbles.
    falls: Incidents,
}

/// Runs stage 1 of `opts` (forward, seeded by `opts.seed`) and its confirmation from `swept`
/// on a fresh robot.
fn run_stage1(
    surface: &Surface,
    swept: &SweepResult,
    opts: &CalibrationOptions,
    trace: &mut BestTrace,
) -> Result<Stage1Run, BenchError> {
    let (mut r, spacing) = robot(surface, opts.seed);
    let mut m = measurer_for(&mut r, spacing, opts);
    let t0 = m.robot_time_s();
    let out = stage1(&mut m, opts, swept, trace, &mut NoProgress)?;
    let optimizer_best = out.optimizer_best;
    Ok(Stage1Run {
        optimizer_best,
        out,
        evaluations: m.count,
        t0,
        robot_seconds: m.robot_time_s() - t0,
        falls: Incidents::of(&m),
    })
}

/// The options of a bench run: the paper's, forward, one set, with `kind` and a budget.
fn bench_options(kind: OptimizerKind, seed: u64, budget_s: f64) -> CalibrationOptions {
    let mut opts = CalibrationOptions::paper(WalkMode::Forward, 1, seed);
    opts.optimizer = kind;
    opts.budget_s = Some(budget_s);
    opts
}

/// Runs stage 1 and its confirmation with `kind` and `seed` from the shared sweep, and judges
/// the set handed over and the optimizer's best-so-far sets.
pub(crate) fn run_one(
    surface: &Surface,
    shared: &SharedSweep,
    kind: OptimizerKind,
    seed: u64,
    budget_s: f64,
    best_known_mps: f64,
) -> Result<RunReport, BenchError> {
    let swept = &shared.swept;
    let mut trace = BestTrace::default();
    let run = run_stage1(
        surface,
        swept,
        &bench_options(kind, seed, budget_s),
        &mut trace,
    )?;
    let t0 = run.t0;
    let (own_best, own_e) = run.optimizer_best;

    let mut judge = Judge::new(surface, seed.wrapping_add(10_000), 1);
    let mut bests = vec![(t0, swept.best, swept.best_speed)];
    bests.extend(trace.0.iter().copied());
    let mut reached = None;
    for (t, p, measured) in &bests {
        if *measured < JUDGE_FROM_FRAC * best_known_mps {
            continue;
        }
        if judge.speed(p, JUDGE_MEASUREMENTS)? >= TARGET_FRAC * best_known_mps {
            reached = Some(t - t0);
            break;
        }
    }
    let best_speed = judge.speed(&own_best, JUDGE_MEASUREMENTS)?;
    let mut finals = Judge::new(surface, seed.wrapping_add(40_000), FINAL_JUDGE_ROBOTS);
    let fin = finals.judge(&run.out.params, FINAL_JUDGE_MEASUREMENTS)?;
    let incidents = shared.falls.plus(run.falls);
    Ok(RunReport {
        seed,
        final_speed: fin.speed_mps,
        final_speed_per_judge: fin.per_robot,
        final_judge_falls: fin.falls,
        final_judge_stumbles: fin.stumbles,
        confirmed_speed: run.out.speed,
        confirmed_ci95: run.out.ci95,
        handed_over: run.out.confirmed.winner().label.clone(),
        best_speed,
        measured_best_speed: -own_e,
        robot_seconds_to_98: reached,
        evaluations: run.evaluations,
        robot_seconds: shared.robot_seconds + run.robot_seconds,
        falls: incidents.falls,
        fall_robot_seconds: incidents.fall_robot_seconds,
        stumbles: incidents.stumbles,
        stopped: run.out.reason.to_string(),
        best_params: own_best,
        final_params: run.out.params,
        error: None,
    })
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn range(v: &[f64]) -> (f64, f64) {
    (
        v.iter().copied().fold(f64::INFINITY, f64::min),
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
    )
}

/// Summarizes one optimizer's runs; `best_known_mps` is the surface's best-known speed.
pub(crate) fn summarize(
    kind: OptimizerKind,
    mut runs: Vec<RunReport>,
    best_known_mps: f64,
) -> OptimizerSummary {
    runs.sort_by_key(|r| r.seed);
    let times: Vec<f64> = runs
        .iter()
        .map(|r| r.robot_seconds_to_98.unwrap_or(f64::INFINITY))
        .collect();
    let t = median(times);
    let speeds: Vec<f64> = runs.iter().map(|r| r.best_speed).collect();
    let finals: Vec<f64> = runs.iter().map(|r| r.final_speed).collect();
    OptimizerSummary {
        name: kind.name().to_string(),
        default: kind == OptimizerKind::RECOMMENDED,
        seeds: runs.len(),
        median_final_speed: median(finals.clone()),
        final_speed_range: range(&finals),
        reached_98_final: finals
            .iter()
            .filter(|&&f| f >= TARGET_FRAC * best_known_mps)
            .count(),
        median_falls: median(runs.iter().map(|r| r.falls as f64).collect()),
        final_judge_falls: runs.iter().map(|r| r.final_judge_falls).sum(),
        median_stumbles: median(runs.iter().map(|r| r.stumbles as f64).collect()),
        final_judge_stumbles: runs.iter().map(|r| r.final_judge_stumbles).sum(),
        reached_98: runs
            .iter()
            .filter(|r| r.robot_seconds_to_98.is_some())
            .count(),
        failed: runs.iter().filter(|r| r.error.is_some()).count(),
        median_robot_seconds_to_98: t.is_finite().then_some(t),
        median_best_speed: median(speeds.clone()),
        best_speed_range: range(&speeds),
        median_evaluations: median(runs.iter().map(|r| r.evaluations as f64).collect()),
        median_robot_seconds: median(runs.iter().map(|r| r.robot_seconds).collect()),
        falls: runs.iter().map(|r| r.falls).sum(),
        runs,
    }
}

/// Runs every optimizer on every seed, `cfg.jobs` runs at a time; `done` is told of each run.
pub fn run(
    cfg: &BenchConfig,
    done: &(dyn Fn(OptimizerKind, &RunReport) + Sync),
) -> Result<BenchReport, BenchError> {
    let mut shared = shared_sweep(&cfg.surface)?;
    let sweep_best_speed = shared.swept.best_speed;
    if cfg.start == StartFrom::Default {
        let swept = &mut shared.swept;
        swept.best = WalkParams::default();
        swept.best_speed = swept.initial_speed;
        // The same information for every optimizer: the default set's measurement only.
        swept.samples.truncate(1);
    }
    let work: Vec<(OptimizerKind, u64)> = cfg
        .optimizers
        .iter()
        .flat_map(|&k| cfg.seeds.iter().map(move |&s| (k, s)))
        .collect();
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<(OptimizerKind, RunReport)>> = Mutex::new(Vec::new());
    std::thread::scope(|scope| {
        for _ in 0..cfg.jobs.clamp(1, work.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&(kind, seed)) = work.get(i) else {
                        break;
                    };
                    // A run that fails is reported as failed; the others go on.
                    let r = run_one(
                        &cfg.surface,
                        &shared,
                        kind,
                        seed,
                        cfg.budget_s,
                        cfg.best_known.speed_mps,
                    )
                    .unwrap_or_else(|e| RunReport::failed(seed, e.to_string()));
                    done(kind, &r);
                    if let Ok(mut v) = results.lock() {
                        v.push((kind, r));
                    }
                }
            });
        }
    });
    let results = results.into_inner().unwrap_or_default();
    let mut by_kind: BTreeMap<&'static str, Vec<RunReport>> = BTreeMap::new();
    let mut beat = Vec::new();
    for (kind, r) in results {
        if r.final_speed > cfg.best_known.speed_mps {
            beat.push(format!(
                "{} seed {}: {:.4} m/s",
                kind.name(),
                r.seed,
                r.final_speed
            ));
        }
        by_kind.entry(kind.name()).or_default().push(r);
    }
    beat.sort();
    Ok(BenchReport {
        surface: cfg.surface.name.clone(),
        best_known_speed: cfg.best_known.speed_mps,
        best_known_how: cfg.best_known.how.clone(),
        budget_seconds: cfg.budget_s,
        start: cfg.start,
        initial_speed: shared.swept.initial_speed,
        sweep_best_speed,
        sweep_robot_seconds: shared.robot_seconds,
        sweep_falls: shared.falls.falls,
        start_speed: shared.swept.best_speed,
        optimizers: cfg
            .optimizers
            .iter()
            .map(|&k| {
                summarize(
                    k,
                    by_kind.remove(k.name()).unwrap_or_default(),
                    cfg.best_known.speed_mps,
                )
            })
            .collect(),
        beat_best_known: beat,
    })
}

/// The long run that records a surface's best-known speed: stage 1 and its confirmation from
/// the shared sweep with `kind` and a budget of `budget_s` (the annealing slowed to cool by
/// 3 % per iteration, 325 iterations, so that it can use a long budget; the simulated battery
/// lasts about 75 minutes of walking), then the set handed over judged
/// [`BEST_KNOWN_MEASUREMENTS`] times on each of [`BEST_KNOWN_ROBOTS`] judge robots.
pub fn record_best_known(
    surface: &Surface,
    kind: OptimizerKind,
    seed: u64,
    budget_s: f64,
) -> Result<(BestKnown, RunReport), BenchError> {
    let shared = shared_sweep(surface)?;
    let mut opts = bench_options(kind, seed, budget_s);
    opts.anneal_max.cooling = 0.97;
    let mut trace = BestTrace::default();
    let run = run_stage1(surface, &shared.swept, &opts, &mut trace)?;
    let best = run.out.params;
    let mut judge = Judge::new(surface, seed.wrapping_add(20_000), BEST_KNOWN_ROBOTS);
    let j = judge.judge(&best, BEST_KNOWN_MEASUREMENTS)?;
    let known = BestKnown {
        speed_mps: j.speed_mps,
        measurements: j.measurements,
        falls: j.falls,
        stumbles: j.stumbles,
        params: best,
        how: format!(
            "walkcal bench best-known --surface {} --optimizer {} --seed {seed} --budget-minutes {}",
            surface.name,
            kind.name(),
            budget_s / 60.0
        ),
        recorded: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
    };
    let incidents = shared.falls.plus(run.falls);
    let run = RunReport {
        seed,
        final_speed: j.speed_mps,
        final_speed_per_judge: j.per_robot,
        final_judge_falls: j.falls,
        final_judge_stumbles: j.stumbles,
        confirmed_speed: run.out.speed,
        confirmed_ci95: run.out.ci95,
        handed_over: run.out.confirmed.winner().label.clone(),
        best_speed: j.speed_mps,
        measured_best_speed: -run.optimizer_best.1,
        robot_seconds_to_98: None,
        evaluations: run.evaluations,
        robot_seconds: shared.robot_seconds + run.robot_seconds,
        falls: incidents.falls,
        fall_robot_seconds: incidents.fall_robot_seconds,
        stumbles: incidents.stumbles,
        stopped: run.out.reason.to_string(),
        best_params: run.optimizer_best.0,
        final_params: best,
        error: None,
    };
    Ok((known, run))
}

/// Candidates a re-judging measures [`BEST_KNOWN_MEASUREMENTS`] times: the best by their
/// reports' judged speed.
pub const REJUDGE_CANDIDATES: usize = 5;
/// Candidates a re-judging measures on every judge robot.
pub const REJUDGE_FINALISTS: usize = 3;

/// A re-judged set: its mean speed on the first judge robot and, for a finalist, over every
/// judge robot, m/s.
pub(crate) type Rejudged = (WalkParams, f64, Option<Judged>);

/// Records a surface's best-known speed from the sets of earlier benchmark runs (`walkcal
/// bench best-known --candidates`): the [`REJUDGE_CANDIDATES`] handed-over and optimizer's
/// sets of highest judged speed in `reports` (the surface's runs only) and `recorded` (the set
/// on file, if any) are each measured [`BEST_KNOWN_MEASUREMENTS`] times on a first judge
/// robot; the [`REJUDGE_FINALISTS`] best of them as many times on each of
/// [`BEST_KNOWN_ROBOTS`] other judge robots; the finalist with the highest mean over those
/// (a fall scored 0) is recorded with that mean. The highest of several noisy means is biased
/// upwards, and some fast sets are fragile: the recorded mean is made only of measurements
/// made after the set was chosen among the candidates. Returns the entry (its `how` is `how`)
/// and every candidate's figures.
pub fn rejudge_best_known(
    surface: &Surface,
    reports: &[BenchReport],
    recorded: Option<&BestKnown>,
    how: String,
) -> Result<(BestKnown, Vec<Rejudged>), BenchError> {
    let mut runs: Vec<(f64, WalkParams)> = reports
        .iter()
        .filter(|r| r.surface == surface.name)
        .flat_map(|r| r.optimizers.iter().flat_map(|o| o.runs.iter()))
        .filter(|r| r.error.is_none())
        .flat_map(|r| {
            [
                (r.final_speed, r.final_params),
                (r.best_speed, r.best_params),
            ]
        })
        .collect();
    runs.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut sets: Vec<WalkParams> = recorded.map(|k| k.params).into_iter().collect();
    let from_runs_max = sets.len() + REJUDGE_CANDIDATES;
    for (_, p) in runs {
        if sets.len() >= from_runs_max {
            break;
        }
        if !sets.contains(&p) {
            sets.push(p);
        }
    }
    if sets.is_empty() {
        return Err(BenchError::BestKnown(format!(
            "the reports have no run on surface {}",
            surface.name
        )));
    }
    let mut judge = Judge::new(surface, 30_000, 1);
    let mut means: Vec<Rejudged> = Vec::new();
    for p in &sets {
        means.push((*p, judge.speed(p, BEST_KNOWN_MEASUREMENTS)?, None));
    }
    means.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut finals = Judge::new(surface, 30_001, BEST_KNOWN_ROBOTS);
    for m in means.iter_mut().take(REJUDGE_FINALISTS) {
        m.2 = Some(finals.judge(&m.0, BEST_KNOWN_MEASUREMENTS)?);
    }
    let (best, j) = means
        .iter()
        .filter_map(|(p, _, j)| j.clone().map(|j| (*p, j)))
        .max_by(|a, b| a.1.speed_mps.total_cmp(&b.1.speed_mps))
        .ok_or_else(|| BenchError::BestKnown("no candidate was judged".into()))?;
    Ok((
        BestKnown {
            speed_mps: j.speed_mps,
            measurements: j.measurements,
            falls: j.falls,
            stumbles: j.stumbles,
            params: best,
            how,
            recorded: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
        },
        means,
    ))
}

/// The plain table of a report.
pub fn table(r: &BenchReport) -> String {
    let mut s = format!(
        "surface {}: best-known {:.4} m/s, 98 % = {:.4} m/s; runs start from the {} set at {:.4} m/s (default set {:.4}, sweep's best {:.4}); budget {:.1} robot min per run\n",
        r.surface,
        r.best_known_speed,
        TARGET_FRAC * r.best_known_speed,
        match r.start {
            StartFrom::Default => "default",
            StartFrom::Sweep => "sweep's best",
        },
        r.start_speed,
        r.initial_speed,
        r.sweep_best_speed,
        r.budget_seconds / 60.0
    );
    s.push_str(&format!(
        "sweep: {:.0} robot s, {} falls (charged to every run); a run's set is the winner of its confirmation race, judged {} times on each of {} judge robots (a fall scores 0)\n",
        r.sweep_robot_seconds, r.sweep_falls, FINAL_JUDGE_MEASUREMENTS, FINAL_JUDGE_ROBOTS
    ));
    s.push_str(&format!(
        "{:<9} {:>7} {:>9} {:>12} {:>15} {:>14} {:>12} {:>11} {:>12} {:>16}\n",
        "optimizer",
        "default",
        "final 98%",
        "median final",
        "final min..max",
        "median robot s",
        "median falls",
        "judge falls",
        "best-so-far",
        "median s to 98 %"
    ));
    for o in &r.optimizers {
        s.push_str(&format!(
            "{:<9} {:>7} {:>9} {:>12.4} {:>15} {:>14.0} {:>12.1} {:>11} {:>12} {:>16}\n",
            o.name,
            if o.default { "yes" } else { "" },
            format!("{}/{}", o.reached_98_final, o.seeds),
            o.median_final_speed,
            format!("{:.3}..{:.3}", o.final_speed_range.0, o.final_speed_range.1),
            o.median_robot_seconds,
            o.median_falls,
            o.final_judge_falls,
            format!("{}/{}", o.reached_98, o.seeds),
            o.median_robot_seconds_to_98
                .map_or("not reached".to_string(), |t| format!("{t:.0}")),
        ));
    }
    for o in &r.optimizers {
        for run in &o.runs {
            if let Some(e) = &run.error {
                s.push_str(&format!("note: {} seed {} failed: {e}\n", o.name, run.seed));
            }
        }
    }
    for b in &r.beat_best_known {
        s.push_str(&format!(
            "note: {b} beat the best-known speed: record it again\n"
        ));
    }
    s
}
