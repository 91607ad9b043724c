//! Invariants of the simulated robot's physics (issue 2):
//! - it walks for 60 s on every surface at three requested speeds without falling, trunk height
//!   sane, and its passes, as `sim walk` gives them, make up its mean speeds;
//! - the walking speed responds to each of the 8 parameters, non-monotonically for at least two;
//! - each surface's step rate and substeps give speeds within 2 % of its converged reference
//!   (hard and carpet; slippery is in `walkcal bench accuracy`); the reference is recorded with
//!   a fingerprint of the sources it comes from and computed again whenever they changed;
//! - the premise of per-surface calibration holds: the default set is clearly slower on carpet,
//!   and the best of two sets on hard is not the best on carpet;
//! - the same seed gives the same physics, bit for bit;
//! - a long walk does not change the robot: its trunk height over the last half-minute of
//!   150 s of walking is that of the first (the multibody's root rotation once drifted from
//!   unit length and grew the robot by 0.3 % a minute).
//! - the fall guard: a set that tips the robot over without the guard is caught with it (the
//!   robot stops walking, says it stumbled, and stands upright and still); the default set
//!   walks a minute on every surface without setting it off;
//! - a robot put back on its feet after a fall stands level and still (it once resumed the
//!   stride it fell in while it stood up, and tipped over again).

use walkcal_core::gait::{BodyVelocity, WalkMode, WalkParams};
use walkcal_core::robot::{Robot, RobotEventKind, WalkCommand};
use walkcal_core::venue::surface::Surface;
use walkcal_sim::body::PhysicsConfig;
use walkcal_sim::simwalk::{open_loop_speed, run_walk};
use walkcal_sim::{FALL_GUARD_RAD, SimConfig, SimRobot};

fn forward(v: f64) -> BodyVelocity {
    BodyVelocity {
        forward_mps: v,
        ..Default::default()
    }
}

fn speed_on(surface: Surface, params: WalkParams, v: f64, seconds: f64) -> f64 {
    let cfg = SimConfig::for_mode(surface, WalkMode::Forward, 1);
    let (s, fell) = open_loop_speed(cfg, params, forward(v), 2.0, seconds);
    if fell { 0.0 } else { s }
}

/// 60 s of line following at three requested speeds on one surface: no fall, sane trunk height.
fn walks_sixty_seconds(surface: &str) {
    for speed in [0.1, 0.2, 0.3] {
        let cfg = SimConfig::for_mode(Surface::resolve(surface).unwrap(), WalkMode::Forward, 7);
        let r = run_walk(cfg, WalkParams::default(), WalkMode::Forward, speed, 60.0);
        assert!(
            !r.fell && !r.stumbled,
            "{surface} at {speed} m/s fell or stumbled"
        );
        assert!(
            r.trunk_height_min_m > 0.08 && r.trunk_height_max_m < 0.13,
            "{surface} at {speed}: trunk height {:.3}..{:.3} m",
            r.trunk_height_min_m,
            r.trunk_height_max_m
        );
        assert!(r.marks_detected >= 5, "{surface} at {speed}: {r:?}");
        // Two turnarounds: a whole pass between them, after the first.
        if r.turnarounds >= 2 {
            assert!(r.passes.len() >= 2, "{surface} at {speed}: {:?}", r.passes);
        }
        crate::common::passes_make_up_the_means(&r);
    }
}

#[test]
fn walks_sixty_seconds_on_hard() {
    walks_sixty_seconds("hard");
}

#[test]
fn walks_sixty_seconds_on_carpet() {
    walks_sixty_seconds("carpet");
}

#[test]
fn walks_sixty_seconds_on_slippery() {
    walks_sixty_seconds("slippery");
}

#[test]
fn speed_responds_to_every_parameter_and_not_monotonically() {
    use walkcal_core::gait::PARAM_SPECS;
    let mut non_monotonic = Vec::new();
    for (i, spec) in PARAM_SPECS.iter().enumerate() {
        let speeds: Vec<f64> = (0..5)
            .map(|k| {
                let v = spec.min_mm + spec.range_mm() * (0.1 + 0.2 * k as f64);
                speed_on(Surface::hard(), WalkParams::default().with(i, v), 0.3, 6.0)
            })
            .collect();
        let (lo, hi) = speeds
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &s| (a.min(s), b.max(s)));
        assert!(
            hi - lo > 0.02,
            "{}: speed barely changes: {speeds:?}",
            spec.name
        );
        let d: Vec<f64> = speeds.windows(2).map(|w| w[1] - w[0]).collect();
        let ups = d.iter().any(|x| *x > 0.005);
        let downs = d.iter().any(|x| *x < -0.005);
        if ups && downs {
            non_monotonic.push(spec.name);
        }
    }
    assert!(non_monotonic.len() >= 2, "non-monotonic: {non_monotonic:?}");
}

/// The seeds (physically different robots) the accuracy cases walk with.
const ACCURACY_SEEDS: [u64; 4] = [1, 2, 3, 4];

/// Where the converged references are recorded, from the workspace's root.
const RECORD: &str = "crates/walkcal-sim/tests/sim/data/converged-reference.json";

/// The command that records them again.
const RECORD_COMMAND: &str =
    "cargo test -j 2 -p walkcal-sim --test sim -- --ignored record_the_converged_references";

/// The workspace's root.
fn workspace_root() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A fingerprint of everything the reference runs depend on: the simulator's sources, the
/// walk engine's and the venue's, the vendored rapier3d, the locked dependency versions, the
/// cases' seeds and the reference settings. FNV-1a 64 over each file's path and bytes in path
/// order, written out here because a hash crate would cost the build more than these lines.
fn reference_fingerprint(surface: &Surface) -> String {
    fn files(dir: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                files(&p, out);
            } else {
                out.push(p);
            }
        }
    }
    let root = workspace_root();
    let mut paths = Vec::new();
    for dir in [
        "crates/walkcal-sim/src",
        "crates/walkcal-core/src/venue",
        "vendor/rapier3d",
    ] {
        files(&root.join(dir), &mut paths);
    }
    for f in ["crates/walkcal-core/src/gait.rs", "Cargo.lock"] {
        paths.push(root.join(f));
    }
    paths.sort();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= u64::from(*b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    for p in &paths {
        let rel = p.strip_prefix(&root).unwrap_or(p);
        eat(rel.to_string_lossy().as_bytes());
        eat(&std::fs::read(p).unwrap_or_default());
    }
    eat(format!(
        "{ACCURACY_SEEDS:?} {:?}",
        PhysicsConfig::reference_for(surface)
    )
    .as_bytes());
    format!("{h:016x}")
}

/// The recorded converged reference of `surface`, if it was recorded from the sources as they
/// are now.
fn recorded_reference(surface: &Surface) -> Option<walkcal_sim::simwalk::AccuracyRuns> {
    let text = std::fs::read_to_string(workspace_root().join(RECORD)).ok()?;
    let record: serde_json::Value = serde_json::from_str(&text).ok()?;
    let entry = record.get(&surface.name)?;
    if entry.get("fingerprint")?.as_str()? != reference_fingerprint(surface) {
        return None;
    }
    serde_json::from_value(entry.get("runs")?.clone()).ok()
}

/// The settings each surface is simulated at against its converged reference, as `walkcal
/// bench accuracy` measures them: the mean open-loop speed of three forward sets, a sideways
/// and a turning walk over four physically different robots. The reference runs take most of
/// this suite's time, so they are recorded (with a fingerprint of the sources they come from)
/// and computed again only when the sources have changed since.
fn within_two_percent_of_the_reference(surface: Surface) {
    use walkcal_sim::simwalk::{accuracy_report, accuracy_runs};
    let (physics, reference) = (
        PhysicsConfig::for_surface(&surface),
        PhysicsConfig::reference_for(&surface),
    );
    let slow = recorded_reference(&surface).unwrap_or_else(|| {
        eprintln!(
            "{}: the recorded converged reference is not from these sources; computing it (record it with `{RECORD_COMMAND}`)",
            surface.name
        );
        accuracy_runs(&surface, reference, &ACCURACY_SEEDS)
    });
    let fast = accuracy_runs(&surface, physics, &ACCURACY_SEEDS);
    let r = accuracy_report(&surface, physics, reference, &ACCURACY_SEEDS, &fast, &slow);
    for c in &r.cases {
        assert!(
            !c.fell && c.error < 0.02,
            "{}, {}: {:.4} vs reference {:.4} ({:.1} %)",
            r.surface,
            c.name,
            c.speed,
            c.reference_speed,
            100.0 * c.error
        );
    }
}

/// Records the converged references of hard and carpet with the fingerprint of the sources
/// they come from (`RECORD_COMMAND`; ignored in the suite).
#[test]
#[ignore]
fn record_the_converged_references() {
    let mut record = serde_json::Map::new();
    for surface in [Surface::hard(), Surface::carpet()] {
        let runs = accuracy_runs_at_reference(&surface);
        record.insert(
            surface.name.clone(),
            serde_json::json!({
                "fingerprint": reference_fingerprint(&surface),
                "reference": PhysicsConfig::reference_for(&surface),
                "seeds": ACCURACY_SEEDS,
                "runs": runs,
            }),
        );
    }
    let path = workspace_root().join(RECORD);
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let text = serde_json::to_string_pretty(&record).unwrap();
    std::fs::write(&path, text + "\n").unwrap();
}

fn accuracy_runs_at_reference(surface: &Surface) -> walkcal_sim::simwalk::AccuracyRuns {
    walkcal_sim::simwalk::accuracy_runs(
        surface,
        PhysicsConfig::reference_for(surface),
        &ACCURACY_SEEDS,
    )
}

#[test]
fn hard_is_within_two_percent_of_its_converged_reference() {
    within_two_percent_of_the_reference(Surface::hard());
}

#[test]
fn carpet_is_within_two_percent_of_its_converged_reference() {
    within_two_percent_of_the_reference(Surface::carpet());
}

#[test]
fn per_surface_calibration_premise_holds() {
    let d = WalkParams::default();
    let top = 0.3; // the engine's top forward request
    let (hard, carpet) = (
        speed_on(Surface::hard(), d, top, 8.0),
        speed_on(Surface::carpet(), d, top, 8.0),
    );
    assert!(
        carpet < 0.9 * hard,
        "default: carpet {carpet:.3} vs hard {hard:.3}"
    );
    // A: a tall stance with a low foot lift; B: the same with more lift, clear of the pile.
    let a = WalkParams::from_array([110.0, 115.0, 4.0, 4.0, 10.0, 10.0, 10.0, -10.0]);
    let b = WalkParams::from_array([110.0, 115.0, 12.0, 12.0, 10.0, 10.0, 10.0, -10.0]);
    let on = |s: Surface, p| speed_on(s, p, top, 8.0);
    let (a_h, b_h) = (on(Surface::hard(), a), on(Surface::hard(), b));
    let (a_c, b_c) = (on(Surface::carpet(), a), on(Surface::carpet(), b));
    assert!(
        a_h > 1.05 * b_h,
        "on hard A {a_h:.3} should beat B {b_h:.3}"
    );
    assert!(
        b_c > 1.05 * a_c,
        "on carpet B {b_c:.3} should beat A {a_c:.3}"
    );
}

#[test]
fn same_seed_same_physics() {
    let run = |seed| {
        let cfg = SimConfig::for_mode(Surface::carpet(), WalkMode::Forward, seed);
        let mut r = run_walk(cfg, WalkParams::default(), WalkMode::Forward, 0.2, 8.0);
        r.wall_seconds = 0.0;
        r.realtime_factor = 0.0;
        r
    };
    assert_eq!(run(3), run(3));
}

#[test]
fn a_long_walk_leaves_the_robot_as_it_was() {
    use walkcal_core::robot::{Robot, WalkCommand};
    use walkcal_sim::SimRobot;
    let cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 3).idealized();
    let mut r = SimRobot::new(cfg);
    r.walk(WalkCommand::FollowLine {
        mode: WalkMode::Forward,
        speed: 0.25,
    })
    .unwrap();
    let mean_z = |from_s: f64, to_s: f64, r: &mut SimRobot| {
        let (mut sum, mut n) = (0.0, 0);
        while r.time_s() < to_s {
            r.advance(0.1).unwrap();
            let g = r.ground_truth().unwrap();
            assert!(!g.fallen, "the default set walks 150 s on hard");
            if g.t_s >= from_s {
                sum += g.z_m;
                n += 1;
            }
        }
        sum / n as f64
    };
    let early = mean_z(10.0, 40.0, &mut r);
    let late = mean_z(120.0, 150.0, &mut r);
    // Before the fix: +0.9 mm here (and +10 mm after 600 s of a fast set); after it, 0.01 mm.
    assert!(
        (late - early).abs() < 0.0003,
        "trunk height {early:.4} m early, {late:.4} m late"
    );
}

/// Walks the tipping set along the line until the robot falls or stumbles (or 20 s pass);
/// returns the robot and whether it stumbled.
fn walk_tipping_set(guard: Option<f64>, seed: u64) -> (SimRobot, bool) {
    let mut cfg = SimConfig::for_mode(Surface::resolve("hard").unwrap(), WalkMode::Forward, seed);
    cfg.fall_guard_rad = guard;
    let mut robot = SimRobot::new(cfg);
    robot.set_params(&crate::common::tipping_set()).unwrap();
    robot
        .walk(WalkCommand::FollowLine {
            mode: WalkMode::Forward,
            speed: 0.3,
        })
        .unwrap();
    let mut stumbled = false;
    while robot.time_s() < 20.0 && !robot.fallen() && !stumbled {
        for e in robot.advance(0.1).unwrap() {
            stumbled |= matches!(e.kind, RobotEventKind::Stumbled { .. });
        }
    }
    (robot, stumbled)
}

fn tilt(robot: &SimRobot) -> f64 {
    let g = robot.ground_truth().unwrap();
    g.roll_rad.abs().max(g.pitch_rad.abs())
}

#[test]
fn the_fall_guard_catches_a_set_that_tips_the_robot_over() {
    for seed in [1, 2] {
        let (unguarded, _) = walk_tipping_set(None, seed);
        assert!(
            unguarded.fallen(),
            "seed {seed}: without the guard the set falls"
        );
        let (mut robot, stumbled) = walk_tipping_set(Some(FALL_GUARD_RAD), seed);
        assert!(
            stumbled && !robot.fallen(),
            "seed {seed}: the guard stops the walk"
        );
        robot.advance(2.0).unwrap();
        let before = robot.ground_truth().unwrap();
        robot.advance(2.0).unwrap();
        let after = robot.ground_truth().unwrap();
        assert!(!robot.fallen(), "seed {seed}: it stays on its feet");
        assert!(
            tilt(&robot) < 0.15,
            "seed {seed}: it stands upright: {after:?}"
        );
        let moved = (after.x_m - before.x_m).hypot(after.y_m - before.y_m);
        assert!(
            moved < 0.005,
            "seed {seed}: it stands still (moved {moved} m)"
        );
    }
}

#[test]
fn a_robot_put_back_after_a_fall_stands_level_and_still() {
    for seed in [1, 2, 3] {
        let (mut robot, _) = walk_tipping_set(None, seed);
        assert!(robot.fallen(), "seed {seed}");
        robot.get_up().unwrap();
        assert!(robot.engine().current_command().is_zero(), "seed {seed}");
        let up = robot.ground_truth().unwrap();
        assert!(tilt(&robot) < 0.1, "seed {seed}: got up tilted: {up:?}");
        // It takes the stance of the set it fell with (its legs move), then stands.
        robot.advance(0.5).unwrap();
        let before = robot.ground_truth().unwrap();
        robot.advance(1.0).unwrap();
        let after = robot.ground_truth().unwrap();
        let moved = (after.x_m - before.x_m).hypot(after.y_m - before.y_m);
        assert!(
            moved < 0.005,
            "seed {seed}: it stands still (moved {moved} m)"
        );
        assert!((after.yaw_rad - before.yaw_rad).abs() < 0.01, "seed {seed}");
        assert!(tilt(&robot) < 0.1, "seed {seed}: {after:?}");
    }
}
