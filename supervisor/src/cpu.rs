//! CPU share of a process (docs/architecture.md, "Performance targets": plant and
//! controller each at most 20% of a core): user + system time from `/proc/<pid>/stat`
//! (fields 14 and 15, in clock ticks) over a stretch of wall time on the monotonic clock.

use std::path::PathBuf;
use transport::clock::now_ns;
use transport::host::{parse_stat, ticks_per_second};

#[derive(Debug, thiserror::Error)]
pub enum CpuError {
    #[error("reading {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: not a stat line: {line:?}")]
    Parse { path: String, line: String },
}

/// One reading: a process's CPU time so far, and when it was taken.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CpuSample {
    /// User + system time of every thread of the process, ns (tick resolution).
    pub cpu_ns: u64,
    /// Monotonic time of the reading, ns.
    pub at_ns: u64,
}

fn stat_path(pid: Option<u32>) -> PathBuf {
    match pid {
        Some(pid) => PathBuf::from(format!("/proc/{pid}/stat")),
        None => PathBuf::from("/proc/self/stat"),
    }
}

/// Reads the CPU time of process `pid` (`None`: this process).
pub fn sample(pid: Option<u32>) -> Result<CpuSample, CpuError> {
    let path = stat_path(pid);
    let text = std::fs::read_to_string(&path)
        .map_err(|source| CpuError::Read { path: path.display().to_string(), source })?;
    let at_ns = now_ns();
    let (utime, stime) = parse_stat(&text).ok_or_else(|| CpuError::Parse {
        path: path.display().to_string(),
        line: text.trim_end().to_string(),
    })?;
    Ok(CpuSample { cpu_ns: (utime + stime).saturating_mul(1_000_000_000) / ticks_per_second(), at_ns })
}

/// CPU time one process spent over a stretch of wall time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PeerCpu {
    pub name: String,
    pub pid: u32,
    pub cpu_ns: u64,
    pub wall_ns: u64,
}

impl PeerCpu {
    /// Between two readings of the same process.
    pub fn between(name: &str, pid: u32, from: CpuSample, to: CpuSample) -> PeerCpu {
        PeerCpu {
            name: name.to_string(),
            pid,
            cpu_ns: to.cpu_ns.saturating_sub(from.cpu_ns),
            wall_ns: to.at_ns.saturating_sub(from.at_ns),
        }
    }

    /// Percent of one core; `None` over no wall time.
    pub fn cpu_percent(&self) -> Option<f64> {
        (self.wall_ns > 0).then(|| 100.0 * self.cpu_ns as f64 / self.wall_ns as f64)
    }

    /// Adds another stretch of the same role (e.g. the next round): the share of the
    /// sum, not the mean of the shares.
    pub fn merge(&mut self, other: &PeerCpu) {
        self.cpu_ns += other.cpu_ns;
        self.wall_ns += other.wall_ns;
    }
}

/// Readings of several processes taken at the start of a stretch; [`CpuWindow::end`]
/// reads them again. A process whose `/proc` entry cannot be read (it has gone) is
/// left out, never guessed.
#[derive(Debug, Default)]
pub struct CpuWindow {
    started: Vec<(String, u32, CpuSample)>,
}

impl CpuWindow {
    pub fn start<'a>(peers: impl IntoIterator<Item = (&'a str, u32)>) -> CpuWindow {
        let started = peers
            .into_iter()
            .filter_map(|(n, pid)| Some((n.to_string(), pid, sample(Some(pid)).ok()?)))
            .collect();
        CpuWindow { started }
    }

    pub fn end(&self) -> Vec<PeerCpu> {
        self.started
            .iter()
            .filter_map(|(name, pid, from)| {
                Some(PeerCpu::between(name, *pid, *from, sample(Some(*pid)).ok()?))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn this_process_has_spent_some_cpu_time_and_its_share_is_a_percentage() {
        let from = sample(None).unwrap();
        let until = now_ns() + 30_000_000;
        let mut x = 0u64;
        while now_ns() < until {
            x = x.wrapping_add(std::hint::black_box(1));
        }
        let to = sample(Some(std::process::id())).unwrap();
        let cpu = PeerCpu::between("me", std::process::id(), from, to);
        assert!(cpu.wall_ns >= 30_000_000);
        assert!(cpu.cpu_percent().is_some_and(|p| p >= 0.0));
        let mut sum = cpu.clone();
        sum.merge(&cpu);
        assert_eq!(sum.cpu_percent(), cpu.cpu_percent());
        assert!(sample(Some(u32::MAX)).is_err());
    }
}
