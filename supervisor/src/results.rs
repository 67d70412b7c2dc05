//! The results of a run, SPEC section 6: `summary.json` and `trajectory.csv`.

use crate::record::CycleRecord;
use crate::safety::AbortReason;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// Percentiles of one latency series, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub p9999: f64,
    pub max: f64,
    pub count: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Latency {
    pub rtt: Percentiles,
    pub compute: Percentiles,
    pub wake_lateness: Percentiles,
}

/// How a run ended, as the loop that ran it saw it.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub scenario: String,
    pub mode: String,
    pub driver: String,
    pub redundancy: usize,
    /// Cycles the scenario asked for.
    pub planned_cycles: u64,
    pub abort: Option<(AbortReason, f64)>,
    pub deadline_misses: u64,
    pub latency: Option<Latency>,
    /// The iceoryx2 domain of a three-process run.
    pub run_id: Option<String>,
}

/// `summary.json`: the keys of SPEC section 6, with these names.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub mode: String,
    pub driver: String,
    pub cycles: u64,
    pub sim_time_s: f64,
    pub completed: bool,
    pub aborted: bool,
    pub abort_reason: Option<String>,
    pub abort_time_s: Option<f64>,
    pub tracking_error_max_m: f64,
    pub tracking_error_rms_m: f64,
    pub min_clearance_m: Option<f64>,
    pub min_clearance_time_s: Option<f64>,
    /// 1-based.
    pub min_clearance_link: Option<usize>,
    pub max_active_constraints: usize,
    pub redundancy: usize,
    pub peak_torque_nm: f64,
    pub deadline_misses: u64,
    pub latency_us: Option<Latency>,
    /// The run's iceoryx2 domain (`ccs<run_id>_`), three-process modes only.
    pub run_id: Option<String>,
}

impl Summary {
    pub fn new(outcome: &Outcome, records: &[CycleRecord], period_s: f64) -> Summary {
        let tracked: Vec<f64> =
            records.iter().filter(|r| r.tracking).map(CycleRecord::tracking_error).collect();
        let max_err = tracked.iter().copied().fold(0.0, f64::max);
        let rms = if tracked.is_empty() {
            0.0
        } else {
            (tracked.iter().map(|e| e * e).sum::<f64>() / tracked.len() as f64).sqrt()
        };
        let closest = records
            .iter()
            .filter(|r| r.min_clearance.is_finite())
            .min_by(|a, b| a.min_clearance.total_cmp(&b.min_clearance));
        let cycles = records.len() as u64;
        let aborted = outcome.abort.is_some();
        Summary {
            scenario: outcome.scenario.clone(),
            mode: outcome.mode.clone(),
            driver: outcome.driver.clone(),
            cycles,
            sim_time_s: cycles as f64 * period_s,
            completed: !aborted && cycles >= outcome.planned_cycles,
            aborted,
            abort_reason: outcome.abort.as_ref().map(|(r, _)| r.to_string()),
            abort_time_s: outcome.abort.as_ref().map(|(_, t)| *t),
            tracking_error_max_m: max_err,
            tracking_error_rms_m: rms,
            min_clearance_m: closest.map(|r| r.min_clearance),
            min_clearance_time_s: closest.map(|r| r.t),
            min_clearance_link: closest.map(|r| r.min_clearance_link + 1),
            max_active_constraints: records.iter().map(|r| r.active).max().unwrap_or(0),
            redundancy: outcome.redundancy,
            peak_torque_nm: records.iter().flat_map(|r| r.tau().iter().map(|t| t.abs())).fold(0.0, f64::max),
            deadline_misses: outcome.deadline_misses,
            latency_us: outcome.latency,
            run_id: outcome.run_id.clone(),
        }
    }
}

/// One row per cycle: t, theta, theta_dot, tau, X, X_d, active constraints, min
/// clearance. Floats print in Rust's shortest round-trip form, so equal files mean
/// bit-identical trajectories.
pub fn trajectory_csv(records: &[CycleRecord]) -> String {
    let n = records.first().map_or(0, |r| r.links);
    let mut out = String::with_capacity(records.len() * 40 * (n + 2));
    out.push('t');
    for name in ["theta", "theta_dot", "tau"] {
        for i in 1..=n {
            let _ = write!(out, ",{name}_{i}");
        }
    }
    out.push_str(",x,y,x_d,y_d,active_constraints,min_clearance_m,min_clearance_link\n");
    for r in records {
        let _ = write!(out, "{}", r.t);
        for v in r.theta().iter().chain(r.theta_dot()).chain(r.tau()) {
            let _ = write!(out, ",{v}");
        }
        let _ = write!(out, ",{},{},{},{},{}", r.x[0], r.x[1], r.x_d[0], r.x_d[1], r.active);
        if r.min_clearance.is_finite() {
            let _ = writeln!(out, ",{},{}", r.min_clearance, r.min_clearance_link + 1);
        } else {
            out.push_str(",,\n");
        }
    }
    out
}

#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct WriteError {
    path: String,
    source: std::io::Error,
}

/// Writes `summary.json` and `trajectory.csv` into `dir`, creating it.
pub fn write(dir: &Path, summary: &Summary, records: &[CycleRecord]) -> Result<(), WriteError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| WriteError { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let json = serde_json::to_string_pretty(summary)
        .map_err(|e| WriteError { path: "summary.json".into(), source: e.into() })?;
    let p = dir.join("summary.json");
    std::fs::write(&p, json + "\n").map_err(io(&p))?;
    let p = dir.join("trajectory.csv");
    std::fs::write(&p, trajectory_csv(records)).map_err(io(&p))?;
    Ok(())
}
