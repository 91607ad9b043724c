//! Bayesian optimisation (the `egobox-ego` crate: a Gaussian process surrogate, log expected
//! improvement) as a propose / observe optimiser.
//!
//! - It searches a trust region of the stage-0 box: the initial set +-[`REGION`] of each
//!   usable range. In 8 dimensions and a few dozen noisy measurements a global surrogate
//!   spends its budget in the box's corners, where the robot does not walk.
//! - The first [`N_DOE`] proposals are a Latin hypercube in the region (stratified by hand
//!   with our seeded RNG: egobox-doe's sampler wants the crate's older rand); from then on
//!   egobox's ask-and-tell service proposes from all the sets measured so far (the initial set
//!   included). The service is a pure function of the data and its seed, so a run is
//!   reproducible and a resumed run re-derives it.
//! - A proposal the surrogate cannot make (a fit that fails, a point already measured) is
//!   replaced by a random point of the region, and says so nowhere but in the data.

use super::anneal::Outcome;
use super::optimizer::{Incumbent, Optimizer, Start, from_unit, incumbent_accessors, to_unit};
use crate::gait::{N_PARAMS, WalkParams};
use egobox_ego::{EgorServiceBuilder, InfillStrategy};
use ndarray::Array2;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Half-width of the trust region, in units of the box.
pub const REGION: f64 = 0.3;
/// Latin-hypercube points before the surrogate proposes.
pub const N_DOE: usize = 8;

/// Gaussian-process Bayesian optimisation over a trust region of the box.
pub struct Bayes {
    start: Start,
    inc: Incumbent,
    region: [(f64, f64); N_PARAMS],
    rng: StdRng,
    doe: Vec<[f64; N_PARAMS]>,
    xs: Vec<[f64; N_PARAMS]>,
    ys: Vec<f64>,
    pending: Option<(WalkParams, [f64; N_PARAMS])>,
}

impl std::fmt::Debug for Bayes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bayes")
            .field("observed", &self.inc.observed)
            .field("e_best", &self.inc.e_best)
            .finish()
    }
}

/// A Latin hypercube of `n` points in `region`: each coordinate takes each of `n` strata once.
fn latin_hypercube(
    n: usize,
    region: &[(f64, f64); N_PARAMS],
    rng: &mut StdRng,
) -> Vec<[f64; N_PARAMS]> {
    let mut pts = vec![[0.0; N_PARAMS]; n];
    for (d, &(lo, hi)) in region.iter().enumerate() {
        let mut strata: Vec<usize> = (0..n).collect();
        for k in (1..n).rev() {
            strata.swap(k, rng.random_range(0..=k));
        }
        for (pt, s) in pts.iter_mut().zip(strata) {
            let f = (s as f64 + rng.random_range(0.0..1.0)) / n as f64;
            pt[d] = lo + f * (hi - lo);
        }
    }
    pts
}

impl Bayes {
    /// A Bayesian optimiser around `start.initial`.
    pub fn new(start: Start) -> Self {
        silence_library_logging();
        let x0 = to_unit(&start.initial, &start.bounds);
        let region: [(f64, f64); N_PARAMS] = std::array::from_fn(|i| {
            let lo = (x0[i] - REGION).max(0.0);
            let hi = (x0[i] + REGION).min(1.0);
            if hi - lo < 1e-6 { (0.0, 1.0) } else { (lo, hi) }
        });
        let mut rng = StdRng::seed_from_u64(start.seed);
        let doe = latin_hypercube(N_DOE, &region, &mut rng);
        Self {
            inc: Incumbent::new(&start),
            xs: vec![x0],
            ys: vec![start.e_initial],
            start,
            region,
            rng,
            doe,
            pending: None,
        }
    }

    fn random_point(&mut self) -> [f64; N_PARAMS] {
        let region = self.region;
        std::array::from_fn(|i| self.rng.random_range(region[i].0..=region[i].1))
    }

    /// The surrogate's proposal, or None when it has none to give.
    fn suggest(&self) -> Option<[f64; N_PARAMS]> {
        // The service is a configuration (cheap to build, and not `Send`): built per call.
        let region = &self.region;
        let limits = Array2::from_shape_fn((N_PARAMS, 2), |(i, j)| {
            if j == 0 { region[i].0 } else { region[i].1 }
        });
        let seed = self.start.seed;
        let service = EgorServiceBuilder::optimize()
            .configure(|c| c.infill_strategy(InfillStrategy::LogEI).seed(seed))
            .min_within(&limits)
            .ok()?;
        let x = Array2::from_shape_fn((self.xs.len(), N_PARAMS), |(r, c)| self.xs[r][c]);
        let y = Array2::from_shape_fn((self.ys.len(), 1), |(r, _)| self.ys[r]);
        // The crate's numerics may panic on degenerate data; that must not end a calibration.
        let out =
            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| service.suggest(&x, &y)))
                .ok()?;
        let row = out.rows().into_iter().next()?;
        let u: [f64; N_PARAMS] = std::array::from_fn(|i| row.get(i).copied().unwrap_or(f64::NAN));
        if u.iter().any(|v| !v.is_finite()) {
            return None;
        }
        // A point measured already teaches nothing new.
        let seen = self
            .xs
            .iter()
            .any(|p| p.iter().zip(&u).map(|(a, b)| (a - b).powi(2)).sum::<f64>() < 1e-8);
        (!seen).then_some(u)
    }
}

impl Optimizer for Bayes {
    fn propose(&mut self) -> WalkParams {
        if let Some((p, _)) = self.pending {
            return p;
        }
        let k = self.inc.observed as usize;
        let u = match self.doe.get(k) {
            Some(u) => *u,
            None => match self.suggest() {
                Some(u) => u,
                None => self.random_point(),
            },
        };
        let p = from_unit(&u, &self.start.bounds);
        self.pending = Some((p, u));
        p
    }

    fn observe(&mut self, energy: f64) -> Outcome {
        let (p, u) = self
            .pending
            .take()
            .unwrap_or((self.inc.best, to_unit(&self.inc.best, &self.start.bounds)));
        self.xs.push(u);
        self.ys.push(energy);
        self.inc.record(p, energy)
    }

    fn finished(&self) -> bool {
        self.inc.spent()
    }

    fn scale(&self) -> f64 {
        self.inc.left_share()
    }

    incumbent_accessors!();
}

/// egobox installs a logger that prints its errors on stdout, where `--json` output goes; a
/// logger of ours, installed first, sends them to stderr instead.
fn silence_library_logging() {
    struct Stderr;
    impl log::Log for Stderr {
        fn enabled(&self, m: &log::Metadata) -> bool {
            m.level() <= log::Level::Error
        }
        fn log(&self, r: &log::Record) {
            if self.enabled(r.metadata()) {
                eprintln!("optimiser: {}", r.args());
            }
        }
        fn flush(&self) {}
    }
    static LOGGER: Stderr = Stderr;
    if log::set_logger(&LOGGER).is_ok() {
        log::set_max_level(log::LevelFilter::Error);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::PARAM_SPECS;

    fn start(seed: u64, proposals: u32) -> Start {
        Start {
            bounds: PARAM_SPECS.map(|s| (s.min_mm, s.max_mm)),
            initial: WalkParams::default(),
            e_initial: bowl(&WalkParams::default()),
            seed,
            proposals,
        }
    }

    /// A bowl in the unit cube with its floor near the default set.
    fn bowl(p: &WalkParams) -> f64 {
        let b = PARAM_SPECS.map(|s| (s.min_mm, s.max_mm));
        let u = to_unit(p, &b);
        let c = to_unit(&WalkParams::default(), &b);
        u.iter().zip(c).map(|(x, c)| (x - c - 0.1).powi(2)).sum()
    }

    #[test]
    fn improves_on_a_bowl_within_its_region_and_is_reproducible() {
        let run = |seed| {
            let mut b = Bayes::new(start(seed, 20));
            let mut ps = Vec::new();
            while !b.finished() {
                let p = b.propose();
                b.observe(bowl(&p));
                ps.push(p);
            }
            (ps, b.best().1)
        };
        let (ps, best) = run(3);
        assert_eq!(ps.len(), 20);
        assert!(best < 0.5 * bowl(&WalkParams::default()), "{best}");
        let (again, _) = run(3);
        assert_eq!(ps, again);
    }

    #[test]
    fn latin_hypercube_takes_every_stratum_once() {
        let region = [(0.2, 0.6); N_PARAMS];
        let pts = latin_hypercube(8, &region, &mut StdRng::seed_from_u64(1));
        for d in 0..N_PARAMS {
            let mut strata: Vec<usize> = pts
                .iter()
                .map(|p| ((p[d] - 0.2) / 0.4 * 8.0).floor() as usize)
                .collect();
            strata.sort();
            assert_eq!(strata, (0..8).collect::<Vec<_>>());
        }
    }
}
