//! What a [`Probe`] says: the figures read as one verdict and what to do about it, and
//! the waiting for a noisy host to settle.

use super::*;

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

    /// The figures read as one verdict: likely or not to hold a 1 ms cycle with the
    /// tolerance, why, and what to do about it.
    pub fn verdict(&self) -> Verdict {
        let worst = self.worst_stall();
        let stall = worst.map_or(0, CoreProbe::longest_stall_cycles);
        let steal = self.max_steal();
        let stalled = stall >= u64::from(self.max_missed);
        let noisy = steal.is_some_and(|(_, s)| s > NOISY_STEAL);
        let j = Judged { worst, stall, steal, stalled, noisy, likely: !stalled && !noisy };
        let mut advice = self.timing_advice(&j);
        advice.extend(self.settings_advice());
        Verdict { likely: j.likely, sentence: self.sentence(&j), advice }
    }

    /// The verdict's sentence: likely or not, because of the stall and the steal seen.
    fn sentence(&self, j: &Judged) -> String {
        let Judged { worst, stall, steal, stalled, noisy, likely } = *j;
        let (n, secs) = (self.max_missed, self.window.as_secs_f64());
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
        format!(
            "holds a 1 ms cycle with {n} missed cycles tolerated: {}, because {}",
            if likely { "likely" } else { "unlikely" },
            because.join(" and ")
        )
    }

    /// What to do about the timing seen: lockstep, a tolerance, cores of their own, a
    /// calmer host.
    fn timing_advice(&self, j: &Judged) -> Vec<String> {
        let Judged { stall, stalled, noisy, likely, .. } = *j;
        let (n, secs) = (self.max_missed, self.window.as_secs_f64());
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
        advice
    }

    /// What to do about the machine's settings: real-time scheduling, memory locking,
    /// pinning, idle states, throttling, other processes.
    fn settings_advice(&self) -> Vec<String> {
        let mut advice = Vec::new();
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
        advice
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

/// What a verdict is made of: the longest stall and where, the worst steal, and how
/// they read against the tolerance.
#[derive(Clone, Copy)]
struct Judged<'a> {
    worst: Option<&'a CoreProbe>,
    stall: u64,
    steal: Option<(usize, f64)>,
    stalled: bool,
    noisy: bool,
    likely: bool,
}
