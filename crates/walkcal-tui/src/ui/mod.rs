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

/// The smallest terminal every screen is complete in.
pub const MIN_SIZE: (u16, u16) = (80, 24);

/// Draws the whole app (below [`MIN_SIZE`], a message saying the size needed).
pub fn render(f: &mut Frame, app: &App) {
    let t = Theme { on: !app.no_color };
    let size = f.area();
    // A team's robot bar takes a line a robot above the screens, which keep their 24 rows.
    let bar = app.team.len() as u16;
    let min_h = MIN_SIZE.1 + bar;
    if size.width < MIN_SIZE.0 || size.height < min_h {
        let text = format!(
            "walkcal needs a terminal of at least {} x {min_h}; this one is {} x {}. Enlarge it (q quits).",
            MIN_SIZE.0, size.width, size.height
        );
        f.render_widget(Paragraph::new(text).wrap(Wrap { trim: true }), size);
        return;
    }
    let [top, robots, body, foot] = Layout::vertical([
        Constraint::Length(1),
        Constraint::Length(bar),
        Constraint::Min(0),
        Constraint::Length(1),
    ])
    .areas(f.area());
    render_tabs(f, app, &t, top);
    if bar > 0 {
        render_robot_bar(f, app, &t, robots);
    }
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

/// A team's robot bar: a line a robot (the one on screen marked), its state, stage, best
/// speed, robot time (min), battery (as the robot last reported it) and link (`sim`, `link`
/// up, `LOST`), at most 80 columns.
fn render_robot_bar(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let unit = app.unit();
    let lines: Vec<Line> = app
        .team
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let here = k == app.team_sel;
            // The robot on screen has its state in the app's own fields.
            let run = if here { app.run.as_ref() } else { b.run.as_ref() };
            let battery = run
                .and_then(|r| r.control.battery_frac())
                .map_or("batt -".to_string(), |f| format!("batt {:.0}%", 100.0 * f));
            let (spec, id, session, running, estopped, result, link, failed) = if here {
                (
                    &app.robot,
                    app.robot_id.as_deref(),
                    &app.session,
                    app.running(),
                    app.estopped,
                    app.result.is_some(),
                    app.link_news.as_deref(),
                    app.error.as_deref(),
                )
            } else {
                (
                    &b.robot,
                    b.robot_id.as_deref(),
                    &b.session,
                    b.run.is_some(),
                    b.estopped,
                    b.result.is_some(),
                    b.link_news.as_deref(),
                    b.failed.as_deref(),
                )
            };
            let (state, color) = if estopped {
                ("E-STOPPED", Color::Red)
            } else if running {
                ("running", Color::Green)
            } else if result {
                ("done", Color::Cyan)
            } else if failed.is_some() {
                ("failed", Color::Red)
            } else {
                ("idle", Color::DarkGray)
            };
            let stage = session
                .stage()
                .map_or("-".to_string(), |s| format!("{:?}", s.stage).to_lowercase());
            let best = session
                .best_speed
                .or_else(|| session.stages.iter().filter_map(|s| s.best_speed).reduce(f64::max))
                .map_or("-".to_string(), |v| format!("{v:.3}"));
            let link = match (link, spec.starts_with("tcp://")) {
                (Some(_), _) => "LOST",
                (None, true) => "link",
                (None, false) => "sim",
            };
            let name = id.unwrap_or(spec.as_str());
            let text = format!(
                "{}{} {name:<18.18} {state:<9} {stage:<9} {best:>5} {unit} {:>4.1} min  {battery}  {link}",
                if here { ">" } else { " " },
                k + 1,
                session.robot_seconds / 60.0,
            );
            let style = if here { t.bold() } else { ratatui::style::Style::default() };
            Line::from(vec![Span::styled(text, style.patch(t.fg(color)))])
        })
        .collect();
    f.render_widget(Paragraph::new(lines), area);
}

/// The state of the app in a few words, for the header (`long`: with what it stands for).
fn state_span<'a>(app: &App, t: &Theme, long: bool) -> Span<'a> {
    if let Some(r) = &app.replay {
        let speed = crate::replay::REPLAY_SPEEDS[r.speed];
        let what = match (r.playing, long) {
            (true, true) => "replay playing",
            (false, true) => "replay paused",
            (true, false) => "replay >",
            (false, false) => "replay ||",
        };
        return Span::styled(
            format!(" {what} {}/{} x{speed} ", r.pos, r.records.len()),
            t.fg(Color::Magenta),
        );
    }
    if app.estopped {
        return Span::styled(" E-STOPPED ", t.bold().patch(t.fg(Color::Red)));
    }
    match &app.run {
        Some(_) if app.link_news.is_some() => Span::styled(
            if long {
                " waiting for the robot link "
            } else {
                " link lost "
            },
            t.bold().patch(t.fg(Color::Yellow)),
        ),
        Some(r) if r.control.paused() => Span::styled(" paused ", t.fg(Color::Yellow)),
        Some(_) => Span::styled(" running ", t.fg(Color::Green)),
        None => Span::raw(" idle "),
    }
}

/// The header: the tabs on the left, the robot and the run's state on the right. The tab
/// titles shorten, and the robot's description goes, before anything is cut.
pub(super) fn render_tabs(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
    let robot = if app.robot == "sim" {
        format!("sim robot on {surface} · pace {pace} ·")
    } else {
        format!("robot {} · pace {pace} ·", app.robot)
    };
    let tabs = |short: bool| -> Vec<String> {
        Screen::ALL
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let title = if short { s.short_title() } else { s.title() };
                format!("{} {title}", i + 1)
            })
            .collect()
    };
    // Each tab takes its title and a divider, and a space each side when padded.
    let width_of = |titles: &[String], padded: bool| -> usize {
        titles
            .iter()
            .map(|x| x.chars().count() + 1 + if padded { 2 } else { 0 })
            .sum()
    };
    let w = usize::from(area.width);
    let (long_state, short_state) = (state_span(app, t, true), state_span(app, t, false));
    let len = |s: &Span| s.content.chars().count();
    let text_len = |x: &Option<String>| x.as_ref().map_or(0, |x| x.chars().count() + 1);
    // From the fullest header to the barest, the first that fits.
    let candidates = [
        (
            tabs(false),
            true,
            Some(format!("walkcal · {robot}")),
            &long_state,
        ),
        (tabs(false), true, Some(robot.clone()), &long_state),
        (tabs(true), true, Some(robot.clone()), &long_state),
        (tabs(true), false, Some(robot.clone()), &long_state),
        (tabs(true), false, None, &long_state),
    ];
    let (titles, padded, text, state) = candidates
        .into_iter()
        .find(|(titles, padded, text, state)| {
            width_of(titles, *padded) + text_len(text) + len(state) <= w
        })
        .unwrap_or((tabs(true), false, None, &short_state));
    let right_w = text_len(&text) + len(state);
    let [left, right] =
        Layout::horizontal([Constraint::Min(0), Constraint::Length(right_w as u16)]).areas(area);
    let sel = Screen::ALL
        .iter()
        .position(|s| *s == app.screen)
        .unwrap_or(0);
    let mut tabs = Tabs::new(titles)
        .select(sel)
        .highlight_style(t.bold().patch(t.fg(Color::Yellow)));
    if !padded {
        tabs = tabs.padding("", "");
    }
    f.render_widget(tabs, left);
    let mut spans = Vec::new();
    if let Some(x) = text {
        spans.push(Span::raw(format!(" {x}")));
    }
    spans.push(state.clone());
    f.render_widget(Paragraph::new(Line::from(spans)).right_aligned(), right);
}

/// The keys of what is on screen, most pressing first: (key, what it does), each one word or
/// two for the footer. The help overlay lists the same keys with the global ones.
pub(crate) fn screen_keys(app: &App) -> Vec<(&'static str, &'static str)> {
    let mut keys = Vec::new();
    if app.estopped && !app.running() {
        keys.push(("u", "release the e-stop"));
    }
    if !app.team.is_empty() {
        if app.any_running() {
            keys.push(("E", "E-STOP ALL"));
        }
        if app.running() {
            keys.push(("e", "E-STOP this"));
        }
        keys.push(("< >", "robot"));
    } else if app.running() {
        keys.push(("e", "E-STOP"));
    }
    if app.running() {
        keys.extend([("space", "pause"), ("a", "abort")]);
    }
    if app.replay.is_some() {
        keys.extend([
            ("space", "play/pause"),
            ("←→", "step"),
            ("[ ]", "seek"),
            ("x", "report"),
            ("Home End", "ends"),
            ("+/-", "speed"),
        ]);
        return keys;
    }
    let idle = !app.running();
    match app.screen {
        Screen::Home => {
            keys.extend([("↑↓", "choose"), ("←→", "change")]);
            if idle {
                keys.push(("Enter", "calibrate"));
            }
        }
        Screen::Profiles => keys.extend([
            ("↑↓", "choose"),
            ("PgUp PgDn", "scroll"),
            ("c", "compare"),
            ("t", "team"),
            ("s", "save a copy"),
            ("r", "rescan"),
        ]),
        Screen::Layout => {
            keys.extend([("↑↓", "choose"), ("Enter", "tick")]);
            if idle {
                keys.push(("v", "verify"));
            }
        }
        Screen::Odometry => {
            if idle {
                keys.extend([("o", "sample"), ("O", "quick sample")]);
            }
            keys.extend([
                ("↑↓", "profile"),
                ("←→", "mode"),
                ("w", "walk"),
                ("r", "rescan"),
            ]);
        }
        Screen::Localize => {
            if idle {
                keys.extend([("r", "run"), ("R", "5 seeds"), ("l", "open log")]);
            }
            keys.extend([("←→", "condition"), ("↑↓", "trajectory"), ("s", "seed")]);
        }
        Screen::Calibrate | Screen::Response => {
            if idle && app.report_source().is_some() {
                keys.push(("x", "report"));
            }
        }
    }
    keys.extend([("+/-", "pace"), ("Tab", "screens")]);
    keys
}

/// The footer: the last error or notice, the link's trouble, or the keys of the screen (as
/// many as fit, `? keys` and `q quit` always).
pub(super) fn render_footer(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let line = if let Some(e) = &app.error {
        Line::styled(format!("error: {e}"), t.fg(Color::Red))
    } else if let Some(m) = &app.notice {
        Line::styled(m.clone(), t.fg(Color::Green))
    } else if let Some(m) = app.link_news.as_ref().filter(|_| app.running()) {
        Line::styled(format!("robot link: {m}"), t.fg(Color::Yellow))
    } else {
        let tail = "? keys  q quit";
        let room = usize::from(area.width).saturating_sub(tail.chars().count());
        let mut text = String::new();
        for (k, what) in screen_keys(app) {
            let item = format!("{k} {what}  ");
            if text.chars().count() + item.chars().count() > room {
                break;
            }
            text.push_str(&item);
        }
        text.push_str(tail);
        Line::styled(text, t.fg(Color::DarkGray))
    };
    f.render_widget(Paragraph::new(line), area);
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
        Line::from("  x          write the session's HTML report to reports/"),
        Line::from("             (the replay, or the last run)"),
        Line::from("While a run is going"),
        Line::from("  e          E-STOP: the motors hold, the run stops"),
        Line::from("  space      pause / resume"),
        Line::from("  a          abort (asks first)"),
        Line::from("After an e-stop (it stays latched)"),
        Line::from("  u          release it (asks first); then go on with the"),
        Line::from("             stopped calibration, or leave it stopped"),
    ];
    if !app.team.is_empty() {
        lines.push(Line::from("A team of robots"));
        lines.push(Line::from(
            "  < >        the previous / next robot on screen",
        ));
        lines.push(Line::from(
            "  e, E       E-STOP the robot on screen, every robot",
        ));
    }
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
    if app.screen == Screen::Profiles {
        lines.push(Line::from("Profiles"));
        lines.push(Line::from("  ↑ ↓        choose a profile"));
        lines.push(Line::from(
            "  c          mark / unmark it for comparison with the chosen one",
        ));
        lines.push(Line::from(
            "  t          the team: every robot's profile of its surface",
        ));
        lines.push(Line::from("  s          save a dated copy beside it"));
        lines.push(Line::from("  r          read the profiles again"));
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

/// The lines `text` takes wrapped at word boundaries to `width` cells (as `Wrap` does).
/// A block title that fits a box `width` columns wide (its corners and one edge cell left
/// over): `long` where it fits, else `short`.
pub(super) fn fit_title(long: String, short: String, width: u16) -> String {
    if long.chars().count() + 3 <= usize::from(width) {
        long
    } else {
        short
    }
}

fn wrapped_rows(text: &str, width: u16) -> u16 {
    let width = usize::from(width.max(1));
    let (mut rows, mut at) = (1u16, 0usize);
    for word in text.split_whitespace() {
        let n = word.chars().count();
        if at > 0 && at + 1 + n > width {
            rows += 1;
            at = 0;
        }
        at += if at > 0 { 1 } else { 0 } + n;
        while at > width {
            rows += 1;
            at -= width;
        }
    }
    rows
}

pub(super) fn render_confirm(f: &mut Frame, c: &Confirm, t: &Theme, area: Rect) {
    let q = match c {
        Confirm::Quit => "A run is going. Quit and stop it? (y / n)".to_string(),
        Confirm::Abort => "Abort the run? (y / n)".to_string(),
        Confirm::ReleaseEstop => {
            "Release the e-stop? The robot may move again. (y / n)".to_string()
        }
        Confirm::ContinueRun(log) => format!(
            "E-stop released. Go on with the stopped calibration ({}) from where it stopped? (y: go on / n: leave it)",
            log.display()
        ),
        Confirm::ReplaceProfile(p) => {
            format!("{p} exists. Replace it (the old one is kept as .bak)? (y / n)")
        }
    };
    // As wide as the question, up to the screen less a margin; as many lines as it wraps to.
    let len = q.chars().count() as u16;
    let w = (len + 4).max(30).min(area.width.saturating_sub(4).max(10));
    let inner = w.saturating_sub(2).max(1);
    let rows = wrapped_rows(&q, inner);
    let r = centered(area, w, rows + 2);
    f.render_widget(Clear, r);
    f.render_widget(
        Paragraph::new(q)
            .wrap(Wrap { trim: true })
            .block(Block::bordered().border_style(t.fg(Color::Yellow))),
        r,
    );
}
