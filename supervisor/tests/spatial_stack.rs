//! Spatial arms on the three-process stack (docs/architecture.md, "Spatial arms";
//! issue 13): the plant with the Panda's URDF dynamics and the controller with its
//! capsules, over real iceoryx2 shared memory, with spheres and boxes in 3-D on the
//! wire. Lockstep runs equal in-process ones row for row; a realtime run meets the
//! targets; c > r aborts with the arm braked; nothing is left in the shared-memory
//! directory.

use crate::common::{self, start, stderr, summary, LOOSEST_TOLERANCE};
use std::path::Path;

fn rows(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("trajectory.csv")).expect("trajectory.csv written")
}

/// A shipped spatial scenario shortened to `duration_s`, with its arm beside it, and
/// changed by `edit`.
fn scenario_file(dir: &Path, name: &str, duration_s: f64, edit: impl Fn(String) -> String) -> String {
    let path = common::shortened(name, duration_s, dir);
    std::fs::write(&path, edit(std::fs::read_to_string(&path).unwrap())).unwrap();
    path.display().to_string()
}

#[test]
fn a_spatial_lockstep_run_equals_in_process_row_for_row_and_replays() {
    let dir = tempfile::tempdir().unwrap();
    // Every shipped scenario's rows are compared in `golden.rs`; here, what a spatial
    // lockstep run adds, and its replay.
    let name = "panda-gap";
    let (ip, ls) = (dir.path().join(format!("{name}-ip")), dir.path().join(format!("{name}-ls")));
    let o = start(&[name, "--mode", "in-process"], &ip);
    assert!(o.status.success(), "{name}: {}", stderr(&o));
    let o = start(&[name, "--mode", "lockstep"], &ls);
    assert!(o.status.success(), "{name}: {}", stderr(&o));
    let (a, b) = (rows(&ip), rows(&ls));
    assert!(a.lines().count() > 10_000, "{name}: {} rows", a.lines().count());
    assert!(a == b, "{name}: the lockstep rows differ from the in-process ones");
    let s = summary(&ls);
    assert_eq!((s["mode"].as_str(), s["completed"].as_bool()), (Some("lockstep"), Some(true)), "{name}");
    assert!(s["latency_us"]["rtt"]["count"].as_u64() >= Some(10_000), "{name}: {}", s["latency_us"]);
    // The run's copy holds what its processes loaded: the scenario and its arm.
    assert!(std::fs::read_to_string(ls.join("scenario.toml")).unwrap().contains("urdf = \"arm.urdf\""));
    assert!(ls.join("arm.urdf").exists() && ls.join("configurations.svg").exists());
    // run.json, written before the run starts, as a planar run's.
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ls.join("run.json")).unwrap()).unwrap();
    assert_eq!((info["mode"].as_str(), info["links"].as_u64()), (Some("lockstep"), Some(7)), "{info}");
    assert_eq!(info["run_id"], summary(&ls)["run_id"], "{info}");
    // A recorded run's states through this build's controller: every torque as recorded
    // (from run.mcap, which a replay takes when the run has one).
    let ls = dir.path().join("panda-gap-ls");
    let replay = replay(&ls);
    assert_eq!(replay["identical"], true, "{replay}");
    assert_eq!(replay["source"], "run.mcap", "{replay}");
    assert_eq!(replay["cycles"].as_u64(), Some(12_000));
    // A damaged record is named, not replayed.
    let text = rows(&ls).replacen(",1\n", ",yes\n", 1);
    std::fs::write(ls.join("trajectory.csv"), text).unwrap();
    let o = std::process::Command::new(common::SUPERVISOR)
        .args(["replay", "--from", "csv"])
        .arg(&ls)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("line 2: tracking is `yes`"), "{}", stderr(&o));
}

/// `supervisor replay DIR`, and its replay.json.
fn replay(dir: &Path) -> serde_json::Value {
    let o = std::process::Command::new(common::SUPERVISOR).arg("replay").arg(dir).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_str(&std::fs::read_to_string(dir.join("replay/replay.json")).unwrap()).unwrap()
}

/// The driver contract holds for a 7-joint arm: the simulator started by hand as an
/// external driver runs a spatial scenario as the spawned one does, row for row.
#[test]
fn the_simulator_drives_a_spatial_run_as_an_external_driver() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario_file(dir.path(), "panda-sweep", 1.0, |t| t);
    let run = transport::RunDomain::new_unique().run_id().to_string();
    common::require_peers();
    let plant = Path::new(common::SUPERVISOR).parent().unwrap().join("plant");
    let mut driver = std::process::Command::new(plant)
        .args(["--run", &run, "--mode", "lockstep", "--scenario", &file])
        .stdin(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let external = dir.path().join("external");
    let o = start(&[&file, "--mode", "lockstep", "--driver", "external", "--run", &run], &external);
    let left = driver.wait().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(left.success(), "the driver left on the stop command");
    let s = summary(&external);
    assert_eq!(
        (s["driver"].as_str(), s["completed"].as_bool(), s["cycles"].as_u64()),
        (Some("external"), Some(true), Some(1000))
    );
    let spawned = dir.path().join("spawned");
    assert!(start(&[&file, "--mode", "lockstep"], &spawned).status.success());
    assert!(rows(&external) == rows(&spawned), "external and spawned simulator rows differ");
    assert!(transport::domain::shm_files_of(&run).is_empty(), "{:?}", transport::domain::shm_files_of(&run));
}

#[test]
fn a_realtime_spatial_run_tracks_clear_of_its_obstacles() {
    let dir = tempfile::tempdir().unwrap();
    // Four seconds of panda-gap: the forearm in the gap from about 1.5 s on.
    let file = scenario_file(dir.path(), "panda-gap", 4.0, |t| t);
    let out = dir.path().join("rt");
    let o = start(&[&[&file[..], "--mode", "realtime"][..], &LOOSEST_TOLERANCE].concat(), &out);
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&out);
    println!("{s}");
    assert_eq!((s["mode"].as_str(), s["completed"].as_bool()), (Some("realtime"), Some(true)));
    assert_eq!(s["cycles"].as_u64(), Some(4000));
    assert!(s["min_clearance_m"].as_f64().unwrap() > 0.0, "{s}");
    assert!(s["tracking_error_max_after_1s_m"].as_f64().unwrap() <= 0.05, "{s}");
    assert!(s["max_active_constraints"].as_u64().unwrap() >= 1, "{s}");
    assert!(s["latency_us"]["rtt"]["p50"].as_f64().unwrap() > 0.0, "{s}");
    assert!(out.join("latency").exists());
}

#[test]
fn more_constraints_than_the_redundancy_abort_a_lockstep_spatial_run_braked() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario_file(dir.path(), "panda-wrap", 12.0, |mut t| {
        for c in [
            [-0.068, 0.1, 0.476],
            [-0.1, 0.1, 0.636],
            [0.13, 0.1, 0.70],
            [0.36, 0.1, 0.76],
            [0.45, 0.1, 0.69],
        ] {
            t += &format!(
                "\n[[sphere]]\ncentre = {{ offset = [{}, {}, {}] }}\nradius_m = 0.02\nsoi_radius_m = 0.15\n",
                c[0], c[1], c[2]
            );
        }
        t
    });
    let out = dir.path().join("ls");
    let o = start(&[&file, "--mode", "lockstep"], &out);
    assert!(!o.status.success(), "a run with c > r must not succeed");
    let s = summary(&out);
    assert_eq!(s["completed"], false);
    assert_eq!(s["abort_time_s"].as_f64(), Some(0.0), "{s}");
    let why = s["abort_reason"].as_str().unwrap();
    assert!(why.contains("r = 4"), "{why}");
    // Braked to rest, not run to its end; the last row is at rest and not tracking.
    let text = rows(&out);
    let last = text.lines().last().unwrap();
    assert!(text.lines().count() < 12_000, "{} rows", text.lines().count());
    assert!(last.ends_with(",0"), "{last}");
    assert!(stderr(&o).contains("aborted"), "{}", stderr(&o));
}
