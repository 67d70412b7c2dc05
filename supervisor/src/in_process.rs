//! `--mode in-process`: plant, controller and supervisor logic in one loop, no IPC,
//! the same loop for a planar and a spatial arm. The reference the three-process modes
//! are checked against.

use crate::supervision::{rejected_torques, run_is_over};
use arm_model::kinematics::PlanarArm;
use arm_model::links::Kinematics;
use arm_model::monitor::SafetyMonitor;
use arm_model::obstacle::ObstacleList;
use arm_model::scenario::{Safety, Scenario};
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{with_links, Joints};
use controller::{braking_torque, ConfigurationController};
use ipc_types::{JointTorque, RunTerms};
use plant::driver::{Arm, Begin, Driver, Woke};
use plant::watchdog::{Incoming, Watchdog};
use plant::Dynamics;
use recording::abort::AbortReason;
use recording::channels::Level;
use recording::live::LiveFeed;
use recording::record::Row;
use recording::record::{RecordError, RecordTo, Recorded, Recorder};
use recording::results::{Outcome, Summary, WriteError};
use transport::convert::to_wire;
use transport::signals::Interrupt;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("{0} links are not supported (3 to 8)")]
    Links(usize),
    #[error("{0} joints are not supported (4 to 8)")]
    Joints(usize),
    #[error(transparent)]
    Record(#[from] WriteError),
}

impl From<RecordError> for RunError {
    fn from(e: RecordError) -> Self {
        match e {
            RecordError::Write(e) => RunError::Record(e),
            RecordError::Joints(n) => RunError::Joints(n),
        }
    }
}

/// Runs a planar scenario to its end (or its abort and braking), recording every cycle
/// to `to`. An interrupt aborts the task: the arm brakes to rest and the run ends.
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
    let mut parts = Parts {
        driver: driver(Arm::<N, _>::planar(scenario), &scenario.safety, scenario.period_s),
        control: CycleControl::<N>::new(scenario),
        monitor: SafetyMonitor::of_scenario(scenario),
        period_s: scenario.period_s,
        planned: scenario.cycles(),
    };
    let mut recorder = Recorder::<N>::new(scenario, to, live)?;
    recorder.command(0.0, Level::Info, &format!("start {} (in-process)", scenario.name));
    let abort = cycles(&mut parts, |t, set| scenario.obstacles_at(t, set), &mut recorder, interrupt);
    let outcome = outcome(&scenario.name, scenario.redundancy(), parts.planned, abort);
    Ok((outcome, recorder.finish()))
}

/// Runs a spatial scenario in-process as [`run`] does a planar one: the loop is the
/// planar arm's, with the arm's URDF dynamics and the driver's gravity compensation,
/// as the plant process has them.
pub fn run_spatial(
    s: &SpatialScenario,
    to: &RecordTo,
    interrupt: &Interrupt,
    live: Option<LiveFeed>,
) -> Result<(Outcome, Recorded), RunError> {
    with_links!(s.joints(), N => run_spatial_n::<N>(s, to, interrupt, live))
        .unwrap_or(Err(RunError::Joints(s.joints())))
}

fn run_spatial_n<const N: usize>(
    s: &SpatialScenario,
    to: &RecordTo,
    interrupt: &Interrupt,
    live: Option<LiveFeed>,
) -> Result<(Outcome, Recorded), RunError> {
    let joints = || RunError::Joints(s.joints());
    let mut parts = Parts {
        driver: driver(Arm::<N, _>::spatial(s).map_err(|_| joints())?, &s.safety, s.period_s),
        control: CycleControl::<N, 3, SpatialArm<N>>::spatial(s).ok_or_else(joints)?,
        monitor: SafetyMonitor::of_spatial(s).ok_or_else(joints)?,
        period_s: s.period_s,
        planned: s.cycles(),
    };
    let mut recorder = Recorder::<N, 3, SpatialArm<N>>::spatial(s, to, live)?;
    recorder.command(0.0, Level::Info, &format!("start {} (in-process)", s.name));
    let abort = cycles(&mut parts, |t, set| s.obstacles_at(t, set), &mut recorder, interrupt);
    let outcome = outcome(&s.name, s.redundancy(), parts.planned, abort);
    Ok((outcome, recorder.finish()))
}

/// A spatial scenario's summary, run in-process and recorded nowhere: its numbers only.
pub fn simulate_spatial(s: &SpatialScenario) -> Result<Summary, RunError> {
    let (outcome, recorded) = run_spatial(s, &RecordTo::Nowhere, &Interrupt::manual(), None)?;
    Ok(recorded.summary(&outcome, s.period_s))
}

/// An in-process run's outcome: its abort, if any; no IPC, so no latency or misses.
fn outcome(name: &str, redundancy: usize, planned: u64, abort: Option<(AbortReason, f64)>) -> Outcome {
    Outcome {
        scenario: name.to_string(),
        mode: "in-process".into(),
        wait: None,
        driver: "sim".into(),
        redundancy,
        planned_cycles: planned,
        abort,
        deadline_misses: 0,
        overruns: 0,
        latency: None,
        run_id: None,
        obstacle_input: None,
        timing: None,
        // No sample crosses a process boundary in-process: none can be bad.
        bad_sample_after_abort: None,
    }
}

/// What the in-process loop drives, for either kind of arm: the plant's driver cycle
/// (the plant process's own), the controller's law, the supervisor's safety monitor.
struct Parts<const N: usize, const D: usize, K, A> {
    driver: Driver<N, A>,
    control: CycleControl<N, D, K>,
    monitor: SafetyMonitor<N, D, K>,
    period_s: f64,
    planned: u64,
}

/// The plant's driver of `arm` in lockstep, started on the scenario's terms as a start
/// command gives them to the plant process.
fn driver<const N: usize, A: Dynamics<N>>(arm: Arm<N, A>, safety: &Safety, period_s: f64) -> Driver<N, A> {
    let mut driver = Driver::new(arm, false, 0);
    driver.start(RunTerms::new(tolerance(safety), period_s));
    driver
}

/// The in-process loop, one for every arm: each cycle the state is observed (active
/// set, clearance, c > r), the command decided (the law, or the brake after an abort)
/// and handed to the plant's own driver cycle (`plant::driver`: its guard, its
/// watchdog, its step), the row recorded; until the run is over. Returns why and when
/// the task was aborted, if it was.
fn cycles<const N: usize, const D: usize, K: Kinematics<D, N>, A: Dynamics<N>>(
    p: &mut Parts<N, D, K, A>,
    obstacles_at: impl Fn(f64, &mut ObstacleList<D>),
    recorder: &mut Recorder<N, D, K>,
    interrupt: &Interrupt,
) -> Option<(AbortReason, f64)> {
    let mut obstacles = ObstacleList::<D>::new();
    let mut abort: Option<(AbortReason, f64)> = None;
    let mut k: u64 = 0;
    loop {
        let t = k as f64 * p.period_s;
        let (q, qd) = (p.driver.sim().q, p.driver.sim().qd);
        if run_is_over(k, p.planned, t, abort.as_ref().map(|a| a.1), qd.amax()) {
            break;
        }
        // No clock and no peer: the cycle's facts are its number alone, so it always
        // goes on (no command stops it, no orphan rule applies).
        let woke = Woke { k, woke_ns: 0, due_ns: 0, command: None, parent_gone: false, silent_ns: None };
        let begun = p.driver.begin(&woke);
        debug_assert_eq!(begun, Begin::Publish);
        obstacles_at(t, &mut obstacles);
        let seen = p.monitor.observe(t, &q, &qd, &obstacles);
        let tracking_was = abort.is_none();
        if let (None, Some(signal)) = (&abort, interrupt.raised()) {
            abort = Some((AbortReason::Interrupted(signal), t));
        }
        if seen.over_redundancy && abort.is_none() {
            abort = Some((AbortReason::TooManyConstraints(Box::new(p.monitor.too_many())), t));
        }
        let (command, braking) = p.control.command(abort.is_none(), t, &q, &qd, &obstacles);
        let torque = JointTorque {
            seq: k,
            tau: to_wire(&command),
            links: N as u32,
            braking: u32::from(braking),
            ..Default::default()
        };
        let stepped = p.driver.end(k, Some(&torque), 0);
        // A lockstep supervisor reads the plant's stop from the next state and marks
        // this cycle, whose brake it applied, as not tracking: so does this loop.
        if abort.is_none() {
            abort = plant_stop(p.driver.watchdog()).map(|why| (why, t));
        }
        let tracking = abort.is_none();
        if let (Some((why, at)), true) = (&abort, tracking_was) {
            recorder.command(*at, Level::Warning, &format!("abort: {why}"));
        }
        let tau = *p.driver.applied();
        let row = Row { t, q, qd, tau, seen, tracking, latency: None, obstacles: obstacles.clone() };
        recorder.push(&row);
        if stepped.is_err() {
            // The arm cannot be simulated on: the run ends here, named.
            abort.get_or_insert((
                AbortReason::DriverSafeStop { peer: "plant", cause: "its dynamics failed" },
                t,
            ));
            break;
        }
        k += 1;
    }
    abort
}

/// Why the plant's watchdog has made a safe stop, if it has: the torques it rejected,
/// as a lockstep supervisor reads them from the plant's state.
fn plant_stop<const N: usize>(watchdog: &Watchdog<N>) -> Option<AbortReason> {
    watchdog.is_safe_stopped().then(|| {
        rejected_torques("plant", watchdog.faults)
            .unwrap_or(AbortReason::DriverSafeStop { peer: "plant", cause: "its watchdog stopped the arm" })
    })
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
    /// With the scenario's miss tolerance (`[safety]`, else the contract's default), as
    /// a start command gives it to the plant process.
    pub fn new(scenario: &Scenario) -> Self {
        let mut guard = Watchdog::<N>::new(scenario.arm.torque_limit_nm, scenario.arm.brake_damping_nms);
        guard.start(tolerance(&scenario.safety));
        CycleControl {
            ctl: ConfigurationController::<N>::from_scenario(scenario),
            guard,
            brake_damping_nms: scenario.arm.brake_damping_nms,
        }
    }
}

/// The miss tolerance a scenario asks for, else the contract's default: what the guard
/// of an in-process run holds for, and what a start command carries unless the user
/// chose (`StartOptions::max_missed`). `supervisor start` writes the user's choice into
/// the scenario it runs, so that it comes first here too.
pub(crate) fn tolerance(safety: &Safety) -> u32 {
    safety.max_missed_cycles.unwrap_or(ipc_types::contract::DEFAULT_MAX_MISSED)
}

impl<const N: usize> CycleControl<N, 3, SpatialArm<N>> {
    /// A spatial arm's, with its per-joint torque limits; `None` if `N` is not its
    /// joint count.
    pub fn spatial(s: &SpatialScenario) -> Option<Self> {
        let mut guard = Watchdog::<N>::per_joint(s.torque_limits::<N>(), s.arm.brake_damping_nms);
        guard.start(tolerance(&s.safety));
        Some(CycleControl {
            ctl: ConfigurationController::<N, 3, _>::from_spatial_scenario(s)?,
            guard,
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
        let (command, _) = self.command(tracking, t, q, qd, obstacles);
        self.guard.decide(Incoming::Torque(command.as_slice()), qd).tau
    }

    /// The command before the plant's guard: the law's torque while `tracking`, else the
    /// brake; and whether it is the brake.
    pub fn command(
        &mut self,
        tracking: bool,
        t: f64,
        q: &Joints<N>,
        qd: &Joints<N>,
        obstacles: &ObstacleList<D>,
    ) -> (Joints<N>, bool) {
        // As the controller process decides: c > r brakes in the cycle it is seen.
        let law = tracking.then(|| self.ctl.step(t, q, qd, obstacles)).filter(|out| !out.over_redundancy());
        match law {
            Some(out) => (out.tau, false),
            None => (braking_torque(qd, self.brake_damping_nms), true),
        }
    }
}
