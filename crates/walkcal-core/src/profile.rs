//! Surface profiles: what a calibration leaves behind, a TOML file a team keeps per venue floor.
//! Versioned, validated on load (the error names the field), written to a temporary file and
//! renamed so it is never half-written.

use crate::gait::{WalkMode, WalkParams};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The profile format version this build reads and writes.
pub(crate) const PROFILE_FORMAT_VERSION: u32 = 1;

/// Errors about profiles.
#[derive(Debug, thiserror::Error)]
pub enum ProfileError {
    /// Reading or writing failed.
    #[error("profile {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not valid profile TOML.
    #[error("profile {path}, {detail}")]
    Parse {
        /// The file.
        path: String,
        /// Line and message.
        detail: String,
    },
    /// A field is wrong.
    #[error("profile {path}: field `{field}` {problem}")]
    Invalid {
        /// The file.
        path: String,
        /// The field at fault.
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// The file exists and overwriting was not allowed.
    #[error(
        "profile {0} already exists (use --force to replace it; the old one is kept as a backup)"
    )]
    Exists(String),
}

/// One parameter set and the speed interval it serves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedSet {
    /// Lowest requested speed this set serves.
    pub v_lo: f64,
    /// Highest requested speed this set serves.
    pub v_hi: f64,
    /// The parameters.
    pub params: WalkParams,
}

/// The requested-vs-obtained table measured after calibration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Response {
    /// Requested speeds.
    pub requested: Vec<f64>,
    /// Obtained speeds.
    pub obtained: Vec<f64>,
}

/// What a profile holds for one walk mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModeProfile {
    /// Unit of the speeds (m/s or rad/s).
    pub unit: String,
    /// Top obtained speed.
    pub v_max: f64,
    /// The sets, lowest interval first.
    pub sets: Vec<SpeedSet>,
    /// The response table.
    #[serde(default)]
    pub response: Response,
    /// The odometry table of the calibrated walk (stage 3), once sampled.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometry: Option<crate::odometry::OdometryTable>,
    /// The odometry table of the default walk, for comparison (localization condition b).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub odometry_default_walk: Option<crate::odometry::OdometryTable>,
}

/// A surface profile.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Profile {
    /// Format version.
    pub format_version: u32,
    /// Surface name.
    pub surface: String,
    /// Robot id.
    pub robot_id: String,
    /// When it was made, UTC RFC 3339.
    pub created: String,
    /// Per mode ("forward", "lateral", "rotational").
    pub modes: BTreeMap<String, ModeProfile>,
}

/// Where a robot's profile of a surface goes unless the operator says otherwise:
/// `profiles/<robot id>-<surface>.toml`, every mode in one file, so that a team's robots keep
/// their profiles side by side. Characters a file name should not hold become `_`.
pub fn default_path(robot_id: &str, surface: &str) -> std::path::PathBuf {
    let clean = |s: &str| -> String {
        s.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    };
    Path::new("profiles").join(format!("{}-{}.toml", clean(robot_id), clean(surface)))
}

impl ModeProfile {
    /// The index of the set that serves requested speed `speed`: the first interval containing
    /// |speed|, the lowest set below the first interval and the highest above the last.
    pub fn set_index_for(&self, speed: f64) -> Option<usize> {
        let s = speed.abs();
        self.sets
            .iter()
            .position(|set| s >= set.v_lo && s <= set.v_hi)
            .or_else(|| {
                if s < self.sets.first()?.v_lo {
                    Some(0)
                } else {
                    Some(self.sets.len() - 1)
                }
            })
    }
}

impl Profile {
    /// The set to use for `mode` at requested speed `speed` (see
    /// [`ModeProfile::set_index_for`]).
    pub fn set_for(&self, mode: WalkMode, speed: f64) -> Option<&WalkParams> {
        let m = self.modes.get(mode.name())?;
        m.set_index_for(speed).map(|k| &m.sets[k].params)
    }

    /// Checks the profile; `path` names the file in the error.
    pub fn validate(&self, path: &str) -> Result<(), ProfileError> {
        let bad = |field: String, problem: String| ProfileError::Invalid {
            path: path.to_string(),
            field,
            problem,
        };
        if self.format_version != PROFILE_FORMAT_VERSION {
            return Err(bad(
                "format_version".into(),
                format!(
                    "is {}, this walkcal reads version {PROFILE_FORMAT_VERSION}",
                    self.format_version
                ),
            ));
        }
        if chrono::DateTime::parse_from_rfc3339(&self.created).is_err() {
            return Err(bad("created".into(), "is not an RFC 3339 time".into()));
        }
        for (name, m) in &self.modes {
            if name.parse::<WalkMode>().is_err() {
                return Err(bad(format!("modes.{name}"), "is not a walk mode".into()));
            }
            if m.sets.is_empty() || m.sets.len() > 6 {
                return Err(bad(
                    format!("modes.{name}.sets"),
                    "must hold 1 to 6 sets".into(),
                ));
            }
            for (k, s) in m.sets.iter().enumerate() {
                let f = format!("modes.{name}.sets[{k}]");
                if !(s.v_lo.is_finite() && s.v_hi.is_finite() && s.v_lo <= s.v_hi) {
                    return Err(bad(format!("{f}.v_lo"), "must be at most v_hi".into()));
                }
                s.params
                    .validate()
                    .map_err(|e| bad(format!("{f}.params"), e.to_string()))?;
            }
            if m.response.requested.len() != m.response.obtained.len() {
                return Err(bad(
                    format!("modes.{name}.response"),
                    "has requested and obtained of different lengths".into(),
                ));
            }
        }
        Ok(())
    }

    /// Reads and validates a profile.
    pub fn load(path: &Path) -> Result<Self, ProfileError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ProfileError::Io {
            path: p.clone(),
            source,
        })?;
        let prof: Profile = toml::from_str(&text).map_err(|e| ProfileError::Parse {
            path: p.clone(),
            detail: crate::gait::describe_toml_error(&e, &text),
        })?;
        prof.validate(&p)?;
        Ok(prof)
    }

    /// Checks, before any robot time is spent, that a calibration of `mode` on `surface` may be
    /// saved at `path`: a new file; or an existing profile of the same surface that lacks this
    /// mode (the mode is added); or, with `force`, anything (the old file is kept as .bak).
    pub fn check_target(
        path: &Path,
        surface: &str,
        mode: WalkMode,
        force: bool,
    ) -> Result<(), ProfileError> {
        if force || !path.exists() {
            return Ok(());
        }
        let existing = Profile::load(path)?;
        if existing.surface != surface || existing.modes.contains_key(mode.name()) {
            return Err(ProfileError::Exists(path.display().to_string()));
        }
        Ok(())
    }

    /// Saves this profile's modes at `path`: a new file, or merged into the existing profile of
    /// the same surface and robot (its other modes kept). A mode already there, or a profile of
    /// another surface or robot, is only replaced with `force` (the old file kept as .bak).
    pub(crate) fn save_merged(&self, path: &Path, force: bool) -> Result<(), ProfileError> {
        if !path.exists() {
            return self.save(path, false);
        }
        let existing = match Profile::load(path) {
            Ok(p) => p,
            Err(e) if !force => return Err(e),
            Err(_) => return self.save(path, true),
        };
        if existing.surface != self.surface || existing.robot_id != self.robot_id {
            if !force {
                return Err(ProfileError::Exists(path.display().to_string()));
            }
            return self.save(path, true);
        }
        if !force && self.modes.keys().any(|m| existing.modes.contains_key(m)) {
            return Err(ProfileError::Exists(path.display().to_string()));
        }
        let mut merged = existing;
        merged.created = self.created.clone();
        for (k, v) in &self.modes {
            merged.modes.insert(k.clone(), v.clone());
        }
        merged.save(path, true)
    }

    /// The profile as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a profile always serializes")
    }

    /// Writes the profile atomically (temporary file, then rename). An existing file is only
    /// replaced with `force`, and then kept as `<name>.bak`. A profile that [`Profile::load`]
    /// would refuse is not written: nothing is touched, and the error names the field.
    pub fn save(&self, path: &Path, force: bool) -> Result<(), ProfileError> {
        let p = path.display().to_string();
        self.validate(&p)?;
        let io = |source| ProfileError::Io {
            path: p.clone(),
            source,
        };
        if path.exists() {
            if !force {
                return Err(ProfileError::Exists(p));
            }
            let mut bak = path.as_os_str().to_owned();
            bak.push(".bak");
            std::fs::copy(path, &bak).map_err(io)?;
        }
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(format!(".tmp{}", std::process::id()));
        let tmp = std::path::PathBuf::from(tmp);
        let write = || -> std::io::Result<()> {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(self.to_toml().as_bytes())?;
            f.sync_all()?;
            std::fs::rename(&tmp, path)
        };
        write().map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            io(e)
        })
    }
}

/// Every field that differs between two profiles: (dotted path, value in a, value in b).
pub fn diff(a: &Profile, b: &Profile) -> Vec<(String, serde_json::Value, serde_json::Value)> {
    let va = serde_json::to_value(a).unwrap_or_default();
    let vb = serde_json::to_value(b).unwrap_or_default();
    let mut out = Vec::new();
    diff_values("", &va, &vb, &mut out);
    out
}

fn diff_values(
    at: &str,
    a: &serde_json::Value,
    b: &serde_json::Value,
    out: &mut Vec<(String, serde_json::Value, serde_json::Value)>,
) {
    use serde_json::Value;
    let join = |k: &str| {
        if at.is_empty() {
            k.to_string()
        } else {
            format!("{at}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                diff_values(
                    &join(k),
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                    out,
                );
            }
        }
        (Value::Array(x), Value::Array(y)) => {
            for i in 0..x.len().max(y.len()) {
                diff_values(
                    &format!("{at}[{i}]"),
                    x.get(i).unwrap_or(&Value::Null),
                    y.get(i).unwrap_or(&Value::Null),
                    out,
                );
            }
        }
        _ if a != b => out.push((at.to_string(), a.clone(), b.clone())),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Profile {
        let mut modes = BTreeMap::new();
        modes.insert(
            "forward".to_string(),
            ModeProfile {
                unit: "m/s".into(),
                v_max: 0.28,
                sets: vec![
                    SpeedSet {
                        v_lo: 0.07,
                        v_hi: 0.17,
                        params: WalkParams::default(),
                    },
                    SpeedSet {
                        v_lo: 0.17,
                        v_hi: 0.28,
                        params: WalkParams::default().with(0, 100.0),
                    },
                ],
                response: Response::default(),
                odometry: None,
                odometry_default_walk: None,
            },
        );
        Profile {
            format_version: PROFILE_FORMAT_VERSION,
            surface: "hard".into(),
            robot_id: "sim-ers7".into(),
            created: "2026-12-12T12:00:00Z".into(),
            modes,
        }
    }

    #[test]
    fn picks_the_set_of_the_interval() {
        let p = sample();
        assert_eq!(p.set_for(WalkMode::Forward, 0.1).unwrap().hf_mm, 88.0);
        assert_eq!(p.set_for(WalkMode::Forward, 0.2).unwrap().hf_mm, 100.0);
        assert_eq!(p.set_for(WalkMode::Forward, 0.01).unwrap().hf_mm, 88.0);
        assert_eq!(p.set_for(WalkMode::Forward, 0.5).unwrap().hf_mm, 100.0);
        assert!(p.set_for(WalkMode::Lateral, 0.1).is_none());
    }

    #[test]
    fn round_trips_and_validates() {
        let p = sample();
        let back: Profile = toml::from_str(&p.to_toml()).unwrap();
        assert_eq!(back, p);
        let mut bad = p.clone();
        bad.format_version = 9;
        assert!(
            bad.validate("x.toml")
                .unwrap_err()
                .to_string()
                .contains("`format_version`")
        );
    }

    #[test]
    fn a_profile_its_loader_would_refuse_is_not_written_and_touches_nothing() {
        let dir = std::env::temp_dir().join(format!("walkcal-profile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("p.toml");
        let good = sample();
        good.save(&path, false).unwrap();
        let before = std::fs::read_to_string(&path).unwrap();
        // A top set whose check walked below its interval's lower edge: v_hi < v_lo.
        let mut bad = good.clone();
        bad.modes.get_mut("forward").unwrap().sets[1].v_hi = 0.165;
        let err = bad.save(&path, true).unwrap_err().to_string();
        assert!(err.contains("modes.forward.sets[1].v_lo"), "{err}");
        assert_eq!(std::fs::read_to_string(&path).unwrap(), before);
        let mut bak = path.as_os_str().to_owned();
        bak.push(".bak");
        assert!(!std::path::Path::new(&bak).exists(), "no backup made");
        assert!(Profile::load(&path).is_ok());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
