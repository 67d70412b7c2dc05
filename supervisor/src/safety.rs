//! The supervisor's own check of the abort policy: more than r active constraints at
//! once means there is in general no safe solution, so the task is aborted (Section III).
//!
//! It computes the active set from the state it sees with the same function the
//! controller uses, so the two can never disagree about what "active" means.

use arm_model::constraints::{
    active_count, link_clearances, link_obstacle_pairs, min_clearance, Inequality, Pairs, SoiGrowth,
};
use arm_model::equality::{EqualityTask, KinematicFunction, MAX_EQUALITIES};
use arm_model::joint_limits::{JointLimits, Side};
use arm_model::kinematics::PlanarArm;
use arm_model::links::Kinematics;
use arm_model::obstacle::Obstacle;
use arm_model::path::Trajectory;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{Joints, MAX_LINKS};
use arrayvec::ArrayVec;

/// What the monitor saw in one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// c, active constraints: every equality constraint, and the active obstacle and
    /// joint-limit constraints.
    pub active: usize,
    /// Smallest link-to-surface distance and its 0-based link, if there are obstacles.
    pub min_clearance: Option<(f64, usize)>,
    /// Each link's smallest distance to an obstacle's surface (0-based; infinite
    /// without obstacles, and past the arm's links).
    pub link_clearance: [f64; MAX_LINKS],
    /// Each equality constraint's Z = g(theta) and Z_d(t), in the scenario's order
    /// (past its count: zero).
    pub z: [f64; MAX_EQUALITIES],
    pub z_d: [f64; MAX_EQUALITIES],
    /// Each joint's distance to the nearer of its limits, rad (infinite without limits,
    /// and past the arm's joints).
    pub limit_margin: [f64; MAX_LINKS],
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
    equalities: ArrayVec<(KinematicFunction, Trajectory<1>), MAX_EQUALITIES>,
    /// Kept as constraints: counted in c when active.
    limits: Option<JointLimits<N>>,
    /// Which limit of each joint was active at the last observation.
    limit_active: [Option<Side>; N],
}

impl<const N: usize> SafetyMonitor<N> {
    pub fn new(lengths: [f64; N], growth: SoiGrowth, redundancy: usize) -> Self {
        SafetyMonitor::of_arm(PlanarArm { lengths }, growth, redundancy)
    }

    /// The monitor of a planar scenario's run: its obstacles, equality constraints and
    /// joint limits. `N` must be its link count.
    pub fn of_scenario(s: &Scenario) -> Self {
        SafetyMonitor::new(s.lengths(), s.avoidance_growth(), s.redundancy())
            .with_constraints(s.equality_tasks(), s.joint_limits())
    }
}

impl<const N: usize> SafetyMonitor<N, 3, SpatialArm<N>> {
    /// The monitor of a spatial scenario's run; `None` if `N` is not its joint count.
    pub fn of_spatial(s: &SpatialScenario) -> Option<Self> {
        let monitor = SafetyMonitor::of_arm(s.spatial_arm::<N>()?, s.avoidance.growth(), s.redundancy());
        Some(monitor.with_constraints(s.equality_tasks(), s.joint_limits()))
    }
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> SafetyMonitor<N, D, K> {
    pub fn of_arm(arm: K, growth: SoiGrowth, redundancy: usize) -> Self {
        SafetyMonitor {
            arm,
            growth,
            redundancy,
            pairs: Pairs::new(),
            equalities: ArrayVec::new(),
            limits: None,
            limit_active: [None; N],
        }
    }

    /// Counts `equalities` (at most [`MAX_EQUALITIES`]) and the active `limits` in c,
    /// as the controller does, and reports their errors and margins.
    pub fn with_constraints(
        mut self,
        equalities: impl Iterator<Item = EqualityTask>,
        limits: Option<JointLimits<N>>,
    ) -> Self {
        self.equalities = equalities.take(MAX_EQUALITIES).map(|e| (e.function, e.desired)).collect();
        self.limits = limits;
        self
    }

    pub fn arm(&self) -> &K {
        &self.arm
    }

    /// The kinematic functions of the equality constraints it observes, in order.
    pub fn equality_functions(&self) -> impl Iterator<Item = KinematicFunction> + '_ {
        self.equalities.iter().map(|(f, _)| *f)
    }

    /// How many joints' limit margins it observes: all of them, or none.
    pub fn limited_joints(&self) -> usize {
        if self.limits.is_some() {
            N
        } else {
            0
        }
    }

    /// The state (q, qd) at time `t` as the policy sees it.
    pub fn observe(
        &mut self,
        t: f64,
        q: &Joints<N>,
        qd: &Joints<N>,
        obstacles: &[Obstacle<D>],
    ) -> Observation {
        let pose = self.arm.pose(q);
        link_obstacle_pairs(&pose, qd, obstacles, self.growth, &mut self.pairs);
        let mut link_clearance = [f64::INFINITY; MAX_LINKS];
        link_clearance[..N].copy_from_slice(&link_clearances(&self.pairs));
        let (mut z, mut z_d) = ([0.0; MAX_EQUALITIES], [0.0; MAX_EQUALITIES]);
        for (i, (function, desired)) in self.equalities.iter().enumerate() {
            z[i] = function.evaluate(&pose, q).z;
            z_d[i] = desired.sample(t).p[0];
        }
        let mut limit_margin = [f64::INFINITY; MAX_LINKS];
        self.limit_active = [None; N];
        if let Some(limits) = &self.limits {
            limit_margin[..N].copy_from_slice(&limits.margins(q));
            for term in limits.terms(q, qd).filter(|t| t.is_active()) {
                self.limit_active[term.joint] = Some(term.side);
            }
        }
        let active = self.equalities.len()
            + active_count(&self.pairs)
            + self.limit_active.iter().filter(|s| s.is_some()).count();
        Observation {
            link_clearance,
            active,
            min_clearance: min_clearance(&self.pairs),
            z,
            z_d,
            limit_margin,
            over_redundancy: active > self.redundancy,
        }
    }

    /// Why the run aborts when the last observation had c > r: the constraints, named.
    pub fn too_many(&self) -> AbortReason {
        let mut named = ActiveConstraints::default();
        let equalities = self.equalities.iter().map(|(f, _)| Constraint::Equality(*f));
        let obstacles = self
            .pairs
            .iter()
            .filter(|p| p.is_active())
            .map(|p| Constraint::Obstacle { link: p.link, obstacle: p.obstacle });
        let limits =
            (0..N).filter_map(|j| self.limit_active[j].map(|side| Constraint::Limit { joint: j, side }));
        for c in equalities.chain(obstacles).chain(limits) {
            if named.list.try_push(c).is_err() {
                named.more += 1;
            }
        }
        AbortReason::TooManyConstraints {
            active: named.list.len() + named.more,
            redundancy: self.redundancy,
            named: Box::new(named),
        }
    }
}

/// One constraint of the active set, as an abort names it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Constraint {
    Equality(KinematicFunction),
    /// 0-based link and obstacle.
    Obstacle {
        link: usize,
        obstacle: usize,
    },
    /// 0-based joint.
    Limit {
        joint: usize,
        side: Side,
    },
}

impl std::fmt::Display for Constraint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Constraint::Equality(g) => write!(f, "{g} held"),
            Constraint::Obstacle { link, obstacle } => {
                write!(f, "link {} in obstacle {}'s SOI", link + 1, obstacle + 1)
            }
            Constraint::Limit { joint, side } => {
                let which = if *side == Side::Lower { "lower" } else { "upper" };
                write!(f, "joint {} at its {which} limit", joint + 1)
            }
        }
    }
}

/// The active set of an abort: its first constraints by name, and how many more.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ActiveConstraints {
    pub list: ArrayVec<Constraint, 16>,
    pub more: usize,
}

impl std::fmt::Display for ActiveConstraints {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for (i, c) in self.list.iter().enumerate() {
            write!(f, "{}{c}", if i == 0 { "" } else { ", " })?;
        }
        if self.more > 0 {
            write!(f, " and {} more", self.more)?;
        }
        Ok(())
    }
}

/// Why a run did not complete.
#[derive(Debug, Clone, PartialEq)]
pub enum AbortReason {
    /// c > r at the given time; `named` lists the active set (boxed: an abort happens
    /// once, and every other reason is small).
    TooManyConstraints { active: usize, redundancy: usize, named: Box<ActiveConstraints> },
    /// A process of the stack exited.
    PeerDied { peer: &'static str, detail: String },
    /// A process of the stack is alive but stopped answering.
    PeerHung { peer: &'static str, detail: String },
    /// SIGINT, SIGTERM or SIGHUP.
    Interrupted(transport::signals::Signal),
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
    /// The driver made a safe stop: no valid torque came for more cycles in a row than
    /// the run's tolerance, and the controller had not answered (boxed: it carries the
    /// evidence of who kept the answer from coming).
    TorqueTimeout(Box<TorqueTimeout>),
}

/// A safe stop for torques that did not come, and what the host did meanwhile.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueTimeout {
    /// `plant` or `driver`: who stopped.
    pub driver: &'static str,
    /// The run's miss tolerance.
    pub tolerance: u32,
    /// A lockstep run: no tolerance applies, one torque missing for the lockstep wait
    /// stops the arm.
    pub lockstep: bool,
    /// The controller's silence: from the first state it left unanswered to the state
    /// that says the driver stopped (a safe-stopped driver expects no torque, so the
    /// controller answers none).
    pub gap: Option<GapSeen>,
    /// What the host did to the controller over the gap (realtime runs watch it).
    pub evidence: Option<crate::host_watch::HostEvidence>,
}

/// The controller's silence, as the states' stamps time it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapSeen {
    pub from_ns: u64,
    pub to_ns: u64,
    /// The first unanswered state's sim time, s.
    pub at_s: f64,
}

impl TorqueTimeout {
    /// Whether the evidence shows the host (or another task) took the controller's core
    /// for at least half of its silence.
    pub fn host_kept_it_off(&self) -> bool {
        match (self.gap, self.evidence) {
            (Some(g), Some(e)) => e.kept_off(g.to_ns.saturating_sub(g.from_ns)),
            _ => false,
        }
    }
}

impl std::fmt::Display for TorqueTimeout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let missed = u64::from(self.tolerance) + 1;
        let stop = if self.lockstep {
            let wait_s = ipc_types::contract::LOCKSTEP_TORQUE_TIMEOUT_NS as f64 / 1e9;
            format!(
                "no valid torque within the lockstep wait of {wait_s} s; the {} made a safe stop",
                self.driver
            )
        } else {
            format!(
                "no valid torque for {missed} cycles, over the tolerance of {}; the {} made a safe stop",
                self.tolerance, self.driver
            )
        };
        let Some(gap) = self.gap else {
            return write!(f, "controller stopped answering: {stop}");
        };
        let ms = gap.to_ns.saturating_sub(gap.from_ns) as f64 / 1e6;
        let Some(e) = self.evidence else {
            return write!(f, "controller stopped answering for {ms:.1} ms at t = {:.3} s: {stop}", gap.at_s);
        };
        let gap_ns = gap.to_ns.saturating_sub(gap.from_ns);
        let core = e.core.map_or("its core".to_string(), |c| format!("core {c}"));
        let steal = e.steal_ns as f64 / 1e6;
        let queue = e.run_delay_ns.map_or("unknown".to_string(), |d| format!("{:.1} ms", d as f64 / 1e6));
        if self.host_kept_it_off() {
            let who = if e.steal_ns >= e.run_delay_ns.unwrap_or(0) {
                "the host"
            } else {
                "another task of this machine"
            };
            write!(
                f,
                "{who} kept the controller's {core} for {ms:.1} ms at t = {:.3} s (steal {steal:.1} ms, run queue {queue}): {stop}",
                gap.at_s
            )
        } else if e.was_running(gap_ns) {
            let on = e.on_cpu_ns.unwrap_or(0) as f64 / 1e6;
            write!(
                f,
                "controller stopped answering for {ms:.1} ms at t = {:.3} s although it ran {on:.1} ms on {core} meanwhile: {stop}",
                gap.at_s
            )
        } else {
            write!(
                f,
                "controller stopped answering for {ms:.1} ms at t = {:.3} s: it was off {core}, but neither the host (steal {steal:.1} ms) nor another task (run queue {queue}) kept it off: {stop}",
                gap.at_s
            )
        }
    }
}

impl std::fmt::Display for AbortReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AbortReason::TooManyConstraints { active, redundancy, named } => {
                write!(
                    f,
                    "c > r: {active} active constraints exceed the redundancy r = {redundancy} ({named})"
                )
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
            AbortReason::TorqueTimeout(t) => write!(f, "{t}"),
            AbortReason::SupervisorStalled { ms } => {
                write!(f, "the supervisor stalled for {ms} ms (stopped or starved of CPU); its peers braked and left")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_model::links::LinkSegments;
    use arm_model::Vec2;

    /// A disk whose SOI reaches the middle of `link` at the configuration `q`.
    fn beside(arm: &PlanarArm<4>, q: &Joints<4>, link: usize) -> Obstacle {
        let pose = arm.pose(q);
        let middle = pose.start(link) + pose.axis(link) * 0.5 * pose.length(link);
        let normal = Vec2::new(-pose.axis(link).y, pose.axis(link).x);
        Obstacle::disk(middle + normal * 0.2, 0.1, 0.3)
    }

    /// c counts the equality always, and the limits and obstacles when active; an abort
    /// names each of them.
    #[test]
    fn c_counts_both_kinds_and_the_abort_names_them() {
        let mut s = Scenario::resolve("wrap-oriented").unwrap();
        s.joint_limits = Scenario::resolve("limits").unwrap().joint_limits;
        let mut monitor = SafetyMonitor::<4>::of_scenario(&s);
        let arm = PlanarArm { lengths: s.lengths() };
        let q = Joints::<4>::from_column_slice(&s.arm.theta0);
        let qd = Joints::zeros();
        let seen = monitor.observe(0.0, &q, &qd, &[]);
        assert_eq!((seen.active, seen.over_redundancy), (1, false));
        assert!((seen.z[0] - q.sum()).abs() < 1e-12 && seen.z_d[0] != 0.0);
        // Joint 1 starts at -0.313 rad, 0.213 rad from its -0.1 rad limit.
        assert!((seen.limit_margin[0] - 0.213).abs() < 1e-9, "{:?}", seen.limit_margin);

        let one = [beside(&arm, &q, 0)];
        assert_eq!(monitor.observe(0.0, &q, &qd, &one).active, 2);
        // Joint 1 inside its layer, and a second disk: c = 4 > r = 2.
        let mut q = q;
        q[0] = -0.15;
        let two = [beside(&arm, &q, 0), beside(&arm, &q, 2)];
        let seen = monitor.observe(0.0, &q, &qd, &two);
        assert_eq!((seen.active, seen.over_redundancy), (4, true));
        let why = monitor.too_many().to_string();
        assert_eq!(
            why,
            "c > r: 4 active constraints exceed the redundancy r = 2 (link 4's absolute angle held, \
             link 1 in obstacle 1's SOI, link 3 in obstacle 2's SOI, joint 1 at its upper limit)"
        );
    }

    #[test]
    fn a_stop_for_missing_torques_names_who_kept_the_answer_from_coming() {
        use crate::host_watch::HostEvidence;
        const MS: u64 = 1_000_000;
        let gap = GapSeen { from_ns: 100 * MS, to_ns: 125 * MS, at_s: 3.41 };
        let evidence = |steal_ms: u64, run_delay_ms: u64, on_cpu_ms: u64| HostEvidence {
            core: Some(1),
            window_ns: 40 * MS,
            steal_ns: steal_ms * MS,
            steal_resolution_ns: 10 * MS,
            run_delay_ns: Some(run_delay_ms * MS),
            on_cpu_ns: Some(on_cpu_ms * MS),
        };
        let stop = |evidence| {
            let t =
                TorqueTimeout { driver: "plant", tolerance: 20, lockstep: false, gap: Some(gap), evidence };
            (t.host_kept_it_off(), t.to_string())
        };
        let tail = "no valid torque for 21 cycles, over the tolerance of 20; the plant made a safe stop";
        let (host, text) = stop(Some(evidence(30, 0, 1)));
        assert!(host, "{text}");
        assert_eq!(
            text,
            format!("the host kept the controller's core 1 for 25.0 ms at t = 3.410 s (steal 30.0 ms, run queue 0.0 ms): {tail}")
        );
        let (host, text) = stop(Some(evidence(0, 20, 1)));
        assert!(
            host && text.starts_with("another task of this machine kept the controller's core 1"),
            "{text}"
        );
        // One tick of steal is within /proc/stat's rounding: it blames no one.
        let (host, text) = stop(Some(evidence(10, 0, 0)));
        assert!(!host && text.contains("neither the host (steal 10.0 ms)"), "{text}");
        let (host, text) = stop(Some(evidence(0, 0, 24)));
        assert!(!host && text.contains("although it ran 24.0 ms on core 1 meanwhile"), "{text}");
        let (host, text) = stop(None);
        assert!(!host);
        assert_eq!(text, format!("controller stopped answering for 25.0 ms at t = 3.410 s: {tail}"));
    }
}
