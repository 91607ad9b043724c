//! The Odometry screen: a profile's tables with their spread, and sampling as it goes. Its state
//! is the mode and walk shown and the sampling's rows; `o` / `O` ask the app to sample.

#[allow(unused_imports)]
use super::*;
use crate::app::{Action, Ctx};
use ratatui::crossterm::event::{KeyCode, KeyEvent};

/// The Odometry screen's state.
#[derive(Debug, Clone, PartialEq)]
pub struct Odometry {
    /// The mode shown.
    pub mode: WalkMode,
    /// The default walk's table instead of the calibrated one.
    pub default_walk: bool,
    /// Sampling is going (it is the app's run): measured speeds per requested speed.
    pub sampling: Option<Vec<(f64, Vec<f64>)>>,
    /// The most measurements the running plan makes.
    pub budget: usize,
    /// The running plan is the adaptive one.
    pub adaptive: bool,
}

impl Default for Odometry {
    fn default() -> Self {
        Self {
            mode: WalkMode::Forward,
            default_walk: false,
            sampling: None,
            budget: 0,
            adaptive: false,
        }
    }
}

impl Odometry {
    /// One key on the Odometry screen.
    pub(crate) fn on_key(&mut self, k: KeyEvent, ctx: &Ctx) -> Option<Action> {
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => return Some(Action::SelectProfile(-1)),
            KeyCode::Down | KeyCode::Char('j') => return Some(Action::SelectProfile(1)),
            KeyCode::Left | KeyCode::Right | KeyCode::Char('m') => {
                let i = WalkMode::ALL
                    .iter()
                    .position(|m| *m == self.mode)
                    .unwrap_or(0);
                let d = if k.code == KeyCode::Left { 2 } else { 1 };
                self.mode = WalkMode::ALL[(i + d) % 3];
            }
            KeyCode::Char('w') => self.default_walk = !self.default_walk,
            KeyCode::Char('o') if !ctx.running => {
                return Some(Action::SampleOdometry { quick: false });
            }
            KeyCode::Char('O') if !ctx.running => {
                return Some(Action::SampleOdometry { quick: true });
            }
            KeyCode::Char('r') => return Some(Action::Rescan),
            _ => {}
        }
        None
    }

    /// Takes in one measurement of the sampling under way.
    pub(crate) fn measured(&mut self, requested: f64, value: f64) {
        let Some(rows) = &mut self.sampling else {
            return;
        };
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

pub(super) fn render_sampling(
    f: &mut Frame,
    app: &App,
    t: &Theme,
    area: Rect,
    rows: &[(f64, Vec<f64>)],
) {
    let made: usize = rows.iter().map(|(_, v)| v.len()).sum();
    let [gauge, table] = Layout::vertical([Constraint::Length(3), Constraint::Min(0)]).areas(area);
    let ratio = (made as f64 / app.odometry.budget.max(1) as f64).clamp(0.0, 1.0);
    f.render_widget(
        Gauge::default()
            .block(Block::bordered().title(format!(
                " Sampling {} odometry: {made} measurements of at most {}{} ",
                app.odometry.mode.name(),
                app.odometry.budget,
                if app.odometry.adaptive {
                    " (the adaptive plan stops once its model error reaches the fixed plan's)"
                } else {
                    " (the quick plan, 6 speeds x 3)"
                }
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

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    if let Some(rows) = &app.odometry.sampling {
        render_sampling(f, app, t, area, rows);
        return;
    }
    let mode = app.odometry.mode;
    let walk = if app.odometry.default_walk {
        "default walk"
    } else {
        "calibrated walk"
    };
    let name = app.files.profiles.get(app.profile_sel);
    let profile = app.files.loaded.get(app.profile_sel);
    let table = match profile {
        Some(Ok(p)) => p.modes.get(mode.name()).and_then(|m| {
            if app.odometry.default_walk {
                m.odometry_default_walk.as_ref()
            } else {
                m.odometry.as_ref()
            }
        }),
        _ => None,
    };
    let [chart_area, side] =
        Layout::horizontal([Constraint::Percentage(62), Constraint::Percentage(38)]).areas(area);
    let title = fit_title(
        format!(
            " Odometry, {} ({walk}), {}: requested vs obtained ",
            mode.name(),
            name.map_or("no profile", |n| n.as_str())
        ),
        format!(
            " {}, {walk}, {} ",
            mode.name(),
            name.map_or("no profile", |n| n.as_str())
        ),
        chart_area.width,
    );
    let Some(table) = table else {
        let why = match (name, profile) {
            (None, _) => "No profiles in profiles/ yet: calibrate first.".to_string(),
            (Some(_), Some(Err(e))) => format!("This profile cannot be read: {e}"),
            _ => format!(
                "No odometry table of the {walk} for {} walking in this profile yet. Press o to sample it here (the adaptive plan: up to 20 speeds x 10, it stops once its model is as good as the fixed plan's), or O for the quick plan (6 speeds x 3). The command line runs the same job: `walkcal odometry --profile profiles/{} --mode {}{}`.",
                mode.name(),
                name.map_or("NAME.toml", |n| n.as_str()),
                mode.name(),
                if app.odometry.default_walk {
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
                Line::from("↑ ↓ profile, ← → mode, w calibrated / default walk, o sample (adaptive), O sample (quick 6 x 3)"),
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
    ];
    // The whole row where it fits; at 80 columns the turn's spread is left out.
    let wide = side.width.saturating_sub(2) >= 46;
    lines.push(Line::styled(
        if wide {
            "requested   mean      sd     n  own turn rad/s"
        } else {
            "   req  mean    sd  n   turn"
        },
        t.bold(),
    ));
    for r in &table.rows {
        lines.push(Line::from(if wide {
            format!(
                "{:>8.3} {:>7.3} {:>7.4} {:>4}  {:>+6.3} +- {:.3}",
                r.requested, r.mean, r.stdev, r.n, r.yaw_drift_radps, r.yaw_drift_stdev_radps
            )
        } else {
            format!(
                "{:>6.3}{:>6.3}{:>6.3}{:>3}{:>+7.3}",
                r.requested, r.mean, r.stdev, r.n, r.yaw_drift_radps
            )
        }));
    }
    // Where the own turn comes from: the camera's open-loop probes or the heading loop.
    let probes: usize = table.rows.iter().map(|r| r.own_turn_probes).sum();
    let source = if probes > 0 {
        format!("from {probes} camera probes")
    } else {
        "from the heading loop".to_string()
    };
    lines.push(Line::from(""));
    lines.push(Line::from(if wide {
        format!("own turn {source}")
    } else {
        format!("{unit}; turn: the walk's own turn, rad/s, {source}")
    }));
    f.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(" Table "))
            .wrap(Wrap { trim: false }),
        side,
    );
}
