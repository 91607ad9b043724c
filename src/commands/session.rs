//! `walkcal resume` and `walkcal replay`, and the log file a calibration writes.

use super::{check_writable_dir, print_json};
use std::path::{Path, PathBuf};
use walkcal::calibrate::CalibrationResult;
use walkcal::gait::WalkMode;
use walkcal::session::log::{open_for_append, read_log};
use walkcal::session::resume::ResumeSink;
use walkcal::session::runner::{run_session, sim_robot_for};
use walkcal::session::state::SessionState;
use walkcal::session::{Event, JsonlSink};

/// Creates a new log (see [`walkcal::session::log::create_log`]), checking its folder first.
pub fn create_log(
    explicit: Option<&str>,
    surface: &str,
    mode: WalkMode,
) -> Result<(PathBuf, std::fs::File), String> {
    let probe = explicit.map_or_else(|| PathBuf::from("logs/x.jsonl"), PathBuf::from);
    if !probe.exists() {
        check_writable_dir(&probe, "--log")?;
    }
    walkcal::session::log::create_log(Path::new("."), explicit, surface, mode)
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
    println!(
        "{} on {}: {:.3} -> {:.3} {} ({:+.0} %), {} measurements, {:.1} robot min, {:.0} s wall; response rms {:.3}, max jump {:.3}; profile {}",
        mode,
        surface,
        result.initial_speed,
        result.best_speed,
        mode.unit(),
        100.0 * result.improvement,
        result.evaluations,
        result.robot_seconds / 60.0,
        result.wall_seconds,
        result.response.rms_error,
        result.response.max_jump,
        profile
    );
    Ok(())
}

/// `walkcal resume LOG`: carries an interrupted calibration on where its log ends.
pub fn resume(log_path: &Path, force: bool, json: bool) -> Result<(), String> {
    let log = read_log(log_path, false).map_err(|e| e.to_string())?;
    for w in &log.warnings {
        eprintln!("walkcal: warning: {w}");
    }
    let mut header = log.header.clone();
    let here = env!("CARGO_PKG_VERSION");
    if header.walkcal_version != here {
        return Err(format!(
            "log {} was written by walkcal {}; resuming it needs the same version (this is {here})",
            log_path.display(),
            header.walkcal_version
        ));
    }
    if log
        .records
        .iter()
        .any(|r| matches!(r.event, Event::RunFinished { .. }))
    {
        return Err(format!(
            "log {}: the session finished, there is nothing to resume",
            log_path.display()
        ));
    }
    header.force |= force;
    let profile = Path::new(&header.profile);
    if profile.exists() && !header.force {
        return Err(format!(
            "profile {} already exists (use --force to replace it; the old one is kept as a backup)",
            profile.display()
        ));
    }
    let (mut robot, spacing) = sim_robot_for(&header).map_err(|e| e.to_string())?;
    // The events up to an abort are re-derived; an abort itself is not (it is what resuming
    // is for), and stays in the log.
    let logged: Vec<_> = log
        .lines
        .iter()
        .copied()
        .zip(log.records.iter().cloned())
        .take_while(|(_, r)| !matches!(r.event, Event::RunAborted { .. }))
        .collect();
    let file = open_for_append(log_path, &log)
        .map_err(|e| format!("cannot append to log {}: {e}", log_path.display()))?;
    let mut inner = JsonlSink::append(std::io::BufWriter::new(file));
    let mut sink = ResumeSink::new(&mut inner, logged, log.partial_tail.clone());
    let mut progress = crate::StderrProgress::new(header.mode);
    let outcome = run_session(&header, &mut robot, spacing, &mut sink, &mut progress, None);
    progress.finish();
    let diverged = sink.diverged.clone();
    let result = outcome.map_err(|e| e.to_string())?;
    if let Some(e) = &inner.error {
        return Err(format!(
            "log {} could not be written: {e}",
            log_path.display()
        ));
    }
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

/// `walkcal replay LOG --summary`: what the session did, from its log alone.
pub fn replay_summary(log_path: &Path, skip_bad: bool, json: bool) -> Result<(), String> {
    let log = read_log(log_path, skip_bad).map_err(|e| e.to_string())?;
    for w in &log.warnings {
        eprintln!("walkcal: warning: {w}");
    }
    let mut state = SessionState::new();
    for r in &log.records {
        state.apply(r.robot_s, &r.event);
    }
    let summary = state.summary();
    if json {
        let mut v = serde_json::to_value(&summary).map_err(|e| e.to_string())?;
        v["skipped_lines"] = serde_json::json!(log.skipped);
        return print_json(&v);
    }
    let h = &log.header;
    println!(
        "{} calibration on {} (robot {}, seed {}), started {}",
        h.mode, h.surface.name, h.robot, h.seed, h.created
    );
    for s in &summary.stages {
        println!(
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
    println!(
        "  {} measurements, {:.1} robot min, best speed {}, profile {}, {:?}",
        summary.evaluations,
        summary.robot_seconds / 60.0,
        summary
            .best_speed
            .map_or_else(|| "-".to_string(), |v| format!("{v:.3} {}", h.mode.unit())),
        summary.profile.as_deref().unwrap_or("none"),
        summary.ended
    );
    Ok(())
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
