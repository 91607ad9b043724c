//! The report as one self-contained HTML document: inline CSS and SVG, no script, nothing
//! fetched. It is written well-formed (every element closed, every text escaped), so that it
//! reads as XML too. Each figure of `walkcal replay --summary --json` sits in a cell carrying
//! `data-key` (its path in that JSON) and `data-value` (the number, to full precision); each
//! localization figure the same, its key a path in `walkcal localize --from-log --json`.

use crate::charts;
use crate::read::{Calibration, Content, Localization, LogReport, OdometrySession};
use plotters::style::RGBColor;
use std::fmt::Write;
use walkcal_core::job::CONDITIONS;

/// Text with `& < > " '` escaped, for element text and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for ch in s.chars() {
        match ch {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

const STYLE: &str = "
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 0 auto; max-width: 960px; padding: 1em 1.5em 4em; color: #222; }
h1 { font-size: 1.6em; margin-bottom: 0.2em; }
h2 { font-size: 1.3em; border-bottom: 2px solid #2c7fb8; padding-bottom: 0.2em; margin-top: 2.2em; }
h3 { font-size: 1.05em; margin: 1.6em 0 0.4em; }
table { border-collapse: collapse; margin: 0.4em 0 1em; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.55em; text-align: left; }
td.n, th.n { text-align: right; font-variant-numeric: tabular-nums; }
td.n { white-space: nowrap; }
th { background: #f2f5f8; }
.problems { background: #fff4e5; border-left: 4px solid #e08a00; padding: 0.3em 0.8em; margin: 0.8em 0; }
.met { color: #1a7f37; font-weight: 600; }
.notmet { color: #b42318; font-weight: 600; }
.unknown { color: #777; }
.muted { color: #666; font-size: 0.9em; }
svg { max-width: 100%; height: auto; display: block; margin: 0.3em 0 0.8em; }
nav ul { padding-left: 1.2em; }
.legend span { margin-right: 1.2em; font-weight: 600; }
@media print { h2 { break-before: page; } }
";

/// The whole document for `logs`; `generated` is the UTC time it is written (RFC 3339).
pub fn document(logs: &[LogReport], generated: &str) -> String {
    let mut h = String::new();
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\" xmlns=\"http://www.w3.org/1999/xhtml\">\n<head>\n<meta charset=\"utf-8\"/>\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\"/>\n<title>walkcal report</title>\n<style>{STYLE}</style>\n</head>\n<body>\n<h1>walkcal session report</h1>\n<p class=\"muted\">Written {} by walkcal {} from {} session log{}. Every figure is read from the logs; nothing is fetched (this file opens offline).</p>\n",
        escape(generated),
        env!("CARGO_PKG_VERSION"),
        logs.len(),
        if logs.len() == 1 { "" } else { "s" }
    );
    h.push_str("<nav><ul>\n");
    for (k, l) in logs.iter().enumerate() {
        let _ = writeln!(h, "<li><a href=\"#log{k}\">{}</a></li>", escape(&title(l)));
    }
    h.push_str("</ul></nav>\n");
    team_section(&mut h, logs);
    for (k, l) in logs.iter().enumerate() {
        log_section(&mut h, k, l);
    }
    h.push_str("</body>\n</html>\n");
    h
}

/// With calibrations of two or more robots (a team's logs), one table side by side, per mode
/// and surface slowest first: which robot walks worst, at a glance.
fn team_section(h: &mut String, logs: &[LogReport]) {
    let mut rows: Vec<(usize, &LogReport)> = logs
        .iter()
        .enumerate()
        .filter(|(_, l)| matches!(l.content, Content::Calibration(_)) && l.header.is_some())
        .collect();
    let robots: std::collections::BTreeSet<&str> = rows
        .iter()
        .filter_map(|(_, l)| l.header.as_ref().map(|h| h.robot.as_str()))
        .collect();
    if robots.len() < 2 {
        return;
    }
    let key = |l: &LogReport| {
        let hd = l.header.as_ref();
        (
            hd.map_or(String::new(), |h| h.mode.name().to_string()),
            hd.map_or(String::new(), |h| h.surface.name.clone()),
        )
    };
    rows.sort_by(|a, b| {
        key(a.1).cmp(&key(b.1)).then(
            a.1.state
                .best_speed
                .unwrap_or(0.0)
                .total_cmp(&b.1.state.best_speed.unwrap_or(0.0)),
        )
    });
    h.push_str("<section id=\"team\" class=\"team\"><h2>The team side by side</h2>\n<p class=\"muted\">Each calibration's confirmed top speed, per mode and surface slowest first.</p>\n<table><tr><th>robot</th><th>mode</th><th>surface</th><th class=\"n\">top speed +- 95 %</th><th class=\"n\">robot min</th><th class=\"n\">falls</th><th>profile</th><th></th></tr>\n");
    for (i, (k, l)) in rows.iter().enumerate() {
        let Some(hd) = &l.header else { continue };
        let first_of_group = i == 0 || key(rows[i - 1].1) != key(l);
        let group_size = rows.iter().filter(|(_, o)| key(o) == key(l)).count();
        let speed = l.state.best_speed.map_or("-".to_string(), |b| {
            format!(
                "{b:.3} +- {:.3} {}",
                l.state.best_ci95.unwrap_or(0.0),
                hd.mode.unit()
            )
        });
        let _ = writeln!(
            h,
            "<tr><td><a href=\"#log{k}\">{}</a></td><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{:.1}</td><td class=\"n\">{}</td><td>{}</td><td class=\"notmet\">{}</td></tr>",
            escape(&hd.robot),
            escape(hd.mode.name()),
            escape(&hd.surface.name),
            escape(&speed),
            l.state.robot_seconds / 60.0,
            l.falls_per_stage.iter().sum::<usize>(),
            escape(l.state.profile.as_deref().unwrap_or("none")),
            if first_of_group && group_size > 1 && l.state.best_speed.is_some() {
                "slowest"
            } else {
                ""
            }
        );
    }
    h.push_str("</table></section>\n");
}

/// What a log is, in a few words.
fn title(l: &LogReport) -> String {
    let kind = match &l.content {
        Content::Unreadable => "unreadable log",
        Content::Calibration(_) => "calibration",
        Content::Odometry(_) => "odometry sampling",
        Content::Localization(_) => "localization",
        Content::Other => "session",
    };
    match &l.header {
        Some(h) if h.command == "localize" => {
            format!("{kind} on {} ({})", h.surface.name, l.path)
        }
        Some(h) => format!("{} {kind} on {} ({})", h.mode, h.surface.name, l.path),
        None => format!("{kind} ({})", l.path),
    }
}

/// A number cell carrying a figure of the summary JSON.
fn keyed(key: &str, value: f64, shown: &str) -> String {
    format!(
        "<td class=\"n\" data-key=\"{}\" data-value=\"{value}\">{}</td>",
        escape(key),
        escape(shown)
    )
}

fn row(h: &mut String, name: &str, cell: &str) {
    let _ = writeln!(h, "<tr><th>{}</th>{cell}</tr>", escape(name));
}

fn text_cell(s: &str) -> String {
    format!("<td>{}</td>", escape(s))
}

fn chart(h: &mut String, svg: Result<String, charts::ChartError>) {
    match svg {
        Ok(s) => {
            h.push_str(&s);
            h.push('\n');
        }
        Err(e) => {
            let _ = writeln!(
                h,
                "<p class=\"unknown\">This chart could not be drawn: {}.</p>",
                escape(&e)
            );
        }
    }
}

fn log_section(h: &mut String, k: usize, l: &LogReport) {
    let kind = match &l.content {
        Content::Unreadable => "unreadable",
        Content::Calibration(_) => "calibration",
        Content::Odometry(_) => "odometry",
        Content::Localization(_) => "localization",
        Content::Other => "other",
    };
    let _ = writeln!(
        h,
        "<section id=\"log{k}\" class=\"log\" data-kind=\"{kind}\">\n<h2>{}</h2>",
        escape(&title(l))
    );
    if !l.problems.is_empty() {
        let _ = writeln!(
            h,
            "<div class=\"problems\" id=\"log{k}-problems\"><p><strong>What could not be read:</strong></p><ul>"
        );
        for p in &l.problems {
            let _ = writeln!(h, "<li>{}</li>", escape(p));
        }
        h.push_str("</ul><p>Everything else in the log is shown below.</p></div>\n");
    }
    if l.header.is_some() {
        summary(h, k, l);
    }
    match &l.content {
        Content::Calibration(c) => calibration(h, k, l, c),
        Content::Odometry(o) => odometry(h, k, l, o),
        Content::Localization(loc) => localization(h, k, loc),
        Content::Unreadable | Content::Other => {}
    }
    if !l.state.notes.is_empty() {
        let _ = writeln!(
            h,
            "<section id=\"log{k}-notes\" class=\"notes\"><h3>Notes</h3><ul>"
        );
        for n in &l.state.notes {
            let _ = writeln!(h, "<li>{}</li>", escape(n));
        }
        h.push_str("</ul></section>\n");
    }
    h.push_str("</section>\n");
}

fn summary(h: &mut String, k: usize, l: &LogReport) {
    let (Some(hd), Some(sum)) = (&l.header, &l.summary) else {
        return;
    };
    let unit = l.unit();
    let _ = writeln!(
        h,
        "<section id=\"log{k}-summary\" class=\"summary\"><h3>Summary</h3>\n<table>"
    );
    row(h, "Robot", &text_cell(&hd.robot));
    row(h, "Surface", &text_cell(&hd.surface.name));
    row(h, "Started", &text_cell(&hd.created));
    row(h, "Command", &text_cell(&hd.command));
    if hd.command != "localize" {
        row(h, "Walk mode", &text_cell(hd.mode.name()));
    }
    row(h, "Seed", &text_cell(&hd.seed.to_string()));
    if let Some(o) = &hd.options {
        row(
            h,
            "Protocol",
            &text_cell(&format!(
                "{}, {} set{}{}",
                o.protocol_name(),
                o.sets,
                if o.sets == 1 { "" } else { "s" },
                o.budget_s.map_or(String::new(), |b| format!(
                    ", budget {:.1} robot min",
                    b / 60.0
                ))
            )),
        );
        row(h, "Optimiser", &text_cell(o.optimizer.name()));
    }
    if let Content::Odometry(od) = &l.content {
        row(h, "Walk", &text_cell(&od.walk));
    }
    if let Content::Localization(loc) = &l.content {
        // A localization measures no speeds: its figures are the runs' (Table 3 below).
        row(h, "Profile used", &text_cell(&hd.profile));
        row(h, "Complete runs", &text_cell(&loc.runs.len().to_string()));
    } else {
        row(
            h,
            "Measurements",
            &keyed(
                "evaluations",
                sum.evaluations as f64,
                &sum.evaluations.to_string(),
            ),
        );
        row(
            h,
            "Robot time, s",
            &keyed(
                "robot_seconds",
                sum.robot_seconds,
                &format!(
                    "{:.1} ({:.1} min)",
                    sum.robot_seconds,
                    sum.robot_seconds / 60.0
                ),
            ),
        );
        let falls: usize = l.falls_per_stage.iter().sum();
        row(
            h,
            "Falls",
            &text_cell(&format!(
                "{falls} (and {} stumbles the fall guard caught)",
                l.stumbles
            )),
        );
        if let Some(b) = sum.best_speed {
            let ci = l
                .state
                .best_ci95
                .map_or(String::new(), |c| format!(" +- {c:.3}"));
            row(
                h,
                &format!("Best speed (confirmed), {unit}"),
                &keyed("best_speed", b, &format!("{b:.3}{ci}")),
            );
        }
        row(
            h,
            "Profile written",
            &text_cell(sum.profile.as_deref().unwrap_or("none")),
        );
    }
    row(
        h,
        "Ended",
        &text_cell(&format!("{:?}", sum.ended).to_lowercase()),
    );
    row(
        h,
        "Resumed",
        &keyed("resumed", sum.resumed as f64, &sum.resumed.to_string()),
    );
    h.push_str("</table>\n");
    if !sum.stages.is_empty() {
        let _ = writeln!(
            h,
            "<table class=\"stages\"><tr><th>stage</th><th>detail</th><th class=\"n\">measurements</th><th class=\"n\">robot time, s</th><th class=\"n\">best speed, {unit}</th><th class=\"n\">falls</th><th>ended</th></tr>"
        );
        for (i, s) in sum.stages.iter().enumerate() {
            let (_, name) = charts::stage_style(s.stage);
            let best = s
                .best_speed
                .map_or("<td class=\"n\"></td>".to_string(), |b| {
                    keyed(&format!("stages.{i}.best_speed"), b, &format!("{b:.3}"))
                });
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td>{}</td>{}{}{}<td class=\"n\">{}</td><td>{}</td></tr>",
                escape(name),
                escape(&s.detail),
                keyed(
                    &format!("stages.{i}.evaluations"),
                    s.evaluations as f64,
                    &s.evaluations.to_string()
                ),
                keyed(
                    &format!("stages.{i}.robot_seconds"),
                    s.robot_seconds,
                    &format!("{:.1}", s.robot_seconds)
                ),
                best,
                l.falls_per_stage.get(i).copied().unwrap_or(0),
                escape(s.reason.as_deref().unwrap_or("did not end"))
            );
        }
        h.push_str("</table>\n");
    }
    h.push_str("</section>\n");
}

fn calibration(h: &mut String, k: usize, l: &LogReport, c: &Calibration) {
    let unit = l.unit();
    if !c.races.is_empty() {
        let _ = writeln!(
            h,
            "<section id=\"log{k}-handed\" class=\"handed\"><h3>Sets handed over</h3>\n<p class=\"muted\">Each confirmation race measured its candidates again; the set handed over has the best lower 95 % bound among those that did not fall. Stage 1 scores the speed at the top request, stage 2 the response energy (both ends' speeds shown).</p>\n<table><tr><th>race</th><th>candidate</th><th class=\"n\">n</th><th class=\"n\">falls</th><th class=\"n\">mean +- 95 %</th><th class=\"n\">speeds at the ends, {unit}</th><th>outcome</th></tr>"
        );
        for r in &c.races {
            let race = match r.interval {
                Some((i, lo, hi)) => format!("set {i}: {lo:.3}..{hi:.3} {unit}"),
                None => "stage 1 (top speed)".into(),
            };
            for (j, cand) in r.candidates.iter().enumerate() {
                let outcome = if j == r.chosen {
                    if r.all_fell {
                        "handed back (every candidate fell, stumbled or tilted out)".to_string()
                    } else {
                        "handed over".to_string()
                    }
                } else {
                    cand.dropped
                        .as_deref()
                        .map_or("not chosen".to_string(), |d| format!("left: {d}"))
                };
                let mean = if cand.mean.is_finite() {
                    if r.interval.is_none() {
                        format!("{:.3} +- {:.3} {unit}", cand.mean, cand.ci95)
                    } else {
                        format!("{:.2e} +- {:.1e}", cand.mean, cand.ci95)
                    }
                } else {
                    "every measurement fell".into()
                };
                let cls = if j == r.chosen { " class=\"met\"" } else { "" };
                let _ = writeln!(
                    h,
                    "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{}</td><td class=\"n\">{:.3} / {:.3}</td><td{cls}>{}</td></tr>",
                    escape(&race),
                    escape(&cand.label),
                    cand.n,
                    cand.falls,
                    escape(&mean),
                    cand.mean_speeds.0,
                    cand.mean_speeds.1,
                    escape(&outcome)
                );
            }
        }
        h.push_str("</table></section>\n");
    }
    if !c.promises.is_empty() {
        let _ = writeln!(
            h,
            "<section id=\"log{k}-promises\" class=\"promises\"><h3>What was promised, what was met</h3><table><tr><th>promise</th><th>met</th><th>figures</th></tr>"
        );
        for p in &c.promises {
            let (cls, word) = match p.met {
                Some(true) => ("met", "met"),
                Some(false) => ("notmet", "NOT met"),
                None => ("unknown", "not known"),
            };
            let _ = writeln!(
                h,
                "<tr><td>{}</td><td class=\"{cls}\">{word}</td><td>{}</td></tr>",
                escape(&p.what),
                escape(&p.detail)
            );
        }
        h.push_str("</table></section>\n");
    }
    let _ = writeln!(
        h,
        "<section id=\"log{k}-speed\" class=\"speed\"><h3>Speed per measurement</h3><p class=\"muted\">Each measurement at the robot time it ended, by stage; a dashed line where a stage starts.</p>"
    );
    chart(h, charts::speed_chart(l));
    h.push_str("</section>\n");
    if !l.state.trace.is_empty() {
        let _ = writeln!(
            h,
            "<section id=\"log{k}-trace\" class=\"trace\"><h3>The optimiser's trace</h3><p class=\"muted\">Each proposal's energy (lower is better; stage 1's is minus the speed); filled: accepted, grey: rejected.</p>"
        );
        chart(h, charts::trace_chart(l));
        h.push_str("</section>\n");
    }
    let _ = writeln!(
        h,
        "<section id=\"log{k}-params\" class=\"params\"><h3>The parameters</h3><p class=\"muted\">The set measured by each measurement, each panel the parameter's whole range; dashed: the default set.</p>"
    );
    chart(h, charts::params_chart(l));
    h.push_str("</section>\n");
    let v = &c.validation;
    if !v.points.is_empty() {
        let _ = writeln!(
            h,
            "<section id=\"log{k}-response\" class=\"response\"><h3>Requested against obtained</h3>"
        );
        chart(h, charts::response_chart(l, v, c.top_request));
        let _ = writeln!(
            h,
            "<table><tr><th class=\"n\">requested, {unit}</th><th class=\"n\">obtained, {unit}</th><th class=\"n\">set</th></tr>"
        );
        for p in &v.points {
            let _ = writeln!(
                h,
                "<tr><td class=\"n\">{:.3}</td><td class=\"n\">{:.3}</td><td class=\"n\">{}</td></tr>",
                p.requested,
                p.obtained,
                p.set.map_or("?".into(), |s| s.to_string())
            );
        }
        h.push_str("</table>\n");
        if let Some(rms) = v.rms() {
            let _ = write!(h, "<p>RMS error {rms:.3} {unit}");
            if let Some(j) = v.max_jump() {
                let _ = write!(h, "; largest jump at a set boundary {j:.3} {unit}");
            }
            h.push_str(".</p>\n");
        }
        h.push_str("</section>\n");
    }
}

fn odometry(h: &mut String, k: usize, l: &LogReport, o: &OdometrySession) {
    let unit = l.unit();
    let _ = writeln!(
        h,
        "<section id=\"log{k}-odometry\" class=\"odometry\"><h3>Odometry table ({} walk)</h3>",
        escape(&o.walk)
    );
    let Some(t) = &o.table else {
        h.push_str("<p class=\"unknown\">No speed was measured.</p></section>\n");
        return;
    };
    chart(h, charts::odometry_chart(o, unit));
    let turn = o.table_logged;
    let _ = write!(
        h,
        "<table><tr><th class=\"n\">requested, {unit}</th><th class=\"n\">obtained, {unit}</th><th class=\"n\">sd, {unit}</th><th class=\"n\">n</th>"
    );
    if turn {
        h.push_str("<th class=\"n\">own turn, rad/s</th><th class=\"n\">own turn sd, rad/s</th>");
    }
    h.push_str("</tr>\n");
    for r in &t.rows {
        let _ = write!(
            h,
            "<tr><td class=\"n\">{:.3}</td><td class=\"n\">{:.4}</td><td class=\"n\">{:.4}</td><td class=\"n\">{}</td>",
            r.requested, r.mean, r.stdev, r.n
        );
        if turn {
            let _ = write!(
                h,
                "<td class=\"n\">{:+.4}</td><td class=\"n\">{:.4}</td>",
                r.yaw_drift_radps, r.yaw_drift_stdev_radps
            );
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
    let _ = writeln!(
        h,
        "<p>Model error {:.4} {unit}{}.{}</p>",
        t.model_error,
        if turn {
            format!(", {:.1} robot min", t.robot_seconds / 60.0)
        } else {
            String::new()
        },
        if !turn {
            " This log is older than the logged table: the rows are folded from its measurements, and the walk's own turn is not known.".to_string()
        } else {
            let probes: usize = t.rows.iter().map(|r| r.own_turn_probes).sum();
            if probes > 0 {
                format!(
                    " The own turn comes from {probes} camera probes (the robot walked open loop, no turn commanded, and watched its line turn in its view)."
                )
            } else {
                " The own turn is the heading loop's figure (the turn it commanded to hold the line, other sign).".to_string()
            }
        }
    );
    h.push_str("</section>\n");
}

fn localization(h: &mut String, k: usize, loc: &Localization) {
    let t3 = &loc.table;
    let _ = writeln!(
        h,
        "<section id=\"log{k}-localization\" class=\"localization\"><h3>Localization (the paper's Table 3)</h3>\n<p class=\"muted\">{} runs over {} seed{}, recomputed from the logged odometry inputs and landmark observations, each run weighted equally. NEES: the share of steps inside the two-sided 95 % band.</p>",
        loc.runs.len(),
        t3.seeds.len(),
        if t3.seeds.len() == 1 { "" } else { "s" }
    );
    h.push_str("<table><tr><th>condition</th><th>trajectory</th><th class=\"n\">runs</th><th class=\"n\">mean mm +- 95 %</th><th class=\"n\">stdev mm</th><th class=\"n\">median mm</th><th class=\"n\">max mm</th><th class=\"n\">heading deg</th><th class=\"n\">NEES in band</th><th class=\"n\">falls</th></tr>\n");
    let line = |h: &mut String,
                key: &str,
                c: &str,
                t: &str,
                s: &walkcal_core::localize::ErrorStats| {
        let _ = writeln!(
            h,
            "<tr><td>{}</td><td>{}</td><td class=\"n\">{}</td><td class=\"n\" data-key=\"{}.mean_mm\" data-value=\"{}\">{:.1} +- {:.1}</td><td class=\"n\">{:.1}</td><td class=\"n\">{:.1}</td><td class=\"n\">{:.1}</td><td class=\"n\">{:.2}</td><td class=\"n\">{:.0} %</td><td class=\"n\">{}</td></tr>",
            escape(c),
            escape(t),
            s.runs,
            escape(key),
            s.mean_mm,
            s.mean_mm,
            s.mean_ci95_mm,
            s.stdev_mm,
            s.median_mm,
            s.max_mm,
            s.heading_mean_deg,
            100.0 * s.nees_in_band,
            s.falls
        );
    };
    for (c, s) in &t3.conditions {
        line(h, &format!("conditions.{c}"), c, "all", s);
    }
    for (c, t, s) in &t3.by_trajectory {
        line(h, &format!("by_trajectory.{c}/{t}"), c, t, s);
    }
    h.push_str("</table>\n");
    let ratios: Vec<String> = t3
        .trajectories
        .iter()
        .filter_map(|t| {
            let o = t3.cell(CONDITIONS[0], t)?.mean_mm;
            let c = t3.cell(CONDITIONS[2], t)?.mean_mm;
            Some(format!("{t} {:.2}", c / o.max(1e-9)))
        })
        .collect();
    let _ = writeln!(
        h,
        "<p>Calibrated against original: mean error {:+.0} % (ratio {:.2}; per trajectory: {}).</p>",
        -100.0 * t3.mean_reduction(),
        1.0 - t3.mean_reduction(),
        escape(&ratios.join(", "))
    );
    for t in &t3.trajectories {
        let runs: Vec<_> = loc.runs.iter().filter(|r| &r.trajectory == t).collect();
        let _ = writeln!(
            h,
            "<h3>The {} trajectory</h3><p class=\"muted\">Grey: every run's true path ({} runs; the original and calibrated_odometry conditions walk the same set, so their paths coincide). In color, each condition's first seed: the true path solid, the filter's estimate dashed with 2-sigma ellipses. Triangles: landmarks.</p>",
            escape(t),
            runs.len()
        );
        h.push_str("<p class=\"legend\">");
        for (i, c) in CONDITIONS.iter().enumerate() {
            let RGBColor(r, g, b) = charts::PALETTE[i % charts::PALETTE.len()];
            let _ = write!(
                h,
                "<span style=\"color: rgb({r}, {g}, {b})\">&#9473;&#9473; {}</span> ",
                escape(c)
            );
        }
        h.push_str("</p>\n");
        chart(h, charts::field_chart(&loc.field, &CONDITIONS, &runs));
    }
    h.push_str("</section>\n");
}
