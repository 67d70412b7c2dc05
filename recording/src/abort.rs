//! Why a run did not complete: the reasons an abort names, in `summary.json` and on
//! the terminal, with the evidence each carries.

use arm_model::monitor::TooMany;

/// Why a run did not complete.
#[derive(Debug, Clone, PartialEq)]
pub enum AbortReason {
    /// c > r, the active set named (boxed: an abort happens once, and every other
    /// reason is small).
    TooManyConstraints(Box<TooMany>),
    /// A process of the stack exited.
    PeerDied { peer: &'static str, detail: String },
    /// A process of the stack is alive but stopped answering.
    PeerHung { peer: &'static str, detail: String },
    /// SIGINT, SIGTERM or SIGHUP.
    Interrupted(transport::signals::Signal),
    /// A peer published a sample that failed validation, at the given cycle.
    BadSample { peer: &'static str, fault: transport::validate::SampleFault, cycle: u64 },
    /// A peer's output was rejected by another (torques the driver would not apply).
    Misbehaved { peer: &'static str, detail: String },
    /// The supervisor itself did not run for this long (stopped, or starved of CPU):
    /// longer than its heartbeat may pause, so its peers brake and leave.
    SupervisorStalled { ms: u64 },
    /// The driver made a safe stop of its own, for this cause.
    DriverSafeStop { peer: &'static str, cause: &'static str },
    /// An outside obstacle was not refreshed within its lifetime, and the scenario says
    /// to abort for that (the default).
    ObstacleExpired(crate::input::Expired),
    /// The driver made a safe stop: no valid torque came for more cycles in a row than
    /// the run's tolerance, and the controller had not answered (boxed: it carries the
    /// evidence of who kept the answer from coming).
    TorqueTimeout(Box<TorqueTimeout>),
}

/// A safe stop for torques that did not come, and what the host did meanwhile.
#[derive(Debug, Clone, PartialEq)]
pub struct TorqueTimeout {
    /// `plant` or `driver`: who stopped.
    pub driver: &'static str,
    /// The run's miss tolerance.
    pub tolerance: u32,
    /// A lockstep run: no tolerance applies, one torque missing for the lockstep wait
    /// stops the arm.
    pub lockstep: bool,
    /// The controller's silence: from the first state it left unanswered to the state
    /// that says the driver stopped (a safe-stopped driver expects no torque, so the
    /// controller answers none).
    pub gap: Option<GapSeen>,
    /// What the host did to the controller over the gap (realtime runs watch it).
    pub evidence: Option<crate::host::HostEvidence>,
}

/// The controller's silence, as the states' stamps time it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GapSeen {
    pub from_ns: u64,
    pub to_ns: u64,
    /// The first unanswered state's sim time, s.
    pub at_s: f64,
}

impl TorqueTimeout {
    /// Whether the evidence shows the host (or another task) took the controller's core
    /// for at least half of its silence.
    pub fn host_kept_it_off(&self) -> bool {
        match (self.gap, self.evidence) {
            (Some(g), Some(e)) => e.kept_off(g.to_ns.saturating_sub(g.from_ns)),
            _ => false,
        }
    }
}

impl std::fmt::Display for TorqueTimeout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let missed = u64::from(self.tolerance) + 1;
        let stop = if self.lockstep {
            let wait_s = ipc_types::contract::LOCKSTEP_TORQUE_TIMEOUT_NS as f64 / 1e9;
            format!(
                "no valid torque within the lockstep wait of {wait_s} s; the {} made a safe stop",
                self.driver
            )
        } else {
            format!(
                "no valid torque for {missed} cycles, over the tolerance of {}; the {} made a safe stop",
                self.tolerance, self.driver
            )
        };
        let Some(gap) = self.gap else {
            return write!(f, "controller stopped answering: {stop}");
        };
        let ms = gap.to_ns.saturating_sub(gap.from_ns) as f64 / 1e6;
        let Some(e) = self.evidence else {
            return write!(f, "controller stopped answering for {ms:.1} ms at t = {:.3} s: {stop}", gap.at_s);
        };
        let gap_ns = gap.to_ns.saturating_sub(gap.from_ns);
        let core = e.core.map_or("its core".to_string(), |c| format!("core {c}"));
        let steal = e.steal_ns as f64 / 1e6;
        let queue = e.run_delay_ns.map_or("unknown".to_string(), |d| format!("{:.1} ms", d as f64 / 1e6));
        if self.host_kept_it_off() {
            let who = if e.steal_ns >= e.run_delay_ns.unwrap_or(0) {
                "the host"
            } else {
                "another task of this machine"
            };
            write!(
                f,
                "{who} kept the controller's {core} for {ms:.1} ms at t = {:.3} s (steal {steal:.1} ms, run queue {queue}): {stop}",
                gap.at_s
            )
        } else if e.was_running(gap_ns) {
            let on = e.on_cpu_ns.unwrap_or(0) as f64 / 1e6;
            write!(
                f,
                "controller stopped answering for {ms:.1} ms at t = {:.3} s although it ran {on:.1} ms on {core} meanwhile: {stop}",
                gap.at_s
            )
        } else {
            write!(
                f,
                "controller stopped answering for {ms:.1} ms at t = {:.3} s: it was off {core}, but neither the host (steal {steal:.1} ms) nor another task (run queue {queue}) kept it off: {stop}",
                gap.at_s
            )
        }
    }
}

impl std::fmt::Display for AbortReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            AbortReason::TooManyConstraints(too_many) => write!(f, "{too_many}"),
            AbortReason::PeerDied { peer, detail } => write!(f, "{peer} died: {detail}"),
            AbortReason::PeerHung { peer, detail } => write!(f, "{peer} stopped answering: {detail}"),
            AbortReason::Interrupted(signal) => write!(f, "interrupted by {signal}"),
            AbortReason::BadSample {
                peer,
                fault: fault @ transport::validate::SampleFault::Seq { .. },
                ..
            } => {
                write!(f, "{peer} published {fault}")
            }
            AbortReason::BadSample { peer, fault, cycle } => {
                write!(f, "{peer} published {fault}, at cycle {cycle}")
            }
            AbortReason::DriverSafeStop { peer, cause } => write!(f, "{peer} made a safe stop: {cause}"),
            AbortReason::Misbehaved { peer, detail } => write!(f, "{peer} misbehaved: {detail}"),
            AbortReason::ObstacleExpired(e) => write!(
                f,
                "obstacle input {} was not refreshed within its lifetime of {} s (last seen at t = {:.3} s)",
                e.id, e.lifetime_s, e.seen_at_s
            ),
            AbortReason::TorqueTimeout(t) => write!(f, "{t}"),
            AbortReason::SupervisorStalled { ms } => {
                write!(f, "the supervisor stalled for {ms} ms (stopped or starved of CPU); its peers braked and left")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_for_missing_torques_names_who_kept_the_answer_from_coming() {
        use crate::host::HostEvidence;
        const MS: u64 = 1_000_000;
        let gap = GapSeen { from_ns: 100 * MS, to_ns: 125 * MS, at_s: 3.41 };
        let evidence = |steal_ms: u64, run_delay_ms: u64, on_cpu_ms: u64| HostEvidence {
            core: Some(1),
            window_ns: 40 * MS,
            steal_ns: steal_ms * MS,
            steal_resolution_ns: 10 * MS,
            run_delay_ns: Some(run_delay_ms * MS),
            on_cpu_ns: Some(on_cpu_ms * MS),
        };
        let stop = |evidence| {
            let t =
                TorqueTimeout { driver: "plant", tolerance: 20, lockstep: false, gap: Some(gap), evidence };
            (t.host_kept_it_off(), t.to_string())
        };
        let tail = "no valid torque for 21 cycles, over the tolerance of 20; the plant made a safe stop";
        let (host, text) = stop(Some(evidence(30, 0, 1)));
        assert!(host, "{text}");
        assert_eq!(
            text,
            format!("the host kept the controller's core 1 for 25.0 ms at t = 3.410 s (steal 30.0 ms, run queue 0.0 ms): {tail}")
        );
        let (host, text) = stop(Some(evidence(0, 20, 1)));
        assert!(
            host && text.starts_with("another task of this machine kept the controller's core 1"),
            "{text}"
        );
        // One tick of steal is within /proc/stat's rounding: it blames no one.
        let (host, text) = stop(Some(evidence(10, 0, 0)));
        assert!(!host && text.contains("neither the host (steal 10.0 ms)"), "{text}");
        let (host, text) = stop(Some(evidence(0, 0, 24)));
        assert!(!host && text.contains("although it ran 24.0 ms on core 1 meanwhile"), "{text}");
        let (host, text) = stop(None);
        assert!(!host);
        assert_eq!(text, format!("controller stopped answering for 25.0 ms at t = 3.410 s: {tail}"));
    }
}
