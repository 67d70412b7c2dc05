//! The Python mirror of the contract (`drivers/python/ccs_wire.py`) is generated from
//! this crate; these tests fail when the committed file is not what the generator
//! writes, and when Python, importing it, would see any layout, code, bit, timing
//! constant, service or QoS other than Rust's.

use ipc_types::mirror::{self, Number};
use ipc_types::*;
use std::collections::BTreeMap;
use std::process::Command;

const SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../drivers/python/ccs_wire.py");

#[test]
fn the_committed_mirror_is_what_the_generator_writes() {
    let committed = std::fs::read_to_string(SCRIPT).expect("drivers/python/ccs_wire.py");
    assert!(
        committed == mirror::python(),
        "drivers/python/ccs_wire.py is not what ipc-types generates: run `cargo run -p ipc-types --bin write-ccs-wire`"
    );
}

/// `ccs_wire.py --layout`, parsed.
fn python() -> serde_json::Value {
    let out = Command::new("python3").arg(SCRIPT).arg("--layout").output().expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

/// The numbers of a JSON object, by key (its strings left out).
fn numbers(v: &serde_json::Value, what: &str) -> BTreeMap<String, u64> {
    v.as_object()
        .unwrap_or_else(|| panic!("{what} is missing from ccs_wire.py --layout"))
        .iter()
        .filter(|(_, v)| !v.is_string())
        .map(|(k, v)| (k.clone(), v.as_u64().unwrap_or_else(|| panic!("{what}.{k} is not a number"))))
        .collect()
}

fn map<K: ToString, V: Into<u64>>(items: impl IntoIterator<Item = (K, V)>) -> BTreeMap<String, u64> {
    items.into_iter().map(|(k, v)| (k.to_string(), v.into())).collect()
}

#[test]
fn ctypes_lays_out_every_wire_type_as_rust_does() {
    let py = python();
    let rust = mirror::structs();
    assert_eq!(py["types"].as_object().map(|o| o.len()), Some(rust.len()), "the same set of types");
    for s in &rust {
        let p = &py["types"][s.type_name];
        assert!(!p.is_null(), "{} is missing from ccs_wire.py", s.type_name);
        assert_eq!(p["size"].as_u64(), Some(s.size as u64), "{}: size", s.name);
        assert_eq!(p["align"].as_u64(), Some(s.align as u64), "{}: alignment", s.name);
        let fields = map(s.fields.iter().map(|f| (f.name, f.offset as u64)));
        assert_eq!(numbers(&p["fields"], s.name), fields, "{}: field offsets", s.name);
    }
}

#[test]
fn python_reads_every_code_bit_limit_and_timing_as_rust_writes_it() {
    let py = python();
    let codes = BTreeMap::from([
        ("DriverStatus", map(DriverStatus::ALL.iter().map(|c| (c.name(), c.wire())))),
        ("CommandKind", map(CommandKind::ALL.iter().map(|c| (c.name(), c.wire())))),
        ("Reason", map(Reason::ALL.iter().map(|c| (c.name(), c.wire())))),
        ("ObstacleKind", map(ObstacleKind::ALL.iter().map(|c| (c.name(), c.wire())))),
    ]);
    assert_eq!(py["codes"].as_object().map(|o| o.len()), Some(codes.len()), "the same set of codes");
    for (name, values) in &codes {
        assert_eq!(&numbers(&py["codes"][*name], name), values, "{name}");
    }
    for (name, bits, all) in [
        ("driver_fault", driver_fault::NAMES, driver_fault::ALL),
        ("controller_fault", controller_fault::NAMES, controller_fault::ALL),
        ("rt_granted", rt_granted::NAMES, rt_granted::ALL),
    ] {
        assert_eq!(bits.iter().fold(0, |a, (_, b)| a | b), all, "{name}: NAMES holds every bit");
        assert_eq!(numbers(&py["bits"][name], name), map(bits.iter().copied()), "{name}");
    }
    let limits = map([
        ("MAX_JOINTS", MAX_JOINTS as u64),
        ("MAX_OBSTACLES", MAX_OBSTACLES as u64),
        ("SPACE_DIM", SPACE_DIM as u64),
        ("SUMMARY_BYTES", SUMMARY_BYTES as u64),
    ]);
    assert_eq!(numbers(&py["limits"], "limits"), limits);
    let timing = mirror::contract();
    assert_eq!(py["contract"].as_object().map(|o| o.len()), Some(timing.len()), "the same constants");
    for (name, value) in timing {
        let p = &py["contract"][name];
        match value {
            Number::Int(n) => assert_eq!(p.as_u64(), Some(n), "contract::{name}"),
            Number::Real(x) => assert_eq!(p.as_f64(), Some(x), "contract::{name}"),
        }
    }
}

#[test]
fn python_opens_every_service_with_the_rust_qos() {
    let py = python();
    let payloads: Vec<&str> = mirror::structs().iter().map(|s| s.name).collect();
    let topics = service::topics();
    assert_eq!(py["topics"].as_object().map(|o| o.len()), Some(topics.len()), "the same topics");
    for t in topics {
        let p = &py["topics"][t.name];
        assert_eq!(p["name"].as_str(), Some(t.name));
        assert_eq!(p["payload"].as_str(), Some(t.payload), "{}: payload", t.name);
        assert!(payloads.contains(&t.payload), "{}: its payload is a mirrored type", t.name);
        let rust = map([
            ("buffer", t.buffer as u64),
            ("depth", t.depth as u64),
            ("history", t.history as u64),
            ("publishers", t.publishers as u64),
            ("subscribers", t.subscribers as u64),
            ("nodes", t.nodes as u64),
        ]);
        assert_eq!(numbers(p, t.name), rust, "QoS of {}", t.name);
    }
    assert_eq!(py["events"].as_object().map(|o| o.len()), Some(service::EVENTS.len()), "the same events");
    for e in service::EVENTS {
        let rust = map([
            ("notifiers", e.notifiers as u64),
            ("listeners", e.listeners as u64),
            ("nodes", e.nodes as u64),
        ]);
        assert_eq!(numbers(&py["events"][e.name], e.name), rust, "QoS of {}", e.name);
    }
    let names = py["services"].as_object().expect("services");
    assert_eq!(names.len(), topics.len() + service::EVENTS.len(), "every service by name");
}
