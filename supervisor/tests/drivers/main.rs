//! Drivers behind the contract: the Rust simulator and the Python driver both pass
//! `check-driver` and run scenarios through `--driver external`, with no change to the
//! controller or the supervisor.

#[path = "../common/mod.rs"]
mod common;
#[path = "../common/python.rs"]
mod python;

mod mujoco;

use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

/// The ports of a supervisor and controller that a test plays by hand against a driver.
struct PlayedSupervisor {
    states: iceoryx2::port::subscriber::Subscriber<Ipc, ipc_types::JointState, ()>,
    commands: iceoryx2::port::publisher::Publisher<Ipc, ipc_types::RunCommand, ()>,
    heartbeat: iceoryx2::port::publisher::Publisher<Ipc, ipc_types::Heartbeat, ()>,
    torque: iceoryx2::port::publisher::Publisher<Ipc, ipc_types::JointTorque, ()>,
    wake: iceoryx2::port::notifier::Notifier<Ipc>,
    node: iceoryx2::node::Node<Ipc>,
    domain: transport::RunDomain,
}

type Ipc = iceoryx2::prelude::ipc::Service;

impl PlayedSupervisor {
    fn open(run: &str) -> Self {
        use ipc_types::service;
        use transport::ports;
        let domain = transport::RunDomain::join(run).unwrap();
        let node = domain.node("test-supervisor").unwrap();
        PlayedSupervisor {
            states: ports::recorder(&node, &domain, service::JOINT_STATE).unwrap(),
            commands: ports::publisher(&node, &domain, service::COMMAND).unwrap(),
            heartbeat: ports::publisher(&node, &domain, service::HEARTBEAT).unwrap(),
            torque: ports::publisher(&node, &domain, service::JOINT_TORQUE).unwrap(),
            wake: ports::notifier(&node, &domain, service::DRIVER_WAKE).unwrap(),
            node,
            domain,
        }
    }

    /// A command with a tolerance of 3 cycles and the contract's period, the driver woken.
    fn send(&self, seq: u64, command: ipc_types::CommandKind) {
        use ipc_types::{Reason, RunCommand, RunTerms};
        let terms = RunTerms { max_missed: 3, period_ns: ipc_types::contract::PERIOD_NS };
        let c = RunCommand::new(seq, transport::clock::now_ns(), command, Reason::None, terms);
        self.commands.send_copy(c).unwrap();
        let _ = self.wake.notify();
    }

    /// Plays a lockstep run's supervisor: a heartbeat every `tick`, the start command
    /// (after `before_start()`) at the first ready state, each state after it handed to
    /// `each` (`answer`: a zero torque for it, the driver woken) until `each` says done.
    /// Panics after `within`.
    fn play(
        &self,
        tick: std::time::Duration,
        within: std::time::Duration,
        before_start: impl FnOnce(),
        mut each: impl FnMut(&ipc_types::JointState, &dyn Fn()) -> bool,
    ) {
        use ipc_types::{CommandKind, DriverStatus, Heartbeat, JointTorque};
        let until = std::time::Instant::now() + within;
        let (mut beats, mut before_start) = (0, Some(before_start));
        loop {
            assert!(std::time::Instant::now() < until, "the run did not end within {within:?}");
            beats += 1;
            self.heartbeat
                .send_copy(Heartbeat { seq: beats, issued_ns: transport::clock::now_ns() })
                .unwrap();
            while let Some(s) = self.states.receive().unwrap() {
                if s.driver_status() == Some(DriverStatus::Ready) {
                    if let Some(f) = before_start.take() {
                        f();
                        self.send(1, CommandKind::Start);
                    }
                    continue;
                }
                let answer = || {
                    self.torque
                        .send_copy(JointTorque { seq: s.seq, links: s.links, ..Default::default() })
                        .unwrap();
                    let _ = self.wake.notify();
                };
                if each(&s, &answer) {
                    return;
                }
            }
            std::thread::sleep(tick);
        }
    }

    /// Closes the ports and the node, then removes what iceoryx2 left of the run.
    fn close(self) {
        let PlayedSupervisor { states, commands, heartbeat, torque, wake, node, domain } = self;
        drop((states, commands, heartbeat, torque, wake, node));
        domain.remove_leftovers();
    }
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn fresh_run() -> String {
    transport::RunDomain::new_unique().run_id().to_string()
}

/// Tests that run a driver take turns: the cycle duty measures 1 ms periods, which a
/// lockstep run or a starting interpreter on the same two cores would disturb.
fn one_driver_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());
    // A test that failed holding the turn does not fail the others.
    TURN.lock().unwrap_or_else(|e| e.into_inner())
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

/// A driver written in Python, `script` from the repository's root, on `run` in `mode`
/// (and `more` arguments); the system python3 if it has the pinned packages, else a
/// venv the tests build.
fn python_script(
    script: &str,
    run: &str,
    scenario: &Path,
    mode: &str,
    more: &[&std::ffi::OsStr],
) -> DriverProcess {
    DriverProcess(python_command(script, run, scenario, mode, more).spawn().unwrap())
}

/// The command [`python_script`] spawns, for a test that also reads its stderr.
fn python_command(
    script: &str,
    run: &str,
    scenario: &Path,
    mode: &str,
    more: &[&std::ffi::OsStr],
) -> Command {
    let mut command = Command::new(python::interpreter());
    command
        .arg(repo().join(script))
        .args(["--run", run, "--mode", mode])
        .args(more)
        .arg("--scenario")
        .arg(scenario)
        .stdin(Stdio::null());
    command
}

/// The Python driver with wait strategy `wait` (sleep, hybrid or spin).
fn python_driver(run: &str, scenario: &Path, mode: &str, wait: &str) -> DriverProcess {
    python_script("drivers/python/sim_driver.py", run, scenario, mode, &["--wait".as_ref(), wait.as_ref()])
}

/// Every joint angle of every row of a run's `trajectory.csv`.
fn joint_angles(dir: &Path) -> Vec<Vec<f64>> {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let theta: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].starts_with("theta_") && !header[i].starts_with("theta_dot"))
        .collect();
    lines
        .map(|l| l.split(',').collect::<Vec<&str>>())
        .map(|c| theta.iter().map(|&i| c[i].parse().unwrap()).collect())
        .collect()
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

/// Given a spatial arm's scenario, the Python driver (planar only) says so in one line
/// and exits, before it opens any port: no traceback, nothing left behind.
#[test]
fn the_python_driver_refuses_a_spatial_scenario_in_one_line() {
    let run = fresh_run();
    let o = Command::new(python::interpreter())
        .arg(repo().join("drivers/python/sim_driver.py"))
        .args(["--run", &run, "--mode", "lockstep", "--scenario"])
        .arg(repo().join("scenarios/panda-wrap.toml"))
        .output()
        .unwrap();
    let said = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{said}");
    assert_eq!(said.lines().count(), 1, "{said}");
    assert!(said.contains("is a spatial arm's scenario (arm.urdf)") && said.contains("Rust plant"), "{said}");
    assert!(shm_files_of(&run).is_empty());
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

/// The driver `spawn(run, scenario)` starts, on wrap in realtime, passes every duty of
/// check-driver and shuts down cleanly on its stop command, leaving nothing behind.
fn passes_check_driver(who: &str, spawn: impl FnOnce(&str, &Path) -> DriverProcess) {
    let _turn = one_driver_at_a_time();
    let run = fresh_run();
    let mut driver = spawn(&run, &repo().join("scenarios/wrap.toml"));
    let o = check_driver(&run);
    assert_all_duties_pass(&o, who);
    assert!(driver.0.wait().unwrap().success(), "it shut down cleanly on the stop command");
    assert!(shm_files_of(&run).is_empty());
}

#[test]
fn the_rust_simulator_passes_check_driver() {
    passes_check_driver("the Rust simulator", |run, scenario| rust_driver(run, scenario, "realtime"));
}

/// check-driver validates every state as the supervisor does: a driver whose seq
/// jumps fails the cycle duty, named.
#[test]
fn check_driver_rejects_a_driver_whose_seq_jumps() {
    let _turn = one_driver_at_a_time();
    let run = fresh_run();
    let scenario = repo().join("scenarios/wrap.toml");
    require_peers();
    let plant = Path::new(SUPERVISOR).parent().unwrap().join("plant");
    let child = Command::new(plant)
        .args(["--run", &run, "--mode", "realtime", "--scenario"])
        .arg(&scenario)
        .env(transport::inject::VAR, "plant:seq-jump@200")
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let _driver = DriverProcess(child);
    let o = check_driver(&run);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success(), "{out}");
    let first = out.lines().next().unwrap_or_default();
    assert!(
        first.starts_with("FAIL")
            && first.contains("a state the stack would reject: published seq 1000000000200 after 199"),
        "{out}"
    );
    // What needs valid states is not judged after it (nor waited for); the stop still is.
    let duties: Vec<&str> = out.lines().filter(|l| l.starts_with("FAIL") || l.starts_with("PASS")).collect();
    assert_eq!(duties.len(), 7, "{out}");
    assert!(duties[1..6].iter().all(|l| l.contains("not checked: the stack ends a run")), "{out}");
    assert!(duties[6].starts_with("PASS") && duties[6].contains("shuts down on the stop command"), "{out}");
}

#[test]
fn check_driver_rejects_a_driver_that_paces_by_its_own_period() {
    let _turn = one_driver_at_a_time();
    let run = fresh_run();
    require_peers();
    let plant = Path::new(SUPERVISOR).parent().unwrap().join("plant");
    let child = Command::new(plant)
        .args(["--run", &run, "--mode", "realtime", "--scenario"])
        .arg(repo().join("scenarios/wrap.toml"))
        .env(transport::inject::VAR, "plant:own-period@0")
        .stdin(Stdio::null())
        .spawn()
        .unwrap();
    let _driver = DriverProcess(child);
    let o = check_driver(&run);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(!o.status.success(), "{out}");
    let first = out.lines().next().unwrap_or_default();
    // Its first state after seq 0 says so: a state's time is seq periods of the run's.
    assert!(
        first.starts_with("FAIL") && first.contains("sim_time_s = 0.001 for seq 1 (expected 0.002)"),
        "1 ms cycles where the command asked for 2 ms: {out}"
    );
}

#[test]
fn the_python_driver_passes_check_driver() {
    passes_check_driver("the Python driver", |run, scenario| {
        python_driver(run, scenario, "realtime", "hybrid")
    });
}

/// The Python driver against a test that plays supervisor and controller by hand: it
/// ignores a command with an unknown code, rejects torques for another arm, safe-stops
/// when heartbeats stop, and leaves once the supervisor has been silent for
/// NO_PROGRESS_NS with the arm at rest.
#[test]
fn the_python_driver_validates_what_it_reads_and_leaves_when_orphaned() {
    let _turn = one_driver_at_a_time();
    use ipc_types::{
        contract, driver_fault, CommandKind, DriverStatus, Heartbeat, JointTorque, Reason, RunCommand,
    };
    use std::time::{Duration, Instant};
    use transport::clock::now_ns;

    let run = fresh_run();
    let scenario = repo().join("scenarios/wrap.toml");
    let child = python_command("drivers/python/sim_driver.py", &run, &scenario, "realtime", &[])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut driver = DriverProcess(child);
    let played = PlayedSupervisor::open(&run);
    let PlayedSupervisor { states, commands, heartbeat, torque, wake, .. } = &played;
    let mut beats = 0;
    // For `d`: heartbeats every 5 ms if `beating`, every state answered with a torque for
    // an arm of 99 links; returns the states seen.
    let mut exchange = |d: Duration, beating: bool| {
        let (until, mut seen, mut next_beat) = (Instant::now() + d, Vec::new(), Instant::now());
        while Instant::now() < until {
            if beating && Instant::now() >= next_beat {
                beats += 1;
                heartbeat.send_copy(Heartbeat { seq: beats, issued_ns: now_ns() }).unwrap();
                next_beat += Duration::from_millis(5);
            }
            while let Some(s) = states.receive().unwrap() {
                let t = JointTorque { seq: s.seq, links: 99, ..Default::default() };
                torque.send_copy(t).unwrap();
                let _ = wake.notify();
                seen.push(*s);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        seen
    };
    let send = |seq: u64, command: u32| {
        commands
            .send_copy(RunCommand {
                seq,
                issued_ns: now_ns(),
                command,
                reason: Reason::None.wire(),
                max_missed: ipc_types::contract::DEFAULT_MAX_MISSED,
                _pad: 0,
                period_ns: ipc_types::contract::PERIOD_NS,
            })
            .unwrap();
        let _ = wake.notify();
    };

    let ready = exchange(Duration::from_millis(500), true);
    assert!(ready.iter().any(|s| s.driver_status() == Some(DriverStatus::Ready)), "a ready state");
    send(1, 42);
    let seen = exchange(Duration::from_millis(200), true);
    assert!(
        !seen.is_empty() && seen.iter().all(|s| s.driver_status() == Some(DriverStatus::Ready)),
        "an unknown command is ignored"
    );
    send(2, CommandKind::Start.wire());
    let seen = exchange(Duration::from_millis(300), true);
    let last = seen.last().expect("states after the start command");
    assert_eq!(
        last.driver_status(),
        Some(DriverStatus::SafeStop),
        "torques for another arm are never applied"
    );
    assert_ne!(last.faults & driver_fault::TORQUE_MALFORMED, 0);
    assert_eq!(last.faults & driver_fault::SUPERVISOR_TIMEOUT, 0, "heartbeats came");

    // Silence: a safe stop with SUPERVISOR_TIMEOUT, then it leaves (the arm never moved).
    let silent_from = Instant::now();
    let seen = exchange(Duration::from_millis(300), false);
    assert!(seen.iter().any(|s| s.faults & driver_fault::SUPERVISOR_TIMEOUT != 0), "SUPERVISOR_TIMEOUT");
    let status = loop {
        if let Some(status) = driver.0.try_wait().unwrap() {
            break status;
        }
        assert!(
            silent_from.elapsed() < Duration::from_secs(10),
            "an orphaned driver is still running after 10 s"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    let waited = silent_from.elapsed();
    let mut err = String::new();
    std::io::Read::read_to_string(driver.0.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(waited >= Duration::from_nanos(contract::NO_PROGRESS_NS), "left after {waited:?}: {err}");
    assert!(err.contains("ignoring a command"), "{err}");
    assert!(err.contains("the supervisor has been silent for"), "{err}");
    assert!(!err.contains("Traceback"), "{err}");
    played.close();
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
}

/// A lockstep Python driver whose torques stop coming makes a safe stop and stays a
/// lockstep driver: no state carries a due time (lockstep has no schedule, and a due
/// time that later went back to 0 would be rejected), and it leaves on the stop command.
#[test]
fn a_safe_stopped_lockstep_python_driver_keeps_no_schedule() {
    let _turn = one_driver_at_a_time();
    use ipc_types::{driver_fault, CommandKind, DriverStatus, JointState};
    use std::time::Duration;

    let run = fresh_run();
    let mut driver = python_driver(&run, &repo().join("scenarios/wrap.toml"), "lockstep", "hybrid");
    let played = PlayedSupervisor::open(&run);
    // Answers the first 20 running states with a zero torque, then none: it safe-stops
    // after the lockstep timeout of the first missed torque (a tolerance of 3, which a
    // missing torque in lockstep does not wait for). Heartbeats every 5 ms.
    let mut seen = Vec::<JointState>::new();
    played.play(
        Duration::from_millis(5),
        Duration::from_secs(10),
        || {},
        |s, answer| {
            if s.seq < 20 {
                answer();
            }
            seen.push(*s);
            seen.iter().filter(|s| s.driver_status() == Some(DriverStatus::SafeStop)).count() >= 20
        },
    );
    played.send(2, CommandKind::Stop);
    assert!(driver.0.wait().unwrap().success(), "it left on the stop command");
    let last = seen.last().unwrap();
    assert_ne!(last.faults & driver_fault::CONTROLLER_TIMEOUT, 0, "{last:?}");
    assert!(seen.iter().enumerate().all(|(k, s)| s.seq == k as u64), "seq contiguous from 0");
    assert!(seen.iter().all(|s| s.due_ns == 0 && s.wake_lateness_ns == 0 && s.overruns == 0), "{last:?}");
    played.close();
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
}

/// The Python driver paces its cycles by the run's period, as the Rust plant does: a
/// 2 ms scenario of 3 s takes 1500 cycles and at least 3 s of wall time (it took 1.5 s
/// when the driver paced by the contract's 1 ms and stepped the arm by 2 ms).
#[test]
fn the_python_driver_paces_a_two_millisecond_scenario_in_real_time() {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 3.0, tmp.path());
    let text = std::fs::read_to_string(&scenario).unwrap();
    assert!(text.contains("\nperiod_s = 0.001\n"), "wrap's period");
    std::fs::write(&scenario, text.replacen("\nperiod_s = 0.001\n", "\nperiod_s = 0.002\n", 1)).unwrap();
    let run = fresh_run();
    let mut driver = python_driver(&run, &scenario, "realtime", "hybrid");
    let args = [scenario.to_str().unwrap(), "--driver", "external", "--run", &run];
    let args = [&args[..], &LOOSEST_TOLERANCE].concat();
    let out = tmp.path().join("two-ms");
    let began = std::time::Instant::now();
    let o = start(&args, &out);
    let took = began.elapsed();
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(summary(&out)["cycles"], 1500);
    // A lower bound only: a loaded host can make a run slower, never faster.
    assert!(took >= std::time::Duration::from_millis(2990), "1500 cycles of 2 ms in {took:?}");
    assert!(driver.0.wait().unwrap().success(), "the driver left on the stop command");
}

/// Runs `scenario` with `--driver external` on `run`; returns the exit and summary.
fn external_run(scenario: &Path, run: &str, mode: &str, out: &Path) -> (Output, serde_json::Value) {
    let o = start(&[scenario.to_str().unwrap(), "--driver", "external", "--run", run, "--mode", mode], out);
    (o, summary(out))
}

#[test]
fn the_python_driver_completes_wrap_with_the_simulators_acceptance() {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let run = fresh_run();
    let scenario = repo().join("scenarios/wrap.toml");
    let mut driver = python_driver(&run, &scenario, "lockstep", "hybrid");
    let (o, s) = external_run(&scenario, &run, "lockstep", &tmp.path().join("py"));
    assert!(o.status.success(), "{}", stderr(&o));
    // Waited for, not killed while it leaves: a killed driver's node stays in /dev/shm.
    assert!(driver.0.wait().unwrap().success(), "the driver left on the stop command");
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
    assert_eq!(s["driver"], "external");
    assert_eq!(s["completed"], true);
    assert_eq!(s["aborted"], false);
    assert_eq!(s["cycles"], 14_000);
    assert!(s["min_clearance_m"].as_f64().unwrap() > 0.0);
    assert!(s["max_active_constraints"].as_u64().unwrap() <= 2);
    assert!(s["tracking_error_max_m"].as_f64().unwrap() <= 0.05);
}

/// Every joint angle, rate and torque of every recorded cycle is a number.
fn assert_trajectory_finite(dir: &Path) {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let joint_columns: Vec<usize> =
        (0..header.len()).filter(|&i| ["theta_", "tau_"].iter().any(|p| header[i].starts_with(p))).collect();
    assert!(!joint_columns.is_empty(), "{header:?}");
    for (row, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        for &i in &joint_columns {
            let v: f64 = cells[i].parse().unwrap_or(f64::NAN);
            assert!(v.is_finite(), "row {row}, {}: {:?}", header[i], cells[i]);
        }
    }
}

/// Each wait strategy of the Python driver runs a short scenario to its end, in
/// lockstep (the controller at its default), and one realtime run with hybrid beside
/// the realtime check-driver test's.
#[test]
fn the_python_driver_completes_a_short_run_with_each_wait_strategy() {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 0.5, tmp.path());
    for (mode, wait) in
        [("lockstep", "sleep"), ("lockstep", "hybrid"), ("lockstep", "spin"), ("realtime", "hybrid")]
    {
        // Realtime runs once, with the default miss tolerance bridging the host's pauses.
        let run = fresh_run();
        let mut driver = python_driver(&run, &scenario, mode, wait);
        let out = tmp.path().join(format!("{mode}-{wait}"));
        let (o, s) = external_run(&scenario, &run, mode, &out);
        assert!(o.status.success(), "{mode} --wait {wait}: {}", stderr(&o));
        assert_eq!(
            (s["completed"].as_bool(), s["aborted"].as_bool(), s["cycles"].as_u64()),
            (Some(true), Some(false), Some(500)),
            "{mode} --wait {wait}"
        );
        assert_trajectory_finite(&out);
        assert!(
            driver.0.wait().unwrap().success(),
            "{mode} --wait {wait}: the driver left on the stop command"
        );
        assert!(shm_files_of(&run).is_empty(), "{mode} --wait {wait}: {:?}", shm_files_of(&run));
    }
}

#[test]
fn the_rust_simulator_runs_a_short_scenario_as_an_external_driver() {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let run = fresh_run();
    let scenario = shortened("moving-obstacle", 1.0, tmp.path());
    let mut driver = rust_driver(&run, &scenario, "lockstep");
    let (o, s) = external_run(&scenario, &run, "lockstep", &tmp.path().join("rust"));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(driver.0.wait().unwrap().success(), "the simulator left on the stop command");
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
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

/// The Python driver takes the run's miss tolerance from the start command: a
/// controller stalled for less than it is bridged, for more the driver makes the safe
/// stop and the supervisor names the gap (injected stalls, realtime).
#[test]
fn the_python_driver_holds_for_the_runs_tolerance_then_stops() {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 1.0, tmp.path());
    for (stall_ms, completes) in [(4, true), (40, false)] {
        let run = fresh_run();
        let mut driver = python_driver(&run, &scenario, "realtime", "hybrid");
        let out = tmp.path().join(format!("stall-{stall_ms}"));
        let inject = format!("controller:stall-{stall_ms}@400");
        let args = [scenario.to_str().unwrap(), "--driver", "external", "--run", &run, "--max-missed", "10"];
        let o = start_with_env(&args, &[("CCS_INJECT", &inject)], &out);
        let s = summary(&out);
        assert_eq!(o.status.success(), completes, "a {stall_ms} ms stall, tolerance 10: {}", stderr(&o));
        let streak = s["longest_miss_streak"].as_u64().unwrap();
        if completes {
            assert!((1..=10).contains(&streak), "{stall_ms} ms held: {s}");
        } else {
            assert_eq!(streak, 11, "{s}");
            let reason = s["abort_reason"].as_str().unwrap();
            assert!(reason.contains(" ms at t = 0.40"), "timed from the first state left: {reason}");
            let stop = "no valid torque for 11 cycles, over the tolerance of 10; the driver made a safe stop";
            assert!(reason.ends_with(stop), "{reason}");
        }
        assert!(driver.0.wait().unwrap().success(), "the driver left on the stop command");
        assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
    }
}

/// In lockstep the Python driver, as the plant, waits 1 s for a torque and then stops at
/// once instead of holding an old one (docs/driver-guide.md, item 8).
#[test]
fn the_python_driver_in_lockstep_stops_at_once_on_a_torque_missing_for_the_whole_wait() {
    let _turn = one_driver_at_a_time();
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 1.0, tmp.path());
    let run = fresh_run();
    let mut driver = python_driver(&run, &scenario, "lockstep", "hybrid");
    let out = tmp.path().join("stall");
    let args = [scenario.to_str().unwrap(), "--driver", "external", "--run", &run, "--mode", "lockstep"];
    let o = start_with_env(&args, &[("CCS_INJECT", "controller:stall-1300@400")], &out);
    assert!(!o.status.success(), "{}", stderr(&o));
    let s = summary(&out);
    let reason = s["abort_reason"].as_str().unwrap();
    let stop = "no valid torque within the lockstep wait of 1 s; the driver made a safe stop";
    assert!(reason.ends_with(stop), "{reason}");
    assert_eq!(s["deadline_misses"], 1, "{s}");
    assert!(driver.0.wait().unwrap().success(), "the driver left on the stop command");
    assert!(shm_files_of(&run).is_empty(), "{:?}", shm_files_of(&run));
}
