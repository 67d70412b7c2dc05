//! The processes and shared memory of a run, as /proc and /dev/shm show them.

use super::*;

/// (comm, ppid, state) of a live pid.
pub(crate) fn stat_of(pid: i32) -> Option<(String, u32, char)> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // pid (comm) state ppid ...: comm may hold spaces, so split at the last ')'.
    let (open, close) = (stat.find('(')?, stat.rfind(')')?);
    let mut rest = stat.get(close + 2..)?.split(' ');
    let state = rest.next()?.chars().next()?;
    let ppid = rest.next()?.parse().ok()?;
    Some((stat.get(open + 1..close)?.to_string(), ppid, state))
}

pub(crate) fn pids() -> Vec<i32> {
    std::fs::read_dir("/proc")
        .map(|d| d.flatten().filter_map(|e| e.file_name().to_string_lossy().parse().ok()).collect())
        .unwrap_or_default()
}

pub(crate) fn child_named(parent: u32, name: &str) -> Option<i32> {
    pids().into_iter().find(|&p| stat_of(p).is_some_and(|(comm, ppid, _)| ppid == parent && comm == name))
}

/// Alive and still the process it was (a reused pid has another name); a zombie is dead.
pub(crate) fn alive(pid: i32, name: &str) -> bool {
    stat_of(pid).is_some_and(|(comm, _, state)| comm == name && state != 'Z' && state != 'X')
}

pub(crate) fn wait_gone(pids: &[i32], names: &[&str], deadline: Instant) -> Option<Instant> {
    loop {
        if pids.iter().zip(names).all(|(&p, n)| !alive(p, n)) {
            return Some(Instant::now());
        }
        if Instant::now() >= deadline {
            return None;
        }
        std::thread::sleep(POLL);
    }
}

pub(crate) fn send(pid: i32, name: &str, sig: i32) -> Result<()> {
    // SAFETY: kill(2) has no memory effects; the pid is a process of this case's run.
    if unsafe { libc::kill(pid, sig) } != 0 {
        bail!("signal {sig} to {name} (pid {pid}): {}", std::io::Error::last_os_error());
    }
    Ok(())
}

pub(crate) fn cmdline(pid: i32) -> Option<String> {
    let raw = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
    Some(String::from_utf8_lossy(&raw).replace('\0', " ").trim().to_string())
}

/// Processes whose command line names the run (supervisor, plant, controller).
pub(crate) fn processes_of_run(run_id: &str) -> Vec<(i32, String)> {
    let me = std::process::id() as i32;
    pids()
        .into_iter()
        .filter(|&p| p != me)
        .filter_map(|p| cmdline(p).filter(|c| c.contains(run_id)).map(|c| (p, c)))
        .collect()
}

pub(crate) fn kill_if_of_run(pid: i32, run_id: &str) {
    // Checked again right before: the pid must still be this run's.
    if cmdline(pid).is_some_and(|c| c.contains(run_id)) {
        let _ = send(pid, "leftover", libc::SIGKILL);
    }
}

pub(crate) fn shm_detail(files: &[String]) -> String {
    if files.is_empty() {
        "none".into()
    } else {
        format!("{} left: {}", files.len(), files.iter().take(4).cloned().collect::<Vec<_>>().join(", "))
    }
}

/// Runs `cmd` with its output to `log`, killed past `limit`.
pub(crate) fn run_bounded(cmd: &mut Command, limit: Duration, log: &Path) -> Result<ExitStatus> {
    let file = log_file(log)?;
    let err = file.try_clone().context("duplicating a log file")?;
    let mut child = cmd.stdin(Stdio::null()).stdout(file).stderr(err).spawn().context("spawning")?;
    let until = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait()? {
            if !status.success() {
                let text = std::fs::read_to_string(log).unwrap_or_default();
                bail!("{}: {}", describe(status), text.lines().last().unwrap_or(""));
            }
            return Ok(status);
        }
        if Instant::now() >= until {
            let _ = child.kill();
            let _ = child.wait();
            bail!("not done within {:.0} s (killed)", limit.as_secs_f64());
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

// --- The soak ----------------------------------------------------------------------
