//! The supervisor's logic, without its process plumbing: the c <= r policy
//! ([`safety`]), the record of a run ([`record`]), the results it writes
//! ([`results`]), and the
//! in-process mode that runs plant, controller and supervisor
//! in one loop ([`in_process`]).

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

pub mod channels;
pub mod conformance;
pub mod constraint_stats;
pub mod cpu;
pub mod doctor;
pub mod host_watch;
pub mod in_process;
pub mod latency;
pub mod live;
pub mod obstacle_input;
pub mod record;
pub mod replay;
pub mod results;
pub mod run_mcap;
pub mod safety;
pub mod spatial_pictures;
pub mod stack;
pub mod start;
pub mod supervision;
pub mod timeliness;
pub mod trajectory;
