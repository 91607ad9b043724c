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
}

#[derive(Subcommand)]
enum SimCommand {
    /// Walk the simulated robot along its layout and compare the camera's mark speed with truth.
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
    let cli = Cli::parse();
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
