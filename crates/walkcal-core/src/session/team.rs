//! A team's robots calibrated at once: each robot runs its own session ([`run_session`]) on
//! its own thread, with its own log, profile and operator control, and none waits on another.
//! One robot's fault, fall, e-stop or lost link ends that robot's session only; even a panic
//! on one robot's thread is that robot's failure, not the team's.

use super::EventSink;
use super::log::LogHeader;
use super::runner::run_session;
use crate::calibrate::{CalibrationResult, Progress};
use crate::control::{Controlled, RunControl};
use crate::robot::Robot;
use std::sync::Arc;
use std::time::Instant;

/// One robot of a team session: what it runs (its header names its options, surface and
/// profile), the robot, its layout's mark spacing, where its events and progress go, and the
/// operator's control of this robot alone (pause, abort, e-stop).
pub struct Member<S, P> {
    /// The session's header (as written at the top of this robot's log).
    pub header: LogHeader,
    /// The robot.
    pub robot: Box<dyn Robot + Send>,
    /// Mark spacing of its layout, m (rad on the star).
    pub spacing: f64,
    /// Where its events go (its log).
    pub sink: S,
    /// Where its progress goes.
    pub progress: P,
    /// The operator's control of this robot (None: it runs unattended to its end).
    pub control: Option<Arc<RunControl>>,
}

/// How one robot's session ended.
pub struct Outcome<S> {
    /// The robot's id, as it gave it.
    pub robot_id: String,
    /// Its result, or why it has none (one sentence).
    pub result: Result<CalibrationResult, String>,
    /// Wall time its session took, s.
    pub wall_s: f64,
    /// Its event sink, handed back (a log writer's error is read from it); None if its
    /// thread panicked with it.
    pub sink: Option<S>,
}

/// Runs every job at once, each on a thread of its own (a team's robots: one job a robot), and
/// returns each one's value and wall time, s, in the jobs' order; a job whose thread panicked
/// gives `Err` with the panic's message, and the others are not touched by it.
pub fn run_each<'a, T: Send>(
    jobs: Vec<Box<dyn FnOnce() -> T + Send + 'a>>,
) -> Vec<(Result<T, String>, f64)> {
    let t0 = Instant::now();
    std::thread::scope(|scope| {
        let handles: Vec<_> = jobs
            .into_iter()
            .map(|job| {
                scope.spawn(move || {
                    let t = Instant::now();
                    let v = job();
                    (v, t.elapsed().as_secs_f64())
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| match h.join() {
                Ok((v, wall_s)) => (Ok(v), wall_s),
                Err(panic) => {
                    let why = panic
                        .downcast_ref::<&str>()
                        .map(|s| s.to_string())
                        .or_else(|| panic.downcast_ref::<String>().cloned())
                        .unwrap_or_default();
                    // Its own wall time is not known: the team's so far.
                    (Err(why), t0.elapsed().as_secs_f64())
                }
            })
            .collect()
    })
}

/// Runs every member's session at once, each on a thread of its own ([`run_each`]), and
/// returns how each ended, in the members' order.
pub fn run_team<S, P>(members: Vec<Member<S, P>>) -> Vec<Outcome<S>>
where
    S: EventSink + Send,
    P: Progress + Send,
{
    let ids: Vec<String> = members.iter().map(|m| m.robot.info().id).collect();
    let jobs: Vec<Box<dyn FnOnce() -> _ + Send>> = members
        .into_iter()
        .map(|mut m| {
            Box::new(move || {
                let result = match &m.control {
                    Some(c) => {
                        let mut r = Controlled::new(m.robot.as_mut(), c.clone());
                        run_session(&m.header, &mut r, m.spacing, &mut m.sink, &mut m.progress)
                    }
                    None => run_session(
                        &m.header,
                        m.robot.as_mut(),
                        m.spacing,
                        &mut m.sink,
                        &mut m.progress,
                    ),
                };
                (result.map_err(|e| e.to_string()), m.sink)
            }) as Box<dyn FnOnce() -> _ + Send>
        })
        .collect();
    run_each(jobs)
        .into_iter()
        .zip(ids)
        .map(|((done, wall_s), robot_id)| match done {
            Ok((result, sink)) => Outcome {
                robot_id,
                result,
                wall_s,
                sink: Some(sink),
            },
            Err(why) => Outcome {
                result: Err(format!(
                    "robot {robot_id}'s session stopped on an internal error ({why})"
                )),
                robot_id,
                wall_s,
                sink: None,
            },
        })
        .collect()
}

#[cfg(test)]
mod tests {
    //! Each robot of a team runs as it would alone: beside a robot that is e-stopped at once,
    //! and beside one whose every walk falls, a robot's session ends with the same result and
    //! the same events as the same session run alone (same options, same seed); a job that
    //! panics is that job's error, in its place, and the others give their values.
    use super::*;
    use crate::calibrate::{CalibrationOptions, NoProgress};
    use crate::event::{Event, VecSink};
    use crate::gait::{WalkMode, WalkParams};
    use crate::robot::fake::{FakeRobot, Script, Walked};
    use crate::venue::surface::Surface;

    fn climbing() -> Script {
        Arc::new(|p: &WalkParams, v: f64| Walked::at(v.min(0.2 + 0.002 * (p.hf_mm - 70.0))))
    }

    fn falling() -> Script {
        Arc::new(|_: &WalkParams, v: f64| Walked {
            speed: v,
            falls_after_s: Some(1.5),
            stumbles_after_s: None,
            loses_line_after_s: None,
        })
    }

    fn member(
        name: &str,
        script: Script,
        control: Option<Arc<RunControl>>,
    ) -> Member<VecSink, NoProgress> {
        let dir = std::env::temp_dir().join(format!("walkcal-team-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let mode = WalkMode::Forward;
        let header = LogHeader::new(
            "fake",
            Surface::hard(),
            mode,
            7,
            CalibrationOptions::quick(mode, 1, 7),
            &dir.join("profile.toml"),
            true,
        );
        Member {
            header,
            robot: Box::new(FakeRobot::new(mode, 11, 0.2, script)),
            spacing: 0.2,
            sink: VecSink::default(),
            progress: NoProgress,
            control,
        }
    }

    fn events(o: &Outcome<VecSink>) -> Vec<Event> {
        o.sink
            .as_ref()
            .unwrap()
            .0
            .iter()
            .map(|(_, e)| e.clone())
            .collect()
    }

    #[test]
    fn a_robot_stopped_or_falling_leaves_the_others_session_as_it_would_be_alone() {
        // The robot beside the others writes its profile to the same place as alone.
        let alone = run_team(vec![member("b", climbing(), None)]);
        let alone = &alone[0];
        let result = alone.result.as_ref().expect("the robot alone finishes");
        // Beside a robot e-stopped before it moved.
        let stopped = Arc::new(RunControl::new());
        stopped.estop();
        let team = run_team(vec![
            member("stopped", climbing(), Some(stopped)),
            member("b", climbing(), None),
        ]);
        assert!(team[0].result.is_err(), "the e-stopped robot has no result");
        assert_eq!(
            team[1].result.as_ref().unwrap(),
            &with_wall(result, &team[1])
        );
        same_events(&team[1], alone);
        // Beside a robot whose every walk falls.
        let team = run_team(vec![
            member("falls", falling(), None),
            member("b", climbing(), None),
        ]);
        let fell = events(&team[0])
            .iter()
            .filter(|e| matches!(e, Event::Measured { fell: true, .. }))
            .count();
        assert!(fell > 3, "the falling robot fell ({fell})");
        assert_eq!(
            team[1].result.as_ref().unwrap(),
            &with_wall(result, &team[1])
        );
        same_events(&team[1], alone);
    }

    #[test]
    fn a_panicking_job_is_its_own_error_and_the_others_finish() {
        let jobs: Vec<Box<dyn FnOnce() -> u32 + Send>> = vec![
            Box::new(|| 1),
            Box::new(|| panic!("link gone")),
            Box::new(|| 3),
        ];
        let out = run_each(jobs);
        assert_eq!(out[0].0, Ok(1));
        assert_eq!(out[1].0, Err("link gone".to_string()));
        assert_eq!(out[2].0, Ok(3));
    }

    fn same_events(a: &Outcome<VecSink>, b: &Outcome<VecSink>) {
        let (a, b) = (events(a), events(b));
        assert_eq!(a.len(), b.len());
        if let Some(k) = (0..a.len()).find(|&k| a[k] != b[k]) {
            panic!("event {k} differs: {:?} vs {:?}", a[k], b[k]);
        }
    }

    /// `r` with the wall time of `o`'s result (the one figure that differs run to run).
    fn with_wall(r: &CalibrationResult, o: &Outcome<VecSink>) -> CalibrationResult {
        CalibrationResult {
            wall_seconds: o.result.as_ref().unwrap().wall_seconds,
            ..r.clone()
        }
    }
}
