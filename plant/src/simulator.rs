//! One control period of the simulated arm: RK4 with the torque held constant
//! (zero-order hold) over the step, for any equations of motion ([`Dynamics`]): the
//! planar arm of thin rods and the spatial arm from a URDF share one integrator.

use crate::dynamics::{ArmDynamics, DynamicsFault, MAX_STATE_ABS};
use arm_model::Joints;
use nalgebra::SMatrix;

/// The equations of motion of an `N`-joint arm, T = H(q) q'' + V(q, q') + C q' (the
/// paper's (25), gravity in V), as the simulator needs them. Forward dynamics is written
/// once, here, for every arm.
pub trait Dynamics<const N: usize> {
    /// H(q).
    fn mass_matrix(&self, q: &Joints<N>) -> SMatrix<f64, N, N>;
    /// V(q, q'): Coriolis, centrifugal and gravity torques.
    fn bias(&self, q: &Joints<N>, qd: &Joints<N>) -> Joints<N>;
    /// The diagonal of C: each joint's viscous friction.
    fn friction(&self) -> &[f64; N];
    fn kinetic_energy(&self, q: &Joints<N>, qd: &Joints<N>) -> f64;
    /// G(q), the torque that holds the arm against gravity: none for the paper's planar
    /// arms.
    fn gravity_torque(&self, _q: &Joints<N>) -> Joints<N> {
        Joints::zeros()
    }

    /// q'' = H^-1 (T - V - C q'), or the fault that makes it meaningless: a mass matrix
    /// not finite or not positive definite, or an acceleration not finite.
    fn try_acceleration(
        &self,
        q: &Joints<N>,
        qd: &Joints<N>,
        tau: &Joints<N>,
    ) -> Result<Joints<N>, DynamicsFault> {
        let c = self.friction();
        let friction = Joints::<N>::from_fn(|i, _| c[i] * qd[i]);
        solve_acceleration(self.mass_matrix(q), &(tau - self.bias(q, qd) - friction))
    }

    /// q'', with zero standing in for a fault.
    fn acceleration(&self, q: &Joints<N>, qd: &Joints<N>, tau: &Joints<N>) -> Joints<N> {
        self.try_acceleration(q, qd, tau).unwrap_or_else(|_| Joints::zeros())
    }
}

/// H q'' = `force`, solved, or the fault that makes it meaningless.
fn solve_acceleration<const N: usize>(
    h: SMatrix<f64, N, N>,
    force: &Joints<N>,
) -> Result<Joints<N>, DynamicsFault> {
    if let Some(index) = h.iter().position(|x| !x.is_finite()) {
        return Err(DynamicsFault::NonFiniteMassMatrix { row: index % N, col: index / N });
    }
    // H is symmetric positive definite for any physical arm; Cholesky fails exactly
    // when it is not (numerically: a link without mass or inertia about its axis), and
    // then there is no acceleration to integrate.
    let chol = h.cholesky().ok_or(DynamicsFault::SingularMassMatrix)?;
    let qdd = chol.solve(force);
    match qdd.iter().position(|x| !x.is_finite()) {
        Some(joint) => Err(DynamicsFault::NonFiniteAcceleration { joint, value: qdd[joint] }),
        None => Ok(qdd),
    }
}

impl<const N: usize> Dynamics<N> for ArmDynamics<N> {
    fn mass_matrix(&self, q: &Joints<N>) -> SMatrix<f64, N, N> {
        ArmDynamics::mass_matrix(self, q)
    }
    fn bias(&self, q: &Joints<N>, qd: &Joints<N>) -> Joints<N> {
        ArmDynamics::bias(self, q, qd)
    }
    fn friction(&self) -> &[f64; N] {
        &self.friction
    }
    fn kinetic_energy(&self, q: &Joints<N>, qd: &Joints<N>) -> f64 {
        ArmDynamics::kinetic_energy(self, q, qd)
    }
}

/// The arm's state and its equations of motion; the planar arm unless `D` says
/// otherwise (e.g. [`crate::SpatialDynamics`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Simulator<const N: usize, D = ArmDynamics<N>> {
    pub arm: D,
    pub q: Joints<N>,
    pub qd: Joints<N>,
}

impl<const N: usize, D: Dynamics<N>> Simulator<N, D> {
    /// The arm at rest at `q`.
    pub fn at_rest(arm: D, q: Joints<N>) -> Self {
        Simulator { arm, q, qd: Joints::zeros() }
    }

    /// Advances by `dt` with `tau` held over the whole step (classical RK4). A singular
    /// mass matrix counts as zero acceleration; prefer [`Self::try_step`], which names it.
    pub fn step(&mut self, tau: &Joints<N>, dt: f64) {
        let f = |q: &Joints<N>, qd: &Joints<N>| Ok((*qd, self.arm.acceleration(q, qd, tau)));
        if let Ok((q, qd)) = rk4(self.q, self.qd, dt, f) {
            (self.q, self.qd) = (q, qd);
        }
    }

    /// Advances by `dt` with `tau` held over the whole step, or names why it cannot: a
    /// mass matrix that is singular or not finite at any RK4 stage, or a state after the
    /// step that is not finite or beyond [`MAX_STATE_ABS`]. On a fault the state is left
    /// as it was before the step, so the caller can still brake from it.
    /// What a driver applies for the controller's `command`: the command, plus its own
    /// gravity compensation G(q) when the run asks for it (docs/architecture.md,
    /// "Spatial arms", item 5).
    pub fn driven(&self, command: &Joints<N>, compensate_gravity: bool) -> Joints<N> {
        if compensate_gravity {
            command + self.arm.gravity_torque(&self.q)
        } else {
            *command
        }
    }

    pub fn try_step(&mut self, tau: &Joints<N>, dt: f64) -> Result<(), DynamicsFault> {
        let f = |q: &Joints<N>, qd: &Joints<N>| Ok((*qd, self.arm.try_acceleration(q, qd, tau)?));
        let (q, qd) = rk4(self.q, self.qd, dt, f)?;
        for joint in 0..N {
            let (a, v) = (q[joint], qd[joint]);
            if !a.is_finite() || !v.is_finite() {
                return Err(DynamicsFault::NonFiniteState { joint, q: a, qd: v });
            }
            if a.abs() > MAX_STATE_ABS || v.abs() > MAX_STATE_ABS {
                return Err(DynamicsFault::Diverged { joint, q: a, qd: v });
            }
        }
        (self.q, self.qd) = (q, qd);
        Ok(())
    }

    pub fn kinetic_energy(&self) -> f64 {
        self.arm.kinetic_energy(&self.q, &self.qd)
    }
}

/// One classical RK4 step of (q, qd)' = f(q, qd); the first fault of `f` ends it.
fn rk4<const N: usize>(
    q: Joints<N>,
    qd: Joints<N>,
    dt: f64,
    f: impl Fn(&Joints<N>, &Joints<N>) -> Result<(Joints<N>, Joints<N>), DynamicsFault>,
) -> Result<(Joints<N>, Joints<N>), DynamicsFault> {
    let (k1q, k1v) = f(&q, &qd)?;
    let (k2q, k2v) = f(&(q + k1q * (dt / 2.0)), &(qd + k1v * (dt / 2.0)))?;
    let (k3q, k3v) = f(&(q + k2q * (dt / 2.0)), &(qd + k2v * (dt / 2.0)))?;
    let (k4q, k4v) = f(&(q + k3q * dt), &(qd + k3v * dt))?;
    Ok((
        q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0),
        qd + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spinning<const N: usize>(friction: f64) -> Simulator<N> {
        let arm = ArmDynamics::<N>::thin_rods([1.0; N], [10.0; N], [friction; N]);
        let mut sim = Simulator::at_rest(arm, Joints::<N>::from_fn(|i, _| 0.3 * i as f64));
        sim.qd = Joints::<N>::from_fn(|i, _| 1.5 - 0.7 * i as f64);
        sim
    }

    #[test]
    fn kinetic_energy_is_conserved_without_torque_or_friction() {
        let mut sim = spinning::<4>(0.0);
        let e0 = sim.kinetic_energy();
        for _ in 0..5000 {
            sim.step(&Joints::zeros(), 1e-3);
        }
        let drift = (sim.kinetic_energy() - e0).abs() / e0;
        assert!(drift < 1e-8, "relative drift {drift:e} over 5 s");
        assert!(sim.qd.norm() > 0.1, "the arm still moves");
    }

    #[test]
    fn kinetic_energy_decreases_every_step_with_friction() {
        let mut sim = spinning::<5>(40.0);
        let mut last = sim.kinetic_energy();
        for _ in 0..2000 {
            sim.step(&Joints::zeros(), 1e-3);
            let e = sim.kinetic_energy();
            assert!(e < last, "energy rose from {last} to {e}");
            last = e;
        }
    }

    #[test]
    fn a_constant_torque_on_a_resting_arm_accelerates_it_as_h_inverse_says() {
        let mut sim = spinning::<4>(40.0);
        sim.qd = Joints::zeros();
        let tau = Joints::<4>::new(10.0, -5.0, 2.0, 1.0);
        let expect = sim.arm.mass_matrix(&sim.q).cholesky().unwrap().solve(&tau);
        let dt = 1e-6;
        sim.step(&tau, dt);
        assert!((sim.qd / dt - expect).norm() < 1e-3 * expect.norm());
    }

    #[test]
    fn try_step_matches_step_on_a_regular_arm() {
        let (mut a, mut b) = (spinning::<4>(40.0), spinning::<4>(40.0));
        let tau = Joints::<4>::new(10.0, -5.0, 2.0, 1.0);
        for _ in 0..100 {
            a.step(&tau, 1e-3);
            b.try_step(&tau, 1e-3).unwrap();
        }
        assert_eq!((a.q, a.qd), (b.q, b.qd));
        assert!(b.qd.norm() > 0.1, "the arm moved");
    }

    #[test]
    fn a_singular_mass_matrix_is_a_named_fault_and_leaves_the_state_alone() {
        let arm = ArmDynamics::<4>::thin_rods([1.0; 4], [0.0; 4], [40.0; 4]);
        let mut sim = Simulator::at_rest(arm, Joints::<4>::new(0.1, 0.2, 0.3, 0.4));
        sim.qd = Joints::repeat(0.5);
        let before = sim;
        let r = sim.try_step(&Joints::repeat(1.0), 1e-3);
        assert_eq!(r, Err(DynamicsFault::SingularMassMatrix));
        assert!(r.unwrap_err().to_string().contains("singular"));
        assert_eq!(sim, before);
    }

    #[test]
    fn a_non_finite_torque_is_a_named_fault() {
        let mut sim = spinning::<4>(40.0);
        let before = sim;
        let r = sim.try_step(&Joints::<4>::new(0.0, 0.0, f64::NAN, 0.0), 1e-3);
        assert!(matches!(r, Err(DynamicsFault::NonFiniteAcceleration { .. })), "{r:?}");
        assert_eq!(sim, before);
    }

    /// A finite torque so large that the step leaves the finite range: named, not stored.
    #[test]
    fn a_state_that_overflows_in_the_step_is_a_named_fault() {
        let mut sim = spinning::<4>(40.0);
        let before = sim;
        let r = sim.try_step(&Joints::<4>::new(1e307, -1e307, 1e307, -1e307), 1e-3);
        assert!(
            matches!(
                r,
                Err(DynamicsFault::NonFiniteState { .. } | DynamicsFault::NonFiniteAcceleration { .. })
            ),
            "{r:?}"
        );
        assert_eq!(sim, before);
    }

    #[test]
    fn a_diverging_state_is_a_named_fault() {
        let mut sim = spinning::<4>(40.0);
        let r = sim.try_step(&Joints::<4>::new(1e14, 0.0, 0.0, 0.0), 1e-3);
        match r {
            Err(DynamicsFault::Diverged { qd, .. }) => assert!(qd.abs() > MAX_STATE_ABS),
            other => panic!("{other:?}"),
        }
        // Without the fault this torque would give a finite state: the bound is what fired.
        let mut loose = spinning::<4>(40.0);
        loose.step(&Joints::<4>::new(1e14, 0.0, 0.0, 0.0), 1e-3);
        assert!(loose.qd.iter().all(|v| v.is_finite()));
    }
}
