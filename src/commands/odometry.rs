//! `walkcal odometry` (stage 3: sample the odometry table into a profile) and
//! `walkcal localize` (stage 4: the EKF on the three trajectories under three conditions).

use super::print_json;
use std::path::Path;
use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::job::OdometryJob;
use walkcal_core::localize::{
    Condition, ErrorStats, Field, LandmarkCamera, RecomputedRun, RunErrors, Trajectory, recompute,
    run_trajectory_on, stats,
};
use walkcal_core::odometry::{OdometryModel, OdometryPlan, OdometryTable};
use walkcal_core::profile::Profile;
use walkcal_core::robot::Setup;
use walkcal_core::session::log::{LogHeader, create_log};
use walkcal_core::session::{Event, EventSink, JsonlSink, VecSink};
use walkcal_core::venue::surface::Surface;

/// Which walk the odometry table is sampled with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Walk {
    /// The profile's calibrated sets.
    Calibrated,
    /// The default parameter set (for comparison).
    Default,
}

fn surface_of(profile: &Profile, path: &Path, given: Option<&str>) -> Result<Surface, String> {
    match given {
        Some(s) => Surface::resolve(s).map_err(|e| e.to_string()),
        None => Surface::resolve(&profile.surface).map_err(|_| {
            format!(
                "profile {}: surface `{}` is not a preset: give the surface file with --surface",
                path.display(),
                profile.surface
            )
        }),
    }
}

/// Options of `walkcal odometry`.
pub struct OdometryArgs<'a> {
    /// `--robot`: sim, sim:VARIANT or tcp://HOST:PORT.
    pub robot: &'a str,
    /// The robot link's token.
    pub token: Option<&'a str>,
    /// The profile to read the sets from and write the table into.
    pub profile: &'a Path,
    /// Walk mode.
    pub mode: WalkMode,
    /// The plan.
    pub plan: OdometryPlan,
    /// Seed of the simulated robot.
    pub seed: u64,
    /// Which walk.
    pub walk: Walk,
    /// Surface override.
    pub surface: Option<&'a str>,
    /// Log path.
    pub log: Option<&'a str>,
    /// JSON out.
    pub json: bool,
}

/// `walkcal odometry`.
pub fn odometry(a: OdometryArgs) -> Result<(), String> {
    let surface = match a.surface {
        Some(s) => Some(Surface::resolve(s).map_err(|e| e.to_string())?),
        None => None,
    };
    let job = OdometryJob {
        robot: a.robot.into(),
        profile: a.profile.to_path_buf(),
        mode: a.mode,
        plan: a.plan,
        default_walk: a.walk == Walk::Default,
        seed: a.seed,
        surface,
    }
    .prepare()
    .map_err(|e| e.to_string())?;
    let surface = job.surface().clone();
    // The robot first: a run that cannot start leaves no log behind.
    let (mut robot, spacing) = super::open_robot(a.robot, a.token, &surface, a.mode, a.seed)?;
    let (log_path, file) =
        create_log(Path::new("."), a.log, &surface.name, a.mode).map_err(|e| e.to_string())?;
    let mut sink = JsonlSink::new(std::io::BufWriter::new(file), job.header())
        .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
    let profile_surface = job.profile_surface().to_string();
    let table = job
        .run(robot.as_mut(), spacing, &mut sink)
        .map_err(|e| e.to_string())?;
    if a.json {
        return print_json(&serde_json::json!({
            "mode": a.mode,
            "walk": format!("{:?}", a.walk).to_lowercase(),
            "adaptive": a.plan.adaptive,
            "robot_seconds": table.robot_seconds,
            "model_error": table.model_error,
            "measurements": table.rows.iter().map(|r| r.n).sum::<usize>(),
            "table": table.rows,
            "profile": a.profile.display().to_string(),
            "log": log_path.display().to_string(),
        }));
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
        a.profile.display()
    );
    for r in &table.rows {
        println!(
            "  {:>7.3} -> {:>7.3} +- {:.3} (n {})",
            r.requested, r.mean, r.stdev, r.n
        );
    }
    Ok(())
}

/// The odometry table a condition needs, or a sentence naming what is missing.
fn table<'p>(
    profile: &'p Profile,
    path: &Path,
    mode: WalkMode,
    default_walk: bool,
) -> Result<&'p OdometryTable, String> {
    let m = profile.modes.get(mode.name()).ok_or_else(|| {
        format!(
            "profile {} has no {mode} walk: calibrate {mode} walking first",
            path.display()
        )
    })?;
    let t = if default_walk {
        m.odometry_default_walk.as_ref()
    } else {
        m.odometry.as_ref()
    };
    t.ok_or_else(|| {
        format!(
            "profile {} has no odometry table of the {} walk for {mode} walking: run walkcal odometry --profile {} --mode {mode}{}",
            path.display(),
            if default_walk { "default" } else { "calibrated" },
            path.display(),
            if default_walk { " --walk default" } else { "" }
        )
    })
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
    let trajs: Vec<Trajectory> = match trajectory {
        "all" => Trajectory::ALL.to_vec(),
        t => vec![
            *Trajectory::ALL
                .iter()
                .find(|x| x.name() == t)
                .ok_or_else(|| {
                    format!("--trajectory {t} is not linear, lateral, circular or all")
                })?,
        ],
    };
    if !(1..=100).contains(&seeds) {
        return Err(format!("--seeds {seeds} is outside 1..=100"));
    }
    let profile = Profile::load(profile_path).map_err(|e| e.to_string())?;
    let field = match field {
        Some(f) => Field::load(Path::new(f)).map_err(|e| e.to_string())?,
        None => Field::default(),
    };
    let surface = surface_of(&profile, profile_path, surface)?;
    // Everything each condition needs, checked before any robot time is spent.
    let modes: Vec<WalkMode> = WalkMode::ALL
        .into_iter()
        .filter(|m| trajs.iter().any(|t| t.modes().contains(m)))
        .collect();
    for m in &modes {
        table(&profile, profile_path, *m, true)?;
        table(&profile, profile_path, *m, false)?;
    }
    let model = |m: WalkMode, default_walk: bool| -> OdometryModel {
        table(&profile, profile_path, m, default_walk)
            .map(|t| OdometryModel::Table(t.rows.clone()))
            .unwrap_or_else(|_| OdometryModel::nominal())
    };
    let pc = profile.clone();
    let tables = |default_walk: bool| -> Vec<(WalkMode, OdometryModel)> {
        WalkMode::ALL
            .iter()
            .map(|m| (*m, model(*m, default_walk)))
            .collect()
    };
    let (default_tables, calibrated_tables) = (tables(true), tables(false));
    let conditions: [Condition; 3] = [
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
    ];
    let jobs: Vec<(usize, Trajectory, u64)> = (0..conditions.len())
        .flat_map(|c| {
            trajs
                .iter()
                .flat_map(move |t| (0..seeds).map(move |s| (c, *t, first_seed + s)))
        })
        .collect();
    // Each run on a robot of its own, set up at the trajectory's start with the run's seed.
    let opener = walkcal::open::opener(robot, token, &surface, walkcal::open::stderr_news())
        .map_err(|e| e.to_string())?;
    let open_for = |t: Trajectory, s: u64| {
        let mut setup = Setup::new(WalkMode::Forward, s);
        setup.start = Some(t.start());
        opener
            .open(&setup)
            .map(|(r, _)| r)
            .map_err(|e| format!("--robot {robot}: {e}"))
    };
    // The robot first: a run that cannot start leaves no log behind. One robot behind a link
    // is opened now for the first run.
    let mut first = match (opener.concurrent(), jobs.first()) {
        (false, Some(&(_, t, s))) => Some(open_for(t, s)?),
        _ => None,
    };
    let header = LogHeader::for_command(
        "localize",
        robot,
        surface.clone(),
        WalkMode::Forward,
        first_seed,
        serde_json::json!({"trajectory": trajectory, "seeds": seeds, "field": field}),
        profile_path,
    );
    let (log_path, file) = create_log(Path::new("."), log, &surface.name, WalkMode::Forward)
        .map_err(|e| e.to_string())?;
    let mut sink = JsonlSink::new(std::io::BufWriter::new(file), &header)
        .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
    let camera = LandmarkCamera::default();
    // Two workers: the runs are independent (this machine has two cores).
    type Done = (
        usize,
        Trajectory,
        u64,
        Result<RunErrors, String>,
        Vec<(f64, Event)>,
    );
    let next = std::sync::atomic::AtomicUsize::new(0);
    let run = |r: &mut dyn walkcal_core::robot::Robot, c: usize, t: Trajectory, s: u64| -> Done {
        let mut events = VecSink::default();
        let res = run_trajectory_on(r, &field, &camera, t, &conditions[c], s, &mut events)
            .map_err(|e| e.to_string());
        (c, t, s, res, events.0)
    };
    let results: Vec<Done> = if !opener.concurrent() {
        // One robot: the runs one after another.
        let mut out: Vec<Done> = Vec::new();
        for &(c, t, s) in &jobs {
            let mut r = match first.take() {
                Some(r) => r,
                None => open_for(t, s)?,
            };
            out.push(run(r.as_mut(), c, t, s));
        }
        out
    } else {
        std::thread::scope(|scope| {
            let workers: Vec<_> = (0..2)
                .map(|_| {
                    scope.spawn(|| {
                        let mut out: Vec<Done> = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                            let Some(&(c, t, s)) = jobs.get(i) else { break };
                            match open_for(t, s) {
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
    let mut results = results;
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
    if let Some(e) = &sink.error {
        return Err(format!(
            "log {} could not be written: {e}",
            log_path.display()
        ));
    }
    report(&runs, Some(&log_path), json)
}

/// The three conditions, in table order.
const CONDITIONS: [&str; 3] = ["original", "calibrated_odometry", "calibrated"];

/// `walkcal localize --from-log LOG`: every localisation run of the log recomputed from its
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
            "log {} holds no complete localisation run (it is not a `walkcal localize` log, or it was cut short)",
            log.display()
        ));
    }
    report(&runs, None, json)
}

/// The Table-3 figures of `runs`, per condition and per condition and trajectory.
fn report(runs: &[RecomputedRun], log: Option<&Path>, json: bool) -> Result<(), String> {
    let mut trajs: Vec<&str> = Vec::new();
    let mut seeds: Vec<u64> = Vec::new();
    for r in runs {
        if !trajs.contains(&r.trajectory.as_str()) {
            trajs.push(&r.trajectory);
        }
        if !seeds.contains(&r.seed) {
            seeds.push(r.seed);
        }
    }
    trajs.sort_by_key(|t| Trajectory::ALL.iter().position(|x| x.name() == *t));
    let of = |c: &str, t: Option<&str>| -> Vec<RunErrors> {
        runs.iter()
            .filter(|r| r.condition == c && t.is_none_or(|t| r.trajectory == t))
            .map(|r| r.errors.clone())
            .collect()
    };
    let table: Vec<(&str, ErrorStats)> = CONDITIONS
        .iter()
        .map(|c| (*c, stats(&of(c, None))))
        .collect();
    let by_traj: serde_json::Map<String, serde_json::Value> = CONDITIONS
        .iter()
        .flat_map(|c| trajs.iter().map(move |t| (*c, *t)))
        .map(|(c, t)| {
            (
                format!("{c}/{t}"),
                serde_json::to_value(stats(&of(c, Some(t)))).unwrap_or_default(),
            )
        })
        .collect();
    let reduction = 1.0 - table[2].1.mean_mm / table[0].1.mean_mm.max(1e-9);
    if json {
        let conds: serde_json::Map<String, serde_json::Value> = table
            .iter()
            .map(|(n, s)| (n.to_string(), serde_json::to_value(s).unwrap_or_default()))
            .collect();
        let mut out = serde_json::json!({
            "trajectories": trajs,
            "seeds": seeds.len(),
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
        "condition             mean mm  stdev mm  median mm  max mm  heading deg  NEES in band (above)"
    );
    for (n, s) in &table {
        println!(
            "{n:<20} {:>8.1} {:>9.1} {:>10.1} {:>7.1} {:>12.2} {:>12.0} % ({:.0} %)",
            s.mean_mm,
            s.stdev_mm,
            s.median_mm,
            s.max_mm,
            s.heading_mean_deg,
            100.0 * s.nees_in_band,
            100.0 * s.nees_above_band
        );
    }
    println!(
        "calibrated vs original: mean error {:+.0} %",
        -100.0 * reduction
    );
    if let Some(l) = log {
        println!("log: {}", l.display());
    }
    Ok(())
}

fn pick(tables: &[(WalkMode, OdometryModel)], m: WalkMode) -> OdometryModel {
    tables
        .iter()
        .find(|(k, _)| *k == m)
        .map(|(_, t)| t.clone())
        .unwrap_or_else(OdometryModel::nominal)
}
