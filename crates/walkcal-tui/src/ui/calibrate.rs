//! The Calibrate screen: the status line, speed per mark interval, the optimizer's trace and the parameters in their ranges.

#[allow(unused_imports)]
use super::*;

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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

pub(super) fn render_status(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
                .find(|x| matches!(x.stage, StageKind::Sweep | StageKind::Maximize))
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

pub(super) fn render_params(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
