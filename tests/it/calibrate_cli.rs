//! Invariants of `walkcal calibrate` (issue 3): bad input (unknown mode, --sets out of 1..6,
//! a budget <= 0, an unwritable profile path, an existing profile without --force, a pool log
//! that cannot be read) is refused
//! with a one-sentence error and exit code 2 before anything is written; a quick run writes a
//! valid profile and a JSON-lines log, and prints the documented JSON keys; the default
//! profile is one file per robot and surface. Several robots at once: each gets its own log
//! (named by its id) and answers for itself in the JSON; two robots with the same id, or one
//! --profile or --log for several robots, are refused before anything is written.

use crate::common::{assert_refused, files_under, scratch, walkcal};

/// Each of `cases` (arguments, what its error names) is refused and writes nothing in `dir`.
fn refused_writing_nothing(dir: &std::path::Path, cases: &[(&[&str], &str)]) {
    for (args, needle) in cases {
        assert_refused(&walkcal(args, dir), &format!("{args:?}"), needle);
        assert!(
            files_under(dir).is_empty(),
            "{args:?} wrote {:?}",
            files_under(dir)
        );
    }
}

#[test]
fn bad_input_is_refused_before_anything_is_written() {
    let dir = scratch("calib-bad");
    let cases: [(&[&str], &str); 6] = [
        (
            &["calibrate", "--mode", "diagonal", "--quick"],
            "unknown walk mode",
        ),
        (
            &["calibrate", "--pool-from", "nope.jsonl", "--quick"],
            "nope.jsonl",
        ),
        (&["calibrate", "--sets", "7", "--quick"], "--sets 7"),
        (&["calibrate", "--sets", "0", "--quick"], "--sets 0"),
        (
            &["calibrate", "--budget-minutes", "0", "--quick"],
            "--budget-minutes",
        ),
        (
            &["calibrate", "--profile", "/proc/walkcal/p.toml", "--quick"],
            "--profile",
        ),
    ];
    refused_writing_nothing(&dir, &cases);
    // An existing profile is not overwritten without --force.
    std::fs::write(dir.join("mine.toml"), "keep me").unwrap();
    let out = walkcal(&["calibrate", "--profile", "mine.toml", "--quick"], &dir);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        std::fs::read_to_string(dir.join("mine.toml")).unwrap(),
        "keep me"
    );
    assert_eq!(files_under(&dir).len(), 1);
    std::fs::remove_dir_all(&dir).ok();
}

/// The default profile is the robot's on the surface, `profiles/<robot id>-<surface>.toml`,
/// every mode in one file: a mode calibrated there is refused a second time without --force
/// (the file unchanged), so a team's robots and modes never overwrite each other.
#[test]
fn the_default_profile_is_one_file_per_robot_and_surface() {
    // The reference session ran with the default paths, and says it saved there.
    let r = crate::common::reference();
    assert_eq!(r.profile, "profiles/sim-ers7-hard.toml");
    let path = r.dir.join(&r.profile);
    let first = std::fs::read_to_string(&path).unwrap();
    let p = walkcal_core::profile::Profile::load(&path).unwrap();
    assert_eq!(p.robot_id, "sim-ers7");
    assert!(p.modes.contains_key("rotational"));
    let again = walkcal(&crate::common::REFERENCE_ARGS, &r.dir);
    assert_refused(&again, "a second rotational run", "already exists");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), first);
}

#[test]
fn a_team_of_robots_each_gets_its_own_log_and_answers_for_itself() {
    let dir = scratch("calib-team");
    // Refused before any robot walks, nothing written.
    let cases: [(&[&str], &str); 4] = [
        (
            &["calibrate", "--robot", "sim", "--robot", "sim", "--quick"],
            "both answer as robot sim-ers7",
        ),
        (&["calibrate", "--pool", "--quick"], "--pool pools a team"),
        (
            &[
                "calibrate",
                "--robot",
                "sim",
                "--robot",
                "sim:worn-knees",
                "--profile",
                "p.toml",
                "--quick",
            ],
            "--profile names one file",
        ),
        (
            &[
                "calibrate",
                "--robot",
                "sim",
                "--robot",
                "sim:worn-knees",
                "--log",
                "l.jsonl",
                "--quick",
            ],
            "--log names one file",
        ),
    ];
    refused_writing_nothing(&dir, &cases);
    // Two variants at once, each stopped by its one-minute budget: two logs, each naming its
    // robot, and one JSON object per robot saying why it has no profile.
    let out = walkcal(
        &[
            "calibrate",
            "--robot",
            "sim:weak-left-hind",
            "--robot",
            "sim:worn-knees",
            "--quick",
            "--budget-minutes",
            "1",
            "--json",
        ],
        &dir,
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("2 of 2 robots did not finish"), "{err}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON on stdout");
    assert_eq!(v["summary"]["robots"], 2);
    assert_eq!(v["summary"]["failed"], 2);
    let robots = v["robots"].as_array().unwrap();
    for (r, id) in robots.iter().zip(["sim-weak-left-hind", "sim-worn-knees"]) {
        assert_eq!(r["robot_id"], id, "{r}");
        assert!(r["error"].as_str().unwrap().contains("budget"), "{r}");
        let log = dir.join(r["log"].as_str().unwrap());
        assert!(log.to_str().unwrap().contains(id));
        let read = walkcal_core::session::log::read_log(&log, false).unwrap();
        assert_eq!(read.header.robot, id.replacen("sim-", "sim:", 1));
        assert!(
            read.records
                .iter()
                .any(|r| matches!(r.event, walkcal_core::event::Event::RunAborted { .. }))
        );
    }
    // The team's logs replay together: one summary per robot.
    let logs: Vec<&str> = robots.iter().map(|r| r["log"].as_str().unwrap()).collect();
    let mut args = vec!["replay", "--summary", "--json"];
    args.extend(&logs);
    let v = crate::common::stdout_json(&walkcal(&args, &dir));
    let each = v.as_array().expect("an array, one per log");
    assert_eq!(each.len(), 2);
    for (s, log) in each.iter().zip(&logs) {
        assert_eq!(s["log"], *log);
        assert_eq!(s["ended"], "aborted", "{s}");
    }
    let mut args = vec!["replay"];
    args.extend(&logs);
    assert_refused(
        &walkcal(&args, &dir),
        "two logs in the TUI",
        "shows one log",
    );
}
