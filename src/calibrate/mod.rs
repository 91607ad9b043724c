//! The calibration engine (METHOD.md stages 0-2): a one-parameter-at-a-time sweep, speed
//! maximisation by simulated annealing, and response optimisation with several parameter sets,
//! then the requested-vs-obtained table, all on any [`Robot`].

pub mod anneal;
pub mod bayes;
pub mod cma;
pub mod gp;
pub mod measurer;
pub mod optimizer;

use crate::gait::{EngineConstants, N_PARAMS, PARAM_SPECS, WalkMode, WalkParams};
use crate::profile::{ModeProfile, PROFILE_FORMAT_VERSION, Profile, Response, SpeedSet};
use crate::robot::{Robot, RobotError};
use crate::session::{Event, EventSink, StageKind};
use anneal::{AnnealConfig, f_min};
use measurer::{MeasureConfig, Measurer};
use optimizer::{Optimizer, OptimizerKind, Start};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Errors of a calibration run.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// An option is out of range.
    #[error("{0}")]
    BadOption(String),
    /// The robot failed.
    #[error(transparent)]
    Robot(#[from] RobotError),
}

/// Everything that shapes a calibration run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOptions {
    /// Walk mode.
    pub mode: WalkMode,
    /// Number of parameter sets (speed intervals), 1 to 6.
    pub sets: usize,
    /// Seed of the optimisers.
    pub seed: u64,
    /// Robot-time budget for the whole run, s (None: no budget).
    pub budget_s: Option<f64>,
    /// Stage 1 annealing constants.
    pub anneal_max: AnnealConfig,
    /// Stage 2 annealing constants.
    pub anneal_min: AnnealConfig,
    /// Measurement settings.
    pub measure: MeasureConfig,
    /// Values tried per parameter in the sweep.
    pub sweep_points: usize,
    /// Requested speeds in the response table.
    pub response_points: usize,
    /// The lowest interval starts at this fraction of v_max.
    pub low_frac: f64,
    /// A measured speed at or below this (m/s or rad/s) counts as not walking.
    pub min_walking_speed: f64,
    /// Fresh measurements of the stage-1 best set that give the reported best speed.
    pub confirm_measurements: usize,
    /// A proposal that beats the best is measured a second time and scored by the mean.
    pub recheck_new_best: bool,
    /// The optimiser of stages 1 and 2 (logs made before there was a choice: the annealing).
    #[serde(default)]
    pub optimizer: OptimizerKind,
}

impl CalibrationOptions {
    /// The paper's protocol.
    pub fn paper(mode: WalkMode, sets: usize, seed: u64) -> Self {
        Self {
            mode,
            sets,
            seed,
            budget_s: None,
            anneal_max: AnnealConfig::paper_max(),
            anneal_min: AnnealConfig::paper_min(),
            measure: MeasureConfig::default(),
            sweep_points: 5,
            response_points: 8,
            low_frac: 0.25,
            min_walking_speed: 0.02,
            confirm_measurements: 3,
            recheck_new_best: true,
            optimizer: OptimizerKind::Anneal,
        }
    }

    /// A short protocol for tests and demos: a 2-point sweep, fast cooling, a short table.
    pub fn quick(mode: WalkMode, sets: usize, seed: u64) -> Self {
        Self {
            anneal_max: AnnealConfig {
                cooling: 0.5,
                t_min: 0.1,
                ..AnnealConfig::paper_max()
            },
            anneal_min: AnnealConfig {
                cooling: 0.5,
                t_min: 0.3,
                ..AnnealConfig::paper_min()
            },
            sweep_points: 2,
            response_points: 5,
            ..Self::paper(mode, sets, seed)
        }
    }

    /// Checks the options; the error names the option at fault.
    pub fn validate(&self) -> Result<(), CalibError> {
        let bad = |s: String| Err(CalibError::BadOption(s));
        if !(1..=6).contains(&self.sets) {
            return bad(format!("--sets {} is outside 1..=6", self.sets));
        }
        if let Some(b) = self.budget_s
            && !(b.is_finite() && b > 0.0)
        {
            return bad(format!("--budget-minutes {} must be above 0", b / 60.0));
        }
        self.anneal_max.validate().map_err(CalibError::BadOption)?;
        self.anneal_min.validate().map_err(CalibError::BadOption)?;
        self.measure
            .filter
            .validate()
            .map_err(CalibError::BadOption)?;
        if self.sweep_points < 2 || self.response_points < 2 {
            return bad("sweep and response need at least 2 points".into());
        }
        Ok(())
    }
}

/// One set of the result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultSet {
    /// Lowest requested speed served.
    pub v_lo: f64,
    /// Highest requested speed served.
    pub v_hi: f64,
    /// The parameters.
    pub params: WalkParams,
}

/// The response table and its figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseReport {
    /// Requested speeds.
    pub requested: Vec<f64>,
    /// Obtained speeds.
    pub obtained: Vec<f64>,
    /// RMS of obtained - requested.
    pub rms_error: f64,
    /// Largest jump in obtained speed at a set boundary (both sets measured there).
    pub max_jump: f64,
}

/// What `walkcal calibrate --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    /// Walk mode.
    pub mode: WalkMode,
    /// Speed of the default set at the top request (measured once, at the start).
    pub initial_speed: f64,
    /// Speed of the best stage-1 set: the mean of fresh measurements after stage 1.
    pub best_speed: f64,
    /// best_speed / initial_speed - 1.
    pub improvement: f64,
    /// The best stage-1 set.
    pub best_params: WalkParams,
    /// Measurements made.
    pub evaluations: u32,
    /// Robot time used, s.
    pub robot_seconds: f64,
    /// Times the robot fell (or gave up finding its line) and was put back at its start.
    #[serde(default)]
    pub falls: u32,
    /// Robot time those pick-ups took, s (part of `robot_seconds`).
    #[serde(default)]
    pub fall_robot_seconds: f64,
    /// Wall time used, s.
    pub wall_seconds: f64,
    /// The sets, lowest interval first.
    pub sets: Vec<ResultSet>,
    /// The response after calibration.
    pub response: ResponseReport,
    /// Stage-1 and stage-2 runs stopped by the budget.
    pub budget_exhausted: bool,
}

/// Progress callback: stage, iteration, temperature, best speed, robot time used and left.
pub trait Progress {
    /// Called after each measurement.
    fn update(
        &mut self,
        stage: StageKind,
        iteration: u32,
        temperature: f64,
        best: f64,
        used_s: f64,
        left_s: Option<f64>,
    );
}

/// No progress output.
pub struct NoProgress;

impl Progress for NoProgress {
    fn update(&mut self, _: StageKind, _: u32, _: f64, _: f64, _: f64, _: Option<f64>) {}
}

/// Runs a whole calibration of one mode on `robot`.
pub fn run(
    robot: &mut dyn Robot,
    spacing: f64,
    opts: &CalibrationOptions,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<CalibrationResult, CalibError> {
    run_controlled(robot, spacing, opts, sink, progress, None)
}

/// [`run`], with an operator's pause, pace, abort and e-stop through `control`.
pub fn run_controlled(
    robot: &mut dyn Robot,
    spacing: f64,
    opts: &CalibrationOptions,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
    control: Option<std::sync::Arc<measurer::RunControl>>,
) -> Result<CalibrationResult, CalibError> {
    opts.validate()?;
    let wall = std::time::Instant::now();
    let mode = opts.mode;
    let top = mode.max_speed(&EngineConstants::default());
    let mut m = measurer_for(robot, spacing, opts);
    if let Some(c) = control {
        m = m.with_control(c);
    }
    let left = |m: &Measurer| budget_left(opts.budget_s, m);

    let swept = sweep(&mut m, opts, sink, progress)?;
    let initial_speed = swept.initial_speed;
    let mut budget_hit = swept.budget_hit;
    let (best_params, e_best, reason) = maximise(&mut m, opts, &swept, sink, progress)?;
    budget_hit |= reason == "budget";
    // The best of many noisy measurements is biased upwards (the winner's curse): its speed
    // is measured again, and the fresh measurements are what we report.
    let mut confirm = Vec::new();
    for _ in 0..opts.confirm_measurements {
        confirm.push(m.measure(&best_params, top, sink)?.value);
    }
    let best_speed = if confirm.is_empty() {
        -e_best
    } else {
        confirm.iter().sum::<f64>() / confirm.len() as f64
    };
    sink.emit(
        m.robot_time_s(),
        &Event::StageFinished {
            stage: StageKind::Maximise,
            best: best_params,
            energy: e_best,
            reason: reason.into(),
        },
    );
    sink.emit(
        m.robot_time_s(),
        &Event::BestConfirmed {
            params: best_params,
            speed: best_speed,
            measurements: confirm.len(),
        },
    );

    // Stage 2: n sets, the top interval first.
    let v_max = best_speed.max(opts.min_walking_speed * 2.0);
    let v0 = opts.low_frac * v_max;
    let n = opts.sets;
    let edges: Vec<f64> = (0..=n)
        .map(|k| v0 + (v_max - v0) * k as f64 / n as f64)
        .collect();
    let mut sets: Vec<ResultSet> = vec![
        ResultSet {
            v_lo: 0.0,
            v_hi: 0.0,
            params: best_params
        };
        n
    ];
    let mut start = best_params;
    for k in (0..n).rev() {
        let (v_l, v_u) = (edges[k], edges[k + 1]);
        sink.emit(
            m.robot_time_s(),
            &Event::StageStarted {
                stage: StageKind::Response,
                mode,
                detail: format!("interval {k}: [{v_l:.3}, {v_u:.3}]"),
            },
        );
        sink.emit(
            m.robot_time_s(),
            &Event::IntervalChosen { index: k, v_l, v_u },
        );
        let mut flip = false;
        let mut eval = |m: &mut Measurer,
                        p: &WalkParams,
                        sink: &mut dyn EventSink|
         -> Result<f64, CalibError> {
            // Alternate which end is measured first.
            flip = !flip;
            let (a, b) = if flip { (v_l, v_u) } else { (v_u, v_l) };
            let sa = m.measure(p, a, sink)?;
            let sb = m.measure(p, b, sink)?;
            let (s1, s2) = if flip {
                (sa.value, sb.value)
            } else {
                (sb.value, sa.value)
            };
            if sa.fell || sb.fell || s1 <= opts.min_walking_speed || s2 <= opts.min_walking_speed {
                return Ok(1.0); // far worse than any walking set
            }
            Ok(f_min(s1, s2, v_l, v_u))
        };
        let e0 = eval(&mut m, &start, sink)?;
        let mut opt = optimizer::build(
            opts.optimizer,
            &opts.anneal_min,
            Start {
                bounds: swept.bounds,
                initial: start,
                e_initial: e0,
                seed: opts.seed.wrapping_add(1 + k as u64),
                proposals: opts.optimizer.proposals(&opts.anneal_min),
                prior: Vec::new(),
            },
        );
        let reason = optimize_loop(
            opt.as_mut(),
            &mut m,
            opts.budget_s,
            StageKind::Response,
            sink,
            progress,
            &mut eval,
            &|_| best_speed,
            opts.recheck_new_best,
        )?;
        budget_hit |= reason == "budget";
        let (p, e) = opt.best();
        sink.emit(
            m.robot_time_s(),
            &Event::StageFinished {
                stage: StageKind::Response,
                best: p,
                energy: e,
                reason: reason.into(),
            },
        );
        sets[k] = ResultSet {
            v_lo: if k == 0 { 0.0 } else { v_l },
            v_hi: v_u,
            params: p,
        };
        start = p;
    }

    // The response table, and the jumps at the set boundaries.
    sink.emit(
        m.robot_time_s(),
        &Event::StageStarted {
            stage: StageKind::Validate,
            mode,
            detail: format!("{} speeds", opts.response_points),
        },
    );
    let set_for = |v: f64| -> WalkParams {
        sets.iter()
            .find(|s| v >= s.v_lo && v <= s.v_hi)
            .unwrap_or(&sets[n - 1])
            .params
    };
    let mut requested = Vec::new();
    let mut obtained = Vec::new();
    for j in 0..opts.response_points {
        let v = v0 + (v_max - v0) * j as f64 / (opts.response_points - 1) as f64;
        let o = m.measure(&set_for(v), v, sink)?.value;
        requested.push(v);
        obtained.push(o);
        progress.update(
            StageKind::Validate,
            j as u32,
            0.0,
            best_speed,
            m.robot_seconds_used,
            left(&m),
        );
    }
    // Both sets at each boundary, each measured as often as the best set was confirmed: one
    // measurement's noise (about 0.01 m/s) is as large as the jumps looked for.
    let repeats = opts.confirm_measurements.max(1);
    let mut max_jump: f64 = 0.0;
    for k in 1..n {
        let v = edges[k];
        let mut mean_at = |p: &WalkParams| -> Result<f64, CalibError> {
            let mut sum = 0.0;
            for _ in 0..repeats {
                sum += m.measure(p, v, sink)?.value;
            }
            Ok(sum / repeats as f64)
        };
        let below = mean_at(&sets[k - 1].params)?;
        let above = mean_at(&sets[k].params)?;
        max_jump = max_jump.max((below - above).abs());
    }
    let rms_error = (requested
        .iter()
        .zip(&obtained)
        .map(|(r, o)| (o - r).powi(2))
        .sum::<f64>()
        / requested.len() as f64)
        .sqrt();
    sink.emit(
        m.robot_time_s(),
        &Event::StageFinished {
            stage: StageKind::Validate,
            best: best_params,
            energy: rms_error,
            reason: "done".into(),
        },
    );
    m.stop()?;
    Ok(CalibrationResult {
        mode,
        initial_speed,
        best_speed,
        improvement: if initial_speed > 0.0 {
            best_speed / initial_speed - 1.0
        } else {
            0.0
        },
        best_params,
        evaluations: m.count,
        robot_seconds: m.robot_seconds_used,
        falls: m.falls,
        fall_robot_seconds: m.fall_robot_seconds,
        wall_seconds: wall.elapsed().as_secs_f64(),
        sets,
        response: ResponseReport {
            requested,
            obtained,
            rms_error,
            max_jump,
        },
        budget_exhausted: budget_hit,
    })
}

/// What stage 0 found: where stage 1 starts and the box it searches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepResult {
    /// Speed of the default set at the top request.
    pub initial_speed: f64,
    /// The best set of the sweep.
    pub best: WalkParams,
    /// Its speed.
    pub best_speed: f64,
    /// The box of stages 1 and 2, per parameter (mm).
    pub bounds: [(f64, f64); N_PARAMS],
    /// The robot-time budget ran out during the sweep.
    pub budget_hit: bool,
    /// Every measurement of the sweep: the set and its speed (a re-measured set twice).
    #[serde(default)]
    pub samples: Vec<(WalkParams, f64)>,
}

/// The measurer of a run of `opts` on `robot`.
pub fn measurer_for<'r>(
    robot: &'r mut dyn Robot,
    spacing: f64,
    opts: &CalibrationOptions,
) -> Measurer<'r> {
    let top = opts.mode.max_speed(&EngineConstants::default());
    let mut mcfg = opts.measure;
    mcfg.max_plausible_speed.get_or_insert(2.0 * top);
    Measurer::new(robot, opts.mode, spacing, mcfg)
}

/// Stage 0: one parameter at a time, from the default set, at the top request.
pub fn sweep(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<SweepResult, CalibError> {
    let mode = opts.mode;
    let top = mode.max_speed(&EngineConstants::default());
    let mut budget_hit = false;
    let now = m.robot_time_s();
    sink.emit(
        now,
        &Event::StageStarted {
            stage: StageKind::Sweep,
            mode,
            detail: format!("{} points per parameter", opts.sweep_points),
        },
    );
    let default = WalkParams::default();
    let initial_speed = m.measure(&default, top, sink)?.value;
    let mut samples = vec![(default, initial_speed)];
    let mut best_sweep = (default, initial_speed);
    let mut bounds: [(f64, f64); N_PARAMS] = PARAM_SPECS.map(|s| (s.min_mm, s.max_mm));
    for (i, spec) in PARAM_SPECS.iter().enumerate() {
        if budget_left(opts.budget_s, m) == Some(0.0) {
            // Out of robot time: the remaining parameters keep their documented ranges.
            budget_hit = true;
            break;
        }
        let mut usable: Vec<f64> = vec![default.get(i)];
        for k in 0..opts.sweep_points {
            // Spread inside the range, away from its very ends.
            let f = 0.1 + 0.8 * k as f64 / (opts.sweep_points - 1) as f64;
            let v = spec.min_mm + f * spec.range_mm();
            let p = default.with(i, v);
            let s = m.measure(&p, top, sink)?.value;
            samples.push((p, s));
            if s > opts.min_walking_speed {
                usable.push(v);
            }
            if s > best_sweep.1 {
                // Same guard as in the annealing: a new best is measured twice.
                let s = if opts.recheck_new_best {
                    let again = m.measure(&p, top, sink)?.value;
                    samples.push((p, again));
                    0.5 * (s + again)
                } else {
                    s
                };
                if s > best_sweep.1 {
                    best_sweep = (p, s);
                }
            }
            progress.update(
                StageKind::Sweep,
                i as u32,
                0.0,
                best_sweep.1,
                m.robot_seconds_used,
                budget_left(opts.budget_s, m),
            );
        }
        let lo = usable.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = usable.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        // The box for stage 1: the usable span, widened by half a sweep step where it stopped
        // at the last point tried, never beyond the documented range.
        let step = 0.8 * spec.range_mm() / (opts.sweep_points - 1) as f64;
        bounds[i] = (
            (lo - 0.5 * step).max(spec.min_mm),
            (hi + 0.5 * step).min(spec.max_mm),
        );
        if bounds[i].1 - bounds[i].0 < 1e-6 {
            bounds[i] = (spec.min_mm, spec.max_mm);
        }
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!(
                    "{} usable {:.1}..{:.1} mm",
                    spec.name, bounds[i].0, bounds[i].1
                ),
            },
        );
    }
    sink.emit(
        m.robot_time_s(),
        &Event::StageFinished {
            stage: StageKind::Sweep,
            best: best_sweep.0,
            energy: -best_sweep.1,
            reason: "done".into(),
        },
    );

    Ok(SweepResult {
        initial_speed,
        best: best_sweep.0,
        best_speed: best_sweep.1,
        bounds,
        budget_hit,
        samples,
    })
}

/// Stage 1: maximises speed from the sweep's best set inside its box with `opts.optimizer`;
/// returns the best set, its energy (-speed) and why the stage stopped ("temperature", "done"
/// or "budget").
pub fn maximise(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    swept: &SweepResult,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<(WalkParams, f64, &'static str), CalibError> {
    opts.validate()?;
    let top = opts.mode.max_speed(&EngineConstants::default());
    sink.emit(
        m.robot_time_s(),
        &Event::StageStarted {
            stage: StageKind::Maximise,
            mode: opts.mode,
            detail: format!("requested {top}"),
        },
    );
    let mut opt = optimizer::build(
        opts.optimizer,
        &opts.anneal_max,
        Start {
            bounds: swept.bounds,
            initial: swept.best,
            e_initial: -swept.best_speed,
            seed: opts.seed,
            proposals: opts.optimizer.proposals(&opts.anneal_max),
            prior: swept.samples.iter().map(|&(p, s)| (p, -s)).collect(),
        },
    );
    let reason = optimize_loop(
        opt.as_mut(),
        m,
        opts.budget_s,
        StageKind::Maximise,
        sink,
        progress,
        &mut |m: &mut Measurer, p: &WalkParams, sink: &mut dyn EventSink| {
            Ok(-m.measure(p, top, sink)?.value)
        },
        &|e| -e,
        opts.recheck_new_best,
    )?;
    let (best, e_best) = opt.best();
    Ok((best, e_best, reason))
}

/// Robot time left of the budget, s (None: no budget; Some(0.0): spent).
fn budget_left(budget_s: Option<f64>, m: &Measurer) -> Option<f64> {
    budget_s.map(|b| (b - m.robot_seconds_used).max(0.0))
}

/// Measures one proposal and returns its energy.
type Evaluate<'a> =
    dyn FnMut(&mut Measurer, &WalkParams, &mut dyn EventSink) -> Result<f64, CalibError> + 'a;

/// Runs an optimiser until it has finished or the robot-time budget is spent, measuring each
/// proposal with `eval` and reporting every step; returns why it stopped (the optimiser's
/// [`Optimizer::stop_reason`] or "budget"). `shown` turns an energy into the speed shown as
/// best (stage 1: -energy).
#[allow(clippy::too_many_arguments)]
fn optimize_loop(
    ann: &mut dyn Optimizer,
    m: &mut Measurer,
    budget_s: Option<f64>,
    stage: StageKind,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
    eval: &mut Evaluate<'_>,
    shown: &dyn Fn(f64) -> f64,
    recheck_new_best: bool,
) -> Result<&'static str, CalibError> {
    while !ann.finished() {
        if budget_left(budget_s, m) == Some(0.0) {
            return Ok("budget");
        }
        let (_, e_cur) = ann.current();
        let (iteration, temperature) = (ann.iteration(), ann.scale());
        let p = ann.propose();
        let mut e = eval(m, &p, sink)?;
        if recheck_new_best && ann.recheck_new_best() && e < ann.best().1 {
            // A single noisy measurement that beats the best is measured again before it can
            // become the best (otherwise a lucky outlier is kept for ever).
            let again = eval(m, &p, sink)?;
            e = 0.5 * (e + again);
        }
        let out = ann.observe(e);
        sink.emit(
            m.robot_time_s(),
            &Event::AnnealStep {
                iteration,
                temperature,
                energy: e_cur,
                candidate_energy: e,
                accepted: out.accepted,
            },
        );
        if out.new_best {
            // The optimiser's best: the set just measured, or (for a model of the noise) the
            // set its model now rates best, with the model's energy.
            let (params, energy) = ann.best();
            sink.emit(
                m.robot_time_s(),
                &Event::NewBest {
                    params,
                    energy,
                    speed: shown(energy),
                },
            );
        }
        let left = budget_left(budget_s, m);
        progress.update(
            stage,
            iteration,
            temperature,
            shown(ann.best().1),
            m.robot_seconds_used,
            left,
        );
    }
    Ok(ann.stop_reason())
}

/// Builds the surface profile of a result.
pub fn profile_of(result: &CalibrationResult, surface: &str, robot_id: &str) -> Profile {
    let mut modes = BTreeMap::new();
    modes.insert(
        result.mode.name().to_string(),
        ModeProfile {
            unit: result.mode.unit().to_string(),
            v_max: result.best_speed,
            sets: result
                .sets
                .iter()
                .map(|s| SpeedSet {
                    v_lo: s.v_lo,
                    v_hi: s.v_hi,
                    params: s.params,
                })
                .collect(),
            response: Response {
                requested: result.response.requested.clone(),
                obtained: result.response.obtained.clone(),
            },
            odometry: None,
            odometry_default_walk: None,
        },
    );
    Profile {
        format_version: PROFILE_FORMAT_VERSION,
        surface: surface.to_string(),
        robot_id: robot_id.to_string(),
        created: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
        modes,
    }
}
