//! An orphaned plant brakes the arm to rest before it leaves (docs/driver-guide.md,
//! "The cycle and the watchdog"): when the supervisor's heartbeat stops, the plant
//! makes a safe stop that no torque ends, brakes, and exits once the arm is at rest,
//! saying why.

use crate::common;
use ipc_types::{contract, driver_fault, DriverStatus, JointState};
use std::time::{Duration, Instant};
use transport::args::CycleMode;

fn rate(s: &JointState) -> f64 {
    s.qd[..4].iter().fold(0.0, |m, w| m.max(w.abs()))
}

/// The test, in `mode`. The test itself plays the controller, answering every state:
/// its start command declares the loosest miss tolerance (100 cycles, the realtime
/// heartbeat timeout), so that a moment this VM keeps the test off its core is bridged
/// by the plant's hold, and a longer one silences the heartbeat first (it is sent
/// before each torque), which is what is tested.
fn heartbeat_loss_brakes_the_arm_to_rest(mode: CycleMode) {
    let mut bench = common::Bench::new(mode);
    bench.max_missed = contract::MAX_MISSED_LIMIT;
    bench.start();
    let push = 30.0;
    // Move the arm, with the supervisor's heartbeat going.
    let mut s = bench.next_state(Duration::from_secs(5));
    let mut last_beat = Instant::now();
    for _ in 0..300 {
        last_beat = Instant::now();
        bench.beat();
        bench.torque(s.seq, push);
        s = bench.next_state(Duration::from_secs(5));
    }
    assert!(rate(&s) > 0.05, "the arm moves: {:?}", &s.qd[..4]);

    // The heartbeat stops (silence counts from the last one sent); the "controller"
    // goes on answering every state.
    let silent_from = last_beat;
    let mut stopped_after = None;
    let mut last = s;
    let mut applied_after_stop = 0;
    loop {
        bench.torque(last.seq, push);
        let Some(next) = next_state_or_exit(&mut bench) else { break };
        if next.driver_status() == Some(DriverStatus::SafeStop) {
            if stopped_after.is_none() {
                stopped_after = Some(silent_from.elapsed());
                let named = next.faults & driver_fault::SUPERVISOR_TIMEOUT != 0;
                assert!(named, "the fault is named: {:#x}", next.faults);
            } else if next.tau_applied[0] == push {
                applied_after_stop += 1;
            }
        }
        last = next;
    }
    let stopped_after = stopped_after.expect("a safe stop after the heartbeat stopped");
    let timeout = Duration::from_nanos(contract::heartbeat_timeout_ns(mode == CycleMode::Lockstep));
    assert!(stopped_after >= timeout, "stopped after {stopped_after:?}, before the timeout");
    // Generous for a shared VM; the bound catches a plant that ignores the rule.
    assert!(stopped_after < timeout * 5, "stopped only after {stopped_after:?}");
    assert_eq!(applied_after_stop, 0, "no controller torque is applied once stopped");
    assert!(rate(&last) < 5e-3, "the arm was braked to rest before the plant left: {:?}", &last.qd[..4]);
    let (ok, err) = bench.wait();
    assert!(!ok, "an orphaned plant exits non-zero");
    assert!(
        err.contains("no heartbeat from the supervisor") && err.contains("braked the arm to rest"),
        "{err}"
    );
}

/// The next state, or `None` once the plant has stopped publishing (it left).
fn next_state_or_exit(bench: &mut common::Bench) -> Option<JointState> {
    let until = Instant::now() + Duration::from_secs(15);
    while Instant::now() < until {
        if let Some(s) = bench.try_state() {
            return Some(s);
        }
        if bench.plant_exited() {
            return bench.try_state();
        }
        std::thread::sleep(Duration::from_micros(50));
    }
    panic!("the plant neither published nor left within 15 s");
}

#[test]
fn heartbeat_loss_brakes_the_arm_to_rest_in_lockstep() {
    heartbeat_loss_brakes_the_arm_to_rest(CycleMode::Lockstep);
}

#[test]
fn heartbeat_loss_brakes_the_arm_to_rest_in_realtime() {
    heartbeat_loss_brakes_the_arm_to_rest(CycleMode::Realtime);
}
