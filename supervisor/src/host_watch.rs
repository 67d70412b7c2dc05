//! The host, watched while a realtime run goes, from a thread of the supervisor (never
//! the plant's or the controller's): every 10 ms the steal time of the two pinned cores
//! (`/proc/stat`) and each spawned peer's time on a CPU and waiting for one
//! (`/proc/<pid>/schedstat`). A stop for missing torques is then judged on evidence:
//! whether the host took the controller's core while its answer was due, or the
//! controller had the core and did not answer (README, "The miss tolerance").

use recording::host::{CoreShare, CoreWindow, HostEvidence, HostReport, HostWindow, PeerWait, PeerWindow};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;
use transport::clock::now_ns;
use transport::host::{self, CoreTimes, SchedStat};

/// How often the watch samples.
pub const SAMPLE_PERIOD: Duration = Duration::from_millis(10);
/// Samples kept for the evidence of a stop (60 s): a stop is judged at the end of its
/// run, which brakes for at most seconds after it.
const KEPT: usize = 6000;

/// The plant (or driver) and the controller, in this order everywhere below.
pub const PEERS: [&str; 2] = ["plant", "controller"];

/// One reading.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct HostSample {
    pub at_ns: u64,
    /// The pinned cores' cumulative times (default where a core is not known).
    pub cores: [CoreTimes; 2],
    /// Each peer's, where its pid is known and it is alive.
    pub peers: [Option<SchedStat>; 2],
}

/// Windows the supervision loop may leave unread before the watch drops new ones: 10 s.
const WINDOWS_QUEUED: usize = 1000;

/// The watch's readings: the latest [`KEPT`], the first, and the run's worst.
#[derive(Debug, Clone, Default)]
pub struct HostRecord {
    cores: [Option<usize>; 2],
    names: [&'static str; 2],
    started_ns: u64,
    first: Option<HostSample>,
    kept: VecDeque<HostSample>,
    samples: u64,
    worst_steal: [(u64, u64); 2],
}

impl HostRecord {
    /// The window from the previous reading to `s`, for `/host`.
    fn window(&self, prev: &HostSample, s: &HostSample) -> HostWindow {
        let ms = |ns: u64| ns as f64 / 1e6;
        let cores = (0..2)
            .filter_map(|i| {
                let spent = s.cores[i].since(&prev.cores[i]);
                Some(CoreWindow {
                    core: self.cores[i]?,
                    peer: self.names[i].to_string(),
                    steal_ms: ms(spent.steal_ns),
                    busy_ms: ms(spent.busy_ns),
                })
            })
            .collect();
        let peers = (0..2)
            .filter_map(|i| {
                let spent = s.peers[i]?.since(&prev.peers[i]?);
                Some(PeerWindow {
                    peer: self.names[i].to_string(),
                    on_cpu_ms: ms(spent.on_cpu_ns),
                    run_delay_ms: ms(spent.run_delay_ns),
                })
            })
            .collect();
        HostWindow {
            wall_s: s.at_ns.saturating_sub(self.started_ns) as f64 / 1e9,
            window_ms: ms(s.at_ns.saturating_sub(prev.at_ns)),
            cores,
            peers,
        }
    }

    fn new(cores: [Option<usize>; 2], names: [&'static str; 2], started_ns: u64) -> Self {
        HostRecord { cores, names, started_ns, kept: VecDeque::with_capacity(KEPT), ..Default::default() }
    }

    /// Adds a reading (in time order).
    pub fn push(&mut self, s: HostSample) {
        if let Some(prev) = self.kept.back() {
            for (i, worst) in self.worst_steal.iter_mut().enumerate() {
                let steal = s.cores[i].since(&prev.cores[i]).steal_ns;
                if steal > worst.0 {
                    *worst = (steal, s.at_ns);
                }
            }
        }
        if self.first.is_none() {
            self.first = Some(s);
        }
        if self.kept.len() == KEPT {
            self.kept.pop_front();
        }
        self.kept.push_back(s);
        self.samples += 1;
    }

    /// What the host did to peer `peer` (0 plant, 1 controller) from `from_ns` to
    /// `to_ns`: between the last reading at or before `from_ns` and the first at or
    /// after `to_ns` (or the last one taken). `None` without readings around it.
    pub fn evidence(&self, peer: usize, from_ns: u64, to_ns: u64) -> Option<HostEvidence> {
        let before = self.kept.iter().rev().find(|s| s.at_ns <= from_ns)?;
        let after = self.kept.iter().find(|s| s.at_ns >= to_ns).or(self.kept.back())?;
        if after.at_ns <= before.at_ns {
            return None;
        }
        let sched = match (after.peers[peer], before.peers[peer]) {
            (Some(a), Some(b)) => Some(a.since(&b)),
            _ => None,
        };
        Some(HostEvidence {
            core: self.cores[peer],
            window_ns: after.at_ns - before.at_ns,
            steal_ns: self.cores[peer].map_or(0, |_| after.cores[peer].since(&before.cores[peer]).steal_ns),
            steal_resolution_ns: 1_000_000_000 / host::ticks_per_second().max(1),
            run_delay_ns: sched.map(|s| s.run_delay_ns),
            on_cpu_ns: sched.map(|s| s.on_cpu_ns),
        })
    }

    /// summary.json's `host` object.
    pub fn report(&self) -> HostReport {
        let (Some(first), Some(last)) = (self.first, self.kept.back()) else {
            return HostReport { sample_period_ms: SAMPLE_PERIOD.as_secs_f64() * 1e3, ..Default::default() };
        };
        let cores = (0..2)
            .filter_map(|i| {
                let core = self.cores[i]?;
                let spent = last.cores[i].since(&first.cores[i]);
                let (worst, at) = self.worst_steal[i];
                Some(CoreShare {
                    core,
                    peer: self.names[i].to_string(),
                    steal_share: spent.steal_share().unwrap_or(0.0),
                    busy_share: spent.busy_share().unwrap_or(0.0),
                    worst_steal_ms: worst as f64 / 1e6,
                    worst_steal_time_s: (worst > 0).then(|| at.saturating_sub(self.started_ns) as f64 / 1e9),
                })
            })
            .collect();
        let peers = (0..2)
            .filter_map(|i| {
                let spent = last.peers[i]?.since(&first.peers[i]?);
                Some(PeerWait {
                    peer: self.names[i].to_string(),
                    run_delay_ms: spent.run_delay_ns as f64 / 1e6,
                    on_cpu_ms: spent.on_cpu_ns as f64 / 1e6,
                })
            })
            .collect();
        HostReport {
            sample_period_ms: SAMPLE_PERIOD.as_secs_f64() * 1e3,
            samples: self.samples,
            cores,
            peers,
        }
    }
}

/// The watching thread; [`HostWatch::finish`] ends it and hands over its record.
pub struct HostWatch {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<HostRecord>>,
    windows: Receiver<HostWindow>,
}

impl HostWatch {
    /// Watches `cores` (the plant's, the controller's) and the peers of `pids` (the
    /// driver's name first; `None` for one not spawned here) from now on.
    pub fn start(cores: [Option<usize>; 2], names: [&'static str; 2], pids: [Option<u32>; 2]) -> HostWatch {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let (tx, windows) = sync_channel(WINDOWS_QUEUED);
        let thread = std::thread::Builder::new()
            .name("host-watch".into())
            .spawn(move || {
                let mut record = HostRecord::new(cores, names, now_ns());
                while !flag.load(Ordering::Relaxed) {
                    take(&mut record, read_sample(cores, pids), &tx);
                    std::thread::sleep(SAMPLE_PERIOD);
                }
                take(&mut record, read_sample(cores, pids), &tx);
                record
            })
            .ok();
        HostWatch { stop, thread, windows }
    }

    /// Hands every window read since the last call to `each` (for `/host`).
    pub fn drain(&self, mut each: impl FnMut(&HostWindow)) {
        while let Ok(w) = self.windows.try_recv() {
            each(&w);
        }
    }

    /// Stops watching; the record (empty if the thread could not be started).
    pub fn finish(mut self) -> HostRecord {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().and_then(|t| t.join().ok()).unwrap_or_default()
    }
}

impl Drop for HostWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Records `s` and queues its window; a full queue (a stalled reader) drops it.
fn take(record: &mut HostRecord, s: HostSample, tx: &SyncSender<HostWindow>) {
    if let Some(prev) = record.kept.back() {
        let _ = tx.try_send(record.window(prev, &s));
    }
    record.push(s);
}

fn read_sample(cores: [Option<usize>; 2], pids: [Option<u32>; 2]) -> HostSample {
    let all = host::core_times().unwrap_or_default();
    let core = |c: Option<usize>| c.and_then(|c| all.get(c).copied()).unwrap_or_default();
    let peer = |pid: Option<u32>| pid.and_then(|p| host::sched_stat(p).ok());
    HostSample {
        at_ns: now_ns(),
        cores: [core(cores[0]), core(cores[1])],
        peers: [peer(pids[0]), peer(pids[1])],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn sample(at_ms: u64, steal_ms: u64, on_cpu_ms: u64, run_delay_ms: u64) -> HostSample {
        let core = CoreTimes { busy_ns: 0, idle_ns: at_ms * MS, steal_ns: steal_ms * MS };
        let sched = SchedStat { on_cpu_ns: on_cpu_ms * MS, run_delay_ns: run_delay_ms * MS, slices: 0 };
        HostSample { at_ns: at_ms * MS, cores: [core, core], peers: [Some(sched), Some(sched)] }
    }

    fn record(samples: &[HostSample]) -> HostRecord {
        let mut r = HostRecord::new([Some(0), Some(1)], PEERS, 0);
        for s in samples {
            r.push(*s);
        }
        r
    }

    #[test]
    fn the_evidence_of_a_gap_is_read_between_the_samples_around_it() {
        // 20 ms of steal between 20 and 40 ms; the controller ran 1 ms of it.
        let r = record(&[sample(0, 0, 0, 0), sample(10, 0, 1, 0), sample(20, 0, 2, 0), sample(40, 20, 3, 0)]);
        let e = r.evidence(1, 25 * MS, 35 * MS).unwrap();
        assert_eq!((e.core, e.window_ns, e.steal_ns), (Some(1), 20 * MS, 20 * MS));
        assert_eq!((e.on_cpu_ns, e.run_delay_ns), (Some(MS), Some(0)));
        assert!(e.kept_off(10 * MS) && !e.was_running(10 * MS));
        // One tick of steal in a 10 ms gap may be the tick's rounding: no one is blamed.
        let tick = HostEvidence { steal_ns: e.steal_resolution_ns, ..e };
        assert!(!tick.kept_off(10 * MS));
        // Nothing before the gap: no evidence.
        assert_eq!(record(&[sample(30, 0, 0, 0)]).evidence(1, 10 * MS, 20 * MS), None);
    }

    #[test]
    fn a_peer_that_ran_through_the_gap_was_not_kept_off() {
        let r = record(&[sample(0, 0, 0, 0), sample(30, 0, 29, 0)]);
        let e = r.evidence(1, 5 * MS, 25 * MS).unwrap();
        assert!(e.was_running(20 * MS) && !e.kept_off(20 * MS));
        // Another task of this machine held the core: the run queue says so.
        let r = record(&[sample(0, 0, 0, 0), sample(30, 0, 1, 25)]);
        assert!(r.evidence(1, 5 * MS, 25 * MS).unwrap().kept_off(20 * MS));
    }

    #[test]
    fn the_report_gives_each_cores_steal_share_and_its_worst_sample() {
        let r = record(&[sample(0, 0, 0, 0), sample(10, 0, 1, 0), sample(20, 5, 2, 1)]);
        let rep = r.report();
        assert_eq!(rep.samples, 3);
        assert_eq!(rep.cores.len(), 2);
        assert!((rep.cores[1].steal_share - 5.0 / 25.0).abs() < 1e-12, "{:?}", rep.cores[1]);
        assert_eq!(rep.cores[1].worst_steal_ms, 5.0);
        assert_eq!(rep.cores[1].worst_steal_time_s, Some(0.02));
        assert_eq!(rep.peers[1].run_delay_ms, 1.0);
        assert_eq!(HostRecord::default().report().samples, 0);
    }

    #[test]
    fn the_watch_reads_this_machine() {
        let me = std::process::id();
        let w = HostWatch::start([Some(0), None], PEERS, [Some(me), None]);
        std::thread::sleep(3 * SAMPLE_PERIOD);
        let r = w.finish();
        assert!(r.samples >= 2, "{} samples", r.samples);
        let rep = r.report();
        assert_eq!(rep.cores.iter().map(|c| c.core).collect::<Vec<_>>(), vec![0]);
        assert_eq!(rep.peers.len(), 1, "only the peer whose pid is known");
    }

    #[test]
    fn a_window_is_the_difference_of_two_readings() {
        let r = record(&[]);
        let w = r.window(&sample(10, 0, 1, 0), &sample(20, 10, 3, 2));
        assert_eq!((w.wall_s, w.window_ms), (0.02, 10.0));
        assert_eq!((w.cores[1].core, w.cores[1].steal_ms), (1, 10.0));
        assert_eq!((w.peers[1].on_cpu_ms, w.peers[1].run_delay_ms), (2.0, 2.0));
        let watch = HostWatch::start([Some(0), Some(1)], PEERS, [None, None]);
        std::thread::sleep(3 * SAMPLE_PERIOD);
        let mut windows = 0;
        watch.drain(|w| windows += usize::from(w.cores.len() == 2 && w.peers.is_empty()));
        assert!(windows >= 1, "{windows} windows");
        watch.finish();
    }
}
