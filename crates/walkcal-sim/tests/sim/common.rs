//! Helpers shared by the simulator's tests.

use walkcal_sim::simwalk::{PassSpeed, WalkReport};

/// A set that tipped the simulated robot over in calibrations on hard (from a full
/// calibration's log): without the fall guard it falls within seconds at 0.3 m/s.
pub fn tipping_set() -> walkcal_core::gait::WalkParams {
    walkcal_core::gait::WalkParams {
        hf_mm: 101.2,
        hb_mm: 94.8,
        hdf_mm: 16.8,
        hdb_mm: 14.1,
        fso_mm: 1.2,
        bso_mm: -1.9,
        ffo_mm: -1.9,
        bfo_mm: 20.7,
    }
}

/// The walk's passes use its intervals, each once, in walking order, and their speeds,
/// weighted by the time each pass's intervals span, are the walk's mean speeds.
pub fn passes_make_up_the_means(r: &WalkReport) {
    let n: usize = r.passes.iter().map(|p| p.intervals_used).sum();
    assert_eq!(n, r.intervals_used, "{:?}", r.passes);
    assert!(
        r.passes.windows(2).all(|w| w[0].start_s < w[1].start_s),
        "{:?}",
        r.passes
    );
    // The marks are evenly spaced: a pass's intervals span a time proportional to this.
    let span = |p: &PassSpeed| p.intervals_used as f64 / p.mark_speed;
    let total: f64 = r.passes.iter().map(span).sum();
    let mark: f64 = r.passes.iter().map(|p| p.mark_speed * span(p)).sum::<f64>() / total;
    let truth: f64 = r
        .passes
        .iter()
        .map(|p| p.truth_speed * span(p))
        .sum::<f64>()
        / total;
    for (of_passes, mean) in [(mark, r.mark_speed_mean), (truth, r.truth_speed_mean)] {
        assert!(
            (of_passes - mean).abs() < 1e-9 * mean,
            "{of_passes} vs {mean}: {:?}",
            r.passes
        );
    }
}
