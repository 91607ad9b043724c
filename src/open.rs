//! The one place that turns a `--robot` spec into robots: `sim` or `sim:VARIANT` (the simulated
//! robot or a variant of it, `robot::sim::variant`) or `tcp://HOST:PORT` (a robot link, its
//! token from `--token` or the environment variable `WALKCAL_TOKEN`). Every command and the
//! terminal UI take their robots from here.

use std::sync::Arc;
use walkcal_core::robot::{OnLink, Opened, Opening, RobotOpener, Setup};
use walkcal_core::venue::surface::Surface;
use walkcal_link::TcpOpener;
use walkcal_sim::SimOpener;
use walkcal_sim::variant::{Variant, VariantError};

/// Why the robot a `--robot` option names could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    /// Neither `sim` nor `tcp://HOST:PORT`.
    #[error("--robot {0} is neither sim nor tcp://HOST:PORT")]
    NotARobot(String),
    /// A link without a token.
    #[error("--robot {0} needs the robot's token: give --token or set WALKCAL_TOKEN")]
    NoToken(String),
    /// The link could not be opened, or the robot could not be set up.
    #[error("--robot {0}: {1}")]
    Robot(String, walkcal_core::robot::RobotError),
    /// The simulated robot's variant is unknown or its file is bad.
    #[error("--robot {0}: {1}")]
    Variant(String, VariantError),
}

/// The opener of the robots `spec` names on `surface`; link news go to `on_link`.
pub fn opener(
    spec: &str,
    token: Option<&str>,
    surface: &Surface,
    on_link: OnLink,
) -> Result<Box<dyn RobotOpener>, OpenError> {
    if let Some(variant) = Variant::from_robot_spec(spec) {
        let variant = variant.map_err(|e| OpenError::Variant(spec.to_string(), e))?;
        return Ok(Box::new(SimOpener {
            surface: surface.clone(),
            variant,
        }));
    }
    let Some(addr) = spec.strip_prefix("tcp://") else {
        return Err(OpenError::NotARobot(spec.into()));
    };
    let token = match token {
        Some(t) => t.to_string(),
        None => std::env::var("WALKCAL_TOKEN").map_err(|_| OpenError::NoToken(spec.into()))?,
    };
    Ok(Box::new(TcpOpener::new(addr, &token, on_link)))
}

/// The robot `spec` names, set up as `setup` says; link news go to stderr.
pub fn open(
    spec: &str,
    token: Option<&str>,
    surface: &Surface,
    setup: &Setup,
) -> Result<Opened, OpenError> {
    opener(spec, token, surface, stderr_news())?
        .open(setup)
        .map_err(|e| OpenError::Robot(spec.into(), e))
}

/// Link news for a command: one line on stderr each.
pub fn stderr_news() -> OnLink {
    Arc::new(|m: &str| eprintln!("walkcal: robot link: {m}"))
}

/// The openers the terminal UI asks for, with the link's token bound in.
pub fn opening(token: Option<String>) -> Opening {
    Arc::new(move |spec: &str, surface: &Surface, on_link: OnLink| {
        opener(spec, token.as_deref(), surface, on_link).map_err(|e| e.to_string())
    })
}
