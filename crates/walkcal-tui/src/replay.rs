//! Replay: a logged session played back through the same state and screens as a live run. Its
//! state is the log's events and the replay clock; its keys play, pause, step and seek (a seek
//! asks the app to fold the log again up to the new position).

use ratatui::crossterm::event::{KeyCode, KeyEvent};
use walkcal_core::session::Event;
use walkcal_core::session::log::LogRecord;

/// Replay speeds: robot seconds per wall second.
pub const REPLAY_SPEEDS: [f64; 7] = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0];

/// A logged session played back through the same state the live run builds.
#[derive(Debug, Clone)]
pub struct Replay {
    /// The log's events.
    pub records: Vec<LogRecord>,
    /// Events applied so far.
    pub pos: usize,
    /// Playing (or paused).
    pub playing: bool,
    /// Index into [`REPLAY_SPEEDS`].
    pub speed: usize,
    /// Replay clock, robot s.
    pub clock_s: f64,
    /// The log's path, for the status line.
    pub path: String,
}

/// What a key did to a replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum ReplayKey {
    /// Not a replay key: the screens may have it.
    NotMine,
    /// Taken (play, pause, speed).
    Taken,
    /// Fold the log again up to this event index.
    Seek(usize),
}

impl Replay {
    /// A replay of `records` from `path`, paused at the start, at x10.
    pub fn new(records: Vec<LogRecord>, path: &str) -> Self {
        let start = records.first().map_or(0.0, |r| r.robot_s);
        Self {
            records,
            pos: 0,
            playing: false,
            speed: 3,
            clock_s: start,
            path: path.to_string(),
        }
    }

    /// Advances the clock by `wall_s` of wall time; returns the events now due (the caller
    /// folds them), and stops at the end.
    pub(crate) fn advance(&mut self, wall_s: f64) -> &[LogRecord] {
        if !self.playing {
            return &[];
        }
        self.clock_s += wall_s * REPLAY_SPEEDS[self.speed];
        let from = self.pos;
        while self.pos < self.records.len() && self.records[self.pos].robot_s <= self.clock_s {
            self.pos += 1;
        }
        if self.pos >= self.records.len() {
            self.playing = false;
        }
        &self.records[from..self.pos]
    }

    /// Moves to event `pos` (clamped); returns the events to fold from the start.
    pub(crate) fn seek(&mut self, pos: usize) -> &[LogRecord] {
        let pos = pos.min(self.records.len());
        self.pos = pos;
        self.clock_s = if pos == 0 {
            self.records.first().map_or(0.0, |x| x.robot_s)
        } else {
            self.records[pos - 1].robot_s
        };
        &self.records[..pos]
    }

    /// The event index just after the next (or, backwards, the previous) measurement.
    fn measurement_step(&self, forward: bool) -> Option<usize> {
        let is_m = |i: usize| matches!(self.records[i].event, Event::Measured { .. });
        if forward {
            (self.pos..self.records.len())
                .find(|&i| is_m(i))
                .map(|i| i + 1)
        } else {
            (0..self.pos.saturating_sub(1))
                .rev()
                .find(|&i| is_m(i))
                .map(|i| i + 1)
                .or(Some(0))
        }
    }

    /// One key during a replay.
    pub(crate) fn on_key(&mut self, k: KeyEvent) -> ReplayKey {
        let (n, pos) = (self.records.len(), self.pos);
        let seek = |p: Option<usize>| p.map_or(ReplayKey::Taken, ReplayKey::Seek);
        match k.code {
            KeyCode::Char(' ') => {
                self.playing = !self.playing;
                ReplayKey::Taken
            }
            KeyCode::Right | KeyCode::Char('.') => seek(self.measurement_step(true)),
            KeyCode::Left | KeyCode::Char(',') => seek(self.measurement_step(false)),
            KeyCode::Char(']') => ReplayKey::Seek(pos + n.div_ceil(10)),
            KeyCode::Char('[') => ReplayKey::Seek(pos.saturating_sub(n.div_ceil(10))),
            KeyCode::Home => ReplayKey::Seek(0),
            KeyCode::End => ReplayKey::Seek(n),
            KeyCode::Char('+') | KeyCode::Char('=') => {
                self.speed = (self.speed + 1).min(REPLAY_SPEEDS.len() - 1);
                ReplayKey::Taken
            }
            KeyCode::Char('-') => {
                self.speed = self.speed.saturating_sub(1);
                ReplayKey::Taken
            }
            _ => ReplayKey::NotMine,
        }
    }
}
