//! The Home screen: the session's settings, the floor layout and what is on disk. Its state is
//! the set-up form; Enter asks the app to start the calibration it sets up.

#[allow(unused_imports)]
use super::*;
use crate::app::{Action, Ctx};
use ratatui::crossterm::event::{KeyCode, KeyEvent};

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
    /// The optimizer of stages 1 and 2.
    pub optimizer: OptimizerKind,
}

/// Robot-time budgets offered, minutes (0: none). A budget is a hard limit, and a run that
/// cannot confirm and validate its sets within it stops without a profile: the smallest is
/// about what the quick protocol needs for two sets on the simulated robot.
pub const BUDGETS_MIN: [u32; 6] = [0, 15, 20, 30, 45, 60];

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

/// The home screen's state: the form and its selected row.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Home {
    /// The set-up form.
    pub setup: Setup,
    /// Selected form row.
    pub row: usize,
}

impl Home {
    /// One key on the home screen.
    pub(crate) fn on_key(&mut self, k: KeyEvent, ctx: &Ctx) -> Option<Action> {
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => self.row = (self.row + SETUP_ROWS - 1) % SETUP_ROWS,
            KeyCode::Down | KeyCode::Char('j') => self.row = (self.row + 1) % SETUP_ROWS,
            KeyCode::Left | KeyCode::Char('h') if !ctx.running => return self.change(-1),
            KeyCode::Right | KeyCode::Char('l') if !ctx.running => return self.change(1),
            KeyCode::Enter | KeyCode::Char('s') if !ctx.running => return Some(Action::Calibrate),
            _ => {}
        }
        None
    }

    /// Changes the selected setting by one step (the pace through the app: a run may use it).
    fn change(&mut self, by: i64) -> Option<Action> {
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
            6 => return Some(Action::Pace(by as i32)),
            _ => {
                let all = OptimizerKind::ALL;
                let i = all.iter().position(|k| *k == s.optimizer).unwrap_or(0);
                s.optimizer = all[wrap(i, all.len())];
            }
        }
        None
    }

    /// The profile path the set-up writes to, relative to the root, for a robot of
    /// `robot_id` (one file per robot and surface, every mode in it); with no id yet (a robot
    /// not yet opened), the path with `<robot id>` in the id's place.
    pub fn profile_path(&self, robot_id: Option<&str>) -> String {
        let surface = Surface::PRESETS[self.setup.surface];
        match robot_id {
            Some(id) => walkcal_core::profile::default_path(id, surface)
                .display()
                .to_string(),
            None => format!("profiles/<robot id>-{surface}.toml"),
        }
    }
}

/// The robot runs use, as the operator reads it.
pub(super) fn robot_description(robot: &str) -> String {
    match robot.strip_prefix("sim:") {
        _ if robot == "sim" => "the simulated quadruped (rapier3d), camera on its head".into(),
        Some(v) => format!("the simulated quadruped, variant {v}"),
        None => format!("the robot at {robot} (robot link)"),
    }
}

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    // Side by side where a form row fits in half the width; the form above the venue where
    // it does not (80 columns).
    let wide = area.width >= 120;
    let [form, side] = if wide {
        Layout::horizontal([Constraint::Percentage(45), Constraint::Percentage(55)]).areas(area)
    } else {
        Layout::vertical([Constraint::Length(16), Constraint::Min(0)]).areas(area)
    };
    let s = &app.home.setup;
    let pace = match PACES[s.pace] {
        0 => "as fast as the machine can".to_string(),
        x => format!("x{x} robot time"),
    };
    let rows = [
        ("Surface", Surface::PRESETS[s.surface].to_string()),
        ("Walk mode", s.mode.name().to_string()),
        ("Parameter sets", s.sets.to_string()),
        ("Protocol", {
            let minutes = walkcal_core::calibrate::typical_minutes_text(s.mode, s.quick);
            if s.quick {
                format!("quick (short, about {minutes} robot min)")
            } else {
                format!("paper (about {minutes} robot min)")
            }
        }),
        ("Seed", s.seed.to_string()),
        (
            "Robot budget",
            match BUDGETS_MIN[s.budget] {
                0 => "none (the protocol decides)".to_string(),
                m => format!("{m} robot min at most"),
            },
        ),
        ("Pace", pace),
        (
            "Optimizer",
            match s.optimizer {
                OptimizerKind::Anneal => "anneal (the paper's annealing)".to_string(),
                k if k == OptimizerKind::RECOMMENDED => {
                    format!("{k} (the default: the best results measured)")
                }
                k => k.to_string(),
            },
        ),
    ];
    let mut lines = vec![
        Line::from(format!("Robot: {}", robot_description(&app.robot))),
        Line::from(""),
    ];
    for (i, (k, v)) in rows.iter().enumerate() {
        let selected = i == app.home.row;
        let style = if selected {
            t.bold().patch(t.fg(Color::Yellow))
        } else {
            Style::default()
        };
        lines.push(Line::from(vec![
            Span::styled(if selected { "> " } else { "  " }, style),
            Span::styled(format!("{k:<16}"), style),
            Span::styled(format!("< {v} >"), style),
        ]));
    }
    lines.push(Line::from(""));
    let next = if let Some(r) = &app.replay {
        format!(
            "Replaying {}: the screens show the logged session (q quits).",
            r.path
        )
    } else if app.lay_marks.checking {
        "The layout is being checked: see 5 Lay marks.".to_string()
    } else if app.running() {
        "A calibration is running: see 2 Calibrate.".to_string()
    } else if app
        .lay_marks
        .report
        .as_ref()
        .is_some_and(|r| r.ok && r.mode == s.mode)
    {
        format!(
            "Layout checked. Next: press Enter to calibrate {} walking; the profile goes to {}.",
            s.mode.name(),
            app.home.profile_path(app.robot_id.as_deref())
        )
    } else {
        format!(
            "Next: lay the marks and check them (5 Lay marks), then press Enter to calibrate {} walking; the profile goes to {}.",
            s.mode.name(),
            app.home.profile_path(app.robot_id.as_deref())
        )
    };
    lines.push(Line::styled(next, t.bold()));
    f.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(" Set up "))
            .wrap(Wrap { trim: false }),
        form,
    );

    let mut info = vec![Line::styled("Floor marks", t.bold())];
    info.extend(layout_lines(s.mode));
    info.push(Line::from(""));
    if wide {
        info.push(Line::styled("Profiles", t.bold()));
        info.extend(list_files(&app.files.profiles, 5));
        info.push(Line::from(""));
        info.push(Line::styled("Last sessions", t.bold()));
        info.extend(list_files(&app.files.logs, 5));
    } else {
        info.push(Line::from(format!(
            "{} profiles (4 Profiles), {} session logs in logs/",
            app.files.profiles.len(),
            app.files.logs.len()
        )));
    }
    f.render_widget(
        Paragraph::new(info)
            .block(Block::bordered().title(" The venue "))
            .wrap(Wrap { trim: false }),
        side,
    );
}
