//! `supervisor start`: one run from its scenario to its pictures, in any mode. The
//! binary and the lockstep benchmark (docs/architecture.md, "Performance targets": the
//! whole run, pictures included) both go through [`run`], so the benchmark times what a
//! user waits for.

mod runnable;

use crate::stack::{Driver, StackError, StackOptions, StackRun};
use arm_model::scenario::{Safety, Scenario, ScenarioError};
use arm_model::spatial_scenario::{is_spatial, SpatialScenario};
use recording::live::{LiveError, LiveServer};
use recording::record::RecordTo;
use recording::record::Recorded;
use recording::results::{Outcome, RunInfo, Summary, WriteError, SCENARIO_TOML};
use runnable::Runnable;
use std::path::{Path, PathBuf};
use transport::args::{CycleMode, WaitMode};
use transport::domain::DomainError;
use transport::signals::Interrupt;

/// The run id an external driver uses when none is given (see docs/driver-guide.md).
pub const DEFAULT_EXTERNAL_RUN: &str = "000000000001";

pub use transport::args::RunMode as Mode;

#[derive(Debug, Clone)]
pub struct StartOptions {
    pub mode: Mode,
    /// How the plant and the controller wait for their samples.
    pub wait: WaitMode,
    /// Cores for the plant and the controller (realtime: default 0 and 1).
    pub cores: Option<[usize; 2]>,
    pub driver: Driver,
    /// The run's id (default: fresh; with an external driver, [`DEFAULT_EXTERNAL_RUN`]).
    pub run: Option<String>,
    /// Results directory (default `runs/<scenario>-<UTC time>/`).
    pub out: Option<PathBuf>,
    /// Ends the run in order when raised.
    pub interrupt: Interrupt,
    /// Show progress on stderr.
    pub progress: bool,
    /// Say on stderr what each process was granted and how fast the run cycled.
    pub notes_to_stderr: bool,
    /// Where to find `plant` and `controller` (default: beside this executable).
    pub bin_dir: Option<PathBuf>,
    /// Serve the run's channels to Foxglove on this address while it goes.
    pub live: Option<std::net::SocketAddr>,
    /// The miss tolerance, cycles (`--max-missed`): over the scenario's
    /// `[safety] max_missed_cycles`, which is over the contract's default.
    pub max_missed: Option<u32>,
    /// Realtime: probe the pinned cores for a second first, say the verdict, and wait
    /// (bounded) for a noisy host to settle (`--no-probe` turns it off).
    pub probe: bool,
}

impl StartOptions {
    /// The run's miss tolerance: the user's, else the scenario's, else the default.
    pub fn max_missed(&self, scenario: &Safety) -> u32 {
        self.max_missed.unwrap_or_else(|| crate::in_process::tolerance(scenario))
    }
}

/// A run whose results are all written.
#[derive(Debug)]
pub struct Started {
    pub dir: PathBuf,
    pub summary: Summary,
    /// What each process asked for and was granted, the cycling's speed.
    pub notes: Vec<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum StartError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("--driver external needs the three-process stack: --mode realtime or lockstep")]
    ExternalInProcess,
    #[error(
        "{0}: [obstacle_input] needs --mode realtime: outside obstacles are stamped by the wall clock, which only a realtime run keeps to"
    )]
    InputNeedsRealtime(String),
    #[error(transparent)]
    Domain(#[from] DomainError),
    #[error("{what} {path}: {source}")]
    Io { what: &'static str, path: String, source: std::io::Error },
    #[error("writing run.json: {0}")]
    RunInfo(WriteError),
    #[error("taking the realtime lock: {0}")]
    CoreLock(std::io::Error),
    #[error(transparent)]
    InProcess(#[from] crate::in_process::RunError),
    #[error(transparent)]
    Stack(#[from] StackError),
    #[error("writing latency histograms to {dir}: {source}")]
    Latency { dir: String, source: std::io::Error },
    #[error("writing results: {0}")]
    Results(WriteError),
    #[error("drawing the pictures: {0}")]
    Pictures(#[from] report::ReportError),
    #[error(transparent)]
    Live(#[from] LiveError),
    #[error(transparent)]
    SpatialPictures(#[from] crate::spatial_pictures::PictureError),
}

fn io<'a>(what: &'static str, path: &'a Path) -> impl FnOnce(std::io::Error) -> StartError + 'a {
    move |source| StartError::Io { what, path: path.display().to_string(), source }
}

/// Runs `scenario` (a built-in name or a TOML file, planar or spatial) in any mode and
/// writes its results: `scenario.toml` (with its URDF beside it for a spatial arm) and
/// `run.json` first, `trajectory.csv` and `run.mcap` as it goes, then `summary.json`,
/// the latency histograms (three-process modes) and the pictures.
pub fn run(scenario: &str, opts: &StartOptions) -> Result<Started, StartError> {
    if is_spatial(scenario) {
        run_kind::<SpatialScenario>(scenario, opts)
    } else {
        run_kind::<Scenario>(scenario, opts)
    }
}

/// [`run`] for a scenario of kind `S`.
fn run_kind<S: Runnable>(scenario: &str, opts: &StartOptions) -> Result<Started, StartError> {
    let (named, files) = S::resolve(scenario)?;
    if named.takes_input() && opts.mode != Mode::Realtime {
        return Err(StartError::InputNeedsRealtime(scenario.to_string()));
    }
    let external = claim(opts)?;
    // Before anything is written: an address in use is refused with nothing left behind.
    let live = start_live(opts, |addr| named.live(addr))?;
    let feed = live.as_ref().and_then(LiveServer::feed);
    let dir = opts.out.clone().unwrap_or_else(|| default_out_dir(named.name()));
    // The run's own copy of its scenario: the processes load it, pictures use it.
    std::fs::create_dir_all(&dir).map_err(io("creating", &dir))?;
    for (name, text) in &files {
        let file = dir.join(name);
        std::fs::write(&file, text).map_err(io("writing", &file))?;
    }
    // The supervisor reads what its peers read. The run's tolerance, resolved once
    // (user > scenario > contract): an in-process run's guard reads it from here.
    let mut s = S::load(&dir.join(SCENARIO_TOML))?;
    let tolerance = opts.max_missed(s.safety());
    s.safety().max_missed_cycles = Some(tolerance);
    // Chosen here, not by the stack, so that run.json can name it.
    let run_id = (opts.mode != Mode::InProcess).then(|| stack_run_id(opts));
    let info = s.describe(run_info(opts, external, run_id.clone(), tolerance));
    info.write(&dir).map_err(StartError::RunInfo)?;
    let mut notes = Vec::new();
    let (outcome, recorded) = match opts.mode.cycling() {
        None => s.in_process(&RecordTo::Dir(dir.clone()), &opts.interrupt, feed)?,
        Some(mode) => {
            let run = on_stack(opts, mode, &dir, run_id, feed, tolerance, |stack| s.on_stack(stack))?;
            notes = run.notes;
            (run.outcome, run.recorded)
        }
    };
    let summary = finish(&dir, &outcome, recorded, info.period_s, live, opts, &mut notes)?;
    redraw(&dir)?;
    Ok(Started { dir, summary, notes })
}

/// Draws the pictures of the run in `dir` from its files (a planar run's with its
/// `index.html`): after a run, and again by `supervisor report DIR`. The files written.
pub fn redraw(dir: &Path) -> Result<Vec<PathBuf>, StartError> {
    let copy = dir.join(SCENARIO_TOML);
    if is_spatial(&copy.to_string_lossy()) {
        Ok(crate::spatial_pictures::draw(&SpatialScenario::load(&copy)?, dir)?)
    } else {
        Ok(report::redraw(dir)?)
    }
}

/// Writes what a run leaves once its outcome is known, for either kind of arm: the
/// summary first (its numbers do not depend on the files having been written), then
/// the end of `run.mcap` and of the live view.
fn finish(
    dir: &Path,
    outcome: &Outcome,
    mut recorded: Recorded,
    period_s: f64,
    live: Option<LiveServer>,
    opts: &StartOptions,
    notes: &mut Vec<String>,
) -> Result<Summary, StartError> {
    let summary = recorded.summary(outcome, period_s);
    summary.write(dir).map_err(StartError::Results)?;
    let mcap_error = recorded.mcap.take().and_then(|m| {
        let json = serde_json::to_string(&summary).unwrap_or_default();
        m.finish(&summary.outcome_sentence(), &json)
    });
    finish_live(live, opts, notes);
    match recorded.error.or(mcap_error) {
        Some(e) => Err(StartError::Results(e)),
        None => Ok(summary),
    }
}

/// What `run.json` says of how a run of `opts` goes (mode, wait strategy, driver, run id,
/// miss tolerance), for either kind of scenario; [`Runnable::describe`] adds what its
/// scenario says.
fn run_info(opts: &StartOptions, external: bool, run_id: Option<String>, max_missed: u32) -> RunInfo {
    let three_process = opts.mode != Mode::InProcess;
    RunInfo {
        scenario: String::new(),
        mode: opts.mode.as_str().into(),
        wait: three_process.then(|| opts.wait.as_str().to_string()),
        driver: if external { "external" } else { "sim" }.into(),
        run_id,
        redundancy: 0,
        planned_cycles: 0,
        period_s: 0.0,
        links: 0,
        max_missed_cycles: three_process.then_some(max_missed),
    }
}

/// The live view the options ask for, serving, its address said at once: a viewer (or
/// a test) connects while the run goes.
fn start_live(
    opts: &StartOptions,
    serve: impl FnOnce(std::net::SocketAddr) -> Result<LiveServer, LiveError>,
) -> Result<Option<LiveServer>, StartError> {
    let Some(addr) = opts.live else { return Ok(None) };
    let server = serve(addr)?;
    note!("supervisor: live view on ws://{}", server.addr());
    Ok(Some(server))
}

/// Ends the live view once everything is offered, and says what it sent and dropped.
fn finish_live(live: Option<LiveServer>, opts: &StartOptions, notes: &mut Vec<String>) {
    if let Some(live) = live {
        let r = live.finish();
        let note = format!(
            "live view on ws://{}: {} messages sent, {} cycles dropped (queue full)",
            r.addr, r.sent, r.dropped
        );
        if opts.notes_to_stderr {
            note!("supervisor: {note}");
        }
        notes.push(note);
    }
}

/// What the options ask of the run's owners, checked before anything is written: an
/// external driver needs the three-process stack, and a run id the user names must be
/// free (one owner per run, in every mode). Returns whether the driver is external.
fn claim(opts: &StartOptions) -> Result<bool, StartError> {
    let external = matches!(opts.driver, Driver::External { .. });
    if external && opts.mode == Mode::InProcess {
        return Err(StartError::ExternalInProcess);
    }
    if let Some(id) = &opts.run {
        transport::RunDomain::join(id)?.claim(external)?;
    }
    Ok(external)
}

/// The run id of a three-process run: the user's, else the external driver's default,
/// else a fresh one.
fn stack_run_id(opts: &StartOptions) -> String {
    opts.run.clone().unwrap_or_else(|| match opts.driver {
        Driver::External { .. } => DEFAULT_EXTERNAL_RUN.to_string(),
        Driver::Sim => transport::RunDomain::new_unique().run_id().to_string(),
    })
}

/// A three-process run by `run`, with the stack's options made from the user's: the
/// realtime core lock held while it goes, its notes said, its recording and latency
/// histograms written into `dir`.
fn on_stack<Rec>(
    opts: &StartOptions,
    mode: CycleMode,
    dir: &Path,
    run_id: Option<String>,
    live: Option<recording::live::LiveFeed>,
    max_missed: u32,
    run: impl FnOnce(&StackOptions) -> Result<StackRun<Rec>, StackError>,
) -> Result<StackRun<Rec>, StartError> {
    let realtime = mode == CycleMode::Realtime;
    // The run's own copy of its scenario, which the processes load.
    let scenario_file = &dir.join(SCENARIO_TOML);
    let stack = StackOptions {
        mode,
        wait: opts.wait,
        cores: opts.cores,
        scenario_file: std::path::absolute(scenario_file).map_err(io("resolving", scenario_file))?,
        interrupt: opts.interrupt.clone(),
        record: RecordTo::Dir(dir.to_path_buf()),
        progress: opts.progress,
        bin_dir: opts.bin_dir.clone(),
        driver: opts.driver.clone(),
        run_id,
        live,
        trace_cycles: false,
        // A run the user named is one others may look for (a bridge, a publisher).
        findable: opts.run.is_some(),
        max_missed,
    };
    let _cores =
        if realtime { Some(transport::rt::CoreLock::acquire().map_err(StartError::CoreLock)?) } else { None };
    if let (Some(lock), true) = (&_cores, opts.probe) {
        probe_first(lock, opts, max_missed);
    }
    let run = run(&stack)?;
    if opts.notes_to_stderr {
        for note in &run.notes {
            note!("supervisor: {note}");
        }
    }
    run.latency
        .write(dir)
        .map_err(|source| StartError::Latency { dir: dir.display().to_string(), source })?;
    Ok(run)
}

/// How long a realtime start probes the host, and how long at most it waits for a
/// noisy one to settle: a multi-minute build just before (the README's own first
/// command) leaves this VM's host taking a fifth of the cores for a while.
const PROBE_WINDOW: std::time::Duration = std::time::Duration::from_secs(1);
const SETTLE_AT_MOST: std::time::Duration = std::time::Duration::from_secs(15);

/// Probes the cores the run will take (holding their lock), waits for steal to fall if
/// the host is noisy, and says what it found. A probe that cannot run is said too,
/// and the run goes on: it is advice, not a gate.
fn probe_first(lock: &transport::rt::CoreLock, opts: &StartOptions, max_missed: u32) {
    use crate::doctor::{Probe, NOISY_STEAL};
    let cores = opts.cores.unwrap_or(crate::doctor::DEFAULT_CORES);
    match Probe::settle(lock, PROBE_WINDOW, cores, max_missed, SETTLE_AT_MOST, NOISY_STEAL) {
        Ok(settled) => {
            let verdict = settled.probe.verdict();
            note!("supervisor: probe: {}; {}", settled.note(), verdict.sentence);
            if !verdict.likely {
                for advice in &verdict.advice {
                    note!("supervisor: probe: {advice}");
                }
            }
        }
        Err(e) => note!("supervisor: probe: not run ({e}); `supervisor doctor` says more"),
    }
}

/// `runs/<scenario>-<UTC time>/`.
pub fn default_out_dir(name: &str) -> PathBuf {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_secs());
    PathBuf::from("runs").join(format!("{}-{}", name.replace('/', "-"), utc_stamp(secs)))
}

/// `YYYYmmddTHHMMSSZ` from Unix seconds (civil-from-days, proleptic Gregorian).
fn utc_stamp(secs: u64) -> String {
    let (days, rem) = (secs / 86_400, secs % 86_400);
    let z = days as i64 + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}T{:02}{:02}{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    #[test]
    fn utc_stamp_formats_known_instants() {
        assert_eq!(super::utc_stamp(0), "19700101T000000Z");
        assert_eq!(super::utc_stamp(1_797_033_600), "20261212T000000Z");
    }

    #[test]
    fn every_period_a_scenario_may_have_crosses_the_wire() {
        use arm_model::bounds::{MAX_PERIOD_S, MIN_PERIOD_S};
        use ipc_types::{contract, RunTerms};
        // The scenario file and the wire contract bound it alike (two crates, one number).
        assert_eq!(RunTerms::new(0, MIN_PERIOD_S).period_ns, contract::MIN_PERIOD_NS);
        assert_eq!(RunTerms::new(0, MAX_PERIOD_S).period_ns, contract::MAX_PERIOD_NS);
    }

    #[test]
    fn the_tolerance_is_the_users_then_the_scenarios_then_the_contracts() {
        use arm_model::bounds::MAX_MISSED_CYCLES;
        use arm_model::scenario::Safety;
        use ipc_types::contract::{DEFAULT_MAX_MISSED, MAX_MISSED_LIMIT};
        // The scenario file and the wire contract bound it alike (two crates, one number).
        assert_eq!(MAX_MISSED_CYCLES, MAX_MISSED_LIMIT);
        let opts = |max_missed| super::StartOptions {
            mode: super::Mode::Lockstep,
            wait: Default::default(),
            cores: None,
            driver: crate::stack::Driver::Sim,
            run: None,
            out: None,
            interrupt: transport::signals::Interrupt::manual(),
            progress: false,
            notes_to_stderr: false,
            bin_dir: None,
            live: None,
            max_missed,
            probe: false,
        };
        let file = Safety { max_missed_cycles: Some(5) };
        assert_eq!(opts(Some(40)).max_missed(&file), 40);
        assert_eq!(opts(None).max_missed(&file), 5);
        assert_eq!(opts(None).max_missed(&Safety::default()), DEFAULT_MAX_MISSED);
    }
}
