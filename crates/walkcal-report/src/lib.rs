//! walkcal's session report: `walkcal report LOG...` writes one self-contained HTML file (inline
//! CSS and SVG, no script, nothing fetched) and, if asked, the same data as CSV files, from any
//! session logs: calibrations, odometry sampling, localization.
//!
//! - [`read`]: a log read as far as it goes, with what could not be read;
//! - [`charts`]: the figures, drawn with plotters' SVG backend (a well-kept crate that draws
//!   axes, ticks, legends and error bars; only its SVG backend is built, no fonts);
//! - [`html`]: the document;
//! - [`csv_out`]: the CSV files.

pub mod charts;
pub mod csv_out;
pub mod html;
pub mod read;

use std::path::{Path, PathBuf};

pub use read::LogReport;

/// Why a report could not be written.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A file the report would write is already there.
    #[error("{path} exists: give another path, or --force to replace it")]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// A file or folder could not be written.
    #[error("cannot write {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
}

/// What [`write`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The HTML file.
    pub html: PathBuf,
    /// The CSV files.
    pub csv: Vec<PathBuf>,
}

/// Reads every log (each as far as it goes).
pub fn read_logs(paths: &[PathBuf]) -> Vec<LogReport> {
    paths.iter().map(|p| LogReport::read(p)).collect()
}

/// The HTML document of `logs`, stamped with the time now (UTC, RFC 3339).
pub fn html(logs: &[LogReport]) -> String {
    let now = chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true);
    html::document(logs, &now)
}

/// A log's file stem, for the names of its CSV files (made unique with its index when two logs
/// share one).
fn stems(logs: &[LogReport]) -> Vec<String> {
    let raw: Vec<String> = logs
        .iter()
        .map(|l| {
            Path::new(&l.path)
                .file_stem()
                .map_or("log".to_string(), |s| s.to_string_lossy().into_owned())
        })
        .collect();
    raw.iter()
        .enumerate()
        .map(|(i, s)| {
            if raw.iter().filter(|o| *o == s).count() > 1 {
                format!("{s}-{i}")
            } else {
                s.clone()
            }
        })
        .collect()
}

/// Every CSV file of `logs`.
pub fn csv_files(logs: &[LogReport]) -> Vec<csv_out::CsvFile> {
    logs.iter()
        .zip(stems(logs))
        .flat_map(|(l, stem)| csv_out::files(l, &stem))
        .collect()
}

/// Writes the report of `logs` to `html_path` and, with `csv_dir`, its CSV files there. Every
/// file is checked first (none is replaced without `force`), then each is written to a
/// temporary file beside it and renamed into place: a failure leaves no file half-written.
pub fn write(
    logs: &[LogReport],
    html_path: &Path,
    csv_dir: Option<&Path>,
    force: bool,
) -> Result<Written, ReportError> {
    let csv = csv_dir.map(|d| (d, csv_files(logs)));
    let mut targets: Vec<PathBuf> = vec![html_path.to_path_buf()];
    if let Some((dir, files)) = &csv {
        targets.extend(files.iter().map(|f| dir.join(&f.name)));
    }
    if !force && let Some(t) = targets.iter().find(|t| t.exists()) {
        return Err(ReportError::Exists { path: t.clone() });
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    for dir in [html_path.parent(), csv_dir].into_iter().flatten() {
        if !dir.as_os_str().is_empty() {
            std::fs::create_dir_all(dir).map_err(io(dir))?;
        }
    }
    let put = |path: &Path, text: &str| -> Result<(), ReportError> {
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        std::fs::write(&tmp, text).map_err(io(&tmp))?;
        std::fs::rename(&tmp, path).map_err(io(path))
    };
    put(html_path, &html(logs))?;
    let mut written = Vec::new();
    if let Some((dir, files)) = csv {
        for f in files {
            let p = dir.join(&f.name);
            put(&p, &f.text)?;
            written.push(p);
        }
    }
    Ok(Written {
        html: html_path.to_path_buf(),
        csv: written,
    })
}

/// Where a report of `logs` goes by default: `reports/<first log's stem>.html`.
pub fn default_path(logs: &[PathBuf]) -> PathBuf {
    let stem = logs
        .first()
        .and_then(|p| p.file_stem())
        .map_or("report".to_string(), |s| s.to_string_lossy().into_owned());
    PathBuf::from("reports").join(format!("{stem}.html"))
}
