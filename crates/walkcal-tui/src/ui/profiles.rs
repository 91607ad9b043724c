//! The Profiles screen: one profile, or two side by side. Its state is the profile marked for
//! comparison; the selection is the app's (the Odometry and Localize screens share it).

#[allow(unused_imports)]
use super::*;
use crate::app::{Action, Ctx};
use ratatui::crossterm::event::{KeyCode, KeyEvent};

/// The Profiles screen's state.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Profiles {
    /// The profile marked for comparison (index into the list).
    pub compare_with: Option<usize>,
}

impl Profiles {
    /// One key on the Profiles screen.
    pub(crate) fn on_key(&mut self, k: KeyEvent, ctx: &Ctx) -> Option<Action> {
        if ctx.profiles == 0 {
            return None;
        }
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => return Some(Action::SelectProfile(-1)),
            KeyCode::Down | KeyCode::Char('j') => return Some(Action::SelectProfile(1)),
            KeyCode::Char('c') => {
                self.compare_with = match self.compare_with {
                    Some(i) if i == ctx.selected => None,
                    _ => Some(ctx.selected),
                }
            }
            KeyCode::Char('r') => return Some(Action::Rescan),
            KeyCode::Char('s') => return Some(Action::SaveProfileCopy),
            _ => {}
        }
        None
    }
}

/// Two profiles side by side as the operator reads them: per mode (with its unit), the top
/// speed, each set's interval and the parameters that differ (mm, with the change), the
/// odometry tables' model error; `a` is the one marked for comparison, `b` the selected one.
pub(super) fn compare_lines(
    a: &walkcal_core::profile::Profile,
    b: &walkcal_core::profile::Profile,
) -> Vec<Line<'static>> {
    let mut out = Vec::new();
    if a.surface != b.surface || a.robot_id != b.robot_id {
        out.push(Line::from(format!(
            "  surface {} -> {}, robot {} -> {}",
            a.surface, b.surface, a.robot_id, b.robot_id
        )));
    }
    let modes: std::collections::BTreeSet<&String> = a.modes.keys().chain(b.modes.keys()).collect();
    for mode in modes {
        let (ma, mb) = match (a.modes.get(mode), b.modes.get(mode)) {
            (Some(x), Some(y)) => (x, y),
            (Some(_), None) => {
                out.push(Line::from(format!("  {mode}: only in the marked one (*)")));
                continue;
            }
            (None, _) => {
                out.push(Line::from(format!("  {mode}: only in the selected one")));
                continue;
            }
        };
        let u = &mb.unit;
        out.push(Line::from(format!(
            "  {mode}: top speed {:.3} -> {:.3} {u} ({:+.3})",
            ma.v_max,
            mb.v_max,
            mb.v_max - ma.v_max
        )));
        for k in 0..ma.sets.len().max(mb.sets.len()) {
            match (ma.sets.get(k), mb.sets.get(k)) {
                (Some(sa), Some(sb)) => {
                    let changed: Vec<String> = PARAM_SPECS
                        .iter()
                        .enumerate()
                        .filter_map(|(i, spec)| {
                            let (x, y) = (sa.params.get(i), sb.params.get(i));
                            ((y - x).abs() > 0.05)
                                .then(|| format!("{} {x:.1} -> {y:.1} ({:+.1})", spec.name, y - x))
                        })
                        .collect();
                    out.push(Line::from(format!(
                        "    set {k}: {:.3}..{:.3} -> {:.3}..{:.3} {u}; {}",
                        sa.v_lo,
                        sa.v_hi,
                        sb.v_lo,
                        sb.v_hi,
                        if changed.is_empty() {
                            "same parameters".to_string()
                        } else {
                            format!("mm: {}", changed.join(", "))
                        }
                    )));
                }
                (Some(_), None) => out.push(Line::from(format!("    set {k}: only in *"))),
                (None, _) => out.push(Line::from(format!("    set {k}: only in the selected"))),
            }
        }
        for (what, oa, ob) in [
            ("odometry", &ma.odometry, &mb.odometry),
            (
                "default-walk odometry",
                &ma.odometry_default_walk,
                &mb.odometry_default_walk,
            ),
        ] {
            let e = |t: &Option<walkcal_core::odometry::OdometryTable>| {
                t.as_ref().map_or("none".to_string(), |t| {
                    format!("model error {:.4} {u}", t.model_error)
                })
            };
            if oa.is_some() || ob.is_some() {
                out.push(Line::from(format!("    {what}: {} -> {}", e(oa), e(ob))));
            }
        }
    }
    out
}

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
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
                let mark = match (i == app.profile_sel, Some(i) == app.profiles.compare_with) {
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
    match (app.selected_profile(), app.profiles.compare_with) {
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
                out.extend(compare_lines(other, p));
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
