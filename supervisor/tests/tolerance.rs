//! The miss tolerance (README, "The miss tolerance"), end to end in short realtime
//! runs: a controller kept off its work for less than the run's tolerance is bridged by
//! the driver and counted; for longer, the arm stops safely and the stop names the gap.
//! The stalls are injected (`CCS_INJECT=controller:stall-<ms>@<cycle>`), never waited
//! for; the Python driver's side of it is in `drivers/main.rs`.

use crate::common::*;
use serde_json::Value;
use std::path::Path;
use std::process::Output;

/// `wrap` shortened to 1.5 s, run in realtime with the controller stalled `ms` at cycle
/// 500 and `args` added.
fn stalled(ms: u64, args: &[&str], tmp: &Path) -> (Output, Value, std::path::PathBuf) {
    let scenario = shortened("wrap", 1.5, tmp);
    let dir = tmp.join(format!("stall-{ms}"));
    let inject = format!("controller:stall-{ms}@500");
    let mut all = vec![scenario.to_str().unwrap()];
    all.extend_from_slice(args);
    let o = start_with_env(&all, &[("CCS_INJECT", &inject)], &dir);
    let s = summary(&dir);
    (o, s, dir)
}

#[test]
fn a_stall_shorter_than_the_tolerance_is_bridged_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let (o, s, dir) = stalled(10, &[], tmp.path());
    assert!(o.status.success(), "a 10 ms stall is within the default tolerance: {}", stderr(&o));
    assert_eq!(s["max_missed_cycles"], 20, "{s}");
    // About 10 cycles in a row; fewer if the host held the plant back meanwhile (its
    // late cycles then come in a burst), never more than the tolerance, or it stopped.
    let streak = s["longest_miss_streak"].as_u64().unwrap();
    assert!((2..=20).contains(&streak), "a 10 ms stall is a streak of misses: {streak}");
    assert!(s["worst_success_rate_100"].as_f64().unwrap() <= 0.98, "{s}");
    let wait = s["controller_longest_wait_ms"].as_f64().unwrap();
    assert!(wait >= 2.0, "the states the stall left waited: {wait} ms");
    // The host's view of the run is there, each pinned core with its steal share.
    let cores = s["host"]["cores"].as_array().expect("host.cores");
    assert_eq!(cores.len(), 2, "{s}");
    assert!(cores.iter().all(|c| c["steal_share"].as_f64().is_some_and(|v| (0.0..=1.0).contains(&v))));
    // ...and run.mcap's /host channel has its 10 ms windows, in time order.
    let bytes = std::fs::read(dir.join("run.mcap")).unwrap();
    let mut windows = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        if m.channel.topic == "/host" {
            windows.push(serde_json::from_slice::<Value>(&m.data).unwrap());
        }
    }
    assert!(windows.len() >= 100, "{} windows in a 1.5 s run", windows.len());
    let walls: Vec<f64> = windows.iter().map(|w| w["wall_s"].as_f64().unwrap()).collect();
    assert!(walls.windows(2).all(|w| w[1] > w[0]), "in order");
    let w = &windows[windows.len() / 2];
    assert_eq!(w["cores"].as_array().map(Vec::len), Some(2), "{w}");
    assert_eq!(w["peers"][1]["peer"], "controller", "{w}");
}

#[test]
fn a_stall_longer_than_the_tolerance_stops_the_arm_and_names_the_gap() {
    let tmp = tempfile::tempdir().unwrap();
    let (o, s, dir) = stalled(60, &[], tmp.path());
    let err = stderr(&o);
    assert!(!o.status.success(), "{err}");
    let reason = s["abort_reason"].as_str().unwrap();
    assert!(
        reason.contains(" ms at t = 0.50"),
        "the gap is timed from the first state left unanswered: {reason}"
    );
    let stop = "no valid torque for 21 cycles, over the tolerance of 20; the plant made a safe stop";
    assert!(reason.ends_with(stop), "{reason}");
    // With the evidence: what the host took of core 1 meanwhile. The stall sleeps, so
    // the controller is named, unless the host happened to take the core too.
    assert!(reason.contains("(steal ") && reason.contains("run queue "), "{reason}");
    assert!(
        reason.contains("neither the host (steal")
            || reason.starts_with("the host kept the controller's core 1"),
        "{reason}"
    );
    assert_eq!(s["longest_miss_streak"], 21, "{s}");
    // The arm was braked to rest: the last row is still.
    let last = last_row(&dir);
    let rates = &last[5..9];
    assert!(rates.iter().all(|w| w.abs() < 0.05), "still moving at the end: {rates:?}");
}

/// In lockstep the plant waits 1 s for a torque while the arm stands still; one that
/// has not come by then is no moment's delay, and holding an old torque would make the
/// rows depend on the host: the arm stops at once, and the stop says so.
#[test]
fn in_lockstep_a_torque_missing_for_the_whole_wait_stops_the_arm_at_once() {
    let tmp = tempfile::tempdir().unwrap();
    let (o, s, dir) = stalled(2300, &["--mode", "lockstep"], tmp.path());
    assert!(!o.status.success(), "{}", stderr(&o));
    let reason = s["abort_reason"].as_str().unwrap();
    assert!(
        reason.ends_with("no valid torque within the lockstep wait of 1 s; the plant made a safe stop"),
        "{reason}"
    );
    assert!(reason.contains(" ms at t = 0.50"), "{reason}");
    assert_eq!(s["deadline_misses"], 1, "{s}");
    // No torque was held: a held one repeats the row before it exactly.
    let rows = complete_lines(&dir);
    let tau = |line: &str| line.split(',').skip(9).take(4).map(str::to_string).collect::<Vec<_>>();
    for k in 490..520 {
        assert_ne!(tau(&rows[k]), tau(&rows[k + 1]), "row {k}'s torque was held");
    }
}

#[test]
fn the_tolerance_is_the_users_over_the_scenarios() {
    let tmp = tempfile::tempdir().unwrap();
    // 15 ms is more than 5 cycles: the user's tolerance stops the arm...
    let (o, s, dir) = stalled(15, &["--max-missed", "5"], tmp.path());
    assert!(!o.status.success());
    assert!(
        s["abort_reason"].as_str().unwrap().contains("no valid torque for 6 cycles, over the tolerance of 5"),
        "{s}"
    );
    let info: Value = serde_json::from_str(&std::fs::read_to_string(dir.join("run.json")).unwrap()).unwrap();
    assert_eq!(info["max_missed_cycles"], 5, "run.json records the tolerance");
    // ...as the scenario's does, unless the user says otherwise.
    let file = shortened("wrap", 1.5, tmp.path());
    let text = std::fs::read_to_string(&file).unwrap() + "\n[safety]\nmax_missed_cycles = 5\n";
    std::fs::write(&file, text).unwrap();
    let inject = [("CCS_INJECT", "controller:stall-15@500")];
    let run = |extra: &[&str], out: &str| {
        let mut args = vec![file.to_str().unwrap()];
        args.extend_from_slice(extra);
        let out = tmp.path().join(out);
        (start_with_env(&args, &inject, &out), summary(&out))
    };
    let (o, s) = run(&[], "scenario");
    assert!(!o.status.success() && s["max_missed_cycles"] == 5, "{s}");
    let (o, s) = run(&["--max-missed", "40"], "user");
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(s["max_missed_cycles"], 40);
}

#[test]
fn a_tolerance_over_the_contracts_limit_is_refused_naming_it() {
    let tmp = tempfile::tempdir().unwrap();
    let o = start(&["wrap", "--max-missed", "101"], &tmp.path().join("cli"));
    assert!(!o.status.success());
    assert!(stderr(&o).contains("--max-missed"), "{}", stderr(&o));
    let file = shortened("wrap", 0.5, tmp.path());
    let text = std::fs::read_to_string(&file).unwrap() + "\n[safety]\nmax_missed_cycles = 500\n";
    std::fs::write(&file, text).unwrap();
    let o = start(&[file.to_str().unwrap(), "--mode", "in-process"], &tmp.path().join("file"));
    assert!(!o.status.success());
    assert!(stderr(&o).contains("safety.max_missed_cycles"), "{}", stderr(&o));
}

/// A realtime start probes the host first and says its verdict; `--no-probe` (which
/// the other tests pass) skips it.
#[test]
fn a_realtime_start_probes_the_host_first_and_says_so() {
    let tmp = tempfile::tempdir().unwrap();
    let scenario = shortened("wrap", 0.2, tmp.path());
    let o = std::process::Command::new(SUPERVISOR)
        .args(["start", scenario.to_str().unwrap(), "--out"])
        .arg(tmp.path().join("run"))
        .output()
        .unwrap();
    let err = stderr(&o);
    let line = err.lines().find(|l| l.starts_with("supervisor: probe: ")).unwrap_or_else(|| panic!("{err}"));
    assert!(line.contains("holds a 1 ms cycle with 20 missed cycles tolerated: "), "{line}");
    let (o, _, _) = stalled(0, &[], tmp.path());
    assert!(!stderr(&o).contains("probe:"), "--no-probe: {}", stderr(&o));
}
