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
    /// Rows of the detail scrolled past.
    pub scroll: u16,
    /// The furthest the detail can scroll, as the last frame drew it.
    pub max_scroll: std::cell::Cell<u16>,
    /// The team view: every robot's profile of the selected profile's surface side by side.
    pub team_view: bool,
}

/// Rows one PgUp / PgDn moves the detail.
const PAGE_ROWS: u16 = 10;

impl Profiles {
    /// One key on the Profiles screen.
    pub(crate) fn on_key(&mut self, k: KeyEvent, ctx: &Ctx) -> Option<Action> {
        if ctx.profiles == 0 {
            return None;
        }
        match k.code {
            KeyCode::Up | KeyCode::Char('k') => {
                self.scroll = 0;
                return Some(Action::SelectProfile(-1));
            }
            KeyCode::Down | KeyCode::Char('j') => {
                self.scroll = 0;
                return Some(Action::SelectProfile(1));
            }
            KeyCode::PageDown => {
                self.scroll = (self.scroll + PAGE_ROWS).min(self.max_scroll.get());
            }
            KeyCode::PageUp => self.scroll = self.scroll.saturating_sub(PAGE_ROWS),
            KeyCode::Char('c') => {
                self.compare_with = match self.compare_with {
                    Some(i) if i == ctx.selected => None,
                    _ => Some(ctx.selected),
                }
            }
            KeyCode::Char('t') => {
                self.team_view = !self.team_view;
                self.scroll = 0;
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

/// Words packed greedily into rows of at most `width` columns, `sep` between them, each row
/// starting with `indent`; a word is never split.
fn pack(words: &[String], indent: &str, sep: &str, width: u16) -> Vec<String> {
    let width = usize::from(width);
    let mut rows: Vec<String> = Vec::new();
    let mut row = String::new();
    for w in words {
        let n = row.chars().count();
        if n > indent.len() && n + sep.len() + w.chars().count() > width {
            rows.push(std::mem::take(&mut row));
        }
        if row.is_empty() {
            row.push_str(indent);
        } else {
            row.push_str(sep);
        }
        row.push_str(w);
    }
    if !row.is_empty() {
        rows.push(row);
    }
    rows
}

/// One profile as the operator reads it, in rows of at most `width` columns: per mode its
/// top speed, each set with its interval, parameters (mm) and the response rows it serves
/// (requested -> obtained), the response's rms error, and the odometry tables row by row.
pub(super) fn detail_lines(
    p: &walkcal_core::profile::Profile,
    t: &Theme,
    width: u16,
) -> Vec<Line<'static>> {
    let mut out = Vec::new();
    for (mode, m) in &p.modes {
        let u = &m.unit;
        out.push(Line::from(""));
        out.push(Line::styled(
            format!(
                "{mode}: top speed {:.3} {u}, {} set(s)",
                m.v_max,
                m.sets.len()
            ),
            t.bold(),
        ));
        let rows: Vec<(f64, f64)> = m
            .response
            .requested
            .iter()
            .copied()
            .zip(m.response.obtained.iter().copied())
            .collect();
        for (k, s) in m.sets.iter().enumerate() {
            out.push(Line::from(format!(
                "  set {k}: {:.3}..{:.3} {u}, mm:",
                s.v_lo, s.v_hi
            )));
            let params: Vec<String> = PARAM_SPECS
                .iter()
                .zip(s.params.to_array())
                .map(|(sp, x)| format!("{} {x:.1}", sp.name))
                .collect();
            out.extend(
                pack(&params, "    ", "  ", width)
                    .into_iter()
                    .map(Line::from),
            );
            let served: Vec<String> = rows
                .iter()
                .filter(|(r, _)| m.set_index_for(*r) == Some(k))
                .map(|(r, o)| format!("{r:.3}->{o:.3}"))
                .collect();
            if !served.is_empty() {
                let mut words = vec!["response".to_string()];
                words.extend(served);
                out.extend(
                    pack(&words, "    ", "  ", width)
                        .into_iter()
                        .map(Line::from),
                );
            }
        }
        if !rows.is_empty() {
            out.push(Line::from(format!(
                "  response rms error {:.3} {u} over {} requests",
                walkcal_core::calibrate::rms_error(rows.iter().copied()),
                rows.len()
            )));
        }
        for (what, odo) in [
            ("odometry (calibrated walk)", &m.odometry),
            ("odometry (default walk)", &m.odometry_default_walk),
        ] {
            let Some(odo) = odo else { continue };
            let words = [
                format!("{what}:"),
                format!("{} speeds,", odo.rows.len()),
                format!("{:.1} robot min,", odo.robot_seconds / 60.0),
                format!("model error {:.4} {u}", odo.model_error),
            ];
            out.extend(pack(&words, "  ", " ", width).into_iter().map(Line::from));
            out.push(Line::from(
                "    requested  obtained +- sd  n  own turn rad/s",
            ));
            for r in &odo.rows {
                out.push(Line::from(format!(
                    "    {:>9.3}  {:>8.3} +- {:.3} {:>2}  {:+.4}",
                    r.requested, r.mean, r.stdev, r.n, r.yaw_drift_radps
                )));
            }
        }
    }
    out
}

/// The team view: for each mode, every robot's profile of `surface` (one line each, slowest
/// first): its top speed, the response's rms error, the calibrated walk's odometry model
/// error and its sets; the slowest robot named.
fn team_lines<'a>(app: &App, surface: &str, t: &Theme) -> Vec<Line<'a>> {
    let team: Vec<&walkcal_core::profile::Profile> = app
        .files
        .loaded
        .iter()
        .filter_map(|p| p.as_ref().ok())
        .filter(|p| p.surface == surface)
        .collect();
    let mut out = vec![Line::styled(
        format!(
            "the team on {surface}: {} robot{}, slowest first (t: one profile)",
            team.len(),
            if team.len() == 1 { "" } else { "s" }
        ),
        t.bold(),
    )];
    for mode in WalkMode::ALL {
        let mut rows: Vec<(&str, &walkcal_core::profile::ModeProfile)> = team
            .iter()
            .filter_map(|p| p.modes.get(mode.name()).map(|m| (p.robot_id.as_str(), m)))
            .collect();
        if rows.is_empty() {
            continue;
        }
        rows.sort_by(|a, b| a.1.v_max.total_cmp(&b.1.v_max));
        out.push(Line::from(""));
        out.push(Line::styled(
            format!(
                "{:<14} {:>6} {:>6} {:>7} {:>4}",
                mode.name(),
                "top",
                "rms",
                "odo err",
                "sets"
            ),
            t.bold(),
        ));
        let n = rows.len();
        for (k, (id, m)) in rows.iter().enumerate() {
            let rms = walkcal_core::calibrate::rms_error(
                m.response
                    .requested
                    .iter()
                    .copied()
                    .zip(m.response.obtained.iter().copied()),
            );
            let odo = m
                .odometry
                .as_ref()
                .map_or("-".to_string(), |o| format!("{:.4}", o.model_error));
            let line = format!(
                "{id:<14.14} {:>6.3} {:>6.3} {odo:>7} {:>4}{}",
                m.v_max,
                rms,
                m.sets.len(),
                if k == 0 && n > 1 { "  slowest" } else { "" }
            );
            out.push(if k == 0 && n > 1 {
                Line::styled(line, t.fg(Color::Yellow))
            } else {
                Line::from(line)
            });
        }
    }
    out.push(Line::from(""));
    out.push(Line::from(
        "top: top speed; rms: the response's error; odo err: the calibrated walk's odometry model error; each in its mode's unit",
    ));
    out
}

pub(super) fn render(f: &mut Frame, app: &App, t: &Theme, area: Rect) {
    let longest = app
        .files
        .profiles
        .iter()
        .map(|n| n.chars().count() as u16)
        .max()
        .unwrap_or(24);
    let list_w = (longest + 6).clamp(26, 40).min(area.width / 3);
    let [list, detail] =
        Layout::horizontal([Constraint::Length(list_w), Constraint::Min(0)]).areas(area);
    let width = detail.width.saturating_sub(2);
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
        Paragraph::new(lines).block(Block::bordered().title(if list.width >= 25 {
            " Profiles (* compared) "
        } else {
            " Profiles "
        })),
        list,
    );
    let mut out: Vec<Line> = Vec::new();
    match (app.selected_profile(), app.profiles.compare_with) {
        (None, _) => out.push(Line::from("calibrate a mode to make a profile")),
        (Some(Err(e)), _) => out.push(Line::styled(e, t.fg(Color::Red))),
        (Some(Ok(p)), _) if app.profiles.team_view => out.extend(team_lines(app, &p.surface, t)),
        (Some(Ok(p)), cmp) => {
            out.push(Line::styled(
                format!("surface {}   robot {}", p.surface, p.robot_id),
                t.bold(),
            ));
            out.push(Line::from(format!("created {}", p.created)));
            out.extend(detail_lines(p, t, width));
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
    let rows: u16 = out
        .iter()
        .map(|l| super::wrapped_rows(&l.to_string(), width))
        .sum();
    let max_scroll = rows.saturating_sub(detail.height.saturating_sub(2));
    app.profiles.max_scroll.set(max_scroll);
    let scroll = app.profiles.scroll.min(max_scroll);
    let what = if app.profiles.team_view {
        "Team"
    } else {
        "Profile"
    };
    let title = match (scroll > 0, scroll < max_scroll) {
        (false, false) => format!(" {what} "),
        (false, true) => format!(" {what} (PgDn more) "),
        (true, true) => format!(" {what} (PgUp/PgDn more) "),
        (true, false) => format!(" {what} (PgUp more) "),
    };
    f.render_widget(
        Paragraph::new(out)
            .block(Block::bordered().title(title))
            .wrap(Wrap { trim: false })
            .scroll((scroll, 0)),
        detail,
    );
}
