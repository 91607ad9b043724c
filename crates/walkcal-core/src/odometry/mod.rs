//! Odometry error sampling (METHOD.md stage 3) and the calibrated odometry model.
//!
//! With the walk parameters fixed, the speed range is split into `speeds` requested speeds and
//! each is measured `repeats` times on the marks; the mean obtained speed and its spread per
//! requested speed are the odometry model. The adaptive plan measures every speed a few times,
//! then spends each further measurement where it removes the most model error per robot second
//! (a speed with a large spread, or a cheap one), and stops at the model error the fixed plan
//! would reach with the spreads it has seen (up to twice the fixed plan's measurements; if it
//! is still above that error then, it says so).

pub mod own_turn;

use crate::calibrate::measurer::{MeasureConfig, Measurer};
use crate::event::{Event, EventSink, StageKind};
use crate::gait::{EngineConstants, WalkMode, WalkParams};
use crate::robot::{Robot, RobotError};
use serde::{Deserialize, Serialize};

/// How many speeds and repetitions.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdometryPlan {
    /// Requested speeds in the table.
    pub speeds: usize,
    /// Measurements per speed (the fixed plan; the adaptive plan's reference).
    pub repeats: usize,
    /// Spend measurements where they help most, stop at the fixed plan's model error.
    pub adaptive: bool,
    /// The adaptive plan's first pass: measurements per speed.
    pub pilot: usize,
    /// The lowest requested speed, as a fraction of the top one.
    pub low_frac: f64,
    /// Own-turn probes per speed of a sideways walk (up to twice as many where they disagree;
    /// 0: the table's turn is the heading loop's figure); a forward walk is probed once per
    /// speed whatever this says above 0 ([`own_turn::FORWARD_PROBES_PER_ROW`]). Plans logged
    /// before the probes read as 0.
    #[serde(default)]
    pub turn_probes: usize,
}

impl Default for OdometryPlan {
    fn default() -> Self {
        Self {
            speeds: 20,
            repeats: 10,
            adaptive: false,
            pilot: 3,
            low_frac: 0.15,
            turn_probes: own_turn::PROBES_PER_ROW,
        }
    }
}

impl OdometryPlan {
    /// Checks the plan; the error names the option at fault.
    pub fn validate(&self) -> Result<(), crate::BadOption> {
        if !(2..=100).contains(&self.speeds) {
            return Err(crate::BadOption(format!(
                "--speeds {} is outside 2..=100",
                self.speeds
            )));
        }
        if !(2..=100).contains(&self.repeats) {
            return Err(crate::BadOption(format!(
                "--repeats {} is outside 2..=100",
                self.repeats
            )));
        }
        if self.adaptive && (self.pilot < 2 || self.pilot > self.repeats) {
            return Err(crate::BadOption(format!(
                "the adaptive pilot ({}) must be 2..=repeats ({})",
                self.pilot, self.repeats
            )));
        }
        if self.turn_probes > 10 {
            return Err(crate::BadOption(format!(
                "--turn-probes {} is outside 0..=10",
                self.turn_probes
            )));
        }
        if !(self.low_frac > 0.0 && self.low_frac < 1.0) {
            return Err(crate::BadOption(format!(
                "low_frac {} is outside (0, 1)",
                self.low_frac
            )));
        }
        Ok(())
    }
}

/// One row of the odometry table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OdometryRow {
    /// Requested speed (m/s or rad/s).
    pub requested: f64,
    /// Mean obtained speed.
    pub mean: f64,
    /// Standard deviation over the repetitions.
    pub stdev: f64,
    /// Repetitions that gave a speed.
    pub n: usize,
    /// Mean turn the walk made by itself at this speed (rad/s, for the positive direction):
    /// from own-turn probes (the camera watching the line while the walk goes open loop,
    /// [`own_turn`]: a sideways row's fitted with its neighbours', [`own_turn::smoothed`], or,
    /// at a set's ends, its own, their mean, or median of three or more; a forward row's
    /// pooled with every row of its set, [`own_turn::pooled`]; see `own_turn_pooled`)
    /// where there are any, else the heading loop's figure; 0 in tables sampled without
    /// either.
    #[serde(default)]
    pub yaw_drift_radps: f64,
    /// How much that turn varies from walk to walk, rad/s: the standard deviation of the
    /// heading loop's figure over the repetitions, or of the probes where that is larger (a
    /// forward row: of the pooled probes).
    #[serde(default)]
    pub yaw_drift_stdev_radps: f64,
    /// Own-turn probes made at this row (with `own_turn_pooled` 0 as well: the row's turn is
    /// the heading loop's figure).
    #[serde(default)]
    pub own_turn_probes: usize,
    /// The probes of the rows walking the same set (this one among them) the row's turn is
    /// taken from: a forward row's their median ([`own_turn::pooled`]), a sideways row's a
    /// line fitted to its and its neighbours' ([`own_turn::smoothed`]); 0 for a row whose
    /// turn is its own probes' or the heading loop's.
    #[serde(default)]
    pub own_turn_pooled: usize,
    /// The heading loop's figure for the turn (the mean turn it commanded, other sign), rad/s:
    /// kept beside the probes' for comparison.
    #[serde(default)]
    pub heading_hold_radps: f64,
}

/// The odometry table of one walk mode for one walk (parameter choice).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OdometryTable {
    /// Rows, by increasing requested speed.
    pub rows: Vec<OdometryRow>,
    /// Robot time the sampling cost, s.
    pub robot_seconds: f64,
    /// RMS over the rows of the standard error of the mean, in the mode's unit.
    pub model_error: f64,
}

/// The smallest spread assumed for a speed (a few repetitions can agree by chance).
const MIN_STDEV: f64 = 0.002;

/// The rows a model predicts from: those with a measurement (a row none of whose
/// measurements walked says nothing of the walk).
fn used_rows(rows: &[OdometryRow]) -> Vec<&OdometryRow> {
    rows.iter().filter(|r| r.n > 0).collect()
}

/// RMS of stdev / sqrt(n) over the rows the model uses (those with a measurement, as
/// [`OdometryModel::predict`] does). Over every row, as if each had one measurement, when none
/// has.
pub fn model_error(rows: &[OdometryRow]) -> f64 {
    let used = used_rows(rows);
    let rows: Vec<&OdometryRow> = if used.is_empty() {
        rows.iter().collect()
    } else {
        used
    };
    if rows.is_empty() {
        return 0.0;
    }
    let s: f64 = rows
        .iter()
        .map(|r| r.stdev.max(MIN_STDEV).powi(2) / r.n.max(1) as f64)
        .sum();
    (s / rows.len() as f64).sqrt()
}

/// The mean and the sample standard deviation (n - 1) of `values`; (0, 0) for none, sd 0 for
/// one.
pub fn mean_stdev(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (0.0, 0.0);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, var.sqrt())
}

/// Running statistics of one speed.
#[derive(Debug, Clone, Default)]
struct Acc {
    values: Vec<f64>,
    drifts: Vec<f64>,
    /// Own-turn probes that gave a turn, rad/s.
    probes: Vec<f64>,
    /// Own-turn probes tried.
    probe_tries: usize,
    /// Robot time of the measurements (not of the probes), s.
    seconds: f64,
    tries: usize,
}

impl Acc {
    fn row(&self, requested: f64) -> OdometryRow {
        let (mean, stdev) = mean_stdev(&self.values);
        let (hold, hold_sd) = mean_stdev(&self.drifts);
        let (turn, turn_sd) = if self.probes.is_empty() {
            (hold, hold_sd)
        } else {
            let (p, p_sd) = own_turn::combine(&self.probes);
            (p, p_sd.max(hold_sd))
        };
        OdometryRow {
            requested,
            mean,
            stdev,
            n: self.values.len(),
            yaw_drift_radps: turn,
            yaw_drift_stdev_radps: turn_sd,
            own_turn_probes: self.probes.len(),
            own_turn_pooled: 0,
            heading_hold_radps: hold,
        }
    }
    fn cost(&self) -> f64 {
        self.seconds / self.tries.max(1) as f64
    }
}

/// The requested speeds of a plan for a mode whose top speed is `top`.
pub(crate) fn plan_speeds(plan: &OdometryPlan, top: f64) -> Vec<f64> {
    (0..plan.speeds)
        .map(|k| {
            top * (plan.low_frac + (1.0 - plan.low_frac) * k as f64 / (plan.speeds - 1) as f64)
        })
        .collect()
}

/// Samples the odometry table of `mode` on `robot`, with the set `params_for(v)` at each
/// requested speed v up to `top` (wrap the robot in [`crate::control::Controlled`] for an
/// operator's pause, pace, abort and e-stop).
pub fn sample(
    robot: &mut dyn Robot,
    spacing: f64,
    mode: WalkMode,
    top: f64,
    params_for: &dyn Fn(f64) -> WalkParams,
    plan: &OdometryPlan,
    sink: &mut dyn EventSink,
) -> Result<OdometryTable, RobotError> {
    let engine_top = mode.max_speed(&EngineConstants::default());
    let cfg = MeasureConfig {
        max_plausible_speed: Some(2.0 * engine_top),
        ..MeasureConfig::default()
    };
    let mut m = Measurer::new(robot, mode, spacing, cfg);
    let speeds = plan_speeds(plan, top);
    sink.emit(
        m.robot_time_s(),
        &Event::StageStarted {
            stage: StageKind::Odometry,
            mode,
            detail: format!(
                "{} speeds x {}{}",
                plan.speeds,
                plan.repeats,
                if plan.adaptive { " (adaptive)" } else { "" }
            ),
        },
    );
    let mut acc = vec![Acc::default(); speeds.len()];
    let mut measure = |m: &mut Measurer, k: usize, acc: &mut [Acc]| -> Result<(), RobotError> {
        let v = speeds[k];
        let r = m.measure(&params_for(v), v, sink)?;
        acc[k].tries += 1;
        acc[k].seconds += r.robot_seconds;
        if !r.fell && r.value > 0.0 {
            acc[k].values.push(r.value);
            acc[k].drifts.extend(r.yaw_drift_radps);
            // A linear walk's own turn, from the camera, after the row's first measurements.
            let wanted = match mode {
                WalkMode::Forward => plan.turn_probes.min(own_turn::FORWARD_PROBES_PER_ROW),
                _ => plan.turn_probes,
            };
            // A forward probe needs line ahead, known once a whole pass has been seen.
            let can_probe = match mode {
                WalkMode::Forward => m.whole_pass_m().is_some(),
                WalkMode::Lateral => true,
                WalkMode::Rotational => false,
            };
            if can_probe
                && !r.unsafe_walk()
                && own_turn::wants_another(&acc[k].probes, acc[k].probe_tries, wanted)
            {
                acc[k].probe_tries += 1;
                let guess = r.yaw_drift_radps.unwrap_or(0.0);
                let turn = if mode == WalkMode::Lateral {
                    own_turn::probe(m, v, guess, sink)?
                } else {
                    own_turn::probe_forward(m, v, r.value, sink)?
                };
                if let Some(t) = turn {
                    acc[k].probes.push(t);
                }
            }
        }
        Ok(())
    };
    let first = if plan.adaptive {
        plan.pilot
    } else {
        plan.repeats
    };
    // Round-robin over the speeds, so that a slow drift of the robot spreads over all rows.
    for _ in 0..first {
        for k in 0..speeds.len() {
            measure(&mut m, k, &mut acc)?;
        }
    }
    if plan.adaptive {
        let rows = |acc: &[Acc]| -> Vec<OdometryRow> {
            acc.iter().zip(&speeds).map(|(a, v)| a.row(*v)).collect()
        };
        // The model error the fixed plan would reach with the spreads seen so far (taken
        // again after every measurement: the pilot's few repeats misjudge a spread).
        let target = |acc: &[Acc]| {
            model_error(
                &used_rows(&rows(acc))
                    .into_iter()
                    .map(|r| OdometryRow {
                        n: plan.repeats,
                        ..*r
                    })
                    .collect::<Vec<_>>(),
            )
        };
        // It may go past the fixed plan's count to reach its model error, up to twice it.
        let budget = 2 * speeds.len() * plan.repeats;
        let mut made = speeds.len() * first;
        while model_error(&rows(&acc)) > target(&acc) && made < budget {
            // The measurement that removes the most error variance per robot second, weighed
            // by the chance that it walks (Laplace's rule over the row's tries): a row that
            // never walked looked like the best buy for ever (its count stayed at one), and
            // the default sideways walk's slowest row (0.030 m/s on hard, which does not walk
            // at all) took 20 measurements of a minute each, a third of its table's robot time.
            let gain = |a: &Acc, v: f64| {
                let r = a.row(v);
                let s2 = r.stdev.max(MIN_STDEV).powi(2);
                let n = r.n.max(1) as f64;
                let walks = (a.values.len() + 1) as f64 / (a.tries + 2) as f64;
                walks * (s2 / n - s2 / (n + 1.0)) / a.cost().max(1e-3)
            };
            // No row takes more than twice the fixed plan's repeats: the default sideways
            // walk's slowest row (0.031 m/s, a minute a measurement, a wide spread) took 50 of
            // 188 and the robot's battery ran out after 88 robot minutes, with no table.
            let Some(k) = (0..speeds.len())
                .filter(|&i| acc[i].tries < 2 * plan.repeats)
                .max_by(|&i, &j| gain(&acc[i], speeds[i]).total_cmp(&gain(&acc[j], speeds[j])))
            else {
                break;
            };
            measure(&mut m, k, &mut acc)?;
            made += 1;
        }
        let (reached, wanted) = (model_error(&rows(&acc)), target(&acc));
        if reached > wanted {
            sink.emit(
                m.robot_time_s(),
                &Event::Note {
                    message: format!(
                        "the adaptive plan stopped after {made} measurements at model error {reached:.4}, above the {wanted:.4} the fixed plan would reach: sample with the fixed plan for a better table"
                    ),
                },
            );
        }
    }
    for (a, v) in acc.iter().zip(&speeds) {
        if a.values.is_empty() {
            sink.emit(
                m.robot_time_s(),
                &Event::Note {
                    message: format!(
                        "at {v:.3} {} the walk made no measurement in {} tries ({:.0} robot s): the row is left out of the model",
                        mode.unit(),
                        a.tries,
                        a.seconds
                    ),
                },
            );
        }
    }
    let mut rows: Vec<OdometryRow> = acc.iter().zip(&speeds).map(|(a, v)| a.row(*v)).collect();
    let probes: Vec<Vec<f64>> = acc.iter().map(|a| a.probes.clone()).collect();
    // Rows walked with the same set, numbered in order of speed.
    let mut sets = Vec::with_capacity(speeds.len());
    for (k, v) in speeds.iter().enumerate() {
        let same = k > 0 && params_for(speeds[k - 1]) == params_for(*v);
        sets.push(
            sets.last()
                .map_or(0, |&n: &usize| if same { n } else { n + 1 }),
        );
    }
    match mode {
        // A forward row's turn is pooled from its set's probes (see `own_turn::pooled`).
        WalkMode::Forward => {
            for (row, pooled) in rows.iter_mut().zip(own_turn::pooled(&probes, &sets)) {
                if let Some((turn, sd, n)) = pooled {
                    row.yaw_drift_radps = turn;
                    row.yaw_drift_stdev_radps = sd;
                    row.own_turn_pooled = n;
                }
            }
        }
        // A sideways row's turn is fitted to its probes and its neighbours' (see
        // `own_turn::smoothed`).
        WalkMode::Lateral => {
            let fitted = own_turn::smoothed(&speeds, &probes, &sets);
            for (row, fitted) in rows.iter_mut().zip(fitted) {
                if let Some((turn, n)) = fitted {
                    row.yaw_drift_radps = turn;
                    row.own_turn_pooled = n;
                }
            }
        }
        WalkMode::Rotational => {}
    }
    let table = OdometryTable {
        model_error: model_error(&rows),
        robot_seconds: m.robot_seconds_used,
        rows,
    };
    sink.emit(
        m.robot_time_s(),
        &Event::OdometrySampled {
            table: table.clone(),
        },
    );
    sink.emit(
        m.robot_time_s(),
        &Event::StageFinished {
            stage: StageKind::Odometry,
            best: params_for(top),
            energy: table.model_error,
            reason: "done".into(),
        },
    );
    m.stop()?;
    Ok(table)
}

/// What the robot really does when asked for a speed, and how uncertain that is.
#[derive(Debug, Clone, PartialEq)]
pub enum OdometryModel {
    /// Requested = obtained, with a default spread: `rel` of the speed plus `abs`.
    Nominal {
        /// Relative spread.
        rel: f64,
        /// Absolute spread (unit of the mode).
        abs: f64,
    },
    /// Interpolated from a sampled table.
    Table(Vec<OdometryRow>),
}

impl OdometryModel {
    /// The nominal model: 10 % of the speed plus a little.
    pub fn nominal() -> Self {
        OdometryModel::Nominal {
            rel: 0.10,
            abs: 0.005,
        }
    }

    /// The turn the walk makes by itself at a request, and its standard deviation (rad/s;
    /// the sign follows the request). The nominal model assumes none: it knows only that a
    /// heading wanders.
    pub fn predict_drift(&self, requested: f64) -> (f64, f64) {
        let OdometryModel::Table(rows) = self else {
            return (0.0, 0.0);
        };
        let rows = used_rows(rows);
        let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
            return (0.0, 0.0);
        };
        let v = requested.abs();
        let at = |r: &OdometryRow| (r.yaw_drift_radps, r.yaw_drift_stdev_radps);
        let (mean, sd) = if v <= first.requested {
            // Standing still, the walk does not turn.
            let k = v / first.requested.max(1e-9);
            (first.yaw_drift_radps * k, first.yaw_drift_stdev_radps * k)
        } else if v >= last.requested {
            at(last)
        } else {
            let i = rows
                .windows(2)
                .position(|w| v >= w[0].requested && v <= w[1].requested)
                .unwrap_or(0);
            let (a, b) = (at(rows[i]), at(rows[i + 1]));
            let f =
                (v - rows[i].requested) / (rows[i + 1].requested - rows[i].requested).max(1e-12);
            (a.0 + f * (b.0 - a.0), a.1 + f * (b.1 - a.1))
        };
        (requested.signum() * mean, sd)
    }

    /// Expected obtained speed and its standard deviation for a request (sign kept).
    pub fn predict(&self, requested: f64) -> (f64, f64) {
        let s = requested.signum();
        let v = requested.abs();
        match self {
            OdometryModel::Nominal { rel, abs } => (requested, rel * v + abs),
            OdometryModel::Table(rows) => {
                let rows = used_rows(rows);
                let (Some(first), Some(last)) = (rows.first(), rows.last()) else {
                    return (requested, 0.1 * v + 0.005);
                };
                let (mean, sd) = if v <= first.requested {
                    // Below the table: in proportion to the first row, down to standing still.
                    let k = v / first.requested.max(1e-9);
                    (first.mean * k, first.stdev.max(MIN_STDEV) * k.max(0.2))
                } else if v >= last.requested {
                    let k = v / last.requested.max(1e-9);
                    (last.mean * k, last.stdev.max(MIN_STDEV) * k)
                } else {
                    let i = rows
                        .windows(2)
                        .position(|w| v >= w[0].requested && v <= w[1].requested)
                        .unwrap_or(0);
                    let (a, b) = (rows[i], rows[i + 1]);
                    let f = (v - a.requested) / (b.requested - a.requested).max(1e-12);
                    (
                        a.mean + f * (b.mean - a.mean),
                        a.stdev.max(MIN_STDEV)
                            + f * (b.stdev.max(MIN_STDEV) - a.stdev.max(MIN_STDEV)),
                    )
                };
                (s * mean, sd)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! The adaptive plan never hands over a table worse than the fixed plan it replaces: it
    //! ends at or below the model error the fixed plan would reach with the spreads it saw,
    //! or it says in a note that it did not; no row, however seldom it walks, takes more
    //! than twice the fixed plan's repeats; and a row that never walks takes no more than the
    //! fixed plan's, and is left out of the model with a note.
    use super::*;
    use crate::event::VecSink;
    use crate::robot::fake::{FakeRobot, Script, Walked};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// An adaptive plan of `speeds` rows whose fixed counterpart takes `repeats` each.
    fn adaptive_plan(speeds: usize, repeats: usize) -> OdometryPlan {
        OdometryPlan {
            speeds,
            repeats,
            adaptive: true,
            pilot: 2,
            low_frac: 0.3,
            turn_probes: 0,
        }
    }

    /// Samples the forward walk's table up to 0.3 m/s with the default set.
    fn sample_forward(mut robot: FakeRobot, plan: &OdometryPlan) -> (OdometryTable, VecSink) {
        let spacing = robot.mark_spacing();
        let mut sink = VecSink::default();
        let table = sample(
            &mut robot,
            spacing,
            WalkMode::Forward,
            0.3,
            &|_| WalkParams::default(),
            plan,
            &mut sink,
        )
        .unwrap();
        (table, sink)
    }

    /// A deterministic stand-in for noise: the `k`-th walk's number in [0, 1), a hash of `k`.
    fn unit_noise(k: u64) -> f64 {
        ((k.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 11) as f64) / (1u64 << 53) as f64
    }

    /// A robot whose speed scatters from walk to walk, five times more at the fast end (a
    /// deterministic hash of the walk's count stands in for the noise).
    fn scattering() -> FakeRobot {
        let walks = Arc::new(AtomicU64::new(0));
        let script: Script = Arc::new(move |_: &WalkParams, v: f64| {
            let k = walks.fetch_add(1, Ordering::SeqCst);
            let u = unit_noise(k);
            let rel = if v > 0.2 { 0.10 } else { 0.02 };
            Walked::at(v * (1.0 + rel * (2.0 * u - 1.0)))
        });
        FakeRobot::new(WalkMode::Forward, 11, 0.2, script)
    }

    #[test]
    fn the_adaptive_plan_reaches_the_fixed_plans_model_error_or_says_so() {
        let plan = adaptive_plan(5, 6);
        let (table, sink) = sample_forward(scattering(), &plan);
        let fixed_would = model_error(
            &table
                .rows
                .iter()
                .map(|r| OdometryRow {
                    n: plan.repeats,
                    ..*r
                })
                .collect::<Vec<_>>(),
        );
        let said = sink.0.iter().any(|(_, e)| {
            matches!(e, Event::Note { message } if message.starts_with("the adaptive plan stopped"))
        });
        assert!(
            table.model_error <= fixed_would + 1e-12 || said,
            "{} > {fixed_would} unsaid",
            table.model_error
        );
        // It spent its extra measurements where the spread is: the fast rows have more.
        let n: Vec<usize> = table.rows.iter().map(|r| r.n).collect();
        assert!(n[4] > n[0], "{n:?}");
    }

    /// The slowest row walks in one measurement of three, with a wide spread (as the
    /// default sideways walk does at 0.031 m/s): every other row is steady.
    fn one_row_seldom_walks() -> FakeRobot {
        let walks = Arc::new(AtomicU64::new(0));
        let script: Script = Arc::new(move |_: &WalkParams, v: f64| {
            if v > 0.1 {
                return Walked::at(v);
            }
            let k = walks.fetch_add(1, Ordering::SeqCst);
            let u = unit_noise(k);
            if k % 3 == 0 {
                Walked::at(v * (1.0 + 0.6 * (2.0 * u - 1.0)))
            } else {
                Walked::at(0.0)
            }
        });
        FakeRobot::new(WalkMode::Forward, 11, 0.2, script)
    }

    /// The measurements made at `speed`.
    fn tries_at(sink: &VecSink, speed: f64) -> usize {
        sink.0
            .iter()
            .filter(|(_, e)| matches!(e, Event::Measured { requested, .. } if *requested == speed))
            .count()
    }

    /// The slowest row never walks (as the default sideways walk does not at 0.030 m/s on
    /// the simulated hard floor): every other row is steady.
    fn one_row_never_walks() -> FakeRobot {
        let script: Script =
            Arc::new(|_: &WalkParams, v: f64| Walked::at(if v > 0.1 { v } else { 0.0 }));
        FakeRobot::new(WalkMode::Forward, 11, 0.2, script)
    }

    #[test]
    fn a_row_that_never_walks_is_not_chased_and_is_left_out_with_a_note() {
        let plan = adaptive_plan(4, 3);
        let (table, sink) = sample_forward(one_row_never_walks(), &plan);
        let tries = tries_at(&sink, table.rows[0].requested);
        // Its pilot tries, and no more than the fixed plan would have made.
        assert!(
            (plan.pilot..=plan.repeats).contains(&tries),
            "{tries} tries: {:?}",
            table.rows
        );
        assert_eq!(table.rows[0].n, 0);
        assert!(table.rows[1..].iter().all(|r| r.n > 0));
        assert!(
            sink.0.iter().any(|(_, e)| matches!(e, Event::Note { message }
                if message.contains("made no measurement") && message.contains("left out of the model"))),
            "no note"
        );
        // The model error is over the rows the model uses.
        let used: Vec<OdometryRow> = table.rows[1..].to_vec();
        assert_eq!(table.model_error, model_error(&used));
    }

    #[test]
    fn no_row_takes_more_than_twice_the_fixed_plans_repeats() {
        let plan = adaptive_plan(4, 3);
        let (table, sink) = sample_forward(one_row_seldom_walks(), &plan);
        let tries = tries_at(&sink, table.rows[0].requested);
        assert_eq!(tries, 2 * plan.repeats, "{:?}", table.rows);
    }
}
