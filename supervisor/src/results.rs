//! The results of a run (docs/architecture.md, "Results of a run", and for a supervisor
//! that died, "Faults and bad input"): `run.json` (written at the start),
//! `trajectory.csv` (streamed by [`crate::record::Recorder`]), and `summary.json`
//! (from a [`RunStats`] accumulated row by row, so it can be rebuilt from the CSV
//! alone when the supervisor died).

use crate::host_watch::HostReport;
use crate::obstacle_input::InputStats;
use crate::record::CycleRecord;
use crate::safety::{AbortReason, Observation, SafetyMonitor};
use crate::timeliness::Timeliness;
use arm_model::equality::{KinematicFunction, MAX_EQUALITIES};
use arm_model::links::Kinematics;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::{is_spatial, SpatialScenario};
use arm_model::{with_links, Joints, MAX_LINKS};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::io::BufRead;
use std::path::Path;

pub const RUN_JSON: &str = "run.json";
pub const SUMMARY_JSON: &str = "summary.json";
pub const TRAJECTORY_CSV: &str = "trajectory.csv";
/// The run's own copy of its scenario: what its processes loaded.
pub const SCENARIO_TOML: &str = "scenario.toml";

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
}

/// What a three-process run's summary.json says of its timeliness and its host.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StackTiming {
    /// The run's miss tolerance, cycles.
    pub max_missed_cycles: u32,
    /// The longest streak of missed cycles, the worst success rate over 100 cycles, the
    /// peers' longest waits.
    #[serde(flatten)]
    pub timeliness: Timeliness,
    /// Steal on the pinned cores and the peers' time kept off them: realtime runs only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub host: Option<HostReport>,
}

/// `summary.json`: the keys of docs/architecture.md, "Results of a run", with these names.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    #[serde(skip_serializing_if = "Option::is_none")]
    pub obstacle_input: Option<InputStats>,
    /// Each equality constraint's tracking error: only for a scenario that has them.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub equality_constraints: Vec<EqualityError>,
    /// Each joint's smallest margin to its limits, rad: only for an arm with limits.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub joint_limit_margins_rad: Option<Vec<f64>>,
    /// Three-process runs only: the tolerance, the missed streaks, the host.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub timing: Option<StackTiming>,
    /// Spatial arms only: the arm's model, and the errors of the first second apart.
    #[serde(flatten, skip_serializing_if = "Option::is_none")]
    pub spatial: Option<SpatialKeys>,
}

/// What a spatial arm's summary has beyond a planar one's: the model the arm was built
/// from, and its tracking errors with the first second (the adaptive gains building up)
/// apart from the rest.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
            peak_torque_nm: stats.peak_torque,
            deadline_misses: None,
            overruns: None,
            latency_us: None,
            run_id: None,
            obstacle_input: None,
            equality_constraints: stats.constraints.equalities(),
            joint_limit_margins_rad: stats.constraints.margins(),
            timing: None,
            spatial: arm.map(|a| a.keys(stats)),
        }
    }

    /// Writes `summary.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), WriteError> {
        write_json(&dir.join(SUMMARY_JSON), self)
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

/// The closest approach of any link to any obstacle surface.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Closest {
    pub clearance: f64,
    pub t: f64,
    /// 0-based.
    pub link: usize,
}

/// What `summary.json` says about the rows, accumulated one row at a time: bounded
/// memory for any duration, and the same accumulator serves a run in progress and a
/// CSV read back from disk. The definitions are those of docs/architecture.md,
/// "Results of a run": tracking error over the rows where the task ran, the first
/// smallest finite clearance, the largest active count and absolute torque over all rows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RunStats {
    pub cycles: u64,
    /// Time of the last row.
    pub last_t: Option<f64>,
    pub tracking_rows: u64,
    pub tracking_error_max: f64,
    /// Sum of squared tracking errors, in row order.
    pub tracking_error_sq_sum: f64,
    pub closest: Option<Closest>,
    pub max_active: usize,
    pub peak_torque: f64,
    /// The largest tracking error in the first second, while the adaptive gains build
    /// up; and the largest, the sum of squares and the count of the rows from then on.
    pub start_error_max: f64,
    pub settled_error_max: f64,
    pub settled_error_sq_sum: f64,
    pub settled_rows: u64,
    /// Equality-constraint errors and joint-limit margins (not columns of the CSV: a
    /// summary rebuilt from it sees the rows' angles through the run's scenario).
    pub constraints: ConstraintStats,
}

/// What `summary.json` says of a run's equality constraints and joint limits, one
/// observation at a time: each equality's largest and RMS |Z_d - Z| while the task
/// runs, and each joint's smallest margin to its limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstraintStats {
    functions: [Option<KinematicFunction>; MAX_EQUALITIES],
    error_max: [f64; MAX_EQUALITIES],
    error_sq_sum: [f64; MAX_EQUALITIES],
    tracking_rows: u64,
    /// How many joints have limits: the arm's, or none.
    limited: usize,
    margin: [f64; MAX_LINKS],
}

impl Default for ConstraintStats {
    fn default() -> Self {
        ConstraintStats::new(std::iter::empty(), 0)
    }
}

/// One equality constraint's tracking error over a run, as `summary.json` gives it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EqualityError {
    /// `link 4's absolute angle`, ...
    pub function: String,
    /// Of the errors: `rad` for an angle, `m` for a coordinate.
    pub unit: &'static str,
    pub error_max: f64,
    pub error_rms: f64,
}

impl ConstraintStats {
    /// For the equalities `functions` and, if `limited` > 0, that many joints' limits.
    pub fn new(functions: impl Iterator<Item = KinematicFunction>, limited: usize) -> Self {
        let mut all = [None; MAX_EQUALITIES];
        for (slot, f) in all.iter_mut().zip(functions) {
            *slot = Some(f);
        }
        ConstraintStats {
            functions: all,
            error_max: [0.0; MAX_EQUALITIES],
            error_sq_sum: [0.0; MAX_EQUALITIES],
            tracking_rows: 0,
            limited,
            margin: [f64::INFINITY; MAX_LINKS],
        }
    }

    pub fn add(&mut self, tracking: bool, seen: &Observation) {
        if tracking {
            self.tracking_rows += 1;
            for i in 0..MAX_EQUALITIES {
                let e = (seen.z_d[i] - seen.z[i]).abs();
                self.error_max[i] = self.error_max[i].max(e);
                self.error_sq_sum[i] += e * e;
            }
        }
        for (m, s) in self.margin.iter_mut().zip(&seen.limit_margin).take(self.limited) {
            *m = m.min(*s);
        }
    }

    /// The smallest margin of any joint, rad; infinite without limits.
    pub fn min_margin(&self) -> f64 {
        self.margin.iter().fold(f64::INFINITY, |a, b| a.min(*b))
    }

    /// Each equality constraint's errors, in the scenario's order.
    pub fn equalities(&self) -> Vec<EqualityError> {
        let rows = self.tracking_rows.max(1) as f64;
        (0..MAX_EQUALITIES)
            .filter_map(|i| {
                let f = self.functions[i]?;
                let unit = if matches!(f, KinematicFunction::PointCoordinate { .. }) { "m" } else { "rad" };
                Some(EqualityError {
                    function: f.to_string(),
                    unit,
                    error_max: self.error_max[i],
                    error_rms: (self.error_sq_sum[i] / rows).sqrt(),
                })
            })
            .collect()
    }

    /// Each joint's smallest margin to its limits, rad (negative: passed); `None`
    /// without limits.
    pub fn margins(&self) -> Option<Vec<f64>> {
        (self.limited > 0).then(|| self.margin[..self.limited].to_vec())
    }
}

impl RunStats {
    pub fn add(&mut self, r: &CycleRecord) {
        self.cycles += 1;
        self.last_t = Some(r.t);
        if r.tracking {
            let e = r.tracking_error();
            self.tracking_rows += 1;
            self.tracking_error_max = self.tracking_error_max.max(e);
            self.tracking_error_sq_sum += e * e;
            if r.t < 1.0 {
                self.start_error_max = self.start_error_max.max(e);
            } else {
                self.settled_error_max = self.settled_error_max.max(e);
                self.settled_error_sq_sum += e * e;
                self.settled_rows += 1;
            }
        }
        // Strictly less: on a tie the earliest row stays, as a `min_by` over all rows would.
        if r.min_clearance.is_finite()
            && self.closest.is_none_or(|c| r.min_clearance.total_cmp(&c.clearance).is_lt())
        {
            self.closest = Some(Closest { clearance: r.min_clearance, t: r.t, link: r.min_clearance_link });
        }
        self.max_active = self.max_active.max(r.active);
        self.peak_torque = r.tau().iter().fold(self.peak_torque, |m, t| m.max(t.abs()));
    }

    pub fn tracking_error_rms(&self) -> f64 {
        rms(self.tracking_error_sq_sum, self.tracking_rows)
    }
}

/// The root mean square of `n` values whose squares sum to `squares`; 0 of none.
fn rms(squares: f64, n: u64) -> f64 {
    if n == 0 {
        0.0
    } else {
        (squares / n as f64).sqrt()
    }
}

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
        let path = dir.join(RUN_JSON);
        let text = std::fs::read_to_string(&path).map_err(|e| ReadError::at(&path, e.to_string()))?;
        serde_json::from_str(&text).map_err(|e| ReadError::at(&path, e.to_string()))
    }
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), WriteError> {
    let json = serde_json::to_string_pretty(value).map_err(|e| WriteError::new(path, e.into()))?;
    // Whole or not at all: a reader never sees half a file, even if this process dies.
    let tmp = path.with_extension("json.tmp");
    std::fs::write(&tmp, json + "\n").map_err(|e| WriteError::new(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| WriteError::new(path, e))
}

/// The header of `trajectory.csv` for an arm of `links` links (joints) in `dims`
/// dimensions: a planar arm's end-effector has x, y; a spatial arm's x, y, z.
pub fn csv_header(links: usize, dims: usize) -> String {
    let mut out = String::from("t");
    for name in ["theta", "theta_dot", "tau"] {
        for i in 1..=links {
            let _ = write!(out, ",{name}_{i}");
        }
    }
    out.push_str(if dims == 3 { ",x,y,z,x_d,y_d,z_d" } else { ",x,y,x_d,y_d" });
    out.push_str(",active_constraints,min_clearance_m,min_clearance_link,tracking\n");
    out
}

/// Appends one row, newline included: t, theta, theta_dot, tau, X, X_d (each in the
/// row's dimensions), active
/// constraints, min clearance and its 1-based link (empty without obstacles), and
/// whether the task was running (1/0). Floats print in their shortest round-trip form
/// (zmij: a quarter of the cost of `{}`, which was a third of the supervisor's time in a
/// lockstep run), so equal files mean bit-identical trajectories.
pub fn csv_row(out: &mut String, r: &CycleRecord) {
    let mut num = zmij::Buffer::new();
    out.push_str(num.format(r.t));
    for v in
        r.theta().iter().chain(r.theta_dot()).chain(r.tau()).chain(&r.x[..r.dims]).chain(&r.x_d[..r.dims])
    {
        out.push(',');
        out.push_str(num.format(*v));
    }
    let _ = write!(out, ",{}", r.active);
    if r.min_clearance.is_finite() {
        out.push(',');
        out.push_str(num.format(r.min_clearance));
        let _ = write!(out, ",{}", r.min_clearance_link + 1);
    } else {
        out.push_str(",,");
    }
    out.push_str(if r.tracking { ",1\n" } else { ",0\n" });
}

/// A whole `trajectory.csv` in memory (tests; runs stream theirs).
pub fn trajectory_csv(records: &[CycleRecord]) -> String {
    let mut out = csv_header(records.first().map_or(0, |r| r.links), records.first().map_or(2, |r| r.dims));
    for r in records {
        csv_row(&mut out, r);
    }
    out
}

/// What reading a `trajectory.csv` found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CsvScan {
    /// Complete rows read.
    pub rows: u64,
    /// The file ended in a line without its newline (the writer was killed mid-row);
    /// it was ignored.
    pub truncated_tail: bool,
}

/// The columns of a `trajectory.csv` header.
struct Columns {
    links: usize,
    dims: usize,
    count: usize,
}

impl Columns {
    fn parse(header: &str) -> Result<Columns, String> {
        let names: Vec<&str> = header.trim_end_matches('\n').split(',').collect();
        let links = names.iter().filter(|n| n.starts_with("theta_") && !n.starts_with("theta_dot")).count();
        if !(1..=MAX_LINKS).contains(&links) {
            return Err(format!("header has {links} theta columns (1 to {MAX_LINKS})"));
        }
        let dims = if names.contains(&"z") { 3 } else { 2 };
        let expected = csv_header(links, dims);
        if header.trim_end_matches('\n') != expected.trim_end_matches('\n') {
            let arm = if dims == 3 { "spatial" } else { "planar" };
            return Err(format!("header is not that of a {links}-link {arm} trajectory: {expected}"));
        }
        Ok(Columns { links, dims, count: names.len() })
    }

    fn row(&self, line: &str) -> Result<CycleRecord, String> {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != self.count {
            return Err(format!("{} cells, expected {}", cells.len(), self.count));
        }
        let n = self.links;
        let num = |i: usize| -> Result<f64, String> {
            cells[i].parse().map_err(|_| format!("cell {} is not a number: `{}`", i + 1, cells[i]))
        };
        let int = |i: usize| -> Result<usize, String> {
            cells[i].parse().map_err(|_| format!("cell {} is not a count: `{}`", i + 1, cells[i]))
        };
        let d = self.dims;
        let mut r = CycleRecord { t: num(0)?, ..CycleRecord::empty(n, d) };
        for j in 0..n {
            r.theta[j] = num(1 + j)?;
            r.theta_dot[j] = num(1 + n + j)?;
            r.tau[j] = num(1 + 2 * n + j)?;
        }
        let mut c = 1 + 3 * n;
        for i in 0..d {
            (r.x[i], r.x_d[i]) = (num(c + i)?, num(c + d + i)?);
        }
        c += 2 * d;
        r.active = int(c)?;
        match (cells[c + 1], cells[c + 2]) {
            ("", "") => {}
            _ => {
                r.min_clearance = num(c + 1)?;
                let link = int(c + 2)?;
                if !(1..=n).contains(&link) {
                    return Err(format!("min_clearance_link {link} is not a link (1 to {n})"));
                }
                r.min_clearance_link = link - 1;
            }
        }
        r.tracking = match cells[c + 3] {
            "1" => true,
            "0" => false,
            other => return Err(format!("tracking is `{other}`, not 1 or 0")),
        };
        Ok(r)
    }
}

/// Reads a `trajectory.csv` row by row, in bounded memory, handing each complete row
/// to `each`. A last line without its newline is a row the writer did not finish: it
/// is ignored and reported. Any other bad line is an error naming its line.
pub fn read_trajectory(input: impl BufRead, mut each: impl FnMut(&CycleRecord)) -> Result<CsvScan, String> {
    read_csv(input, Columns::parse, |columns, text| {
        each(&columns.row(text)?);
        Ok(())
    })
}

/// The rows of a CSV file in order: `header` reads its first line, `row` each complete
/// line after it with what `header` made of it (their errors are given the line's
/// number). A last line without its newline (a writer killed mid-row) is left out, and
/// the scan says so.
pub fn read_csv<H>(
    mut input: impl BufRead,
    header: impl FnOnce(&str) -> Result<H, String>,
    mut row: impl FnMut(&H, &str) -> Result<(), String>,
) -> Result<CsvScan, String> {
    let mut line = String::new();
    let mut read_line = |line: &mut String| {
        line.clear();
        input.read_line(line).map_err(|e| e.to_string())
    };
    read_line(&mut line)?;
    let Some(first) = line.strip_suffix('\n') else {
        return Err("no complete header line".into());
    };
    let header = header(first).map_err(|e| format!("line 1: {e}"))?;
    let mut scan = CsvScan { rows: 0, truncated_tail: false };
    loop {
        if read_line(&mut line)? == 0 {
            return Ok(scan);
        }
        let Some(text) = line.strip_suffix('\n') else {
            scan.truncated_tail = true;
            return Ok(scan);
        };
        row(&header, text).map_err(|e| format!("line {}: {e}", scan.rows + 2))?;
        scan.rows += 1;
    }
}

/// Reads `trajectory.csv` of `dir` into a [`RunStats`].
pub fn stats_of_csv(dir: &Path) -> Result<(RunStats, CsvScan), ReadError> {
    let path = dir.join(TRAJECTORY_CSV);
    let file = std::fs::File::open(&path).map_err(|e| ReadError::at(&path, e.to_string()))?;
    let mut stats = RunStats::default();
    let scan = read_trajectory(std::io::BufReader::new(file), |r| stats.add(r))
        .map_err(|e| ReadError::at(&path, e))?;
    Ok((stats, scan))
}

/// The [`ConstraintStats`] of a run's `trajectory.csv`, through the safety monitor of
/// its scenario, as the run's recorder kept them.
fn constraint_stats_of_csv<const N: usize, const D: usize, K: Kinematics<D, N>>(
    mut monitor: SafetyMonitor<N, D, K>,
    dir: &Path,
) -> Result<ConstraintStats, ReadError> {
    let mut stats = monitor.constraint_stats();
    let path = dir.join(TRAJECTORY_CSV);
    let file = std::fs::File::open(&path).map_err(|e| ReadError::at(&path, e.to_string()))?;
    read_trajectory(std::io::BufReader::new(file), |r| {
        let (q, qd) =
            (Joints::<N>::from_column_slice(r.theta()), Joints::<N>::from_column_slice(r.theta_dot()));
        stats.add(r.tracking, &monitor.observe(r.t, &q, &qd, &[]));
    })
    .map_err(|e| ReadError::at(&path, e))?;
    Ok(stats)
}

/// What [`rebuild_summary`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Rebuilt {
    pub summary: Summary,
    pub csv: CsvScan,
}

/// Writes the `summary.json` of a run whose supervisor died, from its `run.json` and
/// the rows of its `trajectory.csv`: for either kind of arm.
pub fn rebuild_summary(dir: &Path) -> Result<Rebuilt, RebuildError> {
    let info = RunInfo::read(dir)?;
    let (mut stats, csv) = stats_of_csv(dir)?;
    // The equality errors and limit margins are the rows' angles seen through the
    // run's own scenario, as its supervisor saw them; a copy that cannot be read leaves
    // them out, not the rest.
    let copy = dir.join(SCENARIO_TOML);
    let mut arm = None;
    let constraints = if is_spatial(&copy.to_string_lossy()) {
        SpatialScenario::load(&copy).ok().and_then(|s| {
            arm = Some(ArmModel::of(&s));
            with_links!(s.joints(), N => SafetyMonitor::<N, 3, SpatialArm<N>>::of_spatial(&s)
                .map(|monitor| constraint_stats_of_csv(monitor, dir)))
            .flatten()
        })
    } else {
        Scenario::load(&copy).ok().and_then(|s| {
            with_links!(s.links(), N => constraint_stats_of_csv(SafetyMonitor::<N>::of_scenario(&s), dir))
        })
    };
    if let Some(constraints) = constraints {
        stats.constraints = constraints?;
    }
    let summary = Summary::supervisor_died(&info, &stats, arm.as_ref());
    summary.write(dir)?;
    Ok(Rebuilt { summary, csv })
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
    fn at(path: &Path, message: String) -> ReadError {
        ReadError { path: path.display().to_string(), message }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RebuildError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error(transparent)]
    Write(#[from] WriteError),
}
