//! `bridge-latency [--seconds 10] [--rate 20] [--out FILE.json]`: how long an obstacle
//! takes from a remote publisher to the controller, through the Zenoh bridge, beside the
//! same through a local iceoryx2 publisher.
//!
//! It starts a realtime `outside-obstacles` run and a bridge on loopback (the
//! `supervisor`, `plant`, `controller` and `bridge` binaries beside this one: `cargo build
//! --release && cargo build --release -p bridge`), then sends, in turn, a marked obstacle
//! from its own Zenoh session (id 1) and from its own iceoryx2 publisher (id 2), far from
//! the arm. For each it notes when it was sent (`CLOCK_MONOTONIC`, one machine, one
//! clock), when the first obstacle set to the controller that holds it was published
//! (this tool subscribes to the controller's own service and reads it every 50 us: an
//! upper bound), and when that set's cycle was due, the instant the controller acts on it.

use anyhow::{bail, Context, Result};
use bridge::{key, session, wait_for_peer, CONNECT_TIMEOUT};
use clap::Parser;
use hdrhistogram::Histogram;
use ipc_types::{service, InputObstacle, ObstacleInput, ObstacleKind};
use std::collections::HashMap;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use transport::clock::now_ns;
use transport::validate::as_bytes;
use transport::{ports, RunDomain};
use zenoh::Wait;

#[derive(Parser)]
#[command(about = "Measure remote publish -> obstacle in the controller's set, bridged and direct")]
struct Args {
    /// How long to send markers for.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Markers per second on each path.
    #[arg(long, default_value_t = 20.0)]
    rate: f64,
    /// Write the figures as JSON here too.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// A marker: obstacle `id` at x = base + i mm, far below the arm.
struct MarkerPath {
    id: u32,
    base_x: f64,
    y: f64,
    sent: Vec<u64>,
    /// Per marker: (set published seen, set's seq).
    seen: Vec<Option<(u64, u64)>>,
}

impl MarkerPath {
    fn marker(&self, i: usize) -> InputObstacle {
        InputObstacle {
            id: self.id,
            kind: ObstacleKind::Disk.wire(),
            position: [self.base_x + i as f64 * 1e-3, self.y, 0.0],
            radius: 0.05,
            soi: 0.1,
            lifetime_s: 1.0,
            ..Default::default()
        }
    }

    /// The marker an obstacle of a set is, if it is one of this path's.
    fn index_of(&self, x: f64) -> Option<usize> {
        let i = ((x - self.base_x) * 1e3).round();
        (i >= 0.0 && (i as usize) < self.sent.len() && self.marker(i as usize).position[0] == x)
            .then_some(i as usize)
    }
}

struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn beside(name: &str) -> Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let p = exe.parent().context("this executable's directory")?.join(name);
    if !p.exists() {
        bail!("{} is missing: cargo build --release && cargo build --release -p bridge", p.display());
    }
    Ok(p)
}

fn summary(h: &Histogram<u64>) -> serde_json::Value {
    let us = |q: f64| h.value_at_quantile(q) as f64 / 1e3;
    serde_json::json!({ "count": h.len(), "p50": us(0.5), "p90": us(0.9), "p99": us(0.99), "max": h.max() as f64 / 1e3 })
}

/// Latencies of one path, ns, over the run.
#[derive(Default)]
struct Measured {
    sent: usize,
    to_set: Vec<u64>,
    to_cycle: Vec<u64>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    if !(args.seconds > 0.0 && args.seconds <= 600.0 && args.rate > 0.0 && args.rate <= 100.0) {
        bail!("--seconds in (0, 600], --rate in (0, 100]");
    }
    let tmp = tempfile_dir()?;
    let mut measured = [Measured::default(), Measured::default()];
    // One run, with the stack's miss tolerance: a host that keeps a core for a few
    // milliseconds is bridged, and a run is never repeated hoping for a calmer moment.
    let seconds = measure(&args, args.seconds, &tmp, &mut measured)?;
    let _ = std::fs::remove_dir_all(&tmp);
    let mut report = serde_json::Map::new();
    println!("{seconds:.1} s measured");
    println!("path     markers  seen   to the set (us) p50 / p99 / max   to its cycle (us) p50 / p99 / max");
    for (name, m) in ["bridged", "direct"].iter().zip(&measured) {
        let (mut to_set, mut to_cycle) = (Histogram::<u64>::new(3)?, Histogram::<u64>::new(3)?);
        for &v in &m.to_set {
            to_set.record(v)?;
        }
        for &v in &m.to_cycle {
            to_cycle.record(v)?;
        }
        let (a, b) = (summary(&to_set), summary(&to_cycle));
        let f = |v: &serde_json::Value, k: &str| v[k].as_f64().unwrap_or(0.0);
        println!(
            "{name:8} {:7}  {:5}  {:>8.0} / {:>6.0} / {:>6.0}            {:>8.0} / {:>6.0} / {:>6.0}",
            m.sent,
            to_set.len(),
            f(&a, "p50"),
            f(&a, "p99"),
            f(&a, "max"),
            f(&b, "p50"),
            f(&b, "p99"),
            f(&b, "max")
        );
        report.insert(
            (*name).into(),
            serde_json::json!({ "markers": m.sent, "to_set_us": a, "to_cycle_us": b }),
        );
    }
    if let Some(out) = &args.out {
        report.insert("measured".into(), serde_json::json!({ "seconds": seconds, "rate_hz": args.rate }));
        std::fs::write(out, serde_json::to_string_pretty(&report)? + "\n")?;
    }
    if seconds < args.seconds * 0.99 {
        // What it measured is reported above, and the supervisor said why the run ended.
        bail!("the run ended after {seconds:.1} s of the {} s asked", args.seconds);
    }
    Ok(())
}

/// A run on the stack with its bridge, started for a measurement: the run's first row is
/// on disk.
struct Started {
    run: String,
    endpoint: String,
    out_dir: PathBuf,
    _bridge: Killed,
    supervisor: Killed,
}

/// Starts the shipped `outside-obstacles`, as long as a measurement of `seconds` needs,
/// with a bridge listening on a free port; returns once the run's first row is written.
fn start_run(seconds: f64, tmp: &std::path::Path) -> Result<Started> {
    // The shipped scenario, as long as the measurement needs.
    let (text, _) = arm_model::scenario::Scenario::resolve_source("outside-obstacles")?;
    let duration = seconds + 4.0;
    let scenario = tmp.join("latency.toml");
    std::fs::write(&scenario, text.replacen("duration_s = 10.0", &format!("duration_s = {duration}"), 1))?;
    let run = RunDomain::new_unique().run_id().to_string();
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let out_dir = tmp.join(format!("run-{run}"));
    let bridge = Killed(
        Command::new(beside("bridge")?)
            .args(["--run", &run, "--listen", &endpoint])
            .stdin(Stdio::null())
            .spawn()?,
    );
    let supervisor = Killed(
        Command::new(beside("supervisor")?)
            .args(["start", scenario.to_str().context("a UTF-8 temp path")?, "--run", &run, "--out"])
            .arg(&out_dir)
            .stdin(Stdio::null())
            .spawn()?,
    );
    let until = Instant::now() + Duration::from_secs(60);
    while std::fs::read_to_string(out_dir.join("trajectory.csv")).map_or(0, |c| c.lines().count()) < 2 {
        if Instant::now() > until {
            bail!("the run did not start within 60 s");
        }
        std::thread::sleep(Duration::from_millis(10));
    }

    Ok(Started { run, endpoint, out_dir, _bridge: bridge, supervisor })
}

/// Adds what `paths` saw to `measured`: each marker's time to its first set and to the
/// cycle of that set (`due`: each state's due time by seq); a marker sent so late
/// before `end` that no set could show it is left out.
fn tally(paths: &[MarkerPath; 2], due: &HashMap<u64, u64>, end: Instant, measured: &mut [Measured; 2]) {
    // A marker sent in the last moments of a run that ended early had no set to be seen in.
    let cut =
        now_ns().saturating_sub(Instant::now().saturating_duration_since(end).as_nanos() as u64 + 50_000_000);
    for (p, m) in paths.iter().zip(measured.iter_mut()) {
        for (&sent, seen) in p.sent.iter().zip(&p.seen) {
            match seen {
                Some((at, seq)) => {
                    m.to_set.push(at.saturating_sub(sent));
                    if let Some(d) = due.get(seq) {
                        m.to_cycle.push(d.saturating_sub(sent));
                    }
                }
                None if sent >= cut => continue,
                None => {}
            }
            m.sent += 1;
        }
    }
}

/// One run, measured for up to `seconds` or until it ends: adds to `measured` and
/// returns the seconds measured.
fn measure(args: &Args, seconds: f64, tmp: &std::path::Path, measured: &mut [Measured; 2]) -> Result<f64> {
    let Started { run, endpoint, out_dir, _bridge, mut supervisor } = start_run(seconds, tmp)?;
    let z = session(&[], &[endpoint])?;
    if !wait_for_peer(&z, CONNECT_TIMEOUT) {
        bail!("the bridge did not answer");
    }
    let remote = z
        .declare_publisher(key(&run, service::OBSTACLE_INPUT.name))
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let domain = RunDomain::join(&run)?;
    let node = domain.node("obstacle-input-latency")?;
    let direct = ports::publisher(&node, &domain, service::OBSTACLE_INPUT)?;
    let sets = ports::subscriber(&node, &domain, service::OBSTACLES)?;
    let states = ports::recorder(&node, &domain, service::JOINT_STATE)?;

    let mut paths = [
        MarkerPath { id: 1, base_x: 10.0, y: -3.0, sent: Vec::new(), seen: Vec::new() },
        MarkerPath { id: 2, base_x: 20.0, y: -4.0, sent: Vec::new(), seen: Vec::new() },
    ];
    let mut due: HashMap<u64, u64> = HashMap::new();
    let gap = Duration::from_secs_f64(0.5 / args.rate);
    let (start, mut end) = (Instant::now(), Instant::now() + Duration::from_secs_f64(seconds));
    let (mut next, mut turn) = (start, 0usize);
    // Both markers stay in the sets (refreshed each turn) so neither expires.
    let mut latest = [paths[0].marker(0), paths[1].marker(0)];
    while Instant::now() < end + Duration::from_millis(500) {
        if supervisor.0.try_wait()?.is_some() {
            // Ended early: what came before it counts.
            end = end.min(Instant::now());
            break;
        }
        if Instant::now() >= next && Instant::now() < end {
            next += gap;
            let p = &mut paths[turn % 2];
            let i = p.sent.len();
            latest[turn % 2] = p.marker(i);
            let mut m = ObstacleInput { count: 2, seq: turn as u64, ..Default::default() };
            m.obstacles[..2].copy_from_slice(&latest);
            m.stamp_ns = now_ns();
            p.sent.push(m.stamp_ns);
            p.seen.push(None);
            if turn % 2 == 0 {
                remote.put(as_bytes(&m)).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
            } else {
                direct.send_copy(m).map_err(|e| anyhow::anyhow!("{e:?}"))?;
            }
            turn += 1;
        }
        while let Some(s) = sets.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            let now = now_ns();
            for o in &s.obstacles[..(s.count as usize).min(s.obstacles.len())] {
                for p in paths.iter_mut() {
                    if let Some(i) = p.index_of(o.position[0]) {
                        p.seen[i].get_or_insert((now, s.seq));
                    }
                }
            }
        }
        while let Some(s) = states.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            due.insert(s.seq, s.due_ns);
        }
        std::thread::sleep(Duration::from_micros(50));
    }
    // The markers stay refreshed until the run ends (it then completes, if it lasts).
    while supervisor.0.try_wait()?.is_none() {
        let mut m = ObstacleInput { count: 2, stamp_ns: now_ns(), ..Default::default() };
        m.obstacles[..2].copy_from_slice(&latest);
        direct.send_copy(m).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = std::fs::remove_dir_all(&out_dir);
    tally(&paths, &due, end, measured);
    Ok((end - start).as_secs_f64())
}

fn tempfile_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("bridge-latency-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
