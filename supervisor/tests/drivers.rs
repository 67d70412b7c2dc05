//! Drivers behind the contract: the Rust simulator and the Python driver both pass
//! `check-driver` and run scenarios through `--driver external`, with no change to the
//! controller or the supervisor.

mod common;
#[path = "common/python.rs"]
mod python;

use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn fresh_run() -> String {
    transport::RunDomain::new_unique().run_id().to_string()
}

/// A driver process, killed if a test fails before it leaves.
struct DriverProcess(Child);

impl Drop for DriverProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn rust_driver(run: &str, scenario: &Path, mode: &str) -> DriverProcess {
    require_peers();
    let plant = Path::new(SUPERVISOR).parent().unwrap().join("plant");
    let child = Command::new(plant)
        .args(["--run", run, "--mode", mode, "--scenario"])
        .arg(scenario)
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    DriverProcess(child)
}

fn python_driver(run: &str, scenario: &Path, mode: &str) -> DriverProcess {
    // The system python3 if it has the pinned packages, else a venv the tests build.
    let child = Command::new(python::interpreter())
        .arg(repo().join("drivers/python/sim_driver.py"))
        .args(["--run", run, "--mode", mode, "--scenario"])
        .arg(scenario)
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    DriverProcess(child)
}

#[test]
fn a_python_with_the_pinned_packages_is_provided() {
    let o = Command::new(python::interpreter())
        .args(["-c", "import iceoryx2, numpy, importlib.metadata as m; print(m.version('iceoryx2'))"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim(), "0.10.0", "the Rust crate's iceoryx2 version");
}

fn check_driver(run: &str) -> Output {
    Command::new(SUPERVISOR).args(["check-driver", "--run", run, "--timeout", "20"]).output().unwrap()
}

fn assert_all_duties_pass(o: &Output, who: &str) {
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{who} failed check-driver:\n{out}\n{}", stderr(o));
    assert_eq!(out.lines().filter(|l| l.starts_with("PASS")).count(), 7, "{out}");
    assert!(out.contains("check-driver: 7 of 7 duties met"), "{out}");
}

#[test]
fn the_rust_simulator_passes_check_driver() {
    let run = fresh_run();
    let scenario = repo().join("scenarios/wrap.toml");
    let mut driver = rust_driver(&run, &scenario, "realtime");
    let o = check_driver(&run);
    assert_all_duties_pass(&o, "the Rust simulator");
    assert!(driver.0.wait().unwrap().success(), "it shut down cleanly on the stop command");
    assert!(shm_files_of(&run).is_empty());
}

#[test]
fn the_python_driver_passes_check_driver() {
    let run = fresh_run();
    let scenario = repo().join("scenarios/wrap.toml");
    let mut driver = python_driver(&run, &scenario, "realtime");
    let o = check_driver(&run);
    assert_all_duties_pass(&o, "the Python driver");
    assert!(driver.0.wait().unwrap().success(), "it shut down cleanly on the stop command");
    assert!(shm_files_of(&run).is_empty());
}

/// Runs `scenario` with `--driver external` on `run`; returns the exit and summary.
fn external_run(scenario: &Path, run: &str, mode: &str, out: &Path) -> (Output, serde_json::Value) {
    let o = start(&[scenario.to_str().unwrap(), "--driver", "external", "--run", run, "--mode", mode], out);
    (o, summary(out))
}

#[test]
fn the_python_driver_completes_wrap_with_the_simulators_acceptance() {
    let tmp = tempfile::tempdir().unwrap();
    let run = fresh_run();
    let scenario = repo().join("scenarios/wrap.toml");
    let _driver = python_driver(&run, &scenario, "lockstep");
    let (o, s) = external_run(&scenario, &run, "lockstep", &tmp.path().join("py"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(s["driver"], "external");
    assert_eq!(s["completed"], true);
    assert_eq!(s["aborted"], false);
    assert_eq!(s["cycles"], 14_000);
    assert!(s["min_clearance_m"].as_f64().unwrap() > 0.0);
    assert!(s["max_active_constraints"].as_u64().unwrap() <= 2);
    assert!(s["tracking_error_max_m"].as_f64().unwrap() <= 0.05);
}

#[test]
fn the_rust_simulator_runs_a_short_scenario_as_an_external_driver() {
    let tmp = tempfile::tempdir().unwrap();
    let run = fresh_run();
    let scenario = shortened("moving-obstacle", 1.0, tmp.path());
    let _driver = rust_driver(&run, &scenario, "lockstep");
    let (o, s) = external_run(&scenario, &run, "lockstep", &tmp.path().join("rust"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(
        (s["driver"].as_str(), s["completed"].as_bool(), s["cycles"].as_u64()),
        (Some("external"), Some(true), Some(1000))
    );
    // The same plant behind --driver external gives the same trajectory as spawned.
    let spawned = tmp.path().join("spawned");
    assert!(start(&[scenario.to_str().unwrap(), "--mode", "lockstep"], &spawned).status.success());
    let (a, b) = (
        std::fs::read(tmp.path().join("rust/trajectory.csv")).unwrap(),
        std::fs::read(spawned.join("trajectory.csv")).unwrap(),
    );
    assert!(a == b, "external and spawned simulator trajectories differ");
}

#[test]
fn no_driver_is_a_clear_error() {
    let tmp = tempfile::tempdir().unwrap();
    let run = fresh_run();
    let o = start(
        &["wrap", "--driver", "external", "--run", &run, "--driver-timeout", "1"],
        &tmp.path().join("none"),
    );
    assert!(!o.status.success());
    let err = stderr(&o);
    assert!(err.contains(&format!("no driver published a ready state on run {run}")), "{err}");

    let o =
        Command::new(SUPERVISOR).args(["check-driver", "--run", &run, "--timeout", "1"]).output().unwrap();
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains(&format!("no driver published a ready state on run {run}")),
        "{}",
        stderr(&o)
    );
    assert!(shm_files_of(&run).is_empty());
}
