//! `walkcal sim walk`: let the simulated robot follow its layout for a while and compare what
//! its camera measured (mark timings) with ground truth over the same span.

use crate::{SimConfig, SimRobot, TruthSample};
use serde::Serialize;
use std::time::Instant;
use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::robot::{PassChange, Robot, RobotEventKind, WalkCommand};

/// The result of a simulated walk.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WalkReport {
    /// Surface name.
    pub surface: String,
    /// The walk parameters used.
    pub params: WalkParams,
    /// Walk mode.
    pub mode: WalkMode,
    /// Requested speed (m/s, or rad/s).
    pub requested_speed: f64,
    /// Marks the camera timed while measuring.
    pub marks_detected: usize,
    /// Marks the timing point truly passed while measuring that the camera did not time.
    pub marks_missed: usize,
    /// Timings with no true mark near them (false blobs).
    pub marks_false: usize,
    /// Mean speed from mark timings (m/s, or rad/s): spacing over time between consecutive marks
    /// of one pass, intervals far from the pass median left out.
    pub mark_speed_mean: f64,
    /// Mean ground-truth speed over exactly the intervals used for `mark_speed_mean`.
    pub truth_speed_mean: f64,
    /// Intervals used.
    pub intervals_used: usize,
    /// Ends of line reached (turnarounds).
    pub turnarounds: usize,
    /// Times the line was lost.
    pub line_lost: usize,
    /// True if the robot fell.
    pub fell: bool,
    /// True if the robot tipped and its fall guard stopped the walk (it stood from then on).
    pub stumbled: bool,
    /// Lowest and highest trunk height seen, m.
    pub trunk_height_min_m: f64,
    /// Highest trunk height seen, m.
    pub trunk_height_max_m: f64,
    /// Robot time walked, s.
    pub robot_seconds: f64,
    /// Wall time taken, s.
    pub wall_seconds: f64,
    /// robot_seconds / wall_seconds.
    pub realtime_factor: f64,
    /// Each pass's speeds over its own used intervals, in walking order: a set whose passes
    /// walk at two different speeds (a gait that settles, after each turnaround, into one of
    /// two ways of walking) shows here what its means average away.
    pub passes: Vec<PassSpeed>,
}

/// One pass of a simulated walk (see [`WalkReport::passes`]).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PassSpeed {
    /// Robot time of the pass's first used interval's start, s.
    pub start_s: f64,
    /// Intervals of the pass used (within its median's band).
    pub intervals_used: usize,
    /// Speed from the pass's mark timings (m/s, or rad/s).
    pub mark_speed: f64,
    /// Ground-truth speed over the same intervals (m/s, or rad/s).
    pub truth_speed: f64,
}

/// Walks `mode` at `speed` for `seconds` of robot time with `params` (taken after standing up
/// in the default stance) and reports.
pub fn run_walk(
    cfg: SimConfig,
    params: WalkParams,
    mode: WalkMode,
    speed: f64,
    seconds: f64,
) -> WalkReport {
    let mut cfg = cfg;
    cfg.record_truth = true;
    let surface = cfg.surface.name.clone();
    let spacing = cfg.layout.mark_spacing();
    // The robot stands up in the default stance, as its stand-up routine does (and as it does
    // after a fall), and then takes the set: placed straight-legged into a fast set's stance,
    // some sets tip it over before it has taken a step, which no robot on a field would do.
    let mut robot = SimRobot::new(cfg);
    robot
        .set_params(&params)
        .expect("sim walk's parameters were checked against their ranges when read");
    let wall = Instant::now();
    robot
        .walk(WalkCommand::FollowLine { mode, speed })
        .expect("a fresh simulated robot accepts a walk");
    let mut marks: Vec<(f64, usize)> = Vec::new(); // (time, pass index)
    let mut pass = 0usize;
    let (mut turnarounds, mut line_lost) = (0, 0);
    let (mut zmin, mut zmax) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut fell = false;
    let mut stumbled = false;
    let chunk: f64 = 0.1;
    let mut t = 0.0;
    while t < seconds - 1e-9 {
        let dt = chunk.min(seconds - t);
        for e in robot.advance(dt).unwrap_or_default() {
            match e.kind {
                RobotEventKind::MarkCrossed => marks.push((e.t_s, pass)),
                RobotEventKind::Pass { change } => {
                    pass += 1;
                    match change {
                        PassChange::EndOfLine => turnarounds += 1,
                        PassChange::LineLost => line_lost += 1,
                        _ => {}
                    }
                }
                RobotEventKind::Fault { .. } => fell |= robot.fallen(),
                RobotEventKind::Stumbled { .. } => stumbled = true,
                _ => {}
            }
        }
        if let Some(gt) = robot.ground_truth() {
            zmin = zmin.min(gt.z_m);
            zmax = zmax.max(gt.z_m);
        }
        t += dt;
    }
    let wall_s = wall.elapsed().as_secs_f64();
    let truth = robot.truth();
    let (_, missed, false_marks) = match_marks(&robot, &marks, truth);
    // Intervals within a pass, filtered against the pass median.
    let mut used: Vec<(f64, f64)> = Vec::new();
    let mut pass_ends: Vec<usize> = Vec::new();
    for p in 0..=pass {
        let ts: Vec<f64> = marks.iter().filter(|m| m.1 == p).map(|m| m.0).collect();
        let dts: Vec<f64> = ts.windows(2).map(|w| w[1] - w[0]).collect();
        if dts.is_empty() {
            continue;
        }
        let mut sorted = dts.clone();
        sorted.sort_by(f64::total_cmp);
        let med = sorted[sorted.len() / 2];
        for (w, dt) in ts.windows(2).zip(&dts) {
            if *dt > 0.7 * med && *dt < 1.4 * med {
                used.push((w[0], w[1]));
            }
        }
        if pass_ends.last().map_or(0, |&e| e) < used.len() {
            pass_ends.push(used.len());
        }
    }
    let is_star = mode == WalkMode::Rotational;
    let (mark_speed, truth_speed) = speeds_over(truth, &used, spacing, is_star);
    let passes = pass_ends
        .iter()
        .scan(0, |from, &to| {
            let span = &used[*from..to];
            *from = to;
            let (mark_speed, truth_speed) = speeds_over(truth, span, spacing, is_star);
            Some(PassSpeed {
                start_s: span[0].0,
                intervals_used: span.len(),
                mark_speed,
                truth_speed,
            })
        })
        .collect();
    WalkReport {
        surface,
        params,
        mode,
        requested_speed: speed,
        marks_detected: marks.len(),
        marks_missed: missed,
        marks_false: false_marks,
        mark_speed_mean: mark_speed,
        truth_speed_mean: truth_speed,
        intervals_used: used.len(),
        turnarounds,
        line_lost,
        fell: fell || robot.fallen(),
        stumbled,
        trunk_height_min_m: zmin,
        trunk_height_max_m: zmax,
        robot_seconds: robot.time_s(),
        wall_seconds: wall_s,
        realtime_factor: robot.time_s() / wall_s.max(1e-9),
        passes,
    }
}

/// The speed from the mark timings and the ground-truth speed over the intervals `used`
/// (their start and end times, s; marks `spacing` apart, m or rad), 0 for none: the truth is
/// the trunk's straight-line distance (the heading's change for a star) over each interval.
fn speeds_over(
    truth: &[TruthSample],
    used: &[(f64, f64)],
    spacing: f64,
    is_star: bool,
) -> (f64, f64) {
    let total_dt: f64 = used.iter().map(|(a, b)| b - a).sum();
    if total_dt <= 0.0 {
        return (0.0, 0.0);
    }
    let truth_dist: f64 = used
        .iter()
        .map(|&(a, b)| {
            let (pa, pb) = (truth_at(truth, a), truth_at(truth, b));
            if is_star {
                (pb.yaw_unwrapped_rad - pa.yaw_unwrapped_rad).abs()
            } else {
                ((pb.x_m - pa.x_m).powi(2) + (pb.y_m - pa.y_m).powi(2)).sqrt()
            }
        })
        .sum();
    (
        spacing * used.len() as f64 / total_dt,
        truth_dist / total_dt,
    )
}

/// The ground-truth sample at robot time `t` (the first at or after it; the last if none).
pub(crate) fn truth_at(truth: &[TruthSample], t: f64) -> TruthSample {
    let i = truth.partition_point(|s| s.t_s < t);
    truth[i.min(truth.len() - 1)]
}

/// Matches timed marks with true crossings of the timing point over laid marks.
/// Returns (matched, missed, false).
fn match_marks(
    robot: &SimRobot,
    marks: &[(f64, usize)],
    truth: &[TruthSample],
) -> (usize, usize, usize) {
    use walkcal_core::venue::layout::Layout;
    let positions: Vec<f64> = match &robot.config().layout {
        Layout::Straight(l) => (0..l.mark_count)
            .filter_map(|k| l.mark_position(k))
            .collect(),
        Layout::Star(s) => (0..s.n_lines).filter_map(|k| s.line_angle(k)).collect(),
    };
    let star = matches!(robot.config().layout, Layout::Star(_));
    // The gait bob can swing the timing point back and forth over a mark: one crossing per
    // mark per second.
    let mut crossings: Vec<f64> = Vec::new();
    let mut last_cross: Vec<f64> = vec![f64::NEG_INFINITY; positions.len()];
    for w in truth.windows(2) {
        let (a, b) = (w[0], w[1]);
        if !(a.measuring && b.measuring) || a.timing_point.is_nan() || b.timing_point.is_nan() {
            continue;
        }
        for (k, &m) in positions.iter().enumerate() {
            let crossed = if star {
                // Count crossings of m + 2 pi k.
                let k0 = ((a.timing_point - m) / std::f64::consts::TAU).floor();
                let k1 = ((b.timing_point - m) / std::f64::consts::TAU).floor();
                k0 != k1
            } else {
                (a.timing_point - m).signum() != (b.timing_point - m).signum()
            };
            if crossed && b.t_s - last_cross[k] > 1.0 {
                crossings.push(b.t_s);
            }
            if crossed {
                last_cross[k] = b.t_s;
            }
        }
    }
    // Marks are timed when their near edge reaches the timing band, the truth when their
    // center crosses the timing pixel: allow for that lead.
    let mut gaps: Vec<f64> = crossings.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(f64::total_cmp);
    let tol = gaps.get(gaps.len() / 2).map_or(0.3, |g| 0.35 * g);
    let mut used = vec![false; marks.len()];
    let mut matched = 0;
    for c in &crossings {
        if let Some(i) = marks
            .iter()
            .enumerate()
            .filter(|(i, m)| !used[*i] && (m.0 - c).abs() < tol)
            .min_by(|x, y| (x.1.0 - c).abs().total_cmp(&(y.1.0 - c).abs()))
            .map(|(i, _)| i)
        {
            used[i] = true;
            matched += 1;
        }
    }
    (
        matched,
        crossings.len() - matched,
        used.iter().filter(|u| !**u).count(),
    )
}

/// The physical speed response without vision: walk open-loop at `velocity` for `warmup_s`,
/// then report the mean ground-truth speed over the next `seconds` (m/s along the path for
/// linear walks, rad/s for turning) and whether the robot fell. The path is measured stride
/// by stride (chords over one step period each), so the slow heading drift of an open-loop
/// walk, which a line-following robot corrects, does not shorten it. Used to check physics
/// accuracy and surface dependence.
pub fn open_loop_speed(
    cfg: SimConfig,
    params: WalkParams,
    velocity: walkcal_core::gait::BodyVelocity,
    warmup_s: f64,
    seconds: f64,
) -> (f64, bool) {
    let period = cfg.engine.step_period_s;
    // This measures the physics of the set: the fall guard, which would stop a walk that
    // tips, is off, and the robot stands in the set's stance from the start.
    let mut cfg = cfg;
    cfg.fall_guard_rad = None;
    let robot = SimRobot::with_params(cfg, params);
    let t = open_loop_truth(robot, period, velocity, warmup_s, seconds);
    let turning = velocity.forward_mps == 0.0 && velocity.lateral_mps == 0.0;
    (
        if turning {
            t.turn_radps.abs()
        } else {
            t.path_speed_mps
        },
        t.fell,
    )
}

/// What an open-loop walk really did, by ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct OpenLoopTruth {
    /// Mean speed along the path, stride by stride, m/s.
    pub path_speed_mps: f64,
    /// Mean turn rate (positive: to the left), rad/s.
    pub turn_radps: f64,
    /// The robot fell.
    pub fell: bool,
    /// The robot's fall guard stopped the walk (it stood from then on).
    pub stumbled: bool,
}

/// Walks `robot` open loop at `velocity` for `warmup_s`, then measures the next `seconds` by
/// ground truth: the path stride by stride (chords over `period` s each, see
/// [`open_loop_speed`]) and the turn.
pub fn open_loop_truth(
    mut robot: SimRobot,
    period: f64,
    velocity: walkcal_core::gait::BodyVelocity,
    warmup_s: f64,
    seconds: f64,
) -> OpenLoopTruth {
    let mut stumbled = false;
    let mut watch = |events: Vec<walkcal_core::robot::RobotEvent>| {
        stumbled |= events
            .iter()
            .any(|e| matches!(e.kind, RobotEventKind::Stumbled { .. }));
    };
    robot
        .walk(WalkCommand::Velocity(velocity))
        .expect("a fresh simulated robot accepts a walk");
    watch(robot.advance(warmup_s).unwrap_or_default());
    let yaw_a = robot.truth_yaw_unwrapped();
    let mut last = robot.ground_truth().expect("simulation has truth");
    let mut path_m = 0.0;
    let mut t = 0.0;
    while t < seconds - 1e-9 {
        let dt = period.min(seconds - t);
        watch(robot.advance(dt).unwrap_or_default());
        let now = robot.ground_truth().expect("simulation has truth");
        path_m += ((now.x_m - last.x_m).powi(2) + (now.y_m - last.y_m).powi(2)).sqrt();
        last = now;
        t += dt;
    }
    OpenLoopTruth {
        path_speed_mps: path_m / seconds,
        turn_radps: (robot.truth_yaw_unwrapped() - yaw_a) / seconds,
        fell: robot.fallen(),
        stumbled,
    }
}

/// A robot standing in the default stance that has been sent `params`, as a robot is when a
/// localization run or odometry sampling begins.
pub fn started_with(cfg: SimConfig, params: &WalkParams) -> SimRobot {
    let mut robot = SimRobot::new(cfg);
    robot
        .set_params(params)
        .expect("a fresh simulated robot accepts a set");
    robot
}

/// What `walkcal sim walk --open-loop` reports.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct OpenLoopReport {
    /// Surface name.
    pub surface: String,
    /// The walk parameters used.
    pub params: WalkParams,
    /// Walk mode.
    pub mode: WalkMode,
    /// Requested speed (m/s, or rad/s), no turn commanded for linear walks.
    pub requested_speed: f64,
    /// Robot time walked before the measured span, s.
    pub warmup_s: f64,
    /// The measured span, by ground truth.
    pub truth: OpenLoopTruth,
    /// Robot time walked, s.
    pub robot_seconds: f64,
}

/// Robot time an open-loop walk is given to start before it is measured, s.
pub const OPEN_LOOP_WARMUP_S: f64 = 2.0;

/// Walks `mode` open loop at `speed` (no line, no turn commanded for linear walks) for
/// [`OPEN_LOOP_WARMUP_S`] and then `seconds`, and reports the truth of the measured span: what
/// an odometry model should predict for that command. The robot starts as it does for a
/// localization run or odometry sampling: standing in the default stance, it is sent the set
/// and walks; its fall guard is on.
pub fn run_open_loop(
    cfg: SimConfig,
    params: WalkParams,
    mode: WalkMode,
    speed: f64,
    seconds: f64,
) -> OpenLoopReport {
    let surface = cfg.surface.name.clone();
    let period = cfg.engine.step_period_s;
    let mut v = walkcal_core::gait::BodyVelocity::default();
    match mode {
        WalkMode::Forward => v.forward_mps = speed,
        WalkMode::Lateral => v.lateral_mps = speed,
        WalkMode::Rotational => v.turn_radps = speed,
    }
    OpenLoopReport {
        surface,
        params,
        mode,
        requested_speed: speed,
        warmup_s: OPEN_LOOP_WARMUP_S,
        truth: open_loop_truth(
            started_with(cfg, &params),
            period,
            v,
            OPEN_LOOP_WARMUP_S,
            seconds,
        ),
        robot_seconds: OPEN_LOOP_WARMUP_S + seconds,
    }
}

/// One setting of `walkcal bench sim`.
#[derive(Debug, Clone, Serialize)]
pub struct SimBench {
    /// Physics steps per second of robot time.
    pub physics_hz: f64,
    /// Solver substeps per step.
    pub substeps: usize,
    /// The mass matrix is kept for all substeps of a step (see `PhysicsConfig`).
    pub mass_matrix_per_step: bool,
    /// Robot time simulated, s.
    pub robot_seconds: f64,
    /// Wall time, s.
    pub wall_seconds: f64,
    /// CPU time of the simulating thread, s (wall time where the system does not tell).
    pub cpu_seconds: f64,
    /// Robot seconds per wall second.
    pub rtf_wall: f64,
    /// Robot seconds per CPU second of the simulating thread: what one core gives, however
    /// loaded the machine is.
    pub rtf_cpu: f64,
    /// CPU time per physics step, microseconds (physics, engine and camera together).
    pub us_per_step: f64,
    /// Share of the wall time spent on the camera (render and vision).
    pub camera_share: f64,
}

/// What `walkcal bench sim` reports: the surface's settings and the reference side by side.
#[derive(Debug, Clone, Serialize)]
pub struct SimBenchReport {
    /// The surface walked.
    pub surface: String,
    /// At the surface's settings.
    pub settings: SimBench,
    /// At the reference settings.
    pub reference: SimBench,
    /// `settings.rtf_cpu / reference.rtf_cpu`.
    pub speedup_cpu: f64,
}

/// CPU time of the calling thread, s, from `/proc/thread-self/schedstat` (Linux); `None`
/// elsewhere.
fn thread_cpu_s() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: f64 = text.split_whitespace().next()?.parse().ok()?;
    Some(ns * 1e-9)
}

/// Runs the robot following the forward line on `surface` at 0.2 m/s on this thread (one
/// core) and measures its real-time factors.
pub fn bench_sim(
    surface: &walkcal_core::venue::surface::Surface,
    physics: crate::body::PhysicsConfig,
    seconds: f64,
) -> SimBench {
    let mut cfg = SimConfig::for_mode(surface.clone(), WalkMode::Forward, 1);
    cfg.physics = physics;
    let mut robot = SimRobot::new(cfg);
    robot
        .walk(WalkCommand::FollowLine {
            mode: WalkMode::Forward,
            speed: 0.2,
        })
        .expect("a fresh simulated robot accepts a walk");
    let cpu0 = thread_cpu_s();
    let started = Instant::now();
    let _ = robot.advance(seconds);
    let wall = started.elapsed().as_secs_f64();
    let cpu = match (cpu0, thread_cpu_s()) {
        (Some(a), Some(b)) if b > a => b - a,
        _ => wall,
    };
    let steps = seconds * physics.step_hz;
    SimBench {
        physics_hz: physics.step_hz,
        substeps: physics.solver_iterations,
        mass_matrix_per_step: physics.mass_matrix_per_step,
        robot_seconds: robot.time_s(),
        wall_seconds: wall,
        cpu_seconds: cpu,
        rtf_wall: robot.time_s() / wall.max(1e-9),
        rtf_cpu: robot.time_s() / cpu.max(1e-9),
        us_per_step: cpu / steps * 1e6,
        camera_share: robot.camera_wall_s() / wall.max(1e-9),
    }
}

/// One case of `walkcal bench accuracy`: a parameter set walked open loop, by several
/// physically different robots (seeds), at the settings under test and at the reference.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyCase {
    /// What the case walks.
    pub name: String,
    /// The walk parameters.
    pub params: WalkParams,
    /// The commanded body velocity.
    pub velocity: walkcal_core::gait::BodyVelocity,
    /// Mean speed over the seeds at the settings under test (m/s along the path, rad/s
    /// turning).
    pub speed: f64,
    /// Mean speed over the same seeds at the reference settings.
    pub reference_speed: f64,
    /// `|speed - reference_speed| / reference_speed`.
    pub error: f64,
    /// Each seed's speed at the settings under test.
    pub speeds: Vec<f64>,
    /// Each seed's speed at the reference.
    pub reference_speeds: Vec<f64>,
    /// The robot fell at either setting with some seed (the case then counts as failed).
    pub fell: bool,
}

/// What `walkcal bench accuracy` reports.
#[derive(Debug, Clone, Serialize)]
pub struct AccuracyReport {
    /// Surface name.
    pub surface: String,
    /// The settings under test.
    pub physics: crate::body::PhysicsConfig,
    /// The converged reference they are judged against.
    pub reference: crate::body::PhysicsConfig,
    /// The seeds (physically different robots) every case is walked with.
    pub seeds: Vec<u64>,
    /// Robot seconds walked before the measurement starts.
    pub warmup_s: f64,
    /// Robot seconds measured.
    pub seconds: f64,
    /// The cases.
    pub cases: Vec<AccuracyCase>,
    /// The largest relative error of any case (1.0 if a robot fell).
    pub max_error: f64,
    /// Wall time of the whole bench, s.
    pub wall_seconds: f64,
}

/// The cases of the accuracy bench: three forward sets (the default set and two others),
/// the default set walking sideways and turning.
pub(crate) fn accuracy_cases() -> Vec<(String, WalkParams, walkcal_core::gait::BodyVelocity)> {
    use walkcal_core::gait::BodyVelocity;
    let fwd = |v| BodyVelocity {
        forward_mps: v,
        ..Default::default()
    };
    vec![
        (
            "forward, default set".into(),
            WalkParams::default(),
            fwd(0.25),
        ),
        (
            "forward, tall set".into(),
            WalkParams::from_array([105.0, 100.0, 15.0, 15.0, 10.0, 10.0, 10.0, -10.0]),
            fwd(0.25),
        ),
        (
            "forward, high-lift set".into(),
            WalkParams::from_array([95.0, 90.0, 20.0, 20.0, 20.0, 20.0, 0.0, -20.0]),
            fwd(0.25),
        ),
        (
            "lateral, default set".into(),
            WalkParams::default(),
            BodyVelocity {
                lateral_mps: 0.12,
                ..Default::default()
            },
        ),
        (
            "turning, default set".into(),
            WalkParams::default(),
            BodyVelocity {
                turn_radps: 1.0,
                ..Default::default()
            },
        ),
    ]
}

/// Robot seconds each accuracy run walks before its speed is measured.
const ACCURACY_WARMUP_S: f64 = 2.0;
/// Robot seconds each accuracy run is measured over.
const ACCURACY_SECONDS: f64 = 10.0;

/// Each accuracy case's runs: per case (in [`accuracy_cases`] order), per seed, the open-loop
/// speed and whether the robot fell.
pub type AccuracyRuns = Vec<Vec<(f64, bool)>>;

/// Walks every accuracy case open loop at `physics` on `surface` with each of `seeds`, all
/// runs side by side on threads.
pub fn accuracy_runs(
    surface: &walkcal_core::venue::surface::Surface,
    physics: crate::body::PhysicsConfig,
    seeds: &[u64],
) -> AccuracyRuns {
    let cases = accuracy_cases();
    std::thread::scope(|scope| {
        let handles: Vec<Vec<_>> = cases
            .iter()
            .map(|(_, params, v)| {
                seeds
                    .iter()
                    .map(|&seed| {
                        let mut cfg = SimConfig::for_mode(surface.clone(), WalkMode::Forward, seed);
                        cfg.physics = physics;
                        let (params, v) = (*params, *v);
                        scope.spawn(move || {
                            open_loop_speed(cfg, params, v, ACCURACY_WARMUP_S, ACCURACY_SECONDS)
                        })
                    })
                    .collect()
            })
            .collect();
        handles
            .into_iter()
            .map(|hs| {
                hs.into_iter()
                    .map(|h| h.join().expect("a simulation thread does not panic"))
                    .collect()
            })
            .collect()
    })
}

/// Walks every accuracy case open loop at `physics` and at `reference` on `surface` with each
/// of `seeds` (all runs side by side on threads) and reports the relative errors of the mean
/// speeds. Some gaits are chaotic (any change of step size moves a single run's speed by a few
/// percent), so one run per setting would measure that chaos, not the settings' accuracy; the
/// seeds' physical variation makes the runs independent samples of what the set does.
pub fn bench_accuracy(
    surface: walkcal_core::venue::surface::Surface,
    physics: crate::body::PhysicsConfig,
    reference: crate::body::PhysicsConfig,
    seeds: &[u64],
) -> AccuracyReport {
    let started = Instant::now();
    let runs = std::thread::scope(|scope| {
        let slow = scope.spawn(|| accuracy_runs(&surface, reference, seeds));
        let fast = accuracy_runs(&surface, physics, seeds);
        (
            fast,
            slow.join().expect("a simulation thread does not panic"),
        )
    });
    let mut report = accuracy_report(&surface, physics, reference, seeds, &runs.0, &runs.1);
    report.wall_seconds = started.elapsed().as_secs_f64();
    report
}

/// The accuracy report of runs at `physics` (`fast`) against runs at `reference` (`slow`),
/// both from [`accuracy_runs`] with `seeds` (its wall time 0).
pub fn accuracy_report(
    surface: &walkcal_core::venue::surface::Surface,
    physics: crate::body::PhysicsConfig,
    reference: crate::body::PhysicsConfig,
    seeds: &[u64],
    fast: &AccuracyRuns,
    slow: &AccuracyRuns,
) -> AccuracyReport {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let cases: Vec<AccuracyCase> = accuracy_cases()
        .into_iter()
        .zip(fast.iter().zip(slow))
        .map(|((name, params, velocity), (fast, slow))| {
            let speeds: Vec<f64> = fast.iter().map(|r| r.0).collect();
            let reference_speeds: Vec<f64> = slow.iter().map(|r| r.0).collect();
            let (speed, reference_speed) = (mean(&speeds), mean(&reference_speeds));
            AccuracyCase {
                name,
                params,
                velocity,
                speed,
                reference_speed,
                error: (speed - reference_speed).abs() / reference_speed.abs().max(1e-9),
                speeds,
                reference_speeds,
                fell: fast.iter().chain(slow).any(|r| r.1),
            }
        })
        .collect();
    let max_error = cases
        .iter()
        .map(|c| if c.fell { 1.0 } else { c.error })
        .fold(0.0, f64::max);
    AccuracyReport {
        surface: surface.name.clone(),
        physics,
        reference,
        seeds: seeds.to_vec(),
        warmup_s: ACCURACY_WARMUP_S,
        seconds: ACCURACY_SECONDS,
        cases,
        max_error,
        wall_seconds: 0.0,
    }
}
