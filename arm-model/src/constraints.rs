//! Obstacle-avoidance constraints: which critical points count, which are active, and
//! their E_c, dE_c and Jacobian rows, (15) and (20)-(24) of the paper.
//!
//! The controller uses the active rows to push links away; the supervisor calls the
//! same function on the state it sees to enforce the c <= r policy on its own.

use crate::critical_point::{closest_on_segment, Clip, Closest};
use crate::links::LinkSegments;
use crate::obstacle::Obstacle;
use crate::{Joints, MAX_LINKS, MAX_OBSTACLES};
use arrayvec::ArrayVec;
use nalgebra::SMatrix;

/// Grows an SOI with the speed at which a link approaches it, as the paper suggests
/// (Section IV, "wrap"): soi + min(gain * max(0, -dg/dt), max_growth).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SoiGrowth {
    /// Seconds of approach to look ahead; 0 keeps the SOI fixed, as in the paper.
    pub gain_s: f64,
    /// Upper bound on the growth, metres.
    pub max_m: f64,
}

impl SoiGrowth {
    pub const NONE: SoiGrowth = SoiGrowth { gain_s: 0.0, max_m: 0.0 };

    #[inline]
    fn grow(&self, soi: f64, approach_rate: f64) -> f64 {
        soi + (self.gain_s * (-approach_rate).max(0.0)).min(self.max_m)
    }

    /// The most an SOI can grow.
    #[inline]
    fn most(&self) -> f64 {
        if self.gain_s > 0.0 {
            self.max_m.max(0.0)
        } else {
            0.0
        }
    }
}

/// One (link, obstacle) pair: its critical point and constraint terms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkObstacle<const N: usize, const D: usize = 2> {
    /// 0-based link index i.
    pub link: usize,
    /// 0-based obstacle index j.
    pub obstacle: usize,
    pub closest: Closest<D>,
    /// Whether this critical point counts as a constraint. A point clipped to a joint
    /// counts once, and only where it is a local minimum of distance along the arm.
    pub counted: bool,
    /// Whether the SOI can reach the point this cycle, however fast it approaches.
    /// Only such pairs can be active; for the others (`near` false) `g_dot` and
    /// `jacobian` are not computed (zero) and the SOI is not grown.
    pub near: bool,
    /// The SOI used this cycle (grown with approach speed where configured).
    pub soi: f64,
    /// g_ij = d_c - soi, (15), with d_c from the link's surface (a capsule's radius
    /// less; the segment itself in the plane); negative when the point is inside the SOI.
    pub g: f64,
    /// dg/dt, (22): the approach velocity projected on the normal.
    pub g_dot: f64,
    /// (J_c)_ij = normal' J_Xc, (24): the gradient of g with respect to theta.
    pub jacobian: SMatrix<f64, 1, N>,
    /// Distance from the link's surface to the obstacle's true surface.
    pub clearance: f64,
}

/// An inequality constraint g >= 0 of (13): an obstacle's SOI, a joint limit's layer.
/// Its error and rate are those of (21)-(22), zero while it is inactive.
pub trait Inequality {
    /// Active in the sense of (20).
    fn is_active(&self) -> bool;
    fn g(&self) -> f64;
    fn g_dot(&self) -> f64;

    /// E_c, (21): the depth inside the SOI. Zero when inactive, (13).
    #[inline]
    fn error(&self) -> f64 {
        if self.is_active() {
            -self.g()
        } else {
            0.0
        }
    }

    /// dE_c = -dg/dt, (22). Zero when inactive, (13).
    #[inline]
    fn error_rate(&self) -> f64 {
        if self.is_active() {
            -self.g_dot()
        } else {
            0.0
        }
    }
}

impl<const N: usize, const D: usize> Inequality for LinkObstacle<N, D> {
    /// Counted, and inside the SOI.
    #[inline]
    fn is_active(&self) -> bool {
        self.counted && self.g < 0.0
    }
    #[inline]
    fn g(&self) -> f64 {
        self.g
    }
    #[inline]
    fn g_dot(&self) -> f64 {
        self.g_dot
    }
}

/// Every (link, obstacle) pair of one cycle; fixed capacity, no heap.
pub type Pairs<const N: usize, const D: usize = 2> =
    ArrayVec<LinkObstacle<N, D>, { MAX_LINKS * MAX_OBSTACLES }>;

/// The critical point of every link relative to every obstacle, with its constraint
/// terms, (17)-(24), for a planar or a spatial arm. `pairs` is cleared and refilled,
/// link-major.
pub fn link_obstacle_pairs<const N: usize, const D: usize>(
    pose: &impl LinkSegments<D, N>,
    theta_dot: &Joints<N>,
    obstacles: &[Obstacle<D>],
    growth: SoiGrowth,
    pairs: &mut Pairs<N, D>,
) {
    pairs.clear();
    let k = obstacles.len().min(MAX_OBSTACLES);
    for link in 0..N {
        let radius = pose.radius(link);
        for (j, obstacle) in obstacles.iter().take(k).enumerate() {
            let length = if link == N - 1 {
                (pose.length(link) - obstacle.tip_exempt).max(0.0)
            } else {
                pose.length(link)
            };
            let closest = closest_on_segment(pose.start(link), pose.axis(link), length, obstacle);
            let near = closest.distance - radius < obstacle.soi + growth.most();
            let (jacobian, g_dot) = if near {
                let jx = pose.point_jacobian(link, closest.alpha);
                // (22): the critical point's velocity less the obstacle's, on the normal.
                (closest.normal.transpose() * jx, closest.normal.dot(&(jx * theta_dot - obstacle.velocity)))
            } else {
                // Out of reach of any SOI it can have: the row is never used, so the
                // real-time step does not compute it.
                (SMatrix::zeros(), 0.0)
            };
            let soi = growth.grow(obstacle.soi, g_dot);
            pairs.push(LinkObstacle {
                link,
                obstacle: j,
                closest,
                counted: true,
                near,
                soi,
                g: closest.distance - radius - soi,
                g_dot,
                jacobian,
                clearance: closest.distance - radius - obstacle.radius,
            });
        }
    }
    let lengths: [f64; N] = core::array::from_fn(|i| pose.length(i));
    apply_joint_rule(pairs, k, &lengths);
}

/// A point clipped to the start of link i > 1 is either the tip of link i - 1 (counted
/// there) or not a local minimum (link i - 1 comes closer). A point clipped to the tip
/// of link i < n is a local minimum only if link i + 1 is clipped to that joint too.
///
/// A link of no length (two joints at one point, as spatial arms have) is only that
/// joint: it never counts, and the rule looks past it to the links on either side.
fn apply_joint_rule<const N: usize, const D: usize>(
    pairs: &mut Pairs<N, D>,
    obstacles: usize,
    lengths: &[f64; N],
) {
    let has_length = |i: &usize| lengths[*i] > 0.0;
    for idx in 0..pairs.len() {
        let p = &pairs[idx];
        let counted = match p.closest.clip {
            _ if !has_length(&p.link) => false,
            Clip::Start => !(0..p.link).any(|i| has_length(&i)),
            Clip::End => match (p.link + 1..N).find(has_length) {
                Some(next) => pairs[idx + (next - p.link) * obstacles].closest.clip == Clip::Start,
                None => true,
            },
            Clip::Interior => true,
        };
        pairs[idx].counted = counted;
    }
}

/// Avoidance off (`[avoidance] enabled = false`): every pair stays measured, its
/// clearance recorded, and none is a constraint, so none is active in (20) and none
/// pushes in (11).
pub fn disregard<const N: usize, const D: usize>(pairs: &mut Pairs<N, D>) {
    pairs.iter_mut().for_each(|p| p.counted = false);
}

/// c, the number of active constraints, (20).
pub fn active_count<const N: usize, const D: usize>(pairs: &Pairs<N, D>) -> usize {
    pairs.iter().filter(|p| p.is_active()).count()
}

/// The smallest distance from any link to any obstacle's true surface, with its 0-based
/// link index; `None` when there are no obstacles.
pub fn min_clearance<const N: usize, const D: usize>(pairs: &Pairs<N, D>) -> Option<(f64, usize)> {
    pairs.iter().map(|p| (p.clearance, p.link)).fold(None, |best, c| match best {
        Some(b) if b.0 <= c.0 => Some(b),
        _ => Some(c),
    })
}

/// The smallest distance from each link to any obstacle's true surface, by 0-based link;
/// infinite for a link with no obstacle (or when there are none).
pub fn link_clearances<const N: usize, const D: usize>(pairs: &Pairs<N, D>) -> [f64; N] {
    let mut out = [f64::INFINITY; N];
    for p in pairs {
        out[p.link] = out[p.link].min(p.clearance);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Pose;
    use crate::Vec2;

    const L: [f64; 4] = [1.0, 1.0, 1.0, 1.0];

    fn pairs_at(theta: &Joints<4>, qd: &Joints<4>, obstacles: &[Obstacle]) -> Pairs<4> {
        let mut pairs = Pairs::new();
        link_obstacle_pairs(&Pose::new(&L, theta), qd, obstacles, SoiGrowth::NONE, &mut pairs);
        pairs
    }

    fn obstacles() -> [Obstacle; 3] {
        let mut moving = Obstacle::disk(Vec2::new(1.6, 1.1), 0.2, 0.4);
        moving.velocity = Vec2::new(-0.3, 0.2);
        [
            Obstacle::disk(Vec2::new(0.5, 0.75), 0.65, 0.75),
            moving,
            Obstacle::rectangle(Vec2::new(2.0, -0.4), Vec2::new(f64::INFINITY, 0.3), 0.05),
        ]
    }

    /// The obstacles with SOIs that reach every link: every pair's row is computed, and
    /// g shifts by a constant, which leaves its derivatives as they were.
    fn reaching_everywhere<const D: usize>(obstacles: &[Obstacle<D>]) -> Vec<Obstacle<D>> {
        obstacles.iter().map(|o| Obstacle { soi: 100.0, ..*o }).collect()
    }

    /// A pair no SOI can reach this cycle, however fast it closes, gets no row: it is
    /// not near, and inactive.
    #[test]
    fn pairs_out_of_every_soi_reach_are_not_near_and_get_no_row() {
        let theta = Joints::<4>::new(0.3, -0.7, 1.1, -0.4);
        let qd = Joints::<4>::new(0.4, -0.2, 0.9, 0.5);
        let growth = SoiGrowth { gain_s: 0.3, max_m: 0.1 };
        let mut pairs = Pairs::<4>::new();
        link_obstacle_pairs(&Pose::new(&L, &theta), &qd, &obstacles(), growth, &mut pairs);
        let (near, far): (Vec<&LinkObstacle<4>>, Vec<_>) = pairs.iter().partition(|p| p.near);
        assert!(!near.is_empty() && !far.is_empty());
        for p in far {
            assert!(p.closest.distance - p.soi - 0.1 >= 0.0 && !p.is_active(), "{p:?}");
            assert_eq!((p.g_dot, p.jacobian), (0.0, SMatrix::zeros()));
        }
        for p in near {
            assert!(p.closest.distance - p.soi < 0.1 + 1e-12, "{p:?}");
        }
    }

    /// (24): each J_c row is the gradient of the distance, by central differences.
    #[test]
    fn constraint_rows_match_finite_differences() {
        let theta = Joints::<4>::new(0.3, -0.7, 1.1, -0.4);
        let zero = Joints::<4>::zeros();
        let h = 1e-6;
        let obstacles = reaching_everywhere(&obstacles());
        let base = pairs_at(&theta, &zero, &obstacles);
        for (idx, p) in base.iter().enumerate() {
            assert!(p.near);
            if p.closest.distance <= 0.0 {
                continue;
            }
            for k in 0..4 {
                let (mut plus, mut minus) = (theta, theta);
                plus[k] += h;
                minus[k] -= h;
                let fd = (pairs_at(&plus, &zero, &obstacles)[idx].g
                    - pairs_at(&minus, &zero, &obstacles)[idx].g)
                    / (2.0 * h);
                assert!(
                    (fd - p.jacobian[k]).abs() < 1e-6,
                    "link {} obst {} k {k}: {fd} vs {}",
                    p.link,
                    p.obstacle,
                    p.jacobian[k]
                );
            }
        }
    }

    /// (22): dg/dt along a motion of the arm and of the obstacles, by central differences.
    #[test]
    fn constraint_rates_match_finite_differences() {
        let theta = Joints::<4>::new(0.3, -0.7, 1.1, -0.4);
        let qd = Joints::<4>::new(0.4, -0.2, 0.9, 0.5);
        let h = 1e-6;
        let at = |t: f64| {
            let moved: Vec<Obstacle> = reaching_everywhere(&obstacles())
                .iter()
                .map(|o| Obstacle { position: o.position + o.velocity * t, ..*o })
                .collect();
            pairs_at(&(theta + qd * t), &qd, &moved)
        };
        let now = at(0.0);
        let (next, prev) = (at(h), at(-h));
        for idx in 0..now.len() {
            let fd = (next[idx].g - prev[idx].g) / (2.0 * h);
            assert!((fd - now[idx].g_dot).abs() < 1e-6, "pair {idx}: {fd} vs {}", now[idx].g_dot);
            assert!((now[idx].error_rate() - if now[idx].is_active() { -fd } else { 0.0 }).abs() < 1e-6);
        }
    }

    #[test]
    fn error_is_depth_inside_the_soi_equation_21() {
        // Straight arm along x; disk just above link 2's middle.
        let theta = Joints::<4>::zeros();
        let o = [Obstacle::disk(Vec2::new(1.5, 0.6), 0.4, 0.7)];
        let pairs = pairs_at(&theta, &Joints::zeros(), &o);
        let p = pairs.iter().find(|p| p.link == 1).unwrap();
        assert!(p.is_active());
        assert!((p.error() - (0.7 - 0.6)).abs() < 1e-12);
        assert!((p.clearance - (0.6 - 0.4)).abs() < 1e-12);
        assert_eq!(active_count(&pairs), 1);
        assert_eq!(min_clearance(&pairs).map(|c| c.1), Some(1));
    }

    /// The tip of link i and the base of link i+1 are one point: it must count once.
    #[test]
    fn a_joint_nearest_the_obstacle_counts_once() {
        // Arm bent at joint 2 away from an obstacle placed on the outside of the bend,
        // so both adjacent links are clipped to that joint.
        let theta = Joints::<4>::new(0.0, 1.2, 0.0, 0.0);
        let joint = Vec2::new(1.0, 0.0);
        let outward = Vec2::new(1.0, -0.6).normalize();
        let o = [Obstacle::disk(joint + outward * 0.3, 0.1, 0.35)];
        let pairs = pairs_at(&theta, &Joints::zeros(), &o);
        let near: Vec<_> = pairs.iter().filter(|p| p.closest.distance < 0.35).collect();
        assert_eq!(near.len(), 2, "both links are near the joint");
        assert_eq!(active_count(&pairs), 1, "{pairs:#?}");
        assert!(pairs[0].is_active() && !pairs[1].is_active());
    }

    /// A joint point that is not a local minimum along the arm does not count.
    #[test]
    fn a_clipped_point_beside_a_nearer_interior_point_does_not_count() {
        // Straight arm; disk above the middle of link 2 but within reach of joint 2.
        let o = [Obstacle::disk(Vec2::new(1.3, 0.2), 0.05, 0.5)];
        let pairs = pairs_at(&Joints::zeros(), &Joints::zeros(), &o);
        // Link 1 is clipped at its tip, link 2 is interior: only link 2 counts.
        assert_eq!(pairs[0].closest.clip, Clip::End);
        assert!(pairs[0].g < 0.0 && !pairs[0].counted);
        assert!(pairs[1].is_active());
        assert_eq!(active_count(&pairs), 1);
    }

    #[test]
    fn soi_grows_with_approach_speed_only() {
        let growth = SoiGrowth { gain_s: 0.1, max_m: 0.05 };
        assert_eq!(growth.grow(0.2, 0.3), 0.2);
        assert!((growth.grow(0.2, -0.3) - 0.23).abs() < 1e-12);
        assert!((growth.grow(0.2, -3.0) - 0.25).abs() < 1e-12);
    }

    #[test]
    fn tip_exemption_shortens_only_the_last_link() {
        let mut o = Obstacle::rectangle(Vec2::new(3.96, -1.0), Vec2::new(1.0, 2.0), 0.05);
        o.tip_exempt = 0.1;
        let pairs = pairs_at(&Joints::zeros(), &Joints::zeros(), &[o]);
        let last = pairs.iter().find(|p| p.link == 3).unwrap();
        assert!((last.closest.alpha - 0.9).abs() < 1e-12);
        assert!((last.clearance - 0.06).abs() < 1e-12);
        assert!(!last.is_active(), "0.06 from the face is outside the 0.05 layer");
    }

    /// A spatial arm whose joints 1 and 2 share an origin (link 1 has no length): up
    /// the z axis, with capsules of 0.05 m.
    fn spatial_arm() -> crate::spatial::SpatialArm<4> {
        use crate::spatial::{Chain, Revolute};
        let j = |z: f64, axis: [f64; 3]| Revolute::new([0.0, 0.0, z], [0.0; 3], axis);
        crate::spatial::SpatialArm {
            chain: Chain {
                joints: [
                    j(0.0, [0.0, 0.0, 1.0]),
                    j(0.5, [0.0, 1.0, 0.0]),
                    j(0.0, [1.0, 0.0, 0.0]),
                    j(0.5, [0.0, 1.0, 0.0]),
                ],
            },
            tip: nalgebra::Vector3::new(0.0, 0.0, 0.3),
            radii: [0.05; 4],
        }
    }

    fn spatial_pairs(q: &Joints<4>, obstacles: &[Obstacle<3>]) -> Pairs<4, 3> {
        use crate::links::Kinematics;
        let mut pairs = Pairs::new();
        link_obstacle_pairs(&spatial_arm().pose(q), &Joints::zeros(), obstacles, SoiGrowth::NONE, &mut pairs);
        pairs
    }

    /// The joint rule looks past a link of no length: a sphere nearest the shared joint
    /// counts once; one nearest the inside of the link after it counts there only.
    #[test]
    fn a_link_of_no_length_is_a_joint_to_the_joint_rule() {
        let q = Joints::<4>::zeros();
        let at_joint = [Obstacle::sphere(nalgebra::Vector3::new(0.5, 0.0, 0.5), 0.1, 0.6)];
        let pairs = spatial_pairs(&q, &at_joint);
        assert_eq!(active_count(&pairs), 1, "{pairs:?}");
        assert!(pairs[0].is_active() && pairs[0].closest.clip == Clip::End);
        assert!((pairs[0].clearance - (0.5 - 0.05 - 0.1)).abs() < 1e-12, "capsule surface to sphere surface");
        // Just above the joint: link 2's inside is nearer than the joint, which no
        // longer counts (the rule that ignored the empty link 1 counted both).
        let above = [Obstacle::sphere(nalgebra::Vector3::new(0.5, 0.0, 0.6), 0.1, 0.6)];
        let pairs = spatial_pairs(&q, &above);
        assert_eq!(active_count(&pairs), 1, "{pairs:?}");
        assert!(pairs[2].is_active() && pairs[2].closest.clip == Clip::Interior);
        assert!(!pairs[1].counted, "a link of no length never counts");
    }

    /// (24) in space: each J_c row is the gradient of g for spheres and boxes, by central
    /// differences.
    #[test]
    fn spatial_constraint_rows_match_finite_differences() {
        let q = Joints::<4>::new(0.3, -0.7, 1.1, -0.4);
        let v = nalgebra::Vector3::new;
        let obstacles = [
            Obstacle::sphere(v(0.4, 0.2, 0.6), 0.1, 0.3),
            Obstacle::cuboid(v(-0.8, -0.3, 0.2), v(0.3, 0.6, 0.4), 0.05),
        ];
        let obstacles = reaching_everywhere(&obstacles);
        let base = spatial_pairs(&q, &obstacles);
        let h = 1e-6;
        for (idx, p) in base.iter().enumerate().filter(|(_, p)| p.closest.distance > 0.0) {
            for k in 0..4 {
                let (mut plus, mut minus) = (q, q);
                plus[k] += h;
                minus[k] -= h;
                let fd = (spatial_pairs(&plus, &obstacles)[idx].g - spatial_pairs(&minus, &obstacles)[idx].g)
                    / (2.0 * h);
                assert!(
                    (fd - p.jacobian[k]).abs() < 1e-6,
                    "link {} obstacle {} joint {k}: {fd} vs {}",
                    p.link,
                    p.obstacle,
                    p.jacobian[k]
                );
            }
        }
    }
}
