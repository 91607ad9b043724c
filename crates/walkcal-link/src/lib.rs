//! walkcal-link, the robot link: walkcal drives a robot over TCP with JSON lines (docs/robot-link.md).
//!
//! - [`protocol`]: the messages, their parser (never panics on any input) and the handshake.
//! - [`server`]: `walkcal robot serve`, a robot (the simulated one) behind the protocol.
//! - [`check`]: `walkcal robot check`, a robot side's conformance test.
//! - [`client`]: [`client::TcpRobot`], a [`walkcal_core::robot::Robot`] at the other end of a link,
//!   which reconnects and repeats the request in flight when the link fails.

pub mod check;
pub mod client;
pub mod protocol;
pub mod server;

pub use client::{LinkOptions, TcpRobot};
pub use protocol::{ClientMsg, PROTOCOL_VERSION, ServerMsg};

use walkcal_core::robot::{OnLink, Opened, RobotError, RobotOpener, Setup};

/// Opens the robot at the other end of a link (`tcp://HOST:PORT`): one robot, connected afresh
/// for each run and set up as the run asks (its mode's layout, its start, its seed).
pub struct TcpOpener {
    addr: String,
    token: String,
    on_link: OnLink,
}

impl TcpOpener {
    /// The robot at `addr` (`HOST:PORT`), presenting `token`; link failures and recoveries are
    /// told to `on_link` as they happen.
    pub fn new(addr: &str, token: &str, on_link: OnLink) -> Self {
        Self {
            addr: addr.into(),
            token: token.into(),
            on_link,
        }
    }
}

impl RobotOpener for TcpOpener {
    fn open(&self, setup: &Setup) -> Result<Opened, RobotError> {
        let mut opts = LinkOptions::new(&self.token);
        opts.on_link = self.on_link.clone();
        let robot = TcpRobot::connect(&self.addr, opts, setup)?;
        let spacing = robot.mark_spacing();
        Ok((Box::new(robot), spacing))
    }
}
