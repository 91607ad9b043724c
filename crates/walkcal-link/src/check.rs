//! `walkcal robot check`: a conformance test of a robot side against docs/robot-link.md, for a
//! team to run against its own implementation before it relies on it at a venue.
//!
//! Each check opens its own connections and speaks the protocol line by line (not through
//! [`crate::TcpRobot`], which forgives what a check must notice): the handshake and its
//! refusals, one controller, every request, strictness, repeated and older ids, the declared
//! limits, heartbeats, and a short line-follow whose marks must arrive. A free-running robot
//! (`stepped: false`) is checked on what does not depend on stepping its time.

use crate::protocol::{MAX_LINE_BYTES, PROTOCOL_VERSION};
use serde::Serialize;
use serde_json::{Value, json};
use std::io::{BufRead, BufReader, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::{Duration, Instant};

/// The outcome of one check.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CheckResult {
    /// Its name (what it checks, a few words).
    pub name: String,
    /// It passed.
    pub passed: bool,
    /// What was seen, in a sentence.
    pub detail: String,
}

/// Why the robot could not be checked at all.
#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    /// The address does not resolve or nothing listens there.
    #[error("robot check: cannot connect to {addr}: {why}")]
    Connect {
        /// HOST:PORT.
        addr: String,
        /// What failed.
        why: String,
    },
}

/// How long a check waits for one answer, s.
const ANSWER_S: f64 = 10.0;

/// One connection of a check.
struct Conn {
    r: BufReader<TcpStream>,
    w: TcpStream,
    heartbeats: usize,
}

impl Conn {
    fn open(addr: &str) -> Result<Self, String> {
        let a = addr
            .to_socket_addrs()
            .map_err(|e| e.to_string())?
            .next()
            .ok_or_else(|| "the address resolves to nothing".to_string())?;
        let s =
            TcpStream::connect_timeout(&a, Duration::from_secs(3)).map_err(|e| e.to_string())?;
        s.set_read_timeout(Some(Duration::from_secs_f64(ANSWER_S)))
            .map_err(|e| e.to_string())?;
        s.set_nodelay(true).map_err(|e| e.to_string())?;
        Ok(Self {
            r: BufReader::new(s.try_clone().map_err(|e| e.to_string())?),
            w: s,
            heartbeats: 0,
        })
    }

    fn send(&mut self, v: &Value) -> Result<(), String> {
        self.send_raw(&v.to_string())
    }

    fn send_raw(&mut self, line: &str) -> Result<(), String> {
        self.w
            .write_all(format!("{line}\n").as_bytes())
            .map_err(|e| format!("send: {e}"))
    }

    /// The next line that is not a heartbeat, as JSON; None when the robot closed the
    /// connection.
    fn next(&mut self) -> Result<Option<Value>, String> {
        loop {
            let mut buf = Vec::new();
            let n = std::io::Read::take(&mut self.r, MAX_LINE_BYTES as u64 + 1)
                .read_until(b'\n', &mut buf)
                .map_err(|e| format!("no answer in {ANSWER_S:.0} s ({e})"))?;
            if n == 0 {
                return Ok(None);
            }
            let v: Value = serde_json::from_slice(&buf).map_err(|e| {
                format!(
                    "the robot sent a line that is not JSON ({e}): {}",
                    String::from_utf8_lossy(&buf).trim()
                )
            })?;
            if v["type"] == "heartbeat" {
                self.heartbeats += 1;
                continue;
            }
            return Ok(Some(v));
        }
    }

    /// Sends `v` and returns the answer (an error when the robot closed the connection).
    fn ask(&mut self, v: Value) -> Result<Value, String> {
        self.send(&v)?;
        self.next()?
            .ok_or_else(|| format!("the robot closed the connection after {v}"))
    }

    /// The heartbeats that come in `s` seconds while nothing is asked (anything else the
    /// robot sends unasked is an error).
    fn heartbeats_for(&mut self, s: f64) -> Result<usize, String> {
        let deadline = Instant::now() + Duration::from_secs_f64(s);
        let mut n = 0;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                break;
            }
            self.r
                .get_ref()
                .set_read_timeout(Some(left))
                .map_err(|e| e.to_string())?;
            let mut line = String::new();
            match self.r.read_line(&mut line) {
                Ok(0) => return Err("the robot closed the connection".into()),
                Ok(_) if line.contains("\"heartbeat\"") => n += 1,
                Ok(_) => return Err(format!("the robot sent {} unasked", line.trim())),
                Err(_) => break,
            }
        }
        self.r
            .get_ref()
            .set_read_timeout(Some(Duration::from_secs_f64(ANSWER_S)))
            .map_err(|e| e.to_string())?;
        self.heartbeats += n;
        Ok(n)
    }

    /// True once the robot has closed the connection (it sends nothing more but heartbeats).
    fn closed(&mut self) -> bool {
        matches!(self.next(), Ok(None) | Err(_))
    }
}

fn hello(token: &str, session: &str, protocol: u32) -> Value {
    json!({"type": "hello", "protocol": protocol, "token": token, "session": session,
        "client": "walkcal robot check"})
}

/// The error code of an answer, if it is an error.
fn code(v: &Value) -> Option<&str> {
    (v["type"] == "error").then(|| v["code"].as_str().unwrap_or(""))
}

/// What a check found: Ok(detail) passed, Err(detail) failed.
type Found = Result<String, String>;

/// The checks, in order, against the robot at `addr` (HOST:PORT) with `token`.
pub fn check(addr: &str, token: &str) -> Result<Vec<CheckResult>, CheckError> {
    let session = format!("check-{}", std::process::id());
    let mut first = Conn::open(addr).map_err(|why| CheckError::Connect {
        addr: addr.into(),
        why,
    })?;
    let mut out = Vec::new();
    let mut record = |name: &str, f: Found| {
        out.push(match f {
            Ok(detail) => CheckResult {
                name: name.into(),
                passed: true,
                detail,
            },
            Err(detail) => CheckResult {
                name: name.into(),
                passed: false,
                detail,
            },
        })
    };
    // The handshake: what the rest of the checks go by. A robot still busy with a client
    // that has just left is given the 3 s walkcal gives it.
    let asked = Instant::now();
    let mut welcome = first.ask(hello(token, &session, PROTOCOL_VERSION));
    while matches!(&welcome, Ok(w) if code(w) == Some("busy"))
        && asked.elapsed() < Duration::from_secs(3)
    {
        std::thread::sleep(Duration::from_millis(100));
        first = Conn::open(addr).map_err(|why| CheckError::Connect {
            addr: addr.into(),
            why,
        })?;
        welcome = first.ask(hello(token, &session, PROTOCOL_VERSION));
    }
    let caps = match &welcome {
        Ok(w) if w["type"] == "welcome" => w["capabilities"].clone(),
        _ => Value::Null,
    };
    record(
        "handshake",
        match &welcome {
            Ok(w) if w["type"] == "welcome" => {
                let ranges = caps["param_ranges"].as_array().map_or(0, Vec::len);
                let modes = caps["modes"].as_array().map_or(0, Vec::len);
                if ranges == 8 && modes > 0 && caps["stepped"].is_boolean() {
                    Ok(format!(
                        "welcome from {}: {modes} modes, 8 parameter ranges, stepped {}",
                        w["robot_id"], caps["stepped"]
                    ))
                } else {
                    Err(format!("the welcome's capabilities are incomplete: {caps}"))
                }
            }
            Ok(w) => Err(format!("hello answered with {w}, not a welcome")),
            Err(e) => Err(e.clone()),
        },
    );
    if caps.is_null() {
        return Ok(out);
    }
    let stepped = caps["stepped"].as_bool().unwrap_or(false);
    let forward = caps["modes"]
        .as_array()
        .is_some_and(|m| m.iter().any(|x| x == "forward"));
    let mut id = 0u64;
    let mut next_id = || {
        id += 1;
        id
    };
    let ok = |v: &Value| v["type"] == "ok";
    // Refusals.
    for (name, hello_line, want) in [
        (
            "wrong token refused",
            hello("not-the-token", "check-x", PROTOCOL_VERSION),
            "bad_token",
        ),
        (
            "other version refused",
            hello(token, "check-y", PROTOCOL_VERSION + 1),
            "bad_version",
        ),
        (
            "second controller refused",
            hello(token, "check-intruder", PROTOCOL_VERSION),
            "busy",
        ),
    ] {
        record(
            name,
            Conn::open(addr).and_then(|mut c| {
                let a = c.ask(hello_line)?;
                if code(&a) != Some(want) {
                    return Err(format!("answered {a}, not an error of code {want}"));
                }
                if !c.closed() {
                    return Err("the connection stayed open after the refusal".into());
                }
                Ok(format!("error {want}, connection closed"))
            }),
        );
    }
    // Requests.
    let setup_mode = if forward {
        "forward"
    } else {
        caps["modes"][0].as_str().unwrap_or("forward")
    };
    record(
        "setup",
        first
            .ask(json!({"type": "setup", "id": next_id(), "mode": setup_mode}))
            .and_then(|a| match a["mark_spacing"].as_f64() {
                Some(s) if ok(&a) && s > 0.0 => Ok(format!("ok, mark spacing {s}")),
                _ => Err(format!("answered {a}, not ok with a mark_spacing above 0")),
            }),
    );
    let default_params = json!({"hf_mm": 88.0, "hb_mm": 92.0, "hdf_mm": 9.0, "hdb_mm": 9.0,
        "fso_mm": 5.0, "bso_mm": 5.0, "ffo_mm": 5.0, "bfo_mm": -5.0});
    record(
        "set_params",
        first
            .ask(json!({"type": "set_params", "id": next_id(), "params": default_params}))
            .and_then(|a| {
                if ok(&a) {
                    Ok("ok".into())
                } else {
                    Err(format!("answered {a}"))
                }
            }),
    );
    record(
        "ping",
        first.ask(json!({"type": "ping", "id": 0})).and_then(|a| {
            if a["type"] == "pong" && a["id"] == 0 && a["t_s"].is_number() {
                Ok("pong".into())
            } else {
                Err(format!("answered {a}, not a pong of id 0"))
            }
        }),
    );
    // Heartbeats come while nothing is asked.
    record(
        "heartbeats while idle",
        first.heartbeats_for(1.6).and_then(|n| {
            if n >= 2 {
                Ok(format!("{n} heartbeats in 1.6 s"))
            } else {
                Err(format!("{n} heartbeats in 1.6 s (one every 0.5 s wanted)"))
            }
        }),
    );
    // Strictness.
    let strict = [
        (
            "unknown field refused",
            format!(r#"{{"type":"stop","id":{},"extra":1}}"#, next_id()),
        ),
        (
            "unknown nested field refused",
            format!(
                r#"{{"type":"walk","id":{},"command":{{"kind":"follow_line","mode":"{setup_mode}","speed":0.1,"sped":1}}}}"#,
                next_id()
            ),
        ),
        ("a line that is not JSON refused", "{not json".to_string()),
    ];
    for (name, line) in strict {
        record(
            name,
            first
                .send_raw(&line)
                .and_then(|_| first.next())
                .and_then(|a| match a {
                    Some(a) if code(&a) == Some("malformed") => Ok("malformed".into()),
                    Some(a) => Err(format!("answered {a}, not malformed")),
                    None => Err("the robot closed the connection".into()),
                }),
        );
    }
    record(
        "still served after bad lines",
        first.ask(json!({"type": "ping", "id": 0})).and_then(|a| {
            if a["type"] == "pong" {
                Ok("pong".into())
            } else {
                Err(format!("answered {a}"))
            }
        }),
    );
    // Limits.
    let limit = caps["speed_limits"]
        .as_array()
        .and_then(|l| l.iter().find(|x| x["mode"] == setup_mode))
        .and_then(|x| x["max"].as_f64());
    record(
        "speed limit enforced",
        match limit {
            None => Ok("no speed limits declared (nothing to check)".into()),
            Some(max) => first
                .ask(json!({"type": "walk", "id": next_id(), "command":
                    {"kind": "follow_line", "mode": setup_mode, "speed": 2.0 * max + 1.0}}))
                .and_then(|a| match code(&a) {
                    Some("out_of_range") => Ok(format!("out_of_range past {max}")),
                    _ => Err(format!("a speed of {} answered {a}", 2.0 * max + 1.0)),
                }),
        },
    );
    // Ids: a repeat is answered from memory; an older id is not done.
    let walk_speed = limit.map_or(0.15, |m| (0.5 * m).min(0.15));
    let started = first.ask(json!({"type": "walk", "id": next_id(), "command":
        {"kind": "follow_line", "mode": setup_mode, "speed": walk_speed}}));
    let repeat_id = next_id();
    let advance = json!({"type": "advance", "id": repeat_id, "dt_s": 0.5});
    record(
        "repeated id answered from memory",
        started
            .and_then(|_| first.ask(advance.clone()))
            .and_then(|a| Ok((a.clone(), first.ask(advance.clone())?)))
            .and_then(|(a, b)| {
                if !ok(&a) {
                    Err(format!("the advance answered {a}"))
                } else if a != b {
                    Err(format!(
                        "the same request answered twice differently: {a} then {b}"
                    ))
                } else {
                    Ok(format!("the same answer, robot time {}", a["t_s"]))
                }
            }),
    );
    record(
        "older id refused",
        first
            .ask(json!({"type": "stop", "id": 1}))
            .and_then(|a| match code(&a) {
                Some("unexpected") => Ok("unexpected".into()),
                _ => Err(format!(
                    "id 1 after {repeat_id} answered {a}, not unexpected"
                )),
            }),
    );
    // A short line-follow: marks arrive, and a stepped robot's time moves by what it was asked.
    let mut marks = 0usize;
    let mut times_ok = true;
    let mut last_t: Option<f64> = None;
    let follow: Found = (|| {
        let a = first.ask(json!({"type": "walk", "id": next_id(), "command":
            {"kind": "follow_line", "mode": setup_mode, "speed": walk_speed}}))?;
        if !ok(&a) {
            return Err(format!("follow_line answered {a}"));
        }
        let deadline = Instant::now() + Duration::from_secs(60);
        for _ in 0..40 {
            let a = first.ask(json!({"type": "advance", "id": next_id(), "dt_s": 0.5}))?;
            if !ok(&a) {
                return Err(format!("an advance answered {a}"));
            }
            let t = a["t_s"].as_f64().unwrap_or(f64::NAN);
            if let (true, Some(p)) = (stepped, last_t) {
                times_ok &= (t - p - 0.5f64).abs() < 1e-6;
            }
            last_t = Some(t);
            marks += a["events"].as_array().map_or(0, |e| {
                e.iter()
                    .filter(|x| x["kind"]["event"] == "mark_crossed")
                    .count()
            });
            if marks >= 3 || Instant::now() > deadline {
                break;
            }
        }
        let _ = first.ask(json!({"type": "stop", "id": next_id()}))?;
        match (marks >= 3, times_ok) {
            (true, true) => Ok(format!(
                "{marks} marks in {:.1} s of robot time",
                last_t.unwrap_or(0.0)
            )),
            (false, _) => Err(format!(
                "{marks} marks seen in 20 s of robot time (3 wanted)"
            )),
            (_, false) => Err("a stepped robot's time did not move by the advance asked".into()),
        }
    })();
    record("line follow with marks", follow);
    // E-stop: it holds until get_up.
    record(
        "e-stop holds until get_up",
        (|| {
            let a = first.ask(json!({"type": "estop", "id": next_id()}))?;
            if !ok(&a) {
                return Err(format!("estop answered {a}"));
            }
            let b = first.ask(json!({"type": "walk", "id": next_id(), "command":
                {"kind": "follow_line", "mode": setup_mode, "speed": walk_speed}}))?;
            if b["type"] != "error" || b["robot_error"]["kind"] != "e_stopped" {
                return Err(format!("a walk after the e-stop answered {b}"));
            }
            let c = first.ask(json!({"type": "get_up", "id": next_id()}))?;
            if !ok(&c) {
                return Err(format!("get_up answered {c}"));
            }
            Ok("walk refused as e_stopped, get_up ok".into())
        })(),
    );
    // A robot that declares it swaps its battery: it then reports a charged one.
    if caps["battery_swap"] == true {
        record(
            "swap_battery gives a charged battery",
            (|| {
                let a = first.ask(json!({"type": "swap_battery", "id": next_id()}))?;
                if !ok(&a) {
                    return Err(format!("swap_battery answered {a}"));
                }
                let b = first.ask(json!({"type": "advance", "id": next_id(), "dt_s": 1.5}))?;
                let charge = b["events"].as_array().and_then(|e| {
                    e.iter()
                        .filter(|e| e["kind"]["event"] == "status")
                        .filter_map(|e| e["kind"]["battery_frac"].as_f64())
                        .next_back()
                });
                match charge {
                    Some(c) if c >= 0.9 => Ok(format!("ok, then a status of {:.0} %", 100.0 * c)),
                    Some(c) => Err(format!(
                        "after swap_battery the status said {:.0} % (90 % or more wanted)",
                        100.0 * c
                    )),
                    None => Err(format!("no status in 1.5 s after swap_battery: {b}")),
                }
            })(),
        );
    }
    // A reconnect of the same session replaces the old connection.
    record(
        "reconnect replaces the old connection",
        Conn::open(addr).and_then(|mut c| {
            let a = c.ask(hello(token, &session, PROTOCOL_VERSION))?;
            if a["type"] != "welcome" {
                return Err(format!("the same session again answered {a}"));
            }
            if !first.closed() {
                return Err("the old connection stayed open".into());
            }
            let heard = first.heartbeats;
            Ok(format!(
                "welcomed, the old connection closed ({heard} heartbeats heard on it)"
            ))
        }),
    );
    Ok(out)
}

#[cfg(test)]
mod tests {
    //! The result type reads as a report: every check named, passed or not, with a sentence.
    use super::*;

    #[test]
    fn an_address_where_nothing_listens_is_one_error() {
        let free = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = free.local_addr().unwrap().to_string();
        drop(free);
        let e = check(&addr, "t").unwrap_err().to_string();
        assert!(
            e.starts_with("robot check: cannot connect to 127.0.0.1:"),
            "{e}"
        );
    }
}
