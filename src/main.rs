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
    /// Performance figures (measured, never asserted by tests).
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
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
                println!(
                    "{}",
                    serde_json::to_string_pretty(&runs).map_err(|e| e.to_string())?
                );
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
                println!(
                    "{}",
                    serde_json::to_string_pretty(&report).map_err(|e| e.to_string())?
                );
            } else {
                println!("{report:#?}");
            }
            Ok(())
        }
    }
}
