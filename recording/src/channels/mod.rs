//! The channels of a run as Foxglove sees them (docs/architecture.md,
//! "Records, replay, live view"): the one place that turns a recorded cycle into
//! messages, for `run.mcap` and the live server alike.
//!
//! Protobuf with Foxglove's well-known schemas where one fits (`foxglove.JointStates`,
//! `foxglove.SceneUpdate`, `foxglove.Log`), and small protobuf messages of this project
//! for the rest, their descriptors derived from the structs below; Foxglove and
//! Lichtblick decode both with no plug-in. Every message is stamped with its sim time.

use crate::host::HostWindow;
use crate::input::AppliedInput;
use crate::trajectory::CycleRecord;
use arm_model::nalgebra::SVector;
use arm_model::obstacle::{Core, Obstacle};
use arm_model::scenario::Scenario;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::MAX_LINKS;
use arm_model::MAX_OBSTACLES;
use foxglove::schemas::{
    line_primitive, log, Color, CubePrimitive, CylinderPrimitive, JointState, JointStates, LinePrimitive,
    Log, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3,
};
use foxglove::{Encode, Schema};

mod decode;
mod scene;

pub use decode::control_state_time_and_tracking;
use scene::{at, rgba, FRAME};

/// Every channel a run has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    /// Joint angles, rates and applied torques, every cycle.
    JointStates,
    /// End-effector and desired position, tracking error, active constraints c of r,
    /// clearance per link, every cycle: the controller's state, as ros2_control's
    /// controller-state messages carry reference, feedback and error together.
    ControlState,
    /// Round trip, controller compute, wake lateness, every cycle (three-process modes).
    Latency,
    /// The arm, obstacles, SOIs and the target at [`SCENE_PERIOD_NS`]; the desired path
    /// once, at the start.
    Scene,
    /// The supervisor's commands and decisions: start, abort and why, stop.
    Commands,
    /// `summary.json`, once, at the end.
    Summary,
    /// Each accepted outside obstacle input, as it was merged (JSON: replay reads it).
    ObstacleInput,
    /// What the host took from the pinned cores and the peers every 10 ms (JSON;
    /// realtime runs: `host_watch::HostWindow`).
    Host,
}

impl Topic {
    pub const ALL: [Topic; 8] = [
        Topic::JointStates,
        Topic::ControlState,
        Topic::Latency,
        Topic::Scene,
        Topic::Commands,
        Topic::Summary,
        Topic::ObstacleInput,
        Topic::Host,
    ];

    pub fn index(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        match self {
            Topic::JointStates => "/joint_states",
            Topic::ControlState => "/control_state",
            Topic::Latency => "/latency",
            Topic::Scene => "/scene",
            Topic::Commands => "/commands",
            Topic::Summary => "/summary",
            Topic::ObstacleInput => "/obstacle_input",
            Topic::Host => "/host",
        }
    }

    pub fn message_encoding(self) -> String {
        match self {
            Topic::Summary | Topic::ObstacleInput | Topic::Host => "json".into(),
            _ => "protobuf".into(),
        }
    }

    pub fn schema(self) -> Option<Schema> {
        match self {
            Topic::JointStates => JointStates::get_schema(),
            Topic::ControlState => ControlState::get_schema(),
            Topic::Latency => CycleLatency::get_schema(),
            Topic::Scene => SceneUpdate::get_schema(),
            Topic::Commands => Log::get_schema(),
            Topic::Summary => Some(Schema::new("ccs.Summary", "jsonschema", SUMMARY_SCHEMA.as_bytes())),
            Topic::ObstacleInput => {
                Some(Schema::new("ccs.ObstacleInput", "jsonschema", INPUT_SCHEMA.as_bytes()))
            }
            Topic::Host => Some(Schema::new("ccs.HostWindow", "jsonschema", HOST_SCHEMA.as_bytes())),
        }
    }
}

/// `summary.json` is documented in the README; the schema only says it is an object.
const SUMMARY_SCHEMA: &str = r#"{"type":"object","title":"summary.json of the run"}"#;
/// An accepted outside input (`obstacle_input::AppliedInput`); docs/obstacle-input.md.
const INPUT_SCHEMA: &str = r#"{"type":"object","title":"an accepted obstacle input, as merged"}"#;
/// 10 ms of the host's doings (`host_watch::HostWindow`); README, "The miss tolerance".
const HOST_SCHEMA: &str =
    r#"{"type":"object","title":"steal on the pinned cores and the peers' CPU time over 10 ms"}"#;

/// The scene is drawn at 50 Hz of sim time, smooth enough to watch: encoding one costs
/// about as much as all the other messages of three cycles (nested protobuf).
pub const SCENE_PERIOD_NS: u64 = 20_000_000;

/// `/control_state`: where the tip is and should be, and the abort policy's view of the
/// cycle. One message rather than two: each message costs about 0.1 us to write, and the
/// lockstep run has 10% to spend on its record (docs/architecture.md,
/// "Performance targets").
#[derive(Debug, Default, Clone, foxglove::Encode)]
pub struct ControlState {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub x_desired_m: f64,
    pub y_desired_m: f64,
    pub error_mm: f64,
    /// c, active constraints.
    pub active: u32,
    /// r = n - m; c > r aborts.
    pub redundancy: u32,
    /// Distance of each link to the nearest obstacle's surface (inf without obstacles).
    pub clearance_m: Vec<f64>,
    pub min_clearance_m: f64,
    /// 1-based link of the smallest clearance (0 without obstacles).
    pub min_clearance_link: u32,
    /// The task was running (false while braking after an abort).
    pub tracking: bool,
    /// The end-effector's and the desired z (a spatial arm's; 0 for a planar one).
    pub z_m: f64,
    pub z_desired_m: f64,
}

/// `/latency`: cycle k's timing as its driver reported it.
#[derive(Debug, Default, Clone, Copy, PartialEq, foxglove::Encode)]
pub struct CycleLatency {
    /// State k published -> its torque held (0: the torque never came).
    pub rtt_us: f64,
    /// The controller's compute time for torque k, as it reported.
    pub compute_us: f64,
    /// The driver's wake-up for cycle k: actual wake - t_k (0 in lockstep).
    pub wake_lateness_us: f64,
}

impl CycleLatency {
    /// From state k and state k+1, which carries cycle k's round trip.
    pub fn of_cycle(k: &ipc_types::JointState, next: &ipc_types::JointState) -> Self {
        CycleLatency {
            rtt_us: next.prev_rtt_ns as f64 / 1e3,
            compute_us: next.prev_compute_ns as f64 / 1e3,
            wake_lateness_us: k.wake_lateness_ns as f64 / 1e3,
        }
    }
}

/// One cycle with what the channels show beyond its CSV row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    pub record: CycleRecord,
    /// Clearance of each link (0-based), infinite without obstacles.
    pub link_clearance: [f64; MAX_LINKS],
    /// Joint origins from the base, then the tip: `links + 1` points (z = 0 for a planar
    /// arm).
    pub points: [[f64; 3]; MAX_LINKS + 1],
    pub latency: Option<CycleLatency>,
    /// The cycle's obstacle set, in space (a planar one's at z = 0): the first
    /// `obstacle_count`.
    pub obstacles: [Obstacle<3>; MAX_OBSTACLES],
    pub obstacle_count: usize,
}

impl Cycle {
    /// A copy of `obstacles` (at most [`MAX_OBSTACLES`]) for a cycle, in space.
    pub fn obstacle_array<const D: usize>(
        obstacles: &[Obstacle<D>],
    ) -> ([Obstacle<3>; MAX_OBSTACLES], usize) {
        let lift = |v: &SVector<f64, D>| SVector::<f64, 3>::from_fn(|i, _| v.get(i).copied().unwrap_or(0.0));
        let mut out = [Obstacle::sphere(Default::default(), 0.0, 0.0); MAX_OBSTACLES];
        let n = obstacles.len().min(MAX_OBSTACLES);
        for (slot, o) in out.iter_mut().zip(&obstacles[..n]) {
            *slot = Obstacle {
                core: match o.core {
                    Core::Point => Core::Point,
                    Core::Box { size } => Core::Box { size: lift(&size) },
                },
                position: lift(&o.position),
                velocity: lift(&o.velocity),
                radius: o.radius,
                soi: o.soi,
                tip_exempt: o.tip_exempt,
            };
        }
        (out, n)
    }

    pub fn obstacles(&self) -> &[Obstacle<3>] {
        &self.obstacles[..self.obstacle_count]
    }
}

/// How a command is logged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    Info,
    Warning,
}

pub fn time_ns(t_s: f64) -> u64 {
    (t_s * 1e9).round().max(0.0) as u64
}

fn stamp(ns: u64) -> Option<Timestamp> {
    Some(Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32))
}

/// Turns cycles into messages. Its messages are kept and refilled, so a cycle costs
/// encoding only.
pub struct Encoder {
    /// The desired path, drawn once at the start.
    desired: Vec<Point3>,
    /// A spatial arm's run: obstacles drawn as solids, not as flat shapes in the plane.
    spatial: bool,
    joints: JointStates,
    state: ControlState,
    scene: SceneUpdate,
    next_scene_ns: u64,
    buf: Vec<u8>,
}

/// Points of the desired path along the run, for the scene.
const DESIRED_POINTS: usize = 400;

impl Encoder {
    pub fn new(scenario: &Scenario) -> Self {
        let desired = (0..=DESIRED_POINTS).map(|i| {
            let p = scenario.desired.sample(scenario.duration_s * i as f64 / DESIRED_POINTS as f64).p;
            Point3 { x: p.x, y: p.y, z: 0.0 }
        });
        Encoder::of(scenario.links(), scenario.redundancy(), desired.collect(), false)
    }

    /// A spatial arm's run (docs/architecture.md, "Spatial arms").
    pub fn spatial(scenario: &SpatialScenario) -> Self {
        let desired = (0..=DESIRED_POINTS).map(|i| {
            let p = scenario.desired.sample(scenario.duration_s * i as f64 / DESIRED_POINTS as f64).p;
            Point3 { x: p.x, y: p.y, z: p.z }
        });
        Encoder::of(scenario.joints(), scenario.redundancy(), desired.collect(), true)
    }

    fn of(links: usize, redundancy: usize, desired: Vec<Point3>, spatial: bool) -> Self {
        let joints =
            (1..=links).map(|i| JointState { name: format!("joint{i}"), ..Default::default() }).collect();
        Encoder {
            desired,
            spatial,
            joints: JointStates { timestamp: None, joints },
            state: ControlState {
                redundancy: redundancy as u32,
                clearance_m: vec![0.0; links],
                ..Default::default()
            },
            scene: SceneUpdate::default(),
            next_scene_ns: 0,
            buf: Vec::with_capacity(4096),
        }
    }

    fn emit<M: Encode>(&mut self, topic: Topic, ns: u64, m: &M, out: &mut impl FnMut(Topic, u64, &[u8])) {
        self.buf.clear();
        // Encoding into a Vec cannot run out of room.
        if m.encode(&mut self.buf).is_ok() {
            out(topic, ns, &self.buf);
        }
    }

    /// What comes before the first cycle: the desired path, drawn once for the run.
    pub fn start(&mut self, out: &mut impl FnMut(Topic, u64, &[u8])) {
        let points = self.desired.clone();
        let path = SceneEntity {
            timestamp: stamp(0),
            frame_id: FRAME.into(),
            id: "desired_path".into(),
            lines: vec![LinePrimitive {
                r#type: line_primitive::Type::LineStrip as i32,
                pose: at(0.0, 0.0, 0.0),
                thickness: 2.0,
                scale_invariant: true,
                points,
                color: rgba(0.5, 0.5, 0.5, 1.0),
                ..Default::default()
            }],
            ..Default::default()
        };
        self.emit(Topic::Scene, 0, &SceneUpdate { deletions: vec![], entities: vec![path] }, out);
    }

    pub fn cycle(&mut self, c: &Cycle, out: &mut impl FnMut(Topic, u64, &[u8])) {
        let r = &c.record;
        let ns = time_ns(r.t);
        let mut joints = std::mem::take(&mut self.joints);
        joints.timestamp = stamp(ns);
        for (i, j) in joints.joints.iter_mut().enumerate() {
            j.position = Some(r.theta[i]);
            j.velocity = Some(r.theta_dot[i]);
            j.effort = Some(r.tau[i]);
        }
        self.emit(Topic::JointStates, ns, &joints, out);
        self.joints = joints;

        let mut s = std::mem::take(&mut self.state);
        s.t_s = r.t;
        (s.x_m, s.y_m, s.z_m) = (r.x[0], r.x[1], r.x[2]);
        (s.x_desired_m, s.y_desired_m, s.z_desired_m) = (r.x_d[0], r.x_d[1], r.x_d[2]);
        s.error_mm = r.tracking_error() * 1e3;
        s.active = r.active as u32;
        s.clearance_m.copy_from_slice(&c.link_clearance[..r.links]);
        s.min_clearance_m = r.min_clearance;
        s.min_clearance_link = if r.min_clearance.is_finite() { r.min_clearance_link as u32 + 1 } else { 0 };
        s.tracking = r.tracking;
        self.emit(Topic::ControlState, ns, &s, out);
        self.state = s;

        if let Some(l) = c.latency {
            self.emit(Topic::Latency, ns, &l, out);
        }
        if ns >= self.next_scene_ns {
            self.next_scene_ns = ns + SCENE_PERIOD_NS;
            self.scene(c, ns, out);
        }
    }

    /// An accepted outside input, merged at sim time `t_s`.
    pub fn input(&mut self, t_s: f64, input: &AppliedInput, out: &mut impl FnMut(Topic, u64, &[u8])) {
        self.buf.clear();
        if serde_json::to_writer(&mut self.buf, input).is_ok() {
            out(Topic::ObstacleInput, time_ns(t_s), &self.buf);
        }
    }

    /// What the host did over the last sample window, recorded at sim time `t_s`.
    pub fn host(&mut self, t_s: f64, window: &HostWindow, out: &mut impl FnMut(Topic, u64, &[u8])) {
        self.buf.clear();
        if serde_json::to_writer(&mut self.buf, window).is_ok() {
            out(Topic::Host, time_ns(t_s), &self.buf);
        }
    }

    /// A command or decision of the supervisor at sim time `t_s`.
    pub fn command(&mut self, t_s: f64, level: Level, text: &str, out: &mut impl FnMut(Topic, u64, &[u8])) {
        let ns = time_ns(t_s);
        let m = Log {
            timestamp: stamp(ns),
            level: match level {
                Level::Info => log::Level::Info,
                Level::Warning => log::Level::Warning,
            } as i32,
            message: text.into(),
            name: "supervisor".into(),
            ..Default::default()
        };
        self.emit(Topic::Commands, ns, &m, out);
    }

    /// The end of the run at `t_s`: its outcome (a sentence, `completed: ...` or why it
    /// ended) on `/commands`, then `summary.json`'s text on `/summary`.
    pub fn end(&mut self, t_s: f64, outcome: &str, json: &str, out: &mut impl FnMut(Topic, u64, &[u8])) {
        let level = if outcome.starts_with("completed") { Level::Info } else { Level::Warning };
        self.command(t_s, level, outcome, out);
        out(Topic::Summary, time_ns(t_s), json.as_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn control_state_reads_back_its_time_and_tracking() {
        for (t_s, tracking) in [(0.0, false), (0.0, true), (1.234, true), (13.999, false)] {
            let s = ControlState {
                t_s,
                x_m: 1.0,
                y_m: -2.0,
                x_desired_m: 1.5,
                y_desired_m: f64::NAN,
                error_mm: 3.0,
                active: 3,
                redundancy: 2,
                clearance_m: vec![0.5, f64::INFINITY, 1e-3],
                min_clearance_m: 1e-3,
                min_clearance_link: 3,
                tracking,
                z_m: 0.7,
                z_desired_m: -0.25,
            };
            let mut buf = Vec::new();
            s.encode(&mut buf).unwrap();
            assert_eq!(control_state_time_and_tracking(&buf), Some((t_s, tracking)));
        }
    }
}
