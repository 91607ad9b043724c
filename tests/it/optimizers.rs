//! Invariants of the optimizers behind stages 1 and 2 (issue 8), on the scripted fake robot
//! (a rugged speed landscape with a region that falls; the optimizers' rules need no physics):
//! - each optimizer's stage 1 is reproducible from its seed: the same seed gives the same sets
//!   measured in the same order, the same best set and the same robot time;
//! - every set any optimizer sends to the robot lies inside the stage-0 box;
//! - the robot-time budget stops every optimizer;
//! - the benchmark's bad input (an unknown optimizer, no best-known speed for the surface, a
//!   malformed best-known file) is refused with one sentence naming it, exit 2, and
//!   `calibrate --optimizer` refuses an unknown name the same way (and, in a build without the
//!   `bayes` feature, `bayes`, saying how to build it).

use crate::common::{assert_refused, scratch, walkcal};
use walkcal_core::calibrate::optimizer::OptimizerKind;
use walkcal_core::calibrate::{
    CalibrationOptions, NoProgress, SweepResult, maximize, measurer_for,
};
use walkcal_core::gait::{N_PARAMS, PARAM_SPECS, WalkMode, WalkParams};
use walkcal_core::robot::fake::{FakeRobot, Script, Walked};
use walkcal_core::session::{Event, VecSink};

/// The box: the middle 60 % of each documented range, widened to hold the default set (a
/// sweep's box always holds its start).
fn bounds() -> [(f64, f64); N_PARAMS] {
    let d = WalkParams::default();
    std::array::from_fn(|i| {
        let s = PARAM_SPECS[i];
        (
            (s.min_mm + 0.2 * s.range_mm()).min(d.get(i)),
            (s.max_mm - 0.2 * s.range_mm()).max(d.get(i)),
        )
    })
}

struct Stage1 {
    sent: Vec<WalkParams>,
    best: WalkParams,
    e_best: f64,
    robot_s: f64,
    reason: &'static str,
}

fn stage1(kind: OptimizerKind, seed: u64, budget_s: f64) -> Stage1 {
    // A rugged landscape: a broad hill with ripples on it, and sets lifting the front feet
    // 14 mm or more above the default fall after 2 s of walking.
    let script: Script = std::sync::Arc::new(|p: &WalkParams, _| {
        let d = WalkParams::default();
        let hill: f64 = (0..N_PARAMS)
            .map(|i| ((p.get(i) - d.get(i)) / PARAM_SPECS[i].range_mm()).powi(2))
            .sum();
        let ripple = 0.01 * (0.37 * p.hf_mm + 0.23 * p.ffo_mm + 0.11 * p.bso_mm).sin();
        Walked {
            speed: (0.27 - 0.2 * hill + ripple).max(0.02),
            falls_after_s: (p.hdf_mm >= d.hdf_mm + 14.0).then_some(2.0),
            stumbles_after_s: None,
            loses_line_after_s: None,
        }
    });
    let mut robot = FakeRobot::new(WalkMode::Forward, 11, 0.2, script);
    let spacing = robot.mark_spacing();
    let mut opts = CalibrationOptions::paper(WalkMode::Forward, 1, seed);
    opts.optimizer = kind;
    let mut m = measurer_for(&mut robot, spacing, &opts);
    let initial = WalkParams::default();
    let speed = m
        .measure(&initial, 0.3, &mut VecSink::default())
        .unwrap()
        .value;
    let swept = SweepResult {
        initial_speed: speed,
        best: initial,
        best_speed: speed,
        bounds: bounds(),
        budget_hit: false,
        samples: vec![(initial, speed)],
    };
    opts.budget_s = Some(m.robot_seconds_used + budget_s);
    let mut sink = VecSink::default();
    let out = maximize(&mut m, &opts, &swept, &mut sink, &mut NoProgress).unwrap();
    let ((best, e_best), reason) = (out.optimizer_best, out.reason);
    let sent = sink
        .0
        .iter()
        .filter_map(|(_, e)| match e {
            Event::ParamsSent { params, .. } => Some(*params),
            _ => None,
        })
        .collect();
    Stage1 {
        sent,
        best,
        e_best,
        robot_s: m.robot_seconds_used,
        reason,
    }
}

#[test]
fn every_optimizer_is_reproducible_from_its_seed_and_stays_in_its_box() {
    for kind in OptimizerKind::ALL {
        // Bayes proposes from its surrogate after its first 8 (Latin hypercube) sets: give it
        // the time to make a couple of such proposals.
        // A fall costs the 20 s an operator needs to put the robot back: room for one.
        // (A calibration's measurement takes 5 mark intervals, about 9 robot s.)
        let budget_s = if kind == OptimizerKind::Bayes {
            140.0
        } else {
            70.0
        };
        let a = stage1(kind, 3, budget_s);
        let b = stage1(kind, 3, budget_s);
        assert!(a.sent.len() >= 4, "{kind}: {} sets", a.sent.len());
        assert_eq!(
            a.sent, b.sent,
            "{kind}: the same seed measures the same sets"
        );
        assert_eq!((a.best, a.e_best), (b.best, b.e_best), "{kind}");
        assert_eq!(a.robot_s, b.robot_s, "{kind}");
        assert_eq!(a.reason, "budget", "{kind}: the budget stops it");
        // One measurement (at most its timeout) can run past the budget's end.
        assert!(a.robot_s <= 8.0 + budget_s + 40.0, "{kind}: {}", a.robot_s);
        for p in &a.sent {
            for (i, (lo, hi)) in bounds().iter().enumerate() {
                assert!(
                    p.get(i) >= lo - 1e-9 && p.get(i) <= hi + 1e-9,
                    "{kind}: {} = {} outside {lo}..{hi}",
                    PARAM_SPECS[i].name,
                    p.get(i)
                );
            }
        }
        if kind != OptimizerKind::Anneal {
            // The annealer's moves are small; the others range over the box.
            assert!(a.sent.iter().any(|p| *p != WalkParams::default()), "{kind}");
        }
    }
}

#[test]
fn bad_benchmark_input_is_refused_with_one_sentence() {
    let dir = scratch("bench-refusals");
    let out = walkcal(
        &["bench", "optimizers", "--optimizers", "anneal,simplex"],
        &dir,
    );
    assert_refused(&out, "unknown optimizer", "simplex");
    let out = walkcal(
        &[
            "bench",
            "optimizers",
            "--surface",
            "carpet",
            "--best-known",
            "bk.toml",
        ],
        &dir,
    );
    assert_refused(
        &out,
        "no best-known file",
        "no best-known speed for surface carpet",
    );
    std::fs::write(dir.join("bk.toml"), "[hard]\nspeed_mps = \"fast\"\n").unwrap();
    let out = walkcal(&["bench", "optimizers", "--best-known", "bk.toml"], &dir);
    assert_refused(&out, "malformed best-known file", "bk.toml line 2");
    let out = walkcal(&["bench", "optimizers", "--start", "middle"], &dir);
    assert_refused(&out, "bad start", "--start middle");
    let out = walkcal(&["bench", "optimizers", "--seeds", "0"], &dir);
    assert_refused(&out, "no seeds", "--seeds 0");
    let out = walkcal(&["calibrate", "--optimizer", "simplex"], &dir);
    assert_refused(&out, "calibrate --optimizer", "--optimizer simplex");
    // Re-judging from reports: a missing or malformed report is named; no file is written.
    let rejudge = |reports: &str| {
        let args = [
            "bench",
            "best-known",
            "--file",
            "fresh.toml",
            "--candidates",
        ];
        walkcal(&[&args[..], &[reports]].concat(), &dir)
    };
    assert_refused(&rejudge("nope.json"), "missing report", "nope.json");
    std::fs::write(dir.join("r.json"), "{\n  \"surface\": 3\n}\n").unwrap();
    assert_refused(&rejudge("r.json"), "malformed report", "r.json line 2");
    std::fs::remove_file(dir.join("r.json")).unwrap();
    // Nothing was written.
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        1,
        "only the test's own file"
    );
}
