//! Invariants of the terminal UI (issue 6), on ratatui's TestBackend at 160 x 50:
//! - each screen (home, calibrate, response, the key help, lay marks, odometry, localize,
//!   profiles) draws the same picture from the same seeded data (insta snapshots);
//! - the verification run on the lay-marks screen passes the simulated line;
//! - a scripted list of keys drives the real app with the simulated robot from the home
//!   screen to a saved profile in quick mode, and the screens show the run as it goes;
//! - e-stop is one key and stops the run; quitting while a run goes asks first; the e-stop
//!   latches until released in two steps, and the stopped calibration then goes on to the
//!   profile of a run never stopped;
//! - the response screen's top speed is the confirmed one, and each row names its set;
//! - Lay marks numbers the marks with their state as a character, and keeps each mode's
//!   checklist and report to that mode;
//! - at 80 x 24 every screen is complete (all tabs named, all eight parameter bars whole
//!   inside their box), and a smaller terminal gets a message saying the size needed;
//! - a team of two robots: a robot bar with a line each (80 columns, the one on screen
//!   marked), Enter starts both, `e` e-stops the robot on screen and the other runs on to its
//!   own profile, `<` `>` switch every screen between them, `E` e-stops every robot, and the
//!   screens keep their 24 rows below the bar; the Profiles screen's team view (`t`) lists
//!   every robot's profile of the surface, slowest first, and names the slowest.

use rand::{RngExt, SeedableRng};
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};
use std::time::{Duration, Instant};
use walkcal_core::calibrate::CalibrationOptions;
use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::measure::Rejection;
use walkcal_core::session::log::LogHeader;
use walkcal_core::session::{Event, StageKind};
use walkcal_core::venue::surface::Surface;
use walkcal_tui::app::{App, Confirm, Screen};
use walkcal_tui::ui::render;

fn key(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

fn draw(app: &App) -> String {
    draw_at(app, 160, 50)
}

fn draw_at(app: &App, width: u16, height: u16) -> String {
    let mut term = Terminal::new(TestBackend::new(width, height)).unwrap();
    term.draw(|f| render(f, app)).unwrap();
    let buf = term.backend().buffer().clone();
    let mut out = String::new();
    for y in 0..buf.area.height {
        for x in 0..buf.area.width {
            out.push_str(buf[(x, y)].symbol());
        }
        out.push('\n');
    }
    out
}

fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("walkcal-tui-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// An app fed a seeded, plausible session: a sweep, part of the maximization, and (with
/// `finished`) a response table.
fn seeded_app(finished: bool) -> App {
    let mut app = crate::common::app(scratch("seeded"));
    app.no_color = true;
    let opts = CalibrationOptions::paper(WalkMode::Forward, 2, 5);
    app.header = Some(LogHeader::new(
        "sim",
        Surface::hard(),
        WalkMode::Forward,
        5,
        opts,
        std::path::Path::new("profiles/hard-forward.toml"),
        false,
    ));
    app.screen = Screen::Calibrate;
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let mut t = 0.0;
    let mut p = WalkParams::default();
    let feed = |app: &mut App, t: f64, e: Event| app.session.apply(t, &e);
    feed(
        &mut app,
        t,
        Event::StageStarted {
            stage: StageKind::Sweep,
            mode: WalkMode::Forward,
            detail: "5 points per parameter".into(),
        },
    );
    let mut best = 0.0f64;
    for k in 0..60 {
        if k == 20 {
            feed(
                &mut app,
                t,
                Event::StageStarted {
                    stage: StageKind::Maximize,
                    mode: WalkMode::Forward,
                    detail: "requested 0.3".into(),
                },
            );
        }
        p = p.with(k % 8, p.get(k % 8) + rng.random_range(-1.0..1.0));
        feed(
            &mut app,
            t,
            Event::ParamsSent {
                params: p,
                requested: 0.3,
            },
        );
        let v = 0.24 + 0.001 * k as f64 + rng.random_range(-0.02..0.02);
        for j in 0..4 {
            let dt = 0.2 / (v + rng.random_range(-0.01..0.01));
            let rejected = (j == 0 && k % 7 == 0).then_some(Rejection::MissedMark);
            feed(
                &mut app,
                t + dt,
                Event::Interval {
                    t0_s: t,
                    t1_s: t + dt,
                    speed: if rejected.is_some() {
                        v / 2.0
                    } else {
                        0.2 / dt
                    },
                    rejected,
                },
            );
            t += dt;
        }
        feed(
            &mut app,
            t,
            Event::Measured {
                requested: 0.3,
                value: v,
                used: 3,
                rejected: 1,
                robot_seconds: 4.0,
                fell: false,
                stumbled: false,
                peak_tilt_rad: None,
            },
        );
        if k >= 20 {
            let accepted = v > best - 0.01;
            feed(
                &mut app,
                t,
                Event::OptimizerStep {
                    iteration: (k - 20) as u32,
                    scale: 2.0 * 0.9f64.powi((k - 20) as i32),
                    energy: -best,
                    candidate_energy: -v,
                    accepted,
                },
            );
            if v > best {
                best = v;
                feed(
                    &mut app,
                    t,
                    Event::NewBest {
                        params: p,
                        energy: -v,
                        speed: v,
                    },
                );
            }
        }
    }
    feed(
        &mut app,
        t,
        Event::Note {
            message: "robot fell over".into(),
        },
    );
    if finished {
        for (k, (vl, vu)) in [(0.075, 0.19), (0.19, 0.3)].into_iter().enumerate() {
            feed(
                &mut app,
                t,
                Event::IntervalChosen {
                    index: k,
                    v_l: vl,
                    v_u: vu,
                },
            );
        }
        feed(
            &mut app,
            t,
            Event::StageStarted {
                stage: StageKind::Validate,
                mode: WalkMode::Forward,
                detail: "8 speeds".into(),
            },
        );
        for j in 0..8 {
            let r = 0.075 + (0.3 - 0.075) * j as f64 / 7.0;
            feed(
                &mut app,
                t,
                Event::Measured {
                    requested: r,
                    value: r * 0.95 + rng.random_range(-0.01..0.01),
                    used: 3,
                    rejected: 0,
                    robot_seconds: 8.0,
                    fell: false,
                    stumbled: false,
                    peak_tilt_rad: None,
                },
            );
            t += 8.0;
        }
        app.screen = Screen::Response;
    }
    app
}

/// The Lay marks screen after a verification that missed mark 2 on one pass and found mark 5
/// off its place (crafted timings), two checklist items ticked.
fn lay_app() -> App {
    let mut lay = crate::common::app(scratch("lay"));
    lay.no_color = true;
    lay.on_key(key(KeyCode::Char('5')));
    assert_eq!(lay.screen, Screen::Layout);
    lay.on_key(key(KeyCode::Enter));
    lay.on_key(key(KeyCode::Down));
    lay.on_key(key(KeyCode::Char('x')));
    let out: Vec<f64> = (0..16)
        .filter(|k| *k != 1)
        .map(|k| k as f64 + if k == 4 { 0.35 } else { 0.0 })
        .collect();
    // Walking back, mark 5 (index 4, the 12th met) comes early: it lies past its place.
    let back: Vec<f64> = (0..16)
        .map(|k| 30.0 + k as f64 - if k == 11 { 0.35 } else { 0.0 })
        .collect();
    lay.lay_marks.report = Some(walkcal_core::layout_check::analyze(
        WalkMode::Forward,
        &[(out, true), (back, false)],
        16,
        0.2,
    ));
    lay
}

/// The Localize screen with a seeded session of the three conditions on the linear
/// trajectory, the estimate wandering off the truth and back.
fn loc_app() -> App {
    let mut loc = crate::common::app(scratch("loc"));
    loc.no_color = true;
    loc.on_key(key(KeyCode::Char('7')));
    let runs = ["original", "calibrated_odometry", "calibrated"]
        .iter()
        .enumerate()
        .map(|(c, name)| {
            let amp = 0.3 / (1.0 + c as f64);
            let track: Vec<walkcal_core::localize::TrackPoint> = (0..200)
                .map(|k| {
                    let x = -2.5 + 5.0 * k as f64 / 199.0;
                    let e = amp * (k as f64 / 30.0).sin();
                    walkcal_core::localize::TrackPoint {
                        truth: [x, 0.0, 0.0],
                        estimate: [x + 0.5 * e, e, 0.02],
                        cov_xy: [0.002 + e * e, 0.0, 0.004 + e * e],
                    }
                })
                .collect();
            let errors = walkcal_core::localize::RunErrors {
                position_mm: track
                    .iter()
                    .map(|p| 1000.0 * (p.estimate[0] - p.truth[0]).hypot(p.estimate[1]))
                    .collect(),
                heading_deg: vec![1.1; 200],
                nees: vec![2.0; 200],
                fell: false,
            };
            walkcal_core::localize::RecomputedRun {
                condition: name.to_string(),
                trajectory: "linear".into(),
                seed: 1,
                errors,
                track,
            }
        })
        .collect();
    loc.localize.view = Some(walkcal_tui::ui::localize::LocalizeView {
        path: "logs/loc.jsonl".into(),
        runs,
        field: walkcal_core::localize::Field::default(),
    });
    loc
}

#[test]
fn screens_snapshot() {
    let mut home = crate::common::app(scratch("home"));
    home.no_color = true;
    insta::assert_snapshot!("home", draw(&home));
    home.on_key(key(KeyCode::Char('?')));
    insta::assert_snapshot!("help", draw(&home));
    insta::assert_snapshot!("calibrate", draw(&seeded_app(false)));
    insta::assert_snapshot!("response", draw(&seeded_app(true)));
    let lay = lay_app();
    insta::assert_snapshot!("layout", draw(&lay));

    let mut loc = crate::common::app(scratch("loc"));
    loc.no_color = true;
    loc.on_key(key(KeyCode::Char('7')));
    assert!(draw(&loc).contains("No localization session open"));
    let loc = loc_app();
    insta::assert_snapshot!("localize", draw(&loc));
}

/// The Localize screen reads without color: the estimate is drawn in a marker of its own
/// (dots) beside the true path's braille, a legend names both, and a calibration that made
/// localization worse says so in words, not in the sign of a number alone.
#[test]
fn the_localize_screen_has_a_legend_and_warns_when_calibration_made_it_worse() {
    let mut loc = loc_app();
    for (w, h) in [(80, 24), (160, 50)] {
        let screen = draw_at(&loc, w, h);
        assert!(
            screen.contains("⣿ true path  • EKF estimate  ◯ 2-sigma"),
            "{screen}"
        );
        assert!(
            screen.contains("calibrated walk+odo, linear, seed 1"),
            "{screen}"
        );
        // The estimate's dots are on the field.
        let dots = screen
            .lines()
            .skip(2)
            .map(|l| l.matches('•').count())
            .sum::<usize>();
        assert!(dots > 10, "{screen}");
        assert!(screen.contains("calibrated vs original:"), "{screen}");
        assert!(screen.contains("mean error -67 %"), "{screen}");
        assert!(!screen.contains("WORSE"), "{screen}");
    }
    // The same runs with original and calibrated swapped: calibration now costs accuracy.
    let view = loc.localize.view.as_mut().unwrap();
    for r in &mut view.runs {
        r.condition = match r.condition.as_str() {
            "original" => "calibrated".into(),
            "calibrated" => "original".into(),
            c => c.into(),
        };
    }
    let screen = draw_at(&loc, 160, 50);
    assert!(
        screen.contains("! calibrated is WORSE than the original: mean error +200 %"),
        "{screen}"
    );
}

/// A profile with a forward set and an odometry table of the calibrated walk.
const ODO_PROFILE: &str = r#"format_version = 1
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

[modes.forward.odometry]
robot_seconds = 600.0
model_error = 0.0015

[[modes.forward.odometry.rows]]
requested = 0.05
mean = 0.047
stdev = 0.001
n = 10
yaw_drift_radps = -0.01
yaw_drift_stdev_radps = 0.004

[[modes.forward.odometry.rows]]
requested = 0.15
mean = 0.142
stdev = 0.003
n = 10

[[modes.forward.odometry.rows]]
requested = 0.3
mean = 0.31
stdev = 0.004
n = 10
"#;

#[test]
fn the_odometry_screen_shows_the_profile_table() {
    let dir = scratch("odo");
    std::fs::create_dir_all(dir.join("profiles")).unwrap();
    std::fs::write(dir.join("profiles/hard-all.toml"), ODO_PROFILE).unwrap();
    let mut app = crate::common::app(dir);
    app.no_color = true;
    app.on_key(key(KeyCode::Char('6')));
    assert_eq!(app.screen, Screen::Odometry);
    insta::assert_snapshot!("odometry", draw(&app));
    // The default walk has no table: the screen says how to make one.
    app.on_key(key(KeyCode::Char('w')));
    assert!(draw(&app).contains("No odometry table of the default walk"));
    app.on_key(key(KeyCode::Right));
    assert!(draw(&app).contains("lateral"));
}

#[test]
fn a_tui_odometry_session_is_the_odometry_job_and_replays_as_one_that_finished() {
    use std::sync::Arc;
    use walkcal_core::robot::fake::{Script, Walked};
    let dir = scratch("odo-job");
    std::fs::create_dir_all(dir.join("profiles")).unwrap();
    std::fs::write(dir.join("profiles/hard-all.toml"), ODO_PROFILE).unwrap();
    let mut app = crate::common::app(dir.clone());
    // A scripted robot that walks 0.9 of every request: no physics, so the whole plan takes
    // a moment.
    let script: Script = Arc::new(|_: &WalkParams, v| Walked::at(0.9 * v));
    app.opening = crate::common::fake_opening(script);
    app.home.setup.pace = walkcal_tui::app::PACES
        .iter()
        .position(|p| *p == 0)
        .unwrap();
    app.on_key(key(KeyCode::Char('6')));
    // The quick plan: 6 speeds x 3.
    app.on_key(key(KeyCode::Char('O')));
    assert!(app.running(), "{:?}", app.error);
    pump(&mut app, Duration::from_secs(120), &|_| false);
    let log = dir.join(app.log_path.clone().expect("a log"));
    // The table the job wrote: 6 speeds, each walked at 0.9 of its request.
    let profile =
        walkcal_core::profile::Profile::load(&dir.join("profiles/hard-all.toml")).unwrap();
    let table = profile.modes["forward"].odometry.clone().unwrap();
    assert_eq!(table.rows.len(), 6);
    for r in &table.rows {
        assert!((r.mean - 0.9 * r.requested).abs() < 1e-6, "{r:?}");
    }
    let out = crate::common::walkcal(
        &["replay", "--summary", "--json", log.to_str().unwrap()],
        &dir,
    );
    let v = crate::common::stdout_json(&out);
    assert_eq!(v["command"], "odometry", "{v}");
    assert_eq!(v["ended"], "finished", "{v}");
    assert_eq!(
        v["profile"],
        dir.join("profiles/hard-all.toml").display().to_string()
    );
}

#[test]
fn the_localize_screen_runs_the_localization_job_and_shows_its_log() {
    use std::sync::Arc;
    use walkcal_core::robot::fake::{Script, Walked};
    let dir = scratch("loc-job");
    std::fs::create_dir_all(dir.join("profiles")).unwrap();
    std::fs::write(
        dir.join("profiles/hard-forward.toml"),
        include_str!("data/forward-odometry.toml"),
    )
    .unwrap();
    let mut app = crate::common::app(dir.clone());
    // A scripted robot (it walks its velocity commands exactly and knows its pose): no physics.
    let script: Script = Arc::new(|_: &WalkParams, v| Walked::at(v));
    app.opening = crate::common::fake_opening(script);
    app.home.setup.pace = walkcal_tui::app::PACES
        .iter()
        .position(|p| *p == 0)
        .unwrap();
    app.on_key(key(KeyCode::Char('7')));
    assert_eq!(app.screen, Screen::Localize);
    app.on_key(key(KeyCode::Char('r')));
    assert!(app.running(), "{:?}", app.error);
    assert!(draw(&app).contains("Localizing:"), "{}", draw(&app));
    pump(&mut app, Duration::from_secs(120), &|_| false);
    assert!(app.error.is_none(), "{:?}", app.error);
    // A forward-only profile: the straight line under the three conditions, one seed each,
    // recomputed from the job's log with their tracks.
    let view = app.localize.view.as_ref().expect("the job's log is open");
    assert_eq!(view.runs.len(), 3);
    assert!(view.runs.iter().all(|r| !r.track.is_empty()));
    let log = dir.join(app.log_path.clone().expect("a log"));
    let v = crate::common::stdout_json(&crate::common::walkcal(
        &["replay", "--summary", "--json", log.to_str().unwrap()],
        &dir,
    ));
    assert_eq!(v["command"], "localize", "{v}");
    assert_eq!(v["ended"], "finished", "{v}");
    // The CLI reads the same log back to the same table.
    let again = crate::common::stdout_json(&crate::common::walkcal(
        &["localize", "--from-log", log.to_str().unwrap(), "--json"],
        &dir,
    ));
    assert_eq!(again["conditions"]["original"]["runs"], 1, "{again}");
    // `walkcal replay` of it opens the Localize screen on the same runs.
    let mut replayed = crate::common::app(dir.clone());
    let read = walkcal_core::session::log::read_log(&log, false).unwrap();
    replayed.open_replay(read, log.to_str().unwrap());
    assert_eq!(replayed.screen, Screen::Localize);
    let shown = replayed.localize.view.as_ref().expect("the log's runs");
    assert_eq!(shown.runs.len(), view.runs.len());
    assert!(draw(&replayed).contains("original"));
}

#[test]
fn the_verification_run_passes_the_simulated_line() {
    let mut app = crate::common::app(scratch("verify"));
    app.on_key(key(KeyCode::Char('5')));
    app.on_key(key(KeyCode::Char('v')));
    assert!(app.lay_marks.checking && app.running());
    assert!(draw(&app).contains("Verification run"));
    let t0 = Instant::now();
    while app.lay_marks.checking && t0.elapsed() < Duration::from_secs(300) {
        app.drain_worker();
        std::thread::sleep(Duration::from_millis(20));
    }
    let r = app.lay_marks.report.as_ref().expect("a report");
    assert!(r.ok, "{:?}", r.problems);
    assert!(
        app.lay_marks.marks_seen >= 16,
        "{}",
        app.lay_marks.marks_seen
    );
    assert!(draw(&app).contains("LAYOUT GOOD"));
    app.on_key(key(KeyCode::Char('1')));
    assert!(draw(&app).contains("Layout checked. Next: press Enter"));
}

#[test]
fn keys_switch_screens_and_the_home_form_changes() {
    let mut app = crate::common::app(scratch("keys"));
    app.on_key(key(KeyCode::Tab));
    assert_eq!(app.screen, Screen::Calibrate);
    app.on_key(key(KeyCode::Char('3')));
    assert_eq!(app.screen, Screen::Response);
    app.on_key(key(KeyCode::BackTab));
    app.on_key(key(KeyCode::BackTab));
    assert_eq!(app.screen, Screen::Home);
    app.on_key(key(KeyCode::Right)); // surface: hard -> carpet
    assert!(draw(&app).contains("< carpet >"));
    app.on_key(key(KeyCode::Down));
    app.on_key(key(KeyCode::Right)); // mode: forward -> lateral
    assert_eq!(app.home.setup.mode, WalkMode::Lateral);
    // One profile per robot and surface, every mode in it.
    assert_eq!(
        app.home.profile_path(Some("sim-ers7")),
        "profiles/sim-ers7-carpet.toml"
    );
    app.on_key(key(KeyCode::Char('q')));
    assert!(app.quit, "q quits at once when nothing runs");
}

/// Drains the worker until the run ends (or `until` holds), drawing as the UI would.
fn pump(app: &mut App, limit: Duration, until: &dyn Fn(&App) -> bool) -> Vec<String> {
    let t0 = Instant::now();
    let mut frames = Vec::new();
    while app.running() && !until(app) {
        assert!(t0.elapsed() < limit, "the run did not end in {limit:?}");
        if app.drain_worker() == 0 {
            std::thread::sleep(Duration::from_millis(20));
        }
        if frames.len() < 2000 {
            frames.push(draw(app));
        }
    }
    frames
}

#[test]
fn scripted_session_from_home_to_a_saved_profile() {
    let root = scratch("script");
    let mut app = crate::common::app(root.clone());
    // Home: the rotational walk (its star's lines pass quickly), one set, quick protocol (the
    // default), then start.
    for k in [
        KeyCode::Down,
        KeyCode::Right,
        KeyCode::Right, // forward -> lateral -> rotational
        KeyCode::Down,
        KeyCode::Left, // sets 2 -> 1
        KeyCode::Enter,
    ] {
        app.on_key(key(k));
    }
    assert!(app.running(), "{:?}", app.error);
    assert_eq!(app.screen, Screen::Calibrate);
    let frames = pump(&mut app, Duration::from_secs(600), &|_| false);
    assert!(app.error.is_none(), "{:?}", app.error);
    assert_eq!(app.screen, Screen::Response);
    let result = app.result.clone().expect("a result");
    assert_eq!(result.sets.len(), 1);
    // The profile was saved, and the response screen says so.
    let profile = root.join("profiles/sim-ers7-hard.toml");
    walkcal_core::profile::Profile::load(&profile).unwrap();
    let last = draw(&app);
    assert!(last.contains("profile saved"), "{last}");
    assert!(last.contains("rms error"));
    // The speed chart filled in while the run went (frames show measurements arriving).
    assert!(frames.iter().any(|f| f.contains("Stage 0 sweep")));
    assert!(frames.iter().any(|f| f.contains("Stage 1 top speed")));
    // The session log is complete and replays to the same evaluations.
    let log =
        walkcal_core::session::log::read_log(&root.join(app.log_path.clone().unwrap()), false)
            .unwrap();
    let mut st = walkcal_core::session::state::SessionState::new();
    for r in &log.records {
        st.apply(r.robot_s, &r.event);
    }
    assert_eq!(st.evaluations, result.evaluations);
    assert_eq!(
        st.summary().ended,
        walkcal_core::session::state::Ended::Finished
    );

    // A second start asks before replacing the profile; 'n' keeps it.
    app.on_key(key(KeyCode::Char('1')));
    app.on_key(key(KeyCode::Enter));
    assert!(matches!(app.confirm, Some(Confirm::ReplaceProfile(_))));
    app.on_key(key(KeyCode::Char('n')));
    assert!(!app.running());
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn estop_is_one_key_and_quit_asks_while_running() {
    let root = scratch("estop");
    let mut app = crate::common::app(root.clone());
    app.on_key(key(KeyCode::Enter));
    assert!(app.running());
    // Wait for the first measurement, then ask to quit: a question, not a quit.
    pump(&mut app, Duration::from_secs(120), &|a| {
        a.session.evaluations > 0
    });
    app.on_key(key(KeyCode::Char('q')));
    assert_eq!(app.confirm, Some(Confirm::Quit));
    assert!(!app.quit);
    // E-stop works with the question on screen.
    app.on_key(key(KeyCode::Char('e')));
    assert!(app.estopped);
    pump(&mut app, Duration::from_secs(60), &|_| false);
    assert!(!app.running());
    let err = app.error.clone().unwrap_or_default();
    assert!(err.contains("emergency"), "{err}");
    assert!(draw(&app).contains("E-STOPPED"));
    std::fs::remove_dir_all(&root).ok();
}

/// A scripted robot whose speed grows with the front height (so the optimizers have a slope
/// to climb) and never passes the request: no physics, a quick run takes moments.
fn climbing_script() -> walkcal_core::robot::fake::Script {
    use walkcal_core::robot::fake::Walked;
    std::sync::Arc::new(|p: &WalkParams, v: f64| Walked::at(v.min(0.2 + 0.002 * (p.hf_mm - 70.0))))
}

/// The profile the quick one-set calibration set up on `app`'s home screen writes, without
/// its creation time, once the run has ended.
fn profile_after(app: &mut App) -> String {
    pump(app, Duration::from_secs(300), &|_| false);
    assert!(app.error.is_none(), "{:?}", app.error);
    std::fs::read_to_string(app.root.join("profiles/fake-hard.toml"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with("created"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// E-stop is a latch: after `e` the run stops and nothing that moves the robot starts (Enter
/// is refused with a sentence saying how to release it); releasing takes two keys (u, y);
/// then the stopped calibration goes on from where it stopped (the same resume as `walkcal
/// resume`) and writes the profile a run never stopped writes (same seed), and its log
/// replays as a session that finished.
#[test]
fn estop_latches_and_a_released_run_goes_on_to_the_profile_of_one_never_stopped() {
    let start = |name: &str, pace: u32| {
        let mut app = crate::common::app(scratch(name));
        app.opening = crate::common::fake_opening(climbing_script());
        app.home.setup.sets = 1;
        app.home.setup.pace = walkcal_tui::app::PACES
            .iter()
            .position(|p| *p == pace)
            .unwrap();
        app.on_key(key(KeyCode::Enter));
        assert!(app.running(), "{:?}", app.error);
        app
    };
    let mut never = start("estop-never", 0);
    let unstopped = profile_after(&mut never);

    // At x10 the run is still in its sweep after a few measurements: stop it there.
    let mut app = start("estop-latch", 10);
    pump(&mut app, Duration::from_secs(120), &|a| {
        a.session.evaluations >= 3
    });
    app.on_key(key(KeyCode::Char('e')));
    pump(&mut app, Duration::from_secs(60), &|_| false);
    assert!(!app.running() && app.estopped);
    assert!(app.result.is_none(), "the e-stop came before the end");
    // Latched: a new run is refused, and says how to release it.
    app.on_key(key(KeyCode::Char('1')));
    app.on_key(key(KeyCode::Enter));
    assert!(!app.running());
    let err = app.error.clone().unwrap_or_default();
    assert!(err.contains("latched") && err.contains("(u)"), "{err}");
    assert!(draw(&app).contains("E-STOPPED"));
    app.on_key(key(KeyCode::Char('2')));
    let footer = draw_at(&app, 80, 24);
    assert!(footer.contains("u release the e-stop"), "{footer}");
    // Two steps: u asks, n keeps it latched; u, y releases and asks whether to go on.
    app.on_key(key(KeyCode::Char('u')));
    assert_eq!(app.confirm, Some(Confirm::ReleaseEstop));
    app.on_key(key(KeyCode::Char('n')));
    assert!(app.estopped);
    // (The rest of the run as fast as the machine can.)
    app.on_key(key(KeyCode::Char('+')));
    app.on_key(key(KeyCode::Char('u')));
    app.on_key(key(KeyCode::Char('y')));
    assert!(!app.estopped);
    let log = app.log_path.clone().expect("the stopped run's log");
    assert_eq!(app.confirm, Some(Confirm::ContinueRun(log.clone())));
    app.on_key(key(KeyCode::Char('y')));
    assert!(app.running(), "{:?}", app.error);
    assert_eq!(app.screen, Screen::Calibrate);
    assert_eq!(profile_after(&mut app), unstopped);
    assert_eq!(app.screen, Screen::Response);
    // One log: the stop, the resumption, the end.
    let read = walkcal_core::session::log::read_log(&app.root.join(&log), false).unwrap();
    let mut state = walkcal_core::session::state::SessionState::new();
    for r in &read.records {
        state.apply(r.robot_s, &r.event);
    }
    assert_eq!(
        state.ended(true),
        walkcal_core::session::state::Ended::Finished
    );
    assert_eq!(state.resumed, 1);
    assert!(
        read.records
            .iter()
            .any(|r| matches!(r.event, Event::RunAborted { .. }))
    );
}

/// The response screen shows what the session's log folds to: the top speed is the confirmed
/// speed (with its interval), every validation row names the set whose interval holds its
/// request, the rows are sorted, and each boundary's jump is checked against the promise with
/// a word (ok, NOT MET), not a color only.
#[test]
fn the_response_screen_shows_the_confirmed_speed_and_names_each_rows_set() {
    let mut app = crate::common::app(scratch("response-truth"));
    app.no_color = true;
    app.opening = crate::common::fake_opening(climbing_script());
    app.home.setup.pace = 2;
    app.on_key(key(KeyCode::Enter));
    pump(&mut app, Duration::from_secs(300), &|_| false);
    assert_eq!(app.screen, Screen::Response, "{:?}", app.error);
    let result = app.result.clone().unwrap();
    let text = draw(&app);
    let log =
        walkcal_core::session::log::read_log(&app.root.join(app.log_path.clone().unwrap()), false)
            .unwrap();
    let (speed, ci95) = log
        .records
        .iter()
        .find_map(|r| match r.event {
            Event::BestConfirmed { speed, ci95, .. } => Some((speed, ci95)),
            _ => None,
        })
        .expect("a confirmed best");
    assert_eq!(speed, result.best_speed);
    assert!(
        text.contains(&format!("Top speed {speed:.3} +- {ci95:.3}")),
        "{text}"
    );
    let mut rows: Vec<(f64, usize)> = result
        .response
        .requested
        .iter()
        .copied()
        .zip(result.response.set.iter().copied())
        .collect();
    rows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut at = 0;
    for (v, k) in rows {
        let row = format!("{k:>3}  {v:>9.3}");
        let found = text[at..]
            .find(&row)
            .unwrap_or_else(|| panic!("no row {row:?} after {at}:\n{text}"));
        at += found + row.len();
    }
    let word = if result.response.promise_met {
        " ok"
    } else {
        " NOT MET"
    };
    assert!(text.contains("jump") && text.contains(word), "{text}");
}

#[test]
fn replay_plays_steps_and_seeks_through_the_same_state() {
    // A seeded session as a log: the events of `seeded_app`, stamped in robot time.
    let live = seeded_app(true);
    let mut records = Vec::new();
    let mut sink = walkcal_core::session::VecSink::default();
    {
        // Re-emit the seeded session's measurements as a log would hold them.
        use walkcal_core::session::EventSink;
        for m in &live.session.measurements {
            sink.emit(
                m.robot_s,
                &Event::ParamsSent {
                    params: WalkParams::default(),
                    requested: m.requested,
                },
            );
            sink.emit(
                m.robot_s,
                &Event::Measured {
                    requested: m.requested,
                    value: m.value,
                    used: 3,
                    rejected: 0,
                    robot_seconds: 4.0,
                    fell: false,
                    stumbled: false,
                    peak_tilt_rad: None,
                },
            );
        }
    }
    for (t, e) in sink.0 {
        records.push(walkcal_core::session::log::LogRecord {
            utc: "2026-12-12T12:00:00Z".into(),
            robot_s: t,
            event: e,
        });
    }
    let n = records.len();
    let log = walkcal_core::session::log::Log {
        header: live.header.clone().unwrap(),
        lines: (2..n + 2).collect(),
        records,
        warnings: vec![],
        bad_lines: vec![],
        complete_len: 0,
        partial_tail: None,
    };
    let mut app = crate::common::app(scratch("replay"));
    app.open_replay(log, "x.jsonl");
    assert_eq!(app.screen, Screen::Calibrate);
    assert_eq!(app.session.evaluations, 0);
    // Step: one measurement at a time.
    app.on_key(key(KeyCode::Right));
    assert_eq!(app.session.evaluations, 1);
    app.on_key(key(KeyCode::Right));
    assert_eq!(app.session.evaluations, 2);
    app.on_key(key(KeyCode::Left));
    assert_eq!(app.session.evaluations, 1);
    // Play at x100 for a while: robot time advances, events are applied in order.
    app.on_key(key(KeyCode::Char('+')));
    app.on_key(key(KeyCode::Char('+')));
    app.on_key(key(KeyCode::Char('+')));
    app.on_key(key(KeyCode::Char(' ')));
    let before = app.session.evaluations;
    for _ in 0..10 {
        app.tick(0.05);
    }
    assert!(app.session.evaluations > before);
    // End: the same state as folding the whole log; Home: empty again.
    app.on_key(key(KeyCode::End));
    assert_eq!(
        app.session.evaluations as usize,
        live.session.measurements.len()
    );
    assert_eq!(app.session.measurements, {
        let mut s = walkcal_core::session::state::SessionState::new();
        for r in &app.replay.as_ref().unwrap().records {
            s.apply(r.robot_s, &r.event);
        }
        s.measurements
    });
    assert!(draw(&app).contains("replay"));
    app.on_key(key(KeyCode::Home));
    assert_eq!(app.session.evaluations, 0);
    app.on_key(key(KeyCode::Char(']')));
    assert!(app.replay.as_ref().unwrap().pos >= n / 10);
}

#[test]
fn the_profiles_screen_shows_one_and_compares_two() {
    let root = scratch("profiles");
    std::fs::create_dir_all(root.join("profiles")).unwrap();
    let text = |hf: f64, surface: &str| {
        format!(
            "format_version = 1\nsurface = \"{surface}\"\nrobot_id = \"sim-ers7\"\ncreated = \"2026-12-12T12:00:00Z\"\n\n[modes.forward]\nunit = \"m/s\"\nv_max = 0.3\n\n[[modes.forward.sets]]\nv_lo = 0.0\nv_hi = 0.3\n\n[modes.forward.sets.params]\nhf_mm = {hf}\nhb_mm = 92.0\nhdf_mm = 9.0\nhdb_mm = 9.0\nfso_mm = 5.0\nbso_mm = 5.0\nffo_mm = 5.0\nbfo_mm = -5.0\n"
        )
    };
    std::fs::write(root.join("profiles/carpet.toml"), text(110.0, "carpet")).unwrap();
    std::fs::write(root.join("profiles/hard.toml"), text(98.0, "hard")).unwrap();
    let mut app = crate::common::app(root.clone());
    app.no_color = true;
    app.on_key(key(KeyCode::Char('4')));
    assert_eq!(app.screen, Screen::Profiles);
    let one = draw(&app);
    assert!(
        one.contains("surface hard") && one.contains("hf 98.0"),
        "{one}"
    );
    app.on_key(key(KeyCode::Char('c')));
    app.on_key(key(KeyCode::Down));
    let two = draw(&app);
    assert!(two.contains("surface carpet"), "{two}");
    // Grouped by mode and set, with units and the change, only what differs.
    assert!(
        two.contains("forward: top speed 0.300 -> 0.300 m/s"),
        "{two}"
    );
    assert!(
        two.contains("set 0: 0.000..0.300 -> 0.000..0.300 m/s; mm: hf 98.0 -> 110.0 (+12.0)"),
        "{two}"
    );
    assert!(two.contains("surface hard -> carpet"), "{two}");
    insta::assert_snapshot!("profiles", two);
    // Save a dated copy of the selected one: a new file beside it, the others untouched.
    let before = std::fs::read_dir(root.join("profiles")).unwrap().count();
    app.on_key(key(KeyCode::Char('s')));
    assert!(draw(&app).contains("saved a copy as"), "{}", draw(&app));
    assert_eq!(
        std::fs::read_dir(root.join("profiles")).unwrap().count(),
        before + 1
    );
    assert_eq!(app.files.profiles.len(), before + 1);
    std::fs::remove_dir_all(&root).ok();
}

/// A profile's own tables on the Profiles screen at 80 x 24: each set with its interval and
/// the response rows it serves (a request on a boundary under the set the walk uses there),
/// the response's rms error with its unit, and every odometry row, reached with PgDn.
#[test]
fn the_profiles_screen_shows_a_profiles_response_and_odometry_tables() {
    let root = scratch("profile-tables");
    std::fs::create_dir_all(root.join("profiles")).unwrap();
    let two_sets = ODO_PROFILE
        .replacen("v_hi = 0.3\n", "v_hi = 0.15\n", 1)
        .replacen(
            "[modes.forward.odometry]",
            "[[modes.forward.sets]]\nv_lo = 0.15\nv_hi = 0.3\n\n[modes.forward.sets.params]\n\
         hf_mm = 80.0\nhb_mm = 90.0\nhdf_mm = 9.0\nhdb_mm = 9.0\nfso_mm = 5.0\nbso_mm = 5.0\n\
         ffo_mm = 5.0\nbfo_mm = -5.0\n\n[modes.forward.response]\n\
         requested = [0.1, 0.15, 0.25]\nobtained = [0.098, 0.149, 0.24]\n\n\
         [modes.forward.odometry]",
            1,
        );
    // Three more odometry rows: more than 80 x 24 shows at once.
    let more_rows: String = [0.35, 0.4, 0.45]
        .iter()
        .map(|v| format!("\n[[modes.forward.odometry.rows]]\nrequested = {v}\nmean = {v}\nstdev = 0.005\nn = 10\n"))
        .collect();
    std::fs::write(root.join("profiles/hard-all.toml"), two_sets + &more_rows).unwrap();
    let mut app = crate::common::app(root.clone());
    app.no_color = true;
    app.on_key(key(KeyCode::Char('4')));
    let first = draw_at(&app, 80, 24);
    let rows: Vec<&str> = first.lines().collect();
    let line_of = |needle: &str| rows.iter().position(|l| l.contains(needle));
    let (set0, set1) = (
        line_of("set 0: 0.000..0.150 m/s").expect(&first),
        line_of("set 1: 0.150..0.300 m/s").expect(&first),
    );
    let (served0, served1) = (
        line_of("response  0.100->0.098  0.150->0.149").expect(&first),
        line_of("response  0.250->0.240").expect(&first),
    );
    assert!(
        set0 < served0 && served0 < set1 && set1 < served1,
        "{first}"
    );
    assert!(first.contains("response rms error"), "{first}");
    assert!(first.contains("m/s over 3 requests"), "{first}");
    assert!(first.contains("PgDn more"), "{first}");
    // Every row of the screen inside its boxes.
    for l in &rows[1..23] {
        assert!(
            l.ends_with('│') || l.ends_with('┐') || l.ends_with('┘'),
            "{first}"
        );
    }
    app.on_key(key(KeyCode::PageDown));
    let scrolled = draw_at(&app, 80, 24);
    for row in [
        "0.050     0.047 +- 0.001 10  -0.0100",
        "0.150     0.142 +- 0.003 10  +0.0000",
        "0.300     0.310 +- 0.004 10  +0.0000",
        "0.450     0.450 +- 0.005 10  +0.0000",
    ] {
        assert!(scrolled.contains(row), "{row}\n{scrolled}");
    }
    assert!(scrolled.contains("model error 0.0015 m/s"), "{scrolled}");
    assert!(scrolled.contains("PgUp more"), "{scrolled}");
    std::fs::remove_dir_all(&root).ok();
}

/// Every screen of a seeded session at 80 x 24 (the smallest size walkcal supports).
fn small_screens() -> Vec<(&'static str, String)> {
    let dir = scratch("small");
    std::fs::create_dir_all(dir.join("profiles")).unwrap();
    std::fs::write(dir.join("profiles/hard-all.toml"), ODO_PROFILE).unwrap();
    let mut home = crate::common::app(dir.clone());
    home.no_color = true;
    let mut help = crate::common::app(dir.clone());
    help.no_color = true;
    help.on_key(key(KeyCode::Char('?')));
    let mut odometry = crate::common::app(dir.clone());
    odometry.no_color = true;
    odometry.on_key(key(KeyCode::Char('6')));
    let mut profiles = crate::common::app(dir);
    profiles.no_color = true;
    profiles.on_key(key(KeyCode::Char('4')));
    let mut response = seeded_app(true);
    response.screen = Screen::Response;
    [
        ("home", home),
        ("help", help),
        ("calibrate", seeded_app(false)),
        ("response", response),
        ("profiles", profiles),
        ("layout", lay_app()),
        ("odometry", odometry),
        ("localize", loc_app()),
    ]
    .into_iter()
    .map(|(name, app)| (name, draw_at(&app, 80, 24)))
    .collect()
}

/// At 80 x 24 every screen is complete: the header names all seven tabs (abbreviated) and
/// the run's state; the calibrate screen shows all eight parameters, each bar whole inside
/// its box ending at its range's upper label; one column or one row less gives a message
/// saying the size needed instead of a cut screen.
#[test]
fn every_screen_is_complete_at_80_by_24_and_smaller_says_so() {
    use walkcal_core::gait::PARAM_SPECS;
    for (name, screen) in small_screens() {
        let header = screen.lines().next().unwrap();
        for tab in [
            "1 Home", "2 Calib", "3 Resp", "4 Prof", "5 Marks", "6 Odom", "7 Loc",
        ] {
            assert!(header.contains(tab), "{name}: no {tab:?} in {header:?}");
        }
        assert!(header.contains(" idle "), "{name}: {header:?}");
        // Every box's title whole: its top edge runs on past the title to the corner.
        for line in screen.lines() {
            let chars: Vec<char> = line.chars().collect();
            for (i, c) in chars.iter().enumerate() {
                if *c == '┐' {
                    assert!(
                        i > 0 && chars[i - 1] == '─',
                        "{name}: a title cut in {line:?}"
                    );
                }
            }
        }
        insta::assert_snapshot!(format!("small_{name}"), screen);
    }
    let calibrate = small_screens()
        .into_iter()
        .find(|(n, _)| *n == "calibrate")
        .unwrap()
        .1;
    for spec in PARAM_SPECS {
        let row = calibrate
            .lines()
            .find(|l| l.starts_with(&format!("│{:<4}", spec.name)))
            .unwrap_or_else(|| panic!("no row for {}:\n{calibrate}", spec.name));
        let end = format!("] {:<3.0}", spec.max_mm);
        let bar_end = row.find(&end).unwrap_or_else(|| panic!("{row:?}"));
        let bar_start = row.find(&format!("{:>3.0} [", spec.min_mm)).unwrap();
        assert!(bar_start < bar_end, "{row:?}");
        // The bar's upper label, then the box's edge: nothing drawn past it.
        assert!(
            row[bar_end + end.len()..].trim_end().ends_with('│'),
            "{row:?}"
        );
        let marker = row[bar_start..bar_end].matches('|').count();
        assert_eq!(marker, 1, "one marker for the value: {row:?}");
    }
    let app = seeded_app(false);
    for (w, h) in [(79, 24), (80, 23), (40, 10)] {
        let out = draw_at(&app, w, h)
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        assert!(
            out.contains("at least 80 x 24") && out.contains(&format!("this one is {w} x {h}")),
            "{w} x {h}: {out}"
        );
    }
}

/// Lay marks numbers the marks (from 1, as the report names them) with each one's state as a
/// character, so that NO_COLOR shows it, at 80 x 24 too; the star has its own checklist; a
/// verification's report shows only while its mode is set up.
#[test]
fn lay_marks_numbers_marks_and_keeps_each_modes_report_and_checklist() {
    let mut lay = lay_app();
    for screen in [draw(&lay), draw_at(&lay, 80, 24)] {
        assert!(screen.contains("2x") && screen.contains("5~"), "{screen}");
        assert!(screen.contains("LAYOUT NOT GOOD"), "{screen}");
    }
    // Home: walk mode forward -> lateral -> rotational.
    lay.on_key(key(KeyCode::Char('1')));
    lay.on_key(key(KeyCode::Down));
    lay.on_key(key(KeyCode::Right));
    lay.on_key(key(KeyCode::Right));
    assert_eq!(lay.home.setup.mode, WalkMode::Rotational);
    lay.on_key(key(KeyCode::Char('5')));
    let star = draw(&lay);
    assert!(
        !star.contains("LAYOUT NOT GOOD") && !star.contains("2x"),
        "{star}"
    );
    assert!(star.contains("lines 45 degrees apart"), "{star}");
    assert!(!star.contains("line straight"), "{star}");
}

/// Drains the app (every robot of a team) until `until` holds.
fn pump_team(app: &mut App, limit: Duration, until: &dyn Fn(&App) -> bool) {
    let t0 = Instant::now();
    while !until(app) {
        assert!(t0.elapsed() < limit, "waited {limit:?}");
        if app.drain_worker() == 0 {
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

#[test]
fn a_team_has_a_robot_bar_and_one_robots_estop_leaves_the_other_running() {
    let start = |name: &str| {
        let mut app = crate::common::app(scratch(name))
            .with_team(vec![("fake:a".into(), None), ("fake:b".into(), None)]);
        app.opening = crate::common::named_fake_opening(climbing_script());
        app.home.setup.sets = 1;
        // x10: slow enough to stop a robot in its sweep.
        app.home.setup.pace = walkcal_tui::app::PACES
            .iter()
            .position(|p| *p == 10)
            .unwrap();
        app.on_key(key(KeyCode::Enter));
        assert!(
            app.running() && app.team[1].run.is_some(),
            "{:?}",
            app.error
        );
        // Each robot's log is named by its id (both start in the same second).
        let log_of = |p: &Option<std::path::PathBuf>| p.as_ref().unwrap().display().to_string();
        assert!(log_of(&app.log_path).contains("-fake-a-hard-forward"));
        assert!(log_of(&app.team[1].log_path).contains("-fake-b-hard-forward"));
        app
    };
    let mut app = start("team-one");
    let bar = |app: &App| -> Vec<String> {
        draw_at(app, 80, 26)
            .lines()
            .skip(1)
            .take(2)
            .map(String::from)
            .collect()
    };
    let lines = bar(&app);
    assert!(
        lines[0].starts_with(">1 fake-a") && lines[0].contains("running"),
        "{lines:?}"
    );
    assert!(
        lines[1].starts_with(" 2 fake-b") && lines[1].contains("running"),
        "{lines:?}"
    );
    assert!(lines.iter().all(|l| l.chars().count() <= 80));
    assert!(lines.iter().all(|l| l.contains("batt ")), "{lines:?}");
    // Below the bar the screens keep their 24 rows: 80 x 25 is too small for two robots.
    assert!(draw_at(&app, 80, 25).contains("at least 80 x 26"));
    pump_team(&mut app, Duration::from_secs(120), &|a| {
        a.session.evaluations >= 3
    });
    // `e` stops robot 1 only; robot 2 goes on (as fast as the machine can) to its profile.
    app.on_key(key(KeyCode::Char('e')));
    assert!(app.estopped && !app.team[1].estopped);
    app.on_key(key(KeyCode::Char('>')));
    assert_eq!(app.team_sel, 1);
    assert_eq!(app.robot, "fake:b");
    app.on_key(key(KeyCode::Char('+')));
    pump_team(&mut app, Duration::from_secs(300), &|a| !a.any_running());
    assert!(app.result.is_some(), "robot 2 finished: {:?}", app.error);
    assert!(app.root.join("profiles/fake-b-hard.toml").exists());
    assert!(!app.root.join("profiles/fake-a-hard.toml").exists());
    let lines = bar(&app);
    assert!(
        lines[0].contains("E-STOPPED") && lines[1].contains("done"),
        "{lines:?}"
    );
    // `<` puts robot 1's own state back on screen: stopped, no result.
    app.on_key(key(KeyCode::Char('<')));
    assert!(app.estopped && app.result.is_none() && app.robot == "fake:a");

    // `E` stops every robot.
    let mut app = start("team-all");
    assert!(draw_at(&app, 80, 26).contains("E E-STOP ALL"));
    app.on_key(key(KeyCode::Char('E')));
    assert!(app.estopped && app.team[1].estopped);
    pump_team(&mut app, Duration::from_secs(60), &|a| !a.any_running());
    let lines = bar(&app);
    assert!(lines.iter().all(|l| l.contains("E-STOPPED")), "{lines:?}");
    assert!(!app.root.join("profiles/fake-a-hard.toml").exists());
    assert!(!app.root.join("profiles/fake-b-hard.toml").exists());
}

#[test]
fn the_team_view_lists_every_robots_profile_and_names_the_slowest() {
    let dir = scratch("team-view");
    std::fs::create_dir_all(dir.join("profiles")).unwrap();
    std::fs::write(dir.join("profiles/sim-ers7-hard.toml"), ODO_PROFILE).unwrap();
    let slow = ODO_PROFILE
        .replace("robot_id = \"sim-ers7\"", "robot_id = \"sim-worn-knees\"")
        .replace("v_max = 0.3", "v_max = 0.27");
    assert_ne!(slow, ODO_PROFILE);
    std::fs::write(dir.join("profiles/sim-worn-knees-hard.toml"), slow).unwrap();
    let mut app = crate::common::app(dir);
    app.on_key(key(KeyCode::Char('4')));
    app.on_key(key(KeyCode::Char('t')));
    let screen = draw_at(&app, 80, 24);
    assert!(screen.contains("the team on hard: 2 robots"), "{screen}");
    let line = |id: &str| {
        screen
            .lines()
            .find(|l| l.contains(&format!("││{id}")))
            .unwrap_or_default()
            .to_string()
    };
    assert!(
        line("sim-worn-knees").contains("0.270") && line("sim-worn-knees").contains("slowest"),
        "{screen}"
    );
    assert!(
        line("sim-ers7").contains("0.300") && !line("sim-ers7").contains("slowest"),
        "{screen}"
    );
    // Slowest first.
    assert!(screen.find("sim-worn-knees  ").unwrap() < screen.find("sim-ers7  ").unwrap());
    app.on_key(key(KeyCode::Char('t')));
    assert!(!draw_at(&app, 80, 24).contains("the team on hard"));
}
