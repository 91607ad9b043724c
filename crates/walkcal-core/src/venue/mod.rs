//! The venue a calibration happens in, as plain data: the surface the robot walks on and the
//! tape layout laid on it. The layout check, the simulator, the screens and the profiles all
//! read it; nothing here simulates anything.
//!
//! - [`surface`]: the surface presets and surface files (friction, contact stiffness, pile);
//! - [`layout`]: the taped layouts (a straight line with marks, a star of lines).

pub mod layout;
pub mod surface;
