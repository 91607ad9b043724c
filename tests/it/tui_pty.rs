//! End to end in a real pseudo-terminal (issue 6): `walkcal` with no arguments opens the home
//! screen; Enter starts a quick calibration on the simulated robot; the calibrate screen's
//! speed chart and measurement count update; `e` stops the run and latches (E-STOPPED), `u`,
//! `y` release it and `y` goes on with the stopped run; `q` asks, `y` quits; and the terminal is given
//! back as it was (main screen, cursor shown, the escape that leaves the alternate screen sent).
//! With two robots (`--robot A --robot B`): a robot bar with a line each, Enter starts both, `e`
//! e-stops the robot on screen while the other runs on, `>` puts the other on screen, `E`
//! e-stops every robot, and `q` quits.

use portable_pty::{CommandBuilder, PtySize, native_pty_system};
use std::io::{Read, Write};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn wait_for(
    parser: &Arc<Mutex<vt100::Parser>>,
    what: &str,
    limit: Duration,
    ok: &dyn Fn(&str) -> bool,
) -> String {
    let t0 = Instant::now();
    loop {
        let text = parser.lock().unwrap().screen().contents();
        if ok(&text) {
            return text;
        }
        assert!(
            t0.elapsed() < limit,
            "waited {limit:?} for {what}; screen:\n{text}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The count before " measurements" on the status line.
fn measurements(text: &str) -> Option<u32> {
    // The status line reads "... N measurements".
    let i = text.find(" measurements")?;
    let head = &text[..i];
    let start = head
        .rfind(|c: char| !c.is_ascii_digit())
        .map_or(0, |j| j + 1);
    head[start..].parse().ok()
}

/// `walkcal` with `args` in a 160 x 50 pseudo-terminal in `dir`: the child, the keyboard, the
/// screen as parsed, everything it wrote, the reader thread and the terminal's master side.
type Pty = (
    Box<dyn portable_pty::Child + Send + Sync>,
    Box<dyn Write + Send>,
    Arc<Mutex<vt100::Parser>>,
    Arc<Mutex<Vec<u8>>>,
    std::thread::JoinHandle<()>,
    Box<dyn portable_pty::MasterPty + Send>,
);

fn open_pty(dir: &std::path::Path, args: &[&str]) -> Pty {
    let pty = native_pty_system()
        .openpty(PtySize {
            rows: 50,
            cols: 160,
            pixel_width: 0,
            pixel_height: 0,
        })
        .unwrap();
    let mut cmd = CommandBuilder::new(env!("CARGO_BIN_EXE_walkcal"));
    cmd.args(args);
    cmd.cwd(dir);
    cmd.env("TERM", "xterm-256color");
    let child = pty.slave.spawn_command(cmd).unwrap();
    drop(pty.slave);
    let mut reader = pty.master.try_clone_reader().unwrap();
    let writer = pty.master.take_writer().unwrap();
    let parser = Arc::new(Mutex::new(vt100::Parser::new(50, 160, 0)));
    let raw = Arc::new(Mutex::new(Vec::<u8>::new()));
    let (p, r) = (parser.clone(), raw.clone());
    let pump = std::thread::spawn(move || {
        let mut buf = [0u8; 8192];
        while let Ok(n) = reader.read(&mut buf) {
            if n == 0 {
                break;
            }
            p.lock().unwrap().process(&buf[..n]);
            r.lock().unwrap().extend_from_slice(&buf[..n]);
        }
    });
    (child, writer, parser, raw, pump, pty.master)
}

/// Waits for the child to end; its status.
fn ended(child: &mut Box<dyn portable_pty::Child + Send + Sync>) -> portable_pty::ExitStatus {
    let t0 = Instant::now();
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "walkcal did not quit"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn scratch_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("walkcal-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The robot bar's line of robot `k` (1-based).
fn bar_line(text: &str, k: usize) -> String {
    text.lines()
        .find(|l| l.len() > 2 && l[1..].starts_with(&format!("{k} sim-")))
        .unwrap_or_default()
        .to_string()
}

#[test]
fn a_team_has_a_robot_bar_and_one_robots_estop_leaves_the_other_running() {
    let dir = scratch_dir("pty-team");
    let (mut child, mut writer, parser, _raw, pump, master) = open_pty(
        &dir,
        &["--robot", "sim:weak-left-hind", "--robot", "sim:worn-knees"],
    );
    let mut key = |k: &[u8]| {
        writer.write_all(k).unwrap();
        writer.flush().unwrap();
    };
    let home = wait_for(&parser, "the robot bar", Duration::from_secs(60), &|t| {
        t.contains("press Enter to") && !bar_line(t, 2).is_empty()
    });
    assert!(
        bar_line(&home, 1).starts_with(">1 sim-weak-left-hind"),
        "{home}"
    );
    assert!(
        bar_line(&home, 2).starts_with(" 2 sim-worn-knees"),
        "{home}"
    );
    key(b"\r");
    wait_for(
        &parser,
        "both robots running",
        Duration::from_secs(120),
        &|t| bar_line(t, 1).contains("running") && bar_line(t, 2).contains("running"),
    );
    // The robot on screen e-stopped: the other one walks on.
    key(b"e");
    let stopped = wait_for(&parser, "robot 1 stopped", Duration::from_secs(30), &|t| {
        bar_line(t, 1).contains("E-STOPPED")
    });
    assert!(bar_line(&stopped, 2).contains("running"), "{stopped}");
    // The other robot on screen.
    key(b">");
    wait_for(
        &parser,
        "robot 2 on screen",
        Duration::from_secs(10),
        &|t| bar_line(t, 2).starts_with(">2") && bar_line(t, 1).starts_with(" 1"),
    );
    key(b"E");
    // Stopped, and their runs over (the e-stop key is no longer offered).
    wait_for(
        &parser,
        "every robot stopped",
        Duration::from_secs(30),
        &|t| {
            bar_line(t, 1).contains("E-STOPPED")
                && bar_line(t, 2).contains("E-STOPPED")
                && !t.contains("E-STOP ALL")
        },
    );
    // A run still winding down after its e-stop makes q ask first: then y.
    key(b"q");
    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if parser
            .lock()
            .unwrap()
            .screen()
            .contents()
            .contains("Quit and stop it?")
        {
            key(b"y");
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "walkcal did not quit"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    drop(writer);
    drop(master);
    let _ = pump.join();
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn home_start_chart_updates_quit_and_terminal_restored() {
    let dir = scratch_dir("pty");
    let (mut child, mut writer, parser, raw, pump, master) = open_pty(&dir, &[]);
    let home = wait_for(&parser, "the home screen", Duration::from_secs(60), &|t| {
        t.contains("Set up") && t.contains("press Enter to")
    });
    assert!(home.contains("Surface"), "{home}");
    assert!(parser.lock().unwrap().screen().alternate_screen());

    writer.write_all(b"\r").unwrap();
    writer.flush().unwrap();
    let first = wait_for(
        &parser,
        "a first measurement",
        Duration::from_secs(120),
        &|t| t.contains("Speed per mark interval") && measurements(t).is_some_and(|n| n >= 1),
    );
    let n1 = measurements(&first).unwrap();
    let later = wait_for(
        &parser,
        "the chart to update",
        Duration::from_secs(120),
        &|t| measurements(t).is_some_and(|n| n >= n1 + 2),
    );
    assert!(
        later.contains("Stage 0 sweep") || later.contains("Stage 1 top speed"),
        "{later}"
    );

    // E-stop latches; u, y release it; y goes on with the stopped run where it stopped.
    let mut key = |k: &[u8]| {
        writer.write_all(k).unwrap();
        writer.flush().unwrap();
    };
    key(b"e");
    wait_for(&parser, "the e-stop", Duration::from_secs(30), &|t| {
        t.contains("E-STOPPED") && t.contains("Stage stopped")
    });
    key(b"2");
    wait_for(&parser, "the release key", Duration::from_secs(10), &|t| {
        t.contains("u release the e-stop")
    });
    key(b"u");
    wait_for(
        &parser,
        "the release question",
        Duration::from_secs(10),
        &|t| t.contains("Release the e-stop?"),
    );
    key(b"y");
    wait_for(
        &parser,
        "the go-on question",
        Duration::from_secs(10),
        &|t| t.contains("Go on with the stopped calibration"),
    );
    key(b"y");
    let resumed = wait_for(&parser, "the run going on", Duration::from_secs(30), &|t| {
        t.contains("going on with") && t.contains(" running ")
    });
    assert!(!resumed.contains("E-STOPPED"), "{resumed}");

    writer.write_all(b"q").unwrap();
    writer.flush().unwrap();
    wait_for(
        &parser,
        "the quit question",
        Duration::from_secs(10),
        &|t| t.contains("Quit and stop it?"),
    );
    writer.write_all(b"y").unwrap();
    writer.flush().unwrap();

    let status = ended(&mut child);
    assert!(status.success(), "{status:?}");
    drop(writer);
    drop(master);
    let _ = pump.join();
    let screen = parser.lock().unwrap().screen().clone();
    assert!(!screen.alternate_screen(), "left in the alternate screen");
    assert!(!screen.hide_cursor(), "cursor left hidden");
    let raw = raw.lock().unwrap();
    let leave = b"\x1b[?1049l";
    assert!(
        raw.windows(leave.len()).any(|w| w == leave),
        "never left the alternate screen"
    );
    std::fs::remove_dir_all(&dir).ok();
}
