//! CMA-ES (the `cmaes` crate) as a propose / observe optimizer.
//!
//! The crate drives its own loop and calls an objective function; a calibration must measure
//! one set at a time on the robot, between which it logs, checks the budget and may stop. So
//! the crate's loop runs on a thread of its own whose objective function hands each sampled
//! point over a rendezvous channel and waits for its energy: the crate sees an ordinary
//! sequential objective, the calibration an ordinary propose / observe optimizer. Proposals
//! depend only on the seed and the energies fed back, so a run is reproducible and a resumed
//! run re-derives it.
//!
//! The search runs in the unit cube of the stage-0 box; a sample outside the cube is measured
//! at its clamped point and penalized by its squared distance to the cube (scaled to the
//! initial energy), which keeps the distribution inside. The `cmaes` crate brings its own
//! (older) nalgebra and rand: only plain `f64` slices cross that boundary.

use super::anneal::Outcome;
use super::optimizer::{Incumbent, Optimizer, Start, from_unit, incumbent_accessors, to_unit};
use crate::gait::WalkParams;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::thread::JoinHandle;

/// Step size at the start, in units of the box (0.15: a sample moves each parameter by about
/// 15 % of its usable range).
pub const SIGMA0: f64 = 0.15;
/// Samples per generation (the crate's default for 8 dimensions is 10; fewer give more
/// generations in a field-sized budget).
pub(crate) const POPULATION: usize = 8;

/// CMA-ES over the stage-0 box.
pub struct Cmaes {
    start: Start,
    inc: Incumbent,
    /// The point the CMA-ES thread waits to have measured (None: it has stopped).
    next: Option<Vec<f64>>,
    pending: Option<WalkParams>,
    ask: Receiver<Vec<f64>>,
    tell: Option<SyncSender<f64>>,
    sigma_bits: Arc<AtomicU64>,
    worker: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Cmaes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Cmaes")
            .field("observed", &self.inc.observed)
            .field("e_best", &self.inc.e_best)
            .finish()
    }
}

/// How far outside the unit cube a point is, squared.
fn outside_sq(x: &[f64]) -> f64 {
    x.iter().map(|v| (v - v.clamp(0.0, 1.0)).powi(2)).sum()
}

impl Cmaes {
    /// Starts the CMA-ES thread at `start.initial` with step size [`SIGMA0`].
    pub fn new(start: Start) -> Self {
        let (ask_tx, ask) = sync_channel::<Vec<f64>>(0);
        let (tell, tell_rx) = sync_channel::<f64>(0);
        let sigma_bits = Arc::new(AtomicU64::new(SIGMA0.to_bits()));
        let x0: Vec<f64> = to_unit(&start.initial, &start.bounds).to_vec();
        let penalty = start.e_initial.abs().max(1e-4);
        let (seed, budget) = (start.seed, start.proposals as usize);
        let sigma = sigma_bits.clone();
        let worker = std::thread::Builder::new()
            .name("cmaes".into())
            .spawn(move || {
                // NaN ends the crate's run: returned once the calibration has gone.
                let objective = move |x: &cmaes::DVector<f64>| -> f64 {
                    let x = x.as_slice();
                    if ask_tx.send(x.to_vec()).is_err() {
                        return f64::NAN;
                    }
                    match tell_rx.recv() {
                        Ok(e) => e + penalty * outside_sq(x),
                        Err(_) => f64::NAN,
                    }
                };
                let Ok(mut cma) = cmaes::CMAESOptions::new(x0, SIGMA0)
                    .population_size(POPULATION)
                    .seed(seed)
                    .max_function_evals(budget.max(1))
                    .build(objective)
                else {
                    return;
                };
                loop {
                    sigma.store(cma.sigma().to_bits(), Ordering::Relaxed);
                    if cma.next().is_some() {
                        break;
                    }
                }
            })
            .ok();
        let next = worker.as_ref().and_then(|_| ask.recv().ok());
        Self {
            inc: Incumbent::new(&start),
            start,
            next,
            pending: None,
            ask,
            tell: Some(tell),
            sigma_bits,
            worker,
        }
    }
}

impl Optimizer for Cmaes {
    fn propose(&mut self) -> WalkParams {
        if let Some(p) = self.pending {
            return p;
        }
        let p = match &self.next {
            Some(x) => from_unit(x, &self.start.bounds),
            None => self.inc.best,
        };
        self.pending = Some(p);
        p
    }

    fn observe(&mut self, energy: f64) -> Outcome {
        let p = self.pending.take().unwrap_or(self.inc.best);
        let outcome = self.inc.record(p, energy);
        if self.next.take().is_some() {
            let sent = self.tell.as_ref().is_some_and(|t| t.send(energy).is_ok());
            if sent && self.inc.observed < self.start.proposals {
                self.next = self.ask.recv().ok();
            }
        }
        outcome
    }

    fn finished(&self) -> bool {
        self.next.is_none() || self.inc.spent()
    }

    incumbent_accessors!();

    fn scale(&self) -> f64 {
        f64::from_bits(self.sigma_bits.load(Ordering::Relaxed))
    }
}

impl Drop for Cmaes {
    fn drop(&mut self) {
        // Closing both channels makes the thread's objective return NaN, which ends its run.
        self.tell = None;
        let (_, dead) = sync_channel(0);
        drop(std::mem::replace(&mut self.ask, dead));
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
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
            e_initial: 1.0,
            seed,
            proposals,
            prior: Vec::new(),
        }
    }

    /// A bowl in the unit cube with its floor at 0.3 in every coordinate.
    fn bowl(p: &WalkParams) -> f64 {
        let u = to_unit(p, &PARAM_SPECS.map(|s| (s.min_mm, s.max_mm)));
        u.iter().map(|x| (x - 0.3).powi(2)).sum()
    }

    #[test]
    fn minimizes_a_bowl_inside_the_box_and_stops_at_its_budget() {
        let mut c = Cmaes::new(start(4, 400));
        let first = bowl(&c.propose());
        let mut n = 0;
        while !c.finished() {
            let p = c.propose();
            for (i, s) in PARAM_SPECS.iter().enumerate() {
                assert!(p.get(i) >= s.min_mm - 1e-9 && p.get(i) <= s.max_mm + 1e-9);
            }
            c.observe(bowl(&p));
            n += 1;
        }
        assert_eq!(n, 400);
        assert!(c.best().1 < 1e-3 && c.best().1 < first, "{:?}", c.best());
    }

    #[test]
    fn same_seed_and_energies_give_the_same_proposals() {
        let run = |seed| {
            let mut c = Cmaes::new(start(seed, 30));
            (0..30)
                .map(|_| {
                    let p = c.propose();
                    c.observe(bowl(&p));
                    p
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(9), run(9));
        assert_ne!(run(9), run(10));
    }

    #[test]
    fn dropping_it_mid_generation_ends_its_thread() {
        let mut c = Cmaes::new(start(1, 100));
        for _ in 0..3 {
            let p = c.propose();
            c.observe(bowl(&p));
        }
        drop(c); // must not hang
    }
}
