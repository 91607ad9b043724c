//! Invariants of the session log reader (issue 4): a log written by `JsonlSink` reads back
//! event for event; a last line cut short by a crash gives a warning and every event before
//! it; a corrupt line in the middle, an unknown event type or a newer format is an error that
//! names the line; `skip_bad` reads past bad lines and counts them; a log of format 1 (its
//! `anneal_step` with a `temperature`) reads as today's; and no byte sequence at all
//! (mutated, truncated or random logs) makes the reader panic.

use proptest::prelude::*;
use std::path::Path;
use walkcal_core::calibrate::CalibrationOptions;
use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::session::log::{LogError, LogHeader, parse_log};
use walkcal_core::session::{Event, EventSink, JsonlSink, StageKind};
use walkcal_core::venue::surface::Surface;

fn header() -> LogHeader {
    LogHeader::new(
        "sim",
        Surface::hard(),
        WalkMode::Forward,
        7,
        CalibrationOptions::quick(WalkMode::Forward, 2, 7),
        Path::new("profiles/x.toml"),
        false,
    )
}

/// One event of every kind, in a plausible order.
fn events() -> Vec<Event> {
    let p = WalkParams::default();
    vec![
        Event::StageStarted {
            stage: StageKind::Sweep,
            mode: WalkMode::Forward,
            detail: "2 points".into(),
        },
        Event::ParamsSent {
            params: p,
            requested: 0.3,
        },
        Event::MarkSeen { t_s: 1.25 },
        Event::Interval {
            t0_s: 1.25,
            t1_s: 2.0,
            speed: 0.2 / 0.75,
            rejected: Some(walkcal_core::measure::Rejection::MissedMark),
        },
        Event::Measured {
            requested: 0.3,
            value: 0.1 + 0.2,
            used: 3,
            rejected: 1,
            robot_seconds: 4.1,
            fell: false,
            stumbled: false,
            peak_tilt_rad: None,
        },
        Event::OptimizerStep {
            iteration: 3,
            scale: 2.0 * 0.9f64.powi(3),
            energy: -0.25,
            candidate_energy: -0.26,
            accepted: true,
        },
        Event::NewBest {
            params: p,
            energy: -0.26,
            speed: 0.26,
        },
        Event::StageFinished {
            stage: StageKind::Sweep,
            best: p,
            energy: -0.26,
            reason: "done".into(),
        },
        Event::BestConfirmed {
            params: p,
            speed: 0.255,
            measurements: 3,
            ci95: 0.01,
            battery_frac: Some(0.97),
            motor_temperature_c: Some(44.0),
        },
        // A race in which one candidate fell every time: its mean and interval are infinite,
        // which JSON writes as null (a log with one could not be read back).
        Event::Confirmed {
            candidates: vec![
                walkcal_core::calibrate::confirm::CandidateStats {
                    label: "optimiser".into(),
                    params: p,
                    n: 1,
                    falls: 1,
                    tilted: 0,
                    lost_line: 0,
                    mean: f64::NEG_INFINITY,
                    ci95: f64::INFINITY,
                    mean_speeds: (0.0, 0.0),
                    speeds_sd: (0.0, 0.0),
                    dropped: Some("fell".into()),
                    two_ways: false,
                },
                walkcal_core::calibrate::confirm::CandidateStats {
                    label: "default".into(),
                    params: WalkParams::default(),
                    n: 5,
                    falls: 0,
                    tilted: 1,
                    lost_line: 0,
                    mean: 0.2125,
                    ci95: 0.0081,
                    mean_speeds: (0.2125, 0.2125),
                    speeds_sd: (0.0, 0.0),
                    dropped: None,
                    two_ways: false,
                },
            ],
            chosen: 1,
            all_fell: false,
        },
        Event::ProfileSaved {
            path: "profiles/x.toml".into(),
        },
        Event::Note {
            message: "robot fell over".into(),
        },
        Event::Resumed {
            after_events: 4,
            dropped_partial_line: Some("{\"utc\":".into()),
        },
        Event::RunAborted {
            reason: "link lost".into(),
        },
        Event::RunFinished {
            evaluations: 9,
            robot_seconds: 61.5,
        },
        Event::IntervalChosen {
            index: 1,
            v_l: 0.15,
            v_u: 0.3,
        },
        Event::OdometryInput {
            requested: walkcal_core::gait::BodyVelocity {
                forward_mps: 0.2,
                lateral_mps: 0.0,
                turn_radps: 0.1,
            },
            dx_m: 0.019,
            dy_m: 0.0,
            dtheta_rad: 0.011,
            variances: [1e-6, 2e-6, 3e-6],
            bias_gain: [[0.0, 0.0], [0.0, 0.1], [0.1, 0.0]],
            bias_variances: [1e-6, 1e-8],
            bias_reset_sd: Some([0.03, 0.002]),
        },
        Event::LandmarkSeen {
            landmark: "goal-blue".into(),
            x_m: 3.0,
            y_m: 0.0,
            range_m: 2.5,
            bearing_rad: -0.3,
            variances: [0.04, 0.0012],
        },
        Event::LocalizeStarted {
            condition: "calibrated".into(),
            trajectory: "linear".into(),
            seed: 4,
            start: [-2.5, 0.0, 0.0],
            start_variances: [4e-4; 3],
        },
        Event::PoseTruth {
            x_m: -2.4,
            y_m: 0.01,
            heading_rad: 0.02,
        },
        Event::LocalizeFinished { fell: false },
        Event::OwnTurnProbed {
            requested: 0.1,
            turn_radps: Some(-0.21),
            samples: 18,
            robot_seconds: 4.1,
        },
        Event::BatterySwapped {
            battery_frac: 0.71,
            robot_seconds: 60.5,
        },
        Event::OdometrySampled {
            table: walkcal_core::odometry::OdometryTable {
                rows: vec![walkcal_core::odometry::OdometryRow {
                    requested: 0.1,
                    mean: 0.097,
                    stdev: 0.003,
                    n: 3,
                    yaw_drift_radps: -0.01,
                    yaw_drift_stdev_radps: 0.002,
                    own_turn_probes: 0,
                    own_turn_pooled: 0,
                    heading_hold_radps: 0.0,
                }],
                robot_seconds: 42.5,
                model_error: 0.0017,
            },
        },
        Event::LayoutChecked {
            ok: false,
            problems: vec![
                "mark 7 not seen on 2 of 2 passes: check tape contrast or spacing".into(),
            ],
            seen: vec![2, 2, 0],
            passes: vec![2, 2, 2],
        },
    ]
}

fn log_bytes() -> Vec<u8> {
    let mut sink = JsonlSink::new(Vec::new(), &header()).unwrap();
    for (k, e) in events().iter().enumerate() {
        sink.emit(0.1 * k as f64 + 1.0 / 3.0, e);
    }
    sink.into_inner()
}

fn lines(bytes: &[u8]) -> Vec<String> {
    String::from_utf8(bytes.to_vec())
        .unwrap()
        .lines()
        .map(String::from)
        .collect()
}

#[test]
fn every_event_reads_back_exactly_and_every_type_is_known() {
    let log = parse_log(Path::new("x.jsonl"), &log_bytes(), false).unwrap();
    assert_eq!(log.header, header());
    let back: Vec<Event> = log.records.iter().map(|r| r.event.clone()).collect();
    assert_eq!(back, events());
    for (k, r) in log.records.iter().enumerate() {
        // Floats survive the round trip bit for bit (resume compares them exactly).
        assert_eq!(r.robot_s, 0.1 * k as f64 + 1.0 / 3.0);
        assert!(chrono::DateTime::parse_from_rfc3339(&r.utc).is_ok());
    }
    assert!(log.warnings.is_empty());
    let mut types: Vec<String> = lines(&log_bytes())[1..]
        .iter()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["type"].to_string())
        .map(|t| t.trim_matches('"').to_string())
        .collect();
    types.sort();
    let mut known: Vec<String> = Event::KNOWN_TYPES.iter().map(|s| s.to_string()).collect();
    known.sort();
    assert_eq!(types, known, "KNOWN_TYPES lists exactly the event types");
}

#[test]
fn a_cut_last_line_is_a_warning_and_keeps_everything_before_it() {
    let bytes = log_bytes();
    let n = events().len();
    // Cut the last line in the middle (a crash while writing it).
    let cut = bytes.len() - 20;
    let log = parse_log(Path::new("x.jsonl"), &bytes[..cut], false).unwrap();
    assert_eq!(log.records.len(), n - 1);
    assert_eq!(log.warnings.len(), 1);
    assert!(
        log.warnings[0].contains("x.jsonl line"),
        "{:?}",
        log.warnings
    );
    assert!(log.partial_tail.is_some());
    // complete_len ends right after the last complete line.
    assert_eq!(bytes[log.complete_len as usize - 1], b'\n');
    let again = parse_log(
        Path::new("x.jsonl"),
        &bytes[..log.complete_len as usize],
        false,
    )
    .unwrap();
    assert_eq!(again.records, log.records);
    assert!(again.warnings.is_empty());
    // A last line complete but for its newline is kept.
    let log = parse_log(Path::new("x.jsonl"), &bytes[..bytes.len() - 1], false).unwrap();
    assert_eq!(log.records.len(), n);
    assert!(log.partial_tail.is_none());
}

#[test]
fn bad_lines_in_the_middle_are_errors_naming_the_line_unless_skipped() {
    let base = lines(&log_bytes());
    let with = |k: usize, text: &str| {
        let mut l = base.clone();
        l[k] = text.to_string();
        (l.join("\n") + "\n").into_bytes()
    };
    let cases = [
        (with(3, "{\"utc\": 12, garbage"), "line 4", "not valid JSON"),
        (
            with(
                5,
                r#"{"utc":"2026-01-01T00:00:00Z","robot_s":1.0,"type":"teleport"}"#,
            ),
            "line 6",
            "unknown event type \"teleport\"",
        ),
        (
            with(
                2,
                r#"{"utc":"2026-01-01T00:00:00Z","robot_s":1.0,"type":"mark_seen"}"#,
            ),
            "line 3",
            "not a walkcal event",
        ),
    ];
    for (bytes, line, what) in cases {
        let e = parse_log(Path::new("s.jsonl"), &bytes, false).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, LogError::BadLine { .. }), "{msg}");
        assert!(
            msg.contains("s.jsonl") && msg.contains(line) && msg.contains(what),
            "{msg}"
        );
        let log = parse_log(Path::new("s.jsonl"), &bytes, true).unwrap();
        assert_eq!(log.bad_lines.len(), 1);
        assert_eq!(log.records.len(), events().len() - 1);
    }
}

#[test]
fn a_format_1_log_reads_as_today_s() {
    let old: Vec<String> = lines(&log_bytes())
        .iter()
        .enumerate()
        .map(|(k, l)| {
            if k == 0 {
                l.replace("\"format_version\":2", "\"format_version\":1")
            } else {
                l.replace("\"type\":\"optimizer_step\"", "\"type\":\"anneal_step\"")
                    .replace("\"scale\":", "\"temperature\":")
            }
        })
        .collect();
    assert!(old.iter().any(|l| l.contains("anneal_step")));
    let log = parse_log(Path::new("old.jsonl"), old.join("\n").as_bytes(), false).unwrap();
    let back: Vec<Event> = log.records.iter().map(|r| r.event.clone()).collect();
    assert_eq!(back, events());
}

#[test]
fn a_newer_format_or_a_missing_header_is_refused() {
    let mut l = lines(&log_bytes());
    l[0] = l[0].replace("\"format_version\":2", "\"format_version\":9");
    let e = parse_log(Path::new("n.jsonl"), l.join("\n").as_bytes(), false).unwrap_err();
    assert!(matches!(e, LogError::NewerFormat { found: 9, .. }), "{e}");
    assert!(e.to_string().contains("n.jsonl line 1"));
    let e = parse_log(Path::new("n.jsonl"), l[1..].join("\n").as_bytes(), false).unwrap_err();
    assert!(matches!(e, LogError::BadHeader { .. }), "{e}");
    let e = parse_log(Path::new("n.jsonl"), b"", false).unwrap_err();
    assert!(matches!(e, LogError::Empty { .. }), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, rng_seed: proptest::test_runner::RngSeed::Fixed(4), ..ProptestConfig::default() })]

    /// Truncated, overwritten, spliced and random bytes: the reader answers Ok or Err, never
    /// panics; what it accepts, it accepts with every record's robot time finite.
    #[test]
    fn mutated_logs_never_panic(
        cut in 0usize..4000,
        edits in proptest::collection::vec((0usize..4000, any::<u8>()), 0..8),
        splice in proptest::option::of((0usize..4000, 0usize..4000)),
        skip_bad in any::<bool>(),
    ) {
        let mut bytes = log_bytes();
        for (at, b) in edits {
            if !bytes.is_empty() {
                let i = at % bytes.len();
                bytes[i] = b;
            }
        }
        if let Some((a, b)) = splice {
            let (a, b) = (a % (bytes.len() + 1), b % (bytes.len() + 1));
            let (a, b) = (a.min(b), a.max(b));
            bytes.drain(a..b);
        }
        bytes.truncate(cut.min(bytes.len()));
        if let Ok(log) = parse_log(Path::new("p.jsonl"), &bytes, skip_bad) {
            prop_assert!(log.records.iter().all(|r| r.robot_s.is_finite()));
            prop_assert!(log.complete_len as usize <= bytes.len());
        }
    }

    /// Arbitrary bytes after a valid header.
    #[test]
    fn random_lines_never_panic(tail in proptest::collection::vec(any::<u8>(), 0..600), skip_bad in any::<bool>()) {
        let mut bytes = lines(&log_bytes())[0].clone().into_bytes();
        bytes.push(b'\n');
        bytes.extend(tail);
        let _ = parse_log(Path::new("r.jsonl"), &bytes, skip_bad);
    }
}
