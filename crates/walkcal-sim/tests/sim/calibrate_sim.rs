//! Invariants of the calibration engine on the simulated robot (issue 3):
//! - a measurement times real marks, rejects the interval a missing mark doubles (as an event
//!   with its reason) and agrees with ground truth;
//! - a budget-limited quick calibration runs every stage, emits every kind of step event,
//!   returns contiguous speed intervals, and gives a profile that validates and drives the
//!   robot (the set for a speed is the set of its interval);
//! - nothing is handed over unconfirmed: stage 1 and every set of stage 2 end with a
//!   confirmation race in which the default set (stage 1) and the start set run; the set
//!   handed over won its race without a fall, the reported best speed is its confirmed mean
//!   (with its interval), the start speed is the default set's mean in the same race, and
//!   every response row says which set served it;
//! - a battery that runs down past its limit pauses an attended run with a note saying why
//!   (the run goes on when resumed) and stops an unattended one with an error saying why.
//! - a set that tips the robot fails its measurement without a fall: the fall guard stops the
//!   walk, the robot stands upright where it stopped (no pick-up, no robot time for one), the
//!   measurement is unsafe and counted as a stumble of its phase; a walk that tilts the robot
//!   past the measurer's margin is unsafe too, and the margin can be switched off.
//!
//! (That the same seed gives the same calibration is shown, more strictly, by
//! `tests/it/session_resume.rs`: a killed run resumes to exactly the uninterrupted result.)

use walkcal_core::calibrate::measurer::{MeasureConfig, Measurer};
use walkcal_core::calibrate::{CalibrationOptions, NoProgress, profile_of, run};
use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::measure::Rejection;
use walkcal_core::robot::Robot;
use walkcal_core::session::{Event, VecSink};
use walkcal_core::venue::layout::Layout;
use walkcal_core::venue::surface::Surface;
use walkcal_sim::{SimConfig, SimRobot};

#[test]
fn a_missing_mark_is_rejected_and_the_speed_matches_truth() {
    let mut cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 4);
    if let Layout::Straight(l) = &mut cfg.layout {
        l.defects.missing_marks = vec![4];
    }
    let mut robot = SimRobot::new(cfg);
    let mut mc = MeasureConfig::default();
    mc.filter.group = 6;
    let mut sink = VecSink::default();
    let start = robot.ground_truth().unwrap();
    let m = {
        let mut m = Measurer::new(&mut robot, WalkMode::Forward, 0.2, mc);
        m.measure(&WalkParams::default(), 0.2, &mut sink).unwrap()
    };
    assert!(!m.fell);
    assert!(
        m.intervals
            .iter()
            .any(|i| i.rejected == Some(Rejection::MissedMark)),
        "{:?}",
        m.intervals
    );
    assert!(sink.0.iter().any(|(_, e)| matches!(
        e,
        Event::Interval {
            rejected: Some(Rejection::MissedMark),
            ..
        }
    )));
    // Ground truth over the measured span.
    let end = robot.ground_truth().unwrap();
    let truth = (end.x_m - start.x_m) / m.robot_seconds;
    assert!(
        m.value > 0.1 && (m.value - truth).abs() / truth < 0.15,
        "{} vs {truth}",
        m.value
    );
}

fn quick_budgeted(
    seed: u64,
) -> (
    walkcal_core::calibrate::CalibrationResult,
    Vec<(f64, Event)>,
) {
    let cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Forward, seed);
    let spacing = cfg.layout.mark_spacing();
    let mut robot = SimRobot::new(cfg);
    let mut opts = CalibrationOptions::quick(WalkMode::Forward, 2, seed);
    opts.budget_s = Some(30.0);
    opts.response_points = 3;
    let mut sink = VecSink::default();
    let r = run(&mut robot, spacing, &opts, &mut sink, &mut NoProgress).unwrap();
    (r, sink.0)
}

#[test]
fn a_budgeted_quick_calibration_runs_every_stage() {
    let (r, events) = quick_budgeted(3);
    assert!(r.budget_exhausted);
    assert!(r.robot_seconds > 30.0, "{}", r.robot_seconds);
    // The budget cut the annealing short: fewer steps than the quick schedule's 15.
    let steps = events
        .iter()
        .filter(|(_, e)| matches!(e, Event::OptimizerStep { .. }))
        .count();
    assert!(steps < 15, "{steps} annealing steps");
    assert!(r.initial_speed > 0.1, "{r:?}");
    assert_eq!(r.sets.len(), 2);
    assert_eq!(r.sets[0].v_lo, 0.0);
    assert!((r.sets[0].v_hi - r.sets[1].v_lo).abs() < 1e-12);
    assert_eq!(r.response.requested.len(), 3);
    let has = |f: &dyn Fn(&Event) -> bool| events.iter().any(|(_, e)| f(e));
    assert!(has(&|e| matches!(e, Event::ParamsSent { .. })));
    assert!(has(&|e| matches!(e, Event::Measured { .. })));
    assert!(has(&|e| matches!(e, Event::MarkSeen { .. })));
    assert!(has(&|e| matches!(e, Event::StageFinished { .. })));
    // Robot time in the events never goes backwards.
    assert!(
        events
            .windows(2)
            .all(|w| w[1].0 + 1e-9 >= w[0].0 || matches!(w[1].1, Event::Interval { .. }))
    );

    // The races: stage 1's, then one per set, top interval first.
    let races: Vec<_> = events
        .iter()
        .filter_map(|(_, e)| match e {
            Event::Confirmed {
                candidates, chosen, ..
            } => Some((candidates.clone(), *chosen)),
            _ => None,
        })
        .collect();
    assert_eq!(races.len(), 3, "stage 1 and two sets");
    let (s1, chosen) = &races[0];
    let won = &s1[*chosen];
    assert_eq!(won.params, r.best_params);
    assert_eq!((won.mean, won.ci95), (r.best_speed, r.best_speed_ci95));
    assert_eq!(won.falls, 0);
    assert!(r.best_speed_ci95 > 0.0);
    let default = s1
        .iter()
        .find(|c| c.params == WalkParams::default())
        .expect("the default set races in stage 1");
    assert_eq!(default.mean, r.initial_speed);
    assert!(s1.iter().all(|c| c.lower() <= won.lower() || c.falls > 0));
    for (k, (race, chosen)) in races[1..].iter().enumerate() {
        // The top set (index 1) races first.
        let set = &r.sets[1 - k];
        assert_eq!(race[*chosen].params, set.params);
        assert_eq!(race[*chosen].mean_speeds, set.confirmed_speeds);
        assert!(race.iter().any(|c| c.label.contains("start")));
    }
    assert_eq!(r.response.set.len(), r.response.requested.len());
    for (v, k) in r.response.requested.iter().zip(&r.response.set) {
        let s = &r.sets[*k];
        assert!(
            *v >= s.v_lo - 1e-12 && *v <= s.v_hi + 1e-12,
            "{v} served by set {k}"
        );
    }
    assert_eq!(r.response.boundaries.len(), 1);
    assert_eq!(
        r.response.promise_met,
        r.response.max_jump <= r.response.jump_limit
    );

    let profile = profile_of(&r, "hard", "sim-ers7");
    profile.validate("test").unwrap();
    let mid_low = 0.5 * r.sets[0].v_hi;
    assert_eq!(
        profile.set_for(WalkMode::Forward, mid_low),
        Some(&r.sets[0].params)
    );
    assert_eq!(
        profile.set_for(WalkMode::Forward, r.sets[1].v_hi),
        Some(&r.sets[1].params)
    );
}

#[test]
fn a_flat_battery_pauses_an_attended_run_and_stops_an_unattended_one() {
    use std::sync::Arc;
    use walkcal_core::control::{Controlled, RunControl};
    use walkcal_core::robot::RobotError;
    let low = || {
        // Walking drains 0.0002 a second: the 10 % limit is crossed within a few seconds.
        let mut cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 2);
        cfg.battery_frac = 0.1008;
        SimRobot::new(cfg)
    };
    // Unattended: an error that says why, the robot standing.
    let mut robot = low();
    let mut sink = VecSink::default();
    let err = Measurer::new(&mut robot, WalkMode::Forward, 0.2, MeasureConfig::default())
        .measure(&WalkParams::default(), 0.2, &mut sink)
        .unwrap_err();
    assert!(
        matches!(&err, RobotError::Unsafe(m) if m.starts_with("battery at 10 % is below the 10 % limit")),
        "{err}"
    );
    // Attended: the run pauses with a note, and finishes once the operator resumes.
    let control = Arc::new(RunControl::new());
    let c = control.clone();
    let worker = std::thread::spawn(move || {
        let mut sim = low();
        let mut robot = Controlled::new(&mut sim, c);
        let mut sink = VecSink::default();
        let m = Measurer::new(&mut robot, WalkMode::Forward, 0.2, MeasureConfig::default())
            .measure(&WalkParams::default(), 0.2, &mut sink);
        (m, sink)
    });
    let t0 = std::time::Instant::now();
    while !control.paused() && t0.elapsed() < std::time::Duration::from_secs(120) {
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(control.paused(), "the run paused by itself");
    control.set_paused(false);
    let (m, sink) = worker.join().unwrap();
    let m = m.expect("the measurement finishes after the resume");
    assert!(m.value > 0.1 && !m.fell, "{m:?}");
    assert!(sink.0.iter().any(|(_, e)| matches!(
        e,
        Event::Note { message } if message.starts_with("paused: battery at 10 %")
    )));
}

#[test]
fn a_set_that_tips_the_robot_stumbles_and_a_wobbling_one_is_unsafe() {
    let tipping = crate::common::tipping_set();
    let mut robot = SimRobot::new(SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 2));
    let mut sink = VecSink::default();
    let (m, stumbles, falls) = {
        let mut m = Measurer::new(&mut robot, WalkMode::Forward, 0.2, MeasureConfig::default());
        m.phase = "sweep";
        let r = m.measure(&tipping, 0.3, &mut sink).unwrap();
        (r, m.stumbles_per_stage.clone(), m.falls)
    };
    assert!(m.stumbled && !m.fell && m.unsafe_walk(), "{m:?}");
    assert_eq!(m.value, 0.0);
    assert_eq!(falls, 0);
    assert_eq!(stumbles.get("sweep"), Some(&1));
    // Caught on its feet, away from the start (nobody carried it back), in a few seconds.
    let g = robot.ground_truth().unwrap();
    assert!(
        !g.fallen && g.roll_rad.abs() < 0.2 && g.pitch_rad.abs() < 0.2,
        "{g:?}"
    );
    assert!(g.x_m > 0.05, "{g:?}");
    assert!(m.robot_seconds < 10.0, "{}", m.robot_seconds);

    // The default set walks well inside the default margin, and past a margin of 3 degrees.
    let default_set = |max_tilt_rad: Option<f64>| {
        let mut robot = SimRobot::new(SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 2));
        let cfg = MeasureConfig {
            max_tilt_rad,
            ..MeasureConfig::default()
        };
        Measurer::new(&mut robot, WalkMode::Forward, 0.2, cfg)
            .measure(&WalkParams::default(), 0.2, &mut VecSink::default())
            .unwrap()
    };
    let safe = default_set(MeasureConfig::default().max_tilt_rad);
    assert!(!safe.unsafe_walk() && safe.value > 0.1, "{safe:?}");
    let peak = safe
        .peak_tilt_rad
        .expect("the simulated robot reports its tilt");
    assert!(peak > 0.05 && peak < 0.28, "{peak}");
    let strict = default_set(Some(0.05));
    assert!(
        strict.too_tilted && strict.unsafe_walk() && !strict.stumbled,
        "{strict:?}"
    );
    assert_eq!(
        strict.value, safe.value,
        "the margin judges the set, not its speed"
    );
    let off = default_set(None);
    assert!(!off.unsafe_walk());
}
