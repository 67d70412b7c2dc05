//! Planar trajectories (paths in time) for the desired end-effector and for obstacles,
//! in three kinds (SPEC section 12): the paper's `offset + a sin(wt) + b cos(wt)` per
//! axis, constant velocity (`start + velocity t`), and piecewise-linear waypoints
//! `[t, x, y]` that hold the last. Each gives exact position, velocity and acceleration
//! for the controller's feedforward.
//!
//! Every trajectory of the paper's Section IV is of the sine kind: the desired
//! end-effector paths of all four simulations and the moving obstacle's centre.

use crate::Vec2;
use serde::Deserialize;

/// `p(t) = offset + sin_amp * sin(omega t) + cos_amp * cos(omega t)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinePath {
    pub offset: [f64; 2],
    pub sin_amp: [f64; 2],
    pub cos_amp: [f64; 2],
    /// Angular rate, rad/s.
    pub omega: f64,
}

/// The most waypoints a path may have: a path is part of every obstacle sample's
/// source, and stays a fixed-size value.
pub const MAX_WAYPOINTS: usize = 64;

/// One of the three kinds. A scenario file writes it as an inline table whose keys say
/// the kind: `{ offset, sin_amp, cos_amp, omega }`, `{ start, velocity }` or
/// `{ waypoints = [[t, x, y], ...] }`.
// Fixed-size on purpose (1.5 KiB at most): a scenario has a handful of paths, and a
// path with no heap stays Copy, as the obstacles sampled from it are.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "PathSpec")]
pub enum Trajectory {
    Sine(SinePath),
    /// `p(t) = start + velocity t`.
    Linear {
        start: [f64; 2],
        velocity: [f64; 2],
    },
    /// Straight between waypoints `[t, x, y]` in time order; at the first before it,
    /// at the last after it.
    Waypoints {
        points: [[f64; 3]; MAX_WAYPOINTS],
        len: usize,
    },
}

/// Position, velocity and acceleration on a path at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    pub p: Vec2,
    pub v: Vec2,
    pub a: Vec2,
}

/// A path as the file writes it; which keys it has decides its kind.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PathSpec {
    offset: Option<[f64; 2]>,
    sin_amp: Option<[f64; 2]>,
    cos_amp: Option<[f64; 2]>,
    omega: Option<f64>,
    start: Option<[f64; 2]>,
    velocity: Option<[f64; 2]>,
    waypoints: Option<Vec<[f64; 3]>>,
}

const KINDS: &str =
    "a path is one of { offset, sin_amp, cos_amp, omega }, { start, velocity } or { waypoints = [[t, x, y], ...] }";

impl TryFrom<PathSpec> for Trajectory {
    type Error = String;

    fn try_from(s: PathSpec) -> Result<Trajectory, String> {
        let sine = s.offset.is_some() || s.sin_amp.is_some() || s.cos_amp.is_some() || s.omega.is_some();
        let linear = s.start.is_some() || s.velocity.is_some();
        match (sine, linear, s.waypoints) {
            (true, false, None) => Ok(Trajectory::Sine(SinePath {
                offset: s.offset.ok_or_else(|| format!("a sine path needs `offset`; {KINDS}"))?,
                sin_amp: s.sin_amp.unwrap_or_default(),
                cos_amp: s.cos_amp.unwrap_or_default(),
                omega: s.omega.unwrap_or_default(),
            })),
            (false, true, None) => Ok(Trajectory::Linear {
                start: s.start.ok_or_else(|| format!("a constant-velocity path needs `start`; {KINDS}"))?,
                velocity: s.velocity.unwrap_or_default(),
            }),
            (false, false, Some(w)) => {
                if w.is_empty() || w.len() > MAX_WAYPOINTS {
                    return Err(format!("`waypoints` holds {} entries; 1 to {MAX_WAYPOINTS}", w.len()));
                }
                let mut points = [[0.0; 3]; MAX_WAYPOINTS];
                points[..w.len()].copy_from_slice(&w);
                Ok(Trajectory::Waypoints { points, len: w.len() })
            }
            (false, false, None) => Err(format!("an empty path; {KINDS}")),
            _ => Err(format!("keys of two kinds in one path; {KINDS}")),
        }
    }
}

impl SinePath {
    pub fn sample(&self, t: f64) -> PathSample {
        let (s, c) = (self.omega * t).sin_cos();
        let w = self.omega;
        let sa = Vec2::from(self.sin_amp);
        let ca = Vec2::from(self.cos_amp);
        PathSample {
            p: Vec2::from(self.offset) + sa * s + ca * c,
            v: (sa * c - ca * s) * w,
            a: -(sa * s + ca * c) * w * w,
        }
    }
}

impl Trajectory {
    /// A path that stays at `p`.
    pub fn fixed(p: [f64; 2]) -> Self {
        Trajectory::Linear { start: p, velocity: [0.0; 2] }
    }

    /// The waypoints of a waypoint path (empty for the other kinds).
    pub fn waypoints(&self) -> &[[f64; 3]] {
        match self {
            Trajectory::Waypoints { points, len } => &points[..*len],
            _ => &[],
        }
    }

    pub fn is_fixed(&self) -> bool {
        match self {
            Trajectory::Sine(s) => s.omega == 0.0 || (s.sin_amp == [0.0; 2] && s.cos_amp == [0.0; 2]),
            Trajectory::Linear { velocity, .. } => *velocity == [0.0; 2],
            Trajectory::Waypoints { .. } => {
                let w = self.waypoints();
                w.iter().all(|p| p[1..] == w[0][1..])
            }
        }
    }

    /// Position, velocity and acceleration at `t`. A waypoint path's velocity is its
    /// segment's (the one that starts at a waypoint, at the waypoint itself) and its
    /// acceleration 0: both are exact inside segments, and the acceleration is not
    /// defined at a waypoint.
    pub fn sample(&self, t: f64) -> PathSample {
        let zero = Vec2::zeros();
        match self {
            Trajectory::Sine(s) => s.sample(t),
            Trajectory::Linear { start, velocity } => {
                let v = Vec2::from(*velocity);
                PathSample { p: Vec2::from(*start) + v * t, v, a: zero }
            }
            Trajectory::Waypoints { .. } => {
                let w = self.waypoints();
                let at = |i: usize| Vec2::new(w[i][1], w[i][2]);
                // The last waypoint at or before t; before the first, the first.
                let i = w.partition_point(|p| p[0] <= t);
                if i == 0 || i == w.len() {
                    let p = at(if i == 0 { 0 } else { w.len() - 1 });
                    return PathSample { p, v: zero, a: zero };
                }
                let (t0, t1) = (w[i - 1][0], w[i][0]);
                let v = (at(i) - at(i - 1)) / (t1 - t0);
                PathSample { p: at(i - 1) + v * (t - t0), v, a: zero }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_toml(text: &str) -> Result<Trajectory, String> {
        #[derive(Deserialize)]
        struct Holder {
            p: Trajectory,
        }
        toml::from_str::<Holder>(&format!("p = {text}")).map(|h| h.p).map_err(|e| e.to_string())
    }

    fn assert_derivatives(path: &Trajectory, times: &[f64]) {
        let h = 1e-6;
        for &t in times {
            let s = path.sample(t);
            let v = (path.sample(t + h).p - path.sample(t - h).p) / (2.0 * h);
            let a = (path.sample(t + h).v - path.sample(t - h).v) / (2.0 * h);
            assert!((v - s.v).norm() < 1e-6, "t = {t}: v {v:?} vs {:?}", s.v);
            assert!((a - s.a).norm() < 1e-4, "t = {t}: a {a:?} vs {:?}", s.a);
        }
    }

    #[test]
    fn sine_derivatives_match_finite_differences() {
        let path =
            from_toml("{ offset = [1.0, 0.0], sin_amp = [2.4, 0.3], cos_amp = [0.1, -2.4], omega = 0.25 }")
                .unwrap();
        assert_derivatives(&path, &[0.0, 1.3, 7.0, 13.9]);
    }

    #[test]
    fn wrap_path_is_a_circle_of_radius_2_4_about_1_0() {
        let path =
            from_toml("{ offset = [1.0, 0.0], sin_amp = [2.4, 0.0], cos_amp = [0.0, -2.4], omega = 0.25 }")
                .unwrap();
        for k in 0..100 {
            let p = path.sample(k as f64 * 0.14).p;
            assert!(((p - Vec2::new(1.0, 0.0)).norm() - 2.4).abs() < 1e-12);
        }
        assert!((path.sample(0.0).p - Vec2::new(1.0, -2.4)).norm() < 1e-12);
    }

    #[test]
    fn constant_velocity_moves_in_a_straight_line_with_exact_derivatives() {
        let path = from_toml("{ start = [0.5, 1.2], velocity = [0.1, -0.2] }").unwrap();
        assert!((path.sample(2.0).p - Vec2::new(0.7, 0.8)).norm() < 1e-15);
        assert_eq!(path.sample(2.0).v, Vec2::new(0.1, -0.2));
        assert_derivatives(&path, &[0.0, 0.7, 3.0]);
        assert!(!path.is_fixed());
        assert!(from_toml("{ start = [1.0, 2.0] }").unwrap().is_fixed());
    }

    #[test]
    fn waypoints_interpolate_and_hold_the_ends() {
        let path = from_toml("{ waypoints = [[1.0, 0.0, 0.0], [3.0, 2.0, 0.0], [4.0, 2.0, 1.0]] }").unwrap();
        let p = |t: f64| path.sample(t).p;
        assert_eq!(p(0.0), Vec2::new(0.0, 0.0), "the first before it");
        assert_eq!(p(2.0), Vec2::new(1.0, 0.0));
        assert_eq!(p(3.5), Vec2::new(2.0, 0.5));
        assert_eq!(p(9.0), Vec2::new(2.0, 1.0), "the last after it");
        assert_eq!(path.sample(2.0).v, Vec2::new(1.0, 0.0));
        assert_eq!(path.sample(3.0).v, Vec2::new(0.0, 1.0), "a waypoint starts its segment");
        assert_eq!(path.sample(9.0).v, Vec2::zeros());
        // Inside segments, away from the waypoints, the derivatives are exact.
        assert_derivatives(&path, &[0.5, 1.5, 2.9, 3.5, 5.0]);
    }

    #[test]
    fn a_path_of_no_kind_or_two_kinds_is_refused_saying_the_kinds() {
        for bad in [
            "{ }",
            "{ offset = [0.0, 0.0], start = [0.0, 0.0] }",
            "{ start = [0.0, 0.0], waypoints = [[0.0, 1.0, 1.0]] }",
            "{ sin_amp = [1.0, 0.0] }",
            "{ velocity = [1.0, 0.0] }",
            "{ waypoints = [] }",
        ] {
            let e = from_toml(bad).unwrap_err();
            assert!(e.contains("a path is one of") || e.contains("entries"), "{bad}: {e}");
        }
        assert!(from_toml("{ begin = [0.0, 0.0] }").unwrap_err().contains("begin"));
    }
}
