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
