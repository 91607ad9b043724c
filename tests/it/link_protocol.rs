//! Invariants of the robot-link message parser (issue 7): no input makes it panic (random
//! bytes, valid messages cut short, byte edits, splices, huge lines), every message it writes
//! it reads back unchanged, unknown fields are refused at every depth, and parameters sent
//! are always inside the ranges the robot declared.

use proptest::prelude::*;
use walkcal_core::gait::{PARAM_SPECS, WalkMode, WalkParams};
use walkcal_core::robot::{RobotError, RobotEvent, RobotEventKind, WalkCommand};
use walkcal_link::protocol::{
    Capabilities, ClientMsg, MAX_LINE_BYTES, ParamRange, ServerMsg, parse_client, parse_server,
    to_line,
};

fn samples() -> Vec<String> {
    let client = [
        ClientMsg::Hello {
            protocol: 1,
            token: "t".into(),
            session: "s".into(),
            client: "walkcal".into(),
        },
        ClientMsg::Setup {
            id: 1,
            mode: WalkMode::Lateral,
            start: None,
            seed: None,
        },
        ClientMsg::Setup {
            id: 2,
            mode: WalkMode::Forward,
            start: Some([-2.5, 0.0, 0.0]),
            seed: Some(3),
        },
        ClientMsg::SetParams {
            id: 2,
            params: WalkParams::default(),
        },
        ClientMsg::Walk {
            id: 3,
            command: WalkCommand::FollowLine {
                mode: WalkMode::Forward,
                speed: 0.2,
            },
        },
        ClientMsg::Advance { id: 4, dt_s: 0.1 },
        ClientMsg::Estop { id: 5 },
        ClientMsg::Ping { id: 0 },
    ];
    let server = [
        ServerMsg::Welcome {
            protocol: 1,
            robot_id: "sim-ers7".into(),
            capabilities: Capabilities {
                modes: WalkMode::ALL.to_vec(),
                param_ranges: Capabilities::param_ranges_of_engine(),
                stepped: true,
                ground_truth: true,
                speed_limits: Capabilities::speed_limits_of_engine(),
                max_dt_s: 60.0,
                battery_swap: true,
            },
        },
        ServerMsg::Ok {
            id: 4,
            t_s: 12.5,
            events: vec![
                RobotEvent {
                    t_s: 12.45,
                    kind: RobotEventKind::MarkCrossed,
                },
                RobotEvent {
                    t_s: 12.46,
                    kind: RobotEventKind::HeadingHold {
                        turn_radps: -0.2,
                        over_s: 0.7,
                    },
                },
            ],
            truth: None,
            mark_spacing: Some(0.2),
        },
        ServerMsg::Error {
            id: Some(3),
            code: "robot".into(),
            message: "robot fell over at t = 3.00 s".into(),
            robot_error: Some(RobotError::Fell { t_s: 3.0 }),
        },
        ServerMsg::Heartbeat { t_s: 1.0 / 3.0 },
    ];
    let mut out: Vec<String> = client.iter().map(to_line).collect();
    out.extend(server.iter().map(to_line));
    out
}

#[test]
fn every_message_reads_back_unchanged() {
    for line in samples() {
        if let Ok(c) = parse_client(line.as_bytes()) {
            assert_eq!(to_line(&c), line);
        } else {
            let s = parse_server(line.as_bytes()).expect("a server message");
            assert_eq!(to_line(&s), line);
        }
    }
    // Unknown fields, nested ones too, and a huge line: refused, not taken. (An advance too
    // long is well-formed: the robot refuses it as out of range, see robot_link.)
    assert!(parse_client(br#"{"type":"stop","id":1,"extra":2}"#).is_err());
    assert!(
        parse_client(
            br#"{"type":"walk","id":1,"command":{"kind":"follow_line","mode":"forward","speed":0.2,"sped":1}}"#
        )
        .is_err()
    );
    assert!(
        parse_client(
            br#"{"type":"walk","id":1,"command":{"kind":"velocity","forward_mps":0.1,"x":0}}"#
        )
        .is_err()
    );
    assert!(parse_client(br#"{"type":"set_params","id":1,"params":{"hf_mm":88,"hf":1}}"#).is_err());
    assert!(parse_client(br#"{"type":"advance","id":1,"dt_s":1e9}"#).is_ok());
    let huge = vec![b' '; MAX_LINE_BYTES + 10];
    assert!(parse_client(&huge).is_err());
}

#[test]
fn parameters_are_clamped_to_the_declared_ranges() {
    let caps = Capabilities {
        modes: vec![WalkMode::Forward],
        param_ranges: vec![
            ParamRange {
                name: "hf".into(),
                min_mm: 90.0,
                max_mm: 100.0,
            },
            ParamRange {
                name: "bfo".into(),
                min_mm: -3.0,
                max_mm: 3.0,
            },
        ],
        stepped: false,
        ground_truth: false,
        speed_limits: Vec::new(),
        max_dt_s: 60.0,
        battery_swap: false,
    };
    let p = WalkParams::from_array([150.0, 92.0, 9.0, 9.0, 5.0, 5.0, 5.0, -20.0]);
    let c = caps.clamp(&p).to_array();
    assert_eq!(c[0], 100.0);
    assert_eq!(c[7], -3.0);
    assert_eq!(&c[1..7], &p.to_array()[1..7], "undeclared ones unchanged");
    // The engine's own ranges clamp everything into PARAM_SPECS.
    let full = Capabilities {
        param_ranges: Capabilities::param_ranges_of_engine(),
        ..caps
    };
    let wild = WalkParams::from_array([1e6, -1e6, 1e6, -1e6, 1e6, -1e6, 1e6, -1e6]);
    for (v, s) in full.clamp(&wild).to_array().iter().zip(PARAM_SPECS.iter()) {
        assert!(*v >= s.min_mm && *v <= s.max_mm);
    }
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 512,
        rng_seed: proptest::test_runner::RngSeed::Fixed(7),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..400)) {
        let _ = parse_client(&bytes);
        let _ = parse_server(&bytes);
    }

    #[test]
    fn edited_messages_never_panic(
        which in 0usize..11,
        cut in 0usize..600,
        edits in proptest::collection::vec((0usize..600, any::<u8>()), 0..6),
        splice in 0usize..11,
    ) {
        let all = samples();
        let mut b = all[which % all.len()].clone().into_bytes();
        for (i, v) in edits {
            if !b.is_empty() {
                let n = b.len();
                b[i % n] = v;
            }
        }
        b.truncate(cut.min(b.len()));
        b.extend_from_slice(all[splice % all.len()].as_bytes());
        let _ = parse_client(&b);
        let _ = parse_server(&b);
    }
}
