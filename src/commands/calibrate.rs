//! `walkcal calibrate`: one walk mode calibrated, its profile saved, its log written.

use walkcal_core::gait::WalkMode;
use walkcal_core::venue::surface::Surface;

#[derive(clap::Args)]
pub struct CalibrateArgs {
    /// The robot: `sim` (the simulated robot), `sim:VARIANT` (healthy, ideal, weak-left-hind,
    /// worn-knees, long-left-fore, or a variant TOML file) or `tcp://HOST:PORT` (a robot link).
    #[arg(long, default_value = "sim")]
    robot: String,
    /// The robot link's token (or WALKCAL_TOKEN).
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
    /// The short protocol: a 2-point sweep and fast cooling, confirmed like the full one (about
    /// 15-20 robot minutes on the simulated robot)
    #[arg(long)]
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
    opts.validate().map_err(|e| e.to_string())?;
    let check = |path: &std::path::Path| -> Result<(), String> {
        walkcal_core::profile::Profile::check_target(path, &surface.name, mode, a.force)
            .map_err(|e| e.to_string())?;
        super::check_writable_dir(path, "--profile")
    };
    // A profile named on the command line is checked before the robot moves; the default
    // one is named by the robot's id, so it is checked once the robot has answered. The
    // robot before the log: a run that cannot start leaves no log behind.
    if let Some(p) = &a.profile {
        check(std::path::Path::new(p))?;
    }
    let (mut robot, spacing) =
        super::open_robot(&a.robot, a.token.as_deref(), &surface, mode, a.seed)?;
    let profile_path = match &a.profile {
        Some(p) => std::path::PathBuf::from(p),
        None => {
            let p = walkcal_core::profile::default_path(&robot.info().id, &surface.name);
            check(&p)?;
            p
        }
    };
    let header = walkcal_core::session::log::LogHeader::new(
        &a.robot,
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
