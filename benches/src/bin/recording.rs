//! `recording`: what recording a run and watching it live cost the realtime loop
//! (docs/architecture.md, "Records, replay, live view"; issue 11's performance target).
//!
//! `cargo build --release && cargo run --release -p benches --bin recording -- [--seconds S] [--rounds R]`
//!
//! In one invocation, round-robin so the machine's own stalls fall on every variant
//! alike: the stack in realtime mode (hybrid wait, plant on core 0, controller on
//! core 1, as `supervisor start` runs it) on a periodic `moving-obstacle`, three ways:
//! `unrecorded` (no files, no live view: the latency tool's setting), `recorded`
//! (`trajectory.csv` and `run.mcap`, as every `supervisor start` writes them), and
//! `recorded_live` (the same with `--live` serving a WebSocket client that subscribes to
//! every channel and reads everything). It prints rtt p50/p99/max and deadline misses
//! of each, merged over the rounds, and the live view's sent and dropped counts, and
//! writes them to `DIR/recording.json`.

use anyhow::{Context, Result};
use arm_model::scenario::Scenario;
use clap::Parser;
use recording::latency::Series;
use recording::live::LiveServer;
use recording::record::RecordTo;
use serde_json::{json, Value};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::time::Duration;
use supervisor::stack::{self, Driver, StackOptions};
use transport::args::{CycleMode, WaitMode};
use transport::rt::CoreLock;

#[derive(Parser)]
#[command(about = "The realtime loop with and without recording and the live view")]
struct Cli {
    /// Seconds of each run.
    #[arg(long, default_value_t = 20.0)]
    seconds: f64,
    /// Runs of each variant, taken round-robin.
    #[arg(long, default_value_t = 3)]
    rounds: u32,
    /// Where recording.json and the runs' files go.
    #[arg(long, default_value = "runs/recording")]
    out: PathBuf,
}

#[derive(Clone, Copy, PartialEq)]
enum Variant {
    Unrecorded,
    Recorded,
    RecordedLive,
}

impl Variant {
    const ALL: [Variant; 3] = [Variant::Unrecorded, Variant::Recorded, Variant::RecordedLive];
    fn name(self) -> &'static str {
        match self {
            Variant::Unrecorded => "unrecorded",
            Variant::Recorded => "recorded",
            Variant::RecordedLive => "recorded_live",
        }
    }
}

#[derive(Default)]
struct Tally {
    rtt: Option<Series>,
    /// Each round's rtt p99 (us) and misses: the run-to-run noise to judge by.
    round_p99_us: Vec<f64>,
    round_misses: Vec<u64>,
    cycles: u64,
    misses: u64,
    overruns: u64,
    aborted: Vec<String>,
    live_sent: u64,
    live_dropped: u64,
    client_messages: u64,
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    let _cores = CoreLock::acquire().context("taking the realtime lock")?;
    std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {}", cli.out.display()))?;
    let (scenario, scenario_file) = scenario(&cli.out, cli.seconds)?;
    let mut tallies: Vec<Tally> = Variant::ALL.iter().map(|_| Tally::default()).collect();
    for round in 0..cli.rounds {
        for (v, tally) in Variant::ALL.into_iter().zip(&mut tallies) {
            eprintln!("recording: round {} of {}: {}", round + 1, cli.rounds, v.name());
            one_run(&cli.out, &scenario, &scenario_file, v, round, tally)?;
        }
    }
    let mut report = serde_json::Map::new();
    println!(
        "{:>14} {:>8} {:>9} {:>9} {:>9} {:>7}  live",
        "variant", "cycles", "rtt p50", "rtt p99", "rtt max", "misses"
    );
    for (v, t) in Variant::ALL.into_iter().zip(&tallies) {
        let p = t.rtt.as_ref().map(Series::percentiles);
        let (p50, p99, max) = p.map_or((f64::NAN, f64::NAN, f64::NAN), |p| (p.p50, p.p99, p.max));
        let live = if v == Variant::RecordedLive {
            format!("{} sent, {} dropped, {} received", t.live_sent, t.live_dropped, t.client_messages)
        } else {
            "-".into()
        };
        println!(
            "{:>14} {:>8} {p50:>6.1} us {p99:>6.1} us {max:>6.0} us {:>7}  {live}",
            v.name(),
            t.cycles,
            t.misses
        );
        let rounds: Vec<String> =
            t.round_p99_us.iter().zip(&t.round_misses).map(|(p, m)| format!("{p:.1} us/{m}")).collect();
        println!("{:>14} per round, rtt p99/misses: {}", "", rounds.join(", "));
        report.insert(
            v.name().into(),
            json!({
                "cycles": t.cycles, "rtt_us": { "p50": p50, "p99": p99, "max": max },
                "deadline_misses": t.misses, "overruns": t.overruns, "aborted": t.aborted,
                "rounds": { "rtt_p99_us": t.round_p99_us, "deadline_misses": t.round_misses },
                "live": (v == Variant::RecordedLive).then(|| json!({
                    "sent": t.live_sent, "dropped": t.live_dropped, "client_received": t.client_messages,
                })),
            }),
        );
    }
    let file = cli.out.join("recording.json");
    let doc = json!({ "seconds": cli.seconds, "rounds": cli.rounds, "variants": Value::Object(report) });
    std::fs::write(&file, serde_json::to_string_pretty(&doc)? + "\n")?;
    println!("{}", file.display());
    Ok(())
}

/// `moving-obstacle`, periodic, as long as asked (the latency tool's scenario).
fn scenario(out: &Path, seconds: f64) -> Result<(Scenario, PathBuf)> {
    let (text, file) = Scenario::resolve_source("moving-obstacle")?;
    let text: Vec<String> = text
        .lines()
        .map(|l| if l.starts_with("duration_s =") { format!("duration_s = {seconds}") } else { l.into() })
        .collect();
    let text = text.join("\n");
    let scenario = Scenario::from_toml(&text, &file)?;
    let path = std::path::absolute(out.join("scenario.toml"))?;
    std::fs::write(&path, &text)?;
    Ok((scenario, path))
}

fn one_run(
    out: &Path,
    scenario: &Scenario,
    file: &Path,
    v: Variant,
    round: u32,
    t: &mut Tally,
) -> Result<()> {
    let dir = out.join(format!("{}-{round}", v.name()));
    std::fs::create_dir_all(&dir)?;
    let live = match v {
        Variant::RecordedLive => Some(LiveServer::start("127.0.0.1:0".parse()?, scenario)?),
        _ => None,
    };
    let client = live.as_ref().map(|l| {
        let addr = l.addr();
        std::thread::spawn(move || watch(addr))
    });
    let opts = StackOptions {
        wait: WaitMode::Hybrid,
        mode: CycleMode::Realtime,
        cores: Some([0, 1]),
        scenario_file: file.to_path_buf(),
        interrupt: transport::signals::Interrupt::manual(),
        record: if v == Variant::Unrecorded { RecordTo::Nowhere } else { RecordTo::Dir(dir) },
        progress: false,
        bin_dir: None,
        driver: Driver::Sim,
        run_id: None,
        live: live.as_ref().and_then(LiveServer::feed),
        trace_cycles: false,
        max_missed: ipc_types::contract::DEFAULT_MAX_MISSED,
        findable: false,
    };
    let run = stack::run(scenario, &opts)?;
    if let Some(m) = run.recorded.mcap {
        let _ = m.finish("end of a benchmark run", "{}");
    }
    if let Some(l) = live {
        let r = l.finish();
        t.live_sent += r.sent;
        t.live_dropped += r.dropped;
    }
    if let Some(c) = client {
        t.client_messages += c.join().unwrap_or(0);
    }
    t.round_p99_us.push(run.latency.rtt.percentiles().p99);
    t.round_misses.push(run.outcome.deadline_misses);
    match &mut t.rtt {
        Some(s) => s.merge(&run.latency.rtt),
        None => t.rtt = Some(run.latency.rtt.clone()),
    }
    t.cycles += run.recorded.stats.cycles;
    t.misses += run.outcome.deadline_misses;
    t.overruns += run.outcome.overruns;
    if let Some((reason, at)) = &run.outcome.abort {
        eprintln!("recording: {}: round {round} ended early at {at:.3} s: {reason}", v.name());
        t.aborted.push(format!("round {round} at {at:.3} s: {reason}"));
    }
    Ok(())
}

/// A Foxglove client: subscribes to every channel it is advertised and reads until
/// the server closes; returns the messages it received.
fn watch(addr: SocketAddr) -> u64 {
    use tungstenite::client::IntoClientRequest;
    let Ok(mut request) = format!("ws://{addr}").into_client_request() else { return 0 };
    request
        .headers_mut()
        .insert("Sec-WebSocket-Protocol", tungstenite::http::HeaderValue::from_static("foxglove.sdk.v1"));
    let Ok(stream) = TcpStream::connect(addr) else { return 0 };
    let _ = stream.set_read_timeout(Some(Duration::from_secs(30)));
    let Ok((mut ws, _)) = tungstenite::client(request, stream) else { return 0 };
    let mut received = 0;
    let mut next_sub = 1u64;
    while let Ok(m) = ws.read() {
        match m {
            tungstenite::Message::Text(text) => {
                let Ok(v) = serde_json::from_str::<Value>(&text) else { continue };
                if v["op"] == "advertise" {
                    let subs: Vec<Value> = v["channels"]
                        .as_array()
                        .into_iter()
                        .flatten()
                        .map(|c| {
                            next_sub += 1;
                            json!({ "id": next_sub, "channelId": c["id"] })
                        })
                        .collect();
                    let _ = ws.send(tungstenite::Message::text(
                        json!({ "op": "subscribe", "subscriptions": subs }).to_string(),
                    ));
                }
            }
            tungstenite::Message::Binary(_) => received += 1,
            _ => {}
        }
    }
    received
}
