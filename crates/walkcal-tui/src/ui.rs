//! Drawing: pure functions from the app state to a frame, one per screen.

use super::app::{App, BUDGETS_MIN, Confirm, PACES, Screen};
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

/// Colours, or none with NO_COLOR.
struct Theme {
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
        Screen::Home => render_home(f, app, &t, body),
        Screen::Calibrate => render_calibrate(f, app, &t, body),
        Screen::Response => render_response(f, app, &t, body),
        Screen::Profiles => render_profiles(f, app, &t, body),
        Screen::Layout => render_layout(f, app, &t, body),
        Screen::Odometry => render_odometry(f, app, &t, body),
        Screen::Localize => render_localize(f, app, &t, body),
    }
    render_footer(f, app, &t, foot);
    if app.help {
        render_help(f, app, f.area());
    }
    if let Some(c) = &app.confirm {
        render_confirm(f, c, &t, f.area());
    }
}

fn render_tabs(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
                super::app::REPLAY_SPEEDS[r.speed]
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
    let pace = match PACES[app.setup.pace] {
        0 => "max".to_string(),
        x => format!("x{x}"),
    };
    let surface = app
        .header
        .as_ref()
        .map_or(Surface::PRESETS[app.setup.surface], |h| &h.surface.name);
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

fn render_footer(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
fn optimizer_title(app: &App) -> &'static str {
    match app.optimizer() {
        OptimizerKind::Anneal => "Annealing",
        OptimizerKind::Random => "Random search",
        OptimizerKind::Cmaes => "CMA-ES",
        OptimizerKind::Bayes => "Bayesian optimisation",
    }
}

fn render_home(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let [form, side] =
        Layout::horizontal([Constraint::Percentage(45), Constraint::Percentage(55)]).areas(area);
    let s = &app.setup;
    let pace = match PACES[s.pace] {
        0 => "as fast as the machine can".to_string(),
        x => format!("x{x} robot time"),
    };
    let rows = [
        ("Surface", Surface::PRESETS[s.surface].to_string()),
        ("Walk mode", s.mode.name().to_string()),
        ("Parameter sets", s.sets.to_string()),
        (
            "Protocol",
            if s.quick {
                "quick (short, about 15-20 robot min)".into()
            } else {
                "paper (about 45 robot minutes)".into()
            },
        ),
        ("Seed", s.seed.to_string()),
        (
            "Robot budget",
            match BUDGETS_MIN[s.budget] {
                0 => "none (the protocol decides)".to_string(),
                m => format!("{m} min of robot time"),
            },
        ),
        ("Pace", pace),
        (
            "Optimiser",
            match s.optimizer {
                OptimizerKind::Anneal => "anneal (the paper's annealing)".to_string(),
                k if k == OptimizerKind::RECOMMENDED => format!("{k} (fastest in the benchmark)"),
                k => k.to_string(),
            },
        ),
    ];
    let mut lines = vec![
        Line::from("Robot: simulated quadruped (rapier3d), camera on the head"),
        Line::from(""),
    ];
    for (i, (k, v)) in rows.iter().enumerate() {
        let selected = i == app.row;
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
    let next = if app.checking {
        "The layout is being checked: see 5 Lay marks.".to_string()
    } else if app.running() {
        "A calibration is running: see 2 Calibrate.".to_string()
    } else if app
        .check_report
        .as_ref()
        .is_some_and(|r| r.ok && r.mode == s.mode)
    {
        format!(
            "Layout checked. Next: press Enter to calibrate {} walking; the profile goes to {}.",
            s.mode.name(),
            app.profile_path()
        )
    } else {
        format!(
            "Next: lay the marks and check them (5 Lay marks), then press Enter to calibrate {} walking; the profile goes to {}.",
            s.mode.name(),
            app.profile_path()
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
    info.push(Line::styled("Profiles", t.bold()));
    info.extend(list_files(&app.files.profiles, 5));
    info.push(Line::from(""));
    info.push(Line::styled("Last sessions", t.bold()));
    info.extend(list_files(&app.files.logs, 5));
    f.render_widget(
        Paragraph::new(info)
            .block(Block::bordered().title(" The venue "))
            .wrap(Wrap { trim: false }),
        side,
    );
}

/// How a mark looks on the layout drawing: not checked, good, unseen, off its place.
fn mark_color(app: &App, i: usize) -> Color {
    let Some(r) = &app.check_report else {
        return Color::White;
    };
    match r.marks.get(i) {
        Some(m) if m.passes > 0 && m.seen < m.passes => Color::Red,
        Some(m) if m.offset_m.is_some() => Color::Yellow,
        Some(m) if m.passes > 0 => Color::Green,
        _ => Color::DarkGray,
    }
}

fn render_layout(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    use ratatui::widgets::canvas::{Canvas, Line as CLine, Rectangle};
    use walkcal_core::venue::layout::Layout as Floor;
    let [drawing, side] =
        Layout::horizontal([Constraint::Percentage(58), Constraint::Percentage(42)]).areas(area);
    let mode = app.setup.mode;
    let floor = Floor::default_for(mode);
    let color = |i: usize| {
        if t.on {
            mark_color(app, i)
        } else {
            Color::Reset
        }
    };
    let block = Block::bordered().title(format!(
        " {} layout to scale (white: not checked, green: seen, red: not seen, yellow: off its place) ",
        mode.name()
    ));
    match &floor {
        Floor::Straight(l) => {
            let len = l.length_m();
            let clear = 0.5;
            let (x0, x1) = (-clear - 0.1, len + clear + 0.1);
            // Keep metres square on screen: a cell is about twice as tall as wide.
            let w = f64::from(drawing.width.saturating_sub(2).max(1));
            let h = f64::from(drawing.height.saturating_sub(2).max(1));
            let half_y = 0.5 * (x1 - x0) * (2.0 * h / w);
            let marks: Vec<(f64, Color)> = l
                .nominal_marks()
                .iter()
                .enumerate()
                .map(|(i, x)| (*x, color(i)))
                .collect();
            let (ml, mw) = (l.mark_length_m, l.mark_width_m);
            let canvas = Canvas::default()
                .block(block)
                .marker(Marker::Braille)
                .x_bounds([x0, x1])
                .y_bounds([-half_y, half_y])
                .paint(move |c| {
                    c.draw(&Rectangle {
                        x: -clear,
                        y: -0.4,
                        width: len + 2.0 * clear,
                        height: 0.8,
                        color: Color::DarkGray,
                    });
                    c.draw(&CLine::new(0.0, 0.0, len, 0.0, Color::White));
                    for (x, col) in &marks {
                        for k in 0..3 {
                            let dx = (k as f64 - 1.0) * mw / 3.0;
                            c.draw(&CLine::new(x + dx, -ml / 2.0, x + dx, ml / 2.0, *col));
                        }
                    }
                    c.print(0.0, -0.5, "start");
                    c.print(len - 0.3, -0.5, format!("{len:.1} m"));
                    c.print(-clear, 0.45, "clear space for the turnaround");
                });
            f.render_widget(canvas, drawing);
        }
        Floor::Star(s) => {
            let r = s.outer_radius_m + 0.2;
            let w = f64::from(drawing.width.saturating_sub(2).max(1));
            let h = f64::from(drawing.height.saturating_sub(2).max(1));
            let half_x = r * w / (2.0 * h);
            let lines: Vec<(f64, Color)> = (0..s.n_lines)
                .map(|k| (k as f64 * s.spacing_rad(), color(k)))
                .collect();
            let (ri, ro) = (s.inner_radius_m, s.outer_radius_m);
            let canvas = Canvas::default()
                .block(block)
                .marker(Marker::Braille)
                .x_bounds([-half_x, half_x])
                .y_bounds([-r, r])
                .paint(move |c| {
                    for (a, col) in &lines {
                        let (sn, cs) = a.sin_cos();
                        c.draw(&CLine::new(ri * cs, ri * sn, ro * cs, ro * sn, *col));
                    }
                    c.print(-0.1, 0.0, "robot");
                });
            f.render_widget(canvas, drawing);
        }
    }
    let [materials, checklist, check] = Layout::vertical([
        Constraint::Length(8),
        Constraint::Length(super::app::CHECKLIST.len() as u16 + 2),
        Constraint::Min(6),
    ])
    .areas(side);
    let mats: Vec<Line> = match &floor {
        Floor::Straight(l) => {
            let tape = l.length_m() + l.mark_count as f64 * l.mark_length_m;
            vec![
                Line::from(format!(
                    "white tape {:.0} mm wide: {:.1} m ({:.1} m line + {} marks x {:.0} cm)",
                    1000.0 * l.line_width_m,
                    tape,
                    l.length_m(),
                    l.mark_count,
                    100.0 * l.mark_length_m
                )),
                Line::from("a tape measure, a pen to mark the 20 cm points first"),
                Line::from(format!(
                    "clear floor {:.1} m x 1.0 m, contrasting with the tape",
                    l.length_m() + 1.0
                )),
            ]
        }
        Floor::Star(s) => vec![
            Line::from(format!(
                "white tape: {} lines x {:.2} m = {:.1} m",
                s.n_lines,
                s.outer_radius_m - s.inner_radius_m,
                s.n_lines as f64 * (s.outer_radius_m - s.inner_radius_m)
            )),
            Line::from(format!(
                "a protractor or a printed template: lines {:.0} degrees apart",
                s.spacing_rad().to_degrees()
            )),
            Line::from(format!(
                "clear floor {:.1} m across",
                2.0 * s.outer_radius_m + 0.4
            )),
        ],
    };
    let mut m = mats;
    m.extend(layout_lines(mode));
    f.render_widget(
        Paragraph::new(m)
            .block(Block::bordered().title(" Materials "))
            .wrap(Wrap { trim: false }),
        materials,
    );
    let items: Vec<Line> = super::app::CHECKLIST
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let style = if i == app.check_row {
                t.bold().patch(t.fg(Color::Yellow))
            } else {
                Style::default()
            };
            Line::styled(
                format!(
                    "{} [{}] {c}",
                    if i == app.check_row { ">" } else { " " },
                    if app.checklist[i] { "x" } else { " " }
                ),
                style,
            )
        })
        .collect();
    f.render_widget(
        Paragraph::new(items).block(Block::bordered().title(" Checklist (Enter ticks) ")),
        checklist,
    );
    let mut v: Vec<Line> = Vec::new();
    if app.checking {
        v.push(Line::styled(
            format!(
                "Verification run: the robot walks the line slowly, twice. Marks seen: {}",
                app.check_marks
            ),
            t.fg(Color::Cyan),
        ));
    } else if let Some(r) = &app.check_report {
        if r.ok {
            v.push(Line::styled(
                format!(
                    "LAYOUT GOOD: every mark seen on each of {} passes, all in place ({:.0} robot s).",
                    r.passes, r.robot_seconds
                ),
                t.bold().patch(t.fg(Color::Green)),
            ));
            v.push(Line::from("Next: 1 Home, Enter to calibrate."));
        } else {
            v.push(Line::styled(
                format!(
                    "LAYOUT NOT GOOD ({} passes): fix it and check again (v).",
                    r.passes
                ),
                t.bold().patch(t.fg(Color::Red)),
            ));
            for p in &r.problems {
                v.push(Line::from(format!("- {p}")));
            }
        }
    } else {
        let ticked = app.checklist.iter().filter(|c| **c).count();
        v.push(Line::from(format!(
            "Checklist: {ticked} of {} ticked.",
            super::app::CHECKLIST.len()
        )));
        v.push(Line::styled(
            "Next: press v for the verification run (the robot walks the line twice, slowly, and names any mark it misses).",
            t.bold(),
        ));
    }
    f.render_widget(
        Paragraph::new(v)
            .block(Block::bordered().title(" Verification "))
            .wrap(Wrap { trim: false }),
        check,
    );
}

fn layout_lines(mode: WalkMode) -> Vec<Line<'static>> {
    let text: &[&str] = match mode {
        WalkMode::Rotational => &[
            "A star of 8 white lines from one centre, 45 degrees apart, each 0.25-1 m long.",
            "The robot turns on the centre and times the lines as they pass.",
        ],
        _ => &[
            "A straight white line, 3.8 m: 0.4 m lead, 16 marks every 20 cm, 0.4 m lead.",
            "Keep 0.5 m clear beyond each end for the turnaround.",
            "Tape: 2 cm white on a contrasting floor; marks 10 cm across the line.",
        ],
    };
    text.iter().map(|s| Line::from(*s)).collect()
}

fn list_files(names: &[String], n: usize) -> Vec<Line<'static>> {
    if names.is_empty() {
        return vec![Line::from("  (none yet)")];
    }
    names
        .iter()
        .take(n)
        .map(|s| Line::from(format!("  {s}")))
        .collect()
}

fn render_calibrate(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let [status, charts, bottom] = Layout::vertical([
        Constraint::Length(4),
        Constraint::Percentage(55),
        Constraint::Min(8),
    ])
    .areas(area);
    render_status(f, app, t, status);
    let [speed, trace] =
        Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(charts);
    render_speed_chart(f, app, t, speed);
    render_trace(f, app, t, trace);
    let [params, notes] =
        Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(bottom);
    render_params(f, app, t, params);
    let s = &app.session;
    let lines: Vec<Line> = s
        .notes
        .iter()
        .rev()
        .take(notes.height.saturating_sub(2) as usize)
        .map(|n| Line::from(n.clone()))
        .collect();
    f.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(" Notes (newest first) "))
            .wrap(Wrap { trim: true }),
        notes,
    );
}

fn render_status(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let s = &app.session;
    let unit = app.unit();
    let stage = s.stage().map_or("not started".to_string(), |st| {
        format!("{:?} {}", st.stage, st.detail)
    });
    let best = s
        .best_speed
        .or_else(|| {
            s.stages
                .iter()
                .rev()
                .find(|x| matches!(x.stage, StageKind::Sweep | StageKind::Maximise))
                .and_then(|x| x.best_energy.map(|e| -e))
        })
        .map_or("-".into(), |v| format!("{v:.3} {unit}"));
    let temp = s.scale.map_or("-".into(), |v| format!("{v:.4}"));
    let left = app.robot_time_left_s();
    let used = s.robot_seconds;
    let line1 = Line::from(vec![
        Span::styled("Stage ", t.bold()),
        Span::raw(format!("{stage}   ")),
        Span::styled(
            match app.optimizer() {
                OptimizerKind::Anneal => "T ",
                OptimizerKind::Cmaes => "step ",
                _ => "left ",
            },
            t.bold(),
        ),
        Span::raw(format!("{temp}   ")),
        Span::styled("best ", t.bold()),
        Span::raw(format!("{best}   ")),
        Span::styled("measurements ", t.bold()),
        Span::raw(format!("{}", s.evaluations)),
    ]);
    let [l1, gauge, _] = Layout::vertical([
        Constraint::Length(2),
        Constraint::Length(1),
        Constraint::Min(0),
    ])
    .areas(area);
    f.render_widget(Paragraph::new(line1), l1);
    let (ratio, label) = match left {
        Some(l) => (
            used / (used + l).max(1e-9),
            format!(
                "robot time {:.1} min used, about {:.1} min left",
                used / 60.0,
                l / 60.0
            ),
        ),
        None => (0.0, format!("robot time {:.1} min used", used / 60.0)),
    };
    let done = app.result.is_some() && !app.running();
    f.render_widget(
        Gauge::default()
            .ratio(if done { 1.0 } else { ratio.clamp(0.0, 1.0) })
            .label(if done {
                format!("finished: {:.1} robot min", used / 60.0)
            } else {
                label
            })
            .gauge_style(t.fg(Color::Cyan)),
        gauge,
    );
}

/// A requested-vs-obtained chart over [0, hi] both ways: the ideal diagonal, the obtained
/// curve, and `extra` series (set boundaries, spread bars) drawn after them.
fn response_chart<'a>(
    t: &Theme,
    title: String,
    (x_title, y_title): (String, &'a str),
    hi: f64,
    diagonal: &'a [(f64, f64)],
    (name, curve): (&'a str, &'a [(f64, f64)]),
    extra: Vec<Dataset<'a>>,
) -> Chart<'a> {
    let mut sets = vec![
        Dataset::default()
            .name("ideal")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(t.fg(Color::DarkGray))
            .data(diagonal),
        Dataset::default()
            .name(name)
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(t.fg(Color::Yellow))
            .data(curve),
    ];
    sets.extend(extra);
    Chart::new(sets)
        .block(Block::bordered().title(title))
        .x_axis(
            Axis::default()
                .title(x_title)
                .bounds([0.0, hi])
                .labels(axis_labels(0.0, hi, 2)),
        )
        .y_axis(
            Axis::default()
                .title(y_title)
                .bounds([0.0, hi])
                .labels(axis_labels(0.0, hi, 2)),
        )
}

fn axis_labels(lo: f64, hi: f64, digits: usize) -> Vec<Line<'static>> {
    vec![
        Line::from(format!("{lo:.digits$}")),
        Line::from(format!("{:.digits$}", 0.5 * (lo + hi))),
        Line::from(format!("{hi:.digits$}")),
    ]
}

fn render_speed_chart(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let s = &app.session;
    // The last two minutes of robot time.
    let t_hi = s.robot_s.max(1.0);
    let t_lo = (t_hi - 120.0).max(0.0);
    let used: Vec<(f64, f64)> = s
        .intervals
        .iter()
        .filter(|i| !i.rejected && i.t1_s >= t_lo)
        .map(|i| (i.t1_s, i.speed))
        .collect();
    let rejected: Vec<(f64, f64)> = s
        .intervals
        .iter()
        .filter(|i| i.rejected && i.t1_s >= t_lo)
        .map(|i| (i.t1_s, i.speed))
        .collect();
    let measured: Vec<(f64, f64)> = s
        .measurements
        .iter()
        .filter(|m| m.robot_s >= t_lo)
        .map(|m| (m.robot_s, m.value))
        .collect();
    let requested: Vec<(f64, f64)> = s
        .requested
        .map(|r| vec![(t_lo, r), (t_hi, r)])
        .unwrap_or_default();
    let y_hi = used
        .iter()
        .chain(&measured)
        .map(|p| p.1)
        .fold(app.top_speed() * 1.2, f64::max)
        .min(app.top_speed() * 2.0);
    let clip = |v: &[(f64, f64)]| -> Vec<(f64, f64)> {
        v.iter().map(|&(x, y)| (x, y.clamp(0.0, y_hi))).collect()
    };
    let (rejected, used, measured) = (clip(&rejected), clip(&used), clip(&measured));
    let sets = vec![
        Dataset::default()
            .name("requested")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(t.fg(Color::DarkGray))
            .data(&requested),
        Dataset::default()
            .name("rejected interval")
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(t.fg(Color::Red))
            .data(&rejected),
        Dataset::default()
            .name("instant speed")
            .marker(Marker::Braille)
            .graph_type(GraphType::Scatter)
            .style(t.fg(Color::Cyan))
            .data(&used),
        Dataset::default()
            .name("measurement (mean of 3)")
            .marker(Marker::Block)
            .graph_type(GraphType::Scatter)
            .style(t.fg(Color::Yellow))
            .data(&measured),
    ];
    let unit = app.unit();
    f.render_widget(
        Chart::new(sets)
            .block(Block::bordered().title(format!(" Speed per mark interval, {unit} ")))
            .x_axis(
                Axis::default()
                    .title("robot s")
                    .bounds([t_lo, t_hi])
                    .labels(axis_labels(t_lo, t_hi, 0)),
            )
            .y_axis(
                Axis::default()
                    .bounds([0.0, y_hi])
                    .labels(axis_labels(0.0, y_hi, 2)),
            ),
        area,
    );
}

fn render_trace(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let s = &app.session;
    // The annealing stage under way, or the last one.
    let shown = s.trace.last().map(|p| p.stage_index);
    let trace: Vec<_> = s
        .trace
        .iter()
        .filter(|p| Some(p.stage_index) == shown)
        .collect();
    let speed_like = trace.first().is_none_or(|p| p.stage == StageKind::Maximise);
    let y = |e: f64| if speed_like { -e } else { e };
    let acc: Vec<(f64, f64)> = trace
        .iter()
        .enumerate()
        .filter(|(_, p)| p.accepted)
        .map(|(i, p)| (i as f64, y(p.candidate_energy)))
        .collect();
    let rej: Vec<(f64, f64)> = trace
        .iter()
        .enumerate()
        .filter(|(_, p)| !p.accepted)
        .map(|(i, p)| (i as f64, y(p.candidate_energy)))
        .collect();
    let mut best = Vec::new();
    let mut b = f64::INFINITY;
    for (i, p) in trace.iter().enumerate() {
        b = b.min(p.candidate_energy);
        best.push((i as f64, y(b)));
    }
    let n = trace.len().max(2) as f64;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(_, v) in acc.iter().chain(&rej) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if speed_like {
        lo = lo.max(0.0);
    }
    if hi - lo < 1e-6 {
        hi = lo + 1e-3;
    }
    let title = if speed_like {
        format!(
            " {}: speed per proposal, {} ",
            optimizer_title(app),
            app.unit()
        )
    } else {
        format!(" {}: f_min per proposal ", optimizer_title(app))
    };
    let sets = vec![
        Dataset::default()
            .name("best")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(t.fg(Color::Green))
            .data(&best),
        Dataset::default()
            .name("accepted")
            .marker(Marker::Braille)
            .graph_type(GraphType::Scatter)
            .style(t.fg(Color::Cyan))
            .data(&acc),
        Dataset::default()
            .name("rejected")
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(t.fg(Color::Red))
            .data(&rej),
    ];
    f.render_widget(
        Chart::new(sets)
            .block(Block::bordered().title(title))
            .x_axis(
                Axis::default()
                    .title("proposal")
                    .bounds([0.0, n - 1.0])
                    .labels(axis_labels(0.0, n - 1.0, 0)),
            )
            .y_axis(Axis::default().bounds([lo, hi]).labels(axis_labels(
                lo,
                hi,
                if speed_like { 3 } else { 5 },
            ))),
        area,
    );
}

fn render_params(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let block = Block::bordered().title(" Walk parameters on the robot (bar: place in range) ");
    let inner = block.inner(area);
    f.render_widget(block, area);
    let Some(p) = app.session.current_params else {
        f.render_widget(Paragraph::new("no parameters sent yet"), inner);
        return;
    };
    let rows = Layout::vertical(vec![Constraint::Length(1); PARAM_SPECS.len()]).split(inner);
    for (i, spec) in PARAM_SPECS.iter().enumerate() {
        if i >= rows.len() {
            break;
        }
        let v = p.get(i);
        let best = app.session.best_params.map(|b| b.get(i));
        let ratio = ((v - spec.min_mm) / spec.range_mm()).clamp(0.0, 1.0);
        let label = match best {
            Some(b) => format!("{:<4}{v:>7.1} mm (best {b:>6.1})", spec.name),
            None => format!("{:<4}{v:>7.1} mm", spec.name),
        };
        let [name, bar] =
            Layout::horizontal([Constraint::Length(34), Constraint::Min(0)]).areas(rows[i]);
        f.render_widget(Paragraph::new(label), name);
        f.render_widget(
            Gauge::default()
                .ratio(ratio)
                .label(format!("{:.0}..{:.0}", spec.min_mm, spec.max_mm))
                .use_unicode(true)
                .gauge_style(t.fg(Color::Cyan)),
            bar,
        );
    }
}

fn render_response(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let s = &app.session;
    let table = s.response();
    let unit = app.unit();
    let top = app.top_speed();
    let hi = table
        .iter()
        .flat_map(|&(r, o)| [r, o])
        .fold(top * 0.5, f64::max)
        * 1.1;
    let diagonal = vec![(0.0, 0.0), (hi, hi)];
    let mut boundaries: Vec<Vec<(f64, f64)>> = Vec::new();
    for &(_, v_l, _) in &s.speed_intervals {
        boundaries.push(vec![(v_l, 0.0), (v_l, hi)]);
    }
    let boundary_sets: Vec<Dataset> = boundaries
        .iter()
        .map(|d| {
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Line)
                .style(t.fg(Color::Magenta))
                .data(d)
        })
        .collect();
    let [chart, side] =
        Layout::horizontal([Constraint::Percentage(65), Constraint::Percentage(35)]).areas(area);
    f.render_widget(
        response_chart(
            t,
            format!(" Requested vs obtained, {unit} (lines: set boundaries) "),
            ("requested".into(), "obtained"),
            hi,
            &diagonal,
            ("obtained", &table),
            boundary_sets,
        ),
        chart,
    );
    let mut lines = vec![Line::styled("requested  obtained", t.bold())];
    for (r, o) in &table {
        lines.push(Line::from(format!("{r:>9.3}  {o:>8.3}")));
    }
    if let Some(res) = &app.result {
        lines.push(Line::from(""));
        lines.push(Line::from(format!(
            "best speed {:.3} {unit} ({:+.0} % over the default set)",
            res.best_speed,
            100.0 * res.improvement
        )));
        lines.push(Line::from(format!(
            "rms error {:.3}, max jump {:.3} {unit}",
            res.response.rms_error, res.response.max_jump
        )));
        for (k, set) in res.sets.iter().enumerate() {
            lines.push(Line::from(format!(
                "set {k}: {:.3}..{:.3} {unit}",
                set.v_lo, set.v_hi
            )));
        }
        if let Some(p) = &s.profile {
            lines.push(Line::from(format!("profile saved: {p}")));
        }
    } else if table.is_empty() {
        lines.push(Line::from("measured after calibration"));
    }
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" Table ")),
        side,
    );
}

/// Points of the 2-sigma ellipse of a position covariance (xx, xy, yy) around (x, y).
fn ellipse(x: f64, y: f64, c: [f64; 3]) -> Vec<(f64, f64)> {
    let (a, b, d) = (c[0], c[1], c[2]);
    // Eigen-decomposition of [[a, b], [b, d]].
    let tr = 0.5 * (a + d);
    let det = (0.25 * (a - d).powi(2) + b * b).sqrt();
    let (l1, l2) = ((tr + det).max(0.0), (tr - det).max(0.0));
    let th = 0.5 * (2.0 * b).atan2(a - d);
    let (s1, s2) = (2.0 * l1.sqrt(), 2.0 * l2.sqrt());
    (0..=24)
        .map(|i| {
            let u = std::f64::consts::TAU * i as f64 / 24.0;
            let (ex, ey) = (s1 * u.cos(), s2 * u.sin());
            (
                x + ex * th.cos() - ey * th.sin(),
                y + ex * th.sin() + ey * th.cos(),
            )
        })
        .collect()
}

fn render_localize(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    use ratatui::widgets::canvas::{Canvas, Line as CLine, Points, Rectangle};
    use walkcal_core::localize::{Trajectory, stats};
    const NAMES: [&str; 3] = ["original", "calibrated_odometry", "calibrated"];
    let [drawing, side] =
        Layout::horizontal([Constraint::Percentage(60), Constraint::Percentage(40)]).areas(area);
    if let Some((done, all)) = app.localizing {
        f.render_widget(
            Paragraph::new(vec![
                Line::from(format!("Localising: {done} of {all} runs done.")),
                Line::from(""),
                Line::from("The log opens here when the last run ends."),
            ])
            .block(Block::bordered().title(" Localise "))
            .wrap(Wrap { trim: false }),
            area,
        );
        return;
    }
    let Some(view) = &app.localize else {
        f.render_widget(
            Paragraph::new(vec![
                Line::from("No localisation session open."),
                Line::from(""),
                Line::from(
                    "Press r to run the experiment on the selected profile (R: 5 seeds), or l to open the newest localisation log in logs/ (from `walkcal localize --profile P --log logs/NAME.jsonl`): its runs are recomputed from the logged odometry and landmark observations.",
                ),
            ])
            .block(Block::bordered().title(" Localise "))
            .wrap(Wrap { trim: false }),
            area,
        );
        return;
    };
    let cond = NAMES[app.loc_condition % 3];
    let traj = Trajectory::ALL[app.loc_trajectory % 3].name();
    let picked: Vec<&walkcal_core::localize::RecomputedRun> = view
        .runs
        .iter()
        .filter(|r| r.condition == cond && r.trajectory == traj)
        .collect();
    let run = (!picked.is_empty()).then(|| picked[app.loc_seed % picked.len()]);
    let field = view.field.clone();
    let (hx, hy) = (0.5 * field.length_m + 0.3, 0.5 * field.width_m + 0.3);
    let w = f64::from(drawing.width.saturating_sub(2).max(1));
    let h = f64::from(drawing.height.saturating_sub(2).max(1));
    // Metres square on screen (a cell is about twice as tall as wide).
    let (bx, by) = if hx / hy > w / (2.0 * h) {
        (hx, hx * 2.0 * h / w)
    } else {
        (hy * w / (2.0 * h), hy)
    };
    let truth: Vec<(f64, f64)> = run
        .map(|r| r.track.iter().map(|p| (p.truth[0], p.truth[1])).collect())
        .unwrap_or_default();
    let est: Vec<(f64, f64)> = run
        .map(|r| {
            r.track
                .iter()
                .map(|p| (p.estimate[0], p.estimate[1]))
                .collect()
        })
        .unwrap_or_default();
    let ellipses: Vec<Vec<(f64, f64)>> = run
        .map(|r| {
            let n = r.track.len();
            (1..=6)
                .filter_map(|k| r.track.get(k * n / 6 - usize::from(k * n / 6 > 0)))
                .map(|p| ellipse(p.estimate[0], p.estimate[1], p.cov_xy))
                .collect()
        })
        .unwrap_or_default();
    let (c_truth, c_est, c_ell) = if t.on {
        (Color::Green, Color::Yellow, Color::Cyan)
    } else {
        (Color::Reset, Color::Reset, Color::Reset)
    };
    let canvas = Canvas::default()
        .block(Block::bordered().title(format!(
            " Field {:.0} x {:.0} m: {cond}, {traj}{} (true path, EKF estimate, 2-sigma ellipses) ",
            field.length_m,
            field.width_m,
            run.map_or(String::new(), |r| format!(", seed {}", r.seed))
        )))
        .marker(Marker::Braille)
        .x_bounds([-bx, bx])
        .y_bounds([-by, by])
        .paint(move |c| {
            c.draw(&Rectangle {
                x: -0.5 * field.length_m,
                y: -0.5 * field.width_m,
                width: field.length_m,
                height: field.width_m,
                color: Color::DarkGray,
            });
            c.draw(&CLine::new(
                0.0,
                -0.5 * field.width_m,
                0.0,
                0.5 * field.width_m,
                Color::DarkGray,
            ));
            c.draw(&Points {
                coords: &truth,
                color: c_truth,
            });
            c.draw(&Points {
                coords: &est,
                color: c_est,
            });
            for e in &ellipses {
                for w in e.windows(2) {
                    c.draw(&CLine::new(w[0].0, w[0].1, w[1].0, w[1].1, c_ell));
                }
            }
            // Labels start at the landmark, or end at it on the right half.
            let cw = 2.0 * bx / w;
            for l in &field.landmarks {
                let x = if l.x_m > 0.0 {
                    l.x_m - cw * l.name.len() as f64
                } else {
                    l.x_m
                };
                c.print(x, l.y_m, l.name.clone());
            }
        });
    f.render_widget(canvas, drawing);
    let mut lines = vec![
        Line::styled(
            format!("{} ({} runs)", view.path, view.runs.len()),
            t.bold(),
        ),
        Line::from(""),
        Line::styled(
            "mm / deg            mean   sd   med   max  head  NEES",
            t.bold(),
        ),
    ];
    let of = |c: &str, tr: Option<&str>| -> Vec<walkcal_core::localize::RunErrors> {
        view.runs
            .iter()
            .filter(|r| r.condition == c && tr.is_none_or(|tr| r.trajectory == tr))
            .map(|r| r.errors.clone())
            .collect()
    };
    let row = |name: &str, s: &walkcal_core::localize::ErrorStats| {
        format!(
            "{name:<19}{:>5.0}{:>5.0}{:>6.0}{:>6.0}{:>6.1}{:>5.0}%",
            s.mean_mm,
            s.stdev_mm,
            s.median_mm,
            s.max_mm,
            s.heading_mean_deg,
            100.0 * s.nees_in_band
        )
    };
    for c in NAMES {
        let runs = of(c, None);
        if !runs.is_empty() {
            let style = if c == cond {
                t.fg(Color::Yellow)
            } else {
                Style::default()
            };
            lines.push(Line::styled(row(c, &stats(&runs)), style));
        }
    }
    lines.push(Line::from(""));
    lines.push(Line::styled(format!("{traj} only"), t.bold()));
    for c in NAMES {
        let runs = of(c, Some(traj));
        if !runs.is_empty() {
            lines.push(Line::from(row(c, &stats(&runs))));
        }
    }
    let (a, c) = (stats(&of(NAMES[0], None)), stats(&of(NAMES[2], None)));
    if a.runs > 0 && c.runs > 0 {
        lines.push(Line::from(""));
        lines.push(Line::styled(
            format!(
                "calibrated vs original: mean error {:+.0} %",
                -100.0 * (1.0 - c.mean_mm / a.mean_mm.max(1e-9))
            ),
            t.bold(),
        ));
    }
    f.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(" Table 3 "))
            .wrap(Wrap { trim: false }),
        side,
    );
}

fn render_sampling(f: &mut Frame, app: &App, t: &Theme, area: Rect, rows: &[(f64, Vec<f64>)]) {
    let made: usize = rows.iter().map(|(_, v)| v.len()).sum();
    let [gauge, table] = Layout::vertical([Constraint::Length(3), Constraint::Min(0)]).areas(area);
    let ratio = (made as f64 / app.sampling_budget.max(1) as f64).clamp(0.0, 1.0);
    f.render_widget(
        Gauge::default()
            .block(Block::bordered().title(format!(
                " Sampling {} odometry: {made} measurements of at most {} (the adaptive plan stops once its model error reaches the fixed plan's) ",
                app.odometry_mode.name(),
                app.sampling_budget
            )))
            .gauge_style(t.fg(Color::Cyan))
            .ratio(ratio),
        gauge,
    );
    let mut lines = vec![Line::styled("requested    n    mean      sd", t.bold())];
    for (r, vs) in rows {
        let ok: Vec<f64> = vs.iter().copied().filter(|v| *v > 0.0).collect();
        let n = ok.len() as f64;
        let mean = ok.iter().sum::<f64>() / n.max(1.0);
        let sd = if ok.len() > 1 {
            (ok.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        lines.push(Line::from(format!(
            "{r:>9.3} {:>4} {mean:>7.3} {sd:>7.4}",
            vs.len()
        )));
    }
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" Rows so far ")),
        table,
    );
}

fn render_odometry(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    if let Some(rows) = &app.sampling {
        render_sampling(f, app, t, area, rows);
        return;
    }
    let mode = app.odometry_mode;
    let walk = if app.odometry_default_walk {
        "default walk"
    } else {
        "calibrated walk"
    };
    let name = app.files.profiles.get(app.profile_sel);
    let profile = app.files.loaded.get(app.profile_sel);
    let table = match profile {
        Some(Ok(p)) => p.modes.get(mode.name()).and_then(|m| {
            if app.odometry_default_walk {
                m.odometry_default_walk.as_ref()
            } else {
                m.odometry.as_ref()
            }
        }),
        _ => None,
    };
    let [chart_area, side] =
        Layout::horizontal([Constraint::Percentage(62), Constraint::Percentage(38)]).areas(area);
    let title = format!(
        " Odometry, {} ({walk}), {}: requested vs obtained ",
        mode.name(),
        name.map_or("no profile", |n| n.as_str())
    );
    let Some(table) = table else {
        let why = match (name, profile) {
            (None, _) => "No profiles in profiles/ yet: calibrate first.".to_string(),
            (Some(_), Some(Err(e))) => format!("This profile cannot be read: {e}"),
            _ => format!(
                "No odometry table of the {walk} for {} walking in this profile: run `walkcal odometry --profile {} --mode {}{}`.",
                mode.name(),
                name.map_or("P", |n| n.as_str()),
                mode.name(),
                if app.odometry_default_walk {
                    " --walk default"
                } else {
                    ""
                }
            ),
        };
        f.render_widget(
            Paragraph::new(vec![
                Line::from(why),
                Line::from(""),
                Line::from("↑ ↓ profile, ← → mode, w calibrated / default walk, o sample it (adaptive 20 x 10), O quick sample (6 x 3)"),
            ])
            .block(Block::bordered().title(title))
            .wrap(Wrap { trim: false }),
            area,
        );
        return;
    };
    let rows: Vec<&walkcal_core::odometry::OdometryRow> =
        table.rows.iter().filter(|r| r.n > 0).collect();
    let hi = rows
        .iter()
        .map(|r| r.requested.max(r.mean + r.stdev))
        .fold(0.05, f64::max)
        * 1.1;
    let diagonal = vec![(0.0, 0.0), (hi, hi)];
    let means: Vec<(f64, f64)> = rows.iter().map(|r| (r.requested, r.mean)).collect();
    // Error bars: a short vertical line per row, drawn as its own dataset.
    let bars: Vec<Vec<(f64, f64)>> = rows
        .iter()
        .map(|r| {
            // Spread is small next to the speed: show it 5 times larger, and say so.
            let k = 5.0;
            let n = 6;
            (0..=n)
                .map(|i| {
                    let y = r.mean - k * r.stdev + 2.0 * k * r.stdev * i as f64 / n as f64;
                    (r.requested, y)
                })
                .collect()
        })
        .collect();
    let bar_sets: Vec<Dataset> = bars
        .iter()
        .map(|b| {
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(t.fg(Color::Cyan))
                .data(b)
        })
        .collect();
    let unit = mode.unit();
    f.render_widget(
        response_chart(
            t,
            title,
            (format!("requested {unit}"), "obtained (bars: +-5 sd)"),
            hi,
            &diagonal,
            ("mean", &means),
            bar_sets,
        ),
        chart_area,
    );
    let mut lines = vec![
        Line::styled(
            format!(
                "{} rows, {} measurements, {:.1} robot min",
                table.rows.len(),
                table.rows.iter().map(|r| r.n).sum::<usize>(),
                table.robot_seconds / 60.0
            ),
            t.bold(),
        ),
        Line::from(format!(
            "model error {:.4} {unit} (RMS of sd / sqrt n)",
            table.model_error
        )),
        Line::from(""),
        Line::styled("requested   mean      sd     n  own turn rad/s", t.bold()),
    ];
    for r in &table.rows {
        lines.push(Line::from(format!(
            "{:>8.3} {:>7.3} {:>7.4} {:>4}  {:>+6.3} +- {:.3}",
            r.requested, r.mean, r.stdev, r.n, r.yaw_drift_radps, r.yaw_drift_stdev_radps
        )));
    }
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" Table ")),
        side,
    );
}

fn render_profiles(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let [list, detail] =
        Layout::horizontal([Constraint::Length(40), Constraint::Min(0)]).areas(area);
    let names = &app.files.profiles;
    let lines: Vec<Line> = if names.is_empty() {
        vec![Line::from("no profiles in profiles/ yet")]
    } else {
        names
            .iter()
            .enumerate()
            .map(|(i, n)| {
                let mark = match (i == app.profile_sel, Some(i) == app.compare_with) {
                    (true, true) => "> * ",
                    (true, false) => ">   ",
                    (false, true) => "  * ",
                    _ => "    ",
                };
                let style = if i == app.profile_sel {
                    t.bold().patch(t.fg(Color::Yellow))
                } else {
                    Style::default()
                };
                Line::styled(format!("{mark}{n}"), style)
            })
            .collect()
    };
    f.render_widget(
        Paragraph::new(lines).block(Block::bordered().title(" Profiles (* compared) ")),
        list,
    );
    let mut out: Vec<Line> = Vec::new();
    match (app.selected_profile(), app.compare_with) {
        (None, _) => out.push(Line::from("calibrate a mode to make a profile")),
        (Some(Err(e)), _) => out.push(Line::styled(e, t.fg(Color::Red))),
        (Some(Ok(p)), cmp) => {
            out.push(Line::styled(
                format!(
                    "surface {}   robot {}   created {}",
                    p.surface, p.robot_id, p.created
                ),
                t.bold(),
            ));
            for (mode, m) in &p.modes {
                out.push(Line::from(""));
                out.push(Line::styled(
                    format!(
                        "{mode}: v_max {:.3} {}, {} set(s){}{}",
                        m.v_max,
                        m.unit,
                        m.sets.len(),
                        if m.odometry.is_some() {
                            ", odometry table"
                        } else {
                            ""
                        },
                        if m.odometry_default_walk.is_some() {
                            ", default-walk table"
                        } else {
                            ""
                        }
                    ),
                    t.bold(),
                ));
                for s in &m.sets {
                    let v = s.params.to_array();
                    out.push(Line::from(format!(
                        "  {:.3}..{:.3}: {}",
                        s.v_lo,
                        s.v_hi,
                        PARAM_SPECS
                            .iter()
                            .zip(v)
                            .map(|(sp, x)| format!("{} {x:.1}", sp.name))
                            .collect::<Vec<_>>()
                            .join("  ")
                    )));
                }
            }
            if let Some(Some(Ok(other))) = cmp
                .filter(|i| *i != app.profile_sel)
                .map(|i| app.profile_at(i))
            {
                out.push(Line::from(""));
                out.push(Line::styled(
                    format!(
                        "compared with {} (* -> selected):",
                        app.files.profiles[cmp.unwrap_or(0)]
                    ),
                    t.bold(),
                ));
                let d = walkcal_core::profile::diff(other, p);
                for (k, a, b) in d.iter().filter(|(k, _, _)| k != "created").take(40) {
                    out.push(Line::from(match (a.as_f64(), b.as_f64()) {
                        (Some(x), Some(y)) => format!("  {k}: {x:.4} -> {y:.4} ({:+.4})", y - x),
                        _ => format!("  {k}: {a} -> {b}"),
                    }));
                }
                if d.len() > 41 {
                    out.push(Line::from(format!("  ... {} more", d.len() - 41)));
                }
            }
        }
    }
    f.render_widget(
        Paragraph::new(out)
            .block(Block::bordered().title(" Profile "))
            .wrap(Wrap { trim: false }),
        detail,
    );
}

fn centered(area: Rect, w: u16, h: u16) -> Rect {
    let w = w.min(area.width);
    let h = h.min(area.height);
    Rect::new(
        area.x + (area.width - w) / 2,
        area.y + (area.height - h) / 2,
        w,
        h,
    )
}

fn render_help(f: &mut Frame, app: &App, area: Rect) {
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
        lines.push(Line::from("Localise"));
        lines.push(Line::from(
            "  l          open the next localisation log in logs/",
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

fn render_confirm(f: &mut Frame, c: &Confirm, t: &Theme, area: Rect) {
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
