//! Scenario files: the arm, the task, the controller's gains and the obstacles, in
//! TOML. A bad file is an error that names the file, the field and what is wrong.

use crate::bounds::*;
use crate::builtin::{is_spatial_text, planar_text, spatial_text};
use crate::equality::{check_equalities, EqualitySpec, EqualityTask, Fits};
use crate::joint_limits::{JointLimitSpec, JointLimits};
use crate::obstacle::{Obstacle, ObstacleList};
use crate::path::Trajectory;
use crate::{Vec2, MAX_LINKS, MAX_OBSTACLES, MIN_LINKS};
use serde::Deserialize;
use std::path::Path;

// The tables spatial scenarios share are a planar scenario's too, and named as its.
use crate::sections::default_period;
pub use crate::sections::{
    AdaptiveGains, Avoidance, Ball, ControllerGains, Disk, ObstacleInputSpec, OnExpiry, Safety,
    ScenarioError, Structure,
};

/// One link: a thin uniform rod driven by a joint with viscous friction.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Link {
    pub length_m: f64,
    pub mass_kg: f64,
    /// Joint viscous friction, N m per rad/s.
    pub friction_nms: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Arm {
    pub links: Vec<Link>,
    /// Joint angles at t = 0, rad; the arm starts at rest.
    pub theta0: Vec<f64>,
    /// A torque above this on any joint is never applied, N m.
    pub torque_limit_nm: f64,
    /// Damping the safe stop brakes the joints with, N m per rad/s.
    pub brake_damping_nms: f64,
}

/// An axis-aligned rectangle; infinite sides make a semi-infinite strip or a quadrant.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rectangle {
    /// The lower-left corner's path.
    pub corner: Trajectory,
    /// Width and height; `inf` allowed.
    pub size_m: [f64; 2],
    /// Thickness of the boundary-layer SOI.
    pub boundary_layer_m: f64,
    /// Length of the last link's tip that may touch this obstacle (the end-effector is
    /// meant to reach its face); clearance is measured for the rest of the arm.
    #[serde(default)]
    pub tip_exempt_m: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub duration_s: f64,
    /// Control period; the stack runs at 1 ms.
    #[serde(default = "default_period")]
    pub period_s: f64,
    pub arm: Arm,
    /// The desired end-effector path X_d(t).
    pub desired: Trajectory,
    pub controller: ControllerGains,
    #[serde(default)]
    pub avoidance: Avoidance,
    #[serde(default)]
    pub disk: Vec<Disk>,
    #[serde(default)]
    pub rectangle: Vec<Rectangle>,
    /// Obstacles that outside processes publish while the run goes.
    #[serde(default)]
    pub obstacle_input: Option<ObstacleInputSpec>,
    /// Kinematic functions Z = g(theta) to track besides X (Section II).
    #[serde(default)]
    pub equality: Vec<EqualitySpec>,
    /// Each joint's range, kept as inequality constraints.
    #[serde(default)]
    pub joint_limits: Option<JointLimitSpec>,
    #[serde(default)]
    pub safety: Safety,
}

impl crate::obstacle::ObstaclePaths<2> for Scenario {
    fn obstacles_at(&self, t: f64, out: &mut ObstacleList) {
        Scenario::obstacles_at(self, t, out)
    }
}

impl Scenario {
    /// A built-in name (`wrap`, `paper-exact/wrap`, ...) or the path of a TOML file.
    pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        let (text, file) = Self::resolve_source(name_or_path)?;
        Scenario::from_toml(&text, &file)
    }

    /// The TOML text of a built-in name or file, and the file name errors cite.
    pub fn resolve_source(name_or_path: &str) -> Result<(String, String), ScenarioError> {
        // A shipped spatial scenario too: its text, so that the parse says what it is.
        if let Some(text) = planar_text(name_or_path).or_else(|| spatial_text(name_or_path)) {
            return Ok((text.to_string(), format!("scenarios/{name_or_path}.toml")));
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(ScenarioError::Unknown(name_or_path.to_string()));
        }
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { file: file.clone(), source })?;
        Ok((text, file))
    }

    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { file: file.clone(), source })?;
        Scenario::from_toml(&text, &file)
    }

    /// Parses and validates; `file` names the source in errors.
    pub fn from_toml(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        let scenario: Scenario = toml::from_str(text).map_err(|e| {
            if is_spatial_text(text) {
                return ScenarioError::Invalid {
                    file: file.to_string(),
                    field: "arm.urdf".into(),
                    problem: "names a URDF: this is a spatial arm's scenario (docs/architecture.md, \"Spatial arms\"); read it with \
                              `SpatialScenario` (`supervisor start` and the stack's processes tell the two apart)"
                        .into(),
                };
            }
            ScenarioError::Parse { file: file.to_string(), message: e.to_string().trim_end().to_string() }
        })?;
        scenario.validate().map_err(|(field, problem)| ScenarioError::Invalid {
            file: file.to_string(),
            field,
            problem,
        })?;
        Ok(scenario)
    }

    pub fn links(&self) -> usize {
        self.arm.links.len()
    }

    /// Degree of redundancy r = n - m.
    pub fn redundancy(&self) -> usize {
        self.links() - crate::TASK_DIM
    }

    /// Control cycles in the run.
    pub fn cycles(&self) -> u64 {
        (self.duration_s / self.period_s).round() as u64
    }

    pub fn lengths<const N: usize>(&self) -> [f64; N] {
        core::array::from_fn(|i| self.arm.links[i].length_m)
    }

    pub fn avoidance_growth(&self) -> crate::constraints::SoiGrowth {
        self.avoidance.growth()
    }

    /// The scenario's own obstacles (disks and rectangles).
    pub fn obstacle_count(&self) -> usize {
        self.disk.len() + self.rectangle.len()
    }

    /// The equality constraints the controller tracks, in file order.
    pub fn equality_tasks(&self) -> impl Iterator<Item = EqualityTask> + '_ {
        self.equality.iter().filter_map(|e| e.task(&self.controller.end_effector))
    }

    /// The joint limits, if the file gives them; `None` too if `N` is not its link count.
    pub fn joint_limits<const N: usize>(&self) -> Option<JointLimits<N>> {
        self.joint_limits.as_ref()?.limits(None)
    }

    /// The ids outside processes may publish (none without `[obstacle_input]`).
    pub fn input_ids(&self) -> &[u32] {
        self.obstacle_input.as_ref().map_or(&[], |i| &i.ids)
    }

    /// Every obstacle at time `t`, disks first, then rectangles, in file order.
    pub fn obstacles_at(&self, t: f64, out: &mut ObstacleList) {
        out.clear();
        out.extend(self.disk.iter().map(|d| d.at(t)));
        for r in &self.rectangle {
            let c = r.corner.sample(t);
            let mut o = Obstacle::rectangle(c.p, Vec2::from(r.size_m), r.boundary_layer_m);
            o.velocity = c.v;
            o.tip_exempt = r.tip_exempt_m;
            out.push(o);
        }
    }

    fn validate(&self) -> Result<(), (String, String)> {
        let duration = self.duration_s;
        let path = |field: &str, p: &Trajectory| check_path(field, p, duration);

        check_timing(self.duration_s, self.period_s)?;
        self.check_arm()?;
        check_guard(self.arm.torque_limit_nm, self.arm.brake_damping_nms)?;
        path("desired", &self.desired)?;
        self.desired_within_reach()?;
        self.controller.check()?;
        self.avoidance.check()?;
        self.safety.check()?;
        if self.obstacle_count() > MAX_OBSTACLES {
            return bad(
                "disk".into(),
                &format!("{} obstacles in all; at most {MAX_OBSTACLES}", self.obstacle_count()),
            );
        }
        if let Some(input) = &self.obstacle_input {
            input.check(self.obstacle_count())?;
        }
        for (i, d) in self.disk.iter().enumerate() {
            d.check(&format!("disk[{i}]"), duration)?;
        }
        let lengths: Vec<f64> = self.arm.links.iter().map(|l| l.length_m).collect();
        let fits =
            Fits { lengths: &lengths, redundancy: self.redundancy(), planar: true, duration_s: duration };
        check_equalities(&self.equality, &fits)?;
        if let Some(limits) = &self.joint_limits {
            limits.check(None, &self.arm.theta0)?;
        }
        self.check_rectangles()?;
        Ok(())
    }

    /// `[arm]`: the link count, each link's length, mass and friction, the start angles.
    fn check_arm(&self) -> Check {
        let n = self.arm.links.len();
        if !(MIN_LINKS..=MAX_LINKS).contains(&n) {
            return bad(
                "arm.links".into(),
                &format!(
                    "needs {MIN_LINKS} to {MAX_LINKS} links (the task is 2-D and the arm redundant), has {n}"
                ),
            );
        }
        for (i, l) in self.arm.links.iter().enumerate() {
            within(
                format!("arm.links[{i}].length_m"),
                l.length_m,
                MIN_LINK_LENGTH_M,
                MAX_LINK_LENGTH_M,
                false,
                " m",
            )?;
            within(
                format!("arm.links[{i}].mass_kg"),
                l.mass_kg,
                MIN_LINK_MASS_KG,
                MAX_LINK_MASS_KG,
                false,
                " kg",
            )?;
            nonneg(format!("arm.links[{i}].friction_nms"), l.friction_nms, MAX_FRICTION_NMS, " N m s/rad")?;
        }
        if self.arm.theta0.len() != n {
            return bad("arm.theta0".into(), &format!("has {} angles for {n} links", self.arm.theta0.len()));
        }
        for (i, &a) in self.arm.theta0.iter().enumerate() {
            within(format!("arm.theta0[{i}]"), a, -MAX_ABS_THETA0_RAD, MAX_ABS_THETA0_RAD, false, " rad")?;
        }
        Ok(())
    }

    /// Each `[[rectangle]]`: its corner's path, its sides, its layer, its exempt tip.
    fn check_rectangles(&self) -> Check {
        let duration = self.duration_s;
        let path = |field: &str, p: &Trajectory| check_path(field, p, duration);
        let last = self.arm.links.last().map_or(0.0, |l| l.length_m);
        for (i, r) in self.rectangle.iter().enumerate() {
            path(&format!("rectangle[{i}].corner"), &r.corner)?;
            for (k, s) in r.size_m.iter().enumerate() {
                // An infinite side is a half-plane's worth of obstacle; a huge finite one
                // would only put far-off corners into the geometry and the pictures.
                if s.is_nan() || *s <= 0.0 || (s.is_finite() && *s > MAX_RECTANGLE_SIDE_M) {
                    return bad(
                        format!("rectangle[{i}].size_m[{k}]"),
                        &format!("must be in (0, {MAX_RECTANGLE_SIDE_M}] m or inf, is {}", Num(*s)),
                    );
                }
            }
            positive(
                format!("rectangle[{i}].boundary_layer_m"),
                r.boundary_layer_m,
                MAX_BOUNDARY_LAYER_M,
                " m",
            )?;
            nonneg(format!("rectangle[{i}].tip_exempt_m"), r.tip_exempt_m, MAX_LINK_LENGTH_M, " m")?;
            if r.tip_exempt_m >= last {
                return bad(
                    format!("rectangle[{i}].tip_exempt_m"),
                    &format!("must be shorter than the last link ({last} m)"),
                );
            }
        }
        Ok(())
    }

    /// X_d(t) must lie in the arm's workspace at every control instant of the run: the
    /// annulus about the base from max(0, 2 l_max - sum l) to sum l. Needs the links, the
    /// desired path and the cycle count already validated (all finite and bounded).
    fn desired_within_reach(&self) -> Result<(), (String, String)> {
        let reach: f64 = self.arm.links.iter().map(|l| l.length_m).sum();
        let longest = self.arm.links.iter().map(|l| l.length_m).fold(0.0, f64::max);
        let inner = (2.0 * longest - reach).max(0.0);
        // Slack for rounding: a path that just touches the boundary is fine.
        let tol = 1e-9 * reach;
        let p = &self.desired;
        let field = match p {
            _ if !p.is_fixed() => "desired",
            Trajectory::Sine(_) => "desired.offset",
            Trajectory::Linear { .. } => "desired.start",
            Trajectory::Waypoints { .. } => "desired.waypoints",
        };
        let outside = |r: f64| r > reach + tol || r < inner - tol;
        let describe = |t: f64, at: Vec2| {
            let where_ = if at.norm() > reach + tol {
                format!("beyond the arm's reach of {reach} m (the sum of the link lengths)")
            } else {
                format!("inside the {inner} m the arm cannot fold in to")
            };
            Err((
                field.to_string(),
                format!("X_d(t = {t} s) = [{}, {}] is {} m from the base, {where_}", at.x, at.y, at.norm()),
            ))
        };
        if p.is_fixed() {
            let at = p.sample(0.0).p;
            return if outside(at.norm()) { describe(0.0, at) } else { Ok(()) };
        }
        // |a sin + b cos| <= sqrt(|a|^2 + |b|^2): when the whole band around the offset
        // lies in the annulus, no instant can leave it.
        if let Trajectory::Sine(p) = p {
            let offset = Vec2::from(p.offset).norm();
            let swing = (Vec2::from(p.sin_amp).norm_squared() + Vec2::from(p.cos_amp).norm_squared()).sqrt();
            if offset + swing <= reach && offset - swing >= inner {
                return Ok(());
            }
        }
        // Otherwise check every instant the controller will sample: the cycle count is
        // bounded by MAX_CYCLES, so this loop is too.
        for k in 0..=self.cycles() {
            let t = k as f64 * self.period_s;
            let at = p.sample(t).p;
            if outside(at.norm()) {
                return describe(t, at);
            }
        }
        Ok(())
    }
}
