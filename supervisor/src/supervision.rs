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
#[path = "../../testing/rng.rs"]
mod rng;

#[cfg(test)]
mod tests {
    use super::rng;
    use super::*;
    use arm_model::Joints;
    use controller::ConfigurationController;
    use plant::{ArmDynamics, Simulator};
    use transport::convert::to_wire;

    const MS: u64 = 1_000_000;
    const NOW: u64 = 1_000_000 * MS;

    fn short(name: &str, duration_s: f64) -> Scenario {
        let mut s = Scenario::resolve(name).unwrap();
        s.duration_s = duration_s;
        s
    }

    fn fixture() -> Scenario {
        let text = include_str!("../tests/fixtures/three-at-once.toml");
        Scenario::from_toml(text, "three-at-once.toml").unwrap()
    }

    /// The states a well-behaved simulator and controller produce: state k carries the
    /// torque applied over the cycle before it, stamps 1 ms apart.
    fn stream(scenario: &Scenario, cycles: u64) -> Vec<JointState> {
        let mut sim = Simulator::at_rest(
            ArmDynamics::<4>::from_scenario(scenario),
            Joints::<4>::from_column_slice(&scenario.arm.theta0),
        );
        let mut ctl = ConfigurationController::<4>::from_scenario(scenario);
        let mut obstacles = ObstacleList::new();
        let mut applied = Joints::<4>::zeros();
        (0..cycles)
            .map(|k| {
                let t = k as f64 * scenario.period_s;
                let s = JointState {
                    seq: k,
                    sim_time_s: t,
                    published_ns: NOW - 100_000 * MS + k * MS,
                    q: to_wire(&sim.q),
                    qd: to_wire(&sim.qd),
                    tau_applied: to_wire(&applied),
                    links: 4,
                    status: DriverStatus::Running.wire(),
                    ..Default::default()
                };
                scenario.obstacles_at(t, &mut obstacles);
                applied = ctl.step(t, &sim.q, &sim.qd, &obstacles).tau;
                sim.step(&applied, scenario.period_s);
                s
            })
            .collect()
    }

    fn facts() -> RunFacts {
        RunFacts { driver: "driver", realtime: false, max_missed: 3 }
    }

    /// Feeds `states`; returns the rows and every abort command asked for.
    fn feed(sup: &mut Supervision<4>, states: &[JointState]) -> (Vec<Row<4>>, Vec<Reason>) {
        let (mut rows, mut aborts) = (Vec::new(), Vec::new());
        for s in states {
            let d = sup.on_state(s, NOW);
            rows.extend(d.row);
            aborts.extend(d.abort);
        }
        (rows, aborts)
    }

    #[test]
    fn a_clean_run_records_every_row_and_completes() {
        let scenario = short("wrap", 0.3);
        let states = stream(&scenario, 301);
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        let (rows, aborts) = feed(&mut sup, &states);
        assert_eq!(rows.len(), 300);
        assert!(aborts.is_empty() && sup.abort().is_none());
        assert!(sup.is_over(NOW));
        // Row k: the state at t_k with the torque that state k+1 says was applied.
        assert_eq!(rows[7].q.as_slice(), &states[7].q[..4]);
        assert_eq!(rows[7].tau.as_slice(), &states[8].tau_applied[..4]);
        assert!(rows.iter().all(|r| r.tracking));
    }

    #[test]
    fn a_seq_jump_ends_the_run_named_and_nothing_after_it_is_recorded() {
        let scenario = short("wrap", 1.0);
        let mut states = stream(&scenario, 400);
        for s in &mut states[200..] {
            s.seq += 1_000_000_000_000;
        }
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        let (rows, aborts) = feed(&mut sup, &states);
        assert_eq!(rows.len(), 199, "rows up to the last good state's predecessor");
        assert_eq!(aborts, vec![Reason::PeerFault], "one abort, at the bad sample");
        let (reason, t) = sup.abort().unwrap();
        assert_eq!(reason.to_string(), "driver published seq 1000000000200 after 199");
        assert!((t - 0.199).abs() < 1e-12);
        assert!(!sup.is_over(NOW), "the controller gets time to brake");
        assert!(sup.is_over(NOW + BAD_SAMPLE_GRACE_NS + 1));
    }

    #[test]
    fn a_nan_state_is_named_not_mistaken_for_constraints() {
        let scenario = short("wrap", 4.0);
        let mut states = stream(&scenario, 3100);
        for s in &mut states[3001..] {
            s.q[0] = f64::NAN;
        }
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        feed(&mut sup, &states);
        let (reason, _) = sup.abort().unwrap();
        assert_eq!(reason.to_string(), "driver published q[0] = NaN, not finite, at cycle 3001");
    }

    #[test]
    fn c_over_r_aborts_once_and_rows_go_on_while_braking() {
        let scenario = fixture();
        let states = stream(&scenario, 4000);
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        let (rows, aborts) = feed(&mut sup, &states);
        assert_eq!(aborts, vec![Reason::TooManyConstraints]);
        let at = rows.iter().position(|r| r.seen.over_redundancy).unwrap();
        assert!(rows[at].seen.active > 2);
        assert!(rows[..at].iter().all(|r| r.tracking) && rows[at..].iter().all(|r| !r.tracking));
        assert!(sup.abort().unwrap().0.to_string().starts_with("c > r"));
    }

    #[test]
    fn a_silent_driver_is_hung_and_a_dead_one_said_to_have_died() {
        let scenario = short("wrap", 1.0);
        let states = stream(&scenario, 10);
        let mut sup = Supervision::<4>::new(
            &scenario,
            RunFacts { driver: "plant", realtime: true, max_missed: 3 },
            NOW,
        );
        feed(&mut sup, &states);
        assert_eq!(sup.on_tick(NOW + 150 * MS), None);
        assert_eq!(sup.on_tick(NOW + 250 * MS), Some(Reason::PeerFault));
        assert_eq!(sup.abort().unwrap().0.to_string(), "plant stopped answering: no joint state for 250 ms");
        assert!(sup.is_over(NOW + 250 * MS));
        assert_eq!(sup.on_peer_exit("plant", "killed by signal 9".into()), None, "already aborted");
        assert_eq!(sup.abort().unwrap().0.to_string(), "plant died: killed by signal 9");
        assert!((sup.abort().unwrap().1 - 0.009).abs() < 1e-12, "at the time it stopped");
    }

    #[test]
    fn a_stalled_supervisor_names_itself_before_what_followed() {
        let scenario = short("wrap", 1.0);
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        assert_eq!(sup.on_loop_gap(contract::HEARTBEAT_TIMEOUT_NS), None);
        assert_eq!(sup.on_loop_gap(3000 * MS), Some(Reason::PeerFault));
        sup.on_peer_exit("controller", "exited with status 1".into());
        assert!(sup.abort().unwrap().0.to_string().starts_with("the supervisor stalled for 3000 ms"));
    }

    #[test]
    fn in_lockstep_the_supervisor_may_pause_as_long_as_its_peers_wait_for_it() {
        let scenario = short("wrap", 1.0);
        let mut lockstep = Supervision::<4>::new(&scenario, facts(), NOW);
        assert_eq!(lockstep.on_loop_gap(500 * MS), None, "a host's pause of half a second");
        assert_eq!(
            lockstep.on_loop_gap(contract::LOCKSTEP_HEARTBEAT_TIMEOUT_NS + 1),
            Some(Reason::PeerFault)
        );
        let mut realtime = Supervision::<4>::new(&scenario, RunFacts { realtime: true, ..facts() }, NOW);
        assert_eq!(realtime.on_loop_gap(contract::HEARTBEAT_TIMEOUT_NS + 1), Some(Reason::PeerFault));
    }

    #[test]
    fn a_safe_stop_is_blamed_on_whoever_was_late() {
        let scenario = short("wrap", 1.0);
        let mut states = stream(&scenario, 101);
        let stop = &mut states[100];
        stop.status = DriverStatus::SafeStop.wire();
        stop.faults = driver_fault::CONTROLLER_TIMEOUT | driver_fault::DEADLINE_MISS;
        stop.deadline_misses = 1;
        // The controller's last torque was for seq 95: it stopped answering. In
        // realtime the stop came after the tolerance; in lockstep after the one wait.
        for (realtime, stop) in [
            (true, "no valid torque for 4 cycles, over the tolerance of 3; the driver made a safe stop"),
            (false, "no valid torque within the lockstep wait of 1 s; the driver made a safe stop"),
        ] {
            let mut sup = Supervision::<4>::new(&scenario, RunFacts { realtime, ..facts() }, NOW);
            sup.on_status(&ControllerStatus { seq: 95, compute_ns: 1, ..Default::default() });
            feed(&mut sup, &states);
            let r = sup.abort().unwrap().0.to_string();
            assert!(matches!(sup.abort().unwrap().0, AbortReason::TorqueTimeout(_)), "{r}");
            assert!(
                r.starts_with("controller stopped answering for 4.0 ms at t = 0.096 s") && r.ends_with(stop),
                "{r}"
            );
        }
        // It had answered up to the state before the stop: the driver fell behind.
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        sup.on_status(&ControllerStatus { seq: 99, compute_ns: 1, ..Default::default() });
        feed(&mut sup, &states);
        let r = sup.abort().unwrap().0.to_string();
        assert!(
            r.starts_with("driver stopped answering") && r.contains("although the controller answered"),
            "{r}"
        );
    }

    #[test]
    fn rejected_torques_are_blamed_on_the_controller_with_what_was_wrong() {
        let scenario = short("wrap", 1.0);
        let mut states = stream(&scenario, 101);
        let stop = &mut states[100];
        stop.status = DriverStatus::SafeStop.wire();
        stop.faults = driver_fault::CONTROLLER_TIMEOUT | driver_fault::TORQUE_NOT_FINITE;
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        sup.on_status(&ControllerStatus { seq: 99, compute_ns: 1, ..Default::default() });
        feed(&mut sup, &states);
        assert_eq!(
            sup.abort().unwrap().0.to_string(),
            "controller misbehaved: driver rejected torques that are not finite and made a safe stop"
        );
    }

    #[test]
    fn a_bad_controller_status_is_named() {
        let scenario = short("wrap", 1.0);
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        let d = sup.on_status(&ControllerStatus { seq: 3, ready: 7, ..Default::default() });
        assert_eq!(d.abort, Some(Reason::PeerFault));
        assert_eq!(
            sup.abort().unwrap().0.to_string(),
            "controller published ready = 7, not 0 or 1, at cycle 0"
        );
    }

    #[test]
    fn fuzzed_streams_never_panic_and_nothing_is_recorded_after_a_bad_sample() {
        let scenario = short("wrap", 0.5);
        let clean = stream(&scenario, 300);
        let mut rng = rng::Rng::new(7);
        let mut buf = [0u8; core::mem::size_of::<JointState>()];
        for case in 0..300 {
            let mut states = clean.clone();
            for _ in 0..1 + rng.below(4) {
                let k = rng.below(states.len());
                match rng.below(3) {
                    0 => {
                        rng.bytes(&mut buf);
                        states[k] = transport::validate::from_bytes(&buf);
                    }
                    1 => states[k].seq = rng.nasty_u64(),
                    _ => states[k].qd[rng.below(8)] = rng.nasty_f64(),
                }
            }
            let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
            let mut bad_seen = false;
            for s in &states {
                let d = sup.on_state(s, NOW);
                if bad_seen {
                    assert!(d.row.is_none(), "case {case}: a row after a bad sample");
                }
                bad_seen |= matches!(sup.abort(), Some((AbortReason::BadSample { .. }, _)));
                sup.on_tick(NOW);
            }
            assert!(sup.rows() < 300);
        }
    }
}
