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

/// The pose (x m, y m, heading rad) with two slowly varying biases of the odometry model
/// appended: the error of the turn rate it predicts (rad/s) and a drift across the walk's main
/// axis (m/s: forward for a sideways walk, sideways otherwise). A model measured on the
/// calibration layout (the heading loop's own turn, an in-place turn table) is off by a share
/// of what it predicts while the robot walks open loop; as states with a prior of that size
/// the landmarks estimate them, and the pose covariance says what they leave unknown.
#[derive(Debug, Clone, PartialEq)]
pub struct BiasEkf {
    /// x, y, heading, turn-rate bias, cross-axis bias.
    pub x: nalgebra::SVector<f64, 5>,
    /// Its covariance.
    pub p: nalgebra::SMatrix<f64, 5, 5>,
}

impl BiasEkf {
    /// A filter at pose `x` with pose covariance `p`, both biases 0 and known (until
    /// [`BiasEkf::reset_biases`]).
    pub fn new(x: Vector3<f64>, p: Matrix3<f64>) -> Self {
        let mut s = Self {
            x: nalgebra::SVector::<f64, 5>::zeros(),
            p: nalgebra::SMatrix::<f64, 5, 5>::zeros(),
        };
        s.x.fixed_rows_mut::<3>(0).copy_from(&x);
        s.p.fixed_view_mut::<3, 3>(0, 0).copy_from(&p);
        s
    }

    /// The biases start over (a new kind of command: another walk's model): 0, with these
    /// standard deviations (rad/s, m/s), and no correlation with the pose.
    pub fn reset_biases(&mut self, sd: [f64; 2]) {
        for (i, s) in sd.iter().enumerate() {
            let k = 3 + i;
            self.x[k] = 0.0;
            for j in 0..5 {
                self.p[(k, j)] = 0.0;
                self.p[(j, k)] = 0.0;
            }
            self.p[(k, k)] = s * s;
        }
    }

    /// Prediction by the odometry displacement `d` (robot frame) with covariance `q`, the
    /// biases moving it by `gain` (rows: forward m, left m, turn rad per unit of each bias over
    /// the step), the biases' own random walk over the step `q_bias`.
    pub fn predict(
        &mut self,
        d: &Vector3<f64>,
        gain: &nalgebra::Matrix3x2<f64>,
        q: &Matrix3<f64>,
        q_bias: [f64; 2],
    ) {
        let b = nalgebra::Vector2::new(self.x[3], self.x[4]);
        let dd = d + gain * b;
        let pose = Vector3::new(self.x[0], self.x[1], self.x[2]);
        let (f3, g) = motion_jacobians(&pose, &dd);
        let moved = motion(&pose, &dd);
        self.x.fixed_rows_mut::<3>(0).copy_from(&moved);
        let mut f = nalgebra::SMatrix::<f64, 5, 5>::identity();
        f.fixed_view_mut::<3, 3>(0, 0).copy_from(&f3);
        // The pose's dependence on the biases: through the displacement.
        f.fixed_view_mut::<3, 2>(0, 3).copy_from(&(g * gain));
        let mut qq = nalgebra::SMatrix::<f64, 5, 5>::zeros();
        qq.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(g * q * g.transpose()));
        qq[(3, 3)] = q_bias[0];
        qq[(4, 4)] = q_bias[1];
        self.p = f * self.p * f.transpose() + qq;
        self.p = 0.5 * (self.p + self.p.transpose());
    }

    /// Correction by one landmark observation `z` (range, bearing) with covariance `r`;
    /// None (and not used) when the innovation covariance is singular.
    pub fn update(&mut self, lm: (f64, f64), z: &Vector2<f64>, r: &Matrix2<f64>) -> Option<f64> {
        let pose = Vector3::new(self.x[0], self.x[1], self.x[2]);
        let h3 = observe_jacobian(&pose, lm);
        let mut h = nalgebra::SMatrix::<f64, 2, 5>::zeros();
        h.fixed_view_mut::<2, 3>(0, 0).copy_from(&h3);
        let mut y = z - observe(&pose, lm);
        y[1] = wrap(y[1]);
        let s = h * self.p * h.transpose() + r;
        let s_inv = s.try_inverse()?;
        let k = self.p * h.transpose() * s_inv;
        self.x += k * y;
        self.x[2] = wrap(self.x[2]);
        let i_kh = nalgebra::SMatrix::<f64, 5, 5>::identity() - k * h;
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        self.p = 0.5 * (self.p + self.p.transpose());
        Some((y.transpose() * s_inv * y)[0])
    }

    /// The pose estimate.
    pub fn pose(&self) -> Vector3<f64> {
        Vector3::new(self.x[0], self.x[1], self.x[2])
    }

    /// The pose's covariance.
    pub fn pose_cov(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(0, 0).into_owned()
    }

    /// Normalized estimation error squared of the pose against the true pose.
    pub fn nees(&self, truth: &Vector3<f64>) -> Option<f64> {
        let mut e = truth - self.pose();
        e[2] = wrap(e[2]);
        let inv = self.pose_cov().try_inverse()?;
        Some((e.transpose() * inv * e)[0])
    }
}

#[cfg(test)]
mod tests {
    //! The biased filter's prediction propagates its covariance by the Jacobian of its mean
    //! (numeric differences, biases included), and on a synthetic walk whose turn rate and
    //! cross-axis drift are off by constant biases inside their priors it stays consistent
    //! (NEES in the 95 % band on most steps) and finds the biases, where the pose-only filter
    //! given the same inputs does not stay consistent.
    use super::*;
    use nalgebra::{Matrix3x2, SVector};
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn predicted(x: &SVector<f64, 5>, d: &Vector3<f64>, gain: &Matrix3x2<f64>) -> SVector<f64, 5> {
        let mut f = BiasEkf {
            x: *x,
            p: nalgebra::SMatrix::<f64, 5, 5>::zeros(),
        };
        f.predict(d, gain, &Matrix3::zeros(), [0.0, 0.0]);
        f.x
    }

    #[test]
    fn the_covariance_moves_by_the_jacobian_of_the_mean() {
        let mut r = StdRng::seed_from_u64(7);
        let h = 1e-6;
        for _ in 0..100 {
            let x = SVector::<f64, 5>::from_fn(|i, _| match i {
                2 => r.random_range(-3.0..3.0),
                3 => r.random_range(-0.2..0.2),
                4 => r.random_range(-0.02..0.02),
                _ => r.random_range(-2.0..2.0),
            });
            let d = Vector3::new(
                r.random_range(-0.03..0.03),
                r.random_range(-0.03..0.03),
                r.random_range(-0.1..0.1),
            );
            let gain = Matrix3x2::new(0.0, 0.1, 0.0, 0.0, 0.1, 0.0);
            // Numeric Jacobian of the mean.
            let mut jac = nalgebra::SMatrix::<f64, 5, 5>::zeros();
            for j in 0..5 {
                let mut a = x;
                let mut b = x;
                a[j] += h;
                b[j] -= h;
                let mut col = predicted(&a, &d, &gain) - predicted(&b, &d, &gain);
                col[2] = wrap(col[2]);
                jac.set_column(j, &(col / (2.0 * h)));
            }
            let eps = 1e-4;
            let mut f = BiasEkf {
                x,
                p: nalgebra::SMatrix::<f64, 5, 5>::identity() * eps,
            };
            f.predict(&d, &gain, &Matrix3::zeros(), [0.0, 0.0]);
            let want = jac * jac.transpose() * eps;
            assert!(
                (f.p - want).abs().max() < 1e-8,
                "{}",
                (f.p - want).abs().max()
            );
        }
    }

    #[test]
    fn with_biases_as_states_the_filter_stays_consistent_and_finds_them() {
        let mut r = StdRng::seed_from_u64(11);
        let (dt, v) = (0.1, 0.1);
        // The truth: a sideways walk turning 0.05 rad/s and drifting forward 0.008 m/s more
        // than the model says (uniform noise of about the modelled spread).
        let (turn_bias, cross_bias) = (-0.05, 0.008);
        let landmarks = [(0.0, 2.2), (0.0, -2.2), (3.0, 0.0), (-3.0, 0.0)];
        let (q_sd, rng_sd, brg_sd) = (0.002, 0.05, 0.03);
        // Rows forward, left, turn; columns turn bias, cross-axis bias (forward for a
        // sideways walk).
        let gain = Matrix3x2::new(0.0, dt, 0.0, 0.0, dt, 0.0);
        let start = Vector3::new(0.0, -1.5, 0.0);
        let p0 = Matrix3::from_diagonal_element(1e-4);
        let mut biased = BiasEkf::new(start, p0);
        biased.reset_biases([0.06, 0.01]);
        let mut plain = Ekf::new(start, p0);
        let mut truth = start;
        let q = Matrix3::from_diagonal_element(q_sd * q_sd);
        let (mut in_band, mut in_band_plain, mut n) = (0, 0, 0);
        for k in 0..300 {
            let d_model = Vector3::new(0.0, v * dt, 0.0);
            let d_true = Vector3::new(
                cross_bias * dt + q_sd * r.random_range(-1.7..1.7),
                v * dt + q_sd * r.random_range(-1.7..1.7),
                turn_bias * dt + q_sd * r.random_range(-1.7..1.7),
            );
            truth = motion(&truth, &d_true);
            biased.predict(&d_model, &gain, &q, [1e-7, 1e-9]);
            plain.predict(&d_model, &q);
            if k % 2 == 0 {
                for lm in landmarks {
                    let z = observe(&truth, lm)
                        + Vector2::new(
                            rng_sd * r.random_range(-1.7..1.7),
                            brg_sd * r.random_range(-1.7..1.7),
                        );
                    let rr = Matrix2::new(rng_sd * rng_sd, 0.0, 0.0, brg_sd * brg_sd);
                    biased.update(lm, &z, &rr);
                    plain.update(lm, &z, &rr);
                }
            }
            if k >= 20 {
                n += 1;
                let band = 0.2158..=9.3484;
                in_band += usize::from(band.contains(&biased.nees(&truth).unwrap()));
                in_band_plain += usize::from(band.contains(&plain.nees(&truth).unwrap()));
            }
        }
        let share = in_band as f64 / n as f64;
        assert!(share >= 0.8, "biased filter in band {share:.2}");
        assert!(
            (in_band_plain as f64 / n as f64) < share,
            "the pose-only filter is as consistent ({in_band_plain} of {n})"
        );
        assert!(
            (biased.x[3] - turn_bias).abs() < 0.02,
            "turn bias {}",
            biased.x[3]
        );
        assert!(
            (biased.x[4] - cross_bias).abs() < 0.005,
            "cross bias {}",
            biased.x[4]
        );
    }
}
