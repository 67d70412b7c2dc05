//! A test process standing in for controller and supervisor around the real plant
//! binary, over real iceoryx2 shared memory in a run domain of its own.

#![allow(dead_code)]

use arm_model::scenario::Scenario;
use iceoryx2::node::Node;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use ipc_types::{
    contract, service, CommandKind, DriverStatus, Heartbeat, JointState, JointTorque, Reason, RunCommand,
    RunTerms, MAX_JOINTS,
};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use transport::args::{CycleMode, ProcessArgs, WaitMode};
use transport::clock::now_ns;
use transport::{ports, RunDomain};

type Ipc = ipc::Service;

pub struct Bench {
    pub domain: RunDomain,
    pub plant: Child,
    pub limit: f64,
    states: Subscriber<Ipc, JointState, ()>,
    torque_out: Publisher<Ipc, JointTorque, ()>,
    commands: Publisher<Ipc, RunCommand, ()>,
    heartbeat: Publisher<Ipc, Heartbeat, ()>,
    wake_driver: Notifier<Ipc>,
    command_seq: u64,
    beats: u64,
    /// The miss tolerance the start command carries.
    pub max_missed: u32,
    _node: Node<Ipc>,
    _dir: tempfile::TempDir,
}

impl Bench {
    /// The plant of `wrap`, spawned in `mode`, with the bench's ports up.
    pub fn new(mode: CycleMode) -> Bench {
        let dir = tempfile::tempdir().unwrap();
        let (text, _) = Scenario::resolve_source("wrap").unwrap();
        let scenario_file: PathBuf = dir.path().join("wrap.toml");
        std::fs::write(&scenario_file, &text).unwrap();
        let limit = Scenario::resolve("wrap").unwrap().arm.torque_limit_nm;
        let domain = RunDomain::new_unique();
        let node = domain.node("test-bench").unwrap();
        let states = ports::recorder(&node, &domain, service::JOINT_STATE).unwrap();
        let torque_out = ports::publisher(&node, &domain, service::JOINT_TORQUE).unwrap();
        let commands = ports::publisher(&node, &domain, service::COMMAND).unwrap();
        let heartbeat = ports::publisher(&node, &domain, service::HEARTBEAT).unwrap();
        let wake_driver = ports::notifier(&node, &domain, service::DRIVER_WAKE).unwrap();
        let args = ProcessArgs {
            run: domain.run_id().into(),
            scenario: scenario_file,
            mode,
            wait: WaitMode::default(),
            core: None,
            fifo: None,
            mlock: false,
        };
        let plant = Command::new(env!("CARGO_BIN_EXE_plant"))
            .args(args.to_args())
            .stdin(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        Bench {
            domain,
            plant,
            limit,
            states,
            torque_out,
            commands,
            heartbeat,
            wake_driver,
            command_seq: 0,
            max_missed: contract::DEFAULT_MAX_MISSED,
            beats: 0,
            _node: node,
            _dir: dir,
        }
    }

    pub fn next_state(&self, within: Duration) -> JointState {
        let until = Instant::now() + within;
        loop {
            if let Some(s) = self.states.receive().unwrap() {
                return *s;
            }
            assert!(Instant::now() < until, "no state from the plant");
            std::thread::sleep(Duration::from_micros(50));
        }
    }

    pub fn try_state(&self) -> Option<JointState> {
        self.states.receive().unwrap().map(|s| *s)
    }

    pub fn plant_exited(&mut self) -> bool {
        // The status is kept by `Child`: `wait` returns it again later.
        matches!(self.plant.try_wait(), Ok(Some(_)))
    }

    /// Waits for the ready state, then starts the plant.
    pub fn start(&mut self) {
        while self.next_state(Duration::from_secs(10)).driver_status() != Some(DriverStatus::Ready) {}
        self.beat();
        self.command(CommandKind::Start);
    }

    pub fn command(&mut self, kind: CommandKind) {
        self.command_seq += 1;
        let terms = RunTerms { max_missed: self.max_missed, period_ns: contract::PERIOD_NS };
        let c = RunCommand::new(self.command_seq, now_ns(), kind, Reason::None, terms);
        self.commands.send_copy(c).unwrap();
        self.wake_driver.notify().unwrap();
    }

    /// One heartbeat, as the supervisor sends them.
    pub fn beat(&mut self) {
        self.beats += 1;
        self.heartbeat.send_copy(Heartbeat { seq: self.beats, issued_ns: now_ns() }).unwrap();
    }

    /// The same torque on every joint, for state `seq`.
    pub fn torque(&self, seq: u64, value: f64) {
        let mut tau = [0.0; MAX_JOINTS];
        tau[..4].fill(value);
        let t = JointTorque { seq, received_ns: now_ns(), published_ns: now_ns(), tau, links: 4, braking: 0 };
        self.torque_out.send_copy(t).unwrap();
        self.wake_driver.notify().unwrap();
    }

    /// Waits for the plant to leave; returns whether it succeeded and its stderr.
    pub fn wait(mut self) -> (bool, String) {
        let status = self.plant.wait().unwrap();
        let mut err = String::new();
        if let Some(mut e) = self.plant.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut err);
        }
        let domain = RunDomain::join(self.domain.run_id()).unwrap();
        drop(self);
        domain.remove_leftovers();
        (status.success(), err)
    }
}
