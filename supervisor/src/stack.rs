//! `--mode realtime` and `--mode lockstep`: the three-process stack over iceoryx2.
//!
//! The supervisor spawns the plant and the controller (found beside its own
//! executable), waits until both are up, publishes the obstacle sets ahead of the
//! plant, starts the run, and then, off the critical path, drains the joint states:
//! it records every cycle, enforces c <= r on its own, watches its peers, and ends the
//! run safely when the scenario is done, aborted, interrupted, or a peer fails.

use crate::channels::Level;
use crate::cpu::{CpuWindow, PeerCpu};
use crate::host_watch::{HostRecord, HostWatch};
use crate::latency::LatencyRecorder;
use crate::live::LiveFeed;
use crate::record::{RecordError, RecordTo, Recorded, Recorder};
use crate::results::{Outcome, StackTiming, WriteError};
use crate::safety::AbortReason;
use crate::signals::Interrupt;
use crate::supervision::{RunFacts, Supervision};
use arm_model::links::Kinematics;
use arm_model::obstacle::ObstacleList;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::with_links;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    contract, service, CommandKind, ControllerStatus, DriverStatus, Heartbeat, JointState, ObstacleSet,
    Reason, RunCommand, RunSummary, RunTerms,
};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use transport::args::{CycleMode, ProcessArgs, WaitMode};
use transport::clock::now_ns;
use transport::convert::set_to_wire;
use transport::rt::{self, RtRequest};
use transport::{ports, RunDomain};

/// How long the plant and the controller get to come up.
const READY_TIMEOUT: Duration = Duration::from_secs(10);
/// Cycles a per-cycle trace keeps beyond the scenario's own (a brake phase, the last
/// states of a stop).
const TRACE_SLACK: usize = 4096;

/// Who drives the arm.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Driver {
    /// The supervisor spawns the simulated plant.
    Sim,
    /// A driver process started by the user; the supervisor waits this long for it.
    External { timeout: Duration },
}
/// SCHED_FIFO priorities asked for in realtime mode.
const PLANT_PRIORITY: i32 = 80;
const CONTROLLER_PRIORITY: i32 = 79;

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

pub fn run(scenario: &Scenario, opts: &StackOptions) -> Result<StackRun, StackError> {
    let outsiders = scenario.obstacle_input.is_some();
    with_domain(opts, outsiders, |domain| {
        with_links!(scenario.links(), N => {
            let recorder = || Ok(Recorder::<N>::new(scenario, &opts.record, opts.live.clone())?);
            let plan = Plan {
                name: &scenario.name,
                period_s: scenario.period_s,
                duration_s: scenario.duration_s,
                planned_cycles: scenario.cycles(),
                redundancy: scenario.redundancy(),
                input_ids: scenario.obstacle_input.as_ref().map(|i| i.ids.clone()),
            };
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
            let plan = Plan {
                name: &scenario.name,
                period_s: scenario.period_s,
                duration_s: scenario.duration_s,
                planned_cycles: scenario.cycles(),
                redundancy: scenario.redundancy(),
                input_ids: scenario.obstacle_input.as_ref().map(|i| i.ids.clone()),
            };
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

/// A spawned peer, killed if the supervisor leaves before it does.
struct Peer {
    name: &'static str,
    child: Child,
    exit: Option<String>,
}

impl Peer {
    fn spawn(
        name: &'static str,
        dir: &Path,
        args: &ProcessArgs,
        domain: &RunDomain,
    ) -> Result<Peer, StackError> {
        let path = dir.join(name);
        let mut command = Command::new(&path);
        // The peer joins the run in the same iceoryx2 root as this process.
        match domain.peer_env() {
            Some((var, value)) => command.env(var, value),
            None => command.env_remove(transport::domain::PRIVATE_ROOT_VAR),
        };
        let child = command
            .args(args.to_args())
            .stdin(Stdio::null())
            // Its own process group: a terminal's Ctrl-C reaches the supervisor only,
            // which then stops the run in order.
            .process_group(0)
            .spawn()
            .map_err(|source| StackError::Spawn { name, path: path.display().to_string(), source })?;
        Ok(Peer { name, child, exit: None })
    }

    /// How the peer ended, once it has.
    fn exited(&mut self) -> Option<&str> {
        if self.exit.is_none() {
            if let Ok(Some(status)) = self.child.try_wait() {
                self.exit = Some(match (status.code(), status.signal()) {
                    (Some(code), _) => format!("exited with status {code}"),
                    (_, Some(sig)) => format!("killed by signal {sig}"),
                    _ => "ended".to_string(),
                });
            }
        }
        self.exit.as_deref()
    }

    fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits up to `timeout` for the peer to leave, then kills it.
    fn finish(&mut self, timeout: Duration) {
        let until = now_ns() + timeout.as_nanos() as u64;
        // A peer told to stop leaves within a millisecond or two: look often.
        while self.exited().is_none() && now_ns() < until {
            std::thread::sleep(Duration::from_micros(200));
        }
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

struct Commands {
    out: Publisher<ipc::Service, RunCommand, ()>,
    wake_driver: Notifier<ipc::Service>,
    wake_controller: Notifier<ipc::Service>,
    seq: u64,
    terms: RunTerms,
}

impl Commands {
    fn send(&mut self, command: CommandKind, reason: Reason) -> Result<(), StackError> {
        self.seq += 1;
        let c = RunCommand::new(self.seq, now_ns(), command, reason, self.terms);
        self.out.send_copy(c).map_err(ipc("sending a command"))?;
        // A peer that is gone cannot be woken; that is not an error here.
        let _ = self.wake_driver.notify();
        let _ = self.wake_controller.notify();
        Ok(())
    }
}

/// The supervisor's keep-alive (the heartbeat rule of docs/driver-guide.md): one
/// heartbeat every [`contract::HEARTBEAT_PERIOD_NS`], sent from the supervision loop, so
/// a supervisor that dies or hangs falls silent and its driver brakes.
struct Heartbeats {
    out: Publisher<ipc::Service, Heartbeat, ()>,
    seq: u64,
    next_ns: u64,
}

impl Heartbeats {
    fn tick(&mut self, now_ns: u64) -> Result<(), StackError> {
        if now_ns >= self.next_ns {
            self.seq += 1;
            self.out
                .send_copy(Heartbeat { seq: self.seq, issued_ns: now_ns })
                .map_err(ipc("sending a heartbeat"))?;
            self.next_ns = now_ns + contract::HEARTBEAT_PERIOD_NS;
        }
        Ok(())
    }
}

/// Publishes the obstacle set of every cycle, in order, up to a cycle: the sets
/// [`Supervision`] builds, outside input merged in.
struct ObstacleSets {
    out: Publisher<ipc::Service, ObstacleSet, ()>,
    /// Lockstep: the controller may be waiting for a cycle's exact set, so new sets
    /// wake it. In realtime it never waits for one (it brakes without), and a wake-up
    /// each millisecond at a random phase would only cut its sleeps short.
    wake_controller: bool,
}

impl ObstacleSets {
    /// Wakes the controller with `wake` when there are new sets it may wait for.
    /// Returns the abort an expired outside obstacle calls for.
    fn publish_until<const N: usize, const D: usize, K: Kinematics<D, N>>(
        &mut self,
        upto: u64,
        sup: &mut Supervision<N, D, K>,
        wake: &Notifier<ipc::Service>,
    ) -> Result<Option<Reason>, StackError> {
        let mut sent = false;
        let abort = sup.publish_sets(upto, |k, t, set: &ObstacleList<D>| {
            sent = true;
            self.out.send_copy(set_to_wire(k, t, set)).map(|_| ()).map_err(ipc("publishing obstacles"))
        })?;
        if self.wake_controller && sent {
            let _ = wake.notify();
        }
        Ok(abort)
    }
}

fn run_n<const N: usize, const D: usize, K: Kinematics<D, N>>(
    plan: &Plan,
    supervision: impl FnOnce(RunFacts, u64) -> Result<Supervision<N, D, K>, StackError>,
    recorder: impl FnOnce() -> Result<Recorder<N, D, K>, StackError>,
    opts: &StackOptions,
    domain: &RunDomain,
) -> Result<StackRun<Recorder<N, D, K>>, StackError> {
    // A test's stall of this process (CCS_INJECT=supervisor:stall-D@row): the peers
    // run on while the supervisor is held off its loop, as a busy host would hold it.
    let mut inject = transport::inject::Injection::from_env("supervisor")?;
    let node = domain.node("supervisor")?;
    // Every service of the run exists before a peer starts, so that the peers only
    // open them: two processes creating one service at once cost one of them a 25 ms
    // retry in iceoryx2. The readiness the peers announce must find these two
    // subscribers; the other ports are made while the peers start.
    let state_in = ports::recorder(&node, domain, service::JOINT_STATE)?;
    let status_in = ports::recorder(&node, domain, service::CONTROLLER_STATUS)?;
    let obstacles_topic = ports::topic(&node, domain, service::OBSTACLES)?;
    let input_in = ports::subscriber(&node, domain, service::OBSTACLE_INPUT)?;
    if let Some(ids) = &plan.input_ids {
        let ids: Vec<String> = ids.iter().map(u32::to_string).collect();
        note!(
            "supervisor: obstacle input on {} (ids {}); publish with: python3 drivers/python/publish_obstacles.py --run {}",
            domain.service_name(service::OBSTACLE_INPUT.name),
            ids.join(", "),
            domain.run_id()
        );
    }
    let command_topic = ports::topic(&node, domain, service::COMMAND)?;
    let heartbeat_topic = ports::topic(&node, domain, service::HEARTBEAT)?;
    let summary_out = ports::publisher(&node, domain, service::SUMMARY)?;
    let _torque_topic = ports::topic(&node, domain, service::JOINT_TORQUE)?;
    let driver_wake = ports::event(&node, domain, service::DRIVER_WAKE)?;
    let controller_wake = ports::event(&node, domain, service::CONTROLLER_WAKE)?;

    let realtime = opts.mode == CycleMode::Realtime;
    let cores = opts.cores.or(realtime.then_some([0, 1]));
    let mut peers = Peers::spawn(opts, cores, domain)?;
    let mut commands = Commands {
        out: ports::publisher_on(&command_topic, service::COMMAND)?,
        wake_driver: ports::notifier_on(&driver_wake, service::DRIVER_WAKE)?,
        wake_controller: ports::notifier_on(&controller_wake, service::CONTROLLER_WAKE)?,
        seq: 0,
        terms: RunTerms::new(opts.max_missed, plan.period_s),
    };
    let mut sets = ObstacleSets {
        out: ports::publisher_on(&obstacles_topic, service::OBSTACLES)?,
        wake_controller: !realtime,
    };
    let mut heartbeats =
        Heartbeats { out: ports::publisher_on(&heartbeat_topic, service::HEARTBEAT)?, seq: 0, next_ns: 0 };

    let mut notes = peers.await_ready(N, &state_in, &status_in, realtime, domain)?;
    let Peers { plant, controller, driver_name, .. } = &mut peers;
    let driver_name = *driver_name;

    // The obstacle sets run ahead of the plant: far in lockstep (the controller waits
    // for the exact set of each cycle), a cycle or two in realtime (it extrapolates).
    let window: u64 = if realtime { 2 } else { 192 };
    let facts = RunFacts { driver: driver_name, realtime, max_missed: opts.max_missed };
    let mut sup = supervision(facts, now_ns())?;
    sets.publish_until(window, &mut sup, &commands.wake_controller)?;
    heartbeats.tick(now_ns())?;
    let pids = plant.iter().chain([&*controller]).map(|p| (p.name, p.pid()));
    let cpu_window = CpuWindow::start(pids.collect::<Vec<_>>());
    // Realtime: the host is watched on the pinned cores, to judge a stop on evidence.
    let host_watch = realtime.then(|| {
        let cores = cores.map_or([None, None], |c| [Some(c[0]), Some(c[1])]);
        HostWatch::start(
            cores,
            [driver_name, "controller"],
            [plant.as_ref().map(Peer::pid), Some(controller.pid())],
        )
    });
    let mut recorder = recorder()?;
    commands.send(CommandKind::Start, Reason::None)?;
    recorder.command(0.0, Level::Info, &format!("start {} ({})", plan.name, opts.mode.as_str()));
    let mut abort_recorded = false;
    let started_ns = now_ns();

    let period_ns = commands.terms.period_ns;
    let mut latency = if opts.trace_cycles {
        // Reserved once: the loop below never allocates for it.
        LatencyRecorder::with_trace(plan.planned_cycles as usize + TRACE_SLACK)
    } else {
        LatencyRecorder::default()
    };
    let poll = if realtime { Duration::from_micros(1000) } else { Duration::from_micros(100) };
    let mut next_progress_ns = now_ns();

    // The supervision loop, off the critical path: it carries out what `sup` decides.
    let mut last_loop_ns = now_ns();
    while !sup.is_over(now_ns()) {
        std::thread::sleep(poll);
        inject.stall(sup.rows());
        let now = now_ns();
        heartbeats.tick(now)?;
        if let Some(w) = &host_watch {
            w.drain(|window| recorder.host(window));
        }
        recorder.flush_if_due(std::time::Instant::now());
        let mut aborts: [Option<Reason>; 6] = [None; 6];
        // First: had this process itself stopped running (SIGSTOP, starved)?
        aborts[4] = sup.on_loop_gap(now.saturating_sub(last_loop_ns));
        last_loop_ns = now;

        if let Some(how) = controller.exited() {
            aborts[0] = sup.on_peer_exit("controller", how.to_string());
        }
        if let Some(how) = plant.as_mut().and_then(|p| p.exited()) {
            aborts[1] = sup.on_peer_exit("plant", how.to_string());
        }
        if let Some(signal) = opts.interrupt.raised() {
            aborts[2] = sup.on_signal(signal);
        }
        while let Some(s) = status_in.receive().map_err(ipc("reading controller status"))? {
            aborts[3] = aborts[3].or(sup.on_status(&s).abort);
        }
        while let Some(s) = state_in.receive().map_err(ipc("reading the joint state"))? {
            let d = sup.on_state(&s, now_ns());
            if d.accepted {
                latency.record(&s, realtime, period_ns);
            }
            if let Some(row) = &d.row {
                recorder.push(row);
            }
            if let Some(reason) = d.abort {
                commands.send(CommandKind::Abort, reason)?;
            }
        }
        while let Some(input) = input_in.receive().map_err(ipc("reading obstacle input"))? {
            match sup.on_input(&input, now_ns()) {
                Ok(applied) => recorder.input(&applied),
                Err(why) => recorder.input_rejected(sup.sim_time_s(), &why, sup.input_stats().rejected),
            }
        }
        if let Some(k) = sup.last_seq() {
            aborts[5] = sets.publish_until(k + window, &mut sup, &commands.wake_controller)?;
        }
        for reason in aborts.into_iter().flatten().chain(sup.on_tick(now)) {
            // Make sure the controller brakes, if it still can.
            if controller.exited().is_none() {
                let _ = commands.send(CommandKind::Abort, reason);
            }
        }
        if let (Some((why, at)), false) = (sup.abort(), abort_recorded) {
            recorder.command(*at, Level::Warning, &format!("abort: {why}"));
            abort_recorded = true;
        }
        if opts.progress && now >= next_progress_ns {
            next_progress_ns = now + 250_000_000;
            // A closed terminal (SIGHUP) must not end the run: progress is best effort.
            use std::io::Write as _;
            let t = sup.timeliness();
            let _ = write!(
                std::io::stderr(),
                "\r{}: t = {:6.2} s / {:.2} s  active = {}  rtt p99 = {:.0} us  misses = {} (longest {} of {} tolerated, worst 100-cycle rate {:.0}%)  overruns = {}   ",
                plan.name,
                sup.sim_time_s(),
                plan.duration_s,
                sup.latest_active(),
                latency.rtt.percentiles().p99,
                sup.deadline_misses(),
                t.longest_miss_streak,
                opts.max_missed,
                t.worst_success_rate_100 * 100.0,
                sup.overruns()
            );
        }
    }
    if opts.progress {
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr());
    }
    let cpu = cpu_window.end();
    let host = host_watch.map(HostWatch::finish);
    if let Some(h) = &host {
        sup.explain(h);
    }
    let wall_s = (now_ns() - started_ns) as f64 / 1e9;
    let rows = recorder.rows();
    notes.push(format!(
        "{rows} cycles in {:.1} ms of wall time: {:.0}x real time",
        wall_s * 1e3,
        rows as f64 * plan.period_s / wall_s
    ));

    let aborted = sup.abort().is_some();
    let _ = commands.send(CommandKind::Stop, if aborted { Reason::PeerFault } else { Reason::Completed });
    // A peer judged hung will not hear the stop: it is killed at once, the others get
    // time to leave in order.
    let hung = match sup.abort() {
        Some((AbortReason::PeerHung { peer, .. }, _)) => Some(*peer),
        // A controller whose core was not taken from it and still did not answer.
        Some((AbortReason::TorqueTimeout(t), _)) if !t.host_kept_it_off() => Some("controller"),
        _ => None,
    };

    let (deadline_misses, overruns, timeliness) = (sup.deadline_misses(), sup.overruns(), sup.timeliness());
    let obstacle_input = plan.input_ids.is_some().then(|| sup.input_stats().clone());
    let outcome = Outcome {
        scenario: plan.name.to_string(),
        mode: opts.mode.as_str().into(),
        wait: Some(opts.wait.as_str().into()),
        driver: if plant.is_some() { "sim" } else { "external" }.into(),
        redundancy: plan.redundancy,
        planned_cycles: plan.planned_cycles,
        abort: sup.into_abort(),
        deadline_misses,
        overruns,
        latency: Some(latency.summary()),
        run_id: Some(domain.run_id().to_string()),
        obstacle_input,
        timing: Some(StackTiming {
            max_missed_cycles: opts.max_missed,
            timeliness,
            host: host.as_ref().map(HostRecord::report),
        }),
    };
    // The summary goes out while the peers leave, so a subscriber (the Zenoh bridge)
    // has the time they take to read it.
    let summary = serde_json::to_string(&recorder.summary(&outcome, plan.period_s)).ok();
    match summary.and_then(|json| RunSummary::of(&json)) {
        Some(s) => summary_out.send_copy(s).map(|_| ()).map_err(ipc("publishing the summary"))?,
        None => notes.push("the summary did not fit a RunSummary sample: not published".into()),
    }
    peers.finish(hung);
    Ok(StackRun { outcome, recorded: recorder, latency, cpu, notes })
}

/// The run's two peers as the supervisor spawned them (the plant: unless an external
/// driver is awaited), with the real-time settings they were asked for.
struct Peers {
    plant: Option<Peer>,
    controller: Peer,
    /// How the supervision names the driver: `plant` or `driver` (external).
    driver_name: &'static str,
    /// How long the driver has to announce itself.
    driver_timeout: Duration,
    plant_args: ProcessArgs,
    controller_args: ProcessArgs,
}

impl Peers {
    /// Spawns the plant (unless the driver is external) and the controller, found in
    /// `opts.bin_dir` or beside this executable; realtime peers pinned to `cores`.
    fn spawn(
        opts: &StackOptions,
        cores: Option<[usize; 2]>,
        domain: &RunDomain,
    ) -> Result<Peers, StackError> {
        let realtime = opts.mode == CycleMode::Realtime;
        let child = |core: Option<usize>, priority: i32| ProcessArgs {
            run: domain.run_id().to_string(),
            scenario: opts.scenario_file.clone(),
            mode: opts.mode,
            wait: opts.wait,
            core,
            fifo: realtime.then_some(priority),
            mlock: realtime,
        };
        let plant_args = child(cores.map(|c| c[0]), PLANT_PRIORITY);
        let controller_args = child(cores.map(|c| c[1]), CONTROLLER_PRIORITY);
        let bin_dir = match &opts.bin_dir {
            Some(d) => d.clone(),
            None => std::env::current_exe()
                .ok()
                .and_then(|p| p.parent().map(Path::to_path_buf))
                .unwrap_or_else(|| PathBuf::from(".")),
        };
        let (plant, driver_name, driver_timeout) = match opts.driver {
            Driver::Sim => {
                (Some(Peer::spawn("plant", &bin_dir, &plant_args, domain)?), "plant", READY_TIMEOUT)
            }
            Driver::External { timeout } => {
                note!(
                    "supervisor: waiting {timeout:?} for a driver on run {} (start it with --run {} --scenario {})",
                    domain.run_id(),
                    domain.run_id(),
                    opts.scenario_file.display()
                );
                (None, "driver", timeout)
            }
        };
        let controller = Peer::spawn("controller", &bin_dir, &controller_args, domain)?;
        Ok(Peers { plant, controller, driver_name, driver_timeout, plant_args, controller_args })
    }

    /// Waits until both are up: the driver announces its initial state (of an arm of
    /// `links` joints), the controller its readiness. Returns what each was granted, as
    /// notes.
    fn await_ready(
        &mut self,
        links: usize,
        state_in: &Subscriber<ipc::Service, JointState, ()>,
        status_in: &Subscriber<ipc::Service, ControllerStatus, ()>,
        realtime: bool,
        domain: &RunDomain,
    ) -> Result<Vec<String>, StackError> {
        let (mut plant_rt, mut controller_rt) = (None, None);
        let until = now_ns() + READY_TIMEOUT.as_nanos() as u64;
        let driver_until = now_ns() + self.driver_timeout.as_nanos() as u64;
        while plant_rt.is_none() || controller_rt.is_none() {
            while let Some(s) = state_in.receive().map_err(ipc("reading the joint state"))? {
                if s.driver_status() == Some(DriverStatus::Ready) {
                    if s.links as usize != links {
                        return Err(StackError::NotReady {
                            name: self.driver_name,
                            detail: format!("it drives {} joints; the scenario's arm has {links}", s.links),
                        });
                    }
                    plant_rt = Some(s.rt_granted);
                }
            }
            while let Some(s) = status_in.receive().map_err(ipc("reading controller status"))? {
                if s.ready == 1 {
                    controller_rt = Some(s.rt_granted);
                }
            }
            for (peer, up) in [
                (self.plant.as_mut(), plant_rt.is_some()),
                (Some(&mut self.controller), controller_rt.is_some()),
            ] {
                let Some(peer) = peer else { continue };
                let name = peer.name;
                if let Some(how) = peer.exited() {
                    return Err(StackError::NotReady { name, detail: how.to_string() });
                }
                if !up && now_ns() > until {
                    return Err(StackError::NotReady {
                        name,
                        detail: format!("no word within {READY_TIMEOUT:?}"),
                    });
                }
            }
            if self.plant.is_none() && plant_rt.is_none() && now_ns() > driver_until {
                let timeout = self.driver_timeout;
                return Err(StackError::NotReady {
                    name: "driver",
                    detail: format!(
                        "no driver published a ready state on run {} within {timeout:?}; see docs/driver-guide.md",
                        domain.run_id()
                    ),
                });
            }
            // Lockstep: the run starts this much after the later of the two is up.
            std::thread::sleep(if realtime { Duration::from_millis(1) } else { Duration::from_micros(100) });
        }
        let rt_note = |name: &str, pid: u32, req: &RtRequest, granted: u32| {
            format!("{name} (pid {pid}): {}", rt::describe(req, granted))
        };
        let mut notes = vec![match &self.plant {
            Some(p) => rt_note("plant", p.pid(), &self.plant_args.rt_request(), plant_rt.unwrap_or(0)),
            None => format!("driver: external, {}", rt::describe_granted(plant_rt.unwrap_or(0))),
        }];
        let controller = &self.controller;
        notes.push(rt_note(
            "controller",
            controller.pid(),
            &self.controller_args.rt_request(),
            controller_rt.unwrap_or(0),
        ));
        Ok(notes)
    }

    /// Gives each peer time to leave after the stop command, but the `hung` one,
    /// which will not hear it: it is killed at once.
    fn finish(&mut self, hung: Option<&str>) {
        let grace = |name: &str| if hung == Some(name) { Duration::ZERO } else { Duration::from_secs(2) };
        if let Some(p) = self.plant.as_mut() {
            p.finish(grace(p.name));
        }
        self.controller.finish(grace(self.controller.name));
    }
}
