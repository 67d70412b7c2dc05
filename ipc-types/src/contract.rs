//! The contract's timing: every driver, controller and supervisor uses these numbers.

/// The period of every shipped scenario, ns (1 kHz), and of the runs `check-driver`
/// and `doctor` make; a run's own comes in its start command ([`crate::RunTerms`]).
pub const PERIOD_NS: u64 = 1_000_000;
/// The run's miss tolerance when neither `--max-missed` nor the scenario's
/// `[safety] max_missed_cycles` gives one: the cycles a driver bridges a missing or
/// rejected torque with the last good one before it makes a safe stop. libfranka's
/// 1 kHz torque interface stops after 20 lost packets; README, "The miss tolerance",
/// gives the measurements behind this choice.
pub const DEFAULT_MAX_MISSED: u32 = 20;
/// The loosest tolerance a run may declare: 100 cycles is the heartbeat timeout, past
/// which a driver stops anyway.
pub const MAX_MISSED_LIMIT: u32 = 100;
/// The supervisor publishes a heartbeat at least this often (100 Hz; the contract
/// asks for 50 Hz or faster).
pub const HEARTBEAT_PERIOD_NS: u64 = 10_000_000;
/// A driver that hears no heartbeat for this long makes a safe stop and holds it;
/// the controller stops commanding. In realtime; lockstep waits longer
/// ([`LOCKSTEP_HEARTBEAT_TIMEOUT_NS`]).
pub const HEARTBEAT_TIMEOUT_NS: u64 = 100_000_000;
/// A run whose joint states make no progress for this long (wall time) ends.
pub const NO_PROGRESS_NS: u64 = 2_000_000_000;
/// The heartbeat timeout in lockstep. There a silent supervisor lets the arm move no
/// further than the obstacle sets it published ahead (the controller waits for the
/// set of each cycle), and a braking arm only brakes: the rule need not guard a
/// moving arm, only tell a gone supervisor from one the host kept off the cores for
/// a while. It waits as long as the stack waits for a peer that makes no progress,
/// so that a loaded host cannot change a lockstep run's result.
pub const LOCKSTEP_HEARTBEAT_TIMEOUT_NS: u64 = NO_PROGRESS_NS;

/// How long a lockstep driver waits for the torque of the state it published before
/// it counts the torque as missing (and stops the arm). The arm does not move while
/// it waits, so this only has to tell a gone controller from one the host kept off
/// the cores; a shorter wait (it was 250 ms) let a loaded host change a lockstep
/// run's rows. Half the no-progress limit: the driver publishes no state while it
/// waits, and its safe stop must reach the supervisor before that limit takes the
/// driver itself for hung.
pub const LOCKSTEP_TORQUE_TIMEOUT_NS: u64 = NO_PROGRESS_NS / 2;

/// The heartbeat timeout of a run in lockstep or in realtime.
pub const fn heartbeat_timeout_ns(lockstep: bool) -> u64 {
    if lockstep {
        LOCKSTEP_HEARTBEAT_TIMEOUT_NS
    } else {
        HEARTBEAT_TIMEOUT_NS
    }
}
/// A braking arm is at rest once every joint is slower than this, rad/s...
pub const AT_REST_RAD_S: f64 = 1e-3;
/// ...or once it has braked this long (sim time), s.
pub const MAX_BRAKING_S: f64 = 10.0;
/// The shortest and the longest period a run may have (a scenario's `period_s` is
/// held to the same bounds).
pub const MIN_PERIOD_NS: u64 = 100_000;
pub const MAX_PERIOD_NS: u64 = 10_000_000;
/// Largest magnitude of a joint angle (rad), rate (rad/s) or torque (N m) on the
/// wire: a value beyond it is no arm's, and would overflow what is derived from it.
pub const MAX_JOINT_ABS: f64 = 1e9;
