//! The critical point of a link relative to an obstacle: the point of the link
//! nearest to it, equations (17)-(19) of the paper, for point and box cores.

use crate::obstacle::{Core, Obstacle};
use crate::Vec2;

/// The point of one link nearest to one obstacle's core.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    /// Distance along the link from its joint, alpha_ij of (17), in [0, length].
    pub alpha: f64,
    /// The critical point (X_c)_ij, (18).
    pub point: Vec2,
    /// Signed distance from the core, (d_c)_ij of (19); negative only inside a box.
    pub distance: f64,
    /// Unit vector from the nearest core point towards the critical point: the
    /// direction in which the distance grows, (X_c - X_0) / d_c in (22)-(24).
    pub normal: Vec2,
    /// Where (17) put the point: clipped to the link's start, its end, or between.
    pub clip: Clip,
}

/// Whether a critical point was clipped to an end of its link by (17).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clip {
    Start,
    Interior,
    End,
}

/// The point of the segment `start + alpha * axis`, alpha in [0, length], nearest to
/// the obstacle's core.
pub fn closest_on_segment(start: Vec2, axis: Vec2, length: f64, obstacle: &Obstacle) -> Closest {
    let alpha = match obstacle.core {
        Core::Point => point_alpha(start, axis, length, obstacle.position),
        Core::Box { size } => box_alpha(start, axis, length, obstacle, size),
    };
    let point = start + alpha * axis;
    let (distance, mut normal) = obstacle.signed_distance(point);
    if normal == Vec2::zeros() {
        // The link passes through a disk's centre: move away sideways.
        normal = Vec2::new(-axis.y, axis.x);
    }
    let clip = if alpha <= 0.0 {
        Clip::Start
    } else if alpha >= length {
        Clip::End
    } else {
        Clip::Interior
    };
    Closest { alpha, point, distance, normal, clip }
}

/// (17): alpha = e' p, clipped to the link.
fn point_alpha(start: Vec2, axis: Vec2, length: f64, centre: Vec2) -> f64 {
    axis.dot(&(centre - start)).clamp(0.0, length)
}

/// For a box the squared distance along the segment is piecewise quadratic: its
/// pieces meet where the segment crosses a side's line, and inside a corner's region it
/// is smallest at the projection of that corner. The minimum over the segment is at
/// one of these candidates or at an end, so checking them all is exact.
fn box_alpha(start: Vec2, axis: Vec2, length: f64, obstacle: &Obstacle, size: Vec2) -> f64 {
    let lo = obstacle.position;
    let hi = lo + size;
    let mut best = (f64::INFINITY, 0.0);
    let mut consider = |alpha: f64| {
        let alpha = alpha.clamp(0.0, length);
        let d = obstacle.signed_distance(start + alpha * axis).0;
        if d < best.0 {
            best = (d, alpha);
        }
    };
    consider(0.0);
    consider(length);
    for axis_index in 0..2 {
        for bound in [lo[axis_index], hi[axis_index]] {
            if bound.is_finite() && axis[axis_index] != 0.0 {
                consider((bound - start[axis_index]) / axis[axis_index]);
            }
        }
    }
    for cx in [lo.x, hi.x] {
        for cy in [lo.y, hi.y] {
            if cx.is_finite() && cy.is_finite() {
                consider(axis.dot(&(Vec2::new(cx, cy) - start)));
            }
        }
    }
    if best.0 > 0.0 {
        return best.1;
    }
    // The segment enters the box. The signed distance is convex along the segment, so
    // a golden-section search finds the deepest point.
    deepest_alpha(|a| obstacle.signed_distance(start + a * axis).0, length)
}

fn deepest_alpha(f: impl Fn(f64) -> f64, length: f64) -> f64 {
    const INV_PHI: f64 = 0.618_033_988_749_894_8;
    let (mut a, mut b) = (0.0, length);
    for _ in 0..80 {
        let c = b - INV_PHI * (b - a);
        let d = a + INV_PHI * (b - a);
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    0.5 * (a + b)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small deterministic generator, so failures reproduce.
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }
        fn range(&mut self, lo: f64, hi: f64) -> f64 {
            lo + (hi - lo) * self.next()
        }
    }

    fn brute_force(start: Vec2, axis: Vec2, length: f64, obstacle: &Obstacle) -> f64 {
        (0..=4_000)
            .map(|k| obstacle.signed_distance(start + axis * (length * k as f64 / 4_000.0)).0)
            .fold(f64::INFINITY, f64::min)
    }

    fn random_obstacles(rng: &mut Lcg) -> [Obstacle; 3] {
        let p = Vec2::new(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0));
        let size = Vec2::new(rng.range(0.1, 1.5), rng.range(0.1, 1.5));
        [
            Obstacle::disk(p, 0.3, 0.4),
            Obstacle::rectangle(p, size, 0.05),
            Obstacle::rectangle(p, Vec2::new(f64::INFINITY, f64::INFINITY), 0.05),
        ]
    }

    #[test]
    fn critical_points_match_brute_force_on_random_segments() {
        let mut rng = Lcg(7);
        for _ in 0..400 {
            let start = Vec2::new(rng.range(-3.0, 3.0), rng.range(-3.0, 3.0));
            let phi = rng.range(-3.2, 3.2);
            let axis = Vec2::new(phi.cos(), phi.sin());
            let length = rng.range(0.2, 2.0);
            for obstacle in random_obstacles(&mut rng) {
                let c = closest_on_segment(start, axis, length, &obstacle);
                let brute = brute_force(start, axis, length, &obstacle);
                // Never worse than any sampled point, and no better than the true minimum
                // by more than the sampling step can hide.
                assert!(c.distance <= brute + 1e-9, "{obstacle:?}: {} > {brute}", c.distance);
                assert!(c.distance >= brute - length / 4_000.0, "{obstacle:?}: {} << {brute}", c.distance);
                assert!((0.0..=length).contains(&c.alpha));
                assert!((c.point - (start + c.alpha * axis)).norm() < 1e-12);
                assert!((c.normal.norm() - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn equation_17_clips_alpha_to_the_link() {
        let o = Obstacle::disk(Vec2::new(-1.0, 0.5), 0.1, 0.2);
        let c = closest_on_segment(Vec2::zeros(), Vec2::new(1.0, 0.0), 1.0, &o);
        assert_eq!((c.alpha, c.clip), (0.0, Clip::Start));
        let o = Obstacle::disk(Vec2::new(3.0, 0.5), 0.1, 0.2);
        let c = closest_on_segment(Vec2::zeros(), Vec2::new(1.0, 0.0), 1.0, &o);
        assert_eq!((c.alpha, c.clip), (1.0, Clip::End));
        let o = Obstacle::disk(Vec2::new(0.25, -0.5), 0.1, 0.2);
        let c = closest_on_segment(Vec2::zeros(), Vec2::new(1.0, 0.0), 1.0, &o);
        assert!((c.alpha - 0.25).abs() < 1e-15);
        assert!((c.distance - 0.5).abs() < 1e-15);
        assert!((c.normal - Vec2::new(0.0, 1.0)).norm() < 1e-15);
    }

    #[test]
    fn a_segment_through_a_box_reports_its_deepest_point() {
        let o = Obstacle::rectangle(Vec2::new(0.0, 0.0), Vec2::new(1.0, 1.0), 0.05);
        // Horizontal segment through y = 0.3: deepest at 0.3 from the bottom face.
        let c = closest_on_segment(Vec2::new(-1.0, 0.3), Vec2::new(1.0, 0.0), 3.0, &o);
        assert!((c.distance + 0.3).abs() < 1e-9, "{c:?}");
        // The deepest points form a plateau; any of them, with its face's normal, will do.
        assert_eq!(o.signed_distance(c.point), (c.distance, c.normal));
        assert!((c.normal.norm() - 1.0).abs() < 1e-12);
    }
}
