//! `supervisor replay DIR` on real runs: a run of this build replays bit for bit from
//! its run.mcap and from its trajectory.csv, a torque that differs is found at its cycle
//! and joint, and a run.mcap cut short replays up to where it ends.

use crate::common::*;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

/// `supervisor replay DIR [--from FROM]`.
fn replay_from(dir: &Path, from: Option<&str>) -> (Output, Value) {
    let mut cmd = Command::new(SUPERVISOR);
    cmd.arg("replay").arg(dir);
    if let Some(from) = from {
        cmd.args(["--from", from]);
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(dir.join("replay").join("replay.json")).unwrap();
    assert!(dir.join("replay").join("torques.svg").exists());
    (o, serde_json::from_str(&text).unwrap())
}

fn replay(dir: &Path) -> (Output, Value) {
    replay_from(dir, None)
}

/// Bit for bit from either record; run.mcap is the default.
fn assert_identical(dir: &Path) {
    for (from, source) in [(None, "run.mcap"), (Some("csv"), "trajectory.csv")] {
        let (o, r) = replay_from(dir, from);
        assert_eq!(r["source"], source);
        assert_identical_replay(dir, &o, &r);
    }
}

fn assert_identical_replay(dir: &Path, o: &Output, r: &Value) {
    assert_eq!(r["identical"], true, "{r}");
    assert_eq!(r["cycles"], summary(dir)["cycles"], "every recorded cycle replayed");
    assert!(r["max_abs_diff_nm"].as_array().unwrap().iter().all(|d| d.as_f64() == Some(0.0)));
    assert!(String::from_utf8_lossy(&o.stdout).contains("every torque bit for bit as recorded"));
}

#[test]
fn in_process_runs_of_every_shipped_scenario_replay_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    for name in ["wrap", "rectangle", "two-obstacles", "moving-obstacle"] {
        let dir = tmp.path().join(name);
        let o = start(&[name, "--mode", "in-process"], &dir);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        assert_identical(&dir);
    }
}

/// The rows after an abort are the brake's: they replay through it.
#[test]
fn an_aborted_run_replays_bit_for_bit_through_its_braking() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/three-at-once.toml");
    let o = start(&[fixture, "--mode", "in-process"], &dir);
    assert_eq!(summary(&dir)["aborted"], true, "{}", stderr(&o));
    assert_identical(&dir);
}

#[test]
fn a_lockstep_run_replays_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = completed_run("moving-obstacle", 3.0, "lockstep", tmp.path());
    assert_identical(&dir);
}

/// One recorded torque changed by 1 N m: the replay names its cycle and joint, and the
/// largest difference is that 1 N m on that joint alone. A row the writer had not
/// finished is left out, and said.
#[test]
fn a_torque_that_differs_is_found_at_its_cycle_and_joint() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = completed_run("wrap", 1.0, "in-process", tmp.path());

    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
    let tau_2 = lines[0].split(',').position(|c| c == "tau_2").unwrap();
    let row = 1 + 300; // cycle 300
    let mut cells: Vec<String> = lines[row].split(',').map(str::to_string).collect();
    let was: f64 = cells[tau_2].parse().unwrap();
    cells[tau_2] = (was + 1.0).to_string();
    lines[row] = cells.join(",");
    let cycles = lines.len() - 1;
    // The last row cut short, as a killed writer leaves it.
    let last = lines.pop().unwrap();
    let mut text = lines.join("\n") + "\n";
    text.push_str(&last[..last.len() / 2]);
    std::fs::write(dir.join("trajectory.csv"), text).unwrap();

    let (o, r) = replay_from(&dir, Some("csv"));
    assert_eq!(r["identical"], false);
    assert_eq!(r["cycles"].as_u64(), Some(cycles as u64 - 1), "the cut row is left out");
    assert_eq!(r["truncated_tail"], true);
    let d = &r["first_divergence"];
    assert_eq!((d["cycle"].as_u64(), d["joint"].as_u64()), (Some(300), Some(2)), "{r}");
    assert_eq!(d["recorded_nm"].as_f64(), Some(was + 1.0));
    assert_eq!(d["replayed_nm"].as_f64(), Some(was));
    let diffs: Vec<f64> =
        r["max_abs_diff_nm"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!((diffs[1] - 1.0).abs() < 1e-9 && [diffs[0], diffs[2], diffs[3]] == [0.0; 3], "{diffs:?}");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("part first at cycle 300") && out.contains("joint 2"), "{out}");
}

/// A run.mcap cut inside its data, as kill -9 of the supervisor leaves it: the cycles of
/// its complete chunks replay bit for bit, and the missing end is said.
#[test]
fn a_run_mcap_cut_short_replays_up_to_its_last_chunk() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = completed_run("two-obstacles", 3.0, "in-process", tmp.path());
    let mcap = dir.join("run.mcap");
    let bytes = std::fs::read(&mcap).unwrap();
    std::fs::write(&mcap, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let (_, r) = replay(&dir);
    assert_eq!((r["source"].as_str(), r["identical"].as_bool()), (Some("run.mcap"), Some(true)), "{r}");
    assert_eq!(r["truncated_tail"], true);
    let cycles = r["cycles"].as_u64().unwrap();
    assert!(cycles > 0 && cycles < 3000, "{cycles} of 3000 cycles");
}

#[test]
fn a_directory_without_a_run_is_an_error_naming_the_file() {
    let tmp = tempfile::tempdir().unwrap();
    let o = Command::new(SUPERVISOR).arg("replay").arg(tmp.path()).output().unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("scenario.toml"), "{}", stderr(&o));
}
