//! The run's two peers: spawned beside this executable (the plant unless an external
//! driver is awaited), awaited until each says it is up, and let go (or killed) at
//! the end.

use super::{ipc, Driver, StackError, StackOptions};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{ControllerStatus, DriverStatus, JointState};
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::rt::{self, RtRequest};
use transport::RunDomain;

/// How long the plant and the controller get to come up.
const READY_TIMEOUT: Duration = Duration::from_secs(10);
/// SCHED_FIFO priorities asked for in realtime mode.
const PLANT_PRIORITY: i32 = 80;
const CONTROLLER_PRIORITY: i32 = 79;

/// A spawned peer, killed if the supervisor leaves before it does.
pub(super) struct Peer {
    pub(super) name: &'static str,
    child: Child,
    exit: Option<String>,
}

impl Peer {
    fn spawn(
        name: &'static str,
        dir: &Path,
        args: &ProcessArgs,
        domain: &RunDomain,
    ) -> Result<Peer, StackError> {
        let path = dir.join(name);
        let mut command = Command::new(&path);
        // The peer joins the run in the same iceoryx2 root as this process.
        match domain.peer_env() {
            Some((var, value)) => command.env(var, value),
            None => command.env_remove(transport::domain::PRIVATE_ROOT_VAR),
        };
        let child = command
            .args(args.to_args())
            .stdin(Stdio::null())
            // Its own process group: a terminal's Ctrl-C reaches the supervisor only,
            // which then stops the run in order.
            .process_group(0)
            .spawn()
            .map_err(|source| StackError::Spawn { name, path: path.display().to_string(), source })?;
        Ok(Peer { name, child, exit: None })
    }

    /// How the peer ended, once it has.
    pub(super) fn exited(&mut self) -> Option<&str> {
        if self.exit.is_none() {
            if let Ok(Some(status)) = self.child.try_wait() {
                self.exit = Some(match (status.code(), status.signal()) {
                    (Some(code), _) => format!("exited with status {code}"),
                    (_, Some(sig)) => format!("killed by signal {sig}"),
                    _ => "ended".to_string(),
                });
            }
        }
        self.exit.as_deref()
    }

    pub(super) fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Waits up to `timeout` for the peer to leave, then kills it.
    fn finish(&mut self, timeout: Duration) {
        let until = now_ns() + timeout.as_nanos() as u64;
        // A peer told to stop leaves within a millisecond or two: look often.
        while self.exited().is_none() && now_ns() < until {
            std::thread::sleep(Duration::from_micros(200));
        }
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if self.exited().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// The run's two peers as the supervisor spawned them (the plant: unless an external
/// driver is awaited), with the real-time settings they were asked for.
pub(super) struct Peers {
    pub(super) plant: Option<Peer>,
    pub(super) controller: Peer,
    /// How the supervision names the driver: `plant` or `driver` (external).
    pub(super) driver_name: &'static str,
    /// How long the driver has to announce itself.
    driver_timeout: Duration,
    plant_args: ProcessArgs,
    controller_args: ProcessArgs,
}

impl Peers {
    /// Spawns the plant (unless the driver is external) and the controller, found in
    /// `opts.bin_dir` or beside this executable; realtime peers pinned to `cores`.
    pub(super) fn spawn(
        opts: &StackOptions,
        cores: Option<[usize; 2]>,
        domain: &RunDomain,
    ) -> Result<Peers, StackError> {
        let realtime = opts.mode == CycleMode::Realtime;
        let child = |core: Option<usize>, priority: i32| ProcessArgs {
            run: domain.run_id().to_string(),
            scenario: opts.scenario_file.clone(),
            mode: opts.mode,
            wait: opts.wait,
            core,
            fifo: realtime.then_some(priority),
            mlock: realtime,
        };
        let plant_args = child(cores.map(|c| c[0]), PLANT_PRIORITY);
        let controller_args = child(cores.map(|c| c[1]), CONTROLLER_PRIORITY);
        let bin_dir = match &opts.bin_dir {
            Some(d) => d.clone(),
            None => std::env::current_exe()
                .ok()
                .and_then(|p| p.parent().map(Path::to_path_buf))
                .unwrap_or_else(|| PathBuf::from(".")),
        };
        let (plant, driver_name, driver_timeout) = match opts.driver {
            Driver::Sim => {
                (Some(Peer::spawn("plant", &bin_dir, &plant_args, domain)?), "plant", READY_TIMEOUT)
            }
            Driver::External { timeout } => {
                note!(
                    "supervisor: waiting {timeout:?} for a driver on run {} (start it with --run {} --scenario {})",
                    domain.run_id(),
                    domain.run_id(),
                    opts.scenario_file.display()
                );
                (None, "driver", timeout)
            }
        };
        let controller = Peer::spawn("controller", &bin_dir, &controller_args, domain)?;
        Ok(Peers { plant, controller, driver_name, driver_timeout, plant_args, controller_args })
    }

    /// Waits until both are up: the driver announces its initial state (of an arm of
    /// `links` joints), the controller its readiness. Returns what each was granted, as
    /// notes.
    pub(super) fn await_ready(
        &mut self,
        links: usize,
        state_in: &Subscriber<ipc::Service, JointState, ()>,
        status_in: &Subscriber<ipc::Service, ControllerStatus, ()>,
        realtime: bool,
        domain: &RunDomain,
    ) -> Result<Vec<String>, StackError> {
        let (mut plant_rt, mut controller_rt) = (None, None);
        let until = now_ns() + READY_TIMEOUT.as_nanos() as u64;
        let driver_until = now_ns() + self.driver_timeout.as_nanos() as u64;
        while plant_rt.is_none() || controller_rt.is_none() {
            while let Some(s) = state_in.receive().map_err(ipc("reading the joint state"))? {
                if s.driver_status() == Some(DriverStatus::Ready) {
                    if s.links as usize != links {
                        return Err(StackError::NotReady {
                            name: self.driver_name,
                            detail: format!("it drives {} joints; the scenario's arm has {links}", s.links),
                        });
                    }
                    plant_rt = Some(s.rt_granted);
                }
            }
            while let Some(s) = status_in.receive().map_err(ipc("reading controller status"))? {
                if s.ready == 1 {
                    controller_rt = Some(s.rt_granted);
                }
            }
            for (peer, up) in [
                (self.plant.as_mut(), plant_rt.is_some()),
                (Some(&mut self.controller), controller_rt.is_some()),
            ] {
                let Some(peer) = peer else { continue };
                let name = peer.name;
                if let Some(how) = peer.exited() {
                    return Err(StackError::NotReady { name, detail: how.to_string() });
                }
                if !up && now_ns() > until {
                    return Err(StackError::NotReady {
                        name,
                        detail: format!("no word within {READY_TIMEOUT:?}"),
                    });
                }
            }
            if self.plant.is_none() && plant_rt.is_none() && now_ns() > driver_until {
                let timeout = self.driver_timeout;
                return Err(StackError::NotReady {
                    name: "driver",
                    detail: format!(
                        "no driver published a ready state on run {} within {timeout:?}; see docs/driver-guide.md",
                        domain.run_id()
                    ),
                });
            }
            // Lockstep: the run starts this much after the later of the two is up.
            std::thread::sleep(if realtime { Duration::from_millis(1) } else { Duration::from_micros(100) });
        }
        let rt_note = |name: &str, pid: u32, req: &RtRequest, granted: u32| {
            format!("{name} (pid {pid}): {}", rt::describe(req, granted))
        };
        let mut notes = vec![match &self.plant {
            Some(p) => rt_note("plant", p.pid(), &self.plant_args.rt_request(), plant_rt.unwrap_or(0)),
            None => format!("driver: external, {}", rt::describe_granted(plant_rt.unwrap_or(0))),
        }];
        let controller = &self.controller;
        notes.push(rt_note(
            "controller",
            controller.pid(),
            &self.controller_args.rt_request(),
            controller_rt.unwrap_or(0),
        ));
        Ok(notes)
    }

    /// Gives each peer time to leave after the stop command, but the `hung` one,
    /// which will not hear it: it is killed at once.
    pub(super) fn finish(&mut self, hung: Option<&str>) {
        let grace = |name: &str| if hung == Some(name) { Duration::ZERO } else { Duration::from_secs(2) };
        if let Some(p) = self.plant.as_mut() {
            p.finish(grace(p.name));
        }
        self.controller.finish(grace(self.controller.name));
    }
}
