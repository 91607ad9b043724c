//! The messages of the robot link, one JSON object per line, tagged by `type`.
//!
//! Every request from the client carries an `id`; the robot answers it with `ok` or `error`
//! carrying the same id. A robot answers a request whose id it has answered already with the
//! same answer, without doing it again: the client repeats a request in flight after a link
//! failure, and must not have it done twice.

use serde::{Deserialize, Serialize};
use walkcal_core::gait::{PARAM_SPECS, WalkMode, WalkParams};
use walkcal_core::robot::{GroundTruth, RobotError, RobotEvent, WalkCommand};

/// Version of the protocol; a robot refuses a client of another version.
pub const PROTOCOL_VERSION: u32 = 1;

/// Longest line either side accepts, bytes (a longer one is an error, not a memory hog).
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// A parameter's range as a robot declares it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParamRange {
    /// Short name (`hf`, ...).
    pub name: String,
    /// Lowest accepted value, mm.
    pub min_mm: f64,
    /// Highest accepted value, mm.
    pub max_mm: f64,
}

/// What a robot declares in the handshake.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Capabilities {
    /// Walk modes it can do.
    pub modes: Vec<WalkMode>,
    /// The parameters and the ranges it accepts, in canonical order.
    pub param_ranges: Vec<ParamRange>,
    /// Robot time advances only on `advance` requests (a simulator); otherwise it runs by
    /// itself and `advance` waits for it.
    pub stepped: bool,
    /// The robot reports ground truth (a simulator).
    pub ground_truth: bool,
    /// The fastest it walks each mode, in the mode's unit (m/s, rad/s for rotational): a
    /// `follow_line` speed must lie in 0..=that, a `velocity` component within +-that
    /// (error code `out_of_range` otherwise). A robot that declares none: no limit.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub speed_limits: Vec<SpeedLimit>,
    /// The longest `advance` it takes, s (`out_of_range` past it; 60 when not declared).
    #[serde(default = "default_max_dt_s")]
    pub max_dt_s: f64,
    /// It swaps a run-down battery for a charged one on `swap_battery` (a simulator, whose
    /// operator does it at once). A robot that does not declare it (false) has its operator
    /// asked instead.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub battery_swap: bool,
}

/// The longest `advance` of a robot that declares none, s.
pub const DEFAULT_MAX_DT_S: f64 = 60.0;

fn default_max_dt_s() -> f64 {
    DEFAULT_MAX_DT_S
}

/// The fastest a robot walks one mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedLimit {
    /// The mode.
    pub mode: WalkMode,
    /// Its top speed, in the mode's unit (m/s, rad/s for rotational).
    pub max: f64,
}

impl Capabilities {
    /// The ranges of the walk engine ([`PARAM_SPECS`]).
    pub fn param_ranges_of_engine() -> Vec<ParamRange> {
        PARAM_SPECS
            .iter()
            .map(|s| ParamRange {
                name: s.name.into(),
                min_mm: s.min_mm,
                max_mm: s.max_mm,
            })
            .collect()
    }

    /// The speed limits of the walk engine, per mode.
    pub fn speed_limits_of_engine() -> Vec<SpeedLimit> {
        let c = walkcal_core::gait::EngineConstants::default();
        WalkMode::ALL
            .iter()
            .map(|m| SpeedLimit {
                mode: *m,
                max: m.max_speed(&c),
            })
            .collect()
    }

    /// The declared top speed of `mode` (infinite when none is declared).
    pub fn max_speed(&self, mode: WalkMode) -> f64 {
        self.speed_limits
            .iter()
            .find(|l| l.mode == mode)
            .map_or(f64::INFINITY, |l| l.max)
    }

    /// Why `command` is outside the declared limits, if it is.
    pub fn check_walk(&self, command: &WalkCommand) -> Option<String> {
        match command {
            WalkCommand::FollowLine { mode, speed } => {
                let max = self.max_speed(*mode);
                (!(speed.is_finite() && (0.0..=max).contains(speed))).then(|| {
                    format!("follow_line speed {speed} is outside 0..={max} for {mode} walking")
                })
            }
            WalkCommand::Velocity(v) => [
                ("forward_mps", v.forward_mps, WalkMode::Forward),
                ("lateral_mps", v.lateral_mps, WalkMode::Lateral),
                ("turn_radps", v.turn_radps, WalkMode::Rotational),
            ]
            .into_iter()
            .find_map(|(name, x, mode)| {
                let max = self.max_speed(mode);
                (!(x.is_finite() && x.abs() <= max))
                    .then(|| format!("velocity {name} {x} is outside -{max}..={max}"))
            }),
        }
    }

    /// `command` clamped into the declared limits.
    pub fn clamp_walk(&self, command: WalkCommand) -> WalkCommand {
        let lim = |x: f64, m: WalkMode| {
            let max = self.max_speed(m);
            if x.is_finite() {
                x.clamp(-max, max)
            } else {
                0.0
            }
        };
        match command {
            WalkCommand::FollowLine { mode, speed } => WalkCommand::FollowLine {
                mode,
                speed: lim(speed, mode).max(0.0),
            },
            WalkCommand::Velocity(v) => WalkCommand::Velocity(walkcal_core::gait::BodyVelocity {
                forward_mps: lim(v.forward_mps, WalkMode::Forward),
                lateral_mps: lim(v.lateral_mps, WalkMode::Lateral),
                turn_radps: lim(v.turn_radps, WalkMode::Rotational),
            }),
        }
    }

    /// `params` clamped into the declared ranges (parameters the robot does not declare
    /// are left as they are).
    pub fn clamp(&self, params: &WalkParams) -> WalkParams {
        let mut a = params.to_array();
        for (i, spec) in PARAM_SPECS.iter().enumerate() {
            if let Some(r) = self.param_ranges.iter().find(|r| r.name == spec.name)
                && r.min_mm <= r.max_mm
            {
                a[i] = a[i].clamp(r.min_mm, r.max_mm);
            }
        }
        WalkParams::from_array(a)
    }
}

/// Client to robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ClientMsg {
    /// Opens (or re-opens) a session; must be the first message.
    Hello {
        /// [`PROTOCOL_VERSION`].
        protocol: u32,
        /// The shared token.
        token: String,
        /// The client's session name: the same across reconnects of one run.
        session: String,
        /// Who the client is (free text).
        client: String,
    },
    /// The robot stands at the calibration layout of `mode` (a simulator lays it out and
    /// puts the robot at its start).
    Setup {
        /// Request id.
        id: u64,
        /// Walk mode whose layout is used.
        mode: WalkMode,
        /// Where the robot should stand (x m, y m, heading rad): a simulator puts it there,
        /// a real robot's operator does.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        start: Option<[f64; 3]>,
        /// A simulator's seed for this run (real robots ignore it).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        seed: Option<u64>,
    },
    /// Sends a walk parameter set.
    SetParams {
        /// Request id.
        id: u64,
        /// The set.
        params: WalkParams,
    },
    /// Starts or changes a walk.
    Walk {
        /// Request id.
        id: u64,
        /// The walk.
        command: WalkCommand,
    },
    /// Stop and stand.
    Stop {
        /// Request id.
        id: u64,
    },
    /// Emergency stop.
    Estop {
        /// Request id.
        id: u64,
    },
    /// Get up after a fall and stand at the start.
    GetUp {
        /// Request id.
        id: u64,
    },
    /// Swap the battery for a charged one and stand at the start (a robot that declared
    /// `battery_swap`).
    SwapBattery {
        /// Request id.
        id: u64,
    },
    /// Let `dt_s` of robot time pass and report its events.
    Advance {
        /// Request id.
        id: u64,
        /// Robot seconds.
        dt_s: f64,
    },
    /// Heartbeat from the client; answered with `pong`.
    Ping {
        /// Request id.
        id: u64,
    },
}

impl ClientMsg {
    /// The request id (None for `hello`).
    pub fn id(&self) -> Option<u64> {
        match self {
            ClientMsg::Hello { .. } => None,
            ClientMsg::Setup { id, .. }
            | ClientMsg::SetParams { id, .. }
            | ClientMsg::Walk { id, .. }
            | ClientMsg::Stop { id }
            | ClientMsg::Estop { id }
            | ClientMsg::GetUp { id }
            | ClientMsg::SwapBattery { id }
            | ClientMsg::Advance { id, .. }
            | ClientMsg::Ping { id } => Some(*id),
        }
    }
}

/// Robot to client.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum ServerMsg {
    /// The handshake's answer.
    Welcome {
        /// [`PROTOCOL_VERSION`].
        protocol: u32,
        /// The robot's id (written into profiles).
        robot_id: String,
        /// What it can do.
        capabilities: Capabilities,
    },
    /// A request done.
    Ok {
        /// The request's id.
        id: u64,
        /// Robot time after it, s.
        t_s: f64,
        /// Events since the last answer, stamped with robot time (for `advance`).
        #[serde(default, skip_serializing_if = "Vec::is_empty")]
        events: Vec<RobotEvent>,
        /// Ground truth after it (simulators).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        truth: Option<GroundTruth>,
        /// Mark spacing of the layout, m or rad (for `setup`).
        #[serde(default, skip_serializing_if = "Option::is_none")]
        mark_spacing: Option<f64>,
    },
    /// A request refused or failed, or a message not understood (`id` null).
    Error {
        /// The request's id, if it could be read.
        id: Option<u64>,
        /// `bad_token`, `bad_version`, `malformed`, `unexpected`, `robot`.
        code: String,
        /// One sentence.
        message: String,
        /// The robot's error, for `robot`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        robot_error: Option<RobotError>,
    },
    /// The robot is alive: sent every half second while a client is connected.
    Heartbeat {
        /// Robot time, s.
        t_s: f64,
    },
    /// Answer to `ping`.
    Pong {
        /// The ping's id.
        id: u64,
        /// Robot time, s.
        t_s: f64,
    },
}

/// Why a line is not a message.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProtocolError {
    /// Longer than [`MAX_LINE_BYTES`].
    #[error("line of {0} bytes is longer than the limit")]
    TooLong(usize),
    /// Not UTF-8 JSON of a known message.
    #[error("malformed message: {0}")]
    Malformed(String),
}

fn parse<T: for<'de> Deserialize<'de>>(line: &[u8]) -> Result<T, ProtocolError> {
    if line.len() > MAX_LINE_BYTES {
        return Err(ProtocolError::TooLong(line.len()));
    }
    let text = std::str::from_utf8(line).map_err(|e| ProtocolError::Malformed(e.to_string()))?;
    serde_json::from_str(text.trim()).map_err(|e| ProtocolError::Malformed(e.to_string()))
}

/// Parses one line from a client.
pub fn parse_client(line: &[u8]) -> Result<ClientMsg, ProtocolError> {
    // A number out of range is the robot's to refuse (`out_of_range`), not malformed.
    parse(line)
}

/// Parses one line from a robot.
pub fn parse_server(line: &[u8]) -> Result<ServerMsg, ProtocolError> {
    parse(line)
}

/// One message as a line (with its newline).
pub fn to_line<T: Serialize>(msg: &T) -> String {
    let mut s = serde_json::to_string(msg).unwrap_or_else(|_| "{}".into());
    s.push('\n');
    s
}

/// The id a malformed line probably carried, for the error answer (best effort).
pub(crate) fn guess_id(line: &[u8]) -> Option<u64> {
    let v: serde_json::Value = serde_json::from_slice(line).ok()?;
    v.get("id")?.as_u64()
}
