//! [`TcpRobot`]: a robot at the other end of a robot link.
//!
//! One request is in flight at a time. When the link fails (the connection drops, the robot
//! goes silent, an answer does not come or comes garbled), the client reconnects with
//! backoff, says hello again with the same session and repeats the request with the same id:
//! the robot answers a repeated id from memory, so nothing is done twice and nothing is lost.
//! What happened goes to the `on_link` callback at once and into the event stream (as
//! [`RobotEventKind::Link`]) with the next events.

use super::protocol::{
    Capabilities, ClientMsg, PROTOCOL_VERSION, ServerMsg, parse_server, to_line,
};
use super::server::{read_line_limited, send};
use std::io::BufReader;
use std::net::{TcpStream, ToSocketAddrs};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use walkcal_core::gait::{WalkMode, WalkParams};
use walkcal_core::robot::{
    GroundTruth, Robot, RobotError, RobotEvent, RobotEventKind, RobotInfo, Setup, WalkCommand,
};

/// How the client treats the link.
#[derive(Clone)]
pub struct LinkOptions {
    /// The shared token.
    pub token: String,
    /// No message from the robot for this long: the link is lost, s.
    pub silence_s: f64,
    /// No answer to a request for this long (heartbeats coming): ask again, s.
    pub answer_timeout_s: f64,
    /// Longest wait between reconnection attempts, s.
    pub max_backoff_s: f64,
    /// Give up after the robot has been unreachable this long, s.
    pub give_up_s: f64,
    /// Told about link failures and recoveries as they happen.
    pub on_link: Arc<dyn Fn(&str) + Send + Sync>,
}

impl LinkOptions {
    /// Defaults: silence after 3 s, answers within 5 s, backoff up to 2 s, give up after
    /// 120 s unreachable; link messages go nowhere.
    pub fn new(token: &str) -> Self {
        Self {
            token: token.into(),
            silence_s: 3.0,
            answer_timeout_s: 5.0,
            max_backoff_s: 2.0,
            give_up_s: 120.0,
            on_link: Arc::new(|_| {}),
        }
    }
}

/// An open connection.
struct Conn {
    reader: BufReader<TcpStream>,
    writer: Arc<Mutex<TcpStream>>,
    stop_pings: Arc<AtomicBool>,
}

impl Drop for Conn {
    fn drop(&mut self) {
        self.stop_pings.store(true, Ordering::SeqCst);
        if let Ok(s) = self.writer.lock() {
            let _ = s.shutdown(std::net::Shutdown::Both);
        }
    }
}

/// Why one exchange failed.
enum Failure {
    /// The link is broken: reconnect.
    Link(String),
    /// The robot refused for good (token, version): stop.
    Refused(String),
    /// Another client controls the robot.
    Busy(String),
}

/// How long a first connection waits for a robot another client controls to come free, s:
/// a controller that has just closed its connection may not have been noticed yet.
const BUSY_WAIT_S: f64 = 3.0;

/// A robot over TCP.
pub struct TcpRobot {
    addr: String,
    opts: LinkOptions,
    session: String,
    conn: Option<Conn>,
    next_id: u64,
    robot_id: String,
    caps: Capabilities,
    t_s: f64,
    truth: Option<GroundTruth>,
    /// Link messages not yet delivered with events.
    pending_notes: Vec<String>,
    mark_spacing: f64,
}

impl TcpRobot {
    /// Connects to the robot at `addr` (HOST:PORT), shakes hands and sets it up as `setup`
    /// says (its mode's layout, its start, a simulator's seed). Errors name the address.
    pub fn connect(addr: &str, opts: LinkOptions, setup: &Setup) -> Result<Self, RobotError> {
        let mode = setup.mode;
        let session = format!(
            "walkcal-{}-{}",
            std::process::id(),
            chrono::Utc::now().timestamp_micros()
        );
        let mut r = Self {
            addr: addr.into(),
            opts,
            session,
            conn: None,
            next_id: 1,
            robot_id: String::new(),
            caps: Capabilities {
                modes: Vec::new(),
                param_ranges: Vec::new(),
                stepped: false,
                ground_truth: false,
                speed_limits: Vec::new(),
                max_dt_s: super::protocol::DEFAULT_MAX_DT_S,
                battery_swap: false,
            },
            t_s: 0.0,
            truth: None,
            pending_notes: Vec::new(),
            mark_spacing: 0.2,
        };
        // The first connection must work: a wrong address or token is the operator's to fix,
        // and a robot another client controls is refused once it has stayed busy a moment.
        let asked = std::time::Instant::now();
        loop {
            match r.open() {
                Ok(()) => break,
                Err(Failure::Busy(_)) if asked.elapsed().as_secs_f64() < BUSY_WAIT_S => {
                    std::thread::sleep(Duration::from_millis(100));
                }
                Err(Failure::Link(m) | Failure::Refused(m) | Failure::Busy(m)) => {
                    return Err(RobotError::Link(m));
                }
            }
        }
        if !r.caps.modes.contains(&mode) {
            return Err(RobotError::Link(format!(
                "robot at {addr} cannot walk {}",
                mode.name()
            )));
        }
        r.setup(
            mode,
            setup.start.map(|(x, y, h)| [x, y, h]),
            Some(setup.seed),
        )?;
        Ok(r)
    }

    /// Puts the robot at the layout of `mode` (and, where given, at `start` and, for a
    /// simulator, on a run seeded with `seed`).
    pub fn setup(
        &mut self,
        mode: WalkMode,
        start: Option<[f64; 3]>,
        seed: Option<u64>,
    ) -> Result<(), RobotError> {
        let reply = self.request(|id| ClientMsg::Setup {
            id,
            mode,
            start,
            seed,
        })?;
        if let ServerMsg::Ok {
            mark_spacing: Some(s),
            ..
        } = reply
            && s.is_finite()
            && s > 0.0
        {
            self.mark_spacing = s;
        }
        Ok(())
    }

    /// Mark spacing of the layout the robot stands at (m, or rad for the star).
    pub fn mark_spacing(&self) -> f64 {
        self.mark_spacing
    }

    /// What the robot declared.
    pub fn capabilities(&self) -> &Capabilities {
        &self.caps
    }

    fn note(&mut self, msg: String) {
        (self.opts.on_link)(&msg);
        self.pending_notes.push(msg);
    }

    /// Opens a connection and shakes hands.
    fn open(&mut self) -> Result<(), Failure> {
        self.conn = None;
        let addr = self
            .addr
            .to_socket_addrs()
            .map_err(|e| Failure::Refused(format!("robot address {}: {e}", self.addr)))?
            .next()
            .ok_or_else(|| {
                Failure::Refused(format!("robot address {} resolves to nothing", self.addr))
            })?;
        let stream = TcpStream::connect_timeout(&addr, Duration::from_secs(3))
            .map_err(|e| Failure::Link(format!("cannot connect to {}: {e}", self.addr)))?;
        let io = |e: std::io::Error| Failure::Link(format!("{}: {e}", self.addr));
        stream.set_nodelay(true).map_err(io)?;
        stream
            .set_read_timeout(Some(Duration::from_secs_f64(self.opts.silence_s)))
            .map_err(io)?;
        let writer = Arc::new(Mutex::new(stream.try_clone().map_err(io)?));
        let mut conn = Conn {
            reader: BufReader::new(stream),
            writer,
            stop_pings: Arc::new(AtomicBool::new(false)),
        };
        let hello = ClientMsg::Hello {
            protocol: PROTOCOL_VERSION,
            token: self.opts.token.clone(),
            session: self.session.clone(),
            client: format!("walkcal {}", env!("CARGO_PKG_VERSION")),
        };
        send(&conn.writer, &to_line(&hello)).map_err(io)?;
        let mut buf = Vec::new();
        loop {
            match read_line_limited(&mut conn.reader, &mut buf) {
                Ok(Some(())) => {}
                Ok(None) => return Err(Failure::Link(format!("{} closed the link", self.addr))),
                Err(e) => return Err(Failure::Link(format!("{}: no welcome: {e}", self.addr))),
            }
            match parse_server(&buf) {
                Ok(ServerMsg::Welcome {
                    protocol,
                    robot_id,
                    capabilities,
                }) => {
                    if protocol != PROTOCOL_VERSION {
                        return Err(Failure::Refused(format!(
                            "robot at {} speaks protocol {protocol}, not {PROTOCOL_VERSION}",
                            self.addr
                        )));
                    }
                    self.robot_id = robot_id;
                    self.caps = capabilities;
                    break;
                }
                Ok(ServerMsg::Error { code, message, .. })
                    if code == "bad_token" || code == "bad_version" || code == "busy" =>
                {
                    let m = format!("robot at {} refused the connection: {message}", self.addr);
                    return Err(if code == "busy" {
                        Failure::Busy(m)
                    } else {
                        Failure::Refused(m)
                    });
                }
                // Heartbeats before the welcome, or a garbled line: wait for the welcome.
                _ => {}
            }
        }
        // Pings keep the robot's view of us alive while no request is made.
        let (w, stop) = (conn.writer.clone(), conn.stop_pings.clone());
        std::thread::spawn(move || {
            while !stop.load(Ordering::SeqCst) {
                std::thread::sleep(Duration::from_millis(1000));
                if stop.load(Ordering::SeqCst)
                    || send(&w, &to_line(&ClientMsg::Ping { id: 0 })).is_err()
                {
                    break;
                }
            }
        });
        self.conn = Some(conn);
        Ok(())
    }

    /// Reconnects with backoff until it works or `give_up_s` has passed.
    fn reconnect(&mut self, why: &str) -> Result<(), RobotError> {
        self.conn = None;
        let start = Instant::now();
        let mut wait = 0.1f64;
        let mut attempt = 0;
        self.note(format!(
            "link lost ({why}): the run waits while it reconnects"
        ));
        loop {
            attempt += 1;
            match self.open() {
                Ok(()) => {
                    self.note(format!(
                        "link back after {attempt} attempt(s), {:.1} s; the request in flight is repeated",
                        start.elapsed().as_secs_f64()
                    ));
                    return Ok(());
                }
                Err(Failure::Refused(m) | Failure::Busy(m)) => return Err(RobotError::Link(m)),
                Err(Failure::Link(m)) => {
                    if start.elapsed().as_secs_f64() > self.opts.give_up_s {
                        return Err(RobotError::Link(format!(
                            "robot at {} unreachable for {:.0} s: {m}",
                            self.addr, self.opts.give_up_s
                        )));
                    }
                }
            }
            std::thread::sleep(Duration::from_secs_f64(wait));
            wait = (wait * 2.0).min(self.opts.max_backoff_s);
        }
    }

    /// Sends a request and waits for its answer, through any number of link failures.
    fn request(&mut self, make: impl Fn(u64) -> ClientMsg) -> Result<ServerMsg, RobotError> {
        let id = self.next_id;
        self.next_id += 1;
        let line = to_line(&make(id));
        loop {
            if self.conn.is_none() {
                self.reconnect("not connected")?;
            }
            match self.exchange(id, &line) {
                Ok(ServerMsg::Error {
                    robot_error: Some(e),
                    ..
                }) => return Err(e),
                Ok(ServerMsg::Error { code, message, .. }) => {
                    return Err(RobotError::Link(format!(
                        "robot at {} answered {code}: {message}",
                        self.addr
                    )));
                }
                Ok(reply) => {
                    if let ServerMsg::Ok { t_s, truth, .. } = &reply {
                        self.t_s = *t_s;
                        self.truth = *truth;
                    }
                    return Ok(reply);
                }
                Err(Failure::Refused(m) | Failure::Busy(m)) => return Err(RobotError::Link(m)),
                Err(Failure::Link(why)) => self.reconnect(&why)?,
            }
        }
    }

    /// One send and the wait for the answer to `id` on the current connection; asks again on
    /// the same connection when the answer is garbled or late.
    fn exchange(&mut self, id: u64, line: &str) -> Result<ServerMsg, Failure> {
        let addr = self.addr.clone();
        let answer_timeout = self.opts.answer_timeout_s;
        let mut notes = Vec::new();
        let out = (|| {
            let conn = self
                .conn
                .as_mut()
                .ok_or_else(|| Failure::Link("not connected".into()))?;
            send(&conn.writer, line).map_err(|e| Failure::Link(format!("send: {e}")))?;
            let mut asked = Instant::now();
            let mut buf = Vec::new();
            loop {
                match read_line_limited(&mut conn.reader, &mut buf) {
                    Ok(Some(())) => {}
                    Ok(None) => return Err(Failure::Link(format!("{addr} closed the link"))),
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) =>
                    {
                        return Err(Failure::Link("the robot went silent".into()));
                    }
                    Err(e) => return Err(Failure::Link(format!("receive: {e}"))),
                }
                let again = match parse_server(&buf) {
                    Ok(ServerMsg::Ok { id: got, .. })
                    | Ok(ServerMsg::Error { id: Some(got), .. })
                        if got != id =>
                    {
                        // A late answer to an earlier copy: already dealt with.
                        false
                    }
                    Ok(m @ ServerMsg::Ok { .. }) | Ok(m @ ServerMsg::Error { id: Some(_), .. }) => {
                        return Ok(m);
                    }
                    Ok(ServerMsg::Error {
                        id: None,
                        code,
                        message,
                        ..
                    }) => {
                        // The robot could not read a line of ours: it may have been this one.
                        notes.push(format!(
                            "robot could not read a request ({code}: {message}); asked again"
                        ));
                        true
                    }
                    Ok(_) => false,
                    Err(e) => {
                        notes.push(format!("garbled line from the robot ({e}); asked again"));
                        true
                    }
                };
                if again || asked.elapsed().as_secs_f64() > answer_timeout {
                    send(&conn.writer, line).map_err(|e| Failure::Link(format!("send: {e}")))?;
                    asked = Instant::now();
                }
            }
        })();
        for n in notes {
            self.note(n);
        }
        out
    }

    fn command(&mut self, make: impl Fn(u64) -> ClientMsg) -> Result<(), RobotError> {
        self.request(make).map(|_| ())
    }
}

impl Robot for TcpRobot {
    fn info(&self) -> RobotInfo {
        RobotInfo {
            id: self.robot_id.clone(),
            modes: self.caps.modes.clone(),
            has_ground_truth: self.caps.ground_truth,
            can_swap_battery: self.caps.battery_swap,
        }
    }

    fn set_params(&mut self, params: &WalkParams) -> Result<(), RobotError> {
        // Never send what the robot did not declare it accepts.
        let params = self.caps.clamp(params);
        self.command(|id| ClientMsg::SetParams { id, params })
    }

    fn walk(&mut self, command: WalkCommand) -> Result<(), RobotError> {
        // Within the robot's declared limits, as parameters are within its ranges.
        let command = self.caps.clamp_walk(command);
        self.command(|id| ClientMsg::Walk { id, command })
    }

    fn stop(&mut self) -> Result<(), RobotError> {
        self.command(|id| ClientMsg::Stop { id })
    }

    fn estop(&mut self) -> Result<(), RobotError> {
        self.command(|id| ClientMsg::Estop { id })
    }

    fn get_up(&mut self) -> Result<(), RobotError> {
        self.command(|id| ClientMsg::GetUp { id })
    }

    fn swap_battery(&mut self) -> Result<bool, RobotError> {
        // Only a robot that declared it: a real robot's operator is asked instead.
        if !self.caps.battery_swap {
            return Ok(false);
        }
        self.command(|id| ClientMsg::SwapBattery { id })?;
        Ok(true)
    }

    fn advance(&mut self, dt_s: f64) -> Result<Vec<RobotEvent>, RobotError> {
        let reply = self.request(|id| ClientMsg::Advance { id, dt_s })?;
        let mut events: Vec<RobotEvent> = self
            .pending_notes
            .drain(..)
            .map(|message| RobotEvent {
                t_s: self.t_s,
                kind: RobotEventKind::Link { message },
            })
            .collect();
        if let ServerMsg::Ok { events: e, .. } = reply {
            events.extend(e);
        }
        Ok(events)
    }

    fn time_s(&self) -> f64 {
        self.t_s
    }

    fn ground_truth(&self) -> Option<GroundTruth> {
        self.truth
    }
}
