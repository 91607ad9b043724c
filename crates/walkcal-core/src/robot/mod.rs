//! The `Robot` trait, the seam every later part uses, and the robot's time-stamped events.
//!
//! A robot is driven by commands (parameters, a walk, stop) and observed through a stream of
//! events stamped with the robot's own clock. Robot time is the clock of the method: a
//! simulated robot advances it by stepping its physics, a real one by living. Ground truth
//! exists only for a simulated robot.

pub mod fake;

use crate::gait::{BodyVelocity, WalkMode, WalkParams};
use crate::venue::surface::Surface;
use serde::{Deserialize, Serialize};
use std::sync::Arc;

/// Errors a robot reports (serializable: the robot link carries them).
#[derive(Debug, Clone, PartialEq, thiserror::Error, Serialize, Deserialize)]
#[serde(tag = "kind", content = "detail", rename_all = "snake_case")]
pub enum RobotError {
    /// The robot refused a parameter set.
    #[error("robot refused the parameters: {0}")]
    BadParams(String),
    /// The robot is stopped by an emergency stop; it needs a reset.
    #[error("robot is emergency-stopped")]
    EStopped,
    /// The robot fell over.
    #[error("robot fell over at t = {t_s:.2} s")]
    Fell {
        /// Robot time of the fall.
        t_s: f64,
    },
    /// The link to the robot failed.
    #[error("robot link: {0}")]
    Link(String),
    /// The operator stopped the run.
    #[error("stopped by the operator")]
    Aborted,
    /// The robot is not safe to run on: a flat battery, hot motors.
    #[error("robot stopped: {0}")]
    Unsafe(String),
}

/// What the robot should do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum WalkCommand {
    /// Follow the calibration layout in `mode` at `speed` (m/s, or rad/s for rotational):
    /// the robot keeps to the line, times the marks, turns around at the end and searches
    /// for the line when it loses it, unattended.
    FollowLine {
        /// Walk mode.
        mode: WalkMode,
        /// Requested speed (m/s, or rad/s for rotational).
        speed: f64,
    },
    /// Walk open-loop at a body velocity (odometry and localization runs).
    Velocity(BodyVelocity),
}

/// Why a mark crossing is not part of a measured pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PassChange {
    /// The robot reached the end of the line and stops measuring.
    EndOfLine,
    /// The robot finished turning around (or reversing) and measures again.
    Resumed,
    /// The operator paused the walk and it goes on now: the pass so far is cut (added by the
    /// run control, not sent by robots).
    Interrupted,
    /// The robot lost the line and searches for it.
    LineLost,
    /// The robot found the line again.
    LineFound,
}

/// A robot event, stamped with robot time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotEvent {
    /// Robot time, s.
    pub t_s: f64,
    /// What happened.
    pub kind: RobotEventKind,
}

/// The kinds of robot event.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum RobotEventKind {
    /// A mark passed the camera's timing row (a star line passed the center column).
    MarkCrossed,
    /// The heading loop's mean turn command between the last two marks, while it held the
    /// robot on the line (sent with a mark): the turn the walk drifts by, with the opposite
    /// sign, for walking in the positive direction of the mode.
    HeadingHold {
        /// Mean turn command, rad/s.
        turn_radps: f64,
        /// Over how long, s.
        over_s: f64,
    },
    /// The line as the camera sees it (sent at a few hertz).
    LineSeen {
        /// Offset of the line in the view frame, m.
        offset_m: f64,
        /// Angle of the line in the view frame, rad.
        angle_rad: f64,
    },
    /// The robot's line-following state changed.
    Pass {
        /// What changed.
        change: PassChange,
    },
    /// A landmark seen by the camera: range and bearing from the robot.
    LandmarkSeen {
        /// Landmark name.
        name: String,
        /// Range, m.
        range_m: f64,
        /// Bearing, rad, positive to the left.
        bearing_rad: f64,
    },
    /// Battery and temperature.
    Status {
        /// Battery charge, 0..1.
        battery_frac: f64,
        /// Motor temperature, degrees Celsius.
        temperature_c: f64,
    },
    /// The link to the robot failed and recovered, or said something worth logging (added
    /// by the link's client, not sent by robots).
    Link {
        /// What happened.
        message: String,
    },
    /// The largest tilt of the trunk from level (roll or pitch, the larger) since the last
    /// such report, sent a few times a second: how close the walk comes to tipping over.
    Tilt {
        /// Peak tilt, rad.
        peak_rad: f64,
    },
    /// The robot tipped while walking and stopped the walk to catch itself (its fall guard):
    /// it stands where it is, upright, and walks again when told. Not a fall: nobody needs
    /// to pick it up, but the parameter set in use is not safe to walk.
    Stumbled {
        /// The trunk's tilt from level (roll or pitch, the larger) that set the guard off, rad.
        tilt_rad: f64,
    },
    /// Something went wrong on the robot.
    Fault {
        /// What.
        message: String,
    },
}

/// Ground truth of a simulated robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GroundTruth {
    /// Robot time, s.
    pub t_s: f64,
    /// Trunk position x, m.
    pub x_m: f64,
    /// Trunk position y, m.
    pub y_m: f64,
    /// Trunk height, m.
    pub z_m: f64,
    /// Heading, rad.
    pub yaw_rad: f64,
    /// Roll, rad.
    pub roll_rad: f64,
    /// Pitch, rad.
    pub pitch_rad: f64,
    /// True once the robot has fallen.
    pub fallen: bool,
}

/// What a robot says about itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotInfo {
    /// Robot id, written into profiles.
    pub id: String,
    /// Walk modes it can do.
    pub modes: Vec<WalkMode>,
    /// Whether it has ground truth (simulation only).
    pub has_ground_truth: bool,
    /// Whether [`Robot::swap_battery`] can be done without asking anyone (a simulator).
    pub can_swap_battery: bool,
}

/// The seam between walkcal and a robot, simulated or attached.
pub trait Robot {
    /// Who the robot is and what it can do.
    fn info(&self) -> RobotInfo;
    /// Sends a walk parameter set; it takes effect at once.
    fn set_params(&mut self, params: &WalkParams) -> Result<(), RobotError>;
    /// Starts (or changes) a walk.
    fn walk(&mut self, cmd: WalkCommand) -> Result<(), RobotError>;
    /// Stops walking and stands.
    fn stop(&mut self) -> Result<(), RobotError>;
    /// Emergency stop: motors go limp or hold at once; the robot refuses to walk until reset.
    fn estop(&mut self) -> Result<(), RobotError>;
    /// After a fall: the robot gets up (a simulated one is put back at its start pose, as an
    /// operator would) and stands, ready for the next command.
    fn get_up(&mut self) -> Result<(), RobotError>;
    /// Lets `dt_s` of robot time pass and returns the events of that time, in order.
    fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError>;
    /// The robot's clock, s.
    fn time_s(&self) -> f64;
    /// Ground truth, where the robot has it (a simulation).
    fn ground_truth(&self) -> Option<GroundTruth> {
        None
    }
    /// Asks whoever runs the robot to hold it for the operator (a pause, for a flat battery
    /// or hot motors); true if a run control will (see [`crate::control::Controlled`]), false
    /// if nobody can (the caller then stops the run).
    fn hold_for_operator(&mut self) -> bool {
        false
    }
    /// Has a charged battery put in now, where that can be done without asking anyone (a
    /// simulator's operator does it at once): the robot is taken up, its battery swapped, and
    /// it is set down at its start and stands, ready for the next command; the time that
    /// takes is robot time. False if it cannot be done here (a real robot's operator has to
    /// be asked: see [`Robot::hold_for_operator`]).
    fn swap_battery(&mut self) -> Result<bool, RobotError> {
        Ok(false)
    }
}

/// How a robot is set up for a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setup {
    /// The walk mode whose layout the robot stands at.
    pub mode: WalkMode,
    /// Where the robot stands (x m, y m, heading rad); `None`: the layout's start. A simulator
    /// puts it there, a real robot's operator does.
    pub start: Option<(f64, f64, f64)>,
    /// The seed of a simulated run (a real robot ignores it).
    pub seed: u64,
}

impl Setup {
    /// At the layout of `mode`, from its start, on a run seeded with `seed`.
    pub fn new(mode: WalkMode, seed: u64) -> Self {
        Self {
            mode,
            start: None,
            seed,
        }
    }
}

/// A robot set up for a run, and its layout's mark spacing (m, or rad for the star).
pub type Opened = (Box<dyn Robot + Send>, f64);

/// Where robots come from. Every job takes its robot from an opener, so a job neither knows
/// nor cares whether the robot is simulated, attached over a link, or a scripted fake; the
/// binary is the one place that builds openers from a `--robot` spec.
pub trait RobotOpener: Send + Sync {
    /// A robot set up as `setup` says.
    fn open(&self, setup: &Setup) -> Result<Opened, RobotError>;
    /// True when several robots can be open at once and run independent runs side by side (a
    /// simulator); false for one robot behind a link.
    fn concurrent(&self) -> bool {
        false
    }
    /// True when it builds a robot again exactly as it was for the same setup, so that a
    /// session can be derived again from its log and resumed (a simulator, a scripted robot);
    /// false for one robot behind a link, which has moved on.
    fn rebuildable(&self) -> bool {
        false
    }
}

/// Link news (a failure, a recovery) as they happen, for the operator.
pub type OnLink = Arc<dyn Fn(&str) + Send + Sync>;

/// Turns a robot spec (`sim`, `sim:VARIANT`, `tcp://HOST:PORT`) on a surface into an opener;
/// link news go to the `OnLink` given. The binary builds it (with the link's token bound in) and
/// hands it to the front ends; an error is one sentence naming the spec.
pub type Opening =
    Arc<dyn Fn(&str, &Surface, OnLink) -> Result<Box<dyn RobotOpener>, String> + Send + Sync>;
