//! Scenario files: the arm, the task, the controller's gains and the obstacles, in
//! TOML. A bad file is an error that names the file, the field and what is wrong.

use crate::obstacle::{Obstacle, ObstacleList};
use crate::path::SinePath;
use crate::{Vec2, MAX_LINKS, MAX_OBSTACLES, MIN_LINKS};
use serde::Deserialize;
use std::path::Path;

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

/// Gains of one adaptive controller, (10): `k` and `h` are k_1..k_6 and h_1..h_6;
/// the weights are W_p = wp I and W_v = wv I. All gains start from zero, as in the paper.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveGains {
    pub k: [f64; 6],
    pub h: [f64; 6],
    pub wp: f64,
    pub wv: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerGains {
    pub end_effector: AdaptiveGains,
    /// Used by every (link, obstacle) constraint; feedforward is omitted, (14).
    pub constraint: AdaptiveGains,
}

/// How the spaces of influence behave; the same for controller and supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Avoidance {
    /// SOI growth with approach speed, seconds (0: fixed SOIs, as in the paper).
    #[serde(default)]
    pub soi_growth_gain_s: f64,
    /// Most the SOI may grow, metres.
    #[serde(default)]
    pub soi_growth_max_m: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Disk {
    /// The centre's path (a fixed disk gives only `offset`).
    pub centre: SinePath,
    pub radius_m: f64,
    /// The SOI radius r_0, from the centre.
    pub soi_radius_m: f64,
}

/// An axis-aligned rectangle; infinite sides make a semi-infinite strip or a quadrant.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rectangle {
    /// The lower-left corner's path.
    pub corner: SinePath,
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
    pub desired: SinePath,
    pub controller: ControllerGains,
    #[serde(default)]
    pub avoidance: Avoidance,
    #[serde(default)]
    pub disk: Vec<Disk>,
    #[serde(default)]
    pub rectangle: Vec<Rectangle>,
}

fn default_period() -> f64 {
    0.001
}

#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read: {source}")]
    Io { file: String, source: std::io::Error },
    /// TOML syntax, a missing or unknown field, a wrong type: toml's message names the
    /// field and the line.
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: field `{field}`: {problem}")]
    Invalid { file: String, field: String, problem: String },
    #[error("no scenario file or built-in scenario named `{0}` (built-in: {list})", list = builtin_names().join(", "))]
    Unknown(String),
}

/// The scenarios shipped in `scenarios/`, built into every binary.
const BUILTIN: &[(&str, &str)] = &[
    ("wrap", include_str!("../../scenarios/wrap.toml")),
    ("two-obstacles", include_str!("../../scenarios/two-obstacles.toml")),
    ("moving-obstacle", include_str!("../../scenarios/moving-obstacle.toml")),
    ("rectangle", include_str!("../../scenarios/rectangle.toml")),
    ("paper-exact/wrap", include_str!("../../scenarios/paper-exact/wrap.toml")),
    ("paper-exact/two-obstacles", include_str!("../../scenarios/paper-exact/two-obstacles.toml")),
    ("paper-exact/moving-obstacle", include_str!("../../scenarios/paper-exact/moving-obstacle.toml")),
    ("paper-exact/rectangle", include_str!("../../scenarios/paper-exact/rectangle.toml")),
];

/// Names `Scenario::resolve` accepts besides file paths.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|(n, _)| *n).collect()
}

impl Scenario {
    /// A built-in name (`wrap`, `paper-exact/wrap`, ...) or the path of a TOML file.
    pub fn resolve(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        let (text, file) = Self::resolve_source(name_or_path)?;
        Scenario::from_toml(&text, &file)
    }

    /// The TOML text of a built-in name or file, and the file name errors cite.
    pub fn resolve_source(name_or_path: &str) -> Result<(String, String), ScenarioError> {
        if let Some((name, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            return Ok((text.to_string(), format!("scenarios/{name}.toml")));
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
        let scenario: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string().trim_end().to_string(),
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
        crate::constraints::SoiGrowth {
            gain_s: self.avoidance.soi_growth_gain_s,
            max_m: self.avoidance.soi_growth_max_m,
        }
    }

    pub fn obstacle_count(&self) -> usize {
        self.disk.len() + self.rectangle.len()
    }

    /// Every obstacle at time `t`, disks first, then rectangles, in file order.
    pub fn obstacles_at(&self, t: f64, out: &mut ObstacleList) {
        out.clear();
        for d in &self.disk {
            let c = d.centre.sample(t);
            let mut o = Obstacle::disk(c.p, d.radius_m, d.soi_radius_m);
            o.velocity = c.v;
            out.push(o);
        }
        for r in &self.rectangle {
            let c = r.corner.sample(t);
            let mut o = Obstacle::rectangle(c.p, Vec2::from(r.size_m), r.boundary_layer_m);
            o.velocity = c.v;
            o.tip_exempt = r.tip_exempt_m;
            out.push(o);
        }
    }

    fn validate(&self) -> Result<(), (String, String)> {
        let bad = |field: String, problem: &str| Err((field, problem.to_string()));
        let positive = |field: String, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                bad(field, &format!("must be a positive number, is {v}"))
            }
        };
        let nonneg = |field: String, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                bad(field, &format!("must be zero or more, is {v}"))
            }
        };
        let finite = |field: String, v: &[f64]| match v.iter().find(|x| !x.is_finite()) {
            Some(x) => bad(field, &format!("must be finite, holds {x}")),
            None => Ok(()),
        };
        let path = |field: &str, p: &SinePath| {
            finite(format!("{field}.offset"), &p.offset)?;
            finite(format!("{field}.sin_amp"), &p.sin_amp)?;
            finite(format!("{field}.cos_amp"), &p.cos_amp)?;
            finite(format!("{field}.omega"), &[p.omega])
        };

        positive("duration_s".into(), self.duration_s)?;
        positive("period_s".into(), self.period_s)?;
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
            positive(format!("arm.links[{i}].length_m"), l.length_m)?;
            positive(format!("arm.links[{i}].mass_kg"), l.mass_kg)?;
            nonneg(format!("arm.links[{i}].friction_nms"), l.friction_nms)?;
        }
        if self.arm.theta0.len() != n {
            return bad("arm.theta0".into(), &format!("has {} angles for {n} links", self.arm.theta0.len()));
        }
        finite("arm.theta0".into(), &self.arm.theta0)?;
        positive("arm.torque_limit_nm".into(), self.arm.torque_limit_nm)?;
        nonneg("arm.brake_damping_nms".into(), self.arm.brake_damping_nms)?;
        path("desired", &self.desired)?;
        for (name, g) in [
            ("controller.end_effector", &self.controller.end_effector),
            ("controller.constraint", &self.controller.constraint),
        ] {
            for i in 0..6 {
                nonneg(format!("{name}.k[{i}]"), g.k[i])?;
                nonneg(format!("{name}.h[{i}]"), g.h[i])?;
            }
            positive(format!("{name}.wp"), g.wp)?;
            positive(format!("{name}.wv"), g.wv)?;
        }
        nonneg("avoidance.soi_growth_gain_s".into(), self.avoidance.soi_growth_gain_s)?;
        nonneg("avoidance.soi_growth_max_m".into(), self.avoidance.soi_growth_max_m)?;
        if self.obstacle_count() > MAX_OBSTACLES {
            return bad(
                "disk".into(),
                &format!("{} obstacles in all; at most {MAX_OBSTACLES}", self.obstacle_count()),
            );
        }
        for (i, d) in self.disk.iter().enumerate() {
            path(&format!("disk[{i}].centre"), &d.centre)?;
            positive(format!("disk[{i}].radius_m"), d.radius_m)?;
            positive(format!("disk[{i}].soi_radius_m"), d.soi_radius_m)?;
            if d.soi_radius_m <= d.radius_m {
                return bad(
                    format!("disk[{i}].soi_radius_m"),
                    &format!(
                        "the SOI ({}) must be larger than the obstacle (radius_m = {})",
                        d.soi_radius_m, d.radius_m
                    ),
                );
            }
        }
        let last = self.arm.links[n - 1].length_m;
        for (i, r) in self.rectangle.iter().enumerate() {
            path(&format!("rectangle[{i}].corner"), &r.corner)?;
            for (k, s) in r.size_m.iter().enumerate() {
                if s.is_nan() || *s <= 0.0 {
                    return bad(
                        format!("rectangle[{i}].size_m[{k}]"),
                        &format!("must be positive (inf allowed), is {s}"),
                    );
                }
            }
            positive(format!("rectangle[{i}].boundary_layer_m"), r.boundary_layer_m)?;
            nonneg(format!("rectangle[{i}].tip_exempt_m"), r.tip_exempt_m)?;
            if r.tip_exempt_m >= last {
                return bad(
                    format!("rectangle[{i}].tip_exempt_m"),
                    &format!("must be shorter than the last link ({last} m)"),
                );
            }
        }
        Ok(())
    }
}
