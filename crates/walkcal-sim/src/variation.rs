//! What makes a real robot never walk the same path twice, and what a real robot costs: the
//! seeded physical variation and the physical costs of the simulated robot.
//!
//! Variation (drawn from the robot's seed, on a random stream of its own, so two seeds walk
//! physically different paths even with the camera out of the loop, and one seed repeats
//! exactly):
//! - **servo position error**: each joint's target is offset by a slowly wandering error
//!   (Ornstein-Uhlenbeck, sd 0.25 degrees, correlation time 50 ms): potentiometer noise and
//!   gear backlash of hobby-class servos are of that order;
//! - **torque ripple**: each motor's torque limit varies step to step by 3 % (sd): the
//!   current ripple of a PWM-driven servo;
//! - **start pose**: the operator sets the robot down a few mm (sd 3 mm in x and y) and about
//!   a degree and a half (sd 0.026 rad) off the intended pose, at the start and after a fall;
//! - **camera timing**: a frame is captured up to a few ms off the 30 Hz clock (sd 1 ms,
//!   clipped at 3 ms) while the vision stamps it on the clock, and 1 % of the frames are
//!   dropped (a busy processor): both are what mark timing sees on a real robot.
//!
//! Costs:
//! - **a fall** costs [`Costs::fall_s`] of robot time (default 20 s): an operator walks over,
//!   picks the robot up, carries it back and sets it down; the clock runs meanwhile;
//! - **battery and temperature**: the torque a servo can give falls with the supply voltage
//!   and as its windings heat up ([`Costs::strength`]), and both evolve over a session, so a
//!   long calibration drifts as a real one does;
//! - **command latency**: a servo acts on the target it was sent [`Costs::latency_s`] ago
//!   (8 ms: a real servo bus and position loop take 8 ms or more; resolved to whole physics
//!   steps);
//! - **torque-speed curve**: a DC servo's available torque falls linearly with its speed,
//!   from its stall torque (1.5 times the rated 1.6 N m limit) to zero at the no-load speed
//!   [`Costs::no_load_speed_radps`] (14 rad/s), so the full 1.6 N m is there up to 4.7 rad/s
//!   and 1.2 N m at the servos' 7 rad/s slew limit.

use rand::SeedableRng;
use rand::rngs::StdRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// Sizes of the seeded physical variation. `Variation::none()` turns it all off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Variation {
    /// Standard deviation of each joint's position error, rad.
    pub servo_position_sd_rad: f64,
    /// Correlation time of the position error, s.
    pub servo_position_tau_s: f64,
    /// Standard deviation of the step-to-step torque ripple, as a fraction of the limit.
    pub torque_ripple_sd: f64,
    /// Standard deviation of the start position in x and in y, m.
    pub start_sd_m: f64,
    /// Standard deviation of the start heading, rad.
    pub start_yaw_sd_rad: f64,
    /// Standard deviation of a frame's capture time about the camera clock, s.
    pub frame_jitter_sd_s: f64,
    /// Probability that a camera frame is dropped.
    pub frame_drop_prob: f64,
}

impl Default for Variation {
    fn default() -> Self {
        Self {
            servo_position_sd_rad: 0.25_f64.to_radians(),
            servo_position_tau_s: 0.05,
            torque_ripple_sd: 0.03,
            start_sd_m: 0.003,
            start_yaw_sd_rad: 0.026,
            frame_jitter_sd_s: 0.001,
            frame_drop_prob: 0.01,
        }
    }
}

impl Variation {
    /// No variation at all: the idealized robot (every seed walks the same physical path).
    pub fn none() -> Self {
        Self {
            servo_position_sd_rad: 0.0,
            servo_position_tau_s: 0.05,
            torque_ripple_sd: 0.0,
            start_sd_m: 0.0,
            start_yaw_sd_rad: 0.0,
            frame_jitter_sd_s: 0.0,
            frame_drop_prob: 0.0,
        }
    }
}

/// The physical costs of the simulated robot. `Costs::none()` is the idealized robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Costs {
    /// Robot time an operator needs to pick up a fallen robot and set it down at its start, s.
    pub fall_s: f64,
    /// Delay between a target being sent and the servo acting on it, s.
    pub latency_s: f64,
    /// Joint speed at which a servo's torque falls to zero, rad/s.
    pub no_load_speed_radps: f64,
    /// A servo's stall torque as a multiple of its rated torque limit.
    pub stall_torque_factor: f64,
    /// Let battery charge and motor temperature weaken the motors.
    pub drift: bool,
}

impl Default for Costs {
    fn default() -> Self {
        Self {
            fall_s: 20.0,
            latency_s: 0.008,
            no_load_speed_radps: 14.0,
            stall_torque_factor: 1.5,
            drift: true,
        }
    }
}

impl Costs {
    /// No costs: a fall costs only the time to settle, commands act at once, torque is the
    /// same at any speed and never drifts.
    pub fn none() -> Self {
        Self {
            fall_s: 0.0,
            latency_s: 0.0,
            no_load_speed_radps: f64::INFINITY,
            stall_torque_factor: 1.0,
            drift: false,
        }
    }

    /// The fraction of its rated torque a servo gives at battery charge `battery_frac` (0..1)
    /// and winding temperature `temperature_c`.
    ///
    /// The torque of a DC servo follows its supply voltage: a two-cell lithium pack falls
    /// steadily over most of its charge and then drops quickly, so the strength is 1.0 full,
    /// 0.94 at half charge, 0.86 at 10 % and 0.80 empty. Copper's resistance rises by 0.39 % per degree, so the stall current and the
    /// torque fall by about 0.4 % per degree above 30 C (0.93 at 48 C, the temperature a
    /// long walking session settles at).
    pub fn strength(&self, battery_frac: f64, temperature_c: f64) -> f64 {
        if !self.drift {
            return 1.0;
        }
        let spent = (1.0 - battery_frac).clamp(0.0, 1.0);
        let battery = 1.0 - 0.12 * spent - 0.08 * spent.powi(8);
        let thermal = 1.0 - 0.004 * (temperature_c - 30.0).max(0.0);
        battery * thermal
    }

    /// The fraction of the rated torque limit available at joint speed `speed_radps`: the
    /// torque-speed line of a DC motor, from the stall torque at rest to zero at the no-load
    /// speed, capped at the rated limit and never below 10 % of it.
    pub(crate) fn speed_factor(&self, speed_radps: f64) -> f64 {
        let line = self.stall_torque_factor * (1.0 - speed_radps.abs() / self.no_load_speed_radps);
        line.clamp(0.1, 1.0)
    }
}

/// The random state of a robot's physical variation: its own stream, derived from the seed.
#[derive(Debug)]
pub(crate) struct VariationState {
    sizes: Variation,
    rng: StdRng,
    /// The current position error of each joint, rad.
    position_error_rad: [[f64; 3]; 4],
}

impl VariationState {
    /// The variation of a robot with this seed.
    pub fn new(sizes: Variation, seed: u64) -> Self {
        // A stream apart from the camera's (which is seeded with `seed` itself).
        let rng = StdRng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
        Self {
            sizes,
            rng,
            position_error_rad: [[0.0; 3]; 4],
        }
    }

    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// The start pose offset of a placement: (dx, dy, dyaw), m and rad.
    pub(crate) fn start_offset(&mut self) -> (f64, f64, f64) {
        if self.sizes.start_sd_m == 0.0 && self.sizes.start_yaw_sd_rad == 0.0 {
            return (0.0, 0.0, 0.0);
        }
        let (a, b, c) = (self.normal(), self.normal(), self.normal());
        (
            a * self.sizes.start_sd_m,
            b * self.sizes.start_sd_m,
            c * self.sizes.start_yaw_sd_rad,
        )
    }

    /// Advances the joints' position errors by `dt_s` and returns them, rad.
    pub(crate) fn position_errors(&mut self, dt_s: f64) -> [[f64; 3]; 4] {
        let sd = self.sizes.servo_position_sd_rad;
        if sd == 0.0 {
            return self.position_error_rad;
        }
        let a = (-dt_s / self.sizes.servo_position_tau_s.max(1e-6)).exp();
        let kick = sd * (1.0 - a * a).sqrt();
        for l in 0..4 {
            for k in 0..3 {
                let n = self.normal();
                self.position_error_rad[l][k] = a * self.position_error_rad[l][k] + kick * n;
            }
        }
        self.position_error_rad
    }

    /// This step's torque ripple factor of each joint.
    pub(crate) fn torque_ripple(&mut self) -> [[f64; 3]; 4] {
        let sd = self.sizes.torque_ripple_sd;
        let mut out = [[1.0; 3]; 4];
        if sd == 0.0 {
            return out;
        }
        for leg in &mut out {
            for f in leg.iter_mut() {
                *f = (1.0 + sd * self.normal()).max(0.0);
            }
        }
        out
    }

    /// The next frame's capture offset from the camera clock, s, or `None` if it is dropped.
    pub fn frame(&mut self) -> Option<f64> {
        use rand::RngExt;
        let drop = self.sizes.frame_drop_prob;
        if drop > 0.0 && self.rng.random_bool(drop.clamp(0.0, 1.0)) {
            return None;
        }
        let sd = self.sizes.frame_jitter_sd_s;
        if sd == 0.0 {
            return Some(0.0);
        }
        Some((sd * self.normal()).clamp(-3.0 * sd, 3.0 * sd))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strength_is_full_when_fresh_and_falls_with_use() {
        let c = Costs::default();
        assert_eq!(c.strength(1.0, 30.0), 1.0);
        assert!((c.strength(0.5, 30.0) - 0.94).abs() < 0.01);
        assert!(c.strength(0.0, 30.0) < 0.81);
        assert!((c.strength(1.0, 48.0) - 0.928).abs() < 1e-9);
        assert_eq!(Costs::none().strength(0.0, 70.0), 1.0);
    }

    #[test]
    fn position_error_has_its_stated_spread() {
        let mut v = VariationState::new(Variation::default(), 3);
        let n = 40_000;
        let mut sum2 = 0.0;
        for _ in 0..n {
            let e = v.position_errors(0.0025);
            sum2 += e[1][2] * e[1][2];
        }
        let sd = (sum2 / n as f64).sqrt();
        let want = Variation::default().servo_position_sd_rad;
        assert!((sd / want - 1.0).abs() < 0.15, "sd {sd} vs {want}");
    }
}
