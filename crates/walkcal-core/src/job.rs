//! Jobs: what a front end asks for, checked before any robot time is spent, then run on a robot
//! with a log. The command line and the terminal UI run the same job code, so a session reads
//! back the same whichever started it.
//!
//! - [`OdometryJob`]: sample the odometry table of one mode into a profile (stage 3).
//!
//! A job is checked first ([`OdometryJob::prepare`]: every error names the file or the option),
//! then the front end opens the robot and the log (a run that cannot start leaves no log
//! behind), then [`PreparedOdometry::run`] does the work and ends the log with
//! [`Event::RunFinished`], or [`Event::RunAborted`] with the reason.

use crate::gait::{WalkMode, WalkParams};
use crate::odometry::{OdometryPlan, OdometryTable, sample};
use crate::profile::{ModeProfile, Profile};
use crate::robot::Robot;
use crate::session::log::LogHeader;
use crate::session::{Event, EventSink};
use crate::venue::surface::Surface;
use std::path::PathBuf;

/// Why a job could not start or did not finish; each a sentence naming the file or option.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// An option is out of range.
    #[error("{0}")]
    Options(String),
    /// The profile could not be read or written.
    #[error(transparent)]
    Profile(#[from] crate::profile::ProfileError),
    /// The profile has no walk of the mode.
    #[error("profile {path} has no {mode} walk: calibrate {mode} walking first")]
    NoMode {
        /// The profile.
        path: String,
        /// The mode.
        mode: WalkMode,
    },
    /// The profile's surface is no preset and no surface file was given.
    #[error(
        "profile {path}: surface `{surface}` is not a preset: give the surface file with --surface"
    )]
    Surface {
        /// The profile.
        path: String,
        /// Its surface.
        surface: String,
    },
    /// The robot failed or the operator stopped the run.
    #[error(transparent)]
    Robot(#[from] crate::robot::RobotError),
}

/// Sample the odometry table of `mode` into the profile at `profile`: the profile's sets (or
/// the default walk) at the plan's speeds up to the mode's top speed.
#[derive(Debug, Clone)]
pub struct OdometryJob {
    /// The robot's spec (`sim`, `sim:VARIANT`, `tcp://HOST:PORT`), for the log.
    pub robot: String,
    /// The profile to read the sets from and write the table into (the old one kept `.bak`).
    pub profile: PathBuf,
    /// Walk mode.
    pub mode: WalkMode,
    /// The plan.
    pub plan: OdometryPlan,
    /// Sample the default walk (for comparison) instead of the calibrated sets.
    pub default_walk: bool,
    /// Seed of a simulated robot.
    pub seed: u64,
    /// The surface, where the profile's is not a preset (a surface file); `None`: the
    /// profile's.
    pub surface: Option<Surface>,
}

/// An odometry job that has been checked: its profile, surface and log header.
#[derive(Debug, Clone)]
pub struct PreparedOdometry {
    job: OdometryJob,
    profile: Profile,
    mode_profile: ModeProfile,
    surface: Surface,
    header: LogHeader,
}

impl OdometryJob {
    /// The walk's name in logs and output: `calibrated` or `default`.
    pub fn walk_name(&self) -> &'static str {
        if self.default_walk {
            "default"
        } else {
            "calibrated"
        }
    }

    /// Checks the plan and the profile (it has the mode; its surface is known) before any
    /// robot time is spent.
    pub fn prepare(self) -> Result<PreparedOdometry, JobError> {
        self.plan.validate().map_err(JobError::Options)?;
        let profile = Profile::load(&self.profile)?;
        let path = self.profile.display().to_string();
        let Some(mode_profile) = profile.modes.get(self.mode.name()).cloned() else {
            return Err(JobError::NoMode {
                path,
                mode: self.mode,
            });
        };
        let surface = match &self.surface {
            Some(s) => s.clone(),
            None => Surface::resolve(&profile.surface).map_err(|_| JobError::Surface {
                path,
                surface: profile.surface.clone(),
            })?,
        };
        let header = LogHeader::for_command(
            "odometry",
            &self.robot,
            surface.clone(),
            self.mode,
            self.seed,
            serde_json::json!({"plan": self.plan, "walk": self.walk_name()}),
            &self.profile,
        );
        Ok(PreparedOdometry {
            job: self,
            profile,
            mode_profile,
            surface,
            header,
        })
    }
}

impl PreparedOdometry {
    /// The job.
    pub fn job(&self) -> &OdometryJob {
        &self.job
    }

    /// The surface the robot walks on.
    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    /// The log's header.
    pub fn header(&self) -> &LogHeader {
        &self.header
    }

    /// The profile's surface name.
    pub fn profile_surface(&self) -> &str {
        &self.profile.surface
    }

    /// Samples the table on `robot` (its layout's marks `spacing` apart), writes it into the
    /// profile, and ends the log with [`Event::ProfileSaved`] and [`Event::RunFinished`] (or
    /// [`Event::RunAborted`] with the reason).
    pub fn run(
        mut self,
        robot: &mut dyn Robot,
        spacing: f64,
        sink: &mut dyn EventSink,
    ) -> Result<OdometryTable, JobError> {
        let r = self.sample_and_save(robot, spacing, sink);
        match &r {
            Ok(table) => sink.emit(
                robot.time_s(),
                &Event::RunFinished {
                    evaluations: table.rows.iter().map(|r| r.n as u32).sum(),
                    robot_seconds: table.robot_seconds,
                },
            ),
            Err(e) => sink.emit(
                robot.time_s(),
                &Event::RunAborted {
                    reason: e.to_string(),
                },
            ),
        }
        r
    }

    fn sample_and_save(
        &mut self,
        robot: &mut dyn Robot,
        spacing: f64,
        sink: &mut dyn EventSink,
    ) -> Result<OdometryTable, JobError> {
        let (mode, default_walk) = (self.job.mode, self.job.default_walk);
        let sets = self.profile.clone();
        let params_for = move |v: f64| -> WalkParams {
            if default_walk {
                WalkParams::default()
            } else {
                sets.set_for(mode, v).copied().unwrap_or_default()
            }
        };
        let table = sample(
            robot,
            spacing,
            mode,
            self.mode_profile.v_max,
            &params_for,
            &self.job.plan,
            sink,
        )?;
        // The profile as it is now (it may have changed while the robot walked), with the new
        // table in it.
        let mut profile = Profile::load(&self.job.profile)?;
        let Some(entry) = profile.modes.get_mut(mode.name()) else {
            return Err(JobError::NoMode {
                path: self.job.profile.display().to_string(),
                mode,
            });
        };
        if default_walk {
            entry.odometry_default_walk = Some(table.clone());
        } else {
            entry.odometry = Some(table.clone());
        }
        profile.save(&self.job.profile, true)?;
        sink.emit(
            robot.time_s(),
            &Event::ProfileSaved {
                path: self.job.profile.display().to_string(),
            },
        );
        Ok(table)
    }
}
