//! End to end in a real pseudo-terminal (issue 6): `walkcal` with no arguments opens the home
//! screen; Enter starts a quick calibration on the simulated robot; the calibrate screen's
//! speed chart and measurement count update; `e` stops the run and latches (E-STOPPED), `u`,
//! `y` release it and `y` goes on with the stopped run; `q` asks, `y` quits; and the terminal is given
//! back as it was (main screen, cursor shown, the escape that leaves the alternate screen sent).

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

#[test]
fn home_start_chart_updates_quit_and_terminal_restored() {
    let dir = std::env::temp_dir().join(format!("walkcal-pty-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let pty = native_pty_system()
        .openpty(PtySize {
            rows: 50,
            cols: 160,
            pixel_width: 0,
            pixel_height: 0,
        })
        .unwrap();
    let mut cmd = CommandBuilder::new(env!("CARGO_BIN_EXE_walkcal"));
    cmd.cwd(&dir);
    cmd.env("TERM", "xterm-256color");
    let mut child = pty.slave.spawn_command(cmd).unwrap();
    drop(pty.slave);
    let mut reader = pty.master.try_clone_reader().unwrap();
    let mut writer = pty.master.take_writer().unwrap();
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

    let t0 = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "walkcal did not quit"
        );
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "{status:?}");
    drop(writer);
    drop(pty.master);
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
