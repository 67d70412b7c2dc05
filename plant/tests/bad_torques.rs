//! A test publisher stands in for the controller and sends the real plant process
//! NaN, infinite and over-limit torques between good ones: none of the bad ones is ever
//! applied, and the good ones are.

use crate::common;
use ipc_types::{driver_fault, CommandKind, DriverStatus};
use std::time::Duration;
use transport::args::CycleMode;

#[test]
fn nan_infinite_and_over_limit_torques_are_never_applied() {
    let mut bench = common::Bench::new(CycleMode::Lockstep);
    let limit = bench.limit;
    bench.start();

    // Per cycle: good, NaN, good, +inf, good, over the limit, ... Bad ones in a row
    // stay under the hold time, so the plant keeps running and holding.
    let good = |k: u64| 10.0 + k as f64 * 1e-3;
    let bad = [f64::NAN, f64::INFINITY, limit * 1.5, f64::NEG_INFINITY, -limit - 1.0];
    let mut sent_good: Option<(u64, f64)> = None;
    let mut applied_good = 0;
    let mut last = None;
    for k in 0..200u64 {
        let s = bench.next_state(Duration::from_secs(5));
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
        bench.beat();
        bench.torque(k, value);
        last = Some(s);
    }
    assert!(applied_good >= 99);
    let faults = last.unwrap().faults;
    assert_ne!(faults & driver_fault::TORQUE_NOT_FINITE, 0);
    assert_ne!(faults & driver_fault::TORQUE_OVER_LIMIT, 0);

    bench.command(CommandKind::Stop);
    let (ok, err) = bench.wait();
    assert!(ok, "{err}");
}
