//! The results of a run (docs/architecture.md, "Results of a run", and for a supervisor
//! that died, "Faults and bad input"): `run.json` (written at the start),
//! `trajectory.csv` (streamed by [`crate::record::Recorder`]), and `summary.json`
//! (from a [`RunStats`] accumulated row by row, so it can be rebuilt from the CSV
//! alone when the supervisor died).

use crate::abort::AbortReason;
use crate::constraint_stats::EqualityError;
use crate::host::HostReport;
use crate::input::InputStats;
use crate::timeliness::Timeliness;
use arm_model::spatial_scenario::SpatialScenario;
use serde::{Deserialize, Serialize};
use std::path::Path;

mod rebuild;
mod stats;

pub use rebuild::{rebuild_summary, stats_of_csv, RebuildError, Rebuilt};
use stats::rms;
pub use stats::{Closest, PhaseStats, PhaseSummary, Phases, RunStats};

pub const RUN_JSON: &str = "run.json";
pub const SUMMARY_JSON: &str = "summary.json";
/// The run's own copy of its scenario: what its processes loaded.
pub const SCENARIO_TOML: &str = "scenario.toml";

/// Percentiles of one latency series, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Percentiles {
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub p9999: f64,
    pub max: f64,
    pub count: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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
    /// The wait strategy of a three-process run (`sleep`, `hybrid`, `spin`).
    pub wait: Option<String>,
    pub driver: String,
    pub redundancy: usize,
    /// Cycles the scenario asked for.
    pub planned_cycles: u64,
    pub abort: Option<(AbortReason, f64)>,
    pub deadline_misses: u64,
    /// Cycles the driver itself started more than a period late.
    pub overruns: u64,
    pub latency: Option<Latency>,
    /// The iceoryx2 domain of a three-process run.
    pub run_id: Option<String>,
    /// What the obstacle input service brought, if the scenario declares one.
    pub obstacle_input: Option<InputStats>,
    /// The tolerance, the missed streaks, the host (three-process runs).
    pub timing: Option<StackTiming>,
    /// A bad sample that came after the run had aborted for another reason.
    pub bad_sample_after_abort: Option<String>,
}

/// What a three-process run's summary.json says of its timeliness and its host.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StackTiming {
    /// The run's miss tolerance, cycles.
    pub max_missed_cycles: u32,
    /// The longest streak of missed cycles, the worst success rate over 100 cycles, the
    /// peers' longest waits.
    #[serde(flatten)]
    pub timeliness: Timeliness,
    /// Steal on the pinned cores and the peers' time kept off them: realtime runs only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host: Option<HostReport>,
}

/// `summary.json`: the keys of docs/architecture.md, "Results of a run", with these names.
/// It reads back what it wrote ([`Summary::read`]), to the byte.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub mode: String,
    /// The wait strategy of a three-process run (`sleep`, `hybrid`, `spin`).
    pub wait: Option<String>,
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
    /// `false` when the scenario turned avoidance off (`[avoidance] enabled = false`):
    /// the obstacles were measured, never constraints. Written only then.
    #[serde(default = "avoiding", skip_serializing_if = "is_avoiding")]
    pub avoidance: bool,
    pub peak_torque_nm: f64,
    /// Null when the supervisor died and the count died with it.
    pub deadline_misses: Option<u64>,
    /// Cycles the driver itself started more than a period late; null as above.
    pub overruns: Option<u64>,
    pub latency_us: Option<Latency>,
    /// The run's iceoryx2 domain (`ccs<run_id>_`), three-process modes only.
    pub run_id: Option<String>,
    /// Outside obstacle sets accepted, rejected (and the first reason), and outside
    /// obstacles expired: only for a scenario with `[obstacle_input]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub obstacle_input: Option<InputStats>,
    /// Each equality constraint's tracking error: only for a scenario that has them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub equality_constraints: Vec<EqualityError>,
    /// Each joint's smallest margin to its limits, rad: only for an arm with limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub joint_limit_margins_rad: Option<Vec<f64>>,
    /// Three-process runs only: the tolerance, the missed streaks, the host.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub timing: Option<StackTiming>,
    /// A peer's sample that failed validation after the run had aborted for another
    /// reason (the reason stays the first): only for a run that had one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bad_sample_after_abort: Option<String>,
    /// An aborted run's tracking and braking phases apart: only for a run whose arm
    /// braked after an abort.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub phases: Option<Phases>,
    /// Spatial arms only: the arm's model, and the errors of the first second apart.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub spatial: Option<SpatialKeys>,
}

/// What a spatial arm's summary has beyond a planar one's: the model the arm was built
/// from, and its tracking errors with the first second (the adaptive gains building up)
/// apart from the rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpatialKeys {
    pub arm: String,
    pub joints: usize,
    pub gravity_compensation: bool,
    pub start_error_max_m: f64,
    pub tracking_error_max_after_1s_m: f64,
    pub tracking_error_rms_after_1s_m: f64,
    /// The smallest margin of any joint to its limits, rad; null without limits.
    pub min_joint_limit_margin_rad: Option<f64>,
}

/// The arm a spatial run's summary names (a planar run's names none).
#[derive(Debug, Clone, PartialEq)]
pub struct ArmModel {
    /// The URDF's robot name.
    pub name: String,
    pub joints: usize,
    /// Whether the driver adds G(q) to every torque.
    pub gravity_compensation: bool,
}

impl ArmModel {
    pub fn of(s: &SpatialScenario) -> ArmModel {
        ArmModel {
            name: s.model.name.clone(),
            joints: s.joints(),
            gravity_compensation: s.arm.gravity_compensation,
        }
    }

    fn keys(&self, stats: &RunStats) -> SpatialKeys {
        let margin = stats.constraints.min_margin();
        SpatialKeys {
            arm: self.name.clone(),
            joints: self.joints,
            gravity_compensation: self.gravity_compensation,
            start_error_max_m: stats.start_error_max,
            tracking_error_max_after_1s_m: stats.settled_error_max,
            tracking_error_rms_after_1s_m: rms(stats.settled_error_sq_sum, stats.settled_rows),
            min_joint_limit_margin_rad: margin.is_finite().then_some(margin),
        }
    }
}

impl Summary {
    /// The summary of a run that ended under the supervisor's eyes (`arm`: a spatial
    /// arm's model).
    pub fn new(outcome: &Outcome, stats: &RunStats, period_s: f64, arm: Option<&ArmModel>) -> Summary {
        let cycles = stats.cycles;
        let aborted = outcome.abort.is_some();
        Summary {
            scenario: outcome.scenario.clone(),
            mode: outcome.mode.clone(),
            wait: outcome.wait.clone(),
            driver: outcome.driver.clone(),
            cycles,
            sim_time_s: cycles as f64 * period_s,
            completed: !aborted && cycles >= outcome.planned_cycles,
            aborted,
            abort_reason: outcome.abort.as_ref().map(|(r, _)| r.to_string()),
            abort_time_s: outcome.abort.as_ref().map(|(_, t)| *t),
            deadline_misses: Some(outcome.deadline_misses),
            overruns: Some(outcome.overruns),
            latency_us: outcome.latency,
            run_id: outcome.run_id.clone(),
            obstacle_input: outcome.obstacle_input.clone(),
            timing: outcome.timing.clone(),
            bad_sample_after_abort: outcome.bad_sample_after_abort.clone(),
            ..Summary::of_rows(stats, outcome.redundancy, arm)
        }
    }

    /// The summary of a run whose supervisor died: what `run.json` and the rows on
    /// disk tell, nothing more.
    pub fn supervisor_died(info: &RunInfo, stats: &RunStats, arm: Option<&ArmModel>) -> Summary {
        Summary {
            scenario: info.scenario.clone(),
            mode: info.mode.clone(),
            wait: info.wait.clone(),
            driver: info.driver.clone(),
            cycles: stats.cycles,
            sim_time_s: stats.cycles as f64 * info.period_s,
            completed: false,
            aborted: true,
            abort_reason: Some(SUPERVISOR_DIED.into()),
            abort_time_s: stats.last_t,
            deadline_misses: None,
            overruns: None,
            latency_us: None,
            run_id: info.run_id.clone(),
            ..Summary::of_rows(stats, info.redundancy, arm)
        }
    }

    /// The keys the rows alone decide.
    fn of_rows(stats: &RunStats, redundancy: usize, arm: Option<&ArmModel>) -> Summary {
        let closest = stats.closest;
        Summary {
            scenario: String::new(),
            mode: String::new(),
            wait: None,
            driver: String::new(),
            cycles: stats.cycles,
            sim_time_s: 0.0,
            completed: false,
            aborted: false,
            abort_reason: None,
            abort_time_s: None,
            tracking_error_max_m: stats.tracking_error_max,
            tracking_error_rms_m: stats.tracking_error_rms(),
            min_clearance_m: closest.map(|c| c.clearance),
            min_clearance_time_s: closest.map(|c| c.t),
            min_clearance_link: closest.map(|c| c.link + 1),
            max_active_constraints: stats.max_active,
            redundancy,
            avoidance: stats.constraints.avoiding(),
            peak_torque_nm: stats.peak_torque,
            deadline_misses: None,
            overruns: None,
            latency_us: None,
            run_id: None,
            obstacle_input: None,
            equality_constraints: stats.constraints.equalities(),
            joint_limit_margins_rad: stats.constraints.margins(),
            timing: None,
            bad_sample_after_abort: None,
            phases: stats.phases(),
            spatial: arm.map(|a| a.keys(stats)),
        }
    }

    /// Writes `summary.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), WriteError> {
        write_json(&dir.join(SUMMARY_JSON), self)
    }

    /// Reads `summary.json` of `dir`, of either kind of arm and any mode.
    pub fn read(dir: &Path) -> Result<Summary, ReadError> {
        read_json(&dir.join(SUMMARY_JSON))
    }

    /// The outcome in a sentence: `completed: ...` or `aborted at ...: why`.
    pub fn outcome_sentence(&self) -> String {
        outcome_sentence(
            self.abort_reason.as_deref(),
            self.abort_time_s,
            self.completed,
            self.cycles,
            self.sim_time_s,
        )
    }
}

fn avoiding() -> bool {
    true
}

fn is_avoiding(on: &bool) -> bool {
    *on
}

/// A run's outcome in a sentence, as `run.mcap` ends with it: `completed: ...`, or why
/// and when it was aborted.
pub fn outcome_sentence(
    abort_reason: Option<&str>,
    abort_time_s: Option<f64>,
    completed: bool,
    cycles: u64,
    sim_time_s: f64,
) -> String {
    match (abort_reason, abort_time_s) {
        (Some(why), Some(at)) => format!("aborted at {at:.3} s: {why}; {cycles} cycles"),
        (Some(why), None) => format!("aborted: {why}; {cycles} cycles"),
        _ if completed => format!("completed: {cycles} cycles, {sim_time_s:.3} s"),
        _ => format!("ended after {cycles} cycles"),
    }
}

/// The abort reason of a summary rebuilt after the supervisor was killed.
pub const SUPERVISOR_DIED: &str = "supervisor died";

/// `run.json`: what a run is, written before its first cycle so that a run whose
/// supervisor was killed can still be summarised (`supervisor report DIR`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    pub scenario: String,
    pub mode: String,
    /// The wait strategy of a three-process run (`sleep`, `hybrid`, `spin`).
    #[serde(default)]
    pub wait: Option<String>,
    pub driver: String,
    /// The iceoryx2 run id of a three-process run.
    pub run_id: Option<String>,
    pub redundancy: usize,
    pub planned_cycles: u64,
    pub period_s: f64,
    pub links: usize,
    /// The run's miss tolerance, cycles (three-process runs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_missed_cycles: Option<u32>,
}

impl RunInfo {
    pub fn write(&self, dir: &Path) -> Result<(), WriteError> {
        write_json(&dir.join(RUN_JSON), self)
    }

    pub fn read(dir: &Path) -> Result<RunInfo, ReadError> {
        read_json(&dir.join(RUN_JSON))
    }
}

pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, ReadError> {
    let text = std::fs::read_to_string(path).map_err(|e| ReadError::at(path, e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| ReadError::at(path, e.to_string()))
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), WriteError> {
    let json = serde_json::to_string_pretty(value).map_err(|e| WriteError::new(path, e.into()))?;
    // Whole or not at all: a reader never sees half a file, even if this process dies.
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, json + "\n").map_err(|e| WriteError::new(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| WriteError::new(path, e))
}

#[derive(Debug, thiserror::Error)]
#[error("cannot write {path}: {source}")]
pub struct WriteError {
    path: String,
    source: std::io::Error,
}

impl WriteError {
    pub fn new(path: &Path, source: std::io::Error) -> WriteError {
        WriteError { path: path.display().to_string(), source }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ReadError {
    path: String,
    message: String,
}

impl ReadError {
    pub(crate) fn at(path: &Path, message: String) -> ReadError {
        ReadError { path: path.display().to_string(), message }
    }
}
