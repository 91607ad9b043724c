//! Sessions: the event type and the JSON-lines log it is written to.

pub mod log;
pub mod resume;
pub mod runner;
pub mod state;
pub mod team;

/// The event vocabulary, below the engines that produce it (see [`crate::event`]).
pub use crate::event;
pub use crate::event::{EVENT_FORMAT_VERSION, Event, EventSink, NullSink, StageKind, Tee, VecSink};

use chrono::{SecondsFormat, Utc};
use serde::Serialize;
use std::io::Write;

/// An event stamped with UTC and robot time, as written to the log.
#[derive(Debug, Clone, Serialize)]
pub(crate) struct Stamped<'a> {
    /// UTC time, RFC 3339.
    pub utc: String,
    /// Robot time, s.
    pub robot_s: f64,
    /// The event.
    #[serde(flatten)]
    pub event: &'a Event,
}

/// A log destination that can be forced to disk.
pub trait SyncWrite: Write {
    /// Flushes and makes the written data durable.
    fn sync(&mut self) -> std::io::Result<()>;
}

impl SyncWrite for std::fs::File {
    fn sync(&mut self) -> std::io::Result<()> {
        self.sync_data()
    }
}

impl SyncWrite for Vec<u8> {
    fn sync(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

impl<W: SyncWrite> SyncWrite for std::io::BufWriter<W> {
    fn sync(&mut self) -> std::io::Result<()> {
        self.flush()?;
        self.get_mut().sync()
    }
}

/// Writes one JSON object a line, flushed as it happens; stage ends, profile saves and run
/// ends are also synced to disk.
pub struct JsonlSink<W: SyncWrite> {
    out: W,
    /// The first write error, if any (the run goes on; the caller reports it).
    pub error: Option<std::io::Error>,
}

impl<W: SyncWrite> JsonlSink<W> {
    /// A sink writing to `out`; writes the header line first and syncs it.
    pub fn new<H: Serialize>(mut out: W, header: &H) -> std::io::Result<Self> {
        let h = serde_json::to_string(header).map_err(std::io::Error::other)?;
        writeln!(out, "{h}")?;
        out.sync()?;
        Ok(Self { out, error: None })
    }

    /// A sink appending to a log that already has its header.
    pub fn append(out: W) -> Self {
        Self { out, error: None }
    }

    /// The destination.
    pub fn into_inner(self) -> W {
        self.out
    }
}

impl<W: SyncWrite> EventSink for JsonlSink<W> {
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
            .and_then(|mut s| {
                // One write for the whole line, so that a crash leaves at worst one cut line.
                s.push('\n');
                self.out.write_all(s.as_bytes())
            })
            .and_then(|_| {
                if event.is_milestone() {
                    self.out.sync()
                } else {
                    self.out.flush()
                }
            });
        if let Err(e) = r {
            self.error = Some(e);
        }
    }
}
