//! The session report (`walkcal report LOG...`), on logs the terminal UI writes (a quick
//! calibration, odometry sampling of both walks, the localization experiment) on the scripted
//! fake robot:
//! - it is one self-contained HTML file: it parses as XML, holds every section of each log
//!   (summary, sets handed over, promises, speed, trace, parameters, response; the odometry
//!   table with the walk's own turn; Table 3 and the field), an SVG for each chart, and fetches
//!   nothing (no script, no link, no source);
//! - its figures are the logs' own: every cell keyed to `replay --summary --json` (or to
//!   `localize --from-log --json`) holds that JSON's number, and shows it rounded;
//! - the CSV files name their units and hold one row per measurement;
//! - a log read only in part (a corrupt line, a cut last line) is reported as far as it goes,
//!   saying which line it could not read, and its figures are those of `replay --skip-bad`; an
//!   unreadable log beside a good one is named in the report; an unreadable log alone, and an
//!   existing output without `--force`, are refused with one sentence, exit 2, nothing written
//!   or replaced;
//! - the terminal UI's `x` on a replay writes the same report;
//! - a team's calibrations (two robots) get a side-by-side table, slowest first, the slowest
//!   named.

use crate::common::{assert_refused, fake_opening, scratch, stdout_json, walkcal};
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use walkcal_core::gait::WalkParams;
use walkcal_core::robot::fake::{Script, Walked};
use walkcal_tui::app::App;

fn key(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

/// Drains the app's run until it ends.
fn finish(app: &mut App) {
    let t0 = Instant::now();
    while app.running() {
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "the run did not end"
        );
        if app.drain_worker() == 0 {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    assert!(app.error.is_none(), "{:?}", app.error);
}

/// A fake robot whose speed climbs with the front height and whose sets lifting the front
/// feet 14 mm above the default fall after 2 s (so that the log has falls).
fn script() -> Script {
    std::sync::Arc::new(|p: &WalkParams, v: f64| {
        let d = WalkParams::default();
        Walked {
            speed: v.min(0.2 + 0.002 * (p.hf_mm - 70.0)),
            falls_after_s: (p.hdf_mm >= d.hdf_mm + 14.0).then_some(2.0),
            stumbles_after_s: None,
            loses_line_after_s: None,
        }
    })
}

/// The logs of a TUI session under `dir`: a quick forward calibration, odometry sampling of
/// the calibrated and the default walk, and the localization experiment (one seed).
fn tui_session(dir: &Path) -> Vec<PathBuf> {
    let mut app = crate::common::app(dir.to_path_buf());
    app.opening = fake_opening(script());
    app.home.setup.pace = walkcal_tui::app::PACES
        .iter()
        .position(|p| *p == 0)
        .unwrap();
    let mut logs = Vec::new();
    let mut step = |app: &mut App, keys: &[KeyCode]| {
        for k in keys {
            app.on_key(key(*k));
        }
        assert!(app.running(), "{:?}", app.error);
        finish(app);
        logs.push(dir.join(app.log_path.clone().expect("a log")));
    };
    step(&mut app, &[KeyCode::Enter]);
    step(&mut app, &[KeyCode::Char('6'), KeyCode::Char('O')]);
    step(&mut app, &[KeyCode::Char('w'), KeyCode::Char('O')]);
    step(&mut app, &[KeyCode::Char('7'), KeyCode::Char('r')]);
    logs
}

/// The value at a dotted path of `v` (numbers index arrays).
fn at<'a>(v: &'a serde_json::Value, path: &str) -> Option<&'a serde_json::Value> {
    path.split('.')
        .try_fold(v, |v, k| match k.parse::<usize>() {
            Ok(i) => v.get(i),
            Err(_) => v.get(k),
        })
}

/// Checks every keyed cell under `section` against `json`: the same number, shown rounded.
/// Returns how many cells it checked.
fn keyed_cells_match(section: roxmltree::Node, json: &serde_json::Value) -> usize {
    let mut n = 0;
    for cell in section
        .descendants()
        .filter(|d| d.has_attribute("data-key"))
    {
        let key = cell.attribute("data-key").unwrap();
        let value: f64 = cell.attribute("data-value").unwrap().parse().unwrap();
        let want = at(json, key)
            .and_then(|v| v.as_f64())
            .unwrap_or_else(|| panic!("{key} is not a number in {json}"));
        assert_eq!(value, want, "{key}");
        // The text starts with the number rounded to the decimals it shows.
        let text = cell.text().unwrap_or_default();
        let lead: String = text
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-')
            .collect();
        let decimals = lead.split('.').nth(1).map_or(0, str::len) as i32;
        let shown: f64 = lead.parse().unwrap_or_else(|_| panic!("{key}: {text}"));
        assert!(
            (shown - want).abs() <= 0.5 * 10f64.powi(-decimals) + 1e-12,
            "{key}: shows {text} for {want}"
        );
        n += 1;
    }
    n
}

/// The report read as XML (its doctype allowed).
fn parse(html: &str) -> Result<roxmltree::Document<'_>, roxmltree::Error> {
    roxmltree::Document::parse_with_options(
        html,
        roxmltree::ParsingOptions {
            allow_dtd: true,
            ..Default::default()
        },
    )
}

fn section<'a, 'i>(doc: &'a roxmltree::Document<'i>, id: &str) -> roxmltree::Node<'a, 'i> {
    doc.descendants()
        .find(|d| d.attribute("id") == Some(id))
        .unwrap_or_else(|| panic!("no section {id}"))
}

fn has_svg(node: roxmltree::Node) -> bool {
    node.descendants().any(|d| d.tag_name().name() == "svg")
}

#[test]
fn a_report_of_a_tui_session_holds_every_section_and_the_logs_own_figures() {
    let dir = scratch("report");
    let logs = tui_session(&dir);
    let names: Vec<&str> = logs.iter().map(|l| l.to_str().unwrap()).collect();
    let mut args = vec!["report"];
    args.extend(&names);
    args.extend(["-o", "rep/all.html", "--csv", "rep/csv"]);
    let out = walkcal(&args, &dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let html = std::fs::read_to_string(dir.join("rep/all.html")).unwrap();
    let doc = parse(&html).expect("the report is well-formed");
    // Self-contained: nothing to fetch, nothing to run.
    for bad in ["<script", "<link", " src=", "url(", "https://"] {
        assert!(!html.contains(bad), "the report holds {bad}");
    }
    // Every log's sections, with their charts.
    let kinds = ["calibration", "odometry", "odometry", "localization"];
    for (k, kind) in kinds.iter().enumerate() {
        let s = section(&doc, &format!("log{k}"));
        assert_eq!(s.attribute("data-kind"), Some(*kind));
        let summary = stdout_json(&walkcal(&["replay", "--summary", "--json", names[k]], &dir));
        let checked = keyed_cells_match(section(&doc, &format!("log{k}-summary")), &summary);
        // Evaluations, robot time, resumed, and each stage's measurements and robot time at
        // least (a localization measures no speeds: resumed only; its figures are Table 3's,
        // below).
        let stages = summary["stages"].as_array().unwrap().len();
        let least = if *kind == "localization" {
            1
        } else {
            3 + 2 * stages
        };
        assert!(checked >= least, "log {k}: {checked} figures checked");
    }
    for part in [
        "summary", "handed", "promises", "speed", "trace", "params", "response",
    ] {
        let s = section(&doc, &format!("log0-{part}"));
        if ["speed", "trace", "params", "response"].contains(&part) {
            assert!(has_svg(s), "log0-{part} has no chart");
        }
    }
    let promises = section(&doc, "log0-promises");
    let text: String = promises.descendants().filter_map(|d| d.text()).collect();
    assert!(text.contains("jump of at most"), "{text}");
    // The calibration fell (its script says so), and the report counts the falls the log has.
    let cal = walkcal_core::session::log::read_log(&logs[0], false).unwrap();
    let falls = cal
        .records
        .iter()
        .filter(|r| {
            matches!(
                r.event,
                walkcal_core::event::Event::Measured { fell: true, .. }
            )
        })
        .count();
    assert!(falls > 0, "the script makes the robot fall");
    let summary_text: String = section(&doc, "log0-summary")
        .descendants()
        .filter_map(|d| d.text())
        .collect::<Vec<_>>()
        .join("|");
    assert!(
        summary_text.contains(&format!("Falls|{falls} (and ")),
        "{summary_text}"
    );
    // The odometry tables, with the walk's own turn.
    for k in [1, 2] {
        let s = section(&doc, &format!("log{k}-odometry"));
        assert!(has_svg(s));
        let t: String = s.descendants().filter_map(|d| d.text()).collect();
        assert!(t.contains("own turn, rad/s"), "{t}");
    }
    // Table 3 is the one `localize --from-log` computes, and each trajectory has its field.
    let loc = stdout_json(&walkcal(
        &["localize", "--from-log", names[3], "--json"],
        &dir,
    ));
    let s = section(&doc, "log3-localization");
    assert!(keyed_cells_match(s, &loc) >= 6);
    assert_eq!(
        s.descendants()
            .filter(|d| d.tag_name().name() == "svg")
            .count(),
        loc["trajectories"].as_array().unwrap().len()
    );
    // The CSV files: units in the column names, one row per measurement.
    let stem = logs[0].file_stem().unwrap().to_str().unwrap();
    let csv =
        std::fs::read_to_string(dir.join(format!("rep/csv/{stem}-measurements.csv"))).unwrap();
    let header = csv.lines().next().unwrap();
    for col in ["robot_time_s", "requested_mps", "measured_mps", "hf_mm"] {
        assert!(header.split(',').any(|c| c == col), "{header}");
    }
    let summary0 = stdout_json(&walkcal(&["replay", "--summary", "--json", names[0]], &dir));
    assert_eq!(
        csv.lines().count() - 1,
        summary0["evaluations"].as_u64().unwrap() as usize
    );
    let loc_stem = logs[3].file_stem().unwrap().to_str().unwrap();
    let tracks =
        std::fs::read_to_string(dir.join(format!("rep/csv/{loc_stem}-tracks.csv"))).unwrap();
    assert!(tracks.starts_with("condition,trajectory,seed,step,true_x_m"));

    // An existing report is not replaced without --force.
    let before = std::fs::read(dir.join("rep/all.html")).unwrap();
    let out = walkcal(&["report", names[0], "-o", "rep/all.html"], &dir);
    assert_refused(&out, "existing output", "rep/all.html exists");
    assert_eq!(std::fs::read(dir.join("rep/all.html")).unwrap(), before);

    // The TUI's x on a replay writes the same report (but for the time it was written).
    let mut app = crate::common::app(dir.clone());
    let read = walkcal_core::session::log::read_log(&logs[0], false).unwrap();
    app.open_replay(read, names[0]);
    app.on_key(key(KeyCode::Char('x')));
    let notice = app.notice.clone().unwrap_or_default();
    assert!(
        notice.contains("report written to reports/"),
        "{notice} {:?}",
        app.error
    );
    let tui = std::fs::read_to_string(dir.join(format!("reports/{stem}.html"))).unwrap();
    let cli = walkcal(&["report", names[0], "-o", "rep/one.html"], &dir);
    assert!(cli.status.success());
    let cli = std::fs::read_to_string(dir.join("rep/one.html")).unwrap();
    let unstamped = |s: &str| -> Vec<String> {
        s.lines()
            .filter(|l| !l.contains("Written "))
            .map(String::from)
            .collect()
    };
    assert_eq!(unstamped(&tui), unstamped(&cli));
    // A second x does not replace the first.
    app.on_key(key(KeyCode::Char('x')));
    assert!(dir.join(format!("reports/{stem}-2.html")).exists());

    corrupt_and_unreadable_logs(&dir, &logs[0]);
}

/// A corrupt line and a cut last line: the report says so and shows the rest, with the figures
/// `replay --skip-bad` reads; an unreadable log beside a good one is named; alone, it is refused.
fn corrupt_and_unreadable_logs(dir: &Path, good: &Path) {
    let text = std::fs::read_to_string(good).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    lines[9] = "{\"robot_s\": 3.0, \"type\": ".into();
    let last = lines.pop().unwrap();
    let mut cut = lines.join("\n");
    cut.push('\n');
    cut.push_str(&last[..last.len() / 2]);
    std::fs::write(dir.join("corrupt.jsonl"), cut).unwrap();
    let out = walkcal(&["report", "corrupt.jsonl", "-o", "rep/corrupt.html"], dir);
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line 10"), "{err}");
    let html = std::fs::read_to_string(dir.join("rep/corrupt.html")).unwrap();
    let doc = parse(&html).unwrap();
    let problems: String = section(&doc, "log0-problems")
        .descendants()
        .filter_map(|d| d.text())
        .collect();
    assert!(problems.contains("line 10"), "{problems}");
    assert!(problems.contains("cut short"), "{problems}");
    assert!(has_svg(section(&doc, "log0-speed")));
    let skip = stdout_json(&walkcal(
        &[
            "replay",
            "--summary",
            "--skip-bad",
            "--json",
            "corrupt.jsonl",
        ],
        dir,
    ));
    assert!(keyed_cells_match(section(&doc, "log0-summary"), &skip) >= 5);

    std::fs::write(dir.join("garbage.jsonl"), "hello\n").unwrap();
    let out = walkcal(
        &[
            "report",
            "garbage.jsonl",
            good.to_str().unwrap(),
            "-o",
            "rep/mixed.html",
        ],
        dir,
    );
    assert!(out.status.success());
    let html = std::fs::read_to_string(dir.join("rep/mixed.html")).unwrap();
    assert!(html.contains("data-kind=\"unreadable\""));
    assert!(html.contains("garbage.jsonl line 1 is not a walkcal log header"));
    let out = walkcal(&["report", "garbage.jsonl", "-o", "rep/none.html"], dir);
    assert_refused(&out, "an unreadable log alone", "garbage.jsonl line 1");
    assert!(!dir.join("rep/none.html").exists());
}

#[test]
fn a_teams_calibrations_are_compared_side_by_side_slowest_first() {
    let dir = scratch("report-team");
    // Two scripted robots (one script: the table's order is by their confirmed speeds).
    let script: Script = std::sync::Arc::new(|p: &WalkParams, v: f64| {
        Walked::at(v.min(0.2 + 0.002 * (p.hf_mm - 70.0)))
    });
    let mut app = crate::common::app(dir.clone())
        .with_team(vec![("fake:a".into(), None), ("fake:b".into(), None)]);
    app.opening = crate::common::named_fake_opening(script);
    app.home.setup.sets = 1;
    app.home.setup.pace = walkcal_tui::app::PACES
        .iter()
        .position(|p| *p == 0)
        .unwrap();
    app.on_key(key(KeyCode::Enter));
    let t0 = Instant::now();
    while app.any_running() {
        assert!(t0.elapsed() < Duration::from_secs(300));
        if app.drain_worker() == 0 {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
    let logs = [
        dir.join(app.log_path.clone().unwrap()),
        dir.join(app.team[1].log_path.clone().unwrap()),
    ];
    // The TUI's x writes the team's report too: both robots in it.
    app.on_key(key(KeyCode::Char('x')));
    let written = app.notice.clone().unwrap_or_default();
    let tui_report = written.trim_start_matches("report written to ").to_string();
    let tui_html = std::fs::read_to_string(dir.join(&tui_report)).expect("the TUI's report");
    assert!(
        tui_html.contains("id=\"team\"") && tui_html.contains("fake:b"),
        "{written}"
    );
    let out = walkcal(
        &[
            "report",
            logs[0].to_str().unwrap(),
            logs[1].to_str().unwrap(),
            "-o",
            "team.html",
        ],
        &dir,
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let html = std::fs::read_to_string(dir.join("team.html")).unwrap();
    let doc = parse(&html).unwrap();
    let rows: Vec<String> = section(&doc, "team")
        .descendants()
        .filter(|d| d.tag_name().name() == "tr")
        .skip(1)
        .map(|r| {
            r.descendants()
                .filter_map(|d| d.text())
                .collect::<Vec<_>>()
                .join("|")
        })
        .collect();
    assert_eq!(rows.len(), 2, "{rows:?}");
    // Sorted by speed: the first row is named slowest, the other not.
    assert!(
        rows[0].contains("slowest") && !rows[1].contains("slowest"),
        "{rows:?}"
    );
    assert!(rows.iter().any(|r| r.contains("fake:a")) && rows.iter().any(|r| r.contains("fake:b")));
}
