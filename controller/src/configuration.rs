//! Configuration control with obstacle avoidance, Sections II-III of the paper.
//!
//! The end-effector task X is tracked by one adaptive law of dimension m = D, (9)-(10):
//! m = 2 for the paper's planar arms, m = 3 (end-effector position) for spatial ones.
//! Every (link, obstacle) pair whose critical point enters the SOI becomes an
//! inequality constraint with its own scalar adaptive law, (13)-(14), started from zero
//! when the pair enters and dropped when it leaves; so the constraint vector has
//! whatever dimension the active set has. Forces map to torques by (11):
//! T = J_e' F_e + J_c' F_c.

use crate::adaptive::{AdaptiveLaw, Sample, Weights};
use arm_model::constraints::{disregard, link_obstacle_pairs, Inequality, Pairs, SoiGrowth};
pub use arm_model::equality::{EqualityTask, MAX_EQUALITIES};
use arm_model::joint_limits::{JointLimits, Side};
use arm_model::kinematics::PlanarArm;
use arm_model::links::{Kinematics, LinkSegments};
use arm_model::obstacle::Obstacle;
use arm_model::path::PathSample;
use arm_model::path::Trajectory;
use arm_model::scenario::{AdaptiveGains, Avoidance, ControllerGains, Scenario, Structure};
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::{Joints, MAX_OBSTACLES};
use arrayvec::ArrayVec;
use nalgebra::{SMatrix, SVector, Vector1};

/// What one control step produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlOutput<const N: usize, const D: usize = 2> {
    pub tau: Joints<N>,
    /// c, the number of active constraints this step.
    pub active: usize,
    /// The end-effector position X and its desired value X_d.
    pub x: SVector<f64, D>,
    pub x_d: SVector<f64, D>,
}

impl<const N: usize, const D: usize> ControlOutput<N, D> {
    /// c > r: more constraints active than the arm has redundancy (r = n - m). The
    /// torque cannot meet them all, so it is not applied: the controller brakes in this
    /// very cycle, whoever else sees it and when (the supervisor's abort follows, from
    /// its own count of the same state). Every mode then brakes at the same cycle.
    pub fn over_redundancy(&self) -> bool {
        self.active > N - D
    }
}

/// The gains and timing of a controller, whatever arm it drives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerSettings {
    /// The sample period, s: the adaptive law's integration step.
    pub period: f64,
    pub end_effector: AdaptiveGains,
    pub constraint: AdaptiveGains,
    pub growth: SoiGrowth,
    /// `[avoidance] enabled`: off, the obstacles exert no constraint force.
    pub avoid: bool,
    /// One law on Y = [X; Z], or one per task.
    pub structure: Structure,
}

/// Adaptive configuration controller for an `N`-joint arm `K` whose end-effector
/// moves in `D` dimensions (the planar arm by default). Holds only fixed-size state:
/// a step allocates nothing.
#[derive(Debug, Clone)]
pub struct ConfigurationController<const N: usize, const D: usize = 2, K = PlanarArm<N>> {
    arm: K,
    settings: ControllerSettings,
    desired: Trajectory<D>,
    end_effector: AdaptiveLaw<D>,
    /// The centralized law on Y = [X; Z] (`Structure::Centralized`), X in its first D
    /// coordinates, the equalities' Z in the next, the rest unused.
    central: AdaptiveLaw<Y_MAX>,
    /// One adaptive state per (link, obstacle) pair while it is active.
    constraint: [[Option<AdaptiveLaw<1>>; MAX_OBSTACLES]; N],
    pairs: Pairs<N, D>,
    /// The equality constraints Z = g(theta) -> Z_d(t), each with its own law.
    equalities: ArrayVec<(EqualityTask, AdaptiveLaw<1>), MAX_EQUALITIES>,
    /// Joint limits, kept as inequality constraints with the constraint gains.
    limits: Option<JointLimits<N>>,
    /// One adaptive state per joint while its limit is active, and which limit it is.
    limit_law: [Option<AdaptiveLaw<1>>; N],
    limit_side: [Side; N],
}

impl ControllerSettings {
    /// A scenario file's period, gains and avoidance, planar or spatial.
    pub fn of(period: f64, gains: &ControllerGains, avoidance: &Avoidance) -> Self {
        ControllerSettings {
            period,
            end_effector: gains.end_effector,
            constraint: gains.constraint,
            growth: avoidance.growth(),
            avoid: avoidance.enabled,
            structure: gains.structure,
        }
    }
}

impl<const N: usize> ConfigurationController<N> {
    /// The controller a scenario describes, with its equality constraints and joint
    /// limits; `N` must equal its link count.
    pub fn from_scenario(s: &Scenario) -> Self {
        let settings = ControllerSettings::of(s.period_s, &s.controller, &s.avoidance);
        ConfigurationController::new(PlanarArm { lengths: s.lengths() }, s.desired, settings)
            .with_constraints(s.equality_tasks(), s.joint_limits())
    }
}

impl<const N: usize> ConfigurationController<N, 3, SpatialArm<N>> {
    /// The controller a spatial scenario describes, with its equality constraints and
    /// joint limits; `None` if `N` is not its joint count.
    pub fn from_spatial_scenario(s: &SpatialScenario) -> Option<Self> {
        let settings = ControllerSettings::of(s.period_s, &s.controller, &s.avoidance);
        Some(
            ConfigurationController::new(s.spatial_arm::<N>()?, s.desired, settings)
                .with_constraints(s.equality_tasks(), s.joint_limits()),
        )
    }
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> ConfigurationController<N, D, K> {
    /// A controller for `arm` tracking `desired`, all gains zero.
    pub fn new(arm: K, desired: Trajectory<D>, settings: ControllerSettings) -> Self {
        ConfigurationController {
            arm,
            settings,
            desired,
            end_effector: AdaptiveLaw::new(),
            central: AdaptiveLaw::new(),
            constraint: [[None; MAX_OBSTACLES]; N],
            pairs: Pairs::new(),
            equalities: ArrayVec::new(),
            limits: None,
            limit_law: [None; N],
            limit_side: [Side::Lower; N],
        }
    }

    /// A scenario's equality constraints (at most [`MAX_EQUALITIES`]; a checked scenario
    /// has at most r of them) and joint limits.
    fn with_constraints(
        mut self,
        tasks: impl Iterator<Item = EqualityTask>,
        limits: Option<JointLimits<N>>,
    ) -> Self {
        self.equalities.extend(tasks.take(MAX_EQUALITIES).map(|t| (t, AdaptiveLaw::new())));
        self.limits = limits;
        self
    }

    /// Keeps every joint inside `limits`, as inequality constraints.
    pub fn with_limits(mut self, limits: JointLimits<N>) -> Self {
        self.limits = Some(limits);
        self
    }

    /// Adds an equality constraint, its law's gains starting from zero. `None` (and
    /// nothing added) when the controller holds [`MAX_EQUALITIES`] already.
    pub fn with_equality(mut self, task: EqualityTask) -> Option<Self> {
        self.equalities.try_push((task, AdaptiveLaw::new())).ok()?;
        Some(self)
    }

    /// The equality constraints, in the order they were added.
    pub fn equalities(&self) -> impl Iterator<Item = &EqualityTask> {
        self.equalities.iter().map(|(task, _)| task)
    }

    /// The (link, obstacle) pairs of the last step, with their constraint terms.
    pub fn pairs(&self) -> &Pairs<N, D> {
        &self.pairs
    }

    /// One control step at sim time `t` from the measured joint state and the
    /// obstacles as they are at `t`.
    pub fn step(
        &mut self,
        t: f64,
        q: &Joints<N>,
        qd: &Joints<N>,
        obstacles: &[Obstacle<D>],
    ) -> ControlOutput<N, D> {
        let pose = self.arm.pose(q);
        let desired = self.desired.sample(t);
        let period = self.settings.period;

        // The end-effector task and the equality constraints, (9)-(11).
        let mut tau = match self.settings.structure {
            Structure::Decentralized => self.per_task(t, &pose, q, qd, &desired),
            Structure::Centralized => self.centralized(t, &pose, q, qd, &desired),
        };

        // Constraints, (13)-(14), and (11)'s second term row by row.
        link_obstacle_pairs(&pose, qd, obstacles, self.settings.growth, &mut self.pairs);
        if !self.settings.avoid {
            disregard(&mut self.pairs);
        }
        // Obstacles gone from the set leave their pairs' SOIs too.
        for row in &mut self.constraint {
            row.iter_mut().skip(obstacles.len()).for_each(|slot| *slot = None);
        }
        // Every equality constraint is always active: each takes a degree of redundancy.
        let mut active = self.equalities.len();
        let gains = &self.settings.constraint;
        for p in &self.pairs {
            if let Some(f_c) = inequality_force(&mut self.constraint[p.link][p.obstacle], p, gains, period) {
                active += 1;
                tau += p.jacobian.transpose() * f_c;
            }
        }

        // Joint limits, the same inequality law: the row is +-e_j, so (11) adds the
        // force to joint j's torque alone.
        if let Some(limits) = &self.limits {
            for j in 0..N {
                let term = limits.term(j, q, qd);
                // A law belongs to one limit: the other side's starts afresh.
                if self.limit_side[j] != term.side {
                    (self.limit_law[j], self.limit_side[j]) = (None, term.side);
                }
                if let Some(f_c) = inequality_force(&mut self.limit_law[j], &term, gains, period) {
                    active += 1;
                    tau[j] += term.sign * f_c;
                }
            }
        }
        ControlOutput { tau, active, x: pose.tip(), x_d: desired.p }
    }
}

/// The dimension of the centralized law's Y = [X; Z]: a spatial end-effector's three
/// coordinates and the most equality constraints a controller holds.
pub const Y_MAX: usize = 3 + MAX_EQUALITIES;

impl<const N: usize, const D: usize, K: Kinematics<D, N>> ConfigurationController<N, D, K> {
    /// Decentralized, (9)-(10) per task: the end-effector's law on E = X_d - X, and each
    /// equality's on its E = Z_d - Z; (11) maps each force by its own rows.
    fn per_task(
        &mut self,
        t: f64,
        pose: &K::Pose,
        q: &Joints<N>,
        qd: &Joints<N>,
        desired: &PathSample<D>,
    ) -> Joints<N> {
        let (je, tip, period) = (pose.tip_jacobian(), pose.tip(), self.settings.period);
        let sample = Sample {
            e: desired.p - tip,
            e_dot: desired.v - je * qd,
            y_d: desired.p,
            y_d_dot: desired.v,
            y_d_ddot: desired.a,
        };
        let f_e = self.end_effector.force(&self.settings.end_effector, &sample, period);
        // (11), first term.
        let mut tau = je.transpose() * f_e;

        // Equality constraints, Section II: each row of Z = g(theta) tracks Z_d(t) with
        // the law (9)-(10) and its feed-forward, E = Z_d - Z; (11) maps F_z by its row.
        for (task, law) in &mut self.equalities {
            let (sample, row) = equality_sample(task, t, pose, q, qd);
            let f_z = law.force(&task.gains, &sample, period)[0];
            tau += row.transpose() * f_z;
        }
        tau
    }

    /// Centralized, the paper's main form: one law (9)-(10) on E = Y_d - Y with
    /// Y = [X; Z], the end-effector's k and h, W_p and W_v diagonal with each
    /// coordinate's own task's weights; (11) maps F by J_Y = [J_e; the equalities' rows].
    /// The coordinates past the last equality stay zero and give no force.
    fn centralized(
        &mut self,
        t: f64,
        pose: &K::Pose,
        q: &Joints<N>,
        qd: &Joints<N>,
        desired: &PathSample<D>,
    ) -> Joints<N> {
        let (je, tip, ee) = (pose.tip_jacobian(), pose.tip(), self.settings.end_effector);
        let mut s = Sample::<Y_MAX>::zero();
        let mut w = Weights { wp: SVector::zeros(), wv: SVector::zeros() };
        let mut jy = SMatrix::<f64, Y_MAX, N>::zeros();
        let x_dot = je * qd;
        for i in 0..D {
            s.e[i] = desired.p[i] - tip[i];
            s.e_dot[i] = desired.v[i] - x_dot[i];
            (s.y_d[i], s.y_d_dot[i], s.y_d_ddot[i]) = (desired.p[i], desired.v[i], desired.a[i]);
            (w.wp[i], w.wv[i]) = (ee.wp, ee.wv);
            jy.row_mut(i).copy_from(&je.row(i));
        }
        for (j, (task, _)) in self.equalities.iter().enumerate() {
            let (i, (z, row)) = (D + j, equality_sample(task, t, pose, q, qd));
            (s.e[i], s.e_dot[i]) = (z.e[0], z.e_dot[0]);
            (s.y_d[i], s.y_d_dot[i], s.y_d_ddot[i]) = (z.y_d[0], z.y_d_dot[0], z.y_d_ddot[0]);
            (w.wp[i], w.wv[i]) = (task.gains.wp, task.gains.wv);
            jy.row_mut(i).copy_from(&row);
        }
        let f = self.central.weighted_force(&ee, &w, &s, self.settings.period);
        jy.transpose() * f
    }
}

/// What an equality constraint's law sees, E = Z_d - Z with its rate and Z_d's
/// derivatives (Section II, with the feed-forward), and its Jacobian row.
fn equality_sample<const N: usize, const D: usize>(
    task: &EqualityTask,
    t: f64,
    pose: &impl LinkSegments<D, N>,
    q: &Joints<N>,
    qd: &Joints<N>,
) -> (Sample<1>, SMatrix<f64, 1, N>) {
    let g = task.function.evaluate(pose, q);
    let z_d = task.desired.sample(t);
    let sample = Sample {
        e: Vector1::new(z_d.p[0] - g.z),
        e_dot: Vector1::new(z_d.v[0] - (g.row * qd)[0]),
        y_d: z_d.p,
        y_d_dot: z_d.v,
        y_d_ddot: z_d.a,
    };
    (sample, g.row)
}

/// One inequality constraint's force, (13)-(14): its own scalar law's, started from zero
/// when it becomes active; `None`, and the law dropped, while it is not.
fn inequality_force(
    law: &mut Option<AdaptiveLaw<1>>,
    constraint: &impl Inequality,
    gains: &AdaptiveGains,
    period: f64,
) -> Option<f64> {
    if !constraint.is_active() {
        *law = None;
        return None;
    }
    let law = law.get_or_insert_with(AdaptiveLaw::new);
    let s = Sample::feedback(Vector1::new(constraint.error()), Vector1::new(constraint.error_rate()));
    Some(law.force(gains, &s, period)[0])
}

/// The torque that brings the arm to rest: pure joint damping.
pub fn braking_torque<const N: usize>(qd: &Joints<N>, damping: f64) -> Joints<N> {
    -qd * damping
}

#[cfg(test)]
mod tests {
    use super::*;
    use arm_model::Vec2;

    fn wrap() -> Scenario {
        Scenario::resolve("paper-exact/wrap").unwrap()
    }

    #[test]
    fn no_torque_at_the_first_sample_since_all_gains_start_at_zero() {
        let s = wrap();
        let mut c = ConfigurationController::<4>::from_scenario(&s);
        let q = Joints::<4>::from_column_slice(&s.arm.theta0);
        let out = c.step(0.0, &q, &Joints::zeros(), &[]);
        assert_eq!(out.tau, Joints::<4>::zeros());
        assert_eq!(out.active, 0);
    }

    /// With no equality constraint Y is X: the centralized law is the end-effector's,
    /// torque for torque (its unused coordinates add nothing), obstacles included.
    #[test]
    fn without_equalities_the_centralized_law_is_the_end_effectors() {
        let mut s = wrap();
        let mut per_task = ConfigurationController::<4>::from_scenario(&s);
        s.controller.structure = Structure::Centralized;
        let mut central = ConfigurationController::<4>::from_scenario(&s);
        let o = [Obstacle::disk(Vec2::new(1.5, 0.6), 0.4, 0.7)];
        let (mut q, qd) = (Joints::<4>::from_column_slice(&s.arm.theta0), Joints::<4>::from_element(0.1));
        for k in 0..50 {
            let t = k as f64 * 1e-3;
            let (a, b) = (central.step(t, &q, &qd, &o), per_task.step(t, &q, &qd, &o));
            assert_eq!(a, b, "step {k}");
            q += qd * 1e-3;
        }
    }

    /// Avoidance off, an obstacle deep in the SOI changes nothing: the torques are those
    /// of no obstacle at all, and no constraint is active.
    #[test]
    fn with_avoidance_off_an_obstacle_exerts_no_force() {
        let mut s = wrap();
        s.avoidance.enabled = false;
        let (mut off, mut none) = (
            ConfigurationController::<4>::from_scenario(&s),
            ConfigurationController::<4>::from_scenario(&s),
        );
        let q = Joints::<4>::zeros();
        let o = [Obstacle::disk(Vec2::new(1.5, 0.6), 0.4, 0.7)];
        for k in 0..5 {
            let t = k as f64 * 1e-3;
            let (a, b) = (off.step(t, &q, &Joints::zeros(), &o), none.step(t, &q, &Joints::zeros(), &[]));
            assert_eq!((a.tau, a.active), (b.tau, 0));
        }
        assert!(off.pairs().iter().any(|p| p.g < 0.0), "the obstacle is inside an SOI, measured");
    }

    /// With a constraint active, its row pushes the link away from the obstacle: the
    /// torque's effect on g (J_c tau) is positive.
    #[test]
    fn an_active_constraint_pushes_the_link_out_of_the_soi() {
        let s = wrap();
        let mut c = ConfigurationController::<4>::from_scenario(&s);
        let q = Joints::<4>::zeros();
        let o = [Obstacle::disk(Vec2::new(1.5, 0.6), 0.4, 0.7)];
        let mut tau = Joints::<4>::zeros();
        for k in 0..3 {
            tau = c.step(k as f64 * 1e-3, &q, &Joints::zeros(), &o).tau;
        }
        let row = c.pairs().iter().find(|p| p.is_active()).unwrap().jacobian;
        let x_free = {
            let mut c2 = ConfigurationController::<4>::from_scenario(&s);
            let mut t2 = Joints::<4>::zeros();
            for k in 0..3 {
                t2 = c2.step(k as f64 * 1e-3, &q, &Joints::zeros(), &[]).tau;
            }
            t2
        };
        assert!((row * (tau - x_free))[0] > 0.0);
    }

    /// A pair that leaves the SOI loses its adaptive state; when it comes back, its
    /// gains start again from zero.
    #[test]
    fn constraint_state_restarts_from_zero_on_reentry() {
        let s = wrap();
        let q = Joints::<4>::zeros();
        let inside = [Obstacle::disk(Vec2::new(1.5, 0.6), 0.4, 0.7)];
        let mut c = ConfigurationController::<4>::from_scenario(&s);
        let first = c.step(0.0, &q, &Joints::zeros(), &inside).tau;
        for k in 1..50 {
            c.step(k as f64 * 1e-3, &q, &Joints::zeros(), &inside);
        }
        c.step(0.05, &q, &Joints::zeros(), &[]);
        assert!(c.constraint.iter().flatten().all(|s| s.is_none()));
        let mut fresh = ConfigurationController::<4>::from_scenario(&s);
        // Same end-effector history for both, so only the constraint part can differ.
        fresh.end_effector = c.end_effector;
        let again = c.step(0.051, &q, &Joints::zeros(), &inside).tau;
        let reference = fresh.step(0.051, &q, &Joints::zeros(), &inside).tau;
        assert_eq!(again, reference);
        assert_eq!(first, Joints::<4>::zeros());
    }
}
