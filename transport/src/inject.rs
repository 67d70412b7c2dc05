//! Fault injection for the fault tests and the soak (`benches/src/bin/soak.rs`): a
//! process of the stack misbehaves on purpose from a given cycle on, as a faulty driver
//! or controller would, so the rest of the stack can be shown to catch it.
//!
//! `CCS_INJECT=<process>:<fault>@<cycle>[,...]`, read once at start; children inherit
//! it from the supervisor. Faults: `plant:seq-jump` (publishes seq k + 10^12),
//! `plant:nan-state` (theta_1 = NaN), `controller:nan-torque`, `controller:over-limit-torque`.
//! Unset, nothing changes and the loop pays one comparison per cycle.

/// The environment variable.
pub const VAR: &str = "CCS_INJECT";

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    SeqJump,
    NanState,
    NanTorque,
    OverLimitTorque,
}

/// The fault this process injects, and from which cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Injection {
    fault: Option<(Fault, u64)>,
}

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
            let fault = match (who, name) {
                ("plant", "seq-jump") => Fault::SeqJump,
                ("plant", "nan-state") => Fault::NanState,
                ("controller", "nan-torque") => Fault::NanTorque,
                ("controller", "over-limit-torque") => Fault::OverLimitTorque,
                _ => return Err(bad()),
            };
            if who == process {
                out.fault = Some((fault, cycle));
            }
        }
        Ok(out)
    }

    /// The fault to inject at cycle `k`, if any.
    #[inline]
    pub fn at(&self, k: u64) -> Option<Fault> {
        match self.fault {
            Some((f, from)) if k >= from => Some(f),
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
}
