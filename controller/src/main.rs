//! `controller`: per cycle, the newest joint state and obstacle set in, the torque out,
//! status to the supervisor. Every sample it reads is validated first; it brakes the
//! arm on an abort command, on a stale state and on a state that fails validation; it
//! stops commanding when the supervisor falls silent. It never knows whether the driver
//! is the simulator or a robot.

use anyhow::{bail, Context, Result};
use arm_model::links::Kinematics;
use arm_model::spatial_scenario::AnyScenario;
use arm_model::{with_links, Joints};
use clap::Parser;
use controller::cycle::{decide, Action, Situation, STALE_PERIODS};
use controller::obstacle_feed::{ObstacleFeed, ObstacleList};
use controller::{braking_torque, ConfigurationController};
use ipc_types::{
    controller_fault, service, CommandKind, ControllerStatus, DriverStatus, Heartbeat, JointState,
    JointTorque, ObstacleSet, RunCommand,
};
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::convert::{joints, set_from_wire, to_wire};
use transport::heartbeat::{HeartbeatWatch, ParentWatch};
use transport::inject::{Fault, Injection};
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

fn run_n<const N: usize, const D: usize, K: Kinematics<D, N>>(
    args: &ProcessArgs,
    setup: Setup<N, D, K>,
) -> Result<()> {
    let granted = rt::apply(&args.rt_request());
    let domain = RunDomain::join(&args.run)?;
    let node = domain.node("controller")?;
    let state_in = ports::subscriber::<JointState>(&node, &domain, service::JOINT_STATE, 1)?;
    let obstacles_in =
        ports::subscriber::<ObstacleSet>(&node, &domain, service::OBSTACLES, ports::OBSTACLE_BUFFER)?;
    let commands = ports::subscriber::<RunCommand>(&node, &domain, service::COMMAND, ports::COMMAND_BUFFER)?;
    let heartbeat_in =
        ports::subscriber::<Heartbeat>(&node, &domain, service::HEARTBEAT, ports::HEARTBEAT_BUFFER)?;
    let torque_out = ports::publisher::<JointTorque>(&node, &domain, service::JOINT_TORQUE)?;
    let status_out = ports::publisher::<ControllerStatus>(&node, &domain, service::CONTROLLER_STATUS)?;
    let wake_driver = ports::notifier(&node, &domain, service::DRIVER_WAKE)?;
    let wake = ports::listener(&node, &domain, service::CONTROLLER_WAKE)?;
    let mut parent = ParentWatch::of_this_process();
    let wake = EventWait::new(&wake);
    let mut inject = Injection::from_env("controller")?;

    let Setup { mut ctl, period_s, brake_damping_nms, torque_limit_nm } = setup;
    let mut feed = ObstacleFeed::<D>::default();
    let mut obstacles = ObstacleList::<D>::new();
    let period_ns = (period_s * 1e9).round() as u64;
    let stale_ns = STALE_PERIODS * period_ns;
    let lockstep = args.mode == CycleMode::Lockstep;
    let policy = Policy { mode: args.wait, lockstep };
    let mut status = ControllerStatus { ready: 1, rt_granted: granted, ..Default::default() };
    status_out.send_copy(status).context("announcing readiness")?;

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
        wake.wait_for(policy.state(now, next_due_ns, period_ns), now + IDLE_POLL_NS, || {
            Ok::<_, anyhow::Error>(
                state_in.has_samples()?
                    || commands.has_samples()?
                    || (pending.is_some() && obstacles_in.has_samples()?),
            )
        })?;
        let now = now_ns();
        if parent.gone(now) {
            bail!("the supervisor is gone; stopping");
        }
        while let Some(hb) = heartbeat_in.receive().context("reading heartbeats")? {
            heartbeat.heard(&hb, now);
        }
        if heartbeat.timed_out(now) {
            // Stop commanding: the driver brakes on its own heartbeat rule.
            let silent_ms = heartbeat.silent_ns(now).unwrap_or(0) / 1_000_000;
            status.faults |= controller_fault::SUPERVISOR_TIMEOUT;
            let _ = status_out.send_copy(status);
            bail!("no heartbeat from the supervisor for {silent_ms} ms; stopping");
        }
        while let Some(c) = commands.receive().context("reading commands")? {
            // A command that fails validation is not acted on.
            match command_check.check(&c).map(|c| c.kind) {
                Ok(CommandKind::Abort) => status.aborting = 1,
                Ok(CommandKind::Stop) => return Ok(()),
                Ok(CommandKind::Start) | Err(_) => {}
            }
        }
        while let Some(set) = obstacles_in.receive().context("reading obstacles")? {
            match set_from_wire(&set, &mut obstacles) {
                Ok(()) => feed.insert(set.seq, set.sim_time_s, &obstacles),
                Err(_) => status.faults |= controller_fault::NO_OBSTACLES,
            }
        }
        while let Some(s) = state_in.receive().context("reading the joint state")? {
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
        let received_ns = now_ns();

        let obstacles_ready = invalid.is_none()
            && match args.mode {
                // Lockstep: the set for this very cycle, or wait for it.
                CycleMode::Lockstep => match feed.exact(state.seq) {
                    Some(set) => {
                        obstacles.clear();
                        obstacles.extend(set.iter().copied());
                        true
                    }
                    None => false,
                },
                CycleMode::Realtime => feed.newest_at(state.sim_time_s, &mut obstacles),
            };
        let action = decide(&Situation {
            invalid,
            aborting: status.aborting == 1,
            stale: !lockstep && received_ns.saturating_sub(state.published_ns) > stale_ns,
            obstacles_ready,
            lockstep,
        });
        let qd = joints::<N>(&state.qd);
        let brake = |qd: &Joints<N>| {
            // A rate that is not finite cannot be damped: no torque on that joint.
            let qd_safe = Joints::<N>::from_fn(|i, _| if qd[i].is_finite() { qd[i] } else { 0.0 });
            braking_torque(&qd_safe, brake_damping_nms)
        };
        let (tau, braking) = match action {
            Action::Wait => continue,
            Action::Control => {
                let out = ctl.step(state.sim_time_s, &joints::<N>(&state.q), &qd, &obstacles);
                status.active = out.active as u32;
                if out.over_redundancy() {
                    // Brake from this cycle on, as if the abort had come already.
                    status.aborting = 1;
                    (brake(&qd), true)
                } else {
                    (out.tau, false)
                }
            }
            Action::Brake { faults } => {
                status.faults |= faults;
                (brake(&qd), true)
            }
        };
        let mut tau = to_wire(&tau);
        match inject.at(state.seq) {
            Some(Fault::NanTorque) => tau[0] = f64::NAN,
            Some(Fault::OverLimitTorque) => tau[0] = 10.0 * torque_limit_nm,
            _ => {}
        }
        let published_ns = now_ns();
        let torque = JointTorque {
            seq: state.seq,
            received_ns,
            published_ns,
            tau,
            links: N as u32,
            braking: u32::from(braking),
        };
        torque_out.send_copy(torque).context("publishing the torque")?;
        wake_driver.notify().context("waking the driver")?;
        if invalid.is_none() {
            // The seq of an invalid state may be the very thing that is wrong.
            status.seq = state.seq;
            next_due_ns = (state.due_ns != 0).then(|| state.due_ns.saturating_add(period_ns));
        } else {
            next_due_ns = None;
        }
        status.compute_ns = published_ns - received_ns;
        status_out.send_copy(status).context("publishing status")?;
        pending = None;
    }
}
