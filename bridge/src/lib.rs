//! A run beyond one machine, on Zenoh (docs/obstacle-input.md,
//! "Beyond one machine: the Zenoh bridge"): the key expressions of a run, the Zenoh
//! configuration every process here uses, and the messages, which are the wire types'
//! own bytes (`docs/obstacle-input.md` and `docs/driver-guide.md` give their offsets),
//! so a remote process in any language reads and writes them as a local one does.
//!
//! The `bridge` binary carries obstacle input in and the run's joint state, status and
//! summary out; `remote-obstacles` and `remote-monitor` are the remote ends, and
//! `bridge-latency` measures the path remote publish -> obstacle in the controller's set.

use std::time::Duration;

/// The Zenoh key of service `name` of run `run`: `ccs/<run>/<name>`, as the run's
/// iceoryx2 services are named.
pub fn key(run: &str, name: &str) -> String {
    ipc_types::service_name(run, name)
}

/// What a bridge carries, by the service names of `ipc_types::service`.
pub mod carried {
    use ipc_types::service;

    /// Remote -> run: `ccs::v2::ObstacleInput`, restamped on arrival.
    pub const IN: &[&str] = &[service::OBSTACLE_INPUT.name];
    /// Run -> remote: `ccs::JointState`, `ccs::ControllerStatus`, `ccs::RunCommand` as
    /// their bytes; the summary as its JSON text.
    pub const OUT: &[&str] = &[
        service::JOINT_STATE.name,
        service::CONTROLLER_STATUS.name,
        service::COMMAND.name,
        service::SUMMARY.name,
    ];
}

/// The default endpoint a bridge listens on and remote ends connect to.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("zenoh configuration `{key}`: {message}")]
    Config { key: &'static str, message: String },
    #[error("opening the zenoh session: {0}")]
    Open(String),
    #[error("zenoh: {0}")]
    Zenoh(String),
}

/// A Zenoh peer that listens on `listen` and connects to `connect` and nothing else:
/// no multicast or gossip scouting, so what it reaches is what the command line says
/// (loopback only in the tests).
pub fn session(listen: &[String], connect: &[String]) -> Result<zenoh::Session, BridgeError> {
    use zenoh::Wait;
    let mut config = zenoh::Config::default();
    let endpoints = |v: &[String]| serde_json::to_string(v).unwrap_or_else(|_| "[]".into());
    let settings: [(&'static str, String); 5] = [
        ("mode", "\"peer\"".into()),
        ("scouting/multicast/enabled", "false".into()),
        ("scouting/gossip/enabled", "false".into()),
        ("listen/endpoints", endpoints(listen)),
        ("connect/endpoints", endpoints(connect)),
    ];
    for (key, value) in settings {
        config.insert_json5(key, &value).map_err(|e| BridgeError::Config { key, message: e.to_string() })?;
    }
    zenoh::open(config).wait().map_err(|e| BridgeError::Open(e.to_string()))
}

/// How long a remote end keeps trying to reach its peer before it gives up.
pub const CONNECT_TIMEOUT: Duration = Duration::from_secs(10);

/// Waits until `session` has a peer; false if none came within `within`.
pub fn wait_for_peer(session: &zenoh::Session, within: Duration) -> bool {
    use zenoh::Wait;
    let until = std::time::Instant::now() + within;
    while std::time::Instant::now() < until {
        if session.info().peers_zid().wait().next().is_some() {
            return true;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_the_runs_service_names() {
        assert_eq!(key("0000000000a1", "obstacle_input"), "ccs/0000000000a1/obstacle_input");
        assert!(carried::OUT.contains(&ipc_types::service::SUMMARY.name));
    }

    #[test]
    fn two_sessions_on_loopback_find_each_other_by_endpoint_only() {
        let port = free_port();
        let a = session(&[format!("tcp/127.0.0.1:{port}")], &[]).unwrap();
        let b = session(&[], &[format!("tcp/127.0.0.1:{port}")]).unwrap();
        assert!(wait_for_peer(&b, CONNECT_TIMEOUT) && wait_for_peer(&a, CONNECT_TIMEOUT));
    }

    fn free_port() -> u16 {
        std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
    }
}
