//! Fault injection for the fault tests and the soak (`benches/src/bin/soak/`): a
//! process of the stack misbehaves on purpose from a given cycle on, as a faulty driver
//! or controller would, so the rest of the stack can be shown to catch it.
//!
//! `CCS_INJECT=<process>:<fault>@<cycle>[,...]`, read once at start; children inherit
//! it from the supervisor. Faults: `plant:seq-jump` (publishes seq k + 10^12),
//! `plant:nan-state` (theta_1 = NaN), `controller:nan-torque`, `controller:over-limit-torque`,
//! each from that cycle on; `plant:own-period` (cycles at `contract::PERIOD_NS` whatever
//! the start command says, as a driver that paces by a constant of its own would); and `plant:stall-<D>`, `controller:stall-<D>` or
//! `supervisor:stall-<D>`, once: the process is kept off its work for D ms at that
//! cycle (the supervisor at that row, between taking a state and handling it; it sleeps, as a process the host or the kernel held off its core would), so
//! the miss tolerance, the safe stop, their naming and the supervisor's falling behind
//! can be tested without waiting for a noisy host.
//! Unset, nothing changes and the loop pays one comparison per cycle.

use std::time::Duration;

/// The environment variable.
pub const VAR: &str = "CCS_INJECT";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    SeqJump,
    NanState,
    NanTorque,
    OverLimitTorque,
    /// Paces by the contract's default period, not the start command's.
    OwnPeriod,
    /// Off work for this many ms, once.
    Stall {
        ms: u64,
    },
}

/// The fault this process injects, and from which cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Injection {
    fault: Option<(Fault, u64)>,
    /// A stall happens once: set when it did.
    stalled: bool,
}

/// The longest stall a test may inject: past the heartbeat and no-progress limits
/// nothing more is learnt.
const MAX_STALL_MS: u64 = 10_000;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{VAR}: `{0}` is not <process>:<fault>@<cycle> with a fault that process knows")]
pub struct InjectError(String);

impl Injection {
    /// What `CCS_INJECT` asks of `process` ("plant" or "controller").
    pub fn from_env(process: &str) -> Result<Injection, InjectError> {
        match std::env::var(VAR) {
            Ok(spec) => Self::parse(&spec, process),
            Err(_) => Ok(Injection::default()),
        }
    }

    pub fn parse(spec: &str, process: &str) -> Result<Injection, InjectError> {
        let mut out = Injection::default();
        for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let bad = || InjectError(item.to_string());
            let (who, rest) = item.split_once(':').ok_or_else(bad)?;
            let (name, at) = rest.split_once('@').ok_or_else(bad)?;
            let cycle: u64 = at.parse().map_err(|_| bad())?;
            let stall_ms = name.strip_prefix("stall-").map(|ms| ms.parse::<u64>());
            let fault = match (who, name, stall_ms) {
                ("plant", "seq-jump", _) => Fault::SeqJump,
                ("plant", "nan-state", _) => Fault::NanState,
                ("plant", "own-period", _) => Fault::OwnPeriod,
                ("controller", "nan-torque", _) => Fault::NanTorque,
                ("controller", "over-limit-torque", _) => Fault::OverLimitTorque,
                ("plant" | "controller" | "supervisor", _, Some(Ok(ms))) if ms <= MAX_STALL_MS => {
                    Fault::Stall { ms }
                }
                _ => return Err(bad()),
            };
            if who == process {
                out.fault = Some((fault, cycle));
            }
        }
        Ok(out)
    }

    /// The fault to inject at cycle `k`, if any (stalls are [`Injection::stall`]'s).
    #[inline]
    pub fn at(&self, k: u64) -> Option<Fault> {
        match self.fault {
            Some((Fault::Stall { .. }, _)) => None,
            Some((f, from)) if k >= from => Some(f),
            _ => None,
        }
    }

    /// Keeps this process off its work for the injected stall, once, at the first cycle
    /// at or past the one named (a controller may skip cycles). Returns how long.
    #[inline]
    pub fn stall(&mut self, k: u64) -> Option<Duration> {
        match self.fault {
            Some((Fault::Stall { ms }, from)) if k >= from && !self.stalled => {
                self.stalled = true;
                let d = Duration::from_millis(ms);
                std::thread::sleep(d);
                Some(d)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_what_each_process_injects() {
        let spec = "plant:seq-jump@2000, controller:nan-torque@10";
        let plant = Injection::parse(spec, "plant").unwrap();
        assert_eq!((plant.at(1999), plant.at(2000)), (None, Some(Fault::SeqJump)));
        assert_eq!(Injection::parse(spec, "controller").unwrap().at(10), Some(Fault::NanTorque));
        assert_eq!(Injection::parse("", "plant").unwrap().at(u64::MAX), None);
        assert!(Injection::parse("plant:nan-torque@1", "plant").is_err());
        assert!(Injection::parse("plant:seq-jump", "plant").is_err());
    }

    #[test]
    fn a_stall_happens_once_at_or_past_its_cycle() {
        let mut c = Injection::parse("controller:stall-2@10", "controller").unwrap();
        assert_eq!(c.at(10), None, "a stall is not a fault of every cycle");
        assert_eq!(c.stall(9), None);
        assert_eq!(c.stall(12), Some(Duration::from_millis(2)));
        assert_eq!(c.stall(13), None);
        assert_eq!(Injection::parse("controller:stall-2@10", "plant").unwrap().stall(10), None);
        let mut s = Injection::parse("supervisor:stall-3@5", "supervisor").unwrap();
        assert_eq!(s.stall(5), Some(Duration::from_millis(3)));
        for bad in ["plant:stall-@1", "plant:stall-x@1", "plant:stall-10001@1", "supervisor:nan-torque@1"] {
            assert!(Injection::parse(bad, "plant").is_err(), "{bad}");
        }
    }
}
