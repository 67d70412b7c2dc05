//! `remote-monitor --run RUN --connect ENDPOINT [--summaries N] [--timeout S]`: the remote
//! end of a bridged run's output. Prints each summary it receives (JSON, one per line, on
//! stdout) and, at the end, how many joint states, statuses and commands came; leaves
//! after `--summaries` summaries (default 1), or fails after `--timeout` (default 120 s).
//! `--run '*'` watches every run the bridges it reaches carry.

use anyhow::{bail, Result};
use bridge::{key, session, wait_for_peer, CONNECT_TIMEOUT, DEFAULT_ENDPOINT};
use clap::Parser;
use ipc_types::{service, JointState};
use std::io::Write;
use std::time::{Duration, Instant};
use transport::validate::from_bytes;
use zenoh::Wait;

/// Messages the monitor holds between two looks.
const QUEUE: usize = 1 << 16;

#[derive(Parser)]
#[command(
    about = "Watch a bridged run from another machine: its summaries, joint states, statuses and commands"
)]
struct Args {
    #[arg(long)]
    run: String,
    #[arg(long, default_value = DEFAULT_ENDPOINT)]
    connect: Vec<String>,
    #[arg(long, default_value_t = 1)]
    summaries: u64,
    #[arg(long, default_value_t = 120.0)]
    timeout: f64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    let z = session(&[], &args.connect)?;
    if !wait_for_peer(&z, CONNECT_TIMEOUT) {
        bail!("no bridge reached at {} within {CONNECT_TIMEOUT:?}", args.connect.join(", "));
    }
    let zerr = |e: zenoh::Error| anyhow::anyhow!("zenoh: {e}");
    // Deep enough for a monitor starved of CPU for seconds (1 kHz of joint states): a full
    // queue would hold up Zenoh, and the bridge drops what cannot go.
    let everything = z
        .declare_subscriber(format!("ccs/{}/**", args.run))
        .with(zenoh::handlers::FifoChannel::new(QUEUE))
        .wait()
        .map_err(zerr)?;
    let until = Instant::now() + Duration::from_secs_f64(args.timeout);
    let (mut summaries, mut states, mut statuses, mut commands, mut last_seq) =
        (0u64, 0u64, 0u64, 0u64, None);
    // Zenoh tells the bridge of this subscriber a moment after it is declared.
    std::thread::sleep(Duration::from_millis(200));
    eprintln!("remote-monitor: watching {}", key(&args.run, "**"));
    while summaries < args.summaries {
        let left = until.saturating_duration_since(Instant::now());
        if left.is_zero() {
            bail!(
                "{summaries} of {} summaries within {} s ({states} joint states)",
                args.summaries,
                args.timeout
            );
        }
        let Ok(Some(sample)) = everything.recv_timeout(left.min(Duration::from_millis(100))) else {
            continue;
        };
        let bytes = sample.payload().to_bytes();
        let topic = sample.key_expr().as_str().rsplit('/').next().unwrap_or_default();
        if topic == service::SUMMARY.name {
            summaries += 1;
            let mut out = std::io::stdout();
            let _ = writeln!(out, "{}", String::from_utf8_lossy(&bytes));
            let _ = out.flush();
        } else if topic == service::JOINT_STATE.name && bytes.len() == core::mem::size_of::<JointState>() {
            states += 1;
            last_seq = Some(from_bytes::<JointState>(&bytes).seq);
        } else if topic == service::CONTROLLER_STATUS.name {
            statuses += 1;
        } else if topic == service::COMMAND.name {
            commands += 1;
        }
    }
    eprintln!(
        "remote-monitor: {summaries} summaries, {states} joint states (last seq {}), {statuses} statuses, {commands} commands",
        last_seq.map_or("none".into(), |s| s.to_string())
    );
    Ok(())
}
