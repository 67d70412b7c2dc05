//! SIGINT, SIGTERM and SIGHUP end a run in order (docs/architecture.md,
//! "Faults and bad input"): the handler only notes which signal came; the run's loop
//! sees it through [`Interrupt::raised`], brakes the arm, and the supervisor writes its
//! summary and pictures as after any abort.

use std::sync::atomic::{AtomicI32, Ordering};
use std::sync::Arc;

/// The signals that take the orderly path.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    Int,
    Term,
    Hup,
}

impl Signal {
    const ALL: [Signal; 3] = [Signal::Int, Signal::Term, Signal::Hup];

    pub fn number(self) -> i32 {
        match self {
            Signal::Int => libc::SIGINT,
            Signal::Term => libc::SIGTERM,
            Signal::Hup => libc::SIGHUP,
        }
    }

    pub fn from_number(n: i32) -> Option<Signal> {
        Signal::ALL.into_iter().find(|s| s.number() == n)
    }

    pub fn name(self) -> &'static str {
        match self {
            Signal::Int => "SIGINT",
            Signal::Term => "SIGTERM",
            Signal::Hup => "SIGHUP",
        }
    }
}

impl std::fmt::Display for Signal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The first of the three signals the process received; 0 for none. A static because
/// a signal handler can reach nothing else.
static RAISED: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    // Only async-signal-safe work here: an atomic, and for a second Ctrl-C the
    // default action (the user insists). A repeated SIGTERM or SIGHUP (a hang-up is
    // often sent twice, by the kernel and by the shell) must not cut the orderly path.
    if RAISED.compare_exchange(0, sig, Ordering::SeqCst, Ordering::SeqCst).is_err() && sig == libc::SIGINT {
        // SAFETY: signal(2) and raise(3) are async-signal-safe.
        unsafe {
            libc::signal(sig, libc::SIG_DFL);
            libc::raise(sig);
        }
    }
}

#[derive(Debug, thiserror::Error)]
#[error("cannot install the handler of {signal}: {source}")]
pub struct SignalError {
    signal: Signal,
    source: std::io::Error,
}

#[derive(Debug, Clone)]
enum Source {
    Process,
    Manual(Arc<AtomicI32>),
}

/// Whether the run was asked to stop, and by which signal. Cheap to ask: one atomic
/// load.
#[derive(Debug, Clone)]
pub struct Interrupt(Source);

impl Interrupt {
    /// Installs the process's handlers of SIGINT, SIGTERM and SIGHUP (again if called
    /// twice: they are the same handlers).
    pub fn install() -> Result<Interrupt, SignalError> {
        for signal in Signal::ALL {
            // SAFETY: a zeroed sigaction is valid; the handler only touches an atomic
            // (and re-raises with the default action, both async-signal-safe).
            let rc = unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
                // Interrupted system calls resume: the loops poll the flag anyway.
                action.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut action.sa_mask);
                libc::sigaction(signal.number(), &action, std::ptr::null_mut())
            };
            if rc != 0 {
                return Err(SignalError { signal, source: std::io::Error::last_os_error() });
            }
        }
        Ok(Interrupt(Source::Process))
    }

    /// One that only [`Interrupt::raise`] sets: for tests and benchmarks.
    pub fn manual() -> Interrupt {
        Interrupt(Source::Manual(Arc::new(AtomicI32::new(0))))
    }

    /// Acts as if `signal` had come (to this interrupt only, if it is manual).
    pub fn raise(&self, signal: Signal) {
        let cell = match &self.0 {
            Source::Process => &RAISED,
            Source::Manual(cell) => cell.as_ref(),
        };
        let _ = cell.compare_exchange(0, signal.number(), Ordering::SeqCst, Ordering::SeqCst);
    }

    /// The signal that asked the run to stop, if one did.
    pub fn raised(&self) -> Option<Signal> {
        let n = match &self.0 {
            Source::Process => RAISED.load(Ordering::Relaxed),
            Source::Manual(cell) => cell.load(Ordering::Relaxed),
        };
        Signal::from_number(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_manual_interrupt_keeps_its_first_signal() {
        let i = Interrupt::manual();
        assert_eq!(i.raised(), None);
        i.raise(Signal::Term);
        i.raise(Signal::Hup);
        assert_eq!(i.raised(), Some(Signal::Term));
        assert_eq!(i.clone().raised(), Some(Signal::Term), "clones share the flag");
        assert_eq!(Interrupt::manual().raised(), None, "each manual interrupt is its own");
    }

    #[test]
    fn signal_numbers_round_trip() {
        for s in Signal::ALL {
            assert_eq!(Signal::from_number(s.number()), Some(s));
        }
        assert_eq!(Signal::from_number(0), None);
        assert_eq!(Signal::Hup.to_string(), "SIGHUP");
    }
}
