//! What every mode writes of a spatial scenario's run (docs/architecture.md, "Spatial
//! arms"): its rows, tally, `trajectory.csv`, `summary.json` and pictures. The run
//! itself is the planar arm's: in-process the one loop of `in_process.rs`, in the
//! three-process modes the one stack.
//!
//! Every mode records through [`SpatialRecorder`], which makes its rows with one
//! [`RowMaker`] and tallies them with one [`SpatialTally`]: a lockstep run's
//! `trajectory.csv` is the in-process one's, byte for byte. Both write `run.mcap` and
//! offer each cycle to the live view with the planar runs' [`Encoder`], its scene in
//! 3-D. The pictures are gathered in `pictures.rs`; `supervisor report DIR` of a spatial
//! run is `rebuild.rs`.

use crate::channels::{Cycle, CycleLatency, Encoder, Level};
use crate::host_watch::HostWindow;
use crate::live::LiveFeed;
use crate::obstacle_input::{AppliedInput, Rejection};
use crate::record::{padded_slice, rejection_note, CycleRecord, RecordTo, RunRecord, TrajectoryWriter};
use crate::results::{ConstraintStats, Outcome};
use crate::run_mcap::RunMcap;
use crate::safety::{AbortReason, Observation, SafetyMonitor};
use crate::signals::Interrupt;
use crate::supervision::Row;
use arm_model::links::Kinematics;
use arm_model::obstacle::Obstacle;
use arm_model::path::Trajectory;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::with_links;
use arm_model::MAX_LINKS;
use std::path::{Path, PathBuf};
use std::time::Instant;

mod pictures;
mod rebuild;

use pictures::Pictures;
pub use pictures::EQUALITIES_SVG;
pub use rebuild::{report, SpatialReport};

/// How a spatial run went.
#[derive(Debug, Clone, PartialEq)]
pub struct SpatialOutcome {
    pub completed: bool,
    /// Why and when (sim time, s) the task was aborted.
    pub abort: Option<(AbortReason, f64)>,
    pub cycles: u64,
    /// Largest |X - X_d| in the first second, while the adaptive gains build up.
    pub start_error_max_m: f64,
    /// Largest and RMS |X - X_d| from the first second on.
    pub tracking_error_max_m: f64,
    pub tracking_error_rms_m: f64,
    /// Largest and RMS |X - X_d| over the whole run, as a planar summary has them.
    pub error_max_m: f64,
    pub error_rms_m: f64,
    /// Smallest distance from a capsule's surface to an obstacle's, and its 1-based link.
    pub min_clearance_m: f64,
    pub min_clearance_link: usize,
    /// When the clearance was smallest, s.
    pub min_clearance_time_s: f64,
    pub max_active_constraints: usize,
    pub redundancy: usize,
    /// Largest commanded torque (gravity compensation excluded), N m.
    pub peak_torque_nm: f64,
    /// Smallest distance of any joint to its URDF limits over the run, rad (negative:
    /// a limit was passed).
    pub min_limit_margin_rad: f64,
    /// Each equality constraint's errors, and each joint's margin to its limits.
    pub constraints: ConstraintStats,
}

#[derive(Debug, Clone, thiserror::Error)]
pub enum SpatialRunError {
    #[error("{0} joints are not supported (4 to 8)")]
    Joints(usize),
}

/// One cycle of a spatial run, as [`simulate_with`] shows it.
#[derive(Debug, Clone, Copy)]
pub struct SpatialRow<'a> {
    pub t: f64,
    pub q: &'a [f64],
    pub qd: &'a [f64],
    /// The torque applied, the driver's gravity compensation excluded.
    pub tau: &'a [f64],
    pub x: [f64; 3],
    pub x_d: [f64; 3],
    pub active: usize,
    /// Smallest capsule-to-obstacle clearance this cycle (infinite with no obstacle),
    /// and its 1-based link (0 with no obstacle).
    pub min_clearance: f64,
    pub min_clearance_link: usize,
    /// Whether the task is tracking (false once aborted: the arm brakes).
    pub tracking: bool,
    /// Joint origins, base to tip, then the tip: `n + 1` points.
    pub points: &'a [[f64; 3]],
    /// Each link's clearance (infinite with no obstacle).
    pub link_clearance: &'a [f64],
    /// The cycle's obstacles, as the controller was given them.
    pub obstacles: &'a [Obstacle<3>],
    /// The cycle's latency as its driver reported it (three-process modes).
    pub latency: Option<CycleLatency>,
    /// What the safety monitor saw: the equality constraints' values, the limit margins.
    pub seen: &'a Observation,
}

/// Runs a spatial scenario to its end, or to its abort and the arm braked to rest: the
/// in-process loop (`in_process.rs`, the planar arm's), its numbers only.
pub fn simulate(s: &SpatialScenario) -> Result<SpatialOutcome, SpatialStartError> {
    simulate_with(s, |_| {})
}

/// [`simulate`], showing every cycle to `on_row`.
pub fn simulate_with(
    s: &SpatialScenario,
    mut on_row: impl FnMut(&SpatialRow),
) -> Result<SpatialOutcome, SpatialStartError> {
    with_links!(s.joints(), N => simulate_n::<N>(s, &mut on_row))
        .unwrap_or(Err(SpatialRunError::Joints(s.joints()).into()))
}

fn simulate_n<const N: usize>(
    s: &SpatialScenario,
    on_row: &mut dyn FnMut(&SpatialRow),
) -> Result<SpatialOutcome, SpatialStartError> {
    let mut shown = Shown { recorder: SpatialRecorder::<N>::new(s, None, None)?, on_row };
    let outcome = crate::in_process::run_spatial_n::<N>(s, &mut shown, &Interrupt::manual())?;
    shown.recorder.finish().write(&outcome)
}

/// A spatial recorder that shows each row to a caller as well.
struct Shown<'a, const N: usize> {
    recorder: SpatialRecorder<N>,
    on_row: &'a mut dyn FnMut(&SpatialRow),
}

impl<const N: usize> RunRecord<N, 3> for Shown<'_, N> {
    fn push(&mut self, row: &Row<N, 3>) {
        self.recorder.push_showing(row, self.on_row);
    }
    fn command(&mut self, t: f64, level: Level, text: &str) {
        self.recorder.command(t, level, text);
    }
    fn input(&mut self, input: &AppliedInput) {
        self.recorder.input(input);
    }
    fn input_rejected(&mut self, t: f64, why: &Rejection, count: u64) {
        self.recorder.input_rejected(t, why, count);
    }
    fn host(&mut self, window: &HostWindow) {
        self.recorder.host(window);
    }
    fn flush_if_due(&mut self, now: Instant) {
        self.recorder.flush_if_due(now);
    }
    fn rows(&self) -> u64 {
        self.recorder.rows()
    }
    fn summary_json(&self, outcome: &Outcome, period_s: f64) -> Option<String> {
        self.recorder.summary_json(outcome, period_s)
    }
}

/// A cycle as a [`SpatialRow`]: the end-effector and its desired position, and what
/// the safety monitor saw. In-process mode and the three-process stack's recorder both
/// make their rows here, so that the two modes' rows can be compared bit for bit.
struct RowMaker<const N: usize> {
    monitor: SafetyMonitor<N, 3, SpatialArm<N>>,
    desired: Trajectory<3>,
}

impl<const N: usize> RowMaker<N> {
    fn new(s: &SpatialScenario) -> Option<Self> {
        Some(RowMaker { monitor: SafetyMonitor::of_spatial(s)?, desired: s.desired })
    }

    fn show(&self, row: &Row<N, 3>, on_row: impl FnOnce(&SpatialRow)) {
        let Row { t, q, qd, tau, seen, tracking, latency, obstacles } = row;
        let pose = self.monitor.arm().pose(q);
        let mut points = [[0.0; 3]; MAX_LINKS + 1];
        for (p, o) in points.iter_mut().zip(pose.origin.iter().chain([&pose.tip])) {
            *p = (*o).into();
        }
        on_row(&SpatialRow {
            t: *t,
            q: q.as_slice(),
            qd: qd.as_slice(),
            tau: tau.as_slice(),
            points: &points[..=N],
            link_clearance: &seen.link_clearance[..N],
            obstacles,
            latency: *latency,
            x: pose.tip.into(),
            x_d: self.desired.sample(*t).p.into(),
            active: seen.active,
            min_clearance: seen.min_clearance.map_or(f64::INFINITY, |c| c.0),
            min_clearance_link: seen.min_clearance.map_or(0, |c| c.1 + 1),
            tracking: *tracking,
            seen,
        });
    }
}

/// The numbers of [`SpatialOutcome`], row by row.
#[derive(Debug, Clone)]
pub struct SpatialTally {
    out: SpatialOutcome,
    /// Sums of squared errors and their counts: from the first second on, and all.
    squares: f64,
    counted: u64,
    all_squares: f64,
    all_counted: u64,
}

impl SpatialTally {
    pub fn new(s: &SpatialScenario) -> Self {
        SpatialTally {
            out: SpatialOutcome {
                completed: false,
                abort: None,
                cycles: 0,
                start_error_max_m: 0.0,
                tracking_error_max_m: 0.0,
                tracking_error_rms_m: 0.0,
                error_max_m: 0.0,
                error_rms_m: 0.0,
                min_clearance_m: f64::INFINITY,
                min_clearance_link: 0,
                min_clearance_time_s: 0.0,
                max_active_constraints: 0,
                redundancy: s.redundancy(),
                peak_torque_nm: 0.0,
                min_limit_margin_rad: f64::INFINITY,
                constraints: ConstraintStats::new(s.equality_tasks().map(|e| e.function), s.joints()),
            },
            squares: 0.0,
            counted: 0,
            all_squares: 0.0,
            all_counted: 0,
        }
    }

    pub fn add(&mut self, r: &SpatialRow) {
        let out = &mut self.out;
        out.cycles += 1;
        out.max_active_constraints = out.max_active_constraints.max(r.active);
        if r.min_clearance < out.min_clearance_m {
            (out.min_clearance_m, out.min_clearance_link) = (r.min_clearance, r.min_clearance_link);
            out.min_clearance_time_s = r.t;
        }
        if r.tracking {
            let error = r.x.iter().zip(&r.x_d).map(|(a, b)| (a - b).powi(2)).sum::<f64>().sqrt();
            out.error_max_m = out.error_max_m.max(error);
            self.all_squares += error * error;
            self.all_counted += 1;
            if r.t < 1.0 {
                out.start_error_max_m = out.start_error_max_m.max(error);
            } else {
                out.tracking_error_max_m = out.tracking_error_max_m.max(error);
                self.squares += error * error;
                self.counted += 1;
            }
        }
        out.peak_torque_nm = r.tau.iter().fold(out.peak_torque_nm, |m, t| m.max(t.abs()));
        out.constraints.add(r.tracking, r.seen);
        out.min_limit_margin_rad = out.constraints.min_margin();
    }

    /// The outcome of a three-process run that ended as `run` says.
    pub fn outcome_of(&self, run: &Outcome) -> SpatialOutcome {
        let completed = run.abort.is_none() && self.out.cycles >= run.planned_cycles;
        self.outcome(completed, run.abort.clone())
    }

    /// The outcome so far, for a run that `completed` or ended for `abort`.
    pub fn outcome(&self, completed: bool, abort: Option<(AbortReason, f64)>) -> SpatialOutcome {
        let rms = |squares: f64, n: u64| if n > 0 { (squares / n as f64).sqrt() } else { 0.0 };
        SpatialOutcome {
            completed,
            abort,
            tracking_error_rms_m: rms(self.squares, self.counted),
            error_rms_m: rms(self.all_squares, self.all_counted),
            ..self.out.clone()
        }
    }
}

/// A spatial run's rows as they are completed, in-process or by the three-process
/// stack's supervisor: made by one [`RowMaker`], tallied by one [`SpatialTally`],
/// written to the same files.
pub struct SpatialRecorder<const N: usize> {
    scenario: SpatialScenario,
    rows: RowMaker<N>,
    tally: SpatialTally,
    files: Option<SpatialFiles>,
}

/// A spatial stack run's rows, all recorded: [`SpatialRecorded::write`] writes its
/// summary and picture once the run's outcome is known.
pub struct SpatialRecorded {
    scenario: SpatialScenario,
    tally: SpatialTally,
    files: Option<SpatialFiles>,
}

impl std::fmt::Debug for SpatialRecorded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SpatialRecorded").field("tally", &self.tally).finish()
    }
}

impl<const N: usize> SpatialRecorder<N> {
    /// Records into `dir` (created), or only tallies with `None`; offers each cycle to
    /// `live` too, if given.
    pub fn new(
        s: &SpatialScenario,
        dir: Option<&Path>,
        live: Option<LiveFeed>,
    ) -> Result<Self, SpatialStartError> {
        Ok(SpatialRecorder {
            scenario: s.clone(),
            rows: RowMaker::new(s).ok_or(SpatialRunError::Joints(s.joints()))?,
            tally: SpatialTally::new(s),
            files: dir.map(|d| SpatialFiles::create(s, d, live)).transpose()?,
        })
    }

    pub fn finish(self) -> SpatialRecorded {
        SpatialRecorded { scenario: self.scenario, tally: self.tally, files: self.files }
    }

    /// Records a row, and shows it to `on_row`.
    fn push_showing(&mut self, row: &Row<N, 3>, on_row: &mut dyn FnMut(&SpatialRow)) {
        let (tally, files) = (&mut self.tally, &mut self.files);
        self.rows.show(row, |r| {
            tally.add(r);
            if let Some(f) = files {
                f.row(r);
            }
            on_row(r);
        });
    }
}

impl SpatialRecorded {
    /// The run's outcome, from the stack's: its numbers, and `summary.json` and
    /// `configurations.svg` beside `trajectory.csv`.
    pub fn write(self, run: &Outcome) -> Result<SpatialOutcome, SpatialStartError> {
        let outcome = self.tally.outcome_of(run);
        if let Some(files) = self.files {
            files.finish(&self.scenario, &outcome, Some(run))?;
        }
        Ok(outcome)
    }
}

impl<const N: usize> RunRecord<N, 3> for SpatialRecorder<N> {
    fn push(&mut self, row: &Row<N, 3>) {
        self.push_showing(row, &mut |_| {});
    }
    fn command(&mut self, t: f64, level: Level, text: &str) {
        if let Some(f) = &mut self.files {
            f.command(t, level, text);
        }
    }
    fn host(&mut self, window: &HostWindow) {
        if let Some(f) = &mut self.files {
            let mcap = &mut f.mcap;
            f.encoder.host(f.last_t, window, &mut |topic, ns, bytes| mcap.write(topic, ns, bytes));
        }
    }
    fn input(&mut self, input: &AppliedInput) {
        if let Some(f) = &mut self.files {
            f.input(input);
        }
    }
    fn input_rejected(&mut self, t: f64, why: &Rejection, count: u64) {
        if let (Some(f), Some(text)) = (&mut self.files, rejection_note(why, count)) {
            f.command(t, Level::Warning, &text);
        }
    }
    fn flush_if_due(&mut self, now: Instant) {
        if let Some(f) = &mut self.files {
            f.flush_if_due(now);
        }
    }
    fn rows(&self) -> u64 {
        self.tally.out.cycles
    }
    fn summary_json(&self, outcome: &Outcome, _period_s: f64) -> Option<String> {
        Some(summary_json(&self.scenario, &self.tally.outcome_of(outcome), Some(outcome)))
    }
}

/// `trajectory.csv` and `run.mcap` as they go, the live view, and what the pictures
/// are drawn from.
struct SpatialFiles {
    dir: PathBuf,
    /// `trajectory.csv`, written and flushed as a planar run's.
    csv: TrajectoryWriter,
    pictures: Pictures,
    /// Sim time of the last row.
    last_t: f64,
    /// `run.mcap`, its channels those of a planar run's (docs/architecture.md, "Records, replay, live view").
    mcap: RunMcap,
    encoder: Encoder,
    live: Option<LiveFeed>,
}

impl SpatialFiles {
    fn create(
        s: &SpatialScenario,
        dir: &Path,
        live: Option<LiveFeed>,
    ) -> Result<SpatialFiles, SpatialStartError> {
        std::fs::create_dir_all(dir).map_err(io("creating", dir))?;
        let csv = TrajectoryWriter::new(&RecordTo::Dir(dir.to_path_buf()), s.joints(), 3)
            .map_err(SpatialStartError::Csv)?;
        let mut encoder = Encoder::spatial(s);
        let info = [
            ("scenario", s.name.clone()),
            ("description", s.description.clone()),
            ("links", s.joints().to_string()),
            ("redundancy", s.redundancy().to_string()),
            ("period_s", s.period_s.to_string()),
            ("arm", s.model.name.clone()),
        ];
        let mcap = RunMcap::create(dir, &mut encoder, &info).map_err(SpatialStartError::Mcap)?;
        Ok(SpatialFiles {
            mcap,
            encoder,
            live,
            dir: dir.to_path_buf(),
            csv,
            pictures: Pictures::new(s),
            last_t: 0.0,
        })
    }

    fn row(&mut self, r: &SpatialRow) {
        self.pictures.row(r);
        let n = r.q.len();
        let mut link_clearance = [f64::INFINITY; MAX_LINKS];
        link_clearance[..n].copy_from_slice(r.link_clearance);
        let mut points = [[0.0; 3]; MAX_LINKS + 1];
        points[..r.points.len()].copy_from_slice(r.points);
        let (obstacles, obstacle_count) = Cycle::obstacle_array(r.obstacles);
        let record = CycleRecord {
            t: r.t,
            links: n,
            dims: 3,
            theta: padded_slice(r.q),
            theta_dot: padded_slice(r.qd),
            tau: padded_slice(r.tau),
            x: r.x,
            x_d: r.x_d,
            active: r.active,
            min_clearance: r.min_clearance,
            min_clearance_link: r.min_clearance_link.saturating_sub(1),
            tracking: r.tracking,
        };
        if self.csv.row(&record, Instant::now()) {
            self.mcap.flush();
        }
        let cycle = Cycle { record, link_clearance, points, latency: r.latency, obstacles, obstacle_count };
        let mcap = &mut self.mcap;
        self.encoder.cycle(&cycle, &mut |topic, ns, bytes| mcap.write(topic, ns, bytes));
        if let Some(live) = &self.live {
            live.cycle(&cycle);
        }
        self.last_t = r.t;
    }

    /// A command or decision of the supervisor, on `run.mcap`'s `/commands`.
    fn command(&mut self, t: f64, level: Level, text: &str) {
        let mcap = &mut self.mcap;
        self.encoder.command(t, level, text, &mut |topic, ns, bytes| mcap.write(topic, ns, bytes));
        if let Some(live) = &self.live {
            live.command(t, level, text);
        }
    }

    /// An accepted outside input, on `run.mcap`'s `/obstacle_input` at the latest row's
    /// time (replay reads the sets back from it).
    fn input(&mut self, input: &AppliedInput) {
        let mcap = &mut self.mcap;
        self.encoder.input(self.last_t, input, &mut |topic, ns, bytes| mcap.write(topic, ns, bytes));
        if let Some(live) = &self.live {
            live.input(self.last_t, input);
        }
    }

    fn flush_if_due(&mut self, now: Instant) {
        if self.csv.flush_if_due(now) {
            self.mcap.flush();
        }
    }

    /// Flushes the rows and writes the picture and `summary.json` (`stack`: the
    /// three-process run's own figures; `None` in-process).
    fn finish(
        self,
        s: &SpatialScenario,
        outcome: &SpatialOutcome,
        stack: Option<&Outcome>,
    ) -> Result<(), SpatialStartError> {
        let SpatialFiles { dir, csv, pictures, last_t, mcap, mut encoder, live } = self;
        if let Some(e) = csv.finish() {
            return Err(SpatialStartError::Csv(e));
        }
        pictures.draw(s, &dir)?;
        let summary_path = dir.join("summary.json");
        let json = summary_json(s, outcome, stack);
        std::fs::write(&summary_path, &json).map_err(io("writing", &summary_path))?;
        let why = outcome.abort.as_ref().map(|(why, _)| why.to_string());
        let sentence = crate::results::outcome_sentence(
            why.as_deref(),
            outcome.abort.as_ref().map(|(_, at)| *at),
            outcome.completed,
            outcome.cycles,
            outcome.cycles as f64 * s.period_s,
        );
        if let Some(live) = &live {
            live.summary(last_t, &sentence, &json);
        }
        match mcap.finish(&mut encoder, last_t, &sentence, &json) {
            Some(e) => Err(SpatialStartError::Mcap(e)),
            None => Ok(()),
        }
    }
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> SpatialStartError {
    let path = path.display().to_string();
    move |source| SpatialStartError::Io { what, path, source }
}

#[derive(Debug, thiserror::Error)]
pub enum SpatialStartError {
    #[error(transparent)]
    Run(#[from] SpatialRunError),
    #[error("{what} {path}: {source}")]
    Io { what: &'static str, path: String, source: std::io::Error },
    #[error("drawing the pictures: {0}")]
    Pictures(#[from] report::ReportError),
    #[error("run.mcap: {0}")]
    Mcap(crate::results::WriteError),
    #[error("trajectory.csv: {0}")]
    Csv(crate::results::WriteError),
    #[error(transparent)]
    Scenario(#[from] arm_model::scenario::ScenarioError),
    #[error(transparent)]
    Read(#[from] crate::results::ReadError),
    #[error("{0}")]
    Rows(String),
}

/// summary.json of a spatial run: the planar summary's keys where they mean the same,
/// and what only a spatial run has (the first second's error, the limit margin).
fn summary_json(s: &SpatialScenario, o: &SpatialOutcome, stack: Option<&Outcome>) -> String {
    let finite = |v: f64| if v.is_finite() { serde_json::json!(v) } else { serde_json::Value::Null };
    let mut value = serde_json::json!({
        "scenario": s.name,
        "mode": stack.map_or("in-process", |r| r.mode.as_str()),
        "wait": stack.and_then(|r| r.wait.clone()),
        "driver": stack.map_or("sim", |r| r.driver.as_str()),
        "run_id": stack.and_then(|r| r.run_id.clone()),
        "arm": s.model.name,
        "joints": s.joints(),
        "gravity_compensation": s.arm.gravity_compensation,
        "cycles": o.cycles,
        "sim_time_s": o.cycles as f64 * s.period_s,
        "completed": o.completed,
        "aborted": o.abort.is_some(),
        "abort_reason": o.abort.as_ref().map(|(why, _)| why.to_string()),
        "abort_time_s": o.abort.as_ref().map(|(_, t)| *t),
        "tracking_error_max_m": o.error_max_m,
        "tracking_error_rms_m": o.error_rms_m,
        "start_error_max_m": o.start_error_max_m,
        "tracking_error_max_after_1s_m": o.tracking_error_max_m,
        "tracking_error_rms_after_1s_m": o.tracking_error_rms_m,
        "min_clearance_m": finite(o.min_clearance_m),
        "min_clearance_link": (o.min_clearance_link > 0).then_some(o.min_clearance_link),
        "min_clearance_time_s": o.min_clearance_m.is_finite().then_some(o.min_clearance_time_s),
        "max_active_constraints": o.max_active_constraints,
        "redundancy": o.redundancy,
        "peak_torque_nm": o.peak_torque_nm,
        "min_joint_limit_margin_rad": o.min_limit_margin_rad,
        "joint_limit_margins_rad": o.constraints.margins(),
        "equality_constraints": o.constraints.equalities(),
        "deadline_misses": stack.map_or(0, |r| r.deadline_misses),
        "overruns": stack.map_or(0, |r| r.overruns),
        "latency_us": stack.and_then(|r| r.latency.as_ref()),
    });
    // A three-process run's tolerance, missed streaks and host, as a planar run has them.
    let timing = stack.and_then(|r| r.timing.as_ref()).and_then(|t| serde_json::to_value(t).ok());
    if let (Some(serde_json::Value::Object(extra)), Some(map)) = (timing, value.as_object_mut()) {
        map.extend(extra);
    }
    // What the outside input brought, for a scenario that declares one (as planar).
    let input = stack.and_then(|r| r.obstacle_input.as_ref()).and_then(|i| serde_json::to_value(i).ok());
    if let (Some(input), Some(map)) = (input, value.as_object_mut()) {
        map.insert("obstacle_input".into(), input);
    }
    let mut text = serde_json::to_string_pretty(&value).unwrap_or_default();
    text.push('\n');
    text
}
