//! Scenario files: the arm, the task, the controller's gains and the obstacles, in
//! TOML. A bad file is an error that names the file, the field and what is wrong.

use crate::equality::{check_equalities, EqualitySpec, EqualityTask, Fits};
use crate::joint_limits::{JointLimitSpec, JointLimits};
use crate::obstacle::{Obstacle, ObstacleList};
use crate::path::Trajectory;
use crate::{Vec2, MAX_LINKS, MAX_OBSTACLES, MIN_LINKS};
use serde::Deserialize;
use std::path::Path;

// Bounds on scenario values. Each is far beyond anything the paper or the shipped
// scenarios use, and tight enough that no value inside them can make a run hang, a
// buffer sized from the scenario exhaust memory, or the geometry overflow f64.

/// Longest run: an hour.
pub const MAX_DURATION_S: f64 = 3600.0;
/// Shortest control period: 10 kHz.
pub const MIN_PERIOD_S: f64 = 1e-4;
/// Longest control period: 100 Hz; slower and the discrete adaptive law is not the paper's.
pub const MAX_PERIOD_S: f64 = 1e-2;
/// Most control cycles in one run: an hour at the stack's 1 kHz. Records are kept per
/// cycle, so this bounds every buffer sized from the scenario.
pub const MAX_CYCLES: u64 = 3_600_000;
/// Shortest link: below a millimetre the mass matrix is numerically singular.
pub const MIN_LINK_LENGTH_M: f64 = 1e-3;
/// Longest link; an arm of 8 such links still spans only 80 m.
pub const MAX_LINK_LENGTH_M: f64 = 10.0;
/// Lightest link (a gram), for the same reason as the shortest.
pub const MIN_LINK_MASS_KG: f64 = 1e-3;
pub const MAX_LINK_MASS_KG: f64 = 1000.0;
/// Joint viscous friction and brake damping, N m per rad/s.
pub const MAX_FRICTION_NMS: f64 = 1e4;
pub const MAX_BRAKE_DAMPING_NMS: f64 = 1e4;
pub const MAX_TORQUE_LIMIT_NM: f64 = 1e5;
/// Initial joint angles, two turns either way; more is the same pose with less precision.
pub const MAX_ABS_THETA0_RAD: f64 = 4.0 * std::f64::consts::PI;
/// The adaptation gains k_i, h_i of (10) (the paper uses at most 2).
pub const MAX_ADAPTATION_GAIN: f64 = 1e3;
/// The weights W_p, W_v of (10) (the paper uses at most 6000).
pub const MAX_WEIGHT: f64 = 1e6;
pub const MAX_SOI_GROWTH_GAIN_S: f64 = 10.0;
pub const MAX_SOI_GROWTH_M: f64 = 10.0;
/// Every offset and amplitude of a path, per axis: obstacles may be far from the arm,
/// but not so far that distances lose all precision.
pub const MAX_POSITION_M: f64 = 1000.0;
/// Angular rate of a path; 100 rad/s is well under the Nyquist rate of the slowest period.
pub const MAX_OMEGA_RAD_S: f64 = 100.0;
/// A constant-velocity path's speed per axis, m/s.
pub const MAX_SPEED_M_S: f64 = 100.0;
/// Disk radius and SOI radius.
pub const MAX_OBSTACLE_RADIUS_M: f64 = 100.0;
/// A finite rectangle side (`inf` is allowed as well).
pub const MAX_RECTANGLE_SIDE_M: f64 = 1000.0;
pub const MAX_BOUNDARY_LAYER_M: f64 = 10.0;
/// Longest lifetime an outside sighting may be given: a minute.
pub const MAX_INPUT_LIFETIME_S: f64 = 60.0;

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

/// A point grown by a radius, on a path: a disk in the plane, a sphere in space.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ball<const D: usize = 2> {
    /// The centre's path (a fixed one gives only `offset`).
    pub centre: Trajectory<D>,
    pub radius_m: f64,
    /// The SOI radius r_0, from the centre.
    pub soi_radius_m: f64,
}

/// A disk, as the paper's obstacles are.
pub type Disk = Ball<2>;

impl<const D: usize> Ball<D> {
    /// The obstacle at time `t`, moving with its path.
    pub fn at(&self, t: f64) -> Obstacle<D> {
        let c = self.centre.sample(t);
        Obstacle { velocity: c.v, ..Obstacle::ball(c.p, self.radius_m, self.soi_radius_m) }
    }

    /// Its path, radius and SOI, `field` naming it (`disk[0]`).
    pub(crate) fn check(&self, field: &str, duration: f64) -> Check {
        check_path(&format!("{field}.centre"), &self.centre, duration)?;
        positive(format!("{field}.radius_m"), self.radius_m, MAX_OBSTACLE_RADIUS_M, " m")?;
        positive(format!("{field}.soi_radius_m"), self.soi_radius_m, MAX_OBSTACLE_RADIUS_M, " m")?;
        if self.soi_radius_m <= self.radius_m {
            return bad(
                format!("{field}.soi_radius_m"),
                &format!(
                    "the SOI ({}) must be larger than the obstacle (radius_m = {})",
                    self.soi_radius_m, self.radius_m
                ),
            );
        }
        Ok(())
    }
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

/// What happens when an outside obstacle is not refreshed within its lifetime.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnExpiry {
    /// Abort the run, the arm braked, naming the obstacle: nobody knows where it is.
    #[default]
    Abort,
    /// Take the obstacle out of the sets and go on (it may come back).
    Remove,
}

/// Obstacles from outside the run, on the obstacle input service (docs/obstacle-input.md).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleInputSpec {
    /// The ids outside processes may publish; a set with any other id is rejected.
    pub ids: Vec<u32>,
    #[serde(default)]
    pub on_expiry: OnExpiry,
    /// Longest lifetime a sighting may ask for, s; a longer one is rejected.
    #[serde(default = "default_max_lifetime")]
    pub max_lifetime_s: f64,
}

fn default_max_lifetime() -> f64 {
    1.0
}

impl ObstacleInputSpec {
    /// The table of a scenario whose file has `file_obstacles` obstacles of its own
    /// (planar and spatial alike): room in a set for every id, no id twice, a bounded
    /// lifetime.
    pub(crate) fn check(&self, file_obstacles: usize) -> Check {
        let room = MAX_OBSTACLES - file_obstacles;
        if self.ids.is_empty() || self.ids.len() > room {
            return bad(
                "obstacle_input.ids".into(),
                &format!(
                    "must name 1 to {room} ids ({MAX_OBSTACLES} obstacles in all, {file_obstacles} of them the file's), names {}",
                    self.ids.len()
                ),
            );
        }
        if let Some(i) = (1..self.ids.len()).find(|&i| self.ids[..i].contains(&self.ids[i])) {
            return bad(format!("obstacle_input.ids[{i}]"), &format!("id {} is named twice", self.ids[i]));
        }
        positive("obstacle_input.max_lifetime_s".into(), self.max_lifetime_s, MAX_INPUT_LIFETIME_S, " s")
    }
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

/// The loosest miss tolerance a scenario may declare, cycles. It equals the wire
/// contract's `ipc_types::contract::MAX_MISSED_LIMIT` (a supervisor test keeps them
/// equal; this crate has no IPC in it).
pub const MAX_MISSED_CYCLES: u32 = 100;

/// `[safety]`: how the run treats a torque that does not come.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Safety {
    /// The run's miss tolerance: the driver holds the last good torque for up to this
    /// many cycles in a row, then makes a safe stop. `None`: the stack's default (or
    /// `--max-missed`).
    pub max_missed_cycles: Option<u32>,
}

impl Safety {
    pub(crate) fn check(&self) -> Check {
        match self.max_missed_cycles {
            Some(n) if n > MAX_MISSED_CYCLES => bad(
                "safety.max_missed_cycles".into(),
                &format!("{n} cycles; at most {MAX_MISSED_CYCLES} (past it the heartbeat rule stops the arm anyway)"),
            ),
            _ => Ok(()),
        }
    }
}

fn default_period() -> f64 {
    0.001
}

impl AdaptiveGains {
    /// Every gain bounded, `name` naming the table.
    pub(crate) fn check(&self, name: &str) -> Check {
        for i in 0..6 {
            nonneg(format!("{name}.k[{i}]"), self.k[i], MAX_ADAPTATION_GAIN, "")?;
            nonneg(format!("{name}.h[{i}]"), self.h[i], MAX_ADAPTATION_GAIN, "")?;
        }
        positive(format!("{name}.wp"), self.wp, MAX_WEIGHT, "")?;
        positive(format!("{name}.wv"), self.wv, MAX_WEIGHT, "")
    }
}

impl ControllerGains {
    pub(crate) fn check(&self) -> Check {
        self.end_effector.check("controller.end_effector")?;
        self.constraint.check("controller.constraint")
    }
}

impl Avoidance {
    pub(crate) fn check(&self) -> Check {
        nonneg("avoidance.soi_growth_gain_s".into(), self.soi_growth_gain_s, MAX_SOI_GROWTH_GAIN_S, " s")?;
        nonneg("avoidance.soi_growth_max_m".into(), self.soi_growth_max_m, MAX_SOI_GROWTH_M, " m")
    }

    pub fn growth(&self) -> crate::constraints::SoiGrowth {
        crate::constraints::SoiGrowth { gain_s: self.soi_growth_gain_s, max_m: self.soi_growth_max_m }
    }
}

/// The run's length and period: at least one cycle, at most [`MAX_CYCLES`].
pub(crate) fn check_timing(duration: f64, period: f64) -> Check {
    positive("duration_s".into(), duration, MAX_DURATION_S, " s")?;
    within("period_s".into(), period, MIN_PERIOD_S, MAX_PERIOD_S, false, " s")?;
    // Both are finite and positive here, so the quotient is too.
    let cycles = (duration / period).round();
    if cycles < 1.0 {
        return bad(
            "duration_s".into(),
            &format!("{} s is shorter than one period (period_s = {})", duration, period),
        );
    }
    if cycles > MAX_CYCLES as f64 {
        return bad(
            "duration_s".into(),
            &format!(
                "{} s at period_s = {} is {cycles} cycles; a run has at most {MAX_CYCLES}",
                duration, period
            ),
        );
    }
    Ok(())
}

/// The torque guard's limit and the safe stop's damping, planar or spatial.
pub(crate) fn check_guard(torque_limit: f64, brake_damping: f64) -> Check {
    positive("arm.torque_limit_nm".into(), torque_limit, MAX_TORQUE_LIMIT_NM, " N m")?;
    nonneg("arm.brake_damping_nms".into(), brake_damping, MAX_BRAKE_DAMPING_NMS, " N m s/rad")
}

/// What a check says: `Err((field, problem))`.
pub(crate) type Check = Result<(), (String, String)>;

pub(crate) fn bad(field: String, problem: &str) -> Check {
    Err((field, problem.to_string()))
}

/// Every number must be finite and inside [lo, hi] (or (lo, hi] when `open_low`);
/// NaN fails every comparison, so it is caught here too.
pub(crate) fn within(field: String, v: f64, lo: f64, hi: f64, open_low: bool, unit: &str) -> Check {
    let above = if open_low { v > lo } else { v >= lo };
    if v.is_finite() && above && v <= hi {
        Ok(())
    } else {
        let range = match (lo == 0.0, open_low) {
            (true, true) => format!("positive and at most {hi}{unit}"),
            (true, false) => format!("zero or more and at most {hi}{unit}"),
            (false, _) => format!("in [{lo}, {hi}]{unit}"),
        };
        bad(field, &format!("must be {range}, is {}", Num(v)))
    }
}

pub(crate) fn positive(field: String, v: f64, hi: f64, unit: &str) -> Check {
    within(field, v, 0.0, hi, true, unit)
}

pub(crate) fn nonneg(field: String, v: f64, hi: f64, unit: &str) -> Check {
    within(field, v, 0.0, hi, false, unit)
}

pub(crate) fn symmetric(field: String, v: &[f64], max: f64, unit: &str) -> Check {
    match v.iter().find(|x| x.is_nan() || x.abs() > max) {
        Some(x) => bad(field, &format!("every entry must be in [-{max}, {max}]{unit}, holds {}", Num(*x))),
        None => Ok(()),
    }
}

/// A path's numbers are bounded, and so is where it goes within `duration` seconds.
pub(crate) fn check_path<const D: usize>(field: &str, p: &Trajectory<D>, duration: f64) -> Check {
    match p {
        Trajectory::Sine(p) => {
            symmetric(format!("{field}.offset"), &p.offset, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.sin_amp"), &p.sin_amp, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.cos_amp"), &p.cos_amp, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.omega"), &[p.omega], MAX_OMEGA_RAD_S, " rad/s")
        }
        Trajectory::Linear { start, velocity } => {
            symmetric(format!("{field}.start"), start, MAX_POSITION_M, " m")?;
            symmetric(format!("{field}.velocity"), velocity, MAX_SPEED_M_S, " m/s")?;
            // Both bounded: so is the end, and it must stay in the bounds too.
            let end: [f64; D] = core::array::from_fn(|a| start[a] + velocity[a] * duration);
            if end.iter().any(|x| x.abs() > MAX_POSITION_M) {
                let shown: Vec<String> = end.iter().map(|x| Num(*x).to_string()).collect();
                return bad(
                    format!("{field}.velocity"),
                    &format!(
                        "takes the path to [{}] by the end of the run (duration_s = {duration}), beyond {MAX_POSITION_M} m",
                        shown.join(", ")
                    ),
                );
            }
            Ok(())
        }
        Trajectory::Waypoints { .. } => {
            let mut last_t = None::<f64>;
            for (i, (t, w)) in p.waypoints().enumerate() {
                let at = format!("{field}.waypoints[{i}]");
                nonneg(format!("{at}[0]"), t, MAX_DURATION_S, " s")?;
                symmetric(at.clone(), &w, MAX_POSITION_M, " m")?;
                if let Some(before) = last_t.filter(|&before| t <= before) {
                    return bad(at, &format!("times must increase: t = {t} s after t = {before} s"));
                }
                last_t = Some(t);
            }
            Ok(())
        }
    }
}

/// A number as an error shows it: `1e308`, not three hundred digits.
pub(crate) struct Num(pub f64);

impl std::fmt::Display for Num {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let a = self.0.abs();
        if a.is_finite() && a != 0.0 && !(1e-4..1e6).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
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
    ("closing-disks", include_str!("../../scenarios/closing-disks.toml")),
    ("outside-obstacles", include_str!("../../scenarios/outside-obstacles.toml")),
    ("wrap-oriented", include_str!("../../scenarios/wrap-oriented.toml")),
    ("elbow", include_str!("../../scenarios/elbow.toml")),
    ("limits", include_str!("../../scenarios/limits.toml")),
    ("paper-exact/wrap", include_str!("../../scenarios/paper-exact/wrap.toml")),
    ("paper-exact/two-obstacles", include_str!("../../scenarios/paper-exact/two-obstacles.toml")),
    ("paper-exact/moving-obstacle", include_str!("../../scenarios/paper-exact/moving-obstacle.toml")),
    ("paper-exact/rectangle", include_str!("../../scenarios/paper-exact/rectangle.toml")),
];

/// Names `Scenario::resolve` accepts besides file paths.
pub fn builtin_names() -> Vec<&'static str> {
    BUILTIN.iter().map(|(n, _)| *n).collect()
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
        if let Some((name, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            return Ok((text.to_string(), format!("scenarios/{name}.toml")));
        }
        // A shipped spatial scenario: its text, so that the parse says what it is.
        if let Some(text) = crate::spatial_scenario::builtin_text(name_or_path) {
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
            if crate::spatial_scenario::is_spatial_text(text) {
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
        let last = self.arm.links[n - 1].length_m;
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
