//! The stack's wire types and service names: the whole driver contract's vocabulary
//! (docs/driver-guide.md).
//!
//! Every payload is `#[repr(C)]`, fixed size, with no padding the compiler chooses (the
//! `_pad` fields are explicit), and a stable iceoryx2 type name, so a driver in C, C++
//! or Python can mirror it. Stamps are `CLOCK_MONOTONIC` nanoseconds, comparable
//! across processes of one machine.

use iceoryx2::prelude::ZeroCopySend;

/// Joint capacity of every joint-space field. An arm uses the first `links` entries.
pub const MAX_JOINTS: usize = 8;
/// Obstacle capacity of an obstacle set.
pub const MAX_OBSTACLES: usize = 8;
/// Coordinates of every obstacle field: x, y, z. A planar run's obstacles lie in the
/// x-y plane and carry z = 0 (any other z is refused); a spatial run uses all three.
pub const SPACE_DIM: usize = 3;

pub mod mirror;
mod services;
pub use services::{service, service_name, Event, Topic, TopicRow};

pub mod contract;

/// A set of `u32` flag bits on the wire: a module of one constant per bit, `ALL`, and
/// `NAMES` (each bit with its name, as the Python mirror spells it too).
macro_rules! wire_bits {
    ($(#[$m:meta])* $name:ident { $($(#[$bm:meta])* $bit:ident = $shift:expr),* $(,)? }) => {
        $(#[$m])*
        pub mod $name {
            $($(#[$bm])* pub const $bit: u32 = 1 << $shift;)*
            /// Every bit the contract defines.
            pub const ALL: u32 = 0 $(| $bit)*;
            /// Every bit and its name, lowest first.
            pub const NAMES: &[(&str, u32)] = &[$((stringify!($bit), $bit)),*];
        }
    };
}

/// A `u32` code on the wire with a typed side: `from_wire` is the only way in, so an
/// unknown value is caught where a sample is read.
macro_rules! wire_code {
    ($(#[$m:meta])* $name:ident { $($(#[$vm:meta])* $variant:ident = $value:expr),* $(,)? }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $($(#[$vm])* $variant = $value),*
        }

        impl $name {
            /// Every code, in wire order.
            pub const ALL: &'static [$name] = &[$($name::$variant),*];

            /// The value on the wire.
            pub const fn wire(self) -> u32 {
                self as u32
            }

            /// The code of a wire value, `None` for a value the contract does not know.
            pub fn from_wire(value: u32) -> Option<$name> {
                Self::ALL.iter().copied().find(|c| c.wire() == value)
            }

            /// The variant's name, as the Python mirror spells it too.
            pub const fn name(self) -> &'static str {
                match self {
                    $($name::$variant => stringify!($variant)),*
                }
            }
        }
    };
}

wire_code! {
    /// `JointState::status`: what the driver is doing.
    DriverStatus {
        /// Ports are up; waiting for the start command. `q` holds the initial angles.
        Ready = 0,
        /// Cycling and applying the controller's torques.
        Running = 1,
        /// A torque was missing or rejected; the last good one is held for a few cycles.
        Holding = 2,
        /// Safe stop: zero drive torque, joints braked by damping, until a restart.
        SafeStop = 3,
        /// Shutting down on the stop command; this is the last state.
        Stopped = 4,
    }
}

impl DriverStatus {
    /// Cycling: a state of this status carries the next seq.
    pub fn is_cycling(self) -> bool {
        matches!(self, DriverStatus::Running | DriverStatus::Holding | DriverStatus::SafeStop)
    }
}

wire_bits! {
    /// `JointState::faults` bits, sticky for the run.
    driver_fault {
        DEADLINE_MISS = 0,
        TORQUE_NOT_FINITE = 1,
        TORQUE_OVER_LIMIT = 2,
        /// No torque for more than the hold time: the controller is gone or hung.
        CONTROLLER_TIMEOUT = 3,
        /// The torque named a different arm (link count).
        TORQUE_MALFORMED = 4,
        /// No heartbeat from the supervisor for [`crate::contract::HEARTBEAT_TIMEOUT_NS`].
        SUPERVISOR_TIMEOUT = 5,
        /// The dynamics could not be integrated (a singular mass matrix): the arm is braked.
        DYNAMICS = 6,
    }
}

wire_bits! {
    /// Real-time settings a process asked for and was granted (`*_granted` fields).
    rt_granted {
        PINNED = 0,
        SCHED_FIFO = 1,
        MLOCKALL = 2,
    }
}

/// The arm's state at the start of cycle `seq`, published by the driver at t_k.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::JointState")]
#[repr(C)]
pub struct JointState {
    /// Cycle k; increases by one per cycle.
    pub seq: u64,
    /// k * period, seconds.
    pub sim_time_s: f64,
    /// When this state was published (monotonic ns).
    pub published_ns: u64,
    /// When the cycle was due, t_k (monotonic ns); 0 in lockstep.
    pub due_ns: u64,
    /// Joint angles, rad.
    pub q: [f64; MAX_JOINTS],
    /// Joint rates, rad/s.
    pub qd: [f64; MAX_JOINTS],
    /// Torque applied over the previous cycle [t_(k-1), t_k), N m.
    pub tau_applied: [f64; MAX_JOINTS],
    /// Round trip of the previous cycle: state published -> its torque held (ns; 0 if
    /// the torque never came).
    pub prev_rtt_ns: u64,
    /// Controller compute time of the previous cycle's torque (ns), as it reported.
    pub prev_compute_ns: u64,
    /// Wake-up lateness of this cycle: actual wake - t_k (ns; 0 in lockstep).
    pub wake_lateness_ns: u64,
    /// Cycles whose torque did not arrive (valid) by the deadline, since start.
    pub deadline_misses: u64,
    /// Number of links of the arm.
    pub links: u32,
    /// One of [`driver_status`].
    pub status: u32,
    /// Bits of [`driver_fault`].
    pub faults: u32,
    /// Bits of [`rt_granted`].
    pub rt_granted: u32,
    /// Cycles the driver itself started more than a period late, since start: a stalled
    /// driver never reads as zero misses.
    pub overruns: u64,
}

impl JointState {
    /// The typed status; `None` for a value the contract does not know.
    pub fn driver_status(&self) -> Option<DriverStatus> {
        DriverStatus::from_wire(self.status)
    }
}

/// The torque for cycle `seq`, published by the controller.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::JointTorque")]
#[repr(C)]
pub struct JointTorque {
    /// The `JointState::seq` this torque was computed from.
    pub seq: u64,
    /// When the controller took that state (monotonic ns).
    pub received_ns: u64,
    /// When this torque was published (monotonic ns).
    pub published_ns: u64,
    /// N m.
    pub tau: [f64; MAX_JOINTS],
    pub links: u32,
    /// 1 when this is a braking torque (abort, stale or invalid state).
    pub braking: u32,
}

wire_code! {
    /// `ObstacleSample::kind` and `InputObstacle::kind`.
    ObstacleKind {
        /// A disk (planar run) or sphere (spatial run): `position` is its centre,
        /// `radius` its radius, `soi` its SOI radius.
        Disk = 0,
        /// An axis-aligned rectangle or box from `position` (its lowest corner) to
        /// `position + size` (sides may be infinite); `soi` is its boundary-layer
        /// thickness; `radius` is 0.
        Box = 1,
    }
}

/// One obstacle of a set. The obstacle types carry three coordinates since the spatial
/// arms (docs/architecture.md, "Spatial arms", item 3); their type names say `v2`, so a
/// peer built against the planar-only layout is refused by iceoryx2 instead of
/// misreading the samples.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::v2::ObstacleSample")]
#[repr(C)]
pub struct ObstacleSample {
    pub kind: u32,
    pub _pad: u32,
    pub position: [f64; SPACE_DIM],
    pub velocity: [f64; SPACE_DIM],
    pub size: [f64; SPACE_DIM],
    pub radius: f64,
    pub soi: f64,
    pub tip_exempt: f64,
}

/// Every obstacle as it is at `sim_time_s`, the time of cycle `seq`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::v2::ObstacleSet")]
#[repr(C)]
pub struct ObstacleSet {
    /// The cycle this set is for.
    pub seq: u64,
    pub sim_time_s: f64,
    pub count: u32,
    pub _pad: u32,
    pub obstacles: [ObstacleSample; MAX_OBSTACLES],
}

/// One obstacle as an outside process saw it: `kind` and the shape fields as in
/// [`ObstacleSample`] (disks and finite boxes only), where it was at the input's stamp
/// and how fast it moves, and how long this sighting stays good.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[type_name("ccs::v2::InputObstacle")]
#[repr(C)]
pub struct InputObstacle {
    /// One of the ids the scenario's `[obstacle_input]` declares.
    pub id: u32,
    /// One of [`obstacle_kind`].
    pub kind: u32,
    /// Disk centre or box lowest corner at the stamp, m (z = 0 in a planar run).
    pub position: [f64; SPACE_DIM],
    /// m/s; the supervisor moves the obstacle on at this velocity until it expires.
    pub velocity: [f64; SPACE_DIM],
    /// Box sides, m (0 for a disk; z = 0 in a planar run).
    pub size: [f64; SPACE_DIM],
    /// Disk radius, m (0 for a box).
    pub radius: f64,
    /// Disk SOI radius, or the box's boundary-layer thickness, m.
    pub soi: f64,
    /// The sighting is good until stamp + lifetime; not refreshed by then, the scenario's
    /// `on_expiry` decides (default: abort, the arm braked).
    pub lifetime_s: f64,
}

/// A stamped set of obstacles from outside the run, on [`service::OBSTACLE_INPUT`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::v2::ObstacleInput")]
#[repr(C)]
pub struct ObstacleInput {
    /// The publisher's own count; for its logs and for the record.
    pub seq: u64,
    /// When the obstacles were where the set says (`CLOCK_MONOTONIC` ns of this machine).
    pub stamp_ns: u64,
    pub count: u32,
    pub _pad: u32,
    pub obstacles: [InputObstacle; MAX_OBSTACLES],
}

/// Room for `summary.json` in a [`RunSummary`]; a summary is about 1.5 kB.
pub const SUMMARY_BYTES: usize = 16 * 1024;

/// `summary.json` of a run that is over, as UTF-8 JSON.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::RunSummary")]
#[repr(C)]
pub struct RunSummary {
    /// Bytes of `json` used.
    pub len: u32,
    pub _pad: u32,
    pub json: [u8; SUMMARY_BYTES],
}

impl RunSummary {
    /// The summary of `json`; `None` if it does not fit.
    pub fn of(json: &str) -> Option<RunSummary> {
        let bytes = json.as_bytes();
        let mut s = RunSummary::default();
        s.json.get_mut(..bytes.len())?.copy_from_slice(bytes);
        s.len = bytes.len() as u32;
        Some(s)
    }

    /// The JSON text; `None` for a length or bytes that are not a summary's.
    pub fn text(&self) -> Option<&str> {
        core::str::from_utf8(self.json.get(..self.len as usize)?).ok()
    }
}

wire_code! {
    /// `RunCommand::command`.
    CommandKind {
        /// Driver: begin cycling (or leave a safe stop).
        Start = 1,
        /// Controller: stop tracking and brake the arm to rest.
        Abort = 2,
        /// Everyone: shut down.
        Stop = 3,
    }
}

wire_code! {
    /// `RunCommand::reason`.
    Reason {
        None = 0,
        /// c > r.
        TooManyConstraints = 1,
        /// A signal (Ctrl-C, SIGTERM, SIGHUP) or the user asked.
        User = 2,
        /// A peer died, stopped answering or published a bad sample.
        PeerFault = 3,
        /// The scenario ended.
        Completed = 4,
    }
}

/// What a driver learns of its run from the start command: how many missing torques it
/// bridges, and the period it cycles at. Every command carries them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunTerms {
    /// Cycles, at most [`contract::MAX_MISSED_LIMIT`].
    pub max_missed: u32,
    /// Within [`contract::MIN_PERIOD_NS`, `contract::MAX_PERIOD_NS`].
    pub period_ns: u64,
}

impl RunTerms {
    /// The terms of a run of `period_s` seconds, to the nearest ns.
    pub fn new(max_missed: u32, period_s: f64) -> RunTerms {
        RunTerms { max_missed, period_ns: (period_s * 1e9).round() as u64 }
    }

    /// The period, s: exactly the scenario's `period_s` for any whole number of
    /// microseconds.
    pub fn period_s(&self) -> f64 {
        self.period_ns as f64 / 1e9
    }
}

/// A command of the supervisor. A start command carries the run's terms ([`RunTerms`]),
/// so every driver, spawned or external, learns them from the contract; its type name
/// says `v3` since the period came, so a driver built for an older layout is refused.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::v3::RunCommand")]
#[repr(C)]
pub struct RunCommand {
    pub seq: u64,
    /// Monotonic ns.
    pub issued_ns: u64,
    pub command: u32,
    pub reason: u32,
    /// The run's miss tolerance, cycles (at most [`contract::MAX_MISSED_LIMIT`]): a
    /// driver holds the last good torque for up to this many cycles, then makes a safe
    /// stop. Set in every command; a driver takes it from the start command.
    pub max_missed: u32,
    pub _pad: u32,
    /// The run's period, ns: a driver cycles on deadlines this far apart, and a state's
    /// `sim_time_s` is `seq` periods. Set in every command; a driver takes it from the
    /// start command, and one run keeps one period.
    pub period_ns: u64,
}

impl RunCommand {
    /// A command of `kind` for `reason`, in a run of `terms`.
    pub fn new(seq: u64, issued_ns: u64, kind: CommandKind, reason: Reason, terms: RunTerms) -> RunCommand {
        let RunTerms { max_missed, period_ns } = terms;
        RunCommand {
            seq,
            issued_ns,
            command: kind.wire(),
            reason: reason.wire(),
            max_missed,
            _pad: 0,
            period_ns,
        }
    }

    /// The typed command; `None` for a value the contract does not know.
    pub fn kind(&self) -> Option<CommandKind> {
        CommandKind::from_wire(self.command)
    }
}

wire_bits! {
    /// `ControllerStatus::faults` bits.
    controller_fault {
        STATE_NOT_FINITE = 0,
        STATE_STALE = 1,
        NO_OBSTACLES = 2,
        /// No heartbeat from the supervisor: the controller stopped commanding.
        SUPERVISOR_TIMEOUT = 3,
        /// A state failed validation (seq, stamps, codes, link count): not acted on.
        STATE_INVALID = 4,
    }
}

/// Published by the controller after each torque, and once with `ready = 1` when its
/// ports are up.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::ControllerStatus")]
#[repr(C)]
pub struct ControllerStatus {
    /// The state seq of the last torque.
    pub seq: u64,
    pub compute_ns: u64,
    /// c, active constraints.
    pub active: u32,
    /// Bits of [`controller_fault`].
    pub faults: u32,
    pub ready: u32,
    /// 1 once an abort command was taken.
    pub aborting: u32,
    /// Bits of [`rt_granted`].
    pub rt_granted: u32,
    pub _pad: u32,
}

/// The supervisor's keep-alive, published every [`contract::HEARTBEAT_PERIOD_NS`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::Heartbeat")]
#[repr(C)]
pub struct Heartbeat {
    /// Increases by one per heartbeat.
    pub seq: u64,
    /// Monotonic ns.
    pub issued_ns: u64,
}

macro_rules! zeroed_default {
    ($($t:ty),*) => {$(
        impl Default for $t {
            /// All zero: every field of these types is plain data.
            fn default() -> Self {
                // SAFETY: the type is repr(C) and made only of integers, floats and
                // arrays of them, for which all-zero bits are a valid value.
                unsafe { core::mem::zeroed() }
            }
        }
    )*};
}
zeroed_default!(
    JointState,
    JointTorque,
    ObstacleSample,
    ObstacleSet,
    RunCommand,
    ControllerStatus,
    Heartbeat,
    InputObstacle,
    ObstacleInput,
    RunSummary
);

#[cfg(test)]
mod tests;
