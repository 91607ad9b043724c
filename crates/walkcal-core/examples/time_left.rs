//! How good the time-left estimate was along a calibration's session log: after every twentieth
//! of its measurements, the robot time used, the total the estimate then predicted and how far
//! that is from the run's real total.
//!
//! `cargo run -p walkcal-core --example time_left -- logs/SESSION.jsonl`

fn main() -> std::process::ExitCode {
    let Some(path) = std::env::args().nth(1).map(std::path::PathBuf::from) else {
        eprintln!("time_left: give a calibration's session log");
        return std::process::ExitCode::from(2);
    };
    let log = match walkcal_core::session::log::read_log(&path, true) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("time_left: {e}");
            return std::process::ExitCode::from(2);
        }
    };
    let Some(opts) = log.header.options.clone() else {
        eprintln!("time_left: {} is not a calibration's log", path.display());
        return std::process::ExitCode::from(2);
    };
    let events: Vec<_> = log
        .records
        .iter()
        .map(|r| (r.robot_s, r.event.clone()))
        .collect();
    let (totals, end) = walkcal_core::session::state::predicted_totals(&opts, &events);
    for (used, total) in totals.iter().step_by(totals.len() / 20 + 1) {
        println!(
            "{:5.1} min: predicts {:5.1} min ({:+.0} %)",
            used / 60.0,
            total / 60.0,
            100.0 * (total / end - 1.0)
        );
    }
    println!("end {:.1} min", end / 60.0);
    std::process::ExitCode::SUCCESS
}
