//! The simulated robot's integration tests in one binary (one link, the two test threads
//! shared): its physics, camera and variation, and calibration and the layout check on it.
//! Each module opens with the invariant it checks.

mod calibrate_sim;
mod common;
mod layout_check;
mod own_turn;
mod sim_camera;
mod sim_physics;
mod sim_variation;
