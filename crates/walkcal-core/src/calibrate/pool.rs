//! Pooling: a robot of the same build on the same surface starts from what another robot's
//! calibration learned, so that it needs less field time. From the first robot's log it takes
//! the sweep's box, every measurement of its sweep and stage 1 (set and speed) and the set its
//! stage 1 handed over. The second robot skips the sweep: it walks that set once, shifts the
//! first robot's speeds by the difference it sees there (two robots of one build differ by an
//! offset more than by the shape of their speed landscapes), gives them to its stage-1
//! optimizer as what it knows, makes a share of the optimizer's proposals, and confirms what it
//! found in its own race, the pooled set among the candidates (as the start). What is handed
//! over is confirmed on the second robot alone.

use super::CalibError;
use crate::event::{Event, StageKind};
use crate::gait::{N_PARAMS, PARAM_SPECS, WalkMode, WalkParams};
use crate::session::log::Log;
use serde::{Deserialize, Serialize};

/// What a robot takes from another robot's calibration (kept in its log header's options, so
/// that its run can be reviewed and resumed from its own log).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Pooled {
    /// The log it came from, as given.
    pub from: String,
    /// The robot of that log (its spec).
    pub robot: String,
    /// The box of stages 1 and 2 the first robot's sweep found, per parameter (mm).
    pub bounds: [(f64, f64); N_PARAMS],
    /// The set the first robot's stage 1 handed over.
    pub best: WalkParams,
    /// Its confirmed speed on the first robot.
    pub best_speed: f64,
    /// The default set's speed on the first robot (its sweep's first measurement).
    pub initial_speed: f64,
    /// Every measurement of the first robot's sweep and stage 1: the set and its speed (0 for
    /// a walk that fell or failed).
    pub samples: Vec<(WalkParams, f64)>,
    /// The share of its stage-1 optimizer's proposals the pooled robot makes.
    pub proposals_frac: f64,
}

/// The share of stage 1's proposals a pooled robot makes: half, the other robot's measurements
/// standing in for the rest.
pub const POOLED_PROPOSALS_FRAC: f64 = 0.5;

impl Pooled {
    /// What `log` (a calibration of `mode` on `surface`, `path` naming it in errors) gives a
    /// robot of the same build; refused when the log is of another kind, mode or surface, or
    /// its stage 1 did not hand over a set.
    pub fn from_log(
        path: &str,
        log: &Log,
        mode: WalkMode,
        surface: &str,
    ) -> Result<Self, CalibError> {
        let bad = |why: String| {
            Err(CalibError::BadOption(crate::BadOption(format!(
                "--pool-from {path}: {why}"
            ))))
        };
        let h = &log.header;
        if h.command != "calibrate" {
            return bad(format!("it is a {} log, not a calibration's", h.command));
        }
        if h.mode != mode {
            return bad(format!("it calibrated {} walking, not {mode}", h.mode));
        }
        if h.surface.name != surface {
            return bad(format!(
                "it calibrated on {}, not on {surface}",
                h.surface.name
            ));
        }
        let mut stage: Option<StageKind> = None;
        let mut params = WalkParams::default();
        let mut samples = Vec::new();
        let mut bounds: [(f64, f64); N_PARAMS] = PARAM_SPECS.map(|s| (s.min_mm, s.max_mm));
        let mut best: Option<(WalkParams, f64)> = None;
        let mut initial_speed = None;
        for r in &log.records {
            match &r.event {
                Event::StageStarted { stage: s, .. } => stage = Some(*s),
                Event::ParamsSent { params: p, .. } => params = *p,
                Event::Measured {
                    value,
                    fell,
                    stumbled,
                    ..
                } if matches!(stage, Some(StageKind::Sweep | StageKind::Maximize)) => {
                    let v = if *fell || *stumbled { 0.0 } else { *value };
                    initial_speed.get_or_insert(v);
                    samples.push((params, v));
                }
                Event::Note { message } if stage == Some(StageKind::Sweep) => {
                    if let Some((i, b)) = usable_span(message) {
                        bounds[i] = b;
                    }
                }
                Event::BestConfirmed {
                    params: p, speed, ..
                } => best = Some((*p, *speed)),
                _ => {}
            }
        }
        let Some((best, best_speed)) = best else {
            return bad("its stage 1 did not hand over a set (the run ended before)".into());
        };
        Ok(Self {
            from: path.to_string(),
            robot: h.robot.clone(),
            bounds,
            best,
            best_speed,
            initial_speed: initial_speed.unwrap_or(0.0),
            samples,
            proposals_frac: POOLED_PROPOSALS_FRAC,
        })
    }
}

/// The parameter and span of a sweep's note "hf usable 81.0..114.0 mm".
fn usable_span(note: &str) -> Option<(usize, (f64, f64))> {
    let (name, rest) = note.split_once(" usable ")?;
    let span = rest.strip_suffix(" mm")?;
    let (lo, hi) = span.split_once("..")?;
    let i = PARAM_SPECS.iter().position(|s| s.name == name)?;
    Some((i, (lo.parse().ok()?, hi.parse().ok()?)))
}

#[cfg(test)]
mod tests {
    //! A sweep's note reads back to the span it was written from (at its 0.1 mm), and only
    //! such notes do. On scripted robots of one build (the same speed landscape, the second
    //! 0.012 m/s slower): the pooled robot reaches its confirmed stage-1 set in at most 60 % of
    //! the first robot's robot time, and that set walks as fast on it as the first robot's
    //! set does (within 2 %); a log of another mode is refused with the option named.
    use super::*;
    use crate::calibrate::{CalibrationOptions, NoProgress, run};
    use crate::robot::fake::{FakeRobot, Script, Walked};
    use crate::session::JsonlSink;
    use crate::session::log::{LogHeader, parse_log};
    use crate::venue::surface::Surface;
    use std::sync::Arc;

    #[test]
    fn a_sweep_note_reads_back_to_its_span() {
        assert_eq!(
            usable_span("hdb usable 2.0..40.0 mm"),
            Some((3, (2.0, 40.0)))
        );
        assert_eq!(
            usable_span("bfo usable -50.0..-12.5 mm"),
            Some((7, (-50.0, -12.5)))
        );
        assert_eq!(usable_span("robot fell over"), None);
        assert_eq!(usable_span("xx usable 1.0..2.0 mm"), None);
    }

    /// A broad hill with ripples on it, `slower` below the first robot's; front feet lifted
    /// 14 mm or more above the default fall after 2 s.
    fn speed(p: &WalkParams, slower: f64) -> f64 {
        let d = WalkParams::default();
        let hill: f64 = (0..N_PARAMS)
            .map(|i| ((p.get(i) - d.get(i)) / PARAM_SPECS[i].range_mm() - 0.1).powi(2))
            .sum();
        let ripple = 0.01 * (0.37 * p.hf_mm + 0.23 * p.ffo_mm + 0.11 * p.bso_mm).sin();
        (0.30 - 0.2 * hill + ripple - slower).max(0.02)
    }

    fn robot(slower: f64) -> FakeRobot {
        let script: Script = Arc::new(move |p: &WalkParams, v: f64| Walked {
            speed: speed(p, slower).min(v + 0.05),
            falls_after_s: (p.hdf_mm >= WalkParams::default().hdf_mm + 14.0).then_some(2.0),
            stumbles_after_s: None,
            loses_line_after_s: None,
        });
        FakeRobot::new(WalkMode::Forward, 11, 0.2, script)
    }

    /// Runs `opts` on `r`: the log's bytes (header first) and the robot time to stage 1's
    /// confirmed set, s, and that set.
    fn calibrate(r: &mut FakeRobot, opts: &CalibrationOptions) -> (Vec<u8>, f64, WalkParams) {
        let header = LogHeader::new(
            "fake",
            Surface::hard(),
            opts.mode,
            opts.seed,
            opts.clone(),
            std::path::Path::new("p.toml"),
            true,
        );
        let mut sink = JsonlSink::new(Vec::new(), &header).unwrap();
        let mut events = crate::event::VecSink::default();
        run(
            r,
            0.2,
            opts,
            &mut crate::event::Tee(&mut sink, &mut events),
            &mut NoProgress,
        )
        .unwrap();
        let mut used = 0.0;
        for (_, e) in &events.0 {
            match e {
                Event::Measured { robot_seconds, .. } => used += robot_seconds,
                Event::BestConfirmed { params, .. } => return (sink.into_inner(), used, *params),
                _ => {}
            }
        }
        panic!("stage 1 confirmed no set");
    }

    #[test]
    fn a_pooled_robot_needs_at_most_60_percent_of_the_robot_time_for_as_fast_a_set() {
        let mode = WalkMode::Forward;
        // The protocol and optimiser `walkcal calibrate` runs by default.
        let opts = CalibrationOptions {
            optimizer: crate::calibrate::optimizer::OptimizerKind::RECOMMENDED,
            ..CalibrationOptions::paper(mode, 1, 3)
        };
        let (bytes, first_s, first_set) = calibrate(&mut robot(0.0), &opts);
        let log = parse_log(std::path::Path::new("a.jsonl"), &bytes, false).unwrap();
        let pooled = Pooled::from_log("a.jsonl", &log, mode, "hard").unwrap();
        assert!(pooled.samples.len() > 40, "{}", pooled.samples.len());
        let mut second = robot(0.012);
        let with_pool = CalibrationOptions {
            pooled: Some(pooled),
            ..opts.clone()
        };
        let (_, second_s, second_set) = calibrate(&mut second, &with_pool);
        assert!(
            second_s <= 0.6 * first_s,
            "pooled {second_s:.0} s against {first_s:.0} s"
        );
        let on_second = |p: &WalkParams| speed(p, 0.012);
        assert!(
            on_second(&second_set) >= 0.98 * on_second(&first_set),
            "{} against {}",
            on_second(&second_set),
            on_second(&first_set)
        );
        // A log of another mode is no pool for this one.
        let err = Pooled::from_log("a.jsonl", &log, WalkMode::Lateral, "hard").unwrap_err();
        assert!(err.to_string().contains("--pool-from a.jsonl"), "{err}");
    }
}
