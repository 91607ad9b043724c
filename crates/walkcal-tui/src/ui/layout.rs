//! The Lay marks screen: the layout to scale, the materials, the checklist and the verification
//! run. Its state is the checklist and the verification run's progress and report; `v` asks the
//! app to start the run.

#[allow(unused_imports)]
use super::*;
use crate::app::{Action, Ctx};
use ratatui::crossterm::event::{KeyCode, KeyEvent};

/// What the operator ticks off while laying the straight line (forward and lateral walks).
pub(crate) const CHECKLIST: [&str; 5] = [
    "floor swept, tape sticks flat, no loose ends",
    "line straight (string or laser along it)",
    "marks every 20 cm, measured from the first, not from each other",
    "clear space at the ends for the turnaround, nobody in the way",
    "robot charged, standing at the start, head camera clean",
];

/// What the operator ticks off while laying the star (rotational walk).
pub(crate) const STAR_CHECKLIST: [&str; 5] = [
    "floor swept, tape sticks flat, no loose ends",
    "lines 45 degrees apart (protractor or printed template)",
    "every line starts the same distance from the center",
    "clear floor around the star, nobody in the way",
    "robot charged, standing on the center, head camera clean",
];

/// The straight line's checklist in a few words each, for a narrow panel.
pub(crate) const CHECKLIST_SHORT: [&str; 5] = [
    "floor swept, tape flat",
    "line straight (string)",
    "marks 20 cm from the 1st",
    "ends clear to turn",
    "robot charged, at start",
];

/// The star's checklist in a few words each.
pub(crate) const STAR_CHECKLIST_SHORT: [&str; 5] = [
    "floor swept, tape flat",
    "lines 45 degrees apart",
    "lines start at one radius",
    "floor clear around it",
    "robot charged, on center",
];

/// The checklist of the layout `mode` walks on, short where the panel is narrow.
pub(crate) fn checklist_fitting(mode: WalkMode, width: u16) -> &'static [&'static str; 5] {
    let long = checklist_for(mode);
    // "> [x] " and the borders.
    if long
        .iter()
        .all(|c| c.chars().count() + 8 <= usize::from(width))
    {
        long
    } else if mode == WalkMode::Rotational {
        &STAR_CHECKLIST_SHORT
    } else {
        &CHECKLIST_SHORT
    }
}

/// The checklist of the layout `mode` walks on.
pub(crate) fn checklist_for(mode: WalkMode) -> &'static [&'static str; 5] {
    if mode == WalkMode::Rotational {
        &STAR_CHECKLIST
    } else {
        &CHECKLIST
    }
}

/// The Lay marks screen's state.
#[derive(Debug, Clone, Default)]
pub struct LayMarks {
    /// A verification run is going (it is the app's run).
    pub checking: bool,
    /// Marks seen so far in the verification run.
    pub marks_seen: usize,
    /// The last verification's report (it names the mode it was for).
    pub report: Option<walkcal_core::layout_check::LayoutReport>,
    /// The checklist, ticked or not.
    pub checklist: [bool; CHECKLIST.len()],
    /// The selected checklist item.
    pub row: usize,
}

impl LayMarks {
    /// The last verification's report, if it checked the layout of `mode`.
    pub(crate) fn report_for(
        &self,
        mode: WalkMode,
    ) -> Option<&walkcal_core::layout_check::LayoutReport> {
        self.report.as_ref().filter(|r| r.mode == mode)
    }

    /// One key on the Lay marks screen.
    pub(crate) fn on_key(&mut self, k: KeyEvent, ctx: &Ctx) -> Option<Action> {
        let n = CHECKLIST.len();
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => self.row = (self.row + n - 1) % n,
            KeyCode::Down | KeyCode::Char('j') => self.row = (self.row + 1) % n,
            KeyCode::Enter | KeyCode::Char('x') => {
                self.checklist[self.row] = !self.checklist[self.row]
            }
            KeyCode::Char('v') if !ctx.running => return Some(Action::VerifyLayout),
            _ => {}
        }
        None
    }
}

/// A mark's state as a character under its number (so that NO_COLOR shows it): unseen `x`,
/// off its place `~`, seen `+`; nothing before a check.
pub(super) fn mark_glyph(app: &App, i: usize) -> Option<char> {
    let r = app.lay_marks.report_for(app.home.setup.mode)?;
    match r.marks.get(i) {
        Some(m) if m.passes > 0 && m.seen < m.passes => Some('x'),
        Some(m) if m.offset_m.is_some() => Some('~'),
        Some(m) if m.passes > 0 => Some('+'),
        _ => None,
    }
}

/// How a mark looks on the layout drawing: not checked, good, unseen, off its place.
pub(super) fn mark_color(app: &App, i: usize) -> Color {
    let Some(r) = app.lay_marks.report_for(app.home.setup.mode) else {
        return Color::White;
    };
    match r.marks.get(i) {
        Some(m) if m.passes > 0 && m.seen < m.passes => Color::Red,
        Some(m) if m.offset_m.is_some() => Color::Yellow,
        Some(m) if m.passes > 0 => Color::Green,
        _ => Color::DarkGray,
    }
}

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    use ratatui::widgets::canvas::{Canvas, Line as CLine, Rectangle};
    use walkcal_core::venue::layout::Layout as Floor;
    let [drawing, side] =
        Layout::horizontal([Constraint::Percentage(58), Constraint::Percentage(42)]).areas(area);
    let mode = app.home.setup.mode;
    let floor = Floor::default_for(mode);
    let color = |i: usize| {
        if t.on {
            mark_color(app, i)
        } else {
            Color::Reset
        }
    };
    let block = Block::bordered().title(fit_title(
        format!(
            " {} layout to scale; marks numbered, + seen, x not seen, ~ off its place ",
            mode.name()
        ),
        format!(" {}, to scale; + seen, x not, ~ off ", mode.name()),
        drawing.width,
    ));
    match &floor {
        Floor::Straight(l) => {
            let len = l.length_m();
            let clear = 0.5;
            let (x0, x1) = (-clear - 0.1, len + clear + 0.1);
            // Keep meters square on screen: a cell is about twice as tall as wide.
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
            // Every mark numbered (from 1, as the report names them) where the cells allow,
            // every fifth and every one in trouble otherwise; its state's character after the
            // number.
            let cells_per_mark = w * l.spacing_m / (x1 - x0);
            let labels: Vec<(f64, String)> = l
                .nominal_marks()
                .iter()
                .enumerate()
                .filter(|(i, _)| {
                    cells_per_mark >= 3.0
                        || i % 5 == 0
                        || matches!(mark_glyph(app, *i), Some('x' | '~'))
                })
                .map(|(i, x)| {
                    let glyph = mark_glyph(app, i).map_or(String::new(), |g| g.to_string());
                    (*x, format!("{}{glyph}", i + 1))
                })
                .collect();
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
                    for (x, label) in &labels {
                        c.print(*x - 0.02, ml / 2.0 + 0.08, label.clone());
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
        Constraint::Length(CHECKLIST.len() as u16 + 2),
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
    let items: Vec<Line> = checklist_fitting(mode, checklist.width)
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let style = if i == app.lay_marks.row {
                t.bold().patch(t.fg(Color::Yellow))
            } else {
                Style::default()
            };
            Line::styled(
                format!(
                    "{} [{}] {c}",
                    if i == app.lay_marks.row { ">" } else { " " },
                    if app.lay_marks.checklist[i] { "x" } else { " " }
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
    if app.lay_marks.checking {
        v.push(Line::styled(
            format!(
                "Verification run: the robot walks the line slowly, twice. Marks seen: {}",
                app.lay_marks.marks_seen
            ),
            t.fg(Color::Cyan),
        ));
    } else if let Some(r) = app.lay_marks.report_for(mode) {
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
        let ticked = app.lay_marks.checklist.iter().filter(|c| **c).count();
        v.push(Line::from(format!(
            "Checklist: {ticked} of {} ticked.",
            CHECKLIST.len()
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

pub(super) fn layout_lines(mode: WalkMode) -> Vec<Line<'static>> {
    use walkcal_core::venue::layout::Layout as Floor;
    let text: Vec<String> = match Floor::default_for(mode) {
        Floor::Star(s) => vec![
            format!(
                "A star of {} white lines from one center, {:.0} degrees apart, each from {:.2} to {:.2} m out.",
                s.n_lines,
                s.spacing_rad().to_degrees(),
                s.inner_radius_m,
                s.outer_radius_m
            ),
            "The robot turns on the center and times the lines as they pass.".into(),
        ],
        Floor::Straight(l) => vec![
            format!(
                "A straight white line, {:.1} m: {:.1} m lead, {} marks every {:.0} cm, {:.1} m lead.",
                l.length_m(),
                l.lead_m,
                l.mark_count,
                100.0 * l.spacing_m,
                l.lead_m
            ),
            "Keep 0.5 m clear beyond each end for the turnaround.".into(),
            format!(
                "Tape: {:.0} mm white on a contrasting floor; marks {:.0} mm across the line.",
                1000.0 * l.line_width_m,
                1000.0 * l.mark_length_m
            ),
        ],
    };
    text.into_iter().map(Line::from).collect()
}
