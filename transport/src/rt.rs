//! Real-time settings a process asks for: a pinned core, SCHED_FIFO, locked memory.
//! Each may be refused (no privilege, a container); what was granted is reported as
//! [`ipc_types::rt_granted`] bits, never assumed.

use ipc_types::rt_granted;

/// What to ask for.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtRequest {
    /// Pin the calling thread to this core.
    pub core: Option<usize>,
    /// SCHED_FIFO at this priority (1-99).
    pub fifo_priority: Option<i32>,
    /// mlockall(MCL_CURRENT | MCL_FUTURE): no page faults in the loop.
    pub lock_memory: bool,
}

/// Applies `req` to the calling thread/process; returns the granted bits.
pub fn apply(req: &RtRequest) -> u32 {
    let mut granted = 0;
    if let Some(core) = req.core {
        if core_affinity::set_for_current(core_affinity::CoreId { id: core }) {
            granted |= rt_granted::PINNED;
        }
    }
    if let Some(priority) = req.fifo_priority {
        let param = libc::sched_param { sched_priority: priority };
        // SAFETY: plain syscall on the calling thread (pid 0) with a valid param.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            granted |= rt_granted::SCHED_FIFO;
        }
    }
    if req.lock_memory {
        // SAFETY: plain syscall; failure leaves the process as it was.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
            granted |= rt_granted::MLOCKALL;
        }
    }
    granted
}

/// What a process that chose its own settings reports it was granted.
pub fn describe_granted(granted: u32) -> String {
    let names = [
        (rt_granted::PINNED, "pinned"),
        (rt_granted::SCHED_FIFO, "SCHED_FIFO"),
        (rt_granted::MLOCKALL, "mlockall"),
    ];
    let parts: Vec<&str> = names.iter().filter(|(bit, _)| granted & bit != 0).map(|(_, n)| *n).collect();
    if parts.is_empty() {
        "no real-time settings granted".into()
    } else {
        parts.join(", ")
    }
}

/// "core 0 pinned, SCHED_FIFO 80, mlockall" with "refused" where not granted.
pub fn describe(req: &RtRequest, granted: u32) -> String {
    let mut parts = Vec::new();
    if let Some(core) = req.core {
        parts.push(if granted & rt_granted::PINNED != 0 {
            format!("pinned to core {core}")
        } else {
            format!("core {core} refused")
        });
    }
    if let Some(p) = req.fifo_priority {
        parts.push(if granted & rt_granted::SCHED_FIFO != 0 {
            format!("SCHED_FIFO {p}")
        } else {
            "SCHED_FIFO refused".into()
        });
    }
    if req.lock_memory {
        parts.push(if granted & rt_granted::MLOCKALL != 0 {
            "mlockall".into()
        } else {
            "mlockall refused".into()
        });
    }
    if parts.is_empty() {
        "no real-time settings asked".into()
    } else {
        parts.join(", ")
    }
}

/// Realtime runs pin to the same cores at SCHED_FIFO: two at once would take each
/// other's deadlines (and spoil each other's measurements). Whoever starts one holds
/// this machine-wide lock for its duration; a second waits, and says so.
pub struct CoreLock(#[allow(dead_code)] std::fs::File);

impl CoreLock {
    pub fn path() -> std::path::PathBuf {
        std::env::temp_dir().join("ccs-realtime.lock")
    }

    pub fn acquire() -> std::io::Result<CoreLock> {
        use std::os::fd::AsRawFd;
        let file = std::fs::OpenOptions::new().create(true).truncate(false).write(true).open(Self::path())?;
        let fd = file.as_raw_fd();
        // SAFETY: flock on a descriptor this struct owns; released when it closes.
        if unsafe { libc::flock(fd, libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            eprintln!("waiting for the realtime run that holds {} to finish", Self::path().display());
            // SAFETY: as above.
            if unsafe { libc::flock(fd, libc::LOCK_EX) } != 0 {
                return Err(std::io::Error::last_os_error());
            }
        }
        Ok(CoreLock(file))
    }
}
