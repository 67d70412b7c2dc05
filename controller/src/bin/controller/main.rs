//! `controller`: per cycle, the newest joint state and obstacle set in, the torque out,
//! status to the supervisor. Every sample it reads is validated first; it brakes the
//! arm on an abort command, on a stale state and on a state that fails validation; it
//! stops commanding when the supervisor falls silent. It never knows whether the driver
//! is the simulator or a robot.

mod ports;

use anyhow::{bail, Context, Result};
use arm_model::links::Kinematics;
use arm_model::spatial_scenario::AnyScenario;
use arm_model::with_links;
use clap::Parser;
use controller::cycle::Controlling;
use controller::ConfigurationController;
use ports::{Intake, Ports, Taken};
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::inject::Injection;
use transport::wait::{EventWait, Policy};
use transport::{rt, RunDomain};

#[derive(Parser)]
#[command(about = "Adaptive configuration controller with obstacle avoidance")]
struct Cli {
    #[command(flatten)]
    args: ProcessArgs,
}

fn main() -> std::process::ExitCode {
    transport::args::process_main("controller", Cli::parse().args, run)
}

/// Runs the scenario the arguments name, of either kind of arm.
fn run(args: &ProcessArgs) -> Result<()> {
    match AnyScenario::load(&args.scenario)? {
        AnyScenario::Planar(s) => with_links!(s.links(), N => run_n(args, Setup {
            ctl: ConfigurationController::<N>::from_scenario(&s),
            period_s: s.period_s,
            brake_damping_nms: s.arm.brake_damping_nms,
            torque_limit_nm: s.arm.torque_limit_nm,
        }))
        .unwrap_or_else(|| bail!("{} links are not supported", s.links())),
        AnyScenario::Spatial(s) => with_links!(s.joints(), N => {
            let ctl = ConfigurationController::<N, 3, _>::from_spatial_scenario(&s)
                .context("the URDF's chain does not match its joint count")?;
            run_n(args, Setup {
                ctl,
                period_s: s.period_s,
                brake_damping_nms: s.arm.brake_damping_nms,
                torque_limit_nm: s.arm.torque_limit_nm,
            })
        })
        .unwrap_or_else(|| bail!("{} joints are not supported", s.joints())),
    }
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
    let p = Ports::open(&domain)?;
    let wake = EventWait::new(p.wake());
    let mut inject = Injection::from_env("controller")?;
    let lockstep = args.mode == CycleMode::Lockstep;
    let Setup { ctl, period_s, brake_damping_nms, torque_limit_nm } = setup;
    let mut c = Controlling::new(ctl, period_s, brake_damping_nms, torque_limit_nm, lockstep, granted);
    p.status(c.status()).context("announcing readiness")?;
    let mut intake = Intake::new(N, period_s, Policy { mode: args.wait, lockstep });
    loop {
        intake.wait(&p, &wake, c.period_ns())?;
        let (state, invalid) = match intake.take(&p, &mut c)? {
            Taken::State(state, invalid) => (state, invalid),
            Taken::Nothing => continue,
            Taken::Stop => return Ok(()),
        };
        inject.stall(state.seq);
        let Some(mut torque) = c.answer(&state, invalid, now_ns(), inject.at(state.seq)) else { continue };
        p.torque(&mut torque)?;
        let (status, due_ns) = c.answered(&state, invalid.is_none(), &torque);
        intake.answered(due_ns);
        p.status(status)?;
    }
}
