//! `latency`: the 1 ms loop on this machine, beside the floors it cannot beat.
//!
//! `cargo run --release -p benches --bin latency -- [--cycles N] [--out DIR]`
//!
//! In one invocation: the stack in realtime mode (plant on core 0, controller on core 1,
//! SCHED_FIFO and mlockall asked for; the supervisor is this process, unpinned, so it
//! disturbs least), then the floors: a bare iceoryx2 event ping-pong of the same
//! payloads between two pinned processes, the same with busy polling, a
//! cyclictest-style empty 1 ms loop, and a Unix-domain-socket ping-pong. Each series is
//! measured in `--rounds` slices taken round-robin with the others and merged, so the
//! machine's own stalls fall on all of them alike. It prints a table and writes
//! `DIR/latency.json`, one `.hgrm` per series, and `DIR/latency.svg`.

use anyhow::{Context, Result};
use arm_model::scenario::Scenario;
use benches::conditions::Conditions;
use benches::floors::{self, Floor, Waiting};
use clap::Parser;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use supervisor::latency::Series;
use supervisor::stack::{self, Driver, StackOptions};
use transport::args::CycleMode;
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
    /// Where to write latency.json, the .hgrm files and latency.svg.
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

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(kind) = &cli.follower {
        return follower(kind, &cli);
    }
    ensure_peers()?;
    let _cores = CoreLock::acquire().context("taking the realtime lock")?;
    std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {}", cli.out.display()))?;
    let mut got = Collected::default();
    let me = std::env::current_exe()?;
    // Round-robin: each series measured in `rounds` slices, so that the machine's
    // stalls fall on all of them alike and the ratios compare like with like.
    let rounds = cli.rounds.clamp(1, cli.cycles.max(1));
    for round in 0..rounds {
        let cycles = cli.cycles / rounds + u64::from(round < cli.cycles % rounds);
        let first = round == 0;
        eprintln!("latency: round {} of {rounds}, {cycles} cycles per series", round + 1);

        let run = stack_run(&cli.out, cycles)?;
        if first {
            got.granted.extend(run.notes.iter().filter(|n| n.contains("(pid")).cloned());
        }
        got.misses("stack", run.outcome.deadline_misses);
        got.add("stack", "rtt", run.latency.rtt);
        got.add("stack", "compute", run.latency.compute);
        got.add("stack", "wake_lateness", run.latency.wake_lateness);

        for (name, kind, waiting) in
            [("iceoryx2_event", "event", Waiting::Event), ("iceoryx2_busy", "busy", Waiting::Busy)]
        {
            let domain = RunDomain::new_unique();
            let floor = {
                let mut child = spawn_follower(&me, &["--follower", kind, "--run", domain.run_id()])?;
                let leader = rt::apply(&LEADER);
                if first {
                    got.granted.push(format!("{name} leader: {}", rt::describe(&LEADER, leader)));
                }
                let floor = floors::iceoryx2_leader(&domain, cycles, waiting);
                let _ = child.wait();
                floor?
            };
            domain.remove_leftovers();
            got.floor(name, floor);
        }

        rt::apply(&LEADER);
        got.floor("empty_loop", floors::empty_loop(cycles));

        let path = std::env::temp_dir().join(format!("ccs-latency-{}.sock", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let listener = std::os::unix::net::UnixListener::bind(&path)?;
        let mut child =
            spawn_follower(&me, &["--follower", "uds", "--socket", path.to_str().unwrap_or_default()])?;
        let floor = floors::uds_leader(listener, cycles);
        let _ = child.wait();
        let _ = std::fs::remove_file(&path);
        got.floor("uds", floor?);
    }

    let conditions = Conditions::of_this_machine(std::mem::take(&mut got.granted));
    let report = write_report(&cli, &got.series, got.missed, &conditions, rounds)?;
    print_table(&report);
    eprintln!("latency: wrote {}", cli.out.join("latency.json").display());
    Ok(())
}

/// Every series so far, merged across rounds.
#[derive(Default)]
struct Collected {
    series: Vec<(String, &'static str, Series)>,
    missed: serde_json::Map<String, Value>,
    granted: Vec<String>,
}

impl Collected {
    fn add(&mut self, name: &str, metric: &'static str, s: Series) {
        match self.series.iter_mut().find(|(n, m, _)| n == name && *m == metric) {
            Some((_, _, have)) => have.merge(&s),
            None => self.series.push((name.to_string(), metric, s)),
        }
    }

    fn misses(&mut self, name: &str, n: u64) {
        let total = self.missed.get(name).and_then(Value::as_u64).unwrap_or(0) + n;
        self.missed.insert(name.to_string(), json!(total));
    }

    fn floor(&mut self, name: &str, floor: Floor) {
        self.misses(name, floor.misses);
        if let Some(rtt) = floor.rtt {
            self.add(name, "rtt", rtt);
        }
        self.add(name, "wake_lateness", floor.wake_lateness);
    }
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
fn stack_run(out: &Path, cycles: u64) -> Result<stack::StackRun> {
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
        wait: transport::args::WaitMode::default(),
        mode: CycleMode::Realtime,
        cores: Some([0, 1]),
        scenario_file,
        interrupt: supervisor::signals::Interrupt::manual(),
        record: supervisor::record::RecordTo::Nowhere,
        progress: false,
        bin_dir: None,
        driver: Driver::Sim,
        run_id: None,
        trace_cycles: false,
    };
    let run = stack::run(&scenario, &opts)?;
    anyhow::ensure!(run.outcome.abort.is_none(), "the stack's run did not complete: {:?}", run.outcome.abort);
    Ok(run)
}

fn percentiles(s: &Series) -> Value {
    let p = s.percentiles();
    json!({ "p50": p.p50, "p90": p.p90, "p99": p.p99, "p999": p.p999, "p9999": p.p9999, "max": p.max, "count": p.count })
}

fn get<'a>(series: &'a [(String, &'static str, Series)], name: &str, metric: &str) -> Option<&'a Series> {
    series.iter().find(|(n, m, _)| n == name && *m == metric).map(|(_, _, s)| s)
}

fn write_report(
    cli: &Cli,
    series: &[(String, &'static str, Series)],
    misses: serde_json::Map<String, Value>,
    conditions: &Conditions,
    rounds: u64,
) -> Result<Value> {
    let mut by_name = serde_json::Map::new();
    let mut distributions = Vec::new();
    for (name, metric, s) in series {
        let entry = by_name.entry(name.clone()).or_insert_with(|| json!({}));
        entry[*metric] = percentiles(s);
        let file = cli.out.join(format!("{name}-{metric}.hgrm"));
        let text = s.hgrm();
        std::fs::write(&file, &text).with_context(|| format!("writing {}", file.display()))?;
        distributions.push(report::hgrm::parse(&format!("{name} {metric}"), &text));
    }
    for (name, m) in &misses {
        if let Some(e) = by_name.get_mut(name) {
            e[if name == "empty_loop" { "overruns" } else { "deadline_misses" }] = m.clone();
        }
    }
    let ratio = |a: Option<&Series>, b: Option<&Series>, q: f64| match (a, b) {
        (Some(a), Some(b)) if b.hist.value_at_quantile(q) > 0 => {
            json!(a.hist.value_at_quantile(q) as f64 / b.hist.value_at_quantile(q) as f64)
        }
        _ => Value::Null,
    };
    let stack_rtt = get(series, "stack", "rtt");
    let stack_wake = get(series, "stack", "wake_lateness");
    let floor_rtt = get(series, "iceoryx2_event", "rtt");
    let floor_wake = get(series, "empty_loop", "wake_lateness");
    let ratios = json!({
        "rtt_p50_stack_over_iceoryx2_event": ratio(stack_rtt, floor_rtt, 0.5),
        "wake_lateness_p99_stack_over_empty_loop": ratio(stack_wake, floor_wake, 0.99),
        "wake_lateness_p999_stack_over_empty_loop": ratio(stack_wake, floor_wake, 0.999),
    });
    let targets = json!({
        "rtt_p50_within_1.25x_of_iceoryx2_event": ratios["rtt_p50_stack_over_iceoryx2_event"].as_f64().map(|r| r <= 1.25),
        "wake_lateness_p99_within_1.1x_of_empty_loop": ratios["wake_lateness_p99_stack_over_empty_loop"].as_f64().map(|r| r <= 1.1),
        "wake_lateness_p999_within_1.1x_of_empty_loop": ratios["wake_lateness_p999_stack_over_empty_loop"].as_f64().map(|r| r <= 1.1),
        "deadline_misses_no_more_than_empty_loop_overruns": misses.get("stack").and_then(Value::as_u64).zip(misses.get("empty_loop").and_then(Value::as_u64)).map(|(a, b)| a <= b),
    });
    let report = json!({
        "cycles": cli.cycles,
        "rounds": rounds,
        "period_us": 1000,
        "recording": "rtt: coordinated-omission corrected at the 1 ms period (a late answer also counts for the cycles it delayed); wake lateness: against the absolute schedule, so each delayed cycle counts its own lateness",
        "conditions": conditions,
        "series": by_name,
        "ratios": ratios,
        "targets_met": targets,
    });
    let file = cli.out.join("latency.json");
    std::fs::write(&file, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("writing {}", file.display()))?;
    report::figures::latency(
        &distributions,
        "Latency of the 1 ms loop beside this machine's floors",
        &cli.out.join("latency.svg"),
    )?;
    Ok(report)
}

fn print_table(report: &Value) {
    println!(
        "{:<16} {:<14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
        "series", "metric (us)", "p50", "p90", "p99", "p99.9", "p99.99", "max", "misses"
    );
    if let Value::Object(series) = &report["series"] {
        for (name, metrics) in series {
            let misses =
                metrics.get("deadline_misses").or(metrics.get("overruns")).cloned().unwrap_or(Value::Null);
            for metric in ["rtt", "compute", "wake_lateness"] {
                let p = &metrics[metric];
                if p.is_null() {
                    continue;
                }
                let f = |k: &str| p[k].as_f64().map_or("-".into(), |v| format!("{v:.1}"));
                println!(
                    "{name:<16} {metric:<14} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
                    f("p50"),
                    f("p90"),
                    f("p99"),
                    f("p999"),
                    f("p9999"),
                    f("max"),
                    misses
                );
            }
        }
    }
    println!("ratios: {}", report["ratios"]);
    println!("targets met: {}", report["targets_met"]);
    let c = &report["conditions"];
    println!(
        "conditions: kernel {}, {}, {} cores, governor {}, iceoryx2 {}",
        c["kernel"], c["cpu_model"], c["cores"], c["governor"], c["iceoryx2"]
    );
    if let Value::Array(g) = &c["granted"] {
        for line in g {
            println!("  {}", line.as_str().unwrap_or_default());
        }
    }
}
