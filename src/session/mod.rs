//! Sessions: the event type and the JSON-lines log it is written to.

pub mod event;

pub use event::{EVENT_FORMAT_VERSION, Event, StageKind};

use chrono::{SecondsFormat, Utc};
use serde::Serialize;
use std::io::Write;

/// An event stamped with UTC and robot time, as written to the log.
#[derive(Debug, Clone, Serialize)]
pub struct Stamped<'a> {
    /// UTC time, RFC 3339.
    pub utc: String,
    /// Robot time, s.
    pub robot_s: f64,
    /// The event.
    #[serde(flatten)]
    pub event: &'a Event,
}

/// Where events go.
pub trait EventSink {
    /// Takes one event at robot time `robot_s`.
    fn emit(&mut self, robot_s: f64, event: &Event);
}

/// Drops every event.
pub struct NullSink;

impl EventSink for NullSink {
    fn emit(&mut self, _robot_s: f64, _event: &Event) {}
}

/// Collects events in memory (tests, replay).
#[derive(Default)]
pub struct VecSink(pub Vec<(f64, Event)>);

impl EventSink for VecSink {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        self.0.push((robot_s, event.clone()));
    }
}

/// Writes one JSON object a line, flushed as it happens.
pub struct JsonlSink<W: Write> {
    out: W,
    /// The first write error, if any (the run goes on; the caller reports it).
    pub error: Option<std::io::Error>,
}

impl<W: Write> JsonlSink<W> {
    /// A sink writing to `out`; writes the header line first.
    pub fn new(mut out: W, header: &serde_json::Value) -> std::io::Result<Self> {
        writeln!(out, "{header}")?;
        out.flush()?;
        Ok(Self { out, error: None })
    }
}

impl<W: Write> EventSink for JsonlSink<W> {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        if self.error.is_some() {
            return;
        }
        let line = Stamped {
            utc: Utc::now().to_rfc3339_opts(SecondsFormat::Millis, true),
            robot_s,
            event,
        };
        let r = serde_json::to_string(&line)
            .map_err(std::io::Error::other)
            .and_then(|s| writeln!(self.out, "{s}"))
            .and_then(|_| self.out.flush());
        if let Err(e) = r {
            self.error = Some(e);
        }
    }
}

/// Sends each event to two sinks.
pub struct Tee<'a>(pub &'a mut dyn EventSink, pub &'a mut dyn EventSink);

impl EventSink for Tee<'_> {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        self.0.emit(robot_s, event);
        self.1.emit(robot_s, event);
    }
}
