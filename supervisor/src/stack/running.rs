//! A run on the stack from the handshake to the stop: the peers up, the start command,
//! the supervising loop off the critical path (it carries out what [`Supervision`]
//! decides), and the shutdown that says how the run went.

use super::peers::{Peer, Peers};
use super::services::{Outputs, Services};
use super::{ipc, Plan, StackError, StackOptions, StackRun};
use crate::cpu::CpuWindow;
use crate::host_watch::{HostRecord, HostWatch};
use crate::supervision::{RunFacts, Supervision};
use arm_model::links::Kinematics;
use ipc_types::{CommandKind, Reason, RunSummary};
use recording::abort::AbortReason;
use recording::channels::Level;
use recording::latency::LatencyRecorder;
use recording::record::Recorder;
use recording::results::{Outcome, StackTiming};
use std::time::Duration;
use transport::args::CycleMode;
use transport::clock::now_ns;
use transport::inject::Injection;
use transport::RunDomain;

/// Cycles a per-cycle trace keeps beyond the scenario's own (a brake phase, the last
/// states of a stop).
const TRACE_SLACK: usize = 4096;

/// Everything a started run holds.
pub(super) struct Running<'a, const N: usize, const D: usize, K: Kinematics<D, N>> {
    plan: &'a Plan<'a>,
    opts: &'a StackOptions,
    domain: &'a RunDomain,
    services: Services,
    out: Outputs,
    peers: Peers,
    sup: Supervision<N, D, K>,
    recorder: Recorder<N, D, K>,
    latency: LatencyRecorder,
    cpu_window: CpuWindow,
    host_watch: Option<HostWatch>,
    notes: Vec<String>,
    realtime: bool,
    /// How far the obstacle sets run ahead of the plant's last state, cycles.
    window: u64,
    started_ns: u64,
    looked: LastLooked,
    next_progress_ns: u64,
    abort_recorded: bool,
    inject: Injection,
}

impl<'a, const N: usize, const D: usize, K: Kinematics<D, N>> Running<'a, N, D, K> {
    /// Makes the run's services, spawns the peers, waits until both are up, publishes
    /// the first obstacle sets and sends the start command.
    pub(super) fn start(
        plan: &'a Plan<'a>,
        supervision: impl FnOnce(RunFacts, u64) -> Result<Supervision<N, D, K>, StackError>,
        recorder: impl FnOnce() -> Result<Recorder<N, D, K>, StackError>,
        opts: &'a StackOptions,
        domain: &'a RunDomain,
    ) -> Result<Self, StackError> {
        // A test's stall of this process (CCS_INJECT=supervisor:stall-D@row): the peers
        // run on while the supervisor is held in the middle of its loop, between taking
        // a state and handling it, as a busy host (or SIGSTOP) may hold it.
        let inject = Injection::from_env("supervisor")?;
        let node = domain.node("supervisor")?;
        let services = Services::open(&node, domain, plan)?;
        let realtime = opts.mode == CycleMode::Realtime;
        let cores = opts.cores.or(realtime.then_some([0, 1]));
        let mut peers = Peers::spawn(opts, cores, domain)?;
        let mut out = Outputs::on(&services, opts, plan, realtime)?;
        let notes = peers.await_ready(N, &services.state_in, &services.status_in, realtime, domain)?;

        // The obstacle sets run ahead of the plant: far in lockstep (the controller waits
        // for the exact set of each cycle), a cycle or two in realtime (it extrapolates).
        let window: u64 = if realtime { 2 } else { 192 };
        let facts = RunFacts { driver: peers.driver_name, realtime, max_missed: opts.max_missed };
        let mut sup = supervision(facts, now_ns())?;
        out.sets.publish_until(window, &mut sup, &out.commands.wake_controller)?;
        out.heartbeats.tick(now_ns())?;
        let pids = peers.plant.iter().chain([&peers.controller]).map(|p| (p.name, p.pid()));
        let cpu_window = CpuWindow::start(pids.collect::<Vec<_>>());
        // Realtime: the host is watched on the pinned cores, to judge a stop on evidence.
        let host_watch = realtime.then(|| {
            let cores = cores.map_or([None, None], |c| [Some(c[0]), Some(c[1])]);
            let pids = [peers.plant.as_ref().map(Peer::pid), Some(peers.controller.pid())];
            HostWatch::start(cores, [peers.driver_name, "controller"], pids)
        });
        let mut recorder = recorder()?;
        out.commands.send(CommandKind::Start, Reason::None)?;
        recorder.command(0.0, Level::Info, &format!("start {} ({})", plan.name, opts.mode.as_str()));
        let latency = if opts.trace_cycles {
            // Reserved once: the loop never allocates for it.
            LatencyRecorder::with_trace(plan.planned_cycles as usize + TRACE_SLACK)
        } else {
            LatencyRecorder::default()
        };
        let now = now_ns();
        Ok(Running {
            plan,
            opts,
            domain,
            services,
            out,
            peers,
            sup,
            recorder,
            latency,
            cpu_window,
            host_watch,
            notes,
            realtime,
            window,
            started_ns: now,
            looked: LastLooked(now),
            next_progress_ns: now,
            abort_recorded: false,
            inject,
        })
    }

    /// The supervising loop, until the supervision says the run is over.
    pub(super) fn supervise(&mut self) -> Result<(), StackError> {
        let poll = if self.realtime { Duration::from_micros(1000) } else { Duration::from_micros(100) };
        while !self.sup.is_over(now_ns()) {
            std::thread::sleep(poll);
            let now = now_ns();
            self.pass(now)?;
            if self.opts.progress && now >= self.next_progress_ns {
                self.next_progress_ns = now + 250_000_000;
                self.progress();
            }
        }
        if self.opts.progress {
            use std::io::Write as _;
            let _ = writeln!(std::io::stderr());
        }
        Ok(())
    }

    /// One pass of the loop: keep-alive and recording chores, then everything that came
    /// in, each abort it calls for sent on to the controller.
    fn pass(&mut self, now: u64) -> Result<(), StackError> {
        self.out.heartbeats.tick(now)?;
        if let Some(w) = &self.host_watch {
            w.drain(|window| self.recorder.host(window));
        }
        self.recorder.flush_if_due(std::time::Instant::now());
        let mut aborts: [Option<Reason>; 6] = [None; 6];
        // First: had this process itself stopped running (SIGSTOP, starved)? Read the
        // clock afresh: a stop during the chores above (a flush to a slow disk) must be
        // named before the peers' exits that followed from it.
        aborts[4] = self.sup.on_loop_gap(self.looked.gap(now_ns()));
        [aborts[0], aborts[1], aborts[2]] = self.peers_and_signals();
        aborts[3] = self.drain()?;
        if let Some(k) = self.sup.last_seq() {
            aborts[5] = self.out.sets.publish_until(
                k + self.window,
                &mut self.sup,
                &self.out.commands.wake_controller,
            )?;
        }
        for reason in aborts.into_iter().flatten().chain(self.sup.on_tick(now)) {
            // Make sure the controller brakes, if it still can.
            if self.peers.controller.exited().is_none() {
                let _ = self.out.commands.send(CommandKind::Abort, reason);
            }
        }
        if let (Some((why, at)), false) = (self.sup.abort(), self.abort_recorded) {
            self.recorder.command(*at, Level::Warning, &format!("abort: {why}"));
            self.abort_recorded = true;
        }
        Ok(())
    }

    /// The aborts a peer that ended (the controller's, the plant's) or a signal calls for.
    fn peers_and_signals(&mut self) -> [Option<Reason>; 3] {
        let mut aborts = [None; 3];
        if let Some(how) = self.peers.controller.exited() {
            aborts[0] = self.sup.on_peer_exit("controller", how.to_string());
        }
        if let Some(how) = self.peers.plant.as_mut().and_then(|p| p.exited()) {
            aborts[1] = self.sup.on_peer_exit("plant", how.to_string());
        }
        if let Some(signal) = self.opts.interrupt.raised() {
            aborts[2] = self.sup.on_signal(signal);
        }
        aborts
    }

    /// Takes in every controller status, joint state and outside input that came: the
    /// states recorded (and an abort they call for sent at once), the inputs applied.
    /// Returns the abort a status calls for.
    fn drain(&mut self) -> Result<Option<Reason>, StackError> {
        let mut status_abort = None;
        let Services { state_in, status_in, input_in, .. } = &self.services;
        while let Some(s) = status_in.receive().map_err(ipc("reading controller status"))? {
            status_abort = status_abort
                .or(self.sup.on_loop_gap(self.looked.gap(now_ns())))
                .or(self.sup.on_status(&s).abort);
        }
        let period_ns = self.out.commands.terms.period_ns;
        while let Some(s) = state_in.receive().map_err(ipc("reading the joint state"))? {
            self.inject.stall(self.sup.rows());
            let now = now_ns();
            if let Some(reason) = self.sup.on_loop_gap(self.looked.gap(now)) {
                self.out.commands.send(CommandKind::Abort, reason)?;
            }
            let d = self.sup.on_state(&s, now);
            if d.accepted {
                self.latency.record(&s, self.realtime, period_ns);
            }
            if let Some(row) = &d.row {
                self.recorder.push(row);
            }
            if let Some(reason) = d.abort {
                self.out.commands.send(CommandKind::Abort, reason)?;
            }
        }
        while let Some(input) = input_in.receive().map_err(ipc("reading obstacle input"))? {
            match self.sup.on_input(&input, now_ns()) {
                Ok(applied) => self.recorder.input(&applied),
                Err(why) => {
                    self.recorder.input_rejected(self.sup.sim_time_s(), &why, self.sup.input_stats().rejected)
                }
            }
        }
        Ok(status_abort)
    }

    /// A line of progress on stderr; a closed terminal (SIGHUP) must not end the run.
    fn progress(&self) {
        use std::io::Write as _;
        let (sup, t) = (&self.sup, self.sup.timeliness());
        let _ = write!(
            std::io::stderr(),
            "\r{}: t = {:6.2} s / {:.2} s  active = {}  rtt p99 = {:.0} us  misses = {} (longest {} of {} tolerated, worst 100-cycle rate {:.0}%)  overruns = {}   ",
            self.plan.name,
            sup.sim_time_s(),
            self.plan.duration_s,
            sup.latest_active(),
            self.latency.rtt.percentiles().p99,
            sup.deadline_misses(),
            t.longest_miss_streak,
            self.opts.max_missed,
            t.worst_success_rate_100 * 100.0,
            sup.overruns()
        );
    }

    /// Stops the run, publishes its summary while the peers leave (a subscriber, the
    /// Zenoh bridge, has the time they take to read it) and lets them go.
    pub(super) fn shutdown(mut self) -> Result<StackRun<Recorder<N, D, K>>, StackError> {
        let cpu = self.cpu_window.end();
        let host = self.host_watch.take().map(HostWatch::finish);
        if let Some(h) = &host {
            self.sup.explain(h);
        }
        let wall_s = (now_ns() - self.started_ns) as f64 / 1e9;
        let rows = self.recorder.rows();
        self.notes.push(format!(
            "{rows} cycles in {:.1} ms of wall time: {:.0}x real time",
            wall_s * 1e3,
            rows as f64 * self.plan.period_s / wall_s
        ));
        let aborted = self.sup.abort().is_some();
        let _ = self
            .out
            .commands
            .send(CommandKind::Stop, if aborted { Reason::PeerFault } else { Reason::Completed });
        // A peer judged hung will not hear the stop: it is killed at once, the others get
        // time to leave in order.
        let hung = match self.sup.abort() {
            Some((AbortReason::PeerHung { peer, .. }, _)) => Some(*peer),
            // A controller whose core was not taken from it and still did not answer.
            Some((AbortReason::TorqueTimeout(t), _)) if !t.host_kept_it_off() => Some("controller"),
            _ => None,
        };
        let Running { plan, opts, domain, services, mut peers, sup, recorder, latency, mut notes, .. } = self;
        let outcome = Outcome {
            scenario: plan.name.to_string(),
            mode: opts.mode.as_str().into(),
            wait: Some(opts.wait.as_str().into()),
            driver: if peers.plant.is_some() { "sim" } else { "external" }.into(),
            redundancy: plan.redundancy,
            planned_cycles: plan.planned_cycles,
            deadline_misses: sup.deadline_misses(),
            overruns: sup.overruns(),
            latency: Some(latency.summary()),
            run_id: Some(domain.run_id().to_string()),
            obstacle_input: plan.input_ids.is_some().then(|| sup.input_stats().clone()),
            timing: Some(StackTiming {
                max_missed_cycles: opts.max_missed,
                timeliness: sup.timeliness(),
                host: host.as_ref().map(HostRecord::report),
            }),
            bad_sample_after_abort: sup.late_bad_sample().map(str::to_string),
            abort: sup.into_abort(),
        };
        if let Some(late) = &outcome.bad_sample_after_abort {
            notes.push(format!("after the abort: {late}"));
        }
        let summary = serde_json::to_string(&recorder.summary(&outcome, plan.period_s)).ok();
        match summary.and_then(|json| RunSummary::of(&json)) {
            Some(s) => {
                services.summary_out.send_copy(s).map(|_| ()).map_err(ipc("publishing the summary"))?
            }
            None => notes.push("the summary did not fit a RunSummary sample: not published".into()),
        }
        peers.finish(hung);
        Ok(StackRun { outcome, recorded: recorder, latency, cpu, notes })
    }
}

/// When the loop last looked at what came in. A gap since then longer than its peers
/// wait for it means they have given it up, and the supervisor names its own stall
/// before anything that followed from it; it is looked at before every sample too, so a
/// stop that lands in the middle of a pass is not read as its peers' fault.
struct LastLooked(u64);

impl LastLooked {
    /// The gap up to `now`, which becomes the last look.
    fn gap(&mut self, now: u64) -> u64 {
        let gap = now.saturating_sub(self.0);
        self.0 = now;
        gap
    }
}
