//! A test publisher stands in for the controller and sends the real plant process
//! NaN, infinite and over-limit torques between good ones: none of the bad ones is ever
//! applied, and the good ones are.

use arm_model::scenario::Scenario;
use ipc_types::{
    driver_fault, service, CommandKind, DriverStatus, JointState, JointTorque, Reason, RunCommand, MAX_JOINTS,
};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use transport::args::{CycleMode, ProcessArgs};
use transport::clock::now_ns;
use transport::{ports, RunDomain};

#[test]
fn nan_infinite_and_over_limit_torques_are_never_applied() {
    let tmp = tempfile::tempdir().unwrap();
    let (text, _) = Scenario::resolve_source("wrap").unwrap();
    let scenario_file = tmp.path().join("wrap.toml");
    std::fs::write(&scenario_file, &text).unwrap();
    let limit = Scenario::resolve("wrap").unwrap().arm.torque_limit_nm;

    let domain = RunDomain::new_unique();
    {
        let node = domain.node("test-controller").unwrap();
        let states =
            ports::subscriber::<JointState>(&node, &domain, service::JOINT_STATE, ports::RECORD_BUFFER)
                .unwrap();
        let torque_out = ports::publisher::<JointTorque>(&node, &domain, service::JOINT_TORQUE).unwrap();
        let commands = ports::publisher::<RunCommand>(&node, &domain, service::COMMAND).unwrap();
        let wake_driver = ports::notifier(&node, &domain, service::DRIVER_WAKE).unwrap();

        let args = ProcessArgs {
            run: domain.run_id().into(),
            scenario: scenario_file,
            mode: CycleMode::Lockstep,
            core: None,
            fifo: None,
            mlock: false,
        };
        let mut plant = Command::new(env!("CARGO_BIN_EXE_plant"))
            .args(args.to_args())
            .stdin(Stdio::null())
            .spawn()
            .unwrap();

        let next_state = |until: Instant| -> JointState {
            loop {
                if let Some(s) = states.receive().unwrap() {
                    return *s;
                }
                assert!(Instant::now() < until, "no state from the plant");
                std::thread::sleep(Duration::from_micros(50));
            }
        };
        let deadline = Instant::now() + Duration::from_secs(10);
        while next_state(deadline).driver_status() != Some(DriverStatus::Ready) {}
        commands.send_copy(RunCommand::new(1, now_ns(), CommandKind::Start, Reason::None)).unwrap();
        wake_driver.notify().unwrap();

        // Per cycle: good, NaN, good, +inf, good, over the limit, ... Bad ones in a row
        // stay under the hold time, so the plant keeps running and holding.
        let good = |k: u64| 10.0 + k as f64 * 1e-3;
        let bad = [f64::NAN, f64::INFINITY, limit * 1.5, f64::NEG_INFINITY, -limit - 1.0];
        let mut sent_good: Option<(u64, f64)> = None;
        let mut applied_good = 0;
        let mut last = None;
        for k in 0..200u64 {
            let s = next_state(Instant::now() + Duration::from_secs(5));
            assert_eq!(s.seq, k);
            assert!(
                s.driver_status() == Some(DriverStatus::Running)
                    || s.driver_status() == Some(DriverStatus::Holding),
                "status {}",
                s.status
            );
            // What was applied over the last cycle: never a bad value...
            for &tau in &s.tau_applied[..4] {
                assert!(tau.is_finite() && tau.abs() <= limit, "cycle {k}: applied {tau}");
            }
            // ...and the good ones do get applied (so this test could fail).
            if let Some((seq, value)) = sent_good {
                if seq + 1 == k {
                    assert_eq!(s.tau_applied[0], value);
                    applied_good += 1;
                }
            }
            let value = if k % 2 == 0 { good(k) } else { bad[(k as usize / 2) % bad.len()] };
            sent_good = (k % 2 == 0).then_some((k, value));
            let mut tau = [0.0; MAX_JOINTS];
            tau[..4].fill(value);
            torque_out
                .send_copy(JointTorque {
                    seq: k,
                    received_ns: 0,
                    published_ns: now_ns(),
                    tau,
                    links: 4,
                    braking: 0,
                })
                .unwrap();
            wake_driver.notify().unwrap();
            last = Some(s);
        }
        assert!(applied_good >= 99);
        let faults = last.unwrap().faults;
        assert_ne!(faults & driver_fault::TORQUE_NOT_FINITE, 0);
        assert_ne!(faults & driver_fault::TORQUE_OVER_LIMIT, 0);

        commands.send_copy(RunCommand::new(2, now_ns(), CommandKind::Stop, Reason::None)).unwrap();
        wake_driver.notify().unwrap();
        assert!(plant.wait().unwrap().success());
    }
    domain.remove_leftovers();
}
