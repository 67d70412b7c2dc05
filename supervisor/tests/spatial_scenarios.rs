//! The shipped spatial scenarios (docs/architecture.md, "Spatial arms"; issue 13 item 6)
//! against their targets, run in one process: completed, every capsule clear of every
//! obstacle, tracking error at most 0.05 m after the first second; and what gravity does
//! when the driver does not compensate it.

use arm_model::builtin::builtin_spatial_names;
use arm_model::spatial_scenario::SpatialScenario;
use recording::results::{SpatialKeys, Summary};
use supervisor::in_process::simulate_spatial as simulate;

/// What only a spatial arm's summary has.
fn spatial(s: &Summary) -> &SpatialKeys {
    s.spatial.as_ref().expect("a spatial summary")
}

fn run(name: &str) -> Summary {
    let s = SpatialScenario::resolve(name).unwrap();
    let out = simulate(&s).unwrap();
    println!("{name}: {out:?}");
    out
}

#[test]
fn every_spatial_scenario_completes_clear_of_its_obstacles_and_on_its_path() {
    let names = builtin_spatial_names();
    assert_eq!(names, ["panda-wrap", "panda-sweep", "panda-gap", "panda-block", "panda-elbow"]);
    for name in names {
        let out = run(name);
        assert!(out.completed, "{name}: {:?}", out.abort_reason);
        let clearance = out.min_clearance_m.unwrap();
        assert!(clearance > 0.0, "{name}: clearance {clearance}");
        assert!(out.tracking_error_max_m <= 0.05, "{name}: error {}", out.tracking_error_max_m);
        // The obstacles matter: each scenario makes the arm avoid something.
        assert!(out.max_active_constraints >= 1, "{name}: no constraint was ever active");
        assert!(out.max_active_constraints <= out.redundancy);
        assert_eq!(out.redundancy, 4);
        // Within the Panda's range of motion, though nothing enforces it yet (issue 14).
        let margin = spatial(&out).min_joint_limit_margin_rad.unwrap();
        assert!(margin > 0.0, "{name}: a joint passed a limit by {}", -margin);
    }
}

/// panda-wrap without the driver's gravity compensation, its URDF's joint efforts (and
/// the scenario's cap) replaced by `effort` N m.
fn uncompensated(effort: Option<f64>) -> SpatialScenario {
    let mut text = include_str!("../../scenarios/panda-wrap.toml")
        .replace("gravity_compensation = true", "gravity_compensation = false");
    let mut urdf_text = include_str!("../../scenarios/arms/panda.urdf").to_string();
    if let Some(e) = effort {
        text = text.replace("torque_limit_nm = 87.0", &format!("torque_limit_nm = {e:?}"));
        for limit in ["87", "12"] {
            urdf_text = urdf_text.replace(&format!("effort=\"{limit}\""), &format!("effort=\"{e}\""));
        }
    }
    let urdf = |p: &str| (p == "arms/panda.urdf").then(|| urdf_text.clone());
    let s = SpatialScenario::from_toml(&text, "panda-wrap (uncompensated)", urdf).unwrap();
    assert!(!s.arm.gravity_compensation);
    s
}

/// docs/architecture.md, "Spatial arms", item 5: the paper's law alone picks up the
/// end-effector's share of gravity, but without the driver's compensation joint 2's
/// limit constraint asks for more than the joint's 87 N m (130 N m at 1.789 s): the
/// torque guard stops the arm, and the braked arm, uncompensated, falls past the limit.
#[test]
fn without_the_drivers_gravity_compensation_the_guard_stops_the_arm_and_it_falls_past_a_limit() {
    let out = simulate(&uncompensated(None)).unwrap();
    println!("uncompensated: {out:?}");
    let with = run("panda-wrap");
    assert!(spatial(&out).start_error_max_m > 3.0 * spatial(&with).start_error_max_m, "{out:?}");
    assert!(
        !out.completed && out.abort_reason.as_deref().is_some_and(|r| r.contains("over the limit")),
        "{out:?}"
    );
    assert!((out.abort_time_s.unwrap() - 1.809).abs() < 1e-9, "{out:?}");
    assert!(spatial(&out).min_joint_limit_margin_rad.unwrap() < 0.0, "{out:?}");
}

/// The same arm with limits the guard never reaches: the limit constraint holds joint 2
/// (0.059 rad to spare when measured) at up to 223 N m, so the fall above is the guard's
/// stop, not the law's failure.
#[test]
fn without_compensation_or_a_guard_in_reach_the_limit_constraint_holds_the_arm() {
    let out = simulate(&uncompensated(Some(10_000.0))).unwrap();
    println!("uncompensated, limits out of reach: {out:?}");
    assert!(out.completed, "{out:?}");
    let margins = out.joint_limit_margins_rad.clone().unwrap();
    assert!(margins.iter().all(|m| *m > 0.0), "{margins:?}");
    assert!((margins[1] - 0.059).abs() < 0.001, "joint 2's margin: {margins:?}");
    assert!(out.peak_torque_nm > 130.0, "more than joint 2's 87 N m: {out:?}");
}

/// `supervisor start` takes a spatial scenario in-process and writes its summary, its
/// rows and its picture; its replay reads the rows from `trajectory.csv` and from
/// `run.mcap`, each bit for bit; `report` redraws the picture and rebuilds a lost
/// summary from the rows.
#[test]
fn supervisor_start_runs_a_spatial_scenario_in_process_and_replay_reads_its_rows() {
    let supervisor = env!("CARGO_BIN_EXE_supervisor");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sweep");
    let run = std::process::Command::new(supervisor)
        .args(["start", "panda-sweep", "--mode", "in-process", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["completed"], true);
    assert_eq!((summary["joints"].as_u64(), summary["redundancy"].as_u64()), (Some(7), Some(4)));
    let rows = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert_eq!(rows.lines().count(), 1 + 10_000, "a header and one row per cycle");
    // A planar run's columns, with z and z_d: one format for both kinds.
    let header = rows.lines().next().unwrap();
    assert_eq!(header.split(',').count(), 1 + 3 * 7 + 6 + 4);
    assert!(
        header.ends_with(",x,y,z,x_d,y_d,z_d,active_constraints,min_clearance_m,min_clearance_link,tracking")
    );
    let svg = std::fs::read_to_string(out.join("configurations.svg")).unwrap();
    assert!(svg.contains("top (x-y)") && svg.contains("side (x-z)"));
    // The page a person reads first, as a planar run's: the outcome, the errors after
    // the first second, the arm's model, the pictures.
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("Completed: 10 000 cycles"), "{html}");
    assert!(html.contains("tracking error after 1 s") && html.contains("7 joints"), "{html}");
    assert!(html.contains("<img src=\"configurations.svg\""), "{html}");

    assert!(out.join("run.mcap").exists());

    let replay = |from: &str| {
        std::process::Command::new(supervisor).args(["replay", "--from", from]).arg(&out).output().unwrap()
    };
    for from in ["csv", "mcap"] {
        let read = replay(from);
        assert!(read.status.success(), "{from}: {}", String::from_utf8_lossy(&read.stderr));
        let said = String::from_utf8_lossy(&read.stdout);
        assert!(said.contains("10000 cycles") && said.contains("every torque bit for bit"), "{from}: {said}");
    }
    // `report` draws the picture again from the rows, the same to the byte...
    let report = || std::process::Command::new(supervisor).arg("report").arg(&out).output().unwrap();
    let o = report();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(std::fs::read_to_string(out.join("configurations.svg")).unwrap(), svg);
    assert_eq!(std::fs::read_to_string(out.join("index.html")).unwrap(), html);
    // ...and, when the supervisor died before writing it, rebuilds summary.json from
    // the rows and run.json: what the rows decide is the run's own.
    std::fs::remove_file(out.join("summary.json")).unwrap();
    let o = report();
    let said = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success() && said.contains("rebuilt it from run.json and 10000 rows"), "{said}");
    let rebuilt: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(rebuilt["abort_reason"], "supervisor died");
    for key in
        ["cycles", "tracking_error_max_m", "tracking_error_rms_m", "min_clearance_m", "min_clearance_link"]
            .into_iter()
            .chain(["max_active_constraints", "peak_torque_nm", "joint_limit_margins_rad", "mode", "joints"])
    {
        assert_eq!(rebuilt[key], summary[key], "{key}");
    }
}

/// `panda-wrap` with five spheres on five of its links (r = 4): c > r at once.
fn five_spheres() -> String {
    let mut text = include_str!("../../scenarios/panda-wrap.toml").to_string();
    for centre in
        [[-0.068, 0.1, 0.476], [-0.1, 0.1, 0.636], [0.13, 0.1, 0.70], [0.36, 0.1, 0.76], [0.45, 0.1, 0.69]]
    {
        text += &format!(
            "\n[[sphere]]\ncentre = {{ offset = [{}, {}, {}] }}\nradius_m = 0.02\nsoi_radius_m = 0.15\n",
            centre[0], centre[1], centre[2]
        );
    }
    text
}

/// c > r aborts a spatial run as a planar one: five spheres on five links of the Panda
/// (r = 4) at the start; the arm is braked, the reason named.
#[test]
fn more_active_constraints_than_the_redundancy_abort_a_spatial_run() {
    let text = five_spheres();
    let urdf = |p: &str| {
        (p == "arms/panda.urdf").then(|| include_str!("../../scenarios/arms/panda.urdf").to_string())
    };
    let s = SpatialScenario::from_toml(&text, "five-spheres", urdf).unwrap();
    let out = simulate(&s).unwrap();
    assert!(!out.completed);
    let said = out.abort_reason.clone().expect("aborted");
    assert!(said.contains("redundancy") || said.contains("r = 4"), "{said}");
    assert_eq!(out.abort_time_s, Some(0.0), "at the first cycle");
    assert!(out.max_active_constraints > 4, "{out:?}");
    assert!(out.cycles < s.cycles(), "braked to rest, not run to its end");
}

/// A spatial in-process run ends in order on SIGTERM, as a planar one does (one loop
/// serves both): the task aborted, named, the arm braked to rest, the files written.
#[test]
fn sigterm_ends_a_spatial_in_process_run_in_order() {
    use crate::common::{complete_lines, spawn_start, stderr, summary, wait_for_rows};
    use std::time::Duration;
    let tmp = tempfile::tempdir().unwrap();
    let long = crate::common::shortened("panda-wrap", 600.0, tmp.path());
    let dir = tmp.path().join("run");
    let sup = spawn_start(&[long.to_str().unwrap(), "--mode", "in-process"], &dir);
    assert!(wait_for_rows(&dir, Duration::from_secs(60)), "no rows on disk");
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: plain kill(2) of a process this test spawned and has not reaped.
    assert_eq!(unsafe { libc::kill(sup.id() as i32, libc::SIGTERM) }, 0);
    let o = sup.wait_with_output().unwrap();
    assert!(!o.status.success(), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["abort_reason"], "interrupted by SIGTERM", "{s}");
    assert_eq!(s["completed"], false);
    let lines = complete_lines(&dir);
    assert_eq!(lines.len() as u64 - 1, s["cycles"].as_u64().unwrap());
    let header: Vec<&str> = lines[0].split(',').collect();
    let last: Vec<&str> = lines[lines.len() - 1].split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap_or_else(|| panic!("{name}"));
    let value = |name: &str| last[column(name)].parse::<f64>().unwrap();
    assert_eq!(value("tracking"), 0.0, "the last row is braking, not tracking");
    // At rest, not at the end of the longest braking time: a brake the wrist can take
    // in one period (scenarios/panda-wrap.toml, brake_damping_nms).
    for j in 1..=7 {
        let rate = value(&format!("theta_dot_{j}"));
        assert!(rate.abs() < 2e-3, "joint {j} not at rest: {rate}");
    }
    let braked = value("t") - s["abort_time_s"].as_f64().unwrap();
    assert!(braked < 5.0, "braked {braked} s");
    assert!(dir.join("configurations.svg").exists());
}
