//! `walkcal bench ...`: the performance figures (optimizers, best-known speeds, judging a set, the
//! simulator's speed and accuracy, replay and screen timings), measured, never asserted.

use std::path::Path;
use walkcal_core::calibrate::optimizer::OptimizerKind;
use walkcal_core::venue::surface::Surface;
use walkcal_sim::optbench::{self, BenchConfig, read_best_known};

fn budget_s(minutes: f64) -> Result<f64, String> {
    if !minutes.is_finite() || minutes <= 0.0 || minutes > 600.0 {
        return Err(format!(
            "--budget-minutes {minutes} must be above 0 and at most 600"
        ));
    }
    Ok(minutes * 60.0)
}

/// `walkcal bench optimizers`.
#[derive(clap::Args)]
pub struct OptimizersArgs {
    /// Surface preset or surface TOML file.
    #[arg(long, default_value = "hard")]
    pub surface: String,
    /// Seeds per optimizer (1..=K).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// Robot-time budget of each run, minutes.
    #[arg(long, default_value_t = 20.0)]
    pub budget_minutes: f64,
    /// Optimizers to run, comma-separated (default: all).
    #[arg(long, default_value = "all")]
    pub optimizers: String,
    /// Runs at a time.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Where every run starts: `sweep` (stage 0's best set and every sweep measurement, as in
    /// a calibration) or `default` (the engine's default set, and no sweep measurement for any
    /// optimizer).
    #[arg(long, default_value = "sweep")]
    pub start: String,
    /// The best-known speeds (written by `walkcal bench best-known`).
    #[arg(long, default_value = "bench/best-known.toml")]
    pub best_known: String,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the optimizers side by side and prints the table or the JSON report.
pub fn optimizers(a: OptimizersArgs) -> Result<(), String> {
    let OptimizersArgs {
        surface,
        seeds,
        budget_minutes,
        optimizers,
        jobs,
        start,
        best_known,
        json,
    } = a;
    let surface = Surface::resolve(&surface).map_err(|e| e.to_string())?;
    if !(1..=100).contains(&seeds) {
        return Err(format!("--seeds {seeds} must be 1 to 100"));
    }
    if !(1..=16).contains(&jobs) {
        return Err(format!("--jobs {jobs} must be 1 to 16"));
    }
    let budget_s = budget_s(budget_minutes)?;
    let start: optbench::StartFrom = start.parse()?;
    let mut kinds: Vec<OptimizerKind> = Vec::new();
    let names = if optimizers == "all" {
        OptimizerKind::ALL
            .iter()
            .map(|k| k.name())
            .collect::<Vec<_>>()
            .join(",")
    } else {
        optimizers
    };
    for name in names.split(',').map(str::trim) {
        let k: OptimizerKind = name.parse().map_err(|_| {
            format!("--optimizers: {name} is not one of anneal, random, cmaes, bayes")
        })?;
        if !kinds.contains(&k) {
            kinds.push(k);
        }
    }
    let path = Path::new(&best_known);
    let file = read_best_known(path).map_err(|e| e.to_string())?;
    let Some(known) = file.get(&surface.name).cloned() else {
        return Err(format!(
            "{} has no best-known speed for surface {}: record one with `walkcal bench best-known --surface {}`",
            path.display(),
            surface.name,
            surface.name
        ));
    };
    let cfg = BenchConfig {
        start,
        surface,
        seeds: (1..=seeds).collect(),
        budget_s,
        optimizers: kinds,
        jobs,
        best_known: known,
    };
    let report = optbench::run(&cfg, &|kind, r| {
        if let Some(e) = &r.error {
            eprintln!("{} seed {}: failed: {e}", kind.name(), r.seed);
            return;
        }
        eprintln!(
            "{} seed {}: handed over the {} set, confirmed {:.4} +- {:.4}, judged {:.4} m/s ({} judge falls, {} judge stumbles); own best judged {:.4}, 98 % {}; {} measurements, {:.0} robot s with the sweep, {} falls, {} stumbles",
            kind.name(),
            r.seed,
            r.handed_over,
            r.confirmed_speed,
            r.confirmed_ci95,
            r.final_speed,
            r.final_judge_falls,
            r.final_judge_stumbles,
            r.best_speed,
            r.robot_seconds_to_98
                .map_or("not reached".to_string(), |t| format!("at {t:.0} robot s")),
            r.evaluations,
            r.robot_seconds,
            r.falls,
            r.stumbles
        )
    })
    .map_err(|e| e.to_string())?;
    if json {
        super::print_json(&report)
    } else {
        print!("{}", optbench::table(&report));
        Ok(())
    }
}

/// Reads the benchmark reports (`--json` output) of `--candidates`.
fn read_reports(list: &str) -> Result<Vec<optbench::BenchReport>, String> {
    let mut out = Vec::new();
    for path in list.split(',').map(str::trim).filter(|p| !p.is_empty()) {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("--candidates: cannot read {path}: {e}"))?;
        let r = serde_json::from_str(&text).map_err(|e| {
            format!(
                "--candidates: {path} line {} is not a benchmark report: {e}",
                e.line()
            )
        })?;
        out.push(r);
    }
    if out.is_empty() {
        return Err("--candidates names no report".into());
    }
    Ok(out)
}

/// Records a surface's best-known speed with one long run, or by measuring again the best sets
/// of earlier benchmark reports (`candidates`, comma-separated paths); a lower speed than the
/// one on file leaves the file as it is.
pub fn best_known(
    surface: &str,
    optimizer: &str,
    seed: u64,
    budget_minutes: f64,
    file: &str,
    candidates: Option<&str>,
) -> Result<(), String> {
    let surface = Surface::resolve(surface).map_err(|e| e.to_string())?;
    let kind: OptimizerKind = optimizer
        .parse()
        .map_err(|e: walkcal_core::BadOption| e.0)?;
    let budget_s = budget_s(budget_minutes)?;
    let path = Path::new(file);
    // Read (and check) the files before the long run, not after.
    let mut known = read_best_known(path).map_err(|e| e.to_string())?;
    let reports = candidates
        .map(|list| read_reports(list).map(|r| (list, r)))
        .transpose()?;
    super::check_writable_dir(path, "--file")?;
    let entry = match reports {
        Some((list, reports)) => {
            let how = format!(
                "walkcal bench best-known --surface {} --candidates {list}",
                surface.name
            );
            let (entry, means) =
                optbench::rejudge_best_known(&surface, &reports, known.get(&surface.name), how)
                    .map_err(|e| e.to_string())?;
            for (p, a, b) in &means {
                eprintln!(
                    "candidate {a:.4} m/s{}: {}",
                    b.as_ref().map_or(String::new(), |b| format!(
                        ", then {:.4} m/s over {} measurements on {} judge robots ({} falls)",
                        b.speed_mps,
                        b.measurements,
                        b.per_robot.len(),
                        b.falls
                    )),
                    serde_json::json!(p)
                );
            }
            eprintln!(
                "{}: the best finalist: {:.4} m/s over {} measurements",
                surface.name, entry.speed_mps, entry.measurements
            );
            (entry, true)
        }
        None => {
            let (entry, run) = optbench::record_best_known(&surface, kind, seed, budget_s)
                .map_err(|e| e.to_string())?;
            eprintln!(
                "{}: {:.4} m/s ({} measurements, {:.0} robot s, stopped: {})",
                surface.name, entry.speed_mps, run.evaluations, run.robot_seconds, run.stopped
            );
            (entry, false)
        }
    };
    let (entry, rejudged_all) = entry;
    // A re-judging measured the recorded set again with the others: its entry replaces the
    // old one. A long run replaces an entry only if it is faster, or if the entry was not
    // judged as every entry now is.
    let full = optbench::BEST_KNOWN_MEASUREMENTS * optbench::BEST_KNOWN_ROBOTS;
    if let Some(old) = known.get(&surface.name)
        && !rejudged_all
        && old.measurements >= full
        && old.speed_mps >= entry.speed_mps
    {
        println!(
            "{}: kept the recorded {:.4} m/s ({}); this run found {:.4} m/s",
            surface.name, old.speed_mps, old.how, entry.speed_mps
        );
        return Ok(());
    }
    println!(
        "{}: recorded {:.4} m/s in {}",
        surface.name,
        entry.speed_mps,
        path.display()
    );
    known.insert(surface.name.clone(), entry);
    let text = toml::to_string_pretty(&known).map_err(|e| format!("{}: {e}", path.display()))?;
    let tmp = path.with_extension("toml.tmp");
    std::fs::write(&tmp, text)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// `walkcal bench judge`: a set measured on `robots` fresh simulated robots, `measurements`
/// times each.
pub fn judge(
    params: Option<&str>,
    surface: &str,
    (robots, measurements, seed): (usize, usize, u64),
    (battery_frac, motor_temperature_c): (f64, f64),
    json: bool,
) -> Result<(), String> {
    let surface = Surface::resolve(surface).map_err(|e| e.to_string())?;
    super::sim::check_robot_state(battery_frac, motor_temperature_c)?;
    if !(1..=20).contains(&robots) {
        return Err(format!("--robots {robots} is outside 1..=20"));
    }
    if !(1..=100).contains(&measurements) {
        return Err(format!("--measurements {measurements} is outside 1..=100"));
    }
    let set = match params {
        None => walkcal_core::gait::WalkParams::default(),
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| format!("cannot read parameter file {p}: {e}"))?;
            walkcal_core::gait::WalkParams::from_toml_str(&text)
                .map_err(|e| format!("parameter file {p}, {e}"))?
        }
    };
    let (j, truth) = optbench::judge_against_truth(
        &surface,
        &set,
        (robots, measurements, seed),
        (battery_frac, motor_temperature_c),
    )
    .map_err(|e| e.to_string())?;
    if json {
        return super::print_json(&serde_json::json!({
            "surface": surface.name,
            "params": set,
            "battery_frac": battery_frac,
            "motor_temperature_c": motor_temperature_c,
            "speed_mps": j.speed_mps,
            "per_robot_mps": j.per_robot,
            "measurements": j.measurements,
            "falls": j.falls,
            "stumbles": j.stumbles,
            "against_truth": truth,
        }));
    }
    println!(
        "{}: {:.4} m/s over {} measurements on {} robots ({} falls, {} stumbles); per robot {}",
        surface.name,
        j.speed_mps,
        j.measurements,
        robots,
        j.falls,
        j.stumbles,
        j.per_robot
            .iter()
            .map(|v| format!("{v:.4}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "the {} measurements that walked read {:.4} m/s; the truth over their intervals is {:.4} m/s ({:+.2} %)",
        truth.walked,
        truth.measured_mps,
        truth.truth_mps,
        100.0 * (truth.measured_mps / truth.truth_mps.max(1e-9) - 1.0)
    );
    Ok(())
}

#[derive(clap::Subcommand)]
pub enum BenchCommand {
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
    /// The optimizers side by side: stage 1 on the simulated robot from the same initial set,
    /// several seeds each, judged against the surface's best-known speed.
    Optimizers(OptimizersArgs),
    /// Record a surface's best-known forward speed with one long stage-1 run.
    BestKnown {
        /// Surface preset or surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// The optimizer of the long run.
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
    /// Judge a forward parameter set as the optimizer benchmark does: measurements by the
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
        /// Battery charge of the judge robots at the start, 0..1.
        #[arg(long, default_value_t = 1.0)]
        battery_frac: f64,
        /// The judge robots' motor temperature at the start, C (30: just switched on; 48:
        /// warm from half an hour of walking).
        #[arg(long, default_value_t = 30.0)]
        motor_temperature_c: f64,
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

/// `walkcal bench ...`.
pub fn run(command: BenchCommand) -> Result<(), String> {
    match command {
        BenchCommand::Tui { log, frames, json } => {
            super::session::bench_tui(std::path::Path::new(&log), frames, json)
        }
        BenchCommand::Optimizers(args) => super::bench::optimizers(args),
        BenchCommand::Judge {
            params,
            surface,
            robots,
            measurements,
            seed,
            battery_frac,
            motor_temperature_c,
            json,
        } => super::bench::judge(
            params.as_deref(),
            &surface,
            (robots, measurements, seed),
            (battery_frac, motor_temperature_c),
            json,
        ),
        BenchCommand::BestKnown {
            surface,
            optimizer,
            seed,
            budget_minutes,
            file,
            candidates,
        } => super::bench::best_known(
            &surface,
            &optimizer,
            seed,
            budget_minutes,
            &file,
            candidates.as_deref(),
        ),
        BenchCommand::Replay { log, json } => {
            super::session::bench_replay(std::path::Path::new(&log), json)
        }
        BenchCommand::Sim {
            surface,
            seconds,
            json,
        } => {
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
                super::print_json(&report)?;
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
        BenchCommand::Accuracy {
            surface,
            step_hz,
            iterations,
            exact_substeps,
            reference_hz,
            reference_iterations,
            seeds,
            json,
        } => {
            use walkcal_sim::body::PhysicsConfig;
            let surface = Surface::resolve(&surface).map_err(|e| e.to_string())?;
            let mut physics = PhysicsConfig::for_surface(&surface);
            let mut reference = PhysicsConfig::reference_for(&surface);
            physics.mass_matrix_per_step &= !exact_substeps;
            super::sim::override_physics(
                &mut physics,
                step_hz,
                iterations,
                ("--step-hz", "--iterations"),
            )?;
            super::sim::override_physics(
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
                super::print_json(&report)?;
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
    }
}
