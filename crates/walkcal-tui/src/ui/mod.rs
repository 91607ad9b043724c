//! The screens, one module each: its state, a key handler that returns [`Action`]s for the app,
//! and a pure render function from the app to a frame. The frame around them (tabs, footer,
//! help, the confirmation box) and the pieces they share are here.
//!
//! [`Action`]: crate::app::Action

use crate::app::{App, Confirm, PACES, Screen};
use ratatui::Frame;
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::{
    Axis, Block, Chart, Clear, Dataset, Gauge, GraphType, Paragraph, Tabs, Wrap,
};
use walkcal_core::calibrate::optimizer::OptimizerKind;
use walkcal_core::gait::{PARAM_SPECS, WalkMode};
use walkcal_core::session::StageKind;
use walkcal_core::venue::surface::Surface;

mod calibrate;
pub mod home;
pub mod layout;
pub mod localize;
pub mod odometry;
pub mod profiles;
mod response;

use layout::layout_lines;
use response::response_chart;

/// Colors, or none with NO_COLOR.
pub(super) struct Theme {
    on: bool,
}

impl Theme {
    fn fg(&self, c: Color) -> Style {
        if self.on {
            Style::default().fg(c)
        } else {
            Style::default()
        }
    }
    fn bold(&self) -> Style {
        Style::default().add_modifier(Modifier::BOLD)
    }
}

/// Draws the whole app.
pub fn render(f: &mut Frame, app: &App) {
    let t = Theme { on: !app.no_color };
    let [top, body, foot] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Min(0),
        Constraint::Length(1),
    ])
    .areas(f.area());
    render_tabs(f, app, &t, top);
    match app.screen {
        Screen::Home => home::render(f, app, &t, body),
        Screen::Calibrate => calibrate::render(f, app, &t, body),
        Screen::Response => response::render(f, app, &t, body),
        Screen::Profiles => profiles::render(f, app, &t, body),
        Screen::Layout => layout::render(f, app, &t, body),
        Screen::Odometry => odometry::render(f, app, &t, body),
        Screen::Localize => localize::render(f, app, &t, body),
    }
    render_footer(f, app, &t, foot);
    if app.help {
        render_help(f, app, f.area());
    }
    if let Some(c) = &app.confirm {
        render_confirm(f, c, &t, f.area());
    }
}

pub(super) fn render_tabs(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let [left, right] =
        Layout::horizontal([Constraint::Min(30), Constraint::Length(60)]).areas(area);
    let titles = Screen::ALL
        .iter()
        .enumerate()
        .map(|(i, s)| format!("{} {}", i + 1, s.title()));
    let sel = Screen::ALL
        .iter()
        .position(|s| *s == app.screen)
        .unwrap_or(0);
    f.render_widget(
        Tabs::new(titles)
            .select(sel)
            .highlight_style(t.bold().patch(t.fg(Color::Yellow))),
        left,
    );
    let state = if let Some(r) = &app.replay {
        Span::styled(
            format!(
                " replay {} {}/{} x{} ",
                if r.playing { "playing" } else { "paused" },
                r.pos,
                r.records.len(),
                crate::replay::REPLAY_SPEEDS[r.speed]
            ),
            t.fg(Color::Magenta),
        )
    } else if app.estopped {
        Span::styled(" E-STOPPED ", t.bold().patch(t.fg(Color::Red)))
    } else if app.link_news.is_some() && app.run.is_some() {
        Span::styled(
            " waiting for the robot link ",
            t.bold().patch(t.fg(Color::Yellow)),
        )
    } else if let Some(r) = &app.run {
        if r.control.paused() {
            Span::styled(" paused ", t.fg(Color::Yellow))
        } else {
            Span::styled(" running ", t.fg(Color::Green))
        }
    } else {
        Span::raw(" idle ")
    };
    let pace = match PACES[app.home.setup.pace] {
        0 => "max".to_string(),
        x => format!("x{x}"),
    };
    let surface = app
        .header
        .as_ref()
        .map_or(Surface::PRESETS[app.home.setup.surface], |h| {
            &h.surface.name
        });
    f.render_widget(
        Paragraph::new(Line::from(vec![
            Span::raw(if app.robot == "sim" {
                format!("walkcal · sim robot on {surface} · pace {pace} ·")
            } else {
                format!("walkcal · robot {} · pace {pace} ·", app.robot)
            }),
            state,
        ]))
        .right_aligned(),
        right,
    );
}

pub(super) fn render_footer(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let line = if let Some(e) = &app.error {
        Line::styled(format!("error: {e}"), t.fg(Color::Red))
    } else if let Some(m) = &app.notice {
        Line::styled(m.clone(), t.fg(Color::Green))
    } else if let Some(m) = app.link_news.as_ref().filter(|_| app.running()) {
        Line::styled(format!("robot link: {m}"), t.fg(Color::Yellow))
    } else {
        let keys = match (app.screen, app.running()) {
            _ if app.replay.is_some() => {
                "space play/pause  ←→ step a measurement  [ ] seek 10 %  Home End  +/- speed  Tab screens  q quit"
            }
            (Screen::Home, false) => {
                "↑↓ choose  ←→ change  Enter start  Tab screens  ? keys  q quit"
            }
            (_, true) => {
                "e E-STOP  space pause/resume  a abort  +/- pace  Tab screens  ? keys  q quit"
            }
            (Screen::Profiles, _) => {
                "↑↓ choose  c mark / unmark for comparison  s save a dated copy  r rescan  Tab screens  ? keys  q quit"
            }
            _ => "Tab screens  1-7 screen  +/- pace  ? keys  q quit",
        };
        Line::styled(keys, t.fg(Color::DarkGray))
    };
    f.render_widget(Paragraph::new(line), area);
}

/// The search's name over its trace.
pub(super) fn optimizer_title(app: &App) -> &'static str {
    match app.optimizer() {
        OptimizerKind::Anneal => "Annealing",
        OptimizerKind::Random => "Random search",
        OptimizerKind::Cmaes => "CMA-ES",
        OptimizerKind::Bayes => "Bayesian optimization",
    }
}

pub(super) fn list_files(names: &[String], n: usize) -> Vec<Line<'static>> {
    if names.is_empty() {
        return vec![Line::from("  (none yet)")];
    }
    names
        .iter()
        .take(n)
        .map(|s| Line::from(format!("  {s}")))
        .collect()
}

pub(super) fn axis_labels(lo: f64, hi: f64, digits: usize) -> Vec<Line<'static>> {
    vec![
        Line::from(format!("{lo:.digits$}")),
        Line::from(format!("{:.digits$}", 0.5 * (lo + hi))),
        Line::from(format!("{hi:.digits$}")),
    ]
}

pub(super) fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}

pub(super) fn render_help(f: &mut Frame, app: &App, area: Rect) {
    let mut lines = vec![
        Line::from("Everywhere"),
        Line::from("  ?          this help (any key closes it)"),
        Line::from("  Tab, 1-7   switch screens"),
        Line::from("  + / -      pace of the simulated robot: x1, x10, max"),
        Line::from("  q, Esc     quit (asks first while a run is going)"),
        Line::from("While a run is going"),
        Line::from("  e          E-STOP: the motors hold, the run stops"),
        Line::from("  space      pause / resume"),
        Line::from("  a          abort (asks first)"),
    ];
    if app.replay.is_some() {
        lines.push(Line::from("Replay"));
        lines.push(Line::from("  space      play / pause"));
        lines.push(Line::from("  ← →        step back / on by one measurement"));
        lines.push(Line::from(
            "  [ ]        seek 10 % back / on; Home, End: start, end",
        ));
        lines.push(Line::from("  + -        replay speed x1 .. x100"));
    }
    if app.screen == Screen::Home {
        lines.push(Line::from("Home"));
        lines.push(Line::from("  ↑ ↓        choose a setting"));
        lines.push(Line::from("  ← →        change it"));
        lines.push(Line::from("  Enter      start the calibration"));
    }
    if app.screen == Screen::Localize {
        lines.push(Line::from("Localize"));
        lines.push(Line::from(
            "  l          open the next localization log in logs/",
        ));
        lines.push(Line::from(
            "  r, R       run the experiment on the selected profile: 1 seed, 5 seeds",
        ));
        lines.push(Line::from(
            "  ← →        condition      ↑ ↓  trajectory      s  seed",
        ));
    }
    if app.screen == Screen::Odometry {
        lines.push(Line::from("Odometry"));
        lines.push(Line::from("  ↑ ↓        choose a profile"));
        lines.push(Line::from("  ← →, m     walk mode"));
        lines.push(Line::from("  w          calibrated walk / default walk"));
        lines.push(Line::from("  r          read the profiles again"));
        lines.push(Line::from(
            "  o, O       sample this table: adaptive 20 x 10, quick 6 x 3",
        ));
    }
    if app.screen == Screen::Layout {
        lines.push(Line::from("Lay marks"));
        lines.push(Line::from("  ↑ ↓        choose a checklist item"));
        lines.push(Line::from("  Enter, x   tick it"));
        lines.push(Line::from(
            "  v          verification run: walk the line twice, check marks",
        ));
    }
    let r = centered(area, 62, lines.len() as u16 + 2);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" Keys ")),
        r,
    );
}

pub(super) fn render_confirm(f: &mut Frame, c: &Confirm, t: &Theme, area: Rect) {
    let q = match c {
        Confirm::Quit => "A run is going. Quit and stop it? (y / n)".to_string(),
        Confirm::Abort => "Abort the run? (y / n)".to_string(),
        Confirm::ReplaceProfile(p) => {
            format!("{p} exists. Replace it (the old one is kept as .bak)? (y / n)")
        }
    };
    let r = centered(area, (q.len() as u16 + 4).max(30), 3);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(q).block(Block::bordered().border_style(t.fg(Color::Yellow))),
        r,
    );
}
