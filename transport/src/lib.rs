//! How the stack's processes meet over iceoryx2: one domain per run ([`domain`]), the
//! services with their QoS in one place ([`ports`]), the monotonic clock ([`clock`])
//! the real-time settings a process asks for ([`rt`]), how it waits for a sample
//! ([`wait`]) and the signals that end a run in order ([`signals`]).

pub mod args;
pub mod clock;
pub mod convert;
pub mod domain;
pub mod heartbeat;
pub mod host;
pub mod inject;
pub mod ports;
pub mod rt;
pub mod signals;
pub mod validate;
pub mod wait;

pub use domain::RunDomain;
