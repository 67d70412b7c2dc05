//! Kinematics of a spatial serial arm of revolute joints (docs/architecture.md,
//! "Spatial arms", item 2): where any point of any link is, and its position Jacobian,
//! for any n up to 8. The chain is described as URDF describes one: each joint sits at
//! a fixed transform (its `<origin xyz rpy>`) in its parent link's frame and turns
//! about its own `<axis>`.
//!
//! The planar arm of the paper is the special case of joints about z, each at the end
//! of the link before ([`Chain::planar`]); the tests check that this module gives the
//! planar kinematics' points and Jacobians there, and finite differences everywhere.

use crate::links::{Kinematics, LinkSegments};
use crate::Joints;
use nalgebra::{Isometry3, SMatrix, Translation3, Unit, UnitQuaternion, Vector3};

pub type Vec3 = Vector3<f64>;

/// Jacobian of a point in space with respect to the joint angles (3 x N).
pub type SpatialJacobian<const N: usize> = SMatrix<f64, 3, N>;

/// One revolute joint of a chain.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Revolute {
    /// The joint's frame in its parent link's frame, at zero angle (URDF `<origin>`).
    pub origin: Isometry3<f64>,
    /// The axis it turns about, in its own frame (URDF `<axis>`).
    pub axis: Unit<Vec3>,
}

impl Revolute {
    /// A joint at `xyz` with roll-pitch-yaw `rpy` (URDF's fixed-axis X, Y, Z order)
    /// about `axis`.
    pub fn new(xyz: [f64; 3], rpy: [f64; 3], axis: [f64; 3]) -> Revolute {
        let rotation = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
        Revolute {
            origin: Isometry3::from_parts(Translation3::new(xyz[0], xyz[1], xyz[2]), rotation),
            axis: Unit::new_normalize(Vec3::from(axis)),
        }
    }
}

/// A serial chain of `N` revolute joints; link `i` is the body joint `i` turns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain<const N: usize> {
    pub joints: [Revolute; N],
}

/// Where every link of a chain is, for one joint configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialPose<const N: usize> {
    /// The frame of link `i` (joint `i` turned) in the base frame.
    pub frame: [Isometry3<f64>; N],
}

impl<const N: usize> Chain<N> {
    /// The paper's planar arm: every joint about z, joint `i + 1` at the end of link `i`
    /// along its x axis.
    pub fn planar(lengths: &[f64; N]) -> Chain<N> {
        Chain {
            joints: core::array::from_fn(|i| {
                let x = if i == 0 { 0.0 } else { lengths[i - 1] };
                Revolute::new([x, 0.0, 0.0], [0.0; 3], [0.0, 0.0, 1.0])
            }),
        }
    }

    /// Forward kinematics of every link frame.
    pub fn pose(&self, q: &Joints<N>) -> SpatialPose<N> {
        let mut frame = [Isometry3::identity(); N];
        let mut parent = Isometry3::identity();
        for (i, j) in self.joints.iter().enumerate() {
            let turn = UnitQuaternion::from_axis_angle(&j.axis, q[i]);
            parent = parent * j.origin * Isometry3::from_parts(Translation3::identity(), turn);
            frame[i] = parent;
        }
        SpatialPose { frame }
    }
}

impl<const N: usize> SpatialPose<N> {
    /// Joint `k`'s origin in the base frame.
    pub fn joint_origin(&self, k: usize) -> Vec3 {
        self.frame[k].translation.vector
    }

    /// Joint `k`'s axis in the base frame, given the chain.
    pub fn joint_axis(&self, chain: &Chain<N>, k: usize) -> Vec3 {
        self.frame[k].rotation * chain.joints[k].axis.into_inner()
    }

    /// The point `local` of link `i` (in link `i`'s frame), in the base frame.
    pub fn point(&self, i: usize, local: &Vec3) -> Vec3 {
        self.frame[i].transform_point(&(*local).into()).coords
    }

    /// Position Jacobian of the point `local` of link `i`: column k is the velocity of
    /// that point when joint k turns at unit rate, axis_k x (p - o_k); joints beyond
    /// link `i` do not move it.
    pub fn point_jacobian(&self, chain: &Chain<N>, i: usize, local: &Vec3) -> SpatialJacobian<N> {
        let p = self.point(i, local);
        let mut j = SpatialJacobian::<N>::zeros();
        for k in 0..=i.min(N - 1) {
            j.set_column(k, &self.joint_axis(chain, k).cross(&(p - self.joint_origin(k))));
        }
        j
    }
}

/// A spatial arm as the constraints see it: its chain, the end-effector point (in the
/// last link's frame) and the radius of each link's capsule. Link `i`'s capsule is the
/// segment from joint `i`'s origin to joint `i + 1`'s (the last: to the end-effector),
/// grown by `radii[i]`; the fixed base before joint 0 is not one (nothing moves it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpatialArm<const N: usize> {
    pub chain: Chain<N>,
    pub tip: Vec3,
    pub radii: [f64; N],
}

/// Where a spatial arm's capsules are, for one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsulePose<const N: usize> {
    /// Joint `k`'s origin, the start of link `k`'s segment, in the base frame.
    pub origin: [Vec3; N],
    /// Joint `k`'s axis, in the base frame.
    pub joint_axis: [Vec3; N],
    /// Unit direction of link `k`'s segment (zero for a link of no length).
    pub direction: [Vec3; N],
    pub lengths: [f64; N],
    pub radii: [f64; N],
    pub tip: Vec3,
}

impl<const N: usize> Kinematics<3, N> for SpatialArm<N> {
    type Pose = CapsulePose<N>;

    fn pose(&self, q: &Joints<N>) -> CapsulePose<N> {
        let frames = self.chain.pose(q);
        let origin: [Vec3; N] = core::array::from_fn(|k| frames.joint_origin(k));
        let tip = frames.point(N - 1, &self.tip);
        let mut direction = [Vec3::zeros(); N];
        let mut lengths = [0.0; N];
        for k in 0..N {
            let end = if k + 1 < N { origin[k + 1] } else { tip };
            let d = end - origin[k];
            lengths[k] = d.norm();
            // Joints closer than a micrometre are one point: a link of no length.
            if lengths[k] > 1e-6 {
                direction[k] = d / lengths[k];
            } else {
                lengths[k] = 0.0;
            }
        }
        CapsulePose {
            origin,
            joint_axis: core::array::from_fn(|k| frames.joint_axis(&self.chain, k)),
            direction,
            lengths,
            radii: self.radii,
            tip,
        }
    }
}

impl<const N: usize> CapsulePose<N> {
    /// Jacobian of the world point `p` carried by link `link`: axis_k x (p - o_k) for the
    /// joints that move it.
    fn jacobian_at(&self, link: usize, p: &Vec3) -> SpatialJacobian<N> {
        let mut j = SpatialJacobian::<N>::zeros();
        for k in 0..=link.min(N - 1) {
            j.set_column(k, &self.joint_axis[k].cross(&(p - self.origin[k])));
        }
        j
    }
}

impl<const N: usize> LinkSegments<3, N> for CapsulePose<N> {
    fn start(&self, link: usize) -> Vec3 {
        self.origin[link]
    }
    fn axis(&self, link: usize) -> Vec3 {
        self.direction[link]
    }
    fn length(&self, link: usize) -> f64 {
        self.lengths[link]
    }
    fn radius(&self, link: usize) -> f64 {
        self.radii[link]
    }
    fn point_jacobian(&self, link: usize, alpha: f64) -> SpatialJacobian<N> {
        self.jacobian_at(link, &(self.origin[link] + alpha * self.direction[link]))
    }
    fn tip(&self) -> Vec3 {
        self.tip
    }
    fn tip_jacobian(&self) -> SpatialJacobian<N> {
        self.jacobian_at(N - 1, &self.tip)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Pose;

    /// A 7-joint chain with axes and offsets in every direction (no symmetry to hide a
    /// sign error behind).
    fn crooked() -> Chain<7> {
        let j = |xyz, rpy, axis| Revolute::new(xyz, rpy, axis);
        const R: f64 = core::f64::consts::FRAC_PI_2;
        Chain {
            joints: [
                j([0.0, 0.0, 0.33], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
                j([0.0, 0.0, 0.0], [-R, 0.0, 0.0], [0.0, 0.0, 1.0]),
                j([0.0, -0.316, 0.0], [R, 0.0, 0.0], [0.0, 0.0, 1.0]),
                j([0.0825, 0.0, 0.0], [R, 0.0, 0.0], [0.0, 0.0, 1.0]),
                j([-0.0825, 0.384, 0.0], [-R, 0.0, 0.0], [0.0, 0.0, 1.0]),
                j([0.0, 0.0, 0.0], [R, 0.0, 0.0], [0.0, 0.0, 1.0]),
                j([0.088, 0.0, 0.0], [R, 0.3, -0.2], [0.2, 0.3, 0.9]),
            ],
        }
    }

    #[test]
    fn the_planar_chain_is_the_planar_arm() {
        let lengths = [1.0, 0.8, 1.2, 0.5];
        let chain = Chain::planar(&lengths);
        let q = Joints::<4>::from([0.3, -1.1, 0.7, 2.0]);
        let (planar, spatial) = (Pose::new(&lengths, &q), chain.pose(&q));
        for (i, &length) in lengths.iter().enumerate() {
            for alpha in [0.0, 0.37, length] {
                let p = spatial.point(i, &Vec3::new(alpha, 0.0, 0.0));
                let want = planar.point(i, alpha);
                assert!((p - Vec3::new(want.x, want.y, 0.0)).norm() < 1e-12, "link {i}, {alpha}");
                let (j3, j2) = (
                    spatial.point_jacobian(&chain, i, &Vec3::new(alpha, 0.0, 0.0)),
                    planar.point_jacobian(i, alpha),
                );
                assert!((j3.fixed_rows::<2>(0) - j2).norm() < 1e-12 && j3.row(2).norm() == 0.0, "link {i}");
            }
        }
    }

    #[test]
    fn point_jacobians_match_finite_differences() {
        let chain = crooked();
        let q = Joints::<7>::from([0.4, -0.7, 0.2, -1.9, 0.5, 1.3, -0.6]);
        let pose = chain.pose(&q);
        let local = Vec3::new(0.03, -0.05, 0.11);
        let h = 1e-6;
        for i in 0..7 {
            let j = pose.point_jacobian(&chain, i, &local);
            for k in 0..7 {
                let mut up = q;
                up[k] += h;
                let mut down = q;
                down[k] -= h;
                let fd = (chain.pose(&up).point(i, &local) - chain.pose(&down).point(i, &local)) / (2.0 * h);
                assert!((j.column(k) - fd).norm() < 1e-8, "link {i}, joint {k}: {} vs {fd}", j.column(k));
            }
        }
    }

    #[test]
    fn zero_angles_put_each_joint_where_its_origins_chain_it() {
        let chain = crooked();
        let pose = chain.pose(&Joints::<7>::zeros());
        assert!((pose.joint_origin(0) - Vec3::new(0.0, 0.0, 0.33)).norm() < 1e-12);
        // Joint 2 is 0.316 m along joint 1's -y, which joint 1's roll of -90 degrees
        // turns to +z: straight up from the first two.
        assert!((pose.joint_origin(2) - Vec3::new(0.0, 0.0, 0.33 + 0.316)).norm() < 1e-12);
    }

    /// The capsules' segments chain joint to joint, and the Jacobian of any point on
    /// them (and of the tip) is its velocity per joint rate, by finite differences.
    #[test]
    fn capsule_segments_chain_the_joints_and_their_jacobians_are_exact() {
        let arm = SpatialArm { chain: crooked(), tip: Vec3::new(0.0, 0.0, 0.107), radii: [0.06; 7] };
        let q = Joints::<7>::from([0.4, -0.7, 0.2, -1.9, 0.5, 1.3, -0.6]);
        let pose = arm.pose(&q);
        for i in 0..7 {
            let end = pose.start(i) + pose.length(i) * pose.axis(i);
            let next = if i + 1 < 7 { pose.start(i + 1) } else { pose.tip() };
            assert!((end - next).norm() < 1e-12, "link {i}");
        }
        // crooked()'s joints 0-1 and 4-5 share an origin.
        assert_eq!((pose.length(0), pose.axis(0)), (0.0, Vec3::zeros()));
        assert_eq!(pose.length(4), 0.0);
        let h = 1e-6;
        let moved = |k: usize, by: f64| {
            let mut q2 = q;
            q2[k] += by;
            arm.pose(&q2)
        };
        for i in 0..7 {
            let alpha = 0.6 * pose.length(i);
            let j = pose.point_jacobian(i, alpha);
            for k in 0..7 {
                // The same material point: the same alpha along the moved link.
                let at = |p: &CapsulePose<7>| p.start(i) + alpha * p.axis(i);
                let fd = (at(&moved(k, h)) - at(&moved(k, -h))) / (2.0 * h);
                assert!((j.column(k) - fd).norm() < 1e-8, "link {i}, joint {k}");
            }
        }
        let jt = pose.tip_jacobian();
        for k in 0..7 {
            let fd = (moved(k, h).tip() - moved(k, -h).tip()) / (2.0 * h);
            assert!((jt.column(k) - fd).norm() < 1e-8, "tip, joint {k}");
        }
    }
}
