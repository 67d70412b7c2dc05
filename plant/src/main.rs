//! `plant`: the simulated arm behind the driver contract (SPEC sections 3 and 8).
//!
//! Per cycle k: publish the state at t_k and wake the controller; wait for the torque
//! of the same seq until the deadline; let the watchdog decide what to apply; integrate
//! one period; sleep to t_(k+1) on an absolute deadline (realtime) or go on at once
//! (lockstep). Started by the supervisor, which passes the run and the scenario.

use anyhow::{bail, Context, Result};
use arm_model::scenario::Scenario;
use arm_model::{with_links, Joints};
use clap::Parser;
use iceoryx2::prelude::*;
use ipc_types::{service, CommandKind, DriverStatus, JointState, JointTorque, RunCommand};
use plant::watchdog::{Incoming, Watchdog};
use plant::{ArmDynamics, Simulator};
use std::time::Duration;
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::{now_ns, sleep_until_ns};
use transport::convert::to_wire;
use transport::{ports, rt, RunDomain};

#[derive(Parser)]
#[command(about = "Simulated arm: one implementation of the driver contract")]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

/// Time the plant keeps for itself at the end of a realtime cycle: integrating and
/// publishing must fit before t_(k+1).
const STEP_BUDGET_NS: u64 = 100_000;
/// In lockstep a torque may take this long before it counts as missing.
const LOCKSTEP_TIMEOUT: Duration = Duration::from_millis(250);
/// In lockstep, how long the plant polls for its torque before it sleeps.
const LOCKSTEP_SPIN_NS: u64 = 50_000;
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
    let scenario = Scenario::load(&args.scenario)?;
    with_links!(scenario.links(), N => run_n::<N>(&args, &scenario))
        .unwrap_or_else(|| bail!("{} links are not supported", scenario.links()))
}

fn run_n<const N: usize>(args: &ProcessArgs, scenario: &Scenario) -> Result<()> {
    let granted = rt::apply(&args.rt_request());
    let domain = RunDomain::join(&args.run)?;
    let node = domain.node("plant")?;
    let state_out = ports::publisher::<JointState>(&node, &domain, service::JOINT_STATE)?;
    let wake_controller = ports::notifier(&node, &domain, service::CONTROLLER_WAKE)?;
    let torque_in = ports::subscriber::<JointTorque>(&node, &domain, service::JOINT_TORQUE, 4)?;
    let commands = ports::subscriber::<RunCommand>(&node, &domain, service::COMMAND, ports::COMMAND_BUFFER)?;
    let wake = ports::listener(&node, &domain, service::DRIVER_WAKE)?;
    let parent = std::os::unix::process::parent_id();

    let mut sim = Simulator::at_rest(
        ArmDynamics::<N>::from_scenario(scenario),
        Joints::<N>::from_column_slice(&scenario.arm.theta0),
    );
    let mut watchdog = Watchdog::<N>::new(scenario.arm.torque_limit_nm, scenario.arm.brake_damping_nms);
    let period_s = scenario.period_s;
    let period_ns = (period_s * 1e9).round() as u64;
    let mut state = JointState { links: N as u32, rt_granted: granted, ..Default::default() };

    // Ready: announce the initial state until the start command comes.
    let publish = |state: &mut JointState| -> Result<()> {
        state.published_ns = now_ns();
        state_out.send_copy(*state).context("publishing the joint state")?;
        wake_controller.notify().context("waking the controller")?;
        Ok(())
    };
    state.q = to_wire(&sim.q);
    state.status = DriverStatus::Ready.wire();
    loop {
        publish(&mut state)?;
        wake.timed_wait(|_| {}, IDLE_POLL).context("waiting for the start command")?;
        match next_command(&commands)? {
            Some(CommandKind::Start) => break,
            Some(CommandKind::Stop) => return Ok(()),
            _ => {}
        }
        if std::os::unix::process::parent_id() != parent {
            bail!("the supervisor is gone before the start");
        }
    }

    let start_ns = now_ns();
    let mut prev_rtt_ns = 0;
    let mut prev_compute_ns = 0;
    let mut applied = Joints::<N>::zeros();
    for k in 0u64.. {
        let realtime = args.mode == CycleMode::Realtime || watchdog.is_safe_stopped();
        let due_ns = if realtime { start_ns + k * period_ns } else { 0 };
        if realtime {
            sleep_until_ns(due_ns);
        }
        let woke_ns = now_ns();

        match next_command(&commands)? {
            Some(CommandKind::Stop) => {
                state.status = DriverStatus::Stopped.wire();
                publish(&mut state)?;
                return Ok(());
            }
            Some(CommandKind::Start) if watchdog.is_safe_stopped() => watchdog.restart(),
            _ => {}
        }
        if std::os::unix::process::parent_id() != parent {
            // No supervisor: nobody will stop us. Brake and leave.
            bail!("the supervisor is gone; stopping");
        }

        state.seq = k;
        state.sim_time_s = k as f64 * period_s;
        state.due_ns = due_ns;
        state.q = to_wire(&sim.q);
        state.qd = to_wire(&sim.qd);
        state.tau_applied = to_wire(&applied);
        state.prev_rtt_ns = prev_rtt_ns;
        state.prev_compute_ns = prev_compute_ns;
        state.wake_lateness_ns = if realtime { woke_ns.saturating_sub(due_ns) } else { 0 };
        state.deadline_misses = watchdog.deadline_misses;
        state.status = watchdog.status().wire();
        state.faults = watchdog.faults;
        publish(&mut state)?;

        let until_ns = if watchdog.is_safe_stopped() {
            // Braking needs no controller: take a torque only if one is already there.
            now_ns()
        } else if realtime {
            // The controller's budget runs from when it got the state: after a stall of
            // the driver itself, catching up must not turn into instant misses.
            due_ns.max(state.published_ns) + period_ns - STEP_BUDGET_NS
        } else {
            now_ns() + LOCKSTEP_TIMEOUT.as_nanos() as u64
        };
        let spin_ns = if realtime { 0 } else { LOCKSTEP_SPIN_NS };
        let torque = wait_for_torque(&torque_in, &wake, k, until_ns, spin_ns)?;
        let held_ns = now_ns();
        let incoming = match &torque {
            Some(t) if t.links as usize == N => Incoming::Torque(&t.tau[..N]),
            Some(t) => Incoming::Torque(&t.tau[..(t.links as usize).min(t.tau.len())]),
            None => Incoming::Missing,
        };
        let decision = watchdog.decide(incoming, &sim.qd);
        prev_rtt_ns = torque.map_or(0, |_| held_ns - state.published_ns);
        prev_compute_ns = torque.map_or(0, |t| t.published_ns.saturating_sub(t.received_ns));
        applied = decision.tau;
        sim.step(&applied, period_s);
    }
    Ok(())
}

/// The newest command, if any arrived.
fn next_command(
    commands: &iceoryx2::port::subscriber::Subscriber<ipc::Service, RunCommand, ()>,
) -> Result<Option<CommandKind>> {
    let mut last = None;
    while let Some(c) = commands.receive().context("reading commands")? {
        last = c.kind();
    }
    Ok(last)
}

/// Waits until `until_ns` for the torque computed from state `seq`; older torques
/// are dropped. For the first `spin_ns` it polls instead of sleeping: in lockstep the
/// answer is usually microseconds away, and a wake-up across cores costs more.
fn wait_for_torque(
    torque_in: &iceoryx2::port::subscriber::Subscriber<ipc::Service, JointTorque, ()>,
    wake: &iceoryx2::port::listener::Listener<ipc::Service>,
    seq: u64,
    until_ns: u64,
    spin_ns: u64,
) -> Result<Option<JointTorque>> {
    let spin_until = now_ns() + spin_ns;
    loop {
        let mut found = None;
        while let Some(t) = torque_in.receive().context("reading torques")? {
            if t.seq == seq {
                found = Some(*t);
            }
        }
        if found.is_some() {
            return Ok(found);
        }
        let now = now_ns();
        if now >= until_ns {
            return Ok(None);
        }
        if now < spin_until {
            std::hint::spin_loop();
            continue;
        }
        wake.timed_wait(|_| {}, Duration::from_nanos(until_ns - now)).context("waiting for the torque")?;
    }
}
