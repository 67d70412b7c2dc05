//! A bounded fuzz run of sample validation inside `cargo test` (the open-ended one is
//! `fuzz/fuzz_targets/samples.rs`): random bytes as every wire type, and valid streams
//! with one field spoiled at a time. Never a panic, bounded time, and a spoiled field
//! that the contract forbids is always caught.

use crate::rng::Rng;
use arm_model::obstacle::Obstacle;
use arm_model::MAX_OBSTACLES;
use ipc_types::{
    ControllerStatus, DriverStatus, Heartbeat, JointState, JointTorque, ObstacleInput, ObstacleSet,
    RunCommand,
};
use std::time::{Duration, Instant};
use transport::convert::{input_from_wire, set_from_wire, Sighting};
use transport::heartbeat::HeartbeatWatch;
use transport::validate::{
    check_torque, from_bytes, CommandCheck, SampleFault, SeqRule, StateCheck, StatusCheck,
};

const CASES: usize = 20_000;
const P: f64 = 1e-3;
const NOW: u64 = 4_000_000_000_000;

fn valid_state(seq: u64) -> JointState {
    JointState {
        seq,
        sim_time_s: seq as f64 * P,
        published_ns: 1_000_000 + seq * 1_000_000,
        due_ns: 1_000_000 + seq * 1_000_000,
        links: 4,
        status: DriverStatus::Running.wire(),
        ..Default::default()
    }
}

#[test]
fn random_bytes_as_any_sample_never_panic() {
    let started = Instant::now();
    let mut rng = Rng::new(0x5eed);
    let mut buf = [0u8; 1024];
    // Planar and spatial runs read the same wire types.
    let mut obstacles = arrayvec::ArrayVec::<Obstacle<2>, MAX_OBSTACLES>::new();
    let mut obstacles_3d = arrayvec::ArrayVec::<Obstacle<3>, MAX_OBSTACLES>::new();
    let (mut sightings, mut accepted_inputs) = (arrayvec::ArrayVec::<Sighting<2>, MAX_OBSTACLES>::new(), 0);
    let mut sightings_3d = arrayvec::ArrayVec::<Sighting<3>, MAX_OBSTACLES>::new();
    let (mut accepted_states, mut watch) = (0, HeartbeatWatch::new(false));
    watch.arm(0);
    for _ in 0..CASES {
        let len = rng.below(buf.len());
        rng.bytes(&mut buf[..len]);
        let bytes = &buf[..len];
        let mut states = StateCheck::new(4, P, SeqRule::Next);
        if states.check(&from_bytes::<JointState>(bytes), NOW).is_ok() {
            accepted_states += 1;
        }
        let _ = check_torque(&from_bytes::<JointTorque>(bytes), 4, NOW);
        if let Ok(c) = CommandCheck::default().check(&from_bytes::<RunCommand>(bytes)) {
            // No bytes make a driver hold a torque longer, or cycle at a period other,
            // than the contract allows.
            use ipc_types::contract::{MAX_MISSED_LIMIT, MAX_PERIOD_NS, MIN_PERIOD_NS};
            assert!(c.terms.max_missed <= MAX_MISSED_LIMIT, "{c:?}");
            assert!((MIN_PERIOD_NS..=MAX_PERIOD_NS).contains(&c.terms.period_ns), "{c:?}");
        }
        let _ = StatusCheck::new(32).check(&from_bytes::<ControllerStatus>(bytes));
        let _ = set_from_wire(&from_bytes::<ObstacleSet>(bytes), &mut obstacles);
        let _ = set_from_wire(&from_bytes::<ObstacleSet>(bytes), &mut obstacles_3d);
        if input_from_wire(&from_bytes::<ObstacleInput>(bytes), &[0, 1, 2], 1.0, &mut sightings_3d).is_ok() {
            assert!(sightings_3d.iter().all(|s| s.obstacle.position.iter().all(|x| x.is_finite())));
        }
        if input_from_wire(&from_bytes::<ObstacleInput>(bytes), &[0, 1, 2], 1.0, &mut sightings).is_ok() {
            accepted_inputs += 1;
            assert!(sightings.iter().all(|s| s.obstacle.position.iter().all(|x| x.is_finite())
                && s.obstacle.soi > s.obstacle.radius
                && s.lifetime_s > 0.0
                && s.lifetime_s <= 1.0));
        }
        watch.heard(&from_bytes::<Heartbeat>(bytes), NOW);
    }
    // Random bytes almost never make a state the contract allows (status, links,
    // stamps all have to fit): the checks are not waving things through.
    assert!(accepted_states < CASES / 100, "{accepted_states} random states accepted");
    // Short inputs read as zeros: count 0, an empty set, is valid; little else is.
    assert!(accepted_inputs < CASES / 10, "{accepted_inputs} random obstacle inputs accepted");
    assert!(started.elapsed() < Duration::from_secs(20), "took {:?}", started.elapsed());
}

#[test]
fn a_spoiled_field_in_a_valid_stream_is_caught_and_forgets_nothing() {
    let mut rng = Rng::new(42);
    for case in 0..CASES {
        let mut check = StateCheck::new(4, P, SeqRule::Next);
        let upto = 1 + rng.below(50) as u64;
        for k in 0..upto {
            check.check(&valid_state(k), NOW).expect("a valid stream passes");
        }
        let mut bad = valid_state(upto);
        let joint = rng.below(4);
        let expect_caught = match case % 9 {
            0 => {
                bad.q[joint] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.below(3)];
                true
            }
            1 => {
                bad.qd[joint] = f64::NAN;
                true
            }
            2 => {
                bad.seq = rng.nasty_u64();
                bad.seq != upto
            }
            3 => {
                bad.status = 5 + rng.next() as u32 % 1000;
                true
            }
            4 => {
                bad.links = rng.next() as u32;
                bad.links != 4
            }
            5 => {
                bad.published_ns = rng.below(1_000_000) as u64;
                true
            }
            6 => {
                bad.sim_time_s = rng.nasty_f64();
                bad.sim_time_s != upto as f64 * P
            }
            7 => {
                bad.deadline_misses = 2 + rng.below(1000) as u64;
                true
            }
            _ => {
                bad.faults = 1 << (7 + rng.below(25));
                true
            }
        };
        let verdict = check.check(&bad, NOW);
        if expect_caught {
            assert!(verdict.is_err(), "case {case}: {bad:?} passed");
            // Rejected, it changed nothing: the stream goes on from the last good state.
            assert_eq!(check.last_seq(), Some(upto - 1));
            assert!(check.check(&valid_state(upto), NOW).is_ok());
        }
        if let Err(SampleFault::Seq { got, after }) = verdict {
            assert_eq!((got, after), (bad.seq, upto - 1));
        }
    }
}
