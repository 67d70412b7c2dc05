//! What a start needs of a scenario, one implementation per kind of arm.

use super::StartError;
use crate::stack::{StackError, StackOptions, StackRun};
use arm_model::scenario::{Safety, Scenario};
use arm_model::spatial_scenario::{SpatialScenario, RUN_URDF};
use recording::live::{LiveError, LiveFeed, LiveServer};
use recording::record::{RecordTo, Recorded};
use recording::results::{Outcome, RunInfo, SCENARIO_TOML};
use std::path::Path;
use transport::signals::Interrupt;

/// A scenario of either kind as [`run`] starts it: the files of its run copy, what
/// `run.json` says of it, and how each mode runs it. One implementation per kind of
/// arm; everything else of a start is [`run_kind`]'s, once for both.
pub(super) trait Runnable: Sized {
    /// The scenario `name_or_path` names, checked, and the files of its run copy
    /// (what the processes load), by their names in the run's directory.
    fn resolve(name_or_path: &str) -> Result<(Self, CopyFiles), StartError>;
    /// The run's copy, as the processes read it.
    fn load(copy: &Path) -> Result<Self, StartError>;
    fn name(&self) -> &str;
    fn safety(&mut self) -> &mut Safety;
    /// Whether outside processes may publish obstacles into the run.
    fn takes_input(&self) -> bool;
    /// `base` with what the scenario says of the run: its name, redundancy, cycles,
    /// period and joints.
    fn describe(&self, base: RunInfo) -> RunInfo;
    fn live(&self, addr: std::net::SocketAddr) -> Result<LiveServer, LiveError>;
    fn in_process(&self, to: &RecordTo, interrupt: &Interrupt, live: Option<LiveFeed>) -> InProcessRun;
    fn on_stack(&self, stack: &StackOptions) -> Result<StackRun, StackError>;
}

pub(super) type InProcessRun = Result<(Outcome, Recorded), crate::in_process::RunError>;
/// The files of a run's copy of its scenario, by their names in the run's directory.
pub(super) type CopyFiles = Vec<(&'static str, String)>;

/// What both kinds of scenario answer alike, their fields being named alike; `$joints`
/// is how each counts its arm's joints.
macro_rules! alike {
    ($joints:ident) => {
        fn name(&self) -> &str {
            &self.name
        }
        fn safety(&mut self) -> &mut Safety {
            &mut self.safety
        }
        fn takes_input(&self) -> bool {
            self.obstacle_input.is_some()
        }
        fn describe(&self, base: RunInfo) -> RunInfo {
            let (redundancy, planned_cycles, links) = (self.redundancy(), self.cycles(), self.$joints());
            RunInfo {
                scenario: self.name.clone(),
                redundancy,
                planned_cycles,
                period_s: self.period_s,
                links,
                ..base
            }
        }
    };
}

impl Runnable for Scenario {
    fn resolve(name_or_path: &str) -> Result<(Self, CopyFiles), StartError> {
        let (text, file) = Scenario::resolve_source(name_or_path)?;
        let s = Scenario::from_toml(&text, &file)?;
        Ok((s, vec![(SCENARIO_TOML, text)]))
    }
    fn load(copy: &Path) -> Result<Self, StartError> {
        Ok(Scenario::load(copy)?)
    }
    alike!(links);
    fn live(&self, addr: std::net::SocketAddr) -> Result<LiveServer, LiveError> {
        LiveServer::start(addr, self)
    }
    fn in_process(&self, to: &RecordTo, interrupt: &Interrupt, live: Option<LiveFeed>) -> InProcessRun {
        crate::in_process::run(self, to, interrupt, live)
    }
    fn on_stack(&self, stack: &StackOptions) -> Result<StackRun, StackError> {
        crate::stack::run(self, stack)
    }
}

impl Runnable for SpatialScenario {
    fn resolve(name_or_path: &str) -> Result<(Self, CopyFiles), StartError> {
        let copy = SpatialScenario::run_copy(name_or_path)?;
        let s = SpatialScenario::resolve(name_or_path)?;
        Ok((s, vec![(SCENARIO_TOML, copy.scenario_toml), (RUN_URDF, copy.urdf)]))
    }
    fn load(copy: &Path) -> Result<Self, StartError> {
        Ok(SpatialScenario::load(copy)?)
    }
    alike!(joints);
    fn live(&self, addr: std::net::SocketAddr) -> Result<LiveServer, LiveError> {
        LiveServer::start_spatial(addr, self)
    }
    fn in_process(&self, to: &RecordTo, interrupt: &Interrupt, live: Option<LiveFeed>) -> InProcessRun {
        crate::in_process::run_spatial(self, to, interrupt, live)
    }
    fn on_stack(&self, stack: &StackOptions) -> Result<StackRun, StackError> {
        crate::stack::run_spatial(self, stack)
    }
}
