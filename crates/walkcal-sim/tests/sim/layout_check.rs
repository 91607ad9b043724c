//! Invariants of the layout verification run (issue 6, set-up wizard): on the simulated floor,
//! a well-laid line passes; a mark that was not laid is named as not seen on every pass; a mark
//! laid 6 cm off its place is named as off its place with about that offset; and the analysis
//! of crafted mark timings puts gaps and the walking direction on the right marks.

use walkcal_core::gait::WalkMode;
use walkcal_core::layout_check::{analyze, verify};
use walkcal_core::session::{Event, VecSink};
use walkcal_core::venue::layout::Layout;
use walkcal_core::venue::surface::Surface;
use walkcal_sim::{SimConfig, SimRobot};

fn check(
    defect: impl Fn(&mut walkcal_core::venue::layout::StraightLayout),
) -> (walkcal_core::layout_check::LayoutReport, VecSink) {
    let mut cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 3);
    let Layout::Straight(l) = &mut cfg.layout else {
        panic!("a line")
    };
    defect(l);
    let n = l.mark_count;
    let mut robot = SimRobot::new(cfg);
    let mut sink = VecSink::default();
    let r = verify(&mut robot, WalkMode::Forward, n, 0.2, 0.15, 2, &mut sink).unwrap();
    (r, sink)
}

#[test]
fn a_good_line_passes_and_bad_marks_are_named() {
    let (good, sink) = check(|_| {});
    assert!(good.ok, "{:?}", good.problems);
    assert_eq!(good.passes, 2);
    assert!(
        good.marks
            .iter()
            .all(|m| m.seen == m.passes && m.passes >= 1)
    );
    assert!(
        sink.0
            .iter()
            .any(|(_, e)| matches!(e, Event::LayoutChecked { ok: true, .. }))
    );

    let (missing, _) = check(|l| l.defects.missing_marks = vec![6]);
    assert!(!missing.ok);
    assert_eq!(missing.marks[6].seen, 0);
    assert!(
        missing
            .problems
            .iter()
            .any(|p| p.starts_with("mark 7 not seen on 2 of 2 passes")),
        "{:?}",
        missing.problems
    );
    assert!(
        missing
            .marks
            .iter()
            .filter(|m| m.index != 6)
            .all(|m| m.seen == m.passes)
    );

    let (misplaced, _) = check(|l| l.defects.misplaced_marks = vec![(9, 0.06)]);
    assert!(!misplaced.ok);
    let off = misplaced.marks[9].offset_m.expect("flagged off its place");
    assert!((off - 0.06).abs() < 0.025, "{off}");
    assert!(
        misplaced
            .problems
            .iter()
            .any(|p| p.starts_with("mark 10 looks")),
        "{:?}",
        misplaced.problems
    );
}

#[test]
fn crafted_timings_land_on_the_right_marks() {
    // Five marks, 1 s apart; walking out the second is unseen, walking back the fourth.
    let out = (vec![0.0, 2.0, 3.0, 4.0], true);
    let back = (vec![10.0, 12.0, 13.0, 14.0], false);
    let r = analyze(WalkMode::Forward, &[out, back], 5, 0.2);
    let seen: Vec<usize> = r.marks.iter().map(|m| m.seen).collect();
    // Out: marks 1, 3, 4, 5 seen (index 1 missing). Back from mark 5: 5, (4), 3, 2, 1 → the
    // gap after the first is index 3.
    assert_eq!(seen, vec![2, 1, 2, 1, 2]);
    assert!(
        r.problems
            .iter()
            .any(|p| p.starts_with("mark 2 not seen on 1 of 2"))
    );
    assert!(
        r.problems
            .iter()
            .any(|p| p.starts_with("mark 4 not seen on 1 of 2"))
    );
    // A mark 0.3 s late in a 1 s grid lies 6 cm past its place.
    // (The first two marks of a pass are not judged: the robot is speeding up.)
    let r = analyze(
        WalkMode::Forward,
        &[(vec![0.0, 1.0, 2.0, 3.0, 4.3, 5.0, 6.0], true)],
        7,
        0.2,
    );
    let o = r.marks[4].offset_m.unwrap();
    assert!((o - 0.06).abs() < 0.01, "{o}");
    assert!(
        r.marks
            .iter()
            .enumerate()
            .all(|(i, m)| i == 4 || m.offset_m.is_none())
    );
    // Nothing walked: not good.
    assert!(!analyze(WalkMode::Forward, &[], 4, 0.2).ok);
}
