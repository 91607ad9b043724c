//! The walkcal command line: parse, build, dispatch.

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use walkcal::gait::{WalkMode, WalkParams};
use walkcal::robot::sim::SimConfig;
use walkcal::robot::sim::surface::Surface;

#[derive(Parser)]
#[command(
    name = "walkcal",
    version,
    about = "Field-calibration assistant for quadruped walks"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// The simulated robot.
    Sim {
        #[command(subcommand)]
        command: SimCommand,
    },
    /// Calibrate one walk mode: sweep, maximise speed, optimise the response with several sets,
    /// measure the response, save the surface profile.
    Calibrate(CalibrateArgs),
    /// Performance figures (measured, never asserted by tests).
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(clap::Args)]
struct CalibrateArgs {
    /// The robot: `sim` (the simulated robot).
    #[arg(long, default_value = "sim")]
    robot: String,
    /// Surface preset or surface TOML file (simulated robot).
    #[arg(long, default_value = "hard")]
    surface: String,
    /// Walk mode: forward, lateral or rotational.
    #[arg(long, default_value = "forward")]
    mode: String,
    /// Number of parameter sets (speed intervals), 1 to 6.
    #[arg(long, default_value_t = 2)]
    sets: usize,
    /// Seed of the optimisers and of the simulated camera.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Robot-time budget in minutes.
    #[arg(long)]
    budget_minutes: Option<f64>,
    /// Where to save the profile (default profiles/<surface>-<mode>.toml).
    #[arg(long)]
    profile: Option<String>,
    /// Replace an existing profile (the old one is kept as .bak).
    #[arg(long)]
    force: bool,
    /// Where to write the session log (default logs/<UTC time>-<surface>-<mode>.jsonl).
    #[arg(long)]
    log: Option<String>,
    /// The short protocol (tests and demos).
    #[arg(long)]
    quick: bool,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Real-time factor of the simulated robot on one core, at the converged physics settings
    /// and at the 1000 Hz reference.
    Sim {
        /// Robot seconds to simulate per setting.
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum SimCommand {
    /// Walk the simulated robot along its layout and compare the camera's mark speed with truth.
    #[command(allow_negative_numbers = true)]
    Walk {
        /// Surface preset (hard, carpet, slippery) or a surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// Walk mode: forward, lateral or rotational.
        #[arg(long, default_value = "forward")]
        mode: String,
        /// Requested speed, m/s (rad/s for rotational).
        #[arg(long, default_value_t = 0.15)]
        speed: f64,
        /// Robot seconds to walk.
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        /// Seed of the camera noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Walk parameter file (TOML with hf_mm ... bfo_mm).
        #[arg(long)]
        params: Option<String>,
        /// Physics steps per second (accuracy checks).
        #[arg(long)]
        step_hz: Option<f64>,
        /// Solver iterations (substeps) per physics step (accuracy checks).
        #[arg(long)]
        iterations: Option<usize>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                e.exit();
            }
            // One sentence: clap's first line, without its usage block.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad arguments");
            eprintln!(
                "walkcal: {} (see walkcal --help)",
                first.trim_start_matches("error: ")
            );
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("walkcal: {msg}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        None => {
            use clap::CommandFactory;
            Cli::command().print_help().map_err(|e| e.to_string())?;
            Ok(())
        }
        Some(Command::Calibrate(args)) => calibrate(args),
        Some(Command::Bench {
            command: BenchCommand::Sim { seconds, json },
        }) => {
            if !seconds.is_finite() || seconds <= 0.0 || seconds > 3600.0 {
                return Err(format!(
                    "--seconds {seconds} must be above 0 and at most 3600"
                ));
            }
            use walkcal::robot::sim::body::PhysicsConfig;
            let runs = [
                walkcal::simwalk::bench_sim(PhysicsConfig::default(), seconds),
                walkcal::simwalk::bench_sim(PhysicsConfig::reference(), seconds.min(20.0)),
            ];
            if json {
                print_json(&runs)?;
            } else {
                println!("setting        robot_s  wall_s  realtime  us/step  camera");
                for r in &runs {
                    println!(
                        "{:>5.0} Hz /{:>2}  {:>7.1} {:>7.2} {:>8.1}x {:>8.1} {:>6.1}%",
                        r.step_hz,
                        r.solver_iterations,
                        r.robot_seconds,
                        r.wall_seconds,
                        r.realtime_factor,
                        r.us_per_step,
                        100.0 * r.camera_share
                    );
                }
            }
            Ok(())
        }
        Some(Command::Sim {
            command:
                SimCommand::Walk {
                    surface,
                    mode,
                    speed,
                    seconds,
                    seed,
                    params,
                    step_hz,
                    iterations,
                    json,
                },
        }) => {
            let surface = Surface::resolve(&surface).map_err(|e| e.to_string())?;
            let mode: WalkMode = mode
                .parse()
                .map_err(|e: walkcal::gait::GaitError| e.to_string())?;
            let params = match params {
                None => WalkParams::default(),
                Some(p) => {
                    let text = std::fs::read_to_string(&p)
                        .map_err(|e| format!("cannot read parameter file {p}: {e}"))?;
                    WalkParams::from_toml_str(&text)
                        .map_err(|e| format!("parameter file {p}, {e}"))?
                }
            };
            let max = mode.max_speed(&walkcal::gait::EngineConstants::default());
            if !speed.is_finite() || speed.abs() > max {
                return Err(format!(
                    "--speed {speed} is outside -{max}..={max} {} for {mode} walking",
                    mode.unit()
                ));
            }
            if !seconds.is_finite() || seconds <= 0.0 || seconds > 86_400.0 {
                return Err(format!(
                    "--seconds {seconds} must be above 0 and at most 86400"
                ));
            }
            let mut cfg = SimConfig::for_mode(surface, mode, seed);
            if let Some(hz) = step_hz {
                if !(50.0..=5000.0).contains(&hz) {
                    return Err(format!("--step-hz {hz} is outside 50..=5000"));
                }
                cfg.physics.step_hz = hz;
            }
            if let Some(it) = iterations {
                if !(1..=64).contains(&it) {
                    return Err(format!("--iterations {it} is outside 1..=64"));
                }
                cfg.physics.solver_iterations = it;
            }
            let report = walkcal::simwalk::run_walk(cfg, params, mode, speed, seconds);
            if json {
                print_json(&report)?;
            } else {
                println!("{report:#?}");
            }
            Ok(())
        }
    }
}

/// Live progress on stderr: one line rewritten in place on a terminal, a line per stage otherwise.
struct StderrProgress {
    tty: bool,
    last_stage: Option<walkcal::session::StageKind>,
    unit: &'static str,
}

impl walkcal::calibrate::Progress for StderrProgress {
    fn update(
        &mut self,
        stage: walkcal::session::StageKind,
        iteration: u32,
        temperature: f64,
        best: f64,
        used_s: f64,
        left_s: Option<f64>,
    ) {
        let left = left_s.map_or(String::new(), |l| format!(", {:.1} min left", l / 60.0));
        let line = format!(
            "{stage:?} it {iteration} T={temperature:.4} best {best:.3} {} | robot {:.1} min used{left}",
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

fn calibrate(a: CalibrateArgs) -> Result<(), String> {
    use std::io::IsTerminal;
    use walkcal::calibrate::{CalibrationOptions, profile_of, run};
    use walkcal::robot::Robot;
    use walkcal::robot::sim::SimRobot;
    if a.robot != "sim" {
        return Err(format!(
            "--robot {} is not supported by this build: use --robot sim",
            a.robot
        ));
    }
    let surface = Surface::resolve(&a.surface).map_err(|e| e.to_string())?;
    let mode: WalkMode = a
        .mode
        .parse()
        .map_err(|e: walkcal::gait::GaitError| e.to_string())?;
    let mut opts = if a.quick {
        CalibrationOptions::quick(mode, a.sets, a.seed)
    } else {
        CalibrationOptions::paper(mode, a.sets, a.seed)
    };
    if let Some(m) = a.budget_minutes {
        if !m.is_finite() || m <= 0.0 {
            return Err(format!("--budget-minutes {m} must be above 0"));
        }
        opts.budget_s = Some(m * 60.0);
    }
    opts.validate().map_err(|e| e.to_string())?;
    let profile_path = std::path::PathBuf::from(
        a.profile
            .clone()
            .unwrap_or_else(|| format!("profiles/{}-{}.toml", surface.name, mode.name())),
    );
    if profile_path.exists() && !a.force {
        return Err(format!(
            "profile {} already exists (use --force to replace it; the old one is kept as a backup)",
            profile_path.display()
        ));
    }
    check_writable_dir(&profile_path, "--profile")?;
    let stamp = chrono::Utc::now().format("%Y%m%dT%H%M%SZ");
    let log_path = std::path::PathBuf::from(
        a.log
            .clone()
            .unwrap_or_else(|| format!("logs/{stamp}-{}-{}.jsonl", surface.name, mode.name())),
    );
    if log_path.exists() {
        return Err(format!(
            "log {} already exists: give another --log path",
            log_path.display()
        ));
    }
    check_writable_dir(&log_path, "--log")?;
    let log_file = std::fs::File::create(&log_path)
        .map_err(|e| format!("cannot create log {}: {e}", log_path.display()))?;
    let header = serde_json::json!({
        "type": "header",
        "format_version": walkcal::session::EVENT_FORMAT_VERSION,
        "walkcal_version": env!("CARGO_PKG_VERSION"),
        "robot": a.robot,
        "surface": surface,
        "mode": mode,
        "seed": a.seed,
        "options": opts,
        "created": chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
    });
    let mut sink = walkcal::session::JsonlSink::new(std::io::BufWriter::new(log_file), &header)
        .map_err(|e| format!("cannot write log {}: {e}", log_path.display()))?;
    let cfg = SimConfig::for_mode(surface.clone(), mode, a.seed);
    let spacing = cfg.layout.mark_spacing();
    let mut robot = SimRobot::new(cfg);
    let robot_id = robot.info().id;
    let mut progress = StderrProgress {
        tty: std::io::stderr().is_terminal(),
        last_stage: None,
        unit: mode.unit(),
    };
    let result =
        run(&mut robot, spacing, &opts, &mut sink, &mut progress).map_err(|e| e.to_string())?;
    if progress.tty {
        eprintln!();
    }
    let profile = profile_of(&result, &surface.name, &robot_id);
    profile
        .save(&profile_path, a.force)
        .map_err(|e| e.to_string())?;
    use walkcal::session::EventSink;
    sink.emit(
        robot.time_s(),
        &walkcal::session::Event::ProfileSaved {
            path: profile_path.display().to_string(),
        },
    );
    if let Some(e) = &sink.error {
        return Err(format!(
            "log {} could not be written: {e}",
            log_path.display()
        ));
    }
    if a.json {
        let mut v = serde_json::to_value(&result).map_err(|e| e.to_string())?;
        v["profile"] = serde_json::json!(profile_path.display().to_string());
        v["log"] = serde_json::json!(log_path.display().to_string());
        print_json(&v)?;
    } else {
        println!(
            "{} on {}: {:.3} -> {:.3} {} ({:+.0} %), {} measurements, {:.1} robot min, {:.0} s wall; response rms {:.3}, max jump {:.3}; profile {}",
            mode,
            surface.name,
            result.initial_speed,
            result.best_speed,
            mode.unit(),
            100.0 * result.improvement,
            result.evaluations,
            result.robot_seconds / 60.0,
            result.wall_seconds,
            result.response.rms_error,
            result.response.max_jump,
            profile_path.display()
        );
    }
    Ok(())
}

/// Prints a value as pretty JSON on stdout.
fn print_json<T: serde::Serialize>(value: &T) -> Result<(), String> {
    println!(
        "{}",
        serde_json::to_string_pretty(value).map_err(|e| e.to_string())?
    );
    Ok(())
}

/// The folder of `path` exists (or can be made) and accepts files.
fn check_writable_dir(path: &std::path::Path, option: &str) -> Result<(), String> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(std::path::Path::new("."));
    if !dir.exists() {
        std::fs::create_dir_all(dir).map_err(|e| {
            format!(
                "{option} {}: cannot create folder {}: {e}",
                path.display(),
                dir.display()
            )
        })?;
    }
    let probe = dir.join(format!(".walkcal-probe-{}", std::process::id()));
    std::fs::write(&probe, b"").map_err(|e| {
        format!(
            "{option} {}: folder {} is not writable: {e}",
            path.display(),
            dir.display()
        )
    })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}
