//! What a spatial scenario file must satisfy, field by field: every check names the
//! field it refuses (docs/architecture.md, "Spatial arms", item 6).

use super::{SpatialScenario, MAX_GRAVITY_M_S2, MAX_LINK_RADIUS_M, MIN_SPATIAL_JOINTS};
use crate::bounds::{
    bad, check_guard, check_path, check_timing, nonneg, positive, symmetric, Check, Num,
    MAX_BOUNDARY_LAYER_M, MAX_FRICTION_NMS, MAX_RECTANGLE_SIDE_M,
};
use crate::equality::{check_equalities, Fits};
use crate::{MAX_LINKS, MAX_OBSTACLES};

impl SpatialScenario {
    /// Every field within its bounds and consistent with the URDF; the first that is not,
    /// named.
    pub(super) fn validate(&self) -> Check {
        check_timing(self.duration_s, self.period_s)?;
        let n = self.joints();
        if !(MIN_SPATIAL_JOINTS..=MAX_LINKS).contains(&n) {
            return bad(
                "arm.urdf".into(),
                &format!(
                    "{n} moving joints to `{}`; a spatial arm needs {MIN_SPATIAL_JOINTS} to {MAX_LINKS} (the task is 3-D and the arm redundant)",
                    self.arm.tip
                ),
            );
        }
        let count = |field: &str, len: usize| {
            if len == n {
                Ok(())
            } else {
                bad(format!("arm.{field}"), &format!("has {len} entries for the URDF's {n} moving joints"))
            }
        };
        count("radii_m", self.arm.radii_m.len())?;
        count("friction_nms", self.arm.friction_nms.len())?;
        count("theta0", self.arm.theta0.len())?;
        for k in 0..n {
            nonneg(format!("arm.radii_m[{k}]"), self.arm.radii_m[k], MAX_LINK_RADIUS_M, " m")?;
            nonneg(
                format!("arm.friction_nms[{k}]"),
                self.arm.friction_nms[k],
                MAX_FRICTION_NMS,
                " N m s/rad",
            )?;
            let [lo, hi] = self.model.limits[k];
            let name = &self.model.joint_names[k];
            let a = self.arm.theta0[k];
            if !(a.is_finite() && (lo..=hi).contains(&a)) {
                return bad(
                    format!("arm.theta0[{k}]"),
                    &format!("{} rad is outside joint `{name}`'s limits [{lo}, {hi}]", Num(a)),
                );
            }
        }
        check_guard(self.arm.torque_limit_nm, self.arm.brake_damping_nms)?;
        symmetric("arm.gravity_m_s2".into(), &self.arm.gravity_m_s2, MAX_GRAVITY_M_S2, " m/s^2")?;
        check_path("desired", &self.desired, self.duration_s)?;
        self.desired_within_reach()?;
        self.controller.check()?;
        self.avoidance.check()?;
        self.safety.check()?;
        let obstacles = self.sphere.len() + self.boxes.len();
        if obstacles > MAX_OBSTACLES {
            return bad("sphere".into(), &format!("{obstacles} obstacles in all; at most {MAX_OBSTACLES}"));
        }
        if let Some(input) = &self.obstacle_input {
            input.check(obstacles)?;
        }
        for (i, s) in self.sphere.iter().enumerate() {
            s.check(&format!("sphere[{i}]"), self.duration_s)?;
        }
        let lengths = self.segment_lengths();
        let fits = Fits {
            lengths: &lengths,
            redundancy: self.redundancy(),
            planar: false,
            duration_s: self.duration_s,
        };
        check_equalities(&self.equality, &fits)?;
        self.limit_spec().check(Some(&self.model.limits), &self.arm.theta0)?;
        for (i, b) in self.boxes.iter().enumerate() {
            check_path(&format!("box[{i}].corner"), &b.corner, self.duration_s)?;
            for (k, side) in b.size_m.iter().enumerate() {
                if side.is_nan() || *side <= 0.0 || (side.is_finite() && *side > MAX_RECTANGLE_SIDE_M) {
                    return bad(
                        format!("box[{i}].size_m[{k}]"),
                        &format!("must be in (0, {MAX_RECTANGLE_SIDE_M}] m or inf, is {}", Num(*side)),
                    );
                }
            }
            positive(format!("box[{i}].boundary_layer_m"), b.boundary_layer_m, MAX_BOUNDARY_LAYER_M, " m")?;
        }
        Ok(())
    }

    /// X_d(t) within the arm's reach at every control instant: no farther from joint 1's
    /// origin than the sum of its links' segments. Each joint's origin is fixed in the
    /// frame of the link before it, whose own origin is that link's joint: so segment k
    /// is as long as joint k + 1's origin offset, whatever the angles.
    fn desired_within_reach(&self) -> Check {
        let m = &self.model;
        let base = m.joints[0].origin.translation.vector;
        let reach: f64 = self.segment_lengths().iter().sum();
        let tol = 1e-9 * reach;
        // Bounded by MAX_CYCLES, as the planar check is.
        for k in 0..=self.cycles() {
            let t = k as f64 * self.period_s;
            let at = self.desired.sample(t).p;
            let d = (at - base).norm();
            if d > reach + tol {
                return bad(
                    "desired".into(),
                    &format!(
                        "X_d(t = {t} s) = [{}, {}, {}] is {d} m from joint 1, beyond the arm's reach of {reach} m",
                        at.x, at.y, at.z
                    ),
                );
            }
            if self.desired.is_fixed() {
                break;
            }
        }
        Ok(())
    }
}
