//! `plant`: the simulated arm behind the driver contract (docs/driver-guide.md; its
//! cycle: docs/architecture.md, "One cycle").
//!
//! Per cycle k: publish the state at t_k and wake the controller; wait for the torque
//! of the same seq until the deadline; let the watchdog decide what to apply; integrate
//! one period; wait for t_(k+1) on an absolute deadline (realtime) or go on at once
//! (lockstep). How it waits is the run's wait strategy (`--wait`, `transport::wait`). Started by the supervisor, which passes the run and the scenario. When
//! the supervisor dies or hangs, the plant brakes the arm to rest and leaves.

use anyhow::{bail, Context, Result};
use arm_model::spatial_scenario::AnyScenario;
use arm_model::with_links;
use clap::Parser;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{contract, service, CommandKind, Heartbeat, JointState, JointTorque, RunCommand, RunTerms};
use plant::cycle::Pacing;
use plant::driver::{Arm, Begin, Driver, Woke};
use plant::Dynamics;
use std::time::Duration;
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::{now_ns, sleep_until_ns};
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
        AnyScenario::Planar(s) => with_links!(s.links(), N => run_n(&args, Arm::<N, _>::planar(&s)))
            .unwrap_or_else(|| bail!("{} links are not supported", s.links())),
        AnyScenario::Spatial(s) => {
            with_links!(s.joints(), N => Arm::<N, _>::spatial(&s).map_err(Into::into).and_then(|a| run_n(&args, a)))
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

/// The plant's ports on the run's services.
struct Ports {
    state_out: iceoryx2::port::publisher::Publisher<Ipc, JointState, ()>,
    wake_controller: iceoryx2::port::notifier::Notifier<Ipc>,
    torque_in: Subscriber<Ipc, JointTorque, ()>,
    commands: Subscriber<Ipc, RunCommand, ()>,
    heartbeat: Subscriber<Ipc, Heartbeat, ()>,
    wake: Listener<Ipc>,
}

impl Ports {
    fn open(domain: &RunDomain, run: &str) -> Result<Ports> {
        let node = domain.node("plant")?;
        let one_driver =
            || format!("another driver may already drive run {run} (one joint-state publisher per run)");
        Ok(Ports {
            state_out: ports::publisher(&node, domain, service::JOINT_STATE).with_context(one_driver)?,
            wake_controller: ports::notifier(&node, domain, service::CONTROLLER_WAKE)?,
            torque_in: ports::subscriber(&node, domain, service::JOINT_TORQUE)?,
            commands: ports::subscriber(&node, domain, service::COMMAND)?,
            heartbeat: ports::subscriber(&node, domain, service::HEARTBEAT)?,
            wake: ports::listener(&node, domain, service::DRIVER_WAKE)?,
        })
    }

    /// Stamps and publishes `state`, and wakes the controller.
    fn publish(&self, state: &mut JointState) -> Result<()> {
        state.published_ns = now_ns();
        self.state_out.send_copy(*state).context("publishing the joint state")?;
        self.wake_controller.notify().context("waking the controller")?;
        Ok(())
    }

    fn hear(&self, watch: &mut HeartbeatWatch) -> Result<()> {
        while let Some(hb) = self.heartbeat.receive().context("reading heartbeats")? {
            watch.heard(&hb, now_ns());
        }
        Ok(())
    }

    /// Waits until `until_ns` for the torque computed from state `seq`, polling as
    /// `plan` says (the wait strategy's window); older torques are dropped, a newer one
    /// (a controller ahead of the driver) is returned for the watchdog to reject. A stop
    /// command ends the wait too: `stopped` reads the commands that came and says
    /// whether one was a stop.
    fn wait_for_torque(
        &self,
        wake: &EventWait,
        seq: u64,
        plan: Plan,
        until_ns: u64,
        mut stopped: impl FnMut() -> Result<bool>,
    ) -> Result<Option<JointTorque>> {
        let mut found = None;
        wake.wait_for(plan, until_ns, || {
            while let Some(t) = self.torque_in.receive().context("reading torques")? {
                if t.seq >= seq {
                    found = Some(*t);
                }
            }
            Ok::<_, anyhow::Error>(stopped()? || found.is_some())
        })?;
        Ok(found)
    }
}

/// The supervisor's commands as the plant takes them: checked, the newest valid one
/// kept, the first invalid one reported.
#[derive(Default)]
struct Commands {
    check: CommandCheck,
    reported: bool,
}

impl Commands {
    fn next(&mut self, ports: &Ports) -> Result<Option<CheckedCommand>> {
        let mut last = None;
        while let Some(c) = ports.commands.receive().context("reading commands")? {
            match self.check.check(&c) {
                Ok(c) => last = Some(c),
                Err(e) if !self.reported => {
                    self.reported = true;
                    eprintln!("plant: ignoring a command: the supervisor published {e}");
                }
                Err(_) => {}
            }
        }
        Ok(last)
    }
}

fn run_n<const N: usize, A: Dynamics<N>>(args: &ProcessArgs, arm: Arm<N, A>) -> Result<()> {
    let granted = rt::apply(&args.rt_request());
    let domain = RunDomain::join(&args.run)?;
    let ports = Ports::open(&domain, &args.run)?;
    let mut parent = ParentWatch::of_this_process();
    let wake = EventWait::new(&ports.wake);
    let mut inject = Injection::from_env("plant")?;
    let mut commands = Commands::default();
    let realtime = args.mode == CycleMode::Realtime;
    let policy = Policy { mode: args.wait, lockstep: !realtime };
    let mut driver = Driver::new(arm, realtime, granted);

    // Ready: announce the initial state until the start command comes.
    loop {
        ports.publish(driver.state())?;
        ports.wake.timed_wait(|_| {}, IDLE_POLL).context("waiting for the start command")?;
        match commands.next(&ports)?.map(|c| (c.kind, c.terms)) {
            Some((CommandKind::Start, terms)) => {
                break driver.start(match inject.at(0) {
                    Some(Fault::OwnPeriod) => RunTerms { period_ns: contract::PERIOD_NS, ..terms },
                    _ => terms,
                })
            }
            Some((CommandKind::Stop, _)) => return Ok(()),
            _ => {}
        }
        if parent.gone(now_ns()) {
            bail!("the supervisor is gone before the start");
        }
    }

    let (start_ns, period_ns) = (now_ns(), driver.period_ns());
    let mut heartbeat = HeartbeatWatch::new(!realtime);
    heartbeat.arm(start_ns);
    let mut prev_start_ns = start_ns;
    // A command read while waiting for a torque, for the next cycle to act on.
    let mut carried: Option<CheckedCommand> = None;
    for k in 0u64.. {
        let due_ns = match driver.pacing() {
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
        let command = commands.next(&ports)?.or(carried.take());
        ports.hear(&mut heartbeat)?;
        let silent_ns = heartbeat.timed_out(woke_ns).then(|| heartbeat.silent_ns(woke_ns).unwrap_or(0));
        let woke = Woke { k, woke_ns, due_ns, command, parent_gone: parent.gone(woke_ns), silent_ns };
        match driver.begin(&woke) {
            Begin::Publish => {}
            Begin::Stop => return ports.publish(driver.stopped()),
            Begin::Leave(why) => bail!("{why}"),
        }
        match inject.at(k) {
            Some(Fault::SeqJump) => driver.state().seq = k + 1_000_000_000_000,
            Some(Fault::NanState) => driver.state().q[0] = f64::NAN,
            _ => {}
        }
        ports.publish(driver.state())?;

        let plan = policy.torque(driver.state().published_ns);
        let torque = ports.wait_for_torque(&wake, k, plan, driver.torque_deadline(due_ns), || {
            carried = commands.next(&ports)?.or(carried);
            Ok(carried.is_some_and(|c| c.kind == CommandKind::Stop))
        })?;
        if torque.is_none() && carried.is_some_and(|c| c.kind == CommandKind::Stop) {
            // The run is over; the controller, stopped too, will not answer (in
            // lockstep this wait would have run to its timeout).
            return ports.publish(driver.stopped());
        }
        if let Err(why) = driver.end(k, torque.as_ref(), now_ns()) {
            ports.publish(driver.state())?;
            bail!("{why}");
        }
    }
    Ok(())
}
