//! The Python mirror of the contract (`drivers/python/ccs_wire.py`) must equal the Rust
//! one: every wire type's size, alignment and field offsets, every code, fault bit,
//! timing constant, service name and QoS. Any drift fails here.

use core::mem::{align_of, offset_of, size_of};
use ipc_types::*;
use std::collections::BTreeMap;
use std::process::Command;

type Layout = (usize, usize, BTreeMap<String, usize>);

macro_rules! layout {
    ($t:ty { $($f:ident),* $(,)? }) => {{
        let fields: BTreeMap<String, usize> = [$((stringify!($f).to_string(), offset_of!($t, $f))),*].into_iter().collect();
        (size_of::<$t>(), align_of::<$t>(), fields)
    }};
}

fn rust_layouts() -> BTreeMap<&'static str, Layout> {
    BTreeMap::from([
        (
            "ccs::JointState",
            layout!(JointState {
                seq,
                sim_time_s,
                published_ns,
                due_ns,
                q,
                qd,
                tau_applied,
                prev_rtt_ns,
                prev_compute_ns,
                wake_lateness_ns,
                deadline_misses,
                links,
                status,
                faults,
                rt_granted,
                overruns
            }),
        ),
        ("ccs::JointTorque", layout!(JointTorque { seq, received_ns, published_ns, tau, links, braking })),
        (
            "ccs::v2::ObstacleSample",
            layout!(ObstacleSample { kind, _pad, position, velocity, size, radius, soi, tip_exempt }),
        ),
        ("ccs::v2::ObstacleSet", layout!(ObstacleSet { seq, sim_time_s, count, _pad, obstacles })),
        ("ccs::v2::RunCommand", layout!(RunCommand { seq, issued_ns, command, reason, max_missed, _pad })),
        (
            "ccs::ControllerStatus",
            layout!(ControllerStatus { seq, compute_ns, active, faults, ready, aborting, rt_granted, _pad }),
        ),
        ("ccs::Heartbeat", layout!(Heartbeat { seq, issued_ns })),
        (
            "ccs::v2::InputObstacle",
            layout!(InputObstacle { id, kind, position, velocity, size, radius, soi, lifetime_s }),
        ),
        ("ccs::v2::ObstacleInput", layout!(ObstacleInput { seq, stamp_ns, count, _pad, obstacles })),
        ("ccs::RunSummary", layout!(RunSummary { len, _pad, json })),
    ])
}

/// `ccs_wire.py --layout`, parsed.
fn python() -> serde_json::Value {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../drivers/python/ccs_wire.py");
    let out = Command::new("python3").arg(script).arg("--layout").output().expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

/// A JSON object of numbers as a map.
fn numbers(v: &serde_json::Value, what: &str) -> BTreeMap<String, u64> {
    v.as_object()
        .unwrap_or_else(|| panic!("{what} is missing from ccs_wire.py --layout"))
        .iter()
        .map(|(k, v)| (k.clone(), v.as_u64().unwrap_or_else(|| panic!("{what}.{k} is not a number"))))
        .collect()
}

macro_rules! named {
    ($module:ident { $($c:ident),* $(,)? }) => {
        BTreeMap::from([$((stringify!($c).to_string(), $module::$c as u64)),*])
    };
}

/// Every code of a `wire_code!` enum by its Rust name.
fn codes<T: Copy>(all: &[T], name: fn(T) -> &'static str, wire: fn(T) -> u32) -> BTreeMap<String, u64> {
    all.iter().map(|c| (name(*c).to_string(), wire(*c) as u64)).collect()
}

#[test]
fn ctypes_layouts_equal_the_rust_ones() {
    let py = python();
    let types = &py["types"];
    let rust = rust_layouts();
    assert_eq!(types.as_object().map(|o| o.len()), Some(rust.len()), "the same set of types");
    for (name, (size, align, fields)) in &rust {
        let p = &types[*name];
        assert!(!p.is_null(), "{name} is missing from ccs_wire.py");
        assert_eq!(p["size"].as_u64().unwrap() as usize, *size, "{name}: size");
        assert_eq!(p["align"].as_u64().unwrap() as usize, *align, "{name}: alignment");
        let pf: BTreeMap<String, usize> =
            numbers(&p["fields"], name).into_iter().map(|(k, v)| (k, v as usize)).collect();
        assert_eq!(&pf, fields, "{name}: field offsets");
    }
}

#[test]
fn every_code_equals_the_rust_one() {
    let py = python();
    let rust = BTreeMap::from([
        ("DriverStatus", codes(DriverStatus::ALL, DriverStatus::name, DriverStatus::wire)),
        ("CommandKind", codes(CommandKind::ALL, CommandKind::name, CommandKind::wire)),
        ("Reason", codes(Reason::ALL, Reason::name, Reason::wire)),
    ]);
    assert_eq!(py["codes"].as_object().map(|o| o.len()), Some(rust.len()), "the same set of codes");
    for (name, values) in &rust {
        assert_eq!(&numbers(&py["codes"][*name], name), values, "{name}");
    }
}

#[test]
fn every_fault_bit_equals_the_rust_one() {
    let py = python();
    let rust = BTreeMap::from(
        [
            (
                "driver_fault",
                named!(driver_fault {
                    DEADLINE_MISS,
                    TORQUE_NOT_FINITE,
                    TORQUE_OVER_LIMIT,
                    CONTROLLER_TIMEOUT,
                    TORQUE_MALFORMED,
                    SUPERVISOR_TIMEOUT,
                    DYNAMICS
                }),
                driver_fault::ALL,
            ),
            (
                "controller_fault",
                named!(controller_fault {
                    STATE_NOT_FINITE,
                    STATE_STALE,
                    NO_OBSTACLES,
                    SUPERVISOR_TIMEOUT,
                    STATE_INVALID
                }),
                controller_fault::ALL,
            ),
            ("rt_granted", named!(rt_granted { PINNED, SCHED_FIFO, MLOCKALL }), rt_granted::ALL),
        ]
        .map(|(name, bits, all)| (name, (bits, all))),
    );
    assert_eq!(py["bits"].as_object().map(|o| o.len()), Some(rust.len()), "the same sets of bits");
    for (name, (bits, all)) in &rust {
        // A bit added in Rust changes its ALL mask, so this list cannot fall behind.
        assert_eq!(bits.values().fold(0, |a, b| a | b), *all as u64, "{name}: the test lists every bit");
        assert_eq!(&numbers(&py["bits"][*name], name), bits, "{name}");
    }
}

#[test]
fn the_contract_timing_and_limits_equal_the_rust_ones() {
    let py = python();
    let contract = named!(contract {
        PERIOD_NS,
        DEFAULT_MAX_MISSED,
        MAX_MISSED_LIMIT,
        HEARTBEAT_PERIOD_NS,
        HEARTBEAT_TIMEOUT_NS,
        NO_PROGRESS_NS,
        LOCKSTEP_HEARTBEAT_TIMEOUT_NS,
        LOCKSTEP_TORQUE_TIMEOUT_NS
    });
    let reals = BTreeMap::from([
        ("AT_REST_RAD_S".to_string(), contract::AT_REST_RAD_S),
        ("MAX_BRAKING_S".to_string(), contract::MAX_BRAKING_S),
    ]);
    let py_contract = py["contract"].as_object().expect("contract");
    assert_eq!(py_contract.len(), contract.len() + reals.len(), "the same set of constants");
    for (name, value) in &contract {
        assert_eq!(py_contract.get(name).and_then(|v| v.as_u64()), Some(*value), "contract::{name}");
    }
    for (name, value) in &reals {
        assert_eq!(py_contract.get(name).and_then(|v| v.as_f64()), Some(*value), "contract::{name}");
    }
    let limits = BTreeMap::from([
        ("MAX_JOINTS".to_string(), MAX_JOINTS as u64),
        ("MAX_OBSTACLES".to_string(), MAX_OBSTACLES as u64),
        ("SPACE_DIM".to_string(), SPACE_DIM as u64),
        ("SUMMARY_BYTES".to_string(), SUMMARY_BYTES as u64),
    ]);
    assert_eq!(numbers(&py["limits"], "limits"), limits);
    let kinds = named!(obstacle_kind { DISK, BOX });
    assert_eq!(numbers(&py["obstacle_kind"], "obstacle_kind"), kinds);
}

#[test]
fn every_service_and_its_qos_equal_the_rust_ones() {
    let py = python();
    let services = BTreeMap::from(
        [
            ("JOINT_STATE", service::JOINT_STATE),
            ("JOINT_TORQUE", service::JOINT_TORQUE),
            ("OBSTACLES", service::OBSTACLES),
            ("COMMAND", service::COMMAND),
            ("CONTROLLER_STATUS", service::CONTROLLER_STATUS),
            ("CONTROLLER_WAKE", service::CONTROLLER_WAKE),
            ("DRIVER_WAKE", service::DRIVER_WAKE),
            ("HEARTBEAT", service::HEARTBEAT),
            ("OBSTACLE_INPUT", service::OBSTACLE_INPUT),
            ("SUMMARY", service::SUMMARY),
        ]
        .map(|(k, v)| (k.to_string(), serde_json::Value::from(v))),
    );
    let py_services: BTreeMap<String, serde_json::Value> =
        py["services"].as_object().expect("services").clone().into_iter().collect();
    assert_eq!(py_services, services, "service names");

    let topics = [
        service::JOINT_STATE,
        service::JOINT_TORQUE,
        service::OBSTACLES,
        service::COMMAND,
        service::CONTROLLER_STATUS,
        service::HEARTBEAT,
        service::OBSTACLE_INPUT,
        service::SUMMARY,
    ];
    assert_eq!(py["qos"]["topics"].as_object().map(|o| o.len()), Some(topics.len()), "the same topics");
    for name in topics {
        let q = qos::topic(name).expect(name);
        let rust = BTreeMap::from([
            ("max_buffer".to_string(), q.max_buffer as u64),
            ("max_publishers".to_string(), q.max_publishers as u64),
            ("max_subscribers".to_string(), q.max_subscribers as u64),
            ("max_nodes".to_string(), q.max_nodes as u64),
        ]);
        assert_eq!(numbers(&py["qos"]["topics"][name], name), rust, "QoS of {name}");
    }
    let consts = named!(qos {
        RECORD_BUFFER,
        OBSTACLE_BUFFER,
        COMMAND_BUFFER,
        HEARTBEAT_BUFFER,
        INPUT_BUFFER,
        INPUT_PUBLISHERS,
        SUMMARY_BUFFER,
        EVENT_MAX_NOTIFIERS,
        EVENT_MAX_LISTENERS,
        EVENT_MAX_NODES
    });
    let mut py_consts: BTreeMap<String, u64> = BTreeMap::new();
    for (k, v) in py["qos"].as_object().expect("qos") {
        if let Some(n) = v.as_u64() {
            py_consts.insert(k.clone(), n);
        }
    }
    assert_eq!(py_consts, consts, "QoS constants");
}
