//! The calibration runs on a worker thread; it sends every event to the UI over a channel and
//! takes the operator's pause, pace, abort and e-stop through a shared [`RunControl`]. The UI
//! never waits on it.

use crate::calibrate::measurer::RunControl;
use crate::calibrate::{CalibrationResult, NoProgress};
use crate::session::log::{LogHeader, create_log};
use crate::session::runner::run_session;
use crate::session::{Event, EventSink, JsonlSink, Tee};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};

/// What the worker sends.
#[derive(Debug)]
pub enum WorkerMsg {
    /// One event, at robot time t (s).
    Event(f64, Event),
    /// The run ended: its result, or why it failed.
    Finished(Result<CalibrationResult, String>),
    /// News of the robot link, as it happens (the run may be waiting on it).
    Link(String),
}

/// The UI's handle on a running calibration.
pub struct RunHandle {
    /// Pause, pace, abort, e-stop.
    pub control: Arc<RunControl>,
    /// Messages from the worker.
    pub rx: Receiver<WorkerMsg>,
    /// The thread.
    pub thread: std::thread::JoinHandle<()>,
}

/// Sends events over a channel (the UI may have gone: then they are dropped).
pub struct ChannelSink(pub Sender<WorkerMsg>);

impl EventSink for ChannelSink {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        let _ = self.0.send(WorkerMsg::Event(robot_s, event.clone()));
    }
}

/// Starts the session `header` describes on a new thread with the robot it names (`token`
/// for a robot link), logging under `root`; returns the handle and the log's path (relative
/// to `root`).
pub fn start(
    root: &Path,
    header: LogHeader,
    pace: u32,
    token: Option<&str>,
) -> Result<(RunHandle, PathBuf), String> {
    let (tx, rx) = channel();
    let news = tx.clone();
    let on_link = Arc::new(move |m: &str| {
        let _ = news.send(WorkerMsg::Link(m.to_string()));
    });
    // The robot first: a run that cannot start leaves no log behind.
    let (mut robot, spacing) = crate::link::open_robot(
        &header.robot,
        token,
        &header.surface,
        header.mode,
        header.seed,
        on_link,
    )
    .map_err(|e| e.to_string())?;
    let (log_path, file) =
        create_log(root, None, &header.surface.name, header.mode).map_err(|e| e.to_string())?;
    let mut log = JsonlSink::new(std::io::BufWriter::new(file), &header)
        .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
    let control = Arc::new(RunControl::new());
    control.set_pace(pace);
    let c = control.clone();
    let thread = std::thread::Builder::new()
        .name("walkcal-run".into())
        .spawn(move || {
            let mut chan = ChannelSink(tx.clone());
            let mut sink = Tee(&mut log, &mut chan);
            let r = run_session(
                &header,
                robot.as_mut(),
                spacing,
                &mut sink,
                &mut NoProgress,
                Some(c),
            )
            .map_err(|e| e.to_string());
            let r = match (&log.error, r) {
                (Some(e), Ok(_)) => Err(format!("the log could not be written: {e}")),
                (_, r) => r,
            };
            let _ = tx.send(WorkerMsg::Finished(r));
        })
        .map_err(|e| format!("cannot start the run: {e}"))?;
    Ok((
        RunHandle {
            control,
            rx,
            thread,
        },
        log_path,
    ))
}
