//! `supervisor doctor`: what this machine gives a 1 ms loop right now, measured in a few
//! seconds without a scenario. On each of the two cores a realtime run pins to, a thread
//! at the plant's settings runs an empty loop on absolute 1 ms deadlines (as the floors
//! of README "Latency" do) and records how late it woke and its longest stall; beside it
//! come the host's steal, busy share, RT throttling, idle and frequency policy and the
//! other processes that took CPU. [`Probe::verdict`] turns the figures into one sentence
//! and what to do.

use ipc_types::rt_granted;
use std::sync::mpsc;
use std::time::Duration;
use transport::clock::{now_ns, sleep_until_ns};
use transport::host::{self, BusyProcess, CoreTimes, HostError, RtThrottling};
use transport::rt::{self, CoreLock, RtRequest};

pub use ipc_types::contract::{DEFAULT_MAX_MISSED, PERIOD_NS};
/// The plant's and the controller's cores in a realtime run.
pub const DEFAULT_CORES: [usize; 2] = [0, 1];
/// The plant's priority: the probe should be treated as the plant would be.
pub const FIFO_PRIORITY: i32 = 80;
/// Steal above this share of a core makes a noisy host: the hypervisor is running
/// others on our vCPUs often enough to stall a 1 ms loop now and then.
pub const NOISY_STEAL: f64 = 0.05;

#[derive(Debug, thiserror::Error)]
pub enum DoctorError {
    #[error("a probe needs at least one 1 ms cycle; got {0:?}")]
    TooShort(Duration),
    #[error("core {core} is not online here ({online} cores in /proc/stat)")]
    NoSuchCore { core: usize, online: usize },
    #[error("taking the realtime lock {path}: {source}")]
    Lock { path: String, source: std::io::Error },
    #[error(transparent)]
    Host(#[from] HostError),
    #[error("starting the probe thread for core {core}: {source}")]
    Spawn { core: usize, source: std::io::Error },
    #[error("the probe thread on core {0} ended without its figures")]
    Thread(usize),
}

/// What one core gave the empty loop.
#[derive(Debug, Clone, PartialEq)]
pub struct CoreProbe {
    pub core: usize,
    /// [`rt_granted`] bits the probe thread got.
    pub granted: u32,
    pub cycles: u64,
    pub wake_p50_ns: u64,
    pub wake_p99_ns: u64,
    pub wake_max_ns: u64,
    /// Cycles woken more than a period late.
    pub late_cycles: u64,
    /// The most consecutive cycles woken more than a period late.
    pub longest_late_streak: u64,
    /// The longest wall time between two consecutive wakes (a period when all is well).
    pub longest_gap_ns: u64,
    /// The core's busy, idle and steal time over the window.
    pub times: CoreTimes,
    /// Time the probe thread was runnable but waiting for the CPU (the guest's own run
    /// queue; `None` where schedstat cannot be read).
    pub run_delay_ns: Option<u64>,
    pub cpufreq_governor: Option<String>,
}

impl CoreProbe {
    /// Cycles in a row the loop lost in its worst stall: the longer of the streak of
    /// late wakes and the whole periods missing from the longest gap between wakes.
    pub fn longest_stall_cycles(&self) -> u64 {
        self.longest_late_streak.max((self.longest_gap_ns / PERIOD_NS).saturating_sub(1))
    }
}

/// The figures of one probe.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// Wall time measured.
    pub window: Duration,
    pub max_missed: u32,
    pub fifo_priority: i32,
    pub cores: Vec<CoreProbe>,
    pub rt_throttling: Option<RtThrottling>,
    pub cpuidle_driver: Option<String>,
    pub cpuidle_governor: Option<String>,
    pub guest_halt_poll_ns: Option<u64>,
    /// Other processes over [`host::BUSY_SHARE`] of a core in the window.
    pub busy: Vec<BusyProcess>,
}

/// What the figures mean for a realtime run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Verdict {
    pub likely: bool,
    /// "holds a 1 ms cycle with N missed cycles tolerated: likely|unlikely, because ...".
    pub sentence: String,
    pub advice: Vec<String>,
}

/// Takes the machine-wide [`CoreLock`] and probes `cores` for `duration`.
pub fn probe(duration: Duration, cores: [usize; 2], max_missed: u32) -> Result<Probe, DoctorError> {
    let lock = CoreLock::acquire()
        .map_err(|source| DoctorError::Lock { path: CoreLock::path().display().to_string(), source })?;
    probe_holding(&lock, duration, cores, max_missed)
}

/// [`probe`] for a caller that already holds the [`CoreLock`] (a realtime run about to
/// start, which keeps it so nothing slips in between; taking it again would wait on
/// itself).
pub fn probe_holding(
    _held: &CoreLock,
    duration: Duration,
    cores: [usize; 2],
    max_missed: u32,
) -> Result<Probe, DoctorError> {
    let cycles = u64::try_from(duration.as_nanos() / u128::from(PERIOD_NS)).unwrap_or(u64::MAX);
    if cycles == 0 {
        return Err(DoctorError::TooShort(duration));
    }
    check_online(cores)?;
    // mlockall lasts for the process: undo it afterwards unless memory was locked
    // before, so a supervisor that probes before its run is left as it was.
    let was_locked = locked_kb().is_none_or(|kb| kb > 0);

    let threads = spawn_loops(cores, cycles)?;
    let before = host::core_times()?;
    // A whole period ahead, on a period boundary: both loops tick together.
    let start = (now_ns() / PERIOD_NS + 2) * PERIOD_NS;
    for (_, go, _) in &threads {
        let _ = go.send(start);
    }
    let started = std::time::Instant::now();
    let window_ns = cycles.saturating_mul(PERIOD_NS);
    let busy = host::busy_processes(
        Duration::from_nanos(start.saturating_sub(now_ns()).saturating_add(window_ns)),
        &[std::process::id()],
    );
    let mut runs = Vec::new();
    for (core, _, handle) in threads {
        runs.push((core, handle.join().ok().flatten().ok_or(DoctorError::Thread(core))?));
    }
    let window = started.elapsed();
    let after = host::core_times()?;
    if !was_locked && runs.iter().any(|(_, r)| r.granted & rt_granted::MLOCKALL != 0) {
        // SAFETY: plain syscall; it only unlocks this process's pages.
        unsafe { libc::munlockall() };
    }

    let cores = runs.into_iter().map(|(core, r)| r.probe(core, &before, &after)).collect();
    Ok(Probe {
        window,
        max_missed,
        fifo_priority: FIFO_PRIORITY,
        cores,
        rt_throttling: host::rt_throttling(),
        cpuidle_driver: host::cpuidle_driver(),
        cpuidle_governor: host::cpuidle_governor(),
        guest_halt_poll_ns: host::guest_halt_poll_ns(),
        busy,
    })
}

/// The pages this process has locked, kB (`VmLck` of /proc/self/status).
fn locked_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmLck:"))?;
    line.split_ascii_whitespace().nth(1)?.parse().ok()
}

/// A probing loop's thread: its core, the sender of its start time, its run.
type LoopThread = (usize, mpsc::Sender<u64>, std::thread::JoinHandle<Option<CoreRun>>);

/// Each of `cores` is online (its times are read).
fn check_online(cores: [usize; 2]) -> Result<(), DoctorError> {
    let online = host::core_times()?;
    for core in cores {
        if online.get(core).is_none_or(|t| t.total_ns() == 0) {
            return Err(DoctorError::NoSuchCore { core, online: online.len() });
        }
    }
    Ok(())
}

/// A loop's thread on each of `cores`, for `cycles` cycles, waiting for its start time;
/// returned once every thread has applied its settings (or died), so the clock starts
/// after.
fn spawn_loops(cores: [usize; 2], cycles: u64) -> Result<Vec<LoopThread>, DoctorError> {
    let (ready_tx, ready_rx) = mpsc::channel();
    let mut threads = Vec::new();
    for core in cores {
        let (go_tx, go_rx) = mpsc::channel::<u64>();
        let ready = ready_tx.clone();
        let handle = std::thread::Builder::new()
            .name(format!("doctor-core{core}"))
            .spawn(move || run_core(core, cycles, ready, go_rx))
            .map_err(|source| DoctorError::Spawn { core, source })?;
        threads.push((core, go_tx, handle));
    }
    drop(ready_tx);
    for _ in &threads {
        if ready_rx.recv().is_err() {
            break;
        }
    }
    Ok(threads)
}

impl CoreRun {
    /// What the loop on `core` saw, with the core's times between `before` and `after`.
    fn probe(self, core: usize, before: &[CoreTimes], after: &[CoreTimes]) -> CoreProbe {
        CoreProbe {
            core,
            granted: self.granted,
            cycles: self.lateness.len() as u64,
            wake_p50_ns: quantile(&self.lateness, 0.5),
            wake_p99_ns: quantile(&self.lateness, 0.99),
            wake_max_ns: self.lateness.last().copied().unwrap_or(0),
            late_cycles: self.late_cycles,
            longest_late_streak: self.longest_late_streak,
            longest_gap_ns: self.longest_gap_ns,
            times: match (after.get(core), before.get(core)) {
                (Some(a), Some(b)) => a.since(b),
                _ => CoreTimes::default(),
            },
            run_delay_ns: self.run_delay_ns,
            cpufreq_governor: host::cpufreq_governor(core),
        }
    }
}

/// One probe thread's figures; `lateness` sorted.
struct CoreRun {
    granted: u32,
    lateness: Vec<u64>,
    late_cycles: u64,
    longest_late_streak: u64,
    longest_gap_ns: u64,
    run_delay_ns: Option<u64>,
}

fn run_core(core: usize, cycles: u64, ready: mpsc::Sender<()>, go: mpsc::Receiver<u64>) -> Option<CoreRun> {
    let req = RtRequest { core: Some(core), fifo_priority: Some(FIFO_PRIORITY), lock_memory: true };
    let granted = rt::apply(&req);
    // Reserved before the loop (and after mlockall): recording never allocates.
    let mut lateness = Vec::with_capacity(usize::try_from(cycles).ok()?);
    let _ = ready.send(());
    let start = go.recv().ok()?;
    let sched_before = host::thread_sched_stat().ok();
    let (mut late_cycles, mut streak, mut longest_late_streak, mut longest_gap_ns) = (0, 0, 0, 0);
    let mut previous_wake: Option<u64> = None;
    for k in 0..cycles {
        let due = start + k * PERIOD_NS;
        sleep_until_ns(due);
        let woke = now_ns();
        let late = woke.saturating_sub(due);
        lateness.push(late);
        if late > PERIOD_NS {
            late_cycles += 1;
            streak += 1;
            longest_late_streak = longest_late_streak.max(streak);
        } else {
            streak = 0;
        }
        if let Some(p) = previous_wake {
            longest_gap_ns = longest_gap_ns.max(woke.saturating_sub(p));
        }
        previous_wake = Some(woke);
    }
    let run_delay_ns = match (sched_before, host::thread_sched_stat().ok()) {
        (Some(b), Some(a)) => Some(a.since(&b).run_delay_ns),
        _ => None,
    };
    lateness.sort_unstable();
    Some(CoreRun { granted, lateness, late_cycles, longest_late_streak, longest_gap_ns, run_delay_ns })
}

/// The `q` quantile of sorted values (nearest rank); 0 of none.
fn quantile(sorted: &[u64], q: f64) -> u64 {
    if sorted.is_empty() {
        return 0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn percent(share: f64) -> String {
    format!("{:.1}", 100.0 * share)
}

fn plural(n: u64, one: &str, many: &str) -> String {
    format!("{n} {}", if n == 1 { one } else { many })
}

/// "cores 0 and 1", "core 0".
fn core_list(cores: &[usize]) -> String {
    match cores {
        [one] => format!("core {one}"),
        [init @ .., last] => {
            let init: Vec<String> = init.iter().map(usize::to_string).collect();
            format!("cores {} and {last}", init.join(", "))
        }
        [] => "no core".into(),
    }
}

/// What [`Probe::settle`] ended with.
#[derive(Debug, Clone, PartialEq)]
pub struct Settled {
    /// The last probe.
    pub probe: Probe,
    pub probes: u32,
    pub waited: Duration,
    /// Steal fell to `steal_below` or under.
    pub settled: bool,
    pub steal_below: f64,
}

impl Settled {
    pub fn note(&self) -> String {
        let steal = self.probe.max_steal().map_or("unknown".into(), |(_, s)| format!("{}%", percent(s)));
        let limit = percent(self.steal_below);
        match (self.settled, self.probes) {
            (true, 1) => format!("steal {steal} (at most {limit}%): the host is quiet"),
            (true, n) => format!(
                "waited {:.1} s ({n} probes) for steal to fall to {limit}% or under: now {steal}",
                self.waited.as_secs_f64()
            ),
            (false, n) => format!(
                "steal still {steal} after {:.1} s ({n} probes; wanted {limit}% or under): going on, on a noisy host",
                self.waited.as_secs_f64()
            ),
        }
    }
}

/// [`Probe::settle`]'s loop, with the probe and the clock given (so it can be tested
/// without timing).
fn settle_by(
    max_wait: Duration,
    steal_below: f64,
    mut probe: impl FnMut() -> Result<Probe, DoctorError>,
    mut elapsed: impl FnMut() -> Duration,
) -> Result<Settled, DoctorError> {
    let mut probes = 0;
    loop {
        let last = probe()?;
        probes += 1;
        let settled = last.max_steal().is_none_or(|(_, s)| s <= steal_below);
        let waited = elapsed();
        if settled || waited >= max_wait {
            return Ok(Settled { probe: last, probes, waited, settled, steal_below });
        }
    }
}

mod verdict;

#[cfg(test)]
mod tests;
