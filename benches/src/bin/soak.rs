//! `soak`: realtime and lockstep runs back to back, each with one fault injected at a
//! random point, checked against what docs/architecture.md, "Faults and bad input",
//! promises.
//!
//! `cargo build --release && cargo run --release -p benches --bin soak -- --minutes N
//! [--seed S] [--out DIR] [--fault NAME] [--mode realtime|lockstep] [--list-faults]`
//!
//! It drives the real binaries as a user would (`supervisor start FILE --run ID`, found
//! beside this executable), on a shortened copy of the shipped `wrap` (lockstep runs
//! that get a signal use a long `rectangle` instead: lockstep `wrap` is over in well
//! under the 0.3-2.5 s the signal waits). After each run it checks that the run ended
//! in time, named the fault, exited non-zero with `completed` false, left well-formed
//! rows on disk, and left no process and no shared memory behind. Everything it waits
//! for is bounded; whatever is left at the end of a case is killed and is a failure.
//! It prints a table, writes `DIR/soak.json`, and exits non-zero if any case failed.
//! Directories of failed cases are kept under `DIR/cases/`.

use anyhow::{bail, Context, Result};
use clap::Parser;
use recording::results::Summary;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::io::{Read, Seek, SeekFrom};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant};

#[derive(Parser)]
#[command(
    about = "Soak: runs with faults injected at random cycles, checked against docs/architecture.md, \"Faults and bad input\""
)]
struct Cli {
    /// Wall-time budget; a case started before it runs out is finished.
    #[arg(long, default_value_t = 2.0)]
    minutes: f64,
    /// PRNG seed (default: from the clock; printed either way).
    #[arg(long)]
    seed: Option<u64>,
    /// Where soak.json and the directories of failed cases go.
    #[arg(long, default_value = "runs/soak")]
    out: PathBuf,
    /// Only this fault, repeatedly (see --list-faults).
    #[arg(long)]
    fault: Option<String>,
    /// Only this mode: realtime or lockstep.
    #[arg(long)]
    mode: Option<String>,
    /// List the faults and exit.
    #[arg(long)]
    list_faults: bool,
}

// --- Bounds: nothing the soak waits for is unbounded ---------------------------------

/// Realtime runs may first wait for the machine-wide realtime lock.
const CHILDREN_UP_REALTIME: Duration = Duration::from_secs(180);
const CHILDREN_UP_LOCKSTEP: Duration = Duration::from_secs(30);
/// After a peer is signalled: 1 s to notice plus the supervisor's braking cap
/// (`MAX_BRAKING_S`, 10 s) plus writing results; past this the run is hung.
const EXIT_AFTER_SIGNAL: Duration = Duration::from_secs(20);
/// "Within a few seconds": orphaned plant and controller brake and exit.
const ORPHANS_EXIT: Duration = Duration::from_secs(5);
/// A stopped supervisor, continued, ends on its own.
const EXIT_AFTER_CONT: Duration = Duration::from_secs(5);
const REPORT_LIMIT: Duration = Duration::from_secs(60);
/// Processes of a run must be gone this long after it ended.
const LEFTOVER_GRACE: Duration = Duration::from_secs(2);
/// docs/architecture.md, "Faults and bad input": a fault ends the run within 1 s of
/// being detectable (plus braking).
const END_SLACK_S: f64 = 1.0;
/// Rows of a killed supervisor: lost at most up to its last flush, plus this.
const ROW_SLACK_S: f64 = 0.3;
const POLL: Duration = Duration::from_millis(5);
const CSV_POLL: Duration = Duration::from_millis(10);

/// The scenarios' period (both shipped scenarios use 1 ms).
const PERIOD_S: f64 = 1e-3;
const WRAP_S: f64 = 4.0;
const RECTANGLE_S: f64 = 600.0;
const INJECT_CYCLES: std::ops::Range<u64> = 300..3000;
const SIGNAL_DELAY_S: (f64, f64) = (0.3, 2.5);

// --- Faults ------------------------------------------------------------------------

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug)]
enum Fault {
    KillPlant,
    KillController,
    KillSupervisor,
    StopPlant,
    StopController,
    StopSupervisor,
    NanTorque,
    OverLimitTorque,
    SeqJump,
    NanState,
}

const FAULTS: [Fault; 10] = [
    Fault::KillPlant,
    Fault::KillController,
    Fault::KillSupervisor,
    Fault::StopPlant,
    Fault::StopController,
    Fault::StopSupervisor,
    Fault::NanTorque,
    Fault::OverLimitTorque,
    Fault::SeqJump,
    Fault::NanState,
];

#[derive(Clone, Copy, PartialEq, Eq)]
enum Target {
    Plant,
    Controller,
    Supervisor,
}

impl Fault {
    fn name(self) -> &'static str {
        match self {
            Fault::KillPlant => "kill-plant",
            Fault::KillController => "kill-controller",
            Fault::KillSupervisor => "kill-supervisor",
            Fault::StopPlant => "stop-plant",
            Fault::StopController => "stop-controller",
            Fault::StopSupervisor => "stop-supervisor",
            Fault::NanTorque => "nan-torque",
            Fault::OverLimitTorque => "over-limit-torque",
            Fault::SeqJump => "seq-jump",
            Fault::NanState => "nan-state",
        }
    }

    fn about(self) -> &'static str {
        match self {
            Fault::KillPlant => "SIGKILL of the plant, 0.3-2.5 s in",
            Fault::KillController => "SIGKILL of the controller, 0.3-2.5 s in",
            Fault::KillSupervisor => "SIGKILL of the supervisor: orphans brake and exit, report rebuilds",
            Fault::StopPlant => "SIGSTOP of the plant (hung driver)",
            Fault::StopController => "SIGSTOP of the controller (hung controller)",
            Fault::StopSupervisor => {
                "SIGSTOP of the supervisor: orphans brake and exit; SIGCONT, it names its own stall"
            }
            Fault::NanTorque => "CCS_INJECT controller:nan-torque at a cycle in 300..3000",
            Fault::OverLimitTorque => "CCS_INJECT controller:over-limit-torque at a cycle in 300..3000",
            Fault::SeqJump => "CCS_INJECT plant:seq-jump at a cycle in 300..3000",
            Fault::NanState => "CCS_INJECT plant:nan-state at a cycle in 300..3000",
        }
    }

    fn signal(self) -> Option<(i32, Target)> {
        match self {
            Fault::KillPlant => Some((libc::SIGKILL, Target::Plant)),
            Fault::KillController => Some((libc::SIGKILL, Target::Controller)),
            Fault::KillSupervisor => Some((libc::SIGKILL, Target::Supervisor)),
            Fault::StopPlant => Some((libc::SIGSTOP, Target::Plant)),
            Fault::StopController => Some((libc::SIGSTOP, Target::Controller)),
            Fault::StopSupervisor => Some((libc::SIGSTOP, Target::Supervisor)),
            _ => None,
        }
    }

    fn inject(self) -> Option<&'static str> {
        match self {
            Fault::NanTorque => Some("controller:nan-torque"),
            Fault::OverLimitTorque => Some("controller:over-limit-torque"),
            Fault::SeqJump => Some("plant:seq-jump"),
            Fault::NanState => Some("plant:nan-state"),
            _ => None,
        }
    }

    /// What `abort_reason` must say: every group must match, by any of its words
    /// (lower case).
    fn expected(self) -> &'static [&'static [&'static str]] {
        match self {
            Fault::KillPlant | Fault::StopPlant => &[&["plant"]],
            Fault::KillController | Fault::StopController => &[&["controller"]],
            Fault::KillSupervisor => &[&["supervisor died"]],
            Fault::StopSupervisor => &[&["supervisor stalled"]],
            Fault::NanTorque => &[&["controller"], &["nan", "not finite"]],
            Fault::OverLimitTorque => &[&["controller"], &["limit"]],
            Fault::SeqJump => &[&["plant", "driver"], &["seq"]],
            Fault::NanState => &[&["plant", "driver"], &["nan", "not finite"]],
        }
    }
}

/// A soak case runs one of the two three-process modes.
type Mode = transport::args::CycleMode;

/// SplitMix64: small, seeded, and the same sequence on every machine.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

// --- One case ----------------------------------------------------------------------

struct Check {
    name: &'static str,
    ok: bool,
    detail: String,
}

struct Case {
    index: usize,
    fault: Fault,
    mode: Mode,
    run_id: String,
    dir: PathBuf,
    /// The random draw: the signal's delay or the injected cycle.
    param: String,
    exit: String,
    /// Fault -> end of the run (supervisor exit; orphans gone for a signalled supervisor).
    fault_to_end_s: Option<f64>,
    braking_sim_s: Option<f64>,
    abort_reason: Option<String>,
    checks: Vec<Check>,
    notes: Vec<String>,
}

impl Case {
    fn check(&mut self, name: &'static str, ok: bool, detail: impl Into<String>) {
        self.checks.push(Check { name, ok, detail: detail.into() });
    }
    fn passed(&self) -> bool {
        self.checks.iter().all(|c| c.ok)
    }
    fn failures(&self) -> Vec<String> {
        self.checks.iter().filter(|c| !c.ok).map(|c| format!("{}: {}", c.name, c.detail)).collect()
    }
    fn to_json(&self) -> Value {
        json!({
            "index": self.index,
            "fault": self.fault.name(),
            "mode": self.mode.as_str(),
            "run_id": self.run_id,
            "dir": self.dir,
            "param": self.param,
            "exit": self.exit,
            "fault_to_end_s": self.fault_to_end_s,
            "braking_sim_s": self.braking_sim_s,
            "abort_reason": self.abort_reason,
            "passed": self.passed(),
            "checks": self.checks.iter().map(|c| json!({"name": c.name, "ok": c.ok, "detail": c.detail})).collect::<Vec<_>>(),
            "notes": self.notes,
        })
    }
}

/// Paths the cases share.
struct Setup {
    supervisor: PathBuf,
    wrap: PathBuf,
    rectangle: PathBuf,
    cases_dir: PathBuf,
}

/// A running supervisor, watched: its exit, and the last row on disk over time.
struct Watched {
    sup: Child,
    csv: PathBuf,
    /// (when seen, t of the last complete row then).
    samples: Vec<(Instant, f64)>,
    exited: Option<(Instant, ExitStatus)>,
    last_csv_poll: Option<Instant>,
}

impl Watched {
    fn tick(&mut self) -> Result<()> {
        if self.exited.is_none() {
            if let Some(status) = self.sup.try_wait().context("waiting for the supervisor")? {
                self.exited = Some((Instant::now(), status));
            }
        }
        let now = Instant::now();
        if self.last_csv_poll.is_none_or(|t| now.duration_since(t) >= CSV_POLL) {
            self.last_csv_poll = Some(now);
            if let Some(t) = last_row_t(&self.csv) {
                if self.samples.last().is_none_or(|&(_, prev)| prev != t) {
                    self.samples.push((now, t));
                }
            }
        }
        Ok(())
    }

    /// Polls until `stop` holds or `deadline` passes; whether `stop` held.
    fn until(&mut self, deadline: Instant, mut stop: impl FnMut(&Watched) -> bool) -> Result<bool> {
        loop {
            self.tick()?;
            if stop(self) {
                return Ok(true);
            }
            if Instant::now() >= deadline {
                return Ok(false);
            }
            std::thread::sleep(POLL);
        }
    }

    /// Wall instant of sim time 0 in a realtime run, from the rows seen: a row of sim
    /// time t is on disk no earlier than t after the start, so the least (seen - t) is
    /// the start, late by at most the polling and flush lag of the best sample.
    fn realtime_origin(&self) -> Option<Instant> {
        self.samples.iter().filter_map(|&(w, t)| w.checked_sub(Duration::from_secs_f64(t.max(0.0)))).min()
    }

    /// Sim time reached at `when`, extrapolated from the rows seen before it at the
    /// pace they came (lockstep runs faster than real time).
    fn sim_time_at(&self, when: Instant) -> Option<f64> {
        let before: Vec<_> = self.samples.iter().filter(|&&(w, _)| w <= when).collect();
        let (&&(w0, t0), &&(w1, t1)) = (before.first()?, before.last()?);
        let span = w1.duration_since(w0).as_secs_f64();
        let pace = if span > 0.0 { (t1 - t0) / span } else { 1.0 };
        Some(t1 + pace * when.duration_since(w1).as_secs_f64())
    }
}

fn run_case(setup: &Setup, index: usize, fault: Fault, mode: Mode, rng: &mut Rng) -> Case {
    let run_id = transport::RunDomain::new_unique().run_id().to_string();
    let dir = setup.cases_dir.join(format!("{index:03}-{}-{}", fault.name(), mode.as_str()));
    let mut case = Case {
        index,
        fault,
        mode,
        run_id,
        dir,
        param: String::new(),
        exit: "-".into(),
        fault_to_end_s: None,
        braking_sim_s: None,
        abort_reason: None,
        checks: Vec::new(),
        notes: Vec::new(),
    };
    let mut sup = None;
    let ended = match drive(setup, &mut case, rng, &mut sup) {
        Ok(ended) => ended,
        Err(e) => {
            case.check("soak", false, format!("{e:#}"));
            Instant::now()
        }
    };
    // Whatever is left of the run: counted, then killed.
    let wait = (ended + LEFTOVER_GRACE).saturating_duration_since(Instant::now());
    std::thread::sleep(wait);
    let left = processes_of_run(&case.run_id);
    case.check(
        "no process left",
        left.is_empty(),
        if left.is_empty() {
            format!("none {:.0} s after the end", LEFTOVER_GRACE.as_secs_f64())
        } else {
            format!(
                "left (killed now): {}",
                left.iter().map(|(p, c)| format!("{p} `{c}`")).collect::<Vec<_>>().join(", ")
            )
        },
    );
    for (pid, _) in &left {
        kill_if_of_run(*pid, &case.run_id);
    }
    if let Some(mut child) = sup {
        // Already dead or killed above; reap it so no zombie stays behind.
        let _ = child.kill();
        let _ = child.wait();
    }
    // A killed supervisor's files are for the next start to clean: checked then.
    if fault != Fault::KillSupervisor {
        let files = transport::domain::shm_files_of(&case.run_id);
        case.check("no shared memory left", files.is_empty(), shm_detail(&files));
    }
    case
}

/// Runs the case; returns when the run ended (for the leftover check).
fn drive(setup: &Setup, case: &mut Case, rng: &mut Rng, slot: &mut Option<Child>) -> Result<Instant> {
    let fault = case.fault;
    std::fs::create_dir_all(&case.dir).with_context(|| format!("creating {}", case.dir.display()))?;
    let out = case.dir.join("run");
    let scenario =
        if case.mode == Mode::Lockstep && fault.signal().is_some() { &setup.rectangle } else { &setup.wrap };
    let mut cmd = Command::new(&setup.supervisor);
    cmd.args(["start", "--no-probe"])
        .arg(scenario)
        .args(["--mode", case.mode.as_str(), "--run", &case.run_id, "--out"])
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(log_file(&case.dir.join("stdout.txt"))?)
        .stderr(log_file(&case.dir.join("stderr.txt"))?);
    let mut inject_cycle = None;
    if let Some(what) = fault.inject() {
        let k = INJECT_CYCLES.start + rng.below(INJECT_CYCLES.end - INJECT_CYCLES.start);
        inject_cycle = Some(k);
        case.param = format!("cycle {k}");
        cmd.env(transport::inject::VAR, format!("{what}@{k}"));
    } else {
        // Never inherit an injection from whoever started the soak.
        cmd.env_remove(transport::inject::VAR);
    }
    let delay = SIGNAL_DELAY_S.0 + rng.unit() * (SIGNAL_DELAY_S.1 - SIGNAL_DELAY_S.0);
    if fault.signal().is_some() {
        case.param = format!("delay {delay:.3} s");
    }
    let child = cmd.spawn().with_context(|| format!("starting {}", setup.supervisor.display()))?;
    let sup_pid = child.id();
    let mut w = Watched {
        sup: child,
        csv: out.join("trajectory.csv"),
        samples: Vec::new(),
        exited: None,
        last_csv_poll: None,
    };
    let result = drive_watched(setup, case, &mut w, sup_pid, delay, inject_cycle, &out);
    *slot = Some(w.sup);
    let ended = result?;
    Ok(ended)
}

fn drive_watched(
    setup: &Setup,
    case: &mut Case,
    w: &mut Watched,
    sup_pid: u32,
    delay: f64,
    inject_cycle: Option<u64>,
    out: &Path,
) -> Result<Instant> {
    let fault = case.fault;
    let limit = if case.mode == Mode::Realtime { CHILDREN_UP_REALTIME } else { CHILDREN_UP_LOCKSTEP };
    let mut peers = (None, None);
    let up = w.until(Instant::now() + limit, |w| {
        peers = (child_named(sup_pid, "plant"), child_named(sup_pid, "controller"));
        w.exited.is_some() || (peers.0.is_some() && peers.1.is_some())
    })?;
    let (Some(plant), Some(controller)) = peers else {
        let why = if up { "the supervisor exited before" } else { "not within the start-up bound" };
        case.check(
            "started",
            false,
            format!("plant and controller never both up ({why}): {}", tail(&case.dir)),
        );
        return Ok(Instant::now());
    };
    let children_up = Instant::now();

    match fault.signal() {
        Some((sig, Target::Supervisor)) => supervisor_signalled(
            case,
            w,
            sig,
            children_up + secs(delay),
            [plant, controller],
            out,
            &setup.supervisor,
        ),
        Some((sig, target)) => {
            let (pid, name) =
                if target == Target::Plant { (plant, "plant") } else { (controller, "controller") };
            w.until(children_up + secs(delay), |w| w.exited.is_some())?;
            if w.exited.is_some() {
                case.check(
                    "fault delivered",
                    false,
                    format!("the run ended before the signal: {}", tail(&case.dir)),
                );
                return Ok(Instant::now());
            }
            let at = Instant::now();
            send(pid, name, sig)?;
            let fault_at = move |_: &Watched| Some(at);
            // Lockstep has no clock to miss: a silent plant is only detectable by the
            // no-progress rule (2 s of wall time: docs/architecture.md,
            // "Faults and bad input"), a silent controller once the plant has waited out
            // its lockstep torque timeout once (1 s; a missing torque is not bridged there).
            let stopped_in_lockstep = case.mode == Mode::Lockstep && sig == libc::SIGSTOP;
            let detect_s = match target {
                Target::Plant if stopped_in_lockstep => {
                    Duration::from_nanos(ipc_types::contract::NO_PROGRESS_NS).as_secs_f64()
                }
                Target::Controller if stopped_in_lockstep => {
                    Duration::from_nanos(ipc_types::contract::LOCKSTEP_TORQUE_TIMEOUT_NS).as_secs_f64()
                }
                _ => 0.0,
            };
            finish_peer_fault(case, w, at + EXIT_AFTER_SIGNAL, fault_at, detect_s, "signal", out)
        }
        None => {
            let k = inject_cycle.unwrap_or(0);
            let bound = children_up + secs(WRAP_S) + EXIT_AFTER_SIGNAL;
            let realtime = case.mode == Mode::Realtime;
            // Realtime: cycle k comes k periods after sim time 0. Lockstep runs faster
            // than real time: the children's start bounds it, so fault -> end is an
            // upper bound there.
            let fault_at = move |w: &Watched| {
                if realtime {
                    w.realtime_origin().map(|t0| t0 + secs(k as f64 * PERIOD_S))
                } else {
                    Some(children_up)
                }
            };
            finish_peer_fault(case, w, bound, fault_at, 0.0, "injected cycle", out)
        }
    }
}

/// A fault of the plant or controller: the supervisor must end the run by itself.
fn finish_peer_fault(
    case: &mut Case,
    w: &mut Watched,
    bound: Instant,
    fault_at: impl Fn(&Watched) -> Option<Instant>,
    detect_s: f64,
    what: &str,
    out: &Path,
) -> Result<Instant> {
    let entry = Instant::now();
    if !w.until(bound, |w| w.exited.is_some())? {
        let waited = bound.saturating_duration_since(entry).as_secs_f64();
        case.check(
            "ended",
            false,
            format!("the supervisor had not exited after {waited:.1} s more (killed)"),
        );
        let _ = w.sup.kill();
        let _ = w.sup.wait();
        check_rows(case, out, None);
        return Ok(Instant::now());
    }
    let Some((exit_at, status)) = w.exited else { bail!("exit vanished") };
    case.exit = describe(status);
    let summary = read_summary(out);
    record_summary(case, summary.as_ref());
    let rows = check_rows(case, out, None);
    let braking = braking_sim(summary.as_ref(), rows);
    case.braking_sim_s = braking;
    match fault_at(w) {
        Some(at) => {
            let took = exit_at.saturating_duration_since(at).as_secs_f64();
            case.fault_to_end_s = Some(took);
            let braking = braking.unwrap_or(0.0);
            let allowed = detect_s + END_SLACK_S + braking;
            let detect =
                if detect_s > 0.0 { format!("detectable after {detect_s:.1} s + ") } else { String::new() };
            case.check(
                "ended",
                took <= allowed,
                format!("{what} -> supervisor exit {took:.3} s, allowed {allowed:.3} s ({detect}1 s + braking {braking:.3} s sim)"),
            );
        }
        None => case.check("ended", false, format!("no rows to place the {what} in wall time")),
    }
    check_exit_and_summary(case, status, summary.as_ref());
    check_named(case, summary.as_ref());
    Ok(exit_at)
}

/// SIGKILL or SIGSTOP of the supervisor.
fn supervisor_signalled(
    case: &mut Case,
    w: &mut Watched,
    sig: i32,
    when: Instant,
    peers: [i32; 2],
    out: &Path,
    supervisor: &Path,
) -> Result<Instant> {
    w.until(when, |w| w.exited.is_some())?;
    if w.exited.is_some() {
        case.check("fault delivered", false, format!("the run ended before the signal: {}", tail(&case.dir)));
        return Ok(Instant::now());
    }
    let pid = w.sup.id() as i32;
    let at = Instant::now();
    send(pid, "supervisor", sig)?;
    if sig == libc::SIGKILL {
        // Reap it at once: it is ours.
        let status = w.sup.wait().context("reaping the killed supervisor")?;
        w.exited = Some((Instant::now(), status));
        case.exit = describe(status);
    }
    // The orphans (or the stopped supervisor's children) must brake and exit alone.
    let names = ["plant", "controller"];
    let gone_at = wait_gone(&peers, &names, at + ORPHANS_EXIT);
    let orphans_ok = gone_at.is_some();
    let took = gone_at.map(|g| g.saturating_duration_since(at).as_secs_f64());
    case.fault_to_end_s = took;
    let orphan_detail = match took {
        Some(t) => format!("plant and controller exited {t:.3} s after the signal"),
        None => format!(
            "still running {:.0} s after the signal: {}",
            ORPHANS_EXIT.as_secs_f64(),
            peers
                .iter()
                .zip(names)
                .filter(|&(&p, n)| alive(p, n))
                .map(|(_, n)| n)
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    let mut ended = Instant::now();
    if sig == libc::SIGSTOP {
        // Continue it whatever happened: it must end on its own and name its peers.
        send(pid, "supervisor", libc::SIGCONT)?;
        let cont = Instant::now();
        let exited = w.until(cont + EXIT_AFTER_CONT, |w| w.exited.is_some())?;
        let exit_detail = match w.exited {
            Some((t, status)) => {
                case.exit = describe(status);
                ended = t;
                format!(
                    "; continued, it exited {:.3} s later",
                    t.saturating_duration_since(cont).as_secs_f64()
                )
            }
            None => {
                let _ = w.sup.kill();
                let _ = w.sup.wait();
                format!(
                    "; continued, it had not exited {:.0} s later (killed)",
                    EXIT_AFTER_CONT.as_secs_f64()
                )
            }
        };
        case.check("ended", orphans_ok && exited, orphan_detail + &exit_detail);
        let summary = read_summary(out);
        record_summary(case, summary.as_ref());
        let rows = check_rows(case, out, None);
        case.braking_sim_s = braking_sim(summary.as_ref(), rows);
        match w.exited {
            Some((_, status)) => check_exit_and_summary(case, status, summary.as_ref()),
            None => case.check("exit code", false, "did not exit"),
        }
        check_named(case, summary.as_ref());
    } else {
        case.check("ended", orphans_ok, orphan_detail);
        if let Some(g) = gone_at {
            ended = g;
        }
        // Rows up to the last flush: 100 ms of wall time or FLUSH_ROWS rows.
        let expected = match case.mode {
            Mode::Realtime => w.realtime_origin().map(|t0| at.saturating_duration_since(t0).as_secs_f64()),
            Mode::Lockstep => w.sim_time_at(at),
        };
        let flush_s = match case.mode {
            Mode::Realtime => recording::record::FLUSH_INTERVAL.as_secs_f64(),
            Mode::Lockstep => f64::from(recording::record::FLUSH_ROWS) * PERIOD_S,
        };
        check_rows(case, out, expected.map(|e| (e, flush_s + ROW_SLACK_S)));
        // Its summary is rebuilt by `supervisor report`.
        let report = run_bounded(
            Command::new(supervisor).arg("report").arg(out),
            REPORT_LIMIT,
            &case.dir.join("report.txt"),
        );
        if let Err(e) = &report {
            case.check("report", false, format!("{e:#}"));
        }
        let summary = read_summary(out);
        record_summary(case, summary.as_ref());
        let completed = summary.as_ref().map(|s| s.completed);
        case.check(
            "exit code",
            completed == Some(false),
            format!("{}; rebuilt summary completed = {completed:?}", case.exit),
        );
        check_named(case, summary.as_ref());
    }
    Ok(ended)
}

fn secs(s: f64) -> Duration {
    Duration::from_secs_f64(s.max(0.0))
}

fn log_file(path: &Path) -> Result<std::fs::File> {
    std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))
}

fn describe(status: ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "unknown exit".into(),
    }
}

/// The last lines of the supervisor's stderr, for a failure's reason.
fn tail(dir: &Path) -> String {
    let text = std::fs::read_to_string(dir.join("stderr.txt")).unwrap_or_default();
    let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    let last = lines[lines.len().saturating_sub(2)..].join(" | ");
    if last.is_empty() {
        "(stderr empty)".into()
    } else {
        last
    }
}

fn read_summary(out: &Path) -> Option<Summary> {
    Summary::read(out).ok()
}

fn record_summary(case: &mut Case, summary: Option<&Summary>) {
    case.abort_reason = summary.and_then(|s| s.abort_reason.clone());
}

/// Sim time from the abort to the last row: the braking the allowance covers.
fn braking_sim(summary: Option<&Summary>, rows: Option<(usize, f64)>) -> Option<f64> {
    let at = summary.and_then(|s| s.abort_time_s)?;
    let (_, last) = rows?;
    Some((last - at).max(0.0))
}

fn check_exit_and_summary(case: &mut Case, status: ExitStatus, summary: Option<&Summary>) {
    let completed = summary.map(|s| s.completed);
    case.check(
        "exit code",
        !status.success() && completed == Some(false),
        format!(
            "{}; summary.json completed = {}",
            describe(status),
            completed.map_or("missing".into(), |c| c.to_string())
        ),
    );
}

fn check_named(case: &mut Case, summary: Option<&Summary>) {
    let Some(reason) = summary.and_then(|s| s.abort_reason.as_deref()) else {
        case.check("named", false, format!("no abort_reason in summary.json; stderr: {}", tail(&case.dir)));
        return;
    };
    let lower = reason.to_lowercase();
    let ok = case.fault.expected().iter().all(|group| group.iter().any(|w| lower.contains(w)));
    let want: Vec<String> = case.fault.expected().iter().map(|g| g.join("|")).collect();
    case.check("named", ok, format!("abort_reason \"{reason}\" (wanted {})", want.join(" & ")));
    if !ok && lower.contains("controller stopped answering: no valid torque") {
        // Not the fault's doing: README, Latency.
        case.notes.push(
            "the run made a safe stop of its own, most likely before the fault: four cycles without a \
             torque, as this VM's halted cores cause now and then"
                .into(),
        );
    }
}

/// Every complete line of trajectory.csv parses to the header's width, t strictly
/// increases, there is a row; with `expect`, the last row is at least the expected
/// sim time minus the allowed loss. Returns (rows, last t).
fn check_rows(case: &mut Case, out: &Path, expect: Option<(f64, f64)>) -> Option<(usize, f64)> {
    match parse_rows(&out.join("trajectory.csv")) {
        Ok((n, last)) => {
            let mut detail = format!("{n} rows, last at t = {last:.3} s");
            let mut ok = true;
            if let Some((want, loss)) = expect {
                ok = last >= want - loss;
                detail += &format!(" (signal at sim t ~ {want:.3} s, at most {loss:.2} s may be lost)");
            }
            case.check("rows on disk", ok, detail);
            Some((n, last))
        }
        Err(e) => {
            case.check("rows on disk", false, e);
            None
        }
    }
}

fn parse_rows(path: &Path) -> std::result::Result<(usize, f64), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    // A line without its newline was being written when the writer stopped.
    let complete = match text.rfind('\n') {
        Some(end) => &text[..end],
        None => return Err("no complete line".into()),
    };
    let mut lines = complete.lines();
    let header = lines.next().ok_or("no header")?;
    let width = header.split(',').count();
    let (mut n, mut last) = (0usize, f64::NEG_INFINITY);
    for (i, line) in lines.enumerate() {
        let cells: Vec<&str> = line.split(',').collect();
        if cells.len() != width {
            return Err(format!("line {}: {} cells, the header has {width}", i + 2, cells.len()));
        }
        if let Some(bad) = cells.iter().find(|c| !c.is_empty() && c.parse::<f64>().is_err()) {
            return Err(format!("line {}: `{bad}` is not a number", i + 2));
        }
        let t: f64 = cells[0].parse().map_err(|_| format!("line {}: no t", i + 2))?;
        if t <= last {
            return Err(format!("line {}: t = {t} after {last}", i + 2));
        }
        (n, last) = (n + 1, t);
    }
    if n == 0 {
        return Err("no rows".into());
    }
    Ok((n, last))
}

/// t of the last complete row, reading only the file's tail.
fn last_row_t(path: &Path) -> Option<f64> {
    let mut f = std::fs::File::open(path).ok()?;
    let len = f.metadata().ok()?.len();
    f.seek(SeekFrom::Start(len.saturating_sub(16 * 1024))).ok()?;
    let mut buf = Vec::new();
    f.read_to_end(&mut buf).ok()?;
    let text = String::from_utf8_lossy(&buf);
    let end = text.rfind('\n')?;
    let line = text[..end].rsplit('\n').next()?;
    line.split(',').next()?.parse().ok()
}

// --- Processes, signals, shared memory ---------------------------------------------

/// (comm, ppid, state) of a live pid.
fn stat_of(pid: i32) -> Option<(String, u32, char)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // pid (comm) state ppid ...: comm may hold spaces, so split at the last ')'.
    let (open, close) = (stat.find('(')?, stat.rfind(')')?);
    let mut rest = stat.get(close + 2..)?.split(' ');
    let state = rest.next()?.chars().next()?;
    let ppid = rest.next()?.parse().ok()?;
    Some((stat.get(open + 1..close)?.to_string(), ppid, state))
}

fn pids() -> Vec<i32> {
    std::fs::read_dir("/proc")
        .map(|d| d.flatten().filter_map(|e| e.file_name().to_string_lossy().parse().ok()).collect())
        .unwrap_or_default()
}

fn child_named(parent: u32, name: &str) -> Option<i32> {
    pids().into_iter().find(|&p| stat_of(p).is_some_and(|(comm, ppid, _)| ppid == parent && comm == name))
}

/// Alive and still the process it was (a reused pid has another name); a zombie is dead.
fn alive(pid: i32, name: &str) -> bool {
    stat_of(pid).is_some_and(|(comm, _, state)| comm == name && state != 'Z' && state != 'X')
}

fn wait_gone(pids: &[i32], names: &[&str], deadline: Instant) -> Option<Instant> {
    loop {
        if pids.iter().zip(names).all(|(&p, n)| !alive(p, n)) {
            return Some(Instant::now());
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(POLL);
    }
}

fn send(pid: i32, name: &str, sig: i32) -> Result<()> {
    // SAFETY: kill(2) has no memory effects; the pid is a process of this case's run.
    if unsafe { libc::kill(pid, sig) } != 0 {
        bail!("signal {sig} to {name} (pid {pid}): {}", std::io::Error::last_os_error());
    }
    Ok(())
}

fn cmdline(pid: i32) -> Option<String> {
    let raw = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    Some(String::from_utf8_lossy(&raw).replace('\0', " ").trim().to_string())
}

/// Processes whose command line names the run (supervisor, plant, controller).
fn processes_of_run(run_id: &str) -> Vec<(i32, String)> {
    let me = std::process::id() as i32;
    pids()
        .into_iter()
        .filter(|&p| p != me)
        .filter_map(|p| cmdline(p).filter(|c| c.contains(run_id)).map(|c| (p, c)))
        .collect()
}

fn kill_if_of_run(pid: i32, run_id: &str) {
    // Checked again right before: the pid must still be this run's.
    if cmdline(pid).is_some_and(|c| c.contains(run_id)) {
        let _ = send(pid, "leftover", libc::SIGKILL);
    }
}

fn shm_detail(files: &[String]) -> String {
    if files.is_empty() {
        "none".into()
    } else {
        format!("{} left: {}", files.len(), files.iter().take(4).cloned().collect::<Vec<_>>().join(", "))
    }
}

/// Runs `cmd` with its output to `log`, killed past `limit`.
fn run_bounded(cmd: &mut Command, limit: Duration, log: &Path) -> Result<ExitStatus> {
    let file = log_file(log)?;
    let err = file.try_clone().context("duplicating a log file")?;
    let mut child = cmd.stdin(Stdio::null()).stdout(file).stderr(err).spawn().context("spawning")?;
    let until = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait()? {
            if !status.success() {
                let text = std::fs::read_to_string(log).unwrap_or_default();
                bail!("{}: {}", describe(status), text.lines().last().unwrap_or(""));
            }
            return Ok(status);
        }
        if Instant::now() >= until {
            let _ = child.kill();
            let _ = child.wait();
            bail!("not done within {:.0} s (killed)", limit.as_secs_f64());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

// --- The soak ----------------------------------------------------------------------

/// A shipped scenario with its duration changed.
fn shortened(name: &str, duration_s: f64) -> Result<String> {
    let (text, _) = arm_model::scenario::Scenario::resolve_source(name)?;
    let start = text.find("duration_s = ").with_context(|| format!("{name}: no duration_s line"))?;
    let end = start + text[start..].find('\n').unwrap_or(text.len() - start);
    Ok(format!("{}duration_s = {duration_s:?}{}", &text[..start], &text[end..]))
}

fn main() -> Result<ExitCode> {
    let cli = Cli::parse();
    if cli.list_faults {
        for f in FAULTS {
            println!("{:<18} {}", f.name(), f.about());
        }
        return Ok(ExitCode::SUCCESS);
    }
    let only_fault = match &cli.fault {
        Some(n) => Some(
            FAULTS
                .into_iter()
                .find(|f| f.name() == n)
                .with_context(|| format!("no fault `{n}` (see --list-faults)"))?,
        ),
        None => None,
    };
    let only_mode = match cli.mode.as_deref() {
        None => None,
        Some("realtime") => Some(Mode::Realtime),
        Some("lockstep") => Some(Mode::Lockstep),
        Some(m) => bail!("--mode {m}: realtime or lockstep"),
    };
    let bin =
        std::env::current_exe()?.parent().context("no directory of the soak's executable")?.to_path_buf();
    for peer in ["supervisor", "plant", "controller"] {
        if !bin.join(peer).exists() {
            bail!("{peer} is not built in {}: run `cargo build --release` first", bin.display());
        }
    }
    let seed = cli.seed.unwrap_or_else(|| {
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(1, |d| d.as_nanos() as u64)
    });
    println!("soak: seed {seed} (rerun with --seed {seed}), {} min", cli.minutes);
    let mut rng = Rng(seed);

    let tmp = tempfile::tempdir().context("creating a temporary directory")?;
    let wrap = tmp.path().join("wrap-soak.toml");
    std::fs::write(&wrap, shortened("wrap", WRAP_S)?).context("writing the wrap scenario")?;
    let rectangle = tmp.path().join("rectangle-soak.toml");
    std::fs::write(&rectangle, shortened("rectangle", RECTANGLE_S)?)
        .context("writing the rectangle scenario")?;
    let cases_dir = cli.out.join("cases");
    // Old cases of an earlier soak would be mistaken for this one's.
    if cases_dir.exists() {
        std::fs::remove_dir_all(&cases_dir).with_context(|| format!("removing {}", cases_dir.display()))?;
    }
    std::fs::create_dir_all(&cases_dir).with_context(|| format!("creating {}", cases_dir.display()))?;
    let setup = Setup { supervisor: bin.join("supervisor"), wrap, rectangle, cases_dir };

    let budget = Duration::from_secs_f64(cli.minutes.max(0.0) * 60.0);
    let began = Instant::now();
    let mut cases: Vec<Case> = Vec::new();
    // Killed supervisors' runs, whose shared memory the next start must clean.
    let mut pending: Vec<usize> = Vec::new();
    while began.elapsed() < budget {
        let index = cases.len();
        let fault = only_fault.unwrap_or_else(|| FAULTS[rng.below(FAULTS.len() as u64) as usize]);
        // Back to back: realtime, lockstep, realtime, ...
        let mode = only_mode.unwrap_or(if index.is_multiple_of(2) { Mode::Realtime } else { Mode::Lockstep });
        let case = run_case(&setup, index, fault, mode, &mut rng);
        let said = std::fs::read_to_string(case.dir.join("stderr.txt")).unwrap_or_default();
        check_pending(&mut cases, &mut pending, &format!("after case {index}'s start"), &said);
        print_case(&case);
        if fault == Fault::KillSupervisor {
            pending.push(index);
        }
        cases.push(case);
    }
    if !pending.is_empty() {
        // One more start, only to clean the dead runs, then the check.
        let dir = setup.cases_dir.join("cleanup");
        let log = setup.cases_dir.join("cleanup.txt");
        let cleanup = tmp.path().join("wrap-cleanup.toml");
        std::fs::write(&cleanup, shortened("wrap", 0.2)?).context("writing the clean-up scenario")?;
        let r = run_bounded(
            Command::new(&setup.supervisor)
                .arg("start")
                .arg(&cleanup)
                .args(["--mode", "lockstep", "--out"])
                .arg(&dir),
            Duration::from_secs(60),
            &log,
        );
        let said = std::fs::read_to_string(&log).unwrap_or_default();
        let note = format!("after a clean-up start ({})", r.map_or_else(|e| format!("{e:#}"), describe));
        check_pending(&mut cases, &mut pending, &note, &said);
    }
    for case in &cases {
        if case.passed() {
            // Passed: nothing to look at; failures keep their files.
            let _ = std::fs::remove_dir_all(&case.dir);
        }
    }

    let table = table(&cases);
    print_table(&table, &cases);
    let report = json!({
        "seed": seed,
        "minutes": cli.minutes,
        "wall_s": began.elapsed().as_secs_f64(),
        "cases": cases.iter().map(Case::to_json).collect::<Vec<_>>(),
        "table": table,
        "failed": cases.iter().filter(|c| !c.passed()).count(),
    });
    let path = cli.out.join("soak.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!("soak: wrote {}", path.display());
    let failed = cases.iter().any(|c| !c.passed());
    Ok(if failed || cases.is_empty() { ExitCode::FAILURE } else { ExitCode::SUCCESS })
}

/// The shared memory of killed supervisors' runs, once another start has run.
/// `said`: that start's stderr, which names the dead runs it cleaned.
fn check_pending(cases: &mut [Case], pending: &mut Vec<usize>, when: &str, said: &str) {
    for i in pending.drain(..) {
        let Some(case) = cases.get_mut(i) else { continue };
        let files = transport::domain::shm_files_of(&case.run_id);
        let named = said.lines().any(|l| l.contains("dead run") && l.contains(&case.run_id));
        let how =
            if named { "it said it removed this run's shared memory" } else { "it named no such clean-up" };
        case.check(
            "no shared memory left",
            files.is_empty(),
            format!("{} {when} ({how})", shm_detail(&files)),
        );
        if !case.passed() {
            println!(
                "  case {i} ({} {}) now FAILS: {}",
                case.fault.name(),
                case.mode.as_str(),
                shm_detail(&files)
            );
        }
    }
}

fn print_case(c: &Case) {
    let verdict = if c.passed() { "PASS" } else { "FAIL" };
    println!(
        "case {:>3} {:<18} {:<8} {:<16} {verdict}  fault->end {}  exit: {}  reason: {}",
        c.index,
        c.fault.name(),
        c.mode.as_str(),
        c.param,
        c.fault_to_end_s.map_or("-".into(), |t| format!("{t:.3} s")),
        c.exit,
        c.abort_reason.as_deref().unwrap_or("-"),
    );
    for f in c.failures() {
        println!("      {f}");
    }
}

fn table(cases: &[Case]) -> Vec<Value> {
    let mut groups: BTreeMap<(Fault, Mode), Vec<&Case>> = BTreeMap::new();
    for c in cases {
        groups.entry((c.fault, c.mode)).or_default().push(c);
    }
    groups
        .into_iter()
        .map(|((fault, mode), cs)| {
            let mut times: Vec<f64> = cs.iter().filter_map(|c| c.fault_to_end_s).collect();
            times.sort_by(f64::total_cmp);
            let median = (!times.is_empty()).then(|| {
                let m = times.len() / 2;
                if times.len() % 2 == 1 {
                    times[m]
                } else {
                    (times[m - 1] + times[m]) / 2.0
                }
            });
            json!({
                "fault": fault.name(),
                "mode": mode.as_str(),
                "runs": cs.len(),
                "passed": cs.iter().filter(|c| c.passed()).count(),
                "fault_to_end_median_s": median,
                "fault_to_end_max_s": times.last(),
            })
        })
        .collect()
}

fn print_table(table: &[Value], cases: &[Case]) {
    let s = |v: &Value| v.as_f64().map_or("-".to_string(), |t| format!("{t:.3}"));
    println!();
    println!(
        "{:<18} {:<8} {:>4} {:>6} {:>12} {:>9}",
        "fault", "mode", "runs", "passed", "median end s", "max end s"
    );
    for row in table {
        println!(
            "{:<18} {:<8} {:>4} {:>6} {:>12} {:>9}",
            row["fault"].as_str().unwrap_or(""),
            row["mode"].as_str().unwrap_or(""),
            row["runs"],
            row["passed"],
            s(&row["fault_to_end_median_s"]),
            s(&row["fault_to_end_max_s"]),
        );
    }
    let failed: Vec<&Case> = cases.iter().filter(|c| !c.passed()).collect();
    println!("\n{} of {} cases passed", cases.len() - failed.len(), cases.len());
    for c in failed {
        println!(
            "FAIL case {} {} {} ({}, run {}):",
            c.index,
            c.fault.name(),
            c.mode.as_str(),
            c.param,
            c.run_id
        );
        for f in c.failures() {
            println!("    {f}");
        }
        for note in &c.notes {
            println!("    note: {note}");
        }
    }
}
