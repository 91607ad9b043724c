//! Invariants of the simulated robot's physical variation and costs (issue 15):
//! - two seeds walk physically different paths even with the camera out of the loop (an
//!   open-loop velocity walk ends at different true poses), and one seed repeats exactly;
//! - the idealized robot (no variation) walks the same path whatever its seed;
//! - a fall is charged (on a robot without the fall guard): the operator's pick-up costs its
//!   20 s of robot time, counted as a fall with that time in the measurement, the measurer's
//!   account and the log;
//! - robot variants differ physically: a weak left hind leg changes the walk;
//! - a run-down battery is swapped before what needs a charged one: the simulated operator's
//!   swap costs its minute of robot time (in the measurer's account and in the log: a
//!   replay of the events counts what the measurer counted), says so, and the robot
//!   reports a charged battery and walks the set faster than it did on
//!   the run-down one; a charged battery is left alone.

use walkcal_core::calibrate::measurer::{MeasureConfig, Measurer};
use walkcal_core::gait::{BodyVelocity, WalkMode, WalkParams};
use walkcal_core::robot::{Robot, WalkCommand};
use walkcal_core::session::{Event, VecSink};
use walkcal_core::venue::surface::Surface;
use walkcal_sim::variant::Variant;
use walkcal_sim::{SimConfig, SimRobot};

/// Where an open-loop walk (0.2 m/s forward, turning 0.3 rad/s) of 8 robot seconds ends:
/// x, y (m) and heading (rad), as ground truth.
fn end_pose(cfg: SimConfig) -> (f64, f64, f64) {
    let mut robot = SimRobot::new(cfg);
    robot
        .walk(WalkCommand::Velocity(BodyVelocity {
            forward_mps: 0.2,
            lateral_mps: 0.0,
            turn_radps: 0.3,
        }))
        .unwrap();
    robot.advance(8.0).unwrap();
    let g = robot.ground_truth().unwrap();
    (g.x_m, g.y_m, robot.truth_yaw_unwrapped())
}

fn cfg(seed: u64) -> SimConfig {
    SimConfig::for_mode(Surface::hard(), WalkMode::Forward, seed)
}

#[test]
fn seeds_walk_physically_different_paths_and_a_seed_repeats() {
    let (a, a2, b) = (end_pose(cfg(1)), end_pose(cfg(1)), end_pose(cfg(2)));
    assert_eq!(a, a2, "the same seed walks the same path");
    let apart = ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt();
    assert!(
        apart > 0.005,
        "seeds 1 and 2 end {apart} m apart: {a:?} {b:?}"
    );
    // The walk itself is the same walk: the seeds differ by centimeters, not meters.
    assert!(apart < 0.5, "{a:?} {b:?}");
    // Without variation every seed walks one physical path (the camera is not in the loop).
    let ideal = |s| end_pose(cfg(s).idealized());
    assert_eq!(ideal(1), ideal(2));
}

#[test]
fn a_fall_costs_the_operators_pick_up_time_and_is_counted() {
    // A robot without the fall guard (which would catch this set: see sim_physics).
    let mut c = cfg(4);
    c.fall_guard_rad = None;
    let mut robot = SimRobot::new(c);
    let spacing = robot.config().layout.mark_spacing();
    // A set that tips the robot over within seconds at the top request.
    let tipping = WalkParams::from_array([125.0, 125.0, 40.0, 40.0, -15.0, -15.0, 50.0, 40.0]);
    let mut m = Measurer::new(
        &mut robot,
        WalkMode::Forward,
        spacing,
        MeasureConfig::default(),
    );
    let mut sink = VecSink::default();
    let r = m.measure(&tipping, 0.3, &mut sink).unwrap();
    assert!(r.fell && r.value == 0.0, "{r:?}");
    assert_eq!(m.falls, 1);
    assert!(
        (20.0..21.5).contains(&m.fall_robot_seconds),
        "pick-up took {} robot s",
        m.fall_robot_seconds
    );
    assert!(r.robot_seconds >= m.fall_robot_seconds, "{r:?}");
    assert!(m.robot_seconds_used >= m.fall_robot_seconds);
    assert!(sink.0.iter().any(|(_, e)| matches!(
        e,
        Event::Note { message } if message.contains("put back at its start (fall 1: 2")
    )));
    // The operator set it down at its start, and it stands (settling moves the trunk over its
    // feet by a few cm).
    let fell_at = m.robot_seconds_used;
    drop(m);
    let g = robot.ground_truth().unwrap();
    assert!(robot.time_s() >= fell_at && robot.time_s() > 20.0);
    assert!(
        g.x_m.abs() < 0.1 && g.y_m.abs() < 0.1 && g.z_m > 0.08,
        "{g:?}"
    );
}

#[test]
fn a_weak_hind_leg_changes_the_walk() {
    let speed = |v: &str| {
        let c = cfg(3).with_variant(&Variant::resolve(v).unwrap());
        walkcal_sim::simwalk::open_loop_speed(
            c,
            WalkParams::default(),
            BodyVelocity {
                forward_mps: 0.3,
                ..Default::default()
            },
            2.0,
            8.0,
        )
        .0
    };
    let (healthy, weak) = (speed("healthy"), speed("weak-left-hind"));
    assert!(
        weak < 0.9 * healthy,
        "weak left hind {weak:.3} vs healthy {healthy:.3} m/s"
    );
}

#[test]
fn a_run_down_battery_is_swapped_for_a_charged_one_at_the_operators_cost() {
    let mut c = cfg(5);
    c.battery_frac = 0.3;
    c.motor_temperature_c = 48.0;
    let mut robot = SimRobot::new(c);
    let spacing = robot.config().layout.mark_spacing();
    let set = WalkParams::default();
    let mut m = Measurer::new(
        &mut robot,
        WalkMode::Forward,
        spacing,
        MeasureConfig::default(),
    );
    let mut sink = VecSink::default();
    let run_down = m.measure(&set, 0.3, &mut sink).unwrap();
    assert!(run_down.value > 0.0, "{run_down:?}");
    // What the robot reported is what a speed measured now says it holds for.
    let (b, t) = m.last_status();
    assert!(b.is_some_and(|b| (0.28..0.3).contains(&b)), "{b:?}");
    assert!(t.is_some_and(|t| (47.0..49.0).contains(&t)), "{t:?}");
    let before = m.robot_seconds_used;
    m.charge_battery("the test", &mut sink).unwrap();
    let took = m.robot_seconds_used - before;
    assert!(
        (walkcal_sim::BATTERY_SWAP_S..walkcal_sim::BATTERY_SWAP_S + 1.5).contains(&took),
        "the swap took {took} robot s"
    );
    assert!(sink.0.iter().any(|(_, e)| matches!(
        e,
        Event::Note { message } if message.contains("the battery was at 30 %: a charged one was put in before the test")
    )));
    let charged = m.measure(&set, 0.3, &mut sink).unwrap();
    // A replay of the log counts the robot time the measurer counted, the swap included.
    let mut replayed = walkcal_core::session::state::SessionState::new();
    for (t, e) in &sink.0 {
        replayed.apply(*t, e);
    }
    assert!(
        (replayed.summary().robot_seconds - m.robot_seconds_used).abs() < 1e-9,
        "replayed {} robot s, measured {}",
        replayed.summary().robot_seconds,
        m.robot_seconds_used
    );
    // The swap took a minute with the motors off: they cooled a little.
    let (b, t) = m.last_status();
    assert!(b.is_some_and(|b| b > 0.98), "{b:?}");
    assert!(t.is_some_and(|t| (45.0..48.0).contains(&t)), "{t:?}");
    assert!(
        m.robot_state()
            .starts_with("on a battery at 100 %, motors at 4"),
        "{}",
        m.robot_state()
    );
    // The torque follows the supply: 0.92 of it at 30 % charge (Costs::strength).
    assert!(
        charged.value > run_down.value * 1.02,
        "run down {} m/s, charged {} m/s",
        run_down.value,
        charged.value
    );
    // Charged now: asking again changes nothing.
    let (notes, used) = (sink.0.len(), m.robot_seconds_used);
    m.charge_battery("the test", &mut sink).unwrap();
    assert_eq!((sink.0.len(), m.robot_seconds_used), (notes, used));
    drop(m);
    let reported = robot
        .advance(1.0)
        .unwrap()
        .into_iter()
        .find_map(|e| match e.kind {
            walkcal_core::robot::RobotEventKind::Status { battery_frac, .. } => Some(battery_frac),
            _ => None,
        })
        .unwrap();
    assert!(reported > 0.98, "battery {reported}");
}
