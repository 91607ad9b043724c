//! The optimizers behind stage 1 (speed maximization) and stage 2 (response optimization), all
//! behind one propose / observe interface, so that measuring, logging, the robot-time budget
//! and resuming (a resumed run re-derives every proposal from the seed and the logged
//! energies) work the same whatever optimizer runs.
//!
//! - [`OptimizerKind::Anneal`]: the paper's simulated annealing, exactly ([`super::anneal`]).
//! - [`OptimizerKind::Random`]: uniform random search in the stage-0 box, the floor any
//!   optimizer must beat.
//! - [`OptimizerKind::Cmaes`]: CMA-ES from the `cmaes` crate ([`super::cma`]).
//! - [`OptimizerKind::Bayes`]: Bayesian optimization, a Gaussian process with a noise term and
//!   expected improvement ([`super::bayes`], [`super::gp`]).
//!
//! Every optimizer works on the same box (the stage-0 bounds), starts from the same set and
//! keeps the best set evaluated so far.

use super::anneal::{AnnealConfig, Annealer, Outcome};
use crate::gait::{N_PARAMS, WalkParams};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// Which optimizer runs stages 1 and 2.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OptimizerKind {
    /// The paper's simulated annealing (the reference; logs written before optimizers could
    /// be chosen were all made with it).
    #[default]
    Anneal,
    /// Uniform random search in the box.
    Random,
    /// CMA-ES.
    Cmaes,
    /// Gaussian-process Bayesian optimization with expected improvement.
    Bayes,
}

impl OptimizerKind {
    /// Every optimizer, the reference first.
    pub const ALL: [OptimizerKind; 4] = [Self::Anneal, Self::Random, Self::Cmaes, Self::Bayes];

    /// The optimizer `walkcal calibrate` uses unless told otherwise: the one that reached 98 %
    /// of the best-known speed soonest in `walkcal bench optimizers` (README, "Optimizers").
    pub const RECOMMENDED: OptimizerKind = OptimizerKind::Bayes;

    /// The name on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Anneal => "anneal",
            Self::Random => "random",
            Self::Cmaes => "cmaes",
            Self::Bayes => "bayes",
        }
    }

    /// How many of the optimizer's runners-up race in stage 1's confirmation (see
    /// [`Optimizer::runners_up`]): the Bayesian optimizer's model ranks its sets, the others
    /// offer none.
    pub fn runners_up_raced(self) -> usize {
        match self {
            Self::Bayes => super::OPTIMIZER_RUNNERS_UP,
            Self::Anneal | Self::Random | Self::Cmaes => 0,
        }
    }

    /// Proposals of a stage run by this optimizer, where `anneal` is the annealing schedule
    /// that stage would have had: the annealer stops when cold (its schedule's iterations);
    /// the others get a share of that, their own stopping rule (see each).
    pub fn proposals(self, anneal: &AnnealConfig) -> u32 {
        let n = anneal.iterations().max(1);
        match self {
            Self::Anneal | Self::Random => n,
            // Half the annealing's proposals: the robot time a faster default is meant to save
            // (README, "Optimizers"; not tuned on the benchmark).
            Self::Cmaes | Self::Bayes => n.div_ceil(2).max(4),
        }
    }
}

impl std::fmt::Display for OptimizerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for OptimizerKind {
    type Err = crate::BadOption;
    fn from_str(s: &str) -> Result<Self, crate::BadOption> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| {
                crate::BadOption(format!(
                    "--optimizer {s} is not one of anneal, random, cmaes, bayes"
                ))
            })
    }
}

/// A propose / observe optimizer of energies (lower is better) over walk parameter sets.
pub trait Optimizer: Send {
    /// The next set to measure (the same set until it is observed).
    fn propose(&mut self) -> WalkParams;
    /// Feeds the energy of the pending proposal.
    fn observe(&mut self, energy: f64) -> Outcome;
    /// Feeds the energy of the pending proposal and whether the robot fell (or did not walk)
    /// with it. By default a fall is just its energy (the worst there is: speed 0 in stage 1,
    /// 1 in stage 2); an optimizer that models the risk of a fall overrides this.
    fn observe_outcome(&mut self, energy: f64, fell: bool) -> Outcome {
        let _ = fell;
        self.observe(energy)
    }
    /// True when the optimizer has nothing more to propose.
    fn finished(&self) -> bool;
    /// The best set evaluated so far and its energy.
    fn best(&self) -> (WalkParams, f64);
    /// The set the search stands on and its energy (the annealer's current set; the best set
    /// for the others).
    fn current(&self) -> (WalkParams, f64);
    /// Proposals observed so far.
    fn iteration(&self) -> u32;
    /// The search's scale, for the trace: the annealer's temperature, CMA-ES's step size,
    /// the share of the budget left for the others.
    fn scale(&self) -> f64;
    /// Why it finished, for the log.
    fn stop_reason(&self) -> &'static str {
        "done"
    }
    /// The optimizer's next choices after [`Optimizer::best`], best first, at most `k`, none
    /// of them the best (the Bayesian optimizer's ranking by its model; none for the others,
    /// whose own ranking is their measurements').
    fn runners_up(&self, _k: usize) -> Vec<WalkParams> {
        Vec::new()
    }
    /// Whether a measurement that beats the best should be measured again before the
    /// optimizer sees it (the calibration's `recheck_new_best`); false for an optimizer that
    /// models the noise itself.
    fn recheck_new_best(&self) -> bool {
        true
    }
}

/// Everything an optimizer is built from.
#[derive(Debug, Clone)]
pub struct Start {
    /// The box, per parameter (mm).
    pub bounds: [(f64, f64); N_PARAMS],
    /// The set to start from.
    pub initial: WalkParams,
    /// Its energy.
    pub e_initial: f64,
    /// The seed of every random choice.
    pub seed: u64,
    /// Proposals at most.
    pub proposals: u32,
    /// Sets measured before the stage, with their energies and whether the robot fell (or did
    /// not walk) with them (stage 1: the sweep's), for an optimizer that can learn from them
    /// (the Bayesian one); may be empty.
    pub prior: Vec<(WalkParams, f64, bool)>,
}

/// Builds the optimizer `kind` for a stage whose annealing schedule would be `anneal`.
pub fn build(kind: OptimizerKind, anneal: &AnnealConfig, start: Start) -> Box<dyn Optimizer> {
    match kind {
        OptimizerKind::Anneal => Box::new(Annealer::new(
            *anneal,
            start.bounds,
            start.initial,
            start.e_initial,
            start.seed,
        )),
        OptimizerKind::Random => Box::new(RandomSearch::new(start)),
        OptimizerKind::Cmaes => Box::new(super::cma::Cmaes::new(start)),
        OptimizerKind::Bayes => Box::new(super::bayes::Bayes::new(start)),
    }
}

impl Optimizer for Annealer {
    fn propose(&mut self) -> WalkParams {
        Annealer::propose(self)
    }
    fn observe(&mut self, energy: f64) -> Outcome {
        Annealer::observe(self, energy)
    }
    fn finished(&self) -> bool {
        Annealer::finished(self)
    }
    fn best(&self) -> (WalkParams, f64) {
        Annealer::best(self)
    }
    fn current(&self) -> (WalkParams, f64) {
        Annealer::current(self)
    }
    fn iteration(&self) -> u32 {
        Annealer::iteration(self)
    }
    fn scale(&self) -> f64 {
        self.temperature()
    }
    fn stop_reason(&self) -> &'static str {
        "temperature"
    }
}

/// Maps a set into the unit cube of the box (0 = lower bound, 1 = upper bound).
pub(crate) fn to_unit(p: &WalkParams, bounds: &[(f64, f64); N_PARAMS]) -> [f64; N_PARAMS] {
    let a = p.to_array();
    std::array::from_fn(|i| {
        let (lo, hi) = bounds[i];
        if hi > lo {
            (a[i] - lo) / (hi - lo)
        } else {
            0.5
        }
    })
}

/// Maps a point of the unit cube back into the box; coordinates outside [0, 1] are clamped.
pub(crate) fn from_unit(u: &[f64], bounds: &[(f64, f64); N_PARAMS]) -> WalkParams {
    let mut p = WalkParams::default();
    for (i, &(lo, hi)) in bounds.iter().enumerate() {
        let x = u.get(i).copied().unwrap_or(0.5);
        let x = if x.is_finite() {
            x.clamp(0.0, 1.0)
        } else {
            0.5
        };
        p = p.with(i, lo + x * (hi - lo));
    }
    p
}

/// The best-so-far bookkeeping of the optimizers that have no current set of their own.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Incumbent {
    pub best: WalkParams,
    pub e_best: f64,
    pub observed: u32,
    pub proposals: u32,
}

impl Incumbent {
    pub fn new(start: &Start) -> Self {
        Self {
            best: start.initial,
            e_best: start.e_initial,
            observed: 0,
            proposals: start.proposals,
        }
    }

    /// Records an evaluated set (taken when it is the new best).
    pub fn record(&mut self, p: WalkParams, energy: f64) -> Outcome {
        self.observed += 1;
        let new_best = energy < self.e_best;
        if new_best {
            self.best = p;
            self.e_best = energy;
        }
        Outcome {
            accepted: new_best,
            new_best,
        }
    }

    /// All proposals made.
    pub fn spent(&self) -> bool {
        self.observed >= self.proposals
    }

    /// The share of the proposals left.
    pub(crate) fn left_share(&self) -> f64 {
        1.0 - self.observed as f64 / self.proposals.max(1) as f64
    }
}

/// The [`Optimizer`] methods that read an `inc: Incumbent` field: the best set, the current
/// set (the best) and the proposals observed.
macro_rules! incumbent_accessors {
    () => {
        fn best(&self) -> (WalkParams, f64) {
            (self.inc.best, self.inc.e_best)
        }
        fn current(&self) -> (WalkParams, f64) {
            (self.inc.best, self.inc.e_best)
        }
        fn iteration(&self) -> u32 {
            self.inc.observed
        }
    };
}
pub(crate) use incumbent_accessors;

/// Uniform random search in the box: every proposal is drawn afresh, independent of what was
/// measured. Stops after its proposals.
#[derive(Debug)]
pub(crate) struct RandomSearch {
    start: Start,
    rng: StdRng,
    pending: Option<WalkParams>,
    inc: Incumbent,
}

impl RandomSearch {
    /// A random search over `start.bounds`.
    pub fn new(start: Start) -> Self {
        Self {
            rng: StdRng::seed_from_u64(start.seed),
            pending: None,
            inc: Incumbent::new(&start),
            start,
        }
    }
}

impl Optimizer for RandomSearch {
    fn propose(&mut self) -> WalkParams {
        if let Some(p) = self.pending {
            return p;
        }
        let u: [f64; N_PARAMS] = std::array::from_fn(|_| self.rng.random_range(0.0..=1.0));
        let p = from_unit(&u, &self.start.bounds);
        self.pending = Some(p);
        p
    }
    fn observe(&mut self, energy: f64) -> Outcome {
        let p = self.pending.take().unwrap_or(self.inc.best);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::PARAM_SPECS;

    fn start(seed: u64) -> Start {
        Start {
            bounds: PARAM_SPECS.map(|s| (s.min_mm + 1.0, s.max_mm - 1.0)),
            initial: WalkParams::default(),
            e_initial: 0.0,
            seed,
            proposals: 50,
            prior: Vec::new(),
        }
    }

    #[test]
    fn names_parse_back_and_unknown_names_are_refused() {
        for k in OptimizerKind::ALL {
            assert_eq!(k.name().parse::<OptimizerKind>(), Ok(k));
        }
        let e = "simplex".parse::<OptimizerKind>().unwrap_err();
        assert!(e.0.contains("--optimizer simplex"), "{e}");
    }

    #[test]
    fn the_unit_cube_maps_onto_the_box_and_back() {
        let b = start(1).bounds;
        let p = WalkParams::default();
        let back = from_unit(&to_unit(&p, &b), &b);
        for i in 0..N_PARAMS {
            assert!((back.get(i) - p.get(i)).abs() < 1e-9);
        }
        // Outside the cube: clamped onto the box's faces.
        let q = from_unit(&[-1.0, 2.0, 0.5, 0.5, 0.5, 0.5, 0.5, f64::NAN], &b);
        assert_eq!(q.get(0), b[0].0);
        assert_eq!(q.get(1), b[1].1);
        assert_eq!(q.get(7), 0.5 * (b[7].0 + b[7].1));
    }

    #[test]
    fn random_search_stays_in_the_box_keeps_its_best_and_stops() {
        let run = |seed| {
            let mut s = start(seed);
            s.e_initial = f64::INFINITY;
            let mut r = RandomSearch::new(s);
            let mut ps = Vec::new();
            while !r.finished() {
                let p = r.propose();
                assert_eq!(r.propose(), p, "the same set until observed");
                for (i, (lo, hi)) in start(seed).bounds.iter().enumerate() {
                    assert!(p.get(i) >= *lo && p.get(i) <= *hi);
                }
                // Energy: the first parameter (lower is better).
                r.observe(p.get(0));
                ps.push(p);
            }
            let lowest = ps.iter().map(|p| p.get(0)).fold(f64::INFINITY, f64::min);
            assert_eq!(r.best().1, lowest);
            ps
        };
        assert_eq!(run(1).len(), 50);
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
    }
}
