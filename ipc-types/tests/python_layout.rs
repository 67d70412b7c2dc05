//! The Python driver's ctypes structures (`drivers/python/ccs_wire.py`) must lay out
//! exactly as the Rust wire types: same size, alignment and every field offset.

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
                rt_granted
            }),
        ),
        ("ccs::JointTorque", layout!(JointTorque { seq, received_ns, published_ns, tau, links, braking })),
        (
            "ccs::ObstacleSample",
            layout!(ObstacleSample { kind, _pad, position, velocity, size, radius, soi, tip_exempt }),
        ),
        ("ccs::ObstacleSet", layout!(ObstacleSet { seq, sim_time_s, count, _pad, obstacles })),
        ("ccs::RunCommand", layout!(RunCommand { seq, issued_ns, command, reason })),
        (
            "ccs::ControllerStatus",
            layout!(ControllerStatus { seq, compute_ns, active, faults, ready, aborting, rt_granted, _pad }),
        ),
    ])
}

#[test]
fn ctypes_layouts_equal_the_rust_ones() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../drivers/python/ccs_wire.py");
    let out = Command::new("python3").arg(script).arg("--layout").output().expect("python3 runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let py: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rust = rust_layouts();
    assert_eq!(py.as_object().unwrap().len(), rust.len(), "the same set of types");
    for (name, (size, align, fields)) in &rust {
        let p = &py[*name];
        assert!(!p.is_null(), "{name} is missing from ccs_wire.py");
        assert_eq!(p["size"].as_u64().unwrap() as usize, *size, "{name}: size");
        assert_eq!(p["align"].as_u64().unwrap() as usize, *align, "{name}: alignment");
        let pf: BTreeMap<String, usize> = p["fields"]
            .as_object()
            .unwrap()
            .iter()
            .map(|(k, v)| (k.clone(), v.as_u64().unwrap() as usize))
            .collect();
        assert_eq!(&pf, fields, "{name}: field offsets");
    }
}
