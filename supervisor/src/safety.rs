//! The supervisor's own check of the abort policy: more than r active constraints at
//! once means there is in general no safe solution, so the task is aborted (Section III).
//!
//! It computes the active set from the state it sees with the same function the
//! controller uses, so the two can never disagree about what "active" means.

use arm_model::constraints::{
    active_count, link_clearances, link_obstacle_pairs, min_clearance, Pairs, SoiGrowth,
};
use arm_model::kinematics::PlanarArm;
use arm_model::links::Kinematics;
use arm_model::obstacle::Obstacle;
use arm_model::{Joints, MAX_LINKS};

/// What the monitor saw in one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// c, active constraints.
    pub active: usize,
    /// Smallest link-to-surface distance and its 0-based link, if there are obstacles.
    pub min_clearance: Option<(f64, usize)>,
    /// Each link's smallest distance to an obstacle's surface (0-based; infinite
    /// without obstacles, and past the arm's links).
    pub link_clearance: [f64; MAX_LINKS],
    /// c > r: the run must abort.
    pub over_redundancy: bool,
}

/// The monitor of a planar arm (`D = 2`, the default) or of a spatial one (`D = 3`,
/// `K` its capsules).
#[derive(Debug, Clone)]
pub struct SafetyMonitor<const N: usize, const D: usize = 2, K = PlanarArm<N>> {
    arm: K,
    growth: SoiGrowth,
    redundancy: usize,
    pairs: Pairs<N, D>,
}

impl<const N: usize> SafetyMonitor<N> {
    pub fn new(lengths: [f64; N], growth: SoiGrowth, redundancy: usize) -> Self {
        SafetyMonitor::of_arm(PlanarArm { lengths }, growth, redundancy)
    }
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> SafetyMonitor<N, D, K> {
    pub fn of_arm(arm: K, growth: SoiGrowth, redundancy: usize) -> Self {
        SafetyMonitor { arm, growth, redundancy, pairs: Pairs::new() }
    }

    pub fn arm(&self) -> &K {
        &self.arm
    }

    pub fn observe(&mut self, q: &Joints<N>, qd: &Joints<N>, obstacles: &[Obstacle<D>]) -> Observation {
        link_obstacle_pairs(&self.arm.pose(q), qd, obstacles, self.growth, &mut self.pairs);
        let active = active_count(&self.pairs);
        let mut link_clearance = [f64::INFINITY; MAX_LINKS];
        link_clearance[..N].copy_from_slice(&link_clearances(&self.pairs));
        Observation {
            link_clearance,
            active,
            min_clearance: min_clearance(&self.pairs),
            over_redundancy: active > self.redundancy,
        }
    }
}

/// Why a run did not complete.
#[derive(Debug, Clone, PartialEq)]
pub enum AbortReason {
    /// c > r at the given time.
    TooManyConstraints { active: usize, redundancy: usize },
    /// A process of the stack exited.
    PeerDied { peer: &'static str, detail: String },
    /// A process of the stack is alive but stopped answering.
    PeerHung { peer: &'static str, detail: String },
    /// SIGINT, SIGTERM or SIGHUP.
    Interrupted(crate::signals::Signal),
    /// A peer published a sample that failed validation, at the given cycle.
    BadSample { peer: &'static str, fault: transport::validate::SampleFault, cycle: u64 },
    /// A peer's output was rejected by another (torques the driver would not apply).
    Misbehaved { peer: &'static str, detail: String },
    /// The supervisor itself did not run for this long (stopped, or starved of CPU):
    /// longer than its heartbeat may pause, so its peers brake and leave.
    SupervisorStalled { ms: u64 },
    /// The driver made a safe stop of its own, for this cause.
    DriverSafeStop { peer: &'static str, cause: &'static str },
    /// An outside obstacle was not refreshed within its lifetime, and the scenario says
    /// to abort for that (the default).
    ObstacleExpired(crate::obstacle_input::Expired),
}

impl std::fmt::Display for AbortReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AbortReason::TooManyConstraints { active, redundancy } => {
                write!(f, "c > r: {active} active constraints exceed the redundancy r = {redundancy}")
            }
            AbortReason::PeerDied { peer, detail } => write!(f, "{peer} died: {detail}"),
            AbortReason::PeerHung { peer, detail } => write!(f, "{peer} stopped answering: {detail}"),
            AbortReason::Interrupted(signal) => write!(f, "interrupted by {signal}"),
            AbortReason::BadSample {
                peer,
                fault: fault @ transport::validate::SampleFault::Seq { .. },
                ..
            } => {
                write!(f, "{peer} published {fault}")
            }
            AbortReason::BadSample { peer, fault, cycle } => {
                write!(f, "{peer} published {fault}, at cycle {cycle}")
            }
            AbortReason::DriverSafeStop { peer, cause } => write!(f, "{peer} made a safe stop: {cause}"),
            AbortReason::Misbehaved { peer, detail } => write!(f, "{peer} misbehaved: {detail}"),
            AbortReason::ObstacleExpired(e) => write!(
                f,
                "obstacle input {} was not refreshed within its lifetime of {} s (last seen at t = {:.3} s)",
                e.id, e.lifetime_s, e.seen_at_s
            ),
            AbortReason::SupervisorStalled { ms } => {
                write!(f, "the supervisor stalled for {ms} ms (stopped or starved of CPU); its peers braked and left")
            }
        }
    }
}
