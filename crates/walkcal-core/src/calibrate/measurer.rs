//! One measurement request: "the speed of this parameter set at requested speed v", answered by
//! letting the robot walk its layout and timing the marks. The robot keeps walking between
//! measurements (as in the paper); intervals that began before the new set had settled are not
//! used, and a turnaround ends a pass so no interval ever spans it.

use crate::event::{Event, EventSink};
use crate::gait::{WalkMode, WalkParams};
use crate::measure::{FilterConfig, Interval, Rejection, filter_pass, fitted_speed};
use crate::robot::{PassChange, Robot, RobotError, RobotEvent, RobotEventKind, WalkCommand};
use serde::{Deserialize, Serialize};

/// Measurement settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasureConfig {
    /// The mark filter and the group size.
    pub filter: FilterConfig,
    /// Intervals that start sooner than this after a parameter change or a turnaround are
    /// not used, s.
    pub settle_s: f64,
    /// Give up on one measurement after this much robot time, s.
    pub timeout_s: f64,
    /// Instant speeds above this are impossible for the engine (at most twice its top
    /// request): such an interval is an outlier, whatever its neighbors say.
    pub max_plausible_speed: Option<f64>,
    /// Below this battery charge (0..1) the run pauses (or, unattended, stops) and says why.
    #[serde(default = "default_battery_min")]
    pub battery_min_frac: f64,
    /// Above this motor temperature (degrees C) the run pauses (or stops) and says why.
    #[serde(default = "default_temperature_max")]
    pub temperature_max_c: f64,
    /// A set whose walk tilts the trunk further than this from level during a measurement
    /// (rad, as the robot reports it) is not safe: it walks too close to the fall guard's
    /// limit, and over more runs it would set it off. `None`: only falls and stumbles count.
    #[serde(default = "default_max_tilt")]
    pub max_tilt_rad: Option<f64>,
}

/// The default tilt margin: 80 % of the simulated robot's fall-guard limit (0.28 rad, 16
/// degrees). Handed-over sets found without a margin tilted at most 0.24 rad in 45 of 48
/// 20-second walks; with the guard alone the search ended on sets that rock to its limit
/// and set it off in 2 of 30 judge measurements.
pub(crate) const MAX_TILT_RAD: f64 = 0.28;

fn default_max_tilt() -> Option<f64> {
    Some(MAX_TILT_RAD)
}

/// A robot's state in words, for a speed to say what it holds for: "on a battery at 97 %,
/// motors at 44 C" (a part for each figure known; empty if neither is).
pub fn describe_state(battery_frac: Option<f64>, motor_temperature_c: Option<f64>) -> String {
    let mut parts = Vec::new();
    if let Some(b) = battery_frac {
        parts.push(format!("on a battery at {:.0} %", 100.0 * b));
    }
    if let Some(t) = motor_temperature_c {
        parts.push(format!("motors at {t:.0} C"));
    }
    parts.join(", ")
}

/// [`describe_state`] in parentheses after a space, for the end of a sentence: " (on a
/// battery at 97 %, motors at 44 C)"; empty if neither figure is known.
pub fn describe_state_in_parens(
    battery_frac: Option<f64>,
    motor_temperature_c: Option<f64>,
) -> String {
    match describe_state(battery_frac, motor_temperature_c) {
        s if s.is_empty() => s,
        s => format!(" ({s})"),
    }
}

/// A battery charge (0..1) at or above which a robot counts as charged: below it, stage 1's
/// claim check and the response stage ask for a charged battery first
/// ([`Measurer::charge_battery`]).
pub const CHARGED_FRAC: f64 = 0.9;

fn default_battery_min() -> f64 {
    0.10
}

fn default_temperature_max() -> f64 {
    70.0
}

impl Default for MeasureConfig {
    fn default() -> Self {
        Self {
            filter: FilterConfig::default(),
            settle_s: 0.6,
            timeout_s: 40.0,
            max_plausible_speed: None,
            battery_min_frac: default_battery_min(),
            temperature_max_c: default_temperature_max(),
            max_tilt_rad: default_max_tilt(),
        }
    }
}

/// The answer to one measurement request.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// Requested speed.
    pub requested: f64,
    /// Mean of the first `group` accepted instant speeds (0 if the robot fell or timed out
    /// with nothing accepted).
    pub value: f64,
    /// Every interval considered, used or rejected.
    pub intervals: Vec<Interval>,
    /// Robot time it cost, s.
    pub robot_seconds: f64,
    /// The robot fell or gave up finding the line, and was put back at its start.
    pub fell: bool,
    /// The robot tipped and its fall guard stopped the walk: it caught itself and stands
    /// where it stopped (no pick-up), but the set is not safe to walk.
    #[serde(default)]
    pub stumbled: bool,
    /// The largest trunk tilt the robot reported during the measurement, rad (None if it
    /// reports none).
    #[serde(default)]
    pub peak_tilt_rad: Option<f64>,
    /// The peak tilt passed the measurer's margin (`max_tilt_rad`): the set walked, but too
    /// close to tipping.
    #[serde(default)]
    pub too_tilted: bool,
    /// How fast the walk turned by itself (rad/s, for walking in the positive direction),
    /// from the turn the robot's heading loop needed to hold the line after settling; None if
    /// the robot does not report it.
    #[serde(default)]
    pub yaw_drift_radps: Option<f64>,
    /// Times the robot lost its line during the measurement and searched for it.
    #[serde(default)]
    pub lines_lost: usize,
    /// Of those, the times the walk left a line it was following: it had crossed a mark of
    /// the pass since it last found the line. The others are turnarounds at the end of the
    /// line that did not find it again, or searches that found something else: on the
    /// simulated robot a turnaround on warm motors now and then stops a third of the way
    /// round on something that is not the line, loses it half a second later and searches
    /// from there (a fast carpet set: in 2 of 15 measurements that followed one after a
    /// put-back with the motors at 50 C); they say nothing about the walk a forward set is
    /// for.
    #[serde(default)]
    pub lines_left_walking: usize,
}

impl Measurement {
    /// The walk did not get through the measurement: the robot fell, gave up finding its
    /// line, or stumbled. A confirmation race puts such a set out at once.
    pub fn failed(&self) -> bool {
        self.fell || self.stumbled
    }

    /// The set did not walk safely: it failed, or it tilted the robot past the margin.
    /// Every search treats such a set as failed, whatever it measured before.
    pub fn unsafe_walk(&self) -> bool {
        self.failed() || self.too_tilted
    }
}

/// Drives measurements on one robot and keeps the robot-time account.
pub struct Measurer<'r> {
    robot: &'r mut dyn Robot,
    mode: WalkMode,
    spacing: f64,
    cfg: MeasureConfig,
    /// Robot time used by measurements so far, s.
    pub robot_seconds_used: f64,
    /// Measurements made so far.
    pub count: u32,
    /// Times the operator had to put the robot back at its start (it fell, or gave up
    /// finding its line).
    pub falls: u32,
    /// Robot time those pick-ups took, s (part of `robot_seconds_used`).
    pub fall_robot_seconds: f64,
    /// What the measurements are for ("sweep", "maximise", "confirm", ...), set by the
    /// calibration: falls are counted per phase.
    pub phase: &'static str,
    /// Falls per phase.
    pub falls_per_stage: std::collections::BTreeMap<String, u32>,
    /// Times the robot's fall guard stopped a walk (it tipped and caught itself).
    pub stumbles: u32,
    /// Stumbles per phase.
    pub stumbles_per_stage: std::collections::BTreeMap<String, u32>,
    /// Where the calibration's robot-time budget stops what (none without a budget).
    pub(crate) plan: super::BudgetPlan,
    /// Each measurement's request and the robot time it took, s, in order (a measurement
    /// longer than the search's scaled down to one, [`group_time_ratio`]).
    pub(crate) times: Vec<(f64, f64)>,
    /// Each measurement that walked cleanly (no fall, stumble or line left while walking, a
    /// speed above 0): its set, request and speed, in order.
    pub(crate) walked: Vec<(WalkParams, f64, f64)>,
    /// The battery or temperature limit has been reported (once per run).
    health_warned: bool,
    /// The battery charge the robot last reported (0..1), if it has.
    last_battery_frac: Option<f64>,
    /// The motor temperature the robot last reported, C, if it has.
    last_temperature_c: Option<f64>,
    /// The group and the timeout the measurer was made with.
    made_with: (usize, f64),
    /// The line's angle in the camera's view when the robot last reported it during the
    /// last measurement, rad (None if it reported none: a robot that sends no `line_seen`).
    last_line_angle_rad: Option<f64>,
    /// Marks crossed since the current pass along the line began (the robot was set down at
    /// its start, or turned around at the end of the line); None when the robot's events do
    /// not tell (it lost its line, or has not begun a pass since the measurer was made).
    pass_marks: Option<usize>,
    /// Marks of the shortest whole pass seen, from its beginning to the end of the line.
    whole_pass_marks: Option<usize>,
}

/// How much longer a measurement of `group` mark intervals takes than one of `base`: it walks
/// its intervals and about three more's worth besides (settling, the first mark, its share of
/// the turnarounds). Measured on the simulated robot at the top request: 6.9 robot s with 3
/// intervals, 9.2 with 5, 14 with 9 (ratios 1.33 and 2.0 to 3 intervals; this gives 1.33 and
/// 2.0).
pub(crate) fn group_time_ratio(group: usize, base: usize) -> f64 {
    (group.max(1) + 3) as f64 / (base.max(1) + 3) as f64
}

const TICK_S: f64 = 0.1;

/// Robot time a robot that stumbled is given to come to rest on its feet, s.
const STUMBLE_REST_S: f64 = 2.0;

impl<'r> Measurer<'r> {
    /// A measurer for `mode` on a layout with mark `spacing` (m, or rad for the star).
    pub fn new(robot: &'r mut dyn Robot, mode: WalkMode, spacing: f64, cfg: MeasureConfig) -> Self {
        Self {
            robot,
            mode,
            spacing,
            cfg,
            robot_seconds_used: 0.0,
            count: 0,
            falls: 0,
            fall_robot_seconds: 0.0,
            phase: "measure",
            falls_per_stage: Default::default(),
            stumbles: 0,
            stumbles_per_stage: Default::default(),
            plan: Default::default(),
            times: Vec::new(),
            walked: Vec::new(),
            health_warned: false,
            last_battery_frac: None,
            last_temperature_c: None,
            made_with: (cfg.filter.group, cfg.timeout_s),
            last_line_angle_rad: None,
            pass_marks: None,
            whole_pass_marks: None,
        }
    }

    /// How many accepted intervals a measurement takes.
    pub fn group(&self) -> usize {
        self.cfg.filter.group.max(1)
    }

    /// Sets how many accepted intervals a measurement takes (a race measures longer than a
    /// search); a longer measurement is given longer before it times out, by
    /// [`group_time_ratio`] to the group the measurer was made with.
    fn set_group(&mut self, group: usize) {
        self.cfg.filter.group = group.max(1);
        self.cfg.timeout_s = self.made_with.1 * group_time_ratio(group, self.made_with.0).max(1.0);
    }

    /// Runs `f` with measurements of `group` intervals, then gives the measurer back its own
    /// group (whatever `f` returns, an error included).
    pub fn with_group<T>(&mut self, group: usize, f: impl FnOnce(&mut Self) -> T) -> T {
        let own = self.group();
        self.set_group(group);
        let out = f(self);
        self.set_group(own);
        out
    }

    /// The robot being measured.
    pub fn robot(&self) -> &dyn Robot {
        &*self.robot
    }

    /// The robot's clock, s.
    pub fn robot_time_s(&self) -> f64 {
        self.robot.time_s()
    }

    /// Measures the speed of `params` at `requested`.
    pub fn measure(
        &mut self,
        params: &WalkParams,
        requested: f64,
        sink: &mut dyn EventSink,
    ) -> Result<Measurement, RobotError> {
        self.measure_walked_in(params, requested, None, sink)
    }

    /// Measures `params` at `requested` as [`Measurer::measure`] does, after walking it in
    /// first when `walk_in` says so: the set walks the line at the walk-in's low request for
    /// its time (its marks not timed), then at `requested`. A set that stumbles while walking
    /// in is caught at a low speed, where the robot seldom falls: the measurement is a
    /// stumble, as it would have been at the top request, mostly without the fall (see
    /// [`super::SWEEP_WALK_IN_FRAC`]). The walk-in's robot time is the measurement's, not the
    /// plan's measurement time.
    pub fn measure_walked_in(
        &mut self,
        params: &WalkParams,
        requested: f64,
        walk_in: Option<WalkIn>,
        sink: &mut dyn EventSink,
    ) -> Result<Measurement, RobotError> {
        let t_start = self.robot.time_s();
        self.last_line_angle_rad = None;
        sink.emit(
            t_start,
            &Event::ParamsSent {
                params: *params,
                requested,
            },
        );
        let walked_in = match walk_in {
            Some(w) => {
                self.start_walk(params, w.speed, sink)?;
                let early = self.walk_in(w, sink)?;
                if early.is_none() {
                    self.robot.walk(WalkCommand::FollowLine {
                        mode: self.mode,
                        speed: requested,
                    })?;
                }
                early
            }
            None => {
                self.start_walk(params, requested, sink)?;
                None
            }
        };
        let t_walk = self.robot.time_s();
        let group = self.group();
        let Walked {
            intervals,
            fell,
            stumbled,
            peak_tilt,
            hold_rad,
            hold_s,
            lines_lost,
            lines_left_walking,
        } = match walked_in {
            Some(early) => early,
            None => self.walk_for_intervals(t_walk, sink)?,
        };
        for iv in &intervals {
            sink.emit(
                iv.t1_s,
                &Event::Interval {
                    t0_s: iv.t0_s,
                    t1_s: iv.t1_s,
                    speed: iv.speed,
                    rejected: iv.rejected,
                },
            );
        }
        let speeds: Vec<Interval> = intervals
            .iter()
            .filter(|i| i.rejected.is_none())
            .take(group)
            .copied()
            .collect();
        // A measurement that could not gather a full group failed: it says nothing reliable.
        // Otherwise its value is the mean speed over the group's intervals: their distance
        // (one spacing each) over their total time. The plain mean of the instant speeds is
        // biased upwards by the jitter of each mark's timing (the mean of 1/dt is above 1/the
        // mean of dt): on the simulated robot, with the camera's jitter of a few centimeters
        // per mark, by about 2-3 % for a fast set.
        let value = if fell || stumbled || speeds.len() < group {
            0.0
        } else {
            fitted_speed(&speeds, self.spacing).unwrap_or(0.0)
        };
        if fell || (!stumbled && speeds.len() < group) {
            // Failed or timed out: the robot may be lost off the line, or searching for it.
            // It starts the next measurement from the start of the layout, so that the next
            // set is not charged with this one's failure.
            if fell {
                self.pick_up(sink)?;
            } else {
                self.get_up()?;
            }
        }
        let too_tilted = !fell
            && !stumbled
            && matches!((peak_tilt, self.cfg.max_tilt_rad), (Some(p), Some(max)) if p > max);
        if too_tilted {
            sink.emit(
                self.robot.time_s(),
                &Event::Note {
                    message: format!(
                        "the walk tilted the robot {:.0} degrees, past the {:.0}-degree margin: the set is not safe",
                        peak_tilt.unwrap_or(0.0).to_degrees(),
                        self.cfg.max_tilt_rad.unwrap_or(0.0).to_degrees()
                    ),
                },
            );
        }
        let cost = self.robot.time_s() - t_start;
        self.robot_seconds_used += cost;
        self.count += 1;
        // The plan times measurements as the search's: a longer one counts for more, a
        // walk-in not at all (only the sweep walks in).
        let units = group_time_ratio(self.group(), self.made_with.0).max(1.0);
        let at_speed = self.robot.time_s() - t_walk;
        self.times.push((requested, at_speed / units));
        if !fell && !stumbled && lines_left_walking == 0 && value > 0.0 {
            self.walked.push((*params, requested, value));
        }
        let m = Measurement {
            requested,
            value,
            robot_seconds: cost,
            fell,
            stumbled,
            peak_tilt_rad: peak_tilt,
            too_tilted,
            intervals,
            yaw_drift_radps: (hold_s > 0.0).then(|| -hold_rad / hold_s),
            lines_lost,
            lines_left_walking,
        };
        sink.emit(
            self.robot.time_s(),
            &Event::Measured {
                requested,
                value,
                used: speeds.len(),
                rejected: m.intervals.iter().filter(|i| i.rejected.is_some()).count(),
                robot_seconds: cost,
                fell,
                stumbled,
                peak_tilt_rad: peak_tilt,
            },
        );
        Ok(m)
    }

    /// Walks until the measurement has a full group of accepted intervals, the robot fell or
    /// stumbled, or the measurement timed out; the robot's events are taken in as they come.
    fn walk_for_intervals(
        &mut self,
        t_start: f64,
        sink: &mut dyn EventSink,
    ) -> Result<Walked, RobotError> {
        let group = self.group();
        let mut usable_from = t_start + self.cfg.settle_s;
        let mut pass: Vec<f64> = Vec::new();
        let mut done: Vec<Interval> = Vec::new();
        let mut reference: Option<f64> = None;
        let mut fell = false;
        let mut stumbled = false;
        let mut peak_tilt: Option<f64> = None;
        let mut result: Option<Vec<Interval>> = None;
        let (mut hold_rad, mut hold_s) = (0.0, 0.0);
        let mut lines_lost = 0;
        let mut lines_left_walking = 0;
        // Marks crossed since the robot last (re)found its line or began a pass.
        let mut marks_on_line = 0usize;
        'run: while self.robot.time_s() - t_start < self.cfg.timeout_s {
            let events = self.advance(TICK_S)?;
            for e in events {
                match e.kind {
                    RobotEventKind::MarkCrossed => {
                        marks_on_line += 1;
                        sink.emit(e.t_s, &Event::MarkSeen { t_s: e.t_s });
                        if e.t_s < usable_from {
                            // The first usable interval starts at the first mark after settling.
                            pass.clear();
                            continue;
                        }
                        pass.push(e.t_s);
                        let current = self.filtered(&pass, reference);
                        let mut all = done.clone();
                        all.extend(current.iter().copied());
                        let accepted = all.iter().filter(|i| i.rejected.is_none()).count();
                        // With no reference yet, wait for one more interval than the group so
                        // that the median can outvote one bad interval.
                        let enough_context = reference.is_some() || current.len() > group;
                        if accepted >= group && enough_context {
                            result = Some(all);
                            break 'run;
                        }
                    }
                    RobotEventKind::Pass { change } => match change {
                        PassChange::EndOfLine | PassChange::LineLost => {
                            if change == PassChange::LineLost {
                                lines_lost += 1;
                                lines_left_walking += usize::from(marks_on_line > 0);
                            }
                            marks_on_line = 0;
                            let current = self.filtered(&pass, reference);
                            done.extend(current);
                            reference = reference_of(&done);
                            pass.clear();
                        }
                        PassChange::Resumed | PassChange::LineFound | PassChange::Interrupted => {
                            marks_on_line = 0;
                            // Measured again after settling (a pause stood the robot).
                            usable_from = e.t_s + self.cfg.settle_s;
                            pass.clear();
                        }
                    },
                    RobotEventKind::HeadingHold { turn_radps, over_s }
                        if e.t_s - over_s >= usable_from =>
                    {
                        hold_rad += turn_radps * over_s;
                        hold_s += over_s;
                    }
                    RobotEventKind::LineSeen { angle_rad, .. } => {
                        self.last_line_angle_rad = Some(angle_rad);
                    }
                    kind => match self.take_in(e.t_s, kind, &mut peak_tilt, sink)? {
                        Some(Ended::Stumbled) => {
                            stumbled = true;
                            break 'run;
                        }
                        Some(Ended::Fell) => {
                            fell = true;
                            break 'run;
                        }
                        None => {}
                    },
                }
            }
        }
        if stumbled {
            fell |= self.rest_after_stumble(sink)?;
        }
        let intervals = match result {
            Some(all) => all,
            None => {
                let mut all = done;
                all.extend(self.filtered(&pass, reference));
                all
            }
        };
        Ok(Walked {
            intervals,
            fell,
            stumbled,
            peak_tilt,
            hold_rad,
            hold_s,
            lines_lost,
            lines_left_walking,
        })
    }

    /// Walks the line as it is for the walk-in's time (a walk-in at a low request),
    /// watching for a stumble or a fall: None if it got through, else what the measurement
    /// then is (no intervals). Marks crossed are not timed.
    fn walk_in(
        &mut self,
        w: WalkIn,
        sink: &mut dyn EventSink,
    ) -> Result<Option<Walked>, RobotError> {
        let t0 = self.robot.time_s();
        let mut peak_tilt: Option<f64> = None;
        let (mut fell, mut stumbled) = (false, false);
        'walk: while self.robot.time_s() - t0 < w.seconds - 1e-9 {
            for e in self.advance(TICK_S)? {
                match self.take_in(e.t_s, e.kind, &mut peak_tilt, sink)? {
                    Some(Ended::Stumbled) => {
                        sink.emit(
                            e.t_s,
                            &Event::Note {
                                message: format!(
                                    "the stumble came while the set walked in at {:.3} {}, before its measurement",
                                    w.speed,
                                    self.mode.unit()
                                ),
                            },
                        );
                        stumbled = true;
                        break 'walk;
                    }
                    Some(Ended::Fell) => {
                        fell = true;
                        break 'walk;
                    }
                    None => {}
                }
            }
        }
        if stumbled {
            fell |= self.rest_after_stumble(sink)?;
        }
        Ok((fell || stumbled).then_some(Walked {
            intervals: Vec::new(),
            fell,
            stumbled,
            peak_tilt,
            hold_rad: 0.0,
            hold_s: 0.0,
            lines_lost: 0,
            lines_left_walking: 0,
        }))
    }

    /// What every walk of a measurement takes in alike from the robot at robot time `t_s`: its
    /// tilt reports (into `peak_tilt`), its status (the health limits), link notes, and the
    /// two ends of a walk: a stumble (counted; the robot caught itself and stands upright where
    /// it stopped, ready for the next set) or a fault (a fall, or a line the robot cannot find:
    /// it needs the operator; the simulated one is put back at its start). Anything else is
    /// the caller's or nobody's.
    fn take_in(
        &mut self,
        t_s: f64,
        kind: RobotEventKind,
        peak_tilt: &mut Option<f64>,
        sink: &mut dyn EventSink,
    ) -> Result<Option<Ended>, RobotError> {
        match kind {
            RobotEventKind::Tilt { peak_rad } => {
                *peak_tilt = Some(peak_tilt.map_or(peak_rad, |p| p.max(peak_rad)));
            }
            RobotEventKind::Status {
                battery_frac,
                temperature_c,
            } => {
                self.last_battery_frac = Some(battery_frac);
                self.last_temperature_c = Some(temperature_c);
                if !self.health_warned {
                    self.check_health(t_s, battery_frac, temperature_c, sink)?
                }
            }
            RobotEventKind::Link { message } => sink.emit(
                t_s,
                &Event::Note {
                    message: format!("robot link: {message}"),
                },
            ),
            RobotEventKind::Stumbled { tilt_rad } => {
                self.count_stumble(t_s, tilt_rad, sink);
                return Ok(Some(Ended::Stumbled));
            }
            RobotEventKind::Fault { message } => {
                sink.emit(t_s, &Event::Note { message });
                return Ok(Some(Ended::Fell));
            }
            _ => {}
        }
        Ok(None)
    }

    /// Sends `params` and starts the walk at `requested`; a robot that fell just after the
    /// last measurement had its marks is stood up first.
    fn start_walk(
        &mut self,
        params: &WalkParams,
        requested: f64,
        sink: &mut dyn EventSink,
    ) -> Result<(), RobotError> {
        self.robot.set_params(params)?;
        let walk = WalkCommand::FollowLine {
            mode: self.mode,
            speed: requested,
        };
        if let Err(e) = self.robot.walk(walk) {
            let RobotError::Fell { t_s } = e else {
                return Err(e);
            };
            // It fell just after the last measurement had its marks (the fall came in the same
            // batch of events as the last mark): stand it up, as after any fall, and go on.
            sink.emit(
                t_s,
                &Event::Note {
                    message: "the robot fell after the last measurement: put back at its start"
                        .into(),
                },
            );
            self.pick_up(sink)?;
            self.robot.walk(walk)?;
        }
        Ok(())
    }

    /// A low battery or hot motors, the first time: the robot holds for the operator where it
    /// can, or the run stops.
    fn check_health(
        &mut self,
        t_s: f64,
        battery_frac: f64,
        temperature_c: f64,
        sink: &mut dyn EventSink,
    ) -> Result<(), RobotError> {
        let why = if battery_frac < self.cfg.battery_min_frac {
            Some(format!(
                "battery at {:.0} % is below the {:.0} % limit: charge or swap it",
                100.0 * battery_frac,
                100.0 * self.cfg.battery_min_frac
            ))
        } else if temperature_c > self.cfg.temperature_max_c {
            Some(format!(
                "motors at {temperature_c:.0} C are above the {:.0} C limit: let them cool",
                self.cfg.temperature_max_c
            ))
        } else {
            None
        };
        let Some(why) = why else {
            return Ok(());
        };
        self.health_warned = true;
        if self.robot.hold_for_operator() {
            sink.emit(
                t_s,
                &Event::Note {
                    message: format!("paused: {why}, then resume"),
                },
            );
            Ok(())
        } else {
            self.robot.stop()?;
            Err(RobotError::Unsafe(why))
        }
    }

    /// Has a charged battery put in before `what`, when the robot last reported less than
    /// [`CHARGED_FRAC`]: the robot does it where it can (a simulator's operator, in
    /// a minute or so of robot time, counted: [`Robot::swap_battery`]), or it holds for the
    /// operator (a run control), or, with nobody to ask, a note says that `what` runs on the
    /// battery as it is. The torque of a servo follows its supply, so a set can walk another
    /// speed on a charged battery than on a run-down one; a robot plays on a charged one.
    pub fn charge_battery(
        &mut self,
        what: &str,
        sink: &mut dyn EventSink,
    ) -> Result<(), RobotError> {
        let Some(b) = self.last_battery_frac.filter(|b| *b < CHARGED_FRAC) else {
            return Ok(());
        };
        let t0 = self.robot.time_s();
        self.robot.stop()?;
        let message = if self.robot.swap_battery()? {
            let took = self.robot.time_s() - t0;
            self.robot_seconds_used += took;
            self.last_battery_frac = None;
            sink.emit(
                self.robot.time_s(),
                &Event::BatterySwapped {
                    battery_frac: b,
                    robot_seconds: took,
                },
            );
            format!(
                "the battery was at {:.0} %: a charged one was put in before {what} ({took:.0} robot s)",
                100.0 * b
            )
        } else if self.robot.hold_for_operator() {
            self.last_battery_frac = None;
            format!(
                "paused: the battery is at {:.0} %: put in a charged one before {what}, then resume",
                100.0 * b
            )
        } else {
            format!(
                "the battery is at {:.0} % and nobody here can swap it: {what} runs on it, and on a charged battery the sets may walk other speeds",
                100.0 * b
            )
        };
        sink.emit(self.robot.time_s(), &Event::Note { message });
        Ok(())
    }

    /// The battery charge (0..1) and the motor temperature (C) the robot last reported (None:
    /// nothing reported, the charge not since the last battery swap). A set's speed moves
    /// with both, so a speed says the state it was measured in.
    pub fn last_status(&self) -> (Option<f64>, Option<f64>) {
        (self.last_battery_frac, self.last_temperature_c)
    }

    /// [`Self::last_status`] in words (see [`describe_state`]).
    pub fn robot_state(&self) -> String {
        describe_state(self.last_battery_frac, self.last_temperature_c)
    }

    /// [`Self::last_status`] in parentheses (see [`describe_state_in_parens`]).
    pub fn robot_state_in_parens(&self) -> String {
        describe_state_in_parens(self.last_battery_frac, self.last_temperature_c)
    }

    /// Counts a stumble (the fall guard stopped the walk) in the stage under way, and says so.
    fn count_stumble(&mut self, t_s: f64, tilt_rad: f64, sink: &mut dyn EventSink) {
        self.stumbles += 1;
        *self
            .stumbles_per_stage
            .entry(self.phase.to_string())
            .or_default() += 1;
        sink.emit(
            t_s,
            &Event::Note {
                message: format!(
                    "the robot tipped {:.0} degrees and its fall guard stopped the walk (stumble {}): the set is not safe",
                    tilt_rad.to_degrees(),
                    self.stumbles
                ),
            },
        );
    }

    /// After a stumble the robot comes to rest on its feet before the next set, or, now and
    /// then, falls all the same or settles tipped on its trunk: then it needs picking up
    /// (true).
    fn rest_after_stumble(&mut self, sink: &mut dyn EventSink) -> Result<bool, RobotError> {
        let mut fell = false;
        let mut last_tilt: Option<f64> = None;
        for e in self.advance(STUMBLE_REST_S)? {
            match e.kind {
                RobotEventKind::Fault { message } => {
                    sink.emit(e.t_s, &Event::Note { message });
                    fell = true;
                }
                RobotEventKind::Tilt { peak_rad } => last_tilt = Some(peak_rad),
                _ => {}
            }
        }
        let margin = self.cfg.max_tilt_rad.unwrap_or(f64::INFINITY);
        if let Some(t) = last_tilt.filter(|t| !fell && *t > margin) {
            sink.emit(
                self.robot.time_s(),
                &Event::Note {
                    message: format!(
                        "the robot did not come to rest on its feet (it lies tilted {:.0} degrees)",
                        t.to_degrees()
                    ),
                },
            );
            fell = true;
        }
        Ok(fell)
    }

    /// The operator picks the fallen (or lost) robot up and sets it down at its start: counted
    /// as a fall, with the robot time it took, and noted in the log.
    pub(crate) fn pick_up(&mut self, sink: &mut dyn EventSink) -> Result<(), RobotError> {
        let t0 = self.robot.time_s();
        self.get_up()?;
        let took = self.robot.time_s() - t0;
        self.falls += 1;
        self.fall_robot_seconds += took;
        *self
            .falls_per_stage
            .entry(self.phase.to_string())
            .or_default() += 1;
        sink.emit(
            self.robot.time_s(),
            &Event::Note {
                message: format!(
                    "the robot was put back at its start (fall {}: {took:.1} robot s)",
                    self.falls
                ),
            },
        );
        Ok(())
    }

    fn filtered(&self, pass: &[f64], reference: Option<f64>) -> Vec<Interval> {
        let mut v = filter_pass(pass, self.spacing, reference, &self.cfg.filter);
        if let Some(max) = self.cfg.max_plausible_speed {
            for iv in v.iter_mut() {
                if iv.rejected.is_none() && iv.speed > max {
                    iv.rejected = Some(Rejection::Outlier);
                }
            }
        }
        v
    }

    /// Stops the robot.
    pub fn stop(&mut self) -> Result<(), RobotError> {
        self.robot.stop()
    }

    /// The mode measured.
    pub(crate) fn mode(&self) -> WalkMode {
        self.mode
    }

    /// The robot, for a walk that is not a speed measurement (the odometry's own-turn probe);
    /// the caller adds its robot time to `robot_seconds_used`.
    pub(crate) fn robot_mut(&mut self) -> &mut dyn Robot {
        &mut *self.robot
    }

    /// Lets `dt_s` of robot time pass, as [`Robot::advance`] does, keeping track of where the
    /// robot is along its line.
    pub(crate) fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError> {
        let events = self.robot.advance(dt_s)?;
        for e in &events {
            self.track_pass(&e.kind);
        }
        Ok(events)
    }

    /// The robot gets up at its start ([`Robot::get_up`]): a pass begins there.
    fn get_up(&mut self) -> Result<(), RobotError> {
        self.robot.get_up()?;
        self.pass_marks = Some(0);
        Ok(())
    }

    /// Where the robot is along its line, from its events: a pass begins after a turnaround
    /// (`resumed`), counts its marks, and ends with the line; a lost line loses the count.
    fn track_pass(&mut self, kind: &RobotEventKind) {
        match kind {
            RobotEventKind::MarkCrossed => {
                if let Some(k) = &mut self.pass_marks {
                    *k += 1;
                }
            }
            RobotEventKind::Pass { change } => match change {
                PassChange::EndOfLine => {
                    if let Some(k) = self.pass_marks.take() {
                        self.whole_pass_marks = Some(self.whole_pass_marks.map_or(k, |w| w.min(k)));
                    }
                }
                PassChange::Resumed => self.pass_marks = Some(0),
                PassChange::LineLost | PassChange::LineFound => self.pass_marks = None,
                PassChange::Interrupted => {}
            },
            _ => {}
        }
    }

    /// The line left ahead of the robot before the end of its pass, m: the marks a whole pass
    /// has less those this one has crossed, times the spacing. None until a whole pass has
    /// been seen, or when the robot's position along its pass is not known.
    pub(crate) fn line_ahead_m(&self) -> Option<f64> {
        let (whole, k) = (self.whole_pass_marks?, self.pass_marks?);
        Some(whole.saturating_sub(k) as f64 * self.spacing)
    }

    /// The length of the shortest whole pass seen, m (its marks times the spacing); None
    /// until one has been seen (nor is [`Measurer::line_ahead_m`] known till then).
    pub(crate) fn whole_pass_m(&self) -> Option<f64> {
        Some(self.whole_pass_marks? as f64 * self.spacing)
    }

    /// The robot walked `distance_m` along its line without the line follower (which times
    /// the marks): its marks are counted as if it had crossed every one it could have.
    pub(crate) fn walked_without_marks(&mut self, distance_m: f64) {
        if let Some(k) = &mut self.pass_marks {
            *k += (distance_m.max(0.0) / self.spacing.max(1e-9)).ceil() as usize;
        }
    }

    /// The line's angle in the camera's view as the robot last reported it during the last
    /// measurement, rad; None if it reported none.
    pub(crate) fn last_line_angle_rad(&self) -> Option<f64> {
        self.last_line_angle_rad
    }

    /// The robot's fall guard stopped a walk outside a measurement: counted as a stumble; the
    /// robot comes to rest, or is picked up if it did not.
    pub(crate) fn stumbled_outside(
        &mut self,
        t_s: f64,
        tilt_rad: f64,
        sink: &mut dyn EventSink,
    ) -> Result<(), RobotError> {
        self.count_stumble(t_s, tilt_rad, sink);
        if self.rest_after_stumble(sink)? {
            self.pick_up(sink)?;
        }
        Ok(())
    }
}

/// The expected interval from earlier passes: the median of every raw interval (at least
/// three), which a minority of bad intervals cannot move.
fn reference_of(intervals: &[Interval]) -> Option<f64> {
    let mut dts: Vec<f64> = intervals
        .iter()
        .filter(|i| i.rejected != Some(Rejection::FalseMark))
        .map(|i| i.dt_s())
        .collect();
    if dts.len() < 3 {
        return None;
    }
    dts.sort_by(f64::total_cmp);
    Some(dts[dts.len() / 2])
}

/// A walk-in before a measurement: the set walks the line at `speed` for `seconds` first
/// (see [`Measurer::measure_walked_in`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WalkIn {
    /// The walk-in's request (m/s, or rad/s for rotational).
    pub speed: f64,
    /// How long it walks, robot s.
    pub seconds: f64,
}

/// How a walk ended before its measurement had its marks.
enum Ended {
    /// The fall guard stopped it.
    Stumbled,
    /// The robot fell or gave up finding its line.
    Fell,
}

/// What one measurement's walk gave: its intervals (accepted and rejected), how it ended, its
/// peak tilt, the heading loop's turn over it (rad, over s) and the times it lost its line
/// (and of those, left a line it was following).
struct Walked {
    intervals: Vec<Interval>,
    fell: bool,
    stumbled: bool,
    peak_tilt: Option<f64>,
    hold_rad: f64,
    hold_s: f64,
    lines_lost: usize,
    lines_left_walking: usize,
}

#[cfg(test)]
mod tests {
    //! On the scripted fake robot (no physics), a measurement is the scripted speed to the
    //! last digits, a scripted fall is a fall that costs the pick-up, and the measurement
    //! after it starts from a robot standing at the start; a walk-in is the measurement's
    //! robot time but none of its speed, and a set that stumbles while walking in is a
    //! stumble, not the fall it would have been at the request; a run-down battery that the
    //! robot cannot swap itself holds the robot for the operator under a run control, and
    //! with nobody to ask is said to be what the stage runs on, at no robot time; a lost line
    //! counts as the walk's only when the walk had crossed a mark on the line it lost.
    use super::*;
    use crate::calibrate::{CalibrationOptions, measurer_for};
    use crate::event::VecSink;
    use crate::robot::fake::{FakeRobot, Rewritten, Script, Walked};
    use std::sync::Arc;

    #[test]
    fn a_measurement_is_the_scripted_speed_and_a_scripted_fall_is_a_fall() {
        // Sets with hf above 100 mm fall after 1 s of walking; the others walk at 0.9 of the
        // request.
        let script: Script = Arc::new(|p: &WalkParams, v| Walked {
            speed: 0.9 * v,
            falls_after_s: (p.get(0) > 100.0).then_some(1.0),
            stumbles_after_s: None,
            loses_line_after_s: None,
        });
        let mut robot = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = robot.mark_spacing();
        let get_up_s = robot.get_up_s;
        let opts = CalibrationOptions::paper(WalkMode::Forward, 1, 1);
        let mut m = measurer_for(&mut robot, spacing, &opts);
        let mut sink = VecSink::default();
        let good = m.measure(&WalkParams::default(), 0.25, &mut sink).unwrap();
        assert!(!good.fell);
        assert!((good.value - 0.225).abs() < 1e-9, "{}", good.value);
        let t0 = m.robot_time_s();
        let bad = m
            .measure(&WalkParams::default().with(0, 110.0), 0.25, &mut sink)
            .unwrap();
        assert!(bad.fell && bad.value == 0.0, "{bad:?}");
        assert!(m.robot_time_s() - t0 >= 1.0 + get_up_s);
        let again = m.measure(&WalkParams::default(), 0.25, &mut sink).unwrap();
        assert!((again.value - 0.225).abs() < 1e-9, "{}", again.value);
    }

    #[test]
    fn the_line_ahead_is_known_from_a_whole_pass_and_the_marks_crossed_since() {
        // A line of 11 marks: a whole pass, from a turnaround to the end, crosses 10.
        let script: Script = Arc::new(|_: &WalkParams, v| Walked {
            speed: 0.9 * v,
            falls_after_s: None,
            stumbles_after_s: None,
            loses_line_after_s: None,
        });
        let mut robot = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = robot.mark_spacing();
        let opts = CalibrationOptions::paper(WalkMode::Forward, 1, 1);
        let mut m = measurer_for(&mut robot, spacing, &opts);
        let mut sink = VecSink::default();
        assert_eq!(m.line_ahead_m(), None);
        let mut made = 0;
        while m.whole_pass_m().is_none() && made < 20 {
            m.measure(&WalkParams::default(), 0.25, &mut sink).unwrap();
            made += 1;
        }
        assert_eq!(m.whole_pass_marks, Some(10), "after {made} measurements");
        // Every measurement after that knows where on its pass it ends.
        for _ in 0..6 {
            m.measure(&WalkParams::default(), 0.25, &mut sink).unwrap();
            let k = m.pass_marks;
            let ahead = m.line_ahead_m();
            match (k, ahead) {
                (Some(k), Some(a)) => assert!((a - (10 - k) as f64 * spacing).abs() < 1e-12),
                // Between the end of the line and the turnaround's end.
                (None, None) => {}
                other => panic!("{other:?}"),
            }
        }
        // Walking without the follower counts every mark it could have crossed; a robot put
        // back at its start has a whole pass ahead.
        m.pick_up(&mut sink).unwrap();
        assert_eq!(m.line_ahead_m(), Some(10.0 * spacing));
        m.walked_without_marks(0.45);
        assert!((m.line_ahead_m().unwrap() - 7.0 * spacing).abs() < 1e-12);
        // A lost line loses the count.
        m.track_pass(&RobotEventKind::Pass {
            change: PassChange::LineLost,
        });
        assert_eq!(m.line_ahead_m(), None);
    }

    #[test]
    fn a_walk_in_costs_robot_time_but_not_speed_and_catches_a_stumble_before_the_fall() {
        // Sets with hf above 100 mm tip after 1 s at a low request (the guard catches them)
        // and fall after 1 s at 0.15 m/s or more; the others walk at 0.9 of the request.
        let script: Script = Arc::new(|p: &WalkParams, v| {
            let risky = p.get(0) > 100.0;
            Walked {
                speed: 0.9 * v,
                falls_after_s: (risky && v >= 0.15).then_some(1.0),
                stumbles_after_s: (risky && v < 0.15).then_some(1.0),
                loses_line_after_s: None,
            }
        });
        let mut robot = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        let spacing = robot.mark_spacing();
        let opts = CalibrationOptions::paper(WalkMode::Forward, 1, 1);
        let mut m = measurer_for(&mut robot, spacing, &opts);
        let mut sink = VecSink::default();
        let w = WalkIn {
            speed: 0.1,
            seconds: 3.0,
        };
        let good = m
            .measure_walked_in(&WalkParams::default(), 0.25, Some(w), &mut sink)
            .unwrap();
        assert!(!good.failed(), "{good:?}");
        assert!((good.value - 0.225).abs() < 1e-9, "{}", good.value);
        assert!(
            good.intervals
                .iter()
                .all(|i| (i.speed - 0.225).abs() < 1e-9)
        );
        assert!(good.robot_seconds >= 3.0 + 5.0 * spacing / 0.225);
        let &(_, planned) = m.times.last().unwrap();
        assert!(
            (good.robot_seconds - planned - 3.0).abs() < 0.11,
            "{} {planned}",
            good.robot_seconds
        );
        let risky = WalkParams::default().with(0, 110.0);
        let caught = m
            .measure_walked_in(&risky, 0.25, Some(w), &mut sink)
            .unwrap();
        assert!(
            caught.stumbled && !caught.fell && caught.value == 0.0,
            "{caught:?}"
        );
        assert_eq!((m.falls, m.stumbles), (0, 1));
        let fell = m.measure(&risky, 0.25, &mut sink).unwrap();
        assert!(fell.fell, "{fell:?}");
        assert_eq!((m.falls, m.stumbles), (1, 1));
    }

    /// `robot`, whose first `after` event (a mark, or the end of a turnaround) is followed at
    /// once by a lost line that is found again.
    fn loses_line_once(
        robot: FakeRobot,
        after: fn(&RobotEventKind) -> bool,
    ) -> Rewritten<impl FnMut(Vec<RobotEvent>) -> Vec<RobotEvent>> {
        let mut done = false;
        let rewrite = move |events: Vec<RobotEvent>| {
            let mut out = Vec::new();
            for e in events {
                let inject = !done && after(&e.kind);
                let t_s = e.t_s;
                out.push(e);
                if inject {
                    done = true;
                    for change in [PassChange::LineLost, PassChange::LineFound] {
                        out.push(RobotEvent {
                            t_s,
                            kind: RobotEventKind::Pass { change },
                        });
                    }
                }
            }
            out
        };
        Rewritten { robot, rewrite }
    }

    #[test]
    fn a_line_lost_after_a_mark_is_the_walks_and_one_lost_in_a_turnaround_is_not() {
        let lost = |after: fn(&RobotEventKind) -> bool| {
            // A short line (5 marks), so that the measurements turn around.
            let script: Script = Arc::new(|_: &WalkParams, v| Walked::at(0.9 * v));
            let mut robot =
                loses_line_once(FakeRobot::new(WalkMode::Forward, 5, 0.2, script), after);
            let spacing = robot.robot.mark_spacing();
            let opts = CalibrationOptions::paper(WalkMode::Forward, 1, 1);
            let mut m = measurer_for(&mut robot, spacing, &opts);
            let mut sink = VecSink::default();
            let (mut all, mut walking) = (0, 0);
            for _ in 0..4 {
                let r = m.measure(&WalkParams::default(), 0.25, &mut sink).unwrap();
                assert!(!r.failed() && r.value > 0.0, "{r:?}");
                all += r.lines_lost;
                walking += r.lines_left_walking;
            }
            (all, walking)
        };
        let after_mark = |k: &RobotEventKind| matches!(k, RobotEventKind::MarkCrossed);
        let after_turn = |k: &RobotEventKind| {
            matches!(
                k,
                RobotEventKind::Pass {
                    change: PassChange::Resumed
                }
            )
        };
        assert_eq!(lost(after_mark), (1, 1));
        assert_eq!(lost(after_turn), (1, 0));
    }

    /// The fake robot, with a battery that reads half charged.
    fn half_charged() -> Rewritten<impl FnMut(Vec<RobotEvent>) -> Vec<RobotEvent>> {
        let rewrite = |mut events: Vec<RobotEvent>| {
            for e in &mut events {
                if let RobotEventKind::Status { battery_frac, .. } = &mut e.kind {
                    *battery_frac = 0.5;
                }
            }
            events
        };
        Rewritten {
            robot: FakeRobot::proportional(1.0),
            rewrite,
        }
    }

    #[test]
    fn a_run_down_battery_the_robot_cannot_swap_is_held_for_the_operator_or_said() {
        let opts = CalibrationOptions::paper(WalkMode::Forward, 1, 1);
        let note = |sink: &VecSink, text: &str| {
            sink.0
                .iter()
                .any(|(_, e)| matches!(e, Event::Note { message } if message.contains(text)))
        };
        // Nobody to ask: the stage runs on the battery as it is, and says so.
        let mut robot = half_charged();
        let spacing = robot.robot.mark_spacing();
        let mut m = measurer_for(&mut robot, spacing, &opts);
        let mut sink = VecSink::default();
        m.measure(&WalkParams::default(), 0.25, &mut sink).unwrap();
        let used = m.robot_seconds_used;
        m.charge_battery("the test", &mut sink).unwrap();
        assert_eq!(m.robot_seconds_used, used);
        assert!(note(
            &sink,
            "the battery is at 50 % and nobody here can swap it: the test runs on it"
        ));
        // Under a run control (the TUI): the robot holds for the operator.
        let control = Arc::new(crate::control::RunControl::new());
        let mut robot = half_charged();
        let mut controlled = crate::control::Controlled::new(&mut robot, control.clone());
        let mut m = measurer_for(&mut controlled, spacing, &opts);
        let mut sink = VecSink::default();
        m.measure(&WalkParams::default(), 0.25, &mut sink).unwrap();
        assert!(!control.paused());
        m.charge_battery("the test", &mut sink).unwrap();
        assert!(control.paused());
        assert!(note(
            &sink,
            "paused: the battery is at 50 %: put in a charged one before the test, then resume"
        ));
    }
}
