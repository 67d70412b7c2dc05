//! `controller`: sleeps on an event, never spins. Per cycle: the newest joint state and
//! obstacle set in, the torque out, status to the supervisor. It brakes the arm on an
//! abort command, on a stale state and on a state that is not finite. It never knows
//! whether the driver is the simulator or a robot.

use anyhow::{bail, Context, Result};
use arm_model::scenario::Scenario;
use arm_model::{with_links, Joints};
use clap::Parser;
use controller::obstacle_feed::{ObstacleFeed, ObstacleList};
use controller::{braking_torque, ConfigurationController};
use ipc_types::{
    controller_fault, service, CommandKind, ControllerStatus, DriverStatus, JointState, JointTorque,
    ObstacleSet, RunCommand,
};
use std::time::Duration;
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::convert::{joints, set_from_wire, to_wire};
use transport::{ports, rt, RunDomain};

#[derive(Parser)]
#[command(about = "Adaptive configuration controller with obstacle avoidance")]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

/// How long the controller sleeps before it looks at its parent again.
const IDLE_POLL: Duration = Duration::from_millis(20);
/// In realtime, a state older than this many periods when taken is stale.
const STALE_PERIODS: u64 = 2;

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
    let scenario = Scenario::load(&args.scenario)?;
    with_links!(scenario.links(), N => run_n::<N>(&args, &scenario))
        .unwrap_or_else(|| bail!("{} links are not supported", scenario.links()))
}

fn run_n<const N: usize>(args: &ProcessArgs, scenario: &Scenario) -> Result<()> {
    let granted = rt::apply(&args.rt_request());
    let domain = RunDomain::join(&args.run)?;
    let node = domain.node("controller")?;
    let state_in = ports::subscriber::<JointState>(&node, &domain, service::JOINT_STATE, 1)?;
    let obstacles_in =
        ports::subscriber::<ObstacleSet>(&node, &domain, service::OBSTACLES, ports::OBSTACLE_BUFFER)?;
    let commands = ports::subscriber::<RunCommand>(&node, &domain, service::COMMAND, ports::COMMAND_BUFFER)?;
    let torque_out = ports::publisher::<JointTorque>(&node, &domain, service::JOINT_TORQUE)?;
    let status_out = ports::publisher::<ControllerStatus>(&node, &domain, service::CONTROLLER_STATUS)?;
    let wake_driver = ports::notifier(&node, &domain, service::DRIVER_WAKE)?;
    let wake = ports::listener(&node, &domain, service::CONTROLLER_WAKE)?;
    let parent = std::os::unix::process::parent_id();

    let mut ctl = ConfigurationController::<N>::from_scenario(scenario);
    let mut feed = ObstacleFeed::default();
    let mut obstacles = ObstacleList::new();
    let stale_ns = STALE_PERIODS * (scenario.period_s * 1e9).round() as u64;
    let mut status = ControllerStatus { ready: 1, rt_granted: granted, ..Default::default() };
    status_out.send_copy(status).context("announcing readiness")?;

    let mut pending: Option<JointState> = None;
    let mut last_done: Option<u64> = None;
    loop {
        wake.timed_wait(|_| {}, IDLE_POLL).context("waiting for a state")?;
        if std::os::unix::process::parent_id() != parent {
            bail!("the supervisor is gone; stopping");
        }
        while let Some(c) = commands.receive().context("reading commands")? {
            match c.kind() {
                Some(CommandKind::Abort) => status.aborting = 1,
                Some(CommandKind::Stop) => return Ok(()),
                _ => {}
            }
        }
        while let Some(set) = obstacles_in.receive().context("reading obstacles")? {
            match set_from_wire(&set, &mut obstacles) {
                Ok(()) => feed.insert(set.seq, set.sim_time_s, &obstacles),
                Err(_) => status.faults |= controller_fault::NO_OBSTACLES,
            }
        }
        while let Some(s) = state_in.receive().context("reading the joint state")? {
            let fresh = last_done.is_none_or(|d| s.seq > d);
            let cycling = matches!(s.driver_status(), Some(DriverStatus::Running | DriverStatus::Holding));
            if fresh && cycling {
                pending = Some(*s);
            }
        }
        let Some(state) = pending else { continue };
        let received_ns = now_ns();

        let q = joints::<N>(&state.q);
        let qd = joints::<N>(&state.qd);
        let finite = q.iter().chain(qd.iter()).all(|v| v.is_finite());
        let stale =
            args.mode == CycleMode::Realtime && received_ns.saturating_sub(state.published_ns) > stale_ns;
        let mut braking = status.aborting == 1 || !finite || stale;
        let tau = if braking {
            if !finite {
                status.faults |= controller_fault::STATE_NOT_FINITE;
            }
            if stale {
                status.faults |= controller_fault::STATE_STALE;
            }
            // A rate that is not finite cannot be damped: no torque on that joint.
            let qd_safe = Joints::<N>::from_fn(|i, _| if qd[i].is_finite() { qd[i] } else { 0.0 });
            braking_torque(&qd_safe, scenario.arm.brake_damping_nms)
        } else {
            let ready = match args.mode {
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
            if !ready {
                if args.mode == CycleMode::Lockstep {
                    continue;
                }
                status.faults |= controller_fault::NO_OBSTACLES;
                braking = true;
                braking_torque(&qd, scenario.arm.brake_damping_nms)
            } else {
                let out = ctl.step(state.sim_time_s, &q, &qd, &obstacles);
                status.active = out.active as u32;
                out.tau
            }
        };
        let published_ns = now_ns();
        let torque = JointTorque {
            seq: state.seq,
            received_ns,
            published_ns,
            tau: to_wire(&tau),
            links: N as u32,
            braking: u32::from(braking),
        };
        torque_out.send_copy(torque).context("publishing the torque")?;
        wake_driver.notify().context("waking the driver")?;
        status.seq = state.seq;
        status.compute_ns = published_ns - received_ns;
        status_out.send_copy(status).context("publishing status")?;
        last_done = Some(state.seq);
        pending = None;
    }
}
