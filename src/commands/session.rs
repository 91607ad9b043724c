//! `walkcal resume` and `walkcal replay`, and the log file a calibration writes.

use super::{check_writable_dir, print_json};
use std::path::{Path, PathBuf};
use walkcal_core::calibrate::CalibrationResult;
use walkcal_core::gait::WalkMode;
use walkcal_core::session::log::read_log;
use walkcal_core::session::state::SessionState;

/// Creates a new log (see [`walkcal_core::session::log::create_log`]), checking its folder first.
pub fn create_log(
    explicit: Option<&str>,
    surface: &str,
    mode: WalkMode,
) -> Result<(PathBuf, std::fs::File), String> {
    let probe = explicit.map_or_else(|| PathBuf::from("logs/x.jsonl"), PathBuf::from);
    if !probe.exists() {
        check_writable_dir(&probe, "--log")?;
    }
    walkcal_core::session::log::create_log(Path::new("."), explicit, surface, mode)
        .map_err(|e| e.to_string())
}

/// Prints what `calibrate` and `resume` print at the end.
pub fn print_result(
    result: &CalibrationResult,
    surface: &str,
    profile: &str,
    log: &Path,
    json: bool,
) -> Result<(), String> {
    if json {
        let mut v = serde_json::to_value(result).map_err(|e| e.to_string())?;
        v["profile"] = serde_json::json!(profile);
        v["log"] = serde_json::json!(log.display().to_string());
        return print_json(&v);
    }
    let mode = result.mode;
    let u = mode.unit();
    let verdict = if walkcal_core::calibrate::confirm::has_label(&result.best_label, "default") {
        "no set beat the default set: the default set is handed back".to_string()
    } else {
        format!("{:+.0} %", 100.0 * result.improvement)
    };
    let state = walkcal_core::calibrate::measurer::describe_state_in_parens(
        result.best_speed_battery_frac,
        result.best_speed_motor_temperature_c,
    );
    println!(
        "{} on {}: {:.3} -> {:.3} +- {:.3} {u} confirmed{state} ({verdict}; the {} set), {} measurements, {:.1} robot min ({} falls, {:.1} min of it; {} stumbles caught by the fall guard), {:.0} s wall; profile {}",
        mode,
        surface,
        result.initial_speed,
        result.best_speed,
        result.best_speed_ci95,
        result.best_label,
        result.evaluations,
        result.robot_seconds / 60.0,
        result.falls,
        result.fall_robot_seconds / 60.0,
        result.stumbles,
        result.wall_seconds,
        profile
    );
    if let Some(w) = &result.best_speed_two_ways {
        println!(
            "  the set walked two ways at the top request: {}: a match may see the slower way",
            w.describe(u)
        );
    }
    let r = &result.response;
    let top_state = match walkcal_core::calibrate::measurer::describe_state(
        result.v_max_battery_frac,
        result.v_max_motor_temperature_c,
    ) {
        s if s.is_empty() => s,
        s => format!(", {s}"),
    };
    println!(
        "response: top speed {:.3} {u} ({}{top_state}), rms error {:.3} {u}, largest jump {:.3} {u} ({})",
        result.v_max,
        if result.sets.last().map(|s| s.params) == Some(result.best_params) {
            "stage 1's set"
        } else {
            "the top interval's own set"
        },
        r.rms_error,
        r.max_jump,
        if r.promise_met {
            format!("within the {:.3} {u} promised", r.jump_limit)
        } else {
            format!("promise of {:.3} {u} not met", r.jump_limit)
        }
    );
    for why in &r.promise_broken {
        println!("  {why}");
    }
    Ok(())
}

/// `walkcal resume LOG`: carries an interrupted calibration on where its log ends.
pub fn resume(log_path: &Path, force: bool, json: bool) -> Result<(), String> {
    use walkcal_core::session::resume::Resumable;
    let session = Resumable::read(log_path, force).map_err(|e| e.to_string())?;
    for w in &session.warnings {
        eprintln!("walkcal: warning: {w}");
    }
    let header = session.header.clone();
    // Only a simulated robot can be rebuilt as it was: a robot behind a link has moved on
    // (said before a link's opener would ask for its token).
    if walkcal_sim::variant::Variant::from_robot_spec(&header.robot).is_none() {
        return Err(
            walkcal_core::session::resume::ResumeError::NotRebuildable(header.robot).to_string(),
        );
    }
    let opener = walkcal::open::opener(
        &header.robot,
        None,
        &header.surface,
        walkcal::open::stderr_news(),
    )
    .map_err(|e| e.to_string())?;
    let (mut robot, spacing) = session.open(opener.as_ref()).map_err(|e| e.to_string())?;
    let mut progress = super::calibrate::StderrProgress::new(header.mode);
    let outcome = session.run(
        robot.as_mut(),
        spacing,
        &mut walkcal_core::session::NullSink,
        &mut progress,
    );
    progress.finish();
    let (result, diverged) = outcome.map_err(|e| e.to_string())?;
    if let Some(d) = diverged {
        eprintln!("walkcal: warning: {d}; the result is that of the new run");
    }
    print_result(
        &result,
        &header.surface.name,
        &header.profile,
        log_path,
        json,
    )
}

/// `walkcal replay LOG... --summary`: what each session did, from its log alone (several logs:
/// a team's, or one robot's modes; as JSON an array of the one-log objects, each with its
/// `log`).
pub fn replay_summary(log_paths: &[PathBuf], skip_bad: bool, json: bool) -> Result<(), String> {
    let mut texts = Vec::new();
    let mut values = Vec::new();
    for p in log_paths {
        let (v, text) = summary_of(p, skip_bad)?;
        values.push(v);
        texts.push(text);
    }
    match (json, log_paths.len()) {
        (true, 1) => print_json(&values[0]),
        (true, _) => {
            for (v, p) in values.iter_mut().zip(log_paths) {
                v["log"] = serde_json::json!(p.display().to_string());
            }
            print_json(&values)
        }
        (false, _) => {
            println!("{}", texts.join("\n\n"));
            Ok(())
        }
    }
}

/// One log's summary: the JSON `replay --summary --json` prints and the text it prints.
fn summary_of(log_path: &Path, skip_bad: bool) -> Result<(serde_json::Value, String), String> {
    use std::fmt::Write;
    let log = read_log(log_path, skip_bad).map_err(|e| e.to_string())?;
    for w in &log.warnings {
        eprintln!("walkcal: warning: {w}");
    }
    let mut state = SessionState::new();
    for r in &log.records {
        state.apply(r.robot_s, &r.event);
    }
    let summary = state.summary();
    let h = &log.header;
    let mut v = serde_json::to_value(&summary).map_err(|e| e.to_string())?;
    v["skipped_lines"] = serde_json::json!(log.bad_lines.len());
    v["command"] = serde_json::json!(h.command);
    let job = match h.command.as_str() {
        "calibrate" => "calibration",
        "odometry" => "odometry sampling",
        "localize" => "localization",
        other => other,
    };
    let mut t = String::new();
    let _ = writeln!(
        t,
        "{} {job} on {} (robot {}, seed {}), started {}",
        h.mode, h.surface.name, h.robot, h.seed, h.created
    );
    for s in &summary.stages {
        let _ = writeln!(
            t,
            "  {:<9} {:<28} {:>4} measurements {:>6.1} robot min  best {}  ({})",
            format!("{:?}", s.stage),
            s.detail,
            s.evaluations,
            s.robot_seconds / 60.0,
            s.best_speed
                .map_or_else(|| "-".to_string(), |v| format!("{v:.3} {}", h.mode.unit())),
            s.reason.as_deref().unwrap_or("unfinished")
        );
    }
    for n in &state.notes {
        let _ = writeln!(t, "  note {n}");
    }
    let _ = write!(
        t,
        "  {} measurements, {:.1} robot min, best speed {}, profile {}, {:?}",
        summary.evaluations,
        summary.robot_seconds / 60.0,
        summary
            .best_speed
            .map_or_else(|| "-".to_string(), |v| format!("{v:.3} {}", h.mode.unit())),
        summary.profile.as_deref().unwrap_or("none"),
        summary.ended
    );
    Ok((v, t))
}

/// `walkcal bench replay LOG`: wall time and peak memory of reading a log and folding it.
pub fn bench_replay(log_path: &Path, json: bool) -> Result<(), String> {
    let t0 = std::time::Instant::now();
    let log = read_log(log_path, false).map_err(|e| e.to_string())?;
    let read_s = t0.elapsed().as_secs_f64();
    let mut state = SessionState::new();
    for r in &log.records {
        state.apply(r.robot_s, &r.event);
    }
    let total_s = t0.elapsed().as_secs_f64();
    let summary = state.summary();
    let bytes = std::fs::metadata(log_path).map(|m| m.len()).unwrap_or(0);
    let report = serde_json::json!({
        "log": log_path.display().to_string(),
        "bytes": bytes,
        "events": log.records.len(),
        "session_robot_minutes": state.robot_s / 60.0,
        "evaluations": summary.evaluations,
        "read_seconds": read_s,
        "total_seconds": total_s,
        "peak_rss_mb": peak_rss_mb(),
    });
    if json {
        return print_json(&report);
    }
    println!(
        "{}: {} events, {:.1} MB, session of {:.1} robot min: read {:.3} s, read and folded {:.3} s, peak memory {}",
        log_path.display(),
        log.records.len(),
        bytes as f64 / 1e6,
        state.robot_s / 60.0,
        read_s,
        total_s,
        peak_rss_mb().map_or("unknown".into(), |m| format!("{m:.1} MB"))
    );
    Ok(())
}

/// Peak resident memory of this process (Linux: VmHWM), MB.
fn peak_rss_mb() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// `walkcal bench tui LOG`: render time of each screen at 160 x 50 with the log's data.
pub fn bench_tui(log_path: &Path, frames: u32, json: bool) -> Result<(), String> {
    use walkcal_tui::app::App;
    if !(1..=100_000).contains(&frames) {
        return Err(format!("--frames {frames} is outside 1..=100000"));
    }
    let log = read_log(log_path, false).map_err(|e| e.to_string())?;
    let mut app = App::new(std::env::temp_dir());
    app.header = Some(log.header.clone());
    for r in &log.records {
        app.session.apply(r.robot_s, &r.event);
    }
    let rows: Vec<serde_json::Value> = walkcal_tui::frame_times(&mut app, frames)
        .into_iter()
        .map(|r| {
            serde_json::json!({
                "screen": r.screen, "mean_ms": r.mean_ms, "p99_ms": r.p99_ms, "max_ms": r.max_ms,
            })
        })
        .collect();
    let report = serde_json::json!({
        "log": log_path.display().to_string(),
        "events": log.records.len(),
        "intervals_on_chart": app.session.intervals.len(),
        "annealing_steps": app.session.trace.len(),
        "size": "160x50",
        "screens": rows,
    });
    if json {
        return print_json(&report);
    }
    println!(
        "{} events ({} intervals, {} annealing steps) at 160 x 50:",
        log.records.len(),
        app.session.intervals.len(),
        app.session.trace.len()
    );
    for r in &rows {
        println!(
            "  {:<10} mean {:.3} ms  p99 {:.3} ms  max {:.3} ms",
            r["screen"].as_str().unwrap_or(""),
            r["mean_ms"].as_f64().unwrap_or(0.0),
            r["p99_ms"].as_f64().unwrap_or(0.0),
            r["max_ms"].as_f64().unwrap_or(0.0)
        );
    }
    Ok(())
}

/// `walkcal report LOG... [-o FILE] [--csv DIR] [--force]`: the HTML report (and CSV files) of
/// the logs. A log read only in part is reported as far as it goes, and what could not be read
/// is said on stderr and in the report; no log readable at all is an error, and nothing is
/// written.
pub fn report(
    logs: &[String],
    output: Option<&str>,
    csv: Option<&str>,
    force: bool,
) -> Result<(), String> {
    let paths: Vec<PathBuf> = logs.iter().map(PathBuf::from).collect();
    let read = walkcal_report::read_logs(&paths);
    if let Some(bad) = read
        .iter()
        .find(|l| matches!(l.content, walkcal_report::read::Content::Unreadable))
        .filter(|_| {
            read.iter()
                .all(|l| matches!(l.content, walkcal_report::read::Content::Unreadable))
        })
    {
        return Err(bad.problems.join("; "));
    }
    let html = output.map_or_else(|| walkcal_report::default_path(&paths), PathBuf::from);
    check_writable_dir(&html, "-o")?;
    if let Some(dir) = csv {
        check_writable_dir(&Path::new(dir).join("x.csv"), "--csv")?;
    }
    let written = walkcal_report::write(&read, &html, csv.map(Path::new), force)
        .map_err(|e| e.to_string())?;
    for l in &read {
        for p in &l.problems {
            eprintln!("walkcal: warning: {p}");
        }
    }
    println!("report written to {}", written.html.display());
    if let Some(dir) = csv {
        println!("{} CSV files written to {dir}", written.csv.len());
    }
    Ok(())
}
