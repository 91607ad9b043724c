//! Invariant (issue 5): a localization run can be recomputed offline from its session log
//! alone. `walkcal localize --from-log LOG` runs the filter again on the logged odometry
//! inputs and landmark observations, scores it against the logged truth, and prints the same
//! table as the live run, bit for bit; the header carries the profile and the camera in use;
//! a run the log cuts short is left out, and a log with no complete localization run is
//! refused with one sentence and exit code 2.

use crate::common::{assert_refused, scratch, stdout_json, walkcal};

/// A forward set and odometry tables of both walks (three rows each, as `walkcal odometry`
/// writes them).
const PROFILE: &str = include_str!("data/forward-odometry.toml");

#[test]
fn a_localize_log_recomputes_to_the_same_table() {
    let dir = scratch("loc-log");
    std::fs::write(dir.join("p.toml"), PROFILE).unwrap();
    let live = stdout_json(&walkcal(
        &[
            "localize",
            "--profile",
            "p.toml",
            "--trajectory",
            "linear",
            "--seeds",
            "1",
            "--seed",
            "3",
            "--log",
            "loc.jsonl",
            "--json",
        ],
        &dir,
    ));
    let again = stdout_json(&walkcal(
        &["localize", "--from-log", "loc.jsonl", "--json"],
        &dir,
    ));
    for key in [
        "conditions",
        "by_trajectory",
        "mean_reduction",
        "trajectories",
    ] {
        assert_eq!(live[key], again[key], "{key}");
    }
    let orig = live["conditions"]["original"]["mean_mm"].as_f64().unwrap();
    assert!(orig > 0.0, "the table has figures: {live}");
    // The header says what the runs depended on: the profile as given (relative), its sets
    // and tables in use, the landmark camera; no calibration options.
    let text = std::fs::read_to_string(dir.join("loc.jsonl")).unwrap();
    let header: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(header["profile"], "p.toml");
    assert!(header.get("options").is_none(), "{header}");
    let used = &header["command_options"];
    assert!(
        used["camera"]["rate_hz"].as_f64().unwrap() > 0.0,
        "{header}"
    );
    assert_eq!(
        used["profile_in_use"]["modes"]["forward"]["odometry"]["rows"]
            .as_array()
            .map(Vec::len),
        Some(3),
        "{header}"
    );

    // The TUI's Localize screen opens the same log and shows the same table.
    let mut app = crate::common::app(dir.clone());
    app.no_color = true;
    app.open_localize(&dir.join("loc.jsonl")).unwrap();
    app.screen = walkcal_tui::app::Screen::Localize;
    let view = app.localize.view.as_ref().unwrap();
    assert_eq!(view.runs.len(), 3);
    assert!(view.runs.iter().all(|r| !r.track.is_empty()));
    let mut term = ratatui::Terminal::new(ratatui::backend::TestBackend::new(160, 50)).unwrap();
    term.draw(|f| walkcal_tui::ui::render(f, &app)).unwrap();
    let screen: String = term
        .backend()
        .buffer()
        .content()
        .iter()
        .map(|c| c.symbol())
        .collect();
    assert!(
        screen.contains("calibrated walk+odo, linear, seed 3"),
        "{screen}"
    );
    assert!(
        screen.contains(&format!("{:<20}{:>5.0}", "original", orig)),
        "{screen}"
    );
    assert!(app.open_localize(&dir.join("p.toml")).is_err());

    // The log cut in the middle of the last run: that run is left out, the others kept.
    let text = std::fs::read_to_string(dir.join("loc.jsonl")).unwrap();
    let starts: Vec<usize> = text
        .match_indices("\"type\":\"localize_started\"")
        .map(|(i, _)| i)
        .collect();
    assert_eq!(starts.len(), 3, "one run per condition");
    let cut = &text[..starts[2] + (text.len() - starts[2]) / 2];
    let cut = &cut[..cut.rfind('\n').unwrap() + 1];
    std::fs::write(dir.join("cut.jsonl"), cut).unwrap();
    let part = stdout_json(&walkcal(
        &["localize", "--from-log", "cut.jsonl", "--json"],
        &dir,
    ));
    assert_eq!(
        part["conditions"]["original"],
        live["conditions"]["original"]
    );
    assert_eq!(part["conditions"]["calibrated"]["runs"], 0);

    // Only the header and the first run's start: nothing to recompute.
    let first = &text[..text[starts[0]..].find('\n').unwrap() + starts[0] + 1];
    std::fs::write(dir.join("empty.jsonl"), first).unwrap();
    assert_refused(
        &walkcal(&["localize", "--from-log", "empty.jsonl"], &dir),
        "no complete run",
        "no complete localization run",
    );
    // An odometry input before any run started.
    let header = &text[..text.find('\n').unwrap() + 1];
    let odo_line = text
        .lines()
        .find(|l| l.contains("\"type\":\"odometry_input\""))
        .unwrap();
    std::fs::write(dir.join("orphan.jsonl"), format!("{header}{odo_line}\n")).unwrap();
    assert_refused(
        &walkcal(&["localize", "--from-log", "orphan.jsonl"], &dir),
        "orphan input",
        "orphan.jsonl, line 2",
    );
    std::fs::remove_dir_all(&dir).ok();
}
