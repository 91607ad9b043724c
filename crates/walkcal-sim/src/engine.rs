//! The walk engine: a trot in which each foot follows a locus in its hip frame, shaped by the
//! 8 walk parameters and the body-velocity command, and the analytic 3-joint inverse kinematics
//! of one leg (rotator, abductor, knee).
//!
//! Frames: robot frame x forward, y left, z up, origin at the trunk center. A hip frame is the
//! robot frame translated to that leg's hip. Joint angles follow the right-hand rule about the
//! joint axis: rotator and knee about +y, abductor about +x.

use walkcal_core::gait::{BodyVelocity, EngineConstants, WalkParams};

/// The four legs, in the order used everywhere in the simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Leg {
    /// Front left.
    FrontLeft,
    /// Front right.
    FrontRight,
    /// Rear left.
    RearLeft,
    /// Rear right.
    RearRight,
}

impl Leg {
    /// All legs in canonical order.
    pub const ALL: [Leg; 4] = [
        Leg::FrontLeft,
        Leg::FrontRight,
        Leg::RearLeft,
        Leg::RearRight,
    ];

    /// True for the two front legs.
    pub(crate) fn is_front(self) -> bool {
        matches!(self, Leg::FrontLeft | Leg::FrontRight)
    }

    /// +1 for left legs, -1 for right legs.
    pub fn side(self) -> f64 {
        match self {
            Leg::FrontLeft | Leg::RearLeft => 1.0,
            _ => -1.0,
        }
    }

    /// Phase offset in the gait cycle: diagonal pairs step together.
    pub(crate) fn phase_offset(self) -> f64 {
        match self {
            Leg::FrontLeft | Leg::RearRight => 0.0,
            _ => 0.5,
        }
    }
}

/// Fixed geometry of the simulated robot (AIBO ERS-7-like), meters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Hip x position of the front legs (rear legs at minus this), m.
    pub hip_x_m: f64,
    /// Hip |y| position, m.
    pub hip_y_m: f64,
    /// Hip z position relative to the trunk center, m.
    pub hip_z_m: f64,
    /// Upper leg length (hip to knee), m.
    pub upper_m: f64,
    /// Lower leg length (knee to foot center), m.
    pub lower_m: f64,
    /// Foot sphere radius, m.
    pub foot_radius_m: f64,
}

impl Default for Geometry {
    fn default() -> Self {
        Self {
            hip_x_m: 0.065,
            hip_y_m: 0.055,
            hip_z_m: -0.015,
            upper_m: 0.069,
            lower_m: 0.071,
            foot_radius_m: 0.011,
        }
    }
}

impl Geometry {
    /// Hip position of `leg` in the robot frame, m.
    pub fn hip(&self, leg: Leg) -> [f64; 3] {
        let x = if leg.is_front() {
            self.hip_x_m
        } else {
            -self.hip_x_m
        };
        [x, leg.side() * self.hip_y_m, self.hip_z_m]
    }

    /// Knee sign: front knees bend like elbows (backwards), rear knees forwards.
    pub(crate) fn knee_sign(&self, leg: Leg) -> f64 {
        if leg.is_front() { -1.0 } else { 1.0 }
    }

    /// Analytic inverse kinematics: joint angles (rotator, abductor, knee) that put the foot
    /// center at `p` in the hip frame. Unreachable targets are pulled onto the workspace
    /// boundary, as a real engine clips them; the second value is true when that happened.
    pub(crate) fn inverse_kinematics(&self, leg: Leg, p: [f64; 3]) -> ([f64; 3], bool) {
        let (l1, l2) = (self.upper_m, self.lower_m);
        let mut p = p;
        let mut clipped = false;
        let reach_max = (l1 + l2) * 0.995;
        let reach_min = (l1 - l2).abs() + 0.02;
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        if r > reach_max || r < reach_min {
            let target = r.clamp(reach_min, reach_max);
            let s = if r > 1e-9 { target / r } else { 0.0 };
            p = [p[0] * s, p[1] * s, p[2] * s];
            clipped = true;
        }
        let r2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
        let cos_q3 = ((r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
        let q3 = self.knee_sign(leg) * cos_q3.acos();
        // Leg vector in the abductor frame: (a, 0, c).
        let a = -l2 * q3.sin();
        let c = -l1 - l2 * q3.cos();
        // Abduction: p_y = -c sin(q2).
        let mut s2 = p[1] / (-c);
        if s2.abs() > 1.0 {
            s2 = s2.signum();
            clipped = true;
        }
        let q2 = s2.asin();
        let m = c * q2.cos();
        let q1 = wrap_pi(p[0].atan2(p[2]) - a.atan2(m));
        ([q1, q2, q3], clipped)
    }

    /// Forward kinematics: foot center in the hip frame for joint angles `q`.
    pub fn forward_kinematics(&self, q: [f64; 3]) -> [f64; 3] {
        let (l1, l2) = (self.upper_m, self.lower_m);
        let a = -l2 * q[2].sin();
        let c = -l1 - l2 * q[2].cos();
        // R_x(q2) * (a, 0, c)
        let (y, z) = (-c * q[1].sin(), c * q[1].cos());
        // R_y(q1) * (a, y, z)
        let (s1, c1) = q[0].sin_cos();
        [a * c1 + z * s1, y, -a * s1 + z * c1]
    }
}

pub use walkcal_core::gait::wrap_pi;

/// Hip-to-sole height of the crouch the engine takes to catch a stumble, mm (the default
/// stance stands at 88 mm in front and 92 mm behind).
pub const CATCH_HEIGHT_MM: f64 = 80.0;

/// The trot engine: keeps the gait phase and the ramped command, and produces joint targets.
#[derive(Debug, Clone)]
pub struct WalkEngine {
    /// Engine constants.
    pub constants: EngineConstants,
    /// Robot geometry.
    pub geometry: Geometry,
    params: WalkParams,
    phase: f64,
    target: BodyVelocity,
    current: BodyVelocity,
    walking: bool,
    /// While standing after a stumble: the stance it stands in instead of its set's (a
    /// crouch, the robot's safest), until it is told to walk again.
    safe_stance: Option<WalkParams>,
    /// Number of IK targets clipped since creation (a sign that the set over-reaches).
    pub clipped_count: u64,
}

impl WalkEngine {
    /// A standing engine with the given parameters.
    pub fn new(constants: EngineConstants, geometry: Geometry, params: WalkParams) -> Self {
        Self {
            constants,
            geometry,
            params,
            phase: 0.0,
            target: BodyVelocity::default(),
            current: BodyVelocity::default(),
            walking: false,
            safe_stance: None,
            clipped_count: 0,
        }
    }

    /// Replaces the walk parameters (takes effect at once, as on a real engine).
    pub fn set_params(&mut self, params: WalkParams) {
        self.params = params;
    }

    /// The parameters in use.
    pub fn params(&self) -> &WalkParams {
        &self.params
    }

    /// Sets the commanded body velocity (clamped to the engine limits). A zero command keeps
    /// the trot going in place; use [`WalkEngine::stand`] to stop stepping.
    pub fn command(&mut self, v: BodyVelocity) {
        self.target = v.clamped(&self.constants);
        self.walking = true;
        self.safe_stance = None;
    }

    /// Catches a stumble: stops stepping at once (no ramp down) and crouches in the default
    /// set's stance lowered to [`CATCH_HEIGHT_MM`], whatever the set in use, until the next
    /// command: a set whose own stance tipped the robot would tip it again if it stood in it,
    /// and a lower trunk tips less. (Measured over 116 sets that fell or tipped in
    /// calibrations, 95 of which set the guard off at 0.35 rad: standing in the set's own
    /// stance after ramping down, 21 of the 95 fell or came to rest tipped on the trunk; in
    /// the default stance, 11; crouched at 80 mm, 1.)
    pub fn catch(&mut self) {
        self.reset_standing();
        self.safe_stance = Some(WalkParams {
            hf_mm: CATCH_HEIGHT_MM,
            hb_mm: CATCH_HEIGHT_MM,
            ..WalkParams::default()
        });
    }

    /// Stops stepping: the command ramps to zero and the feet settle into the stance pose.
    pub fn stand(&mut self) {
        self.target = BodyVelocity::default();
        self.walking = false;
    }

    /// Stands at once, as after a stand-up routine: no command, no ramp still running down,
    /// the gait phase back at its start. A robot put back on its feet after a fall does not
    /// resume the stride it fell in.
    pub(crate) fn reset_standing(&mut self) {
        self.stand();
        self.current = BodyVelocity::default();
        self.phase = 0.0;
    }

    /// The ramped command the engine is executing now.
    pub fn current_command(&self) -> BodyVelocity {
        self.current
    }

    /// Gait phase in [0, 1).
    pub fn phase(&self) -> f64 {
        self.phase
    }

    /// Advances the engine by `dt_s` and returns joint targets (rotator, abductor, knee) per leg.
    pub fn step(&mut self, dt_s: f64) -> [[f64; 3]; 4] {
        let c = self.constants;
        ramp(
            &mut self.current.forward_mps,
            self.target.forward_mps,
            c.accel_mps2 * dt_s,
        );
        ramp(
            &mut self.current.lateral_mps,
            self.target.lateral_mps,
            c.accel_mps2 * dt_s,
        );
        ramp(
            &mut self.current.turn_radps,
            self.target.turn_radps,
            c.accel_radps2 * dt_s,
        );
        // Standing (no command, ramp at zero) freezes the phase: with no stroke and no lift
        // every foot target is the neutral stance point, whatever the phase.
        if self.walking || !self.current.is_zero() {
            self.phase = (self.phase + dt_s / c.step_period_s).fract();
        }
        let mut out = [[0.0; 3]; 4];
        for (i, leg) in Leg::ALL.iter().enumerate() {
            let p = self.foot_target(*leg);
            let (q, clipped) = self.geometry.inverse_kinematics(*leg, p);
            if clipped {
                self.clipped_count += 1;
            }
            out[i] = q;
        }
        out
    }

    /// The foot-center target of `leg` in its hip frame for the current phase and command.
    pub(crate) fn foot_target(&self, leg: Leg) -> [f64; 3] {
        let p = self.safe_stance.as_ref().unwrap_or(&self.params);
        let g = &self.geometry;
        let c = &self.constants;
        let front = leg.is_front();
        let (h_mm, lift_mm, side_mm, fwd_mm) = if front {
            (p.hf_mm, p.hdf_mm, p.fso_mm, p.ffo_mm)
        } else {
            (p.hb_mm, p.hdb_mm, p.bso_mm, p.bfo_mm)
        };
        // Locus height is measured hip-to-sole; the target is the foot center.
        let z0 = -(h_mm / 1000.0) + g.foot_radius_m;
        let x0 = fwd_mm / 1000.0;
        let y0 = leg.side() * side_mm / 1000.0;
        let hip = g.hip(leg);
        // Neutral foot position in the robot frame, used for the turning stride.
        let fx = hip[0] + x0;
        let fy = hip[1] + y0;
        let v = self.current;
        let stance_s = c.step_period_s * c.duty_factor;
        // Ground velocity relative to the body at the foot is -(v + w x r); the stance stroke
        // moves the foot by that over the stance.
        let mut sx = (v.forward_mps - v.turn_radps * fy) * stance_s;
        let mut sy = (v.lateral_mps + v.turn_radps * fx) * stance_s;
        let s = (sx * sx + sy * sy).sqrt();
        if s > c.max_stride_m {
            sx *= c.max_stride_m / s;
            sy *= c.max_stride_m / s;
        }
        let stepping = self.walking || !self.current.is_zero();
        let ph = (self.phase + leg.phase_offset()).fract();
        let d = c.duty_factor;
        let (u, dz) = if ph < d {
            // Stance: from +s/2 to -s/2.
            (0.5 - ph / d, 0.0)
        } else {
            // Swing: cycloid forward, half-sine lift.
            let t = (ph - d) / (1.0 - d);
            let u = -0.5 + (t - (std::f64::consts::TAU * t).sin() / std::f64::consts::TAU);
            let lift = if stepping { lift_mm / 1000.0 } else { 0.0 };
            (u, lift * (std::f64::consts::PI * t).sin())
        };
        [x0 + u * sx, y0 + u * sy, z0 + dz]
    }
}

fn ramp(x: &mut f64, target: f64, max_step: f64) {
    let d = target - *x;
    if d.abs() <= max_step {
        *x = target;
    } else {
        *x += max_step * d.signum();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reset_engine_stands_in_its_stance_at_once() {
        // After a fall the stand-up routine starts from a fresh stance: the stride the robot
        // fell in must not go on (a plain stand() lets the command ramp down over steps).
        let g = Geometry::default();
        let p = WalkParams::default();
        let fresh = WalkEngine::new(EngineConstants::default(), g, p);
        let mut e = WalkEngine::new(EngineConstants::default(), g, p);
        e.command(BodyVelocity {
            forward_mps: 0.3,
            ..Default::default()
        });
        for _ in 0..400 {
            e.step(1.0 / 400.0);
        }
        e.stand();
        e.step(1.0 / 400.0);
        let striding = Leg::ALL
            .iter()
            .any(|l| e.foot_target(*l) != fresh.foot_target(*l));
        assert!(
            striding,
            "stand() ramps the command down, it does not stop at once"
        );
        e.reset_standing();
        for l in Leg::ALL {
            assert_eq!(e.foot_target(l), fresh.foot_target(l), "{l:?}");
        }
        assert!(e.current_command().is_zero());
        assert_eq!(e.phase(), 0.0);
    }

    #[test]
    fn a_caught_stumble_crouches_in_the_default_stance_until_the_next_walk() {
        let g = Geometry::default();
        let own = WalkParams {
            ffo_mm: -31.0,
            hf_mm: 110.0,
            ..WalkParams::default()
        };
        let crouch = WalkParams {
            hf_mm: CATCH_HEIGHT_MM,
            hb_mm: CATCH_HEIGHT_MM,
            ..WalkParams::default()
        };
        let default_stance = WalkEngine::new(EngineConstants::default(), g, crouch);
        let own_stance = WalkEngine::new(EngineConstants::default(), g, own);
        let mut e = WalkEngine::new(EngineConstants::default(), g, own);
        let forward = BodyVelocity {
            forward_mps: 0.2,
            ..Default::default()
        };
        e.command(forward);
        for _ in 0..300 {
            e.step(1.0 / 400.0);
        }
        e.catch();
        e.step(1.0 / 400.0);
        for l in Leg::ALL {
            assert_eq!(e.foot_target(l), default_stance.foot_target(l), "{l:?}");
        }
        assert_eq!(*e.params(), own, "the set in use is kept");
        e.command(BodyVelocity::default());
        e.stand();
        for l in Leg::ALL {
            assert_eq!(e.foot_target(l), own_stance.foot_target(l), "{l:?}");
        }
    }

    #[test]
    fn ik_inverts_fk_inside_the_workspace() {
        let g = Geometry::default();
        for leg in Leg::ALL {
            for &(x, y, z) in &[
                (0.0, 0.0, -0.09),
                (0.04, 0.01, -0.10),
                (-0.05, -0.02, -0.08),
                (0.03, 0.03, -0.11),
            ] {
                let (q, clipped) = g.inverse_kinematics(leg, [x, y, z]);
                assert!(!clipped);
                let p = g.forward_kinematics(q);
                for k in 0..3 {
                    assert!((p[k] - [x, y, z][k]).abs() < 1e-9, "{leg:?} {p:?}");
                }
                assert!(q[2] * g.knee_sign(leg) >= 0.0);
            }
        }
    }

    #[test]
    fn unreachable_targets_are_clipped_onto_the_boundary() {
        let g = Geometry::default();
        let (q, clipped) = g.inverse_kinematics(Leg::FrontLeft, [0.0, 0.0, -0.3]);
        assert!(clipped);
        let p = g.forward_kinematics(q);
        let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        assert!((r - 0.995 * (g.upper_m + g.lower_m)).abs() < 1e-9);
    }

    #[test]
    fn stance_foot_moves_backwards_at_the_commanded_speed() {
        let mut e = WalkEngine::new(
            EngineConstants::default(),
            Geometry::default(),
            WalkParams::default(),
        );
        e.command(BodyVelocity {
            forward_mps: 0.2,
            ..Default::default()
        });
        // Let the ramp finish.
        for _ in 0..1000 {
            e.step(0.001);
        }
        let leg = Leg::FrontLeft;
        let dt = 0.001;
        // Find a moment inside stance and compare foot motion over 10 ms.
        let mut checked = false;
        for _ in 0..1000 {
            let ph = (e.phase() + leg.phase_offset()).fract();
            if ph > 0.1 && ph < 0.4 {
                let a = e.foot_target(leg);
                for _ in 0..10 {
                    e.step(dt);
                }
                let b = e.foot_target(leg);
                let v = (b[0] - a[0]) / (10.0 * dt);
                assert!((v + 0.2).abs() < 1e-6, "stance foot speed {v}");
                checked = true;
                break;
            }
            e.step(dt);
        }
        assert!(checked);
    }
}
