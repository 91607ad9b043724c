//! `walkcal sim walk`: the simulated robot on its own, its mark speed against its truth.

use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::venue::surface::Surface;
use walkcal_sim::SimConfig;

#[derive(clap::Subcommand)]
pub enum SimCommand {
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
        /// Walk open loop instead (no line, no camera, no turn commanded for forward and
        /// lateral walks) and report the true speed and turn after a 2 s start: what an
        /// odometry model should predict for the command.
        #[arg(long)]
        open_loop: bool,
        /// Battery charge at the start, 0..1 (1: freshly charged): judge a set on a robot
        /// whose battery has run down, as a calibrating robot's has.
        #[arg(long, default_value_t = 1.0)]
        battery_frac: f64,
        /// The motors' temperature at the start, C (30: just switched on; 48: warm from half
        /// an hour of walking).
        #[arg(long, default_value_t = 30.0)]
        motor_temperature_c: f64,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

/// `walkcal sim ...`.
pub fn run(command: SimCommand) -> Result<(), String> {
    match command {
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
            open_loop,
            battery_frac,
            motor_temperature_c,
            json,
        } => {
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
            check_robot_state(battery_frac, motor_temperature_c)?;
            let variant = walkcal_sim::variant::Variant::from_robot_spec(&robot)
                .ok_or_else(|| format!("--robot {robot} is not sim or sim:VARIANT"))?
                .map_err(|e| format!("--robot {robot}: {e}"))?;
            let mut cfg = SimConfig::for_mode(surface, mode, seed).with_variant(&variant);
            cfg.battery_frac = battery_frac;
            cfg.motor_temperature_c = motor_temperature_c;
            override_physics(
                &mut cfg.physics,
                step_hz,
                iterations,
                ("--step-hz", "--iterations"),
            )?;
            if open_loop {
                let report = walkcal_sim::simwalk::run_open_loop(cfg, params, mode, speed, seconds);
                if json {
                    super::print_json(&report)?;
                } else {
                    println!("{report:#?}");
                }
                return Ok(());
            }
            let report = walkcal_sim::simwalk::run_walk(cfg, params, mode, speed, seconds);
            if json {
                super::print_json(&report)?;
            } else {
                println!("{report:#?}");
            }
            Ok(())
        }
    }
}

/// Applies a step rate and a substep count given on the command line (named by `names`),
/// each checked against its range.
pub fn override_physics(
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

/// Refuses a robot state outside what the simulated robot models: a battery charge outside
/// 0..=1 or a motor temperature outside 0..=90 C (`--battery-frac`, `--motor-temperature-c`).
pub(crate) fn check_robot_state(battery_frac: f64, motor_temperature_c: f64) -> Result<(), String> {
    if !(0.0..=1.0).contains(&battery_frac) {
        return Err(format!("--battery-frac {battery_frac} is outside 0..=1"));
    }
    if !(0.0..=90.0).contains(&motor_temperature_c) {
        return Err(format!(
            "--motor-temperature-c {motor_temperature_c} is outside 0..=90 C"
        ));
    }
    Ok(())
}
