//! Invariants of the on-board camera and the robot's own line following (issue 2): the speed the
//! robot measures by timing floor marks with its camera agrees with ground truth over the same
//! span (within 3 %) in all three modes, with no operator; a mark that was never laid is never
//! timed.

use walkcal::gait::{WalkMode, WalkParams};
use walkcal::robot::sim::SimConfig;
use walkcal::robot::sim::floor::Layout;
use walkcal::robot::sim::surface::Surface;
use walkcal::simwalk::run_walk;

fn check(mode: WalkMode, speed: f64, seconds: f64) -> walkcal::simwalk::WalkReport {
    let cfg = SimConfig::for_mode(Surface::hard(), mode, 11);
    let r = run_walk(cfg, WalkParams::default(), mode, speed, seconds);
    assert!(!r.fell);
    assert!(r.intervals_used >= 8, "{r:?}");
    let err = (r.mark_speed_mean - r.truth_speed_mean).abs() / r.truth_speed_mean;
    assert!(
        err < 0.03,
        "{mode}: marks {:.4} vs truth {:.4}",
        r.mark_speed_mean,
        r.truth_speed_mean
    );
    r
}

#[test]
fn forward_mark_speed_matches_truth_and_the_robot_turns_around() {
    let r = check(WalkMode::Forward, 0.15, 30.0);
    assert!(r.turnarounds >= 1, "{r:?}");
    assert!(r.marks_missed <= 1 && r.marks_false <= 1, "{r:?}");
}

#[test]
fn lateral_mark_speed_matches_truth() {
    check(WalkMode::Lateral, 0.1, 30.0);
}

#[test]
fn rotational_mark_speed_matches_truth() {
    check(WalkMode::Rotational, 0.8, 20.0);
}

#[test]
fn a_missing_mark_is_never_timed() {
    let run = |missing: Vec<usize>| {
        let mut cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 5);
        if let Layout::Straight(l) = &mut cfg.layout {
            l.defects.missing_marks = missing;
        }
        run_walk(cfg, WalkParams::default(), WalkMode::Forward, 0.2, 12.0)
    };
    let full = run(vec![]);
    let holed = run(vec![3, 4]);
    assert_eq!(
        holed.marks_detected + 2,
        full.marks_detected,
        "{full:?}\n{holed:?}"
    );
    assert_eq!(holed.marks_false, 0);
}
