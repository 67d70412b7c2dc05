//! The paper's optimality claim, measured (issues 14 and 26). Section II and Appendix II
//! say that when c < r, configuration control spends the r - c spare degrees of
//! redundancy so as to minimise the kinetic energy integrated over the trajectory (its
//! Appendix II shows stationarity, for fixed end configurations, friction neglected).
//! This runs one task on one arm three ways and integrates (1/2) qd' H(q) qd dt for each:
//!
//! - configuration control: the adaptive controller driving the simulated arm (the
//!   stack's in-process loop, without obstacles);
//! - pseudo-inverse resolved rate: qd = J+ (Yd' + K (Y_d - Y)), J+ = J' (J J')^-1,
//!   integrated kinematically, the classic redundancy resolution;
//! - inertia-weighted resolved rate: the same with J+_H = H^-1 J' (J H^-1 J')^-1, which
//!   minimises the kinetic energy at every instant (the yardstick of the claim).
//!
//! Y = [X; Z] is the end-effector and the scenario's equality constraints, J its
//! augmented Jacobian; the same arm, the same start. Like is compared with like: the
//! resolved rates follow either the desired Y_d(t) or the Y(t) configuration control
//! actually followed ([`Reference`]), for configuration control tracks with an error.
//! [`first_variation`] tests the paper's necessary condition on configuration
//! control's own trajectory: the integral's first variation along variations that keep
//! Y and the end configurations.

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

/// What the resolved rates track.
#[derive(Debug, Clone, Copy)]
pub enum Reference<'a> {
    /// The scenario's desired Y_d(t).
    Desired,
    /// The Y(t) and Y'(t) configuration control followed, one per cycle.
    Followed(&'a [(DVector<f64>, DVector<f64>)]),
}

/// A configuration-control run: its figures, the Y(t) and Y'(t) it followed, and its
/// joint trajectory.
pub struct Controlled<const N: usize> {
    pub run: EnergyRun,
    pub followed: Vec<(DVector<f64>, DVector<f64>)>,
    pub states: Vec<(Joints<N>, Joints<N>)>,
}

/// Y, its desired value and velocity, and J at `q`, end-effector rows first.
fn configuration<const N: usize>(
    s: &Scenario,
    tasks: &[arm_model::equality::EqualityTask],
    q: &Joints<N>,
    t: f64,
) -> (DVector<f64>, DVector<f64>, DVector<f64>, DMatrix<f64>) {
    let pose = PlanarArm::<N> { lengths: s.lengths() }.pose(q);
    let rows = 2 + tasks.len();
    let (mut y, mut y_d, mut v_d) = (DVector::zeros(rows), DVector::zeros(rows), DVector::zeros(rows));
    let mut j = DMatrix::zeros(rows, N);
    let x_d = s.desired.sample(t);
    for a in 0..2 {
        (y[a], y_d[a], v_d[a]) = (pose.tip()[a], x_d.p[a], x_d.v[a]);
        j.row_mut(a).copy_from(&pose.tip_jacobian().row(a));
    }
    for (i, task) in tasks.iter().enumerate() {
        let g = task.function.evaluate(&pose, q);
        let z_d = task.desired.sample(t);
        (y[2 + i], y_d[2 + i], v_d[2 + i]) = (g.z, z_d.p[0], z_d.v[0]);
        j.row_mut(2 + i).copy_from(&g.row);
    }
    (y, y_d, v_d, j)
}

/// Adds cycle `k`'s energy and (after the first second) its errors against `y_d`.
fn account<const N: usize>(
    out: &mut EnergyRun,
    s: &Scenario,
    k: u64,
    energy: f64,
    y: &DVector<f64>,
    y_d: &DVector<f64>,
) {
    let t = k as f64 * s.period_s;
    out.integral_j_s += energy * s.period_s;
    if t >= 1.0 {
        out.integral_after_1s_j_s += energy * s.period_s;
        out.error_max_m = out.error_max_m.max((y.rows(0, 2) - y_d.rows(0, 2)).norm());
        for i in 2..y.len() {
            out.z_error_max = out.z_error_max.max((y[i] - y_d[i]).abs());
        }
    }
}

const NO_RUN: EnergyRun =
    EnergyRun { integral_j_s: 0.0, integral_after_1s_j_s: 0.0, error_max_m: 0.0, z_error_max: 0.0 };

/// `s` run by configuration control, its obstacles left out (so c is its equality
/// count, < r): the controller on the simulated arm, with the scenario's friction.
pub fn controlled<const N: usize>(s: &Scenario) -> Controlled<N> {
    let dynamics = ArmDynamics::<N>::from_scenario(s);
    let tasks: Vec<_> = s.equality_tasks().collect();
    let mut ctl = ConfigurationController::<N>::from_scenario(s);
    let mut sim = Simulator::at_rest(dynamics, Joints::<N>::from_column_slice(&s.arm.theta0));
    let (mut out, mut followed, mut states) = (NO_RUN, Vec::new(), Vec::new());
    for k in 0..s.cycles() {
        let t = k as f64 * s.period_s;
        let (y, y_d, _, j) = configuration(s, &tasks, &sim.q, t);
        account::<N>(&mut out, s, k, dynamics.kinetic_energy(&sim.q, &sim.qd), &y, &y_d);
        followed.push((y, &j * DVector::from_iterator(N, sim.qd.iter().copied())));
        states.push((sim.q, sim.qd));
        let tau = ctl.step(t, &sim.q, &sim.qd, &[]).tau;
        sim.step(&tau, s.period_s);
    }
    Controlled { run: out, followed, states }
}

/// `s` by a resolved rate (`method` one of the two), tracking `reference`; its errors
/// are against that reference.
pub fn resolved<const N: usize>(s: &Scenario, method: Method, reference: Reference) -> EnergyRun {
    let dynamics = ArmDynamics::<N>::from_scenario(s);
    let tasks: Vec<_> = s.equality_tasks().collect();
    let mut q = Joints::<N>::from_column_slice(&s.arm.theta0);
    let mut out = NO_RUN;
    for k in 0..s.cycles() {
        let (y, mut y_d, mut v_d, j) = configuration(s, &tasks, &q, k as f64 * s.period_s);
        if let Reference::Followed(path) = reference {
            (y_d, v_d) = path[k as usize].clone();
        }
        let w = match method {
            Method::InertiaWeighted => dynamics.mass_matrix(&q).try_inverse().map(|h| to_dynamic(&h)),
            _ => Some(DMatrix::identity(N, N)),
        };
        let rate = v_d + (&y_d - &y) * RESOLVED_RATE_GAIN;
        let qd = w.and_then(|w| weighted_pseudo_inverse(&j, &w)).map_or(Joints::zeros(), |p| {
            let v = p * rate;
            Joints::<N>::from_iterator(v.iter().copied())
        });
        account::<N>(&mut out, s, k, dynamics.kinetic_energy(&q, &qd), &y, &y_d);
        q += qd * s.period_s;
    }
    out
}

/// `s` run by `method`, its obstacles left out, the resolved rates on the desired path.
pub fn run<const N: usize>(s: &Scenario, method: Method) -> EnergyRun {
    match method {
        Method::ConfigurationControl => controlled::<N>(s).run,
        _ => resolved::<N>(s, method, Reference::Desired),
    }
}

/// The first variation of the kinetic-energy integral along configuration control's
/// trajectory `states`, J s per rad: for each joint j, the variation
/// eta(t) = sin(pi t / T) P(t) e_j, with P = I - J+ J the projector onto J's null space,
/// keeps Y to first order and the end configurations fixed; returns the largest
/// |dI/d epsilon| over the N of them (central differences in epsilon). Appendix II's
/// necessary condition for a minimum is that every one is 0.
pub fn first_variation<const N: usize>(s: &Scenario, states: &[(Joints<N>, Joints<N>)]) -> f64 {
    let dynamics = ArmDynamics::<N>::from_scenario(s);
    let tasks: Vec<_> = s.equality_tasks().collect();
    let (dt, n) = (s.period_s, states.len());
    let span = (n - 1) as f64 * dt;
    let projectors: Vec<DMatrix<f64>> = states
        .iter()
        .enumerate()
        .map(|(k, (q, _))| {
            let (_, _, _, j) = configuration(s, &tasks, q, k as f64 * dt);
            let plus = weighted_pseudo_inverse(&j, &DMatrix::identity(N, N))
                .unwrap_or_else(|| DMatrix::zeros(N, j.nrows()));
            DMatrix::identity(N, N) - plus * j
        })
        .collect();
    let eps = 1e-6;
    (0..N)
        .map(|joint| {
            let eta: Vec<Joints<N>> = projectors
                .iter()
                .enumerate()
                .map(|(k, p)| {
                    let bump = (std::f64::consts::PI * k as f64 * dt / span).sin();
                    Joints::<N>::from_iterator(p.column(joint).iter().map(|v| v * bump))
                })
                .collect();
            let integral = |e: f64| -> f64 {
                (0..n)
                    .map(|k| {
                        let (q, qd) = states[k];
                        // eta' by central differences (one-sided at the ends, where eta = 0).
                        let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
                        let eta_dot = (eta[b] - eta[a]) / ((b - a) as f64 * dt);
                        dynamics.kinetic_energy(&(q + eta[k] * e), &(qd + eta_dot * e)) * dt
                    })
                    .sum()
            };
            ((integral(eps) - integral(-eps)) / (2.0 * eps)).abs()
        })
        .fold(0.0, f64::max)
}

/// The scenario with every joint's friction 0: Appendix II neglects it.
pub fn frictionless(s: &Scenario) -> Scenario {
    let mut s = s.clone();
    for link in &mut s.arm.links {
        link.friction_nms = 0.0;
    }
    s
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

    /// Appendix II's necessary condition, measured on wrap's first 4 s: without friction
    /// configuration control's trajectory is stationary (its first variation is a
    /// thousandth of what it is with the scenario's friction), with it it is not.
    #[test]
    fn the_first_variation_vanishes_only_without_friction() {
        let mut s = Scenario::resolve("wrap").unwrap();
        s.duration_s = 4.0;
        let with = first_variation::<4>(&s, &controlled::<4>(&s).states);
        let s0 = frictionless(&s);
        let without = first_variation::<4>(&s0, &controlled::<4>(&s0).states);
        println!("first variation: {with} J s/rad with friction, {without} without");
        assert!(with > 0.1, "{with}");
        assert!(without < 1e-2 * with, "{without} against {with}");
    }

    /// Following the path configuration control followed, the resolved rates track it
    /// (to 0.5 mm), so their energies compare like with like.
    #[test]
    fn the_resolved_rates_follow_the_controlled_path() {
        let mut s = Scenario::resolve("elbow").unwrap();
        s.duration_s = 3.0;
        let cc = controlled::<4>(&s);
        for m in [Method::PseudoInverse, Method::InertiaWeighted] {
            let r = resolved::<4>(&s, m, Reference::Followed(&cc.followed));
            assert!(r.error_max_m < 5e-4 && r.z_error_max < 5e-4, "{}: {r:?}", m.name());
        }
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
