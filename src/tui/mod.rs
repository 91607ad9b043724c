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

/// Runs the TUI until the operator quits; logs and profiles go under `root`. The terminal is
/// restored on the way out, on a panic too.
pub fn run(root: std::path::PathBuf) -> std::io::Result<()> {
    let mut terminal = ratatui::try_init()?;
    let mut app = app::App::new(root);
    let result = (|| -> std::io::Result<()> {
        loop {
            app.drain_worker();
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
