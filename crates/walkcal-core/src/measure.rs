//! From mark timings to speeds: instant speed = mark spacing / time between two consecutive
//! accepted marks, a filter that rejects the intervals a missed mark (about twice its
//! neighbors), a false mark (about half) or an outlier produces, and the mean speed over each
//! `group` (3) accepted intervals (their distance over their total time) that the learner is
//! fed. The mean speed is fitted through the marks' times ([`fitted_speed`]) rather than
//! taken from the group's end marks: the camera's view bobs with the gait, which times each
//! mark early or late by a few centimeters, and the fit spreads that over every mark.
//!
//! The filter works on one pass (a run of marks with no turnaround inside): the intervals that
//! span a turnaround never exist, so they are never counted.

use serde::{Deserialize, Serialize};

/// Filter settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FilterConfig {
    /// Accepted instant speeds averaged into one measurement.
    pub group: usize,
    /// An interval this many times the reference or more (up to `missed_max`) is a missed mark.
    pub missed_min: f64,
    /// Upper end of the missed-mark band.
    pub missed_max: f64,
    /// An interval below this fraction of the reference is a false mark (or part of one).
    pub false_max: f64,
    /// Two short intervals whose sum is within this relative tolerance of the reference are the
    /// two halves of one interval split by a false mark.
    pub merge_tol: f64,
    /// Any other interval further than this (relative) from the reference is an outlier.
    pub outlier_tol: f64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            group: 3,
            missed_min: 1.6,
            missed_max: 2.6,
            false_max: 0.7,
            merge_tol: 0.25,
            outlier_tol: 0.3,
        }
    }
}

impl FilterConfig {
    /// Checks the settings; the error names the field at fault.
    pub fn validate(&self) -> Result<(), crate::BadOption> {
        if !(1..=20).contains(&self.group) {
            return Err(crate::BadOption(format!(
                "filter `group` = {} is outside 1..=20",
                self.group
            )));
        }
        let pos = [
            ("missed_min", self.missed_min),
            ("missed_max", self.missed_max),
            ("false_max", self.false_max),
            ("merge_tol", self.merge_tol),
            ("outlier_tol", self.outlier_tol),
        ];
        for (name, v) in pos {
            if !v.is_finite() || v <= 0.0 {
                return Err(crate::BadOption(format!(
                    "filter `{name}` = {v} must be a positive number"
                )));
            }
        }
        Ok(())
    }
}

/// Why an interval was not used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Rejection {
    /// About twice the reference: a mark was not seen.
    MissedMark,
    /// Short: a false mark split a real interval.
    FalseMark,
    /// Too far from the reference for any other reason.
    Outlier,
}

/// One interval between two marks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Interval {
    /// Robot time of the first mark, s.
    pub t0_s: f64,
    /// Robot time of the second mark, s.
    pub t1_s: f64,
    /// Instant speed: spacing / duration (m/s or rad/s).
    pub speed: f64,
    /// Why it was not used, if it was not.
    pub rejected: Option<Rejection>,
}

impl Interval {
    /// Duration, s.
    pub fn dt_s(&self) -> f64 {
        self.t1_s - self.t0_s
    }
}

/// The median of `v` (the mean of the middle two for an even count); None for none.
pub(crate) fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    Some(if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    })
}

/// Filters the marks of one pass. `reference_dt_s` is the expected interval if known (from
/// earlier passes); otherwise the median interval of the pass is used, which needs at least
/// three intervals to outvote one bad one.
pub(crate) fn filter_pass(
    times_s: &[f64],
    spacing: f64,
    reference_dt_s: Option<f64>,
    cfg: &FilterConfig,
) -> Vec<Interval> {
    let dts: Vec<f64> = times_s.windows(2).map(|w| w[1] - w[0]).collect();
    let mk = |a: usize, b: usize, rejected| Interval {
        t0_s: times_s[a],
        t1_s: times_s[b],
        speed: spacing / (times_s[b] - times_s[a]).max(1e-9),
        rejected,
    };
    let reference = match reference_dt_s.filter(|r| r.is_finite() && *r > 0.0) {
        Some(r) => r,
        // Fewer than three intervals and nothing to compare them with: none can be trusted.
        None if dts.len() < 3 => {
            return (0..dts.len())
                .map(|i| mk(i, i + 1, Some(Rejection::Outlier)))
                .collect();
        }
        None => median(&dts).expect("three or more intervals"),
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < dts.len() {
        let r = dts[i] / reference;
        if r < cfg.false_max {
            // A false mark: this interval and the next one should add up to one real interval.
            if i + 1 < dts.len() && ((dts[i] + dts[i + 1]) / reference - 1.0).abs() <= cfg.merge_tol
            {
                out.push(mk(i, i + 1, Some(Rejection::FalseMark)));
                out.push(mk(i + 1, i + 2, Some(Rejection::FalseMark)));
                out.push(mk(i, i + 2, None));
                i += 2;
            } else {
                out.push(mk(i, i + 1, Some(Rejection::FalseMark)));
                i += 1;
            }
            continue;
        }
        let rejected = if (cfg.missed_min..=cfg.missed_max).contains(&r) {
            Some(Rejection::MissedMark)
        } else if (r - 1.0).abs() > cfg.outlier_tol {
            Some(Rejection::Outlier)
        } else {
            None
        };
        out.push(mk(i, i + 1, rejected));
        i += 1;
    }
    out
}

/// The mean speed over accepted intervals, fitted to their marks' times: the intervals are
/// cut into chains (each interval beginning where the one before it ended), and one slope of
/// time against mark count is fitted through every chain by least squares, each chain with
/// its own start (the turnaround between two passes is never timed). Each mark's time jitters
/// by the view's bob over a stride, which swings successive marks early and late in turn: the
/// chain's end marks alone (distance over total time) carry all of it, the fit averages it
/// over every mark. Exact for marks that are exactly `spacing` apart in distance and equally
/// spaced in time; None without an interval.
pub(crate) fn fitted_speed(intervals: &[Interval], spacing: f64) -> Option<f64> {
    let mut num = 0.0;
    let mut den = 0.0;
    let mut chain: Vec<f64> = Vec::new();
    let mut close = |chain: &mut Vec<f64>| {
        let n = chain.len() as f64;
        if chain.len() >= 2 {
            let k_mean = (n - 1.0) / 2.0;
            let t_mean = chain.iter().sum::<f64>() / n;
            for (k, t) in chain.iter().enumerate() {
                num += (k as f64 - k_mean) * (t - t_mean);
                den += (k as f64 - k_mean).powi(2);
            }
        }
        chain.clear();
    };
    for iv in intervals {
        if chain.last() != Some(&iv.t0_s) {
            close(&mut chain);
            chain.push(iv.t0_s);
        }
        chain.push(iv.t1_s);
    }
    close(&mut chain);
    (den > 0.0 && num > 0.0).then(|| spacing * den / num)
}

/// The accepted instant speeds of a list of intervals, in order.
pub fn accepted_speeds(intervals: &[Interval]) -> Vec<f64> {
    intervals
        .iter()
        .filter(|iv| iv.rejected.is_none())
        .map(|iv| iv.speed)
        .collect()
}

/// Means of each `group` consecutive accepted speeds (non-overlapping groups).
pub fn group_means(speeds: &[f64], group: usize) -> Vec<f64> {
    speeds
        .chunks_exact(group.max(1))
        .map(|c| c.iter().sum::<f64>() / c.len() as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn times(dts: &[f64]) -> Vec<f64> {
        let mut t = vec![10.0];
        for d in dts {
            t.push(t.last().unwrap() + d);
        }
        t
    }

    #[test]
    fn clean_marks_give_spacing_over_time() {
        let t = times(&[1.0, 1.0, 1.0, 1.0]);
        let iv = filter_pass(&t, 0.2, None, &FilterConfig::default());
        assert_eq!(iv.len(), 4);
        assert!(
            iv.iter()
                .all(|i| i.rejected.is_none() && (i.speed - 0.2).abs() < 1e-12)
        );
    }

    #[test]
    fn a_missed_mark_doubles_an_interval_and_is_rejected() {
        let t = times(&[1.0, 1.02, 2.0, 0.98, 1.0]);
        let iv = filter_pass(&t, 0.2, None, &FilterConfig::default());
        let rej: Vec<_> = iv.iter().filter_map(|i| i.rejected).collect();
        assert_eq!(rej, vec![Rejection::MissedMark]);
        let acc = accepted_speeds(&iv);
        assert_eq!(acc.len(), 4);
        assert!(acc.iter().all(|s| (s - 0.2).abs() < 0.01));
    }

    #[test]
    fn a_false_mark_splits_an_interval_and_the_halves_are_merged() {
        let t = times(&[1.0, 0.4, 0.6, 1.0, 1.0]);
        let iv = filter_pass(&t, 0.2, None, &FilterConfig::default());
        let rej: Vec<_> = iv.iter().filter_map(|i| i.rejected).collect();
        assert_eq!(rej, vec![Rejection::FalseMark, Rejection::FalseMark]);
        let acc = accepted_speeds(&iv);
        assert_eq!(acc.len(), 4, "{iv:?}");
        assert!(acc.iter().all(|s| (s - 0.2).abs() < 1e-9));
    }

    #[test]
    fn an_outlier_is_rejected() {
        let t = times(&[1.0, 1.0, 1.45, 1.0, 1.0]);
        let iv = filter_pass(&t, 0.2, None, &FilterConfig::default());
        assert_eq!(iv[2].rejected, Some(Rejection::Outlier));
        assert_eq!(accepted_speeds(&iv).len(), 4);
    }

    #[test]
    fn too_few_intervals_without_a_reference_are_not_trusted() {
        let t = times(&[0.6]);
        let iv = filter_pass(&t, 0.2, None, &FilterConfig::default());
        assert_eq!(iv.len(), 1);
        assert_eq!(iv[0].rejected, Some(Rejection::Outlier));
        let iv = filter_pass(&t, 0.2, Some(0.62), &FilterConfig::default());
        assert_eq!(iv[0].rejected, None);
    }

    #[test]
    fn the_turnaround_is_never_an_interval() {
        // Two passes, filtered separately: the long gap between them is never measured.
        let a = times(&[1.0, 1.0, 1.0]);
        let b: Vec<f64> = times(&[1.0, 1.0, 1.0]).iter().map(|t| t + 20.0).collect();
        let mut all = filter_pass(&a, 0.2, None, &FilterConfig::default());
        all.extend(filter_pass(&b, 0.2, Some(1.0), &FilterConfig::default()));
        assert_eq!(all.len(), 6);
        assert!(all.iter().all(|i| i.dt_s() < 1.5));
    }

    fn iv(t0_s: f64, t1_s: f64) -> Interval {
        Interval {
            t0_s,
            t1_s,
            speed: 0.2 / (t1_s - t0_s),
            rejected: None,
        }
    }

    fn chain(times_s: &[f64]) -> Vec<Interval> {
        times_s.windows(2).map(|w| iv(w[0], w[1])).collect()
    }

    #[test]
    fn the_fitted_speed_of_evenly_timed_marks_is_spacing_over_interval() {
        let v = fitted_speed(&chain(&times(&[0.6, 0.6, 0.6])), 0.2).unwrap();
        assert!((v - 0.2 / 0.6).abs() < 1e-12);
        assert_eq!(fitted_speed(&[], 0.2), None);
    }

    #[test]
    fn the_fit_gives_each_pass_its_own_start() {
        // Two passes at the same speed with a 20-second turnaround between them: the gap is
        // never timed, whatever it is.
        let mut ivs = chain(&times(&[0.5, 0.5]));
        ivs.extend(chain(
            &times(&[0.5, 0.5, 0.5])
                .iter()
                .map(|t| t + 20.0)
                .collect::<Vec<_>>(),
        ));
        let v = fitted_speed(&ivs, 0.2).unwrap();
        assert!((v - 0.4).abs() < 1e-12, "{v}");
    }

    #[test]
    fn the_fit_spreads_a_bobbing_view_over_every_mark() {
        // Marks timed alternately 2 frames early and late (the view bobbing with the stride)
        // at 0.2 m in 0.6 s: the group's end marks alone are both off (+- 1/15 s over 1.8 s,
        // 7 % slow); the fit through all four marks is much closer.
        let jitter = 2.0 / 30.0;
        let t: Vec<f64> = (0..4)
            .map(|k| 0.6 * k as f64 + if k % 2 == 0 { -jitter } else { jitter })
            .collect();
        let ivs = chain(&t);
        let ends = 0.2 * 3.0 / (t[3] - t[0]);
        let fit = fitted_speed(&ivs, 0.2).unwrap();
        let truth = 0.2 / 0.6;
        assert!((ends / truth - 1.0).abs() > 0.06, "{ends}");
        assert!((fit / truth - 1.0).abs() < 0.045, "{fit}");
        assert!((fit / truth - 1.0).abs() < 0.65 * (ends / truth - 1.0).abs());
    }

    #[test]
    fn groups_of_three() {
        assert_eq!(
            group_means(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], 3),
            vec![2.0, 5.0]
        );
    }
}
