//! An extended Kalman filter for the robot's pose (x, y, heading) on the field: prediction from
//! odometry (a displacement in the robot's frame with its covariance), correction from landmark
//! range and bearing. The Joseph form keeps the covariance symmetric and positive.

use nalgebra::{Matrix2, Matrix2x3, Matrix3, Matrix3x2, Vector2, Vector3};

/// Wraps an angle into (-pi, pi] (the one the walk engine uses).
pub use crate::gait::wrap_pi as wrap;

/// The pose after moving by `d` = (forward, left, turn) in the robot's frame from `x`.
pub fn motion(x: &Vector3<f64>, d: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = x[2].sin_cos();
    Vector3::new(
        x[0] + c * d[0] - s * d[1],
        x[1] + s * d[0] + c * d[1],
        wrap(x[2] + d[2]),
    )
}

/// Jacobians of [`motion`] with respect to the pose (F) and to the displacement (G).
pub fn motion_jacobians(x: &Vector3<f64>, d: &Vector3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    let (s, c) = x[2].sin_cos();
    let f = Matrix3::new(
        1.0,
        0.0,
        -s * d[0] - c * d[1],
        0.0,
        1.0,
        c * d[0] - s * d[1],
        0.0,
        0.0,
        1.0,
    );
    let g = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
    (f, g)
}

/// Range and bearing (robot frame) of landmark `lm` from pose `x`.
pub fn observe(x: &Vector3<f64>, lm: (f64, f64)) -> Vector2<f64> {
    let (dx, dy) = (lm.0 - x[0], lm.1 - x[1]);
    Vector2::new((dx * dx + dy * dy).sqrt(), wrap(dy.atan2(dx) - x[2]))
}

/// Jacobian of [`observe`] with respect to the pose.
pub fn observe_jacobian(x: &Vector3<f64>, lm: (f64, f64)) -> Matrix2x3<f64> {
    let (dx, dy) = (lm.0 - x[0], lm.1 - x[1]);
    let q = (dx * dx + dy * dy).max(1e-12);
    let r = q.sqrt();
    Matrix2x3::new(-dx / r, -dy / r, 0.0, dy / q, -dx / q, -1.0)
}

/// The filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Ekf {
    /// Pose estimate (x m, y m, heading rad).
    pub x: Vector3<f64>,
    /// Its covariance.
    pub p: Matrix3<f64>,
}

impl Ekf {
    /// A filter at `x` with covariance `p`.
    pub fn new(x: Vector3<f64>, p: Matrix3<f64>) -> Self {
        Self { x, p }
    }

    /// Prediction by an odometry displacement `d` with covariance `q` (robot frame).
    pub fn predict(&mut self, d: &Vector3<f64>, q: &Matrix3<f64>) {
        let (f, g) = motion_jacobians(&self.x, d);
        self.x = motion(&self.x, d);
        self.p = f * self.p * f.transpose() + g * q * g.transpose();
        self.symmetrize();
    }

    /// Correction by one landmark observation `z` (range, bearing) with covariance `r`.
    /// Returns the normalized innovation squared, or None when the innovation covariance is
    /// singular (the observation is then not used).
    pub fn update(&mut self, lm: (f64, f64), z: &Vector2<f64>, r: &Matrix2<f64>) -> Option<f64> {
        let h = observe_jacobian(&self.x, lm);
        let mut y = z - observe(&self.x, lm);
        y[1] = wrap(y[1]);
        let s = h * self.p * h.transpose() + r;
        let s_inv = s.try_inverse()?;
        let k: Matrix3x2<f64> = self.p * h.transpose() * s_inv;
        self.x += k * y;
        self.x[2] = wrap(self.x[2]);
        let i_kh = Matrix3::identity() - k * h;
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        self.symmetrize();
        Some((y.transpose() * s_inv * y)[0])
    }

    /// Normalized estimation error squared against the true pose.
    pub fn nees(&self, truth: &Vector3<f64>) -> Option<f64> {
        let mut e = truth - self.x;
        e[2] = wrap(e[2]);
        let inv = self.p.try_inverse()?;
        Some((e.transpose() * inv * e)[0])
    }

    fn symmetrize(&mut self) {
        self.p = 0.5 * (self.p + self.p.transpose());
    }
}
