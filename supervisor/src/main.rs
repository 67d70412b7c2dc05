//! `supervisor`: starts a scenario, records it and writes its results.

use anyhow::{Context, Result};
use arm_model::scenario::{builtin_names, Scenario};
use clap::{Parser, Subcommand, ValueEnum};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use supervisor::record::RecordTo;
use supervisor::results::{self, RunInfo, Summary};
use supervisor::signals::Interrupt;
use supervisor::stack::{Driver, StackOptions};

/// The run id an external driver uses when none is given (see docs/driver-guide.md).
const DEFAULT_EXTERNAL_RUN: &str = "000000000001";
use transport::args::{CycleMode, WaitMode};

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
        /// 000000000001, the id drivers use by default).
        #[arg(long)]
        run: Option<String>,
        /// How the plant and the controller wait for their samples (SPEC section 3).
        #[arg(long, value_enum, default_value_t = WaitMode::Hybrid)]
        wait: WaitMode,
    },
    /// List the built-in scenarios.
    List,
    /// Redraw the pictures and index.html of a results directory; first rebuild its
    /// summary.json from run.json and trajectory.csv if the supervisor died.
    Report { dir: PathBuf },
    /// Check a running driver against every duty of the driver contract.
    CheckDriver {
        /// The run id the driver was started with.
        #[arg(long, default_value = DEFAULT_EXTERNAL_RUN)]
        run: String,
        /// How long to wait for the driver to be ready, seconds.
        #[arg(long, default_value_t = 30.0)]
        timeout: f64,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum DriverKind {
    Sim,
    External,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Mode {
    Realtime,
    Lockstep,
    InProcess,
}

fn main() -> std::process::ExitCode {
    // iceoryx2's own messages: errors unless IOX2_LOG_LEVEL asks for more.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("supervisor: {e:#}");
            std::process::ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<std::process::ExitCode> {
    match cli.command {
        Command::List => {
            for name in builtin_names() {
                let s = Scenario::resolve(name)?;
                println!("{name:<28} {:>6.2} s  {}", s.duration_s, s.description);
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::CheckDriver { run, timeout } => {
            let domain = transport::RunDomain::join(&run)?;
            // The checker answers the driver's states: it needs to be as prompt as a controller.
            let _cores = transport::rt::CoreLock::acquire().context("taking the realtime lock")?;
            let req = transport::rt::RtRequest { core: None, fifo_priority: Some(70), lock_memory: true };
            let granted = transport::rt::apply(&req);
            eprintln!("check-driver: {}", transport::rt::describe(&req, granted));
            let result =
                supervisor::conformance::check(&domain, std::time::Duration::from_secs_f64(timeout.max(0.0)));
            domain.remove_leftovers();
            let duties = result?;
            let failed = duties.iter().filter(|d| d.outcome.is_err()).count();
            for d in &duties {
                match &d.outcome {
                    Ok(detail) => println!("PASS  {}: {detail}", d.name),
                    Err(why) => println!("FAIL  {}: {why}", d.name),
                }
            }
            println!("check-driver: {} of {} duties met", duties.len() - failed, duties.len());
            Ok(if failed == 0 { std::process::ExitCode::SUCCESS } else { std::process::ExitCode::FAILURE })
        }
        Command::Report { dir } => {
            if dir.join(results::SUMMARY_JSON).exists() {
                println!("{}: summary.json is there; redrawing the pictures", dir.display());
            } else {
                let rebuilt = results::rebuild_summary(&dir).context("rebuilding summary.json")?;
                let s = &rebuilt.summary;
                println!(
                    "{}: no summary.json (the supervisor died): rebuilt it from run.json and {} rows of trajectory.csv{}, last row at t = {}",
                    dir.display(),
                    rebuilt.csv.rows,
                    if rebuilt.csv.truncated_tail { " (a truncated last line ignored)" } else { "" },
                    s.abort_time_s.map_or("-".into(), |t| format!("{t:.3} s")),
                );
            }
            for file in report::redraw(&dir)? {
                println!("{}", file.display());
            }
            Ok(std::process::ExitCode::SUCCESS)
        }
        Command::Start { scenario, mode, out, cores, driver, driver_timeout, run, wait } => {
            let (text, file) = Scenario::resolve_source(&scenario)?;
            let s = Scenario::from_toml(&text, &file)?;
            if driver == DriverKind::External && mode == Mode::InProcess {
                anyhow::bail!("--driver external needs the three-process stack: --mode realtime or lockstep");
            }
            if let Some(id) = &run {
                // One owner per run, in every mode: refused before anything is written.
                transport::RunDomain::join(id)?.claim(driver == DriverKind::External)?;
            }
            let dir = out.unwrap_or_else(|| default_out_dir(&s.name));
            // The run's own copy of its scenario: the processes load it, pictures use it.
            std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
            let scenario_file = dir.join("scenario.toml");
            std::fs::write(&scenario_file, &text)
                .with_context(|| format!("writing {}", scenario_file.display()))?;
            // Before the first cycle: a signal from here on ends the run in order.
            let interrupt = Interrupt::install().context("installing the signal handlers")?;
            let three_process = mode != Mode::InProcess;
            // Chosen here, not by the stack, so that run.json can name it.
            let run_id = three_process.then(|| {
                run.unwrap_or_else(|| match driver {
                    DriverKind::External => DEFAULT_EXTERNAL_RUN.to_string(),
                    DriverKind::Sim => transport::RunDomain::new_unique().run_id().to_string(),
                })
            });
            let info = RunInfo {
                scenario: s.name.clone(),
                mode: match mode {
                    Mode::Realtime => CycleMode::Realtime.as_str(),
                    Mode::Lockstep => CycleMode::Lockstep.as_str(),
                    Mode::InProcess => "in-process",
                }
                .into(),
                wait: three_process.then(|| wait.as_str().to_string()),
                driver: match driver {
                    DriverKind::Sim => "sim",
                    DriverKind::External => "external",
                }
                .into(),
                run_id: run_id.clone(),
                redundancy: s.redundancy(),
                planned_cycles: s.cycles(),
                period_s: s.period_s,
                links: s.links(),
            };
            info.write(&dir).context("writing run.json")?;
            let record = RecordTo::Dir(dir.clone());
            let (outcome, recorded) = match mode {
                Mode::InProcess => supervisor::in_process::run(&s, &record, &interrupt)?,
                Mode::Realtime | Mode::Lockstep => {
                    let opts = StackOptions {
                        mode: if mode == Mode::Realtime { CycleMode::Realtime } else { CycleMode::Lockstep },
                        wait,
                        cores,
                        scenario_file: std::path::absolute(&scenario_file)?,
                        interrupt,
                        record,
                        progress: std::io::stderr().is_terminal(),
                        bin_dir: None,
                        driver: match driver {
                            DriverKind::Sim => Driver::Sim,
                            DriverKind::External => Driver::External {
                                timeout: std::time::Duration::from_secs_f64(driver_timeout.max(0.0)),
                            },
                        },
                        run_id,
                        trace_cycles: false,
                    };
                    let _cores = if mode == Mode::Realtime {
                        Some(transport::rt::CoreLock::acquire().context("taking the realtime lock")?)
                    } else {
                        None
                    };
                    let run = supervisor::stack::run(&s, &opts)?;
                    for note in &run.notes {
                        eprintln!("supervisor: {note}");
                    }
                    run.latency
                        .write(&dir)
                        .with_context(|| format!("writing latency histograms to {}", dir.display()))?;
                    (run.outcome, run.recorded)
                }
            };
            // The summary first: its numbers do not depend on the file having been written.
            let summary = Summary::new(&outcome, &recorded.stats, s.period_s);
            summary.write(&dir).context("writing results")?;
            if let Some(e) = recorded.error {
                return Err(e).context("writing results");
            }
            report::redraw(&dir).context("drawing the pictures")?;
            report(&summary, &dir)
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
    println!(
        "{}: {} cycles, tracking error max {:.4} m rms {:.4} m, min clearance {clearance}, max active {}/{}, peak torque {:.0} N m -> {}/index.html",
        s.scenario, s.cycles, s.tracking_error_max_m, s.tracking_error_rms_m, s.max_active_constraints, s.redundancy, s.peak_torque_nm, dir.display()
    );
    if s.completed {
        return Ok(std::process::ExitCode::SUCCESS);
    }
    match (&s.abort_reason, s.abort_time_s) {
        (Some(reason), Some(t)) => eprintln!("supervisor: {} aborted at t = {t:.3} s: {reason}", s.scenario),
        _ => eprintln!("supervisor: {} did not complete", s.scenario),
    }
    Ok(std::process::ExitCode::FAILURE)
}

fn default_out_dir(name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{}-{}", name.replace('/', "-"), utc_stamp(secs)))
}

/// `YYYYmmddTHHMMSSZ` from Unix seconds (civil-from-days, proleptic Gregorian).
fn utc_stamp(secs: u64) -> String {
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_stamp_formats_known_instants() {
        assert_eq!(super::utc_stamp(0), "19700101T000000Z");
        assert_eq!(super::utc_stamp(1_797_033_600), "20261212T000000Z");
    }
}
