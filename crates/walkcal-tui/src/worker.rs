//! The calibration runs on a worker thread; it sends every event to the UI over a channel and
//! takes the operator's pause, pace, abort and e-stop through a shared [`RunControl`] (its robot
//! wrapped in [`Controlled`]). The UI never waits on it.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::mpsc::{Receiver, Sender, channel};
use walkcal_core::calibrate::{CalibrationResult, NoProgress};
use walkcal_core::control::{Controlled, RunControl};
use walkcal_core::job::{LocalizeJob, OdometryJob};
use walkcal_core::robot::{OnLink, Opening, Setup};
use walkcal_core::session::log::{LogHeader, create_log};
use walkcal_core::session::runner::run_session;
use walkcal_core::session::{Event, EventSink, JsonlSink, Tee};

/// What the worker sends.
#[derive(Debug)]
pub enum WorkerMsg {
    /// One event, at robot time t (s).
    Event(f64, Event),
    /// The run ended: its result, or why it failed.
    Finished(Result<Box<CalibrationResult>, String>),
    /// News of the robot link, as it happens (the run may be waiting on it).
    Link(String),
    /// The layout verification run ended: its report, or why it failed.
    Checked(Result<walkcal_core::layout_check::LayoutReport, String>),
    /// The odometry sampling ended: its table (written into the profile), or why it failed.
    Sampled(Result<walkcal_core::odometry::OdometryTable, String>),
    /// The localization experiment ended: how many runs it made, or why it failed.
    Localized(Result<usize, String>),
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
pub(crate) struct ChannelSink(pub Sender<WorkerMsg>);

impl EventSink for ChannelSink {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        let _ = self.0.send(WorkerMsg::Event(robot_s, event.clone()));
    }
}

/// A worker's channel, its robot (opened before anything is written) and the layout's mark
/// spacing; link news go straight to the UI.
type Opened = (
    Sender<WorkerMsg>,
    Receiver<WorkerMsg>,
    Box<dyn walkcal_core::robot::Robot + Send>,
    f64,
);

/// A worker's channel, and link news that go down it.
fn news_channel() -> (Sender<WorkerMsg>, Receiver<WorkerMsg>, OnLink) {
    let (tx, rx) = channel();
    let news = tx.clone();
    let on_link = Arc::new(move |m: &str| {
        let _ = news.send(WorkerMsg::Link(m.to_string()));
    });
    (tx, rx, on_link)
}

/// A new log under `root` for the session `header` describes, its header written; the log's
/// path is relative to `root`.
fn open_log(root: &Path, header: &LogHeader) -> Result<(PathBuf, Log), String> {
    open_named_log(root, header, None)
}

/// The log of a session, named by `robot_id` too when given (a team's robots start in the
/// same second: `logs/<UTC time>-<robot id>-<surface>-<mode>.jsonl`, as the command line
/// names them).
fn open_named_log(
    root: &Path,
    header: &LogHeader,
    robot_id: Option<&str>,
) -> Result<(PathBuf, Log), String> {
    let name = robot_id.map(|id| {
        walkcal_core::session::log::robot_log_name(
            &walkcal_core::session::log::log_stamp(),
            id,
            &header.surface.name,
            header.mode,
        )
    });
    let (path, file) = create_log(root, name.as_deref(), &header.surface.name, header.mode)
        .map_err(|e| e.to_string())?;
    let log = JsonlSink::new(std::io::BufWriter::new(file), header)
        .map_err(|e| format!("cannot write log {}: {e}", path.display()))?;
    Ok((path, log))
}

/// A worker's log file.
type Log = JsonlSink<std::io::BufWriter<std::fs::File>>;

fn open_robot(
    opening: &Opening,
    robot: &str,
    surface: &walkcal_core::venue::surface::Surface,
    mode: walkcal_core::gait::WalkMode,
    seed: u64,
) -> Result<Opened, String> {
    let (tx, rx, on_link) = news_channel();
    let (robot_, spacing) = opening(robot, surface, on_link)?
        .open(&Setup::new(mode, seed))
        .map_err(|e| format!("--robot {robot}: {e}"))?;
    Ok((tx, rx, robot_, spacing))
}

/// `r`, unless the log could not be written: a run whose log is lost did not succeed.
fn unless_unlogged<T>(
    log_error: &Option<impl std::fmt::Display>,
    r: Result<T, String>,
) -> Result<T, String> {
    match (log_error, r) {
        (Some(e), Ok(_)) => Err(format!("the log could not be written: {e}")),
        (_, r) => r,
    }
}

/// The handle of a worker that has started, with its pace set.
fn handle(
    rx: Receiver<WorkerMsg>,
    pace: u32,
    name: &str,
    body: impl FnOnce(Arc<RunControl>) + Send + 'static,
) -> Result<RunHandle, String> {
    let control = Arc::new(RunControl::new());
    control.set_pace(pace);
    let c = control.clone();
    let thread = std::thread::Builder::new()
        .name(format!("walkcal-{name}"))
        .spawn(move || body(c))
        .map_err(|e| format!("cannot start the {name}: {e}"))?;
    Ok(RunHandle {
        control,
        rx,
        thread,
    })
}

/// Starts the session `header` describes on a new thread with the robot it names (opened by
/// `opening`), logging under `root`; returns the handle and the log's path (relative to
/// `root`).
pub fn start(
    root: &Path,
    spec: &Started,
    make_header: impl FnOnce(&str) -> Result<LogHeader, StartRefused>,
    pace: u32,
    opening: &Opening,
) -> Result<(RunHandle, PathBuf, LogHeader), StartRefused> {
    let (tx, rx, mut robot, spacing) =
        open_robot(opening, &spec.robot, &spec.surface, spec.mode, spec.seed)
            .map_err(StartRefused::Other)?;
    // The header once the robot has said who it is: the default profile carries its id.
    let id = robot.info().id;
    let header = make_header(&id)?;
    let (log_path, mut log) = open_named_log(root, &header, spec.team.then_some(id.as_str()))
        .map_err(StartRefused::Other)?;
    let header_out = header.clone();
    let h = handle(rx, pace, "run", move |c| {
        let mut chan = ChannelSink(tx.clone());
        let mut sink = Tee(&mut log, &mut chan);
        let mut robot = Controlled::new(robot.as_mut(), c);
        let r = run_session(&header, &mut robot, spacing, &mut sink, &mut NoProgress)
            .map_err(|e| e.to_string());
        let r = unless_unlogged(&log.error, r);
        let _ = tx.send(WorkerMsg::Finished(r.map(Box::new)));
    })
    .map_err(StartRefused::Other)?;
    Ok((h, log_path, header_out))
}

/// The robot a calibration opens, before its header is made.
#[derive(Debug, Clone)]
pub struct Started {
    /// Its spec.
    pub robot: String,
    /// The surface.
    pub surface: walkcal_core::venue::surface::Surface,
    /// The walk mode.
    pub mode: walkcal_core::gait::WalkMode,
    /// The seed.
    pub seed: u64,
    /// One robot of a team: its log is named by its id too.
    pub team: bool,
}

/// Why a calibration did not start.
#[derive(Debug, Clone, PartialEq)]
pub enum StartRefused {
    /// Its profile holds the mode already: replace it only if the operator says so.
    ProfileExists(String),
    /// Anything else, in a sentence.
    Other(String),
}

/// Goes on with the calibration logged at `log` (under `root`) where it stopped: the same
/// resume as `walkcal resume`, on a new thread, with the robot `opening` rebuilds; every
/// event, the re-derived ones too, goes to the UI, and what is new to the log.
pub fn start_resume(
    root: &Path,
    log: &Path,
    pace: u32,
    opening: &Opening,
) -> Result<RunHandle, String> {
    use walkcal_core::session::resume::Resumable;
    let session = Resumable::read(&root.join(log), true).map_err(|e| e.to_string())?;
    let header = session.header.clone();
    let (tx, rx, on_link) = news_channel();
    let opener = opening(&header.robot, &header.surface, on_link)?;
    let (mut robot, spacing) = session.open(opener.as_ref()).map_err(|e| e.to_string())?;
    handle(rx, pace, "run", move |c| {
        let mut chan = ChannelSink(tx.clone());
        let mut robot = Controlled::new(robot.as_mut(), c);
        let r = session
            .run(&mut robot, spacing, &mut chan, &mut NoProgress)
            .map(|(result, _)| Box::new(result))
            .map_err(|e| e.to_string());
        let _ = tx.send(WorkerMsg::Finished(r));
    })
}

/// What a layout verification run needs.
pub(crate) struct CheckJob {
    /// `sim`, `sim:VARIANT` or `tcp://HOST:PORT`.
    pub robot: String,
    /// Opens it.
    pub opening: Opening,
    /// Surface of the simulated robot.
    pub surface: walkcal_core::venue::surface::Surface,
    /// Walk mode whose layout is checked.
    pub mode: walkcal_core::gait::WalkMode,
    /// Seed of the simulated robot.
    pub seed: u64,
    /// Robot time per wall second (0: as fast as possible).
    pub pace: u32,
}

/// Starts the layout verification run on a new thread: two slow passes over the layout; the
/// marks go to the UI as they are seen.
pub(crate) fn start_check(job: CheckJob) -> Result<RunHandle, String> {
    let (tx, rx, mut robot, spacing) =
        open_robot(&job.opening, &job.robot, &job.surface, job.mode, job.seed)?;
    handle(rx, job.pace, "check", move |c| {
        let mut chan = ChannelSink(tx.clone());
        let (count, speed) = walkcal_core::layout_check::nominal(job.mode);
        let mut robot = Controlled::new(robot.as_mut(), c);
        let r = walkcal_core::layout_check::verify(
            &mut robot, job.mode, count, spacing, speed, 2, &mut chan,
        )
        .map_err(|e| e.to_string());
        let _ = tx.send(WorkerMsg::Checked(r));
    })
}

/// Starts odometry sampling (the same job as `walkcal odometry`) on a new thread with the
/// robot `opening` opens, logging under `root`; every measurement goes to the UI and the log.
pub(crate) fn start_odometry(
    job: OdometryJob,
    opening: &Opening,
    pace: u32,
    root: &Path,
) -> Result<(RunHandle, PathBuf), String> {
    let job = job.prepare().map_err(|e| e.to_string())?;
    let (mode, seed) = (job.job().mode, job.job().seed);
    let (tx, rx, mut robot, spacing) =
        open_robot(opening, &job.job().robot, job.surface(), mode, seed)?;
    let (log_path, mut log) = open_log(root, job.header())?;
    let h = handle(rx, pace, "odometry sampling", move |c| {
        let mut chan = ChannelSink(tx.clone());
        let mut sink = Tee(&mut log, &mut chan);
        let mut robot = Controlled::new(robot.as_mut(), c);
        let r = job
            .run(&mut robot, spacing, &mut sink)
            .map_err(|e| e.to_string());
        let r = unless_unlogged(&log.error, r);
        let _ = tx.send(WorkerMsg::Sampled(r));
    })?;
    Ok((h, log_path))
}

/// Starts the localization experiment (the same job as `walkcal localize`) on a new thread,
/// its robots opened by `opening`, logging under `root`; returns the handle, the log's path
/// (relative to `root`) and how many runs the experiment makes.
pub(crate) fn start_localize(
    job: LocalizeJob,
    opening: &Opening,
    pace: u32,
    root: &Path,
) -> Result<(RunHandle, PathBuf, usize), String> {
    let job = job.prepare().map_err(|e| e.to_string())?;
    let runs = job.run_count();
    let (tx, rx, on_link) = news_channel();
    let opener = opening(&job.job().robot, job.surface(), on_link)?;
    // The robot first: a run that cannot start leaves no log behind.
    let first = job.open_first(opener.as_ref()).map_err(|e| e.to_string())?;
    let (log_path, mut log) = open_log(root, job.header())?;
    let h = handle(rx, pace, "localization", move |c| {
        let mut chan = ChannelSink(tx.clone());
        let mut sink = Tee(&mut log, &mut chan);
        let r = job
            .run(opener.as_ref(), first, &mut sink, Some(c))
            .map(|runs| runs.len())
            .map_err(|e| e.to_string());
        let r = unless_unlogged(&log.error, r);
        let _ = tx.send(WorkerMsg::Localized(r));
    })?;
    Ok((h, log_path, runs))
}
