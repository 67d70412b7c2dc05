//! The conditions a latency figure was measured under, read off the machine.

use serde::Serialize;

/// iceoryx2 as pinned in the workspace (`=0.10.0`).
pub const ICEORYX2_VERSION: &str = "0.10.0";

#[derive(Debug, Clone, Serialize)]
pub struct Conditions {
    pub kernel: String,
    pub cpu_model: String,
    pub cores: usize,
    /// `scaling_governor` of cpu0, where the kernel exposes it.
    pub governor: Option<String>,
    pub iceoryx2: &'static str,
    /// What each measured process asked for and was granted.
    pub granted: Vec<String>,
}

fn read(path: &str) -> Option<String> {
    std::fs::read_to_string(path).ok().map(|s| s.trim().to_string())
}

impl Conditions {
    pub fn of_this_machine(granted: Vec<String>) -> Conditions {
        let cpu_model = read("/proc/cpuinfo")
            .and_then(|c| {
                c.lines()
                    .find(|l| l.starts_with("model name"))
                    .and_then(|l| l.split(':').nth(1))
                    .map(|m| m.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        Conditions {
            kernel: read("/proc/sys/kernel/osrelease").unwrap_or_else(|| "unknown".into()),
            cpu_model,
            // Online CPUs of the machine, not this (pinned) process's affinity mask.
            // SAFETY: sysconf has no preconditions.
            cores: usize::try_from(unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }).unwrap_or(0),
            governor: read("/sys/devices/system/cpu/cpu0/cpufreq/scaling_governor"),
            iceoryx2: ICEORYX2_VERSION,
            granted,
        }
    }
}
