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
