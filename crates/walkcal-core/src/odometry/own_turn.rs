//! The walk's own turn, measured from what the robot's camera sees.
//!
//! Asked to walk straight, a walk turns by itself (a sideways walk curls, a forward walk
//! drifts a little): the odometry model must predict that turn, or a localization filter
//! takes the curl for an error of the map. The heading loop that keeps the robot on its line
//! cancels the turn, and the turn the loop commands (`heading_hold`) was long taken for it;
//! but the loop's command acts through the walk's own turn gain, and its sideways corrections
//! change the walk they correct: on the simulated robot the loop's figure for the sideways
//! walk was 12-57 % off the open-loop truth at most speeds of three of four tables (default
//! set, 0.05-0.15 m/s: -0.26 to -0.29 rad/s against -0.19 to -0.22; a calibrated set: -0.03 to
//! -0.07 against -0.04 to -0.09), and within 20 % at most speeds of the fourth.
//!
//! The probe lets go of the heading. Right after a measurement of a sideways walk, on the
//! line and walking, the robot walks open loop at the row's speed with no turn commanded while
//! its camera reports the line's angle in its view (`line_seen`); the line turns in the view
//! by as much as the robot turns, the other way, so the least-squares slope of the angles is
//! minus the walk's turn. It walks legs out and back (the walk's turn changes sign with its
//! direction, and the robot stays about where it began, on its line): the first leg is the one
//! that turns the view against the angle it has, so that it sweeps across zero; each leg ends
//! when the view has swept out to [`VIEW_LIMIT_RAD`] on the side it is heading for (or after
//! [`MAX_LEG_S`]) and the next walks back, until [`WATCHED_S`] of walking has been watched or
//! [`MAX_LEGS`] legs are done, the last of them walking the view back to zero. The first
//! part of a leg is left out ([`skip_s`]: the walk still carries the heading loop's last
//! correction, or the reversal); a leg ends at once when the line leaves the view (an angle past
//! [`MAX_VIEW_RAD`], where the line runs out of the image, or no line for [`LOST_S`]).
//!
//! On the simulated robot (session 11's full-protocol profile on hard, the 20-speed adaptive
//! plan, seed 1, against `walkcal sim walk --open-loop --mode lateral --speed V --seconds 20`,
//! seeds 101-104) the probes put the calibrated sideways set's turn within 20 % of the truth
//! at 17 of 17 speeds (at most 17 % off; the heading loop's figure: 4 of 17), the default
//! set's at 15 of 17 (the heading loop's: 3 of 17). The two left out are where the default set
//! walks at the edge of what it can (0.16 and 0.19 m/s asked, 23 and 43 % off): a second or
//! two after a change of command it turns up to 25 % more than it does later, and a probe
//! sees no longer than the line stays in view. That excess is the probes' weakness: on the
//! TUI-default profile's calibrated sideways set they read 8-31 % high (13 of 19 speeds within
//! 20 %), where the heading loop's figure happens to be within 20 % at 16 of 19 (the default
//! set there: probes 14 of 18, heading loop 2 of 18; `bench/reports/s13-own-turn.json`).
//! They cost robot time: 40-47 probes of 7-9 s in a 20-speed adaptive plan (13-20 % of it),
//! and the measurement after a probe now and then loses the line (2-5 of about 150). What a
//! probe misses by is mostly the walk, not the camera, so a sideways row's figure is a line
//! fitted to its probes and its neighbours' ([`smoothed`] has the measurements). Leaving out
//! more of each leg (1.25 s instead of 0.8-1.2: the default set's turn after a reversal is
//! back to its long-run rate after 1.0 s at 0.10-0.19 m/s and 1.25 s at 0.21, on the
//! simulator's truth) was tried in session 29 and is not kept: the full-protocol profile's
//! default table then put 10 of 20 rows within, against 15 of 19.
//!
//! A forward walk is probed too ([`probe_forward`]), on one leg straight on (a forward walk
//! cannot walk back the way it came), and only with line ahead for it, which the measurer
//! knows from the marks a pass crosses. Its heading loop's figure is further from the truth
//! than a sideways walk's: on the corrected simulator (session 24) the loop commands a mean
//! turn of up to 0.05 rad/s to hold a line that the walk, left alone, leaves at -0.003 to
//! +0.006 rad/s (its corrections change the walk: a sideways correction of 1.5 cm/s turns the
//! default set at 0.3 m/s by 0.05 rad/s). One probe sees a few seconds of a walk that hardly
//! turns and misses its long-run turn by about 0.01 rad/s, so a forward table probes each row
//! once and each row takes the median of the probes of the rows that walk the same set
//! ([`pooled`]; up to session 24, of up to 5 rows either side). In session 24, with the 5
//! rows, against `sim walk --open-loop` (seeds 101-110: the walk's turn differs from robot to
//! robot by 0.002-0.015 rad/s, and three seeds' mean was up to 0.008 off ten's) on the
//! TUI-default and the full-protocol profiles of hard, seed 1
//! (`bench/reports/s24-forward-own-turn.json`): within 20 % or 0.005 rad/s at 18, 17, 20 and
//! 13 of 20 rows (calibrated and default walk, TUI path then full; the loop's figure at 6, 4,
//! 6, 6), RMS error 0.0037, 0.0034, 0.0029, 0.0046 rad/s against the loop's 0.0187, 0.0149,
//! 0.0140, 0.0132. The misses were mostly the slowest rows (0.05-0.12 m/s, 0.004-0.010 rad/s
//! off), whose probes saw 0.3 m of walking; so a slow walk's leg now walks 1.2 m, up to 15 s
//! ([`forward_longest_leg_s`]), and a row pools its whole set. Sampled again (session 25,
//! `bench/reports/s25-forward-own-turn.json`): within at 11, 20, 20 and 19 of 20 rows, RMS
//! 0.0070, 0.0012, 0.0021, 0.0036 rad/s; the rows below 0.125 m/s 0.0034, 0.0008, 0.0018,
//! 0.0031 (0.0049, 0.0057, 0.0035, 0.0064 before). The faster rows' probes were the weak part
//! then: the TUI-default profile's calibrated fast set read 0.010-0.016 rad/s high in
//! sessions 25, 27 and 29 (11 of 20 rows within). On the simulator's true heading the reason
//! is the walk, not the camera: after a turnaround a fast set keeps a turn of its own,
//! different from robot to robot, for many seconds (0.018 rad/s sd over 0.8-8 s of a leg at
//! 0.25 m/s). So since session 30 a forward probe waits for its longest leg (up to 2.4 m of
//! walking, or most of a pass on a short line), stops the robot, lets it stand
//! ([`FORWARD_STAND_S`]) and walks the leg from standing, as a localization run and the
//! open-loop truth begin. Sampled again with it (the session-29 TUI-default and full-protocol
//! profiles of hard, seed 1; truth `sim walk --open-loop`, seeds 101-110;
//! `bench/reports/s30-forward-own-turn.json`): within at 20, 20, 20 and 19 of 20 rows (11, 20,
//! 20, 19 before), RMS 0.0022, 0.0018, 0.0016, 0.0015 rad/s (0.0088, 0.0024, 0.0021, 0.0036);
//! the row still out is the full-protocol default set's at 0.288 m/s, whose truth (+0.0058)
//! stands out from its neighbours' (+0.0013, +0.0010), as it did in sessions 24-25. The
//! probes cost 9-15 % more robot time than before (a forward table 2370 against 2176 s on the
//! TUI-default calibrated walk): a probe takes 17-40 s, most of it following the line to the
//! start of a pass.

use crate::calibrate::measurer::Measurer;
use crate::event::{Event, EventSink};
use crate::gait::{BodyVelocity, WalkMode};
use crate::robot::{RobotError, RobotEventKind, WalkCommand};

/// Probes per row of the table (the first measurements of each row are followed by one).
pub const PROBES_PER_ROW: usize = 2;

/// Two probes of a row that differ by more than this fraction of their mean turn ask for
/// more (up to twice [`PROBES_PER_ROW`], as the row's measurements allow).
pub const DISAGREE_FRAC: f64 = 0.2;

/// ... or by more than this, rad/s, whichever is larger (a walk that hardly turns).
pub const DISAGREE_MIN_RADPS: f64 = 0.01;

/// Whether a row wants another probe: fewer than `wanted` have given a turn, or they
/// disagree (see [`DISAGREE_FRAC`]); never after `2 * wanted` tries.
pub fn wants_another(probes: &[f64], tries: usize, wanted: usize) -> bool {
    if wanted == 0 || tries >= 2 * wanted {
        return false;
    }
    if probes.len() < wanted {
        return true;
    }
    let (lo, hi) = probes
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &p| {
            (lo.min(p), hi.max(p))
        });
    let mean = probes.iter().sum::<f64>() / probes.len() as f64;
    hi - lo > (DISAGREE_FRAC * mean.abs()).max(DISAGREE_MIN_RADPS)
}

/// A row's turn from its probes and their standard deviation: the mean of one or two, the
/// median of more (one probe thrown off by the gait does not move it).
pub fn combine(probes: &[f64]) -> (f64, f64) {
    let (mean, sd) = super::mean_stdev(probes);
    match crate::measure::median(probes) {
        Some(median) if probes.len() >= 3 => (median, sd),
        _ => (mean, sd),
    }
}

/// A sweeping leg ends when the line's angle in the view has swept out to this on the side
/// it is heading for, rad: the camera sees the line whole up to about there, and the
/// reversal's own swing carries the view a little further.
pub const VIEW_LIMIT_RAD: f64 = 0.25;

/// A line seen at a larger angle than this (after the start a leg leaves out) ends the leg at
/// once, rad: the line runs out of the image and its fit is cut.
pub const MAX_VIEW_RAD: f64 = 0.35;

/// The last sideways leg walks the view back to within this of zero, rad, so that the robot
/// faces along its line again when the probe ends.
pub const RETURN_RAD: f64 = 0.05;

/// The longest leg, s.
pub const MAX_LEG_S: f64 = 4.0;

/// Sideways legs walked at most, the return leg included.
pub const MAX_LEGS: usize = 3;

/// Sideways legs sweep until this much walking has been watched (after the skips), s; then
/// one leg returns.
pub const WATCHED_S: f64 = 4.0;

/// The start of a leg left out, s (the walk still carries the heading loop's last
/// correction, or the reversal): at least this ...
pub const SKIP_S: f64 = 0.8;

/// ... and up to this for a walk that turns slowly, whose legs are long, s.
pub const LONG_SKIP_S: f64 = 1.2;

/// The part of a leg that is left out, as long as it lies between [`SKIP_S`] and
/// [`LONG_SKIP_S`].
pub const SKIP_FRAC: f64 = 0.35;

/// The start of a leg left out, s: [`SKIP_FRAC`] of the leg the heading loop's figure for the
/// turn (rad/s) lets the view sweep (from one [`VIEW_LIMIT_RAD`] to the other, at most
/// [`MAX_LEG_S`]), between [`SKIP_S`] and [`LONG_SKIP_S`].
pub fn skip_s(guess_radps: f64) -> f64 {
    let leg = (2.0 * VIEW_LIMIT_RAD / guess_radps.abs().max(1e-6)).min(MAX_LEG_S);
    (SKIP_FRAC * leg).clamp(SKIP_S, LONG_SKIP_S)
}

/// No line for this long ends the leg, s.
pub const LOST_S: f64 = 0.6;

/// After its legs a probe hands the robot back to its line follower at this speed at most,
/// m/s ...
pub const REJOIN_MPS: f64 = 0.06;

/// ... until it has followed the line this long without losing it, s ...
pub const REJOIN_S: f64 = 1.5;

/// ... or for this long, s.
pub const REJOIN_MAX_S: f64 = 6.0;

/// Line angles a leg needs to count.
const MIN_SAMPLES: usize = 4;

/// How long the robot is advanced at a time, s.
const TICK_S: f64 = 0.1;

/// The direction of a probe's first leg (+1: the positive direction): the one that turns the
/// view against the angle it has now, so that it sweeps across zero. `guess_radps` is the
/// heading loop's figure for the walk's turn (for the positive direction); walking in
/// direction s the view turns at -s * turn.
pub fn first_direction(guess_radps: f64, angle_rad: f64) -> f64 {
    if guess_radps * angle_rad < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// What a leg is walked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LegKind {
    /// Sweep the view out to [`VIEW_LIMIT_RAD`].
    Sweep,
    /// Walk the view back to zero (the last leg).
    Return,
}

/// One leg of a probe: its direction, what it is for, and the line angles it saw (after its
/// start, [`skip_s`]).
#[derive(Debug, Clone)]
pub struct Leg {
    /// +1: the mode's positive direction.
    pub dir: f64,
    /// What it is walked for.
    pub kind: LegKind,
    /// When it began, robot s.
    pub start_s: f64,
    /// The heading loop's figure for the walk's turn (positive direction), rad/s.
    guess_radps: f64,
    /// (robot s, angle rad) of the line seen after the skip.
    pub pts: Vec<(f64, f64)>,
    /// The first angle seen in the leg, rad.
    first_rad: Option<f64>,
    /// Its start left out, s.
    skip_s: f64,
    /// The longest it walks, s.
    max_s: f64,
}

impl Leg {
    /// A leg starting at `start_s`.
    pub fn new(dir: f64, kind: LegKind, start_s: f64, guess_radps: f64) -> Self {
        Self {
            dir,
            kind,
            start_s,
            guess_radps,
            pts: Vec::new(),
            first_rad: None,
            skip_s: skip_s(guess_radps),
            max_s: MAX_LEG_S,
        }
    }

    /// Which way the view is turning in this leg (+1: the angle grows): as seen, once it has
    /// moved 0.02 rad, else by the heading loop's figure.
    fn heading(&self, angle_rad: f64) -> f64 {
        let moved = self.first_rad.map_or(0.0, |f| angle_rad - f);
        if moved.abs() > 0.02 {
            moved.signum()
        } else {
            let h = -self.dir * self.guess_radps;
            if h == 0.0 { 0.0 } else { h.signum() }
        }
    }

    /// Takes the line's angle seen at `t_s`; true when the leg is over.
    pub fn see(&mut self, t_s: f64, angle_rad: f64) -> bool {
        self.first_rad.get_or_insert(angle_rad);
        let heading = self.heading(angle_rad);
        if self.kind == LegKind::Return && angle_rad * heading >= -RETURN_RAD {
            return true;
        }
        if t_s - self.start_s < self.skip_s {
            return false;
        }
        if angle_rad.abs() > MAX_VIEW_RAD {
            return true;
        }
        self.pts.push((t_s, angle_rad));
        self.kind == LegKind::Sweep && angle_rad * heading >= VIEW_LIMIT_RAD
    }

    /// The leg has walked its longest ([`MAX_LEG_S`] unless its probe says otherwise).
    pub fn timed_out(&self, t_s: f64) -> bool {
        t_s - self.start_s >= self.max_s - 1e-9
    }

    /// Walking watched in it, s.
    pub fn watched_s(&self) -> f64 {
        match (self.pts.first(), self.pts.last()) {
            (Some(a), Some(b)) => b.0 - a.0,
            _ => 0.0,
        }
    }
}

/// The least-squares slope of `pts` (t, y); None for fewer than [`MIN_SAMPLES`] points or
/// less than half a second of them.
pub fn slope(pts: &[(f64, f64)]) -> Option<f64> {
    if pts.len() < MIN_SAMPLES {
        return None;
    }
    let n = pts.len() as f64;
    let mt = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let stt: f64 = pts.iter().map(|p| (p.0 - mt).powi(2)).sum();
    let sty: f64 = pts.iter().map(|p| (p.0 - mt) * (p.1 - my)).sum();
    let span = pts[pts.len() - 1].0 - pts[0].0;
    (span >= 0.5 && stt > 0.0).then(|| sty / stt)
}

/// The walk's turn from the legs' line angles: each leg walked in direction s saw the view
/// turn at -s * turn; legs are weighted by their angles. None if no leg has enough. Also
/// the number of angles used.
pub fn turn_from_legs(legs: &[Leg]) -> Option<(f64, usize)> {
    let mut sum = 0.0;
    let mut n = 0;
    for leg in legs {
        if let Some(s) = slope(&leg.pts) {
            sum += -s * leg.dir * leg.pts.len() as f64;
            n += leg.pts.len();
        }
    }
    (n > 0).then(|| (sum / n as f64, n))
}

/// Probes the own turn of the sideways walk just measured at `requested` (the robot is on its
/// line, walking, with the row's set): see the module. `guess_radps` is the measurement's heading
/// loop figure. Returns the turn (rad/s, for the positive direction) or None (a robot that
/// reports no line, too little of it seen, a fall or a stumble); the probe is logged as
/// [`Event::OwnTurnProbed`] and its robot time charged to the measurer.
pub(crate) fn probe(
    m: &mut Measurer,
    requested: f64,
    guess_radps: f64,
    sink: &mut dyn EventSink,
) -> Result<Option<f64>, RobotError> {
    let Some(mut angle) = m.last_line_angle_rad() else {
        return Ok(None);
    };
    if m.mode() != WalkMode::Lateral {
        return Ok(None);
    }
    let t0 = m.robot_mut().time_s();
    let mut legs: Vec<Leg> = Vec::new();
    let mut failed = false;
    let mut dir = first_direction(guess_radps, angle);
    let mut watched = 0.0;
    'legs: loop {
        let kind = if watched >= WATCHED_S || legs.len() + 1 >= MAX_LEGS {
            LegKind::Return
        } else {
            LegKind::Sweep
        };
        if kind == LegKind::Return && angle.abs() <= RETURN_RAD {
            break;
        }
        let v = BodyVelocity {
            lateral_mps: dir * requested,
            ..Default::default()
        };
        m.robot_mut().walk(WalkCommand::Velocity(v))?;
        let mut leg = Leg::new(dir, kind, m.robot_time_s(), guess_radps);
        if walk_leg(m, &mut leg, &mut angle, sink)? {
            failed = true;
            break 'legs;
        }
        watched += leg.watched_s();
        legs.push(leg);
        if kind == LegKind::Return {
            break;
        }
        dir = -dir;
    }
    if !failed {
        rejoin(m, requested)?;
    }
    Ok(logged(m, t0, requested, &legs, failed, sink))
}

/// Probes per row of a forward table: one (a forward probe costs a wait for line ahead, and
/// its figure is pooled over the rows of its set, [`pooled`]).
pub const FORWARD_PROBES_PER_ROW: usize = 1;

/// Each forward row's own turn from the probes of every row that walks the same set (rows
/// in order of speed, `sets[i]` naming row i's set): their median, their sample standard
/// deviation and how many there were; None for a row whose set has no probe. One forward
/// probe sees a few seconds of a walk that hardly turns and reads its turn to about 0.01-0.03
/// rad/s (the walk's own turn wanders that much from one few seconds to the next), far more
/// than the turn changes with speed (the open-loop truths of one set's rows differ by at most
/// 0.007 rad/s on the simulated robot), so the rows of a set lend each other their probes:
/// what a table can measure is the set's turn. Until session 25 a row pooled the probes of 5
/// rows either side; over eight forward tables (the TUI-default and full-protocol profiles of
/// hard, calibrated and default walk, sampled in sessions 24 and 25, against `sim walk
/// --open-loop`, seeds 101-110) the median over the whole set put 147 of 160 rows within
/// max(20 %, 0.005 rad/s) of the truth, over 5 either side 133 (8 either side 141, 10: 146,
/// 12 or 15: 148), with each table's own probes.
pub fn pooled(probes: &[Vec<f64>], sets: &[usize]) -> Vec<Option<(f64, f64, usize)>> {
    // Each set's probes, gathered once.
    let mut by_set: std::collections::BTreeMap<Option<&usize>, Vec<f64>> = Default::default();
    for (i, p) in probes.iter().enumerate() {
        by_set.entry(sets.get(i)).or_default().extend(p);
    }
    let figure = |same: &Vec<f64>| {
        let median = crate::measure::median(same)?;
        let (_, sd) = super::mean_stdev(same);
        Some((median, sd, same.len()))
    };
    let figures: std::collections::BTreeMap<_, _> = by_set
        .iter()
        .map(|(set, same)| (*set, figure(same)))
        .collect();
    (0..probes.len()).map(|i| figures[&sets.get(i)]).collect()
}

/// Each sideways row's own turn from a straight line fitted (least squares over speed) to its
/// probes and those of the nearest probed rows either side that walk the same set (rows in
/// order of speed, `speeds[i]` row i's request, `sets[i]` naming its set): the line's value at
/// the row's speed, and how many probes it was fitted to; None for a row without probes or
/// without a probed neighbour of its set on both sides (a set's first and last rows keep
/// their own). A probe reads the turn of the few seconds it watches well (session 29, on
/// hard, the full protocol's lateral profile, seed 1, with the simulator's true heading over
/// the same stretches beside each of 54 probes: 0.0006 rad/s off at the median, 46 within
/// 0.002, one 0.013 off, RMS 0.0021), but over a few seconds the walk's turn wanders about
/// its long-run value by about 0.006 rad/s: the two probes at 0.110 m/s saw the calibrated
/// set turn 0.023 and 0.019 rad/s, where it turns 0.012 over 20 s of open-loop walking, and
/// those at 0.120 m/s 0.015 and 0.012 where it turns 0.020. Within a set the turn changes
/// smoothly with speed, so neighbouring rows lend each other their probes without flattening
/// that change. Over the lateral tables of the
/// TUI-default and full-protocol profiles of hard (seed 1, calibrated and default walk,
/// against `sim walk --open-loop`, seeds 101-103), a row's own probes put 17, 15, 18 and 17
/// of 20, 19, 20 and 19 rows within max(20 %, 0.005 rad/s) of the truth, the fit 20, 16, 20
/// and 18 (the rows still out are the default set's at 0.19-0.22 m/s, the edge of what it
/// walks, where the truth itself differs from robot to robot by 0.013 rad/s, a quarter of it).
pub fn smoothed(speeds: &[f64], probes: &[Vec<f64>], sets: &[usize]) -> Vec<Option<(f64, usize)>> {
    (0..probes.len())
        .map(|i| {
            if probes[i].is_empty() {
                return None;
            }
            let same: Vec<usize> = (0..probes.len())
                .filter(|&j| sets.get(j) == sets.get(i) && !probes[j].is_empty())
                .collect();
            let pos = same.iter().position(|&j| j == i)?;
            if pos == 0 || pos + 1 >= same.len() {
                return None;
            }
            let pts: Vec<(f64, f64)> = same[pos - 1..=pos + 1]
                .iter()
                .flat_map(|&j| probes[j].iter().map(move |&p| (speeds[j], p)))
                .collect();
            let n = pts.len() as f64;
            let mv = pts.iter().map(|p| p.0).sum::<f64>() / n;
            let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
            let sxx: f64 = pts.iter().map(|p| (p.0 - mv).powi(2)).sum();
            let sxy: f64 = pts.iter().map(|p| (p.0 - mv) * (p.1 - my)).sum();
            (sxx > 0.0).then(|| (my + sxy / sxx * (speeds[i] - mv), pts.len()))
        })
        .collect()
}

/// A forward probe's open-loop leg lasts at most this long, s ...
pub const FORWARD_LEG_S: f64 = 6.0;

/// ... or as long as the walk takes for this distance, m, if that is longer ... (session 30:
/// 1.2 m before; from standing, the true turn of a fast set's leg scattered over robots by
/// 0.0075 / 0.009 rad/s over 7 s at 0.25 / 0.3 m/s against 0.021 / 0.013 over 3 s, see
/// [`FORWARD_STAND_S`]).
pub const FORWARD_LEG_M: f64 = 2.4;

/// ... up to this, s. A slow walk's probe needs the longer look: on the simulated robot (the
/// default set on hard, seeds 101-110, a leg after 10 s of following the line) a 6-s leg at
/// 0.05 and 0.1 m/s missed the 20-s open-loop turn from standing by 0.0078 / 0.0077 rad/s RMS
/// (its observable alone, against the true turn over the same leg: 0.0061 / 0.0043), a 15-s
/// leg by 0.0036 / 0.0035 (0.0026 / 0.0012); at 0.15 and 0.2 m/s a longer leg changed nothing
/// (6 s: 0.0033 / 0.0102, 10 and 9 s: 0.0040 / 0.0104).
pub const FORWARD_LONG_LEG_S: f64 = 15.0;

/// The longest a forward probe's leg is at `speed_mps`, s: [`FORWARD_LEG_M`] of walking,
/// between [`FORWARD_LEG_S`] and [`FORWARD_LONG_LEG_S`].
pub fn forward_longest_leg_s(speed_mps: f64) -> f64 {
    (FORWARD_LEG_M / speed_mps.max(1e-3)).clamp(FORWARD_LEG_S, FORWARD_LONG_LEG_S)
}

/// ... and is walked only with room for this much of it watched after its start
/// ([`FORWARD_SKIP_S`] left out), s: a shorter look at a walk that hardly turns says nothing.
pub const FORWARD_MIN_WATCH_S: f64 = 2.5;

/// Before its leg a forward probe stops the robot and lets it stand this long, s, and the
/// leg walks from standing. On the line follower's walk a fast set keeps for many seconds
/// whatever turn its last turnaround left it with: on the simulated robot (the TUI-default
/// profile's fast set on hard, fresh robots 101-108, session 30; true heading) its turn
/// 0.8-8 s into an open-loop leg begun 2 s after a turnaround scattered by 0.018 rad/s (sd)
/// at 0.25 m/s and 0.011 at 0.3, and still by 0.012 / 0.008 over 0.8-12 s; stood for 2 s
/// first and walked from standing (as a localization run and the open-loop truth begin),
/// by 0.0075 / 0.008 over 2-9 s. A table's forward probes are single short looks pooled over
/// a set ([`pooled`]): that scatter is what their median misses by.
pub const FORWARD_STAND_S: f64 = 2.0;

/// How much of a forward leg from standing is left out, s: the walk's start from the stance
/// (the open-loop truth, `walkcal sim walk --open-loop`, leaves out 2 s as well).
pub const FORWARD_SKIP_S: f64 = 2.0;

/// The leg stops this far, m, before where the line follower would see the end of the line
/// (the robot, walking open loop, does not turn around by itself).
pub const FORWARD_END_MARGIN_M: f64 = 0.4;

/// The leg starts from a robot facing along its line: the line's angle in view within this,
/// rad (walking open loop from a heading off the line, the line would leave the view).
pub const FORWARD_START_RAD: f64 = 0.06;

/// The probe follows its line for at most this long, s, waiting for a pass with room for
/// the leg (after a turnaround) and a robot facing along its line; then it gives up ...
pub const FORWARD_WAIT_MAX_S: f64 = 45.0;

/// ... or for a whole pass at the row's speed and this much more, s, if that is shorter
/// (the turnaround and the settling after it): by then a new pass has begun with the whole
/// line ahead, and a robot that has not found room in it will not.
pub const FORWARD_WAIT_SLACK_S: f64 = 10.0;

/// How long a forward probe waits for room at `speed_mps` on a line whose whole pass is
/// `whole_pass_m` long (None: not known).
pub fn forward_wait_s(whole_pass_m: Option<f64>, speed_mps: f64) -> f64 {
    whole_pass_m.map_or(FORWARD_WAIT_MAX_S, |l| {
        (l / speed_mps.max(1e-3) + FORWARD_WAIT_SLACK_S).min(FORWARD_WAIT_MAX_S)
    })
}

/// How long an open-loop forward leg can be with `ahead_m` of line ahead at `speed_mps`:
/// up to [`forward_longest_leg_s`], ending [`FORWARD_END_MARGIN_M`] before the end; None when
/// that leaves less than [`FORWARD_MIN_WATCH_S`] watched.
pub fn forward_leg_s(ahead_m: f64, speed_mps: f64) -> Option<f64> {
    let leg = ((ahead_m - FORWARD_END_MARGIN_M) / speed_mps.max(1e-3))
        .min(forward_longest_leg_s(speed_mps));
    (leg - FORWARD_SKIP_S >= FORWARD_MIN_WATCH_S).then_some(leg)
}

/// Whether a forward leg of `leg_s` is as long as a probe waits for: its longest at
/// `speed_mps`, or (a fast walk on a short line) all a whole pass of `whole_pass_m` leaves
/// room for, less 10 % (where along the pass the marks put the robot is known to a mark).
/// Unknown pass: any leg that fits.
pub fn forward_leg_long_enough(leg_s: f64, speed_mps: f64, whole_pass_m: Option<f64>) -> bool {
    let longest = forward_longest_leg_s(speed_mps);
    let room = whole_pass_m.map_or(0.0, |l| {
        0.9 * (l - FORWARD_END_MARGIN_M) / speed_mps.max(1e-3)
    });
    leg_s >= longest.min(room)
}

/// Probes the own turn of the forward walk just measured at `requested` (the robot is on its
/// line, walking, with the row's set; it walked `speed_mps` by the measurement). The heading
/// loop's figure is no measure of a forward walk's turn: its corrections change the walk
/// they correct (on the simulated robot the loop needs a mean turn of 0.03-0.05 rad/s at
/// 0.3 m/s to hold a line that the walk, left alone, leaves at 0.002 rad/s; a sideways
/// correction of 1.5 cm/s turns the forward walk by 0.02-0.05 rad/s). So the probe walks
/// straight on, open loop, and the camera watches the line's angle as for a sideways walk, on
/// one leg: a forward walk cannot go back the way it came. It needs line ahead: it follows
/// the line (with the row's set, at its speed) until the pass has room for the leg
/// ([`forward_leg_s`], from the marks the pass has crossed against a whole pass's) and the
/// robot faces along its line ([`FORWARD_START_RAD`]), at most [`forward_wait_s`]; then
/// it stops the robot ([`FORWARD_STAND_S`]), walks the leg from standing, leaves out its
/// start ([`FORWARD_SKIP_S`]), and hands the robot back to its line follower. Returns the
/// turn (rad/s) or None, as [`probe`] does; logged the same way.
pub(crate) fn probe_forward(
    m: &mut Measurer,
    requested: f64,
    speed_mps: f64,
    sink: &mut dyn EventSink,
) -> Result<Option<f64>, RobotError> {
    let Some(mut angle) = m.last_line_angle_rad() else {
        return Ok(None);
    };
    if m.mode() != WalkMode::Forward || speed_mps <= 0.0 {
        return Ok(None);
    }
    let t0 = m.robot_time_s();
    let mut failed = false;
    // Follow the line until there is room for the leg, facing along the line.
    let mut leg_s = None;
    let wait_s = forward_wait_s(m.whole_pass_m(), speed_mps);
    while m.robot_time_s() - t0 < wait_s {
        leg_s = m
            .line_ahead_m()
            .and_then(|a| forward_leg_s(a, speed_mps))
            .filter(|&l| forward_leg_long_enough(l, speed_mps, m.whole_pass_m()))
            .filter(|_| angle.abs() <= FORWARD_START_RAD);
        if leg_s.is_some() {
            break;
        }
        failed = watch_tick(m, &mut angle, sink)?;
        if failed {
            break;
        }
    }
    let mut legs = Vec::new();
    if leg_s.is_some() && !failed {
        failed = stand(m, &mut angle, sink)?;
    }
    if let (Some(leg_s), false) = (leg_s, failed) {
        m.robot_mut().walk(WalkCommand::Velocity(BodyVelocity {
            forward_mps: requested,
            ..Default::default()
        }))?;
        let mut leg = Leg::new(1.0, LegKind::Sweep, m.robot_time_s(), 0.0);
        leg.skip_s = FORWARD_SKIP_S;
        leg.max_s = leg_s;
        failed = walk_leg(m, &mut leg, &mut angle, sink)?;
        if !failed {
            m.walked_without_marks(speed_mps * (m.robot_time_s() - leg.start_s));
            m.robot_mut().walk(WalkCommand::FollowLine {
                mode: WalkMode::Forward,
                speed: requested,
            })?;
        }
        legs.push(leg);
    }
    Ok(logged(m, t0, requested, &legs, failed, sink))
}

/// Stops the robot where it is and lets it stand [`FORWARD_STAND_S`], keeping the line's last
/// angle in `angle`; true when a fault ended it ([`outside_fault`]).
fn stand(m: &mut Measurer, angle: &mut f64, sink: &mut dyn EventSink) -> Result<bool, RobotError> {
    m.robot_mut().stop()?;
    let t0 = m.robot_time_s();
    while m.robot_time_s() - t0 < FORWARD_STAND_S - 1e-9 {
        if watch_tick(m, angle, sink)? {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Advances the robot one [`TICK_S`] as it walks or stands, keeping the line's last angle in
/// `angle` and taking in every other event ([`outside_fault`]); true when one was a fault.
fn watch_tick(
    m: &mut Measurer,
    angle: &mut f64,
    sink: &mut dyn EventSink,
) -> Result<bool, RobotError> {
    let mut failed = false;
    for e in m.advance(TICK_S)? {
        match e.kind {
            RobotEventKind::LineSeen { angle_rad, .. } => *angle = angle_rad,
            kind => failed |= outside_fault(m, e.t_s, kind, sink)?,
        }
    }
    Ok(failed)
}

/// The end of a probe that began at robot time `t0`: its robot time charged to the
/// measurer, its turn from `legs` (none if it `failed`) logged as [`Event::OwnTurnProbed`]
/// and returned.
fn logged(
    m: &mut Measurer,
    t0: f64,
    requested: f64,
    legs: &[Leg],
    failed: bool,
    sink: &mut dyn EventSink,
) -> Option<f64> {
    let took = m.robot_time_s() - t0;
    m.robot_seconds_used += took;
    let found = if failed { None } else { turn_from_legs(legs) };
    sink.emit(
        m.robot_time_s(),
        &Event::OwnTurnProbed {
            requested,
            turn_radps: found.map(|f| f.0),
            samples: found.map_or(0, |f| f.1),
            robot_seconds: took,
        },
    );
    found.map(|f| f.0)
}

/// Walks `leg` (its walk commanded) until it is over ([`Leg::see`]), has walked its longest
/// ([`Leg::timed_out`]), or the line has not been seen for [`LOST_S`], keeping the line's
/// last angle in `angle`; true when a fault or a stumble ended it ([`outside_fault`]).
fn walk_leg(
    m: &mut Measurer,
    leg: &mut Leg,
    angle: &mut f64,
    sink: &mut dyn EventSink,
) -> Result<bool, RobotError> {
    let mut last_seen = leg.start_s;
    while !leg.timed_out(m.robot_time_s()) {
        for e in m.advance(TICK_S)? {
            match e.kind {
                RobotEventKind::LineSeen { angle_rad, .. } => {
                    last_seen = e.t_s;
                    *angle = angle_rad;
                    if leg.see(e.t_s, angle_rad) {
                        return Ok(false);
                    }
                }
                kind => {
                    if outside_fault(m, e.t_s, kind, sink)? {
                        return Ok(true);
                    }
                }
            }
        }
        if m.robot_time_s() - last_seen > LOST_S {
            break;
        }
    }
    Ok(false)
}

/// What a probe takes in of an event that is not the line's angle: a fault (the robot fell
/// or lost its line: it is picked up) or a stumble ends the probe (true); a link note is
/// logged.
fn outside_fault(
    m: &mut Measurer,
    t_s: f64,
    kind: RobotEventKind,
    sink: &mut dyn EventSink,
) -> Result<bool, RobotError> {
    match kind {
        RobotEventKind::Fault { message } => {
            sink.emit(t_s, &Event::Note { message });
            m.pick_up(sink)?;
            Ok(true)
        }
        RobotEventKind::Stumbled { tilt_rad } => {
            m.stumbled_outside(t_s, tilt_rad, sink)?;
            Ok(true)
        }
        RobotEventKind::Link { message } => {
            sink.emit(
                t_s,
                &Event::Note {
                    message: format!("robot link: {message}"),
                },
            );
            Ok(false)
        }
        _ => Ok(false),
    }
}

/// Hands the robot back to its line follower, slowly: the follower walks it back onto the
/// line (the sideways walk drifts forward or back a little, and with no follower to correct
/// it the probe leaves the robot a few centimetres off its line) at [`REJOIN_MPS`] until it
/// has followed the line for [`REJOIN_S`] without losing it, at most [`REJOIN_MAX_S`]; the
/// next measurement then goes on from a robot on its line.
fn rejoin(m: &mut Measurer, requested: f64) -> Result<(), RobotError> {
    m.robot_mut().walk(WalkCommand::FollowLine {
        mode: WalkMode::Lateral,
        speed: requested.min(REJOIN_MPS),
    })?;
    let start = m.robot_time_s();
    let mut steady_since = start;
    while m.robot_time_s() - start < REJOIN_MAX_S && m.robot_time_s() - steady_since < REJOIN_S {
        for e in m.advance(TICK_S)? {
            if let RobotEventKind::Pass { change } = e.kind
                && change != crate::robot::PassChange::Resumed
            {
                steady_since = e.t_s;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    //! A probe's plan turns the view across the line's direction, and its estimate is the
    //! turn that moved the angles, whichever way each leg walked.
    use super::*;

    #[test]
    fn a_sweep_ends_where_the_view_has_swept_out_and_the_return_near_zero() {
        // A walk that turns right (-) seen with the line at +0.1 rad: walking the positive
        // way the view turns at +0.2 rad/s, away from zero; the probe walks the other way
        // first.
        assert_eq!(first_direction(-0.2, 0.1), -1.0);
        assert_eq!(first_direction(-0.2, -0.1), 1.0);
        // The view turns at -0.2 rad/s from +0.1: the skip is left out, the sweep ends at
        // -VIEW_LIMIT_RAD.
        let mut leg = Leg::new(-1.0, LegKind::Sweep, 0.0, -0.2);
        let mut ended = None;
        for k in 0..40 {
            let t = k as f64 / 6.0;
            if leg.see(t, 0.1 - 0.2 * t) {
                ended = Some(t);
                break;
            }
        }
        let t_end = ended.expect("the sweep ends");
        assert!((0.1 - 0.2 * t_end + VIEW_LIMIT_RAD).abs() < 0.04, "{t_end}");
        assert!(leg.pts.iter().all(|p| p.0 >= SKIP_S));
        // Slow turns have long legs and leave more of their start out.
        assert_eq!(skip_s(-0.3), SKIP_S);
        assert_eq!(skip_s(-0.01), LONG_SKIP_S);
        assert!(skip_s(-0.15) > SKIP_S && skip_s(-0.15) < LONG_SKIP_S);
        assert!(leg.watched_s() > 0.5);
        // Coming back the other way, the return leg ends as the view reaches zero.
        let mut back = Leg::new(1.0, LegKind::Return, 10.0, -0.2);
        assert!(!back.see(10.0, -0.25));
        assert!(!back.see(10.5, -0.15));
        assert!(back.see(11.0, -0.04));
        // A view turning the wrong way by the guess is followed as seen.
        let mut odd = Leg::new(1.0, LegKind::Sweep, 0.0, 0.2);
        let ends: Vec<bool> = (0..30)
            .map(|k| odd.see(k as f64 / 6.0, 0.2 * k as f64 / 6.0))
            .collect();
        let first_end = ends.iter().position(|e| *e).expect("ends");
        assert!((0.2 * first_end as f64 / 6.0 - VIEW_LIMIT_RAD).abs() < 0.04);
        // A leg runs at most its longest.
        assert!(!odd.timed_out(MAX_LEG_S - 0.1) && odd.timed_out(MAX_LEG_S));
    }

    #[test]
    fn a_row_probes_again_while_its_probes_disagree_and_takes_their_median() {
        assert!(wants_another(&[], 0, 2));
        assert!(wants_another(&[-0.20], 1, 2));
        // Two that agree within 20 %: done.
        assert!(!wants_another(&[-0.20, -0.22], 2, 2));
        // Two that do not: a third, a fourth, then no more.
        assert!(wants_another(&[-0.19, -0.27], 2, 2));
        assert!(wants_another(&[-0.19, -0.27, -0.21], 3, 2));
        assert!(!wants_another(&[-0.19, -0.27, -0.21, -0.2], 4, 2));
        // A walk that hardly turns: within 0.01 rad/s is agreement.
        assert!(!wants_another(&[0.004, -0.004], 2, 2));
        assert!(!wants_another(&[], 0, 0));
        let (t, _) = combine(&[-0.19, -0.27, -0.21]);
        assert_eq!(t, -0.21);
        let (t, sd) = combine(&[-0.2, -0.22]);
        assert!((t + 0.21).abs() < 1e-12 && sd > 0.0);
    }

    #[test]
    fn a_forward_leg_fits_the_line_ahead_and_rows_of_one_set_pool_their_probes() {
        // 2 m ahead at 0.3 m/s: (2 - 0.4) / 0.3 = 5.3 s; 2.4 m of walking (8 s) at most;
        // too little line, none.
        let leg = forward_leg_s(2.0, 0.3).unwrap();
        assert!((leg - 1.6 / 0.3).abs() < 1e-12, "{leg}");
        assert!((forward_leg_s(5.0, 0.3).unwrap() - 8.0).abs() < 1e-9);
        assert_eq!(forward_leg_s(1.2, 0.3), None);
        assert!(forward_leg_s(0.7, 0.05).is_some());
        // A slow walk looks longer, at most 15 s; a fast one at least 6 s.
        assert!((forward_leg_s(5.0, 0.2).unwrap() - 12.0).abs() < 1e-9);
        assert_eq!(forward_leg_s(5.0, 0.05), Some(FORWARD_LONG_LEG_S));
        assert_eq!(forward_leg_s(9.0, 0.5), Some(FORWARD_LEG_S));
        // It waits for its longest leg, or on a short line for most of a whole pass's room:
        // on a 3.2 m pass at 0.3 m/s 0.9 * 2.8 / 0.3 = 8.4 s, more than the longest 8 s.
        assert!(forward_leg_long_enough(8.0, 0.3, Some(3.2)));
        assert!(!forward_leg_long_enough(5.3, 0.3, Some(3.2)));
        assert!(forward_leg_long_enough(5.3, 0.3, Some(2.0)));
        assert!(forward_leg_long_enough(3.0, 0.3, None));
        // It waits for room at most a pass and a turnaround, at most 45 s.
        assert!((forward_wait_s(Some(3.0), 0.3) - 20.0).abs() < 1e-9);
        assert_eq!(forward_wait_s(Some(3.0), 0.05), FORWARD_WAIT_MAX_S);
        assert_eq!(forward_wait_s(None, 0.3), FORWARD_WAIT_MAX_S);
        // Twelve rows of one set, then two of another; a probe per row, one of them wild.
        let mut probes: Vec<Vec<f64>> = (0..12).map(|k| vec![0.001 * (k % 3) as f64]).collect();
        probes[4] = vec![0.05];
        probes[7].clear();
        probes.push(vec![0.02]);
        probes.push(vec![0.03]);
        let sets: Vec<usize> = (0..14).map(|k| usize::from(k >= 12)).collect();
        let p = pooled(&probes, &sets);
        // Every row of the first set pools its 11 probes (row 4's wild one is outvoted), row
        // 7 too, with none of its own; the second set's rows only each other.
        for (k, row) in p.iter().enumerate().take(12) {
            let (t, _, n) = row.unwrap();
            assert_eq!(n, 11, "row {k}");
            assert!(t <= 0.002, "row {k}: {t}");
        }
        assert_eq!(p[0], p[7]);
        let (t12, sd12, n12) = p[12].unwrap();
        assert_eq!(n12, 2);
        assert!((t12 - 0.025).abs() < 1e-12 && sd12 > 0.0, "{t12}");
        // No probe at all: no figure.
        assert!(
            pooled(&[vec![], vec![]], &[0, 0])
                .iter()
                .all(Option::is_none)
        );
    }

    #[test]
    fn a_sideways_row_is_fitted_with_its_neighbours_of_its_set() {
        // One set turning 0.1 + v rad/s (rows at 0.1..0.5 m/s), each probe off by +-0.01
        // alternately, then a set of two rows; row 2 has no probe.
        let speeds = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7];
        let truth = |v: f64| 0.1 + v;
        let mut probes: Vec<Vec<f64>> = speeds
            .iter()
            .map(|&v| vec![truth(v) + 0.01, truth(v) - 0.01])
            .collect();
        probes[2].clear();
        probes[3] = vec![truth(0.4) + 0.03];
        let sets = [0, 0, 0, 0, 0, 1, 1];
        let f = smoothed(&speeds, &probes, &sets);
        // The set's first and last probed rows keep their own; row 2 has none.
        assert_eq!(f[0], None);
        assert_eq!(f[2], None);
        assert_eq!(f[4], None);
        // Row 1 fits rows 0, 1 and 3 (the nearest probed), row 3 rows 1, 3 and 4: a line
        // through their probes, its value at the row's speed.
        let (t1, n1) = f[1].unwrap();
        assert_eq!(n1, 5);
        let (t3, n3) = f[3].unwrap();
        assert_eq!(n3, 5);
        for (t, v) in [(t1, 0.2), (t3, 0.4)] {
            assert!((t - truth(v)).abs() < 0.03, "at {v}: {t}");
        }
        // The wild probe at row 3 moves its row's figure less than it is off.
        assert!((t3 - truth(0.4)).abs() < 0.02, "{t3}");
        // The other set's two rows are both ends: their own.
        assert_eq!(f[5], None);
        assert_eq!(f[6], None);
        // Exactly linear probes are reproduced.
        let lin: Vec<Vec<f64>> = speeds.iter().map(|&v| vec![truth(v)]).collect();
        let g = smoothed(&speeds, &lin, &[0; 7]);
        for (k, &v) in speeds.iter().enumerate().take(6).skip(1) {
            let (t, n) = g[k].unwrap();
            assert!((t - truth(v)).abs() < 1e-12 && n == 3, "row {k}: {t}");
        }
    }

    #[test]
    fn out_and_back_legs_give_the_turn_of_the_positive_direction() {
        // The walk turns at -0.2 rad/s walking the positive way, +0.2 walking back: the view
        // turns at +0.2 then -0.2 rad/s.
        let turn = -0.2;
        let leg = |dir: f64, t0: f64, n: usize| -> Leg {
            let mut l = Leg::new(dir, LegKind::Sweep, t0, turn);
            l.pts = (0..n)
                .map(|k| {
                    let t = t0 + k as f64 / 6.0;
                    (t, 0.05 - dir * turn * (t - t0))
                })
                .collect();
            l
        };
        let (est, n) = turn_from_legs(&[leg(-1.0, 0.0, 8), leg(1.0, 2.0, 8)]).unwrap();
        assert!((est - turn).abs() < 1e-12, "{est}");
        assert_eq!(n, 16);
        // Too few angles in a leg: that leg does not count; none at all: no estimate.
        let (est, n) = turn_from_legs(&[leg(1.0, 0.0, 2), leg(1.0, 2.0, 8)]).unwrap();
        assert!((est - turn).abs() < 1e-12 && n == 8, "{est} {n}");
        assert!(turn_from_legs(&[leg(1.0, 0.0, 3)]).is_none());
    }
}
