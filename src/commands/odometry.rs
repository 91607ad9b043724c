//! `walkcal odometry` (stage 3: sample the odometry table into a profile) and
//! `walkcal localize` (stage 4: the EKF on the three trajectories under three conditions).

use super::print_json;
use std::path::Path;
use walkcal_core::gait::WalkMode;
use walkcal_core::job::{CONDITIONS, LocalizeJob, OdometryJob};
use walkcal_core::localize::{Field, RecomputedRun, Table3, recompute, stats};
use walkcal_core::odometry::OdometryPlan;
use walkcal_core::session::JsonlSink;
use walkcal_core::session::log::create_log;
use walkcal_core::venue::surface::Surface;

/// Which walk the odometry table is sampled with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Walk {
    /// The profile's calibrated sets.
    Calibrated,
    /// The default parameter set (for comparison).
    Default,
}

/// The surface `--surface` names, if given.
fn surface_given(given: Option<&str>) -> Result<Option<Surface>, String> {
    given
        .map(|s| Surface::resolve(s).map_err(|e| e.to_string()))
        .transpose()
}

/// Options of `walkcal odometry`.
pub struct OdometryArgs<'a> {
    /// `--robot`, once per robot: sim, sim:VARIANT or tcp://HOST:PORT.
    pub robots: &'a [String],
    /// The robot link's token.
    pub token: Option<&'a str>,
    /// The profile to read the sets from and write the table into (one robot only; default:
    /// each robot's `profiles/<robot id>-<surface>.toml`).
    pub profile: Option<&'a Path>,
    /// Walk mode.
    pub mode: WalkMode,
    /// The plan.
    pub plan: OdometryPlan,
    /// Seed of the simulated robot.
    pub seed: u64,
    /// Which walk.
    pub walk: Walk,
    /// Surface override (without a profile: the surface whose profiles are used; hard).
    pub surface: Option<&'a str>,
    /// Log path (one robot only).
    pub log: Option<&'a str>,
    /// JSON out.
    pub json: bool,
}

/// The run's notes (a fall, a plan that fell short) as the operator's lines on stderr, named
/// by the robot in a team.
struct NotesToStderr(Option<String>);

impl walkcal_core::event::EventSink for NotesToStderr {
    fn emit(&mut self, _robot_s: f64, event: &walkcal_core::event::Event) {
        if let walkcal_core::event::Event::Note { message } = event {
            match &self.0 {
                Some(id) => eprintln!("[{id}] note: {message}"),
                None => eprintln!("note: {message}"),
            }
        }
    }
}

/// What one robot's sampling gave: its id, profile, the profile's surface, its log, and its
/// table (or why it has none).
type Sampled = (
    String,
    std::path::PathBuf,
    String,
    std::path::PathBuf,
    Result<walkcal_core::odometry::OdometryTable, String>,
);

/// One robot's odometry sampling, checked and ready: the job, the robot, its log.
struct Ready {
    job: walkcal_core::job::PreparedOdometry,
    robot: walkcal_core::robot::Opened,
    id: String,
    profile: std::path::PathBuf,
    log_path: std::path::PathBuf,
    sink: JsonlSink<std::io::BufWriter<std::fs::File>>,
}

/// `walkcal odometry`: one robot, or each robot of a team at once (each on its own thread,
/// with its own log and its own profile; one robot's failure stops that robot only). Every
/// robot is opened and its profile checked before any walks.
pub fn odometry(a: OdometryArgs) -> Result<(), String> {
    let n = a.robots.len();
    super::refuse_one_file_for_a_team(n, a.profile.is_some(), a.log.is_some())?;
    let surface = surface_given(a.surface)?;
    let job_for = |spec: &str, profile: &Path| {
        OdometryJob {
            robot: spec.into(),
            profile: profile.to_path_buf(),
            mode: a.mode,
            plan: a.plan,
            default_walk: a.walk == Walk::Default,
            seed: a.seed,
            surface: surface.clone(),
        }
        .prepare()
        .map_err(|e| e.to_string())
    };
    let mut checked = Vec::new();
    for spec in a.robots {
        // A named profile is checked before the robot is opened; the default one is named by
        // the robot's id. The robot before the log: a run that cannot start leaves no log.
        let (job, robot) = match a.profile {
            Some(p) => {
                let job = job_for(spec, p)?;
                let robot = super::open_robot(spec, a.token, job.surface(), a.mode, a.seed)?;
                (job, robot)
            }
            None => {
                let walk_on = surface.clone().unwrap_or_else(Surface::hard);
                let robot = super::open_robot(spec, a.token, &walk_on, a.mode, a.seed)?;
                let id = robot.0.info().id;
                if let Some((other, _, _)) = checked
                    .iter()
                    .find(|(_, _, i): &&(walkcal_core::job::PreparedOdometry, _, String)| *i == id)
                {
                    return Err(super::same_id(&other.job().robot, spec, &id));
                }
                let p = walkcal_core::profile::default_path(&id, &walk_on.name);
                (job_for(spec, &p)?, robot)
            }
        };
        let id = robot.0.info().id;
        checked.push((job, robot, id));
    }
    // Every robot ready: now the logs.
    let mut ready: Vec<Ready> = Vec::new();
    for (job, robot, id) in checked {
        let profile = job.job().profile.clone();
        let sname = job.surface().name.clone();
        let name = (n > 1).then(|| {
            walkcal_core::session::log::robot_log_name(
                &walkcal_core::session::log::log_stamp(),
                &id,
                &sname,
                a.mode,
            )
        });
        let (log_path, file) =
            create_log(Path::new("."), a.log.or(name.as_deref()), &sname, a.mode)
                .map_err(|e| e.to_string())?;
        let sink = JsonlSink::new(std::io::BufWriter::new(file), job.header())
            .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
        ready.push(Ready {
            job,
            robot,
            id,
            profile,
            log_path,
            sink,
        });
    }
    let team = n > 1;
    let jobs: Vec<Box<dyn FnOnce() -> Sampled + Send>> = ready
        .into_iter()
        .map(|r| {
            Box::new(move || {
                let Ready {
                    job,
                    robot: (mut robot, spacing),
                    id,
                    profile,
                    log_path,
                    mut sink,
                } = r;
                let profile_surface = job.profile_surface().to_string();
                let mut notes = NotesToStderr(team.then(|| id.clone()));
                let table = job
                    .run(
                        robot.as_mut(),
                        spacing,
                        &mut walkcal_core::event::Tee(&mut sink, &mut notes),
                    )
                    .map_err(|e| e.to_string());
                let table = match (table, &sink.error) {
                    (Ok(_), Some(e)) => Err(format!(
                        "log {} could not be written: {e}",
                        log_path.display()
                    )),
                    (t, _) => t,
                };
                (id, profile, profile_surface, log_path, table)
            }) as Box<dyn FnOnce() -> Sampled + Send>
        })
        .collect();
    let done = walkcal_core::session::team::run_each(jobs);
    let mut failed = Vec::new();
    let mut objects = Vec::new();
    for (k, (outcome, _wall_s)) in done.into_iter().enumerate() {
        let spec = &a.robots[k];
        let (id, profile, profile_surface, log_path, table) = match outcome {
            Ok(v) => v,
            Err(why) => {
                failed.push(format!(
                    "robot {spec}: stopped on an internal error ({why})"
                ));
                continue;
            }
        };
        let table = match table {
            Ok(t) => t,
            Err(why) => {
                if !team {
                    return Err(why);
                }
                failed.push(format!("robot {id}: {why}"));
                objects.push(serde_json::json!({
                    "robot": spec, "robot_id": id, "error": why,
                    "log": log_path.display().to_string(),
                }));
                continue;
            }
        };
        if a.json {
            let mut v = serde_json::json!({
                "mode": a.mode,
                "walk": format!("{:?}", a.walk).to_lowercase(),
                "adaptive": a.plan.adaptive,
                "robot_seconds": table.robot_seconds,
                "model_error": table.model_error,
                "measurements": table.rows.iter().map(|r| r.n).sum::<usize>(),
                "table": table.rows,
                "profile": profile.display().to_string(),
                "log": log_path.display().to_string(),
            });
            if team {
                v["robot"] = serde_json::json!(spec);
                v["robot_id"] = serde_json::json!(id);
            }
            objects.push(v);
            continue;
        }
        if team {
            println!("robot {id} ({spec}):");
        }
        println!(
            "{} odometry ({:?} walk) on {}: {} speeds, {:.1} robot min, model error {:.4} {}; written to {}",
            a.mode,
            a.walk,
            profile_surface,
            table.rows.len(),
            table.robot_seconds / 60.0,
            table.model_error,
            a.mode.unit(),
            profile.display()
        );
        for r in &table.rows {
            println!(
                "  {:>7.3} -> {:>7.3} +- {:.3} (n {})",
                r.requested, r.mean, r.stdev, r.n
            );
        }
    }
    if a.json {
        if team {
            print_json(&serde_json::json!({
                "robots": objects,
                "summary": {"robots": n, "finished": n - failed.len(), "failed": failed.len()},
            }))?;
        } else if let Some(v) = objects.first() {
            print_json(v)?;
        }
    }
    super::team_ended(n, &failed)
}

/// `walkcal localize`.
#[allow(clippy::too_many_arguments)]
pub fn localize(
    robot: &str,
    token: Option<&str>,
    profile_path: &Path,
    trajectory: &str,
    seeds: u64,
    first_seed: u64,
    surface: Option<&str>,
    field: Option<&str>,
    log: Option<&str>,
    json: bool,
) -> Result<(), String> {
    let field = match field {
        Some(f) => Field::load(Path::new(f)).map_err(|e| e.to_string())?,
        None => Field::default(),
    };
    let surface = surface_given(surface)?;
    let job = LocalizeJob {
        robot: robot.into(),
        profile: profile_path.to_path_buf(),
        trajectory: trajectory.into(),
        seeds,
        first_seed,
        surface,
        field,
    }
    .prepare()
    .map_err(|e| e.to_string())?;
    // The robot first: a run that cannot start leaves no log behind.
    let opener = walkcal::open::opener(robot, token, job.surface(), walkcal::open::stderr_news())
        .map_err(|e| e.to_string())?;
    let first = job.open_first(opener.as_ref()).map_err(|e| e.to_string())?;
    let (log_path, file) = create_log(Path::new("."), log, &job.surface().name, WalkMode::Forward)
        .map_err(|e| e.to_string())?;
    let mut sink = JsonlSink::new(std::io::BufWriter::new(file), job.header())
        .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
    let runs = job
        .run(opener.as_ref(), first, &mut sink, None)
        .map_err(|e| e.to_string())?;
    if let Some(e) = &sink.error {
        return Err(format!(
            "log {} could not be written: {e}",
            log_path.display()
        ));
    }
    report(&runs, Some(&log_path), json)
}

/// `walkcal localize --from-log LOG`: every localization run of the log recomputed from its
/// logged odometry inputs, landmark observations and truth.
pub fn localize_from_log(log: &Path, json: bool) -> Result<(), String> {
    let read = walkcal_core::session::log::read_log(log, false).map_err(|e| e.to_string())?;
    let runs = recompute(
        read.lines
            .iter()
            .copied()
            .zip(read.records.iter().map(|r| &r.event)),
    )
    .map_err(|e| format!("log {}, {e}", log.display()))?;
    if runs.is_empty() {
        return Err(format!(
            "log {} holds no complete localization run (it is not a `walkcal localize` log, or it was cut short)",
            log.display()
        ));
    }
    report(&runs, None, json)
}

/// The Table-3 figures of `runs`, per condition and per condition and trajectory.
fn report(runs: &[RecomputedRun], log: Option<&Path>, json: bool) -> Result<(), String> {
    let t3 = Table3::of(runs);
    let trajs = &t3.trajectories;
    let table = &t3.conditions;
    let by_traj: serde_json::Map<String, serde_json::Value> = t3
        .by_trajectory
        .iter()
        .map(|(c, t, s)| {
            (
                format!("{c}/{t}"),
                serde_json::to_value(s).unwrap_or_default(),
            )
        })
        .collect();
    let reduction = t3.mean_reduction();
    if json {
        let conds: serde_json::Map<String, serde_json::Value> = table
            .iter()
            .map(|(n, s)| (n.to_string(), serde_json::to_value(s).unwrap_or_default()))
            .collect();
        let mut out = serde_json::json!({
            "trajectories": trajs,
            "seeds": t3.seeds.len(),
            "conditions": conds,
            "by_trajectory": by_traj,
            "mean_reduction": reduction,
        });
        if let Some(l) = log {
            out["log"] = l.display().to_string().into();
        }
        return print_json(&out);
    }
    println!(
        "condition             mean mm (95 %)  stdev mm  median mm  max mm  heading deg  NEES in band (above)"
    );
    for (n, s) in table {
        println!(
            "{n:<20} {:>7.1} +- {:<5.1} {:>9.1} {:>10.1} {:>7.1} {:>12.2} {:>12.0} % ({:.0} %)",
            s.mean_mm,
            s.mean_ci95_mm,
            s.stdev_mm,
            s.median_mm,
            s.max_mm,
            s.heading_mean_deg,
            100.0 * s.nees_in_band,
            100.0 * s.nees_above_band
        );
    }
    println!(
        "calibrated vs original: mean error {:+.0} % (runs weighted equally)",
        -100.0 * reduction
    );
    for t in trajs {
        let cell = |c: &str| t3.cell(c, t).cloned().unwrap_or_else(|| stats(&[]));
        let (o, c) = (cell(CONDITIONS[0]), cell(CONDITIONS[2]));
        println!(
            "  {t}: {:.0} -> {:.0} mm, ratio {:.2}",
            o.mean_mm,
            c.mean_mm,
            c.mean_mm / o.mean_mm.max(1e-9)
        );
    }
    if let Some(l) = log {
        println!("log: {}", l.display());
    }
    Ok(())
}
