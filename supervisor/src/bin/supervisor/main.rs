//! `supervisor`: starts a scenario, records it and writes its results.

mod cli;
mod commands;

use anyhow::{Context, Result};
use clap::Parser;
use cli::{Cli, Command, DriverKind, ReplaySource, StartArgs};
use std::io::IsTerminal;
use std::process::ExitCode;
use supervisor::note;
use supervisor::stack::Driver;
use supervisor::start::{self, StartOptions};
use transport::signals::Interrupt;

fn main() -> ExitCode {
    // iceoryx2's own messages: errors unless IOX2_LOG_LEVEL asks for more.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match run(Cli::parse()) {
        Ok(code) => code,
        Err(e) => {
            note!("supervisor: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::List => commands::list(),
        Command::CheckDriver { run, timeout } => commands::check_driver(&run, timeout),
        Command::Doctor { seconds, cores, max_missed, json } => {
            commands::doctor(seconds, cores, max_missed, json)
        }
        Command::Replay { dir, out, from } => commands::replay(&dir, out, from.map(ReplaySource::source)),
        Command::Report { dir } => commands::report_dir(&dir),
        Command::Start(args) => start(args),
    }
}

fn start(a: StartArgs) -> Result<ExitCode> {
    // Before the first cycle: a signal from here on ends the run in order.
    let interrupt = Interrupt::install().context("installing the signal handlers")?;
    let opts = StartOptions {
        mode: a.mode,
        wait: a.wait,
        cores: a.cores,
        driver: match a.driver {
            DriverKind::Sim => Driver::Sim,
            DriverKind::External => {
                Driver::External { timeout: std::time::Duration::from_secs_f64(a.driver_timeout.max(0.0)) }
            }
        },
        run: a.run,
        out: a.out,
        interrupt,
        progress: std::io::stderr().is_terminal(),
        notes_to_stderr: true,
        bin_dir: None,
        live: a.live,
        max_missed: a.max_missed,
        probe: !a.no_probe,
    };
    let started = start::run(&a.scenario, &opts)?;
    commands::report(&started.summary, &started.dir)
}
