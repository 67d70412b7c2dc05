//! The faults a case injects, where, and the seeded sequence that picks them.

#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Debug)]
pub(crate) enum Fault {
    KillPlant,
    KillController,
    KillSupervisor,
    StopPlant,
    StopController,
    StopSupervisor,
    NanTorque,
    OverLimitTorque,
    SeqJump,
    NanState,
}

pub(crate) const FAULTS: [Fault; 10] = [
    Fault::KillPlant,
    Fault::KillController,
    Fault::KillSupervisor,
    Fault::StopPlant,
    Fault::StopController,
    Fault::StopSupervisor,
    Fault::NanTorque,
    Fault::OverLimitTorque,
    Fault::SeqJump,
    Fault::NanState,
];

#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Target {
    Plant,
    Controller,
    Supervisor,
}

impl Fault {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Fault::KillPlant => "kill-plant",
            Fault::KillController => "kill-controller",
            Fault::KillSupervisor => "kill-supervisor",
            Fault::StopPlant => "stop-plant",
            Fault::StopController => "stop-controller",
            Fault::StopSupervisor => "stop-supervisor",
            Fault::NanTorque => "nan-torque",
            Fault::OverLimitTorque => "over-limit-torque",
            Fault::SeqJump => "seq-jump",
            Fault::NanState => "nan-state",
        }
    }

    pub(crate) fn about(self) -> &'static str {
        match self {
            Fault::KillPlant => "SIGKILL of the plant, 0.3-2.5 s in",
            Fault::KillController => "SIGKILL of the controller, 0.3-2.5 s in",
            Fault::KillSupervisor => "SIGKILL of the supervisor: orphans brake and exit, report rebuilds",
            Fault::StopPlant => "SIGSTOP of the plant (hung driver)",
            Fault::StopController => "SIGSTOP of the controller (hung controller)",
            Fault::StopSupervisor => {
                "SIGSTOP of the supervisor: orphans brake and exit; SIGCONT, it names its own stall"
            }
            Fault::NanTorque => "CCS_INJECT controller:nan-torque at a cycle in 300..3000",
            Fault::OverLimitTorque => "CCS_INJECT controller:over-limit-torque at a cycle in 300..3000",
            Fault::SeqJump => "CCS_INJECT plant:seq-jump at a cycle in 300..3000",
            Fault::NanState => "CCS_INJECT plant:nan-state at a cycle in 300..3000",
        }
    }

    pub(crate) fn signal(self) -> Option<(i32, Target)> {
        match self {
            Fault::KillPlant => Some((libc::SIGKILL, Target::Plant)),
            Fault::KillController => Some((libc::SIGKILL, Target::Controller)),
            Fault::KillSupervisor => Some((libc::SIGKILL, Target::Supervisor)),
            Fault::StopPlant => Some((libc::SIGSTOP, Target::Plant)),
            Fault::StopController => Some((libc::SIGSTOP, Target::Controller)),
            Fault::StopSupervisor => Some((libc::SIGSTOP, Target::Supervisor)),
            _ => None,
        }
    }

    pub(crate) fn inject(self) -> Option<&'static str> {
        match self {
            Fault::NanTorque => Some("controller:nan-torque"),
            Fault::OverLimitTorque => Some("controller:over-limit-torque"),
            Fault::SeqJump => Some("plant:seq-jump"),
            Fault::NanState => Some("plant:nan-state"),
            _ => None,
        }
    }

    /// What `abort_reason` must say: every group must match, by any of its words
    /// (lower case).
    pub(crate) fn expected(self) -> &'static [&'static [&'static str]] {
        match self {
            Fault::KillPlant | Fault::StopPlant => &[&["plant"]],
            Fault::KillController | Fault::StopController => &[&["controller"]],
            Fault::KillSupervisor => &[&["supervisor died"]],
            Fault::StopSupervisor => &[&["supervisor stalled"]],
            Fault::NanTorque => &[&["controller"], &["nan", "not finite"]],
            Fault::OverLimitTorque => &[&["controller"], &["limit"]],
            Fault::SeqJump => &[&["plant", "driver"], &["seq"]],
            Fault::NanState => &[&["plant", "driver"], &["nan", "not finite"]],
        }
    }
}

/// A soak case runs one of the two three-process modes.
pub(crate) type Mode = transport::args::CycleMode;

/// SplitMix64: small, seeded, and the same sequence on every machine.
pub(crate) struct Rng(pub(crate) u64);

impl Rng {
    pub(crate) fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub(crate) fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub(crate) fn below(&mut self, n: u64) -> u64 {
        self.next() % n.max(1)
    }
}

// --- One case ----------------------------------------------------------------------
