//! Bayesian optimization as a propose / observe optimizer: a Gaussian-process surrogate with a
//! noise term ([`super::gp`]) and expected improvement, made for a few dozen noisy
//! measurements.
//!
//! - Its data start with what was measured before the stage ([`Start::prior`]: in stage 1
//!   every measurement of the stage-0 sweep, about 40 sets along each parameter's axis through
//!   the default set, already paid for in robot time), and the initial set.
//! - The first [`N_DOE`] proposals are a Latin hypercube in a region of +-[`REGION`] of the
//!   box around the initial set (stratified with our seeded RNG).
//! - From then on each proposal maximizes the expected improvement over candidates drawn
//!   around the recommended set: uniform in +-[`REGION`] of it, and Gaussian steps from it and
//!   from the runners-up. In 8 dimensions and a few dozen measurements a surrogate searched
//!   over the whole box spends its budget in the corners, where the robot does not walk.
//! - The recommended set (what [`Optimizer::best`] returns) is the measured set with the
//!   lowest expected energy (in stage 1 its posterior mean weighted by the fall model's chance
//!   that it walks, a fall walking at 0; in stage 2 its posterior mean), not the lowest single
//!   measurement: the best of many noisy measurements is biased (a lucky outlier), the
//!   posterior mean pools its neighbors. Its energy is that posterior mean. The next sets in
//!   that order are its runners-up ([`Optimizer::runners_up`]), which race it in the stage's
//!   confirmation. So this optimizer needs no re-measurement of a new best
//!   ([`Optimizer::recheck_new_best`] is false). Sets outside the box (the sweep measures
//!   some) inform the model but are never recommended.
//! - The surrogate is fitted to the energies with those above their median clipped to the
//!   median: a fall or a stumble (energy near 0 in stage 1, 1 in stage 2) is a cliff that a
//!   smooth process would otherwise bend itself around; only the good half needs modeling.
//!
//! - Falls are an outcome of their own, not only a low speed: a set the robot fell with (or did
//!   not walk with) stays in the surrogate's data with its energy (the worst, clipped like any
//!   other), is never recommended, and feeds a fall model ([`FallModel`], a kernel estimate
//!   of the probability of a fall near a set). Candidates are scored by expected
//!   improvement times the probability of walking, and a candidate whose fall probability is
//!   above [`MAX_FALL_RISK`] is not proposed; a Latin-hypercube point that risky is replaced by
//!   a step from the recommended set. Each fall at a venue is an operator walking over to pick
//!   the robot up, and a risk to the hardware.
//!
//! Every choice is a pure function of the seed and the energies fed back, so a run is
//! reproducible and a resumed run re-derives it.

use super::anneal::Outcome;
use super::gp::{D, Gp, Hyper, expected_improvement};
use super::optimizer::{Optimizer, Start, from_unit, to_unit};
use crate::gait::WalkParams;
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

/// Half-width of the search region, in units of the box.
pub const REGION: f64 = 0.3;
/// Latin-hypercube points before the surrogate proposes.
pub const N_DOE: usize = 8;
/// Candidates scored per proposal: uniform in the region, steps from the recommended set,
/// steps from the runners-up.
const CANDIDATES: (usize, usize, usize) = (600, 600, 300);
/// Step sizes (sd, units of the box) of the Gaussian candidates.
const STEP: (f64, f64) = (0.08, 0.04);
/// Runners-up stepped from.
const RUNNERS_UP: usize = 3;
/// The least noise (sd) the surrogate assumes, as a share of the best energy. Measured on
/// the simulated robot: 12 measurements of each of two fast carpet sets scattered by sd
/// 0.0075 and 0.0088 m/s at 0.334-0.337 m/s (2.2-2.6 %; the camera times marks to a frame).
/// Without a floor the fit explains lucky measurements by short length scales and a noise
/// of 0.002 m/s, and recommends them. Kept at 2.5 % when a calibration's measurements
/// became 5 fitted intervals (they scatter by 1.1-1.3 %): with a floor of 1.2 % instead, ten
/// default calibrations on carpet handed over one set that stumbled in a judge walk and one
/// at 85 % of the best-known speed (hard and carpet otherwise as with 2.5 %).
pub(crate) const NOISE_FLOOR: f64 = 0.025;

/// Candidates (and design points) more likely than this to fall are not proposed.
pub const MAX_FALL_RISK: f64 = 0.5;
/// Length scale of the fall model's kernel, in units of the box.
pub(crate) const FALL_LENGTH: f64 = 0.12;
/// The fall model's prior: a set far from every set tried falls with this probability, with
/// the weight of this many sets tried.
pub const FALL_PRIOR: (f64, f64) = (0.05, 1.0);

/// The probability of a fall near a set: a Gaussian-kernel average of the falls among every set
/// tried (1 fell, 0 walked), shrunk towards [`FALL_PRIOR`] where few sets are near. (A
/// logistic regression for cliffs across the box was tried: with the few falls of a stage it
/// rated most of the box risky and made the search fall more, not less.)
#[derive(Debug, Clone, Default)]
pub struct FallModel {
    tried: Vec<([f64; D], bool)>,
}

impl FallModel {
    /// Records a set tried (in the unit cube) and whether it fell.
    pub fn add(&mut self, x: [f64; D], fell: bool) {
        self.tried.push((x, fell));
    }
    /// Falls recorded.
    pub fn falls(&self) -> usize {
        self.tried.iter().filter(|t| t.1).count()
    }
    /// The estimated probability of a fall at `x`.
    pub(crate) fn risk(&self, x: &[f64; D]) -> f64 {
        if self.falls() == 0 {
            return FALL_PRIOR.0;
        }
        let (mut w_sum, mut f_sum) = (0.0, 0.0);
        for (t, fell) in &self.tried {
            let d2: f64 = t.iter().zip(x).map(|(a, b)| (a - b).powi(2)).sum();
            let w = (-0.5 * d2 / (FALL_LENGTH * FALL_LENGTH)).exp();
            w_sum += w;
            if *fell {
                f_sum += w;
            }
        }
        (FALL_PRIOR.0 * FALL_PRIOR.1 + f_sum) / (FALL_PRIOR.1 + w_sum)
    }
}

/// Gaussian-process Bayesian optimization.
pub struct Bayes {
    start: Start,
    rng: StdRng,
    doe: Vec<[f64; D]>,
    /// Every set measured (the prior's first), in the unit cube and as sets, and its energy.
    xs: Vec<[f64; D]>,
    ps: Vec<WalkParams>,
    ys: Vec<f64>,
    pending: Option<(WalkParams, [f64; D])>,
    observed: u32,
    model: Option<Gp>,
    /// The model's posterior mean at each of `xs` (empty without a model).
    means: Vec<f64>,
    hyper: Option<Hyper>,
    /// Index into `xs` of the recommended set, and its energy.
    rec: (usize, f64),
    /// Where the robot fell.
    falls: FallModel,
    /// Whether the robot fell with each of `xs` (such a set is never recommended).
    fell: Vec<bool>,
}

impl std::fmt::Debug for Bayes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bayes")
            .field("observed", &self.observed)
            .field("rec", &self.rec)
            .finish()
    }
}

/// A Latin hypercube of `n` points in `region`: each coordinate takes each of `n` strata once.
fn latin_hypercube(n: usize, region: &[(f64, f64); D], rng: &mut StdRng) -> Vec<[f64; D]> {
    let mut pts = vec![[0.0; D]; n];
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

/// The region of +-[`REGION`] around `x`, inside the unit cube.
fn region_around(x: &[f64; D]) -> [(f64, f64); D] {
    std::array::from_fn(|i| {
        let lo = (x[i] - REGION).max(0.0);
        let hi = (x[i] + REGION).min(1.0);
        if hi - lo < 1e-6 { (0.0, 1.0) } else { (lo, hi) }
    })
}

/// Whether `x` is in the unit cube.
fn inside(x: &[f64; D]) -> bool {
    x.iter().all(|v| (-1e-9..=1.0 + 1e-9).contains(v))
}

/// A standard normal draw (Box-Muller).
fn normal(rng: &mut StdRng) -> f64 {
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl Bayes {
    /// A Bayesian optimizer around `start.initial`: its data are the prior's sets and the
    /// initial set (unless the prior has it).
    pub fn new(start: Start) -> Self {
        let x0 = to_unit(&start.initial, &start.bounds);
        let mut rng = StdRng::seed_from_u64(start.seed);
        let doe = latin_hypercube(N_DOE, &region_around(&x0), &mut rng);
        let mut falls = FallModel::default();
        for (p, _, fell) in &start.prior {
            falls.add(to_unit(p, &start.bounds), *fell);
        }
        let mut ps: Vec<WalkParams> = start.prior.iter().map(|(p, _, _)| *p).collect();
        let mut ys: Vec<f64> = start.prior.iter().map(|(_, e, _)| *e).collect();
        let mut fell: Vec<bool> = start.prior.iter().map(|(_, _, f)| *f).collect();
        let at = match ps.iter().position(|p| *p == start.initial) {
            Some(i) => i,
            None => {
                ps.push(start.initial);
                ys.push(start.e_initial);
                fell.push(false);
                ps.len() - 1
            }
        };
        Self {
            rec: (at, start.e_initial),
            xs: ps.iter().map(|p| to_unit(p, &start.bounds)).collect(),
            ps,
            ys,
            start,
            rng,
            doe,
            pending: None,
            observed: 0,
            model: None,
            means: Vec::new(),
            hyper: None,
            falls,
            fell,
        }
    }

    fn step_from(&mut self, x: &[f64; D], sd: f64) -> [f64; D] {
        std::array::from_fn(|i| (x[i] + sd * normal(&mut self.rng)).clamp(0.0, 1.0))
    }

    /// The candidate with the highest expected improvement (None without a surrogate).
    fn suggest(&mut self) -> Option<[f64; D]> {
        let gp = self.model.take()?;
        let center = self.xs[self.rec.0];
        let region = region_around(&center);
        let mut by_mean: Vec<(usize, f64)> = self.means.iter().copied().enumerate().collect();
        by_mean.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let runners: Vec<[f64; D]> = by_mean
            .iter()
            .skip(1)
            .take(RUNNERS_UP)
            .map(|&(i, _)| self.xs[i])
            .collect();
        let mut cands: Vec<[f64; D]> = Vec::new();
        for _ in 0..CANDIDATES.0 {
            cands.push(std::array::from_fn(|i| {
                self.rng.random_range(region[i].0..=region[i].1)
            }));
        }
        for _ in 0..CANDIDATES.1 {
            cands.push(self.step_from(&center, STEP.0));
        }
        if !runners.is_empty() {
            for k in 0..CANDIDATES.2 {
                let r = runners[k % runners.len()];
                cands.push(self.step_from(&r, STEP.1));
            }
        }
        let incumbent = self.rec.1;
        let falls = &self.falls;
        let best = cands
            .into_iter()
            .filter_map(|c| {
                let risk = falls.risk(&c);
                if risk > MAX_FALL_RISK {
                    return None;
                }
                let (m, v) = gp.predict(&c);
                Some((c, expected_improvement(m, v, incumbent) * (1.0 - risk)))
            })
            .filter(|(_, ei)| ei.is_finite())
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(c, _)| c);
        self.model = Some(gp);
        best
    }

    /// Refits the surrogate and picks the recommended set.
    fn refit(&mut self) {
        let mut sorted = self.ys.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        let clipped: Vec<f64> = self.ys.iter().map(|&y| y.min(median)).collect();
        // What a measurement's noise is known to be at least: NOISE_FLOOR of the best
        // energy's size (stage 1: the best speed).
        let floor_sd = NOISE_FLOOR * sorted[0].abs();
        self.model = Gp::fit(&self.xs, &clipped, self.hyper, floor_sd * floor_sd);
        self.means = match &self.model {
            Some(gp) => {
                self.hyper = Some(gp.hyper());
                self.xs.iter().map(|x| gp.predict(x).0).collect()
            }
            None => Vec::new(),
        };
        // No surrogate (too few or degenerate data): the lowest measurement.
        self.rec = if self.means.is_empty() {
            self.lowest_inside(&self.ys)
        } else {
            let (i, _) = self.lowest_inside(&self.expected());
            (i, self.means[i])
        };
    }

    /// The expected energy of walking each of `xs`. Where the energy is minus a speed (stage
    /// 1), a fall walks at 0: its posterior mean times the fall model's chance that it walks.
    /// A positive energy (stage 2's tracking error) is left as its posterior mean: against
    /// errors of 1e-4 a fall's cost would be a guess, and the fall model's prior alone (a set
    /// far from the others) outweighed every difference of error (tried: the sets then met
    /// with jumps of 6-7 cm/s on carpet).
    fn expected(&self) -> Vec<f64> {
        self.means
            .iter()
            .zip(&self.xs)
            .map(|(&m, x)| {
                if m < 0.0 {
                    m * (1.0 - self.falls.risk(x))
                } else {
                    m
                }
            })
            .collect()
    }

    /// The set of lowest `score` among those inside the box (the sweep measured outside it
    /// too), and its score.
    fn lowest_inside(&self, score: &[f64]) -> (usize, f64) {
        let mut rec = (self.rec.0, f64::INFINITY);
        for (i, (&s, x)) in score.iter().zip(&self.xs).enumerate() {
            if s < rec.1 && inside(x) && !self.fell[i] {
                rec = (i, s);
            }
        }
        rec
    }
}

impl Optimizer for Bayes {
    fn propose(&mut self) -> WalkParams {
        if let Some((p, _)) = self.pending {
            return p;
        }
        let k = self.observed as usize;
        let u = match self.doe.get(k) {
            Some(u) if self.falls.risk(u) <= MAX_FALL_RISK => *u,
            Some(_) => {
                let center = self.xs[self.rec.0];
                self.step_from(&center, STEP.0)
            }
            None => match self.suggest() {
                Some(u) => u,
                None => {
                    let region = region_around(&self.xs[self.rec.0]);
                    std::array::from_fn(|i| self.rng.random_range(region[i].0..=region[i].1))
                }
            },
        };
        let p = from_unit(&u, &self.start.bounds);
        self.pending = Some((p, u));
        p
    }

    fn observe(&mut self, energy: f64) -> Outcome {
        self.observe_outcome(energy, false)
    }

    fn observe_outcome(&mut self, energy: f64, fell: bool) -> Outcome {
        let before = self.rec;
        let (p, u) = self
            .pending
            .take()
            .unwrap_or_else(|| (self.best().0, self.xs[self.rec.0]));
        self.falls.add(u, fell);
        self.xs.push(u);
        self.ps.push(p);
        self.ys.push(energy);
        self.fell.push(fell);
        self.observed += 1;
        self.refit();
        let new_best = self.rec.0 != before.0;
        Outcome {
            accepted: new_best,
            new_best,
        }
    }

    fn finished(&self) -> bool {
        self.observed >= self.start.proposals
    }

    fn best(&self) -> (WalkParams, f64) {
        (self.ps[self.rec.0], self.rec.1)
    }

    fn current(&self) -> (WalkParams, f64) {
        self.best()
    }

    fn iteration(&self) -> u32 {
        self.observed
    }

    fn scale(&self) -> f64 {
        1.0 - self.observed as f64 / self.start.proposals.max(1) as f64
    }

    fn recheck_new_best(&self) -> bool {
        false
    }

    fn runners_up(&self, k: usize) -> Vec<WalkParams> {
        let mut order: Vec<(usize, f64)> = self
            .expected()
            .into_iter()
            .enumerate()
            .filter(|&(i, _)| inside(&self.xs[i]) && !self.fell[i])
            .collect();
        order.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        let best = self.ps[self.rec.0];
        let mut out: Vec<WalkParams> = Vec::new();
        for (i, _) in order {
            if out.len() == k {
                break;
            }
            let p = self.ps[i];
            if p != best && !out.contains(&p) {
                out.push(p);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::{N_PARAMS, PARAM_SPECS};

    fn start(seed: u64, proposals: u32) -> Start {
        Start {
            bounds: PARAM_SPECS.map(|s| (s.min_mm, s.max_mm)),
            initial: WalkParams::default(),
            e_initial: bowl(&WalkParams::default()),
            seed,
            proposals,
            prior: Vec::new(),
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
    fn improves_on_a_bowl_and_is_reproducible() {
        let run = |seed| {
            let mut b = Bayes::new(start(seed, 30));
            let mut ps = Vec::new();
            while !b.finished() {
                let p = b.propose();
                assert_eq!(b.propose(), p, "the same set until observed");
                b.observe(bowl(&p));
                ps.push(p);
            }
            (ps, b.best())
        };
        let (ps, (best, _)) = run(3);
        assert_eq!(ps.len(), 30);
        assert!(
            bowl(&best) < 0.2 * bowl(&WalkParams::default()),
            "{}",
            bowl(&best)
        );
        let (again, _) = run(3);
        assert_eq!(ps, again);
        let (other, _) = run(4);
        assert_ne!(ps, other);
    }

    #[test]
    fn recommends_by_posterior_mean_not_by_a_lucky_measurement() {
        // Noisy bowl: energy = bowl + noise, one outlier far away measured very low.
        let mut b = Bayes::new(start(5, 40));
        let mut rng = StdRng::seed_from_u64(9);
        let mut outlier = None;
        while !b.finished() {
            let p = b.propose();
            let mut e = bowl(&p) + 0.02 * normal(&mut rng);
            if b.iteration() == 3 {
                // One set of the first design measured lucky, far below its neighbors.
                e = bowl(&p) - 0.15;
                outlier = Some(p);
            }
            b.observe(e);
        }
        let (best, _) = b.best();
        assert_ne!(Some(best), outlier);
        // And it is truly better than the start, by half, under noise of a quarter of the
        // start's energy.
        assert!(
            bowl(&best) < 0.5 * bowl(&WalkParams::default()),
            "{}",
            bowl(&best)
        );
    }

    #[test]
    fn learns_from_its_prior_and_recommends_only_sets_inside_the_box() {
        // The prior: the initial set, sets along each axis through it (as the sweep measures),
        // one just outside the box that measured a little better than all of them.
        let s0 = start(2, 16);
        let b = s0.bounds;
        let mut prior = vec![(s0.initial, s0.e_initial, false)];
        for (i, (lo, hi)) in b.iter().enumerate() {
            for f in [0.1, 0.5, 0.9] {
                let p = s0.initial.with(i, lo + f * (hi - lo));
                prior.push((p, bowl(&p), false));
            }
        }
        let outside = s0.initial.with(0, b[0].1 + 5.0);
        let lowest = prior
            .iter()
            .map(|(_, e, _)| *e)
            .fold(f64::INFINITY, f64::min);
        prior.push((outside, lowest - 0.01, false));
        let n_prior = prior.len();
        let mut with = Bayes::new(Start {
            prior,
            ..start(2, 16)
        });
        assert_eq!(
            with.xs.len(),
            n_prior,
            "the initial set is not counted twice"
        );
        assert_eq!(with.best().0, WalkParams::default());
        let mut without = Bayes::new(start(2, 16));
        for b in [&mut with, &mut without] {
            while !b.finished() {
                let p = b.propose();
                b.observe(bowl(&p));
                assert_ne!(b.best().0, outside);
            }
        }
        // The prior shows the way: after the first design, it does better with it than without.
        assert!(
            bowl(&with.best().0) < bowl(&without.best().0),
            "{} vs {}",
            bowl(&with.best().0),
            bowl(&without.best().0)
        );
    }

    #[test]
    fn the_fall_model_rates_a_set_beside_a_fall_risky_and_a_far_one_not() {
        let mut f = FallModel::default();
        let x = [0.5; D];
        assert_eq!(f.risk(&x), FALL_PRIOR.0, "no falls yet: the prior");
        f.add(x, true);
        f.add([0.2; D], false);
        assert!(f.risk(&x) > MAX_FALL_RISK, "{}", f.risk(&x));
        assert!(f.risk(&[0.2; D]) < MAX_FALL_RISK);
        assert!(
            f.risk(&[0.9; D]) < 0.1,
            "far from every set tried: near the prior"
        );
    }

    /// Runs `opt` to its end: every `every`-th proposal (the last of each `every`) reports
    /// `fall_energy` as a fall (told or not), the others `energy` of the set. Returns the sets
    /// that fell.
    fn run_with_falls(
        opt: &mut Bayes,
        every: u32,
        fall_energy: f64,
        told: bool,
        energy: impl Fn(&WalkParams) -> f64,
    ) -> Vec<WalkParams> {
        let mut fallen = Vec::new();
        while !opt.finished() {
            let p = opt.propose();
            if opt.iteration() % every == every - 1 {
                fallen.push(p);
                opt.observe_outcome(fall_energy, told);
            } else {
                opt.observe(energy(&p));
            }
        }
        fallen
    }

    #[test]
    fn a_set_that_fell_is_never_recommended_however_good_its_energy() {
        // Every third proposal "falls" but reports a better energy than any walk: told of the
        // fall, the optimizer never recommends it; not told, it would.
        let run = |told: bool| {
            let mut opt = Bayes::new(start(11, 24));
            let fallen = run_with_falls(&mut opt, 3, -1.0, told, bowl);
            fallen.contains(&opt.best().0)
        };
        assert!(!run(true));
        assert!(run(false));
    }

    #[test]
    fn runners_up_are_the_models_next_choices_distinct_and_never_a_fall() {
        let mut opt = Bayes::new(start(7, 20));
        let fallen = run_with_falls(&mut opt, 5, -1.0, true, bowl);
        let best = opt.best().0;
        let ups = opt.runners_up(3);
        assert_eq!(ups.len(), 3);
        for (i, p) in ups.iter().enumerate() {
            assert_ne!(*p, best);
            assert!(!fallen.contains(p));
            assert!(!ups[..i].contains(p), "distinct");
        }
        // Best first by the model: each runner-up's expected energy is no better than the
        // recommended set's, and they come in order.
        let e = opt.expected();
        let at = |p: &WalkParams| e[opt.ps.iter().position(|q| q == p).unwrap()];
        assert!(ups.windows(2).all(|w| at(&w[0]) <= at(&w[1])));
        assert!(at(&best) <= at(&ups[0]));
        assert!(opt.runners_up(0).is_empty());
    }

    #[test]
    fn a_speed_is_weighed_by_the_chance_of_walking_a_tracking_error_is_not() {
        // Stage 1's energies are minus speeds: beside a fall a set's expected energy is its
        // mean times its chance of walking. Stage 2's are positive errors: a fall nearby
        // must not make a set look better (or worse) than its posterior mean says.
        for sign in [-1.0, 1.0] {
            let mut opt = Bayes::new(start(13, 20));
            let fall_energy = if sign < 0.0 { 0.0 } else { 1.0 };
            run_with_falls(&mut opt, 4, fall_energy, true, |p| {
                sign * (1.0 - bowl(p)).max(0.01).powi(2)
            });
            let e = opt.expected();
            for (i, (&m, x)) in opt.means.iter().zip(&opt.xs).enumerate() {
                if m < 0.0 {
                    let walks = 1.0 - opt.falls.risk(x);
                    assert!((e[i] - m * walks).abs() < 1e-12);
                } else {
                    assert_eq!(e[i], m);
                }
            }
            if sign > 0.0 {
                let (i, _) = opt.lowest_inside(&opt.means);
                assert_eq!(opt.rec.0, i, "stage 2 recommends by the posterior mean");
            }
        }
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
