//! Invariant: the odometry table's own turn of a sideways walk is measured by the robot's
//! camera (the own-turn probes: open-loop legs while it watches the line) and agrees with the
//! walk's open-loop ground truth within 20 % at every row, where the heading loop's figure,
//! which the table took before, is further off; every probe is logged with its robot time,
//! which the table's robot time includes.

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

/// The walk's true turn at a sideways request: 20 s of open-loop walking after a 2 s start
/// (from the default stance, as odometry sampling starts), the mean of two robots.
fn true_turn(params: WalkParams, v: f64) -> f64 {
    let cmd = BodyVelocity {
        lateral_mps: v,
        ..Default::default()
    };
    [101, 102]
        .iter()
        .map(|&seed| {
            let cfg = SimConfig::for_mode(Surface::hard(), WalkMode::Lateral, seed);
            let period = cfg.engine.step_period_s;
            let t = open_loop_truth(started_with(cfg, &params), period, cmd, 2.0, 20.0);
            assert!(!t.fell && !t.stumbled, "{t:?}");
            t.turn_radps
        })
        .sum::<f64>()
        / 2.0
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
        let probes: Vec<f64> = sink
            .0
            .iter()
            .filter_map(|(_, e)| match e {
                Event::OwnTurnProbed { robot_seconds, .. } => Some(*robot_seconds),
                _ => None,
            })
            .collect();
        let measured: f64 = sink
            .0
            .iter()
            .filter_map(|(_, e)| match e {
                Event::Measured { robot_seconds, .. } => Some(*robot_seconds),
                _ => None,
            })
            .sum();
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
            let truth = true_turn(params, r.requested);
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
