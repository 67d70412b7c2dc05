#!/usr/bin/env python3
"""A driver for the configuration-control stack, in Python: it simulates the arm that a
scenario file describes and honours the driver contract (docs/driver-guide.md).

    python3 drivers/python/sim_driver.py --scenario scenarios/wrap.toml [--run 000000000001]
        [--mode realtime|lockstep] [--wait sleep|hybrid|spin] [--core N] [--fifo PRIO] [--mlock]

Per cycle k, on absolute deadlines one period apart (the start command's period_ns): publish
JointState{seq k} and wake the controller; wait for JointTorque{seq k} until the
deadline; apply it over the period
(NaN, infinite or over-limit torques never); hold the last good torque for up to the
run's miss tolerance (the start command's max_missed) in a row, then make a safe stop
(no drive torque, joints braked by damping) until a start command; leave on the stop
command.

How it waits, for cycle t_k and for the torque, is its wait strategy (docs/architecture.md, "One cycle";
the Rust side's in transport/src/wait.rs): `sleep` sleeps to t_k and on the driver_wake
event; `hybrid` (the default) sleeps to WAKE_EARLY_NS before t_k and polls the clock from
there, then polls for the torque for TORQUE_POLL_NS (LOCKSTEP_POLL_NS in lockstep)
before it sleeps on the event; `spin` wakes for t_k as hybrid does and polls for the
torque until it comes or its deadline passes. In lockstep a poller yields its core
between looks. Every wait on the event ends at its deadline to within tens of
microseconds: see EventWait.

The heartbeat rule: from the start command on, a driver that hears no new heartbeat from
the supervisor for HEARTBEAT_TIMEOUT_NS (LOCKSTEP_HEARTBEAT_TIMEOUT_NS in lockstep) makes a
safe stop (fault bit SUPERVISOR_TIMEOUT)
and holds it, whatever torques come; only a start command after heartbeats resume
re-arms it. Silent for NO_PROGRESS_NS, with the arm braked to rest, it leaves (exit 1,
named on stderr), so an orphaned driver never runs on forever. Every sample read is
checked: a torque for another arm (links) is rejected, a command with an unknown code or
a seq that does not increase is ignored, a heartbeat that does not advance is no sign
of life.
"""

import argparse
import ctypes
import gc
import math
import os
import select
import sys
import time
import tomllib

import iceoryx2 as iox2
import numpy as np

import ccs_ports
import ccs_wire as w

# How this driver names itself on stderr (a driver built on this one names itself).
NAME = "sim_driver"

TORQUE_PTR = ctypes.POINTER(w.JointTorque)
COMMAND_PTR = ctypes.POINTER(w.RunCommand)
HEARTBEAT_PTR = ctypes.POINTER(w.Heartbeat)
# The simulation step and the publish must fit after the torque arrives.
STEP_BUDGET_NS = 250_000
# How long the driver waits for a start command between two ready states.
READY_POLL_NS = 20_000_000

# The wait strategies (--wait) and their constants: the Rust plant's (transport::wait),
# measured again for CPython on this project's 2-core VM (drivers/python/README.md).
WAITS = ("sleep", "hybrid", "spin")
# hybrid and spin: sleep to this long before t_k, then poll the clock to t_k. A sleep of
# CPython wakes 40-90 us late here (p50; the timer slack is 50 us unless SCHED_FIFO), so
# this starts nearly every cycle on time for a few per cent of a core. spin sleeps here
# too, as the Rust plant does: polling the clock for a whole period at SCHED_FIFO had the
# kernel throttle the driver at 95% of its core (wake lateness p99 42 ms, 657-741 overruns
# in 14 000 cycles, measured), and with a spinning controller on the other core the
# supervisor got no CPU at all: its heartbeats stopped and the run ended at cycle 0.
WAKE_EARLY_NS = 100_000
# hybrid, realtime: how long to poll for the torque after publishing the state before
# sleeping on the event. A controller that polls for the state answers within a compute
# time (microseconds); the window also covers one that was preempted, and a sleep on the
# event would add the wake-up of an idle core (tens of microseconds here) to each cycle.
TORQUE_POLL_NS = 150_000
# hybrid, lockstep: the same window. The controller polls 100 us for the next state
# too, so the torque is usually microseconds away; a wake-up across cores costs more.
LOCKSTEP_POLL_NS = 100_000


class Arm:
    """Thin uniform rods with revolute joints in a horizontal plane (the paper's (25))."""

    def __init__(self, links):
        self.l = [float(x["length_m"]) for x in links]
        self.m = [float(x["mass_kg"]) for x in links]
        self.c = [float(x["friction_nms"]) for x in links]
        self.com = [0.5 * l for l in self.l]
        self.inertia = [m * l * l / 12.0 for m, l in zip(self.m, self.l)]
        self.n = len(self.l)

    def inverse_dynamics(self, q, qd, qdd):
        """Recursive Newton-Euler: H qdd + V (friction excluded)."""
        n = self.n
        ux, uy, alpha, fx, fy = [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n, [0.0] * n
        phi = omega = acc = 0.0
        ax = ay = 0.0
        for i in range(n):
            phi += q[i]
            omega += qd[i]
            acc += qdd[i]
            cx, cy = math.cos(phi), math.sin(phi)
            alx = acc * -cy - omega * omega * cx
            aly = acc * cx - omega * omega * cy
            fx[i] = self.m[i] * (ax + self.com[i] * alx)
            fy[i] = self.m[i] * (ay + self.com[i] * aly)
            ax += self.l[i] * alx
            ay += self.l[i] * aly
            ux[i], uy[i], alpha[i] = cx, cy, acc
        tau = [0.0] * n
        nfx = nfy = moment = 0.0
        for i in reversed(range(n)):
            rcx, rcy = self.com[i] * ux[i], self.com[i] * uy[i]
            rlx, rly = self.l[i] * ux[i], self.l[i] * uy[i]
            moment = self.inertia[i] * alpha[i] + (rcx * fy[i] - rcy * fx[i]) + (rlx * nfy - rly * nfx) + moment
            nfx += fx[i]
            nfy += fy[i]
            tau[i] = moment
        return tau

    def acceleration(self, q, qd, tau):
        n = self.n
        zero = [0.0] * n
        h = np.empty((n, n))
        for j in range(n):
            e = [0.0] * n
            e[j] = 1.0
            h[:, j] = self.inverse_dynamics(q, zero, e)
        bias = self.inverse_dynamics(q, qd, zero)
        rhs = np.array([tau[i] - bias[i] - self.c[i] * qd[i] for i in range(n)])
        return np.linalg.solve(h, rhs)

    def step(self, q, qd, tau, dt):
        """Semi-implicit Euler with the torque held over the step."""
        qdd = self.acceleration(q, qd, tau)
        qd = [qd[i] + dt * qdd[i] for i in range(self.n)]
        q = [q[i] + dt * qd[i] for i in range(self.n)]
        return q, qd


class HeartbeatWatch:
    """When the supervisor was last heard (as transport::heartbeat::HeartbeatWatch)."""

    def __init__(self, lockstep):
        self.last_ns = None
        self.last_seq = None
        self.timeout_ns = w.LOCKSTEP_HEARTBEAT_TIMEOUT_NS if lockstep else w.HEARTBEAT_TIMEOUT_NS

    def arm(self, now_ns):
        """The rule applies from now on: silence counts from here even if none comes."""
        self.last_ns = now_ns if self.last_ns is None else max(self.last_ns, now_ns)

    def heard(self, seq, now_ns):
        # A heartbeat that does not advance (stale or repeated) is no sign of life.
        if self.last_seq is None or seq > self.last_seq:
            self.last_seq = seq
            self.last_ns = now_ns

    def silent_ns(self, now_ns):
        return None if self.last_ns is None else max(0, now_ns - self.last_ns)

    def timed_out(self, now_ns):
        silent = self.silent_ns(now_ns)
        return silent is not None and silent > self.timeout_ns


def at_rest(qd):
    return all(abs(v) < w.AT_REST_RAD_S for v in qd)


def check_torque(tau, n, limits):
    """The fault bit of the first bad value, or 0 when every joint's torque is good
    (`limits`: each joint's)."""
    for t, limit in zip(tau[:n], limits):
        if not math.isfinite(t):
            return w.TORQUE_NOT_FINITE
        if abs(t) > limit:
            return w.TORQUE_OVER_LIMIT
    return 0


class Ports:
    def __init__(self, run):
        self.run = run
        self.node = ccs_ports.node(run, "py-sim-driver")
        try:
            self.state_out = self.topic(run, w.JOINT_STATE, w.JointState).publisher_builder().max_loaned_samples(2).create()
        except Exception as e:
            # joint_state takes one publisher: iceoryx2 refuses a second driver on a run.
            if "ExceedsMaxSupportedPublishers" in repr(e):
                raise SystemExit(f"{NAME}: another driver already publishes joint_state on run {run}") from None
            raise
        self.torque_in = ccs_ports.subscriber(self.topic(run, w.JOINT_TORQUE, w.JointTorque), w.JOINT_TORQUE)
        self.commands = ccs_ports.subscriber(self.topic(run, w.COMMAND, w.RunCommand), w.COMMAND)
        self.heartbeat = ccs_ports.subscriber(self.topic(run, w.HEARTBEAT, w.Heartbeat), w.HEARTBEAT)
        self.last_command_seq = 0
        self.reported_bad_command = False
        self.wake_controller = self.event(run, w.CONTROLLER_WAKE).notifier_builder().create()
        self.wake = EventWait(self.event(run, w.DRIVER_WAKE))

    def topic(self, run, name, payload):
        return ccs_ports.topic(self.node, run, name, payload)

    def event(self, run, name):
        return ccs_ports.event(self.node, run, name)

    def publish(self, state):
        state.published_ns = time.monotonic_ns()
        self.state_out.send_copy(state)
        self.wake_controller.notify()

    def newest_command(self):
        """The newest valid command as (w.CommandKind, the run's terms: (max_missed,
        period_ns)), or (None, None). A command with an unknown code or reason, a tolerance
        over the contract's limit, a period outside its bounds, or a seq that does not
        increase, is ignored and said once."""
        last = (None, None)
        while True:
            sample = self.commands.receive()
            if sample is None:
                return last
            c = ctypes.cast(sample.payload_ptr, COMMAND_PTR).contents
            kind = w.from_wire(w.CommandKind, c.command)
            if (kind is None or w.from_wire(w.Reason, c.reason) is None or c.max_missed > w.MAX_MISSED_LIMIT
                    or not w.MIN_PERIOD_NS <= c.period_ns <= w.MAX_PERIOD_NS or c.seq <= self.last_command_seq):
                if not self.reported_bad_command:
                    self.reported_bad_command = True
                    print(f"{NAME}: ignoring a command: seq {c.seq} (after {self.last_command_seq}), "
                          f"command {c.command}, reason {c.reason}, max_missed {c.max_missed}, "
                          f"period_ns {c.period_ns}", file=sys.stderr)
                continue
            self.last_command_seq = c.seq
            last = (kind, (c.max_missed, c.period_ns))

    def hear(self, watch, now_ns):
        """Feeds every heartbeat that came to `watch`."""
        while True:
            sample = self.heartbeat.receive()
            if sample is None:
                return
            watch.heard(ctypes.cast(sample.payload_ptr, HEARTBEAT_PTR).contents.seq, now_ns)

    def take_torque(self, seq):
        """The torque computed from state `seq` if it came (older ones are dropped)."""
        found = None
        while True:
            sample = self.torque_in.receive()
            if sample is None:
                return found
            # A direct cast: Sample.payload() costs tens of microseconds per call.
            t = ctypes.cast(sample.payload_ptr, TORQUE_PTR).contents
            if t.seq == seq:
                found = (list(t.tau), t.links, t.published_ns - t.received_ns)

    def wait_torque(self, seq, until_ns, poll_until_ns, yield_cpu):
        """The torque computed from state `seq`, or None by `until_ns`. Polls for it
        without sleeping until `poll_until_ns` (giving the core away between looks if
        `yield_cpu`), then sleeps on the event between looks."""
        while True:
            found = self.take_torque(seq)
            if found is not None:
                return found
            now = time.monotonic_ns()
            if now >= until_ns:
                return None
            if now < poll_until_ns:
                if yield_cpu:
                    os.sched_yield()
                continue
            # Drained only before a sleep: a notification left by a sample that a poll
            # took would end the sleep at once. Look again after draining: a torque that
            # came between the last look and the drain lost its wake-up.
            self.wake.drain()
            found = self.take_torque(seq)
            if found is not None:
                return found
            self.wake.sleep_until(until_ns)


class EventWait:
    """The driver_wake listener, slept on with a deadline below a millisecond.

    iceoryx2's Python binding 0.10.0 has no Listener.file_descriptor() (the Rust side's
    transport::wait polls that descriptor), and what it has does not end on time:
    Listener.timed_wait rests on a socket receive timeout, which the kernel rounds up to
    its tick (asked for 100-850 us it slept 8.0 ms), and a WaitSet's timeout to whole
    milliseconds (1.1-1.25 ms for the same). A listener of iceoryx2 0.10 on Linux is a Unix
    datagram socket, though: the one socket its creation opens, found here in
    /proc/self/fd and proven by a notification to itself, and select() on it ends within
    tens of microseconds of its timeout. Should that not work, a WaitSet stands in
    (deadlines then overshoot by up to a millisecond), and the driver says so.
    """

    def __init__(self, service):
        before = open_fds()
        self.listener = service.listener_builder().create()
        self.fd = self.own_socket(service, open_fds() - before)
        self.waitset = None
        if self.fd is None:
            print(f"{NAME}: no file descriptor for the driver_wake listener; waiting in a WaitSet, "
                  "whose deadlines overshoot by up to 1 ms", file=sys.stderr)
            self.waitset = (iox2.WaitSetBuilder.new().signal_handling_mode(iox2.SignalHandlingMode.Disabled)
                            .create(iox2.ServiceType.Ipc))
            self.guard = self.waitset.attach_notification(self.listener)

    def own_socket(self, service, new_fds):
        sockets = [fd for fd in new_fds if fd_target(fd).startswith("socket:")]
        if len(sockets) != 1:
            return None
        fd = sockets[0]
        # Proof: a notification makes it readable and a drain empties it again.
        self.drain()
        notifier = service.notifier_builder().create()
        notifier.notify()
        readable = bool(select.select([fd], [], [], 0.1)[0])
        self.drain()
        empty = not select.select([fd], [], [], 0)[0]
        notifier.delete()
        return fd if readable and empty else None

    def drain(self):
        """Drops the notifications already queued."""
        self.listener.try_wait()

    def sleep_until(self, until_ns):
        """Sleeps until a notification is queued or until `until_ns` (monotonic),
        whichever is first; drains what woke it. The caller looks again either way."""
        left = until_ns - time.monotonic_ns()
        if left <= 0:
            return
        if self.fd is not None:
            if select.select([self.fd], [], [], left / 1e9)[0]:
                self.drain()
        else:
            self.waitset.wait_and_process_with_timeout(iox2.Duration.from_nanos(left))
            self.drain()


def open_fds():
    return {int(f) for f in os.listdir("/proc/self/fd")}


def fd_target(fd):
    try:
        return os.readlink(f"/proc/self/fd/{fd}")
    except OSError:  # the descriptor listdir itself had open
        return ""


def wake_at(due_ns, wait):
    """Returns at `due_ns`, not before: sleep sleeps to it; hybrid and spin sleep to
    WAKE_EARLY_NS before it and poll the clock from there."""
    sleep_to = due_ns if wait == "sleep" else due_ns - WAKE_EARLY_NS
    now = time.monotonic_ns()
    if sleep_to > now:
        time.sleep((sleep_to - now) / 1e9)
    while time.monotonic_ns() < due_ns:
        pass


def torque_poll_until(wait, lockstep, published_ns, until_ns):
    """Until when the torque is polled for before the driver sleeps on the event."""
    if wait == "spin":
        return until_ns
    if wait == "hybrid":
        return published_ns + (LOCKSTEP_POLL_NS if lockstep else TORQUE_POLL_NS)
    return 0


def main(arm_of=None, description=__doc__.splitlines()[0], arguments=None):
    """The driver's command line (`arguments(ap)` adds a derived driver's own) and its run."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--scenario", required=True, help="scenario TOML file (the arm is read from it)")
    ap.add_argument("--run", default="000000000001", help="the run id the supervisor uses (12 hex digits)")
    ap.add_argument("--mode", choices=["realtime", "lockstep"], default="realtime",
                    help="realtime: 1 ms absolute deadlines; lockstep: each cycle as soon as its torque came")
    ap.add_argument("--wait", choices=WAITS, default="hybrid",
                    help="sleep: on the clock and the event; hybrid: sleep to shortly before, poll a bounded "
                         "window, then the event; spin: poll for the torque, never sleep on it (a core)")
    ap.add_argument("--core", type=int, help="pin to this core")
    ap.add_argument("--fifo", type=int, help="ask for SCHED_FIFO at this priority")
    ap.add_argument("--mlock", action="store_true", help="ask for mlockall: no page faults in the loop")
    if arguments is not None:
        arguments(ap)
    args = ap.parse_args()
    code = drive(args, arm_of or planar_arm)
    # drive's node is gone with its frame (no reference cycles hold it).
    ccs_ports.remove_leftovers(args.run)
    return code


def planar_arm(scenario, path):
    """The arm of a planar scenario; None, said in one line, for a spatial one."""
    if "urdf" in scenario.get("arm", {}):
        # A spatial arm needs rigid-body dynamics from its URDF, which this port of the
        # planar plant does not have: refuse in one line rather than fail half-way.
        print(f"{NAME}: {path} is a spatial arm's scenario (arm.urdf); this driver "
              "simulates planar arms only: drive it with the Rust plant (--driver sim)", file=sys.stderr)
        return None
    return Arm(scenario["arm"]["links"])


def drive(args, arm_of=planar_arm):
    """The driver contract's duties over `arm_of(scenario, path)`'s arm: anything with `n`
    joints and `step(q, qd, tau, dt) -> (q, qd)` over one period with the torque held
    (None: the scenario cannot be driven, already said).

    An arm may also have an `onlooker`, which looks at every cycle from outside the
    contract (the MuJoCo driver's clearance): `listen(ports)` once the ports are open,
    `observe(k, q, dt)` after cycle k's step (off the torque's path), `finish(args)` when
    the driver leaves."""

    granted = 0
    if args.core is not None:
        try:
            os.sched_setaffinity(0, {args.core})
            granted |= 1
        except OSError as e:
            print(f"{NAME}: core {args.core} refused: {e}", file=sys.stderr)
    if args.fifo is not None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.fifo))
            granted |= 2
        except OSError as e:
            print(f"{NAME}: SCHED_FIFO refused: {e}", file=sys.stderr)
    if args.mlock:
        libc = ctypes.CDLL(None, use_errno=True)
        MCL_CURRENT, MCL_FUTURE = 1, 2
        if libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0:
            granted |= 4
        else:
            print(f"{NAME}: mlockall refused: errno {ctypes.get_errno()}", file=sys.stderr)

    with open(args.scenario, "rb") as f:
        scenario = tomllib.load(f)
    arm = arm_of(scenario, args.scenario)
    if arm is None:
        return 2
    ports = Ports(args.run)
    onlooker = getattr(arm, "onlooker", None)
    if onlooker is not None:
        onlooker.listen(ports)
    try:
        return cycle(args, scenario, arm, ports, onlooker, granted)
    finally:
        if onlooker is not None:
            onlooker.finish(args)


def cycle(args, scenario, arm, ports, onlooker, granted):
    """Ready until the start command, then the run's cycles until the stop command (or
    until the supervisor is gone); the exit code."""
    # One limit per joint: the arm's own (a spatial arm's URDF efforts), else the scenario's.
    limit = getattr(arm, "torque_limits", None) or [float(scenario["arm"]["torque_limit_nm"])] * arm.n
    brake = float(scenario["arm"]["brake_damping_nms"])
    n = arm.n
    q = [float(x) for x in scenario["arm"]["theta0"]]
    qd = [0.0] * n
    state = w.JointState(links=n, status=w.READY, rt_granted=granted)
    state.q[:n] = q

    # Ready until the start command. A supervisor that was heard and then fell silent for
    # NO_PROGRESS_NS is gone: leave (the arm is at rest).
    watch = HeartbeatWatch(args.mode == "lockstep")
    while True:
        ports.publish(state)
        ports.wake.sleep_until(time.monotonic_ns() + READY_POLL_NS)
        c, terms = ports.newest_command()
        now = time.monotonic_ns()
        ports.hear(watch, now)
        if c == w.START:
            # The run's terms: torques missing for more cycles than max_missed in a row
            # make a safe stop; the period paces the cycles as it steps the arm, for the
            # whole run (a 2 ms run goes at 500 Hz, not twice as fast as real time).
            max_missed, period_ns = terms
            period_s = period_ns / 1e9
            break
        if c == w.STOP:
            return 0
        silent = watch.silent_ns(now)
        if silent is not None and silent >= w.NO_PROGRESS_NS:
            print(f"{NAME}: no heartbeat from the supervisor for {silent / 1e9:.1f} s before the start "
                  "command: leaving", file=sys.stderr)
            return 1

    # The loop makes no reference cycles: without the cyclic collector it has no pauses.
    gc.collect()
    gc.freeze()
    gc.disable()
    start_ns = time.monotonic_ns()
    # Silence counts from the start command even if no heartbeat ever comes.
    watch.arm(start_ns)
    orphaned = False
    braking_cycles = 0
    applied = [0.0] * n
    last_good = [0.0] * n
    misses_in_row = 0
    safe_stop = False
    faults = 0
    deadline_misses = 0
    overruns = 0  # cycles this driver itself started more than a period late
    prev_rtt = prev_compute = 0
    realtime = args.mode == "realtime"
    prev_start = start_ns
    k = 0
    while True:
        if realtime:
            due = start_ns + k * period_ns
            wake_at(due, args.wait)
        elif safe_stop and at_rest(qd):
            # Lockstep, safe-stopped and at rest: idle at one cycle a period (as the Rust
            # plant's Pacing::Idle), not at full speed, nor to a schedule lockstep never
            # kept. Braking to rest runs at full speed and is recorded like any cycle.
            due = 0
            time.sleep(max(0, prev_start + period_ns - time.monotonic_ns()) / 1e9)
        else:
            due = 0
        woke = time.monotonic_ns()
        prev_start = woke
        c, terms = ports.newest_command()
        if c == w.STOP:
            state.status = w.STOPPED
            ports.publish(state)
            return 0
        ports.hear(watch, woke)
        alive = not watch.timed_out(woke)
        # A start re-arms a safe stop; after a heartbeat timeout, only once they resumed.
        if c == w.START and safe_stop and alive:
            safe_stop, orphaned, misses_in_row, last_good = False, False, 0, [0.0] * n
            max_missed = terms[0]
        if not alive and not orphaned:
            orphaned = safe_stop = True
            faults |= w.SUPERVISOR_TIMEOUT
            print(f"{NAME}: no heartbeat from the supervisor for {watch.silent_ns(woke) // 1_000_000} ms: "
                  "safe stop, held until a start command after heartbeats resume", file=sys.stderr)
        braking_cycles = braking_cycles + 1 if safe_stop else 0
        silent = watch.silent_ns(woke)
        if orphaned and silent >= w.NO_PROGRESS_NS and (at_rest(qd) or braking_cycles * period_s >= w.MAX_BRAKING_S):
            print(f"{NAME}: the supervisor has been silent for {silent / 1e9:.1f} s; braked the arm to rest "
                  f"in {braking_cycles * period_s:.3f} s: leaving", file=sys.stderr)
            return 1

        state.seq = k
        state.sim_time_s = k * period_s
        state.due_ns = due
        state.q[:n] = q
        state.qd[:n] = qd
        state.tau_applied[:n] = applied
        state.prev_rtt_ns = prev_rtt
        state.prev_compute_ns = prev_compute
        state.wake_lateness_ns = max(0, woke - due) if realtime else 0
        state.deadline_misses = deadline_misses
        if realtime and woke - due > period_ns:
            overruns += 1
        state.overruns = overruns
        state.status = w.SAFE_STOP if safe_stop else (w.HOLDING if misses_in_row else w.RUNNING)
        state.faults = faults
        ports.publish(state)

        if safe_stop:
            until = time.monotonic_ns()
        elif realtime:
            # The controller's budget runs from when it got the state: after a stall of
            # the driver itself, catching up must not turn into instant misses.
            until = max(due, state.published_ns) + period_ns - STEP_BUDGET_NS
        else:
            until = time.monotonic_ns() + w.LOCKSTEP_TORQUE_TIMEOUT_NS
        poll_until = torque_poll_until(args.wait, not realtime, state.published_ns, until)
        # In lockstep a poller yields between looks: driver, controller and supervisor
        # share the cores, and one that keeps its core while the peer it waits for sits in
        # the run queue behind it stalls both. In realtime each has a core of its own.
        got = ports.wait_torque(k, until, poll_until, yield_cpu=not realtime)
        held = time.monotonic_ns()
        good = None
        if got is None and not safe_stop:
            # A safe-stopped driver expects no torque: nothing is late.
            deadline_misses += 1
            faults |= w.DEADLINE_MISS
        if got is not None:
            tau, links, compute = got
            bad = w.TORQUE_MALFORMED if links != n else check_torque(tau, n, limit)
            faults |= bad
            if not bad:
                good = tau[:n]
        prev_rtt = held - state.published_ns if got is not None else 0
        prev_compute = max(0, got[2]) if got is not None else 0

        if not safe_stop and good is not None:
            last_good, misses_in_row, applied = good, 0, good
        elif not safe_stop and misses_in_row < max_missed and not (got is None and not realtime):
            # In lockstep a torque that never came (LOCKSTEP_TORQUE_TIMEOUT_NS) is not
            # bridged: holding an old one would make the rows depend on the host.
            misses_in_row += 1
            applied = last_good
        else:
            if not safe_stop:
                faults |= w.CONTROLLER_TIMEOUT
            safe_stop = True
            applied = [-brake * v for v in qd]
        stepped_from = q
        q, qd = arm.step(q, qd, applied, period_s)
        if onlooker is not None:
            onlooker.observe(k, stepped_from, period_s)
        k += 1


if __name__ == "__main__":
    sys.exit(main())
