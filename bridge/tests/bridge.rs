//! A run beyond one machine, on loopback (docs/obstacle-input.md,
//! "Beyond one machine: the Zenoh bridge"): real processes, each with its own Zenoh
//! session on 127.0.0.1 and nothing else (no scouting): a remote publisher's three
//! disks, carried in by the bridge, drive the run to its c > r abort, and a remote
//! monitor receives the run's joint states and its summary.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const BRIDGE: &str = env!("CARGO_BIN_EXE_bridge");
const REMOTE_OBSTACLES: &str = env!("CARGO_BIN_EXE_remote-obstacles");
const REMOTE_MONITOR: &str = env!("CARGO_BIN_EXE_remote-monitor");

/// The stack's binaries, beside this crate's (`cargo test --workspace` builds them all).
fn stack_binary(name: &str) -> PathBuf {
    let path = Path::new(BRIDGE).parent().unwrap().join(name);
    assert!(path.exists(), "{name} is not built beside the bridge: run `cargo test --workspace`");
    path
}

/// A process killed if the test ends before it does.
struct Running(Option<Child>);

impl Running {
    fn spawn(program: &Path, args: &[&str]) -> Running {
        Running::spawn_to(program, args, Stdio::piped())
    }

    fn spawn_to(program: &Path, args: &[&str], stderr: Stdio) -> Running {
        let child = Command::new(program)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .unwrap_or_else(|e| panic!("{}: {e}", program.display()));
        Running(Some(child))
    }

    /// Its output once it has ended by itself, or `None` after `within`.
    fn output_within(mut self, within: Duration) -> Option<Output> {
        let until = Instant::now() + within;
        let child = self.0.as_mut()?;
        while child.try_wait().ok()?.is_none() {
            if Instant::now() > until {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.0.take()?.wait_with_output().ok()
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Some(c) = self.0.as_mut() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// The number just before `what` in `text` (a count a process printed).
fn count_before(text: &str, what: &str) -> u64 {
    let head = text.split(what).next().filter(|h| h.len() < text.len());
    head.and_then(|h| h.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count before `{what}` in: {text}"))
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("trajectory.csv")).map_or(0, |c| c.lines().count().saturating_sub(1))
}

/// One bridged run, realtime (outside obstacles are stamped by the wall clock). It
/// declares the loosest miss tolerance (100 cycles, the heartbeat timeout): this test is
/// about the bridge, and a moment the host takes a core from the controller (here once
/// 67 ms, steal and run queue) is bridged by the plant's hold, not a stop.
fn bridged_run(tmp: &Path) -> (Output, Output, Output, PathBuf) {
    let run = transport::RunDomain::new_unique().run_id().to_string();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let dir = tmp.join("run");
    let bridge = Running::spawn(Path::new(BRIDGE), &["--run", &run, "--listen", &endpoint]);
    // The monitor says when it watches; the run starts after that, so nothing of it
    // goes by before the monitor's interest has reached the bridge.
    std::fs::create_dir_all(tmp).unwrap();
    let monitor_log = tmp.join("monitor.log");
    let monitor = Running::spawn_to(
        Path::new(REMOTE_MONITOR),
        &["--run", &run, "--connect", &endpoint, "--summaries", "1", "--timeout", "120"],
        std::fs::File::create(&monitor_log).unwrap().into(),
    );
    let until = Instant::now() + Duration::from_secs(20);
    while !std::fs::read_to_string(&monitor_log).unwrap_or_default().contains("watching") {
        assert!(Instant::now() < until, "the monitor did not come up");
        std::thread::sleep(Duration::from_millis(10));
    }
    let supervisor = Running::spawn(
        &stack_binary("supervisor"),
        &[
            "start",
            "--no-probe",
            "outside-obstacles",
            "--max-missed",
            "100",
            "--run",
            &run,
            "--out",
            dir.to_str().unwrap(),
        ],
    );
    // The disks' paths start when the publisher does: once the run cycles.
    let until = Instant::now() + Duration::from_secs(60);
    while rows(&dir) == 0 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(10));
    }
    #[rustfmt::skip]
    let _publisher = Running::spawn(Path::new(REMOTE_OBSTACLES), &[
        "--run", &run, "--connect", &endpoint, "--duration", "20",
        "--disk", "1", "0.5", "1.0", "0.08", "0.3", "--velocity", "1", "0", "-0.25",
        "--disk", "2", "1.5", "1.0", "0.08", "0.3", "--velocity", "2", "0", "-0.25",
        "--disk", "3", "2.5", "1.0", "0.08", "0.3", "--velocity", "3", "0", "-0.25",
    ]);
    let sup = supervisor.output_within(Duration::from_secs(90)).expect("the run ends by itself");
    let bridge = bridge.output_within(Duration::from_secs(10)).expect("the bridge leaves after the summary");
    let mut monitor =
        monitor.output_within(Duration::from_secs(10)).expect("the monitor leaves after the summary");
    monitor.stderr = std::fs::read(&monitor_log).unwrap();
    (sup, bridge, monitor, dir)
}

#[test]
fn a_remote_publishers_disks_abort_the_run_and_a_remote_monitor_receives_its_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let (sup, bridge, monitor, dir) = bridged_run(tmp.path());
    let err = text(&sup.stderr);
    assert!(err.contains("c > r: 3 active constraints exceed the redundancy r = 2"), "{err}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let accepted = summary["obstacle_input"]["accepted"].as_u64().unwrap();
    assert!(accepted > 10 && summary["obstacle_input"]["rejected"] == 0, "{}", summary["obstacle_input"]);

    let bridge_err = text(&bridge.stderr);
    assert!(bridge.status.success(), "{bridge_err}");
    // The bridge forwards until the summary; the run takes what came before its end.
    let forwarded = count_before(&bridge_err, " obstacle inputs in (0 refused)");
    assert!(forwarded >= accepted, "{accepted} accepted of {forwarded} forwarded: {bridge_err}");

    // The remote monitor: the summary as the run wrote it, and every joint state.
    let monitor_err = text(&monitor.stderr);
    assert!(monitor.status.success(), "{monitor_err}");
    let received: serde_json::Value = serde_json::from_str(text(&monitor.stdout).trim()).unwrap();
    assert_eq!(received, summary, "the remote summary is summary.json");
    let states = count_before(&monitor_err, " joint states (last seq");
    let cycles = summary["cycles"].as_u64().unwrap();
    assert!(states > cycles, "{states} joint states for {cycles} cycles: {monitor_err}\n{bridge_err}");
    assert!(monitor_err.contains(", 3 commands"), "start, abort and stop: {monitor_err}");
}

#[test]
fn a_message_of_the_wrong_size_is_refused_and_counted() {
    use zenoh::Wait;
    let run = transport::RunDomain::new_unique().run_id().to_string();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let bridge = Running::spawn(Path::new(BRIDGE), &["--run", &run, "--listen", &endpoint]);
    let z = bridge::session(&[], &[endpoint]).unwrap();
    assert!(bridge::wait_for_peer(&z, bridge::CONNECT_TIMEOUT));
    let key = bridge::key(&run, ipc_types::service::OBSTACLE_INPUT.name);
    // The bridge's subscriber may be declared a moment after the session is up.
    let until = Instant::now() + Duration::from_secs(5);
    while Instant::now() < until {
        z.put(&key, vec![0u8; 17]).wait().unwrap();
        std::thread::sleep(Duration::from_millis(50));
    }
    // SIGINT: the bridge says what went through and leaves.
    let pid = bridge.0.as_ref().unwrap().id() as i32;
    // SAFETY: kill(2) of the child this test started and still holds.
    unsafe { libc::kill(pid, libc::SIGINT) };
    let out = bridge.output_within(Duration::from_secs(10)).expect("the bridge leaves on SIGINT");
    let err = text(&out.stderr);
    assert!(err.contains("refused a 17-byte message on"), "{err}");
    assert!(err.contains("0 obstacle inputs in ("), "{err}");
    assert!(transport::domain::shm_files_of(&run).is_empty(), "nothing left in /dev/shm");
}

/// Starts a bridge and a monitor of a fresh run on loopback, the monitor watching.
fn bridge_and_monitor(tmp: &Path) -> (String, Running, Running, PathBuf) {
    let run = transport::RunDomain::new_unique().run_id().to_string();
    let endpoint = format!("tcp/127.0.0.1:{}", free_port());
    let bridge = Running::spawn(Path::new(BRIDGE), &["--run", &run, "--listen", &endpoint]);
    let log = tmp.join("monitor.log");
    let monitor = Running::spawn_to(
        Path::new(REMOTE_MONITOR),
        &["--run", &run, "--connect", &endpoint, "--timeout", "60"],
        std::fs::File::create(&log).unwrap().into(),
    );
    let until = Instant::now() + Duration::from_secs(20);
    while !std::fs::read_to_string(&log).unwrap_or_default().contains("watching") {
        assert!(Instant::now() < until, "the monitor did not come up");
        std::thread::sleep(Duration::from_millis(10));
    }
    (run, bridge, monitor, log)
}

/// A lockstep wrap of `seconds` on run `run`, started.
fn lockstep_wrap(tmp: &Path, run: &str, seconds: f64) -> (Running, PathBuf) {
    let (wrap, _) = arm_model::scenario::Scenario::resolve_source("wrap").unwrap();
    let scenario = tmp.join("wrap-short.toml");
    std::fs::write(&scenario, wrap.replacen("duration_s = 14.0", &format!("duration_s = {seconds}"), 1))
        .unwrap();
    let dir = tmp.join("run");
    let sup = Running::spawn(
        &stack_binary("supervisor"),
        &[
            "start",
            scenario.to_str().unwrap(),
            "--mode",
            "lockstep",
            "--run",
            run,
            "--out",
            dir.to_str().unwrap(),
        ],
    );
    (sup, dir)
}

#[test]
fn any_run_given_an_id_is_bridged_out_lockstep_too() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, bridge, monitor, log) = bridge_and_monitor(tmp.path());
    let sup =
        lockstep_wrap(tmp.path(), &run, 1.0).0.output_within(Duration::from_secs(60)).expect("the run ends");
    assert!(sup.status.success(), "{}", text(&sup.stderr));
    let monitor =
        monitor.output_within(Duration::from_secs(10)).expect("the monitor leaves after the summary");
    let received: serde_json::Value = serde_json::from_str(text(&monitor.stdout).trim()).unwrap();
    assert_eq!((received["scenario"].as_str(), received["completed"].as_bool()), (Some("wrap"), Some(true)));
    assert!(received.get("obstacle_input").is_none(), "a run without [obstacle_input] says nothing of it");
    assert!(bridge.output_within(Duration::from_secs(10)).expect("the bridge leaves").status.success());
    let err = std::fs::read_to_string(&log).unwrap();
    // Per-cycle messages go out drop-on-congestion, by design: a lockstep second's 1001
    // states come in a burst of a few milliseconds, and on a loaded 2-core machine Zenoh
    // may drop some (976 of 1001 in one CI run). Most must arrive; the summary always.
    assert!(count_before(&err, " joint states (last seq") > 900, "{err}");
}

/// The bridge never holds up the run: stopped (SIGSTOP) from the run's first rows to its
/// end, it leaves the run's speed alone; let go, it finds its run gone and ends, saying so.
#[test]
fn a_stopped_bridge_holds_nothing_up_and_ends_with_its_run() {
    let tmp = tempfile::tempdir().unwrap();
    let (run, bridge, _monitor, _) = bridge_and_monitor(tmp.path());
    let pid = bridge.0.as_ref().unwrap().id() as i32;
    let (sup, dir) = lockstep_wrap(tmp.path(), &run, 14.0);
    let until = Instant::now() + Duration::from_secs(30);
    while rows(&dir) == 0 && Instant::now() < until {
        std::thread::sleep(Duration::from_millis(1));
    }
    // SAFETY: kill(2) of the child this test started and still holds.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let sup = sup.output_within(Duration::from_secs(60)).expect("the run ends");
    let err = text(&sup.stderr);
    // A bridge that held the run up would stall it for good (a blocking publisher waits on
    // a reader that never reads): that the run ends, and completes, is the whole claim. How
    // fast it went is the machine's business, not this test's (benches time the stack).
    assert!(sup.status.success(), "{err}");
    assert!(err.contains("x real time"), "the run reached its end: {err}");
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let out = bridge.output_within(Duration::from_secs(10)).expect("the bridge ends with its run");
    let said = text(&out.stderr);
    assert!(
        said.contains("and the summary")
            || said.contains("supervisor is gone and no summary reached the bridge"),
        "{said}"
    );
}
