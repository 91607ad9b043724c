//! walkcal-core: everything a field calibration is, with no simulator, no terminal and no
//! network in it.
//!
//! - [`gait`]: the 8 walk parameters, their ranges, the walk modes;
//! - [`venue`]: the surface and the tape layout, as plain data;
//! - [`robot`]: the `Robot` trait every robot implements, its events, the `RobotOpener` jobs
//!   take their robots from, and a scripted fake robot for fast tests;
//! - [`measure`]: mark timings to speeds; [`calibrate`]: the measurer, the stages, the
//!   optimizers and the confirmation race;
//! - [`odometry`], [`localize`]: the odometry tables and model, the EKF experiment;
//! - [`layout_check`]: the verification run of a laid layout;
//! - [`control`]: the operator's pause, pace, abort and e-stop, obeyed by a robot wrapper so
//!   every job obeys them alike;
//! - [`profile`]: surface profiles; [`session`]: the event vocabulary, logs, folded state,
//!   resume and the session runner.
//!
//! The simulated robot (`walkcal-sim`), the robot link (`walkcal-link`) and the terminal UI
//! (`walkcal-tui`) build on this crate; the `walkcal` binary puts them together.

pub mod calibrate;
pub mod control;
pub mod event;
pub mod gait;
pub mod job;
pub mod layout_check;
pub mod localize;
pub mod measure;
pub mod odometry;
pub mod profile;
pub mod robot;
pub mod session;
pub mod venue;

/// An option or setting outside its range, or not one of its choices: one sentence that names
/// it ("--speeds 1 is outside 2..=100").
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadOption(pub String);
