//! `plant`: the simulated arm behind the driver contract (docs/driver-guide.md; its
//! cycle: docs/architecture.md, "One cycle").
//!
//! Per cycle k: publish the state at t_k and wake the controller; wait for the torque
//! of the same seq until the deadline; let the watchdog decide what to apply; integrate
//! one period; wait for t_(k+1) on an absolute deadline (realtime) or go on at once
//! (lockstep). How it waits is the run's wait strategy (`--wait`, `transport::wait`).
//! Started by the supervisor, which passes the run and the scenario. When the
//! supervisor dies or hangs, the plant brakes the arm to rest and leaves. The cycle's
//! decisions are `plant::driver`'s; this is the loop over them and the ports.

mod ports;

use anyhow::{bail, Result};
use arm_model::spatial_scenario::AnyScenario;
use arm_model::with_links;
use clap::Parser;
use ipc_types::{contract, CommandKind, RunTerms};
use plant::driver::{Arm, Begin, Driver, Woke};
use plant::Dynamics;
use ports::{Commands, Pacer, Ports};
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::heartbeat::{HeartbeatWatch, ParentWatch};
use transport::inject::{Fault, Injection};
use transport::validate::CheckedCommand;
use transport::wait::{EventWait, Policy};
use transport::{rt, RunDomain};

#[derive(Parser)]
#[command(about = "Simulated arm: one implementation of the driver contract")]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

fn main() -> std::process::ExitCode {
    transport::args::process_main("plant", Cli::parse().args, run)
}

/// Runs the scenario the arguments name, of either kind of arm.
fn run(args: &ProcessArgs) -> Result<()> {
    match AnyScenario::load(&args.scenario)? {
        AnyScenario::Planar(s) => with_links!(s.links(), N => run_n(args, Arm::<N, _>::planar(&s)))
            .unwrap_or_else(|| bail!("{} links are not supported", s.links())),
        AnyScenario::Spatial(s) => {
            with_links!(s.joints(), N => Arm::<N, _>::spatial(&s).map_err(Into::into).and_then(|a| run_n(args, a)))
                .unwrap_or_else(|| bail!("{} joints are not supported", s.joints()))
        }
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
    let mut driver = Driver::new(arm, realtime, granted);

    // Ready: announce the initial state until the start command comes.
    let Some(terms) = ports.await_start(&mut commands, &mut parent, driver.state())? else { return Ok(()) };
    driver.start(match inject.at(0) {
        Some(Fault::OwnPeriod) => RunTerms { period_ns: contract::PERIOD_NS, ..terms },
        _ => terms,
    });

    let policy = Policy { mode: args.wait, lockstep: !realtime };
    let mut pacer = Pacer::start(driver.period_ns(), policy);
    let mut heartbeat = HeartbeatWatch::new(!realtime);
    heartbeat.arm(pacer.start_ns());
    // A command read while waiting for a torque, for the next cycle to act on.
    let mut carried: Option<CheckedCommand> = None;
    for k in 0u64.. {
        let due_ns = pacer.wait(k, driver.pacing());
        inject.stall(k);
        let woke_ns = now_ns();
        pacer.woke(woke_ns);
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
