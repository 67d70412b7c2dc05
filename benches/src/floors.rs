//! The floors of this machine, measured beside the stack in the same run
//! (docs/architecture.md, "Performance targets"): what a 1 ms loop and a ping-pong of
//! the stack's own payloads cost with nothing else in them.
//!
//! Every floor is a periodic leader (core 0) on absolute 1 ms deadlines; the ping-pongs
//! have a follower process (core 1) that answers each `JointState` with a
//! `JointTorque` and computes nothing.

use ipc_types::{service, JointState, JointTorque};
use recording::latency::{CycleSample, Series};
use std::io::{Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::Path;
use std::time::Duration;
use supervisor::cpu::{CpuWindow, PeerCpu};
use transport::clock::{now_ns, sleep_until_ns};
use transport::host::{self, CoreTimes, SchedStat};
use transport::wait::{EventWait, Plan};
use transport::{ports, RunDomain};

pub const PERIOD_NS: u64 = 1_000_000;
/// A torque later than this after its state is a deadline miss, as in the plant.
pub const DEADLINE_NS: u64 = 900_000;
/// `JointState::seq` that tells a follower to leave.
pub const STOP_SEQ: u64 = u64::MAX;

/// What one floor measured.
pub struct Floor {
    pub rtt: Option<Series>,
    pub wake_lateness: Series,
    /// Ping-pongs: answers later than the deadline. Empty loop: cycles it overran.
    pub misses: u64,
    /// Every cycle, in order (reserved before the loop: recording never allocates).
    pub cycles: Vec<CycleSample>,
    /// CPU time of the leader (this process) and the follower over the cycles.
    pub cpu: Vec<PeerCpu>,
    /// What the host took over the cycles.
    pub host: HostTaken,
}

/// The cores the floors' leader and follower are pinned to, as the stack's plant and
/// controller are.
pub const CORES: [usize; 2] = [0, 1];

/// What the host took from a series over its cycling: steal on the pinned cores (the
/// hypervisor ran something else there), and each process's time runnable but waiting
/// for its CPU (this machine's other tasks had it). Where a stall came from, beside
/// the latencies it caused.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct HostTaken {
    /// [`CORES`]' busy, idle and steal time over the window.
    pub cores: [CoreTimes; 2],
    /// (process, ns waiting for its CPU), for each one whose schedstat could be read.
    pub run_delay: Vec<(String, u64)>,
}

impl HostTaken {
    /// Between two readings of `/proc/stat` (a missing core counts nothing).
    pub fn cores_between(before: &[CoreTimes], after: &[CoreTimes]) -> [CoreTimes; 2] {
        CORES.map(|c| match (after.get(c), before.get(c)) {
            (Some(a), Some(b)) => a.since(b),
            _ => CoreTimes::default(),
        })
    }

    /// Adds the next slice of the same series.
    pub fn merge(&mut self, other: &HostTaken) {
        for (have, more) in self.cores.iter_mut().zip(&other.cores) {
            have.busy_ns += more.busy_ns;
            have.idle_ns += more.idle_ns;
            have.steal_ns += more.steal_ns;
        }
        for (who, ns) in &other.run_delay {
            match self.run_delay.iter_mut().find(|(w, _)| w == who) {
                Some((_, have)) => *have += ns,
                None => self.run_delay.push((who.clone(), *ns)),
            }
        }
    }
}

/// Readings at the start of a floor's cycling, taken on the leader's thread (whose own
/// schedstat is the leader's); [`HostSpan::end`], on the same thread, reads again.
struct HostSpan {
    cores: Vec<CoreTimes>,
    leader: Option<SchedStat>,
    follower: Option<(u32, SchedStat)>,
}

impl HostSpan {
    fn start(follower: Option<u32>) -> HostSpan {
        HostSpan {
            cores: host::core_times().unwrap_or_default(),
            leader: host::thread_sched_stat().ok(),
            follower: follower.and_then(|pid| Some((pid, host::sched_stat(pid).ok()?))),
        }
    }

    fn end(&self) -> HostTaken {
        let cores = HostTaken::cores_between(&self.cores, &host::core_times().unwrap_or_default());
        let mut run_delay = Vec::new();
        if let (Some(from), Ok(to)) = (self.leader, host::thread_sched_stat()) {
            run_delay.push(("leader".to_string(), to.since(&from).run_delay_ns));
        }
        if let Some((pid, from)) = self.follower {
            if let Ok(to) = host::sched_stat(pid) {
                run_delay.push(("follower".to_string(), to.since(&from).run_delay_ns));
            }
        }
        HostTaken { cores, run_delay }
    }
}

/// The longest stretch a periodic loop was away: between two consecutive cycles'
/// wake-ups (due + wake lateness), the wall time and how much of it was beyond their
/// due times' spacing (a period when no cycle was skipped).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Gap {
    pub wall_ns: u64,
    pub beyond_period_ns: u64,
    /// The `seq` of the cycle that ended it.
    pub cycle: u64,
}

/// The [`Gap`] of `cycles` longest beyond its period; `None` with fewer than two
/// cycles on a schedule (lockstep's are due at 0).
pub fn longest_gap(cycles: &[CycleSample]) -> Option<Gap> {
    cycles
        .windows(2)
        .filter(|w| w[0].due_ns > 0 && w[1].due_ns > w[0].due_ns)
        .map(|w| {
            let woke = |c: &CycleSample| c.due_ns.saturating_add(c.wake_lateness_ns);
            let wall_ns = woke(&w[1]).saturating_sub(woke(&w[0]));
            Gap {
                wall_ns,
                beyond_period_ns: wall_ns.saturating_sub(w[1].due_ns - w[0].due_ns),
                cycle: w[1].seq,
            }
        })
        .max_by_key(|g| (g.beyond_period_ns, g.wall_ns))
}

/// The leader is this process; the follower, if any, the child that answers.
fn cpu_window(follower: Option<u32>) -> CpuWindow {
    CpuWindow::start(
        [("leader", std::process::id())].into_iter().chain(follower.map(|pid| ("follower", pid))),
    )
}

/// How a follower waits for the next state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Waiting {
    /// Sleeps on an iceoryx2 event, like the controller.
    Event,
    /// Polls `receive()` in a loop.
    Busy,
}

/// A cyclictest-style empty 1 ms loop: wake lateness only.
pub fn empty_loop(cycles: u64) -> Floor {
    let mut wake = Series::new("wake_lateness");
    let mut overruns = 0;
    let mut trace = Vec::with_capacity(cycles as usize);
    let cpu = cpu_window(None);
    let host = HostSpan::start(None);
    let start = now_ns() + PERIOD_NS;
    for k in 0..cycles {
        let due = start + k * PERIOD_NS;
        sleep_until_ns(due);
        let late = now_ns().saturating_sub(due);
        let overrun = late >= PERIOD_NS;
        overruns += u64::from(overrun);
        wake.record(late);
        trace.push(CycleSample {
            seq: k,
            due_ns: due,
            wake_lateness_ns: late,
            overrun,
            ..Default::default()
        });
    }
    Floor {
        rtt: None,
        wake_lateness: wake,
        misses: overruns,
        cycles: trace,
        cpu: cpu.end(),
        host: host.end(),
    }
}

/// The periodic leader of every ping-pong: cycle k is due at start + k ms (absolute
/// deadlines); `exchange(k, deadline_ns)` sends state k and returns when its answer came
/// (`None`: not by the deadline). An answer after the deadline, or none, is a miss; rtt
/// is corrected for coordinated omission.
fn ping_pong_leader(
    cycles: u64,
    follower: Option<u32>,
    mut exchange: impl FnMut(u64, u64) -> anyhow::Result<Option<u64>>,
) -> anyhow::Result<Floor> {
    let (mut rtt, mut wake) = (Series::new("rtt"), Series::new("wake_lateness"));
    let mut misses = 0;
    let mut trace = Vec::with_capacity(cycles as usize);
    let cpu = cpu_window(follower);
    let host = HostSpan::start(follower);
    let start = now_ns() + PERIOD_NS;
    for k in 1..=cycles {
        let due = start + k * PERIOD_NS;
        sleep_until_ns(due);
        let published = now_ns();
        let late = published.saturating_sub(due);
        wake.record(late);
        let deadline = published.max(due) + DEADLINE_NS;
        let answered = exchange(k, deadline)?;
        let missed = answered.is_none_or(|t| t > deadline);
        misses += u64::from(missed);
        let took = answered.map(|t| t.saturating_sub(published));
        if let Some(took) = took {
            rtt.record_periodic(took, PERIOD_NS);
        }
        trace.push(CycleSample {
            seq: k,
            due_ns: due,
            wake_lateness_ns: late,
            rtt_ns: took,
            compute_ns: None,
            missed,
            overrun: late >= PERIOD_NS,
        });
    }
    let (cpu, host) = (cpu.end(), host.end());
    Ok(Floor { rtt: Some(rtt), wake_lateness: wake, misses, cycles: trace, cpu, host })
}

/// A follower's answer: the torque for the state's cycle, computing nothing.
fn answer(s: &JointState) -> JointTorque {
    let now = now_ns();
    JointTorque { seq: s.seq, received_ns: now, published_ns: now, links: 4, ..Default::default() }
}

fn state(seq: u64) -> JointState {
    JointState { seq, links: 4, published_ns: now_ns(), ..Default::default() }
}

/// Leader and follower open the same services at the same moment, and iceoryx2's
/// open_or_create can then fail (`DoesNotExist` while the other side is still creating
/// one): the ports are opened again until they are, for a while.
fn retrying<T>(mut open: impl FnMut() -> anyhow::Result<T>) -> anyhow::Result<T> {
    let until = now_ns() + 10_000_000_000;
    loop {
        match open() {
            Ok(ports) => return Ok(ports),
            Err(e) if now_ns() >= until => return Err(e.context("opening the ping-pong's services")),
            Err(_) => std::thread::sleep(Duration::from_millis(5)),
        }
    }
}

/// The leader of an iceoryx2 ping-pong over the stack's services and QoS; `follower` is
/// the answering process, whose CPU time is read too.
pub fn iceoryx2_leader(
    domain: &RunDomain,
    cycles: u64,
    waiting: Waiting,
    follower: Option<u32>,
) -> anyhow::Result<Floor> {
    let node = domain.node("floor-leader")?;
    let (out, back, wake_peer, woken) = retrying(|| {
        Ok((
            ports::publisher(&node, domain, service::JOINT_STATE)?,
            ports::subscriber(&node, domain, service::JOINT_TORQUE)?,
            ports::notifier(&node, domain, service::CONTROLLER_WAKE)?,
            ports::listener(&node, domain, service::DRIVER_WAKE)?,
        ))
    })?;
    // Wait until the follower's subscriber is connected: it answers seq 0 pings.
    let until = now_ns() + 10_000_000_000;
    'ready: loop {
        out.send_copy(state(0)).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let _ = wake_peer.notify();
        std::thread::sleep(Duration::from_millis(5));
        while let Some(t) = back.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            if t.seq == 0 {
                break 'ready;
            }
        }
        anyhow::ensure!(now_ns() < until, "the ping-pong follower did not answer");
    }
    let _ = woken.try_wait(|_| {});
    // The stack's own event wait: a nanosecond deadline (Listener::timed_wait rounds a
    // sub-millisecond timeout up to the kernel's tick), drained only before it sleeps.
    let event = EventWait::new(&woken);

    let floor = ping_pong_leader(cycles, follower, |k, deadline| {
        out.send_copy(state(k)).map_err(|e| anyhow::anyhow!("{e:?}"))?;
        let _ = wake_peer.notify();
        let mut got = false;
        let mut answered = || -> anyhow::Result<bool> {
            while let Some(t) = back.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
                got |= t.seq == k;
            }
            Ok(got)
        };
        // Event: sleep as the stack's sleep mode does; busy: poll up to the deadline.
        let poll_until = if waiting == Waiting::Busy { deadline } else { 0 };
        Ok(event.wait_for(Plan::polling(poll_until), deadline, &mut answered)?.then(now_ns))
    })?;
    out.send_copy(state(STOP_SEQ)).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let _ = wake_peer.notify();
    Ok(floor)
}

/// The follower of an iceoryx2 ping-pong: answers every state with a torque.
pub fn iceoryx2_follower(domain: &RunDomain, waiting: Waiting) -> anyhow::Result<()> {
    let node = domain.node("floor-follower")?;
    let (states, out, wake_peer, woken) = retrying(|| {
        Ok((
            ports::subscriber(&node, domain, service::JOINT_STATE)?,
            ports::publisher(&node, domain, service::JOINT_TORQUE)?,
            ports::notifier(&node, domain, service::DRIVER_WAKE)?,
            ports::listener(&node, domain, service::CONTROLLER_WAKE)?,
        ))
    })?;
    let parent = std::os::unix::process::parent_id();
    let event = EventWait::new(&woken);
    loop {
        if waiting == Waiting::Event {
            let until = now_ns() + 100_000_000;
            event.wait_for(Plan::polling(0), until, || {
                states.has_samples().map_err(|e| anyhow::anyhow!("{e:?}"))
            })?;
        }
        while let Some(s) = states.receive().map_err(|e| anyhow::anyhow!("{e:?}"))? {
            if s.seq == STOP_SEQ {
                return Ok(());
            }
            out.send_copy(answer(&s)).map_err(|e| anyhow::anyhow!("{e:?}"))?;
            let _ = wake_peer.notify();
        }
        if std::os::unix::process::parent_id() != parent {
            return Ok(());
        }
        if waiting == Waiting::Busy {
            std::hint::spin_loop();
        }
    }
}

fn as_bytes<T: Copy>(v: &T) -> &[u8] {
    // SAFETY: T is one of the repr(C) wire types: plain data, no padding.
    unsafe { core::slice::from_raw_parts((v as *const T).cast::<u8>(), core::mem::size_of::<T>()) }
}

fn from_bytes<T: Copy + Default>(b: &[u8]) -> T {
    let mut v = T::default();
    // SAFETY: as above; `b` holds exactly size_of::<T>() bytes written by as_bytes.
    unsafe {
        core::ptr::copy_nonoverlapping(b.as_ptr(), (&mut v as *mut T).cast::<u8>(), core::mem::size_of::<T>())
    };
    v
}

/// The leader of a Unix-domain-socket ping-pong: what a user would otherwise write.
pub fn uds_leader(listener: UnixListener, cycles: u64, follower: Option<u32>) -> anyhow::Result<Floor> {
    listener.set_nonblocking(false)?;
    let (mut sock, _) = listener.accept()?;
    let mut buf = [0u8; core::mem::size_of::<JointTorque>()];
    let floor = ping_pong_leader(cycles, follower, |k, _deadline| {
        sock.write_all(as_bytes(&state(k)))?;
        sock.read_exact(&mut buf)?;
        let t: JointTorque = from_bytes(&buf);
        anyhow::ensure!(t.seq == k, "the UDS follower answered {} to {k}", t.seq);
        Ok(Some(now_ns()))
    })?;
    sock.write_all(as_bytes(&state(STOP_SEQ)))?;
    Ok(floor)
}

pub fn uds_follower(path: &Path) -> anyhow::Result<()> {
    let mut sock = UnixStream::connect(path)?;
    let mut buf = [0u8; core::mem::size_of::<JointState>()];
    loop {
        sock.read_exact(&mut buf)?;
        let s: JointState = from_bytes(&buf);
        if s.seq == STOP_SEQ {
            return Ok(());
        }
        sock.write_all(as_bytes(&answer(&s)))?;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cycle(seq: u64, due_ms: u64, late_us: u64) -> CycleSample {
        CycleSample {
            seq,
            due_ns: due_ms * 1_000_000,
            wake_lateness_ns: late_us * 1000,
            ..Default::default()
        }
    }

    #[test]
    fn the_longest_gap_is_the_stall_beyond_the_period() {
        // On time, then a 4.5 ms stall: cycle 3 wakes 4.5 ms late, 4 to 7 at once behind it.
        let cycles = [
            cycle(1, 10, 40),
            cycle(2, 11, 40),
            cycle(3, 12, 4500),
            cycle(4, 13, 3510),
            cycle(5, 14, 2520),
            cycle(6, 15, 60),
        ];
        let g = longest_gap(&cycles).expect("cycles on a schedule");
        assert_eq!(g, Gap { wall_ns: 5_460_000, beyond_period_ns: 4_460_000, cycle: 3 });
        // A skipped seq (a cycle not traced) spaces its neighbours two periods apart.
        let skipped = [cycle(1, 10, 40), cycle(3, 12, 50)];
        assert_eq!(longest_gap(&skipped).map(|g| g.beyond_period_ns), Some(10_000));
        assert_eq!(longest_gap(&cycles[..1]), None);
        assert_eq!(longest_gap(&[cycle(0, 0, 0), cycle(1, 0, 0)]), None, "lockstep has no schedule");
    }

    #[test]
    fn host_figures_of_slices_add_up() {
        let core = |steal| CoreTimes { busy_ns: 10, idle_ns: 80, steal_ns: steal };
        let mut a = HostTaken { cores: [core(10), core(0)], run_delay: vec![("leader".into(), 5)] };
        let b = HostTaken {
            cores: [core(10), core(10)],
            run_delay: vec![("leader".into(), 7), ("follower".into(), 3)],
        };
        a.merge(&b);
        assert_eq!(a.cores[0], CoreTimes { busy_ns: 20, idle_ns: 160, steal_ns: 20 });
        assert_eq!(a.cores[0].steal_share(), Some(0.1));
        assert_eq!(a.run_delay, vec![("leader".to_string(), 12), ("follower".to_string(), 3)]);
        let before = [core(5), core(5)];
        let after = [core(9)];
        // Core 1 missing from the later reading (offline) counts nothing.
        assert_eq!(
            HostTaken::cores_between(&before, &after),
            [CoreTimes { busy_ns: 0, idle_ns: 0, steal_ns: 4 }, CoreTimes::default()]
        );
    }
}
