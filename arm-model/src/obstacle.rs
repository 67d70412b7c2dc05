//! Obstacles as the controller and supervisor see them at one instant.
//!
//! Every obstacle is a convex *core* grown by a radius: a disk is a point grown by its
//! radius; an axis-aligned rectangle (or quadrant, with infinite sides) is a box grown
//! by nothing. Distances are measured from the core, so one rule serves both shapes:
//! the true surface lies at `radius` from the core, the space of influence (SOI) at
//! `soi`. For a disk `soi` is the paper's SOI radius r_0; for a rectangle it is the
//! thickness of its boundary layer.

use crate::{Vec2, MAX_OBSTACLES};

/// The obstacles of one instant, in a fixed-capacity list (no heap).
pub type ObstacleList = arrayvec::ArrayVec<Obstacle, MAX_OBSTACLES>;

/// The convex set an obstacle is grown from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Core {
    /// A point at the obstacle's position (a disk's centre).
    Point,
    /// An axis-aligned box from the obstacle's position (its lower-left corner) to
    /// position + size. A side may be infinite: a quadrant is `size = [inf, inf]`.
    Box { size: Vec2 },
}

/// One obstacle at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    pub core: Core,
    /// Disk centre, or box lower-left corner.
    pub position: Vec2,
    /// Velocity of the whole obstacle (it translates rigidly).
    pub velocity: Vec2,
    /// Distance from the core to the true surface (disk radius; 0 for a box).
    pub radius: f64,
    /// Distance from the core to the edge of the space of influence.
    pub soi: f64,
    /// Length of the last link's tip that this obstacle does not constrain: the
    /// end-effector is meant to touch it there.
    pub tip_exempt: f64,
}

impl Obstacle {
    pub fn disk(centre: Vec2, radius: f64, soi: f64) -> Self {
        Obstacle {
            core: Core::Point,
            position: centre,
            velocity: Vec2::zeros(),
            radius,
            soi,
            tip_exempt: 0.0,
        }
    }

    pub fn rectangle(min_corner: Vec2, size: Vec2, boundary_layer: f64) -> Self {
        Obstacle {
            core: Core::Box { size },
            position: min_corner,
            velocity: Vec2::zeros(),
            radius: 0.0,
            soi: boundary_layer,
            tip_exempt: 0.0,
        }
    }

    /// The point of the core nearest to `p`.
    pub fn nearest_core_point(&self, p: Vec2) -> Vec2 {
        match self.core {
            Core::Point => self.position,
            Core::Box { size } => {
                let hi = self.position + size;
                Vec2::new(p.x.clamp(self.position.x, hi.x), p.y.clamp(self.position.y, hi.y))
            }
        }
    }

    /// Signed distance from `p` to the core (negative inside a box) and the unit
    /// direction in which that distance grows fastest.
    pub fn signed_distance(&self, p: Vec2) -> (f64, Vec2) {
        let q = self.nearest_core_point(p);
        let d = (p - q).norm();
        if d > 0.0 {
            return (d, (p - q) / d);
        }
        match self.core {
            // On the centre itself any direction is as good; the caller overrides it.
            Core::Point => (0.0, Vec2::zeros()),
            Core::Box { size } => {
                // Inside: the nearest face gives depth and outward normal.
                let hi = self.position + size;
                let faces = [
                    (p.x - self.position.x, Vec2::new(-1.0, 0.0)),
                    (hi.x - p.x, Vec2::new(1.0, 0.0)),
                    (p.y - self.position.y, Vec2::new(0.0, -1.0)),
                    (hi.y - p.y, Vec2::new(0.0, 1.0)),
                ];
                let (depth, n) = faces.into_iter().fold((f64::INFINITY, Vec2::zeros()), |best, f| {
                    if f.0 < best.0 {
                        f
                    } else {
                        best
                    }
                });
                (-depth, n)
            }
        }
    }
}
