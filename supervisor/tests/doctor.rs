//! `supervisor doctor` measures this machine for half a second and says what it found.
//! The verdict itself is not asserted: it is the machine's, and this one is noisy.

use std::process::Command;

const SUPERVISOR: &str = env!("CARGO_BIN_EXE_supervisor");

#[test]
fn doctor_prints_the_figures_and_a_verdict() {
    let out =
        Command::new(SUPERVISOR).args(["doctor", "--seconds", "0.5"]).output().expect("running supervisor");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "exit {:?}\n{stdout}\n{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    for row in [
        "cycles",
        "wake lateness p50 (us)",
        "wake lateness p99 (us)",
        "wake lateness max (us)",
        "longest streak of late wakes",
        "steal (% of the core)",
        "busy (% of the core)",
        "core 0 settings:",
        "core 1 settings:",
        "RT throttling:",
        "cpuidle:",
    ] {
        assert!(stdout.lines().any(|l| l.starts_with(row)), "no `{row}` row in\n{stdout}");
    }
    // Half a second of 1 ms cycles on each core.
    let cycles = stdout
        .lines()
        .find(|l| l.starts_with("cycles"))
        .map(|l| l.split_whitespace().skip(1).collect::<Vec<_>>());
    assert_eq!(cycles, Some(vec!["500", "500"]), "{stdout}");
    let verdict: Vec<&str> = stdout.lines().filter(|l| l.starts_with("verdict: ")).collect();
    assert_eq!(verdict.len(), 1, "{stdout}");
    let tail = verdict[0].strip_prefix("verdict: holds a 1 ms cycle with 20 missed cycles tolerated: ");
    assert!(
        tail.is_some_and(|t| t.starts_with("likely, because ") || t.starts_with("unlikely, because ")),
        "{}",
        verdict[0]
    );
}

#[test]
fn doctor_json_carries_the_same_and_bad_arguments_are_refused() {
    let out = Command::new(SUPERVISOR)
        .args(["doctor", "--seconds", "0.2", "--max-missed", "7", "--json"])
        .output()
        .expect("running supervisor");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("doctor --json prints JSON");
    assert_eq!(json["max_missed"], 7);
    assert_eq!(json["cores"].as_array().map(Vec::len), Some(2));
    assert_eq!(json["cores"][0]["cycles"], 200);
    assert!(json["verdict"]["sentence"]
        .as_str()
        .is_some_and(|s| s.starts_with("holds a 1 ms cycle with 7 missed cycles tolerated: ")));

    for bad in [&["--seconds", "0"][..], &["--seconds", "-1"], &["--cores", "0,4096"]] {
        let out = Command::new(SUPERVISOR).arg("doctor").args(bad).output().expect("running supervisor");
        assert!(!out.status.success(), "{bad:?} accepted");
        assert!(!out.stderr.is_empty(), "{bad:?}: no reason given");
    }
}
