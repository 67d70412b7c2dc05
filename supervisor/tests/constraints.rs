//! Equality constraints and joint limits (issue 14) through `supervisor start`: the
//! three scenarios in all three modes, lockstep identical to in-process and replayed bit
//! for bit, their errors and margins in `summary.json`, and an abort that names an
//! equality constraint among the active set.

use crate::common::*;
use std::process::Command;

const SCENARIOS: [&str; 3] = ["wrap-oriented", "elbow", "limits"];

#[test]
fn lockstep_runs_are_bit_identical_to_in_process_and_replay_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    for name in SCENARIOS {
        let (a, b) = (tmp.path().join(format!("{name}-lockstep")), tmp.path().join(format!("{name}-ip")));
        let lockstep = start(&[name, "--mode", "lockstep"], &a);
        assert!(lockstep.status.success(), "{name}: {}", stderr(&lockstep));
        assert!(start(&[name, "--mode", "in-process"], &b).status.success());
        let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).unwrap();
        assert!(read(&a) == read(&b), "{name}: lockstep and in-process trajectories differ");
        let (s, t) = (summary(&a), summary(&b));
        assert_eq!(s["completed"], true, "{name}");
        assert_eq!(s["equality_constraints"], t["equality_constraints"], "{name}");
        assert_eq!(s["joint_limit_margins_rad"], t["joint_limit_margins_rad"], "{name}");
        assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty(), "{name} left files in /dev/shm");
        // The controller's law, re-run on every recorded state, gives every torque.
        let o = Command::new(SUPERVISOR).arg("replay").arg(&b).args(["--from", "csv"]).output().unwrap();
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(b.join("replay").join("replay.json")).unwrap())
                .unwrap();
        assert_eq!(r["identical"], true, "{name}: {r}");
    }
}

#[test]
fn summaries_give_each_equality_error_and_each_joint_margin() {
    let tmp = tempfile::tempdir().unwrap();
    for name in SCENARIOS {
        let dir = tmp.path().join(name);
        assert!(start(&[name, "--mode", "in-process"], &dir).status.success(), "{name}");
        let s = summary(&dir);
        assert_eq!(s["completed"], true, "{name}: {s}");
        assert!(s["max_active_constraints"].as_u64().unwrap() <= 2, "{name}");
        let equalities = s["equality_constraints"].as_array().cloned().unwrap_or_default();
        match name {
            "wrap-oriented" | "elbow" => {
                assert_eq!(equalities.len(), 1, "{name}: {s}");
                let e = &equalities[0];
                let (function, unit) = if name == "elbow" {
                    ("link 1's y at 1 m", "m")
                } else {
                    ("link 4's absolute angle", "rad")
                };
                assert_eq!((e["function"].as_str(), e["unit"].as_str()), (Some(function), Some(unit)));
                let (max, rms) = (e["error_max"].as_f64().unwrap(), e["error_rms"].as_f64().unwrap());
                // Tracked, not merely reported: within a few hundredths.
                assert!(0.0 < rms && rms <= max && max < 0.05, "{name}: {e}");
                assert!(s.get("joint_limit_margins_rad").is_none(), "{name}: no limits");
                // Held while the end-effector still tracks X_d.
                assert!(s["tracking_error_rms_m"].as_f64().unwrap() < 0.02, "{name}: {s}");
                // And drawn: Z against Z_d, below the end-effector's panels.
                let svg = std::fs::read_to_string(dir.join("tracking.svg")).unwrap();
                let title = format!("equality constraint Z1, {}", function.replace('\'', "&apos;"));
                assert!(svg.contains(&title), "{name}: no panel `{title}`");
            }
            _ => {
                assert!(equalities.is_empty());
                let m: Vec<f64> = s["joint_limit_margins_rad"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect();
                assert_eq!(m.len(), 4);
                // Joint 1 comes into its 0.1 rad layer and stays inside its range; the
                // free wrap passes the limit (controller/tests/equality.rs).
                assert!(0.0 < m[0] && m[0] < 0.1, "{m:?}");
                assert!(m[1..].iter().all(|&v| v > 0.1), "{m:?}");
                assert!(s["min_clearance_m"].as_f64().unwrap() > 0.0, "{s}");
            }
        }
    }
}

#[test]
fn a_short_realtime_run_tracks_its_equality() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("elbow", 1.0, tmp.path());
    let (o, out) = realtime_run(&scenario, tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&out);
    assert_eq!((s["mode"].as_str(), s["completed"].as_bool()), (Some("realtime"), Some(true)), "{s}");
    let e = &s["equality_constraints"][0];
    assert_eq!(e["function"], "link 1's y at 1 m");
    assert!(e["error_max"].as_f64().unwrap() < 0.05, "{e}");
}

/// wrap-oriented with a disk on its first two links at the start: its equality and
/// two obstacle constraints make c = 3 > r = 2, and the abort names all three.
#[test]
fn an_abort_names_the_equality_among_the_active_set() {
    let tmp = tempfile::tempdir().unwrap();
    let text =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../scenarios/wrap-oriented.toml"))
            .unwrap()
            + "\n[[disk]]\ncentre = { offset = [0.3, -0.3] }\nradius_m = 0.05\nsoi_radius_m = 0.5\n";
    let file = tmp.path().join("crowded.toml");
    std::fs::write(&file, text).unwrap();
    for mode in ["in-process", "lockstep"] {
        let dir = tmp.path().join(mode);
        let o = start(&[file.to_str().unwrap(), "--mode", mode], &dir);
        assert!(!o.status.success(), "{mode}: an abort is a failure");
        let s = summary(&dir);
        let why = s["abort_reason"].as_str().unwrap();
        assert!(why.starts_with("c > r: "), "{mode}: {why}");
        assert!(why.contains("link 4's absolute angle held"), "{mode}: {why}");
        assert!(why.contains("link 1 in obstacle 2's SOI"), "{mode}: {why}");
        assert_eq!(s["abort_time_s"], 0.0, "{mode}");
    }
}

/// A spatial arm holds an equality too: panda-wrap with the elbow's height (joint 4's
/// origin) held where it starts, a degree of the Panda's r = 4, in-process and lockstep
/// alike, drawn in `equalities.svg`; its URDF limits are constraints all the while.
#[test]
fn the_panda_holds_its_elbow_height_while_it_tracks_the_circle() {
    use arm_model::equality::KinematicFunction;
    use arm_model::links::Kinematics;
    use arm_model::spatial_scenario::SpatialScenario;
    let tmp = tempfile::tempdir().unwrap();
    let source = shortened("panda-wrap", 6.0, tmp.path());
    let s = SpatialScenario::load(&source).unwrap();
    let arm = s.spatial_arm::<7>().unwrap();
    let q0 = s.theta0::<7>();
    let elbow = KinematicFunction::PointCoordinate { link: 3, alpha: 0.0, axis: 2 };
    let z0 = elbow.evaluate(&arm.pose(&q0), &q0).z;
    let text = std::fs::read_to_string(&source).unwrap()
        + &format!("\n[[equality]]\npoint = {{ link = 4, alpha_m = 0.0, axis = \"z\" }}\ndesired = {{ offset = [{z0}] }}\n");
    std::fs::write(&source, text).unwrap();
    let (a, b) = (tmp.path().join("ip"), tmp.path().join("lockstep"));
    assert!(start(&[source.to_str().unwrap(), "--mode", "in-process"], &a).status.success());
    let o = start(&[source.to_str().unwrap(), "--mode", "lockstep"], &b);
    assert!(o.status.success(), "{}", stderr(&o));
    let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).unwrap();
    assert!(read(&a) == read(&b), "lockstep and in-process rows differ");
    let s = summary(&a);
    assert_eq!(s["completed"], true, "{s}");
    let e = &s["equality_constraints"][0];
    println!("elbow: {e}; end-effector after 1 s: {} m", s["tracking_error_max_after_1s_m"]);
    assert_eq!(e["function"], "link 4's z at 0 m");
    assert!(e["error_max"].as_f64().unwrap() < 0.02, "the elbow is held: {e}");
    assert!(s["tracking_error_max_after_1s_m"].as_f64().unwrap() < 0.05, "{s}");
    let margins = s["joint_limit_margins_rad"].as_array().unwrap();
    assert_eq!(margins.len(), 7);
    assert!(margins.iter().all(|m| m.as_f64().unwrap() > 0.0), "{margins:?}");
    assert_eq!(summary(&b)["equality_constraints"], s["equality_constraints"]);
    // Drawn in both modes: Z against Z_d.
    for dir in [&a, &b] {
        let svg = std::fs::read_to_string(dir.join("equalities.svg")).unwrap();
        assert!(svg.contains("equality constraint Z1, link 4&apos;s z at 0 m"), "{}", dir.display());
    }
    // A spatial run without equalities draws no such picture.
    let plain = tmp.path().join("plain");
    assert!(start(
        &[shortened("panda-sweep", 0.5, tmp.path()).to_str().unwrap(), "--mode", "in-process"],
        &plain
    )
    .status
    .success());
    assert!(!plain.join("equalities.svg").exists());
}

/// A summary rebuilt from the rows (`supervisor report DIR`, as after a killed
/// supervisor) gives the same equality errors and limit margins as the run's own.
#[test]
fn a_rebuilt_summary_keeps_the_equality_errors_and_limit_margins() {
    let tmp = tempfile::tempdir().unwrap();
    for name in ["elbow", "limits"] {
        let dir = tmp.path().join(name);
        assert!(start(&[name, "--mode", "lockstep"], &dir).status.success(), "{name}");
        let original = summary(&dir);
        std::fs::remove_file(dir.join("summary.json")).unwrap();
        let o = Command::new(SUPERVISOR).arg("report").arg(&dir).output().unwrap();
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let rebuilt = summary(&dir);
        assert_eq!(rebuilt["abort_reason"], "supervisor died", "{name}: rebuilt, not kept");
        for key in ["equality_constraints", "joint_limit_margins_rad"] {
            assert_eq!(rebuilt.get(key), original.get(key), "{name}: {key}");
        }
        assert!(
            rebuilt.get("equality_constraints").is_some() || rebuilt.get("joint_limit_margins_rad").is_some()
        );
    }
}

/// A copy of a shipped scenario whose controller is `structure = "centralized"`.
fn centralized(name: &str, dir: &std::path::Path) -> std::path::PathBuf {
    variant(name, "centralized", dir, |text| {
        text.replacen(
            "[controller.end_effector]",
            "[controller]\nstructure = \"centralized\"\n\n[controller.end_effector]",
            1,
        )
    })
}

/// The paper's centralized law, one (9)-(10) on Y = [X; Z] (issue 26): lockstep rows
/// are in-process rows, bit for bit, for the planar equality scenarios and the Panda's;
/// on the planar ones it tracks the equality better than a law per task does (elbow
/// 41.5 -> 19.8 mm, wrap-oriented 21.3 -> 14.4 mrad, when measured; an independent
/// reproduction found the same).
#[test]
fn the_centralized_law_runs_in_lockstep_as_in_process_and_tracks_the_planar_equalities_closer() {
    let tmp = tempfile::tempdir().unwrap();
    let equality_max =
        |d: &std::path::Path| summary(d)["equality_constraints"][0]["error_max"].as_f64().unwrap();
    for name in ["wrap-oriented", "elbow", "panda-elbow"] {
        let file = centralized(name, tmp.path());
        let (a, b, per_task) =
            (tmp.path().join("ip"), tmp.path().join("lockstep"), tmp.path().join("per-task"));
        assert!(start(&[file.to_str().unwrap(), "--mode", "in-process"], &a).status.success(), "{name}");
        let o = start(&[file.to_str().unwrap(), "--mode", "lockstep"], &b);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let read = |d: &std::path::Path| std::fs::read(d.join("trajectory.csv")).unwrap();
        assert!(read(&a) == read(&b), "{name}: lockstep and in-process rows differ");
        assert_eq!(summary(&a)["completed"], true, "{name}");
        assert!(start(&[name, "--mode", "in-process"], &per_task).status.success(), "{name}");
        assert!(read(&a) != read(&per_task), "{name}: the structure changes the run");
        let (central, per) = (equality_max(&a), equality_max(&per_task));
        println!("{name}: equality error max, centralized {central}, per task {per}");
        if name != "panda-elbow" {
            assert!(central < 0.8 * per, "{name}: centralized {central}, per task {per}");
        }
    }
}
