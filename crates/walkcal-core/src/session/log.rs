//! The session log on disk: a header line, then one stamped event a line (JSON lines), and
//! a tolerant reader for it.
//!
//! The reader is built for logs of sessions that ended badly: a last line cut short by a
//! crash is dropped with a warning, everything before it is kept. Anything else that does not
//! parse (a corrupt line in the middle, an event type this build does not know, a newer
//! format) is an error naming the file and the line, unless the caller asks to skip bad lines,
//! in which case they are counted.

use super::event::{EVENT_FORMAT_VERSION, Event};
use crate::calibrate::CalibrationOptions;
use crate::gait::WalkMode;
use crate::venue::surface::Surface;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The first line of every log: what was run, with every option, so that the session can be
/// reviewed and resumed from the log alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    /// Always "header".
    #[serde(rename = "type")]
    pub kind: String,
    /// Event format version ([`EVENT_FORMAT_VERSION`]).
    pub format_version: u32,
    /// The walkcal version that wrote the log.
    pub walkcal_version: String,
    /// When the session started, UTC, RFC 3339.
    pub created: String,
    /// The robot: "sim" or a link address.
    pub robot: String,
    /// The surface (the simulated robot's physics; a name for a real robot).
    pub surface: Surface,
    /// Walk mode calibrated.
    pub mode: WalkMode,
    /// Seed of the optimizers and of the simulated robot.
    pub seed: u64,
    /// What was run: "calibrate" (the default), "odometry" or "localize".
    #[serde(default = "calibrate_command")]
    pub command: String,
    /// Every option of a calibration run (absent for the other commands).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<CalibrationOptions>,
    /// Every option of the other commands.
    #[serde(default, skip_serializing_if = "serde_json::Value::is_null")]
    pub command_options: serde_json::Value,
    /// Where the profile is saved at the end.
    pub profile: String,
    /// Whether an existing profile may be replaced.
    pub force: bool,
}

impl LogHeader {
    /// The header of a new session started now.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        robot: &str,
        surface: Surface,
        mode: WalkMode,
        seed: u64,
        options: CalibrationOptions,
        profile: &Path,
        force: bool,
    ) -> Self {
        Self {
            options: Some(options),
            force,
            ..Self::for_command(
                &calibrate_command(),
                robot,
                surface,
                mode,
                seed,
                serde_json::Value::Null,
                profile,
            )
        }
    }

    /// The header of a session of another command (odometry, localize), whose options are
    /// `command_options`.
    pub(crate) fn for_command(
        command: &str,
        robot: &str,
        surface: Surface,
        mode: WalkMode,
        seed: u64,
        command_options: serde_json::Value,
        profile: &Path,
    ) -> Self {
        Self {
            kind: "header".into(),
            format_version: EVENT_FORMAT_VERSION,
            walkcal_version: env!("CARGO_PKG_VERSION").into(),
            created: chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Secs, true),
            robot: robot.into(),
            surface,
            mode,
            seed,
            command: command.into(),
            options: None,
            command_options,
            profile: relative_to_cwd(profile),
            force: true,
        }
    }
}

/// `path` as the log keeps it: relative to the working directory when it lies under it (a
/// log and its profile move together), as given otherwise.
fn relative_to_cwd(path: &Path) -> String {
    let rel = std::env::current_dir()
        .ok()
        .and_then(|cwd| path.strip_prefix(&cwd).ok().map(Path::to_path_buf))
        .unwrap_or_else(|| path.to_path_buf());
    let rel = rel.strip_prefix(".").map(Path::to_path_buf).unwrap_or(rel);
    rel.display().to_string()
}

fn calibrate_command() -> String {
    "calibrate".into()
}

/// One event as read back from a log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogRecord {
    /// UTC time it was written, RFC 3339.
    pub utc: String,
    /// Robot time, s.
    pub robot_s: f64,
    /// The event.
    #[serde(flatten)]
    pub event: Event,
}

/// Errors reading a log; each names the file and, where there is one, the line.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be read.
    #[error("cannot read log {path}: {source}")]
    Io {
        /// The log.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A new log could not be created.
    #[error("cannot create log {path}: {source}")]
    Create {
        /// The log.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A new log would replace an existing file.
    #[error("log {path} already exists: give another --log path")]
    Exists {
        /// The log.
        path: PathBuf,
    },
    /// Nothing in the file.
    #[error("log {path} is empty")]
    Empty {
        /// The log.
        path: PathBuf,
    },
    /// The first line is not a walkcal log header.
    #[error("log {path} line 1 is not a walkcal log header: {message}")]
    BadHeader {
        /// The log.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// Written by a newer walkcal.
    #[error(
        "log {path} line 1 has event format {found}, newer than this walkcal reads ({supported}): use a newer walkcal"
    )]
    NewerFormat {
        /// The log.
        path: PathBuf,
        /// Its format version.
        found: u32,
        /// The newest this build reads.
        supported: u32,
    },
    /// A line in the middle that does not parse.
    #[error("log {path} line {line}: {message} (use --skip-bad to read past bad lines)")]
    BadLine {
        /// The log.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// A log read back.
#[derive(Debug, Clone)]
pub struct Log {
    /// The header.
    pub header: LogHeader,
    /// The events, in order.
    pub records: Vec<LogRecord>,
    /// 1-based line number of each record.
    pub lines: Vec<usize>,
    /// Warnings for the operator (a truncated last line).
    pub warnings: Vec<String>,
    /// Each bad line skipped (only with `skip_bad`): its 1-based number and what is wrong
    /// with it.
    pub bad_lines: Vec<(usize, String)>,
    /// Byte length of the log up to and including the last complete line read.
    pub complete_len: u64,
    /// The text of a last line cut short by a crash, if there was one.
    pub partial_tail: Option<String>,
}

/// Reads a log file. With `skip_bad`, lines that do not parse are counted and skipped instead
/// of ending the read.
pub fn read_log(path: &Path, skip_bad: bool) -> Result<Log, LogError> {
    let bytes = std::fs::read(path).map_err(|source| LogError::Io {
        path: path.into(),
        source,
    })?;
    parse_log(path, &bytes, skip_bad)
}

/// Parses the bytes of a log (`path` only names it in messages).
pub fn parse_log(path: &Path, bytes: &[u8], skip_bad: bool) -> Result<Log, LogError> {
    let bad_line = |line: usize, message: String| LogError::BadLine {
        path: path.into(),
        line,
        message,
    };
    // Split into lines, remembering whether the last one was finished by a newline.
    let mut pieces: Vec<(usize, &[u8], bool)> = Vec::new();
    let mut start = 0usize;
    for (i, b) in bytes.iter().enumerate() {
        if *b == b'\n' {
            pieces.push((start, &bytes[start..i], true));
            start = i + 1;
        }
    }
    if start < bytes.len() {
        pieces.push((start, &bytes[start..], false));
    }
    let Some(&(_, first, first_done)) = pieces.first() else {
        return Err(LogError::Empty { path: path.into() });
    };
    let header = parse_header(path, first, first_done)?;
    let mut log = Log {
        header,
        records: Vec::new(),
        lines: Vec::new(),
        warnings: Vec::new(),
        bad_lines: Vec::new(),
        complete_len: if first_done {
            first.len() as u64 + 1
        } else {
            0
        },
        partial_tail: None,
    };
    let last = pieces.len() - 1;
    for (k, &(offset, raw, done)) in pieces.iter().enumerate().skip(1) {
        let line = k + 1;
        if raw.iter().all(u8::is_ascii_whitespace) {
            if done {
                log.complete_len = (offset + raw.len() + 1) as u64;
            }
            continue;
        }
        let parsed = std::str::from_utf8(raw)
            .map_err(|_| "not UTF-8 text".to_string())
            .and_then(|s| serde_json::from_str::<LogRecord>(s).map_err(|e| describe(&e, s)));
        match parsed {
            Ok(r) if r.robot_s.is_finite() => {
                log.records.push(r);
                log.lines.push(line);
                if done {
                    log.complete_len = (offset + raw.len() + 1) as u64;
                } else {
                    // A last line that parses but lost its newline: complete, yet whoever
                    // appends must first end it.
                    log.complete_len = (offset + raw.len()) as u64;
                }
            }
            other => {
                let message = match other {
                    Err(m) => m,
                    Ok(_) => "robot time is not a finite number".into(),
                };
                if k == last && !done {
                    log.warnings.push(format!(
                        "log {} line {line} is cut short (the session was interrupted): read the {} events before it",
                        path.display(),
                        log.records.len()
                    ));
                    log.partial_tail = Some(String::from_utf8_lossy(raw).into_owned());
                } else if skip_bad {
                    log.bad_lines.push((line, message));
                } else {
                    return Err(bad_line(line, message));
                }
            }
        }
    }
    if !log.bad_lines.is_empty() {
        log.warnings.push(format!(
            "log {}: skipped {} bad lines",
            path.display(),
            log.bad_lines.len()
        ));
    }
    Ok(log)
}

fn parse_header(path: &Path, raw: &[u8], done: bool) -> Result<LogHeader, LogError> {
    let bad = |message: String| LogError::BadHeader {
        path: path.into(),
        message,
    };
    let text = std::str::from_utf8(raw).map_err(|_| bad("not UTF-8 text".into()))?;
    let value: serde_json::Value = serde_json::from_str(text).map_err(|e| {
        bad(if done {
            e.to_string()
        } else {
            format!("cut short ({e})")
        })
    })?;
    if value.get("type").and_then(|t| t.as_str()) != Some("header") {
        return Err(bad("no \"type\": \"header\"".into()));
    }
    let found = value
        .get("format_version")
        .and_then(|v| v.as_u64())
        .ok_or_else(|| bad("no format_version".into()))?;
    if found > EVENT_FORMAT_VERSION as u64 {
        return Err(LogError::NewerFormat {
            path: path.into(),
            found: found.min(u32::MAX as u64) as u32,
            supported: EVENT_FORMAT_VERSION,
        });
    }
    serde_json::from_value(value).map_err(|e| bad(e.to_string()))
}

/// One sentence for a line that does not parse; an unknown event type is named as such.
fn describe(e: &serde_json::Error, text: &str) -> String {
    let v = match serde_json::from_str::<serde_json::Value>(text) {
        Ok(v) => v,
        Err(syntax) => return format!("not valid JSON ({syntax})"),
    };
    if let Some(t) = v.get("type").and_then(|t| t.as_str())
        && !Event::KNOWN_TYPES.contains(&t)
        && !Event::OLD_TYPES.contains(&t)
    {
        return format!("unknown event type \"{t}\"");
    }
    format!("not a walkcal event ({e})")
}

/// Opens `path` for appending new events after its last complete line: a line cut short by a
/// crash is removed (the caller keeps its text), and a last line that lost its newline gets it.
pub fn open_for_append(path: &Path, log: &Log) -> std::io::Result<std::fs::File> {
    use std::io::{Seek, SeekFrom, Write};
    let mut f = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(path)?;
    f.set_len(log.complete_len)?;
    f.seek(SeekFrom::End(0))?;
    if log.complete_len > 0 {
        use std::io::Read;
        let mut last = [0u8; 1];
        f.seek(SeekFrom::Start(log.complete_len - 1))?;
        f.read_exact(&mut last)?;
        f.seek(SeekFrom::End(0))?;
        if last[0] != b'\n' {
            f.write_all(b"\n")?;
        }
    }
    Ok(f)
}

/// The UTC time now to the second, as a log's name starts with it (`20261217T130525Z`).
pub fn log_stamp() -> String {
    chrono::Utc::now().format("%Y%m%dT%H%M%SZ").to_string()
}

/// Where one robot of a team logs (to give [`create_log`]): its robots start in the same
/// second, so the name carries the robot's id, `logs/<stamp>-<robot id>-<surface>-<mode>.jsonl`.
pub fn robot_log_name(stamp: &str, robot_id: &str, surface: &str, mode: WalkMode) -> String {
    format!("logs/{stamp}-{robot_id}-{surface}-{}.jsonl", mode.name())
}

/// Creates a new log file under `root`: at `explicit` (which must not exist yet), or at
/// `logs/<UTC time>-<surface>-<mode>.jsonl`, with -2, -3, ... when two sessions start in the
/// same second. Never opens an existing file.
pub fn create_log(
    root: &Path,
    explicit: Option<&str>,
    surface: &str,
    mode: WalkMode,
) -> Result<(PathBuf, std::fs::File), LogError> {
    let create = |p: &Path| {
        if let Some(dir) = p.parent() {
            std::fs::create_dir_all(dir)?;
        }
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(p)
    };
    let io = |path: &Path, source| LogError::Create {
        path: path.into(),
        source,
    };
    if let Some(p) = explicit {
        let path = root.join(p);
        if path.exists() {
            return Err(LogError::Exists { path: p.into() });
        }
        let f = create(&path).map_err(|e| io(Path::new(p), e))?;
        return Ok((p.into(), f));
    }
    let stamp = log_stamp();
    let base = format!("logs/{stamp}-{surface}-{}", mode.name());
    for k in 1..100 {
        let rel = PathBuf::from(if k == 1 {
            format!("{base}.jsonl")
        } else {
            format!("{base}-{k}.jsonl")
        });
        match create(&root.join(&rel)) {
            Ok(f) => return Ok((rel, f)),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(io(&rel, e)),
        }
    }
    Err(LogError::Exists {
        path: format!("{base}.jsonl").into(),
    })
}
