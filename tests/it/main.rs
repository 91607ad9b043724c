//! Every integration test in one binary: one link instead of one per file, and the tests of
//! all files share the two test threads (most files are one long test each). Each module
//! opens with the invariant it checks.

mod calibrate_cli;
mod cli;
mod common;
mod link_protocol;
mod localize;
mod localize_log;
mod odometry_cli;
mod optimizers;
mod report;
mod robot_link;
mod session_log;
mod session_resume;
mod tui;
mod tui_pty;
