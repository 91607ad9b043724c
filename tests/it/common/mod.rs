//! Helpers shared by the tests: run the binary in a scratch folder; a parameter set that tips
//! the simulated robot over.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The reference session: `walkcal calibrate` with [`REFERENCE_ARGS`] (the rotational
/// walk's quick protocol, one set, seed 3) in a folder of its own with the default profile
/// and log paths, run once for the whole test binary (about 9 robot minutes, 45 s of a test
/// build on one core): the default-path test checks where it saved, the resume test resumes
/// copies of it killed on the way, the link test calibrates the same session over TCP. Its
/// folder is left in place (the tests that share it run side by side).
pub struct Reference {
    /// Where it ran.
    pub dir: PathBuf,
    /// The JSON it printed.
    pub json: serde_json::Value,
    /// Its session log, relative to `dir`.
    pub log: String,
    /// Its profile, relative to `dir`.
    pub profile: String,
}

/// The reference session's arguments (see [`Reference`]).
pub const REFERENCE_ARGS: [&str; 9] = [
    "calibrate",
    "--mode",
    "rotational",
    "--quick",
    "--sets",
    "1",
    "--seed",
    "3",
    "--json",
];

/// The reference session ([`Reference`]), run on first use.
pub fn reference() -> &'static Reference {
    static REF: std::sync::OnceLock<Reference> = std::sync::OnceLock::new();
    REF.get_or_init(|| {
        let dir = scratch("reference");
        let json = stdout_json(&walkcal(&REFERENCE_ARGS, &dir));
        // Where the run says it wrote its log and its profile.
        let said = |key: &str| -> String {
            let path = json[key]
                .as_str()
                .unwrap_or_else(|| panic!("no {key}: {json}"));
            assert!(dir.join(path).is_file(), "{key} {path} was not written");
            path.to_string()
        };
        let (log, profile) = (said("log"), said("profile"));
        assert_eq!(
            files_under(&dir.join("logs")),
            vec![dir.join(&log).display().to_string()],
            "one session log"
        );
        Reference {
            dir,
            json,
            log,
            profile,
        }
    })
}

/// Runs walkcal with `args` in `dir`.
pub fn walkcal(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_walkcal"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("binary runs")
}

/// A fresh, empty scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("walkcal-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Every file under `dir`, recursively.
pub fn files_under(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            out.extend(files_under(&p));
        } else {
            out.push(p.display().to_string());
        }
    }
    out.sort();
    out
}

/// The JSON a successful run printed on stdout.
pub fn stdout_json(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "exit {:?}: {}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is JSON")
}

/// Asserts a refusal: exit code 2 and one sentence on stderr containing `needle`.
pub fn assert_refused(out: &Output, what: &str, needle: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{what}: {err}");
    assert!(err.contains(needle), "{what}: {err}");
    assert_eq!(err.trim().lines().count(), 1, "{what}: one sentence: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
}

/// A terminal UI app writing under `root` whose runs open robots as the binary does (`sim`
/// unless the test changes `app.robot`).
pub fn app(root: PathBuf) -> walkcal_tui::app::App {
    let mut app = walkcal_tui::app::App::new(root);
    app.opening = walkcal::open::opening(None);
    app
}

/// Opens scripted fake robots that walk as `script` says, on a line of 11 marks 0.2 m apart.
pub fn fake_opening(script: walkcal_core::robot::fake::Script) -> walkcal_core::robot::Opening {
    fakes(script, false)
}

/// Opens scripted fake robots as [`fake_opening`] does, each answering with an id made from
/// its spec (`fake:a` answers `fake-a`), so that a team's robots have profiles of their own.
pub fn named_fake_opening(
    script: walkcal_core::robot::fake::Script,
) -> walkcal_core::robot::Opening {
    fakes(script, true)
}

fn fakes(script: walkcal_core::robot::fake::Script, named: bool) -> walkcal_core::robot::Opening {
    std::sync::Arc::new(
        move |spec: &str, _: &walkcal_core::venue::surface::Surface, _| {
            Ok(Box::new(walkcal_core::robot::fake::FakeOpener {
                script: script.clone(),
                marks: 11,
                spacing: 0.2,
                id: named.then(|| spec.replace(':', "-")),
            }) as Box<dyn walkcal_core::robot::RobotOpener>)
        },
    )
}
