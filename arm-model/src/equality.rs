//! Equality constraints, Section II: the kinematic functions Z = g(theta), (6), that
//! the configuration vector Y = [X; Z], (5), adds to the end-effector task, each made to
//! track a desired Z_d(t) by its own adaptive law, as X tracks X_d (issue 14).
//!
//! Each function here is one scalar row of g with its exact Jacobian row dg/dtheta,
//! the row it adds to the augmented Jacobian J = [J_e; J_c] of the torque map (11).

use crate::links::LinkSegments;
use crate::Joints;
use nalgebra::RowSVector;

/// One scalar kinematic function of the joint angles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KinematicFunction {
    /// theta_i: joint `joint`'s angle (0-based).
    JointAngle { joint: usize },
    /// theta_1 + ... + theta_i: the absolute angle of link `link` (0-based) from the
    /// base's x axis, in a planar arm; with the last link, the end-effector's
    /// orientation.
    LinkAngle { link: usize },
    /// Coordinate `axis` (0: x, 1: y, 2: z) of the point `alpha` metres along link
    /// `link` (0-based) from its joint: the elbow's height, say.
    PointCoordinate { link: usize, alpha: f64, axis: usize },
}

/// Z = g(theta) of one function at one configuration, and its Jacobian row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluated<const N: usize> {
    pub z: f64,
    pub row: RowSVector<f64, N>,
}

impl KinematicFunction {
    /// The function's value and Jacobian row at the configuration `q`, whose links are
    /// `pose`. The indices must be the arm's (a scenario checks them at load).
    pub fn evaluate<const D: usize, const N: usize>(
        &self,
        pose: &impl LinkSegments<D, N>,
        q: &Joints<N>,
    ) -> Evaluated<N> {
        match *self {
            KinematicFunction::JointAngle { joint } => {
                let mut row = RowSVector::<f64, N>::zeros();
                row[joint] = 1.0;
                Evaluated { z: q[joint], row }
            }
            KinematicFunction::LinkAngle { link } => Evaluated {
                z: q.iter().take(link + 1).sum(),
                row: RowSVector::<f64, N>::from_fn(|_, k| if k <= link { 1.0 } else { 0.0 }),
            },
            KinematicFunction::PointCoordinate { link, alpha, axis } => {
                let point = pose.start(link) + pose.axis(link) * alpha;
                Evaluated { z: point[axis], row: pose.point_jacobian(link, alpha).row(axis).into_owned() }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::PlanarArm;
    use crate::links::Kinematics;
    use crate::spatial::SpatialArm;

    const H: f64 = 1e-6;

    /// dg/dtheta by central differences, column by column.
    fn numeric_row<const D: usize, const N: usize>(
        arm: &impl Kinematics<D, N>,
        g: &KinematicFunction,
        q: &Joints<N>,
    ) -> RowSVector<f64, N> {
        RowSVector::<f64, N>::from_fn(|_, k| {
            let mut plus = *q;
            let mut minus = *q;
            plus[k] += H;
            minus[k] -= H;
            (g.evaluate(&arm.pose(&plus), &plus).z - g.evaluate(&arm.pose(&minus), &minus).z) / (2.0 * H)
        })
    }

    fn functions(n: usize, d: usize, length: impl Fn(usize) -> f64) -> Vec<KinematicFunction> {
        let mut all = Vec::new();
        for i in 0..n {
            all.push(KinematicFunction::JointAngle { joint: i });
            all.push(KinematicFunction::LinkAngle { link: i });
            for axis in 0..d {
                for alpha in [0.0, 0.5 * length(i), length(i)] {
                    all.push(KinematicFunction::PointCoordinate { link: i, alpha, axis });
                }
            }
        }
        all
    }

    #[test]
    fn planar_rows_equal_finite_differences_and_link_angles_are_the_links_directions() {
        let arm = PlanarArm { lengths: [1.0, 0.8, 0.6, 0.4] };
        let q = Joints::<4>::new(-0.313, -1.73, 1.73, -1.73);
        let pose = arm.pose(&q);
        for g in functions(4, 2, |i| arm.lengths[i]) {
            let e = g.evaluate(&pose, &q);
            let numeric = numeric_row(&arm, &g, &q);
            assert!((e.row - numeric).amax() < 1e-8, "{g:?}: {} vs {numeric}", e.row);
            if let KinematicFunction::LinkAngle { link } = g {
                let axis = pose.axis(link);
                let angle = axis.y.atan2(axis.x);
                let wrapped = (e.z - angle + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                    - std::f64::consts::PI;
                assert!(wrapped.abs() < 1e-12, "link {link}: {} vs {angle}", e.z);
            }
        }
        // The last link's tip is the end-effector.
        let tip = KinematicFunction::PointCoordinate { link: 3, alpha: 0.4, axis: 1 }.evaluate(&pose, &q);
        assert!((tip.z - pose.tip().y).abs() < 1e-12);
    }

    #[test]
    fn spatial_rows_equal_finite_differences_on_the_panda() {
        let urdf = include_str!("../../scenarios/arms/panda.urdf");
        let model = crate::urdf::read(urdf, "panda_hand_tcp").unwrap();
        let arm = SpatialArm::<7>::from_urdf(&model, [0.08; 7]).unwrap();
        let q = Joints::<7>::from_column_slice(&[0.3, -0.4, 0.2, -2.0, 0.1, 1.8, 0.7]);
        let pose = arm.pose(&q);
        let lengths: Vec<f64> = (0..7).map(|i| pose.length(i)).collect();
        for g in functions(7, 3, |i| lengths[i]) {
            if matches!(g, KinematicFunction::LinkAngle { .. }) {
                continue; // a planar arm's function
            }
            let e = g.evaluate(&pose, &q);
            let numeric = numeric_row(&arm, &g, &q);
            assert!((e.row - numeric).amax() < 1e-7, "{g:?}: {} vs {numeric}", e.row);
        }
    }
}
