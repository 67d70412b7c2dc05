//! Trajectories (paths in time) for the desired end-effector and for obstacles, in the
//! plane or in space (`D` = 2 or 3), in three kinds (README.md, "Scenarios"): the paper's
//! `offset + a sin(wt) + b cos(wt)` per axis, constant velocity (`start + velocity t`),
//! and piecewise-linear waypoints `[t, x, y(, z)]` that hold the last. Each gives exact
//! position, velocity and acceleration for the controller's feedforward.
//!
//! Every trajectory of the paper's Section IV is of the sine kind: the desired
//! end-effector paths of all four simulations and the moving obstacle's centre.

use nalgebra::SVector;
use serde::Deserialize;

/// `p(t) = offset + sin_amp * sin(omega t) + cos_amp * cos(omega t)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinePath<const D: usize = 2> {
    pub offset: [f64; D],
    pub sin_amp: [f64; D],
    pub cos_amp: [f64; D],
    /// Angular rate, rad/s.
    pub omega: f64,
}

/// The most waypoints a path may have: a path is part of every obstacle sample's
/// source, and stays a fixed-size value.
pub const MAX_WAYPOINTS: usize = 64;

/// One of the three kinds. A scenario file writes it as an inline table whose keys say
/// the kind: `{ offset, sin_amp, cos_amp, omega }`, `{ start, velocity }` or
/// `{ waypoints = [[t, x, y], ...] }` (`[t, x, y, z]` in space).
// Fixed-size on purpose (2 KiB at most): a scenario has a handful of paths, and a
// path with no heap stays Copy, as the obstacles sampled from it are.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(try_from = "PathSpec")]
pub enum Trajectory<const D: usize = 2> {
    Sine(SinePath<D>),
    /// `p(t) = start + velocity t`.
    Linear {
        start: [f64; D],
        velocity: [f64; D],
    },
    /// Straight between waypoints at `times` (increasing); at the first before it, at
    /// the last after it.
    Waypoints {
        times: [f64; MAX_WAYPOINTS],
        points: [[f64; D]; MAX_WAYPOINTS],
        len: usize,
    },
}

/// Position, velocity and acceleration on a path at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample<const D: usize = 2> {
    pub p: SVector<f64, D>,
    pub v: SVector<f64, D>,
    pub a: SVector<f64, D>,
}

/// A path as the file writes it; which keys it has decides its kind. Vectors are read
/// at any length and checked against the path's dimension, so a 2-D path given in 3-D
/// is named, not a parse error.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PathSpec {
    offset: Option<Vec<f64>>,
    sin_amp: Option<Vec<f64>>,
    cos_amp: Option<Vec<f64>>,
    omega: Option<f64>,
    start: Option<Vec<f64>>,
    velocity: Option<Vec<f64>>,
    waypoints: Option<Vec<Vec<f64>>>,
}

const KINDS: &str =
    "a path is one of { offset, sin_amp, cos_amp, omega }, { start, velocity } or { waypoints = [[t, x, y], ...] }";

/// `v` as a D-vector, or why it is not one.
fn vector<const D: usize>(key: &str, v: Option<Vec<f64>>) -> Result<Option<[f64; D]>, String> {
    match v {
        None => Ok(None),
        Some(v) => <[f64; D]>::try_from(v.as_slice())
            .map(Some)
            .map_err(|_| format!("`{key}` holds {} entries; a path in {D}-D needs {D}", v.len())),
    }
}

impl<const D: usize> TryFrom<PathSpec> for Trajectory<D> {
    type Error = String;

    fn try_from(s: PathSpec) -> Result<Trajectory<D>, String> {
        let sine = s.offset.is_some() || s.sin_amp.is_some() || s.cos_amp.is_some() || s.omega.is_some();
        let linear = s.start.is_some() || s.velocity.is_some();
        let zero = [0.0; D];
        match (sine, linear, s.waypoints) {
            (true, false, None) => Ok(Trajectory::Sine(SinePath {
                offset: vector("offset", s.offset)?
                    .ok_or_else(|| format!("a sine path needs `offset`; {KINDS}"))?,
                sin_amp: vector("sin_amp", s.sin_amp)?.unwrap_or(zero),
                cos_amp: vector("cos_amp", s.cos_amp)?.unwrap_or(zero),
                omega: s.omega.unwrap_or_default(),
            })),
            (false, true, None) => Ok(Trajectory::Linear {
                start: vector("start", s.start)?
                    .ok_or_else(|| format!("a constant-velocity path needs `start`; {KINDS}"))?,
                velocity: vector("velocity", s.velocity)?.unwrap_or(zero),
            }),
            (false, false, Some(w)) => {
                if w.is_empty() || w.len() > MAX_WAYPOINTS {
                    return Err(format!("`waypoints` holds {} entries; 1 to {MAX_WAYPOINTS}", w.len()));
                }
                let mut times = [0.0; MAX_WAYPOINTS];
                let mut points = [zero; MAX_WAYPOINTS];
                for (i, p) in w.iter().enumerate() {
                    let Some((t, at)) = p.split_first() else {
                        return Err(format!("`waypoints[{i}]` is empty; each is [t, then {D} coordinates]"));
                    };
                    times[i] = *t;
                    points[i] = <[f64; D]>::try_from(at).map_err(|_| {
                        format!(
                            "`waypoints[{i}]` holds {} coordinates after its time; a path in {D}-D needs {D}",
                            at.len()
                        )
                    })?;
                }
                Ok(Trajectory::Waypoints { times, points, len: w.len() })
            }
            (false, false, None) => Err(format!("an empty path; {KINDS}")),
            _ => Err(format!("keys of two kinds in one path; {KINDS}")),
        }
    }
}

impl<const D: usize> SinePath<D> {
    pub fn sample(&self, t: f64) -> PathSample<D> {
        let (s, c) = (self.omega * t).sin_cos();
        let w = self.omega;
        let sa = SVector::from(self.sin_amp);
        let ca = SVector::from(self.cos_amp);
        PathSample {
            p: SVector::from(self.offset) + sa * s + ca * c,
            v: (sa * c - ca * s) * w,
            a: -(sa * s + ca * c) * w * w,
        }
    }
}

impl<const D: usize> Trajectory<D> {
    /// A path that stays at `p`.
    pub fn fixed(p: [f64; D]) -> Self {
        Trajectory::Linear { start: p, velocity: [0.0; D] }
    }

    /// The waypoints of a waypoint path, `(t, point)` (none for the other kinds).
    pub fn waypoints(&self) -> impl Iterator<Item = (f64, [f64; D])> + '_ {
        let (times, points): (&[f64], &[[f64; D]]) = match self {
            Trajectory::Waypoints { times, points, len } => (&times[..*len], &points[..*len]),
            _ => (&[], &[]),
        };
        times.iter().copied().zip(points.iter().copied())
    }

    pub fn is_fixed(&self) -> bool {
        match self {
            Trajectory::Sine(s) => s.omega == 0.0 || (s.sin_amp == [0.0; D] && s.cos_amp == [0.0; D]),
            Trajectory::Linear { velocity, .. } => *velocity == [0.0; D],
            Trajectory::Waypoints { points, len, .. } => points[..*len].iter().all(|p| *p == points[0]),
        }
    }

    /// Position, velocity and acceleration at `t`. A waypoint path's velocity is its
    /// segment's (the one that starts at a waypoint, at the waypoint itself) and its
    /// acceleration 0: both are exact inside segments, and the acceleration is not
    /// defined at a waypoint.
    pub fn sample(&self, t: f64) -> PathSample<D> {
        let zero = SVector::zeros();
        match self {
            Trajectory::Sine(s) => s.sample(t),
            Trajectory::Linear { start, velocity } => {
                let v = SVector::from(*velocity);
                PathSample { p: SVector::from(*start) + v * t, v, a: zero }
            }
            Trajectory::Waypoints { times, points, len } => {
                let (times, points) = (&times[..*len], &points[..*len]);
                let at = |i: usize| SVector::from(points[i]);
                // The last waypoint at or before t; before the first, the first.
                let i = times.partition_point(|&w| w <= t);
                if i == 0 || i == times.len() {
                    let p = at(if i == 0 { 0 } else { times.len() - 1 });
                    return PathSample { p, v: zero, a: zero };
                }
                let (t0, t1) = (times[i - 1], times[i]);
                let v = (at(i) - at(i - 1)) / (t1 - t0);
                PathSample { p: at(i - 1) + v * (t - t0), v, a: zero }
            }
        }
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::Vec2;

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

    #[test]
    fn a_path_in_space_reads_three_coordinates_and_names_a_wrong_count() {
        #[derive(Deserialize)]
        struct Holder {
            p: Trajectory<3>,
        }
        let read = |text: &str| toml::from_str::<Holder>(&format!("p = {text}")).map(|h| h.p);
        let circle = read(
            "{ offset = [0.5, 0.0, 0.4], sin_amp = [0.0, 0.2, 0.0], cos_amp = [0.0, 0.0, 0.2], omega = 1.0 }",
        )
        .unwrap();
        assert!((circle.sample(0.0).p - nalgebra::Vector3::new(0.5, 0.0, 0.6)).norm() < 1e-15);
        let w = read("{ waypoints = [[0.0, 0.0, 0.0, 0.0], [2.0, 1.0, 2.0, 3.0]] }").unwrap();
        assert_eq!(w.sample(1.0).p, nalgebra::Vector3::new(0.5, 1.0, 1.5));
        assert_eq!(w.waypoints().count(), 2);
        let e = read("{ start = [1.0, 2.0] }").err().unwrap().to_string();
        assert!(e.contains("`start` holds 2 entries; a path in 3-D needs 3"), "{e}");
        let e = read("{ waypoints = [[0.0, 1.0, 2.0]] }").err().unwrap().to_string();
        assert!(e.contains("`waypoints[0]` holds 2 coordinates"), "{e}");
    }
}
