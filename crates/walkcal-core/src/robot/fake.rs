//! A scripted fake robot for fast tests: no physics, no camera, a point that walks its layout
//! at the speed a script gives for each parameter set, and falls where the script says.
//!
//! On a straight layout (forward and lateral) it walks along `marks` marks `spacing` apart,
//! crossing each at the exact time its speed gives, stops measuring at the end of the line,
//! turns around (which takes [`FakeRobot::turn_s`]) and walks back. On the star (rotational)
//! it turns in place and crosses a line every `spacing` radians. A velocity command moves it
//! open-loop. Everything else a robot says (status, tilt) it says as a real one does, so the
//! measurer, the stages, the state folding and the screens can be tested without stepping a
//! simulator; what they compute can be checked exactly against the script.

use super::{
    GroundTruth, Opened, PassChange, Robot, RobotError, RobotEvent, RobotEventKind, RobotInfo,
    RobotOpener, Setup, WalkCommand,
};
use crate::gait::{WalkMode, WalkParams};
use std::sync::Arc;

/// What a set does when asked to walk at a requested speed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Walked {
    /// The speed it walks, m/s (rad/s on the star).
    pub speed: f64,
    /// Walking this long with the set at this request without a stop, it falls, s (None: it
    /// never falls). The same set sent again, or the same request, goes on counting: a real
    /// robot does not start afresh because it was told again what it is doing.
    pub falls_after_s: Option<f64>,
    /// Walking this long with the set at this request without a stop, it tips and its fall
    /// guard stops the walk: it stands where it stopped, s (None: it never stumbles; a fall
    /// that comes first wins).
    pub stumbles_after_s: Option<f64>,
    /// Walking this long with the set, it loses its line and searches for it without end
    /// (no more marks) until it is told to walk again, s (None: it never loses it).
    pub loses_line_after_s: Option<f64>,
}

impl Walked {
    /// Walks at `speed` and never falls.
    pub fn at(speed: f64) -> Self {
        Self {
            speed,
            falls_after_s: None,
            stumbles_after_s: None,
            loses_line_after_s: None,
        }
    }
}

/// The script: what a set does at a requested speed.
pub type Script = Arc<dyn Fn(&WalkParams, f64) -> Walked + Send + Sync>;

/// What the fake robot is doing.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Activity {
    Standing,
    /// Walking the layout in `dir` (+1 or -1).
    Following {
        dir: f64,
    },
    /// Turning around at the end of the line until robot time `until_s`, then walking `dir`.
    TurningAround {
        until_s: f64,
        dir: f64,
    },
    /// Walking open-loop.
    Open,
    /// Lost its line: turns in place looking for it, crossing no marks.
    Searching,
    Fallen,
    EStopped,
}

/// The scripted fake robot.
pub struct FakeRobot {
    /// The id it answers with ("fake" unless set).
    pub id: String,
    script: Script,
    mode: WalkMode,
    /// Mark spacing, m (rad on the star).
    spacing: f64,
    /// Marks on the line (the star has no end).
    marks: usize,
    /// Time a turnaround at the end of the line takes, s.
    pub turn_s: f64,
    /// Robot time an operator takes to pick the robot up after a fall, s.
    pub get_up_s: f64,
    t_s: f64,
    /// Position along the line from its first mark, m (the turned angle on the star, rad).
    pos: f64,
    /// The mark last crossed (or stood at), counted from the first.
    mark: i64,
    /// Open-loop pose (x m, y m, heading rad) and velocity (m/s, m/s, rad/s).
    pose: (f64, f64, f64),
    velocity: (f64, f64, f64),
    params: WalkParams,
    /// What the current set does at the current request.
    walked: Walked,
    activity: Activity,
    /// Walking time with the current set at the current request without a stop, s.
    walked_s: f64,
    /// The current request of a line walk.
    request: f64,
    next_status_s: f64,
}

impl FakeRobot {
    /// A fake robot walking the layout of `mode` (`marks` marks, `spacing` apart: m, or rad
    /// on the star) as `script` says.
    pub fn new(mode: WalkMode, marks: usize, spacing: f64, script: Script) -> Self {
        Self {
            id: "fake".into(),
            script,
            mode,
            spacing,
            marks: marks.max(2),
            turn_s: 2.0,
            get_up_s: 20.0,
            t_s: 0.0,
            pos: 0.0,
            mark: 0,
            pose: (0.0, 0.0, 0.0),
            velocity: (0.0, 0.0, 0.0),
            params: WalkParams::default(),
            walked: Walked::at(0.0),
            activity: Activity::Standing,
            walked_s: 0.0,
            request: f64::NAN,
            next_status_s: 1.0,
        }
    }

    /// A forward-walking fake robot on a line of 11 marks 0.2 m apart whose every set walks
    /// at the requested speed times `gain` and never falls.
    pub fn proportional(gain: f64) -> Self {
        Self::new(
            WalkMode::Forward,
            11,
            0.2,
            Arc::new(move |_, requested| Walked::at(requested * gain)),
        )
    }

    /// The layout's mark spacing, m (rad on the star).
    pub fn mark_spacing(&self) -> f64 {
        self.spacing
    }

    fn star(&self) -> bool {
        self.mode == WalkMode::Rotational
    }

    /// Length of the line, m.
    fn length(&self) -> f64 {
        self.spacing * (self.marks - 1) as f64
    }

    /// Moves the robot on by at most `dt`, stopping at the next thing that happens (a mark, a
    /// fall, the end of a turnaround).
    fn step(&mut self, dt: f64, out: &mut Vec<RobotEvent>) {
        match self.activity {
            Activity::Following { dir } => {
                let v = self.walked.speed.abs().max(1e-9);
                let mut h = dt;
                let falls_in = self
                    .walked
                    .falls_after_s
                    .map(|f| (f - self.walked_s).max(0.0));
                // The step ends at the first of them; at a tie the fall comes first, then the
                // stumble (the order of the checks below).
                let stumbles_in = self
                    .walked
                    .stumbles_after_s
                    .map(|f| (f - self.walked_s).max(0.0));
                let loses_line_in = self
                    .walked
                    .loses_line_after_s
                    .map(|f| (f - self.walked_s).max(0.0));
                for t in falls_in.into_iter().chain(stumbles_in).chain(loses_line_in) {
                    h = h.min(t);
                }
                // The next mark ahead.
                let next_mark = self.mark + dir as i64;
                let next = next_mark as f64 * self.spacing;
                let to_next = (next - self.pos).abs() / v;
                let crossed = to_next <= h;
                if crossed {
                    h = to_next;
                }
                self.pos = if crossed {
                    next
                } else {
                    self.pos + dir * v * h
                };
                self.walked_s += h;
                self.t_s += h;
                if crossed {
                    self.mark = next_mark;
                    out.push(self.event(RobotEventKind::MarkCrossed));
                    let at_end = !self.star()
                        && ((dir > 0.0 && self.mark >= self.marks as i64 - 1)
                            || (dir < 0.0 && self.mark <= 0));
                    if at_end {
                        out.push(self.event(RobotEventKind::Pass {
                            change: PassChange::EndOfLine,
                        }));
                        self.activity = Activity::TurningAround {
                            until_s: self.t_s + self.turn_s,
                            dir: -dir,
                        };
                    }
                } else if falls_in.is_some_and(|f| f <= h) {
                    self.activity = Activity::Fallen;
                    out.push(self.event(RobotEventKind::Fault {
                        message: "robot fell over".into(),
                    }));
                } else if stumbles_in.is_some_and(|f| f <= h) {
                    self.activity = Activity::Standing;
                    out.push(self.event(RobotEventKind::Stumbled { tilt_rad: 0.4 }));
                } else if loses_line_in.is_some_and(|f| f <= h) {
                    self.activity = Activity::Searching;
                    out.push(self.event(RobotEventKind::Pass {
                        change: PassChange::LineLost,
                    }));
                }
            }
            Activity::TurningAround { until_s, dir } => {
                let h = dt.min((until_s - self.t_s).max(0.0));
                self.t_s += h;
                if self.t_s >= until_s - 1e-12 {
                    out.push(self.event(RobotEventKind::Pass {
                        change: PassChange::Resumed,
                    }));
                    self.activity = Activity::Following { dir };
                }
            }
            Activity::Open => {
                let (vx, vy, w) = self.velocity;
                let (x, y, th) = self.pose;
                self.pose = (
                    x + (vx * th.cos() - vy * th.sin()) * dt,
                    y + (vx * th.sin() + vy * th.cos()) * dt,
                    th + w * dt,
                );
                self.t_s += dt;
            }
            Activity::Standing | Activity::Searching | Activity::Fallen | Activity::EStopped => {
                self.t_s += dt;
            }
        }
    }

    fn event(&self, kind: RobotEventKind) -> RobotEvent {
        RobotEvent {
            t_s: self.t_s,
            kind,
        }
    }

    /// Refuses to walk when fallen or e-stopped.
    fn ready(&self) -> Result<(), RobotError> {
        match self.activity {
            Activity::Fallen => Err(RobotError::Fell { t_s: self.t_s }),
            Activity::EStopped => Err(RobotError::EStopped),
            _ => Ok(()),
        }
    }
}

impl Robot for FakeRobot {
    fn info(&self) -> RobotInfo {
        RobotInfo {
            id: self.id.clone(),
            modes: vec![self.mode],
            has_ground_truth: true,
            can_swap_battery: false,
        }
    }

    fn set_params(&mut self, params: &WalkParams) -> Result<(), RobotError> {
        if *params != self.params {
            self.walked_s = 0.0;
        }
        self.params = *params;
        Ok(())
    }

    fn walk(&mut self, cmd: WalkCommand) -> Result<(), RobotError> {
        self.ready()?;
        match cmd {
            WalkCommand::FollowLine { mode, speed } => {
                if mode != self.mode {
                    return Err(RobotError::BadParams(format!(
                        "the fake robot stands at the {} layout",
                        self.mode
                    )));
                }
                self.walked = (self.script)(&self.params, speed);
                let walking = matches!(
                    self.activity,
                    Activity::Following { .. } | Activity::TurningAround { .. }
                );
                if !walking || speed != self.request {
                    self.walked_s = 0.0;
                }
                self.request = speed;
                if !walking {
                    let dir = if self.star() || self.pos < self.length() / 2.0 {
                        1.0
                    } else {
                        -1.0
                    };
                    self.activity = Activity::Following { dir };
                }
            }
            WalkCommand::Velocity(v) => {
                self.velocity = (v.forward_mps, v.lateral_mps, v.turn_radps);
                self.activity = Activity::Open;
            }
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), RobotError> {
        if !matches!(self.activity, Activity::Fallen | Activity::EStopped) {
            self.activity = Activity::Standing;
        }
        Ok(())
    }

    fn estop(&mut self) -> Result<(), RobotError> {
        self.activity = Activity::EStopped;
        Ok(())
    }

    fn get_up(&mut self) -> Result<(), RobotError> {
        if self.activity == Activity::EStopped {
            return Err(RobotError::EStopped);
        }
        // Carried back to the start of the layout; the clock runs meanwhile.
        self.t_s += self.get_up_s;
        self.pos = 0.0;
        self.mark = 0;
        self.walked_s = 0.0;
        self.activity = Activity::Standing;
        Ok(())
    }

    fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError> {
        let mut out = Vec::new();
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Ok(out);
        }
        let end = self.t_s + dt_s;
        while self.t_s < end - 1e-12 {
            let h = (end - self.t_s).min(self.next_status_s - self.t_s).max(0.0);
            self.step(h, &mut out);
            if self.t_s >= self.next_status_s - 1e-12 {
                out.push(self.event(RobotEventKind::Status {
                    battery_frac: 1.0,
                    temperature_c: 30.0,
                }));
                out.push(self.event(RobotEventKind::Tilt { peak_rad: 0.02 }));
                self.next_status_s += 1.0;
            }
        }
        self.t_s = end;
        Ok(out)
    }

    fn time_s(&self) -> f64 {
        self.t_s
    }

    fn ground_truth(&self) -> Option<GroundTruth> {
        let (x, y, yaw) = match (self.activity, self.star()) {
            (Activity::Open, _) => self.pose,
            (_, true) => (0.0, 0.0, self.pos),
            (_, false) => (self.pos, 0.0, 0.0),
        };
        Some(GroundTruth {
            t_s: self.t_s,
            x_m: x,
            y_m: y,
            z_m: 0.2,
            yaw_rad: yaw,
            roll_rad: 0.0,
            pitch_rad: 0.0,
            fallen: self.activity == Activity::Fallen,
        })
    }
}

/// Opens fake robots that all follow one script, on a line of `marks` marks `spacing` apart
/// (or the star for rotational walking, a line every `spacing` radians).
pub struct FakeOpener {
    /// The script every robot follows.
    pub script: Script,
    /// Marks on the line.
    pub marks: usize,
    /// Their spacing, m (rad on the star).
    pub spacing: f64,
    /// The id the robots answer with (None: "fake").
    pub id: Option<String>,
}

impl RobotOpener for FakeOpener {
    fn open(&self, setup: &Setup) -> Result<Opened, RobotError> {
        let mut r = FakeRobot::new(setup.mode, self.marks, self.spacing, self.script.clone());
        if let Some(id) = &self.id {
            r.id = id.clone();
        }
        if let Some(start) = setup.start {
            r.pose = start;
        }
        Ok((Box::new(r), self.spacing))
    }

    fn concurrent(&self) -> bool {
        true
    }

    fn rebuildable(&self) -> bool {
        true
    }
}

/// A robot for tests: `robot`, whose events pass through `rewrite` on their way out (a lost
/// line injected, a battery or motor temperature the fake robot does not have).
#[cfg(test)]
pub(crate) struct Rewritten<F: FnMut(Vec<RobotEvent>) -> Vec<RobotEvent>> {
    /// The robot whose events are rewritten.
    pub robot: FakeRobot,
    /// What its events become.
    pub rewrite: F,
}

#[cfg(test)]
impl<F: FnMut(Vec<RobotEvent>) -> Vec<RobotEvent>> Robot for Rewritten<F> {
    fn info(&self) -> RobotInfo {
        self.robot.info()
    }
    fn set_params(&mut self, p: &WalkParams) -> Result<(), RobotError> {
        self.robot.set_params(p)
    }
    fn walk(&mut self, cmd: WalkCommand) -> Result<(), RobotError> {
        self.robot.walk(cmd)
    }
    fn stop(&mut self) -> Result<(), RobotError> {
        self.robot.stop()
    }
    fn estop(&mut self) -> Result<(), RobotError> {
        self.robot.estop()
    }
    fn get_up(&mut self) -> Result<(), RobotError> {
        self.robot.get_up()
    }
    fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError> {
        Ok((self.rewrite)(self.robot.advance(dt_s)?))
    }
    fn time_s(&self) -> f64 {
        self.robot.time_s()
    }
}

#[cfg(test)]
mod tests {
    //! The fake robot crosses its marks exactly when its scripted speed says, turns around at
    //! the ends of the line, falls when scripted, and refuses to walk until picked up.
    use super::*;

    fn marks(r: &mut FakeRobot, dt: f64) -> Vec<f64> {
        r.advance(dt)
            .unwrap()
            .into_iter()
            .filter(|e| e.kind == RobotEventKind::MarkCrossed)
            .map(|e| e.t_s)
            .collect()
    }

    #[test]
    fn marks_are_crossed_at_the_scripted_speed_and_the_line_ends_in_a_turnaround() {
        let mut r = FakeRobot::proportional(0.5);
        r.walk(WalkCommand::FollowLine {
            mode: WalkMode::Forward,
            speed: 0.2,
        })
        .unwrap();
        // 0.1 m/s over marks 0.2 m apart: one every 2 s, ten to the end of the line.
        let t = marks(&mut r, 20.5);
        assert_eq!(t.len(), 10, "{t:?}");
        for (k, t) in t.iter().enumerate() {
            assert!((t - 2.0 * (k + 1) as f64).abs() < 1e-9, "{k}: {t}");
        }
        // The turnaround takes 2 s, then it walks back over the marks.
        let back = marks(&mut r, 3.6);
        assert_eq!(back.len(), 1, "{back:?}");
        assert!((back[0] - 24.0).abs() < 1e-9, "{back:?}");
    }

    #[test]
    fn a_scripted_fall_stops_the_walk_until_the_robot_is_picked_up() {
        let script: Script = Arc::new(|p: &WalkParams, v| Walked {
            speed: v,
            falls_after_s: (p.get(0) > 100.0).then_some(1.5),
            stumbles_after_s: None,
            loses_line_after_s: None,
        });
        let mut r = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
        r.set_params(&WalkParams::default().with(0, 110.0)).unwrap();
        let walk = WalkCommand::FollowLine {
            mode: WalkMode::Forward,
            speed: 0.2,
        };
        r.walk(walk).unwrap();
        let events = r.advance(3.0).unwrap();
        let fell = events
            .iter()
            .find(|e| matches!(e.kind, RobotEventKind::Fault { .. }))
            .expect("falls");
        assert!((fell.t_s - 1.5).abs() < 1e-9);
        assert!(r.ground_truth().unwrap().fallen);
        assert!(matches!(r.walk(walk), Err(RobotError::Fell { .. })));
        r.get_up().unwrap();
        assert!((r.time_s() - 23.0).abs() < 1e-9);
        r.set_params(&WalkParams::default()).unwrap();
        r.walk(walk).unwrap();
        assert_eq!(marks(&mut r, 1.05).len(), 1);
    }
}
