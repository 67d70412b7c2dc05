//! Arbitrary bytes as every wire sample, checked as the stack checks what another
//! process publishes (`transport::validate`, `transport::convert::set_from_wire`, `input_from_wire`):
//! never a panic, and a state that passes is one the stack can use (finite, bounded,
//! the arm's joint count, a known status).
#![no_main]

use ipc_types::{
    contract, ControllerStatus, Heartbeat, JointState, JointTorque, ObstacleInput, ObstacleSet, RunCommand,
};
use libfuzzer_sys::fuzz_target;
use arm_model::obstacle::Obstacle;
use arm_model::MAX_OBSTACLES;
use transport::convert::{input_from_wire, set_from_wire, Sighting};
use transport::heartbeat::HeartbeatWatch;
use transport::validate::{check_torque, from_bytes, CommandCheck, SeqRule, StateCheck, StatusCheck};

const NOW: u64 = 1 << 62;

fuzz_target!(|data: &[u8]| {
    // Two states in a row from the same bytes, so the stream rules (seq, stamps,
    // misses) are exercised too, not only the single-sample ones.
    let size = core::mem::size_of::<JointState>();
    let (a, b) = data.split_at(data.len().min(size));
    for rule in [SeqRule::Next, SeqRule::Increasing] {
        let mut check = StateCheck::new(4, 1e-3, rule);
        for bytes in [a, b] {
            let s: JointState = from_bytes(bytes);
            if check.check(&s, NOW).is_ok() {
                assert_eq!(s.links, 4);
                assert!(s.q[..4].iter().chain(&s.qd[..4]).all(|v| v.is_finite() && v.abs() <= contract::MAX_JOINT_ABS));
                assert!(s.driver_status().is_some());
            }
        }
    }
    let _ = check_torque(&from_bytes::<JointTorque>(data), 4, NOW);
    let _ = CommandCheck::default().check(&from_bytes::<RunCommand>(data));
    let _ = StatusCheck::new(32).check(&from_bytes::<ControllerStatus>(data));
    // Planar (D = 2) and spatial (D = 3) runs read the same wire types.
    obstacles_pass_finite::<2>(data);
    obstacles_pass_finite::<3>(data);
    let mut watch = HeartbeatWatch::new(false);
    watch.heard(&from_bytes::<Heartbeat>(data), NOW);
});

fn obstacles_pass_finite<const D: usize>(data: &[u8]) {
    let mut obstacles = arrayvec::ArrayVec::<Obstacle<D>, MAX_OBSTACLES>::new();
    if set_from_wire(&from_bytes::<ObstacleSet>(data), &mut obstacles).is_ok() {
        assert!(obstacles.iter().all(|o| o.position.iter().all(|x| x.is_finite()) && o.soi > 0.0));
    }
    let mut sightings = arrayvec::ArrayVec::<Sighting<D>, MAX_OBSTACLES>::new();
    if input_from_wire(&from_bytes::<ObstacleInput>(data), &[1, 2, 3], 1.0, &mut sightings).is_ok() {
        assert!(sightings.iter().all(|s| s.obstacle.position.iter().all(|x| x.is_finite())
            && s.obstacle.soi > s.obstacle.radius
            && s.lifetime_s > 0.0
            && s.lifetime_s <= 1.0));
    }
}
