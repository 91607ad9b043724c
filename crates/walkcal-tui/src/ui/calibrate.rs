//! The Calibrate screen: the status line, speed per mark interval, the optimizer's trace and the parameters in their ranges.

#[allow(unused_imports)]
use super::*;

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    // The parameters need a row each: the charts take what is left.
    let [status, charts, bottom] = Layout::vertical([
        Constraint::Length(2),
        Constraint::Min(6),
        Constraint::Length(PARAM_SPECS.len() as u16 + 2),
    ])
    .areas(area);
    render_status(f, app, t, status);
    let [speed, trace] =
        Layout::horizontal([Constraint::Percentage(55), Constraint::Percentage(45)]).areas(charts);
    render_speed_chart(f, app, t, speed);
    render_trace(f, app, t, trace);
    let [params, notes] =
        Layout::horizontal([Constraint::Percentage(62), Constraint::Percentage(38)]).areas(bottom);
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

/// The search's own measure of where it is, named for the optimizer in use (long and short
/// words); only while an optimizer runs (stage 1 or 2).
fn search_scale(app: &App) -> Option<(String, String)> {
    let s = &app.session;
    if matches!(
        s.ended(false),
        walkcal_core::session::state::Ended::Finished
            | walkcal_core::session::state::Ended::Aborted
    ) {
        return None;
    }
    let stage = s.stage()?.stage;
    if !matches!(stage, StageKind::Maximize | StageKind::Response) {
        return None;
    }
    let v = s.scale?;
    Some(match app.optimizer() {
        OptimizerKind::Anneal => (format!("temperature {v:.4}"), format!("T {v:.4}")),
        OptimizerKind::Cmaes => (format!("step {v:.3}"), format!("step {v:.3}")),
        OptimizerKind::Bayes | OptimizerKind::Random => (
            format!("{:.0} % of its proposals left", 100.0 * v),
            format!("{:.0} % left", 100.0 * v),
        ),
    })
}

/// Axis labels 0, the middle and `last` of a count, as whole numbers.
fn count_labels(last: usize) -> Vec<Line<'static>> {
    if last < 2 {
        return vec![Line::from("0"), Line::from(format!("{last}"))];
    }
    vec![
        Line::from("0"),
        Line::from(format!("{}", last.div_ceil(2))),
        Line::from(format!("{last}")),
    ]
}

/// A number in at most 7 characters, 3 significant digits.
fn short_number(v: f64) -> String {
    if v == 0.0 || (0.01..1000.0).contains(&v.abs()) {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

/// The optimizer's name in a word, for titles.
fn optimizer_short(app: &App) -> &'static str {
    match app.optimizer() {
        OptimizerKind::Anneal => "Annealing",
        OptimizerKind::Random => "Random",
        OptimizerKind::Cmaes => "CMA-ES",
        OptimizerKind::Bayes => "Bayes",
    }
}

/// A stage's name as the operator reads it.
pub(super) fn stage_name(stage: StageKind) -> &'static str {
    match stage {
        StageKind::Sweep => "0 sweep",
        StageKind::Maximize => "1 top speed",
        StageKind::Response => "2 response",
        StageKind::Validate => "validation",
        StageKind::Odometry => "odometry",
        StageKind::Localize => "localization",
    }
}

pub(super) fn render_status(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    use ratatui::widgets::LineGauge;
    let s = &app.session;
    let unit = app.unit();
    use walkcal_core::session::state::Ended;
    let ended = s.ended(false);
    let done = ended == Ended::Finished;
    let stage = match ended {
        Ended::Finished => "finished".to_string(),
        Ended::Aborted => "stopped (the notes say why)".to_string(),
        _ => s.stage().map_or("not started".to_string(), |st| {
            format!("{} {}", stage_name(st.stage), st.detail)
        }),
    };
    let best = s
        .best_speed
        .or_else(|| {
            s.stages
                .iter()
                .rev()
                .find(|x| matches!(x.stage, StageKind::Sweep | StageKind::Maximize))
                .and_then(|x| x.best_energy.map(|e| -e))
        })
        .map_or("-".into(), |v| format!("{v:.3} {unit}"));
    // The long words where they fit, the short ones where they do not (80 columns).
    let scale = search_scale(app);
    let line = |long: bool| -> Line<'static> {
        let mut spans = vec![
            Span::styled(if long { "Stage " } else { "" }, t.bold()),
            Span::raw(format!("{stage}  ")),
        ];
        if let Some((long_scale, short_scale)) = &scale {
            spans.push(Span::raw(format!(
                "{}  ",
                if long { long_scale } else { short_scale }
            )));
        }
        spans.extend([
            Span::styled("best ", t.bold()),
            Span::raw(format!("{best}  ")),
            Span::raw(format!(
                "{} {}",
                s.evaluations,
                if long { "measurements" } else { "meas." }
            )),
        ]);
        Line::from(spans)
    };
    let long = line(true);
    let line1 = if long.width() <= usize::from(area.width) {
        long
    } else {
        line(false)
    };
    let [l1, gauge] = Layout::vertical([Constraint::Length(1), Constraint::Length(1)]).areas(area);
    f.render_widget(Paragraph::new(line1), l1);
    let used = s.robot_seconds;
    let left = app.robot_time_left_s();
    let (ratio, label) = match (done, left) {
        (true, _) => (1.0, format!("finished in {:.1} robot min", used / 60.0)),
        (false, Some(l)) => {
            let wall = app.wall_left_s(l).map_or(String::new(), |w| {
                format!(", {:.1} min on the clock", w / 60.0)
            });
            (
                used / (used + l).max(1e-9),
                format!(
                    "robot time {:.1} min, about {:.1} min left{wall} ",
                    used / 60.0,
                    l / 60.0
                ),
            )
        }
        (false, None) => (0.0, format!("robot time {:.1} min ", used / 60.0)),
    };
    f.render_widget(
        LineGauge::default()
            .ratio(ratio.clamp(0.0, 1.0))
            .label(label)
            .filled_style(t.fg(Color::Cyan)),
        gauge,
    );
}

pub(super) fn render_speed_chart(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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

pub(super) fn render_trace(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let s = &app.session;
    // The annealing stage under way, or the last one.
    let shown = s.trace.last().map(|p| p.stage_index);
    let trace: Vec<_> = s
        .trace
        .iter()
        .filter(|p| Some(p.stage_index) == shown)
        .collect();
    let speed_like = trace.first().is_none_or(|p| p.stage == StageKind::Maximize);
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
        if area.width >= 50 {
            format!(
                " {}: speed per proposal, {} ",
                optimizer_short(app),
                app.unit()
            )
        } else {
            format!(" {}: speed, {} ", optimizer_short(app), app.unit())
        }
    } else {
        format!(" {}: stage-2 energy ", optimizer_short(app))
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
                    .labels(count_labels(n as usize - 1)),
            )
            .y_axis(
                Axis::default()
                    .bounds([lo, hi])
                    .labels([lo, 0.5 * (lo + hi), hi].map(|v| Line::from(short_number(v)))),
            ),
        area,
    );
}

/// One parameter's place in its range, drawn to `width` cells: `min [----|----] max`, the
/// marker at the value and, when given, `*` at the best set's value.
pub(super) fn range_bar(value: f64, best: Option<f64>, lo: f64, hi: f64, width: usize) -> String {
    let (lo_s, hi_s) = (format!("{lo:>3.0}"), format!("{hi:<3.0}"));
    let track = width.saturating_sub(lo_s.len() + hi_s.len() + 4).max(3);
    let at =
        |v: f64| (((v - lo) / (hi - lo)).clamp(0.0, 1.0) * (track - 1) as f64).round() as usize;
    let mut cells = vec!['-'; track];
    if let Some(b) = best {
        cells[at(b)] = '*';
    }
    cells[at(value)] = '|';
    format!("{lo_s} [{}] {hi_s}", cells.into_iter().collect::<String>())
}

pub(super) fn render_params(f: &mut Frame, app: &App, _t: &Theme, area: Rect) {
    let block = Block::bordered().title(" Walk parameters, mm (| on the robot, * best) ");
    let inner = block.inner(area);
    f.render_widget(block, area);
    let Some(p) = app.session.current_params else {
        f.render_widget(Paragraph::new("no parameters sent yet"), inner);
        return;
    };
    let label_w = 22;
    let bar_w = usize::from(inner.width).saturating_sub(label_w);
    let lines: Vec<Line> = PARAM_SPECS
        .iter()
        .enumerate()
        .map(|(i, spec)| {
            let v = p.get(i);
            let best = app.session.best_params.map(|b| b.get(i));
            let label = match best {
                Some(b) => format!("{:<4}{v:>6.1} best{b:>6.1} ", spec.name),
                None => format!("{:<4}{v:>6.1}{:12}", spec.name, ""),
            };
            let bar = if bar_w >= 12 {
                range_bar(v, best, spec.min_mm, spec.max_mm, bar_w)
            } else {
                String::new()
            };
            Line::from(format!("{label}{bar}"))
        })
        .collect();
    f.render_widget(Paragraph::new(lines), inner);
}
