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

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
