//! Untrusted peers and the stack's own survival (docs/architecture.md,
//! "Faults and bad input", and docs/driver-guide.md), with real processes over real
//! iceoryx2 shared memory: a driver or controller that misbehaves is caught within a
//! cycle and named; a dead or hung supervisor leaves no arm moving and no process
//! running; one owner per run.

use crate::common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn fresh_run() -> String {
    transport::RunDomain::new_unique().run_id().to_string()
}

/// The plant binary as an external driver on `run`, misbehaving as `inject` says.
struct Driver(Child);

impl Driver {
    fn spawn(run: &str, scenario: &Path, mode: &str, inject: Option<&str>) -> Driver {
        require_peers();
        let plant = Path::new(SUPERVISOR).parent().unwrap().join("plant");
        let mut cmd = Command::new(plant);
        cmd.args(["--run", run, "--mode", mode, "--scenario"]).arg(scenario).stdin(Stdio::null());
        cmd.stderr(Stdio::piped());
        if let Some(spec) = inject {
            cmd.env(transport::inject::VAR, spec);
        }
        Driver(cmd.spawn().unwrap())
    }

    /// Waits up to `within` for the driver to leave; its success and stderr.
    fn leaves_within(&mut self, within: Duration) -> Option<(bool, String)> {
        let until = Instant::now() + within;
        while Instant::now() < until {
            if let Ok(Some(status)) = self.0.try_wait() {
                let mut err = String::new();
                if let Some(mut e) = self.0.stderr.take() {
                    use std::io::Read;
                    let _ = e.read_to_string(&mut err);
                }
                return Some((status.success(), err));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }
}

impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn wrap_file(dir: &Path) -> PathBuf {
    let p = dir.join("wrap.toml");
    std::fs::write(&p, arm_model::scenario::Scenario::resolve_source("wrap").unwrap().0).unwrap();
    p
}

fn assert_at_rest(dir: &Path) {
    let row = last_row(dir);
    assert!(row[5..9].iter().all(|w| w.abs() < 2e-3), "the arm is not at rest: {:?}", &row[5..9]);
}

fn run_id_of(dir: &Path) -> String {
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    info["run_id"].as_str().unwrap().to_string()
}

fn pid_alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .is_ok_and(|s| s.rfind(')').and_then(|i| s.get(i + 2..i + 3)).is_some_and(|state| state != "Z"))
}

/// Waits until none of `pids` is alive; false if one still is after `within`.
fn all_gone(pids: &[i32], within: Duration) -> bool {
    let until = Instant::now() + within;
    while Instant::now() < until {
        if !pids.iter().any(|&p| pid_alive(p)) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    false
}

// --- A driver that lies -------------------------------------------------------------

#[test]
fn a_driver_that_jumps_its_seq_is_named_and_the_run_ends() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, scenario) = (fresh_run(), wrap_file(tmp.path()));
    let mut driver = Driver::spawn(&run, &scenario, "lockstep", Some("plant:seq-jump@2000"));
    let dir = tmp.path().join("run");
    let started = Instant::now();
    let o = start(
        &[scenario.to_str().unwrap(), "--driver", "external", "--run", &run, "--mode", "lockstep"],
        &dir,
    );
    assert!(started.elapsed() < Duration::from_secs(20), "took {:?}", started.elapsed());
    assert!(!o.status.success());
    let said = "driver published seq 1000000002000 after 1999";
    assert!(stderr(&o).contains(said), "{}", stderr(&o));
    let s = summary(&dir);
    assert_eq!(s["abort_reason"], said);
    assert_eq!(s["completed"], false);
    assert!(s["cycles"].as_u64().unwrap() < 2000, "nothing after the bad sample is recorded");
    assert!(driver.leaves_within(Duration::from_secs(5)).is_some(), "the driver was stopped");
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
}

#[test]
fn a_driver_whose_state_turns_nan_is_named_not_taken_for_constraints() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, scenario) = (fresh_run(), wrap_file(tmp.path()));
    let mut driver = Driver::spawn(&run, &scenario, "lockstep", Some("plant:nan-state@3001"));
    let dir = tmp.path().join("run");
    let o = start(
        &[scenario.to_str().unwrap(), "--driver", "external", "--run", &run, "--mode", "lockstep"],
        &dir,
    );
    assert!(!o.status.success());
    let s = summary(&dir);
    assert_eq!(s["abort_reason"], "driver published q[0] = NaN, not finite, at cycle 3001");
    assert!(s["min_clearance_m"].as_f64().unwrap() > 0.0, "no NaN geometry reached the summary: {s}");
    assert!(s["max_active_constraints"].as_u64().unwrap() <= 2);
    assert!(driver.leaves_within(Duration::from_secs(5)).is_some(), "the driver was stopped");
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
}

// --- A controller that lies ---------------------------------------------------------

#[test]
fn nan_and_over_limit_torques_are_named_and_the_arm_brakes_to_rest_on_record() {
    let tmp = tempfile::tempdir().unwrap();
    for (fault, what) in
        [("nan-torque", "torques that are not finite"), ("over-limit-torque", "torques over the limit")]
    {
        let dir = tmp.path().join(fault);
        let inject = format!("controller:{fault}@1000");
        let o = start_with_env(&["wrap", "--mode", "lockstep"], &[(transport::inject::VAR, &inject)], &dir);
        assert!(!o.status.success());
        let s = summary(&dir);
        let reason = s["abort_reason"].as_str().unwrap();
        assert_eq!(reason, format!("controller misbehaved: plant rejected {what} and made a safe stop"));
        // The brake phase is recorded: the run goes on, not tracking, to rest.
        assert!(s["cycles"].as_u64().unwrap() > 1010, "{s}");
        assert_at_rest(&dir);
        assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty());
    }
}

#[test]
fn a_killed_controller_in_lockstep_brakes_to_rest_on_record() {
    let tmp = tempfile::tempdir().unwrap();
    let long = shortened("rectangle", 600.0, tmp.path());
    let dir = tmp.path().join("run");
    let sup = spawn_start(&[long.to_str().unwrap(), "--mode", "lockstep"], &dir);
    let controller = children_named(sup.id(), "controller", Duration::from_secs(10));
    assert!(wait_for_rows(&dir, Duration::from_secs(20)));
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: plain kill(2) of the controller this test's supervisor spawned.
    assert_eq!(unsafe { libc::kill(controller[0], libc::SIGKILL) }, 0);
    let o = sup.wait_with_output().unwrap();
    assert!(!o.status.success());
    assert!(stderr(&o).contains("controller died: killed by signal 9"), "{}", stderr(&o));
    assert_at_rest(&dir);
    // Rows after the abort: the plant held, safe-stopped and braked, all recorded.
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let braking = csv.lines().skip(1).filter(|l| l.ends_with(",0")).count();
    assert!(braking > 50, "only {braking} rows of braking recorded");
}

/// A plant that stalls (here: stopped for 100 ms, under the 200 ms hang rule) starts
/// the cycles behind it late: each is counted as an overrun, so the stall shows.
#[test]
fn a_stalled_plant_counts_its_overruns() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 2.0, tmp.path());
    let dir = tmp.path().join("run");
    let sup = spawn_start(&[scenario.to_str().unwrap()], &dir);
    let plant = children_named(sup.id(), "plant", Duration::from_secs(20));
    assert!(wait_for_rows(&dir, Duration::from_secs(20)));
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: plain kill(2) of the plant this test's supervisor spawned.
    unsafe { libc::kill(plant[0], libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(100));
    // SAFETY: as above.
    unsafe { libc::kill(plant[0], libc::SIGCONT) };
    let o = sup.wait_with_output().unwrap();
    let s = summary(&dir);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(s["overruns"].as_u64().unwrap() >= 50, "a 100 ms stall shows as overruns: {s}");
    // The plant's own lateness is what the summary names as its longest.
    assert!(s["driver_longest_late_ms"].as_f64().unwrap() >= 90.0, "{s}");
}

// --- A supervisor that dies or hangs ------------------------------------------------

fn orphans_brake_and_leave(mode: &str) {
    let tmp = tempfile::tempdir().unwrap();
    let long = shortened("rectangle", 600.0, tmp.path());
    let dir = tmp.path().join("run");
    let mut sup = spawn_start(&[long.to_str().unwrap(), "--mode", mode], &dir);
    let named: Vec<(i32, String)> = ["plant", "controller"]
        .iter()
        .flat_map(|n| {
            children_named(sup.id(), n, Duration::from_secs(20)).into_iter().map(|p| (p, n.to_string()))
        })
        .collect();
    let peers: Vec<i32> = named.iter().map(|(p, _)| *p).collect();
    let _guard = Orphans(named);
    assert_eq!(peers.len(), 2);
    assert!(wait_for_rows(&dir, Duration::from_secs(20)));
    std::thread::sleep(Duration::from_millis(500));
    let _ = sup.kill();
    let _ = sup.wait();
    // The plant brakes the arm to rest, then both leave on their own.
    assert!(all_gone(&peers, Duration::from_secs(12)), "plant or controller outlived its supervisor");
    let run = run_id_of(&dir);
    // The next start removes what the dead run left, and says so.
    let next = start(
        &[shortened("wrap", 0.2, tmp.path()).to_str().unwrap(), "--mode", "lockstep"],
        &tmp.path().join("next"),
    );
    assert!(next.status.success(), "{}", stderr(&next));
    let said = stderr(&next);
    // A parallel test's start may have cleaned it first; then it is gone all the same.
    assert!(
        said.contains(&format!("removed the shared memory of dead run {run}"))
            || shm_files_of(&run).is_empty(),
        "{said}"
    );
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
}

#[test]
fn a_killed_lockstep_supervisor_leaves_no_process_and_no_shared_memory() {
    orphans_brake_and_leave("lockstep");
}

#[test]
fn a_killed_realtime_supervisor_leaves_no_process_and_no_shared_memory() {
    orphans_brake_and_leave("realtime");
}

#[test]
fn a_stopped_supervisor_is_outlived_safely_and_names_what_happened_when_it_wakes() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let sup = spawn_start(&["wrap"], &dir);
    let peers: Vec<i32> = ["plant", "controller"]
        .iter()
        .flat_map(|n| children_named(sup.id(), n, Duration::from_secs(20)))
        .collect();
    assert!(wait_for_rows(&dir, Duration::from_secs(20)));
    std::thread::sleep(Duration::from_millis(500));
    let pid = sup.id() as i32;
    // SAFETY: plain kill(2) of the supervisor this test spawned.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let gone = all_gone(&peers, Duration::from_secs(12));
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let o = sup.wait_with_output().unwrap();
    assert!(gone, "plant or controller ran on under a hung supervisor");
    let err = stderr(&o);
    assert!(!o.status.success());
    assert!(err.contains("no heartbeat from the supervisor"), "the peers said why they left: {err}");
    assert!(err.contains("braked the arm to rest"), "{err}");
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    let reason = s["abort_reason"].as_str().unwrap();
    // Named from its own loop gap, or from the driver's word if that came first.
    assert!(reason.contains("supervisor stalled"), "{reason}");
    // What the plant published while braking was still in the supervisor's buffer.
    assert_at_rest(&dir);
    assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty());
}

/// A supervisor held off in the middle of its loop, between taking a state and handling
/// it, for longer than its lockstep peers wait for it: they brake and leave, and when
/// it runs again the states it finds (the driver's safe stop for the torques that did
/// not come) are not mistaken for a controller's fault: it names its own stall. Once,
/// a stop that landed mid-pass was blamed on the controller (the soak's stop-supervisor,
/// 5 of 12 lockstep cases).
#[test]
fn a_supervisor_held_mid_pass_names_its_own_stall_not_what_followed() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let scenario = shortened("wrap", 4.0, tmp.path());
    let held = ipc_types::contract::LOCKSTEP_HEARTBEAT_TIMEOUT_NS / 1_000_000 + 500;
    let inject = format!("supervisor:stall-{held}@500");
    let args = [scenario.to_str().unwrap(), "--mode", "lockstep"];
    let o = start_with_env(&args, &[("CCS_INJECT", inject.as_str())], &dir);
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    assert!(err.contains("no heartbeat from the supervisor"), "the peers said why they left: {err}");
    let s = summary(&dir);
    assert_eq!(s["completed"], false);
    let reason = s["abort_reason"].as_str().unwrap();
    assert!(reason.starts_with("the supervisor stalled for"), "{reason}");
}

#[test]
fn an_external_driver_orphaned_by_its_supervisor_brakes_and_leaves() {
    let tmp = tempfile::tempdir().unwrap();
    let long = shortened("rectangle", 600.0, tmp.path());
    let run = fresh_run();
    let mut driver = Driver::spawn(&run, &long, "lockstep", None);
    let dir = tmp.path().join("run");
    let mut sup = spawn_start(
        &[long.to_str().unwrap(), "--driver", "external", "--run", &run, "--mode", "lockstep"],
        &dir,
    );
    assert!(wait_for_rows(&dir, Duration::from_secs(20)));
    std::thread::sleep(Duration::from_millis(300));
    let _ = sup.kill();
    let _ = sup.wait();
    let (ok, err) =
        driver.leaves_within(Duration::from_secs(12)).expect("the driver ran on without a supervisor");
    assert!(!ok);
    assert!(err.contains("braked the arm to rest"), "{err}");
}

// --- One owner per run --------------------------------------------------------------

#[test]
fn a_run_id_in_use_is_refused_in_every_mode_naming_its_holder() {
    let tmp = tempfile::tempdir().unwrap();
    let long = shortened("rectangle", 600.0, tmp.path());
    let run = fresh_run();
    let dir = tmp.path().join("first");
    let mut first = spawn_start(&[long.to_str().unwrap(), "--mode", "lockstep", "--run", &run], &dir);
    assert!(wait_for_rows(&dir, Duration::from_secs(20)));
    for mode in ["lockstep", "realtime", "in-process"] {
        let second = tmp.path().join(mode);
        let o = start(&["wrap", "--mode", mode, "--run", &run], &second);
        assert!(!o.status.success(), "{mode}: a second owner was let in");
        let err = stderr(&o);
        assert!(
            err.contains(&format!("run {run} is in use by supervisor (pid {})", first.id())),
            "{mode}: {err}"
        );
        assert!(!second.exists(), "{mode}: a refused start wrote {}", second.display());
    }
    let _ = first.kill();
    let _ = first.wait();
}

#[test]
fn a_second_driver_on_a_run_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, scenario) = (fresh_run(), wrap_file(tmp.path()));
    let _first = Driver::spawn(&run, &scenario, "lockstep", None);
    std::thread::sleep(Duration::from_millis(300));
    let mut second = Driver::spawn(&run, &scenario, "lockstep", None);
    let (ok, err) = second.leaves_within(Duration::from_secs(10)).expect("the second driver was refused");
    assert!(!ok);
    assert!(err.contains(&format!("another driver may already drive run {run}")), "{err}");
}

// --- Scenario values that would hang or exhaust memory ------------------------------

#[test]
fn scenario_values_that_would_hang_or_exhaust_memory_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let (wrap, _) = arm_model::scenario::Scenario::resolve_source("wrap").unwrap();
    for (from, to, field) in [
        ("duration_s = 14.0", "duration_s = 1e12", "duration_s"),
        ("{ length_m = 1.0,", "{ length_m = 1e308,", "arm.links[0].length_m"),
    ] {
        assert!(wrap.contains(from), "{from}");
        let file = tmp.path().join(format!("{}.toml", field.replace(['.', '[', ']'], "_")));
        std::fs::write(&file, wrap.replacen(from, to, 1)).unwrap();
        for mode in ["in-process", "lockstep"] {
            let started = Instant::now();
            let o = start(&[file.to_str().unwrap(), "--mode", mode], &tmp.path().join("out"));
            assert!(started.elapsed() < Duration::from_secs(10), "{field} {mode}: {:?}", started.elapsed());
            assert_eq!(o.status.code(), Some(2), "{field} {mode}: {}", stderr(&o));
            assert!(stderr(&o).contains(&format!("field `{field}`")), "{}", stderr(&o));
        }
    }
}

/// A bad sample after the run has aborted for another reason is not silent: the reason
/// stays the first (closing-disks' c > r at 3.859 s), and the NaN state the plant
/// publishes while it brakes, at cycle 5000, is said on stderr and in summary.json;
/// nothing after it is recorded.
#[test]
fn a_bad_sample_after_an_abort_is_said_and_the_reason_stays_the_first() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run");
    let o = start_with_env(
        &["closing-disks", "--mode", "lockstep"],
        &[("CCS_INJECT", "plant:nan-state@5000")],
        &dir,
    );
    assert!(!o.status.success());
    let late = "plant published q[0] = NaN, not finite, at cycle 5000";
    assert!(stderr(&o).contains(&format!("after the abort: {late}")), "{}", stderr(&o));
    let s = summary(&dir);
    assert!(s["abort_reason"].as_str().unwrap().starts_with("c > r: 3 active constraints"), "{s}");
    assert_eq!(s["bad_sample_after_abort"], late);
    assert!(s["cycles"].as_u64().unwrap() <= 5000, "nothing after the bad sample is recorded: {s}");
    assert!(shm_files_of(s["run_id"].as_str().unwrap()).is_empty());
}
