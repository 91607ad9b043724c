//! Jobs: what a front end asks for, checked before any robot time is spent, then run on a robot
//! with a log. The command line and the terminal UI run the same job code, so a session reads
//! back the same whichever started it.
//!
//! - [`OdometryJob`]: sample the odometry table of one mode into a profile (stage 3);
//! - [`LocalizeJob`]: the EKF experiment on the test trajectories under the three conditions
//!   (stage 4), each run on a robot of its own from the front end's opener.
//!
//! A job is checked first ([`OdometryJob::prepare`]: every error names the file or the option),
//! then the front end opens the robot and the log (a run that cannot start leaves no log
//! behind), then [`PreparedOdometry::run`] does the work and ends the log with
//! [`Event::RunFinished`], or [`Event::RunAborted`] with the reason.

use crate::control::{Controlled, RunControl};
use crate::event::{Event, EventSink, VecSink};
use crate::gait::{WalkMode, WalkParams};
use crate::localize::{
    Condition, Field, LandmarkCamera, LocalizeError, RecomputedRun, RunErrors, Trajectory,
    run_trajectory_on,
};
use crate::odometry::{OdometryModel, OdometryPlan, OdometryTable, sample};
use crate::profile::Profile;
use crate::robot::{Robot, RobotError, RobotOpener, Setup};
use crate::session::log::LogHeader;
use crate::venue::surface::Surface;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Why a job could not start or did not finish; each a sentence naming the file or option.
#[derive(Debug, thiserror::Error)]
pub enum JobError {
    /// An option is out of range.
    #[error(transparent)]
    Options(#[from] crate::BadOption),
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
    /// The profile lacks what the job needs (an odometry table, say).
    #[error("{0}")]
    Missing(String),
    /// The robot could not be opened or set up.
    #[error("--robot {spec}: {error}")]
    Open {
        /// The robot's spec.
        spec: String,
        /// What went wrong.
        error: RobotError,
    },
    /// The robot failed or the operator stopped the run.
    #[error(transparent)]
    Robot(#[from] RobotError),
    /// A localization run failed.
    #[error(transparent)]
    Localize(#[from] LocalizeError),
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
    /// The mode's top speed in the profile.
    v_max: f64,
    surface: Surface,
    header: LogHeader,
}

/// The surface a job's robots walk on: `given`, or else the preset the profile at `path`
/// names.
fn surface_for(
    given: &Option<Surface>,
    profile: &Profile,
    path: &Path,
) -> Result<Surface, JobError> {
    match given {
        Some(s) => Ok(s.clone()),
        None => Surface::resolve(&profile.surface).map_err(|_| JobError::Surface {
            path: path.display().to_string(),
            surface: profile.surface.clone(),
        }),
    }
}

impl OdometryJob {
    /// The walk's name in logs and output: `calibrated` or `default`.
    pub(crate) fn walk_name(&self) -> &'static str {
        if self.default_walk {
            "default"
        } else {
            "calibrated"
        }
    }

    /// Checks the plan and the profile (it has the mode; its surface is known) before any
    /// robot time is spent.
    pub fn prepare(self) -> Result<PreparedOdometry, JobError> {
        self.plan.validate()?;
        let profile = Profile::load(&self.profile)?;
        let Some(v_max) = profile.modes.get(self.mode.name()).map(|m| m.v_max) else {
            return Err(JobError::NoMode {
                path: self.profile.display().to_string(),
                mode: self.mode,
            });
        };
        let surface = surface_for(&self.surface, &profile, &self.profile)?;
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
            v_max,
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
        self,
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
        &self,
        robot: &mut dyn Robot,
        spacing: f64,
        sink: &mut dyn EventSink,
    ) -> Result<OdometryTable, JobError> {
        let (mode, default_walk) = (self.job.mode, self.job.default_walk);
        let params_for = |v: f64| -> WalkParams {
            if default_walk {
                WalkParams::default()
            } else {
                self.profile.set_for(mode, v).copied().unwrap_or_default()
            }
        };
        let table = sample(
            robot,
            spacing,
            mode,
            self.v_max,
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

/// The three conditions of the localization experiment, in table order: the original walk
/// with the nominal odometry model, the original walk with its sampled tables, the calibrated
/// walk with its tables.
pub const CONDITIONS: [&str; 3] = ["original", "calibrated_odometry", "calibrated"];

/// The localization experiment: every trajectory under every condition, `seeds` runs each,
/// each on a robot of its own.
#[derive(Debug, Clone)]
pub struct LocalizeJob {
    /// The robot's spec (`sim`, `sim:VARIANT`, `tcp://HOST:PORT`), for the log.
    pub robot: String,
    /// The profile with the calibrated sets and the odometry tables.
    pub profile: PathBuf,
    /// `linear`, `lateral`, `circular` or `all`.
    pub trajectory: String,
    /// Runs per trajectory and condition (1..=100).
    pub seeds: u64,
    /// The first run's seed.
    pub first_seed: u64,
    /// The surface, where the profile's is not a preset; `None`: the profile's.
    pub surface: Option<Surface>,
    /// The field and its landmarks.
    pub field: Field,
}

/// A localization job that has been checked.
#[derive(Debug, Clone)]
pub struct PreparedLocalize {
    job: LocalizeJob,
    trajectories: Vec<Trajectory>,
    profile: Profile,
    surface: Surface,
    header: LogHeader,
}

/// The odometry table a condition needs, or a sentence naming what is missing.
fn odometry_table<'p>(
    profile: &'p Profile,
    path: &Path,
    mode: WalkMode,
    default_walk: bool,
) -> Result<&'p OdometryTable, JobError> {
    let m = profile
        .modes
        .get(mode.name())
        .ok_or_else(|| JobError::NoMode {
            path: path.display().to_string(),
            mode,
        })?;
    let t = if default_walk {
        m.odometry_default_walk.as_ref()
    } else {
        m.odometry.as_ref()
    };
    t.ok_or_else(|| {
        JobError::Missing(format!(
            "profile {} has no odometry table of the {} walk for {mode} walking: run walkcal odometry --profile {} --mode {mode}{}",
            path.display(),
            if default_walk { "default" } else { "calibrated" },
            path.display(),
            if default_walk { " --walk default" } else { "" }
        ))
    })
}

impl LocalizeJob {
    /// Checks the options and the profile (every condition's tables are there) before any
    /// robot time is spent.
    pub fn prepare(self) -> Result<PreparedLocalize, JobError> {
        let trajectories: Vec<Trajectory> = match self.trajectory.as_str() {
            "all" => Trajectory::ALL.to_vec(),
            t => vec![
                *Trajectory::ALL
                    .iter()
                    .find(|x| x.name() == t)
                    .ok_or_else(|| {
                        JobError::Options(crate::BadOption(format!(
                            "--trajectory {t} is not linear, lateral, circular or all"
                        )))
                    })?,
            ],
        };
        if !(1..=100).contains(&self.seeds) {
            return Err(JobError::Options(crate::BadOption(format!(
                "--seeds {} is outside 1..=100",
                self.seeds
            ))));
        }
        let profile = Profile::load(&self.profile)?;
        let surface = surface_for(&self.surface, &profile, &self.profile)?;
        for m in WalkMode::ALL
            .into_iter()
            .filter(|m| trajectories.iter().any(|t| t.modes().contains(m)))
        {
            odometry_table(&profile, &self.profile, m, true)?;
            odometry_table(&profile, &self.profile, m, false)?;
        }
        let header = LogHeader::for_command(
            "localize",
            &self.robot,
            surface.clone(),
            WalkMode::Forward,
            self.first_seed,
            // Everything the runs depend on, to understand a run from its log alone: the
            // landmark camera and the profile in use (every condition's sets and tables).
            serde_json::json!({
                "trajectory": self.trajectory,
                "seeds": self.seeds,
                "field": self.field,
                "camera": LandmarkCamera::default(),
                "profile_in_use": profile,
            }),
            &self.profile,
        );
        Ok(PreparedLocalize {
            job: self,
            trajectories,
            profile,
            surface,
            header,
        })
    }
}

/// A sink that remembers the robot time of the last event through it.
struct LastTime<'a> {
    inner: &'a mut dyn EventSink,
    t_s: f64,
}

impl EventSink for LastTime<'_> {
    fn emit(&mut self, robot_s: f64, event: &Event) {
        self.t_s = self.t_s.max(robot_s);
        self.inner.emit(robot_s, event);
    }
}

/// One run's outcome and the events it logged.
type Done = (
    usize,
    Trajectory,
    u64,
    Result<RunErrors, JobError>,
    Vec<(f64, Event)>,
);

impl PreparedLocalize {
    /// The job.
    pub fn job(&self) -> &LocalizeJob {
        &self.job
    }

    /// The trajectories run.
    pub fn trajectories(&self) -> &[Trajectory] {
        &self.trajectories
    }

    /// The surface the robots walk on.
    pub fn surface(&self) -> &Surface {
        &self.surface
    }

    /// The log's header.
    pub fn header(&self) -> &LogHeader {
        &self.header
    }

    /// How many runs the experiment makes.
    pub fn run_count(&self) -> usize {
        self.runs().len()
    }

    /// The runs, in table order: (condition, trajectory, seed).
    fn runs(&self) -> Vec<(usize, Trajectory, u64)> {
        let (seeds, first) = (self.job.seeds, self.job.first_seed);
        (0..CONDITIONS.len())
            .flat_map(|c| {
                self.trajectories
                    .iter()
                    .flat_map(move |t| (0..seeds).map(move |s| (c, *t, first + s)))
            })
            .collect()
    }

    /// The robot of the run `(t, s)`, standing at the trajectory's start on a run seeded `s`.
    fn open(
        &self,
        opener: &dyn RobotOpener,
        t: Trajectory,
        s: u64,
    ) -> Result<Box<dyn Robot + Send>, JobError> {
        let mut setup = Setup::new(WalkMode::Forward, s);
        setup.start = Some(t.start());
        opener
            .open(&setup)
            .map(|(r, _)| r)
            .map_err(|error| JobError::Open {
                spec: self.job.robot.clone(),
                error,
            })
    }

    /// The first run's robot, opened now when `opener` has one robot (behind a link), so
    /// that a run that cannot start leaves no log behind; `None` for a simulator.
    pub fn open_first(
        &self,
        opener: &dyn RobotOpener,
    ) -> Result<Option<Box<dyn Robot + Send>>, JobError> {
        match (opener.concurrent(), self.runs().first()) {
            (false, Some(&(_, t, s))) => self.open(opener, t, s).map(Some),
            _ => Ok(None),
        }
    }

    /// Runs every run (two at once on a simulator, one after another behind a link; `first`
    /// from [`Self::open_first`]), each robot obeying `control` where given, and logs them
    /// to `sink` in table order, ending with [`Event::RunFinished`] (or
    /// [`Event::RunAborted`]). Returns the runs' errors, in table order.
    pub fn run(
        self,
        opener: &dyn RobotOpener,
        first: Option<Box<dyn Robot + Send>>,
        sink: &mut dyn EventSink,
        control: Option<Arc<RunControl>>,
    ) -> Result<Vec<RecomputedRun>, JobError> {
        let mut last = LastTime {
            inner: sink,
            t_s: 0.0,
        };
        let r = self.run_all(opener, first, &mut last, control);
        let (sink, t) = (last.inner, last.t_s);
        match &r {
            Ok(runs) => sink.emit(
                t,
                &Event::RunFinished {
                    evaluations: runs.len() as u32,
                    robot_seconds: self.runs().iter().map(|(_, t, _)| t.duration_s()).sum(),
                },
            ),
            Err(e) => sink.emit(
                t,
                &Event::RunAborted {
                    reason: e.to_string(),
                },
            ),
        }
        r
    }

    fn run_all(
        &self,
        opener: &dyn RobotOpener,
        mut first: Option<Box<dyn Robot + Send>>,
        sink: &mut dyn EventSink,
        control: Option<Arc<RunControl>>,
    ) -> Result<Vec<RecomputedRun>, JobError> {
        let conditions = self.conditions();
        let camera = LandmarkCamera::default();
        let jobs = self.runs();
        let run = |r: &mut (dyn Robot + Send), c: usize, t: Trajectory, s: u64| -> Done {
            let mut events = VecSink::default();
            let cond = &conditions[c];
            let field = &self.job.field;
            let res = match &control {
                Some(k) => {
                    let mut r = Controlled::new(r, k.clone());
                    run_trajectory_on(&mut r, field, &camera, t, cond, s, &mut events)
                }
                None => run_trajectory_on(r, field, &camera, t, cond, s, &mut events),
            };
            (c, t, s, res.map_err(JobError::from), events.0)
        };
        let mut results: Vec<Done> = if !opener.concurrent() {
            // One robot: the runs one after another.
            let mut out: Vec<Done> = Vec::new();
            for &(c, t, s) in &jobs {
                let mut r = match first.take() {
                    Some(r) => r,
                    None => self.open(opener, t, s)?,
                };
                out.push(run(r.as_mut(), c, t, s));
            }
            out
        } else {
            // Two workers: the runs are independent (this machine has two cores).
            let next = std::sync::atomic::AtomicUsize::new(0);
            std::thread::scope(|scope| {
                let workers: Vec<_> = (0..2)
                    .map(|_| {
                        scope.spawn(|| {
                            let mut out: Vec<Done> = Vec::new();
                            loop {
                                let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                                let Some(&(c, t, s)) = jobs.get(i) else { break };
                                match self.open(opener, t, s) {
                                    Ok(mut r) => out.push(run(r.as_mut(), c, t, s)),
                                    Err(e) => out.push((c, t, s, Err(e), Vec::new())),
                                }
                            }
                            out
                        })
                    })
                    .collect();
                workers
                    .into_iter()
                    .flat_map(|w| w.join().unwrap_or_default())
                    .collect()
            })
        };
        results.sort_by_key(|(c, t, s, _, _)| (*c, t.name(), *s));
        let mut runs: Vec<RecomputedRun> = Vec::new();
        for (c, t, s, r, events) in results {
            for (time, e) in &events {
                sink.emit(*time, e);
            }
            runs.push(RecomputedRun {
                condition: conditions[c].name.clone(),
                trajectory: t.name().into(),
                seed: s,
                errors: r?,
                track: Vec::new(),
            });
        }
        Ok(runs)
    }

    /// The three conditions: which set walks each velocity, which odometry model predicts it.
    fn conditions(&self) -> [Condition; 3] {
        let path = &self.job.profile;
        let model = |m: WalkMode, default_walk: bool| -> OdometryModel {
            odometry_table(&self.profile, path, m, default_walk)
                .map(|t| OdometryModel::Table(t.rows.clone()))
                .unwrap_or_else(|_| OdometryModel::nominal())
        };
        let tables = |default_walk: bool| -> Vec<(WalkMode, OdometryModel)> {
            WalkMode::ALL
                .iter()
                .map(|m| (*m, model(*m, default_walk)))
                .collect()
        };
        let (default_tables, calibrated_tables) = (tables(true), tables(false));
        let pick = |tables: &[(WalkMode, OdometryModel)], m: WalkMode| -> OdometryModel {
            tables
                .iter()
                .find(|(k, _)| *k == m)
                .map(|(_, t)| t.clone())
                .unwrap_or_else(OdometryModel::nominal)
        };
        let pc = self.profile.clone();
        [
            Condition {
                name: CONDITIONS[0].into(),
                params: Box::new(|_, _| WalkParams::default()),
                odometry: Box::new(|_| OdometryModel::nominal()),
            },
            Condition {
                name: CONDITIONS[1].into(),
                params: Box::new(|_, _| WalkParams::default()),
                odometry: Box::new(move |m| pick(&default_tables, m)),
            },
            Condition {
                name: CONDITIONS[2].into(),
                params: Box::new(move |m, v| pc.set_for(m, v).copied().unwrap_or_default()),
                odometry: Box::new(move |m| pick(&calibrated_tables, m)),
            },
        ]
    }
}
