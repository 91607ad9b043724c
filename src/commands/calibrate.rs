//! `walkcal calibrate`: one walk mode calibrated, its profile saved, its log written.

use walkcal_core::gait::WalkMode;
use walkcal_core::venue::surface::Surface;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// The robot: `sim` (the simulated robot), `sim:VARIANT` (healthy, ideal, weak-left-hind,
    /// worn-knees, long-left-fore, or a variant TOML file) or `tcp://HOST:PORT` (a robot link).
    /// Give it again for each robot of a team: they are calibrated at once, each on its own
    /// thread with its own log and its own profile (profiles/<robot id>-<surface>.toml).
    #[arg(long, default_value = "sim")]
    robot: Vec<String>,
    /// The robot link's token (or WALKCAL_TOKEN), for every robot behind a link.
    #[arg(long)]
    token: Option<String>,
    /// Surface preset or surface TOML file (simulated robot).
    #[arg(long, default_value = "hard")]
    surface: String,
    /// Walk mode: forward, lateral or rotational.
    #[arg(long, default_value = "forward")]
    mode: String,
    /// Number of parameter sets (speed intervals), 1 to 6.
    #[arg(long, default_value_t = 2)]
    sets: usize,
    /// Seed of the optimizers and of the simulated camera.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Robot-time budget in minutes.
    #[arg(long)]
    budget_minutes: Option<f64>,
    /// Where to save the profile (default profiles/<robot id>-<surface>.toml, one file for
    /// every mode of a robot on a surface: a mode calibrated again is replaced only with
    /// --force)
    #[arg(long)]
    profile: Option<String>,
    /// Replace an existing profile (the old one is kept as .bak).
    #[arg(long)]
    force: bool,
    /// Where to write the session log (default logs/<UTC time>-<surface>-<mode>.jsonl).
    #[arg(long)]
    log: Option<String>,
    // The short protocol; its help gives the robot time measured for each mode.
    #[arg(long, help = quick_help())]
    quick: bool,
    /// Optimizer of stages 1 and 2: bayes, cmaes, random, or anneal (the paper's annealing).
    /// Default: the one `walkcal bench optimizers` found fastest (README, "Optimizers").
    #[arg(long)]
    optimizer: Option<String>,
    /// What stage 2 minimizes: `meet` (each set tracks its requests and starts where the set
    /// below ends, so the sets meet without a jump) or `paper` (the paper's f_min, equal
    /// errors at both ends of each interval).
    #[arg(long, default_value = "meet")]
    response_energy: String,
    /// Pool: start from another robot's calibration log (same build, mode and surface)
    /// instead of a sweep: its box and its measurements, shifted by how this robot walks its
    /// set, as what the optimizer knows, and half the proposals. What is handed over is
    /// confirmed on this robot alone.
    #[arg(long)]
    pool_from: Option<String>,
    /// With several robots: calibrate the first alone, then the others at once, each pooled
    /// from the first robot's log (see --pool-from).
    #[arg(long, conflicts_with = "pool_from")]
    pool: bool,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// Live progress on stderr: one line rewritten in place on a terminal, a line per stage otherwise.
pub struct StderrProgress {
    tty: bool,
    last_stage: Option<walkcal_core::session::StageKind>,
    unit: &'static str,
}

impl StderrProgress {
    pub fn new(mode: WalkMode) -> Self {
        use std::io::IsTerminal;
        Self {
            tty: std::io::stderr().is_terminal(),
            last_stage: None,
            unit: mode.unit(),
        }
    }

    /// Ends the live line.
    pub fn finish(&self) {
        if self.tty {
            eprintln!();
        }
    }
}

impl walkcal_core::calibrate::Progress for StderrProgress {
    fn update(
        &mut self,
        stage: walkcal_core::session::StageKind,
        iteration: u32,
        scale: f64,
        best: f64,
        used_s: f64,
        left_s: Option<f64>,
    ) {
        let left = left_s.map_or(String::new(), |l| format!(", {:.1} min left", l / 60.0));
        let line = format!(
            "{stage:?} it {iteration} scale {scale:.4} best {best:.3} {} | robot {:.1} min used{left}",
            self.unit,
            used_s / 60.0
        );
        if self.tty {
            eprint!("\r\x1b[2K{line}");
        } else if self.last_stage != Some(stage) {
            eprintln!("{line}");
        }
        self.last_stage = Some(stage);
    }
}

pub fn calibrate(a: CalibrateArgs) -> Result<(), String> {
    use walkcal_core::calibrate::CalibrationOptions;
    let surface = Surface::resolve(&a.surface).map_err(|e| e.to_string())?;
    let mode: WalkMode = a
        .mode
        .parse()
        .map_err(|e: walkcal_core::gait::GaitError| e.to_string())?;
    let mut opts = if a.quick {
        CalibrationOptions::quick(mode, a.sets, a.seed)
    } else {
        CalibrationOptions::paper(mode, a.sets, a.seed)
    };
    opts.optimizer = match &a.optimizer {
        Some(name) => name.parse().map_err(|e: walkcal_core::BadOption| e.0)?,
        None => walkcal_core::calibrate::optimizer::OptimizerKind::RECOMMENDED,
    };
    opts.response_energy = a
        .response_energy
        .parse()
        .map_err(|e: walkcal_core::BadOption| e.0)?;
    if let Some(m) = a.budget_minutes {
        if !m.is_finite() || m <= 0.0 {
            return Err(format!("--budget-minutes {m} must be above 0"));
        }
        opts.budget_s = Some(m * 60.0);
    }
    if let Some(from) = &a.pool_from {
        let log = walkcal_core::session::log::read_log(std::path::Path::new(from), false)
            .map_err(|e| e.to_string())?;
        opts.pooled = Some(
            walkcal_core::calibrate::pool::Pooled::from_log(from, &log, mode, &surface.name)
                .map_err(|e| e.to_string())?,
        );
    }
    opts.validate().map_err(|e| e.to_string())?;
    let check = |path: &std::path::Path| -> Result<(), String> {
        walkcal_core::profile::Profile::check_target(path, &surface.name, mode, a.force)
            .map_err(|e| e.to_string())?;
        super::check_writable_dir(path, "--profile")
    };
    // A profile named on the command line is checked before the robot moves; the default
    // one is named by the robot's id, so it is checked once the robot has answered. The
    // robot before the log: a run that cannot start leaves no log behind.
    if a.robot.len() > 1 {
        return calibrate_team(&a, &surface, mode, opts, &check);
    }
    if a.pool {
        return Err(
            "--pool pools a team's robots from its first one: give two robots or more (--robot A --robot B), or --pool-from LOG for one".into(),
        );
    }
    let spec = &a.robot[0];
    if let Some(p) = &a.profile {
        check(std::path::Path::new(p))?;
    }
    let (mut robot, spacing) = super::open_robot(spec, a.token.as_deref(), &surface, mode, a.seed)?;
    let profile_path = match &a.profile {
        Some(p) => std::path::PathBuf::from(p),
        None => {
            let p = walkcal_core::profile::default_path(&robot.info().id, &surface.name);
            check(&p)?;
            p
        }
    };
    let header = walkcal_core::session::log::LogHeader::new(
        spec,
        surface.clone(),
        mode,
        a.seed,
        opts,
        &profile_path,
        a.force,
    );
    let (log_path, log_file) = super::session::create_log(a.log.as_deref(), &surface.name, mode)?;
    let mut sink =
        walkcal_core::session::JsonlSink::new(std::io::BufWriter::new(log_file), &header)
            .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
    let mut progress = StderrProgress::new(mode);
    let outcome = walkcal_core::session::runner::run_session(
        &header,
        robot.as_mut(),
        spacing,
        &mut sink,
        &mut progress,
    );
    progress.finish();
    let result = outcome.map_err(|e| e.to_string())?;
    if let Some(e) = &sink.error {
        return Err(format!(
            "log {} could not be written: {e}",
            log_path.display()
        ));
    }
    super::session::print_result(
        &result,
        &surface.name,
        &profile_path.display().to_string(),
        &log_path,
        a.json,
    )
}

/// Progress of one robot of a team on stderr: a line per stage, named by the robot.
struct TeamProgress {
    id: String,
    last_stage: Option<walkcal_core::session::StageKind>,
    unit: &'static str,
}

impl walkcal_core::calibrate::Progress for TeamProgress {
    fn update(
        &mut self,
        stage: walkcal_core::session::StageKind,
        _iteration: u32,
        _scale: f64,
        best: f64,
        used_s: f64,
        _left_s: Option<f64>,
    ) {
        if self.last_stage != Some(stage) {
            eprintln!(
                "[{}] {stage:?}: best {best:.3} {} | robot {:.1} min used",
                self.id,
                self.unit,
                used_s / 60.0
            );
        }
        self.last_stage = Some(stage);
    }
}

type TeamSink = walkcal_core::session::JsonlSink<std::io::BufWriter<std::fs::File>>;

/// `walkcal calibrate --robot A --robot B ...`: every robot calibrated at once, each with its
/// own log (`logs/<UTC time>-<robot id>-<surface>-<mode>.jsonl`) and its own profile
/// (`profiles/<robot id>-<surface>.toml`); one robot's failure stops that robot only. Every
/// robot is opened and its profile checked before any of them walks.
fn calibrate_team(
    a: &CalibrateArgs,
    surface: &Surface,
    mode: WalkMode,
    opts: walkcal_core::calibrate::CalibrationOptions,
    check: &dyn Fn(&std::path::Path) -> Result<(), String>,
) -> Result<(), String> {
    use walkcal_core::session::team::{Member, run_team};
    let n = a.robot.len();
    super::refuse_one_file_for_a_team(n, a.profile.is_some(), a.log.is_some())?;
    let mut opened: Vec<(
        String,
        String,
        std::path::PathBuf,
        walkcal_core::robot::Opened,
    )> = Vec::new();
    for spec in &a.robot {
        let (robot, spacing) = super::open_robot(spec, a.token.as_deref(), surface, mode, a.seed)?;
        let id = robot.info().id;
        if let Some((other, _, _, _)) = opened.iter().find(|(_, i, _, _)| *i == id) {
            return Err(super::same_id(other.as_str(), spec, &id));
        }
        let profile = walkcal_core::profile::default_path(&id, &surface.name);
        check(&profile)?;
        opened.push((spec.clone(), id, profile, (robot, spacing)));
    }
    let stamp = walkcal_core::session::log::log_stamp();
    let mut logs: Vec<(String, String, std::path::PathBuf, std::path::PathBuf)> = Vec::new();
    // One robot's member of the team session (its header, log and progress) and what the
    // report names it by.
    type Named = (
        Member<TeamSink, TeamProgress>,
        (String, String, std::path::PathBuf, std::path::PathBuf),
    );
    let member = |(spec, id, profile, (robot, spacing)): (
        String,
        String,
        std::path::PathBuf,
        walkcal_core::robot::Opened,
    ),
                  opts: &walkcal_core::calibrate::CalibrationOptions|
     -> Result<Named, String> {
        let header = walkcal_core::session::log::LogHeader::new(
            &spec,
            surface.clone(),
            mode,
            a.seed,
            opts.clone(),
            &profile,
            a.force,
        );
        let name = walkcal_core::session::log::robot_log_name(&stamp, &id, &surface.name, mode);
        let (log_path, file) = super::session::create_log(Some(&name), &surface.name, mode)?;
        let sink = walkcal_core::session::JsonlSink::new(std::io::BufWriter::new(file), &header)
            .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
        let named = (spec, id.clone(), profile, log_path);
        Ok((
            Member {
                header,
                robot,
                spacing,
                sink,
                progress: TeamProgress {
                    id,
                    last_stage: None,
                    unit: mode.unit(),
                },
                control: None,
            },
            named,
        ))
    };
    // The members, their names kept for the report in the same order.
    fn members_of(
        named: Vec<Named>,
        logs: &mut Vec<(String, String, std::path::PathBuf, std::path::PathBuf)>,
    ) -> Vec<Member<TeamSink, TeamProgress>> {
        named
            .into_iter()
            .map(|(m, n)| {
                logs.push(n);
                m
            })
            .collect()
    }
    let t0 = std::time::Instant::now();
    let outcomes = if a.pool {
        // The first robot alone, then the others at once, each from its log.
        let mut rest = opened;
        let first = rest.remove(0);
        let first = members_of(vec![member(first, &opts)?], &mut logs);
        let mut outcomes = run_team(first);
        let first_log = logs[0].3.clone();
        let mut pooled_opts = opts.clone();
        match &outcomes[0].result {
            Ok(_) => {
                let from = first_log.display().to_string();
                let log = walkcal_core::session::log::read_log(&first_log, false)
                    .map_err(|e| e.to_string())?;
                pooled_opts.pooled = Some(
                    walkcal_core::calibrate::pool::Pooled::from_log(
                        &from,
                        &log,
                        mode,
                        &surface.name,
                    )
                    .map_err(|e| e.to_string())?,
                );
                eprintln!("the other robots start from {from}");
            }
            Err(why) => eprintln!(
                "walkcal: warning: the first robot did not finish ({why}): the others calibrate without a pool"
            ),
        }
        let members = rest
            .into_iter()
            .map(|o| member(o, &pooled_opts))
            .collect::<Result<Vec<_>, String>>()?;
        outcomes.extend(run_team(members_of(members, &mut logs)));
        outcomes
    } else {
        let members = opened
            .into_iter()
            .map(|o| member(o, &opts))
            .collect::<Result<Vec<_>, String>>()?;
        run_team(members_of(members, &mut logs))
    };
    let wall_s = t0.elapsed().as_secs_f64();
    let mut failed: Vec<String> = Vec::new();
    let mut robots_json = Vec::new();
    for (o, (spec, id, profile, log_path)) in outcomes.iter().zip(&logs) {
        let log_error = o
            .sink
            .as_ref()
            .and_then(|s| s.error.as_ref())
            .map(|e| format!("log {} could not be written: {e}", log_path.display()));
        let failure = match &o.result {
            Err(why) => Some(why.clone()),
            Ok(_) => log_error,
        };
        match (&o.result, failure) {
            (Ok(result), None) => {
                if a.json {
                    let mut v = serde_json::to_value(result).map_err(|e| e.to_string())?;
                    v["robot"] = serde_json::json!(spec);
                    v["robot_id"] = serde_json::json!(id);
                    v["profile"] = serde_json::json!(profile.display().to_string());
                    v["log"] = serde_json::json!(log_path.display().to_string());
                    v["session_wall_seconds"] = serde_json::json!(o.wall_s);
                    robots_json.push(v);
                } else {
                    println!("robot {id} ({spec}):");
                    super::session::print_result(
                        result,
                        &surface.name,
                        &profile.display().to_string(),
                        log_path,
                        false,
                    )?;
                }
            }
            (_, why) => {
                let why = why.unwrap_or_default();
                failed.push(format!("robot {id}: {why}"));
                if a.json {
                    robots_json.push(serde_json::json!({
                        "robot": spec,
                        "robot_id": id,
                        "error": why,
                        "log": log_path.display().to_string(),
                        "session_wall_seconds": o.wall_s,
                    }));
                } else {
                    println!(
                        "robot {id} ({spec}): did not finish: {why}; log {}",
                        log_path.display()
                    );
                }
            }
        }
    }
    if a.json {
        super::print_json(&serde_json::json!({
            "robots": robots_json,
            "summary": {
                "robots": n,
                "finished": n - failed.len(),
                "failed": failed.len(),
                "wall_seconds": wall_s,
            },
        }))?;
    } else {
        println!(
            "team: {} of {n} robots finished, {wall_s:.0} s wall",
            n - failed.len()
        );
    }
    super::team_ended(n, &failed)
}

/// `--quick`'s help: the short protocol and the robot time it and the full protocol take per
/// mode on the simulated robot ([`walkcal_core::calibrate::typical_robot_minutes`]).
fn quick_help() -> String {
    let modes = |quick| {
        WalkMode::ALL
            .map(|m| {
                let minutes = walkcal_core::calibrate::typical_minutes_text(m, quick);
                format!("{} {minutes}", m.name())
            })
            .join(", ")
    };
    format!(
        "The short protocol: a 2-point sweep and fast cooling, confirmed like the full one. Robot minutes on the simulated robot, 2 sets, hard to carpet: {} (the full protocol: {})",
        modes(true),
        modes(false)
    )
}
