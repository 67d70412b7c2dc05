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
    require_peers();
    Command::new(SUPERVISOR).arg("start").args(args).arg("--out").arg(out).output().expect("supervisor runs")
}

pub fn summary(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json written");
    serde_json::from_str(&text).expect("valid JSON")
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A copy of a shipped scenario with its duration changed, in `dir`.
pub fn shortened(name: &str, duration_s: f64, dir: &Path) -> PathBuf {
    let (text, _) = arm_model::scenario::Scenario::resolve_source(name).unwrap();
    let start = text.find("duration_s = ").unwrap();
    let end = start + text[start..].find('\n').unwrap();
    let text = format!("{}duration_s = {duration_s}{}", &text[..start], &text[end..]);
    let path = dir.join(format!("{}-short.toml", name.replace('/', "-")));
    std::fs::write(&path, text).unwrap();
    path
}

/// Files in /dev/shm that belong to run `run_id`.
pub fn shm_files_of(run_id: &str) -> Vec<String> {
    let prefix = format!("ccs{run_id}_");
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// Last row of a trajectory.csv as numbers (empty cells as NaN).
pub fn last_row(dir: &Path) -> Vec<f64> {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    csv.lines().last().unwrap().split(',').map(|v| v.parse().unwrap_or(f64::NAN)).collect()
}
