//! What the host gives a 1 ms loop, read from `/proc` and `/sys`: per-core busy, idle
//! and steal time, a task's time waiting for a CPU, how idle cores halt, RT throttling
//! and which other processes are busy. Every reader here does file I/O: call them off
//! the real-time path (before, after, or from a thread of no consequence).

use std::path::Path;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum HostError {
    #[error("reading {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: cannot parse {text:?}")]
    Parse { path: String, text: String },
}

fn read(path: &str) -> Result<String, HostError> {
    std::fs::read_to_string(path).map_err(|source| HostError::Read { path: path.to_string(), source })
}

/// A one-value file (sysfs, procfs), trimmed; `None` where it is absent or empty.
fn read_value(path: impl AsRef<Path>) -> Option<String> {
    let text = std::fs::read_to_string(path).ok()?;
    let value = text.trim();
    (!value.is_empty()).then(|| value.to_string())
}

/// Clock ticks per second of `/proc` times (`sysconf(_SC_CLK_TCK)`, 100 nearly always).
pub fn ticks_per_second() -> u64 {
    // SAFETY: sysconf has no preconditions.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    u64::try_from(t).ok().filter(|t| *t > 0).unwrap_or(100)
}

/// Ticks to ns without overflow (u64 ticks times 1e9 does not fit a u64).
fn ticks_to_ns(ticks: u64, ticks_per_s: u64) -> u64 {
    let ns = u128::from(ticks) * 1_000_000_000 / u128::from(ticks_per_s.max(1));
    u64::try_from(ns).unwrap_or(u64::MAX)
}

/// One core's cumulative times from /proc/stat (ns, converted from USER_HZ ticks).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CoreTimes {
    pub busy_ns: u64,
    pub idle_ns: u64,
    pub steal_ns: u64,
}

impl CoreTimes {
    /// What was spent between `earlier` and `self` (a counter that went back, as after
    /// a CPU hotplug, gives 0 rather than wrapping).
    pub fn since(&self, earlier: &CoreTimes) -> CoreTimes {
        CoreTimes {
            busy_ns: self.busy_ns.saturating_sub(earlier.busy_ns),
            idle_ns: self.idle_ns.saturating_sub(earlier.idle_ns),
            steal_ns: self.steal_ns.saturating_sub(earlier.steal_ns),
        }
    }

    pub fn total_ns(&self) -> u64 {
        self.busy_ns.saturating_add(self.idle_ns).saturating_add(self.steal_ns)
    }

    /// Steal over all the core's time (0-1); `None` over no time (tick resolution: a
    /// window under ~10 ms may see none).
    pub fn steal_share(&self) -> Option<f64> {
        let total = self.total_ns();
        (total > 0).then(|| self.steal_ns as f64 / total as f64)
    }

    /// Busy over all the core's time (0-1); `None` over no time.
    pub fn busy_share(&self) -> Option<f64> {
        let total = self.total_ns();
        (total > 0).then(|| self.busy_ns as f64 / total as f64)
    }
}

/// Every core's line of /proc/stat ("cpuN ..."), indexed by N (a core missing from the file is left Default).
pub fn core_times() -> Result<Vec<CoreTimes>, HostError> {
    Ok(parse_core_times(&read("/proc/stat")?, ticks_per_second()))
}

/// [`core_times`] from the text of `/proc/stat`. Fields: user nice system idle iowait
/// irq softirq steal guest guest_nice; older kernels stop early, and what they lack
/// counts 0. Guest time is already inside user (and guest_nice inside nice), so it is
/// not added again. A malformed line is skipped.
pub fn parse_core_times(proc_stat: &str, ticks_per_s: u64) -> Vec<CoreTimes> {
    let mut cores: Vec<CoreTimes> = Vec::new();
    for line in proc_stat.lines() {
        let mut fields = line.split_ascii_whitespace();
        let Some(index) =
            fields.next().and_then(|n| n.strip_prefix("cpu")).and_then(|n| n.parse::<usize>().ok())
        else {
            continue; // the "cpu" total, intr, ctxt, ...
        };
        let Ok(ticks) = fields.take(8).map(str::parse::<u64>).collect::<Result<Vec<u64>, _>>() else {
            continue;
        };
        if ticks.len() < 4 {
            continue;
        }
        let at = |i: usize| ticks.get(i).copied().unwrap_or(0);
        let busy =
            at(0).saturating_add(at(1)).saturating_add(at(2)).saturating_add(at(5)).saturating_add(at(6));
        let times = CoreTimes {
            busy_ns: ticks_to_ns(busy, ticks_per_s),
            idle_ns: ticks_to_ns(at(3).saturating_add(at(4)), ticks_per_s),
            steal_ns: ticks_to_ns(at(7), ticks_per_s),
        };
        if cores.len() <= index {
            cores.resize(index + 1, CoreTimes::default());
        }
        cores[index] = times;
    }
    cores
}

/// /proc/<pid>/schedstat: time on a CPU, time runnable but waiting for one (guest run queue), timeslices.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SchedStat {
    pub on_cpu_ns: u64,
    pub run_delay_ns: u64,
    pub slices: u64,
}

impl SchedStat {
    /// What was spent between `earlier` and `self`.
    pub fn since(&self, earlier: &SchedStat) -> SchedStat {
        SchedStat {
            on_cpu_ns: self.on_cpu_ns.saturating_sub(earlier.on_cpu_ns),
            run_delay_ns: self.run_delay_ns.saturating_sub(earlier.run_delay_ns),
            slices: self.slices.saturating_sub(earlier.slices),
        }
    }
}

/// Of process `pid`'s main thread (the kernel gives `/proc/<pid>/schedstat` for the
/// thread whose id is the pid; the stack's loops run there).
pub fn sched_stat(pid: u32) -> Result<SchedStat, HostError> {
    sched_stat_at(&format!("/proc/{pid}/schedstat"))
}

/// Of the calling thread (a probe thread measuring itself).
pub fn thread_sched_stat() -> Result<SchedStat, HostError> {
    sched_stat_at("/proc/thread-self/schedstat")
}

fn sched_stat_at(path: &str) -> Result<SchedStat, HostError> {
    let text = read(path)?;
    parse_sched_stat(&text)
        .ok_or_else(|| HostError::Parse { path: path.to_string(), text: text.trim_end().to_string() })
}

/// [`SchedStat`] from the text of a schedstat file: three numbers, ns, ns, count.
pub fn parse_sched_stat(text: &str) -> Option<SchedStat> {
    let mut fields = text.split_ascii_whitespace().map(str::parse::<u64>);
    let on_cpu_ns = fields.next()?.ok()?;
    let run_delay_ns = fields.next()?.ok()?;
    let slices = fields.next()?.ok()?;
    Some(SchedStat { on_cpu_ns, run_delay_ns, slices })
}

/// User + system ticks from the text of a `/proc/<pid>/stat`. The command name (field
/// 2) is in parentheses and may hold spaces or parentheses itself, so the fields are
/// counted from the last `)`.
pub fn parse_stat(text: &str) -> Option<(u64, u64)> {
    let rest = &text[text.rfind(')')? + 1..];
    // `rest` starts at field 3 (state): utime is field 14, stime field 15.
    let mut fields = rest.split_ascii_whitespace().skip(14 - 3);
    let utime = fields.next()?.parse().ok()?;
    let stime = fields.next()?.parse().ok()?;
    Some((utime, stime))
}

/// The command name (field 2) of a `/proc/<pid>/stat`, without its parentheses.
pub fn parse_comm(text: &str) -> Option<&str> {
    let open = text.find('(')?;
    let close = text.rfind(')')?;
    (open < close).then(|| &text[open + 1..close])
}

/// The cpuidle driver (`haltpoll`, `intel_idle`, `acpi_idle`, ...); `None` without cpuidle.
pub fn cpuidle_driver() -> Option<String> {
    read_value("/sys/devices/system/cpu/cpuidle/current_driver")
}

/// The cpuidle governor (`haltpoll`, `menu`, `teo`, `ladder`).
pub fn cpuidle_governor() -> Option<String> {
    read_value("/sys/devices/system/cpu/cpuidle/current_governor_ro")
        .or_else(|| read_value("/sys/devices/system/cpu/cpuidle/current_governor"))
}

/// How long the haltpoll driver polls an idle core before halting it, ns (0: it halts
/// at once); `None` where haltpoll is not loaded.
pub fn guest_halt_poll_ns() -> Option<u64> {
    read_value("/sys/module/haltpoll/parameters/guest_halt_poll_ns")?.parse().ok()
}

/// The cpufreq scaling governor of `core`; `None` where the kernel scales no frequency
/// (most VMs).
pub fn cpufreq_governor(core: usize) -> Option<String> {
    read_value(format!("/sys/devices/system/cpu/cpu{core}/cpufreq/scaling_governor"))
}

/// RT throttling: SCHED_FIFO tasks together get at most `runtime_us` of every
/// `period_us` (the kernel's default 950 000 of 1 000 000 leaves 50 ms a second to the
/// others, which a loop that never spins for long does not notice).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtThrottling {
    /// `None`: unlimited (`sched_rt_runtime_us` = -1).
    pub runtime_us: Option<u64>,
    pub period_us: u64,
}

impl RtThrottling {
    /// The share of each period real-time tasks may take (0-1); `None` when unlimited.
    pub fn share(&self) -> Option<f64> {
        let runtime = self.runtime_us?;
        Some(if self.period_us == 0 { 1.0 } else { (runtime as f64 / self.period_us as f64).min(1.0) })
    }
}

/// Reads `/proc/sys/kernel/sched_rt_runtime_us` and `sched_rt_period_us`.
pub fn rt_throttling() -> Option<RtThrottling> {
    parse_rt_throttling(
        &read_value("/proc/sys/kernel/sched_rt_runtime_us")?,
        &read_value("/proc/sys/kernel/sched_rt_period_us")?,
    )
}

/// [`rt_throttling`] from the two files' texts.
pub fn parse_rt_throttling(runtime_us: &str, period_us: &str) -> Option<RtThrottling> {
    let runtime: i64 = runtime_us.trim().parse().ok()?;
    let period_us = period_us.trim().parse().ok()?;
    let runtime_us = if runtime < 0 { None } else { Some(runtime.unsigned_abs()) };
    Some(RtThrottling { runtime_us, period_us })
}

/// A process that took more than [`BUSY_SHARE`] of a core over a window.
#[derive(Debug, Clone, PartialEq)]
pub struct BusyProcess {
    pub pid: u32,
    pub comm: String,
    /// Of one core over the window: 1.0 is a whole core (more for several threads).
    pub cpu_share: f64,
}

/// What counts as busy for [`busy_processes`]: 5% of a core.
pub const BUSY_SHARE: f64 = 0.05;

/// (pid, comm, utime + stime ticks) of every process readable in `/proc` now.
fn process_ticks() -> Vec<(u32, String, u64)> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .filter_map(|e| {
            let pid: u32 = e.ok()?.file_name().to_str()?.parse().ok()?;
            // A process may end between the listing and the read: then it is left out.
            let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
            let (utime, stime) = parse_stat(&text)?;
            Some((pid, parse_comm(&text)?.to_string(), utime.saturating_add(stime)))
        })
        .collect()
}

/// Processes that used more than 5% of a core over `window` (which this call sleeps
/// through), busiest first, leaving out the pids in `exclude`. One started within the
/// window counts all its time (a compiler job, say); one that ended within it is not
/// seen (the cores' busy shares still hold its time).
pub fn busy_processes(window: Duration, exclude: &[u32]) -> Vec<BusyProcess> {
    let before = process_ticks();
    let from = std::time::Instant::now();
    std::thread::sleep(window);
    let after = process_ticks();
    let wall_ns = from.elapsed().as_nanos().max(1) as f64;
    let before: std::collections::HashMap<u32, u64> = before.into_iter().map(|(p, _, t)| (p, t)).collect();
    let tps = ticks_per_second();
    let mut busy: Vec<BusyProcess> = after
        .into_iter()
        .filter(|(pid, _, _)| !exclude.contains(pid))
        .filter_map(|(pid, comm, ticks)| {
            let spent = ticks.checked_sub(before.get(&pid).copied().unwrap_or(0))?;
            let cpu_share = ticks_to_ns(spent, tps) as f64 / wall_ns;
            (cpu_share > BUSY_SHARE).then_some(BusyProcess { pid, comm, cpu_share })
        })
        .collect();
    busy.sort_by(|a, b| b.cpu_share.total_cmp(&a.cpu_share));
    busy
}

#[cfg(test)]
mod tests {
    use super::*;

    // From this project's 2-core VM (kernel 6.18), USER_HZ 100.
    const PROC_STAT: &str = "\
cpu  25231 0 4552 11347 169 0 45 914 0 0
cpu0 12563 0 2021 6063 34 0 5 434 0 0
cpu1 12668 0 2531 5283 134 0 39 479 0 0
intr 159188 0 0 0 0 0 0 0 0 0
ctxt 205838
btime 1767000000
processes 5400
procs_running 2
procs_blocked 0
softirq 91234 3 2 1 0 0 0 5 0 0 91223
";

    #[test]
    fn reads_each_core_of_proc_stat_in_ns() {
        let cores = parse_core_times(PROC_STAT, 100);
        assert_eq!(cores.len(), 2, "the total line is not a core");
        // busy = user + nice + system + irq + softirq; idle = idle + iowait.
        assert_eq!(
            cores[0],
            CoreTimes {
                busy_ns: (12563 + 2021 + 5) * 10_000_000,
                idle_ns: (6063 + 34) * 10_000_000,
                steal_ns: 434 * 10_000_000,
            }
        );
        assert_eq!(cores[1].steal_ns, 4_790_000_000);
        // A kernel at 250 ticks a second: 4 ms a tick.
        assert_eq!(parse_core_times(PROC_STAT, 250)[1].steal_ns, 479 * 4_000_000);
    }

    #[test]
    fn a_core_missing_from_the_file_is_left_default_and_short_lines_count_zero() {
        // cpu1 offline; cpu2 from a kernel before steal was counted; a broken line.
        let text = "cpu 1 2 3 4\ncpu0 10 0 10 80 0 0 0 5\ncpu2 1 1 1 7\ncpu3 x y z w\ncpux 1 2 3 4\n";
        let cores = parse_core_times(text, 100);
        assert_eq!(cores.len(), 3);
        assert_eq!(cores[1], CoreTimes::default());
        assert_eq!(cores[2], CoreTimes { busy_ns: 30_000_000, idle_ns: 70_000_000, steal_ns: 0 });
        assert!(parse_core_times("", 100).is_empty());
        assert!(parse_core_times("cpu0 1 2\n", 100).is_empty(), "fewer than the idle field");
    }

    #[test]
    fn the_difference_of_two_readings_gives_steal_and_busy_shares() {
        let a = parse_core_times(PROC_STAT, 100)[0];
        let b = CoreTimes {
            busy_ns: a.busy_ns + 60_000_000,
            idle_ns: a.idle_ns + 30_000_000,
            steal_ns: a.steal_ns + 10_000_000,
        };
        let d = b.since(&a);
        assert_eq!(d.total_ns(), 100_000_000);
        assert_eq!(d.steal_share(), Some(0.1));
        assert_eq!(d.busy_share(), Some(0.6));
        assert_eq!(a.since(&b), CoreTimes::default(), "a counter that went back gives 0");
        assert_eq!(CoreTimes::default().steal_share(), None);
    }

    #[test]
    fn large_tick_counts_do_not_overflow() {
        assert_eq!(ticks_to_ns(u64::MAX / 100, 100), u64::MAX);
        assert_eq!(
            ticks_to_ns(3, 0),
            3_000_000_000,
            "a zero rate is taken as 1 a second, not a division by 0"
        );
    }

    #[test]
    fn parses_a_schedstat() {
        assert_eq!(
            parse_sched_stat("484902 944385 3\n"),
            Some(SchedStat { on_cpu_ns: 484902, run_delay_ns: 944385, slices: 3 })
        );
        assert_eq!(parse_sched_stat("484902 944385"), None);
        assert_eq!(parse_sched_stat("a b c"), None);
        let later = SchedStat { on_cpu_ns: 500_000, run_delay_ns: 1_000_000, slices: 5 };
        assert_eq!(
            later.since(&parse_sched_stat("484902 944385 3").unwrap_or_default()),
            SchedStat { on_cpu_ns: 15_098, run_delay_ns: 55_615, slices: 2 }
        );
    }

    #[test]
    fn this_threads_schedstat_and_this_machines_cores_can_be_read() {
        // The kernel brings a running task's figures up to date at ticks and switches:
        // spin through a few before reading.
        let until = crate::clock::now_ns() + 30_000_000;
        while crate::clock::now_ns() < until {
            std::hint::spin_loop();
        }
        let me = thread_sched_stat().expect("schedstat of this thread");
        assert!(me.on_cpu_ns > 0 && me.slices > 0, "{me:?}");
        assert!(sched_stat(std::process::id()).is_ok());
        assert!(
            matches!(sched_stat(u32::MAX), Err(HostError::Read { path, .. }) if path.contains("4294967295"))
        );
        let cores = core_times().expect("/proc/stat");
        assert!(!cores.is_empty());
        assert!(cores.iter().any(|c| c.total_ns() > 0));
    }

    #[test]
    fn stat_fields_are_counted_from_the_last_parenthesis() {
        let line = "4242 (a (b) c) S 1 4242 4242 0 -1 4194560 100 0 0 0 731 42 0 0 20 0 1 0 5 0 0";
        assert_eq!(parse_stat(line), Some((731, 42)));
        assert_eq!(parse_comm(line), Some("a (b) c"));
        assert_eq!(parse_stat("4242 (x) S 1 2"), None);
        assert_eq!(parse_stat("no parenthesis"), None);
        assert_eq!(parse_comm("no parenthesis"), None);
        assert_eq!(parse_comm(") backwards ("), None);
    }

    #[test]
    fn rt_throttling_reads_a_limit_or_none() {
        let default = parse_rt_throttling("950000\n", "1000000\n");
        assert_eq!(default, Some(RtThrottling { runtime_us: Some(950_000), period_us: 1_000_000 }));
        assert_eq!(default.and_then(|t| t.share()), Some(0.95));
        let unlimited = parse_rt_throttling("-1", "1000000");
        assert_eq!(unlimited.map(|t| t.runtime_us), Some(None));
        assert_eq!(unlimited.and_then(|t| t.share()), None);
        assert_eq!(parse_rt_throttling("", "1000000"), None);
    }

    #[test]
    fn a_busy_thread_of_this_process_is_found_and_excluded_on_request() {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let spin = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                    std::hint::spin_loop();
                }
            })
        };
        let me = std::process::id();
        let seen = busy_processes(Duration::from_millis(200), &[]);
        let excluded = busy_processes(Duration::from_millis(50), &[me]);
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        let _ = spin.join();
        let mine = seen.iter().find(|p| p.pid == me).expect("the spinning process is busy");
        assert!(mine.cpu_share > 0.2, "{mine:?}");
        assert!(!mine.comm.is_empty());
        assert!(seen.windows(2).all(|w| w[0].cpu_share >= w[1].cpu_share), "busiest first");
        assert!(excluded.iter().all(|p| p.pid != me));
    }
}
