//! Joint limits as inequality constraints of the paper's framework (Section II: "both
//! equality and inequality constraints can exist simultaneously"), issue 14.
//!
//! Each joint's range [min, max] gets a boundary layer inside it, as the rectangle's
//! face has one outside it. A limit is active while the joint is inside its layer, and
//! is then one more row of J_c, (13)-(14): g = (theta - min) - layer for the lower
//! limit, g = (max - theta) - layer for the upper, with E_c = -g and the row +-e_i.

use crate::bounds::{bad, positive, Check, Num, MAX_ABS_THETA0_RAD};
pub use crate::constraints::Inequality;
use crate::Joints;
use serde::Deserialize;

/// Widest boundary layer, rad.
pub const MAX_LIMIT_LAYER_RAD: f64 = 1.0;

/// `[joint_limits]` of a scenario file. A planar arm gives its ranges; an arm from a
/// URDF takes them from the URDF, so its file gives only the layer.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimitSpec {
    /// Each joint's lower limit, rad (`-inf`: none).
    pub min_rad: Option<Vec<f64>>,
    /// Each joint's upper limit, rad (`inf`: none).
    pub max_rad: Option<Vec<f64>>,
    /// The layer inside each range where its limit is active, rad.
    pub boundary_layer_rad: f64,
}

impl JointLimitSpec {
    /// The limits of an `N`-joint arm whose ranges are `ranges` (a URDF's, or this
    /// spec's own when `None`); `None` if the counts differ from `N`.
    pub fn limits<const N: usize>(&self, ranges: Option<&[[f64; 2]]>) -> Option<JointLimits<N>> {
        let (min, max) = match ranges {
            Some(r) if r.len() == N => (r.iter().map(|r| r[0]).collect(), r.iter().map(|r| r[1]).collect()),
            Some(_) => return None,
            None => (self.min_rad.clone()?, self.max_rad.clone()?),
        };
        Some(JointLimits {
            min: min.try_into().ok()?,
            max: max.try_into().ok()?,
            layer: self.boundary_layer_rad,
        })
    }

    /// Checks the spec for an arm whose ranges are `urdf` (an arm from a URDF: the spec
    /// must not give its own) or the spec's own, and whose start is `theta0`.
    pub(crate) fn check(&self, urdf: Option<&[[f64; 2]]>, theta0: &[f64]) -> Check {
        let n = theta0.len();
        positive(
            "joint_limits.boundary_layer_rad".into(),
            self.boundary_layer_rad,
            MAX_LIMIT_LAYER_RAD,
            " rad",
        )?;
        let own = match (urdf, &self.min_rad, &self.max_rad) {
            (Some(_), Some(_), _) => return bad("joint_limits.min_rad".into(), URDF_OWNS),
            (Some(_), _, Some(_)) => return bad("joint_limits.max_rad".into(), URDF_OWNS),
            (Some(r), None, None) => r.to_vec(),
            (None, Some(lo), Some(hi)) => {
                for (field, v) in [("min_rad", lo), ("max_rad", hi)] {
                    if v.len() != n {
                        return bad(
                            format!("joint_limits.{field}"),
                            &format!("has {} entries for {n} joints", v.len()),
                        );
                    }
                }
                lo.iter().zip(hi).map(|(a, b)| [*a, *b]).collect()
            }
            (None, None, _) => {
                return bad("joint_limits.min_rad".into(), "is missing: give each joint's range")
            }
            (None, _, None) => {
                return bad("joint_limits.max_rad".into(), "is missing: give each joint's range")
            }
        };
        for (k, [lo, hi]) in own.iter().copied().enumerate() {
            // A bound is a number of at most two turns, or infinite: no limit that way.
            let ok = |v: f64| !v.is_nan() && (v.is_infinite() || v.abs() <= MAX_ABS_THETA0_RAD);
            for (field, v) in [("min_rad", lo), ("max_rad", hi)] {
                if !ok(v) {
                    return bad(
                        format!("joint_limits.{field}[{k}]"),
                        &format!(
                            "must be in [-{MAX_ABS_THETA0_RAD}, {MAX_ABS_THETA0_RAD}] rad or infinite, is {}",
                            Num(v)
                        ),
                    );
                }
            }
            if (hi - lo).is_nan() || hi - lo <= 2.0 * self.boundary_layer_rad {
                return bad(
                    format!("joint_limits.max_rad[{k}]"),
                    &format!(
                        "joint {}'s range [{lo}, {hi}] must be wider than twice the boundary layer ({} rad)",
                        k + 1,
                        self.boundary_layer_rad
                    ),
                );
            }
            if !(lo..=hi).contains(&theta0[k]) {
                return bad(
                    format!("arm.theta0[{k}]"),
                    &format!("{} rad is outside joint {}'s limits [{lo}, {hi}]", theta0[k], k + 1),
                );
            }
        }
        Ok(())
    }
}

const URDF_OWNS: &str =
    "is the URDF's: an arm from a URDF takes its joint limits from it; give only boundary_layer_rad";

/// Which end of a joint's range.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    Lower,
    Upper,
}

/// Every joint's range and the layer inside it where its limit is active.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits<const N: usize> {
    /// rad; `-inf` for none (a continuous joint).
    pub min: [f64; N],
    /// rad; `inf` for none.
    pub max: [f64; N],
    /// rad; narrower than half of every finite range (a scenario checks it), so at most
    /// one side of a joint is active at a time.
    pub layer: f64,
}

/// One joint's nearer limit at one configuration: the inequality constraint g >= 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitTerm {
    /// 0-based.
    pub joint: usize,
    pub side: Side,
    /// g: the distance to the limit less the layer; negative inside the layer.
    pub g: f64,
    /// dg/dt.
    pub g_dot: f64,
    /// The constraint's Jacobian row is `sign` e_joint: +1 at the lower limit (raising
    /// the angle moves away from it), -1 at the upper.
    pub sign: f64,
}

impl Inequality for LimitTerm {
    /// Inside the layer.
    #[inline]
    fn is_active(&self) -> bool {
        self.g < 0.0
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

impl<const N: usize> JointLimits<N> {
    /// Joint `joint`'s constraint at (q, qd): the limit it is nearer to.
    #[inline]
    pub fn term(&self, joint: usize, q: &Joints<N>, qd: &Joints<N>) -> LimitTerm {
        let (to_min, to_max) = (q[joint] - self.min[joint], self.max[joint] - q[joint]);
        let (side, distance, sign) =
            if to_min <= to_max { (Side::Lower, to_min, 1.0) } else { (Side::Upper, to_max, -1.0) };
        LimitTerm { joint, side, g: distance - self.layer, g_dot: sign * qd[joint], sign }
    }

    /// Every joint's constraint, joint by joint.
    pub fn terms<'a>(&'a self, q: &'a Joints<N>, qd: &'a Joints<N>) -> impl Iterator<Item = LimitTerm> + 'a {
        (0..N).map(move |j| self.term(j, q, qd))
    }

    /// How many limits are active at `q`.
    pub fn active_count(&self, q: &Joints<N>) -> usize {
        self.terms(q, &Joints::zeros()).filter(LimitTerm::is_active).count()
    }

    /// Each joint's distance to the nearer end of its range, rad: negative beyond it,
    /// infinite for a joint with no limits.
    pub fn margins(&self, q: &Joints<N>) -> [f64; N] {
        core::array::from_fn(|j| (q[j] - self.min[j]).min(self.max[j] - q[j]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> JointLimits<3> {
        JointLimits { min: [-1.0, -2.0, f64::NEG_INFINITY], max: [1.0, 0.5, f64::INFINITY], layer: 0.1 }
    }

    #[test]
    fn a_limit_is_active_inside_its_layer_only_and_its_row_points_back_into_the_range() {
        let l = limits();
        let qd = Joints::<3>::new(0.3, -0.2, 5.0);
        // Joint 1 near its lower limit, joint 2 near its upper, joint 3 unlimited.
        let q = Joints::<3>::new(-0.95, 0.45, 100.0);
        let t: Vec<LimitTerm> = l.terms(&q, &qd).collect();
        assert_eq!((t[0].side, t[0].sign), (Side::Lower, 1.0));
        assert!((t[0].g - (0.05 - 0.1)).abs() < 1e-12 && t[0].is_active());
        assert!((t[0].error() - 0.05).abs() < 1e-12);
        // Moving up, away from the lower limit: g grows, E_c shrinks.
        assert!((t[0].g_dot - 0.3).abs() < 1e-12 && (t[0].error_rate() + 0.3).abs() < 1e-12);
        assert_eq!((t[1].side, t[1].sign), (Side::Upper, -1.0));
        assert!(t[1].is_active());
        // Moving down, away from the upper limit: g grows too.
        assert!((t[1].g_dot - 0.2).abs() < 1e-12);
        assert!(!t[2].is_active() && t[2].error() == 0.0 && t[2].error_rate() == 0.0);
        assert_eq!(l.active_count(&q), 2);
        // Just outside the layers: none.
        assert_eq!(l.active_count(&Joints::<3>::new(-0.85, 0.35, 0.0)), 0);
    }

    /// g is the distance to the limit less the layer: its rate is the row times qd, as
    /// any constraint's is, (22).
    #[test]
    fn g_dot_is_the_row_times_the_joint_rates() {
        let l = limits();
        let q = Joints::<3>::new(0.93, -1.95, 0.0);
        let qd = Joints::<3>::new(0.7, -0.4, 0.0);
        let h = 1e-6;
        for j in 0..2 {
            let now = l.term(j, &q, &qd);
            let later = l.term(j, &(q + qd * h), &qd);
            assert!(((later.g - now.g) / h - now.g_dot).abs() < 1e-6, "joint {j}");
            assert!((now.g_dot - now.sign * qd[j]).abs() < 1e-15);
        }
    }

    #[test]
    fn margins_are_the_distances_to_the_nearer_limit() {
        let m = limits().margins(&Joints::<3>::new(0.9, -2.2, 3.0));
        assert!((m[0] - 0.1).abs() < 1e-12);
        assert!((m[1] + 0.2).abs() < 1e-12, "beyond the limit: negative");
        assert_eq!(m[2], f64::INFINITY);
    }
}
