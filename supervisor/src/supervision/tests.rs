//! The supervision's decisions against fixture streams: every way a run ends, and
//! fuzzed streams that must never panic.

#[path = "../../../testing/rng.rs"]
mod rng;

use super::*;
use arm_model::Joints;
use controller::ConfigurationController;
use plant::{ArmDynamics, Simulator};
use transport::convert::to_wire;

const MS: u64 = 1_000_000;
const NOW: u64 = 1_000_000 * MS;

fn short(name: &str, duration_s: f64) -> Scenario {
    let mut s = Scenario::resolve(name).unwrap();
    s.duration_s = duration_s;
    s
}

fn fixture() -> Scenario {
    let text = include_str!("../../tests/fixtures/three-at-once.toml");
    Scenario::from_toml(text, "three-at-once.toml").unwrap()
}

/// The states a well-behaved simulator and controller produce: state k carries the
/// torque applied over the cycle before it, stamps 1 ms apart.
fn stream(scenario: &Scenario, cycles: u64) -> Vec<JointState> {
    let mut sim = Simulator::at_rest(
        ArmDynamics::<4>::from_scenario(scenario),
        Joints::<4>::from_column_slice(&scenario.arm.theta0),
    );
    let mut ctl = ConfigurationController::<4>::from_scenario(scenario);
    let mut obstacles = ObstacleList::new();
    let mut applied = Joints::<4>::zeros();
    (0..cycles)
        .map(|k| {
            let t = k as f64 * scenario.period_s;
            let s = JointState {
                seq: k,
                sim_time_s: t,
                published_ns: NOW - 100_000 * MS + k * MS,
                q: to_wire(&sim.q),
                qd: to_wire(&sim.qd),
                tau_applied: to_wire(&applied),
                links: 4,
                status: DriverStatus::Running.wire(),
                ..Default::default()
            };
            scenario.obstacles_at(t, &mut obstacles);
            applied = ctl.step(t, &sim.q, &sim.qd, &obstacles).tau;
            sim.step(&applied, scenario.period_s);
            s
        })
        .collect()
}

fn facts() -> RunFacts {
    RunFacts { driver: "driver", realtime: false, max_missed: 3 }
}

/// Feeds `states`; returns the rows and every abort command asked for.
fn feed(sup: &mut Supervision<4>, states: &[JointState]) -> (Vec<Row<4>>, Vec<Reason>) {
    let (mut rows, mut aborts) = (Vec::new(), Vec::new());
    for s in states {
        let d = sup.on_state(s, NOW);
        rows.extend(d.row);
        aborts.extend(d.abort);
    }
    (rows, aborts)
}

#[test]
fn a_clean_run_records_every_row_and_completes() {
    let scenario = short("wrap", 0.3);
    let states = stream(&scenario, 301);
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    let (rows, aborts) = feed(&mut sup, &states);
    assert_eq!(rows.len(), 300);
    assert!(aborts.is_empty() && sup.abort().is_none());
    assert!(sup.is_over(NOW));
    // Row k: the state at t_k with the torque that state k+1 says was applied.
    assert_eq!(rows[7].q.as_slice(), &states[7].q[..4]);
    assert_eq!(rows[7].tau.as_slice(), &states[8].tau_applied[..4]);
    assert!(rows.iter().all(|r| r.tracking));
}

#[test]
fn a_seq_jump_ends_the_run_named_and_nothing_after_it_is_recorded() {
    let scenario = short("wrap", 1.0);
    let mut states = stream(&scenario, 400);
    for s in &mut states[200..] {
        s.seq += 1_000_000_000_000;
    }
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    let (rows, aborts) = feed(&mut sup, &states);
    assert_eq!(rows.len(), 199, "rows up to the last good state's predecessor");
    assert_eq!(aborts, vec![Reason::PeerFault], "one abort, at the bad sample");
    let (reason, t) = sup.abort().unwrap();
    assert_eq!(reason.to_string(), "driver published seq 1000000000200 after 199");
    assert!((t - 0.199).abs() < 1e-12);
    assert!(!sup.is_over(NOW), "the controller gets time to brake");
    assert!(sup.is_over(NOW + BAD_SAMPLE_GRACE_NS + 1));
}

#[test]
fn a_nan_state_is_named_not_mistaken_for_constraints() {
    let scenario = short("wrap", 4.0);
    let mut states = stream(&scenario, 3100);
    for s in &mut states[3001..] {
        s.q[0] = f64::NAN;
    }
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    feed(&mut sup, &states);
    let (reason, _) = sup.abort().unwrap();
    assert_eq!(reason.to_string(), "driver published q[0] = NaN, not finite, at cycle 3001");
}

#[test]
fn c_over_r_aborts_once_and_rows_go_on_while_braking() {
    let scenario = fixture();
    let states = stream(&scenario, 4000);
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    let (rows, aborts) = feed(&mut sup, &states);
    assert_eq!(aborts, vec![Reason::TooManyConstraints]);
    let at = rows.iter().position(|r| r.seen.over_redundancy).unwrap();
    assert!(rows[at].seen.active > 2);
    assert!(rows[..at].iter().all(|r| r.tracking) && rows[at..].iter().all(|r| !r.tracking));
    assert!(sup.abort().unwrap().0.to_string().starts_with("c > r"));
}

#[test]
fn a_silent_driver_is_hung_and_a_dead_one_said_to_have_died() {
    let scenario = short("wrap", 1.0);
    let states = stream(&scenario, 10);
    let mut sup =
        Supervision::<4>::new(&scenario, RunFacts { driver: "plant", realtime: true, max_missed: 3 }, NOW);
    feed(&mut sup, &states);
    assert_eq!(sup.on_tick(NOW + 150 * MS), None);
    assert_eq!(sup.on_tick(NOW + 250 * MS), Some(Reason::PeerFault));
    assert_eq!(sup.abort().unwrap().0.to_string(), "plant stopped answering: no joint state for 250 ms");
    assert!(sup.is_over(NOW + 250 * MS));
    assert_eq!(sup.on_peer_exit("plant", "killed by signal 9".into()), None, "already aborted");
    assert_eq!(sup.abort().unwrap().0.to_string(), "plant died: killed by signal 9");
    assert!((sup.abort().unwrap().1 - 0.009).abs() < 1e-12, "at the time it stopped");
}

#[test]
fn a_stalled_supervisor_names_itself_before_what_followed() {
    let scenario = short("wrap", 1.0);
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    assert_eq!(sup.on_loop_gap(contract::HEARTBEAT_TIMEOUT_NS), None);
    assert_eq!(sup.on_loop_gap(3000 * MS), Some(Reason::PeerFault));
    sup.on_peer_exit("controller", "exited with status 1".into());
    assert!(sup.abort().unwrap().0.to_string().starts_with("the supervisor stalled for 3000 ms"));
}

#[test]
fn in_lockstep_the_supervisor_may_pause_as_long_as_its_peers_wait_for_it() {
    let scenario = short("wrap", 1.0);
    let mut lockstep = Supervision::<4>::new(&scenario, facts(), NOW);
    assert_eq!(lockstep.on_loop_gap(500 * MS), None, "a host's pause of half a second");
    assert_eq!(lockstep.on_loop_gap(contract::LOCKSTEP_HEARTBEAT_TIMEOUT_NS + 1), Some(Reason::PeerFault));
    let mut realtime = Supervision::<4>::new(&scenario, RunFacts { realtime: true, ..facts() }, NOW);
    assert_eq!(realtime.on_loop_gap(contract::HEARTBEAT_TIMEOUT_NS + 1), Some(Reason::PeerFault));
}

#[test]
fn a_safe_stop_is_blamed_on_whoever_was_late() {
    let scenario = short("wrap", 1.0);
    let mut states = stream(&scenario, 101);
    let stop = &mut states[100];
    stop.status = DriverStatus::SafeStop.wire();
    stop.faults = driver_fault::CONTROLLER_TIMEOUT | driver_fault::DEADLINE_MISS;
    stop.deadline_misses = 1;
    // The controller's last torque was for seq 95: it stopped answering. In
    // realtime the stop came after the tolerance; in lockstep after the one wait.
    for (realtime, stop) in [
        (true, "no valid torque for 4 cycles, over the tolerance of 3; the driver made a safe stop"),
        (false, "no valid torque within the lockstep wait of 1 s; the driver made a safe stop"),
    ] {
        let mut sup = Supervision::<4>::new(&scenario, RunFacts { realtime, ..facts() }, NOW);
        sup.on_status(&ControllerStatus { seq: 95, compute_ns: 1, ..Default::default() });
        feed(&mut sup, &states);
        let r = sup.abort().unwrap().0.to_string();
        assert!(matches!(sup.abort().unwrap().0, AbortReason::TorqueTimeout(_)), "{r}");
        assert!(
            r.starts_with("controller stopped answering for 4.0 ms at t = 0.096 s") && r.ends_with(stop),
            "{r}"
        );
    }
    // It had answered up to the state before the stop: the driver fell behind.
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    sup.on_status(&ControllerStatus { seq: 99, compute_ns: 1, ..Default::default() });
    feed(&mut sup, &states);
    let r = sup.abort().unwrap().0.to_string();
    assert!(
        r.starts_with("driver stopped answering") && r.contains("although the controller answered"),
        "{r}"
    );
}

#[test]
fn rejected_torques_are_blamed_on_the_controller_with_what_was_wrong() {
    let scenario = short("wrap", 1.0);
    let mut states = stream(&scenario, 101);
    let stop = &mut states[100];
    stop.status = DriverStatus::SafeStop.wire();
    stop.faults = driver_fault::CONTROLLER_TIMEOUT | driver_fault::TORQUE_NOT_FINITE;
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    sup.on_status(&ControllerStatus { seq: 99, compute_ns: 1, ..Default::default() });
    feed(&mut sup, &states);
    assert_eq!(
        sup.abort().unwrap().0.to_string(),
        "controller misbehaved: driver rejected torques that are not finite and made a safe stop"
    );
}

#[test]
fn a_bad_controller_status_is_named() {
    let scenario = short("wrap", 1.0);
    let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
    let d = sup.on_status(&ControllerStatus { seq: 3, ready: 7, ..Default::default() });
    assert_eq!(d.abort, Some(Reason::PeerFault));
    assert_eq!(sup.abort().unwrap().0.to_string(), "controller published ready = 7, not 0 or 1, at cycle 0");
}

#[test]
fn fuzzed_streams_never_panic_and_nothing_is_recorded_after_a_bad_sample() {
    let scenario = short("wrap", 0.5);
    let clean = stream(&scenario, 300);
    let mut rng = rng::Rng::new(7);
    let mut buf = [0u8; core::mem::size_of::<JointState>()];
    for case in 0..300 {
        let mut states = clean.clone();
        for _ in 0..1 + rng.below(4) {
            let k = rng.below(states.len());
            match rng.below(3) {
                0 => {
                    rng.bytes(&mut buf);
                    states[k] = transport::validate::from_bytes(&buf);
                }
                1 => states[k].seq = rng.nasty_u64(),
                _ => states[k].qd[rng.below(8)] = rng.nasty_f64(),
            }
        }
        let mut sup = Supervision::<4>::new(&scenario, facts(), NOW);
        let mut bad_seen = false;
        for s in &states {
            let d = sup.on_state(s, NOW);
            if bad_seen {
                assert!(d.row.is_none(), "case {case}: a row after a bad sample");
            }
            bad_seen |= matches!(sup.abort(), Some((AbortReason::BadSample { .. }, _)));
            sup.on_tick(NOW);
        }
        assert!(sup.rows() < 300);
    }
}
