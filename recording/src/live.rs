//! `--live [ADDR]`: the run's channels ([`crate::channels`]), served over the Foxglove
//! WebSocket protocol while the run goes, by the Foxglove SDK's server
//! (docs/architecture.md, "Records, replay, live view").
//!
//! The supervisor never waits for a viewer: it offers each cycle to a bounded queue
//! ([`LIVE_QUEUE`]) and goes on; when the queue is full the cycle is dropped and
//! counted. A thread of its own takes the cycles off the queue, encodes them with the
//! same [`Encoder`] as `run.mcap`, and hands them to the server, which keeps a bounded
//! backlog per client ([`CLIENT_BACKLOG`]; the SDK drops a slow client's oldest).

use crate::channels::{Cycle, Encoder, Level, Topic};
use crate::input::AppliedInput;
use arm_model::scenario::Scenario;
use arm_model::spatial_scenario::SpatialScenario;
use foxglove::{Context, PartialMetadata, RawChannel, WebSocketServer, WebSocketServerHandle};
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Where `--live` serves when given no address: the Foxglove app's default.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Cycles that may wait for the live thread: four seconds of a realtime run.
pub const LIVE_QUEUE: usize = 4096;
/// Messages the server keeps per client before it drops that client's oldest.
pub const CLIENT_BACKLOG: usize = 8192;
/// The desired path is sent again this often, for viewers that connect late.
const PATH_EVERY: Duration = Duration::from_secs(1);

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("live view: cannot serve on {addr}: {message}")]
    Serve { addr: SocketAddr, message: String },
    #[error("live view: cannot declare channel {topic}: {message}")]
    Channel { topic: &'static str, message: String },
    #[error("live view: cannot start its thread: {0}")]
    Thread(std::io::Error),
}

// A cycle goes by value: the bounded channel's slots are allocated once, so an offer
// allocates nothing.
#[allow(clippy::large_enum_variant)]
enum Event {
    Cycle(Cycle),
    Command {
        t_s: f64,
        level: Level,
        text: String,
    },
    Summary {
        t_s: f64,
        outcome: String,
        json: String,
    },
    Input {
        t_s: f64,
        input: Box<AppliedInput>,
    },
    /// The live view is finishing: what came before is sent, nothing after.
    End,
}

/// What the recorder holds: offers never block.
#[derive(Clone)]
pub struct LiveFeed {
    to: SyncSender<Event>,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for LiveFeed {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LiveFeed").field("dropped", &self.dropped).finish_non_exhaustive()
    }
}

impl LiveFeed {
    fn offer(&self, e: Event) {
        if let Err(TrySendError::Full(_)) = self.to.try_send(e) {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    pub fn cycle(&self, c: &Cycle) {
        self.offer(Event::Cycle(*c));
    }

    pub fn command(&self, t_s: f64, level: Level, text: &str) {
        self.offer(Event::Command { t_s, level, text: text.into() });
    }

    pub fn input(&self, t_s: f64, input: &AppliedInput) {
        self.offer(Event::Input { t_s, input: Box::new(input.clone()) });
    }

    pub fn summary(&self, t_s: f64, outcome: &str, json: &str) {
        self.offer(Event::Summary { t_s, outcome: outcome.into(), json: json.into() });
    }
}

/// What the live view did, for the run's notes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LiveReport {
    pub addr: SocketAddr,
    /// Cycles and events the supervisor offered that the full queue turned away.
    pub dropped: u64,
    /// Messages handed to the server.
    pub sent: u64,
}

pub struct LiveServer {
    /// The channels and the server hang off it: dropped, they would be orphans.
    _context: Arc<Context>,
    server: Option<WebSocketServerHandle>,
    feed: Option<LiveFeed>,
    thread: Option<std::thread::JoinHandle<u64>>,
    dropped: Arc<AtomicU64>,
    addr: SocketAddr,
}

impl LiveServer {
    /// Serves on `addr` (port 0: any free port, see [`LiveServer::addr`]).
    pub fn start(addr: SocketAddr, scenario: &Scenario) -> Result<LiveServer, LiveError> {
        LiveServer::with_encoder(addr, &scenario.name, Encoder::new(scenario))
    }

    /// Serves a spatial arm's run (docs/architecture.md, "Spatial arms"): its scene in 3-D.
    pub fn start_spatial(addr: SocketAddr, scenario: &SpatialScenario) -> Result<LiveServer, LiveError> {
        LiveServer::with_encoder(addr, &scenario.name, Encoder::spatial(scenario))
    }

    fn with_encoder(addr: SocketAddr, name: &str, encoder: Encoder) -> Result<LiveServer, LiveError> {
        let ctx = Context::new();
        let mut channels = Vec::with_capacity(Topic::ALL.len());
        for topic in Topic::ALL {
            let channel = ctx
                .channel_builder(topic.name())
                .message_encoding(topic.message_encoding())
                .schema(topic.schema())
                .build_raw()
                .map_err(|e| LiveError::Channel { topic: topic.name(), message: e.to_string() })?;
            channels.push(channel);
        }
        let server = WebSocketServer::new()
            .name(format!("ccs supervisor: {name}"))
            .bind(addr.ip().to_string(), addr.port())
            .message_backlog_size(CLIENT_BACKLOG)
            .context(&ctx)
            .start_blocking()
            .map_err(|e| LiveError::Serve { addr, message: e.to_string() })?;
        let bound = SocketAddr::new(addr.ip(), server.port());
        let (to, from) = sync_channel(LIVE_QUEUE);
        let thread = std::thread::Builder::new()
            .name("live".into())
            .spawn(move || serve(from, encoder, channels))
            .map_err(LiveError::Thread)?;
        let dropped = Arc::new(AtomicU64::new(0));
        Ok(LiveServer {
            _context: ctx,
            server: Some(server),
            feed: Some(LiveFeed { to, dropped: dropped.clone() }),
            thread: Some(thread),
            dropped,
            addr: bound,
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The feed a recorder offers its cycles to.
    pub fn feed(&self) -> Option<LiveFeed> {
        self.feed.clone()
    }

    /// Sends what is queued, then stops serving. A feed still held somewhere is turned
    /// away from then on, not waited for.
    pub fn finish(mut self) -> LiveReport {
        if let Some(feed) = self.feed.take() {
            // Blocks only while the live thread drains the queue ahead of it.
            let _ = feed.to.send(Event::End);
        }
        let sent = self.thread.take().and_then(|t| t.join().ok()).unwrap_or(0);
        // Let the clients' backlogs go out before the connections close.
        std::thread::sleep(Duration::from_millis(200));
        if let Some(s) = self.server.take() {
            s.stop().wait_blocking();
        }
        LiveReport { addr: self.addr, dropped: self.dropped.load(Ordering::Relaxed), sent }
    }
}

/// The live thread: until every feed is gone, encodes what arrives and logs it.
fn serve(from: Receiver<Event>, mut encoder: Encoder, channels: Vec<Arc<RawChannel>>) -> u64 {
    let mut sent = 0u64;
    let mut log = |topic: Topic, ns: u64, bytes: &[u8]| {
        channels[topic.index()].log_with_meta(bytes, PartialMetadata::with_log_time(ns));
        sent += 1;
    };
    let mut path_sent = None::<Instant>;
    for e in from {
        if matches!(e, Event::End) {
            break;
        }
        if path_sent.is_none_or(|at| at.elapsed() >= PATH_EVERY) {
            encoder.start(&mut log);
            path_sent = Some(Instant::now());
        }
        match e {
            Event::Cycle(c) => encoder.cycle(&c, &mut log),
            Event::Command { t_s, level, text } => encoder.command(t_s, level, &text, &mut log),
            Event::Summary { t_s, outcome, json } => encoder.end(t_s, &outcome, &json, &mut log),
            Event::Input { t_s, input } => encoder.input(t_s, &input, &mut log),
            Event::End => {}
        }
    }
    sent
}
