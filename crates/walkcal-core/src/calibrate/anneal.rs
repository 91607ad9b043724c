//! Simulated annealing exactly as METHOD.md describes it, as a propose / observe state machine
//! (so that a logged run can be re-fed its energies to rebuild the state and RNG position).
//!
//! - acceptance of a change C from energy f_old to f: always when f <= f_old, otherwise with
//!   probability exp(-(f - f_old) / (eta T));
//! - T starts at T0 = 2.0 and falls by 10 % per iteration; an iteration makes 3 parameter
//!   changes: the change C it proposes (and the robot measures, once) moves 3 different
//!   parameters, chosen at random, each by dp_i = mu_i sqrt(T) rand(-1, 1) with
//!   mu_i = R(p_i) / (10 sqrt(T0)): at T0 a step is at most 10 % of the range. (Read so, the
//!   paper's "a good set after about 100 iterations, 10-15 minutes on the robot" is one
//!   measurement of 6-9 s per iteration, which is what a measurement costs here.);
//! - the best set evaluated so far is always kept;
//! - it stops when T falls below a threshold (the caller also stops on a robot-time budget).

use crate::gait::{N_PARAMS, WalkParams};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

/// Annealing constants; the defaults are the paper's.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AnnealConfig {
    /// Initial temperature T0.
    pub t0: f64,
    /// Temperature factor per iteration (0.9 = -10 %).
    pub cooling: f64,
    /// Parameters moved by each iteration's proposal (one evaluation per iteration).
    pub changes_per_iteration: u32,
    /// Energy scale eta: 0.01 for f_max, 0.0001 for f_min.
    pub eta: f64,
    /// Stop when T falls below this.
    pub t_min: f64,
    /// Largest step at T0 as a fraction of a parameter's range (0.1 in the paper).
    pub step_frac: f64,
}

impl AnnealConfig {
    /// The paper's constants for speed maximization (eta = 0.01). T_min = 1e-4 gives 94
    /// iterations, about 280 evaluations, the paper's "about 300".
    pub(crate) fn paper_max() -> Self {
        Self {
            t0: 2.0,
            cooling: 0.9,
            changes_per_iteration: 3,
            eta: 0.01,
            t_min: 1e-4,
            step_frac: 0.1,
        }
    }

    /// The paper's constants for response optimization (eta = 0.0001). Each stage-2
    /// evaluation costs two measurements, and the paper gives no stopping temperature for it:
    /// we stop at T = 0.2 (22 iterations). Speeds off their requests by about 0.02 m/s give
    /// f_min values near 4e-4 and changes of 1e-4 and more between neighboring sets; at
    /// T = 0.2 an uphill move of 1e-4 has probability exp(-5) and one of 4e-4 exp(-20):
    /// further moves are improbable.
    pub(crate) fn paper_min() -> Self {
        Self {
            eta: 1e-4,
            t_min: 0.2,
            ..Self::paper_max()
        }
    }

    /// Checks the constants; the error names the field at fault.
    pub fn validate(&self) -> Result<(), crate::BadOption> {
        let checks = [
            ("t0", self.t0, self.t0 > 0.0),
            (
                "cooling",
                self.cooling,
                self.cooling > 0.0 && self.cooling < 1.0,
            ),
            ("eta", self.eta, self.eta > 0.0),
            (
                "t_min",
                self.t_min,
                self.t_min > 0.0 && self.t_min < self.t0,
            ),
            (
                "step_frac",
                self.step_frac,
                self.step_frac > 0.0 && self.step_frac <= 1.0,
            ),
        ];
        for (name, v, ok) in checks {
            if !v.is_finite() || !ok {
                return Err(crate::BadOption(format!(
                    "annealing `{name}` = {v} is out of range"
                )));
            }
        }
        if self.changes_per_iteration == 0 {
            return Err(crate::BadOption(
                "annealing `changes_per_iteration` must be at least 1".into(),
            ));
        }
        Ok(())
    }

    /// Number of iterations until T < t_min.
    pub fn iterations(&self) -> u32 {
        ((self.t_min / self.t0).ln() / self.cooling.ln())
            .ceil()
            .max(0.0) as u32
    }
}

/// The acceptance rule: true when the change is taken.
pub fn accept(f_old: f64, f_new: f64, eta: f64, temperature: f64, u: f64) -> bool {
    f_new <= f_old || u < (-(f_new - f_old) / (eta * temperature)).exp()
}

/// mu_i = R(p_i) * step_frac / sqrt(T0): the step scale of each parameter.
pub(crate) fn step_scales(bounds: &[(f64, f64); N_PARAMS], cfg: &AnnealConfig) -> [f64; N_PARAMS] {
    bounds.map(|(lo, hi)| (hi - lo) * cfg.step_frac / cfg.t0.sqrt())
}

/// One proposal's outcome.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The proposal was accepted.
    pub accepted: bool,
    /// It is the best so far.
    pub new_best: bool,
}

/// The annealing state.
#[derive(Debug)]
pub(crate) struct Annealer {
    cfg: AnnealConfig,
    bounds: [(f64, f64); N_PARAMS],
    mu: [f64; N_PARAMS],
    rng: StdRng,
    current: WalkParams,
    e_current: f64,
    best: WalkParams,
    e_best: f64,
    temperature: f64,
    iteration: u32,
    pending: Option<WalkParams>,
    evaluations: u32,
}

impl Annealer {
    /// Starts from `initial` whose energy is `e_initial`, inside `bounds` (mm per parameter).
    pub fn new(
        cfg: AnnealConfig,
        bounds: [(f64, f64); N_PARAMS],
        initial: WalkParams,
        e_initial: f64,
        seed: u64,
    ) -> Self {
        Self {
            mu: step_scales(&bounds, &cfg),
            cfg,
            bounds,
            rng: StdRng::seed_from_u64(seed),
            current: initial,
            e_current: e_initial,
            best: initial,
            e_best: e_initial,
            temperature: cfg.t0,
            iteration: 0,
            pending: None,
            evaluations: 0,
        }
    }

    /// True once the temperature is below the threshold.
    pub fn finished(&self) -> bool {
        self.temperature < self.cfg.t_min
    }

    /// Current temperature.
    pub fn temperature(&self) -> f64 {
        self.temperature
    }

    /// Current iteration.
    pub fn iteration(&self) -> u32 {
        self.iteration
    }

    /// The current set and its energy.
    pub fn current(&self) -> (WalkParams, f64) {
        (self.current, self.e_current)
    }

    /// The best set so far and its energy.
    pub fn best(&self) -> (WalkParams, f64) {
        (self.best, self.e_best)
    }

    /// The next set to evaluate: the current one with `changes_per_iteration` different
    /// parameters, chosen at random, moved.
    pub(crate) fn propose(&mut self) -> WalkParams {
        if let Some(p) = self.pending {
            return p;
        }
        let n = (self.cfg.changes_per_iteration as usize).min(N_PARAMS);
        let mut which: Vec<usize> = (0..N_PARAMS).collect();
        let mut p = self.current;
        for k in 0..n {
            // A partial Fisher-Yates shuffle: n distinct parameters.
            let j = self.rng.random_range(k..N_PARAMS);
            which.swap(k, j);
            let i = which[k];
            let u: f64 = self.rng.random_range(-1.0..=1.0);
            let dp = self.mu[i] * self.temperature.sqrt() * u;
            let (lo, hi) = self.bounds[i];
            p = p.with(i, (p.get(i) + dp).clamp(lo, hi));
        }
        self.pending = Some(p);
        p
    }

    /// Feeds the energy of the pending proposal and applies the acceptance rule.
    pub fn observe(&mut self, energy: f64) -> Outcome {
        let p = self.pending.take().unwrap_or(self.current);
        self.evaluations += 1;
        let u: f64 = self.rng.random();
        let accepted = accept(self.e_current, energy, self.cfg.eta, self.temperature, u);
        if accepted {
            self.current = p;
            self.e_current = energy;
        }
        let new_best = energy < self.e_best;
        if new_best {
            self.best = p;
            self.e_best = energy;
        }
        self.iteration += 1;
        self.temperature *= self.cfg.cooling;
        Outcome { accepted, new_best }
    }
}

/// The response objective for an interval [v_l, v_u] with measured speeds s1 (at v_l) and s2
/// (at v_u): f_min = |(s1 - v_l)^2 - (s2 - v_u)^2|.
pub fn f_min(s1: f64, s2: f64, v_l: f64, v_u: f64) -> f64 {
    ((s1 - v_l).powi(2) - (s2 - v_u).powi(2)).abs()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::PARAM_SPECS;

    fn bounds() -> [(f64, f64); N_PARAMS] {
        PARAM_SPECS.map(|s| (s.min_mm, s.max_mm))
    }

    #[test]
    fn acceptance_rule() {
        // Downhill and level moves are always taken.
        assert!(accept(-0.2, -0.25, 0.01, 2.0, 0.999_999));
        assert!(accept(-0.2, -0.2, 0.01, 2.0, 0.999_999));
        // Uphill: with probability exp(-df / (eta T)).
        let p = (-0.01f64 / (0.01 * 2.0)).exp(); // df = 0.01 at T0
        assert!(accept(-0.2, -0.19, 0.01, 2.0, p - 1e-9));
        assert!(!accept(-0.2, -0.19, 0.01, 2.0, p + 1e-9));
        // Cold: practically never.
        assert!(!accept(-0.2, -0.19, 0.01, 1e-3, 1e-12));
    }

    #[test]
    fn step_sizes_are_ten_percent_of_the_range_at_t0() {
        let cfg = AnnealConfig::paper_max();
        let mu = step_scales(&bounds(), &cfg);
        for (m, s) in mu.iter().zip(PARAM_SPECS.iter()) {
            assert!((m * cfg.t0.sqrt() - 0.1 * s.range_mm()).abs() < 1e-9);
        }
        let mut a = Annealer::new(cfg, bounds(), WalkParams::default(), 0.0, 1);
        for _ in 0..200 {
            let t = a.temperature();
            let before = a.current().0.to_array();
            let after = a.propose().to_array();
            let changed: Vec<usize> = (0..N_PARAMS).filter(|&i| before[i] != after[i]).collect();
            // Three parameters move (one may stay put at a bound or by a zero draw).
            assert!(changed.len() <= 3);
            assert!(changed.len() >= 2, "{changed:?}");
            for i in changed {
                let limit = mu[i] * t.sqrt();
                assert!((after[i] - before[i]).abs() <= limit + 1e-9);
            }
            a.observe(1.0); // uphill: usually rejected, current stays
        }
    }

    #[test]
    fn temperature_falls_ten_percent_per_iteration_until_the_threshold() {
        let cfg = AnnealConfig::paper_max();
        let mut a = Annealer::new(cfg, bounds(), WalkParams::default(), 0.0, 2);
        let mut it = 0;
        while !a.finished() {
            assert!((a.temperature() - 2.0 * 0.9f64.powi(it)).abs() < 1e-12);
            assert_eq!(a.iteration(), it as u32);
            a.propose();
            a.observe(0.0);
            it += 1;
        }
        assert_eq!(it, 94);
        assert_eq!(cfg.iterations(), 94);
        assert!(a.temperature() < 1e-4 && a.temperature() / 0.9 >= 1e-4);
    }

    #[test]
    fn the_best_set_is_kept_even_when_lost() {
        let mut a = Annealer::new(
            AnnealConfig::paper_max(),
            bounds(),
            WalkParams::default(),
            0.0,
            3,
        );
        let good = a.propose();
        a.observe(-1.0);
        assert_eq!(a.best(), (good, -1.0));
        for _ in 0..50 {
            a.propose();
            a.observe(-0.9999); // slightly worse: often accepted while hot
        }
        assert_eq!(a.best(), (good, -1.0));
    }

    #[test]
    fn f_min_is_zero_for_equal_errors_at_both_ends() {
        assert!(f_min(0.12, 0.22, 0.1, 0.2) < 1e-12);
        assert!(f_min(0.08, 0.18, 0.1, 0.2) < 1e-12);
        // Order does not matter, and it is never negative.
        assert_eq!(f_min(0.1, 0.25, 0.1, 0.2), f_min(0.15, 0.2, 0.1, 0.2));
        assert!((f_min(0.1, 0.25, 0.1, 0.2) - 0.0025).abs() < 1e-12);
    }

    #[test]
    fn same_seed_same_proposals() {
        let run = |seed| {
            let mut a = Annealer::new(
                AnnealConfig::paper_max(),
                bounds(),
                WalkParams::default(),
                0.0,
                seed,
            );
            (0..30)
                .map(|k| {
                    let p = a.propose();
                    a.observe(-(k as f64 % 7.0) * 0.01);
                    p
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }
}
