//! walkcal-tui, the terminal UI: `walkcal` with no arguments. [`app`] is the shell (global keys,
//! the run, what screens share; it does what screens ask), [`ui`] has one module per screen
//! (its state, keys and drawing), [`replay`] plays a log back, [`worker`] runs each job on its
//! own thread. The loop here only moves keys and worker messages into the app and draws at a
//! steady rate.

pub mod app;
pub mod replay;
pub mod ui;
pub mod worker;

use ratatui::crossterm::event::{self, Event as TermEvent, KeyEventKind};
use std::time::Duration;

/// Frame period of the UI.
const TICK: Duration = Duration::from_millis(50);

/// Runs the TUI until the operator quits, driving the robots `robots` name (`sim`,
/// `sim:VARIANT` or `tcp://HOST:PORT`, each with its id where known before it is opened: it
/// names the default profile; two or more: a team, with a robot bar), opened by `opening`;
/// logs and profiles go under `root`. The terminal is restored on the way out, on a panic
/// too.
pub fn run(
    root: std::path::PathBuf,
    robots: Vec<(String, Option<String>)>,
    opening: walkcal_core::robot::Opening,
) -> std::io::Result<()> {
    let mut app = app::App::new(root);
    if let Some((robot, robot_id)) = robots.first() {
        app.robot = robot.clone();
        app.robot_id = robot_id.clone();
    }
    let mut app = app.with_team(robots);
    app.opening = opening;
    run_app(app)
}

/// Replays a session log in the TUI: the logged events go through the same state and screens
/// as a live run (space play / pause, arrows step by measurement, [ ] seek, + - speed).
pub fn replay(log: walkcal_core::session::log::Log, path: &str) -> std::io::Result<()> {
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

/// The drawing time of one screen (`walkcal bench tui`), ms.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameTimes {
    /// The screen's title.
    pub screen: &'static str,
    /// Mean time of a frame, ms.
    pub mean_ms: f64,
    /// 99th percentile, ms.
    pub p99_ms: f64,
    /// Slowest frame, ms.
    pub max_ms: f64,
}

/// Draws every screen of `app` `frames` times (after 5 frames of warm-up, not timed) on a
/// 160 x 50 test terminal and says how long a frame took.
pub fn frame_times(app: &mut app::App, frames: u32) -> Vec<FrameTimes> {
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    // A test terminal cannot fail (its error type is `Infallible`).
    let mut term = match Terminal::new(TestBackend::new(160, 50)) {
        Ok(t) => t,
        Err(e) => match e {},
    };
    let mut rows = Vec::new();
    for screen in app::Screen::ALL {
        app.screen = screen;
        // Warm-up: the first frames after a screen change redraw every cell.
        for _ in 0..5 {
            let _ = term.draw(|f| ui::render(f, app));
        }
        let mut times = Vec::with_capacity(frames as usize);
        for _ in 0..frames.max(1) {
            let t0 = std::time::Instant::now();
            let _ = term.draw(|f| ui::render(f, app));
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        times.sort_by(f64::total_cmp);
        rows.push(FrameTimes {
            screen: screen.title(),
            mean_ms: times.iter().sum::<f64>() / times.len() as f64,
            p99_ms: times[((times.len() - 1) as f64 * 0.99) as usize],
            max_ms: times[times.len() - 1],
        });
    }
    rows
}
