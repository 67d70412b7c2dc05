//! `bridge --run RUN [--listen ENDPOINT]... [--connect ENDPOINT]...`: one run's link to
//! other machines over Zenoh. In: obstacle inputs that remote processes put on
//! `ccs/<run>/obstacle_input`, restamped on arrival (a remote clock is not this
//! machine's) and published on the run's iceoryx2 obstacle input, where the supervisor
//! checks them like any other. Out: every joint state, controller status and command of
//! the run, as their wire bytes, and its summary as JSON. It leaves once the summary
//! is out.
//!
//! The 1 kHz loop never waits for it: the bridge is one more subscriber of topics whose
//! publishers overwrite what a slow subscriber has not read (safe overflow), and it puts
//! the per-cycle messages with Zenoh's drop-on-congestion, so a slow network costs
//! messages to the remote monitor, never a cycle.

use anyhow::{bail, Context, Result};
use bridge::{carried, key, session, DEFAULT_ENDPOINT};
use clap::Parser;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{service, ControllerStatus, JointState, ObstacleInput, RunCommand, RunSummary};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use transport::clock::now_ns;
use transport::validate::{as_bytes, from_bytes};
use transport::{ports, RunDomain};
use zenoh::handlers::RingChannelHandler;
use zenoh::qos::CongestionControl;
use zenoh::sample::Sample;
use zenoh::Wait;

/// The node's name: an obstacle-input node never holds a run (`transport::domain`).
const NODE: &str = "obstacle-input-bridge";
/// How often the bridge looks at both sides.
const POLL: Duration = Duration::from_micros(500);
/// Remote inputs held between two looks; more, and the oldest go.
const INBOUND_DEPTH: usize = 64;
/// After the summary, time for Zenoh to deliver it before the session closes.
const LINGER: Duration = Duration::from_millis(300);
/// How often the bridge looks whether its run's supervisor is still there.
const LIVENESS_EVERY: Duration = Duration::from_millis(20);

#[derive(Parser)]
#[command(about = "Carry a run's obstacle input in and its state, status and summary out, over Zenoh")]
struct Args {
    /// The run id (12 hex digits) the supervisor was started with (`supervisor start ... --run`).
    #[arg(long)]
    run: String,
    /// Zenoh endpoints to listen on (default tcp/127.0.0.1:7447; tcp/0.0.0.0:7447 for
    /// other machines).
    #[arg(long)]
    listen: Vec<String>,
    /// Zenoh endpoints to connect to (a router, or a remote peer that listens).
    #[arg(long)]
    connect: Vec<String>,
}

/// What went through, said at the end.
#[derive(Debug, Default)]
struct Counts {
    inputs: u64,
    refused: u64,
    states: u64,
    statuses: u64,
    commands: u64,
}

type Ipc = ipc::Service;

/// The bridge's ports on the run's iceoryx2 services.
struct RunSide {
    states: Subscriber<Ipc, JointState, ()>,
    statuses: Subscriber<Ipc, ControllerStatus, ()>,
    commands: Subscriber<Ipc, RunCommand, ()>,
    summaries: Subscriber<Ipc, RunSummary, ()>,
    input_out: Publisher<Ipc, ObstacleInput, ()>,
}

impl RunSide {
    fn open(node: &Node<Ipc>, domain: &RunDomain) -> Result<RunSide> {
        Ok(RunSide {
            // As deep as the supervisor's: a bridge starved of CPU for a few seconds (the
            // plant and controller may hold both cores) still forwards every state.
            states: ports::recorder(node, domain, service::JOINT_STATE)?,
            statuses: ports::recorder(node, domain, service::CONTROLLER_STATUS)?,
            commands: ports::subscriber(node, domain, service::COMMAND)?,
            summaries: ports::subscriber(node, domain, service::SUMMARY)?,
            input_out: ports::publisher(node, domain, service::OBSTACLE_INPUT)?,
        })
    }
}

/// The bridge's keys on Zenoh: the remote inputs in, the run's samples and summary out.
struct RemoteSide {
    inbound: zenoh::pubsub::Subscriber<RingChannelHandler<Sample>>,
    state_out: zenoh::pubsub::Publisher<'static>,
    status_out: zenoh::pubsub::Publisher<'static>,
    command_out: zenoh::pubsub::Publisher<'static>,
    summary_out: zenoh::pubsub::Publisher<'static>,
}

fn zerr(e: zenoh::Error) -> anyhow::Error {
    anyhow::anyhow!("zenoh: {e}")
}

impl RemoteSide {
    fn open(z: &zenoh::Session, run: &str) -> Result<RemoteSide> {
        let inbound = z
            .declare_subscriber(key(run, carried::IN[0]))
            .with(zenoh::handlers::RingChannel::new(INBOUND_DEPTH))
            .wait()
            .map_err(zerr)?;
        let per_cycle = |name: &str| {
            z.declare_publisher(key(run, name))
                .congestion_control(CongestionControl::Drop)
                .wait()
                .map_err(zerr)
        };
        Ok(RemoteSide {
            inbound,
            state_out: per_cycle(service::JOINT_STATE.name)?,
            status_out: per_cycle(service::CONTROLLER_STATUS.name)?,
            command_out: per_cycle(service::COMMAND.name)?,
            summary_out: z
                .declare_publisher(key(run, service::SUMMARY.name))
                .congestion_control(CongestionControl::Block)
                .encoding(zenoh::bytes::Encoding::APPLICATION_JSON)
                .wait()
                .map_err(zerr)?,
        })
    }
}

/// Remote -> run: each input restamped on arrival. The content is the supervisor's to
/// judge; its size is ours.
fn carry_in(remote: &RemoteSide, run: &RunSide, n: &mut Counts) -> Result<()> {
    while let Ok(Some(sample)) = remote.inbound.try_recv() {
        let bytes = sample.payload().to_bytes();
        if bytes.len() != core::mem::size_of::<ObstacleInput>() {
            n.refused += 1;
            if n.refused == 1 {
                eprintln!(
                    "bridge: refused a {}-byte message on {}: a ccs::v2::ObstacleInput has {} bytes",
                    bytes.len(),
                    sample.key_expr(),
                    core::mem::size_of::<ObstacleInput>()
                );
            }
            continue;
        }
        let mut input: ObstacleInput = from_bytes(&bytes);
        input.stamp_ns = now_ns();
        run.input_out.send_copy(input).map_err(|e| anyhow::anyhow!("publishing obstacle input: {e:?}"))?;
        n.inputs += 1;
    }
    Ok(())
}

/// Run -> remote; whether the summary went out. A put that fails (no route yet) loses
/// that message only. The summary is taken first and sent last: what the supervisor
/// published before it (the stop command) is then in its queue already and goes out
/// ahead of it, so a remote end that leaves on the summary has seen the whole run.
fn carry_out(run: &RunSide, remote: &RemoteSide, n: &mut Counts) -> Result<bool> {
    let mut summary = None;
    while let Some(s) = run.summaries.receive().map_err(|e| anyhow::anyhow!("reading the summary: {e:?}"))? {
        match s.text() {
            Some(json) => summary = Some(json.to_string()),
            None => eprintln!("bridge: a summary sample that is not UTF-8 of its length: not forwarded"),
        }
    }
    while let Some(s) = run.states.receive().map_err(|e| anyhow::anyhow!("reading joint state: {e:?}"))? {
        let _ = remote.state_out.put(as_bytes(&*s)).wait();
        n.states += 1;
    }
    while let Some(s) =
        run.statuses.receive().map_err(|e| anyhow::anyhow!("reading controller status: {e:?}"))?
    {
        let _ = remote.status_out.put(as_bytes(&*s)).wait();
        n.statuses += 1;
    }
    while let Some(c) = run.commands.receive().map_err(|e| anyhow::anyhow!("reading commands: {e:?}"))? {
        let _ = remote.command_out.put(as_bytes(&*c)).wait();
        n.commands += 1;
    }
    let Some(json) = summary else { return Ok(false) };
    remote.summary_out.put(json).wait().map_err(zerr)?;
    Ok(true)
}

fn main() -> Result<()> {
    let args = Args::parse();
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .context("installing the signal handler")?;

    let domain = RunDomain::join(&args.run)?;
    let node = domain.node(NODE)?;
    let run = RunSide::open(&node, &domain)?;
    let listen = if args.listen.is_empty() && args.connect.is_empty() {
        vec![DEFAULT_ENDPOINT.to_string()]
    } else {
        args.listen.clone()
    };
    let z = session(&listen, &args.connect)?;
    let remote = RemoteSide::open(&z, &args.run)?;
    eprintln!(
        "bridge: run {} on zenoh (listening on {}; connecting to {}): in {}, out {}",
        args.run,
        if listen.is_empty() { "nothing".into() } else { listen.join(", ") },
        if args.connect.is_empty() { "nothing".into() } else { args.connect.join(", ") },
        key(&args.run, carried::IN[0]),
        carried::OUT.iter().map(|s| key(&args.run, s)).collect::<Vec<_>>().join(", ")
    );

    let mut n = Counts::default();
    let mut summary_sent = false;
    // A bridge that missed the summary (stopped, starved) still ends with its run: once
    // the run's supervisor, seen before (or its states), is gone.
    let (mut supervisor_seen, mut supervisor_gone) = (false, false);
    let mut next_look = std::time::Instant::now();
    // One more pass after the summary: what the run published just before it goes too.
    let mut last_pass = false;
    while !stop.load(Ordering::Relaxed) && !last_pass {
        last_pass = summary_sent || supervisor_gone;
        if std::time::Instant::now() >= next_look {
            next_look += LIVENESS_EVERY;
            let up = domain.live_nodes().iter().any(|n| n.name == "supervisor");
            // Seen up, or its run's states came: the run was on, and is over.
            supervisor_gone = (supervisor_seen || n.states > 0) && !up;
            supervisor_seen |= up;
        }
        carry_in(&remote, &run, &mut n)?;
        summary_sent |= carry_out(&run, &remote, &mut n)?;
        std::thread::sleep(POLL);
    }
    if summary_sent {
        std::thread::sleep(LINGER);
    }
    eprintln!(
        "bridge: {} obstacle inputs in ({} refused), {} joint states, {} statuses, {} commands out{}",
        n.inputs,
        n.refused,
        n.states,
        n.statuses,
        n.commands,
        if summary_sent { ", and the summary" } else { "" }
    );
    drop(run);
    drop(node);
    domain.remove_leftovers();
    if !summary_sent && !stop.load(Ordering::Relaxed) {
        bail!("run {}'s supervisor is gone and no summary reached the bridge", args.run);
    }
    Ok(())
}
