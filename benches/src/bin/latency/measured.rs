//! What one measured series holds: its per-cycle samples, figures and the host's share.

use super::*;

/// One series, merged across rounds.
pub(crate) struct Measured {
    pub(crate) name: String,
    pub(crate) wait: Option<WaitMode>,
    pub(crate) metrics: Vec<(&'static str, Series)>,
    /// `deadline_misses` (ping-pongs, the stack) or `overruns` (the empty loop).
    pub(crate) misses_key: &'static str,
    pub(crate) misses: u64,
    /// The stack only: cycles the plant itself started more than a period late.
    pub(crate) overruns: Option<u64>,
    /// Per process, summed over rounds.
    pub(crate) cpu: Vec<PeerCpu>,
    /// (round, every cycle of that round's slice).
    pub(crate) cycles: Vec<(u64, Vec<CycleSample>)>,
    /// The stack only: slices whose run ended before its last cycle, and why.
    pub(crate) aborted: Vec<Value>,
    /// Steal on the pinned cores and each process's wait for its CPU, summed over rounds.
    pub(crate) host: HostTaken,
}

impl Measured {
    pub(crate) fn add(&mut self, metric: &'static str, s: Series) {
        match self.metrics.iter_mut().find(|(m, _)| *m == metric) {
            Some((_, have)) => have.merge(&s),
            None => self.metrics.push((metric, s)),
        }
    }

    pub(crate) fn add_cpu(&mut self, cpu: &[PeerCpu]) {
        for c in cpu {
            match self.cpu.iter_mut().find(|have| have.name == c.name) {
                Some(have) => have.merge(c),
                None => self.cpu.push(c.clone()),
            }
        }
    }

    pub(crate) fn metric(&self, metric: &str) -> Option<&Series> {
        self.metrics.iter().find(|(m, _)| *m == metric).map(|(_, s)| s)
    }

    pub(crate) fn cpu_percent(&self, name: &str) -> Option<f64> {
        self.cpu.iter().find(|c| c.name == name).and_then(PeerCpu::cpu_percent)
    }
}

#[derive(Default)]
pub(crate) struct Collected {
    pub(crate) all: Vec<Measured>,
    pub(crate) granted: Vec<String>,
}

impl Collected {
    pub(crate) fn series(&mut self, name: &str, misses_key: &'static str) -> &mut Measured {
        let i = match self.all.iter().position(|m| m.name == name) {
            Some(i) => i,
            None => {
                self.all.push(Measured {
                    name: name.to_string(),
                    wait: None,
                    metrics: Vec::new(),
                    misses_key,
                    misses: 0,
                    overruns: None,
                    cpu: Vec::new(),
                    cycles: Vec::new(),
                    aborted: Vec::new(),
                    host: HostTaken::default(),
                });
                self.all.len() - 1
            }
        };
        &mut self.all[i]
    }

    pub(crate) fn floor(&mut self, name: &str, round: u64, floor: Floor) {
        let s = self.series(name, if name == "empty_loop" { "overruns" } else { "deadline_misses" });
        s.misses += floor.misses;
        if let Some(rtt) = floor.rtt {
            s.add("rtt", rtt);
        }
        s.add("wake_lateness", floor.wake_lateness);
        s.add_cpu(&floor.cpu);
        s.host.merge(&floor.host);
        s.cycles.push((round, floor.cycles));
    }
}
