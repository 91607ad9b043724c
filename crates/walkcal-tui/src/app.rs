//! The TUI's state and its `update`: keys and worker messages in, state out. Nothing here
//! draws or touches the terminal, so the whole app runs in tests from a scripted key list.

use super::worker::{RunHandle, WorkerMsg};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::path::PathBuf;
use walkcal_core::calibrate::optimizer::OptimizerKind;
use walkcal_core::calibrate::{CalibrationOptions, CalibrationResult};
use walkcal_core::gait::{EngineConstants, WalkMode};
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
    /// A localisation session: the field, true and estimated paths, the Table-3 numbers.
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
            Screen::Localize => "Localise",
        }
    }
}

/// A question waiting for y / n.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Confirm {
    /// Quit while a run is going.
    Quit,
    /// Abort the run.
    Abort,
    /// Start, replacing an existing profile (kept as .bak).
    ReplaceProfile(String),
}

/// Simulated robot time per wall second: x1, x10, or as fast as the machine can (0).
pub const PACES: [u32; 3] = [1, 10, 0];

/// Replay speeds: robot seconds per wall second.
pub const REPLAY_SPEEDS: [f64; 7] = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0];

/// A logged session played back through the same state the live run builds.
#[derive(Debug, Clone)]
pub struct Replay {
    /// The log's events.
    pub records: Vec<walkcal_core::session::log::LogRecord>,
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

/// The set-up form on the home screen.
#[derive(Debug, Clone, PartialEq)]
pub struct Setup {
    /// Surface preset index into [`Surface::PRESETS`].
    pub surface: usize,
    /// Walk mode.
    pub mode: WalkMode,
    /// Parameter sets, 1 to 6.
    pub sets: usize,
    /// The short protocol or the paper's.
    pub quick: bool,
    /// Seed.
    pub seed: u64,
    /// Index into [`PACES`].
    pub pace: usize,
    /// Index into [`BUDGETS_MIN`].
    pub budget: usize,
    /// The optimiser of stages 1 and 2.
    pub optimizer: OptimizerKind,
}

/// Robot-time budgets offered, minutes (0: none).
pub const BUDGETS_MIN: [u32; 6] = [0, 1, 5, 10, 20, 40];

impl Default for Setup {
    fn default() -> Self {
        Self {
            surface: 0,
            mode: WalkMode::Forward,
            sets: 2,
            quick: true,
            seed: 1,
            pace: 2,
            budget: 0,
            optimizer: OptimizerKind::RECOMMENDED,
        }
    }
}

/// Number of rows in the set-up form.
pub(crate) const SETUP_ROWS: usize = 8;

/// The app.
pub struct App {
    /// Screen shown.
    pub screen: Screen,
    /// Set-up form.
    pub setup: Setup,
    /// Selected form row.
    pub row: usize,
    /// The session's state, folded from its events.
    pub session: SessionState,
    /// The header of the session under way or last run.
    pub header: Option<LogHeader>,
    /// The log of the session.
    pub log_path: Option<PathBuf>,
    /// The run under way.
    pub run: Option<RunHandle>,
    /// The last run's result.
    pub result: Option<CalibrationResult>,
    /// The last error, shown until the next key.
    pub error: Option<String>,
    /// A question waiting for y / n.
    pub confirm: Option<Confirm>,
    /// The key help overlay is shown.
    pub help: bool,
    /// The app should end.
    pub quit: bool,
    /// Folder logs/ and profiles/ are written under.
    pub root: PathBuf,
    /// Colours off (NO_COLOR).
    pub no_color: bool,
    /// The robot was e-stopped.
    pub estopped: bool,
    /// Profiles and session logs found under the root (newest first), for the home screen.
    pub files: Files,
    /// A session being replayed.
    pub replay: Option<Replay>,
    /// Profiles screen: the selected profile.
    pub profile_sel: usize,
    /// Profiles screen: the profile marked for comparison.
    pub compare_with: Option<usize>,
    /// The robot runs use: `sim`, `sim:VARIANT` or `tcp://HOST:PORT`.
    pub robot: String,
    /// Opens it (the binary's opener, with the link's token; [`no_robots`] until given).
    pub opening: Opening,
    /// The robot link's latest trouble, while it lasts.
    pub link_news: Option<String>,
    /// Layout screen: a verification run is going (it is `run`).
    pub checking: bool,
    /// Layout screen: marks seen so far in the verification run.
    pub check_marks: usize,
    /// Layout screen: the last verification's report, and the mode it was for.
    pub check_report: Option<walkcal_core::layout_check::LayoutReport>,
    /// Layout screen: the checklist, ticked or not, and the selected item.
    pub checklist: [bool; CHECKLIST.len()],
    /// Layout screen: the selected checklist item.
    pub check_row: usize,
    /// Odometry screen: the mode shown.
    pub odometry_mode: WalkMode,
    /// Odometry screen: the default walk's table instead of the calibrated one.
    pub odometry_default_walk: bool,
    /// A passing message for the footer (what was just done).
    pub notice: Option<String>,
    /// Odometry screen: sampling is going (it is `run`): measured speeds per requested speed.
    pub sampling: Option<Vec<(f64, Vec<f64>)>>,
    /// Odometry screen: the most measurements the running plan makes.
    pub sampling_budget: usize,
    /// Localise screen: the experiment is running (it is `run`): runs finished so far and
    /// runs in all.
    pub localizing: Option<(usize, usize)>,
    /// Localise screen: the session shown.
    pub localize: Option<LocalizeView>,
    /// Localise screen: condition shown (0 original, 1 calibrated odometry, 2 calibrated).
    pub loc_condition: usize,
    /// Localise screen: trajectory shown (index into `Trajectory::ALL`).
    pub loc_trajectory: usize,
    /// Localise screen: which of the seeds (round).
    pub loc_seed: usize,
}

/// A localisation session recomputed from its log.
#[derive(Debug, Clone)]
pub struct LocalizeView {
    /// The log.
    pub path: String,
    /// Its runs.
    pub runs: Vec<walkcal_core::localize::RecomputedRun>,
    /// The field they ran on.
    pub field: walkcal_core::localize::Field,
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

/// What the operator ticks off while laying the marks.
pub(crate) const CHECKLIST: [&str; 5] = [
    "floor swept, tape sticks flat, no loose ends",
    "line straight (string or laser along it)",
    "marks every 20 cm, measured from the first, not from each other",
    "clear space at the ends for the turnaround, nobody in the way",
    "robot charged, standing at the start, head camera clean",
];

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
            setup: Setup::default(),
            row: 0,
            session: SessionState::new(),
            header: None,
            log_path: None,
            run: None,
            result: None,
            error: None,
            confirm: None,
            help: false,
            quit: false,
            no_color: std::env::var_os("NO_COLOR").is_some_and(|v| !v.is_empty()),
            estopped: false,
            files: Files::scan(&root),
            replay: None,
            profile_sel: 0,
            compare_with: None,
            robot: "sim".into(),
            opening: no_robots(),
            link_news: None,
            checking: false,
            check_marks: 0,
            check_report: None,
            checklist: [false; CHECKLIST.len()],
            check_row: 0,
            odometry_mode: WalkMode::Forward,
            odometry_default_walk: false,
            notice: None,
            sampling: None,
            sampling_budget: 0,
            localizing: None,
            localize: None,
            loc_condition: 2,
            loc_trajectory: 0,
            loc_seed: 0,
            root,
        }
    }

    /// Whether a calibration is running.
    pub fn running(&self) -> bool {
        self.run.is_some()
    }

    /// The unit of the mode under way or set up.
    pub fn unit(&self) -> &'static str {
        self.header
            .as_ref()
            .map_or(self.setup.mode, |h| h.mode)
            .unit()
    }

    /// The optimiser of the session under way or last run (or set up).
    pub fn optimizer(&self) -> OptimizerKind {
        self.header
            .as_ref()
            .and_then(|h| h.options.as_ref())
            .map_or(self.setup.optimizer, |o| o.optimizer)
    }

    /// The profile path the set-up writes to, relative to the root.
    pub fn profile_path(&self) -> String {
        format!(
            "profiles/{}-{}.toml",
            Surface::PRESETS[self.setup.surface],
            self.setup.mode.name()
        )
    }

    /// Handles one key.
    pub fn on_key(&mut self, k: KeyEvent) {
        self.error = None;
        self.notice = None;
        if k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL) {
            self.ask_quit();
            return;
        }
        // E-stop: one key, on every screen, whatever else is on screen.
        if matches!(k.code, KeyCode::Char('e') | KeyCode::Char('E')) && self.running() {
            self.estop();
            return;
        }
        if let Some(c) = self.confirm.take() {
            if matches!(k.code, KeyCode::Char('y') | KeyCode::Char('Y')) {
                match c {
                    Confirm::Quit => {
                        if let Some(r) = &self.run {
                            r.control.abort();
                        }
                        self.quit = true;
                    }
                    Confirm::Abort => {
                        if let Some(r) = &self.run {
                            r.control.abort();
                        }
                    }
                    Confirm::ReplaceProfile(_) => self.start(true),
                }
            }
            return;
        }
        if self.help {
            self.help = false;
            return;
        }
        if self.replay.is_some() && self.on_replay_key(k) {
            return;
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
            KeyCode::Char('+') | KeyCode::Char('=') => self.set_pace(1),
            KeyCode::Char('-') => self.set_pace(-1),
            _ if self.screen == Screen::Home => self.on_home_key(k),
            _ if self.screen == Screen::Profiles => self.on_profiles_key(k),
            _ if self.screen == Screen::Layout => self.on_layout_key(k),
            _ if self.screen == Screen::Odometry => self.on_odometry_key(k),
            _ if self.screen == Screen::Localize => self.on_localize_key(k),
            _ => {}
        }
    }

    fn on_localize_key(&mut self, k: KeyEvent) {
        match k.code {
            KeyCode::Char('l') if !self.running() => self.open_next_localize_log(),
            KeyCode::Char('r') if !self.running() => self.start_localize(1),
            KeyCode::Char('R') if !self.running() => self.start_localize(5),
            KeyCode::Left => self.loc_condition = (self.loc_condition + 2) % 3,
            KeyCode::Right => self.loc_condition = (self.loc_condition + 1) % 3,
            KeyCode::Up => self.loc_trajectory = (self.loc_trajectory + 2) % 3,
            KeyCode::Down => self.loc_trajectory = (self.loc_trajectory + 1) % 3,
            KeyCode::Char('s') => self.loc_seed += 1,
            _ => {}
        }
    }

    /// Runs the localisation experiment on the selected profile: every trajectory under every
    /// condition, `seeds` runs each, on the app's robot; the log opens when it ends.
    pub(crate) fn start_localize(&mut self, seeds: u64) {
        self.files = Files::scan(&self.root);
        let Some(name) = self.files.profiles.get(self.profile_sel) else {
            self.error =
                Some("no profile to localise with: calibrate and sample odometry first".into());
            return;
        };
        let path = self.root.join("profiles").join(name);
        // Every trajectory where the profile has all three walks; the straight line where it
        // has the forward walk only.
        let trajectory = match walkcal_core::profile::Profile::load(&path) {
            Ok(p)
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
            first_seed: self.setup.seed,
            surface: None,
            field: walkcal_core::localize::Field::default(),
        };
        match super::worker::start_localize(job, &self.opening, PACES[self.setup.pace], &self.root)
        {
            Ok((h, log, runs)) => {
                self.run = Some(h);
                self.localizing = Some((0, runs));
                self.log_path = Some(log);
                self.estopped = false;
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Opens the next `walkcal localize` log under `logs/` (newest first, round).
    pub(crate) fn open_next_localize_log(&mut self) {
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
                "no localisation log in logs/: run `walkcal localize --profile P --log logs/NAME.jsonl`"
                    .into(),
            );
            return;
        }
        let next = match &self.localize {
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
                "{} is a {} log, not a localisation",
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
        // Show a trajectory the session has.
        if let Some(i) = walkcal_core::localize::Trajectory::ALL
            .iter()
            .position(|t| runs.iter().any(|r| r.trajectory == t.name()))
        {
            self.loc_trajectory = i;
        }
        self.localize = Some(LocalizeView {
            path: path.display().to_string(),
            runs,
            field,
        });
        self.loc_seed = 0;
        Ok(())
    }

    fn on_odometry_key(&mut self, k: KeyEvent) {
        let n = self.files.profiles.len().max(1);
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => self.profile_sel = (self.profile_sel + n - 1) % n,
            KeyCode::Down | KeyCode::Char('j') => self.profile_sel = (self.profile_sel + 1) % n,
            KeyCode::Left | KeyCode::Right | KeyCode::Char('m') => {
                let i = WalkMode::ALL
                    .iter()
                    .position(|m| *m == self.odometry_mode)
                    .unwrap_or(0);
                let d = if k.code == KeyCode::Left { 2 } else { 1 };
                self.odometry_mode = WalkMode::ALL[(i + d) % 3];
            }
            KeyCode::Char('w') => self.odometry_default_walk = !self.odometry_default_walk,
            KeyCode::Char('o') if !self.running() => self.start_odometry(false),
            KeyCode::Char('O') if !self.running() => self.start_odometry(true),
            KeyCode::Char('r') => self.files = Files::scan(&self.root),
            _ => {}
        }
    }

    fn on_layout_key(&mut self, k: KeyEvent) {
        let n = CHECKLIST.len();
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => self.check_row = (self.check_row + n - 1) % n,
            KeyCode::Down | KeyCode::Char('j') => self.check_row = (self.check_row + 1) % n,
            KeyCode::Enter | KeyCode::Char('x') => {
                self.checklist[self.check_row] = !self.checklist[self.check_row]
            }
            KeyCode::Char('v') if !self.running() => self.start_check(),
            _ => {}
        }
    }

    /// Samples the odometry table of the selected profile, mode and walk (`quick`: 6 speeds
    /// x 3; otherwise the adaptive plan of 20 x 10).
    pub(crate) fn start_odometry(&mut self, quick: bool) {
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
            mode: self.odometry_mode,
            plan,
            default_walk: self.odometry_default_walk,
            seed: self.setup.seed,
            surface: None,
        };
        match super::worker::start_odometry(job, &self.opening, PACES[self.setup.pace], &self.root)
        {
            Ok((h, log)) => {
                self.run = Some(h);
                self.sampling = Some(Vec::new());
                self.sampling_budget = plan.speeds * plan.repeats;
                self.log_path = Some(log);
                self.estopped = false;
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Starts the layout verification run for the mode chosen on the home screen.
    pub(crate) fn start_check(&mut self) {
        let s = &self.setup;
        let surface = match walkcal_core::venue::surface::Surface::resolve(
            walkcal_core::venue::surface::Surface::PRESETS[s.surface],
        ) {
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
                self.checking = true;
                self.check_marks = 0;
                self.check_report = None;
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
        if self.running() {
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

    fn set_pace(&mut self, by: i32) {
        let i = (self.setup.pace as i32 + by).clamp(0, PACES.len() as i32 - 1) as usize;
        self.setup.pace = i;
        if let Some(r) = &self.run {
            r.control.set_pace(PACES[i]);
        }
    }

    fn on_home_key(&mut self, k: KeyEvent) {
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => self.row = (self.row + SETUP_ROWS - 1) % SETUP_ROWS,
            KeyCode::Down | KeyCode::Char('j') => self.row = (self.row + 1) % SETUP_ROWS,
            KeyCode::Left | KeyCode::Char('h') => self.change(-1),
            KeyCode::Right | KeyCode::Char('l') => self.change(1),
            KeyCode::Enter | KeyCode::Char('s') if !self.running() => {
                let p = self.profile_path();
                if self.root.join(&p).exists() {
                    self.confirm = Some(Confirm::ReplaceProfile(p));
                } else {
                    self.start(false);
                }
            }
            _ => {}
        }
    }

    fn change(&mut self, by: i64) {
        if self.running() {
            return;
        }
        let s = &mut self.setup;
        let wrap = |v: usize, n: usize| ((v as i64 + by).rem_euclid(n as i64)) as usize;
        match self.row {
            0 => s.surface = wrap(s.surface, Surface::PRESETS.len()),
            1 => {
                let i = WalkMode::ALL.iter().position(|m| *m == s.mode).unwrap_or(0);
                s.mode = WalkMode::ALL[wrap(i, WalkMode::ALL.len())];
            }
            2 => s.sets = (s.sets as i64 + by).clamp(1, 6) as usize,
            3 => s.quick = !s.quick,
            4 => s.seed = (s.seed as i64 + by).max(0) as u64,
            5 => s.budget = wrap(s.budget, BUDGETS_MIN.len()),
            6 => self.set_pace(by as i32),
            _ => {
                let all = OptimizerKind::ALL;
                let i = all.iter().position(|k| *k == s.optimizer).unwrap_or(0);
                s.optimizer = all[wrap(i, all.len())];
            }
        }
    }

    /// Starts a calibration with the set-up (`force`: an existing profile may be replaced).
    pub fn start(&mut self, force: bool) {
        let s = self.setup.clone();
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
        let profile = self.profile_path();
        let header = LogHeader::new(
            &self.robot,
            surface,
            s.mode,
            s.seed,
            options,
            &self.root.join(&profile),
            force,
        );
        match super::worker::start(&self.root, header.clone(), PACES[s.pace], &self.opening) {
            Ok((handle, log)) => {
                self.session = SessionState::new();
                self.result = None;
                self.estopped = false;
                self.header = Some(header);
                self.log_path = Some(log);
                self.run = Some(handle);
                self.screen = Screen::Calibrate;
            }
            Err(e) => self.error = Some(e),
        }
    }

    /// Takes in everything the worker has sent; returns how many messages there were.
    pub fn drain_worker(&mut self) -> usize {
        let mut n = 0;
        loop {
            let Some(r) = &self.run else { return n };
            let Ok(msg) = r.rx.try_recv() else { return n };
            n += 1;
            self.on_worker(msg);
        }
    }

    /// Handles one worker message.
    pub(crate) fn on_worker(&mut self, msg: WorkerMsg) {
        match msg {
            WorkerMsg::Event(_, Event::MarkSeen { .. }) if self.checking => self.check_marks += 1,
            WorkerMsg::Event(_, _) if self.checking => {}
            WorkerMsg::Event(
                _,
                Event::Measured {
                    requested, value, ..
                },
            ) if self.sampling.is_some() => {
                if let Some(rows) = &mut self.sampling {
                    match rows
                        .iter_mut()
                        .find(|(r, _)| (*r - requested).abs() < 1e-12)
                    {
                        Some((_, vs)) => vs.push(value),
                        None => {
                            rows.push((requested, vec![value]));
                            rows.sort_by(|a, b| a.0.total_cmp(&b.0));
                        }
                    }
                }
            }
            WorkerMsg::Event(_, _) if self.sampling.is_some() => {}
            WorkerMsg::Event(_, Event::LocalizeFinished { .. }) if self.localizing.is_some() => {
                if let Some((done, _)) = &mut self.localizing {
                    *done += 1;
                }
            }
            WorkerMsg::Event(_, _) if self.localizing.is_some() => {}
            WorkerMsg::Localized(r) => {
                if let Some(h) = self.run.take() {
                    let _ = h.thread.join();
                }
                self.localizing = None;
                self.files = Files::scan(&self.root);
                match (r, self.log_path.clone()) {
                    (Ok(_), Some(log)) => {
                        if let Err(e) = self.open_localize(&self.root.join(log)) {
                            self.error = Some(e);
                        }
                    }
                    (Ok(_), None) => {}
                    (Err(e), _) => self.error = Some(format!("localisation: {e}")),
                }
            }
            WorkerMsg::Sampled(r) => {
                if let Some(h) = self.run.take() {
                    let _ = h.thread.join();
                }
                self.sampling = None;
                self.files = Files::scan(&self.root);
                if let Err(e) = r {
                    self.error = Some(format!("odometry sampling: {e}"));
                }
            }
            WorkerMsg::Event(t, e) => self.session.apply(t, &e),
            WorkerMsg::Checked(r) => {
                if let Some(h) = self.run.take() {
                    let _ = h.thread.join();
                }
                self.checking = false;
                match r {
                    Ok(rep) => self.check_report = Some(rep),
                    Err(e) => self.error = Some(format!("verification run: {e}")),
                }
            }
            WorkerMsg::Link(m) => {
                self.link_news = if m.starts_with("link back") {
                    None
                } else {
                    Some(m)
                }
            }
            WorkerMsg::Finished(r) => {
                if let Some(h) = self.run.take() {
                    let _ = h.thread.join();
                }
                self.files = Files::scan(&self.root);
                match r {
                    Ok(res) => {
                        self.result = Some(*res);
                        self.screen = Screen::Response;
                    }
                    Err(e) => self.error = Some(e),
                }
            }
        }
    }

    /// Robot time a run still needs, s (the protocol's estimate: measurements left in its
    /// plan times the mean measurement so far).
    pub fn robot_time_left_s(&self) -> Option<f64> {
        let o = self.header.as_ref()?.options.as_ref()?;
        o.robot_time_left_s(self.session.evaluations, self.session.robot_seconds)
    }

    /// The top requested speed of the mode set up.
    pub fn top_speed(&self) -> f64 {
        self.header
            .as_ref()
            .map_or(self.setup.mode, |h| h.mode)
            .max_speed(&EngineConstants::default())
    }
}

impl App {
    /// Opens a logged session for replay (on the calibrate screen, paused at the start).
    pub fn open_replay(&mut self, log: walkcal_core::session::log::Log, path: &str) {
        self.header = Some(log.header);
        self.session = SessionState::new();
        self.result = None;
        self.screen = Screen::Calibrate;
        let start = log.records.first().map_or(0.0, |r| r.robot_s);
        self.replay = Some(Replay {
            records: log.records,
            pos: 0,
            playing: false,
            speed: 3,
            clock_s: start,
            path: path.to_string(),
        });
    }

    /// Advances a playing replay by `wall_s` of wall time.
    pub fn tick(&mut self, wall_s: f64) {
        let Some(r) = &mut self.replay else { return };
        if !r.playing {
            return;
        }
        r.clock_s += wall_s * REPLAY_SPEEDS[r.speed];
        while r.pos < r.records.len() && r.records[r.pos].robot_s <= r.clock_s {
            let rec = &r.records[r.pos];
            self.session.apply(rec.robot_s, &rec.event);
            r.pos += 1;
        }
        if r.pos >= r.records.len() {
            r.playing = false;
        }
    }

    /// Rebuilds the state from the start of the log up to event `pos`.
    pub(crate) fn replay_seek(&mut self, pos: usize) {
        let Some(r) = &mut self.replay else { return };
        let pos = pos.min(r.records.len());
        self.session = SessionState::new();
        for rec in &r.records[..pos] {
            self.session.apply(rec.robot_s, &rec.event);
        }
        r.pos = pos;
        r.clock_s = if pos == 0 {
            r.records.first().map_or(0.0, |x| x.robot_s)
        } else {
            r.records[pos - 1].robot_s
        };
    }

    /// The event index just after the next (or, backwards, the previous) measurement.
    fn measurement_step(&self, forward: bool) -> Option<usize> {
        let r = self.replay.as_ref()?;
        let is_m = |i: usize| {
            matches!(
                r.records[i].event,
                walkcal_core::session::Event::Measured { .. }
            )
        };
        if forward {
            (r.pos..r.records.len()).find(|&i| is_m(i)).map(|i| i + 1)
        } else {
            (0..r.pos.saturating_sub(1))
                .rev()
                .find(|&i| is_m(i))
                .map(|i| i + 1)
                .or(Some(0))
        }
    }

    fn on_replay_key(&mut self, k: KeyEvent) -> bool {
        let n = self.replay.as_ref().map_or(0, |r| r.records.len());
        let pos = self.replay.as_ref().map_or(0, |r| r.pos);
        match k.code {
            KeyCode::Char(' ') => {
                if let Some(r) = &mut self.replay {
                    r.playing = !r.playing;
                }
            }
            KeyCode::Right | KeyCode::Char('.') => {
                if let Some(p) = self.measurement_step(true) {
                    self.replay_seek(p);
                }
            }
            KeyCode::Left | KeyCode::Char(',') => {
                if let Some(p) = self.measurement_step(false) {
                    self.replay_seek(p);
                }
            }
            KeyCode::Char(']') => self.replay_seek(pos + n.div_ceil(10)),
            KeyCode::Char('[') => self.replay_seek(pos.saturating_sub(n.div_ceil(10))),
            KeyCode::Home => self.replay_seek(0),
            KeyCode::End => self.replay_seek(n),
            KeyCode::Char('+') | KeyCode::Char('=') => {
                if let Some(r) = &mut self.replay {
                    r.speed = (r.speed + 1).min(REPLAY_SPEEDS.len() - 1);
                }
            }
            KeyCode::Char('-') => {
                if let Some(r) = &mut self.replay {
                    r.speed = r.speed.saturating_sub(1);
                }
            }
            _ => return false,
        }
        true
    }
}

impl App {
    fn on_profiles_key(&mut self, k: KeyEvent) {
        let n = self.files.profiles.len();
        if n == 0 {
            return;
        }
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => self.profile_sel = (self.profile_sel + n - 1) % n,
            KeyCode::Down | KeyCode::Char('j') => self.profile_sel = (self.profile_sel + 1) % n,
            KeyCode::Char('c') => {
                self.compare_with = match self.compare_with {
                    Some(i) if i == self.profile_sel => None,
                    _ => Some(self.profile_sel),
                }
            }
            KeyCode::Char('r') => self.files = Files::scan(&self.root),
            KeyCode::Char('s') => self.save_profile_copy(),
            _ => {}
        }
    }

    /// Saves the selected profile under a new, dated name beside it (a known-good profile
    /// kept before the next calibration replaces it); never overwrites a file.
    pub(crate) fn save_profile_copy(&mut self) {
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
