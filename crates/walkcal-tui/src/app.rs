//! The TUI's shell: the screen shown, the run under way and what every screen shares (the
//! files on disk, the selected profile, the session folded from the run's events). Keys go
//! first to what is global (quit, e-stop, pause, a question waiting, replay, screens), then to
//! the screen shown, whose handler changes its own state and returns an [`Action`] for the rest;
//! worker messages come in through [`App::on_worker`]. Nothing here draws or touches the
//! terminal, so the whole app runs in tests from a scripted key list.

use super::worker::{RunHandle, WorkerMsg};
use crate::replay::{Replay, ReplayKey};
use crate::ui::home::{BUDGETS_MIN, Home};
use crate::ui::layout::LayMarks;
use crate::ui::localize::{Localize, LocalizeView};
use crate::ui::odometry::Odometry;
use crate::ui::profiles::Profiles;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::path::PathBuf;
use walkcal_core::calibrate::optimizer::OptimizerKind;
use walkcal_core::calibrate::{CalibrationOptions, CalibrationResult};
use walkcal_core::gait::EngineConstants;
use walkcal_core::robot::Opening;
use walkcal_core::session::Event;
use walkcal_core::session::log::LogHeader;
use walkcal_core::session::state::SessionState;
use walkcal_core::venue::surface::Surface;

/// The screens, in tab order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Screen {
    /// Robot, surface, mode and protocol; start.
    Home,
    /// The live calibration.
    Calibrate,
    /// Requested vs obtained speed.
    Response,
    /// The profiles on disk: look at one, compare two.
    Profiles,
    /// Laying the marks: the layout to scale, materials, a checklist, the verification run.
    Layout,
    /// The odometry tables of the selected profile, with their spread.
    Odometry,
    /// A localization session: the field, true and estimated paths, the Table-3 numbers.
    Localize,
}

impl Screen {
    /// All screens, in tab order.
    pub const ALL: [Screen; 7] = [
        Screen::Home,
        Screen::Calibrate,
        Screen::Response,
        Screen::Profiles,
        Screen::Layout,
        Screen::Odometry,
        Screen::Localize,
    ];

    /// Tab title.
    pub(crate) fn title(self) -> &'static str {
        match self {
            Screen::Home => "Home",
            Screen::Calibrate => "Calibrate",
            Screen::Response => "Response",
            Screen::Profiles => "Profiles",
            Screen::Layout => "Lay marks",
            Screen::Odometry => "Odometry",
            Screen::Localize => "Localize",
        }
    }

    /// Short tab title, for narrow terminals.
    pub(crate) fn short_title(self) -> &'static str {
        match self {
            Screen::Home => "Home",
            Screen::Calibrate => "Calib",
            Screen::Response => "Resp",
            Screen::Profiles => "Prof",
            Screen::Layout => "Marks",
            Screen::Odometry => "Odom",
            Screen::Localize => "Loc",
        }
    }
}

/// A question waiting for y / n.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Confirm {
    /// Quit while a run is going.
    Quit,
    /// Release the latched e-stop.
    ReleaseEstop,
    /// After a release: go on with the calibration the e-stop stopped (its log).
    ContinueRun(PathBuf),
    /// Abort the run.
    Abort,
    /// Start, replacing an existing profile (kept as .bak).
    ReplaceProfile(String),
}

/// Simulated robot time per wall second: x1, x10, or as fast as the machine can (0).
pub const PACES: [u32; 3] = [1, 10, 0];

/// What a screen's key asks of the app: whatever starts a job, touches a file or changes what
/// more than one screen shows. A screen changes its own view state itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Action {
    /// Start the calibration the home screen sets up (asking first if it replaces a profile).
    Calibrate,
    /// Pace of the simulated robot one step up (1) or down (-1).
    Pace(i32),
    /// The layout verification run of the mode set up.
    VerifyLayout,
    /// Sample the odometry of the selected profile (`quick`: 6 speeds x 3; otherwise the
    /// adaptive plan of 20 x 10).
    SampleOdometry {
        /// The short plan.
        quick: bool,
    },
    /// The localization experiment on the selected profile, `seeds` runs of each.
    Localize {
        /// Runs per trajectory and condition.
        seeds: u64,
    },
    /// Open the next localization log under logs/.
    OpenNextLocalizeLog,
    /// Select the profile this many rows away (round).
    SelectProfile(i64),
    /// Read profiles/ and logs/ again.
    Rescan,
    /// Save a dated copy of the selected profile.
    SaveProfileCopy,
}

/// What a screen's key handler may know of the app.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Ctx {
    /// A run is going.
    pub running: bool,
    /// Profiles on the list.
    pub profiles: usize,
    /// The selected profile.
    pub selected: usize,
}

/// The link's trouble a message from it leaves standing: none once the link is back.
fn link_news(message: String) -> Option<String> {
    (!message.starts_with("link back")).then_some(message)
}

/// One robot of a team: what the app keeps of a robot while another one is on screen (the
/// robot on screen has its own in the app's fields; its slot here is empty until it is left).
#[derive(Default)]
pub struct Bot {
    /// Its spec: `sim`, `sim:VARIANT` or `tcp://HOST:PORT`.
    pub robot: String,
    /// Its id, once known.
    pub robot_id: Option<String>,
    /// Its calibration's state.
    pub session: SessionState,
    /// Its session's header.
    pub header: Option<LogHeader>,
    /// Its log.
    pub log_path: Option<PathBuf>,
    /// Its run under way.
    pub run: Option<RunHandle>,
    /// Its last calibration's result.
    pub result: Option<CalibrationResult>,
    /// It was e-stopped.
    pub estopped: bool,
    /// Its link's latest trouble.
    pub link_news: Option<String>,
    /// When its run started.
    pub run_started: Option<std::time::Instant>,
    /// The log of its calibration the e-stop stopped.
    pub stopped_log: Option<PathBuf>,
    /// How its last run ended badly, for the robot bar (kept while another robot is on screen).
    pub failed: Option<String>,
}

impl Bot {
    /// A robot of `spec`, not started.
    pub fn new(spec: &str, robot_id: Option<String>) -> Self {
        Self {
            robot: spec.to_string(),
            robot_id,
            ..Default::default()
        }
    }

    /// Takes in what its calibration's worker sent while another robot is on screen: events
    /// into its state, the link's news, how the run ended.
    fn drain(&mut self) -> usize {
        let mut n = 0;
        loop {
            let Some(r) = &self.run else { return n };
            let Ok(msg) = r.rx.try_recv() else { return n };
            n += 1;
            match msg {
                WorkerMsg::Event(t, e) => self.session.apply(t, &e),
                WorkerMsg::Link(m) => self.link_news = link_news(m),
                WorkerMsg::Finished(r) => {
                    if let Some(h) = self.run.take() {
                        let _ = h.thread.join();
                    }
                    match r {
                        Ok(res) => self.result = Some(*res),
                        Err(e) => {
                            if self.estopped {
                                self.stopped_log = self.log_path.clone();
                            }
                            self.failed = Some(e);
                        }
                    }
                }
                _ => {}
            }
        }
    }
}

/// The app.
pub struct App {
    /// Screen shown.
    pub screen: Screen,
    /// Home: the set-up form.
    pub home: Home,
    /// Profiles: the comparison.
    pub profiles: Profiles,
    /// The id of the robot the last calibration opened (it names the default profile).
    pub robot_id: Option<String>,
    /// Lay marks: the checklist and the verification run.
    pub lay_marks: LayMarks,
    /// Odometry: the table shown, sampling.
    pub odometry: Odometry,
    /// Localize: the session shown, the experiment's progress.
    pub localize: Localize,
    /// The selected profile (Profiles, Odometry and Localize share it).
    pub profile_sel: usize,
    /// The calibration's state, folded from its events (live or replayed).
    pub session: SessionState,
    /// The header of the session under way or last run.
    pub header: Option<LogHeader>,
    /// The log of the session.
    pub log_path: Option<PathBuf>,
    /// The run under way (any job).
    pub run: Option<RunHandle>,
    /// The last calibration's result.
    pub result: Option<CalibrationResult>,
    /// The last error, shown until the next key.
    pub error: Option<String>,
    /// A passing message for the footer (what was just done).
    pub notice: Option<String>,
    /// A question waiting for y / n.
    pub confirm: Option<Confirm>,
    /// The key help overlay is shown.
    pub help: bool,
    /// The app should end.
    pub quit: bool,
    /// Folder logs/ and profiles/ are written under.
    pub root: PathBuf,
    /// Colors off (NO_COLOR).
    pub no_color: bool,
    /// The robot was e-stopped.
    pub estopped: bool,
    /// Profiles and session logs found under the root (newest first).
    pub files: Files,
    /// A session being replayed.
    pub replay: Option<Replay>,
    /// The robot runs use: `sim`, `sim:VARIANT` or `tcp://HOST:PORT`.
    pub robot: String,
    /// Opens it (the binary's opener, with the link's token; [`no_robots`] until given).
    pub opening: Opening,
    /// The robot link's latest trouble, while it lasts.
    pub link_news: Option<String>,
    /// When the calibration under way started, on the wall clock.
    pub run_started: Option<std::time::Instant>,
    /// The log of the calibration the e-stop stopped, until it goes on or is left.
    pub stopped_log: Option<PathBuf>,
    /// A team's robots, in the robot bar's order (empty for one robot). The robot on screen
    /// is `team_sel`: its own state is in the fields above, its slot here is empty.
    pub team: Vec<Bot>,
    /// The robot on screen, an index into `team`.
    pub team_sel: usize,
}

/// Whether the first line of a file contains `needle` (a log header's command).
fn first_line_mentions(path: &std::path::Path, needle: &str) -> bool {
    use std::io::BufRead;
    let Ok(f) = std::fs::File::open(path) else {
        return false;
    };
    let mut line = String::new();
    let _ = std::io::BufReader::new(std::io::Read::take(f, 1 << 16)).read_line(&mut line);
    line.contains(needle)
}

/// What the home screen lists.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Files {
    /// Profile file names.
    pub profiles: Vec<String>,
    /// Session log file names.
    pub logs: Vec<String>,
    /// Each profile as read at the scan (or why it could not be read), by index.
    pub loaded: Vec<Result<walkcal_core::profile::Profile, String>>,
}

impl Files {
    /// Lists profiles/ and logs/ under `root`, and reads the profiles (once, not per frame).
    pub(crate) fn scan(root: &std::path::Path) -> Self {
        let list = |dir: &str, ext: &str| -> Vec<String> {
            let mut names: Vec<String> = std::fs::read_dir(root.join(dir))
                .map(|r| {
                    r.filter_map(|e| e.ok())
                        .map(|e| e.file_name().to_string_lossy().into_owned())
                        .filter(|n| n.ends_with(ext))
                        .collect()
                })
                .unwrap_or_default();
            names.sort();
            names.reverse();
            names
        };
        let profiles = list("profiles", ".toml");
        let loaded = profiles
            .iter()
            .map(|n| {
                walkcal_core::profile::Profile::load(&root.join("profiles").join(n))
                    .map_err(|e| e.to_string())
            })
            .collect();
        Self {
            profiles,
            logs: list("logs", ".jsonl"),
            loaded,
        }
    }
}

/// An opener for an app that opens no robot (a replay): every run it starts fails with one
/// sentence.
pub fn no_robots() -> Opening {
    std::sync::Arc::new(|spec: &str, _: &Surface, _| {
        Err(format!("--robot {spec}: this screen drives no robot"))
    })
}

impl App {
    /// An app writing under `root` (its robots opened by [`App::opening`]).
    pub fn new(root: PathBuf) -> Self {
        Self {
            screen: Screen::Home,
            home: Home::default(),
            profiles: Profiles::default(),
            robot_id: None,
            lay_marks: LayMarks::default(),
            odometry: Odometry::default(),
            localize: Localize::default(),
            profile_sel: 0,
            session: SessionState::new(),
            header: None,
            log_path: None,
            run: None,
            result: None,
            error: None,
            notice: None,
            confirm: None,
            help: false,
            quit: false,
            no_color: std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()),
            estopped: false,
            files: Files::scan(&root),
            replay: None,
            robot: "sim".into(),
            opening: no_robots(),
            link_news: None,
            run_started: None,
            stopped_log: None,
            team: Vec::new(),
            team_sel: 0,
            root,
        }
    }

    /// The app with a team of robots (`robots[0]` on screen first), each with its id if known.
    pub fn with_team(mut self, robots: Vec<(String, Option<String>)>) -> Self {
        if robots.len() > 1 {
            self.robot = robots[0].0.clone();
            self.robot_id = robots[0].1.clone();
            self.team = robots
                .into_iter()
                .map(|(spec, id)| Bot::new(&spec, id))
                .collect();
            self.team_sel = 0;
        }
        self
    }

    /// Swaps the robot on screen's state with slot `k` of the team.
    fn swap_bot(&mut self, k: usize) {
        let b = &mut self.team[k];
        std::mem::swap(&mut self.robot, &mut b.robot);
        std::mem::swap(&mut self.robot_id, &mut b.robot_id);
        std::mem::swap(&mut self.session, &mut b.session);
        std::mem::swap(&mut self.header, &mut b.header);
        std::mem::swap(&mut self.log_path, &mut b.log_path);
        std::mem::swap(&mut self.run, &mut b.run);
        std::mem::swap(&mut self.result, &mut b.result);
        std::mem::swap(&mut self.estopped, &mut b.estopped);
        std::mem::swap(&mut self.link_news, &mut b.link_news);
        std::mem::swap(&mut self.run_started, &mut b.run_started);
        std::mem::swap(&mut self.stopped_log, &mut b.stopped_log);
    }

    /// Puts robot `j` of the team on screen (its state, its screens).
    pub fn select_robot(&mut self, j: usize) {
        if j >= self.team.len() || j == self.team_sel {
            return;
        }
        self.swap_bot(self.team_sel);
        self.swap_bot(j);
        self.team_sel = j;
        self.error = self.team[j].failed.take();
        self.confirm = None;
    }

    /// Whether any robot's run is going (the one on screen or another of the team).
    pub fn any_running(&self) -> bool {
        self.running() || self.team.iter().any(|b| b.run.is_some())
    }

    /// E-stops every robot: the one on screen and every other of the team.
    fn estop_all(&mut self) {
        self.estop();
        for b in &mut self.team {
            if let Some(r) = &b.run {
                r.control.estop();
                b.estopped = true;
            }
        }
    }

    /// Starts the calibration on every robot of the team that is not running (`force`:
    /// replacing profiles that hold the mode), then shows the robot that was on screen.
    fn start_team(&mut self, force: bool) {
        let back = self.team_sel;
        let mut refused = Vec::new();
        for k in 0..self.team.len() {
            self.select_robot(k);
            if self.running() {
                continue;
            }
            self.start(force);
            if let Some(Confirm::ReplaceProfile(p)) = self.confirm.take() {
                refused.push(p);
            }
            if let Some(e) = self.error.take() {
                self.team[k].failed = Some(e);
            }
        }
        self.select_robot(back);
        if self.running() {
            self.screen = Screen::Calibrate;
        }
        if !refused.is_empty() {
            self.confirm = Some(Confirm::ReplaceProfile(refused.join(", ")));
        }
    }

    /// Whether a run (of any job) is going.
    pub fn running(&self) -> bool {
        self.run.is_some()
    }

    /// The unit of the mode under way or set up.
    pub fn unit(&self) -> &'static str {
        self.header
            .as_ref()
            .map_or(self.home.setup.mode, |h| h.mode)
            .unit()
    }

    /// The optimizer of the session under way or last run (or set up).
    pub fn optimizer(&self) -> OptimizerKind {
        self.header
            .as_ref()
            .and_then(|h| h.options.as_ref())
            .map_or(self.home.setup.optimizer, |o| o.optimizer)
    }

    /// What a screen's key handler may know.
    fn ctx(&self) -> Ctx {
        Ctx {
            running: self.running(),
            profiles: self.files.profiles.len(),
            selected: self.profile_sel,
        }
    }

    /// Handles one key.
    pub fn on_key(&mut self, k: KeyEvent) {
        self.error = None;
        self.notice = None;
        if k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL) {
            self.ask_quit();
            return;
        }
        // E-stop: one key, on every screen, whatever else is on screen: `e` the robot on
        // screen, `E` every robot of the team (with one robot, both stop it).
        if k.code == KeyCode::Char('E') && self.any_running() {
            self.estop_all();
            return;
        }
        if k.code == KeyCode::Char('e') && self.running() {
            self.estop();
            return;
        }
        if let Some(c) = self.confirm.take() {
            if matches!(k.code, KeyCode::Char('y') | KeyCode::Char('Y')) {
                match c {
                    Confirm::Quit => {
                        for r in self
                            .run
                            .iter()
                            .chain(self.team.iter().filter_map(|b| b.run.as_ref()))
                        {
                            r.control.abort();
                        }
                        self.quit = true;
                    }
                    Confirm::Abort => {
                        if let Some(r) = &self.run {
                            r.control.abort();
                        }
                    }
                    Confirm::ReplaceProfile(_) if !self.team.is_empty() => self.start_team(true),
                    Confirm::ReplaceProfile(_) => self.start(true),
                    Confirm::ReleaseEstop => self.release_estop(),
                    Confirm::ContinueRun(log) => self.continue_run(&log),
                }
            } else if let Confirm::ContinueRun(log) = c {
                self.notice = Some(format!(
                    "left stopped: `walkcal resume {}` goes on with it later",
                    log.display()
                ));
            }
            return;
        }
        if self.help {
            self.help = false;
            return;
        }
        if let Some(r) = &mut self.replay {
            match r.on_key(k) {
                ReplayKey::NotMine => {}
                ReplayKey::Taken => return,
                ReplayKey::Seek(pos) => return self.replay_seek(pos),
            }
        }
        match k.code {
            KeyCode::Char('?') => self.help = true,
            KeyCode::Char('q') | KeyCode::Esc => self.ask_quit(),
            KeyCode::Tab => self.cycle(1),
            KeyCode::BackTab => self.cycle(Screen::ALL.len() - 1),
            KeyCode::Char(c @ '1'..='7') => {
                self.screen = Screen::ALL[(c as u8 - b'1') as usize];
            }
            KeyCode::Char(' ') if self.running() => {
                if let Some(r) = &self.run {
                    r.control.set_paused(!r.control.paused());
                }
            }
            KeyCode::Char('a') if self.running() => self.confirm = Some(Confirm::Abort),
            KeyCode::Char('u') if self.estopped && !self.running() => {
                self.confirm = Some(Confirm::ReleaseEstop)
            }
            KeyCode::Char('<') if !self.team.is_empty() => {
                let n = self.team.len();
                self.select_robot((self.team_sel + n - 1) % n);
            }
            KeyCode::Char('>') if !self.team.is_empty() => {
                self.select_robot((self.team_sel + 1) % self.team.len());
            }
            KeyCode::Char('+') | KeyCode::Char('=') => self.set_pace(1),
            KeyCode::Char('-') => self.set_pace(-1),
            KeyCode::Char('x') if !self.running() && self.report_source().is_some() => {
                self.write_report()
            }
            _ => {
                let ctx = self.ctx();
                let action = match self.screen {
                    Screen::Home => self.home.on_key(k, &ctx),
                    Screen::Profiles => self.profiles.on_key(k, &ctx),
                    Screen::Layout => self.lay_marks.on_key(k, &ctx),
                    Screen::Odometry => self.odometry.on_key(k, &ctx),
                    Screen::Localize => self.localize.on_key(k, &ctx),
                    Screen::Calibrate | Screen::Response => None,
                };
                if let Some(a) = action {
                    self.act(a);
                }
            }
        }
    }

    /// Does what a screen asked. Nothing that moves the robot while the e-stop is latched.
    pub(crate) fn act(&mut self, action: Action) {
        let moves = matches!(
            action,
            Action::Calibrate
                | Action::VerifyLayout
                | Action::SampleOdometry { .. }
                | Action::Localize { .. }
        );
        if moves && self.estopped {
            self.error = Some("the e-stop is latched: release it first (u)".into());
            return;
        }
        match action {
            // A profile that holds the mode already is only replaced once the operator says.
            Action::Calibrate if !self.team.is_empty() => self.start_team(false),
            Action::Calibrate => self.start(false),
            Action::Pace(by) => self.set_pace(by),
            Action::VerifyLayout => self.start_check(),
            Action::SampleOdometry { quick } => self.start_odometry(quick),
            Action::Localize { seeds } => self.start_localize(seeds),
            Action::OpenNextLocalizeLog => self.open_next_localize_log(),
            Action::SelectProfile(by) => {
                let n = self.files.profiles.len().max(1) as i64;
                self.profile_sel = (self.profile_sel as i64 + by).rem_euclid(n) as usize;
            }
            Action::Rescan => self.files = Files::scan(&self.root),
            Action::SaveProfileCopy => self.save_profile_copy(),
        }
    }

    /// Runs the localization experiment on the selected profile: every trajectory under every
    /// condition, `seeds` runs each, on the app's robot; the log opens when it ends.
    fn start_localize(&mut self, seeds: u64) {
        self.files = Files::scan(&self.root);
        let Some(name) = self.files.profiles.get(self.profile_sel) else {
            self.error =
                Some("no profile to localize with: calibrate and sample odometry first".into());
            return;
        };
        let path = self.root.join("profiles").join(name);
        // Every trajectory where the profile has all three walks; the straight line where it
        // has the forward walk only.
        let trajectory = match self.files.loaded.get(self.profile_sel) {
            Some(Ok(p))
                if walkcal_core::gait::WalkMode::ALL
                    .iter()
                    .all(|m| p.modes.contains_key(m.name())) =>
            {
                "all"
            }
            _ => "linear",
        };
        let job = walkcal_core::job::LocalizeJob {
            robot: self.robot.clone(),
            profile: path,
            trajectory: trajectory.into(),
            seeds,
            first_seed: self.home.setup.seed,
            surface: None,
            field: walkcal_core::localize::Field::default(),
        };
        match super::worker::start_localize(job, &self.opening, self.pace(), &self.root) {
            Ok((h, log, runs)) => {
                self.run = Some(h);
                self.localize.progress = Some((0, runs));
                self.log_path = Some(log);
                self.estopped = false;
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Opens the next `walkcal localize` log under `logs/` (newest first, round).
    fn open_next_localize_log(&mut self) {
        self.files = Files::scan(&self.root);
        let logs: Vec<String> = self
            .files
            .logs
            .iter()
            .filter(|n| {
                let p = self.root.join("logs").join(n);
                first_line_mentions(&p, "\"command\":\"localize\"")
            })
            .cloned()
            .collect();
        if logs.is_empty() {
            self.error = Some(
                "no localization log in logs/ yet: r runs the experiment on the selected profile"
                    .into(),
            );
            return;
        }
        let next = match &self.localize.view {
            Some(v) => logs
                .iter()
                .position(|n| v.path.ends_with(n.as_str()))
                .map_or(0, |i| (i + 1) % logs.len()),
            None => 0,
        };
        let p = self.root.join("logs").join(&logs[next]);
        if let Err(e) = self.open_localize(&p) {
            self.error = Some(e);
        }
    }

    /// Opens a `walkcal localize` session log: its runs are recomputed from the logged
    /// odometry inputs and landmark observations.
    pub fn open_localize(&mut self, path: &std::path::Path) -> Result<(), String> {
        let log = walkcal_core::session::log::read_log(path, false).map_err(|e| e.to_string())?;
        if log.header.command != "localize" {
            return Err(format!(
                "{} is a {} log, not a localization",
                path.display(),
                log.header.command
            ));
        }
        let runs = walkcal_core::localize::recompute(
            log.lines
                .iter()
                .copied()
                .zip(log.records.iter().map(|r| &r.event)),
        )
        .map_err(|e| format!("{}, {e}", path.display()))?;
        let field = log
            .header
            .command_options
            .get("field")
            .and_then(|f| serde_json::from_value(f.clone()).ok())
            .unwrap_or_default();
        self.localize.show(LocalizeView {
            path: path.display().to_string(),
            runs,
            field,
        });
        Ok(())
    }

    /// Samples the odometry table of the selected profile, mode and walk (`quick`: 6 speeds
    /// x 3; otherwise the adaptive plan of 20 x 10).
    fn start_odometry(&mut self, quick: bool) {
        let Some(name) = self.files.profiles.get(self.profile_sel) else {
            self.error = Some("no profile to sample: calibrate first".into());
            return;
        };
        let plan = if quick {
            walkcal_core::odometry::OdometryPlan {
                speeds: 6,
                repeats: 3,
                ..Default::default()
            }
        } else {
            walkcal_core::odometry::OdometryPlan {
                adaptive: true,
                ..Default::default()
            }
        };
        let job = walkcal_core::job::OdometryJob {
            robot: self.robot.clone(),
            profile: self.root.join("profiles").join(name),
            mode: self.odometry.mode,
            plan,
            default_walk: self.odometry.default_walk,
            seed: self.home.setup.seed,
            surface: None,
        };
        match super::worker::start_odometry(job, &self.opening, self.pace(), &self.root) {
            Ok((h, log)) => {
                self.run = Some(h);
                self.odometry.sampling = Some(Vec::new());
                self.odometry.budget = plan.speeds * plan.repeats;
                self.odometry.adaptive = plan.adaptive;
                self.log_path = Some(log);
                self.estopped = false;
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Starts the layout verification run for the mode chosen on the home screen.
    fn start_check(&mut self) {
        let s = &self.home.setup;
        let surface = match Surface::resolve(Surface::PRESETS[s.surface]) {
            Ok(x) => x,
            Err(e) => {
                self.error = Some(e.to_string());
                return;
            }
        };
        let job = super::worker::CheckJob {
            robot: self.robot.clone(),
            opening: self.opening.clone(),
            surface,
            mode: s.mode,
            seed: s.seed,
            pace: PACES[s.pace],
        };
        match super::worker::start_check(job) {
            Ok(h) => {
                self.run = Some(h);
                self.lay_marks.checking = true;
                self.lay_marks.marks_seen = 0;
                self.lay_marks.report = None;
                self.estopped = false;
            }
            Err(e) => self.error = Some(e),
        }
    }

    fn cycle(&mut self, by: usize) {
        let i = Screen::ALL
            .iter()
            .position(|s| *s == self.screen)
            .unwrap_or(0);
        self.screen = Screen::ALL[(i + by) % Screen::ALL.len()];
    }

    fn ask_quit(&mut self) {
        if self.any_running() {
            self.confirm = Some(Confirm::Quit);
        } else {
            self.quit = true;
        }
    }

    fn estop(&mut self) {
        if let Some(r) = &self.run {
            r.control.estop();
        }
        self.estopped = true;
        self.confirm = None;
    }

    /// Releases the latched e-stop; a calibration it stopped may then go on.
    fn release_estop(&mut self) {
        self.estopped = false;
        match self.stopped_log.take() {
            Some(log) => self.confirm = Some(Confirm::ContinueRun(log)),
            None => self.notice = Some("e-stop released".into()),
        }
    }

    /// Goes on with the calibration logged at `log` from where it stopped (the same resume as
    /// `walkcal resume`): the screens fold its events again from the start.
    fn continue_run(&mut self, log: &std::path::Path) {
        match super::worker::start_resume(&self.root, log, self.pace(), &self.opening) {
            Ok(handle) => {
                self.session = SessionState::new();
                self.result = None;
                self.log_path = Some(log.to_path_buf());
                self.run = Some(handle);
                self.run_started = Some(std::time::Instant::now());
                self.screen = Screen::Calibrate;
                self.notice = Some(format!("going on with {}", log.display()));
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Robot time per wall second set up.
    fn pace(&self) -> u32 {
        PACES[self.home.setup.pace]
    }

    fn set_pace(&mut self, by: i32) {
        let i = (self.home.setup.pace as i32 + by).clamp(0, PACES.len() as i32 - 1) as usize;
        self.home.setup.pace = i;
        if let Some(r) = &self.run {
            r.control.set_pace(PACES[i]);
        }
    }

    /// Starts a calibration with the set-up (`force`: an existing profile may be replaced).
    pub fn start(&mut self, force: bool) {
        let s = self.home.setup.clone();
        let surface = match Surface::resolve(Surface::PRESETS[s.surface]) {
            Ok(x) => x,
            Err(e) => {
                self.error = Some(e.to_string());
                return;
            }
        };
        let mut options = if s.quick {
            CalibrationOptions::quick(s.mode, s.sets, s.seed)
        } else {
            CalibrationOptions::paper(s.mode, s.sets, s.seed)
        };
        options.optimizer = s.optimizer;
        if BUDGETS_MIN[s.budget] > 0 {
            options.budget_s = Some(60.0 * BUDGETS_MIN[s.budget] as f64);
        }
        let (root, robot) = (self.root.clone(), self.robot.clone());
        let started = super::worker::Started {
            robot: robot.clone(),
            surface: surface.clone(),
            mode: s.mode,
            seed: s.seed,
            team: !self.team.is_empty(),
        };
        // The header once the robot has said who it is: the default profile carries its id,
        // and one that holds this mode already is only replaced once the operator says so.
        let mut id = None;
        let make_header = |robot_id: &str| {
            use super::worker::StartRefused;
            let relative = walkcal_core::profile::default_path(robot_id, &surface.name);
            let profile = root.join(&relative);
            walkcal_core::profile::Profile::check_target(&profile, &surface.name, s.mode, force)
                .map_err(|e| match e {
                    walkcal_core::profile::ProfileError::Exists(_) => {
                        StartRefused::ProfileExists(relative.display().to_string())
                    }
                    e => StartRefused::Other(e.to_string()),
                })?;
            id = Some(robot_id.to_string());
            Ok(LogHeader::new(
                &robot,
                surface.clone(),
                s.mode,
                s.seed,
                options,
                &profile,
                force,
            ))
        };
        match super::worker::start(
            &self.root,
            &started,
            make_header,
            PACES[s.pace],
            &self.opening,
        ) {
            Ok((handle, log, header)) => {
                self.robot_id = id;
                self.session = SessionState::new();
                self.result = None;
                self.estopped = false;
                self.header = Some(header);
                self.log_path = Some(log);
                self.run = Some(handle);
                self.run_started = Some(std::time::Instant::now());
                self.screen = Screen::Calibrate;
            }
            Err(super::worker::StartRefused::ProfileExists(p)) => {
                self.confirm = Some(Confirm::ReplaceProfile(p))
            }
            Err(super::worker::StartRefused::Other(e)) => self.error = Some(e),
        }
    }

    /// Takes in everything the worker has sent; returns how many messages there were.
    pub fn drain_worker(&mut self) -> usize {
        let mut n = 0;
        for (k, b) in self.team.iter_mut().enumerate() {
            if k != self.team_sel {
                n += b.drain();
            }
        }
        loop {
            let Some(r) = &self.run else { return n };
            let Ok(msg) = r.rx.try_recv() else { return n };
            n += 1;
            self.on_worker(msg);
        }
    }

    /// The run has ended: its thread is joined.
    fn run_ended(&mut self) {
        if let Some(h) = self.run.take() {
            let _ = h.thread.join();
        }
    }

    /// Handles one worker message.
    pub(crate) fn on_worker(&mut self, msg: WorkerMsg) {
        match msg {
            WorkerMsg::Event(_, Event::MarkSeen { .. }) if self.lay_marks.checking => {
                self.lay_marks.marks_seen += 1
            }
            WorkerMsg::Event(_, _) if self.lay_marks.checking => {}
            WorkerMsg::Event(
                _,
                Event::Measured {
                    requested, value, ..
                },
            ) if self.odometry.sampling.is_some() => self.odometry.measured(requested, value),
            WorkerMsg::Event(_, _) if self.odometry.sampling.is_some() => {}
            WorkerMsg::Event(_, Event::LocalizeFinished { .. })
                if self.localize.progress.is_some() =>
            {
                if let Some((done, _)) = &mut self.localize.progress {
                    *done += 1;
                }
            }
            WorkerMsg::Event(_, _) if self.localize.progress.is_some() => {}
            WorkerMsg::Localized(r) => {
                self.run_ended();
                self.localize.progress = None;
                self.files = Files::scan(&self.root);
                match (r, self.log_path.clone()) {
                    (Ok(_), Some(log)) => {
                        if let Err(e) = self.open_localize(&self.root.join(log)) {
                            self.error = Some(e);
                        }
                    }
                    (Ok(_), None) => {}
                    (Err(e), _) => self.error = Some(format!("localization: {e}")),
                }
            }
            WorkerMsg::Sampled(r) => {
                self.run_ended();
                self.odometry.sampling = None;
                self.files = Files::scan(&self.root);
                if let Err(e) = r {
                    self.error = Some(format!("odometry sampling: {e}"));
                }
            }
            WorkerMsg::Event(t, e) => self.session.apply(t, &e),
            WorkerMsg::Checked(r) => {
                self.run_ended();
                self.lay_marks.checking = false;
                match r {
                    Ok(rep) => self.lay_marks.report = Some(rep),
                    Err(e) => self.error = Some(format!("verification run: {e}")),
                }
            }
            WorkerMsg::Link(m) => self.link_news = link_news(m),
            WorkerMsg::Finished(r) => {
                self.run_ended();
                self.files = Files::scan(&self.root);
                match r {
                    Ok(res) => {
                        self.result = Some(*res);
                        self.screen = Screen::Response;
                    }
                    Err(e) => {
                        if self.estopped {
                            self.stopped_log = self.log_path.clone();
                        }
                        self.error = Some(e)
                    }
                }
            }
        }
    }

    /// Robot time a run still needs, s (the protocol's estimate from where the run stands:
    /// the measurements left in its plan, each timed by its requested speed).
    pub fn robot_time_left_s(&self) -> Option<f64> {
        let o = self.header.as_ref()?.options.as_ref()?;
        o.robot_time_left_s(&self.session.standing())
    }

    /// Wall-clock time the calibration under way needs for `robot_left_s` more of robot
    /// time, s, at the rate robot time has gone so far (the pace, and how fast this machine
    /// simulates or the robot walks); `None` when nothing runs or too little has gone.
    pub fn wall_left_s(&self, robot_left_s: f64) -> Option<f64> {
        let wall = self.run_started?.elapsed().as_secs_f64();
        let robot = self.session.robot_seconds;
        if self.run.is_none() || wall < 2.0 || robot <= 0.0 {
            return None;
        }
        Some(robot_left_s * wall / robot)
    }

    /// The top requested speed of the mode set up.
    pub fn top_speed(&self) -> f64 {
        self.header
            .as_ref()
            .map_or(self.home.setup.mode, |h| h.mode)
            .max_speed(&EngineConstants::default())
    }

    /// Opens a logged session for replay: a calibration or odometry sampling on the calibrate
    /// screen, paused at the start; a localization on the Localize screen, its runs
    /// recomputed from the log.
    pub fn open_replay(&mut self, log: walkcal_core::session::log::Log, path: &str) {
        if log.header.command == "localize" {
            self.header = Some(log.header);
            self.screen = Screen::Localize;
            if let Err(e) = self.open_localize(std::path::Path::new(path)) {
                self.error = Some(e);
            }
            return;
        }
        self.header = Some(log.header);
        self.session = SessionState::new();
        self.result = None;
        self.screen = Screen::Calibrate;
        self.replay = Some(Replay::new(log.records, path));
    }

    /// Advances a playing replay by `wall_s` of wall time.
    pub fn tick(&mut self, wall_s: f64) {
        let Some(r) = &mut self.replay else { return };
        for rec in r.advance(wall_s) {
            self.session.apply(rec.robot_s, &rec.event);
        }
    }

    /// Rebuilds the state from the start of the log up to event `pos`.
    fn replay_seek(&mut self, pos: usize) {
        let Some(r) = &mut self.replay else { return };
        self.session = SessionState::new();
        for rec in r.seek(pos) {
            self.session.apply(rec.robot_s, &rec.event);
        }
    }

    /// The session log `x` writes the report of: the one replayed, else the last run's.
    pub(crate) fn report_source(&self) -> Option<PathBuf> {
        match &self.replay {
            Some(r) => Some(PathBuf::from(&r.path)),
            None => self.log_path.as_ref().map(|l| self.root.join(l)),
        }
    }

    /// Every log the report of `x` takes: the session on screen's, and with a team every other
    /// robot's last run too (the report then compares them side by side).
    fn report_logs(&self, first: PathBuf) -> Vec<PathBuf> {
        let mut logs = vec![first];
        if self.replay.is_none() {
            logs.extend(
                self.team
                    .iter()
                    .enumerate()
                    .filter(|(k, _)| *k != self.team_sel)
                    .filter_map(|(_, b)| b.log_path.as_ref().map(|l| self.root.join(l))),
            );
        }
        logs
    }

    /// Writes the HTML report of the session on screen (see [`App::report_source`]; with a
    /// team, every robot's last run with it) to `reports/<log name>.html` under the root, a
    /// name not yet taken (`-2`, `-3`, ... after it), and says where.
    fn write_report(&mut self) {
        let Some(log) = self.report_source() else {
            return;
        };
        let stem = log
            .file_stem()
            .map_or("report".to_string(), |s| s.to_string_lossy().into_owned());
        let dir = self.root.join("reports");
        let target = (1..)
            .map(|k| {
                dir.join(if k == 1 {
                    format!("{stem}.html")
                } else {
                    format!("{stem}-{k}.html")
                })
            })
            .find(|p| !p.exists())
            .unwrap_or_else(|| dir.join(format!("{stem}.html")));
        let logs = walkcal_report::read_logs(&self.report_logs(log.clone()));
        match walkcal_report::write(&logs, &target, None, false) {
            Ok(w) => {
                let shown = w
                    .html
                    .strip_prefix(&self.root)
                    .unwrap_or(&w.html)
                    .display()
                    .to_string();
                let unread = logs.iter().map(|l| l.problems.len()).sum::<usize>();
                self.notice = Some(if unread == 0 {
                    format!("report written to {shown}")
                } else {
                    format!(
                        "report written to {shown}; {unread} part(s) of the log could not be read (the report says which)"
                    )
                });
            }
            Err(e) => self.error = Some(format!("report: {e}")),
        }
    }

    /// Saves the selected profile under a new, dated name beside it (a known-good profile
    /// kept before the next calibration replaces it); never overwrites a file.
    fn save_profile_copy(&mut self) {
        let Some(name) = self.files.profiles.get(self.profile_sel).cloned() else {
            return;
        };
        let Some(Ok(p)) = self.files.loaded.get(self.profile_sel).cloned() else {
            self.error = Some(format!("{name} cannot be read: nothing to save"));
            return;
        };
        let stem = name.trim_end_matches(".toml");
        let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%SZ");
        let target = self
            .root
            .join("profiles")
            .join(format!("{stem}-{stamp}.toml"));
        if target.exists() {
            self.error = Some(format!("{} exists already", target.display()));
            return;
        }
        match p.save(&target, false) {
            Ok(()) => {
                self.notice = Some(format!("saved a copy as {}", target.display()));
                self.files = Files::scan(&self.root);
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// The selected profile as read at the last scan (or why it could not be read).
    pub(crate) fn selected_profile(
        &self,
    ) -> Option<&Result<walkcal_core::profile::Profile, String>> {
        self.profile_at(self.profile_sel)
    }

    /// The profile at index `i` of the list, as read at the last scan.
    pub(crate) fn profile_at(
        &self,
        i: usize,
    ) -> Option<&Result<walkcal_core::profile::Profile, String>> {
        self.files.loaded.get(i)
    }
}
