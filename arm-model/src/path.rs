//! Planar paths of the form offset + a sin(wt) + b cos(wt), per axis.
//!
//! Every trajectory of the paper's Section IV has this form: the desired end-effector
//! paths of all four simulations and the moving obstacle's centre. One type serves
//! both, with exact first and second derivatives for the controller's feedforward.

use crate::Vec2;
use serde::Deserialize;

/// `p(t) = offset + sin_amp * sin(omega t) + cos_amp * cos(omega t)`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SinePath {
    pub offset: [f64; 2],
    #[serde(default)]
    pub sin_amp: [f64; 2],
    #[serde(default)]
    pub cos_amp: [f64; 2],
    /// Angular rate, rad/s.
    #[serde(default)]
    pub omega: f64,
}

/// Position, velocity and acceleration on a path at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSample {
    pub p: Vec2,
    pub v: Vec2,
    pub a: Vec2,
}

impl SinePath {
    /// A path that stays at `p`.
    pub fn fixed(p: [f64; 2]) -> Self {
        SinePath { offset: p, sin_amp: [0.0; 2], cos_amp: [0.0; 2], omega: 0.0 }
    }

    pub fn is_fixed(&self) -> bool {
        self.omega == 0.0 || (self.sin_amp == [0.0; 2] && self.cos_amp == [0.0; 2])
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derivatives_match_finite_differences() {
        let path = SinePath { offset: [1.0, 0.0], sin_amp: [2.4, 0.3], cos_amp: [0.1, -2.4], omega: 0.25 };
        let h = 1e-5;
        for &t in &[0.0, 1.3, 7.0, 13.9] {
            let s = path.sample(t);
            let v = (path.sample(t + h).p - path.sample(t - h).p) / (2.0 * h);
            let a = (path.sample(t + h).v - path.sample(t - h).v) / (2.0 * h);
            assert!((v - s.v).norm() < 1e-8);
            assert!((a - s.a).norm() < 1e-8);
        }
    }

    #[test]
    fn wrap_path_is_a_circle_of_radius_2_4_about_1_0() {
        let path = SinePath { offset: [1.0, 0.0], sin_amp: [2.4, 0.0], cos_amp: [0.0, -2.4], omega: 0.25 };
        for k in 0..100 {
            let p = path.sample(k as f64 * 0.14).p;
            assert!(((p - Vec2::new(1.0, 0.0)).norm() - 2.4).abs() < 1e-12);
        }
        assert!((path.sample(0.0).p - Vec2::new(1.0, -2.4)).norm() < 1e-12);
    }
}
