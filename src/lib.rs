//! walkcal: a field-calibration assistant for quadruped walks. This library is the binary's
//! own: [`open`], the one place that turns a `--robot` spec into robots. The rest lives in
//! the workspace's crates: `walkcal-core` (calibration, odometry, localization, sessions, the
//! `Robot` trait), `walkcal-sim` (the simulated robot and its benches), `walkcal-link` (the
//! robot link) and `walkcal-tui` (the terminal UI). See README.md for the map.

pub mod open;
