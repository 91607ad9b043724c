//! Invariants of the calibration engine on the simulated robot (issue 3):
//! - a measurement times real marks, rejects the interval a missing mark doubles (as an event
//!   with its reason) and agrees with ground truth;
//! - the robot-time budget is a hard limit: a quick calibration given 1 minute stops with a
//!   sentence saying so within one measurement of it, and hands nothing over (that every
//!   stage runs, the races, the sets and the response table agree, and a budget that can pay
//!   for the run is kept, is shown on the scripted robot in `walkcal_core::calibrate`);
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
use walkcal_core::calibrate::{CalibrationOptions, NoProgress, run};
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

/// The TUI's smallest budget on the simulated robot: a quick calibration given 1 minute of
/// robot time stops with one sentence saying so, having used at most the minute and the one
/// measurement under way when it ran out, and hands nothing over.
#[test]
fn a_one_minute_budget_stops_a_quick_calibration_within_one_measurement_of_it() {
    let cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 3);
    let spacing = cfg.layout.mark_spacing();
    let mut robot = SimRobot::new(cfg);
    let mut opts = CalibrationOptions::quick(WalkMode::Forward, 2, 3);
    opts.budget_s = Some(60.0);
    let mut sink = VecSink::default();
    let err = run(&mut robot, spacing, &opts, &mut sink, &mut NoProgress).unwrap_err();
    assert!(err.to_string().contains("budget of 1.0 min"), "{err}");
    let times: Vec<f64> = sink
        .0
        .iter()
        .filter_map(|(_, e)| match e {
            Event::Measured { robot_seconds, .. } => Some(*robot_seconds),
            _ => None,
        })
        .collect();
    let (used, longest) = (
        times.iter().sum::<f64>(),
        times.iter().copied().fold(0.0, f64::max),
    );
    assert!(
        used <= 60.0 + longest,
        "{used} s used (longest {longest} s)"
    );
    assert!(
        !sink
            .0
            .iter()
            .any(|(_, e)| matches!(e, Event::Confirmed { .. }))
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
