"""The stack's wire contract for Python: names, codes, bits, timing, topics and layouts.

GENERATED from the Rust crate `ipc-types` by
    cargo run -p ipc-types --bin write-ccs-wire
Do not edit: ipc-types/tests/python_mirror.rs fails when this file is not what that
command writes, and checks every layout below with ctypes against the Rust one. What each
item means is documented on its Rust original (ipc-types/src) and in docs/driver-guide.md.
Standard library only: importable without iceoryx2.
"""

import ctypes
import enum
import json
import sys
from typing import NamedTuple

# Capacities of the fixed-size fields.
MAX_JOINTS = 8
MAX_OBSTACLES = 8
SPACE_DIM = 3
SUMMARY_BYTES = 16_384
LIMITS = {"MAX_JOINTS": MAX_JOINTS, "MAX_OBSTACLES": MAX_OBSTACLES, "SPACE_DIM": SPACE_DIM, "SUMMARY_BYTES": SUMMARY_BYTES}

# The contract's timing (ipc_types::contract).
PERIOD_NS = 1_000_000
MIN_PERIOD_NS = 100_000
MAX_PERIOD_NS = 10_000_000
DEFAULT_MAX_MISSED = 20
MAX_MISSED_LIMIT = 100
HEARTBEAT_PERIOD_NS = 10_000_000
HEARTBEAT_TIMEOUT_NS = 100_000_000
NO_PROGRESS_NS = 2_000_000_000
LOCKSTEP_HEARTBEAT_TIMEOUT_NS = 2_000_000_000
LOCKSTEP_TORQUE_TIMEOUT_NS = 1_000_000_000
AT_REST_RAD_S = 0.001
MAX_BRAKING_S = 10.0
MAX_JOINT_ABS = 1e9
CONTRACT = {
    "PERIOD_NS": PERIOD_NS,
    "MIN_PERIOD_NS": MIN_PERIOD_NS,
    "MAX_PERIOD_NS": MAX_PERIOD_NS,
    "DEFAULT_MAX_MISSED": DEFAULT_MAX_MISSED,
    "MAX_MISSED_LIMIT": MAX_MISSED_LIMIT,
    "HEARTBEAT_PERIOD_NS": HEARTBEAT_PERIOD_NS,
    "HEARTBEAT_TIMEOUT_NS": HEARTBEAT_TIMEOUT_NS,
    "NO_PROGRESS_NS": NO_PROGRESS_NS,
    "LOCKSTEP_HEARTBEAT_TIMEOUT_NS": LOCKSTEP_HEARTBEAT_TIMEOUT_NS,
    "LOCKSTEP_TORQUE_TIMEOUT_NS": LOCKSTEP_TORQUE_TIMEOUT_NS,
    "AT_REST_RAD_S": AT_REST_RAD_S,
    "MAX_BRAKING_S": MAX_BRAKING_S,
    "MAX_JOINT_ABS": MAX_JOINT_ABS,
}

# The services of a run, relative to its prefix: "ccs/<run>/<name>" (ipc_types::service).
JOINT_STATE = "joint_state"
JOINT_TORQUE = "joint_torque"
OBSTACLES = "obstacles"
COMMAND = "command"
CONTROLLER_STATUS = "controller_status"
HEARTBEAT = "heartbeat"
OBSTACLE_INPUT = "obstacle_input"
SUMMARY = "summary"
CONTROLLER_WAKE = "controller_wake"
DRIVER_WAKE = "driver_wake"
SERVICES = {
    "JOINT_STATE": JOINT_STATE,
    "JOINT_TORQUE": JOINT_TORQUE,
    "OBSTACLES": OBSTACLES,
    "COMMAND": COMMAND,
    "CONTROLLER_STATUS": CONTROLLER_STATUS,
    "HEARTBEAT": HEARTBEAT,
    "OBSTACLE_INPUT": OBSTACLE_INPUT,
    "SUMMARY": SUMMARY,
    "CONTROLLER_WAKE": CONTROLLER_WAKE,
    "DRIVER_WAKE": DRIVER_WAKE,
}


class Topic(NamedTuple):
    """A publish-subscribe service and its QoS (ipc_types::Topic): a subscriber keeps at most
    `buffer` samples, one recording every sample keeps `buffer`, the cycle's own reader `depth`."""
    name: str
    payload: str
    buffer: int
    depth: int
    history: int
    publishers: int
    subscribers: int
    nodes: int


class Event(NamedTuple):
    """An event service and its QoS (ipc_types::Event)."""
    name: str
    notifiers: int
    listeners: int
    nodes: int


TOPICS = {
    JOINT_STATE: Topic(JOINT_STATE, "JointState", buffer=4096, depth=1, history=0, publishers=1, subscribers=8, nodes=16),
    JOINT_TORQUE: Topic(JOINT_TORQUE, "JointTorque", buffer=4096, depth=4, history=0, publishers=2, subscribers=8, nodes=16),
    OBSTACLES: Topic(OBSTACLES, "ObstacleSet", buffer=256, depth=256, history=0, publishers=1, subscribers=8, nodes=16),
    COMMAND: Topic(COMMAND, "RunCommand", buffer=8, depth=8, history=0, publishers=1, subscribers=8, nodes=16),
    CONTROLLER_STATUS: Topic(CONTROLLER_STATUS, "ControllerStatus", buffer=4096, depth=4096, history=0, publishers=2, subscribers=8, nodes=16),
    HEARTBEAT: Topic(HEARTBEAT, "Heartbeat", buffer=4, depth=4, history=0, publishers=1, subscribers=8, nodes=16),
    OBSTACLE_INPUT: Topic(OBSTACLE_INPUT, "ObstacleInput", buffer=64, depth=64, history=0, publishers=4, subscribers=8, nodes=16),
    SUMMARY: Topic(SUMMARY, "RunSummary", buffer=2, depth=2, history=0, publishers=1, subscribers=8, nodes=16),
}
EVENTS = {
    CONTROLLER_WAKE: Event(CONTROLLER_WAKE, notifiers=8, listeners=4, nodes=16),
    DRIVER_WAKE: Event(DRIVER_WAKE, notifiers=8, listeners=4, nodes=16),
}


def topic_qos(name: str) -> Topic:
    """The topic `name` of the contract; KeyError for any other name."""
    if name not in TOPICS:
        raise KeyError(f"{name!r} is not a topic of the contract")
    return TOPICS[name]


def service_name(run: str, name: str) -> str:
    return f"ccs/{run}/{name}"


def domain_prefix(run: str) -> str:
    return f"ccs{run}_"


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


class ObstacleKind(enum.IntEnum):
    """ObstacleSample.kind and InputObstacle.kind (ipc_types::ObstacleKind)."""
    Disk = 0
    Box = 1


CODES = [DriverStatus, CommandKind, Reason, ObstacleKind]
# The members a driver sets or tests, by their SCREAMING names too (READY, SAFE_STOP, START,
# DISK, ...); a reason is read through Reason.
READY = DriverStatus.Ready
RUNNING = DriverStatus.Running
HOLDING = DriverStatus.Holding
SAFE_STOP = DriverStatus.SafeStop
STOPPED = DriverStatus.Stopped
START = CommandKind.Start
ABORT = CommandKind.Abort
STOP = CommandKind.Stop
DISK = ObstacleKind.Disk
BOX = ObstacleKind.Box


def code_name(member) -> str:
    """The member's name as Rust spells it (`None` is a Python keyword)."""
    return member.name.rstrip("_")


def from_wire(code, value):
    """The member of `code` for a wire value, None for a value the contract does not know."""
    try:
        return code(value)
    except ValueError:
        return None


# JointState.faults, sticky for the run (ipc_types::driver_fault).
DRIVER_FAULT = {
    "DEADLINE_MISS": 1 << 0,
    "TORQUE_NOT_FINITE": 1 << 1,
    "TORQUE_OVER_LIMIT": 1 << 2,
    "CONTROLLER_TIMEOUT": 1 << 3,
    "TORQUE_MALFORMED": 1 << 4,
    "SUPERVISOR_TIMEOUT": 1 << 5,
    "DYNAMICS": 1 << 6,
}

# ControllerStatus.faults (ipc_types::controller_fault).
CONTROLLER_FAULT = {
    "STATE_NOT_FINITE": 1 << 0,
    "STATE_STALE": 1 << 1,
    "NO_OBSTACLES": 1 << 2,
    "SUPERVISOR_TIMEOUT": 1 << 3,
    "STATE_INVALID": 1 << 4,
}

# *_granted: the real-time settings a process was granted (ipc_types::rt_granted).
RT_GRANTED = {
    "PINNED": 1 << 0,
    "SCHED_FIFO": 1 << 1,
    "MLOCKALL": 1 << 2,
}
BITS = {"driver_fault": DRIVER_FAULT, "controller_fault": CONTROLLER_FAULT, "rt_granted": RT_GRANTED}
# The driver's own bits by name, as a driver sets them.
DEADLINE_MISS = DRIVER_FAULT["DEADLINE_MISS"]
TORQUE_NOT_FINITE = DRIVER_FAULT["TORQUE_NOT_FINITE"]
TORQUE_OVER_LIMIT = DRIVER_FAULT["TORQUE_OVER_LIMIT"]
CONTROLLER_TIMEOUT = DRIVER_FAULT["CONTROLLER_TIMEOUT"]
TORQUE_MALFORMED = DRIVER_FAULT["TORQUE_MALFORMED"]
SUPERVISOR_TIMEOUT = DRIVER_FAULT["SUPERVISOR_TIMEOUT"]
DYNAMICS = DRIVER_FAULT["DYNAMICS"]


class JointState(ctypes.Structure):
    """The arm's state at the start of cycle seq, published by the driver at t_k."""
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("sim_time_s", ctypes.c_double),
        ("published_ns", ctypes.c_uint64),
        ("due_ns", ctypes.c_uint64),
        ("q", ctypes.c_double * MAX_JOINTS),
        ("qd", ctypes.c_double * MAX_JOINTS),
        ("tau_applied", ctypes.c_double * MAX_JOINTS),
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
    """The controller's answer to the state of the same seq."""
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("received_ns", ctypes.c_uint64),
        ("published_ns", ctypes.c_uint64),
        ("tau", ctypes.c_double * MAX_JOINTS),
        ("links", ctypes.c_uint32),
        ("braking", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::JointTorque"


class ObstacleSample(ctypes.Structure):
    """One obstacle of a set (kind: ObstacleKind)."""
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
    """The obstacles of one cycle, published by the supervisor."""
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
    """One obstacle seen from outside: id (declared by the scenario's [obstacle_input]), kind, position at the stamp, velocity, shape, SOI and lifetime."""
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
    """A command of the supervisor; a start carries the run's terms: max_missed, period_ns."""
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("issued_ns", ctypes.c_uint64),
        ("command", ctypes.c_uint32),
        ("reason", ctypes.c_uint32),
        ("max_missed", ctypes.c_uint32),
        ("_pad", ctypes.c_uint32),
        ("period_ns", ctypes.c_uint64),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::v3::RunCommand"


class ControllerStatus(ctypes.Structure):
    """Published by the controller after each torque, and once ready."""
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


STRUCTS = [JointState, JointTorque, ObstacleSample, ObstacleSet, InputObstacle, ObstacleInput, RunSummary, RunCommand, ControllerStatus, Heartbeat]


def layout() -> dict:
    """This module as data, for ipc-types/tests/python_mirror.rs: every wire type's size,
    alignment and field offsets as ctypes computes them, and every other value above."""
    return {
        "types": {
            t.type_name(): {
                "size": ctypes.sizeof(t),
                "align": ctypes.alignment(t),
                "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
            }
            for t in STRUCTS
        },
        "codes": {c.__name__: {code_name(m): int(m) for m in c} for c in CODES},
        "bits": BITS,
        "contract": CONTRACT,
        "limits": LIMITS,
        "services": SERVICES,
        "topics": {name: t._asdict() for name, t in TOPICS.items()},
        "events": {name: e._asdict() for name, e in EVENTS.items()},
    }


if __name__ == "__main__":
    if sys.argv[1:] == ["--layout"]:
        print(json.dumps(layout(), indent=1, sort_keys=True))
    else:
        sys.exit("usage: ccs_wire.py --layout")
