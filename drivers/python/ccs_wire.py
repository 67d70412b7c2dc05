"""The stack's wire types and service names, mirrored with ctypes.

Mirrors the Rust crate `ipc-types` field by field. A Rust test
(`ipc-types/tests/python_layout.rs`) runs `python3 ccs_wire.py --layout` and compares
every size, alignment and field offset, every code, fault bit, timing constant and QoS
with the Rust values, so drift fails CI.
Standard library only: importable without iceoryx2.
"""

import ctypes
import enum
import json
import sys

MAX_JOINTS = 8
MAX_OBSTACLES = 8
# x, y, z of every obstacle field; a planar run sets z = 0.
SPACE_DIM = 3
# Room for summary.json in a RunSummary.
SUMMARY_BYTES = 16 * 1024

# Service names, relative to a run: "ccs/<run>/<name>" (ipc_types::service).
JOINT_STATE = "joint_state"
JOINT_TORQUE = "joint_torque"
OBSTACLES = "obstacles"
COMMAND = "command"
CONTROLLER_STATUS = "controller_status"
CONTROLLER_WAKE = "controller_wake"
DRIVER_WAKE = "driver_wake"
HEARTBEAT = "heartbeat"
OBSTACLE_INPUT = "obstacle_input"
SUMMARY = "summary"
SERVICES = {
    "JOINT_STATE": JOINT_STATE,
    "JOINT_TORQUE": JOINT_TORQUE,
    "OBSTACLES": OBSTACLES,
    "COMMAND": COMMAND,
    "CONTROLLER_STATUS": CONTROLLER_STATUS,
    "CONTROLLER_WAKE": CONTROLLER_WAKE,
    "DRIVER_WAKE": DRIVER_WAKE,
    "HEARTBEAT": HEARTBEAT,
    "OBSTACLE_INPUT": OBSTACLE_INPUT,
    "SUMMARY": SUMMARY,
}
# The publish-subscribe services (the others, and joint_state and joint_torque too, are
# also event services of the same name).
TOPICS = [JOINT_STATE, JOINT_TORQUE, OBSTACLES, COMMAND, CONTROLLER_STATUS, HEARTBEAT, OBSTACLE_INPUT, SUMMARY]

# The contract's timing (ipc_types::contract).
PERIOD_NS = 1_000_000
# The run's miss tolerance when it declares none, and the loosest it may declare; a
# driver takes the run's own from the start command (RunCommand.max_missed).
DEFAULT_MAX_MISSED = 20
MAX_MISSED_LIMIT = 100
HEARTBEAT_PERIOD_NS = 10_000_000
HEARTBEAT_TIMEOUT_NS = 100_000_000
NO_PROGRESS_NS = 2_000_000_000
# In lockstep the arm moves no further than the obstacle sets the supervisor published
# ahead while it is silent: the heartbeat rule waits as long as for a stuck peer.
LOCKSTEP_HEARTBEAT_TIMEOUT_NS = NO_PROGRESS_NS
# In lockstep a torque may take this long before it counts as missing; a missing one is
# then a safe stop at once (not bridged: that would make the rows depend on the host).
# Half of NO_PROGRESS_NS, so the stop is seen before the driver is taken for hung.
LOCKSTEP_TORQUE_TIMEOUT_NS = NO_PROGRESS_NS // 2
# A braking arm is at rest once every joint is slower than this, rad/s, or once it has
# braked MAX_BRAKING_S (sim time).
AT_REST_RAD_S = 1e-3
MAX_BRAKING_S = 10.0
CONTRACT = {
    "PERIOD_NS": PERIOD_NS,
    "DEFAULT_MAX_MISSED": DEFAULT_MAX_MISSED,
    "MAX_MISSED_LIMIT": MAX_MISSED_LIMIT,
    "HEARTBEAT_PERIOD_NS": HEARTBEAT_PERIOD_NS,
    "HEARTBEAT_TIMEOUT_NS": HEARTBEAT_TIMEOUT_NS,
    "NO_PROGRESS_NS": NO_PROGRESS_NS,
    "LOCKSTEP_HEARTBEAT_TIMEOUT_NS": LOCKSTEP_HEARTBEAT_TIMEOUT_NS,
    "LOCKSTEP_TORQUE_TIMEOUT_NS": LOCKSTEP_TORQUE_TIMEOUT_NS,
    "AT_REST_RAD_S": AT_REST_RAD_S,
    "MAX_BRAKING_S": MAX_BRAKING_S,
}

# Service QoS, as ipc_types::qos sets it (openers must not ask for more).
RECORD_BUFFER = 4096
OBSTACLE_BUFFER = 256
COMMAND_BUFFER = 8
HEARTBEAT_BUFFER = 4
# Obstacle input: what the supervisor may find waiting, and how many may publish.
INPUT_BUFFER = 64
INPUT_PUBLISHERS = 4
# A run publishes one summary.
SUMMARY_BUFFER = 2
EVENT_MAX_NOTIFIERS = 8
EVENT_MAX_LISTENERS = 4
EVENT_MAX_NODES = 16


def topic_qos(name: str) -> dict:
    """The QoS of a topic, as ipc_types::qos::topic gives it. One publisher on what a
    single owner writes: a second driver on a run is refused by iceoryx2 itself."""
    single = {JOINT_STATE: RECORD_BUFFER, OBSTACLES: OBSTACLE_BUFFER, COMMAND: COMMAND_BUFFER,
              HEARTBEAT: HEARTBEAT_BUFFER, SUMMARY: SUMMARY_BUFFER}
    if name in single:
        return {"max_buffer": single[name], "max_publishers": 1, "max_subscribers": 8, "max_nodes": 16}
    if name == OBSTACLE_INPUT:
        return {"max_buffer": INPUT_BUFFER, "max_publishers": INPUT_PUBLISHERS, "max_subscribers": 8,
                "max_nodes": 16}
    if name in (JOINT_TORQUE, CONTROLLER_STATUS):
        # A restarted controller may overlap its predecessor for a moment.
        return {"max_buffer": RECORD_BUFFER, "max_publishers": 2, "max_subscribers": 8, "max_nodes": 16}
    raise KeyError(f"{name!r} is not a topic of the contract")


class DriverStatus(enum.IntEnum):
    """JointState.status (ipc_types::DriverStatus)."""
    Ready = 0
    Running = 1
    Holding = 2
    SafeStop = 3
    Stopped = 4


class CommandKind(enum.IntEnum):
    """RunCommand.command (ipc_types::CommandKind)."""
    Start = 1
    Abort = 2
    Stop = 3


class Reason(enum.IntEnum):
    """RunCommand.reason (ipc_types::Reason)."""
    None_ = 0
    TooManyConstraints = 1
    User = 2
    PeerFault = 3
    Completed = 4


CODES = [DriverStatus, CommandKind, Reason]


def code_name(member) -> str:
    """The member's name as Rust spells it (`None` is a Python keyword)."""
    return member.name.rstrip("_")


def from_wire(code, value):
    """The member of `code` for a wire value, None for a value the contract does not know."""
    try:
        return code(value)
    except ValueError:
        return None


# JointState.status
READY, RUNNING, HOLDING, SAFE_STOP, STOPPED = (
    DriverStatus.Ready, DriverStatus.Running, DriverStatus.Holding, DriverStatus.SafeStop, DriverStatus.Stopped)
# RunCommand.command
START, ABORT, STOP = CommandKind.Start, CommandKind.Abort, CommandKind.Stop

# JointState.faults bits, sticky for the run (ipc_types::driver_fault).
DEADLINE_MISS = 1 << 0
TORQUE_NOT_FINITE = 1 << 1
TORQUE_OVER_LIMIT = 1 << 2
CONTROLLER_TIMEOUT = 1 << 3
TORQUE_MALFORMED = 1 << 4
SUPERVISOR_TIMEOUT = 1 << 5
DYNAMICS = 1 << 6
DRIVER_FAULT = {
    "DEADLINE_MISS": DEADLINE_MISS,
    "TORQUE_NOT_FINITE": TORQUE_NOT_FINITE,
    "TORQUE_OVER_LIMIT": TORQUE_OVER_LIMIT,
    "CONTROLLER_TIMEOUT": CONTROLLER_TIMEOUT,
    "TORQUE_MALFORMED": TORQUE_MALFORMED,
    "SUPERVISOR_TIMEOUT": SUPERVISOR_TIMEOUT,
    "DYNAMICS": DYNAMICS,
}
# ControllerStatus.faults bits (ipc_types::controller_fault).
CONTROLLER_FAULT = {
    "STATE_NOT_FINITE": 1 << 0,
    "STATE_STALE": 1 << 1,
    "NO_OBSTACLES": 1 << 2,
    "SUPERVISOR_TIMEOUT": 1 << 3,
    "STATE_INVALID": 1 << 4,
}
# ObstacleSample.kind and InputObstacle.kind (ipc_types::obstacle_kind).
DISK = 0
BOX = 1
OBSTACLE_KIND = {"DISK": DISK, "BOX": BOX}
# *_granted bits (ipc_types::rt_granted).
RT_GRANTED = {"PINNED": 1 << 0, "SCHED_FIFO": 1 << 1, "MLOCKALL": 1 << 2}
BITS = {"driver_fault": DRIVER_FAULT, "controller_fault": CONTROLLER_FAULT, "rt_granted": RT_GRANTED}


def service_name(run: str, name: str) -> str:
    return f"ccs/{run}/{name}"


def domain_prefix(run: str) -> str:
    return f"ccs{run}_"


Joints = ctypes.c_double * MAX_JOINTS


class JointState(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("sim_time_s", ctypes.c_double),
        ("published_ns", ctypes.c_uint64),
        ("due_ns", ctypes.c_uint64),
        ("q", Joints),
        ("qd", Joints),
        ("tau_applied", Joints),
        ("prev_rtt_ns", ctypes.c_uint64),
        ("prev_compute_ns", ctypes.c_uint64),
        ("wake_lateness_ns", ctypes.c_uint64),
        ("deadline_misses", ctypes.c_uint64),
        ("links", ctypes.c_uint32),
        ("status", ctypes.c_uint32),
        ("faults", ctypes.c_uint32),
        ("rt_granted", ctypes.c_uint32),
        ("overruns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::JointState"


class JointTorque(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("received_ns", ctypes.c_uint64),
        ("published_ns", ctypes.c_uint64),
        ("tau", Joints),
        ("links", ctypes.c_uint32),
        ("braking", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::JointTorque"


class ObstacleSample(ctypes.Structure):
    _fields_ = [
        ("kind", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("position", ctypes.c_double * SPACE_DIM),
        ("velocity", ctypes.c_double * SPACE_DIM),
        ("size", ctypes.c_double * SPACE_DIM),
        ("radius", ctypes.c_double),
        ("soi", ctypes.c_double),
        ("tip_exempt", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::v2::ObstacleSample"


class ObstacleSet(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("sim_time_s", ctypes.c_double),
        ("count", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("obstacles", ObstacleSample * MAX_OBSTACLES),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::v2::ObstacleSet"


class InputObstacle(ctypes.Structure):
    """One obstacle seen from outside: id (declared by the scenario's [obstacle_input]),
    kind (DISK or BOX), position at the stamp, velocity, shape, SOI and lifetime."""
    _fields_ = [
        ("id", ctypes.c_uint32),
        ("kind", ctypes.c_uint32),
        ("position", ctypes.c_double * SPACE_DIM),
        ("velocity", ctypes.c_double * SPACE_DIM),
        ("size", ctypes.c_double * SPACE_DIM),
        ("radius", ctypes.c_double),
        ("soi", ctypes.c_double),
        ("lifetime_s", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::v2::InputObstacle"


class ObstacleInput(ctypes.Structure):
    """A stamped set of obstacles (stamp: CLOCK_MONOTONIC ns of this machine)."""
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("count", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("obstacles", InputObstacle * MAX_OBSTACLES),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::v2::ObstacleInput"


class RunSummary(ctypes.Structure):
    """summary.json of a run that is over: the first `len` bytes of `json`, UTF-8."""
    _fields_ = [
        ("len", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("json", ctypes.c_uint8 * SUMMARY_BYTES),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::RunSummary"


class RunCommand(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("issued_ns", ctypes.c_uint64),
        ("command", ctypes.c_uint32),
        ("reason", ctypes.c_uint32),
        ("max_missed", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::v2::RunCommand"


class ControllerStatus(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("compute_ns", ctypes.c_uint64),
        ("active", ctypes.c_uint32),
        ("faults", ctypes.c_uint32),
        ("ready", ctypes.c_uint32),
        ("aborting", ctypes.c_uint32),
        ("rt_granted", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::ControllerStatus"


class Heartbeat(ctypes.Structure):
    """The supervisor's keep-alive, every HEARTBEAT_PERIOD_NS for the whole run."""
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("issued_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::Heartbeat"


ALL = [JointState, JointTorque, ObstacleSample, ObstacleSet, RunCommand, ControllerStatus, Heartbeat,
       InputObstacle, ObstacleInput, RunSummary]


def layout() -> dict:
    """Everything a Rust test compares with ipc-types: size, alignment and field offsets of
    every wire type (keyed by type name), every code, fault bit, timing constant and QoS."""
    return {
        "types": {
            t.type_name(): {
                "size": ctypes.sizeof(t),
                "align": ctypes.alignment(t),
                "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
            }
            for t in ALL
        },
        "codes": {c.__name__: {code_name(m): int(m) for m in c} for c in CODES},
        "bits": BITS,
        "contract": CONTRACT,
        "obstacle_kind": OBSTACLE_KIND,
        "limits": {"MAX_JOINTS": MAX_JOINTS, "MAX_OBSTACLES": MAX_OBSTACLES, "SPACE_DIM": SPACE_DIM, "SUMMARY_BYTES": SUMMARY_BYTES},
        "services": SERVICES,
        "qos": {
            "topics": {name: topic_qos(name) for name in TOPICS},
            "RECORD_BUFFER": RECORD_BUFFER,
            "OBSTACLE_BUFFER": OBSTACLE_BUFFER,
            "COMMAND_BUFFER": COMMAND_BUFFER,
            "HEARTBEAT_BUFFER": HEARTBEAT_BUFFER,
            "INPUT_BUFFER": INPUT_BUFFER,
            "INPUT_PUBLISHERS": INPUT_PUBLISHERS,
            "SUMMARY_BUFFER": SUMMARY_BUFFER,
            "EVENT_MAX_NOTIFIERS": EVENT_MAX_NOTIFIERS,
            "EVENT_MAX_LISTENERS": EVENT_MAX_LISTENERS,
            "EVENT_MAX_NODES": EVENT_MAX_NODES,
        },
    }


if __name__ == "__main__":
    if sys.argv[1:] == ["--layout"]:
        print(json.dumps(layout(), indent=1, sort_keys=True))
    else:
        sys.exit("usage: ccs_wire.py --layout")
