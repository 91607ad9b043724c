//! Robot variants: two robots of one team never walk alike (a worn joint, a weaker servo, a
//! re-built leg), so the simulated robot comes in variants, and per-robot profiles come from
//! them.
//!
//! `--robot sim` is the healthy robot; `sim:NAME` a preset ([`Variant::PRESETS`]); `sim:FILE`
//! a TOML file:
//!
//! ```toml
//! name = "robot-3"
//! # per leg (front left, front right, rear left, rear right) and joint (rotator, abductor,
//! # knee): the fraction of the rated torque its motor gives
//! joint_strength = [[1.0, 1.0, 1.0], [1.0, 1.0, 1.0], [0.7, 0.7, 0.7], [1.0, 1.0, 1.0]]
//! # per leg: how much longer its thigh and shin are than the walk engine assumes, mm
//! upper_leg_offset_mm = [0.0, 0.0, 0.0, 0.0]
//! lower_leg_offset_mm = [3.0, 0.0, 0.0, 0.0]
//! ```
//!
//! Optional tables `[variation]` and `[costs]` replace the physical variation and costs
//! (`robot::sim::variation`) with all their fields.

use super::variation::{Costs, Variation};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors opening a robot variant.
#[derive(Debug, thiserror::Error)]
pub enum VariantError {
    /// Not a preset and not a readable file.
    #[error(
        "unknown robot variant `{0}` (expected {presets} or a path to a variant TOML file)",
        presets = Variant::PRESETS.join(", ")
    )]
    Unknown(String),
    /// The file could not be read.
    #[error("cannot read robot variant file {path}: {source}")]
    Io {
        /// Path of the file.
        path: String,
        /// Underlying error.
        source: std::io::Error,
    },
    /// The file is not valid TOML for a variant.
    #[error("robot variant file {path}, {detail}")]
    Parse {
        /// Path of the file.
        path: String,
        /// Line and message.
        detail: String,
    },
    /// A value is out of its range.
    #[error("robot variant `{variant}`: {field} = {value} is outside {min}..={max}")]
    Invalid {
        /// Variant name.
        variant: String,
        /// The field.
        field: &'static str,
        /// The value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
}

fn full_strength() -> [[f64; 3]; 4] {
    [[1.0; 3]; 4]
}

/// A physical variant of the simulated robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variant {
    /// Name; the robot's id is `sim-<name>`.
    pub name: String,
    /// Per leg (front left, front right, rear left, rear right) and joint (rotator, abductor,
    /// knee): the fraction of the rated torque its motor gives.
    #[serde(default = "full_strength")]
    pub joint_strength: [[f64; 3]; 4],
    /// Per leg: how much longer the thigh is than the walk engine assumes, mm.
    #[serde(default)]
    pub upper_leg_offset_mm: [f64; 4],
    /// Per leg: how much longer the shin is than the walk engine assumes, mm.
    #[serde(default)]
    pub lower_leg_offset_mm: [f64; 4],
    /// The physical variation, if not the default.
    #[serde(default)]
    pub variation: Option<Variation>,
    /// The physical costs, if not the default.
    #[serde(default)]
    pub costs: Option<Costs>,
}

impl Default for Variant {
    fn default() -> Self {
        Self::healthy()
    }
}

impl Variant {
    /// The preset names.
    pub const PRESETS: [&'static str; 5] = [
        "healthy",
        "ideal",
        "weak-left-hind",
        "worn-knees",
        "long-left-fore",
    ];

    /// The healthy robot: every motor at its rated torque, legs as the engine assumes.
    pub fn healthy() -> Self {
        Self {
            name: "healthy".into(),
            joint_strength: full_strength(),
            upper_leg_offset_mm: [0.0; 4],
            lower_leg_offset_mm: [0.0; 4],
            variation: None,
            costs: None,
        }
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Option<Self> {
        let mut v = Self::healthy();
        v.name = name.to_string();
        match name {
            "healthy" => {}
            // The idealized robot of earlier versions: no variation, no costs.
            "ideal" => {
                v.variation = Some(Variation::none());
                v.costs = Some(Costs::none());
            }
            // The three motors of the left hind leg give 70 % (a tired servo set).
            "weak-left-hind" => v.joint_strength[2] = [0.7; 3],
            // Every knee gives 80 % (worn gears).
            "worn-knees" => v.joint_strength.iter_mut().for_each(|l| l[2] = 0.8),
            // The left fore shin is 4 mm longer than the engine assumes (a rebuilt leg).
            "long-left-fore" => v.lower_leg_offset_mm[0] = 4.0,
            _ => return None,
        }
        Some(v)
    }

    /// The variant named by the part of `--robot sim:SPEC` after `sim:`: a preset or a file.
    pub fn resolve(spec: &str) -> Result<Self, VariantError> {
        if let Some(v) = Self::preset(spec) {
            return Ok(v);
        }
        let path = Path::new(spec);
        if !path.exists() {
            return Err(VariantError::Unknown(spec.to_string()));
        }
        let text = std::fs::read_to_string(path).map_err(|source| VariantError::Io {
            path: spec.to_string(),
            source,
        })?;
        let v: Variant = toml::from_str(&text).map_err(|e| VariantError::Parse {
            path: spec.to_string(),
            detail: walkcal_core::gait::describe_toml_error(&e, &text),
        })?;
        v.validate()?;
        Ok(v)
    }

    /// Checks every value is physical.
    pub fn validate(&self) -> Result<(), VariantError> {
        let bad = |field, value: f64, min, max| {
            (!(min..=max).contains(&value)).then(|| VariantError::Invalid {
                variant: self.name.clone(),
                field,
                value,
                min,
                max,
            })
        };
        for s in self.joint_strength.iter().flatten() {
            if let Some(e) = bad("joint_strength", *s, 0.1, 1.5) {
                return Err(e);
            }
        }
        for o in self
            .upper_leg_offset_mm
            .iter()
            .chain(&self.lower_leg_offset_mm)
        {
            if let Some(e) = bad("leg offset (mm)", *o, -15.0, 15.0) {
                return Err(e);
            }
        }
        Ok(())
    }

    /// The variant a `--robot` value names: `sim` (healthy) or `sim:NAME|FILE`; `None` if it
    /// names no simulated robot.
    pub fn from_robot_spec(spec: &str) -> Option<Result<Self, VariantError>> {
        if spec == "sim" {
            return Some(Ok(Self::healthy()));
        }
        spec.strip_prefix("sim:").map(Self::resolve)
    }

    /// Per leg: (thigh, shin) offsets, m.
    pub(crate) fn leg_offsets_m(&self) -> [(f64, f64); 4] {
        std::array::from_fn(|l| {
            (
                self.upper_leg_offset_mm[l] / 1000.0,
                self.lower_leg_offset_mm[l] / 1000.0,
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_resolve_and_unknown_names_are_refused() {
        for name in Variant::PRESETS {
            assert_eq!(Variant::resolve(name).unwrap().name, name);
        }
        assert_eq!(
            Variant::resolve("weak-left-hind").unwrap().joint_strength[2],
            [0.7; 3]
        );
        let e = Variant::resolve("no-such-robot").unwrap_err().to_string();
        assert!(e.contains("unknown robot variant `no-such-robot`"), "{e}");
    }
}
