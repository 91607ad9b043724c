//! The subcommands that work on files people keep: session logs and profiles.

pub mod bench;
pub mod calibrate;
pub mod odometry;
pub mod profile;
pub mod session;
pub mod sim;

use std::path::Path;

/// The folder of `path` exists (or can be made) and accepts files.
pub fn check_writable_dir(path: &Path, option: &str) -> Result<(), String> {
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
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

/// Prints a value as pretty JSON on stdout.
pub fn print_json<T: serde::Serialize>(value: &T) -> Result<(), String> {
    println!(
        "{}",
        serde_json::to_string_pretty(value).map_err(|e| e.to_string())?
    );
    Ok(())
}

/// The robot `--robot` names, at the layout of `mode` on a run seeded with `seed` (see
/// [`open`]); link news go to stderr.
pub fn open_robot(
    spec: &str,
    token: Option<&str>,
    surface: &walkcal_core::venue::surface::Surface,
    mode: walkcal_core::gait::WalkMode,
    seed: u64,
) -> Result<walkcal_core::robot::Opened, String> {
    walkcal::open::open(
        spec,
        token,
        surface,
        &walkcal_core::robot::Setup::new(mode, seed),
    )
    .map_err(|e| e.to_string())
}

/// `walkcal robot serve`: the simulated robot over the robot link, until killed.
pub fn serve(
    surface: &str,
    listen: &str,
    token: Option<&str>,
    seed: u64,
    speedup: f64,
) -> Result<(), String> {
    let surface =
        walkcal_core::venue::surface::Surface::resolve(surface).map_err(|e| e.to_string())?;
    if !(speedup.is_finite() && speedup > 0.0) {
        return Err(format!("--speedup {speedup} must be above 0"));
    }
    let token = token_or_env(token, "robot serve needs a token")?;
    if token.is_empty() {
        return Err("--token must not be empty".into());
    }
    let listener = std::net::TcpListener::bind(listen)
        .map_err(|e| format!("--listen {listen}: cannot listen: {e}"))?;
    let addr = listener
        .local_addr()
        .map_err(|e| format!("--listen {listen}: {e}"))?;
    eprintln!(
        "walkcal robot serve: simulated robot on {}, seed {seed}, x{speedup} real time, listening on {addr}",
        surface.name
    );
    let mut cfg = walkcal_link::server::ServeConfig::new(seed, &token);
    cfg.speedup = speedup;
    let log = walkcal_link::server::ServerLog::new(std::io::stderr());
    let opener = std::sync::Arc::new(walkcal_sim::SimOpener::healthy(surface));
    walkcal_link::server::serve(listener, cfg, opener, log).map_err(|e| format!("robot serve: {e}"))
}

/// `walkcal robot check tcp://HOST:PORT`: every check's line and a summary; exits 1 when a
/// check fails.
pub fn robot_check(robot: &str, token: Option<&str>, json: bool) -> Result<(), String> {
    let Some(addr) = robot.strip_prefix("tcp://") else {
        return Err(format!("robot check: {robot} is not tcp://HOST:PORT"));
    };
    let token = token_or_env(token, "robot check needs the robot's token")?;
    let results = walkcal_link::check::check(addr, &token).map_err(|e| e.to_string())?;
    let failed = results.iter().filter(|r| !r.passed).count();
    if json {
        print_json(&serde_json::json!({
            "robot": robot,
            "checks": results,
            "passed": results.len() - failed,
            "failed": failed,
        }))?;
    } else {
        for r in &results {
            println!(
                "{} {}: {}",
                if r.passed { "PASS" } else { "FAIL" },
                r.name,
                r.detail
            );
        }
        println!(
            "{} of {} checks passed{}",
            results.len() - failed,
            results.len(),
            if failed == 0 {
                ""
            } else {
                ": the robot side does not follow docs/robot-link.md"
            }
        );
    }
    if failed > 0 {
        std::process::exit(1);
    }
    Ok(())
}

/// The link's token: `--token`, or the environment's WALKCAL_TOKEN; `missing` starts the
/// sentence when neither is there.
fn token_or_env(token: Option<&str>, missing: &str) -> Result<String, String> {
    match token {
        Some(t) => Ok(t.to_string()),
        None => std::env::var("WALKCAL_TOKEN")
            .map_err(|_| format!("{missing}: give --token or set WALKCAL_TOKEN")),
    }
}

/// A team's `--profile` or `--log`: each names one file, and with several robots each robot
/// has its own.
pub fn refuse_one_file_for_a_team(n: usize, profile: bool, log: bool) -> Result<(), String> {
    if n > 1 && profile {
        return Err(format!(
            "--profile names one file: with {n} robots each robot's profile is profiles/<robot id>-<surface>.toml; leave --profile out"
        ));
    }
    if n > 1 && log {
        return Err(format!(
            "--log names one file: with {n} robots each robot writes its own log under logs/; leave --log out"
        ));
    }
    Ok(())
}

/// Two robots of a team that answer with the same id (their profiles would be one file).
pub fn same_id(first: &str, second: &str, id: &str) -> String {
    format!(
        "--robot {first} and --robot {second} both answer as robot {id}: each robot of a team needs its own id (its profile is named by it)"
    )
}

/// How a team's run ends: fine, or one sentence naming each robot that did not finish.
pub fn team_ended(n: usize, failed: &[String]) -> Result<(), String> {
    if failed.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} of {n} robots did not finish ({})",
            failed.len(),
            failed.join("; ")
        ))
    }
}
