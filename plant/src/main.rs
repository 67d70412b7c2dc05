//! `plant`: the simulated arm behind the driver contract (docs/driver-guide.md; its
//! cycle: docs/architecture.md, "One cycle").
//!
//! Per cycle k: publish the state at t_k and wake the controller; wait for the torque
//! of the same seq until the deadline; let the watchdog decide what to apply; integrate
//! one period; wait for t_(k+1) on an absolute deadline (realtime) or go on at once
//! (lockstep). How it waits is the run's wait strategy (`--wait`, `transport::wait`). Started by the supervisor, which passes the run and the scenario. When
//! the supervisor dies or hangs, the plant brakes the arm to rest and leaves.

use anyhow::{bail, Context, Result};
use arm_model::scenario::Scenario;
use arm_model::spatial_scenario::{AnyScenario, SpatialScenario};
use arm_model::{with_links, Joints};
use clap::Parser;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    driver_fault, service, CommandKind, DriverStatus, Heartbeat, JointState, JointTorque, RunCommand,
};
use plant::cycle::{self, Orphaned, Pacing};
use plant::watchdog::Watchdog;
use plant::{ArmDynamics, Dynamics, Simulator, SpatialDynamics};
use std::time::Duration;
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::{now_ns, sleep_until_ns};
use transport::convert::to_wire;
use transport::heartbeat::{HeartbeatWatch, ParentWatch};
use transport::inject::{Fault, Injection};
use transport::validate::{CheckedCommand, CommandCheck};
use transport::wait::{self, EventWait, Plan, Policy};
use transport::{ports, rt, RunDomain};

#[derive(Parser)]
#[command(about = "Simulated arm: one implementation of the driver contract")]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

/// How often the plant, idle, looks for commands and for its parent.
const IDLE_POLL: Duration = Duration::from_millis(20);

fn main() -> std::process::ExitCode {
    // iceoryx2's own messages: errors unless IOX2_LOG_LEVEL asks for more.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match run(Cli::parse().args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("plant: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: ProcessArgs) -> Result<()> {
    let result = match AnyScenario::load(&args.scenario)? {
        AnyScenario::Planar(s) => with_links!(s.links(), N => run_n(&args, planar::<N>(&s)))
            .unwrap_or_else(|| bail!("{} links are not supported", s.links())),
        AnyScenario::Spatial(s) => {
            with_links!(s.joints(), N => spatial::<N>(&s).and_then(|p| run_n(&args, p)))
                .unwrap_or_else(|| bail!("{} joints are not supported", s.joints()))
        }
    };
    // The last one out of a run (an external driver may outlive its supervisor)
    // removes what iceoryx2 leaves of the run's domain.
    if let Ok(domain) = RunDomain::join(&args.run) {
        domain.remove_leftovers();
    }
    result
}

type Ipc = ipc::Service;

struct Ports {
    state_out: iceoryx2::port::publisher::Publisher<Ipc, JointState, ()>,
    wake_controller: iceoryx2::port::notifier::Notifier<Ipc>,
    torque_in: Subscriber<Ipc, JointTorque, ()>,
    commands: Subscriber<Ipc, RunCommand, ()>,
    heartbeat: Subscriber<Ipc, Heartbeat, ()>,
    wake: Listener<Ipc>,
}

impl Ports {
    fn publish(&self, state: &mut JointState) -> Result<()> {
        state.published_ns = now_ns();
        self.state_out.send_copy(*state).context("publishing the joint state")?;
        self.wake_controller.notify().context("waking the controller")?;
        Ok(())
    }

    /// The newest valid command, if any arrived; invalid ones are dropped (the first
    /// is reported).
    fn next_command(&self, check: &mut CommandCheck, reported: &mut bool) -> Result<Option<CheckedCommand>> {
        let mut last = None;
        while let Some(c) = self.commands.receive().context("reading commands")? {
            match check.check(&c) {
                Ok(c) => last = Some(c),
                Err(e) if !*reported => {
                    *reported = true;
                    eprintln!("plant: ignoring a command: the supervisor published {e}");
                }
                Err(_) => {}
            }
        }
        Ok(last)
    }

    /// Says the driver has stopped, in one more state, and ends the run's loop.
    fn stopped(&self, state: &mut JointState) -> Result<()> {
        state.status = DriverStatus::Stopped.wire();
        self.publish(state)
    }

    fn hear(&self, watch: &mut HeartbeatWatch) -> Result<()> {
        while let Some(hb) = self.heartbeat.receive().context("reading heartbeats")? {
            watch.heard(&hb, now_ns());
        }
        Ok(())
    }
}

/// The simulated arm of a run: its dynamics at the initial state, the watchdog's
/// limits, and whether the driver compensates gravity itself (docs/architecture.md,
/// "Spatial arms", item 5).
struct Arm<const N: usize, A> {
    sim: Simulator<N, A>,
    watchdog: Watchdog<N>,
    period_s: f64,
    compensate_gravity: bool,
}

fn planar<const N: usize>(s: &Scenario) -> Arm<N, ArmDynamics<N>> {
    Arm {
        sim: Simulator::at_rest(
            ArmDynamics::<N>::from_scenario(s),
            Joints::<N>::from_column_slice(&s.arm.theta0),
        ),
        watchdog: Watchdog::new(s.arm.torque_limit_nm, s.arm.brake_damping_nms),
        period_s: s.period_s,
        compensate_gravity: false,
    }
}

fn spatial<const N: usize>(s: &SpatialScenario) -> Result<Arm<N, SpatialDynamics<N>>> {
    let friction: [f64; N] =
        s.arm.friction_nms.clone().try_into().map_err(|_| anyhow::anyhow!("arm.friction_nms"))?;
    let dynamics = SpatialDynamics::<N>::from_urdf(&s.model, friction, s.gravity())
        .context("the URDF's chain does not match its joint count")?;
    Ok(Arm {
        sim: Simulator::at_rest(dynamics, s.theta0::<N>()),
        watchdog: Watchdog::per_joint(s.torque_limits::<N>(), s.arm.brake_damping_nms),
        period_s: s.period_s,
        compensate_gravity: s.arm.gravity_compensation,
    })
}

fn run_n<const N: usize, A: Dynamics<N>>(args: &ProcessArgs, arm: Arm<N, A>) -> Result<()> {
    let granted = rt::apply(&args.rt_request());
    let domain = RunDomain::join(&args.run)?;
    let node = domain.node("plant")?;
    let ports = Ports {
        state_out: ports::publisher::<JointState>(&node, &domain, service::JOINT_STATE).with_context(
            || {
                format!(
                    "another driver may already drive run {} (one joint-state publisher per run)",
                    args.run
                )
            },
        )?,
        wake_controller: ports::notifier(&node, &domain, service::CONTROLLER_WAKE)?,
        torque_in: ports::subscriber::<JointTorque>(&node, &domain, service::JOINT_TORQUE, 4)?,
        commands: ports::subscriber::<RunCommand>(&node, &domain, service::COMMAND, ports::COMMAND_BUFFER)?,
        heartbeat: ports::subscriber::<Heartbeat>(
            &node,
            &domain,
            service::HEARTBEAT,
            ports::HEARTBEAT_BUFFER,
        )?,
        wake: ports::listener(&node, &domain, service::DRIVER_WAKE)?,
    };
    let mut parent = ParentWatch::of_this_process();
    let wake = EventWait::new(&ports.wake);
    let mut inject = Injection::from_env("plant")?;
    let mut command_check = CommandCheck::default();
    let mut reported_bad_command = false;

    let Arm { mut sim, watchdog, period_s, compensate_gravity } = arm;
    let period_ns = (period_s * 1e9).round() as u64;
    let realtime = args.mode == CycleMode::Realtime;
    let mut watchdog = watchdog.in_lockstep(!realtime);
    let policy = Policy { mode: args.wait, lockstep: !realtime };
    let mut state = JointState { links: N as u32, rt_granted: granted, ..Default::default() };

    // Ready: announce the initial state until the start command comes.
    state.q = to_wire(&sim.q);
    state.status = DriverStatus::Ready.wire();
    loop {
        ports.publish(&mut state)?;
        ports.wake.timed_wait(|_| {}, IDLE_POLL).context("waiting for the start command")?;
        match ports
            .next_command(&mut command_check, &mut reported_bad_command)?
            .map(|c| (c.kind, c.max_missed))
        {
            Some((CommandKind::Start, max_missed)) => {
                watchdog.start(max_missed);
                break;
            }
            Some((CommandKind::Stop, _)) => return Ok(()),
            _ => {}
        }
        if parent.gone(now_ns()) {
            bail!("the supervisor is gone before the start");
        }
    }

    let start_ns = now_ns();
    let mut heartbeat = HeartbeatWatch::new(!realtime);
    heartbeat.arm(start_ns);
    let mut orphaned: Option<(Orphaned, u64)> = None;
    let mut prev_start_ns = start_ns;
    let mut prev_rtt_ns = 0;
    let mut prev_compute_ns = 0;
    let mut applied = Joints::<N>::zeros();
    let mut overruns = 0u64;
    // A command read while waiting for a torque, for the next cycle to act on.
    let mut carried: Option<CheckedCommand> = None;
    for k in 0u64.. {
        let due_ns = match cycle::pacing(realtime, watchdog.is_safe_stopped(), cycle::at_rest(&sim.qd)) {
            Pacing::Schedule => {
                let due_ns = start_ns + k * period_ns;
                wait::wake_at(policy.plant_sleep_until(due_ns), due_ns);
                due_ns
            }
            Pacing::Idle => {
                sleep_until_ns(prev_start_ns + period_ns);
                prev_start_ns + period_ns
            }
            Pacing::AtOnce => 0,
        };
        inject.stall(k);
        let woke_ns = now_ns();
        prev_start_ns = woke_ns;
        overruns += u64::from(cycle::is_overrun(realtime, woke_ns, due_ns, period_ns));

        match ports.next_command(&mut command_check, &mut reported_bad_command)?.or(carried.take()) {
            Some(c) if c.kind == CommandKind::Stop => return ports.stopped(&mut state),
            Some(c) if c.kind == CommandKind::Start && watchdog.is_safe_stopped() && orphaned.is_none() => {
                watchdog.start(c.max_missed)
            }
            _ => {}
        }
        ports.hear(&mut heartbeat)?;
        if orphaned.is_none() {
            let why = if parent.gone(woke_ns) {
                Some(Orphaned::ParentGone)
            } else if heartbeat.timed_out(woke_ns) {
                Some(Orphaned::Silent { silent_ms: heartbeat.silent_ns(woke_ns).unwrap_or(0) / 1_000_000 })
            } else {
                None
            };
            if let Some(why) = why {
                // Nobody will stop us, nor record what follows: brake, then leave.
                watchdog.stop(driver_fault::SUPERVISOR_TIMEOUT);
                orphaned = Some((why, k));
            }
        }
        if let Some((why, since)) = &orphaned {
            let braked_s = (k - since) as f64 * period_s;
            if cycle::orphan_may_leave(cycle::at_rest(&sim.qd), braked_s) {
                bail!("{why}: braked the arm to rest in {braked_s:.3} s; stopping");
            }
        }

        state.seq = k;
        state.sim_time_s = k as f64 * period_s;
        state.due_ns = if realtime { due_ns } else { 0 };
        state.q = to_wire(&sim.q);
        state.qd = to_wire(&sim.qd);
        state.tau_applied = to_wire(&applied);
        state.prev_rtt_ns = prev_rtt_ns;
        state.prev_compute_ns = prev_compute_ns;
        state.wake_lateness_ns = if realtime { woke_ns.saturating_sub(due_ns) } else { 0 };
        state.deadline_misses = watchdog.deadline_misses;
        state.overruns = overruns;
        state.status = watchdog.status().wire();
        state.faults = watchdog.faults;
        match inject.at(k) {
            Some(Fault::SeqJump) => state.seq = k + 1_000_000_000_000,
            Some(Fault::NanState) => state.q[0] = f64::NAN,
            _ => {}
        }
        ports.publish(&mut state)?;

        let safe_stopped = watchdog.is_safe_stopped();
        let until_ns = cycle::torque_deadline(realtime, safe_stopped, due_ns, state.published_ns, period_ns);
        let plan = policy.torque(state.published_ns);
        let torque = wait_for_torque(&ports, &wake, k, plan, until_ns, || {
            if let Some(c) = ports.next_command(&mut command_check, &mut reported_bad_command)? {
                carried = Some(c);
            }
            Ok(carried.is_some_and(|c| c.kind == CommandKind::Stop))
        })?;
        if torque.is_none() && carried.is_some_and(|c| c.kind == CommandKind::Stop) {
            // The run is over; the controller, stopped too, will not answer (in
            // lockstep this wait would have run to its 2 s timeout).
            return ports.stopped(&mut state);
        }
        let held_ns = now_ns();
        let decision = watchdog.decide(cycle::incoming::<N>(torque.as_ref(), k, held_ns), &sim.qd);
        prev_rtt_ns = torque.map_or(0, |_| held_ns - state.published_ns);
        prev_compute_ns = torque.map_or(0, |t| t.published_ns.saturating_sub(t.received_ns));
        applied = decision.tau;
        if let Err(fault) = sim.try_step(&sim.driven(&applied, compensate_gravity), period_s) {
            // The arm cannot be simulated on: say so in one more state, then leave.
            watchdog.stop(driver_fault::DYNAMICS);
            state.seq = k + 1;
            state.sim_time_s = (k + 1) as f64 * period_s;
            state.status = watchdog.status().wire();
            state.faults = watchdog.faults;
            ports.publish(&mut state)?;
            bail!("cycle {k}: the dynamics failed: {fault}");
        }
    }
    Ok(())
}

/// Waits until `until_ns` for the torque computed from state `seq`, polling as `plan`
/// says (the wait strategy's window); older torques are dropped, a newer one
/// (a controller ahead of the driver) is returned for the watchdog to reject. A stop
/// command ends the wait too: `stopped` reads the commands that came and says whether
/// one was a stop.
fn wait_for_torque(
    ports: &Ports,
    wake: &EventWait,
    seq: u64,
    plan: Plan,
    until_ns: u64,
    mut stopped: impl FnMut() -> Result<bool>,
) -> Result<Option<JointTorque>> {
    let mut found = None;
    wake.wait_for(plan, until_ns, || {
        while let Some(t) = ports.torque_in.receive().context("reading torques")? {
            if t.seq >= seq {
                found = Some(*t);
            }
        }
        Ok::<_, anyhow::Error>(stopped()? || found.is_some())
    })?;
    Ok(found)
}
