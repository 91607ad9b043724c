//! walkcal: a field-calibration assistant for quadruped walks.
//!
//! The core (`gait` to `session`) knows nothing of the terminal. See README.md for the map.

pub mod calibrate;
pub mod gait;
pub mod layout_check;
pub mod link;
pub mod localize;
pub mod measure;
pub mod odometry;
pub mod open;
pub mod optbench;
pub mod profile;
pub mod robot;
pub mod session;
pub mod simwalk;
pub mod tui;
pub mod venue;
