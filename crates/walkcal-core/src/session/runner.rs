//! One calibration session from start to end, the same for a fresh run and a resumed one:
//! calibrate, save the profile, and say how it ended in the log.

use super::log::LogHeader;
use super::{Event, EventSink};
use crate::calibrate::{CalibError, CalibrationResult, Progress, profile_of, run};
use crate::profile::ProfileError;
use crate::robot::Robot;
use std::path::Path;

/// Errors of a session.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The calibration failed.
    #[error(transparent)]
    Calibration(#[from] CalibError),
    /// The profile could not be saved.
    #[error(transparent)]
    Profile(#[from] ProfileError),
    /// The log is not of a calibration.
    #[error("the session is a {0} run, not a calibration")]
    NotACalibration(String),
}

/// Runs the calibration the header describes on `robot`, saves the profile where the header
/// says, and ends the log with [`Event::RunFinished`] (or [`Event::RunAborted`] on an error).
/// An operator's control comes with the robot ([`crate::control::Controlled`]).
pub fn run_session(
    header: &LogHeader,
    robot: &mut dyn Robot,
    spacing: f64,
    sink: &mut dyn EventSink,
    progress: &mut dyn Progress,
) -> Result<CalibrationResult, SessionError> {
    let robot_id = robot.info().id;
    let Some(options) = &header.options else {
        return Err(SessionError::NotACalibration(header.command.clone()));
    };
    let result = match run(robot, spacing, options, sink, progress) {
        Ok(r) => r,
        Err(e) => {
            sink.emit(
                robot.time_s(),
                &Event::RunAborted {
                    reason: e.to_string(),
                },
            );
            return Err(e.into());
        }
    };
    let profile = profile_of(&result, &header.surface.name, &robot_id);
    let path = Path::new(&header.profile);
    if let Err(e) = profile.save_merged(path, header.force) {
        sink.emit(
            robot.time_s(),
            &Event::RunAborted {
                reason: e.to_string(),
            },
        );
        return Err(e.into());
    }
    sink.emit(
        robot.time_s(),
        &Event::ProfileSaved {
            path: header.profile.clone(),
        },
    );
    sink.emit(
        robot.time_s(),
        &Event::RunFinished {
            evaluations: result.evaluations,
            robot_seconds: result.robot_seconds,
        },
    );
    Ok(result)
}
