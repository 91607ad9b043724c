//! Localization on the field (METHOD.md stage 4): what calibration buys. The simulated robot
//! walks the paper's three test trajectories on commanded velocities; an EKF predicts from an
//! odometry model and corrects from the landmarks the head camera sees; the error against the
//! simulator's ground truth is the figure of merit.

pub mod ekf;

use crate::event::{Event, EventSink};
use crate::gait::{BodyVelocity, WalkMode, WalkParams};
use crate::odometry::OdometryModel;
use crate::robot::{Robot, RobotError, WalkCommand};
use ekf::{BiasEkf, wrap};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// One landmark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Landmark {
    /// Unique name.
    pub name: String,
    /// "beacon" or "goal".
    pub kind: String,
    /// Its colors, as the camera tells it apart.
    pub color: String,
    /// Position, m (field center at 0, 0; x along the length).
    pub x_m: f64,
    /// Position, m.
    pub y_m: f64,
}

/// The field and its landmarks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Field {
    /// Length (x), m.
    pub length_m: f64,
    /// Width (y), m.
    pub width_m: f64,
    /// The landmarks.
    #[serde(rename = "landmark")]
    pub landmarks: Vec<Landmark>,
}

impl Default for Field {
    /// 6 m x 4 m, two beacons of unique colors beside the center line, two goals of
    /// different colors at the ends.
    fn default() -> Self {
        let lm = |name: &str, kind: &str, color: &str, x_m: f64, y_m: f64| Landmark {
            name: name.into(),
            kind: kind.into(),
            color: color.into(),
            x_m,
            y_m,
        };
        Self {
            length_m: 6.0,
            width_m: 4.0,
            landmarks: vec![
                lm("beacon-left", "beacon", "pink over yellow", 0.0, 2.2),
                lm("beacon-right", "beacon", "yellow over pink", 0.0, -2.2),
                lm("goal-blue", "goal", "blue", 3.0, 0.0),
                lm("goal-yellow", "goal", "yellow", -3.0, 0.0),
            ],
        }
    }
}

/// Errors about fields and localization runs.
#[derive(Debug, thiserror::Error)]
pub enum LocalizeError {
    /// The field file could not be read.
    #[error("field {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The field file is not valid.
    #[error("field {path}, {detail}")]
    Parse {
        /// The file.
        path: String,
        /// Line and message, or the field at fault.
        detail: String,
    },
    /// The robot failed.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// The robot reports no ground truth to score the filter against.
    #[error("the robot reports no ground truth: localization runs are scored on a simulated robot")]
    NoTruth,
    /// A session log's localization events do not make a run.
    #[error("line {line}: {message}")]
    Log {
        /// Line of the log.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

impl Field {
    /// Reads and checks a field TOML (`path` names it in errors).
    pub fn from_toml_str(text: &str, path: &str) -> Result<Self, LocalizeError> {
        let bad = |detail: String| LocalizeError::Parse {
            path: path.into(),
            detail,
        };
        let f: Field =
            toml::from_str(text).map_err(|e| bad(crate::gait::describe_toml_error(&e, text)))?;
        if !(f.length_m.is_finite() && f.length_m > 0.0 && f.width_m.is_finite() && f.width_m > 0.0)
        {
            return Err(bad("field `length_m` and `width_m` must be above 0".into()));
        }
        if f.landmarks.is_empty() {
            return Err(bad("has no [[landmark]]".into()));
        }
        for (i, l) in f.landmarks.iter().enumerate() {
            if !(l.x_m.is_finite() && l.y_m.is_finite()) {
                return Err(bad(format!("field `landmark[{i}]` position is not finite")));
            }
            if f.landmarks[..i].iter().any(|o| o.name == l.name) {
                return Err(bad(format!(
                    "field `landmark[{i}].name` {} is not unique",
                    l.name
                )));
            }
        }
        Ok(f)
    }

    /// Reads a field file.
    pub fn load(path: &std::path::Path) -> Result<Self, LocalizeError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| LocalizeError::Io {
            path: p.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &p)
    }
}

/// How the head camera sees landmarks: within its field of view, up to a range, missed more
/// often and measured less well the farther they are. The head scans, as a legged robot's does
/// between line-following tasks: it pans to and fro (a triangle wave of `pan_amplitude_rad`
/// either side of straight ahead, once every `pan_period_s`), so landmarks to the side come
/// into view; bearings are reported in the body frame (the pan is the head's own joint angle,
/// which the robot knows).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LandmarkCamera {
    /// Horizontal field of view, rad.
    pub fov_rad: f64,
    /// Farther than this, a landmark is too small to see, m.
    pub max_range_m: f64,
    /// Range error (from apparent size) per m of range.
    pub range_sigma_per_m: f64,
    /// Bearing error, rad.
    pub bearing_sigma_rad: f64,
    /// Chance of missing a landmark in view at zero range.
    pub miss_near: f64,
    /// Chance of missing it at the maximum range.
    pub miss_far: f64,
    /// Landmark frames per second used by the filter.
    pub rate_hz: f64,
    /// How far the head pans either side of straight ahead, rad (0: a fixed head).
    #[serde(default)]
    pub pan_amplitude_rad: f64,
    /// One pan to and fro, s.
    #[serde(default = "default_pan_period_s")]
    pub pan_period_s: f64,
}

fn default_pan_period_s() -> f64 {
    4.0
}

impl Default for LandmarkCamera {
    fn default() -> Self {
        Self {
            fov_rad: 56.9f64.to_radians(),
            max_range_m: 4.5,
            range_sigma_per_m: 0.08,
            bearing_sigma_rad: 2.0f64.to_radians(),
            miss_near: 0.1,
            miss_far: 0.7,
            rate_hz: 5.0,
            pan_amplitude_rad: 1.0,
            pan_period_s: default_pan_period_s(),
        }
    }
}

impl LandmarkCamera {
    /// The head's pan at time `t_s`, rad (a triangle wave between -amplitude and +amplitude).
    pub fn pan_rad(&self, t_s: f64) -> f64 {
        if self.pan_amplitude_rad <= 0.0 || self.pan_period_s <= 0.0 {
            return 0.0;
        }
        let phase = (t_s / self.pan_period_s).rem_euclid(1.0);
        let tri = if phase < 0.5 {
            4.0 * phase - 1.0
        } else {
            3.0 - 4.0 * phase
        };
        self.pan_amplitude_rad * tri
    }

    /// What the camera reports from the true pose at time `t_s`: (landmark index, range,
    /// bearing in the body frame).
    pub fn observe(
        &self,
        field: &Field,
        pose: &Vector3<f64>,
        t_s: f64,
        rng: &mut StdRng,
    ) -> Vec<(usize, f64, f64)> {
        let mut out = Vec::new();
        let pan = self.pan_rad(t_s);
        for (i, l) in field.landmarks.iter().enumerate() {
            let z = ekf::observe(pose, (l.x_m, l.y_m));
            let (r, b) = (z[0], z[1]);
            if r > self.max_range_m || wrap(b - pan).abs() > 0.5 * self.fov_rad {
                continue;
            }
            let miss = self.miss_near + (self.miss_far - self.miss_near) * r / self.max_range_m;
            if rng.random::<f64>() < miss {
                continue;
            }
            let nr = gauss(rng) * self.range_sigma_per_m * r;
            let nb = gauss(rng) * self.bearing_sigma_rad;
            out.push((i, (r + nr).max(0.05), wrap(b + nb)));
        }
        out
    }

    /// Observation covariance at range `r`.
    pub fn covariance(&self, r: f64) -> Matrix2<f64> {
        Matrix2::new(
            (self.range_sigma_per_m * r).max(0.02).powi(2),
            0.0,
            0.0,
            self.bearing_sigma_rad.powi(2),
        )
    }
}

/// A standard normal sample (Box-Muller).
fn gauss(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-12);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The paper's three test trajectories.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Trajectory {
    /// A straight line at variable speed.
    Linear,
    /// Two straight lateral moves with a rotation between them.
    Lateral,
    /// A circle of three turns.
    Circular,
}

impl Trajectory {
    /// All three.
    pub const ALL: [Trajectory; 3] = [
        Trajectory::Linear,
        Trajectory::Lateral,
        Trajectory::Circular,
    ];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Trajectory::Linear => "linear",
            Trajectory::Lateral => "lateral",
            Trajectory::Circular => "circular",
        }
    }

    /// Start pose (x, y, heading) on the field.
    pub fn start(self) -> (f64, f64, f64) {
        match self {
            Trajectory::Linear => (-2.3, 0.3, 0.0),
            Trajectory::Lateral => (-0.8, -1.2, 0.0),
            Trajectory::Circular => (0.0, -0.8, 0.0),
        }
    }

    /// How long it runs, s.
    pub fn duration_s(self) -> f64 {
        match self {
            Trajectory::Linear => 30.0,
            Trajectory::Lateral => 2.0 * LATERAL_LEG_S + TURN_S,
            Trajectory::Circular => 3.0 * std::f64::consts::TAU / CIRCLE_TURN_RADPS,
        }
    }

    /// The commanded velocity at time t.
    pub fn command(self, t: f64) -> BodyVelocity {
        match self {
            Trajectory::Linear => BodyVelocity {
                // 0.10 to 0.24 m/s and back, twice.
                forward_mps: 0.17 - 0.07 * (std::f64::consts::TAU * t / 15.0).cos(),
                ..Default::default()
            },
            Trajectory::Lateral => {
                if t < LATERAL_LEG_S {
                    BodyVelocity {
                        lateral_mps: 0.10,
                        ..Default::default()
                    }
                } else if t < LATERAL_LEG_S + TURN_S {
                    BodyVelocity {
                        turn_radps: std::f64::consts::FRAC_PI_2 / TURN_S,
                        ..Default::default()
                    }
                } else {
                    BodyVelocity {
                        lateral_mps: 0.10,
                        ..Default::default()
                    }
                }
            }
            Trajectory::Circular => BodyVelocity {
                forward_mps: CIRCLE_TURN_RADPS * 0.8,
                turn_radps: CIRCLE_TURN_RADPS,
                ..Default::default()
            },
        }
    }

    /// The walk modes its commands use.
    pub fn modes(self) -> &'static [WalkMode] {
        match self {
            Trajectory::Linear => &[WalkMode::Forward],
            Trajectory::Lateral => &[WalkMode::Lateral, WalkMode::Rotational],
            Trajectory::Circular => &[WalkMode::Forward, WalkMode::Rotational],
        }
    }
}

const LATERAL_LEG_S: f64 = 14.0;
const TURN_S: f64 = 2.5;
const CIRCLE_TURN_RADPS: f64 = 0.2;

/// The walk and odometry models one condition uses.
pub struct Condition {
    /// Its name in the table (original, calibrated_odometry, calibrated).
    pub name: String,
    /// Walk parameters per mode.
    pub params: Box<dyn Fn(WalkMode, f64) -> WalkParams + Send + Sync>,
    /// Odometry model per mode.
    pub odometry: Box<dyn Fn(WalkMode) -> OdometryModel + Send + Sync>,
}

/// The error of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunErrors {
    /// Position error at each filter step, mm.
    pub position_mm: Vec<f64>,
    /// Heading error at each step, degrees.
    pub heading_deg: Vec<f64>,
    /// NEES at each step.
    pub nees: Vec<f64>,
    /// The robot fell.
    pub fell: bool,
}

/// The mode whose walk parameters serve a command.
fn dominant_mode(v: &BodyVelocity) -> (WalkMode, f64) {
    if v.forward_mps.abs() > 1e-6 {
        (WalkMode::Forward, v.forward_mps.abs())
    } else if v.lateral_mps.abs() > 1e-6 {
        (WalkMode::Lateral, v.lateral_mps.abs())
    } else {
        (WalkMode::Rotational, v.turn_radps.abs())
    }
}

/// How long a speed error persists (about one measurement on the marks), s.
const SPEED_ERROR_TAU_S: f64 = 3.0;

/// Control and filter step, s.
const STEP_S: f64 = 0.1;

/// The filter side of a localization run: the EKF and its errors against the truth. A live
/// run and its recomputation from the session log feed it the same calls, so the two agree to
/// the last bit.
#[derive(Debug, Clone)]
pub(crate) struct FilterRun {
    /// The filter.
    pub ekf: BiasEkf,
    /// Errors so far.
    pub errors: RunErrors,
    /// The truth and the estimate at each scored step.
    pub track: Vec<TrackPoint>,
}

/// The true pose, the estimate and its position covariance at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackPoint {
    /// True pose (x m, y m, heading rad).
    pub truth: [f64; 3],
    /// Estimated pose.
    pub estimate: [f64; 3],
    /// Position covariance of the estimate: (xx, xy, yy), m^2.
    pub cov_xy: [f64; 3],
}

/// One odometry step as the filter takes it (and the log keeps it: [`Event::OdometryInput`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryStep {
    /// Displacement: forward m, left m, turn rad.
    pub d: [f64; 3],
    /// Its variances: m^2, m^2, rad^2.
    pub variances: [f64; 3],
    /// How the biases (turn rate rad/s, cross-axis m/s) move it: rows forward, left, turn.
    pub bias_gain: [[f64; 2]; 3],
    /// The biases' random walk over the step.
    pub bias_variances: [f64; 2],
    /// The biases start over with these standard deviations.
    pub bias_reset_sd: Option<[f64; 2]>,
}

/// The share of the turn rate a model predicts that it may be off by while the robot walks
/// open loop: the heading loop's own turn read 24 % high for the default sideways walk and
/// 21 % low for a calibrated one against the simulator's truth (5-seed full-protocol log), and
/// an in-place turn table is further off while walking forward; the landmarks estimate the
/// rest.
pub const TURN_BIAS_FRAC: f64 = 0.25;
/// Below any prediction: rad/s.
pub const TURN_BIAS_FLOOR_RADPS: f64 = 0.005;
/// A sideways walk drifts forward or back by a few percent of its speed (0.005-0.009 m/s at
/// 0.1 m/s on the simulator): the cross-axis bias's prior, a share of the sideways speed.
pub const CROSS_BIAS_FRAC: f64 = 0.05;
/// Below any prediction: m/s.
pub const CROSS_BIAS_FLOOR_MPS: f64 = 0.002;
/// How fast the biases wander: (rad/s)^2 and (m/s)^2 per second.
pub const BIAS_WALK: [f64; 2] = [1e-5, 1e-7];

impl FilterRun {
    /// A filter at `start` (x m, y m, heading rad) with these start variances.
    pub fn new(start: [f64; 3], variances: [f64; 3]) -> Self {
        Self {
            ekf: BiasEkf::new(
                Vector3::from(start),
                Matrix3::from_diagonal(&Vector3::from(variances)),
            ),
            errors: RunErrors {
                position_mm: Vec::new(),
                heading_deg: Vec::new(),
                nees: Vec::new(),
                fell: false,
            },
            track: Vec::new(),
        }
    }

    /// Prediction by an odometry step: its displacement (forward m, left m, turn rad) with
    /// variances, how the model's biases move it (`bias_gain`, rows as the displacement) and
    /// their random walk over the step; at a new kind of command `reset` starts the biases
    /// over with these standard deviations (see [`ekf::BiasEkf`]).
    pub fn predict(&mut self, step: &OdometryStep) {
        if let Some(sd) = step.bias_reset_sd {
            self.ekf.reset_biases(sd);
        }
        let g = &step.bias_gain;
        self.ekf.predict(
            &Vector3::from(step.d),
            &nalgebra::Matrix3x2::new(g[0][0], g[0][1], g[1][0], g[1][1], g[2][0], g[2][1]),
            &Matrix3::from_diagonal(&Vector3::from(step.variances)),
            step.bias_variances,
        );
    }

    /// Correction by a landmark at `lm` seen at `range_m`, `bearing_rad`.
    pub fn landmark(&mut self, lm: (f64, f64), range_m: f64, bearing_rad: f64, var: [f64; 2]) {
        let r = Matrix2::new(var[0], 0.0, 0.0, var[1]);
        self.ekf.update(lm, &Vector2::new(range_m, bearing_rad), &r);
    }

    /// Scores the estimate against the true pose after a step.
    pub fn truth(&mut self, pose: [f64; 3]) {
        let pose = Vector3::from(pose);
        let x = self.ekf.pose();
        self.errors
            .position_mm
            .push(1000.0 * ((x[0] - pose[0]).powi(2) + (x[1] - pose[1]).powi(2)).sqrt());
        self.errors
            .heading_deg
            .push(wrap(x[2] - pose[2]).abs().to_degrees());
        if let Some(n) = self.ekf.nees(&pose) {
            self.errors.nees.push(n);
        }
        let p = self.ekf.pose_cov();
        self.track.push(TrackPoint {
            truth: [pose[0], pose[1], pose[2]],
            estimate: [x[0], x[1], x[2]],
            cov_xy: [p[(0, 0)], p[(0, 1)], p[(1, 1)]],
        });
    }
}

/// Start standard deviation of the filter (x, y, heading).
const START_SD: f64 = 0.02;

/// Runs one trajectory under `cond` on a robot standing at the trajectory's start (a fresh
/// simulated robot, or one behind a robot link); it must report ground truth. Every odometry
/// input and landmark observation the filter uses, and the truth it is scored against, goes
/// to `sink`: [`recompute`] repeats the run's filter from them.
pub fn run_trajectory_on(
    robot: &mut dyn Robot,
    field: &Field,
    camera: &LandmarkCamera,
    traj: Trajectory,
    cond: &Condition,
    seed: u64,
    sink: &mut dyn EventSink,
) -> Result<RunErrors, LocalizeError> {
    if robot.ground_truth().is_none() {
        return Err(LocalizeError::NoTruth);
    }
    let mut rng = StdRng::seed_from_u64(seed ^ 0x10ca_112e);
    let (x0, y0, h0) = traj.start();
    let start_variances = [START_SD.powi(2); 3];
    sink.emit(
        robot.time_s(),
        &Event::LocalizeStarted {
            condition: cond.name.clone(),
            trajectory: traj.name().into(),
            seed,
            start: [x0, y0, h0],
            start_variances,
        },
    );
    let mut run = FilterRun::new([x0, y0, h0], start_variances);
    let steps = (traj.duration_s() / STEP_S).round() as usize;
    let every = ((1.0 / camera.rate_hz) / STEP_S).round().max(1.0) as usize;
    let mut last_params: Option<WalkParams> = None;
    let mut last_kind: Option<[bool; 3]> = None;
    for k in 0..steps {
        let t = k as f64 * STEP_S;
        let cmd = traj.command(t);
        let (mode, speed) = dominant_mode(&cmd);
        let p = (cond.params)(mode, speed);
        if last_params != Some(p) {
            robot.set_params(&p)?;
            last_params = Some(p);
        }
        robot.walk(WalkCommand::Velocity(cmd))?;
        robot.advance(STEP_S)?;
        // Odometry: what the model says the commanded velocity really does.
        let parts = [
            (WalkMode::Forward, cmd.forward_mps),
            (WalkMode::Lateral, cmd.lateral_mps),
            (WalkMode::Rotational, cmd.turn_radps),
        ];
        let mut d = [0.0; 3];
        let mut q = [1e-6; 3];
        for (i, (m, v)) in parts.iter().enumerate() {
            if v.abs() < 1e-9 {
                continue;
            }
            let model = (cond.odometry)(*m);
            let (mean, sd) = model.predict(*v);
            d[i] = mean * STEP_S;
            // The table's spread is of a speed held over a measurement (a few seconds), not
            // of each step: as white noise it is worth sd^2 * tau per second.
            q[i] += sd * sd * SPEED_ERROR_TAU_S * STEP_S;
            if *m != WalkMode::Rotational {
                // The turn a forward or sideways walk makes by itself (what the heading loop
                // held against while the table was sampled).
                let (drift, drift_sd) = model.predict_drift(*v);
                d[2] += drift * STEP_S;
                q[2] += drift_sd * drift_sd * SPEED_ERROR_TAU_S * STEP_S;
            }
        }
        // What no speed table captures: a trotting robot sways and slips sideways and its
        // heading wanders (10-30 degrees a minute open loop), more the faster it goes.
        let v = cmd.forward_mps.hypot(cmd.lateral_mps);
        q[0] += (0.05 * v * STEP_S).powi(2);
        q[1] += ((0.02 + 0.1 * v) * STEP_S).powi(2);
        q[2] += ((0.06 + 0.1 * cmd.turn_radps.abs()) * STEP_S).powi(2);
        // The model's biases: the turn rate off by a share of what it predicts, a sideways
        // walk drifting along its other axis; they start over at each new kind of command.
        let kind = [
            cmd.forward_mps.abs() > 1e-9,
            cmd.lateral_mps.abs() > 1e-9,
            cmd.turn_radps.abs() > 1e-9,
        ];
        let bias_reset_sd = (last_kind != Some(kind)).then(|| {
            [
                TURN_BIAS_FRAC * (d[2] / STEP_S).abs() + TURN_BIAS_FLOOR_RADPS,
                CROSS_BIAS_FRAC * cmd.lateral_mps.abs() + CROSS_BIAS_FLOOR_MPS,
            ]
        });
        last_kind = Some(kind);
        let cross_row = if kind[1] { 0 } else { 1 };
        let mut bias_gain = [[0.0; 2]; 3];
        bias_gain[2][0] = STEP_S;
        bias_gain[cross_row][1] = STEP_S;
        let step = OdometryStep {
            d,
            variances: q,
            bias_gain,
            bias_variances: [BIAS_WALK[0] * STEP_S, BIAS_WALK[1] * STEP_S],
            bias_reset_sd,
        };
        run.predict(&step);
        sink.emit(
            robot.time_s(),
            &Event::OdometryInput {
                requested: cmd,
                dx_m: d[0],
                dy_m: d[1],
                dtheta_rad: d[2],
                variances: q,
                bias_gain: step.bias_gain,
                bias_variances: step.bias_variances,
                bias_reset_sd: step.bias_reset_sd,
            },
        );
        let Some(truth) = robot.ground_truth() else {
            break;
        };
        if truth.fallen {
            run.errors.fell = true;
            break;
        }
        let pose = [truth.x_m, truth.y_m, truth.yaw_rad];
        if k % every == 0 {
            for (i, r, b) in camera.observe(field, &Vector3::from(pose), t, &mut rng) {
                let l = &field.landmarks[i];
                let c = camera.covariance(r);
                let var = [c[(0, 0)], c[(1, 1)]];
                sink.emit(
                    robot.time_s(),
                    &Event::LandmarkSeen {
                        landmark: l.name.clone(),
                        x_m: l.x_m,
                        y_m: l.y_m,
                        range_m: r,
                        bearing_rad: b,
                        variances: var,
                    },
                );
                run.landmark((l.x_m, l.y_m), r, b, var);
            }
        }
        sink.emit(
            robot.time_s(),
            &Event::PoseTruth {
                x_m: pose[0],
                y_m: pose[1],
                heading_rad: pose[2],
            },
        );
        run.truth(pose);
    }
    sink.emit(
        robot.time_s(),
        &Event::LocalizeFinished {
            fell: run.errors.fell,
        },
    );
    robot.stop()?;
    Ok(run.errors)
}

/// One localization run recomputed from a session log.
#[derive(Debug, Clone, PartialEq)]
pub struct RecomputedRun {
    /// Its condition.
    pub condition: String,
    /// Its trajectory.
    pub trajectory: String,
    /// Its seed.
    pub seed: u64,
    /// The errors of the filter run again on the logged inputs.
    pub errors: RunErrors,
    /// The truth and the estimate, step by step.
    pub track: Vec<TrackPoint>,
}

/// Runs the filter of every localization run in `events` again from the logged odometry
/// inputs and landmark observations alone, scored against the logged truth. A run cut short
/// (no `localize_finished`, a log that ends mid-run) is left out. `events` pairs each event
/// with its line in the log (for errors).
pub fn recompute<'a>(
    events: impl IntoIterator<Item = (usize, &'a Event)>,
) -> Result<Vec<RecomputedRun>, LocalizeError> {
    let mut out = Vec::new();
    let mut current: Option<(RecomputedRun, FilterRun)> = None;
    for (line, e) in events {
        let outside = || LocalizeError::Log {
            line,
            message: format!(
                "a {} event outside a localization run (no localize_started before it)",
                e.type_name()
            ),
        };
        match e {
            Event::LocalizeStarted {
                condition,
                trajectory,
                seed,
                start,
                start_variances,
            } => {
                let run = FilterRun::new(*start, *start_variances);
                let id = RecomputedRun {
                    condition: condition.clone(),
                    trajectory: trajectory.clone(),
                    seed: *seed,
                    errors: run.errors.clone(),
                    track: Vec::new(),
                };
                current = Some((id, run));
            }
            Event::OdometryInput {
                dx_m,
                dy_m,
                dtheta_rad,
                variances,
                bias_gain,
                bias_variances,
                bias_reset_sd,
                ..
            } => {
                let (_, run) = current.as_mut().ok_or_else(outside)?;
                run.predict(&OdometryStep {
                    d: [*dx_m, *dy_m, *dtheta_rad],
                    variances: *variances,
                    bias_gain: *bias_gain,
                    bias_variances: *bias_variances,
                    bias_reset_sd: *bias_reset_sd,
                });
            }
            Event::LandmarkSeen {
                x_m,
                y_m,
                range_m,
                bearing_rad,
                variances,
                ..
            } => {
                let (_, run) = current.as_mut().ok_or_else(outside)?;
                run.landmark((*x_m, *y_m), *range_m, *bearing_rad, *variances);
            }
            Event::PoseTruth {
                x_m,
                y_m,
                heading_rad,
            } => {
                let (_, run) = current.as_mut().ok_or_else(outside)?;
                run.truth([*x_m, *y_m, *heading_rad]);
            }
            Event::LocalizeFinished { fell } => {
                let (mut id, mut run) = current.take().ok_or_else(outside)?;
                run.errors.fell = *fell;
                id.errors = run.errors;
                id.track = run.track;
                out.push(id);
            }
            _ => {}
        }
    }
    Ok(out)
}

/// The paper's Table 3 figures for one condition, over runs each weighted equally (a long
/// circle counts as much as a short line; a step of a run of n steps weighs 1/n).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Mean position error, mm: the mean of the runs' mean errors.
    pub mean_mm: f64,
    /// Half-width of the 95 % confidence interval of that mean (Student's t over the runs'
    /// means), mm; 0 for a single run.
    pub mean_ci95_mm: f64,
    /// Sample standard deviation of the position error over the steps, mm.
    pub stdev_mm: f64,
    /// Median position error over the steps, mm (between the two middle ones where the weight
    /// splits there).
    pub median_mm: f64,
    /// Maximum, mm.
    pub max_mm: f64,
    /// Mean heading error, degrees.
    pub heading_mean_deg: f64,
    /// Share of steps whose NEES lies in the two-sided 95 % band of chi-square(3).
    pub nees_in_band: f64,
    /// Share of steps above the band (the filter too sure of itself).
    pub nees_above_band: f64,
    /// Runs.
    pub runs: usize,
    /// Runs that ended with a fall.
    pub falls: usize,
}

/// `points` + 1 points (the first repeated at the end) of the 2-sigma ellipse of a position
/// covariance (xx, xy, yy, m^2) around (x, y).
pub fn ellipse_2sigma(x: f64, y: f64, cov_xy: [f64; 3], points: usize) -> Vec<(f64, f64)> {
    let [a, b, d] = cov_xy;
    // Eigen-decomposition of [[a, b], [b, d]].
    let tr = 0.5 * (a + d);
    let disc = (0.25 * (a - d).powi(2) + b * b).sqrt();
    let (l1, l2) = ((tr + disc).max(0.0), (tr - disc).max(0.0));
    let angle = 0.5 * (2.0 * b).atan2(a - d);
    let (r1, r2) = (2.0 * l1.sqrt(), 2.0 * l2.sqrt());
    let n = points.max(3);
    (0..=n)
        .map(|k| {
            let t = std::f64::consts::TAU * k as f64 / n as f64;
            let (u, v) = (r1 * t.cos(), r2 * t.sin());
            (
                x + u * angle.cos() - v * angle.sin(),
                y + u * angle.sin() + v * angle.cos(),
            )
        })
        .collect()
}

/// The two-sided 95 % band of a chi-square with 3 degrees of freedom.
pub const NEES_BAND_3DOF: (f64, f64) = (0.2158, 9.3484);

/// The weighted median of `(value, weight)`: the value where half the weight lies below it,
/// the mean of the two values on either side where the half falls between them.
fn weighted_median(mut v: Vec<(f64, f64)>) -> f64 {
    v.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = v.iter().map(|x| x.1).sum();
    let mut below = 0.0;
    for (i, &(x, w)) in v.iter().enumerate() {
        below += w;
        let rel = (below - 0.5 * total) / total.max(1e-300);
        if rel.abs() < 1e-12 {
            return v.get(i + 1).map_or(x, |n| 0.5 * (x + n.0));
        }
        if rel > 0.0 {
            return x;
        }
    }
    v.last().map_or(0.0, |x| x.0)
}

/// Statistics over several runs, each weighted equally (see [`ErrorStats`]).
pub fn stats(runs: &[RunErrors]) -> ErrorStats {
    let mean_of = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let scored: Vec<&RunErrors> = runs.iter().filter(|r| !r.position_mm.is_empty()).collect();
    let n = scored.len();
    let run_means: Vec<f64> = scored.iter().map(|r| mean_of(&r.position_mm)).collect();
    let mean = mean_of(&run_means);
    let ci95 = if n > 1 {
        let sd =
            (run_means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
        crate::calibrate::confirm::t95(n - 1) * sd / (n as f64).sqrt()
    } else {
        0.0
    };
    // Every step weighs 1 / (its run's steps): the runs count alike.
    let weighted: Vec<(f64, f64)> = scored
        .iter()
        .flat_map(|r| {
            let w = 1.0 / r.position_mm.len() as f64;
            r.position_mm.iter().map(move |e| (*e, w))
        })
        .collect();
    let (w1, w2): (f64, f64) = weighted
        .iter()
        .fold((0.0, 0.0), |(a, b), (_, w)| (a + w, b + w * w));
    let ss: f64 = weighted.iter().map(|(e, w)| w * (e - mean).powi(2)).sum();
    // Reliability weights: the unbiased sample variance (n - 1 for equal weights).
    let stdev = if w1 * w1 > w2 {
        (ss / (w1 - w2 / w1)).sqrt()
    } else {
        0.0
    };
    let share = |f: &dyn Fn(f64) -> bool| -> f64 {
        let per_run: Vec<f64> = scored
            .iter()
            .filter(|r| !r.nees.is_empty())
            .map(|r| r.nees.iter().filter(|v| f(**v)).count() as f64 / r.nees.len() as f64)
            .collect();
        mean_of(&per_run)
    };
    ErrorStats {
        mean_mm: mean,
        mean_ci95_mm: ci95,
        stdev_mm: stdev,
        median_mm: weighted_median(weighted.clone()),
        max_mm: weighted.iter().map(|x| x.0).fold(0.0, f64::max),
        heading_mean_deg: mean_of(
            &scored
                .iter()
                .map(|r| mean_of(&r.heading_deg))
                .collect::<Vec<_>>(),
        ),
        nees_in_band: share(&|v| (NEES_BAND_3DOF.0..=NEES_BAND_3DOF.1).contains(&v)),
        nees_above_band: share(&|v| v > NEES_BAND_3DOF.1),
        runs: runs.len(),
        falls: runs.iter().filter(|r| r.fell).count(),
    }
}

/// The paper's Table 3 for a set of runs: per condition, and per condition and trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct Table3 {
    /// The trajectories run, in [`Trajectory::ALL`]'s order.
    pub trajectories: Vec<String>,
    /// The seeds run, in order of appearance.
    pub seeds: Vec<u64>,
    /// Each condition of [`crate::job::CONDITIONS`] over all its runs.
    pub conditions: Vec<(String, ErrorStats)>,
    /// Each condition on each trajectory: (condition, trajectory, figures).
    pub by_trajectory: Vec<(String, String, ErrorStats)>,
}

impl Table3 {
    /// The table of `runs`.
    pub fn of(runs: &[RecomputedRun]) -> Self {
        let mut trajectories: Vec<String> = Vec::new();
        let mut seeds: Vec<u64> = Vec::new();
        for r in runs {
            if !trajectories.contains(&r.trajectory) {
                trajectories.push(r.trajectory.clone());
            }
            if !seeds.contains(&r.seed) {
                seeds.push(r.seed);
            }
        }
        trajectories.sort_by_key(|t| Trajectory::ALL.iter().position(|x| x.name() == *t));
        let of = |c: &str, t: Option<&str>| -> Vec<RunErrors> {
            runs.iter()
                .filter(|r| r.condition == c && t.is_none_or(|t| r.trajectory == t))
                .map(|r| r.errors.clone())
                .collect()
        };
        let conds = crate::job::CONDITIONS;
        Self {
            conditions: conds
                .iter()
                .map(|c| (c.to_string(), stats(&of(c, None))))
                .collect(),
            by_trajectory: conds
                .iter()
                .flat_map(|c| trajectories.iter().map(move |t| (*c, t)))
                .map(|(c, t)| (c.to_string(), t.clone(), stats(&of(c, Some(t)))))
                .collect(),
            trajectories,
            seeds,
        }
    }

    /// One condition's figures over all its runs.
    pub fn condition(&self, condition: &str) -> Option<&ErrorStats> {
        self.conditions
            .iter()
            .find(|(c, _)| c == condition)
            .map(|(_, s)| s)
    }

    /// One condition's figures on one trajectory.
    pub fn cell(&self, condition: &str, trajectory: &str) -> Option<&ErrorStats> {
        self.by_trajectory
            .iter()
            .find(|(c, t, _)| c == condition && t == trajectory)
            .map(|(_, _, s)| s)
    }

    /// 1 - calibrated / original mean error (the runs weighted equally).
    pub fn mean_reduction(&self) -> f64 {
        let mean = |c: &str| self.condition(c).map_or(0.0, |s| s.mean_mm);
        1.0 - mean(crate::job::CONDITIONS[2]) / mean(crate::job::CONDITIONS[0]).max(1e-9)
    }
}

#[cfg(test)]
mod tests {
    //! The statistics weigh every run alike: a run twice as long counts once; the median is
    //! the true middle (the mean of the two middle values for an even count); the stdev is
    //! the sample one (n - 1); the mean's interval is Student's. The scanning head sees what
    //! lies to the side, which a fixed head never does, and reports bearings in the body frame.
    //! The 2-sigma ellipse is the covariance's: half-axes twice the standard deviations, turned
    //! by the principal angle.
    use super::*;

    #[test]
    fn the_scanning_head_sees_to_the_side() {
        let field = Field::default();
        // 0.8 m behind the center line facing +x, the two beacons lie 70 degrees to either
        // side, 2.3 m off: outside a fixed head's view, inside a scanning one's.
        let pose = Vector3::new(-0.8, 0.0, 0.0);
        let scanning = LandmarkCamera {
            miss_near: 0.0,
            miss_far: 0.0,
            ..LandmarkCamera::default()
        };
        let fixed = LandmarkCamera {
            pan_amplitude_rad: 0.0,
            ..scanning
        };
        let seen = |cam: &LandmarkCamera| {
            let mut rng = StdRng::seed_from_u64(3);
            let mut names = std::collections::BTreeSet::new();
            for k in 0..40 {
                for (i, _, b) in cam.observe(&field, &pose, 0.1 * k as f64, &mut rng) {
                    assert!(b.abs() <= cam.pan_amplitude_rad + 0.5 * cam.fov_rad + 0.1);
                    names.insert(field.landmarks[i].name.clone());
                }
            }
            names
        };
        assert!(seen(&fixed).iter().all(|n| !n.starts_with("beacon")));
        let s = seen(&scanning);
        assert!(
            s.contains("beacon-left") && s.contains("beacon-right"),
            "{s:?}"
        );
        // The pan is a triangle wave within its amplitude.
        for k in 0..100 {
            assert!(scanning.pan_rad(0.05 * k as f64).abs() <= scanning.pan_amplitude_rad + 1e-12);
        }
        assert_eq!(scanning.pan_rad(0.0), -scanning.pan_amplitude_rad);
        assert!((scanning.pan_rad(1.0)).abs() < 1e-12);
    }

    #[test]
    fn the_ellipse_has_twice_the_standard_deviations_as_half_axes() {
        let e = ellipse_2sigma(1.0, 2.0, [0.04, 0.0, 0.01], 32);
        // At t = 0 along x: 2 * 0.2; at a quarter turn along y: 2 * 0.1.
        assert!((e[0].0 - 1.4).abs() < 1e-12 && (e[0].1 - 2.0).abs() < 1e-12);
        assert!((e[8].0 - 1.0).abs() < 1e-12 && (e[8].1 - 2.2).abs() < 1e-12);
        assert_eq!(e.len(), 33);
        assert_eq!(e[0], e[32]);
        // Fully correlated unit variances: the long axis on the diagonal, 2 * sqrt(2) long.
        let e = ellipse_2sigma(0.0, 0.0, [1.0, 1.0, 1.0], 32);
        let r = (e[0].0.powi(2) + e[0].1.powi(2)).sqrt();
        assert!((r - 2.0 * 2f64.sqrt()).abs() < 1e-9);
        assert!((e[0].0 - e[0].1).abs() < 1e-9);
    }

    fn run(errors: &[f64]) -> RunErrors {
        RunErrors {
            position_mm: errors.to_vec(),
            heading_deg: vec![1.0; errors.len()],
            nees: vec![3.0; errors.len()],
            fell: false,
        }
    }

    #[test]
    fn runs_count_alike_and_the_figures_are_the_textbook_ones() {
        // Equal lengths: the plain figures.
        let s = stats(&[run(&[1.0, 2.0]), run(&[3.0, 4.0])]);
        assert_eq!(s.mean_mm, 2.5);
        assert_eq!(s.median_mm, 2.5);
        let sd = (((1.5f64).powi(2) + 0.25 + 0.25 + 1.5f64.powi(2)) / 3.0).sqrt();
        assert!((s.stdev_mm - sd).abs() < 1e-12, "{} vs {sd}", s.stdev_mm);
        // Two run means 1.5 and 3.5: sd sqrt(2), t(1) = 12.706.
        assert!((s.mean_ci95_mm - 12.706 * 2f64.sqrt() / 2f64.sqrt()).abs() < 1e-9);
        assert_eq!(s.max_mm, 4.0);
        // A run four times as long weighs as much as the short one.
        let s = stats(&[run(&[10.0; 4]), run(&[20.0])]);
        assert_eq!(s.mean_mm, 15.0);
        assert_eq!(s.median_mm, 15.0);
        assert_eq!(s.nees_in_band, 1.0);
        // An odd count: the middle one.
        assert_eq!(stats(&[run(&[5.0, 1.0, 9.0])]).median_mm, 5.0);
        assert_eq!(stats(&[run(&[5.0, 1.0, 9.0])]).mean_ci95_mm, 0.0);
    }
}
