//! Equations of motion of a spatial serial arm of revolute joints (docs/architecture.md,
//! "Spatial arms", item 4): T = H(q) q'' + V(q, q') + G(q) + C q', for the chain and
//! URDF inertials `arm_model::spatial` and `arm_model::urdf` give, with gravity.
//!
//! Two independent computations of H: the composite-rigid-body algorithm (the one the
//! simulator uses), and recursive Newton-Euler with unit accelerations (the one the
//! tests hold it against). Everything is in base-frame coordinates, on the stack.

use crate::simulator::Dynamics;
use arm_model::spatial::{Chain, SpatialPose, Vec3};
use arm_model::urdf::{Inertial, UrdfArm};
use arm_model::Joints;
use nalgebra::{Matrix3, SMatrix};

/// Mass properties, friction and gravity of an `N`-joint spatial arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialDynamics<const N: usize> {
    pub chain: Chain<N>,
    /// The body each joint turns, in its link's frame.
    pub inertials: [Inertial; N],
    /// Joint viscous friction, the diagonal of C.
    pub friction: [f64; N],
    /// Gravitational acceleration in the base frame, m/s^2 (e.g. (0, 0, -9.81)).
    pub gravity: Vec3,
}

/// One link's mass properties and motion, in the base frame.
#[derive(Clone, Copy)]
struct Body {
    /// Joint origin and axis.
    origin: Vec3,
    axis: Vec3,
    mass: f64,
    com: Vec3,
    /// Inertia about the centre of mass.
    inertia: Matrix3<f64>,
}

impl<const N: usize> SpatialDynamics<N> {
    pub fn new(chain: Chain<N>, inertials: [Inertial; N], friction: [f64; N], gravity: Vec3) -> Self {
        SpatialDynamics { chain, inertials, friction, gravity }
    }

    /// The arm a URDF describes, or `None` unless it has exactly `N` moving joints.
    pub fn from_urdf(arm: &UrdfArm, friction: [f64; N], gravity: Vec3) -> Option<Self> {
        let inertials: [Inertial; N] = arm.inertials.as_slice().try_into().ok()?;
        Some(Self::new(arm.chain::<N>()?, inertials, friction, gravity))
    }

    fn bodies(&self, pose: &SpatialPose<N>) -> [Body; N] {
        core::array::from_fn(|i| {
            let (frame, b) = (&pose.frame[i], &self.inertials[i]);
            let r = frame.rotation.to_rotation_matrix().into_inner();
            Body {
                origin: pose.joint_origin(i),
                axis: pose.joint_axis(&self.chain, i),
                mass: b.mass,
                com: pose.point(i, &b.com),
                inertia: r * b.inertia * r.transpose(),
            }
        })
    }

    /// Recursive Newton-Euler (Luh, Walker & Paul 1980; Featherstone, Rigid Body
    /// Dynamics Algorithms, table 5.1, here in base coordinates), with the base
    /// accelerating at -g so that gravity needs no term of its own.
    fn rnea(&self, q: &Joints<N>, qd: &Joints<N>, qdd: &Joints<N>, gravity: &Vec3) -> Joints<N> {
        let body = self.bodies(&self.chain.pose(q));
        // Outward: each link's angular velocity and acceleration, and the linear
        // acceleration of its centre of mass, from the joint it turns about.
        let mut force = [Vec3::zeros(); N];
        let mut moment = [Vec3::zeros(); N];
        let (mut w, mut dw, mut a) = (Vec3::zeros(), Vec3::zeros(), -gravity);
        let mut at = Vec3::zeros();
        for (i, b) in body.iter().enumerate() {
            // Joint i's origin is a point of the link before.
            let d = b.origin - at;
            a += dw.cross(&d) + w.cross(&w.cross(&d));
            at = b.origin;
            let turn = b.axis * qd[i];
            dw += b.axis * qdd[i] + w.cross(&turn);
            w += turn;
            let c = b.com - b.origin;
            let a_com = a + dw.cross(&c) + w.cross(&w.cross(&c));
            force[i] = a_com * b.mass;
            moment[i] = b.inertia * dw + w.cross(&(b.inertia * w));
        }
        // Inward: the force and the moment about its origin each joint transmits.
        let mut tau = Joints::<N>::zeros();
        let (mut f, mut n) = (Vec3::zeros(), Vec3::zeros());
        let mut next = Vec3::zeros();
        for (i, b) in body.iter().enumerate().rev() {
            n = moment[i] + (b.com - b.origin).cross(&force[i]) + n + (next - b.origin).cross(&f);
            f += force[i];
            next = b.origin;
            tau[i] = b.axis.dot(&n);
        }
        tau
    }

    /// The torques that give acceleration `qdd` at (`q`, `qd`), gravity included and
    /// friction excluded: H qdd + V + G.
    pub fn inverse_dynamics(&self, q: &Joints<N>, qd: &Joints<N>, qdd: &Joints<N>) -> Joints<N> {
        self.rnea(q, qd, qdd, &self.gravity)
    }

    /// H(q) by the composite-rigid-body algorithm (Featherstone, section 6.2): column i
    /// is the wrench that accelerates links i..N, as one rigid body, at unit rate about
    /// joint i, projected on the axes of joints 1..i. About N^2 / 2 products against
    /// the N RNEA passes of [`Self::mass_matrix_by_columns`].
    pub fn mass_matrix(&self, q: &Joints<N>) -> SMatrix<f64, N, N> {
        let body = self.bodies(&self.chain.pose(q));
        let mut h = SMatrix::<f64, N, N>::zeros();
        // The composite body's spatial inertia about the base origin: mass, first
        // moment m c and rotational inertia; about a common point they simply add.
        let (mut m, mut mc, mut io) = (0.0, Vec3::zeros(), Matrix3::zeros());
        for i in (0..N).rev() {
            let b = &body[i];
            m += b.mass;
            mc += b.com * b.mass;
            io +=
                b.inertia + (Matrix3::identity() * b.com.norm_squared() - b.com * b.com.transpose()) * b.mass;
            // Unit rate about joint i: angular acceleration z, the base origin's linear
            // acceleration z x (0 - o). Force and moment about the base origin:
            let (z, v0) = (b.axis, b.axis.cross(&-b.origin));
            let f = v0 * m + z.cross(&mc);
            let n0 = io * z + mc.cross(&v0);
            for j in 0..=i {
                // Joint j feels the moment about its own origin.
                let o = body[j].origin;
                h[(j, i)] = body[j].axis.dot(&(n0 - o.cross(&f)));
                h[(i, j)] = h[(j, i)];
            }
        }
        h
    }

    /// H(q) one column at a time, RNEA with unit acceleration, no velocity and no
    /// gravity: the independent check on [`Self::mass_matrix`].
    pub fn mass_matrix_by_columns(&self, q: &Joints<N>) -> SMatrix<f64, N, N> {
        let zero = Joints::<N>::zeros();
        let mut h = SMatrix::<f64, N, N>::zeros();
        for j in 0..N {
            let mut e = zero;
            e[j] = 1.0;
            h.set_column(j, &self.rnea(q, &zero, &e, &Vec3::zeros()));
        }
        h
    }

    /// Coriolis, centrifugal and gravity torques, V + G.
    pub fn bias(&self, q: &Joints<N>, qd: &Joints<N>) -> Joints<N> {
        self.rnea(q, qd, &Joints::zeros(), &self.gravity)
    }

    /// The torques that hold the arm still against gravity, G = dP/dq.
    pub fn gravity_torque(&self, q: &Joints<N>) -> Joints<N> {
        self.rnea(q, &Joints::zeros(), &Joints::zeros(), &self.gravity)
    }

    /// Kinetic energy, summed link by link from their velocities (not from H, so that
    /// it checks H too): m v_c^2 / 2 + w' I w / 2.
    pub fn kinetic_energy(&self, q: &Joints<N>, qd: &Joints<N>) -> f64 {
        let body = self.bodies(&self.chain.pose(q));
        let (mut w, mut v, mut at) = (Vec3::zeros(), Vec3::zeros(), Vec3::zeros());
        let mut energy = 0.0;
        for (i, b) in body.iter().enumerate() {
            v += w.cross(&(b.origin - at));
            at = b.origin;
            w += b.axis * qd[i];
            let v_com = v + w.cross(&(b.com - b.origin));
            energy += 0.5 * (b.mass * v_com.norm_squared() + w.dot(&(b.inertia * w)));
        }
        energy
    }

    /// Potential energy in gravity, -sum m_i g . c_i (zero at the base origin).
    pub fn potential_energy(&self, q: &Joints<N>) -> f64 {
        let pose = self.chain.pose(q);
        (0..N)
            .map(|i| -self.inertials[i].mass * self.gravity.dot(&pose.point(i, &self.inertials[i].com)))
            .sum()
    }
}

impl<const N: usize> Dynamics<N> for SpatialDynamics<N> {
    fn mass_matrix(&self, q: &Joints<N>) -> SMatrix<f64, N, N> {
        SpatialDynamics::mass_matrix(self, q)
    }
    fn bias(&self, q: &Joints<N>, qd: &Joints<N>) -> Joints<N> {
        SpatialDynamics::bias(self, q, qd)
    }
    fn friction(&self) -> &[f64; N] {
        &self.friction
    }
    fn kinetic_energy(&self, q: &Joints<N>, qd: &Joints<N>) -> f64 {
        SpatialDynamics::kinetic_energy(self, q, qd)
    }
    fn gravity_torque(&self, q: &Joints<N>) -> Joints<N> {
        SpatialDynamics::gravity_torque(self, q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::DynamicsFault;
    use crate::{ArmDynamics, Simulator};
    use arm_model::spatial::Revolute;

    const PANDA: &str = include_str!("../../scenarios/arms/panda.urdf");
    const G: Vec3 = Vec3::new(0.0, 0.0, -9.81);

    fn panda(gravity: Vec3) -> SpatialDynamics<7> {
        let arm = arm_model::urdf::read(PANDA, "panda_hand_tcp").unwrap();
        SpatialDynamics::from_urdf(&arm, [0.0; 7], gravity).unwrap()
    }

    /// A thin uniform rod along the link's x axis, from the joint to `length`.
    fn rod(mass: f64, length: f64) -> Inertial {
        let across = mass * length * length / 12.0;
        Inertial {
            mass,
            com: Vec3::new(0.5 * length, 0.0, 0.0),
            inertia: Matrix3::from_diagonal(&Vec3::new(0.0, across, across)),
        }
    }

    /// A 7-joint chain with axes and offsets in every direction and full inertia
    /// tensors off the axes (no symmetry to hide a sign error behind).
    fn crooked() -> SpatialDynamics<7> {
        let s = |k: f64| (1.3 * k + 0.4).sin();
        let joints = core::array::from_fn(|i| {
            let k = i as f64;
            Revolute::new(
                [0.2 * s(k), 0.15 * s(k + 1.0), 0.3 * s(k + 2.0)],
                [1.1 * s(k + 3.0), 0.7 * s(k + 4.0), 0.9 * s(k + 5.0)],
                [s(k + 6.0), s(k + 7.0), 0.5 + s(k + 8.0)],
            )
        });
        let inertials = core::array::from_fn(|i| {
            let k = i as f64;
            // Positive definite: a diagonal part plus a small symmetric one.
            let off = Matrix3::new(0.0, 0.01, -0.02, 0.01, 0.0, 0.015, -0.02, 0.015, 0.0) * s(k);
            Inertial {
                mass: 1.0 + 2.0 * s(k).abs(),
                com: Vec3::new(0.05 * s(k + 1.0), -0.04 * s(k + 2.0), 0.1 * s(k + 3.0)),
                inertia: Matrix3::from_diagonal(&Vec3::new(0.06, 0.05, 0.04)) + off,
            }
        });
        SpatialDynamics::new(Chain { joints }, inertials, [0.0; 7], Vec3::new(0.3, -1.2, -9.7))
    }

    fn states<const N: usize>() -> Vec<(Joints<N>, Joints<N>)> {
        (0..4)
            .map(|k| {
                let k = k as f64;
                (
                    Joints::<N>::from_fn(|i, _| 1.2 * (0.9 * i as f64 + 1.7 * k).sin()),
                    Joints::<N>::from_fn(|i, _| 1.5 * (0.6 * i as f64 - 1.1 * k + 0.3).cos()),
                )
            })
            .collect()
    }

    #[test]
    fn the_planar_chain_of_thin_rods_is_the_planar_arm() {
        let planar = ArmDynamics::<4>::thin_rods([1.0; 4], [10.0; 4], [0.0; 4]);
        let spatial =
            SpatialDynamics::new(Chain::planar(&[1.0; 4]), [rod(10.0, 1.0); 4], [0.0; 4], Vec3::zeros());
        let qdd = Joints::<4>::new(0.7, -1.3, 2.1, -0.4);
        for (q, qd) in states::<4>() {
            let (a, b) = (spatial.mass_matrix(&q), planar.mass_matrix(&q));
            assert!((a - b).abs().max() < 1e-9, "{q}: {a} vs {b}");
            let (a, b) = (spatial.inverse_dynamics(&q, &qd, &qdd), planar.inverse_dynamics(&q, &qd, &qdd));
            assert!((a - b).abs().max() < 1e-9, "{q}, {qd}: {a} vs {b}");
            let (a, b) = (spatial.kinetic_energy(&q, &qd), planar.kinetic_energy(&q, &qd));
            assert!((a - b).abs() < 1e-9 * b, "{a} vs {b}");
        }
    }

    fn composite_equals_columns<const N: usize>(arm: &SpatialDynamics<N>) {
        for (q, qd) in states::<N>() {
            let (crba, rnea) = (arm.mass_matrix(&q), arm.mass_matrix_by_columns(&q));
            assert!((crba - rnea).abs().max() < 1e-9, "{q}: {crba} vs {rnea}");
            assert!((crba - crba.transpose()).abs().max() < 1e-12);
            // Cholesky exists exactly for a positive definite matrix.
            assert!(crba.cholesky().is_some(), "not positive definite: {crba}");
            // And the energy summed link by link is qd' H qd / 2.
            let e = 0.5 * qd.dot(&(crba * qd));
            assert!((arm.kinetic_energy(&q, &qd) - e).abs() < 1e-9 * e);
        }
    }

    #[test]
    fn the_composite_rigid_body_mass_matrix_equals_newton_euler_columns() {
        composite_equals_columns(&panda(G));
        composite_equals_columns(&crooked());
    }

    /// Largest |E(t) - E(0)| / K(0) over `seconds` of free motion from `sim`, E the
    /// kinetic plus potential energy, K(0) the kinetic energy at the start (the
    /// potential's zero is arbitrary).
    fn energy_drift(mut sim: Simulator<7, SpatialDynamics<7>>, dt: f64, seconds: f64) -> f64 {
        let energy = |s: &Simulator<7, SpatialDynamics<7>>| s.kinetic_energy() + s.arm.potential_energy(&s.q);
        let (e0, k0, q0) = (energy(&sim), sim.kinetic_energy(), sim.q);
        let mut drift = 0.0f64;
        for _ in 0..(seconds / dt).round() as usize {
            sim.try_step(&Joints::zeros(), dt).unwrap();
            drift = drift.max((energy(&sim) - e0).abs() / k0);
        }
        assert!((sim.q - q0).norm() > 1.0, "the arm moved: {}", sim.q);
        drift
    }

    /// Gravity is conservative: with no torque and no friction, kinetic plus potential
    /// energy stays what it was, up to RK4's error. From this start (K(0) = 4.3 J) the
    /// unbraked arm falls and whips its wrist up to 88 rad/s; observed over 2 s, relative
    /// to K(0): 6.3e-5 at 2 ms, 3.0e-6 at 1 ms, 1.9e-7 at 0.5 ms, 1.2e-8 at 0.25 ms, the
    /// fourth order of RK4. A wrong Coriolis or gravity term would not shrink so.
    #[test]
    fn the_panda_in_gravity_conserves_its_energy() {
        let mut sim = Simulator::at_rest(panda(G), Joints::<7>::from([0.3, -0.4, 0.5, -2.0, 0.6, 1.2, -0.7]));
        sim.qd = Joints::<7>::from([1.0, -0.8, 1.2, 0.9, -1.5, 1.1, 2.0]);
        let (at_1ms, at_half) = (energy_drift(sim, 1e-3, 2.0), energy_drift(sim, 5e-4, 2.0));
        assert!(at_1ms < 1e-5, "relative drift {at_1ms:e} over 2 s at 1 ms");
        assert!(at_half < at_1ms / 8.0, "halving the step: {at_1ms:e} to {at_half:e}");
    }

    #[test]
    fn the_gravity_torque_is_the_gradient_of_the_potential_energy() {
        for arm in [panda(G), crooked()] {
            for (q, _) in states::<7>() {
                let g = arm.gravity_torque(&q);
                let h = 1e-6;
                for k in 0..7 {
                    let (mut up, mut down) = (q, q);
                    up[k] += h;
                    down[k] -= h;
                    let fd = (arm.potential_energy(&up) - arm.potential_energy(&down)) / (2.0 * h);
                    assert!((g[k] - fd).abs() < 1e-6 * (1.0 + fd.abs()), "joint {k}: {} vs {fd}", g[k]);
                }
            }
        }
    }

    #[test]
    fn forward_and_inverse_dynamics_agree_with_friction_and_gravity() {
        let mut arm = panda(G);
        arm.friction = [0.5, 0.4, 0.3, 0.3, 0.2, 0.2, 0.1];
        let tau = Joints::<7>::from([10.0, -20.0, 3.0, 8.0, -1.0, 0.5, 0.2]);
        for (q, qd) in states::<7>() {
            let qdd = arm.try_acceleration(&q, &qd, &tau).unwrap();
            let friction = Joints::<7>::from_fn(|i, _| arm.friction[i] * qd[i]);
            let back = arm.inverse_dynamics(&q, &qd, &qdd) + friction;
            assert!((back - tau).norm() < 1e-9 * tau.norm(), "{back} vs {tau}");
        }
    }

    #[test]
    fn a_massless_chain_is_a_singular_mass_matrix_not_a_panic() {
        let arm = SpatialDynamics::new(Chain::planar(&[1.0; 3]), [Inertial::zero(); 3], [0.0; 3], G);
        let q = Joints::<3>::new(0.1, 0.2, 0.3);
        let r = arm.try_acceleration(&q, &Joints::zeros(), &Joints::repeat(1.0));
        assert_eq!(r, Err(DynamicsFault::SingularMassMatrix));
        assert_eq!(arm.acceleration(&q, &Joints::zeros(), &Joints::repeat(1.0)), Joints::<3>::zeros());
        // Through the simulator: a named fault, the state left alone.
        let mut sim = Simulator::at_rest(arm, q);
        assert_eq!(sim.try_step(&Joints::zeros(), 1e-3), Err(DynamicsFault::SingularMassMatrix));
        assert_eq!(sim.q, q);
        // A single joint whose body lies on its axis (a rod along z turning about z,
        // no inertia about z): H is 1 x 1 and zero.
        let on_axis = Inertial { mass: 2.0, com: Vec3::new(0.0, 0.0, 0.5), inertia: Matrix3::zeros() };
        let arm = SpatialDynamics::new(Chain::planar(&[1.0]), [on_axis], [0.0], G);
        let r = arm.try_acceleration(&Joints::<1>::zeros(), &Joints::zeros(), &Joints::repeat(1.0));
        assert_eq!(r, Err(DynamicsFault::SingularMassMatrix));
    }

    #[test]
    fn a_non_finite_inertial_names_the_mass_matrix_entry() {
        let mut arm = crooked();
        arm.inertials[4].inertia[(0, 0)] = f64::NAN;
        let r = arm.try_acceleration(&Joints::zeros(), &Joints::zeros(), &Joints::zeros());
        assert!(matches!(r, Err(DynamicsFault::NonFiniteMassMatrix { .. })), "{r:?}");
    }

    #[test]
    fn a_urdf_of_another_joint_count_is_refused() {
        let arm = arm_model::urdf::read(PANDA, "panda_hand_tcp").unwrap();
        assert!(SpatialDynamics::<6>::from_urdf(&arm, [0.0; 6], G).is_none());
        assert!(SpatialDynamics::<8>::from_urdf(&arm, [0.0; 8], G).is_none());
        // Up to link 4 it is a 4-joint arm.
        let four = arm_model::urdf::read(PANDA, "panda_link4").unwrap();
        assert!(SpatialDynamics::<4>::from_urdf(&four, [0.0; 4], G).is_some());
    }
}
