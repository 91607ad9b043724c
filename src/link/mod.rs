//! The robot link: walkcal drives a robot over TCP with JSON lines (docs/robot-link.md).
//!
//! - [`protocol`]: the messages, their parser (never panics on any input) and the handshake.
//! - [`server`]: `walkcal robot serve`, the simulated robot behind the protocol.
//! - [`client`]: [`client::TcpRobot`], a [`crate::robot::Robot`] at the other end of a link,
//!   which reconnects and repeats the request in flight when the link fails.

pub mod client;
pub mod protocol;
pub mod server;

pub use client::{LinkOptions, TcpRobot};
pub use protocol::{ClientMsg, PROTOCOL_VERSION, ServerMsg};

use crate::gait::WalkMode;
use crate::robot::Robot;
use crate::robot::sim::surface::Surface;
use std::sync::Arc;

/// Why the robot a `--robot` option names could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Neither `sim` nor `tcp://HOST:PORT`.
    #[error("--robot {0} is neither sim nor tcp://HOST:PORT")]
    NotARobot(String),
    /// A link without a token.
    #[error("--robot {0} needs the robot's token: give --token or set WALKCAL_TOKEN")]
    NoToken(String),
    /// The link could not be opened.
    #[error("--robot {0}: {1}")]
    Link(String, crate::robot::RobotError),
    /// The simulated robot's variant is unknown or its file is bad.
    #[error("--robot {0}: {1}")]
    Variant(String, crate::robot::sim::variant::VariantError),
}

/// The robot `spec` names, set up at the layout of `mode`, and the layout's mark spacing:
/// `sim` or `sim:VARIANT` (the simulated robot, or a variant of it, on `surface` with `seed`;
/// see `robot::sim::variant`) or `tcp://HOST:PORT` (a robot link;
/// the token from `token` or the environment variable `WALKCAL_TOKEN`). Link failures and
/// recoveries are told to `on_link` as they happen.
pub fn open_robot(
    spec: &str,
    token: Option<&str>,
    surface: &Surface,
    mode: WalkMode,
    seed: u64,
    on_link: Arc<dyn Fn(&str) + Send + Sync>,
) -> Result<(Box<dyn Robot + Send>, f64), OpenError> {
    if let Some(variant) = crate::robot::sim::variant::Variant::from_robot_spec(spec) {
        let variant = variant.map_err(|e| OpenError::Variant(spec.to_string(), e))?;
        let cfg = crate::robot::sim::SimConfig::for_mode(surface.clone(), mode, seed)
            .with_variant(&variant);
        let spacing = cfg.layout.mark_spacing();
        return Ok((Box::new(crate::robot::sim::SimRobot::new(cfg)), spacing));
    }
    let robot = connect_tcp(spec, token, mode, on_link)?;
    let spacing = robot.mark_spacing();
    Ok((Box::new(robot), spacing))
}

/// The robot link `spec` (`tcp://HOST:PORT`) names, set up at the layout of `mode`; the token
/// from `token` or `WALKCAL_TOKEN`.
pub fn connect_tcp(
    spec: &str,
    token: Option<&str>,
    mode: WalkMode,
    on_link: Arc<dyn Fn(&str) + Send + Sync>,
) -> Result<TcpRobot, OpenError> {
    let Some(addr) = spec.strip_prefix("tcp://") else {
        return Err(OpenError::NotARobot(spec.into()));
    };
    let token = match token {
        Some(t) => t.to_string(),
        None => std::env::var("WALKCAL_TOKEN").map_err(|_| OpenError::NoToken(spec.into()))?,
    };
    let mut opts = LinkOptions::new(&token);
    opts.on_link = on_link;
    TcpRobot::connect(addr, opts, mode).map_err(|e| OpenError::Link(spec.into(), e))
}
