//! Confirmation: before a stage hands a set over, its top candidates are measured again on the
//! robot, side by side, until one is ahead beyond its noise or a cap is reached.
//!
//! Why: the best of many noisy measurements is biased upwards (the winner's curse), an
//! optimizer's recommendation is a model's guess, and a fast set may be fragile. So every
//! stage ends with a small race among
//! - the optimizer's own choice,
//! - the best-measured set of the stage,
//! - in stage 1, the optimizer's next choices (the Bayesian optimizer's runners-up by its
//!   model: a measurement's noise is as large as the differences among its top sets; over ten
//!   default calibrations per surface, with them in the race the handed-over set was judged
//!   at 98 % of the best-known speed or more on carpet 5 times, without them 3),
//! - the set the stage started from (and, in stage 1, the engine's default set),
//!
//! measured in turn (round robin, so that slow drift of the battery or the motors' temperature
//! falls on all of them alike). A candidate that falls (or stumbles) once is out: a set that
//! falls one time in ten is useless in a match; one whose walk tilts the robot past the
//! measurer's margin [`TILTED_OUT`] times is out too, and one that tilted once or whose walk
//! left its line [`LINES_LOST_OUT`] times wins only when clearly ahead. After
//! [`ConfirmConfig::min_each`] rounds, a candidate whose upper confidence bound is below the
//! best lower bound is out too; the race ends when one candidate
//! is left (with at least [`ConfirmConfig::min_chosen`] measurements) or every candidate has
//! [`ConfirmConfig::max_each`]. The set handed over is the one with the best lower confidence
//! bound among those that did not fall. The start set is always a candidate, so a stage never
//! hands over a set that is surely worse than its start; if every candidate fell (or tilted
//! out), the one that failed least often (falls and tilts per measurement) is handed back (the
//! default set, then the start, among equals), and the result says so.
//!
//! The noise of one measurement is the pooled standard deviation over the candidates (each
//! has too few measurements for its own), never below a floor the caller gives (stage 1:
//! [`SPEED_SD_FLOOR_FRAC`] of the speed); the bounds are Student-t 95 % intervals of the mean.

use super::CalibError;
use super::measurer::Measurer;
use crate::event::{Event, EventSink};
use crate::gait::WalkParams;
use serde::{Deserialize, Serialize};

/// The least relative noise of one speed measurement of 3 mark intervals assumed in a
/// confirmation. Measured on the simulated robot: fast sets scatter by 2.2-2.6 % per
/// measurement (bayes.rs, `NOISE_FLOOR`).
pub const SPEED_SD_FLOOR_FRAC: f64 = 0.02;

/// Mark intervals a stage-1 race measurement takes. A speed is fitted through the marks'
/// times, and each mark's time jitters by the view's bob: the fit's scatter falls as about
/// the group's length to the power 1.5, while a measurement's robot time grows only by the
/// group's intervals (settling, the first mark and the turnarounds stay). Measured on the
/// simulated robot (6 fast sets x 10 measurements in turn, hard, robots 2 and 3): the median
/// scatter was 2.3-2.9 % with 3 intervals (6.9 robot s a measurement), 1.1-1.3 % with 5
/// (9.2 s) and 0.5-0.7 % with 9 (14 s): 9 intervals give a race about ten times the
/// information per robot second of 3.
pub const RACE_GROUP: usize = 9;

/// The least relative noise of one speed measurement of `group` mark intervals assumed in a
/// confirmation: [`SPEED_SD_FLOOR_FRAC`] at 3 intervals, falling as the group's length to the
/// power 1.5 (see [`RACE_GROUP`]), never below 0.8 % (a set's speed differs from robot to
/// robot and from run to run by about that much).
pub fn speed_sd_floor_frac(group: usize) -> f64 {
    (SPEED_SD_FLOOR_FRAC * (3.0 / group.max(1) as f64).powf(1.5)).max(0.008)
}
/// A difference of confirmed speeds too small to matter, as a share of the speed: the stage-1
/// race ends when the candidates left are within it of each other.
pub(crate) const SPEED_INDIFFERENCE_FRAC: f64 = 0.015;

/// How a confirmation races its candidates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ConfirmConfig {
    /// Rounds before any candidate is dropped for being behind (every candidate gets this many
    /// measurements unless it falls).
    pub min_each: usize,
    /// The set handed over has at least this many measurements.
    pub min_chosen: usize,
    /// No candidate is measured more often than this.
    pub max_each: usize,
    /// Mark intervals one race measurement takes (None: as many as the search's).
    #[serde(default)]
    pub group: Option<usize>,
}

impl Default for ConfirmConfig {
    /// Stage 1's race: few long measurements ([`RACE_GROUP`]).
    fn default() -> Self {
        Self {
            min_each: 2,
            min_chosen: 3,
            max_each: 4,
            group: Some(RACE_GROUP),
        }
    }
}

impl ConfirmConfig {
    /// The race of each set of stage 2: a sample is two measurements, and the sets are
    /// checked again at their boundaries by the response table.
    pub fn response() -> Self {
        Self {
            min_each: 2,
            min_chosen: 3,
            max_each: 4,
            group: None,
        }
    }
}

impl ConfirmConfig {
    /// Checks the numbers; the error names the option.
    pub fn validate(&self) -> Result<(), crate::BadOption> {
        if self.min_each < 2 || self.max_each < self.min_each || self.min_chosen > self.max_each {
            return Err(crate::BadOption(format!(
                "confirmation needs 2 <= min_each ({}) <= max_each ({}) and min_chosen ({}) <= max_each",
                self.min_each, self.max_each, self.min_chosen
            )));
        }
        if let Some(g) = self.group
            && !(1..=20).contains(&g)
        {
            return Err(crate::BadOption(format!(
                "confirmation `group` = {g} is outside 1..=20"
            )));
        }
        Ok(())
    }
}

/// A set in the race, and why it is there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Why it is a candidate: "optimiser", "best measured", "start", "default".
    pub label: String,
    /// The set.
    pub params: WalkParams,
}

/// One measurement of a candidate, scored (higher is better).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Its score: the speed (stage 1), minus the stage-2 energy (stage 2).
    pub score: f64,
    /// The speeds measured (stage 1: the speed twice; stage 2: at the lower and upper end).
    pub speeds: (f64, f64),
    /// The robot fell, lost its line for good, or stumbled (its fall guard stopped the walk).
    pub fell: bool,
    /// The walk tilted the robot past the measurer's margin, but it walked: the sample counts,
    /// and a candidate that does it [`TILTED_OUT`] times is out.
    pub tilted: bool,
    /// The walk left the line it was following (not a turnaround's loss, see
    /// [`super::measurer::Measurement::lines_left_walking`]) and the robot searched for it,
    /// but the measurement came through: the sample counts.
    pub lost_line: bool,
}

/// A candidate whose walk tilted past the margin this many times leaves the race. Once is
/// not enough: a fast set that rocks a degree past the margin in one of five measurements
/// walks; dropping it at once handed the 0.1 m/s default set back on carpet where a 0.28 m/s
/// set had walked every measurement.
pub const TILTED_OUT: usize = 2;

/// A candidate whose walk left its line in this many measurements walks unsteadily: it is
/// handed over only when clearly ahead of every candidate that walked cleanly (see
/// [`choose`]). Once is not enough, and a turnaround's loss does not count at all (see
/// [`super::measurer::Measurement::lines_left_walking`]). Up to session 25 every lost line
/// counted, once: on the simulated robot most are turnarounds at the end of the line that
/// did not find it again (they come after a put-back, on warm motors), and eight sets that
/// lost their line once in the stage-1 race of a full calibration (of five of session 24's
/// ten default runs, an annealing and two CMA-ES runs) walked 240 measurements on fresh
/// robots (`bench judge`'s measurer, 10 on each of robots 101-103) without losing it once;
/// with one lost line enough, a default carpet run (seed 3) handed over a set that walks
/// 0.320 m/s in place of its fastest, which walks 0.326 (97.4 and 99.2 % of the best-known
/// speed). A set that does lose its line (a default run once handed over one that lost it in 3
/// of 7 judge walks) mostly loses it twice in the six or more measurements a winner has.
pub const LINES_LOST_OUT: usize = 2;

pub use crate::event::CandidateStats;

pub use crate::event::has_label;

/// The race's candidates: the optimizer's choice, its best-measured set if it has one, the
/// optimizer's runners-up (stage 1), the stage's start, then `others` (stage 1: the default
/// set).
pub fn candidates(
    optimizer: WalkParams,
    best_measured: Option<WalkParams>,
    runners_up: &[WalkParams],
    start: WalkParams,
    others: &[(&str, WalkParams)],
) -> Vec<Candidate> {
    let named = |label: &str, params| Candidate {
        label: label.into(),
        params,
    };
    let mut out = vec![named("optimiser", optimizer)];
    out.extend(best_measured.map(|p| named("best measured", p)));
    out.extend(runners_up.iter().map(|p| named("runner-up", *p)));
    out.push(named("start", start));
    out.extend(others.iter().map(|(l, p)| named(l, *p)));
    out
}

/// The outcome of a confirmation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Confirmed {
    /// Every candidate, in the order given (duplicates merged).
    pub candidates: Vec<CandidateStats>,
    /// Index of the set handed over.
    pub chosen: usize,
    /// Every candidate fell or tilted out: the one that failed least often is handed back (the
    /// default set, then the start set, among equals).
    pub all_fell: bool,
}

impl Confirmed {
    /// The candidate handed over.
    pub fn winner(&self) -> &CandidateStats {
        &self.candidates[self.chosen]
    }

    /// The candidate `params`, if it raced and never fell.
    pub fn clean(&self, params: &WalkParams) -> Option<&CandidateStats> {
        self.walked(params).filter(|c| c.falls == 0)
    }

    /// The candidate `params`, if it raced and walked at least one of its measurements (its
    /// means are over those).
    pub fn walked(&self, params: &WalkParams) -> Option<&CandidateStats> {
        self.candidates
            .iter()
            .find(|c| c.params == *params && c.n > c.falls)
    }
}

/// The two-sided 95 % Student-t quantile for `dof` degrees of freedom.
pub(crate) fn t95(dof: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => f64::INFINITY,
        d if d <= 30 => T[d - 1],
        d if d <= 60 => 2.000 + 0.042 * (60 - d) as f64 / 30.0,
        _ => 1.96,
    }
}

struct Entry {
    cand: Candidate,
    samples: Vec<Sample>,
    dropped: Option<String>,
}

/// The pooled sd of one measurement over every entry with two or more good samples, at least
/// `floor`, and its degrees of freedom.
fn pooled_sd(entries: &[Entry], floor: f64) -> (f64, usize) {
    let (mut ss, mut dof) = (0.0, 0usize);
    for e in entries {
        let good: Vec<f64> = e
            .samples
            .iter()
            .filter(|s| !s.fell)
            .map(|s| s.score)
            .collect();
        if good.len() >= 2 {
            let m = good.iter().sum::<f64>() / good.len() as f64;
            ss += good.iter().map(|x| (x - m).powi(2)).sum::<f64>();
            dof += good.len() - 1;
        }
    }
    let sd = if dof > 0 {
        (ss / dof as f64).sqrt()
    } else {
        0.0
    };
    (sd.max(floor), dof)
}

fn stats(e: &Entry, sd: f64, dof: usize) -> CandidateStats {
    let n = e.samples.len();
    let good: Vec<&Sample> = e.samples.iter().filter(|s| !s.fell).collect();
    let k = good.len().max(1) as f64;
    // A fall scores as the worst sample would; the candidate is out anyway.
    let mean = if good.is_empty() {
        f64::NEG_INFINITY
    } else {
        good.iter().map(|s| s.score).sum::<f64>() / k
    };
    let ci95 = if good.is_empty() {
        f64::INFINITY
    } else {
        t95(dof.max(1)) * sd / k.sqrt()
    };
    // Mean and sample sd of each end's speeds over the measurements that walked (0 and 0
    // when none did).
    let end = |f: fn(&Sample) -> f64| {
        crate::odometry::mean_stdev(&good.iter().map(|s| f(s)).collect::<Vec<_>>())
    };
    let (lower, upper) = (end(|s| s.speeds.0), end(|s| s.speeds.1));
    CandidateStats {
        label: e.cand.label.clone(),
        params: e.cand.params,
        n,
        falls: n - good.len(),
        tilted: e.samples.iter().filter(|s| s.tilted).count(),
        lost_line: e.samples.iter().filter(|s| s.lost_line).count(),
        mean,
        ci95,
        mean_speeds: (lower.0, upper.0),
        speeds_sd: (lower.1, upper.1),
        dropped: e.dropped.clone(),
        two_ways: false,
    }
}

/// The sizes of a race's scores.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scale {
    /// The least noise (sd) of one sample's score.
    pub sd_floor: f64,
    /// A difference of mean scores too small to matter.
    pub indifference: f64,
    /// The most a candidate's speed at each end (first, second) may scatter from one
    /// measurement to the next (sample sd) where a neighboring set meets it; `None`: no end
    /// meets one. A set that scatters more wins only when clearly ahead (see [`choose`]).
    pub end_sd_max: [Option<f64>; 2],
}

/// Whether `c`'s speeds are repeatable at the ends that meet a neighbor (see
/// [`Scale::end_sd_max`]).
fn steady(c: &CandidateStats, end_sd_max: [Option<f64>; 2]) -> bool {
    let within = |sd: f64, max: Option<f64>| max.is_none_or(|m| sd <= m);
    within(c.speeds_sd.0, end_sd_max[0]) && within(c.speeds_sd.1, end_sd_max[1])
}

/// One measurement of a set in a race.
pub(crate) type Sampler<'a> =
    dyn FnMut(&mut Measurer, &WalkParams, &mut dyn EventSink) -> Result<Sample, CalibError> + 'a;

/// Races `candidates` with `sample` (one measurement of a set), as the module says; the race
/// also ends when the candidates left are all within `scale.indifference` of
/// each other, bounds included, and the leader has [`ConfirmConfig::min_chosen`]
/// measurements; `extend` false (the robot-time budget is spent) stops after the first
/// [`ConfirmConfig::min_each`] rounds. Emits a [`Event::Note`] per
/// dropped candidate and [`Event::Confirmed`] at the end.
pub fn confirm(
    m: &mut Measurer,
    candidates: Vec<Candidate>,
    cfg: &ConfirmConfig,
    scale: Scale,
    extend: &dyn Fn(&Measurer) -> bool,
    sink: &mut dyn EventSink,
    sample: &mut Sampler<'_>,
) -> Result<Confirmed, CalibError> {
    let mut entries: Vec<Entry> = Vec::new();
    for c in candidates {
        match entries.iter_mut().find(|e| e.cand.params == c.params) {
            Some(e) => {
                if !has_label(&e.cand.label, &c.label) {
                    e.cand.label = format!("{}, {}", e.cand.label, c.label);
                }
            }
            None => entries.push(Entry {
                cand: c,
                samples: Vec::new(),
                dropped: None,
            }),
        }
    }
    let mut round = 0usize;
    loop {
        let mut measured_any = false;
        for e in entries.iter_mut() {
            if e.dropped.is_some() || e.samples.len() >= cfg.max_each {
                continue;
            }
            let s = sample(m, &e.cand.params, sink)?;
            measured_any = true;
            e.samples.push(s);
            let tilted = e.samples.iter().filter(|s| s.tilted).count();
            if s.fell {
                e.dropped = Some("fell".into());
                sink.emit(
                    m.robot_time_s(),
                    &Event::Note {
                        message: format!(
                            "confirmation: the {} set fell or stumbled and is out of the race",
                            e.cand.label
                        ),
                    },
                );
            } else if tilted >= TILTED_OUT {
                e.dropped = Some("tilted".into());
                sink.emit(
                    m.robot_time_s(),
                    &Event::Note {
                        message: format!(
                            "confirmation: the {} set tilted the robot past the margin {tilted} times and is out of the race",
                            e.cand.label
                        ),
                    },
                );
            }
        }
        round += 1;
        if !measured_any {
            break;
        }
        if round < cfg.min_each {
            continue;
        }
        let (sd, dof) = pooled_sd(&entries, scale.sd_floor);
        let all: Vec<CandidateStats> = entries.iter().map(|e| stats(e, sd, dof)).collect();
        let best_lower = all
            .iter()
            .zip(&entries)
            .filter(|(_, e)| e.dropped.is_none())
            .map(|(s, _)| s.lower())
            .fold(f64::NEG_INFINITY, f64::max);
        for (s, e) in all.iter().zip(entries.iter_mut()) {
            if e.dropped.is_none() && s.upper() < best_lower {
                e.dropped = Some("behind".into());
                sink.emit(
                    m.robot_time_s(),
                    &Event::Note {
                        message: format!(
                            "confirmation: the {} set is behind ({:.4} +- {:.4}) and is out of the race",
                            e.cand.label, s.mean, s.ci95
                        ),
                    },
                );
            }
        }
        let left: Vec<(&Entry, &CandidateStats)> = entries
            .iter()
            .zip(&all)
            .filter(|(e, _)| e.dropped.is_none())
            .collect();
        let leader = left
            .iter()
            .max_by(|a, b| a.1.lower().total_cmp(&b.1.lower()))
            .copied();
        let settled = match leader {
            None => true,
            Some((lead, lead_stats)) => {
                let enough = lead.samples.len() >= cfg.min_chosen.min(cfg.max_each);
                let top_upper = left
                    .iter()
                    .map(|(_, s)| s.upper())
                    .fold(f64::NEG_INFINITY, f64::max);
                enough && (left.len() == 1 || top_upper - lead_stats.lower() <= scale.indifference)
            }
        };
        if settled || !extend(m) {
            break;
        }
    }
    let (sd, dof) = pooled_sd(&entries, scale.sd_floor);
    let all: Vec<CandidateStats> = entries.iter().map(|e| stats(e, sd, dof)).collect();
    let (chosen, all_fell) = choose(&all, scale.end_sd_max);
    let (plain, _) = choose(&all, [None; 2]);
    if plain != chosen {
        let (p, c) = (&all[plain], &all[chosen]);
        let (end, sd, max) = if scale.end_sd_max[0].is_some_and(|m| p.speeds_sd.0 > m) {
            ("lower", p.speeds_sd.0, scale.end_sd_max[0].unwrap_or(0.0))
        } else {
            ("upper", p.speeds_sd.1, scale.end_sd_max[1].unwrap_or(0.0))
        };
        sink.emit(
            m.robot_time_s(),
            &Event::Note {
                message: format!(
                    "confirmation: the {} set's speed at its {end} end scatters by {sd:.4} from one measurement to the next (more than {max:.4}), where the next set has to meet it; the {} set is handed over",
                    p.label, c.label
                ),
            },
        );
    }
    let out = Confirmed {
        candidates: all,
        chosen,
        all_fell,
    };
    sink.emit(
        m.robot_time_s(),
        &Event::Confirmed {
            candidates: out.candidates.clone(),
            chosen,
            all_fell,
        },
    );
    Ok(out)
}

/// The candidate a race hands over, and whether every candidate failed: the best lower
/// bound among those that neither fell nor tilted out (an unsteady one, which tilted past the
/// margin once, left its line [`LINES_LOST_OUT`] times or scatters where a neighbor meets it,
/// only when it is clearly ahead of every clean one); if none is left, the one that failed
/// least often.
pub(crate) fn choose(all: &[CandidateStats], end_sd_max: [Option<f64>; 2]) -> (usize, bool) {
    let walked: Vec<usize> = (0..all.len())
        .filter(|&i| all[i].falls == 0 && all[i].tilted < TILTED_OUT && !all[i].two_ways)
        .collect();
    // A set that walked unsteadily (tilted past the margin, or left its line twice) wins only when
    // it is clearly ahead of every set that walked cleanly (its lower bound above their best
    // upper bound): on carpet an annealing run handed over a set that tilted once and led a
    // clean one by 0.1 % in lower bound, and it stumbled in one of two judge walks; a default
    // run handed over one that lost its line in 3 of 7 judge walks.
    // A set whose speed scatters where the next set meets it counts as unsteady too: a full
    // run's top-interval set walked 0.197-0.235 m/s at the boundary request over 11
    // measurements (0.198-0.228 on three fresh simulated robots), the lower set met the mean
    // of its race, and the response's jump there read 2.8 cm/s.
    // A walk that left its line once is not unsteady yet (see [`LINES_LOST_OUT`]).
    let clean =
        |c: &CandidateStats| c.tilted == 0 && c.lost_line < LINES_LOST_OUT && steady(c, end_sd_max);
    let clean_upper = walked
        .iter()
        .filter(|&&i| clean(&all[i]))
        .map(|&i| all[i].upper())
        .fold(f64::NEG_INFINITY, f64::max);
    let walked: Vec<usize> = walked
        .into_iter()
        .filter(|&i| clean(&all[i]) || all[i].lower() > clean_upper)
        .collect();
    match walked
        .iter()
        .copied()
        .max_by(|&a, &b| all[a].lower().total_cmp(&all[b].lower()).then(b.cmp(&a)))
    {
        Some(i) => (i, false),
        // Every set fell at least once (or tilted out): the one that failed least often (a
        // share of its measurements), the default set first and then the start set among
        // equals.
        None => {
            let rank = |c: &CandidateStats| {
                if c.is("default") {
                    0
                } else if c.is("start") {
                    1
                } else {
                    2
                }
            };
            let share = |c: &CandidateStats| (c.falls + c.tilted) as f64 / c.n.max(1) as f64;
            let i = (0..all.len())
                .min_by(|&a, &b| {
                    share(&all[a])
                        .total_cmp(&share(&all[b]))
                        .then(rank(&all[a]).cmp(&rank(&all[b])))
                })
                .unwrap_or(0);
            (i, true)
        }
    }
}

#[cfg(test)]
mod tests {
    //! The race's rules on scripted samples (the measurer is only passed through).
    use super::*;
    use crate::calibrate::{CalibrationOptions, measurer_for};
    use crate::event::VecSink;
    use crate::gait::WalkMode;
    use crate::robot::fake::FakeRobot;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn set(hf: f64) -> WalkParams {
        WalkParams::default().with(0, hf)
    }

    fn cand(label: &str, hf: f64) -> Candidate {
        Candidate {
            label: label.into(),
            params: set(hf),
        }
    }

    /// Races `cands` where set hf=x walks `speed(x)` with noise sd 0.008 and falls when
    /// `falls(x, k)` for its k-th measurement.
    fn race(
        cands: Vec<Candidate>,
        speed: &dyn Fn(f64) -> f64,
        falls: &dyn Fn(f64, usize) -> bool,
    ) -> (Confirmed, Vec<WalkParams>) {
        race_unsteady(cands, speed, falls, &|_, _| false, false)
    }

    /// The same, where set hf=x also tilts past the margin when `tilts(x, k)`.
    fn race_tilting(
        cands: Vec<Candidate>,
        speed: &dyn Fn(f64) -> f64,
        falls: &dyn Fn(f64, usize) -> bool,
        tilts: &dyn Fn(f64, usize) -> bool,
    ) -> (Confirmed, Vec<WalkParams>) {
        race_unsteady(cands, speed, falls, tilts, false)
    }

    /// The same, where set hf=x walks unsteadily when `unsteady(x, k)`: it loses its line if
    /// `loses_line`, else it tilts past the margin.
    fn race_unsteady(
        cands: Vec<Candidate>,
        speed: &dyn Fn(f64) -> f64,
        falls: &dyn Fn(f64, usize) -> bool,
        unsteady: &dyn Fn(f64, usize) -> bool,
        loses_line: bool,
    ) -> (Confirmed, Vec<WalkParams>) {
        let mut robot = FakeRobot::proportional(1.0);
        let spacing = robot.mark_spacing();
        let opts = CalibrationOptions::paper(WalkMode::Forward, 1, 1);
        let mut m = measurer_for(&mut robot, spacing, &opts);
        let mut rng = StdRng::seed_from_u64(7);
        let mut order = Vec::new();
        let out = confirm(
            &mut m,
            cands,
            &ConfirmConfig::default(),
            Scale {
                sd_floor: 0.005,
                indifference: 0.0,
                end_sd_max: [None; 2],
            },
            &|_| true,
            &mut VecSink::default(),
            &mut |_, p, _| {
                let k = order.iter().filter(|q| *q == p).count();
                order.push(*p);
                let hf = p.get(0);
                let fell = falls(hf, k);
                let s = if fell {
                    0.0
                } else {
                    speed(hf) + 0.008 * (rng.random_range(0.0..1.0) - 0.5) * 3.46
                };
                Ok(Sample {
                    score: s,
                    speeds: (s, s),
                    fell,
                    tilted: !fell && unsteady(hf, k) && !loses_line,
                    lost_line: !fell && unsteady(hf, k) && loses_line,
                })
            },
        )
        .unwrap();
        (out, order)
    }

    #[test]
    fn a_set_that_tilts_past_the_margin_once_stays_and_twice_leaves() {
        let speed = |hf: f64| if hf > 100.0 { 0.30 } else { 0.10 };
        let cands = || vec![cand("optimiser", 110.0), cand("default", 88.0)];
        let (once, _) = race_tilting(cands(), &speed, &|_, _| false, &|hf, k| {
            hf > 100.0 && k == 1
        });
        let w = once.winner();
        assert!(w.is("optimiser"), "{once:?}");
        assert_eq!(w.tilted, 1);
        assert!(w.n >= ConfirmConfig::default().min_chosen);
        let (twice, _) = race_tilting(cands(), &speed, &|_, _| false, &|hf, k| {
            hf > 100.0 && (k == 1 || k == 2)
        });
        let fast = twice.candidates.iter().find(|c| c.is("optimiser")).unwrap();
        assert_eq!(fast.dropped.as_deref(), Some("tilted"), "{twice:?}");
        assert!(twice.winner().is("default"));
    }

    #[test]
    fn a_set_that_tilted_once_or_lost_its_line_twice_loses_to_a_clean_set_it_is_not_clearly_ahead_of()
     {
        // Two sets 3 % apart (inside the race's confidence bounds), the faster tilting past
        // the margin once: the clean one is handed over. 17 % apart, the tilting one wins.
        // The same when the faster set lost its line in two measurements instead.
        for loses_line in [false, true] {
            for (gap, unsteady_wins) in [(0.01, false), (0.05, true)] {
                let speed = move |hf: f64| if hf > 100.0 { 0.30 + gap } else { 0.30 };
                let cands = vec![cand("optimiser", 110.0), cand("start", 95.0)];
                let strikes = |hf: f64, k: usize| hf > 100.0 && (k == 1 || (loses_line && k == 2));
                let (out, _) = race_unsteady(cands, &speed, &|_, _| false, &strikes, loses_line);
                let w = out.winner();
                assert_eq!(w.is("optimiser"), unsteady_wins, "gap {gap}: {out:?}");
                assert_eq!(w.lost_line, 2 * usize::from(loses_line && unsteady_wins));
            }
        }
    }

    #[test]
    fn a_set_that_lost_its_line_once_wins_on_its_speed() {
        // The faster set 3 % ahead lost its line in one measurement: a turnaround's, not the
        // set's; it is handed over.
        let speed = |hf: f64| if hf > 100.0 { 0.31 } else { 0.30 };
        let cands = vec![cand("optimiser", 110.0), cand("start", 95.0)];
        let once = |hf: f64, k: usize| hf > 100.0 && k == 1;
        let (out, _) = race_unsteady(cands, &speed, &|_, _| false, &once, true);
        let w = out.winner();
        assert!(w.is("optimiser"), "{out:?}");
        assert_eq!(w.lost_line, 1);
    }

    /// A stage-2-like race of two sets: "optimiser" (hf 110) scores -4e-4 and walks
    /// 0.197 and 0.235 m/s at its lower end by turns, "start" (hf 95) scores `gap` less and
    /// walks a steady 0.236 there; `end_sd_max` as given. Returns the outcome and its notes.
    fn race_meeting(gap: f64, end_sd_max: [Option<f64>; 2]) -> (Confirmed, Vec<String>) {
        let mut robot = FakeRobot::proportional(1.0);
        let spacing = robot.mark_spacing();
        let opts = CalibrationOptions::paper(WalkMode::Forward, 2, 1);
        let mut m = measurer_for(&mut robot, spacing, &opts);
        let mut sink = VecSink::default();
        let mut rng = StdRng::seed_from_u64(11);
        let mut k_opt = 0usize;
        let out = confirm(
            &mut m,
            vec![cand("optimiser", 110.0), cand("start", 95.0)],
            &ConfirmConfig::response(),
            Scale {
                sd_floor: 1e-5,
                indifference: 1e-4,
                end_sd_max,
            },
            &|_| true,
            &mut sink,
            &mut |_, p, _| {
                let noise = 8e-4 * (rng.random_range(0.0..1.0) - 0.5);
                let (score, lower) = if p.get(0) > 100.0 {
                    k_opt += 1;
                    (-4e-4 + noise, if k_opt % 2 == 0 { 0.197 } else { 0.235 })
                } else {
                    (-4e-4 - gap + noise, 0.236)
                };
                Ok(Sample {
                    score,
                    speeds: (lower + noise, 0.33),
                    fell: false,
                    tilted: false,
                    lost_line: false,
                })
            },
        )
        .unwrap();
        let notes = sink
            .0
            .iter()
            .filter_map(|(_, e)| match e {
                Event::Note { message } => Some(message.clone()),
                _ => None,
            })
            .collect();
        (out, notes)
    }

    #[test]
    fn a_set_whose_speed_scatters_where_the_next_set_meets_it_loses_to_a_steady_one_it_is_not_clearly_ahead_of()
     {
        // 2e-4 apart in energy (a race's noise): the steady start set is handed over when the
        // lower end is one a neighbor meets, and the note says why; the scattering set wins
        // when no end meets one, and when it is far ahead.
        let limit = [Some(0.005), None];
        let (out, notes) = race_meeting(2e-4, limit);
        assert!(out.winner().is("start"), "{out:?}");
        let erratic = out.candidates.iter().find(|c| c.is("optimiser")).unwrap();
        assert!(erratic.speeds_sd.0 > 0.015, "{erratic:?}");
        assert!(out.winner().speeds_sd.0 < 0.005);
        assert!(
            notes
                .iter()
                .any(|n| n.contains("scatters") && n.contains("lower end")),
            "{notes:?}"
        );
        let (free, notes) = race_meeting(2e-4, [None, None]);
        assert!(free.winner().is("optimiser"), "{free:?}");
        assert!(!notes.iter().any(|n| n.contains("scatters")));
        let (far, _) = race_meeting(3e-3, limit);
        assert!(far.winner().is("optimiser"), "{far:?}");
    }

    #[test]
    fn the_faster_set_wins_and_a_clear_loser_leaves_early() {
        let speed = |hf: f64| if hf > 100.0 { 0.33 } else { 0.23 };
        let (out, order) = race(
            vec![cand("optimiser", 110.0), cand("default", 88.0)],
            &speed,
            &|_, _| false,
        );
        assert_eq!(out.winner().label, "optimiser");
        assert!(!out.all_fell);
        let slow = order.iter().filter(|p| p.get(0) == 88.0).count();
        assert_eq!(slow, 2, "dropped after the first two rounds");
        assert!(out.winner().n >= ConfirmConfig::default().min_chosen);
        assert!((out.winner().mean - 0.33).abs() < 3.0 * out.winner().ci95);
    }

    #[test]
    fn a_set_that_falls_once_never_wins() {
        // The fastest set falls on its third measurement.
        let speed = |hf: f64| if hf > 100.0 { 0.36 } else { 0.30 };
        let (out, _) = race(
            vec![cand("optimiser", 110.0), cand("start", 95.0)],
            &speed,
            &|hf, k| hf > 100.0 && k == 2,
        );
        assert_eq!(out.winner().label, "start");
        let fast = &out.candidates[0];
        assert_eq!((fast.falls, fast.dropped.as_deref()), (1, Some("fell")));
    }

    #[test]
    fn when_every_set_falls_the_start_is_handed_back() {
        let (out, _) = race(
            vec![cand("optimiser", 110.0), cand("start", 95.0)],
            &|_| 0.3,
            &|_, _| true,
        );
        assert!(out.all_fell);
        assert_eq!(out.winner().label, "start");
    }

    #[test]
    fn when_every_set_falls_the_one_that_fell_least_is_handed_back() {
        // The optimizer's set falls every time; the default set falls once, on its second
        // measurement: every set is out, and the default set, with a share of falls of 1/2,
        // is handed back with the mean of its measurement that walked.
        let (out, _) = race(
            vec![cand("optimiser", 110.0), cand("default", 88.0)],
            &|_| 0.23,
            &|hf, k| hf > 100.0 || k == 1,
        );
        assert!(out.all_fell);
        assert_eq!(out.winner().label, "default");
        assert!(out.winner().mean.is_finite());
    }

    #[test]
    fn the_same_set_twice_is_raced_once_under_both_names() {
        let (out, order) = race(
            vec![
                cand("optimiser", 110.0),
                cand("best measured", 110.0),
                cand("start", 95.0),
            ],
            &|hf| if hf > 100.0 { 0.33 } else { 0.28 },
            &|_, _| false,
        );
        assert_eq!(out.candidates.len(), 2);
        assert_eq!(out.winner().label, "optimiser, best measured");
        assert_eq!(
            order.iter().filter(|p| p.get(0) == 110.0).count(),
            out.winner().n
        );
    }
}
