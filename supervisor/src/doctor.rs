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
    let online = host::core_times()?;
    for core in cores {
        if online.get(core).is_none_or(|t| t.total_ns() == 0) {
            return Err(DoctorError::NoSuchCore { core, online: online.len() });
        }
    }
    // mlockall lasts for the process: undo it afterwards unless memory was locked
    // before, so a supervisor that probes before its run is left as it was.
    let was_locked = locked_kb().is_none_or(|kb| kb > 0);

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
    // Every thread has applied its settings (or died) before the clock starts.
    for _ in &threads {
        if ready_rx.recv().is_err() {
            break;
        }
    }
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

    let cores = runs
        .into_iter()
        .map(|(core, r)| CoreProbe {
            core,
            granted: r.granted,
            cycles: r.lateness.len() as u64,
            wake_p50_ns: quantile(&r.lateness, 0.5),
            wake_p99_ns: quantile(&r.lateness, 0.99),
            wake_max_ns: r.lateness.last().copied().unwrap_or(0),
            late_cycles: r.late_cycles,
            longest_late_streak: r.longest_late_streak,
            longest_gap_ns: r.longest_gap_ns,
            times: match (after.get(core), before.get(core)) {
                (Some(a), Some(b)) => a.since(b),
                _ => CoreTimes::default(),
            },
            run_delay_ns: r.run_delay_ns,
            cpufreq_governor: host::cpufreq_governor(core),
        })
        .collect();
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

impl Probe {
    /// The core whose loop stalled longest, and by how many cycles.
    pub fn worst_stall(&self) -> Option<&CoreProbe> {
        self.cores.iter().max_by_key(|c| (c.longest_stall_cycles(), c.longest_gap_ns))
    }

    /// The core with the most steal, and its share; `None` where no core's share is
    /// known.
    pub fn max_steal(&self) -> Option<(usize, f64)> {
        self.cores
            .iter()
            .filter_map(|c| Some((c.core, c.times.steal_share()?)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
    }

    fn core_numbers(&self) -> Vec<usize> {
        self.cores.iter().map(|c| c.core).collect()
    }

    pub fn verdict(&self) -> Verdict {
        let n = self.max_missed;
        let secs = self.window.as_secs_f64();
        let worst = self.worst_stall();
        let stall = worst.map_or(0, CoreProbe::longest_stall_cycles);
        let steal = self.max_steal();
        let stalled = stall >= u64::from(n);
        let noisy = steal.is_some_and(|(_, s)| s > NOISY_STEAL);
        let likely = !stalled && !noisy;

        let mut because = Vec::new();
        if stalled || !noisy {
            because.push(match worst {
                Some(w) if stalled => format!(
                    "core {} lost {} in a row ({:.1} ms without a wake) in {secs:.1} s",
                    w.core,
                    plural(stall, "cycle", "cycles"),
                    w.longest_gap_ns as f64 / 1e6
                ),
                Some(w) if stall == 0 => format!(
                    "no cycle was lost in {secs:.1} s (the longest gap between wakes {:.1} ms, core {})",
                    w.longest_gap_ns as f64 / 1e6,
                    w.core
                ),
                Some(w) => format!(
                    "the longest stall was {} ({:.1} ms between wakes, core {}) in {secs:.1} s",
                    plural(stall, "cycle", "cycles"),
                    w.longest_gap_ns as f64 / 1e6,
                    w.core
                ),
                None => "no core was measured".into(),
            });
        }
        because.push(match steal {
            Some((core, s)) if noisy => format!("steal took {}% of core {core} (a noisy host)", percent(s)),
            Some((core, s)) => format!("steal was at most {}% (core {core})", percent(s)),
            None => "steal could not be read".into(),
        });
        let sentence = format!(
            "holds a 1 ms cycle with {n} missed cycles tolerated: {}, because {}",
            if likely { "likely" } else { "unlikely" },
            because.join(" and ")
        );

        let mut advice = Vec::new();
        if !likely {
            advice.push(
                "for results, run --mode lockstep: its rows do not depend on this machine's timing".into(),
            );
        }
        if stalled {
            let tolerate = stall + stall / 2 + 1;
            advice.push(format!(
                "or tolerate stalls like this one with --max-missed {tolerate} (the longest seen, {stall}, and half \
                 again: a longer run may see longer ones)"
            ));
        } else if likely && stall * 2 >= u64::from(n) {
            advice.push(format!(
                "the longest stall ({stall}) was over half the tolerance ({n}): a run longer than {secs:.1} s may \
                 reach it"
            ));
        }
        if !likely {
            advice.push(format!(
                "give the loops cores of their own: isolcpus=/nohz_full= for {} on the kernel command line, and a \
                 host that does not share those vCPUs' physical cores",
                core_list(&self.core_numbers())
            ));
        }
        if noisy {
            advice.push(
                "or wait for the host to settle and probe again (supervisor doctor): steal comes and goes with the \
                 other tenants"
                    .into(),
            );
        }
        let refused: Vec<usize> =
            self.cores.iter().filter(|c| c.granted & rt_granted::SCHED_FIFO == 0).map(|c| c.core).collect();
        if !refused.is_empty() {
            advice.push(format!(
                "SCHED_FIFO was refused on {}: run as root or with CAP_SYS_NICE (or an rtprio limit of {}), or any \
                 other process can delay the loops",
                core_list(&refused),
                self.fifo_priority
            ));
        }
        if self.cores.iter().any(|c| c.granted & rt_granted::MLOCKALL == 0) {
            advice.push(
                "mlockall was refused: raise the memlock limit (ulimit -l unlimited) so the loops never page fault"
                    .into(),
            );
        }
        let unpinned: Vec<usize> =
            self.cores.iter().filter(|c| c.granted & rt_granted::PINNED == 0).map(|c| c.core).collect();
        if !unpinned.is_empty() {
            advice.push(format!(
                "pinning to {} was refused: the figures are of whichever cores the threads ran on",
                core_list(&unpinned)
            ));
        }
        if self.cpuidle_driver.as_deref() == Some("haltpoll") && self.guest_halt_poll_ns == Some(0) {
            advice.push(
                "idle cores halt at once (haltpoll, guest_halt_poll_ns = 0) and this VM's host may wake them \
                 milliseconds late: as root, echo 1000000 > /sys/module/haltpoll/parameters/guest_halt_poll_ns \
                 (README, Latency)"
                    .into(),
            );
        }
        if let Some(share) = self.rt_throttling.and_then(|t| t.share()).filter(|s| *s < 0.9) {
            advice.push(format!(
                "real-time tasks are throttled to {}% of each period (sched_rt_runtime_us): a spinning controller \
                 may be stopped for the rest of it",
                percent(share)
            ));
        }
        if !self.busy.is_empty() {
            let names: Vec<String> = self
                .busy
                .iter()
                .take(5)
                .map(|p| format!("{} ({}) {}%", p.comm, p.pid, percent(p.cpu_share)))
                .collect();
            advice.push(format!(
                "other processes took CPU: {}; stop them or keep them off {}",
                names.join(", "),
                core_list(&self.core_numbers())
            ));
        }
        Verdict { likely, sentence, advice }
    }

    /// The figures as a table, then the machine's settings, the verdict and the advice.
    pub fn table(&self) -> String {
        use std::fmt::Write as _;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "an empty 1 ms loop for {:.1} s on {}, at SCHED_FIFO {} with mlockall asked for",
            self.window.as_secs_f64(),
            core_list(&self.core_numbers()),
            self.fifo_priority
        );
        let _ = write!(out, "{:<36}", "");
        for c in &self.cores {
            let _ = write!(out, "{:>12}", format!("core {}", c.core));
        }
        let _ = writeln!(out);
        type Cell = fn(&CoreProbe) -> String;
        let rows: [(&str, Cell); 12] = [
            ("cycles", |c| c.cycles.to_string()),
            ("wake lateness p50 (us)", |c| format!("{:.1}", c.wake_p50_ns as f64 / 1e3)),
            ("wake lateness p99 (us)", |c| format!("{:.1}", c.wake_p99_ns as f64 / 1e3)),
            ("wake lateness max (us)", |c| format!("{:.1}", c.wake_max_ns as f64 / 1e3)),
            ("cycles woken > 1 period late", |c| c.late_cycles.to_string()),
            ("longest streak of late wakes", |c| c.longest_late_streak.to_string()),
            ("longest gap between wakes (ms)", |c| format!("{:.2}", c.longest_gap_ns as f64 / 1e6)),
            ("longest stall (cycles)", |c| c.longest_stall_cycles().to_string()),
            ("steal (% of the core)", |c| c.times.steal_share().map_or("-".into(), percent)),
            ("busy (% of the core)", |c| c.times.busy_share().map_or("-".into(), percent)),
            ("waiting for the CPU (ms)", |c| {
                c.run_delay_ns.map_or("-".into(), |n| format!("{:.2}", n as f64 / 1e6))
            }),
            ("cpufreq governor", |c| c.cpufreq_governor.clone().unwrap_or_else(|| "-".into())),
        ];
        for (name, cell) in rows {
            let _ = write!(out, "{name:<36}");
            for c in &self.cores {
                let _ = write!(out, "{:>12}", cell(c));
            }
            let _ = writeln!(out);
        }
        for c in &self.cores {
            let req =
                RtRequest { core: Some(c.core), fifo_priority: Some(self.fifo_priority), lock_memory: true };
            let _ = writeln!(out, "core {} settings: {}", c.core, rt::describe(&req, c.granted));
        }
        let _ = writeln!(
            out,
            "RT throttling: {}",
            match self.rt_throttling {
                None => "unknown".to_string(),
                Some(RtThrottling { runtime_us: None, period_us }) =>
                    format!("off (runtime -1 of {period_us} us)"),
                Some(t @ RtThrottling { runtime_us: Some(r), period_us }) => {
                    format!("{r} of every {period_us} us ({}%)", t.share().map_or("-".into(), percent))
                }
            }
        );
        let or_dash = |s: &Option<String>| s.clone().unwrap_or_else(|| "-".into());
        let _ = writeln!(
            out,
            "cpuidle: driver {}, governor {}, guest_halt_poll_ns {}",
            or_dash(&self.cpuidle_driver),
            or_dash(&self.cpuidle_governor),
            self.guest_halt_poll_ns.map_or("-".into(), |n| n.to_string())
        );
        if self.busy.is_empty() {
            let _ = writeln!(out, "other busy processes: none over {}% of a core", percent(host::BUSY_SHARE));
        } else {
            let _ = writeln!(out, "other busy processes (% of a core):");
            for p in &self.busy {
                let _ = writeln!(out, "  {:>7}  {:<20} {:>6}", p.pid, p.comm, percent(p.cpu_share));
            }
        }
        let v = self.verdict();
        let _ = writeln!(out, "verdict: {}", v.sentence);
        for a in &v.advice {
            let _ = writeln!(out, "  - {a}");
        }
        out
    }

    /// The figures and the verdict as JSON (times in us, shares in percent).
    pub fn to_json(&self) -> serde_json::Value {
        let v = self.verdict();
        serde_json::json!({
            "window_s": self.window.as_secs_f64(),
            "max_missed": self.max_missed,
            "fifo_priority": self.fifo_priority,
            "cores": self.cores.iter().map(|c| serde_json::json!({
                "core": c.core,
                "granted": rt::describe_granted(c.granted),
                "cycles": c.cycles,
                "wake_lateness_us": {
                    "p50": c.wake_p50_ns as f64 / 1e3,
                    "p99": c.wake_p99_ns as f64 / 1e3,
                    "max": c.wake_max_ns as f64 / 1e3,
                },
                "late_cycles": c.late_cycles,
                "longest_late_streak": c.longest_late_streak,
                "longest_gap_ms": c.longest_gap_ns as f64 / 1e6,
                "longest_stall_cycles": c.longest_stall_cycles(),
                "steal_percent": c.times.steal_share().map(|s| 100.0 * s),
                "busy_percent": c.times.busy_share().map(|s| 100.0 * s),
                "run_delay_ms": c.run_delay_ns.map(|n| n as f64 / 1e6),
                "cpufreq_governor": c.cpufreq_governor,
            })).collect::<Vec<_>>(),
            "rt_throttling": self.rt_throttling.map(|t| serde_json::json!({
                "runtime_us": t.runtime_us, "period_us": t.period_us,
            })),
            "cpuidle_driver": self.cpuidle_driver,
            "cpuidle_governor": self.cpuidle_governor,
            "guest_halt_poll_ns": self.guest_halt_poll_ns,
            "busy_processes": self.busy.iter().map(|p| serde_json::json!({
                "pid": p.pid, "comm": p.comm, "cpu_percent": 100.0 * p.cpu_share,
            })).collect::<Vec<_>>(),
            "verdict": { "likely": v.likely, "sentence": v.sentence, "advice": v.advice },
        })
    }

    /// Probes again and again until steal on every core is at most `steal_below`, for
    /// up to `max_wait` (plus the probe under way): before a realtime run, to start it
    /// when the host is quiet rather than at a noisy moment. Says what it did
    /// ([`Settled::note`]).
    pub fn settle(
        held: &CoreLock,
        window: Duration,
        cores: [usize; 2],
        max_missed: u32,
        max_wait: Duration,
        steal_below: f64,
    ) -> Result<Settled, DoctorError> {
        let started = std::time::Instant::now();
        settle_by(
            max_wait,
            steal_below,
            || probe_holding(held, window, cores, max_missed),
            || started.elapsed(),
        )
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

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: u32 = rt_granted::PINNED | rt_granted::SCHED_FIFO | rt_granted::MLOCKALL;

    /// A core over 3 s with `steal_ms` of steal and its worst stall `gap_ms` long.
    fn core(core: usize, steal_ms: u64, streak: u64, gap_ms: u64) -> CoreProbe {
        CoreProbe {
            core,
            granted: ALL,
            cycles: 3000,
            wake_p50_ns: 40_000,
            wake_p99_ns: 160_000,
            wake_max_ns: gap_ms.saturating_sub(1) * PERIOD_NS,
            late_cycles: streak,
            longest_late_streak: streak,
            longest_gap_ns: gap_ms * PERIOD_NS,
            times: CoreTimes {
                busy_ns: 100_000_000,
                idle_ns: (2_900 - steal_ms) * 1_000_000,
                steal_ns: steal_ms * 1_000_000,
            },
            run_delay_ns: Some(0),
            cpufreq_governor: None,
        }
    }

    fn probe_of(cores: Vec<CoreProbe>) -> Probe {
        Probe {
            window: Duration::from_secs(3),
            max_missed: 20,
            fifo_priority: FIFO_PRIORITY,
            cores,
            rt_throttling: Some(RtThrottling { runtime_us: Some(950_000), period_us: 1_000_000 }),
            cpuidle_driver: Some("intel_idle".into()),
            cpuidle_governor: Some("menu".into()),
            guest_halt_poll_ns: None,
            busy: Vec::new(),
        }
    }

    #[test]
    fn a_quiet_machine_holds_the_cycle() {
        let p = probe_of(vec![core(0, 3, 0, 1), core(1, 6, 3, 5)]);
        let v = p.verdict();
        assert!(v.likely, "{v:?}");
        assert_eq!(
            v.sentence,
            "holds a 1 ms cycle with 20 missed cycles tolerated: likely, because the longest stall was 4 cycles \
             (5.0 ms between wakes, core 1) in 3.0 s and steal was at most 0.2% (core 1)"
        );
        assert!(v.advice.is_empty(), "{:?}", v.advice);
    }

    #[test]
    fn a_stall_that_reaches_the_tolerance_makes_it_unlikely_and_suggests_a_tolerance() {
        // 21 ms between two wakes: 20 cycles lost, the streak of late wakes one fewer.
        let p = probe_of(vec![core(0, 3, 2, 3), core(1, 3, 19, 21)]);
        assert_eq!(p.worst_stall().map(|c| (c.core, c.longest_stall_cycles())), Some((1, 20)));
        let v = p.verdict();
        assert!(!v.likely);
        assert!(v.sentence.starts_with("holds a 1 ms cycle with 20 missed cycles tolerated: unlikely, because core 1 lost 20 cycles in a row (21.0 ms without a wake)"), "{}", v.sentence);
        assert!(!v.sentence.contains("noisy"));
        assert!(v.advice.iter().any(|a| a.contains("--mode lockstep")));
        assert!(v.advice.iter().any(|a| a.contains("--max-missed 31")), "{:?}", v.advice);
        assert!(v.advice.iter().any(|a| a.contains("isolcpus")));
        assert!(!v.advice.iter().any(|a| a.contains("settle")));
        // The same stall with a higher tolerance is likely, with a caution.
        let tolerant = Probe { max_missed: 31, ..p };
        let v = tolerant.verdict();
        assert!(v.likely, "{v:?}");
        assert!(v.advice.iter().any(|a| a.contains("over half the tolerance")));
    }

    #[test]
    fn steal_over_five_percent_is_a_noisy_host_even_without_a_long_stall() {
        let p = probe_of(vec![core(0, 200, 0, 1), core(1, 30, 0, 1)]);
        assert_eq!(p.max_steal().map(|(c, _)| c), Some(0));
        let v = p.verdict();
        assert!(!v.likely);
        assert_eq!(
            v.sentence,
            "holds a 1 ms cycle with 20 missed cycles tolerated: unlikely, because steal took 6.7% of core 0 (a \
             noisy host)"
        );
        assert!(v.advice.iter().any(|a| a.contains("wait for the host to settle")));
        assert!(!v.advice.iter().any(|a| a.contains("--max-missed")), "no stall to tolerate");
        // Both reasons at once.
        let both = probe_of(vec![core(0, 200, 25, 26), core(1, 0, 0, 1)]);
        let v = both.verdict();
        assert!(v.sentence.contains("core 0 lost 25 cycles in a row") && v.sentence.contains("noisy host"));
    }

    #[test]
    fn refused_settings_idle_halting_throttling_and_busy_processes_are_advised_on() {
        let mut c1 = core(1, 0, 0, 1);
        c1.granted = rt_granted::PINNED;
        let mut p = probe_of(vec![core(0, 0, 0, 1), c1]);
        p.cpuidle_driver = Some("haltpoll".into());
        p.guest_halt_poll_ns = Some(0);
        p.rt_throttling = Some(RtThrottling { runtime_us: Some(500_000), period_us: 1_000_000 });
        p.busy = vec![BusyProcess { pid: 4242, comm: "cc1plus".into(), cpu_share: 0.93 }];
        let v = p.verdict();
        assert!(v.likely, "the figures themselves are clean");
        assert!(
            v.sentence.contains("because no cycle was lost in 3.0 s (the longest gap between wakes 1.0 ms"),
            "{}",
            v.sentence
        );
        let has = |s: &str| v.advice.iter().any(|a| a.contains(s));
        assert!(has("SCHED_FIFO was refused on core 1"), "{:?}", v.advice);
        assert!(has("mlockall was refused"));
        assert!(has("guest_halt_poll_ns"));
        assert!(has("throttled to 50.0%"));
        assert!(has("cc1plus (4242) 93.0%"));
        assert!(!has("pinning to"));
        // The default throttling (95%) and an unknown poll time say nothing.
        p.rt_throttling = Some(RtThrottling { runtime_us: Some(950_000), period_us: 1_000_000 });
        p.guest_halt_poll_ns = None;
        let v = p.verdict();
        assert!(!v.advice.iter().any(|a| a.contains("throttled") || a.contains("guest_halt_poll_ns")));
    }

    #[test]
    fn the_table_and_json_carry_the_figures_and_the_verdict() {
        let p = probe_of(vec![core(0, 3, 0, 1), core(1, 6, 3, 5)]);
        let table = p.table();
        for needle in [
            "core 0",
            "core 1",
            "wake lateness p99 (us)",
            "160.0",
            "steal (% of the core)",
            "0.2",
            "RT throttling: 950000 of every 1000000 us (95.0%)",
            "cpuidle: driver intel_idle",
        ] {
            assert!(table.contains(needle), "{needle} not in\n{table}");
        }
        assert!(table
            .lines()
            .any(|l| l.starts_with("verdict: holds a 1 ms cycle with 20 missed cycles tolerated: likely")));
        let json = p.to_json();
        assert_eq!(json["cores"][1]["longest_stall_cycles"], 4);
        assert_eq!(json["cores"][0]["wake_lateness_us"]["p99"], 160.0);
        assert_eq!(json["verdict"]["likely"], true);
        assert_eq!(json["rt_throttling"]["runtime_us"], 950_000);
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let v: Vec<u64> = (1..=100).collect();
        assert_eq!(quantile(&v, 0.5), 50);
        assert_eq!(quantile(&v, 0.99), 99);
        assert_eq!(quantile(&v, 1.0), 100);
        assert_eq!(quantile(&[7], 0.99), 7);
        assert_eq!(quantile(&[], 0.5), 0);
    }

    #[test]
    fn settling_probes_until_steal_falls_and_no_longer_than_asked() {
        let steals = [300, 200, 30, 0];
        let mut i = 0;
        let mut clock = Duration::ZERO;
        let settled = settle_by(
            Duration::from_secs(60),
            0.02,
            || {
                let s = steals[i.min(steals.len() - 1)];
                i += 1;
                Ok(probe_of(vec![core(0, s, 0, 1), core(1, 0, 0, 1)]))
            },
            || {
                clock += Duration::from_secs(3);
                clock
            },
        )
        .expect("constructed probes");
        assert!(settled.settled);
        assert_eq!(settled.probes, 3, "30 ms of steal in 3 s is 1%, under 2%");
        assert_eq!(settled.note(), "waited 9.0 s (3 probes) for steal to fall to 2.0% or under: now 1.0%");

        let mut clock = Duration::ZERO;
        let noisy = settle_by(
            Duration::from_secs(10),
            0.02,
            || Ok(probe_of(vec![core(0, 300, 0, 1)])),
            || {
                clock += Duration::from_secs(3);
                clock
            },
        )
        .expect("constructed probes");
        assert!(!noisy.settled);
        assert_eq!(noisy.probes, 4, "stops once max_wait has passed");
        assert!(noisy.note().starts_with("steal still 10.0% after 12.0 s (4 probes"), "{}", noisy.note());

        let quiet =
            settle_by(Duration::ZERO, 0.02, || Ok(probe_of(vec![core(0, 0, 0, 1)])), || Duration::ZERO)
                .expect("constructed probes");
        assert_eq!((quiet.settled, quiet.probes), (true, 1));
        assert_eq!(quiet.note(), "steal 0.0% (at most 2.0%): the host is quiet");
    }
}
