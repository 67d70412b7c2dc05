//! The stack's wire types and service names: the whole driver contract's vocabulary
//! (SPEC section 8).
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

/// The stack's services, relative to a run's prefix (see [`service_name`]).
pub mod service {
    /// `JointState`, driver -> controller and supervisor. Event of the same name: the
    /// driver notifies it after each state.
    pub const JOINT_STATE: &str = "joint_state";
    /// `JointTorque`, controller -> driver. Event of the same name.
    pub const JOINT_TORQUE: &str = "joint_torque";
    /// `ObstacleSet`, supervisor -> controller.
    pub const OBSTACLES: &str = "obstacles";
    /// `RunCommand`, supervisor -> driver and controller.
    pub const COMMAND: &str = "command";
    /// `ControllerStatus`, controller -> supervisor.
    pub const CONTROLLER_STATUS: &str = "controller_status";
    /// Event the controller sleeps on: the driver notifies it after a state, the
    /// supervisor after obstacles or a command.
    pub const CONTROLLER_WAKE: &str = "controller_wake";
    /// Event the driver sleeps on: the controller notifies it after a torque, the
    /// supervisor after a command.
    pub const DRIVER_WAKE: &str = "driver_wake";
}

/// `<run>/<service>`: every run's services live under its own prefix, so runs never
/// meet.
pub fn service_name(run: &str, service: &str) -> String {
    format!("ccs/{run}/{service}")
}

/// `JointState::status`: what the driver is doing.
pub mod driver_status {
    /// Ports are up; waiting for the start command. `q` holds the initial angles.
    pub const READY: u32 = 0;
    /// Cycling and applying the controller's torques.
    pub const RUNNING: u32 = 1;
    /// A torque was missing or rejected; the last good one is held for a few cycles.
    pub const HOLDING: u32 = 2;
    /// Safe stop: zero drive torque, joints braked by damping, until a restart.
    pub const SAFE_STOP: u32 = 3;
    /// Shutting down on the stop command; this is the last state.
    pub const STOPPED: u32 = 4;
}

/// `JointState::faults` bits, sticky for the run.
pub mod driver_fault {
    pub const DEADLINE_MISS: u32 = 1 << 0;
    pub const TORQUE_NOT_FINITE: u32 = 1 << 1;
    pub const TORQUE_OVER_LIMIT: u32 = 1 << 2;
    /// No torque for more than the hold time: the controller is gone or hung.
    pub const CONTROLLER_TIMEOUT: u32 = 1 << 3;
    /// The torque named a different arm (link count).
    pub const TORQUE_MALFORMED: u32 = 1 << 4;
}

/// Real-time settings a process asked for and was granted (`*_granted` fields).
pub mod rt_granted {
    pub const PINNED: u32 = 1 << 0;
    pub const SCHED_FIFO: u32 = 1 << 1;
    pub const MLOCKALL: u32 = 1 << 2;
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

/// `ObstacleSample::kind`.
pub mod obstacle_kind {
    /// A disk: `position` is its centre, `radius` its radius, `soi` its SOI radius.
    pub const DISK: u32 = 0;
    /// An axis-aligned box from `position` (lower-left) to `position + size` (sides may
    /// be infinite); `soi` is its boundary-layer thickness; `radius` is 0.
    pub const BOX: u32 = 1;
}

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::ObstacleSample")]
#[repr(C)]
pub struct ObstacleSample {
    pub kind: u32,
    pub _pad: u32,
    pub position: [f64; 2],
    pub velocity: [f64; 2],
    pub size: [f64; 2],
    pub radius: f64,
    pub soi: f64,
    pub tip_exempt: f64,
}

/// Every obstacle as it is at `sim_time_s`, the time of cycle `seq`.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::ObstacleSet")]
#[repr(C)]
pub struct ObstacleSet {
    /// The cycle this set is for.
    pub seq: u64,
    pub sim_time_s: f64,
    pub count: u32,
    pub _pad: u32,
    pub obstacles: [ObstacleSample; MAX_OBSTACLES],
}

/// `RunCommand::command`.
pub mod command {
    /// Driver: begin cycling.
    pub const START: u32 = 1;
    /// Controller: stop tracking and brake the arm to rest.
    pub const ABORT: u32 = 2;
    /// Everyone: shut down.
    pub const STOP: u32 = 3;
}

/// `RunCommand::reason`.
pub mod reason {
    pub const NONE: u32 = 0;
    /// c > r.
    pub const TOO_MANY_CONSTRAINTS: u32 = 1;
    /// Ctrl-C or the user asked.
    pub const USER: u32 = 2;
    /// A peer died or stopped answering.
    pub const PEER_FAULT: u32 = 3;
    /// The scenario ended.
    pub const COMPLETED: u32 = 4;
}

#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("ccs::RunCommand")]
#[repr(C)]
pub struct RunCommand {
    pub seq: u64,
    /// Monotonic ns.
    pub issued_ns: u64,
    pub command: u32,
    pub reason: u32,
}

/// `ControllerStatus::faults` bits.
pub mod controller_fault {
    pub const STATE_NOT_FINITE: u32 = 1 << 0;
    pub const STATE_STALE: u32 = 1 << 1;
    pub const NO_OBSTACLES: u32 = 1 << 2;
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
zeroed_default!(JointState, JointTorque, ObstacleSample, ObstacleSet, RunCommand, ControllerStatus);

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, size_of};

    /// The layouts a foreign driver mirrors: fixed sizes, 8-byte alignment, no hidden
    /// padding (every size is the sum of its fields).
    #[test]
    fn layouts_are_fixed_and_unpadded() {
        assert_eq!(size_of::<JointState>(), 8 * 4 + 8 * MAX_JOINTS * 3 + 8 * 4 + 4 * 4);
        assert_eq!(size_of::<JointTorque>(), 8 * 3 + 8 * MAX_JOINTS + 4 * 2);
        assert_eq!(size_of::<ObstacleSample>(), 4 * 2 + 8 * 6 + 8 * 3);
        assert_eq!(size_of::<ObstacleSet>(), 8 * 2 + 4 * 2 + MAX_OBSTACLES * size_of::<ObstacleSample>());
        assert_eq!(size_of::<RunCommand>(), 8 * 2 + 4 * 2);
        assert_eq!(size_of::<ControllerStatus>(), 8 * 2 + 4 * 6);
        for a in [
            align_of::<JointState>(),
            align_of::<JointTorque>(),
            align_of::<ObstacleSet>(),
            align_of::<RunCommand>(),
            align_of::<ControllerStatus>(),
        ] {
            assert_eq!(a, 8);
        }
    }

    #[test]
    fn service_names_carry_the_run() {
        assert_eq!(service_name("r42", service::JOINT_STATE), "ccs/r42/joint_state");
    }
}
