//! The tables planar and spatial scenario files share (`[controller]`, `[avoidance]`,
//! balls, `[obstacle_input]`, `[safety]`), each with the check that names its fields,
//! and the error a bad file gives.

use crate::bounds::*;
use crate::builtin::builtin_names;
use crate::obstacle::Obstacle;
use crate::path::Trajectory;
use crate::MAX_OBSTACLES;
use serde::Deserialize;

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
    /// How the configuration Y = [X; Z] is controlled (default: decentralized).
    #[serde(default)]
    pub structure: Structure,
    pub end_effector: AdaptiveGains,
    /// Used by every (link, obstacle) constraint; feedforward is omitted, (14).
    pub constraint: AdaptiveGains,
}

/// The paper's two forms of configuration control (Section II): one adaptive law on
/// the whole configuration error E = Y_d - Y, Y = [X; Z] (centralized), or a law per
/// task, the end-effector's on X and one on each equality's Z (decentralized). The
/// inequality constraints have a law each in both.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Structure {
    #[default]
    Decentralized,
    /// One law (9)-(10) on Y, the end-effector's k and h, W_p and W_v diagonal with
    /// each coordinate's own task's weights.
    Centralized,
}

/// How the spaces of influence behave; the same for controller and supervisor.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Avoidance {
    /// Whether the obstacles are constraints at all (default true). Off, the arm tracks
    /// with no constraint force: the clearances are still measured and recorded, so a
    /// run shows what the paper's method prevents (docs/architecture.md, "Control law", Avoidance off).
    #[serde(default = "enabled")]
    pub enabled: bool,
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

/// The control period when a file gives none: the stack's 1 ms.
pub(crate) fn default_period() -> f64 {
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

fn enabled() -> bool {
    true
}

impl Default for Avoidance {
    fn default() -> Self {
        Avoidance { enabled: true, soi_growth_gain_s: 0.0, soi_growth_max_m: 0.0 }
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
