//! Obstacles as the controller and supervisor see them at one instant, in the plane
//! (`D = 2`, the paper's) or in space (`D = 3`).
//!
//! Every obstacle is a convex *core* grown by a radius: a disk (sphere) is a point grown
//! by its radius; an axis-aligned rectangle (box; or quadrant, with infinite sides) is a
//! box grown by nothing. Distances are measured from the core, so one rule serves every
//! shape: the true surface lies at `radius` from the core, the space of influence (SOI)
//! at `soi`. For a disk or sphere `soi` is the paper's SOI radius r_0; for a box it is
//! the thickness of its boundary layer.

use crate::{Vec2, MAX_OBSTACLES};
use nalgebra::SVector;

/// The obstacles of one instant, in a fixed-capacity list (no heap).
pub type ObstacleList<const D: usize = 2> = arrayvec::ArrayVec<Obstacle<D>, MAX_OBSTACLES>;

/// Where a scenario's obstacles are at any instant: what the supervisor builds each
/// cycle's set from. Planar and spatial scenarios both are such paths.
pub trait ObstaclePaths<const D: usize>: std::fmt::Debug + Send + Sync {
    /// Every obstacle at time `t`, in the scenario's order.
    fn obstacles_at(&self, t: f64, out: &mut ObstacleList<D>);
}

/// The convex set an obstacle is grown from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Core<const D: usize = 2> {
    /// A point at the obstacle's position (a disk's or sphere's centre).
    Point,
    /// An axis-aligned box from the obstacle's position (its lowest corner) to
    /// position + size. A side may be infinite: a quadrant is `size = [inf, inf]`.
    Box { size: SVector<f64, D> },
}

/// One obstacle at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle<const D: usize = 2> {
    pub core: Core<D>,
    /// Disk or sphere centre, or the box's lowest corner.
    pub position: SVector<f64, D>,
    /// Velocity of the whole obstacle (it translates rigidly).
    pub velocity: SVector<f64, D>,
    /// Distance from the core to the true surface (disk radius; 0 for a box).
    pub radius: f64,
    /// Distance from the core to the edge of the space of influence.
    pub soi: f64,
    /// Length of the last link's tip that this obstacle does not constrain: the
    /// end-effector is meant to touch it there.
    pub tip_exempt: f64,
}

impl Obstacle<2> {
    pub fn disk(centre: Vec2, radius: f64, soi: f64) -> Self {
        Obstacle::ball(centre, radius, soi)
    }

    pub fn rectangle(min_corner: Vec2, size: Vec2, boundary_layer: f64) -> Self {
        Obstacle::aligned_box(min_corner, size, boundary_layer)
    }
}

impl Obstacle<3> {
    /// A sphere; its SOI is a radius from its centre, as the paper's disks have.
    pub fn sphere(centre: SVector<f64, 3>, radius: f64, soi: f64) -> Self {
        Obstacle::ball(centre, radius, soi)
    }

    /// An axis-aligned box; its SOI is a layer outside its surface, as the rectangle's.
    pub fn cuboid(min_corner: SVector<f64, 3>, size: SVector<f64, 3>, boundary_layer: f64) -> Self {
        Obstacle::aligned_box(min_corner, size, boundary_layer)
    }
}

impl<const D: usize> Obstacle<D> {
    /// A point grown by `radius`: a disk in the plane, a sphere in space.
    pub fn ball(centre: SVector<f64, D>, radius: f64, soi: f64) -> Self {
        Obstacle {
            core: Core::Point,
            position: centre,
            velocity: SVector::zeros(),
            radius,
            soi,
            tip_exempt: 0.0,
        }
    }

    /// An axis-aligned box from `min_corner` to `min_corner + size`.
    pub fn aligned_box(min_corner: SVector<f64, D>, size: SVector<f64, D>, boundary_layer: f64) -> Self {
        Obstacle {
            core: Core::Box { size },
            position: min_corner,
            velocity: SVector::zeros(),
            radius: 0.0,
            soi: boundary_layer,
            tip_exempt: 0.0,
        }
    }

    /// The point of the core nearest to `p`.
    pub fn nearest_core_point(&self, p: SVector<f64, D>) -> SVector<f64, D> {
        match self.core {
            Core::Point => self.position,
            Core::Box { size } => {
                let hi = self.position + size;
                SVector::from_fn(|a, _| p[a].clamp(self.position[a], hi[a]))
            }
        }
    }

    /// Signed distance from `p` to the core (negative inside a box) and the unit
    /// direction in which that distance grows fastest.
    #[inline]
    pub fn signed_distance(&self, p: SVector<f64, D>) -> (f64, SVector<f64, D>) {
        let q = self.nearest_core_point(p);
        let d = (p - q).norm();
        if d > 0.0 {
            return (d, (p - q) / d);
        }
        match self.core {
            // On the centre itself any direction is as good; the caller overrides it.
            Core::Point => (0.0, SVector::zeros()),
            Core::Box { size } => {
                // Inside: the nearest face gives depth and outward normal (the first
                // of equals, lower face before upper, axis by axis).
                let hi = self.position + size;
                let mut best = (f64::INFINITY, SVector::zeros());
                for a in 0..D {
                    for (depth, sign) in [(p[a] - self.position[a], -1.0), (hi[a] - p[a], 1.0)] {
                        if depth < best.0 {
                            best = (depth, SVector::from_fn(|i, _| if i == a { sign } else { 0.0 }));
                        }
                    }
                }
                (-best.0, best.1)
            }
        }
    }
}
