//! `--mode in-process`: plant, controller and supervisor logic in one loop, no IPC.
//! The reference the three-process modes are checked against.

use crate::record::{padded, CycleRecord};
use crate::results::Outcome;
use crate::safety::{AbortReason, SafetyMonitor};
use arm_model::obstacle::Obstacle;
use arm_model::scenario::Scenario;
use arm_model::{with_links, Joints, MAX_OBSTACLES};
use arrayvec::ArrayVec;
use controller::{braking_torque, ConfigurationController};
use plant::guard::check_torque;
use plant::{ArmDynamics, Simulator};

/// After an abort the arm brakes until every joint is slower than this, rad/s...
pub const AT_REST_RAD_S: f64 = 1e-3;
/// ...or for at most this long, s.
pub const MAX_BRAKING_S: f64 = 10.0;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0} links are not supported (3 to 8)")]
    Links(usize),
}

/// Runs a scenario to its end (or its abort and braking) and returns every cycle.
pub fn run(scenario: &Scenario) -> Result<(Outcome, Vec<CycleRecord>), RunError> {
    with_links!(scenario.links(), N => run_n::<N>(scenario)).ok_or(RunError::Links(scenario.links()))
}

fn run_n<const N: usize>(scenario: &Scenario) -> (Outcome, Vec<CycleRecord>) {
    let period = scenario.period_s;
    let planned = scenario.cycles();
    let brake_cycles = (MAX_BRAKING_S / period) as u64;
    let mut records = Vec::with_capacity((planned + brake_cycles) as usize);

    let mut sim = Simulator::at_rest(
        ArmDynamics::<N>::from_scenario(scenario),
        Joints::<N>::from_column_slice(&scenario.arm.theta0),
    );
    let mut ctl = ConfigurationController::<N>::from_scenario(scenario);
    let mut monitor =
        SafetyMonitor::<N>::new(scenario.lengths(), scenario.avoidance_growth(), scenario.redundancy());
    let mut obstacles = ArrayVec::<Obstacle, MAX_OBSTACLES>::new();
    let mut abort: Option<(AbortReason, f64)> = None;

    let mut k: u64 = 0;
    loop {
        let t = k as f64 * period;
        match &abort {
            None if k >= planned => break,
            Some((_, at)) if sim.qd.amax() < AT_REST_RAD_S || t - at > MAX_BRAKING_S => break,
            _ => {}
        }
        scenario.obstacles_at(t, &mut obstacles);
        let seen = monitor.observe(&sim.q, &sim.qd, &obstacles);
        if seen.over_redundancy && abort.is_none() {
            abort = Some((
                AbortReason::TooManyConstraints { active: seen.active, redundancy: scenario.redundancy() },
                t,
            ));
        }
        let out = ctl.step(t, &sim.q, &sim.qd, &obstacles);
        let tracking = abort.is_none();
        let mut tau =
            if tracking { out.tau } else { braking_torque(&sim.qd, scenario.arm.brake_damping_nms) };
        if check_torque(tau.as_slice(), scenario.arm.torque_limit_nm).is_err() {
            tau = Joints::zeros();
        }
        let (clearance, link) = seen.min_clearance.unwrap_or((f64::INFINITY, 0));
        records.push(CycleRecord {
            t,
            links: N,
            theta: padded(&sim.q),
            theta_dot: padded(&sim.qd),
            tau: padded(&tau),
            x: out.x.into(),
            x_d: out.x_d.into(),
            active: seen.active,
            min_clearance: clearance,
            min_clearance_link: link,
            tracking,
        });
        sim.step(&tau, period);
        k += 1;
    }
    let outcome = Outcome {
        scenario: scenario.name.clone(),
        mode: "in-process".into(),
        driver: "sim".into(),
        redundancy: scenario.redundancy(),
        planned_cycles: planned,
        abort,
        deadline_misses: 0,
        latency: None,
    };
    (outcome, records)
}
