//! The subcommands that work on files people keep: session logs and profiles.

pub mod odometry;
pub mod profile;
pub mod session;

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
