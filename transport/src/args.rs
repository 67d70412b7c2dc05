//! The command line the supervisor gives the plant and the controller: one struct,
//! parsed by the children and rendered by the supervisor, so the two never drift.

use crate::rt::RtRequest;
use std::path::PathBuf;

/// How a run cycles (the supervisor's `--mode`; docs/architecture.md, "The modes").
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum)]
pub enum RunMode {
    /// Three processes, one cycle a period on absolute monotonic deadlines.
    Realtime,
    /// Three processes, each cycle as soon as the last one finished; deterministic.
    Lockstep,
    /// One process, the supervisor's own loop over the same cycle steps: as lockstep,
    /// with no IPC.
    InProcess,
}

impl RunMode {
    pub fn as_str(self) -> &'static str {
        match self {
            RunMode::Realtime => "realtime",
            RunMode::Lockstep => "lockstep",
            RunMode::InProcess => "in-process",
        }
    }

    /// How the plant and the controller cycle in a run of this mode; `None` in-process,
    /// where they are not processes.
    pub fn cycling(self) -> Option<CycleMode> {
        match self {
            RunMode::Realtime => Some(CycleMode::Realtime),
            RunMode::Lockstep => Some(CycleMode::Lockstep),
            RunMode::InProcess => None,
        }
    }
}

/// How a process of a three-process run cycles (the plant's and the controller's
/// `--mode`): a [`RunMode`] other than in-process.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, clap::ValueEnum)]
pub enum CycleMode {
    /// One cycle a period on absolute monotonic deadlines.
    Realtime,
    /// Each cycle as soon as the last one finished; deterministic.
    Lockstep,
}

impl CycleMode {
    pub fn as_str(self) -> &'static str {
        RunMode::from(self).as_str()
    }
}

impl From<CycleMode> for RunMode {
    fn from(mode: CycleMode) -> RunMode {
        match mode {
            CycleMode::Realtime => RunMode::Realtime,
            CycleMode::Lockstep => RunMode::Lockstep,
        }
    }
}

/// How the plant and the controller wait for the samples of a cycle
/// (docs/architecture.md, "One cycle"; the constants of each are in [`crate::wait`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum WaitMode {
    /// Block on the iceoryx2 event: least CPU, and on a VM the slowest wake-up.
    Sleep,
    /// Sleep on absolute deadlines until shortly before a sample is due, poll a
    /// bounded window, then fall back to the event.
    #[default]
    Hybrid,
    /// Poll for samples: least latency, nearly a whole core (the plant still sleeps to
    /// shortly before each cycle, as in hybrid; the controller rests a tenth of each
    /// period, or the kernel would throttle it).
    Spin,
}

impl WaitMode {
    pub fn as_str(self) -> &'static str {
        match self {
            WaitMode::Sleep => "sleep",
            WaitMode::Hybrid => "hybrid",
            WaitMode::Spin => "spin",
        }
    }

    pub const ALL: [WaitMode; 3] = [WaitMode::Sleep, WaitMode::Hybrid, WaitMode::Spin];
}

#[derive(Debug, Clone, PartialEq, clap::Args)]
pub struct ProcessArgs {
    /// The run's id (its iceoryx2 domain).
    #[arg(long)]
    pub run: String,
    /// The scenario file of the run.
    #[arg(long)]
    pub scenario: PathBuf,
    #[arg(long, value_enum, default_value_t = CycleMode::Realtime)]
    pub mode: CycleMode,
    /// How to wait for the samples of a cycle.
    #[arg(long, value_enum, default_value_t = WaitMode::Hybrid)]
    pub wait: WaitMode,
    /// Pin to this core.
    #[arg(long)]
    pub core: Option<usize>,
    /// Ask for SCHED_FIFO at this priority.
    #[arg(long)]
    pub fifo: Option<i32>,
    /// Ask for mlockall.
    #[arg(long)]
    pub mlock: bool,
}

impl ProcessArgs {
    pub fn rt_request(&self) -> RtRequest {
        RtRequest { core: self.core, fifo_priority: self.fifo, lock_memory: self.mlock }
    }

    /// The arguments that parse back into `self`.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--run".into(),
            self.run.clone(),
            "--scenario".into(),
            self.scenario.display().to_string(),
            "--mode".into(),
            self.mode.as_str().into(),
            "--wait".into(),
            self.wait.as_str().into(),
        ];
        if let Some(c) = self.core {
            v.extend(["--core".into(), c.to_string()]);
        }
        if let Some(p) = self.fifo {
            v.extend(["--fifo".into(), p.to_string()]);
        }
        if self.mlock {
            v.push("--mlock".into());
        }
        v
    }
}

/// The whole of a stack process's `main` around its `run`: iceoryx2's own messages
/// quiet (errors only, unless IOX2_LOG_LEVEL asks for more), an error said on stderr as
/// `name: ...` with exit status 1, and then, as the last one out of a run may be this
/// process (an external driver may outlive its supervisor), what iceoryx2 leaves of the
/// run's domain removed.
pub fn process_main<E: std::fmt::Display>(
    name: &str,
    args: ProcessArgs,
    run: impl FnOnce(&ProcessArgs) -> Result<(), E>,
) -> std::process::ExitCode {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let result = run(&args);
    if let Ok(domain) = crate::RunDomain::join(&args.run) {
        domain.remove_leftovers();
    }
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        args: ProcessArgs,
    }

    #[test]
    fn rendered_arguments_parse_back() {
        let a = ProcessArgs {
            run: "0123456789ab".into(),
            scenario: "/tmp/x y/scenario.toml".into(),
            mode: CycleMode::Lockstep,
            wait: WaitMode::Spin,
            core: Some(1),
            fifo: Some(80),
            mlock: true,
        };
        let parsed = Wrapper::parse_from(std::iter::once("plant".to_string()).chain(a.to_args())).args;
        assert_eq!(parsed, a);
    }

    #[test]
    fn every_run_mode_but_in_process_is_a_cycle_mode_of_the_same_name() {
        use clap::ValueEnum;
        for &mode in RunMode::value_variants() {
            match mode.cycling() {
                Some(cycle) => {
                    assert_eq!(RunMode::from(cycle), mode);
                    assert_eq!(cycle.as_str(), mode.as_str());
                }
                None => assert_eq!(mode, RunMode::InProcess),
            }
            // What run.json says is what `--mode` takes.
            assert_eq!(RunMode::from_str(mode.as_str(), false), Ok(mode));
        }
    }
}
