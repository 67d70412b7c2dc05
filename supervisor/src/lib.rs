//! The supervisor's logic, without its process plumbing: the decisions of a run, the
//! c <= r policy among them ([`supervision`]), the three-process stack that carries
//! them out ([`stack`]), the in-process mode that runs plant, controller and
//! supervisor in one loop ([`in_process`]), starting a run ([`start`]), replay, the
//! host's watch and the driver check. What a run records is the `recording` crate's.

/// `println!` that a closed stdout (`supervisor list | head -1`) cannot turn into a
/// panic: the results are on disk, and only the printing is lost.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

/// `eprintln!` likewise, for a closed stderr.
#[macro_export]
macro_rules! note {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($t)*);
    }};
}

pub mod conformance;
pub mod cpu;
pub mod doctor;
pub mod host_watch;
pub mod in_process;
pub mod obstacle_input;
pub mod replay;
pub mod spatial_pictures;
pub mod stack;
pub mod start;
pub mod supervision;
