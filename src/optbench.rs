//! The optimisers side by side (`walkcal bench optimizers`): each optimiser runs stage 1
//! (speed maximisation, forward walk) on the simulated robot from the same initial set and
//! box, for several seeds, and is judged on how soon its best set was truly at 98 % of the
//! best-known speed of the surface.
//!
//! How a run is judged, and why so:
//! - Stage 0 (the sweep) runs once per surface, on a robot of its own ([`SWEEP_SEED`]); every
//!   run searches its box. Every run starts from the same set: by default the engine's default
//!   set ([`StartFrom::Default`]). On `hard` the sweep's best set is already at 98 % of the
//!   best-known speed, so starting from it ([`StartFrom::Sweep`], as a calibration does) every
//!   optimiser "reaches" 98 % at once and the race says nothing about climbing.
//! - A run's robot time is the time its own robot walked during stage 1 (the measurements,
//!   the re-measurements of new bests, the walking between them).
//! - The optimiser's best-so-far set is what it would hand over if stopped. Its measured speed
//!   is biased upwards (the best of many noisy measurements), so each best-so-far set is
//!   measured again, off the clock, on a separate judge robot ([`JUDGE_MEASUREMENTS`]
//!   measurements, averaged). The run reached 98 % at the robot time its first best-so-far set
//!   judged at or above 98 % of the best-known speed became best. Sets whose own measurement
//!   is below 90 % of it are not judged, except the final one (such a set is hardly ever truly
//!   above 98 %: this can only make a reach time later, never sooner; the Bayesian optimiser's
//!   own figure is its model's posterior mean, which errs low as often as high, hence 90 % and
//!   not closer). The run's best speed is its final best set's judged speed.
//! - The best-known speed of a surface is recorded by a long run (`walkcal bench best-known`,
//!   [`record_best_known`]) or by measuring again the best sets of earlier reports
//!   (`--candidates`, [`rejudge_best_known`]), and kept in a TOML file.

use crate::calibrate::optimizer::OptimizerKind;
use crate::calibrate::{
    CalibError, CalibrationOptions, NoProgress, SweepResult, maximise, measurer_for, sweep,
};
use crate::gait::{EngineConstants, WalkMode, WalkParams};
use crate::robot::sim::surface::Surface;
use crate::robot::sim::{SimConfig, SimRobot};
use crate::session::{Event, EventSink, NullSink};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Seed of the robot that runs the shared stage 0.
pub const SWEEP_SEED: u64 = 1000;
/// Measurements of each judged set on the judge robot.
pub const JUDGE_MEASUREMENTS: usize = 3;
/// Measurements of the best-known set when it is recorded.
pub const BEST_KNOWN_MEASUREMENTS: usize = 10;
/// The share of the best-known speed a run must reach.
pub const TARGET_FRAC: f64 = 0.98;
/// Best-so-far sets measured below this share of the best-known speed are not judged (the
/// final best set always is).
pub const JUDGE_FROM_FRAC: f64 = 0.90;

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
    /// Forward speed, m/s (the mean of [`BEST_KNOWN_MEASUREMENTS`] measurements).
    pub speed_mps: f64,
    /// The set that walks it.
    pub params: WalkParams,
    /// The command that recorded it.
    pub how: String,
    /// When, UTC RFC 3339.
    pub recorded: String,
}

/// The best-known file: one table per surface name.
pub type BestKnownFile = BTreeMap<String, BestKnown>;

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

/// One optimiser's run on one seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunReport {
    /// The seed (of the optimiser and of the robot).
    pub seed: u64,
    /// The final best set's judged speed, m/s.
    pub best_speed: f64,
    /// Its speed as the run measured it, m/s.
    pub measured_best_speed: f64,
    /// Robot seconds until the first best-so-far set judged at 98 % of the best-known speed
    /// (None: not reached).
    pub robot_seconds_to_98: Option<f64>,
    /// Measurements made.
    pub evaluations: u32,
    /// Robot seconds the run walked.
    pub robot_seconds: f64,
    /// Times the robot fell (or gave up finding its line) and was put back at its start.
    #[serde(default)]
    pub falls: u32,
    /// Robot seconds those pick-ups took (part of `robot_seconds`).
    #[serde(default)]
    pub fall_robot_seconds: f64,
    /// Why it stopped ("budget", "temperature", "done").
    pub stopped: String,
    /// The final best set.
    pub best_params: WalkParams,
    /// Why the run failed, if it did (it then counts as not reaching 98 %, with speed 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

impl RunReport {
    /// The record of a run that failed.
    fn failed(seed: u64, error: String) -> Self {
        Self {
            seed,
            best_speed: 0.0,
            measured_best_speed: 0.0,
            robot_seconds_to_98: None,
            evaluations: 0,
            robot_seconds: 0.0,
            falls: 0,
            fall_robot_seconds: 0.0,
            stopped: "error".into(),
            best_params: WalkParams::default(),
            error: Some(error),
        }
    }
}

/// One optimiser over every seed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OptimizerSummary {
    /// Its name (`--optimizer`).
    pub name: String,
    /// Whether `walkcal calibrate` uses it unless told otherwise.
    pub default: bool,
    /// Seeds run.
    pub seeds: usize,
    /// Seeds that reached 98 % of the best-known speed.
    pub reached_98: usize,
    /// Seeds whose run failed (see their `error`).
    pub failed: usize,
    /// Median over the seeds of the robot seconds to 98 %, a seed that did not reach it
    /// counting as slower than any that did (None when the median seed did not reach it).
    pub median_robot_seconds_to_98: Option<f64>,
    /// Median judged best speed, m/s.
    pub median_best_speed: f64,
    /// Lowest and highest judged best speed over the seeds, m/s.
    pub best_speed_range: (f64, f64),
    /// Median measurements per run.
    pub median_evaluations: f64,
    /// Median robot seconds per run.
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
    /// The speed every run started from, m/s.
    pub start_speed: f64,
    /// Per optimiser, in the order asked for.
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
    /// Seeds, one run per optimiser each.
    pub seeds: Vec<u64>,
    /// Robot-time budget of each run, s.
    pub budget_s: f64,
    /// Optimisers, in the order reported.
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

/// Stage 0 on the sweep robot: the start of every run.
pub fn shared_sweep(surface: &Surface) -> Result<SweepResult, BenchError> {
    let (mut r, spacing) = robot(surface, SWEEP_SEED);
    let opts = CalibrationOptions::paper(WalkMode::Forward, 1, SWEEP_SEED);
    let mut m = measurer_for(&mut r, spacing, &opts);
    Ok(sweep(&mut m, &opts, &mut NullSink, &mut NoProgress)?)
}

/// Measures sets off the clock, on a robot of its own.
struct Judge {
    robot: SimRobot,
    spacing: f64,
    opts: CalibrationOptions,
}

impl Judge {
    fn new(surface: &Surface, seed: u64) -> Self {
        let (robot, spacing) = robot(surface, seed);
        Self {
            robot,
            spacing,
            opts: CalibrationOptions::paper(WalkMode::Forward, 1, seed),
        }
    }

    fn speed(&mut self, p: &WalkParams, n: usize) -> Result<f64, BenchError> {
        let mut m = measurer_for(&mut self.robot, self.spacing, &self.opts);
        let mut sum = 0.0;
        for _ in 0..n {
            sum += m
                .measure(p, top_speed(), &mut NullSink)
                .map_err(CalibError::from)?
                .value;
        }
        Ok(sum / n.max(1) as f64)
    }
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

/// What one stage-1 run on its own robot gave.
struct Stage1 {
    best: WalkParams,
    e_best: f64,
    stopped: &'static str,
    evaluations: u32,
    /// Robot time when stage 1 began, s.
    t0: f64,
    robot_seconds: f64,
    /// Falls in stage 1 and the robot time their pick-ups took.
    falls: (u32, f64),
}

/// Runs stage 1 of `opts` (forward, seeded by `opts.seed`) from `swept` on a fresh robot.
fn stage1(
    surface: &Surface,
    swept: &SweepResult,
    opts: &CalibrationOptions,
    sink: &mut dyn EventSink,
) -> Result<Stage1, BenchError> {
    let (mut r, spacing) = robot(surface, opts.seed);
    let mut m = measurer_for(&mut r, spacing, opts);
    let t0 = m.robot_time_s();
    let (falls0, fall_s0) = (m.falls, m.fall_robot_seconds);
    let (best, e_best, stopped) = maximise(&mut m, opts, swept, sink, &mut NoProgress)?;
    Ok(Stage1 {
        best,
        e_best,
        stopped,
        evaluations: m.count,
        t0,
        robot_seconds: m.robot_time_s() - t0,
        falls: (m.falls - falls0, m.fall_robot_seconds - fall_s0),
    })
}

/// The options of a bench run: the paper's, forward, one set, with `kind` and a budget.
fn bench_options(kind: OptimizerKind, seed: u64, budget_s: f64) -> CalibrationOptions {
    let mut opts = CalibrationOptions::paper(WalkMode::Forward, 1, seed);
    opts.optimizer = kind;
    opts.budget_s = Some(budget_s);
    opts
}

/// Runs stage 1 with `kind` and `seed` from `swept`, and judges it.
pub fn run_one(
    surface: &Surface,
    swept: &SweepResult,
    kind: OptimizerKind,
    seed: u64,
    budget_s: f64,
    best_known_mps: f64,
) -> Result<RunReport, BenchError> {
    let mut trace = BestTrace::default();
    let run = stage1(
        surface,
        swept,
        &bench_options(kind, seed, budget_s),
        &mut trace,
    )?;
    let (best, t0) = (run.best, run.t0);

    let mut judge = Judge::new(surface, seed.wrapping_add(10_000));
    let mut bests = vec![(t0, swept.best, swept.best_speed)];
    bests.extend(trace.0);
    let mut reached = None;
    let mut judged_last = None;
    for (k, (t, p, measured)) in bests.iter().enumerate() {
        if *measured < JUDGE_FROM_FRAC * best_known_mps && k + 1 < bests.len() {
            continue;
        }
        let s = judge.speed(p, JUDGE_MEASUREMENTS)?;
        if k + 1 == bests.len() {
            judged_last = Some(s);
        }
        if s >= TARGET_FRAC * best_known_mps {
            reached = Some(t - t0);
            break;
        }
    }
    let best_speed = match judged_last {
        Some(s) => s,
        None => judge.speed(&best, JUDGE_MEASUREMENTS)?,
    };
    Ok(RunReport {
        seed,
        best_speed,
        measured_best_speed: -run.e_best,
        robot_seconds_to_98: reached,
        evaluations: run.evaluations,
        robot_seconds: run.robot_seconds,
        falls: run.falls.0,
        fall_robot_seconds: run.falls.1,
        stopped: run.stopped.to_string(),
        best_params: best,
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

/// Summarises one optimiser's runs.
pub fn summarise(kind: OptimizerKind, mut runs: Vec<RunReport>) -> OptimizerSummary {
    runs.sort_by_key(|r| r.seed);
    let times: Vec<f64> = runs
        .iter()
        .map(|r| r.robot_seconds_to_98.unwrap_or(f64::INFINITY))
        .collect();
    let t = median(times);
    let speeds: Vec<f64> = runs.iter().map(|r| r.best_speed).collect();
    OptimizerSummary {
        name: kind.name().to_string(),
        default: kind == OptimizerKind::RECOMMENDED,
        seeds: runs.len(),
        reached_98: runs
            .iter()
            .filter(|r| r.robot_seconds_to_98.is_some())
            .count(),
        failed: runs.iter().filter(|r| r.error.is_some()).count(),
        median_robot_seconds_to_98: t.is_finite().then_some(t),
        median_best_speed: median(speeds.clone()),
        best_speed_range: (
            speeds.iter().copied().fold(f64::INFINITY, f64::min),
            speeds.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        ),
        median_evaluations: median(runs.iter().map(|r| r.evaluations as f64).collect()),
        median_robot_seconds: median(runs.iter().map(|r| r.robot_seconds).collect()),
        falls: runs.iter().map(|r| r.falls).sum(),
        runs,
    }
}

/// Runs every optimiser on every seed, `cfg.jobs` runs at a time; `done` is told of each run.
pub fn run(
    cfg: &BenchConfig,
    done: &(dyn Fn(OptimizerKind, &RunReport) + Sync),
) -> Result<BenchReport, BenchError> {
    let mut swept = shared_sweep(&cfg.surface)?;
    let sweep_best_speed = swept.best_speed;
    if cfg.start == StartFrom::Default {
        swept.best = WalkParams::default();
        swept.best_speed = swept.initial_speed;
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
                        &swept,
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
        if r.best_speed > cfg.best_known.speed_mps {
            beat.push(format!(
                "{} seed {}: {:.4} m/s",
                kind.name(),
                r.seed,
                r.best_speed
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
        initial_speed: swept.initial_speed,
        sweep_best_speed,
        start_speed: swept.best_speed,
        optimizers: cfg
            .optimizers
            .iter()
            .map(|&k| summarise(k, by_kind.remove(k.name()).unwrap_or_default()))
            .collect(),
        beat_best_known: beat,
    })
}

/// The long run that records a surface's best-known speed: stage 1 from the shared sweep with
/// `kind` and a budget of `budget_s` (the annealing slowed to cool by 3 % per iteration, 325
/// iterations, so that it can use a long budget; the simulated battery lasts about 75 minutes
/// of walking), then the best set measured
/// [`BEST_KNOWN_MEASUREMENTS`] times on a judge robot.
pub fn record_best_known(
    surface: &Surface,
    kind: OptimizerKind,
    seed: u64,
    budget_s: f64,
) -> Result<(BestKnown, RunReport), BenchError> {
    let swept = shared_sweep(surface)?;
    let mut opts = bench_options(kind, seed, budget_s);
    opts.anneal_max.cooling = 0.97;
    let run = stage1(surface, &swept, &opts, &mut NullSink)?;
    let best = run.best;
    let mut judge = Judge::new(surface, seed.wrapping_add(20_000));
    let speed = judge.speed(&best, BEST_KNOWN_MEASUREMENTS)?;
    let known = BestKnown {
        speed_mps: speed,
        params: best,
        how: format!(
            "walkcal bench best-known --surface {} --optimizer {} --seed {seed} --budget-minutes {}",
            surface.name,
            kind.name(),
            budget_s / 60.0
        ),
        recorded: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
    };
    let run = RunReport {
        seed,
        best_speed: speed,
        measured_best_speed: -run.e_best,
        robot_seconds_to_98: None,
        evaluations: run.evaluations,
        robot_seconds: run.robot_seconds,
        falls: run.falls.0,
        fall_robot_seconds: run.falls.1,
        stopped: run.stopped.to_string(),
        best_params: best,
        error: None,
    };
    Ok((known, run))
}

/// Candidates a re-judging measures [`BEST_KNOWN_MEASUREMENTS`] times: the best by their
/// reports' judged speed.
pub const REJUDGE_CANDIDATES: usize = 5;
/// Candidates a re-judging measures as many times again on a second judge robot.
pub const REJUDGE_FINALISTS: usize = 3;

/// A re-judged set: its mean speed on the first judge robot and, for a finalist, on the
/// second, m/s.
pub type Rejudged = (WalkParams, f64, Option<f64>);

/// Records a surface's best-known speed from the best sets of earlier benchmark runs
/// (`walkcal bench best-known --candidates`): the [`REJUDGE_CANDIDATES`] sets of highest
/// judged speed in `reports` (the surface's runs only) and `recorded` (the set on file, if
/// any) are each measured [`BEST_KNOWN_MEASUREMENTS`] times on a judge robot; the
/// [`REJUDGE_FINALISTS`] best of them as many times again on a second judge robot; the set
/// with the highest mean of both is recorded with that mean. The highest of several noisy
/// means is biased upwards, and some fast sets are fragile (a set measured at 0.352 m/s ten
/// times on one judge robot made 0.315 on another): half of the chosen set's measurements are
/// made after it was chosen among the candidates. Returns the entry (its `how` is `how`) and
/// every candidate's first and (for the finalists) second mean.
pub fn rejudge_best_known(
    surface: &Surface,
    reports: &[BenchReport],
    recorded: Option<&BestKnown>,
    how: String,
) -> Result<(BestKnown, Vec<Rejudged>), BenchError> {
    let mut runs: Vec<&RunReport> = reports
        .iter()
        .filter(|r| r.surface == surface.name)
        .flat_map(|r| r.optimizers.iter().flat_map(|o| o.runs.iter()))
        .filter(|r| r.error.is_none())
        .collect();
    runs.sort_by(|a, b| b.best_speed.total_cmp(&a.best_speed));
    let mut sets: Vec<WalkParams> = recorded.map(|k| k.params).into_iter().collect();
    let from_runs_max = sets.len() + REJUDGE_CANDIDATES;
    for r in runs {
        if sets.len() >= from_runs_max {
            break;
        }
        if !sets.contains(&r.best_params) {
            sets.push(r.best_params);
        }
    }
    if sets.is_empty() {
        return Err(BenchError::BestKnown(format!(
            "the reports have no run on surface {}",
            surface.name
        )));
    }
    let mut judge = Judge::new(surface, 30_000);
    let mut means: Vec<Rejudged> = Vec::new();
    for p in &sets {
        means.push((*p, judge.speed(p, BEST_KNOWN_MEASUREMENTS)?, None));
    }
    means.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut second = Judge::new(surface, 30_001);
    for m in means.iter_mut().take(REJUDGE_FINALISTS) {
        m.2 = Some(second.speed(&m.0, BEST_KNOWN_MEASUREMENTS)?);
    }
    let (best, speed) = means
        .iter()
        .filter_map(|(p, a, b)| b.map(|b| (*p, 0.5 * (a + b))))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .unwrap_or((sets[0], 0.0));
    Ok((
        BestKnown {
            speed_mps: speed,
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
        "{:<10} {:>7} {:>9} {:>18} {:>14} {:>17} {:>11} {:>13} {:>6}\n",
        "optimizer",
        "default",
        "reached",
        "median s to 98 %",
        "median best",
        "best min..max",
        "median evals",
        "median robot s",
        "falls"
    ));
    for o in &r.optimizers {
        s.push_str(&format!(
            "{:<10} {:>7} {:>9} {:>18} {:>14.4} {:>17} {:>11.0} {:>13.0} {:>6}\n",
            o.name,
            if o.default { "yes" } else { "" },
            format!("{}/{}", o.reached_98, o.seeds),
            o.median_robot_seconds_to_98
                .map_or("not reached".to_string(), |t| format!("{t:.0}")),
            o.median_best_speed,
            format!("{:.4}..{:.4}", o.best_speed_range.0, o.best_speed_range.1),
            o.median_evaluations,
            o.median_robot_seconds,
            o.falls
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
