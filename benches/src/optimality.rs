//! The paper's optimality claim, measured (issue 14). Section II and Appendix II say that
//! when c < r, configuration control spends the r - c spare degrees of redundancy so as
//! to minimise the kinetic energy integrated over the trajectory. This runs one task on
//! one arm three ways and integrates (1/2) qd' H(q) qd dt for each:
//!
//! - configuration control: the adaptive controller driving the simulated arm (the
//!   stack's in-process loop, without obstacles);
//! - pseudo-inverse resolved rate: qd = J+ (Yd' + K (Y_d - Y)), J+ = J' (J J')^-1,
//!   integrated kinematically, the classic redundancy resolution;
//! - inertia-weighted resolved rate: the same with J+_H = H^-1 J' (J H^-1 J')^-1, which
//!   minimises the kinetic energy at every instant (the yardstick of the claim).
//!
//! Y = [X; Z] is the end-effector and the scenario's equality constraints, J its
//! augmented Jacobian; the same arm, the same start, the same Y_d(t).

use arm_model::kinematics::PlanarArm;
use arm_model::links::{Kinematics, LinkSegments};
use arm_model::nalgebra::{self, DMatrix, DVector};
use arm_model::scenario::Scenario;
use arm_model::Joints;
use controller::ConfigurationController;
use plant::{ArmDynamics, Simulator};

/// Resolved rate's feedback gain on the configuration error, 1/s: a 50 ms time
/// constant, fast beside every shipped path.
pub const RESOLVED_RATE_GAIN: f64 = 20.0;

/// How the redundancy is resolved.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    ConfigurationControl,
    PseudoInverse,
    InertiaWeighted,
}

impl Method {
    pub const ALL: [Method; 3] =
        [Method::ConfigurationControl, Method::PseudoInverse, Method::InertiaWeighted];

    pub fn name(&self) -> &'static str {
        match self {
            Method::ConfigurationControl => "configuration control",
            Method::PseudoInverse => "pseudo-inverse resolved rate",
            Method::InertiaWeighted => "inertia-weighted resolved rate",
        }
    }
}

/// One run's energy and tracking.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnergyRun {
    /// The integral of the kinetic energy over the run, J s.
    pub integral_j_s: f64,
    /// The same from the first second on, once configuration control's adaptive gains
    /// have built up (it starts from zero gains, the arm at rest).
    pub integral_after_1s_j_s: f64,
    /// Largest |X - X_d| after the first second, m.
    pub error_max_m: f64,
    /// Largest |Z - Z_d| of any equality constraint after the first second.
    pub z_error_max: f64,
}

/// `s` run by `method`, its obstacles left out (so c is its equality count, < r).
pub fn run<const N: usize>(s: &Scenario, method: Method) -> EnergyRun {
    let dynamics = ArmDynamics::<N>::from_scenario(s);
    let arm = PlanarArm::<N> { lengths: s.lengths() };
    let tasks: Vec<_> = s.equality_tasks().collect();
    let mut q = Joints::<N>::from_column_slice(&s.arm.theta0);
    let mut qd = Joints::<N>::zeros();
    let mut ctl = ConfigurationController::<N>::from_scenario(s);
    let mut sim = Simulator::at_rest(dynamics, q);
    let dt = s.period_s;
    let mut out =
        EnergyRun { integral_j_s: 0.0, integral_after_1s_j_s: 0.0, error_max_m: 0.0, z_error_max: 0.0 };
    for k in 0..s.cycles() {
        let t = k as f64 * dt;
        let pose = arm.pose(&q);
        // Y, Y_d, Yd' and J, end-effector rows first.
        let rows = 2 + tasks.len();
        let (mut y, mut y_d, mut v_d) = (DVector::zeros(rows), DVector::zeros(rows), DVector::zeros(rows));
        let mut j = DMatrix::zeros(rows, N);
        let x_d = s.desired.sample(t);
        for a in 0..2 {
            (y[a], y_d[a], v_d[a]) = (pose.tip()[a], x_d.p[a], x_d.v[a]);
            j.row_mut(a).copy_from(&pose.tip_jacobian().row(a));
        }
        for (i, task) in tasks.iter().enumerate() {
            let g = task.function.evaluate(&pose, &q);
            let z_d = task.desired.sample(t);
            (y[2 + i], y_d[2 + i], v_d[2 + i]) = (g.z, z_d.p[0], z_d.v[0]);
            j.row_mut(2 + i).copy_from(&g.row);
        }
        if t >= 1.0 {
            out.error_max_m = out.error_max_m.max((y.rows(0, 2) - y_d.rows(0, 2)).norm());
            for i in 2..rows {
                out.z_error_max = out.z_error_max.max((y[i] - y_d[i]).abs());
            }
        }
        let energy = dynamics.kinetic_energy(&q, &qd) * dt;
        out.integral_j_s += energy;
        if t >= 1.0 {
            out.integral_after_1s_j_s += energy;
        }
        match method {
            Method::ConfigurationControl => {
                let tau = ctl.step(t, &sim.q, &sim.qd, &[]).tau;
                sim.step(&tau, dt);
                (q, qd) = (sim.q, sim.qd);
            }
            Method::PseudoInverse | Method::InertiaWeighted => {
                let w = match method {
                    Method::InertiaWeighted => dynamics.mass_matrix(&q).try_inverse().map(|h| to_dynamic(&h)),
                    _ => Some(DMatrix::identity(N, N)),
                };
                let rate = v_d + (y_d - y) * RESOLVED_RATE_GAIN;
                qd = w.and_then(|w| weighted_pseudo_inverse(&j, &w)).map_or(Joints::zeros(), |p| {
                    let v = p * rate;
                    Joints::<N>::from_iterator(v.iter().copied())
                });
                q += qd * dt;
            }
        }
    }
    out
}

/// W J' (J W J')^-1: the joint rates of least qd' W^-1 qd that give J qd = v. `None`
/// at a singular configuration.
pub fn weighted_pseudo_inverse(j: &DMatrix<f64>, w: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let wjt = w * j.transpose();
    Some(&wjt * (j * &wjt).try_inverse()?)
}

fn to_dynamic<const N: usize>(m: &nalgebra::SMatrix<f64, N, N>) -> DMatrix<f64> {
    DMatrix::from_iterator(N, N, m.iter().copied())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// At one configuration, the inertia-weighted rates give the same task velocity
    /// as the plain pseudo-inverse's with no more kinetic energy.
    #[test]
    fn the_inertia_weighted_rates_have_the_least_energy_for_the_task_velocity() {
        let s = Scenario::resolve("wrap").unwrap();
        let dynamics = ArmDynamics::<4>::from_scenario(&s);
        let q = Joints::<4>::from_column_slice(&s.arm.theta0);
        let pose = PlanarArm::<4> { lengths: s.lengths() }.pose(&q);
        let j = DMatrix::from_iterator(2, 4, pose.tip_jacobian().iter().copied());
        let v = DVector::from_vec(vec![0.6, -0.2]);
        let h = dynamics.mass_matrix(&q);
        let energy = |w: &DMatrix<f64>| {
            let qd = weighted_pseudo_inverse(&j, w).unwrap() * &v;
            assert!((&j * &qd - &v).norm() < 1e-12, "J qd = v");
            dynamics.kinetic_energy(&q, &Joints::<4>::from_iterator(qd.iter().copied()))
        };
        let plain = energy(&DMatrix::identity(4, 4));
        let weighted = energy(&to_dynamic(&h.try_inverse().unwrap()));
        assert!(weighted < plain, "{weighted} vs {plain}");
    }

    /// Each method tracks the wrap circle (its disk left out), so the energies compare
    /// runs that do the same task.
    #[test]
    fn every_method_tracks_the_task() {
        let mut s = Scenario::resolve("wrap-oriented").unwrap();
        s.duration_s = 3.0;
        for m in Method::ALL {
            let r = run::<4>(&s, m);
            assert!(r.error_max_m < 0.05 && r.z_error_max < 0.05, "{}: {r:?}", m.name());
            assert!(r.integral_j_s > 0.0);
        }
    }
}
