//! The MuJoCo driver (drivers/mujoco): a physics engine written elsewhere as the plant,
//! behind the driver contract, and its measure of the clearance as a ground truth from
//! outside the stack (issue 25).

use super::*;

/// The MuJoCo driver on `run` in `mode`, writing what it measured to `out`/mujoco.json.
fn mujoco_driver(run: &str, scenario: &Path, mode: &str, out: &Path) -> DriverProcess {
    python_script(
        "drivers/mujoco/mujoco_driver.py",
        run,
        scenario,
        mode,
        &["--out".as_ref(), out.as_os_str()],
    )
}

/// What a run with the MuJoCo driver as its plant gave.
struct MujocoRun {
    /// The supervisor's summary.json.
    summary: serde_json::Value,
    /// The driver's mujoco.json.
    measured: serde_json::Value,
    dir: PathBuf,
}

/// `scenario` with the MuJoCo driver as its plant in `mode` (and `more` arguments to
/// the supervisor), into `tmp`/mujoco; it must complete its `cycles`.
fn mujoco_run(scenario: &Path, mode: &str, more: &[&str], cycles: u64, tmp: &Path) -> MujocoRun {
    let run = fresh_run();
    let dir = tmp.join("mujoco");
    let mut driver = mujoco_driver(&run, scenario, mode, &dir);
    let args =
        [&[scenario.to_str().unwrap(), "--driver", "external", "--run", &run, "--mode", mode], more].concat();
    let o = start(&args, &dir);
    assert!(o.status.success(), "{}", stderr(&o));
    // Waited for, not killed: it writes mujoco.json as it leaves.
    assert!(driver.0.wait().unwrap().success(), "the driver left on the stop command");
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
    let summary = summary(&dir);
    assert_eq!((summary["completed"].as_bool(), summary["cycles"].as_u64()), (Some(true), Some(cycles)));
    let measured = serde_json::from_str(&std::fs::read_to_string(dir.join("mujoco.json")).unwrap()).unwrap();
    MujocoRun { summary, measured, dir }
}

impl MujocoRun {
    /// MuJoCo's smallest arm-obstacle distance less the supervisor's min clearance, m.
    fn distance_less_clearance(&self) -> f64 {
        let f = |v: &serde_json::Value| v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"));
        f(&self.measured["min_distance_m"]) - f(&self.summary["min_clearance_m"])
    }

    fn contacts(&self) -> u64 {
        self.measured["contacts"].as_u64().unwrap()
    }
}

/// The same scenario in-process with the Rust plant: the largest difference of any joint
/// angle in any row from the MuJoCo run's.
fn largest_difference_from_rust(scenario: &Path, mujoco: &MujocoRun, tmp: &Path) -> f64 {
    let rust = tmp.join("rust");
    let r = start(&[scenario.to_str().unwrap(), "--mode", "in-process"], &rust);
    assert!(r.status.success(), "{}", stderr(&r));
    let (mujoco, rust) = (joint_angles(&mujoco.dir), joint_angles(&rust));
    assert_eq!(mujoco.len(), rust.len());
    mujoco
        .iter()
        .zip(&rust)
        .flat_map(|(a, b)| a.iter().zip(b).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max)
}

/// MuJoCo, a physics engine written elsewhere, as the plant: the arm MuJoCo builds from
/// wrap's links (hinges about z, thin rods, the friction as damping, RK4 at the run's
/// period) moves as the Rust plant's to rounding, cycle for cycle, with this stack's
/// controller closing the loop in lockstep for 14 000 cycles (1.5e-15 rad when measured).
/// MuJoCo finds no contact, and its smallest distance is the supervisor's min clearance
/// less the links' 1 um capsule radius (a planar link is a segment to the stack).
#[test]
fn the_mujoco_driver_drives_wrap_as_the_rust_plant_does() {
    let gap = lockstep_beside_rust("wrap", 14_000);
    assert!((gap + 1e-6).abs() < 1e-9, "MuJoCo's distance less the supervisor's clearance: {gap:e} m");
}

/// `name` in lockstep with the MuJoCo driver, which must find no contact and measure
/// every cycle, beside the Rust plant's run of it: under 1e-9 rad apart in every row.
/// Returns MuJoCo's smallest distance less the supervisor's min clearance.
fn lockstep_beside_rust(name: &str, cycles: u64) -> f64 {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let scenario = repo().join(format!("scenarios/{name}.toml"));
    let run = mujoco_run(&scenario, "lockstep", &[], cycles, tmp.path());
    let largest = largest_difference_from_rust(&scenario, &run, tmp.path());
    assert!(
        largest < 1e-9,
        "{name}: the largest joint-angle difference from the Rust plant is {largest:e} rad"
    );
    assert_eq!(run.contacts(), 0, "{name}: {}", run.measured);
    assert_eq!(run.measured["cycles_measured"], cycles, "every cycle against its own obstacle set");
    run.distance_less_clearance()
}

/// The Panda as MuJoCo compiles its URDF (the scenario's friction as damping, no hard
/// joint stops, gravity compensated by MuJoCo's own bias force) moves as the Rust
/// plant's Panda to rounding over panda-wrap's 12 000 cycles (2.5e-14 rad when measured),
/// and MuJoCo's capsules on its links come exactly as close to the sphere as the
/// supervisor says (the same to the last bit when measured).
#[test]
fn the_mujoco_driver_drives_the_panda_from_its_urdf_as_the_rust_plant_does() {
    let gap = lockstep_beside_rust("panda-wrap", 12_000);
    assert!(gap.abs() < 1e-9, "MuJoCo's distance less the supervisor's clearance: {gap:e} m");
}

/// With avoidance off the arm goes into the obstacle, and MuJoCo says so: contacts, and
/// a penetration as deep as the supervisor's most negative clearance.
fn unavoided_contacts(name: &str, cycles: u64) {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let run = mujoco_run(&unavoided(name, tmp.path()), "lockstep", &[], cycles, tmp.path());
    assert_eq!(run.summary["avoidance"], false);
    assert!(run.contacts() > 0, "{name}: {}", run.measured);
    let deepest = run.measured["deepest_penetration_m"].as_f64().unwrap();
    let clearance = run.summary["min_clearance_m"].as_f64().unwrap();
    assert!(deepest > 0.01, "{name}: {}", run.measured);
    assert!((deepest + clearance).abs() < 1e-5, "{name}: penetration {deepest} m, clearance {clearance} m");
}

#[test]
fn with_avoidance_off_mujoco_finds_wraps_arm_inside_the_disk() {
    unavoided_contacts("wrap", 14_000);
}

/// panda-block, not panda-wrap: panda-wrap's sphere is beside the arm's path, and with
/// avoidance off its forearm passes it 48 mm clear (93 mm with avoidance), as MuJoCo
/// measures too; panda-block's sphere is in the way.
#[test]
fn with_avoidance_off_mujoco_finds_the_pandas_forearm_inside_the_sphere() {
    unavoided_contacts("panda-block", 12_000);
}

/// Realtime, 1 ms absolute deadlines: wrap and panda-wrap (3 s of each) complete with
/// the MuJoCo driver as their plant, it measures every cycle it ran and finds no
/// contact, and its smallest distance is the supervisor's clearance to within 1 mm.
/// The loosest miss tolerance, once each (README, "The miss tolerance").
#[test]
fn the_mujoco_driver_completes_wrap_and_panda_wrap_in_realtime() {
    let _turn = one_driver_at_a_time();
    for name in ["wrap", "panda-wrap"] {
        let tmp = tempfile::tempdir().unwrap();
        let scenario = shortened(name, 3.0, tmp.path());
        let run = mujoco_run(&scenario, "realtime", &LOOSEST_TOLERANCE, 3_000, tmp.path());
        assert_eq!(run.summary["mode"], "realtime");
        assert_eq!(run.contacts(), 0, "{name}: {}", run.measured);
        let m = &run.measured;
        let seen = m["cycles_measured"].as_u64().unwrap() + m["cycles_unmeasured"].as_u64().unwrap();
        assert_eq!(seen, 3_000, "{name}: {m}");
        let gap = run.distance_less_clearance();
        assert!(gap.abs() < 1e-3, "{name}: MuJoCo's distance less the supervisor's clearance: {gap:e} m");
    }
}

#[test]
fn the_mujoco_driver_passes_check_driver() {
    let tmp = tempfile::tempdir().unwrap();
    passes_check_driver("the MuJoCo driver", |run, scenario| {
        mujoco_driver(run, scenario, "realtime", tmp.path())
    });
}

/// Obstacle sets are untrusted input to the driver too: a set with a NaN, one of 99
/// obstacles, one of an unknown kind and one 100 000 cycles ahead are each rejected and
/// counted, the first named on stderr, and the driver goes on; a disk on the first
/// link, in the sets that follow, is a contact for every cycle it is there, as deep as
/// the disk's radius.
#[test]
fn the_mujoco_driver_rejects_bad_obstacle_sets_and_counts_a_contact() {
    let _turn = one_driver_at_a_time();
    use ipc_types::{service, CommandKind, ObstacleKind, ObstacleSample, ObstacleSet};
    use std::time::Duration;

    let tmp = tempfile::tempdir().unwrap();
    let run = fresh_run();
    let scenario = repo().join("scenarios/wrap.toml");
    let out = ["--out".as_ref(), tmp.path().as_os_str()];
    let child = python_command("drivers/mujoco/mujoco_driver.py", &run, &scenario, "lockstep", &out)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut driver = DriverProcess(child);
    let played = PlayedSupervisor::open(&run);
    let obstacles = transport::ports::publisher(&played.node, &played.domain, service::OBSTACLES).unwrap();
    // Cycle k's set: bad for k = 0, 1, 2; then a disk of radius 0.1 centred on link 1 of
    // wrap's arm as it starts (0.5 m out along theta1 = -0.313 rad), which no torque
    // moves: the arm is 0.1 m into it, less the link capsule's 1 um.
    let on_link_1 = [0.5 * (-0.313f64).cos(), 0.5 * (-0.313f64).sin(), 0.0];
    let set = |k: u64| {
        let disk = ObstacleSample {
            kind: ObstacleKind::Disk.wire(),
            position: on_link_1,
            radius: 0.1,
            soi: 0.2,
            ..ObstacleSample::default()
        };
        let mut s = ObstacleSet { seq: k, sim_time_s: k as f64 * 1e-3, count: 1, ..ObstacleSet::default() };
        s.obstacles[0] = disk;
        match k {
            0 => s.obstacles[0].position[0] = f64::NAN,
            1 => s.count = 99,
            2 => s.obstacles[0].kind = 7,
            _ => {}
        }
        s
    };
    let mut answered = 0;
    let sets_ahead = || {
        // The sets come ahead of the states, as the supervisor's do.
        for k in 0..60 {
            obstacles.send_copy(set(k)).unwrap();
        }
        // Good, but too far ahead to be kept: sets must not pile up.
        obstacles.send_copy(set(100_000)).unwrap();
    };
    played.play(Duration::from_millis(1), Duration::from_secs(20), sets_ahead, |_, answer| {
        answer();
        answered += 1;
        answered == 50
    });
    played.send(2, CommandKind::Stop);
    assert!(driver.0.wait().unwrap().success(), "it left on the stop command");
    let mut err = String::new();
    std::io::Read::read_to_string(driver.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(err.contains("ignoring an obstacle set: seq 0"), "{err}");
    assert!(!err.contains("Traceback"), "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("mujoco.json")).unwrap()).unwrap();
    assert_eq!(m["obstacle_sets_rejected"], 4, "{m}");
    // Cycles 0-2 had no good set of their own nor an earlier one: not measured.
    assert_eq!(m["cycles_unmeasured"], 3, "{m}");
    let measured = m["cycles_measured"].as_u64().unwrap();
    assert!(measured >= 47, "{m}");
    assert_eq!(
        m["contact_cycles"].as_u64(),
        Some(measured),
        "the arm barely moved: in contact throughout: {m}"
    );
    let deepest = m["deepest_penetration_m"].as_f64().unwrap();
    assert!((deepest - 0.1).abs() < 2e-6, "{m}");
    assert_eq!(m["min_distance_link"], 1, "{m}");
    drop(obstacles);
    played.close();
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
}
