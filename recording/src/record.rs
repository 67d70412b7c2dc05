//! The record of a run: one fixed-size row per cycle (`trajectory.rs`), streamed to
//! `trajectory.csv` and `run.mcap` as the run goes and folded into the summary's
//! [`RunStats`]. The in-process loop and the three-process supervisor both record
//! through [`Recorder`], for either kind of arm, so their trajectories are comparable
//! bit for bit.
//!
//! Memory does not grow with duration: a row is formatted into one reused line and
//! appended to a fixed-size buffer, which is flushed to the file at least every
//! [`FLUSH_ROWS`] rows and every [`FLUSH_INTERVAL`] of wall time, so a killed
//! supervisor leaves every row up to its last flush (docs/architecture.md,
//! "Faults and bad input").

use crate::channels::{Cycle, CycleLatency, Encoder, Level};
use crate::constraint_stats::ConstraintStats;
use crate::host::HostWindow;
use crate::input::{AppliedInput, Rejection};
use crate::live::LiveFeed;
use crate::results::{ArmModel, Outcome, RunStats, Summary, WriteError};
use crate::run_mcap::RunMcap;
use crate::trajectory::{csv_header, csv_row, padded, CycleRecord, TRAJECTORY_CSV};
use arm_model::kinematics::PlanarArm;
use arm_model::links::{Kinematics, LinkSegments};
use arm_model::monitor::{Observation, SafetyMonitor};
use arm_model::nalgebra::SVector;
use arm_model::obstacle::ObstacleList;
use arm_model::path::Trajectory;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use arm_model::Joints;
use arm_model::MAX_LINKS;
use std::io::Write;
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A complete row: the state at t_k and the torque applied over [t_k, t_k+1).
#[derive(Debug, Clone, PartialEq)]
pub struct Row<const N: usize, const D: usize = 2> {
    pub t: f64,
    pub q: Joints<N>,
    pub qd: Joints<N>,
    pub tau: Joints<N>,
    pub seen: Observation,
    /// The task was running (false while braking after an abort or a fault).
    pub tracking: bool,
    /// What the driver reported of the cycle's timing (three-process modes; none
    /// in-process).
    pub latency: Option<CycleLatency>,
    /// The obstacle set of cycle k, as the controller was given it.
    pub obstacles: ObstacleList<D>,
}

/// Rows are flushed to the file at least this often...
pub const FLUSH_INTERVAL: Duration = Duration::from_millis(100);
/// ...and after at most this many rows.
pub const FLUSH_ROWS: u32 = 1000;
/// The write buffer: room for [`FLUSH_ROWS`] rows of the widest arm, so flushes, not
/// a full buffer, decide when the file is written.
const BUFFER_BYTES: usize = 1 << 20;

/// Where a recorder writes its rows.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RecordTo {
    /// `trajectory.csv` in this directory, created afresh.
    Dir(PathBuf),
    /// Nowhere: the summary's numbers only (benchmarks).
    Nowhere,
}

/// `trajectory.csv` as it is written: header first, then each row appended to a
/// fixed-size buffer that is flushed by row count and by wall time. A write error
/// does not stop the run (the arm matters more than its record): the first one is
/// kept, nothing more is written, and [`Recorder::finish`] returns it.
pub(crate) struct TrajectoryWriter {
    out: std::io::BufWriter<Box<dyn Write + Send>>,
    path: PathBuf,
    /// One formatted row, reused so that a row costs no allocation.
    line: String,
    unflushed: u32,
    last_flush: Instant,
    error: Option<WriteError>,
}

impl TrajectoryWriter {
    pub(crate) fn new(to: &RecordTo, links: usize, dims: usize) -> Result<TrajectoryWriter, WriteError> {
        let (sink, path): (Box<dyn Write + Send>, PathBuf) = match to {
            RecordTo::Dir(dir) => {
                let path = dir.join(TRAJECTORY_CSV);
                let file = std::fs::File::create(&path).map_err(|e| WriteError::new(&path, e))?;
                (Box::new(file), path)
            }
            RecordTo::Nowhere => (Box::new(std::io::sink()), PathBuf::from("(nowhere)")),
        };
        let mut w = TrajectoryWriter {
            out: std::io::BufWriter::with_capacity(BUFFER_BYTES, sink),
            path,
            line: String::with_capacity(64 * (3 * MAX_LINKS + 8)),
            unflushed: 0,
            last_flush: Instant::now(),
            error: None,
        };
        // The header reaches the file at once: a run killed in its first cycles still
        // leaves a readable (empty) trajectory.
        let header = csv_header(links, dims);
        w.out
            .write_all(header.as_bytes())
            .and_then(|()| w.out.flush())
            .map_err(|e| WriteError::new(&w.path, e))?;
        Ok(w)
    }

    /// Whether the rows were flushed to the file.
    pub(crate) fn row(&mut self, r: &CycleRecord, now: Instant) -> bool {
        if self.error.is_some() {
            return false;
        }
        self.line.clear();
        csv_row(&mut self.line, r);
        // One write per row: the buffer is only ever written out on a row boundary.
        if let Err(e) = self.out.write_all(self.line.as_bytes()) {
            self.error = Some(WriteError::new(&self.path, e));
            return false;
        }
        self.unflushed += 1;
        if self.unflushed >= FLUSH_ROWS {
            self.flush(now);
            true
        } else {
            self.flush_if_due(now)
        }
    }

    pub(crate) fn flush_if_due(&mut self, now: Instant) -> bool {
        let due = self.unflushed > 0 && now.saturating_duration_since(self.last_flush) >= FLUSH_INTERVAL;
        if due {
            self.flush(now);
        }
        due
    }

    fn flush(&mut self, now: Instant) {
        if self.error.is_some() {
            return;
        }
        if let Err(e) = self.out.flush() {
            self.error = Some(WriteError::new(&self.path, e));
        }
        self.unflushed = 0;
        self.last_flush = now;
    }

    pub(crate) fn finish(mut self) -> Option<WriteError> {
        self.flush(Instant::now());
        self.error
    }
}

/// What a recorder leaves when the run is over.
#[derive(Debug)]
pub struct Recorded {
    /// The summary's numbers over every row pushed (written to the file or not).
    pub stats: RunStats,
    /// The first error writing `trajectory.csv`, if there was one.
    pub error: Option<WriteError>,
    /// `run.mcap`, still open for the run's outcome and summary.
    pub mcap: Option<OpenMcap>,
    /// A spatial arm's model, which its summary names.
    pub model: Option<ArmModel>,
}

impl Recorded {
    /// The summary of the run that ended as `outcome`.
    pub fn summary(&self, outcome: &Outcome, period_s: f64) -> Summary {
        Summary::new(outcome, &self.stats, period_s, self.model.as_ref())
    }
}

/// `run.mcap` after the last cycle, waiting for the summary.
pub struct OpenMcap {
    file: RunMcap,
    encoder: Encoder,
    /// Sim time of the last cycle.
    t_s: f64,
    live: Option<LiveFeed>,
}

impl std::fmt::Debug for OpenMcap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenMcap").field("t_s", &self.t_s).finish_non_exhaustive()
    }
}

impl OpenMcap {
    /// Writes the outcome (a sentence) and `summary.json`'s text, then closes the file.
    pub fn finish(mut self, outcome: &str, summary_json: &str) -> Option<WriteError> {
        if let Some(live) = &self.live {
            live.summary(self.t_s, outcome, summary_json);
        }
        self.file.finish(&mut self.encoder, self.t_s, outcome, summary_json)
    }
}

/// Records each cycle's row (observed by whichever loop made it), for either kind of
/// arm: appended to `trajectory.csv` and `run.mcap`, offered to the live view, and
/// folded into the summary's [`RunStats`]. Holds no row after it is written.
pub struct Recorder<const N: usize, const D: usize = 2, K = PlanarArm<N>> {
    /// What a row's end-effector and joint origins are computed with.
    arm: K,
    desired: Trajectory<D>,
    /// A spatial arm's model, which its summary names.
    model: Option<ArmModel>,
    out: TrajectoryWriter,
    mcap: Option<(RunMcap, Encoder)>,
    live: Option<LiveFeed>,
    last_t: f64,
    stats: RunStats,
}

impl<const N: usize, const D: usize, K> std::fmt::Debug for Recorder<N, D, K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recorder").field("to", &self.out.path).field("stats", &self.stats).finish()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error(transparent)]
    Write(#[from] WriteError),
    #[error("an arm of {0} joints cannot be recorded (4 to 8)")]
    Joints(usize),
}

impl<const N: usize> Recorder<N> {
    /// Creates `trajectory.csv` and `run.mcap` (in `to`'s directory, which must exist)
    /// and writes their headers. Each cycle is also offered to `live`, if given.
    pub fn new(scenario: &Scenario, to: &RecordTo, live: Option<LiveFeed>) -> Result<Self, WriteError> {
        let monitor = SafetyMonitor::<N>::of_scenario(scenario);
        let info = [
            ("scenario", scenario.name.clone()),
            ("description", scenario.description.clone()),
            ("links", scenario.links().to_string()),
            ("redundancy", scenario.redundancy().to_string()),
            ("period_s", scenario.period_s.to_string()),
        ];
        let files = Files { to, info: &info, encoder: || Encoder::new(scenario), live };
        Recorder::of(*monitor.arm(), scenario.desired, ConstraintStats::of(&monitor), None, files)
    }
}

impl<const N: usize> Recorder<N, 3, SpatialArm<N>> {
    /// [`Recorder::new`] for a spatial arm: the same files, its end-effector in 3-D.
    pub fn spatial(s: &SpatialScenario, to: &RecordTo, live: Option<LiveFeed>) -> Result<Self, RecordError> {
        let monitor =
            SafetyMonitor::<N, 3, SpatialArm<N>>::of_spatial(s).ok_or(RecordError::Joints(s.joints()))?;
        let info = [
            ("scenario", s.name.clone()),
            ("description", s.description.clone()),
            ("links", s.joints().to_string()),
            ("redundancy", s.redundancy().to_string()),
            ("period_s", s.period_s.to_string()),
            ("arm", s.model.name.clone()),
        ];
        let files = Files { to, info: &info, encoder: || Encoder::spatial(s), live };
        let model = Some(ArmModel::of(s));
        Ok(Recorder::of(*monitor.arm(), s.desired, ConstraintStats::of(&monitor), model, files)?)
    }
}

/// Where a recorder writes, and what `run.mcap` begins with.
struct Files<'a, E> {
    to: &'a RecordTo,
    info: &'a [(&'static str, String)],
    encoder: E,
    live: Option<LiveFeed>,
}

/// A point of the plane or of space as a point of space (a planar arm's z = 0).
fn in_space<const D: usize>(p: &SVector<f64, D>) -> [f64; 3] {
    let mut out = [0.0; 3];
    out[..D].copy_from_slice(p.as_slice());
    out
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> Recorder<N, D, K> {
    fn of(
        arm: K,
        desired: Trajectory<D>,
        constraints: ConstraintStats,
        model: Option<ArmModel>,
        files: Files<'_, impl FnOnce() -> Encoder>,
    ) -> Result<Self, WriteError> {
        let mcap = match files.to {
            RecordTo::Dir(dir) => {
                let mut encoder = (files.encoder)();
                Some((RunMcap::create(dir, &mut encoder, files.info)?, encoder))
            }
            RecordTo::Nowhere => None,
        };
        Ok(Recorder {
            arm,
            desired,
            model,
            out: TrajectoryWriter::new(files.to, N, D)?,
            mcap,
            live: files.live,
            last_t: 0.0,
            stats: RunStats { constraints, ..RunStats::default() },
        })
    }

    /// Records the row of cycle k: the state at t_k and the torque applied after it,
    /// with the latency its driver reported (three-process modes). Flushes the files
    /// when [`FLUSH_ROWS`] rows or [`FLUSH_INTERVAL`] have passed.
    pub fn push(&mut self, row: &Row<N, D>) {
        let Row { t, ref q, ref qd, ref tau, ref seen, tracking, latency, ref obstacles } = *row;
        let (clearance, link) = seen.min_clearance.unwrap_or((f64::INFINITY, 0));
        let pose = self.arm.pose(q);
        let tip = in_space(&pose.tip());
        let row = CycleRecord {
            t,
            links: N,
            dims: D,
            theta: padded(q),
            theta_dot: padded(qd),
            tau: padded(tau),
            x: tip,
            x_d: in_space(&self.desired.sample(t).p),
            active: seen.active,
            min_clearance: clearance,
            min_clearance_link: link,
            tracking,
        };
        self.stats.add(&row);
        self.stats.constraints.add(tracking, seen);
        self.last_t = t;
        let flushed = self.out.row(&row, Instant::now());
        if self.mcap.is_none() && self.live.is_none() {
            return;
        }
        let mut points = [[0.0; 3]; MAX_LINKS + 1];
        for (i, p) in points.iter_mut().take(N).enumerate() {
            *p = in_space(&pose.start(i));
        }
        points[N] = tip;
        let (obstacles, obstacle_count) = Cycle::obstacle_array(obstacles);
        let cycle = Cycle {
            record: row,
            link_clearance: seen.link_clearance,
            points,
            latency,
            obstacles,
            obstacle_count,
        };
        if let Some((file, encoder)) = self.mcap.as_mut() {
            encoder.cycle(&cycle, &mut |topic, ns, bytes| file.write(topic, ns, bytes));
            if flushed {
                file.flush();
            }
        }
        if let Some(live) = &self.live {
            live.cycle(&cycle);
        }
    }

    /// Records a command or decision of the supervisor (`run.mcap`'s `/commands`).
    pub fn command(&mut self, t: f64, level: Level, text: &str) {
        if let Some((file, encoder)) = self.mcap.as_mut() {
            encoder.command(t, level, text, &mut |topic, ns, bytes| file.write(topic, ns, bytes));
        }
        if let Some(live) = &self.live {
            live.command(t, level, text);
        }
    }

    /// Records an accepted outside obstacle input (`run.mcap`'s `/obstacle_input`).
    pub fn input(&mut self, input: &AppliedInput) {
        let t = self.last_t;
        if let Some((file, encoder)) = self.mcap.as_mut() {
            encoder.input(t, input, &mut |topic, ns, bytes| file.write(topic, ns, bytes));
        }
        if let Some(live) = &self.live {
            live.input(t, input);
        }
    }

    /// Records a window of the host watch (`run.mcap`'s `/host`), at the latest row's time.
    pub fn host(&mut self, window: &HostWindow) {
        let t = self.last_t;
        if let Some((file, encoder)) = self.mcap.as_mut() {
            encoder.host(t, window, &mut |topic, ns, bytes| file.write(topic, ns, bytes));
        }
    }

    /// Logs a refused outside input on `/commands`: the first ten, then every tenfold
    /// count, so a publisher gone wrong cannot flood the record.
    pub fn input_rejected(&mut self, t: f64, why: &Rejection, count: u64) {
        if let Some(text) = rejection_note(why, count) {
            self.command(t, Level::Warning, &text);
        }
    }

    /// Flushes the rows written so far if [`FLUSH_INTERVAL`] has passed since the last
    /// flush: for a loop to call when no rows arrive.
    pub fn flush_if_due(&mut self, now: Instant) {
        if self.out.flush_if_due(now) {
            if let Some((file, _)) = self.mcap.as_mut() {
                file.flush();
            }
        }
    }

    /// Rows recorded so far.
    pub fn rows(&self) -> u64 {
        self.stats.cycles
    }

    /// The summary's numbers so far.
    pub fn stats(&self) -> &RunStats {
        &self.stats
    }

    /// The summary of a run that ended as `outcome` after the rows so far.
    pub fn summary(&self, outcome: &Outcome, period_s: f64) -> Summary {
        Summary::new(outcome, &self.stats, period_s, self.model.as_ref())
    }

    /// Flushes the files and hands over the numbers; `run.mcap` stays open for the
    /// summary.
    pub fn finish(mut self) -> Recorded {
        if let Some((file, _)) = self.mcap.as_mut() {
            file.flush();
        }
        let mcap =
            self.mcap.map(|(file, encoder)| OpenMcap { file, encoder, t_s: self.last_t, live: self.live });
        Recorded { stats: self.stats, error: self.out.finish(), mcap, model: self.model }
    }
}

/// What `/commands` says of the `count`th refused outside input: the first ten, then
/// every tenfold count, so that a publisher gone wrong cannot flood the record.
pub(crate) fn rejection_note(why: &Rejection, count: u64) -> Option<String> {
    let ten_fold = count.checked_ilog10().is_some_and(|e| 10u64.pow(e) == count);
    (count <= 10 || ten_fold).then(|| format!("obstacle input rejected ({count} so far): {why}"))
}
