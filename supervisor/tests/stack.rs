//! The three-process stack: real plant, controller and supervisor processes over real
//! iceoryx2 shared memory, each test in its own run domain.

use crate::common::*;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Lockstep is deterministic and runs the same math as in-process: the trajectories
/// must be the same to the last bit (the CSV prints floats in round-trip form). Every
/// shipped scenario is compared in `golden.rs`; here, what a lockstep run adds.
#[test]
fn lockstep_trajectories_are_bit_identical_to_in_process() {
    let tmp = tempfile::tempdir().unwrap();
    let name = "wrap";
    let (a, b) = (tmp.path().join(format!("{name}-lockstep")), tmp.path().join(format!("{name}-in-process")));
    let lockstep = start(&[name, "--mode", "lockstep"], &a);
    assert!(lockstep.status.success(), "{name}: {}", stderr(&lockstep));
    assert!(start(&[name, "--mode", "in-process"], &b).status.success());
    let (ta, tb) =
        (std::fs::read(a.join("trajectory.csv")).unwrap(), std::fs::read(b.join("trajectory.csv")).unwrap());
    assert!(ta == tb, "{name}: lockstep and in-process trajectories differ");
    let s = summary(&a);
    assert_eq!(s["mode"], "lockstep");
    assert_eq!(s["completed"], true);
    assert!(s["latency_us"]["rtt"]["count"].as_u64().unwrap() > 1000);
    assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty(), "{name} left files in /dev/shm");
}

#[test]
fn two_lockstep_runs_are_identical() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    assert!(start(&["rectangle", "--mode", "lockstep"], &a).status.success());
    assert!(start(&["rectangle", "--mode", "lockstep"], &b).status.success());
    assert_eq!(
        std::fs::read(a.join("trajectory.csv")).unwrap(),
        std::fs::read(b.join("trajectory.csv")).unwrap()
    );
    assert_ne!(summary(&a)["run_id"], summary(&b)["run_id"], "each run has its own domain");
}

#[test]
fn a_short_realtime_run_completes_with_latency_data() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 0.5, tmp.path());
    let (o, out) = realtime_run(&scenario, tmp.path());
    assert!(o.status.success(), "{}", stderr(&o));
    let s = summary(&out);
    assert_eq!(s["mode"], "realtime");
    assert_eq!(s["completed"], true);
    assert_eq!(s["cycles"], 500);
    for series in ["rtt", "compute", "wake_lateness"] {
        let p = &s["latency_us"][series];
        assert!(p["count"].as_u64().unwrap() > 0, "{series}: {p}");
        let (p50, p99, max) =
            (p["p50"].as_f64().unwrap(), p["p99"].as_f64().unwrap(), p["max"].as_f64().unwrap());
        assert!(p50 <= p99 && p99 <= max, "{series}: {p}");
        let hgrm = std::fs::read_to_string(out.join("latency").join(format!("{series}.hgrm"))).unwrap();
        assert!(hgrm.contains("Percentile") && hgrm.contains("#[Max"), "{series}.hgrm");
    }
    assert!(p50_positive(&s["latency_us"]["rtt"]));
    // Every cycle woke once; every cycle's torque either arrived (an rtt) or missed.
    let count = |series: &str| s["latency_us"][series]["count"].as_u64().unwrap();
    assert!(count("wake_lateness") >= 500);
    assert!(count("rtt") + s["deadline_misses"].as_u64().unwrap() >= 499);
    let err = stderr(&o);
    assert!(err.contains("plant (pid") && err.contains("controller (pid"), "reports what was granted: {err}");
}

fn p50_positive(p: &serde_json::Value) -> bool {
    p["p50"].as_f64().unwrap() > 0.0
}

#[test]
fn three_obstacles_on_three_links_abort_the_three_process_run_with_the_arm_at_rest() {
    let tmp = tempfile::tempdir().unwrap();
    let fixture = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/three-at-once.toml");
    let out = tmp.path().join("abort");
    let o = start(&[fixture, "--mode", "lockstep"], &out);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("c > r"), "{}", stderr(&o));
    let s = summary(&out);
    assert_eq!(s["aborted"], true);
    assert!(s["abort_reason"].as_str().unwrap().starts_with("c > r"));
    assert!(s["abort_time_s"].as_f64().unwrap() > 0.0);
    let row = last_row(&out);
    assert!(row[5..9].iter().all(|w| w.abs() < 2e-3), "not at rest: {:?}", &row[5..9]);
}

/// The pid of the supervisor's child called `name`, once it exists.
fn child_pid(parent: u32, name: &str, within: Duration) -> Option<i32> {
    let until = Instant::now() + within;
    while Instant::now() < until {
        for entry in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else { continue };
            let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { continue };
            // pid (comm) state ppid ...
            let Some(close) = stat.rfind(')') else { continue };
            let comm = &stat[stat.find('(').unwrap() + 1..close];
            let ppid: u32 = stat[close + 2..].split(' ').nth(1).and_then(|v| v.parse().ok()).unwrap_or(0);
            if ppid == parent && comm == name {
                return Some(pid);
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    None
}

/// Starts realtime `wrap`, sends `victim` `signal` 0.7 s into the run, and returns the
/// supervisor's exit status, stderr and summary.
fn signal_mid_run(
    victim: &str,
    signal: i32,
    out: &std::path::Path,
) -> (std::process::ExitStatus, String, serde_json::Value) {
    require_peers();
    let sup = Command::new(SUPERVISOR)
        .args(["start", "--no-probe", "wrap", "--out"])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child_pid(sup.id(), victim, Duration::from_secs(10)).expect("the supervisor spawned it");
    std::thread::sleep(Duration::from_millis(700));
    // SAFETY: plain kill(2) of a process this test's supervisor spawned (if it has
    // left already, kill fails and the run's own ending is what the test sees).
    unsafe { libc::kill(pid, signal) };
    let o = sup.wait_with_output().unwrap();
    (o.status, stderr(&o), summary(out))
}

#[test]
fn a_killed_controller_is_named_the_arm_stops_safely_and_the_next_run_succeeds() {
    let tmp = tempfile::tempdir().unwrap();
    let (status, err, s) = signal_mid_run("controller", libc::SIGKILL, &tmp.path().join("killed"));
    assert!(!status.success());
    assert!(err.contains("controller died: killed by signal 9"), "{err}");
    assert_eq!(s["aborted"], true);
    assert!(s["abort_reason"].as_str().unwrap().contains("controller"));
    // The plant held, then braked: the arm is at rest at the end.
    let row = last_row(&tmp.path().join("killed"));
    assert!(row[5..9].iter().all(|w| w.abs() < 2e-3), "not at rest: {:?}", &row[5..9]);
    assert!(s["deadline_misses"].as_u64().unwrap() > 0);
    assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty(), "the dead controller's files are gone");

    let next = tmp.path().join("next");
    let o = start(&[shortened("wrap", 0.3, tmp.path()).to_str().unwrap(), "--mode", "lockstep"], &next);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn a_killed_plant_is_named_and_the_next_run_succeeds() {
    let tmp = tempfile::tempdir().unwrap();
    let (status, err, s) = signal_mid_run("plant", libc::SIGKILL, &tmp.path().join("killed"));
    assert!(!status.success());
    assert!(err.contains("plant died: killed by signal 9"), "{err}");
    assert!(s["abort_reason"].as_str().unwrap().contains("plant"));
    assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty(), "the dead plant's files are gone");

    let next = tmp.path().join("next");
    let o = start(&[shortened("wrap", 0.3, tmp.path()).to_str().unwrap(), "--mode", "lockstep"], &next);
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A stopped (SIGSTOP) process is alive but silent: the supervisor names it as hung,
/// ends the run, and does not wait for it forever.
#[test]
fn a_hung_controller_or_plant_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let (status, err, s) = signal_mid_run("controller", libc::SIGSTOP, &tmp.path().join("controller"));
    assert!(!status.success());
    assert!(err.contains("controller stopped answering"), "{err}");
    let row = last_row(&tmp.path().join("controller"));
    assert!(row[5..9].iter().all(|w| w.abs() < 2e-3), "the plant braked the arm: {:?}", &row[5..9]);
    assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty());

    let (status, err, s) = signal_mid_run("plant", libc::SIGSTOP, &tmp.path().join("plant"));
    assert!(!status.success());
    assert!(err.contains("plant stopped answering: no joint state for"), "{err}");
    assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty());
}
