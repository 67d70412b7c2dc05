//! The supervisor's logic, without its process plumbing: the c <= r policy
//! ([`safety`]), the record of a run ([`record`]), the results it writes
//! ([`results`]), and the in-process mode that runs plant, controller and supervisor
//! in one loop ([`in_process`]).

pub mod conformance;
pub mod in_process;
pub mod latency;
pub mod record;
pub mod results;
pub mod safety;
pub mod stack;
