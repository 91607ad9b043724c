//! Gaussian-process regression for the Bayesian optimizer ([`super::bayes`]): a Matérn-5/2
//! kernel with one length scale per parameter, and a noise term, because a measured speed is
//! noisy (about 0.01 m/s on the simulated robot, more on a real one) and a surrogate that
//! interpolates every measurement exactly chases that noise.
//!
//! Inputs are points of the unit cube of the stage-0 box; outputs are standardized before the
//! fit. The hyperparameters (length scales, signal and noise variances) are the maximum a
//! posteriori of the log marginal likelihood under weak log-normal priors, found by a
//! deterministic pattern search in log space: a fit is a pure function of its data (and of
//! the warm start), so a run is reproducible and a resumed run re-derives it.
//!
//! Written here rather than taken from a crate: the one that fits (`egobox-gp`, through
//! `egobox-ego`) added about 2.5 minutes to every build and pushed the test run past its
//! 10 minutes; what is needed (one kernel, a Cholesky factor, a small hyperparameter search)
//! is some 270 lines (with their docs) on top of nalgebra, which the project has already.

use crate::gait::N_PARAMS;
use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

/// Dimensions of the input.
pub(crate) const D: usize = N_PARAMS;

/// Kernel hyperparameters, in log space.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Hyper {
    /// Log length scale per input dimension (units of the box).
    pub log_ls: [f64; D],
    /// Log signal variance (of the standardized output).
    pub log_sf2: f64,
    /// Log noise variance (of the standardized output).
    pub log_sn2: f64,
}

impl Default for Hyper {
    fn default() -> Self {
        Self {
            log_ls: [LS_PRIOR.0; D],
            log_sf2: 0.0,
            log_sn2: (0.1f64).ln(),
        }
    }
}

/// Prior of each length scale, on its log: flat above the first number (half the box), a
/// half-normal of the second's width below. A few dozen points in 8 dimensions cannot support
/// many short scales; a parameter that hardly matters must be free to take a long one.
const LS_PRIOR: (f64, f64) = (-std::f64::consts::LN_2, 1.0);
/// Prior of the log signal variance (standardized output: about 1).
const SF2_PRIOR: (f64, f64) = (0.0, 1.0);
/// Prior of the log noise variance: a tenth of the output's variance, give or take.
const SN2_PRIOR: (f64, f64) = (-std::f64::consts::LN_10, 1.5);
/// Ranges the search keeps to (log space).
const LOG_LS_RANGE: (f64, f64) = (-3.0, 2.3);
const LOG_SF2_RANGE: (f64, f64) = (-3.0, 3.0);
const LOG_SN2_RANGE: (f64, f64) = (-7.0, 0.7);

impl Hyper {
    fn get(&self, i: usize) -> f64 {
        match i {
            i if i < D => self.log_ls[i],
            D => self.log_sf2,
            _ => self.log_sn2,
        }
    }

    fn set(&mut self, i: usize, v: f64) {
        let c = |(lo, hi): (f64, f64)| v.clamp(lo, hi);
        match i {
            i if i < D => self.log_ls[i] = c(LOG_LS_RANGE),
            D => self.log_sf2 = c(LOG_SF2_RANGE),
            _ => self.log_sn2 = c(LOG_SN2_RANGE),
        }
    }

    fn log_prior(&self) -> f64 {
        let lp = |x: f64, (m, s): (f64, f64)| -0.5 * ((x - m) / s).powi(2);
        self.log_ls
            .iter()
            .map(|&l| lp(l.min(LS_PRIOR.0), LS_PRIOR))
            .sum::<f64>()
            + lp(self.log_sf2, SF2_PRIOR)
            + lp(self.log_sn2, SN2_PRIOR)
    }
}

/// The Matérn-5/2 correlation of two points (signal variance 1).
fn matern52(a: &[f64; D], b: &[f64; D], inv_ls: &[f64; D]) -> f64 {
    let r2: f64 = (0..D).map(|i| ((a[i] - b[i]) * inv_ls[i]).powi(2)).sum();
    let r = (5.0 * r2).sqrt();
    (1.0 + r + r * r / 3.0) * (-r).exp()
}

fn inv_ls(h: &Hyper) -> [f64; D] {
    std::array::from_fn(|i| (-h.log_ls[i]).exp())
}

/// The noisy covariance matrix of `xs` and its Cholesky factor.
fn factor(xs: &[[f64; D]], h: &Hyper) -> Option<Cholesky<f64, Dyn>> {
    let n = xs.len();
    let il = inv_ls(h);
    let (sf2, sn2) = (h.log_sf2.exp(), h.log_sn2.exp());
    let k = DMatrix::from_fn(n, n, |r, c| {
        sf2 * matern52(&xs[r], &xs[c], &il) + if r == c { sn2 + 1e-9 } else { 0.0 }
    });
    k.cholesky()
}

/// Log marginal likelihood plus log prior of standardized outputs `y` (None: not positive
/// definite).
fn log_posterior(xs: &[[f64; D]], y: &DVector<f64>, h: &Hyper) -> Option<f64> {
    let chol = factor(xs, h)?;
    let alpha = chol.solve(y);
    let log_det: f64 = chol.l_dirty().diagonal().iter().map(|d| d.ln()).sum();
    let v = -0.5 * y.dot(&alpha) - log_det + h.log_prior();
    v.is_finite().then_some(v)
}

/// A fitted Gaussian process.
#[derive(Debug, Clone)]
pub(crate) struct Gp {
    xs: Vec<[f64; D]>,
    hyper: Hyper,
    inv_ls: [f64; D],
    chol: Cholesky<f64, Dyn>,
    alpha: DVector<f64>,
    y_mean: f64,
    y_sd: f64,
}

impl Gp {
    /// Fits a process to `ys` at `xs`, searching the hyperparameters from `warm` (the previous
    /// fit's, for continuity) and from a few fixed starts, with a noise variance of at least
    /// `min_noise_var` (output units: what is known of the measurement's noise; 0 for
    /// nothing). None with fewer than 3 points or non-finite data.
    pub fn fit(
        xs: &[[f64; D]],
        ys: &[f64],
        warm: Option<Hyper>,
        min_noise_var: f64,
    ) -> Option<Self> {
        let n = xs.len();
        if n < 3 || ys.len() != n || ys.iter().any(|y| !y.is_finite()) {
            return None;
        }
        let y_mean = ys.iter().sum::<f64>() / n as f64;
        let var = ys.iter().map(|y| (y - y_mean).powi(2)).sum::<f64>() / n as f64;
        let y_sd = if var > 1e-24 { var.sqrt() } else { 1.0 };
        let y = DVector::from_iterator(n, ys.iter().map(|v| (v - y_mean) / y_sd));
        let min_log_sn2 = if min_noise_var > 0.0 {
            (min_noise_var / (y_sd * y_sd)).ln()
        } else {
            f64::NEG_INFINITY
        };
        // From the prior's center, from a rough fit (short scales, little noise), from a
        // smooth one (long scales, much noise), and from the previous fit.
        let mut starts = vec![
            Hyper::default(),
            Hyper {
                log_ls: [-1.5; D],
                log_sn2: -4.0,
                ..Hyper::default()
            },
            Hyper {
                log_ls: [1.0; D],
                log_sn2: -1.0,
                ..Hyper::default()
            },
        ];
        starts.extend(warm);
        let mut best: Option<(Hyper, f64)> = None;
        for h0 in starts {
            if let Some((h, v)) = pattern_search(xs, &y, h0, min_log_sn2)
                && best.is_none_or(|(_, b)| v > b)
            {
                best = Some((h, v));
            }
        }
        let (hyper, _) = best?;
        let chol = factor(xs, &hyper)?;
        let alpha = chol.solve(&y);
        Some(Self {
            xs: xs.to_vec(),
            inv_ls: inv_ls(&hyper),
            hyper,
            chol,
            alpha,
            y_mean,
            y_sd,
        })
    }

    /// The fitted hyperparameters.
    pub(crate) fn hyper(&self) -> Hyper {
        self.hyper
    }

    /// Posterior mean and variance of the noise-free function at `x` (output units).
    pub fn predict(&self, x: &[f64; D]) -> (f64, f64) {
        let sf2 = self.hyper.log_sf2.exp();
        let k = DVector::from_iterator(
            self.xs.len(),
            self.xs.iter().map(|p| sf2 * matern52(p, x, &self.inv_ls)),
        );
        let mean = k.dot(&self.alpha);
        let v = self.chol.l_dirty().solve_lower_triangular(&k);
        let var = v.map_or(sf2, |v| (sf2 - v.norm_squared()).max(0.0));
        (self.y_mean + self.y_sd * mean, var * self.y_sd * self.y_sd)
    }
}

/// Coordinate-wise pattern search of the log posterior from `h`, the log noise variance kept
/// at or above `min_log_sn2`: each hyperparameter is stepped up and down; the step halves when
/// no step helps.
fn pattern_search(
    xs: &[[f64; D]],
    y: &DVector<f64>,
    h: Hyper,
    min_log_sn2: f64,
) -> Option<(Hyper, f64)> {
    let mut h = h;
    for i in 0..D + 2 {
        h.set(i, h.get(i)); // into range
    }
    h.log_sn2 = h.log_sn2.max(min_log_sn2).min(LOG_SN2_RANGE.1);
    let mut v = log_posterior(xs, y, &h)?;
    let mut step = 1.0;
    let mut rounds = 0;
    while step > 0.06 && rounds < 40 {
        rounds += 1;
        let mut moved = false;
        for i in 0..D + 2 {
            for dir in [1.0, -1.0] {
                let mut t = h;
                t.set(i, h.get(i) + dir * step);
                t.log_sn2 = t.log_sn2.max(min_log_sn2).min(LOG_SN2_RANGE.1);
                if let Some(tv) = log_posterior(xs, y, &t)
                    && tv > v + 1e-9
                {
                    h = t;
                    v = tv;
                    moved = true;
                    break;
                }
            }
        }
        if !moved {
            step *= 0.5;
        }
    }
    Some((h, v))
}

/// Standard normal density and distribution function.
fn phi(z: f64) -> (f64, f64) {
    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let cdf = 0.5 * libm::erfc(-z / std::f64::consts::SQRT_2);
    (pdf, cdf)
}

/// Expected improvement below `best` of a prediction with mean `mean` and variance `var`
/// (minimization).
pub(crate) fn expected_improvement(mean: f64, var: f64, best: f64) -> f64 {
    let sd = var.max(0.0).sqrt();
    if sd < 1e-12 {
        return (best - mean).max(0.0);
    }
    let z = (best - mean) / sd;
    let (pdf, cdf) = phi(z);
    ((best - mean) * cdf + sd * pdf).max(0.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::rngs::StdRng;
    use rand::{RngExt, SeedableRng};

    fn points(n: usize, seed: u64) -> Vec<[f64; D]> {
        let mut rng = StdRng::seed_from_u64(seed);
        (0..n)
            .map(|_| std::array::from_fn(|_| rng.random_range(0.0..1.0)))
            .collect()
    }

    /// Depends on the first coordinate only.
    fn f(x: &[f64; D]) -> f64 {
        (3.0 * x[0]).sin()
    }

    #[test]
    fn recovers_a_smooth_function_and_finds_the_irrelevant_dimensions() {
        let xs = points(40, 1);
        let ys: Vec<f64> = xs.iter().map(f).collect();
        let gp = Gp::fit(&xs, &ys, None, 0.0).unwrap();
        for x in points(20, 2) {
            let (m, v) = gp.predict(&x);
            assert!((m - f(&x)).abs() < 0.1, "{m} vs {}", f(&x));
            assert!(v < 0.05, "{v}");
        }
        let h = gp.hyper();
        for d in 1..D {
            assert!(h.log_ls[d] > h.log_ls[0] + 1.0, "{h:?}");
        }
    }

    #[test]
    fn noisy_data_is_smoothed_not_interpolated() {
        let xs = points(40, 3);
        let mut rng = StdRng::seed_from_u64(4);
        let ys: Vec<f64> = xs
            .iter()
            .map(|x| f(x) + rng.random_range(-0.3..0.3))
            .collect();
        let gp = Gp::fit(&xs, &ys, None, 0.0).unwrap();
        // The noise variance found is near the added noise's (uniform: 0.03), in output units.
        let sn2 = gp.hyper().log_sn2.exp() * {
            let m = ys.iter().sum::<f64>() / 40.0;
            ys.iter().map(|y| (y - m).powi(2)).sum::<f64>() / 40.0
        };
        assert!(sn2 > 0.01 && sn2 < 0.1, "{sn2}");
        // At the data the mean is nearer the truth than the data are.
        let err_gp: f64 = xs.iter().map(|x| (gp.predict(x).0 - f(x)).abs()).sum();
        let err_data: f64 = xs.iter().zip(&ys).map(|(x, y)| (y - f(x)).abs()).sum();
        assert!(err_gp < 0.6 * err_data, "{err_gp} vs {err_data}");
    }

    #[test]
    fn a_noise_floor_holds_and_smooths_what_the_fit_alone_would_chase() {
        // Exact data of a function with a fine ripple: alone, the fit finds little noise.
        let xs = points(40, 6);
        let ys: Vec<f64> = xs
            .iter()
            .map(|x| f(x) + 0.05 * (40.0 * x[1]).sin())
            .collect();
        let var = {
            let m = ys.iter().sum::<f64>() / 40.0;
            ys.iter().map(|y| (y - m).powi(2)).sum::<f64>() / 40.0
        };
        let free = Gp::fit(&xs, &ys, None, 0.0).unwrap();
        let floor = 0.05f64.powi(2);
        let held = Gp::fit(&xs, &ys, None, floor).unwrap();
        assert!(
            free.hyper().log_sn2.exp() * var < floor,
            "{:?}",
            free.hyper()
        );
        assert!(held.hyper().log_sn2.exp() * var >= floor * (1.0 - 1e-9));
        // With the floor the mean stays nearer the smooth part than the data do.
        let dev = |gp: &Gp| -> f64 { xs.iter().map(|x| (gp.predict(x).0 - f(x)).abs()).sum() };
        assert!(dev(&held) < dev(&free), "{} vs {}", dev(&held), dev(&free));
    }

    #[test]
    fn expected_improvement_grows_with_mean_gain_and_with_uncertainty() {
        assert!(expected_improvement(0.0, 0.0, 1.0) == 1.0);
        assert!(expected_improvement(2.0, 0.0, 1.0) == 0.0);
        assert!(expected_improvement(2.0, 1.0, 1.0) > 0.0);
        assert!(expected_improvement(0.5, 0.1, 1.0) > expected_improvement(0.8, 0.1, 1.0));
        assert!(expected_improvement(1.0, 0.5, 1.0) > expected_improvement(1.0, 0.1, 1.0));
        // Matches the closed form at z = 0: sd * pdf(0).
        let ei = expected_improvement(1.0, 0.04, 1.0);
        assert!((ei - 0.2 / (2.0 * std::f64::consts::PI).sqrt()).abs() < 1e-12);
    }

    #[test]
    fn too_little_or_bad_data_gives_no_fit() {
        let xs = points(2, 5);
        assert!(Gp::fit(&xs, &[0.0, 1.0], None, 0.0).is_none());
        let xs = points(5, 5);
        assert!(Gp::fit(&xs, &[0.0, 1.0, f64::NAN, 0.0, 0.0], None, 0.0).is_none());
        // Constant data fits (flat mean).
        let gp = Gp::fit(&xs, &[2.0; 5], None, 0.0).unwrap();
        assert!((gp.predict(&[0.5; D]).0 - 2.0).abs() < 1e-6);
    }
}
