//! Invariant: the odometry table's own turn of a linear walk is measured by the robot's
//! camera (the own-turn probes: open-loop legs while it watches the line) and agrees with the
//! walk's open-loop ground truth (sideways: within 20 % at every row; forward, a walk that
//! hardly turns: within 20 % or 0.005 rad/s), where the heading loop's figure, which the table
//! took before, is further off; every probe is logged with its robot time, which the table's
//! robot time includes.

use walkcal_core::gait::{BodyVelocity, WalkMode, WalkParams};
use walkcal_core::odometry::{OdometryPlan, sample};
use walkcal_core::session::{Event, VecSink};
use walkcal_core::venue::surface::Surface;
use walkcal_sim::simwalk::{open_loop_truth, started_with};
use walkcal_sim::{SimConfig, SimRobot};

/// The sideways set a full calibration on hard handed over (seed 1, session 11's profile).
fn calibrated_sideways_set() -> WalkParams {
    WalkParams::from_toml_str(
        "hf_mm = 81.0\nhb_mm = 84.8891138553031\nhdf_mm = 11.794308207163764\n\
         hdb_mm = 2.0000000000000004\nfso_mm = 40.0\nbso_mm = 35.958211887097725\n\
         ffo_mm = 47.76546422302917\nbfo_mm = -31.999999999999996\n",
    )
    .expect("a valid set")
}

/// The robots a forward walk's true turn is the mean of.
const FORWARD_TRUTH_SEEDS: [u64; 8] = [101, 102, 103, 104, 105, 106, 107, 108];

/// The walk's true turn at a request of `mode` (forward or sideways): 20 s of open-loop
/// walking after a 2 s start (from the default stance, as odometry sampling starts), the mean
/// of two robots.
fn true_turn(mode: WalkMode, params: WalkParams, v: f64) -> f64 {
    true_turn_of(mode, params, v, &[101, 102])
}

/// [`true_turn`], the mean of the robots `seeds`.
fn true_turn_of(mode: WalkMode, params: WalkParams, v: f64, seeds: &[u64]) -> f64 {
    let cmd = match mode {
        WalkMode::Forward => BodyVelocity {
            forward_mps: v,
            ..Default::default()
        },
        _ => BodyVelocity {
            lateral_mps: v,
            ..Default::default()
        },
    };
    seeds
        .iter()
        .map(|&seed| {
            let cfg = SimConfig::for_mode(Surface::hard(), mode, seed);
            let period = cfg.engine.step_period_s;
            let t = open_loop_truth(started_with(cfg, &params), period, cmd, 2.0, 20.0);
            assert!(!t.fell && !t.stumbled, "{t:?}");
            t.turn_radps
        })
        .sum::<f64>()
        / seeds.len() as f64
}

#[test]
fn a_sideways_walks_own_turn_is_the_cameras_and_matches_the_truth() {
    let plan = OdometryPlan {
        speeds: 2,
        repeats: 2,
        low_frac: 0.5,
        ..OdometryPlan::default()
    };
    for (name, params, top) in [
        ("calibrated", calibrated_sideways_set(), 0.12),
        ("default", WalkParams::default(), 0.08),
    ] {
        let mut robot = SimRobot::new(SimConfig::for_mode(Surface::hard(), WalkMode::Lateral, 1));
        let mut sink = VecSink::default();
        let table = sample(
            &mut robot,
            0.2,
            WalkMode::Lateral,
            top,
            &|_| params,
            &plan,
            &mut sink,
        )
        .expect("the simulated robot samples");
        let (probes, measured) = probe_and_measured_s(&sink);
        assert!(
            probes.len() >= 2 && probes.iter().all(|s| *s > 1.0),
            "{name}: {probes:?}"
        );
        assert!(
            (table.robot_seconds - measured - probes.iter().sum::<f64>()).abs() < 1e-6,
            "{name}: robot time {} = measurements {measured} + probes {probes:?}",
            table.robot_seconds
        );
        for r in &table.rows {
            let truth = true_turn(WalkMode::Lateral, params, r.requested);
            let (model, hold) = (r.yaw_drift_radps, r.heading_hold_radps);
            assert!(r.own_turn_probes >= 1, "{name} {r:?}");
            assert!(
                (model - truth).abs() <= 0.2 * truth.abs(),
                "{name} at {:.3}: modelled {model:.4} rad/s, truth {truth:.4}",
                r.requested
            );
            assert!(
                (model - truth).abs() < (hold - truth).abs(),
                "{name} at {:.3}: modelled {model:.4}, heading loop {hold:.4}, truth {truth:.4}",
                r.requested
            );
        }
    }
}

/// The robot time of every own-turn probe in `sink`, and of every measurement.
fn probe_and_measured_s(sink: &VecSink) -> (Vec<f64>, f64) {
    let (mut probes, mut measured) = (Vec::new(), 0.0);
    for (_, e) in &sink.0 {
        match e {
            Event::OwnTurnProbed { robot_seconds, .. } => probes.push(*robot_seconds),
            Event::Measured { robot_seconds, .. } => measured += robot_seconds,
            _ => {}
        }
    }
    (probes, measured)
}

#[test]
fn a_forward_walks_own_turn_is_the_cameras_pooled_and_matches_the_truth() {
    // The default set near its top, where its heading loop needs a mean turn of 0.01-0.03
    // rad/s to hold a line that the walk, left alone, leaves at a few thousandths.
    let plan = OdometryPlan {
        speeds: 6,
        repeats: 2,
        low_frac: 0.67,
        ..OdometryPlan::default()
    };
    let params = WalkParams::default();
    let mut robot = SimRobot::new(SimConfig::for_mode(Surface::hard(), WalkMode::Forward, 1));
    let mut sink = VecSink::default();
    let table = sample(
        &mut robot,
        0.2,
        WalkMode::Forward,
        0.3,
        &|_| params,
        &plan,
        &mut sink,
    )
    .expect("the simulated robot samples");
    let (probes, measured) = probe_and_measured_s(&sink);
    assert!(
        !probes.is_empty() && probes.len() <= 2 * table.rows.len(),
        "{probes:?}"
    );
    assert!(
        (table.robot_seconds - measured - probes.iter().sum::<f64>()).abs() < 1e-6,
        "robot time {} = measurements {measured} + probes {probes:?}",
        table.robot_seconds
    );
    // The yardstick: the forward walk's turn differs from robot to robot by far more than it
    // changes with speed (here 0.007 rad/s sd over robots 101-110 at every request from 0.2 to
    // 0.3 m/s, where the ten robots' mean goes from +0.0004 to +0.0031 rad/s, and robots 101
    // and 102 alone read -0.0019 over the six rows), so it is the mean of eight robots at
    // the lowest and the highest row, a line between them for the rows in between.
    let (lo, hi) = (
        table.rows[0].requested,
        table.rows[table.rows.len() - 1].requested,
    );
    let (t_lo, t_hi) = (
        true_turn_of(WalkMode::Forward, params, lo, &FORWARD_TRUTH_SEEDS),
        true_turn_of(WalkMode::Forward, params, hi, &FORWARD_TRUTH_SEEDS),
    );
    let mut loop_worse = 0;
    for r in &table.rows {
        let truth = t_lo + (t_hi - t_lo) * (r.requested - lo) / (hi - lo);
        let (model, hold) = (r.yaw_drift_radps, r.heading_hold_radps);
        assert!(r.own_turn_pooled >= 1, "{r:?}");
        assert!(
            (model - truth).abs() <= (0.2 * truth.abs()).max(0.005),
            "at {:.3}: modelled {model:.4} rad/s, truth {truth:.4}",
            r.requested
        );
        loop_worse += usize::from((hold - truth).abs() > (model - truth).abs());
    }
    assert!(
        loop_worse >= 4,
        "the heading loop's figure is further off at {loop_worse} of 6 rows: {:?}",
        table.rows
    );
}
