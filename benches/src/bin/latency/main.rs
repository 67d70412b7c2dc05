//! `latency`: the 1 ms loop on this machine, beside the floors it cannot beat.
//!
//! `cargo run --release -p benches --bin latency -- [--cycles N] [--rounds R]
//! [--waits sleep,hybrid,spin] [--out DIR]`
//!
//! In one invocation: the stack in realtime mode once per wait strategy (plant on core
//! 0, controller on core 1, SCHED_FIFO and mlockall asked for; the supervisor is this
//! process, unpinned, so it disturbs least), and the floors: a bare iceoryx2 event
//! ping-pong of the same payloads between two pinned processes, the same with busy
//! polling, a cyclictest-style empty 1 ms loop, and a Unix-domain-socket ping-pong.
//! Each series is measured in `--rounds` slices taken round-robin with the others and
//! merged, so the machine's own stalls fall on all of them alike. It prints a table and
//! writes `DIR/latency.json` (percentiles, misses, CPU share of every pinned process,
//! what the host took: steal on the pinned cores, each process's time waiting for its
//! CPU and the leader's longest gap between cycles; the ratios and targets of
//! docs/architecture.md, "Performance targets"), one `.hgrm` per series and metric,
//! `DIR/<series>-cycles.csv` (every cycle), `DIR/latency.svg` (distributions) and
//! `DIR/latency-timeline.svg` (every cycle against time).

mod measured;
mod output;

use measured::*;
use output::*;

use anyhow::{Context, Result};
use arm_model::scenario::Scenario;
use benches::conditions::Conditions;
use benches::floors::{self, Floor, HostTaken, Waiting};
use clap::Parser;
use recording::latency::{CycleSample, Series};
use serde_json::{json, Map, Value};
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use supervisor::cpu::PeerCpu;
use supervisor::stack::{self, Driver, StackOptions};
use transport::args::{CycleMode, WaitMode};
use transport::host;
use transport::rt::{self, CoreLock, RtRequest};
use transport::RunDomain;

#[derive(Parser)]
#[command(about = "Latency of the 1 ms loop beside the floors of this machine")]
struct Cli {
    /// Cycles per measured series (default: one minute).
    #[arg(long, default_value_t = 60_000)]
    cycles: u64,
    /// Each series is measured in this many slices, round-robin with the others.
    #[arg(long, default_value_t = 4)]
    rounds: u64,
    /// The stack's wait strategies, each its own series (`stack_<wait>`).
    #[arg(long, value_enum, value_delimiter = ',', default_value = "sleep,hybrid,spin")]
    waits: Vec<WaitMode>,
    /// Where to write latency.json, the .hgrm and .csv files and the pictures.
    #[arg(long, default_value = "runs/latency")]
    out: PathBuf,
    /// Internal: run as the follower of a floor.
    #[arg(long, hide = true)]
    follower: Option<String>,
    #[arg(long, hide = true)]
    run: Option<String>,
    #[arg(long, hide = true)]
    socket: Option<PathBuf>,
}

const LEADER: RtRequest = RtRequest { core: Some(0), fifo_priority: Some(80), lock_memory: true };
const FOLLOWER: RtRequest = RtRequest { core: Some(1), fifo_priority: Some(79), lock_memory: true };
const PERIOD_NS: u64 = 1_000_000;

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(kind) = &cli.follower {
        return follower(kind, &cli);
    }
    ensure_peers()?;
    let _cores = CoreLock::acquire().context("taking the realtime lock")?;
    std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {}", cli.out.display()))?;
    let mut waits = cli.waits.clone();
    waits.dedup();
    let mut got = Collected::default();
    // Round-robin: each series measured in `rounds` slices, so that the machine's
    // stalls fall on all of them alike and the ratios compare like with like.
    let rounds = cli.rounds.clamp(1, cli.cycles.max(1));
    for round in 0..rounds {
        let cycles = cli.cycles / rounds + u64::from(round < cli.cycles % rounds);
        eprintln!("latency: round {} of {rounds}, {cycles} cycles per series", round + 1);
        for &wait in &waits {
            stack_round(&cli, &mut got, round, cycles, wait)?;
        }
        floor_round(&mut got, round, cycles)?;
    }

    let conditions = Conditions::of_this_machine(std::mem::take(&mut got.granted));
    let report = write_report(&cli, &waits, &got.all, &conditions, rounds)?;
    print_table(&report);
    eprintln!("latency: wrote {}", cli.out.join("latency.json").display());
    Ok(())
}

/// One round's slice of the stack's series with wait strategy `wait`: `cycles` cycles.
fn stack_round(cli: &Cli, got: &mut Collected, round: u64, cycles: u64, wait: WaitMode) -> Result<()> {
    let first = round == 0;
    let name = format!("stack_{}", wait.as_str());
    let before = host::core_times().unwrap_or_default();
    let run = stack_run(&cli.out, cycles, wait)?;
    let after = host::core_times().unwrap_or_default();
    let taken = stack_host(&run, &before, &after);
    if first {
        got.granted.extend(run.notes.iter().filter(|n| n.contains("(pid")).map(|n| format!("{name} {n}")));
    }
    if run.latency.trace.dropped > 0 {
        eprintln!("latency: {name}: {} cycles beyond the trace's room", run.latency.trace.dropped);
    }
    let s = got.series(&name, "deadline_misses");
    s.wait = Some(wait);
    if let Some((reason, at_s)) = &run.outcome.abort {
        eprintln!("latency: {name}: round {round}: the run ended early at {at_s:.3} s: {reason}");
        s.aborted.push(json!({ "round": round, "at_s": at_s, "reason": reason.to_string() }));
    }
    s.misses += run.outcome.deadline_misses;
    *s.overruns.get_or_insert(0) += run.outcome.overruns;
    s.add("rtt", run.latency.rtt);
    s.add("compute", run.latency.compute);
    s.add("wake_lateness", run.latency.wake_lateness);
    s.add_cpu(&run.cpu);
    s.host.merge(&taken);
    s.cycles.push((round, run.latency.trace.cycles));
    Ok(())
}

/// One round's slice of every floor: the iceoryx2 event and busy ping-pongs, the empty
/// loop, the Unix socket ping-pong.
fn floor_round(got: &mut Collected, round: u64, cycles: u64) -> Result<()> {
    let first = round == 0;
    let me = std::env::current_exe()?;
    for (name, kind, waiting) in
        [("iceoryx2_event", "event", Waiting::Event), ("iceoryx2_busy", "busy", Waiting::Busy)]
    {
        let domain = RunDomain::new_unique();
        let floor = {
            let mut child = spawn_follower(&me, &["--follower", kind, "--run", domain.run_id()])?;
            let pid = child.id();
            let (floor, leader) = as_leader(|| floors::iceoryx2_leader(&domain, cycles, waiting, Some(pid)));
            if first {
                got.granted.push(format!("{name} leader: {}", rt::describe(&LEADER, leader)));
            }
            let _ = child.wait();
            floor??
        };
        domain.remove_leftovers();
        got.floor(name, round, floor);
    }

    let (floor, leader) = as_leader(|| floors::empty_loop(cycles));
    if first {
        got.granted.push(format!("empty_loop: {}", rt::describe(&LEADER, leader)));
    }
    got.floor("empty_loop", round, floor?);

    let path = std::env::temp_dir().join(format!("ccs-latency-{}.sock", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let listener = std::os::unix::net::UnixListener::bind(&path)?;
    let socket = path.to_str().context("the socket's path is not UTF-8")?;
    let mut child = spawn_follower(&me, &["--follower", "uds", "--socket", socket])?;
    let pid = child.id();
    let (floor, leader) = as_leader(|| floors::uds_leader(listener, cycles, Some(pid)));
    if first {
        got.granted.push(format!("uds leader: {}", rt::describe(&LEADER, leader)));
    }
    let _ = child.wait();
    let _ = std::fs::remove_file(&path);
    got.floor("uds", round, floor??);
    Ok(())
}

/// Runs a floor's leader on a thread of its own, pinned at SCHED_FIFO with memory
/// locked (returns what it was granted). The main thread, which is the stack's
/// supervisor in the next slice, must stay unpinned and ordinary, as in `supervisor
/// start`: pinned at the plant's priority on the plant's core it held that core for
/// milliseconds at a time, and the plant, at the same priority, waited behind it.
fn as_leader<T: Send>(leader: impl FnOnce() -> T + Send) -> (Result<T>, u32) {
    let (result, granted) = std::thread::scope(|s| {
        s.spawn(|| {
            let granted = rt::apply(&LEADER);
            (leader(), granted)
        })
        .join()
        .map_or((None, 0), |(r, g)| (Some(r), g))
    });
    // mlockall is the whole process's: undo it once the floor is measured.
    // SAFETY: plain syscall; failure leaves the locks as they were.
    unsafe { libc::munlockall() };
    (result.context("a floor's leader thread panicked"), granted)
}

fn follower(kind: &str, cli: &Cli) -> Result<()> {
    rt::apply(&FOLLOWER);
    match kind {
        "event" | "busy" => {
            let domain = RunDomain::join(cli.run.as_deref().unwrap_or_default())?;
            let waiting = if kind == "event" { Waiting::Event } else { Waiting::Busy };
            floors::iceoryx2_follower(&domain, waiting)
        }
        "uds" => floors::uds_follower(cli.socket.as_deref().context("--socket")?),
        other => anyhow::bail!("unknown follower {other}"),
    }
}

/// The stack's `plant` and `controller` must sit beside this binary; `cargo run -p
/// benches` does not build them, so build them here if they are missing.
fn ensure_peers() -> Result<()> {
    let me = std::env::current_exe()?;
    let dir = me.parent().context("own directory")?;
    if ["plant", "controller"].iter().all(|p| dir.join(p).exists()) {
        return Ok(());
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "-p", "plant", "-p", "controller"]);
    if dir.ends_with("release") {
        cmd.arg("--release");
    }
    eprintln!("latency: building the stack's plant and controller first");
    let status = cmd.status().context("running cargo build")?;
    anyhow::ensure!(status.success(), "cargo build -p plant -p controller failed");
    Ok(())
}

fn spawn_follower(me: &Path, args: &[&str]) -> Result<std::process::Child> {
    Command::new(me).args(args).stdin(Stdio::null()).spawn().context("starting the follower")
}

/// The stack in realtime mode on a minute-long, periodic version of `moving-obstacle`
/// (the constraint comes and goes; the arm stays clear however long it runs).
fn stack_run(out: &Path, cycles: u64, wait: WaitMode) -> Result<stack::StackRun> {
    let (text, file) = Scenario::resolve_source("moving-obstacle")?;
    let duration = cycles as f64 / 1000.0;
    let text =
        text.lines()
            .map(|l| {
                if l.starts_with("duration_s =") {
                    format!("duration_s = {duration}")
                } else {
                    l.to_string()
                }
            })
            .collect::<Vec<_>>()
            .join("\n");
    let scenario = Scenario::from_toml(&text, &file)?;
    let scenario_file = std::path::absolute(out.join("scenario.toml"))?;
    std::fs::write(&scenario_file, &text)?;
    let opts = StackOptions {
        wait,
        mode: CycleMode::Realtime,
        cores: Some([0, 1]),
        scenario_file,
        interrupt: transport::signals::Interrupt::manual(),
        record: recording::record::RecordTo::Nowhere,
        progress: false,
        bin_dir: None,
        driver: Driver::Sim,
        run_id: None,
        live: None,
        trace_cycles: true,
        max_missed: ipc_types::contract::DEFAULT_MAX_MISSED,
        findable: false,
    };
    // A run that ended early (a peer stalled past the hold cycles, say) is a
    // measurement too: its cycles are kept and the abort is reported.
    Ok(stack::run(&scenario, &opts)?)
}
