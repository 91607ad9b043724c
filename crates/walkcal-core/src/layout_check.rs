//! The verification run of a laid layout: before calibrating, the robot walks the line slowly
//! for a few passes and times every mark it sees; the marks it did not see, or saw off their
//! place, are named so the operator can fix the tape before any robot time is spent on
//! calibration. Only the robot's own mark timings are used (no ground truth), so the check is
//! the same for a simulated and an attached robot.
//!
//! Each pass's mark times are put on a regular grid: the median interval is one mark spacing,
//! an interval of about k spacings means k - 1 marks unseen, and the pass ends at the last
//! mark of the line (the robot turns at the end of the line, past the last mark). A mark whose
//! time is off the grid by more than 15 % of the spacing is off its place.

use crate::event::{Event, EventSink};
use crate::gait::{WalkMode, WalkParams};
use crate::robot::{PassChange, Robot, RobotError, RobotEventKind, WalkCommand};
use serde::{Deserialize, Serialize};

/// Marks at the start of a pass not used to judge places (the robot is speeding up).
const SETTLE_MARKS: usize = 2;

/// A mark whose mean offset over the passes is more than this fraction of the spacing from
/// its place is named (3 cm at 20 cm). On the simulated robot with its physical variation, the
/// well-laid marks of a verification run at 0.15 m/s come out within 1.7 cm, and a mark laid
/// 6 cm off at 4.3 and 5.5 cm (one seed, two passes): a quarter of the spacing (5 cm) missed it.
const OFF_PLACE_FRACTION: f64 = 0.15;

/// What the check found for one mark.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MarkCheck {
    /// Index along the line, 0 the first from the start.
    pub index: usize,
    /// Passes on which the robot saw it.
    pub seen: usize,
    /// Passes that went over it.
    pub passes: usize,
    /// How far off its place it looked, m (mean over the passes that saw it), if more than
    /// 15 % of the spacing.
    pub offset_m: Option<f64>,
}

/// The result of a verification run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LayoutReport {
    /// Walk mode whose layout was checked.
    pub mode: WalkMode,
    /// Complete passes walked.
    pub passes: usize,
    /// One entry per mark of the layout.
    pub marks: Vec<MarkCheck>,
    /// One sentence per problem, for the operator.
    pub problems: Vec<String>,
    /// The layout is good: every mark seen on every pass, none off its place.
    pub ok: bool,
    /// Robot time the check took, s.
    pub robot_seconds: f64,
}

/// Puts the passes' mark times on the layout's marks. `passes` holds each complete pass's
/// mark times in walking order and whether it walked from the start (`true`) or back.
pub fn analyze(
    mode: WalkMode,
    passes: &[(Vec<f64>, bool)],
    mark_count: usize,
    spacing: f64,
) -> LayoutReport {
    let mut seen = vec![0usize; mark_count];
    let mut over = vec![0usize; mark_count];
    let mut offsets: Vec<Vec<f64>> = vec![Vec::new(); mark_count];
    let mut used = 0;
    for (times, forward) in passes {
        if times.len() < 3 {
            continue;
        }
        let mut dts: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
        let star = mode == WalkMode::Rotational;
        dts.sort_by(f64::total_cmp);
        let med = dts[dts.len() / 2];
        if med <= 0.0 {
            continue;
        }
        used += 1;
        // Grid slots from the first seen mark; a long interval skips slots.
        let mut slots = vec![0i64];
        for w in times.windows(2) {
            let k = ((w[1] - w[0]) / med).round().max(1.0) as i64;
            slots.push(slots.last().copied().unwrap_or(0) + k);
        }
        // The grid t = a + b * slot, robustly (Theil-Sen): b the median of the slopes between
        // all pairs of judged marks, a the median of what is left, so one misplaced mark does
        // not move it (the intervals themselves jitter by a camera frame).
        let judged: Vec<(f64, f64)> = slots
            .iter()
            .zip(times)
            .skip(SETTLE_MARKS.min(times.len() - 1))
            .map(|(&s, &t)| (s as f64, t))
            .collect();
        let mut slopes: Vec<f64> = Vec::new();
        for (i, p) in judged.iter().enumerate() {
            for q in &judged[i + 1..] {
                if q.0 > p.0 {
                    slopes.push((q.1 - p.1) / (q.0 - p.0));
                }
            }
        }
        slopes.sort_by(f64::total_cmp);
        let b = slopes.get(slopes.len() / 2).copied().unwrap_or(med);
        let mut rest: Vec<f64> = slots
            .iter()
            .zip(times)
            .skip(SETTLE_MARKS.min(times.len() - 1))
            .map(|(&s, t)| t - b * s as f64)
            .collect();
        rest.sort_by(f64::total_cmp);
        let a = rest[rest.len() / 2];
        // On a line, the last seen mark is the last of the line in walking order; round the
        // star, lines are counted from the first one seen.
        let last = *slots.last().unwrap_or(&0);
        let first_index = |slot: i64| -> Option<usize> {
            if star {
                return Some(slot.rem_euclid(mark_count.max(1) as i64) as usize);
            }
            let from_end = last - slot;
            let i = mark_count as i64 - 1 - from_end;
            (0..mark_count as i64).contains(&i).then_some(i as usize)
        };
        let to_index = |slot: i64| -> Option<usize> {
            first_index(slot).map(|i| {
                if *forward || star {
                    i
                } else {
                    mark_count - 1 - i
                }
            })
        };
        for s in slots[0]..=last {
            if let Some(i) = to_index(s) {
                over[i] += 1;
            }
        }
        for (k, (&s, &t)) in slots.iter().zip(times).enumerate() {
            if let Some(i) = to_index(s) {
                seen[i] += 1;
                if k < SETTLE_MARKS {
                    // The robot is still speeding up after turning: its timing says little
                    // about where the mark lies.
                    continue;
                }
                let off = (t - (a + b * s as f64)) / b.max(1e-9) * spacing;
                // Walking back, a mark late in time lies nearer the start.
                offsets[i].push(if *forward || star { off } else { -off });
            }
        }
    }
    let mut problems = Vec::new();
    let unit = if mode == WalkMode::Rotational {
        "line"
    } else {
        "mark"
    };
    let marks: Vec<MarkCheck> = (0..mark_count)
        .map(|i| {
            let offset_m = (!offsets[i].is_empty())
                .then(|| offsets[i].iter().sum::<f64>() / offsets[i].len() as f64)
                .filter(|o| o.abs() > OFF_PLACE_FRACTION * spacing);
            MarkCheck {
                index: i,
                seen: seen[i],
                passes: over[i],
                offset_m,
            }
        })
        .collect();
    for m in &marks {
        if m.passes > 0 && m.seen < m.passes {
            problems.push(format!(
                "{unit} {} not seen on {} of {} passes: check tape contrast or spacing",
                m.index + 1,
                m.passes - m.seen,
                m.passes
            ));
        }
        if let Some(o) = m.offset_m {
            let (v, u) = if mode == WalkMode::Rotational {
                (o.to_degrees(), "degrees")
            } else {
                (100.0 * o, "cm")
            };
            problems.push(format!(
                "{unit} {} looks {:.0} {u} {} its place: check the spacing",
                m.index + 1,
                v.abs(),
                if o > 0.0 { "past" } else { "short of" }
            ));
        }
    }
    if let Some(m) = marks.iter().find(|m| m.passes == 0) {
        problems.push(format!(
            "{unit} {} was never walked over: the passes were too short",
            m.index + 1
        ));
    }
    if used == 0 {
        problems.push("no complete pass: the robot did not follow the line to its end".into());
    }
    LayoutReport {
        mode,
        passes: used,
        ok: problems.is_empty(),
        marks,
        problems,
        robot_seconds: 0.0,
    }
}

/// Walks the layout `passes` times at `speed` with the default walk and checks the marks.
/// Every mark seen goes to `sink`; the report ends with [`Event::LayoutChecked`]. A pass the
/// operator paused (the robot wrapped in [`crate::control::Controlled`]) is walked again.
pub fn verify(
    robot: &mut dyn Robot,
    mode: WalkMode,
    mark_count: usize,
    spacing: f64,
    speed: f64,
    passes: usize,
    sink: &mut dyn EventSink,
) -> Result<LayoutReport, RobotError> {
    let t0 = robot.time_s();
    robot.set_params(&WalkParams::default())?;
    robot.walk(WalkCommand::FollowLine { mode, speed })?;
    let mut done: Vec<(Vec<f64>, bool)> = Vec::new();
    let mut current: Vec<f64> = Vec::new();
    let mut forward = true;
    // A pass is about the layout's length at the walking speed; allow three times that.
    let timeout = t0 + 3.0 * passes as f64 * ((mark_count as f64 + 4.0) * spacing / speed) + 30.0;
    // The star has no end: its passes are turns, cut from the times afterwards.
    let star = mode == WalkMode::Rotational;
    let turn_s = mark_count as f64 * spacing / speed;
    let mut t_turns = t0;
    // A pass cut by a pause: its marks are not a pass; it ends at the end of the line.
    let mut cut = false;
    while done.len() < passes && robot.time_s() < timeout {
        if star && robot.time_s() - t_turns > (passes as f64 + 0.5) * turn_s + 3.0 {
            break;
        }
        for e in robot.advance(0.1)? {
            match e.kind {
                RobotEventKind::MarkCrossed => {
                    sink.emit(e.t_s, &Event::MarkSeen { t_s: e.t_s });
                    current.push(e.t_s);
                }
                RobotEventKind::Pass {
                    change: PassChange::EndOfLine,
                } => {
                    let pass = std::mem::take(&mut current);
                    if !std::mem::take(&mut cut) {
                        done.push((pass, forward));
                    }
                    forward = !forward;
                }
                RobotEventKind::Pass {
                    change: PassChange::Interrupted,
                } => {
                    // The star's turns start again; a line's pass is walked again.
                    current.clear();
                    if star {
                        t_turns = e.t_s;
                    } else {
                        cut = true;
                    }
                }
                RobotEventKind::Pass {
                    change: PassChange::LineLost,
                } => current.clear(),
                RobotEventKind::Fault { message } => {
                    sink.emit(e.t_s, &Event::Note { message });
                }
                _ => {}
            }
        }
    }
    robot.stop()?;
    if star {
        done = vec![(current, true)];
    }
    let mut report = analyze(mode, &done, mark_count, spacing);
    report.robot_seconds = robot.time_s() - t0;
    sink.emit(
        robot.time_s(),
        &Event::LayoutChecked {
            ok: report.ok,
            problems: report.problems.clone(),
            seen: report.marks.iter().map(|m| m.seen).collect(),
            passes: report.marks.iter().map(|m| m.passes).collect(),
        },
    );
    Ok(report)
}

/// The marks (or star lines) the operator is asked to lay for `mode`, and the speed of the
/// verification walk (slow: a third of the mode's top speed).
pub fn nominal(mode: WalkMode) -> (usize, f64) {
    match crate::venue::layout::Layout::default_for(mode) {
        crate::venue::layout::Layout::Straight(l) => (
            l.mark_count,
            if mode == WalkMode::Lateral {
                0.08
            } else {
                0.15
            },
        ),
        crate::venue::layout::Layout::Star(s) => (s.n_lines, 0.6),
    }
}
