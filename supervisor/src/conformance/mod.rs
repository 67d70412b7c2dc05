//! `supervisor check-driver`: the duties every driver of the stack must meet
//! (docs/driver-guide.md, "Checking a driver"), each checked against the running driver
//! and reported pass or fail.
//!
//! The check plays controller and supervisor at once: it starts the driver, answers
//! its states with torques it chooses, and watches what the driver reports applying.
//! Like a supervisor it publishes a heartbeat every [`contract::HEARTBEAT_PERIOD_NS`]
//! (from inside every waiting loop), except while a duty checks what silence does.

mod bench;
mod duties;

use bench::Bench;
use duties::DUTIES;
use ipc_types::{contract, CommandKind, MAX_JOINTS};
use std::time::Duration;
use transport::RunDomain;

/// The period every command of the check carries: not the default, so a driver that
/// paces by a constant of its own instead of the start command's `period_ns` is caught
/// cycling at the wrong rate.
pub const CHECK_PERIOD_NS: u64 = 2 * contract::PERIOD_NS;
pub(super) const PERIOD_NS: f64 = CHECK_PERIOD_NS as f64;
/// Longest sleep of any waiting loop: with heartbeats sent once half a period has passed,
/// no gap between two exceeds [`contract::HEARTBEAT_PERIOD_NS`].
pub(super) const MAX_WAIT: Duration = Duration::from_millis(2);
/// How long the heartbeat duty stays silent.
pub(super) const SILENCE_NS: u64 = 300_000_000;
/// The miss tolerance every command of the check carries: not the default, so a driver
/// that ignores the start command's `max_missed` is caught holding the wrong count.
pub const CHECK_TOLERANCE: u32 = 7;
/// What the heartbeat duty allows past [`contract::HEARTBEAT_TIMEOUT_NS`]: a few cycles.
pub(super) const STOP_SLACK_NS: u64 = 10 * CHECK_PERIOD_NS;

/// One duty and how the driver did.
#[derive(Debug, Clone, PartialEq)]
pub struct Duty {
    pub name: &'static str,
    /// Pass with what was seen, or fail with why.
    pub outcome: Result<String, String>,
}

#[derive(Debug, thiserror::Error)]
pub enum CheckError {
    #[error(transparent)]
    Domain(#[from] transport::domain::DomainError),
    #[error(transparent)]
    Port(#[from] transport::ports::PortError),
    #[error("no driver published a ready state on run {run} within {timeout:?}")]
    NoDriver { run: String, timeout: Duration },
    #[error("iceoryx2: {0}")]
    Ipc(String),
    #[error("the driver announced an arm of {0} joints; the stack drives {min} to {MAX_JOINTS}", min = arm_model::MIN_LINKS)]
    Links(u32),
}

/// Checks the driver on `domain`; `timeout` bounds the wait for it to be ready.
pub fn check(domain: &RunDomain, timeout: Duration) -> Result<Vec<Duty>, CheckError> {
    let mut b = Bench::open(domain)?;
    b.await_ready(domain, timeout)?;
    b.command(CommandKind::Start)?;
    let mut duties = Vec::new();
    for (name, duty) in DUTIES {
        let outcome = duty(&mut b, domain)?;
        b.record(&mut duties, Duty { name, outcome });
    }
    // Throughout: every state passes the stack's validation (transport::validate). The
    // duties after the one that met an invalid state had no states to judge.
    if let Some((why, invalid_in)) = b.first_invalid() {
        let unjudged = invalid_in.map_or(duties.len(), |d| d + 1);
        let last = duties.len().saturating_sub(1);
        for duty in duties.iter_mut().take(last).skip(unjudged) {
            duty.outcome = Err("not checked: the stack ends a run at its first invalid state (above)".into());
        }
        if let Some(cycle) = duties.first_mut() {
            cycle.outcome = Err(format!("a state the stack would reject: {why}"));
        }
    }
    Ok(duties)
}
