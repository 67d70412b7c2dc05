//! The supervisor's logic, without its process plumbing: the c <= r policy
//! ([`safety`]), the record of a run ([`record`]), the results it writes
//! ([`results`]), the signals that end a run in order ([`signals`]), and the
//! in-process mode that runs plant, controller and supervisor
//! in one loop ([`in_process`]).

pub mod channels;
pub mod conformance;
pub mod cpu;
pub mod in_process;
pub mod latency;
pub mod live;
pub mod record;
pub mod replay;
pub mod results;
pub mod run_mcap;
pub mod safety;
pub mod signals;
pub mod stack;
pub mod start;
pub mod supervision;
