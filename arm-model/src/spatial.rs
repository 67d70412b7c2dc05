//! Kinematics of a spatial serial arm of revolute joints (SPEC section 13, item 2):
//! where any point of any link is, and its position Jacobian, for any n up to 8. The
//! chain is described as URDF describes one: each joint sits at a fixed transform (its
//! `<origin xyz rpy>`) in its parent link's frame and turns about its own `<axis>`.
//!
//! The planar arm of the paper is the special case of joints about z, each at the end
//! of the link before ([`Chain::planar`]); the tests check that this module gives the
//! planar kinematics' points and Jacobians there, and finite differences everywhere.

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
}
