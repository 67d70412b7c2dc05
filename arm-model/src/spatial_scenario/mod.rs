//! Scenario files of spatial arms (docs/architecture.md, "Spatial arms", item 6): an arm
//! from its URDF with a radius per link (capsules), gravity and whether the driver
//! compensates it, a desired end-effector path in 3-D, spheres and axis-aligned boxes.
//! The gains, the avoidance settings and every bound are those of planar scenarios
//! ([`crate::sections`], [`crate::bounds`]), checked by the same functions; a bad file
//! names the field.
//!
//! ```toml
//! [arm]
//! urdf = "arms/panda.urdf"     # relative to this file
//! tip = "panda_hand_tcp"       # the link whose origin is the end-effector
//! radii_m = [0.08, ...]        # one per moving joint: link k's capsule
//! friction_nms = [2.0, ...]
//! theta0 = [...]
//! gravity_m_s2 = [0.0, 0.0, -9.81]
//! gravity_compensation = true  # the driver's (the default)
//! ```

mod checks;

use crate::builtin::{arm_urdf, is_spatial_text, spatial_text};
use crate::equality::{EqualitySpec, EqualityTask};
use crate::joint_limits::{JointLimitSpec, JointLimits};
use crate::obstacle::{Obstacle, ObstacleList};
use crate::path::Trajectory;
use crate::sections::{
    default_period, Avoidance, Ball, ControllerGains, ObstacleInputSpec, Safety, ScenarioError,
};
use crate::spatial::{SpatialArm, Vec3};
use crate::urdf::{UrdfArm, UrdfError};
use crate::Joints;
use serde::Deserialize;
use std::path::Path;

/// Task dimension of a spatial arm: the end-effector's position.
pub const SPATIAL_TASK_DIM: usize = 3;
/// Fewest joints of a spatial arm: one more than the task, so that it is redundant.
pub const MIN_SPATIAL_JOINTS: usize = 4;
/// Largest capsule radius, m.
pub const MAX_LINK_RADIUS_M: f64 = 1.0;
/// The boundary layer of an arm's URDF limits when its file gives none, rad.
pub const DEFAULT_LIMIT_LAYER_RAD: f64 = 0.1;
/// Largest gravity, m/s^2 (ten times the Earth's).
pub const MAX_GRAVITY_M_S2: f64 = 100.0;

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpatialArmSpec {
    /// The URDF's path, relative to the scenario file.
    pub urdf: String,
    /// The link whose origin is the end-effector.
    pub tip: String,
    /// Link k's capsule radius (the segment from joint k's origin to the next's).
    pub radii_m: Vec<f64>,
    /// Joint viscous friction, N m per rad/s.
    pub friction_nms: Vec<f64>,
    /// Joint angles at t = 0, rad, inside the URDF's limits; the arm starts at rest.
    pub theta0: Vec<f64>,
    /// A torque above this on any joint is never applied, N m.
    pub torque_limit_nm: f64,
    /// Damping the safe stop brakes the joints with, N m per rad/s.
    pub brake_damping_nms: f64,
    /// Gravity in the base frame, m/s^2 (none if left out).
    #[serde(default)]
    pub gravity_m_s2: [f64; 3],
    /// Whether the driver adds its own gravity compensation to the commanded torque, as
    /// torque-controlled research arms do (docs/architecture.md, "Spatial arms", item 5).
    /// On unless switched off.
    #[serde(default = "yes")]
    pub gravity_compensation: bool,
}

fn yes() -> bool {
    true
}

/// A sphere: its SOI a radius from its centre, as the paper's disks have.
pub type Sphere = Ball<3>;

#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cuboid {
    /// The lowest corner's path.
    pub corner: Trajectory<3>,
    /// Sides along x, y and z; `inf` allowed.
    pub size_m: [f64; 3],
    /// Thickness of the SOI layer outside the surface.
    pub boundary_layer_m: f64,
}

/// A spatial scenario as the file writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct SpatialFile {
    name: String,
    #[serde(default)]
    description: String,
    duration_s: f64,
    #[serde(default = "default_period")]
    period_s: f64,
    arm: SpatialArmSpec,
    desired: Trajectory<3>,
    controller: ControllerGains,
    #[serde(default)]
    avoidance: Avoidance,
    #[serde(default)]
    sphere: Vec<Sphere>,
    #[serde(default, rename = "box")]
    boxes: Vec<Cuboid>,
    #[serde(default)]
    equality: Vec<EqualitySpec>,
    #[serde(default)]
    joint_limits: Option<JointLimitSpec>,
    #[serde(default)]
    safety: Safety,
    #[serde(default)]
    obstacle_input: Option<ObstacleInputSpec>,
}

/// A validated spatial scenario, its URDF read.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialScenario {
    pub name: String,
    pub description: String,
    pub duration_s: f64,
    pub period_s: f64,
    pub arm: SpatialArmSpec,
    /// The arm the URDF describes, root to tip.
    pub model: UrdfArm,
    pub desired: Trajectory<3>,
    pub controller: ControllerGains,
    pub avoidance: Avoidance,
    pub sphere: Vec<Sphere>,
    pub boxes: Vec<Cuboid>,
    /// Kinematic functions Z = g(theta) to track besides X (Section II).
    pub equality: Vec<EqualitySpec>,
    /// The boundary layer of the URDF's joint limits, which are always kept as
    /// constraints (the default layer if `None`).
    pub joint_limits: Option<JointLimitSpec>,
    pub safety: Safety,
    /// Obstacles that outside processes may publish into the run (spheres and boxes in
    /// space), as a planar scenario's `[obstacle_input]`.
    pub obstacle_input: Option<ObstacleInputSpec>,
}

/// Whether a built-in name or a file is a spatial scenario, to be read by
/// [`SpatialScenario::resolve`] rather than [`crate::scenario::Scenario::resolve`].
pub fn is_spatial(name_or_path: &str) -> bool {
    spatial_text(name_or_path).is_some()
        || std::fs::read_to_string(name_or_path).is_ok_and(|text| is_spatial_text(&text))
}

impl crate::obstacle::ObstaclePaths<3> for SpatialScenario {
    fn obstacles_at(&self, t: f64, out: &mut ObstacleList<3>) {
        SpatialScenario::obstacles_at(self, t, out)
    }
}

/// A scenario file of either kind, as the stack's processes load the run's copy.
#[derive(Debug, Clone, PartialEq)]
// Loaded once per process, never moved about: boxing would only add a step.
#[allow(clippy::large_enum_variant)]
pub enum AnyScenario {
    Planar(crate::scenario::Scenario),
    Spatial(SpatialScenario),
}

impl AnyScenario {
    /// A file of either kind: spatial if its `[arm]` names a URDF.
    pub fn load(path: &Path) -> Result<AnyScenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { file: file.clone(), source })?;
        if is_spatial_text(&text) {
            SpatialScenario::load(path).map(AnyScenario::Spatial)
        } else {
            crate::scenario::Scenario::from_toml(&text, &file).map(AnyScenario::Planar)
        }
    }
}

/// A spatial scenario's own copy for a run: its TOML with `arm.urdf` pointing at the
/// URDF written beside it, so the run's directory holds all the stack's processes load.
#[derive(Debug, Clone, PartialEq)]
pub struct RunCopy {
    pub scenario_toml: String,
    pub urdf: String,
}

/// Where [`RunCopy::urdf`] goes, beside the scenario's copy.
pub const RUN_URDF: &str = "arm.urdf";

impl SpatialScenario {
    /// What a run writes of the scenario `name_or_path` (a built-in name or a file):
    /// its TOML, `arm.urdf` made [`RUN_URDF`], and the URDF's text. Errors as
    /// [`Self::resolve`]'s.
    pub fn run_copy(name_or_path: &str) -> Result<RunCopy, ScenarioError> {
        let (text, file, urdf) = match spatial_text(name_or_path) {
            Some(text) => {
                let file = format!("scenarios/{name_or_path}.toml");
                (text.to_string(), file, Self::urdf_text(text, &arm_urdf))
            }
            None => {
                let path = Path::new(name_or_path);
                let file = path.display().to_string();
                let text = std::fs::read_to_string(path)
                    .map_err(|source| ScenarioError::Io { file: file.clone(), source })?;
                let dir = path.parent().unwrap_or(Path::new(".")).to_path_buf();
                let urdf = Self::urdf_text(&text, &|u: &str| std::fs::read_to_string(dir.join(u)).ok());
                (text, file, urdf)
            }
        };
        // Checked whole first: a copy is only made of a valid scenario.
        let urdf_text = urdf.clone();
        Self::from_toml(&text, &file, |_| urdf_text.clone())?;
        let mut table: toml::Table = toml::from_str(&text)
            .map_err(|e| ScenarioError::Parse { file: file.clone(), message: e.to_string() })?;
        if let Some(arm) = table.get_mut("arm").and_then(|a| a.as_table_mut()) {
            arm.insert("urdf".into(), toml::Value::String(RUN_URDF.into()));
        }
        let body = toml::to_string(&table)
            .map_err(|e| ScenarioError::Parse { file: file.clone(), message: e.to_string() })?;
        Ok(RunCopy {
            scenario_toml: format!("# The run's copy of {file}; its URDF is {RUN_URDF}, beside it.\n{body}"),
            urdf: urdf.unwrap_or_default(),
        })
    }

    /// The text of the URDF a scenario's `arm.urdf` names, if it can be read.
    fn urdf_text(text: &str, read: &dyn Fn(&str) -> Option<String>) -> Option<String> {
        let table: toml::Table = toml::from_str(text).ok()?;
        read(table.get("arm")?.get("urdf")?.as_str()?)
    }

    /// A built-in name (`panda-wrap`, ...) or the path of a TOML file.
    pub fn resolve(name_or_path: &str) -> Result<SpatialScenario, ScenarioError> {
        if let Some(text) = spatial_text(name_or_path) {
            return Self::from_toml(text, &format!("scenarios/{name_or_path}.toml"), arm_urdf);
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(ScenarioError::Unknown(name_or_path.to_string()));
        }
        Self::load(path)
    }

    /// A file; its URDF is read relative to it.
    pub fn load(path: &Path) -> Result<SpatialScenario, ScenarioError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|source| ScenarioError::Io { file: file.clone(), source })?;
        let dir = path.parent().unwrap_or(Path::new("."));
        Self::from_toml(&text, &file, |urdf| std::fs::read_to_string(dir.join(urdf)).ok())
    }

    /// Parses and validates; `file` names the source in errors, `read_urdf` gives the
    /// text of the URDF the file names (`None`: it cannot be read).
    pub fn from_toml(
        text: &str,
        file: &str,
        read_urdf: impl Fn(&str) -> Option<String>,
    ) -> Result<SpatialScenario, ScenarioError> {
        let invalid = |(field, problem): (String, String)| ScenarioError::Invalid {
            file: file.to_string(),
            field,
            problem,
        };
        let f: SpatialFile = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let urdf_text = read_urdf(&f.arm.urdf).ok_or_else(|| {
            invalid((
                "arm.urdf".into(),
                format!("cannot read `{}` (relative to the scenario file)", f.arm.urdf),
            ))
        })?;
        let model = crate::urdf::read(&urdf_text, &f.arm.tip).map_err(|e| {
            let field =
                if matches!(e, UrdfError::NoLink(ref l) if *l == f.arm.tip) { "arm.tip" } else { "arm.urdf" };
            invalid((field.into(), format!("{}: {e}", f.arm.urdf)))
        })?;
        let s = SpatialScenario {
            name: f.name,
            description: f.description,
            duration_s: f.duration_s,
            period_s: f.period_s,
            arm: f.arm,
            model,
            desired: f.desired,
            controller: f.controller,
            avoidance: f.avoidance,
            sphere: f.sphere,
            boxes: f.boxes,
            equality: f.equality,
            joint_limits: f.joint_limits,
            safety: f.safety,
            obstacle_input: f.obstacle_input,
        };
        s.validate().map_err(invalid)?;
        Ok(s)
    }

    /// The ids outside processes may publish (none without `[obstacle_input]`).
    pub fn input_ids(&self) -> &[u32] {
        self.obstacle_input.as_ref().map_or(&[], |i| &i.ids)
    }

    /// n, the number of moving joints.
    pub fn joints(&self) -> usize {
        self.model.joints.len()
    }

    /// Degree of redundancy r = n - 3.
    pub fn redundancy(&self) -> usize {
        self.joints() - SPATIAL_TASK_DIM
    }

    pub fn cycles(&self) -> u64 {
        (self.duration_s / self.period_s).round() as u64
    }

    pub fn gravity(&self) -> Vec3 {
        Vec3::from(self.arm.gravity_m_s2)
    }

    pub fn theta0<const N: usize>(&self) -> Joints<N> {
        Joints::<N>::from_fn(|i, _| self.arm.theta0[i])
    }

    /// Each joint's torque limit: its URDF `effort`, capped by `arm.torque_limit_nm`. It
    /// bounds the torque the controller commands; the driver's gravity compensation
    /// comes on top, as a torque-controlled arm's interface takes it.
    pub fn torque_limits<const N: usize>(&self) -> [f64; N] {
        core::array::from_fn(|k| {
            self.model.efforts.get(k).map_or(f64::INFINITY, |e| *e).min(self.arm.torque_limit_nm)
        })
    }

    /// The equality constraints the controller tracks, in file order.
    pub fn equality_tasks(&self) -> impl Iterator<Item = EqualityTask> + '_ {
        self.equality.iter().filter_map(|e| e.task(&self.controller.end_effector))
    }

    /// The URDF's joint limits, kept as constraints with `[joint_limits]`'s boundary
    /// layer ([`DEFAULT_LIMIT_LAYER_RAD`] without one); `None` if `N` is not its joint
    /// count.
    pub fn joint_limits<const N: usize>(&self) -> Option<JointLimits<N>> {
        self.limit_spec().limits(Some(&self.model.limits))
    }

    fn limit_spec(&self) -> JointLimitSpec {
        self.joint_limits.clone().unwrap_or(JointLimitSpec {
            min_rad: None,
            max_rad: None,
            boundary_layer_rad: DEFAULT_LIMIT_LAYER_RAD,
        })
    }

    /// Each link's segment length, m: fixed by the URDF, whatever the angles (see
    /// `desired_within_reach`).
    fn segment_lengths(&self) -> Vec<f64> {
        let m = &self.model;
        m.joints[1..]
            .iter()
            .map(|j| j.origin.translation.vector.norm())
            .chain([m.tip.translation.vector.norm()])
            .collect()
    }

    /// The arm's capsules; `None` if `N` is not its joint count.
    pub fn spatial_arm<const N: usize>(&self) -> Option<SpatialArm<N>> {
        let radii: [f64; N] = self.arm.radii_m.clone().try_into().ok()?;
        SpatialArm::from_urdf(&self.model, radii)
    }

    /// Every obstacle at time `t`, spheres first, then boxes, in file order.
    pub fn obstacles_at(&self, t: f64, out: &mut ObstacleList<3>) {
        out.clear();
        out.extend(self.sphere.iter().map(|s| s.at(t)));
        for b in &self.boxes {
            let c = b.corner.sample(t);
            let mut o = Obstacle::cuboid(c.p, Vec3::from(b.size_m), b.boundary_layer_m);
            o.velocity = c.v;
            out.push(o);
        }
    }
}
