//! `supervisor`: starts a scenario, records it and writes its results.

use anyhow::{Context, Result};
use arm_model::builtin::{builtin_names, builtin_spatial_names};
use arm_model::scenario::Scenario;
use clap::{Parser, Subcommand, ValueEnum};
use recording::results::{self, Summary};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use supervisor::stack::Driver;
use supervisor::start::{self, Mode, StartOptions, DEFAULT_EXTERNAL_RUN};
use supervisor::{note, say};
use transport::args::WaitMode;
use transport::signals::Interrupt;

#[derive(Parser)]
#[command(version, about = "Configuration-control stack: run scenarios and write their results")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario (a built-in name or a TOML file) and write its results.
    Start {
        scenario: String,
        #[arg(long, value_enum, default_value_t = Mode::Realtime)]
        mode: Mode,
        /// Results directory (default runs/<scenario>-<UTC time>/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Cores for the plant and the controller, e.g. `0,1` (realtime default: 0,1).
        #[arg(long, value_parser = parse_cores)]
        cores: Option<[usize; 2]>,
        /// `sim` spawns the simulated plant; `external` waits for a driver process.
        #[arg(long, value_enum, default_value_t = DriverKind::Sim)]
        driver: DriverKind,
        /// How long to wait for an external driver, seconds.
        #[arg(long, default_value_t = 30.0)]
        driver_timeout: f64,
        /// The run's id, 12 hex digits (default: fresh; with --driver external:
        /// 000000000001, the id drivers use by default). A run given an id keeps its
        /// services where outside processes (the Zenoh bridge, a publisher) find them.
        #[arg(long)]
        run: Option<String>,
        /// How the plant and the controller wait for their samples (README.md, "Modes").
        #[arg(long, value_enum, default_value_t = WaitMode::Hybrid)]
        wait: WaitMode,
        /// Serve the run's channels to Foxglove over its WebSocket protocol while it goes
        /// (open "ws://ADDR" in Foxglove or Lichtblick).
        #[arg(long, num_args = 0..=1, default_missing_value = recording::live::DEFAULT_ADDR, value_name = "ADDR")]
        live: Option<std::net::SocketAddr>,
        /// The miss tolerance: cycles in a row the driver bridges a missing torque with
        /// the last good one before it makes a safe stop (default: the scenario's
        /// `[safety] max_missed_cycles`, else 20, as libfranka's 1 kHz interface; at
        /// most 100).
        #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=i64::from(ipc_types::contract::MAX_MISSED_LIMIT)))]
        max_missed: Option<u32>,
        /// Realtime: start at once, without first probing the cores for a second
        /// (`supervisor doctor` is the long form of that probe).
        #[arg(long)]
        no_probe: bool,
    },
    /// List the built-in scenarios.
    List,
    /// Redraw the pictures and index.html of a results directory; first rebuild its
    /// summary.json from run.json and trajectory.csv if the supervisor died.
    Report { dir: PathBuf },
    /// Feed a recorded run's joint states and obstacle sets to this build's controller
    /// and compare its torques with the recorded ones, cycle by cycle.
    Replay {
        dir: PathBuf,
        /// Where replay.json and torques.svg go (default DIR/replay/).
        #[arg(long)]
        out: Option<PathBuf>,
        /// The record to replay (default: run.mcap if the run has one, else
        /// trajectory.csv).
        #[arg(long, value_enum)]
        from: Option<ReplaySource>,
    },
    /// Check a running driver against every duty of the driver contract.
    CheckDriver {
        /// The run id the driver was started with.
        #[arg(long, default_value = DEFAULT_EXTERNAL_RUN)]
        run: String,
        /// How long to wait for the driver to be ready, seconds.
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
    },
    /// What this machine gives a 1 ms loop right now: an empty loop on the realtime
    /// cores, steal, idle policy and busy processes, and whether a realtime run is
    /// likely to hold its cycle.
    Doctor {
        /// How long to measure, seconds.
        #[arg(long, default_value_t = 3.0)]
        seconds: f64,
        /// The two cores to measure, e.g. `0,1` (default: the realtime runs' 0,1).
        #[arg(long, value_parser = parse_cores)]
        cores: Option<[usize; 2]>,
        /// The miss tolerance to judge by (default 20, as `start`'s).
        #[arg(long)]
        max_missed: Option<u32>,
        /// Print the figures and the verdict as JSON.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ReplaySource {
    Mcap,
    Csv,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum DriverKind {
    Sim,
    External,
}

fn main() -> std::process::ExitCode {
    // iceoryx2's own messages: errors unless IOX2_LOG_LEVEL asks for more.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            note!("supervisor: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<std::process::ExitCode> {
    match cli.command {
        Command::List => {
            for name in builtin_names() {
                let s = Scenario::resolve(name)?;
                say!("{name:<28} {:>6.2} s  {}", s.duration_s, s.description);
            }
            for name in builtin_spatial_names() {
                let s = arm_model::spatial_scenario::SpatialScenario::resolve(name)?;
                say!("{name:<28} {:>6.2} s  {} (spatial, 7 joints)", s.duration_s, s.description);
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::CheckDriver { run, timeout } => {
            let domain = transport::RunDomain::join(&run)?;
            // The checker answers the driver's states: it needs to be as prompt as a controller.
            let _cores = transport::rt::CoreLock::acquire().context("taking the realtime lock")?;
            let req = transport::rt::RtRequest { core: None, fifo_priority: Some(70), lock_memory: true };
            let granted = transport::rt::apply(&req);
            note!("check-driver: {}", transport::rt::describe(&req, granted));
            let result =
                supervisor::conformance::check(&domain, std::time::Duration::from_secs_f64(timeout.max(0.0)));
            domain.remove_leftovers();
            let duties = result?;
            let failed = duties.iter().filter(|d| d.outcome.is_err()).count();
            for d in &duties {
                match &d.outcome {
                    Ok(detail) => say!("PASS  {}: {detail}", d.name),
                    Err(why) => say!("FAIL  {}: {why}", d.name),
                }
            }
            say!("check-driver: {} of {} duties met", duties.len() - failed, duties.len());
            Ok(if failed == 0 { std::process::ExitCode::SUCCESS } else { std::process::ExitCode::FAILURE })
        }
        Command::Doctor { seconds, cores, max_missed, json } => {
            use supervisor::doctor;
            let window = std::time::Duration::try_from_secs_f64(seconds)
                .ok()
                .filter(|w| !w.is_zero())
                .with_context(|| format!("--seconds must be a positive number of seconds; got {seconds}"))?;
            let probe = doctor::probe(
                window,
                cores.unwrap_or(doctor::DEFAULT_CORES),
                max_missed.unwrap_or(doctor::DEFAULT_MAX_MISSED),
            )?;
            if json {
                say!("{}", serde_json::to_string_pretty(&probe.to_json())?);
            } else {
                say!("{}", probe.table().trim_end());
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::Replay { dir, out, from } => {
            use supervisor::replay::Source;
            let source = match from {
                None => Source::Auto,
                Some(ReplaySource::Mcap) => Source::Mcap,
                Some(ReplaySource::Csv) => Source::Csv,
            };
            let r = supervisor::replay::replay(&dir, source)?;
            let out = out.unwrap_or_else(|| dir.join("replay"));
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let json = serde_json::json!({
                "source": r.source,
                "cycles": r.cycles,
                "identical": r.identical(),
                "first_divergence": r.first_divergence.map(|d| serde_json::json!({
                    "cycle": d.cycle, "t": d.t, "joint": d.joint + 1,
                    "recorded_nm": d.recorded, "replayed_nm": d.replayed,
                })),
                "max_abs_diff_nm": r.max_abs_diff,
                "truncated_tail": r.truncated_tail,
            });
            let file = out.join("replay.json");
            std::fs::write(&file, serde_json::to_string_pretty(&json)? + "\n")
                .with_context(|| format!("writing {}", file.display()))?;
            let title = format!("{}: recorded and replayed torques", dir.display());
            let picture =
                report::figures::torques(&r.recorded, &r.replayed, &title, &out.join("torques.svg"))?;
            say!("{}: {}", dir.display(), supervisor::replay::describe(&r));
            say!("{}\n{}", file.display(), picture.display());
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::Report { dir } => {
            if dir.join(results::SUMMARY_JSON).exists() {
                say!("{}: summary.json is there; redrawing the pictures", dir.display());
            } else {
                let rebuilt = results::rebuild_summary(&dir).context("rebuilding summary.json")?;
                let s = &rebuilt.summary;
                say!(
                    "{}: no summary.json (the supervisor died): rebuilt it from run.json and {} rows of trajectory.csv{}, last row at t = {}",
                    dir.display(),
                    rebuilt.csv.rows,
                    if rebuilt.csv.truncated_tail { " (a truncated last line ignored)" } else { "" },
                    s.abort_time_s.map_or("-".into(), |t| format!("{t:.3} s")),
                );
            }
            for file in start::redraw(&dir)? {
                say!("{}", file.display());
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::Start {
            scenario,
            mode,
            out,
            cores,
            driver,
            driver_timeout,
            run,
            wait,
            live,
            max_missed,
            no_probe,
        } => {
            // Before the first cycle: a signal from here on ends the run in order.
            let interrupt = Interrupt::install().context("installing the signal handlers")?;
            let opts = StartOptions {
                mode,
                wait,
                cores,
                driver: match driver {
                    DriverKind::Sim => Driver::Sim,
                    DriverKind::External => Driver::External {
                        timeout: std::time::Duration::from_secs_f64(driver_timeout.max(0.0)),
                    },
                },
                run,
                out,
                interrupt,
                progress: std::io::stderr().is_terminal(),
                notes_to_stderr: true,
                bin_dir: None,
                live,
                max_missed,
                probe: !no_probe,
            };
            let started = start::run(&scenario, &opts)?;
            report(&started.summary, &started.dir)
        }
    }
}

fn parse_cores(s: &str) -> Result<[usize; 2], String> {
    let parts: Vec<&str> = s.split(',').collect();
    match parts.as_slice() {
        [a, b] => Ok([
            a.trim().parse().map_err(|e| format!("{a}: {e}"))?,
            b.trim().parse().map_err(|e| format!("{b}: {e}"))?,
        ]),
        _ => Err(format!("expected two cores, A,B (plant, controller); got `{s}`")),
    }
}

/// One line on stdout for a completed run; the reason on stderr and a non-zero exit
/// code otherwise.
fn report(s: &Summary, dir: &Path) -> Result<std::process::ExitCode> {
    let clearance = s
        .min_clearance_m
        .map_or("n/a".to_string(), |c| format!("{c:.4} m (link {})", s.min_clearance_link.unwrap_or(0)));
    match &s.spatial {
        // A spatial run's errors after the first second, and no index.html (yet).
        Some(k) => say!(
            "{}: {} cycles, tracking error after 1 s max {:.4} m rms {:.4} m (first second {:.4} m), min clearance {clearance}, max active {}/{}, peak torque {:.1} N m -> {}",
            s.scenario, s.cycles, k.tracking_error_max_after_1s_m, k.tracking_error_rms_after_1s_m, k.start_error_max_m,
            s.max_active_constraints, s.redundancy, s.peak_torque_nm, dir.display()
        ),
        None => say!(
            "{}: {} cycles, tracking error max {:.4} m rms {:.4} m, min clearance {clearance}, max active {}/{}, peak torque {:.0} N m -> {}/index.html",
            s.scenario, s.cycles, s.tracking_error_max_m, s.tracking_error_rms_m, s.max_active_constraints, s.redundancy, s.peak_torque_nm, dir.display()
        ),
    }
    if s.completed {
        return Ok(std::process::ExitCode::SUCCESS);
    }
    match (&s.abort_reason, s.abort_time_s) {
        (Some(reason), Some(t)) => note!("supervisor: {} aborted at t = {t:.3} s: {reason}", s.scenario),
        _ => note!("supervisor: {} did not complete", s.scenario),
    }
    Ok(std::process::ExitCode::FAILURE)
}
