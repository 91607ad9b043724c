//! `walkcal robot serve`: a robot behind the robot-link protocol (the simulated one, built by
//! the opener the binary gives).
//!
//! One thread per connection; the robot is shared. The simulator is stepped: its time moves
//! only on `advance`, paced at `speedup` times real time, so an outage of the link costs it
//! nothing. Answers are remembered per client session, so a request the client repeats after
//! a link failure is answered again, not done twice.

use super::protocol::{
    Capabilities, ClientMsg, MAX_LINE_BYTES, PROTOCOL_VERSION, ServerMsg, guess_id, parse_client,
    to_line,
};
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use walkcal_core::gait::WalkMode;
use walkcal_core::robot::{Robot, RobotError, RobotOpener, Setup};

/// How the server runs.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    /// Seed of a run whose `setup` names none (as `--seed` of `--robot sim`).
    pub seed: u64,
    /// The shared token clients must present.
    pub token: String,
    /// Robot time per wall time (1 = real time).
    pub speedup: f64,
    /// Heartbeat period, s.
    pub heartbeat_s: f64,
    /// A client silent this long is disconnected, s.
    pub client_timeout_s: f64,
    /// Malformed lines a connection may send before it is closed.
    pub max_bad_lines: usize,
}

impl ServeConfig {
    /// Defaults for a seed and token: real time, heartbeats every 0.5 s, clients dropped
    /// after 10 s of silence or 20 malformed lines.
    pub fn new(seed: u64, token: &str) -> Self {
        Self {
            seed,
            token: token.into(),
            speedup: 1.0,
            heartbeat_s: 0.5,
            client_timeout_s: 10.0,
            max_bad_lines: 20,
        }
    }
}

/// What the connections share.
struct Shared {
    robot: Box<dyn Robot + Send>,
    /// Builds the robot afresh on each `setup`.
    opener: Arc<dyn RobotOpener>,
    /// Per client session: the last answered request id and its answer.
    answered: HashMap<String, (u64, String)>,
    /// The client that controls the robot: its session, its connection's number and the
    /// connection itself (closed when the same session connects again).
    controller: Option<Controller>,
    /// Connections opened so far (numbers them).
    connections: u64,
    /// What the robot declares in every welcome, and the limits it holds requests to.
    caps: Capabilities,
}

/// The connection that controls the robot.
struct Controller {
    session: String,
    connection: u64,
    stream: Arc<Mutex<TcpStream>>,
}

impl Shared {
    /// Takes control for `session` on connection `connection`: free, or held by the same
    /// session (a reconnect: its old connection is closed, and the new one replaces it).
    /// Held by another session: that session's name.
    fn take_control(
        &mut self,
        session: &str,
        connection: u64,
        stream: &Arc<Mutex<TcpStream>>,
    ) -> Result<Option<u64>, String> {
        let replaced = match &self.controller {
            Some(c) if c.session != session => return Err(c.session.clone()),
            Some(c) => {
                if let Ok(s) = c.stream.lock() {
                    let _ = s.shutdown(std::net::Shutdown::Both);
                }
                Some(c.connection)
            }
            None => None,
        };
        self.controller = Some(Controller {
            session: session.to_string(),
            connection,
            stream: stream.clone(),
        });
        Ok(replaced)
    }

    /// Gives control up when `connection` still holds it.
    fn release(&mut self, connection: u64) -> bool {
        if self
            .controller
            .as_ref()
            .is_some_and(|c| c.connection == connection)
        {
            self.controller = None;
            return true;
        }
        false
    }
}

/// The server's log: one line per thing worth knowing, UTC-stamped. Lines go through a
/// bounded queue to a thread of their own that writes them, so a writer that blocks (an
/// unread pipe, a paused terminal) never holds up a client: when the queue is full a line is
/// dropped and counted, and the count is written once the writer takes lines again.
#[derive(Clone)]
pub struct ServerLog {
    queue: std::sync::mpsc::SyncSender<String>,
    dropped: Arc<AtomicU64>,
}

/// Lines the log holds for its writer before it drops new ones.
const LOG_QUEUE_LINES: usize = 1024;

impl ServerLog {
    /// A log writing to `w` from a thread of its own.
    pub fn new(mut w: impl Write + Send + 'static) -> Self {
        let (queue, lines) = std::sync::mpsc::sync_channel::<String>(LOG_QUEUE_LINES);
        let dropped = Arc::new(AtomicU64::new(0));
        let counted = dropped.clone();
        std::thread::spawn(move || {
            for line in lines {
                let lost = counted.swap(0, Ordering::SeqCst);
                if lost > 0 {
                    let _ = writeln!(
                        w,
                        "{} {lost} log lines dropped (the log was not read)",
                        stamp()
                    );
                }
                let _ = writeln!(w, "{line}");
                let _ = w.flush();
            }
        });
        Self { queue, dropped }
    }

    /// Lines dropped since the writer last took one.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::SeqCst)
    }
}

fn stamp() -> String {
    chrono::Utc::now().to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

fn log_line(log: &ServerLog, msg: &str) {
    if log.queue.try_send(format!("{} {msg}", stamp())).is_err() {
        log.dropped.fetch_add(1, Ordering::SeqCst);
    }
}

/// Serves the robots `opener` builds (one at a time, rebuilt on each `setup`) on `listener`
/// until the process ends.
pub fn serve(
    listener: TcpListener,
    cfg: ServeConfig,
    opener: Arc<dyn RobotOpener>,
    log: ServerLog,
) -> std::io::Result<()> {
    let (robot, _) = opener
        .open(&Setup::new(WalkMode::Forward, cfg.seed))
        .map_err(std::io::Error::other)?;
    let info = robot.info();
    let caps = Capabilities {
        modes: info.modes,
        param_ranges: Capabilities::param_ranges_of_engine(),
        stepped: true,
        ground_truth: info.has_ground_truth,
        speed_limits: Capabilities::speed_limits_of_engine(),
        max_dt_s: super::protocol::DEFAULT_MAX_DT_S,
        battery_swap: info.can_swap_battery,
    };
    let shared = Arc::new(Mutex::new(Shared {
        robot,
        opener,
        answered: HashMap::new(),
        controller: None,
        connections: 0,
        caps,
    }));
    // Robot time (f64 bits) for the heartbeats, which must not wait for a request.
    let clock = Arc::new(AtomicU64::new(0f64.to_bits()));
    let cfg = Arc::new(cfg);
    for stream in listener.incoming() {
        let stream = match stream {
            Ok(s) => s,
            Err(e) => {
                log_line(&log, &format!("accept failed: {e}"));
                continue;
            }
        };
        let (shared, cfg, log, clock) = (shared.clone(), cfg.clone(), log.clone(), clock.clone());
        std::thread::spawn(move || {
            let peer = stream
                .peer_addr()
                .map_or_else(|_| "?".to_string(), |a: SocketAddr| a.to_string());
            if let Err(e) = connection(stream, &peer, &shared, &clock, &cfg, &log) {
                log_line(&log, &format!("client {peer}: connection ended: {e}"));
            }
        });
    }
    Ok(())
}

/// Reads one line of at most [`MAX_LINE_BYTES`]; Ok(None) at the end of the stream.
pub(crate) fn read_line_limited(
    r: &mut impl BufRead,
    buf: &mut Vec<u8>,
) -> std::io::Result<Option<()>> {
    buf.clear();
    let n = std::io::Read::take(&mut *r, MAX_LINE_BYTES as u64 + 1).read_until(b'\n', buf)?;
    if n == 0 {
        return Ok(None);
    }
    Ok(Some(()))
}

/// Writes one line to a shared stream.
pub(crate) fn send(w: &Mutex<TcpStream>, line: &str) -> std::io::Result<()> {
    let mut s = w
        .lock()
        .map_err(|_| std::io::Error::other("writer poisoned"))?;
    s.write_all(line.as_bytes())?;
    s.flush()
}

fn error_line(id: Option<u64>, code: &str, message: String) -> String {
    to_line(&ServerMsg::Error {
        id,
        code: code.into(),
        message,
        robot_error: None,
    })
}

fn connection(
    stream: TcpStream,
    peer: &str,
    shared: &Mutex<Shared>,
    clock: &Arc<AtomicU64>,
    cfg: &ServeConfig,
    log: &ServerLog,
) -> std::io::Result<()> {
    stream.set_nodelay(true)?;
    stream.set_read_timeout(Some(Duration::from_secs_f64(cfg.client_timeout_s)))?;
    let writer = Arc::new(Mutex::new(stream.try_clone()?));
    let mut reader = BufReader::new(stream);
    let mut buf = Vec::new();
    let mut bad = 0usize;
    // The handshake.
    let (session, number) = loop {
        if read_line_limited(&mut reader, &mut buf)?.is_none() {
            return Ok(());
        }
        match parse_client(&buf) {
            Ok(ClientMsg::Hello {
                protocol,
                token,
                session,
                client,
            }) => {
                if token != cfg.token {
                    log_line(log, &format!("refused client {peer}: wrong token"));
                    send(
                        &writer,
                        &error_line(None, "bad_token", "wrong token: connection refused".into()),
                    )?;
                    return Ok(());
                }
                if protocol != PROTOCOL_VERSION {
                    log_line(
                        log,
                        &format!(
                            "refused client {peer}: protocol {protocol}, not {PROTOCOL_VERSION}"
                        ),
                    );
                    send(
                        &writer,
                        &error_line(
                            None,
                            "bad_version",
                            format!(
                                "this robot speaks protocol {PROTOCOL_VERSION}, not {protocol}"
                            ),
                        ),
                    )?;
                    return Ok(());
                }
                // One controller at a time: a second session is refused while one holds
                // the robot; the same session again replaces its old connection.
                let taken = {
                    let mut sh = shared
                        .lock()
                        .map_err(|_| std::io::Error::other("poisoned"))?;
                    sh.connections += 1;
                    let number = sh.connections;
                    sh.take_control(&session, number, &writer)
                        .map(|r| (number, r))
                };
                match taken {
                    Err(holder) => {
                        log_line(
                            log,
                            &format!(
                                "refused client {peer} ({client}, session {session}): session {holder} controls the robot"
                            ),
                        );
                        send(
                            &writer,
                            &error_line(
                                None,
                                "busy",
                                format!(
                                    "another client controls this robot (session {holder}): connection refused"
                                ),
                            ),
                        )?;
                        return Ok(());
                    }
                    Ok((number, replaced)) => {
                        log_line(
                            log,
                            &match replaced {
                                Some(old) => format!(
                                    "client {peer} ({client}) reopened session {session}: connection {old} closed, {number} controls the robot"
                                ),
                                None => format!(
                                    "client {peer} ({client}) opened session {session}: connection {number} controls the robot"
                                ),
                            },
                        );
                        break (session, number);
                    }
                }
            }
            Ok(other) => {
                bad += 1;
                send(
                    &writer,
                    &error_line(other.id(), "unexpected", "say hello first".into()),
                )?;
            }
            Err(e) => {
                bad += 1;
                log_line(log, &format!("client {peer}: {e}"));
                send(
                    &writer,
                    &error_line(guess_id(&buf), "malformed", e.to_string()),
                )?;
            }
        }
        if bad >= cfg.max_bad_lines {
            log_line(log, &format!("client {peer}: {bad} bad lines, closing"));
            return Ok(());
        }
    };
    let (robot_id, capabilities) = {
        let sh = shared
            .lock()
            .map_err(|_| std::io::Error::other("poisoned"))?;
        (sh.robot.info().id, sh.caps.clone())
    };
    send(
        &writer,
        &to_line(&ServerMsg::Welcome {
            protocol: PROTOCOL_VERSION,
            robot_id,
            capabilities,
        }),
    )?;
    // Heartbeats, from their own thread, until this connection ends.
    let done = Arc::new(AtomicBool::new(false));
    let hb = {
        let (done, writer, clock) = (done.clone(), writer.clone(), clock.clone());
        let period = Duration::from_secs_f64(cfg.heartbeat_s);
        std::thread::spawn(move || {
            while !done.load(Ordering::SeqCst) {
                std::thread::sleep(period);
                let t_s = f64::from_bits(clock.load(Ordering::SeqCst));
                let line = to_line(&ServerMsg::Heartbeat { t_s });
                if send(&writer, &line).is_err() {
                    break;
                }
            }
        })
    };
    let ctx = Ctx {
        shared,
        clock,
        cfg,
        log,
    };
    let result = requests(&mut reader, &writer, &session, peer, &ctx);
    if shared.lock().is_ok_and(|mut sh| sh.release(number)) {
        log_line(
            log,
            &format!("client {peer}: session {session} gave up control"),
        );
    }
    done.store(true, Ordering::SeqCst);
    if let Ok(s) = writer.lock() {
        let _ = s.shutdown(std::net::Shutdown::Both);
    }
    let _ = hb.join();
    result
}

/// What a connection's request loop works with.
struct Ctx<'a> {
    shared: &'a Mutex<Shared>,
    clock: &'a AtomicU64,
    cfg: &'a ServeConfig,
    log: &'a ServerLog,
}

fn requests(
    reader: &mut BufReader<TcpStream>,
    writer: &Mutex<TcpStream>,
    session: &str,
    peer: &str,
    ctx: &Ctx,
) -> std::io::Result<()> {
    let Ctx {
        shared,
        clock,
        cfg,
        log,
    } = *ctx;
    let mut buf = Vec::new();
    let mut bad = 0usize;
    loop {
        match read_line_limited(reader, &mut buf) {
            Ok(Some(())) => {}
            Ok(None) => {
                log_line(log, &format!("client {peer}: disconnected"));
                return Ok(());
            }
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                // A stepped robot does not move between requests: nothing to stop.
                log_line(
                    log,
                    &format!(
                        "client {peer}: silent for {:.0} s, closing",
                        cfg.client_timeout_s
                    ),
                );
                return Ok(());
            }
            Err(e) => return Err(e),
        }
        let msg = match parse_client(&buf) {
            Ok(m) => m,
            Err(e) => {
                bad += 1;
                log_line(log, &format!("client {peer}: {e}"));
                send(
                    writer,
                    &error_line(guess_id(&buf), "malformed", e.to_string()),
                )?;
                if bad >= cfg.max_bad_lines {
                    log_line(log, &format!("client {peer}: {bad} bad lines, closing"));
                    return Ok(());
                }
                continue;
            }
        };
        let line = {
            let mut sh = shared
                .lock()
                .map_err(|_| std::io::Error::other("poisoned"))?;
            let line = answer(&mut sh, session, msg, cfg);
            clock.store(sh.robot.time_s().to_bits(), Ordering::SeqCst);
            line
        };
        send(writer, &line)?;
    }
}

/// Does a request (or finds its answer) and returns the answer line.
fn answer(sh: &mut Shared, session: &str, msg: ClientMsg, cfg: &ServeConfig) -> String {
    let Some(id) = msg.id() else {
        return error_line(None, "unexpected", "already said hello".into());
    };
    if let ClientMsg::Ping { id } = msg {
        return to_line(&ServerMsg::Pong {
            id,
            t_s: sh.robot.time_s(),
        });
    }
    if id == 0 {
        return error_line(
            Some(0),
            "unexpected",
            "id 0 is for pings only: not done".into(),
        );
    }
    if let Some((last, line)) = sh.answered.get(session) {
        if *last == id {
            return line.clone();
        }
        // Ids of a session only grow: an older one is a stale repeat, not a new request.
        if id < *last {
            return error_line(
                Some(id),
                "unexpected",
                format!("id {id} is older than the last answered ({last}): not done"),
            );
        }
    }
    // The declared limits, before anything is done.
    let limits = &sh.caps;
    let out_of_range = match &msg {
        ClientMsg::Walk { command, .. } => limits.check_walk(command),
        ClientMsg::Advance { dt_s, .. } if !(0.0..=limits.max_dt_s).contains(dt_s) => Some(
            format!("advance dt_s {dt_s} is outside 0..={}", limits.max_dt_s),
        ),
        ClientMsg::SwapBattery { .. } if !limits.battery_swap => {
            Some("this robot does not swap its battery: it did not declare battery_swap".into())
        }
        _ => None,
    };
    if let Some(why) = out_of_range {
        let line = error_line(Some(id), "out_of_range", why);
        sh.answered.insert(session.to_string(), (id, line.clone()));
        return line;
    }
    let started = Instant::now();
    let mut mark_spacing = None;
    let mut events = Vec::new();
    let r: Result<(), RobotError> = match msg {
        ClientMsg::Setup {
            mode, start, seed, ..
        } => {
            let mut setup = Setup::new(mode, seed.unwrap_or(cfg.seed));
            if let Some([x, y, h]) = start
                && [x, y, h].iter().all(|v| v.is_finite())
            {
                setup.start = Some((x, y, h));
            }
            sh.opener.open(&setup).map(|(robot, spacing)| {
                mark_spacing = Some(spacing);
                sh.robot = robot;
            })
        }
        ClientMsg::SetParams { params, .. } => sh.robot.set_params(&params),
        ClientMsg::Walk { command, .. } => sh.robot.walk(command),
        ClientMsg::Stop { .. } => sh.robot.stop(),
        ClientMsg::Estop { .. } => sh.robot.estop(),
        ClientMsg::GetUp { .. } => sh.robot.get_up(),
        ClientMsg::SwapBattery { .. } => sh.robot.swap_battery().map(|_| ()),
        ClientMsg::Advance { dt_s, .. } => {
            let r = sh.robot.advance(dt_s).map(|e| events = e);
            // Pace: this much robot time takes dt / speedup of wall time.
            let wall = Duration::from_secs_f64(dt_s / cfg.speedup.max(1e-6));
            if let Some(rest) = wall.checked_sub(started.elapsed()) {
                std::thread::sleep(rest);
            }
            r
        }
        ClientMsg::Hello { .. } | ClientMsg::Ping { .. } => Ok(()),
    };
    let line = match r {
        Ok(()) => to_line(&ServerMsg::Ok {
            id,
            t_s: sh.robot.time_s(),
            events,
            truth: sh.robot.ground_truth(),
            mark_spacing,
        }),
        Err(e) => to_line(&ServerMsg::Error {
            id: Some(id),
            code: "robot".into(),
            message: e.to_string(),
            robot_error: Some(e),
        }),
    };
    sh.answered.insert(session.to_string(), (id, line.clone()));
    line
}
