//! Operator control of a running job: pause, pace, abort and emergency stop, in one place.
//!
//! The operator's wishes sit in a [`RunControl`] shared with the thread that runs the job; the
//! job's robot is wrapped in [`Controlled`], which obeys them before each step of robot time,
//! so every job (a calibration, a layout check, odometry sampling, a localization run) pauses,
//! paces and stops alike without knowing about it. A paused walk is stood, and walked again on
//! resume with a [`PassChange::Interrupted`] event, so a measurement does not time an interval
//! across the pause. The other way, the wrapper keeps the robot's latest battery charge in the
//! control, for the operator's screen.

use crate::gait::WalkParams;
use crate::robot::{
    GroundTruth, PassChange, Robot, RobotError, RobotEvent, RobotEventKind, RobotInfo, WalkCommand,
};
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// What the operator wants of a running job, shared with the thread that runs it. The job's
/// robot, wrapped in [`Controlled`], looks at it before every step of robot time.
#[derive(Debug, Default)]
pub struct RunControl {
    state: AtomicU8,
    pace_x: AtomicU32,
    /// The robot's latest battery charge, in thousandths plus one (0: not reported yet).
    battery_milli: AtomicU32,
}

/// The run goes on.
const RUN: u8 = 0;
/// The robot stands until resumed.
const PAUSE: u8 = 1;
/// Stop the run.
const ABORT: u8 = 2;
/// Emergency stop: motors hold, the run stops.
const ESTOP: u8 = 3;

impl RunControl {
    /// A control that lets the run go as fast as the robot allows.
    pub fn new() -> Self {
        Self::default()
    }
    /// Pauses (true) or resumes (false) the run.
    pub fn set_paused(&self, paused: bool) {
        let _ = self.state.compare_exchange(
            if paused { RUN } else { PAUSE },
            if paused { PAUSE } else { RUN },
            Ordering::SeqCst,
            Ordering::SeqCst,
        );
    }
    /// Whether the run is paused.
    pub fn paused(&self) -> bool {
        self.state.load(Ordering::SeqCst) == PAUSE
    }
    /// Asks the run to stop at the next tick.
    pub fn abort(&self) {
        let _ = self
            .state
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |s| {
                (s != ESTOP).then_some(ABORT)
            });
    }
    /// Emergency stop: the robot's motors hold at the next tick and the run stops.
    pub fn estop(&self) {
        self.state.store(ESTOP, Ordering::SeqCst);
    }
    /// Simulated robot time per wall second (1, 10, ...); 0 runs as fast as the machine can.
    pub fn set_pace(&self, robot_per_wall: u32) {
        self.pace_x.store(robot_per_wall, Ordering::SeqCst);
    }
    /// The pace (0: as fast as possible).
    pub fn pace(&self) -> u32 {
        self.pace_x.load(Ordering::SeqCst)
    }
    /// The robot's latest battery charge (0..1), if it has reported one.
    pub fn battery_frac(&self) -> Option<f64> {
        match self.battery_milli.load(Ordering::SeqCst) {
            0 => None,
            m => Some(f64::from(m - 1) / 1000.0),
        }
    }
    /// Keeps the robot's battery charge (0..1) as it reported it.
    fn set_battery(&self, frac: f64) {
        let m = (frac.clamp(0.0, 1.0) * 1000.0).round() as u32 + 1;
        self.battery_milli.store(m, Ordering::SeqCst);
    }
}

/// A robot that obeys a [`RunControl`]: before each step of robot time it stops for a pause
/// (and walks on after it), stops the run on an abort, holds the motors on an e-stop, and keeps
/// robot time to the pace asked for.
pub struct Controlled<'r> {
    robot: &'r mut dyn Robot,
    control: Arc<RunControl>,
    /// The walk in progress, walked again after a pause.
    walking: Option<WalkCommand>,
    /// Wall clock, robot clock and pace when pacing started.
    pace_origin: Option<(Instant, f64, u32)>,
}

impl<'r> Controlled<'r> {
    /// `robot`, obeying `control`.
    pub fn new(robot: &'r mut dyn Robot, control: Arc<RunControl>) -> Self {
        Self {
            robot,
            control,
            walking: None,
            pace_origin: None,
        }
    }

    /// Obeys the control; returns true when the robot stood for a pause.
    fn obey(&mut self) -> Result<bool, RobotError> {
        let mut paused = false;
        loop {
            match self.control.state.load(Ordering::SeqCst) {
                ABORT => {
                    self.robot.stop()?;
                    return Err(RobotError::Aborted);
                }
                ESTOP => {
                    self.robot.estop()?;
                    return Err(RobotError::EStopped);
                }
                PAUSE => {
                    if !paused {
                        self.robot.stop()?;
                        paused = true;
                    }
                    self.pace_origin = None;
                    std::thread::sleep(Duration::from_millis(20));
                }
                _ => break,
            }
        }
        if paused && let Some(walk) = self.walking {
            self.robot.walk(walk)?;
        }
        // Pacing: keep robot time at most `pace` times wall time.
        let pace = self.control.pace();
        let now_robot = self.robot.time_s();
        match self.pace_origin {
            Some((wall0, robot0, p)) if p == pace && pace > 0 => {
                let due = Duration::from_secs_f64((now_robot - robot0) / pace as f64);
                let spent = wall0.elapsed();
                if due > spent {
                    std::thread::sleep(due - spent);
                }
            }
            _ => self.pace_origin = Some((Instant::now(), now_robot, pace)),
        }
        Ok(paused && self.walking.is_some())
    }
}

impl Robot for Controlled<'_> {
    fn info(&self) -> RobotInfo {
        self.robot.info()
    }

    fn set_params(&mut self, params: &WalkParams) -> Result<(), RobotError> {
        self.robot.set_params(params)
    }

    fn walk(&mut self, cmd: WalkCommand) -> Result<(), RobotError> {
        self.robot.walk(cmd)?;
        self.walking = Some(cmd);
        Ok(())
    }

    fn stop(&mut self) -> Result<(), RobotError> {
        self.walking = None;
        self.robot.stop()
    }

    fn estop(&mut self) -> Result<(), RobotError> {
        self.walking = None;
        self.robot.estop()
    }

    fn get_up(&mut self) -> Result<(), RobotError> {
        self.walking = None;
        self.robot.get_up()
    }

    fn swap_battery(&mut self) -> Result<bool, RobotError> {
        self.walking = None;
        self.robot.swap_battery()
    }

    fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError> {
        let interrupted = self.obey()?;
        let mut events = Vec::new();
        if interrupted {
            events.push(RobotEvent {
                t_s: self.robot.time_s(),
                kind: RobotEventKind::Pass {
                    change: PassChange::Interrupted,
                },
            });
        }
        let more = self.robot.advance(dt_s)?;
        if let Some(b) = more.iter().rev().find_map(|e| match e.kind {
            RobotEventKind::Status { battery_frac, .. } => Some(battery_frac),
            _ => None,
        }) {
            self.control.set_battery(b);
        }
        // A robot that stopped by itself (its fall guard, a fall) is not walked on after a
        // pause.
        if more.iter().any(|e| {
            matches!(
                e.kind,
                RobotEventKind::Stumbled { .. } | RobotEventKind::Fault { .. }
            )
        }) {
            self.walking = None;
        }
        events.extend(more);
        Ok(events)
    }

    fn time_s(&self) -> f64 {
        self.robot.time_s()
    }

    fn ground_truth(&self) -> Option<GroundTruth> {
        self.robot.ground_truth()
    }

    fn hold_for_operator(&mut self) -> bool {
        self.control.set_paused(true);
        true
    }
}

#[cfg(test)]
mod tests {
    //! Under a run control, a pause stops robot time in every job (shown on the layout check,
    //! whose own loop used to ignore it), the paused pass is walked again so the check still
    //! finds every mark, an abort ends the job with `Aborted`, and a flat battery asks the
    //! control to hold the robot. All on the scripted fake robot.
    use super::*;
    use crate::event::VecSink;
    use crate::gait::WalkMode;
    use crate::robot::fake::FakeRobot;
    use std::sync::atomic::AtomicU64;

    /// A robot whose clock the test can read from another thread.
    struct Published {
        inner: FakeRobot,
        clock: Arc<AtomicU64>,
    }

    impl Robot for Published {
        fn info(&self) -> RobotInfo {
            self.inner.info()
        }
        fn set_params(&mut self, p: &WalkParams) -> Result<(), RobotError> {
            self.inner.set_params(p)
        }
        fn walk(&mut self, cmd: WalkCommand) -> Result<(), RobotError> {
            self.inner.walk(cmd)
        }
        fn stop(&mut self) -> Result<(), RobotError> {
            self.inner.stop()
        }
        fn estop(&mut self) -> Result<(), RobotError> {
            self.inner.estop()
        }
        fn get_up(&mut self) -> Result<(), RobotError> {
            self.inner.get_up()
        }
        fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError> {
            let e = self.inner.advance(dt_s);
            self.clock
                .store(self.inner.time_s().to_bits(), Ordering::SeqCst);
            e
        }
        fn time_s(&self) -> f64 {
            self.inner.time_s()
        }
    }

    fn clock_of(c: &AtomicU64) -> f64 {
        f64::from_bits(c.load(Ordering::SeqCst))
    }

    fn wait_until(what: &str, f: impl Fn() -> bool) {
        let t0 = Instant::now();
        while !f() {
            assert!(t0.elapsed() < Duration::from_secs(30), "waited for {what}");
            std::thread::sleep(Duration::from_millis(2));
        }
    }

    #[test]
    fn a_pause_stops_robot_time_in_a_layout_check_and_the_paused_pass_is_walked_again() {
        let control = Arc::new(RunControl::new());
        // 25 robot seconds a wall second: the check takes about two wall seconds.
        control.set_pace(25);
        let clock = Arc::new(AtomicU64::new(0f64.to_bits()));
        let (c, k) = (control.clone(), clock.clone());
        let job = std::thread::spawn(move || {
            let mut fake = Published {
                inner: FakeRobot::proportional(1.0),
                clock: k,
            };
            let mut robot = Controlled::new(&mut fake, c);
            let mut sink = VecSink::default();
            crate::layout_check::verify(&mut robot, WalkMode::Forward, 11, 0.2, 0.4, 2, &mut sink)
        });
        // Into the first pass (5 s a pass at 0.4 m/s over 2 m), then pause.
        wait_until("the first pass", || clock_of(&clock) > 2.0);
        control.set_paused(true);
        std::thread::sleep(Duration::from_millis(100));
        let held = clock_of(&clock);
        std::thread::sleep(Duration::from_millis(400));
        assert_eq!(
            clock_of(&clock),
            held,
            "robot time stood still while paused"
        );
        assert!(!job.is_finished());
        control.set_paused(false);
        let report = job
            .join()
            .unwrap()
            .expect("the check finishes after the resume");
        assert!(report.ok, "{report:?}");
        assert_eq!(report.passes, 2);
        // Two whole passes after the cut one: 2.x s, the rest of the cut pass, its turnaround,
        // two passes and one more turnaround.
        assert!(clock_of(&clock) > held + 3.0 * 5.0, "{}", clock_of(&clock));
    }

    #[test]
    fn an_abort_ends_the_job_and_a_flat_battery_asks_for_a_hold() {
        let control = Arc::new(RunControl::new());
        control.abort();
        let mut fake = FakeRobot::proportional(1.0);
        let mut robot = Controlled::new(&mut fake, control.clone());
        let r = crate::layout_check::verify(
            &mut robot,
            WalkMode::Forward,
            11,
            0.2,
            0.4,
            2,
            &mut VecSink::default(),
        );
        assert!(matches!(r, Err(RobotError::Aborted)), "{r:?}");
        let control = Arc::new(RunControl::new());
        let mut robot = Controlled::new(&mut fake, control.clone());
        assert!(robot.hold_for_operator());
        assert!(control.paused());
        assert!(
            !fake.hold_for_operator(),
            "a bare robot has nobody to hold it"
        );
    }
}
