//! Invariants of session logs, replay and resume (issue 4), on the real binary:
//! - the summary replayed from a finished quick calibration's log says what the live run's
//!   JSON says (evaluations, best speed, robot time, profile) and that it finished;
//! - a `walkcal calibrate` killed with SIGKILL at a seeded random point of its first half,
//!   and the `walkcal resume` of it killed again at one of its second half, each leave a log
//!   that reads back up to its last complete line, and `walkcal resume` on it then reaches
//!   exactly the result and the profile of the same run done without interruption (same
//!   seed), appending to the same log, whose replay then says it finished after two resumes;
//! - a finished session is not resumed.

use crate::common::{assert_refused, scratch, stdout_json, walkcal};
use rand::{RngExt, SeedableRng};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The kill runs are the reference session ([`crate::common::reference`]: the rotational
/// walk's quick protocol with one set, about 9 robot minutes; resuming does not depend on the
/// mode), each with a log and a profile of its own.
fn run_args<'a>(log: &'a str, profile: &'a str) -> Vec<&'a str> {
    let mut a = crate::common::REFERENCE_ARGS.to_vec();
    a.extend(["--log", log, "--profile", profile]);
    a
}

fn line_count(p: &Path) -> usize {
    std::fs::read(p)
        .map(|b| b.iter().filter(|c| **c == b'\n').count())
        .unwrap_or(0)
}

/// A profile's TOML without its creation time.
fn profile_body(p: &Path) -> String {
    std::fs::read_to_string(p)
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("created"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// The result keys that must agree between two runs of the same session.
fn same_result(a: &serde_json::Value, b: &serde_json::Value, what: &str) {
    for key in [
        "initial_speed",
        "best_speed",
        "improvement",
        "best_params",
        "evaluations",
        "robot_seconds",
        "sets",
        "response",
        "budget_exhausted",
    ] {
        assert_eq!(a[key], b[key], "{what}: {key} differs");
    }
}

#[test]
fn replay_summary_matches_the_live_run_and_killed_runs_resume_to_the_same_result() {
    let dir = scratch("resume");
    let reference = crate::common::reference();
    let (live, full_log) = (&reference.json, reference.dir.join(&reference.log));
    let full_lines = line_count(&full_log);
    assert!(full_lines > 50, "a quick session logs many events");

    // Replay says what the live run said.
    let s = stdout_json(&walkcal(
        &["replay", &reference.log, "--summary", "--json"],
        &reference.dir,
    ));
    assert_eq!(s["evaluations"], live["evaluations"]);
    assert_eq!(s["best_speed"], live["best_speed"]);
    assert_eq!(s["robot_seconds"], live["robot_seconds"]);
    assert_eq!(s["profile"], reference.profile.as_str());
    assert_eq!(s["ended"], "finished");
    let stages: Vec<&str> = s["stages"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x["stage"].as_str().unwrap())
        .collect();
    assert_eq!(stages, ["sweep", "maximise", "response", "validate"]);

    // A finished session is not resumed, and its log is left as it was.
    let before = std::fs::read(&full_log).unwrap();
    let out = walkcal(&["resume", &reference.log], &reference.dir);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing to resume"));
    assert_eq!(std::fs::read(&full_log).unwrap(), before);

    // Kill at seeded random points: in the first half of the session, then the resumed run in
    // the second half; the twice-resumed run must still reach the uninterrupted result. (One
    // run killed twice costs two sessions of robot simulation; two runs killed once cost three.)
    let mut rng = rand::rngs::StdRng::seed_from_u64(20261212);
    let points: Vec<usize> = (0..2)
        .map(|k| {
            let lo = 2 + k * (full_lines - 4) / 2;
            let hi = 2 + (k + 1) * (full_lines - 4) / 2;
            rng.random_range(lo..hi)
        })
        .collect();
    let (log, profile) = ("kill.jsonl", "kill.toml");
    kill_at(&dir, run_args(log, profile), log, points[0]);
    kill_at(&dir, vec!["resume", log], log, points[1]);
    assert!(!dir.join(profile).exists(), "killed before the profile");

    let what = format!("killed at lines {points:?}");
    let resumed = stdout_json(&walkcal(&["resume", log, "--json"], &dir));
    same_result(live, &resumed, &what);
    assert_eq!(
        profile_body(&reference.dir.join(&reference.profile)),
        profile_body(&dir.join(profile)),
        "{what}: profiles differ"
    );
    let s = stdout_json(&walkcal(&["replay", log, "--summary", "--json"], &dir));
    assert_eq!(s["ended"], "finished");
    assert_eq!(s["resumed"], 2);
    assert_eq!(s["evaluations"], live["evaluations"]);
    assert_eq!(s["robot_seconds"], live["robot_seconds"]);
    std::fs::remove_dir_all(&dir).ok();
}

/// Runs walkcal with `args` in `dir` and kills it (SIGKILL) once `log` has `kill_at` lines;
/// checks that the log reads back up to its last complete line.
fn kill_at(dir: &Path, args: Vec<&str>, log: &str, kill_at: usize) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_walkcal"))
        .args(&args)
        .current_dir(dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while line_count(&dir.join(log)) < kill_at {
        assert!(
            child.try_wait().unwrap().is_none(),
            "{args:?} ended before line {kill_at}"
        );
        assert!(t0.elapsed() < Duration::from_secs(600));
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let read = walkcal_core::session::log::read_log(&dir.join(log), false)
        .unwrap_or_else(|e| panic!("{args:?} killed at line {kill_at}: {e}"));
    assert!(read.records.len() + 1 >= kill_at - 1);
}

#[test]
fn resume_refuses_bad_logs_with_one_sentence() {
    let dir = scratch("resume-bad");
    std::fs::write(dir.join("junk.jsonl"), "not a log\n").unwrap();
    for (args, needle) in [
        (
            vec!["resume", "missing.jsonl"],
            "cannot read log missing.jsonl",
        ),
        (vec!["resume", "junk.jsonl"], "junk.jsonl line 1"),
        (
            vec!["replay", "junk.jsonl", "--summary"],
            "junk.jsonl line 1",
        ),
    ] {
        assert_refused(&walkcal(&args, &dir), &format!("{args:?}"), needle);
    }
    assert_eq!(
        std::fs::read_to_string(dir.join("junk.jsonl")).unwrap(),
        "not a log\n"
    );
    std::fs::remove_dir_all(&dir).ok();
}
