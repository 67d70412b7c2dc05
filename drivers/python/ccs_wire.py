"""The stack's wire types and service names, mirrored with ctypes.

Mirrors the Rust crate `ipc-types` field by field. A Rust test
(`ipc-types/tests/python_layout.rs`) runs `python3 ccs_wire.py --layout` and compares
every size, alignment and field offset with the Rust types, so drift fails CI.
Standard library only: importable without iceoryx2.
"""

import ctypes
import json
import sys

MAX_JOINTS = 8
MAX_OBSTACLES = 8

# Service names, relative to a run: "ccs/<run>/<name>".
JOINT_STATE = "joint_state"
JOINT_TORQUE = "joint_torque"
OBSTACLES = "obstacles"
COMMAND = "command"
CONTROLLER_STATUS = "controller_status"
CONTROLLER_WAKE = "controller_wake"
DRIVER_WAKE = "driver_wake"
HEARTBEAT = "heartbeat"

# Service QoS, as ipc_types::qos sets it (openers must not ask for more).
RECORD_BUFFER = 4096
OBSTACLE_BUFFER = 256
COMMAND_BUFFER = 8
HEARTBEAT_BUFFER = 4


def topic_qos(name: str) -> dict:
    """max_buffer and max_publishers of a topic, as ipc_types::qos::topic gives them."""
    single = {JOINT_STATE: RECORD_BUFFER, OBSTACLES: OBSTACLE_BUFFER, COMMAND: COMMAND_BUFFER,
              HEARTBEAT: HEARTBEAT_BUFFER}
    if name in single:
        return {"max_buffer": single[name], "max_publishers": 1, "max_subscribers": 8, "max_nodes": 16}
    return {"max_buffer": RECORD_BUFFER, "max_publishers": 2, "max_subscribers": 8, "max_nodes": 16}

# JointState.status
READY, RUNNING, HOLDING, SAFE_STOP, STOPPED = 0, 1, 2, 3, 4
# JointState.faults bits
DEADLINE_MISS = 1 << 0
TORQUE_NOT_FINITE = 1 << 1
TORQUE_OVER_LIMIT = 1 << 2
CONTROLLER_TIMEOUT = 1 << 3
TORQUE_MALFORMED = 1 << 4
# RunCommand.command
START, ABORT, STOP = 1, 2, 3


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
        ("position", ctypes.c_double * 2),
        ("velocity", ctypes.c_double * 2),
        ("size", ctypes.c_double * 2),
        ("radius", ctypes.c_double),
        ("soi", ctypes.c_double),
        ("tip_exempt", ctypes.c_double),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::ObstacleSample"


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
        return "ccs::ObstacleSet"


class RunCommand(ctypes.Structure):
    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("issued_ns", ctypes.c_uint64),
        ("command", ctypes.c_uint32),
        ("reason", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ccs::RunCommand"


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


ALL = [JointState, JointTorque, ObstacleSample, ObstacleSet, RunCommand, ControllerStatus]


def layout() -> dict:
    """Size, alignment and field offsets of every wire type, keyed by its type name."""
    return {
        t.type_name(): {
            "size": ctypes.sizeof(t),
            "align": ctypes.alignment(t),
            "fields": {name: getattr(t, name).offset for name, _ in t._fields_},
        }
        for t in ALL
    }


if __name__ == "__main__":
    if sys.argv[1:] == ["--layout"]:
        print(json.dumps(layout(), indent=1, sort_keys=True))
    else:
        sys.exit("usage: ccs_wire.py --layout")
