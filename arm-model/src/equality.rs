//! Equality constraints, Section II: the kinematic functions Z = g(theta), (6), that
//! the configuration vector Y = [X; Z], (5), adds to the end-effector task, each made to
//! track a desired Z_d(t) by its own adaptive law, as X tracks X_d (issue 14).
//!
//! Each function here is one scalar row of g with its exact Jacobian row dg/dtheta,
//! the row it adds to the augmented Jacobian J = [J_e; J_c] of the torque map (11).

use crate::bounds::{bad, check_path, nonneg, Check};
use crate::links::LinkSegments;
use crate::path::Trajectory;
use crate::sections::AdaptiveGains;
use crate::Joints;
use nalgebra::RowSVector;
use serde::Deserialize;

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

/// Most equality constraints one arm holds: every one takes a degree of redundancy,
/// and an arm has at most `MAX_LINKS - 2`.
pub const MAX_EQUALITIES: usize = crate::MAX_LINKS;

/// An equality constraint, Section II: the kinematic function Z = g(theta), (6), made to
/// track Z_d(t) by the adaptive law (9)-(10) with feed-forward, as the end-effector is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EqualityTask {
    pub function: KinematicFunction,
    pub desired: Trajectory<1>,
    pub gains: AdaptiveGains,
}

/// A point's coordinate axis, as a scenario file names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

/// A point on a link, as a scenario file gives it.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PointSpec {
    /// 1-based, as the paper numbers links.
    pub link: usize,
    /// How far along the link from its joint, m.
    pub alpha_m: f64,
    pub axis: Axis,
}

/// One `[[equality]]` of a scenario file: exactly one of `joint_angle`, `link_angle`
/// and `point`, its desired path Z_d(t), and optionally its own gains.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EqualitySpec {
    /// theta_i, 1-based.
    pub joint_angle: Option<usize>,
    /// theta_1 + ... + theta_i, 1-based (a planar arm's).
    pub link_angle: Option<usize>,
    pub point: Option<PointSpec>,
    /// Z_d(t): rad for an angle, m for a coordinate; any path kind, in one dimension.
    pub desired: Trajectory<1>,
    /// The law's gains; the end-effector's when left out.
    pub gains: Option<AdaptiveGains>,
}

/// What a scenario's equality constraints must fit: its arm and its run.
pub(crate) struct Fits<'a> {
    /// Each link's length, m.
    pub lengths: &'a [f64],
    /// r = n - m.
    pub redundancy: usize,
    /// A planar arm's: link angles exist, coordinates are x and y.
    pub planar: bool,
    pub duration_s: f64,
}

impl EqualitySpec {
    /// The function it names, 0-based; `None` unless exactly one is given (a checked
    /// scenario's always has one).
    pub fn function(&self) -> Option<KinematicFunction> {
        let axis = |a: Axis| a as usize;
        match (self.joint_angle, self.link_angle, self.point) {
            (Some(j), None, None) => Some(KinematicFunction::JointAngle { joint: j.checked_sub(1)? }),
            (None, Some(l), None) => Some(KinematicFunction::LinkAngle { link: l.checked_sub(1)? }),
            (None, None, Some(p)) => Some(KinematicFunction::PointCoordinate {
                link: p.link.checked_sub(1)?,
                alpha: p.alpha_m,
                axis: axis(p.axis),
            }),
            _ => None,
        }
    }

    /// The controller's task, with the end-effector's gains unless it has its own.
    pub fn task(&self, end_effector: &AdaptiveGains) -> Option<EqualityTask> {
        Some(EqualityTask {
            function: self.function()?,
            desired: self.desired,
            gains: self.gains.unwrap_or(*end_effector),
        })
    }
}

/// Checks a scenario's `[[equality]]` list against its arm: every index is the arm's,
/// every path bounded, and no more of them than the redundancy r (Section II: every
/// equality constraint takes one degree of redundancy, always).
pub(crate) fn check_equalities(specs: &[EqualitySpec], fits: &Fits) -> Check {
    let n = fits.lengths.len();
    if specs.len() > fits.redundancy {
        return bad(
            "equality".into(),
            &format!(
                "{} equality constraints; each takes one degree of redundancy, and this arm has r = {} \
                 (c <= r must hold with no obstacle near)",
                specs.len(),
                fits.redundancy
            ),
        );
    }
    for (i, s) in specs.iter().enumerate() {
        let at = format!("equality[{i}]");
        let index = |field: &str, v: usize| {
            if (1..=n).contains(&v) {
                Ok(())
            } else {
                bad(
                    format!("{at}.{field}"),
                    &format!("is {v}; the arm's are 1 to {n} (1-based, as the paper's)"),
                )
            }
        };
        match (s.joint_angle, s.link_angle, s.point) {
            (Some(j), None, None) => index("joint_angle", j)?,
            (None, Some(l), None) => {
                if !fits.planar {
                    return bad(
                        format!("{at}.link_angle"),
                        "is a planar arm's (the sum of its joint angles); a spatial arm has no such angle",
                    );
                }
                index("link_angle", l)?
            }
            (None, None, Some(p)) => {
                index("point.link", p.link)?;
                nonneg(
                    format!("{at}.point.alpha_m"),
                    p.alpha_m,
                    fits.lengths[p.link - 1],
                    " m (the link's length)",
                )?;
                if fits.planar && p.axis == Axis::Z {
                    return bad(format!("{at}.point.axis"), "is z; a planar arm's points have x and y");
                }
            }
            _ => {
                return bad(at, "needs exactly one of `joint_angle`, `link_angle` and `point`");
            }
        }
        check_path(&format!("{at}.desired"), &s.desired, fits.duration_s)?;
        if let Some(g) = &s.gains {
            g.check(&format!("{at}.gains"))?;
        }
    }
    Ok(())
}

/// Z = g(theta) of one function at one configuration, and its Jacobian row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluated<const N: usize> {
    pub z: f64,
    pub row: RowSVector<f64, N>,
}

impl std::fmt::Display for KinematicFunction {
    /// As a person names it, 1-based: `joint 2's angle`, `link 4's angle`,
    /// `link 1's y at 1 m`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            KinematicFunction::JointAngle { joint } => write!(f, "joint {}'s angle", joint + 1),
            KinematicFunction::LinkAngle { link } => write!(f, "link {}'s absolute angle", link + 1),
            KinematicFunction::PointCoordinate { link, alpha, axis } => {
                let name = ["x", "y", "z"].get(axis).copied().unwrap_or("?");
                write!(f, "link {}'s {name} at {alpha} m", link + 1)
            }
        }
    }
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
