//! Obstacles on constant-velocity paths, end to end (README.md, "Scenarios"): `closing-disks`
//! drives three small disks onto links 1-3 until c = 3 > r = 2, and every mode aborts
//! at the very cycle of its trajectory where that first holds, the arm then braking.

use crate::common::*;

#[test]
fn closing_disks_abort_at_the_cycle_c_exceeds_r_in_every_mode() {
    let tmp = tempfile::tempdir().unwrap();
    let mut abort_at = Vec::new();
    for mode in ["in-process", "lockstep", "realtime"] {
        let dir = tmp.path().join(mode);
        let o = start(&["closing-disks", "--mode", mode], &dir);
        let err = stderr(&o);
        assert!(!o.status.success(), "{mode}: an abort exits non-zero");
        assert!(err.contains("c > r: 3 active constraints exceed the redundancy r = 2"), "{mode}: {err}");
        let s = summary(&dir);
        assert_eq!(s["max_active_constraints"], 3, "{mode}");
        let t_abort = s["abort_time_s"].as_f64().unwrap();
        let rows = active_by_row(&dir);
        let first = rows.iter().find(|(_, c)| *c >= 3).expect("a row with c = 3");
        assert_eq!(first.0, t_abort, "{mode}: the abort is at the first cycle with c = 3");
        assert!(rows.iter().take_while(|(t, _)| *t < t_abort).all(|(_, c)| *c <= 2), "{mode}");
        assert!(t_abort > 0.5 && t_abort < 6.0, "{mode}: {t_abort} s");
        abort_at.push(t_abort);
    }
    // Lockstep is in-process, bit for bit, so the cycle is the same one.
    assert_eq!(abort_at[0], abort_at[1], "{abort_at:?}");
}

/// An aborted run's summary tells the tracking before the abort from the braking after
/// it (issue 26): closing-disks keeps clear of its disks while it tracks (c at most 2),
/// and only while the arm brakes do the disks, which close on, reach it (c = 3 at the
/// abort, clearance below 0). The phases split the rows between them; lockstep's are
/// in-process's; a rebuilt summary has them too; index.html shows both.
#[test]
fn an_aborted_runs_summary_gives_its_tracking_and_braking_phases_apart() {
    let tmp = tempfile::tempdir().unwrap();
    let (ip, ls) = (tmp.path().join("in-process"), tmp.path().join("lockstep"));
    assert!(!start(&["closing-disks", "--mode", "in-process"], &ip).status.success());
    assert!(!start(&["closing-disks", "--mode", "lockstep"], &ls).status.success());
    let s = summary(&ip);
    let (tracking, braking) = (&s["phases"]["tracking"], &s["phases"]["braking"]);
    let f = |v: &serde_json::Value| v.as_f64().unwrap();
    assert_eq!(
        tracking["cycles"].as_u64().unwrap() + braking["cycles"].as_u64().unwrap(),
        s["cycles"].as_u64().unwrap()
    );
    assert_eq!(f(&tracking["from_s"]), 0.0);
    assert_eq!(f(&braking["from_s"]), f(&s["abort_time_s"]), "braking from the abort's cycle");
    assert!(tracking["max_active_constraints"].as_u64().unwrap() <= 2, "{s}");
    assert_eq!(braking["max_active_constraints"], 3);
    assert!(f(&tracking["min_clearance_m"]) > 0.0, "clear while tracking: {s}");
    assert!(f(&braking["min_clearance_m"]) < 0.0, "the disks reach the braked arm: {s}");
    assert_eq!(
        f(&braking["min_clearance_m"]),
        f(&s["min_clearance_m"]),
        "the run's closest is the braking one"
    );
    assert_eq!(s["phases"], summary(&ls)["phases"], "lockstep is in-process");
    let page = std::fs::read_to_string(ip.join("index.html")).unwrap();
    assert!(page.contains("while tracking") && page.contains("while braking"));
    // Rebuilt from trajectory.csv, as for a supervisor that died: the same phases.
    std::fs::remove_file(ip.join("summary.json")).unwrap();
    let o = std::process::Command::new(SUPERVISOR).arg("report").arg(&ip).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&ip)["phases"], s["phases"]);
}
