//! The Localize screen: the field, true and estimated paths with their ellipses, and the Table-3
//! numbers. Its state is the session shown and which run of it; `r` / `R` ask the app to run
//! the experiment, `l` to open the next log.

#[allow(unused_imports)]
use super::*;
use crate::app::{Action, Ctx};
use ratatui::crossterm::event::{KeyCode, KeyEvent};

/// A localization session recomputed from its log.
#[derive(Debug, Clone)]
pub struct LocalizeView {
    /// The log.
    pub path: String,
    /// Its runs.
    pub runs: Vec<walkcal_core::localize::RecomputedRun>,
    /// The field they ran on.
    pub field: walkcal_core::localize::Field,
}

/// The Localize screen's state.
#[derive(Debug, Clone)]
pub struct Localize {
    /// The experiment is running (it is the app's run): runs finished so far and runs in all.
    pub progress: Option<(usize, usize)>,
    /// The session shown.
    pub view: Option<LocalizeView>,
    /// Condition shown (0 original, 1 calibrated odometry, 2 calibrated).
    pub condition: usize,
    /// Trajectory shown (index into `Trajectory::ALL`).
    pub trajectory: usize,
    /// Which of the seeds (round).
    pub seed: usize,
}

impl Default for Localize {
    fn default() -> Self {
        Self {
            progress: None,
            view: None,
            condition: 2,
            trajectory: 0,
            seed: 0,
        }
    }
}

impl Localize {
    /// One key on the Localize screen.
    pub(crate) fn on_key(&mut self, k: KeyEvent, ctx: &Ctx) -> Option<Action> {
        match k.code {
            KeyCode::Char('l') if !ctx.running => return Some(Action::OpenNextLocalizeLog),
            KeyCode::Char('r') if !ctx.running => return Some(Action::Localize { seeds: 1 }),
            KeyCode::Char('R') if !ctx.running => return Some(Action::Localize { seeds: 5 }),
            KeyCode::Left => self.condition = (self.condition + 2) % 3,
            KeyCode::Right => self.condition = (self.condition + 1) % 3,
            KeyCode::Up => self.trajectory = (self.trajectory + 2) % 3,
            KeyCode::Down => self.trajectory = (self.trajectory + 1) % 3,
            KeyCode::Char('s') => self.seed += 1,
            _ => {}
        }
        None
    }

    /// Shows `view`, on a trajectory it has, from its first seed.
    pub(crate) fn show(&mut self, view: LocalizeView) {
        if let Some(i) = walkcal_core::localize::Trajectory::ALL
            .iter()
            .position(|t| view.runs.iter().any(|r| r.trajectory == t.name()))
        {
            self.trajectory = i;
        }
        self.view = Some(view);
        self.seed = 0;
    }
}

/// How a logged condition reads on screen, in full or in a few letters.
fn label(condition: &str, full: bool) -> &str {
    match (condition, full) {
        ("original", _) => "original",
        ("calibrated_odometry", true) => "calibrated odometry",
        ("calibrated_odometry", false) => "cal odo",
        ("calibrated", true) => "calibrated walk+odo",
        ("calibrated", false) => "cal walk",
        (other, _) => other,
    }
}

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    use ratatui::widgets::canvas::{Canvas, Line as CLine, Points, Rectangle};
    use walkcal_core::localize::{Trajectory, stats};
    const NAMES: [&str; 3] = ["original", "calibrated_odometry", "calibrated"];
    let [drawing, side] =
        Layout::horizontal([Constraint::Percentage(60), Constraint::Percentage(40)]).areas(area);
    if let Some((done, all)) = app.localize.progress {
        f.render_widget(
            Paragraph::new(vec![
                Line::from(format!("Localizing: {done} of {all} runs done.")),
                Line::from(""),
                Line::from("The log opens here when the last run ends."),
            ])
            .block(Block::bordered().title(" Localize "))
            .wrap(Wrap { trim: false }),
            area,
        );
        return;
    }
    let Some(view) = &app.localize.view else {
        f.render_widget(
            Paragraph::new(vec![
                Line::from("No localization session open."),
                Line::from(""),
                Line::from(
                    "Press r to run the experiment on the selected profile (R: 5 seeds), or l to open the newest localization log in logs/ (from `walkcal localize --profile P --log logs/NAME.jsonl`): its runs are recomputed from the logged odometry and landmark observations.",
                ),
            ])
            .block(Block::bordered().title(" Localize "))
            .wrap(Wrap { trim: false }),
            area,
        );
        return;
    };
    let cond = NAMES[app.localize.condition % 3];
    let traj = Trajectory::ALL[app.localize.trajectory % 3].name();
    let picked: Vec<&walkcal_core::localize::RecomputedRun> = view
        .runs
        .iter()
        .filter(|r| r.condition == cond && r.trajectory == traj)
        .collect();
    let run = (!picked.is_empty()).then(|| picked[app.localize.seed % picked.len()]);
    let field = view.field.clone();
    let (hx, hy) = (0.5 * field.length_m + 0.3, 0.5 * field.width_m + 0.3);
    let w = f64::from(drawing.width.saturating_sub(2).max(1));
    let h = f64::from(drawing.height.saturating_sub(2).max(1));
    // Meters square on screen (a cell is about twice as tall as wide).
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
                .map(|p| {
                    walkcal_core::localize::ellipse_2sigma(
                        p.estimate[0],
                        p.estimate[1],
                        p.cov_xy,
                        24,
                    )
                })
                .collect()
        })
        .unwrap_or_default();
    let (c_truth, c_est, c_ell) = if t.on {
        (Color::Green, Color::Yellow, Color::Cyan)
    } else {
        (Color::Reset, Color::Reset, Color::Reset)
    };
    // The estimate's dots two cells apart at least, so the true path shows between them.
    let spacing_m = 2.0 * (2.0 * bx / w);
    let est: Vec<(f64, f64)> = est.iter().fold(Vec::new(), |mut kept, p| {
        if kept
            .last()
            .is_none_or(|q: &(f64, f64)| (p.0 - q.0).hypot(p.1 - q.1) >= spacing_m)
        {
            kept.push(*p);
        }
        kept
    });
    let block = Block::bordered().title(format!(
        " Field {:.0} x {:.0} m ",
        field.length_m, field.width_m
    ));
    let inner = block.inner(drawing);
    f.render_widget(block, drawing);
    let [plot, legend] = Layout::vertical([Constraint::Min(0), Constraint::Length(2)]).areas(inner);
    let canvas = Canvas::default()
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
            for e in &ellipses {
                for w in e.windows(2) {
                    c.draw(&CLine::new(w[0].0, w[0].1, w[1].0, w[1].1, c_ell));
                }
            }
            // The estimate in a marker of its own, so it reads without color.
            c.marker(Marker::Dot);
            c.draw(&Points {
                coords: &est,
                color: c_est,
            });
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
    f.render_widget(canvas, plot);
    f.render_widget(
        Paragraph::new(vec![
            Line::from(format!(
                "{}, {traj}{}",
                label(cond, true),
                run.map_or(String::new(), |r| format!(", seed {}", r.seed))
            )),
            Line::from(vec![
                Span::styled("⣿ true path", t.fg(c_truth)),
                Span::raw("  "),
                Span::styled("• EKF estimate", t.fg(c_est)),
                Span::raw("  "),
                Span::styled("◯ 2-sigma", t.fg(c_ell)),
            ]),
        ]),
        legend,
    );

    let wide = side.width.saturating_sub(2) >= 54;
    let of = |c: &str, tr: Option<&str>| -> Vec<walkcal_core::localize::RunErrors> {
        view.runs
            .iter()
            .filter(|r| r.condition == c && tr.is_none_or(|tr| r.trajectory == tr))
            .map(|r| r.errors.clone())
            .collect()
    };
    let row = |name: &str, s: &walkcal_core::localize::ErrorStats| {
        if wide {
            format!(
                "{:<20}{:>5.0}{:>5.0}{:>6.0}{:>6.0}{:>6.1}{:>5.0}%",
                label(name, true),
                s.mean_mm,
                s.stdev_mm,
                s.median_mm,
                s.max_mm,
                s.heading_mean_deg,
                100.0 * s.nees_in_band
            )
        } else {
            format!(
                "{:<9}{:>5.0}{:>5.0}{:>5.0}{:>6.0}",
                label(name, false),
                s.mean_mm,
                s.stdev_mm,
                s.median_mm,
                s.max_mm
            )
        }
    };
    let header = if wide {
        "error mm, deg         mean   sd   med   max  head  NEES"
    } else {
        "error mm  mean   sd  med   max"
    };
    let mut lines = vec![Line::styled(
        format!("{} ({} runs)", view.path, view.runs.len()),
        t.bold(),
    )];
    let (a, c) = (stats(&of(NAMES[0], None)), stats(&of(NAMES[2], None)));
    if a.runs > 0 && c.runs > 0 {
        let change = -100.0 * (1.0 - c.mean_mm / a.mean_mm.max(1e-9));
        let (head, tail, style) = if change > 0.0 {
            (
                "! calibrated is WORSE than the original:",
                format!("mean error {change:+.0} %; check the profile's odometry tables"),
                t.bold().patch(t.fg(Color::Red)),
            )
        } else {
            (
                "calibrated vs original:",
                format!("mean error {change:+.0} %"),
                t.bold(),
            )
        };
        if wide {
            lines.push(Line::styled(format!("{head} {tail}"), style));
        } else {
            lines.push(Line::styled(head, style));
            lines.push(Line::styled(tail, style));
        }
    }
    lines.push(Line::from(""));
    lines.push(Line::styled(header, t.bold()));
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
    if !wide {
        lines.push(Line::from(""));
        lines.push(Line::from(
            "cal odo: default walk, calibrated odometry; cal walk: calibrated walk and odometry",
        ));
    }
    f.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(" Table 3 "))
            .wrap(Wrap { trim: false }),
        side,
    );
}
