//! The controller's per-cycle decision as a plain function: given what it knows of the
//! state it took, control, brake, or wait. The binary (`src/main.rs`) is a thin loop
//! over this, the control law and its iceoryx2 ports.

use ipc_types::controller_fault;
use transport::validate::SampleFault;

/// In realtime, a state older than this many periods when taken is stale.
pub const STALE_PERIODS: u64 = 2;

/// What the controller does with the state it took.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Run the control law and publish its torque.
    Control,
    /// Publish a braking torque, and report these [`controller_fault`] bits.
    Brake { faults: u32 },
    /// Lockstep only: the obstacle set for this cycle has not come yet (controlling or
    /// braking: the sets pace the run).
    Wait,
}

/// What the controller knows when it decides.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Situation {
    /// The state's validation failure, if it failed.
    pub invalid: Option<SampleFault>,
    /// An abort command was taken.
    pub aborting: bool,
    /// Realtime: the state was older than [`STALE_PERIODS`] when taken.
    pub stale: bool,
    /// The obstacle set this cycle needs is here.
    pub obstacles_ready: bool,
    pub lockstep: bool,
}

pub fn decide(s: &Situation) -> Action {
    if let Some(fault) = s.invalid {
        // Nothing of an invalid state is trusted; a brake from it is harmless (its
        // rates are sanitised) and the driver may take it.
        let faults = match fault {
            SampleFault::NotFinite { .. } | SampleFault::NotFiniteScalar { .. } => {
                controller_fault::STATE_NOT_FINITE
            }
            _ => controller_fault::STATE_INVALID,
        };
        return Action::Brake { faults };
    }
    if s.aborting {
        // Lockstep keeps its pace while the arm brakes: the supervisor's obstacle sets,
        // published a window ahead of the states it has read, bound how far the arm
        // runs ahead of it in every phase, so it reads every state however slowly it
        // is scheduled. (A supervisor gone for good is the plant's to catch: its
        // torque wait ends in a safe stop.)
        if s.lockstep && !s.obstacles_ready {
            return Action::Wait;
        }
        return Action::Brake { faults: 0 };
    }
    if s.stale {
        return Action::Brake { faults: controller_fault::STATE_STALE };
    }
    match (s.obstacles_ready, s.lockstep) {
        (true, _) => Action::Control,
        (false, true) => Action::Wait,
        (false, false) => Action::Brake { faults: controller_fault::NO_OBSTACLES },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: Situation =
        Situation { invalid: None, aborting: false, stale: false, obstacles_ready: true, lockstep: false };

    #[test]
    fn controls_only_a_valid_fresh_state_with_its_obstacles() {
        assert_eq!(decide(&OK), Action::Control);
        let nan = SampleFault::NotFinite { field: "q", index: 1, value: f64::NAN };
        assert_eq!(
            decide(&Situation { invalid: Some(nan), ..OK }),
            Action::Brake { faults: controller_fault::STATE_NOT_FINITE }
        );
        let jump = SampleFault::Seq { got: 10, after: 12 };
        assert_eq!(
            decide(&Situation { invalid: Some(jump), ..OK }),
            Action::Brake { faults: controller_fault::STATE_INVALID }
        );
        assert_eq!(decide(&Situation { aborting: true, ..OK }), Action::Brake { faults: 0 });
        // Braking in lockstep waits for the cycle's set as controlling does; in realtime
        // it brakes at once.
        let braking = Situation { aborting: true, obstacles_ready: false, ..OK };
        assert_eq!(decide(&Situation { lockstep: true, ..braking }), Action::Wait);
        assert_eq!(decide(&braking), Action::Brake { faults: 0 });
        assert_eq!(
            decide(&Situation { stale: true, ..OK }),
            Action::Brake { faults: controller_fault::STATE_STALE }
        );
        assert_eq!(decide(&Situation { obstacles_ready: false, lockstep: true, ..OK }), Action::Wait);
        assert_eq!(
            decide(&Situation { obstacles_ready: false, ..OK }),
            Action::Brake { faults: controller_fault::NO_OBSTACLES }
        );
    }
}
