//! The contract as Python source: `drivers/python/ccs_wire.py` is what
//! [`python`] writes (`cargo run -p ipc-types --bin write-ccs-wire`), so a driver
//! in Python reads the same names, codes, bits, timing, topics and layouts as the Rust
//! peers, and `ipc-types/tests/python_mirror.rs` fails when the committed file is not
//! what this would write.
//!
//! Each wire type is described field by field, and the description is checked against
//! the type itself: every field must exist with the described Rust type (a compile
//! error otherwise), and the described fields must tile the struct from offset 0 to its
//! size with no gap (the `mirror_tiles_every_wire_type` test), so no field can be left
//! out or misplaced.

use crate::*;
use core::mem::{align_of, offset_of, size_of};
use iceoryx2::prelude::ZeroCopySend;

/// One field of a wire type, as ctypes declares it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FieldRow {
    pub name: &'static str,
    /// The ctypes expression of its type (`ctypes.c_double * MAX_JOINTS`).
    pub ctype: String,
    pub offset: usize,
    pub size: usize,
}

/// One wire type, as ctypes declares it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct StructRow {
    pub name: &'static str,
    /// Its iceoryx2 type name: both sides must give the same.
    pub type_name: &'static str,
    pub doc: &'static str,
    pub size: usize,
    pub align: usize,
    pub fields: Vec<FieldRow>,
}

/// The ctypes expression of a Rust field type. Arrays are sized by the contract's
/// named limits, so the Python reads `MAX_JOINTS` where Rust does.
macro_rules! ctype {
    (u8) => {
        "ctypes.c_uint8".to_string()
    };
    (u32) => {
        "ctypes.c_uint32".to_string()
    };
    (u64) => {
        "ctypes.c_uint64".to_string()
    };
    (f64) => {
        "ctypes.c_double".to_string()
    };
    ([$t:tt; $n:ident]) => {
        format!("{} * {}", ctype!($t), stringify!($n))
    };
    ($t:ident) => {
        stringify!($t).to_string()
    };
}

macro_rules! described {
    ($t:ident, $doc:expr, { $($f:ident: $ft:tt),* $(,)? }) => {{
        // The field exists and has the described type, or this does not compile.
        $(let _: fn(&$t) -> &$ft = |s| &s.$f;)*
        StructRow {
            name: stringify!($t),
            // SAFETY: only reads the name iceoryx2 identifies the type by.
            type_name: unsafe { <$t as ZeroCopySend>::type_name() },
            doc: $doc,
            size: size_of::<$t>(),
            align: align_of::<$t>(),
            fields: vec![$(FieldRow {
                name: stringify!($f),
                ctype: ctype!($ft),
                offset: offset_of!($t, $f),
                size: size_of::<$ft>(),
            }),*],
        }
    }};
}

/// Every wire type, in the order Python must declare them (a type before its users).
pub fn structs() -> Vec<StructRow> {
    vec![
        described!(JointState, "The arm's state at the start of cycle seq, published by the driver at t_k.", {
            seq: u64, sim_time_s: f64, published_ns: u64, due_ns: u64,
            q: [f64; MAX_JOINTS], qd: [f64; MAX_JOINTS], tau_applied: [f64; MAX_JOINTS],
            prev_rtt_ns: u64, prev_compute_ns: u64, wake_lateness_ns: u64, deadline_misses: u64,
            links: u32, status: u32, faults: u32, rt_granted: u32, overruns: u64,
        }),
        described!(JointTorque, "The controller's answer to the state of the same seq.", {
            seq: u64, received_ns: u64, published_ns: u64, tau: [f64; MAX_JOINTS], links: u32, braking: u32,
        }),
        described!(ObstacleSample, "One obstacle of a set (kind: ObstacleKind).", {
            kind: u32, _pad: u32, position: [f64; SPACE_DIM], velocity: [f64; SPACE_DIM], size: [f64; SPACE_DIM],
            radius: f64, soi: f64, tip_exempt: f64,
        }),
        described!(ObstacleSet, "The obstacles of one cycle, published by the supervisor.", {
            seq: u64, sim_time_s: f64, count: u32, _pad: u32, obstacles: [ObstacleSample; MAX_OBSTACLES],
        }),
        described!(InputObstacle, "One obstacle seen from outside: id (declared by the scenario's \
            [obstacle_input]), kind, position at the stamp, velocity, shape, SOI and lifetime.", {
            id: u32, kind: u32, position: [f64; SPACE_DIM], velocity: [f64; SPACE_DIM], size: [f64; SPACE_DIM],
            radius: f64, soi: f64, lifetime_s: f64,
        }),
        described!(ObstacleInput, "A stamped set of obstacles (stamp: CLOCK_MONOTONIC ns of this machine).", {
            seq: u64, stamp_ns: u64, count: u32, _pad: u32, obstacles: [InputObstacle; MAX_OBSTACLES],
        }),
        described!(RunSummary, "summary.json of a run that is over: the first `len` bytes of `json`, UTF-8.", {
            len: u32, _pad: u32, json: [u8; SUMMARY_BYTES],
        }),
        described!(RunCommand, "A command of the supervisor; a start carries the run's terms: max_missed, period_ns.", {
            seq: u64, issued_ns: u64, command: u32, reason: u32, max_missed: u32, _pad: u32, period_ns: u64,
        }),
        described!(ControllerStatus, "Published by the controller after each torque, and once ready.", {
            seq: u64, compute_ns: u64, active: u32, faults: u32, ready: u32, aborting: u32, rt_granted: u32,
            _pad: u32,
        }),
        described!(Heartbeat, "The supervisor's keep-alive, every HEARTBEAT_PERIOD_NS for the whole run.", {
            seq: u64, issued_ns: u64,
        }),
    ]
}

/// A number as Python writes it.
pub enum Number {
    Int(u64),
    Real(f64),
}

impl core::fmt::Display for Number {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Number::Int(n) if *n >= 10_000 => {
                // Grouped as the Rust source groups it: 1_000_000.
                let digits = n.to_string();
                let head = digits.len() % 3;
                let mut groups: Vec<&str> = Vec::new();
                if head > 0 {
                    groups.push(&digits[..head]);
                }
                groups.extend((head..digits.len()).step_by(3).map(|i| &digits[i..i + 3]));
                f.write_str(&groups.join("_"))
            }
            Number::Int(n) => write!(f, "{n}"),
            Number::Real(x) if x.abs() >= 1e6 => write!(f, "{x:e}"),
            Number::Real(x) => write!(f, "{x:?}"),
        }
    }
}

/// The contract's timing, by name.
pub fn contract() -> Vec<(&'static str, Number)> {
    use contract::*;
    use Number::*;
    vec![
        ("PERIOD_NS", Int(PERIOD_NS)),
        ("MIN_PERIOD_NS", Int(MIN_PERIOD_NS)),
        ("MAX_PERIOD_NS", Int(MAX_PERIOD_NS)),
        ("DEFAULT_MAX_MISSED", Int(DEFAULT_MAX_MISSED.into())),
        ("MAX_MISSED_LIMIT", Int(MAX_MISSED_LIMIT.into())),
        ("HEARTBEAT_PERIOD_NS", Int(HEARTBEAT_PERIOD_NS)),
        ("HEARTBEAT_TIMEOUT_NS", Int(HEARTBEAT_TIMEOUT_NS)),
        ("NO_PROGRESS_NS", Int(NO_PROGRESS_NS)),
        ("LOCKSTEP_HEARTBEAT_TIMEOUT_NS", Int(LOCKSTEP_HEARTBEAT_TIMEOUT_NS)),
        ("LOCKSTEP_TORQUE_TIMEOUT_NS", Int(LOCKSTEP_TORQUE_TIMEOUT_NS)),
        ("AT_REST_RAD_S", Real(AT_REST_RAD_S)),
        ("MAX_BRAKING_S", Real(MAX_BRAKING_S)),
        ("MAX_JOINT_ABS", Real(MAX_JOINT_ABS)),
    ]
}

/// A code's members: each by its Rust name, with its value.
fn members<T: Copy>(all: &[T], name: fn(T) -> &'static str, wire: fn(T) -> u32) -> Members {
    all.iter().map(|c| (name(*c), wire(*c))).collect()
}

/// Each value of a code or bit set, by name.
type Members = Vec<(&'static str, u32)>;

/// Every code: its name, the fields it is the code of, its members.
fn codes() -> Vec<(&'static str, &'static str, Members)> {
    vec![
        (
            "DriverStatus",
            "JointState.status",
            members(DriverStatus::ALL, DriverStatus::name, DriverStatus::wire),
        ),
        (
            "CommandKind",
            "RunCommand.command",
            members(CommandKind::ALL, CommandKind::name, CommandKind::wire),
        ),
        ("Reason", "RunCommand.reason", members(Reason::ALL, Reason::name, Reason::wire)),
        (
            "ObstacleKind",
            "ObstacleSample.kind and InputObstacle.kind",
            members(ObstacleKind::ALL, ObstacleKind::name, ObstacleKind::wire),
        ),
    ]
}

/// A bit set: its module, the fields it is the bits of, its bits.
type BitSet = (&'static str, &'static str, &'static [(&'static str, u32)]);

fn bits() -> [BitSet; 3] {
    [
        ("driver_fault", "JointState.faults, sticky for the run", driver_fault::NAMES),
        ("controller_fault", "ControllerStatus.faults", controller_fault::NAMES),
        ("rt_granted", "*_granted: the real-time settings a process was granted", rt_granted::NAMES),
    ]
}

/// `SCREAMING_CASE` of a `CamelCase` name.
fn screaming(name: &str) -> String {
    let mut out = String::new();
    for (i, c) in name.chars().enumerate() {
        if c.is_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_uppercase());
    }
    out
}

const HEAD: &str = r#""""The stack's wire contract for Python: names, codes, bits, timing, topics and layouts.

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

"#;

/// `ccs_wire.py`, as the committed file must read.
pub fn python() -> String {
    let mut py = Py(String::from(HEAD));
    limits(&mut py);
    timing(&mut py);
    services(&mut py);
    codes_section(&mut py);
    bits_section(&mut py);
    structs_section(&mut py);
    py.line(LAYOUT);
    py.0
}

/// The text of `ccs_wire.py` as it is written, a line at a time.
struct Py(String);

impl Py {
    fn line(&mut self, s: &str) {
        self.0.push_str(s);
        self.0.push('\n');
    }
}

/// The capacities of the fixed-size fields.
fn limits(py: &mut Py) {
    py.line("# Capacities of the fixed-size fields.");
    for (name, value) in [
        ("MAX_JOINTS", MAX_JOINTS),
        ("MAX_OBSTACLES", MAX_OBSTACLES),
        ("SPACE_DIM", SPACE_DIM),
        ("SUMMARY_BYTES", SUMMARY_BYTES),
    ] {
        py.line(&format!("{name} = {}", Number::Int(value as u64)));
    }
    py.line("LIMITS = {\"MAX_JOINTS\": MAX_JOINTS, \"MAX_OBSTACLES\": MAX_OBSTACLES, \"SPACE_DIM\": SPACE_DIM, \"SUMMARY_BYTES\": SUMMARY_BYTES}");
}

/// The contract's timing.
fn timing(py: &mut Py) {
    py.line("\n# The contract's timing (ipc_types::contract).");
    let timing = contract();
    for (name, value) in &timing {
        py.line(&format!("{name} = {value}"));
    }
    py.line("CONTRACT = {");
    for (name, _) in &timing {
        py.line(&format!("    \"{name}\": {name},"));
    }
    py.line("}");
}

/// The services of a run and their QoS, and the names of a run's services.
fn services(py: &mut Py) {
    py.line("\n# The services of a run, relative to its prefix: \"ccs/<run>/<name>\" (ipc_types::service).");
    let topics = service::topics();
    for t in &topics {
        py.line(&format!("{} = \"{}\"", t.name.to_uppercase(), t.name));
    }
    for e in &service::EVENTS {
        py.line(&format!("{} = \"{}\"", e.name.to_uppercase(), e.name));
    }
    py.line("SERVICES = {");
    for n in topics.iter().map(|t| t.name).chain(service::EVENTS.iter().map(|e| e.name)) {
        py.line(&format!("    \"{}\": {},", n.to_uppercase(), n.to_uppercase()));
    }
    py.line("}");
    py.line("\n\nclass Topic(NamedTuple):");
    py.line(
        "    \"\"\"A publish-subscribe service and its QoS (ipc_types::Topic): a subscriber keeps at most",
    );
    py.line("    `buffer` samples, one recording every sample keeps `buffer`, the cycle's own reader `depth`.\"\"\"");
    for field in ["name: str", "payload: str", "buffer: int", "depth: int", "history: int", "publishers: int"]
    {
        py.line(&format!("    {field}"));
    }
    py.line("    subscribers: int\n    nodes: int\n\n\nclass Event(NamedTuple):");
    py.line("    \"\"\"An event service and its QoS (ipc_types::Event).\"\"\"");
    py.line("    name: str\n    notifiers: int\n    listeners: int\n    nodes: int\n\n");
    py.line("TOPICS = {");
    for t in &topics {
        py.line(&format!(
            "    {}: Topic({}, \"{}\", buffer={}, depth={}, history={}, publishers={}, subscribers={}, nodes={}),",
            t.name.to_uppercase(),
            t.name.to_uppercase(),
            t.payload,
            t.buffer,
            t.depth,
            t.history,
            t.publishers,
            t.subscribers,
            t.nodes
        ));
    }
    py.line("}\nEVENTS = {");
    for e in &service::EVENTS {
        py.line(&format!(
            "    {}: Event({}, notifiers={}, listeners={}, nodes={}),",
            e.name.to_uppercase(),
            e.name.to_uppercase(),
            e.notifiers,
            e.listeners,
            e.nodes
        ));
    }
    py.line("}\n\n");
    py.line("def topic_qos(name: str) -> Topic:");
    py.line("    \"\"\"The topic `name` of the contract; KeyError for any other name.\"\"\"");
    py.line("    if name not in TOPICS:");
    py.line("        raise KeyError(f\"{name!r} is not a topic of the contract\")");
    py.line("    return TOPICS[name]\n\n");
    py.line("def service_name(run: str, name: str) -> str:");
    py.line("    return f\"ccs/{run}/{name}\"\n\n");
    py.line("def domain_prefix(run: str) -> str:");
    py.line("    return f\"ccs{run}_\"\n");
}

/// Every typed code, as an IntEnum, and its members by name.
fn codes_section(py: &mut Py) {
    let codes = codes();
    for (name, field, members) in &codes {
        py.line(&format!("\nclass {name}(enum.IntEnum):"));
        py.line(&format!("    \"\"\"{field} (ipc_types::{name}).\"\"\""));
        for (member, value) in members {
            let py_name = if *member == "None" { "None_" } else { member };
            py.line(&format!("    {py_name} = {value}"));
        }
        py.line("");
    }
    py.line(&format!("\nCODES = [{}]", codes.iter().map(|c| c.0).collect::<Vec<_>>().join(", ")));
    py.line("# The members a driver sets or tests, by their SCREAMING names too (READY, SAFE_STOP, START,");
    py.line("# DISK, ...); a reason is read through Reason.");
    for (name, _, members) in codes.iter().filter(|c| c.0 != "Reason") {
        for (member, _) in members {
            py.line(&format!("{} = {name}.{member}", screaming(member)));
        }
    }
    py.line("\n\ndef code_name(member) -> str:");
    py.line("    \"\"\"The member's name as Rust spells it (`None` is a Python keyword).\"\"\"");
    py.line("    return member.name.rstrip(\"_\")\n\n");
    py.line("def from_wire(code, value):");
    py.line(
        "    \"\"\"The member of `code` for a wire value, None for a value the contract does not know.\"\"\"",
    );
    py.line("    try:\n        return code(value)\n    except ValueError:\n        return None\n");
}

/// Every set of flag bits, by name.
fn bits_section(py: &mut Py) {
    for (module, field, names) in bits() {
        py.line(&format!("\n# {field} (ipc_types::{module}).\n{} = {{", module.to_uppercase()));
        for (bit, value) in names {
            py.line(&format!("    \"{bit}\": 1 << {},", value.trailing_zeros()));
        }
        py.line("}");
    }
    py.line("BITS = {\"driver_fault\": DRIVER_FAULT, \"controller_fault\": CONTROLLER_FAULT, \"rt_granted\": RT_GRANTED}");
    py.line("# The driver's own bits by name, as a driver sets them.");
    for (bit, _) in driver_fault::NAMES {
        py.line(&format!("{bit} = DRIVER_FAULT[\"{bit}\"]"));
    }
}

/// Every wire type, as a ctypes structure.
fn structs_section(py: &mut Py) {
    let structs = structs();
    for s in &structs {
        py.line(&format!("\n\nclass {}(ctypes.Structure):", s.name));
        py.line(&format!("    \"\"\"{}\"\"\"", s.doc));
        py.line("    _fields_ = [");
        for f in &s.fields {
            py.line(&format!("        (\"{}\", {}),", f.name, f.ctype));
        }
        py.line("    ]\n\n    @staticmethod\n    def type_name() -> str:");
        py.line(&format!("        return \"{}\"", s.type_name));
    }
    py.line(&format!(
        "\n\nSTRUCTS = [{}]\n\n",
        structs.iter().map(|s| s.name).collect::<Vec<_>>().join(", ")
    ));
}

const LAYOUT: &str = r#"def layout() -> dict:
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
        sys.exit("usage: ccs_wire.py --layout")"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mirror_tiles_every_wire_type() {
        for s in structs() {
            let mut end = 0;
            for f in &s.fields {
                assert_eq!(
                    f.offset, end,
                    "{}.{}: a field is missing before it, or misplaced",
                    s.name, f.name
                );
                end = f.offset + f.size;
            }
            assert_eq!(end, s.size, "{}: fields are missing at its end", s.name);
        }
    }

    #[test]
    fn numbers_read_as_the_rust_source_writes_them() {
        assert_eq!(Number::Int(1_000_000).to_string(), "1_000_000");
        assert_eq!(Number::Int(16_384).to_string(), "16_384");
        assert_eq!(Number::Int(4096).to_string(), "4096");
        assert_eq!(Number::Real(1e-3).to_string(), "0.001");
        assert_eq!(Number::Real(1e9).to_string(), "1e9");
        assert_eq!(screaming("SafeStop"), "SAFE_STOP");
    }
}
