//! One iceoryx2 domain per run: its own prefix, so runs (and tests) in parallel never
//! see each other's services, and everything a run leaves can be found and removed.
//!
//! iceoryx2 keeps a file per node, per port and per service a node opens under its root
//! path, and syncs each to disk as it writes it. The default root (`/tmp/iceoryx2/`,
//! the one external drivers use: docs/driver-guide.md) is on disk here, where those
//! syncs took 13-25 ms of a lockstep run's start (50-odd of them over three processes).
//! A run whose peers the supervisor spawns keeps them in a root of its own on tmpfs
//! instead ([`RunDomain::with_private_root`]), and tells its peers so through
//! [`PRIVATE_ROOT_VAR`].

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

/// Nodes whose name starts with this only feed a run's obstacle input: they never own
/// a run, and may be up before its supervisor.
pub const INPUT_NODE_PREFIX: &str = "obstacle-input";

/// Set to a run's id in the environment of the peers a supervisor spawns: they join
/// that run in its private root ([`RunDomain::with_private_root`]).
pub const PRIVATE_ROOT_VAR: &str = "CCS_PRIVATE_ROOT";

/// The domain of one run.
#[derive(Debug, Clone)]
pub struct RunDomain {
    run: String,
    config: Config,
    private_root: bool,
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

    /// The domain of an existing run (children are told the id on their command line),
    /// in the default root unless [`PRIVATE_ROOT_VAR`] names this run.
    pub fn join(run: &str) -> Result<RunDomain, DomainError> {
        if run.len() != RUN_ID_LEN || !run.bytes().all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b)) {
            return Err(DomainError::BadRunId(run.to_string()));
        }
        let private_root = std::env::var(PRIVATE_ROOT_VAR).is_ok_and(|v| v == run);
        Ok(RunDomain {
            run: run.to_string(),
            config: config_for(&prefix_of(run), private_root)?,
            private_root,
        })
    }

    /// The same run with iceoryx2's files in a directory of its own on tmpfs
    /// (`/dev/shm/ccs<run>_iox2/`): no disk syncs, and removed with the run's other
    /// files. Only for runs whose every process is told [`RunDomain::peer_env`]; an
    /// external driver uses the default root.
    pub fn with_private_root(self) -> Result<RunDomain, DomainError> {
        let config = config_for(&prefix_of(&self.run), true)?;
        Ok(RunDomain { config, private_root: true, ..self })
    }

    /// What a spawned peer's environment needs to join this domain: (variable, value).
    pub fn peer_env(&self) -> Option<(&'static str, &str)> {
        self.private_root.then_some((PRIVATE_ROOT_VAR, self.run.as_str()))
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

    /// The live nodes of this run in either root (dead ones' resources are removed on
    /// the way).
    pub fn live_nodes(&self) -> Vec<LiveNode> {
        let mut live = Vec::new();
        for config in roots_of(&prefix_of(&self.run)) {
            live_nodes_in(&config, &mut live);
        }
        live
    }

    /// One owner per run: refuses a run that a live process already takes part in,
    /// naming it. With `driver_expected` (an external driver), a node that is not one
    /// of the stack's own ([`OWNER_NODES`]) is the driver the run waits for. An obstacle
    /// publisher ([`INPUT_NODE_PREFIX`]) holds no run.
    pub fn claim(&self, driver_expected: bool) -> Result<(), DomainError> {
        // Name the most telling holder: a supervisor before its controller.
        let rank = |n: &LiveNode| OWNER_NODES.iter().position(|o| *o == n.name).unwrap_or(OWNER_NODES.len());
        let holder = self
            .live_nodes()
            .into_iter()
            .filter(|n| !n.name.starts_with(INPUT_NODE_PREFIX))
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
        remove_domain_files(&prefix_of(&self.run));
    }
}

fn live_nodes_in(config: &Config, live: &mut Vec<LiveNode>) {
    let _ = Node::<ipc::Service>::list(config, |state| {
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
}

fn prefix_of(run: &str) -> String {
    format!("{PREFIX_HEAD}{run}_")
}

/// A run's private root: in /dev/shm, named by the run's prefix like its other files.
fn private_root_of(prefix: &str) -> String {
    format!("/dev/shm/{prefix}iox2/")
}

fn config_for(prefix: &str, private_root: bool) -> Result<Config, DomainError> {
    // Defaults, not a config file: the stack must not depend on the working directory.
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| DomainError::Config(format!("{e:?}")))?;
    if private_root {
        let root = private_root_of(prefix);
        config.global.set_root_path(
            &iceoryx2::prelude::Path::new(root.as_bytes())
                .map_err(|e| DomainError::Config(format!("{e:?}")))?,
        );
    }
    Ok(config)
}

/// The configs of a domain in both roots, default first: whoever looks for a run's
/// nodes looks in both, whichever the run used.
fn roots_of(prefix: &str) -> impl Iterator<Item = Config> + '_ {
    [false, true].into_iter().filter_map(move |private| config_for(prefix, private).ok())
}

/// Node states of a domain in both roots: (alive, dead) counts, removing the dead
/// nodes' resources.
fn reap_dead_nodes(prefix: &str) -> (usize, usize) {
    let (mut alive, mut dead) = (0, 0);
    for config in roots_of(prefix) {
        let (a, d) = reap_dead_nodes_in(&config);
        (alive, dead) = (alive + a, dead + d);
    }
    (alive, dead)
}

fn reap_dead_nodes_in(config: &Config) -> (usize, usize) {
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
/// management segment, the files of a process killed half-way through making a
/// service, its private root); returns how many entries went.
fn remove_domain_files(prefix: &str) -> usize {
    let (alive, _) = reap_dead_nodes(prefix);
    if alive > 0 {
        return 0;
    }
    let mut removed = 0;
    if let Ok(entries) = std::fs::read_dir("/dev/shm") {
        for entry in entries.flatten() {
            let name = entry.file_name();
            if !name.to_string_lossy().starts_with(prefix) {
                continue;
            }
            let path = entry.path();
            let gone = match entry.file_type() {
                Ok(t) if t.is_dir() => std::fs::remove_dir_all(&path),
                _ => std::fs::remove_file(&path),
            };
            removed += usize::from(gone.is_ok());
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
        if is_newborn(&prefix) {
            continue;
        }
        let (alive, dead) = reap_dead_nodes(&prefix);
        report.dead_nodes += dead;
        // A dead run's survivors may have removed its dead nodes already (iceoryx2
        // cleans up when a node closes); what is left then is its management segment.
        if alive == 0 && (remove_domain_files(&prefix) > 0 || dead > 0) {
            report.runs_removed.push(prefix[PREFIX_HEAD.len()..PREFIX_HEAD.len() + RUN_ID_LEN].to_string());
        }
    }
    report
}

/// A run's files exist a moment before its first node does: a domain younger than this
/// may be one being born (another supervisor starting at the same time), so it is left
/// to a later start. A dead run's files are older by the time anyone looks.
const BIRTH_GRACE: std::time::Duration = std::time::Duration::from_secs(2);

/// Whether any of the domain's files in shared memory was made or changed within
/// [`BIRTH_GRACE`].
fn is_newborn(prefix: &str) -> bool {
    let Ok(entries) = std::fs::read_dir("/dev/shm") else { return false };
    entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(prefix))
        .filter_map(|e| e.metadata().ok()?.modified().ok()?.elapsed().ok())
        .any(|age| age < BIRTH_GRACE)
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
    fn a_private_root_is_on_tmpfs_seen_from_either_root_and_leaves_nothing() {
        let d = RunDomain::new_unique().with_private_root().unwrap();
        assert_eq!(d.peer_env(), Some((PRIVATE_ROOT_VAR, d.run_id())));
        assert_eq!(RunDomain::join(d.run_id()).unwrap().peer_env(), None, "the default root unless told");
        let root = private_root_of(&prefix_of(d.run_id()));
        {
            let node = d.node("supervisor").unwrap();
            let _svc = node
                .service_builder(&d.service_name("x").as_str().try_into().unwrap())
                .event()
                .open_or_create()
                .unwrap();
            assert!(Path::new(&root).join("nodes").is_dir(), "{root}");
            // One owner per run, whichever root its owner uses.
            assert!(RunDomain::join(d.run_id()).unwrap().claim(false).is_err());
            d.remove_leftovers();
            assert!(Path::new(&root).is_dir(), "nothing goes while a node lives");
        }
        d.remove_leftovers();
        assert!(shm_files_of(d.run_id()).is_empty(), "{:?}", shm_files_of(d.run_id()));
        // Looking for a run's nodes makes no root.
        let plain = RunDomain::new_unique();
        assert!(plain.live_nodes().is_empty());
        plain.remove_leftovers();
        assert!(shm_files_of(plain.run_id()).is_empty());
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
