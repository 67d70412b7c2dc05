//! The `supervisor` binary's command line: its commands and their arguments.

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use supervisor::start::{Mode, DEFAULT_EXTERNAL_RUN};
use transport::args::WaitMode;

#[derive(Parser)]
#[command(version, about = "Configuration-control stack: run scenarios and write their results")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Run a scenario (a built-in name or a TOML file) and write its results.
    Start(StartArgs),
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

#[derive(clap::Args)]
pub struct StartArgs {
    pub scenario: String,
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// Results directory (default runs/<scenario>-<UTC time>/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Cores for the plant and the controller, e.g. `0,1` (realtime default: 0,1).
    #[arg(long, value_parser = parse_cores)]
    pub cores: Option<[usize; 2]>,
    /// `sim` spawns the simulated plant; `external` waits for a driver process.
    #[arg(long, value_enum, default_value_t = DriverKind::Sim)]
    pub driver: DriverKind,
    /// How long to wait for an external driver, seconds.
    #[arg(long, default_value_t = 30.0)]
    pub driver_timeout: f64,
    /// The run's id, 12 hex digits (default: fresh; with --driver external:
    /// 000000000001, the id drivers use by default). A run given an id keeps its
    /// services where outside processes (the Zenoh bridge, a publisher) find them.
    #[arg(long)]
    pub run: Option<String>,
    /// How the plant and the controller wait for their samples (README.md, "Modes").
    #[arg(long, value_enum, default_value_t = WaitMode::Hybrid)]
    pub wait: WaitMode,
    /// Serve the run's channels to Foxglove over its WebSocket protocol while it goes
    /// (open "ws://ADDR" in Foxglove or Lichtblick).
    #[arg(long, num_args = 0..=1, default_missing_value = recording::live::DEFAULT_ADDR, value_name = "ADDR")]
    pub live: Option<std::net::SocketAddr>,
    /// The miss tolerance: cycles in a row the driver bridges a missing torque with
    /// the last good one before it makes a safe stop (default: the scenario's
    /// `[safety] max_missed_cycles`, else 20, as libfranka's 1 kHz interface; at
    /// most 100).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=i64::from(ipc_types::contract::MAX_MISSED_LIMIT)))]
    pub max_missed: Option<u32>,
    /// Realtime: start at once, without first probing the cores for a second
    /// (`supervisor doctor` is the long form of that probe).
    #[arg(long)]
    pub no_probe: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ReplaySource {
    Mcap,
    Csv,
}

impl ReplaySource {
    pub fn source(self) -> supervisor::replay::Source {
        match self {
            ReplaySource::Mcap => supervisor::replay::Source::Mcap,
            ReplaySource::Csv => supervisor::replay::Source::Csv,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum DriverKind {
    Sim,
    External,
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
