//! `--mode in-process`: plant, controller and supervisor logic in one loop, no IPC.
//! The reference the three-process modes are checked against.

use crate::channels::Level;
use crate::live::LiveFeed;
use crate::record::{run_is_over, RecordTo, Recorded, Recorder};
use crate::results::{Outcome, WriteError};
use crate::safety::AbortReason;
use crate::signals::Interrupt;
use arm_model::kinematics::PlanarArm;
use arm_model::links::Kinematics;
use arm_model::obstacle::ObstacleList;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{with_links, Joints};
use controller::{braking_torque, ConfigurationController};
use plant::watchdog::{Incoming, Watchdog};
use plant::{ArmDynamics, Simulator};

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0} links are not supported (3 to 8)")]
    Links(usize),
    #[error(transparent)]
    Record(#[from] WriteError),
}

/// Runs a scenario to its end (or its abort and braking), recording every cycle to
/// `to`. An interrupt aborts the task: the arm brakes to rest and the run ends.
pub fn run(
    scenario: &Scenario,
    to: &RecordTo,
    interrupt: &Interrupt,
    live: Option<LiveFeed>,
) -> Result<(Outcome, Recorded), RunError> {
    with_links!(scenario.links(), N => run_n::<N>(scenario, to, interrupt, live))
        .unwrap_or(Err(RunError::Links(scenario.links())))
}

fn run_n<const N: usize>(
    scenario: &Scenario,
    to: &RecordTo,
    interrupt: &Interrupt,
    live: Option<LiveFeed>,
) -> Result<(Outcome, Recorded), RunError> {
    let period = scenario.period_s;
    let planned = scenario.cycles();
    let mut sim = Simulator::at_rest(
        ArmDynamics::<N>::from_scenario(scenario),
        Joints::<N>::from_column_slice(&scenario.arm.theta0),
    );
    let mut control = CycleControl::<N>::new(scenario);
    let mut recorder = Recorder::<N>::new(scenario, to, live)?;
    recorder.command(0.0, Level::Info, &format!("start {} (in-process)", scenario.name));
    let mut obstacles = ObstacleList::new();
    let mut abort: Option<(AbortReason, f64)> = None;

    let mut tracking_was = true;
    let mut k: u64 = 0;
    loop {
        let t = k as f64 * period;
        if run_is_over(k, planned, t, abort.as_ref().map(|a| a.1), sim.qd.amax()) {
            break;
        }
        scenario.obstacles_at(t, &mut obstacles);
        let seen = recorder.observe(t, &sim.q, &sim.qd, &obstacles);
        if let (None, Some(signal)) = (&abort, interrupt.raised()) {
            abort = Some((AbortReason::Interrupted(signal), t));
        }
        if seen.over_redundancy && abort.is_none() {
            abort = Some((recorder.too_many(), t));
        }
        let tracking = abort.is_none();
        if let (Some((why, at)), true) = (&abort, tracking_was) {
            recorder.command(*at, Level::Warning, &format!("abort: {why}"));
        }
        tracking_was = tracking;
        let tau = control.torque(tracking, t, &sim.q, &sim.qd, &obstacles);
        recorder.push(t, &sim.q, &sim.qd, &tau, &seen, tracking, None, &obstacles);
        if sim.try_step(&tau, period).is_err() {
            // The arm cannot be simulated on: the run ends here, named.
            abort.get_or_insert((
                AbortReason::DriverSafeStop { peer: "plant", cause: "its dynamics failed" },
                t,
            ));
            break;
        }
        k += 1;
    }
    let outcome = Outcome {
        scenario: scenario.name.clone(),
        mode: "in-process".into(),
        wait: None,
        driver: "sim".into(),
        redundancy: scenario.redundancy(),
        planned_cycles: planned,
        abort,
        deadline_misses: 0,
        overruns: 0,
        latency: None,
        run_id: None,
        obstacle_input: None,
    };
    Ok((outcome, recorder.finish()))
}

/// The torque of a cycle as the in-process loop takes it: the adaptive law while the
/// task runs, the brake after an abort, both through the plant's torque guard. Shared
/// with `supervisor replay`, which must take each recorded state the same way.
/// A planar arm's (`D = 2`, the default) or a spatial one's.
pub struct CycleControl<const N: usize, const D: usize = 2, K = PlanarArm<N>> {
    ctl: ConfigurationController<N, D, K>,
    guard: Watchdog<N>,
    brake_damping_nms: f64,
}

impl<const N: usize> CycleControl<N> {
    pub fn new(scenario: &Scenario) -> Self {
        CycleControl {
            ctl: ConfigurationController::<N>::from_scenario(scenario),
            guard: Watchdog::<N>::new(scenario.arm.torque_limit_nm, scenario.arm.brake_damping_nms),
            brake_damping_nms: scenario.arm.brake_damping_nms,
        }
    }
}

impl<const N: usize> CycleControl<N, 3, SpatialArm<N>> {
    /// A spatial arm's, with its per-joint torque limits; `None` if `N` is not its
    /// joint count.
    pub fn spatial(s: &SpatialScenario) -> Option<Self> {
        Some(CycleControl {
            ctl: ConfigurationController::<N, 3, _>::from_spatial_scenario(s)?,
            guard: Watchdog::<N>::per_joint(s.torque_limits::<N>(), s.arm.brake_damping_nms),
            brake_damping_nms: s.arm.brake_damping_nms,
        })
    }
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> CycleControl<N, D, K> {
    /// The cycles must come in order: the adaptive law's gains build up over them.
    pub fn torque(
        &mut self,
        tracking: bool,
        t: f64,
        q: &Joints<N>,
        qd: &Joints<N>,
        obstacles: &ObstacleList<D>,
    ) -> Joints<N> {
        let command = if tracking {
            self.ctl.step(t, q, qd, obstacles).tau
        } else {
            braking_torque(qd, self.brake_damping_nms)
        };
        self.guard.decide(Incoming::Torque(command.as_slice()), qd).tau
    }
}
