//! The command line the supervisor gives the plant and the controller: one struct,
//! parsed by the children and rendered by the supervisor, so the two never drift.

use crate::rt::RtRequest;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CycleMode {
    /// 1 ms cycles on absolute monotonic deadlines.
    Realtime,
    /// Each cycle starts when the last one finished; deterministic.
    Lockstep,
}

impl CycleMode {
    pub fn as_str(self) -> &'static str {
        match self {
            CycleMode::Realtime => "realtime",
            CycleMode::Lockstep => "lockstep",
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
}
