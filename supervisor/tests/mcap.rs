//! `run.mcap` read back with the `mcap` crate: its channels and schemas, one message
//! per cycle on each per-cycle channel, the first and last joint states equal to
//! `trajectory.csv`'s, and a file cut short (a killed supervisor) readable up to its
//! last complete chunk; and read again by Python's `mcap` package, an independent reader.

use crate::common::*;
use crate::python;
use crate::rng;
use foxglove::schemas::JointStates;
use foxglove::Decode;
use std::collections::BTreeMap;
use std::path::Path;

/// Topic, schema name, message encoding: what a viewer is promised.
const CHANNELS: [(&str, &str, &str); 7] = [
    ("/joint_states", "foxglove.JointStates", "protobuf"),
    ("/control_state", "controlstate.ControlState", "protobuf"),
    ("/latency", "cyclelatency.CycleLatency", "protobuf"),
    ("/scene", "foxglove.SceneUpdate", "protobuf"),
    ("/commands", "foxglove.Log", "protobuf"),
    ("/summary", "ccs.Summary", "json"),
    // Realtime runs only: what the host took, every 10 ms (tolerance.rs reads it).
    ("/host", "ccs.HostWindow", "json"),
];

/// topic -> (log time, payload) of the readable part of `bytes`, in file order.
fn messages(bytes: &[u8], whole: bool) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let options = if whole { Default::default() } else { mcap::read::Options::IgnoreEndMagic.into() };
    let mut out: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in mcap::MessageStream::new_with_options(bytes, options).unwrap() {
        let Ok(m) = m else {
            assert!(!whole, "a complete run.mcap reads to its end: {m:?}");
            break;
        };
        let schema = m.channel.schema.as_ref().expect("every channel has its schema");
        let want = CHANNELS.iter().find(|c| c.0 == m.channel.topic).expect("a known topic");
        assert_eq!(schema.name, want.1, "{}", want.0);
        assert_eq!(m.channel.message_encoding, want.2, "{}", want.0);
        assert_eq!(schema.encoding, if want.2 == "json" { "jsonschema" } else { "protobuf" });
        assert_eq!(m.log_time, m.publish_time);
        out.entry(m.channel.topic.clone()).or_default().push((m.log_time, m.data.to_vec()));
    }
    out
}

/// theta of each row of trajectory.csv.
fn csv_thetas(dir: &Path) -> Vec<Vec<f64>> {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let cols: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].starts_with("theta_") && !header[i].starts_with("theta_dot"))
        .collect();
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .map(|c| cols.iter().map(|&i| c[i].parse().unwrap()).collect())
        .collect()
}

fn positions(payload: &[u8]) -> Vec<f64> {
    let js = JointStates::decode(payload).expect("a foxglove.JointStates");
    js.joints.iter().map(|j| j.position.expect("a position")).collect()
}

fn assert_recorded(dir: &Path, three_process: bool) {
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let by_topic = messages(&bytes, true);
    let cycles = summary(dir)["cycles"].as_u64().unwrap() as usize;
    let mut per_cycle = vec!["/joint_states", "/control_state"];
    if three_process {
        per_cycle.push("/latency");
    } else {
        assert!(!by_topic.contains_key("/latency"), "an in-process run has no latency");
    }
    for topic in per_cycle {
        let m = &by_topic[topic];
        assert_eq!(m.len(), cycles, "{topic}: one message per cycle");
        assert!(m.windows(2).all(|w| w[1].0 == w[0].0 + 1_000_000), "{topic}: stamped 1 ms apart");
    }
    let thetas = csv_thetas(dir);
    let states = &by_topic["/joint_states"];
    assert_eq!(positions(&states[0].1), thetas[0], "first joint state");
    assert_eq!(positions(&states.last().unwrap().1), *thetas.last().unwrap(), "last joint state");
    // 50 Hz of sim time, and the desired path once before the first cycle.
    assert_eq!(by_topic["/scene"].len(), 1 + cycles.div_ceil(20));
    let commands: Vec<String> = by_topic["/commands"]
        .iter()
        .map(|(_, p)| foxglove::schemas::Log::decode(p.as_slice()).unwrap().message)
        .collect();
    assert!(commands[0].starts_with("start "), "{commands:?}");
    assert!(commands.last().unwrap().starts_with("completed: "), "{commands:?}");
    let recorded: serde_json::Value = serde_json::from_slice(&by_topic["/summary"][0].1).unwrap();
    assert_eq!(recorded, summary(dir), "/summary is summary.json");
}

#[test]
fn every_cycle_of_an_in_process_and_a_lockstep_run_is_in_run_mcap() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("two-obstacles", 2.0, tmp.path());
    for mode in ["in-process", "lockstep"] {
        let dir = tmp.path().join(mode);
        let o = start(&[scenario.to_str().unwrap(), "--mode", mode], &dir);
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        assert_recorded(&dir, mode == "lockstep");
    }
}

/// A spatial arm's run (docs/architecture.md, "Spatial arms") has the same channels,
/// its scene in 3-D: the Panda's joints off the floor, its sphere a sphere.
#[test]
fn every_cycle_of_a_spatial_run_is_in_run_mcap_with_its_scene_in_3d() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("panda-wrap", 1.0, tmp.path());
    for mode in ["in-process", "lockstep"] {
        let dir = tmp.path().join(mode);
        let o = start(&[scenario.to_str().unwrap(), "--mode", mode], &dir);
        assert!(o.status.success(), "{mode}: {}", stderr(&o));
        assert_recorded(&dir, mode == "lockstep");
        let by_topic = messages(&std::fs::read(dir.join("run.mcap")).unwrap(), true);
        let scene = foxglove::schemas::SceneUpdate::decode(by_topic["/scene"][1].1.as_slice()).unwrap();
        let entity = |id: &str| scene.entities.iter().find(|e| e.id == id).unwrap();
        let arm = &entity("arm").lines[0].points;
        assert_eq!(arm.len(), 8, "seven joints and the tip");
        assert!(arm.iter().skip(1).all(|p| p.z > 0.3), "{mode}: the arm stands up: {arm:?}");
        assert_eq!(entity("obstacles").spheres.len(), 1, "{mode}: the sphere, drawn as one");
        assert_eq!(entity("soi").spheres.len(), 1);
    }
}

/// An abort is a command, with its reason, and the outcome says it.
#[test]
fn an_abort_and_its_reason_are_in_run_mcap() {
    let tmp = tempfile::tempdir().unwrap();
    // Three disks close on three links at once: c = 3 > r = 2.
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/three-at-once.toml");
    let dir = tmp.path().join("run");
    let o = start(&[fixture, "--mode", "in-process"], &dir);
    assert_eq!(summary(&dir)["aborted"], true, "{}", stderr(&o));
    let by_topic = messages(&std::fs::read(dir.join("run.mcap")).unwrap(), true);
    let logs: Vec<_> = by_topic["/commands"]
        .iter()
        .map(|(_, p)| foxglove::schemas::Log::decode(p.as_slice()).unwrap())
        .collect();
    assert!(logs[1].message.starts_with("abort: "), "{:?}", logs[1].message);
    assert!(logs[1].message.contains("active constraints"), "{:?}", logs[1].message);
    assert_eq!(logs[1].level, foxglove::schemas::log::Level::Warning as i32);
    assert!(logs.last().unwrap().message.starts_with("aborted at "), "{:?}", logs.last());
}

/// A file cut at any byte, as kill -9 of the supervisor leaves it, reads back as the
/// first cycles in order, up to its last complete chunk.
#[test]
fn a_run_mcap_cut_short_reads_back_up_to_its_last_complete_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = completed_run("wrap", 3.0, "in-process", tmp.path());
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let thetas = csv_thetas(&dir);
    // Cut inside the data (a third, two thirds in), and inside the summary at the end,
    // after the last chunk: every cycle is there then.
    for (cut, all) in [(bytes.len() / 3, false), (bytes.len() * 2 / 3, false), (bytes.len() - 10, true)] {
        let states = messages(&bytes[..cut], false).remove("/joint_states").unwrap_or_default();
        let ok = if all {
            states.len() == thetas.len()
        } else {
            !states.is_empty() && states.len() < thetas.len()
        };
        assert!(ok, "cut at {cut} of {}: {} states of {}", bytes.len(), states.len(), thetas.len());
        for (k, (_, s)) in states.iter().enumerate() {
            assert_eq!(positions(s), thetas[k], "cut at {cut}: cycle {k}");
        }
    }
}

/// The same file through Python's `mcap` package and its protobuf decoder, which build
/// each message from the schema in the file, as Foxglove does: a reader that shares no
/// code with the writer.
#[test]
fn python_mcap_reads_the_channels_cycles_and_joint_states() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = completed_run("moving-obstacle", 1.5, "lockstep", tmp.path());
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/read_mcap.py");
    let o = std::process::Command::new(python::interpreter())
        .arg(script)
        .arg(dir.join("run.mcap"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let read: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let cycles = summary(&dir)["cycles"].as_u64().unwrap();
    for (topic, schema, encoding) in CHANNELS {
        let c = &read["channels"][topic];
        assert_eq!(c["schema"], schema, "{topic}");
        assert_eq!(c["message_encoding"], encoding, "{topic}");
    }
    for topic in ["/joint_states", "/control_state", "/latency"] {
        assert_eq!(read["channels"][topic]["messages"], cycles, "{topic}: one message per cycle");
    }
    let thetas = csv_thetas(&dir);
    let position = |which: &str| -> Vec<f64> {
        read[which]["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect()
    };
    assert_eq!(position("first_joint_state"), thetas[0]);
    assert_eq!(position("last_joint_state"), *thetas.last().unwrap());
    assert_eq!(read["last_joint_state"]["log_time_ns"], (cycles - 1) * 1_000_000);
    assert_eq!(read["summary"], summary(&dir));
    assert_eq!(read["metadata"]["run"]["scenario"], "moving-obstacle");
}

/// A run.mcap is input like any other: bytes flipped, cut or made up never crash or hang
/// replay's reader (the mcap crate's own panics on such bytes are caught there), and
/// whatever it reads is the run's arm.
#[test]
fn random_damage_to_a_run_mcap_is_refused_or_read_never_a_crash() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = completed_run("rectangle", 0.2, "in-process", tmp.path());
    let good = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut rng = rng::Rng::new(2029);
    let started = std::time::Instant::now();
    let (mut accepted, mut refused) = (0, 0);
    for case in 0..3000 {
        let mut bytes = good.clone();
        match case % 3 {
            0 => {
                for _ in 0..1 + rng.below(8) {
                    let at = rng.below(bytes.len());
                    bytes[at] = rng.next() as u8;
                }
            }
            1 => bytes.truncate(rng.below(bytes.len())),
            _ => {
                // A valid head, then noise.
                let at = rng.below(bytes.len());
                rng.bytes(&mut bytes[at..]);
            }
        }
        let mut links = Vec::new();
        match recording::run_mcap::read_cycles(&bytes, 4, |r| links.push(r.links)) {
            Ok(_) => accepted += 1,
            Err(_) => refused += 1,
        }
        assert!(links.len() <= 200, "case {case}: {} cycles from a 200-cycle run", links.len());
        assert!(links.iter().all(|&n| n == 4), "case {case}");
    }
    assert!(accepted > 0 && refused > 0, "{accepted} accepted, {refused} refused");
    assert!(started.elapsed() < std::time::Duration::from_secs(60), "bounded time");
}
