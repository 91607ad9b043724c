//! Resuming an interrupted session.
//!
//! A calibration is a deterministic function of its options, its seed and what the robot
//! measures. With the simulated robot the measurements are deterministic too, so a resumed run
//! re-derives the interrupted run step by step: the robot's physical state, the annealer's
//! state and its random-number position all come back exactly. [`ResumeSink`] checks every
//! re-derived event against the logged one and keeps it out of the log (it is there already);
//! from the first event past the end of the log, events are appended after a
//! [`Event::Resumed`] marker.

use super::EventSink;
use super::event::Event;
use super::log::LogRecord;
use std::collections::VecDeque;

/// Wraps the sink of a resumed run: swallows, and checks, the events the log already holds.
pub struct ResumeSink<'a> {
    inner: &'a mut dyn EventSink,
    expected: VecDeque<(usize, LogRecord)>,
    kept: usize,
    dropped_partial_line: Option<String>,
    announced: bool,
    /// Where the re-derived run first differed from the log, if it did.
    pub diverged: Option<String>,
}

impl<'a> ResumeSink<'a> {
    /// A sink that expects `logged` (with their line numbers) first, then passes events on
    /// to `inner`.
    pub fn new(
        inner: &'a mut dyn EventSink,
        logged: Vec<(usize, LogRecord)>,
        dropped_partial_line: Option<String>,
    ) -> Self {
        Self {
            inner,
            kept: logged.len(),
            expected: logged.into(),
            dropped_partial_line,
            announced: false,
            diverged: None,
        }
    }

    /// Whether every logged event has been re-derived.
    pub fn caught_up(&self) -> bool {
        self.expected.is_empty()
    }

    fn announce(&mut self, robot_s: f64) {
        if !self.announced {
            self.announced = true;
            self.inner.emit(
                robot_s,
                &Event::Resumed {
                    after_events: self.kept,
                    dropped_partial_line: self.dropped_partial_line.take(),
                },
            );
        }
    }
}

impl EventSink for ResumeSink<'_> {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        if let Some((line, logged)) = self.expected.pop_front() {
            if logged.event == *event && logged.robot_s == robot_s {
                if self.expected.is_empty() {
                    self.announce(robot_s);
                }
                return;
            }
            // Not the same run (another build, or a robot that is not deterministic): keep
            // what is logged, say where it parted, and log the new run after it.
            let why = format!(
                "the resumed run differs from the log at line {line} (logged {}, now {})",
                type_of(&logged.event),
                type_of(event)
            );
            self.expected.clear();
            self.announce(robot_s);
            self.inner.emit(
                robot_s,
                &Event::Note {
                    message: why.clone(),
                },
            );
            self.diverged = Some(why);
        }
        self.announce(robot_s);
        self.inner.emit(robot_s, event);
    }
}

fn type_of(e: &Event) -> String {
    serde_json::to_value(e)
        .ok()
        .and_then(|v| v.get("type").and_then(|t| t.as_str()).map(String::from))
        .unwrap_or_default()
}

/// Why a session cannot be resumed: one sentence naming the log.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// The log cannot be read.
    #[error(transparent)]
    Log(#[from] super::log::LogError),
    /// Another build wrote it: the re-derived run would not be the same.
    #[error(
        "log {path} was written by walkcal {written}; resuming it needs the same version (this is {here})"
    )]
    Version {
        /// The log.
        path: String,
        /// The version that wrote it.
        written: String,
        /// This version.
        here: String,
    },
    /// The session finished.
    #[error("log {0}: the session finished, there is nothing to resume")]
    Finished(String),
    /// The log is not of a calibration.
    #[error("log {path}: it is a {command} session; only a calibration can be resumed")]
    NotACalibration {
        /// The log.
        path: String,
        /// Its command.
        command: String,
    },
    /// The robot cannot be built again as it was.
    #[error(
        "robot {0} cannot be rebuilt from a log by this build: only the simulated robot (sim) can"
    )]
    NotRebuildable(String),
    /// The profile it writes is taken (another surface or mode, or it exists without force).
    #[error(transparent)]
    Profile(#[from] crate::profile::ProfileError),
    /// The log cannot be appended to.
    #[error("cannot append to log {path}: {source}")]
    Append {
        /// The log.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The resumed run failed.
    #[error(transparent)]
    Session(#[from] super::runner::SessionError),
}

/// A calibration session read back from its log, to go on where it stopped (the same for the
/// command line's `resume` and the TUI's after an e-stop): the run is derived again from its
/// start, its events checked against the log, and the log continued past its end.
pub struct Resumable {
    /// The session's header.
    pub header: super::log::LogHeader,
    /// Warnings about the log (a last line cut short).
    pub warnings: Vec<String>,
    path: std::path::PathBuf,
    log: super::log::Log,
}

impl Resumable {
    /// Reads the log at `path`; `force` lets the resumed run replace an existing profile.
    pub fn read(path: &std::path::Path, force: bool) -> Result<Self, ResumeError> {
        let log = super::log::read_log(path, false)?;
        let mut header = log.header.clone();
        let here = env!("CARGO_PKG_VERSION");
        let shown = path.display().to_string();
        if header.walkcal_version != here {
            return Err(ResumeError::Version {
                path: shown,
                written: header.walkcal_version.clone(),
                here: here.into(),
            });
        }
        if header.options.is_none() {
            return Err(ResumeError::NotACalibration {
                path: shown,
                command: header.command.clone(),
            });
        }
        if log
            .records
            .iter()
            .any(|r| matches!(r.event, Event::RunFinished { .. }))
        {
            return Err(ResumeError::Finished(shown));
        }
        header.force |= force;
        crate::profile::Profile::check_target(
            std::path::Path::new(&header.profile),
            &header.surface.name,
            header.mode,
            header.force,
        )?;
        Ok(Self {
            header,
            warnings: log.warnings.clone(),
            path: path.to_path_buf(),
            log,
        })
    }

    /// Opens the session's robot with `opener`, which must rebuild it as it was (a simulated
    /// or scripted robot; a robot behind a link has moved on).
    pub fn open(
        &self,
        opener: &dyn crate::robot::RobotOpener,
    ) -> Result<crate::robot::Opened, ResumeError> {
        if !opener.rebuildable() {
            return Err(ResumeError::NotRebuildable(self.header.robot.clone()));
        }
        let setup = crate::robot::Setup::new(self.header.mode, self.header.seed);
        opener
            .open(&setup)
            .map_err(|e| ResumeError::Session(super::runner::SessionError::Calibration(e.into())))
    }

    /// Runs the session again on `robot` (from [`Resumable::open`]) to where the log ends and
    /// on to its end, appending to the log what is new; `also` sees every event (the re-derived
    /// ones too). Returns the result and, if the new run parted from the log, where.
    pub fn run(
        self,
        robot: &mut dyn crate::robot::Robot,
        spacing: f64,
        also: &mut dyn EventSink,
        progress: &mut dyn crate::calibrate::Progress,
    ) -> Result<(crate::calibrate::CalibrationResult, Option<String>), ResumeError> {
        let logged = rederived(&self.log.lines, &self.log.records);
        let file = super::log::open_for_append(&self.path, &self.log).map_err(|source| {
            ResumeError::Append {
                path: self.path.display().to_string(),
                source,
            }
        })?;
        let mut inner = super::JsonlSink::append(std::io::BufWriter::new(file));
        let mut sink = ResumeSink::new(&mut inner, logged, self.log.partial_tail.clone());
        let outcome = {
            let mut tee = super::Tee(&mut sink, also);
            super::runner::run_session(&self.header, robot, spacing, &mut tee, progress)
        };
        let diverged = sink.diverged.clone();
        let result = outcome?;
        if let Some(source) = inner.error.take() {
            return Err(ResumeError::Append {
                path: self.path.display().to_string(),
                source,
            });
        }
        Ok((result, diverged))
    }
}

/// The logged events a resumed run derives again, with their line numbers: every one but the
/// marks of earlier interruptions. An abort is not derived again (it is what resuming is
/// for), nor is the marker of an earlier resume; both stay in the log, and the events logged
/// after them are the run's own, derived again like those before. (Until session 30 a resume
/// expected only the events before the first abort and compared the rest with an earlier
/// resume's marker: a session resumed a second time logged again everything its first resume
/// had appended, and its replay counted those evaluations twice.)
fn rederived(lines: &[usize], records: &[LogRecord]) -> Vec<(usize, LogRecord)> {
    lines
        .iter()
        .zip(records)
        .filter(|(_, r)| !matches!(r.event, Event::RunAborted { .. } | Event::Resumed { .. }))
        .map(|(&line, r)| (line, r.clone()))
        .collect()
}

#[cfg(test)]
mod tests {
    //! Invariant: a resumed run expects every logged event of the session but the marks of
    //! earlier interruptions (aborts, resumes), so a session interrupted and resumed any number
    //! of times logs each of its events once.
    use super::*;

    fn record(robot_s: f64, event: Event) -> LogRecord {
        LogRecord {
            utc: "2026-12-25T00:00:00Z".into(),
            robot_s,
            event,
        }
    }

    fn note(m: &str) -> Event {
        Event::Note { message: m.into() }
    }

    #[test]
    fn a_twice_interrupted_log_is_expected_whole_but_its_interruptions() {
        let records = vec![
            record(1.0, note("a")),
            record(
                2.0,
                Event::RunAborted {
                    reason: "e-stop".into(),
                },
            ),
            record(
                2.0,
                Event::Resumed {
                    after_events: 1,
                    dropped_partial_line: None,
                },
            ),
            record(3.0, note("b")),
            record(
                3.0,
                Event::Resumed {
                    after_events: 2,
                    dropped_partial_line: None,
                },
            ),
            record(4.0, note("c")),
        ];
        let lines: Vec<usize> = (2..2 + records.len()).collect();
        let got: Vec<(usize, f64)> = rederived(&lines, &records)
            .iter()
            .map(|(l, r)| (*l, r.robot_s))
            .collect();
        assert_eq!(got, [(2, 1.0), (5, 3.0), (7, 4.0)]);
    }

    #[test]
    fn events_already_logged_are_swallowed_and_the_first_new_one_follows_a_marker() {
        struct Collect(Vec<(f64, Event)>);
        impl EventSink for Collect {
            fn emit(&mut self, robot_s: f64, event: &Event) {
                self.0.push((robot_s, event.clone()));
            }
        }
        let mut out = Collect(Vec::new());
        let logged = vec![(2, record(1.0, note("a"))), (3, record(2.0, note("b")))];
        let mut sink = ResumeSink::new(&mut out, logged, None);
        sink.emit(1.0, &note("a"));
        assert!(!sink.caught_up());
        sink.emit(2.0, &note("b"));
        assert!(sink.caught_up());
        sink.emit(3.0, &note("c"));
        assert!(sink.diverged.is_none());
        let kinds: Vec<&Event> = out.0.iter().map(|(_, e)| e).collect();
        assert_eq!(
            kinds,
            [
                &Event::Resumed {
                    after_events: 2,
                    dropped_partial_line: None
                },
                &note("c")
            ]
        );
    }
}
