//! `controller`: per cycle, the newest joint state and obstacle set in, the torque out,
//! status to the supervisor. Every sample it reads is validated first; it brakes the
//! arm on an abort command, on a stale state and on a state that fails validation; it
//! stops commanding when the supervisor falls silent. It never knows whether the driver
//! is the simulator or a robot.

use anyhow::{bail, Context, Result};
use arm_model::links::Kinematics;
use arm_model::spatial_scenario::AnyScenario;
use arm_model::with_links;
use clap::Parser;
use controller::cycle::Controlling;
use controller::ConfigurationController;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    service, ControllerStatus, DriverStatus, Heartbeat, JointState, JointTorque, ObstacleSet, RunCommand,
};
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::heartbeat::{HeartbeatWatch, ParentWatch};
use transport::inject::Injection;
use transport::validate::{CommandCheck, SampleFault, SeqRule, StateCheck};
use transport::wait::{EventWait, Policy};
use transport::{ports, rt, RunDomain};

#[derive(Parser)]
#[command(about = "Adaptive configuration controller with obstacle avoidance")]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

/// The longest the controller sleeps before it looks at its heartbeat and parent again.
const IDLE_POLL_NS: u64 = 20_000_000;

fn main() -> std::process::ExitCode {
    // iceoryx2's own messages: errors unless IOX2_LOG_LEVEL asks for more.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    match run(Cli::parse().args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("controller: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(args: ProcessArgs) -> Result<()> {
    let result = match AnyScenario::load(&args.scenario)? {
        AnyScenario::Planar(s) => with_links!(s.links(), N => run_n(&args, Setup {
            ctl: ConfigurationController::<N>::from_scenario(&s),
            period_s: s.period_s,
            brake_damping_nms: s.arm.brake_damping_nms,
            torque_limit_nm: s.arm.torque_limit_nm,
        }))
        .unwrap_or_else(|| bail!("{} links are not supported", s.links())),
        AnyScenario::Spatial(s) => with_links!(s.joints(), N => {
            let ctl = ConfigurationController::<N, 3, _>::from_spatial_scenario(&s)
                .context("the URDF's chain does not match its joint count")?;
            run_n(&args, Setup {
                ctl,
                period_s: s.period_s,
                brake_damping_nms: s.arm.brake_damping_nms,
                torque_limit_nm: s.arm.torque_limit_nm,
            })
        })
        .unwrap_or_else(|| bail!("{} joints are not supported", s.joints())),
    };
    // The last one out of a run (an external driver may outlive its supervisor)
    // removes what iceoryx2 leaves of the run's domain.
    if let Ok(domain) = RunDomain::join(&args.run) {
        domain.remove_leftovers();
    }
    result
}

/// What the loop needs of a run's scenario, planar or spatial.
struct Setup<const N: usize, const D: usize, K> {
    ctl: ConfigurationController<N, D, K>,
    period_s: f64,
    brake_damping_nms: f64,
    torque_limit_nm: f64,
}

type Ipc = ipc::Service;

/// The controller's ports on the run's services.
struct Ports {
    state_in: Subscriber<Ipc, JointState, ()>,
    obstacles_in: Subscriber<Ipc, ObstacleSet, ()>,
    commands: Subscriber<Ipc, RunCommand, ()>,
    heartbeat_in: Subscriber<Ipc, Heartbeat, ()>,
    torque_out: Publisher<Ipc, JointTorque, ()>,
    status_out: Publisher<Ipc, ControllerStatus, ()>,
    wake_driver: Notifier<Ipc>,
    wake: Listener<Ipc>,
}

impl Ports {
    fn open(domain: &RunDomain) -> Result<Ports> {
        let node = domain.node("controller")?;
        Ok(Ports {
            state_in: ports::subscriber(&node, domain, service::JOINT_STATE)?,
            obstacles_in: ports::subscriber(&node, domain, service::OBSTACLES)?,
            commands: ports::subscriber(&node, domain, service::COMMAND)?,
            heartbeat_in: ports::subscriber(&node, domain, service::HEARTBEAT)?,
            torque_out: ports::publisher(&node, domain, service::JOINT_TORQUE)?,
            status_out: ports::publisher(&node, domain, service::CONTROLLER_STATUS)?,
            wake_driver: ports::notifier(&node, domain, service::DRIVER_WAKE)?,
            wake: ports::listener(&node, domain, service::CONTROLLER_WAKE)?,
        })
    }
}

fn run_n<const N: usize, const D: usize, K: Kinematics<D, N>>(
    args: &ProcessArgs,
    setup: Setup<N, D, K>,
) -> Result<()> {
    let granted = rt::apply(&args.rt_request());
    let domain = RunDomain::join(&args.run)?;
    let p = Ports::open(&domain)?;
    let mut parent = ParentWatch::of_this_process();
    let wake = EventWait::new(&p.wake);
    let mut inject = Injection::from_env("controller")?;
    let lockstep = args.mode == CycleMode::Lockstep;
    let policy = Policy { mode: args.wait, lockstep };
    let Setup { ctl, period_s, brake_damping_nms, torque_limit_nm } = setup;
    let mut c = Controlling::new(ctl, period_s, brake_damping_nms, torque_limit_nm, lockstep, granted);
    p.status_out.send_copy(c.status()).context("announcing readiness")?;

    let mut states = StateCheck::new(N, period_s, SeqRule::Increasing);
    let mut command_check = CommandCheck::default();
    let mut heartbeat = HeartbeatWatch::new(lockstep);
    let mut pending: Option<(JointState, Option<SampleFault>)> = None;
    // When the next state is due (realtime, from the last valid state's `due_ns`).
    let mut next_due_ns: Option<u64> = None;
    loop {
        // The wait strategy: hybrid sleeps to shortly before the state is due and polls
        // for it. A command (stop, abort) and, while a state waits for its set, an
        // obstacle set end the wait too.
        let now = now_ns();
        wake.wait_for(policy.state(now, next_due_ns, c.period_ns()), now + IDLE_POLL_NS, || {
            Ok::<_, anyhow::Error>(
                p.state_in.has_samples()?
                    || p.commands.has_samples()?
                    || (pending.is_some() && p.obstacles_in.has_samples()?),
            )
        })?;
        let now = now_ns();
        if parent.gone(now) {
            bail!("the supervisor is gone; stopping");
        }
        while let Some(hb) = p.heartbeat_in.receive().context("reading heartbeats")? {
            heartbeat.heard(&hb, now);
        }
        if heartbeat.timed_out(now) {
            // Stop commanding: the driver brakes on its own heartbeat rule.
            let _ = p.status_out.send_copy(c.orphaned());
            let silent_ms = heartbeat.silent_ns(now).unwrap_or(0) / 1_000_000;
            bail!("no heartbeat from the supervisor for {silent_ms} ms; stopping");
        }
        while let Some(command) = p.commands.receive().context("reading commands")? {
            // A command that fails validation is not acted on.
            if command_check.check(&command).is_ok_and(|command| c.command(command.kind)) {
                return Ok(());
            }
        }
        while let Some(set) = p.obstacles_in.receive().context("reading obstacles")? {
            c.obstacle_set(&set);
        }
        while let Some(s) = p.state_in.receive().context("reading the joint state")? {
            match states.check(&s, now_ns()) {
                Ok(DriverStatus::Running | DriverStatus::Holding) => {
                    // The rule applies from the first cycle on.
                    heartbeat.arm(now);
                    pending = Some((*s, None));
                }
                Ok(_) => {}
                Err(fault) => pending = Some((*s, Some(fault))),
            }
        }
        let Some((state, invalid)) = pending else { continue };
        inject.stall(state.seq);
        let Some(mut torque) = c.answer(&state, invalid, now_ns(), inject.at(state.seq)) else { continue };
        torque.published_ns = now_ns();
        p.torque_out.send_copy(torque).context("publishing the torque")?;
        p.wake_driver.notify().context("waking the driver")?;
        let (status, due_ns) = c.answered(&state, invalid.is_none(), &torque);
        next_due_ns = due_ns;
        p.status_out.send_copy(status).context("publishing status")?;
        pending = None;
    }
}
