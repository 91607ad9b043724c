//! The terminal UI: `walkcal` with no arguments. [`app`] holds the state and its update,
//! [`ui`] draws it, [`worker`] runs the calibration on its own thread. The loop here only
//! moves keys and worker messages into the app and draws at a steady rate.

pub mod app;
pub mod ui;
pub mod worker;

use ratatui::crossterm::event::{self, Event as TermEvent, KeyEventKind};
use std::time::Duration;

/// Frame period of the UI.
const TICK: Duration = Duration::from_millis(50);

/// Runs the TUI until the operator quits, driving the robot `robot` names (`sim`,
/// `sim:VARIANT` or `tcp://HOST:PORT`), opened by `opening`; logs and profiles go under
/// `root`. The terminal is restored on the way out, on a panic too.
pub fn run(
    root: std::path::PathBuf,
    robot: &str,
    opening: crate::robot::Opening,
) -> std::io::Result<()> {
    let mut app = app::App::new(root);
    app.robot = robot.to_string();
    app.opening = opening;
    run_app(app)
}

/// Replays a session log in the TUI: the logged events go through the same state and screens
/// as a live run (space play / pause, arrows step by measurement, [ ] seek, + - speed).
pub fn replay(log: crate::session::log::Log, path: &str) -> std::io::Result<()> {
    let mut app = app::App::new(std::path::PathBuf::from("."));
    app.open_replay(log, path);
    run_app(app)
}

fn run_app(mut app: app::App) -> std::io::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let mut last = std::time::Instant::now();
    let result = (|| -> std::io::Result<()> {
        loop {
            app.drain_worker();
            let now = std::time::Instant::now();
            app.tick((now - last).as_secs_f64());
            last = now;
            terminal.draw(|f| ui::render(f, &app))?;
            if event::poll(TICK)? {
                match event::read()? {
                    TermEvent::Key(k) if k.kind == KeyEventKind::Press => app.on_key(k),
                    _ => {}
                }
            }
            if app.quit {
                return Ok(());
            }
        }
    })();
    // Stop a run still going, then give the terminal back.
    if let Some(r) = app.run.take() {
        r.control.abort();
        let _ = r.thread.join();
    }
    ratatui::restore();
    result
}
