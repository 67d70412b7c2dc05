//! One control period of the simulated arm: RK4 with the torque held constant
//! (zero-order hold) over the step.

use crate::dynamics::ArmDynamics;
use arm_model::Joints;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Simulator<const N: usize> {
    pub arm: ArmDynamics<N>,
    pub q: Joints<N>,
    pub qd: Joints<N>,
}

impl<const N: usize> Simulator<N> {
    /// The arm at rest at `q`.
    pub fn at_rest(arm: ArmDynamics<N>, q: Joints<N>) -> Self {
        Simulator { arm, q, qd: Joints::zeros() }
    }

    /// Advances by `dt` with `tau` held over the whole step (classical RK4).
    pub fn step(&mut self, tau: &Joints<N>, dt: f64) {
        let f = |q: &Joints<N>, qd: &Joints<N>| (*qd, self.arm.acceleration(q, qd, tau));
        let (q, qd) = (self.q, self.qd);
        let (k1q, k1v) = f(&q, &qd);
        let (k2q, k2v) = f(&(q + k1q * (dt / 2.0)), &(qd + k1v * (dt / 2.0)));
        let (k3q, k3v) = f(&(q + k2q * (dt / 2.0)), &(qd + k2v * (dt / 2.0)));
        let (k4q, k4v) = f(&(q + k3q * dt), &(qd + k3v * dt));
        self.q = q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0);
        self.qd = qd + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0);
    }

    pub fn kinetic_energy(&self) -> f64 {
        self.arm.kinetic_energy(&self.q, &self.qd)
    }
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
}
