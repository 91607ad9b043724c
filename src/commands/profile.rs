//! `walkcal profile show` and `walkcal profile diff`.

use std::path::Path;
use walkcal_core::profile::Profile;

/// Prints a profile (validated) as TOML or JSON.
pub fn show(path: &Path, json: bool) -> Result<(), String> {
    let p = Profile::load(path).map_err(|e| e.to_string())?;
    if json {
        return super::print_json(&p);
    }
    print!("{}", p.to_toml());
    Ok(())
}

/// Prints every field that differs between two profiles, one a line, as
/// `path: old -> new` (numbers with their difference).
pub fn diff(a: &Path, b: &Path, json: bool) -> Result<(), String> {
    let pa = Profile::load(a).map_err(|e| e.to_string())?;
    let pb = Profile::load(b).map_err(|e| e.to_string())?;
    let out = walkcal_core::profile::diff(&pa, &pb);
    if json {
        let rows: Vec<_> = out
            .iter()
            .map(|(k, x, y)| serde_json::json!({"field": k, "a": x, "b": y}))
            .collect();
        return super::print_json(&rows);
    }
    if out.is_empty() {
        println!("{} and {} are the same", a.display(), b.display());
    }
    for (k, x, y) in &out {
        match (x.as_f64(), y.as_f64()) {
            (Some(p), Some(q)) => println!("{k}: {p} -> {q} ({:+.4})", q - p),
            _ => println!("{k}: {} -> {}", show_value(x), show_value(y)),
        }
    }
    Ok(())
}

fn show_value(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::Null => "(none)".into(),
        other => other.to_string(),
    }
}
