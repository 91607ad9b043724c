//! The Response screen: requested against obtained speed, the diagonal and the set boundaries.

#[allow(unused_imports)]
use super::*;

/// A requested-vs-obtained chart over [0, hi] both ways: the ideal diagonal, the obtained
/// curve, and `extra` series (set boundaries, spread bars) drawn after them.
pub(super) fn response_chart<'a>(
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
    // The curves run from bottom left to top right: the legend sits where they do not.
    Chart::new(sets)
        .legend_position(Some(ratatui::widgets::LegendPosition::TopLeft))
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

/// What the validation measured, read from the session's state (live or replayed alike), with
/// the response points its options name.
fn validation_of(app: &App) -> walkcal_core::session::state::Validation {
    let n_points = app
        .header
        .as_ref()
        .and_then(|h| h.options.as_ref())
        .map_or(usize::MAX, |o| o.response_points);
    app.session.validation(n_points)
}

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let s = &app.session;
    let val = validation_of(app);
    let curve: Vec<(f64, f64)> = val
        .points
        .iter()
        .map(|r| (r.requested, r.obtained))
        .collect();
    let at_boundaries: Vec<(f64, f64)> = val
        .boundaries
        .iter()
        .flat_map(|&(v, below, above)| [(v, below), (v, above)])
        .collect();
    let unit = app.unit();
    let top = app.top_speed();
    let hi = curve
        .iter()
        .chain(&at_boundaries)
        .flat_map(|&(r, o)| [r, o])
        .fold(top * 0.5, f64::max)
        * 1.1;
    let diagonal = vec![(0.0, 0.0), (hi, hi)];
    // A line where one set hands over to the next (not at the lowest set's start).
    let lines: Vec<Vec<(f64, f64)>> = s
        .speed_intervals
        .iter()
        .filter(|i| i.0 > 0)
        .map(|&(_, v_l, _)| vec![(v_l, 0.0), (v_l, hi)])
        .collect();
    let mut extra: Vec<Dataset> = lines
        .iter()
        .map(|d| {
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Line)
                .style(t.fg(Color::Magenta))
                .data(d)
        })
        .collect();
    extra.push(
        Dataset::default()
            .name("both sets at a boundary")
            .marker(Marker::Block)
            .graph_type(GraphType::Scatter)
            .style(t.fg(Color::Cyan))
            .data(&at_boundaries),
    );
    let [chart, side] =
        Layout::horizontal([Constraint::Percentage(58), Constraint::Percentage(42)]).areas(area);
    f.render_widget(
        response_chart(
            t,
            fit_title(
                format!(" Requested vs obtained, {unit} (dotted: where sets meet) "),
                format!(" Req. vs obtained, {unit} (dots: sets meet) "),
                chart.width,
            ),
            ("requested".into(), "obtained"),
            hi,
            &diagonal,
            ("obtained", &curve),
            extra,
        ),
        chart,
    );
    let ok = |met: bool| {
        if met {
            Span::styled(" ok", t.fg(Color::Green))
        } else {
            Span::styled(" NOT MET", t.bold().patch(t.fg(Color::Red)))
        }
    };
    let mut lines: Vec<Line> = Vec::new();
    match s.best_speed {
        Some(v) => lines.push(Line::from(vec![
            Span::styled("Top speed ", t.bold()),
            Span::raw(format!(
                "{v:.3} +- {:.3} {unit} (confirmed{})",
                s.best_ci95.unwrap_or(0.0),
                // A set walks another speed warm than cold: the state the figure holds for.
                s.best_motor_temperature_c
                    .map_or(String::new(), |t| format!(", motors {t:.0} C"))
            )),
        ])),
        None => lines.push(Line::from("Top speed: not confirmed yet")),
    }
    if let Some(res) = &app.result {
        lines.push(Line::from(format!(
            "  {:+.0} % over the default set ({:.3} {unit})",
            100.0 * res.improvement,
            res.initial_speed
        )));
    }
    let mut handed = s.sets_handed.clone();
    handed.sort_by_key(|(k, _)| *k);
    for &(k, v_l, v_u) in &s.speed_intervals {
        if handed.iter().any(|(i, _)| *i == k) {
            let lo = if k == 0 { 0.0 } else { v_l };
            // The profile's range once the run has one (the top set's ends at its checked reach).
            let hi = app
                .result
                .as_ref()
                .and_then(|r| r.sets.get(k))
                .map_or(v_u, |set| set.v_hi);
            lines.push(Line::from(format!("  set {k}: {lo:.3}..{hi:.3} {unit}")));
        }
    }
    lines.push(Line::from(""));
    if val.points.is_empty() {
        lines.push(Line::from(
            "The response is measured after the sets are found.",
        ));
    } else {
        lines.push(Line::styled(
            format!("set  requested  obtained  ({unit})"),
            t.bold(),
        ));
        for r in &val.points {
            let set = r.set.map_or("-".to_string(), |k| k.to_string());
            lines.push(Line::from(format!(
                "{set:>3}  {:>9.3}  {:>8.3}",
                r.requested, r.obtained
            )));
        }
        let limit = walkcal_core::calibrate::JUMP_LIMIT_FRAC * top;
        for &(v, below, above) in &val.boundaries {
            let jump = (below - above).abs();
            lines.push(Line::from(vec![
                Span::raw(format!(
                    "at {v:.3}: {below:.3} / {above:.3}, jump {jump:.3} {unit} (<= {limit:.3})"
                )),
                ok(jump <= limit),
            ]));
        }
        if let Some(rms) = val.rms() {
            lines.push(Line::from(format!("rms error {rms:.3} {unit}")));
        }
    }
    if let Some(p) = &s.profile {
        lines.push(Line::from(format!("profile saved: {p}")));
    }
    f.render_widget(
        Paragraph::new(lines)
            .block(Block::bordered().title(" Sets and validation "))
            .wrap(Wrap { trim: false }),
        side,
    );
}
