//! `walkcal bench optimizers` and `walkcal bench best-known`.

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
    /// Seeds per optimiser (1..=K).
    #[arg(long, default_value_t = 5)]
    pub seeds: u64,
    /// Robot-time budget of each run, minutes.
    #[arg(long, default_value_t = 20.0)]
    pub budget_minutes: f64,
    /// Optimisers to run, comma-separated (default: all).
    #[arg(long, default_value = "all")]
    pub optimizers: String,
    /// Runs at a time.
    #[arg(long, default_value_t = 2)]
    pub jobs: usize,
    /// Where every run starts: `sweep` (stage 0's best set and every sweep measurement, as in
    /// a calibration) or `default` (the engine's default set, and no sweep measurement for any
    /// optimiser).
    #[arg(long, default_value = "sweep")]
    pub start: String,
    /// The best-known speeds (written by `walkcal bench best-known`).
    #[arg(long, default_value = "bench/best-known.toml")]
    pub best_known: String,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

/// Runs the optimisers side by side and prints the table or the JSON report.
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
    let kind: OptimizerKind = optimizer.parse()?;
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
    robots: usize,
    measurements: usize,
    seed: u64,
    json: bool,
) -> Result<(), String> {
    let surface = Surface::resolve(surface).map_err(|e| e.to_string())?;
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
    let j = optbench::judge_set(&surface, &set, robots, measurements, seed)
        .map_err(|e| e.to_string())?;
    if json {
        return super::print_json(&serde_json::json!({
            "surface": surface.name,
            "params": set,
            "speed_mps": j.speed_mps,
            "per_robot_mps": j.per_robot,
            "measurements": j.measurements,
            "falls": j.falls,
            "stumbles": j.stumbles,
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
    Ok(())
}
