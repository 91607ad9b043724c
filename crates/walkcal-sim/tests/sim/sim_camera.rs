//! Invariants of the on-board camera and the robot's own line following (issue 2): the speed the
//! robot measures by timing floor marks with its camera agrees with ground truth over the same
//! span (within 3 %) in all three modes, with no operator; a mark that was never laid is never
//! timed; the fast renderer draws exactly the image the per-pixel ray cast draws, on every
//! layout (with defects) and from any camera pose, including views of the horizon; and the
//! calibration's own measurer (as `walkcal bench judge` runs it) reads a set as it walks, on a
//! cold and on a warm robot, recording the truth changing nothing it measures; a walk's
//! passes, as `sim walk` reports them one by one, make up its means exactly (also checked
//! over the several passes of the physics tests' minute-long walks).

use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::venue::layout::Layout;
use walkcal_core::venue::surface::Surface;
use walkcal_sim::SimConfig;
use walkcal_sim::simwalk::{WalkReport, run_walk};

fn check(mode: WalkMode, speed: f64, seconds: f64) -> WalkReport {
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
    crate::common::passes_make_up_the_means(&r);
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

#[test]
fn fast_render_equals_the_per_pixel_ray_cast() {
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};
    use rand::{RngExt, SeedableRng};
    use walkcal_core::venue::layout::{Defects, StarLayout, StraightLayout};
    use walkcal_sim::camera::{CameraConfig, Image, render, render_per_pixel};
    let defects = Defects {
        missing_marks: vec![2, 5],
        misplaced_marks: vec![(3, 0.04), (7, -0.03)],
        line_gaps: vec![(1.0, 0.12)],
    };
    let layouts = [
        Layout::Straight(StraightLayout::default()),
        Layout::Straight(StraightLayout {
            defects: defects.clone(),
            ..Default::default()
        }),
        Layout::Star(StarLayout {
            defects: Defects {
                line_gaps: vec![],
                ..defects
            },
            ..Default::default()
        }),
    ];
    let cfg = CameraConfig::default();
    let mut rng = rand::rngs::StdRng::seed_from_u64(42);
    let (mut fast, mut exact) = (Image::new(208, 160), Image::new(208, 160));
    let mut white_px = 0;
    for layout in &layouts {
        for _ in 0..1000 {
            let (x, y) = match layout {
                Layout::Straight(_) => (rng.random_range(-0.5..4.0), rng.random_range(-0.4..0.4)),
                Layout::Star(_) => (rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6)),
            };
            let z = rng.random_range(0.02..0.4);
            // Pitch from looking up past the horizon to straight down.
            let rot = UnitQuaternion::from_euler_angles(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..1.6),
                rng.random_range(-3.2..3.2),
            );
            let pose = Isometry3::from_parts(Translation3::new(x, y, z), rot);
            render(&cfg, &pose, layout, &mut fast);
            render_per_pixel(&cfg, &pose, layout, &mut exact);
            assert_eq!(fast, exact, "{layout:?} from {pose:?}");
            white_px += exact.white.iter().filter(|w| **w).count();
        }
    }
    // The frames show tape: the comparison is not one of blank images.
    assert!(
        white_px > 3000 * 500,
        "{white_px} white pixels in 3000 frames"
    );
}

#[test]
fn the_calibrations_measurer_reads_a_set_as_it_walks_cold_and_warm() {
    use walkcal_sim::optbench::{judge_against_truth, judge_set};
    let hard = Surface::preset("hard").unwrap();
    let set = WalkParams::default();
    // Three judge robots, four measurements each: one robot's four read within about 1.4 % of
    // its truth either way (the camera's look point bobs with the gait against the trunk, whose
    // travel is the truth), twelve hold 1 % (`walkcal bench judge --robots 3 --measurements 4
    // --seed 7`: -0.6 % cold, -0.4 % warm; 30 measurements: -0.07 %).
    for temperature_c in [30.0, 48.0] {
        let (j, t) = judge_against_truth(&hard, &set, (3, 4, 7), (1.0, temperature_c)).unwrap();
        assert_eq!(t.walked, 12, "{j:?}");
        let err = t.measured_mps / t.truth_mps - 1.0;
        assert!(
            err.abs() < 0.01,
            "at {temperature_c} C: measured {} m/s, truth {} m/s",
            t.measured_mps,
            t.truth_mps
        );
        if temperature_c == 30.0 {
            // Watching the truth changes nothing: the same robot and measurements as the judge
            // without the truth (one robot, two measurements: the path is the same for any
            // number, and twelve more cost a sixth of this binary's robot time).
            let (one, _) = judge_against_truth(&hard, &set, (1, 2, 7), (1.0, 30.0)).unwrap();
            assert_eq!(one, judge_set(&hard, &set, 1, 2, 7).unwrap());
            assert!(j.measurements == 12 && one.measurements == 2, "{one:?}");
        }
    }
}
