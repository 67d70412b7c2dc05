//! Helpers for tests that run the supervisor binary as a user would.

#![allow(dead_code)]

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const SUPERVISOR: &str = env!("CARGO_BIN_EXE_supervisor");

/// The plant and controller binaries must sit beside the supervisor, as they do after
/// `cargo build` or `cargo test --workspace`.
pub fn require_peers() {
    let dir = Path::new(SUPERVISOR).parent().unwrap();
    for peer in ["plant", "controller"] {
        assert!(
            dir.join(peer).exists(),
            "{peer} is not built beside the supervisor: run `cargo test --workspace`"
        );
    }
}

pub fn start(args: &[&str], out: &Path) -> Output {
    start_with_env(args, &[], out)
}

/// `supervisor start ARGS --out OUT` with `env` set for it and the children it spawns.
/// Without the start's probe of the host (`--no-probe`): it takes a second or more of
/// every realtime run and decides nothing a test asserts; `tolerance.rs` tests it.
pub fn start_with_env(args: &[&str], env: &[(&str, &str)], out: &Path) -> Output {
    require_peers();
    Command::new(SUPERVISOR)
        .args(["start", "--no-probe"])
        .args(args)
        .arg("--out")
        .arg(out)
        .envs(env.iter().copied())
        .output()
        .expect("supervisor runs")
}

/// `summary.json` of `dir`, after checking that the one summary type reads it back and
/// writes it again to the byte (every test that reads a summary checks its kind).
pub fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    let typed = recording::results::Summary::read(dir).expect("summary.json reads as a Summary");
    assert_eq!(
        serde_json::to_string_pretty(&typed).unwrap() + "\n",
        text,
        "the summary read back and written again"
    );
    serde_json::from_str(&text).expect("valid JSON")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `supervisor start SCENARIO` (realtime) into `tmp/rt`: its output and its directory.
/// Once, with [`LOOSEST_TOLERANCE`]: a run is never repeated hoping for a calmer moment
/// (README, "The miss tolerance").
pub fn realtime_run(scenario: &Path, tmp: &Path) -> (Output, PathBuf) {
    let out = tmp.join("rt");
    (start(&[&[scenario.to_str().unwrap()][..], &LOOSEST_TOLERANCE].concat(), &out), out)
}

/// For a realtime run in a test whose subject is not the miss tolerance: the loosest
/// one the contract allows (100 cycles, the heartbeat timeout, past which a run stops
/// anyway). A moment this shared 2-core VM's host keeps a core from the controller (tens
/// of milliseconds now and then, named in the stop when it exceeds the tolerance) is
/// then bridged by the plant's hold, so the test judges what it is about.
/// `tolerance.rs` and `torque_guard.rs` test the tolerance itself, with injected stalls.
pub const LOOSEST_TOLERANCE: [&str; 2] = ["--max-missed", "100"];

/// A copy of a shipped scenario with its duration changed, in `dir`.
pub fn shortened(name: &str, duration_s: f64, dir: &Path) -> PathBuf {
    variant(name, "short", dir, |text| {
        let start = text.find("duration_s = ").unwrap();
        let end = start + text[start..].find('\n').unwrap();
        format!("{}duration_s = {duration_s}{}", &text[..start], &text[end..])
    })
}

/// A copy of a shipped scenario with avoidance off (`[avoidance] enabled = false`), in
/// `dir`.
pub fn unavoided(name: &str, dir: &Path) -> PathBuf {
    variant(name, "unavoided", dir, |text| match text.find("[avoidance]\n") {
        Some(at) => format!("{}[avoidance]\nenabled = false\n{}", &text[..at], &text[at + 12..]),
        None => format!("{text}\n[avoidance]\nenabled = false\n"),
    })
}

/// A copy of a shipped scenario, its text changed by `edit`, in `dir` as
/// `<name>-<tag>.toml`; a spatial scenario's URDF goes beside it, where its `arm.urdf`
/// looks.
pub fn variant(name: &str, tag: &str, dir: &Path, edit: impl FnOnce(&str) -> String) -> PathBuf {
    let (text, _) = arm_model::scenario::Scenario::resolve_source(name).unwrap();
    let text = edit(&text);
    let path = dir.join(format!("{}-{tag}.toml", name.replace('/', "-")));
    if let Some(line) = text.lines().find(|l| l.trim_start().starts_with("urdf = \"")) {
        let urdf = line.split('"').nth(1).unwrap();
        let from = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(urdf);
        std::fs::create_dir_all(dir.join(urdf).parent().unwrap()).unwrap();
        std::fs::copy(from, dir.join(urdf)).unwrap();
    }
    std::fs::write(&path, text).unwrap();
    path
}

/// A shipped scenario shortened to `duration_s` and run in `mode` into `tmp/run`; it
/// must succeed. Returns the results directory.
pub fn completed_run(name: &str, duration_s: f64, mode: &str, tmp: &Path) -> PathBuf {
    let scenario = shortened(name, duration_s, tmp);
    let dir = tmp.join("run");
    let o = start(&[scenario.to_str().unwrap(), "--mode", mode], &dir);
    assert!(o.status.success(), "{name} ({mode}): {}", stderr(&o));
    dir
}

/// Files in /dev/shm that belong to run `run_id`.
#[allow(unused_imports)]
pub use transport::domain::shm_files_of;

/// Last row of a trajectory.csv as numbers (empty cells as NaN).
pub fn last_row(dir: &Path) -> Vec<f64> {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    csv.lines().last().unwrap().split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()
}

/// Starts `supervisor start ARGS --out OUT` and returns at once, its output piped.
pub fn spawn_start(args: &[&str], out: &Path) -> std::process::Child {
    require_peers();
    Command::new(SUPERVISOR)
        .args(["start", "--no-probe"])
        .args(args)
        .arg("--out")
        .arg(out)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("supervisor starts")
}

/// The name (comm) and parent of a live process.
fn comm_and_parent(pid: i32) -> Option<(String, u32)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // pid (comm) state ppid ...
    let (open, close) = (stat.find('(')?, stat.rfind(')')?);
    let ppid = stat.get(close + 2..)?.split(' ').nth(1)?.parse().ok()?;
    Some((stat[open + 1..close].to_string(), ppid))
}

/// The pids of `parent`'s children called `name`, once there is one (empty if none
/// came within `within`).
pub fn children_named(parent: u32, name: &str, within: std::time::Duration) -> Vec<i32> {
    let until = std::time::Instant::now() + within;
    loop {
        let found: Vec<i32> = std::fs::read_dir("/proc")
            .unwrap()
            .flatten()
            .filter_map(|e| e.file_name().to_string_lossy().parse::<i32>().ok())
            .filter(|&pid| comm_and_parent(pid).is_some_and(|(comm, ppid)| ppid == parent && comm == name))
            .collect();
        if !found.is_empty() || std::time::Instant::now() > until {
            return found;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// Processes a test started indirectly (a killed supervisor's plant and controller),
/// killed when it ends, pass or fail; each only if it still has its name, so a
/// reused pid is never hit.
pub struct Orphans(pub Vec<(i32, String)>);

impl Drop for Orphans {
    fn drop(&mut self) {
        for (pid, name) in &self.0 {
            if comm_and_parent(*pid).is_some_and(|(comm, _)| comm == *name) {
                // SAFETY: plain kill(2) of a process this test caused to exist.
                unsafe { libc::kill(*pid, libc::SIGKILL) };
            }
        }
    }
}

/// The complete lines of a trajectory.csv (each ended by its newline), header first.
pub fn complete_lines(dir: &Path) -> Vec<String> {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap_or_default();
    let end = csv.rfind('\n').map_or(0, |i| i + 1);
    csv[..end].lines().map(str::to_string).collect()
}

/// Waits until trajectory.csv of `dir` holds at least one complete row; false if
/// none came within `within`.
pub fn wait_for_rows(dir: &Path, within: std::time::Duration) -> bool {
    let until = std::time::Instant::now() + within;
    while std::time::Instant::now() < until {
        let csv = std::fs::read(dir.join("trajectory.csv")).unwrap_or_default();
        if csv.iter().filter(|&&b| b == b'\n').count() >= 2 {
            return true;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    false
}

/// (t, active constraints) of every row of trajectory.csv.
pub fn active_by_row(dir: &Path) -> Vec<(f64, u64)> {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|&h| h == "active_constraints").unwrap();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            (cells[0].parse().unwrap(), cells[col].parse().unwrap())
        })
        .collect()
}
