//! The walkcal command line: parse, build, dispatch.

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::venue::surface::Surface;
use walkcal_sim::SimConfig;

mod commands;

#[derive(Parser)]
#[command(
    name = "walkcal",
    version,
    about = "Field-calibration assistant for quadruped walks"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The terminal UI's robot: `sim`, `sim:VARIANT` or `tcp://HOST:PORT` (a robot link).
    #[arg(long, default_value = "sim")]
    robot: String,
    /// The robot link's token (or WALKCAL_TOKEN).
    #[arg(long)]
    token: Option<String>,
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
    /// Sample the odometry table of one mode (speeds x repetitions) into a profile.
    Odometry {
        /// The robot: `sim` (the simulated robot), `sim:VARIANT` (healthy, ideal, weak-left-hind,
        /// worn-knees, long-left-fore, or a variant TOML file) or `tcp://HOST:PORT` (a robot link).
        #[arg(long, default_value = "sim")]
        robot: String,
        /// The robot link's token (or WALKCAL_TOKEN).
        #[arg(long)]
        token: Option<String>,
        /// The profile whose sets are used; the table is written into it (old one kept .bak).
        #[arg(long)]
        profile: String,
        /// Walk mode: forward, lateral or rotational.
        #[arg(long, default_value = "forward")]
        mode: String,
        /// Requested speeds in the table.
        #[arg(long, default_value_t = 20)]
        speeds: usize,
        /// Measurements per speed.
        #[arg(long, default_value_t = 10)]
        repeats: usize,
        /// Fewer repetitions where the spread is small, more where it is large.
        #[arg(long)]
        adaptive: bool,
        /// Seed of the simulated robot.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Sample with the profile's calibrated sets or with the default set.
        #[arg(long, value_enum, default_value = "calibrated")]
        walk: commands::odometry::Walk,
        /// Surface preset or file (default: the profile's surface).
        #[arg(long)]
        surface: Option<String>,
        /// Session log path.
        #[arg(long)]
        log: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Localise with an EKF on the test trajectories: original walk and odometry, calibrated
    /// odometry, calibrated walk and odometry.
    Localize {
        /// The robot: `sim`, or `tcp://HOST:PORT` (a simulated robot behind a robot link:
        /// the runs are scored against its ground truth).
        #[arg(long, default_value = "sim")]
        robot: String,
        /// The robot link's token (or WALKCAL_TOKEN).
        #[arg(long)]
        token: Option<String>,
        /// The profile with calibrated sets and odometry tables.
        #[arg(long, required_unless_present = "from_log")]
        profile: Option<String>,
        /// Recompute the runs of a `localize` session log from its logged odometry inputs and
        /// landmark observations, instead of running the robot.
        #[arg(long, conflicts_with_all = ["trajectory", "seeds", "seed", "surface", "field", "log"])]
        from_log: Option<String>,
        /// linear, lateral, circular or all.
        #[arg(long, default_value = "all")]
        trajectory: String,
        /// Seeds per trajectory and condition.
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// First seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Surface preset or file (default: the profile's surface).
        #[arg(long)]
        surface: Option<String>,
        /// Field TOML (default: 6 x 4 m, two beacons, two goals).
        #[arg(long)]
        field: Option<String>,
        /// Session log path.
        #[arg(long)]
        log: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Continue an interrupted calibration where its log ends, appending to the same log.
    Resume {
        /// The session log.
        log: String,
        /// Replace an existing profile (the old one is kept as .bak).
        #[arg(long)]
        force: bool,
        /// Print the result as JSON on stdout (the object `calibrate --json` prints).
        #[arg(long)]
        json: bool,
    },
    /// Review a session from its log.
    Replay {
        /// The session log.
        log: String,
        /// Print what the session did (stages, evaluations, best speed, robot time, profile,
        /// how it ended).
        #[arg(long)]
        summary: bool,
        /// Read past lines that do not parse, and count them.
        #[arg(long)]
        skip_bad: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Surface profiles.
    Profile {
        #[command(subcommand)]
        command: ProfileCommand,
    },
    /// The robot link: serve the simulated robot over TCP.
    Robot {
        #[command(subcommand)]
        command: RobotCommand,
    },
    /// Performance figures (measured, never asserted by tests).
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Subcommand)]
enum RobotCommand {
    /// Serve the simulated robot over the robot-link protocol (docs/robot-link.md).
    Serve {
        /// Surface preset or surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// Address to listen on (loopback unless given; port 0 picks a free one).
        #[arg(long, default_value = "127.0.0.1:7878")]
        listen: String,
        /// The token clients must present (or WALKCAL_TOKEN).
        #[arg(long)]
        token: Option<String>,
        /// Seed of the simulated robot.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Robot time per wall time (1 = real time).
        #[arg(long, default_value_t = 1.0)]
        speedup: f64,
    },
}

#[derive(clap::Args)]
struct CalibrateArgs {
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
    /// The short protocol: a 2-point sweep and fast cooling, confirmed like the full one (about
    /// 15-20 robot minutes on the simulated robot)
    #[arg(long)]
    quick: bool,
    /// Optimiser of stages 1 and 2: bayes, cmaes, random, or anneal (the paper's annealing).
    /// Default: the one `walkcal bench optimizers` found fastest (README, "Optimisers").
    #[arg(long)]
    optimizer: Option<String>,
    /// What stage 2 minimises: `meet` (each set tracks its requests and starts where the set
    /// below ends, so the sets meet without a jump) or `paper` (the paper's f_min, equal
    /// errors at both ends of each interval).
    #[arg(long, default_value = "meet")]
    response_energy: String,
    /// Print the result as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum ProfileCommand {
    /// Print a profile (after checking it).
    Show {
        /// The profile.
        path: String,
        /// Print JSON instead of TOML.
        #[arg(long)]
        json: bool,
    },
    /// Print the fields that differ between two profiles.
    Diff {
        /// The first profile.
        a: String,
        /// The second profile.
        b: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Real-time factor of the simulated robot on one core, at a surface's physics settings
    /// and at its converged reference.
    Sim {
        /// Surface preset or surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// Robot seconds to simulate at the surface's settings (the reference: at most 20).
        #[arg(long, default_value_t = 60.0)]
        seconds: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Physics accuracy on a surface: the open-loop speed of several parameter sets at the
    /// surface's physics settings against a converged reference.
    Accuracy {
        /// Surface preset or surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// Steps per second under test (default: the surface's settings).
        #[arg(long)]
        step_hz: Option<f64>,
        /// Substeps per step under test (default: the surface's settings).
        #[arg(long)]
        iterations: Option<usize>,
        /// Recompute the mass matrix at every substep under test, as rapier upstream does.
        #[arg(long)]
        exact_substeps: bool,
        /// Steps per second of the reference (default: the surface's reference).
        #[arg(long)]
        reference_hz: Option<f64>,
        /// Substeps per step of the reference (default: the surface's reference).
        #[arg(long)]
        reference_iterations: Option<usize>,
        /// Physically different robots each case is walked with (seeds 1..=N).
        #[arg(long, default_value_t = 4)]
        seeds: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Frame render time of the terminal UI at 160 x 50 with a session log's data on screen.
    Tui {
        /// The session log whose data is drawn.
        log: String,
        /// Frames per screen.
        #[arg(long, default_value_t = 200)]
        frames: u32,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// The optimisers side by side: stage 1 on the simulated robot from the same initial set,
    /// several seeds each, judged against the surface's best-known speed.
    Optimizers(commands::bench::OptimizersArgs),
    /// Record a surface's best-known forward speed with one long stage-1 run.
    BestKnown {
        /// Surface preset or surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// The optimiser of the long run.
        #[arg(long, default_value = "anneal")]
        optimizer: String,
        /// Seed of the run.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Robot-time budget, minutes.
        #[arg(long, default_value_t = 70.0)]
        budget_minutes: f64,
        /// The file to record it in (other surfaces' entries are kept).
        #[arg(long, default_value = "bench/best-known.toml")]
        file: String,
        /// Instead of a long run: benchmark reports (`bench optimizers --json`, comma-separated
        /// paths) whose best sets, and the set on file, are measured again; the best of them
        /// is recorded.
        #[arg(long)]
        candidates: Option<String>,
    },
    /// Judge a forward parameter set as the optimiser benchmark does: measurements by the
    /// calibration's own measurer on fresh simulated robots, falls counted.
    Judge {
        /// Walk parameter file (TOML with hf_mm ... bfo_mm); default: the engine's default set.
        #[arg(long)]
        params: Option<String>,
        /// Surface preset or surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// Judge robots (each a differently seeded simulated robot).
        #[arg(long, default_value_t = 3)]
        robots: usize,
        /// Measurements on each judge robot.
        #[arg(long, default_value_t = 10)]
        measurements: usize,
        /// Seed of the first judge robot (the others follow it).
        #[arg(long, default_value_t = 50_000)]
        seed: u64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Time and peak memory of reading a session log and folding it into the session state
    /// (what replay does before it draws anything).
    Replay {
        /// The session log.
        log: String,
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
        /// The simulated robot: `sim`, or a variant `sim:NAME` (healthy, ideal, weak-left-hind,
        /// worn-knees, long-left-fore) or `sim:FILE.toml`.
        #[arg(long, default_value = "sim")]
        robot: String,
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
        #[arg(long, conflicts_with = "profile")]
        params: Option<String>,
        /// Surface profile: walk with the set it gives for this mode and speed.
        #[arg(long)]
        profile: Option<String>,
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
            use std::io::IsTerminal;
            if !std::io::stdout().is_terminal() {
                return Err(
                    "the terminal UI needs a terminal: run walkcal in one, or see walkcal --help"
                        .into(),
                );
            }
            if !cli.robot.starts_with("tcp://") {
                match walkcal_sim::variant::Variant::from_robot_spec(&cli.robot) {
                    None => {
                        return Err(format!(
                            "--robot {} is neither sim, sim:VARIANT nor tcp://HOST:PORT",
                            cli.robot
                        ));
                    }
                    Some(Err(e)) => return Err(format!("--robot {}: {e}", cli.robot)),
                    Some(Ok(_)) => {}
                }
            }
            walkcal_tui::run(
                std::path::PathBuf::from("."),
                &cli.robot,
                walkcal::open::opening(cli.token),
            )
            .map_err(|e| format!("terminal UI: {e}"))
        }
        Some(Command::Calibrate(args)) => calibrate(args),
        Some(Command::Odometry {
            robot,
            token,
            profile,
            mode,
            speeds,
            repeats,
            adaptive,
            seed,
            walk,
            surface,
            log,
            json,
        }) => {
            let mode: WalkMode = mode
                .parse()
                .map_err(|e: walkcal_core::gait::GaitError| e.to_string())?;
            commands::odometry::odometry(commands::odometry::OdometryArgs {
                robot: &robot,
                token: token.as_deref(),
                profile: std::path::Path::new(&profile),
                mode,
                plan: walkcal_core::odometry::OdometryPlan {
                    speeds,
                    repeats,
                    adaptive,
                    ..Default::default()
                },
                seed,
                walk,
                surface: surface.as_deref(),
                log: log.as_deref(),
                json,
            })
        }
        Some(Command::Localize {
            robot,
            token,
            profile,
            from_log,
            trajectory,
            seeds,
            seed,
            surface,
            field,
            log,
            json,
        }) => match (from_log, profile) {
            (Some(l), _) => commands::odometry::localize_from_log(std::path::Path::new(&l), json),
            (None, Some(p)) => commands::odometry::localize(
                &robot,
                token.as_deref(),
                std::path::Path::new(&p),
                &trajectory,
                seeds,
                seed,
                surface.as_deref(),
                field.as_deref(),
                log.as_deref(),
                json,
            ),
            (None, None) => Err("localize needs --profile (or --from-log)".into()),
        },
        Some(Command::Resume { log, force, json }) => {
            commands::session::resume(std::path::Path::new(&log), force, json)
        }
        Some(Command::Replay {
            log,
            summary,
            skip_bad,
            json,
        }) => {
            if !summary {
                use std::io::IsTerminal;
                let read =
                    walkcal_core::session::log::read_log(std::path::Path::new(&log), skip_bad)
                        .map_err(|e| e.to_string())?;
                if !std::io::stdout().is_terminal() {
                    return Err(
                        "replay in the terminal UI needs a terminal: use --summary for text".into(),
                    );
                }
                return walkcal_tui::replay(read, &log).map_err(|e| format!("terminal UI: {e}"));
            }
            commands::session::replay_summary(std::path::Path::new(&log), skip_bad, json)
        }
        Some(Command::Profile {
            command: ProfileCommand::Show { path, json },
        }) => commands::profile::show(std::path::Path::new(&path), json),
        Some(Command::Profile {
            command: ProfileCommand::Diff { a, b, json },
        }) => commands::profile::diff(std::path::Path::new(&a), std::path::Path::new(&b), json),
        Some(Command::Robot {
            command:
                RobotCommand::Serve {
                    surface,
                    listen,
                    token,
                    seed,
                    speedup,
                },
        }) => commands::serve(&surface, &listen, token.as_deref(), seed, speedup),
        Some(Command::Bench {
            command: BenchCommand::Tui { log, frames, json },
        }) => commands::session::bench_tui(std::path::Path::new(&log), frames, json),
        Some(Command::Bench {
            command: BenchCommand::Optimizers(args),
        }) => commands::bench::optimizers(args),
        Some(Command::Bench {
            command:
                BenchCommand::Judge {
                    params,
                    surface,
                    robots,
                    measurements,
                    seed,
                    json,
                },
        }) => commands::bench::judge(
            params.as_deref(),
            &surface,
            robots,
            measurements,
            seed,
            json,
        ),
        Some(Command::Bench {
            command:
                BenchCommand::BestKnown {
                    surface,
                    optimizer,
                    seed,
                    budget_minutes,
                    file,
                    candidates,
                },
        }) => commands::bench::best_known(
            &surface,
            &optimizer,
            seed,
            budget_minutes,
            &file,
            candidates.as_deref(),
        ),
        Some(Command::Bench {
            command: BenchCommand::Replay { log, json },
        }) => commands::session::bench_replay(std::path::Path::new(&log), json),
        Some(Command::Bench {
            command:
                BenchCommand::Sim {
                    surface,
                    seconds,
                    json,
                },
        }) => {
            if !seconds.is_finite() || seconds <= 0.0 || seconds > 3600.0 {
                return Err(format!(
                    "--seconds {seconds} must be above 0 and at most 3600"
                ));
            }
            use walkcal_sim::body::PhysicsConfig;
            let surface = Surface::resolve(&surface).map_err(|e| e.to_string())?;
            let settings = walkcal_sim::simwalk::bench_sim(
                &surface,
                PhysicsConfig::for_surface(&surface),
                seconds,
            );
            let reference = walkcal_sim::simwalk::bench_sim(
                &surface,
                PhysicsConfig::reference_for(&surface),
                seconds.min(20.0),
            );
            let report = walkcal_sim::simwalk::SimBenchReport {
                surface: surface.name.clone(),
                speedup_cpu: settings.rtf_cpu / reference.rtf_cpu.max(1e-9),
                settings,
                reference,
            };
            if json {
                commands::print_json(&report)?;
            } else {
                println!(
                    "{}: setting        robot_s  cpu_s  rtf_cpu  rtf_wall  us/step  camera",
                    report.surface
                );
                for r in [&report.settings, &report.reference] {
                    println!(
                        "{:>5.0} Hz /{:>2}{}  {:>7.1} {:>6.2} {:>7.1}x {:>8.1}x {:>8.1} {:>6.1}%",
                        r.physics_hz,
                        r.substeps,
                        if r.mass_matrix_per_step { "  " } else { " e" },
                        r.robot_seconds,
                        r.cpu_seconds,
                        r.rtf_cpu,
                        r.rtf_wall,
                        r.us_per_step,
                        100.0 * r.camera_share
                    );
                }
                println!("(e: the mass matrix recomputed at every substep, as rapier upstream)");
            }
            Ok(())
        }
        Some(Command::Bench {
            command:
                BenchCommand::Accuracy {
                    surface,
                    step_hz,
                    iterations,
                    exact_substeps,
                    reference_hz,
                    reference_iterations,
                    seeds,
                    json,
                },
        }) => {
            use walkcal_sim::body::PhysicsConfig;
            let surface = Surface::resolve(&surface).map_err(|e| e.to_string())?;
            let mut physics = PhysicsConfig::for_surface(&surface);
            let mut reference = PhysicsConfig::reference_for(&surface);
            physics.mass_matrix_per_step &= !exact_substeps;
            override_physics(
                &mut physics,
                step_hz,
                iterations,
                ("--step-hz", "--iterations"),
            )?;
            override_physics(
                &mut reference,
                reference_hz,
                reference_iterations,
                ("--reference-hz", "--reference-iterations"),
            )?;
            if !(1..=32).contains(&seeds) {
                return Err(format!("--seeds {seeds} is outside 1..=32"));
            }
            let seeds: Vec<u64> = (1..=seeds).collect();
            let report = walkcal_sim::simwalk::bench_accuracy(surface, physics, reference, &seeds);
            if json {
                commands::print_json(&report)?;
            } else {
                println!(
                    "{}: {:.0} Hz / {} against {:.0} Hz / {}",
                    report.surface,
                    report.physics.step_hz,
                    report.physics.solver_iterations,
                    report.reference.step_hz,
                    report.reference.solver_iterations
                );
                for c in &report.cases {
                    println!(
                        "  {:<24} {:>8.4} vs {:>8.4}  {:>5.2} %{}",
                        c.name,
                        c.speed,
                        c.reference_speed,
                        100.0 * c.error,
                        if c.fell { "  (fell)" } else { "" }
                    );
                }
                println!("  max error {:.2} %", 100.0 * report.max_error);
            }
            Ok(())
        }
        Some(Command::Sim {
            command:
                SimCommand::Walk {
                    robot,
                    surface,
                    mode,
                    speed,
                    seconds,
                    seed,
                    params,
                    profile,
                    step_hz,
                    iterations,
                    json,
                },
        }) => {
            let surface = Surface::resolve(&surface).map_err(|e| e.to_string())?;
            let mode: WalkMode = mode
                .parse()
                .map_err(|e: walkcal_core::gait::GaitError| e.to_string())?;
            let params = match (params, profile) {
                (_, Some(p)) => {
                    let prof = walkcal_core::profile::Profile::load(std::path::Path::new(&p))
                        .map_err(|e| e.to_string())?;
                    *prof.set_for(mode, speed).ok_or_else(|| {
                        format!("profile {p} has no parameter sets for {mode} walking")
                    })?
                }
                (None, None) => WalkParams::default(),
                (Some(p), None) => {
                    let text = std::fs::read_to_string(&p)
                        .map_err(|e| format!("cannot read parameter file {p}: {e}"))?;
                    WalkParams::from_toml_str(&text)
                        .map_err(|e| format!("parameter file {p}, {e}"))?
                }
            };
            let max = mode.max_speed(&walkcal_core::gait::EngineConstants::default());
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
            let variant = walkcal_sim::variant::Variant::from_robot_spec(&robot)
                .ok_or_else(|| format!("--robot {robot} is not sim or sim:VARIANT"))?
                .map_err(|e| format!("--robot {robot}: {e}"))?;
            let mut cfg = SimConfig::for_mode(surface, mode, seed).with_variant(&variant);
            override_physics(
                &mut cfg.physics,
                step_hz,
                iterations,
                ("--step-hz", "--iterations"),
            )?;
            let report = walkcal_sim::simwalk::run_walk(cfg, params, mode, speed, seconds);
            if json {
                commands::print_json(&report)?;
            } else {
                println!("{report:#?}");
            }
            Ok(())
        }
    }
}

/// Applies a step rate and a substep count given on the command line (named by `names`),
/// each checked against its range.
fn override_physics(
    physics: &mut walkcal_sim::body::PhysicsConfig,
    step_hz: Option<f64>,
    substeps: Option<usize>,
    names: (&str, &str),
) -> Result<(), String> {
    if let Some(hz) = step_hz {
        if !(50.0..=5000.0).contains(&hz) {
            return Err(format!("{} {hz} is outside 50..=5000", names.0));
        }
        physics.step_hz = hz;
    }
    if let Some(it) = substeps {
        if !(1..=64).contains(&it) {
            return Err(format!("{} {it} is outside 1..=64", names.1));
        }
        physics.solver_iterations = it;
    }
    Ok(())
}

/// Live progress on stderr: one line rewritten in place on a terminal, a line per stage otherwise.
struct StderrProgress {
    tty: bool,
    last_stage: Option<walkcal_core::session::StageKind>,
    unit: &'static str,
}

impl StderrProgress {
    fn new(mode: WalkMode) -> Self {
        use std::io::IsTerminal;
        Self {
            tty: std::io::stderr().is_terminal(),
            last_stage: None,
            unit: mode.unit(),
        }
    }

    /// Ends the live line.
    fn finish(&self) {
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
        Some(name) => name.parse()?,
        None => walkcal_core::calibrate::optimizer::OptimizerKind::RECOMMENDED,
    };
    opts.response_energy = a.response_energy.parse()?;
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
    walkcal_core::profile::Profile::check_target(&profile_path, &surface.name, mode, a.force)
        .map_err(|e| e.to_string())?;
    commands::check_writable_dir(&profile_path, "--profile")?;
    let header = walkcal_core::session::log::LogHeader::new(
        &a.robot,
        surface.clone(),
        mode,
        a.seed,
        opts,
        &profile_path,
        a.force,
    );
    // The robot first: a run that cannot start leaves no log behind.
    let (mut robot, spacing) =
        commands::open_robot(&a.robot, a.token.as_deref(), &surface, mode, a.seed)?;
    let (log_path, log_file) =
        commands::session::create_log(a.log.as_deref(), &surface.name, mode)?;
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
    commands::session::print_result(
        &result,
        &surface.name,
        &profile_path.display().to_string(),
        &log_path,
        a.json,
    )
}
