//! Invariants of the robot link over real TCP (issue 7):
//! - a calibration against `walkcal robot serve`, through a proxy that drops the connection,
//!   delays, corrupts requests and answers, and stalls, survives every fault and gives the
//!   same profile as `--robot sim` with the same seed (a repeated request is answered from
//!   the robot's memory, not done twice);
//! - a client with the wrong token is refused and the server logs it; garbage on the port
//!   does not stop the server serving others; a log nobody reads does not stall it; one
//!   client controls the robot at a time; every example exchange on docs/robot-link.md is
//!   what the reference robot answers; `walkcal robot check` certifies the reference robot
//!   and names the rule a broken robot side breaks, and certifies the Python robot side;
//! - a wrong token or an address where nothing listens is one sentence and exit code 2;
//! - a localization run over the link gives the same table as on `--robot sim`.

use crate::common::{assert_refused, scratch, walkcal};
use std::io::{BufRead, BufReader, Read, Write};
use std::net::{Shutdown, TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const TOKEN: &str = "field-day";

/// The log pipes of servers whose log nobody reads (kept open so that writes block).
static UNREAD: Mutex<Vec<BufReader<std::process::ChildStderr>>> = Mutex::new(Vec::new());

/// A running `walkcal robot serve` and what it logs.
struct Server {
    child: Child,
    port: u16,
    log: Arc<Mutex<Vec<String>>>,
}

impl Server {
    fn start(seed: u64) -> Self {
        Self::start_logging(seed, true)
    }

    /// A server whose log is read (`read_log`), or left unread after its first line: the
    /// pipe fills up and stays full, as under a paused terminal.
    fn start_logging(seed: u64, read_log: bool) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_walkcal"))
            .args([
                "robot",
                "serve",
                "--listen",
                "127.0.0.1:0",
                "--token",
                TOKEN,
                "--seed",
                &seed.to_string(),
                "--speedup",
                "100000",
            ])
            .stderr(Stdio::piped())
            .spawn()
            .expect("server starts");
        let mut err = BufReader::new(child.stderr.take().unwrap());
        let mut first = String::new();
        err.read_line(&mut first).unwrap();
        let port: u16 = first
            .trim()
            .rsplit(':')
            .next()
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("no port in {first:?}"));
        let log = Arc::new(Mutex::new(vec![first]));
        let l = log.clone();
        if read_log {
            std::thread::spawn(move || {
                for line in err.lines().map_while(Result::ok) {
                    l.lock().unwrap().push(line);
                }
            });
        } else {
            // Held open and never read.
            UNREAD.lock().unwrap().push(err);
        }
        Server { child, port, log }
    }

    fn log_has(&self, needle: &str) -> bool {
        self.log.lock().unwrap().iter().any(|l| l.contains(needle))
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Which client-to-robot line (counted over all connections) triggers each fault.
#[derive(Clone, Copy)]
struct Faults {
    drop_at: usize,
    delay_from: usize,
    corrupt_at: usize,
    garble_answer_at: usize,
    stall_at: usize,
}

/// A TCP proxy in front of `upstream` that injects `faults`; returns its port.
fn proxy(upstream: u16, faults: Faults) -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let sent = Arc::new(AtomicUsize::new(0));
    std::thread::spawn(move || {
        for client in listener.incoming() {
            let Ok(client) = client else { continue };
            let Ok(server) = TcpStream::connect(("127.0.0.1", upstream)) else {
                continue;
            };
            // Line by line, as the two ends write (Nagle's algorithm would hold each line
            // that follows another for the peer's delayed acknowledgement, up to 40 ms).
            let _ = client.set_nodelay(true);
            let _ = server.set_nodelay(true);
            let stalled = Arc::new(AtomicBool::new(false));
            let garble_next = Arc::new(AtomicBool::new(false));
            // Client to robot.
            {
                let (c, mut s) = (client.try_clone().unwrap(), server.try_clone().unwrap());
                let (sent, stalled, garble_next) =
                    (sent.clone(), stalled.clone(), garble_next.clone());
                std::thread::spawn(move || {
                    let mut r = BufReader::new(c.try_clone().unwrap());
                    let mut line = Vec::new();
                    loop {
                        line.clear();
                        if r.read_until(b'\n', &mut line).unwrap_or(0) == 0 {
                            break;
                        }
                        let n = sent.fetch_add(1, Ordering::SeqCst) + 1;
                        if n == faults.drop_at {
                            let _ = c.shutdown(Shutdown::Both);
                            let _ = s.shutdown(Shutdown::Both);
                            return;
                        }
                        if n == faults.stall_at {
                            // Nothing gets through either way until the client gives up.
                            stalled.store(true, Ordering::SeqCst);
                            std::thread::sleep(Duration::from_secs(8));
                            let _ = c.shutdown(Shutdown::Both);
                            let _ = s.shutdown(Shutdown::Both);
                            return;
                        }
                        if (faults.delay_from..faults.delay_from + 20).contains(&n) {
                            std::thread::sleep(Duration::from_millis(40));
                        }
                        if n == faults.corrupt_at {
                            line.truncate(line.len() / 2);
                            line.push(b'\n');
                        }
                        if n == faults.garble_answer_at {
                            garble_next.store(true, Ordering::SeqCst);
                        }
                        if s.write_all(&line).is_err() {
                            break;
                        }
                    }
                    let _ = s.shutdown(Shutdown::Both);
                });
            }
            // Robot to client.
            {
                let (mut c, s) = (client, server);
                std::thread::spawn(move || {
                    let mut r = BufReader::new(s);
                    let mut line = Vec::new();
                    loop {
                        line.clear();
                        if r.read_until(b'\n', &mut line).unwrap_or(0) == 0 {
                            break;
                        }
                        if stalled.load(Ordering::SeqCst) {
                            continue;
                        }
                        if line.starts_with(b"{\"type\":\"ok\"")
                            && garble_next.swap(false, Ordering::SeqCst)
                        {
                            // A garbage line, then the answer cut short.
                            let _ = c.write_all(b"%%% not json %%%\n");
                            line.truncate(line.len() / 3);
                            line.push(b'\n');
                        }
                        if c.write_all(&line).is_err() {
                            break;
                        }
                    }
                    let _ = c.shutdown(Shutdown::Both);
                });
            }
        }
    });
    port
}

/// The reference session ([`crate::common::reference`]) on `robot`.
fn calibrate_args(robot: &str, profile: &str, log: &str) -> Vec<String> {
    crate::common::REFERENCE_ARGS
        .iter()
        .chain(&[
            "--robot",
            robot,
            "--token",
            TOKEN,
            "--profile",
            profile,
            "--log",
            log,
        ])
        .map(|s| s.to_string())
        .collect()
}

fn run(dir: &std::path::Path, args: Vec<String>) -> std::process::Output {
    let a: Vec<&str> = args.iter().map(String::as_str).collect();
    walkcal(&a, dir)
}

/// The profile without its creation time.
fn profile_text(path: &std::path::Path) -> String {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .filter(|l| !l.starts_with("created"))
        .collect::<Vec<_>>()
        .join("\n")
}

#[test]
fn over_tcp_and_through_faults_the_profile_is_that_of_the_sim() {
    let dir = scratch("link-e2e");
    // The server's robot is the reference session's (seed 3). One run, through every fault:
    // its profile equal to the simulator's is the clean link's too (a clean run beside it
    // cost a reference session of CI time and showed nothing this one does not).
    let faulty = Server::start(3);
    let faults = Faults {
        drop_at: 200,
        delay_from: 500,
        corrupt_at: 800,
        garble_answer_at: 1100,
        stall_at: 1400,
    };
    let via = proxy(faulty.port, faults);
    let robot = format!("tcp://127.0.0.1:{via}");
    let out = run(&dir, calibrate_args(&robot, "faulty.toml", "faulty.jsonl"));
    assert!(
        out.status.success(),
        "through the faults: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reference = crate::common::reference();
    let sim = profile_text(&reference.dir.join(&reference.profile));
    assert_eq!(
        profile_text(&dir.join("faulty.toml")),
        sim,
        "over TCP through the faults = sim"
    );
    // Every fault was met, and said so.
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(
        err.matches("link lost").count() >= 2,
        "drop and stall: {err}"
    );
    assert!(err.contains("went silent"), "stall: {err}");
    assert!(err.contains("link back"), "{err}");
    assert!(err.contains("garbled line"), "garbled answer: {err}");
    assert!(
        err.contains("could not read a request"),
        "corrupt request: {err}"
    );
    assert!(
        faulty.log_has("malformed"),
        "the robot logged the corrupt line"
    );
    let log = std::fs::read_to_string(dir.join("faulty.jsonl")).unwrap();
    assert!(
        log.contains("robot link: link lost"),
        "the session log has it"
    );
    std::fs::remove_dir_all(&dir).ok();
}

fn hello(token: &str) -> String {
    format!(
        "{{\"type\":\"hello\",\"protocol\":1,\"token\":\"{token}\",\"session\":\"t-{token}\",\"client\":\"test\"}}\n"
    )
}

/// Reads lines until one that is not a heartbeat.
fn answer(r: &mut BufReader<TcpStream>) -> String {
    loop {
        let mut l = String::new();
        if r.read_line(&mut l).unwrap_or(0) == 0 {
            return String::new();
        }
        if !l.contains("\"heartbeat\"") {
            return l;
        }
    }
}

/// A connection to the robot at `port` and a reader of it, answers awaited 10 s at most.
fn connect(port: u16) -> (TcpStream, BufReader<TcpStream>) {
    let s = TcpStream::connect(("127.0.0.1", port)).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let r = BufReader::new(s.try_clone().unwrap());
    (s, r)
}

fn good_client(port: u16) -> (TcpStream, BufReader<TcpStream>) {
    good_client_from(port, 1)
}

/// A client of the test session (a reconnect of it, after the first), its setup sent with
/// request id `id` (ids of a session only grow).
fn good_client_from(port: u16, id: u64) -> (TcpStream, BufReader<TcpStream>) {
    let (s, mut r) = connect(port);
    let mut w = s.try_clone().unwrap();
    w.write_all(hello(TOKEN).as_bytes()).unwrap();
    assert!(answer(&mut r).contains("\"welcome\""));
    w.write_all(format!("{{\"type\":\"setup\",\"id\":{id},\"mode\":\"forward\"}}\n").as_bytes())
        .unwrap();
    assert!(answer(&mut r).contains("\"mark_spacing\":0.2"));
    (w, r)
}

/// One controller at a time: while a client holds the robot, a second session is refused
/// (`busy`, connection closed) and cannot move it; the same session connecting again replaces
/// its old connection; once the controller has gone, another client may take the robot. The
/// robot logs each.
#[test]
fn a_second_client_cannot_move_a_robot_that_has_a_controller() {
    let server = Server::start(1);
    let (mut w, mut r) = good_client(server.port);
    w.write_all(b"{\"type\":\"advance\",\"id\":2,\"dt_s\":1.0}\n")
        .unwrap();
    assert!(answer(&mut r).contains("\"t_s\":1.0"));
    let other = |session: &str| {
        let (s, r) = connect(server.port);
        let hello = format!(
            "{{\"type\":\"hello\",\"protocol\":1,\"token\":\"{TOKEN}\",\"session\":\"{session}\",\"client\":\"test\"}}\n"
        );
        (&s).write_all(hello.as_bytes()).unwrap();
        (s, r)
    };
    // Another session: refused, closed; what it then sends moves nothing.
    let (mut s2, mut r2) = other("intruder");
    let a = answer(&mut r2);
    assert!(
        a.contains("\"busy\"") && a.contains(&format!("t-{TOKEN}")),
        "{a}"
    );
    let _ = s2.write_all(b"{\"type\":\"setup\",\"id\":1,\"mode\":\"forward\"}\n");
    assert_eq!(answer(&mut r2), "", "closed after the refusal");
    w.write_all(b"{\"type\":\"advance\",\"id\":3,\"dt_s\":1.0}\n")
        .unwrap();
    assert!(
        answer(&mut r).contains("\"t_s\":2.0"),
        "the robot was not reset"
    );
    // The same session again (a reconnect): welcomed, the old connection closed.
    let (s3, mut r3) = other(&format!("t-{TOKEN}"));
    assert!(answer(&mut r3).contains("\"welcome\""));
    assert_eq!(answer(&mut r), "", "the old connection is closed");
    // Its controller gone, the robot takes another client.
    drop((s3, r3));
    let mut welcomed = false;
    for _ in 0..50 {
        let (_s4, mut r4) = other("next-team");
        if answer(&mut r4).contains("\"welcome\"") {
            welcomed = true;
            break;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    assert!(welcomed);
    std::thread::sleep(Duration::from_millis(200));
    assert!(server.log_has("session intruder") && server.log_has("controls the robot"));
    assert!(server.log_has("reopened session"));
}

/// Strict and limited: an unknown field anywhere, inside `walk.command` too, is
/// `malformed`; the welcome declares the speed per mode and the longest `advance`, and a
/// request past them is `out_of_range` and does nothing; within them it is done. Ids only
/// grow: an older id, or 0 on anything but a ping, is `unexpected` and not done.
#[test]
fn nested_fields_are_strict_and_limits_are_declared_and_enforced() {
    let server = Server::start(1);
    let (s, mut r) = connect(server.port);
    let mut w = s.try_clone().unwrap();
    w.write_all(hello(TOKEN).as_bytes()).unwrap();
    let welcome: serde_json::Value = serde_json::from_str(&answer(&mut r)).unwrap();
    let caps = &welcome["capabilities"];
    assert_eq!(caps["max_dt_s"], 60.0, "{welcome}");
    let forward_max = caps["speed_limits"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["mode"] == "forward")
        .and_then(|l| l["max"].as_f64())
        .unwrap();
    assert!((0.3..1.0).contains(&forward_max), "{welcome}");
    let mut ask = |line: &str| {
        w.write_all(format!("{line}\n").as_bytes()).unwrap();
        answer(&mut r)
    };
    assert!(ask("{\"type\":\"setup\",\"id\":1,\"mode\":\"forward\"}").contains("\"ok\""));
    for (id, line, code) in [
        (
            2,
            r#""command":{"kind":"follow_line","mode":"forward","speed":0.2,"sped":1}"#,
            "malformed",
        ),
        (
            3,
            r#""command":{"kind":"velocity","forward_mps":0.1,"lateral_mps":0,"turn_radps":0,"forwards_mps":0.2}"#,
            "malformed",
        ),
        (
            4,
            r#""command":{"kind":"follow_line","mode":"forward","speed":3.0}"#,
            "out_of_range",
        ),
        (
            5,
            r#""command":{"kind":"follow_line","mode":"forward","speed":-0.1}"#,
            "out_of_range",
        ),
        (
            6,
            r#""command":{"kind":"velocity","forward_mps":5.0,"lateral_mps":0,"turn_radps":0}"#,
            "out_of_range",
        ),
    ] {
        let a = ask(&format!("{{\"type\":\"walk\",\"id\":{id},{line}}}"));
        assert!(a.contains(&format!("\"code\":\"{code}\"")), "{line}: {a}");
    }
    let a = ask("{\"type\":\"advance\",\"id\":7,\"dt_s\":61}");
    assert!(
        a.contains("\"out_of_range\"") && a.contains("\"id\":7"),
        "{a}"
    );
    // Nothing of that moved the robot; a walk within the limits is done.
    let a = ask("{\"type\":\"advance\",\"id\":8,\"dt_s\":1.0}");
    assert!(
        a.contains("\"t_s\":1.0") && !a.contains("mark_crossed"),
        "{a}"
    );
    let a = ask(&format!(
        "{{\"type\":\"walk\",\"id\":9,\"command\":{{\"kind\":\"follow_line\",\"mode\":\"forward\",\"speed\":{}}}}}",
        0.5 * forward_max
    ));
    assert!(a.contains("\"ok\""), "{a}");
    // Ids only grow: an older one, or 0 on anything but a ping, is not done.
    for (id, why) in [
        (4, "older than the last answered (9)"),
        (0, "for pings only"),
    ] {
        let a = ask(&format!("{{\"type\":\"stop\",\"id\":{id}}}"));
        assert!(
            a.contains("\"unexpected\"") && a.contains(why) && a.contains(&format!("\"id\":{id}")),
            "{a}"
        );
    }
    let a = ask("{\"type\":\"advance\",\"id\":10,\"dt_s\":0.5}");
    assert!(a.contains("\"t_s\":1.5"), "the walk went on: {a}");
}

/// How a proxy rewrites a line.
type Rewrite = fn(String) -> String;

/// A proxy on a port of its own in front of the robot at `upstream`, rewriting every line
/// each way (client to robot with `up`, robot to client with `down`; an empty rewrite drops
/// the line): a robot side that breaks a rule.
fn rewriting_proxy(upstream: u16, up: Rewrite, down: Rewrite) -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for client in listener.incoming().map_while(Result::ok) {
            let Ok(robot) = TcpStream::connect(("127.0.0.1", upstream)) else {
                return;
            };
            let pipe = |from: TcpStream, mut to: TcpStream, f: Rewrite| {
                std::thread::spawn(move || {
                    for line in BufReader::new(from).lines().map_while(Result::ok) {
                        let line = f(line);
                        // An empty rewrite drops the line.
                        if !line.is_empty() && to.write_all(format!("{line}\n").as_bytes()).is_err()
                        {
                            break;
                        }
                    }
                    let _ = to.shutdown(Shutdown::Both);
                });
            };
            pipe(client.try_clone().unwrap(), robot.try_clone().unwrap(), up);
            pipe(robot, client, down);
        }
    });
    port
}

/// `walkcal robot check` certifies the reference robot (every check passes, exit 0), and
/// names the rule a robot side breaks, with exit 1: one that takes unknown fields (a proxy
/// strips them before the robot sees them), one that lets a second controller in (a proxy
/// turns the refusal into a welcome), one that does a repeated request again (a proxy gives
/// it a new id), and one each that takes a wrong token, sends no heartbeats, ignores a speed
/// limit, or takes an e-stop for a stop. A free-running robot passes on what can be checked
/// on it. A robot nobody listens at is one sentence, exit 2.
#[test]
fn robot_check_certifies_the_reference_robot_and_names_a_broken_rule() {
    let server = Server::start(1);
    let check = |port: u16, json: bool| {
        let robot = format!("tcp://127.0.0.1:{port}");
        let mut args = vec!["robot", "check", robot.as_str(), "--token", TOKEN];
        if json {
            args.push("--json");
        }
        walkcal(&args, &std::env::temp_dir())
    };
    let run = |port: u16| {
        let out = check(port, true);
        let v: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
        (out.status.code(), v)
    };
    let failed = |v: &serde_json::Value| -> Vec<String> {
        v["checks"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|c| c["passed"] == false)
            .map(|c| c["name"].as_str().unwrap().to_string())
            .collect()
    };
    // What failed and why, for an assertion's message.
    let why = |v: &serde_json::Value| -> String {
        v["checks"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|c| c["passed"] == false)
            .map(|c| format!("{}: {}", c["name"], c["detail"]))
            .collect::<Vec<_>>()
            .join("; ")
    };
    let (code, v) = run(server.port);
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(v["failed"], 0, "{v}");
    assert!(v["passed"].as_u64().unwrap() >= 15, "{v}");
    // Takes unknown fields.
    let lenient = rewriting_proxy(
        server.port,
        |l| l.replace(",\"extra\":1", "").replace(",\"sped\":1", ""),
        |l| l,
    );
    let (code, v) = run(lenient);
    assert_eq!(code, Some(1), "{v}");
    assert_eq!(
        failed(&v),
        ["unknown field refused", "unknown nested field refused"],
        "{v}"
    );
    // Lets a second controller in.
    let open_door = rewriting_proxy(
        server.port,
        |l| l,
        |l| {
            if l.contains("\"busy\"") {
                r#"{"type":"welcome","protocol":1,"robot_id":"x","capabilities":{"modes":["forward"],"param_ranges":[],"stepped":true,"ground_truth":false}}"#.into()
            } else {
                l
            }
        },
    );
    // This double turns every busy into a welcome, the check's own first hello's too: give
    // the robot a moment to notice that the last check's connections closed.
    std::thread::sleep(Duration::from_secs(1));
    let (code, v) = run(open_door);
    assert_eq!(code, Some(1), "{v}");
    assert_eq!(failed(&v), ["second controller refused"], "{}", why(&v));
    // Does a repeated request again (a proxy gives a repeated id a new one).
    let forgetful = rewriting_proxy(
        server.port,
        |l| {
            static LAST: Mutex<Option<String>> = Mutex::new(None);
            let mut last = LAST.lock().unwrap();
            let again = last.as_deref() == Some(l.as_str()) && l.contains("\"advance\"");
            *last = Some(l.clone());
            if again {
                l.replacen("\"id\":", "\"id\":100", 1)
            } else {
                l
            }
        },
        |l| l,
    );
    let (code, v) = run(forgetful);
    assert_eq!(code, Some(1), "{v}");
    // The first check to fail names it (its new id, higher than the ones that follow,
    // makes them older: those fail after it).
    assert_eq!(
        failed(&v).first().map(String::as_str),
        Some("repeated id answered from memory"),
        "{v}"
    );
    // More broken rules, one each, and the first check to fail names it.
    let broken: [(&str, Rewrite, Rewrite); 4] = [
        (
            "wrong token refused",
            |l| {
                l.replace(
                    "\"token\":\"not-the-token\"",
                    &format!("\"token\":\"{TOKEN}\""),
                )
            },
            |l| l,
        ),
        (
            "heartbeats while idle",
            |l| l,
            |l| {
                if l.contains("\"heartbeat\"") {
                    String::new()
                } else {
                    l
                }
            },
        ),
        (
            "speed limit enforced",
            |l| l.replace("\"speed\":1.6", "\"speed\":0.1"),
            |l| l,
        ),
        (
            "e-stop holds until get_up",
            |l| l.replace("\"type\":\"estop\"", "\"type\":\"stop\""),
            |l| l,
        ),
    ];
    for (rule, up, down) in broken {
        let (code, v) = run(rewriting_proxy(server.port, up, down));
        assert_eq!(code, Some(1), "{rule}: {v}");
        assert_eq!(failed(&v).first().map(String::as_str), Some(rule), "{v}");
    }
    // A free-running robot (it says stepped: false) is checked on what does not need stepped
    // time: the reference robot behind a proxy that says so passes.
    let free_running = rewriting_proxy(
        server.port,
        |l| l,
        |l| l.replace("\"stepped\":true", "\"stepped\":false"),
    );
    let (code, v) = run(free_running);
    assert_eq!((code, failed(&v).len()), (Some(0), 0), "{v}");
    // Nothing listening.
    let free = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = free.local_addr().unwrap().port();
    drop(free);
    assert_refused(&check(port, false), "nothing listening", "cannot connect");
}

/// The Python robot side (robot-side/python, standard library only), a skeleton a team fills
/// in, passes `walkcal robot check` with its toy robot behind it.
#[test]
fn the_python_robot_side_passes_robot_check() {
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/robot-side/python/robot_side.py"
    );
    let mut child = Command::new("python3")
        .args([script, "--listen", "127.0.0.1:0", "--token", TOKEN])
        .stderr(Stdio::piped())
        .spawn()
        .expect("python3 runs (.ci/run checks for it)");
    let mut err = BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    err.read_line(&mut first).unwrap();
    let port = first.trim().rsplit(':').next().unwrap().to_string();
    std::thread::spawn(move || for _ in err.lines().map_while(Result::ok) {});
    let out = walkcal(
        &[
            "robot",
            "check",
            &format!("tcp://127.0.0.1:{port}"),
            "--token",
            TOKEN,
        ],
        &std::env::temp_dir(),
    );
    let _ = child.kill();
    let _ = child.wait();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0), "{text}");
    assert!(
        text.contains("checks passed") && !text.contains("FAIL"),
        "{text}"
    );
}

/// The page cannot drift from the robot: every exchange of docs/robot-link.md's session
/// example is replayed against `walkcal robot serve` (same token and seed) and each answer is
/// the one the page shows (as JSON values; heartbeats aside), and so is the reconnect that
/// goes on from it on a new connection; every line of the other examples is a message the
/// robot or the client would read.
#[test]
fn every_example_in_the_page_is_what_the_reference_robot_answers() {
    let page = include_str!("../../docs/robot-link.md");
    let examples = page
        .split("## Examples")
        .nth(1)
        .expect("an Examples section");
    let blocks: Vec<&str> = examples.split("```").skip(1).step_by(2).collect();
    assert!(
        blocks.len() >= 3,
        "the session, the other messages, the reconnect"
    );
    let server = Server::start(1);
    let (s, mut r) = connect(server.port);
    let mut w = s.try_clone().unwrap();
    let json = |l: &str| -> serde_json::Value {
        serde_json::from_str(l).unwrap_or_else(|e| panic!("{l}: {e}"))
    };
    let mut checked = 0;
    let mut replay = |block: &str, w: &mut TcpStream, r: &mut BufReader<TcpStream>| {
        let lines: Vec<&str> = block.lines().filter(|l| !l.trim().is_empty()).collect();
        for pair in lines.chunks(2) {
            let (ask, said) = (pair[0], pair.get(1).copied().unwrap_or(""));
            let ask = ask.strip_prefix("> ").expect("a client line");
            let said = said
                .strip_prefix("< ")
                .expect("the robot's answer after it");
            w.write_all(format!("{ask}\n").as_bytes()).unwrap();
            let got = answer(r);
            assert_eq!(
                json(&got),
                json(said),
                "the page says, after {ask}:\n{said}\nthe robot: {got}"
            );
            checked += 1;
        }
    };
    replay(blocks[0], &mut w, &mut r);
    // The reconnect goes on from the session, on a new connection; the old one is closed.
    let (s2, mut r2) = connect(server.port);
    replay(blocks[2], &mut s2.try_clone().unwrap(), &mut r2);
    assert_eq!(answer(&mut r), "", "the old connection is closed");
    assert!(checked >= 12, "{checked}");
    for block in &blocks[1..2] {
        for l in block
            .lines()
            .filter(|l| !l.trim().is_empty() && !l.contains("..."))
        {
            if let Some(m) = l.strip_prefix("< ") {
                walkcal_link::protocol::parse_server(m.as_bytes())
                    .unwrap_or_else(|e| panic!("{l}: {e}"));
            } else if let Some(m) = l.strip_prefix("> ") {
                walkcal_link::protocol::parse_client(m.as_bytes())
                    .unwrap_or_else(|e| panic!("{l}: {e}"));
            } else {
                panic!("neither a client nor a robot line: {l}");
            }
        }
    }
}

/// Logging never stalls the robot: with its log pipe full and unread, the server still
/// refuses 1000 wrong-token clients (each a log line, far more than a pipe holds) and then
/// welcomes and serves a good one.
#[test]
fn an_unread_log_does_not_stall_the_server() {
    let server = Server::start_logging(1, false);
    for k in 0..1000 {
        let (s, mut r) = connect(server.port);
        (&s).write_all(hello(&format!("guess-{k}-{}", "x".repeat(100))).as_bytes())
            .unwrap();
        assert!(answer(&mut r).contains("\"bad_token\""), "client {k}");
    }
    let (mut w, mut r) = good_client(server.port);
    w.write_all(b"{\"type\":\"advance\",\"id\":2,\"dt_s\":0.5}\n")
        .unwrap();
    let a = answer(&mut r);
    assert!(a.contains("\"id\":2") && a.contains("\"ok\""), "{a}");
}

#[test]
fn wrong_tokens_are_refused_and_garbage_does_not_stop_the_server() {
    let server = Server::start(1);
    // Wrong token: an error, the connection closed, the server's log says so.
    let (s, mut r) = connect(server.port);
    (&s).write_all(hello("guess").as_bytes()).unwrap();
    assert!(answer(&mut r).contains("\"bad_token\""));
    assert_eq!(answer(&mut r), "", "closed after the refusal");
    // A good client is served while another sends garbage (seeded bytes, some lines).
    let (mut w, mut r) = good_client(server.port);
    let mut junk = TcpStream::connect(("127.0.0.1", server.port)).unwrap();
    let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
    let bytes: Vec<u8> = (0..5000)
        .map(|i| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            if i % 97 == 0 { b'\n' } else { x as u8 }
        })
        .collect();
    let _ = junk.write_all(&bytes);
    let _ = junk.write_all(b"{\"type\":\"advance\",\"id\":9,\"dt_s\":1}\n");
    for id in 2..6 {
        w.write_all(format!("{{\"type\":\"advance\",\"id\":{id},\"dt_s\":0.5}}\n").as_bytes())
            .unwrap();
        let a = answer(&mut r);
        assert!(
            a.contains(&format!("\"id\":{id}")) && a.contains("\"ok\""),
            "{a}"
        );
    }
    // The junk connection was told, then closed; the server still takes new clients.
    let mut rest = Vec::new();
    junk.set_read_timeout(Some(Duration::from_secs(10)))
        .unwrap();
    let _ = junk.read_to_end(&mut rest);
    assert!(String::from_utf8_lossy(&rest).contains("\"malformed\""));
    let (_w2, _r2) = good_client_from(server.port, 6);
    std::thread::sleep(Duration::from_millis(200));
    assert!(server.log_has("refused client") && server.log_has("wrong token"));
    assert!(server.log_has("bad lines, closing"));

    // The command line: a wrong token, and nothing listening.
    let dir = scratch("link-bad");
    let robot = format!("tcp://127.0.0.1:{}", server.port);
    let mut args = calibrate_args(&robot, "p.toml", "l.jsonl");
    let t = args.iter().position(|a| a == TOKEN).unwrap();
    args[t] = "guess".into();
    assert_refused(&run(&dir, args), "wrong token", "refused the connection");
    let free = TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let args = calibrate_args(&format!("tcp://127.0.0.1:{free}"), "p.toml", "l.jsonl");
    assert_refused(&run(&dir, args), "nothing listening", "cannot connect");
    assert!(!dir.join("p.toml").exists() && !dir.join("l.jsonl").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn localization_over_the_link_matches_the_sim() {
    let dir = scratch("link-loc");
    let profile = include_str!("data/forward-odometry.toml");
    std::fs::write(dir.join("p.toml"), profile).unwrap();
    let server = Server::start(9);
    let args = |robot: &str, log: &str| -> Vec<String> {
        [
            "localize",
            "--robot",
            robot,
            "--token",
            TOKEN,
            "--profile",
            "p.toml",
            "--trajectory",
            "linear",
            "--seeds",
            "1",
            "--seed",
            "2",
            "--log",
            log,
            "--json",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let tcp_robot = format!("tcp://127.0.0.1:{}", server.port);
    let (sim, tcp) = std::thread::scope(|s| {
        let sim = s.spawn(|| crate::common::stdout_json(&run(&dir, args("sim", "sim.jsonl"))));
        let tcp = s.spawn(|| crate::common::stdout_json(&run(&dir, args(&tcp_robot, "tcp.jsonl"))));
        (sim.join().unwrap(), tcp.join().unwrap())
    });
    assert_eq!(sim["conditions"], tcp["conditions"]);
    assert!(sim["conditions"]["original"]["mean_mm"].as_f64().unwrap() > 0.0);
    std::fs::remove_dir_all(&dir).ok();
}
