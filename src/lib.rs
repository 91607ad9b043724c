//! walkcal: a field-calibration assistant for quadruped walks.
//!
//! The core (`gait`, `robot`) knows nothing of the terminal. See README.md for the map.

pub mod gait;
pub mod robot;
pub mod simwalk;
