//! The supervisor's decisions over a three-process run, as a state machine fed samples,
//! peer exits, signals and clock ticks (docs/architecture.md, "One cycle" and "Faults and bad input"). It owns no port and no
//! file: `stack/running.rs` feeds it what it reads and carries out what it returns, and the
//! tests feed it recorded and fuzzed sample streams.
//!
//! What it decides: which rows are complete (row k when state k+1 brings the torque
//! applied after k), when c > r aborts, which peer to blame for a fault, when a sample
//! is bad (every sample from another process is validated), when a silent peer counts
//! as hung, and when the run is over.

use crate::host_watch::HostRecord;
use crate::obstacle_input::ObstacleFeed;
use arm_model::kinematics::PlanarArm;
use arm_model::links::Kinematics;
use arm_model::monitor::SafetyMonitor;
use arm_model::obstacle::ObstacleList;
use arm_model::scenario::Scenario;
use arm_model::spatial::SpatialArm;
use arm_model::spatial_scenario::SpatialScenario;
use ipc_types::{
    contract, driver_fault, ControllerStatus, DriverStatus, JointState, ObstacleInput, Reason, MAX_OBSTACLES,
};
use recording::abort::{AbortReason, GapSeen, TorqueTimeout};
use recording::channels::CycleLatency;
use recording::input::{AppliedInput, InputStats, Rejection};
use recording::record::Row;
use recording::timeliness::{StateTiming, Timeliness, TimelinessTracker};
use transport::convert::joints;
use transport::signals::Signal;
use transport::validate::{SeqRule, StateCheck, StatusCheck};

/// After a bad sample from the driver nothing it says is trusted: the run ends this
/// long after it (wall time) even if no valid state shows the arm at rest. The
/// controller brakes meanwhile, and so does a driver whose torques stop fitting.
pub const BAD_SAMPLE_GRACE_NS: u64 = 250_000_000;
/// Realtime: a driver with no valid state for this long is hung (200 cycles).
pub const REALTIME_HANG_NS: u64 = 200_000_000;

/// What the supervisor must do after an event.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision<const N: usize, const D: usize = 2> {
    /// A row to record.
    pub row: Option<Row<N, D>>,
    /// Command the controller to abort (brake the arm to rest), for this reason.
    pub abort: Option<Reason>,
    /// The sample was valid and cycling: its latency figures may be recorded.
    pub accepted: bool,
}

impl<const N: usize, const D: usize> Default for Decision<N, D> {
    fn default() -> Self {
        Decision { row: None, abort: None, accepted: false }
    }
}

/// Fixed facts of the run.
#[derive(Debug, Clone)]
pub struct RunFacts {
    /// `plant` (spawned simulator) or `driver` (external).
    pub driver: &'static str,
    pub realtime: bool,
    /// The run's miss tolerance, cycles.
    pub max_missed: u32,
}

/// The supervision of a planar arm's run (`D = 2`, the default) or a spatial one's.
pub struct Supervision<const N: usize, const D: usize = 2, K = PlanarArm<N>> {
    facts: RunFacts,
    planned: u64,
    period_s: f64,
    states: StateCheck,
    statuses: StatusCheck,
    monitor: SafetyMonitor<N, D, K>,
    feed: ObstacleFeed<D>,
    abort: Option<(AbortReason, f64)>,
    /// The last valid cycling state: its row completes with the next one.
    prev: Option<JointState>,
    /// The state seq of the controller's latest torque.
    controller_answered: Option<u64>,
    latest_active: usize,
    deadline_misses: u64,
    overruns: u64,
    timing: TimelinessTracker,
    rows: u64,
    last_state_ns: u64,
    bad_sample_ns: Option<u64>,
    /// A bad sample that came after the run had aborted for another reason: it does not
    /// change the reason, but it is said.
    late_bad_sample: Option<String>,
    driver_gone: bool,
}

impl<const N: usize> Supervision<N> {
    /// A run that starts at `now_ns`.
    pub fn new(scenario: &Scenario, facts: RunFacts, now_ns: u64) -> Self {
        let monitor = SafetyMonitor::of_scenario(scenario);
        let feed = ObstacleFeed::new(scenario, now_ns);
        Supervision::of(scenario.cycles(), scenario.period_s, monitor, feed, facts, now_ns)
    }
}

impl<const N: usize> Supervision<N, 3, SpatialArm<N>> {
    /// A spatial arm's run that starts at `now_ns`; `None` if `N` is not its joint count.
    pub fn spatial(scenario: &SpatialScenario, facts: RunFacts, now_ns: u64) -> Option<Self> {
        let monitor = SafetyMonitor::of_spatial(scenario)?;
        let feed = ObstacleFeed::spatial(scenario, now_ns);
        Some(Supervision::of(scenario.cycles(), scenario.period_s, monitor, feed, facts, now_ns))
    }
}

impl<const N: usize, const D: usize, K: Kinematics<D, N>> Supervision<N, D, K> {
    /// A run of `planned` cycles of `period_s` that starts at `now_ns`, its c <= r
    /// checked by `monitor`, its obstacle sets built by `feed`.
    pub fn of(
        planned: u64,
        period_s: f64,
        monitor: SafetyMonitor<N, D, K>,
        feed: ObstacleFeed<D>,
        facts: RunFacts,
        now_ns: u64,
    ) -> Self {
        Supervision {
            planned,
            period_s,
            states: StateCheck::new(N, period_s, SeqRule::Next),
            statuses: StatusCheck::new(N * MAX_OBSTACLES),
            monitor,
            feed,
            facts,
            abort: None,
            prev: None,
            controller_answered: None,
            latest_active: 0,
            deadline_misses: 0,
            overruns: 0,
            timing: TimelinessTracker::default(),
            rows: 0,
            last_state_ns: now_ns,
            bad_sample_ns: None,
            late_bad_sample: None,
            driver_gone: false,
        }
    }

    /// The first fault is the run's abort reason; a peer seen to stop answering and
    /// then found dead is said to have died, at the time it stopped. Returns whether
    /// this fault newly aborted the run.
    fn fault(&mut self, reason: AbortReason) -> bool {
        let t = self.prev.map_or(0.0, |p| p.sim_time_s);
        match &mut self.abort {
            None => {
                self.abort = Some((reason, t));
                true
            }
            Some((current, _)) => {
                if matches!(reason, AbortReason::BadSample { .. }) && self.late_bad_sample.is_none() {
                    self.late_bad_sample = Some(reason.to_string());
                }
                let hung = match &*current {
                    AbortReason::PeerHung { peer, .. } => Some(*peer),
                    AbortReason::TorqueTimeout(_) => Some("controller"),
                    _ => None,
                };
                if let (Some(peer), AbortReason::PeerDied { peer: dead, .. }) = (hung, &reason) {
                    if peer == *dead {
                        *current = reason;
                    }
                }
                false
            }
        }
    }

    fn abort_for_peer(&mut self, reason: AbortReason) -> Option<Reason> {
        self.fault(reason).then_some(Reason::PeerFault)
    }

    /// A joint state read at `now_ns`. What a driver published before it died is
    /// still taken: a dead driver's brake phase sits in the buffer.
    pub fn on_state(&mut self, s: &JointState, now_ns: u64) -> Decision<N, D> {
        if self.is_complete() || self.bad_sample_ns.is_some() {
            return Decision::default();
        }
        let status = match self.states.check(s, now_ns) {
            Ok(status) => status,
            Err(fault) if self.bad_sample_ns.is_none() => {
                self.bad_sample_ns = Some(now_ns);
                let cycle = self.states.last_seq().map_or(0, |k| k + 1);
                let peer = self.facts.driver;
                return Decision {
                    abort: self.abort_for_peer(AbortReason::BadSample { peer, fault, cycle }),
                    ..Default::default()
                };
            }
            // Already ending: one bad sample named is enough.
            Err(_) => return Decision::default(),
        };
        if !status.is_cycling() {
            return Decision::default();
        }
        self.last_state_ns = now_ns;
        self.feed.on_cycle(s.due_ns, s.sim_time_s);
        self.deadline_misses = s.deadline_misses;
        self.overruns = s.overruns;
        let timing = StateTiming {
            deadline_misses: s.deadline_misses,
            wake_lateness_ns: s.wake_lateness_ns,
            prev_rtt_ns: s.prev_rtt_ns,
            period_s: self.period_s,
        };
        self.timing.on_state(s.seq, s.sim_time_s, s.published_ns, timing);
        let mut decision = Decision { accepted: true, ..Default::default() };
        if status == DriverStatus::SafeStop {
            if let Some(reason) = self.safe_stop_reason(s) {
                decision.abort = self.abort_for_peer(reason);
            }
        }
        // Row k is complete when state k+1 brings the torque applied after k (the
        // seq rule guarantees s is p's successor).
        if let Some(p) = self.prev {
            let (q, qd) = (joints::<N>(&p.q), joints::<N>(&p.qd));
            // Built already, unless the plant ran ahead of the published sets.
            if let Some(reason) = self.build_sets(p.seq) {
                decision.abort = decision.abort.or(Some(reason));
            }
            let obstacles = self.feed.set(p.seq).cloned().unwrap_or_default();
            let seen = self.monitor.observe(p.sim_time_s, &q, &qd, &obstacles);
            // Named once: while the arm brakes, c > r is no news.
            if seen.over_redundancy
                && self.abort.is_none()
                && self.fault(AbortReason::TooManyConstraints(Box::new(self.monitor.too_many())))
            {
                decision.abort = Some(Reason::TooManyConstraints);
            }
            let tracking = self.abort.is_none();
            let latency = CycleLatency::of_cycle(&p, s);
            decision.row = Some(Row {
                t: p.sim_time_s,
                q,
                qd,
                tau: joints::<N>(&s.tau_applied),
                seen,
                tracking,
                latency: Some(latency),
                obstacles,
            });
            self.rows += 1;
        }
        self.prev = Some(*s);
        decision
    }

    /// Why the driver made a safe stop, from its fault bits, if it is a reason to end.
    fn safe_stop_reason(&self, s: &JointState) -> Option<AbortReason> {
        let driver = self.facts.driver;
        if s.faults & driver_fault::DYNAMICS != 0 {
            return Some(AbortReason::DriverSafeStop { peer: driver, cause: "its dynamics failed" });
        }
        if s.faults & driver_fault::SUPERVISOR_TIMEOUT != 0 {
            // Whatever the supervisor saw first after waking, the cause was its stall.
            return Some(AbortReason::DriverSafeStop {
                peer: driver,
                cause: "it heard no heartbeat: the supervisor stalled",
            });
        }
        if s.faults & driver_fault::CONTROLLER_TIMEOUT == 0 {
            return None;
        }
        if let Some(reason) = rejected_torques(driver, s.faults) {
            return Some(reason);
        }
        // Who is to blame: if the controller had answered the cycles before the stop,
        // the torques were there and the driver fell behind.
        let missed = u64::from(self.facts.max_missed) + 1;
        Some(if self.controller_answered.is_some_and(|a| a + 1 >= s.seq) {
            let detail = format!(
                "missed {missed} deadlines in a row although the controller answered each state; it made a safe stop"
            );
            AbortReason::PeerHung { peer: driver, detail }
        } else {
            // The controller's silence runs from the first state it left unanswered;
            // the host's part in it is judged at the end of the run (`explain`).
            let first = self.controller_answered.map_or(0, |a| a + 1);
            let gap = self.timing.publication(first).map(|(from_ns, at_s)| GapSeen {
                from_ns,
                to_ns: s.published_ns,
                at_s,
            });
            AbortReason::TorqueTimeout(Box::new(TorqueTimeout {
                driver,
                tolerance: self.facts.max_missed,
                lockstep: !self.facts.realtime,
                gap,
                evidence: None,
            }))
        })
    }

    /// An obstacle input read at `now_ns`: merged into the sets from the next one
    /// built, or refused and counted (never forwarded).
    pub fn on_input(&mut self, input: &ObstacleInput, now_ns: u64) -> Result<AppliedInput, Rejection> {
        self.feed.offer(input, now_ns)
    }

    /// Builds the obstacle sets up to cycle `upto`; an outside obstacle left unrefreshed
    /// past its lifetime aborts the run here, if the scenario says so.
    fn build_sets(&mut self, upto: u64) -> Option<Reason> {
        let expired = self.feed.build_until(upto)?;
        self.fault(AbortReason::ObstacleExpired(expired)).then_some(Reason::PeerFault)
    }

    /// Builds the sets up to cycle `upto` and hands every set not yet published to
    /// `publish`, in order. Returns the abort an expired outside obstacle calls for.
    pub fn publish_sets<E>(
        &mut self,
        upto: u64,
        publish: impl FnMut(u64, f64, &ObstacleList<D>) -> Result<(), E>,
    ) -> Result<Option<Reason>, E> {
        let abort = self.build_sets(upto);
        self.feed.publish(publish)?;
        Ok(abort)
    }

    pub fn input_stats(&self) -> &InputStats {
        self.feed.stats()
    }

    /// A controller status.
    pub fn on_status(&mut self, s: &ControllerStatus) -> Decision<N, D> {
        match self.statuses.check(s) {
            Ok(s) => {
                self.latest_active = s.active;
                // The readiness announcement carries no torque: seq 0 and no compute time.
                if s.seq > 0 || s.compute_ns > 0 {
                    self.controller_answered = Some(self.controller_answered.map_or(s.seq, |a| a.max(s.seq)));
                    self.timing.on_answer(s.seq);
                }
                Decision::default()
            }
            Err(fault) => {
                let cycle = self.controller_answered.map_or(0, |k| k + 1);
                let reason = AbortReason::BadSample { peer: "controller", fault, cycle };
                Decision { abort: self.abort_for_peer(reason), ..Default::default() }
            }
        }
    }

    /// A peer process exited (`how`: its exit status or signal).
    pub fn on_peer_exit(&mut self, peer: &'static str, how: String) -> Option<Reason> {
        if peer == self.facts.driver {
            // Nothing more will be recorded.
            self.driver_gone = true;
        }
        self.abort_for_peer(AbortReason::PeerDied { peer, detail: how })
    }

    /// SIGINT, SIGTERM or SIGHUP: the orderly path.
    pub fn on_signal(&mut self, signal: Signal) -> Option<Reason> {
        self.fault(AbortReason::Interrupted(signal)).then_some(Reason::User)
    }

    /// The supervision loop ran again after `gap_ns`: a gap longer than the heartbeat
    /// may pause (in this run's mode) means the peers have given the supervisor up, and
    /// whatever they did next (brake and leave) follows from that.
    pub fn on_loop_gap(&mut self, gap_ns: u64) -> Option<Reason> {
        if gap_ns <= contract::heartbeat_timeout_ns(!self.facts.realtime) {
            return None;
        }
        self.fault(AbortReason::SupervisorStalled { ms: gap_ns / 1_000_000 }).then_some(Reason::PeerFault)
    }

    /// The clock at `now_ns`: a driver silent for too long is hung.
    pub fn on_tick(&mut self, now_ns: u64) -> Option<Reason> {
        let hang_ns = if self.facts.realtime { REALTIME_HANG_NS } else { contract::NO_PROGRESS_NS };
        let silent = now_ns.saturating_sub(self.last_state_ns);
        if !self.driver_gone && silent > hang_ns {
            self.driver_gone = true;
            let detail = format!("no joint state for {} ms", silent / 1_000_000);
            return self.abort_for_peer(AbortReason::PeerHung { peer: self.facts.driver, detail });
        }
        None
    }

    /// Whether the run is over at `now_ns`: the scenario's cycles are done; or, after an
    /// abort, the arm is at rest or has braked long enough; or nothing more can come
    /// (the driver is gone, or its samples can no longer be trusted).
    pub fn is_over(&self, now_ns: u64) -> bool {
        self.driver_gone
            || self.bad_sample_ns.is_some_and(|t| now_ns.saturating_sub(t) > BAD_SAMPLE_GRACE_NS)
            || self.is_complete()
    }

    /// The scenario's cycles are done, or, after an abort, the arm is at rest or has
    /// braked long enough: nothing more is recorded.
    fn is_complete(&self) -> bool {
        let qd_max = self.prev.map_or(0.0, |p| joints::<N>(&p.qd).amax());
        run_is_over(self.rows, self.planned, self.sim_time_s(), self.abort.as_ref().map(|a| a.1), qd_max)
    }

    pub fn abort(&self) -> Option<&(AbortReason, f64)> {
        self.abort.as_ref()
    }

    /// Completes a stop for missing torques with what the host did to the controller
    /// while its answers were due (a realtime run's watch).
    pub fn explain(&mut self, host: &HostRecord) {
        if let Some((AbortReason::TorqueTimeout(t), _)) = &mut self.abort {
            if let Some(gap) = t.gap {
                t.evidence = host.evidence(1, gap.from_ns, gap.to_ns);
            }
        }
    }

    /// The run's timeliness so far.
    pub fn timeliness(&self) -> Timeliness {
        self.timing.summary()
    }

    pub fn into_abort(self) -> Option<(AbortReason, f64)> {
        self.abort
    }

    /// The first bad sample that came after the run had aborted for another reason.
    pub fn late_bad_sample(&self) -> Option<&str> {
        self.late_bad_sample.as_deref()
    }

    /// The seq of the last valid cycling state.
    pub fn last_seq(&self) -> Option<u64> {
        self.prev.map(|p| p.seq)
    }

    pub fn sim_time_s(&self) -> f64 {
        self.prev.map_or(0.0, |p| p.sim_time_s)
    }

    pub fn rows(&self) -> u64 {
        self.rows
    }

    pub fn deadline_misses(&self) -> u64 {
        self.deadline_misses
    }

    /// Cycles the driver itself started more than a period late, as it last said.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    pub fn latest_active(&self) -> usize {
        self.latest_active
    }

    pub fn driver_gone(&self) -> bool {
        self.driver_gone
    }
}

/// A driver's safe stop for torques it rejected (its watchdog ran out of tolerance on
/// them): what was wrong with them, blamed on the controller. In-process runs judge
/// their guard's stop with this too, so that every mode names it alike.
pub fn rejected_torques(driver: &'static str, faults: u32) -> Option<AbortReason> {
    let rejected = [
        (driver_fault::TORQUE_NOT_FINITE, "torques that are not finite"),
        (driver_fault::TORQUE_OVER_LIMIT, "torques over the limit"),
        (driver_fault::TORQUE_MALFORMED, "malformed torques"),
    ];
    let (_, what) = rejected.iter().find(|(bit, _)| faults & bit != 0)?;
    let detail = format!("{driver} rejected {what} and made a safe stop");
    Some(AbortReason::Misbehaved { peer: "controller", detail })
}

// After an abort the arm brakes to rest, or for at most the contract's longest
// braking time: one rule for drivers and supervisor.
use ipc_types::contract::{AT_REST_RAD_S, MAX_BRAKING_S};

/// Whether a run is over at time `t` with cycle `k` next: the scenario's cycles are
/// done, or, after an abort at `aborted_at`, the arm is at rest or has braked long
/// enough.
pub fn run_is_over(k: u64, planned: u64, t: f64, aborted_at: Option<f64>, qd_max: f64) -> bool {
    match aborted_at {
        None => k >= planned,
        Some(at) => qd_max < AT_REST_RAD_S || t - at > MAX_BRAKING_S,
    }
}

#[cfg(test)]
mod tests;
