//! The robot's own behavior on the calibration layout, driven only by its vision: follow the
//! line (heading and lateral correction), time the marks, stop measuring at the end of the line,
//! turn around (forward) or reverse (lateral), find the line and go on; search when it is lost.
//! For the star layout: turn in place, time the lines, and keep centerd on the star.
//!
//! It is a pure state machine (observation and time in; walk command, head pan and events
//! out), so it is tested without physics.

use super::camera::{LineFit, Observation};
use std::f64::consts::FRAC_PI_2;
use walkcal_core::gait::{BodyVelocity, WalkMode};
use walkcal_core::robot::{PassChange, RobotEventKind};

/// Tuning of the line follower.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FollowerConfig {
    /// Turn rate per rad of line angle, 1/s.
    pub k_angle: f64,
    /// Turn rate per m of line offset, rad/(s m).
    pub k_offset_turn: f64,
    /// Sideways speed per m of line offset, 1/s.
    pub k_offset_slide: f64,
    /// Largest correction turn rate, rad/s.
    pub max_turn_radps: f64,
    /// The line ends this close ahead of the trunk center: stop measuring, m.
    pub end_of_line_m: f64,
    /// Start slowing down when the end of the line is this close (after the last mark), m.
    pub slow_down_m: f64,
    /// Turn rate used to turn around and to search, rad/s.
    pub turn_around_radps: f64,
    /// The line unseen this long while following counts as lost, s.
    pub lost_after_s: f64,
    /// Give up searching after this long, s.
    pub search_timeout_s: f64,
    /// Frames without a mark on the row before a new mark can be timed.
    pub mark_debounce_frames: u32,
    /// After a mark, no new mark is timed for this fraction of the time the next mark needs at
    /// the requested speed (gait bob swings the view back and forth over a mark).
    pub mark_refractory_frac: f64,
    /// Centering gain on the star, 1/s.
    pub k_centre: f64,
}

impl Default for FollowerConfig {
    fn default() -> Self {
        Self {
            k_angle: 2.5,
            k_offset_turn: 4.0,
            k_offset_slide: 1.0,
            max_turn_radps: 1.0,
            end_of_line_m: 0.42,
            slow_down_m: 0.68,
            turn_around_radps: 1.2,
            lost_after_s: 0.6,
            search_timeout_s: 30.0,
            mark_debounce_frames: 2,
            mark_refractory_frac: 0.3,
            k_centre: 1.0,
        }
    }
}

/// Time the robot stands still at the end of the line before it turns, s.
const STOP_BEFORE_TURN_S: f64 = 0.6;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Stage {
    /// Following the line and timing marks.
    Following,
    /// End of line reached; turning around (forward) or pausing to reverse (lateral).
    TurningAround { since_s: f64, unseen_frames: u32 },
    /// Line lost; sweeping for it.
    Searching { since_s: f64 },
    /// Gave up.
    GaveUp,
}

/// The behavior's output for one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub(crate) struct Decision {
    /// Body velocity for the walk engine.
    pub velocity: BodyVelocity,
    /// Head pan, rad.
    pub pan_rad: f64,
    /// Events to report.
    pub events: Vec<RobotEventKind>,
    /// When the mark reported in `events` crossed the mark row (it is reported once it has
    /// gone on past the row), s.
    pub mark_t_s: Option<f64>,
}

/// Which way a tracked mark left the tracked image rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum MarkExit {
    /// Down the image: the robot walked on past it.
    Below,
    /// Up the image: the robot rocked or walked back.
    Above,
}

/// The line-following state machine.
#[derive(Debug, Clone)]
pub(crate) struct Follower {
    cfg: FollowerConfig,
    mode: WalkMode,
    speed: f64,
    /// +1 or -1: which way along the line (lateral) or which way round (rotational).
    dir: f64,
    stage: Stage,
    last_seen_s: f64,
    frames_since_mark: u32,
    prev_runs: Vec<f64>,
    width_px: f64,
    short_frames: u32,
    spacing: f64,
    last_mark_s: f64,
    /// Row of the tracked mark in the last frame.
    prev_mark_row: Option<f64>,
    /// The tracked mark crossed the mark row downwards at this time and has not been
    /// confirmed (gone on past the row) yet.
    pending_mark_s: Option<f64>,
    /// Crossing time of the mark confirmed in this frame.
    confirmed_mark_s: Option<f64>,
    /// The tracked mark has been counted already (or is one the robot has walked past).
    tracked_counted: bool,
    /// How the last tracked mark left the tracked rows, and whether it had been counted.
    last_exit: Option<(MarkExit, bool)>,
    /// Turn the heading loop commanded since the last mark (rad) and over how long (s).
    hold_rad: f64,
    hold_s: f64,
    /// Time of the last frame, s.
    last_frame_s: f64,
    /// Mark row and the rows past it that confirm a crossing.
    mark_row_px: f64,
    confirm_rows: f64,
}

impl Follower {
    /// Starts following in `mode` at requested `speed` (sign gives the direction).
    /// `spacing` is the layout's mark spacing (m, or rad for the star).
    pub fn new(
        cfg: FollowerConfig,
        mode: WalkMode,
        speed: f64,
        spacing: f64,
        t_s: f64,
        width_px: usize,
    ) -> Self {
        Self {
            cfg,
            mode,
            speed: speed.abs(),
            dir: if speed < 0.0 { -1.0 } else { 1.0 },
            stage: Stage::Following,
            last_seen_s: t_s,
            frames_since_mark: u32::MAX / 2,
            prev_runs: Vec::new(),
            width_px: width_px as f64,
            short_frames: 0,
            spacing,
            last_mark_s: f64::NEG_INFINITY,
            prev_mark_row: None,
            pending_mark_s: None,
            confirmed_mark_s: None,
            tracked_counted: false,
            last_exit: None,
            hold_rad: 0.0,
            hold_s: 0.0,
            last_frame_s: t_s,
            mark_row_px: 112.0,
            confirm_rows: 8.0,
        }
    }

    /// The walk mode.
    pub fn mode(&self) -> WalkMode {
        self.mode
    }

    /// Changes the requested speed without restarting.
    pub(crate) fn set_speed(&mut self, speed: f64) {
        self.speed = speed.abs();
    }

    /// Head pan for the current direction.
    pub(crate) fn pan_rad(&self) -> f64 {
        match self.mode {
            WalkMode::Lateral => self.dir * FRAC_PI_2,
            _ => 0.0,
        }
    }

    /// True once the search for a lost line has been given up.
    pub(crate) fn gave_up(&self) -> bool {
        self.stage == Stage::GaveUp
    }

    /// True while marks are being timed.
    pub fn measuring(&self) -> bool {
        self.stage == Stage::Following
    }

    /// Processes one frame's observation.
    pub fn update(&mut self, obs: &Observation) -> Decision {
        let mut ev = Vec::new();
        let t = obs.t_s;
        if obs.line.is_some() {
            self.last_seen_s = t;
        }
        let velocity = match self.mode {
            WalkMode::Rotational => self.update_star(obs, &mut ev),
            _ => self.update_line(obs, &mut ev),
        };
        Decision {
            velocity,
            pan_rad: self.pan_rad(),
            events: ev,
            mark_t_s: self.confirmed_mark_s.take(),
        }
    }

    /// The star's crossing debounce: a line crossing counts once the center column has been
    /// clear for a few frames, and not sooner than a fraction of the expected interval.
    fn mark_edge(&mut self, on_row: bool, t_s: f64) -> bool {
        if !on_row {
            self.frames_since_mark = self.frames_since_mark.saturating_add(1);
            return false;
        }
        let armed = self.frames_since_mark >= self.cfg.mark_debounce_frames;
        self.frames_since_mark = 0;
        let expected = self.spacing / self.speed.max(1e-3);
        let edge = armed && t_s - self.last_mark_s >= self.cfg.mark_refractory_frac * expected;
        if edge {
            self.last_mark_s = t_s;
            self.confirmed_mark_s = Some(t_s);
        }
        edge
    }

    /// Sets the image row marks are timed on and how far past it a mark must go to count.
    pub(crate) fn set_mark_rows(&mut self, mark_row_px: f64, confirm_rows: f64) {
        self.mark_row_px = mark_row_px;
        self.confirm_rows = confirm_rows;
    }

    /// Tracks the mark nearest the mark row from frame to frame. A mark counts once it has
    /// crossed the row downwards (the robot walking towards it) and gone on `confirm_rows`
    /// past it (or out of the tracked rows below it); its time is that of its last downward
    /// crossing. The tracked rows hold one mark at a time (the marks are far more rows apart),
    /// so a mark that leaves them and comes back the way it went is the same mark: the gait
    /// bob, camera shake or a rocking gait that swings it back over the row moves its time
    /// before it counts, and cannot count it again after. A mark that comes in from below is
    /// one the robot has passed; only one that comes in from above after the last one left
    /// below is new (or the first one seen in a pass, wherever it is).
    fn track_mark(&mut self, row: Option<f64>, t_s: f64) -> bool {
        let r0 = self.mark_row_px;
        let prev = self.prev_mark_row;
        self.prev_mark_row = row;
        match (prev, row) {
            (Some(p), Some(r)) => {
                if p < r0 && r >= r0 && !self.tracked_counted {
                    self.pending_mark_s = Some(t_s);
                }
                if r >= r0 + self.confirm_rows {
                    return self.confirm_pending();
                }
                false
            }
            (Some(p), None) if p >= r0 => {
                let counted = self.confirm_pending();
                self.last_exit = Some((MarkExit::Below, self.tracked_counted));
                counted
            }
            (Some(_), None) => {
                self.last_exit = Some((MarkExit::Above, self.tracked_counted));
                false
            }
            (None, Some(r)) => {
                self.tracked_counted = match self.last_exit {
                    // The first mark seen (a pass starts on a mark): not counted yet.
                    None => false,
                    Some(_) if r >= r0 => true,
                    Some((MarkExit::Above, counted)) => counted,
                    Some((MarkExit::Below, _)) => false,
                };
                if self.tracked_counted {
                    self.pending_mark_s = None;
                }
                false
            }
            (None, None) => false,
        }
    }

    /// Forgets the tracked mark (the view changes: a turnaround).
    fn forget_mark(&mut self) {
        self.prev_mark_row = None;
        self.pending_mark_s = None;
        self.tracked_counted = false;
        self.last_exit = None;
    }

    fn confirm_pending(&mut self) -> bool {
        let Some(t) = self.pending_mark_s.take() else {
            return false;
        };
        self.tracked_counted = true;
        let expected = self.spacing / self.speed.max(1e-3);
        if t - self.last_mark_s < self.cfg.mark_refractory_frac * expected {
            return false;
        }
        self.last_mark_s = t;
        self.confirmed_mark_s = Some(t);
        true
    }

    fn update_line(&mut self, obs: &Observation, ev: &mut Vec<RobotEventKind>) -> BodyVelocity {
        let c = self.cfg;
        let t = obs.t_s;
        let mark = self.track_mark(obs.nearest_mark_row, t);
        let frame_s = (t - self.last_frame_s).max(0.0);
        self.last_frame_s = t;
        match self.stage {
            Stage::Following => {
                if let Some(l) = obs.line {
                    if mark {
                        // The heading report first: a measurement may end on the mark.
                        if self.hold_s > 0.0 {
                            // Walking the other way along the line (lateral), the same drift
                            // has the other sign: report it for the positive direction.
                            let sign = if self.mode == WalkMode::Lateral {
                                self.dir
                            } else {
                                1.0
                            };
                            ev.push(RobotEventKind::HeadingHold {
                                turn_radps: sign * self.hold_rad / self.hold_s,
                                over_s: self.hold_s,
                            });
                        }
                        self.hold_rad = 0.0;
                        self.hold_s = 0.0;
                        ev.push(RobotEventKind::MarkCrossed);
                    }
                    // The end must be seen on a few frames in a row (a false blob can
                    // fool one frame).
                    if l.far_m < c.end_of_line_m && l.end_in_view {
                        self.short_frames += 1;
                    } else {
                        self.short_frames = 0;
                    }
                    if self.short_frames >= 3 {
                        self.short_frames = 0;
                        ev.push(RobotEventKind::Pass {
                            change: PassChange::EndOfLine,
                        });
                        self.stage = Stage::TurningAround {
                            since_s: t,
                            unseen_frames: 0,
                        };
                        self.forget_mark();
                        self.hold_rad = 0.0;
                        self.hold_s = 0.0;
                        return BodyVelocity::default();
                    }
                    let mut v = self.follow_velocity(&l);
                    self.hold_rad += v.turn_radps * frame_s;
                    self.hold_s += frame_s;
                    if l.end_in_view && l.far_m < c.slow_down_m {
                        // Past the last mark: slow down so that stopping does not topple.
                        let k = ((l.far_m - c.end_of_line_m) / (c.slow_down_m - c.end_of_line_m))
                            .clamp(0.3, 1.0);
                        v.forward_mps *= k;
                        v.lateral_mps *= k;
                    }
                    v
                } else if t - self.last_seen_s > c.lost_after_s {
                    ev.push(RobotEventKind::Pass {
                        change: PassChange::LineLost,
                    });
                    self.stage = Stage::Searching { since_s: t };
                    BodyVelocity::default()
                } else {
                    // Brief dropout: keep going straight.
                    self.view_velocity(self.speed, 0.0, 0.0)
                }
            }
            Stage::TurningAround {
                since_s,
                mut unseen_frames,
            } => {
                if self.mode == WalkMode::Lateral {
                    // Reverse: stand briefly, pan the head the other way, go back.
                    if t - since_s >= 0.4 {
                        self.dir = -self.dir;
                        self.stage = Stage::Following;
                        self.last_seen_s = t;
                        ev.push(RobotEventKind::Pass {
                            change: PassChange::Resumed,
                        });
                    }
                    return BodyVelocity::default();
                }
                match obs.line {
                    _ if t - since_s < STOP_BEFORE_TURN_S => {
                        // Come to a stop before turning in place.
                        self.stage = Stage::TurningAround {
                            since_s,
                            unseen_frames,
                        };
                        return BodyVelocity::default();
                    }
                    None => unseen_frames += 1,
                    Some(l) => {
                        if unseen_frames >= 5 && l.angle_rad.abs() < 0.2 && l.far_m > 0.6 {
                            self.stage = Stage::Following;
                            ev.push(RobotEventKind::Pass {
                                change: PassChange::Resumed,
                            });
                            return self.follow_velocity(&l);
                        }
                    }
                }
                if t - since_s > c.search_timeout_s {
                    self.stage = Stage::Searching { since_s: t };
                    ev.push(RobotEventKind::Pass {
                        change: PassChange::LineLost,
                    });
                } else {
                    self.stage = Stage::TurningAround {
                        since_s,
                        unseen_frames,
                    };
                }
                BodyVelocity {
                    turn_radps: c.turn_around_radps,
                    ..Default::default()
                }
            }
            Stage::Searching { since_s } => {
                if let Some(l) = obs.line
                    && l.far_m > c.end_of_line_m
                {
                    self.stage = Stage::Following;
                    ev.push(RobotEventKind::Pass {
                        change: PassChange::LineFound,
                    });
                    return self.follow_velocity(&l);
                }
                if t - since_s > c.search_timeout_s {
                    self.stage = Stage::GaveUp;
                    ev.push(RobotEventKind::Fault {
                        message: format!(
                            "line not found after searching for {:.0} s",
                            c.search_timeout_s
                        ),
                    });
                    return BodyVelocity::default();
                }
                // Sweep left and right with growing amplitude: 1 s, 2 s, 3 s, ...
                let el = t - since_s;
                let k = (((8.0 * el + 1.0).sqrt() - 1.0) / 2.0).floor();
                let sign = if (k as i64) % 2 == 0 { 1.0 } else { -1.0 };
                BodyVelocity {
                    turn_radps: sign * 0.6,
                    ..Default::default()
                }
            }
            Stage::GaveUp => BodyVelocity::default(),
        }
    }

    /// Velocity in the view frame (x along the pan direction) to the robot frame.
    fn view_velocity(&self, along: f64, across: f64, turn: f64) -> BodyVelocity {
        let (s, c) = self.pan_rad().sin_cos();
        BodyVelocity {
            forward_mps: c * along - s * across,
            lateral_mps: s * along + c * across,
            turn_radps: turn,
        }
    }

    fn follow_velocity(&self, l: &LineFit) -> BodyVelocity {
        let c = self.cfg;
        let forward = self.mode == WalkMode::Forward;
        let turn_from_offset = if forward {
            c.k_offset_turn * l.offset_m
        } else {
            0.0
        };
        let turn =
            (c.k_angle * l.angle_rad + turn_from_offset).clamp(-c.max_turn_radps, c.max_turn_radps);
        let slide = c.k_offset_slide * l.offset_m;
        self.view_velocity(self.speed, slide, turn)
    }

    fn update_star(&mut self, obs: &Observation, ev: &mut Vec<RobotEventKind>) -> BodyVelocity {
        let c = self.cfg;
        let cx = 0.5 * self.width_px;
        // A line crosses the center column when a run center changes side between frames.
        let crossed = obs.row_runs_px.iter().any(|&u| {
            self.prev_runs
                .iter()
                .any(|&p| (u - p).abs() < 60.0 && ((p < cx && u >= cx) || (p >= cx && u < cx)))
        });
        if crossed && self.mark_edge(true, obs.t_s) {
            ev.push(RobotEventKind::MarkCrossed);
        } else if !crossed {
            self.mark_edge(false, obs.t_s);
        }
        self.prev_runs.clone_from(&obs.row_runs_px);
        let mut v = BodyVelocity {
            turn_radps: self.dir * self.speed,
            ..Default::default()
        };
        if let Some(l) = obs.line {
            // The line is radial: the robot is off the star center by offset*cos(angle)
            // across it. Move back towards the line.
            let (s, co) = l.angle_rad.sin_cos();
            let d = l.offset_m * co;
            v.forward_mps = -c.k_centre * d * s;
            v.lateral_mps = c.k_centre * d * co;
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(t: f64, line: Option<LineFit>, mark: bool) -> Observation {
        obs_row(t, line, mark.then_some(112.0))
    }

    /// A frame with the tracked mark at image row `row` (the mark row is 112).
    fn obs_row(t: f64, line: Option<LineFit>, row: Option<f64>) -> Observation {
        Observation {
            t_s: t,
            line,
            mark_on_row: row.is_some_and(|r| (r - 112.0).abs() <= 2.0),
            nearest_mark_row: row,
            row_runs_px: vec![],
        }
    }

    fn line(offset: f64, angle: f64, far: f64) -> Option<LineFit> {
        Some(LineFit {
            offset_m: offset,
            angle_rad: angle,
            near_m: 0.3,
            far_m: far,
            rows: 30,
            end_in_view: far < 0.9,
        })
    }

    /// Forward at 0.2 m/s on 0.2 m marks, from t = 0, with the ERS-7 image width.
    fn forward_follower() -> Follower {
        Follower::new(
            FollowerConfig::default(),
            WalkMode::Forward,
            0.2,
            0.2,
            0.0,
            208,
        )
    }

    #[test]
    fn steers_towards_the_line() {
        let mut f = forward_follower();
        let d = f.update(&obs(0.0, line(0.05, 0.0, 1.0), false));
        assert!(d.velocity.turn_radps > 0.0 && d.velocity.lateral_mps > 0.0);
        let d = f.update(&obs(0.03, line(0.0, -0.1, 1.0), false));
        assert!(d.velocity.turn_radps < 0.0);
        assert!((d.velocity.forward_mps - 0.2).abs() < 1e-12);
    }

    #[test]
    fn a_mark_is_timed_once_and_the_end_of_line_stops_measuring() {
        let mut f = forward_follower();
        let mut marks = 0;
        // A mark walks down the image over the row, swings back up over it (gait bob or a
        // rocking gait) and down again, goes on past the row and leaves; then the next mark.
        let frames = [
            (0.00, Some(100.0)),
            (0.03, Some(106.0)),
            (0.07, Some(111.0)),
            (0.10, Some(113.0)), // first downward crossing
            (0.13, Some(110.0)), // back above the row
            (0.17, Some(114.0)), // crosses again: this is the time that counts
            (0.20, Some(118.0)),
            (0.23, Some(121.0)), // 8 rows past: counted
            (0.27, Some(124.0)),
            (0.30, None),        // left below
            (0.80, Some(100.0)), // the next mark comes into the rows
            (0.90, Some(108.0)),
            (1.00, Some(113.0)),
            (1.05, None), // lost right after the row (left below): counted
        ];
        let mut times = Vec::new();
        for (t, row) in frames {
            let d = f.update(&obs_row(t, line(0.0, 0.0, 1.0), row));
            marks += d
                .events
                .iter()
                .filter(|e| **e == RobotEventKind::MarkCrossed)
                .count();
            times.extend(d.mark_t_s);
        }
        assert_eq!(times, vec![0.17, 1.0]);
        assert_eq!(marks, 2);
        for k in 0..2 {
            let d = f.update(&obs(1.1 + k as f64 / 30.0, line(0.0, 0.0, 0.3), false));
            assert!(d.events.is_empty() && f.measuring());
        }
        let d = f.update(&obs(1.2, line(0.0, 0.0, 0.3), false));
        assert!(d.events.contains(&RobotEventKind::Pass {
            change: PassChange::EndOfLine
        }));
        assert!(!f.measuring());
    }

    #[test]
    fn a_rocking_gait_cannot_count_a_mark_twice() {
        // A gait that rocks the robot to and fro by more than the tracked rows (the lateral
        // set of issue 3's note that "walked" 0.43 m/s on marks and 0.045 in truth).
        let mut f = forward_follower();
        let frames = [
            (0.0, Some(100.0)),
            (1.0, Some(113.0)), // crosses the row
            (1.1, Some(122.0)), // past it: counted, stamped 1.0
            (1.2, Some(100.0)), // camera shake: the same mark jumps up the image
            (1.3, Some(115.0)), // and crosses again
            (1.4, Some(124.0)),
            (1.5, None),        // carried out below
            (1.7, Some(125.0)), // rocked back: it comes in from below
            (1.8, Some(105.0)), // back over the row
            (1.9, None),        // and out above
            (2.1, Some(98.0)),  // back in from above: still the same mark
            (2.2, Some(114.0)), // crosses down
            (2.3, Some(126.0)), // past the confirm rows
            (2.4, None),        // gone below
            (3.0, Some(99.0)),  // the next mark, from above
            (3.5, Some(113.0)), // crosses: 3.5
            (3.6, Some(121.0)), // counted
        ];
        let times: Vec<f64> = frames
            .iter()
            .filter_map(|&(t, row)| f.update(&obs_row(t, line(0.0, 0.0, 1.0), row)).mark_t_s)
            .collect();
        assert_eq!(times, vec![1.0, 3.5]);
    }

    #[test]
    fn lost_line_starts_a_search_and_a_found_line_ends_it() {
        let mut f = forward_follower();
        f.update(&obs(0.0, line(0.0, 0.0, 1.0), false));
        let d = f.update(&obs(1.0, None, false));
        assert!(d.events.contains(&RobotEventKind::Pass {
            change: PassChange::LineLost
        }));
        let d = f.update(&obs(1.5, None, false));
        assert!(d.velocity.turn_radps.abs() > 0.0 && d.velocity.forward_mps == 0.0);
        let d = f.update(&obs(2.0, line(0.0, 0.0, 1.0), false));
        assert!(d.events.contains(&RobotEventKind::Pass {
            change: PassChange::LineFound
        }));
    }
}
