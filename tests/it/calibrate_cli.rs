//! Invariants of `walkcal calibrate` (issue 3): bad input (unknown mode, --sets out of 1..6,
//! a budget <= 0, an unwritable profile path, an existing profile without --force) is refused
//! with a one-sentence error and exit code 2 before anything is written; a quick run writes a
//! valid profile and a JSON-lines log, and prints the documented JSON keys; the default
//! profile is one file per robot and surface.

use crate::common::{assert_refused, files_under, scratch, walkcal};

#[test]
fn bad_input_is_refused_before_anything_is_written() {
    let dir = scratch("calib-bad");
    let cases: [(&[&str], &str); 5] = [
        (
            &["calibrate", "--mode", "diagonal", "--quick"],
            "unknown walk mode",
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
    for (args, needle) in cases {
        assert_refused(&walkcal(args, &dir), &format!("{args:?}"), needle);
        assert!(
            files_under(&dir).is_empty(),
            "{args:?} wrote {:?}",
            files_under(&dir)
        );
    }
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
    let dir = scratch("calib-default-path");
    let args = [
        "calibrate",
        "--mode",
        "rotational",
        "--sets",
        "1",
        "--quick",
        "--seed",
        "3",
    ];
    let out = walkcal(&args, &dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = dir.join("profiles/sim-ers7-hard.toml");
    let first = std::fs::read_to_string(&path).unwrap();
    let p = walkcal_core::profile::Profile::load(&path).unwrap();
    assert_eq!(p.robot_id, "sim-ers7");
    assert!(p.modes.contains_key("rotational"));
    let again = walkcal(&args, &dir);
    assert_refused(&again, "a second rotational run", "already exists");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), first);
    std::fs::remove_dir_all(&dir).ok();
}
