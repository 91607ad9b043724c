//! The calibration engine (METHOD.md stages 0-2): a one-parameter-at-a-time sweep, speed
//! maximization by simulated annealing, and response optimization with several parameter sets,
//! then the requested-vs-obtained table, all on any [`Robot`].

pub mod anneal;
pub mod bayes;
pub mod cma;
pub mod confirm;
pub mod gp;
pub mod measurer;
pub mod optimizer;
pub mod pool;

use crate::event::{Event, EventSink, StageKind};
use crate::gait::{EngineConstants, N_PARAMS, PARAM_SPECS, WalkMode, WalkParams};
use crate::profile::{ModeProfile, PROFILE_FORMAT_VERSION, Profile, Response, SpeedSet};
use crate::robot::{Robot, RobotError};
use anneal::{AnnealConfig, f_min};
use measurer::{MeasureConfig, Measurer, WalkIn};
use optimizer::{Optimizer, OptimizerKind, Start};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Errors of a calibration run.
#[derive(Debug, thiserror::Error)]
pub enum CalibError {
    /// An option is out of range.
    #[error(transparent)]
    BadOption(#[from] crate::BadOption),
    /// The robot failed.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// The robot-time budget ran out before the run could hand over confirmed sets.
    #[error(
        "the robot-time budget of {:.1} min is spent ({:.1} min used, in the {phase}): the run stops without a profile",
        budget_s / 60.0,
        used_s / 60.0
    )]
    BudgetSpent {
        /// The budget, s.
        budget_s: f64,
        /// Robot time the measurements used, s.
        used_s: f64,
        /// What the run was doing.
        phase: String,
    },
    /// After the sweep the budget left cannot pay for the confirmation races and the
    /// validation, whatever the optimizers do: the run stops there rather than spend it.
    #[error(
        "after the sweep {:.1} of the {:.1}-minute budget are left, and confirming and validating {sets} set(s) needs about {:.1} min more: the run stops without a profile (give --budget-minutes {:.0} or more, or fewer --sets)",
        left_s / 60.0,
        budget_s / 60.0,
        needed_s / 60.0,
        ((budget_s - left_s + needed_s) / 60.0 * 1.25).ceil()
    )]
    BudgetTooSmall {
        /// The budget, s.
        budget_s: f64,
        /// Robot time left of it after the sweep, s.
        left_s: f64,
        /// Robot time the races and the validation need, s (estimated from the sweep).
        needed_s: f64,
        /// Parameter sets asked for.
        sets: usize,
    },
}

/// Where a calibration's robot-time budget stops things, each a robot time used by the
/// measurements (s; none without a budget). The budget is a hard limit: no measurement starts
/// past it. Before that, each optimizer stops in time to leave what the races and the
/// validation after it need (estimated from the measurements so far), and a race stops adding
/// measurements where it would eat into what follows it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BudgetPlan {
    /// No measurement starts past this.
    pub limit_s: Option<f64>,
    /// The optimizer of the stage under way proposes no more past this.
    pub optimizer_until_s: Option<f64>,
    /// The race under way adds no measurements past this (its first round is always made).
    pub race_until_s: Option<f64>,
}

/// Root-mean-square of obtained minus requested over (requested, obtained) rows (NaN for
/// none): the response table's error, in the validation and on the screens alike.
pub fn rms_error(rows: impl IntoIterator<Item = (f64, f64)>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for (requested, obtained) in rows {
        sum += (obtained - requested).powi(2);
        n += 1;
    }
    (sum / n as f64).sqrt()
}

/// The measurements a confirmation race plans: the winner measured `min_chosen` times, about
/// two others `min_each` times, and `runners_up` more candidates `min_each` times.
fn race_measurements(c: &confirm::ConfirmConfig, runners_up: usize) -> f64 {
    (c.min_chosen + (2 + runners_up) * c.min_each) as f64
}

/// Measurement times vary (a fall costs a pick-up): the budget's plan takes them this much
/// longer than the measurements so far say.
const PLAN_MARGIN: f64 = 1.15;

/// The edges of the sets' speed intervals for a top speed `v_max`: from `low_frac` of it up,
/// in equal steps (the lowest set serves from 0 in the profile).
fn set_edges(opts: &CalibrationOptions, v_max: f64) -> Vec<f64> {
    let v0 = opts.low_frac * v_max;
    let n = opts.sets;
    (0..=n)
        .map(|k| v0 + (v_max - v0) * k as f64 / n as f64)
        .collect()
}

/// Robot time of a measurement at a requested speed, as the run's measurements so far say:
/// `a + b / v` (a fixed part, and a distance walked at the speed), fitted by least squares to
/// each measurement's time against its request, and taken `PLAN_MARGIN` longer. With one
/// speed only (the sweep measures at the top), its mean is split 40 % fixed, 60 % distance.
#[derive(Debug, Clone, Copy)]
struct MeasureTime {
    a: f64,
    b: f64,
}

impl MeasureTime {
    /// The fit taken `PLAN_MARGIN` longer (what a budget plans with).
    fn fit(times: &[(f64, f64)]) -> Self {
        let t = Self::fit_plain(times);
        Self {
            a: PLAN_MARGIN * t.a,
            b: PLAN_MARGIN * t.b,
        }
    }

    /// The least-squares fit itself (what an estimate of the time left uses).
    fn fit_plain(times: &[(f64, f64)]) -> Self {
        let pts: Vec<(f64, f64)> = times
            .iter()
            .filter(|(v, t)| *v > 1e-6 && t.is_finite())
            .map(|&(v, t)| (1.0 / v, t))
            .collect();
        let n = pts.len() as f64;
        if pts.is_empty() {
            return Self { a: 0.0, b: 0.0 };
        }
        let (mx, my) = (
            pts.iter().map(|p| p.0).sum::<f64>() / n,
            pts.iter().map(|p| p.1).sum::<f64>() / n,
        );
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let (a, b) = if sxx > 1e-9 * n * mx * mx && sxy > 0.0 {
            let b = sxy / sxx;
            ((my - b * mx).max(0.0), b)
        } else {
            (0.4 * my, 0.6 * my / mx.max(1e-9))
        };
        Self { a, b }
    }

    /// The estimate's model: the shape of the fit (its share of distance at `v_top` held
    /// within 30-90 %, as a few slow or fallen measurements can tilt it), scaled so that it
    /// gives the measurements so far the time they took (a fall's pick-up included).
    fn shaped(times: &[(f64, f64)], v_top: f64) -> Self {
        let fit = Self::fit_plain(times);
        let at_top = fit.at(v_top).max(1e-9);
        let share = (fit.b / v_top.max(1e-3) / at_top).clamp(0.3, 0.9);
        let shape = Self {
            a: 1.0 - share,
            b: share * v_top.max(1e-3),
        };
        let modeled: f64 = times.iter().map(|&(v, _)| shape.at(v)).sum();
        let took: f64 = times.iter().map(|m| m.1).sum();
        let k = took / modeled.max(1e-9);
        Self {
            a: k * shape.a,
            b: k * shape.b,
        }
    }

    /// Robot time of one measurement at `v`, s.
    fn at(&self, v: f64) -> f64 {
        self.a + self.b / v.max(1e-3)
    }
}

/// Robot time the fixed part of the first `sets` sets of stage 2 takes (their start pair and
/// their race, both ends measured each time), from the top set down: `edges` are theirs.
fn stage2_fixed_s(opts: &CalibrationOptions, edges: &[f64], sets: usize, t: &MeasureTime) -> f64 {
    let per_pair = |k: usize| t.at(edges[k]) + t.at(edges[k + 1]);
    let pairs = 0.5 * opts.stage2_fixed_measurements();
    (0..sets.min(edges.len().saturating_sub(1)))
        .map(|k| pairs * per_pair(k))
        .sum()
}

/// Robot time the first `sets` stage-2 optimizers plan.
fn stage2_optimizer_s(
    opts: &CalibrationOptions,
    edges: &[f64],
    sets: usize,
    t: &MeasureTime,
) -> f64 {
    let pairs = 0.5 * opts.stage2_optimizer_measurements();
    (0..sets.min(edges.len().saturating_sub(1)))
        .map(|k| pairs * (t.at(edges[k]) + t.at(edges[k + 1])))
        .sum()
}

/// Robot time of the validation: the top set's check, the response points, and both sets at
/// each boundary.
fn validation_s(opts: &CalibrationOptions, edges: &[f64], t: &MeasureTime) -> f64 {
    let (v0, v_max) = (edges[0], edges[edges.len() - 1]);
    let points: f64 = (0..opts.response_points)
        .map(|j| t.at(v0 + (v_max - v0) * j as f64 / (opts.response_points.max(2) - 1) as f64))
        .sum();
    let boundaries: f64 = edges[1..edges.len() - 1]
        .iter()
        .map(|&v| 2.0 * BOUNDARY_REPEATS as f64 * t.at(v))
        .sum();
    let top_check = CHECK_PLANNED_MEASUREMENTS * opts.race_units() * t.at(v_max);
    points + boundaries + top_check
}

/// Mark intervals a calibration's measurement takes (the paper's learner is fed 3). The speed
/// is fitted through the marks' times (`measure::fitted_speed`); with 5 intervals a
/// measurement scatters by 1.1-1.3 % instead of 2.3-2.9 % for a third more robot time (see
/// [`confirm::RACE_GROUP`]). Over ten default forward calibrations per surface (stages 0 and
/// 1, judged by ground truth), the stage-1 set reached 98 % of the best-known speed on carpet
/// 7 times with 5 intervals and 3 times with 3 (hard: 7 and 8), for 21.4 / 26.9 robot minutes
/// against 18.0 / 22.1.
pub const SEARCH_GROUP: usize = 5;

/// The sweep's walk-in for a set at an end of its parameter's range (the first or last of
/// its points): before it walks at the top request it walks [`SWEEP_WALK_IN_S`] at this
/// fraction of it. In ten default calibrations (hard and carpet, seeds 1-5), 12 of the
/// sweep's 15 falls came at the ends, 9 of them at the lowest forward offset of the front
/// legs (ffo -31 mm), which on `sim walk` stumbles at 0.12 m/s without falling (0 falls in
/// 12 walks of 12 s, 11 of them stumbling) and falls at 0.3 m/s in 7 of 12.
pub const SWEEP_WALK_IN_FRAC: f64 = 0.4;

/// How long the sweep's walk-in lasts, robot s (see [`SWEEP_WALK_IN_FRAC`]): at 0.12 m/s the
/// ffo -31 mm set stumbled within 4 s in 9 of 12 walks, within 6 s in 11.
pub const SWEEP_WALK_IN_S: f64 = 5.0;

/// Long measurements of the top interval's set at the top request before the profile's top
/// speed is written, at least (see [`top_check`]). Over the race's long group of marks one
/// measurement scatters by 0.75 % on hard and 1.15 % on carpet (pooled over the sets measured
/// more than once in 30 default calibrations at 5e8669d), with heavier tails than that: with
/// one, a full carpet run's top speed read 2.7 % above what its set walks (0.3195 m/s against
/// 0.311 on six judge robots). Two halve the variance for about 15 robot s.
pub const TOP_CHECK_REPEATS: usize = 2;

/// The standard error of the top check's mean, as a fraction of it, above which the check
/// measures on (to [`CHECK_MAX_MEASUREMENTS`]) and, still above it then, the top interval's
/// set is too unsteady to give the profile its top speed (stage 1's set, whose speed its race
/// and claim check confirmed, takes the interval). A steady set's long measurements scatter by
/// 0.75-1.15 % (see [`TOP_CHECK_REPEATS`]), a standard error of about 0.5 % over three. A full
/// hard run's stage-2 top set (seed 2, after the battery swap) walked 0.342, 0.320 and 0.338
/// m/s in its check (a standard error of 2.0 %), and the profile said 0.333 m/s for a set
/// that walks 0.317-0.326 on fresh robots (3.7 % less) and 0.305-0.322 on warm ones.
pub const TOP_CHECK_SE_FRAC: f64 = 0.01;

/// Robot time a check at the top request walks without a stop, at least, s: the claim check
/// of stage 1's set and the top check of stage 2's top set measure on (up to
/// [`CHECK_MAX_MEASUREMENTS`]) until they have walked this long at the top request. A set can
/// walk short measurements and still not hold a sustained walk at its top speed, which is what
/// a match asks of it: a quick carpet run's stage-2 top set walked its race (whose
/// measurements alternate between the interval's ends) and two back-to-back measurements at
/// the top (22 robot s) without a stumble; on fresh simulated robots it stumbled after 1-26 s
/// of walking at 0.3 m/s in each of 12 walks (its stage-1 set, walked the same way for 60 s,
/// in none). The calibrating robot, 20 minutes into its run, walked it for 38 s in this check
/// without a stumble: a check on one robot does not see everything (see [`top_check`]).
pub const CHECK_WALK_S: f64 = 30.0;

/// The most measurements a check at the top request takes (see [`CHECK_WALK_S`]).
pub const CHECK_MAX_MEASUREMENTS: usize = 6;

/// The fewest measurements whose standard error a check trusts: a check that measures on
/// while its standard error is too large takes at least this many (a standard error from two
/// has one degree of freedom: its 95 % interval reaches 12.7 of it either side). Two back-to-back
/// measurements of one set on one robot can agree far better than the set's walk does: a
/// quick carpet run's top check (seed 5, session 26) read 0.3142 and 0.3141 m/s, a standard
/// error of 0.02 %, for a set whose measurements on fresh robots scatter by 3 % (0.282-0.313,
/// mean 0.298, 30 measurements on robots 101-103), and the profile promised 0.314 m/s. (With
/// three, that check read 0.3142 a third time: the calibrating robot walked the set that
/// steadily; a third measurement does not see what the robot does not do.)
pub const CHECK_SE_MIN_MEASUREMENTS: usize = 3;

/// Measurements a check at the top request is planned with by a budget (about
/// [`CHECK_WALK_S`] of the race's long measurements at a fast set's speed).
const CHECK_PLANNED_MEASUREMENTS: f64 = 3.0;

/// What a check at the top request saw (see [`sustained_check`]).
#[derive(Debug, Default)]
struct SustainedCheck {
    /// The speeds of the measurements that walked.
    speeds: Vec<f64>,
    /// A measurement fell, stumbled or did not walk: the check stopped there.
    failed: bool,
    /// Measurements that tilted the robot past the margin.
    tilted: usize,
    /// Measurements in which the robot lost its line.
    lost: usize,
}

impl SustainedCheck {
    /// The mean of the speeds.
    fn mean(&self) -> f64 {
        self.speeds.iter().sum::<f64>() / self.speeds.len().max(1) as f64
    }

    /// The standard error of the mean as a fraction of the mean (infinite with fewer than
    /// [`CHECK_SE_MIN_MEASUREMENTS`] speeds).
    fn se_frac(&self) -> f64 {
        if self.speeds.len() < CHECK_SE_MIN_MEASUREMENTS {
            return f64::INFINITY;
        }
        let (mean, sd) = crate::odometry::mean_stdev(&self.speeds);
        sd / (self.speeds.len() as f64).sqrt() / mean.abs().max(1e-9)
    }
}

/// Measures `params` at `requested` over the race's long group of marks, at least `repeats`
/// times and on until the check has walked [`CHECK_WALK_S`] of robot time and, with
/// `steady_se_frac`, until the standard error of its mean is at most that fraction of the
/// mean (at most [`CHECK_MAX_MEASUREMENTS`] in all); the robot walks on from one measurement
/// into the next. It stops at the first measurement that fails: one fall is the operator's
/// walk already.
fn sustained_check(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    params: &WalkParams,
    requested: f64,
    (repeats, steady_se_frac): (usize, Option<f64>),
    sink: &mut dyn EventSink,
) -> Result<SustainedCheck, CalibError> {
    let from_s = m.robot_seconds_used;
    let mut c = SustainedCheck::default();
    m.with_group(opts.race_group(), |m| -> Result<(), CalibError> {
        while c.speeds.len() < repeats
            || (c.speeds.len() < CHECK_MAX_MEASUREMENTS
                && (m.robot_seconds_used - from_s < CHECK_WALK_S
                    || steady_se_frac.is_some_and(|f| c.se_frac() > f)))
        {
            let r = measure_in_budget(m, params, requested, sink)?;
            if r.failed() || r.value <= opts.min_walking_speed {
                c.failed = true;
                break;
            }
            c.tilted += usize::from(r.too_tilted);
            c.lost += usize::from(r.lines_left_walking > 0);
            c.speeds.push(r.value);
        }
        Ok(())
    })?;
    Ok(c)
}

/// The profile's top speed. Stage 1's speed is its own set's; when stage 2 handed the top
/// interval another set (one that tracks the requests better), that set is measured at the
/// top request over the race's long group of marks, [`TOP_CHECK_REPEATS`] times at least and
/// for [`CHECK_WALK_S`] without a stop (see [`sustained_check`]), and the top speed is their
/// mean: what the top set reaches, whether slower than stage 1's set (over ten default
/// calibrations on the simulator, stage 2's top set walked 0.4-3.9 % slower at the top than
/// stage 1's) or faster (a quick run's top set walked 3.2 % faster than the stage-1 speed the
/// profile then said). The top request is the engine's, where stage 1 measured its set:
/// measured at stage 1's speed instead, a quick carpet run's top set (which tracks its
/// requests) read 0.273 m/s where it reaches 0.290, and the profile promised 5.8 % too little.
/// None when the set did not walk through its check (it fell, stumbled or lost its line for
/// good), walked two ways at the top request in the run ([`two_ways`]), or walked slower at
/// the top request than stage 1's set by more than the response's
/// jump limit ([`JUMP_LIMIT_FRAC`] of the top request: a difference the response promises not
/// to make at a set boundary is a loss of top speed): it is not handed over then, and stage
/// 1's set takes the interval (see [`stage1_set_on_top`]). Both came after the stage-2 race
/// had put stage 1's set out (it stumbled once, or tilted past the margin twice, there) and
/// every other set that tracked better: a quick random-search run on carpet handed the top interval
/// [0.192, 0.308] m/s to a set that walked 0.165 at the top request, and wrote a profile its
/// own loader refused; a quick CMA-ES run on carpet to one that walked 0.277 where stage 1's
/// walked 0.306, and stumbled in all of 12 walks of 30 s at 0.3 m/s on fresh simulated robots
/// (stage 1's set in none of 6 walks of 60 s).
fn top_check(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    top_set: &WalkParams,
    stage1_set: WalkParams,
    v_max: f64,
    sink: &mut dyn EventSink,
) -> Result<Option<f64>, CalibError> {
    if *top_set == stage1_set {
        return Ok(Some(v_max));
    }
    let top = opts.mode.max_speed(&EngineConstants::default());
    let check = sustained_check(
        m,
        opts,
        top_set,
        top,
        (TOP_CHECK_REPEATS, Some(TOP_CHECK_SE_FRAC)),
        sink,
    )?;
    let u = opts.mode.unit();
    let (mean, se_frac) = (check.mean(), check.se_frac());
    let why = if check.failed || check.speeds.is_empty() {
        Some(format!("did not walk through its check at {top:.3} {u}"))
    } else if let Some(t) = two_ways(&m.walked, top_set, top) {
        Some(format!(
            "walked two ways at the top request ({})",
            t.describe(u)
        ))
    } else if se_frac > TOP_CHECK_SE_FRAC {
        Some(format!(
            "walked {mean:.3} {u} at the top request ({top:.3} {u}) with a standard error of {:.1} % over {} measurements, too unsteady for the profile's top speed",
            100.0 * se_frac,
            check.speeds.len()
        ))
    } else if mean < v_max - JUMP_LIMIT_FRAC * top {
        Some(format!(
            "walks {mean:.3} {u} at the top request ({top:.3} {u}), more than the response's jump limit ({:.3} {u}) below stage 1's set",
            JUMP_LIMIT_FRAC * top
        ))
    } else {
        None
    };
    if let Some(why) = why {
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!(
                    "top speed: the top interval's set {why}; stage 1's set, checked at {v_max:.3} {u}, takes the top interval"
                ),
            },
        );
        return Ok(None);
    }
    sink.emit(
        m.robot_time_s(),
        &Event::Note {
            message: format!(
                "top speed: at the top request ({top:.3} {u}), stage 1's set walked {v_max:.3} {u}, the top interval's set walks {mean:.3} {u}: the profile's top speed is {mean:.3} {u}{}",
                m.robot_state_in_parens()
            ),
        },
    );
    Ok(Some(mean))
}

/// The top interval's set when stage 2's failed its top check: stage 1's set, which walked
/// its claim check at the top without a stop, with the speeds stage 2 measured it at the
/// interval's ends (its race's measurements that walked, else the pair before the search,
/// `start_sample`, else the requests `(v_lo, v_max)`, and the returned flag is `false`). A top set that stumbled at the start of its check had been
/// left in the profile with stage 1's top speed, which it does not reach (a quick hard run's
/// profile said 0.337 m/s for a set that walks 0.322; a quick carpet one 0.304 for 0.293).
/// Stage 1's set takes the interval even when it fell in stage 2 as well: of the two, it is
/// the one that walked a sustained check at the top.
fn stage1_set_on_top(
    top: &ResultSet,
    stage1_set: WalkParams,
    race: &confirm::Confirmed,
    start_sample: &confirm::Sample,
    (v_lo, v_max): (f64, f64),
) -> (ResultSet, bool) {
    let walked = race.walked(&stage1_set).map(|c| c.mean_speeds);
    let (confirmed_speeds, measured) = match walked {
        Some(speeds) => (speeds, true),
        None if !start_sample.fell => (start_sample.speeds, true),
        None => ((v_lo, v_max), false),
    };
    (
        ResultSet {
            params: stage1_set,
            confirmed_speeds,
            ..top.clone()
        },
        measured,
    )
}

/// The earlier of two robot times, either of which may be absent.
fn earliest(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

/// Measures `params` at `requested`, unless the budget's hard limit is reached.
fn measure_in_budget(
    m: &mut Measurer,
    params: &WalkParams,
    requested: f64,
    sink: &mut dyn EventSink,
) -> Result<measurer::Measurement, CalibError> {
    measure_in_budget_walked_in(m, params, requested, None, sink)
}

/// [`measure_in_budget`] with a walk-in first (see [`Measurer::measure_walked_in`]).
fn measure_in_budget_walked_in(
    m: &mut Measurer,
    params: &WalkParams,
    requested: f64,
    walk_in: Option<WalkIn>,
    sink: &mut dyn EventSink,
) -> Result<measurer::Measurement, CalibError> {
    let spent = |m: &Measurer| m.plan.limit_s.filter(|&l| m.robot_seconds_used >= l);
    if let Some(limit) = spent(m) {
        return Err(CalibError::BudgetSpent {
            budget_s: limit,
            used_s: m.robot_seconds_used,
            phase: m.phase.to_string(),
        });
    }
    let first = m.measure_walked_in(params, requested, walk_in, sink)?;
    if first.failed() || first.value > 0.0 || first.lines_lost == 0 || spent(m).is_some() {
        return Ok(first);
    }
    // The robot lost its line and the measurement ran out of time: that says nothing about the
    // set's speed (a quick carpet run's race dropped its 0.30 m/s start set as if it had
    // fallen, and handed over a 0.22 m/s one). Measured once more; the set keeps the mark
    // of a walk that lost its line.
    sink.emit(
        m.robot_time_s(),
        &Event::Note {
            message:
                "the robot lost its line and the measurement ran out of time: measured once more"
                    .into(),
        },
    );
    let mut again = m.measure(params, requested, sink)?;
    again.lines_lost += first.lines_lost;
    again.lines_left_walking += first.lines_left_walking;
    Ok(again)
}

/// Where a calibration run stands, for the estimate of the robot time it still needs (see
/// [`CalibrationOptions::robot_time_left_s`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunStanding {
    /// Every measurement so far: its requested speed, the robot time it cost, s, and the mark
    /// intervals it used (0 if not known: taken as a search measurement's).
    pub measured: Vec<(f64, f64, usize)>,
    /// The stage under way and the measurements made in it.
    pub stage: Option<(StageKind, u32)>,
    /// Stage-2 sets finished.
    pub sets_done: usize,
    /// The top speed so far (the best measured), if any.
    pub v_max: Option<f64>,
}

/// Everything that shapes a calibration run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationOptions {
    /// Walk mode.
    pub mode: WalkMode,
    /// Number of parameter sets (speed intervals), 1 to 6.
    pub sets: usize,
    /// Seed of the optimizers.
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
    /// How each stage's confirmation races its candidates (logs made before there was a
    /// race: the default).
    #[serde(default)]
    pub confirm: confirm::ConfirmConfig,
    /// A proposal that beats the best is measured a second time and scored by the mean.
    pub recheck_new_best: bool,
    /// The optimizer of stages 1 and 2 (logs made before there was a choice: the annealing).
    #[serde(default)]
    pub optimizer: OptimizerKind,
    /// What stage 2 minimizes (logs made before there was a choice: the paper's).
    #[serde(default)]
    pub response_energy: ResponseEnergy,
    /// Start from another robot's calibration instead of a sweep ([`pool`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pooled: Option<pool::Pooled>,
}

/// What stage 2 minimizes for an interval [v_l, v_u], from the speeds s1 and s2 measured at
/// requested v_l and v_u.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ResponseEnergy {
    /// The paper's f_min = |(s1 - v_l)^2 - (s2 - v_u)^2|: equal errors at both ends. It is 0
    /// for a set 2 cm/s fast at v_l and 2 cm/s slow at v_u, and it does not look at the set
    /// next to it, so neighboring sets can meet with a jump.
    #[default]
    Paper,
    /// (s1 - v_l)^2 + (s2 - v_u)^2 for the top interval and, for a lower one,
    /// (s1 - v_l)^2 + [`MEET_WEIGHT`] (s2 - t_u)^2, t_u the speed the set above was confirmed
    /// at at v_u: each set tracks its requests and ends where the set above it starts, so the
    /// sets meet without a jump.
    Meet,
}

impl ResponseEnergy {
    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::Meet => "meet",
        }
    }
    /// The energy of speeds `s1` at `v_l` and `s2` at `v_u`; `t_u` the speed of the set
    /// above at `v_u`, which this one meets there (`None` for the top interval; see
    /// [`ResponseEnergy::Meet`]).
    pub fn energy(self, s1: f64, s2: f64, v_l: f64, v_u: f64, t_u: Option<f64>) -> f64 {
        match self {
            Self::Paper => f_min(s1, s2, v_l, v_u),
            Self::Meet => match t_u {
                Some(t) => (s1 - v_l).powi(2) + MEET_WEIGHT * (s2 - t).powi(2),
                None => (s1 - v_l).powi(2) + (s2 - v_u).powi(2),
            },
        }
    }
}

/// How much more the meet energy weighs a lower set's miss of the set above at their
/// boundary than its miss of its own lower request: a jump is a step in the response a
/// controller crosses, an error at the low end a smooth offset the odometry model takes in.
/// With equal weights a full carpet run's lower set ended 1.7 cm/s above the set above at
/// their boundary (0.217 against 0.200 m/s) to track its lower request within 0.1 cm/s, where
/// a set it had measured met it within 0.3 cm/s and walked 1.6 cm/s slow at the low end; the
/// response broke its jump promise. With 4, an error of 1 cm/s at the boundary counts as
/// 2 cm/s at the low end.
pub const MEET_WEIGHT: f64 = 4.0;

/// The most a set's speed may scatter from one measurement to the next (sample sd over its
/// race) at a request where a neighboring set meets it, as a share of the response's jump
/// limit. Two measurements of a set this steady differ by more than the limit about 3 % of
/// the time; a race measurement of a steady set scatters by about 1.2 % (0.0025 m/s at
/// 0.21 m/s), so one with four measurements reads above this in under 1 % of races.
pub const MEET_SD_MAX_FRAC: f64 = 1.0 / 3.0;

impl std::str::FromStr for ResponseEnergy {
    type Err = crate::BadOption;
    fn from_str(s: &str) -> Result<Self, crate::BadOption> {
        match s {
            "paper" => Ok(Self::Paper),
            "meet" => Ok(Self::Meet),
            _ => Err(crate::BadOption(format!(
                "--response-energy {s} is not one of meet, paper"
            ))),
        }
    }
}

/// The robot minutes a calibration of `mode` with 2 sets (the default) takes on the simulated
/// robot, the protocol's defaults otherwise, from hard to carpet: (fewest, most) over the runs
/// measured (`walkcal calibrate --surface hard|carpet --mode M --seed N [--quick] --json`,
/// `robot_seconds`), falls and battery swaps included. A robot that falls more, an operator
/// slow to pick it up, or more sets take longer. Forward (session 26,
/// `bench/reports/s26-default-paths-judged.json`): quick 20.5-27.6 on hard (seeds 1-10, median
/// 24.5) and 25.7-35.1 on carpet (median 30.5), full 44.8-54.1 and 56.1-61.1 (seeds 1-5).
/// Lateral and rotational (sessions 28-29, calibration as at 5754528): lateral quick
/// 33.5-42.7 on hard (three seeds; seed 1 42.7), 32.8 / 35.8 on carpet (seeds 1, 2), full 54.2 / 57.2 (hard,
/// carpet, seed 1); rotational quick 12.1 / 12.8 / 11.8 on hard (seeds 1-3), 13.6 / 12.7 on
/// carpet (seeds 1, 2), full 26.1 / 22.9 (hard, carpet, seed 1).
pub fn typical_robot_minutes(mode: WalkMode, quick: bool) -> (u32, u32) {
    match (mode, quick) {
        (WalkMode::Forward, true) => (20, 35),
        (WalkMode::Forward, false) => (45, 61),
        (WalkMode::Lateral, true) => (33, 43),
        (WalkMode::Lateral, false) => (54, 57),
        (WalkMode::Rotational, true) => (12, 14),
        (WalkMode::Rotational, false) => (23, 26),
    }
}

/// [`typical_robot_minutes`] as the operator reads it: "20-35" (or "26" where one run was
/// measured).
pub fn typical_minutes_text(mode: WalkMode, quick: bool) -> String {
    match typical_robot_minutes(mode, quick) {
        (lo, hi) if lo == hi => lo.to_string(),
        (lo, hi) => format!("{lo}-{hi}"),
    }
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
            measure: MeasureConfig {
                filter: crate::measure::FilterConfig {
                    group: SEARCH_GROUP,
                    ..Default::default()
                },
                ..MeasureConfig::default()
            },
            sweep_points: 5,
            response_points: 8,
            low_frac: 0.25,
            min_walking_speed: 0.02,
            confirm: confirm::ConfirmConfig::default(),
            recheck_new_best: true,
            optimizer: OptimizerKind::Anneal,
            response_energy: ResponseEnergy::Meet,
            pooled: None,
        }
    }

    /// The short protocol: a 2-point sweep, fast cooling, a short table, confirmed like the
    /// full one (its robot time: [`typical_robot_minutes`]).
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

    /// The protocol these options follow: `paper` or `quick` (their schedules, sweep and
    /// response table, whatever the mode, sets, seed, budget and optimizer), else `custom`.
    pub fn protocol_name(&self) -> &'static str {
        let same = |p: &Self| {
            p.anneal_max == self.anneal_max
                && p.anneal_min == self.anneal_min
                && p.sweep_points == self.sweep_points
                && p.response_points == self.response_points
        };
        if same(&Self::paper(self.mode, self.sets, self.seed)) {
            "paper"
        } else if same(&Self::quick(self.mode, self.sets, self.seed)) {
            "quick"
        } else {
            "custom"
        }
    }

    /// The measurements stage 1's optimizer plans: its share of the annealing schedule with a
    /// fifth more for rechecks and pick-ups.
    fn stage1_optimizer_measurements(&self) -> f64 {
        self.stage1_proposals() as f64 * 1.2
    }

    /// The proposals stage 1's optimizer makes: its share of the annealing schedule, a
    /// pooled robot's share of that.
    fn stage1_proposals(&self) -> u32 {
        let n = self.optimizer.proposals(&self.anneal_max);
        match &self.pooled {
            Some(p) => ((f64::from(n) * p.proposals_frac).ceil() as u32).clamp(4, n.max(4)),
            None => n,
        }
    }

    /// Mark intervals a stage-1 race measurement (and the top set's check) takes: the
    /// confirmation's own group, else the search's.
    pub fn race_group(&self) -> usize {
        self.confirm.group.unwrap_or(self.measure.filter.group)
    }

    /// How many search measurements one race measurement counts for in the plan (see
    /// [`measurer::group_time_ratio`]).
    fn race_units(&self) -> f64 {
        measurer::group_time_ratio(self.race_group(), self.measure.filter.group)
    }

    /// The measurements stage 1's confirmation race plans, the optimizer's runners-up
    /// included, in measurements of the search's length.
    fn stage1_race_measurements(&self) -> f64 {
        race_measurements(&self.confirm, self.optimizer.runners_up_raced()) * self.race_units()
    }

    /// The measurements of stage 1's claim check (about [`CHECK_WALK_S`] of the race's
    /// long measurements), in measurements of the search's length.
    fn claim_check_measurements(&self) -> f64 {
        CHECK_PLANNED_MEASUREMENTS * self.race_units()
    }

    /// The measurements one stage-2 optimizer plans (two a proposal, one at each end).
    fn stage2_optimizer_measurements(&self) -> f64 {
        2.0 * self.optimizer.proposals(&self.anneal_min) as f64 * 1.2
    }

    /// The measurements a set of stage 2 makes whatever its optimizer does: its start, and
    /// its race.
    fn stage2_fixed_measurements(&self) -> f64 {
        2.0 + 2.0 * race_measurements(&confirm::ConfirmConfig::response(), 0)
    }

    /// The measurements of the validation at the end: the response points and both sets at
    /// each boundary.
    fn validation_measurements(&self) -> f64 {
        let top_check = CHECK_PLANNED_MEASUREMENTS * self.race_units();
        self.response_points as f64
            + 2.0 * (self.sets.saturating_sub(1) * BOUNDARY_REPEATS) as f64
            + top_check
    }

    /// Robot time a run of these options still needs, s, from where it stands: the
    /// measurements left in the stage under way and in every later stage of the plan (the
    /// sweep; each stage's optimizer proposals, its own share of the annealing schedule, see
    /// [`OptimizerKind::proposals`], with a fifth more for rechecks and pick-ups; the
    /// confirmation races, about three candidates, stage 2 taking two measurements a sample;
    /// the validation), each timed by its requested speed (`a + b / v` fitted to the
    /// measurements so far, as the budget's plan does, without its margin): the sweep and stage 1 at the top request, each stage-2 set at its interval's
    /// ends (the edges from the top speed so far), the validation over the table. Within the
    /// budget when there is one; `None` before the first measurement.
    pub fn robot_time_left_s(&self, at: &RunStanding) -> Option<f64> {
        let &(v_top, _, _) = at.measured.first()?;
        let used: f64 = at.measured.iter().map(|m| m.1).sum();
        // Every measurement in search measurements: a race's longer ones count for more (the
        // plan counts them so), and their time is fitted as a search measurement's.
        let search_group = self.measure.filter.group;
        let units = |intervals: usize| {
            measurer::group_time_ratio(intervals.max(search_group), search_group)
        };
        let searched: Vec<(f64, f64)> = at
            .measured
            .iter()
            .map(|&(v, s, n)| (v, s / units(n)))
            .collect();
        let t = MeasureTime::shaped(&searched, v_top);
        let v_max = at.v_max.unwrap_or(v_top).max(self.min_walking_speed * 2.0);
        let edges = set_edges(self, v_max);
        // A stage under way has one measurement left at least.
        let (stage, made) = at.stage.unwrap_or((StageKind::Sweep, 0));
        let made: f64 = at.measured[at.measured.len().saturating_sub(made as usize)..]
            .iter()
            .map(|&(_, _, n)| units(n))
            .sum();
        let rest = |planned: f64| (planned - made).max(1.0);
        // A pooled robot's sweep is one measurement: the pooled set.
        let sweep = if self.pooled.is_some() {
            1.0
        } else {
            1.0 + (N_PARAMS * self.sweep_points) as f64 * 1.2
        };
        let stage1 = self.stage1_optimizer_measurements()
            + self.stage1_race_measurements()
            + self.claim_check_measurements();
        let per_set = self.stage2_optimizer_measurements() + self.stage2_fixed_measurements();
        // The first `n` sets' time, and set `k`'s alone, as the budget's plan times them.
        let sets_s = |edges: &[f64], n: usize| {
            stage2_fixed_s(self, edges, n, &t) + stage2_optimizer_s(self, edges, n, &t)
        };
        let set_s = |k: usize| sets_s(&edges[k..], 1);
        // Stage 2 goes from the top set down: set `sets - 1 - done` is the one under way.
        let sets_left_s = |from: usize| sets_s(&edges, from);
        let validation = validation_s(self, &edges, &t);
        let later_than_stage1 = sets_left_s(self.sets) + validation;
        let mut left = match stage {
            StageKind::Sweep => (rest(sweep) + stage1) * t.at(v_top) + later_than_stage1,
            StageKind::Maximize => rest(stage1) * t.at(v_top) + later_than_stage1,
            StageKind::Response => {
                let k = self.sets.saturating_sub(1 + at.sets_done);
                let here = rest(per_set) / per_set * set_s(k);
                here + sets_left_s(k) + validation
            }
            StageKind::Validate => {
                let n = self.validation_measurements();
                rest(n) / n * validation
            }
            StageKind::Odometry | StageKind::Localize => return None,
        };
        if let Some(b) = self.budget_s {
            // The budget is a hard limit: the run ends by it.
            left = left.min((b - used).max(0.0));
        }
        Some(left)
    }

    /// Checks the options; the error names the option at fault.
    pub fn validate(&self) -> Result<(), CalibError> {
        let bad = |s: String| Err(CalibError::BadOption(crate::BadOption(s)));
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
        self.confirm.validate().map_err(CalibError::BadOption)?;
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
    /// Its mean speeds at the interval's lower and upper end in its confirmation race.
    #[serde(default)]
    pub confirmed_speeds: (f64, f64),
}

/// Both neighboring sets measured at the speed where they meet.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Boundary {
    /// The requested speed at the boundary.
    pub requested: f64,
    /// Mean obtained speed of the lower interval's set there.
    pub below: f64,
    /// Mean obtained speed of the upper interval's set there.
    pub above: f64,
    /// |below - above|.
    pub jump: f64,
}

/// The response table and its figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResponseReport {
    /// Requested speeds.
    pub requested: Vec<f64>,
    /// Obtained speeds.
    pub obtained: Vec<f64>,
    /// Which set (index into the result's sets) served each row.
    #[serde(default)]
    pub set: Vec<usize>,
    /// RMS of obtained - requested, in the mode's unit (m/s or rad/s).
    pub rms_error: f64,
    /// Largest jump in obtained speed at a set boundary (both sets measured there).
    pub max_jump: f64,
    /// Each boundary between two sets.
    #[serde(default)]
    pub boundaries: Vec<Boundary>,
    /// The largest jump promised ([`JUMP_LIMIT_FRAC`] of the top request).
    #[serde(default)]
    pub jump_limit: f64,
    /// Every jump is within the promise.
    #[serde(default)]
    pub promise_met: bool,
    /// Where and by how much the promise was not met.
    #[serde(default)]
    pub promise_broken: Vec<String>,
}

/// What `walkcal calibrate --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    /// Walk mode.
    pub mode: WalkMode,
    /// Speed of the default set at the top request: the mean of its measurements in stage 1's
    /// confirmation race (the sweep's one measurement if it fell there).
    pub initial_speed: f64,
    /// Speed of the stage-1 set handed over: the mean of its measurements in the
    /// confirmation race.
    pub best_speed: f64,
    /// Half-width of the 95 % confidence interval of `best_speed`.
    #[serde(default)]
    pub best_speed_ci95: f64,
    /// The battery charge (0..1) the robot last reported when `best_speed` was measured (None
    /// if it reports none). A set can walk another speed on another battery.
    #[serde(default)]
    pub best_speed_battery_frac: Option<f64>,
    /// The motor temperature the robot last reported then, C (None if it reports none): a set
    /// can walk a few per cent faster or slower with warm motors than on a robot just switched
    /// on, and a robot plays warm.
    #[serde(default)]
    pub best_speed_motor_temperature_c: Option<f64>,
    /// The profile's top speed: what the top interval's set walks at the top request
    /// (`best_speed` when it is stage 1's set; stage 2 may hand that interval another, which
    /// long measurements at the top request then time, see [`CHECK_WALK_S`]). 0 in results
    /// written before it was kept: read as `best_speed`.
    #[serde(default)]
    pub v_max: f64,
    /// The battery charge (0..1) the robot last reported when `v_max` was measured (the top
    /// check's, or `best_speed`'s when stage 1's set keeps the top): a top speed holds for a
    /// robot in that state (see `best_speed_motor_temperature_c`).
    #[serde(default)]
    pub v_max_battery_frac: Option<f64>,
    /// The motor temperature the robot last reported when `v_max` was measured, C.
    #[serde(default)]
    pub v_max_motor_temperature_c: Option<f64>,
    /// Stage 1's set seen walking two ways at the top request in the run (see [`two_ways`]):
    /// `best_speed` is the way its confirmation saw, and a match may see the other.
    #[serde(default)]
    pub best_speed_two_ways: Option<TwoWays>,
    /// Which candidate of the race it was ("optimiser", "best measured", "start", "default").
    #[serde(default)]
    pub best_label: String,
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
    /// Falls in each stage: sweep, maximize, confirm (every confirmation race), response,
    /// validate.
    #[serde(default)]
    pub falls_per_stage: BTreeMap<String, u32>,
    /// Times the robot's fall guard stopped a walk: it tipped and caught itself on its feet
    /// (no pick-up; the set counts as failed, like one that fell).
    #[serde(default)]
    pub stumbles: u32,
    /// Stumbles in each stage.
    #[serde(default)]
    pub stumbles_per_stage: BTreeMap<String, u32>,
    /// Wall time used, s.
    pub wall_seconds: f64,
    /// The sets, lowest interval first.
    pub sets: Vec<ResultSet>,
    /// The response after calibration.
    pub response: ResponseReport,
    /// Stage-1 and stage-2 runs stopped by the budget.
    pub budget_exhausted: bool,
}

/// Progress callback: stage, iteration, the optimizer's search scale, best speed, robot time
/// used and left.
pub trait Progress {
    /// Called after each measurement.
    fn update(
        &mut self,
        stage: StageKind,
        iteration: u32,
        scale: f64,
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

/// Runs a whole calibration of one mode on `robot` (wrap it in
/// [`crate::control::Controlled`] for an operator's pause, pace, abort and e-stop).
pub fn run(
    robot: &mut dyn Robot,
    spacing: f64,
    opts: &CalibrationOptions,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<CalibrationResult, CalibError> {
    opts.validate()?;
    let wall = std::time::Instant::now();
    let mode = opts.mode;
    let top = mode.max_speed(&EngineConstants::default());
    let mut m = measurer_for(robot, spacing, opts);
    let left = |m: &Measurer| budget_left(opts.budget_s, m);
    m.plan.limit_s = opts.budget_s;

    m.phase = "sweep";
    let swept = match &opts.pooled {
        Some(p) => pooled_start(&mut m, opts, p, sink, progress)?,
        None => sweep(&mut m, opts, sink, progress)?,
    };
    let mut budget_hit = swept.budget_hit;
    if let Some(b) = opts.budget_s {
        if swept.budget_hit {
            return Err(CalibError::BudgetSpent {
                budget_s: b,
                used_s: m.robot_seconds_used,
                phase: "sweep".into(),
            });
        }
        // What follows stage 1's optimizer must fit: its race, each set's start and race,
        // the validation. The optimizers share the rest as the protocol plans them.
        let t = MeasureTime::fit(&m.times);
        let edges = set_edges(opts, swept.best_speed.max(opts.min_walking_speed * 2.0));
        let used = m.robot_seconds_used;
        let race1 = opts.stage1_race_measurements() * t.at(top);
        let needed = race1
            + opts.claim_check_measurements() * t.at(top)
            + stage2_fixed_s(opts, &edges, opts.sets, &t)
            + validation_s(opts, &edges, &t);
        if b - used < needed {
            return Err(CalibError::BudgetTooSmall {
                budget_s: b,
                left_s: (b - used).max(0.0),
                needed_s: needed,
                sets: opts.sets,
            });
        }
        let opt1 = opts.stage1_optimizer_measurements() * t.at(top);
        let opt2 = stage2_optimizer_s(opts, &edges, opts.sets, &t);
        let share = opt1 / (opt1 + opt2).max(1e-9);
        m.plan.optimizer_until_s = Some(used + (b - used - needed) * share);
        m.plan.race_until_s = Some(b - (needed - race1));
    }
    let s1 = stage1(&mut m, opts, &swept, sink, progress)?;
    budget_hit |= s1.reason == "budget";
    let best_params = s1.params;
    let best_speed = s1.speed;
    // The default set raced in the confirmation: its mean there is the like-for-like start
    // speed (the sweep measured it once, first thing, from a standing start); handed back, it
    // is the speed reported for it.
    let initial_speed = if best_params == WalkParams::default() {
        best_speed
    } else {
        s1.confirmed
            .clean(&WalkParams::default())
            .map_or(swept.initial_speed, |c| c.mean)
    };

    // Stage 2: n sets, the top interval first.
    let mut v_max = best_speed.max(opts.min_walking_speed * 2.0);
    // The robot's state when the top speed was measured: stage 1's claim check's, or the top
    // check's when another set takes the top.
    let mut v_max_state = s1.state;
    let v0 = opts.low_frac * v_max;
    let n = opts.sets;
    let edges = set_edges(opts, v_max);
    let mut sets: Vec<ResultSet> = vec![
        ResultSet {
            v_lo: 0.0,
            v_hi: 0.0,
            params: best_params,
            confirmed_speeds: (0.0, 0.0),
        };
        n
    ];
    if n > 1 {
        // The sets are matched at their boundaries on the robot as it plays: with a charged
        // battery (swapped before stage 1's claim check; again here if it has run down
        // since). Without the swap (full carpet calibration, seed 1), the set below was
        // raced on a battery run down to 30-50 % and met the set above within 0.07 cm/s
        // there, and with jumps of 1.1 cm/s on warm robots with a charged battery and 2.1 on
        // fresh ones (`walkcal sim walk --motor-temperature-c 48|30`): it walked faster the
        // weaker the motors. With it, the jump is 0.8 cm/s measured, 1.4 and 1.0 judged.
        m.charge_battery("the response stage", sink)?;
    }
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
        // Meet: the set above starts at v_u with the speed its race confirmed there.
        let t_u = (k + 1 < n).then(|| sets[k + 1].confirmed_speeds.0);
        if let Some(b) = opts.budget_s {
            // This set and the ones below it still need their start and race, and the
            // validation; this set's optimizer takes its share of what is over.
            let t = MeasureTime::fit(&m.times);
            let after_race = stage2_fixed_s(opts, &edges, k, &t) + validation_s(opts, &edges, &t);
            let needed = after_race + stage2_fixed_s(opts, &edges[k..], 1, &t);
            let spare = (b - m.robot_seconds_used - needed).max(0.0);
            let share = stage2_optimizer_s(opts, &edges[k..], 1, &t)
                / stage2_optimizer_s(opts, &edges, k + 1, &t).max(1e-9);
            m.plan.optimizer_until_s = Some(m.robot_seconds_used + spare * share);
            m.plan.race_until_s = Some(b - after_race);
        }
        let energy_of = opts.response_energy;
        let meet_sd = MEET_SD_MAX_FRAC * JUMP_LIMIT_FRAC * top;
        let mut flip = false;
        let mut pair = |m: &mut Measurer,
                        p: &WalkParams,
                        sink: &mut dyn EventSink|
         -> Result<confirm::Sample, CalibError> {
            // Alternate which end is measured first.
            flip = !flip;
            let (a, b) = if flip { (v_l, v_u) } else { (v_u, v_l) };
            let sa = measure_in_budget(m, p, a, sink)?;
            let sb = measure_in_budget(m, p, b, sink)?;
            let (s1, s2) = if flip {
                (sa.value, sb.value)
            } else {
                (sb.value, sa.value)
            };
            // The search takes a walk past the tilt margin as a failure; the race weighs it
            // (confirm::TILTED_OUT), so the energy of a set that walked is kept for it.
            let tilted = sa.too_tilted || sb.too_tilted;
            let fell = sa.failed()
                || sb.failed()
                || s1 <= opts.min_walking_speed
                || s2 <= opts.min_walking_speed;
            // A set that falls is far worse than any walking set.
            let energy = if fell {
                1.0
            } else {
                energy_of.energy(s1, s2, v_l, v_u, t_u)
            };
            Ok(confirm::Sample {
                score: -energy,
                speeds: (s1, s2),
                fell,
                tilted,
                lost_line: sa.lines_left_walking + sb.lines_left_walking > 0,
            })
        };
        m.phase = "response";
        let start_sample = pair(&mut m, &start, sink)?;
        let e0 = -start_sample.score;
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
        let until = earliest(m.plan.optimizer_until_s, opts.budget_s);
        let looped = optimize_loop(
            opt.as_mut(),
            &mut m,
            until,
            StageKind::Response,
            sink,
            progress,
            &mut |m: &mut Measurer, p: &WalkParams, sink: &mut dyn EventSink| {
                let s = pair(m, p, sink)?;
                // In the search a walk past the tilt margin fails like a fall.
                Ok(Evaluated {
                    energy: if s.tilted { 1.0 } else { -s.score },
                    fell: s.fell || s.tilted,
                })
            },
            &|_| best_speed,
            opts.recheck_new_best,
        )?;
        budget_hit |= looped.reason == "budget";
        let cands = confirm::candidates(
            opt.best().0,
            looped.best_measured.map(|(p, _)| p),
            &[],
            start,
            &[],
        );
        m.phase = "confirm";
        let conf = confirm::confirm(
            &mut m,
            cands,
            &confirm::ConfirmConfig::response(),
            confirm::Scale {
                sd_floor: 1e-5,
                indifference: RESPONSE_INDIFFERENCE,
                // The ends where a neighboring set meets this one.
                end_sd_max: [(k > 0).then_some(meet_sd), (k + 1 < n).then_some(meet_sd)],
            },
            &|m| budget_left(earliest(m.plan.race_until_s, opts.budget_s), m) != Some(0.0),
            sink,
            &mut pair,
        )?;
        let w = conf.winner();
        sink.emit(
            m.robot_time_s(),
            &Event::StageFinished {
                stage: StageKind::Response,
                best: w.params,
                energy: -w.mean,
                reason: looped.reason.into(),
            },
        );
        sets[k] = ResultSet {
            v_lo: if k == 0 { 0.0 } else { v_l },
            v_hi: v_u,
            params: w.params,
            confirmed_speeds: w.mean_speeds,
        };
        if k + 1 == n {
            // The top set's own reach at the top request is the profile's top speed; a top
            // set that does not walk through its check gives the interval back to stage 1's.
            match top_check(&mut m, opts, &w.params, best_params, v_max, sink)? {
                Some(reach) => {
                    if w.params != best_params {
                        v_max_state = m.last_status();
                    }
                    v_max = reach;
                }
                None => {
                    let (set, measured) = stage1_set_on_top(
                        &sets[k],
                        best_params,
                        &conf,
                        &start_sample,
                        (v_l, v_max),
                    );
                    sets[k] = set;
                    if !measured {
                        sink.emit(
                            m.robot_time_s(),
                            &Event::Note {
                                message: "top speed: stage 1's set did not walk in stage 2 either; its speeds at the interval's ends are taken as the requests".into(),
                            },
                        );
                    }
                }
            }
            sets[k].v_hi = v_max;
        }
        start = sets[k].params;
    }

    // The response table with the sets handed over, and the jumps at the set boundaries.
    sink.emit(
        m.robot_time_s(),
        &Event::StageStarted {
            stage: StageKind::Validate,
            mode,
            detail: format!("{} speeds", opts.response_points),
        },
    );
    m.phase = "validate";
    m.plan.optimizer_until_s = None;
    m.plan.race_until_s = None;
    let set_for = |v: f64| -> usize {
        sets.iter()
            .position(|s| v >= s.v_lo && v <= s.v_hi)
            .unwrap_or(n - 1)
    };
    let mut requested = Vec::new();
    let mut obtained = Vec::new();
    let mut served_by = Vec::new();
    for j in 0..opts.response_points {
        let v = v0 + (v_max - v0) * j as f64 / (opts.response_points - 1) as f64;
        let k = set_for(v);
        let o = measure_in_budget(&mut m, &sets[k].params, v, sink)?.value;
        requested.push(v);
        obtained.push(o);
        served_by.push(k);
        progress.update(
            StageKind::Validate,
            j as u32,
            0.0,
            best_speed,
            m.robot_seconds_used,
            left(&m),
        );
    }
    // Both sets at each boundary, each measured BOUNDARY_REPEATS times: one measurement's
    // noise (about 0.008 m/s) is as large as the jumps looked for.
    let mut boundaries = Vec::new();
    for k in 1..n {
        let v = edges[k];
        let mut mean_at = |p: &WalkParams| -> Result<f64, CalibError> {
            let mut sum = 0.0;
            for _ in 0..BOUNDARY_REPEATS {
                sum += measure_in_budget(&mut m, p, v, sink)?.value;
            }
            Ok(sum / BOUNDARY_REPEATS as f64)
        };
        let below = mean_at(&sets[k - 1].params)?;
        let above = mean_at(&sets[k].params)?;
        boundaries.push(Boundary {
            requested: v,
            below,
            above,
            jump: (below - above).abs(),
        });
    }
    let max_jump = boundaries.iter().map(|b| b.jump).fold(0.0, f64::max);
    let rms_error = rms_error(requested.iter().copied().zip(obtained.iter().copied()));
    let jump_limit = JUMP_LIMIT_FRAC * top;
    let promise_broken: Vec<String> = boundaries
        .iter()
        .filter(|b| b.jump > jump_limit)
        .map(|b| {
            format!(
                "at {:.3} {u} the sets meet with a jump of {:.3} {u} (below {:.3}, above {:.3}), more than the {:.3} {u} promised",
                b.requested,
                b.jump,
                b.below,
                b.above,
                jump_limit,
                u = mode.unit()
            )
        })
        .collect();
    for why in &promise_broken {
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!("response: {why}"),
            },
        );
    }
    sink.emit(
        m.robot_time_s(),
        &Event::StageFinished {
            stage: StageKind::Validate,
            best: best_params,
            energy: rms_error,
            reason: "done".into(),
        },
    );
    let two_ways = two_ways(&m.walked, &best_params, top);
    if let Some(w) = &two_ways {
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!(
                    "stage 1's set walked two ways at the top request: {}; it is handed over at its confirmed {best_speed:.3} {u}, and a match may see the slower way",
                    w.describe(mode.unit()),
                    u = mode.unit()
                ),
            },
        );
    }
    m.stop()?;
    Ok(CalibrationResult {
        mode,
        initial_speed,
        best_speed,
        best_speed_two_ways: two_ways,
        best_speed_ci95: s1.ci95,
        best_speed_battery_frac: s1.state.0,
        best_speed_motor_temperature_c: s1.state.1,
        v_max,
        v_max_battery_frac: v_max_state.0,
        v_max_motor_temperature_c: v_max_state.1,
        best_label: s1.confirmed.winner().label.clone(),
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
        falls_per_stage: m.falls_per_stage.clone(),
        stumbles: m.stumbles,
        stumbles_per_stage: m.stumbles_per_stage.clone(),
        wall_seconds: wall.elapsed().as_secs_f64(),
        sets,
        response: ResponseReport {
            requested,
            obtained,
            set: served_by,
            rms_error,
            max_jump,
            boundaries,
            jump_limit,
            promise_met: promise_broken.is_empty(),
            promise_broken,
        },
        budget_exhausted: budget_hit,
    })
}

/// A difference of stage-2 energies too small to matter in a confirmation race: about the
/// energy of errors of 0.005 m/s at both ends of an interval next to errors of 0.01.
pub(crate) const RESPONSE_INDIFFERENCE: f64 = 1e-4;

/// Measurements of each set at a set boundary in the response table: after the response
/// points, for each boundary from the lowest, this many of the set below, then of the set
/// above.
pub const BOUNDARY_REPEATS: usize = 3;
/// The largest jump in obtained speed at a set boundary a calibration promises, as a share of
/// the mode's top request (forward: 0.015 m/s).
pub const JUMP_LIMIT_FRAC: f64 = 0.05;

/// How far below the median of a set's measurements at the top request one must walk, as a
/// share of that median, to be a second way of walking (see [`two_ways`]). A steady set's
/// measurements scatter by about 1 % (see [`TOP_CHECK_REPEATS`]), and over 30 fresh-robot
/// measurements of each of 29 handed-over sets at most one read more than 8 % below its
/// median (session 26); the set that walks two ways walks its slow way 21 % below its fast
/// one on average (0.258 against 0.327 m/s, `bench/reports/s31-two-mode-set-passes.json`).
pub const TWO_WAY_FRAC: f64 = 0.15;

/// A set seen walking two ways at the top request (see [`two_ways`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TwoWays {
    /// Its measurements at the top request (or above it) over the whole run that walked
    /// cleanly: no fall, stumble or line left while walking.
    pub measurements: usize,
    /// Of those, the ones more than [`TWO_WAY_FRAC`] below their median.
    pub slow: usize,
    /// The slow ones' mean speed (m/s, or rad/s).
    pub slow_mean: f64,
    /// The others' mean speed.
    pub fast_mean: f64,
}

impl TwoWays {
    /// What was seen, in the run's words ("1 of its 13 measurements there at 0.252 m/s on
    /// average, the others at 0.330"), speeds in `unit`.
    pub fn describe(&self, unit: &str) -> String {
        format!(
            "{} of its {} measurements there at {:.3} {unit} on average, the others at {:.3}",
            self.slow, self.measurements, self.slow_mean, self.fast_mean
        )
    }
}

/// Whether `set` walked two ways at the top request `top` in the measurements `walked` (each
/// clean measurement's set, request and speed): some of its measurements there more than
/// [`TWO_WAY_FRAC`] below their median (the upper middle one for an even count). A set can take one of two ways of walking after each
/// turnaround and hold it to the end of the line: a CMA-ES carpet run's stage-1 set walks
/// 13 of 21 passes at 0.320-0.330 m/s and 8 at 0.255-0.263 on fresh robots, and the
/// calibrating robot walked its fast way in 12 of its 13 measurements at the top, so its
/// confirmation saw one way and the run claimed 0.330 m/s for a set whose 30-s walks from
/// standing average 0.295 (`bench/reports/s31-two-mode-set-passes.json`). A set seen walking
/// two ways by the time of its claim check ([`claim_check`]) or its top check
/// ([`top_check`]) is not handed over; one whose slow way shows only later, after stage 2
/// has built on it (as that run's did, in stage 2), is handed over as confirmed, and the run
/// says what it saw.
pub fn two_ways(walked: &[(WalkParams, f64, f64)], set: &WalkParams, top: f64) -> Option<TwoWays> {
    let speeds: Vec<f64> = walked
        .iter()
        .filter(|(p, requested, _)| p == set && *requested >= top - 1e-9)
        .map(|&(_, _, v)| v)
        .collect();
    if speeds.len() < 3 {
        return None;
    }
    // The upper of the middle two for an even count (not their mean, `measure::median`): a
    // set that walks its slow way in half its measurements is measured against its fast way.
    let mut sorted = speeds.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let (slow, fast): (Vec<f64>, Vec<f64>) = speeds
        .iter()
        .partition(|&&v| v < (1.0 - TWO_WAY_FRAC) * median);
    let mean = |v: &[f64]| crate::odometry::mean_stdev(v).0;
    (!slow.is_empty()).then(|| TwoWays {
        measurements: speeds.len(),
        slow: slow.len(),
        slow_mean: mean(&slow),
        fast_mean: mean(&fast),
    })
}

/// What stage 1 hands over: the winner of its confirmation race.
#[derive(Debug, Clone, PartialEq)]
pub struct Stage1 {
    /// The set handed over.
    pub params: WalkParams,
    /// Its confirmed speed: the mean of its confirmation measurements.
    pub speed: f64,
    /// Half-width of the 95 % confidence interval of `speed`.
    pub ci95: f64,
    /// The battery charge (0..1) and motor temperature (C) the robot last reported when
    /// `speed` was measured ([`Measurer::last_status`]).
    pub state: (Option<f64>, Option<f64>),
    /// The race.
    pub confirmed: confirm::Confirmed,
    /// The optimizer's own choice and its own energy for it (-speed).
    pub optimizer_best: (WalkParams, f64),
    /// Why the optimizer stopped ("temperature", "done" or "budget").
    pub reason: &'static str,
}

/// Stage 1 and its confirmation: [`maximize`], then the optimizer's choice, the best-measured
/// set, the sweep's best (where stage 1 started) and the engine's default set raced on the
/// robot ([`confirm::confirm`]); emits [`Event::StageFinished`] and [`Event::BestConfirmed`]
/// for the winner.
pub fn stage1(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    swept: &SweepResult,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<Stage1, CalibError> {
    let top = opts.mode.max_speed(&EngineConstants::default());
    m.phase = "maximise";
    let max = maximize(m, opts, swept, sink, progress)?;
    m.phase = "confirm";
    let cands = confirm::candidates(
        max.optimizer_best.0,
        max.best_measured.map(|(p, _)| p),
        &max.optimizer_runners_up,
        swept.best,
        &[("default", WalkParams::default())],
    );
    let min_walking = opts.min_walking_speed;
    // The race measures with its own group of mark intervals.
    let race_group = opts.race_group();
    let scale = confirm::Scale {
        sd_floor: confirm::speed_sd_floor_frac(race_group)
            * swept.best_speed.max(swept.initial_speed),
        indifference: confirm::SPEED_INDIFFERENCE_FRAC * swept.best_speed.max(swept.initial_speed),
        end_sd_max: [None; 2],
    };
    let race = |m: &mut Measurer,
                cands: Vec<confirm::Candidate>,
                sink: &mut dyn EventSink|
     -> Result<confirm::Confirmed, CalibError> {
        m.with_group(race_group, |m| {
            confirm::confirm(
                m,
                cands,
                &opts.confirm,
                scale,
                &|m| budget_left(earliest(m.plan.race_until_s, opts.budget_s), m) != Some(0.0),
                sink,
                &mut |m: &mut Measurer, p: &WalkParams, sink: &mut dyn EventSink| {
                    let r = measure_in_budget(m, p, top, sink)?;
                    Ok(confirm::Sample {
                        score: r.value,
                        speeds: (r.value, r.value),
                        fell: r.failed() || r.value <= min_walking,
                        tilted: r.too_tilted,
                        lost_line: r.lines_left_walking > 0,
                    })
                },
            )
        })
    };
    let raced: Vec<WalkParams> = cands.iter().map(|c| c.params).collect();
    let mut confirmed = race(m, cands, sink)?;
    // Every faster candidate failed and the default set is left: before handing it back, the
    // next sets stage 1 measured safely race it (a fast set that stumbled once must not leave
    // a team with the default walk when stage 1 found others).
    let w0 = confirmed.winner().clone();
    let runners_up = runners_up(&confirmed, &raced, &max.safe_measured);
    if !runners_up.is_empty() {
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!(
                    "confirmation: no faster candidate walked safely; the next {} sets stage 1 measured safely race the {} set",
                    runners_up.len(),
                    w0.label
                ),
            },
        );
        let mut cands = vec![confirm::Candidate {
            label: w0.label.clone(),
            params: w0.params,
        }];
        cands.extend(runners_up);
        confirmed = race(m, cands, sink)?;
    }
    // The claim is measured on the robot as it plays, with a charged battery, as the
    // response stage is (see `run`): a set's speed moves with the motors' supply. Measured on
    // a battery at 64 %, a full CMA-ES carpet run's claim read 4.2 % above what its set walks
    // on fresh robots; after the swap that set stumbled in its check and the next, claimed
    // 0.303 m/s, walks 0.298 (+1.8 %). Over ten default full runs the claims moved from
    // -1.4..+1.1 % to -0.6..+0.6 % of the truth, and the largest jump on fresh robots from
    // 1.45 to 0.84 cm/s.
    m.charge_battery("the claim check", sink)?;
    let checked = claim_check(m, opts, &mut confirmed, top, sink)?;
    let w = confirmed.winner().clone();
    // Every candidate fell, stumbled or tilted out: the one that failed least often is handed
    // back, with the mean of its measurements that did not fall (0 if none). (A quick
    // random-search run on carpet said "every candidate fell" there when the start set had
    // tilted out without a fall.)
    let (speed, ci95) = if let Some((mean, ci95, _)) = checked {
        (mean, ci95)
    } else if confirmed.all_fell {
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!(
                    "confirmation: every candidate fell, stumbled or tilted the robot past the margin; the {} set, which failed least often ({} of {} measurements), is handed back",
                    w.label,
                    w.falls + w.tilted,
                    w.n
                ),
            },
        );
        if w.mean.is_finite() {
            (w.mean, w.ci95)
        } else {
            (0.0, 0.0)
        }
    } else {
        (w.mean, w.ci95)
    };
    sink.emit(
        m.robot_time_s(),
        &Event::StageFinished {
            stage: StageKind::Maximize,
            best: w.params,
            energy: -speed,
            reason: max.reason.into(),
        },
    );
    let (battery_frac, motor_temperature_c) = m.last_status();
    sink.emit(
        m.robot_time_s(),
        &Event::BestConfirmed {
            params: w.params,
            speed,
            measurements: checked.map_or(w.n, |c| c.2),
            ci95,
            battery_frac,
            motor_temperature_c,
        },
    );
    Ok(Stage1 {
        params: w.params,
        speed,
        ci95,
        state: (battery_frac, motor_temperature_c),
        confirmed,
        optimizer_best: max.optimizer_best,
        reason: max.reason,
    })
}

/// Measurements of the race's winner after the race, at the top request over the race's
/// group of marks, before its speed is reported, at least (see [`claim_check`]).
pub const CLAIM_CHECK_REPEATS: usize = 2;

/// The standard error of the claim check's mean, as a fraction of it, above which the check
/// measures on (to [`CHECK_MAX_MEASUREMENTS`]): the reported speed is then the mean of more
/// measurements, with its interval. A quick carpet run (seed 7) claimed 0.311 m/s from
/// 0.317, 0.310 and 0.305 (a standard error of 1.1 %) for a set that walks 0.297-0.302 on
/// fresh robots and 0.295-0.309 warm (`walkcal sim walk --motor-temperature-c 30|48`, seeds
/// 101-103): 3.8 % above its fresh truth. The same limit as the top check's
/// ([`TOP_CHECK_SE_FRAC`]); unlike there, a set still above it keeps its claim, which says its
/// interval.
pub const CLAIM_CHECK_SE_FRAC: f64 = TOP_CHECK_SE_FRAC;

/// The speed stage 1 reports for the set it hands over, measured afresh. The race's means
/// chose the winner, so the winner's mean is biased upwards (the winner's curse: of sets that
/// walk alike, the one whose measurements happened to read high wins): over 30 default
/// calibrations judged by ground truth (5e8669d), the race's mean of the handed-over set read
/// 0.2-0.7 % high on average and 3.7 % high on a quick carpet run (0.3117 m/s over three
/// measurements, two of them 0.315, for a set that walks 0.300 on a fresh robot and 0.306 on
/// one whose motors have lost a few per cent of their strength, as the calibrating robot's
/// had; checked, that run reports 0.306). So the winner is measured
/// [`CLAIM_CHECK_REPEATS`] more times at least, and on for [`CHECK_WALK_S`] without a stop
/// and while its standard error is above [`CLAIM_CHECK_SE_FRAC`] (see [`sustained_check`]),
/// and the reported speed is their mean, with the race's noise per
/// measurement for its interval (and how many there were). A check that fails (the robot
/// fell, stumbled or did not walk) counts as a fall of the set in the race, and the race's
/// next choice is checked in turn, as for a set seen walking two ways at the top request in
/// the run so far ([`two_ways`]); a check that tilts past the margin counts as a tilt. `None` (the race's own mean
/// stands) when every candidate failed or the budget has no time for the check.
fn claim_check(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    confirmed: &mut confirm::Confirmed,
    top: f64,
    sink: &mut dyn EventSink,
) -> Result<Option<(f64, f64, usize)>, CalibError> {
    let u = opts.mode.unit();
    loop {
        if confirmed.all_fell {
            return Ok(None);
        }
        if budget_left(opts.budget_s, m) == Some(0.0) {
            sink.emit(
                m.robot_time_s(),
                &Event::Note {
                    message: "claim check: no robot time left in the budget; the race's mean is reported, unchecked".into(),
                },
            );
            return Ok(None);
        }
        let w = confirmed.winner().clone();
        let check = sustained_check(
            m,
            opts,
            &w.params,
            top,
            (CLAIM_CHECK_REPEATS, Some(CLAIM_CHECK_SE_FRAC)),
            sink,
        )?;
        let mean = check.mean();
        let SustainedCheck {
            speeds,
            failed,
            tilted,
            lost,
        } = check;
        let two = two_ways(&m.walked, &w.params, top);
        let c = &mut confirmed.candidates[confirmed.chosen];
        c.n += speeds.len() + usize::from(failed);
        c.tilted += tilted;
        c.lost_line += lost;
        let out = if failed || c.tilted >= confirm::TILTED_OUT {
            c.falls += usize::from(failed);
            c.dropped = Some(
                if failed {
                    "fell in its check"
                } else {
                    "tilted in its check"
                }
                .into(),
            );
            Some(
                if failed {
                    "fell or stumbled"
                } else {
                    "tilted past the margin again"
                }
                .to_string(),
            )
        } else if let Some(t) = two {
            c.two_ways = true;
            c.dropped = Some("walked two ways".into());
            Some(format!(
                "walked two ways at the top request ({})",
                t.describe(u)
            ))
        } else if lost > 0 && c.lost_line >= confirm::LINES_LOST_OUT {
            // Its walk left its line again: the set's, not a turnaround's. Handed over only if
            // it is still clearly ahead of every clean set.
            let times = c.lost_line;
            (confirm::choose(&confirmed.candidates, [None; 2]).0 != confirmed.chosen)
                .then(|| format!("left its line again ({times} times in all)"))
        } else {
            None
        };
        if let Some(why) = out {
            sink.emit(
                m.robot_time_s(),
                &Event::Note {
                    message: format!(
                        "claim check: the {} set {why} when measured again after the race and is not handed over",
                        w.label
                    ),
                },
            );
            // Stage 1's sets meet no neighbor: only falls, tilts and lost lines count; the
            // race's next choice is checked in turn.
            (confirmed.chosen, confirmed.all_fell) =
                confirm::choose(&confirmed.candidates, [None; 2]);
            sink.emit(
                m.robot_time_s(),
                &Event::Confirmed {
                    candidates: confirmed.candidates.clone(),
                    chosen: confirmed.chosen,
                    all_fell: confirmed.all_fell,
                },
            );
            continue;
        }
        // The race's interval for its mean of k measurements, for the check's own count.
        let k = (w.n - w.falls).max(1) as f64;
        let ci95 = w.ci95 * (k / speeds.len() as f64).sqrt();
        let list: Vec<String> = speeds.iter().map(|v| format!("{v:.3}")).collect();
        let state = m.robot_state_in_parens();
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!(
                    "claim check: measured again at {top:.3} {u}, the {} set walked {} {u} (its race mean, which chose it: {:.3}); the reported speed is {mean:.3} +- {ci95:.3} {u}{state}",
                    w.label,
                    list.join(", "),
                    w.mean
                ),
            },
        );
        return Ok(Some((mean, ci95, speeds.len())));
    }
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
    let initial_speed = measure_in_budget(m, &default, top, sink)?.value;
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
        // The points, spread inside the range away from its very ends, tried outwards from
        // the default value: down first, then up. Past a point where the robot fell (or did
        // not walk) the rest of that side is not tried: it lies outside the usable span
        // anyway, and each fall is an operator walking over to pick the robot up.
        let d = default.get(i);
        let at = |k: usize| {
            let f = 0.1 + 0.8 * k as f64 / (opts.sweep_points - 1) as f64;
            spec.min_mm + f * spec.range_mm()
        };
        let points = (0..opts.sweep_points).map(|k| (k, at(k)));
        let mut down: Vec<(usize, f64)> = points.clone().filter(|(_, v)| *v < d).collect();
        down.reverse();
        let up: Vec<(usize, f64)> = points.filter(|(_, v)| *v >= d).collect();
        let mut side_ended = [false, false];
        let order: Vec<(usize, usize, f64)> = down
            .into_iter()
            .map(|(k, v)| (0, k, v))
            .chain(up.into_iter().map(|(k, v)| (1, k, v)))
            .collect();
        for (side, k, v) in order {
            if side_ended[side] {
                continue;
            }
            let p = default.with(i, v);
            // The ends of the range are where sets fall: such a set walks in slowly first.
            let walk_in = (k == 0 || k + 1 == opts.sweep_points).then_some(WalkIn {
                speed: SWEEP_WALK_IN_FRAC * top,
                seconds: SWEEP_WALK_IN_S,
            });
            let r = measure_in_budget_walked_in(m, &p, top, walk_in, sink)?;
            // An unsafe walk (a fall, a stumble, too much tilt) counts as no walk at all.
            let s = if r.unsafe_walk() { 0.0 } else { r.value };
            samples.push((p, s));
            if s > opts.min_walking_speed && !r.unsafe_walk() {
                usable.push(v);
            } else {
                side_ended[side] = true;
            }
            if s > best_sweep.1 {
                // Same guard as in the annealing: a new best is measured twice.
                let s = if opts.recheck_new_best {
                    let r = measure_in_budget(m, &p, top, sink)?;
                    let again = if r.unsafe_walk() { 0.0 } else { r.value };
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

/// A pooled robot's stage 0 ([`pool`]): instead of a sweep, the pooled set walked once at the
/// top request; the other robot's measurements, shifted by the difference seen on that set,
/// are what its stage-1 optimizer knows, and the other robot's box is its box.
fn pooled_start(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    p: &pool::Pooled,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<SweepResult, CalibError> {
    let top = opts.mode.max_speed(&EngineConstants::default());
    sink.emit(
        m.robot_time_s(),
        &Event::StageStarted {
            stage: StageKind::Sweep,
            mode: opts.mode,
            detail: format!("pooled from {}", p.robot),
        },
    );
    let r = measure_in_budget(m, &p.best, top, sink)?;
    let v = if r.unsafe_walk() { 0.0 } else { r.value };
    let walks = v > opts.min_walking_speed;
    // Both robots walked the set: the difference is this robot's offset. A set this robot
    // cannot walk tells no offset, and is the other robot's data as it is.
    let offset = if walks { v - p.best_speed } else { 0.0 };
    let mut samples: Vec<(WalkParams, f64)> = p
        .samples
        .iter()
        .map(|&(q, s)| {
            if s > opts.min_walking_speed {
                (q, (s + offset).max(0.0))
            } else {
                (q, s)
            }
        })
        .collect();
    samples.push((p.best, v));
    sink.emit(
        m.robot_time_s(),
        &Event::Note {
            message: format!(
                "pooled from {} ({}): its set walks {v:.3} here against {:.3} there; its {} measurements shifted by {offset:+.3} {}, its box kept",
                p.robot,
                p.from,
                p.best_speed,
                p.samples.len(),
                opts.mode.unit()
            ),
        },
    );
    progress.update(
        StageKind::Sweep,
        0,
        0.0,
        v,
        m.robot_seconds_used,
        budget_left(opts.budget_s, m),
    );
    sink.emit(
        m.robot_time_s(),
        &Event::StageFinished {
            stage: StageKind::Sweep,
            best: p.best,
            energy: -v,
            reason: "done".into(),
        },
    );
    Ok(SweepResult {
        initial_speed: (p.initial_speed + offset).max(0.0),
        best: p.best,
        best_speed: v,
        bounds: p.bounds,
        budget_hit: budget_left(opts.budget_s, m) == Some(0.0),
        samples,
    })
}

/// What [`maximize`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct Maximized {
    /// The optimizer's own choice and its energy (-speed; a model's estimate for the
    /// Bayesian optimizer).
    pub optimizer_best: (WalkParams, f64),
    /// The set of the highest measured speed that did not fall, and its energy (a re-measured
    /// set: the mean of both).
    pub best_measured: Option<(WalkParams, f64)>,
    /// Every set the stage measured that walked safely, fastest first, each once (its best
    /// energy).
    pub safe_measured: Vec<(WalkParams, f64)>,
    /// The optimizer's next choices after its own, best first (see
    /// [`optimizer::Optimizer::runners_up`]): they race too.
    pub optimizer_runners_up: Vec<WalkParams>,
    /// Why the stage stopped ("temperature", "done" or "budget").
    pub reason: &'static str,
}

/// Stage 1: maximizes speed from the sweep's best set inside its box with `opts.optimizer`.
/// Its result is not handed over as it is: [`stage1`] confirms it.
pub fn maximize(
    m: &mut Measurer,
    opts: &CalibrationOptions,
    swept: &SweepResult,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<Maximized, CalibError> {
    opts.validate()?;
    let top = opts.mode.max_speed(&EngineConstants::default());
    sink.emit(
        m.robot_time_s(),
        &Event::StageStarted {
            stage: StageKind::Maximize,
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
            proposals: opts.stage1_proposals(),
            prior: swept
                .samples
                .iter()
                .map(|&(p, s)| (p, -s, s <= opts.min_walking_speed))
                .collect(),
        },
    );
    let min_walking = opts.min_walking_speed;
    let until = earliest(m.plan.optimizer_until_s, opts.budget_s);
    let looped = optimize_loop(
        opt.as_mut(),
        m,
        until,
        StageKind::Maximize,
        sink,
        progress,
        &mut |m: &mut Measurer, p: &WalkParams, sink: &mut dyn EventSink| {
            let r = measure_in_budget(m, p, top, sink)?;
            // A set that did not walk safely is worth no more than one that fell, whatever
            // speed it made while it wobbled.
            Ok(Evaluated {
                energy: if r.unsafe_walk() { 0.0 } else { -r.value },
                fell: r.unsafe_walk() || r.value <= min_walking,
            })
        },
        &|e| -e,
        opts.recheck_new_best,
    )?;
    let mut safe_measured: Vec<(WalkParams, f64)> = Vec::new();
    for (p, e) in looped.safe {
        match safe_measured.iter_mut().find(|(q, _)| *q == p) {
            Some(entry) => entry.1 = entry.1.min(e),
            None => safe_measured.push((p, e)),
        }
    }
    safe_measured.sort_by(|a, b| a.1.total_cmp(&b.1));
    Ok(Maximized {
        optimizer_best: opt.best(),
        optimizer_runners_up: opt.runners_up(opts.optimizer.runners_up_raced()),
        best_measured: looped.best_measured,
        safe_measured,
        reason: looped.reason,
    })
}

/// The optimizer's next choices after its own that race in stage 1's confirmation.
pub(crate) const OPTIMIZER_RUNNERS_UP: usize = 3;

/// When no faster candidate of the stage-1 race walked safely: how many of the next sets the
/// stage measured safely (fastest first) race the set that was left.
pub(crate) const RUNNERS_UP_RACED: usize = 3;

/// The sets that race again when a stage-1 race left only the default set, or only the start
/// set because the stage's own candidates fell or tilted out (or every candidate failed): up
/// to [`RUNNERS_UP_RACED`] of the sets the stage measured safely (`safe`, fastest first, with
/// their energies), not raced yet and measured faster than the winner's mean. Empty when a
/// candidate of the stage's own won, or the start won on speed. (On carpet the fast sets
/// crowd an edge where some stumble: in 2 of 10 default calibrations the optimizer's choice
/// and the best-measured set stumbled in the race, and the start set, 91 % of the best-known
/// speed, was handed back while stage 1 had measured other sets at 0.32-0.33 m/s.)
pub(crate) fn runners_up(
    confirmed: &confirm::Confirmed,
    raced: &[WalkParams],
    safe: &[(WalkParams, f64)],
) -> Vec<confirm::Candidate> {
    let w = confirmed.winner();
    let own = |c: &confirm::CandidateStats| {
        c.is("optimiser") || c.is("best measured") || c.is("runner-up")
    };
    let own_won = own(w);
    let own_unsafe = confirmed
        .candidates
        .iter()
        .any(|c| own(c) && matches!(c.dropped.as_deref(), Some("fell" | "tilted")));
    if !(confirmed.all_fell || w.is("default") || (!own_won && own_unsafe)) {
        return Vec::new();
    }
    let beat = if w.mean.is_finite() {
        w.mean.max(0.0)
    } else {
        0.0
    };
    safe.iter()
        .filter(|(p, e)| !raced.contains(p) && *p != w.params && -e > beat)
        .take(RUNNERS_UP_RACED)
        .map(|(p, _)| confirm::Candidate {
            label: "runner-up".into(),
            params: *p,
        })
        .collect()
}

/// Robot time left of the budget, s (None: no budget; Some(0.0): spent).
fn budget_left(budget_s: Option<f64>, m: &Measurer) -> Option<f64> {
    budget_s.map(|b| (b - m.robot_seconds_used).max(0.0))
}

/// One proposal measured: its energy, and whether the robot fell (or did not walk).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Evaluated {
    /// The energy (lower is better).
    pub energy: f64,
    /// The robot fell, lost its line for good, or did not walk.
    pub fell: bool,
}

/// Measures one proposal.
type Evaluate<'a> =
    dyn FnMut(&mut Measurer, &WalkParams, &mut dyn EventSink) -> Result<Evaluated, CalibError> + 'a;

/// How an optimizer's loop ended.
struct Looped {
    /// The optimizer's [`Optimizer::stop_reason`], or "budget".
    reason: &'static str,
    /// The lowest measured energy of a set that did not fall, and the set.
    best_measured: Option<(WalkParams, f64)>,
    /// Every set measured that did not fall, with its energy, in the order measured.
    safe: Vec<(WalkParams, f64)>,
}

/// Runs an optimizer until it has finished or the robot-time budget is spent, measuring each
/// proposal with `eval` and reporting every step. `shown` turns an energy into the speed shown
/// as best (stage 1: -energy).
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
) -> Result<Looped, CalibError> {
    let mut best_measured: Option<(WalkParams, f64)> = None;
    let mut safe: Vec<(WalkParams, f64)> = Vec::new();
    while !ann.finished() {
        if budget_left(budget_s, m) == Some(0.0) {
            return Ok(Looped {
                reason: "budget",
                best_measured,
                safe,
            });
        }
        let (_, e_cur) = ann.current();
        let (iteration, scale) = (ann.iteration(), ann.scale());
        let p = ann.propose();
        let mut ev = eval(m, &p, sink)?;
        if !ev.fell && recheck_new_best && ann.recheck_new_best() && ev.energy < ann.best().1 {
            // A single noisy measurement that beats the best is measured again before it can
            // become the best (otherwise a lucky outlier is kept for ever).
            let again = eval(m, &p, sink)?;
            ev = Evaluated {
                energy: 0.5 * (ev.energy + again.energy),
                fell: again.fell,
            };
        }
        if !ev.fell && best_measured.is_none_or(|(_, e)| ev.energy < e) {
            best_measured = Some((p, ev.energy));
        }
        if !ev.fell {
            safe.push((p, ev.energy));
        }
        let out = ann.observe_outcome(ev.energy, ev.fell);
        sink.emit(
            m.robot_time_s(),
            &Event::OptimizerStep {
                iteration,
                scale,
                energy: e_cur,
                candidate_energy: ev.energy,
                accepted: out.accepted,
            },
        );
        if out.new_best {
            // The optimizer's best: the set just measured, or (for a model of the noise) the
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
        // The run's budget left (not this optimizer's share of it).
        let left = budget_left(m.plan.limit_s.or(budget_s), m);
        progress.update(
            stage,
            iteration,
            scale,
            shown(ann.best().1),
            m.robot_seconds_used,
            left,
        );
    }
    Ok(Looped {
        reason: ann.stop_reason(),
        best_measured,
        safe,
    })
}

/// Builds the surface profile of a result.
pub fn profile_of(result: &CalibrationResult, surface: &str, robot_id: &str) -> Profile {
    let mut modes = BTreeMap::new();
    modes.insert(
        result.mode.name().to_string(),
        ModeProfile {
            unit: result.mode.unit().to_string(),
            v_max: if result.v_max > 0.0 {
                result.v_max
            } else {
                result.best_speed
            },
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

#[cfg(test)]
mod tests {
    //! Which sets race again when a stage-1 race left only the default set.
    use super::*;
    use confirm::{CandidateStats, Confirmed};

    fn stats(label: &str, hf: f64, mean: f64, dropped: Option<&str>) -> CandidateStats {
        CandidateStats {
            label: label.into(),
            params: WalkParams::default().with(0, hf),
            n: 5,
            falls: usize::from(dropped == Some("fell")),
            tilted: 0,
            lost_line: 0,
            mean,
            ci95: 0.01,
            mean_speeds: (mean, mean),
            speeds_sd: (0.0, 0.0),
            dropped: dropped.map(String::from),
            two_ways: false,
        }
    }

    fn set(hf: f64) -> WalkParams {
        WalkParams::default().with(0, hf)
    }

    #[test]
    fn runners_up_race_when_the_default_set_was_left_or_the_stages_own_sets_failed() {
        let raced = [set(110.0), WalkParams::default()];
        let safe = [
            (set(110.0), -0.33),
            (set(104.0), -0.30),
            (set(103.0), -0.29),
            (set(102.0), -0.28),
            (set(101.0), -0.27),
            (set(95.0), -0.05),
        ];
        let default_left = Confirmed {
            candidates: vec![
                stats("optimiser", 110.0, 0.33, Some("fell")),
                stats("default", 88.0, 0.09, None),
            ],
            chosen: 1,
            all_fell: false,
        };
        let r = runners_up(&default_left, &raced, &safe);
        // The raced set is left out, the next three fastest race, the slow one does not.
        let hf: Vec<f64> = r.iter().map(|c| c.params.get(0)).collect();
        assert_eq!(hf, vec![104.0, 103.0, 102.0]);
        assert!(r.iter().all(|c| c.label == "runner-up"));
        // A faster set won: nobody races again.
        let fast_won = Confirmed {
            chosen: 0,
            candidates: vec![
                stats("optimiser", 110.0, 0.33, None),
                stats("default", 88.0, 0.09, Some("behind")),
            ],
            all_fell: false,
        };
        assert!(runners_up(&fast_won, &raced, &safe).is_empty());
        // Every candidate failed: the safe sets race whoever was handed back.
        let all_failed = Confirmed {
            candidates: vec![
                stats("optimiser", 110.0, f64::NEG_INFINITY, Some("fell")),
                stats("default", 88.0, f64::NEG_INFINITY, Some("fell")),
            ],
            chosen: 1,
            all_fell: true,
        };
        assert_eq!(runners_up(&all_failed, &raced, &safe).len(), 3);
        // The stage's own candidates fell and the start set won: the safe sets faster than
        // the start's mean race it.
        let own_fell = Confirmed {
            candidates: vec![
                stats("optimiser", 110.0, f64::NEG_INFINITY, Some("fell")),
                stats("start", 100.0, 0.285, None),
                stats("default", 88.0, 0.09, Some("behind")),
            ],
            chosen: 1,
            all_fell: false,
        };
        let r = runners_up(&own_fell, &raced, &safe);
        let hf: Vec<f64> = r.iter().map(|c| c.params.get(0)).collect();
        assert_eq!(
            hf,
            vec![104.0, 103.0],
            "only those measured faster than the start"
        );
        // The start won on speed against a stage candidate that walked: nobody races again.
        let start_faster = Confirmed {
            candidates: vec![
                stats("optimiser", 110.0, 0.27, Some("behind")),
                stats("start", 100.0, 0.285, None),
            ],
            chosen: 1,
            all_fell: false,
        };
        assert!(runners_up(&start_faster, &raced, &safe).is_empty());
    }
}

#[cfg(test)]
mod two_ways_of_walking {
    //! A set is said to walk two ways only when some of its clean measurements at the top
    //! request read more than TWO_WAY_FRAC below their median: a steady set's scatter, other
    //! sets' measurements and the set's measurements at lower requests never make it so.
    use super::*;

    fn set(hf_mm: f64) -> WalkParams {
        WalkParams {
            hf_mm,
            ..WalkParams::default()
        }
    }

    #[test]
    fn a_slow_way_at_the_top_is_counted_and_scatter_elsewhere_is_not() {
        let (a, b) = (set(90.0), set(95.0));
        // The speeds of the two-way set of bench/reports/s31-two-mode-set-passes.json.
        let mut walked: Vec<(WalkParams, f64, f64)> = [0.3266, 0.3333, 0.3306, 0.33, 0.3293]
            .iter()
            .map(|&v| (a, 0.3, v))
            .collect();
        walked.push((b, 0.3, 0.20)); // another set, far slower
        walked.push((a, 0.2, 0.19)); // the set at a lower request
        assert_eq!(two_ways(&walked, &a, 0.3), None, "one way so far");
        walked.push((a, 0.33, 0.2524)); // above the top request: the engine's top
        let w = two_ways(&walked, &a, 0.3).expect("a slow way");
        assert_eq!((w.measurements, w.slow), (6, 1));
        assert!((w.slow_mean - 0.2524).abs() < 1e-12);
        assert!((w.fast_mean - 0.32996).abs() < 1e-9, "{w:?}");
    }

    #[test]
    fn a_steady_sets_scatter_and_too_few_measurements_are_not_two_ways() {
        let a = set(90.0);
        // 3 % either side of 0.30: far more than a steady set scatters.
        let steady: Vec<_> = [0.309, 0.291, 0.30, 0.295, 0.305, 0.3]
            .iter()
            .map(|&v| (a, 0.3, v))
            .collect();
        assert_eq!(two_ways(&steady, &a, 0.3), None);
        let two = [(a, 0.3, 0.33), (a, 0.3, 0.25)];
        assert_eq!(
            two_ways(&two, &a, 0.3),
            None,
            "two measurements have no median to trust"
        );
    }
}

#[cfg(test)]
mod stages_on_a_scripted_robot {
    //! The sweep and stage 1 on the scripted fake robot, whose speed is a known function of
    //! the set and which falls where the script says (no physics, no noise): the sweep counts
    //! the scripted falls and improves on the default set, stage 1 hands over a set that is
    //! faster than the sweep's best, never one that falls or that its claim check sees walk
    //! two ways, with its confirmed speed equal to what the set really walks, and the same
    //! seed gives the same result.
    use super::*;
    use crate::event::VecSink;
    use crate::robot::fake::{FakeRobot, Script, Walked};
    use std::sync::Arc;

    /// The scripted speed of a set: a smooth hill whose top (0.34 m/s) lies 27 mm above the
    /// default front height and 20 mm behind the default front foot offset, m/s.
    fn hill(p: &WalkParams) -> f64 {
        let d = WalkParams::default();
        let hf = (p.hf_mm - (d.hf_mm + 27.0)) / 80.0;
        let ffo = (p.ffo_mm - (d.ffo_mm - 20.0)) / 80.0;
        let rest: f64 = (2..N_PARAMS)
            .filter(|&i| i != 6)
            .map(|i| ((p.get(i) - d.get(i)) / 80.0).powi(2))
            .sum();
        0.34 - 0.3 * (hf * hf + ffo * ffo) - 0.05 * rest
    }

    /// Sets lifting the front feet 12 mm or more above the default fall after 1.5 s.
    fn falls(p: &WalkParams) -> bool {
        p.hdf_mm >= WalkParams::default().hdf_mm + 12.0
    }

    fn robot() -> FakeRobot {
        let script: Script = Arc::new(|p: &WalkParams, _| Walked {
            speed: hill(p).max(0.01),
            falls_after_s: falls(p).then_some(1.5),
            stumbles_after_s: None,
            loses_line_after_s: None,
        });
        FakeRobot::new(WalkMode::Forward, 11, 0.2, script)
    }

    fn stages(seed: u64) -> (SweepResult, Stage1, u32) {
        let mut r = robot();
        let spacing = r.mark_spacing();
        // What `walkcal calibrate --quick` runs: the quick schedule, the default optimizer.
        let mut opts = CalibrationOptions::quick(WalkMode::Forward, 1, seed);
        opts.optimizer = OptimizerKind::RECOMMENDED;
        let mut m = measurer_for(&mut r, spacing, &opts);
        let mut sink = VecSink::default();
        let swept = sweep(&mut m, &opts, &mut sink, &mut NoProgress).unwrap();
        let s1 = stage1(&mut m, &opts, &swept, &mut sink, &mut NoProgress).unwrap();
        (swept, s1, m.falls)
    }

    #[test]
    fn stage_1_hands_over_a_faster_safe_set_at_the_speed_it_really_walks() {
        let (swept, s1, falls_seen) = stages(3);
        let default_speed = hill(&WalkParams::default());
        assert!((swept.initial_speed - default_speed).abs() < 1e-9);
        // The sweep's step up the foot height climbs the hill.
        assert!(swept.best_speed > default_speed + 0.005, "{swept:?}");
        assert!(falls_seen >= 1, "the sweep reaches the scripted falls");
        assert!(!falls(&s1.params), "{:?}", s1.params);
        let truth = hill(&s1.params);
        assert!(
            truth > swept.best_speed + 0.005,
            "{truth} vs {}",
            swept.best_speed
        );
        assert!((s1.speed - truth).abs() < 1e-6, "{} vs {truth}", s1.speed);
        let again = stages(3).1;
        assert_eq!(again.params, s1.params);
        assert_eq!(again.speed, s1.speed);
    }

    /// The robot time of each measurement in `sink`, s.
    fn measured_robot_seconds(sink: &VecSink) -> Vec<f64> {
        sink.0
            .iter()
            .filter_map(|(_, e)| match e {
                Event::Measured { robot_seconds, .. } => Some(*robot_seconds),
                _ => None,
            })
            .collect()
    }

    fn raced(label: &str, params: WalkParams, mean: f64) -> confirm::CandidateStats {
        confirm::CandidateStats {
            label: label.into(),
            params,
            n: 4,
            falls: 0,
            tilted: 0,
            lost_line: 0,
            mean,
            ci95: 0.004,
            mean_speeds: (mean, mean),
            speeds_sd: (0.0, 0.0),
            dropped: None,
            two_ways: false,
        }
    }

    /// A race the optimiser's set (with the race's mean) won ahead of the best measured set
    /// and the default set, each raced at its hill's speed.
    fn optimiser_ahead_of(optimiser: (WalkParams, f64), best: WalkParams) -> confirm::Confirmed {
        let d = WalkParams::default();
        confirm::Confirmed {
            candidates: vec![
                raced("optimiser", optimiser.0, optimiser.1),
                raced("best measured", best, hill(&best)),
                raced("default", d, hill(&d)),
            ],
            chosen: 0,
            all_fell: false,
        }
    }

    #[test]
    fn the_reported_speed_is_measured_after_the_race_and_a_set_that_falls_then_is_not_handed_over()
    {
        let mut r = robot();
        let spacing = r.mark_spacing();
        let opts = CalibrationOptions::quick(WalkMode::Forward, 1, 3);
        let mut m = measurer_for(&mut r, spacing, &opts);
        let d = WalkParams::default();
        let top_set = d.with(0, d.hf_mm + 27.0);
        // The race read the winner 0.02 m/s high (its measurements happened to): the check
        // reports what it walks.
        let mut won = confirm::Confirmed {
            candidates: vec![
                raced("optimiser", top_set, hill(&top_set) + 0.02),
                raced("default", d, hill(&d)),
            ],
            chosen: 0,
            all_fell: false,
        };
        let mut sink = VecSink::default();
        let (speed, ci95, n) = claim_check(&mut m, &opts, &mut won, 0.3, &mut sink)
            .unwrap()
            .unwrap();
        assert!((speed - hill(&top_set)).abs() < 1e-6, "{speed}");
        // The race's interval of 4 measurements, for the check's own count.
        assert!((ci95 - 0.004 * (4.0 / n as f64).sqrt()).abs() < 1e-12);
        assert_eq!(won.chosen, 0);
        assert_eq!(won.winner().n, 4 + n);
        // It walked on at the top request for CHECK_WALK_S at least, and no measurement more.
        let walked = measured_robot_seconds(&sink);
        assert_eq!(walked.len(), n);
        assert!((CLAIM_CHECK_REPEATS..=CHECK_MAX_MEASUREMENTS).contains(&n));
        let total: f64 = walked.iter().sum();
        assert!(
            total >= CHECK_WALK_S || n == CHECK_MAX_MEASUREMENTS,
            "{walked:?}"
        );
        assert!(
            n == CLAIM_CHECK_REPEATS || total - walked[n - 1] < CHECK_WALK_S,
            "{walked:?}"
        );
        // A winner that falls when measured again is out, and the race's next choice is checked
        // and handed over.
        let fragile = d.with(2, d.hdf_mm + 12.0);
        let mut fell = optimiser_ahead_of((fragile, 0.36), top_set);
        let mut sink = VecSink::default();
        let (speed, _, _) = claim_check(&mut m, &opts, &mut fell, 0.3, &mut sink)
            .unwrap()
            .unwrap();
        assert_eq!(fell.chosen, 1);
        assert!((speed - hill(&top_set)).abs() < 1e-6);
        let out = &fell.candidates[0];
        assert_eq!(
            (out.falls, out.dropped.as_deref()),
            (1, Some("fell in its check"))
        );
        let reraced = sink
            .0
            .iter()
            .filter(|(_, e)| matches!(e, Event::Confirmed { chosen: 1, .. }));
        assert_eq!(reraced.count(), 1, "the new choice is logged");
    }

    #[test]
    fn a_winner_that_walks_two_ways_in_its_claim_check_is_not_handed_over() {
        use std::sync::atomic::{AtomicUsize, Ordering};
        let d = WalkParams::default();
        let two_way = d.with(0, d.hf_mm + 27.0);
        let steady = d.with(0, d.hf_mm + 20.0);
        // The two-way set walks its slow way (21 % below its fast one, as the simulated
        // CMA-ES carpet set does) in every second walk; every other set walks its hill.
        let walks = Arc::new(AtomicUsize::new(0));
        let counted = Arc::clone(&walks);
        let script: Script = Arc::new(move |p: &WalkParams, _| {
            let slow = *p == two_way && counted.fetch_add(1, Ordering::Relaxed) % 2 == 1;
            Walked::at(if slow { 0.79 * hill(p) } else { hill(p) })
        });
        let mut r = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = r.mark_spacing();
        let opts = CalibrationOptions::quick(WalkMode::Forward, 1, 3);
        let mut m = measurer_for(&mut r, spacing, &opts);
        let mut won = optimiser_ahead_of((two_way, hill(&two_way)), steady);
        let mut sink = VecSink::default();
        let (speed, _, _) = claim_check(&mut m, &opts, &mut won, 0.3, &mut sink)
            .unwrap()
            .unwrap();
        assert!(
            walks.load(Ordering::Relaxed) >= 3,
            "it was measured to a median"
        );
        assert_eq!(won.chosen, 1, "{:?}", won.candidates);
        assert!((speed - hill(&steady)).abs() < 1e-6, "{speed}");
        let out = &won.candidates[0];
        assert!(out.two_ways && out.falls == 0, "{out:?}");
        assert_eq!(out.dropped.as_deref(), Some("walked two ways"));
        let said = sink.0.iter().any(|(_, e)| {
            matches!(e, Event::Note { message } if message.contains("walked two ways at the top request"))
        });
        assert!(said, "the claim check says why");
        // A set that walks one way, however fast, is handed over as before.
        assert!(!won.candidates[1].two_ways);
    }

    #[test]
    fn a_winner_that_lost_its_line_in_the_race_and_loses_it_again_in_its_check_is_not_handed_over()
    {
        // The winner lost its line in one race measurement. A set with hf above 112 mm loses
        // its line 1 s into every other walk: the robot searches, the measurement runs out of
        // time and is taken once more, and walks (a measurement that lost its line and came
        // through). The runner-up walks cleanly.
        use std::sync::atomic::{AtomicUsize, Ordering};
        let check = |winner_hf_mm: f64| {
            let walks = Arc::new(AtomicUsize::new(0));
            let script: Script = Arc::new(move |p: &WalkParams, _| {
                let loses = p.hf_mm > 112.0 && walks.fetch_add(1, Ordering::SeqCst) % 2 == 0;
                Walked {
                    speed: hill(p).max(0.01),
                    falls_after_s: None,
                    stumbles_after_s: None,
                    loses_line_after_s: loses.then_some(1.0),
                }
            });
            let mut r = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
            let spacing = r.mark_spacing();
            let opts = CalibrationOptions::quick(WalkMode::Forward, 1, 3);
            let mut m = measurer_for(&mut r, spacing, &opts);
            let d = WalkParams::default();
            let winner = d.with(0, winner_hf_mm);
            let clean = d.with(0, d.hf_mm + 20.0);
            let mut won = confirm::Confirmed {
                candidates: vec![
                    confirm::CandidateStats {
                        lost_line: 1,
                        ..raced("optimiser", winner, hill(&clean) + 0.002)
                    },
                    raced("best measured", clean, hill(&clean)),
                ],
                chosen: 0,
                all_fell: false,
            };
            let mut sink = VecSink::default();
            let (speed, _, _) = claim_check(&mut m, &opts, &mut won, 0.3, &mut sink)
                .unwrap()
                .unwrap();
            let told = sink.0.iter().any(|(_, e)| {
                matches!(e, Event::Note { message } if message.contains("left its line again"))
            });
            (won.chosen, speed, won.candidates[0].lost_line, told)
        };
        let d = WalkParams::default();
        // Its line lost once only (its check walks cleanly): handed over on its speed.
        let (chosen, speed, lost, told) = check(d.hf_mm + 23.0);
        assert_eq!((chosen, lost, told), (0, 1, false));
        assert!(
            (speed - hill(&d.with(0, d.hf_mm + 23.0))).abs() < 1e-6,
            "{speed}"
        );
        // Lost again in its check: the clean set is checked and handed over.
        let (chosen, speed, lost, told) = check(d.hf_mm + 27.0);
        assert_eq!(chosen, 1);
        assert!(lost >= confirm::LINES_LOST_OUT && told, "{lost} {told}");
        assert!(
            (speed - hill(&d.with(0, d.hf_mm + 20.0))).abs() < 1e-6,
            "{speed}"
        );
    }

    #[test]
    fn two_measurements_that_agree_are_not_a_standard_error() {
        // The set walks a steady 0.12 m/s: two measurements of 9 intervals walk the check's
        // 30 s and agree exactly, and the check still takes a third.
        let script: Script = Arc::new(|_: &WalkParams, _| Walked::at(0.12));
        let mut r = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = r.mark_spacing();
        let opts = CalibrationOptions::quick(WalkMode::Forward, 1, 3);
        let mut m = measurer_for(&mut r, spacing, &opts);
        let d = WalkParams::default();
        let mut sink = VecSink::default();
        let check = sustained_check(
            &mut m,
            &opts,
            &d,
            0.3,
            (CLAIM_CHECK_REPEATS, Some(CLAIM_CHECK_SE_FRAC)),
            &mut sink,
        )
        .unwrap();
        let walked = measured_robot_seconds(&sink);
        assert!(walked[0] + walked[1] >= CHECK_WALK_S, "{walked:?}");
        assert_eq!(check.speeds.len(), 3, "{walked:?}");
        assert!(check.se_frac() < 1e-9);
    }

    #[test]
    fn a_claim_whose_measurements_scatter_is_measured_on_until_its_mean_is_steady() {
        // The winner's measurements at the top alternate this far above and below its speed.
        let check = |scatter_frac: f64| {
            let d = WalkParams::default();
            let top_set = d.with(0, d.hf_mm + 27.0);
            let walks = std::sync::atomic::AtomicUsize::new(0);
            let script: Script = Arc::new(move |p: &WalkParams, _| {
                let mut speed = hill(p).max(0.01);
                if *p == top_set {
                    let k = walks.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    speed *= 1.0
                        + if k % 2 == 0 {
                            scatter_frac
                        } else {
                            -scatter_frac
                        };
                }
                Walked {
                    speed,
                    falls_after_s: None,
                    stumbles_after_s: None,
                    loses_line_after_s: None,
                }
            });
            let mut r = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
            let spacing = r.mark_spacing();
            let opts = CalibrationOptions::quick(WalkMode::Forward, 1, 3);
            let mut m = measurer_for(&mut r, spacing, &opts);
            let mut won = confirm::Confirmed {
                candidates: vec![raced("optimiser", top_set, hill(&top_set))],
                chosen: 0,
                all_fell: false,
            };
            let mut sink = VecSink::default();
            let (speed, _, n) = claim_check(&mut m, &opts, &mut won, 0.3, &mut sink)
                .unwrap()
                .unwrap();
            (speed / hill(&top_set), n)
        };
        // Steady (a standard error below CLAIM_CHECK_SE_FRAC): the usual check, but never
        // fewer measurements than a standard error is trusted from, however well they agree.
        let (_, calm_n) = check(0.0);
        let (ratio, n) = check(0.005);
        assert_eq!(n, calm_n);
        assert!((ratio - 1.0).abs() < 0.005, "{ratio}");
        assert!(calm_n < CHECK_MAX_MEASUREMENTS, "{calm_n}");
        // Scattering by 3 %: measured on to the most a check takes, and the claim is the mean
        // of all of them, within a standard error of the set's speed.
        let (ratio, n) = check(0.03);
        assert_eq!(n, CHECK_MAX_MEASUREMENTS);
        assert!((ratio - 1.0).abs() < 0.03 / (n as f64).sqrt(), "{ratio}");
    }

    #[test]
    fn a_measurement_that_lost_its_line_and_ran_out_of_time_is_taken_once_more() {
        // The default set loses its line 1 s into its first walk (the robot searches and the
        // measurement runs out of time); walked again, it walks the hill. A set with hf above
        // 100 mm loses its line every time.
        use std::sync::atomic::{AtomicUsize, Ordering};
        let walks = Arc::new(AtomicUsize::new(0));
        let counted = walks.clone();
        let script: Script = Arc::new(move |p: &WalkParams, _| {
            let first = p.hf_mm <= 100.0 && counted.fetch_add(1, Ordering::SeqCst) == 0;
            Walked {
                speed: hill(p).max(0.01),
                falls_after_s: None,
                stumbles_after_s: None,
                loses_line_after_s: (first || p.hf_mm > 100.0).then_some(1.0),
            }
        });
        let mut r = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = r.mark_spacing();
        let opts = CalibrationOptions::paper(WalkMode::Forward, 1, 3);
        let mut m = measurer_for(&mut r, spacing, &opts);
        let mut sink = VecSink::default();
        let d = WalkParams::default();
        let got = measure_in_budget(&mut m, &d, 0.3, &mut sink).unwrap();
        assert!((got.value - hill(&d)).abs() < 1e-9, "{got:?}");
        assert_eq!(got.lines_lost, 1);
        assert_eq!(m.count, 2, "measured once more");
        assert!(
            m.robot_seconds_used > opts.measure.timeout_s,
            "both walks are paid for"
        );
        let lost = measure_in_budget(&mut m, &d.with(0, 110.0), 0.3, &mut sink).unwrap();
        assert_eq!(
            (lost.value, lost.lines_lost, m.count),
            (0.0, 2, 4),
            "once more only"
        );
        assert_eq!(m.falls, 0);
    }

    #[test]
    fn the_sweep_walks_the_ends_of_a_range_in_slowly_and_a_set_that_tips_there_does_not_fall() {
        // The lowest forward offset of the front feet the sweep tries (the end of its range)
        // tips after 1 s at a low request, where the guard catches it, and falls after 1 s at
        // the top; every other set walks the hill.
        let spec = PARAM_SPECS[6];
        let lowest = spec.min_mm + 0.15 * spec.range_mm();
        let script: Script = Arc::new(move |p: &WalkParams, v| {
            let risky = p.ffo_mm < lowest;
            let top = v > 0.5 * WalkMode::Forward.max_speed(&EngineConstants::default());
            Walked {
                speed: hill(p).max(0.01),
                falls_after_s: (risky && top).then_some(1.0),
                stumbles_after_s: (risky && !top).then_some(1.0),
                loses_line_after_s: None,
            }
        });
        let mut r = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = r.mark_spacing();
        let mut opts = CalibrationOptions::paper(WalkMode::Forward, 1, 3);
        opts.optimizer = OptimizerKind::RECOMMENDED;
        let mut m = measurer_for(&mut r, spacing, &opts);
        let mut sink = VecSink::default();
        let swept = sweep(&mut m, &opts, &mut sink, &mut NoProgress).unwrap();
        assert_eq!((m.falls, m.stumbles), (0, 1), "{swept:?}");
        let said = sink.0.iter().any(|(_, e)| {
            matches!(e, Event::Note { message } if message.contains("while the set walked in"))
        });
        assert!(said, "the log says the stumble came in the walk-in");
        // The end point is out of the box, as a fall would have put it.
        assert!(swept.bounds[6].0 > lowest, "{:?}", swept.bounds[6]);
    }

    #[test]
    fn the_race_measures_over_more_marks_than_the_search_and_gives_them_back() {
        let mut r = robot();
        let spacing = r.mark_spacing();
        let mut opts = CalibrationOptions::quick(WalkMode::Forward, 1, 3);
        opts.optimizer = OptimizerKind::RECOMMENDED;
        let mut m = measurer_for(&mut r, spacing, &opts);
        let mut sink = VecSink::default();
        let swept = sweep(&mut m, &opts, &mut sink, &mut NoProgress).unwrap();
        stage1(&mut m, &opts, &swept, &mut sink, &mut NoProgress).unwrap();
        assert_eq!(opts.measure.filter.group, SEARCH_GROUP);
        assert_eq!(m.group(), SEARCH_GROUP, "the search's group is given back");
        // The intervals each measurement that walked used, up to the end of the first race.
        let race_end = sink
            .0
            .iter()
            .position(|(_, e)| matches!(e, Event::Confirmed { .. }))
            .expect("stage 1 raced");
        let used: Vec<usize> = sink.0[..race_end]
            .iter()
            .filter_map(|(_, e)| match e {
                Event::Measured {
                    used,
                    fell: false,
                    stumbled: false,
                    ..
                } => Some(*used),
                _ => None,
            })
            .collect();
        assert!(used[..5].iter().all(|&u| u == SEARCH_GROUP), "{used:?}");
        // The race measures each candidate at least twice: its last measurements are long.
        let raced = &used[used.len() - 4..];
        assert!(raced.iter().all(|&u| u == confirm::RACE_GROUP), "{used:?}");
    }
}

#[cfg(test)]
mod runs_on_a_scripted_robot {
    //! Whole quick calibrations on the scripted fake robot (a set walks the lesser of its
    //! request and the top of a known hill, and falls where the script says): every stage
    //! runs, in order, and the races, the sets and the response table agree with each other
    //! and with the profile; a top set that does not walk through its check at the top
    //! request, or whose check there still scatters after the most measurements a check
    //! takes, is not handed over; the top speed says the robot state it was measured in; the
    //! robot-time budget is a hard limit: a run given one uses at most the budget and one
    //! measurement, stops in the sweep with one sentence when the budget cannot pay for the
    //! races and the validation, and finishes within it when it can.
    use super::*;
    use crate::event::VecSink;
    use crate::robot::fake::{FakeRobot, Rewritten, Script, Walked};
    use crate::robot::{RobotEvent, RobotEventKind};
    use std::sync::Arc;

    /// The fastest a set walks, m/s: a hill whose top (0.34) lies 27 mm above the default
    /// front height.
    fn top_of(p: &WalkParams) -> f64 {
        let d = WalkParams::default();
        let hf = (p.hf_mm - (d.hf_mm + 27.0)) / 80.0;
        let rest: f64 = (1..N_PARAMS)
            .map(|i| ((p.get(i) - d.get(i)) / 80.0).powi(2))
            .sum();
        0.34 - 0.3 * hf * hf - 0.05 * rest
    }

    fn robot() -> FakeRobot {
        let script: Script = Arc::new(|p: &WalkParams, requested: f64| Walked {
            speed: requested.min(top_of(p)).max(0.01),
            falls_after_s: (p.hdf_mm >= WalkParams::default().hdf_mm + 12.0).then_some(1.5),
            stumbles_after_s: None,
            loses_line_after_s: None,
        });
        FakeRobot::new(WalkMode::Forward, 11, 0.2, script)
    }

    /// A quick two-set run: its outcome, its events, and the robot time its measurements
    /// took (all of them, the last too) and the longest one, s.
    struct Quick {
        out: Result<CalibrationResult, CalibError>,
        events: Vec<(f64, Event)>,
        used: f64,
        longest: f64,
    }

    /// A quick two-set run with `budget_s`.
    fn quick(budget_s: Option<f64>) -> Quick {
        let mut r = robot();
        let spacing = r.mark_spacing();
        let mut opts = CalibrationOptions::quick(WalkMode::Forward, 2, 4);
        opts.budget_s = budget_s;
        let mut sink = VecSink::default();
        let out = run(&mut r, spacing, &opts, &mut sink, &mut NoProgress);
        let times: Vec<f64> = sink
            .0
            .iter()
            .filter_map(|(_, e)| match e {
                Event::Measured { robot_seconds, .. } => Some(*robot_seconds),
                _ => None,
            })
            .collect();
        Quick {
            out,
            events: sink.0,
            used: times.iter().sum(),
            longest: times.iter().copied().fold(0.0, f64::max),
        }
    }

    /// The time-left estimate of the full protocol, folded from the run's own events as the
    /// screens fold them: once a fifth of the robot time has gone it predicts the run's total
    /// within a quarter, and within a tenth over the last third.
    #[test]
    fn the_time_left_estimate_holds_along_a_full_run() {
        let mut r = robot();
        let spacing = r.mark_spacing();
        let opts = CalibrationOptions::paper(WalkMode::Forward, 2, 4);
        let mut sink = VecSink::default();
        run(&mut r, spacing, &opts, &mut sink, &mut NoProgress).unwrap();
        let (totals, end) = crate::session::state::predicted_totals(&opts, &sink.0);
        let worst = |from: f64, to: f64| {
            totals
                .iter()
                .filter(|(used, _)| *used >= from * end && *used <= to * end)
                .map(|(_, total)| (total / end - 1.0).abs())
                .fold(0.0, f64::max)
        };
        assert!(worst(0.2, 1.0) < 0.25, "{:.2} {totals:?}", worst(0.2, 1.0));
        assert!(
            worst(0.67, 1.0) < 0.10,
            "{:.2} {totals:?}",
            worst(0.67, 1.0)
        );
    }

    #[test]
    fn a_quick_run_goes_through_every_stage_and_its_figures_agree() {
        let Quick {
            out, events, used, ..
        } = quick(None);
        let r = out.unwrap();
        assert!((r.robot_seconds - used).abs() < 1e-6);
        assert!(!r.budget_exhausted);
        let stages: Vec<StageKind> = events
            .iter()
            .filter_map(|(_, e)| match e {
                Event::StageStarted { stage, .. } => Some(*stage),
                _ => None,
            })
            .collect();
        use StageKind::*;
        assert_eq!(stages, [Sweep, Maximize, Response, Response, Validate]);
        // The races: stage 1's, then one per set, the top interval first.
        let races: Vec<_> = events
            .iter()
            .filter_map(|(_, e)| match e {
                Event::Confirmed {
                    candidates, chosen, ..
                } => Some((candidates.clone(), *chosen)),
                _ => None,
            })
            .collect();
        assert_eq!(races.len(), 3, "stage 1 and two sets");
        let (s1, chosen) = &races[0];
        let won = &s1[*chosen];
        assert_eq!(won.params, r.best_params);
        // The reported speed is the claim check's: the mean of the measurements after the
        // race, with the race's noise for their number.
        let after_race: Vec<f64> = events
            .iter()
            .skip_while(|(_, e)| !matches!(e, Event::Confirmed { .. }))
            .take_while(|(_, e)| !matches!(e, Event::BestConfirmed { .. }))
            .filter_map(|(_, e)| match e {
                Event::Measured { value, .. } => Some(*value),
                _ => None,
            })
            .collect();
        assert!(after_race.len() >= CLAIM_CHECK_REPEATS);
        let check = after_race.iter().sum::<f64>() / after_race.len() as f64;
        assert!((r.best_speed - check).abs() < 1e-12);
        let k = (won.n - won.falls) as f64 / after_race.len() as f64;
        assert!((r.best_speed_ci95 - won.ci95 * k.sqrt()).abs() < 1e-12);
        // What the robot really walks at the top request (the script has no noise).
        assert!((r.best_speed - top_of(&r.best_params).min(0.3)).abs() < 1e-6);
        let default = s1
            .iter()
            .find(|c| c.params == WalkParams::default())
            .expect("the default set races in stage 1");
        assert_eq!(default.mean, r.initial_speed);
        for (k, (race, chosen)) in races[1..].iter().enumerate() {
            let set = &r.sets[1 - k];
            assert_eq!(race[*chosen].params, set.params);
            assert_eq!(race[*chosen].mean_speeds, set.confirmed_speeds);
        }
        assert_eq!(r.sets[0].v_lo, 0.0);
        assert!((r.sets[0].v_hi - r.sets[1].v_lo).abs() < 1e-12);
        assert_eq!(r.response.requested.len(), 5);
        for (v, k) in r.response.requested.iter().zip(&r.response.set) {
            let s = &r.sets[*k];
            assert!(
                *v >= s.v_lo - 1e-12 && *v <= s.v_hi + 1e-12,
                "{v} by set {k}"
            );
        }
        assert_eq!(r.response.boundaries.len(), 1);
        let profile = profile_of(&r, "hard", "fake");
        profile.validate("test").unwrap();
        assert_eq!(
            profile.set_for(WalkMode::Forward, 0.5 * r.sets[0].v_hi),
            Some(&r.sets[0].params)
        );
    }

    #[test]
    fn a_budget_too_small_stops_the_run_within_one_measurement_of_it() {
        let Quick {
            out,
            events,
            used,
            longest,
        } = quick(Some(60.0));
        let err = out.unwrap_err();
        assert!(
            matches!(
                err,
                CalibError::BudgetSpent { .. } | CalibError::BudgetTooSmall { .. }
            ),
            "{err}"
        );
        assert!(used <= 60.0 + longest, "{used} s used of 60 (+ {longest})");
        // Nothing confirmed was handed over: no race finished, no set chosen.
        assert!(
            !events
                .iter()
                .any(|(_, e)| matches!(e, Event::Confirmed { .. }))
        );
    }

    #[test]
    fn after_the_sweep_a_budget_that_cannot_pay_for_the_races_says_what_it_needs() {
        let full = quick(None);
        full.out.unwrap();
        let full_used = full.used;
        // Half of what the run takes unhurried: enough for the sweep, not for what follows.
        let Quick {
            out, events, used, ..
        } = quick(Some(0.5 * full_used));
        let err = out.unwrap_err();
        assert!(matches!(err, CalibError::BudgetTooSmall { .. }), "{err}");
        let text = err.to_string();
        assert!(
            text.contains("--budget-minutes") && text.contains("fewer --sets"),
            "{text}"
        );
        // It stopped right after the sweep: no optimizer step was taken.
        assert!(
            !events
                .iter()
                .any(|(_, e)| matches!(e, Event::OptimizerStep { .. }))
        );
        assert!(used < 0.5 * full_used);
    }

    /// What a set walks on a lower hill (top 0.28 m/s, below the top request, so stage 2
    /// measures its top interval below it) whose sets track their requests exactly only at the
    /// hill's front height (so stage 2 has something to improve on stage 1's set), m/s.
    fn lower_hill(p: &WalkParams, requested: f64) -> f64 {
        let gain = 1.0 + (p.hf_mm - WalkParams::default().hf_mm - 27.0) / 100.0;
        (requested * gain).min(top_of(p) - 0.06).max(0.01)
    }

    /// What one set does at the top request on the lower hill, where the others walk the hill.
    #[derive(Clone, Copy)]
    struct AtTop {
        set: WalkParams,
        /// It walks this speed there (None: the hill's).
        speed: Option<f64>,
        /// It tips after walking this long there without a stop, s.
        stumbles_after_s: Option<f64>,
        /// Its measurements there alternate this far above and below its speed, m/s.
        scatter_mps: f64,
    }

    /// A full two-set run on the lower hill, with one set doing at the top request what
    /// `at_top` says.
    fn on_a_lower_hill(at_top: Option<AtTop>) -> (CalibrationResult, Vec<(f64, Event)>) {
        on_a_lower_hill_warming(at_top, 0.0)
    }

    /// [`on_a_lower_hill`] on a robot whose motors warm by `warming_c_per_s` from 30 C as its
    /// clock runs (the fake robot's own stay at 30 C).
    fn on_a_lower_hill_warming(
        at_top: Option<AtTop>,
        warming_c_per_s: f64,
    ) -> (CalibrationResult, Vec<(f64, Event)>) {
        let walks_at_top = std::sync::atomic::AtomicUsize::new(0);
        let script: Script = Arc::new(move |p: &WalkParams, requested: f64| {
            let hill = Walked::at(lower_hill(p, requested));
            match at_top {
                Some(a) if a.set == *p && requested >= 0.3 => {
                    let k = walks_at_top.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                    Walked {
                        speed: a.speed.unwrap_or(hill.speed) + sign * a.scatter_mps,
                        stumbles_after_s: a.stumbles_after_s,
                        ..hill
                    }
                }
                _ => hill,
            }
        });
        let robot = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = robot.mark_spacing();
        let rewrite = move |mut events: Vec<RobotEvent>| {
            for e in &mut events {
                if let RobotEventKind::Status { temperature_c, .. } = &mut e.kind {
                    *temperature_c = 30.0 + warming_c_per_s * e.t_s;
                }
            }
            events
        };
        let mut r = Rewritten { robot, rewrite };
        let opts = CalibrationOptions::paper(WalkMode::Forward, 2, 4);
        let mut sink = VecSink::default();
        let out = run(&mut r, spacing, &opts, &mut sink, &mut NoProgress).unwrap();
        (out, sink.0)
    }

    #[test]
    fn the_top_speed_says_the_robot_state_it_was_measured_in() {
        // Stage 2's own top set is checked at the top request after stage 1's claim check,
        // on motors that have warmed since: the top speed carries the top check's state.
        let (r, events) = on_a_lower_hill_warming(None, 0.01);
        assert_ne!(
            r.sets[1].params, r.best_params,
            "stage 2 chose a set of its own"
        );
        let (claim_c, top_c) = (
            r.best_speed_motor_temperature_c.unwrap(),
            r.v_max_motor_temperature_c.unwrap(),
        );
        assert!(top_c > claim_c + 1.0, "{claim_c} {top_c}");
        assert_eq!(r.v_max_battery_frac, Some(1.0));
        assert!(
            events.iter().any(|(_, e)| matches!(e,
            Event::Note { message } if message.starts_with("top speed: at the top request")
                && message.ends_with(&format!("(on a battery at 100 %, motors at {top_c:.0} C)"))))
        );
        // Stage 1's set on top: its claim's state.
        let top_set = r.sets[1].params;
        let (r, _) = on_a_lower_hill_warming(
            Some(AtTop {
                set: top_set,
                speed: None,
                stumbles_after_s: Some(0.5),
                scatter_mps: 0.0,
            }),
            0.01,
        );
        assert_eq!(r.sets[1].params, r.best_params);
        assert_eq!(
            (r.v_max_battery_frac, r.v_max_motor_temperature_c),
            (r.best_speed_battery_frac, r.best_speed_motor_temperature_c)
        );
    }

    #[test]
    fn a_top_set_that_stumbles_in_its_top_check_gives_the_top_interval_back_to_stage_1s_set() {
        // First as it goes: stage 2 hands the top interval a set of its own, and the profile's
        // top speed is what that set walks at the top request.
        let (calm, _) = on_a_lower_hill(None);
        let top_set = calm.sets[1].params;
        assert_ne!(top_set, calm.best_params, "stage 2 chose a set of its own");
        assert!((calm.v_max - lower_hill(&top_set, 0.3)).abs() < 1e-6);
        // Then the same run, with that set tipping at the top request: it is not handed over;
        // stage 1's set, which walked its check there, takes the interval, and the top speed
        // is its own.
        let (r, events) = on_a_lower_hill(Some(AtTop {
            set: top_set,
            speed: None,
            stumbles_after_s: Some(0.5),
            scatter_mps: 0.0,
        }));
        stage1s_set_took_the_top_interval(&calm, &r, &events, "did not walk through its check");
    }

    /// `r` is `calm`'s run where stage 2's top set failed its top check (`why`): stage 1's
    /// set, which walked its check at the top, took the interval, the top speed is its own,
    /// and the profile is one its loader takes.
    fn stage1s_set_took_the_top_interval(
        calm: &CalibrationResult,
        r: &CalibrationResult,
        events: &[(f64, Event)],
        why: &str,
    ) {
        assert!(events.iter().any(|(_, e)| matches!(e,
            Event::Note { message } if message.contains(why))));
        assert_eq!(r.best_params, calm.best_params);
        assert_eq!(r.sets[1].params, r.best_params);
        assert_eq!(r.v_max, r.best_speed);
        assert_eq!(r.sets[1].v_hi, r.v_max);
        assert!((r.v_max - lower_hill(&r.best_params, 0.3)).abs() < 1e-6);
        // The response table is measured with what is handed over.
        let profile = profile_of(r, "hard", "fake");
        profile.validate("profile").unwrap();
        assert_eq!(
            profile.set_for(WalkMode::Forward, 0.99 * r.v_max),
            Some(&r.best_params)
        );
        assert!(r.response.set.contains(&1));
    }

    #[test]
    fn a_top_set_that_walks_its_first_measurements_but_not_a_sustained_walk_is_not_handed_over() {
        let (calm, calm_events) = on_a_lower_hill(None);
        let top_set = calm.sets[1].params;
        // It tips after walking as long at the top request as two back-to-back measurements
        // there take, within the check's sustained walk (on the simulated robot, a carpet set
        // walked two of them and then stumbled within 30 s in 10 of 12 walks).
        let first_two: f64 = calm_events
            .iter()
            .skip_while(|(_, e)| !matches!(e, Event::Confirmed { .. }))
            .skip(1)
            .skip_while(|(_, e)| !matches!(e, Event::Confirmed { .. }))
            .filter_map(|(_, e)| match e {
                Event::Measured {
                    requested,
                    robot_seconds,
                    ..
                } if *requested >= 0.3 => Some(*robot_seconds),
                _ => None,
            })
            .take(TOP_CHECK_REPEATS)
            .sum();
        // Its walking time in them is less than their robot time (turnarounds walk no line).
        let tips_after_s = first_two;
        assert!(tips_after_s < CHECK_WALK_S, "{first_two}");
        let (r, events) = on_a_lower_hill(Some(AtTop {
            set: top_set,
            speed: None,
            stumbles_after_s: Some(tips_after_s),
            scatter_mps: 0.0,
        }));
        stage1s_set_took_the_top_interval(&calm, &r, &events, "did not walk through its check");
    }

    #[test]
    fn a_top_set_that_walks_far_slower_than_stage_1s_at_the_top_request_is_not_handed_over() {
        let (calm, _) = on_a_lower_hill(None);
        let top_set = calm.sets[1].params;
        let limit = JUMP_LIMIT_FRAC * 0.3;
        // Stage 2 chose it over its interval; at the top request it walks far below stage 1's
        // set (a random-search quick run on carpet: 0.165 m/s for [0.192, 0.308], below the
        // interval itself), or just more than the jump limit below it.
        for speed in [0.8 * calm.sets[1].v_lo, calm.best_speed - 1.05 * limit] {
            let (r, events) = on_a_lower_hill(Some(AtTop {
                set: top_set,
                speed: Some(speed),
                stumbles_after_s: None,
                scatter_mps: 0.0,
            }));
            stage1s_set_took_the_top_interval(&calm, &r, &events, "below stage 1's set");
            assert!(r.sets[1].v_lo <= r.sets[1].v_hi);
        }
        // Within the limit it is handed over, and the top speed is its own.
        let speed = calm.best_speed - 0.95 * limit;
        let (r, _) = on_a_lower_hill(Some(AtTop {
            set: top_set,
            speed: Some(speed),
            stumbles_after_s: None,
            scatter_mps: 0.0,
        }));
        assert_eq!(r.sets[1].params, top_set);
        assert!((r.v_max - speed).abs() < 1e-9, "{} {speed}", r.v_max);
    }

    #[test]
    fn a_top_set_whose_top_check_scatters_is_measured_on_and_then_not_handed_over() {
        let (calm, _) = on_a_lower_hill(None);
        let top_set = calm.sets[1].params;
        let at = |scatter_mps| {
            on_a_lower_hill(Some(AtTop {
                set: top_set,
                speed: None,
                stumbles_after_s: None,
                scatter_mps,
            }))
        };
        let checked = |events: &[(f64, Event)]| {
            events
                .iter()
                .skip_while(|(_, e)| !matches!(e, Event::Confirmed { .. }))
                .skip(1)
                .skip_while(|(_, e)| !matches!(e, Event::Confirmed { .. }))
                .take_while(|(_, e)| !matches!(e, Event::Note { message } if message.starts_with("top speed")))
                .filter(|(_, e)| matches!(e, Event::Measured { requested, .. } if *requested >= 0.3))
                .count()
        };
        // Measurements that scatter by 0.9 % (a standard error of about 0.5 %): handed over
        // after the usual check, with its mean for the top speed.
        let speed = lower_hill(&top_set, 0.3);
        let (r, events) = at(0.009 * speed);
        assert_eq!(r.sets[1].params, top_set);
        assert_eq!(checked(&events), checked(&on_a_lower_hill(None).1));
        assert!(
            (r.v_max - speed).abs() < 0.01 * speed,
            "{} {speed}",
            r.v_max
        );
        // By 4 %: measured on to the most a check takes, then too unsteady to give the
        // profile its top speed; stage 1's set takes the interval.
        let (r, events) = at(0.04 * speed);
        assert_eq!(checked(&events), CHECK_MAX_MEASUREMENTS);
        stage1s_set_took_the_top_interval(
            &calm,
            &r,
            &events,
            "too unsteady for the profile's top speed",
        );
    }

    #[test]
    fn a_budget_that_can_pay_for_it_all_is_kept_and_the_run_finishes() {
        let full_used = quick(None).used;
        // The plan keeps a margin (PLAN_MARGIN, races of three candidates): a budget a little
        // above the unhurried run's robot time squeezes the optimizers and still finishes.
        // (1.1: with stage 1's race measuring over nine intervals, the margin on it is larger
        // in robot time; the plan asked 9.1 minutes after the sweep where the unhurried run
        // took 8.4.)
        for frac in [1.3, 1.1] {
            let budget = frac * full_used;
            let Quick { out, used, .. } = quick(Some(budget));
            let r = out.unwrap_or_else(|e| panic!("budget {budget:.0} s ({frac} of the run): {e}"));
            assert!(used <= budget, "{used} s used of {budget}");
            assert_eq!(r.sets.len(), 2);
            assert_eq!(r.response.requested.len(), 5);
        }
    }
}
