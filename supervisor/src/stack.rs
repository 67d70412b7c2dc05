//! `--mode realtime` and `--mode lockstep`: the three-process stack over iceoryx2.
//!
//! The supervisor spawns the plant and the controller (found beside its own
//! executable), waits until both are up, publishes the obstacle sets ahead of the
//! plant, starts the run, and then, off the critical path, drains the joint states:
//! it records every cycle, enforces c <= r on its own, watches its peers, and ends the
//! run safely when the scenario is done, aborted, interrupted, or a peer fails.

use crate::latency::LatencyRecorder;
use crate::record::{run_is_over, RecordTo, Recorded, Recorder};
use crate::results::{Outcome, WriteError};
use crate::safety::AbortReason;
use crate::signals::Interrupt;
use arm_model::obstacle::ObstacleList;
use arm_model::scenario::Scenario;
use arm_model::with_links;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::prelude::*;
use ipc_types::{
    driver_fault, service, CommandKind, ControllerStatus, DriverStatus, JointState, ObstacleSet, Reason,
    RunCommand,
};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::convert::{joints, set_to_wire};
use transport::rt::{self, RtRequest};
use transport::{ports, RunDomain};

/// How long the plant and the controller get to come up.
const READY_TIMEOUT: Duration = Duration::from_secs(10);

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
}

/// What a three-process run produced.
#[derive(Debug)]
pub struct StackRun {
    pub outcome: Outcome,
    /// The summary's numbers; the rows are in `trajectory.csv`.
    pub recorded: Recorded,
    pub latency: LatencyRecorder,
    /// What each process asked for and was granted, and other things worth saying.
    pub notes: Vec<String>,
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
}

fn ipc<E: core::fmt::Debug>(what: &str) -> impl Fn(E) -> StackError + '_ {
    move |e| StackError::Ipc(format!("{what}: {e:?}"))
}

pub fn run(scenario: &Scenario, opts: &StackOptions) -> Result<StackRun, StackError> {
    // Whatever earlier runs left behind (killed processes, a killed supervisor) goes first.
    transport::domain::clean_stale_runs();
    let domain = match &opts.run_id {
        Some(id) => RunDomain::join(id)?,
        None => RunDomain::new_unique(),
    };
    let result = with_links!(scenario.links(), N => run_n::<N>(scenario, opts, &domain))
        .unwrap_or(Err(StackError::Links(scenario.links())));
    domain.remove_leftovers();
    result
}

/// A spawned peer, killed if the supervisor leaves before it does.
struct Peer {
    name: &'static str,
    child: Child,
    exit: Option<String>,
}

impl Peer {
    fn spawn(name: &'static str, dir: &Path, args: &ProcessArgs) -> Result<Peer, StackError> {
        let path = dir.join(name);
        let child = Command::new(&path)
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
        while self.exited().is_none() && now_ns() < until {
            std::thread::sleep(Duration::from_millis(2));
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
}

impl Commands {
    fn send(&mut self, command: CommandKind, reason: Reason) -> Result<(), StackError> {
        self.seq += 1;
        let c = RunCommand::new(self.seq, now_ns(), command, reason);
        self.out.send_copy(c).map_err(ipc("sending a command"))?;
        // A peer that is gone cannot be woken; that is not an error here.
        let _ = self.wake_driver.notify();
        let _ = self.wake_controller.notify();
        Ok(())
    }
}

/// Who is to blame for a driver's safe stop at state `seq`: if the controller had
/// answered the cycles before it, the torques were there and the driver fell behind.
fn safe_stop_reason(controller_answered: Option<u64>, seq: u64, driver: &'static str) -> AbortReason {
    let missed = u64::from(plant::watchdog::HOLD_CYCLES) + 1;
    if controller_answered.is_some_and(|a| a + 1 >= seq) {
        let detail =
            format!("missed {missed} deadlines in a row although the controller answered each state; it made a safe stop");
        AbortReason::PeerHung { peer: driver, detail }
    } else {
        let detail = format!("no valid torque for {missed} cycles; the driver made a safe stop");
        AbortReason::PeerHung { peer: "controller", detail }
    }
}

/// Publishes the obstacle set of every cycle, in order, up to a cycle.
struct ObstacleSets {
    out: Publisher<ipc::Service, ObstacleSet, ()>,
    wake: Notifier<ipc::Service>,
    next: u64,
}

impl ObstacleSets {
    fn publish_until(
        &mut self,
        upto: u64,
        scenario: &Scenario,
        scratch: &mut ObstacleList,
    ) -> Result<(), StackError> {
        let before = self.next;
        while self.next <= upto {
            let t = self.next as f64 * scenario.period_s;
            scenario.obstacles_at(t, scratch);
            self.out.send_copy(set_to_wire(self.next, t, scratch)).map_err(ipc("publishing obstacles"))?;
            self.next += 1;
        }
        if self.next != before {
            let _ = self.wake.notify();
        }
        Ok(())
    }
}

fn run_n<const N: usize>(
    scenario: &Scenario,
    opts: &StackOptions,
    domain: &RunDomain,
) -> Result<StackRun, StackError> {
    let node = domain.node("supervisor")?;
    let state_in =
        ports::subscriber::<JointState>(&node, domain, service::JOINT_STATE, ports::RECORD_BUFFER)?;
    let status_in = ports::subscriber::<ControllerStatus>(
        &node,
        domain,
        service::CONTROLLER_STATUS,
        ports::RECORD_BUFFER,
    )?;
    let obstacles_out = ports::publisher::<ObstacleSet>(&node, domain, service::OBSTACLES)?;
    let mut commands = Commands {
        out: ports::publisher::<RunCommand>(&node, domain, service::COMMAND)?,
        wake_driver: ports::notifier(&node, domain, service::DRIVER_WAKE)?,
        wake_controller: ports::notifier(&node, domain, service::CONTROLLER_WAKE)?,
        seq: 0,
    };

    let realtime = opts.mode == CycleMode::Realtime;
    let cores = opts.cores.or(realtime.then_some([0, 1]));
    let child = |core: Option<usize>, priority: i32| ProcessArgs {
        run: domain.run_id().to_string(),
        scenario: opts.scenario_file.clone(),
        mode: opts.mode,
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
    let mut notes = Vec::new();
    let (mut plant, driver_name, driver_timeout) = match opts.driver {
        Driver::Sim => (Some(Peer::spawn("plant", &bin_dir, &plant_args)?), "plant", READY_TIMEOUT),
        Driver::External { timeout } => {
            eprintln!(
                "supervisor: waiting {timeout:?} for a driver on run {} (start it with --run {} --scenario {})",
                domain.run_id(),
                domain.run_id(),
                opts.scenario_file.display()
            );
            (None, "driver", timeout)
        }
    };
    let mut controller = Peer::spawn("controller", &bin_dir, &controller_args)?;

    // Both up: the driver announces its initial state, the controller its readiness.
    let (mut plant_rt, mut controller_rt) = (None, None);
    let until = now_ns() + READY_TIMEOUT.as_nanos() as u64;
    let driver_until = now_ns() + driver_timeout.as_nanos() as u64;
    while plant_rt.is_none() || controller_rt.is_none() {
        while let Some(s) = state_in.receive().map_err(ipc("reading the joint state"))? {
            if s.driver_status() == Some(DriverStatus::Ready) {
                if s.links as usize != N {
                    return Err(StackError::NotReady {
                        name: driver_name,
                        detail: format!("it drives {} joints; the scenario's arm has {N}", s.links),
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
        for (peer, up) in
            [(plant.as_mut(), plant_rt.is_some()), (Some(&mut controller), controller_rt.is_some())]
        {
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
        if plant.is_none() && plant_rt.is_none() && now_ns() > driver_until {
            return Err(StackError::NotReady {
                name: "driver",
                detail: format!(
                    "no driver published a ready state on run {} within {driver_timeout:?}; see docs/driver-guide.md",
                    domain.run_id()
                ),
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    let rt_note = |name: &str, pid: u32, req: &RtRequest, granted: u32| {
        format!("{name} (pid {pid}): {}", rt::describe(req, granted))
    };
    match &plant {
        Some(p) => notes.push(rt_note("plant", p.pid(), &plant_args.rt_request(), plant_rt.unwrap_or(0))),
        None => notes.push(format!("driver: external, {}", rt::describe_granted(plant_rt.unwrap_or(0)))),
    }
    notes.push(rt_note(
        "controller",
        controller.pid(),
        &controller_args.rt_request(),
        controller_rt.unwrap_or(0),
    ));

    // The obstacle sets run ahead of the plant: far in lockstep (the controller waits
    // for the exact set of each cycle), a cycle or two in realtime (it extrapolates).
    let window: u64 = if realtime { 2 } else { 192 };
    let mut obstacles = ObstacleList::new();
    let mut sets = ObstacleSets {
        out: obstacles_out,
        wake: ports::notifier(&node, domain, service::CONTROLLER_WAKE)?,
        next: 0,
    };
    sets.publish_until(window, scenario, &mut obstacles)?;
    commands.send(CommandKind::Start, Reason::None)?;
    let started_ns = now_ns();

    let planned = scenario.cycles();
    let period_ns = (scenario.period_s * 1e9).round() as u64;
    let mut recorder = Recorder::<N>::new(scenario, &opts.record)?;
    let mut latency = LatencyRecorder::default();
    let mut abort: Option<(AbortReason, f64)> = None;
    let mut prev: Option<JointState> = None;
    let mut latest_active = 0u32;
    // The state seq of the controller's latest torque.
    let mut controller_answered: Option<u64> = None;
    let mut lost_rows = 0u64;
    let mut deadline_misses = 0u64;
    let mut last_state_ns = now_ns();
    let hang_ns: u64 = if realtime { 200_000_000 } else { 1_500_000_000 };
    let poll = if realtime { Duration::from_micros(1000) } else { Duration::from_micros(100) };
    let mut next_progress_ns = now_ns();
    let mut plant_gone = false;

    loop {
        std::thread::sleep(poll);
        let now = now_ns();
        let t_latest = prev.map_or(0.0, |p| p.sim_time_s);
        let fault =
            |abort: &mut Option<(AbortReason, f64)>, reason: AbortReason| match (abort.as_mut(), reason) {
                (None, reason) => *abort = Some((reason, t_latest)),
                // A peer seen to stop answering and then found dead: say it died, keep the time.
                (
                    Some((AbortReason::PeerHung { peer, .. }, _)),
                    AbortReason::PeerDied { peer: dead, detail },
                ) if *peer == dead => {
                    abort.as_mut().expect("matched Some").0 = AbortReason::PeerDied { peer: dead, detail };
                }
                _ => {}
            };

        if let Some(how) = controller.exited() {
            let detail = how.to_string();
            fault(&mut abort, AbortReason::PeerDied { peer: "controller", detail });
        }
        if let Some(how) = plant.as_mut().and_then(|p| p.exited()) {
            let detail = how.to_string();
            fault(&mut abort, AbortReason::PeerDied { peer: "plant", detail });
            plant_gone = true;
        }
        if let Some(signal) = opts.interrupt.raised() {
            fault(&mut abort, AbortReason::Interrupted(signal));
        }

        while let Some(s) = status_in.receive().map_err(ipc("reading controller status"))? {
            latest_active = s.active;
            // The readiness announcement carries no torque: seq 0 and no compute time.
            if s.seq > 0 || s.compute_ns > 0 {
                controller_answered = Some(controller_answered.map_or(s.seq, |a| a.max(s.seq)));
            }
        }
        while let Some(s) = state_in.receive().map_err(ipc("reading the joint state"))? {
            let s = *s;
            if !s.driver_status().is_some_and(DriverStatus::is_cycling) {
                continue;
            }
            last_state_ns = now;
            deadline_misses = s.deadline_misses;
            if s.seq > 0 && s.prev_rtt_ns > 0 {
                if realtime {
                    latency.rtt.record_periodic(s.prev_rtt_ns, period_ns);
                } else {
                    latency.rtt.record(s.prev_rtt_ns);
                }
                latency.compute.record(s.prev_compute_ns);
            }
            if realtime {
                // Measured against the absolute schedule: every cycle a stall delayed
                // wakes late by its own amount and is recorded as such.
                latency.wake_lateness.record(s.wake_lateness_ns);
            }
            if s.driver_status() == Some(DriverStatus::SafeStop)
                && s.faults & driver_fault::CONTROLLER_TIMEOUT != 0
                && abort.is_none()
            {
                let reason = safe_stop_reason(controller_answered, s.seq, driver_name);
                abort = Some((reason, s.sim_time_s));
            }
            let qd_max = prev.map_or(0.0, |p| joints::<N>(&p.qd).amax());
            let rows = recorder.rows();
            if run_is_over(rows, planned, t_latest, abort.as_ref().map(|a| a.1), qd_max) {
                break;
            }
            // Row k is complete when state k+1 brings the torque applied after k.
            match prev {
                Some(p) if s.seq == p.seq + 1 => {
                    let q = joints::<N>(&p.q);
                    let qd = joints::<N>(&p.qd);
                    scenario.obstacles_at(p.sim_time_s, &mut obstacles);
                    let seen = recorder.observe(&q, &qd, &obstacles);
                    if seen.over_redundancy && abort.is_none() {
                        abort = Some((
                            AbortReason::TooManyConstraints {
                                active: seen.active,
                                redundancy: scenario.redundancy(),
                            },
                            p.sim_time_s,
                        ));
                        commands.send(CommandKind::Abort, Reason::TooManyConstraints)?;
                    }
                    let tracking = abort.is_none();
                    recorder.push(p.sim_time_s, &q, &qd, &joints::<N>(&s.tau_applied), &seen, tracking);
                }
                Some(p) if s.seq > p.seq + 1 => lost_rows += s.seq - p.seq - 1,
                _ => {}
            }
            prev = Some(s);
        }
        if let Some(p) = prev {
            sets.publish_until(p.seq + window, scenario, &mut obstacles)?;
        }

        let driver_alive = plant.as_mut().is_none_or(|p| p.exited().is_none());
        if !plant_gone && driver_alive && now.saturating_sub(last_state_ns) > hang_ns {
            let detail = format!("no joint state for {} ms", (now - last_state_ns) / 1_000_000);
            fault(&mut abort, AbortReason::PeerHung { peer: driver_name, detail });
            plant_gone = true;
        }
        if matches!(
            abort,
            Some((
                AbortReason::PeerDied { .. } | AbortReason::PeerHung { .. } | AbortReason::Interrupted(_),
                _
            ))
        ) {
            // Make sure the controller brakes, if it still can.
            if controller.exited().is_none() {
                let _ = commands.send(CommandKind::Abort, Reason::PeerFault);
            }
        }

        if opts.progress && now >= next_progress_ns {
            next_progress_ns = now + 250_000_000;
            let rtt = latency.rtt.percentiles();
            eprint!(
                "\r{}: t = {:6.2} s / {:.2} s  active = {}  rtt p99 = {:.0} us  misses = {}   ",
                scenario.name,
                prev.map_or(0.0, |p| p.sim_time_s),
                scenario.duration_s,
                latest_active,
                rtt.p99,
                deadline_misses
            );
        }

        let qd_max = prev.map_or(0.0, |p| joints::<N>(&p.qd).amax());
        let rows = recorder.rows();
        if plant_gone || run_is_over(rows, planned, t_latest, abort.as_ref().map(|a| a.1), qd_max) {
            break;
        }
    }
    if opts.progress {
        eprintln!();
    }
    let wall_s = (now_ns() - started_ns) as f64 / 1e9;
    let rows = recorder.rows();
    notes.push(format!(
        "{rows} cycles in {:.1} ms of wall time: {:.0}x real time",
        wall_s * 1e3,
        rows as f64 * scenario.period_s / wall_s
    ));

    let _ =
        commands.send(CommandKind::Stop, if abort.is_some() { Reason::PeerFault } else { Reason::Completed });
    if let Some(p) = plant.as_mut() {
        p.finish(Duration::from_secs(2));
    }
    controller.finish(Duration::from_secs(2));
    if lost_rows > 0 {
        notes.push(format!("{lost_rows} cycles were not recorded (the supervisor fell behind)"));
    }
    let outcome = Outcome {
        scenario: scenario.name.clone(),
        mode: opts.mode.as_str().into(),
        driver: if plant.is_some() { "sim" } else { "external" }.into(),
        redundancy: scenario.redundancy(),
        planned_cycles: planned,
        abort,
        deadline_misses,
        latency: Some(latency.summary()),
        run_id: Some(domain.run_id().to_string()),
    };
    Ok(StackRun { outcome, recorded: recorder.finish(), latency, notes })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_safe_stop_is_blamed_on_whoever_was_late() {
        // The controller's last torque was for seq 95: it stopped answering.
        assert!(matches!(
            safe_stop_reason(Some(95), 100, "plant"),
            AbortReason::PeerHung { peer: "controller", .. }
        ));
        assert!(matches!(
            safe_stop_reason(None, 100, "plant"),
            AbortReason::PeerHung { peer: "controller", .. }
        ));
        // It had answered up to the state before the stop: the driver fell behind.
        let r = safe_stop_reason(Some(99), 100, "driver");
        assert!(matches!(r, AbortReason::PeerHung { peer: "driver", .. }));
        assert!(r.to_string().contains("although the controller answered"));
    }
}
