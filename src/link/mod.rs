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
