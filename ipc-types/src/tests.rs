//! The wire types' own checks: sizes, codes and the summary's text.

use super::*;
use core::mem::{align_of, size_of};

/// The layouts a foreign driver mirrors: fixed sizes, 8-byte alignment, no hidden
/// padding (every size is the sum of its fields).
#[test]
fn layouts_are_fixed_and_unpadded() {
    assert_eq!(size_of::<JointState>(), 8 * 4 + 8 * MAX_JOINTS * 3 + 8 * 4 + 4 * 4 + 8);
    assert_eq!(size_of::<JointTorque>(), 8 * 3 + 8 * MAX_JOINTS + 4 * 2);
    assert_eq!(size_of::<ObstacleSample>(), 4 * 2 + 8 * 3 * SPACE_DIM + 8 * 3);
    assert_eq!(size_of::<ObstacleSet>(), 8 * 2 + 4 * 2 + MAX_OBSTACLES * size_of::<ObstacleSample>());
    assert_eq!(size_of::<RunCommand>(), 8 * 2 + 4 * 4 + 8);
    assert_eq!(size_of::<ControllerStatus>(), 8 * 2 + 4 * 6);
    assert_eq!(size_of::<Heartbeat>(), 8 * 2);
    assert_eq!(size_of::<InputObstacle>(), 4 * 2 + 8 * 3 * SPACE_DIM + 8 * 3);
    assert_eq!(size_of::<ObstacleInput>(), 8 * 2 + 4 * 2 + MAX_OBSTACLES * size_of::<InputObstacle>());
    assert_eq!(size_of::<RunSummary>(), 4 * 2 + SUMMARY_BYTES);
    for a in [
        align_of::<JointState>(),
        align_of::<JointTorque>(),
        align_of::<ObstacleSet>(),
        align_of::<RunCommand>(),
        align_of::<ControllerStatus>(),
        align_of::<ObstacleInput>(),
    ] {
        assert_eq!(a, 8);
    }
}

#[test]
fn a_period_crosses_the_wire_exactly() {
    for period_s in [1e-4, 2.5e-4, 1e-3, 2e-3, 1e-2] {
        assert_eq!(RunTerms::new(20, period_s).period_s(), period_s);
    }
    assert_eq!(RunTerms::new(20, 1e-3).period_ns, contract::PERIOD_NS);
}

#[test]
fn codes_round_trip_and_unknown_values_are_refused() {
    for c in DriverStatus::ALL {
        assert_eq!(DriverStatus::from_wire(c.wire()), Some(*c));
    }
    assert_eq!(CommandKind::from_wire(2), Some(CommandKind::Abort));
    assert_eq!(CommandKind::from_wire(0), None);
    assert_eq!(Reason::from_wire(99), None);
    assert_eq!(DriverStatus::SafeStop.name(), "SafeStop");
}

#[test]
fn a_summary_round_trips_and_a_bad_length_is_refused() {
    let s = RunSummary::of(r#"{"completed":true}"#).unwrap();
    assert_eq!(s.text(), Some(r#"{"completed":true}"#));
    assert!(RunSummary::of(&"x".repeat(SUMMARY_BYTES + 1)).is_none());
    assert_eq!(RunSummary { len: u32::MAX, ..s }.text(), None);
}
