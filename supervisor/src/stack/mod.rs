//! `--mode realtime` and `--mode lockstep`: the three-process stack over iceoryx2.
//!
//! The supervisor spawns the plant and the controller (found beside its own
//! executable), waits until both are up, publishes the obstacle sets ahead of the
//! plant, starts the run, and then, off the critical path, drains the joint states:
//! it records every cycle, enforces c <= r on its own, watches its peers, and ends the
//! run safely when the scenario is done, aborted, interrupted, or a peer fails.
//!
//! The rooms: [`services`] (the run's services and the supervisor's ports),
//! [`peers`] (spawning and awaiting the plant and the controller), [`running`] (the
//! handshake, the supervising loop, the shutdown).

mod peers;
mod running;
mod services;

use crate::cpu::PeerCpu;
use crate::supervision::{RunFacts, Supervision};
use arm_model::links::Kinematics;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::with_links;
use recording::latency::LatencyRecorder;
use recording::live::LiveFeed;
use recording::record::{RecordError, RecordTo, Recorded, Recorder};
use recording::results::{Outcome, WriteError};
use running::Running;
use std::path::PathBuf;
use std::time::Duration;
use transport::args::{CycleMode, WaitMode};
use transport::signals::Interrupt;
use transport::RunDomain;

/// Who drives the arm.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Driver {
    /// The supervisor spawns the simulated plant.
    Sim,
    /// A driver process started by the user; the supervisor waits this long for it.
    External { timeout: Duration },
}

#[derive(Debug, Clone)]
pub struct StackOptions {
    pub mode: CycleMode,
    /// How the plant and the controller wait for their samples.
    pub wait: WaitMode,
    /// Cores for the plant and the controller (realtime: default 0 and 1).
    pub cores: Option<[usize; 2]>,
    /// The scenario file the children load.
    pub scenario_file: PathBuf,
    /// SIGINT, SIGTERM or SIGHUP (the binary's handlers) ends the run in order.
    pub interrupt: Interrupt,
    /// Where the recorder streams `trajectory.csv`.
    pub record: RecordTo,
    /// Show progress on stderr.
    pub progress: bool,
    /// Where to find `plant` and `controller` (default: beside this executable).
    pub bin_dir: Option<PathBuf>,
    pub driver: Driver,
    /// The run's id; a fresh one when `None`. An external driver must be told it.
    pub run_id: Option<String>,
    /// Offer every cycle to the live view.
    pub live: Option<LiveFeed>,
    /// Keep the run's iceoryx2 files where outside processes look (the default root), as
    /// a run with an external driver or an obstacle input does: for the Zenoh bridge.
    pub findable: bool,
    /// Keep every cycle's latency figures in [`LatencyRecorder::trace`] (the latency
    /// tool); off for normal runs.
    pub trace_cycles: bool,
    /// The run's miss tolerance, cycles: sent to the driver in the start command.
    pub max_missed: u32,
}

/// What a three-process run produced.
#[derive(Debug)]
pub struct StackRun<Rec = Recorded> {
    pub outcome: Outcome,
    /// The summary's numbers; the rows are in `trajectory.csv`.
    pub recorded: Rec,
    pub latency: LatencyRecorder,
    /// CPU time of each spawned peer from the start command to the end of cycling.
    pub cpu: Vec<PeerCpu>,
    /// What each process asked for and was granted, and other things worth saying.
    pub notes: Vec<String>,
}

impl<Rec> StackRun<Rec> {
    fn map<T>(self, f: impl FnOnce(Rec) -> T) -> StackRun<T> {
        let StackRun { outcome, recorded, latency, cpu, notes } = self;
        StackRun { outcome, recorded: f(recorded), latency, cpu, notes }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum StackError {
    #[error("{0} links are not supported (3 to 8)")]
    Links(usize),
    #[error(transparent)]
    Domain(#[from] transport::domain::DomainError),
    #[error(transparent)]
    Port(#[from] transport::ports::PortError),
    #[error("cannot start {name} ({path}): {source} (build the whole workspace: cargo build --release)")]
    Spawn { name: &'static str, path: String, source: std::io::Error },
    #[error("{name} did not come up: {detail}")]
    NotReady { name: &'static str, detail: String },
    #[error("iceoryx2: {0}")]
    Ipc(String),
    #[error(transparent)]
    Record(#[from] WriteError),
    #[error(transparent)]
    Inject(#[from] transport::inject::InjectError),
}

fn ipc<E: core::fmt::Debug>(what: &str) -> impl Fn(E) -> StackError + '_ {
    move |e| StackError::Ipc(format!("{what}: {e:?}"))
}

/// The [`Plan`] of a scenario of either kind: the fields it takes are named alike.
macro_rules! plan_of {
    ($s:expr) => {
        Plan {
            name: &$s.name,
            period_s: $s.period_s,
            duration_s: $s.duration_s,
            planned_cycles: $s.cycles(),
            redundancy: $s.redundancy(),
            input_ids: $s.obstacle_input.as_ref().map(|i| i.ids.clone()),
        }
    };
}

pub fn run(scenario: &Scenario, opts: &StackOptions) -> Result<StackRun, StackError> {
    let outsiders = scenario.obstacle_input.is_some();
    with_domain(opts, outsiders, |domain| {
        with_links!(scenario.links(), N => {
            let recorder = || Ok(Recorder::<N>::new(scenario, &opts.record, opts.live.clone())?);
            let plan = plan_of!(scenario);
            let supervision = |facts, now| Ok(Supervision::<N>::new(scenario, facts, now));
            run_n(&plan, supervision, recorder, opts, domain).map(|run| run.map(Recorder::finish))
        })
        .unwrap_or(Err(StackError::Links(scenario.links())))
    })
}

/// A spatial arm's run (docs/architecture.md, "Spatial arms") on the three-process
/// stack: the same supervision and the same recorder, with the arm's capsules and
/// spheres and boxes in 3-D.
pub fn run_spatial(scenario: &SpatialScenario, opts: &StackOptions) -> Result<StackRun, StackError> {
    with_domain(opts, scenario.obstacle_input.is_some(), |domain| {
        with_links!(scenario.joints(), N => {
            let recorder = || {
                Recorder::<N, 3, SpatialArm<N>>::spatial(scenario, &opts.record, opts.live.clone()).map_err(
                    |e| match e {
                        RecordError::Write(e) => StackError::Record(e),
                        RecordError::Joints(n) => StackError::Links(n),
                    },
                )
            };
            let plan = plan_of!(scenario);
            let supervision = |facts, now| {
                Supervision::<N, 3, SpatialArm<N>>::spatial(scenario, facts, now)
                    .ok_or(StackError::Links(scenario.joints()))
            };
            run_n(&plan, supervision, recorder, opts, domain).map(|run| run.map(Recorder::finish))
        })
        .unwrap_or(Err(StackError::Links(scenario.joints())))
    })
}

/// Claims the run's domain, runs `body` on it and removes what iceoryx2 leaves of it.
fn with_domain<T>(
    opts: &StackOptions,
    outsiders: bool,
    body: impl FnOnce(&RunDomain) -> Result<T, StackError>,
) -> Result<T, StackError> {
    // Whatever earlier runs left behind (killed processes, a killed supervisor) goes first.
    for run in transport::domain::clean_stale_runs().runs_removed {
        note!("supervisor: removed the shared memory of dead run {run}");
    }
    let domain = match &opts.run_id {
        Some(id) => RunDomain::join(id)?,
        None => RunDomain::new_unique(),
    };
    // One owner per run: nothing is touched, not even the leftovers, if it is taken.
    domain.claim(matches!(opts.driver, Driver::External { .. }))?;
    // A run whose every process the supervisor starts keeps iceoryx2's files on tmpfs;
    // an external driver, and an outside obstacle publisher, look for them where the
    // driver guide says.
    let outsiders = opts.findable || opts.driver != Driver::Sim || outsiders;
    let domain = if outsiders { domain } else { domain.with_private_root()? };
    let result = body(&domain);
    domain.remove_leftovers();
    result
}

/// What the stack needs to know of a run's scenario, planar or spatial.
struct Plan<'a> {
    name: &'a str,
    period_s: f64,
    duration_s: f64,
    planned_cycles: u64,
    redundancy: usize,
    /// The outside obstacles' ids the scenario declares, if it takes any.
    input_ids: Option<Vec<u32>>,
}

fn run_n<const N: usize, const D: usize, K: Kinematics<D, N>>(
    plan: &Plan,
    supervision: impl FnOnce(RunFacts, u64) -> Result<Supervision<N, D, K>, StackError>,
    recorder: impl FnOnce() -> Result<Recorder<N, D, K>, StackError>,
    opts: &StackOptions,
    domain: &RunDomain,
) -> Result<StackRun<Recorder<N, D, K>>, StackError> {
    let mut run = Running::start(plan, supervision, recorder, opts, domain)?;
    run.supervise()?;
    run.shutdown()
}
