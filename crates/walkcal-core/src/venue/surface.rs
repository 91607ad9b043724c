//! Floor surfaces: how the ground pushes back on a foot.
//!
//! A surface sets three physical things in the simulation:
//! - `friction`: the Coulomb coefficient of foot-floor contacts;
//! - `contact_hz`: stiffness of foot-floor contacts as rapier's contact natural frequency
//!   (a compliant, soft pile is a low frequency: the foot sinks in and springs back);
//! - a pile of height `pile_mm` that drags a foot moving through it with a viscous force of
//!   `pile_drag_ns_per_m` N s/m at full depth (linear in the depth the foot is in the pile).
//!   A foot lifted clear of the pile feels nothing, so low foot lift costs speed on carpet.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors reading a surface.
#[derive(Debug, thiserror::Error)]
pub enum SurfaceError {
    /// Not a preset name and not a readable file.
    #[error(
        "unknown surface `{0}` (expected hard, carpet, slippery or a path to a surface TOML file)"
    )]
    Unknown(String),
    /// The file could not be read.
    #[error("cannot read surface file {path}: {source}")]
    Io {
        /// Path of the file.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for a surface.
    #[error("surface file {path}, {detail}")]
    Parse {
        /// Path of the file.
        path: String,
        /// Line and message.
        detail: String,
    },
    /// A field is out of its physical range.
    #[error("surface `{surface}`: field `{field}` = {value} is outside {min}..={max}")]
    Invalid {
        /// Surface name.
        surface: String,
        /// Field name.
        field: &'static str,
        /// Value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
}

/// A floor surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Surface {
    /// Name shown to the operator and written into profiles.
    pub name: String,
    /// Coulomb friction coefficient of foot-floor contacts.
    pub friction: f64,
    /// Contact stiffness as a natural frequency, Hz (rapier's default for static contacts is 60).
    pub contact_hz: f64,
    /// Contact damping ratio.
    #[serde(default = "default_damping")]
    pub contact_damping: f64,
    /// Height of the pile a foot moves through, mm (0 for a flat floor).
    #[serde(default)]
    pub pile_mm: f64,
    /// Viscous drag on a foot at full pile depth, N s/m.
    #[serde(default)]
    pub pile_drag_ns_per_m: f64,
}

fn default_damping() -> f64 {
    10.0
}

impl Surface {
    /// Stiff floor with good grip (sports hall, lab floor).
    pub fn hard() -> Self {
        Self {
            name: "hard".into(),
            friction: 0.9,
            contact_hz: 150.0,
            contact_damping: 2.0,
            pile_mm: 0.0,
            pile_drag_ns_per_m: 0.0,
        }
    }

    /// Pile carpet: good grip and a 10 mm pile that drags a foot scuffing through it.
    ///
    /// Its contact is as stiff as the hard floor's: the soft contact it had before (24 Hz,
    /// damping ratio 10) does not converge in rapier at any affordable setting (400 Hz with
    /// 6 substeps was 20 % slow against 1000 Hz / 16, 48 substeps still 5 %, and 1000 Hz / 16
    /// itself 3-10 % off 2000 Hz / 24), so its figures were the solver's, not the carpet's.
    /// Under a foot's load that contact sank by half a millimeter; what made the carpet
    /// slow was its heavy damping at touch-down, and the pile's drag now carries the carpet's
    /// character (low foot lift costs speed; the best set on hard is not the best here).
    pub fn carpet() -> Self {
        Self {
            name: "carpet".into(),
            friction: 1.0,
            contact_hz: 150.0,
            contact_damping: 2.0,
            pile_mm: 10.0,
            pile_drag_ns_per_m: 6.0,
        }
    }

    /// Polished or dusty floor: low friction.
    pub fn slippery() -> Self {
        Self {
            name: "slippery".into(),
            friction: 0.3,
            contact_hz: 150.0,
            contact_damping: 2.0,
            pile_mm: 0.0,
            pile_drag_ns_per_m: 0.0,
        }
    }

    /// Solver substeps per physics step this surface needs (see [`Surface::reference_settings`]).
    ///
    /// 16 at 400 Hz: since the friction of the legs' contacts is solved coupled (rapier's
    /// multibody contacts solved the two tangent directions apart, so the friction depended on
    /// the robot's heading; `vendor/README.md`), a tall gait converges slowly in the substeps.
    /// Against the 1000 Hz / 16 reference, `walkcal bench accuracy` measured its worst case
    /// (the tall set on hard) 3.0 % off at 10 substeps, 2.6 % at 12, 2.2 % at 14 and 1.7 % at
    /// 16; 16 cost 1.27 times the step time of 10.
    pub fn substeps(&self) -> usize {
        16
    }

    /// Step rate (Hz) and substeps of the converged reference for this surface.
    pub fn reference_settings(&self) -> (f64, usize) {
        (1000.0, 16)
    }

    /// The preset names.
    pub const PRESETS: [&'static str; 3] = ["hard", "carpet", "slippery"];

    /// A preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "hard" => Some(Self::hard()),
            "carpet" => Some(Self::carpet()),
            "slippery" => Some(Self::slippery()),
            _ => None,
        }
    }

    /// A preset name, or else a path to a surface TOML file.
    pub fn resolve(name_or_path: &str) -> Result<Self, SurfaceError> {
        if let Some(s) = Self::preset(name_or_path) {
            return Ok(s);
        }
        let path = Path::new(name_or_path);
        if name_or_path.ends_with(".toml") || path.exists() {
            return Self::load(path);
        }
        Err(SurfaceError::Unknown(name_or_path.to_string()))
    }

    /// Reads and validates a surface TOML file.
    pub fn load(path: &Path) -> Result<Self, SurfaceError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| SurfaceError::Io {
            path: p.clone(),
            source,
        })?;
        Self::from_toml_str(&text).map_err(|e| match e {
            SurfaceError::Parse { detail, .. } => SurfaceError::Parse { path: p, detail },
            other => other,
        })
    }

    /// Parses and validates surface TOML text.
    pub fn from_toml_str(text: &str) -> Result<Self, SurfaceError> {
        let s: Surface = toml::from_str(text).map_err(|e| SurfaceError::Parse {
            path: "<text>".into(),
            detail: crate::gait::describe_toml_error(&e, text),
        })?;
        s.validate()?;
        Ok(s)
    }

    /// Writes the surface as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a surface always serializes")
    }

    /// Checks every field against its physical range.
    pub fn validate(&self) -> Result<(), SurfaceError> {
        let checks: [(&'static str, f64, f64, f64); 5] = [
            ("friction", self.friction, 0.02, 3.0),
            ("contact_hz", self.contact_hz, 5.0, 500.0),
            ("contact_damping", self.contact_damping, 0.1, 100.0),
            ("pile_mm", self.pile_mm, 0.0, 40.0),
            ("pile_drag_ns_per_m", self.pile_drag_ns_per_m, 0.0, 100.0),
        ];
        for (field, value, min, max) in checks {
            if !value.is_finite() || value < min || value > max {
                return Err(SurfaceError::Invalid {
                    surface: self.name.clone(),
                    field,
                    value,
                    min,
                    max,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_round_trip() {
        for n in Surface::PRESETS {
            let s = Surface::preset(n).unwrap();
            s.validate().unwrap();
            assert_eq!(Surface::from_toml_str(&s.to_toml()).unwrap(), s);
        }
    }

    #[test]
    fn bad_toml_names_line_and_field() {
        let e = Surface::from_toml_str("name = \"x\"\nfriction = 0.5\ncontact_hz = \"soft\"\n")
            .unwrap_err();
        assert!(e.to_string().contains("line 3"), "{e}");
        let e = Surface::from_toml_str("name = \"x\"\nfriction = 9.0\ncontact_hz = 50.0\n")
            .unwrap_err();
        assert!(e.to_string().contains("`friction`"), "{e}");
    }
}
