//! `[avoidance] enabled = false` (issue 25): the arm tracks with no constraint force, the
//! clearances are still measured, and the summary says the obstacles were not avoided.

use crate::common::*;

#[test]
fn with_avoidance_off_wrap_runs_through_its_disk_and_the_summary_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let off = unavoided("wrap", tmp.path());
    let (a, b, on) = (tmp.path().join("lockstep"), tmp.path().join("ip"), tmp.path().join("on"));
    let lockstep = start(&[off.to_str().unwrap(), "--mode", "lockstep"], &a);
    assert!(lockstep.status.success(), "{}", stderr(&lockstep));
    assert!(String::from_utf8_lossy(&lockstep.stdout).contains("avoidance off"), "the line says it");
    let ip = start(&[off.to_str().unwrap(), "--mode", "in-process"], &b);
    assert!(ip.status.success(), "{}", stderr(&ip));
    let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert!(read(&a) == read(&b), "lockstep and in-process trajectories differ");

    let s = summary(&b);
    assert_eq!(s["completed"], true);
    assert_eq!(s["avoidance"], false);
    // No obstacle is ever a constraint, so nothing keeps the arm out of the disk.
    assert_eq!(s["max_active_constraints"], 0, "{s}");
    let clearance = s["min_clearance_m"].as_f64().unwrap();
    assert!(clearance < -0.1, "the arm went into the disk: min clearance {clearance} m");
    assert!(std::fs::read_to_string(b.join("index.html")).unwrap().contains("measured, not avoided"));

    // The same scenario with avoidance on keeps clear, and its summary has no such key.
    assert!(start(&["wrap", "--mode", "in-process"], &on).status.success());
    let s = summary(&on);
    assert!(s.get("avoidance").is_none(), "{s}");
    assert!(s.get("phases").is_none(), "a completed run has one phase, and no such key: {s}");
    assert!(s["min_clearance_m"].as_f64().unwrap() > 0.0);
    assert!(s["max_active_constraints"].as_u64().unwrap() > 0);
}
