//! walkcal-sim: the simulated robot, a rapier3d rigid-body quadruped walking on a surface with a taped
//! layout, seeing it through its head camera, and following it on its own. The venue it walks
//! in (the surface, the taped layout) is plain data in [`walkcal_core::venue`].
//!
//! - [`engine`]: trot walk engine and leg inverse kinematics;
//! - [`body`]: the multibody in rapier3d;
//! - [`camera`]: rendering and vision;
//! - [`behavior`]: line following, turnaround, search;
//! - [`variation`]: the seeded physical variation and the physical costs of a real robot;
//! - [`variant`]: robot variants (weaker motors, other leg lengths);
//! - [`simwalk`]: `sim walk`, `bench sim` and `bench accuracy` (measured vs true speed, the
//!   simulator's speed and accuracy);
//! - [`optbench`]: `bench optimizers`, `bench best-known` and `bench judge` on the simulator.

pub mod behavior;
pub mod body;
pub mod camera;
pub mod engine;
pub mod optbench;
pub mod simwalk;
pub mod variant;
pub mod variation;

use behavior::{Follower, FollowerConfig};
use body::{Body, PhysicsConfig, Pose};
use camera::{CameraConfig, Image, Vision};
use engine::{Geometry, WalkEngine};
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rand::SeedableRng;
use rand::rngs::StdRng;
use std::collections::VecDeque;
use variation::{Costs, Variation, VariationState};
use walkcal_core::gait::{EngineConstants, WalkMode, WalkParams};
use walkcal_core::robot::{
    GroundTruth, Opened, Robot, RobotError, RobotEvent, RobotEventKind, RobotInfo, RobotOpener,
    Setup, WalkCommand,
};
use walkcal_core::venue::layout::Layout;
use walkcal_core::venue::surface::Surface;

/// Everything that defines a simulated robot and its world.
#[derive(Debug, Clone)]
pub struct SimConfig {
    /// The floor surface.
    pub surface: Surface,
    /// The taped layout.
    pub layout: Layout,
    /// Seed of every random choice (camera noise, physical variation).
    pub seed: u64,
    /// Physics settings.
    pub physics: PhysicsConfig,
    /// Camera settings.
    pub camera: CameraConfig,
    /// Line follower settings.
    pub follower: FollowerConfig,
    /// Walk engine constants.
    pub engine: EngineConstants,
    /// Where the robot starts: x, y (m) and heading (rad).
    pub start: (f64, f64, f64),
    /// Keep a per-frame ground-truth trace (for measuring the measurement).
    pub record_truth: bool,
    /// Battery charge at the start, 0..1.
    pub battery_frac: f64,
    /// The motors' winding temperature at the start, C (30: a robot just switched on; a
    /// robot that has walked for half an hour settles near 48).
    pub motor_temperature_c: f64,
    /// The sizes of the seeded physical variation.
    pub variation: Variation,
    /// The physical costs (falls, latency, torque-speed, drift).
    pub costs: Costs,
    /// Per leg and joint: the fraction of the rated torque the motor gives (a variant).
    pub joint_strength: [[f64; 3]; 4],
    /// Per leg: (thigh, shin) longer than the walk engine assumes, m (a variant).
    pub leg_offsets_m: [(f64, f64); 4],
    /// The robot's id (`sim-ers7`, or `sim-<variant>`).
    pub robot_id: String,
    /// The fall guard of the robot's firmware: while walking, a trunk tilted further than
    /// this from level (roll or pitch, rad) stops the walk so that the robot catches itself
    /// on its feet, and it says so ([`RobotEventKind::Stumbled`]). `None`: no guard.
    pub fall_guard_rad: Option<f64>,
}

/// The fall guard's tilt limit, rad (20 degrees). Measured on the simulated robot over 116
/// parameter sets that fell or tipped in calibrations and 16 handed-over sets: stopping at
/// 0.35 rad caught 58 of the 61 sets that fell (at 0.5 rad, 31), and the handed-over sets
/// tilted at most 0.24 rad in 45 of 48 runs (the other three: one set rocking to 0.5 rad).
pub const FALL_GUARD_RAD: f64 = 0.35;

/// Robot time an operator needs to swap a battery, s: take the robot up, change the pack,
/// let it boot and set it down at its start.
pub const BATTERY_SWAP_S: f64 = 60.0;

/// How often the fall guard looks at the trunk's tilt, s.
const GUARD_PERIOD_S: f64 = 0.01;

/// How often the robot reports the largest tilt since its last report, s.
const TILT_REPORT_S: f64 = 0.2;

impl SimConfig {
    /// A robot on `surface` set up for calibrating `mode`: the default layout for the mode and
    /// the start pose an operator would use (on the line start facing along it; for lateral,
    /// on the line facing across it; for rotation, on the star center). Its physics settings
    /// are the surface's ([`PhysicsConfig::for_surface`]).
    pub fn for_mode(surface: Surface, mode: WalkMode, seed: u64) -> Self {
        let layout = Layout::default_for(mode);
        let start = match mode {
            WalkMode::Forward => (0.0, 0.0, 0.0),
            WalkMode::Lateral => (0.2, 0.0, -std::f64::consts::FRAC_PI_2),
            WalkMode::Rotational => (0.0, 0.0, 0.1),
        };
        Self {
            physics: PhysicsConfig::for_surface(&surface),
            surface,
            layout,
            seed,
            camera: CameraConfig::default(),
            follower: FollowerConfig::default(),
            engine: EngineConstants::default(),
            start,
            record_truth: false,
            battery_frac: 1.0,
            motor_temperature_c: 30.0,
            variation: Variation::default(),
            costs: Costs::default(),
            joint_strength: [[1.0; 3]; 4],
            leg_offsets_m: [(0.0, 0.0); 4],
            robot_id: "sim-ers7".into(),
            fall_guard_rad: Some(FALL_GUARD_RAD),
        }
    }

    /// The same robot as the variant `v`: its motor strengths, leg lengths, variation and
    /// costs, and its id.
    pub fn with_variant(mut self, v: &variant::Variant) -> Self {
        self.joint_strength = v.joint_strength;
        self.leg_offsets_m = v.leg_offsets_m();
        if let Some(var) = v.variation {
            self.variation = var;
        }
        if let Some(c) = v.costs {
            self.costs = c;
        }
        if v.name != "healthy" {
            self.robot_id = format!("sim-{}", v.name);
        }
        self
    }

    /// The idealized robot: no physical variation and no costs (every seed walks the same
    /// physical path; a fall costs only the time to settle).
    pub fn idealized(mut self) -> Self {
        self.variation = Variation::none();
        self.costs = Costs::none();
        self
    }
}

/// One frame of ground truth, kept when [`SimConfig::record_truth`] is set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// Frame time, s.
    pub t_s: f64,
    /// Trunk x, m.
    pub x_m: f64,
    /// Trunk y, m.
    pub y_m: f64,
    /// Heading, unwrapped, rad.
    pub yaw_unwrapped_rad: f64,
    /// Where the camera's mark-timing pixel meets the floor: along-line position (m) for a
    /// line, angle round the star (unwrapped, rad) for a star.
    pub timing_point: f64,
    /// Marks were being timed in this frame.
    pub measuring: bool,
}

/// A value per leg and joint (rotator, abductor, knee).
type JointTargets = [[f64; 3]; 4];

/// What the simulation is doing.
#[derive(Debug, Clone)]
enum Activity {
    Standing,
    Velocity,
    Following(Box<Follower>),
    EStopped,
}

/// The simulated quadruped.
pub struct SimRobot {
    cfg: SimConfig,
    body: Body,
    engine: WalkEngine,
    vision: Vision,
    image: Image,
    rng: StdRng,
    activity: Activity,
    steps: u64,
    frames: u64,
    pan_rad: f64,
    fallen: bool,
    truth: Vec<TruthSample>,
    yaw_unwrapped: f64,
    last_yaw: f64,
    timing_unwrapped: f64,
    last_timing: Option<f64>,
    battery_frac: f64,
    temperature_c: f64,
    frames_since_line_event: u32,
    last_obs: Option<camera::Observation>,
    prev_q: Option<JointTargets>,
    camera_wall_s: f64,
    head_tilt_rad: f64,
    variation: VariationState,
    /// Targets sent but not yet acted on (command latency): (q, qdot) per step.
    in_flight: VecDeque<(JointTargets, JointTargets)>,
    /// Joint angles at the previous step, for the torque-speed curve.
    last_angles: JointTargets,
    /// The largest trunk tilt since the last tilt report, rad.
    peak_tilt_rad: f64,
    /// The capture offset of the next camera frame from its clock time, s (`None`: dropped).
    next_frame_offset: Option<f64>,
}

/// Error bound of the tilt the accelerometer gives the vision, rad (about 0.6 degrees).
const ACCEL_TILT_NOISE_RAD: f64 = 0.01;

/// Time constant of the head tilt servo that stabilizes the view, s.
const HEAD_LAG_S: f64 = 0.06;

/// Seconds the robot stands to settle before its clock starts.
const SETTLE_S: f64 = 0.8;

impl SimRobot {
    /// Builds the robot standing at the start pose with the default walk parameters; it settles
    /// onto its feet before its clock starts at zero.
    pub fn new(cfg: SimConfig) -> Self {
        Self::with_params(cfg, WalkParams::default())
    }

    /// Same as [`SimRobot::new`] with a given parameter set.
    pub(crate) fn with_params(cfg: SimConfig, params: WalkParams) -> Self {
        let geometry = Geometry::default();
        let mut variation = VariationState::new(cfg.variation, cfg.seed);
        let (x, y, yaw) = placed(cfg.start, &mut variation);
        let next_frame_offset = variation.frame();
        let body = Body::new(
            &cfg.surface,
            geometry,
            cfg.physics,
            cfg.leg_offsets_m,
            (x, y, yaw),
        );
        let engine = WalkEngine::new(cfg.engine, geometry, params);
        let mut s = Self {
            vision: Vision::new(cfg.camera),
            image: Image::new(cfg.camera.width_px, cfg.camera.height_px),
            rng: StdRng::seed_from_u64(cfg.seed),
            body,
            engine,
            activity: Activity::Standing,
            steps: 0,
            frames: 0,
            pan_rad: 0.0,
            fallen: false,
            truth: Vec::new(),
            yaw_unwrapped: yaw,
            last_yaw: yaw,
            timing_unwrapped: 0.0,
            last_timing: None,
            battery_frac: cfg.battery_frac.clamp(0.0, 1.0),
            temperature_c: cfg.motor_temperature_c,
            frames_since_line_event: 0,
            last_obs: None,
            prev_q: None,
            camera_wall_s: 0.0,
            head_tilt_rad: cfg.camera.tilt_rad,
            variation,
            in_flight: VecDeque::new(),
            last_angles: [[0.0; 3]; 4],
            peak_tilt_rad: 0.0,
            next_frame_offset,
            cfg,
        };
        s.last_angles = s.body.joint_angles();
        s.settle();
        s.steps = 0;
        s.yaw_unwrapped = yaw_of(&s.body.trunk_pose());
        s.last_yaw = s.yaw_unwrapped;
        s
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The per-frame ground truth trace (empty unless recording).
    pub fn truth(&self) -> &[TruthSample] {
        &self.truth
    }

    /// The walk engine (for inspection).
    pub fn engine(&self) -> &WalkEngine {
        &self.engine
    }

    /// The physical body (for inspection).
    pub fn body(&self) -> &Body {
        &self.body
    }

    /// The vision's last observation.
    pub fn last_observation(&self) -> Option<&camera::Observation> {
        self.last_obs.as_ref()
    }

    /// The last camera image.
    pub fn image(&self) -> &Image {
        &self.image
    }

    fn physics_step(&mut self) {
        let dt = self.body.dt_s();
        let target = self.engine.step(dt);
        // The servos move at most `servo_speed_radps`: the commanded angle slews towards the
        // engine's target, and the slew rate is fed forward as the motor's target velocity.
        let max_step = self.cfg.physics.servo_speed_radps * dt;
        let mut q = target;
        let mut qdot = [[0.0; 3]; 4];
        if let Some(prev) = &self.prev_q {
            for l in 0..4 {
                for k in 0..3 {
                    let d = engine::wrap_pi(target[l][k] - prev[l][k]).clamp(-max_step, max_step);
                    q[l][k] = prev[l][k] + d;
                    qdot[l][k] = d / dt;
                }
            }
        }
        self.prev_q = Some(q);
        // Command latency: the servos act on the target sent `latency_s` ago.
        let delay = (self.cfg.costs.latency_s * self.cfg.physics.step_hz).round() as usize;
        self.in_flight.push_back((q, qdot));
        let (mut q, qdot) = if self.in_flight.len() > delay {
            self.in_flight.pop_front().expect("the queue is not empty")
        } else {
            *self.in_flight.front().expect("the queue is not empty")
        };
        let errors = self.variation.position_errors(dt);
        let ripple = self.variation.torque_ripple();
        let angles = self.body.joint_angles();
        let strength = self
            .cfg
            .costs
            .strength(self.battery_frac, self.temperature_c);
        let mut torque = [[0.0; 3]; 4];
        for l in 0..4 {
            for k in 0..3 {
                q[l][k] += errors[l][k];
                let speed = (angles[l][k] - self.last_angles[l][k]) / dt;
                torque[l][k] = self.cfg.physics.motor_torque_nm
                    * self.cfg.joint_strength[l][k]
                    * strength
                    * self.cfg.costs.speed_factor(speed)
                    * ripple[l][k];
            }
        }
        self.last_angles = angles;
        if !matches!(self.activity, Activity::EStopped) {
            self.body.set_joint_targets(&q, &qdot, &torque);
        }
        self.body.step();
        self.steps += 1;
    }

    /// The operator takes the robot up, `off_s` of robot time passes with the robot off the
    /// floor (the camera's noise stream goes on), and sets it down at its start, where it
    /// settles on its feet, standing.
    fn set_down_after(&mut self, off_s: f64) {
        let carry_steps = (off_s.max(0.0) * self.cfg.physics.step_hz).round();
        self.steps += carry_steps as u64;
        self.battery_frac = (self.battery_frac - 5.0e-5 * off_s).max(0.0);
        self.temperature_c += (35.0 - self.temperature_c) * (1.0 - (-off_s / 600.0).exp());
        let (x, y, yaw) = placed(self.cfg.start, &mut self.variation);
        self.body = Body::new(
            &self.cfg.surface,
            self.engine.geometry,
            self.cfg.physics,
            self.cfg.leg_offsets_m,
            (x, y, yaw),
        );
        self.last_angles = self.body.joint_angles();
        self.in_flight.clear();
        // The stand-up routine ends in a fresh stance: the stride the robot fell in is over
        // (the carry above stepped no engine, so its command would still be running down).
        self.engine.reset_standing();
        self.prev_q = None;
        self.fallen = false;
        self.activity = Activity::Standing;
        self.vision.reset_track();
        self.pan_rad = 0.0;
        // Let it settle on its feet; this takes robot time, with no camera frames. It stands
        // up in the default stance, as a robot's stand-up routine does: a set that tipped it
        // over would tip it over again while it stands, and charge the next set with the fall.
        let params = *self.engine.params();
        self.engine.set_params(WalkParams::default());
        self.settle();
        self.engine.set_params(params);
        self.frames = (self.time_s() * self.cfg.camera.fps).ceil() as u64;
        self.last_yaw = yaw_of(&self.body.trunk_pose());
    }

    /// Stands for [`SETTLE_S`] so the robot settles on its feet (robot time passes).
    fn settle(&mut self) {
        let n = (SETTLE_S * self.cfg.physics.step_hz).round() as u64;
        for _ in 0..n {
            self.physics_step();
        }
    }

    /// The trunk's (roll, pitch) as the accelerometer reports them: the gravity direction,
    /// with sensor noise, rad.
    fn accelerometer_tilt(&mut self) -> (f64, f64) {
        use rand::RngExt;
        let (roll, pitch, _) = self.body.trunk_pose().rotation.euler_angles();
        let noise = ACCEL_TILT_NOISE_RAD;
        let roll = roll + self.rng.random_range(-noise..=noise);
        let pitch = pitch + self.rng.random_range(-noise..=noise);
        (roll, pitch)
    }

    /// The camera pose the robot believes it has, in its floor frame: the stance height its
    /// walk parameters give, the measured trunk tilt, and its own head pan and tilt. The yaw
    /// and the bobbing height stay unknown to it.
    fn nominal_camera(&self, (roll, pitch): (f64, f64)) -> Isometry3<f64> {
        let p = self.engine.params();
        let g = self.engine.geometry;
        let h = 0.5 * (p.hf_mm + p.hb_mm) / 1000.0 - g.hip_z_m;
        let trunk = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, h),
            UnitQuaternion::from_euler_angles(roll, pitch, 0.0),
        );
        trunk
            * self
                .cfg
                .camera
                .mount_tilted(self.pan_rad, self.head_tilt_rad)
    }

    fn true_camera(&self) -> Pose {
        self.body.trunk_pose()
            * self
                .cfg
                .camera
                .mount_tilted(self.pan_rad, self.head_tilt_rad)
    }

    /// Where the ray through the mark-timing pixel meets the floor, in layout terms.
    fn timing_point(&self) -> Option<f64> {
        let cam = self.true_camera();
        let c = &self.cfg.camera;
        let d = cam.rotation * c.ray(0.5 * c.width_px as f64 - 0.5, c.mark_row_px as f64);
        let o = cam.translation.vector;
        if d.z >= -1e-6 {
            return None;
        }
        let p = o + d * (-o.z / d.z);
        Some(match self.cfg.layout {
            Layout::Straight(_) => p.x,
            Layout::Star(_) => p.y.atan2(p.x),
        })
    }

    fn camera_frame(&mut self, t_s: f64, out: &mut Vec<RobotEvent>) {
        let cam = self.true_camera();
        camera::render(&self.cfg.camera, &cam, &self.cfg.layout, &mut self.image);
        camera::add_noise(&self.cfg.camera, &mut self.image, &mut self.rng);
        let tilt = self.accelerometer_tilt();
        let nominal = self.nominal_camera(tilt);
        // Head stabilization: the neck tilts against the trunk pitch the accelerometer reports
        // so the view stays on the floor ahead; the servo follows with a lag (first order,
        // HEAD_LAG_S), so fast bob still moves the view.
        let target = self.cfg.camera.tilt_rad - tilt.1;
        let alpha = (1.0 / self.cfg.camera.fps / HEAD_LAG_S).min(1.0);
        self.head_tilt_rad += alpha * (target - self.head_tilt_rad);
        let obs = self
            .vision
            .observe(t_s, &self.image, &nominal, self.pan_rad);
        let mut measuring = false;
        if let Activity::Following(f) = &mut self.activity {
            let d = f.update(&obs);
            measuring = f.measuring();
            if (d.pan_rad - self.pan_rad).abs() > 1e-9 {
                self.vision.reset_track();
            }
            self.pan_rad = d.pan_rad;
            self.engine.command(d.velocity);
            for kind in d.events {
                // A mark is reported once it has gone past the row, stamped with the frame in
                // which it crossed.
                let t = match kind {
                    RobotEventKind::MarkCrossed => d.mark_t_s.unwrap_or(t_s),
                    _ => t_s,
                };
                out.push(RobotEvent { t_s: t, kind });
            }
        }
        self.last_obs = Some(obs);
        self.frames_since_line_event += 1;
        if self.frames_since_line_event >= 5 {
            self.frames_since_line_event = 0;
            if let Some(l) = self.last_obs.as_ref().and_then(|o| o.line) {
                out.push(RobotEvent {
                    t_s,
                    kind: RobotEventKind::LineSeen {
                        offset_m: l.offset_m,
                        angle_rad: l.angle_rad,
                    },
                });
            }
        }
        let pose = self.body.trunk_pose();
        let yaw = yaw_of(&pose);
        self.yaw_unwrapped += engine::wrap_pi(yaw - self.last_yaw);
        self.last_yaw = yaw;
        if self.cfg.record_truth {
            let tp = self.timing_point();
            let timing = match (tp, self.last_timing, &self.cfg.layout) {
                (Some(v), Some(last), Layout::Star(_)) => {
                    self.timing_unwrapped += engine::wrap_pi(v - last);
                    self.timing_unwrapped
                }
                (Some(v), None, Layout::Star(_)) => {
                    self.timing_unwrapped = v;
                    v
                }
                (Some(v), _, _) => v,
                (None, _, _) => f64::NAN,
            };
            if tp.is_some() {
                self.last_timing = tp;
            }
            self.truth.push(TruthSample {
                t_s,
                x_m: pose.translation.x,
                y_m: pose.translation.y,
                yaw_unwrapped_rad: self.yaw_unwrapped,
                timing_point: timing,
                measuring,
            });
        }
    }

    fn check_fall(&mut self, out: &mut Vec<RobotEvent>) {
        if self.fallen {
            return;
        }
        let gt = self.truth_now();
        if gt.z_m < 0.055 || gt.roll_rad.abs() > 1.0 || gt.pitch_rad.abs() > 1.0 {
            self.fallen = true;
            self.engine.stand();
            out.push(RobotEvent {
                t_s: self.time_s(),
                kind: RobotEventKind::Fault {
                    message: "robot fell over".into(),
                },
            });
        }
    }

    /// The fall guard: a walking robot whose trunk tilts past the limit stops walking and
    /// stands, and reports it. The tilt is the trunk's true attitude; the accelerometer's
    /// error (about 0.01 rad) is small beside the 0.35 rad limit, and reading it here would
    /// draw on the camera's noise stream.
    fn guard(&mut self, out: &mut Vec<RobotEvent>) {
        let (roll, pitch, _) = self.body.trunk_pose().rotation.euler_angles();
        let tilt = roll.abs().max(pitch.abs());
        self.peak_tilt_rad = self.peak_tilt_rad.max(tilt);
        let Some(limit) = self.cfg.fall_guard_rad else {
            return;
        };
        if self.fallen || !matches!(self.activity, Activity::Following(_) | Activity::Velocity) {
            return;
        }
        if tilt > limit {
            self.activity = Activity::Standing;
            self.engine.catch();
            out.push(RobotEvent {
                t_s: self.time_s(),
                kind: RobotEventKind::Stumbled { tilt_rad: tilt },
            });
        }
    }

    fn truth_now(&self) -> GroundTruth {
        let pose = self.body.trunk_pose();
        let (roll, pitch, yaw) = pose.rotation.euler_angles();
        GroundTruth {
            t_s: self.time_s(),
            x_m: pose.translation.x,
            y_m: pose.translation.y,
            z_m: pose.translation.z,
            yaw_rad: yaw,
            roll_rad: roll,
            pitch_rad: pitch,
            fallen: self.fallen,
        }
    }

    /// Heading unwrapped over the whole run (updated every camera frame), rad.
    pub fn truth_yaw_unwrapped(&self) -> f64 {
        self.yaw_unwrapped
    }

    /// Wall time spent rendering and analyzing camera frames so far, s.
    pub(crate) fn camera_wall_s(&self) -> f64 {
        self.camera_wall_s
    }

    /// True once the robot has fallen over.
    pub fn fallen(&self) -> bool {
        self.fallen
    }
}

/// Opens simulated robots: the variant `variant` on `surface`, one fresh robot per run (any
/// number at once).
#[derive(Debug, Clone)]
pub struct SimOpener {
    /// The surface the robots walk on.
    pub surface: Surface,
    /// The robot variant.
    pub variant: variant::Variant,
}

impl SimOpener {
    /// The healthy robot on `surface`.
    pub fn healthy(surface: Surface) -> Self {
        Self {
            surface,
            variant: variant::Variant::healthy(),
        }
    }

    /// The configuration of the robot `setup` asks for.
    pub fn config(&self, setup: &Setup) -> SimConfig {
        let mut cfg = SimConfig::for_mode(self.surface.clone(), setup.mode, setup.seed)
            .with_variant(&self.variant);
        if let Some(start) = setup.start {
            cfg.start = start;
        }
        cfg
    }
}

impl RobotOpener for SimOpener {
    fn open(&self, setup: &Setup) -> Result<Opened, RobotError> {
        let cfg = self.config(setup);
        let spacing = cfg.layout.mark_spacing();
        Ok((Box::new(SimRobot::new(cfg)), spacing))
    }

    fn concurrent(&self) -> bool {
        true
    }

    fn rebuildable(&self) -> bool {
        true
    }
}

fn yaw_of(p: &Pose) -> f64 {
    p.rotation.euler_angles().2
}

/// Where the operator sets the robot down for an intended start pose (x, y, yaw).
fn placed(start: (f64, f64, f64), variation: &mut VariationState) -> (f64, f64, f64) {
    let (dx, dy, dyaw) = variation.start_offset();
    (start.0 + dx, start.1 + dy, start.2 + dyaw)
}

impl Robot for SimRobot {
    fn info(&self) -> RobotInfo {
        RobotInfo {
            id: self.cfg.robot_id.clone(),
            modes: WalkMode::ALL.to_vec(),
            has_ground_truth: true,
            can_swap_battery: true,
        }
    }

    fn set_params(&mut self, params: &WalkParams) -> Result<(), RobotError> {
        params
            .validate()
            .map_err(|e| RobotError::BadParams(e.to_string()))?;
        self.engine.set_params(*params);
        Ok(())
    }

    fn walk(&mut self, cmd: WalkCommand) -> Result<(), RobotError> {
        if matches!(self.activity, Activity::EStopped) {
            return Err(RobotError::EStopped);
        }
        if self.fallen {
            return Err(RobotError::Fell { t_s: self.time_s() });
        }
        match cmd {
            WalkCommand::FollowLine { mode, speed } => {
                if let Activity::Following(f) = &mut self.activity
                    && f.mode() == mode
                    && !f.gave_up()
                {
                    f.set_speed(speed);
                    return Ok(());
                }
                let mut f = Follower::new(
                    self.cfg.follower,
                    mode,
                    speed,
                    self.cfg.layout.mark_spacing(),
                    self.time_s(),
                    self.cfg.camera.width_px,
                );
                f.set_mark_rows(self.cfg.camera.mark_row_px as f64, 12.0);
                self.pan_rad = f.pan_rad();
                self.vision.reset_track();
                self.activity = Activity::Following(Box::new(f));
            }
            WalkCommand::Velocity(v) => {
                self.activity = Activity::Velocity;
                self.engine.command(v);
            }
        }
        Ok(())
    }

    fn stop(&mut self) -> Result<(), RobotError> {
        if !matches!(self.activity, Activity::EStopped) {
            self.activity = Activity::Standing;
        }
        self.engine.stand();
        Ok(())
    }

    fn estop(&mut self) -> Result<(), RobotError> {
        // Motors hold their last targets; the engine no longer drives them.
        self.activity = Activity::EStopped;
        self.engine.stand();
        Ok(())
    }

    fn get_up(&mut self) -> Result<(), RobotError> {
        // The operator's walk over, the pick-up and the carry back take robot time.
        self.set_down_after(self.cfg.costs.fall_s);
        Ok(())
    }

    fn swap_battery(&mut self) -> Result<bool, RobotError> {
        if matches!(self.activity, Activity::EStopped) {
            return Err(RobotError::EStopped);
        }
        self.set_down_after(BATTERY_SWAP_S);
        self.battery_frac = 1.0;
        Ok(true)
    }

    fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError> {
        let mut out = Vec::new();
        if !(dt_s.is_finite() && dt_s >= 0.0) {
            return Ok(out);
        }
        let hz = self.cfg.physics.step_hz;
        let end_step = ((self.time_s() + dt_s) * hz).round() as u64;
        let frame_dt = 1.0 / self.cfg.camera.fps;
        let guard_every = ((GUARD_PERIOD_S * hz).round() as u64).max(1);
        let tilt_every = ((TILT_REPORT_S * hz).round() as u64).max(1);
        while self.steps < end_step {
            let t = self.time_s();
            let next_frame_t = self.frames as f64 * frame_dt;
            // A frame is captured a little off its clock time and stamped on the clock; a
            // dropped frame never reaches the vision.
            let capture_t = next_frame_t + self.next_frame_offset.unwrap_or(0.0);
            if t + 0.5 / hz >= capture_t {
                if self.next_frame_offset.is_some() {
                    let started = std::time::Instant::now();
                    self.camera_frame(next_frame_t, &mut out);
                    self.camera_wall_s += started.elapsed().as_secs_f64();
                }
                self.frames += 1;
                self.next_frame_offset = self.variation.frame();
            }
            self.physics_step();
            if self.steps % guard_every == 0 {
                self.guard(&mut out);
            }
            if self.steps % tilt_every == 0 {
                out.push(RobotEvent {
                    t_s: self.time_s(),
                    kind: RobotEventKind::Tilt {
                        peak_rad: self.peak_tilt_rad,
                    },
                });
                self.peak_tilt_rad = 0.0;
            }
            if self.steps % 50 == 0 {
                self.check_fall(&mut out);
            }
            if self.steps % (hz as u64) == 0 {
                let walking = !self.engine.current_command().is_zero();
                self.battery_frac =
                    (self.battery_frac - if walking { 2.0e-4 } else { 5.0e-5 }).max(0.0);
                let target = if walking { 48.0 } else { 35.0 };
                self.temperature_c += (target - self.temperature_c) / 600.0;
                out.push(RobotEvent {
                    t_s: self.time_s(),
                    kind: RobotEventKind::Status {
                        battery_frac: self.battery_frac,
                        temperature_c: self.temperature_c,
                    },
                });
            }
        }
        Ok(out)
    }

    fn time_s(&self) -> f64 {
        self.steps as f64 / self.cfg.physics.step_hz
    }

    fn ground_truth(&self) -> Option<GroundTruth> {
        Some(self.truth_now())
    }
}
