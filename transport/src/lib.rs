//! How the stack's processes meet over iceoryx2: one domain per run ([`domain`]), the
//! services with their QoS in one place ([`ports`]), the monotonic clock ([`clock`])
//! and the real-time settings a process asks for ([`rt`]).

pub mod args;
pub mod clock;
pub mod convert;
pub mod domain;
pub mod heartbeat;
pub mod inject;
pub mod ports;
pub mod rt;
pub mod validate;

pub use domain::RunDomain;
