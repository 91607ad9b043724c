//! The walk parameters walkcal calibrates, their ranges, the engine constants that are not
//! calibrated, and the walk modes and commands.
//!
//! The 8 calibrated parameters follow METHOD.md (front leg / back leg): locus height
//! (`hf`, `hb`), foot lift (`hdf`, `hdb`), sideways offset (`fso`, `bso`) and forward offset
//! (`ffo`, `bfo`). They are in millimeters, as teams write them; the engine converts to meters.

use serde::{Deserialize, Serialize};
use std::fmt;

/// Errors about walk parameters and commands.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GaitError {
    /// A parameter lies outside its documented range.
    #[error("parameter `{name}` = {value} mm is outside its range {min}..={max} mm")]
    OutOfRange {
        /// Parameter name (`hf`, `hb`, ...).
        name: &'static str,
        /// The offending value.
        value: f64,
        /// Lower bound.
        min: f64,
        /// Upper bound.
        max: f64,
    },
    /// A parameter is not a finite number.
    #[error("parameter `{name}` is not a finite number")]
    NotFinite {
        /// Parameter name.
        name: &'static str,
    },
    /// An unknown parameter name.
    #[error("unknown walk parameter `{0}` (expected one of hf, hb, hdf, hdb, fso, bso, ffo, bfo)")]
    UnknownParam(String),
    /// An unknown walk mode.
    #[error("unknown walk mode `{0}` (expected forward, lateral or rotational)")]
    UnknownMode(String),
    /// A parameter file that is not valid TOML of the 8 parameters (the text names the line).
    #[error("{0}")]
    Toml(String),
}

/// The number of calibrated parameters.
pub const N_PARAMS: usize = 8;

/// Name, meaning, range and default of one calibrated parameter (mm).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParamSpec {
    /// Short name as in the paper (`hf`, ...).
    pub name: &'static str,
    /// What the parameter does.
    pub meaning: &'static str,
    /// Lowest accepted value, mm.
    pub min_mm: f64,
    /// Highest accepted value, mm.
    pub max_mm: f64,
    /// Value of the hand-tuned default set, mm.
    pub default_mm: f64,
}

impl ParamSpec {
    /// Width of the range, mm (R(p_i) in METHOD.md).
    pub fn range_mm(&self) -> f64 {
        self.max_mm - self.min_mm
    }
}

/// The 8 parameters in their canonical order: hf, hb, hdf, hdb, fso, bso, ffo, bfo.
///
/// Ranges are what the simulated leg can reach (upper + lower leg 140 mm, foot 11 mm):
/// heights below 70 mm fold the knee past its useful range, above 125 mm leave no stride.
/// The defaults are a walkable but mediocre hand-tuned set: a low, crouched stance with a
/// shallow foot lift, like the set a team brings before it calibrates.
pub const PARAM_SPECS: [ParamSpec; N_PARAMS] = [
    ParamSpec {
        name: "hf",
        meaning: "front locus height: hip to foot sole in stance",
        min_mm: 70.0,
        max_mm: 125.0,
        default_mm: 88.0,
    },
    ParamSpec {
        name: "hb",
        meaning: "back locus height: hip to foot sole in stance",
        min_mm: 70.0,
        max_mm: 125.0,
        default_mm: 92.0,
    },
    ParamSpec {
        name: "hdf",
        meaning: "front foot lift during swing",
        min_mm: 2.0,
        max_mm: 40.0,
        default_mm: 9.0,
    },
    ParamSpec {
        name: "hdb",
        meaning: "back foot lift during swing",
        min_mm: 2.0,
        max_mm: 40.0,
        default_mm: 9.0,
    },
    ParamSpec {
        name: "fso",
        meaning: "front foot sideways offset, outward from the hip",
        min_mm: -15.0,
        max_mm: 40.0,
        default_mm: 5.0,
    },
    ParamSpec {
        name: "bso",
        meaning: "back foot sideways offset, outward from the hip",
        min_mm: -15.0,
        max_mm: 40.0,
        default_mm: 5.0,
    },
    ParamSpec {
        name: "ffo",
        meaning: "front locus forward offset from the hip",
        min_mm: -40.0,
        max_mm: 50.0,
        default_mm: 5.0,
    },
    ParamSpec {
        name: "bfo",
        meaning: "back locus forward offset from the hip",
        min_mm: -50.0,
        max_mm: 40.0,
        default_mm: -5.0,
    },
];

/// One set of the 8 calibrated walk parameters, in millimeters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WalkParams {
    /// Front locus height, mm.
    pub hf_mm: f64,
    /// Back locus height, mm.
    pub hb_mm: f64,
    /// Front foot lift, mm.
    pub hdf_mm: f64,
    /// Back foot lift, mm.
    pub hdb_mm: f64,
    /// Front sideways offset, mm.
    pub fso_mm: f64,
    /// Back sideways offset, mm.
    pub bso_mm: f64,
    /// Front forward offset, mm.
    pub ffo_mm: f64,
    /// Back forward offset, mm.
    pub bfo_mm: f64,
}

impl Default for WalkParams {
    fn default() -> Self {
        let d = PARAM_SPECS.map(|s| s.default_mm);
        Self::from_array(d)
    }
}

impl WalkParams {
    /// Builds a set from an array in canonical order (hf, hb, hdf, hdb, fso, bso, ffo, bfo).
    pub fn from_array(a: [f64; N_PARAMS]) -> Self {
        Self {
            hf_mm: a[0],
            hb_mm: a[1],
            hdf_mm: a[2],
            hdb_mm: a[3],
            fso_mm: a[4],
            bso_mm: a[5],
            ffo_mm: a[6],
            bfo_mm: a[7],
        }
    }

    /// The set as an array in canonical order.
    pub fn to_array(&self) -> [f64; N_PARAMS] {
        [
            self.hf_mm,
            self.hb_mm,
            self.hdf_mm,
            self.hdb_mm,
            self.fso_mm,
            self.bso_mm,
            self.ffo_mm,
            self.bfo_mm,
        ]
    }

    /// Value of the parameter at canonical index `i`.
    pub fn get(&self, i: usize) -> f64 {
        self.to_array()[i]
    }

    /// Returns a copy with parameter `i` set to `value_mm` (not validated).
    pub fn with(&self, i: usize, value_mm: f64) -> Self {
        let mut a = self.to_array();
        a[i] = value_mm;
        Self::from_array(a)
    }

    /// Sets a parameter by its short name (`hf`, ...), validating the value.
    pub fn set_by_name(&mut self, name: &str, value_mm: f64) -> Result<(), GaitError> {
        let i = PARAM_SPECS
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| GaitError::UnknownParam(name.to_string()))?;
        check_one(&PARAM_SPECS[i], value_mm)?;
        *self = self.with(i, value_mm);
        Ok(())
    }

    /// Checks every parameter against its range; the error names the first one at fault.
    pub fn validate(&self) -> Result<(), GaitError> {
        for (spec, v) in PARAM_SPECS.iter().zip(self.to_array()) {
            check_one(spec, v)?;
        }
        Ok(())
    }

    /// A copy with every parameter clamped into its range.
    pub fn clamped(&self) -> Self {
        let mut a = self.to_array();
        for (v, s) in a.iter_mut().zip(PARAM_SPECS.iter()) {
            *v = v.clamp(s.min_mm, s.max_mm);
        }
        Self::from_array(a)
    }

    /// Parses a parameter set from TOML text (the `[params]`-less flat form written by
    /// [`WalkParams::to_toml`]) and validates it.
    pub fn from_toml_str(text: &str) -> Result<Self, GaitError> {
        let p: WalkParams =
            toml::from_str(text).map_err(|e| GaitError::Toml(describe_toml_error(&e, text)))?;
        p.validate()?;
        Ok(p)
    }

    /// Writes the set as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a struct of f64 always serializes")
    }
}

fn check_one(spec: &ParamSpec, v: f64) -> Result<(), GaitError> {
    if !v.is_finite() {
        return Err(GaitError::NotFinite { name: spec.name });
    }
    if v < spec.min_mm || v > spec.max_mm {
        return Err(GaitError::OutOfRange {
            name: spec.name,
            value: v,
            min: spec.min_mm,
            max: spec.max_mm,
        });
    }
    Ok(())
}

/// Turns a TOML error into one sentence naming the line at fault.
pub fn describe_toml_error(e: &toml::de::Error, text: &str) -> String {
    let msg = e.message().trim().trim_end_matches('.').to_string();
    match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())]
                .bytes()
                .filter(|&b| b == b'\n')
                .count()
                + 1;
            format!("line {line}: {msg}")
        }
        None => msg,
    }
}

impl fmt::Display for WalkParams {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.to_array();
        let parts: Vec<String> = PARAM_SPECS
            .iter()
            .zip(a)
            .map(|(s, v)| format!("{}={:.1}", s.name, v))
            .collect();
        write!(f, "{}", parts.join(" "))
    }
}

/// Constants of the walk engine that calibration does not change.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EngineConstants {
    /// Duration of one full gait cycle (both diagonal pairs step once), s.
    pub step_period_s: f64,
    /// Fraction of the cycle a foot spends on the ground (0.5 = pure trot).
    pub duty_factor: f64,
    /// Longest stance stroke the engine will command, m.
    pub max_stride_m: f64,
    /// Highest forward speed the engine accepts, m/s.
    pub max_forward_mps: f64,
    /// Highest lateral speed the engine accepts, m/s.
    pub max_lateral_mps: f64,
    /// Highest turn rate the engine accepts, rad/s.
    pub max_turn_radps: f64,
    /// Linear acceleration limit of the command ramp, m/s^2.
    pub accel_mps2: f64,
    /// Angular acceleration limit of the command ramp, rad/s^2.
    pub accel_radps2: f64,
}

impl Default for EngineConstants {
    fn default() -> Self {
        Self {
            step_period_s: 0.5,
            duty_factor: 0.55,
            max_stride_m: 0.16,
            max_forward_mps: 0.30,
            max_lateral_mps: 0.20,
            max_turn_radps: 1.5,
            accel_mps2: 0.5,
            accel_radps2: 4.0,
        }
    }
}

/// The three walking modes the calibration handles separately.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WalkMode {
    /// Walking straight ahead; speeds in m/s.
    Forward,
    /// Walking sideways; speeds in m/s.
    Lateral,
    /// Turning in place; speeds in rad/s.
    Rotational,
}

impl WalkMode {
    /// All modes, in display order.
    pub const ALL: [WalkMode; 3] = [WalkMode::Forward, WalkMode::Lateral, WalkMode::Rotational];

    /// Lower-case name used on the command line and in files.
    pub fn name(&self) -> &'static str {
        match self {
            WalkMode::Forward => "forward",
            WalkMode::Lateral => "lateral",
            WalkMode::Rotational => "rotational",
        }
    }

    /// Unit of speeds in this mode.
    pub fn unit(&self) -> &'static str {
        match self {
            WalkMode::Rotational => "rad/s",
            _ => "m/s",
        }
    }

    /// The engine's top speed in this mode (m/s or rad/s).
    pub fn max_speed(&self, c: &EngineConstants) -> f64 {
        match self {
            WalkMode::Forward => c.max_forward_mps,
            WalkMode::Lateral => c.max_lateral_mps,
            WalkMode::Rotational => c.max_turn_radps,
        }
    }
}

impl std::str::FromStr for WalkMode {
    type Err = GaitError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "forward" => Ok(WalkMode::Forward),
            "lateral" => Ok(WalkMode::Lateral),
            "rotational" => Ok(WalkMode::Rotational),
            other => Err(GaitError::UnknownMode(other.to_string())),
        }
    }
}

impl fmt::Display for WalkMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A body-velocity command to the walk engine, in the robot frame (x forward, y left).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyVelocity {
    /// Forward speed, m/s.
    pub forward_mps: f64,
    /// Lateral speed (positive to the left), m/s.
    pub lateral_mps: f64,
    /// Turn rate (positive counter-clockwise seen from above), rad/s.
    pub turn_radps: f64,
}

impl BodyVelocity {
    /// Clamps each component to the engine's limits.
    pub fn clamped(&self, c: &EngineConstants) -> Self {
        Self {
            forward_mps: self
                .forward_mps
                .clamp(-c.max_forward_mps, c.max_forward_mps),
            lateral_mps: self
                .lateral_mps
                .clamp(-c.max_lateral_mps, c.max_lateral_mps),
            turn_radps: self.turn_radps.clamp(-c.max_turn_radps, c.max_turn_radps),
        }
    }

    /// True when every component is zero.
    pub fn is_zero(&self) -> bool {
        self.forward_mps == 0.0 && self.lateral_mps == 0.0 && self.turn_radps == 0.0
    }
}

/// Wraps an angle into (-pi, pi], rad.
pub fn wrap_pi(a: f64) -> f64 {
    let mut x = a % std::f64::consts::TAU;
    if x > std::f64::consts::PI {
        x -= std::f64::consts::TAU;
    } else if x <= -std::f64::consts::PI {
        x += std::f64::consts::TAU;
    }
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_set_is_valid_and_round_trips() {
        let p = WalkParams::default();
        p.validate().unwrap();
        let back = WalkParams::from_toml_str(&p.to_toml()).unwrap();
        assert_eq!(p, back);
    }

    #[test]
    fn out_of_range_names_the_parameter() {
        let mut p = WalkParams::default();
        let e = p.set_by_name("hdb", 99.0).unwrap_err();
        assert!(e.to_string().contains("`hdb`"), "{e}");
        let q = WalkParams {
            fso_mm: -30.0,
            ..WalkParams::default()
        };
        assert!(q.validate().unwrap_err().to_string().contains("`fso`"));
    }

    #[test]
    fn malformed_toml_names_the_line() {
        let text = "hf_mm = 90.0\nhb_mm = 95.0\nhdf_mm = oops\n";
        let e = WalkParams::from_toml_str(text).unwrap_err();
        assert!(e.to_string().starts_with("line 3"), "{e}");
    }
}
