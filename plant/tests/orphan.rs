//! An orphaned plant brakes the arm to rest before it leaves (SPEC sections 7 and 8):
//! when the supervisor's heartbeat stops, the plant makes a safe stop that no torque
//! ends, brakes, and exits once the arm is at rest, saying why.

mod common;

use ipc_types::{contract, driver_fault, DriverStatus, JointState};
use std::time::{Duration, Instant};
use transport::args::CycleMode;

fn rate(s: &JointState) -> f64 {
    s.qd[..4].iter().fold(0.0, |m, w| m.max(w.abs()))
}

/// The test, in `mode`; `false` when this VM stalled the test's own 1 kHz answers
/// (the plant's safe stop named the controller, not the supervisor), so that it must
/// run again: the plant was right, the stand-in controller was late.
fn heartbeat_loss_brakes_the_arm_to_rest(mode: CycleMode) -> bool {
    let mut bench = common::Bench::new(mode);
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
                if !named
                    && mode == CycleMode::Realtime
                    && next.faults & driver_fault::CONTROLLER_TIMEOUT != 0
                {
                    eprintln!(
                        "this VM held up the test's own answers (faults {:#x}); running again",
                        next.faults
                    );
                    let _ = bench.wait();
                    return false;
                }
                assert!(named, "the fault is named: {:#x}", next.faults);
            } else if next.tau_applied[0] == push {
                applied_after_stop += 1;
            }
        }
        last = next;
    }
    let stopped_after = stopped_after.expect("a safe stop after the heartbeat stopped");
    let timeout = Duration::from_nanos(contract::HEARTBEAT_TIMEOUT_NS);
    assert!(stopped_after >= timeout, "stopped after {stopped_after:?}, before the timeout");
    // Generous for a shared VM: the rule is 100 ms; the bound catches a plant that ignores it.
    assert!(stopped_after < timeout * 5, "stopped only after {stopped_after:?}");
    assert_eq!(applied_after_stop, 0, "no controller torque is applied once stopped");
    assert!(rate(&last) < 5e-3, "the arm was braked to rest before the plant left: {:?}", &last.qd[..4]);
    let (ok, err) = bench.wait();
    assert!(!ok, "an orphaned plant exits non-zero");
    assert!(
        err.contains("no heartbeat from the supervisor") && err.contains("braked the arm to rest"),
        "{err}"
    );
    true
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
    assert!(heartbeat_loss_brakes_the_arm_to_rest(CycleMode::Lockstep));
}

#[test]
fn heartbeat_loss_brakes_the_arm_to_rest_in_realtime() {
    // Up to three times, as the supervisor's realtime tests on this VM's stalls.
    assert!(
        (0..3).any(|_| heartbeat_loss_brakes_the_arm_to_rest(CycleMode::Realtime)),
        "stalled three times"
    );
}
