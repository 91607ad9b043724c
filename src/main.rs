//! The walkcal command line: parse, build, dispatch.

use clap::{Parser, Subcommand};
use std::process::ExitCode;
use walkcal_core::gait::WalkMode;

mod commands;

#[derive(Parser)]
#[command(
    name = "walkcal",
    version,
    about = "Field-calibration assistant for quadruped walks"
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    /// The terminal UI's robot: `sim`, `sim:VARIANT` or `tcp://HOST:PORT` (a robot link).
    /// Give it again for each robot of a team: a robot bar, each robot's own screens, its own
    /// log and profile.
    #[arg(long, default_value = "sim")]
    robot: Vec<String>,
    /// The robot link's token (or WALKCAL_TOKEN).
    #[arg(long)]
    token: Option<String>,
}

#[derive(Subcommand)]
enum Command {
    /// The simulated robot.
    Sim {
        #[command(subcommand)]
        command: commands::sim::SimCommand,
    },
    /// Calibrate one walk mode: sweep, maximize speed, optimize the response with several sets,
    /// measure the response, save the surface profile.
    Calibrate(commands::calibrate::CalibrateArgs),
    /// Sample the odometry table of one mode (speeds x repetitions) into a profile.
    Odometry {
        /// The robot: `sim` (the simulated robot), `sim:VARIANT` (healthy, ideal, weak-left-hind,
        /// worn-knees, long-left-fore, or a variant TOML file) or `tcp://HOST:PORT` (a robot link).
        /// Give it again for each robot of a team: they are sampled at once, each with its own
        /// log and profile.
        #[arg(long, default_value = "sim")]
        robot: Vec<String>,
        /// The robot link's token (or WALKCAL_TOKEN).
        #[arg(long)]
        token: Option<String>,
        /// The profile whose sets are used; the table is written into it (old one kept .bak).
        /// Default: profiles/<robot id>-<surface>.toml (the surface: --surface, or hard).
        #[arg(long)]
        profile: Option<String>,
        /// Walk mode: forward, lateral or rotational.
        #[arg(long, default_value = "forward")]
        mode: String,
        /// Requested speeds in the table.
        #[arg(long, default_value_t = 20)]
        speeds: usize,
        /// Measurements per speed.
        #[arg(long, default_value_t = 10)]
        repeats: usize,
        /// Fewer repetitions where the spread is small, more where it is large.
        #[arg(long)]
        adaptive: bool,
        /// Own-turn probes per speed of a sideways walk: after a measurement the robot walks
        /// open loop while its camera watches the line (0: take the heading loop's figure); a
        /// forward walk is probed once per speed unless this is 0.
        #[arg(long, default_value_t = walkcal_core::odometry::own_turn::PROBES_PER_ROW)]
        turn_probes: usize,
        /// Seed of the simulated robot.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Sample with the profile's calibrated sets or with the default set.
        #[arg(long, value_enum, default_value = "calibrated")]
        walk: commands::odometry::Walk,
        /// Surface preset or file (default: the profile's surface).
        #[arg(long)]
        surface: Option<String>,
        /// Session log path.
        #[arg(long)]
        log: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Localize with an EKF on the test trajectories: original walk and odometry, calibrated
    /// odometry, calibrated walk and odometry.
    Localize {
        /// The robot: `sim`, or `tcp://HOST:PORT` (a simulated robot behind a robot link:
        /// the runs are scored against its ground truth).
        #[arg(long, default_value = "sim")]
        robot: String,
        /// The robot link's token (or WALKCAL_TOKEN).
        #[arg(long)]
        token: Option<String>,
        /// The profile with calibrated sets and odometry tables.
        #[arg(long, required_unless_present = "from_log")]
        profile: Option<String>,
        /// Recompute the runs of a `localize` session log from its logged odometry inputs and
        /// landmark observations, instead of running the robot.
        #[arg(long, conflicts_with_all = ["trajectory", "seeds", "seed", "surface", "field", "log"])]
        from_log: Option<String>,
        /// linear, lateral, circular or all.
        #[arg(long, default_value = "all")]
        trajectory: String,
        /// Seeds per trajectory and condition.
        #[arg(long, default_value_t = 5)]
        seeds: u64,
        /// First seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Surface preset or file (default: the profile's surface).
        #[arg(long)]
        surface: Option<String>,
        /// Field TOML (default: 6 x 4 m, two beacons, two goals).
        #[arg(long)]
        field: Option<String>,
        /// Session log path.
        #[arg(long)]
        log: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Continue an interrupted calibration where its log ends, appending to the same log.
    Resume {
        /// The session log.
        log: String,
        /// Replace an existing profile (the old one is kept as .bak).
        #[arg(long)]
        force: bool,
        /// Print the result as JSON on stdout (the object `calibrate --json` prints).
        #[arg(long)]
        json: bool,
    },
    /// Review a session from its log (with --summary, several logs: a team's, one after the
    /// other).
    Replay {
        /// The session log (with --summary: one or more).
        #[arg(required = true)]
        logs: Vec<String>,
        /// Print what the session did (stages, evaluations, best speed, robot time, profile,
        /// how it ended).
        #[arg(long)]
        summary: bool,
        /// Read past lines that do not parse, and count them.
        #[arg(long)]
        skip_bad: bool,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// A session report to share: one self-contained HTML file (inline SVG, opens offline)
    /// from one or several session logs, and with --csv the same data as CSV files.
    Report {
        /// The session logs (calibrations, odometry sampling, localization).
        #[arg(required = true)]
        logs: Vec<String>,
        /// The HTML file (default: reports/<first log's name>.html).
        #[arg(short = 'o', long)]
        output: Option<String>,
        /// Also write the data as CSV files (units in the column names) into this folder.
        #[arg(long)]
        csv: Option<String>,
        /// Replace files that exist.
        #[arg(long)]
        force: bool,
    },
    /// Surface profiles.
    Profile {
        #[command(subcommand)]
        command: ProfileCommand,
    },
    /// The robot link: serve the simulated robot over TCP.
    Robot {
        #[command(subcommand)]
        command: RobotCommand,
    },
    /// Performance figures (measured, never asserted by tests).
    Bench {
        #[command(subcommand)]
        command: commands::bench::BenchCommand,
    },
}

#[derive(Subcommand)]
enum RobotCommand {
    /// Check a robot side against docs/robot-link.md: a PASS or FAIL line per check and a
    /// summary; exit 0 only if every check passes (1 if one fails, 2 if the robot cannot be
    /// reached).
    Check {
        /// The robot: tcp://HOST:PORT.
        robot: String,
        /// The robot link's token (or WALKCAL_TOKEN).
        #[arg(long)]
        token: Option<String>,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
    /// Serve the simulated robot over the robot-link protocol (docs/robot-link.md).
    Serve {
        /// Surface preset or surface TOML file.
        #[arg(long, default_value = "hard")]
        surface: String,
        /// Address to listen on (loopback unless given; port 0 picks a free one).
        #[arg(long, default_value = "127.0.0.1:7878")]
        listen: String,
        /// The token clients must present (or WALKCAL_TOKEN).
        #[arg(long)]
        token: Option<String>,
        /// Seed of the simulated robot.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Robot time per wall time (1 = real time).
        #[arg(long, default_value_t = 1.0)]
        speedup: f64,
    },
}

#[derive(Subcommand)]
enum ProfileCommand {
    /// Print a profile (after checking it).
    Show {
        /// The profile.
        path: String,
        /// Print JSON instead of TOML.
        #[arg(long)]
        json: bool,
    },
    /// Print the fields that differ between two profiles.
    Diff {
        /// The first profile.
        a: String,
        /// The second profile.
        b: String,
        /// Print JSON.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    // A reader that goes away (`walkcal replay LOG --summary | head`) ends the process quietly,
    // as it ends any Unix tool, instead of a panic in the next print.
    #[cfg(unix)]
    // SAFETY: setting a signal's disposition to the default, before any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                e.exit();
            }
            // One sentence: clap's first line, without its usage block.
            let text = e.to_string();
            let first = text.lines().next().unwrap_or("bad arguments");
            eprintln!(
                "walkcal: {} (see walkcal --help)",
                first.trim_start_matches("error: ")
            );
            return ExitCode::from(2);
        }
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("walkcal: {msg}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<(), String> {
    match cli.command {
        None => {
            use std::io::IsTerminal;
            if !std::io::stdout().is_terminal() {
                return Err(
                    "the terminal UI needs a terminal: run walkcal in one, or see walkcal --help"
                        .into(),
                );
            }
            let mut robots = Vec::new();
            for spec in &cli.robot {
                if !spec.starts_with("tcp://") {
                    match walkcal_sim::variant::Variant::from_robot_spec(spec) {
                        None => {
                            return Err(format!(
                                "--robot {spec} is neither sim, sim:VARIANT nor tcp://HOST:PORT"
                            ));
                        }
                        Some(Err(e)) => return Err(format!("--robot {spec}: {e}")),
                        Some(Ok(_)) => {}
                    }
                }
                // A simulated robot's id is known before it is opened (it names the profile
                // the Home screen announces); a robot behind a link says its own when it
                // answers.
                let robot_id = walkcal_sim::variant::Variant::from_robot_spec(spec)
                    .and_then(Result::ok)
                    .map(|v| {
                        walkcal_sim::SimConfig::for_mode(
                            walkcal_core::venue::surface::Surface::hard(),
                            walkcal_core::gait::WalkMode::Forward,
                            0,
                        )
                        .with_variant(&v)
                        .robot_id
                    });
                if let Some(id) = &robot_id
                    && let Some((other, _)) = robots
                        .iter()
                        .find(|(_, i): &&(String, Option<String>)| i.as_ref() == Some(id))
                {
                    return Err(commands::same_id(other, spec, id));
                }
                robots.push((spec.clone(), robot_id));
            }
            walkcal_tui::run(
                std::path::PathBuf::from("."),
                robots,
                walkcal::open::opening(cli.token),
            )
            .map_err(|e| format!("terminal UI: {e}"))
        }
        Some(Command::Calibrate(args)) => commands::calibrate::calibrate(args),
        Some(Command::Odometry {
            robot,
            token,
            profile,
            mode,
            speeds,
            repeats,
            adaptive,
            turn_probes,
            seed,
            walk,
            surface,
            log,
            json,
        }) => {
            let mode: WalkMode = mode
                .parse()
                .map_err(|e: walkcal_core::gait::GaitError| e.to_string())?;
            commands::odometry::odometry(commands::odometry::OdometryArgs {
                robots: &robot,
                token: token.as_deref(),
                profile: profile.as_deref().map(std::path::Path::new),
                mode,
                plan: walkcal_core::odometry::OdometryPlan {
                    speeds,
                    repeats,
                    adaptive,
                    turn_probes,
                    ..Default::default()
                },
                seed,
                walk,
                surface: surface.as_deref(),
                log: log.as_deref(),
                json,
            })
        }
        Some(Command::Localize {
            robot,
            token,
            profile,
            from_log,
            trajectory,
            seeds,
            seed,
            surface,
            field,
            log,
            json,
        }) => match (from_log, profile) {
            (Some(l), _) => commands::odometry::localize_from_log(std::path::Path::new(&l), json),
            (None, Some(p)) => commands::odometry::localize(
                &robot,
                token.as_deref(),
                std::path::Path::new(&p),
                &trajectory,
                seeds,
                seed,
                surface.as_deref(),
                field.as_deref(),
                log.as_deref(),
                json,
            ),
            (None, None) => Err("localize needs --profile (or --from-log)".into()),
        },
        Some(Command::Resume { log, force, json }) => {
            commands::session::resume(std::path::Path::new(&log), force, json)
        }
        Some(Command::Replay {
            logs,
            summary,
            skip_bad,
            json,
        }) => {
            if !summary {
                let [log] = &logs[..] else {
                    return Err(format!(
                        "replay in the terminal UI shows one log ({} given): give one, or --summary for several",
                        logs.len()
                    ));
                };
                use std::io::IsTerminal;
                let read =
                    walkcal_core::session::log::read_log(std::path::Path::new(&log), skip_bad)
                        .map_err(|e| e.to_string())?;
                if !std::io::stdout().is_terminal() {
                    return Err(
                        "replay in the terminal UI needs a terminal: use --summary for text".into(),
                    );
                }
                return walkcal_tui::replay(read, log).map_err(|e| format!("terminal UI: {e}"));
            }
            let paths: Vec<std::path::PathBuf> =
                logs.iter().map(std::path::PathBuf::from).collect();
            commands::session::replay_summary(&paths, skip_bad, json)
        }
        Some(Command::Report {
            logs,
            output,
            csv,
            force,
        }) => commands::session::report(&logs, output.as_deref(), csv.as_deref(), force),
        Some(Command::Profile {
            command: ProfileCommand::Show { path, json },
        }) => commands::profile::show(std::path::Path::new(&path), json),
        Some(Command::Profile {
            command: ProfileCommand::Diff { a, b, json },
        }) => commands::profile::diff(std::path::Path::new(&a), std::path::Path::new(&b), json),
        Some(Command::Robot {
            command:
                RobotCommand::Serve {
                    surface,
                    listen,
                    token,
                    seed,
                    speedup,
                },
        }) => commands::serve(&surface, &listen, token.as_deref(), seed, speedup),
        Some(Command::Robot {
            command: RobotCommand::Check { robot, token, json },
        }) => commands::robot_check(&robot, token.as_deref(), json),
        Some(Command::Bench { command }) => commands::bench::run(command),
        Some(Command::Sim { command }) => commands::sim::run(command),
    }
}
