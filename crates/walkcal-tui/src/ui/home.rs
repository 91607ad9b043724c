//! The Home screen: the session's settings, the floor layout and what is on disk.

#[allow(unused_imports)]
use super::*;

pub(super) fn render_home(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
