//! What the stack observes of an arm's state, independently of the controller: the
//! clearances, c (the active constraints: every equality, the active obstacle and
//! joint-limit constraints) and whether c > r, the equality errors and the limit
//! margins (Section III). The supervisor's abort policy acts on it, and a run's record
//! is rebuilt through it.
//!
//! It computes the active set with the same functions the controller uses
//! ([`crate::constraints`]), so the two can never disagree about what "active" means.

use crate::constraints::{
    active_count, disregard, link_clearances, link_obstacle_pairs, min_clearance, Inequality, Pairs,
};
use crate::equality::{EqualityTask, KinematicFunction, MAX_EQUALITIES};
use crate::joint_limits::{JointLimits, Side};
use crate::kinematics::PlanarArm;
use crate::links::Kinematics;
use crate::obstacle::Obstacle;
use crate::path::Trajectory;
use crate::scenario::{Avoidance, Scenario};
use crate::spatial::SpatialArm;
use crate::spatial_scenario::SpatialScenario;
use crate::{Joints, MAX_LINKS};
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
    avoidance: Avoidance,
    redundancy: usize,
    pairs: Pairs<N, D>,
    equalities: ArrayVec<(KinematicFunction, Trajectory<1>), MAX_EQUALITIES>,
    /// Kept as constraints: counted in c when active.
    limits: Option<JointLimits<N>>,
    /// Which limit of each joint was active at the last observation.
    limit_active: [Option<Side>; N],
}

impl<const N: usize> SafetyMonitor<N> {
    pub fn new(lengths: [f64; N], avoidance: Avoidance, redundancy: usize) -> Self {
        SafetyMonitor::of_arm(PlanarArm { lengths }, avoidance, redundancy)
    }

    /// The monitor of a planar scenario's run: its obstacles, equality constraints and
    /// joint limits. `N` must be its link count.
    pub fn of_scenario(s: &Scenario) -> Self {
        SafetyMonitor::new(s.lengths(), s.avoidance, s.redundancy())
            .with_constraints(s.equality_tasks(), s.joint_limits())
    }
}

impl<const N: usize> SafetyMonitor<N, 3, SpatialArm<N>> {
    /// The monitor of a spatial scenario's run; `None` if `N` is not its joint count.
    pub fn of_spatial(s: &SpatialScenario) -> Option<Self> {
        let monitor = SafetyMonitor::of_arm(s.spatial_arm::<N>()?, s.avoidance, s.redundancy());
        Some(monitor.with_constraints(s.equality_tasks(), s.joint_limits()))
    }
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> SafetyMonitor<N, D, K> {
    pub fn of_arm(arm: K, avoidance: Avoidance, redundancy: usize) -> Self {
        SafetyMonitor {
            arm,
            avoidance,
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

    /// Whether the obstacles are constraints (`[avoidance] enabled`), or only measured.
    pub fn avoiding(&self) -> bool {
        self.avoidance.enabled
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
        link_obstacle_pairs(&pose, qd, obstacles, self.avoidance.growth(), &mut self.pairs);
        if !self.avoidance.enabled {
            disregard(&mut self.pairs);
        }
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

    /// What the last observation's c > r consisted of: the constraints, named.
    pub fn too_many(&self) -> TooMany {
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
        TooMany { active: named.list.len() + named.more, redundancy: self.redundancy, named }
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

/// c > r: the active set that exceeded the redundancy, as an abort names it.
#[derive(Debug, Clone, PartialEq)]
pub struct TooMany {
    pub active: usize,
    pub redundancy: usize,
    pub named: ActiveConstraints,
}

impl std::fmt::Display for TooMany {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let TooMany { active, redundancy, named } = self;
        write!(f, "c > r: {active} active constraints exceed the redundancy r = {redundancy} ({named})")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::links::LinkSegments;
    use crate::Vec2;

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
}
