//! What a user gets from every shipped scenario, kept byte for byte: the sha256 of each
//! in-process run's trajectory.csv and summary.json is committed
//! (`fixtures/golden.sha256`), and each lockstep run must give the same rows and the
//! same outcome in its summary. A redesign that changes a number anywhere fails here.
//!
//! When a change of results is meant (and said in its commit), rewrite the table:
//! `CCS_BLESS=1 cargo test -p supervisor --test integration golden`.

use crate::common::{shortened, start, start_with_env, stderr, summary};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

const TABLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/golden.sha256");

/// Every scenario file that ships, as `start` takes it (a path), under its name in the
/// table (relative to scenarios/); but those with outside obstacles, which run in
/// realtime only (their obstacles come stamped by the wall clock).
fn shipped() -> Vec<(String, PathBuf)> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios");
    let mut found = Vec::new();
    for dir in [root.clone(), root.join("paper-exact")] {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let realtime_only = || std::fs::read_to_string(&path).unwrap().contains("[obstacle_input]");
            if path.extension().is_some_and(|e| e == "toml") && !realtime_only() {
                let name = path.strip_prefix(&root).unwrap().to_string_lossy().into_owned();
                found.push((name, path));
            }
        }
    }
    found.sort();
    found
}

fn sha256(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Sha256::digest(bytes).iter().map(|b| format!("{b:02x}")).collect()
}

fn read_table() -> BTreeMap<String, String> {
    let text = std::fs::read_to_string(TABLE).unwrap_or_default();
    text.lines()
        .filter_map(|l| l.split_once("  "))
        .map(|(hash, file)| (file.to_string(), hash.to_string()))
        .collect()
}

/// The summary's keys that say what happened to the arm, not how the host timed it.
fn outcome_of(s: &Value) -> BTreeMap<String, Value> {
    const TIMED: [&str; 4] = ["mode", "wait", "latency_us", "run_id"];
    s.as_object()
        .unwrap()
        .iter()
        .filter(|(k, _)| !TIMED.contains(&k.as_str()))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

/// Runs `scenario` in `mode` into `dir`. Aborting scenarios end with rc 1 and their
/// results written; both are kept.
fn run(scenario: &Path, mode: &str, dir: &Path) -> (Option<i32>, String) {
    let o = start(&[scenario.to_str().unwrap(), "--mode", mode], dir);
    assert!(dir.join("summary.json").exists(), "{}: {}", scenario.display(), stderr(&o));
    (o.status.code(), stderr(&o))
}

/// The lockstep rows in `ls` equal the in-process ones in `ip`; else says where they
/// part and what the lockstep run's summary counted.
fn same_rows(ip: &Path, ls: &Path, context: &str) {
    let rows = |dir: &Path| std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let (a, b) = (rows(ip), rows(ls));
    if a == b {
        return;
    }
    let first = a.lines().zip(b.lines()).position(|(x, y)| x != y);
    let s = summary(ls);
    panic!(
        "the lockstep rows differ from the in-process ones: {} rows against {}, first differing row {first:?}; \
         lockstep counted {} deadline misses, abort {}: {context}",
        b.lines().count(),
        a.lines().count(),
        s["deadline_misses"],
        s["abort_reason"],
    );
}

/// A lockstep run does not depend on how the host schedules its processes: the
/// controller kept off its work for 300 ms (longer than the 250 ms a lockstep torque
/// once had; a loaded CI host did that once) changes no row.
#[test]
fn a_controller_stalled_in_lockstep_changes_no_row() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 1.0, tmp.path());
    let (ip, ls) = (tmp.path().join("ip"), tmp.path().join("ls"));
    let o = start(&[scenario.to_str().unwrap(), "--mode", "in-process"], &ip);
    assert!(o.status.success(), "{}", stderr(&o));
    let args = [scenario.to_str().unwrap(), "--mode", "lockstep"];
    let o = start_with_env(&args, &[("CCS_INJECT", "controller:stall-300@400")], &ls);
    assert!(o.status.success(), "{}", stderr(&o));
    same_rows(&ip, &ls, &stderr(&o));
    assert_eq!(summary(&ls)["deadline_misses"], 0);
}

/// Nor on how it schedules the supervisor while the arm brakes: held off its loop for
/// 600 ms after closing-disks' abort, it still reads every state (the controller waits
/// for the obstacle sets while braking too). Once, the arm braked on unpaced, the
/// supervisor's 4096-state buffer overflowed on a loaded CI host, and the run ended
/// thousands of rows early without a word.
#[test]
fn a_supervisor_stalled_while_the_arm_brakes_in_lockstep_loses_no_row() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/closing-disks.toml");
    let (ip, ls) = (tmp.path().join("ip"), tmp.path().join("ls"));
    run(&scenario, "in-process", &ip);
    let aborted_at = summary(&ip)["abort_time_s"].as_f64().expect("closing-disks aborts");
    // Well into the braking, with more braking cycles left than the buffer holds.
    let row = (aborted_at * 1000.0) as u64 + 100;
    let inject = format!("supervisor:stall-600@{row}");
    let args = [scenario.to_str().unwrap(), "--mode", "lockstep"];
    let o = start_with_env(&args, &[("CCS_INJECT", inject.as_str())], &ls);
    same_rows(&ip, &ls, &stderr(&o));
}

/// In-process results equal the committed hashes; lockstep runs the same cycles over
/// real shared memory, so its rows equal them to the last bit, aborts included, and its
/// summary tells the same outcome.
#[test]
fn every_shipped_scenario_gives_the_committed_results_in_process_and_lockstep() {
    let tmp = tempfile::tempdir().unwrap();
    let mut hashes = BTreeMap::new();
    for (name, path) in shipped() {
        let (ip, ls) = (tmp.path().join(format!("{name}-ip")), tmp.path().join(format!("{name}-ls")));
        let ((ip_rc, _), (ls_rc, said)) = (run(&path, "in-process", &ip), run(&path, "lockstep", &ls));
        for file in ["trajectory.csv", "summary.json"] {
            hashes.insert(format!("{name}/{file}"), sha256(&ip.join(file)));
        }
        assert_eq!(ip_rc, ls_rc, "{name}: the exit codes differ: {said}");
        same_rows(&ip, &ls, &format!("{name}: {said}"));
        let (a, b) = (outcome_of(&summary(&ip)), outcome_of(&summary(&ls)));
        for (key, value) in &a {
            assert_eq!(Some(value), b.get(key), "{name}: summary.json's {key}");
        }
    }
    if std::env::var_os("CCS_BLESS").is_some() {
        let text: String = hashes.iter().map(|(file, hash)| format!("{hash}  {file}\n")).collect();
        std::fs::write(TABLE, text).unwrap();
        return;
    }
    let committed = read_table();
    for (file, hash) in &hashes {
        assert_eq!(committed.get(file), Some(hash), "{file} changed (CCS_BLESS=1 rewrites the table)");
    }
    assert_eq!(committed.len(), hashes.len(), "the table names scenarios that no longer ship");
}
