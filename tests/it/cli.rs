//! Invariants of the command line (issue 2): `walkcal` alone opens the TUI (and, without a terminal, says so); `sim walk --json` prints
//! one JSON object with the documented keys, the same for the same seed apart from wall-clock
//! fields; bad input (unknown surface, malformed surface file, parameter out of range, bad mode,
//! a start battery charge or motor temperature out of range,
//! unknown robot variant, malformed or out-of-range variant file)
//! gives a one-sentence error naming the culprit, exit code 2, and no panic.

use std::process::Command;

fn walkcal(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_walkcal"))
        .args(args)
        .output()
        .expect("binary runs")
}

fn assert_bad(args: &[&str], needle: &str) {
    let out = walkcal(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "one sentence: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(out.stdout.is_empty());
}

#[test]
fn no_arguments_opens_the_tui_or_says_it_needs_a_terminal() {
    // Here stdout is a pipe: the TUI cannot open, and says so in one sentence.
    assert_bad(&[], "needs a terminal");
    let out = walkcal(&["--help"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("Usage"));
}

#[test]
fn sim_walk_json_has_the_documented_keys_and_is_reproducible() {
    let args = [
        "sim",
        "walk",
        "--surface",
        "hard",
        "--mode",
        "forward",
        "--speed",
        "0.2",
        "--seconds",
        "4",
        "--seed",
        "9",
        "--json",
    ];
    let parse = |o: std::process::Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_slice(&o.stdout).expect("stdout is one JSON object")
    };
    let mut a = parse(walkcal(&args));
    let mut b = parse(walkcal(&args));
    for k in [
        "marks_detected",
        "marks_missed",
        "mark_speed_mean",
        "truth_speed_mean",
        "fell",
        "robot_seconds",
        "wall_seconds",
        "realtime_factor",
        "passes",
    ] {
        assert!(a.get(k).is_some(), "missing {k}");
    }
    for v in [&mut a, &mut b] {
        let o = v.as_object_mut().unwrap();
        o.remove("wall_seconds");
        o.remove("realtime_factor");
    }
    assert_eq!(a, b);
}

#[test]
fn bad_input_is_one_sentence_and_exit_code_2() {
    assert_bad(
        &["sim", "walk", "--surface", "lino", "--seconds", "1"],
        "unknown surface `lino`",
    );
    assert_bad(
        &["sim", "walk", "--mode", "sideways", "--seconds", "1"],
        "unknown walk mode",
    );
    let dir = std::env::temp_dir().join(format!("walkcal-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let surf = dir.join("bad_surface.toml");
    std::fs::write(
        &surf,
        "name = \"wax\"\nfriction = 0.2\ncontact_hz = [1, 2]\n",
    )
    .unwrap();
    assert_bad(
        &[
            "sim",
            "walk",
            "--surface",
            surf.to_str().unwrap(),
            "--seconds",
            "1",
        ],
        "line 3",
    );
    let params = dir.join("params.toml");
    std::fs::write(
        &params,
        "hf_mm = 95.0\nhb_mm = 95.0\nhdf_mm = 10.0\nhdb_mm = 10.0\nfso_mm = 5.0\nbso_mm = 5.0\nffo_mm = 99.0\nbfo_mm = 0.0\n",
    )
    .unwrap();
    assert_bad(
        &[
            "sim",
            "walk",
            "--params",
            params.to_str().unwrap(),
            "--seconds",
            "1",
        ],
        "`ffo`",
    );
    assert_bad(
        &["sim", "walk", "--speed", "nan", "--seconds", "1"],
        "--speed",
    );
    assert_bad(&["sim", "walk", "--seconds", "-3"], "--seconds");
    assert_bad(
        &["sim", "walk", "--battery-frac", "1.5", "--seconds", "1"],
        "--battery-frac 1.5 is outside 0..=1",
    );
    assert_bad(
        &[
            "sim",
            "walk",
            "--motor-temperature-c",
            "nan",
            "--seconds",
            "1",
        ],
        "--motor-temperature-c",
    );
    assert_bad(
        &["bench", "judge", "--motor-temperature-c", "99"],
        "--motor-temperature-c 99 is outside 0..=90 C",
    );
    assert_bad(
        &["bench", "judge", "--battery-frac", "1.5"],
        "--battery-frac 1.5 is outside 0..=1",
    );
    assert_bad(
        &["sim", "walk", "--robot", "sim:nope", "--seconds", "1"],
        "unknown robot variant `nope`",
    );
    let variant = dir.join("variant.toml");
    std::fs::write(
        &variant,
        "name = \"tired\"\njoint_strength = [[1.0, 1.0, 1.0]]\n",
    )
    .unwrap();
    let robot = format!("sim:{}", variant.display());
    assert_bad(
        &["sim", "walk", "--robot", &robot, "--seconds", "1"],
        "line 2",
    );
    std::fs::write(
        &variant,
        "name = \"tired\"\nlower_leg_offset_mm = [0.0, 0.0, 0.0, 40.0]\n",
    )
    .unwrap();
    assert_bad(
        &["sim", "walk", "--robot", &robot, "--seconds", "1"],
        "leg offset (mm) = 40",
    );
    std::fs::remove_dir_all(&dir).ok();
}
