//! One iceoryx2 domain per run: its own prefix, so runs (and tests) in parallel never
//! see each other's services, and everything a run leaves can be found and removed.

use iceoryx2::config::Config;
use iceoryx2::node::{Node, NodeBuilder, NodeState, NodeView};
use iceoryx2::prelude::*;
use std::path::Path;

/// Every run's domain prefix is `ccs` + 12 hex digits + `_`.
const PREFIX_HEAD: &str = "ccs";
const RUN_ID_LEN: usize = 12;

#[derive(Debug, thiserror::Error)]
pub enum DomainError {
    #[error("run id `{0}` is not {RUN_ID_LEN} lowercase hex digits")]
    BadRunId(String),
    #[error("iceoryx2 config: {0}")]
    Config(String),
    #[error("creating node `{name}`: {message}")]
    Node { name: String, message: String },
    #[error("run {run} is in use by {holder}; choose another --run or stop that process")]
    InUse { run: String, holder: String },
}

/// A live process of a run, as iceoryx2 knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveNode {
    pub name: String,
    pub pid: i32,
}

impl std::fmt::Display for LiveNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} (pid {})", if self.name.is_empty() { "a process" } else { &self.name }, self.pid)
    }
}

/// The node names of the processes that own a run; a driver's node (the simulator's
/// `plant` included, which may run as an external driver) has any other.
pub const OWNER_NODES: &[&str] = &["supervisor", "controller", "check-driver"];

/// The domain of one run.
#[derive(Debug, Clone)]
pub struct RunDomain {
    run: String,
    config: Config,
}

impl RunDomain {
    /// A fresh run id from the pid, the clock and a per-process counter.
    pub fn new_unique() -> RunDomain {
        use std::sync::atomic::{AtomicU64, Ordering};
        static COUNTER: AtomicU64 = AtomicU64::new(0);
        let mix = (std::process::id() as u64) << 32
            ^ crate::clock::now_ns().rotate_left(17)
            ^ COUNTER.fetch_add(1, Ordering::Relaxed).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let run = format!("{:012x}", mix & 0xFFFF_FFFF_FFFF);
        Self::join(&run).expect("a generated run id is well formed")
    }

    /// The domain of an existing run (children are told the id on their command line).
    pub fn join(run: &str) -> Result<RunDomain, DomainError> {
        if run.len() != RUN_ID_LEN || !run.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)) {
            return Err(DomainError::BadRunId(run.to_string()));
        }
        Ok(RunDomain { run: run.to_string(), config: config_for(&prefix_of(run))? })
    }

    pub fn run_id(&self) -> &str {
        &self.run
    }

    pub fn config(&self) -> &Config {
        &self.config
    }

    /// `ccs/<run>/<service>`.
    pub fn service_name(&self, service: &str) -> String {
        ipc_types::service_name(&self.run, service)
    }

    /// A node of this run. The stack handles signals itself.
    pub fn node(&self, name: &str) -> Result<Node<ipc::Service>, DomainError> {
        let err = |m: String| DomainError::Node { name: name.to_string(), message: m };
        let node_name: NodeName = name.try_into().map_err(|e| err(format!("{e:?}")))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| err(format!("{e:?}")))
    }

    /// The live nodes of this run (dead ones' resources are removed on the way).
    pub fn live_nodes(&self) -> Vec<LiveNode> {
        let mut live = Vec::new();
        let _ = Node::<ipc::Service>::list(&self.config, |state| {
            match state {
                NodeState::Alive(view) => {
                    if let Some(d) = view.details() {
                        live.push(LiveNode { name: d.name().to_string(), pid: d.process_id().value() });
                    }
                }
                NodeState::Dead(view) => {
                    let _ = view.try_remove_stale_resources();
                }
                NodeState::Inaccessible(_) | NodeState::Undefined(_) => {}
            }
            CallbackProgression::Continue
        });
        live
    }

    /// One owner per run: refuses a run that a live process already takes part in,
    /// naming it. With `driver_expected` (an external driver), a node that is not one
    /// of the stack's own ([`OWNER_NODES`]) is the driver the run waits for.
    pub fn claim(&self, driver_expected: bool) -> Result<(), DomainError> {
        // Name the most telling holder: a supervisor before its controller.
        let rank = |n: &LiveNode| OWNER_NODES.iter().position(|o| *o == n.name).unwrap_or(OWNER_NODES.len());
        let holder = self
            .live_nodes()
            .into_iter()
            .filter(|n| !driver_expected || OWNER_NODES.contains(&n.name.as_str()))
            .min_by_key(rank);
        match holder {
            Some(n) => Err(DomainError::InUse { run: self.run.clone(), holder: n.to_string() }),
            None => Ok(()),
        }
    }

    /// Removes what the run left in shared memory once none of its nodes is alive: the
    /// per-domain management segment iceoryx2 keeps after the last node exits.
    pub fn remove_leftovers(&self) {
        remove_domain_files(&prefix_of(&self.run), self.config());
    }
}

fn prefix_of(run: &str) -> String {
    format!("{PREFIX_HEAD}{run}_")
}

fn config_for(prefix: &str) -> Result<Config, DomainError> {
    // Defaults, not a config file: the stack must not depend on the working directory.
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| DomainError::Config(format!("{e:?}")))?;
    Ok(config)
}

/// Node states of a domain: (alive, dead) counts, removing the dead nodes' resources.
fn reap_dead_nodes(config: &Config) -> (usize, usize) {
    let (mut alive, mut dead) = (0, 0);
    let _ = Node::<ipc::Service>::list(config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(view) => {
                dead += 1;
                let _ = view.try_remove_stale_resources();
            }
            // Another user's or half-made node: leave it alone, treat it as alive.
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => alive += 1,
        }
        CallbackProgression::Continue
    });
    (alive, dead)
}

/// Removes what is left of the domain in shared memory once no node is alive (its
/// management segment, and the files of a process killed half-way through making a
/// service); returns how many files went.
fn remove_domain_files(prefix: &str, config: &Config) -> usize {
    let (alive, _) = reap_dead_nodes(config);
    if alive > 0 {
        return 0;
    }
    let mut removed = 0;
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for entry in entries.flatten() {
            let name = entry.file_name();
            let name = name.to_string_lossy();
            if name.starts_with(prefix) && std::fs::remove_file(entry.path()).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// The files run `run_id` has in shared memory (none once it ended cleanly).
pub fn shm_files_of(run_id: &str) -> Vec<String> {
    let prefix = prefix_of(run_id);
    std::fs::read_dir("/dev/shm")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default()
}

/// What [`clean_stale_runs`] did.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct CleanupReport {
    /// Runs whose processes had all died and whose shared memory is now gone, by id.
    pub runs_removed: Vec<String>,
    /// Dead nodes whose resources were removed.
    pub dead_nodes: usize,
}

/// Finds the domains of earlier runs that have no live node (a killed supervisor, a
/// crashed test) and removes their resources, so a new start needs no manual clean-up.
pub fn clean_stale_runs() -> CleanupReport {
    let mut report = CleanupReport::default();
    for prefix in stale_prefix_candidates() {
        let Ok(config) = config_for(&prefix) else { continue };
        let (alive, dead) = reap_dead_nodes(&config);
        report.dead_nodes += dead;
        // A dead run's survivors may have removed its dead nodes already (iceoryx2
        // cleans up when a node closes); what is left then is its management segment.
        if alive == 0 && (remove_domain_files(&prefix, &config) > 0 || dead > 0) {
            report.runs_removed.push(prefix[PREFIX_HEAD.len()..PREFIX_HEAD.len() + RUN_ID_LEN].to_string());
        }
    }
    report
}

/// Prefixes of the stack's domains that have files in shared memory or in the
/// iceoryx2 node directory.
fn stale_prefix_candidates() -> Vec<String> {
    let mut prefixes = Vec::new();
    let node_dir = Config::default().global.root_path().to_string();
    for dir in ["/dev/shm".to_string(), Path::new(&node_dir).join("nodes").display().to_string()] {
        let Ok(entries) = std::fs::read_dir(&dir) else { continue };
        for entry in entries.flatten() {
            let name = entry.file_name().to_string_lossy().into_owned();
            if let Some(p) = parse_prefix(&name) {
                if !prefixes.contains(&p) {
                    prefixes.push(p);
                }
            }
        }
    }
    prefixes
}

fn parse_prefix(file: &str) -> Option<String> {
    let rest = file.strip_prefix(PREFIX_HEAD)?;
    let id = rest.get(..RUN_ID_LEN)?;
    let ok = id.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
        && rest[RUN_ID_LEN..].starts_with('_');
    ok.then(|| prefix_of(id))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_checked_and_unique() {
        assert!(RunDomain::join("0123456789ab").is_ok());
        assert!(RunDomain::join("xyz").is_err());
        assert!(RunDomain::join("0123456789AB").is_err());
        let a = RunDomain::new_unique();
        let b = RunDomain::new_unique();
        assert_ne!(a.run_id(), b.run_id());
    }

    #[test]
    fn only_the_stacks_own_files_are_candidates() {
        assert_eq!(parse_prefix("ccs0123456789ab_abc.data"), Some("ccs0123456789ab_".into()));
        assert_eq!(parse_prefix("iox2_abc"), None);
        assert_eq!(parse_prefix("ccs0123_"), None);
        assert_eq!(parse_prefix("ccs0123456789abX"), None);
    }

    #[test]
    fn a_run_with_a_live_owner_is_refused_naming_it() {
        let d = RunDomain::new_unique();
        assert!(d.claim(false).is_ok());
        let _supervisor = d.node("supervisor").unwrap();
        let e = d.claim(true).unwrap_err().to_string();
        assert!(
            e.contains(&format!("run {} is in use by supervisor (pid {})", d.run_id(), std::process::id())),
            "{e}"
        );
        drop(_supervisor);
        let _driver = d.node("my-robot").unwrap();
        assert!(d.claim(true).is_ok(), "an external driver is what the run waits for");
        assert!(d.claim(false).is_err(), "with the simulator, nobody else belongs here");
        drop(_driver);
        d.remove_leftovers();
    }

    #[test]
    fn a_closed_domain_leaves_no_files() {
        let d = RunDomain::new_unique();
        {
            let node = d.node("probe").unwrap();
            let _svc = node
                .service_builder(&d.service_name("x").as_str().try_into().unwrap())
                .event()
                .open_or_create()
                .unwrap();
        }
        d.remove_leftovers();
        let prefix = prefix_of(d.run_id());
        let left: Vec<_> = std::fs::read_dir("/dev/shm")
            .unwrap()
            .flatten()
            .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
            .collect();
        assert!(left.is_empty(), "{left:?}");
    }
}
