//! Invariants of `walkcal odometry` and `walkcal localize` on bad input (issue 5): a profile
//! without the odometry table a condition needs, a profile without the requested mode, a
//! malformed field file, a bad trajectory or plan: one sentence naming what is missing or
//! wrong, exit code 2, and the profile left as it was. A team: each robot samples into its own
//! profile (profiles/<robot id>-<surface>.toml) with its own log, and answers for itself in
//! the JSON; a robot whose profile is missing is refused before any robot walks.

use crate::common::{assert_refused, scratch, walkcal};

const PROFILE: &str = r#"format_version = 1
surface = "hard"
robot_id = "sim-ers7"
created = "2026-12-12T12:00:00Z"

[modes.forward]
unit = "m/s"
v_max = 0.3

[[modes.forward.sets]]
v_lo = 0.0
v_hi = 0.3

[modes.forward.sets.params]
hf_mm = 88.0
hb_mm = 92.0
hdf_mm = 9.0
hdb_mm = 9.0
fso_mm = 5.0
bso_mm = 5.0
ffo_mm = 5.0
bfo_mm = -5.0
"#;

#[test]
fn bad_input_is_one_sentence_and_exit_2() {
    let dir = scratch("odo-bad");
    std::fs::write(dir.join("p.toml"), PROFILE).unwrap();
    std::fs::write(dir.join("field.toml"), "length_m = 6.0\nwidth_m = = 4.0\n").unwrap();
    let cases: [(&[&str], &str); 6] = [
        (
            &["localize", "--profile", "p.toml", "--trajectory", "linear"],
            "no odometry table of the default walk for forward walking",
        ),
        (
            &["localize", "--profile", "p.toml", "--trajectory", "lateral"],
            "no lateral walk",
        ),
        (
            &["localize", "--profile", "p.toml", "--field", "field.toml"],
            "field field.toml, line 2",
        ),
        (
            &["localize", "--profile", "p.toml", "--trajectory", "zigzag"],
            "--trajectory zigzag",
        ),
        (
            &["odometry", "--profile", "p.toml", "--mode", "rotational"],
            "no rotational walk",
        ),
        (
            &["odometry", "--profile", "p.toml", "--speeds", "1"],
            "--speeds 1",
        ),
    ];
    for (args, needle) in cases {
        assert_refused(&walkcal(args, &dir), &format!("{args:?}"), needle);
    }
    assert_eq!(
        std::fs::read_to_string(dir.join("p.toml")).unwrap(),
        PROFILE
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_team_samples_each_robot_into_its_own_profile() {
    let dir = scratch("odo-team");
    std::fs::create_dir_all(dir.join("profiles")).unwrap();
    let ids = ["sim-weak-left-hind", "sim-worn-knees"];
    std::fs::write(dir.join(format!("profiles/{}-hard.toml", ids[0])), PROFILE).unwrap();
    let team = [
        "odometry",
        "--robot",
        "sim:weak-left-hind",
        "--robot",
        "sim:worn-knees",
        "--speeds",
        "2",
        "--repeats",
        "2",
        "--json",
    ];
    // The second robot has no profile yet: refused before either walks, no log written.
    let out = walkcal(&team, &dir);
    assert_refused(
        &out,
        "a team robot without a profile",
        "sim-worn-knees-hard.toml",
    );
    assert!(!dir.join("logs").exists());
    std::fs::write(dir.join(format!("profiles/{}-hard.toml", ids[1])), PROFILE).unwrap();
    let v = crate::common::stdout_json(&walkcal(&team, &dir));
    let robots = v["robots"].as_array().expect("one object per robot");
    assert_eq!(v["summary"]["finished"], 2, "{v}");
    for (r, id) in robots.iter().zip(ids) {
        assert_eq!(r["robot_id"], id);
        assert_eq!(r["table"].as_array().unwrap().len(), 2, "{r}");
        assert!(r["log"].as_str().unwrap().contains(id));
        let p = walkcal_core::profile::Profile::load(&dir.join(format!("profiles/{id}-hard.toml")))
            .unwrap();
        assert!(
            p.modes["forward"].odometry.is_some(),
            "{id}: no table written"
        );
    }
    // The two robots walk differently: their tables differ.
    assert_ne!(robots[0]["table"], robots[1]["table"]);
}
