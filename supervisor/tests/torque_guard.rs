//! The plant's torque guard stops the arm alike in every mode: a torque limit the law
//! soon exceeds (`wrap` at 150 N m, the Panda without the driver's gravity
//! compensation) is held for the run's tolerance, then the plant makes its safe stop,
//! and the run aborts naming the rejected torques, in the same cycle in-process,
//! lockstep and (when no deadline was missed before it) realtime.

use crate::common::{self, start, stderr, summary};
use serde_json::Value;
use std::path::Path;

/// A shipped scenario shortened to `duration_s`, changed by `edit`.
fn scenario(dir: &Path, name: &str, duration_s: f64, edit: (&str, &str)) -> String {
    let path = common::shortened(name, duration_s, dir);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(edit.0), "{name} has `{}`", edit.0);
    std::fs::write(&path, text.replace(edit.0, edit.1)).unwrap();
    path.display().to_string()
}

fn aborted_by_the_guard(dir: &Path, mode: &str, s: &Value) -> f64 {
    assert_eq!(s["completed"], false, "{mode}: {s}");
    let why = s["abort_reason"].as_str().unwrap_or_default();
    assert!(why.contains("plant rejected torques over the limit and made a safe stop"), "{mode}: {why}");
    assert!(dir.join("trajectory.csv").exists());
    s["abort_time_s"].as_f64().expect("an abort time")
}

fn the_guard_stops_alike_in_every_mode(name: &str, duration_s: f64, edit: (&str, &str)) {
    let tmp = tempfile::tempdir().unwrap();
    let file = scenario(tmp.path(), name, duration_s, edit);
    let (mut at, mut said) = (Vec::new(), String::new());
    for mode in ["in-process", "lockstep"] {
        let dir = tmp.path().join(mode);
        let o = start(&[&file, "--mode", mode], &dir);
        said = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{name} {mode}: {said}");
        at.push(aborted_by_the_guard(&dir, mode, &summary(&dir)));
    }
    assert_eq!(at[0], at[1], "{name}: in-process and lockstep abort in the same cycle");
    let rows = |mode: &str| std::fs::read_to_string(tmp.path().join(mode).join("trajectory.csv")).unwrap();
    let (a, b) = (rows("in-process"), rows("lockstep"));
    let first = a.lines().zip(b.lines()).position(|(x, y)| x != y);
    assert!(
        a == b,
        "{name}: the brake phases differ ({} and {} rows; first at row {first:?}: {:?} vs {:?}); lockstep said: {said}",
        a.lines().count(),
        b.lines().count(),
        first.and_then(|i| a.lines().nth(i)),
        first.and_then(|i| b.lines().nth(i)),
    );

    let dir = tmp.path().join("realtime");
    let o = start(&[&file], &dir);
    let s = summary(&dir);
    assert_eq!(o.status.code(), Some(1), "{name} realtime: {}", stderr(&o));
    let realtime_at = aborted_by_the_guard(&dir, "realtime", &s);
    // With no deadline missed a realtime run sees the same states, so it stops at the
    // same cycle. A missed one is held with the last good torque: the path differs from
    // there, and the law crosses the limit at another cycle (the guard still stops it,
    // named, as asserted above).
    if s["deadline_misses"] == 0 {
        assert_eq!(realtime_at, at[1], "{name}: realtime stopped at another cycle: {s}");
    }
}

#[test]
fn a_planar_arm_over_its_torque_limit_is_stopped_in_the_same_cycle_in_every_mode() {
    the_guard_stops_alike_in_every_mode("wrap", 0.5, ("torque_limit_nm = 1000.0", "torque_limit_nm = 150.0"));
}

/// The run's tolerance (`--max-missed`) is the guard's in every mode: 5 cycles of
/// rejected torque stop the arm 15 cycles sooner than the default 20.
#[test]
fn the_users_tolerance_is_the_guards_in_process_and_in_lockstep() {
    let tmp = tempfile::tempdir().unwrap();
    let file = scenario(tmp.path(), "wrap", 0.5, ("torque_limit_nm = 1000.0", "torque_limit_nm = 150.0"));
    let abort_at = |mode: &str, tolerance: &str| {
        let dir = tmp.path().join(format!("{mode}-{tolerance}"));
        let o = start(&[&file, "--mode", mode, "--max-missed", tolerance], &dir);
        assert_eq!(o.status.code(), Some(1), "{mode}: {}", stderr(&o));
        aborted_by_the_guard(&dir, mode, &summary(&dir))
    };
    let (ip, ls) = (abort_at("in-process", "5"), abort_at("lockstep", "5"));
    assert_eq!(ip, ls);
    let default = abort_at("in-process", "20");
    assert!(((default - ip) - 0.015).abs() < 1e-9, "{ip} s with 5, {default} s with 20");
}

#[test]
fn the_uncompensated_panda_is_stopped_in_the_same_cycle_in_every_mode() {
    the_guard_stops_alike_in_every_mode(
        "panda-wrap",
        2.5,
        ("gravity_compensation = true", "gravity_compensation = false"),
    );
}
