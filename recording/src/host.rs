//! What a realtime run's watch of the host saw, as the record keeps it: each 10 ms
//! window (`run.mcap`'s `/host`), the run's shares (`summary.json`'s `host` object) and
//! the evidence a stop for missing torques is judged on. The supervisor's watching
//! thread (`supervisor/src/host_watch.rs`) produces them.

use serde::{Deserialize, Serialize};

/// What the host did to one peer over a stretch of a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostEvidence {
    /// The peer's pinned core.
    pub core: Option<usize>,
    /// The stretch the samples cover (at least the one asked about), ns.
    pub window_ns: u64,
    /// Steal time of the peer's core over it (the host ran something else on it), ns,
    /// in whole ticks of /proc/stat.
    pub steal_ns: u64,
    /// A tick of /proc/stat (10 ms): a steal figure may be a tick more than was taken.
    pub steal_resolution_ns: u64,
    /// The peer's time runnable but waiting for its core (another task of this machine
    /// had it), ns; `None` where the pid is not known.
    pub run_delay_ns: Option<u64>,
    /// The peer's time on its core, ns.
    pub on_cpu_ns: Option<u64>,
}

impl HostEvidence {
    /// Whether the host (steal) or another task of this machine (run queue) surely took
    /// at least half of `gap_ns` from the peer: steal counts a tick less than it reads,
    /// so one tick that happens to fall in the gap blames no one.
    pub fn kept_off(&self, gap_ns: u64) -> bool {
        self.steal_ns.saturating_sub(self.steal_resolution_ns) + self.run_delay_ns.unwrap_or(0) >= gap_ns / 2
    }

    /// Whether the peer was on its core for at least half of `gap_ns`.
    pub fn was_running(&self, gap_ns: u64) -> bool {
        self.on_cpu_ns.is_some_and(|on| on >= gap_ns / 2)
    }
}

/// The host's share of each pinned core over the run, in summary.json's `host` object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoreShare {
    pub core: usize,
    /// Who was pinned there: `plant` (or `driver`) or `controller`.
    pub peer: String,
    pub steal_share: f64,
    pub busy_share: f64,
    /// The most steal in one 10 ms sample, ms, and when (s after the start).
    pub worst_steal_ms: f64,
    pub worst_steal_time_s: Option<f64>,
}

/// One peer's time kept waiting for its core over the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeerWait {
    pub peer: String,
    /// Time runnable but off its core (this machine's other tasks), ms over the run.
    pub run_delay_ms: f64,
    /// CPU time over the run, ms.
    pub on_cpu_ms: f64,
}

/// One sample window of the watch, as `run.mcap`'s `/host` channel records it: steal and
/// busy time of each pinned core and each peer's time on its core and in the run
/// queue, ms, over the window that ended `wall_s` after the watch started.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HostWindow {
    pub wall_s: f64,
    pub window_ms: f64,
    pub cores: Vec<CoreWindow>,
    pub peers: Vec<PeerWindow>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoreWindow {
    pub core: usize,
    pub peer: String,
    pub steal_ms: f64,
    pub busy_ms: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PeerWindow {
    pub peer: String,
    pub on_cpu_ms: f64,
    pub run_delay_ms: f64,
}

/// What summary.json's `host` object holds of the watch.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct HostReport {
    pub sample_period_ms: f64,
    pub samples: u64,
    pub cores: Vec<CoreShare>,
    pub peers: Vec<PeerWait>,
}
